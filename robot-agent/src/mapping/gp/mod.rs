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
//! as [`super::LogOddsMap`]; tiles use
//! [`TileEncoding::GpMeanVarU8`](ipc_types::tiles::TileEncoding::GpMeanVarU8).
//!
//! Stages, one file each: `regression` (the kernel and one block's exact GP), `training`
//! (steps 1–2: candidates and their thinning), `blocks` (steps 3–5: per-block regression and
//! fusion), this file (the map's storage and view) and `tiles` (sharing and checkpoints).

mod blocks;
mod hits;
mod regression;
mod tiles;
mod training;

#[cfg(test)]
mod tests;

pub use regression::{kernel, KernelTable, LocalGp, TrainPoint};

use ipc_types::frames::Pose2;
use ipc_types::scan::Scan;
use ipc_types::tiles::{
    gp_quantize_mean, gp_quantize_var_ratio, gp_view, hits_view_of, CELL_M, GP_CELL_FACTOR,
    GP_CELL_M, GP_THETA, GP_TILE_CELLS, TILE_CELLS,
};

use super::logodds::{ScanStats, DEFAULT_EXTENT_M};

/// Bits of the prior precision 1.0 (a stored 0 reads as 1.0).
const PRIOR_PREC_BITS: u32 = 0x3f80_0000;
use super::CellRect;
use training::Scratch;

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
    /// Stored as bits XOR [`PRIOR_PREC_BITS`] (exact both ways), so the prior is all-zero
    /// memory and the pages of never observed cells stay unbacked (issue 15: RSS).
    prec: Vec<u32>,
    eta: Vec<f32>,
    /// i8 view per map cell.
    view: Vec<i8>,
    /// One bit per map cell: a lidar return ended in it (walls are anchored to these; see
    /// [`ipc_types::tiles::gp_hits_view`]).
    hits: Vec<u64>,
    /// Wall evidence behind `hits` ([`hits`]).
    evidence: hits::HitEvidence,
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
            prec: vec![0; gside * gside],
            eta: vec![0.0; gside * gside],
            view: vec![0; side * side],
            hits: vec![0; (side * side).div_ceil(64)],
            evidence: hits::HitEvidence::default(),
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

    /// Precision (units of the prior precision) of the GP cell at dense GP index `i`.
    #[inline]
    pub(crate) fn prec_at(&self, i: usize) -> f32 {
        f32::from_bits(self.prec[i] ^ PRIOR_PREC_BITS)
    }

    /// `(μ, σ²/σ²_prior)` of the GP cell at dense GP index `i`.
    #[inline]
    pub(crate) fn gp_value_at_index(&self, i: usize) -> (f32, f32) {
        let p = self.prec_at(i);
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
        self.prec[i] = prec.to_bits() ^ PRIOR_PREC_BITS;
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
                let j = my * self.side + mx;
                self.view[j] = hits_view_of(q, self.hit(j));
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
        let (mut hit_cells, mut pass_cells) = (
            std::mem::take(&mut sc.hit_cells),
            std::mem::take(&mut sc.pass_cells),
        );
        self.apply_hit_evidence(&mut hit_cells, &mut pass_cells);
        (sc.hit_cells, sc.pass_cells) = (hit_cells, pass_cells);
        self.scratch = sc;
        self.stats.integrated += 1;
    }
}
