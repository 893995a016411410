//! Scan-to-key-frame tracking (issue 13.3): every corrected scan is registered by
//! point-to-line ICP ([`super::icp`]) against the raw points of the key frames around the
//! robot, and the particle filter's estimate is pulled to the fused result.
//!
//! Why: the filter weighs scans against its own 5 cm log-odds map, whose hit cells carry
//! a ±2.5 cm staircase along every wall that is not grid-aligned; inside that flat top its
//! heading drifts by about a degree per ten seconds in the first rooms (measured on the
//! bookstore and the generated worlds: unaligned ATE is mostly a rigid rotation of 1–6°
//! that builds up in the first tens of seconds). The key frames keep their scans' raw
//! endpoints (1 cm lidar noise), and the old key frames of the same place — down to node
//! 0, the start pose — hold the heading the robot started with.
//!
//! **Only where it is pinned.** The registration's information `Ω = H / (σ²·c)` (its
//! Hessian over the point variance and the correlation of neighbouring points, as a loop
//! edge's) is split into eigen-directions; the estimate moves to the registration along
//! those with σ under [`TrackConfig::strong_sigma_m`] and stays along the others. A
//! corridor constrains only across itself, so along it the filter's estimate stays.
//!
//! **Gates** (a skipped registration changes nothing and is counted): enough inliers, a
//! small residual, a fused correction under a bound ([`TrackConfig::max_correction_m`]).
//!
//! **Off by default** (`SEAL_TUNE=tracking=1`): on the filter's test tour it cuts the RMS
//! error (0.052 → 0.038, 0.043 → 0.024, 0.052 → 0.047 m) and on the bookstore seeds 1–5
//! the mean ATE (0.079 → 0.069 m), but on the generated evaluation worlds 2000–2009 it
//! raised the mean ATE 0.270 → 0.418 m (mixed 2004: a registration locked onto a
//! look-alike and walked one robot's heading 6° in 10 s). Tried and dropped: gating by the
//! filter's 3 σ (the filter's own jumps got through, bookstore ATE 0.19 m), a Kalman gain
//! against the filter's covariance (a partial pull along a corridor compounds: 0.59 m in
//! 4 s), refusing corrections above 3 cm / 0.5° (evaluation ATE worse still).
//!
//! The submap is chosen, and its lines fitted, once per key frame or graph solve (the key
//! frames within [`TrackConfig::reach_m`] of the newest, at most [`TrackConfig::max_keyframes`]
//! nearest); between them only the registration runs.

use ipc_types::frames::{normalize_angle, Pose2};
use nalgebra::{Matrix3, Vector3};

use super::icp::{self, IcpConfig, PointIndex};
use super::PoseGraph;

/// Parameters of the tracking.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackConfig {
    /// Key frames within this distance of the newest form the submap (3 m) …
    pub reach_m: f64,
    /// … at most this many nearest (12), nearness being the distance plus this many metres
    /// per radian of heading difference (1 m: in a spin in place every key frame is at the
    /// same spot, and the ones looking the same way are the ones that overlap).
    pub max_keyframes: usize,
    pub turn_weight_m: f64,
    /// Scan points registered at most (300, evenly thinned).
    pub max_points: usize,
    /// At least this share of them must find a line within the trim (0.3) …
    pub min_inlier_share: f64,
    /// … and at least this many (60).
    pub min_inliers: usize,
    /// RMS residual at most (0.025 m).
    pub max_rms_m: f64,
    /// σ of a point's distance to its line (0.02 m) and points per independent measurement
    /// (10), as for loop edges.
    pub point_sigma_m: f64,
    pub correlation: f64,
    /// The correction is taken along the directions in which the registration's σ is under
    /// this (0.01 m, heading at a lever of 1 m: 0.57°), in full, and not at all along the
    /// others. A partial pull (a Kalman gain against the filter's covariance) along a
    /// weakly constrained direction compounds tick after tick: it walked a robot 0.59 m
    /// down a bookstore corridor in 4 s.
    pub strong_sigma_m: f64,
    /// A fused correction larger than this is refused (0.15 m, 3°). Not the filter's 3 σ:
    /// the filter's own likelihood (5 cm cells) jumps by 2° and 6 cm when it rebuilds its
    /// table at a key frame while its cloud stays at a fraction of a degree, and then the
    /// registration is the one to believe (measured on the test tour).
    pub max_correction_m: f64,
    pub max_correction_yaw_rad: f64,
    pub icp: IcpConfig,
}

