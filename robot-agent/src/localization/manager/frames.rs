//! Frame solving: the neighbours due for a re-solve (DGORL, then map matching), the
//! gates a frame passes before it is used, and the back-off of stable frames.

use ipc_types::config::Localization;
use ipc_types::tiles::TileStore;
use ipc_types::Pose2;
use nalgebra::Matrix3;
use tracing::{debug, info};

use super::super::dgorl::Hypothesis;
use super::super::field::LikelihoodField;
use super::super::mapmatch::{self, MatchConfig, MatchResult, SearchWindow};
use crate::mapping::TeamMap;
use crate::profile::{self, Stage};

use super::consistency::{FrameDecision, FrameEvent};
use super::gate::MatchGate;

use super::{
    count_walls, FrameState, Localizer, LocalizerConfig, LocalizerStats, PeerLoc, WallsFn,
};

impl Localizer {
    /// Re-solves the frames that are due this tick (at most `max_solves_per_tick`, most
    /// overdue first) and sets the used ones on the team map.
    pub fn update_frames(&mut self, tick: u64, team: &mut TeamMap) {
        if !self.estimates_frames() {
            return;
        }
        let mut own_field: Option<LikelihoodField> = None;
        self.wide_budget.0 = tick;
        for id in self.due_peers(tick) {
            {
                let _s = profile::scope(Stage::FrameSolve);
                self.solve_peer(id, team, &mut own_field);
            }
            let large = self.peers.len() >= self.cfg.backoff_min_neighbours;
            let Some(p) = self.peers.get_mut(&id) else {
                continue;
            };
            // The fusion weight of the neighbour's map: how sure we are of its frame times
            // how sure it is of its own pose. Re-placing a map costs a refresh of its area,
            // so a weight change alone is applied only when it is a large one.
            let want = p.frame.filter(|f| f.used).map(|f| {
                (
                    f.transform,
                    (f.confidence * p.pose_confidence).clamp(0.0, 1.0),
                )
            });
            let changed = match (want, p.applied) {
                (Some((t, c)), Some((t0, c0))) => t != t0 || (c - c0).abs() > 0.1,
                (None, None) => false,
                _ => true,
            };
            let supported = p.frame.is_some_and(|f| f.map_supported && f.used);
            let settled = match (changed, supported, p.quiet) {
                (false, true, _) => Settled::Supported,
                (false, false, true) => Settled::Quiet,
                _ => Settled::Moved,
            };
            p.solve_interval = next_interval(&self.cfg, large, p.solve_interval, settled);
            p.next_solve = Some(tick + p.solve_interval);
            if changed {
                self.stats.frames_applied += 1;
                let same_place =
                    matches!((want, p.applied), (Some((t, _)), Some((t0, _))) if t == t0);
                self.stats.frames_reweighted += u64::from(same_place);
                match want {
                    Some((t, c)) => {
                        team.set_neighbour_estimate(id, t, c);
                    }
                    None => team.clear_neighbour_transform(id),
                }
                p.applied = want;
            }
        }
    }

    /// A neighbour restarted (new share epoch): its frame goes back to the base solve
    /// interval, solved at its next staggered slot.
    pub fn solve_soon(&mut self, peer: u32) {
        if let Some(p) = self.peers.get_mut(&peer) {
            p.next_solve = None;
            p.solve_interval = 0;
        }
    }

    /// The neighbours whose solve is due at `tick`, most overdue first (ties by id), at
    /// most `max_solves_per_tick`. A neighbour is first scheduled at the first tick `t ≥
    /// tick` with `(t + 7·id) mod solve_period_ticks = 0` (the staggering of the fixed
    /// schedule this replaces).
    fn due_peers(&mut self, tick: u64) -> Vec<u32> {
        let period = self.cfg.solve_period_ticks.max(1);
        let mut due: Vec<(u64, u32)> = Vec::new();
        for (&id, p) in self.peers.iter_mut() {
            let next = *p.next_solve.get_or_insert_with(|| {
                let phase = (tick + 7 * id as u64) % period;
                tick + (period - phase) % period
            });
            if next <= tick {
                due.push((next, id));
            }
        }
        due.sort_unstable();
        due.into_iter()
            .take(self.cfg.max_solves_per_tick.max(1))
            .map(|(_, id)| id)
            .collect()
    }

