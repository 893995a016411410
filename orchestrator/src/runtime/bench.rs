//! `orchestrator bench`: the paper's Table I in one command (issue: reproduce Table I;
//! issue 12, item 6).
//!
//! Runs the matrix worlds × columns × trials, each a normal `orchestrator up` child (its
//! command line built from [`UpArgs`], the struct `up` itself parses) in its own run
//! directory. Worlds are built-in names, map YAML files and `--generated` buildings
//! (written once into `<out>/worlds/<name>/`, [`crate::runtime::worlds`]). A column is a
//! method with the stack `--protocol` gives it ([`crate::evaluation::tables::stacks`]).
//! Trial k uses seed [`EVAL_SEED_BASE`] + k (the tuning seeds are 1–3). Runs that
//! completed before with the same seed, stack and team (marked by a `.bench-complete`
//! file written after the run's report) are skipped, so an interrupted bench resumes where
//! it stopped; then the reports are aggregated ([`crate::evaluation::tables`]).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{Context, Result};
use ipc_types::config::{Localization, Mapping, Strategy};

use crate::evaluation::tables::stacks::{DEFAULT_METHODS, PAPER_METHODS};
use crate::evaluation::tables::{
    self, run_dir, world_label, BenchSummary, Column, Protocol, Stack, COMPLETE_MARK,
};
use crate::runtime::plan::{remove_dir_if_any, UpArgs};
use crate::runtime::worlds::{
    ensure_generated, parse_seed_range, parse_size, parse_style, GeneratedSet, DEFAULT_EVAL_SEEDS,
};
use world_server::generate::Style;

/// Trial k runs with seed `EVAL_SEED_BASE + k`: evaluation seeds 101, 102, …, apart from
/// the seeds 1–3 the methods were tuned with.
pub const EVAL_SEED_BASE: u64 = 100;

/// The flags of `orchestrator bench`.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct BenchCli {
    /// Comma-separated built-in worlds or map YAML files (a `map.yaml` is named after its
    /// folder). Default bookstore,small-house — or none when --generated is given.
    #[arg(long, value_delimiter = ',')]
    pub worlds: Option<Vec<String>>,
    /// Also run N generated buildings, written once into <out>/worlds/<name>/ (reused when
    /// present, so the bench stays resumable).
    #[arg(long, default_value_t = 0)]
    pub generated: usize,
    /// Generator seeds of the generated worlds, "A..B" (B excluded) or "A..=B": world i
    /// gets seed A + i. The default is the evaluation set; 1000..1020 is the tuning set.
    #[arg(long = "generated-seeds", default_value = DEFAULT_EVAL_SEEDS, value_parser = parse_seed_range)]
    pub generated_seeds: std::ops::Range<u64>,
    /// Comma-separated styles of the generated worlds, cycled: world i gets style
    /// i mod the list's length (house, office, warehouse, maze, mixed, narrow-door).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "house,office,warehouse,maze,mixed",
        value_parser = parse_style
    )]
    pub styles: Vec<Style>,
    /// Size "W,H" (m) of every generated world; default: each drawn from its seed.
    #[arg(long = "size-m", value_parser = parse_size)]
    pub size_m: Option<(f64, f64)>,
    /// Comma-separated methods (strategies); ones this build lacks are shown as missing.
    /// Default seal,nearest-frontier,voronoi,rrt,mmpf,utility (paper: seal,rrt,voronoi).
    #[arg(long, value_delimiter = ',')]
    pub methods: Option<Vec<String>>,
    /// same-stack: every method with --localization and --mapping (default seal, gp);
    /// paper: each method with the paper's stack (SEAL seal/seal/gp, SLAM+RRT
    /// rrt/slam-known-start/log-odds, DRL stand-in voronoi/slam-known-start/log-odds).
    #[arg(long, default_value = "same-stack")]
    pub protocol: Protocol,
    /// Localization of every method (same-stack only; default seal).
    #[arg(long)]
    pub localization: Option<String>,
    /// Mapping of every method (same-stack only; default gp).
    #[arg(long)]
    pub mapping: Option<String>,
    /// Trials per world and method; trial k runs with seed 100 + k (evaluation seeds).
    #[arg(long, default_value_t = 5)]
    pub trials: u32,
    /// Robots per run.
    #[arg(long, default_value_t = 3)]
    pub robots: usize,
    /// Simulated-time bound of every run (s).
    #[arg(long, default_value_t = 1800.0)]
    pub max_sim_time: f64,
    /// Output folder: runs/, worlds/, figures/, table.{md,csv,json}, runs.csv.
    #[arg(long, default_value = "bench")]
    pub out: PathBuf,
    /// Only rebuild the tables from the runs already in this folder.
    #[arg(long)]
    pub summarize: Option<PathBuf>,
    /// Scale bench instead of Table I: comma-separated team sizes (e.g. 1,3,6,12,24,32),
    /// one run each of the first world and column (seed 101), into <out>/scale/; writes
    /// scale.{md,csv} and scale.png (issue 15).
    #[arg(long, value_delimiter = ',')]
    pub scale: Option<Vec<usize>>,
}

