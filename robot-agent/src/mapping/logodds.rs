//! The robot's own log-odds occupancy grid (baseline `--mapping log-odds`).
//!
//! Storage is dense i8 quantised log-odds — exactly the [`TileEncoding::LogOddsI8`] cell
//! encoding (0 = never observed, observed cells never 0) — over a square of `extent_m`
//! centred on the odom origin. The square is a whole number of tiles and the origin lies on
//! a tile corner, so a tile is a strided copy of the grid.
//!
//! The inverse sensor model works directly in the quantised domain: every observation adds a
//! fixed step (free [`FREE_STEP`], occupied [`OCC_STEP`]) and the result saturates at
//! ±[`CLAMP_Q`]. Saturation keeps the map able to change its mind (a door opening, a robot
//! passing through) within a few scans.

use ipc_types::frames::Pose2;
use ipc_types::scan::{BeamKind, Scan};
use ipc_types::tiles::{split_cell, Tile, TileEncoding, CELL_M, TILE_AREA, TILE_CELLS};

use super::CellRect;

/// Quantised log-odds added to a cell a beam passes through (≈ −0.375 nats at scale 16).
pub const FREE_STEP: i8 = -6;
/// Quantised log-odds added to a beam's hit cell (≈ +0.875 nats): one hit makes a cell
/// occupied (≥ [`ipc_types::tiles::LOGODDS_OCCUPIED_Q`]), two misses make it free.
pub const OCC_STEP: i8 = 14;
/// A return is marked this far behind its measured range (half a cell): a lidar range
/// ends on the wall's surface, which is a cell boundary, and `floor` of a point on a boundary
/// picks the wall cell only when the beam travels in +x / +y — without the nudge, walls
/// seen from their positive side would be mapped one cell towards the robot and the map
/// (and a scan matcher using it) would be biased by half a cell.
pub const HIT_NUDGE_M: f64 = CELL_M * 0.5;
/// Saturation bound of a cell of the own map.
pub const CLAMP_Q: i8 = 100;
/// Default side of the own map's square (metres).
pub const DEFAULT_EXTENT_M: f64 = 64.0;

/// Counters of what `integrate_scan` did, for status reporting.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ScanStats {
    /// Scans integrated.
    pub integrated: u64,
    /// Scans ignored because the pose was non-finite or nonsensical.
    pub ignored_invalid: u64,
    /// Scans ignored because the robot stood outside the grid.
    pub ignored_outside: u64,
}

/// The own occupancy grid. See the module docs.
#[derive(Debug, Clone)]
pub struct LogOddsMap {
    extent_m: f64,
    /// Cells per side (a multiple of `2 * TILE_CELLS`).
    side: usize,
    /// Global index of the grid's first cell on both axes (`-side / 2`).
    min_g: i64,
    /// Tiles per side and the global index of the first tile.
    tiles_side: usize,
    min_t: i32,
    cells: Vec<i8>,
    /// Cells updated by the current scan, one bit each (a cell is updated at most once per
    /// scan), and the words of it that are set, cleared when the next scan starts. A bit per
    /// cell, not a 16-bit stamp: the stamps were two thirds of the grid's memory, and the
    /// particle filter's scan map is the agent's largest structure (issue 15).
    seen: Vec<u64>,
    seen_words: Vec<u32>,
    /// Tiles changed since the last `take_dirty_tiles` (sharing channel).
    dirty_share: Vec<bool>,
    /// Tiles changed since the last `take_fuse_dirty` (team-map channel).
    dirty_fuse: Vec<bool>,
    observed: usize,
    bbox: Option<CellRect>,
    stats: ScanStats,
}

impl Default for LogOddsMap {
    fn default() -> Self {
        Self::new(DEFAULT_EXTENT_M)
    }
}

