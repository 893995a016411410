//! Linearized convex hull prediction of the explorable space (paper Alg. 2, §V-D;
//! DESIGN §6.6).
//!
//! [`predict`] runs the algorithm on a window ([`CellRect`]) of the robot's i8 occupancy
//! view:
//!
//! 1. **Observed hull** `C = hull(O_f ∪ O_o)`: the convex hull (cell centres, CCW) of the
//!    observed cells — free (`q < 0`) and occupied (`q ≥ LOGODDS_OCCUPIED_Q`). Unknown and
//!    uncertain (`0 ≤ q < 10`) cells count as unobserved. Only the two extreme observed
//!    cells of each row enter the hull computation (same hull, `O(rows)` points).
//! 2. **Contour walls** `C_o`: occupied cells within `contour_band_m` of `C`'s boundary.
//! 3. **Lines** `L_o`: progressive probabilistic Hough transform
//!    ([`progressive_probabilistic_hough`], Matas et al. 2000) on `C_o`, seeded.
//! 4. **Projected corners** `I_o`: intersections of the extended lines of every pair of
//!    roughly perpendicular segments (angle within `corner_angle_tol_rad` of 90°: nearly
//!    parallel lines would meet unreasonably far away), kept when inside the window and within
//!    `corner_max_dist_m` of an observed cell.
//! 5. **Predicted hull** `hull(C ∪ I_o)`, linearized by Douglas–Peucker ([`linearize`]) to a
//!    few edges.
//! 6. **Prediction grid** over the window: observed cells keep their class; unobserved cells
//!    whose centre lies inside the predicted hull are predicted free; the cells the hull's
//!    boundary passes through, unobserved cells within `inflate_m` of an occupied cell or
//!    projected corner (unseen wall depth) and the inferred obstacles — predicted-free cells
//!    not 4-connected to the robot through free / predicted-free cells — are predicted
//!    occupied; the rest is outside.
//! 7. **Regions**: the remaining (reachable) predicted-free cells, split by a global grid of
//!    `region_cell_m` blocks (block-aligned, so a region keeps its identity while the window
//!    moves) and 4-connectivity inside a block; components smaller than `min_region_cells` are
//!    dropped. Each region's goal is a reachable observed-free cell next to it (see
//!    [`Region::goal`]).
//!
//! [`choose_region`] then picks the region maximising gain − travel cost − overlap with the
//! neighbours' announced goals. When the hull's boundary is open (observations end at the
//! lidar range with no wall to extend) nothing is predicted beyond it, so callers should fall
//! back to frontier goals when `regions` is empty.
//!
//! Cost: linear in the window's cells plus `O(lines²)` corner candidates; about 4 ms (release)
//! for a 400 × 300 cell window (see the `timing_*` tests).

use ipc_types::tiles::{CELL_M, LOGODDS_OCCUPIED_Q};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::N8;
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
const MAX_SIDE: i64 = 4096;
/// Search radius (cells) for a free flood seed when the robot's own cell is not passable.
const SEED_SEARCH_CELLS: i64 = 10;

/// Parameters of [`predict`] and [`progressive_probabilistic_hough`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HullConfig {
    /// Accumulator votes a (ρ, θ) bin needs before a line is walked. Default 10: a wall
    /// segment of the minimum length (10 cells) reaches it once most of its cells voted.
    pub hough_threshold: u32,
    /// Shortest accepted segment (m). Default 0.5: shelf sides and wall pieces, not the
    /// short runs of noise cells.
    pub hough_min_line_len_m: f64,
    /// Longest run of missing cells bridged inside one segment (m). Default 0.3: bridges
    /// occlusion holes and lidar dropouts, not a 0.8 m doorway.
    pub hough_max_gap_m: f64,
    /// Accumulator distance resolution (m). Default `CELL_M` (one cell).
    pub hough_rho_m: f64,
    /// Accumulator angle resolution (rad). Default 1°: < 1 cell drift over a 3 m wall.
    pub hough_theta_rad: f64,
    /// Half-width of the corridor walked along a candidate line (m). Default `CELL_M`:
    /// one cell either side absorbs 2–3 cell thick walls and the 1° angle quantisation.
    pub hough_corridor_m: f64,
    /// Seed of the random point order (the transform is randomised; seeded, it is
    /// deterministic). Default `0x5EA1`.
    pub seed: u64,
    /// Occupied cells within this distance of the observed hull's boundary form the
    /// contour `C_o` (m). Default 0.1 (two cells: both layers of a thick wall).
    pub contour_band_m: f64,
    /// Projected corners farther than this from every observed cell are dropped (m).
    /// Default 2.0: a corner hidden behind up to 2 m of unseen wall on the nearer of its two
    /// walls; farther extrapolations are mostly wrong.
    pub corner_max_dist_m: f64,
    /// Two segments are intersected only when their angle is within this of 90° (rad).
    /// Default 25°: rectilinear rooms with noisy lines, never nearly parallel lines.
    pub corner_angle_tol_rad: f64,
    /// Depth by which occupied cells and projected corners are inflated into unobserved
    /// cells (m). Default 0.1: the unseen thickness of a wall or shelf seen from one side.
    pub inflate_m: f64,
    /// Douglas–Peucker tolerance of the hull linearization (m). Default 0.1 (two cells:
    /// removes the staircase vertices of a digitised hull, keeps room corners).
    pub linearize_tolerance_m: f64,
    /// Side of the blocks predicted-free space is split into (m). Default 1.0: a region
    /// is about what one visit (5 m lidar) clears.
    pub region_cell_m: f64,
    /// Smaller regions are dropped (cells). Default 40 (0.1 m², a tenth of a block): slivers
    /// are not worth a trip.
    pub min_region_cells: usize,
    /// Goals keep this distance from observed occupied cells when possible (m). Default
    /// 0.2: outside the planner's lethal radius (0.105 m body + 0.05 m margin).
    pub goal_clearance_m: f64,
}

impl Default for HullConfig {
    fn default() -> Self {
        Self {
            hough_threshold: 10,
            hough_min_line_len_m: 0.5,
            hough_max_gap_m: 0.3,
            hough_rho_m: CELL_M,
            hough_theta_rad: 1f64.to_radians(),
            hough_corridor_m: CELL_M,
            seed: 0x5EA1,
            contour_band_m: 0.1,
            corner_max_dist_m: 2.0,
            corner_angle_tol_rad: 25f64.to_radians(),
            inflate_m: 0.1,
            linearize_tolerance_m: 0.1,
            region_cell_m: 1.0,
            min_region_cells: 40,
            goal_clearance_m: 0.2,
        }
    }
}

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

