//! Brain tests: a hand-made grid world with an exact raycaster, driven tick by tick.
use super::*;
use ipc_types::config::{RobotConfig, Strategy};
use ipc_types::msg::ScanHeader;
use ipc_types::tiles::CELL_M;

use crate::exploration::find_frontiers;
use crate::mapping::{cell_center, cell_of};
use crate::planning::{dijkstra, Costmap, CostmapConfig};

/// The nearest-frontier, log-odds brain these tests were written for (the defaults are
/// SEAL's).
pub(super) fn nf_config() -> BrainConfig {
    BrainConfig {
        strategy: Strategy::NearestFrontier,
        mapping: Mapping::LogOdds,
        ..BrainConfig::default()
    }
}

/// The validated view of a test scan, `None` for a garbage header.
pub(super) fn view<'a>(h: &ScanHeader, ranges: &'a [f32]) -> Option<Scan<'a>> {
    Scan::new(h, ranges).ok()
}

/// A hand-made world: two 3 m × 3 m rooms side by side joined by a 0.8 m door, a box
/// obstacle in the right room. Cells of 0.05 m, `true` = wall.
struct World {
    w: i64,
    h: i64,
    occ: Vec<bool>,
}

impl World {
    fn two_rooms() -> World {
        // 6.4 m × 3.4 m including outer walls; divider at x ∈ [3.0, 3.1) m with a door
        // y ∈ [1.3, 2.1) m; a 0.4 m box in the right room.
        World::build(128, 68, |x, y| {
            ((60..62).contains(&x) && !(26..42).contains(&y))
                || ((90..98).contains(&x) && (40..48).contains(&y))
        })
    }

    /// A larger variant: 12.4 m × 5.4 m, rooms deeper than the lidar range, the door
    /// near the top of the divider, shelves in both rooms.
    fn two_big_rooms() -> World {
        World::build(248, 108, |x, y| {
            let divider = (120..123).contains(&x) && !(70..86).contains(&y);
            let shelf_a = (40..44).contains(&x) && (2..60).contains(&y);
            let shelf_b = (70..100).contains(&x) && (60..64).contains(&y);
            let box_c = (170..182).contains(&x) && (30..42).contains(&y);
            let shelf_d = (205..209).contains(&x) && (40..106).contains(&y);
            divider || shelf_a || shelf_b || box_c || shelf_d
        })
    }

    /// Bookstore-sized (384 × 384 cells = 19.2 m square) with rows of shelves.
    fn bookstore_like() -> World {
        World::build(384, 384, |x, y| {
            let shelves = (40..340).contains(&x)
                && (x % 60) < 6
                && (30..350).contains(&y)
                && !(170..200).contains(&y);
            let tables = (x % 90 > 70) && (y % 80 > 60) && (20..360).contains(&x);
            shelves || tables
        })
    }

    fn build(w: i64, h: i64, inner: impl Fn(i64, i64) -> bool) -> World {
        let mut occ = vec![false; (w * h) as usize];
        for y in 0..h {
            for x in 0..w {
                let outer = x < 2 || y < 2 || x >= w - 2 || y >= h - 2;
                occ[(y * w + x) as usize] = outer || inner(x, y);
            }
        }
        World { w, h, occ }
    }

    fn occupied(&self, x: i64, y: i64) -> bool {
        x < 0 || y < 0 || x >= self.w || y >= self.h || self.occ[(y * self.w + x) as usize]
    }

    /// Exact grid traversal from (x, y) along angle a; distance to the first wall.
    fn raycast(&self, x: f64, y: f64, a: f64, max: f64) -> f64 {
        let (s, c) = a.sin_cos();
        let (x0, y0) = (x / CELL_M, y / CELL_M);
        let (mut ix, mut iy) = (x0.floor() as i64, y0.floor() as i64);
        let sx = if c > 0.0 { 1 } else { -1 };
        let sy = if s > 0.0 { 1 } else { -1 };
        let tdx = if c != 0.0 {
            1.0 / c.abs()
        } else {
            f64::INFINITY
        };
        let tdy = if s != 0.0 {
            1.0 / s.abs()
        } else {
            f64::INFINITY
        };
        let mut tmx = if c > 0.0 {
            (ix as f64 + 1.0 - x0) * tdx
        } else {
            (x0 - ix as f64) * tdx
        };
        let mut tmy = if s > 0.0 {
            (iy as f64 + 1.0 - y0) * tdy
        } else {
            (y0 - iy as f64) * tdy
        };
        loop {
            let t = if tmx < tmy {
                ix += sx;
                let t = tmx;
                tmx += tdx;
                t
            } else {
                iy += sy;
                let t = tmy;
                tmy += tdy;
                t
            };
            if t * CELL_M > max {
                return f64::INFINITY;
            }
            if self.occupied(ix, iy) {
                return t * CELL_M;
            }
        }
    }

