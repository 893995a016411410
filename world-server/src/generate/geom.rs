//! Cell rectangles, the drawing canvas and local frames of the generator.
//!
//! Everything here is in grid cells: `x` right, `y` up (`y = 0` is the bottom row, as in
//! [`crate::world::World`]); rectangles are half-open `[x0, x1) × [y0, y1)`.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// A half-open rectangle of cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Rect {
    pub x0: i32,
    pub y0: i32,
    pub x1: i32,
    pub y1: i32,
}

impl Rect {
    pub const fn new(x0: i32, y0: i32, x1: i32, y1: i32) -> Rect {
        Rect { x0, y0, x1, y1 }
    }
    pub fn w(&self) -> i32 {
        self.x1 - self.x0
    }
    pub fn h(&self) -> i32 {
        self.y1 - self.y0
    }
    pub fn area(&self) -> i64 {
        self.w().max(0) as i64 * self.h().max(0) as i64
    }
    pub fn is_empty(&self) -> bool {
        self.w() <= 0 || self.h() <= 0
    }
    pub fn long(&self) -> i32 {
        self.w().max(self.h())
    }
    pub fn short(&self) -> i32 {
        self.w().min(self.h())
    }
    pub fn contains(&self, x: i32, y: i32) -> bool {
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }
    pub fn contains_rect(&self, o: &Rect) -> bool {
        o.x0 >= self.x0 && o.x1 <= self.x1 && o.y0 >= self.y0 && o.y1 <= self.y1
    }
    pub fn intersects(&self, o: &Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }
    pub fn intersect(&self, o: &Rect) -> Rect {
        Rect::new(
            self.x0.max(o.x0),
            self.y0.max(o.y0),
            self.x1.min(o.x1),
            self.y1.min(o.y1),
        )
    }
    /// Grown by `d` cells on every side (shrunk for negative `d`).
    pub fn expand(&self, d: i32) -> Rect {
        Rect::new(self.x0 - d, self.y0 - d, self.x1 + d, self.y1 + d)
    }
    /// Squared distance from the centre of cell `(x, y)` to this rectangle's area, in cells².
    pub fn dist2_from_cell(&self, x: i32, y: i32) -> f64 {
        let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
        let dx = (self.x0 as f64 - px).max(0.0).max(px - self.x1 as f64);
        let dy = (self.y0 as f64 - py).max(0.0).max(py - self.y1 as f64);
        dx * dx + dy * dy
    }
    /// Squared distance from the point `(px, py)` (cell units) to this rectangle's area.
    pub fn dist2_from_point(&self, px: f64, py: f64) -> f64 {
        let dx = (self.x0 as f64 - px).max(0.0).max(px - self.x1 as f64);
        let dy = (self.y0 as f64 - py).max(0.0).max(py - self.y1 as f64);
        dx * dx + dy * dy
    }
    /// Centre in cells.
    pub fn center(&self) -> (f64, f64) {
        (
            (self.x0 + self.x1) as f64 / 2.0,
            (self.y0 + self.y1) as f64 / 2.0,
        )
    }
}

/// What a cell of a generated building is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Cell {
    /// Outside the building (written as unknown, 205).
    Outside,
    /// A wall (occupied, 0).
    Wall,
    /// Free floor (254).
    Free,
    /// Furniture, shelves, boxes, table legs (occupied, 0).
    Clutter,
}

/// The grid being drawn.
#[derive(Debug, Clone)]
pub struct Canvas {
    pub w: i32,
    pub h: i32,
    pub cells: Vec<Cell>,
}

impl Canvas {
    pub fn new(w: i32, h: i32, fill: Cell) -> Canvas {
        Canvas {
            w,
            h,
            cells: vec![fill; (w.max(0) as usize) * (h.max(0) as usize)],
        }
    }
    pub fn bounds(&self) -> Rect {
        Rect::new(0, 0, self.w, self.h)
    }
    pub fn idx(&self, x: i32, y: i32) -> usize {
        y as usize * self.w as usize + x as usize
    }
    /// The cell at `(x, y)`; outside the grid is [`Cell::Outside`].
    pub fn get(&self, x: i32, y: i32) -> Cell {
        if x < 0 || y < 0 || x >= self.w || y >= self.h {
            Cell::Outside
        } else {
            self.cells[self.idx(x, y)]
        }
    }
    /// Fills the part of `r` inside the grid.
    pub fn fill(&mut self, r: Rect, c: Cell) {
        let r = r.intersect(&self.bounds());
        for y in r.y0..r.y1 {
            let row = self.idx(0, y);
            for x in r.x0..r.x1 {
                self.cells[row + x as usize] = c;
            }
        }
    }
    /// Solid (anything but free floor), per cell.
    pub fn solid_mask(&self) -> Vec<bool> {
        self.cells.iter().map(|&c| c != Cell::Free).collect()
    }
}

/// A local frame over a global rectangle: local `u` runs along `len_u`, `v` along `len_v`.
/// Styles lay out in local coordinates (`Rect` with x = u, y = v) so one layout serves
/// every orientation and mirror image.
#[derive(Debug, Clone, Copy)]
pub struct Frame {
    pub global: Rect,
    pub transpose: bool,
    pub flip_u: bool,
    pub flip_v: bool,
}

