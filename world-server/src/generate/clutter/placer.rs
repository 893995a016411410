//! Fairness-preserving placement of one item at a time.
//!
//! Before an item is drawn, a window around it (the item grown by more than every disc
//! radius and the coverage reach) is checked: for the free cells, the robot-disc cells
//! and the passage-disc corners, every 4-connected component inside the window must
//! still be one component after the item (so nothing outside the window can have been
//! cut off), and every free cell near the item must stay within reach of a robot-disc
//! cell. Adding solid only ever removes cells, so this local test preserves the global
//! guarantees.

use super::{ClutterKind, Placed};
use crate::generate::geom::{Canvas, Cell, Rect};

pub(super) struct Item {
    pub kind: ClutterKind,
    pub parts: Vec<Rect>,
    pub bbox: Rect,
}

impl Item {
    pub fn solid(kind: ClutterKind, r: Rect) -> Item {
        Item {
            kind,
            parts: vec![r],
            bbox: r,
        }
    }
    /// Legs in the corners of `top` (and mid-way along long sides over 2.2 m).
    pub fn table(kind: ClutterKind, top: Rect, res: f64) -> Item {
        let leg = |x: i32, y: i32| Rect::new(x, y, x + 1, y + 1);
        let (x0, y0, x1, y1) = (top.x0, top.y0, top.x1 - 1, top.y1 - 1);
        let mut parts = vec![leg(x0, y0), leg(x1, y0), leg(x0, y1), leg(x1, y1)];
        if top.w() as f64 * res > 2.2 {
            let xm = (x0 + x1) / 2;
            parts.extend([leg(xm, y0), leg(xm, y1)]);
        }
        if top.h() as f64 * res > 2.2 {
            let ym = (y0 + y1) / 2;
            parts.extend([leg(x0, ym), leg(x1, ym)]);
        }
        Item {
            kind,
            parts,
            bbox: top,
        }
    }
}

#[derive(Default)]
struct Scratch {
    /// Per window cell: free, robot disc, passage disc before (bits 0–2) and after (3–5).
    bits: Vec<u8>,
    old_runs: Runs,
    new_runs: Runs,
    map: Vec<u32>,
}

/// Places items while keeping the building fair.
pub struct Placer<'a> {
    canvas: &'a mut Canvas,
    reserved: Vec<bool>,
    cr: Vec<bool>,
    cp: Vec<bool>,
    rr2: f32,
    rp2: f32,
    reach: i32,
    spread: i32,
    margin: i32,
    scratch: Scratch,
    pub placed: Vec<Placed>,
}

impl<'a> Placer<'a> {
    /// `cr`, `cp`: the robot-disc and passage-disc masks of `canvas` as it is.
    pub fn new(
        canvas: &'a mut Canvas,
        cr: Vec<bool>,
        cp: Vec<bool>,
        rr: f64,
        rp: f64,
        reach: usize,
    ) -> Placer<'a> {
        let spread = rr.ceil() as i32;
        let reach = reach as i32;
        Placer {
            reserved: vec![false; canvas.cells.len()],
            canvas,
            cr,
            cp,
            rr2: (rr * rr) as f32,
            rp2: (rp * rp) as f32,
            reach,
            spread,
            margin: (rp.ceil() as i32 + 2).max(spread + 2 * reach + 1),
            scratch: Scratch::default(),
            placed: Vec::new(),
        }
    }
    /// Keeps `r` free of clutter.
    pub fn reserve(&mut self, r: Rect) {
        let r = r.intersect(&self.canvas.bounds());
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                let i = self.canvas.idx(x, y);
                self.reserved[i] = true;
            }
        }
    }

    /// Draws `item` in `room` (inside `within`) if the building stays fair.
    pub fn try_place(&mut self, item: Item, room: usize, within: Rect) -> bool {
        let bb = item.bbox;
        if bb.is_empty() || !within.contains_rect(&bb) || !self.canvas.bounds().contains_rect(&bb) {
            return false;
        }
        for y in bb.y0..bb.y1 {
            for x in bb.x0..bb.x1 {
                let i = self.canvas.idx(x, y);
                if self.canvas.cells[i] != Cell::Free || self.reserved[i] {
                    return false;
                }
            }
        }
        let win = bb.expand(self.margin).intersect(&self.canvas.bounds());
        let (ww, wh) = (win.w() as usize, win.h() as usize);
        let gw = self.canvas.w as usize;
        let s = &mut self.scratch;
        // Cells the item can change: within the passage radius of its footprint.
        let touched = bb.expand(self.rp2.sqrt().ceil() as i32 + 1);
        // Per window cell: the three masks before (bits 0–2) and after (bits 3–5).
        s.bits.clear();
        for ly in 0..wh {
            let y = win.y0 + ly as i32;
            let row = y as usize * gw + win.x0 as usize;
            for lx in 0..ww {
                let x = win.x0 + lx as i32;
                // Squared distances from the cell's centre and from its bottom-left corner
                // (where the passage disc sits) to the item.
                let (d, dc) = if touched.contains(x, y) {
                    item.parts
                        .iter()
                        .fold((f32::INFINITY, f32::INFINITY), |(d, dc), p| {
                            (
                                d.min(p.dist2_from_cell(x, y) as f32),
                                dc.min(p.dist2_from_point(x as f64, y as f64) as f32),
                            )
                        })
                } else {
                    (f32::INFINITY, f32::INFINITY)
                };
                let gi = row + lx;
                let (f, r, p) = (
                    self.canvas.cells[gi] == Cell::Free,
                    self.cr[gi],
                    self.cp[gi],
                );
                let mut b = f as u8 | (r as u8) << 1 | (p as u8) << 2;
                b |= ((f && d > 0.01) as u8) << 3;
                b |= ((r && d >= self.rr2) as u8) << 4;
                b |= ((p && dc >= self.rp2) as u8) << 5;
                s.bits.push(b);
            }
        }
        let region = bb.expand(self.spread + self.reach);
        let ok = (0..3).all(|m| !splits(s, ww, wh, 1 << m, 8 << m))
            && covered(s, win, region, self.reach);
        if !ok {
            return false;
        }
        for p in &item.parts {
            self.canvas.fill(*p, Cell::Clutter);
        }
        self.reserve(bb);
        for ly in 0..wh {
            let row = (win.y0 as usize + ly) * gw + win.x0 as usize;
            for lx in 0..ww {
                let b = self.scratch.bits[ly * ww + lx];
                self.cr[row + lx] = b & 16 != 0;
                self.cp[row + lx] = b & 32 != 0;
            }
        }
        self.placed.push(Placed {
            kind: item.kind,
            room,
            bbox: bb,
        });
        true
    }
}

