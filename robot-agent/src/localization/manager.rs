//! One agent's localization, per `--localization` mode (DESIGN §6.4–6.5).
//!
//! | mode | own pose | neighbours' frames `odom_self_from_odom_j` |
//! |---|---|---|
//! | `known-start` | dead reckoning | from the start poses handed over |
//! | `odometry` | dead reckoning | none: neighbours' maps are kept but never placed |
//! | `dgorl` | dead reckoning | RSSI pose graph ([`super::dgorl`]) only |
//! | `seal` | particle filter ([`super::pf`]) | DGORL with walls from the map in the RSSI model, hypotheses scored and refined by map matching ([`super::mapmatch`]) |
//!
//! Data flow: every tick the own estimate is stored (`history`) and the RSSI of every
//! neighbour in range is kept until that neighbour's shared trajectory brings its own
//! estimate of the same tick; the pair becomes a [`RangeEdge`]. Every
//! [`LocalizerConfig::solve_period_ticks`] (staggered per neighbour) the neighbour's frame is
//! re-solved and, when good enough, set on the [`TeamMap`] (which re-places its tiles).

use std::collections::BTreeMap;

use ipc_types::config::{Localization, Mapping, OdomNoiseConfig, RadioConfig};
use ipc_types::envelope::{FrameEstimate, TrajPoint};
use ipc_types::msg::{NeighbourEstimate, RadioMsg};
use ipc_types::scan::Scan;
use ipc_types::tiles::{TileStore, CELL_M, LOGODDS_OCCUPIED_Q};
use ipc_types::Pose2;
use nalgebra::Matrix3;

use super::dgorl::{Dgorl, DgorlConfig, Hypothesis, RadioModel, RangeEdge};
use super::field::LikelihoodField;
use super::graph::{ClosureConfig, ClosureStats, GraphConfig, LoopCloser};
use super::mapmatch::{self, MatchConfig, MatchResult, SearchWindow};
use super::pf::{MapSource, ParticleFilter, PfConfig};
use super::OccupancyView;
use crate::checkpoint::LocalizationCheckpoint;
use crate::mapping::TeamMap;
use crate::profile::{self, Stage};

/// Walls between two points of the own frame (the map coupling of the RSSI model).
type WallsFn<'a> = &'a dyn Fn((f64, f64), (f64, f64)) -> f64;

/// Parameters of the per-mode localization.
#[derive(Debug, Clone)]
pub struct LocalizerConfig {
    pub mode: Localization,
    pub me: u32,
    /// The agent's own map kind: with log-odds the particle filter weighs scans against that
    /// map; with GP it keeps a log-odds scan map of its own (see [`MapSource::Own`]).
    pub mapping: Mapping,
    /// The agent's radio calibration (path-loss model); matches the world's defaults.
    pub radio: RadioConfig,
    /// The agent's odometry noise calibration (the particle filter's motion model).
    pub odom_noise: OdomNoiseConfig,
    pub seed: u64,
    /// Re-solve a neighbour's frame every this many ticks (25 = 5 s), staggered per neighbour.
    pub solve_period_ticks: u64,
    /// A map-supported frame that a solve left in place is re-solved at twice the previous
    /// interval, up to this many times `solve_period_ticks` (8: 40 s); a frame that moved,
    /// is not map-supported or lost its support goes back to `solve_period_ticks` (issue
    /// 15: a confident, stable frame is not re-solved every 5 s).
    pub max_solve_backoff: u64,
    /// The back-off applies only with at least this many neighbours (default 4: teams of 5
    /// or more). Small teams keep re-solving every frame every period: it is cheap there,
    /// and in a two-robot restart (`agent::tests::a_restarted_agent_resumes_…`) the
    /// back-off made the restarted team take 120 ticks instead of < 40 to be done again —
    /// a cause not yet understood (issue 15 note).
    pub backoff_min_neighbours: usize,
    /// At most this many neighbours' frames are solved in one tick; the others wait for
    /// the next ticks, most overdue first (bounds one tick's cost in a large team, where
    /// the lockstep clock would wait for it). Default 1.
    pub max_solves_per_tick: usize,
    /// Ticks of own-pose history (and of RSSI waiting for a neighbour's pose) kept: 300 =
    /// 60 s, far longer than a share round trip.
    pub history_ticks: u64,
    /// Own-pose points per share envelope: two share periods, so one lost envelope loses
    /// no pose.
    pub share_points: usize,
    /// A DGORL-only frame is used (fused, planned with) from this hypothesis belief on …
    pub fuse_min_belief: f64,
    /// … and this position uncertainty (1 σ, m) down …
    pub fuse_max_sigma_m: f64,
    /// … when the best transform of the last `stable_solves` solves …
    pub stable_solves: usize,
    /// … stayed within this distance (m) of the current one.
    pub stable_m: f64,
    /// A map match is accepted when at least this share of the neighbour's overlapping
    /// occupied cells lie next to own occupied cells …
    pub match_min_inliers: f64,
    /// … and at least this many of its points overlap the own known area.
    pub match_min_overlap: usize,
    /// Occupied points of a neighbour's map used for matching.
    pub match_points: usize,
    /// Log-likelihood a fully supported map match adds to the hypothesis it refines (Eq. 13:
    /// the map belief scores the hypotheses).
    pub map_support_gain: f64,
    /// A map-refined frame is rejected when its robust RSSI cost exceeds the best
    /// hypothesis' by more than this (the map found a look-alike place the radio rules out).
    pub rssi_slack: f64,
    /// Run the own pose graph ([`super::graph`]) where it applies (`seal` with `--mapping
    /// gp`). Off by default (it has not earned its place yet: see the README);
    /// `SEAL_TUNE=loop_closure=1` turns it on.
    pub loop_closure: bool,
}

