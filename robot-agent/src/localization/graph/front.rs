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

use ipc_types::frames::Pose2;
use ipc_types::scan::{OwnedScan, Scan};
use tracing::info;

use super::closure::{self, ClosureConfig, ClosureOutcome};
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
    /// Largest key-frame shift of a solve below which the scan map is kept (0.02 m).
    pub rebuild_min_shift_m: f64,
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
            rebuild_min_shift_m: 0.02,
        }
    }

    pub fn stats(&self) -> ClosureStats {
        self.stats
    }

    pub fn graph(&self) -> &PoseGraph {
        &self.graph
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
                return None;
            }
            ClosureOutcome::Found(c) => c,
        };
        self.stats.attempts += 1;
        let before = self.graph.nodes()[new].pose;
        let edge = self.graph.add_loop(c.old, c.new, c.z, c.info)?;
        let out = self.graph.optimize();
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
        if out.rejected.iter().any(|r| r.0 == edge) {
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
        info!(
            tick,
            old = c.old,
            new = c.new,
            inliers = c.inliers,
            overlap = c.overlap,
            rms_m = c.rms_m,
            shift_m = before.distance_to(&after),
            dyaw_deg =
                ipc_types::frames::normalize_angle(after.yaw_rad - before.yaw_rad).to_degrees(),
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
