//! Step 3 of Algorithm 2: the lines `L_o`, a seeded progressive probabilistic Hough
//! transform on the contour cells `C_o`.

use ipc_types::tiles::CELL_M;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{finite_or, HullConfig};
use crate::scratch;

/// A line segment (m, the view's frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub a: (f64, f64),
    pub b: (f64, f64),
}

impl Segment {
    /// Length (m).
    pub fn length(&self) -> f64 {
        (self.b.0 - self.a.0).hypot(self.b.1 - self.a.1)
    }
}

/// Sanitised integer / metric parameters.
struct Params {
    threshold: i32,
    min_len_cells: f64,
    max_gap_cells: i64,
    rho_cells: f64,
    theta: f64,
    corridor: i64,
}

impl Params {
    fn of(cfg: &HullConfig) -> Params {
        let d = HullConfig::default();
        Params {
            threshold: cfg.hough_threshold.clamp(1, i32::MAX as u32) as i32,
            min_len_cells: (finite_or(cfg.hough_min_line_len_m, d.hough_min_line_len_m) / CELL_M)
                .max(0.0),
            max_gap_cells: (finite_or(cfg.hough_max_gap_m, d.hough_max_gap_m) / CELL_M)
                .round()
                .clamp(0.0, 1e4) as i64,
            rho_cells: (finite_or(cfg.hough_rho_m, d.hough_rho_m) / CELL_M).clamp(0.1, 100.0),
            theta: finite_or(cfg.hough_theta_rad, d.hough_theta_rad)
                .clamp(1e-3, std::f64::consts::FRAC_PI_2),
            corridor: (finite_or(cfg.hough_corridor_m, d.hough_corridor_m) / CELL_M)
                .round()
                .clamp(0.0, 10.0) as i64,
        }
    }
}

/// Progressive probabilistic Hough transform (Matas, Galambos, Kittler 2000; the OpenCV
/// `HoughLinesP` scheme) on grid cells. Points are visited in a seeded random order; each
/// still-present point votes into the (ρ, θ) accumulator; when its strongest bin reaches
/// `hough_threshold` the line through the point at that angle is walked both ways along a
/// corridor of `hough_corridor_m`, bridging runs of at most `hough_max_gap_m` missing cells;
/// the corridor's points are removed from the image and their votes withdrawn, and the
/// segment is output if it is at least `hough_min_line_len_m` long. One deviation from
/// Matas / OpenCV: the walk measures the extent on the *original* point set, so junction
/// cells already taken by an earlier line still count and segments reach their corners.
/// Output segments are refined by a total-least-squares fit of the removed points (endpoints
/// projected onto it) and returned in metric cell-centre coordinates, in detection order.
/// Deterministic for a given point set and seed (input order and duplicates do not matter);
/// point sets spanning more than 8192 cells a side return no lines.
pub fn progressive_probabilistic_hough(points: &[(i64, i64)], cfg: &HullConfig) -> Vec<Segment> {
    let Some((minx, miny, w, h)) = bounding_box(points) else {
        return Vec::new();
    };
    let p = Params::of(cfg);
    let mut acc = Accumulator::new(w, h, &p);
    let (mut img, mut order) = Image::new(points, minx, miny, w, h);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    order.shuffle(&mut rng);

    let mut out = Vec::new();
    for &(x0, y0) in &order {
        if !img.mask[y0 * w + x0] {
            continue;
        }
        let (max_val, max_n) = acc.vote(x0, y0, 1);
        img.voted[y0 * w + x0] = true;
        if max_val < p.threshold {
            continue;
        }
        let th = max_n as f64 * p.theta;
        let walk = Walk::new(x0, y0, th, p.corridor);
        let ext = walk.extent(&img, p.max_gap_cells);
        let (x0f, y0f, sx, sy) = (walk.x0f, walk.y0f, walk.sx, walk.sy);
        let len_cells = (ext[0] + ext[1]) as f64 * sx.hypot(sy);
        let good = len_cells >= p.min_len_cells;
        // Remove the corridor's points and withdraw their votes; the fit uses all of the
        // corridor's original points.
        let removed = walk.remove(ext, &mut img, &mut acc);
        if !good {
            continue;
        }
        let ea = (x0f + ext[0] as f64 * sx, y0f + ext[0] as f64 * sy);
        let eb = (x0f - ext[1] as f64 * sx, y0f - ext[1] as f64 * sy);
        let (ea, eb) = refine(&removed, ea, eb, (sx, sy));
        let to_m = |(x, y): (f64, f64)| {
            (
                (x + minx as f64 + 0.5) * CELL_M,
                (y + miny as f64 + 0.5) * CELL_M,
            )
        };
        out.push(Segment {
            a: to_m(eb),
            b: to_m(ea),
        });
    }
    out
}

