//! Differential-drive bodies on the world grid (DESIGN §5).
//!
//! Per physics substep each body, in robot-index order, integrates its clamped command
//! `(v, ω)` exactly along the arc. If the new pose's disc would touch a solid cell or come
//! closer than `2·radius` (centre distance) to another body, the body does not translate
//! this substep; it still applies the rotation (a disc rotating in place never newly
//! collides). A collision is counted once per contact episode: on the transition into
//! contact. The episode ends when a translation succeeds. `distance_m` accumulates the true
//! path length. Long substeps (|v|·dt above a quarter of the radius or a cell) are checked
//! at intermediate points along the arc so a body cannot tunnel through a thin wall.

use ipc_types::config::RobotConfig;
use ipc_types::frames::{normalize_angle, Pose2};

use crate::world::World;

/// One robot's true body state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Body {
    pub pose: Pose2,
    /// True path length travelled.
    pub distance_m: f64,
    /// Contact episodes so far.
    pub collisions: u32,
    /// In contact (the last translation attempt was blocked and none has succeeded since).
    pub in_contact: bool,
    /// The clamped command applied in the last substep.
    pub v_mps: f64,
    pub omega_rps: f64,
}

impl Body {
    pub fn new(pose: Pose2) -> Body {
        Body {
            pose,
            ..Body::default()
        }
    }
}

/// Clamps a command to the body's limits; `None` and non-finite components become 0.
pub fn clamp_cmd(cmd: Option<(f64, f64)>, robot: &RobotConfig) -> (f64, f64) {
    let (v, w) = cmd.unwrap_or((0.0, 0.0));
    let v = if v.is_finite() { v } else { 0.0 };
    let w = if w.is_finite() { w } else { 0.0 };
    let vmax = robot.max_v_mps.abs();
    let wmax = robot.max_omega_rps.abs();
    (v.clamp(-vmax, vmax), w.clamp(-wmax, wmax))
}

/// Exact unicycle integration of `(v, ω)` over `dt` from `pose` (arc, or straight line
/// when `ω ≈ 0`).
pub fn integrate_arc(pose: Pose2, v: f64, w: f64, dt: f64) -> Pose2 {
    let th = pose.yaw_rad;
    let dth = w * dt;
    if dth.abs() < 1e-9 {
        let (s, c) = (th + 0.5 * dth).sin_cos();
        Pose2::new(pose.x_m + v * dt * c, pose.y_m + v * dt * s, th + dth)
    } else {
        let r = v / w;
        let (s0, c0) = th.sin_cos();
        let (s1, c1) = (th + dth).sin_cos();
        Pose2::new(pose.x_m + r * (s1 - s0), pose.y_m - r * (c1 - c0), th + dth)
    }
}

/// True when a disc of `radius` at (x, y) touches no wall and no other body (`skip` is the
/// moving body's own index).
fn pose_free(world: &World, bodies: &[Body], skip: usize, x: f64, y: f64, radius: f64) -> bool {
    if !world.is_free_disc(x, y, radius) {
        return false;
    }
    let min2 = 4.0 * radius * radius;
    bodies.iter().enumerate().all(|(j, b)| {
        if j == skip {
            return true;
        }
        let (dx, dy) = (b.pose.x_m - x, b.pose.y_m - y);
        dx * dx + dy * dy >= min2
    })
}

