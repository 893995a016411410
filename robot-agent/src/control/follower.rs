//! Pure-pursuit path follower for a differential-drive robot that never reverses.
//!
//! The lookahead point is the first path point at least `lookahead_m` from the robot at or
//! after the closest point (searched forward only, so the robot never turns back to an
//! already passed part of the path). A large heading error is fixed by rotating in place;
//! otherwise the robot drives the pure-pursuit arc `κ = 2·sin α / L`, slowing down near
//! the goal and when the arc would need more than the maximum turn rate.

use ipc_types::config::RobotConfig;
use ipc_types::frames::{normalize_angle, Pose2};

/// Follower parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerConfig {
    /// Pure-pursuit lookahead distance (m). Default 0.3.
    pub lookahead_m: f64,
    /// Heading error above which the robot rotates in place (rad). Default 0.7 (40°).
    pub rotate_in_place_rad: f64,
    /// Proportional gain of in-place rotation (1/s). Default 2.0.
    pub k_rotate: f64,
    /// Distance to the goal below which speed ramps down (m). Default 0.4.
    pub slow_radius_m: f64,
    /// Minimum forward speed while driving (m/s), so the ramp never stalls. Default 0.04.
    pub min_v_mps: f64,
    /// Distance at which the path's end counts as reached (m). Default 0.1.
    pub goal_tolerance_m: f64,
    /// How far ahead (in path points) the closest point is searched. Default 40.
    pub search_window: usize,
}

impl Default for FollowerConfig {
    fn default() -> Self {
        Self {
            lookahead_m: 0.3,
            rotate_in_place_rad: 0.7,
            k_rotate: 2.0,
            slow_radius_m: 0.4,
            min_v_mps: 0.04,
            goal_tolerance_m: 0.1,
            search_window: 40,
        }
    }
}

/// One velocity command from the follower.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerOutput {
    /// Forward speed, `0 ≤ v ≤ max_v`.
    pub v_mps: f64,
    /// Turn rate, `|ω| ≤ max_ω`.
    pub omega_rps: f64,
    /// The path's end is within `goal_tolerance_m` (or there is no path).
    pub reached: bool,
}

/// Pure-pursuit follower state (the path and the progress along it).
#[derive(Debug, Clone, Default)]
pub struct PathFollower {
    /// Parameters.
    pub cfg: FollowerConfig,
    path: Vec<(f64, f64)>,
    idx: usize,
}

/// Rotation command towards a heading error, within limits.
pub fn rotate_towards(err_rad: f64, k: f64, robot: &RobotConfig) -> f64 {
    let w = robot.max_omega_rps.abs();
    (k * err_rad).clamp(-w, w)
}

impl PathFollower {
    /// A follower without a path.
    pub fn new(cfg: FollowerConfig) -> Self {
        Self {
            cfg,
            path: Vec::new(),
            idx: 0,
        }
    }

    /// Replaces the path (metric points in the odom frame; non-finite points are dropped).
    pub fn set_path(&mut self, path: Vec<(f64, f64)>) {
        self.path = path
            .into_iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        self.idx = 0;
    }

    /// Drops the path.
    pub fn clear(&mut self) {
        self.path.clear();
        self.idx = 0;
    }

    /// The current path.
    pub fn path(&self) -> &[(f64, f64)] {
        &self.path
    }

    /// Index of the closest path point found so far.
    pub fn progress_index(&self) -> usize {
        self.idx
    }

    /// Length of the path still ahead of `pose` (m): to the closest point found so far,
    /// then along the path to its end; `None` without a path.
    pub fn remaining_m(&self, pose: Pose2) -> Option<f64> {
        let i = self.idx.min(self.path.len().checked_sub(1)?);
        let p = self.path[i];
        let along: f64 = self.path[i..]
            .windows(2)
            .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
            .sum();
        Some((p.0 - pose.x_m).hypot(p.1 - pose.y_m) + along)
    }