impl LocalizerConfig {
    pub fn new(mode: Localization, me: u32) -> Self {
        Self {
            mode,
            me,
            mapping: Mapping::LogOdds,
            radio: RadioConfig::default(),
            odom_noise: OdomNoiseConfig::default(),
            seed: me as u64,
            solve_period_ticks: 25,
            max_solve_backoff: 8,
            backoff_min_neighbours: 4,
            max_solves_per_tick: 1,
            history_ticks: 300,
            share_points: 10,
            fuse_min_belief: 0.9,
            fuse_max_sigma_m: 0.3,
            stable_solves: 4,
            stable_m: 0.3,
            match_min_inliers: 0.6,
            match_min_overlap: 60,
            match_points: 400,
            map_support_gain: 20.0,
            rssi_slack: 30.0,
            loop_closure: false,
        }
    }

    /// The tick-valued periods rescaled from the default 5 Hz to a control period of
    /// `period_s` (same durations in seconds; unchanged at 0.2 s).
    pub fn with_control_period(self, period_s: f64) -> Self {
        use crate::timing::rescale_ticks;
        Self {
            solve_period_ticks: rescale_ticks(self.solve_period_ticks, period_s),
            history_ticks: rescale_ticks(self.history_ticks, period_s),
            ..self
        }
    }
}

/// A neighbour's frame as currently estimated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameState {
    /// `odom_self_from_odom_j`.
    pub transform: Pose2,
    pub confidence: f64,
    /// Position uncertainty (1 σ, m) of the estimate.
    pub sigma_m: f64,
    /// Refined and confirmed by map matching.
    pub map_supported: bool,
    /// Good enough to place the neighbour's map and position (fusion, planning).
    pub used: bool,
}

#[derive(Debug)]
struct PeerLoc {
    /// The neighbour's shared own-pose estimates by tick.
    traj: BTreeMap<u64, Pose2>,
    /// Our RSSI of the neighbour by tick, waiting for its pose of that tick.
    rssi: BTreeMap<u64, f64>,
    dgorl: Dgorl,
    frame: Option<FrameState>,
    /// The neighbour's estimates of other robots' frames.
    frames_of_peer: Vec<FrameEstimate>,
    new_edges: usize,
    last_match: Option<MatchResult>,
    /// Best DGORL transforms of the last solves (stability gate).
    recent: std::collections::VecDeque<Pose2>,
    /// The neighbour's own-pose confidence, from its last share.
    pose_confidence: f64,
    /// What was last set on the team map: (frame, fusion confidence).
    applied: Option<(Pose2, f64)>,
    /// Tick at which the frame is next solved (`None`: not scheduled yet).
    next_solve: Option<u64>,
    /// Current re-solve interval (ticks).
    solve_interval: u64,
}