impl BenchCli {
    /// The columns the flags ask for.
    pub fn columns(&self) -> Result<Vec<Column>> {
        let default: &[&str] = match self.protocol {
            Protocol::SameStack => DEFAULT_METHODS,
            Protocol::Paper => PAPER_METHODS,
        };
        let methods: Vec<String> = match &self.methods {
            Some(m) => m.clone(),
            None => default.iter().map(|s| s.to_string()).collect(),
        };
        tables::stacks::columns(
            self.protocol,
            &methods,
            self.localization.as_deref(),
            self.mapping.as_deref(),
        )
        .map_err(anyhow::Error::msg)
    }

    /// What to run.
    pub fn resolve(&self) -> Result<BenchArgs> {
        let worlds = match &self.worlds {
            Some(w) => w.clone(),
            None if self.generated > 0 => Vec::new(),
            None => vec!["bookstore".into(), "small-house".into()],
        };
        Ok(BenchArgs {
            worlds,
            generated: (self.generated > 0).then(|| GeneratedSet {
                count: self.generated,
                seeds: self.generated_seeds.clone(),
                styles: self.styles.clone(),
                size_m: self.size_m,
            }),
            columns: self.columns()?,
            trials: self.trials,
            robots: self.robots,
            out: self.out.clone(),
            max_sim_time_s: self.max_sim_time,
        })
    }

    /// `bench`: runs the matrix (or only summarizes a folder) and returns the tables.
    pub fn run(&self) -> Result<BenchSummary> {
        match &self.summarize {
            Some(dir) => tables::summarize(dir, &self.columns()?),
            None => bench(&self.resolve()?),
        }
    }
}

/// What `bench` is asked to do.
#[derive(Debug, Clone)]
pub struct BenchArgs {
    /// Built-in world names and map YAML files.
    pub worlds: Vec<String>,
    /// Generated worlds run after `worlds`.
    pub generated: Option<GeneratedSet>,
    /// The columns (methods with their stacks).
    pub columns: Vec<Column>,
    pub trials: u32,
    pub robots: usize,
    pub out: PathBuf,
    pub max_sim_time_s: f64,
}

/// One world of the matrix.
pub(crate) struct BenchWorld {
    /// Folder and table name.
    pub(crate) label: String,
    /// A built-in name, or `None` with `map`.
    builtin: Option<String>,
    map: Option<PathBuf>,
}

/// The stack of a column as the modes `up` takes; `None` when this build lacks one.
fn modes(stack: &Stack) -> Option<(Strategy, Localization, Mapping)> {
    Some((
        stack.strategy.parse().ok()?,
        stack.localization.parse().ok()?,
        stack.mapping.parse().ok()?,
    ))
}

/// The seed of trial `k`.
pub fn trial_seed(k: u32) -> u64 {
    EVAL_SEED_BASE + u64::from(k)
}

