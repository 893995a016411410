//! The share protocol on top of the envelope codec (DESIGN §2, §6.3, §9).
//!
//! Sending ([`Outbox`]): every share period an agent broadcasts the tiles of its own map that
//! changed since it last sent them, stamped with the envelope's sequence number. Each tile
//! remembers the sequence number of the envelope that last carried a change of it, so a
//! neighbour that asks "everything since sequence s" (a [`ResyncRequest`]; s = 0 is a full
//! resync) gets exactly those tiles plus a [`ResyncCover`] saying the answer is complete.
//!
//! Receiving ([`Inbox`]): per sender the receiver tracks the epoch (incarnation) and the
//! sequence number up to which it holds every change. A gap (an envelope lost to the radio),
//! a new sender or a restarted one (new epoch) makes it ask for a resync. Tile versions are
//! stored as `epoch << 40 | seq`, so a restarted sender's tiles replace its old ones.

mod change;
#[cfg(test)]
mod delta_tests;

use std::collections::{BTreeMap, BTreeSet};

use ipc_types::envelope::{
    self, EnvelopeError, EnvelopeHeader, FrameEstimate, KnownSummary, ResyncCover, ResyncRequest,
    ShareBody, TrajPoint,
};
use ipc_types::tiledelta;
use ipc_types::tiles::Tile;
use ipc_types::Pose2;

/// Re-ask for a resync when no answer came within this many ticks.
pub const RESYNC_RETRY_TICKS: u64 = 25;

pub use ipc_types::tiles::composite_version;

/// How the changed tiles went out ([`Outbox::delta`]); counted when put into an
/// envelope, so a tile of an envelope split for size counts again when it goes out later.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OutboxStats {
    pub delta_tiles: u64,
    pub full_tiles: u64,
}

/// What the sender says about itself besides tiles.
#[derive(Debug, Clone, Default)]
pub struct Extras {
    pub pose_odom: Option<Pose2>,
    pub goal_odom: Option<(f64, f64)>,
    pub done: bool,
    pub requests: Vec<ResyncRequest>,
    /// Recent own-pose estimates (localization modes without known starts); a non-empty
    /// trajectory makes the envelope go out even with no changed tile.
    pub trajectory: Vec<TrajPoint>,
    pub frames: Vec<FrameEstimate>,
    pub pose_confidence: f32,
    /// The knowledge summary, when one is due ([`ipc_types::knownwire`]).
    pub known: Option<KnownSummary>,
    /// This robot wants its neighbours' summaries.
    pub wants_known: bool,
}

/// Sender side.
#[derive(Debug, Clone)]
pub struct Outbox {
    pub robot: u32,
    pub epoch: u32,
    pub seq: u64,
    tile_seq: BTreeMap<(i32, i32), u64>,
    unsent: BTreeSet<(i32, i32)>,
    /// requester → smallest `since_seq` asked for.
    answers: BTreeMap<u32, u64>,
    /// Each tile's content as last sent ([`change::significant`] compares with it; not
    /// checkpointed: a restarted agent sends its next changes in full).
    sent: BTreeMap<(i32, i32), Tile>,
    /// Tiles whose version some receiver holds with other content than `sent` (a resync
    /// answer carries the current content under the old version): their next change goes
    /// out in full, not as a delta.
    stale_base: BTreeSet<(i32, i32)>,
    unchanged_skipped: u64,
    /// The frame estimates of the last envelope built (`None`: none built yet in this
    /// incarnation). Unchanged frames are left out ([`ShareBody::frames`] `None`) except on
    /// heartbeats and in resync answers, so a receiver that missed a change is brought up
    /// to date within a heartbeat period.
    frames_sent: Option<Vec<FrameEstimate>>,
    /// Envelopes that left their frames out because they had not changed.
    pub frames_skipped: u64,
    /// Send a changed tile as its difference to the content last sent ([`tiledelta`]);
    /// default on. The receivers store the same tiles either way.
    pub delta: bool,
    pub stats: OutboxStats,
    /// A tile whose values only drifted ([`change::Change::Drift`]) is resent at most every
    /// this many envelopes (default 4: 4 s at the default share period; a class change goes
    /// out at once — holding those back too, at most every second envelope, cost the
    /// bookstore seed-1 run 17 s of mapping time and ATE 0.068 → 0.096 m).
    pub drift_min_envelopes: u64,
    pub zstd_level: i32,
}

