//! The team map: the own grid fused with neighbours' shared tiles (DESIGN §6.2, baseline).
//!
//! Each neighbour `j` contributes its [`TileStore`] placed by `odom_self_from_odom_j`
//! (known start poses in the baseline). The fused grid has the own grid's geometry; a fused
//! cell is the sum of the own value and every placed neighbour's value sampled at the cell
//! centre mapped into `odom_j` (nearest cell), clamped to ±127, and observed (non-zero)
//! whenever any source observed it. Summing log-odds is the independent-evidence fusion rule.
//!
//! Fusion is incremental: [`TeamMap::refresh`] recomputes only the own tiles dirtied by scans
//! and the own-frame bounding boxes of newly inserted neighbour tiles; a changed transform
//! or a forgotten neighbour triggers one full recompute. Neighbours live in a `BTreeMap`, so
//! the summation order (irrelevant for integers anyway) and every iteration are
//! deterministic.

use std::collections::{BTreeMap, BTreeSet};

use ipc_types::frames::Pose2;
use ipc_types::scan::Scan;
use ipc_types::tiles::{
    gp_view, Tile, TileStore, CELL_M, GP_CELL_FACTOR, GP_CELL_M, GP_TILE_CELLS, TILE_CELLS,
};

use super::{cell_center, CellRect, LogOddsMap, OwnMap};

#[derive(Debug, Clone)]
struct Neighbour {
    store: TileStore,
    /// `odom_self_from_odom_j`; tiles of a neighbour without one are kept but not fused.
    transform: Option<Pose2>,
    /// `odom_j_from_odom_self`, cached.
    inverse: Option<Pose2>,
    /// Pose confidence of the transform in `[0, 1]` (GP fusion weight factor; 1 for known
    /// start poses).
    confidence: f32,
}

impl Default for Neighbour {
    fn default() -> Self {
        Self {
            store: TileStore::default(),
            transform: None,
            inverse: None,
            confidence: 1.0,
        }
    }
}

/// Parameters of the GP mixture fusion (Eq. 7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionConfig {
    /// EM iterations per tile (E-step per cell, M-step per tile). Default 2.
    pub em_iters: usize,
    /// Variance floor τ² (in units of σ²_prior) added to every source's variance in the
    /// E-step likelihood, so a near-certain source does not win by sharpness alone.
    /// Default 0.05.
    pub tau2: f32,
    /// Floor of a mixing proportion after the M-step (keeps a source from being switched
    /// off for a whole tile by one iteration). Default 0.01.
    pub min_mix: f32,
}

impl Default for FusionConfig {
    fn default() -> Self {
        Self {
            em_iters: 2,
            tau2: 0.05,
            min_mix: 0.01,
        }
    }
}

/// The fused GP grid: per own GP cell, mean and variance ratio σ'²/σ²_prior (may exceed 1
/// where sources disagree).
#[derive(Debug, Clone)]
struct GpFused {
    mu: Vec<f32>,
    var: Vec<f32>,
    theta: f32,
}

/// Own map + neighbours' tiles, fused into one grid in the own `odom` frame.
#[derive(Debug, Clone)]
pub struct TeamMap {
    own: OwnMap,
    neighbours: BTreeMap<u32, Neighbour>,
    fused: Vec<i8>,
    fused_observed: usize,
    fused_bbox: Option<CellRect>,
    /// Own-frame regions to recompute on the next refresh (neighbour tiles).
    pending: Vec<CellRect>,
    /// A transform changed or a neighbour was forgotten: recompute everything.
    full: bool,
    /// Present when the own map is a GP map.
    gp: Option<GpFused>,
    fusion: FusionConfig,
}

impl Default for TeamMap {
    fn default() -> Self {
        Self::new(LogOddsMap::default())
    }
}

impl TeamMap {
    /// A team map around an own map (which may already hold data, e.g. from a checkpoint):
    /// a [`LogOddsMap`], a [`super::GpMap`] or an [`OwnMap`].
    pub fn new(own: impl Into<OwnMap>) -> Self {
        let own = own.into();
        let n = own.raw().len();
        let gp = own.as_gp().map(|g| {
            let (gside, _) = g.gp_geometry();
            GpFused {
                mu: vec![0.0; gside * gside],
                var: vec![1.0; gside * gside],
                theta: g.config().theta,
            }
        });
        Self {
            own,
            neighbours: BTreeMap::new(),
            fused: vec![0; n],
            fused_observed: 0,
            fused_bbox: None,
            pending: Vec::new(),
            full: true,
            gp,
            fusion: FusionConfig::default(),
        }
    }

    /// Replaces the GP fusion parameters (full recompute on the next refresh).
    pub fn set_fusion_config(&mut self, cfg: FusionConfig) {
        self.fusion = cfg;
        self.full = true;
    }

    /// The own map.
    pub fn own(&self) -> &OwnMap {
        &self.own
    }