    /// Computes the command for the current pose.
    pub fn step(&mut self, pose: Pose2, robot: &RobotConfig) -> FollowerOutput {
        let stop = |reached| FollowerOutput {
            v_mps: 0.0,
            omega_rps: 0.0,
            reached,
        };
        let Some(&goal) = self.path.last() else {
            return stop(true);
        };
        if !pose.is_finite() {
            return stop(false);
        }
        let d = |p: (f64, f64)| (p.0 - pose.x_m).hypot(p.1 - pose.y_m);
        let dist_goal = d(goal);
        if dist_goal <= self.cfg.goal_tolerance_m {
            return stop(true);
        }
        // Closest point, searched forward from the last one.
        let end = (self.idx + self.cfg.search_window.max(1)).min(self.path.len());
        let mut best = (f64::INFINITY, self.idx);
        for (j, &p) in self.path.iter().enumerate().take(end).skip(self.idx) {
            let dj = d(p);
            if dj < best.0 {
                best = (dj, j);
            }
        }
        self.idx = best.1;
        let target = self.path[self.idx..]
            .iter()
            .copied()
            .find(|&p| d(p) >= self.cfg.lookahead_m)
            .unwrap_or(goal);
        let (dx, dy) = (target.0 - pose.x_m, target.1 - pose.y_m);
        let l = dx.hypot(dy).max(1e-6);
        let alpha = normalize_angle(dy.atan2(dx) - pose.yaw_rad);
        let vmax = robot.max_v_mps.abs();
        let wmax = robot.max_omega_rps.abs();
        if alpha.abs() > self.cfg.rotate_in_place_rad {
            return FollowerOutput {
                v_mps: 0.0,
                omega_rps: rotate_towards(alpha, self.cfg.k_rotate, robot),
                reached: false,
            };
        }
        let ramp = (dist_goal / self.cfg.slow_radius_m.max(1e-6)).min(1.0);
        // Slow down for sharper turns so the arc stays close to the path.
        let turn = 1.0 - 0.5 * (alpha.abs() / self.cfg.rotate_in_place_rad.max(1e-6)).min(1.0);
        let mut v = (vmax * ramp * turn).max(self.cfg.min_v_mps.min(vmax));
        let kappa = 2.0 * alpha.sin() / l;
        let mut w = v * kappa;
        if w.abs() > wmax {
            v = wmax / kappa.abs();
            w = wmax * w.signum();
        }
        FollowerOutput {
            v_mps: v.clamp(0.0, vmax),
            omega_rps: w.clamp(-wmax, wmax),
            reached: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Unicycle integration over one 0.2 s tick in 10 substeps.
    pub(crate) fn integrate(p: Pose2, v: f64, w: f64) -> Pose2 {
        let mut p = p;
        for _ in 0..10 {
            let dt = 0.02;
            p = Pose2::new(
                p.x_m + v * dt * p.yaw_rad.cos(),
                p.y_m + v * dt * p.yaw_rad.sin(),
                p.yaw_rad + w * dt,
            );
        }
        p
    }

    #[test]
    fn straight_corridor_reaches_goal() {
        let robot = RobotConfig::default();
        let mut f = PathFollower::new(FollowerConfig::default());
        f.set_path((0..=60).map(|i| (i as f64 * 0.05, 0.0)).collect());
        let mut p = Pose2::new(0.0, 0.05, 0.3);
        let mut reached = false;
        for _ in 0..200 {
            let o = f.step(p, &robot);
            assert!(o.v_mps >= 0.0 && o.v_mps <= robot.max_v_mps + 1e-12);
            assert!(o.omega_rps.abs() <= robot.max_omega_rps + 1e-12);
            if o.reached {
                reached = true;
                break;
            }
            p = integrate(p, o.v_mps, o.omega_rps);
            // Stays inside a 0.4 m wide corridor around the path.
            assert!(p.y_m.abs() < 0.2, "left the corridor: {p:?}");
        }
        assert!(reached, "did not reach: {p:?}");
        assert!((p.x_m - 3.0).abs() < 0.15);
    }

    #[test]
    fn goal_behind_rotates_in_place() {
        let robot = RobotConfig::default();
        let mut f = PathFollower::new(FollowerConfig::default());
        f.set_path(vec![(0.0, 0.0), (-0.5, 0.0), (-1.0, 0.0)]);
        let o = f.step(Pose2::IDENTITY, &robot);
        assert_eq!(o.v_mps, 0.0);
        assert!(o.omega_rps.abs() > 0.5);
        let mut p = Pose2::IDENTITY;
        for _ in 0..100 {
            let o = f.step(p, &robot);
            if o.reached {
                return;
            }
            p = integrate(p, o.v_mps, o.omega_rps);
        }
        panic!("never reached {p:?}");
    }

    #[test]
    fn degenerate_inputs() {
        let robot = RobotConfig::default();
        let mut f = PathFollower::new(FollowerConfig::default());
        assert!(f.step(Pose2::IDENTITY, &robot).reached);
        f.set_path(vec![(f64::NAN, 0.0), (1.0, 0.0)]);
        assert_eq!(f.path().len(), 1);
        let o = f.step(Pose2::new(f64::NAN, 0.0, 0.0), &robot);
        assert_eq!((o.v_mps, o.omega_rps, o.reached), (0.0, 0.0, false));
    }

    #[test]
    fn remaining_length_runs_from_the_closest_point_to_the_end() {
        let mut f = PathFollower::new(FollowerConfig::default());
        assert_eq!(f.remaining_m(Pose2::IDENTITY), None);
        f.set_path(vec![(0.0, 0.0), (1.0, 0.0), (1.0, 2.0)]);
        let r = f.remaining_m(Pose2::new(0.0, 0.5, 0.0)).unwrap();
        assert!((r - 3.5).abs() < 1e-9, "{r}");
    }
}
