//! The rows of the bench tables and the cells they aggregate: Table I's rows always, then
//! every other metric some report.json carries (read generically, so a metric a run does
//! not have is absent, never invented), each cell the mean ± std of one column's runs.

use std::collections::BTreeSet;

use serde::{Deserialize, Serialize};

use super::stacks::Column;
use super::FoundRun;

/// Which way a row is better (only ranked rows get a best mark).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Better {
    Higher,
    Lower,
    /// Descriptive (e.g. a share of goal sources): no best mark.
    Unranked,
}

/// How a row reads one value from a report.json.
#[derive(Debug, Clone)]
pub enum Reader {
    /// A fixed function (Table I's rows).
    Fixed(fn(&serde_json::Value) -> Option<f64>),
    /// `team.<key>` × scale.
    Team(String, f64),
    /// Goals of one source over the team: `team.goal_sources.<key>`, else the sum of the
    /// agents' `goal_sources.<key>` (null when no agent has it).
    GoalSource(String),
}

impl Reader {
    pub fn read(&self, r: &serde_json::Value) -> Option<f64> {
        match self {
            Reader::Fixed(f) => f(r),
            Reader::Team(key, scale) => r["team"][key.as_str()].as_f64().map(|v| v * scale),
            Reader::GoalSource(key) => {
                r["team"]["goal_sources"][key.as_str()]
                    .as_f64()
                    .or_else(|| {
                        let v: Vec<f64> = r["agents"]
                            .as_array()?
                            .iter()
                            .filter_map(|a| a["goal_sources"][key.as_str()].as_f64())
                            .collect();
                        (!v.is_empty()).then(|| v.iter().sum())
                    })
            }
        }
        .filter(|v| v.is_finite())
    }
}

/// One row: its name, unit, direction, the paper's values and how to read it.
#[derive(Debug, Clone)]
pub struct Metric {
    pub name: String,
    pub unit: String,
    pub better: Better,
    /// The paper's values (SEAL / SLAM+RRT / DRL) as printed in Table I, or empty.
    pub paper: String,
    pub reader: Reader,
}

