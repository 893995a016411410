use super::*;
use ipc_types::msg::ScanHeader;

/// A wall along y = `wall_y` (the world below it is solid) and, with `left_x`, one along
/// x = `left_x` (the world left of it is solid).
fn walls_scan(pose: Pose2, wall_y: f64, left_x: Option<f64>) -> (ScanHeader, Vec<f32>) {
    let h = ipc_types::config::LidarConfig::default().scan_header();
    let r = (0..h.beams)
        .map(|i| {
            let a = pose.yaw_rad + (h.angle_min_rad + h.angle_increment_rad * i as f32) as f64;
            let (s, c) = a.sin_cos();
            let mut d = if s < -1e-6 {
                (wall_y - pose.y_m) / s
            } else {
                f64::INFINITY
            };
            if let Some(lx) = left_x.filter(|_| c < -1e-6) {
                d = d.min((lx - pose.x_m) / c);
            }
            if d > 0.0 && d <= 5.0 {
                d as f32
            } else {
                f32::INFINITY
            }
        })
        .collect();
    (h, r)
}

fn wall_scan(pose: Pose2, wall_y: f64) -> (ScanHeader, Vec<f32>) {
    walls_scan(pose, wall_y, None)
}

fn straight_trail(from: (f64, f64), to: (f64, f64)) -> Vec<(f64, f64)> {
    (0..=50)
        .map(|k| {
            let t = k as f64 / 50.0;
            (from.0 + t * (to.0 - from.0), from.1 + t * (to.1 - from.1))
        })
        .collect()
}

#[test]
fn rear_is_clear_only_on_the_trail_away_from_walls_and_teammates() {
    let cfg = UnstickConfig::default();
    let robot = RobotConfig::default();
    // Drove from (0, 1) down to (0, 0.2), facing −y; a wall below y = 0.05.
    let trail = straight_trail((0.0, 1.0), (0.0, 0.2));
    let pose = Pose2::new(0.0, 0.2, -std::f64::consts::FRAC_PI_2);
    let free = |_: (f64, f64), _: f64| false;
    let rear = Around {
        trail: &trail,
        occupied_near: &free,
        others: &[],
        prefer_rad: 0.0,
    };
    assert!(rear_clear(pose, 0.3, &rear, &cfg, &robot));
    // Facing +x, "behind" is off the trail.
    assert!(!rear_clear(
        Pose2::new(0.0, 0.2, 0.0),
        0.1,
        &rear,
        &cfg,
        &robot
    ));
    // A teammate behind.
    let others = [(0.0, 0.6)];
    let with_mate = Around {
        others: &others,
        ..rear
    };
    assert!(!rear_clear(pose, 0.1, &with_mate, &cfg, &robot));
    // An occupied cell behind (the map says a box was put there).
    let boxed = |p: (f64, f64), r: f64| (p.0 - 0.0).hypot(p.1 - 0.38) < r;
    let with_box = Around {
        occupied_near: &boxed,
        ..rear
    };
    assert!(!rear_clear(pose, 0.1, &with_box, &cfg, &robot));
    // A pose jump in the trail is not a path.
    let jumped = vec![(0.0, 1.0), (0.0, 0.2)];
    let with_jump = Around {
        trail: &jumped,
        ..rear
    };
    assert!(!rear_clear(pose, 0.1, &with_jump, &cfg, &robot));
    assert!(!rear_clear(pose, f64::NAN, &rear, &cfg, &robot));
}

#[test]
fn the_freest_heading_turns_away_from_a_wall_ahead() {
    let robot = RobotConfig::default();
    // Facing −y at 0.15 m from a wall along y = 0: only headings along the wall are free.
    let pose = Pose2::new(0.0, 0.15, -std::f64::consts::FRAC_PI_2);
    let (h, r) = wall_scan(pose, 0.0);
    let scan = Scan::new(&h, &r).ok();
    let off = freest_heading(scan.as_ref(), &robot, 1.0).unwrap_or(0.0);
    assert!(
        off > 0.9,
        "turns away from the wall, towards the preferred side: {off}"
    );
    let off = freest_heading(scan.as_ref(), &robot, -1.0).unwrap_or(0.0);
    assert!(off < -0.9, "{off}");
    assert_eq!(freest_heading(None, &robot, 0.0), None);
}

