//! Gauss–Newton on the pose graph: block-sparse normal equations solved by preconditioned
//! conjugate gradients (block-Jacobi), node 0 held fixed (the gauge: the own `odom` frame
//! is the pose of the first key frame). Loop edges pass through a Cauchy kernel by
//! iteratively reweighted least squares; odometry edges are quadratic.

use ipc_types::frames::{normalize_angle, Pose2};
use nalgebra::{Matrix3, Vector3};

use super::{Edge, EdgeKind, GraphConfig};

/// What one [`gauss_newton`] run did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SolveStats {
    pub iterations: usize,
    pub cg_iterations: usize,
    /// Largest node update of the last iteration (m + rad).
    pub last_step: f64,
    /// Robust cost before and after.
    pub cost_before: f64,
    pub cost_after: f64,
}

/// Error of an edge at poses `a` (from) and `b` (to): `t2v(z⁻¹ ∘ a⁻¹ ∘ b)` and its Jacobians
/// with respect to `a` and `b` (in the `(x, y, yaw)` parametrisation).
pub(super) fn edge_error(
    a: &Pose2,
    b: &Pose2,
    z: &Pose2,
) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let (si, ci) = a.yaw_rad.sin_cos();
    let (sz, cz) = z.yaw_rad.sin_cos();
    let dx = b.x_m - a.x_m;
    let dy = b.y_m - a.y_m;
    // Rᵢᵀ (tⱼ − tᵢ)
    let lx = ci * dx + si * dy;
    let ly = -si * dx + ci * dy;
    let ex = cz * (lx - z.x_m) + sz * (ly - z.y_m);
    let ey = -sz * (lx - z.x_m) + cz * (ly - z.y_m);
    let et = normalize_angle(b.yaw_rad - a.yaw_rad - z.yaw_rad);
    // ∂(Rᵢᵀ d)/∂θᵢ = (ly, −lx); Rzᵀ applied.
    let (dlx, dly) = (ly, -lx);
    let rz = |u: f64, v: f64| (cz * u + sz * v, -sz * u + cz * v);
    let (tx, ty) = rz(dlx, dly);
    // ∂e/∂xᵢ = Rzᵀ Rᵢᵀ(−1, 0)ᵀ = Rzᵀ(−cᵢ, sᵢ)ᵀ, ∂e/∂yᵢ = Rzᵀ(−sᵢ, −cᵢ)ᵀ; b's are their negatives.
    let (c0x, c0y) = rz(-ci, si);
    let (c1x, c1y) = rz(-si, -ci);
    let ja = Matrix3::new(c0x, c1x, tx, c0y, c1y, ty, 0.0, 0.0, -1.0);
    let jb = Matrix3::new(-c0x, -c1x, 0.0, -c0y, -c1y, 0.0, 0.0, 0.0, 1.0);
    (Vector3::new(ex, ey, et), ja, jb)
}

/// Robust weight of an edge with squared Mahalanobis error `s`.
pub(super) fn robust_weight(kind: EdgeKind, s: f64, cfg: &GraphConfig) -> f64 {
    match kind {
        EdgeKind::Odometry => 1.0,
        EdgeKind::Loop => {
            let c2 = cfg.cauchy_c * cfg.cauchy_c;
            1.0 / (1.0 + s / c2)
        }
    }
}

/// Robust cost of one edge (`ρ(s)`: Cauchy for loops, `s` for odometry).
pub(super) fn robust_cost(kind: EdgeKind, s: f64, cfg: &GraphConfig) -> f64 {
    match kind {
        EdgeKind::Odometry => s,
        EdgeKind::Loop => {
            let c2 = cfg.cauchy_c * cfg.cauchy_c;
            c2 * (1.0 + s / c2).ln()
        }
    }
}