impl LogOddsMap {
    /// A map covering at least `extent_m` × `extent_m` around the odom origin (rounded up to
    /// whole tiles; non-finite or non-positive extents fall back to the default, and the side
    /// is capped at 512 m so a typo cannot allocate gigabytes).
    pub fn new(extent_m: f64) -> Self {
        let extent_m = if extent_m.is_finite() && extent_m > 0.0 {
            extent_m.min(512.0)
        } else {
            DEFAULT_EXTENT_M
        };
        let pair = 2 * TILE_CELLS;
        let cells_needed = (extent_m / CELL_M).ceil() as usize;
        let side = cells_needed.div_ceil(pair).max(1) * pair;
        let tiles_side = side / TILE_CELLS;
        Self {
            extent_m: side as f64 * CELL_M,
            side,
            min_g: -(side as i64 / 2),
            tiles_side,
            min_t: -(tiles_side as i32 / 2),
            cells: vec![0; side * side],
            seen: vec![0; (side * side).div_ceil(64)],
            seen_words: Vec::new(),
            dirty_share: vec![false; tiles_side * tiles_side],
            dirty_fuse: vec![false; tiles_side * tiles_side],
            observed: 0,
            bbox: None,
            stats: ScanStats::default(),
        }
    }

    /// Side of the covered square in metres (after rounding to whole tiles).
    pub fn extent_m(&self) -> f64 {
        self.extent_m
    }

    /// The rectangle of global cells the grid covers.
    pub fn bounds(&self) -> CellRect {
        let max = self.min_g + self.side as i64 - 1;
        CellRect {
            min_gx: self.min_g,
            min_gy: self.min_g,
            max_gx: max,
            max_gy: max,
        }
    }

    /// Index into the dense storage, `None` outside the grid.
    #[inline]
    pub(crate) fn index(&self, gx: i64, gy: i64) -> Option<usize> {
        let lx = gx.checked_sub(self.min_g)?;
        let ly = gy.checked_sub(self.min_g)?;
        if lx < 0 || ly < 0 || lx >= self.side as i64 || ly >= self.side as i64 {
            return None;
        }
        Some(ly as usize * self.side + lx as usize)
    }

    /// Dense cell storage, row-major from [`Self::bounds`]' minimum corner.
    pub(crate) fn raw(&self) -> &[i8] {
        &self.cells
    }

    /// Quantised log-odds of a global cell (0 = unknown or outside the grid).
    pub fn cell(&self, gx: i64, gy: i64) -> i8 {
        self.index(gx, gy).map_or(0, |i| self.cells[i])
    }

    /// Number of observed (non-zero) cells.
    pub fn observed_cells(&self) -> usize {
        self.observed
    }

    /// Inclusive bounding box of the observed cells, `None` while nothing is observed.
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

    /// Marks the tile of a dense index dirty on both channels.
    #[inline]
    fn mark_dirty_index(&mut self, i: usize) {
        let tx = (i % self.side) / TILE_CELLS;
        let ty = (i / self.side) / TILE_CELLS;
        let slot = ty * self.tiles_side + tx;
        self.dirty_share[slot] = true;
        self.dirty_fuse[slot] = true;
    }

    /// Applies one observation step to a cell (at most once per scan).
    #[inline]
    fn update(&mut self, i: usize, step: i8) {
        let (word, bit) = (i / 64, 1u64 << (i % 64));
        if self.seen[word] & bit != 0 {
            return;
        }
        if self.seen[word] == 0 {
            self.seen_words.push(word as u32);
        }
        self.seen[word] |= bit;
        let old = self.cells[i];
        let mut new = (old as i16 + step as i16).clamp(-(CLAMP_Q as i16), CLAMP_Q as i16) as i8;
        if new == 0 {
            // Observed cells are never 0 in the encoding: keep the sign of the evidence.
            new = step.signum();
        }
        if new != old {
            self.cells[i] = new;
            if old == 0 {
                self.observed += 1;
                let (gx, gy) = self.global_of(i);
                match &mut self.bbox {
                    Some(b) => b.include(gx, gy),
                    None => self.bbox = Some(CellRect::point(gx, gy)),
                }
            }
            self.mark_dirty_index(i);
        }
    }

