//! Maps as `foxglove.Grid`: an agent's own or fused map (the i8 view of its tiles at
//! 0.05 m), its GP exploration belief (0.1 m) and the ground truth.
//!
//! Every grid carries its value field(s) and `red`, `green`, `blue`, `alpha` bytes, so the
//! 3D panel's "RGBA (separate fields)" colour mode draws it as a map with no setting to
//! make; unknown cells are transparent, so the agents' maps placed by their odom frames
//! overlay into the team map. A grid covers the bounding box of the tiles present (an
//! agent's map is sparse only where it has never been); its pose is the box's corner in
//! the map's frame, unrotated.
//!
//! Fields (offsets in bytes of one cell):
//! * own / fused map: `occupancy` INT8 @0 — the [`TileStore::cell`] value exactly
//!   (0 unknown, < 0 free, ≥ 10 occupied, 1‥9 uncertain) — then RGBA @1‥4;
//! * belief: `belief` UINT8 @0 (`b = 1 − σ²/σ²_prior`, ×255), `mean` UINT8 @1 (the tile's
//!   mean byte, `μ = q/127 − 1`), then RGBA @2‥5;
//! * ground truth: `solid` UINT8 @0 (1 solid), then RGBA @1‥4.

use foxglove::bytes::Bytes;
use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::{Grid, PackedElementField, Vector2};
use ipc_types::tiles::{
    TileStore, CELL_M, GP_CELL_M, GP_PRIOR_VAR_Q, GP_TILE_AREA, GP_TILE_CELLS, LOGODDS_OCCUPIED_Q,
    TILE_CELLS,
};
use ipc_types::Pose2;

use super::{at, stamp};
use crate::recording::sample::WorldGrid;

/// Value field of an own or fused map grid.
pub const OCCUPANCY: &str = "occupancy";
/// Value field of a belief grid.
pub const BELIEF: &str = "belief";
/// Second field of a belief grid.
pub const MEAN: &str = "mean";
/// Value field of the ground-truth grid.
pub const SOLID: &str = "solid";

/// Largest grid written (cells): a map whose tiles spread wider (a wildly drifted
/// estimate) is not drawn rather than allocating without bound.
pub const MAX_GRID_CELLS: usize = 1 << 22;

/// Colour of a map cell's i8 view value.
pub fn occupancy_rgba(v: i8) -> [u8; 4] {
    if v == 0 {
        [0, 0, 0, 0]
    } else if v >= LOGODDS_OCCUPIED_Q {
        [20, 20, 20, 255]
    } else if v > 0 {
        [150, 150, 150, 180]
    } else {
        [245, 245, 245, 200]
    }
}

/// Colour of a belief byte (dark blue → teal → yellow, a viridis-like ramp); the prior
/// (`b = 0`) is transparent.
pub fn belief_rgba(b: u8) -> [u8; 4] {
    if b == 0 {
        return [0, 0, 0, 0];
    }
    const STOPS: [[f32; 3]; 3] = [
        [68.0, 1.0, 84.0],
        [33.0, 145.0, 140.0],
        [253.0, 231.0, 37.0],
    ];
    let t = b as f32 / 255.0 * 2.0;
    let (lo, hi, f) = if t < 1.0 {
        (STOPS[0], STOPS[1], t)
    } else {
        (STOPS[1], STOPS[2], t - 1.0)
    };
    let mix = |k: usize| (lo[k] + (hi[k] - lo[k]) * f).round() as u8;
    [mix(0), mix(1), mix(2), 220]
}

fn fields(values: &[(&str, NumericType)]) -> (Vec<PackedElementField>, u32) {
    let mut out = Vec::new();
    let mut offset = 0u32;
    for (name, t) in values {
        out.push(PackedElementField {
            name: name.to_string(),
            offset,
            r#type: *t as i32,
        });
        offset += 1;
    }
    for name in ["red", "green", "blue", "alpha"] {
        out.push(PackedElementField {
            name: name.to_string(),
            offset,
            r#type: NumericType::Uint8 as i32,
        });
        offset += 1;
    }
    (out, offset)
}

/// Tile-index bounding box `(x0, y0, nx, ny)` of some keys.
fn bounds<'a>(keys: impl Iterator<Item = &'a (i32, i32)>) -> Option<(i64, i64, usize, usize)> {
    let mut b: Option<(i32, i32, i32, i32)> = None;
    for &(x, y) in keys {
        b = Some(match b {
            None => (x, x, y, y),
            Some((a, c, d, e)) => (a.min(x), c.max(x), d.min(y), e.max(y)),
        });
    }
    let (x0, x1, y0, y1) = b?;
    Some((
        x0 as i64,
        y0 as i64,
        (x1 as i64 - x0 as i64 + 1) as usize,
        (y1 as i64 - y0 as i64 + 1) as usize,
    ))
}

