//! `orchestrator bench --scale 1,3,6,12,24,32` (issue 15, item 5): how the cost of a team
//! grows with its size.
//!
//! One `orchestrator up` child per team size (the bench's first world and first column,
//! seed [`crate::runtime::bench::trial_seed`]`(1)`, the bench's `--max-sim-time`) into
//! `<out>/scale/<world>/robots-<N>/`, resumable like the bench. Then, from every run's
//! `report.json` and the agents' stage profiles (`checkpoints/profile-<i>.json`, written
//! by `robot-agent` at exit): `<out>/scale.md` and `scale.csv` (one line per team size:
//! finished, mapping time, RTF, CPU % per agent at real time, peak RSS per agent, bytes
//! sent per agent, world-server CPU, explored, and the agents' CPU per simulated second
//! by stage) and `scale.png` (RTF, CPU % per agent, RSS per agent, MB sent per agent,
//! world-server CPU and mapping time against team size).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde_json::Value;

use crate::evaluation::figures::{write_line_plot, LinePlot, Series};
use crate::runtime::bench::{
    bench_worlds, completed_before, run_trial, trial_args, BenchCli, BenchWorld,
};

/// The stage names of the agents' profiles, in report order (`robot_agent::profile`).
const STAGES: [&str; 15] = [
    "ipc",
    "decode",
    "accept",
    "particle_filter",
    "map_update",
    "fusion",
    "planning",
    "goal_choice",
    "control",
    "frame_solve",
    "map_match",
    "share_build",
    "checkpoint",
    "report",
    "tick",
];

/// One team size's run, as the scale table shows it (`None`: the run has no such value).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScaleRow {
    pub robots: usize,
    pub finished: Option<bool>,
    pub end_reason: Option<String>,
    pub sim_time_s: Option<f64>,
    pub mapping_time_s: Option<f64>,
    pub explored: Option<f64>,
    pub rtf: Option<f64>,
    pub cpu_pct_per_agent: Option<f64>,
    pub rss_mb_per_agent: Option<f64>,
    pub rss_mb_max: Option<f64>,
    /// Mean over agents of the sampled peak of their own memory (`peak_anon_rss_mb`).
    pub anon_rss_mb_per_agent: Option<f64>,
    pub sent_mb_per_agent: Option<f64>,
    pub world_cpu_pct: Option<f64>,
    /// Share of the wall time the lockstep clock waited for the agents (%; report.json
    /// `world_server.lockstep.agents_share`).
    pub agents_wait_pct: Option<f64>,
    /// Mean time between a tick's first and last answer (ms).
    pub answer_spread_ms: Option<f64>,
    /// Mean over agents of CPU ms per simulated second, per stage ([`STAGES`]).
    pub stage_ms: Vec<Option<f64>>,
}

/// Runs the scale bench and writes its table and plot; returns the markdown.
pub fn run(cli: &BenchCli) -> Result<String> {
    let sizes = cli.scale.clone().unwrap_or_default();
    anyhow::ensure!(
        !sizes.is_empty() && sizes.iter().all(|&n| n >= 1),
        "--scale needs team sizes of at least 1"
    );
    let args = cli.resolve()?;
    let world = bench_worlds(&args)?
        .into_iter()
        .next()
        .context("the scale bench needs a world")?;
    let column = args
        .columns
        .first()
        .context("the scale bench needs a method")?
        .clone();
    let exe = std::env::current_exe().context("cannot locate the orchestrator executable")?;
    let mut rows = Vec::new();
    for &n in &sizes {
        let dir = scale_dir(&args.out, &world, n);
        let mut a = args.clone();
        a.robots = n;
        let up = trial_args(&a, &world, &column.stack, 1, &dir)?;
        let label = format!("scale {} robots {n}", world.label);
        if completed_before(&dir, &up) {
            eprintln!("{label}: done before, skipped");
        } else {
            let t0 = std::time::Instant::now();
            let summary = run_trial(&exe, &up, &dir, &label)?;
            eprintln!(
                "{label}: {summary} ({:.0} s wall)",
                t0.elapsed().as_secs_f64()
            );
        }
        rows.push(read_row(&dir, n));
    }
    let title = format!("{} — {}", world.label, column.label());
    write_outputs(&args.out, &title, &rows)
}

fn scale_dir(out: &Path, world: &BenchWorld, n: usize) -> PathBuf {
    out.join("scale")
        .join(&world.label)
        .join(format!("robots-{n}"))
}

