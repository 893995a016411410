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
//! * [`TileEncoding::GpMeanVarU8`] (2): the Gaussian-process exploration map (DESIGN §6.1,
//!   paper §V-A) at the GP resolution [`GP_CELL_M`] = 0.1 m = 2 × [`CELL_M`], so a tile holds
//!   [`GP_TILE_CELLS`]² = 16 × 16 GP cells covering the same 1.6 m square as a log-odds tile.
//!   Layout: [`GP_TILE_AREA`] mean bytes followed by [`GP_TILE_AREA`] variance bytes (planar,
//!   which compresses better than interleaving), both row-major with `cy` outer; 512 bytes in
//!   all. Quantisation:
//!   - mean `μ ∈ [−1, 1]` (occupancy regression target: +1 hit, −1 free):
//!     `q = round((μ + 1) · 127)` clamped to `0..=254`, decoded as `q / 127 − 1`
//!     (`255` decodes as `+1.0`); error bound `1/254 ≈ 0.0039` inside `[−1, 1]`.
//!   - variance ratio `v = σ²/σ²_prior ∈ [0, 1]`: `q = round(v · 255)`, decoded `q / 255`;
//!     error bound `1/510 ≈ 0.002`. The exploration belief is `b = 1 − v` (Eq. 8).
//!   - a never-observed cell is the prior: mean byte 127 (μ = 0), variance byte 255 (v = 1).
//!
//!   Every byte value decodes to something valid, so a GP tile is rejected only for its
//!   length. The i8 occupancy view of a GP cell ([`gp_view`], used by [`TileStore::cell`] /
//!   [`TileStore::at`] and by the agents' planners) is 0 (unknown) exactly when
//!   `b < θ` with θ = [`GP_THETA`]; otherwise `round(μ · GP_VIEW_SCALE)` clamped to ±127 and
//!   never 0, so it is occupied (≥ [`LOGODDS_OCCUPIED_Q`]) for `μ ≳ 0.19` and free for
//!   `μ < 0`. Each GP cell covers 2 × 2 map cells (nearest-neighbour upsampling).
//!
//! * [`TileEncoding::GpMeanVarHitsU8`] (3): the GP tile of encoding 2 followed by a hit
//!   bitset, one bit per map cell ([`HIT_BITS_LEN`] = 128 bytes, bit `i` of byte `i / 8` for
//!   cell `i = cy·TILE_CELLS + cx`, LSB first): the cells where some lidar return ended.
//!   The view ([`gp_hits_view`]) anchors walls to them: a GP-occupied cell no return ever
//!   ended in is only "uncertain" (the GP's smear in front of and behind a wall), a
//!   returned-in cell the GP does not call free is occupied — walls one or two cells thick
//!   where the lidar ended, while the GP's variance still says what is explored.
//!
//! Versioning: the `encoding` byte is the format version of the cell data; a receiver that
//! does not know an encoding rejects the tile (never guesses). With its high bit
//! ([`crate::tiledelta::DELTA_FLAG`]) set, a tile is the difference to the version of itself
//! the sender sent before ([`crate::tiledelta`]).

use serde::{Deserialize, Serialize};

use crate::tiledelta::{self, Inserted};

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

/// GP cell size: 0.1 m (two map cells). The GP map is regressed at this resolution and
/// upsampled (nearest) to [`CELL_M`] for the i8 view; the world's thinnest walls (0.05–0.1 m)
/// still land in one GP cell, and a 4× smaller cell count keeps one scan's update in budget.
pub const GP_CELL_M: f64 = 0.1;
/// Map cells per GP cell side.
pub const GP_CELL_FACTOR: usize = 2;
/// GP cells per tile side.
pub const GP_TILE_CELLS: usize = TILE_CELLS / GP_CELL_FACTOR;
/// GP cells per tile.
pub const GP_TILE_AREA: usize = GP_TILE_CELLS * GP_TILE_CELLS;
/// Default exploration threshold θ of Eq. 8: a cell is explored when its belief
/// `b = 1 − σ²/σ²_prior ≥ θ`. 0.5 = "the data explain at least half the prior variance";
/// with the default GP config one scan explores cells within ≈ 0.15 m of its training
/// points, so the explored region tracks what the lidar actually swept (lower values grow
/// explored halos behind walls and past beam ends, higher ones need several passes).
/// Agents and the orchestrator's mirror both use this value.
pub const GP_THETA: f32 = 0.5;
/// i8 view of a GP cell: `round(μ · GP_VIEW_SCALE)`; with [`LOGODDS_OCCUPIED_Q`] = 10 a
/// cell is occupied from μ ≈ 0.19 on.
pub const GP_VIEW_SCALE: f32 = 50.0;
/// Mean byte of the prior (μ = 0).
pub const GP_PRIOR_MEAN_Q: u8 = 127;
/// Variance byte of the prior (σ² = σ²_prior).
pub const GP_PRIOR_VAR_Q: u8 = 255;