    /// The own map, mutable (restore from a checkpoint, take dirty tiles). Changes made through
    /// it reach the fused grid on the next [`Self::refresh`] via the own dirty tracking.
    pub fn own_mut(&mut self) -> &mut OwnMap {
        &mut self.own
    }

    /// Integrates a scan into the own map (see [`LogOddsMap::integrate_scan`],
    /// [`super::GpMap::integrate_scan`]).
    pub fn integrate_scan(&mut self, pose_odom: Pose2, scan: &Scan) {
        self.own.integrate_scan(pose_odom, scan);
    }

    /// Stores a neighbour's tile if valid, newer than the stored one and inside the area a
    /// map of the own extent can cover in the sender's frame (which bounds the memory a
    /// hostile sender can make us hold). Returns whether it was stored.
    pub fn insert_neighbour_tile(&mut self, robot: u32, tile: &Tile) -> bool {
        let b = self.own.bounds();
        let (t0, _) = LogOddsMap::tile_of(b.min_gx, b.min_gy);
        let (t1, _) = LogOddsMap::tile_of(b.max_gx, b.max_gy);
        if tile.tx < t0 || tile.tx > t1 || tile.ty < t0 || tile.ty > t1 {
            return false;
        }
        let nb = self.neighbours.entry(robot).or_default();
        if !nb.store.insert(tile) {
            return false;
        }
        if let Some(t) = nb.transform {
            if let Some(r) = placed_tile_rect(&t, tile.tx, tile.ty) {
                self.pending.push(r);
            }
        }
        true
    }

    /// Sets `odom_self_from_odom_j` for a neighbour. A changed transform re-places all of that
    /// neighbour's tiles (full recompute on the next refresh). Non-finite transforms are
    /// refused (returns false).
    pub fn set_neighbour_transform(&mut self, robot: u32, odom_self_from_odom_j: Pose2) -> bool {
        self.set_neighbour_estimate(robot, odom_self_from_odom_j, 1.0)
    }

    /// Sets an estimated `odom_self_from_odom_j` with a pose confidence in `[0, 1]` (from the
    /// estimate's covariance / hypothesis belief; the GP fusion multiplies the neighbour's
    /// per-cell weights by it, the log-odds fusion ignores it). A changed transform or
    /// confidence re-places / re-weights that neighbour's tiles (full recompute on the next
    /// refresh). Non-finite transforms or confidences are refused (returns false).
    pub fn set_neighbour_estimate(
        &mut self,
        robot: u32,
        odom_self_from_odom_j: Pose2,
        confidence: f64,
    ) -> bool {
        if !odom_self_from_odom_j.is_finite() || !confidence.is_finite() {
            return false;
        }
        let confidence = confidence.clamp(0.0, 1.0) as f32;
        let nb = self.neighbours.entry(robot).or_default();
        if nb.transform != Some(odom_self_from_odom_j) || nb.confidence != confidence {
            nb.transform = Some(odom_self_from_odom_j);
            nb.inverse = Some(odom_self_from_odom_j.inverse());
            nb.confidence = confidence;
            if !nb.store.tiles.is_empty() {
                self.full = true;
            }
        }
        true
    }

    /// Stops placing a neighbour's tiles (its frame is no longer known well enough); the
    /// tiles stay stored for when it is.
    pub fn clear_neighbour_transform(&mut self, robot: u32) {
        if let Some(nb) = self.neighbours.get_mut(&robot) {
            if nb.transform.take().is_some() {
                nb.inverse = None;
                if !nb.store.tiles.is_empty() {
                    self.full = true;
                }
            }
        }
    }

    /// A neighbour's pose confidence (1 unless set by [`Self::set_neighbour_estimate`]).
    pub fn neighbour_confidence(&self, robot: u32) -> Option<f64> {
        self.neighbours.get(&robot).map(|n| n.confidence as f64)
    }

    /// Fused GP `(μ', σ'²/σ²_prior)` of a global own-frame GP cell ([`GP_CELL_M`]), as of
    /// the last refresh; `None` for a log-odds team map or outside the grid. The variance
    /// ratio exceeds 1 where the sources disagree.
    pub fn fused_gp_cell(&self, ggx: i64, ggy: i64) -> Option<(f32, f32)> {
        let g = self.gp.as_ref()?;
        let i = self.own.as_gp()?.gp_index(ggx, ggy)?;
        Some((g.mu[i], g.var[i]))
    }

    /// Fused GP values at a metric point of the own frame (see [`Self::fused_gp_cell`]).
    pub fn fused_gp_at(&self, x_m: f64, y_m: f64) -> Option<(f32, f32)> {
        let gx = (x_m / GP_CELL_M).floor();
        let gy = (y_m / GP_CELL_M).floor();
        if !(gx.is_finite() && gy.is_finite() && gx.abs() < 1e12 && gy.abs() < 1e12) {
            return None;
        }
        self.fused_gp_cell(gx as i64, gy as i64)
    }

