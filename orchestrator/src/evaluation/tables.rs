//! Table I of a bench (issue: reproduce Table I): the bench folder's layout
//! (`<out>/runs/<world>/<method>/<localization>/trial-<k>/`), and the aggregation of every
//! `report.json` found there into `table.md`, `table.csv` and `table.json` — one table over
//! all worlds and one per world, rows as in Table I, columns = methods, cells = mean ± std
//! over trials (and worlds), the best cell of each row marked `*` — plus the bench figures.
//! Methods this build does not implement are listed as missing, never filled in. Running
//! the matrix is [`crate::runtime::bench`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Result;
use ipc_types::config::Strategy;
use serde::{Deserialize, Serialize};
use world_server::world::World;

use crate::evaluation::maps::render_ground_truth;
use crate::evaluation::plots::write_bench_figures;
use crate::evaluation::ssim::{reference_points, SsimReferences};

/// One Table I row: how to read it from a report and which way is better.
struct RowSpec {
    name: &'static str,
    unit: &'static str,
    higher_is_better: bool,
    /// The paper's values (SEAL, SLAM+RRT, DRL/Voronoi) as printed in Table I.
    paper: &'static str,
    read: fn(&serde_json::Value) -> Option<f64>,
}

fn mean_over_agents(r: &serde_json::Value, key: &str) -> Option<f64> {
    let agents = r["agents"].as_array()?;
    let v: Vec<f64> = agents.iter().filter_map(|a| a[key].as_f64()).collect();
    (!v.is_empty() && v.len() == agents.len()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

const ROWS: &[RowSpec] = &[
    RowSpec {
        name: "Mapping time",
        unit: "s",
        higher_is_better: false,
        paper: "247±19 / 302±22 / 273±33",
        read: |r| r["team"]["mapping_time_s"].as_f64(),
    },
    RowSpec {
        name: "Total distance",
        unit: "m",
        higher_is_better: false,
        paper: "139±11 / 267±14 / 198±21",
        read: |r| r["team"]["total_distance_m"].as_f64(),
    },
    RowSpec {
        name: "Explored area",
        unit: "%",
        higher_is_better: true,
        paper: "97±2 / 92±2 / 94±3",
        read: |r| r["team"]["explored_fraction"].as_f64().map(|f| f * 100.0),
    },
    RowSpec {
        name: "Map SSIM",
        unit: "",
        higher_is_better: true,
        paper: "0.88±0.09 / 0.69±0.15 / 0.72±0.12",
        read: |r| r["team"]["map_ssim"].as_f64(),
    },
    RowSpec {
        name: "ATE",
        unit: "m",
        higher_is_better: false,
        paper: "0.04±0.02 / 0.5±0.09 / N/A",
        read: |r| r["team"]["ate_m"].as_f64(),
    },
    // Not a Table I row: the same ATE after a best-fit rigid alignment (as `evo_ape --align`),
    // for comparison with papers that align.
    RowSpec {
        name: "ATE after rigid alignment",
        unit: "m",
        higher_is_better: false,
        paper: "not in Table I",
        read: |r| r["team"]["ate_aligned_m"].as_f64(),
    },
    RowSpec {
        name: "ALE",
        unit: "m",
        higher_is_better: false,
        paper: "0.63±0.2 / 1.3±0.14 / N/A",
        read: |r| r["team"]["ale_m"].as_f64(),
    },
    RowSpec {
        name: "CPU",
        unit: "% per agent at real time",
        higher_is_better: false,
        paper: "82±11 / 109±20 / 88±17",
        read: |r| mean_over_agents(r, "cpu_percent_realtime"),
    },
    RowSpec {
        name: "RAM",
        unit: "MB peak per agent",
        higher_is_better: false,
        paper: "891±27 / 1014±22 / 1321±59",
        read: |r| mean_over_agents(r, "peak_rss_mb"),
    },
    RowSpec {
        name: "Communication",
        unit: "MB sent per agent",
        higher_is_better: false,
        paper: "1.2±0.04 / 2.4±0.07 / 2.7±0.09",
        read: |r| mean_over_agents(r, "bytes_sent").map(|b| b / 1e6),
    },
];

/// Label of the paper column (the order of the values in each row's paper cell).
pub const PAPER_COLUMN: &str = "paper: SEAL / SLAM+RRT / DRL (Table I)";

/// One aggregated cell.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Cell {
    pub mean: Option<f64>,
    pub std: Option<f64>,
    /// Runs that had a value / runs found.
    pub n: usize,
    pub runs: usize,
    pub best: bool,
    /// The report.json files the value comes from.
    pub sources: Vec<String>,
}

/// One table: rows × methods.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Table {
    pub title: String,
    pub methods: Vec<String>,
    /// Methods this build cannot run.
    pub missing: Vec<String>,
    pub rows: Vec<TableRow>,
    /// For a one-world table: what the Map SSIM gives this world's ground truth for an
    /// empty, a one-cell-off and a 0.1 m-grid map (the scale the row is read against).
    #[serde(default)]
    pub ssim_references: Option<SsimReferences>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TableRow {
    pub name: String,
    pub unit: String,
    pub higher_is_better: bool,
    pub cells: Vec<Cell>,
    pub paper: String,
}

/// A run found on disk.
#[derive(Debug, Clone)]
pub struct FoundRun {
    pub world: String,
    pub method: String,
    pub path: PathBuf,
    pub report: serde_json::Value,
}

/// Written into a run directory once its run ended on its own (finished or not).
pub const COMPLETE_MARK: &str = ".bench-complete";

/// Whether this build implements a method (a `--strategy`).
pub fn implemented(method: &str) -> bool {
    method.parse::<Strategy>().is_ok()
}

/// Name of a world in paths and tables: a built-in's name, a map file's stem.
pub fn world_label(world: &str) -> String {
    let p = Path::new(world);
    if p.extension().is_some_and(|e| e == "yaml") {
        p.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| world.to_string())
    } else {
        world.to_string()
    }
}

