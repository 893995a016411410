//! Step 6 of Algorithm 2, the prediction grid over the window: the observed classes (the
//! pass of step 1), then the unobserved cells inside the predicted hull (predicted free),
//! its boundary, the inflated walls and corners and the inferred obstacles (predicted
//! occupied).

use ipc_types::tiles::{CELL_M, LOGODDS_OCCUPIED_Q};

use super::geometry::{dist, span_at};
use super::{finite_or, HullConfig};
use crate::exploration::N8;
use crate::localization::OccupancyView;
use crate::mapping::{cell_center, CellRect};

/// Prediction class: unobserved and outside the predicted hull.
pub const OUTSIDE: u8 = 0;
/// Prediction class: observed free (`q < 0`).
pub const OBSERVED_FREE: u8 = 1;
/// Prediction class: observed occupied (`q ≥ LOGODDS_OCCUPIED_Q`).
pub const OBSERVED_OCC: u8 = 2;
/// Prediction class: unobserved, inside the predicted hull and reachable from the robot.
pub const PREDICTED_FREE: u8 = 3;
/// Prediction class: unobserved and predicted occupied (hull boundary, inflated walls and
/// corners, inferred obstacles).
pub const PREDICTED_OCC: u8 = 4;

/// Largest window side handled (cells); bigger windows are clipped around the robot.
pub(super) const MAX_SIDE: i64 = 4096;
/// Search radius (cells) for a free flood seed when the robot's own cell is not passable.
const SEED_SEARCH_CELLS: i64 = 10;

/// Window geometry.
#[derive(Debug, Clone, Copy)]
pub(super) struct Win {
    pub(super) rect: CellRect,
    pub(super) w: usize,
    pub(super) h: usize,
}

impl Win {
    pub(super) fn idx(&self, gx: i64, gy: i64) -> Option<usize> {
        self.rect
            .contains(gx, gy)
            .then(|| (gy - self.rect.min_gy) as usize * self.w + (gx - self.rect.min_gx) as usize)
    }

    pub(super) fn cell(&self, i: usize) -> (i64, i64) {
        (
            self.rect.min_gx + (i % self.w) as i64,
            self.rect.min_gy + (i / self.w) as i64,
        )
    }

    /// The in-window 8-neighbours of cell `i` in [`N8`] order (`None` off the window).
    /// Cells off the border take fixed offsets instead of a cell → index round trip per
    /// neighbour (with the floods of [`infer_obstacles`] and `find_regions`, that round
    /// trip was most of their cost on a 40 m office).
    #[inline]
    pub(super) fn n8(&self, i: usize) -> [Option<usize>; 8] {
        let (x, y) = (i % self.w, i / self.w);
        if x > 0 && y > 0 && x + 1 < self.w && y + 1 < self.h {
            let w = self.w as i64;
            return N8.map(|(dx, dy)| Some((i as i64 + dy * w + dx) as usize));
        }
        let (gx, gy) = self.cell(i);
        N8.map(|(dx, dy)| self.idx(gx + dx, gy + dy))
    }

    pub(super) fn idx_of_m(&self, p: (f64, f64)) -> Option<usize> {
        let gx = (p.0 / CELL_M).floor();
        let gy = (p.1 / CELL_M).floor();
        if !(gx.is_finite() && gy.is_finite() && gx.abs() < 1e12 && gy.abs() < 1e12) {
            return None;
        }
        self.idx(gx as i64, gy as i64)
    }
}