/// Mean over the agents of an agent field; `None` unless every agent has it.
pub fn mean_over_agents(r: &serde_json::Value, key: &str) -> Option<f64> {
    let agents = r["agents"].as_array()?;
    let v: Vec<f64> = agents.iter().filter_map(|a| a[key].as_f64()).collect();
    (!v.is_empty() && v.len() == agents.len()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn fixed(
    name: &str,
    unit: &str,
    better: Better,
    paper: &str,
    read: fn(&serde_json::Value) -> Option<f64>,
) -> Metric {
    Metric {
        name: name.into(),
        unit: unit.into(),
        better,
        paper: paper.into(),
        reader: Reader::Fixed(read),
    }
}

/// Table I's rows (always shown), in the paper's order plus the aligned ATE.
pub fn table_i_rows() -> Vec<Metric> {
    use Better::{Higher, Lower};
    vec![
        fixed(
            "Mapping time",
            "s",
            Lower,
            "247±19 / 302±22 / 273±33",
            |r| r["team"]["mapping_time_s"].as_f64(),
        ),
        fixed(
            "Total distance",
            "m",
            Lower,
            "139±11 / 267±14 / 198±21",
            |r| r["team"]["total_distance_m"].as_f64(),
        ),
        fixed("Explored area", "%", Higher, "97±2 / 92±2 / 94±3", |r| {
            r["team"]["explored_fraction"].as_f64().map(|f| f * 100.0)
        }),
        fixed(
            "Map SSIM",
            "",
            Higher,
            "0.88±0.09 / 0.69±0.15 / 0.72±0.12",
            |r| r["team"]["map_ssim"].as_f64(),
        ),
        fixed("ATE", "m", Lower, "0.04±0.02 / 0.5±0.09 / N/A", |r| {
            r["team"]["ate_m"].as_f64()
        }),
        // Not a Table I row: the same ATE after a best-fit rigid alignment (as
        // `evo_ape --align`), for comparison with papers that align.
        fixed(
            "ATE after rigid alignment",
            "m",
            Lower,
            "not in Table I",
            |r| r["team"]["ate_aligned_m"].as_f64(),
        ),
        fixed("ALE", "m", Lower, "0.63±0.2 / 1.3±0.14 / N/A", |r| {
            r["team"]["ale_m"].as_f64()
        }),
        fixed(
            "CPU",
            "% per agent at real time",
            Lower,
            "82±11 / 109±20 / 88±17",
            |r| mean_over_agents(r, "cpu_percent_realtime"),
        ),
        fixed(
            "RAM",
            "MB peak per agent",
            Lower,
            "891±27 / 1014±22 / 1321±59",
            |r| mean_over_agents(r, "peak_rss_mb"),
        ),
        fixed(
            "Communication",
            "MB sent per agent",
            Lower,
            "1.2±0.04 / 2.4±0.07 / 2.7±0.09",
            |r| mean_over_agents(r, "bytes_sent").map(|b| b / 1e6),
        ),
    ]
}

/// `team` keys Table I's rows read (not repeated as extra rows).
const TABLE_I_TEAM_KEYS: &[&str] = &[
    "mapping_time_s",
    "total_distance_m",
    "explored_fraction",
    "map_ssim",
    "ate_m",
    "ate_aligned_m",
    "ale_m",
];

/// Team metrics with a known name, unit, scale and direction (DESIGN §7), shown after
/// Table I's rows when some report has them: (key, name, unit, scale, better).
const KNOWN_TEAM: &[(&str, &str, &str, f64, Better)] = &[
    ("time_to_90_s", "Time to 90 %", "s", 1.0, Better::Lower),
    ("wall_error_m", "Wall error", "m", 1.0, Better::Lower),
    (
        "wall_error_p95_m",
        "Wall error p95",
        "m",
        1.0,
        Better::Lower,
    ),
    (
        "wall_precision",
        "Wall precision (0.10 m)",
        "",
        1.0,
        Better::Higher,
    ),
    (
        "wall_recall",
        "Wall recall (0.10 m)",
        "",
        1.0,
        Better::Higher,
    ),
    ("wall_f1", "Wall F1 (0.10 m)", "", 1.0, Better::Higher),
    (
        "free_iou",
        "Free-space IoU (explored area)",
        "",
        1.0,
        Better::Higher,
    ),
    (
        "false_free_fraction",
        "False free",
        "fraction",
        1.0,
        Better::Lower,
    ),
    (
        "doorways_closed",
        "Doorways closed",
        "count",
        1.0,
        Better::Lower,
    ),
    (
        "map_ssim_explored",
        "Map SSIM (explored area)",
        "",
        1.0,
        Better::Higher,
    ),
    (
        "unexplored_reachable_fraction",
        "Unexplored reachable area",
        "%",
        100.0,
        Better::Lower,
    ),
    (
        "region_goal_share",
        "Region-goal share",
        "",
        1.0,
        Better::Unranked,
    ),
    ("ale_coverage", "ALE coverage", "", 1.0, Better::Higher),
    (
        "lidar_coverage_fraction",
        "Lidar coverage",
        "%",
        100.0,
        Better::Higher,
    ),
    ("collisions", "Collisions", "count", 1.0, Better::Lower),
    ("restarts", "Restarts", "count", 1.0, Better::Unranked),
];

/// Every numeric `team` key of the runs, sorted.
pub fn numeric_team_keys(runs: &[&FoundRun]) -> BTreeSet<String> {
    runs.iter()
        .filter_map(|r| r.report["team"].as_object())
        .flat_map(|t| {
            t.iter()
                .filter(|(_, v)| v.as_f64().is_some_and(f64::is_finite))
                .map(|(k, _)| k.clone())
        })
        .collect()
}

/// Every goal-source key of the runs (`team.goal_sources` or the agents'), sorted.
pub fn goal_source_keys(runs: &[&FoundRun]) -> BTreeSet<String> {
    let mut keys = BTreeSet::new();
    for r in runs {
        let objs = std::iter::once(&r.report["team"]["goal_sources"]).chain(
            r.report["agents"]
                .as_array()
                .into_iter()
                .flatten()
                .map(|a| &a["goal_sources"]),
        );
        for o in objs.filter_map(|o| o.as_object()) {
            keys.extend(
                o.iter()
                    .filter(|(_, v)| v.as_f64().is_some())
                    .map(|(k, _)| k.clone()),
            );
        }
    }
    keys
}

/// The rows of the bench: Table I's, then the known team metrics some run has, then every
/// other numeric team field some run has (named by its key, unranked), then the goal
/// sources.
pub fn rows_for(runs: &[&FoundRun]) -> Vec<Metric> {
    let mut rows = table_i_rows();
    let present = numeric_team_keys(runs);
    for &(key, name, unit, scale, better) in KNOWN_TEAM {
        if present.contains(key) {
            rows.push(Metric {
                name: name.into(),
                unit: unit.into(),
                better,
                paper: String::new(),
                reader: Reader::Team(key.into(), scale),
            });
        }
    }
    for key in &present {
        let known = TABLE_I_TEAM_KEYS.contains(&key.as_str())
            || KNOWN_TEAM.iter().any(|k| k.0 == key.as_str());
        if !known {
            rows.push(Metric {
                name: format!("team.{key}"),
                unit: String::new(),
                better: Better::Unranked,
                paper: String::new(),
                reader: Reader::Team(key.clone(), 1.0),
            });
        }
    }
    for key in goal_source_keys(runs) {
        rows.push(Metric {
            name: format!("Goals from {key}"),
            unit: "per run, team".into(),
            better: Better::Unranked,
            paper: String::new(),
            reader: Reader::GoalSource(key),
        });
    }
    rows
}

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

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TableRow {
    pub name: String,
    pub unit: String,
    pub better: Better,
    pub cells: Vec<Cell>,
    pub paper: String,
}

/// Mean and population std (n = 1 gives 0); `None` for no values.
pub fn mean_std(v: &[f64]) -> (Option<f64>, Option<f64>) {
    if v.is_empty() {
        return (None, None);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let s = (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt();
    (Some(m), Some(s))
}

/// The cell of one column: the runs of exactly that column's stack.
fn cell(metric: &Metric, column: &Column, runs: &[&FoundRun]) -> Cell {
    let of: Vec<&&FoundRun> = runs.iter().filter(|r| r.stack == column.stack).collect();
    let vals: Vec<(f64, String)> = of
        .iter()
        .filter_map(|r| {
            metric
                .reader
                .read(&r.report)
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
}

/// One row over the columns, the best cell marked (when there is more than one contender
/// and the row is ranked).
pub fn row(metric: &Metric, columns: &[Column], runs: &[&FoundRun]) -> TableRow {
    let mut cells: Vec<Cell> = columns.iter().map(|c| cell(metric, c, runs)).collect();
    let contenders: Vec<(usize, f64)> = cells
        .iter()
        .enumerate()
        .filter_map(|(i, c)| c.mean.map(|m| (i, m)))
        .collect();
    let better = |m: f64, than: f64| match metric.better {
        Better::Higher => m > than,
        Better::Lower => m < than,
        Better::Unranked => false,
    };
    let best = contenders
        .iter()
        .copied()
        .fold(None::<(usize, f64)>, |acc, (i, m)| match acc {
            Some((_, bm)) if !better(m, bm) => acc,
            _ => Some((i, m)),
        });
    // A best mark says something only with more than one contender and no tie for best.
    if contenders.len() > 1 {
        if let Some((i, m)) = best {
            if contenders.iter().all(|&(j, v)| j == i || better(m, v)) {
                cells[i].best = true;
            }
        }
    }
    TableRow {
        name: metric.name.clone(),
        unit: metric.unit.clone(),
        better: metric.better,
        cells,
        paper: metric.paper.clone(),
    }
}
