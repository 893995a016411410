//! Noisy wheel odometry: the odometry motion model of Probabilistic Robotics (Thrun et al.,
//! Table 5.6, `sample_motion_model_odometry`) with the α parameters of
//! [`OdomNoiseConfig`].
//!
//! Per control tick the true relative motion between the last two tick poses is split into
//! `(δrot1, δtrans, δrot2)` (`δrot1 = 0` when `δtrans < 1e-6`). Backward motion is
//! represented as a negative `δtrans` with `δrot1` folded into (−π/2, π/2] so reversing does
//! not look like a half turn. Each component is perturbed by a zero-mean Gaussian of
//! variance `α1·δrot1² + α2·δtrans²`, `α3·δtrans² + α4·(δrot1² + δrot2²)`,
//! `α1·δrot2² + α2·δtrans²` respectively and the noisy motion is integrated into the
//! odometry pose, which starts at the identity of the robot's `odom` frame. A stationary
//! robot has zero variance and does not drift.

use ipc_types::config::OdomNoiseConfig;
use ipc_types::frames::Pose2;
use rand::Rng;
use rand_distr::StandardNormal;

/// One robot's odometry integrator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Odometry {
    /// Integrated (noisy) pose in the `odom` frame.
    pub pose: Pose2,
    /// True pose at the last update (world frame).
    pub last_true: Pose2,
    /// Measured (noisy) velocities over the last tick.
    pub v_mps: f64,
    pub omega_rps: f64,
}

pub use ipc_types::frames::decompose_motion as decompose;

impl Odometry {
    /// Starts at the odom-frame identity with the robot at `true_start`.
    pub fn new(true_start: Pose2) -> Odometry {
        Odometry {
            pose: Pose2::IDENTITY,
            last_true: true_start,
            v_mps: 0.0,
            omega_rps: 0.0,
        }
    }

    /// Integrates the motion from the last update to `true_now` over `dt` seconds.
    pub fn update(
        &mut self,
        true_now: Pose2,
        dt: f64,
        noise: &OdomNoiseConfig,
        rng: &mut impl Rng,
    ) {
        let (r1, t, r2) = decompose(self.last_true, true_now);
        self.last_true = true_now;
        let mut gauss = |var: f64| -> f64 {
            if var > 0.0 && var.is_finite() {
                var.sqrt() * rng.sample::<f64, _>(StandardNormal)
            } else {
                0.0
            }
        };
        let a = noise;
        let r1h = r1 - gauss(a.alpha1 * r1 * r1 + a.alpha2 * t * t);
        let th = t - gauss(a.alpha3 * t * t + a.alpha4 * (r1 * r1 + r2 * r2));
        let r2h = r2 - gauss(a.alpha1 * r2 * r2 + a.alpha2 * t * t);
        let p = self.pose;
        let heading = p.yaw_rad + r1h;
        self.pose = Pose2::new(
            p.x_m + th * heading.cos(),
            p.y_m + th * heading.sin(),
            p.yaw_rad + r1h + r2h,
        );
        if dt > 0.0 && dt.is_finite() {
            self.v_mps = th / dt;
            self.omega_rps = (r1h + r2h) / dt;
        } else {
            self.v_mps = 0.0;
            self.omega_rps = 0.0;
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::physics::integrate_arc;
    use ipc_types::frames::normalize_angle;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn still_robot_does_not_drift() {
        let start = Pose2::new(3.0, -1.0, 0.4);
        let mut o = Odometry::new(start);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..1000 {
            o.update(start, 0.2, &OdomNoiseConfig::default(), &mut rng);
        }
        assert_eq!(o.pose, Pose2::IDENTITY);
        assert_eq!((o.v_mps, o.omega_rps), (0.0, 0.0));
    }

    #[test]
    fn noiseless_odometry_tracks_relative_motion() {
        let start = Pose2::new(3.0, -1.0, 0.4);
        let zero = OdomNoiseConfig {
            alpha1: 0.0,
            alpha2: 0.0,
            alpha3: 0.0,
            alpha4: 0.0,
        };
        let mut o = Odometry::new(start);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut p = start;
        for k in 0..300 {
            let v = if k % 50 < 40 { 0.2 } else { -0.1 };
            p = integrate_arc(p, v, 0.3, 0.2);
            o.update(p, 0.2, &zero, &mut rng);
        }
        let want = start.inverse().compose(&p);
        assert!(o.pose.distance_to(&want) < 1e-9, "{:?} vs {want:?}", o.pose);
        assert!(normalize_angle(o.pose.yaw_rad - want.yaw_rad).abs() < 1e-9);
        assert!((o.v_mps + 0.1).abs() < 1e-4 && (o.omega_rps - 0.3).abs() < 1e-9);
    }

    #[test]
    fn moving_robot_drifts() {
        let start = Pose2::new(0.0, 0.0, 0.0);
        let mut o = Odometry::new(start);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut p = start;
        for _ in 0..1500 {
            p = integrate_arc(p, 0.2, 0.05, 0.2);
            o.update(p, 0.2, &OdomNoiseConfig::default(), &mut rng);
        }
        let err = o.pose.distance_to(&p);
        assert!(err > 0.01, "drift {err}");
        assert!(err < 20.0, "drift {err}");
    }
}
