//! The agents' decisions about their neighbours' frames (the decision logs' `frame` events:
//! a frame distrusted because the teammates' opinions disagreed, a frame taken through a
//! teammate) scored against the truth, so a run says how often each rule was right.
//!
//! A decision of agent `i` on neighbour `j` names the frame `odom_i_from_odom_j` it
//! concerns. It is *wrong* when it places `j`'s newest estimated pose (at or before the
//! decision, from `j`'s statuses) more than [`WRONG_FRAME_M`] from where the true frame
//! (`start_i⁻¹ ∘ start_j`) places it — the agents' own threshold for a disagreement. A
//! distrusted frame that is wrong was rightly distrusted; a relayed frame that is wrong
//! placed a teammate's map metres off.

use crate::evaluation::decisions::{DecisionTally, FrameLine};
use crate::evaluation::record::RunRecord;
use crate::evaluation::schema::Report;

/// The distance (m) past which a frame is wrong.
pub const WRONG_FRAME_M: f64 = 2.0;

/// How far (m) `line`, a decision of agent `agent`, places its neighbour's newest estimated
/// pose from where the true frame places it; `None` without a start pose or an estimate of
/// that neighbour by then.
pub fn frame_error_m(record: &RunRecord, agent: usize, line: &FrameLine) -> Option<f64> {
    let start_i = *record.starts.get(agent)?;
    let start_j = *record.starts.get(line.peer)?;
    let peer = record.agents.iter().find(|a| a.id == line.peer)?;
    let est = peer
        .estimate_odom
        .iter()
        .take_while(|s| s.sim_time_s <= line.sim_time_s + 1e-9)
        .last()?;
    let (x, y) = (est.pose.x_m, est.pose.y_m);
    let truth = start_j.transform_point(x, y);
    let placed = start_i.compose(&line.frame).transform_point(x, y);
    Some((placed.0 - truth.0).hypot(placed.1 - truth.1))
}

/// Wrong distrusted frames, wrong relayed frames and unscored decisions of one log.
fn score(record: &RunRecord, agent: usize, tally: &DecisionTally) -> (u64, u64, u64) {
    let mut out = (0, 0, 0);
    for line in &tally.frames {
        match frame_error_m(record, agent, line) {
            Some(e) if e > WRONG_FRAME_M && line.relayed => out.1 += 1,
            Some(e) if e > WRONG_FRAME_M => out.0 += 1,
            Some(_) => {}
            None => out.2 += 1,
        }
    }
    out
}

/// Fills the scored frame-decision counts of `report` from the agents' tallies (in
/// `report.agents` order): per agent its own, the team their sum (null when no agent has
/// a log).
pub fn fill(report: &mut Report, tallies: &[Option<DecisionTally>], record: &RunRecord) {
    let mut team: Option<(u64, u64, u64)> = None;
    for (agent, tally) in report.agents.iter_mut().zip(tallies) {
        let Some(t) = tally else {
            continue;
        };
        let (d, r, u) = score(record, agent.id, t);
        agent.decisions.frames_distrusted_wrong = Some(d);
        agent.decisions.frames_relayed_wrong = Some(r);
        agent.decisions.frame_decisions_unscored = Some(u);
        let sum = team.get_or_insert((0, 0, 0));
        *sum = (sum.0 + d, sum.1 + r, sum.2 + u);
    }
    let team_counts = &mut report.team.decisions;
    team_counts.frames_distrusted_wrong = team.map(|t| t.0);
    team_counts.frames_relayed_wrong = team.map(|t| t.1);
    team_counts.frame_decisions_unscored = team.map(|t| t.2);
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::decisions;
    use crate::evaluation::fixtures::{boxed_world, flood, sample_record};
    use crate::evaluation::metrics::evaluate_with_reachable;
    use ipc_types::Pose2;

    /// The sample record's true frame of agent 1 in agent 0's `odom`.
    fn true_frame(record: &RunRecord) -> Pose2 {
        record.starts[0].inverse().compose(&record.starts[1])
    }

    fn line(t: f64, relayed: bool, frame: Pose2) -> FrameLine {
        FrameLine {
            sim_time_s: t,
            peer: 1,
            relayed,
            frame,
        }
    }

    #[test]
    fn the_true_frame_scores_zero_and_a_shifted_one_its_shift() {
        let world = boxed_world(10, 10, 0.0, 0.0);
        let record = sample_record(&world);
        let t = true_frame(&record);
        let e = frame_error_m(&record, 0, &line(1.0, false, t)).unwrap();
        assert!(e < 1e-9, "{e}");
        // 3 m along agent 0's x axis (its start yaw is 0): 3 m in the world.
        let off = Pose2::new(t.x_m + 3.0, t.y_m, t.yaw_rad);
        let e = frame_error_m(&record, 0, &line(1.0, true, off)).unwrap();
        assert!((e - 3.0).abs() < 1e-9, "{e}");
        // Before the neighbour's first estimate, or of an unknown neighbour: unscored.
        assert_eq!(frame_error_m(&record, 0, &line(-1.0, false, t)), None);
        let stranger = FrameLine {
            peer: 7,
            ..line(1.0, false, t)
        };
        assert_eq!(frame_error_m(&record, 0, &stranger), None);
    }

    #[test]
    fn fills_agents_and_team_from_the_logs() {
        let world = boxed_world(10, 10, 0.0, 0.0);
        let record = sample_record(&world);
        let mut report = evaluate_with_reachable(&record, &world, &flood(&world, &[(0.25, 0.25)]));
        let t = true_frame(&record);
        let far = Pose2::new(t.x_m + 5.0, t.y_m - 1.0, t.yaw_rad + 0.5);
        let log = [
            (far, "distrusted", 1.0),
            (t, "distrusted", 1.0),
            (far, "relayed", 1.0),
            (t, "relayed", -1.0),
        ]
        .iter()
        .map(|(f, d, s)| {
            format!(
                r#"{{"event":"frame","tick":5,"sim_time_s":{s},"peer":1,"decision":"{d}","via":2,"x_m":{},"y_m":{},"yaw_rad":{},"agree":null,"disagree":null}}"#,
                f.x_m, f.y_m, f.yaw_rad
            )
        })
        .chain([r#"{"event":"frame","peer":1,"decision":"guessed","x_m":0,"y_m":0,"yaw_rad":0,"sim_time_s":1}"#.to_string()])
        .collect::<Vec<_>>()
        .join("\n");
        let tallies = vec![Some(decisions::DecisionTally::parse(&log)), None];
        decisions::fill(&mut report, &tallies);
        fill(&mut report, &tallies, &record);
        let a0 = &report.agents[0].decisions;
        assert_eq!(
            (a0.frames_distrusted, a0.frames_relayed),
            (Some(2), Some(2))
        );
        assert_eq!(a0.frames_distrusted_wrong, Some(1));
        assert_eq!(a0.frames_relayed_wrong, Some(1));
        assert_eq!(a0.frame_decisions_unscored, Some(1));
        assert_eq!(
            a0.decision_log_malformed_lines,
            Some(1),
            "an unknown decision"
        );
        assert_eq!(report.agents[1].decisions.frames_distrusted_wrong, None);
        assert_eq!(report.team.decisions.frames_relayed_wrong, Some(1));
        let v: serde_json::Value = serde_json::from_str(&report.to_json_pretty()).unwrap();
        assert_eq!(v["agents"][0]["frames_distrusted_wrong"], 1);
        assert!(v["agents"][1]["frames_relayed"].is_null());
        fill(&mut report, &[None, None], &record);
        assert_eq!(report.team.decisions.frames_distrusted_wrong, None);
    }
}