    fn solve_peer(&mut self, id: u32, team: &TeamMap, own_field: &mut Option<LikelihoodField>) {
        let seal = self.cfg.mode == Localization::Seal;
        let mut extra = self.relayed_transforms(id);
        let own = team.own();
        let walls_fn = |a: (f64, f64), b: (f64, f64)| count_walls(own, a, b) as f64;
        let large = self.peers.len() >= self.cfg.backoff_min_neighbours;
        let budgeted = self.peers.len() >= self.cfg.budget_min_neighbours;
        // The current frame is a start too, but it is what the last solve made of the same
        // inputs: it is not one of them.
        let inputs = SolveInputs::of(team.neighbour_store(id), own.observed_cells(), &extra);
        let Some(p) = self.peers.get_mut(&id) else {
            return;
        };
        if let Some(f) = p.frame {
            extra.push(f.transform);
        }
        if p.new_edges == 0 && p.frame.is_some_and(|f| f.map_supported) {
            return;
        }
        let skip = budgeted
            && self.cfg.skip_unchanged
            && p.new_edges == 0
            && p.distrusted.is_none()
            && p.last_inputs
                .as_ref()
                .is_some_and(|last| last.unchanged(&inputs, self.cfg.unchanged_own_growth));
        if skip {
            self.stats.solves_unchanged += 1;
            return;
        }
        p.last_inputs = Some(inputs);
        p.new_edges = 0;
        let walls: Option<WallsFn> = if seal { Some(&walls_fn) } else { None };
        let supported = p.frame.is_some_and(|f| f.map_supported);
        let mut search = wants_search(&self.cfg, large, supported, p.quiet, p.since_search);
        let tick = self.wide_budget.0;
        if search && budgeted && self.cfg.search_period_ticks > 0 {
            if tick < self.search_ready_at && !p.dgorl.hypotheses().is_empty() {
                search = false;
                self.stats.searches_deferred += 1;
            } else {
                self.search_ready_at = tick + self.cfg.search_period_ticks;
            }
        }
        let before = p.dgorl.best().map(|h| h.transform);
        let n = if search {
            p.since_search = 0;
            self.stats.searches += 1;
            if !supported {
                self.stats.searches_unsupported += 1;
            }
            p.dgorl.solve(&extra, walls)
        } else {
            p.since_search += 1;
            self.stats.tracked_solves += 1;
            p.dgorl.track(&extra, walls)
        };
        self.stats.solves += 1;
        let hyps = p.dgorl.hypotheses().to_vec();
        let mut frame = p.frame;
        if n > 0 {
            frame = dgorl_frame(&self.cfg, &mut p.recent, &hyps[0], frame);
        }
        if seal {
            // A distrusted frame's neighbour is looked for where the teammates place it.
            let distrusted = self.peers.get(&id).is_some_and(|p| p.distrusted.is_some());
            let relay = ((large && self.cfg.relay_frames) || distrusted)
                .then(|| self.relayed_frame(id))
                .flatten();
            match team.neighbour_store(id) {
                Some(store) => {
                    let _s = profile::scope(Stage::MapMatch);
                    frame = self.map_coupling(id, store, team, own_field, &hyps, frame, relay);
                }
                None => self.clear_relay(id),
            }
            // Seal uses a frame before the maps confirm it only when DGORL alone is sure
            // or (large teams, `relay_frames`, or a distrusted frame) a teammate's
            // map-supported frames place it.
        }
        let Some(p) = self.peers.get_mut(&id) else {
            return;
        };
        let after = p.dgorl.best().map(|h| h.transform);
        p.quiet = is_quiet(&self.cfg, before, after, frame);
        p.frame = super::consistency::keep_distrust(p, frame);
    }

