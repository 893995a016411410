//! The bench's text outputs: `table.md`, `table.csv` (one line per table × row × column)
//! and `runs.csv` (one line per run, every team metric its report has).

use std::collections::BTreeSet;

use super::generated::{GeneratedSummary, OverWorlds, Paired};
use super::rows::{mean_over_agents, numeric_team_keys, Cell, Reader};
use super::stacks::{Column, Stack};
use super::{BenchSummary, FoundRun, Table, PAPER_COLUMN};

/// Digits for a value of this size.
fn digits(m: f64) -> usize {
    if m.abs() >= 100.0 {
        0
    } else if m.abs() >= 10.0 {
        1
    } else {
        2
    }
}

fn fmt_cell(c: &Cell, implemented: bool) -> String {
    match (c.mean, c.std) {
        (Some(m), Some(s)) => {
            let d = digits(m);
            format!(
                "{m:.d$} ± {s:.d$}{}{}",
                if c.best { "*" } else { "" },
                if c.n < c.runs {
                    format!(" ({}/{} runs)", c.n, c.runs)
                } else {
                    String::new()
                }
            )
        }
        _ if c.runs == 0 && !implemented => "missing".to_string(),
        _ if c.runs == 0 => "not run".to_string(),
        _ => "—".to_string(),
    }
}

/// `| a | b |` and the `|---|` line under it.
fn header(first: &str, labels: &[String], last: Option<&str>) -> String {
    let mut s = format!("| {first} |");
    for l in labels {
        s.push_str(&format!(" {l} |"));
    }
    if let Some(l) = last {
        s.push_str(&format!(" {l} |"));
    }
    s.push_str("\n|---|");
    for _ in 0..labels.len() + usize::from(last.is_some()) {
        s.push_str("---|");
    }
    s.push('\n');
    s
}

fn footnotes(columns: &[Column]) -> String {
    let notes: BTreeSet<&str> = columns
        .iter()
        .filter_map(|c| c.footnote.as_deref())
        .collect();
    notes.iter().map(|n| format!("\n† {n}\n")).collect()
}

fn render_table(t: &Table) -> String {
    let labels: Vec<String> = t.columns.iter().map(Column::label).collect();
    let mut s = format!("\n## {}\n\n", t.title);
    s.push_str(&header("metric", &labels, Some(PAPER_COLUMN)));
    for r in &t.rows {
        let unit = if r.unit.is_empty() {
            String::new()
        } else {
            format!(" ({})", r.unit)
        };
        s.push_str(&format!("| {}{unit} |", r.name));
        for (c, col) in r.cells.iter().zip(&t.columns) {
            s.push_str(&format!(" {} |", fmt_cell(c, col.stack.implemented())));
        }
        s.push_str(&format!(" {} |\n", r.paper));
    }
    s.push_str(&footnotes(&t.columns));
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
    s
}

/// "1 world", "3 worlds".
fn worlds(n: usize) -> String {
    format!("{n} world{}", if n == 1 { "" } else { "s" })
}

fn fmt_over(o: &OverWorlds) -> String {
    match (o.mean, o.std) {
        (Some(m), Some(s)) => {
            let d = digits(m);
            format!("{m:.d$} ± {s:.d$} ({})", worlds(o.worlds))
        }
        _ => "—".into(),
    }
}

fn fmt_ratio(r: Option<f64>) -> String {
    r.map_or("—".into(), |q| format!("{q:.2}"))
}

fn fmt_geo(p: Option<&Paired>) -> String {
    match p {
        None => "1 (reference)".into(),
        Some(p) => match p.geometric_mean_ratio {
            Some(g) => format!("{g:.2} ({})", worlds(p.worlds)),
            None => "—".into(),
        },
    }
}

fn fmt_wins(p: Option<&Paired>) -> String {
    match p {
        None => "reference".into(),
        Some(p) if p.worlds == 0 => "—".into(),
        Some(p) => format!(
            "{} / {}{}",
            p.wins,
            p.losses,
            if p.ties > 0 {
                format!(" ({} ties)", p.ties)
            } else {
                String::new()
            }
        ),
    }
}