/// Counters of what the localization did (for logs and tests).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LocalizerStats {
    pub corrections: u64,
    pub edges: u64,
    pub solves: u64,
    pub matches_tried: u64,
    pub matches_accepted: u64,
    pub matches_rejected_by_rssi: u64,
}

/// The localization of one agent.
pub struct Localizer {
    cfg: LocalizerConfig,
    model: RadioModel,
    pf: Option<ParticleFilter>,
    last_odom: Option<Pose2>,
    /// `estimate = offset ∘ odom` in the dead-reckoning modes (identity unless restored).
    offset: Pose2,
    restore: Option<LocalizationCheckpoint>,
    estimate: Pose2,
    history: BTreeMap<u64, Pose2>,
    peers: BTreeMap<u32, PeerLoc>,
    known: BTreeMap<u32, Pose2>,
    stats: LocalizerStats,
    /// The own pose graph ([`super::graph`]): `seal` with the filter's own scan map only.
    closer: Option<LoopCloser>,
}

impl Localizer {
    /// `known`: neighbours' frames handed over (known-start mode only).
    pub fn new(cfg: LocalizerConfig, known: BTreeMap<u32, Pose2>) -> Self {
        let model = RadioModel::from_config(&cfg.radio);
        let pf = matches!(cfg.mode, Localization::Seal | Localization::SlamKnownStart).then(|| {
            ParticleFilter::new(
                PfConfig {
                    noise: cfg.odom_noise,
                    seed: cfg.seed,
                    map_source: match cfg.mapping {
                        Mapping::LogOdds => MapSource::Caller,
                        Mapping::Gp => MapSource::Own,
                    },
                    ..PfConfig::default()
                },
                Pose2::IDENTITY,
            )
        });
        Self {
            model,
            pf,
            last_odom: None,
            offset: Pose2::IDENTITY,
            restore: None,
            estimate: Pose2::IDENTITY,
            history: BTreeMap::new(),
            peers: BTreeMap::new(),
            known,
            stats: LocalizerStats::default(),
            closer: (cfg.loop_closure
                && cfg.mode == Localization::Seal
                && cfg.mapping == Mapping::Gp)
                .then(|| LoopCloser::new(GraphConfig::default(), ClosureConfig::default())),
            cfg,
        }
    }

    /// What the loop closure did (`None` where it does not run).
    pub fn closure_stats(&self) -> Option<ClosureStats> {
        self.closer.as_ref().map(|c| c.stats())
    }

    pub fn mode(&self) -> Localization {
        self.cfg.mode
    }

    pub fn stats(&self) -> LocalizerStats {
        self.stats
    }

    /// Continues from a checkpoint: the next [`Self::update_own`] places the estimate at
    /// `estimate ∘ odom⁻¹ ∘ odom_now`; the neighbours' frames are restored as they were.
    pub fn restore(&mut self, ck: &LocalizationCheckpoint) {
        self.restore = Some(ck.clone());
        if self.closer.take().is_some() {
            // The graph is not checkpointed: a new one would start at the restored pose
            // without the scans the filter's seeded map holds, and its re-anchored map
            // would lose them.
            tracing::info!("loop closure off after a checkpoint restore");
        }
        for &(robot, t, conf, map_supported) in &ck.frames {
            if robot == self.cfg.me || !t.is_finite() || !conf.is_finite() {
                continue;
            }
            let used = map_supported || self.cfg.mode == Localization::Dgorl;
            let p = self.peer(robot);
            p.frame = Some(FrameState {
                transform: t,
                confidence: conf.clamp(0.0, 1.0),
                sigma_m: f64::NAN,
                map_supported,
                used,
            });
        }
    }

    /// What a checkpoint needs.
    pub fn checkpoint(&self) -> Option<LocalizationCheckpoint> {
        let odom = self.last_odom?;
        Some(LocalizationCheckpoint {
            estimate: self.estimate,
            odom,
            frames: self
                .peers
                .iter()
                .filter_map(|(&id, p)| {
                    p.frame
                        .map(|f| (id, f.transform, f.confidence, f.map_supported))
                })
                .collect(),
        })
    }

