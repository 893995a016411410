//! The robot's own Gaussian-process exploration map (`--mapping gp`; DESIGN §6.1, paper
//! §V-A, Eq. 8).
//!
//! **Model.** Occupancy is regressed by a zero-mean GP on lidar data: every beam's hit point
//! is a training target +1 (occupied) and points sampled along the beam before it are −1
//! (free). The kernel is Matérn-3/2 with signal variance σ²_f (= the prior variance
//! σ²_prior) multiplied by a Wendland φ₃,₁ taper `(1 − d/R)⁴₊ (4d/R + 1)`, which gives it a
//! compact cut-off at `R` while keeping it positive definite (a product of PD kernels). The
//! GP is regressed on cells of [`GP_CELL_M`] = 0.1 m; the i8 view consumed by frontiers,
//! costmap and planner is at the map's 0.05 m by nearest upsampling (each GP cell → 2 × 2 map
//! cells) through [`ipc_types::tiles::gp_view`].
//!
//! **Tile-local, incremental, bounded.** The grid is cut into blocks of
//! [`GpConfig::block_cells`]² GP cells (a tile is 16 × 16 GP cells, so blocks never straddle
//! tiles). One scan:
//! 1. makes training candidates: every beam's hit (+1), and free samples (−1) every
//!    `free_step_m` along every `free_beam_stride`-th beam, stopping `free_margin_m` short of
//!    the hit (a no-return beam is free up to `range_max`);
//! 2. thins them on two grids — one hit per GP cell, one free sample per `free_bin_m` bin, in
//!    both cases the candidate nearest the bin centre; free samples in a GP cell holding a hit
//!    are dropped (hits win, like the log-odds map);
//! 3. gives each touched block the thinned points inside the block grown by `border_m`, at
//!    most `max_train` (hits first, at least a third free when available, evenly decimated);
//! 4. per block: exact GP regression (Cholesky of `K + σ²_n I`, nalgebra), prediction of the
//!    mean μ and latent variance σ² at the block's GP cells within the kernel's reach of a
//!    training point (one triangular solve of `[y | K*]`);
//! 5. fuses each prediction into the cell by the Bayesian committee machine (precisions add,
//!    minus the prior's): `p ← p + (σ²_prior/σ² − 1)`, `η ← η + μ·σ²_prior/σ²` in units of
//!    the prior precision, so the cell's mean is `η/p` and its variance ratio
//!    `σ²/σ²_prior = 1/p`. `p` is capped at `max_precision_ratio` (η scaled with it), which
//!    keeps the map able to change its mind, like the log-odds clamp.
//!
//! The cost of a scan is bounded by the number of blocks within lidar range times
//! O(`max_train`³) and never depends on the map size or on the run's length. Everything is
//! processed in a fixed order (beam order, then block order): deterministic.
//!
//! **Belief** `b = 1 − σ²/σ²_prior`; a cell is explored when `b ≥ θ` (Eq. 8). The i8 view:
//! 0 (unknown) when `b < θ`, else `round(μ · 50)` (never 0): occupied for μ ≳ 0.19, free
//! for μ < 0, "uncertain" in between.
//!
//! Storage is dense over a square of `extent_m` centred on the odom origin, the same geometry
//! as [`super::LogOddsMap`]; tiles use [`TileEncoding::GpMeanVarU8`].

use ipc_types::frames::Pose2;
use ipc_types::scan::{BeamKind, Scan};
use ipc_types::tiles::{
    gp_dequantize_mean, gp_dequantize_var_ratio, gp_quantize_mean, gp_quantize_var_ratio, gp_view,
    Tile, TileEncoding, CELL_M, GP_CELL_FACTOR, GP_CELL_M, GP_THETA, GP_TILE_AREA, GP_TILE_CELLS,
    TILE_CELLS,
};
use nalgebra::DMatrix;

use super::logodds::{ScanStats, DEFAULT_EXTENT_M};
use super::CellRect;

/// GP map parameters.
///
/// How the defaults were chosen: the regression targets are ±1, so σ²_f = 1. The length
/// scale equals the spacing of the thinned free samples (0.2 m) so one scan's samples cover
/// the swept area without holes, while walls (hits thinned to one per 0.1 m GP cell) stay
/// about one GP cell thick in the view; at the cut-off 3ℓ the Matérn has decayed to 3 % of
/// σ²_f. σ²_n = 0.1 treats the binary labels as noisy (a wall sample and a free sample
/// 0.1 m apart must not force a kink) and keeps `K` well conditioned. With these, a cell
/// swept by one scan ends up below half the prior variance (explored at θ = 0.5) while
/// cells well away from every sample do not (see the unit tests). Block size, border and
/// `max_train` were set against the `gp_update_1500_beams` bench (≈ 0.8 ms per scan with
/// these values, far inside the 5 ms budget) and the Brain exploration tests (two-room
/// worlds and a bookstore-sized one finish with ≥ 99 % coverage, no contact).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpConfig {
    /// Matérn-3/2 length scale ℓ (m). Default 0.2.
    pub length_scale_m: f64,
    /// Compact cut-off `R` of the Wendland taper (m). Default 0.6 (3ℓ).
    pub cutoff_m: f64,
    /// Signal (= prior) variance σ²_f. Default 1.
    pub signal_var: f64,
    /// Observation noise variance σ²_n. Default 0.1.
    pub noise_var: f64,
    /// Exploration threshold θ of Eq. 8. Default [`GP_THETA`] (0.5).
    pub theta: f32,
    /// GP cells per block side (divides 16). Default 4 (0.4 m).
    pub block_cells: usize,
    /// Training points come from the block grown by this much (m). Default 0.2.
    pub border_m: f64,
    /// Training points per block at most. Default 32.
    pub max_train: usize,
    /// Free-sample thinning bin (m). Default 0.2.
    pub free_bin_m: f64,
    /// Free samples are taken along every this-many-th beam. Default 4.
    pub free_beam_stride: usize,
    /// Spacing of free samples along a beam (m). Default 0.1.
    pub free_step_m: f64,
    /// Free samples stop this short of a hit (m). Default 0.1.
    pub free_margin_m: f64,
    /// Cap of a cell's precision in units of the prior precision (variance ratio ≥ 1/cap).
    /// Default 50.
    pub max_precision_ratio: f32,
    /// Beams are used up to this range at most (m); bounds the per-scan scratch. Default 10.
    pub max_range_m: f64,
}