/// The points' bounding box as `(min x, min y, width, height)` in cells; `None` for no
/// points or a box of 8192 cells or more a side.
fn bounding_box(points: &[(i64, i64)]) -> Option<(i64, i64, usize, usize)> {
    let &(fx, fy) = points.first()?;
    let (mut minx, mut maxx, mut miny, mut maxy) = (fx, fx, fy, fy);
    for &(x, y) in points {
        minx = minx.min(x);
        maxx = maxx.max(x);
        miny = miny.min(y);
        maxy = maxy.max(y);
    }
    let (Some(wi), Some(hi)) = (maxx.checked_sub(minx), maxy.checked_sub(miny)) else {
        return None;
    };
    if wi >= 8192 || hi >= 8192 {
        return None;
    }
    Some((minx, miny, wi as usize + 1, hi as usize + 1))
}

/// The (ρ, θ) vote accumulator.
struct Accumulator {
    /// `(cos θ, sin θ) / ρ-resolution` per angle bin.
    trig: Vec<(f64, f64)>,
    /// Offset of ρ = 0 in a row.
    zero: i64,
    /// ρ bins per angle.
    numrho: usize,
    /// Votes, one row of `numrho` bins per angle.
    votes: Vec<i32>,
}

impl Accumulator {
    /// An empty accumulator for a `w × h` cell image.
    fn new(w: usize, h: usize, p: &Params) -> Accumulator {
        let numangle = ((std::f64::consts::PI / p.theta).round() as usize).max(1);
        // θ ∈ [0, π) and 0 ≤ x < w, 0 ≤ y < h, so ρ = x cos θ + y sin θ lies in
        // [−w, hypot(w, h)]: the bins outside (a quarter to a half of a symmetric ±(w + h)
        // row) would never get a vote, and every bin costs 4 bytes of the agent's RSS.
        let zero = (w as f64 / p.rho_cells).ceil() as i64 + 1;
        let top = ((w as f64).hypot(h as f64) / p.rho_cells).ceil() as i64 + 1;
        let numrho = (zero + top + 1) as usize;
        let trig: Vec<(f64, f64)> = (0..numangle)
            .map(|n| {
                let (s, c) = (n as f64 * p.theta).sin_cos();
                (c / p.rho_cells, s / p.rho_cells)
            })
            .collect();
        Accumulator {
            trig,
            zero,
            numrho,
            votes: scratch::words(numangle * numrho, 0),
        }
    }

    /// Adds `delta` to every bin of the point `(x, y)`; returns the strongest of them as
    /// `(votes, angle index)` (ties: the lowest angle).
    fn vote(&mut self, x: usize, y: usize, delta: i32) -> (i32, usize) {
        let (xf, yf) = (x as f64, y as f64);
        let mut best = (i32::MIN, 0);
        for (n, &(c, s)) in self.trig.iter().enumerate() {
            let r = ((xf * c + yf * s).round() as i64 + self.zero) as usize;
            let a = &mut self.votes[n * self.numrho + r];
            *a += delta;
            if *a > best.0 {
                best = (*a, n);
            }
        }
        best
    }
}