    /// Drops everything known about a neighbour (full recompute on the next refresh).
    pub fn forget_neighbour(&mut self, robot: u32) {
        if self.neighbours.remove(&robot).is_some() {
            self.full = true;
        }
    }

    /// Ids of the neighbours with stored tiles or a transform, ascending.
    pub fn neighbour_ids(&self) -> Vec<u32> {
        self.neighbours.keys().copied().collect()
    }

    /// A neighbour's stored tiles.
    pub fn neighbour_store(&self, robot: u32) -> Option<&TileStore> {
        self.neighbours.get(&robot).map(|n| &n.store)
    }

    /// A neighbour's `odom_self_from_odom_j`, if set.
    pub fn neighbour_transform(&self, robot: u32) -> Option<Pose2> {
        self.neighbours.get(&robot).and_then(|n| n.transform)
    }

    /// Fused quantised log-odds of a global own-frame cell (0 = unknown); as of the last
    /// [`Self::refresh`].
    pub fn fused_cell(&self, gx: i64, gy: i64) -> i8 {
        self.own.index(gx, gy).map_or(0, |i| self.fused[i])
    }

    /// Observed cells of the fused grid, as of the last [`Self::refresh`].
    pub fn explored_cells(&self) -> usize {
        self.fused_observed
    }

    /// Bounding box of the fused observed cells (may over-approximate after a neighbour's
    /// tiles were re-placed), as of the last [`Self::refresh`].
    pub fn fused_bbox(&self) -> Option<CellRect> {
        self.fused_bbox
    }

    /// The grid's covered rectangle (same as the own map's).
    pub fn bounds(&self) -> CellRect {
        self.own.bounds()
    }

    /// Brings the fused grid up to date (incremental; see the module docs).
    pub fn refresh(&mut self) {
        if self.gp.is_some() {
            self.refresh_gp();
            return;
        }
        if self.full {
            self.full_recompute();
            return;
        }
        let dirty = self.own.take_fuse_dirty();
        for (tx, ty) in dirty {
            self.recompute(tile_rect(tx, ty));
        }
        let pending = std::mem::take(&mut self.pending);
        for r in pending {
            self.recompute(r);
        }
    }

    fn full_recompute(&mut self) {
        self.full = false;
        self.pending.clear();
        self.own.take_fuse_dirty();
        self.fused.copy_from_slice(self.own.raw());
        self.fused_observed = self.own.observed_cells();
        self.fused_bbox = self.own.observed_bbox();
        let mut rects = Vec::new();
        for nb in self.neighbours.values() {
            if let Some(t) = nb.transform {
                for &(tx, ty) in nb.store.tiles.keys() {
                    if let Some(r) = placed_tile_rect(&t, tx, ty) {
                        rects.push(r);
                    }
                }
            }
        }
        for r in rects {
            self.recompute(r);
        }
    }

    /// Recomputes the fused cells of a rectangle (clipped to the grid).
    fn recompute(&mut self, r: CellRect) {
        let Some(r) = r.intersect(&self.own.bounds()) else {
            return;
        };
        let placed: Vec<(&TileStore, Pose2)> = self
            .neighbours
            .values()
            .filter_map(|n| n.inverse.map(|inv| (&n.store, inv)))
            .filter(|(s, _)| !s.tiles.is_empty())
            .collect();
        let own = self.own.raw();
        for gy in r.min_gy..=r.max_gy {
            for gx in r.min_gx..=r.max_gx {
                let Some(i) = self.own.index(gx, gy) else {
                    continue;
                };
                let o = own[i];
                let mut sum = o as i32;
                let mut any = o != 0;
                if !placed.is_empty() {
                    let (x, y) = cell_center(gx, gy);
                    for (store, inv) in &placed {
                        let (xj, yj) = inv.transform_point(x, y);
                        let v = store.at(xj, yj);
                        if v != 0 {
                            any = true;
                            sum += v as i32;
                        }
                    }
                }
                let mut new = sum.clamp(-127, 127) as i8;
                if any && new == 0 {
                    // Observed, but the sources cancel: "uncertain", never "unknown".
                    new = 1;
                }
                let old = self.fused[i];
                if old != new {
                    if old == 0 {
                        self.fused_observed += 1;
                    } else if new == 0 {
                        self.fused_observed -= 1;
                    }
                    self.fused[i] = new;
                }
                if new != 0 {
                    match &mut self.fused_bbox {
                        Some(b) => b.include(gx, gy),
                        None => self.fused_bbox = Some(CellRect::point(gx, gy)),
                    }
                }
            }
        }
    }
}

