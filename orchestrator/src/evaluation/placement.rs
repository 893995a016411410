//! Agents' maps placed in `world` (DESIGN §4): each map is looked up through its agent's
//! true start pose (`world_from_odom_i = starts[i]`) and nothing else, so drift shows.
//! Metrics and map images read maps through here.

use ipc_types::tiles::{TileStore, CELL_M, TILE_CELLS};
use ipc_types::Pose2;

use crate::evaluation::record::RunRecord;

/// Largest tile-index bounding box (in tiles) a [`TileLookup`] builds a dense table for;
/// beyond it (a wildly drifted map), lookups fall back to the store's tree.
const MAX_DENSE_TILES: usize = 1 << 20;

/// Fast cell lookup in a [`TileStore`]: a dense table of tile slices over the store's tile
/// bounding box, so a lookup is two shifts and an index instead of a tree search.
pub(crate) struct TileLookup<'a> {
    store: &'a TileStore,
    tx0: i64,
    ty0: i64,
    ntx: i64,
    nty: i64,
    /// Empty when the bounding box is too large (fallback to `store.cell`).
    table: Vec<Option<&'a [i8]>>,
}

impl<'a> TileLookup<'a> {
    pub(crate) fn new(store: &'a TileStore) -> Self {
        let mut lookup = TileLookup {
            store,
            tx0: 0,
            ty0: 0,
            ntx: 0,
            nty: 0,
            table: Vec::new(),
        };
        let mut keys = store.tiles.keys();
        let Some(&(x, y)) = keys.next() else {
            return lookup;
        };
        let (mut tx_min, mut tx_max, mut ty_min, mut ty_max) = (x, x, y, y);
        for &(tx, ty) in keys {
            tx_min = tx_min.min(tx);
            tx_max = tx_max.max(tx);
            ty_min = ty_min.min(ty);
            ty_max = ty_max.max(ty);
        }
        let ntx = tx_max as i64 - tx_min as i64 + 1;
        let nty = ty_max as i64 - ty_min as i64 + 1;
        lookup.tx0 = tx_min as i64;
        lookup.ty0 = ty_min as i64;
        lookup.ntx = ntx;
        lookup.nty = nty;
        if (ntx as u128) * (nty as u128) <= MAX_DENSE_TILES as u128 {
            let mut table = vec![None; (ntx * nty) as usize];
            for (&(tx, ty), (_, cells)) in &store.tiles {
                if cells.len() == TILE_CELLS * TILE_CELLS {
                    let i = (ty as i64 - lookup.ty0) * ntx + (tx as i64 - lookup.tx0);
                    table[i as usize] = Some(cells.as_slice());
                }
            }
            lookup.table = table;
        }
        lookup
    }

    /// Quantised log-odds at a global cell of the store's frame (0 = unknown).
    #[inline]
    pub(crate) fn cell(&self, gx: i64, gy: i64) -> i8 {
        if self.table.is_empty() {
            if self.ntx == 0 {
                return 0;
            }
            return self.store.cell(gx, gy);
        }
        let t = TILE_CELLS as i64;
        let ix = gx.div_euclid(t) - self.tx0;
        let iy = gy.div_euclid(t) - self.ty0;
        if ix < 0 || iy < 0 || ix >= self.ntx || iy >= self.nty {
            return 0;
        }
        match self.table[(iy * self.ntx + ix) as usize] {
            Some(cells) => {
                cells[gy.rem_euclid(t) as usize * TILE_CELLS + gx.rem_euclid(t) as usize]
            }
            None => 0,
        }
    }

    /// Quantised log-odds at a metric point of the store's frame (same cell rule as
    /// [`TileStore::at`]).
    #[inline]
    pub(crate) fn at(&self, x_m: f64, y_m: f64) -> i8 {
        if !(x_m.is_finite() && y_m.is_finite()) {
            return 0;
        }
        self.cell((x_m / CELL_M).floor() as i64, (y_m / CELL_M).floor() as i64)
    }
}

/// An agent's map placed in `world`: lookups by world point.
pub(crate) struct PlacedMap<'a> {
    lookup: TileLookup<'a>,
    /// `odom_from_world` as (tx, ty, cos, sin), evaluated exactly like
    /// [`Pose2::transform_point`].
    tx: f64,
    ty: f64,
    c: f64,
    s: f64,
    valid: bool,
}

impl<'a> PlacedMap<'a> {
    /// `world_from_odom` is the agent's true start pose.
    pub(crate) fn new(map: &'a TileStore, world_from_odom: Pose2) -> Self {
        let odom_from_world = world_from_odom.inverse();
        let (s, c) = odom_from_world.yaw_rad.sin_cos();
        PlacedMap {
            lookup: TileLookup::new(map),
            tx: odom_from_world.x_m,
            ty: odom_from_world.y_m,
            c,
            s,
            valid: world_from_odom.is_finite(),
        }
    }

    /// Quantised log-odds at a world point (0 = unknown).
    #[inline]
    pub(crate) fn at_world(&self, x_m: f64, y_m: f64) -> i8 {
        if !self.valid {
            return 0;
        }
        let ox = self.tx + self.c * x_m - self.s * y_m;
        let oy = self.ty + self.s * x_m + self.c * y_m;
        self.lookup.at(ox, oy)
    }
}

/// The true start pose of agent `id` (the origin of its `odom` frame), if known and finite.
pub fn start_of(record: &RunRecord, id: usize) -> Option<Pose2> {
    record.starts.get(id).copied().filter(Pose2::is_finite)
}

/// Every agent's map with its `world_from_odom`, skipping agents whose start is unknown.
pub fn placed_maps(record: &RunRecord) -> Vec<(&TileStore, Pose2)> {
    record
        .agents
        .iter()
        .filter_map(|a| start_of(record, a.id).map(|s| (&a.map, s)))
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::fixtures::store_with;

    #[test]
    fn coverage_handles_sparse_far_tiles() {
        // Tiles far apart: the lookup falls back to the tree and stays correct.
        let store = store_with(&[(0, 0), (40_000_000, 40_000_000)], 5);
        let lookup = TileLookup::new(&store);
        assert!(lookup.table.is_empty());
        assert_eq!(lookup.cell(0, 0), 5);
        assert_eq!(lookup.cell(40_000_000, 40_000_000), 5);
        assert_eq!(lookup.cell(1, 0), 0);
        let empty = TileStore::default();
        assert_eq!(TileLookup::new(&empty).cell(0, 0), 0);
    }
}