/// The point images over the bounding box (row-major, `w × h` cells, shifted to the box's
/// corner).
struct Image {
    w: usize,
    h: usize,
    /// Points not yet removed by a line.
    mask: Vec<bool>,
    /// All points (the walk measures a line's extent on these).
    original: Vec<bool>,
    /// Points whose votes are in the accumulator.
    voted: Vec<bool>,
}

impl Drop for Image {
    fn drop(&mut self) {
        for bits in [&mut self.mask, &mut self.original, &mut self.voted] {
            scratch::BOOL.give(std::mem::take(bits));
        }
    }
}

impl Drop for Accumulator {
    fn drop(&mut self) {
        scratch::give_words(std::mem::take(&mut self.votes));
    }
}

impl Image {
    /// The image of `points` (box corner `(minx, miny)`, size `w × h`) and the points in it,
    /// deduplicated in row-major order.
    fn new(
        points: &[(i64, i64)],
        minx: i64,
        miny: i64,
        w: usize,
        h: usize,
    ) -> (Image, Vec<(usize, usize)>) {
        let mut mask = scratch::BOOL.filled(w * h, false);
        let voted = scratch::BOOL.filled(w * h, false);
        let mut order: Vec<(usize, usize)> = points
            .iter()
            .map(|&(x, y)| ((x - minx) as usize, (y - miny) as usize))
            .collect();
        order.sort_unstable_by_key(|&(x, y)| (y, x));
        order.dedup();
        for &(x, y) in &order {
            mask[y * w + x] = true;
        }
        let mut original = scratch::BOOL.take(w * h);
        original.extend_from_slice(&mask);
        let img = Image {
            w,
            h,
            mask,
            original,
            voted,
        };
        (img, order)
    }

    /// Whether `(cx, cy)` lies in the image and is set in `bits` (`mask` or `original`).
    fn present(&self, bits: &[bool], cx: i64, cy: i64) -> bool {
        let (w, h) = (self.w, self.h);
        cx >= 0
            && cy >= 0
            && (cx as usize) < w
            && (cy as usize) < h
            && bits[cy as usize * w + cx as usize]
    }
}

/// A candidate line through the point `(x0, y0)`, stepped one cell along its major axis per
/// unit of `t`.
struct Walk {
    x0f: f64,
    y0f: f64,
    /// Step per unit of `t` (±1 along the major axis).
    sx: f64,
    sy: f64,
    /// Whether x is the major axis (the corridor then extends along y).
    x_major: bool,
    /// Corridor half-width (cells).
    corridor: i64,
}

impl Walk {
    /// The line through `(x0, y0)` with normal angle `th`.
    fn new(x0: usize, y0: usize, th: f64, corridor: i64) -> Walk {
        let (dx, dy) = (-th.sin(), th.cos());
        let x_major = dx.abs() > dy.abs();
        let (sx, sy) = if x_major {
            (dx.signum(), dy / dx.abs())
        } else {
            (dx / dy.abs(), dy.signum())
        };
        let (x0f, y0f) = (x0 as f64, y0 as f64);
        Walk {
            x0f,
            y0f,
            sx,
            sy,
            x_major,
            corridor,
        }
    }

    /// The cell at step `t`.
    fn at(&self, t: i64) -> (i64, i64) {
        (
            (self.x0f + t as f64 * self.sx).round() as i64,
            (self.y0f + t as f64 * self.sy).round() as i64,
        )
    }

    /// The corridor's cells across the line at `(cx, cy)`.
    fn corridor_cells(&self, cx: i64, cy: i64) -> impl Iterator<Item = (i64, i64)> {
        let x_major = self.x_major;
        (-self.corridor..=self.corridor)
            .map(move |o| if x_major { (cx, cy + o) } else { (cx + o, cy) })
    }

