//! The own pose graph (issue 13.3): loop closure for the particle filter's drift.
//!
//! * **Nodes** are key frames of the own trajectory: a new one whenever the particle filter's
//!   estimate has moved [`GraphConfig::keyframe_dist_m`] or turned
//!   [`GraphConfig::keyframe_yaw_rad`] since the last one, each carrying its scan (every
//!   [`GraphConfig::scan_stride`]-th beam) in its own frame. Node 0 is the first key frame and
//!   stays fixed: the own `odom` frame is where the robot started.
//! * **Odometry edges** link consecutive key frames with the particle filter's relative
//!   motion between them (the front end); their σ grows with the distance and the turn
//!   ([`GraphConfig::odom_sigma`]), so a correction is spread over the loop in proportion
//!   to how far the robot went.
//! * **Loop edges** ([`closure`]) come from matching the local map of the newest key frames
//!   (the last [`GraphConfig::local_keyframes`] scans, in the newest key frame's frame)
//!   against a submap of old key frames near the same place: correlative matching
//!   ([`super::mapmatch::match_map`]) in a window the accumulated drift allows, then
//!   Gauss–Newton point-to-distance-field refinement, whose Hessian gives the edge's
//!   information (a corridor constrains only across itself).
//! * **Optimization** ([`solve`]): Gauss–Newton, block-sparse normal equations, block-Jacobi
//!   PCG, loop edges through a Cauchy kernel (IRLS). After each solve a loop edge whose χ²
//!   still exceeds [`GraphConfig::reject_chi2`] is switched off for good and the graph is
//!   solved again without it: a false closure is first down-weighted by the kernel, then
//!   dropped. Work per solve is bounded by [`GraphConfig::max_iterations`] ×
//!   [`GraphConfig::max_cg_iterations`] sweeps over at most [`GraphConfig::max_nodes`]
//!   nodes; a solve runs only on the key frame that added a loop edge.

pub mod closure;
pub mod front;
pub mod icp;
mod solve;
pub mod track;

#[cfg(test)]
mod tests;

use ipc_types::frames::{normalize_angle, Pose2};
use nalgebra::Matrix3;

pub use closure::{ClosureConfig, ClosureOutcome};
pub use front::{ClosureEvent, ClosureStats, LoopCloser, PoseCorrection};
pub use solve::SolveStats;

/// Parameters of the pose graph.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraphConfig {
    /// A key frame every this distance of the estimate (0.5 m) …
    pub keyframe_dist_m: f64,
    /// … or this turn (0.35 rad ≈ 20°: the start spin gives 18 key frames).
    pub keyframe_yaw_rad: f64,
    /// Every this many beams of a key frame's scan are kept (3: 500 of 1500).
    pub scan_stride: usize,
    /// Odometry-edge σ: `(a_xy + b_xy·d, a_yaw + b_yaw·|Δθ| + c_yaw·d)` with `d` the
    /// distance (m) and `Δθ` the turn (rad) between the key frames: (0.01 m, 0.03, 0.003
    /// rad, 0.02, 0.006 rad/m; the filter's drift on the tuning worlds is ≈ 1° over a
    /// spin and a few centimetres per metre).
    pub odom_sigma: [f64; 5],
    /// Scale of the loop edges' Cauchy kernel in Mahalanobis units (2).
    pub cauchy_c: f64,
    /// A loop edge whose χ² stays above this after a solve is dropped (16.3 = χ²₃ at
    /// p = 0.001).
    pub reject_chi2: f64,
    /// Ridge added to every diagonal block (1e-6).
    pub damping: f64,
    /// Gauss–Newton iterations per solve (8).
    pub max_iterations: usize,
    /// CG iterations per Gauss–Newton step (600).
    pub max_cg_iterations: usize,
    /// A solve stops when no node moves more than this (m + rad, 1e-4).
    pub converged_step: f64,
    /// Key frames kept at most (1500: 750 m of travel at 0.5 m); beyond it no key frame
    /// is added and closure stops (logged once).
    pub max_nodes: usize,
    /// Key frames of the local map matched against old submaps (3).
    pub local_keyframes: usize,
}

