//! Fairness of a grid for a robot disc: where the disc fits, whether those places are one
//! connected region, whether every free cell is near one of them, and how many loops the
//! free space has.
//!
//! For the robot, "fits" is [`crate::world::World::is_free_disc`] at a cell centre: the
//! exact distance from the centre to every solid cell's square (the grid's outside is
//! solid) is at least the radius. The passage disc is centred on cell corners instead:
//! a disc of radius `min_passage_m / 2` on the corner lattice passes a straight gap
//! exactly when the gap is at least `min_passage_m` wide (centres cannot tell a gap of
//! 2k cells from one of 2k − 1).

use serde::Serialize;

use crate::world::World;

/// The fairness figures of a grid (see the [module docs](super) for the guarantees).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FairReport {
    /// 4-connected components of the cells where a disc of `robot_clearance_m` fits.
    pub robot_components: usize,
    /// 4-connected components of the cell corners where a disc of `min_passage_m / 2`
    /// fits (corner `(x, y)` is cell `(x, y)`'s bottom-left corner).
    pub passage_components: usize,
    /// 4-connected components of the free cells.
    pub free_components: usize,
    /// Free cells farther than `ceil(clearance / res) + 1` cells (Chebyshev) from every
    /// place the robot disc fits: pockets the robot can neither enter nor touch.
    pub uncovered_free_cells: usize,
    /// Loops a robot can drive around: enclosed obstacles (of the disc-inflated grid)
    /// that contain a wall. Only counted for generated buildings.
    pub loops: usize,
}

impl FairReport {
    /// Fair: one region for the robot, one for the passage disc, one free region, no
    /// uncovered pocket.
    pub fn is_fair(&self) -> bool {
        self.robot_components == 1
            && self.passage_components == 1
            && self.free_components == 1
            && self.uncovered_free_cells == 0
    }
    /// What is unfair, for error messages.
    pub fn problems(&self) -> String {
        let mut v = Vec::new();
        if self.robot_components != 1 {
            v.push(format!(
                "{} regions for the robot disc",
                self.robot_components
            ));
        }
        if self.passage_components != 1 {
            v.push(format!(
                "{} regions for the passage disc",
                self.passage_components
            ));
        }
        if self.free_components != 1 {
            v.push(format!("{} free regions", self.free_components));
        }
        if self.uncovered_free_cells != 0 {
            v.push(format!(
                "{} free cells out of the robot's reach",
                self.uncovered_free_cells
            ));
        }
        v.join(", ")
    }
}

/// Offsets `(dy, half_width)` of the cells whose square is closer than `r` cells to a
/// cell's centre.
pub fn stencil(r: f64) -> Vec<(i32, i32)> {
    let r2 = r * r;
    let d = |k: i32| ((k.abs() as f64) - 0.5).max(0.0);
    let mut out = Vec::new();
    let mut dy = 0;
    while d(dy) * d(dy) < r2 {
        let mut hw = 0;
        while d(hw + 1).powi(2) + d(dy).powi(2) < r2 {
            hw += 1;
        }
        out.push((dy, hw));
        if dy != 0 {
            out.push((-dy, hw));
        }
        dy += 1;
    }
    out
}

/// Cells where a disc of `r` cells fits (see the module docs). `solid` is row-major.
pub fn clearance_mask(solid: &[bool], w: usize, h: usize, r: f64) -> Vec<bool> {
    // Per row, the distance (cells) from each cell to the nearest solid cell of that row,
    // the grid's edges counting as solid.
    let mut hd = vec![0u16; w * h];
    for y in 0..h {
        let row = &solid[y * w..(y + 1) * w];
        let d = &mut hd[y * w..(y + 1) * w];
        let mut last = 0usize; // distance to the nearest solid on the left (edge at −1)
        for x in 0..w {
            last = if row[x] { 0 } else { last + 1 };
            d[x] = last.min(u16::MAX as usize) as u16;
        }
        let mut next = 0usize;
        for x in (0..w).rev() {
            next = if row[x] { 0 } else { next + 1 };
            d[x] = d[x].min(next.min(u16::MAX as usize) as u16);
        }
    }
    let st = stencil(r);
    let mut out: Vec<bool> = solid.iter().map(|s| !s).collect();
    for y in 0..h {
        let o = &mut out[y * w..(y + 1) * w];
        for &(dy, hw) in &st {
            let yy = y as i64 + dy as i64;
            if yy < 0 || yy >= h as i64 {
                o.iter_mut().for_each(|v| *v = false);
                break;
            }
            let d = &hd[yy as usize * w..(yy as usize + 1) * w];
            // A solid at distance ≤ hw in that row (the edge sits at distance x + 1).
            let hw = hw.clamp(0, u16::MAX as i32) as u16;
            for (v, &dist) in o.iter_mut().zip(d) {
                *v &= dist > hw;
            }
        }
    }
    out
}