    /// Walks both ways on the original points, bridging at most `max_gap_cells` empty steps;
    /// `ext[k]` = last step along direction k (`+t`, then `−t`) with a point in the corridor.
    fn extent(&self, img: &Image, max_gap_cells: i64) -> [i64; 2] {
        let (w, h) = (img.w, img.h);
        let mut ext = [0i64; 2];
        for (k, dir) in [1i64, -1].into_iter().enumerate() {
            let mut gap = 0;
            let mut t = 1i64;
            loop {
                let (cx, cy) = self.at(dir * t);
                if cx < 0 || cy < 0 || cx as usize >= w || cy as usize >= h {
                    break;
                }
                if self
                    .corridor_cells(cx, cy)
                    .any(|(qx, qy)| img.present(&img.original, qx, qy))
                {
                    gap = 0;
                    ext[k] = t;
                } else {
                    gap += 1;
                    if gap > max_gap_cells {
                        break;
                    }
                }
                t += 1;
            }
        }
        ext
    }

    /// Removes the corridor's points between the extents from the image and withdraws their
    /// votes; returns all of the corridor's original points (for the fit).
    fn remove(&self, ext: [i64; 2], img: &mut Image, acc: &mut Accumulator) -> Vec<(f64, f64)> {
        let w = img.w;
        let mut removed: Vec<(f64, f64)> = Vec::new();
        for t in -ext[1]..=ext[0] {
            let (cx, cy) = self.at(t);
            for (qx, qy) in self.corridor_cells(cx, cy) {
                if !img.present(&img.original, qx, qy) {
                    continue;
                }
                removed.push((qx as f64, qy as f64));
                if !img.present(&img.mask, qx, qy) {
                    continue;
                }
                let i = qy as usize * w + qx as usize;
                img.mask[i] = false;
                if img.voted[i] {
                    acc.vote(qx as usize, qy as usize, -1);
                    img.voted[i] = false;
                }
            }
        }
        removed
    }
}

