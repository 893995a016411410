//! The GP of one block: the exact kernel (Matérn-3/2 × Wendland taper), its table, and exact
//! regression with prediction of mean and variance.

use super::GpConfig;

/// The exact kernel: Matérn-3/2 × Wendland taper, `k(d)` for distance `d` (m).
pub fn kernel(cfg: &GpConfig, d: f64) -> f64 {
    if d.is_nan() || d >= cfg.cutoff_m {
        return 0.0;
    }
    let r = 3f64.sqrt() * d.max(0.0) / cfg.length_scale_m;
    let t = d.max(0.0) / cfg.cutoff_m;
    cfg.signal_var * (1.0 + r) * (-r).exp() * (1.0 - t).powi(4) * (4.0 * t + 1.0)
}

/// The kernel tabulated over distance (linear interpolation; the error is below 1e-6 of
/// σ²_f), so the per-scan cost is a square root and a multiply-add rather than exponentials.
#[derive(Debug, Clone)]
pub struct KernelTable {
    r2: f64,
    inv_step: f64,
    table: Vec<f64>,
}

const KERNEL_TABLE_N: usize = 4096;

impl KernelTable {
    pub fn new(cfg: &GpConfig) -> Self {
        let r = cfg.cutoff_m;
        let step = r / KERNEL_TABLE_N as f64;
        let table = (0..=KERNEL_TABLE_N + 1)
            .map(|i| kernel(cfg, i as f64 * step))
            .collect();
        Self {
            r2: r * r,
            inv_step: 1.0 / step,
            table,
        }
    }

    /// `k(√d2)`.
    #[inline]
    pub fn eval_d2(&self, d2: f64) -> f64 {
        if d2.is_nan() || d2 >= self.r2 {
            return 0.0;
        }
        let s = d2.max(0.0).sqrt() * self.inv_step;
        let i = (s as usize).min(KERNEL_TABLE_N);
        let f = s - i as f64;
        let a = self.table[i];
        a + (self.table[i + 1] - a) * f
    }

    /// Squared cut-off distance.
    pub fn cutoff2(&self) -> f64 {
        self.r2
    }
}

/// A GP training point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainPoint {
    pub x: f64,
    pub y: f64,
    /// +1 occupied, −1 free.
    pub target: f64,
}

/// Exact GP regression on a small training set (one block's): the Cholesky factor of
/// `K + σ²_n I` and `w = L⁻¹ y`. Predictions use `v = L⁻¹ k*`: `μ = vᵀw`, `σ² = k** − vᵀv`.
///
/// The factor and the triangular solves are written out on flat buffers (issue 15: the
/// generic `nalgebra` versions were ≈ 10 % of an agent's CPU) in exactly `nalgebra`'s
/// operation order — column-oriented Cholesky, forward substitution by `axpy` — so the
/// results are the same to the last bit (`the_flat_factor_matches_nalgebra_bit_for_bit`).
#[derive(Debug, Clone)]
pub struct LocalGp {
    points: Vec<TrainPoint>,
    /// Lower factor `L`, column-major `n × n` (the strict upper triangle is not read).
    l: Vec<f64>,
    w: Vec<f64>,
    signal_var: f64,
}

/// Cholesky factor in place of the lower triangle of the column-major `n × n` matrix `a`,
/// in `nalgebra::Cholesky::new`'s order; false when a pivot is zero, negative or NaN.
fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let (done, rest) = a.split_at_mut(j * n);
        let col_j = &mut rest[..n];
        for k in 0..j {
            let col_k = &done[k * n..(k + 1) * n];
            let factor = -col_k[j];
            for (y, x) in col_j[j..].iter_mut().zip(&col_k[j..]) {
                *y += factor * *x;
            }
        }
        let diag = col_j[j];
        // `try_sqrt` of a real: defined for ≥ 0 (NaN fails), and nalgebra refuses 0 first.
        if diag.is_nan() || diag <= 0.0 {
            return false;
        }
        let denom = diag.sqrt();
        col_j[j] = denom;
        for v in &mut col_j[j + 1..] {
            *v /= denom;
        }
    }
    true
}

