//! The robot's own map in either representation (`--mapping log-odds` or `gp`), behind one
//! interface so the node, the checkpoint and the team map never care which one runs.

use ipc_types::config::Mapping;
use ipc_types::frames::Pose2;
use ipc_types::scan::Scan;
use ipc_types::tiles::Tile;

use super::gp::GpMap;
use super::logodds::{LogOddsMap, ScanStats};
use super::CellRect;

/// The own map. Both variants expose the same i8 occupancy view per 0.05 m cell
/// (0 unknown, < 0 free, ≥ `LOGODDS_OCCUPIED_Q` occupied) and the same tile interface
/// (log-odds tiles are [`ipc_types::tiles::TileEncoding::LogOddsI8`], GP tiles
/// [`ipc_types::tiles::TileEncoding::GpMeanVarU8`]).
// One per robot, never in collections: the size difference does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum OwnMap {
    LogOdds(LogOddsMap),
    Gp(GpMap),
}

impl Default for OwnMap {
    fn default() -> Self {
        OwnMap::LogOdds(LogOddsMap::default())
    }
}

impl From<LogOddsMap> for OwnMap {
    fn from(m: LogOddsMap) -> Self {
        OwnMap::LogOdds(m)
    }
}

impl From<GpMap> for OwnMap {
    fn from(m: GpMap) -> Self {
        OwnMap::Gp(m)
    }
}

macro_rules! both {
    ($self:expr, $m:ident => $e:expr) => {
        match $self {
            OwnMap::LogOdds($m) => $e,
            OwnMap::Gp($m) => $e,
        }
    };
}

impl OwnMap {
    /// Which representation this is.
    pub fn mapping(&self) -> Mapping {
        match self {
            OwnMap::LogOdds(_) => Mapping::LogOdds,
            OwnMap::Gp(_) => Mapping::Gp,
        }
    }

    /// The log-odds map, if that is the representation.
    pub fn as_logodds(&self) -> Option<&LogOddsMap> {
        match self {
            OwnMap::LogOdds(m) => Some(m),
            OwnMap::Gp(_) => None,
        }
    }

    /// The GP map, if that is the representation.
    pub fn as_gp(&self) -> Option<&GpMap> {
        match self {
            OwnMap::Gp(m) => Some(m),
            OwnMap::LogOdds(_) => None,
        }
    }

    /// Integrates one lidar scan.
    pub fn integrate_scan(&mut self, pose_odom: Pose2, scan: &Scan) {
        both!(self, m => m.integrate_scan(pose_odom, scan))
    }

    /// Tiles changed since the last call (sorted), for sharing.
    pub fn take_dirty_tiles(&mut self) -> Vec<(i32, i32)> {
        both!(self, m => m.take_dirty_tiles())
    }

    pub(crate) fn take_fuse_dirty(&mut self) -> Vec<(i32, i32)> {
        both!(self, m => m.take_fuse_dirty())
    }

    /// One tile in the map's own encoding; `None` outside the grid.
    pub fn tile(&self, tx: i32, ty: i32, version: u64) -> Option<Tile> {
        both!(self, m => m.tile(tx, ty, version))
    }

    /// Every non-empty tile, row-major.
    pub fn all_tiles(&self, version: u64) -> Vec<Tile> {
        both!(self, m => m.all_tiles(version))
    }

    /// Restores a checkpointed tile of the map's own encoding (false for anything else).
    pub fn restore_tile(&mut self, tile: &Tile) -> bool {
        both!(self, m => m.restore_tile(tile))
    }

    /// i8 view of a global cell.
    pub fn cell(&self, gx: i64, gy: i64) -> i8 {
        both!(self, m => m.cell(gx, gy))
    }

    /// Explored cells (non-zero view).
    pub fn observed_cells(&self) -> usize {
        both!(self, m => m.observed_cells())
    }

    /// Bounding box of the explored cells.
    pub fn observed_bbox(&self) -> Option<CellRect> {
        both!(self, m => m.observed_bbox())
    }

    /// Scan counters.
    pub fn stats(&self) -> ScanStats {
        both!(self, m => m.stats())
    }

    /// Covered rectangle of global cells.
    pub fn bounds(&self) -> CellRect {
        both!(self, m => m.bounds())
    }

    /// Side of the covered square (m).
    pub fn extent_m(&self) -> f64 {
        both!(self, m => m.extent_m())
    }

    #[inline]
    pub(crate) fn index(&self, gx: i64, gy: i64) -> Option<usize> {
        both!(self, m => m.index(gx, gy))
    }

    pub(crate) fn raw(&self) -> &[i8] {
        both!(self, m => m.raw())
    }

    /// Test helper (see [`LogOddsMap::set_cell`]).
    #[cfg(test)]
    pub(crate) fn set_cell(&mut self, gx: i64, gy: i64, v: i8) {
        both!(self, m => m.set_cell(gx, gy, v))
    }
}
