//! Envelopes in and out (DESIGN §2–3, §6.3): decoding and acceptance of the neighbours'
//! share envelopes next to the building of the own.
//!
//! In: an envelope is decoded as it arrives and waits until its tick is due; at tick `k`
//! the ones stamped before `k` are consumed in (tick, sender) order, and only those the
//! radio of tick `k` says were delivered reach the inbox. Out: every share period (or when
//! a neighbour asked for a resync) the changed tiles, the own recent poses, the frames in
//! use and the goal go out — after a checkpoint of the state they come from.

use std::collections::BTreeMap;

use ipc_types::envelope::{self, EnvelopeHeader, ShareBody};
use ipc_types::msg::RadioMsg;
use ipc_types::tiledelta::Inserted;
use ipc_types::tiles::VERSION_SEQ_MASK;
use ipc_types::Pose2;
use tracing::warn;

use super::Agent;
use crate::checkpoint::Checkpoint;
use crate::exploration::NeighbourView;
use crate::profile::{self, Stage};
use crate::share::Extras;

/// A robot counts as alone (sends only heartbeats) once no teammate was in radio range
/// for this many share periods: two, so one faded tick does not hold back a share.
const ALONE_AFTER_PERIODS: u64 = 2;

/// Envelopes waiting for their tick beyond this many push out the oldest (counted).
const MAX_PENDING: usize = 256;

/// An envelope received but not yet due (stamped at or after the current tick).
#[derive(Debug)]
pub(super) struct Pending {
    tick: u64,
    sender: u32,
    header: EnvelopeHeader,
    body: ShareBody,
    /// Encoded size (counted as received when the radio delivers it).
    bytes: usize,
}

/// Traffic counters of one incarnation (reported in every status).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    pub bytes_sent: u64,
    /// Bytes of the envelopes the radio delivered (what this robot really received).
    pub bytes_received: u64,
    /// Bytes of every envelope that reached this process, delivered or not.
    pub bytes_heard: u64,
    pub envelopes_sent: u64,
    pub envelopes_received: u64,
    pub envelopes_rejected: u64,
    pub max_envelope_bytes: u64,
    /// Neighbours' delta tiles that found no base here (each asked a resync).
    pub tiles_base_missing: u64,
}

/// Logs each distinct kind of bad envelope once (at most 64 kinds); every one is counted.
#[derive(Debug, Default)]
pub(super) struct RejectLog {
    seen: BTreeMap<String, ()>,
}

impl RejectLog {
    fn note(&mut self, what: String) {
        let key: String = what.chars().take(60).collect();
        if self.seen.len() < 64 && self.seen.insert(key, ()).is_none() {
            warn!("dropped share envelope: {what}");
        }
    }
}

impl Agent {
    /// An envelope from robot `service`'s share service. Decoded now, consumed when due
    /// (and counted as received only if the radio delivered it); a bad one is counted and
    /// logged once per kind.
    pub fn receive(&mut self, service: u32, bytes: &[u8]) {
        self.counters.bytes_heard += bytes.len() as u64;
        let _s = profile::scope(Stage::Decode);
        match envelope::decode(bytes) {
            Ok((header, body)) if header.sender == service => {
                if self.pending.len() >= MAX_PENDING {
                    self.pending.remove(0);
                    self.counters.envelopes_rejected += 1;
                }
                self.pending.push(Pending {
                    tick: header.tick,
                    sender: header.sender,
                    header,
                    body,
                    bytes: bytes.len(),
                });
            }
            Ok((header, _)) => {
                self.counters.envelopes_rejected += 1;
                self.rejects.note(format!(
                    "envelope on robot {service}'s service claims sender {}",
                    header.sender
                ));
            }
            Err(e) => {
                self.counters.envelopes_rejected += 1;
                self.rejects.note(format!("from robot {service}: {e}"));
            }
        }
    }

    /// Corrects the counters for an envelope [`Agent::step`] built that could not be
    /// published.
    pub fn unpublished(&mut self, bytes: usize) {
        self.counters.bytes_sent = self.counters.bytes_sent.saturating_sub(bytes as u64);
        self.counters.envelopes_sent = self.counters.envelopes_sent.saturating_sub(1);
    }

    /// Envelopes from earlier ticks, in (tick, sender) order, filtered by the radio.
    pub(super) fn consume_due(&mut self, tick: u64, radio: Option<&RadioMsg>) {
        self.pending.sort_by_key(|p| (p.tick, p.sender));
        let split = self.pending.partition_point(|p| p.tick < tick);
        let due: Vec<Pending> = self.pending.drain(..split).collect();
        for p in due {
            let delivered = radio
                .and_then(|r| r.links().iter().find(|l| l.peer == p.sender))
                .is_some_and(|l| l.delivered == 1);
            if delivered {
                self.counters.bytes_received += p.bytes as u64;
                self.counters.envelopes_received += 1;
                self.accept(tick, p);
            }
        }
    }