/// One physics substep of length `dt` for all bodies, in index order. Missing commands
/// (`cmds` shorter than `bodies`) are stops.
pub fn step_bodies(
    world: &World,
    bodies: &mut [Body],
    cmds: &[Option<(f64, f64)>],
    robot: &RobotConfig,
    dt: f64,
) {
    let dt = if dt.is_finite() && dt > 0.0 { dt } else { 0.0 };
    let radius = robot.radius_m;
    let res = world.resolution_m;
    for i in 0..bodies.len() {
        let (v, w) = clamp_cmd(cmds.get(i).copied().flatten(), robot);
        let pose = bodies[i].pose;
        bodies[i].v_mps = v;
        bodies[i].omega_rps = w;
        let len = v.abs() * dt;
        if len == 0.0 {
            // Rotation in place (or nothing): never a new contact.
            bodies[i].pose = Pose2::new(pose.x_m, pose.y_m, normalize_angle(pose.yaw_rad + w * dt));
            continue;
        }
        let checks = ((len / (0.25 * radius.min(res).max(1e-6))).ceil() as usize).clamp(1, 1000);
        let mut ok = true;
        let mut new_pose = pose;
        for k in 1..=checks {
            let p = integrate_arc(pose, v, w, dt * k as f64 / checks as f64);
            if !pose_free(world, bodies, i, p.x_m, p.y_m, radius) {
                ok = false;
                break;
            }
            new_pose = p;
        }
        let b = &mut bodies[i];
        if ok {
            b.pose = new_pose;
            b.distance_m += len;
            b.in_contact = false;
        } else {
            b.pose = Pose2::new(pose.x_m, pose.y_m, pose.yaw_rad + w * dt);
            if !b.in_contact {
                b.collisions += 1;
                b.in_contact = true;
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn corridor() -> World {
        // 100×20 cells of 0.05 m, solid border; a wall at cx = 60.
        let (w, h) = (100, 20);
        let mut occ = vec![false; w * h];
        for cy in 0..h {
            for cx in 0..w {
                if cx == 0 || cy == 0 || cx == w - 1 || cy == h - 1 || cx == 60 {
                    occ[cy * w + cx] = true;
                }
            }
        }
        World::from_grid("corridor", w, h, 0.05, 0.0, 0.0, occ)
    }

    #[test]
    fn arc_integration_is_exact() {
        // A full circle of radius v/ω returns to the start.
        let mut p = Pose2::new(1.0, 2.0, 0.3);
        let (v, w) = (0.2, 0.8);
        let n = 400;
        let dt = std::f64::consts::TAU / (w * n as f64);
        let start = p;
        for _ in 0..n {
            p = integrate_arc(p, v, w, dt);
        }
        assert!(p.distance_to(&start) < 1e-9, "{p:?}");
        let q = integrate_arc(start, 0.2, 0.0, 1.0);
        assert!((q.x_m - (1.0 + 0.2 * 0.3f64.cos())).abs() < 1e-12);
    }

    #[test]
    fn never_overlaps_a_wall_and_counts_one_collision() {
        let world = corridor();
        let cfg = RobotConfig::default();
        let mut bodies = vec![Body::new(Pose2::new(1.0, 0.5, 0.0))];
        for _ in 0..2000 {
            step_bodies(&world, &mut bodies, &[Some((10.0, 0.0))], &cfg, 0.02);
            let b = bodies[0];
            assert!(world.is_free_disc(b.pose.x_m, b.pose.y_m, cfg.radius_m));
        }
        let b = bodies[0];
        assert_eq!(b.collisions, 1);
        assert!(b.in_contact);
        // Stopped within one step (4 mm) of the wall face at x = 3.0.
        assert!(b.pose.x_m + cfg.radius_m <= 3.0 && b.pose.x_m + cfg.radius_m > 3.0 - 0.0041);
        assert!((b.distance_m - (b.pose.x_m - 1.0)).abs() < 1e-9);
        // Rotating in contact still turns, no new collision.
        step_bodies(&world, &mut bodies, &[Some((0.1, 0.8))], &cfg, 0.02);
        assert!((bodies[0].pose.yaw_rad - 0.016).abs() < 1e-12);
        assert_eq!(bodies[0].collisions, 1);
        // Backing off ends the episode; driving in again is a second one.
        for _ in 0..10 {
            step_bodies(&world, &mut bodies, &[Some((-0.2, 0.0))], &cfg, 0.02);
        }
        assert!(!bodies[0].in_contact);
        for _ in 0..200 {
            step_bodies(&world, &mut bodies, &[Some((0.2, 0.0))], &cfg, 0.02);
        }
        assert_eq!(bodies[0].collisions, 2);
    }

    #[test]
    fn bodies_block_each_other_and_commands_are_clamped() {
        let world = corridor();
        let cfg = RobotConfig::default();
        let mut bodies = vec![
            Body::new(Pose2::new(1.0, 0.5, 0.0)),
            Body::new(Pose2::new(1.6, 0.5, std::f64::consts::PI)),
        ];
        for _ in 0..500 {
            step_bodies(
                &world,
                &mut bodies,
                &[Some((0.2, 0.0)), Some((f64::NAN, f64::INFINITY))],
                &cfg,
                0.02,
            );
            let d = bodies[0].pose.distance_to(&bodies[1].pose);
            assert!(d >= 2.0 * cfg.radius_m);
        }
        assert_eq!(bodies[0].collisions, 1);
        assert_eq!(bodies[1].collisions, 0);
        assert_eq!(bodies[1].pose, Pose2::new(1.6, 0.5, std::f64::consts::PI));
        assert_eq!(clamp_cmd(Some((5.0, -5.0)), &cfg), (0.2, -0.8));
        assert_eq!(clamp_cmd(None, &cfg), (0.0, 0.0));
    }

    #[test]
    fn fast_bodies_do_not_tunnel() {
        let world = corridor();
        let cfg = RobotConfig {
            max_v_mps: 100.0,
            ..RobotConfig::default()
        };
        let mut bodies = vec![Body::new(Pose2::new(1.0, 0.5, 0.0))];
        step_bodies(&world, &mut bodies, &[Some((100.0, 0.0))], &cfg, 0.05);
        assert!(bodies[0].pose.x_m < 3.0);
    }
}