/// The `--worlds` entries, then the generated worlds (written now when absent).
pub(crate) fn bench_worlds(args: &BenchArgs) -> Result<Vec<BenchWorld>> {
    let mut out: Vec<BenchWorld> = args
        .worlds
        .iter()
        .map(|w| {
            let is_map = Path::new(w)
                .extension()
                .is_some_and(|e| e == "yaml" || e == "yml");
            BenchWorld {
                label: world_label(w),
                builtin: (!is_map).then(|| w.clone()),
                map: is_map.then(|| PathBuf::from(w)),
            }
        })
        .collect();
    if let Some(set) = &args.generated {
        let dir = args.out.join("worlds");
        for p in set.params()? {
            let g = ensure_generated(&p, &dir)?;
            eprintln!(
                "bench: world {} {}",
                g.name,
                if g.created {
                    "generated"
                } else {
                    "present, reused"
                }
            );
            out.push(BenchWorld {
                label: g.name,
                builtin: None,
                map: Some(g.yaml),
            });
        }
    }
    for (i, w) in out.iter().enumerate() {
        anyhow::ensure!(
            !out[..i].iter().any(|o| o.label == w.label),
            "two worlds of the bench are both named {:?}; give map files distinct names",
            w.label
        );
    }
    anyhow::ensure!(
        !out.is_empty(),
        "the bench has no world; give --worlds or --generated"
    );
    Ok(out)
}

/// Runs the matrix (skipping completed runs), then writes the tables.
pub fn bench(args: &BenchArgs) -> Result<BenchSummary> {
    anyhow::ensure!(args.trials >= 1, "--trials must be at least 1");
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let exe = std::env::current_exe().context("cannot locate the orchestrator executable")?;
    for c in args.columns.iter().filter(|c| modes(&c.stack).is_none()) {
        eprintln!(
            "bench: method {} is not implemented in this build; shown as missing",
            c.label()
        );
    }
    let worlds = bench_worlds(args)?;
    let runnable: Vec<&Column> = args
        .columns
        .iter()
        .filter(|c| modes(&c.stack).is_some())
        .collect();
    let todo: Vec<(&BenchWorld, &Column, u32)> = worlds
        .iter()
        .flat_map(|w| {
            runnable
                .iter()
                .flat_map(move |c| (1..=args.trials).map(move |k| (w, *c, k)))
        })
        .collect();
    let total = todo.len();
    let started = Instant::now();
    let mut ran = 0usize;
    for (i, (world, column, k)) in todo.iter().enumerate() {
        let dir = run_dir(&args.out, &world.label, &column.stack, *k);
        let label = format!(
            "[{}/{total}] {} {} trial {k}",
            i + 1,
            world.label,
            column.label()
        );
        let up = trial_args(args, world, &column.stack, *k, &dir)?;
        if completed_before(&dir, &up) {
            eprintln!("{label}: done before, skipped");
            continue;
        }
        let t0 = Instant::now();
        let summary = run_trial(&exe, &up, &dir, &label)?;
        ran += 1;
        let left = total - (i + 1);
        let eta = started.elapsed().as_secs_f64() / ran as f64 * left as f64;
        eprintln!(
            "{label}: {summary} ({:.0} s wall; about {:.0} s left)",
            t0.elapsed().as_secs_f64(),
            eta
        );
    }
    tables::summarize(&args.out, &args.columns)
}

/// The `up` of one trial: the bench's team, the column's stack, seed of trial `k`, the
/// time bound, quiet, into its own folder; every other flag at its default.
pub(crate) fn trial_args(
    args: &BenchArgs,
    world: &BenchWorld,
    stack: &Stack,
    k: u32,
    dir: &Path,
) -> Result<UpArgs> {
    let (strategy, localization, mapping) =
        modes(stack).with_context(|| format!("{stack} is not implemented in this build"))?;
    let mut up = UpArgs::defaults()?;
    up.robots = args.robots;
    match (&world.map, &world.builtin) {
        (Some(m), _) => up.map = Some(m.clone()),
        (None, Some(b)) => up.world = b.clone(),
        (None, None) => anyhow::bail!("world {} has neither a name nor a map", world.label),
    }
    up.strategy = strategy;
    up.localization = localization;
    up.mapping = mapping;
    up.seed = trial_seed(k);
    up.max_sim_time_s = args.max_sim_time_s;
    up.quiet = true;
    up.out = Some(dir.to_path_buf());
    Ok(up)
}