/// The row of one run directory (absent values stay `None`).
pub fn read_row(dir: &Path, robots: usize) -> ScaleRow {
    let report = read_json(&dir.join("report.json"));
    let profiles: Vec<Value> = (0..robots)
        .filter_map(|i| read_json(&dir.join("checkpoints").join(format!("profile-{i}.json"))))
        .collect();
    let mut row = ScaleRow {
        robots,
        stage_ms: STAGES
            .iter()
            .map(|s| {
                mean(
                    profiles
                        .iter()
                        .map(|p| p["stages"][*s]["cpu_ms_per_sim_s"].as_f64()),
                )
            })
            .collect(),
        ..ScaleRow::default()
    };
    let Some(r) = report else {
        return row;
    };
    let agents = r["agents"].as_array().cloned().unwrap_or_default();
    let per_agent = |key: &str| mean(agents.iter().map(|a| a[key].as_f64()));
    row.finished = r["run"]["finished"].as_bool();
    row.end_reason = r["run"]["end_reason"].as_str().map(str::to_string);
    row.sim_time_s = r["run"]["sim_time_s"].as_f64();
    row.rtf = r["run"]["real_time_factor"].as_f64();
    row.mapping_time_s = r["team"]["mapping_time_s"].as_f64();
    row.explored = r["team"]["explored_fraction"].as_f64();
    row.cpu_pct_per_agent = per_agent("cpu_percent_realtime");
    row.rss_mb_per_agent = per_agent("peak_rss_mb");
    row.rss_mb_max = agents
        .iter()
        .filter_map(|a| a["peak_rss_mb"].as_f64())
        .reduce(f64::max);
    row.anon_rss_mb_per_agent = per_agent("peak_anon_rss_mb");
    row.sent_mb_per_agent = per_agent("bytes_sent").map(|b| b / 1e6);
    row.world_cpu_pct = r["world_server"]["cpu_percent_realtime"].as_f64();
    let lockstep = &r["world_server"]["lockstep"];
    row.agents_wait_pct = lockstep["agents_share"].as_f64().map(|v| 100.0 * v);
    row.answer_spread_ms = lockstep["first_to_last_ms_per_tick"].as_f64();
    row
}

fn read_json(path: &Path) -> Option<Value> {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
}

/// Mean of the present values; `None` when none is.
fn mean(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = values.flatten().filter(|x| x.is_finite()).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map_or("—".into(), |x| format!("{x:.digits$}"))
}

/// The markdown table (one line per team size, then the stage breakdown).
pub fn render_markdown(title: &str, rows: &[ScaleRow]) -> String {
    let mut s = format!("# Scale bench: {title}\n\n");
    s.push_str("| robots | finished | sim time s | mapping time s | explored % | RTF | CPU % per agent (real time) | peak RSS MB per agent (max) | own RSS MB per agent | MB sent per agent | world-server CPU % | clock waiting for agents % | first-to-last answer ms |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let finished = match (r.finished, &r.end_reason) {
            (Some(true), _) => "yes".to_string(),
            (Some(false), Some(why)) => format!("no: {why}"),
            (Some(false), None) => "no".to_string(),
            (None, _) => "no report".to_string(),
        };
        s += &format!(
            "| {} | {finished} | {} | {} | {} | {} | {} | {} ({}) | {} | {} | {} | {} | {} |\n",
            r.robots,
            cell(r.sim_time_s, 1),
            cell(r.mapping_time_s, 1),
            cell(r.explored.map(|e| e * 100.0), 1),
            cell(r.rtf, 2),
            cell(r.cpu_pct_per_agent, 2),
            cell(r.rss_mb_per_agent, 1),
            cell(r.rss_mb_max, 1),
            cell(r.anon_rss_mb_per_agent, 1),
            cell(r.sent_mb_per_agent, 2),
            cell(r.world_cpu_pct, 2),
            cell(r.agents_wait_pct, 0),
            cell(r.answer_spread_ms, 2),
        );
    }
    s.push_str("\nAgent CPU per simulated second by stage (ms, mean over agents; thread CPU time, `robot_agent::profile`):\n\n| stage |");
    for r in rows {
        s += &format!(" {} |", r.robots);
    }
    s.push_str("\n|---|");
    s.push_str(&"---|".repeat(rows.len()));
    s.push('\n');
    for (k, name) in STAGES.iter().enumerate() {
        s += &format!("| {name} |");
        for r in rows {
            s += &format!(" {} |", cell(r.stage_ms.get(k).copied().flatten(), 2));
        }
        s.push('\n');
    }
    s.push_str("| **total** |");
    for r in rows {
        let total: Option<f64> = r.stage_ms.iter().try_fold(0.0, |acc, v| v.map(|x| acc + x));
        s += &format!(" {} |", cell(total, 2));
    }
    s.push('\n');
    s
}

/// The CSV: one line per team size, the table's columns then the stages.
pub fn render_csv(rows: &[ScaleRow]) -> String {
    let mut s = String::from("robots,finished,end_reason,sim_time_s,mapping_time_s,explored_fraction,real_time_factor,cpu_percent_per_agent,peak_rss_mb_per_agent,peak_rss_mb_max,anon_rss_mb_per_agent,sent_mb_per_agent,world_server_cpu_percent,agents_wait_percent,answer_spread_ms");
    for name in STAGES {
        s += &format!(",{name}_cpu_ms_per_sim_s");
    }
    s.push('\n');
    let f = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x}"));
    for r in rows {
        s += &format!(
            "{},{},\"{}\",{},{},{},{},{},{},{},{},{},{},{},{}",
            r.robots,
            r.finished.map_or(String::new(), |b| b.to_string()),
            r.end_reason.clone().unwrap_or_default().replace('"', "'"),
            f(r.sim_time_s),
            f(r.mapping_time_s),
            f(r.explored),
            f(r.rtf),
            f(r.cpu_pct_per_agent),
            f(r.rss_mb_per_agent),
            f(r.rss_mb_max),
            f(r.anon_rss_mb_per_agent),
            f(r.sent_mb_per_agent),
            f(r.world_cpu_pct),
            f(r.agents_wait_pct),
            f(r.answer_spread_ms),
        );
        for v in &r.stage_ms {
            s += &format!(",{}", f(*v));
        }
        s.push('\n');
    }
    s
}