    /// The best frame of `id` through a third robot k (large teams, seal): our used,
    /// map-supported frame of k composed with k's map-supported frame of `id`, `(T_sk ∘
    /// T_kj, confidence = c_sk·c_kj, k)` with the highest confidence of at least
    /// `relay_min_confidence` (ties: the lowest k). A relayed frame is not relayed on (k's
    /// shared frames exclude its own relays), so errors do not travel around the team.
    pub(super) fn relayed_frame(&self, id: u32) -> Option<(Pose2, f64, u32)> {
        let mut best: Option<(Pose2, f64, u32)> = None;
        for (&k, pk) in &self.peers {
            // A relayed frame is never map-supported: relays do not chain.
            let Some(f) = pk.frame.filter(|f| k != id && f.used && f.map_supported) else {
                continue;
            };
            for fe in pk.frames_of_peer.iter().filter(|fe| fe.robot == id) {
                let c = f.confidence * (fe.confidence as f64).clamp(0.0, 1.0);
                let t = f.transform.compose(&fe.transform);
                let better = best.is_none_or(|(_, b, _)| c > b);
                if fe.map_supported && c >= self.cfg.relay_min_confidence && better && t.is_finite()
                {
                    best = Some((t, c, k));
                }
            }
        }
        best
    }

    fn clear_relay(&mut self, id: u32) {
        if let Some(p) = self.peers.get_mut(&id) {
            p.relayed_via = None;
        }
    }

    /// Transforms through a third robot k: odom_self_from_odom_j = T_sk ∘ T_kj.
    fn relayed_transforms(&self, id: u32) -> Vec<Pose2> {
        let mut extra: Vec<Pose2> = Vec::new();
        for (&k, pk) in &self.peers {
            if k == id {
                continue;
            }
            let Some(t_sk) = pk.frame.filter(|f| f.used).map(|f| f.transform) else {
                continue;
            };
            for fe in &pk.frames_of_peer {
                if fe.robot == id && fe.confidence > 0.5 {
                    extra.push(t_sk.compose(&fe.transform));
                }
            }
        }
        extra
    }

    /// The map coupling of a solve (seal): matches the neighbour's map `store` against the
    /// own map around the frame, the relayed frame or the hypotheses, re-weights the
    /// hypotheses by the map support and, if the best match is accepted, returns its
    /// map-supported frame; else a relayed frame the radio does not rule out is used.
    #[allow(clippy::too_many_arguments)]
    fn map_coupling(
        &mut self,
        id: u32,
        store: &TileStore,
        team: &TeamMap,
        own_field: &mut Option<LikelihoodField>,
        hyps: &[Hypothesis],
        frame: Option<FrameState>,
        relay: Option<(Pose2, f64, u32)>,
    ) -> Option<FrameState> {
        let now = self.wide_budget.0;
        let own = team.own();
        let walls_fn = |a: (f64, f64), b: (f64, f64)| count_walls(own, a, b) as f64;
        let points = mapmatch::occupied_points_of_store(store, self.cfg.match_points);
        let windows = match_windows(frame, hyps, relay.map(|r| r.0));
        // No match: too little of the neighbour's map, or a wide match past its budget.
        let unmatched =
            points.len() < self.cfg.match_min_overlap || !self.wide_match_allowed(&windows);
        let gate = MatchGate {
            cfg: &self.cfg,
            peer: id,
            walls: &walls_fn,
        };
        if unmatched {
            let Some(p) = self.peers.get_mut(&id) else {
                return frame;
            };
            return adopt_relay(
                &gate,
                (&mut self.stats, &mut self.frame_events, now),
                p,
                frame,
                relay,
            );
        }
        let field = own_field.get_or_insert_with(|| own_likelihood_field(team));
        let mcfg = MatchConfig::default();
        let mut best: Option<(Option<usize>, MatchResult)> = None;
        let mut log_lik = vec![0.0; hyps.len()];
        for (h, w) in &windows {
            self.stats.matches_tried += 1;
            let Some(m) = mapmatch::match_map(field, &points, w, &mcfg) else {
                continue;
            };
            let support = match_support(&self.cfg, &m);
            if let Some(h) = h {
                log_lik[*h] = self.cfg.map_support_gain * support;
            }
            if best.as_ref().is_none_or(|(_, b)| m.score > b.score) {
                best = Some((*h, m));
            }
        }
        let Some(p) = self.peers.get_mut(&id) else {
            return frame;
        };
        if !hyps.is_empty() {
            p.dgorl.apply_log_likelihoods(&log_lik);
        }
        let frame = match best {
            Some((h, m)) => gate.accept(&mut self.stats, p, h, m, frame),
            None => frame,
        };
        adopt_relay(
            &gate,
            (&mut self.stats, &mut self.frame_events, now),
            p,
            frame,
            relay,
        )
    }
}

