//! Sharing and checkpoints: the dirty-tile channels and the map as
//! [`TileEncoding::GpMeanVarHitsU8`] tiles (encode, list, restore).

use ipc_types::tiles::{
    gp_dequantize_mean, gp_dequantize_var_ratio, gp_quantize_mean, gp_quantize_var_ratio, hit_bit,
    Tile, TileEncoding, GP_TILE_AREA, GP_TILE_CELLS, HIT_BITS_LEN, TILE_CELLS,
};

use super::GpMap;

impl GpMap {
    /// Tiles changed since the last call (sorted by `(tx, ty)`), for sharing.
    pub fn take_dirty_tiles(&mut self) -> Vec<(i32, i32)> {
        crate::mapping::drain_dirty(&mut self.dirty_share, self.min_t, self.tiles_side)
    }

    /// Tiles changed since the last call, for the team-map fusion.
    pub(crate) fn take_fuse_dirty(&mut self) -> Vec<(i32, i32)> {
        crate::mapping::drain_dirty(&mut self.dirty_fuse, self.min_t, self.tiles_side)
    }

    /// The tile `(tx, ty)` as a [`TileEncoding::GpMeanVarHitsU8`] tile; `None` outside the
    /// grid.
    pub fn tile(&self, tx: i32, ty: i32, version: u64) -> Option<Tile> {
        self.tile_slot(tx, ty)?;
        let g0x = tx as i64 * GP_TILE_CELLS as i64;
        let g0y = ty as i64 * GP_TILE_CELLS as i64;
        let mut data = vec![0u8; 2 * GP_TILE_AREA + HIT_BITS_LEN];
        let (m0x, m0y) = (tx as i64 * TILE_CELLS as i64, ty as i64 * TILE_CELLS as i64);
        for cy in 0..TILE_CELLS {
            for cx in 0..TILE_CELLS {
                let j = self.index(m0x + cx as i64, m0y + cy as i64)?;
                if self.hit(j) {
                    let k = cy * TILE_CELLS + cx;
                    data[2 * GP_TILE_AREA + k / 8] |= 1 << (k % 8);
                }
            }
        }
        for cy in 0..GP_TILE_CELLS {
            for cx in 0..GP_TILE_CELLS {
                let i = self.gp_index(g0x + cx as i64, g0y + cy as i64)?;
                let (m, v) = self.gp_value_at_index(i);
                let k = cy * GP_TILE_CELLS + cx;
                data[k] = gp_quantize_mean(m);
                data[GP_TILE_AREA + k] = gp_quantize_var_ratio(v);
            }
        }
        Some(Tile {
            tx,
            ty,
            version,
            encoding: TileEncoding::GpMeanVarHitsU8 as u8,
            data,
        })
    }

    /// Every tile holding at least one updated GP cell, sorted by `(ty, tx)`.
    pub fn all_tiles(&self, version: u64) -> Vec<Tile> {
        let mut out = Vec::new();
        for slot in 0..self.tiles_side * self.tiles_side {
            let (lx, ly) = (slot % self.tiles_side, slot / self.tiles_side);
            let any = (0..GP_TILE_CELLS).any(|cy| {
                let i = (ly * GP_TILE_CELLS + cy) * self.gside + lx * GP_TILE_CELLS;
                self.prec[i..i + GP_TILE_CELLS].iter().any(|&p| p != 0)
            });
            if any {
                let (tx, ty) = self.slot_tile(slot);
                if let Some(t) = self.tile(tx, ty, version) {
                    out.push(t);
                }
            }
        }
        out
    }

    /// Overwrites a tile from a checkpoint (a GP tile, with or without hit bits; values are
    /// restored to the quantisation bound). Returns false and changes nothing for an invalid
    /// tile, another encoding or a tile outside the grid. The tile is marked dirty.
    pub fn restore_tile(&mut self, tile: &Tile) -> bool {
        let Ok(enc) = tile.validate() else {
            return false;
        };
        if !enc.is_gp() || self.tile_slot(tile.tx, tile.ty).is_none() {
            return false;
        }
        if enc == TileEncoding::GpMeanVarHitsU8 {
            let bits = &tile.data[2 * GP_TILE_AREA..];
            let (m0x, m0y) = (
                tile.tx as i64 * TILE_CELLS as i64,
                tile.ty as i64 * TILE_CELLS as i64,
            );
            let cells: Vec<usize> = (0..TILE_CELLS * TILE_CELLS)
                .filter(|&k| hit_bit(bits, k))
                .filter_map(|k| {
                    let (cx, cy) = ((k % TILE_CELLS) as i64, (k / TILE_CELLS) as i64);
                    self.index(m0x + cx, m0y + cy)
                })
                .collect();
            self.mark_hits(&cells);
        }
        let g0x = tile.tx as i64 * GP_TILE_CELLS as i64;
        let g0y = tile.ty as i64 * GP_TILE_CELLS as i64;
        let cap = self.cfg.max_precision_ratio;
        for cy in 0..GP_TILE_CELLS {
            for cx in 0..GP_TILE_CELLS {
                let Some(i) = self.gp_index(g0x + cx as i64, g0y + cy as i64) else {
                    continue;
                };
                let k = cy * GP_TILE_CELLS + cx;
                let m = gp_dequantize_mean(tile.data[k]);
                let v = gp_dequantize_var_ratio(tile.data[GP_TILE_AREA + k]);
                let p = (1.0 / v.max(1.0 / cap)).min(cap);
                self.store_gp(i, p, m * p);
            }
        }
        if let Some(slot) = self.tile_slot(tile.tx, tile.ty) {
            self.dirty_share[slot] = true;
            self.dirty_fuse[slot] = true;
        }
        true
    }

    /// Test helper: sets the GP cell containing map cell `(gx, gy)` so that its view is
    /// (about) `v`.
    #[cfg(test)]
    pub(crate) fn set_cell(&mut self, gx: i64, gy: i64, v: i8) {
        let Some(i) = self.gp_index(gx.div_euclid(2), gy.div_euclid(2)) else {
            return;
        };
        if v == 0 {
            self.store_gp(i, 1.0, 0.0);
        } else {
            let p = self.cfg.max_precision_ratio;
            self.store_gp(i, p, p * (v as f32 / ipc_types::tiles::GP_VIEW_SCALE));
        }
    }
}
