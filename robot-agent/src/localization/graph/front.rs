//! The pose graph in the agent's tick ([`LoopCloser`]): key frames from the particle
//! filter's estimate, one closure attempt per key frame, the correction handed back.
//!
//! **What a closure corrects.** The particle filter is moved by the correction of the
//! newest key frame (every particle, rigidly), and its own scan map — the map it localizes
//! against — is rebuilt from the key frames' scans at their optimized poses
//! (re-anchored) when some key frame moved more than [`LoopCloser::rebuild_min_shift_m`]:
//! otherwise the drifted recent trail in that map would pull the estimate straight back.
//! The agent's GP map (what it plans on and shares) takes only future scans at the
//! corrected poses: re-placing its past scans would mean re-training the GP over the whole
//! map and re-sending every tile to every neighbour, and the drift a closure removes is
//! mostly ahead of the robot's next observations (the next scans of the same place
//! overwrite it).

use ipc_types::frames::{normalize_angle, Pose2};
use ipc_types::scan::{OwnedScan, Scan};
use serde::Serialize;
use tracing::info;

use super::closure::{self, ClosureConfig, ClosureOutcome};
use super::track::Tracker;
use super::{GraphConfig, PoseGraph};

/// Counters of the loop closure.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ClosureStats {
    pub keyframes: u64,
    pub attempts: u64,
    pub accepted: u64,
    /// Matches that failed a gate.
    pub gated: u64,
    /// Edges the optimization dropped (χ²).
    pub rejected: u64,
    pub map_rebuilds: u64,
}

/// One closure attempt that found a candidate, for the decision log (`loop-closure`
/// events in `logs/decisions-<i>.jsonl`): which key frames, what the match scored, and
/// either the correction it made or why it was refused. Positions are the two key frames'
/// in the own `odom` frame after the attempt (optimized when accepted), so a plot can draw
/// the closure as a line between them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClosureEvent {
    pub tick: u64,
    pub accepted: bool,
    /// Why it was refused (a gate of [`closure::detect`] or the χ² test after
    /// optimization); `None` when accepted.
    pub reason: Option<&'static str>,
    /// Key-frame indices (old, new) and their ticks.
    pub old_keyframe: usize,
    pub new_keyframe: usize,
    pub old_tick: u64,
    pub old_x_m: f64,
    pub old_y_m: f64,
    pub new_x_m: f64,
    pub new_y_m: f64,
    /// Path travelled between the two key frames (m).
    pub travel_m: f64,
    /// Share of the local map's points near a submap wall, overlapping points, RMS
    /// residual after refinement (NaN → null when the match did not get that far).
    pub inliers: f64,
    pub overlap: usize,
    pub rms_m: Option<f64>,
    /// χ² of the loop edge after optimization (accepted or rejected by it; null for gates).
    pub chi2: Option<f64>,
    /// The newest key frame's correction (after − before) and the largest shift of any key
    /// frame (accepted only; 0 otherwise).
    pub dx_m: f64,
    pub dy_m: f64,
    pub dyaw_deg: f64,
    pub max_node_shift_m: f64,
    /// The filter's scan map was rebuilt from the key frames at their optimized poses.
    pub map_rebuilt: bool,
}

/// A correction to apply to the own-pose filter.
#[derive(Debug, Clone, Copy)]
pub struct PoseCorrection {
    /// `corrected = world_from_old ∘ old` (left-multiplied onto every particle).
    pub world_from_old: Pose2,
    /// Re-anchor the filter's scan map from [`LoopCloser::keyframe_scans`].
    pub rebuild_map: bool,
}

/// The loop closure of one agent. See the module docs.
#[derive(Debug, Clone)]
pub struct LoopCloser {
    graph: PoseGraph,
    ccfg: ClosureConfig,
    /// The filter's estimate at the last key frame (in the filter's current frame).
    last_front: Option<Pose2>,
    cooldown: usize,
    stats: ClosureStats,
    full_logged: bool,
    /// Attempts since the last [`LoopCloser::take_events`].
    events: Vec<ClosureEvent>,
    /// Largest key-frame shift of a solve below which the scan map is kept (0.02 m).
    pub rebuild_min_shift_m: f64,
    /// Scan-to-key-frame registration of every corrected scan ([`super::track`]); `None`
    /// (the default) turns it off.
    pub tracker: Option<Tracker>,
    /// Bumped whenever a key frame is added or the graph is solved (the tracker's submap
    /// is rebuilt then).
    revision: u64,
}