#[allow(clippy::too_many_arguments)] // private; the callers name each argument
fn grid(
    frame: &str,
    sim_time_s: f64,
    origin_x_m: f64,
    origin_y_m: f64,
    cell_m: f64,
    cols: usize,
    fields: Vec<PackedElementField>,
    stride: u32,
    data: Vec<u8>,
) -> Grid {
    Grid {
        timestamp: Some(stamp(sim_time_s)),
        frame_id: frame.to_string(),
        pose: Some(at(origin_x_m, origin_y_m, 0.0)),
        column_count: cols as u32,
        cell_size: Some(Vector2 {
            x: cell_m,
            y: cell_m,
        }),
        row_stride: cols as u32 * stride,
        cell_stride: stride,
        fields,
        data: Bytes::from(data),
    }
}

/// An agent's map (own mirror or final fused map) in its `odom` frame; `None` when the
/// store is empty or spread past [`MAX_GRID_CELLS`].
pub fn occupancy_grid(store: &TileStore, frame: &str, sim_time_s: f64) -> Option<Grid> {
    let (tx0, ty0, ntx, nty) = bounds(store.tiles.keys())?;
    let (cols, rows) = (ntx * TILE_CELLS, nty * TILE_CELLS);
    if cols.checked_mul(rows)? > MAX_GRID_CELLS {
        return None;
    }
    let (f, stride) = fields(&[(OCCUPANCY, NumericType::Int8)]);
    let s = stride as usize;
    let mut data = vec![0u8; cols * rows * s];
    for (&(tx, ty), (_, cells)) in &store.tiles {
        if cells.len() != TILE_CELLS * TILE_CELLS {
            continue;
        }
        let (c0, r0) = (
            (tx as i64 - tx0) as usize * TILE_CELLS,
            (ty as i64 - ty0) as usize * TILE_CELLS,
        );
        for cy in 0..TILE_CELLS {
            let row = r0 + cy;
            for cx in 0..TILE_CELLS {
                let v = cells[cy * TILE_CELLS + cx];
                let o = (row * cols + c0 + cx) * s;
                data[o] = v as u8;
                data[o + 1..o + 5].copy_from_slice(&occupancy_rgba(v));
            }
        }
    }
    let side = TILE_CELLS as f64 * CELL_M;
    Some(grid(
        frame,
        sim_time_s,
        tx0 as f64 * side,
        ty0 as f64 * side,
        CELL_M,
        cols,
        f,
        stride,
        data,
    ))
}

/// The GP exploration belief of a map's GP tiles (0.1 m cells) in its `odom` frame;
/// `None` without GP tiles.
pub fn belief_grid(store: &TileStore, frame: &str, sim_time_s: f64) -> Option<Grid> {
    let (tx0, ty0, ntx, nty) = bounds(store.gp.keys())?;
    let (cols, rows) = (ntx * GP_TILE_CELLS, nty * GP_TILE_CELLS);
    if cols.checked_mul(rows)? > MAX_GRID_CELLS {
        return None;
    }
    let (f, stride) = fields(&[(BELIEF, NumericType::Uint8), (MEAN, NumericType::Uint8)]);
    let s = stride as usize;
    let mut data = vec![0u8; cols * rows * s];
    for (&(tx, ty), raw) in &store.gp {
        if raw.len() < 2 * GP_TILE_AREA {
            continue;
        }
        let (c0, r0) = (
            (tx as i64 - tx0) as usize * GP_TILE_CELLS,
            (ty as i64 - ty0) as usize * GP_TILE_CELLS,
        );
        for cy in 0..GP_TILE_CELLS {
            for cx in 0..GP_TILE_CELLS {
                let i = cy * GP_TILE_CELLS + cx;
                // Belief 0 = prior variance (unknown), 255 = certain.
                let b = GP_PRIOR_VAR_Q.saturating_sub(raw[GP_TILE_AREA + i]);
                let o = ((r0 + cy) * cols + c0 + cx) * s;
                data[o] = b;
                data[o + 1] = raw[i];
                data[o + 2..o + 6].copy_from_slice(&belief_rgba(b));
            }
        }
    }
    let side = GP_TILE_CELLS as f64 * GP_CELL_M;
    Some(grid(
        frame,
        sim_time_s,
        tx0 as f64 * side,
        ty0 as f64 * side,
        GP_CELL_M,
        cols,
        f,
        stride,
        data,
    ))
}