    fn peer(&mut self, id: u32) -> &mut PeerLoc {
        let model = self.model;
        self.peers.entry(id).or_insert_with(|| PeerLoc {
            traj: BTreeMap::new(),
            rssi: BTreeMap::new(),
            dgorl: Dgorl::new(DgorlConfig::default(), model),
            frame: None,
            frames_of_peer: Vec::new(),
            new_edges: 0,
            last_match: None,
            recent: std::collections::VecDeque::new(),
            pose_confidence: 1.0,
            applied: None,
            next_solve: None,
            solve_interval: 0,
        })
    }

    /// The own pose of this tick, from the odometry of this tick and (seal) the scan
    /// against the own map before the scan is integrated.
    pub fn update_own<V: OccupancyView + ?Sized>(
        &mut self,
        tick: u64,
        odom: Pose2,
        own_map: &V,
        scan: Option<&Scan>,
    ) -> Pose2 {
        if let Some(ck) = self.restore.take() {
            self.offset = ck.estimate.compose(&ck.odom.inverse());
            if let Some(pf) = &mut self.pf {
                pf.reset(self.offset.compose(&odom));
            }
            self.last_odom = Some(odom);
        }
        let est = match &mut self.pf {
            Some(pf) => {
                if let Some(prev) = self.last_odom {
                    pf.predict(prev, odom);
                }
                let mut corrected = None;
                if let Some(scan) = scan.filter(|s| s.tick() == tick && !s.is_empty()) {
                    if let super::pf::Correction::Updated { .. } = pf.correct(own_map, scan) {
                        self.stats.corrections += 1;
                        corrected = Some(scan);
                    }
                }
                if let (Some(lc), Some(scan)) = (&mut self.closer, corrected) {
                    if let Some(c) = lc.on_estimate(tick, pf.estimate(), scan) {
                        pf.shift(c.world_from_old);
                        if c.rebuild_map {
                            pf.rebuild_scan_map(lc.keyframe_scans());
                        }
                    }
                }
                pf.estimate()
            }
            None => self.offset.compose(&odom),
        };
        self.last_odom = Some(odom);
        self.estimate = est;
        self.history.insert(tick, est);
        let keep_from = tick.saturating_sub(self.cfg.history_ticks);
        while let Some((&t, _)) = self.history.first_key_value() {
            if t >= keep_from {
                break;
            }
            self.history.remove(&t);
        }
        est
    }

    pub fn estimate(&self) -> Pose2 {
        self.estimate
    }

    /// 1-σ position uncertainty of the own pose (NaN in the dead-reckoning modes).
    pub fn pose_sigma_m(&self) -> f64 {
        self.pf.as_ref().map_or(f64::NAN, |p| p.pose_sigma_m())
    }

    /// Entropy of the own-pose belief (Eq. 14; NaN in the dead-reckoning modes).
    pub fn pose_entropy(&self) -> f64 {
        self.pf.as_ref().map_or(f64::NAN, |p| p.entropy())
    }

    /// Own-pose confidence in `[0, 1]`: one minus the Eq. 14 entropy normalised by its
    /// maximum `ln N` (0 when the particles are spread over as many bins as there are
    /// particles, 1 when they share one); 1 in the dead-reckoning modes. This is what weighs
    /// this robot's map in its neighbours' fusion.
    pub fn pose_confidence(&self) -> f64 {
        self.pf.as_ref().map_or(1.0, |p| {
            let n = p.particles().len().max(2) as f64;
            (1.0 - p.entropy() / n.ln()).clamp(0.0, 1.0)
        })
    }

    fn estimates_frames(&self) -> bool {
        matches!(self.cfg.mode, Localization::Dgorl | Localization::Seal)
    }

    /// Trajectories are shared where a neighbour can place them: the modes estimating
    /// frames (range edges) and known-start (its neighbours' positions, for `ale_m`).
    fn shares_trajectory(&self) -> bool {
        self.cfg.mode != Localization::Odometry
    }