/// Cell corners where a disc of `r` cells fits: entry `(x, y)` is the bottom-left corner
/// of cell `(x, y)` (corners on the grid's edge never fit: the outside is solid).
pub fn passage_mask(solid: &[bool], w: usize, h: usize, r: f64) -> Vec<bool> {
    // Per row, for corner x (between cells x − 1 and x), the number of free cells to the
    // nearest solid one of that row (0 when a neighbour is solid or off the grid).
    let mut hd = vec![0u16; w * h];
    for y in 0..h {
        let row = &solid[y * w..(y + 1) * w];
        let d = &mut hd[y * w..(y + 1) * w];
        let mut left = 0usize; // free cells ending at x − 1
        for x in 0..w {
            d[x] = left.min(u16::MAX as usize) as u16;
            left = if row[x] { 0 } else { left + 1 };
        }
        let mut right = 0usize; // free cells starting at x
        for x in (0..w).rev() {
            right = if row[x] { 0 } else { right + 1 };
            d[x] = d[x].min(right.min(u16::MAX as usize) as u16);
        }
    }
    // Rows y + k and y − 1 − k are k away vertically; a solid square in them is closer
    // than r when its horizontal distance hd satisfies hd² + k² < r².
    let r2 = r * r;
    let mut rows = Vec::new();
    let mut k = 0i64;
    while ((k * k) as f64) < r2 {
        let mut hw = 0i64;
        while (((hw + 1) * (hw + 1) + k * k) as f64) < r2 {
            hw += 1;
        }
        rows.push((k, -1 - k, hw.min(u16::MAX as i64) as u16));
        k += 1;
    }
    let mut out: Vec<bool> = vec![true; w * h];
    for y in 0..h {
        let o = &mut out[y * w..(y + 1) * w];
        for &(up, down, hw) in &rows {
            for dy in [up, down] {
                let yy = y as i64 + dy;
                if yy < 0 || yy >= h as i64 {
                    o.iter_mut().for_each(|v| *v = false);
                    continue;
                }
                let d = &hd[yy as usize * w..(yy as usize + 1) * w];
                for (v, &dist) in o.iter_mut().zip(d) {
                    *v &= dist > hw;
                }
            }
        }
    }
    out
}

/// Number of 4-connected components of the `true` cells (runs per row, union-find).
pub fn count4(mask: &[bool], w: usize, h: usize) -> usize {
    let mut parent: Vec<usize> = Vec::new();
    let find = |p: &mut Vec<usize>, mut i: usize| {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    };
    let mut prev: Vec<(usize, usize, usize)> = Vec::new(); // (x0, x1, run id)
    let mut cur: Vec<(usize, usize, usize)> = Vec::new();
    let mut comps = 0usize;
    for y in 0..h {
        let row = &mask[y * w..(y + 1) * w];
        cur.clear();
        let mut x = 0;
        while x < w {
            if !row[x] {
                x += 1;
                continue;
            }
            let x0 = x;
            while x < w && row[x] {
                x += 1;
            }
            let id = parent.len();
            parent.push(id);
            comps += 1;
            cur.push((x0, x, id));
        }
        // Join with the overlapping runs of the row below.
        let mut j = 0;
        for &(a0, a1, a) in &cur {
            while j < prev.len() && prev[j].1 <= a0 {
                j += 1;
            }
            let mut k = j;
            while k < prev.len() && prev[k].0 < a1 {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, prev[k].2));
                if ra != rb {
                    parent[ra.max(rb)] = ra.min(rb);
                    comps -= 1;
                }
                k += 1;
            }
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    comps
}