impl Outbox {
    pub fn new(robot: u32, epoch: u32) -> Self {
        Self {
            robot,
            epoch,
            seq: 0,
            tile_seq: BTreeMap::new(),
            unsent: BTreeSet::new(),
            answers: BTreeMap::new(),
            sent: BTreeMap::new(),
            stale_base: BTreeSet::new(),
            unchanged_skipped: 0,
            frames_sent: None,
            frames_skipped: 0,
            delta: true,
            stats: OutboxStats::default(),
            drift_min_envelopes: 4,
            // Level 9, not 3: 5 % fewer bytes on the bookstore (seed 1) for ≈ 0.1 ms per
            // envelope of a few kB.
            zstd_level: 9,
        }
    }

    /// Restores the bookkeeping of a checkpoint (the epoch is the new incarnation's).
    pub fn restore(&mut self, seq: u64, tile_seq: &[((i32, i32), u64)], unsent: &[(i32, i32)]) {
        self.seq = seq;
        self.tile_seq = tile_seq.iter().copied().collect();
        self.unsent = unsent.iter().copied().collect();
    }

    pub fn tile_seq(&self) -> Vec<((i32, i32), u64)> {
        self.tile_seq.iter().map(|(k, v)| (*k, *v)).collect()
    }

    pub fn unsent(&self) -> Vec<(i32, i32)> {
        self.unsent.iter().copied().collect()
    }

    pub fn mark_dirty(&mut self, tiles: impl IntoIterator<Item = (i32, i32)>) {
        self.unsent.extend(tiles);
    }

    pub fn has_answers(&self) -> bool {
        !self.answers.is_empty()
    }

    /// A neighbour asked for everything since `since_seq` of epoch `since_epoch`.
    pub fn request_from(&mut self, requester: u32, since_epoch: u32, since_seq: u64) {
        // The requester's knowledge of an older epoch of ours says nothing about this one.
        let since = if since_epoch == self.epoch {
            since_seq
        } else {
            0
        };
        let e = self.answers.entry(requester).or_insert(since);
        *e = (*e).min(since);
    }