/// True when some old component (4-connected, within the window, cells with bit `old`)
/// holds more than one new component (cells with bit `new`; new cells are old cells).
fn splits(s: &mut Scratch, ww: usize, wh: usize, old: u8, new: u8) -> bool {
    // Nothing removed: nothing split.
    if s.bits.iter().all(|&b| (b & old != 0) == (b & new != 0)) {
        return false;
    }
    let Scratch {
        bits,
        old_runs,
        new_runs,
        map,
        ..
    } = s;
    old_runs.label(bits, old, ww, wh);
    new_runs.label(bits, new, ww, wh);
    map.clear();
    map.resize(old_runs.runs.len(), u32::MAX);
    for k in 0..new_runs.runs.len() {
        let (y, x0, _) = new_runs.runs[k];
        // The old run of the same row that contains this new run.
        let row =
            &old_runs.runs[old_runs.row_start[y as usize]..old_runs.row_start[y as usize + 1]];
        let j = row.partition_point(|r| r.2 <= x0);
        let o = old_runs.root[old_runs.row_start[y as usize] + j] as usize;
        let n = new_runs.root[k];
        if map[o] == u32::MAX {
            map[o] = n;
        } else if map[o] != n {
            return true;
        }
    }
    false
}

/// Runs of a window's mask, labelled by 4-connected component (union-find over runs).
#[derive(Default)]
struct Runs {
    /// `(row, x0, x1)`, row by row, left to right.
    runs: Vec<(u32, u32, u32)>,
    /// Index of each row's first run; one more entry at the end.
    row_start: Vec<usize>,
    /// Component of each run (its smallest run index).
    root: Vec<u32>,
}

impl Runs {
    fn label(&mut self, bits: &[u8], bit: u8, w: usize, h: usize) {
        self.runs.clear();
        self.row_start.clear();
        self.root.clear();
        for y in 0..h {
            self.row_start.push(self.runs.len());
            let row = &bits[y * w..(y + 1) * w];
            let mut x = 0;
            while x < w {
                if row[x] & bit == 0 {
                    x += 1;
                    continue;
                }
                let x0 = x;
                while x < w && row[x] & bit != 0 {
                    x += 1;
                }
                self.runs.push((y as u32, x0 as u32, x as u32));
            }
        }
        self.row_start.push(self.runs.len());
        let root = &mut self.root;
        root.extend(0..self.runs.len() as u32);
        fn find(p: &mut [u32], mut i: u32) -> u32 {
            while p[i as usize] != i {
                p[i as usize] = p[p[i as usize] as usize];
                i = p[i as usize];
            }
            i
        }
        for y in 1..h {
            let (below, here) = (
                self.row_start[y - 1]..self.row_start[y],
                self.row_start[y]..self.row_start[y + 1],
            );
            let mut j = below.start;
            for k in here {
                let (_, a0, a1) = self.runs[k];
                while j < below.end && self.runs[j].2 <= a0 {
                    j += 1;
                }
                let mut m = j;
                while m < below.end && self.runs[m].1 < a1 {
                    let (ra, rb) = (find(root, k as u32), find(root, m as u32));
                    if ra != rb {
                        root[ra.max(rb) as usize] = ra.min(rb);
                    }
                    m += 1;
                }
            }
        }
        for k in 0..root.len() {
            root[k] = find(root, k as u32);
        }
    }
}