/// Clips a window to [`MAX_SIDE`] cells a side around the robot's cell.
pub(super) fn bound_rect(rect: CellRect, robot_xy: (f64, f64)) -> CellRect {
    let half = MAX_SIDE / 2;
    let (rx, ry) = crate::mapping::cell_of(robot_xy.0, robot_xy.1).unwrap_or((
        rect.min_gx / 2 + rect.max_gx / 2,
        rect.min_gy / 2 + rect.max_gy / 2,
    ));
    let clip = |lo: i64, hi: i64, c: i64| -> (i64, i64) {
        if hi.saturating_sub(lo) < MAX_SIDE {
            return (lo, hi);
        }
        let c = c.clamp(lo.saturating_add(half), hi.saturating_sub(half));
        (c - half, c - half + MAX_SIDE - 1)
    };
    let (min_gx, max_gx) = clip(rect.min_gx, rect.max_gx, rx);
    let (min_gy, max_gy) = clip(rect.min_gy, rect.max_gy, ry);
    CellRect {
        min_gx,
        min_gy,
        max_gx,
        max_gy,
    }
}

/// Step 1's pass over the window: the observed classes, the observed occupied cells and
/// the hull's input points (the two extreme observed cells of each row).
#[derive(Debug, Clone)]
pub(super) struct Observed {
    /// Class per window cell ([`OUTSIDE`], [`OBSERVED_FREE`] or [`OBSERVED_OCC`]).
    pub(super) class: Vec<u8>,
    /// Observed occupied cells `O_o`, row-major.
    pub(super) occupied: Vec<(i64, i64)>,
    /// Cell centres (m) of each row's extreme observed cells.
    pub(super) hull_pts: Vec<(f64, f64)>,
}

/// Classifies the window's cells of `map` (step 1).
pub(super) fn observe<V: OccupancyView + ?Sized>(map: &V, win: &Win) -> Observed {
    let rect = win.rect;
    let n = win.w * win.h;
    let mut class = vec![OUTSIDE; n];
    let mut occupied: Vec<(i64, i64)> = Vec::new();
    let mut hull_pts: Vec<(f64, f64)> = Vec::new();
    for ly in 0..win.h {
        let gy = rect.min_gy + ly as i64;
        let row = &mut class[ly * win.w..(ly + 1) * win.w];
        let mut ext: Option<(i64, i64)> = None;
        for (lx, c) in row.iter_mut().enumerate() {
            let gx = rect.min_gx + lx as i64;
            let q = map.cell(gx, gy);
            if q >= LOGODDS_OCCUPIED_Q {
                *c = OBSERVED_OCC;
                occupied.push((gx, gy));
            } else if q < 0 {
                *c = OBSERVED_FREE;
            } else {
                continue;
            }
            ext = Some(ext.map_or((gx, gx), |(a, _)| (a, gx)));
        }
        if let Some((a, b)) = ext {
            hull_pts.push(cell_center(a, gy));
            if b != a {
                hull_pts.push(cell_center(b, gy));
            }
        }
    }
    Observed {
        class,
        occupied,
        hull_pts,
    }
}

/// Step 6a: unobserved cells whose centre lies inside the predicted hull become predicted
/// free.
pub(super) fn fill_hull(win: &Win, class: &mut [u8], predicted_hull: &[(f64, f64)]) {
    let rect = win.rect;
    for ly in 0..win.h {
        let y = (rect.min_gy as f64 + ly as f64 + 0.5) * CELL_M;
        let Some((xl, xr)) = span_at(predicted_hull, y) else {
            continue;
        };
        let eps = 1e-9;
        let lo = ((xl - eps) / CELL_M - 0.5).ceil().max(rect.min_gx as f64);
        let hi = ((xr + eps) / CELL_M - 0.5).floor().min(rect.max_gx as f64);
        if lo.is_nan() || hi.is_nan() || lo > hi {
            continue;
        }
        for gx in lo as i64..=hi as i64 {
            let i = ly * win.w + (gx - rect.min_gx) as usize;
            if class[i] == OUTSIDE {
                class[i] = PREDICTED_FREE;
            }
        }
    }
}