impl TeamMap {
    /// GP branch of [`Self::refresh`]: re-fuses the own tiles touched by own scans or by
    /// newly placed neighbour tiles (all of them after a transform change).
    fn refresh_gp(&mut self) {
        let mut tiles: BTreeSet<(i32, i32)> = BTreeSet::new();
        let mut rects = Vec::new();
        if self.full {
            self.full = false;
            self.pending.clear();
            self.own.take_fuse_dirty();
            let (Some(g), Some(own)) = (self.gp.as_mut(), self.own.as_gp()) else {
                return;
            };
            for i in 0..g.mu.len() {
                let (m, v) = own.gp_value_at_index(i);
                g.mu[i] = m;
                g.var[i] = v;
            }
            self.fused.copy_from_slice(own.raw());
            self.fused_observed = own.observed_cells();
            self.fused_bbox = own.observed_bbox();
            for nb in self.neighbours.values() {
                if let Some(t) = nb.transform {
                    for &(tx, ty) in nb.store.gp.keys() {
                        if let Some(r) = placed_tile_rect(&t, tx, ty) {
                            rects.push(r);
                        }
                    }
                }
            }
        } else {
            tiles.extend(self.own.take_fuse_dirty());
            rects.append(&mut self.pending);
        }
        let bounds = self.own.bounds();
        for r in rects {
            let Some(r) = r.intersect(&bounds) else {
                continue;
            };
            let (t0x, t0y) = LogOddsMap::tile_of(r.min_gx, r.min_gy);
            let (t1x, t1y) = LogOddsMap::tile_of(r.max_gx, r.max_gy);
            for ty in t0y..=t1y {
                for tx in t0x..=t1x {
                    tiles.insert((tx, ty));
                }
            }
        }
        let mut scratch = FuseScratch::default();
        for (tx, ty) in tiles {
            self.recompute_gp_tile(tx, ty, &mut scratch);
        }
    }

    /// Fuses one own-frame tile from the own GP map and every placed neighbour (Eq. 7).
    fn recompute_gp_tile(&mut self, tx: i32, ty: i32, sc: &mut FuseScratch) {
        let Some(own) = self.own.as_gp() else {
            return;
        };
        let placed: Vec<(&TileStore, Pose2, f32)> = self
            .neighbours
            .values()
            .filter_map(|n| n.inverse.map(|inv| (&n.store, inv, n.confidence)))
            .filter(|(s, _, _)| !s.gp.is_empty())
            .collect();
        let s = 1 + placed.len();
        let t = GP_TILE_CELLS as i64;
        let (g0x, g0y) = (tx as i64 * t, ty as i64 * t);
        sc.cells.clear();
        sc.vals.clear();
        for cy in 0..t {
            for cx in 0..t {
                let (ggx, ggy) = (g0x + cx, g0y + cy);
                let Some(i) = own.gp_index(ggx, ggy) else {
                    continue;
                };
                sc.cells.push((i, ggx, ggy));
                sc.vals.push(own.gp_value_at_index(i));
                let (x, y) = (
                    (ggx as f64 + 0.5) * GP_CELL_M,
                    (ggy as f64 + 0.5) * GP_CELL_M,
                );
                for (store, inv, _) in &placed {
                    let (xj, yj) = inv.transform_point(x, y);
                    sc.vals.push(store.gp_at(xj, yj).unwrap_or((0.0, 1.0)));
                }
            }
        }
        let conf: Vec<f32> = std::iter::once(1.0)
            .chain(placed.iter().map(|p| p.2))
            .collect();
        if s == 1 {
            sc.out.clear();
            sc.out.extend_from_slice(&sc.vals);
        } else {
            fuse_tile_em(
                &sc.vals,
                s,
                &conf,
                &self.fusion,
                &mut sc.out,
                &mut sc.weights,
            );
        }
        let (side, min_g) = {
            let b = own.bounds();
            (b.width(), b.min_gx)
        };
        let (gside, min_gg) = own.gp_geometry();
        let Some(g) = self.gp.as_mut() else {
            return;
        };
        for (k, &(i, _, _)) in sc.cells.iter().enumerate() {
            let (m, v) = sc.out[k];
            g.mu[i] = m;
            g.var[i] = v;
            let q = gp_view(m, v, g.theta);
            let (lx, ly) = (i % gside, i / gside);
            let _ = min_gg;
            for dy in 0..GP_CELL_FACTOR {
                for dx in 0..GP_CELL_FACTOR {
                    let (mx, my) = (lx * GP_CELL_FACTOR + dx, ly * GP_CELL_FACTOR + dy);
                    let j = my * side + mx;
                    let old = self.fused[j];
                    if old != q {
                        if old == 0 {
                            self.fused_observed += 1;
                        } else if q == 0 {
                            self.fused_observed -= 1;
                        }
                        self.fused[j] = q;
                    }
                    if q != 0 {
                        let (gx, gy) = (min_g + mx as i64, min_g + my as i64);
                        match &mut self.fused_bbox {
                            Some(b) => b.include(gx, gy),
                            None => self.fused_bbox = Some(CellRect::point(gx, gy)),
                        }
                    }
                }
            }
        }
    }
}

#[derive(Debug, Default)]
struct FuseScratch {
    cells: Vec<(usize, i64, i64)>,
    vals: Vec<(f32, f32)>,
    out: Vec<(f32, f32)>,
    weights: Vec<f32>,
}

