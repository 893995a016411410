//! Prediction: the odometry motion model (Probabilistic Robotics Table 5.6, α-variances)
//! sampled per particle, plus the jitter floor.

use ipc_types::frames::Pose2;
use rand::Rng;
use rand_distr::StandardNormal;

use super::{decompose_motion, ParticleFilter};

impl ParticleFilter {
    fn gauss(&mut self, sigma: f64) -> f64 {
        if sigma > 0.0 && sigma.is_finite() {
            sigma * self.rng.sample::<f64, _>(StandardNormal)
        } else {
            0.0
        }
    }

    /// Propagates every particle by the odometry motion from `odom_prev` to `odom_now`
    /// (both in the odometry frame), sampling the α-model. Non-finite input and zero motion
    /// leave the particles untouched.
    pub fn predict(&mut self, odom_prev: Pose2, odom_now: Pose2) {
        if !odom_prev.is_finite() || !odom_now.is_finite() {
            return;
        }
        let (r1, t, r2) = decompose_motion(odom_prev, odom_now);
        if t == 0.0 && r1 == 0.0 && r2.abs() < 1e-12 {
            return;
        }
        self.since_trans_m += t.abs();
        self.since_rot_rad += r1.abs() + r2.abs();
        self.heading.on_motion(t, r1.abs() + r2.abs());
        let a = self.cfg.noise;
        let k = self.cfg.noise_inflation.max(0.0);
        let s_r1 = k * (a.alpha1 * r1 * r1 + a.alpha2 * t * t).max(0.0).sqrt();
        let s_t = k
            * (a.alpha3 * t * t + a.alpha4 * (r1 * r1 + r2 * r2))
                .max(0.0)
                .sqrt();
        let s_r2 = k * (a.alpha1 * r2 * r2 + a.alpha2 * t * t).max(0.0).sqrt();
        let (jxy, jyaw) = (self.cfg.jitter_xy_m, self.cfg.jitter_yaw_rad);
        for i in 0..self.particles.len() {
            let r1h = r1 - self.gauss(s_r1);
            let th = t - self.gauss(s_t);
            let r2h = r2 - self.gauss(s_r2);
            let (jx, jy, jt) = (self.gauss(jxy), self.gauss(jxy), self.gauss(jyaw));
            let p = &mut self.particles[i].0;
            let heading = p.yaw_rad + r1h;
            *p = Pose2::new(
                p.x_m + th * heading.cos() + jx,
                p.y_m + th * heading.sin() + jy,
                p.yaw_rad + r1h + r2h + jt,
            );
        }
        if let Some(r) = self.refined {
            self.refined = Some(r.compose(&odom_prev.inverse().compose(&odom_now)));
        }
    }
}