#[test]
fn a_held_robot_is_wedged_and_the_third_wedge_at_one_spot_gives_up() {
    let cfg = UnstickConfig::default();
    let mut u = Unstick::default();
    let mut wedges = Vec::new();
    for t in 0..35 {
        if let Some(w) = u.watch(&cfg, (1.0, 1.0), true, true) {
            wedges.push((t, w.attempt, w.give_up));
        }
    }
    assert_eq!(wedges, vec![(9, 1, false), (19, 2, false), (29, 3, true)]);
    // Moving, not held, or without a goal: never wedged.
    let mut u = Unstick::default();
    for t in 0..100 {
        assert!(u.watch(&cfg, (0.01 * t as f64, 0.0), true, true).is_none());
        assert!(u.watch(&cfg, (5.0, 5.0), false, true).is_none());
    }
    let mut u = Unstick::default();
    for _ in 0..100 {
        assert!(u.watch(&cfg, (5.0, 5.0), true, false).is_none());
    }
}

/// Unicycle step of 0.2 s.
fn step(p: Pose2, v: f64, w: f64) -> Pose2 {
    let mut p = p;
    for _ in 0..10 {
        p = Pose2::new(
            p.x_m + v * 0.02 * p.yaw_rad.cos(),
            p.y_m + v * 0.02 * p.yaw_rad.sin(),
            p.yaw_rad + w * 0.02,
        );
    }
    p
}

#[test]
fn the_recovery_backs_off_along_the_trail_then_turns_and_never_touches_the_walls() {
    let cfg = UnstickConfig::default();
    let robot = RobotConfig::default();
    // A dead end: walls below y = 0 and left of x = −0.25 (the map holds both); the robot
    // drove down from (0, 1) and stands 0.13 m above the bottom wall, facing it.
    let wall = |p: (f64, f64)| p.1 <= 0.0 || p.0 <= -0.25;
    let occupied = |p: (f64, f64), r: f64| p.1 - r <= 0.0 || p.0 - r <= -0.25;
    let trail = straight_trail((0.0, 1.0), (0.0, 0.13));
    let mut u = Unstick::default();
    for p in &trail {
        u.trail.record(*p, cfg.trail_spacing_m, cfg.trail_points);
    }
    let mut pose = Pose2::new(0.0, 0.13, -std::f64::consts::FRAC_PI_2);
    u.start(&cfg, 0, (pose.x_m, pose.y_m));
    let mut reversed = 0;
    for tick in 0..60 {
        let (h, r) = walls_scan(pose, 0.0, Some(-0.25));
        let scan = Scan::new(&h, &r).ok();
        let trail = u.trail.points().to_vec();
        let rear = Around {
            trail: &trail,
            occupied_near: &occupied,
            others: &[],
            prefer_rad: 0.0,
        };
        let Some((v, w)) = u.command(&cfg, tick, pose, scan.as_ref(), &rear, &robot) else {
            break;
        };
        reversed += (v < 0.0) as u32;
        pose = step(pose, v, w);
        u.trail
            .record((pose.x_m, pose.y_m), cfg.trail_spacing_m, cfg.trail_points);
        for k in 0..16 {
            let a = k as f64 * std::f64::consts::TAU / 16.0;
            let q = (
                pose.x_m + robot.radius_m * a.cos(),
                pose.y_m + robot.radius_m * a.sin(),
            );
            assert!(!wall(q), "touched a wall at tick {tick}: {pose:?}");
        }
    }
    assert_eq!(u.phase(), Phase::Idle);
    assert!(reversed > 5, "backed off for {reversed} ticks");
    assert!(
        pose.y_m > 0.3 && pose.y_m < 0.5,
        "backed off 0.2–0.3 m: {pose:?}"
    );
    assert!(
        pose.yaw_rad.cos() > 0.8,
        "turned away from the wall and the left wall: {pose:?}"
    );
}