impl Default for GraphConfig {
    fn default() -> Self {
        Self {
            keyframe_dist_m: 0.5,
            keyframe_yaw_rad: 0.35,
            scan_stride: 3,
            odom_sigma: [0.01, 0.03, 0.003, 0.02, 0.006],
            cauchy_c: 2.0,
            reject_chi2: 16.3,
            damping: 1e-6,
            max_iterations: 8,
            max_cg_iterations: 600,
            converged_step: 1e-4,
            max_nodes: 1500,
            local_keyframes: 3,
        }
    }
}

/// A key frame: its pose in the own `odom` frame (as optimized) and its scan endpoints in
/// its own frame.
#[derive(Debug, Clone)]
pub struct KeyFrame {
    pub tick: u64,
    pub pose: Pose2,
    /// Scan endpoints (robot frame, m).
    pub points: Vec<(f32, f32)>,
    /// The scan's kept ranges and geometry, to re-integrate the scan at a corrected pose.
    pub scan: Option<ipc_types::scan::OwnedScan>,
    /// Path length (m) from node 0 along the chain.
    pub path_m: f64,
    /// Accumulated |turn| (rad) from node 0 along the chain.
    pub turn_rad: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgeKind {
    Odometry,
    Loop,
}

/// A relative-pose constraint `z ≈ pose_from⁻¹ ∘ pose_to`.
#[derive(Debug, Clone, Copy)]
pub struct Edge {
    pub from: usize,
    pub to: usize,
    pub z: Pose2,
    pub info: Matrix3<f64>,
    pub kind: EdgeKind,
    /// False once the edge was rejected.
    pub active: bool,
}

/// Result of [`PoseGraph::optimize`].
#[derive(Debug, Clone, Default)]
pub struct OptimizeOutcome {
    pub stats: SolveStats,
    /// Loop edges dropped by the χ² test, with their χ² (edge index, χ²).
    pub rejected: Vec<(usize, f64)>,
    /// Largest change of a node's position (m).
    pub max_shift_m: f64,
}

/// The pose graph. See the module docs.
#[derive(Debug, Clone, Default)]
pub struct PoseGraph {
    pub cfg: GraphConfig,
    nodes: Vec<KeyFrame>,
    edges: Vec<Edge>,
}

impl PoseGraph {
    pub fn new(cfg: GraphConfig) -> Self {
        Self {
            cfg,
            nodes: Vec::new(),
            edges: Vec::new(),
        }
    }

    pub fn nodes(&self) -> &[KeyFrame] {
        &self.nodes
    }

    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    pub fn is_full(&self) -> bool {
        self.nodes.len() >= self.cfg.max_nodes
    }

    /// Whether `estimate` is far enough from the last key frame's (front-end) pose
    /// `last_front` for a new key frame.
    pub fn wants_keyframe(&self, last_front: Option<Pose2>, estimate: Pose2) -> bool {
        match last_front {
            None => true,
            Some(p) => {
                p.distance_to(&estimate) >= self.cfg.keyframe_dist_m
                    || normalize_angle(p.yaw_rad - estimate.yaw_rad).abs()
                        >= self.cfg.keyframe_yaw_rad
            }
        }
    }

