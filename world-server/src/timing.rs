//! Where the lockstep clock's wall time goes (issue 15): per tick, the time spent
//! publishing (casting the scans), waiting for the agents' answers, waiting for the
//! observer after the last agent, writing the checkpoint and stepping the physics, and
//! which agent answered last. Logged once at the end of a run as "lockstep timing", so a
//! user can tell a slow agent from a slow world or a slow orchestrator. Time the clock is
//! held for a restarting agent is not in any phase (it is not the lockstep's cost).
//!
//! Pure bookkeeping: the server feeds it durations and answer order, nothing here reads a
//! clock.

use std::time::Duration;

/// The lockstep phases of one tick, in the order the server goes through them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Sensors out: the scans cast and every message published.
    Publish,
    /// From the publication until the last live agent answered.
    Agents,
    /// From the last agent's answer until the observer's acknowledgement.
    Observer,
    /// Writing the world checkpoint.
    Checkpoint,
    /// The physics step (and real-time pacing, if asked for).
    Physics,
}

const PHASES: [Phase; 5] = [
    Phase::Publish,
    Phase::Agents,
    Phase::Observer,
    Phase::Checkpoint,
    Phase::Physics,
];

impl Phase {
    fn name(self) -> &'static str {
        match self {
            Phase::Publish => "publish",
            Phase::Agents => "agents",
            Phase::Observer => "observer",
            Phase::Checkpoint => "checkpoint",
            Phase::Physics => "physics",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// Accumulated lockstep timing of a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LockstepTiming {
    ticks: u64,
    phase_s: [f64; 5],
    /// Per robot: ticks in which it was the last live agent to answer.
    last_answers: Vec<u64>,
    /// Sum over ticks of (last answer − first answer).
    spread_s: f64,
}

impl LockstepTiming {
    pub fn new(robots: usize) -> Self {
        Self {
            last_answers: vec![0; robots],
            ..Self::default()
        }
    }

    /// Adds `d` to `phase` of the tick in flight.
    pub fn add(&mut self, phase: Phase, d: Duration) {
        self.phase_s[phase.index()] += d.as_secs_f64();
    }

    /// Closes a tick whose agents answered at these offsets from the publication (`None`:
    /// not live or never answered).
    pub fn end_tick(&mut self, answered_after: &[Option<Duration>]) {
        self.ticks += 1;
        let answered = answered_after
            .iter()
            .enumerate()
            .filter_map(|(i, d)| d.map(|d| (i, d)));
        let Some((last, last_d)) = answered.clone().max_by_key(|&(i, d)| (d, usize::MAX - i))
        else {
            return;
        };
        let first_d = answered.map(|(_, d)| d).min().unwrap_or(last_d);
        if let Some(n) = self.last_answers.get_mut(last) {
            *n += 1;
        }
        self.spread_s += (last_d - first_d).as_secs_f64();
    }

    /// Ticks closed.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Seconds spent in `phase` so far.
    pub fn phase_s(&self, phase: Phase) -> f64 {
        self.phase_s[phase.index()]
    }

    /// Ticks in which each robot answered last.
    pub fn last_answers(&self) -> &[u64] {
        &self.last_answers
    }

    /// [`Self::last_answers`] as a JSON array (a log field the orchestrator reads back).
    pub fn last_answers_json(&self) -> String {
        let items: Vec<String> = self.last_answers.iter().map(u64::to_string).collect();
        format!("[{}]", items.join(","))
    }

    /// Sum over ticks of the time between the first and the last answer (s).
    pub fn spread_s(&self) -> f64 {
        self.spread_s
    }

    /// One readable line: each phase's total and share, the mean spread between the
    /// first and the last answer, and who answered last how often.
    pub fn summary(&self) -> String {
        let total: f64 = self.phase_s.iter().sum();
        let mut s = String::new();
        for p in PHASES {
            let v = self.phase_s(p);
            let share = if total > 0.0 { 100.0 * v / total } else { 0.0 };
            s.push_str(&format!("{} {:.3} s ({:.0} %), ", p.name(), v, share));
        }
        let per_tick_ms = |v: f64| {
            if self.ticks == 0 {
                0.0
            } else {
                1e3 * v / self.ticks as f64
            }
        };
        s.push_str(&format!(
            "{:.2} ms per tick, first-to-last answer {:.2} ms per tick; last to answer: {:?}",
            per_tick_ms(total),
            per_tick_ms(self.spread_s),
            self.last_answers
        ));
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Option<Duration> {
        Some(Duration::from_millis(v))
    }

    #[test]
    fn phases_add_up_and_the_last_answer_is_counted() {
        let mut t = LockstepTiming::new(3);
        t.add(Phase::Publish, Duration::from_millis(2));
        t.add(Phase::Agents, Duration::from_millis(10));
        t.end_tick(&[ms(4), ms(10), ms(7)]);
        t.add(Phase::Agents, Duration::from_millis(6));
        t.end_tick(&[ms(6), None, ms(1)]);
        assert_eq!(t.ticks(), 2);
        assert!((t.phase_s(Phase::Agents) - 0.016).abs() < 1e-12);
        assert_eq!(t.last_answers(), &[1, 1, 0]);
        assert_eq!(t.last_answers_json(), "[1,1,0]");
        assert!((t.spread_s() - 0.011).abs() < 1e-12);
        // Spreads 6 ms and 5 ms: 5.5 ms per tick.
        assert!(t.summary().contains("first-to-last answer 5.50 ms"));
        assert!(t.summary().contains("agents 0.016 s (89 %)"));
    }

    #[test]
    fn a_tick_nobody_answered_counts_no_one_and_ties_go_to_the_lower_id() {
        let mut t = LockstepTiming::new(2);
        t.end_tick(&[None, None]);
        t.end_tick(&[ms(3), ms(3)]);
        assert_eq!(t.ticks(), 2);
        assert_eq!(t.last_answers(), &[1, 0]);
        // More robots answering than configured: counted in the spread, never a panic.
        t.end_tick(&[ms(1), ms(2), ms(9)]);
        assert_eq!(t.last_answers(), &[1, 0]);
    }
}
