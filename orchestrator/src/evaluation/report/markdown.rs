//! report.md and the terminal summary printed at the end of `up`.

use crate::evaluation::schema::Report;

/// `write!` into a `String` (which cannot fail).
macro_rules! put {
    ($dst:expr, $($arg:tt)*) => {
        $dst.push_str(&format!($($arg)*))
    };
}

/// `writeln!` into a `String` (which cannot fail).
macro_rules! put_line {
    ($dst:expr, $($arg:tt)*) => {{
        $dst.push_str(&format!($($arg)*));
        $dst.push('\n');
    }};
}

/// What an unknown (`null`) value looks like in text.
pub const NOT_COMPUTABLE: &str = "—";

fn opt(v: Option<f64>, decimals: usize) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v:.decimals$}"),
        _ => NOT_COMPUTABLE.to_string(),
    }
}

fn num(v: f64, decimals: usize) -> String {
    opt(Some(v), decimals)
}

fn percent(v: Option<f64>) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{:.1} %", v * 100.0),
        _ => NOT_COMPUTABLE.to_string(),
    }
}

fn opt_u32(v: Option<u32>) -> String {
    v.map(|v| v.to_string())
        .unwrap_or_else(|| NOT_COMPUTABLE.to_string())
}

/// Markdown table cells must not contain raw pipes or newlines.
fn cell(s: &str) -> String {
    let s = s.replace('|', "\\|").replace(['\n', '\r'], " ");
    if s.is_empty() {
        NOT_COMPUTABLE.to_string()
    } else {
        s
    }
}

/// Human-readable byte count (B, kB, MB, GB; powers of 1000).
pub fn human_bytes(b: u64) -> String {
    let f = b as f64;
    if b < 1000 {
        format!("{b} B")
    } else if f < 1e6 {
        format!("{:.1} kB", f / 1e3)
    } else if f < 1e9 {
        format!("{:.1} MB", f / 1e6)
    } else {
        format!("{:.2} GB", f / 1e9)
    }
}

/// report.md: run table, team metrics, per-agent table, links to maps and trajectories.
/// `null` values are shown as "—" (footnote: not computable in this mode).
pub fn render_markdown(report: &Report) -> String {
    let mut md = String::new();
    put_line!(md, "# SEAL swarm run `{}`\n", cell(&report.run.run_id));
    run_section(&mut md, report);
    team_section(&mut md, report);
    agents_section(&mut md, report);
    if let Some(r) = &report.robustness {
        md.push_str(&super::robustness::section(r));
    }
    maps_section(&mut md, report);
    trajectories_section(&mut md, report);
    md.push_str("\nSee also [progress.csv](progress.csv) and [config.json](config.json).\n");
    put_line!(
        md,
        "\n{NOT_COMPUTABLE}: not computable in this mode (`null` in report.json)."
    );
    md
}

fn run_section(md: &mut String, report: &Report) {
    let r = &report.run;
    md.push_str("## Run\n\n| | |\n|---|---|\n");
    let rows: [(&str, String); 12] = [
        ("run id", cell(&r.run_id)),
        ("world", cell(&r.world)),
        ("robots", r.robots.to_string()),
        ("seed", r.seed.to_string()),
        ("strategy", cell(&r.strategy)),
        ("localization", cell(&r.localization)),
        ("mapping", cell(&r.mapping)),
        ("simulated time (s)", num(r.sim_time_s, 1)),
        ("wall time (s)", num(r.wall_time_s, 1)),
        ("real-time factor", opt(r.real_time_factor, 2)),
        ("finished", if r.finished { "yes" } else { "no" }.into()),
        ("end reason", cell(&r.end_reason)),
    ];
    for (k, v) in rows {
        put_line!(md, "| {k} | {v} |");
    }
}

fn team_section(md: &mut String, report: &Report) {
    let t = &report.team;
    md.push_str("\n## Team metrics\n\n| metric | value |\n|---|---|\n");
    let rows: [(&str, String); 13] = [
        ("explored fraction", percent(Some(t.explored_fraction))),
        (
            "lidar coverage fraction",
            percent(t.lidar_coverage_fraction),
        ),
        ("map SSIM", opt(t.map_ssim, 3)),
        ("mapping time (s)", opt(t.mapping_time_s, 1)),
        ("time to 90 % (s)", opt(t.time_to_90_s, 1)),
        ("total distance (m)", num(t.total_distance_m, 2)),
        ("ATE (m, mean over agents)", opt(t.ate_m, 3)),
        ("ATE after rigid alignment (m)", opt(t.ate_aligned_m, 3)),
        ("ALE (m)", opt(t.ale_m, 3)),
        ("ALE coverage", percent(t.ale_coverage)),
        ("collisions", t.collisions.to_string()),
        ("restarts", t.restarts.to_string()),
        ("agents", report.agents.len().to_string()),
    ];
    for (k, v) in rows {
        put_line!(md, "| {k} | {v} |");
    }
}

/// The per-agent table and the world-server's line.
fn agents_section(md: &mut String, report: &Report) {
    md.push_str(
        "\n## Agents\n\n| id | pid | pids | restarts | peak RSS (MB) | CPU % (real time) | \
         sent (B) | received (B) | max envelope (B) | rejected envelopes | distance (m) | \
         collisions | ATE (m) | ALE (m) | map SSIM | explored | final state |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for a in &report.agents {
        let pids = if a.pids.is_empty() {
            NOT_COMPUTABLE.to_string()
        } else {
            a.pids
                .iter()
                .map(|p| p.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        };
        put_line!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            a.id,
            opt_u32(a.pid),
            pids,
            a.restarts,
            opt(a.peak_rss_mb, 1),
            opt(a.cpu_percent_realtime, 1),
            a.bytes_sent,
            a.bytes_received,
            a.max_envelope_bytes,
            a.envelopes_rejected,
            num(a.distance_m, 2),
            a.collisions,
            opt(a.ate_m, 3),
            opt(a.ale_m, 3),
            opt(a.map_ssim, 3),
            percent(a.explored_fraction),
            cell(&a.final_state),
        );
    }
    let ws = &report.world_server;
    put_line!(
        md,
        "\n## World server\n\n| pid | peak RSS (MB) | CPU % (real time) |\n|---|---|---|\n| {} | {} | {} |",
        opt_u32(ws.pid),
        opt(ws.peak_rss_mb, 1),
        opt(ws.cpu_percent_realtime, 1)
    );
}