fn render_generated(g: &GeneratedSummary, columns: &[Column]) -> String {
    let names: Vec<&str> = g.worlds.iter().map(|w| w.name.as_str()).collect();
    let mut s = format!(
        "\n## All generated worlds ({}: {})\n\nPer world the mean over its trials; then mean \
         ± std over the worlds. Paired with the reference {}: per world the ratio \
         column ÷ reference (< 1 is better), the geometric mean of those ratios, and the \
         worlds where the column is lower / higher than the reference.\n\n",
        names.len(),
        names.join(", "),
        g.reference
    );
    s.push_str(&header("", &g.columns, None));
    let line = |name: &str, f: &dyn Fn(usize) -> String| {
        let mut l = format!("| {name} |");
        for i in 0..g.per_column.len() {
            l.push_str(&format!(" {} |", f(i)));
        }
        l.push('\n');
        l
    };
    let c = &g.per_column;
    s.push_str(&line("Worlds with runs", &|i| {
        c[i].worlds_with_runs.to_string()
    }));
    s.push_str(&line("Finished runs", &|i| {
        format!("{}/{}", c[i].finished, c[i].runs)
    }));
    s.push_str(&line("Mapping time (s)", &|i| {
        fmt_over(&c[i].mapping_time_s)
    }));
    s.push_str(&line("Total distance (m)", &|i| {
        fmt_over(&c[i].total_distance_m)
    }));
    s.push_str(&line("Explored area (%)", &|i| {
        fmt_over(&c[i].explored_percent)
    }));
    s.push_str(&line("Mapping time ÷ reference, geometric mean", &|i| {
        fmt_geo(c[i].mapping_time_vs_reference.as_ref())
    }));
    s.push_str(&line(
        "Mapping time: worlds faster / slower than reference",
        &|i| fmt_wins(c[i].mapping_time_vs_reference.as_ref()),
    ));
    s.push_str(&line("Distance ÷ reference, geometric mean", &|i| {
        fmt_geo(c[i].distance_vs_reference.as_ref())
    }));
    s.push_str(&line(
        "Distance: worlds shorter / longer than reference",
        &|i| fmt_wins(c[i].distance_vs_reference.as_ref()),
    ));
    s.push_str(&footnotes(columns));
    s.push_str(&format!(
        "\n### Per generated world: mapping time ÷ reference; distance ÷ reference\n\n{}",
        header("world (style, seed)", &g.columns, None)
    ));
    for w in &g.per_world {
        s.push_str(&format!(
            "| {} ({}, {}) |",
            w.world.name, w.world.style, w.world.seed
        ));
        for (t, d) in w.mapping_time_ratio.iter().zip(&w.distance_ratio) {
            s.push_str(&format!(" {}; {} |", fmt_ratio(*t), fmt_ratio(*d)));
        }
        s.push('\n');
    }
    s
}

/// `table.md`.
pub fn render_markdown(summary: &BenchSummary) -> String {
    let mut s = String::from(
        "# Table I, reproduced\n\nColumns are strategy / localization / mapping (runs of \
         different stacks are never pooled). Cells are mean ± std over trials (and worlds); \
         `*` marks the best column of a ranked row; `—` is a metric the stack cannot compute \
         (null in its reports); `missing` is a method this build does not implement (never \
         run, never filled in); `not run` is a column without runs here. The last column \
         holds the paper's published values for orientation only.\n",
    );
    for n in &summary.notes {
        s.push_str(&format!("\n{n}\n"));
    }
    if let (Some(g), Some(t)) = (&summary.generated, summary.tables.first()) {
        s.push_str(&render_generated(g, &t.columns));
    }
    for t in &summary.tables {
        s.push_str(&render_table(t));
    }
    s
}

/// A CSV field, quoted when it needs to be.
fn field(v: &str) -> String {
    if v.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", v.replace('"', "\"\""))
    } else {
        v.to_string()
    }
}

fn num(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x}"))
}

/// `table.csv`.
pub fn render_csv(tables: &[Table]) -> String {
    let mut s = String::from(
        "table,metric,unit,column,strategy,localization,mapping,mean,std,n,runs,best\n",
    );
    for t in tables {
        for r in &t.rows {
            for (col, c) in t.columns.iter().zip(&r.cells) {
                let cols = [
                    field(&t.title),
                    field(&r.name),
                    field(&r.unit),
                    field(&col.label()),
                    field(&col.stack.strategy),
                    field(&col.stack.localization),
                    field(&col.stack.mapping),
                    num(c.mean),
                    num(c.std),
                    c.n.to_string(),
                    c.runs.to_string(),
                    c.best.to_string(),
                ];
                s.push_str(&cols.join(","));
                s.push('\n');
            }
        }
    }
    s
}