/// Squared Mahalanobis error of an edge at `poses`.
pub(super) fn chi2(e: &Edge, poses: &[Pose2]) -> f64 {
    let (r, _, _) = edge_error(&poses[e.from], &poses[e.to], &e.z);
    (r.transpose() * e.info * r)[(0, 0)]
}

/// Total robust cost of the active edges.
pub(super) fn total_cost(edges: &[Edge], poses: &[Pose2], cfg: &GraphConfig) -> f64 {
    edges
        .iter()
        .filter(|e| e.active)
        .map(|e| robust_cost(e.kind, chi2(e, poses), cfg))
        .sum()
}

/// The block-sparse normal equations of one iteration (node 0 fixed, so unknown `k` is
/// node `k + 1`).
struct Normal {
    diag: Vec<Matrix3<f64>>,
    /// Off-diagonal blocks `(i, j, H_ij)` with `i < j` (unknown indices).
    off: Vec<(usize, usize, Matrix3<f64>)>,
    b: Vec<Vector3<f64>>,
}

impl Normal {
    fn build(edges: &[Edge], poses: &[Pose2], cfg: &GraphConfig) -> Normal {
        let n = poses.len() - 1;
        let mut nrm = Normal {
            diag: vec![Matrix3::zeros(); n],
            off: Vec::with_capacity(edges.len()),
            b: vec![Vector3::zeros(); n],
        };
        for e in edges.iter().filter(|e| e.active) {
            let (r, ja, jb) = edge_error(&poses[e.from], &poses[e.to], &e.z);
            let s = (r.transpose() * e.info * r)[(0, 0)];
            let w = robust_weight(e.kind, s, cfg);
            let om = e.info * w;
            let (ia, ib) = (e.from.checked_sub(1), e.to.checked_sub(1));
            if let Some(a) = ia {
                nrm.diag[a] += ja.transpose() * om * ja;
                nrm.b[a] -= ja.transpose() * om * r;
            }
            if let Some(b) = ib {
                nrm.diag[b] += jb.transpose() * om * jb;
                nrm.b[b] -= jb.transpose() * om * r;
            }
            if let (Some(a), Some(b)) = (ia, ib) {
                let hab = ja.transpose() * om * jb;
                if a < b {
                    nrm.off.push((a, b, hab));
                } else if b < a {
                    nrm.off.push((b, a, hab.transpose()));
                } else {
                    nrm.diag[a] += hab + hab.transpose();
                }
            }
        }
        // Levenberg-style damping keeps every block invertible (a node only odometry edges
        // reach is still fully determined, but a tiny ridge guards against round-off).
        for d in &mut nrm.diag {
            *d += Matrix3::identity() * cfg.damping;
        }
        nrm
    }

    fn mul(&self, x: &[Vector3<f64>], out: &mut [Vector3<f64>]) {
        for (o, (d, xi)) in out.iter_mut().zip(self.diag.iter().zip(x)) {
            *o = d * xi;
        }
        for &(i, j, h) in &self.off {
            out[i] += h * x[j];
            out[j] += h.transpose() * x[i];
        }
    }
}

fn dot(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    a.iter().zip(b).map(|(u, v)| u.dot(v)).sum()
}

/// Solves `H δ = b` by block-Jacobi preconditioned CG, at most `max_iter` iterations.
fn pcg(nrm: &Normal, max_iter: usize, tol: f64) -> (Vec<Vector3<f64>>, usize) {
    let n = nrm.b.len();
    let pre: Vec<Matrix3<f64>> = nrm
        .diag
        .iter()
        .map(|d| d.try_inverse().unwrap_or_else(Matrix3::identity))
        .collect();
    let mut x = vec![Vector3::zeros(); n];
    let mut r = nrm.b.clone();
    let mut z: Vec<Vector3<f64>> = pre.iter().zip(&r).map(|(p, ri)| p * ri).collect();
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let b_norm = dot(&nrm.b, &nrm.b).sqrt().max(1e-300);
    let mut ap = vec![Vector3::zeros(); n];
    let mut it = 0;
    while it < max_iter {
        if dot(&r, &r).sqrt() <= tol * b_norm {
            break;
        }
        nrm.mul(&p, &mut ap);
        let pap = dot(&p, &ap);
        if pap <= 0.0 || !pap.is_finite() {
            break;
        }
        let alpha = rz / pap;
        for k in 0..n {
            x[k] += alpha * p[k];
            r[k] -= alpha * ap[k];
        }
        for k in 0..n {
            z[k] = pre[k] * r[k];
        }
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz.max(1e-300);
        rz = rz_new;
        for k in 0..n {
            p[k] = z[k] + beta * p[k];
        }
        it += 1;
    }
    (x, it)
}