/// The ground truth in `world`: walls (solid cells next to free ones) dark, free cells a
/// faint white, solid interiors and the outside transparent.
pub fn world_grid(w: &WorldGrid, frame: &str, sim_time_s: f64) -> Option<Grid> {
    let n = w.width.checked_mul(w.height)?;
    if n == 0 || n > MAX_GRID_CELLS || w.occupied.len() != n {
        return None;
    }
    let solid = |cx: i64, cy: i64| {
        cx < 0
            || cy < 0
            || cx >= w.width as i64
            || cy >= w.height as i64
            || w.occupied[cy as usize * w.width + cx as usize]
    };
    let (f, stride) = fields(&[(SOLID, NumericType::Uint8)]);
    let s = stride as usize;
    let mut data = vec![0u8; n * s];
    for cy in 0..w.height as i64 {
        for cx in 0..w.width as i64 {
            let o = (cy as usize * w.width + cx as usize) * s;
            let rgba = if !solid(cx, cy) {
                [255, 255, 255, 40]
            } else {
                let wall = (-1..=1)
                    .flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)))
                    .any(|(dx, dy)| !solid(cx + dx, cy + dy));
                if wall {
                    [90, 90, 110, 255]
                } else {
                    [0, 0, 0, 0]
                }
            };
            data[o] = solid(cx, cy) as u8;
            data[o + 1..o + 5].copy_from_slice(&rgba);
        }
    }
    Some(grid(
        frame,
        sim_time_s,
        w.origin_x_m,
        w.origin_y_m,
        w.resolution_m,
        w.width,
        f,
        stride,
        data,
    ))
}

/// One field of a grid read back: values row-major (row 0 at the origin), with where the
/// grid sits.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldValues {
    /// The grid's corner in its frame.
    pub origin: Pose2,
    pub cell_m: f64,
    pub cols: usize,
    pub rows: usize,
    pub values: Vec<i32>,
}

impl FieldValues {
    /// Value at (col, row), if inside.
    pub fn get(&self, col: usize, row: usize) -> Option<i32> {
        (col < self.cols && row < self.rows).then(|| self.values[row * self.cols + col])
    }
}

/// Why a grid could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    #[error("grid has no field {0:?}")]
    NoField(String),
    #[error("grid field {0:?} is not an 8-bit integer")]
    FieldType(String),
    #[error("grid layout is inconsistent: {0}")]
    Layout(String),
}

/// Reads one 8-bit field of a grid (INT8 or UINT8).
pub fn read_field(g: &Grid, name: &str) -> Result<FieldValues, GridError> {
    let f = g
        .fields
        .iter()
        .find(|f| f.name == name)
        .ok_or_else(|| GridError::NoField(name.into()))?;
    let signed = match NumericType::try_from(f.r#type) {
        Ok(NumericType::Int8) => true,
        Ok(NumericType::Uint8) => false,
        _ => return Err(GridError::FieldType(name.into())),
    };
    let (cols, stride, row_stride) = (
        g.column_count as usize,
        g.cell_stride as usize,
        g.row_stride as usize,
    );
    if cols == 0 || stride == 0 || row_stride < cols * stride || f.offset as usize >= stride {
        return Err(GridError::Layout(format!(
            "{cols} columns, cell stride {stride}, row stride {row_stride}, offset {}",
            f.offset
        )));
    }
    let rows = g.data.len() / row_stride;
    let mut values = Vec::with_capacity(cols * rows);
    for r in 0..rows {
        for c in 0..cols {
            let b = g.data[r * row_stride + c * stride + f.offset as usize];
            values.push(if signed { b as i8 as i32 } else { b as i32 });
        }
    }
    let origin = g
        .pose
        .as_ref()
        .and_then(|p| {
            let pos = p.position.as_ref()?;
            let yaw = p.orientation.as_ref().map_or(0.0, super::quaternion_yaw);
            Some(Pose2::new(pos.x, pos.y, yaw))
        })
        .unwrap_or(Pose2::IDENTITY);
    let cell_m = g.cell_size.as_ref().map_or(0.0, |c| c.x);
    if !(cell_m > 0.0 && cell_m.is_finite()) {
        return Err(GridError::Layout(format!("cell size {cell_m}")));
    }
    Ok(FieldValues {
        origin,
        cell_m,
        cols,
        rows,
        values,
    })
}