impl Default for GpConfig {
    fn default() -> Self {
        Self {
            length_scale_m: 0.2,
            cutoff_m: 0.6,
            signal_var: 1.0,
            noise_var: 0.1,
            theta: GP_THETA,
            block_cells: 4,
            border_m: 0.2,
            max_train: 32,
            free_bin_m: 0.2,
            free_beam_stride: 4,
            free_step_m: 0.1,
            free_margin_m: 0.1,
            max_precision_ratio: 50.0,
            max_range_m: 10.0,
        }
    }
}

impl GpConfig {
    /// The configuration with out-of-range values replaced by defaults.
    pub fn sanitized(mut self) -> Self {
        let d = Self::default();
        let pos = |v: f64, dv: f64| if v.is_finite() && v > 0.0 { v } else { dv };
        self.length_scale_m = pos(self.length_scale_m, d.length_scale_m);
        self.cutoff_m = pos(self.cutoff_m, d.cutoff_m);
        self.signal_var = pos(self.signal_var, d.signal_var);
        self.noise_var = pos(self.noise_var, d.noise_var);
        self.border_m = pos(self.border_m, d.border_m).min(GP_TILE_CELLS as f64 * GP_CELL_M);
        self.free_bin_m = pos(self.free_bin_m, d.free_bin_m).max(GP_CELL_M);
        self.free_step_m = pos(self.free_step_m, d.free_step_m).max(0.01);
        self.max_range_m = pos(self.max_range_m, d.max_range_m).min(50.0);
        if !(self.free_margin_m.is_finite() && self.free_margin_m >= 0.0) {
            self.free_margin_m = d.free_margin_m;
        }
        if !(self.theta.is_finite() && self.theta > 0.0 && self.theta < 1.0) {
            self.theta = d.theta;
        }
        if !(self.max_precision_ratio.is_finite() && self.max_precision_ratio > 1.0) {
            self.max_precision_ratio = d.max_precision_ratio;
        }
        if self.block_cells == 0 || !GP_TILE_CELLS.is_multiple_of(self.block_cells) {
            self.block_cells = d.block_cells;
        }
        self.max_train = self.max_train.clamp(1, 256);
        self.free_beam_stride = self.free_beam_stride.max(1);
        self
    }
}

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

/// Per-scan scratch (reused, so a scan allocates only the per-block matrices).
#[derive(Debug, Clone, Default)]
struct Scratch {
    /// Hit bins (one per GP cell) over the window around the robot: (d² to centre, x, y).
    hit_bins: Vec<(f32, f32, f32)>,
    free_bins: Vec<(f32, f32, f32)>,
    touched_hits: Vec<u32>,
    touched_free: Vec<u32>,
    /// (block slot, point) pairs and the counting-sort output.
    pairs: Vec<(u32, TrainPoint)>,
    counts: Vec<u32>,
    sorted: Vec<TrainPoint>,
}

/// The own GP exploration map. See the module docs.
#[derive(Debug, Clone)]
pub struct GpMap {
    cfg: GpConfig,
    kernel: KernelTable,
    extent_m: f64,
    /// Map cells per side (a multiple of `2 * TILE_CELLS`).
    side: usize,
    /// Global map-cell index of the first cell on both axes (`-side / 2`).
    min_g: i64,
    /// GP cells per side and the global GP-cell index of the first one.
    gside: usize,
    min_gg: i64,
    tiles_side: usize,
    min_t: i32,
    /// Per GP cell: precision in units of the prior precision (1 = prior) and η = p·μ.
    prec: Vec<f32>,
    eta: Vec<f32>,
    /// i8 view per map cell.
    view: Vec<i8>,
    dirty_share: Vec<bool>,
    dirty_fuse: Vec<bool>,
    observed: usize,
    bbox: Option<CellRect>,
    stats: ScanStats,
    scratch: Scratch,
}

impl Default for GpMap {
    fn default() -> Self {
        Self::new(DEFAULT_EXTENT_M, GpConfig::default())
    }
}