    /// Builds the next envelope, or `None` when there is nothing worth sending and
    /// `heartbeat` is false. `tile_of(tx, ty, version)` returns the current content of an
    /// own tile. A changed tile whose content is not [`change::significant`]ly different
    /// from what was last sent is left out (it stays as sent) and counted
    /// ([`Self::unchanged_skipped`]).
    pub fn build(
        &mut self,
        tick: u64,
        extras: Extras,
        heartbeat: bool,
        mut tile_of: impl FnMut(i32, i32, u64) -> Option<Tile>,
    ) -> Result<Option<Vec<u8>>, EnvelopeError> {
        let changed = self.fresh_changes(&mut tile_of);
        if changed.is_empty()
            && self.answers.is_empty()
            && extras.requests.is_empty()
            && extras.trajectory.is_empty()
            && !heartbeat
        {
            return Ok(None);
        }
        let seq = self.next_seq()?;
        let mut tiles: BTreeMap<(i32, i32), Tile> = BTreeMap::new();
        let answer_since = self.answers.values().copied().min();
        for (key, mut t) in changed.iter().cloned() {
            t.version = seq;
            let t = self.as_delta(key, t, answer_since);
            tiles.insert(key, t);
        }
        if let Some(since) = answer_since {
            let owed: Vec<((i32, i32), u64)> = self
                .tile_seq
                .iter()
                .filter(|(k, &s)| s > since && !tiles.contains_key(k))
                .map(|(k, s)| (*k, *s))
                .collect();
            for ((tx, ty), v) in owed {
                if let Some(t) = tile_of(tx, ty, v) {
                    if self.sent.get(&(tx, ty)).is_some_and(|s| s.data != t.data) {
                        self.stale_base.insert((tx, ty));
                    }
                    tiles.insert((tx, ty), t);
                }
            }
        }
        let mut tiles: Vec<Tile> = tiles.into_values().collect();
        let mut covers: Vec<ResyncCover> = self
            .answers
            .iter()
            .map(|(&r, &since)| ResyncCover {
                for_robot: r,
                since_seq: since,
            })
            .collect();
        let header = self.header(seq, tick);
        let frames = self.frames_to_send(&extras.frames, heartbeat || !covers.is_empty());
        loop {
            let body = ShareBody {
                pose_odom: extras.pose_odom,
                goal_odom: extras.goal_odom,
                done: extras.done,
                tiles: tiles.clone(),
                resync_requests: extras.requests.clone(),
                covers: covers.clone(),
                trajectory: extras.trajectory.clone(),
                frames: frames.clone(),
                pose_confidence: extras.pose_confidence,
                known: extras.known.clone(),
                wants_known: extras.wants_known,
            };
            match envelope::encode(&header, &body, self.zstd_level) {
                Ok(bytes) => {
                    if !covers.is_empty() {
                        self.answers.clear();
                    }
                    match frames {
                        Some(f) => self.frames_sent = Some(f),
                        None => self.frames_skipped += 1,
                    }
                    self.record_sent(seq, &tiles, &changed);
                    return Ok(Some(bytes));
                }
                Err(EnvelopeError::EncodeTooLarge(_)) if tiles.len() > 1 => {
                    // Too much for one envelope: send the first half now, the rest stays
                    // unsent (and any answer stays pending, so it is completed later).
                    let keep = tiles.len() / 2;
                    for t in tiles.drain(keep..) {
                        if changed.iter().any(|(k, _)| *k == (t.tx, t.ty)) {
                            self.unsent.insert((t.tx, t.ty));
                        }
                    }
                    covers.clear();
                }
                Err(e) => return Err(e),
            }
        }
    }

    /// A heartbeat for a robot with nobody in radio range (issue 15): who it is, where and
    /// whether it is done — no tiles, trajectory, frames or answers. The changed tiles stay
    /// unsent (they go out once a neighbour is in range); pending answers are dropped (the
    /// requester is out of range and asks again).
    pub fn heartbeat(&mut self, tick: u64, extras: &Extras) -> Result<Vec<u8>, EnvelopeError> {
        let seq = self.next_seq()?;
        self.answers.clear();
        let body = ShareBody {
            pose_odom: extras.pose_odom,
            goal_odom: extras.goal_odom,
            done: extras.done,
            pose_confidence: extras.pose_confidence,
            wants_known: extras.wants_known,
            ..ShareBody::default()
        };
        envelope::encode(&self.header(seq, tick), &body, self.zstd_level)
    }

    /// The frames for the next envelope: `None` when they equal the last ones sent and
    /// `refresh` is false.
    fn frames_to_send(
        &self,
        frames: &[FrameEstimate],
        refresh: bool,
    ) -> Option<Vec<FrameEstimate>> {
        let same = self.frames_sent.as_deref() == Some(frames);
        (refresh || !same).then(|| frames.to_vec())
    }

    /// Changed tiles sent so far that were left out because their content had not changed.
    pub fn unchanged_skipped(&self) -> u64 {
        self.unchanged_skipped
    }

    fn next_seq(&mut self) -> Result<u64, EnvelopeError> {
        // A restored checkpoint (corrupt but checksummed) may carry any sequence number.
        self.seq = self.seq.checked_add(1).ok_or_else(|| {
            EnvelopeError::Encode("the sequence numbers of this epoch are exhausted".into())
        })?;
        Ok(self.seq)
    }

    fn header(&self, seq: u64, tick: u64) -> EnvelopeHeader {
        EnvelopeHeader {
            sender: self.robot,
            epoch: self.epoch,
            seq,
            tick,
        }
    }