/// Step 6b: unobserved cells the predicted hull's boundary passes through become predicted
/// occupied.
pub(super) fn mark_boundary(win: &Win, class: &mut [u8], predicted_hull: &[(f64, f64)]) {
    let m = predicted_hull.len();
    if m >= 2 {
        for k in 0..m {
            let (a, b) = (predicted_hull[k], predicted_hull[(k + 1) % m]);
            let steps = (dist(a, b) / (0.25 * CELL_M)).ceil().min(1e6) as usize;
            for s in 0..=steps {
                let t = if steps == 0 {
                    0.0
                } else {
                    s as f64 / steps as f64
                };
                let p = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
                if let Some(i) = win.idx_of_m(p) {
                    if class[i] == OUTSIDE || class[i] == PREDICTED_FREE {
                        class[i] = PREDICTED_OCC;
                    }
                }
            }
        }
    }
}

/// Step 6c: predicted-free cells within `inflate_m` of an observed occupied cell or a
/// projected corner (unseen wall depth) become predicted occupied.
pub(super) fn inflate(
    win: &Win,
    class: &mut [u8],
    occupied: &[(i64, i64)],
    corners: &[(f64, f64)],
    cfg: &HullConfig,
) {
    let dflt = HullConfig::default();
    let infl = finite_or(cfg.inflate_m, dflt.inflate_m).clamp(0.0, 2.0);
    let ri = (infl / CELL_M).floor() as i64;
    let offsets: Vec<(i64, i64)> = (-ri..=ri)
        .flat_map(|dy| (-ri..=ri).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| ((dx * dx + dy * dy) as f64).sqrt() * CELL_M <= infl + 1e-9)
        .collect();
    let corner_cells: Vec<(i64, i64)> = corners
        .iter()
        .map(|&(x, y)| ((x / CELL_M).floor() as i64, (y / CELL_M).floor() as i64))
        .collect();
    for &(gx, gy) in occupied.iter().chain(&corner_cells) {
        for &(dx, dy) in &offsets {
            if let Some(i) = win.idx(gx + dx, gy + dy) {
                if class[i] == PREDICTED_FREE {
                    class[i] = PREDICTED_OCC;
                }
            }
        }
    }
}

/// Step 6d: floods the passable cells 4-connected to the robot; predicted-free cells not
/// reached become predicted occupied (inferred obstacles). Returns the reached cells, or
/// `None` (nothing changed) when no passable cell is near the robot.
pub(super) fn infer_obstacles(
    win: &Win,
    class: &mut [u8],
    robot_xy: (f64, f64),
) -> Option<Vec<bool>> {
    let passable = |c: u8| c == OBSERVED_FREE || c == PREDICTED_FREE;
    let s = seed_cell(win, class, robot_xy, &passable)?;
    let mut reach = vec![false; class.len()];
    let mut stack = vec![s];
    reach[s] = true;
    while let Some(i) = stack.pop() {
        // The first four of N8 are the 4-neighbours.
        for j in win.n8(i).into_iter().take(4).flatten() {
            if !reach[j] && passable(class[j]) {
                reach[j] = true;
                stack.push(j);
            }
        }
    }
    for (c, &r) in class.iter_mut().zip(&reach) {
        if *c == PREDICTED_FREE && !r {
            *c = PREDICTED_OCC;
        }
    }
    Some(reach)
}