/// Information a source holds about a cell: its precision gained over the prior,
/// `σ²_prior/σ² − 1` (0 for a cell it never observed).
#[inline]
fn information(v: f32) -> f32 {
    if v > 0.0 && v < 1.0 {
        1.0 / v - 1.0
    } else if v <= 0.0 {
        1e6
    } else {
        0.0
    }
}

/// One cell of Eq. 7. `src[j] = (μ_j, σ²_j/σ²_prior)`, `conf[j]` the sender's pose
/// confidence, `mix[j]` the tile's mixing proportion (M-step). E-step: the consensus
/// `μ⁰ = Σ w⁰_j μ_j` with `w⁰_j ∝ mix_j·conf_j·I_j` (`I_j` = [`information`]), then
/// `w_j ∝ mix_j·conf_j·I_j·N(μ⁰; μ_j, σ²_j + τ²)` — how well source j's GP explains the
/// consensus, times its confidence; a source that never saw the cell (I = 0) gets no weight.
/// When no source has weight, the first (own) source keeps the cell (the prior stays the
/// prior). Returns
/// `(μ', σ'²)` with `μ' = Σ w_j μ_j`, `σ'² = Σ w_j (σ²_j + (μ_j − μ')²)`; `w` (same length
/// as `src`) receives the weights, which sum to one.
pub fn fuse_cell(
    src: &[(f32, f32)],
    conf: &[f32],
    mix: &[f32],
    tau2: f32,
    w: &mut [f32],
) -> (f32, f32) {
    let n = src.len();
    let mut total = 0.0f32;
    for j in 0..n {
        w[j] = mix[j] * conf[j].max(0.0) * information(src[j].1);
        total += w[j];
    }
    if total > 0.0 && total.is_finite() {
        let mu0: f32 = (0..n).map(|j| w[j] * src[j].0).sum::<f32>() / total;
        let mut t2 = 0.0f32;
        for j in 0..n {
            if w[j] > 0.0 {
                let s2 = src[j].1.max(0.0) + tau2.max(1e-6);
                let d = mu0 - src[j].0;
                w[j] *= (-0.5 * d * d / s2).exp() / s2.sqrt();
            }
            t2 += w[j];
        }
        total = t2;
    }
    if !(total > 0.0 && total.is_finite()) {
        // Nobody explains the cell: it keeps the first (own) source's value, so an unseen
        // cell stays at the prior.
        w[..n].fill(0.0);
        w[0] = 1.0;
        total = 1.0;
    }
    for x in w.iter_mut().take(n) {
        *x /= total;
    }
    let mu: f32 = (0..n).map(|j| w[j] * src[j].0).sum();
    let var: f32 = (0..n)
        .map(|j| w[j] * (src[j].1 + (src[j].0 - mu).powi(2)))
        .sum();
    (mu, var)
}

/// Eq. 7 over one tile: `vals` holds `s` sources per cell (cell-major); `cfg.em_iters`
/// rounds of the E-step per cell ([`fuse_cell`]) and the M-step per tile (mixing
/// proportion of a source = its mean responsibility over the cells some source observed,
/// floored at `min_mix` and renormalised). `out` receives `(μ', σ'²)` per cell, `weights`
/// the final per-cell weights (cell-major).
pub fn fuse_tile_em(
    vals: &[(f32, f32)],
    s: usize,
    conf: &[f32],
    cfg: &FusionConfig,
    out: &mut Vec<(f32, f32)>,
    weights: &mut Vec<f32>,
) {
    let cells = vals.len().checked_div(s).unwrap_or(0);
    out.clear();
    out.resize(cells, (0.0, 1.0));
    weights.clear();
    weights.resize(cells * s, 0.0);
    if s == 0 {
        return;
    }
    let mut mix = vec![1.0 / s as f32; s];
    for it in 0..cfg.em_iters.max(1) {
        for c in 0..cells {
            let src = &vals[c * s..(c + 1) * s];
            out[c] = fuse_cell(src, conf, &mix, cfg.tau2, &mut weights[c * s..(c + 1) * s]);
        }
        if it + 1 == cfg.em_iters.max(1) {
            break;
        }
        // M-step.
        let mut acc = vec![0.0f32; s];
        let mut used = 0usize;
        for c in 0..cells {
            if vals[c * s..(c + 1) * s]
                .iter()
                .any(|v| information(v.1) > 0.0)
            {
                used += 1;
                for j in 0..s {
                    acc[j] += weights[c * s + j];
                }
            }
        }
        if used == 0 {
            break;
        }
        let mut sum = 0.0;
        for j in 0..s {
            mix[j] = (acc[j] / used as f32).max(cfg.min_mix);
            sum += mix[j];
        }
        for m in &mut mix {
            *m /= sum;
        }
    }
}