    fn global_of(&self, i: usize) -> (i64, i64) {
        (
            self.min_g + (i % self.side) as i64,
            self.min_g + (i / self.side) as i64,
        )
    }

    /// Starts a scan: no cell has been updated by it yet.
    fn next_stamp(&mut self) {
        for w in self.seen_words.drain(..) {
            self.seen[w as usize] = 0;
        }
    }

    /// Integrates one lidar scan taken at `pose_odom` (the sensor sits at the robot centre).
    ///
    /// Beam `i` points at `angle_min + i·increment` in the robot frame. A return at range `r`
    /// frees the cells from the robot cell up to (excluding) the hit cell and marks the hit
    /// cell occupied; a "no return" (> `range_max`, ∞ or NaN) frees cells up to `range_max`.
    /// Hits are applied before misses, so a beam grazing a wall cell another beam hit in the
    /// same scan does not erase it. Negative ranges are skipped; beams leaving the grid are
    /// clipped. A non-finite pose or a robot outside the grid makes the scan ignored
    /// (counted in [`Self::stats`]); the header was validated by [`Scan::new`].
    pub fn integrate_scan(&mut self, pose_odom: Pose2, scan: &Scan) {
        if !pose_odom.is_finite() {
            self.stats.ignored_invalid += 1;
            return;
        }
        // No beam can usefully be longer than the grid's diagonal.
        let rmax = scan.range_max_m().min(self.extent_m * 1.5);
        let Some((rgx, rgy)) = super::cell_of(pose_odom.x_m, pose_odom.y_m) else {
            self.stats.ignored_invalid += 1;
            return;
        };
        if self.index(rgx, rgy).is_none() {
            self.stats.ignored_outside += 1;
            return;
        }
        self.next_stamp();
        // Local continuous cell coordinates of the sensor.
        let ox = pose_odom.x_m / CELL_M - self.min_g as f64;
        let oy = pose_odom.y_m / CELL_M - self.min_g as f64;
        let side = self.side as i64;

        // Each beam's direction once for both passes (the same `sin_cos` of the same angle:
        // the passes see the same numbers as when each computed its own).
        let mut trig: Vec<Option<(f64, f64)>> = Vec::with_capacity(scan.len());
        // Pass 1: hits.
        for b in scan.beams() {
            let kind = b.classify(rmax);
            let sc = (!matches!(kind, BeamKind::Invalid))
                .then(|| b.heading_rad(pose_odom.yaw_rad).sin_cos());
            trig.push(sc);
            let (BeamKind::Hit(r), Some((s, c))) = (kind, sc) else {
                continue;
            };
            let rh = r + HIT_NUDGE_M;
            let ex = (ox + c * rh / CELL_M).floor();
            let ey = (oy + s * rh / CELL_M).floor();
            if ex >= 0.0 && ey >= 0.0 && ex < side as f64 && ey < side as f64 {
                let idx = ey as usize * self.side + ex as usize;
                self.update(idx, OCC_STEP);
            }
        }
        // Pass 2: misses along every beam.
        for (b, sc) in scan.beams().zip(&trig) {
            let (len, hit) = match b.classify(rmax) {
                BeamKind::NoReturn => (rmax, false),
                BeamKind::Hit(r) => (r + HIT_NUDGE_M, true),
                BeamKind::Invalid => continue,
            };
            let Some((s, c)) = *sc else {
                continue;
            };
            let x1 = ox + c * len / CELL_M;
            let y1 = oy + s * len / CELL_M;
            self.trace_free(ox, oy, x1, y1, !hit);
        }
        self.stats.integrated += 1;
    }

