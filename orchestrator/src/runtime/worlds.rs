//! Generated worlds for the command line (issue 12, items 1 and 6): `orchestrator world
//! generate` writes one building, and the bench's `--generated N` worlds are drawn,
//! written once and reused, all through [`world_server::generate`].
//!
//! Seeds (README "Tuning and evaluation seeds"): generator seeds 1000–1019 are the tuning
//! set; the bench's default evaluation worlds are seeds [`DEFAULT_EVAL_SEEDS`].

use std::ops::Range;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use world_server::generate::{
    generate, parse_seeds, parse_size_m, write_map_server, Building, GenParams, Style,
};

/// The generator seeds of the bench's default evaluation worlds (`--generated-seeds`).
pub const DEFAULT_EVAL_SEEDS: &str = "2000..2030";
/// The generator seeds the strategies were tuned on (never the bench's default).
pub const TUNING_SEEDS: Range<u64> = 1000..1020;

/// `orchestrator world generate`: one building as a ROS map_server map.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct GenerateArgs {
    /// Seed of everything that is drawn (the size when --size-m is not given, the layout,
    /// doors, loops, clutter); the same seed, style and size give a byte-identical map.
    #[arg(long)]
    pub seed: u64,
    /// Building style: house (rooms off a hall, 10–25 m), office (corridor grid with
    /// loops and dead ends, 20–60 m), warehouse (shelf hall and offices, 20–60 m), maze
    /// (1–2 m corridors, 10–40 m), mixed (two or three zones of different styles, 25–60 m)
    /// or narrow-door (a room behind a 0.7–0.8 m door at the end of a cluttered corridor,
    /// 12–20 m).
    #[arg(long, default_value = "office", value_parser = parse_style)]
    pub style: Style,
    /// Outer size "W,H" in metres including the exterior walls ("W" alone: a square),
    /// 10–60 m per side; default: drawn from the seed in the style's range above.
    #[arg(long = "size-m", value_parser = parse_size)]
    pub size_m: Option<(f64, f64)>,
    /// Output folder (created): DIR/map.yaml, DIR/map.pgm (free 254, walls and clutter 0,
    /// outside 205) and DIR/building.json (parameters, rooms, doors, loops, start region,
    /// fairness figures); existing files of those names are replaced.
    #[arg(long)]
    pub out: PathBuf,
}

/// clap's parser of a style name.
pub fn parse_style(s: &str) -> Result<Style, String> {
    s.parse::<Style>().map_err(|e| e.to_string())
}

/// clap's parser of `--size-m`.
pub fn parse_size(s: &str) -> Result<(f64, f64), String> {
    parse_size_m(s).map_err(|e| e.to_string())
}

/// clap's parser of `--generated-seeds`.
pub fn parse_seed_range(s: &str) -> Result<Range<u64>, String> {
    parse_seeds(s).map_err(|e| e.to_string())
}

/// The generator parameters of `seed`, `style` and an optional fixed size.
pub fn params(seed: u64, style: Style, size_m: Option<(f64, f64)>) -> GenParams {
    let p = GenParams::new(seed, style);
    match size_m {
        Some((w, h)) => p.with_size(w, h),
        None => p,
    }
}

/// The one-line summary of a building: name, size, rooms, doors, loops.
pub fn summary_line(b: &Building, yaml: &Path) -> String {
    format!(
        "{}: {} × {} m ({} × {} cells of {} m), {} rooms, {} doors, {} loops ({} drivable \
         around), {} dead-end rooms, {:.1} m² free → {}",
        b.name(),
        b.size_m[0],
        b.size_m[1],
        b.grid[0],
        b.grid[1],
        b.resolution_m,
        b.rooms.len(),
        b.doors.len(),
        b.room_graph_cycles,
        b.fairness.loops,
        b.dead_end_rooms.len(),
        b.free_area_m2,
        yaml.display()
    )
}

