//! Table I of a bench (issue: reproduce Table I; issue 12, item 6): the bench folder's
//! layout (`<out>/runs/<world>/<strategy>/<localization>/<mapping>/trial-<k>/`), and the
//! aggregation of every `report.json` found there into `table.md`, `table.csv`,
//! `table.json` and `runs.csv`, plus the bench figures.
//!
//! * [`stacks`]: a column is one (strategy, localization, mapping) stack — runs of
//!   different stacks in one folder are never pooled — and `--protocol` gives each method
//!   its stack;
//! * [`rows`]: Table I's rows, then every other metric the reports carry (read
//!   generically: absent stays absent), cells = mean ± std over trials (and worlds), the
//!   best cell of a ranked row marked `*`;
//! * [`generated`]: the summary over all generated worlds with the paired comparison
//!   against the first column;
//! * [`render`]: markdown and CSV.
//!
//! One table covers all worlds, one each world. Methods this build does not implement are
//! listed as missing, never filled in. Running the matrix is [`crate::runtime::bench`].

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use world_server::world::World;

use crate::evaluation::maps::render_ground_truth;
use crate::evaluation::plots::{write_bench_figures, BenchSeries};
use crate::evaluation::ssim::{reference_points, SsimReferences};

pub mod generated;
pub mod render;
pub mod rows;
pub mod stacks;

pub use generated::{GeneratedSummary, GeneratedWorld};
pub use render::{render_csv, render_markdown, render_runs_csv};
pub use rows::{Better, Cell, TableRow};
pub use stacks::{Column, Protocol, Stack};

/// Label of the paper column (the order of the values in each row's paper cell).
pub const PAPER_COLUMN: &str = "paper: SEAL / SLAM+RRT / DRL (Table I)";

/// One table: rows × columns.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Table {
    pub title: String,
    pub columns: Vec<Column>,
    /// Labels of the columns this build cannot run.
    pub missing: Vec<String>,
    pub rows: Vec<TableRow>,
    /// For a one-world table: what the Map SSIM gives this world's ground truth for an
    /// empty, a one-cell-off and a 0.1 m-grid map (the scale the row is read against).
    #[serde(default)]
    pub ssim_references: Option<SsimReferences>,
}

/// Everything a bench folder aggregates to (`table.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchSummary {
    /// All worlds first, then one per world.
    pub tables: Vec<Table>,
    /// Over the generated worlds, when the bench has any.
    pub generated: Option<GeneratedSummary>,
    /// Which seeds the runs used, and a warning when some are tuning seeds.
    #[serde(default)]
    pub notes: Vec<String>,
}

/// Run seeds the methods were tuned with on the built-in worlds (bookstore, small-house).
pub const TUNING_RUN_SEEDS: std::ops::RangeInclusive<u64> = 1..=3;
/// Generator seeds of the tuning worlds.
pub const TUNING_WORLD_SEEDS: std::ops::Range<u64> = 1000..1020;

/// `a–b` runs of consecutive numbers, e.g. `101–105, 200`.
fn ranges(v: &BTreeSet<u64>) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut it = v.iter().copied().peekable();
    while let Some(a) = it.next() {
        let mut b = a;
        while it.peek() == Some(&(b + 1)) {
            b += 1;
            it.next();
        }
        out.push(if a == b {
            a.to_string()
        } else {
            format!("{a}–{b}")
        });
    }
    out.join(", ")
}

/// The seeds the runs used, and whether any is a tuning seed (results on those are not
/// evaluation results).
fn seed_notes(runs: &[FoundRun]) -> Vec<String> {
    let run_seeds: BTreeSet<u64> = runs
        .iter()
        .filter_map(|r| r.report["run"]["seed"].as_u64())
        .collect();
    let world_seeds: BTreeSet<u64> = runs
        .iter()
        .filter_map(|r| r.generated.as_ref().map(|g| g.seed))
        .collect();
    let mut notes = Vec::new();
    if !run_seeds.is_empty() {
        notes.push(format!("Run seeds: {}.", ranges(&run_seeds)));
    }
    if !world_seeds.is_empty() {
        notes.push(format!(
            "Generated worlds' generator seeds: {}.",
            ranges(&world_seeds)
        ));
    }
    let tuning_runs = runs.iter().any(|r| {
        r.generated.is_none()
            && r.report["run"]["seed"]
                .as_u64()
                .is_some_and(|s| TUNING_RUN_SEEDS.contains(&s))
    });
    if tuning_runs || world_seeds.iter().any(|s| TUNING_WORLD_SEEDS.contains(s)) {
        notes.push(format!(
            "Warning: some runs use tuning seeds (run seeds {}–{} on built-in or map-file \
             worlds, or generator seeds {}–{}): those are not evaluation results.",
            TUNING_RUN_SEEDS.start(),
            TUNING_RUN_SEEDS.end(),
            TUNING_WORLD_SEEDS.start,
            TUNING_WORLD_SEEDS.end - 1
        ));
    }
    notes
}