    /// Amanatides–Woo traversal from `(x0, y0)` to `(x1, y1)` (local cell units), applying a
    /// free update to every cell before the end cell, and to the end cell too when
    /// `include_end`. Stops at the grid border (the start is inside the grid).
    fn trace_free(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, include_end: bool) {
        let side = self.side as i64;
        let mut ix = x0.floor() as i64;
        let mut iy = y0.floor() as i64;
        let ex = x1.floor() as i64;
        let ey = y1.floor() as i64;
        let dx = x1 - x0;
        let dy = y1 - y0;
        let sx: i64 = if dx > 0.0 {
            1
        } else if dx < 0.0 {
            -1
        } else {
            0
        };
        let sy: i64 = if dy > 0.0 {
            1
        } else if dy < 0.0 {
            -1
        } else {
            0
        };
        let tdx = if sx != 0 {
            1.0 / dx.abs()
        } else {
            f64::INFINITY
        };
        let tdy = if sy != 0 {
            1.0 / dy.abs()
        } else {
            f64::INFINITY
        };
        let mut tmx = match sx {
            1 => (ix as f64 + 1.0 - x0) * tdx,
            -1 => (x0 - ix as f64) * tdx,
            _ => f64::INFINITY,
        };
        let mut tmy = match sy {
            1 => (iy as f64 + 1.0 - y0) * tdy,
            -1 => (y0 - iy as f64) * tdy,
            _ => f64::INFINITY,
        };
        // Exactly this many steps lead from the start cell to the end cell.
        let steps = (ex - ix).abs() + (ey - iy).abs();
        for _ in 0..steps {
            if ix < 0 || iy < 0 || ix >= side || iy >= side {
                return;
            }
            self.update(iy as usize * self.side + ix as usize, FREE_STEP);
            // Never overshoot an axis that already reached its end index (float ties).
            let step_x = if ix == ex {
                false
            } else if iy == ey {
                true
            } else {
                tmx < tmy
            };
            if step_x {
                ix += sx;
                tmx += tdx;
            } else {
                iy += sy;
                tmy += tdy;
            }
        }
        if include_end && ix >= 0 && iy >= 0 && ix < side && iy < side {
            self.update(iy as usize * self.side + ix as usize, FREE_STEP);
        }
    }

    /// Tiles changed since the last call (sorted by `(tx, ty)`), for sharing.
    pub fn take_dirty_tiles(&mut self) -> Vec<(i32, i32)> {
        super::drain_dirty(&mut self.dirty_share, self.min_t, self.tiles_side)
    }

    /// Tiles changed since the last call, for the team-map fusion (independent of the
    /// sharing channel so the node and the team map never steal each other's updates).
    pub(crate) fn take_fuse_dirty(&mut self) -> Vec<(i32, i32)> {
        super::drain_dirty(&mut self.dirty_fuse, self.min_t, self.tiles_side)
    }

    /// The tile `(tx, ty)` in the shared encoding with the caller's `version`; `None` outside
    /// the grid. An in-grid tile is returned even when it holds no observation.
    pub fn tile(&self, tx: i32, ty: i32, version: u64) -> Option<Tile> {
        self.tile_slot(tx, ty)?;
        let gx0 = tx as i64 * TILE_CELLS as i64;
        let gy0 = ty as i64 * TILE_CELLS as i64;
        let mut data = Vec::with_capacity(TILE_AREA);
        for cy in 0..TILE_CELLS as i64 {
            let i = self.index(gx0, gy0 + cy)?;
            data.extend(self.cells[i..i + TILE_CELLS].iter().map(|&v| v as u8));
        }
        Some(Tile {
            tx,
            ty,
            version,
            encoding: TileEncoding::LogOddsI8 as u8,
            data,
        })
    }

