//! Test maps shared by the stages' unit tests.

use crate::localization::OccupancyView;
use crate::mapping::{cell_center, CellRect};

/// A dense test map: value per cell of an inclusive rectangle, 0 elsewhere.
pub(super) struct Grid {
    rect: CellRect,
    q: Vec<i8>,
}

impl Grid {
    pub(super) fn new(rect: CellRect) -> Grid {
        Grid {
            rect,
            q: vec![0; rect.width() * rect.height()],
        }
    }
    pub(super) fn set(&mut self, gx: i64, gy: i64, v: i8) {
        if self.rect.contains(gx, gy) {
            let w = self.rect.width();
            self.q[(gy - self.rect.min_gy) as usize * w + (gx - self.rect.min_gx) as usize] = v;
        }
    }
}

impl OccupancyView for Grid {
    fn cell(&self, gx: i64, gy: i64) -> i8 {
        if !self.rect.contains(gx, gy) {
            return 0;
        }
        let w = self.rect.width();
        self.q[(gy - self.rect.min_gy) as usize * w + (gx - self.rect.min_gx) as usize]
    }
}

pub(super) const OCC: i8 = 40;
pub(super) const FREE: i8 = -40;

pub(super) fn rect(a: i64, b: i64, c: i64, d: i64) -> CellRect {
    CellRect {
        min_gx: a,
        min_gy: b,
        max_gx: c,
        max_gy: d,
    }
}

pub(super) fn c(gx: i64, gy: i64) -> (f64, f64) {
    cell_center(gx, gy)
}

/// `gx > 80 && gy > 55` (the robot saw the left and bottom walls and parts of the others).
pub(super) fn half_seen_room() -> (Grid, CellRect) {
    let win = rect(-10, -10, 130, 90);
    let mut g = Grid::new(win);
    for gy in 0..=80 {
        for gx in 0..=120 {
            if gx > 80 && gy > 55 {
                continue;
            }
            let wall = gx == 0 || gx == 120 || gy == 0 || gy == 80;
            g.set(gx, gy, if wall { OCC } else { FREE });
        }
    }
    (g, win)
}

/// A 20 m × 15 m bookstore-like window (400 × 300 cells): outer walls, ten shelves,
/// the left half and a strip along the bottom seen.
pub(super) fn bookstore() -> (Grid, CellRect) {
    let win = rect(0, 0, 399, 299);
    let mut g = Grid::new(win);
    let shelf = |gx: i64, gy: i64| {
        let rows = [50, 100, 150, 200, 250];
        rows.iter().any(|&r| (r..r + 4).contains(&gy))
            && ((40..=160).contains(&gx) || (240..=360).contains(&gx))
    };
    for gy in 0..300 {
        for gx in 0..400 {
            let seen = gx < 220 || gy < 40;
            if !seen {
                continue;
            }
            let wall = gx == 0 || gx == 399 || gy == 0 || gy == 299;
            g.set(gx, gy, if wall || shelf(gx, gy) { OCC } else { FREE });
        }
    }
    (g, win)
}
