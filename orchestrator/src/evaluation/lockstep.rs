//! Where the lockstep clock's wall time went (issue 15): the world server's `lockstep
//! timing` log lines ([`world_server::timing`]) read back into report.json
//! `world_server.lockstep`. A restarted world logs one line per incarnation that ended
//! cleanly; they are summed. A run whose world never ended cleanly has none: `null`.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// report.json `world_server.lockstep`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LockstepReport {
    /// Ticks the clock went through.
    pub ticks: u64,
    /// Sum of the phases below (s).
    pub wall_s: f64,
    /// Casting the scans and publishing every message (the agents start meanwhile).
    pub publish_s: f64,
    /// From the publication until the last live agent answered.
    pub agents_s: f64,
    /// From the last agent's answer until the orchestrator's acknowledgement.
    pub observer_s: f64,
    /// Writing the world checkpoint.
    pub checkpoint_s: f64,
    /// The physics step (and real-time pacing).
    pub physics_s: f64,
    /// `agents_s / wall_s`: how much of the run the clock waited for the agents.
    pub agents_share: f64,
    /// Mean time between the first and the last agent's answer in a tick (ms).
    pub first_to_last_ms_per_tick: f64,
    /// Per robot: ticks in which it answered last.
    pub last_to_answer: Vec<u64>,
    /// World-server incarnations whose line was read.
    pub incarnations: u32,
    /// `lockstep timing` lines that could not be read (skipped).
    pub lines_unreadable: u32,
}

/// Reads a world-server JSON-lines log; `None` if it has no `lockstep timing` line.
pub fn read(log: &Path) -> Option<LockstepReport> {
    parse(&std::fs::read_to_string(log).ok()?)
}

/// The numbers of one `lockstep timing` line.
fn line_numbers(fields: &serde_json::Value) -> Option<([f64; 6], u64, Vec<u64>)> {
    let f = |k: &str| {
        fields
            .get(k)?
            .as_f64()
            .filter(|v| v.is_finite() && *v >= 0.0)
    };
    let phases = [
        f("publish_s")?,
        f("agents_s")?,
        f("observer_s")?,
        f("checkpoint_s")?,
        f("physics_s")?,
        f("first_to_last_s")?,
    ];
    let ticks = fields.get("ticks")?.as_u64()?;
    let last: Vec<u64> = serde_json::from_str(fields.get("last_answers")?.as_str()?).ok()?;
    Some((phases, ticks, last))
}

/// [`read`] on the log's text.
pub fn parse(text: &str) -> Option<LockstepReport> {
    let mut r = LockstepReport::default();
    let mut spread_s = 0.0;
    for line in text.lines().filter(|l| l.contains("lockstep timing")) {
        let v: Option<serde_json::Value> = serde_json::from_str(line).ok();
        let fields = v.as_ref().and_then(|v| v.get("fields"));
        let Some((p, ticks, last)) = fields.and_then(line_numbers) else {
            r.lines_unreadable += 1;
            continue;
        };
        r.incarnations += 1;
        r.ticks += ticks;
        r.publish_s += p[0];
        r.agents_s += p[1];
        r.observer_s += p[2];
        r.checkpoint_s += p[3];
        r.physics_s += p[4];
        spread_s += p[5];
        if r.last_to_answer.len() < last.len() {
            r.last_to_answer.resize(last.len(), 0);
        }
        for (a, b) in r.last_to_answer.iter_mut().zip(&last) {
            *a += b;
        }
    }
    if r.incarnations == 0 {
        return None;
    }
    r.wall_s = r.publish_s + r.agents_s + r.observer_s + r.checkpoint_s + r.physics_s;
    r.agents_share = if r.wall_s > 0.0 {
        r.agents_s / r.wall_s
    } else {
        0.0
    };
    r.first_to_last_ms_per_tick = if r.ticks > 0 {
        1e3 * spread_s / r.ticks as f64
    } else {
        0.0
    };
    Some(r)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn line(ticks: u64, agents_s: f64, last: &str) -> String {
        format!(
            "{{\"level\":\"INFO\",\"fields\":{{\"message\":\"lockstep timing: …\",\"ticks\":{ticks},\
             \"publish_s\":1.0,\"agents_s\":{agents_s},\"observer_s\":0.0,\"checkpoint_s\":0.5,\
             \"physics_s\":0.5,\"first_to_last_s\":0.2,\"last_answers\":\"{last}\"}}}}"
        )
    }

    #[test]
    fn incarnations_are_summed_and_bad_lines_counted() {
        let text = [
            "{\"fields\":{\"message\":\"all agents ready\"}}".to_string(),
            line(100, 3.0, "[60,40]"),
            "{\"fields\":{\"message\":\"lockstep timing: truncated".to_string(),
            line(100, 5.0, "[10,80,10]"),
        ]
        .join("\n");
        let r = parse(&text).unwrap();
        assert_eq!(r.incarnations, 2);
        assert_eq!(r.lines_unreadable, 1);
        assert_eq!(r.ticks, 200);
        assert!((r.wall_s - 12.0).abs() < 1e-12);
        assert!((r.agents_share - 8.0 / 12.0).abs() < 1e-12);
        assert!((r.first_to_last_ms_per_tick - 2.0).abs() < 1e-12);
        assert_eq!(r.last_to_answer, vec![70, 120, 10]);
    }

    #[test]
    fn a_log_without_the_line_gives_none() {
        assert_eq!(parse("{\"fields\":{\"message\":\"x\"}}\n"), None);
        assert_eq!(parse(""), None);
        // Only unreadable lines: nothing to report either.
        assert_eq!(
            parse(&line(10, f64::NAN, "[1]").replace("NaN", "null")),
            None
        );
    }
}