/// The robot's cell if passable, else the nearest passable cell within
/// [`SEED_SEARCH_CELLS`] (ties: row-major order).
fn seed_cell(
    win: &Win,
    class: &[u8],
    robot_xy: (f64, f64),
    passable: &dyn Fn(u8) -> bool,
) -> Option<usize> {
    let (rx, ry) = crate::mapping::cell_of(robot_xy.0, robot_xy.1)?;
    let mut best: Option<(i64, usize)> = None;
    for dy in -SEED_SEARCH_CELLS..=SEED_SEARCH_CELLS {
        for dx in -SEED_SEARCH_CELLS..=SEED_SEARCH_CELLS {
            let d2 = dx * dx + dy * dy;
            if d2 > SEED_SEARCH_CELLS * SEED_SEARCH_CELLS {
                continue;
            }
            if let Some(i) = win.idx(rx + dx, ry + dy) {
                if passable(class[i]) && best.is_none_or(|(b, _)| d2 < b) {
                    best = Some((d2, i));
                }
            }
        }
    }
    best.map(|(_, i)| i)
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{c, rect, Grid, FREE, OCC};
    use super::super::predict;
    use super::*;

    #[test]
    fn n8_is_idx_of_each_neighbour() {
        let win = Win {
            rect: rect(-3, 5, 4, 9),
            w: 8,
            h: 5,
        };
        for i in 0..win.w * win.h {
            let (gx, gy) = win.cell(i);
            let want = N8.map(|(dx, dy)| win.idx(gx + dx, gy + dy));
            assert_eq!(win.n8(i), want, "cell {i}");
        }
    }

    #[test]
    fn unreachable_pocket_is_inferred_obstacle() {
        // A fully seen 3 m room with a closed box (unknown inside) and an open unknown patch.
        let win = rect(-5, -5, 65, 65);
        let mut g = Grid::new(win);
        for gy in 0..=60 {
            for gx in 0..=60 {
                let wall = gx == 0 || gx == 60 || gy == 0 || gy == 60;
                let box_wall = (20..=32).contains(&gx)
                    && (20..=32).contains(&gy)
                    && (gx == 20 || gx == 32 || gy == 20 || gy == 32);
                let box_inside = (21..=31).contains(&gx) && (21..=31).contains(&gy);
                let patch = (40..=50).contains(&gx) && (40..=50).contains(&gy);
                let v = if wall || box_wall {
                    OCC
                } else if box_inside || patch {
                    0
                } else {
                    FREE
                };
                g.set(gx, gy, v);
            }
        }
        let pred = predict(&g, win, c(5, 5), &HullConfig::default());
        // Centre of the box: 5 cells from its walls, beyond the 2-cell inflation.
        assert_eq!(pred.class(26, 26), PREDICTED_OCC);
        for gy in 21..=31 {
            for gx in 21..=31 {
                assert_eq!(pred.class(gx, gy), PREDICTED_OCC, "({gx},{gy})");
            }
        }
        assert_eq!(pred.class(45, 45), PREDICTED_FREE);
        assert_eq!(pred.regions.len(), 1, "{:?}", pred.regions);
        let r = pred.regions[0];
        assert_eq!(r.cells, 121);
        assert!(dist(r.centroid, c(45, 45)) < 1e-9);
        assert_eq!(r.block, (2, 2));
        // Goal: an observed free cell touching the patch, nearest its centre (a side's middle).
        let gc = (
            (r.goal.0 / CELL_M).floor() as i64,
            (r.goal.1 / CELL_M).floor() as i64,
        );
        assert!(
            [(39, 45), (51, 45), (45, 39), (45, 51)].contains(&gc),
            "{gc:?}"
        );
        // A robot inside the box: its unknown inside is reachable, the room's patch is not.
        let boxed = predict(&g, win, c(26, 26), &HullConfig::default());
        assert_eq!(boxed.class(26, 26), PREDICTED_FREE);
        assert_eq!(boxed.class(45, 45), PREDICTED_OCC);
        assert!(boxed
            .regions
            .iter()
            .all(|r| dist(r.centroid, c(26, 26)) < 0.5));
        // A robot with no passable cell near (deep inside a wall block): no flood, no
        // inferred obstacles, no regions.
        let mut solid = Grid::new(win);
        for gy in 0..=60 {
            for gx in 0..=60 {
                let v = if gx < 30 {
                    OCC
                } else if gx < 50 {
                    FREE
                } else {
                    0
                };
                solid.set(gx, gy, v);
            }
        }
        let stuck = predict(&solid, win, c(5, 30), &HullConfig::default());
        assert!(stuck.regions.is_empty());
    }
}
