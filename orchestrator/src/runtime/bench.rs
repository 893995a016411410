//! `orchestrator bench`: the paper's Table I in one command (issue: reproduce Table I).
//!
//! Runs the matrix worlds × methods × trials, each a normal `orchestrator up` child (its
//! command line built from [`UpArgs`], the struct `up` itself parses) in its own run
//! directory (trial k uses seed k), skipping runs that completed before (marked by a
//! `.bench-complete` file written after the run's report; an interrupted bench resumes where
//! it stopped), then aggregates the reports ([`crate::evaluation::tables`]).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{Context, Result};
use ipc_types::config::{Localization, Strategy};

use crate::evaluation::tables::{self, implemented, run_dir, world_label, Table, COMPLETE_MARK};
use crate::runtime::plan::{remove_dir_if_any, UpArgs};

/// What `bench` is asked to do.
#[derive(Debug, Clone)]
pub struct BenchArgs {
    pub worlds: Vec<String>,
    pub methods: Vec<String>,
    pub localization: String,
    pub trials: u32,
    pub robots: usize,
    pub out: PathBuf,
    pub max_sim_time_s: f64,
}

/// One run of the matrix.
struct Trial<'a> {
    world: &'a str,
    method: &'a str,
    strategy: Strategy,
    trial: u32,
}

/// Runs the matrix (skipping finished runs), then writes the tables.
pub fn bench(args: &BenchArgs) -> Result<Vec<Table>> {
    anyhow::ensure!(args.trials >= 1, "--trials must be at least 1");
    let localization = args
        .localization
        .parse::<Localization>()
        .map_err(|e| anyhow::anyhow!("--localization: {e}"))?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let exe = std::env::current_exe().context("cannot locate the orchestrator executable")?;
    let todo: Vec<Trial> = args
        .worlds
        .iter()
        .flat_map(|w| {
            args.methods
                .iter()
                .filter_map(|m| m.parse::<Strategy>().ok().map(|s| (m, s)))
                .flat_map(move |(m, strategy)| {
                    (1..=args.trials).map(move |trial| Trial {
                        world: w,
                        method: m,
                        strategy,
                        trial,
                    })
                })
        })
        .collect();
    for m in args.methods.iter().filter(|m| !implemented(m)) {
        eprintln!("bench: method {m:?} is not implemented in this build; shown as missing");
    }
    let total = todo.len();
    let started = Instant::now();
    for (i, t) in todo.iter().enumerate() {
        let dir = run_dir(
            &args.out,
            &world_label(t.world),
            t.method,
            &args.localization,
            t.trial,
        );
        let label = format!(
            "[{}/{total}] {} {} trial {}",
            i + 1,
            t.world,
            t.method,
            t.trial
        );
        if dir.join(COMPLETE_MARK).exists() {
            eprintln!("{label}: done before, skipped");
            continue;
        }
        let t0 = Instant::now();
        let up = trial_args(args, localization, t, &dir)?;
        let summary = run_trial(&exe, &up, &dir, &label)?;
        let done = i + 1;
        let eta = started.elapsed().as_secs_f64() / done as f64 * (total - done) as f64;
        eprintln!(
            "{label}: {summary} ({:.0} s wall; about {:.0} s left)",
            t0.elapsed().as_secs_f64(),
            eta
        );
    }
    tables::summarize(&args.out, &args.methods)
}

/// The `up` of one trial: the bench's team, mode and time bound, seed = trial number, quiet,
/// into its own folder; every other flag at its default.
fn trial_args(
    args: &BenchArgs,
    localization: Localization,
    t: &Trial,
    dir: &Path,
) -> Result<UpArgs> {
    let mut up = UpArgs::defaults()?;
    up.robots = args.robots;
    if Path::new(t.world).extension().is_some_and(|e| e == "yaml") {
        up.map = Some(PathBuf::from(t.world));
    } else {
        up.world = t.world.to_string();
    }
    up.strategy = t.strategy;
    up.localization = localization;
    up.seed = u64::from(t.trial);
    up.max_sim_time_s = args.max_sim_time_s;
    up.quiet = true;
    up.out = Some(dir.to_path_buf());
    Ok(up)
}

/// Runs one `orchestrator up` child into `dir` (emptied first: a half-written directory of
/// an interrupted bench is started again) and marks it complete once it has a report.
/// Returns a one-line summary.
fn run_trial(exe: &Path, up: &UpArgs, dir: &Path, label: &str) -> Result<String> {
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