    /// Keeps this tick's RSSI of every neighbour in range.
    pub fn record_radio(&mut self, tick: u64, radio: &RadioMsg) {
        if !self.estimates_frames() {
            return;
        }
        let keep_from = tick.saturating_sub(self.cfg.history_ticks);
        for l in radio.links() {
            if l.in_range != 1 || l.peer == self.cfg.me || !l.rssi_dbm.is_finite() {
                continue;
            }
            let p = self.peer(l.peer);
            p.rssi.insert(tick, l.rssi_dbm as f64);
            while let Some((&t, _)) = p.rssi.first_key_value() {
                if t >= keep_from {
                    break;
                }
                p.rssi.remove(&t);
            }
        }
    }

    /// A neighbour's share: its trajectory pairs with the waiting RSSI into range edges.
    pub fn on_share(
        &mut self,
        peer: u32,
        trajectory: &[TrajPoint],
        frames: &[FrameEstimate],
        pose_confidence: f32,
    ) {
        if peer == self.cfg.me || !self.shares_trajectory() {
            return;
        }
        let keep = self.cfg.history_ticks;
        let mut edges = Vec::new();
        let p = self.peer(peer);
        p.frames_of_peer = frames.to_vec();
        if pose_confidence.is_finite() {
            p.pose_confidence = (pose_confidence as f64).clamp(0.0, 1.0);
        }
        for tp in trajectory {
            let pose = Pose2::new(tp.x_m as f64, tp.y_m as f64, tp.yaw_rad as f64);
            if !pose.is_finite() {
                continue;
            }
            p.traj.insert(tp.tick, pose);
            if let Some(rssi) = p.rssi.remove(&tp.tick) {
                edges.push((tp.tick, pose, rssi));
            }
        }
        if let Some((&newest, _)) = p.traj.last_key_value() {
            let keep_from = newest.saturating_sub(keep);
            while let Some((&t, _)) = p.traj.first_key_value() {
                if t >= keep_from {
                    break;
                }
                p.traj.remove(&t);
            }
        }
        let mut added = 0;
        for (tick, pose, rssi) in edges {
            let Some(own) = self.history.get(&tick).copied() else {
                continue;
            };
            let Some(p) = self.peers.get_mut(&peer) else {
                break;
            };
            if p.dgorl.add_edge(RangeEdge {
                tick,
                own,
                peer: pose,
                rssi_dbm: rssi,
                walls: 0.0,
            }) {
                p.new_edges += 1;
                added += 1;
            }
        }
        self.stats.edges += added;
    }

    /// `odom_self_from_odom_j` where this mode uses one (placing maps, positions, goals).
    pub fn transform_of(&self, peer: u32) -> Option<Pose2> {
        if let Some(t) = self.known.get(&peer) {
            return Some(*t);
        }
        self.peers
            .get(&peer)
            .and_then(|p| p.frame)
            .filter(|f| f.used)
            .map(|f| f.transform)
    }

    /// A neighbour's current frame estimate (used or not).
    pub fn frame(&self, peer: u32) -> Option<FrameState> {
        self.peers.get(&peer).and_then(|p| p.frame)
    }

    /// Own estimates of the last ticks, for the share envelope.
    pub fn trajectory_to_share(&self) -> Vec<TrajPoint> {
        if !self.shares_trajectory() {
            return Vec::new();
        }
        let n = self.history.len();
        self.history
            .iter()
            .skip(n.saturating_sub(self.cfg.share_points))
            .map(|(&tick, p)| TrajPoint {
                tick,
                x_m: p.x_m as f32,
                y_m: p.y_m as f32,
                yaw_rad: p.yaw_rad as f32,
            })
            .collect()
    }

    /// The frames this agent uses, for the neighbours' triple consistency.
    pub fn frames_to_share(&self) -> Vec<FrameEstimate> {
        if !self.estimates_frames() {
            return Vec::new();
        }
        self.peers
            .iter()
            .filter_map(|(&id, p)| {
                let f = p.frame.filter(|f| f.used)?;
                Some(FrameEstimate {
                    robot: id,
                    transform: f.transform,
                    confidence: f.confidence.clamp(0.0, 1.0) as f32,
                })
            })
            .collect()
    }

