//! Frame solving: the neighbours due for a re-solve (DGORL, then map matching), the
//! gates a frame passes before it is used, and the back-off of stable frames.

use ipc_types::config::Localization;
use ipc_types::tiles::TileStore;
use ipc_types::Pose2;
use nalgebra::Matrix3;

use super::super::dgorl::Hypothesis;
use super::super::field::LikelihoodField;
use super::super::mapmatch::{self, MatchConfig, MatchResult, SearchWindow};
use crate::mapping::TeamMap;
use crate::profile::{self, Stage};

use super::gate::MatchGate;

use super::{count_walls, FrameState, Localizer, LocalizerConfig, WallsFn};

impl Localizer {
    /// Re-solves the frames that are due this tick (at most `max_solves_per_tick`, most
    /// overdue first) and sets the used ones on the team map.
    pub fn update_frames(&mut self, tick: u64, team: &mut TeamMap) {
        if !self.estimates_frames() {
            return;
        }
        let mut own_field: Option<LikelihoodField> = None;
        for id in self.due_peers(tick) {
            {
                let _s = profile::scope(Stage::FrameSolve);
                self.solve_peer(id, team, &mut own_field);
            }
            let base = self.cfg.solve_period_ticks.max(1);
            let backoff = if self.peers.len() >= self.cfg.backoff_min_neighbours {
                self.cfg.max_solve_backoff.max(1)
            } else {
                1
            };
            let max_interval = base * backoff;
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
            p.solve_interval = if supported && !changed {
                (p.solve_interval * 2).clamp(base, max_interval)
            } else {
                base
            };
            p.next_solve = Some(tick + p.solve_interval);
            if changed {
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
        let Some(p) = self.peers.get_mut(&id) else {
            return;
        };
        if let Some(f) = p.frame {
            extra.push(f.transform);
        }
        if p.new_edges == 0 && p.frame.is_some_and(|f| f.map_supported) {
            return;
        }
        p.new_edges = 0;
        let walls: Option<WallsFn> = if seal { Some(&walls_fn) } else { None };
        let supported = p.frame.is_some_and(|f| f.map_supported);
        let search = !supported || p.since_search + 1 >= self.cfg.search_every.max(1);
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
            if let Some(store) = team.neighbour_store(id) {
                let _s = profile::scope(Stage::MapMatch);
                frame = self.map_coupling(id, store, team, own_field, &hyps, frame);
            }
            // Seal uses a frame before the maps confirm it only when DGORL alone is sure.
        }
        let Some(p) = self.peers.get_mut(&id) else {
            return;
        };
        p.frame = frame;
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
    /// own map around the frame or the hypotheses, re-weights the hypotheses by the map
    /// support and, if the best match is accepted, returns its map-supported frame.
    fn map_coupling(
        &mut self,
        id: u32,
        store: &TileStore,
        team: &TeamMap,
        own_field: &mut Option<LikelihoodField>,
        hyps: &[Hypothesis],
        frame: Option<FrameState>,
    ) -> Option<FrameState> {
        let points = mapmatch::occupied_points_of_store(store, self.cfg.match_points);
        if points.len() < self.cfg.match_min_overlap {
            return frame;
        }
        let field = own_field.get_or_insert_with(|| own_likelihood_field(team));
        let windows = match_windows(frame, hyps);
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
        let own = team.own();
        let walls_fn = |a: (f64, f64), b: (f64, f64)| count_walls(own, a, b) as f64;
        let gate = MatchGate {
            cfg: &self.cfg,
            peer: id,
            walls: &walls_fn,
        };
        match best {
            Some((h, m)) => gate.accept(&mut self.stats, p, h, m, frame),
            None => frame,
        }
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
/// each of the first three hypotheses (beyond the best only those with some belief), sized
/// by their covariance.
fn match_windows(
    frame: Option<FrameState>,
    hyps: &[Hypothesis],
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