/// `world generate`: writes the building into `args.out` and returns its summary line.
pub fn generate_world(args: &GenerateArgs) -> Result<String> {
    let b = generate(&params(args.seed, args.style, args.size_m))?;
    let yaml = write_map_server(&b, &args.out, "map")?;
    Ok(summary_line(&b, &yaml))
}

/// The bench's generated worlds: `count` of them, world i with seed `seeds.start + i` and
/// style `styles[i % styles.len()]`, all of `size_m` when given.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratedSet {
    pub count: usize,
    pub seeds: Range<u64>,
    pub styles: Vec<Style>,
    pub size_m: Option<(f64, f64)>,
}

impl GeneratedSet {
    /// The parameters of each world, in order.
    pub fn params(&self) -> Result<Vec<GenParams>> {
        anyhow::ensure!(!self.styles.is_empty(), "--styles needs at least one style");
        let available = self.seeds.end.saturating_sub(self.seeds.start);
        anyhow::ensure!(
            self.count as u64 <= available,
            "--generated {} needs {} seeds, but --generated-seeds {}..{} has {available}; \
             widen the range",
            self.count,
            self.count,
            self.seeds.start,
            self.seeds.end
        );
        if self.seeds.start < TUNING_SEEDS.end && TUNING_SEEDS.start < self.seeds.end {
            eprintln!(
                "bench: --generated-seeds {}..{} overlaps the tuning seeds {}..{}: these are \
                 not evaluation results",
                self.seeds.start, self.seeds.end, TUNING_SEEDS.start, TUNING_SEEDS.end
            );
        }
        Ok((0..self.count)
            .map(|i| {
                params(
                    self.seeds.start + i as u64,
                    self.styles[i % self.styles.len()],
                    self.size_m,
                )
            })
            .collect())
    }
}

/// A world's name in the bench: `{style}-s{seed}`, with `-{W}x{H}m` when the size is
/// fixed (so the same seed at another size is another world).
pub fn bench_name(p: &GenParams) -> String {
    match p.size_m {
        Some((w, h)) => format!("{}-s{}-{w}x{h}m", p.style, p.seed),
        None => format!("{}-s{}", p.style, p.seed),
    }
}

/// A generated world ready for the bench.
#[derive(Debug, Clone)]
pub struct PreparedWorld {
    pub name: String,
    /// `<worlds>/<name>/<name>.yaml`, so the world's map name (and report) is `name`.
    pub yaml: PathBuf,
    /// Whether it was written now (else it was there from an earlier bench).
    pub created: bool,
}

/// Writes the world of `p` into `worlds/<name>/` unless it is there already (the bench is
/// resumable); a folder holding another world's `building.json` is an error, not reused.
pub fn ensure_generated(p: &GenParams, worlds: &Path) -> Result<PreparedWorld> {
    let name = bench_name(p);
    let dir = worlds.join(&name);
    let yaml = dir.join(format!("{name}.yaml"));
    let json = dir.join("building.json");
    if yaml.exists() && dir.join(format!("{name}.pgm")).exists() && json.exists() {
        check_same_world(p, &json)?;
        return Ok(PreparedWorld {
            name,
            yaml,
            created: false,
        });
    }
    let b = generate(p).with_context(|| format!("cannot generate world {name}"))?;
    write_map_server(&b, &dir, &name)?;
    Ok(PreparedWorld {
        name,
        yaml,
        created: true,
    })
}

