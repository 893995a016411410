//! report.md's "Faults and restarts" section (issue 14): the `robustness` block of
//! report.json as tables. Shown only when something happened (a fault, a restart, chaos).

use crate::evaluation::schema::RobustnessReport;

/// One line of `format!` arguments appended to a String (writing to a String cannot fail).
macro_rules! put_line {
    ($dst:expr, $($arg:tt)*) => {{
        $dst.push_str(&format!($($arg)*));
        $dst.push('\n');
    }};
}

/// The section, or "" when the run had no fault, no restart and no chaos.
pub fn section(r: &RobustnessReport) -> String {
    let restarts: u32 = r.agents.iter().map(|a| a.restarts).sum::<u32>() + r.world_server.restarts;
    if r.faults.is_empty() && restarts == 0 && r.chaos.is_none() {
        return String::new();
    }
    let mut md = String::from("\n## Faults and restarts\n\n");
    put_line!(
        md,
        "chaos: `{}` · restart budget {} per process · {} fault(s) injected · world-server \
         restarts {} (resumed after ticks {:?}, down {:.1} s wall)\n",
        r.chaos.as_deref().unwrap_or("off"),
        r.max_restarts,
        r.faults_injected,
        r.world_server.restarts,
        r.world_server.resumed_at_ticks,
        r.world_server.downtime_wall_s
    );
    md.push_str(
        "| agent | restarts | downtime (wall s) | ticks without command | budget exhausted | bytes published (orchestrator's meter) |\n|---|---|---|---|---|---|\n",
    );
    for a in &r.agents {
        put_line!(
            md,
            "| {} | {} | {:.1} | {} | {} | {} |",
            a.id,
            a.restarts,
            a.downtime_wall_s,
            a.ticks_uncommanded,
            if a.restart_budget_exhausted {
                "yes"
            } else {
                "no"
            },
            a.bytes_published
        );
    }
    if !r.faults.is_empty() {
        md.push_str(
            "\n| tick | sim time s | target | pid | signal | injected | at a checkpointed tick | restarted | back after (wall s) |\n|---|---|---|---|---|---|---|---|---|\n",
        );
        for f in &r.faults {
            put_line!(
                md,
                "| {} | {:.1} | {} | {} | {} | {} | {} | {} | {} |",
                f.tick,
                f.sim_time_s,
                f.target,
                f.pid,
                f.signal,
                f.injected,
                f.at_checkpointed_tick,
                f.restarted,
                f.recovery_wall_s
                    .map_or("—".to_string(), |s| format!("{s:.2}"))
            );
        }
    }
    md
}
