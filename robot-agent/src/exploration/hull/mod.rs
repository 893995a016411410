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
//! for a 400 × 300 cell window (the `hull_predict_384x384` bench in `benches/brain.rs`
//! measures it).
//!
//! One file per stage: `geometry.rs` (steps 1, 2, 4 and 5: hulls, contour, corners,
//! linearization), `hough.rs` (step 3), `prediction.rs` (the grid of step 6, with the
//! observed classes of step 1), `regions.rs` (step 7 and [`choose_region`]) and `debug.rs`
//! (the picture, [`debug_rgb`]); this file runs them in order.

use ipc_types::tiles::CELL_M;

use crate::localization::OccupancyView;
use crate::mapping::CellRect;

mod debug;
mod geometry;
mod hough;
mod nearest;
mod prediction;
mod regions;

pub use debug::debug_rgb;
pub use geometry::{convex_hull, linearize};
pub use hough::{progressive_probabilistic_hough, Segment};
pub use prediction::{OBSERVED_FREE, OBSERVED_OCC, OUTSIDE, PREDICTED_FREE, PREDICTED_OCC};
pub use regions::{choose_region, region_utility, Region, Utility};

use geometry::{contour, project_corners};
use prediction::{
    bound_rect, fill_hull, infer_obstacles, inflate, mark_boundary, observe, Observed, Win,
};
use regions::find_regions;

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

fn finite_or(x: f64, default: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        default
    }
}

/// Runs Algorithm 2 on `rect` of `map` for a robot at `robot_xy` (m, the view's frame); see
/// the module docs for the steps. Deterministic (seeded Hough).
pub fn predict<V: OccupancyView + ?Sized>(
    map: &V,
    rect: CellRect,
    robot_xy: (f64, f64),
    cfg: &HullConfig,
) -> HullPrediction {
    predict_observed(observe_window(map, rect, robot_xy), robot_xy, cfg)
}

/// The part of step 1 of [`predict`] that reads the map — the observed classes of the
/// window around `robot_xy` and the observed hull's input points — and the only part that
/// does. An owned value, so the rest ([`predict_observed`]) can run on
/// another thread while the map changes or is borrowed elsewhere.
#[derive(Debug, Clone)]
pub struct Observation {
    win: Win,
    observed: Observed,
}

impl Observation {
    /// The window the prediction covers (`rect` clipped around the robot).
    pub fn rect(&self) -> CellRect {
        self.win.rect
    }
}

/// Step 1 of [`predict`] on `rect` around `robot_xy`.
pub fn observe_window<V: OccupancyView + ?Sized>(
    map: &V,
    rect: CellRect,
    robot_xy: (f64, f64),
) -> Observation {
    let rect = bound_rect(rect, robot_xy);
    let win = Win {
        rect,
        w: rect.width(),
        h: rect.height(),
    };
    let observed = observe(map, &win);
    Observation { win, observed }
}

/// Steps 2–7 of [`predict`] on an [`Observation`] of the same `robot_xy`.
pub fn predict_observed(
    obs: Observation,
    robot_xy: (f64, f64),
    cfg: &HullConfig,
) -> HullPrediction {
    let Observation { win, observed } = obs;
    let rect = win.rect;
    let dflt = HullConfig::default();

    // 1. Observed classes and the observed hull (row extremes only).
    let Observed {
        mut class,
        occupied,
        hull_pts,
    } = observed;
    let observed_hull = convex_hull(&hull_pts);

    // 2. Occupied cells on the hull contour.
    let band = finite_or(cfg.contour_band_m, dflt.contour_band_m).max(0.0) + 1e-9;
    let contour_occupied = contour(&occupied, &observed_hull, band);

    // 3.–5. Lines, projected corners, predicted hull.
    let lines = progressive_probabilistic_hough(&contour_occupied, cfg);
    let corners = project_corners(&lines, &win, &class, &observed_hull, cfg);
    let mut all = observed_hull.clone();
    all.extend_from_slice(&corners);
    let tol = finite_or(cfg.linearize_tolerance_m, dflt.linearize_tolerance_m);
    let predicted_hull = linearize(&convex_hull(&all), tol);

    // 6a.–6c. Unobserved cells inside the predicted hull, its boundary, inflation.
    fill_hull(&win, &mut class, &predicted_hull);
    mark_boundary(&win, &mut class, &predicted_hull);
    inflate(&win, &mut class, &occupied, &corners, cfg);

    // 6d. Reachability from the robot (inferred obstacles), then 7. regions.
    let regions = match infer_obstacles(&win, &mut class, robot_xy) {
        Some(reach) => find_regions(&win, &class, &reach, cfg),
        // Without a seed (no passable cell near the robot) there is nothing to flood from: no
        // inferred obstacles and no regions.
        None => Vec::new(),
    };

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

#[cfg(test)]
mod fixtures;

#[cfg(test)]
mod tests {
    use super::fixtures::{bookstore, c, half_seen_room, rect};
    use super::geometry::dist;
    use super::prediction::MAX_SIDE;
    use super::*;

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
    fn a_prediction_beside_the_planning_is_the_inline_one() {
        use crate::exploration::pending::{PendingPrediction, PredictionSource};
        let (g, win) = bookstore();
        let cfg = HullConfig::default();
        let robot = (5.0, 3.8);
        let inline = predict(&g, win, robot, &cfg);
        assert!(
            !inline.regions.is_empty(),
            "the fixture must predict regions"
        );
        std::thread::scope(|s| {
            let obs = observe_window(&g, win, robot);
            let Some(pending) = PendingPrediction::spawn(s, obs, win, robot, cfg) else {
                panic!("no thread for the prediction");
            };
            assert!(pending.covers(win, robot));
            assert!(!pending.covers(win, (5.0, 3.9)), "another robot position");
            assert!(!pending.covers(rect(0, 0, 9, 9), robot), "another window");
            assert_eq!(pending.take().as_ref(), Some(&inline));
            assert_eq!(pending.take(), None, "moved out once");
        });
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