/// The global cells of tile `(tx, ty)`.
fn tile_rect(tx: i32, ty: i32) -> CellRect {
    let t = TILE_CELLS as i64;
    CellRect {
        min_gx: tx as i64 * t,
        min_gy: ty as i64 * t,
        max_gx: tx as i64 * t + t - 1,
        max_gy: ty as i64 * t + t - 1,
    }
}

/// Own-frame cell bounding box of a neighbour's tile placed with `odom_self_from_odom_j`
/// (one cell of slack for nearest-cell sampling).
fn placed_tile_rect(self_from_j: &Pose2, tx: i32, ty: i32) -> Option<CellRect> {
    let side = TILE_CELLS as f64 * CELL_M;
    let x0 = tx as f64 * side;
    let y0 = ty as f64 * side;
    let mut rect: Option<CellRect> = None;
    for (cx, cy) in [
        (x0, y0),
        (x0 + side, y0),
        (x0, y0 + side),
        (x0 + side, y0 + side),
    ] {
        let (x, y) = self_from_j.transform_point(cx, cy);
        let (gx, gy) = super::cell_of(x, y)?;
        match &mut rect {
            Some(r) => r.include(gx, gy),
            None => rect = Some(CellRect::point(gx, gy)),
        }
    }
    rect.map(|r| r.expand(1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::msg::ScanHeader;
    use ipc_types::tiles::{TileEncoding, TILE_AREA};

    /// A 361-beam scan of `ranges` with [`scan_header`]'s geometry.
    fn scan(ranges: &[f32]) -> Scan<'_> {
        Scan::new(&scan_header(), ranges).expect("valid test header")
    }

    fn scan_header() -> ScanHeader {
        ScanHeader {
            beams: 361,
            angle_min_rad: -std::f32::consts::FRAC_PI_2,
            angle_increment_rad: std::f32::consts::PI / 360.0,
            range_max_m: 5.0,
            ..Default::default()
        }
    }

    fn uniform_tile(tx: i32, ty: i32, v: i8, version: u64) -> Tile {
        Tile {
            tx,
            ty,
            version,
            encoding: TileEncoding::LogOddsI8 as u8,
            data: vec![v as u8; TILE_AREA],
        }
    }

    #[test]
    fn own_only_fusion_matches_own() {
        let mut t = TeamMap::new(LogOddsMap::new(20.0));
        t.integrate_scan(Pose2::new(0.3, 0.1, 0.2), &scan(&[2.0; 361]));
        t.refresh();
        assert_eq!(t.explored_cells(), t.own().observed_cells());
        for gy in -50..50 {
            for gx in -50..50 {
                assert_eq!(t.fused_cell(gx, gy), t.own().cell(gx, gy));
            }
        }
        assert_eq!(t.fused_bbox(), t.own().observed_bbox());
    }

    #[test]
    fn neighbour_tiles_are_placed_and_summed() {
        let mut t = TeamMap::new(LogOddsMap::new(20.0));
        // Neighbour frame shifted by +1.6 m (one tile) in x.
        assert!(t.set_neighbour_transform(3, Pose2::new(1.6, 0.0, 0.0)));
        assert!(t.insert_neighbour_tile(3, &uniform_tile(0, 0, -20, 1)));
        assert!(
            !t.insert_neighbour_tile(3, &uniform_tile(0, 0, -20, 1)),
            "not newer"
        );
        t.refresh();
        assert_eq!(t.fused_cell(32, 0), -20);
        assert_eq!(t.fused_cell(63, 31), -20);
        assert_eq!(t.fused_cell(31, 0), 0);
        assert_eq!(t.explored_cells(), TILE_AREA);
        // Second neighbour overlapping: sums and clamps.
        t.set_neighbour_transform(4, Pose2::new(1.6, 0.0, 0.0));
        t.insert_neighbour_tile(4, &uniform_tile(0, 0, -120, 1));
        t.refresh();
        assert_eq!(t.fused_cell(40, 10), -127);
        // Cancelling sources stay observed.
        t.insert_neighbour_tile(4, &uniform_tile(0, 0, 20, 2));
        t.refresh();
        assert_eq!(t.fused_cell(40, 10), 1);
        // Transform change re-places everything.
        t.set_neighbour_transform(3, Pose2::new(0.0, 0.0, 0.0));
        t.set_neighbour_transform(4, Pose2::new(0.0, 0.0, 0.0));
        t.refresh();
        assert_eq!(t.fused_cell(40, 10), 0);
        assert_eq!(t.fused_cell(5, 5), 1);
        assert_eq!(t.explored_cells(), TILE_AREA);
        t.forget_neighbour(3);
        t.forget_neighbour(4);
        t.refresh();
        assert_eq!(t.explored_cells(), 0);
    }

    #[test]
    fn rotated_neighbour_and_hostile_tiles() {
        let mut t = TeamMap::new(LogOddsMap::new(20.0));
        t.set_neighbour_transform(1, Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
        t.insert_neighbour_tile(1, &uniform_tile(0, 0, -30, 1));
        t.refresh();
        // Neighbour's +x is own +y: its tile (0..1.6, 0..1.6) lands at x ∈ (-1.6, 0).
        assert_eq!(t.fused_cell(-5, 5), -30);
        assert_eq!(t.fused_cell(5, 5), 0);
        assert!(!t.insert_neighbour_tile(1, &uniform_tile(i32::MAX, 0, -30, 9)));
        assert!(!t.insert_neighbour_tile(1, &uniform_tile(i32::MIN, i32::MIN, -30, 9)));
        let mut bad = uniform_tile(1, 0, -30, 9);
        bad.encoding = 7;
        assert!(!t.insert_neighbour_tile(1, &bad));
        assert!(!t.set_neighbour_transform(1, Pose2::new(f64::NAN, 0.0, 0.0)));
        // A far-away transform just places tiles outside the grid.
        t.set_neighbour_transform(2, Pose2::new(1e12, -1e12, 0.3));
        t.insert_neighbour_tile(2, &uniform_tile(0, 0, -30, 1));
        t.refresh();
        assert_eq!(t.explored_cells(), TILE_AREA);
    }

    #[test]
    fn incremental_equals_full() {
        let mut a = TeamMap::new(LogOddsMap::new(20.0));
        a.set_neighbour_transform(2, Pose2::new(0.7, -0.4, 0.5));
        for (i, tx) in (-2..2).enumerate() {
            a.insert_neighbour_tile(2, &uniform_tile(tx, 0, -15 + i as i8 * 10, 1));
            a.integrate_scan(
                Pose2::new(0.1 * i as f64, 0.0, 0.3 * i as f64),
                &scan(&[2.5; 361]),
            );
            a.refresh();
        }
        let mut b = a.clone();
        b.full = true;
        b.refresh();
        assert_eq!(a.fused, b.fused);
        assert_eq!(a.explored_cells(), b.explored_cells());
    }

    // ---- GP fusion (Eq. 7) ----

    use crate::mapping::{GpConfig, GpMap};
    use ipc_types::tiles::{gp_quantize_mean, gp_quantize_var_ratio, GP_TILE_AREA};

    fn gp_tile(tx: i32, ty: i32, mu: f32, v: f32, version: u64) -> Tile {
        let mut data = vec![gp_quantize_mean(mu); GP_TILE_AREA];
        data.extend(vec![gp_quantize_var_ratio(v); GP_TILE_AREA]);
        Tile {
            tx,
            ty,
            version,
            encoding: TileEncoding::GpMeanVarU8 as u8,
            data,
        }
    }

    #[test]
    fn fusion_identical_inputs_add_no_variance() {
        let src = [(-0.7f32, 0.1f32), (-0.7, 0.1), (-0.7, 0.1)];
        let mut w = [0.0; 3];
        let (m, v) = fuse_cell(&src, &[1.0; 3], &[1.0 / 3.0; 3], 0.05, &mut w);
        assert!((m + 0.7).abs() < 1e-6 && (v - 0.1).abs() < 1e-6, "{m} {v}");
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn fusion_disagreement_raises_variance_by_the_spread() {
        let src = [(0.8f32, 0.1f32), (-0.6, 0.1)];
        let mut w = [0.0; 2];
        let (m, v) = fuse_cell(&src, &[1.0; 2], &[0.5; 2], 0.05, &mut w);
        assert!((w[0] + w[1] - 1.0).abs() < 1e-6);
        assert!(w[0] > 0.0 && w[1] > 0.0);
        let expect_m = w[0] * 0.8 - w[1] * 0.6;
        let within = w[0] * 0.1 + w[1] * 0.1;
        let spread = w[0] * (0.8 - m).powi(2) + w[1] * (-0.6 - m).powi(2);
        assert!((m - expect_m).abs() < 1e-6);
        assert!((v - (within + spread)).abs() < 1e-6);
        assert!(spread > 0.3 && v > 0.1, "disagreement must show: {v}");
        // A zero-confidence neighbour does not count at all.
        let (m, v) = fuse_cell(&src, &[1.0, 0.0], &[0.5; 2], 0.05, &mut w);
        assert_eq!((m, v, w), (0.8, 0.1, [1.0, 0.0]));
    }

    #[test]
    fn fusion_unseen_stays_prior_and_unseen_sources_are_ignored() {
        let mut w = [0.0; 3];
        let prior = [(0.0f32, 1.0f32); 3];
        assert_eq!(
            fuse_cell(&prior, &[1.0; 3], &[1.0 / 3.0; 3], 0.05, &mut w),
            (0.0, 1.0)
        );
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        let src = [(-0.9f32, 0.04f32), (0.0, 1.0), (0.0, 1.0)];
        assert_eq!(
            fuse_cell(&src, &[1.0; 3], &[1.0 / 3.0; 3], 0.05, &mut w),
            (-0.9, 0.04)
        );
        // EM over a tile: weights per cell sum to one.
        let vals: Vec<(f32, f32)> = (0..256)
            .flat_map(|c| {
                let a = (c as f32 / 128.0) - 1.0;
                [(a, 0.1), (-a, 0.2), (0.0, 1.0)]
            })
            .collect();
        let (mut out, mut wt) = (Vec::new(), Vec::new());
        fuse_tile_em(
            &vals,
            3,
            &[1.0; 3],
            &FusionConfig::default(),
            &mut out,
            &mut wt,
        );
        assert_eq!(out.len(), 256);
        for c in 0..256 {
            let s: f32 = wt[c * 3..c * 3 + 3].iter().sum();
            assert!((s - 1.0).abs() < 1e-5);
            assert_eq!(wt[c * 3 + 2], 0.0, "unseen source weighted");
        }
    }

    fn gp_team() -> TeamMap {
        TeamMap::new(GpMap::new(20.0, GpConfig::default()))
    }

    #[test]
    fn gp_neighbour_tiles_are_placed_fused_and_replaced() {
        let mut t = gp_team();
        assert!(t.set_neighbour_transform(3, Pose2::new(1.6, 0.0, 0.0)));
        assert!(t.insert_neighbour_tile(3, &gp_tile(0, 0, -0.8, 0.1, 1)));
        t.refresh();
        // Neighbour tile (0,0) lands on own GP cells 16..32 in x.
        let (m, v) = t.fused_gp_cell(20, 5).unwrap();
        assert!((m + 0.8).abs() < 0.01 && (v - 0.1).abs() < 0.01, "{m} {v}");
        assert!(t.fused_cell(40, 10) < 0);
        assert_eq!(t.fused_cell(10, 10), 0);
        assert_eq!(t.fused_gp_cell(5, 5), Some((0.0, 1.0)));
        assert_eq!(t.explored_cells(), TILE_AREA);
        // A second, disagreeing neighbour on the same place raises the variance.
        t.set_neighbour_transform(4, Pose2::new(1.6, 0.0, 0.0));
        t.insert_neighbour_tile(4, &gp_tile(0, 0, 0.8, 0.1, 1));
        t.refresh();
        let (m, v) = t.fused_gp_cell(20, 5).unwrap();
        assert!(m.abs() < 0.05 && v > 0.6, "{m} {v}");
        assert_eq!(t.fused_cell(40, 10), 0, "disagreement reads unexplored");
        // Low confidence in neighbour 4: neighbour 3 dominates again.
        t.set_neighbour_estimate(4, Pose2::new(1.6, 0.0, 0.0), 0.0);
        t.refresh();
        let (m, _) = t.fused_gp_cell(20, 5).unwrap();
        assert!((m + 0.8).abs() < 0.01);
        // Transform change re-places.
        t.set_neighbour_transform(3, Pose2::IDENTITY);
        t.refresh();
        assert!(t.fused_cell(5, 5) < 0);
        assert_eq!(t.fused_gp_cell(20, 5).unwrap().1, 1.0);
        t.forget_neighbour(3);
        t.forget_neighbour(4);
        t.refresh();
        assert_eq!(t.explored_cells(), 0);
        assert_eq!(t.fused_gp_cell(5, 5), Some((0.0, 1.0)));
    }

    #[test]
    fn gp_own_only_and_incremental_equals_full() {
        let mut a = gp_team();
        a.integrate_scan(Pose2::new(0.3, 0.1, 0.2), &scan(&[2.0; 361]));
        a.refresh();
        assert_eq!(a.explored_cells(), a.own().observed_cells());
        for gy in -50..50 {
            for gx in -50..50 {
                assert_eq!(a.fused_cell(gx, gy), a.own().cell(gx, gy));
            }
        }
        a.set_neighbour_transform(2, Pose2::new(0.7, -0.4, 0.5));
        for (i, tx) in (-2..2).enumerate() {
            a.insert_neighbour_tile(2, &gp_tile(tx, 0, -0.5 + 0.3 * i as f32, 0.2, 1));
            a.integrate_scan(
                Pose2::new(0.1 * i as f64, 0.0, 0.3 * i as f64),
                &scan(&[2.5; 361]),
            );
            a.refresh();
        }
        let mut b = a.clone();
        b.full = true;
        b.refresh();
        let (ga, gb) = (a.gp.as_ref().unwrap(), b.gp.as_ref().unwrap());
        if let Some(i) = (0..ga.mu.len()).find(|&i| ga.mu[i] != gb.mu[i] || ga.var[i] != gb.var[i])
        {
            panic!(
                "cell {i}: incremental ({}, {}) full ({}, {})",
                ga.mu[i], ga.var[i], gb.mu[i], gb.var[i]
            );
        }
        assert!(a.fused == b.fused);
        assert_eq!(a.explored_cells(), b.explored_cells());
        // Log-odds tiles sent to a GP team map are stored but carry no GP values.
        assert!(a.insert_neighbour_tile(5, &uniform_tile(0, 0, -20, 1)));
    }
}