impl LoopCloser {
    pub fn new(cfg: GraphConfig, ccfg: ClosureConfig) -> Self {
        Self {
            graph: PoseGraph::new(cfg),
            ccfg,
            last_front: None,
            cooldown: 0,
            stats: ClosureStats::default(),
            full_logged: false,
            events: Vec::new(),
            rebuild_min_shift_m: 0.02,
            tracker: None,
            revision: 0,
        }
    }

    /// The pose the filter's `estimate` (covariance `cov`) should move to for `scan` (taken
    /// at odometry reading `odom`), from the registration against the key frames around the
    /// robot ([`super::track`]).
    pub fn track(
        &mut self,
        estimate: Pose2,
        cov: nalgebra::Matrix3<f64>,
        scan: &Scan,
        odom: Pose2,
    ) -> Option<Pose2> {
        let tracker = self.tracker.as_mut()?;
        let kept = scan.strided(self.graph.cfg.scan_stride.max(1));
        let points: Vec<(f64, f64)> = endpoints(&kept)
            .into_iter()
            .map(|(x, y)| (x as f64, y as f64))
            .collect();
        tracker.track(&self.graph, self.revision, estimate, &cov, &points, odom)
    }

    pub fn stats(&self) -> ClosureStats {
        self.stats
    }

    pub fn graph(&self) -> &PoseGraph {
        &self.graph
    }

    /// The closure attempts since the last call, oldest first.
    pub fn take_events(&mut self) -> Vec<ClosureEvent> {
        std::mem::take(&mut self.events)
    }

    /// The event of an attempt between key frames `old` and `new` (positions as they are
    /// now), to be completed by the caller.
    fn event(
        &self,
        tick: u64,
        old: usize,
        new: usize,
        inliers: f64,
        overlap: usize,
    ) -> ClosureEvent {
        let nodes = self.graph.nodes();
        let (o, n) = (&nodes[old], &nodes[new]);
        ClosureEvent {
            tick,
            accepted: false,
            reason: None,
            old_keyframe: old,
            new_keyframe: new,
            old_tick: o.tick,
            old_x_m: o.pose.x_m,
            old_y_m: o.pose.y_m,
            new_x_m: n.pose.x_m,
            new_y_m: n.pose.y_m,
            travel_m: n.path_m - o.path_m,
            inliers,
            overlap,
            rms_m: None,
            chi2: None,
            dx_m: 0.0,
            dy_m: 0.0,
            dyaw_deg: 0.0,
            max_node_shift_m: 0.0,
            map_rebuilt: false,
        }
    }

    /// The key frames' scans at their optimized poses, oldest first.
    pub fn keyframe_scans(&self) -> impl Iterator<Item = (Pose2, Scan<'_>)> {
        self.graph
            .nodes()
            .iter()
            .filter_map(|n| Some((n.pose, n.scan.as_ref()?.view().ok()?)))
    }

    /// The filter's corrected estimate of this tick with the scan it was corrected with:
    /// adds a key frame when due and tries one closure for it.
    pub fn on_estimate(
        &mut self,
        tick: u64,
        estimate: Pose2,
        scan: &Scan,
    ) -> Option<PoseCorrection> {
        if !self.graph.wants_keyframe(self.last_front, estimate) {
            return None;
        }
        if self.graph.is_full() {
            if !self.full_logged {
                info!(
                    tick,
                    nodes = self.graph.nodes().len(),
                    "loop closure: key-frame cap reached, no more key frames"
                );
                self.full_logged = true;
            }
            return None;
        }
        let delta = self.last_front.map(|p| p.inverse().compose(&estimate));
        let stride = self.graph.cfg.scan_stride.max(1);
        let kept = scan.strided(stride);
        let points = endpoints(&kept);
        let new = self
            .graph
            .add_keyframe(tick, estimate, delta, points, Some(kept))?;
        self.revision += 1;
        self.last_front = Some(estimate);
        self.stats.keyframes += 1;
        if self.cooldown > 0 {
            self.cooldown -= 1;
            return None;
        }
        self.attempt(tick, new)
    }