    /// Where each neighbour is relative to this robot (for `ale_m`): the neighbour's latest
    /// shared pose placed by the current frame estimate, minus the own estimate of the same
    /// tick. Known-start mode uses the known frames.
    pub fn neighbour_estimates(
        &self,
        latest_poses: &BTreeMap<u32, (u64, Pose2)>,
    ) -> Vec<NeighbourEstimate> {
        let mut out = Vec::new();
        for (&id, &(tick, pose)) in latest_poses {
            let frame = match self.known.get(&id) {
                Some(t) => Some((*t, 1.0)),
                None => self
                    .peers
                    .get(&id)
                    .and_then(|p| p.frame)
                    .map(|f| (f.transform, f.confidence)),
            };
            let (Some((t, conf)), Some(own)) = (frame, self.history.get(&tick)) else {
                continue;
            };
            let (x, y) = t.transform_point(pose.x_m, pose.y_m);
            out.push(NeighbourEstimate {
                peer: id,
                valid: 1,
                tick,
                dx_m: (x - own.x_m) as f32,
                dy_m: (y - own.y_m) as f32,
                confidence: conf as f32,
                ..NeighbourEstimate::default()
            });
        }
        out
    }

    /// The latest shared pose of every neighbour that shares a trajectory.
    pub fn latest_peer_poses(&self) -> BTreeMap<u32, (u64, Pose2)> {
        self.peers
            .iter()
            .filter_map(|(&id, p)| p.traj.last_key_value().map(|(&t, &q)| (id, (t, q))))
            .collect()
    }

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
        let n = p.dgorl.solve(&extra, walls);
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
        match best {
            Some((h, m)) => accept_match(&self.cfg, &mut self.stats, p, h, m, frame),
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
fn match_support(cfg: &LocalizerConfig, m: &MatchResult) -> f64 {
    m.inlier_fraction * (m.overlap as f64 / (2 * cfg.match_min_overlap) as f64).min(1.0)
}

/// Gates the best match `m` (from the window of hypothesis `h`, `None`: around the
/// map-supported frame) by its inliers, overlap and RSSI cost; an accepted match refines the
/// nearest hypothesis and becomes the map-supported frame. Counts the outcome and records
/// the match on the peer.
fn accept_match(
    cfg: &LocalizerConfig,
    stats: &mut LocalizerStats,
    p: &mut PeerLoc,
    h: Option<usize>,
    m: MatchResult,
    mut frame: Option<FrameState>,
) -> Option<FrameState> {
    let accepted = m.inlier_fraction >= cfg.match_min_inliers && m.overlap >= cfg.match_min_overlap;
    let rssi_ok = match p.dgorl.best() {
        Some(b) => p.dgorl.cost_of(m.transform) - b.cost <= cfg.rssi_slack,
        None => true,
    };
    if accepted && !rssi_ok {
        stats.matches_rejected_by_rssi += 1;
    }
    if accepted && rssi_ok {
        stats.matches_accepted += 1;
        if h.is_some() {
            // The hypotheses were re-sorted by the re-weighting: refine the one nearest to
            // the match.
            if let Some(idx) = nearest_hypothesis(p.dgorl.hypotheses(), &m.transform) {
                p.dgorl.refine(idx, m.transform, None);
            }
        }
        let old = frame.filter(|f| f.map_supported).map(|f| f.transform);
        let t = match old {
            // Tiny changes are not worth re-placing the whole map.
            Some(o)
                if o.distance_to(&m.transform) < 0.01
                    && ipc_types::frames::normalize_angle(o.yaw_rad - m.transform.yaw_rad)
                        .abs()
                        < 0.003 =>
            {
                o
            }
            _ => m.transform,
        };
        frame = Some(FrameState {
            transform: t,
            confidence: match_support(cfg, &m).clamp(0.0, 1.0),
            sigma_m: 0.05,
            map_supported: true,
            used: true,
        });
    }
    p.last_match = Some(m);
    frame
}

fn nearest_hypothesis(hyps: &[Hypothesis], t: &Pose2) -> Option<usize> {
    hyps.iter()
        .enumerate()
        .map(|(i, h)| (i, h.transform.distance_to(t)))
        .filter(|(_, d)| *d < 1.0)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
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

/// Walls between two points of the own frame on a map: free→occupied transitions along the
/// segment (the world-server's radio model counts walls the same way on the true grid).
pub fn count_walls<V: OccupancyView + ?Sized>(map: &V, a: (f64, f64), b: (f64, f64)) -> u32 {
    // Amanatides–Woo traversal of the cells the segment crosses.
    let (x0, y0) = (a.0 / CELL_M, a.1 / CELL_M);
    let (x1, y1) = (b.0 / CELL_M, b.1 / CELL_M);
    let (dx, dy) = (x1 - x0, y1 - y0);
    if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite())
        || dx.abs() + dy.abs() > 1e5
    {
        return 0;
    }
    let (mut ix, mut iy) = (x0.floor() as i64, y0.floor() as i64);
    let (ex, ey) = (x1.floor() as i64, y1.floor() as i64);
    let step_x: i64 = if dx > 0.0 { 1 } else { -1 };
    let step_y: i64 = if dy > 0.0 { 1 } else { -1 };
    let t_delta_x = if dx != 0.0 {
        (1.0 / dx).abs()
    } else {
        f64::INFINITY
    };
    let t_delta_y = if dy != 0.0 {
        (1.0 / dy).abs()
    } else {
        f64::INFINITY
    };
    let mut t_max_x = if dx > 0.0 {
        (ix as f64 + 1.0 - x0) * t_delta_x
    } else if dx < 0.0 {
        (x0 - ix as f64) * t_delta_x
    } else {
        f64::INFINITY
    };
    let mut t_max_y = if dy > 0.0 {
        (iy as f64 + 1.0 - y0) * t_delta_y
    } else if dy < 0.0 {
        (y0 - iy as f64) * t_delta_y
    } else {
        f64::INFINITY
    };
    let max_steps = (ex - ix).unsigned_abs() + (ey - iy).unsigned_abs();
    let mut walls = 0;
    // The robots' own cells never count as a wall.
    let mut inside = true;
    for _ in 0..=max_steps {
        let occ = map.cell(ix, iy) >= LOGODDS_OCCUPIED_Q;
        if occ && !inside {
            walls += 1;
        }
        inside = occ;
        if ix == ex && iy == ey {
            break;
        }
        if t_max_x < t_max_y {
            ix += step_x;
            t_max_x += t_delta_x;
        } else {
            iy += step_y;
            t_max_y += t_delta_y;
        }
    }
    walls
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walls_are_counted_as_transitions() {
        // Two one-cell walls at x = 1.0 m and x = 2.0 m.
        let map = |gx: i64, _gy: i64| if gx == 20 || gx == 40 { 20i8 } else { -5 };
        assert_eq!(count_walls(&map, (0.5, 0.5), (2.5, 0.5)), 2);
        assert_eq!(count_walls(&map, (0.5, 0.5), (1.5, 0.5)), 1);
        assert_eq!(count_walls(&map, (0.2, 0.5), (0.9, 0.5)), 0);
    }

    #[test]
    fn dead_reckoning_modes_follow_odometry_and_restore() {
        let mut loc = Localizer::new(
            LocalizerConfig::new(Localization::Odometry, 0),
            BTreeMap::new(),
        );
        let empty = |_: i64, _: i64| 0i8;
        let p = loc.update_own(1, Pose2::new(1.0, 0.0, 0.1), &empty, None);
        assert_eq!(p, Pose2::new(1.0, 0.0, 0.1));
        assert!(
            loc.trajectory_to_share().is_empty(),
            "odometry mode shares no trajectory"
        );
        let ck = loc.checkpoint().unwrap();
        // A restarted agent whose estimate had been corrected continues from it.
        let mut again = Localizer::new(
            LocalizerConfig::new(Localization::Dgorl, 0),
            BTreeMap::new(),
        );
        again.restore(&LocalizationCheckpoint {
            estimate: Pose2::new(2.0, 0.0, 0.1),
            ..ck
        });
        let q = again.update_own(5, Pose2::new(1.5, 0.0, 0.1), &empty, None);
        assert!((q.x_m - 2.5).abs() < 1e-9 && q.y_m.abs() < 1e-9, "{q:?}");
        assert_eq!(again.trajectory_to_share().len(), 1);
    }
}