/// Gauss–Newton (IRLS for the loop edges' Cauchy kernel) on `poses` in place, at most
/// `cfg.max_iterations` iterations of at most `cfg.max_cg_iterations` CG steps each. A step
/// that raises the robust cost is halved (up to four times) before it is taken.
pub(super) fn gauss_newton(poses: &mut [Pose2], edges: &[Edge], cfg: &GraphConfig) -> SolveStats {
    let mut st = SolveStats {
        cost_before: total_cost(edges, poses, cfg),
        ..SolveStats::default()
    };
    st.cost_after = st.cost_before;
    if poses.len() < 2 {
        return st;
    }
    for _ in 0..cfg.max_iterations {
        let nrm = Normal::build(edges, poses, cfg);
        let (dx, cg) = pcg(&nrm, cfg.max_cg_iterations, 1e-9);
        st.cg_iterations += cg;
        st.iterations += 1;
        let mut scale = 1.0;
        let mut accepted = false;
        let old: Vec<Pose2> = poses.to_vec();
        for _ in 0..5 {
            for (k, d) in dx.iter().enumerate() {
                let o = old[k + 1];
                poses[k + 1] = Pose2::new(
                    o.x_m + scale * d[0],
                    o.y_m + scale * d[1],
                    normalize_angle(o.yaw_rad + scale * d[2]),
                );
            }
            let c = total_cost(edges, poses, cfg);
            if c <= st.cost_after + 1e-12 {
                st.cost_after = c;
                accepted = true;
                break;
            }
            scale *= 0.5;
        }
        if !accepted {
            poses.copy_from_slice(&old);
            break;
        }
        st.last_step = dx
            .iter()
            .map(|d| scale * (d[0].hypot(d[1]) + d[2].abs()))
            .fold(0.0, f64::max);
        if st.last_step < cfg.converged_step {
            break;
        }
    }
    st
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The analytic Jacobians agree with finite differences.
    #[test]
    fn jacobians_match_finite_differences() {
        let a = Pose2::new(0.3, -0.2, 0.7);
        let b = Pose2::new(1.4, 0.9, -2.5);
        let z = Pose2::new(0.9, 0.4, 2.9);
        let (_, ja, jb) = edge_error(&a, &b, &z);
        let h = 1e-6;
        for k in 0..3 {
            let bump = |p: Pose2, s: f64| {
                let mut v = [p.x_m, p.y_m, p.yaw_rad];
                v[k] += s;
                Pose2::new(v[0], v[1], v[2])
            };
            let (ep, _, _) = edge_error(&bump(a, h), &b, &z);
            let (em, _, _) = edge_error(&bump(a, -h), &b, &z);
            let num = (ep - em) / (2.0 * h);
            assert!(
                (num - ja.column(k)).norm() < 1e-6,
                "A col {k}: {num} vs {}",
                ja.column(k)
            );
            let (ep, _, _) = edge_error(&a, &bump(b, h), &z);
            let (em, _, _) = edge_error(&a, &bump(b, -h), &z);
            let num = (ep - em) / (2.0 * h);
            assert!(
                (num - jb.column(k)).norm() < 1e-6,
                "B col {k}: {num} vs {}",
                jb.column(k)
            );
        }
    }
}