    fn attempt(&mut self, tick: u64, new: usize) -> Option<PoseCorrection> {
        let outcome = closure::detect(&self.graph, &self.ccfg);
        let c = match outcome {
            ClosureOutcome::NoCandidate => return None,
            ClosureOutcome::Gated {
                old,
                reason,
                inliers,
                overlap,
                rms_m,
            } => {
                self.stats.attempts += 1;
                self.stats.gated += 1;
                info!(
                    tick,
                    old, new, reason, inliers, overlap, rms_m, "loop closure rejected: gate"
                );
                let mut ev = self.event(tick, old, new, inliers, overlap);
                ev.reason = Some(reason);
                ev.rms_m = rms_m.is_finite().then_some(rms_m);
                self.events.push(ev);
                return None;
            }
            ClosureOutcome::Found(c) => c,
        };
        self.stats.attempts += 1;
        let before = self.graph.nodes()[new].pose;
        let edge = self.graph.add_loop(c.old, c.new, c.z, c.info)?;
        let out = self.graph.optimize();
        self.revision += 1;
        self.stats.rejected += out.rejected.len() as u64;
        for &(e, chi2) in &out.rejected {
            let ed = self.graph.edges()[e];
            info!(
                tick,
                old = ed.from,
                new = ed.to,
                chi2,
                "loop closure rejected: χ² after optimization"
            );
        }
        let mut ev = self.event(tick, c.old, c.new, c.inliers, c.overlap);
        ev.rms_m = Some(c.rms_m);
        if let Some(&(_, chi2)) = out.rejected.iter().find(|r| r.0 == edge) {
            ev.reason = Some("χ² after optimization");
            ev.chi2 = Some(chi2);
            self.events.push(ev);
            return None;
        }
        self.stats.accepted += 1;
        self.cooldown = self.ccfg.cooldown_nodes;
        let after = self.graph.nodes()[new].pose;
        let world_from_old = after.compose(&before.inverse());
        let rebuild_map = out.max_shift_m > self.rebuild_min_shift_m;
        if rebuild_map {
            self.stats.map_rebuilds += 1;
        }
        self.last_front = Some(after);
        ev.accepted = true;
        ev.chi2 = Some(self.graph.edge_chi2(edge));
        ev.dx_m = after.x_m - before.x_m;
        ev.dy_m = after.y_m - before.y_m;
        ev.dyaw_deg = normalize_angle(after.yaw_rad - before.yaw_rad).to_degrees();
        ev.max_node_shift_m = out.max_shift_m;
        ev.map_rebuilt = rebuild_map;
        self.events.push(ev);
        info!(
            tick,
            old = c.old,
            new = c.new,
            inliers = c.inliers,
            overlap = c.overlap,
            rms_m = c.rms_m,
            shift_m = before.distance_to(&after),
            dyaw_deg = normalize_angle(after.yaw_rad - before.yaw_rad).to_degrees(),
            max_node_shift_m = out.max_shift_m,
            gn_iterations = out.stats.iterations,
            cg_iterations = out.stats.cg_iterations,
            rebuild_map,
            "loop closure accepted"
        );
        Some(PoseCorrection {
            world_from_old,
            rebuild_map,
        })
    }
}

/// A scan's endpoints with a return, robot frame.
fn endpoints(scan: &OwnedScan) -> Vec<(f32, f32)> {
    let Ok(view) = scan.view() else {
        return Vec::new();
    };
    let rmax = view.range_max_m();
    view.beams()
        .filter_map(|b| {
            let r = b.positive_hit(rmax)?;
            let a = b.angle_rad();
            Some(((r * a.cos()) as f32, (r * a.sin()) as f32))
        })
        .collect()
}