/// A run found on disk.
#[derive(Debug, Clone)]
pub struct FoundRun {
    /// The world's label ([`world_label`] of its map, else the report's world).
    pub world: String,
    pub stack: Stack,
    /// The report.json.
    pub path: PathBuf,
    pub report: serde_json::Value,
    /// The map file the run used (`config.json` `map`), if not a built-in world.
    pub map: Option<PathBuf>,
    /// The generator's description of the world, when its map has a `building.json`.
    pub generated: Option<GeneratedWorld>,
}

/// Written into a run directory once its run ended on its own (finished or not).
pub const COMPLETE_MARK: &str = ".bench-complete";

/// Name of a world in paths and tables: a built-in's name, a map file's stem — or, for a
/// file named `map.yaml` (the layout of `worlds/<name>/map.yaml` and of `orchestrator
/// world generate`), its folder's name.
pub fn world_label(world: &str) -> String {
    let p = Path::new(world);
    if !p.extension().is_some_and(|e| e == "yaml" || e == "yml") {
        return world.to_string();
    }
    let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned());
    let folder = p
        .parent()
        .and_then(Path::file_name)
        .map(|s| s.to_string_lossy().into_owned());
    match (stem, folder) {
        (Some(s), Some(f)) if s == "map" => f,
        (Some(s), _) => s,
        _ => world.to_string(),
    }
}

/// Folder of one run of the matrix.
pub fn run_dir(out: &Path, world: &str, stack: &Stack, trial: u32) -> PathBuf {
    out.join("runs")
        .join(world)
        .join(&stack.strategy)
        .join(&stack.localization)
        .join(&stack.mapping)
        .join(format!("trial-{trial}"))
}

/// The generator's description of the world of a map, from the `building.json` next to it.
pub fn generated_world(map: &Path) -> Option<GeneratedWorld> {
    let text = std::fs::read_to_string(map.parent()?.join("building.json")).ok()?;
    let b: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some(GeneratedWorld {
        name: world_label(&map.to_string_lossy()),
        style: b["params"]["style"].as_str()?.to_string(),
        seed: b["params"]["seed"].as_u64()?,
    })
}

/// Every report.json below `dir/runs` (with its run folder's config.json, when there).
pub fn find_runs(dir: &Path) -> Vec<FoundRun> {
    fn walk(p: &Path, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(p) else { return };
        let mut entries: Vec<PathBuf> = rd.flatten().map(|e| e.path()).collect();
        entries.sort();
        for e in entries {
            if e.is_dir() {
                walk(&e, out);
            } else if e.file_name().is_some_and(|n| n == "report.json") {
                out.push(e);
            }
        }
    }
    let mut files = Vec::new();
    walk(&dir.join("runs"), &mut files);
    files
        .into_iter()
        .filter_map(|path| {
            let report: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&path).ok()?).ok()?;
            let config: Option<serde_json::Value> = path
                .parent()
                .and_then(|d| std::fs::read_to_string(d.join("config.json")).ok())
                .and_then(|t| serde_json::from_str(&t).ok());
            let map = config
                .as_ref()
                .and_then(|c| c["map"].as_str())
                .map(PathBuf::from);
            let world = match &map {
                Some(m) => world_label(&m.to_string_lossy()),
                None => report["run"]["world"].as_str()?.to_string(),
            };
            Some(FoundRun {
                world,
                stack: Stack::of_report(&report)?,
                generated: map.as_deref().and_then(generated_world),
                map,
                path,
                report,
            })
        })
        .collect()
}