    /// The unsent tiles worth sending now, with their content: a class change always, a
    /// drift once the tile's last send is `drift_min_envelopes` envelopes old (until then
    /// it stays unsent); the others are dropped from `unsent`.
    fn fresh_changes(
        &mut self,
        tile_of: &mut impl FnMut(i32, i32, u64) -> Option<Tile>,
    ) -> Vec<((i32, i32), Tile)> {
        let mut out = Vec::new();
        let mut held = Vec::new();
        for (tx, ty) in std::mem::take(&mut self.unsent) {
            let Some(t) = tile_of(tx, ty, 0) else {
                continue;
            };
            let change = self
                .sent
                .get(&(tx, ty))
                .map_or(change::Change::Class, |s| change::compare(s, &t));
            let recent = self.tile_seq.get(&(tx, ty)).is_some_and(|&s| {
                self.seq.saturating_add(1).saturating_sub(s) < self.drift_min_envelopes
            });
            match change {
                change::Change::None => self.unchanged_skipped += 1,
                change::Change::Drift if recent => held.push((tx, ty)),
                _ => out.push(((tx, ty), t)),
            }
        }
        self.unsent.extend(held);
        out
    }

    /// `t` (a changed tile at the envelope's sequence number) as a delta against the content
    /// last sent for it, when every receiver that holds that version holds that content and
    /// none being answered (`answer_since`: the oldest sequence number a resync asks from)
    /// lacks it; otherwise `t` itself.
    fn as_delta(&mut self, key: (i32, i32), t: Tile, answer_since: Option<u64>) -> Tile {
        let base = self.sent.get(&key).zip(self.tile_seq.get(&key));
        let delta = match base {
            Some((b, &base_seq))
                if self.delta
                    && !self.stale_base.contains(&key)
                    && answer_since.is_none_or(|since| base_seq <= since) =>
            {
                tiledelta::encode(b, &t, base_seq)
            }
            _ => None,
        };
        match delta {
            Some(d) => {
                self.stats.delta_tiles += 1;
                d
            }
            None => {
                self.stats.full_tiles += 1;
                t
            }
        }
    }

    /// The changed tiles that went out in envelope `seq` now carry that sequence number.
    fn record_sent(&mut self, seq: u64, sent: &[Tile], changed: &[((i32, i32), Tile)]) {
        for (key, t) in changed {
            if sent.iter().any(|s| (s.tx, s.ty) == *key) {
                self.tile_seq.insert(*key, seq);
                self.sent.insert(*key, t.clone());
                self.stale_base.remove(key);
            }
        }
    }
}

/// What the receiver knows of one sender.
#[derive(Debug, Clone, Default)]
pub struct PeerState {
    pub epoch: u32,
    pub synced_upto: u64,
    /// The receiver needs everything after `synced_upto`.
    pub needs_resync: bool,
    pub requested_at_tick: Option<u64>,
    pub pose_odom: Option<Pose2>,
    pub goal_odom: Option<(f64, f64)>,
    pub done: bool,
    pub last_heard_tick: u64,
    /// The sender wants knowledge summaries (as of its last envelope).
    pub wants_known: bool,
}

/// The result of accepting one envelope.
#[derive(Debug, Clone, Default)]
pub struct Accepted {
    pub sender: u32,
    /// Tiles with composite versions, ready for a [`ipc_types::tiles::TileStore`].
    pub tiles: Vec<Tile>,
    /// Resync requests addressed to the receiver: (since_epoch, since_seq).
    pub requests_for_me: Vec<(u32, u64)>,
    /// The sender restarted (or is new): a map of its older epoch may be stale.
    pub new_epoch: bool,
    /// The sender's recent own-pose estimates.
    pub trajectory: Vec<TrajPoint>,
    /// The sender's estimates of other robots' frames (`None`: unchanged since its
    /// previous envelope).
    pub frames: Option<Vec<FrameEstimate>>,
    /// The sender's own-pose confidence.
    pub pose_confidence: f32,
    /// The sender's knowledge summary, if it sent one.
    pub known: Option<KnownSummary>,
}

