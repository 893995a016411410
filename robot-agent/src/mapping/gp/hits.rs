//! The hit layer: which map cells a wall is drawn in (the GP keeps its mean and variance for
//! the exploration belief; walls are anchored to lidar returns, see
//! [`ipc_types::tiles::gp_hits_view`]).
//!
//! A cell's wall evidence is a quantised log-odds with the steps of the log-odds map
//! ([`crate::mapping::logodds::OCC_STEP`] per scan whose return ended in the cell,
//! [`crate::mapping::logodds::FREE_STEP`] per scan with a beam that passed through it within
//! [`CLEAR_TAIL_M`] of its own return), saturating at ±[`crate::mapping::logodds::CLAMP_Q`];
//! the cell is a wall while the evidence is at least
//! [`ipc_types::tiles::LOGODDS_OCCUPIED_Q`] (one return is enough, two passes undo it).
//! Without the passes a return was a wall for good, so every cell that a return ever ended
//! in — one scan taken from a pose a few centimetres off is enough — stayed a wall, and
//! walls grew one to two cells thick towards the robot: the bookstore's GP maps scored
//! 0.68–0.73 `map_ssim` where the log-odds maps of the same runs' poses scored 0.74–0.78.
//!
//! Passes are only counted near the return (the last [`CLEAR_TAIL_M`] before it, starting
//! half a cell in front of the measured surface so lidar noise does not clear the wall
//! itself): the cells a pose error smears a wall into lie there, and a short tail keeps the
//! cost at a few lookups per beam instead of a ray trace. Evidence is kept only for cells a
//! return ever ended in (a sparse map; a pass through a cell without evidence changes
//! nothing), and what is shared is still the bit (wall or not), so tiles and checkpoints
//! keep their format.

use rustc_hash::FxHashMap as HashMap;

use ipc_types::tiles::{
    gp_view, hits_view_of, CELL_M, GP_CELL_FACTOR, LOGODDS_OCCUPIED_Q, TILE_CELLS,
};

use super::GpMap;
use crate::mapping::logodds::{CLAMP_Q, FREE_STEP, OCC_STEP};

/// Passes are counted along the last this much of a beam before its return (m).
pub const CLEAR_TAIL_M: f64 = 0.15;
/// The first pass sample lies this far in front of the measured range (m): half a cell, so
/// a sample is in front of the wall surface unless the range erred by more than 2.5 σ of
/// the lidar's default noise.
const CLEAR_START_M: f64 = 0.5 * CELL_M;
/// Spacing of the pass samples along the beam (m).
const CLEAR_STEP_M: f64 = 0.5 * CELL_M;

/// Per-cell wall evidence of the cells a return ever ended in (dense view index → log-odds).
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct HitEvidence {
    cells: HashMap<usize, i8>,
}

impl HitEvidence {
    /// Sets a restored wall cell's evidence to one return's worth (a tile carries the bit only).
    pub(super) fn restore(&mut self, j: usize) {
        let e = self.cells.entry(j).or_insert(0);
        *e = (*e).max(OCC_STEP);
    }
}

/// The pass samples of a beam from `(x, y)` along `(c, s)` whose return is at range `r`:
/// distances from the sensor, nearest the return first.
pub(super) fn pass_samples(r: f64) -> impl Iterator<Item = f64> {
    let first = r - CLEAR_START_M;
    (0..)
        .map(move |k| first - k as f64 * CLEAR_STEP_M)
        .take_while(move |&t| t > 0.0 && t >= r - CLEAR_START_M - CLEAR_TAIL_M)
}

impl GpMap {
    /// Whether a lidar return ended in the map cell of dense view index `j` and the cell is
    /// still a wall (see the module docs).
    #[inline]
    pub(crate) fn hit(&self, j: usize) -> bool {
        self.hits
            .get(j / 64)
            .is_some_and(|w| w & (1 << (j % 64)) != 0)
    }

    /// Whether a global map cell is a wall of the hit layer.
    pub fn hit_cell(&self, gx: i64, gy: i64) -> bool {
        self.index(gx, gy).is_some_and(|j| self.hit(j))
    }

    /// Marks restored returns (a tile's hit bits) as walls.
    pub(super) fn mark_hits(&mut self, cells: &[usize]) {
        for &j in cells {
            self.evidence.restore(j);
            self.set_hit(j, true);
        }
    }

    /// One scan's evidence: `hit_cells` got a return, `pass_cells` had a beam pass through
    /// near its return (both dense view indices, any order, repeats allowed). A cell is
    /// updated once per scan and a return wins over a pass, as in the log-odds map.
    pub(super) fn apply_hit_evidence(
        &mut self,
        hit_cells: &mut Vec<usize>,
        pass_cells: &mut Vec<usize>,
    ) {
        hit_cells.sort_unstable();
        hit_cells.dedup();
        pass_cells.sort_unstable();
        pass_cells.dedup();
        for &j in hit_cells.iter() {
            let e = self.evidence.cells.entry(j).or_insert(0);
            *e = e.saturating_add(OCC_STEP).min(CLAMP_Q);
            let wall = *e >= LOGODDS_OCCUPIED_Q;
            self.set_hit(j, wall);
        }
        for &j in pass_cells.iter() {
            if hit_cells.binary_search(&j).is_ok() {
                continue;
            }
            let Some(e) = self.evidence.cells.get_mut(&j) else {
                continue;
            };
            *e = e.saturating_add(FREE_STEP).max(-CLAMP_Q);
            let wall = *e >= LOGODDS_OCCUPIED_Q;
            self.set_hit(j, wall);
        }
    }

    /// Sets or clears a cell's wall bit and refreshes its view and dirty flags.
    fn set_hit(&mut self, j: usize, wall: bool) {
        let Some(w) = self.hits.get_mut(j / 64) else {
            return;
        };
        let bit = 1u64 << (j % 64);
        if (*w & bit != 0) == wall {
            return;
        }
        if wall {
            *w |= bit;
        } else {
            *w &= !bit;
        }
        let (mx, my) = (j % self.side, j / self.side);
        let gi = (my / GP_CELL_FACTOR) * self.gside + mx / GP_CELL_FACTOR;
        let (m, v) = self.gp_value_at_index(gi);
        let q = hits_view_of(gp_view(m, v, self.cfg.theta), wall);
        let tslot = (my / TILE_CELLS) * self.tiles_side + mx / TILE_CELLS;
        self.dirty_share[tslot] = true;
        if self.view[j] != q {
            self.view[j] = q;
            self.dirty_fuse[tslot] = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pass_samples_lie_in_the_tail_in_front_of_the_surface() {
        let t: Vec<f64> = pass_samples(2.0).collect();
        assert_eq!(t.len(), 7);
        assert!((t[0] - (2.0 - 0.025)).abs() < 1e-12);
        assert!(t
            .iter()
            .all(|&x| (2.0 - 0.175 - 1e-12..=2.0 - 0.025).contains(&x)));
        // A return closer than the tail gives only samples in front of the sensor.
        assert!(pass_samples(0.05).all(|x| x > 0.0));
        assert_eq!(pass_samples(0.02).count(), 0);
    }
}