impl GpMap {
    /// A map covering at least `extent_m` × `extent_m` around the odom origin (same rounding
    /// and caps as [`super::LogOddsMap::new`]). `cfg` is sanitised.
    pub fn new(extent_m: f64, cfg: GpConfig) -> Self {
        let cfg = cfg.sanitized();
        let extent_m = if extent_m.is_finite() && extent_m > 0.0 {
            extent_m.min(512.0)
        } else {
            DEFAULT_EXTENT_M
        };
        let pair = 2 * TILE_CELLS;
        let cells_needed = (extent_m / CELL_M).ceil() as usize;
        let side = cells_needed.div_ceil(pair).max(1) * pair;
        let tiles_side = side / TILE_CELLS;
        let gside = side / GP_CELL_FACTOR;
        Self {
            kernel: KernelTable::new(&cfg),
            cfg,
            extent_m: side as f64 * CELL_M,
            side,
            min_g: -(side as i64 / 2),
            gside,
            min_gg: -(gside as i64 / 2),
            tiles_side,
            min_t: -(tiles_side as i32 / 2),
            prec: vec![1.0; gside * gside],
            eta: vec![0.0; gside * gside],
            view: vec![0; side * side],
            dirty_share: vec![false; tiles_side * tiles_side],
            dirty_fuse: vec![false; tiles_side * tiles_side],
            observed: 0,
            bbox: None,
            stats: ScanStats::default(),
            scratch: Scratch::default(),
        }
    }

    /// The (sanitised) configuration.
    pub fn config(&self) -> &GpConfig {
        &self.cfg
    }

    /// Side of the covered square in metres.
    pub fn extent_m(&self) -> f64 {
        self.extent_m
    }

    /// The rectangle of global map cells the grid covers.
    pub fn bounds(&self) -> CellRect {
        let max = self.min_g + self.side as i64 - 1;
        CellRect {
            min_gx: self.min_g,
            min_gy: self.min_g,
            max_gx: max,
            max_gy: max,
        }
    }

    /// Index of a global map cell into the dense view, `None` outside the grid.
    #[inline]
    pub(crate) fn index(&self, gx: i64, gy: i64) -> Option<usize> {
        let lx = gx.checked_sub(self.min_g)?;
        let ly = gy.checked_sub(self.min_g)?;
        if lx < 0 || ly < 0 || lx >= self.side as i64 || ly >= self.side as i64 {
            return None;
        }
        Some(ly as usize * self.side + lx as usize)
    }

    /// Index of a global GP cell into the GP arrays, `None` outside the grid.
    #[inline]
    pub(crate) fn gp_index(&self, ggx: i64, ggy: i64) -> Option<usize> {
        let lx = ggx.checked_sub(self.min_gg)?;
        let ly = ggy.checked_sub(self.min_gg)?;
        if lx < 0 || ly < 0 || lx >= self.gside as i64 || ly >= self.gside as i64 {
            return None;
        }
        Some(ly as usize * self.gside + lx as usize)
    }

    /// GP cells per side and the global index of the first.
    pub(crate) fn gp_geometry(&self) -> (usize, i64) {
        (self.gside, self.min_gg)
    }

    /// Dense i8 view, row-major from [`Self::bounds`]' minimum corner.
    pub(crate) fn raw(&self) -> &[i8] {
        &self.view
    }

    /// i8 view of a global map cell (0 = unknown or outside).
    pub fn cell(&self, gx: i64, gy: i64) -> i8 {
        self.index(gx, gy).map_or(0, |i| self.view[i])
    }

    /// `(μ, σ²/σ²_prior)` of the GP cell at dense GP index `i`.
    #[inline]
    pub(crate) fn gp_value_at_index(&self, i: usize) -> (f32, f32) {
        let p = self.prec[i];
        (self.eta[i] / p, 1.0 / p)
    }

    /// `(μ, σ²/σ²_prior)` of a global GP cell ([`GP_CELL_M`] cells); the prior `(0, 1)`
    /// outside the grid.
    pub fn gp_cell(&self, ggx: i64, ggy: i64) -> (f32, f32) {
        self.gp_index(ggx, ggy)
            .map_or((0.0, 1.0), |i| self.gp_value_at_index(i))
    }

    /// `(μ, σ²/σ²_prior)` at a metric point of the own frame.
    pub fn gp_at(&self, x_m: f64, y_m: f64) -> (f32, f32) {
        let gx = (x_m / GP_CELL_M).floor();
        let gy = (y_m / GP_CELL_M).floor();
        if gx.is_finite() && gy.is_finite() && gx.abs() < 1e12 && gy.abs() < 1e12 {
            self.gp_cell(gx as i64, gy as i64)
        } else {
            (0.0, 1.0)
        }
    }

    /// Exploration belief `b = 1 − σ²/σ²_prior` at a metric point.
    pub fn belief_at(&self, x_m: f64, y_m: f64) -> f32 {
        1.0 - self.gp_at(x_m, y_m).1
    }

    /// Explored (non-zero view) map cells.
    pub fn observed_cells(&self) -> usize {
        self.observed
    }

    /// Bounding box of the explored map cells.
    pub fn observed_bbox(&self) -> Option<CellRect> {
        self.bbox
    }

    /// Scan integration counters.
    pub fn stats(&self) -> ScanStats {
        self.stats
    }

    fn tile_slot(&self, tx: i32, ty: i32) -> Option<usize> {
        let lx = tx as i64 - self.min_t as i64;
        let ly = ty as i64 - self.min_t as i64;
        let n = self.tiles_side as i64;
        (lx >= 0 && ly >= 0 && lx < n && ly < n).then(|| (ly * n + lx) as usize)
    }

    fn slot_tile(&self, slot: usize) -> (i32, i32) {
        super::slot_tile(self.min_t, self.tiles_side, slot)
    }

