//! Posterior statistics of the particles: weighted mean, estimate, covariance and the Eq. 14
//! entropy with its confidence.

use ipc_types::frames::{normalize_angle, Pose2};
use nalgebra::{Matrix3, Vector3};

use super::ParticleFilter;

impl ParticleFilter {
    /// Weighted mean of the particles (circular mean for yaw).
    pub fn mean(&self) -> Pose2 {
        let (mut x, mut y, mut s, mut c) = (0.0, 0.0, 0.0, 0.0);
        for (p, w) in &self.particles {
            x += w * p.x_m;
            y += w * p.y_m;
            s += w * p.yaw_rad.sin();
            c += w * p.yaw_rad.cos();
        }
        let yaw = if s == 0.0 && c == 0.0 {
            self.particles[0].0.yaw_rad
        } else {
            s.atan2(c)
        };
        Pose2::new(x, y, yaw)
    }

    /// The pose estimate: the refined mode of the last correction carried along by the
    /// odometry, or the weighted mean when there is none.
    pub fn estimate(&self) -> Pose2 {
        self.refined.unwrap_or_else(|| self.mean())
    }

    /// Weighted covariance of `(x, y, yaw)` about the weighted mean (yaw differences
    /// wrapped).
    pub fn covariance(&self) -> Matrix3<f64> {
        let m = self.mean();
        let mut cov = Matrix3::zeros();
        for (p, w) in &self.particles {
            let d = Vector3::new(
                p.x_m - m.x_m,
                p.y_m - m.y_m,
                normalize_angle(p.yaw_rad - m.yaw_rad),
            );
            cov += *w * d * d.transpose();
        }
        cov
    }

    /// Position standard deviation `sqrt(σxx + σyy)`.
    pub fn pose_sigma_m(&self) -> f64 {
        let c = self.covariance();
        (c[(0, 0)] + c[(1, 1)]).max(0.0).sqrt()
    }

    /// Paper Eq. 14 "in a discretized way": `H = −Σ_b ω_b ln ω_b`, with `ω_b` the normalised
    /// weight mass of the particles in pose bin `b` (bins of `entropy_bin_xy_m` ×
    /// `entropy_bin_xy_m` × `entropy_bin_yaw_rad`, anchored at the frame origin). 0 when every
    /// particle shares a bin, `ln N` for N equally weighted particles in distinct bins.
    pub fn entropy(&self) -> f64 {
        let bxy = self.cfg.entropy_bin_xy_m.max(1e-6);
        let byaw = self.cfg.entropy_bin_yaw_rad.max(1e-6);
        let mut bins: Vec<((i64, i64, i64), f64)> = self
            .particles
            .iter()
            .map(|(p, w)| {
                let key = (
                    (p.x_m / bxy).floor() as i64,
                    (p.y_m / bxy).floor() as i64,
                    (normalize_angle(p.yaw_rad) / byaw).floor() as i64,
                );
                (key, *w)
            })
            .collect();
        bins.sort_unstable_by_key(|b| b.0);
        let total: f64 = bins.iter().map(|b| b.1).sum();
        if total.is_nan() || total <= 0.0 {
            return 0.0;
        }
        let mut h = 0.0;
        let mut i = 0;
        while i < bins.len() {
            let mut mass = 0.0;
            let key = bins[i].0;
            while i < bins.len() && bins[i].0 == key {
                mass += bins[i].1;
                i += 1;
            }
            let p = mass / total;
            if p > 0.0 {
                h -= p * p.ln();
            }
        }
        h.max(0.0)
    }

    /// Pose confidence `exp(−H)` ∈ (0, 1] (1 when every particle shares a bin).
    pub fn confidence(&self) -> f64 {
        (-self.entropy()).exp()
    }
}
