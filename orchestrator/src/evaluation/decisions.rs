//! The agents' decision logs (`logs/decisions-<i>.jsonl`, issue 12 item 3) counted into
//! report.json: new goals by source, drops by reason, "done" declarations.
//!
//! Each line is one JSON object `{"robot", "sim_time_s", "tick", "event", …}` with `event`
//! one of `goal` (with `source` frontier | region | market | fallback and `kept`: the same
//! goal area as before), `drop` (with `reason`), `done`, `resumed`, `recovery`,
//! `loop-closure` (with `accepted` and the two key frames' `odom` positions
//! `old_x_m, old_y_m, new_x_m, new_y_m`, drawn on the trajectory plot), `frame` (with
//! `decision` distrusted | relayed, `peer` and the frame `x_m, y_m, yaw_rad`, scored by
//! [`crate::evaluation::frames`]). A restarted agent
//! appends to the same file. Reading is forgiving: a line that is not such an object (a
//! truncated last line of a killed agent, an unknown event, a goal without a known source or
//! `kept`) is skipped and counted; empty lines are ignored.

use std::collections::BTreeMap;
use std::path::Path;

use crate::evaluation::schema::{DecisionCounts, GoalSources, Report};

/// Everything one decision log says.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DecisionTally {
    /// New goals (`"kept": false`) by source.
    pub new_goals: GoalSources,
    /// Every goal event.
    pub goals_total: u64,
    pub drops: BTreeMap<String, u64>,
    pub done: u64,
    pub resumed: u64,
    /// "recovery" events (stuck body: barrier window or safety-stop back-off).
    pub recoveries: u64,
    pub closures_accepted: u64,
    pub closures_rejected: u64,
    /// Accepted closures as lines between their key frames (own `odom` frame, m).
    pub closure_lines: Vec<ClosureLine>,
    /// "frame" events: decisions about neighbours' frames.
    pub frames: Vec<FrameLine>,
    pub malformed: u64,
}

/// A "frame" event: at `sim_time_s` the agent distrusted (`relayed` false) or took through
/// a teammate (`relayed` true) the frame `odom_self_from_odom_peer` of `peer`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameLine {
    pub sim_time_s: f64,
    pub peer: usize,
    pub relayed: bool,
    pub frame: ipc_types::Pose2,
}

/// The frame line of a `frame` event, `None` when a field is missing or unknown.
fn frame_line(obj: &serde_json::Map<String, serde_json::Value>) -> Option<FrameLine> {
    let f = |k: &str| {
        obj.get(k)
            .and_then(|v| v.as_f64())
            .filter(|v| v.is_finite())
    };
    let relayed = match obj.get("decision").and_then(|d| d.as_str())? {
        "distrusted" => false,
        "relayed" => true,
        _ => return None,
    };
    Some(FrameLine {
        sim_time_s: f("sim_time_s")?,
        peer: usize::try_from(obj.get("peer")?.as_u64()?).ok()?,
        relayed,
        frame: ipc_types::Pose2::new(f("x_m")?, f("y_m")?, f("yaw_rad")?),
    })
}

/// An accepted loop closure: the old and the new key frame's positions in the agent's own
/// `odom` frame.
pub type ClosureLine = ((f64, f64), (f64, f64));

/// The closure line of a `loop-closure` event, `None` when a position is missing.
fn closure_line(obj: &serde_json::Map<String, serde_json::Value>) -> Option<ClosureLine> {
    let f = |k: &str| {
        obj.get(k)
            .and_then(|v| v.as_f64())
            .filter(|v| v.is_finite())
    };
    Some((
        (f("old_x_m")?, f("old_y_m")?),
        (f("new_x_m")?, f("new_y_m")?),
    ))
}

impl DecisionTally {
    /// Counts one line; false when it was skipped as malformed.
    fn add_line(&mut self, line: &str) -> bool {
        let Ok(serde_json::Value::Object(obj)) = serde_json::from_str::<serde_json::Value>(line)
        else {
            return false;
        };
        match obj.get("event").and_then(|e| e.as_str()) {
            Some("goal") => {
                let kept = obj.get("kept").and_then(|k| k.as_bool());
                let source = obj.get("source").and_then(|s| s.as_str());
                let slot = match source {
                    Some("frontier") => &mut self.new_goals.frontier,
                    Some("region") => &mut self.new_goals.region,
                    Some("market") => &mut self.new_goals.market,
                    Some("fallback") => &mut self.new_goals.fallback,
                    _ => return false,
                };
                let Some(kept) = kept else {
                    return false;
                };
                if !kept {
                    *slot += 1;
                }
                self.goals_total += 1;
            }
            Some("drop") => {
                let Some(reason) = obj.get("reason").and_then(|r| r.as_str()) else {
                    return false;
                };
                *self.drops.entry(reason.to_string()).or_insert(0) += 1;
            }
            Some("done") => self.done += 1,
            Some("resumed") => self.resumed += 1,
            Some("recovery") => self.recoveries += 1,
            Some("frame") => {
                let Some(line) = frame_line(&obj) else {
                    return false;
                };
                self.frames.push(line);
            }
            Some("loop-closure") => match obj.get("accepted").and_then(|a| a.as_bool()) {
                Some(true) => {
                    let Some(line) = closure_line(&obj) else {
                        return false;
                    };
                    self.closures_accepted += 1;
                    self.closure_lines.push(line);
                }
                Some(false) => self.closures_rejected += 1,
                None => return false,
            },
            _ => return false,
        }
        true
    }