    /// Whether a disc of radius r at (x, y) overlaps any wall cell.
    fn collides(&self, x: f64, y: f64, r: f64) -> bool {
        let (cx, cy) = ((x / CELL_M).floor() as i64, (y / CELL_M).floor() as i64);
        let k = (r / CELL_M).ceil() as i64 + 1;
        for gy in cy - k..=cy + k {
            for gx in cx - k..=cx + k {
                if !self.occupied(gx, gy) {
                    continue;
                }
                // Closest point of the cell square to the centre.
                let px = x.clamp(gx as f64 * CELL_M, (gx + 1) as f64 * CELL_M);
                let py = y.clamp(gy as f64 * CELL_M, (gy + 1) as f64 * CELL_M);
                if (px - x).hypot(py - y) < r {
                    return true;
                }
            }
        }
        false
    }
}

/// The default lidar's header (1500 beams over 180°, 5 m).
pub(super) fn header() -> ScanHeader {
    ipc_types::config::LidarConfig::default().scan_header()
}

fn scan(world: &World, p: Pose2, h: &ScanHeader) -> Vec<f32> {
    (0..h.beams)
        .map(|i| {
            let a = p.yaw_rad + (h.angle_min_rad + h.angle_increment_rad * i as f32) as f64;
            world.raycast(p.x_m, p.y_m, a, h.range_max_m as f64) as f32
        })
        .collect()
}

struct RunResult {
    done_tick: Option<u64>,
    coverage: f64,
    trace: Vec<(u64, u64)>,
    min_clearance: f64,
}

/// Runs one brain in the two-room world from world pose `start` for at most `ticks`.
fn run(world: &World, start: Pose2, ticks: u64) -> RunResult {
    run_with(world, start, ticks, Mapping::LogOdds)
}

fn run_with(world: &World, start: Pose2, ticks: u64, mapping: Mapping) -> RunResult {
    let h = header();
    let robot = RobotConfig::default();
    let mut brain = Brain::new(BrainConfig {
        mapping,
        ..nf_config()
    });
    let mut truth = start;
    let odom_from_world = start.inverse();
    let mut done_tick = None;
    let mut trace = Vec::new();
    let mut min_clearance = f64::INFINITY;
    for tick in 0..ticks {
        let odom = odom_from_world.compose(&truth);
        let ranges = scan(world, truth, &h);
        if let Some(s) = view(&h, &ranges) {
            brain.on_scan(odom, &s);
        };
        let d = brain.decide(tick, odom, view(&h, &ranges).as_ref(), &[]);
        // Backwards only in a safety-stop recovery, along the robot's own trail.
        assert!(d.v_mps.abs() <= robot.max_v_mps + 1e-9);
        assert!(d.omega_rps.abs() <= robot.max_omega_rps + 1e-9);
        trace.push((d.v_mps.to_bits(), d.omega_rps.to_bits()));
        if d.done {
            done_tick = Some(tick);
            break;
        }
        // Unicycle integration in 10 physics substeps, checking contact at each.
        for _ in 0..10 {
            let dt = 0.02;
            let next = Pose2::new(
                truth.x_m + d.v_mps * dt * truth.yaw_rad.cos(),
                truth.y_m + d.v_mps * dt * truth.yaw_rad.sin(),
                truth.yaw_rad + d.omega_rps * dt,
            );
            assert!(
                !world.collides(next.x_m, next.y_m, robot.radius_m),
                "collision at tick {tick}: {next:?}"
            );
            truth = next;
        }
        for k in 0..16 {
            let a = k as f64 * std::f64::consts::TAU / 16.0;
            let r = world.raycast(truth.x_m, truth.y_m, a, 1.0);
            min_clearance = min_clearance.min(r - robot.radius_m);
        }
    }
    brain.map_mut().refresh();
    // Coverage of the world's free cells by the fused map (odom = world shifted by start).
    let (mut free, mut seen) = (0usize, 0usize);
    for gy in 0..world.h {
        for gx in 0..world.w {
            if world.occupied(gx, gy) {
                continue;
            }
            free += 1;
            let (x, y) = cell_center(gx, gy);
            let (ox, oy) = odom_from_world.transform_point(x, y);
            if let Some((cx, cy)) = cell_of(ox, oy) {
                if brain.map().fused_cell(cx, cy) != 0 {
                    seen += 1;
                }
            }
        }
    }
    RunResult {
        done_tick,
        coverage: seen as f64 / free as f64,
        trace,
        min_clearance,
    }
}