/// A metric of a row.
type Metric = fn(&ScaleRow) -> Option<f64>;

/// `scale.md`, `scale.csv` and `scale.png` (one series per metric, each normalised to its
/// largest value so they share an axis; the table has the absolute numbers).
fn write_outputs(out: &Path, title: &str, rows: &[ScaleRow]) -> Result<String> {
    let md = render_markdown(title, rows);
    std::fs::write(out.join("scale.md"), &md).context("cannot write scale.md")?;
    std::fs::write(out.join("scale.csv"), render_csv(rows)).context("cannot write scale.csv")?;
    let metrics: [(&str, Metric); 6] = [
        ("RTF", |r| r.rtf),
        ("CPU % per agent", |r| r.cpu_pct_per_agent),
        ("RSS per agent", |r| r.rss_mb_per_agent),
        ("MB sent per agent", |r| r.sent_mb_per_agent),
        ("world-server CPU %", |r| r.world_cpu_pct),
        ("mapping time", |r| r.mapping_time_s),
    ];
    let series = metrics
        .iter()
        .filter_map(|(label, get)| {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter_map(|r| get(r).map(|v| (r.robots as f64, v)))
                .collect();
            let max = pts.iter().map(|p| p.1).fold(0.0, f64::max);
            (max > 0.0).then(|| Series {
                label: format!("{label} (max {max:.3})"),
                points: pts.iter().map(|&(x, y)| (x, y / max)).collect(),
            })
        })
        .collect();
    let plot = LinePlot {
        title: format!("Scale: {title}"),
        x_label: "robots".into(),
        y_label: "value / its maximum".into(),
        series,
        y_range: Some((0.0, 1.05)),
    };
    write_line_plot(&out.join("scale.png"), &plot)?;
    Ok(md)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_run_directory_becomes_a_row_and_missing_values_stay_missing() {
        let dir = tempfile::tempdir().unwrap();
        let report = serde_json::json!({
            "run": {"finished": false, "end_reason": "max sim time 60 s reached",
                    "sim_time_s": 60.0, "real_time_factor": 2.5},
            "team": {"mapping_time_s": null, "explored_fraction": 0.5},
            "agents": [
                {"cpu_percent_realtime": 2.0, "peak_rss_mb": 20.0, "peak_anon_rss_mb": 9.0,
                 "bytes_sent": 1e6},
                {"cpu_percent_realtime": 4.0, "peak_rss_mb": 30.0, "peak_anon_rss_mb": 11.0,
                 "bytes_sent": 3e6}
            ],
            "world_server": {"cpu_percent_realtime": 1.5,
                             "lockstep": {"agents_share": 0.7, "first_to_last_ms_per_tick": 6.5}}
        });
        std::fs::write(dir.path().join("report.json"), report.to_string()).unwrap();
        std::fs::create_dir(dir.path().join("checkpoints")).unwrap();
        let prof = |ms: f64| serde_json::json!({"stages": {"fusion": {"cpu_ms_per_sim_s": ms}}});
        for (i, ms) in [(0, 4.0), (1, 8.0)] {
            let p = dir
                .path()
                .join("checkpoints")
                .join(format!("profile-{i}.json"));
            std::fs::write(p, prof(ms).to_string()).unwrap();
        }
        let r = read_row(dir.path(), 2);
        assert_eq!(r.cpu_pct_per_agent, Some(3.0));
        assert_eq!(r.rss_mb_max, Some(30.0));
        assert_eq!(r.sent_mb_per_agent, Some(2.0));
        assert_eq!(r.anon_rss_mb_per_agent, Some(10.0));
        assert_eq!(r.mapping_time_s, None);
        assert_eq!(r.agents_wait_pct, Some(70.0));
        assert_eq!(r.answer_spread_ms, Some(6.5));
        let fusion = STAGES.iter().position(|s| *s == "fusion").unwrap();
        assert_eq!(r.stage_ms[fusion], Some(6.0));
        assert_eq!(r.stage_ms[0], None);
        let md = render_markdown("t", &[r.clone(), read_row(&dir.path().join("none"), 3)]);
        assert!(md.contains("| 2 | no: max sim time 60 s reached | 60.0 | — | 50.0 | 2.50 |"));
        assert!(md.contains("| 3 | no report |"));
        assert!(md.contains("| 25.0 (30.0) | 10.0 | 2.00 |"), "{md}");
        assert!(md.contains("| 1.50 | 70 | 6.50 |"), "{md}");
        let csv = render_csv(&[r]);
        assert_eq!(csv.lines().count(), 2);
        assert!(csv.lines().nth(1).unwrap().starts_with("2,false,"));
    }
}