/// Folder of one run of the matrix.
pub fn run_dir(out: &Path, world: &str, method: &str, localization: &str, trial: u32) -> PathBuf {
    out.join("runs")
        .join(world)
        .join(method)
        .join(localization)
        .join(format!("trial-{trial}"))
}

/// Every report.json below `dir/runs`.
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
            Some(FoundRun {
                world: report["run"]["world"].as_str()?.to_string(),
                method: report["run"]["strategy"].as_str()?.to_string(),
                path,
                report,
            })
        })
        .collect()
}

fn mean_std(v: &[f64]) -> (Option<f64>, Option<f64>) {
    if v.is_empty() {
        return (None, None);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    // Population std over trials (n = 1 gives 0).
    let s = (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt();
    (Some(m), Some(s))
}

/// Builds one table from the runs of the given methods.
pub fn build_table(title: &str, methods: &[String], runs: &[&FoundRun]) -> Table {
    let missing: Vec<String> = methods
        .iter()
        .filter(|m| !implemented(m))
        .cloned()
        .collect();
    let rows = ROWS
        .iter()
        .map(|spec| {
            let mut cells: Vec<Cell> = methods
                .iter()
                .map(|m| {
                    let of: Vec<&&FoundRun> = runs.iter().filter(|r| &r.method == m).collect();
                    let vals: Vec<(f64, String)> = of
                        .iter()
                        .filter_map(|r| {
                            (spec.read)(&r.report)
                                .filter(|v| v.is_finite())
                                .map(|v| (v, r.path.display().to_string()))
                        })
                        .collect();
                    let nums: Vec<f64> = vals.iter().map(|(v, _)| *v).collect();
                    let (mean, std) = mean_std(&nums);
                    Cell {
                        mean,
                        std,
                        n: nums.len(),
                        runs: of.len(),
                        best: false,
                        sources: vals.into_iter().map(|(_, p)| p).collect(),
                    }
                })
                .collect();
            let best = cells
                .iter()
                .enumerate()
                .filter_map(|(i, c)| c.mean.map(|m| (i, m)))
                .fold(None::<(usize, f64)>, |acc, (i, m)| match acc {
                    None => Some((i, m)),
                    Some((_, bm))
                        if (spec.higher_is_better && m > bm)
                            || (!spec.higher_is_better && m < bm) =>
                    {
                        Some((i, m))
                    }
                    keep => keep,
                });
            // A best mark says something only when there is more than one contender.
            if cells.iter().filter(|c| c.mean.is_some()).count() > 1 {
                if let Some((i, _)) = best {
                    cells[i].best = true;
                }
            }
            TableRow {
                name: spec.name.to_string(),
                unit: spec.unit.to_string(),
                higher_is_better: spec.higher_is_better,
                cells,
                paper: spec.paper.to_string(),
            }
        })
        .collect();
    Table {
        title: title.to_string(),
        methods: methods.to_vec(),
        missing,
        rows,
        ssim_references: None,
    }
}

fn fmt_cell(c: &Cell) -> String {
    match (c.mean, c.std) {
        (Some(m), Some(s)) => {
            let digits = if m.abs() >= 100.0 {
                0
            } else if m.abs() >= 10.0 {
                1
            } else {
                2
            };
            format!(
                "{m:.digits$} ± {s:.digits$}{}{}",
                if c.best { "*" } else { "" },
                if c.n < c.runs {
                    format!(" ({}/{} runs)", c.n, c.runs)
                } else {
                    String::new()
                }
            )
        }
        _ if c.runs == 0 => "missing".to_string(),
        _ => "—".to_string(),
    }
}

pub fn render_markdown(tables: &[Table]) -> String {
    let mut s = String::from(
        "# Table I, reproduced\n\nCells are mean ± std over trials (and worlds); `*` marks the best \
         method of a row; `—` is a metric the method's mode cannot compute (null in its reports); \
         `missing` is a method this build does not implement (never run, never filled in). The \
         last column holds the paper's published values for orientation only.\n",
    );
    for t in tables {
        s.push_str(&format!("\n## {}\n\n| metric |", t.title));
        for m in &t.methods {
            s.push_str(&format!(" {m} |"));
        }
        s.push_str(&format!(" {PAPER_COLUMN} |\n|---|"));
        for _ in &t.methods {
            s.push_str("---|");
        }
        s.push_str("---|\n");
        for r in &t.rows {
            let unit = if r.unit.is_empty() {
                String::new()
            } else {
                format!(" ({})", r.unit)
            };
            s.push_str(&format!("| {}{unit} |", r.name));
            for c in &r.cells {
                s.push_str(&format!(" {} |", fmt_cell(c)));
            }
            s.push_str(&format!(" {} |\n", r.paper));
        }
        if !t.missing.is_empty() {
            s.push_str(&format!(
                "\nMissing in this build: {}.\n",
                t.missing.join(", ")
            ));
        }
        if let Some(r) = &t.ssim_references {
            s.push_str(&format!(
                "\nMap SSIM scale of this world (the same SSIM against its ground truth): a map \
                 that knows nothing (all unknown) scores {:.3}; the ground truth moved by one \
                 0.05 m cell scores {:.3}; the ground truth drawn on a 0.1 m grid (the GP's \
                 cells) scores {:.3}.\n",
                r.all_unknown, r.truth_shifted_one_cell, r.truth_at_double_cell
            ));
        }
    }
    s
}

pub fn render_csv(tables: &[Table]) -> String {
    let mut s = String::from("table,metric,unit,method,mean,std,n,runs,best\n");
    for t in tables {
        for r in &t.rows {
            for (m, c) in t.methods.iter().zip(&r.cells) {
                let f = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x}"));
                s.push_str(&format!(
                    "{},{},{},{},{},{},{},{},{}\n",
                    t.title,
                    r.name,
                    r.unit,
                    m,
                    f(c.mean),
                    f(c.std),
                    c.n,
                    c.runs,
                    c.best
                ));
            }
        }
    }
    s
}

/// The world runs of one world label ran in: the map YAML their config.json names (a
/// `--map` world), else the built-in world of that name; `None` when neither loads.
fn world_of_runs(label: &str, runs: &[&FoundRun]) -> Option<World> {
    let map = runs.iter().find_map(|r| {
        let text = std::fs::read_to_string(r.path.parent()?.join("config.json")).ok()?;
        let config: serde_json::Value = serde_json::from_str(&text).ok()?;
        config["map"].as_str().map(PathBuf::from)
    });
    match map {
        Some(p) => World::load_yaml(&p).ok(),
        None => World::builtin(label).ok(),
    }
}

/// Aggregates every run under `dir/runs` and writes `table.{md,csv,json}` into `dir`.
pub fn summarize(dir: &Path, methods: &[String]) -> Result<Vec<Table>> {
    let runs = find_runs(dir);
    let mut methods: Vec<String> = methods.to_vec();
    for r in &runs {
        if !methods.contains(&r.method) {
            methods.push(r.method.clone());
        }
    }
    let all: Vec<&FoundRun> = runs.iter().collect();
    let mut worlds: BTreeMap<&str, Vec<&FoundRun>> = BTreeMap::new();
    for r in &runs {
        worlds.entry(r.world.as_str()).or_default().push(r);
    }
    let mut tables = vec![build_table(
        &format!(
            "All worlds ({})",
            worlds.keys().copied().collect::<Vec<_>>().join(", ")
        ),
        &methods,
        &all,
    )];
    for (w, rs) in &worlds {
        let mut t = build_table(w, &methods, rs);
        t.ssim_references = world_of_runs(w, rs)
            .and_then(|world| reference_points(&render_ground_truth(&world)).ok());
        tables.push(t);
    }
    for (w, rs) in &worlds {
        let per_method: Vec<(String, Vec<PathBuf>)> = methods
            .iter()
            .map(|m| {
                let mut dirs: Vec<PathBuf> = rs
                    .iter()
                    .filter(|r| &r.method == m)
                    .filter_map(|r| r.path.parent().map(Path::to_path_buf))
                    .collect();
                dirs.sort();
                (m.clone(), dirs)
            })
            .filter(|(_, d)| !d.is_empty())
            .collect();
        let world = world_of_runs(w, rs);
        if let Err(e) = write_bench_figures(dir, w, world.as_ref(), &per_method) {
            eprintln!("bench: cannot draw the figures of {w}: {e:#}");
        }
    }
    std::fs::write(dir.join("table.md"), render_markdown(&tables))?;
    std::fs::write(dir.join("table.csv"), render_csv(&tables))?;
    std::fs::write(dir.join("table.json"), serde_json::to_vec_pretty(&tables)?)?;
    Ok(tables)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn report(
        world: &str,
        method: &str,
        time: f64,
        explored: f64,
        ate: Option<f64>,
    ) -> serde_json::Value {
        serde_json::json!({
            "run": {"world": world, "strategy": method},
            "team": {"mapping_time_s": time, "total_distance_m": 100.0, "explored_fraction": explored,
                     "map_ssim": null, "ate_m": ate, "ale_m": null},
            "agents": [{"cpu_percent_realtime": 2.0, "peak_rss_mb": 14.0, "bytes_sent": 1_000_000},
                       {"cpu_percent_realtime": 4.0, "peak_rss_mb": 16.0, "bytes_sent": 3_000_000}]
        })
    }

    fn write(dir: &Path, world: &str, method: &str, trial: u32, r: &serde_json::Value) {
        let d = run_dir(dir, world, method, "known-start", trial);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("report.json"), serde_json::to_vec(r).unwrap()).unwrap();
    }

    #[test]
    fn aggregation_means_stds_best_and_missing() {
        let dir = tempfile::tempdir().unwrap();
        write(
            dir.path(),
            "bookstore",
            "nearest-frontier",
            1,
            &report("bookstore", "nearest-frontier", 300.0, 0.9, Some(0.5)),
        );
        write(
            dir.path(),
            "bookstore",
            "nearest-frontier",
            2,
            &report("bookstore", "nearest-frontier", 500.0, 1.0, None),
        );
        // "learned-drl": Hu et al.'s learned controller, which this build does not have.
        let methods = vec!["learned-drl".to_string(), "nearest-frontier".to_string()];
        let tables = summarize(dir.path(), &methods).unwrap();
        assert_eq!(tables.len(), 2, "overall + one world");
        let t = &tables[0];
        assert_eq!(t.missing, vec!["learned-drl".to_string()]);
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
        let md = std::fs::read_to_string(dir.path().join("table.md")).unwrap();
        assert!(md.contains("missing") && md.contains("400 ± 100") && md.contains(PAPER_COLUMN));
        assert!(md.contains("0.50 ± 0.00 (1/2 runs)"));
        assert!(dir.path().join("table.csv").exists() && dir.path().join("table.json").exists());
    }

    #[test]
    fn best_follows_the_direction_of_the_row() {
        let a = FoundRun {
            world: "w".into(),
            method: "nearest-frontier".into(),
            path: "a".into(),
            report: report("w", "nearest-frontier", 300.0, 0.9, None),
        };
        let b = FoundRun {
            world: "w".into(),
            method: "other".into(),
            path: "b".into(),
            report: report("w", "other", 200.0, 0.8, None),
        };
        let t = build_table("w", &["nearest-frontier".into(), "other".into()], &[&a, &b]);
        assert!(t.rows[0].cells[1].best, "shorter mapping time wins");
        assert!(t.rows[2].cells[0].best, "larger explored area wins");
    }
}