/// Builds one table of the given rows from the runs of the given columns.
pub fn build_table(
    title: &str,
    metrics: &[rows::Metric],
    columns: &[Column],
    runs: &[&FoundRun],
) -> Table {
    Table {
        title: title.to_string(),
        columns: columns.to_vec(),
        missing: columns
            .iter()
            .filter(|c| !c.stack.implemented())
            .map(Column::label)
            .collect(),
        rows: metrics
            .iter()
            .map(|m| rows::row(m, columns, runs))
            .collect(),
        ssim_references: None,
    }
}

/// The requested columns, then one per other stack found among the runs (never pooled
/// into a requested column of the same strategy).
pub fn all_columns(requested: &[Column], runs: &[FoundRun]) -> Vec<Column> {
    let mut columns = requested.to_vec();
    let found: BTreeSet<&Stack> = runs.iter().map(|r| &r.stack).collect();
    for s in found {
        if !columns.iter().any(|c| &c.stack == s) {
            columns.push(Column::of_stack(s.clone()));
        }
    }
    columns
}

/// The world runs of one world label ran in: their map file, else the built-in world of
/// that name; `None` when neither loads.
fn world_of_runs(label: &str, runs: &[&FoundRun]) -> Option<World> {
    match runs.iter().find_map(|r| r.map.as_ref()) {
        Some(p) => World::load_yaml(p).ok(),
        None => World::builtin(label).ok(),
    }
}