    /// Sets a GP cell (dense index) and refreshes its view cells, counters and dirty flags.
    fn store_gp(&mut self, i: usize, prec: f32, eta: f32) {
        let (om, ov) = self.gp_value_at_index(i);
        self.prec[i] = prec;
        self.eta[i] = eta;
        let (m, v) = self.gp_value_at_index(i);
        let lx = i % self.gside;
        let ly = i / self.gside;
        let tslot = (ly / GP_TILE_CELLS) * self.tiles_side + lx / GP_TILE_CELLS;
        if m != om || v != ov {
            self.dirty_fuse[tslot] = true;
        }
        let q = gp_view(m, v, self.cfg.theta);
        let oq = gp_view(om, ov, self.cfg.theta);
        // Share when the view changes or a byte moves by more than one step.
        let (qm, qv) = (gp_quantize_mean(m), gp_quantize_var_ratio(v));
        let (oqm, oqv) = (gp_quantize_mean(om), gp_quantize_var_ratio(ov));
        if q != oq || qm.abs_diff(oqm) > 1 || qv.abs_diff(oqv) > 1 {
            self.dirty_share[tslot] = true;
        }
        if q == oq {
            return;
        }
        for dy in 0..GP_CELL_FACTOR {
            for dx in 0..GP_CELL_FACTOR {
                let mx = lx * GP_CELL_FACTOR + dx;
                let my = ly * GP_CELL_FACTOR + dy;
                self.view[my * self.side + mx] = q;
                if oq == 0 {
                    self.observed += 1;
                    let (gx, gy) = (self.min_g + mx as i64, self.min_g + my as i64);
                    match &mut self.bbox {
                        Some(b) => b.include(gx, gy),
                        None => self.bbox = Some(CellRect::point(gx, gy)),
                    }
                } else if q == 0 {
                    self.observed -= 1;
                }
            }
        }
    }

    /// Integrates one lidar scan taken at `pose_odom` (same input rules and counters as
    /// [`super::LogOddsMap::integrate_scan`]; beams are clipped at `max_range_m`).
    pub fn integrate_scan(&mut self, pose_odom: Pose2, scan: &Scan) {
        if !pose_odom.is_finite() {
            self.stats.ignored_invalid += 1;
            return;
        }
        let Some((rgx, rgy)) = super::cell_of(pose_odom.x_m, pose_odom.y_m) else {
            self.stats.ignored_invalid += 1;
            return;
        };
        if self.index(rgx, rgy).is_none() {
            self.stats.ignored_outside += 1;
            return;
        }
        let rmax = scan
            .range_max_m()
            .min(self.cfg.max_range_m)
            .min(self.extent_m * 1.5);
        let mut sc = std::mem::take(&mut self.scratch);
        self.collect_points(&mut sc, pose_odom, rmax, scan);
        self.process_blocks(&mut sc, pose_odom, rmax);
        self.scratch = sc;
        self.stats.integrated += 1;
    }

    /// Steps 1–2 of the module docs: thinned hits and free samples in the scratch bins.
    fn collect_points(&self, sc: &mut Scratch, pose: Pose2, rmax: f64, scan: &Scan) {
        let cfg = &self.cfg;
        // Bin windows centred on the robot, covering rmax + one bin.
        let hb = GP_CELL_M;
        let fb = cfg.free_bin_m;
        let hn = 2 * ((rmax / hb).ceil() as i64 + 2) + 1;
        let fnn = 2 * ((rmax / fb).ceil() as i64 + 2) + 1;
        let h0x = (pose.x_m / hb).floor() as i64 - hn / 2;
        let h0y = (pose.y_m / hb).floor() as i64 - hn / 2;
        let f0x = (pose.x_m / fb).floor() as i64 - fnn / 2;
        let f0y = (pose.y_m / fb).floor() as i64 - fnn / 2;
        let empty = (f32::INFINITY, 0.0, 0.0);
        if sc.hit_bins.len() < (hn * hn) as usize {
            sc.hit_bins = vec![empty; (hn * hn) as usize];
        }
        if sc.free_bins.len() < (fnn * fnn) as usize {
            sc.free_bins = vec![empty; (fnn * fnn) as usize];
        }
        sc.touched_hits.clear();
        sc.touched_free.clear();
        let bounds = self.bounds();
        let inside =
            |x: f64, y: f64| super::cell_of(x, y).is_some_and(|(gx, gy)| bounds.contains(gx, gy));
        // Hits.
        for b in scan.beams() {
            let BeamKind::Hit(r) = b.classify(rmax) else {
                continue;
            };
            let (s, c) = b.heading_rad(pose.yaw_rad).sin_cos();
            // Inside the wall, like the log-odds map ([`super::logodds::HIT_NUDGE_M`]).
            let rh = r + super::logodds::HIT_NUDGE_M;
            let (x, y) = (pose.x_m + c * rh, pose.y_m + s * rh);
            if !inside(x, y) {
                continue;
            }
            let bx = (x / hb).floor() as i64 - h0x;
            let by = (y / hb).floor() as i64 - h0y;
            if bx < 0 || by < 0 || bx >= hn || by >= hn {
                continue;
            }
            let cx = (bx + h0x) as f64 * hb + 0.5 * hb;
            let cy = (by + h0y) as f64 * hb + 0.5 * hb;
            let d2 = ((x - cx).powi(2) + (y - cy).powi(2)) as f32;
            let k = (by * hn + bx) as usize;
            let slot = &mut sc.hit_bins[k];
            if slot.0.is_infinite() {
                sc.touched_hits.push(k as u32);
            }
            if d2 < slot.0 {
                *slot = (d2, x as f32, y as f32);
            }
        }
        // Free samples.
        let step = cfg.free_step_m;
        for b in scan.beams() {
            if b.index % cfg.free_beam_stride != 0 {
                continue;
            }
            let len = match b.classify(rmax) {
                BeamKind::NoReturn => rmax,
                BeamKind::Hit(r) => r - cfg.free_margin_m,
                BeamKind::Invalid => continue,
            };
            let (s, c) = b.heading_rad(pose.yaw_rad).sin_cos();
            let mut t = 0.5 * step;
            while t <= len {
                let (x, y) = (pose.x_m + c * t, pose.y_m + s * t);
                t += step;
                if !inside(x, y) {
                    break;
                }
                let hx = (x / hb).floor() as i64 - h0x;
                let hy = (y / hb).floor() as i64 - h0y;
                if hx >= 0 && hy >= 0 && hx < hn && hy < hn {
                    if sc.hit_bins[(hy * hn + hx) as usize].0.is_finite() {
                        continue;
                    }
                } else {
                    continue;
                }
                let bx = (x / fb).floor() as i64 - f0x;
                let by = (y / fb).floor() as i64 - f0y;
                if bx < 0 || by < 0 || bx >= fnn || by >= fnn {
                    continue;
                }
                let cx = (bx + f0x) as f64 * fb + 0.5 * fb;
                let cy = (by + f0y) as f64 * fb + 0.5 * fb;
                let d2 = ((x - cx).powi(2) + (y - cy).powi(2)) as f32;
                let k = (by * fnn + bx) as usize;
                let slot = &mut sc.free_bins[k];
                if slot.0.is_infinite() {
                    sc.touched_free.push(k as u32);
                }
                if d2 < slot.0 {
                    *slot = (d2, x as f32, y as f32);
                }
            }
        }
    }