    /// Tallies the text of a log.
    pub fn parse(text: &str) -> DecisionTally {
        let mut t = DecisionTally::default();
        for line in text.lines() {
            let line = line.trim();
            if !line.is_empty() && !t.add_line(line) {
                t.malformed += 1;
            }
        }
        t
    }

    fn merge(&mut self, other: &DecisionTally) {
        self.new_goals.frontier += other.new_goals.frontier;
        self.new_goals.region += other.new_goals.region;
        self.new_goals.market += other.new_goals.market;
        self.new_goals.fallback += other.new_goals.fallback;
        self.goals_total += other.goals_total;
        for (k, v) in &other.drops {
            *self.drops.entry(k.clone()).or_insert(0) += v;
        }
        self.done += other.done;
        self.resumed += other.resumed;
        self.recoveries += other.recoveries;
        self.closures_accepted += other.closures_accepted;
        self.closures_rejected += other.closures_rejected;
        self.frames.extend(other.frames.iter().copied());
        self.malformed += other.malformed;
    }

    /// The report.json fields of this tally.
    pub fn counts(&self) -> DecisionCounts {
        DecisionCounts {
            goal_sources: Some(self.new_goals),
            goals_total: Some(self.goals_total),
            drops: Some(self.drops.clone()),
            done_declarations: Some(self.done),
            resumptions: Some(self.resumed),
            recoveries: Some(self.recoveries),
            loop_closures_accepted: Some(self.closures_accepted),
            loop_closures_rejected: Some(self.closures_rejected),
            decision_log_malformed_lines: Some(self.malformed),
            frames_distrusted: Some(self.frames.iter().filter(|f| !f.relayed).count() as u64),
            frames_relayed: Some(self.frames.iter().filter(|f| f.relayed).count() as u64),
            // Scored against the truth by `evaluation::frames`.
            frames_distrusted_wrong: None,
            frames_relayed_wrong: None,
            frame_decisions_unscored: None,
        }
    }
}

/// `logs/decisions-<id>.jsonl` of each agent id (None when the file is missing or
/// unreadable).
pub fn read_logs(
    logs_dir: &Path,
    ids: impl IntoIterator<Item = usize>,
) -> Vec<Option<DecisionTally>> {
    ids.into_iter()
        .map(|id| {
            let path = logs_dir.join(format!("decisions-{id}.jsonl"));
            // Read as bytes: a torn multi-byte character must not lose the whole file.
            std::fs::read(&path)
                .ok()
                .map(|b| DecisionTally::parse(&String::from_utf8_lossy(&b)))
        })
        .collect()
}

