//! The GP of one block: the exact kernel (Matérn-3/2 × Wendland taper), its table, and exact
//! regression with prediction of mean and variance.

use nalgebra::DMatrix;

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
#[derive(Debug, Clone)]
pub struct LocalGp {
    points: Vec<TrainPoint>,
    l: DMatrix<f64>,
    w: Vec<f64>,
    signal_var: f64,
}

impl LocalGp {
    /// Fits the GP; `None` for an empty set or a (numerically) non-PD matrix.
    pub fn fit(kernel: &KernelTable, cfg: &GpConfig, points: &[TrainPoint]) -> Option<LocalGp> {
        let n = points.len();
        if n == 0 {
            return None;
        }
        let mut k = DMatrix::<f64>::zeros(n, n);
        for j in 0..n {
            let pj = points[j];
            k[(j, j)] = kernel.eval_d2(0.0) + cfg.noise_var;
            for i in j + 1..n {
                let pi = points[i];
                let d2 = (pi.x - pj.x).powi(2) + (pi.y - pj.y).powi(2);
                // Cholesky::new reads the lower triangle only.
                k[(i, j)] = kernel.eval_d2(d2);
            }
        }
        let chol = nalgebra::Cholesky::new(k)?;
        let l = chol.unpack_dirty();
        let mut y = DMatrix::<f64>::from_iterator(n, 1, points.iter().map(|p| p.target));
        if !l.solve_lower_triangular_mut(&mut y) {
            return None;
        }
        Some(LocalGp {
            points: points.to_vec(),
            l,
            w: y.as_slice().to_vec(),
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
        if cols.is_empty() {
            return out;
        }
        let mut ks = DMatrix::<f64>::from_vec(n, cols.len(), data);
        if !self.l.solve_lower_triangular_mut(&mut ks) {
            return out;
        }
        let kss = kernel.eval_d2(0.0);
        for (c, &qi) in cols.iter().enumerate() {
            let v = ks.column(c);
            let mut mu = 0.0;
            let mut vv = 0.0;
            for (a, b) in v.iter().zip(&self.w) {
                mu += a * b;
                vv += a * a;
            }
            out[qi] = (mu, (kss - vv).clamp(0.0, self.signal_var));
        }
        out
    }
}