/// Cells within Chebyshev distance `k` of a `true` cell.
pub fn dilate(mask: &[bool], w: usize, h: usize, k: usize) -> Vec<bool> {
    let run = |get: &dyn Fn(usize) -> bool, len: usize, out: &mut dyn FnMut(usize, bool)| {
        // Sliding count over [i − k, i + k].
        let mut count = 0usize;
        for i in 0..len.min(k) {
            count += get(i) as usize;
        }
        for i in 0..len {
            if i + k < len {
                count += get(i + k) as usize;
            }
            if i > k {
                count -= get(i - k - 1) as usize;
            }
            out(i, count > 0);
        }
    };
    let mut hor = vec![false; w * h];
    for y in 0..h {
        let row = &mask[y * w..(y + 1) * w];
        let dst = &mut hor[y * w..(y + 1) * w];
        run(&|x| row[x], w, &mut |x, v| dst[x] = v);
    }
    let mut out = vec![false; w * h];
    for x in 0..w {
        run(&|y| hor[y * w + x], h, &mut |y, v| out[y * w + x] = v);
    }
    out
}

/// Robot-disc radius and passage-disc radius in cells, and the coverage reach.
pub fn radii(robot_clearance_m: f64, min_passage_m: f64, res: f64) -> (f64, f64, usize) {
    let rr = robot_clearance_m / res;
    // Rounded to the nearest cell, so 0.7 m at 0.05 m is exactly 7 cells.
    let rp = (min_passage_m / 2.0 / res * 1e6).round() / 1e6;
    (rr, rp, rr.ceil() as usize + 1)
}

/// The fairness figures of a solid mask; `wall` marks the cells that count for loops
/// (`None`: loops are not counted).
pub fn report(
    solid: &[bool],
    wall: Option<&[bool]>,
    w: usize,
    h: usize,
    robot_clearance_m: f64,
    min_passage_m: f64,
    res: f64,
) -> FairReport {
    let (rr, rp, k) = radii(robot_clearance_m, min_passage_m, res);
    let cr = clearance_mask(solid, w, h, rr);
    let cp = passage_mask(solid, w, h, rp);
    report_masks(solid, &cr, &cp, wall, w, h, k)
}

/// [`report`] from the robot-disc and passage-disc masks; `k` is the coverage reach.
pub fn report_masks(
    solid: &[bool],
    cr: &[bool],
    cp: &[bool],
    wall: Option<&[bool]>,
    w: usize,
    h: usize,
    k: usize,
) -> FairReport {
    let free: Vec<bool> = solid.iter().map(|s| !s).collect();
    let cov = dilate(cr, w, h, k);
    FairReport {
        robot_components: count4(cr, w, h),
        passage_components: count4(cp, w, h),
        free_components: count4(&free, w, h),
        uncovered_free_cells: free.iter().zip(&cov).filter(|(f, c)| **f && !**c).count(),
        loops: wall.map_or(0, |wall| loops(cr, wall, w, h)),
    }
}

/// Enclosed 8-connected components of the cells where the robot does not fit, that
/// contain a wall cell (runs per row, union-find).
fn loops(cr: &[bool], wall: &[bool], w: usize, h: usize) -> usize {
    // Per run: parent, touches the border, holds a wall.
    let mut parent: Vec<usize> = Vec::new();
    let mut flags: Vec<(bool, bool)> = Vec::new();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let mut prev: Vec<(usize, usize, usize)> = Vec::new();
    let mut cur: Vec<(usize, usize, usize)> = Vec::new();
    for y in 0..h {
        let row = &cr[y * w..(y + 1) * w];
        let wrow = &wall[y * w..(y + 1) * w];
        cur.clear();
        let mut x = 0;
        while x < w {
            if row[x] {
                x += 1;
                continue;
            }
            let x0 = x;
            let mut has_wall = false;
            while x < w && !row[x] {
                has_wall |= wrow[x];
                x += 1;
            }
            let id = parent.len();
            parent.push(id);
            flags.push((y == 0 || y + 1 == h || x0 == 0 || x == w, has_wall));
            cur.push((x0, x, id));
        }
        let mut j = 0;
        for &(a0, a1, a) in &cur {
            // 8-connected: runs of the row below that overlap [a0 − 1, a1 + 1).
            while j < prev.len() && prev[j].1 < a0 {
                j += 1;
            }
            let mut k = j;
            while k < prev.len() && prev[k].0 <= a1 {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, prev[k].2));
                if ra != rb {
                    let (keep, gone) = (ra.min(rb), ra.max(rb));
                    parent[gone] = keep;
                    let f = flags[gone];
                    flags[keep].0 |= f.0;
                    flags[keep].1 |= f.1;
                }
                k += 1;
            }
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    (0..parent.len())
        .filter(|&i| parent[i] == i && !flags[i].0 && flags[i].1)
        .count()
}

