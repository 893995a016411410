//! The team map: the own grid fused with neighbours' shared tiles (DESIGN §6.2, baseline).
//!
//! Each neighbour `j` contributes its [`TileStore`] placed by `odom_self_from_odom_j`
//! (known start poses in the baseline). The fused grid has the own grid's geometry; a fused
//! cell is the sum of the own value and every placed neighbour's value sampled at the cell
//! centre mapped into `odom_j` (nearest cell), clamped to ±127, and observed (non-zero)
//! whenever any source observed it. Summing log-odds is the independent-evidence fusion rule.
//!
//! Fusion is incremental: [`TeamMap::refresh`] recomputes only the own tiles dirtied by scans
//! and the own-frame bounding boxes of newly inserted neighbour tiles. A changed transform
//! (or a forgotten neighbour) recomputes only the own tiles that neighbour's tiles cover
//! under the old and the new transform (its *cover*, kept per neighbour), never the whole
//! map: a tile no placed neighbour covers fuses to the own values, so the result equals a
//! full recompute (tested) while the cost of a re-placement is one neighbour's area, not
//! the team's. In the GP mixture a neighbour is a source only of the own tiles it covers
//! (see `mixture`). Neighbours live in a `BTreeMap`, so the summation order
//! (irrelevant for integers anyway) and every iteration are deterministic.
//!
//! Stages: this file (the map, neighbours' tiles, the log-odds sum) and `mixture` (the GP
//! branch: Eq. 7 EM mixture per tile).

mod mixture;

#[cfg(test)]
mod tests;

pub use mixture::{fuse_cell, fuse_tile_em};

use std::collections::{BTreeMap, BTreeSet};

use ipc_types::frames::{PointTransform, Pose2};
use ipc_types::scan::Scan;
use ipc_types::tiledelta::Inserted;
use ipc_types::tiles::{Tile, TileStore, CELL_M, GP_CELL_M, TILE_CELLS};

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
    /// Own tiles (inside the grid) some of its tiles land in under `transform`.
    covers: BTreeSet<(i32, i32)>,
}