/// An unexplored predicted-free region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    /// Mean of the region's cell centres (m).
    pub centroid: (f64, f64),
    /// Number of predicted-free cells.
    pub cells: usize,
    /// Centre of the goal cell (m): the reachable observed-free cell 8-adjacent to the region
    /// nearest its centroid, preferring cells with `goal_clearance_m`; if no observed cell
    /// touches the region, the nearest such cell bordering any predicted-free space; if there
    /// is none at all, the region's own cell nearest its centroid.
    pub goal: (f64, f64),
    /// Index of the `region_cell_m` block holding the region (`floor(g / block_cells)`):
    /// stable while the window moves, usable for hysteresis.
    pub block: (i64, i64),
}

impl Region {
    /// Predicted-free area (m²).
    pub fn area_m2(&self) -> f64 {
        self.cells as f64 * CELL_M * CELL_M
    }
}

/// Everything [`predict`] computed (kept for goal choice and the debug image).
#[derive(Debug, Clone, PartialEq)]
pub struct HullPrediction {
    /// Convex hull (m, CCW) of the observed cells' centres.
    pub observed_hull: Vec<(f64, f64)>,
    /// Occupied cells within `contour_band_m` of the observed hull's boundary.
    pub contour_occupied: Vec<(i64, i64)>,
    /// Hough segments on the contour cells.
    pub lines: Vec<Segment>,
    /// Projected corners (m).
    pub corners: Vec<(f64, f64)>,
    /// Linearized hull of observations ∪ corners (m, CCW).
    pub predicted_hull: Vec<(f64, f64)>,
    /// The window of `predicted` (the requested one, clipped to 4096 cells a side).
    pub rect: CellRect,
    /// Class per cell of `rect`, row-major from `(min_gx, min_gy)`: [`OUTSIDE`],
    /// [`OBSERVED_FREE`], [`OBSERVED_OCC`], [`PREDICTED_FREE`], [`PREDICTED_OCC`].
    pub predicted: Vec<u8>,
    /// Unexplored reachable predicted-free regions, in row-major order of their first cell.
    pub regions: Vec<Region>,
}

impl HullPrediction {
    /// Class of a global cell (`OUTSIDE` outside the window).
    pub fn class(&self, gx: i64, gy: i64) -> u8 {
        if !self.rect.contains(gx, gy) {
            return OUTSIDE;
        }
        let i =
            (gy - self.rect.min_gy) as usize * self.rect.width() + (gx - self.rect.min_gx) as usize;
        self.predicted[i]
    }
}

/// Weights of [`choose_region`]: utility = `gain_weight·gain − cost_weight·travel −
/// overlap_weight·overlap`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Utility {
    /// Per unit of the caller's gain. Default 3 (gain in m² of unknown area: a full 1 m block
    /// is worth 3 m of travel, the rrt_exploration ratio).
    pub gain_weight: f64,
    /// Per metre of travel. Default 1.
    pub cost_weight: f64,
    /// Per unit of overlap (0..1 per neighbour goal). Default 5: a region a neighbour already
    /// heads for is worth less than any free one nearby.
    pub overlap_weight: f64,
    /// Neighbour goals closer than this overlap a region (m). Default 1.5 (1.5 blocks).
    pub overlap_radius_m: f64,
}

impl Default for Utility {
    fn default() -> Self {
        Self {
            gain_weight: 3.0,
            cost_weight: 1.0,
            overlap_weight: 5.0,
            overlap_radius_m: 1.5,
        }
    }
}