impl Frame {
    /// A random mirror image over `global`; `u` is the long side when `long_u`.
    pub fn random(global: Rect, long_u: bool, rng: &mut ChaCha8Rng) -> Frame {
        let transpose = if long_u {
            global.h() > global.w()
        } else {
            rng.gen_bool(0.5)
        };
        Frame {
            global,
            transpose,
            flip_u: rng.gen_bool(0.5),
            flip_v: rng.gen_bool(0.5),
        }
    }
    pub fn len_u(&self) -> i32 {
        if self.transpose {
            self.global.h()
        } else {
            self.global.w()
        }
    }
    pub fn len_v(&self) -> i32 {
        if self.transpose {
            self.global.w()
        } else {
            self.global.h()
        }
    }
    /// The global rectangle of a local one (which may reach outside `[0, len)`).
    pub fn global_of(&self, r: Rect) -> Rect {
        let (lu, lv) = (self.len_u(), self.len_v());
        let (u0, u1) = if self.flip_u {
            (lu - r.x1, lu - r.x0)
        } else {
            (r.x0, r.x1)
        };
        let (v0, v1) = if self.flip_v {
            (lv - r.y1, lv - r.y0)
        } else {
            (r.y0, r.y1)
        };
        let g = self.global;
        if self.transpose {
            Rect::new(g.x0 + v0, g.y0 + u0, g.x0 + v1, g.y0 + u1)
        } else {
            Rect::new(g.x0 + u0, g.y0 + v0, g.x0 + u1, g.y0 + v1)
        }
    }
}

/// Splits `total` cells into pieces of `min..=max` cells separated by walls drawn by
/// `wall`: `(start, len)` of each piece. A piece that cannot be split cleanly stays whole
/// (so it may exceed `max`, never fall below `min` unless `total` does). With `big_p`, a
/// piece may grow to `1.8 × max` (an open-plan room, a meeting room).
pub fn split_run(
    total: i32,
    min: i32,
    max: i32,
    big_p: f64,
    rng: &mut ChaCha8Rng,
    mut wall: impl FnMut(&mut ChaCha8Rng) -> i32,
) -> Vec<(i32, i32)> {
    let mut out = Vec::new();
    let mut pos = 0;
    loop {
        let rem = total - pos;
        let max_here = if rng.gen_bool(big_p) {
            (max as f64 * 1.8) as i32
        } else {
            max
        };
        if rem <= max_here {
            out.push((pos, rem));
            break;
        }
        let t = wall(rng);
        let hi = max_here.min(rem - t - min);
        if hi < min {
            out.push((pos, rem));
            break;
        }
        let w = rng.gen_range(min..=hi);
        out.push((pos, w));
        pos += w + t;
    }
    out
}

/// Splits `total` cells into exactly `n` pieces of `lo..=hi` cells with the given walls
/// between them (`walls.len() == n - 1`), jittered around equal shares. `None` when it
/// cannot fit.
pub fn partition_exact(
    total: i32,
    n: usize,
    lo: i32,
    hi: i32,
    walls: &[i32],
    rng: &mut ChaCha8Rng,
) -> Option<Vec<(i32, i32)>> {
    if n == 0 || walls.len() + 1 != n {
        return None;
    }
    let space = total - walls.iter().sum::<i32>();
    if space < lo * n as i32 || space > hi * n as i32 {
        return None;
    }
    let base = space as f64 / n as f64;
    let mut lens: Vec<i32> = (0..n)
        .map(|_| {
            let j = rng.gen_range(-0.2..=0.2) * base;
            ((base + j).round() as i32).clamp(lo, hi)
        })
        .collect();
    // Walk the difference back one cell at a time over the pieces that can take it.
    let mut diff = space - lens.iter().sum::<i32>();
    let mut i = 0usize;
    let mut stall = 0usize;
    while diff != 0 && stall < 2 * n {
        let k = i % n;
        if diff > 0 && lens[k] < hi {
            lens[k] += 1;
            diff -= 1;
            stall = 0;
        } else if diff < 0 && lens[k] > lo {
            lens[k] -= 1;
            diff += 1;
            stall = 0;
        } else {
            stall += 1;
        }
        i += 1;
    }
    if diff != 0 {
        return None;
    }
    let mut out = Vec::with_capacity(n);
    let mut pos = 0;
    for (k, &l) in lens.iter().enumerate() {
        out.push((pos, l));
        pos += l + walls.get(k).copied().unwrap_or(0);
    }
    Some(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests may unwrap
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn frame_maps_every_mirror_inside_the_global_rect() {
        let g = Rect::new(10, 20, 40, 30);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..16 {
            let f = Frame::random(g, true, &mut rng);
            assert_eq!((f.len_u(), f.len_v()), (30, 10));
            let whole = f.global_of(Rect::new(0, 0, f.len_u(), f.len_v()));
            assert_eq!(whole, g);
            let part = f.global_of(Rect::new(2, 3, 5, 4));
            assert!(g.contains_rect(&part) && part.area() == 3);
        }
    }

    #[test]
    fn runs_and_partitions_fill_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for total in [40, 97, 300, 1000] {
            let p = split_run(total, 40, 100, 0.1, &mut rng, |_| 2);
            let last = p[p.len() - 1];
            assert_eq!(last.0 + last.1, total);
            for w in p.windows(2) {
                assert_eq!(w[0].0 + w[0].1 + 2, w[1].0);
            }
            assert!(p.iter().all(|&(_, l)| l >= 40 || total < 40));
        }
        let p = partition_exact(100, 4, 20, 30, &[1, 2, 3], &mut rng).unwrap();
        assert_eq!(p[3].0 + p[3].1, 100);
        assert!(p.iter().all(|&(_, l)| (20..=30).contains(&l)));
        assert!(partition_exact(100, 2, 10, 20, &[1], &mut rng).is_none());
    }
}