/// Projects the walk's endpoints onto the total-least-squares line of the removed points
/// (kept as walked if the fit is degenerate or turns more than ~10° from the walk).
fn refine(
    pts: &[(f64, f64)],
    ea: (f64, f64),
    eb: (f64, f64),
    dir: (f64, f64),
) -> ((f64, f64), (f64, f64)) {
    if pts.len() < 3 {
        return (ea, eb);
    }
    let k = pts.len() as f64;
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x / k, b + y / k));
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for &(x, y) in pts {
        sxx += (x - mx) * (x - mx);
        syy += (y - my) * (y - my);
        sxy += (x - mx) * (y - my);
    }
    let phi = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let mut e = (phi.cos(), phi.sin());
    let (mut mx, mut my) = (mx, my);
    // Second pass without the points more than 0.75 cell off the first fit (cells of a
    // perpendicular wall caught by the corridor at a junction).
    let inliers: Vec<(f64, f64)> = pts
        .iter()
        .copied()
        .filter(|&(x, y)| ((x - mx) * -e.1 + (y - my) * e.0).abs() <= 0.75)
        .collect();
    if inliers.len() >= 3 && inliers.len() < pts.len() {
        let k = inliers.len() as f64;
        (mx, my) = inliers
            .iter()
            .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x / k, b + y / k));
        let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
        for &(x, y) in &inliers {
            sxx += (x - mx) * (x - mx);
            syy += (y - my) * (y - my);
            sxy += (x - mx) * (y - my);
        }
        let phi = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        e = (phi.cos(), phi.sin());
    }
    let dl = dir.0.hypot(dir.1);
    if !(e.0.is_finite() && e.1.is_finite() && dl > 0.0)
        || (e.0 * dir.0 + e.1 * dir.1).abs() / dl < 0.985
    {
        return (ea, eb);
    }
    let proj = |p: (f64, f64)| {
        let t = (p.0 - mx) * e.0 + (p.1 - my) * e.1;
        (mx + t * e.0, my + t * e.1)
    };
    (proj(ea), proj(eb))
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::c;
    use super::super::geometry::dist;
    use super::*;

    /// Whether `s` matches the cell-centre segment `a`–`b` (either orientation) within `tol` m.
    fn matches(s: &Segment, a: (f64, f64), b: (f64, f64), tol: f64) -> bool {
        (dist(s.a, a) <= tol && dist(s.b, b) <= tol) || (dist(s.a, b) <= tol && dist(s.b, a) <= tol)
    }

    #[test]
    fn hough_finds_rectangle_walls() {
        let mut pts = Vec::new();
        for gx in 0..=60 {
            pts.push((gx, 0));
            pts.push((gx, 40));
        }
        for gy in 1..40 {
            pts.push((0, gy));
            pts.push((60, gy));
        }
        let lines = progressive_probabilistic_hough(&pts, &HullConfig::default());
        assert_eq!(lines.len(), 4, "{lines:?}");
        let tol = 1.5 * CELL_M;
        for (a, b) in [
            (c(0, 0), c(60, 0)),
            (c(0, 40), c(60, 40)),
            (c(0, 0), c(0, 40)),
            (c(60, 0), c(60, 40)),
        ] {
            assert!(
                lines.iter().any(|s| matches(s, a, b, tol)),
                "no segment {a:?}–{b:?} in {lines:?}"
            );
        }
    }

    #[test]
    fn hough_finds_thick_diagonal_wall() {
        // A 2-cell thick wall at ~30°, 60 cells long.
        let mut pts = Vec::new();
        for k in 0..=60 {
            let x = k;
            let y = (k as f64 * 30f64.to_radians().tan()).round() as i64;
            pts.push((x, y));
            pts.push((x, y + 1));
        }
        let lines = progressive_probabilistic_hough(&pts, &HullConfig::default());
        assert_eq!(lines.len(), 1, "{lines:?}");
        let s = lines[0];
        let ang = (s.b.1 - s.a.1)
            .atan2(s.b.0 - s.a.0)
            .rem_euclid(std::f64::consts::PI);
        assert!(
            (ang - 30f64.to_radians()).abs() < 2f64.to_radians(),
            "angle {ang}"
        );
        assert!(s.length() > 0.9 * 60.0 / 30f64.to_radians().cos() * CELL_M);
    }

    #[test]
    fn hough_gap_splits_or_bridges() {
        // Cells 0..=40 and 50..=90: a gap of 9 missing cells (0.45 m).
        let pts: Vec<(i64, i64)> = (0..=40).chain(50..=90).map(|gx| (gx, 7)).collect();
        let small_gap = HullConfig {
            hough_max_gap_m: 0.3,
            ..HullConfig::default()
        };
        let lines = progressive_probabilistic_hough(&pts, &small_gap);
        assert_eq!(lines.len(), 2, "{lines:?}");
        let tol = 1.01 * CELL_M;
        assert!(
            lines.iter().any(|s| matches(s, c(0, 7), c(40, 7), tol)),
            "{lines:?}"
        );
        assert!(
            lines.iter().any(|s| matches(s, c(50, 7), c(90, 7), tol)),
            "{lines:?}"
        );
        let big_gap = HullConfig {
            hough_max_gap_m: 0.6,
            ..HullConfig::default()
        };
        let lines = progressive_probabilistic_hough(&pts, &big_gap);
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(matches(&lines[0], c(0, 7), c(90, 7), tol), "{lines:?}");
        // Too short for the minimum length: nothing.
        let short: Vec<(i64, i64)> = (0..5).map(|gx| (gx, 0)).collect();
        assert!(progressive_probabilistic_hough(&short, &HullConfig::default()).is_empty());
        assert!(progressive_probabilistic_hough(&[], &HullConfig::default()).is_empty());
    }

    #[test]
    fn hough_is_deterministic_and_order_independent() {
        let mut pts = Vec::new();
        for k in 0..80 {
            pts.push((k, (k * 3) / 5));
            pts.push((k, 50));
            pts.push((20, k / 2 + 10));
        }
        let cfg = HullConfig::default();
        let a = progressive_probabilistic_hough(&pts, &cfg);
        let mut rev = pts.clone();
        rev.reverse();
        rev.extend_from_slice(&pts[..10]);
        let b = progressive_probabilistic_hough(&rev, &cfg);
        assert!(!a.is_empty());
        assert_eq!(a, b);
    }
}