/// Picks the region of maximal utility (ties: lowest index). `gains[i]` is supplied by the
/// caller (GP variance sum or unknown area); `travel_m[i] == None` marks an unreachable
/// region (skipped); regions with a missing or non-finite gain or travel are skipped too.
/// A region's overlap sums over the neighbour goals `max(0, 1 − d/r)` with `d` the distance
/// from the goal to the nearer of the region's centroid and goal, `r = overlap_radius_m`.
pub fn choose_region(
    regions: &[Region],
    gains: &[f64],
    travel_m: &[Option<f64>],
    neighbour_goals: &[(f64, f64)],
    u: &Utility,
) -> Option<usize> {
    let r = u.overlap_radius_m;
    let mut best: Option<(usize, f64)> = None;
    for (i, reg) in regions.iter().enumerate() {
        let (Some(&gain), Some(&Some(travel))) = (gains.get(i), travel_m.get(i)) else {
            continue;
        };
        if !gain.is_finite() || !travel.is_finite() {
            continue;
        }
        let mut overlap = 0.0;
        if r.is_finite() && r > 0.0 {
            for &g in neighbour_goals {
                let d = dist(reg.centroid, g).min(dist(reg.goal, g));
                if d.is_finite() {
                    overlap += (1.0 - d / r).max(0.0);
                }
            }
        }
        let util = u.gain_weight * gain - u.cost_weight * travel - u.overlap_weight * overlap;
        if !util.is_finite() {
            continue;
        }
        if best.is_none_or(|(_, b)| util > b) {
            best = Some((i, util));
        }
    }
    best.map(|(i, _)| i)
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

fn finite_or(x: f64, default: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        default
    }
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
/// cells already taken by an earlier line still count and segments reach their corners. Output segments are
/// refined by a total-least-squares fit of the removed points (endpoints projected onto it)
/// and returned in metric cell-centre coordinates, in detection order.
/// Deterministic for a given point set and seed (input order and duplicates do not matter);
/// point sets spanning more than 8192 cells a side return no lines.
pub fn progressive_probabilistic_hough(points: &[(i64, i64)], cfg: &HullConfig) -> Vec<Segment> {
    let Some(&(fx, fy)) = points.first() else {
        return Vec::new();
    };
    let (mut minx, mut maxx, mut miny, mut maxy) = (fx, fx, fy, fy);
    for &(x, y) in points {
        minx = minx.min(x);
        maxx = maxx.max(x);
        miny = miny.min(y);
        maxy = maxy.max(y);
    }
    let (Some(wi), Some(hi)) = (maxx.checked_sub(minx), maxy.checked_sub(miny)) else {
        return Vec::new();
    };
    if wi >= 8192 || hi >= 8192 {
        return Vec::new();
    }
    let (w, h) = (wi as usize + 1, hi as usize + 1);
    let p = Params::of(cfg);
    let numangle = ((std::f64::consts::PI / p.theta).round() as usize).max(1);
    let half = ((w + h) as f64 / p.rho_cells).ceil() as i64 + 1;
    let numrho = (2 * half + 1) as usize;
    let trig: Vec<(f64, f64)> = (0..numangle)
        .map(|n| {
            let (s, c) = (n as f64 * p.theta).sin_cos();
            (c / p.rho_cells, s / p.rho_cells)
        })
        .collect();
    let mut acc = vec![0i32; numangle * numrho];
    let mut mask = vec![false; w * h];
    let mut voted = vec![false; w * h];
    let mut order: Vec<(usize, usize)> = points
        .iter()
        .map(|&(x, y)| ((x - minx) as usize, (y - miny) as usize))
        .collect();
    order.sort_unstable_by_key(|&(x, y)| (y, x));
    order.dedup();
    for &(x, y) in &order {
        mask[y * w + x] = true;
    }
    let original = mask.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    order.shuffle(&mut rng);

    let vote = |acc: &mut [i32], x: usize, y: usize, delta: i32| -> (i32, usize) {
        let (xf, yf) = (x as f64, y as f64);
        let mut best = (i32::MIN, 0);
        for (n, &(c, s)) in trig.iter().enumerate() {
            let r = ((xf * c + yf * s).round() as i64 + half) as usize;
            let a = &mut acc[n * numrho + r];
            *a += delta;
            if *a > best.0 {
                best = (*a, n);
            }
        }
        best
    };
    let present = |mask: &[bool], cx: i64, cy: i64| -> bool {
        cx >= 0
            && cy >= 0
            && (cx as usize) < w
            && (cy as usize) < h
            && mask[cy as usize * w + cx as usize]
    };

    let mut out = Vec::new();
    for &(x0, y0) in &order {
        if !mask[y0 * w + x0] {
            continue;
        }
        let (max_val, max_n) = vote(&mut acc, x0, y0, 1);
        voted[y0 * w + x0] = true;
        if max_val < p.threshold {
            continue;
        }
        let th = max_n as f64 * p.theta;
        let (dx, dy) = (-th.sin(), th.cos());
        let x_major = dx.abs() > dy.abs();
        let (sx, sy) = if x_major {
            (dx.signum(), dy / dx.abs())
        } else {
            (dx / dy.abs(), dy.signum())
        };
        let (x0f, y0f) = (x0 as f64, y0 as f64);
        let at = |t: i64| -> (i64, i64) {
            (
                (x0f + t as f64 * sx).round() as i64,
                (y0f + t as f64 * sy).round() as i64,
            )
        };
        let corridor_cells = |cx: i64, cy: i64| {
            (-p.corridor..=p.corridor)
                .map(move |o| if x_major { (cx, cy + o) } else { (cx + o, cy) })
        };
        // Walk both ways; ext[k] = last step along direction k with a point in the corridor.
        let mut ext = [0i64; 2];
        for (k, dir) in [1i64, -1].into_iter().enumerate() {
            let mut gap = 0;
            let mut t = 1i64;
            loop {
                let (cx, cy) = at(dir * t);
                if cx < 0 || cy < 0 || cx as usize >= w || cy as usize >= h {
                    break;
                }
                if corridor_cells(cx, cy).any(|(qx, qy)| present(&original, qx, qy)) {
                    gap = 0;
                    ext[k] = t;
                } else {
                    gap += 1;
                    if gap > p.max_gap_cells {
                        break;
                    }
                }
                t += 1;
            }
        }
        let len_cells = (ext[0] + ext[1]) as f64 * sx.hypot(sy);
        let good = len_cells >= p.min_len_cells;
        // Remove the corridor's points and withdraw their votes; the fit uses all of the
        // corridor's original points.
        let mut removed: Vec<(f64, f64)> = Vec::new();
        for t in -ext[1]..=ext[0] {
            let (cx, cy) = at(t);
            for (qx, qy) in corridor_cells(cx, cy) {
                if !present(&original, qx, qy) {
                    continue;
                }
                removed.push((qx as f64, qy as f64));
                if !present(&mask, qx, qy) {
                    continue;
                }
                let i = qy as usize * w + qx as usize;
                mask[i] = false;
                if voted[i] {
                    vote(&mut acc, qx as usize, qy as usize, -1);
                    voted[i] = false;
                }
            }
        }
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

fn cross(o: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

/// Convex hull by Andrew's monotone chain: CCW, starting at the lowest-x (then lowest-y)
/// point, without collinear or duplicate vertices. Non-finite points are ignored; fewer than
/// three distinct points come back sorted (0, 1 or 2 points).
pub fn convex_hull(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut p: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|q| q.0.is_finite() && q.1.is_finite())
        .collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(2 * p.len());
    for &q in &p {
        while hull.len() >= 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(q);
    }
    let lower = hull.len() + 1;
    for &q in p.iter().rev().skip(1) {
        while hull.len() >= lower && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(q);
    }
    hull.pop();
    hull
}

/// Distance from `p` to the segment `a`–`b`.
fn seg_dist(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (ux, uy) = (b.0 - a.0, b.1 - a.1);
    let l2 = ux * ux + uy * uy;
    let t = if l2 > 0.0 {
        (((p.0 - a.0) * ux + (p.1 - a.1) * uy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, (a.0 + t * ux, a.1 + t * uy))
}

/// Distance from `p` to the boundary of a closed polygon (∞ for an empty one).
fn boundary_dist(p: (f64, f64), poly: &[(f64, f64)]) -> f64 {
    match poly.len() {
        0 => f64::INFINITY,
        1 => dist(p, poly[0]),
        n => (0..n)
            .map(|i| seg_dist(p, poly[i], poly[(i + 1) % n]))
            .fold(f64::INFINITY, f64::min),
    }
}

/// Closed-polygon Douglas–Peucker: keeps the first vertex and the vertex farthest from it,
/// then recursively every vertex farther than `tol_m` from the chord of its chain. The result
/// is a subset of the vertices in their order (a convex CCW input stays convex CCW); at least
/// a triangle is kept when the input has an area. Non-finite vertices are dropped; a
/// non-positive or non-finite tolerance returns the (cleaned) polygon unchanged.
pub fn linearize(polygon: &[(f64, f64)], tol_m: f64) -> Vec<(f64, f64)> {
    let mut p: Vec<(f64, f64)> = polygon
        .iter()
        .copied()
        .filter(|q| q.0.is_finite() && q.1.is_finite())
        .collect();
    p.dedup();
    while p.len() > 1 && p.first() == p.last() {
        p.pop();
    }
    let n = p.len();
    if n <= 3 || !(tol_m.is_finite() && tol_m > 0.0) {
        return p;
    }
    // Anchors: two vertices far apart (the farthest from vertex 0, then the farthest from
    // that one), so no arbitrary vertex is kept just for being first.
    let farthest = |from: usize| {
        (0..n)
            .max_by(|&i, &j| {
                dist(p[from], p[i])
                    .total_cmp(&dist(p[from], p[j]))
                    .then(j.cmp(&i))
            })
            .unwrap_or(from)
    };
    let a0 = farthest(0);
    let b0 = farthest(a0);
    let (first, far) = (a0.min(b0), a0.max(b0));
    if first == far {
        return p;
    }
    let mut keep = vec![false; n];
    keep[first] = true;
    keep[far] = true;
    // Chains as (start, end) positions along the closed polygon; positions ≥ n wrap.
    let mut stack = vec![(first, far), (far, first + n)];
    while let Some((s, e)) = stack.pop() {
        let (a, b) = (p[s % n], p[e % n]);
        let mut best = (0.0, 0usize);
        for i in s + 1..e {
            let d = seg_dist(p[i % n], a, b);
            if d > best.0 {
                best = (d, i);
            }
        }
        if best.0 > tol_m {
            keep[best.1 % n] = true;
            stack.push((s, best.1));
            stack.push((best.1, e));
        }
    }
    let mut out: Vec<(f64, f64)> = p
        .iter()
        .zip(&keep)
        .filter_map(|(&q, &k)| k.then_some(q))
        .collect();
    if out.len() < 3 {
        // Keep a triangle: the vertex farthest from the chord, if any has an offset.
        let (a, b) = (p[first], p[far]);
        let (d, i) = (0..n)
            .map(|i| (seg_dist(p[i], a, b), i))
            .fold((0.0, 0), |m, x| if x.0 > m.0 { x } else { m });
        if d > 0.0 {
            keep[i] = true;
            out = p
                .iter()
                .zip(&keep)
                .filter_map(|(&q, &k)| k.then_some(q))
                .collect();
        }
    }
    out
}

/// x-interval of a convex polygon at height `y` (`None` if the line misses it).
fn span_at(poly: &[(f64, f64)], y: f64) -> Option<(f64, f64)> {
    if poly.len() < 3 {
        return None;
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let (y0, y1) = (a.1.min(b.1), a.1.max(b.1));
        if y < y0 || y > y1 {
            continue;
        }
        let x = if b.1 == a.1 {
            lo = lo.min(a.0.min(b.0));
            hi = hi.max(a.0.max(b.0));
            continue;
        } else {
            a.0 + (y - a.1) / (b.1 - a.1) * (b.0 - a.0)
        };
        lo = lo.min(x);
        hi = hi.max(x);
    }
    (lo <= hi).then_some((lo, hi))
}

/// Window geometry.
#[derive(Clone, Copy)]
struct Win {
    rect: CellRect,
    w: usize,
    h: usize,
}

impl Win {
    fn idx(&self, gx: i64, gy: i64) -> Option<usize> {
        self.rect
            .contains(gx, gy)
            .then(|| (gy - self.rect.min_gy) as usize * self.w + (gx - self.rect.min_gx) as usize)
    }

    fn cell(&self, i: usize) -> (i64, i64) {
        (
            self.rect.min_gx + (i % self.w) as i64,
            self.rect.min_gy + (i / self.w) as i64,
        )
    }

    fn idx_of_m(&self, p: (f64, f64)) -> Option<usize> {
        let gx = (p.0 / CELL_M).floor();
        let gy = (p.1 / CELL_M).floor();
        if !(gx.is_finite() && gy.is_finite() && gx.abs() < 1e12 && gy.abs() < 1e12) {
            return None;
        }
        self.idx(gx as i64, gy as i64)
    }
}

/// Clips a window to [`MAX_SIDE`] cells a side around the robot's cell.
fn bound_rect(rect: CellRect, robot_xy: (f64, f64)) -> CellRect {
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

/// Whether an observed cell lies within `r_m` of `p` (ring search around `p`'s cell).
fn near_observed(win: &Win, class: &[u8], p: (f64, f64), r_m: f64) -> bool {
    let cx = (p.0 / CELL_M).floor() as i64;
    let cy = (p.1 / CELL_M).floor() as i64;
    let rc = (r_m / CELL_M).ceil() as i64 + 1;
    for ring in 0..=rc {
        if (ring as f64 - 1.0) * CELL_M > r_m {
            break;
        }
        for dy in -ring..=ring {
            let step = if dy.abs() == ring { 1 } else { 2 * ring.max(1) };
            let mut dx = -ring;
            while dx <= ring {
                let (gx, gy) = (cx + dx, cy + dy);
                if let Some(i) = win.idx(gx, gy) {
                    let c = class[i];
                    if (c == OBSERVED_FREE || c == OBSERVED_OCC)
                        && dist(p, cell_center(gx, gy)) <= r_m
                    {
                        return true;
                    }
                }
                dx += step;
            }
        }
    }
    false
}

/// Projected corners: intersections of roughly perpendicular extended lines, inside the
/// window and near an observation (near-duplicates within a cell merged).
fn project_corners(
    lines: &[Segment],
    win: &Win,
    class: &[u8],
    observed_hull: &[(f64, f64)],
    cfg: &HullConfig,
) -> Vec<(f64, f64)> {
    let d = HullConfig::default();
    let max_d = finite_or(cfg.corner_max_dist_m, d.corner_max_dist_m).clamp(0.0, 100.0);
    let tol = finite_or(cfg.corner_angle_tol_rad, d.corner_angle_tol_rad)
        .clamp(0.0, std::f64::consts::FRAC_PI_2);
    let min_sin = tol.cos();
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (i, li) in lines.iter().enumerate() {
        let di = (li.b.0 - li.a.0, li.b.1 - li.a.1);
        let ni = di.0.hypot(di.1);
        if ni.is_nan() || ni <= 0.0 {
            continue;
        }
        for lj in &lines[i + 1..] {
            let dj = (lj.b.0 - lj.a.0, lj.b.1 - lj.a.1);
            let nj = dj.0.hypot(dj.1);
            if nj.is_nan() || nj <= 0.0 {
                continue;
            }
            let den = di.0 * dj.1 - di.1 * dj.0;
            if (den / (ni * nj)).abs() < min_sin - 1e-12 {
                continue;
            }
            let t = ((lj.a.0 - li.a.0) * dj.1 - (lj.a.1 - li.a.1) * dj.0) / den;
            let c = (li.a.0 + t * di.0, li.a.1 + t * di.1);
            if !(c.0.is_finite() && c.1.is_finite()) || win.idx_of_m(c).is_none() {
                continue;
            }
            if out.iter().any(|&o| dist(o, c) < CELL_M) {
                continue;
            }
            // Outside the observed hull the hull distance bounds the observation distance.
            let inside = observed_hull.len() >= 3
                && (0..observed_hull.len()).all(|k| {
                    cross(
                        observed_hull[k],
                        observed_hull[(k + 1) % observed_hull.len()],
                        c,
                    ) >= 0.0
                });
            if !inside && boundary_dist(c, observed_hull) > max_d {
                continue;
            }
            if near_observed(win, class, c, max_d) {
                out.push(c);
            }
        }
    }
    out
}

const N4: [(i64, i64); 4] = [(1, 0), (-1, 0), (0, 1), (0, -1)];

/// Runs Algorithm 2 on `rect` of `map` for a robot at `robot_xy` (m, the view's frame); see
/// the module docs for the steps. Deterministic (seeded Hough).
pub fn predict<V: OccupancyView + ?Sized>(
    map: &V,
    rect: CellRect,
    robot_xy: (f64, f64),
    cfg: &HullConfig,
) -> HullPrediction {
    let rect = bound_rect(rect, robot_xy);
    let win = Win {
        rect,
        w: rect.width(),
        h: rect.height(),
    };
    let n = win.w * win.h;
    let dflt = HullConfig::default();

    // 1. Observed classes and the observed hull (row extremes only).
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
    let observed_hull = convex_hull(&hull_pts);

    // 2. Occupied cells on the hull contour.
    let band = finite_or(cfg.contour_band_m, dflt.contour_band_m).max(0.0) + 1e-9;
    let contour_occupied: Vec<(i64, i64)> = occupied
        .iter()
        .copied()
        .filter(|&(gx, gy)| boundary_dist(cell_center(gx, gy), &observed_hull) <= band)
        .collect();

    // 3.–5. Lines, projected corners, predicted hull.
    let lines = progressive_probabilistic_hough(&contour_occupied, cfg);
    let corners = project_corners(&lines, &win, &class, &observed_hull, cfg);
    let mut all = observed_hull.clone();
    all.extend_from_slice(&corners);
    let tol = finite_or(cfg.linearize_tolerance_m, dflt.linearize_tolerance_m);
    let predicted_hull = linearize(&convex_hull(&all), tol);

    // 6a. Unobserved cells inside the predicted hull.
    for ly in 0..win.h {
        let y = (rect.min_gy as f64 + ly as f64 + 0.5) * CELL_M;
        let Some((xl, xr)) = span_at(&predicted_hull, y) else {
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
    // 6b. The hull's boundary.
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
    // 6c. Inflation of O_o ∪ I_o into predicted-free cells.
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

    // 6d. Reachability from the robot; unreachable predicted-free cells are inferred obstacles.
    let passable = |c: u8| c == OBSERVED_FREE || c == PREDICTED_FREE;
    let seed = seed_cell(&win, &class, robot_xy, &passable);
    let mut reach = vec![false; n];
    let mut regions = Vec::new();
    if let Some(s) = seed {
        let mut stack = vec![s];
        reach[s] = true;
        while let Some(i) = stack.pop() {
            let (gx, gy) = win.cell(i);
            for (dx, dy) in N4 {
                if let Some(j) = win.idx(gx + dx, gy + dy) {
                    if !reach[j] && passable(class[j]) {
                        reach[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        for (c, &r) in class.iter_mut().zip(&reach) {
            if *c == PREDICTED_FREE && !r {
                *c = PREDICTED_OCC;
            }
        }
        regions = find_regions(&win, &class, &reach, cfg);
    }
    // Without a seed (no passable cell near the robot) there is nothing to flood from: no
    // inferred obstacles and no regions.

    HullPrediction {
        observed_hull,
        contour_occupied,
        lines,
        corners,
        predicted_hull,
        rect,
        predicted: class,
        regions,
    }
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

/// Step 7: block-wise connected components of the (reachable) predicted-free cells.
fn find_regions(win: &Win, class: &[u8], reach: &[bool], cfg: &HullConfig) -> Vec<Region> {
    let dflt = HullConfig::default();
    let n = class.len();
    let block = (finite_or(cfg.region_cell_m, dflt.region_cell_m) / CELL_M)
        .round()
        .clamp(1.0, 1e6) as i64;
    let min_cells = cfg.min_region_cells.max(1);
    let clearance = finite_or(cfg.goal_clearance_m, dflt.goal_clearance_m).clamp(0.0, 2.0);
    let rc = (clearance / CELL_M).ceil() as i64;
    let clear_offsets: Vec<(i64, i64)> = (-rc..=rc)
        .flat_map(|dy| (-rc..=rc).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| (((dx * dx + dy * dy) as f64).sqrt() * CELL_M) < clearance)
        .collect();
    let is_clear = |i: usize| -> bool {
        let (gx, gy) = win.cell(i);
        clear_offsets.iter().all(|&(dx, dy)| {
            win.idx(gx + dx, gy + dy)
                .is_none_or(|j| class[j] != OBSERVED_OCC)
        })
    };
    // Goal candidates: reachable observed-free cells bordering predicted-free space.
    let mut is_candidate = vec![false; n];
    let mut candidates: Vec<(usize, bool)> = Vec::new();
    for i in 0..n {
        if class[i] != OBSERVED_FREE || !reach[i] {
            continue;
        }
        let (gx, gy) = win.cell(i);
        if N8.iter().any(|&(dx, dy)| {
            win.idx(gx + dx, gy + dy)
                .is_some_and(|j| class[j] == PREDICTED_FREE)
        }) {
            is_candidate[i] = true;
            candidates.push((i, is_clear(i)));
        }
    }
    let nearest = |set: &[(usize, bool)], c: (f64, f64)| -> Option<usize> {
        let pick = |need_clear: bool| {
            let mut best: Option<(f64, usize)> = None;
            for &(i, clear) in set {
                if need_clear && !clear {
                    continue;
                }
                let (gx, gy) = win.cell(i);
                let d = dist(cell_center(gx, gy), c);
                if best.is_none_or(|(b, _)| d < b) {
                    best = Some((d, i));
                }
            }
            best.map(|(_, i)| i)
        };
        pick(true).or_else(|| pick(false))
    };

    let mut seen = vec![false; n];
    let mut stamp = vec![usize::MAX; n];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    let mut cells = Vec::new();
    let mut adjacent: Vec<(usize, bool)> = Vec::new();
    for s in 0..n {
        if class[s] != PREDICTED_FREE || seen[s] {
            continue;
        }
        let (sx, sy) = win.cell(s);
        let blk = (sx.div_euclid(block), sy.div_euclid(block));
        seen[s] = true;
        stack.push(s);
        cells.clear();
        adjacent.clear();
        while let Some(i) = stack.pop() {
            cells.push(i);
            let (gx, gy) = win.cell(i);
            for (dx, dy) in N8 {
                let Some(j) = win.idx(gx + dx, gy + dy) else {
                    continue;
                };
                if is_candidate[j] && stamp[j] != s {
                    stamp[j] = s;
                    adjacent.push((j, false));
                }
                let four = dx == 0 || dy == 0;
                if four
                    && class[j] == PREDICTED_FREE
                    && !seen[j]
                    && ((gx + dx).div_euclid(block), (gy + dy).div_euclid(block)) == blk
                {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        if cells.len() < min_cells {
            continue;
        }
        let k = cells.len() as f64;
        let centroid = cells.iter().fold((0.0, 0.0), |acc, &i| {
            let (gx, gy) = win.cell(i);
            let c = cell_center(gx, gy);
            (acc.0 + c.0 / k, acc.1 + c.1 / k)
        });
        for a in adjacent.iter_mut() {
            a.1 = is_clear(a.0);
        }
        adjacent.sort_unstable();
        let goal_idx = nearest(&adjacent, centroid)
            .or_else(|| nearest(&candidates, centroid))
            .unwrap_or_else(|| {
                let own: Vec<(usize, bool)> = cells.iter().map(|&i| (i, true)).collect();
                nearest(&own, centroid).unwrap_or(cells[0])
            });
        let (gx, gy) = win.cell(goal_idx);
        out.push(Region {
            centroid,
            cells: cells.len(),
            goal: cell_center(gx, gy),
            block: blk,
        });
    }
    out
}

/// An RGB image (row 0 = the window's top row, `max_gy`) of a prediction for debugging:
/// map grey levels (free white, unknown mid-grey, uncertain light grey, occupied black),
/// predicted-free cells light green, predicted-occupied dark green, region goals cyan, the
/// observed hull light blue, the predicted hull blue, Hough lines red, corners yellow and
/// `goal` magenta. Returns `(width, height, rgb bytes)`.
pub fn debug_rgb<V: OccupancyView + ?Sized>(
    pred: &HullPrediction,
    map: &V,
    goal: Option<(f64, f64)>,
) -> (usize, usize, Vec<u8>) {
    let rect = pred.rect;
    let (w, h) = (rect.width(), rect.height());
    let mut img = vec![0u8; w * h * 3];
    let mut put = |gx: i64, gy: i64, rgb: [u8; 3]| {
        if rect.contains(gx, gy) {
            let px = (gx - rect.min_gx) as usize;
            let py = (rect.max_gy - gy) as usize;
            let o = (py * w + px) * 3;
            img[o..o + 3].copy_from_slice(&rgb);
        }
    };
    for gy in rect.min_gy..=rect.max_gy {
        for gx in rect.min_gx..=rect.max_gx {
            let rgb = match pred.class(gx, gy) {
                PREDICTED_FREE => [170, 230, 170],
                PREDICTED_OCC => [40, 120, 40],
                _ => {
                    let q = map.cell(gx, gy);
                    let g = if q >= LOGODDS_OCCUPIED_Q {
                        0
                    } else if q < 0 {
                        255
                    } else if q > 0 {
                        190
                    } else {
                        128
                    };
                    [g, g, g]
                }
            };
            put(gx, gy, rgb);
        }
    }
    for reg in &pred.regions {
        marker(&mut put, reg.goal, 0, [0, 200, 200]);
    }
    for (poly, rgb) in [
        (&pred.observed_hull, [140, 140, 255]),
        (&pred.predicted_hull, [0, 0, 255]),
    ] {
        for k in 0..poly.len() {
            draw_seg(&mut put, poly[k], poly[(k + 1) % poly.len()], rgb);
        }
    }
    for l in &pred.lines {
        draw_seg(&mut put, l.a, l.b, [255, 0, 0]);
    }
    for &c in &pred.corners {
        marker(&mut put, c, 1, [255, 255, 0]);
    }
    if let Some(g) = goal {
        marker(&mut put, g, 2, [255, 0, 255]);
    }
    (w, h, img)
}

/// Plots a segment into a debug image through `put`.
fn draw_seg(put: &mut dyn FnMut(i64, i64, [u8; 3]), a: (f64, f64), b: (f64, f64), rgb: [u8; 3]) {
    let steps = (dist(a, b) / (0.5 * CELL_M)).ceil().clamp(0.0, 1e5) as usize;
    for s in 0..=steps {
        let t = if steps == 0 {
            0.0
        } else {
            s as f64 / steps as f64
        };
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        if x.is_finite() && y.is_finite() {
            put(
                (x / CELL_M).floor() as i64,
                (y / CELL_M).floor() as i64,
                rgb,
            );
        }
    }
}

/// Plots a `(2r + 1)²` square marker into a debug image through `put`.
fn marker(put: &mut dyn FnMut(i64, i64, [u8; 3]), p: (f64, f64), r: i64, rgb: [u8; 3]) {
    if !(p.0.is_finite() && p.1.is_finite() && p.0.abs() < 1e9 && p.1.abs() < 1e9) {
        return;
    }
    let (cx, cy) = ((p.0 / CELL_M).floor() as i64, (p.1 / CELL_M).floor() as i64);
    for dy in -r..=r {
        for dx in -r..=r {
            put(cx + dx, cy + dy, rgb);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dense test map: value per cell of an inclusive rectangle, 0 elsewhere.
    struct Grid {
        rect: CellRect,
        q: Vec<i8>,
    }

    impl Grid {
        fn new(rect: CellRect) -> Grid {
            Grid {
                rect,
                q: vec![0; rect.width() * rect.height()],
            }
        }
        fn set(&mut self, gx: i64, gy: i64, v: i8) {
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

    const OCC: i8 = 40;
    const FREE: i8 = -40;

    fn rect(a: i64, b: i64, c: i64, d: i64) -> CellRect {
        CellRect {
            min_gx: a,
            min_gy: b,
            max_gx: c,
            max_gy: d,
        }
    }

    fn c(gx: i64, gy: i64) -> (f64, f64) {
        cell_center(gx, gy)
    }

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

    #[test]
    fn convex_hull_basics() {
        let pts = [
            (0.0, 0.0),
            (1.0, 0.0),
            (2.0, 0.0),
            (2.0, 1.0),
            (2.0, 2.0),
            (0.0, 2.0),
            (1.0, 1.0),
            (0.5, 1.5),
            (f64::NAN, 5.0),
            (0.0, 0.0),
        ];
        let h = convex_hull(&pts);
        assert_eq!(h, vec![(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)]);
        // CCW: positive area.
        let area: f64 = (0..h.len())
            .map(|i| {
                let (a, b) = (h[i], h[(i + 1) % h.len()]);
                a.0 * b.1 - b.0 * a.1
            })
            .sum::<f64>()
            / 2.0;
        assert!((area - 4.0).abs() < 1e-12);
        assert!(convex_hull(&[]).is_empty());
        assert_eq!(convex_hull(&[(1.0, 1.0), (1.0, 1.0)]), vec![(1.0, 1.0)]);
        assert_eq!(convex_hull(&[(3.0, 0.0), (0.0, 0.0), (1.0, 0.0)]).len(), 2);
    }

    #[test]
    fn linearize_basics() {
        // A rectangle with slightly bulging, densely sampled sides → its 4 corners.
        let mut poly = Vec::new();
        let n = 40;
        for k in 0..n {
            let t = k as f64 / n as f64;
            poly.push((4.0 * t, -0.02 * (std::f64::consts::PI * t).sin()));
        }
        for k in 0..n {
            let t = k as f64 / n as f64;
            poly.push((4.0 + 0.02 * (std::f64::consts::PI * t).sin(), 3.0 * t));
        }
        for k in 0..n {
            let t = k as f64 / n as f64;
            poly.push((4.0 - 4.0 * t, 3.0 + 0.02 * (std::f64::consts::PI * t).sin()));
        }
        for k in 0..n {
            let t = k as f64 / n as f64;
            poly.push((-0.02 * (std::f64::consts::PI * t).sin(), 3.0 - 3.0 * t));
        }
        let hull = convex_hull(&poly);
        let lin = linearize(&hull, 0.05);
        assert_eq!(lin.len(), 4, "{lin:?}");
        for corner in [(0.0, 0.0), (4.0, 0.0), (4.0, 3.0), (0.0, 3.0)] {
            assert!(
                lin.iter().any(|&q| dist(q, corner) < 1e-9),
                "{corner:?} in {lin:?}"
            );
        }
        // Order preserved (CCW subset of the hull).
        let pos: Vec<usize> = lin
            .iter()
            .map(|q| hull.iter().position(|h| h == q).unwrap())
            .collect();
        assert!(pos.windows(2).all(|w| w[0] < w[1]));
        // Tolerance 0 or tiny polygons: unchanged.
        assert_eq!(linearize(&hull, 0.0), hull);
        let tri = vec![(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)];
        assert_eq!(linearize(&tri, 10.0), tri);
        // A huge tolerance still keeps a triangle.
        assert_eq!(linearize(&hull, 100.0).len(), 3);
    }

    /// A 6 m × 4 m room (walls at gx 0/120, gy 0/80), seen except the top-right quadrant
    /// `gx > 80 && gy > 55` (the robot saw the left and bottom walls and parts of the others).
    fn half_seen_room() -> (Grid, CellRect) {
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

    #[test]
    fn half_seen_room_recovers_far_corner() {
        let (g, win) = half_seen_room();
        let robot = (1.5, 1.5);
        let pred = predict(&g, win, robot, &HullConfig::default());
        let far = c(120, 80);
        let tol = 2.0 * CELL_M;
        assert!(
            pred.corners.iter().any(|&q| dist(q, far) <= tol),
            "corners {:?}, lines {:?}",
            pred.corners,
            pred.lines
        );
        assert!(
            pred.predicted_hull.iter().any(|&q| dist(q, far) <= tol),
            "hull {:?}",
            pred.predicted_hull
        );
        // The observed hull cut the corner off; the prediction is the room's rectangle.
        assert!(pred.observed_hull.iter().all(|&q| dist(q, far) > 1.0));
        assert!(pred.predicted_hull.len() <= 6, "{:?}", pred.predicted_hull);
        for other in [c(0, 0), c(120, 0), c(0, 80)] {
            assert!(pred.predicted_hull.iter().any(|&q| dist(q, other) <= tol));
        }
        // Classes.
        assert_eq!(pred.class(100, 70), PREDICTED_FREE);
        assert_eq!(pred.class(110, 75), PREDICTED_FREE);
        assert_eq!(pred.class(120, 70), PREDICTED_OCC, "unseen right wall");
        assert_eq!(pred.class(100, 80), PREDICTED_OCC, "unseen top wall");
        assert_eq!(pred.class(119, 56), PREDICTED_OCC, "inflated wall end");
        assert_eq!(pred.class(81, 79), PREDICTED_OCC, "inflated wall end");
        assert_eq!(
            pred.class(119, 79),
            PREDICTED_OCC,
            "inflated projected corner"
        );
        assert_eq!(pred.class(115, 75), PREDICTED_FREE);
        assert_eq!(pred.class(40, 40), OBSERVED_FREE);
        assert_eq!(pred.class(0, 40), OBSERVED_OCC);
        assert_eq!(pred.class(125, 40), OUTSIDE);
        assert_eq!(pred.class(60, 85), OUTSIDE);
        assert_eq!(pred.predicted.len(), win.width() * win.height());
        // Regions: only in the unseen quadrant, goals on observed free cells next to it.
        assert!(!pred.regions.is_empty());
        let total: usize = pred.regions.iter().map(|r| r.cells).sum();
        assert!(total > 30 * 20, "{total}");
        for r in &pred.regions {
            assert!(
                r.centroid.0 > 81.0 * CELL_M && r.centroid.1 > 56.0 * CELL_M,
                "{r:?}"
            );
            assert!(r.cells >= 40);
            let gx = (r.goal.0 / CELL_M).floor() as i64;
            let gy = (r.goal.1 / CELL_M).floor() as i64;
            assert_eq!(pred.class(gx, gy), OBSERVED_FREE, "{r:?}");
            assert!(dist(r.goal, r.centroid) < 1.6, "{r:?}");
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

    fn region_at(x: f64, y: f64) -> Region {
        Region {
            centroid: (x, y),
            cells: 400,
            goal: (x - 0.5, y),
            block: (0, 0),
        }
    }

    #[test]
    fn choose_region_spreads_two_robots() {
        let regions = [region_at(0.0, 0.0), region_at(4.0, 0.0)];
        let gains = [1.0, 1.0];
        let u = Utility::default();
        let travel = |from: (f64, f64)| -> Vec<Option<f64>> {
            regions.iter().map(|r| Some(dist(from, r.goal))).collect()
        };
        let a = (-1.5, 0.0);
        let b = (1.0, 0.0);
        // Alone, both prefer region 0 (nearer).
        assert_eq!(
            choose_region(&regions, &gains, &travel(a), &[], &u),
            Some(0)
        );
        assert_eq!(
            choose_region(&regions, &gains, &travel(b), &[], &u),
            Some(0)
        );
        // A announces its goal first; B, seeing it, takes the other region; A, seeing B's
        // goal, keeps its own.
        let ga = regions[0].goal;
        let pb = choose_region(&regions, &gains, &travel(b), &[ga], &u).unwrap();
        assert_eq!(pb, 1);
        let gb = regions[pb].goal;
        let pa = choose_region(&regions, &gains, &travel(a), &[gb], &u).unwrap();
        assert_eq!(pa, 0);
        assert_ne!(pa, pb);
        // Unreachable / non-finite entries are skipped; nothing usable → None.
        assert_eq!(
            choose_region(&regions, &gains, &[None, Some(9.0)], &[], &u),
            Some(1)
        );
        assert_eq!(
            choose_region(&regions, &[f64::NAN, 1.0], &[Some(1.0), None], &[], &u),
            None
        );
        assert_eq!(choose_region(&regions, &gains, &[], &[], &u), None);
        // Gain matters: a much bigger gain outweighs a longer trip.
        assert_eq!(
            choose_region(&regions, &[1.0, 10.0], &travel(a), &[], &u),
            Some(1)
        );
    }

    /// A 20 m × 15 m bookstore-like window (400 × 300 cells): outer walls, ten shelves,
    /// the left half and a strip along the bottom seen.
    fn bookstore() -> (Grid, CellRect) {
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

    #[test]
    fn prediction_is_deterministic() {
        let (g, win) = bookstore();
        let cfg = HullConfig::default();
        let a = predict(&g, win, (5.0, 3.8), &cfg);
        let b = predict(&g, win, (5.0, 3.8), &cfg);
        assert_eq!(a, b);
        assert!(!a.lines.is_empty());
        let other_seed = predict(&g, win, (5.0, 3.8), &HullConfig { seed: 7, ..cfg });
        // The walls found do not depend on the seed (the order may).
        assert_eq!(a.lines.len(), other_seed.lines.len());
    }

    #[test]
    fn bookstore_window_yields_regions_and_a_debug_image() {
        // Cost: `hull_predict_384x384` in benches/brain.rs.
        let (g, win) = bookstore();
        let pred = predict(&g, win, (5.0, 3.8), &HullConfig::default());
        assert!(!pred.regions.is_empty());
        let (w, h, rgb) = debug_rgb(&pred, &g, Some((5.0, 3.8)));
        assert_eq!((w, h, rgb.len()), (400, 300, 400 * 300 * 3));
    }

    /// The bookstore's full layout seen by 360° / 5 m ray casts from a few poses: ragged
    /// observation edges, occlusion shadows, many contour cells and lines.
    fn raycast_bookstore() -> (Grid, CellRect) {
        let win = rect(0, 0, 399, 299);
        let solid = |gx: i64, gy: i64| {
            let rows = [50, 100, 150, 200, 250];
            gx <= 0
                || gx >= 399
                || gy <= 0
                || gy >= 299
                || (rows.iter().any(|&r| (r..r + 4).contains(&gy))
                    && ((40..=160).contains(&gx) || (240..=360).contains(&gx)))
        };
        let mut g = Grid::new(win);
        for &(ox, oy) in &[
            (5.0, 3.7),
            (9.0, 6.2),
            (14.0, 3.7),
            (1.0, 1.2),
            (18.5, 13.8),
        ] {
            for k in 0..1440 {
                let a = k as f64 * std::f64::consts::TAU / 1440.0;
                let (dx, dy) = (a.cos(), a.sin());
                let mut t = 0.0;
                while t < 5.0 {
                    let (gx, gy) = (
                        ((ox + t * dx) / CELL_M).floor() as i64,
                        ((oy + t * dy) / CELL_M).floor() as i64,
                    );
                    if solid(gx, gy) {
                        g.set(gx, gy, OCC);
                        break;
                    }
                    if g.cell(gx, gy) != OCC {
                        g.set(gx, gy, FREE);
                    }
                    t += 0.5 * CELL_M;
                }
            }
        }
        (g, win)
    }

    #[test]
    fn raycast_bookstore_regions_have_reachable_goals() {
        let (g, win) = raycast_bookstore();
        let pred = predict(&g, win, (14.0, 3.7), &HullConfig::default());
        assert!(!pred.lines.is_empty() && !pred.regions.is_empty());
        // `HULL_DUMP_PPM=/tmp/x.ppm` writes the debug image (binary PPM) for a look.
        if let Ok(path) = std::env::var("HULL_DUMP_PPM") {
            let (w, h, rgb) = debug_rgb(&pred, &g, pred.regions.first().map(|r| r.goal));
            let mut f = format!("P6\n{w} {h}\n255\n").into_bytes();
            f.extend_from_slice(&rgb);
            std::fs::write(path, f).unwrap();
        }
        // Every region goal is a reachable observed-free cell.
        for r in &pred.regions {
            let gx = (r.goal.0 / CELL_M).floor() as i64;
            let gy = (r.goal.1 / CELL_M).floor() as i64;
            assert_eq!(pred.class(gx, gy), OBSERVED_FREE, "{r:?}");
        }
    }

    #[test]
    fn debug_image_colours() {
        let (g, win) = half_seen_room();
        let pred = predict(&g, win, (1.5, 1.5), &HullConfig::default());
        let goal = pred.regions[0].goal;
        let (w, h, rgb) = debug_rgb(&pred, &g, Some(goal));
        assert_eq!((w, h), (win.width(), win.height()));
        let px = |gx: i64, gy: i64| {
            let o = (((win.max_gy - gy) as usize) * w + (gx - win.min_gx) as usize) * 3;
            [rgb[o], rgb[o + 1], rgb[o + 2]]
        };
        assert_eq!(px(100, 70), [170, 230, 170]);
        assert_eq!(px(40, 40), [255, 255, 255]);
        assert_eq!(px(125, 85), [128, 128, 128]);
        let gx = (goal.0 / CELL_M).floor() as i64;
        let gy = (goal.1 / CELL_M).floor() as i64;
        assert_eq!(px(gx, gy), [255, 0, 255]);
        assert_eq!(px(120, 80), [255, 255, 0]);
        assert!(rgb.chunks(3).any(|p| p == [255, 0, 0]));
        assert!(rgb.chunks(3).any(|p| p == [0, 0, 255]));
    }

    #[test]
    fn degenerate_inputs() {
        let empty = |_: i64, _: i64| 0i8;
        let win = rect(0, 0, 9, 9);
        let p = predict(&empty, win, (0.2, 0.2), &HullConfig::default());
        assert!(p.observed_hull.is_empty() && p.regions.is_empty() && p.lines.is_empty());
        assert!(p.predicted.iter().all(|&c| c == OUTSIDE));
        let one = |gx: i64, gy: i64| if (gx, gy) == (3, 3) { -50i8 } else { 0 };
        let p = predict(&one, win, (f64::NAN, 0.0), &HullConfig::default());
        assert_eq!(p.observed_hull.len(), 1);
        assert_eq!(p.class(3, 3), OBSERVED_FREE);
        // Garbage configuration does not panic.
        let bad = HullConfig {
            hough_threshold: 0,
            hough_min_line_len_m: f64::NAN,
            hough_max_gap_m: -1.0,
            hough_rho_m: 0.0,
            hough_theta_rad: f64::INFINITY,
            hough_corridor_m: f64::NAN,
            seed: 1,
            contour_band_m: f64::NAN,
            corner_max_dist_m: f64::INFINITY,
            corner_angle_tol_rad: -3.0,
            inflate_m: f64::NAN,
            linearize_tolerance_m: f64::NAN,
            region_cell_m: 0.0,
            min_region_cells: 0,
            goal_clearance_m: f64::NAN,
        };
        let (g, w2) = half_seen_room();
        let p = predict(&g, w2, (1.5, 1.5), &bad);
        assert_eq!(p.predicted.len(), w2.width() * w2.height());
        // A huge window is clipped around the robot.
        let huge = rect(-1_000_000, -5, 1_000_000, 5);
        let p = predict(&empty, huge, (0.0, 0.0), &HullConfig::default());
        assert_eq!(p.rect.width(), MAX_SIDE as usize);
        assert!(p.rect.contains(0, 0));
    }
}