    /// Adds a key frame at `pose`, linked to the previous one by the relative motion
    /// `odom_delta` (the front end's `prev⁻¹ ∘ now`). Returns its index, `None` when full.
    pub fn add_keyframe(
        &mut self,
        tick: u64,
        pose: Pose2,
        odom_delta: Option<Pose2>,
        points: Vec<(f32, f32)>,
        scan: Option<ipc_types::scan::OwnedScan>,
    ) -> Option<usize> {
        if self.is_full() || !pose.is_finite() {
            return None;
        }
        let idx = self.nodes.len();
        let (mut path_m, mut turn_rad) = (0.0, 0.0);
        if let (Some(d), Some(prev)) = (odom_delta, self.nodes.last()) {
            let dist = d.x_m.hypot(d.y_m);
            let turn = d.yaw_rad.abs();
            path_m = prev.path_m + dist;
            turn_rad = prev.turn_rad + turn;
            self.edges.push(Edge {
                from: idx - 1,
                to: idx,
                z: d,
                info: odom_information(&self.cfg, dist, turn),
                kind: EdgeKind::Odometry,
                active: true,
            });
        }
        self.nodes.push(KeyFrame {
            tick,
            pose,
            points,
            scan,
            path_m,
            turn_rad,
        });
        Some(idx)
    }

    /// Adds a loop edge `z ≈ pose_from⁻¹ ∘ pose_to`; returns its edge index.
    pub fn add_loop(
        &mut self,
        from: usize,
        to: usize,
        z: Pose2,
        info: Matrix3<f64>,
    ) -> Option<usize> {
        if from >= self.nodes.len() || to >= self.nodes.len() || from == to || !z.is_finite() {
            return None;
        }
        self.edges.push(Edge {
            from,
            to,
            z,
            info,
            kind: EdgeKind::Loop,
            active: true,
        });
        Some(self.edges.len() - 1)
    }

    /// χ² of an edge at the current poses.
    pub fn edge_chi2(&self, edge: usize) -> f64 {
        let poses: Vec<Pose2> = self.nodes.iter().map(|n| n.pose).collect();
        solve::chi2(&self.edges[edge], &poses)
    }

    /// Solves the graph; loop edges failing the χ² test are dropped and the graph solved
    /// again without them (at most three edges per call).
    pub fn optimize(&mut self) -> OptimizeOutcome {
        let before: Vec<Pose2> = self.nodes.iter().map(|n| n.pose).collect();
        let mut poses = before.clone();
        let mut out = OptimizeOutcome::default();
        for round in 0..4 {
            poses.copy_from_slice(&before);
            let st = solve::gauss_newton(&mut poses, &self.edges, &self.cfg);
            out.stats.iterations += st.iterations;
            out.stats.cg_iterations += st.cg_iterations;
            out.stats.cost_before = st.cost_before;
            out.stats.cost_after = st.cost_after;
            out.stats.last_step = st.last_step;
            if round == 3 {
                break;
            }
            let worst = self
                .edges
                .iter()
                .enumerate()
                .filter(|(_, e)| e.active && e.kind == EdgeKind::Loop)
                .map(|(i, e)| (i, solve::chi2(e, &poses)))
                .filter(|(_, c)| *c > self.cfg.reject_chi2)
                .max_by(|a, b| a.1.total_cmp(&b.1));
            match worst {
                Some((i, c)) => {
                    self.edges[i].active = false;
                    out.rejected.push((i, c));
                }
                None => break,
            }
        }
        out.max_shift_m = before
            .iter()
            .zip(&poses)
            .map(|(a, b)| a.distance_to(b))
            .fold(0.0, f64::max);
        for (n, p) in self.nodes.iter_mut().zip(poses) {
            n.pose = p;
        }
        out
    }
}

/// Information (inverse covariance, diagonal) of an odometry edge over `dist` m and `turn`
/// rad.
fn odom_information(cfg: &GraphConfig, dist: f64, turn: f64) -> Matrix3<f64> {
    let [a_xy, b_xy, a_yaw, b_yaw, c_yaw] = cfg.odom_sigma;
    let sxy = a_xy + b_xy * dist;
    let syaw = a_yaw + b_yaw * turn + c_yaw * dist;
    Matrix3::from_diagonal(&nalgebra::Vector3::new(
        1.0 / (sxy * sxy),
        1.0 / (sxy * sxy),
        1.0 / (syaw * syaw),
    ))
}
