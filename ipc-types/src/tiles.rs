//! Map-tile encoding shared between agents (and mirrored by the orchestrator).
//!
//! Maps are square grids of [`TILE_CELLS`]² cells addressed by tile indices `(tx, ty)` in the
//! sender's own `odom` frame: cell `(cx, cy)` of tile `(tx, ty)` covers
//! `x ∈ [(tx·T + cx)·r, (tx·T + cx + 1)·r)` (likewise y) for tile size `T` and resolution `r`.
//! Cells are row-major, `cy` outer.
//!
//! Encodings (the `encoding` byte of a [`Tile`]):
//! * [`TileEncoding::LogOddsI8`] (1): one signed byte per cell, log-odds × [`LOGODDS_SCALE`],
//!   0 = never observed; an observed cell is never 0 (it is kept at ±1 at least), so
//!   "explored" is `value != 0`.

use serde::{Deserialize, Serialize};

/// Cells per tile side.
pub const TILE_CELLS: usize = 32;
/// Cells per tile.
pub const TILE_AREA: usize = TILE_CELLS * TILE_CELLS;
/// Map resolution every agent uses (the world's 0.05 m).
pub const CELL_M: f64 = 0.05;
/// Quantisation of log-odds into i8: stored = round(L × scale), clamped to ±127.
pub const LOGODDS_SCALE: f32 = 16.0;
/// A cell with quantised log-odds at or above this is occupied, at or below minus this free.
pub const LOGODDS_OCCUPIED_Q: i8 = 10;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum TileEncoding {
    LogOddsI8 = 1,
}

impl TileEncoding {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            1 => Some(Self::LogOddsI8),
            _ => None,
        }
    }
    /// Bytes of cell data a tile of this encoding carries.
    pub fn data_len(&self) -> usize {
        match self {
            Self::LogOddsI8 => TILE_AREA,
        }
    }
}

/// One map tile inside a share envelope.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tile {
    pub tx: i32,
    pub ty: i32,
    /// Sender's envelope sequence number at which this tile content was produced.
    pub version: u64,
    /// A [`TileEncoding`] as u8 (kept raw so unknown encodings are rejected, not panicked on).
    pub encoding: u8,
    pub data: Vec<u8>,
}

impl Tile {
    pub fn encoding(&self) -> Option<TileEncoding> {
        TileEncoding::from_u8(self.encoding)
    }

    /// Checks that the encoding is known and the data length matches it.
    pub fn validate(&self) -> Result<TileEncoding, String> {
        let enc = self
            .encoding()
            .ok_or_else(|| format!("unknown tile encoding {}", self.encoding))?;
        if self.data.len() != enc.data_len() {
            return Err(format!(
                "tile ({}, {}) carries {} bytes, encoding {:?} needs {}",
                self.tx,
                self.ty,
                self.data.len(),
                enc,
                enc.data_len()
            ));
        }
        Ok(enc)
    }
}

/// Quantises a log-odds value for a [`TileEncoding::LogOddsI8`] tile. `observed` cells never
/// map to 0.
pub fn quantize_logodds(l: f32, observed: bool) -> i8 {
    if !observed {
        return 0;
    }
    let q = (l * LOGODDS_SCALE).round().clamp(-127.0, 127.0) as i8;
    if q == 0 {
        if l >= 0.0 {
            1
        } else {
            -1
        }
    } else {
        q
    }
}

pub fn dequantize_logodds(q: i8) -> f32 {
    q as f32 / LOGODDS_SCALE
}

/// Tile index and in-tile offset of a global cell index.
pub fn split_cell(c: i64) -> (i32, usize) {
    let t = c.div_euclid(TILE_CELLS as i64);
    (t as i32, c.rem_euclid(TILE_CELLS as i64) as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observed_cells_never_quantize_to_zero() {
        assert_eq!(quantize_logodds(0.0, true), 1);
        assert_eq!(quantize_logodds(-0.001, true), -1);
        assert_eq!(quantize_logodds(0.5, false), 0);
        assert_eq!(quantize_logodds(100.0, true), 127);
    }

    #[test]
    fn split_cell_handles_negatives() {
        assert_eq!(split_cell(-1), (-1, TILE_CELLS - 1));
        assert_eq!(split_cell(0), (0, 0));
        assert_eq!(split_cell(TILE_CELLS as i64), (1, 0));
    }

    #[test]
    fn validate_rejects_bad_lengths_and_encodings() {
        let mut t = Tile {
            tx: 0,
            ty: 0,
            version: 1,
            encoding: 1,
            data: vec![0; TILE_AREA],
        };
        assert!(t.validate().is_ok());
        t.data.pop();
        assert!(t.validate().is_err());
        t.encoding = 99;
        assert!(t.validate().is_err());
    }
}

/// Version under which a receiver stores a sender's tile: `epoch << 40 | seq`, so tiles of
/// a newer incarnation of the sender always replace older ones.
pub fn composite_version(epoch: u32, seq: u64) -> u64 {
    ((epoch as u64) << 40) | (seq & ((1u64 << 40) - 1))
}

/// A set of [`TileEncoding::LogOddsI8`] tiles received from one sender, newest version kept.
/// Used by agents for their neighbours' maps and by the orchestrator to mirror every
/// agent's own map.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct TileStore {
    /// (tx, ty) → (version, cells). A BTreeMap so iteration order never depends on hashing.
    pub tiles: std::collections::BTreeMap<(i32, i32), (u64, Vec<i8>)>,
}

impl TileStore {
    /// Inserts a validated tile if it is newer than what is stored; returns whether it was.
    pub fn insert(&mut self, tile: &Tile) -> bool {
        if tile.validate().is_err() {
            return false;
        }
        if let Some((v, _)) = self.tiles.get(&(tile.tx, tile.ty)) {
            if *v >= tile.version {
                return false;
            }
        }
        let cells: Vec<i8> = tile.data.iter().map(|&b| b as i8).collect();
        self.tiles.insert((tile.tx, tile.ty), (tile.version, cells));
        true
    }

    /// Quantised log-odds at a global cell index of the sender's frame (0 = unknown).
    pub fn cell(&self, gx: i64, gy: i64) -> i8 {
        let (tx, cx) = split_cell(gx);
        let (ty, cy) = split_cell(gy);
        match self.tiles.get(&(tx, ty)) {
            Some((_, cells)) => cells[cy * TILE_CELLS + cx],
            None => 0,
        }
    }

    /// Quantised log-odds at a metric point of the sender's frame.
    pub fn at(&self, x_m: f64, y_m: f64) -> i8 {
        if !(x_m.is_finite() && y_m.is_finite()) {
            return 0;
        }
        self.cell((x_m / CELL_M).floor() as i64, (y_m / CELL_M).floor() as i64)
    }

    /// Number of observed cells.
    pub fn observed_cells(&self) -> usize {
        self.tiles
            .values()
            .map(|(_, c)| c.iter().filter(|&&v| v != 0).count())
            .sum()
    }

    /// Forgets everything (a sender restarted without its checkpoint).
    pub fn clear(&mut self) {
        self.tiles.clear();
    }
}