#[test]
fn explores_two_rooms_until_done() {
    let t0 = std::time::Instant::now();
    let r = run(&World::two_rooms(), Pose2::new(0.8, 1.5, 0.3), 4000);
    eprintln!(
        "done at tick {:?}, coverage {:.3}, min clearance {:.3} m, {:?}",
        r.done_tick,
        r.coverage,
        r.min_clearance,
        t0.elapsed()
    );
    assert!(r.done_tick.is_some(), "never finished");
    assert!(r.coverage >= 0.9, "coverage {}", r.coverage);
    assert!(r.min_clearance > 0.0);
}

#[test]
fn gp_explores_two_rooms_until_done() {
    let t0 = std::time::Instant::now();
    let r = run_with(
        &World::two_rooms(),
        Pose2::new(0.8, 1.5, 0.3),
        4000,
        Mapping::Gp,
    );
    eprintln!(
        "gp: done at tick {:?}, coverage {:.3}, min clearance {:.3} m, {:?}",
        r.done_tick,
        r.coverage,
        r.min_clearance,
        t0.elapsed()
    );
    assert!(r.done_tick.is_some(), "never finished");
    assert!(r.coverage >= 0.9, "coverage {}", r.coverage);
    assert!(r.min_clearance > 0.0);
}

#[test]
fn gp_explores_big_rooms_until_done() {
    let t0 = std::time::Instant::now();
    let r = run_with(
        &World::two_big_rooms(),
        Pose2::new(0.6, 0.6, 0.0),
        12_000,
        Mapping::Gp,
    );
    eprintln!(
        "gp big: done at tick {:?}, coverage {:.3}, min clearance {:.3} m, {:?}",
        r.done_tick,
        r.coverage,
        r.min_clearance,
        t0.elapsed()
    );
    assert!(r.done_tick.is_some(), "never finished");
    assert!(r.coverage >= 0.9, "coverage {}", r.coverage);
    assert!(r.min_clearance > 0.0);
}

/// GP run on the bookstore-sized world (`--ignored --nocapture` in release).
#[test]
#[ignore]
fn gp_bookstore_sized_until_done() {
    let t0 = std::time::Instant::now();
    let r = run_with(
        &World::bookstore_like(),
        Pose2::new(1.0, 1.0, 0.3),
        12_000,
        Mapping::Gp,
    );
    eprintln!(
        "gp bookstore: done at tick {:?}, coverage {:.3}, min clearance {:.3} m, {:?}",
        r.done_tick,
        r.coverage,
        r.min_clearance,
        t0.elapsed()
    );
    assert!(r.done_tick.is_some(), "never finished");
    assert!(r.coverage >= 0.9, "coverage {}", r.coverage);
}

#[test]
fn gp_deterministic() {
    let w = World::two_big_rooms();
    let a = run_with(&w, Pose2::new(4.5, 0.8, 2.0), 300, Mapping::Gp);
    let b = run_with(&w, Pose2::new(4.5, 0.8, 2.0), 300, Mapping::Gp);
    assert_eq!(a.trace, b.trace);
}

#[test]
fn explores_big_rooms_until_done() {
    let t0 = std::time::Instant::now();
    let r = run(&World::two_big_rooms(), Pose2::new(0.6, 0.6, 0.0), 12_000);
    eprintln!(
        "big: done at tick {:?}, coverage {:.3}, min clearance {:.3} m, {:?}",
        r.done_tick,
        r.coverage,
        r.min_clearance,
        t0.elapsed()
    );
    assert!(r.done_tick.is_some(), "never finished");
    assert!(r.coverage >= 0.9, "coverage {}", r.coverage);
    assert!(r.min_clearance > 0.0);
    // Sanity check of the coverage measure: one scan sees only a fraction.
    let first = run(&World::two_big_rooms(), Pose2::new(0.6, 0.6, 0.0), 1);
    assert!(
        first.coverage < 0.3,
        "first-scan coverage {}",
        first.coverage
    );
}