/// Receiver side.
#[derive(Debug, Clone)]
pub struct Inbox {
    pub me: u32,
    pub robots: u32,
    pub peers: BTreeMap<u32, PeerState>,
}

impl Inbox {
    pub fn new(me: u32, robots: u32) -> Self {
        Self {
            me,
            robots,
            peers: BTreeMap::new(),
        }
    }

    /// Accepts a decoded envelope; `Err` for envelopes that must be dropped (own, or from an
    /// id outside the team).
    pub fn accept(
        &mut self,
        tick: u64,
        header: &EnvelopeHeader,
        body: ShareBody,
    ) -> Result<Accepted, String> {
        if header.sender == self.me {
            return Err("envelope claims to come from this robot".into());
        }
        if header.sender >= self.robots {
            return Err(format!(
                "sender id {} is outside the team of {}",
                header.sender, self.robots
            ));
        }
        let peer = self.peers.entry(header.sender).or_default();
        let mut new_epoch = false;
        if peer.epoch != header.epoch {
            if header.epoch < peer.epoch {
                return Err(format!(
                    "envelope of an older epoch {} (current {})",
                    header.epoch, peer.epoch
                ));
            }
            *peer = PeerState {
                epoch: header.epoch,
                needs_resync: true,
                ..PeerState::default()
            };
            new_epoch = true;
        }
        // A cover of an envelope claiming sequence u64::MAX leaves `synced_upto` there;
        // nothing can follow it in this epoch.
        match peer.synced_upto.checked_add(1) {
            Some(next) if header.seq == next => peer.synced_upto = header.seq,
            Some(next) if header.seq > next => peer.needs_resync = true,
            _ => {}
        }
        for c in &body.covers {
            if c.for_robot == self.me && c.since_seq <= peer.synced_upto {
                peer.synced_upto = peer.synced_upto.max(header.seq);
                peer.needs_resync = false;
                peer.requested_at_tick = None;
            }
        }
        if !peer.needs_resync {
            peer.requested_at_tick = None;
        }
        peer.pose_odom = body.pose_odom;
        peer.goal_odom = body.goal_odom;
        peer.done = body.done;
        peer.last_heard_tick = tick;
        peer.wants_known = body.wants_known;
        let tiles = body
            .tiles
            .into_iter()
            .map(|mut t| {
                t.version = composite_version(header.epoch, t.version);
                t
            })
            .collect();
        let requests_for_me = body
            .resync_requests
            .iter()
            .filter(|r| r.to == self.me)
            .map(|r| (r.since_epoch, r.since_seq))
            .collect();
        Ok(Accepted {
            sender: header.sender,
            tiles,
            requests_for_me,
            new_epoch,
            trajectory: body.trajectory,
            frames: body.frames,
            pose_confidence: body.pose_confidence,
            known: body.known,
        })
    }

    /// A delta tile of `sender` at its sequence number `seq` found no base here (the envelope
    /// that carried the base was lost): ask for everything from before `seq`, whose answer
    /// carries the tile in full.
    pub fn base_missing(&mut self, sender: u32, seq: u64) {
        let Some(peer) = self.peers.get_mut(&sender) else {
            return;
        };
        let before = seq.saturating_sub(1);
        if !peer.needs_resync || peer.synced_upto > before {
            peer.requested_at_tick = None;
        }
        peer.synced_upto = peer.synced_upto.min(before);
        peer.needs_resync = true;
    }

    /// Resync requests to send now.
    pub fn requests(&mut self, tick: u64) -> Vec<ResyncRequest> {
        let mut out = Vec::new();
        for (&id, p) in self.peers.iter_mut() {
            if !p.needs_resync {
                continue;
            }
            let due = match p.requested_at_tick {
                None => true,
                Some(t) => tick >= t + RESYNC_RETRY_TICKS,
            };
            if due {
                p.requested_at_tick = Some(tick);
                out.push(ResyncRequest {
                    to: id,
                    since_epoch: p.epoch,
                    since_seq: p.synced_upto,
                });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests;