/// Bytes of the hit bitset of a [`TileEncoding::GpMeanVarHitsU8`] tile.
pub const HIT_BITS_LEN: usize = TILE_AREA / 8;
/// View value of a GP-occupied cell no lidar return ended in (uncertain: neither free nor
/// occupied, so neither a wall for the planner nor a frontier).
pub const GP_SMEAR_Q: i8 = LOGODDS_OCCUPIED_Q - 1;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum TileEncoding {
    LogOddsI8 = 1,
    GpMeanVarU8 = 2,
    GpMeanVarHitsU8 = 3,
}

impl TileEncoding {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            1 => Some(Self::LogOddsI8),
            2 => Some(Self::GpMeanVarU8),
            3 => Some(Self::GpMeanVarHitsU8),
            _ => None,
        }
    }
    /// Bytes of cell data a tile of this encoding carries.
    pub fn data_len(&self) -> usize {
        match self {
            Self::LogOddsI8 => TILE_AREA,
            Self::GpMeanVarU8 => 2 * GP_TILE_AREA,
            Self::GpMeanVarHitsU8 => 2 * GP_TILE_AREA + HIT_BITS_LEN,
        }
    }

    /// A GP encoding (the first `2·GP_TILE_AREA` bytes are mean and variance).
    pub fn is_gp(&self) -> bool {
        matches!(self, Self::GpMeanVarU8 | Self::GpMeanVarHitsU8)
    }
}

/// The view of a map cell from its GP cell's `(μ, σ²/σ²_prior)` and whether a lidar return
/// ended in it: [`gp_view`], except that a GP-occupied cell without a return is demoted to
/// [`GP_SMEAR_Q`] and an explored cell with a return and `μ > 0` is occupied.
pub fn gp_hits_view(mu: f32, var_ratio: f32, hit: bool, theta: f32) -> i8 {
    hits_view_of(gp_view(mu, var_ratio, theta), hit)
}

/// [`gp_hits_view`] from the GP cell's [`gp_view`] value `v`: 0 stays unknown, free stays
/// free; occupied without a return becomes [`GP_SMEAR_Q`]; uncertain (`0 < v < 10`) with a
/// return becomes occupied.
pub fn hits_view_of(v: i8, hit: bool) -> i8 {
    match (hit, v) {
        (_, 0) => 0,
        (false, v) if v >= LOGODDS_OCCUPIED_Q => GP_SMEAR_Q,
        (true, v) if v > 0 => v.max(LOGODDS_OCCUPIED_Q),
        (_, v) => v,
    }
}