impl Default for TrackConfig {
    fn default() -> Self {
        Self {
            reach_m: 3.0,
            max_keyframes: 12,
            turn_weight_m: 1.0,
            max_points: 300,
            min_inlier_share: 0.3,
            min_inliers: 60,
            max_rms_m: 0.025,
            point_sigma_m: 0.02,
            correlation: 10.0,
            strong_sigma_m: 0.01,
            max_correction_m: 0.15,
            max_correction_yaw_rad: 3f64.to_radians(),
            icp: IcpConfig::default(),
        }
    }
}

/// Counters of the tracking.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TrackStats {
    /// Registrations tried / applied.
    pub attempts: u64,
    pub applied: u64,
    /// Skipped: no line for enough points, residual too large, correction outside the
    /// filter's belief.
    pub too_few: u64,
    pub residual: u64,
    pub outside: u64,
    /// Submaps built.
    pub submaps: u64,
}

/// The tracking of one agent. See the module docs.
#[derive(Debug, Clone, Default)]
pub struct Tracker {
    pub cfg: TrackConfig,
    submap: Option<PointIndex>,
    /// The graph revision the submap was built for.
    built_for: Option<u64>,
    stats: TrackStats,
    /// The last applied pose and the odometry reading of its tick: the next registration
    /// also starts from it carried along by the odometry, so a jump of the filter (its
    /// likelihood has side modes a few centimetres to a degree away) does not drag the
    /// registration into the same side minimum.
    last: Option<(Pose2, Pose2)>,
}

impl Tracker {
    pub fn new(cfg: TrackConfig) -> Self {
        Self {
            cfg,
            ..Self::default()
        }
    }

    pub fn stats(&self) -> TrackStats {
        self.stats
    }

    /// The fused pose for the filter's `estimate` (covariance `cov`) and the scan
    /// endpoints `points` (robot frame) of the tick with odometry reading `odom`,
    /// registered against the key frames of `g` at revision `revision`; `None` when a gate
    /// refuses it or there is no submap yet.
    pub fn track(
        &mut self,
        g: &PoseGraph,
        revision: u64,
        estimate: Pose2,
        cov: &Matrix3<f64>,
        points: &[(f64, f64)],
        odom: Pose2,
    ) -> Option<Pose2> {
        let carried = self
            .last
            .take()
            .map(|(p, o)| p.compose(&o.inverse().compose(&odom)));
        let fused = self.register(g, revision, estimate, cov, points, carried)?;
        self.last = Some((fused, odom));
        Some(fused)
    }

    fn register(
        &mut self,
        g: &PoseGraph,
        revision: u64,
        estimate: Pose2,
        cov: &Matrix3<f64>,
        points: &[(f64, f64)],
        carried: Option<Pose2>,
    ) -> Option<Pose2> {
        if self.built_for != Some(revision) {
            self.submap = submap(g, &self.cfg);
            self.built_for = Some(revision);
            self.stats.submaps += 1;
        }
        let old = self.submap.as_ref()?;
        let local = icp::thin_evenly(points.to_vec(), self.cfg.max_points);
        if local.is_empty() {
            return None;
        }
        self.stats.attempts += 1;
        let need = self
            .cfg
            .min_inliers
            .max((self.cfg.min_inlier_share * local.len() as f64).ceil() as usize);
        let from_estimate = icp::refine(old, &local, estimate, need, &self.cfg.icp);
        let from_carried = carried
            .filter(|c| c.distance_to(&estimate) > 1e-4)
            .and_then(|c| icp::refine(old, &local, c, need, &self.cfg.icp));
        let best = [from_estimate, from_carried]
            .into_iter()
            .flatten()
            .max_by(|a, b| a.inliers.cmp(&b.inliers).then(b.rms_m.total_cmp(&a.rms_m)));
        let Some(r) = best.filter(|r| r.inliers >= need) else {
            self.stats.too_few += 1;
            return None;
        };
        if r.rms_m > self.cfg.max_rms_m {
            self.stats.residual += 1;
            return None;
        }
        let Some(fused) = fuse(estimate, r.pose, &r.hessian, &self.cfg) else {
            self.stats.outside += 1;
            return None;
        };
        self.stats.applied += 1;
        let dyaw = normalize_angle(fused.yaw_rad - estimate.yaw_rad);
        if fused.distance_to(&estimate) > 0.03 || dyaw.abs() > 0.5f64.to_radians() {
            tracing::debug!(
                shift_m = fused.distance_to(&estimate),
                dyaw_deg = dyaw.to_degrees(),
                inliers = r.inliers,
                points = local.len(),
                rms_m = r.rms_m,
                pf_sigma_yaw_deg = cov[(2, 2)].max(0.0).sqrt().to_degrees(),
                "tracking: large correction"
            );
        }
        Some(fused)
    }
}

