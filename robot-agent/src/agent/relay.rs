//! Knowledge beyond radio range (issue 15): knowledge summaries out and in.
//!
//! A robot fuses only the maps of teammates it has heard and placed. On a large building a
//! robot that met the others early went on exploring rooms they had long mapped (office
//! s4040, 6 robots: one robot explored alone for 930 s after the team had 99.8 %). So every
//! envelope may carry a [`KnownSummary`] of what the sender knows — its own observations,
//! the teammates' maps it fused and the summaries it was given — and a receiver marks those
//! cells known ([`crate::brain::Brain::mark_known_summary`]): they are no frontiers here.
//!
//! Only a robot that has not heard every teammate within [`PERIOD_S`] wants summaries (it
//! says so in its envelopes): one that hears them all fuses their maps and learns nothing
//! from a summary (on the bookstore, 3 robots, summaries placed although every robot heard
//! the others changed seeds 1, 3, 4, 6 and 7 by −27 to +33 s of mapping time for no gain).
//!
//! Out, while a neighbour in range wants them: when a teammate is met (heard for the first
//! time, or again after [`MET_AFTER_S`] of silence), and otherwise every [`PERIOD_S`] if the
//! summary changed. In, while this robot wants them: a summary is placed by the sender's
//! frame once that frame is a known start or confirmed by map matching
//! ([`crate::localization::manager::Localizer::summary_frame`]); until then the latest one
//! of each sender waits.

use std::collections::BTreeMap;

use ipc_types::knownwire::KnownSummary;
use tracing::info;

use super::Agent;
use crate::timing::rescale_ticks;

/// A summary goes out at least this often while it changes (s).
pub const PERIOD_S: f64 = 30.0;
/// A teammate heard again after this much silence counts as met (s).
pub const MET_AFTER_S: f64 = 20.0;

/// Counts of one incarnation (the "share summary" line at exit).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RelayStats {
    pub sent: u64,
    pub received: u64,
    pub applied: u64,
    /// Received while every teammate was heard (not placed).
    pub unneeded: u64,
    /// Cells the placed summaries made known here (told of and not known from the own or
    /// fused maps).
    pub cells_marked: u64,
}

/// The summary bookkeeping of one agent.
#[derive(Debug, Clone)]
pub(super) struct KnowledgeRelay {
    pub on: bool,
    period_ticks: u64,
    met_after_ticks: u64,
    last_sent_tick: Option<u64>,
    last_sent_blocks: usize,
    /// A teammate was met since the last summary went out.
    met: bool,
    /// The latest summary of each sender not yet placed.
    waiting: BTreeMap<u32, KnownSummary>,
    pub stats: RelayStats,
}

impl KnowledgeRelay {
    /// `period_s`: [`PERIOD_S`] unless tuned (`SEAL_TUNE=known_period_s=…`).
    pub fn new(on: bool, period_s: f64, control_period_s: f64) -> Self {
        let ticks = |s: f64| rescale_ticks((s * 5.0).round() as u64, control_period_s).max(1);
        KnowledgeRelay {
            on,
            period_ticks: ticks(period_s.clamp(0.2, 3600.0)),
            met_after_ticks: ticks(MET_AFTER_S),
            last_sent_tick: None,
            last_sent_blocks: 0,
            met: false,
            waiting: BTreeMap::new(),
            stats: RelayStats::default(),
        }
    }

    /// A teammate was heard at `tick`; `last_heard` is when it was heard before (`None`:
    /// never in this incarnation).
    pub fn heard(&mut self, last_heard: Option<u64>, tick: u64) {
        if last_heard.is_none_or(|t| tick.saturating_sub(t) >= self.met_after_ticks) {
            self.met = true;
        }
    }

    /// Whether a summary should be built for the share of `tick`.
    pub fn due(&self, tick: u64) -> bool {
        self.on
            && (self.met
                || self
                    .last_sent_tick
                    .is_none_or(|t| tick >= t.saturating_add(self.period_ticks)))
    }

    /// The built summary, if it goes out: always after a meeting, otherwise only when its
    /// known blocks changed since the last one sent.
    pub fn take(&mut self, tick: u64, summary: Option<KnownSummary>) -> Option<KnownSummary> {
        let met = std::mem::take(&mut self.met);
        self.last_sent_tick = Some(tick);
        let s = summary?;
        let blocks = s.known_blocks();
        if !met && blocks == self.last_sent_blocks {
            return None;
        }
        self.last_sent_blocks = blocks;
        self.stats.sent += 1;
        Some(s)
    }
}