/// Whether bit `i` of a hit bitset is set (false past its end).
#[inline]
pub fn hit_bit(bits: &[u8], i: usize) -> bool {
    bits.get(i / 8).is_some_and(|b| b & (1 << (i % 8)) != 0)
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

/// Quantises a GP mean (see the module docs); NaN maps to the prior.
pub fn gp_quantize_mean(mu: f32) -> u8 {
    if mu.is_nan() {
        return GP_PRIOR_MEAN_Q;
    }
    ((mu.clamp(-1.0, 1.0) + 1.0) * 127.0)
        .round()
        .clamp(0.0, 254.0) as u8
}

/// Decodes a GP mean byte.
pub fn gp_dequantize_mean(q: u8) -> f32 {
    (q.min(254) as f32 / 127.0) - 1.0
}

/// Quantises a GP variance ratio `σ²/σ²_prior` (clamped to `[0, 1]`; NaN maps to the prior).
pub fn gp_quantize_var_ratio(v: f32) -> u8 {
    if v.is_nan() {
        return GP_PRIOR_VAR_Q;
    }
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// Decodes a GP variance-ratio byte.
pub fn gp_dequantize_var_ratio(q: u8) -> f32 {
    q as f32 / 255.0
}

/// The i8 occupancy view of a GP cell with mean `mu` and variance ratio `var_ratio` under
/// threshold `theta`: 0 (unknown) exactly when `1 − var_ratio < theta` (or either value is
/// NaN), else `round(mu · GP_VIEW_SCALE)` clamped to ±127 and never 0 (an explored cell of
/// mean ≈ 0 is "uncertain", +1).
pub fn gp_view(mu: f32, var_ratio: f32, theta: f32) -> i8 {
    let explored = 1.0 - var_ratio >= theta;
    if !explored || mu.is_nan() {
        return 0;
    }
    let q = (mu * GP_VIEW_SCALE).round().clamp(-127.0, 127.0) as i8;
    if q == 0 {
        if mu < 0.0 {
            -1
        } else {
            1
        }
    } else {
        q
    }
}

/// The i8 view ([`TILE_AREA`] cells at [`CELL_M`]) of a [`TileEncoding::GpMeanVarU8`] tile's
/// data under threshold `theta` (nearest upsampling). `data` must have the encoding's length.
pub fn gp_tile_view(data: &[u8], theta: f32) -> Vec<i8> {
    (0..TILE_AREA)
        .map(|i| gp_tile_view_cell(data, i, theta))
        .collect()
}

/// Cell `i` (row-major, [`TILE_AREA`] cells at [`CELL_M`]) of [`gp_tile_view`]`(data,
/// theta)`, computed alone: 0 for data of neither GP length.
#[inline]
pub fn gp_tile_view_cell(data: &[u8], i: usize, theta: f32) -> i8 {
    let with_hits = data.len() == 2 * GP_TILE_AREA + HIT_BITS_LEN;
    if !(with_hits || data.len() == 2 * GP_TILE_AREA) || i >= TILE_AREA {
        return 0;
    }
    let (cx, cy) = (i % TILE_CELLS, i / TILE_CELLS);
    let k = (cy / GP_CELL_FACTOR) * GP_TILE_CELLS + cx / GP_CELL_FACTOR;
    let (m, v) = (
        gp_dequantize_mean(data[k]),
        gp_dequantize_var_ratio(data[GP_TILE_AREA + k]),
    );
    if with_hits {
        gp_hits_view(m, v, hit_bit(&data[2 * GP_TILE_AREA..], i), theta)
    } else {
        gp_view(m, v, theta)
    }
}

/// Tile index and in-tile offset of a global cell index.
pub fn split_cell(c: i64) -> (i32, usize) {
    let t = c.div_euclid(TILE_CELLS as i64);
    (t as i32, c.rem_euclid(TILE_CELLS as i64) as usize)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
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
    ((epoch as u64) << 40) | (seq & VERSION_SEQ_MASK)
}

/// The sequence-number bits of a [`composite_version`].
pub const VERSION_SEQ_MASK: u64 = (1u64 << 40) - 1;

/// A set of tiles received from one sender, newest version kept. Used by agents for their
/// neighbours' maps and by the orchestrator to mirror every agent's own map.
///
/// Every encoding is stored as its i8 occupancy view in [`Self::tiles`] (log-odds tiles as
/// they are, GP tiles through [`gp_tile_view`] with [`GP_THETA`]), so [`Self::cell`] /
/// [`Self::at`] and everything built on them work for both mappings. GP tiles also keep
/// their raw bytes in [`Self::gp`] for [`Self::gp_at`] (belief / variance images, fusion).
///
/// A [`Self::compact`] store (the agents' stores of their neighbours' maps) keeps no view
/// of a GP tile: its entry in [`Self::tiles`] has no cells, and [`Self::cell`] computes a
/// cell from the raw bytes ([`gp_tile_view_cell`], the same value). A GP tile's view is
/// 1 KB beside its 0.6 KB of raw bytes, so a neighbour's map costs 2.6 times less memory
/// (issue 15: an agent's memory grew by about 1.6 MB per teammate on a 40 m office).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct TileStore {
    /// (tx, ty) → (version, i8 view cells). A BTreeMap so iteration order never depends on
    /// hashing. In a compact store a GP tile's cells are empty (see [`Self::view`]).
    pub tiles: std::collections::BTreeMap<(i32, i32), (u64, Vec<i8>)>,
    /// (tx, ty) → raw [`TileEncoding::GpMeanVarU8`] data, for the tiles that were GP tiles.
    #[serde(default)]
    pub gp: std::collections::BTreeMap<(i32, i32), Vec<u8>>,
    /// GP tiles keep no i8 view (computed per cell when read).
    #[serde(default)]
    pub compact: bool,
}

impl TileStore {
    /// An empty store that keeps no view of GP tiles (see the type's docs).
    pub fn compact() -> Self {
        Self {
            compact: true,
            ..Self::default()
        }
    }

    /// The i8 view of a stored tile ([`TILE_AREA`] cells), computed for a GP tile of a
    /// compact store; `None` when the tile is not stored.
    pub fn view(&self, tx: i32, ty: i32) -> Option<std::borrow::Cow<'_, [i8]>> {
        let (_, cells) = self.tiles.get(&(tx, ty))?;
        if !cells.is_empty() {
            return Some(std::borrow::Cow::Borrowed(cells));
        }
        let data = self.gp.get(&(tx, ty))?;
        Some(std::borrow::Cow::Owned(gp_tile_view(data, GP_THETA)))
    }

    /// Inserts a validated tile if it is newer than what is stored; returns whether it was.
    /// See [`Self::insert_checked`].
    pub fn insert(&mut self, tile: &Tile) -> bool {
        self.insert_checked(tile) == Inserted::Stored
    }

    /// Inserts a tile (full, or a [`crate::tiledelta`] delta against the stored version) if
    /// it is valid and newer than what is stored, and says what happened. A delta is applied
    /// only when the stored version is its base (`tile.version`'s epoch with the delta's
    /// base sequence number) and the result matches the sender's checksum.
    pub fn insert_checked(&mut self, tile: &Tile) -> Inserted {
        let stored = self.tiles.get(&(tile.tx, tile.ty)).map(|(v, _)| *v);
        if stored.is_some_and(|v| v >= tile.version) {
            return Inserted::Stale;
        }
        if !tiledelta::is_delta(tile) {
            return self.store_full(tile);
        }
        let Some((_, base_seq)) = tiledelta::parts(tile) else {
            return Inserted::Invalid;
        };
        let epoch = (tile.version >> 40) as u32;
        if stored != Some(composite_version(epoch, base_seq)) {
            return Inserted::BaseMissing;
        }
        let full = self
            .raw(tile.tx, tile.ty)
            .and_then(|base| tiledelta::apply(tile, &base));
        match full {
            Some(t) => self.store_full(&t),
            None => Inserted::BaseMissing,
        }
    }

    /// The stored raw data of a tile as its sender encoded it.
    fn raw(&self, tx: i32, ty: i32) -> Option<Vec<u8>> {
        if let Some(d) = self.gp.get(&(tx, ty)) {
            return Some(d.clone());
        }
        let (_, cells) = self.tiles.get(&(tx, ty))?;
        Some(cells.iter().map(|&c| c as u8).collect())
    }

    fn store_full(&mut self, tile: &Tile) -> Inserted {
        let Ok(enc) = tile.validate() else {
            return Inserted::Invalid;
        };
        let key = (tile.tx, tile.ty);
        let cells: Vec<i8> = match enc {
            TileEncoding::LogOddsI8 => {
                self.gp.remove(&key);
                tile.data.iter().map(|&b| b as i8).collect()
            }
            TileEncoding::GpMeanVarU8 | TileEncoding::GpMeanVarHitsU8 => {
                self.gp.insert(key, tile.data.clone());
                if self.compact {
                    Vec::new()
                } else {
                    gp_tile_view(&tile.data, GP_THETA)
                }
            }
        };
        self.tiles.insert(key, (tile.version, cells));
        Inserted::Stored
    }

    /// Raw GP values `(mean, variance ratio σ²/σ²_prior)` of a global GP cell index (cells of
    /// [`GP_CELL_M`]) of the sender's frame; `None` where the store holds no GP tile.
    pub fn gp_cell(&self, gx: i64, gy: i64) -> Option<(f32, f32)> {
        let t = GP_TILE_CELLS as i64;
        let key = (gx.div_euclid(t) as i32, gy.div_euclid(t) as i32);
        let data = self.gp.get(&key)?;
        let i = gy.rem_euclid(t) as usize * GP_TILE_CELLS + gx.rem_euclid(t) as usize;
        Some((
            gp_dequantize_mean(*data.get(i)?),
            gp_dequantize_var_ratio(*data.get(GP_TILE_AREA + i)?),
        ))
    }

    /// Whether a lidar return ended in a map cell of the sender's frame (tiles with a hit
    /// bitset only).
    pub fn hit_cell(&self, gx: i64, gy: i64) -> bool {
        let (tx, cx) = split_cell(gx);
        let (ty, cy) = split_cell(gy);
        self.gp
            .get(&(tx, ty))
            .filter(|d| d.len() == 2 * GP_TILE_AREA + HIT_BITS_LEN)
            .is_some_and(|d| hit_bit(&d[2 * GP_TILE_AREA..], cy * TILE_CELLS + cx))
    }

    /// [`Self::hit_cell`] at a metric point of the sender's frame.
    pub fn hit_at(&self, x_m: f64, y_m: f64) -> bool {
        let (gx, gy) = ((x_m / CELL_M).floor(), (y_m / CELL_M).floor());
        gx.is_finite()
            && gy.is_finite()
            && gx.abs() < 1e12
            && gy.abs() < 1e12
            && self.hit_cell(gx as i64, gy as i64)
    }

    /// Raw GP values `(mean, variance ratio)` at a metric point of the sender's frame; `None`
    /// where the store holds no GP tile (or for non-finite / absurd coordinates). A GP cell
    /// inside a stored tile that the sender never observed reads as the prior `(0, 1)`.
    pub fn gp_at(&self, x_m: f64, y_m: f64) -> Option<(f32, f32)> {
        let gx = (x_m / GP_CELL_M).floor();
        let gy = (y_m / GP_CELL_M).floor();
        if !(gx.is_finite() && gy.is_finite() && gx.abs() < 1e12 && gy.abs() < 1e12) {
            return None;
        }
        self.gp_cell(gx as i64, gy as i64)
    }

    /// i8 occupancy view (quantised log-odds, or [`gp_view`] of a GP tile) at a global cell
    /// index of the sender's frame (0 = unknown).
    pub fn cell(&self, gx: i64, gy: i64) -> i8 {
        let (tx, cx) = split_cell(gx);
        let (ty, cy) = split_cell(gy);
        match self.tiles.get(&(tx, ty)) {
            Some((_, cells)) if !cells.is_empty() => cells[cy * TILE_CELLS + cx],
            Some(_) => self
                .gp
                .get(&(tx, ty))
                .map_or(0, |d| gp_tile_view_cell(d, cy * TILE_CELLS + cx, GP_THETA)),
            None => 0,
        }
    }

    /// i8 occupancy view at a metric point of the sender's frame.
    pub fn at(&self, x_m: f64, y_m: f64) -> i8 {
        if !(x_m.is_finite() && y_m.is_finite()) {
            return 0;
        }
        self.cell((x_m / CELL_M).floor() as i64, (y_m / CELL_M).floor() as i64)
    }

    /// Number of observed cells.
    pub fn observed_cells(&self) -> usize {
        self.tiles
            .keys()
            .filter_map(|&(tx, ty)| self.view(tx, ty))
            .map(|c| c.iter().filter(|&&v| v != 0).count())
            .sum()
    }

    /// Forgets everything (a sender restarted without its checkpoint).
    pub fn clear(&mut self) {
        self.tiles.clear();
        self.gp.clear();
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod gp_tests {
    use super::*;
    use proptest::prelude::*;

    fn gp_tile(tx: i32, ty: i32, version: u64, data: Vec<u8>) -> Tile {
        Tile {
            tx,
            ty,
            version,
            encoding: TileEncoding::GpMeanVarU8 as u8,
            data,
        }
    }

    #[test]
    fn gp_validate_lengths() {
        let mut t = gp_tile(0, 0, 1, vec![0; 2 * GP_TILE_AREA]);
        assert_eq!(t.validate(), Ok(TileEncoding::GpMeanVarU8));
        t.data.pop();
        assert!(t.validate().is_err());
        t.data = vec![0; TILE_AREA + 1];
        assert!(t.validate().is_err());
        // A log-odds-sized GP tile is wrong too.
        t.data = vec![0; TILE_AREA];
        assert!(t.validate().is_err());
    }

    #[test]
    fn prior_is_unknown_and_theta_decides() {
        assert_eq!(gp_dequantize_mean(GP_PRIOR_MEAN_Q), 0.0);
        assert_eq!(gp_dequantize_var_ratio(GP_PRIOR_VAR_Q), 1.0);
        assert_eq!(gp_view(0.0, 1.0, GP_THETA), 0);
        assert_eq!(gp_view(-0.9, 0.51, 0.5), 0);
        assert!(gp_view(-0.9, 0.5, 0.5) < 0);
        assert!(gp_view(0.9, 0.1, 0.5) >= LOGODDS_OCCUPIED_Q);
        assert_eq!(gp_view(0.0, 0.1, 0.5), 1);
        assert_eq!(gp_view(-0.001, 0.1, 0.5), -1);
        assert_eq!(gp_view(f32::NAN, 0.1, 0.5), 0);
        assert_eq!(gp_view(0.5, f32::NAN, 0.5), 0);
    }

    #[test]
    fn store_keeps_raw_values_and_view() {
        let mut data = vec![GP_PRIOR_MEAN_Q; GP_TILE_AREA];
        data.extend(vec![GP_PRIOR_VAR_Q; GP_TILE_AREA]);
        // GP cell (3, 2) of tile (1, -1): free and explored.
        let i = 2 * GP_TILE_CELLS + 3;
        data[i] = gp_quantize_mean(-0.8);
        data[GP_TILE_AREA + i] = gp_quantize_var_ratio(0.2);
        let mut s = TileStore::default();
        assert!(s.insert(&gp_tile(1, -1, 5, data.clone())));
        assert!(!s.insert(&gp_tile(1, -1, 5, data.clone())), "not newer");
        let x = (GP_TILE_CELLS as f64 + 3.5) * GP_CELL_M;
        let y = (-(GP_TILE_CELLS as f64) + 2.5) * GP_CELL_M;
        let (m, v) = s.gp_at(x, y).unwrap();
        assert!((m + 0.8).abs() <= 1.0 / 254.0 + 1e-6);
        assert!((v - 0.2).abs() <= 1.0 / 510.0 + 1e-6);
        assert!(s.at(x, y) < 0);
        // The 2×2 map cells of that GP cell are explored, nothing else.
        assert_eq!(s.observed_cells(), 4);
        assert_eq!(s.gp_at(x + GP_CELL_M, y), Some((0.0, 1.0)));
        assert_eq!(s.gp_at(-100.0, y), None);
        assert_eq!(s.gp_at(f64::NAN, y), None);
        // A newer log-odds tile replaces the GP data.
        let lo = Tile {
            tx: 1,
            ty: -1,
            version: 6,
            encoding: TileEncoding::LogOddsI8 as u8,
            data: vec![0; TILE_AREA],
        };
        assert!(s.insert(&lo));
        assert_eq!(s.gp_at(x, y), None);
        assert_eq!(s.observed_cells(), 0);
        s.insert(&gp_tile(0, 0, 1, data));
        s.clear();
        assert!(s.tiles.is_empty() && s.gp.is_empty());
    }

    proptest! {
        /// A compact store answers every cell, view and count exactly as a store that
        /// keeps the views, for GP tiles with and without hit bits and log-odds tiles.
        #[test]
        fn a_compact_store_reads_as_one_that_keeps_views(
            seed in proptest::collection::vec(any::<u8>(), TILE_AREA),
            encoding in 1u8..=3,
            tx in -3i32..3,
            ty in -3i32..3,
        ) {
            let len = TileEncoding::from_u8(encoding).unwrap().data_len();
            let t = Tile { tx, ty, version: 1, encoding, data: seed[..len].to_vec() };
            let (mut full, mut compact) = (TileStore::default(), TileStore::compact());
            prop_assert!(full.insert(&t) && compact.insert(&t));
            let (x0, y0) = (tx as i64 * TILE_CELLS as i64, ty as i64 * TILE_CELLS as i64);
            for cy in -1..=TILE_CELLS as i64 {
                for cx in -1..=TILE_CELLS as i64 {
                    prop_assert_eq!(full.cell(x0 + cx, y0 + cy), compact.cell(x0 + cx, y0 + cy));
                }
            }
            prop_assert_eq!(full.view(tx, ty), compact.view(tx, ty));
            prop_assert_eq!(full.observed_cells(), compact.observed_cells());
            let kept: usize = compact.tiles.values().map(|(_, c)| c.len()).sum();
            prop_assert_eq!(kept, if encoding == 1 { TILE_AREA } else { 0 });
        }

        #[test]
        fn gp_round_trip_within_bound(mu in -1.0f32..=1.0, v in 0.0f32..=1.0) {
            let m2 = gp_dequantize_mean(gp_quantize_mean(mu));
            let v2 = gp_dequantize_var_ratio(gp_quantize_var_ratio(v));
            prop_assert!((m2 - mu).abs() <= 1.0 / 254.0 + 1e-6);
            prop_assert!((v2 - v).abs() <= 1.0 / 510.0 + 1e-6);
        }

        #[test]
        fn hostile_gp_tiles_never_panic(
            tx in any::<i32>(),
            ty in any::<i32>(),
            version in any::<u64>(),
            encoding in any::<u8>(),
            data in proptest::collection::vec(any::<u8>(), 0..1200),
            x in any::<f64>(),
            y in any::<f64>(),
        ) {
            let t = Tile { tx, ty, version, encoding, data };
            let ok = t.validate().is_ok();
            let mut s = TileStore::default();
            let inserted = s.insert(&t);
            prop_assert!(!inserted || ok);
            if encoding == 2 {
                prop_assert_eq!(ok, t.data.len() == 2 * GP_TILE_AREA);
            }
            let _ = s.at(x, y);
            let _ = s.gp_at(x, y);
            let _ = s.observed_cells();
            if inserted && encoding == 2 {
                // Every cell view agrees with the decoded raw values.
                for g in 0..GP_TILE_AREA {
                    let (gx, gy) = (g % GP_TILE_CELLS, g / GP_TILE_CELLS);
                    let m = gp_dequantize_mean(t.data[g]);
                    let v = gp_dequantize_var_ratio(t.data[GP_TILE_AREA + g]);
                    let view = s.tiles[&(tx, ty)].1[(2 * gy) * TILE_CELLS + 2 * gx + 1];
                    prop_assert_eq!(view != 0, 1.0 - v >= GP_THETA);
                    prop_assert_eq!(view, gp_view(m, v, GP_THETA));
                }
            }
        }

        #[test]
        fn any_bytes_decode_in_range(b in any::<u8>()) {
            let m = gp_dequantize_mean(b);
            let v = gp_dequantize_var_ratio(b);
            prop_assert!((-1.0..=1.0).contains(&m));
            prop_assert!((0.0..=1.0).contains(&v));
        }
    }
}