/// Links to every map image of the run directory.
fn maps_section(md: &mut String, report: &Report) {
    md.push_str(
        "\n## Maps\n\nAll maps are in the `world` frame on the world's grid (map_server grey \
         levels: free 254, occupied 0, unknown 205); each also exists as `.pgm` + `.yaml`.\n\n",
    );
    md.push_str("* [ground truth](maps/ground_truth.png) ([PGM](maps/ground_truth.pgm), [YAML](maps/ground_truth.yaml))\n");
    md.push_str("* [team map](maps/team.png) ([PGM](maps/team.pgm), [YAML](maps/team.yaml))\n");
    for a in &report.agents {
        if a.explored_fraction.is_some() {
            put_line!(
                md,
                "* [agent {id} map](maps/agent-{id}.png) ([PGM](maps/agent-{id}.pgm), \
                 [YAML](maps/agent-{id}.yaml))",
                id = a.id
            );
        }
        if let Some(ssim) = a.map_ssim {
            put_line!(
                md,
                "* [agent {id} final fused map](maps/fused-{id}.png) ([PGM](maps/fused-{id}.pgm), \
                 [YAML](maps/fused-{id}.yaml)): the map `map_ssim` scores, {ssim:.3}",
                id = a.id
            );
        }
    }
}

/// Links to the TUM trajectory files.
fn trajectories_section(md: &mut String, report: &Report) {
    md.push_str("\n## Trajectories\n\nTUM files in `world` (`evo_ape tum TRUTH ESTIMATE`):\n\n");
    for a in &report.agents {
        put!(
            md,
            "* agent {id}: [truth](trajectories/agent-{id}-truth.tum)",
            id = a.id
        );
        if a.explored_fraction.is_some() {
            put!(
                md,
                ", [estimate](trajectories/agent-{id}-estimate.tum)",
                id = a.id
            );
        }
        md.push('\n');
    }
}

/// A compact terminal table for the end of `up`: one line per agent, then the team line.
pub fn summary_table(report: &Report) -> String {
    let mut out = String::new();
    put_line!(
        out,
        "{:>5} {:>8} {:>8} {:>8} {:>7} {:>10} {:>10} {:>9} {:>7} {:>7}",
        "agent",
        "pid",
        "restarts",
        "RSS MB",
        "CPU %",
        "sent",
        "received",
        "dist m",
        "ATE m",
        "ALE m"
    );
    for a in &report.agents {
        put_line!(
            out,
            "{:>5} {:>8} {:>8} {:>8} {:>7} {:>10} {:>10} {:>9} {:>7} {:>7}",
            a.id,
            opt_u32(a.pid),
            a.restarts,
            opt(a.peak_rss_mb, 1),
            opt(a.cpu_percent_realtime, 1),
            human_bytes(a.bytes_sent),
            human_bytes(a.bytes_received),
            num(a.distance_m, 2),
            opt(a.ate_m, 3),
            opt(a.ale_m, 3),
        );
    }
    let t = &report.team;
    put_line!(
        out,
        " team: explored {}, mapping time {} s, distance {} m, collisions {}, restarts {}",
        percent(Some(t.explored_fraction)),
        opt(t.mapping_time_s, 1),
        num(t.total_distance_m, 2),
        t.collisions,
        t.restarts
    );
    let r = &report.run;
    put_line!(
        out,
        " run {}: {} (sim {} s, wall {} s, ×{} real time)",
        r.run_id,
        if r.end_reason.is_empty() {
            if r.finished {
                "finished"
            } else {
                "not finished"
            }
        } else {
            &r.end_reason
        },
        num(r.sim_time_s, 1),
        num(r.wall_time_s, 1),
        opt(r.real_time_factor, 1)
    );
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::fixtures::{boxed_world, flood, sample_record};
    use crate::evaluation::metrics::evaluate_with_reachable;

    #[test]
    fn markdown_shows_nulls_as_dash_with_footnote() {
        let world = boxed_world(10, 10, 0.0, 0.0);
        let record = sample_record(&world);
        let report = evaluate_with_reachable(&record, &world, &flood(&world, &[(0.25, 0.25)]));
        let md = render_markdown(&report);
        assert!(md.contains("| map SSIM | — |"));
        assert!(md.contains("| ALE (m) | 0.300 |"));
        assert!(md.contains("| ALE coverage | 25.0 % |"), "{md}");
        assert!(md.contains("—: not computable in this mode"));
        assert!(md.contains("(maps/agent-1.png)"));
        assert!(md.contains("(trajectories/agent-0-estimate.tum)"));
        assert!(md.contains("| 0 | 200 | 100, 200 | 1 |"));
        let table = summary_table(&report);
        assert_eq!(table.lines().count(), 2 + report.agents.len() + 1);
        assert!(table.contains("2.0 kB"));
        assert!(table.contains("team: explored"));
    }

    #[test]
    fn human_bytes_units() {
        assert_eq!(human_bytes(999), "999 B");
        assert_eq!(human_bytes(1500), "1.5 kB");
        assert_eq!(human_bytes(2_500_000), "2.5 MB");
    }
}