/// Timing report on a bookstore-sized world (run with `--ignored --nocapture` in release).
#[test]
#[ignore]
fn perf_bookstore_sized() {
    use std::time::Instant;
    let world = World::bookstore_like();
    let h = header();
    let start = Pose2::new(1.0, 1.0, 0.3);
    let odom_from_world = start.inverse();
    let mut brain = Brain::new(nf_config());
    let mut truth = start;
    let (mut scan_t, mut scans) = (0.0f64, 0u32);
    let (mut replan_t, mut replan_max, mut replans) = (0.0f64, 0.0f64, 0u32);
    let (mut other_t, mut others) = (0.0f64, 0u32);
    let mut done = None;
    for tick in 0..6000u64 {
        let odom = odom_from_world.compose(&truth);
        let ranges = scan(&world, truth, &h);
        let t = Instant::now();
        if let Some(s) = view(&h, &ranges) {
            brain.on_scan(odom, &s);
        };
        scan_t += t.elapsed().as_secs_f64();
        scans += 1;
        let before = brain.stats().replans;
        let t = Instant::now();
        let d = brain.decide(tick, odom, view(&h, &ranges).as_ref(), &[]);
        let e = t.elapsed().as_secs_f64();
        if brain.stats().replans > before {
            replan_t += e;
            replan_max = replan_max.max(e);
            replans += 1;
        } else {
            other_t += e;
            others += 1;
        }
        if d.done {
            done = Some(tick);
            break;
        }
        for _ in 0..10 {
            let dt = 0.02;
            truth = Pose2::new(
                truth.x_m + d.v_mps * dt * truth.yaw_rad.cos(),
                truth.y_m + d.v_mps * dt * truth.yaw_rad.sin(),
                truth.yaw_rad + d.omega_rps * dt,
            );
            assert!(!world.collides(truth.x_m, truth.y_m, 0.105), "collision");
        }
    }
    let bbox = brain.map().fused_bbox().unwrap();
    eprintln!(
        "own bbox {:?} fused {:?}",
        brain.map().own().observed_bbox(),
        bbox
    );
    {
        let map = brain.map();
        let rect = bbox.expand(20);
        let cfg = brain.config().costmap;
        let t = Instant::now();
        let cm = Costmap::build(rect, &cfg, |x, y| map.fused_cell(x, y), &[]);
        let t_cm = t.elapsed();
        let t = Instant::now();
        let df = dijkstra(&cm, (20, 20), 8).unwrap();
        let t_df = t.elapsed();
        let t = Instant::now();
        let fr = find_frontiers(&cm, &df, 5);
        eprintln!(
            "components on {}x{}: costmap {:?}, dijkstra {:?}, frontiers {:?} ({})",
            rect.width(),
            rect.height(),
            t_cm,
            t_df,
            t.elapsed(),
            fr.len()
        );
    }
    eprintln!(
        "done {done:?}; explored {} cells, bbox {}x{}; integrate_scan mean {:.3} ms; \
         replan decide mean {:.2} ms max {:.2} ms ({replans}); other decide mean {:.3} ms",
        brain.map().explored_cells(),
        bbox.width(),
        bbox.height(),
        1e3 * scan_t / scans as f64,
        1e3 * replan_t / replans.max(1) as f64,
        1e3 * replan_max,
        1e3 * other_t / others.max(1) as f64,
    );
}

#[test]
fn deterministic() {
    let w = World::two_big_rooms();
    let a = run(&w, Pose2::new(4.5, 0.8, 2.0), 300);
    let b = run(&w, Pose2::new(4.5, 0.8, 2.0), 300);
    assert_eq!(a.trace, b.trace);
}

#[test]
fn first_scan_does_not_end_exploration() {
    let world = World::two_rooms();
    let h = header();
    let mut brain = Brain::new(nf_config());
    let start = Pose2::new(0.8, 1.5, 0.0);
    let ranges = scan(&world, start, &h);
    if let Some(s) = view(&h, &ranges) {
        brain.on_scan(Pose2::IDENTITY, &s);
    };
    let d = brain.decide(0, Pose2::IDENTITY, view(&h, &ranges).as_ref(), &[]);
    assert!(!d.done);
    assert!(d.goal.is_some());
    // Garbage scans: still not done, the robot turns to look.
    let mut b2 = Brain::new(nf_config());
    let bad = vec![f32::NAN; 1500];
    let mut hb = h;
    hb.range_max_m = f32::NAN;
    if let Some(s) = view(&hb, &bad) {
        b2.on_scan(Pose2::IDENTITY, &s);
    };
    let d = b2.decide(0, Pose2::IDENTITY, view(&hb, &bad).as_ref(), &[]);
    assert!(!d.done);
    assert_eq!(d.v_mps, 0.0);
    let d = b2.decide(
        1,
        Pose2::new(f64::NAN, 0.0, 0.0),
        view(&hb, &bad[..3]).as_ref(),
        &[],
    );
    assert!(!d.done && d.v_mps == 0.0 && d.omega_rps == 0.0);
}

