//! Occupancy mapping (DESIGN §6.1–6.2): the baseline log-odds grid and SEAL's GP map.
//!
//! * [`logodds::LogOddsMap`]: the robot's own grid in its `odom` frame, stored directly in the
//!   shared tile encoding ([`ipc_types::tiles::TileEncoding::LogOddsI8`]) so sharing is a copy.
//! * [`gp::GpMap`]: the Gaussian-process exploration map (mean and variance per 0.1 m cell,
//!   [`ipc_types::tiles::TileEncoding::GpMeanVarU8`] tiles).
//! * [`own::OwnMap`]: either of the two behind one interface.
//! * [`team::TeamMap`]: the own map fused with neighbours' tiles placed by
//!   `odom_self_from_odom_j` (log-odds: sum; GP: the Eq. 7 mixture); everything downstream
//!   (frontiers, planner) reads the fused i8 grid.
//!
//! Cell addressing everywhere: global cell index `g = floor(x_m / CELL_M)` in the own `odom`
//! frame, the same convention as the tiles.

pub mod gp;
pub mod logodds;
pub mod own;
pub mod team;

pub use gp::{GpConfig, GpMap};
pub use logodds::LogOddsMap;
pub use own::OwnMap;
pub use team::{FusionConfig, TeamMap};

use ipc_types::tiles::CELL_M;

/// Global cell index of a metric point (`None` for non-finite or absurdly large input, so a
/// NaN pose can never alias cell 0 and a huge coordinate never overflows an index).
pub fn cell_of(x_m: f64, y_m: f64) -> Option<(i64, i64)> {
    // 1e12 cells is far beyond any grid; the bound keeps the float→int cast meaningful.
    const LIMIT: f64 = 1e12;
    let gx = (x_m / CELL_M).floor();
    let gy = (y_m / CELL_M).floor();
    if gx.is_finite() && gy.is_finite() && gx.abs() < LIMIT && gy.abs() < LIMIT {
        Some((gx as i64, gy as i64))
    } else {
        None
    }
}

/// Metric centre of a global cell.
pub fn cell_center(gx: i64, gy: i64) -> (f64, f64) {
    ((gx as f64 + 0.5) * CELL_M, (gy as f64 + 0.5) * CELL_M)
}

/// An inclusive rectangle of global cell indices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellRect {
    pub min_gx: i64,
    pub min_gy: i64,
    pub max_gx: i64,
    pub max_gy: i64,
}

impl CellRect {
    /// The rectangle covering one cell.
    pub fn point(gx: i64, gy: i64) -> CellRect {
        CellRect {
            min_gx: gx,
            min_gy: gy,
            max_gx: gx,
            max_gy: gy,
        }
    }

    /// Grows the rectangle to contain a cell.
    pub fn include(&mut self, gx: i64, gy: i64) {
        self.min_gx = self.min_gx.min(gx);
        self.min_gy = self.min_gy.min(gy);
        self.max_gx = self.max_gx.max(gx);
        self.max_gy = self.max_gy.max(gy);
    }

    /// Smallest rectangle containing both.
    pub fn union(&self, o: &CellRect) -> CellRect {
        CellRect {
            min_gx: self.min_gx.min(o.min_gx),
            min_gy: self.min_gy.min(o.min_gy),
            max_gx: self.max_gx.max(o.max_gx),
            max_gy: self.max_gy.max(o.max_gy),
        }
    }

    /// Intersection, `None` when empty.
    pub fn intersect(&self, o: &CellRect) -> Option<CellRect> {
        let r = CellRect {
            min_gx: self.min_gx.max(o.min_gx),
            min_gy: self.min_gy.max(o.min_gy),
            max_gx: self.max_gx.min(o.max_gx),
            max_gy: self.max_gy.min(o.max_gy),
        };
        (r.min_gx <= r.max_gx && r.min_gy <= r.max_gy).then_some(r)
    }

    /// The rectangle grown by `m` cells on every side.
    pub fn expand(&self, m: i64) -> CellRect {
        CellRect {
            min_gx: self.min_gx.saturating_sub(m),
            min_gy: self.min_gy.saturating_sub(m),
            max_gx: self.max_gx.saturating_add(m),
            max_gy: self.max_gy.saturating_add(m),
        }
    }

    /// Width in cells.
    pub fn width(&self) -> usize {
        (self.max_gx - self.min_gx + 1).max(0) as usize
    }

    /// Height in cells.
    pub fn height(&self) -> usize {
        (self.max_gy - self.min_gy + 1).max(0) as usize
    }

    /// Whether the cell lies inside.
    pub fn contains(&self, gx: i64, gy: i64) -> bool {
        gx >= self.min_gx && gx <= self.max_gx && gy >= self.min_gy && gy <= self.max_gy
    }
}

/// Clears a map's per-tile dirty flags and returns the tiles that were set, sorted (one
/// helper for both maps' two dirty channels: sharing and team-map fusion).
/// `min_t` is the grid's first tile index on both axes, `tiles_side` its tiles per side.
pub(crate) fn drain_dirty(flags: &mut [bool], min_t: i32, tiles_side: usize) -> Vec<(i32, i32)> {
    let mut out: Vec<(i32, i32)> = flags
        .iter_mut()
        .enumerate()
        .filter_map(|(slot, f)| std::mem::take(f).then(|| slot_tile(min_t, tiles_side, slot)))
        .collect();
    out.sort_unstable();
    out
}

/// Tile index of a slot of a square tile grid starting at tile `(min_t, min_t)`.
pub(crate) fn slot_tile(min_t: i32, tiles_side: usize, slot: usize) -> (i32, i32) {
    (
        min_t + (slot % tiles_side) as i32,
        min_t + (slot / tiles_side) as i32,
    )
}