    /// Steps 3–5 of the module docs.
    fn process_blocks(&mut self, sc: &mut Scratch, pose: Pose2, rmax: f64) {
        let cfg = self.cfg;
        let bc = cfg.block_cells as i64;
        let block_m = bc as f64 * GP_CELL_M;
        let border = cfg.border_m;
        // Block window around the robot.
        let reach = rmax + border + block_m;
        let bx0 = ((pose.x_m - reach) / block_m).floor() as i64;
        let by0 = ((pose.y_m - reach) / block_m).floor() as i64;
        let nb = (2.0 * reach / block_m).ceil() as i64 + 2;
        sc.pairs.clear();
        let push = |pairs: &mut Vec<(u32, TrainPoint)>, x: f64, y: f64, target: f64| {
            let ax0 = ((x - border) / block_m).floor() as i64 - bx0;
            let ax1 = ((x + border) / block_m).floor() as i64 - bx0;
            let ay0 = ((y - border) / block_m).floor() as i64 - by0;
            let ay1 = ((y + border) / block_m).floor() as i64 - by0;
            for by in ay0.max(0)..=ay1.min(nb - 1) {
                for bx in ax0.max(0)..=ax1.min(nb - 1) {
                    pairs.push(((by * nb + bx) as u32, TrainPoint { x, y, target }));
                }
            }
        };
        // Hits first: within a block's list, hits precede free samples.
        for &k in &sc.touched_hits {
            let (d2, x, y) = sc.hit_bins[k as usize];
            if d2.is_finite() {
                push(&mut sc.pairs, x as f64, y as f64, 1.0);
            }
            sc.hit_bins[k as usize].0 = f32::INFINITY;
        }
        for &k in &sc.touched_free {
            let (d2, x, y) = sc.free_bins[k as usize];
            if d2.is_finite() {
                push(&mut sc.pairs, x as f64, y as f64, -1.0);
            }
            sc.free_bins[k as usize].0 = f32::INFINITY;
        }
        // Counting sort by block slot (stable: hits stay before free samples).
        let nslots = (nb * nb) as usize;
        sc.counts.clear();
        sc.counts.resize(nslots + 1, 0);
        for (s, _) in &sc.pairs {
            sc.counts[*s as usize + 1] += 1;
        }
        for s in 0..nslots {
            sc.counts[s + 1] += sc.counts[s];
        }
        let mut fill = sc.counts.clone();
        sc.sorted.clear();
        sc.sorted.resize(
            sc.pairs.len(),
            TrainPoint {
                x: 0.0,
                y: 0.0,
                target: 0.0,
            },
        );
        for (s, p) in &sc.pairs {
            let f = &mut fill[*s as usize];
            sc.sorted[*f as usize] = *p;
            *f += 1;
        }
        let mut train: Vec<TrainPoint> = Vec::with_capacity(cfg.max_train);
        let mut queries: Vec<(f64, f64)> = Vec::with_capacity((bc * bc) as usize);
        let mut qidx: Vec<usize> = Vec::with_capacity((bc * bc) as usize);
        for slot in 0..nslots {
            let (a, b) = (sc.counts[slot] as usize, sc.counts[slot + 1] as usize);
            if a == b {
                continue;
            }
            let pts = &sc.sorted[a..b];
            let nh = pts.iter().take_while(|p| p.target > 0.0).count();
            select(pts, nh, cfg.max_train, &mut train);
            let bx = bx0 + (slot as i64 % nb);
            let by = by0 + (slot as i64 / nb);
            queries.clear();
            qidx.clear();
            for cy in 0..bc {
                for cx in 0..bc {
                    let ggx = bx * bc + cx;
                    let ggy = by * bc + cy;
                    if let Some(i) = self.gp_index(ggx, ggy) {
                        queries.push((
                            (ggx as f64 + 0.5) * GP_CELL_M,
                            (ggy as f64 + 0.5) * GP_CELL_M,
                        ));
                        qidx.push(i);
                    }
                }
            }
            if queries.is_empty() {
                continue;
            }
            let Some(gp) = LocalGp::fit(&self.kernel, &cfg, &train) else {
                continue;
            };
            let pred = gp.predict(&self.kernel, &queries);
            for (&i, &(mu, var)) in qidx.iter().zip(&pred) {
                let var = var.max(1e-6 * cfg.signal_var);
                if var >= cfg.signal_var {
                    continue;
                }
                let pl = (cfg.signal_var / var) as f32;
                let mut p = self.prec[i] + (pl - 1.0);
                let mut e = self.eta[i] + mu as f32 * pl;
                if p > cfg.max_precision_ratio {
                    let s = cfg.max_precision_ratio / p;
                    p = cfg.max_precision_ratio;
                    e *= s;
                }
                self.store_gp(i, p, e);
            }
        }
    }