/// Solves `L X = B` in place for the `m` right-hand sides of `b`, stored row-major
/// (`b[r * m + c]`), each column in `nalgebra`'s forward-substitution order (the columns are
/// independent, so interleaving them changes no bit); false on a zero pivot.
fn solve_lower_in_place(
    l: &[f64],
    n: usize,
    b: &mut [f64],
    m: usize,
    coeff: &mut Vec<f64>,
) -> bool {
    coeff.clear();
    coeff.resize(m, 0.0);
    for i in 0..n {
        let diag = l[i * n + i];
        if diag == 0.0 {
            return false;
        }
        let (head, tail) = b.split_at_mut((i + 1) * m);
        for (c, v) in coeff.iter_mut().zip(&mut head[i * m..]) {
            *c = *v / diag;
            *v = *c;
        }
        for (r, row) in tail.chunks_exact_mut(m).enumerate() {
            let lr = l[i * n + i + 1 + r];
            for (y, c) in row.iter_mut().zip(coeff.iter()) {
                *y += -*c * lr;
            }
        }
    }
    true
}

impl LocalGp {
    /// Fits the GP; `None` for an empty set or a (numerically) non-PD matrix.
    pub fn fit(kernel: &KernelTable, cfg: &GpConfig, points: &[TrainPoint]) -> Option<LocalGp> {
        let n = points.len();
        if n == 0 {
            return None;
        }
        let mut l = vec![0.0; n * n];
        for j in 0..n {
            let pj = points[j];
            l[j * n + j] = kernel.eval_d2(0.0) + cfg.noise_var;
            for i in j + 1..n {
                let pi = points[i];
                let d2 = (pi.x - pj.x).powi(2) + (pi.y - pj.y).powi(2);
                // The factorisation reads the lower triangle only.
                l[j * n + i] = kernel.eval_d2(d2);
            }
        }
        if !cholesky_in_place(&mut l, n) {
            return None;
        }
        let mut w: Vec<f64> = points.iter().map(|p| p.target).collect();
        if !solve_lower_in_place(&l, n, &mut w, 1, &mut Vec::with_capacity(1)) {
            return None;
        }
        Some(LocalGp {
            points: points.to_vec(),
            l,
            w,
            signal_var: cfg.signal_var,
        })
    }

    /// Training points.
    pub fn points(&self) -> &[TrainPoint] {
        &self.points
    }