impl Agent {
    /// Whether this robot wants summaries: some teammate was not heard within
    /// [`PERIOD_S`] (or never, in this incarnation).
    pub(super) fn wants_known(&self, tick: u64) -> bool {
        let me = self.cfg.robot_id as u32;
        let window = self.relay.period_ticks;
        self.relay.on
            && (0..self.cfg.robots as u32).filter(|&j| j != me).any(|j| {
                self.inbox
                    .peers
                    .get(&j)
                    .is_none_or(|p| tick > p.last_heard_tick.saturating_add(window))
            })
    }

    /// The knowledge summary for the share of `tick`, when one is due and a neighbour
    /// heard within `recent_ticks` wants it.
    pub(super) fn known_to_share(&mut self, tick: u64, recent_ticks: u64) -> Option<KnownSummary> {
        let wanted = self
            .inbox
            .peers
            .values()
            .any(|p| p.wants_known && p.last_heard_tick.saturating_add(recent_ticks) >= tick);
        if !wanted || !self.relay.due(tick) {
            return None;
        }
        let summary = self.brain.known_summary();
        self.relay.take(tick, summary)
    }

    /// A teammate's summary arrived: placed now if its frame allows, else kept until then.
    pub(super) fn summary_received(&mut self, tick: u64, from: u32, s: KnownSummary) {
        if !self.relay.on {
            return;
        }
        self.relay.stats.received += 1;
        if !self.wants_known(tick) {
            self.relay.stats.unneeded += 1;
            return;
        }
        self.relay.waiting.insert(from, s);
        self.place_summaries(tick);
    }

    /// Places every waiting summary whose sender's frame is good enough now (none are
    /// kept once every teammate is heard again).
    pub(super) fn place_summaries(&mut self, tick: u64) {
        if self.relay.waiting.is_empty() {
            return;
        }
        if !self.wants_known(tick) {
            self.relay.stats.unneeded += self.relay.waiting.len() as u64;
            self.relay.waiting.clear();
            return;
        }
        let ready: Vec<u32> = self
            .relay
            .waiting
            .keys()
            .copied()
            .filter(|&j| self.loc.summary_frame(j).is_some())
            .collect();
        for j in ready {
            let (Some(s), Some(t)) = (self.relay.waiting.remove(&j), self.loc.summary_frame(j))
            else {
                continue;
            };
            let cells = self.brain.mark_known_summary(&s, &t);
            self.relay.stats.applied += 1;
            self.relay.stats.cells_marked += cells as u64;
            if cells > 0 {
                info!(
                    tick,
                    from = j,
                    cells,
                    blocks = s.known_blocks(),
                    "teammate's knowledge summary placed: its cells count as known here, \
                     so frontiers there are no goals"
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(blocks: usize) -> KnownSummary {
        KnownSummary::from_fn(4, (0, 0), (blocks as u16, 1), |_, _| true)
    }

    /// A meeting sends the summary at once; otherwise it goes out every period and only
    /// when it changed; off sends nothing.
    #[test]
    fn summaries_go_out_on_meetings_and_changes() {
        let mut r = KnowledgeRelay::new(true, PERIOD_S, 0.2);
        assert!(r.due(0));
        assert_eq!(r.take(0, Some(summary(3))), Some(summary(3)));
        assert!(!r.due(10) && r.due(150));
        assert_eq!(r.take(150, Some(summary(3))), None, "unchanged");
        assert_eq!(r.take(300, Some(summary(4))), Some(summary(4)));
        r.heard(Some(290), 310);
        assert!(!r.due(310), "heard 4 s ago: not a meeting");
        r.heard(Some(200), 310);
        assert!(r.due(310));
        assert_eq!(r.take(310, Some(summary(4))), Some(summary(4)), "met");
        r.heard(None, 320);
        assert_eq!(r.take(320, None), None);
        assert_eq!(r.stats.sent, 3);
        let off = KnowledgeRelay::new(false, PERIOD_S, 0.2);
        assert!(!off.due(0));
    }
}