/// What a neighbour's solve reads besides its range edges
/// ([`LocalizerConfig::skip_unchanged`]).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct SolveInputs {
    /// The neighbour's stored map: its tile count and the sum of its tile versions (a
    /// tile's version rises with every change).
    store: (usize, u64),
    /// Cells of the own map observed.
    own_cells: usize,
    /// The teammates' placements of the neighbour (starts of the solve).
    relayed: Vec<Pose2>,
}

impl SolveInputs {
    pub(super) fn of(store: Option<&TileStore>, own_cells: usize, relayed: &[Pose2]) -> Self {
        let store = store.map_or((0, 0), |s| {
            let versions = s.tiles.values().fold(0u64, |a, (v, _)| a.wrapping_add(*v));
            (s.tiles.len(), versions)
        });
        SolveInputs {
            store,
            own_cells,
            relayed: relayed.to_vec(),
        }
    }

    /// Whether a solve on `now` reads what this one read: the same neighbour map and
    /// teammates' placements, and an own map grown by less than `growth` of its observed cells.
    pub(super) fn unchanged(&self, now: &SolveInputs, growth: f64) -> bool {
        let grown = now.own_cells.saturating_sub(self.own_cells) as f64;
        self.store == now.store
            && self.relayed == now.relayed
            && grown < growth * self.own_cells.max(1) as f64
    }
}

impl Localizer {
    /// Whether the match of `windows` may run now: a wide one (around DGORL hypotheses) in a
    /// budgeted team only when the budget allows, which it then spends; a deferred one is
    /// counted ([`LocalizerConfig::wide_match_period_ticks`]).
    fn wide_match_allowed(&mut self, windows: &[(Option<usize>, SearchWindow)]) -> bool {
        let wide = windows.iter().any(|(h, _)| h.is_some());
        let budgeted = self.peers.len() >= self.cfg.budget_min_neighbours;
        if !(wide && budgeted && self.cfg.wide_match_period_ticks > 0) {
            return true;
        }
        let (tick, ready_at) = self.wide_budget;
        if tick < ready_at {
            self.stats.wide_matches_deferred += 1;
            return false;
        }
        self.wide_budget.1 = tick + self.cfg.wide_match_period_ticks;
        true
    }
}