    /// Every tile holding at least one observed cell, sorted by `(ty, tx)` (row-major).
    pub fn all_tiles(&self, version: u64) -> Vec<Tile> {
        let mut out = Vec::new();
        for ty in 0..self.tiles_side {
            for tx in 0..self.tiles_side {
                let (gtx, gty) = self.slot_tile(ty * self.tiles_side + tx);
                let base = ty * TILE_CELLS * self.side + tx * TILE_CELLS;
                let any = (0..TILE_CELLS).any(|cy| {
                    let i = base + cy * self.side;
                    self.cells[i..i + TILE_CELLS].iter().any(|&v| v != 0)
                });
                if any {
                    if let Some(t) = self.tile(gtx, gty, version) {
                        out.push(t);
                    }
                }
            }
        }
        out
    }

    /// Overwrites a tile from a checkpoint. Returns false (and changes nothing) for an
    /// invalid tile or one outside the grid. The restored tile is marked dirty.
    pub fn restore_tile(&mut self, tile: &Tile) -> bool {
        if tile.validate() != Ok(TileEncoding::LogOddsI8)
            || self.tile_slot(tile.tx, tile.ty).is_none()
        {
            return false;
        }
        let gx0 = tile.tx as i64 * TILE_CELLS as i64;
        let gy0 = tile.ty as i64 * TILE_CELLS as i64;
        for cy in 0..TILE_CELLS {
            for cx in 0..TILE_CELLS {
                let gx = gx0 + cx as i64;
                let gy = gy0 + cy as i64;
                let Some(i) = self.index(gx, gy) else {
                    continue;
                };
                let new = (tile.data[cy * TILE_CELLS + cx] as i8).clamp(-CLAMP_Q, CLAMP_Q);
                let old = self.cells[i];
                if old != 0 && new == 0 {
                    self.observed -= 1;
                } else if old == 0 && new != 0 {
                    self.observed += 1;
                }
                if new != 0 {
                    match &mut self.bbox {
                        Some(b) => b.include(gx, gy),
                        None => self.bbox = Some(CellRect::point(gx, gy)),
                    }
                }
                self.cells[i] = new;
            }
        }
        if let Some(slot) = self.tile_slot(tile.tx, tile.ty) {
            self.dirty_share[slot] = true;
            self.dirty_fuse[slot] = true;
        }
        true
    }

    /// Test helper: sets a cell's value directly, keeping counters and dirty flags right.
    #[cfg(test)]
    pub(crate) fn set_cell(&mut self, gx: i64, gy: i64, v: i8) {
        let Some(i) = self.index(gx, gy) else {
            return;
        };
        let old = self.cells[i];
        if old == 0 && v != 0 {
            self.observed += 1;
            match &mut self.bbox {
                Some(b) => b.include(gx, gy),
                None => self.bbox = Some(CellRect::point(gx, gy)),
            }
        } else if old != 0 && v == 0 {
            self.observed -= 1;
        }
        self.cells[i] = v;
        self.mark_dirty_index(i);
    }

