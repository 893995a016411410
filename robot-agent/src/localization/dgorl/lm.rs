//! The solver: residuals of a fixed wall assignment and robust (Cauchy IRLS)
//! Levenberg–Marquardt on `x = (tx, ty, yaw)`.

use std::f64::consts::LN_10;

use ipc_types::frames::{normalize_angle, Pose2};
use nalgebra::{Matrix3, Vector3};

use super::edges::Obs;
use super::model::{RadioModel, MIN_RANGE_SQ};

/// LM stops when a step moves the translation less than this …
const STEP_TOL_M: f64 = 1e-7;
/// … and the yaw less than this.
const STEP_TOL_RAD: f64 = 1e-8;
/// Relative cost decrease below which an accepted step counts as converged.
const REL_COST_TOL: f64 = 1e-12;
/// Damping beyond which no descent is possible any more (a minimum to numerical precision).
const MAX_LAMBDA: f64 = 1e10;

/// Residuals of a fixed wall assignment: `r = bias + ks·½·ln(max(d², 0.01))`.
pub(super) struct Residuals<'a> {
    obs: &'a [Obs],
    /// `(s − P0 + W·walls)/σ` per edge.
    bias: Vec<f64>,
    /// `10·n/(σ·ln 10)`.
    ks: f64,
    /// Cauchy scale² (σ units).
    c2: f64,
}

#[derive(Clone, Copy, Debug)]
pub(super) struct Eval {
    pub(super) cost: f64,
    pub(super) h: Matrix3<f64>,
    pub(super) g: Vector3<f64>,
    /// `Σ w r²`.
    pub(super) wr2: f64,
}

#[derive(Clone, Copy, Debug)]
pub(super) struct LmOut {
    pub(super) x: Vector3<f64>,
    pub(super) eval: Eval,
}

impl<'a> Residuals<'a> {
    pub(super) fn new(obs: &'a [Obs], walls: &[f64], model: &RadioModel, scale_sigma: f64) -> Self {
        let sigma = if model.sigma_db.is_finite() && model.sigma_db > 1e-6 {
            model.sigma_db
        } else {
            1e-6
        };
        let inv = 1.0 / sigma;
        let bias = obs
            .iter()
            .zip(walls)
            .map(|(o, w)| (o.rssi - model.p0_dbm + model.wall_loss_db * w) * inv)
            .collect();
        let c = if scale_sigma.is_finite() && scale_sigma > 0.0 {
            scale_sigma
        } else {
            2.0
        };
        Self {
            obs,
            bias,
            ks: 10.0 * model.path_loss_exponent / LN_10 * inv,
            c2: c * c,
        }
    }

    /// Robust cost, IRLS normal equations and `Σ w r²` at `x = (tx, ty, yaw)`.
    pub(super) fn eval(&self, x: &Vector3<f64>) -> Eval {
        let (s, c) = x[2].sin_cos();
        let (mut cost, mut wr2) = (0.0, 0.0);
        let (mut hxx, mut hxy, mut hxt, mut hyy, mut hyt, mut htt) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let (mut gx, mut gy, mut gt) = (0.0, 0.0, 0.0);
        for (o, &b) in self.obs.iter().zip(&self.bias) {
            let rpx = c * o.px - s * o.py;
            let rpy = s * o.px + c * o.py;
            let dx = o.ox - (x[0] + rpx);
            let dy = o.oy - (x[1] + rpy);
            let d2 = dx * dx + dy * dy;
            let r = b + self.ks * 0.5 * d2.max(MIN_RANGE_SQ).ln();
            let u = r * r / self.c2;
            // ln(1 + u), not `ln_1p`: u ≥ 0, so the sum loses nothing that matters, and
            // glibc's `log` is several times faster than its `log1p` (which was 17 % of an
            // agent's CPU in a 16-robot team, issue 15).
            cost += self.c2 * (1.0 + u).ln();
            let w = 1.0 / (1.0 + u);
            wr2 += w * r * r;
            if d2 > MIN_RANGE_SQ {
                // r = b + ks·½·ln d²; ∂d²/∂t = −2·diff, ∂d²/∂yaw = −2·diff·(R'p), R'p = (−rpy, rpx).
                let f = -self.ks / d2;
                let jx = f * dx;
                let jy = f * dy;
                let jt = f * (-dx * rpy + dy * rpx);
                hxx += w * jx * jx;
                hxy += w * jx * jy;
                hxt += w * jx * jt;
                hyy += w * jy * jy;
                hyt += w * jy * jt;
                htt += w * jt * jt;
                gx += w * jx * r;
                gy += w * jy * r;
                gt += w * jt * r;
            }
        }
        Eval {
            cost,
            h: Matrix3::new(hxx, hxy, hxt, hxy, hyy, hyt, hxt, hyt, htt),
            g: Vector3::new(gx, gy, gt),
            wr2,
        }
    }

    /// Robust Levenberg–Marquardt from `x0`; at most `max_iters` candidate steps.
    pub(super) fn lm(&self, x0: Vector3<f64>, max_iters: usize) -> LmOut {
        self.lm_until(x0, max_iters, &|_| false).0
    }

    /// [`Self::lm`] that gives up (returning true) as soon as an accepted step satisfies `stop`.
    pub(super) fn lm_until(
        &self,
        x0: Vector3<f64>,
        max_iters: usize,
        stop: &dyn Fn(&Vector3<f64>) -> bool,
    ) -> (LmOut, bool) {
        let mut x = x0;
        x[2] = normalize_angle(x[2]);
        let mut cur = self.eval(&x);
        let mut lambda = 1e-3;
        for _ in 0..max_iters {
            if !cur.cost.is_finite() || cur.cost <= 1e-30 {
                break;
            }
            let mut a = cur.h;
            for i in 0..3 {
                a[(i, i)] += lambda * (cur.h[(i, i)] + 1e-9);
            }
            let Some(ch) = a.cholesky() else {
                lambda *= 10.0;
                if lambda > MAX_LAMBDA {
                    break;
                }
                continue;
            };
            let delta = ch.solve(&(-cur.g));
            let mut xn = x + delta;
            xn[2] = normalize_angle(xn[2]);
            let cand = self.eval(&xn);
            if cand.cost.is_finite() && cand.cost < cur.cost {
                let small = delta[0].hypot(delta[1]) < STEP_TOL_M && delta[2].abs() < STEP_TOL_RAD;
                let flat = cur.cost - cand.cost <= REL_COST_TOL * cur.cost;
                x = xn;
                cur = cand;
                lambda = (lambda * 0.1).max(1e-12);
                if small || flat {
                    break;
                }
                if stop(&x) {
                    return (LmOut { x, eval: cur }, true);
                }
            } else {
                lambda *= 10.0;
                if lambda > MAX_LAMBDA {
                    break;
                }
            }
        }
        (LmOut { x, eval: cur }, false)
    }
}

pub(super) fn to_vec(p: &Pose2) -> Vector3<f64> {
    Vector3::new(p.x_m, p.y_m, p.yaw_rad)
}

pub(super) fn to_pose(x: &Vector3<f64>) -> Pose2 {
    Pose2::new(x[0], x[1], x[2])
}

/// Where `x` places the odom_j point `p` in odom_i.
pub(super) fn place(x: &Vector3<f64>, p: (f64, f64)) -> (f64, f64) {
    let (s, c) = x[2].sin_cos();
    (x[0] + c * p.0 - s * p.1, x[1] + s * p.0 + c * p.1)
}