/// Every free cell of `region` (after the item) has a robot-disc cell (after the item)
/// within Chebyshev `reach`, all read inside the window `win`.
fn covered(s: &mut Scratch, win: Rect, region: Rect, reach: i32) -> bool {
    let (ww, wh) = (win.w() as usize, win.h() as usize);
    let robot: Vec<bool> = s.bits.iter().map(|&b| b & 16 != 0).collect();
    let near = crate::generate::fair::dilate(&robot, ww, wh, reach.max(0) as usize);
    let region = region.intersect(&win);
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            let l = (y - win.y0) as usize * ww + (x - win.x0) as usize;
            if s.bits[l] & 8 != 0 && !near[l] {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests may unwrap
mod tests {
    use super::*;
    use crate::generate::fair;

    /// A corridor 28 cells (1.4 m) high and 100 long inside one-cell walls.
    fn corridor() -> Canvas {
        let mut c = Canvas::new(100, 30, Cell::Wall);
        c.fill(Rect::new(1, 1, 99, 29), Cell::Free);
        c
    }

    fn placer(c: &mut Canvas) -> Placer<'_> {
        let (rr, rp, reach) = fair::radii(0.15, 0.7, 0.05);
        let solid = c.solid_mask();
        let cr = fair::clearance_mask(&solid, 100, 30, rr);
        let cp = fair::passage_mask(&solid, 100, 30, rp);
        Placer::new(c, cr, cp, rr, rp, reach)
    }

    fn fair_now(c: &Canvas) -> bool {
        fair::report(&c.solid_mask(), None, 100, 30, 0.15, 0.7, 0.05).is_fair()
    }

    #[test]
    fn clutter_never_narrows_a_passage_below_the_minimum() {
        let all = Rect::new(1, 1, 99, 29);
        let mut c = corridor();
        let mut p = placer(&mut c);
        // 15 cells deep leaves 13 (0.65 m): refused; 14 leaves 0.7 m: accepted.
        assert!(!p.try_place(
            Item::solid(ClutterKind::Box, Rect::new(40, 1, 50, 16)),
            0,
            all
        ));
        assert!(p.try_place(
            Item::solid(ClutterKind::Box, Rect::new(40, 1, 50, 15)),
            0,
            all
        ));
        // Anything from the other side now blocks it.
        assert!(!p.try_place(
            Item::solid(ClutterKind::Box, Rect::new(42, 27, 46, 29)),
            0,
            all
        ));
        assert_eq!(p.placed.len(), 1);
        assert!(fair_now(&c));
    }

    #[test]
    fn clutter_leaves_no_pocket_the_robot_cannot_reach() {
        let all = Rect::new(1, 1, 99, 29);
        let mut c = corridor();
        let mut p = placer(&mut c);
        // A shelf 0.1 m off the wall leaves a slot out of the robot's reach: refused.
        assert!(!p.try_place(
            Item::solid(ClutterKind::Shelf, Rect::new(30, 3, 55, 9)),
            0,
            all
        ));
        // Flush against the wall it is fine.
        assert!(p.try_place(
            Item::solid(ClutterKind::Shelf, Rect::new(30, 1, 55, 7)),
            0,
            all
        ));
        // A table's legs are one cell; the robot gets under it.
        // A table across the corridor's middle leaves 0.45 m beside its legs: refused.
        let across = Rect::new(75, 10, 95, 24);
        assert!(!p.try_place(Item::table(ClutterKind::Table, across, 0.05), 0, all));
        // Nor may it leave 0.46 m between its leg and the shelf's end.
        let by_shelf = Rect::new(57, 16, 77, 29);
        assert!(!p.try_place(Item::table(ClutterKind::Table, by_shelf, 0.05), 0, all));
        // Against the wall it leaves 0.75 m; its legs are one cell; the robot gets under it.
        let top = Rect::new(72, 16, 92, 29);
        assert!(p.try_place(Item::table(ClutterKind::Table, top, 0.05), 0, all));
        assert_eq!(c.get(72, 16), Cell::Clutter);
        assert_eq!(c.get(82, 22), Cell::Free);
        assert!(fair_now(&c));
    }

    #[test]
    fn reserved_and_occupied_cells_are_refused() {
        let all = Rect::new(1, 1, 99, 29);
        let mut c = corridor();
        let mut p = placer(&mut c);
        p.reserve(Rect::new(10, 1, 20, 29));
        assert!(!p.try_place(
            Item::solid(ClutterKind::Box, Rect::new(15, 1, 25, 5)),
            0,
            all
        ));
        assert!(!p.try_place(Item::solid(ClutterKind::Box, Rect::new(0, 1, 5, 5)), 0, all));
        // Outside `within`.
        assert!(!p.try_place(
            Item::solid(ClutterKind::Box, Rect::new(30, 1, 35, 5)),
            0,
            Rect::new(40, 1, 60, 29)
        ));
        assert!(p.try_place(
            Item::solid(ClutterKind::Box, Rect::new(30, 1, 35, 5)),
            0,
            all
        ));
    }
}