    /// Tile index `(tx, ty)` containing a global cell.
    pub fn tile_of(gx: i64, gy: i64) -> (i32, i32) {
        (split_cell(gx).0, split_cell(gy).0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::msg::ScanHeader;
    use ipc_types::tiles::LOGODDS_OCCUPIED_Q;

    /// Integrates a scan whose header the test knows to be valid.
    fn integrate(m: &mut LogOddsMap, pose: Pose2, h: &ScanHeader, ranges: &[f32]) {
        m.integrate_scan(pose, &Scan::new(h, ranges).expect("valid test header"));
    }

    fn header(beams: u32) -> ScanHeader {
        ScanHeader {
            beams,
            angle_min_rad: -std::f32::consts::FRAC_PI_2,
            angle_increment_rad: if beams > 1 {
                std::f32::consts::PI / (beams - 1) as f32
            } else {
                0.0
            },
            range_max_m: 5.0,
            ..Default::default()
        }
    }

    #[test]
    fn single_beam_frees_then_hits() {
        let mut m = LogOddsMap::new(16.0);
        let h = ScanHeader {
            beams: 1,
            angle_min_rad: 0.0,
            angle_increment_rad: 0.0,
            range_max_m: 5.0,
            ..Default::default()
        };
        // The return ends on the wall's surface x = 1.0 (the boundary of cell 20).
        integrate(&mut m, Pose2::new(0.02, 0.025, 0.0), &h, &[0.98]);
        // Cells 0..19 free, cell 20 (x = 1.0..1.05) occupied.
        for gx in 0..20 {
            assert_eq!(m.cell(gx, 0), FREE_STEP, "gx {gx}");
        }
        assert_eq!(m.cell(20, 0), OCC_STEP);
        assert!(m.cell(20, 0) >= LOGODDS_OCCUPIED_Q);
        assert_eq!(m.cell(21, 0), 0);
        assert_eq!(m.observed_cells(), 21);
        let b = m.observed_bbox().unwrap();
        assert_eq!((b.min_gx, b.max_gx, b.min_gy, b.max_gy), (0, 20, 0, 0));
        // The same wall cell seen from its other side (surface x = 1.05, beam towards −x)
        // is the same cell, not the free one in front of it.
        let mut m = LogOddsMap::new(16.0);
        integrate(
            &mut m,
            Pose2::new(2.02, 0.025, std::f64::consts::PI),
            &h,
            &[0.97],
        );
        assert_eq!(m.cell(20, 0), OCC_STEP);
        assert_eq!(m.cell(21, 0), FREE_STEP);
    }

    #[test]
    fn no_return_clears_to_range_max_and_saturates() {
        let mut m = LogOddsMap::new(16.0);
        let h = header(1500);
        let ranges = vec![f32::INFINITY; 1500];
        for _ in 0..100 {
            integrate(&mut m, Pose2::new(0.0, 0.0, 0.0), &h, &ranges);
        }
        assert_eq!(m.cell(0, 0), -CLAMP_Q);
        assert_eq!(m.cell(90, 0), -CLAMP_Q);
        assert_eq!(m.cell(-10, 0), 0, "behind the robot stays unknown");
        // Once per scan: the robot cell moved exactly 100 steps worth (saturated).
        assert!(m.observed_cells() > 10_000);
    }

    #[test]
    fn per_scan_dedupe() {
        let mut m = LogOddsMap::new(16.0);
        let h = header(1500);
        integrate(&mut m, Pose2::IDENTITY, &h, &vec![3.0; 1500]);
        assert_eq!(m.cell(0, 0), FREE_STEP);
        assert_eq!(m.cell(2, 1), FREE_STEP);
    }

    #[test]
    fn hostile_input_never_panics() {
        let mut m = LogOddsMap::new(8.0);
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
    }

    #[test]
    fn tiles_round_trip_and_dirty() {
        let mut m = LogOddsMap::new(16.0);
        let h = header(181);
        integrate(&mut m, Pose2::new(-0.3, 0.2, 0.4), &h, &vec![2.0; 181]);
        let dirty = m.take_dirty_tiles();
        assert!(!dirty.is_empty());
        assert!(dirty.windows(2).all(|w| w[0] < w[1]));
        assert!(m.take_dirty_tiles().is_empty());
        let tiles = m.all_tiles(7);
        assert_eq!(tiles.len(), dirty.len());
        let mut r = LogOddsMap::new(16.0);
        for t in &tiles {
            assert_eq!(t.version, 7);
            assert!(t.validate().is_ok());
            assert!(r.restore_tile(t));
        }
        assert_eq!(r.observed_cells(), m.observed_cells());
        assert_eq!(r.observed_bbox(), m.observed_bbox());
        assert_eq!(r.raw(), m.raw());
        // Hostile tiles are refused.
        let mut bad = tiles[0].clone();
        bad.tx = i32::MAX;
        assert!(!r.restore_tile(&bad));
        bad = tiles[0].clone();
        bad.data.pop();
        assert!(!r.restore_tile(&bad));
        assert!(m.tile(1000, 0, 0).is_none());
    }
}