/// A frame the maps did not support, replaced by the relayed one unless the radio rules
/// that out (both readings of the two-readings gate); a relay that starts or ends is
/// logged.
fn adopt_relay(
    gate: &MatchGate<'_>,
    (stats, events, tick): (&mut LocalizerStats, &mut Vec<FrameEvent>, u64),
    p: &mut PeerLoc,
    frame: Option<FrameState>,
    relay: Option<(Pose2, f64, u32)>,
) -> Option<FrameState> {
    let id = gate.peer;
    let was = p.relayed_via;
    let relay = relay.filter(|_| !frame.is_some_and(|f| f.map_supported));
    let allowed = relay.filter(|(t, _, _)| gate.radio_allows(p, t));
    p.relayed_via = allowed.map(|r| r.2);
    match (was, relay, allowed) {
        (None, Some(_), Some((t, c, k))) => {
            info!(
                peer = id,
                via = k,
                x_m = t.x_m,
                y_m = t.y_m,
                yaw_rad = t.yaw_rad,
                confidence = c,
                "frame taken through a teammate: no map match of our own yet"
            );
            events.push(FrameEvent {
                tick,
                peer: id,
                decision: FrameDecision::Relayed,
                via: Some(k),
                x_m: t.x_m,
                y_m: t.y_m,
                yaw_rad: t.yaw_rad,
                agree: None,
                disagree: None,
            });
        }
        (None, Some((t, _, k)), None) => debug!(
            peer = id,
            via = k,
            x_m = t.x_m,
            y_m = t.y_m,
            "relayed frame refused: the radio rules the place out"
        ),
        (Some(k), _, None) => info!(
            peer = id,
            via = k,
            "relayed frame no longer used: matched, refused by the radio or gone"
        ),
        _ => {}
    }
    let Some((t, c, _)) = allowed else {
        return frame;
    };
    stats.relayed_frames += u64::from(was.is_none());
    // Small changes of the chain keep the transform: not worth re-placing the map.
    let t = match frame {
        Some(f)
            if was.is_some()
                && f.transform.distance_to(&t) < 0.02
                && ipc_types::frames::normalize_angle(f.transform.yaw_rad - t.yaw_rad).abs()
                    < 0.005 =>
        {
            f.transform
        }
        _ => t,
    };
    Some(FrameState {
        transform: t,
        confidence: c,
        sigma_m: 0.1,
        map_supported: false,
        used: true,
    })
}

/// Whether a frame's solve searches (multi-start, wall pattern search) or only tracks its
/// hypotheses: a frame without map support searches unless its last solve was quiet in a
/// large team (`max_quiet_backoff`); a supported one every `search_every` solves, never
/// in a large team (`track_supported_in_large_teams`); a quiet one too every
/// `search_every` solves.
pub(super) fn wants_search(
    cfg: &LocalizerConfig,
    large: bool,
    supported: bool,
    quiet: bool,
    since_search: u64,
) -> bool {
    let due = since_search + 1 >= cfg.search_every.max(1);
    if supported {
        due && !(large && cfg.track_supported_in_large_teams)
    } else {
        due || !(large && cfg.max_quiet_backoff > 1 && quiet)
    }
}

/// How a frame came out of its solve, for the interval to the next one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Settled {
    /// What the team map uses changed, or the frame is neither supported nor quiet.
    Moved,
    /// Map-supported and used, unchanged.
    Supported,
    /// Without map support, quiet ([`is_quiet`]).
    Quiet,
}

/// The interval (ticks) to a frame's next solve after one that left it `settled`: the base
/// period after a change; doubled, up to `max_solve_backoff` periods for a supported frame
/// and `max_quiet_backoff` periods for a quiet one, in teams with at least
/// `backoff_min_neighbours` neighbours (`large`).
pub(super) fn next_interval(
    cfg: &LocalizerConfig,
    large: bool,
    prev: u64,
    settled: Settled,
) -> u64 {
    let base = cfg.solve_period_ticks.max(1);
    let cap = match settled {
        Settled::Moved => 1,
        _ if !large => 1,
        Settled::Supported => cfg.max_solve_backoff.max(1),
        Settled::Quiet => cfg.max_quiet_backoff.max(1),
    };
    (prev * 2).clamp(base, base * cap)
}

/// A solve was quiet when the frame stayed without map support and the best hypothesis,
/// there before and after, moved by at most `stable_m`: re-solving it soon with a search
/// would most likely find the same.
pub(super) fn is_quiet(
    cfg: &LocalizerConfig,
    before: Option<Pose2>,
    after: Option<Pose2>,
    frame: Option<FrameState>,
) -> bool {
    let unsupported = frame.is_some_and(|f| !f.map_supported);
    match (before, after) {
        (Some(a), Some(b)) => unsupported && a.distance_to(&b) <= cfg.stable_m,
        _ => false,
    }
}

