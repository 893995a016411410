//! Cells the costmap has seen known: once a cell of the fused map is known (free,
//! uncertain or occupied) it no longer counts as unknown for frontiers, even when the
//! fused view later says unknown again.
//!
//! Why: the fused view is not monotone. A neighbour's frame is re-solved every few
//! seconds and its tiles move by centimetres, a GP cell's belief hovers at θ, a teammate's
//! tile is replaced by a newer one — and at the edge of what is known cells flip between
//! unknown and known from one replan to the next. The frontier clusters made of them come
//! and go, and a robot heading for one 4 m away turns to another 25 m away when it
//! vanishes and back when it returns (generated tuning house 1000, nearest-frontier: after
//! 97 % was explored, 1200–1500 s per robot on such goals and 2–10 goals reached in
//! 1800 s). Exploration only ever adds knowledge, so the frontier rule may keep it.
//!
//! The planner is unaffected (an unknown and an uncertain cell cost the same); only the
//! frontier rule, the enclosed-pocket test and the look counter read the difference.
//! One bit per cell over the map's extent.

use crate::mapping::CellRect;
use crate::planning::{CellClass, Costmap};

/// One bit per map cell: known at some replan.
#[derive(Debug, Clone, Default)]
pub struct KnownCells {
    rect: Option<CellRect>,
    width: usize,
    bits: Vec<u64>,
}

impl KnownCells {
    /// Whether the cell has been known.
    #[inline]
    pub fn get(&self, gx: i64, gy: i64) -> bool {
        self.index(gx, gy)
            .is_some_and(|i| self.bits[i / 64] >> (i % 64) & 1 == 1)
    }

    /// Marks every cell the costmap does not class unknown; `bounds` is the map's extent
    /// (allocated at the first call).
    pub fn mark(&mut self, cm: &Costmap, bounds: CellRect) {
        if self.rect.is_none() {
            let n = bounds.width() * bounds.height();
            self.rect = Some(bounds);
            self.width = bounds.width();
            self.bits = vec![0; n.div_ceil(64)];
        }
        for i in 0..cm.width() * cm.height() {
            if cm.class_at(i) == CellClass::Unknown {
                continue;
            }
            let (gx, gy) = cm.cell_of_index(i);
            if let Some(j) = self.index(gx, gy) {
                self.bits[j / 64] |= 1 << (j % 64);
            }
        }
    }

    fn index(&self, gx: i64, gy: i64) -> Option<usize> {
        let r = self.rect.as_ref()?;
        r.contains(gx, gy)
            .then(|| (gy - r.min_gy) as usize * self.width + (gx - r.min_gx) as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::CostmapConfig;

    #[test]
    fn a_cell_once_known_stays_known_and_nothing_else_is() {
        let rect = CellRect {
            min_gx: -5,
            min_gy: -5,
            max_gx: 5,
            max_gy: 5,
        };
        let bounds = CellRect {
            min_gx: -100,
            min_gy: -100,
            max_gx: 100,
            max_gy: 100,
        };
        let cm = Costmap::build(
            rect,
            &CostmapConfig::default(),
            |x, y| if x == 2 && y == -3 { -40 } else { 0 },
            &[],
        );
        let mut k = KnownCells::default();
        assert!(!k.get(2, -3));
        k.mark(&cm, bounds);
        assert!(k.get(2, -3));
        assert!(!k.get(3, -3) && !k.get(2, -2) && !k.get(1000, 0));
        // Unknown again in a later costmap: still known.
        let later = Costmap::build(rect, &CostmapConfig::default(), |_, _| 0, &[]);
        k.mark(&later, bounds);
        assert!(k.get(2, -3));
    }
}