/// The fairness figures of any world (loops not counted), e.g. to check a map file.
pub fn check_world(world: &World, robot_clearance_m: f64, min_passage_m: f64) -> FairReport {
    report(
        &world.occupied,
        None,
        world.width,
        world.height,
        robot_clearance_m,
        min_passage_m,
        world.resolution_m,
    )
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests may unwrap
mod tests {
    use super::*;

    #[test]
    fn clearance_matches_is_free_disc() {
        // A room with a pillar and a thin wall stub.
        let (w, h) = (40usize, 30usize);
        let mut occ = vec![false; w * h];
        for y in 0..h {
            for x in 0..w {
                let edge = x == 0 || y == 0 || x == w - 1 || y == h - 1;
                let pillar = (18..21).contains(&x) && (12..15).contains(&y);
                let stub = x == 30 && y < 14;
                occ[y * w + x] = edge || pillar || stub;
            }
        }
        let world = World::from_grid("t", w, h, 0.05, 0.0, 0.0, occ.clone());
        for r_m in [0.05, 0.15, 0.325] {
            let r = r_m / 0.05;
            let m = clearance_mask(&occ, w, h, r);
            for cy in 0..h {
                for cx in 0..w {
                    // Exactly at the radius, `is_free_disc`'s metres round either way.
                    let d = (0..w * h)
                        .filter(|&i| occ[i])
                        .map(|i| {
                            let dx = ((i % w) as f64 - cx as f64).abs() - 0.5;
                            let dy = ((i / w) as f64 - cy as f64).abs() - 0.5;
                            dx.max(0.0).hypot(dy.max(0.0))
                        })
                        .fold(f64::INFINITY, f64::min);
                    if (d - r).abs() < 1e-6 {
                        continue;
                    }
                    let (x, y) = world.cell_center(cx as i64, cy as i64);
                    assert_eq!(
                        m[cy * w + cx],
                        world.is_free_disc(x, y, r_m),
                        "r {r_m} cell ({cx}, {cy})"
                    );
                }
            }
        }
    }

    #[test]
    fn the_passage_disc_passes_gaps_of_its_diameter_exactly() {
        // A wall across a 20-cell-high room with a gap of g cells; disc of 7 cells (0.7 m).
        for g in 10..18usize {
            let (w, h) = (45usize, 22usize);
            let mut occ = vec![false; w * h];
            for y in 0..h {
                for x in 0..w {
                    let edge = x == 0 || y == 0 || x == w - 1 || y == h - 1;
                    let wall = x == 20 && !(1..1 + g).contains(&y);
                    occ[y * w + x] = edge || wall;
                }
            }
            let m = passage_mask(&occ, w, h, 7.0);
            assert_eq!(count4(&m, w, h), if g >= 14 { 1 } else { 2 }, "gap {g}");
            // Against the definition, corner by corner.
            for y in 0..h {
                for x in 0..w {
                    let fits = (0..w * h).filter(|&i| occ[i]).all(|i| {
                        let (cx, cy) = ((i % w) as f64, (i / w) as f64);
                        let dx = (cx - x as f64).max(0.0).max(x as f64 - cx - 1.0);
                        let dy = (cy - y as f64).max(0.0).max(y as f64 - cy - 1.0);
                        dx * dx + dy * dy >= 49.0
                    });
                    assert_eq!(m[y * w + x], fits, "gap {g} corner ({x}, {y})");
                }
            }
        }
    }

    #[test]
    fn dilation_and_labels() {
        let (w, h) = (7usize, 5usize);
        let mut m = vec![false; w * h];
        m[2 * w + 3] = true;
        let d = dilate(&m, w, h, 1);
        assert_eq!(d.iter().filter(|&&b| b).count(), 9);
        assert!(d[w + 2] && d[3 * w + 4] && !d[2 * w + 5]);
        let d = dilate(&m, w, h, 0);
        assert_eq!(d, m);
        m[2 * w + 5] = true;
        assert_eq!(count4(&m, w, h), 2);
        m[2 * w + 4] = true;
        assert_eq!(count4(&m, w, h), 1);
        // A U shape: one component whose arms meet only at the bottom.
        let mut u = vec![false; w * h];
        for y in 0..h {
            u[y * w + 1] = true;
            u[y * w + 5] = true;
        }
        u[1..6].iter_mut().for_each(|v| *v = true);
        assert_eq!(count4(&u, w, h), 1);
        u[3] = false;
        assert_eq!(count4(&u, w, h), 2);
        // Diagonal neighbours are not 4-connected.
        let mut d = vec![false; w * h];
        d[0] = true;
        d[w + 1] = true;
        assert_eq!(count4(&d, w, h), 2);
    }
}