/// After a solve with hypotheses: records the best one in the stability history and, unless
/// the frame is map-supported, returns the DGORL-only frame of it (used when confident,
/// precise and stable).
fn dgorl_frame(
    cfg: &LocalizerConfig,
    recent: &mut std::collections::VecDeque<Pose2>,
    best: &Hypothesis,
    frame: Option<FrameState>,
) -> Option<FrameState> {
    let sigma = sigma_xy(&best.covariance);
    recent.push_back(best.transform);
    while recent.len() > cfg.stable_solves {
        recent.pop_front();
    }
    // RSSI ranges are biased by walls and a shadowing field that is fixed in space,
    // so LM's covariance is optimistic: a frame is used only when it has also stayed
    // put over the last solves.
    let stable = recent.len() >= cfg.stable_solves
        && recent
            .iter()
            .all(|t| t.distance_to(&best.transform) <= cfg.stable_m);
    let dgorl_ok = best.belief >= cfg.fuse_min_belief && sigma <= cfg.fuse_max_sigma_m && stable;
    if frame.is_some_and(|f| f.map_supported) {
        return frame;
    }
    Some(FrameState {
        transform: best.transform,
        confidence: best.belief * (-0.5 * (sigma / 0.5).powi(2)).exp(),
        sigma_m: sigma,
        map_supported: false,
        used: dgorl_ok,
    })
}

/// The map-matching windows: a narrow one around a map-supported frame, else one around
/// the relayed frame (see `Localizer::relayed_frame`), else one around each of the first
/// three hypotheses (beyond the best only those with some belief), sized
/// by their covariance.
fn match_windows(
    frame: Option<FrameState>,
    hyps: &[Hypothesis],
    relay: Option<Pose2>,
) -> Vec<(Option<usize>, SearchWindow)> {
    let mut windows: Vec<(Option<usize>, SearchWindow)> = Vec::new();
    if let Some(f) = frame.filter(|f| f.map_supported) {
        windows.push((
            None,
            SearchWindow {
                center: f.transform,
                half_xy_m: 0.3,
                half_yaw_rad: 4f64.to_radians(),
            },
        ));
    } else if let Some(t) = relay {
        // Two map-supported frames composed: a little wider than a re-match.
        windows.push((
            None,
            SearchWindow {
                center: t,
                half_xy_m: 0.5,
                half_yaw_rad: 6f64.to_radians(),
            },
        ));
    } else {
        for (h, hyp) in hyps.iter().enumerate().take(3) {
            if hyp.belief < 0.05 && h > 0 {
                continue;
            }
            let s = sigma_xy(&hyp.covariance);
            let sy = hyp.covariance[(2, 2)].max(0.0).sqrt();
            windows.push((
                Some(h),
                SearchWindow {
                    center: hyp.transform,
                    half_xy_m: (3.0 * s).clamp(1.0, 3.0),
                    half_yaw_rad: (3.0 * sy).clamp(15f64.to_radians(), std::f64::consts::PI),
                },
            ));
        }
    }
    windows
}

/// How well a match is supported: its inlier fraction, scaled down while fewer than twice
/// `match_min_overlap` points overlap.
pub(super) fn match_support(cfg: &LocalizerConfig, m: &MatchResult) -> f64 {
    m.inlier_fraction * (m.overlap as f64 / (2 * cfg.match_min_overlap) as f64).min(1.0)
}

fn sigma_xy(cov: &Matrix3<f64>) -> f64 {
    let v = cov[(0, 0)] + cov[(1, 1)];
    if v.is_finite() {
        v.max(0.0).sqrt()
    } else {
        f64::INFINITY
    }
}

/// Likelihood field of the whole own map (its observed bounding box plus a margin).
fn own_likelihood_field(team: &TeamMap) -> LikelihoodField {
    let own = team.own();
    let rect = own
        .observed_bbox()
        .map(|b| b.expand(8))
        .unwrap_or_else(|| crate::mapping::CellRect::point(0, 0).expand(8));
    LikelihoodField::build(own, rect, 0.5)
}