#[test]
fn boxed_in_is_not_done() {
    // Occupied cells all round the robot: no start cell within the recovery radius.
    let mut brain = Brain::new(nf_config());
    for gx in -20i64..=20 {
        for gy in -20i64..=20 {
            brain.map_mut().own_mut().set_cell(gx, gy, 60);
        }
    }
    let h = header();
    let r = vec![f32::INFINITY; 1500];
    for tick in 0..100 {
        let yaw = tick as f64 * 0.16;
        let d = brain.decide(tick, Pose2::new(0.0, 0.0, yaw), view(&h, &r).as_ref(), &[]);
        assert!(!d.done && d.v_mps == 0.0, "tick {tick}: {d:?}");
    }
}

#[test]
fn neighbour_goals_spread_choice() {
    // A 4 m long, 1 m wide corridor along x, walled at y = ±0.55 m, open (unknown)
    // at both ends.
    let mut brain = Brain::new(nf_config());
    let h = ScanHeader {
        beams: 2,
        angle_min_rad: 0.0,
        angle_increment_rad: std::f32::consts::PI,
        range_max_m: 2.0,
        ..Default::default()
    };
    for gx in -40..=40 {
        for gy in -12i64..=12 {
            let v = if gy.abs() >= 11 { 60 } else { -60 };
            brain.map_mut().own_mut().set_cell(gx, gy, v);
        }
    }
    let me = Pose2::new(0.3, 0.0, 0.0);
    let d = brain.decide(0, me, view(&h, &[f32::INFINITY; 2]).as_ref(), &[]);
    let g = d.goal.unwrap();
    assert!(g.0 > 0.0, "nearest frontier is +x: {g:?}");
    let mut brain2 = brain.clone();
    brain2.goal = None;
    let n = [NeighbourView {
        id: 7,
        pose: None,
        goal: Some((2.0, 0.0)),
        age_ticks: 0,
    }];
    let d = brain2.decide(100, me, view(&h, &[f32::INFINITY; 2]).as_ref(), &n);
    let g = d.goal.unwrap();
    assert!(g.0 < 0.0, "neighbour takes +x, so go -x: {g:?}");
}

/// A 1.1 m wide corridor along x from −2 m to +2 m (cells walled at |gy| ≥ 11), open
/// (unknown) at both ends; the +x end narrowed to `east_open` cells of opening.
pub(super) fn corridor(brain: &mut Brain, east_open: i64) {
    for gx in -40..=40 {
        for gy in -12i64..=12 {
            let wall = gy.abs() >= 11 || (gx == 40 && gy.abs() > east_open / 2);
            brain
                .map_mut()
                .own_mut()
                .set_cell(gx, gy, if wall { 60 } else { -60 });
        }
    }
}

/// Ranges of the default lidar at `p` (odom frame) seeing a wall across the corridor at
/// x = `wall_x` and the corridor's side walls at y = ±0.55 m.
fn corridor_scan(p: Pose2, wall_x: f64, h: &ScanHeader) -> Vec<f32> {
    (0..h.beams)
        .map(|i| {
            let a = p.yaw_rad + (h.angle_min_rad + h.angle_increment_rad * i as f32) as f64;
            let (s, c) = a.sin_cos();
            let to_wall = if c > 1e-9 {
                (wall_x - p.x_m) / c
            } else {
                f64::INFINITY
            };
            let to_side = if s.abs() > 1e-9 {
                (0.55 * s.signum() - p.y_m) / s
            } else {
                f64::INFINITY
            };
            to_wall.min(to_side).min(h.range_max_m as f64 + 1.0) as f32
        })
        .collect()
}