/// The submap around the newest key frame (see the module docs).
fn submap(g: &PoseGraph, cfg: &TrackConfig) -> Option<PointIndex> {
    let nodes = g.nodes();
    let newest = nodes.last()?;
    let mut near: Vec<(f64, usize)> = nodes
        .iter()
        .enumerate()
        .filter(|(_, n)| n.pose.distance_to(&newest.pose) <= cfg.reach_m)
        .map(|(i, n)| {
            let turn = normalize_angle(n.pose.yaw_rad - newest.pose.yaw_rad).abs();
            (
                n.pose.distance_to(&newest.pose) + cfg.turn_weight_m * turn,
                i,
            )
        })
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    near.truncate(cfg.max_keyframes.max(1));
    let pts: Vec<(f64, f64)> = near
        .iter()
        .flat_map(|&(_, i)| {
            let kf = &nodes[i];
            kf.points
                .iter()
                .map(|&(x, y)| kf.pose.transform_point(x as f64, y as f64))
        })
        .collect();
    Some(PointIndex::new(pts, &cfg.icp))
}

/// The filter's estimate fused with a registration (see the module docs); `None` when the
/// fused correction is larger than the configured bound.
fn fuse(est: Pose2, reg: Pose2, hessian: &Matrix3<f64>, cfg: &TrackConfig) -> Option<Pose2> {
    // Information in metres throughout: heading scaled by a lever of one metre.
    let lever = 1.0;
    let scale = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1.0 / lever));
    let omega = scale * hessian * scale / (cfg.point_sigma_m.powi(2) * cfg.correlation.max(1.0));
    let d = Vector3::new(
        reg.x_m - est.x_m,
        reg.y_m - est.y_m,
        normalize_angle(reg.yaw_rad - est.yaw_rad) * lever,
    );
    if !(omega.iter().all(|v| v.is_finite()) && d.iter().all(|v| v.is_finite())) {
        return None;
    }
    let eig = omega.symmetric_eigen();
    let strong = 1.0 / cfg.strong_sigma_m.powi(2);
    let mut delta = Vector3::zeros();
    for k in 0..3 {
        if eig.eigenvalues[k] >= strong {
            let v = eig.eigenvectors.column(k);
            delta += v * v.dot(&d);
        }
    }
    delta[2] /= lever;
    if delta[0].hypot(delta[1]) > cfg.max_correction_m
        || delta[2].abs() > cfg.max_correction_yaw_rad
    {
        return None;
    }
    Some(Pose2::new(
        est.x_m + delta[0],
        est.y_m + delta[1],
        normalize_angle(est.yaw_rad + delta[2]),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_strong_registration_moves_the_estimate_and_a_corridor_only_across_it() {
        let cfg = TrackConfig::default();
        let est = Pose2::new(1.0, 2.0, 0.5);
        let reg = Pose2::new(1.02, 2.01, 0.5 + 0.005);
        // Well constrained in every direction: the fused pose is the registration.
        let strong = Matrix3::from_diagonal(&Vector3::new(1e3, 1e3, 1e3));
        let f = fuse(est, reg, &strong, &cfg).unwrap();
        assert!(f.distance_to(&reg) < 1e-9, "{f:?}");
        assert!((f.yaw_rad - reg.yaw_rad).abs() < 1e-9);
        // A corridor along x: across (y) and yaw follow the registration, along (x) stays.
        let corridor = Matrix3::from_diagonal(&Vector3::new(1e-3, 1e3, 1e3));
        let f = fuse(est, reg, &corridor, &cfg).unwrap();
        assert!((f.x_m - est.x_m).abs() < 1e-9, "{f:?}");
        assert!((f.y_m - reg.y_m).abs() < 1e-9);
        // A correction larger than the bound is refused.
        let far = Pose2::new(1.3, 2.0, 0.5);
        assert!(fuse(est, far, &strong, &cfg).is_none());
    }
}
