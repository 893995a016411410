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

use std::collections::BTreeMap;

use ipc_types::frames::Pose2;
use ipc_types::msg::ScanHeader;
use ipc_types::tiles::{Tile, TileStore, CELL_M, TILE_CELLS};

use super::{cell_center, CellRect, LogOddsMap};

#[derive(Debug, Clone, Default)]
struct Neighbour {
    store: TileStore,
    /// `odom_self_from_odom_j`; tiles of a neighbour without one are kept but not fused.
    transform: Option<Pose2>,
    /// `odom_j_from_odom_self`, cached.
    inverse: Option<Pose2>,
}

/// Own map + neighbours' tiles, fused into one grid in the own `odom` frame.
#[derive(Debug, Clone)]
pub struct TeamMap {
    own: LogOddsMap,
    neighbours: BTreeMap<u32, Neighbour>,
    fused: Vec<i8>,
    fused_observed: usize,
    fused_bbox: Option<CellRect>,
    /// Own-frame regions to recompute on the next refresh (neighbour tiles).
    pending: Vec<CellRect>,
    /// A transform changed or a neighbour was forgotten: recompute everything.
    full: bool,
}

impl Default for TeamMap {
    fn default() -> Self {
        Self::new(LogOddsMap::default())
    }
}

impl TeamMap {
    /// A team map around an own map (which may already hold data, e.g. from a checkpoint).
    pub fn new(own: LogOddsMap) -> Self {
        let n = own.raw().len();
        Self {
            own,
            neighbours: BTreeMap::new(),
            fused: vec![0; n],
            fused_observed: 0,
            fused_bbox: None,
            pending: Vec::new(),
            full: true,
        }
    }

    /// The own map.
    pub fn own(&self) -> &LogOddsMap {
        &self.own
    }

    /// The own map, mutable (restore from a checkpoint, take dirty tiles). Changes made through
    /// it reach the fused grid on the next [`Self::refresh`] via the own dirty tracking.
    pub fn own_mut(&mut self) -> &mut LogOddsMap {
        &mut self.own
    }

    /// Integrates a scan into the own map (see [`LogOddsMap::integrate_scan`]).
    pub fn integrate_scan(&mut self, pose_odom: Pose2, header: &ScanHeader, ranges: &[f32]) {
        self.own.integrate_scan(pose_odom, header, ranges);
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
        if !odom_self_from_odom_j.is_finite() {
            return false;
        }
        let nb = self.neighbours.entry(robot).or_default();
        if nb.transform != Some(odom_self_from_odom_j) {
            nb.transform = Some(odom_self_from_odom_j);
            nb.inverse = Some(odom_self_from_odom_j.inverse());
            if !nb.store.tiles.is_empty() {
                self.full = true;
            }
        }
        true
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
    use ipc_types::tiles::{TileEncoding, TILE_AREA};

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
        t.integrate_scan(Pose2::new(0.3, 0.1, 0.2), &scan_header(), &[2.0; 361]);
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
                &scan_header(),
                &[2.5; 361],
            );
            a.refresh();
        }
        let mut b = a.clone();
        b.full = true;
        b.refresh();
        assert_eq!(a.fused, b.fused);
        assert_eq!(a.explored_cells(), b.explored_cells());
    }
}