    /// Tiles changed since the last call (sorted by `(tx, ty)`), for sharing.
    pub fn take_dirty_tiles(&mut self) -> Vec<(i32, i32)> {
        super::drain_dirty(&mut self.dirty_share, self.min_t, self.tiles_side)
    }

    /// Tiles changed since the last call, for the team-map fusion.
    pub(crate) fn take_fuse_dirty(&mut self) -> Vec<(i32, i32)> {
        super::drain_dirty(&mut self.dirty_fuse, self.min_t, self.tiles_side)
    }

    /// The tile `(tx, ty)` as a [`TileEncoding::GpMeanVarU8`] tile; `None` outside the grid.
    pub fn tile(&self, tx: i32, ty: i32, version: u64) -> Option<Tile> {
        self.tile_slot(tx, ty)?;
        let g0x = tx as i64 * GP_TILE_CELLS as i64;
        let g0y = ty as i64 * GP_TILE_CELLS as i64;
        let mut data = vec![0u8; 2 * GP_TILE_AREA];
        for cy in 0..GP_TILE_CELLS {
            for cx in 0..GP_TILE_CELLS {
                let i = self.gp_index(g0x + cx as i64, g0y + cy as i64)?;
                let (m, v) = self.gp_value_at_index(i);
                let k = cy * GP_TILE_CELLS + cx;
                data[k] = gp_quantize_mean(m);
                data[GP_TILE_AREA + k] = gp_quantize_var_ratio(v);
            }
        }
        Some(Tile {
            tx,
            ty,
            version,
            encoding: TileEncoding::GpMeanVarU8 as u8,
            data,
        })
    }

    /// Every tile holding at least one updated GP cell, sorted by `(ty, tx)`.
    pub fn all_tiles(&self, version: u64) -> Vec<Tile> {
        let mut out = Vec::new();
        for slot in 0..self.tiles_side * self.tiles_side {
            let (lx, ly) = (slot % self.tiles_side, slot / self.tiles_side);
            let any = (0..GP_TILE_CELLS).any(|cy| {
                let i = (ly * GP_TILE_CELLS + cy) * self.gside + lx * GP_TILE_CELLS;
                self.prec[i..i + GP_TILE_CELLS].iter().any(|&p| p != 1.0)
            });
            if any {
                let (tx, ty) = self.slot_tile(slot);
                if let Some(t) = self.tile(tx, ty, version) {
                    out.push(t);
                }
            }
        }
        out
    }

    /// Overwrites a tile from a checkpoint (a [`TileEncoding::GpMeanVarU8`] tile; values are
    /// restored to the quantisation bound). Returns false and changes nothing for an invalid
    /// tile, another encoding or a tile outside the grid. The tile is marked dirty.
    pub fn restore_tile(&mut self, tile: &Tile) -> bool {
        if tile.validate() != Ok(TileEncoding::GpMeanVarU8)
            || self.tile_slot(tile.tx, tile.ty).is_none()
        {
            return false;
        }
        let g0x = tile.tx as i64 * GP_TILE_CELLS as i64;
        let g0y = tile.ty as i64 * GP_TILE_CELLS as i64;
        let cap = self.cfg.max_precision_ratio;
        for cy in 0..GP_TILE_CELLS {
            for cx in 0..GP_TILE_CELLS {
                let Some(i) = self.gp_index(g0x + cx as i64, g0y + cy as i64) else {
                    continue;
                };
                let k = cy * GP_TILE_CELLS + cx;
                let m = gp_dequantize_mean(tile.data[k]);
                let v = gp_dequantize_var_ratio(tile.data[GP_TILE_AREA + k]);
                let p = (1.0 / v.max(1.0 / cap)).min(cap);
                self.store_gp(i, p, m * p);
            }
        }
        if let Some(slot) = self.tile_slot(tile.tx, tile.ty) {
            self.dirty_share[slot] = true;
            self.dirty_fuse[slot] = true;
        }
        true
    }