/// Aggregates every run under `dir/runs` and writes `table.{md,csv,json}` and `runs.csv`
/// into `dir`, and the figures into `dir/figures`.
pub fn summarize(dir: &Path, requested: &[Column]) -> Result<BenchSummary> {
    let runs = find_runs(dir);
    let columns = all_columns(requested, &runs);
    let all: Vec<&FoundRun> = runs.iter().collect();
    let metrics = rows::rows_for(&all);
    let mut worlds: BTreeMap<&str, Vec<&FoundRun>> = BTreeMap::new();
    for r in &runs {
        worlds.entry(r.world.as_str()).or_default().push(r);
    }
    let mut tables = vec![build_table(
        &format!(
            "All worlds ({})",
            worlds.keys().copied().collect::<Vec<_>>().join(", ")
        ),
        &metrics,
        &columns,
        &all,
    )];
    for (w, rs) in &worlds {
        let world = world_of_runs(w, rs);
        let mut t = build_table(w, &metrics, &columns, rs);
        t.ssim_references = world
            .as_ref()
            .and_then(|world| reference_points(&render_ground_truth(world)).ok());
        tables.push(t);
        let series: Vec<BenchSeries> = columns
            .iter()
            .map(|c| {
                let mut dirs: Vec<PathBuf> = rs
                    .iter()
                    .filter(|r| r.stack == c.stack)
                    .filter_map(|r| r.path.parent().map(Path::to_path_buf))
                    .collect();
                dirs.sort();
                BenchSeries {
                    label: c.label(),
                    slug: c.stack.slug(),
                    runs: dirs,
                }
            })
            .filter(|s| !s.runs.is_empty())
            .collect();
        if let Err(e) = write_bench_figures(dir, w, world.as_ref(), &series) {
            eprintln!("bench: cannot draw the figures of {w}: {e:#}");
        }
    }
    let summary = BenchSummary {
        tables,
        generated: generated::generated_summary(&columns, &all),
        notes: seed_notes(&runs),
    };
    let write = |name: &str, bytes: Vec<u8>| {
        let p = dir.join(name);
        std::fs::write(&p, bytes).with_context(|| format!("cannot write {}", p.display()))
    };
    write("table.md", render_markdown(&summary).into_bytes())?;
    write("table.csv", render_csv(&summary.tables).into_bytes())?;
    write("table.json", serde_json::to_vec_pretty(&summary)?)?;
    write("runs.csv", render_runs_csv(&columns, &all).into_bytes())?;
    Ok(summary)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn report(
        world: &str,
        stack: &Stack,
        time: f64,
        explored: f64,
        ate: Option<f64>,
    ) -> serde_json::Value {
        serde_json::json!({
            "run": {"world": world, "strategy": stack.strategy, "localization": stack.localization,
                    "mapping": stack.mapping, "seed": 101, "finished": true},
            "team": {"mapping_time_s": time, "total_distance_m": 100.0, "explored_fraction": explored,
                     "map_ssim": null, "ate_m": ate, "ale_m": null, "collisions": 2},
            "agents": [{"cpu_percent_realtime": 2.0, "peak_rss_mb": 14.0, "bytes_sent": 1_000_000},
                       {"cpu_percent_realtime": 4.0, "peak_rss_mb": 16.0, "bytes_sent": 3_000_000}]
        })
    }

    fn write(dir: &Path, world: &str, stack: &Stack, trial: u32, r: &serde_json::Value) -> PathBuf {
        let d = run_dir(dir, world, stack, trial);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("report.json"), serde_json::to_vec(r).unwrap()).unwrap();
        d
    }

    fn col(s: &Stack) -> Column {
        Column::of_stack(s.clone())
    }

    #[test]
    fn aggregation_means_stds_best_and_missing() {
        let dir = tempfile::tempdir().unwrap();
        let nf = Stack::new("nearest-frontier", "known-start", "log-odds");
        write(
            dir.path(),
            "bookstore",
            &nf,
            1,
            &report("bookstore", &nf, 300.0, 0.9, Some(0.5)),
        );
        write(
            dir.path(),
            "bookstore",
            &nf,
            2,
            &report("bookstore", &nf, 500.0, 1.0, None),
        );
        // "learned-drl": Hu et al.'s learned controller, which this build does not have.
        let drl = Stack::new("learned-drl", "known-start", "log-odds");
        let s = summarize(dir.path(), &[col(&drl), col(&nf)]).unwrap();
        assert_eq!(s.tables.len(), 2, "overall + one world");
        assert!(s.generated.is_none(), "no generated world");
        let t = &s.tables[0];
        assert_eq!(t.missing, vec![drl.to_string()]);
        let time = &t.rows[0];
        assert_eq!(time.cells[0].runs, 0);
        assert_eq!(time.cells[1].mean, Some(400.0));
        assert_eq!(time.cells[1].std, Some(100.0));
        assert!(!time.cells[1].best, "a single contender is not marked best");
        let explored = &t.rows[2];
        assert!((explored.cells[1].mean.unwrap() - 95.0).abs() < 1e-9);
        let ate = &t.rows[4];
        assert_eq!(ate.name, "ATE");
        assert_eq!((ate.cells[1].n, ate.cells[1].runs), (1, 2));
        let ssim = &t.rows[3];
        assert_eq!(ssim.cells[1].mean, None);
        let comm = t.rows.iter().find(|r| r.name == "Communication").unwrap();
        assert_eq!(comm.cells[1].mean, Some(2.0));
        // A team metric beyond Table I that the reports carry gets its row.
        let coll = t.rows.iter().find(|r| r.name == "Collisions").unwrap();
        assert_eq!(coll.cells[1].mean, Some(2.0));
        let md = std::fs::read_to_string(dir.path().join("table.md")).unwrap();
        assert!(md.contains("missing") && md.contains("400 ± 100") && md.contains(PAPER_COLUMN));
        assert!(md.contains("0.50 ± 0.00 (1/2 runs)"));
        assert!(
            md.contains("| nearest-frontier / known-start / log-odds |"),
            "{md}"
        );
        for f in ["table.csv", "table.json", "runs.csv"] {
            assert!(dir.path().join(f).exists(), "{f}");
        }
    }

    #[test]
    fn two_stacks_in_one_folder_are_two_columns() {
        let dir = tempfile::tempdir().unwrap();
        let gp = Stack::new("rrt", "seal", "gp");
        let lo = Stack::new("rrt", "slam-known-start", "log-odds");
        write(dir.path(), "w", &gp, 1, &report("w", &gp, 100.0, 0.9, None));
        write(dir.path(), "w", &lo, 1, &report("w", &lo, 300.0, 0.8, None));
        // Only the gp stack was asked for: the other stack's run gets its own column.
        let s = summarize(dir.path(), &[col(&gp)]).unwrap();
        let t = &s.tables[0];
        assert_eq!(t.columns.len(), 2);
        assert_eq!(t.columns[0].stack, gp);
        assert_eq!(t.columns[1].stack, lo);
        let time = &t.rows[0];
        assert_eq!((time.cells[0].mean, time.cells[0].runs), (Some(100.0), 1));
        assert_eq!((time.cells[1].mean, time.cells[1].runs), (Some(300.0), 1));
        assert!(time.cells[0].best, "shorter mapping time wins");
        let coll = t.rows.iter().find(|r| r.name == "Collisions").unwrap();
        assert!(coll.cells.iter().all(|c| !c.best), "a tie has no best");
        let md = render_markdown(&s);
        assert!(
            md.contains("| rrt / seal / gp | rrt / slam-known-start / log-odds |"),
            "{md}"
        );
        let csv = std::fs::read_to_string(dir.path().join("runs.csv")).unwrap();
        assert_eq!(csv.lines().count(), 3, "{csv}");
    }

    #[test]
    fn best_follows_the_direction_of_the_row() {
        let (a_s, b_s) = (
            Stack::new("nearest-frontier", "seal", "gp"),
            Stack::new("other", "seal", "gp"),
        );
        let run = |s: &Stack, time, explored| FoundRun {
            world: "w".into(),
            stack: s.clone(),
            path: "a".into(),
            report: report("w", s, time, explored, None),
            map: None,
            generated: None,
        };
        let (a, b) = (run(&a_s, 300.0, 0.9), run(&b_s, 200.0, 0.8));
        let metrics = rows::rows_for(&[&a, &b]);
        let t = build_table("w", &metrics, &[col(&a_s), col(&b_s)], &[&a, &b]);
        assert!(t.rows[0].cells[1].best, "shorter mapping time wins");
        assert!(t.rows[2].cells[0].best, "larger explored area wins");
    }

    #[test]
    fn new_metrics_are_rows_only_when_present() {
        let s = Stack::new("seal", "seal", "gp");
        let mut r = report("w", &s, 100.0, 0.9, None);
        r["team"]["wall_f1"] = serde_json::json!(0.8);
        r["team"]["region_goal_share"] = serde_json::json!(0.25);
        r["team"]["brand_new_metric"] = serde_json::json!(3.5);
        r["agents"][0]["goal_sources"] = serde_json::json!({"frontier": 3, "region": 1});
        r["agents"][1]["goal_sources"] = serde_json::json!({"frontier": 2, "region": 0});
        let run = FoundRun {
            world: "w".into(),
            stack: s.clone(),
            path: "a".into(),
            report: r,
            map: None,
            generated: None,
        };
        let metrics = rows::rows_for(&[&run]);
        let names: Vec<&str> = metrics.iter().map(|m| m.name.as_str()).collect();
        assert!(names.contains(&"Wall F1 (0.10 m)") && names.contains(&"Region-goal share"));
        assert!(names.contains(&"team.brand_new_metric"));
        assert!(
            !names.iter().any(|n| n.starts_with("Wall error")),
            "absent stays absent"
        );
        let t = build_table("w", &metrics, &[col(&s)], &[&run]);
        let get = |n: &str| t.rows.iter().find(|r| r.name == n).unwrap().cells[0].mean;
        assert_eq!(get("Goals from frontier"), Some(5.0));
        assert_eq!(get("Goals from region"), Some(1.0));
        assert_eq!(get("team.brand_new_metric"), Some(3.5));
    }

    #[test]
    fn seed_notes_name_the_seeds_and_warn_about_tuning_seeds() {
        let s = Stack::new("seal", "seal", "gp");
        let run = |seed: u64| {
            let mut r = report("w", &s, 1.0, 1.0, None);
            r["run"]["seed"] = serde_json::json!(seed);
            FoundRun {
                world: "w".into(),
                stack: s.clone(),
                path: "a".into(),
                report: r,
                map: None,
                generated: None,
            }
        };
        let notes = seed_notes(&[run(101), run(102), run(103), run(105)]);
        assert_eq!(notes, vec!["Run seeds: 101–103, 105.".to_string()]);
        let notes = seed_notes(&[run(2), run(101)]);
        assert!(notes[1].starts_with("Warning"), "{notes:?}");
    }

    #[test]
    fn world_labels() {
        assert_eq!(world_label("bookstore"), "bookstore");
        assert_eq!(world_label("/m/two-rooms.yaml"), "two-rooms");
        assert_eq!(world_label("/b/worlds/office-s7/map.yaml"), "office-s7");
    }
}