/// Rebuilds a map mirror from an occupancy grid written by [`occupancy_grid`] (log-odds
/// tiles holding the view values), so a recorded map renders through the evaluation's own
/// placement; cells outside the written box stay unknown.
pub fn store_from_occupancy(g: &Grid) -> Result<TileStore, GridError> {
    let v = read_field(g, OCCUPANCY)?;
    let cx0 = (v.origin.x_m / CELL_M).round() as i64;
    let cy0 = (v.origin.y_m / CELL_M).round() as i64;
    let t = TILE_CELLS as i64;
    let mut tiles: std::collections::BTreeMap<(i32, i32), Vec<u8>> = Default::default();
    for r in 0..v.rows {
        for c in 0..v.cols {
            let q = v.values[r * v.cols + c];
            if q == 0 {
                continue;
            }
            let (gx, gy) = (cx0 + c as i64, cy0 + r as i64);
            let key = (gx.div_euclid(t) as i32, gy.div_euclid(t) as i32);
            let cell = (gy.rem_euclid(t) * t + gx.rem_euclid(t)) as usize;
            tiles
                .entry(key)
                .or_insert_with(|| vec![0; TILE_CELLS * TILE_CELLS])[cell] = q as u8;
        }
    }
    let mut store = TileStore::default();
    for ((tx, ty), data) in tiles {
        store.insert(&ipc_types::tiles::Tile {
            tx,
            ty,
            version: 1,
            encoding: ipc_types::tiles::TileEncoding::LogOddsI8 as u8,
            data,
        });
    }
    Ok(store)
}

/// The unrotated pose of a grid's corner, for callers that place grids.
pub fn grid_origin(g: &Grid) -> Pose2 {
    g.pose
        .as_ref()
        .and_then(|p| p.position.as_ref())
        .map_or(Pose2::IDENTITY, |p| Pose2::new(p.x, p.y, 0.0))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use ipc_types::tiles::{Tile, TileEncoding};

    fn logodds_tile(tx: i32, ty: i32, f: impl Fn(usize) -> i8) -> Tile {
        Tile {
            tx,
            ty,
            version: 1,
            encoding: TileEncoding::LogOddsI8 as u8,
            data: (0..TILE_CELLS * TILE_CELLS).map(|i| f(i) as u8).collect(),
        }
    }

    #[test]
    fn occupancy_grid_holds_the_cells_exactly() {
        let mut s = TileStore::default();
        s.insert(&logodds_tile(-1, 2, |i| (i % 7) as i8 - 3));
        s.insert(&logodds_tile(1, 3, |i| if i % 5 == 0 { 40 } else { -20 }));
        let g = occupancy_grid(&s, "odom_0", 3.0).unwrap();
        assert_eq!(g.column_count as usize, 3 * TILE_CELLS);
        let v = read_field(&g, OCCUPANCY).unwrap();
        assert_eq!(v.rows, 2 * TILE_CELLS);
        let cx0 = (v.origin.x_m / CELL_M).round() as i64;
        let cy0 = (v.origin.y_m / CELL_M).round() as i64;
        assert_eq!((cx0, cy0), (-32, 64));
        for r in 0..v.rows {
            for c in 0..v.cols {
                assert_eq!(
                    v.values[r * v.cols + c],
                    s.cell(cx0 + c as i64, cy0 + r as i64) as i32
                );
            }
        }
        let back = store_from_occupancy(&g).unwrap();
        assert_eq!(back.observed_cells(), s.observed_cells());
        assert_eq!(back.cell(-30, 66), s.cell(-30, 66));
        // Unknown cells are transparent, walls opaque.
        assert_eq!(occupancy_rgba(0)[3], 0);
        assert_eq!(occupancy_rgba(40)[3], 255);
    }

    #[test]
    fn belief_grid_reads_the_variance() {
        let mut s = TileStore::default();
        let mut data = vec![127u8; GP_TILE_AREA];
        data.extend((0..GP_TILE_AREA).map(|i| if i == 0 { 0 } else { 255 }));
        s.insert(&Tile {
            tx: 0,
            ty: 0,
            version: 1,
            encoding: TileEncoding::GpMeanVarU8 as u8,
            data,
        });
        let g = belief_grid(&s, "odom_1", 1.0).unwrap();
        let b = read_field(&g, BELIEF).unwrap();
        assert_eq!((b.cols, b.rows), (GP_TILE_CELLS, GP_TILE_CELLS));
        assert_eq!(b.get(0, 0), Some(255));
        assert_eq!(b.get(1, 0), Some(0));
        assert_eq!(read_field(&g, MEAN).unwrap().get(3, 3), Some(127));
        assert!(occupancy_grid(&TileStore::default(), "x", 0.0).is_none());
    }

    #[test]
    fn world_grid_marks_walls() {
        let w = WorldGrid {
            width: 3,
            height: 3,
            resolution_m: 0.05,
            origin_x_m: -1.0,
            origin_y_m: 2.0,
            occupied: vec![true, true, true, true, false, true, true, true, true],
        };
        let g = world_grid(&w, "world", 0.0).unwrap();
        let v = read_field(&g, SOLID).unwrap();
        assert_eq!(v.values, vec![1, 1, 1, 1, 0, 1, 1, 1, 1]);
        assert_eq!(v.origin.x_m, -1.0);
        assert!(read_field(&g, "nope").is_err());
    }
}