    /// Test helper: sets the GP cell containing map cell `(gx, gy)` so that its view is
    /// (about) `v`.
    #[cfg(test)]
    pub(crate) fn set_cell(&mut self, gx: i64, gy: i64, v: i8) {
        let Some(i) = self.gp_index(gx.div_euclid(2), gy.div_euclid(2)) else {
            return;
        };
        if v == 0 {
            self.store_gp(i, 1.0, 0.0);
        } else {
            let p = self.cfg.max_precision_ratio;
            self.store_gp(i, p, p * (v as f32 / ipc_types::tiles::GP_VIEW_SCALE));
        }
    }
}

/// Picks at most `max` training points: hits first (`pts[..nh]`), at least a third free
/// when available, each group evenly decimated.
fn select(pts: &[TrainPoint], nh: usize, max: usize, out: &mut Vec<TrainPoint>) {
    out.clear();
    let (hits, free) = pts.split_at(nh);
    let qf = free
        .len()
        .min((max.saturating_sub(hits.len())).max(max / 3));
    let qh = hits.len().min(max - qf);
    for (group, q) in [(hits, qh), (free, qf)] {
        for k in 0..q {
            out.push(group[k * group.len() / q]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::msg::ScanHeader;

    /// Tiny deterministic generator for test data.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Naive exact GP: explicit inverse of `K + σ²_n I` with the exact kernel.
    fn naive(cfg: &GpConfig, pts: &[TrainPoint], q: (f64, f64)) -> (f64, f64) {
        let n = pts.len();
        let d = |a: (f64, f64), b: (f64, f64)| ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
        let k = DMatrix::from_fn(n, n, |i, j| {
            kernel(cfg, d((pts[i].x, pts[i].y), (pts[j].x, pts[j].y)))
                + if i == j { cfg.noise_var } else { 0.0 }
        });
        let kinv = k.try_inverse().unwrap();
        let ks = nalgebra::DVector::from_fn(n, |i, _| kernel(cfg, d((pts[i].x, pts[i].y), q)));
        let y = nalgebra::DVector::from_fn(n, |i, _| pts[i].target);
        let mu = (ks.transpose() * &kinv * y)[0];
        let var = kernel(cfg, 0.0) - (ks.transpose() * &kinv * &ks)[0];
        (mu, var)
    }

    #[test]
    fn local_gp_matches_naive_exact_gp() {
        let cfg = GpConfig::default();
        let table = KernelTable::new(&cfg);
        let mut rng = Lcg(7);
        for trial in 0..5 {
            let pts: Vec<TrainPoint> = (0..20 + trial * 5)
                .map(|_| TrainPoint {
                    x: rng.next() * 0.8,
                    y: rng.next() * 0.8,
                    target: if rng.next() < 0.4 { 1.0 } else { -1.0 },
                })
                .collect();
            let gp = LocalGp::fit(&table, &cfg, &pts).unwrap();
            let queries: Vec<(f64, f64)> = (0..30)
                .map(|_| (rng.next() * 1.6 - 0.4, rng.next() * 1.6 - 0.4))
                .collect();
            let pred = gp.predict(&table, &queries);
            for (q, (m, v)) in queries.iter().zip(pred) {
                let (nm, nv) = naive(&cfg, &pts, *q);
                assert!((m - nm).abs() < 1e-4, "mean {m} vs {nm}");
                assert!((v - nv.max(0.0)).abs() < 1e-4, "var {v} vs {nv}");
            }
        }
        // Beyond the cut-off: the prior.
        let gp = LocalGp::fit(
            &table,
            &cfg,
            &[TrainPoint {
                x: 0.0,
                y: 0.0,
                target: 1.0,
            }],
        )
        .unwrap();
        assert_eq!(gp.predict(&table, &[(5.0, 5.0)]), vec![(0.0, 1.0)]);
    }

    #[test]
    fn kernel_table_is_accurate() {
        let cfg = GpConfig::default();
        let t = KernelTable::new(&cfg);
        for i in 0..1000 {
            let d = i as f64 * 0.001;
            assert!((t.eval_d2(d * d) - kernel(&cfg, d)).abs() < 1e-6, "d {d}");
        }
        assert_eq!(t.eval_d2(f64::NAN), 0.0);
        assert_eq!(kernel(&cfg, cfg.cutoff_m), 0.0);
    }

    /// Integrates a scan whose header the test knows to be valid.
    fn integrate(m: &mut GpMap, pose: Pose2, h: &ScanHeader, ranges: &[f32]) {
        m.integrate_scan(pose, &Scan::new(h, ranges).expect("valid test header"));
    }

    fn header(beams: u32) -> ScanHeader {
        ScanHeader {
            beams,
            angle_min_rad: -std::f32::consts::FRAC_PI_2,
            angle_increment_rad: std::f32::consts::PI / (beams - 1) as f32,
            range_max_m: 5.0,
            ..Default::default()
        }
    }

    /// Ranges of a robot at (0, 0) facing +x in a box |x| ≤ 2, |y| ≤ 1.5.
    fn box_scan(h: &ScanHeader) -> Vec<f32> {
        (0..h.beams)
            .map(|i| {
                let a = (h.angle_min_rad + h.angle_increment_rad * i as f32) as f64;
                let (s, c) = a.sin_cos();
                let tx = if c.abs() > 1e-9 {
                    2.0 / c.abs()
                } else {
                    f64::INFINITY
                };
                let ty = if s.abs() > 1e-9 {
                    1.5 / s.abs()
                } else {
                    f64::INFINITY
                };
                tx.min(ty) as f32
            })
            .collect()
    }

    #[test]
    fn scan_maps_free_space_and_walls() {
        let mut m = GpMap::new(16.0, GpConfig::default());
        let h = header(1500);
        integrate(&mut m, Pose2::IDENTITY, &h, &box_scan(&h));
        // Free inside, occupied on the wall at x = 2, unknown behind the robot / far away.
        let free = m.gp_at(1.0, 0.3);
        assert!(free.0 < -0.3 && free.1 < 0.5, "free {free:?}");
        assert!(m.cell(20, 6) < 0);
        let wall = m.gp_at(2.02, 0.2);
        assert!(wall.0 > 0.2 && wall.1 < 0.5, "wall {wall:?}");
        assert!(m.cell(40, 4) >= ipc_types::tiles::LOGODDS_OCCUPIED_Q);
        assert_eq!(m.gp_at(-1.0, 0.0), (0.0, 1.0));
        assert_eq!(m.cell(-20, 0), 0);
        assert_eq!(m.cell(100, 0), 0);
        assert!(m.observed_cells() > 1500);
        // Repeated scans converge and stay bounded.
        for _ in 0..100 {
            integrate(&mut m, Pose2::IDENTITY, &h, &box_scan(&h));
        }
        let (mu, v) = m.gp_at(1.0, 0.3);
        assert!(
            mu < -0.5 && (1.0 / 50.0 - 1e-6..0.05).contains(&v),
            "{mu} {v}"
        );
        assert_eq!(m.stats().integrated, 101);
    }

    #[test]
    fn tiles_round_trip_and_dirty() {
        let mut m = GpMap::new(16.0, GpConfig::default());
        let h = header(1500);
        integrate(&mut m, Pose2::new(0.3, -0.2, 0.4), &h, &box_scan(&h));
        let dirty = m.take_dirty_tiles();
        assert!(!dirty.is_empty());
        assert!(m.take_dirty_tiles().is_empty());
        let tiles = m.all_tiles(3);
        let mut r = GpMap::new(16.0, GpConfig::default());
        for t in &tiles {
            assert_eq!(t.validate(), Ok(TileEncoding::GpMeanVarU8));
            assert!(r.restore_tile(t));
        }
        for ggy in -80..80 {
            for ggx in -80..80 {
                let (a, b) = (m.gp_cell(ggx, ggy), r.gp_cell(ggx, ggy));
                assert!((a.0.clamp(-1.0, 1.0) - b.0).abs() <= 1.0 / 254.0 + 1e-5);
                assert!((a.1 - b.1).abs() <= 1.0 / 510.0 + 1e-5);
            }
        }
        let diff = m
            .raw()
            .iter()
            .zip(r.raw())
            .filter(|(a, b)| (**a != 0) != (**b != 0))
            .count();
        assert!(diff < 100, "explored disagreement {diff}");
        let mut bad = tiles[0].clone();
        bad.tx = i32::MAX;
        assert!(!r.restore_tile(&bad));
        bad = tiles[0].clone();
        bad.encoding = TileEncoding::LogOddsI8 as u8;
        assert!(!r.restore_tile(&bad));
        assert!(m.tile(1000, 0, 0).is_none());
    }

    #[test]
    fn hostile_input_never_panics() {
        let mut m = GpMap::new(8.0, GpConfig::default());
        let h = header(1500);
        let ranges: Vec<f32> = (0..1500)
            .map(|i| match i % 6 {
                0 => f32::NAN,
                1 => -1.0,
                2 => f32::MAX,
                3 => 1e-9,
                4 => 100.0,
                _ => 4.9,
            })
            .collect();
        integrate(&mut m, Pose2::new(3.9, -3.9, 1.0), &h, &ranges);
        integrate(&mut m, Pose2::new(f64::NAN, 0.0, 0.0), &h, &ranges);
        integrate(&mut m, Pose2::new(1e300, 0.0, 0.0), &h, &ranges);
        integrate(&mut m, Pose2::new(100.0, 0.0, 0.0), &h, &ranges);
        let mut bad = h;
        bad.range_max_m = f32::INFINITY;
        assert!(
            Scan::new(&bad, &ranges).is_err(),
            "refused before it reaches the map"
        );
        bad.range_max_m = f32::MAX;
        integrate(&mut m, Pose2::IDENTITY, &bad, &ranges);
        bad.beams = u32::MAX;
        integrate(&mut m, Pose2::IDENTITY, &bad, &ranges[..10]);
        let s = m.stats();
        assert_eq!(s.ignored_invalid, 2);
        assert_eq!(s.ignored_outside, 1);
        assert_eq!(s.integrated, 3);
        let hostile = GpConfig {
            length_scale_m: f64::NAN,
            block_cells: 3,
            max_train: 0,
            theta: 2.0,
            ..GpConfig::default()
        };
        assert_eq!(GpMap::new(8.0, hostile).config().block_cells, 4);
    }

    #[test]
    fn deterministic() {
        let h = header(1500);
        let run = || {
            let mut m = GpMap::new(16.0, GpConfig::default());
            for k in 0..5 {
                integrate(
                    &mut m,
                    Pose2::new(0.1 * k as f64, 0.0, 0.2 * k as f64),
                    &h,
                    &box_scan(&h),
                );
            }
            (m.prec.clone(), m.eta.clone())
        };
        assert_eq!(run(), run());
    }
}