    /// Predicts `(μ, σ²)` at each query. Queries beyond the cut-off of every training point
    /// get the prior `(0, σ²_f)` without any solve.
    pub fn predict(&self, kernel: &KernelTable, queries: &[(f64, f64)]) -> Vec<(f64, f64)> {
        let n = self.points.len();
        let mut out = vec![(0.0, self.signal_var); queries.len()];
        let mut cols: Vec<usize> = Vec::with_capacity(queries.len());
        // `k*` of the queries within reach of some point, one query after the other.
        let mut data: Vec<f64> = Vec::with_capacity(queries.len() * n);
        for (qi, &(x, y)) in queries.iter().enumerate() {
            let start = data.len();
            let mut any = false;
            for p in &self.points {
                let v = kernel.eval_d2((p.x - x).powi(2) + (p.y - y).powi(2));
                any |= v != 0.0;
                data.push(v);
            }
            if any {
                cols.push(qi);
            } else {
                data.truncate(start);
            }
        }
        let m = cols.len();
        if m == 0 {
            return out;
        }
        // One row per training point, one column per query (the solve runs along rows).
        let mut b = vec![0.0; n * m];
        for (c, col) in data.chunks_exact(n).enumerate() {
            for (r, v) in col.iter().enumerate() {
                b[r * m + c] = *v;
            }
        }
        if !solve_lower_in_place(&self.l, n, &mut b, m, &mut Vec::with_capacity(m)) {
            return out;
        }
        let kss = kernel.eval_d2(0.0);
        for (c, &qi) in cols.iter().enumerate() {
            let mut mu = 0.0;
            let mut vv = 0.0;
            for (r, w) in self.w.iter().enumerate() {
                let a = b[r * m + c];
                mu += a * w;
                vv += a * a;
            }
            out[qi] = (mu, (kss - vv).clamp(0.0, self.signal_var));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// A block's worth of points on a jittered grid with mixed targets.
    fn points(n: usize, seed: u64) -> Vec<TrainPoint> {
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n)
            .map(|i| TrainPoint {
                x: (i % 6) as f64 * 0.1 + 0.05 * next(),
                y: (i / 6) as f64 * 0.1 + 0.05 * next(),
                target: if next() < 0.3 { 1.0 } else { -1.0 },
            })
            .collect()
    }

    #[test]
    fn the_flat_factor_matches_nalgebra_bit_for_bit() {
        let cfg = GpConfig::default();
        let kt = KernelTable::new(&cfg);
        for (n, seed) in [(1, 1), (7, 2), (20, 3), (32, 4)] {
            let pts = points(n, seed);
            let gp = LocalGp::fit(&kt, &cfg, &pts).expect("PD");
            // The same with nalgebra, as the map did before.
            let mut k = DMatrix::<f64>::zeros(n, n);
            for j in 0..n {
                k[(j, j)] = kt.eval_d2(0.0) + cfg.noise_var;
                for i in j + 1..n {
                    let d2 = (pts[i].x - pts[j].x).powi(2) + (pts[i].y - pts[j].y).powi(2);
                    k[(i, j)] = kt.eval_d2(d2);
                }
            }
            let l = nalgebra::Cholesky::new(k).expect("PD").unpack_dirty();
            for j in 0..n {
                for i in j..n {
                    assert_eq!(gp.l[j * n + i].to_bits(), l[(i, j)].to_bits(), "L({i},{j})");
                }
            }
            let mut y = DMatrix::<f64>::from_iterator(n, 1, pts.iter().map(|p| p.target));
            assert!(l.solve_lower_triangular_mut(&mut y));
            for (a, b) in gp.w.iter().zip(y.iter()) {
                assert_eq!(a.to_bits(), b.to_bits());
            }
            let queries: Vec<(f64, f64)> = (0..16)
                .map(|q| {
                    (
                        (q % 4) as f64 * 0.13,
                        (q / 4) as f64 * 0.17 + 2.0 * (q == 15) as u8 as f64,
                    )
                })
                .collect();
            let pred = gp.predict(&kt, &queries);
            for (q, &(x, yq)) in queries.iter().enumerate() {
                let kcol: Vec<f64> = pts
                    .iter()
                    .map(|p| kt.eval_d2((p.x - x).powi(2) + (p.y - yq).powi(2)))
                    .collect();
                if kcol.iter().all(|v| *v == 0.0) {
                    assert_eq!(pred[q], (0.0, cfg.signal_var), "out of reach: the prior");
                    continue;
                }
                let mut v = DMatrix::<f64>::from_vec(n, 1, kcol);
                assert!(l.solve_lower_triangular_mut(&mut v));
                let (mut mu, mut vv) = (0.0, 0.0);
                for (a, b) in v.iter().zip(&gp.w) {
                    mu += a * b;
                    vv += a * a;
                }
                let var = (kt.eval_d2(0.0) - vv).clamp(0.0, cfg.signal_var);
                assert_eq!(pred[q].0.to_bits(), mu.to_bits(), "μ at query {q}");
                assert_eq!(pred[q].1.to_bits(), var.to_bits(), "σ² at query {q}");
            }
        }
    }

    #[test]
    fn a_matrix_that_is_not_positive_definite_is_refused() {
        // [[1, 2], [2, 1]] has a negative eigenvalue: the second pivot is 1 − 4 < 0.
        let mut a = vec![1.0, 2.0, 0.0, 1.0];
        assert!(!cholesky_in_place(&mut a, 2));
        let mut z = vec![0.0];
        assert!(!cholesky_in_place(&mut z, 1));
        let mut nan = vec![f64::NAN];
        assert!(!cholesky_in_place(&mut nan, 1));
    }
}
