//! The knowledge summary a robot shares (issue 15): which blocks of its own odom frame's map
//! it knows — seen itself or learned from teammates, directly or through their summaries.
//!
//! Knowing is idempotent (a block known twice is known once), so a summary can be passed on
//! from robot to robot without the double counting a relayed map would bring into the
//! fusion (Eq. 7): the receiver only stops treating those cells as frontiers. One bit per
//! block, row-major from (`min_bx`, `min_by`), least significant bit first.

use serde::{Deserialize, Serialize};

/// Blocks a summary may cover (2048 × 2048: 410 m across at 4 cells of 0.05 m).
pub const MAX_SUMMARY_BLOCKS: usize = 1 << 22;
/// Largest block side in cells.
pub const MAX_BLOCK_CELLS: u8 = 32;

#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct KnownSummary {
    /// Side of a block in map cells (1..=[`MAX_BLOCK_CELLS`]).
    pub block_cells: u8,
    /// Block coordinates of the first bit: block (bx, by) covers the cells
    /// `bx * block_cells .. (bx + 1) * block_cells` (and the same in y).
    pub min_bx: i32,
    pub min_by: i32,
    pub width: u16,
    pub height: u16,
    /// `ceil(width * height / 8)` bytes.
    pub bits: Vec<u8>,
}

impl KnownSummary {
    /// A summary of the blocks for which `known(bx, by)` holds inside the given block
    /// rectangle (`width` × `height` from (`min_bx`, `min_by`)).
    pub fn from_fn(
        block_cells: u8,
        (min_bx, min_by): (i32, i32),
        (width, height): (u16, u16),
        mut known: impl FnMut(i32, i32) -> bool,
    ) -> Self {
        let n = width as usize * height as usize;
        let mut bits = vec![0u8; n.div_ceil(8)];
        for y in 0..height as i32 {
            for x in 0..width as i32 {
                if known(min_bx + x, min_by + y) {
                    let i = y as usize * width as usize + x as usize;
                    bits[i / 8] |= 1 << (i % 8);
                }
            }
        }
        KnownSummary {
            block_cells,
            min_bx,
            min_by,
            width,
            height,
            bits,
        }
    }

    /// Whether block (bx, by) is known (false outside the rectangle).
    pub fn get(&self, bx: i64, by: i64) -> bool {
        let (x, y) = (bx - self.min_bx as i64, by - self.min_by as i64);
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return false;
        }
        let i = y as usize * self.width as usize + x as usize;
        self.bits.get(i / 8).is_some_and(|b| b >> (i % 8) & 1 == 1)
    }

    /// Number of known blocks.
    pub fn known_blocks(&self) -> usize {
        self.bits.iter().map(|b| b.count_ones() as usize).sum()
    }

    /// Checks the limits and the bit count.
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=MAX_BLOCK_CELLS).contains(&self.block_cells) {
            return Err(format!(
                "knowledge summary block of {} cells, outside 1..={MAX_BLOCK_CELLS}",
                self.block_cells
            ));
        }
        let n = self.width as usize * self.height as usize;
        if n > MAX_SUMMARY_BLOCKS {
            return Err(format!(
                "knowledge summary of {} × {} blocks, over the limit of {MAX_SUMMARY_BLOCKS}",
                self.width, self.height
            ));
        }
        if self.bits.len() != n.div_ceil(8) {
            return Err(format!(
                "knowledge summary of {} × {} blocks carries {} bytes, not {}",
                self.width,
                self.height,
                self.bits.len(),
                n.div_ceil(8)
            ));
        }
        let far = |m: i32, w: u16| (m as i64 + w as i64) * self.block_cells as i64;
        if far(self.min_bx, self.width).abs() > i32::MAX as i64
            || far(self.min_by, self.height).abs() > i32::MAX as i64
            || (self.min_bx as i64 * self.block_cells as i64).abs() > i32::MAX as i64
            || (self.min_by as i64 * self.block_cells as i64).abs() > i32::MAX as i64
        {
            return Err("knowledge summary lies outside the cell range".into());
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn limits_are_named() {
        let s = KnownSummary::from_fn(4, (0, 0), (3, 3), |x, y| x == y);
        assert_eq!(s.validate(), Ok(()));
        assert_eq!(s.known_blocks(), 3);
        let e = KnownSummary {
            block_cells: 0,
            ..s.clone()
        };
        assert!(e.validate().unwrap_err().contains("1..=32"));
        let e = KnownSummary {
            bits: vec![0; 5],
            ..s.clone()
        };
        assert!(e.validate().unwrap_err().contains("carries 5 bytes, not 2"));
        let e = KnownSummary {
            width: u16::MAX,
            height: u16::MAX,
            ..s.clone()
        };
        assert!(e.validate().unwrap_err().contains("over the limit"));
        let e = KnownSummary {
            min_bx: i32::MAX - 1,
            ..s
        };
        assert!(e.validate().unwrap_err().contains("outside the cell range"));
    }

    proptest! {
        /// `get` returns exactly what `from_fn` was told, and nothing outside.
        #[test]
        fn bits_round_trip(
            min_bx in -50i32..50, min_by in -50i32..50,
            w in 0u16..40, h in 0u16..40, seed in any::<u64>(),
        ) {
            let known = |x: i32, y: i32| {
                (x as i64 * 31 + y as i64 * 17 + seed as i64 % 97).rem_euclid(3) == 0
            };
            let s = KnownSummary::from_fn(4, (min_bx, min_by), (w, h), known);
            prop_assert_eq!(s.validate(), Ok(()));
            for y in min_by - 1..min_by + h as i32 + 1 {
                for x in min_bx - 1..min_bx + w as i32 + 1 {
                    let inside = x >= min_bx && y >= min_by
                        && x < min_bx + w as i32 && y < min_by + h as i32;
                    prop_assert_eq!(s.get(x as i64, y as i64), inside && known(x, y));
                }
            }
        }
    }
}