/// Fills the decision fields of `report` from the agents' tallies (in `report.agents`
/// order): per agent its own, the team their sum (null when no agent has a log) and
/// `region_goal_share`.
pub fn fill(report: &mut Report, tallies: &[Option<DecisionTally>]) {
    let mut team: Option<DecisionTally> = None;
    for (agent, tally) in report.agents.iter_mut().zip(tallies) {
        agent.decisions = tally
            .as_ref()
            .map(DecisionTally::counts)
            .unwrap_or_default();
        if let Some(t) = tally {
            team.get_or_insert_with(DecisionTally::default).merge(t);
        }
    }
    report.team.decisions = team.as_ref().map(DecisionTally::counts).unwrap_or_default();
    report.team.region_goal_share = team.and_then(|t| {
        let all = t.new_goals.total();
        (all > 0).then(|| t.new_goals.region as f64 / all as f64)
    });
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::fixtures::{boxed_world, flood, sample_record};
    use crate::evaluation::metrics::evaluate_with_reachable;

    const LOG: &str = r#"{"event":"goal","frontiers":8,"kept":false,"reason":"start","robot":0,"sim_time_s":0.0,"source":"frontier","terms":{"gain":20.0,"overlap":null,"path_m":0.0,"utility":5.0},"tick":0,"tight":false,"x_m":0.025,"y_m":0.025}
{"event":"goal","kept":true,"reason":"periodic","robot":0,"sim_time_s":3.0,"source":"frontier","tick":15}
{"event":"goal","kept":false,"reason":"periodic","robot":0,"sim_time_s":6.0,"source":"region","tick":30}
{"event":"goal","kept":false,"reason":"no-goal","robot":0,"sim_time_s":6.2,"source":"region","tick":31}
{"event":"drop","reason":"no-progress","robot":0,"sim_time_s":7.0,"tick":35,"x_m":1.0,"y_m":2.0,"count":1}
{"event":"drop","reason":"predicted-occupied","robot":0,"tick":36,"count":12}
{"event":"drop","reason":"predicted-occupied","robot":0,"tick":37,"count":3}
{"event":"done","robot":0,"tick":40,"frontiers_left":2}

{"event":"resumed","robot":0,"tick":41}
{"event":"goal","kept":false,"source":"teleport","tick":42}
{"event":"goal","source":"market","tick":43}
{"event":"drop","tick":44}
{"event":"nap","tick":45}
{"event":"loop-closure","tick":50,"accepted":true,"reason":null,"old_keyframe":3,"new_keyframe":40,"old_x_m":1.0,"old_y_m":2.0,"new_x_m":1.2,"new_y_m":2.1}
{"event":"loop-closure","tick":60,"accepted":false,"reason":"too few inliers","old_keyframe":4,"new_keyframe":44,"old_x_m":1.0,"old_y_m":2.0,"new_x_m":1.2,"new_y_m":2.1}
{"event":"loop-closure","tick":61,"accepted":true,"old_x_m":1.0}
[1, 2]
{"event":"goal","kept":false,"sour"#;

    #[test]
    fn counts_every_event_and_skips_malformed_lines() {
        let t = DecisionTally::parse(LOG);
        assert_eq!(
            t.new_goals,
            GoalSources {
                frontier: 1,
                region: 2,
                market: 0,
                fallback: 0
            }
        );
        assert_eq!(t.goals_total, 4);
        assert_eq!(t.drops.get("no-progress"), Some(&1));
        assert_eq!(t.drops.get("predicted-occupied"), Some(&2));
        assert_eq!(t.done, 1);
        assert_eq!(t.resumed, 1);
        assert_eq!((t.closures_accepted, t.closures_rejected), (1, 1));
        assert_eq!(t.closure_lines, vec![((1.0, 2.0), (1.2, 2.1))]);
        // Unknown source, missing kept, drop without reason, unknown event, not an
        // object, accepted closure without its positions, truncated.
        assert_eq!(t.malformed, 7);
        assert_eq!(DecisionTally::parse(""), DecisionTally::default());
    }

    #[test]
    fn fills_agents_team_and_region_share() {
        let world = boxed_world(10, 10, 0.0, 0.0);
        let record = sample_record(&world);
        let mut report = evaluate_with_reachable(&record, &world, &flood(&world, &[(0.25, 0.25)]));
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("decisions-0.jsonl"), LOG).unwrap();
        // Agent 1 has no log (an agent of an older build, or logs elsewhere).
        let tallies = read_logs(dir.path(), report.agents.iter().map(|a| a.id));
        assert!(tallies[0].is_some() && tallies[1].is_none());
        fill(&mut report, &tallies);
        let a0 = &report.agents[0].decisions;
        assert_eq!(a0.goal_sources.unwrap().total(), 3);
        assert_eq!(a0.done_declarations, Some(1));
        assert_eq!(a0.decision_log_malformed_lines, Some(7));
        assert_eq!(a0.loop_closures_accepted, Some(1));
        assert_eq!(a0.loop_closures_rejected, Some(1));
        assert_eq!(report.agents[1].decisions, DecisionCounts::default());
        assert_eq!(report.team.decisions.goals_total, Some(4));
        assert!((report.team.region_goal_share.unwrap() - 2.0 / 3.0).abs() < 1e-12);
        let v: serde_json::Value = serde_json::from_str(&report.to_json_pretty()).unwrap();
        assert_eq!(v["agents"][0]["goal_sources"]["region"], 2);
        assert_eq!(v["agents"][0]["drops"]["predicted-occupied"], 2);
        assert!(v["agents"][1]["goal_sources"].is_null());
        assert_eq!(v["team"]["done_declarations"], 1);
        assert_eq!(v["agents"][0]["loop_closures_accepted"], 1);
        assert_eq!(v["team"]["loop_closures_rejected"], 1);
        // No log at all: every field null.
        fill(&mut report, &[None, None]);
        assert_eq!(report.team.decisions, DecisionCounts::default());
        assert_eq!(report.team.region_goal_share, None);
    }
}