impl Default for Neighbour {
    fn default() -> Self {
        Self {
            store: TileStore::compact(),
            transform: None,
            inverse: None,
            confidence: 1.0,
            covers: BTreeSet::new(),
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
///
/// Memory (issue 15): the grid is dense over the whole extent, but only cells some source
/// observed are ever written, so its pages stay unbacked (zero pages) elsewhere. For that
/// the prior must be all-zero bits: the variance is kept as its bits XOR the bits of 1.0
/// ([`PRIOR_VAR_BITS`]), exact both ways, and the full recompute writes only cells that
/// change.
#[derive(Debug, Clone)]
struct GpFused {
    mu: Vec<f32>,
    var_bits: Vec<u32>,
    theta: f32,
}

/// Bits of the prior variance ratio 1.0: a stored 0 reads as 1.0.
const PRIOR_VAR_BITS: u32 = 0x3f80_0000;

impl GpFused {
    #[inline]
    fn var(&self, i: usize) -> f32 {
        f32::from_bits(self.var_bits[i] ^ PRIOR_VAR_BITS)
    }

    /// Stores `(μ, σ²)` at `i`, writing only what changes.
    #[inline]
    fn set(&mut self, i: usize, mu: f32, var: f32) {
        if self.mu[i].to_bits() != mu.to_bits() {
            self.mu[i] = mu;
        }
        let v = var.to_bits() ^ PRIOR_VAR_BITS;
        if self.var_bits[i] != v {
            self.var_bits[i] = v;
        }
    }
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
    /// Own tiles to recompute on the next refresh (a neighbour re-placed or removed).
    pending_tiles: BTreeSet<(i32, i32)>,
    /// A neighbour was re-placed or removed: the fused bounding box is rebuilt as a full
    /// recompute would build it.
    rebox: bool,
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
    /// a [`LogOddsMap`], a [`crate::mapping::GpMap`] or an [`OwnMap`].
    pub fn new(own: impl Into<OwnMap>) -> Self {
        let own = own.into();
        let n = own.raw().len();
        let gp = own.as_gp().map(|g| {
            let (gside, _) = g.gp_geometry();
            GpFused {
                mu: vec![0.0; gside * gside],
                var_bits: vec![0; gside * gside],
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
            pending_tiles: BTreeSet::new(),
            rebox: false,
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
    /// [`crate::mapping::GpMap::integrate_scan`]).
    pub fn integrate_scan(&mut self, pose_odom: Pose2, scan: &Scan) {
        self.own.integrate_scan(pose_odom, scan);
    }

    /// Stores a neighbour's tile if valid, newer than the stored one and inside the area a
    /// map of the own extent can cover in the sender's frame (which bounds the memory a
    /// hostile sender can make us hold). Returns whether it was stored.
    pub fn insert_neighbour_tile(&mut self, robot: u32, tile: &Tile) -> bool {
        self.insert_neighbour_tile_checked(robot, tile) == Inserted::Stored
    }

    /// [`Self::insert_neighbour_tile`], saying why a tile was not stored (a delta tile whose
    /// base this map does not hold is [`Inserted::BaseMissing`]; outside the area,
    /// [`Inserted::Invalid`]).
    pub fn insert_neighbour_tile_checked(&mut self, robot: u32, tile: &Tile) -> Inserted {
        let b = self.own.bounds();
        let (t0, _) = LogOddsMap::tile_of(b.min_gx, b.min_gy);
        let (t1, _) = LogOddsMap::tile_of(b.max_gx, b.max_gy);
        if tile.tx < t0 || tile.tx > t1 || tile.ty < t0 || tile.ty > t1 {
            return Inserted::Invalid;
        }
        let nb = self.neighbours.entry(robot).or_default();
        let inserted = nb.store.insert_checked(tile);
        if inserted != Inserted::Stored {
            return inserted;
        }
        if let Some(t) = nb.transform {
            if let Some(r) = placed_tile_rect(&t, tile.tx, tile.ty) {
                self.pending.push(r);
                nb.covers.extend(rect_tiles(&r, &b));
            }
        }
        Inserted::Stored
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
        let bounds = self.own.bounds();
        let nb = self.neighbours.entry(robot).or_default();
        if nb.transform != Some(odom_self_from_odom_j) || nb.confidence != confidence {
            let old = std::mem::take(&mut nb.covers);
            nb.transform = Some(odom_self_from_odom_j);
            nb.inverse = Some(odom_self_from_odom_j.inverse());
            nb.confidence = confidence;
            nb.covers = cover_of(&odom_self_from_odom_j, &nb.store, &bounds);
            self.pending_tiles.extend(old);
            self.pending_tiles.extend(nb.covers.iter().copied());
            self.rebox = true;
        }
        true
    }

    /// Stops placing a neighbour's tiles (its frame is no longer known well enough); the
    /// tiles stay stored for when it is.
    pub fn clear_neighbour_transform(&mut self, robot: u32) {
        if let Some(nb) = self.neighbours.get_mut(&robot) {
            if nb.transform.take().is_some() {
                nb.inverse = None;
                self.pending_tiles.append(&mut nb.covers);
                self.rebox = true;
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
        Some((g.mu[i], g.var(i)))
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
        if let Some(mut nb) = self.neighbours.remove(&robot) {
            self.pending_tiles.append(&mut nb.covers);
            self.rebox = true;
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

    /// The cheap per-tick part of [`Self::refresh`] (issue 15): re-fuses now only the own
    /// tiles dirtied by scans that no placed neighbour covers (there the fused tile is the
    /// own tile, a copy); every other piece of work — own tiles other sources share, newly
    /// arrived neighbour tiles, re-placements — waits for the next [`Self::refresh`]. A tile
    /// in lidar range is dirtied by nearly every scan and a neighbour's tiles arrive every
    /// share period, so waiting merges many re-fusions of the same tile into one, and each
    /// multi-source re-fusion costs one EM mixture over all its sources. A full refresh
    /// gives exactly what refreshing every tick would have given (fusion is a function of
    /// the current sources per tile), so planning, which refreshes first, sees the same map.
    pub fn refresh_local(&mut self) {
        if self.full {
            return;
        }
        let mut now = Vec::new();
        for t in self.own.take_fuse_dirty() {
            if self.covered_by_neighbour(t) {
                self.pending_tiles.insert(t);
            } else {
                now.push(t);
            }
        }
        if self.gp.is_some() {
            self.refresh_gp_tiles(now);
        } else {
            for (tx, ty) in now {
                self.recompute(tile_rect(tx, ty));
            }
        }
    }

    /// Whether some placed neighbour's tiles land in own tile `t`.
    fn covered_by_neighbour(&self, t: (i32, i32)) -> bool {
        self.neighbours
            .values()
            .any(|n| n.inverse.is_some() && n.covers.contains(&t))
    }

    /// Work waiting for the next [`Self::refresh`]: own tiles and neighbour-tile regions.
    pub fn pending_work(&self) -> (usize, usize) {
        (self.pending_tiles.len(), self.pending.len())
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
        let mut dirty: BTreeSet<(i32, i32)> = self.own.take_fuse_dirty().into_iter().collect();
        dirty.append(&mut self.pending_tiles);
        for (tx, ty) in dirty {
            self.recompute(tile_rect(tx, ty));
        }
        let pending = std::mem::take(&mut self.pending);
        for r in pending {
            self.recompute(r);
        }
        self.rebox_if_needed();
    }

    /// After a re-placement: the fused bounding box as a full recompute builds it (the own
    /// observed box, grown by every fused observed cell of the tiles placed neighbours
    /// cover), instead of a box that only ever grew.
    pub(super) fn rebox_if_needed(&mut self) {
        if !std::mem::take(&mut self.rebox) {
            return;
        }
        let mut bbox = self.own.observed_bbox();
        let covered: BTreeSet<(i32, i32)> = self
            .neighbours
            .values()
            .filter(|n| n.transform.is_some())
            .flat_map(|n| n.covers.iter().copied())
            .collect();
        let bounds = self.own.bounds();
        for (tx, ty) in covered {
            let Some(r) = tile_rect(tx, ty).intersect(&bounds) else {
                continue;
            };
            for gy in r.min_gy..=r.max_gy {
                for gx in r.min_gx..=r.max_gx {
                    let observed = self.own.index(gx, gy).is_some_and(|i| self.fused[i] != 0);
                    if observed {
                        match &mut bbox {
                            Some(b) => b.include(gx, gy),
                            None => bbox = Some(CellRect::point(gx, gy)),
                        }
                    }
                }
            }
        }
        self.fused_bbox = bbox;
    }

    fn full_recompute(&mut self) {
        self.full = false;
        self.rebox = false;
        self.pending.clear();
        self.pending_tiles.clear();
        self.own.take_fuse_dirty();
        copy_changed(&mut self.fused, self.own.raw());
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
        let placed: Vec<(&TileStore, PointTransform)> = self
            .neighbours
            .values()
            .filter_map(|n| n.inverse.map(|inv| (&n.store, inv.point_transform())))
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
                        let (xj, yj) = inv.apply(x, y);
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

/// `dst = src`, writing only the cells that differ (untouched pages stay unbacked).
fn copy_changed(dst: &mut [i8], src: &[i8]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        if *d != s {
            *d = s;
        }
    }
}

/// The own tiles (inside `bounds`) a cell rectangle touches.
fn rect_tiles(r: &CellRect, bounds: &CellRect) -> Vec<(i32, i32)> {
    let Some(r) = r.intersect(bounds) else {
        return Vec::new();
    };
    let (t0x, t0y) = LogOddsMap::tile_of(r.min_gx, r.min_gy);
    let (t1x, t1y) = LogOddsMap::tile_of(r.max_gx, r.max_gy);
    (t0y..=t1y)
        .flat_map(|ty| (t0x..=t1x).map(move |tx| (tx, ty)))
        .collect()
}

/// The own tiles a neighbour's stored tiles (log-odds or GP) land in under `self_from_j`.
fn cover_of(self_from_j: &Pose2, store: &TileStore, bounds: &CellRect) -> BTreeSet<(i32, i32)> {
    let keys: BTreeSet<(i32, i32)> = store.tiles.keys().chain(store.gp.keys()).copied().collect();
    keys.into_iter()
        .filter_map(|(tx, ty)| placed_tile_rect(self_from_j, tx, ty))
        .flat_map(|r| rect_tiles(&r, bounds))
        .collect()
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