/// Whether `dir` holds a completed run of exactly this trial: its mark, a report of the
/// same seed, stack and team size, and a config of the same map and time bound (a folder
/// from a bench with other seeds or another --max-sim-time is run again).
pub(crate) fn completed_before(dir: &Path, up: &UpArgs) -> bool {
    if !dir.join(COMPLETE_MARK).exists() {
        return false;
    }
    let read = |name: &str| {
        std::fs::read_to_string(dir.join(name))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
    };
    let (Some(r), Some(config)) = (read("report.json"), read("config.json")) else {
        return false;
    };
    let run = &r["run"];
    let map = up.map.as_ref().map(|p| p.display().to_string());
    run["seed"].as_u64() == Some(up.seed)
        && run["robots"].as_u64() == Some(up.robots as u64)
        && run["strategy"].as_str() == Some(up.strategy.as_str())
        && run["localization"].as_str() == Some(up.localization.as_str())
        && run["mapping"].as_str() == Some(up.mapping.as_str())
        && config["max_sim_time_s"].as_f64() == Some(up.max_sim_time_s)
        && config["map"].as_str() == map.as_deref()
}

/// Runs one `orchestrator up` child into `dir` (emptied first: a half-written directory of
/// an interrupted bench is started again) and marks it complete once it has a report.
/// Returns a one-line summary.
pub(crate) fn run_trial(exe: &Path, up: &UpArgs, dir: &Path, label: &str) -> Result<String> {
    remove_dir_if_any(dir)?;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let out = Command::new(exe)
        .arg("up")
        .args(up.to_args())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .with_context(|| format!("cannot run {label}"))?;
    if ipc_types::transport::termination_requested() {
        // The run saw the same Ctrl-C: its report is of an interrupted run.
        remove_dir_if_any(dir)?;
        anyhow::bail!("bench interrupted; run the same command again to resume");
    }
    if dir.join("report.json").exists() {
        std::fs::write(dir.join(COMPLETE_MARK), b"")
            .with_context(|| format!("cannot mark {} complete", dir.display()))?;
    }
    let report = std::fs::read_to_string(dir.join("report.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    Ok(match report {
        Some(r) => format!(
            "explored {:.1} %, mapping time {}, {} m",
            r["team"]["explored_fraction"].as_f64().unwrap_or(f64::NAN) * 100.0,
            r["team"]["mapping_time_s"]
                .as_f64()
                .map_or("—".to_string(), |t| format!("{t:.0} s")),
            r["team"]["total_distance_m"]
                .as_f64()
                .map_or("—".to_string(), |d| format!("{d:.0}"))
        ),
        None => format!(
            "no report ({})",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        ),
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn evaluation_seeds_are_not_the_tuning_seeds() {
        assert_eq!(trial_seed(1), 101);
        assert!((1..=50).all(|k| trial_seed(k) > 3));
    }

    #[test]
    fn trial_args_carry_the_columns_stack_and_seed() {
        let args = BenchArgs {
            worlds: vec!["bookstore".into()],
            generated: None,
            columns: vec![],
            trials: 1,
            robots: 2,
            out: "b".into(),
            max_sim_time_s: 60.0,
        };
        let w = BenchWorld {
            label: "m".into(),
            builtin: None,
            map: Some("/x/m.yaml".into()),
        };
        let s = Stack::new("rrt", "slam-known-start", "log-odds");
        let up = trial_args(&args, &w, &s, 2, Path::new("d")).unwrap();
        assert_eq!(up.seed, 102);
        assert_eq!(up.strategy, Strategy::Rrt);
        assert_eq!(up.localization, Localization::SlamKnownStart);
        assert_eq!(up.mapping, Mapping::LogOdds);
        assert_eq!(up.map.as_deref(), Some(Path::new("/x/m.yaml")));
        assert!(trial_args(
            &args,
            &w,
            &Stack::new("learned-drl", "seal", "gp"),
            1,
            Path::new("d")
        )
        .is_err());
    }
}
