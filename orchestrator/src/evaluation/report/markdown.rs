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

fn opt_u64(v: Option<u64>) -> String {
    v.map(|v| v.to_string())
        .unwrap_or_else(|| NOT_COMPUTABLE.to_string())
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

/// Above this unexplored reachable share a finished run is reported as "declared complete
/// with X % of the reachable area unexplored" rather than "complete" (issue 12, item 2).
pub const EARLY_COMPLETION_FRACTION: f64 = 0.01;

/// The honest outcome of a run in a few words: "complete", "declared complete with 3.2 % of
/// the reachable area unexplored", or "not finished (…)".
pub fn outcome(report: &Report) -> String {
    let r = &report.run;
    let left = report.team.unexplored_reachable_fraction;
    if r.finished {
        match left {
            Some(f) if f > EARLY_COMPLETION_FRACTION => format!(
                "declared complete with {:.1} % of the reachable area unexplored",
                f * 100.0
            ),
            _ => "complete".to_string(),
        }
    } else if r.end_reason.is_empty() {
        "not finished".to_string()
    } else {
        format!("not finished ({})", r.end_reason)
    }
}

/// report.md: outcome, run table, team metrics, per-agent tables (processes, map accuracy,
/// decisions), doorways, unexplored regions, links to maps and trajectories. `null` values
/// are shown as "—" (footnote: not computable in this mode).
pub fn render_markdown(report: &Report) -> String {
    let mut md = String::new();
    put_line!(md, "# SEAL swarm run `{}`\n", cell(&report.run.run_id));
    put_line!(
        md,
        "**Outcome:** {}; {} of the reachable area unexplored.\n",
        cell(&outcome(report)),
        percent(report.team.unexplored_reachable_fraction)
    );
    run_section(&mut md, report);
    team_section(&mut md, report);
    agents_section(&mut md, report);
    accuracy_section(&mut md, report);
    decisions_section(&mut md, report);
    doorways_section(&mut md, report);
    unexplored_section(&mut md, report);
    if let Some(r) = &report.robustness {
        md.push_str(&super::robustness::section(r));
    }
    if let Some(r) = &report.remote {
        remote_section(&mut md, r);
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
        (
            "finished",
            match (r.finished, outcome(report).as_str()) {
                (false, _) => "no".to_string(),
                (true, "complete") => "yes".to_string(),
                (true, o) => format!("yes — {o}"),
            },
        ),
        ("end reason", cell(&r.end_reason)),
    ];
    for (k, v) in rows {
        put_line!(md, "| {k} | {v} |");
    }
}

fn team_section(md: &mut String, report: &Report) {
    let t = &report.team;
    md.push_str("\n## Team metrics\n\n| metric | value |\n|---|---|\n");
    let m = &t.map_accuracy;
    let d = &t.decisions;
    let rows: [(&str, String); 29] = [
        ("explored fraction", percent(Some(t.explored_fraction))),
        (
            "unexplored reachable fraction",
            percent(t.unexplored_reachable_fraction),
        ),
        (
            "lidar coverage fraction",
            percent(t.lidar_coverage_fraction),
        ),
        ("map SSIM", opt(t.map_ssim, 3)),
        ("map SSIM, explored area", opt(m.map_ssim_explored, 3)),
        ("wall error (m, symmetric Chamfer)", opt(m.wall_error_m, 3)),
        ("wall error p95 (m)", opt(m.wall_error_p95_m, 3)),
        (
            "wall error map → truth (m)",
            opt(m.wall_error_map_to_truth_m, 3),
        ),
        (
            "wall error seen truth → map (m)",
            opt(m.wall_error_truth_to_map_m, 3),
        ),
        ("wall precision (0.10 m)", opt(m.wall_precision, 3)),
        ("wall recall (0.10 m)", opt(m.wall_recall, 3)),
        ("wall F1 (0.10 m)", opt(m.wall_f1, 3)),
        ("free IoU (explored area)", opt(m.free_iou, 3)),
        ("false free fraction", percent(m.false_free_fraction)),
        (
            "doorways closed (by any agent)",
            match m.doorways_closed {
                Some(n) => format!("{n} of {}", t.doorways_total),
                None => NOT_COMPUTABLE.to_string(),
            },
        ),
        ("region goal share", percent(t.region_goal_share)),
        (
            "new goals (all agents)",
            opt_u64(d.goal_sources.map(|g| g.total())),
        ),
        ("goal events incl. kept", opt_u64(d.goals_total)),
        ("done declarations", opt_u64(d.done_declarations)),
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
        "\n## Agents\n\n| id | pid | pids | restarts | peak RSS (MB) | own RSS (MB) | \
         CPU % (real time) | sent (B) | received (B) | max envelope (B) | rejected envelopes | distance (m) | \
         collisions | ATE (m) | ALE (m) | map SSIM | explored | final state |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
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
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            a.id,
            opt_u32(a.pid),
            pids,
            a.restarts,
            opt(a.peak_rss_mb, 1),
            opt(a.peak_anon_rss_mb, 1),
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
    if let Some(l) = &ws.lockstep {
        put_line!(
            md,
            "\nLockstep wall time ({} ticks, {:.2} s): publishing {:.2} s, waiting for the agents \
             {:.2} s ({:.0} %), for the orchestrator after them {:.2} s, checkpoint {:.2} s, \
             physics {:.2} s; first to last answer {:.2} ms per tick; last to answer per robot {:?}.",
            l.ticks,
            l.wall_s,
            l.publish_s,
            l.agents_s,
            100.0 * l.agents_share,
            l.observer_s,
            l.checkpoint_s,
            l.physics_s,
            l.first_to_last_ms_per_tick,
            l.last_to_answer
        );
    }
}

/// Per agent: the accuracy of its final fused map (DESIGN §7).
fn accuracy_section(md: &mut String, report: &Report) {
    md.push_str(
        "\n## Map accuracy (final fused maps)\n\nDistances between cell centres; precision \
         and recall at 0.10 m; recall and the truth → map side over the true walls some \
         lidar saw; free IoU over the cells the map explored.\n\n\
         | id | wall error (m) | p95 (m) | precision | recall | F1 | free IoU | false free | \
         doorways closed | SSIM | SSIM explored |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for a in &report.agents {
        let m = &a.map_accuracy;
        put_line!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            a.id,
            opt(m.wall_error_m, 3),
            opt(m.wall_error_p95_m, 3),
            opt(m.wall_precision, 3),
            opt(m.wall_recall, 3),
            opt(m.wall_f1, 3),
            opt(m.free_iou, 3),
            percent(m.false_free_fraction),
            m.doorways_closed
                .map(|n| n.to_string())
                .unwrap_or_else(|| NOT_COMPUTABLE.to_string()),
            opt(a.map_ssim, 3),
            opt(m.map_ssim_explored, 3),
        );
    }
}

/// Drops of a decision log as "reason n, …".
fn drops_cell(drops: Option<&std::collections::BTreeMap<String, u64>>) -> String {
    match drops {
        None => NOT_COMPUTABLE.to_string(),
        Some(d) if d.is_empty() => "none".to_string(),
        Some(d) => cell(
            &d.iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect::<Vec<_>>()
                .join(", "),
        ),
    }
}

/// "3 (3) / 1 (0)": frames distrusted (wrong by the truth) / relayed (wrong).
fn frames_cell(d: &crate::evaluation::schema::DecisionCounts) -> String {
    format!(
        "{} ({}) / {} ({})",
        opt_u64(d.frames_distrusted),
        opt_u64(d.frames_distrusted_wrong),
        opt_u64(d.frames_relayed),
        opt_u64(d.frames_relayed_wrong)
    )
}

/// Per agent: what its decision log counts.
fn decisions_section(md: &mut String, report: &Report) {
    md.push_str(
        "\n## Decisions (logs/decisions-<i>.jsonl)\n\nNew goals by source (a kept goal is not \
         new), every goal event, drops by reason, \"done\" declarations, loop closures of the own \
         pose graph (accepted / refused), neighbours' frames distrusted and taken through a \
         teammate (in brackets: wrong by the truth, placing the neighbour more than 2 m off).\n\n\
         | id | frontier | region | market | fallback | goal events | drops | done | resumed | \
         stuck recoveries | loop closures | frames distrusted (wrong) / relayed (wrong) | \
         malformed lines |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut rows: Vec<(String, &crate::evaluation::schema::DecisionCounts)> = report
        .agents
        .iter()
        .map(|a| (a.id.to_string(), &a.decisions))
        .collect();
    rows.push(("team".to_string(), &report.team.decisions));
    for (id, d) in rows {
        let g = d.goal_sources;
        put_line!(
            md,
            "| {id} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} / {} | {} | {} |",
            opt_u64(g.map(|g| g.frontier)),
            opt_u64(g.map(|g| g.region)),
            opt_u64(g.map(|g| g.market)),
            opt_u64(g.map(|g| g.fallback)),
            opt_u64(d.goals_total),
            drops_cell(d.drops.as_ref()),
            opt_u64(d.done_declarations),
            opt_u64(d.resumptions),
            opt_u64(d.recoveries),
            opt_u64(d.loop_closures_accepted),
            opt_u64(d.loop_closures_rejected),
            frames_cell(d),
            opt_u64(d.decision_log_malformed_lines),
        );
    }
}

/// The true doorways and who closed them.
fn doorways_section(md: &mut String, report: &Report) {
    let t = &report.team;
    put_line!(
        md,
        "\n## Doorways\n\n{} true doorway(s) (0.6–1.5 m gaps through walls ≤ 0.3 m thick, \
         found on the ground truth); a map closes one with an occupied cell in the gap more \
         than 0.10 m from the jambs.\n",
        t.doorways_total
    );
    if t.doorways.is_empty() {
        return;
    }
    md.push_str("| centre (m) | width (m) | passage | closed by |\n|---|---|---|---|\n");
    for d in &t.doorways {
        let closed = if d.closed_by.is_empty() {
            "—".to_string()
        } else {
            d.closed_by
                .iter()
                .map(|i| format!("agent {i}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        put_line!(
            md,
            "| ({:.2}, {:.2}) | {:.2} | along {} | {} |",
            d.center_m[0],
            d.center_m[1],
            d.width_m,
            cell(&d.passage_axis),
            closed
        );
    }
}

/// The largest unexplored reachable regions.
fn unexplored_section(md: &mut String, report: &Report) {
    let t = &report.team;
    put_line!(
        md,
        "\n## Unexplored regions\n\n{} of the reachable area no agent's map explored; {} \
         connected region(s) of at least 0.25 m².\n",
        percent(t.unexplored_reachable_fraction),
        t.unexplored_region_count
    );
    if t.unexplored_regions.is_empty() {
        return;
    }
    md.push_str(
        "| centroid (m) | bounding box x (m) | bounding box y (m) | area (m²) |\n|---|---|---|---|\n",
    );
    for r in &t.unexplored_regions {
        put_line!(
            md,
            "| ({:.2}, {:.2}) | {:.2} … {:.2} | {:.2} … {:.2} | {:.2} |",
            r.centroid_m[0],
            r.centroid_m[1],
            r.bbox_m[0],
            r.bbox_m[2],
            r.bbox_m[1],
            r.bbox_m[3],
            r.area_m2
        );
    }
    if t.unexplored_region_count > t.unexplored_regions.len() {
        put_line!(
            md,
            "\n({} more not listed.)",
            t.unexplored_region_count - t.unexplored_regions.len()
        );
    }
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
        if a.map_accuracy.doorways_closed.is_some() {
            put_line!(
                md,
                "* [agent {id} wall errors](maps/wall-error-{id}.png): its occupied cells green \
                 (≤ 0.05 m from a true wall) → yellow → red (≥ 0.2 m), missed seen walls \
                 magenta, closed doorways ringed blue, on the truth in greys",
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
        " team: explored {}, mapping time {} s, distance {} m, collisions {}, restarts {}, \
         wall F1 {}, wall error {} m",
        percent(Some(t.explored_fraction)),
        opt(t.mapping_time_s, 1),
        num(t.total_distance_m, 2),
        t.collisions,
        t.restarts,
        opt(t.map_accuracy.wall_f1, 3),
        opt(t.map_accuracy.wall_error_m, 3)
    );
    let r = &report.run;
    let outcome = outcome(report);
    let end = match (r.end_reason.is_empty(), outcome.starts_with("declared")) {
        (true, true) => outcome.clone(),
        (false, true) => format!("{} — {outcome}", r.end_reason),
        (true, false) => if r.finished {
            "finished"
        } else {
            "not finished"
        }
        .to_string(),
        (false, false) => r.end_reason.clone(),
    };
    put_line!(
        out,
        " run {}: {} (sim {} s, wall {} s, ×{} real time)",
        r.run_id,
        end,
        num(r.sim_time_s, 1),
        num(r.wall_time_s, 1),
        opt(r.real_time_factor, 1)
    );
    out
}

/// Issue 17: the hosts of the agents and the bridges' meters.
fn remote_section(md: &mut String, r: &crate::evaluation::record::RemoteRecord) {
    md.push_str("\n## Hosts and the zenoh hop\n\n");
    let hosts: Vec<String> = r
        .hosts
        .iter()
        .map(|(k, v)| format!("agent {k} on {v}"))
        .collect();
    put_line!(
        md,
        "Remote agents: {}; other agents on the main host. Bridge restarts (link failures): {}.\n",
        if hosts.is_empty() {
            "none started".to_string()
        } else {
            hosts.join(", ")
        },
        r.bridge_restarts
    );
    md.push_str("| bridge | frames sent | bytes sent | frames received | bytes received | frames/s | kB/s | lost | refused | latency p50 (µs) | p99 (µs) |\n");
    md.push_str("|---|---|---|---|---|---|---|---|---|---|---|\n");
    for b in &r.bridges {
        let n = |k: &str, f: &str| b[k][f].as_u64().map_or("—".to_string(), |v| v.to_string());
        let l = |f: &str| {
            b["latency"][f]
                .as_f64()
                .map_or("—".to_string(), |v| format!("{v:.0}"))
        };
        let rate = |k: &str, scale: f64| {
            b[k].as_f64()
                .map_or("—".to_string(), |v| format!("{:.0}", v / scale))
        };
        put_line!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            b["name"].as_str().unwrap_or("?"),
            n("sent", "frames"),
            n("sent", "bytes"),
            n("received", "frames"),
            n("received", "bytes"),
            rate("frames_per_s", 1.0),
            rate("bytes_per_s", 1e3),
            b["lost_frames"].as_u64().unwrap_or(0),
            b["refused_frames"].as_u64().unwrap_or(0),
            l("p50_us"),
            l("p99_us")
        );
    }
    md.push_str("\nRates are sent and received together, from the bridge's first frame to its last. Latency is one way, receiver's clock minus the sender's stamp: exact on one host, offset by the clocks' difference across hosts.\n");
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
    fn an_early_completion_is_called_so_and_lists_its_regions() {
        use crate::evaluation::schema::UnexploredRegion;
        let world = boxed_world(10, 10, 0.0, 0.0);
        let record = sample_record(&world);
        let mut report = evaluate_with_reachable(&record, &world, &flood(&world, &[(0.25, 0.25)]));
        assert!(report.run.finished);
        report.team.unexplored_reachable_fraction = Some(0.005);
        assert_eq!(outcome(&report), "complete");
        report.team.unexplored_reachable_fraction = Some(0.032);
        report.team.unexplored_region_count = 1;
        report.team.unexplored_regions = vec![UnexploredRegion {
            centroid_m: [1.25, -0.5],
            bbox_m: [1.0, -1.0, 1.5, 0.0],
            area_m2: 0.5,
        }];
        let md = render_markdown(&report);
        assert!(
            md.contains("declared complete with 3.2 % of the reachable area unexplored"),
            "{md}"
        );
        assert!(md.contains("| finished | yes — declared complete with 3.2 %"));
        assert!(
            md.contains("| (1.25, -0.50) | 1.00 … 1.50 | -1.00 … 0.00 | 0.50 |"),
            "{md}"
        );
        assert!(summary_table(&report).contains("declared complete with 3.2 %"));
        report.run.finished = false;
        assert!(outcome(&report).starts_with("not finished"));
        // The accuracy and decision tables are there, with dashes for the unknown.
        assert!(md.contains("## Map accuracy (final fused maps)"));
        assert!(md.contains("## Decisions (logs/decisions-<i>.jsonl)"));
        assert!(md.contains("| wall F1 (0.10 m) | — |"));
    }

    #[test]
    fn human_bytes_units() {
        assert_eq!(human_bytes(999), "999 B");
        assert_eq!(human_bytes(1500), "1.5 kB");
        assert_eq!(human_bytes(2_500_000), "2.5 MB");
    }

    #[test]
    fn remote_section_shows_each_bridge_with_its_rate_and_dashes_for_none() {
        let r = crate::evaluation::record::RemoteRecord {
            hosts: [("2".to_string(), "far".to_string())].into(),
            bridge_restarts: 1,
            bridges: vec![
                serde_json::json!({
                    "name": "main", "sent": {"frames": 10, "bytes": 2000},
                    "received": {"frames": 5, "bytes": 1000}, "lost_frames": 0,
                    "refused_frames": 0, "frames_per_s": 150.0, "bytes_per_s": 30000.0,
                    "latency": {"p50_us": 80.4, "p99_us": 900.0}
                }),
                serde_json::json!({
                    "name": "second", "sent": {"frames": 0, "bytes": 0},
                    "received": {"frames": 0, "bytes": 0}, "lost_frames": 0,
                    "refused_frames": 0, "frames_per_s": null, "bytes_per_s": null,
                    "latency": {"p50_us": null, "p99_us": null}
                }),
            ],
        };
        let mut md = String::new();
        remote_section(&mut md, &r);
        assert!(md.contains("agent 2 on far"), "{md}");
        assert!(md.contains("Bridge restarts (link failures): 1."), "{md}");
        assert!(
            md.contains("| main | 10 | 2000 | 5 | 1000 | 150 | 30 | 0 | 0 | 80 | 900 |"),
            "{md}"
        );
        assert!(
            md.contains("| second | 0 | 0 | 0 | 0 | — | — | 0 | 0 | — | — |"),
            "{md}"
        );
    }
}