/// Team keys with their own `runs.csv` column before the others.
const FIRST_TEAM: &[&str] = &[
    "explored_fraction",
    "mapping_time_s",
    "total_distance_m",
    "collisions",
];

/// `runs.csv`: one line per run — world, its generator style and seed (empty for other
/// worlds), the run's seed, the column it belongs to, its stack, whether it finished, then
/// every numeric team metric of any run (empty where a run has none), per-agent means of
/// CPU, RAM and bytes, team goal counts per source, times and the report's path.
pub fn render_runs_csv(columns: &[Column], runs: &[&FoundRun]) -> String {
    let team: Vec<String> = FIRST_TEAM
        .iter()
        .map(|k| k.to_string())
        .chain(
            numeric_team_keys(runs)
                .into_iter()
                .filter(|k| !FIRST_TEAM.contains(&k.as_str())),
        )
        .collect();
    let goals: Vec<String> = super::rows::goal_source_keys(runs).into_iter().collect();
    let agent_keys = [
        "cpu_percent_realtime",
        "peak_rss_mb",
        "bytes_sent",
        "bytes_received",
    ];
    let mut head: Vec<String> = [
        "world",
        "style",
        "seed",
        "run_seed",
        "method",
        "strategy",
        "localization",
        "mapping",
        "finished",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    head.extend(team.iter().cloned());
    head.extend(agent_keys.iter().map(|k| format!("agent_mean_{k}")));
    head.extend(goals.iter().map(|k| format!("goals_{k}")));
    head.extend(
        ["sim_time_s", "wall_time_s", "end_reason", "report"]
            .iter()
            .map(|s| s.to_string()),
    );
    let mut s = head.join(",");
    s.push('\n');
    let label = |st: &Stack| {
        columns
            .iter()
            .find(|c| &c.stack == st)
            .map_or(st.to_string(), Column::label)
    };
    // World, then the columns' order, then seed.
    let key = |r: &FoundRun| {
        (
            r.world.clone(),
            columns.iter().position(|c| c.stack == r.stack),
            r.report["run"]["seed"].as_u64(),
        )
    };
    let mut sorted: Vec<&&FoundRun> = runs.iter().collect();
    sorted.sort_by_key(|r| key(r));
    for r in sorted {
        let run = &r.report["run"];
        let text = |v: &serde_json::Value| match v {
            serde_json::Value::Null => String::new(),
            serde_json::Value::String(t) => field(t),
            other => field(&other.to_string()),
        };
        let mut line: Vec<String> = vec![
            field(&r.world),
            r.generated
                .as_ref()
                .map_or(String::new(), |g| field(&g.style)),
            r.generated
                .as_ref()
                .map_or(String::new(), |g| g.seed.to_string()),
            text(&run["seed"]),
            field(&label(&r.stack)),
            field(&r.stack.strategy),
            field(&r.stack.localization),
            field(&r.stack.mapping),
            text(&run["finished"]),
        ];
        line.extend(
            team.iter()
                .map(|k| num(Reader::Team(k.clone(), 1.0).read(&r.report))),
        );
        line.extend(
            agent_keys
                .iter()
                .map(|k| num(mean_over_agents(&r.report, k))),
        );
        line.extend(
            goals
                .iter()
                .map(|k| num(Reader::GoalSource(k.clone()).read(&r.report))),
        );
        line.push(text(&run["sim_time_s"]));
        line.push(text(&run["wall_time_s"]));
        line.push(text(&run["end_reason"]));
        line.push(field(&r.path.display().to_string()));
        s.push_str(&line.join(","));
        s.push('\n');
    }
    s
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_are_quoted_when_needed() {
        assert_eq!(field("a"), "a");
        assert_eq!(field("All worlds (a, b)"), "\"All worlds (a, b)\"");
        assert_eq!(field("say \"hi\""), "\"say \"\"hi\"\"\"");
    }
}