/// Whether `building.json` was generated from `p` (seed, style, and the size when fixed).
fn check_same_world(p: &GenParams, json: &Path) -> Result<()> {
    let text =
        std::fs::read_to_string(json).with_context(|| format!("cannot read {}", json.display()))?;
    let b: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", json.display()))?;
    let had: GenParams = serde_json::from_value(b["params"].clone()).with_context(|| {
        format!(
            "{} has no generator params; remove its folder",
            json.display()
        )
    })?;
    let same_size = p.size_m.is_none() || had.size_m == p.size_m;
    anyhow::ensure!(
        had.seed == p.seed && had.style == p.style && same_size,
        "{} holds {} seed {} size {:?}, not the requested {} seed {} size {:?}; remove \
         that folder or choose another --out",
        json.display(),
        had.style,
        had.seed,
        had.size_m,
        p.style,
        p.seed,
        p.size_m
    );
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use clap::Parser;
    use world_server::world::World;

    #[test]
    fn world_generate_writes_a_loadable_map_and_a_summary() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("house");
        let cli = crate::cli::Cli::try_parse_from([
            "orchestrator",
            "world",
            "generate",
            "--seed",
            "7",
            "--style",
            "house",
            "--size-m",
            "12,10",
            "--out",
            out.to_str().unwrap(),
        ])
        .unwrap();
        let crate::cli::Cmd::World {
            cmd: crate::cli::WorldCmd::Generate(args),
        } = &cli.cmd
        else {
            panic!("parsed as {:?}", cli.cmd)
        };
        assert_eq!(args.style, Style::House);
        assert_eq!(args.size_m, Some((12.0, 10.0)));
        let line = generate_world(args).unwrap();
        assert!(line.starts_with("house-s7: 12 × 10 m"), "{line}");
        assert!(line.contains("rooms") && line.contains("doors") && line.contains("loops"));
        for f in ["map.yaml", "map.pgm", "building.json"] {
            assert!(out.join(f).exists(), "{f}");
        }
        let w = World::load_yaml(&out.join("map.yaml")).unwrap();
        assert_eq!((w.width, w.height), (240, 200));
        // The same flags again give the same bytes.
        let first = std::fs::read(out.join("map.pgm")).unwrap();
        generate_world(args).unwrap();
        assert_eq!(std::fs::read(out.join("map.pgm")).unwrap(), first);
        for bad in [
            vec!["--seed", "1", "--style", "castle"],
            vec!["--seed", "1", "--size-m", "5,5"],
        ] {
            let mut a = vec!["orchestrator", "world", "generate", "--out", "x"];
            a.extend(bad);
            assert!(crate::cli::Cli::try_parse_from(a).is_err());
        }
    }

    #[test]
    fn generated_set_cycles_styles_and_checks_the_seed_range() {
        let set = GeneratedSet {
            count: 3,
            seeds: parse_seed_range(DEFAULT_EVAL_SEEDS).unwrap(),
            styles: vec![Style::House, Style::Maze],
            size_m: Some((10.0, 12.0)),
        };
        let p = set.params().unwrap();
        let names: Vec<String> = p.iter().map(bench_name).collect();
        assert_eq!(
            names,
            [
                "house-s2000-10x12m",
                "maze-s2001-10x12m",
                "house-s2002-10x12m"
            ]
        );
        let too_many = GeneratedSet {
            count: 31,
            ..set.clone()
        };
        assert!(format!("{:#}", too_many.params().unwrap_err()).contains("widen"));
    }

    #[test]
    fn ensure_generated_writes_once_and_refuses_another_world() {
        let dir = tempfile::tempdir().unwrap();
        let p = params(3, Style::House, Some((10.0, 10.0)));
        let a = ensure_generated(&p, dir.path()).unwrap();
        assert!(a.created && a.yaml.ends_with("house-s3-10x10m/house-s3-10x10m.yaml"));
        let w = World::load_yaml(&a.yaml).unwrap();
        assert_eq!(w.name, "house-s3-10x10m");
        let b = ensure_generated(&p, dir.path()).unwrap();
        assert!(!b.created, "present: skipped");
        // Another world's building.json in the folder is not silently reused.
        let json = a.yaml.parent().unwrap().join("building.json");
        let text = std::fs::read_to_string(&json)
            .unwrap()
            .replace("\"seed\": 3", "\"seed\": 4");
        std::fs::write(&json, text).unwrap();
        assert!(ensure_generated(&p, dir.path()).is_err());
    }
}