    /// Hands a delivered envelope to the inbox and wires what it carries into the
    /// localization (trajectory, frames, confidence) and the team map (tiles).
    fn accept(&mut self, tick: u64, p: Pending) {
        let last_heard = self.inbox.peers.get(&p.sender).map(|q| q.last_heard_tick);
        match self.inbox.accept(tick, &p.header, p.body) {
            Ok(mut acc) => {
                self.relay.heard(last_heard, tick);
                // `None` means "as in my previous envelope"; the first envelope heard from a
                // new incarnation has no previous one here, so it clears the old frames.
                let frames = acc.frames.as_deref().or(acc.new_epoch.then_some(&[][..]));
                self.loc
                    .on_share(acc.sender, &acc.trajectory, frames, acc.pose_confidence);
                if acc.new_epoch {
                    self.loc.solve_soon(acc.sender);
                    if let Some(t) = self.loc.transform_of(acc.sender) {
                        self.brain.map_mut().set_neighbour_transform(acc.sender, t);
                    }
                }
                for t in &acc.tiles {
                    let map = self.brain.map_mut();
                    if map.insert_neighbour_tile_checked(acc.sender, t) == Inserted::BaseMissing {
                        self.counters.tiles_base_missing += 1;
                        self.inbox
                            .base_missing(acc.sender, t.version & VERSION_SEQ_MASK);
                    }
                }
                for (since_epoch, since_seq) in acc.requests_for_me {
                    self.outbox.request_from(acc.sender, since_epoch, since_seq);
                }
                if let Some(s) = acc.known.take() {
                    self.summary_received(tick, acc.sender, s);
                }
            }
            Err(e) => {
                self.counters.envelopes_rejected += 1;
                self.rejects.note(e.to_string());
            }
        }
    }

    /// The teammates heard from lately, placed in the own frame where a frame is known, with
    /// the age of what was heard (the brain decides what is recent enough for what).
    pub(super) fn neighbour_views(&self, tick: u64) -> Vec<NeighbourView> {
        self.inbox
            .peers
            .iter()
            .filter(|(_, p)| p.last_heard_tick + self.neighbour_stale_ticks >= tick)
            .map(|(&id, p)| {
                let t = self.loc.transform_of(id);
                NeighbourView {
                    id,
                    pose: match (t, p.pose_odom) {
                        (Some(t), Some(q)) => Some(t.compose(&q)),
                        _ => None,
                    },
                    goal: match (t, p.goal_odom) {
                        (Some(t), Some((gx, gy))) => Some(t.transform_point(gx, gy)),
                        _ => None,
                    },
                    age_ticks: tick.saturating_sub(p.last_heard_tick),
                }
            })
            .collect()
    }

    /// No teammate was in radio range in this tick or the last [`ALONE_AFTER_PERIODS`]
    /// share periods (or none ever was, in this incarnation).
    pub(super) fn alone(&self, tick: u64) -> bool {
        let window = ALONE_AFTER_PERIODS * self.cfg.share_period_ticks.max(1);
        self.last_in_range_tick
            .is_none_or(|t| tick > t.saturating_add(window))
    }

    /// Every share period (or when answers are owed): the checkpoint first, then the
    /// envelope (counted as sent when built; see [`Agent::unpublished`]).
    pub(super) fn share(
        &mut self,
        tick: u64,
        pose: Pose2,
    ) -> (Option<Checkpoint>, Option<Vec<u8>>) {
        let me = self.cfg.robot_id as u64;
        let period = self.cfg.share_period_ticks.max(1);
        if !((tick + me).is_multiple_of(period) || self.outbox.has_answers()) {
            return (None, None);
        }
        self.place_summaries(tick);
        let _s = profile::scope(Stage::ShareBuild);
        let known = if self.alone(tick) {
            None
        } else {
            self.known_to_share(tick, ALONE_AFTER_PERIODS * period)
        };
        let dirty = self.brain.map_mut().own_mut().take_dirty_tiles();
        self.outbox.mark_dirty(dirty);
        let checkpoint = self.cfg.checkpoints.then(|| {
            let _c = profile::scope(Stage::Checkpoint);
            self.checkpoint(tick)
        });
        let extras = Extras {
            pose_odom: Some(pose),
            goal_odom: self.decision_goal,
            done: self.done,
            requests: self.inbox.requests(tick),
            trajectory: self.loc.trajectory_to_share(),
            frames: self.loc.frames_to_share(),
            pose_confidence: self.loc.pose_confidence() as f32,
            known,
            wants_known: self.wants_known(tick),
        };
        let heartbeat = tick.is_multiple_of(period * 5);
        let built = if self.cfg.quiet_when_alone && self.alone(tick) {
            // Nobody would hear tiles or a trajectory: a small heartbeat now and then, the
            // changed tiles wait for a neighbour (issue 15).
            if heartbeat {
                self.outbox.heartbeat(tick, &extras).map(Some)
            } else {
                Ok(None)
            }
        } else {
            let map = self.brain.map();
            self.outbox.build(tick, extras, heartbeat, |tx, ty, v| {
                map.own().tile(tx, ty, v)
            })
        };
        let envelope = match built {
            Ok(Some(bytes)) => {
                self.counters.bytes_sent += bytes.len() as u64;
                self.counters.envelopes_sent += 1;
                self.counters.max_envelope_bytes =
                    self.counters.max_envelope_bytes.max(bytes.len() as u64);
                Some(bytes)
            }
            Ok(None) => None,
            Err(e) => {
                warn!("cannot build a share envelope: {e}");
                None
            }
        };
        (checkpoint, envelope)
    }
}