#[test]
fn a_wall_the_lidar_sees_but_the_map_lacks_is_not_planned_through() {
    // The map says the corridor is open to +x; the lidar sees a wall across it 0.5 m ahead
    // (a neighbour's misplaced tiles, a smoothed-away obstacle). Without the live layer the
    // robot plans into that wall (the nearest frontier is +x) and the safety stop holds it.
    let h = header();
    let me = Pose2::new(0.3, 0.0, 0.0);
    let ranges = corridor_scan(me, 0.8, &h);
    let goal_with = |live: bool| {
        let mut brain = Brain::new(BrainConfig {
            live: LiveConfig {
                enabled: live,
                ..LiveConfig::default()
            },
            ..nf_config()
        });
        corridor(&mut brain, 20);
        brain.spun_rad = std::f64::consts::TAU;
        let d = brain.decide(0, me, view(&h, &ranges).as_ref(), &[]);
        let path_beyond = brain.path().iter().any(|p| p.0 > 0.8);
        (d.goal.expect("a goal"), path_beyond)
    };
    let (g, through) = goal_with(false);
    assert!(
        g.0 > 0.0 && through,
        "without the layer: +x through the wall {g:?}"
    );
    let (g, through) = goal_with(true);
    assert!(
        g.0 < 0.0 && !through,
        "the wall seen ahead closes +x: {g:?}"
    );
}

#[test]
fn the_frontier_being_pursued_stays_a_goal_when_it_shrinks_below_the_size_threshold() {
    // +x end: an opening of 9 cells (below the 12-cell threshold), 1.7 m away; −x end:
    // the full 21-cell opening, 2.3 m away.
    let h = header();
    let none = vec![f32::INFINITY; h.beams as usize];
    let me = Pose2::new(0.3, 0.0, 0.0);
    let first_goal = |commit: bool| {
        let mut brain = Brain::new(BrainConfig {
            commit_min_cells: if commit { 3 } else { 12 },
            live: LiveConfig {
                enabled: false,
                ..LiveConfig::default()
            },
            ..nf_config()
        });
        corridor(&mut brain, 8);
        brain.spun_rad = std::f64::consts::TAU;
        // The robot was heading for the +x frontier when it was larger.
        brain.goal = Some(GoalState {
            point: (2.025, 0.025),
            look_yaw: 0.0,
            best_dist: 1.7,
            best_path_m: 1.7,
            last_progress_tick: 0,
            source: GoalSource::Frontier,
        });
        let d = brain.decide(0, me, view(&h, &none).as_ref(), &[]);
        d.goal.expect("a goal")
    };
    assert!(
        first_goal(false).0 < 0.0,
        "without commitment it turns round"
    );
    let g = first_goal(true);
    assert!(g.0 > 1.5, "committed: it finishes the +x frontier {g:?}");
}

#[test]
fn a_moving_teammate_down_a_narrow_corridor_does_not_close_it_but_a_standing_one_does() {
    // A 0.75 m corridor from x = −2 m to +1.5 m, closed at −x, opening into a room with
    // unknown beyond; a teammate in the corridor 2.4 m ahead. Moving (it announces a goal) it will be gone by the time the robot gets
    // there: the frontier beyond it stays the goal. Standing (no goal) it closes the corridor
    // (with the tight retry — through teammates' bodies, at the bare radius — made the same
    // as the first attempt, as it would open the corridor again).
    let h = header();
    let none = vec![f32::INFINITY; h.beams as usize];
    let me = Pose2::new(-1.8, 0.0, 0.0);
    let make = || {
        let mut brain = Brain::new(BrainConfig {
            live: LiveConfig {
                enabled: false,
                ..LiveConfig::default()
            },
            tight_ignores_neighbours: false,
            tight_lethal_margin_m: CostmapConfig::default().lethal_margin_m,
            moving_body_lethal_within_m: 2.0,
            ..nf_config()
        });
        for gx in -40..=40 {
            for gy in -12i64..=12 {
                let wall = (gy.abs() >= 8 && gx < 30) || gx == -40;
                brain
                    .map_mut()
                    .own_mut()
                    .set_cell(gx, gy, if wall { 60 } else { -60 });
            }
        }
        brain.spun_rad = std::f64::consts::TAU;
        brain
    };
    let mate = |goal: Option<(f64, f64)>| NeighbourView {
        id: 7,
        pose: Some(Pose2::new(0.6, 0.0, 0.0)),
        goal,
        age_ticks: 0,
    };
    let d = make().decide(0, me, view(&h, &none).as_ref(), &[]);
    assert!(d.goal.is_some_and(|g| g.0 > 1.5), "alone: {d:?}");
    let d = make().decide(0, me, view(&h, &none).as_ref(), &[mate(Some((9.0, 0.0)))]);
    assert!(d.goal.is_some_and(|g| g.0 > 1.5), "moving: {d:?}");
    let d = make().decide(0, me, view(&h, &none).as_ref(), &[mate(None)]);
    assert!(d.goal.is_none_or(|g| g.0 < 0.6), "standing: {d:?}");
}
