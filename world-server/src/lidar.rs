//! Planar lidar on the world grid: exact grid traversal (Amanatides & Woo 1987), other
//! robots as discs.
//!
//! The sensor sits at the robot centre. A beam's range is the exact distance to the first
//! solid cell's boundary along the ray (or to the first other robot's disc), or no return
//! when that is beyond `range_max_m`. Returns get zero-mean Gaussian noise of σ =
//! `sigma_m`, clamped to `[0, range_max_m]` so that a value above `range_max_m` always
//! means "no return"; a beam with no return reads `f32::INFINITY`. Beam `i` points at
//! `yaw + angle_min + i·angle_increment` ([`LidarConfig::angle_min_rad`],
//! [`LidarConfig::angle_increment_rad`]).

use ipc_types::config::LidarConfig;
use ipc_types::frames::Pose2;
use rand::Rng;
use rand_distr::StandardNormal;

use crate::world::World;

/// Walks, in order, the grid cells a ray from `(x, y)` along the unit vector `(dx, dy)`
/// crosses, calling `f(cx, cy, t_enter)` for each (the start cell with `t_enter = 0`) until
/// `f` returns true or the next cell is entered beyond `max_t` metres. Cells outside the
/// grid are visited too (they are solid for [`World::is_occupied`]).
#[inline]
pub fn traverse(
    world: &World,
    x: f64,
    y: f64,
    dx: f64,
    dy: f64,
    max_t: f64,
    mut f: impl FnMut(i64, i64, f64) -> bool,
) {
    if !(x.is_finite() && y.is_finite() && dx.is_finite() && dy.is_finite()) || max_t.is_nan() {
        return;
    }
    let res = world.resolution_m;
    let gx = (x - world.origin_x_m) / res;
    let gy = (y - world.origin_y_m) / res;
    let (mut cx, mut cy) = (gx.floor() as i64, gy.floor() as i64);
    let (step_x, t_delta_x, mut t_max_x) = if dx > 0.0 {
        (1, res / dx, ((cx + 1) as f64 - gx) * res / dx)
    } else if dx < 0.0 {
        (-1, -res / dx, (cx as f64 - gx) * res / dx)
    } else {
        (0, f64::INFINITY, f64::INFINITY)
    };
    let (step_y, t_delta_y, mut t_max_y) = if dy > 0.0 {
        (1, res / dy, ((cy + 1) as f64 - gy) * res / dy)
    } else if dy < 0.0 {
        (-1, -res / dy, (cy as f64 - gy) * res / dy)
    } else {
        (0, f64::INFINITY, f64::INFINITY)
    };
    let mut t = 0.0;
    loop {
        if f(cx, cy, t) {
            return;
        }
        if t_max_x < t_max_y {
            t = t_max_x;
            if t > max_t {
                return;
            }
            cx += step_x;
            t_max_x += t_delta_x;
        } else {
            t = t_max_y;
            if t > max_t || t == f64::INFINITY {
                return;
            }
            cy += step_y;
            t_max_y += t_delta_y;
        }
    }
}

/// Distance along the unit ray `(dx, dy)` from `(x, y)` to the disc of radius `r` at
/// `(cx, cy)`; 0 when the origin is inside the disc, `None` when the ray misses it.
#[inline]
pub fn ray_disc(x: f64, y: f64, dx: f64, dy: f64, cx: f64, cy: f64, r: f64) -> Option<f64> {
    let (mx, my) = (cx - x, cy - y);
    let c = mx * mx + my * my - r * r;
    if c <= 0.0 {
        return Some(0.0);
    }
    let b = mx * dx + my * dy;
    if b <= 0.0 {
        return None;
    }
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    Some(b - disc.sqrt())
}

/// One beam from `(x, y)` at `angle` (world frame): the exact range to the first solid cell
/// or other robot disc (centres `others`, radius `radius_m`), or `None` beyond `max_range`.
/// `visit` is called for every cell traversed, including the hit cell.
#[allow(clippy::too_many_arguments)]
pub fn raycast(
    world: &World,
    x: f64,
    y: f64,
    angle: f64,
    max_range: f64,
    others: &[(f64, f64)],
    radius_m: f64,
    mut visit: impl FnMut(i64, i64),
) -> Option<f64> {
    let (dy, dx) = angle.sin_cos();
    let mut limit = max_range;
    let mut disc_hit = None;
    for &(ox, oy) in others {
        if let Some(t) = ray_disc(x, y, dx, dy, ox, oy, radius_m) {
            if t <= limit {
                limit = t;
                disc_hit = Some(t);
            }
        }
    }
    let mut hit = None;
    traverse(world, x, y, dx, dy, limit, |cx, cy, t| {
        visit(cx, cy);
        if world.is_occupied(cx, cy) {
            hit = Some(t);
            true
        } else {
            false
        }
    });
    hit.or(disc_hit)
}

/// A full scan from `pose` into `out` (one range per beam, `out.len()` beams following the
/// angles of `cfg`), with noise from `rng`. `others` are the other robots' centres.
#[allow(clippy::too_many_arguments)]
pub fn scan(
    world: &World,
    pose: Pose2,
    cfg: &LidarConfig,
    others: &[(f64, f64)],
    radius_m: f64,
    rng: &mut impl Rng,
    out: &mut [f32],
    mut visit: impl FnMut(i64, i64),
) {
    let range_max = cfg.range_max_m;
    // Only robots that can intersect a beam within range matter.
    let mut near: Vec<(f64, f64)> = Vec::with_capacity(others.len());
    for &(ox, oy) in others {
        let d = (ox - pose.x_m).hypot(oy - pose.y_m);
        if d <= range_max + radius_m {
            near.push((ox, oy));
        }
    }
    let a0 = pose.yaw_rad + cfg.angle_min_rad();
    let inc = cfg.angle_increment_rad();
    let sigma = cfg.sigma_m;
    for (i, o) in out.iter_mut().enumerate() {
        let a = a0 + i as f64 * inc;
        *o = match raycast(
            world, pose.x_m, pose.y_m, a, range_max, &near, radius_m, &mut visit,
        ) {
            None => f32::INFINITY,
            Some(r) => {
                let noisy = if sigma > 0.0 {
                    r + sigma * rng.sample::<f64, _>(StandardNormal)
                } else {
                    r
                };
                noisy.clamp(0.0, range_max.max(0.0)) as f32
            }
        };
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn brute(
        w: &World,
        x: f64,
        y: f64,
        a: f64,
        max: f64,
        others: &[(f64, f64)],
        r: f64,
    ) -> Option<f64> {
        let (s, c) = a.sin_cos();
        let step = 1e-4;
        let mut t = 0.0;
        while t <= max {
            let (px, py) = (x + t * c, y + t * s);
            let (cx, cy) = w.cell_of(px, py);
            if w.is_occupied(cx, cy) {
                return Some(t);
            }
            if others.iter().any(|&(ox, oy)| (px - ox).hypot(py - oy) < r) {
                return Some(t);
            }
            t += step;
        }
        None
    }

    fn random_world(rng: &mut ChaCha8Rng) -> World {
        let (wd, ht) = (24, 20);
        let occ = (0..wd * ht).map(|_| rng.gen_bool(0.08)).collect();
        World::from_grid("rand", wd, ht, 0.1, -1.3, 0.7, occ)
    }

    #[test]
    fn matches_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut n = 0;
        while n < 400 {
            let w = random_world(&mut rng);
            let x = rng.gen_range(-1.3..1.1);
            let y = rng.gen_range(0.7..2.7);
            let (cx, cy) = w.cell_of(x, y);
            if w.is_occupied(cx, cy) {
                continue;
            }
            let others: Vec<(f64, f64)> = (0..2)
                .map(|_| (rng.gen_range(-1.3..1.1), rng.gen_range(0.7..2.7)))
                .filter(|&(ox, oy)| (ox - x).hypot(oy - y) > 0.2)
                .collect();
            let a = rng.gen_range(-4.0..4.0);
            let max = rng.gen_range(0.1..3.0);
            let got = raycast(&w, x, y, a, max, &others, 0.1, |_, _| {});
            let want = brute(&w, x, y, a, max, &others, 0.1);
            match (got, want) {
                (Some(g), Some(b)) => assert!((g - b).abs() < 1e-3, "{g} vs {b}"),
                (None, None) => {}
                (g, b) => {
                    // Only acceptable right at the range limit.
                    let v = g.or(b).unwrap();
                    assert!((v - max).abs() < 1e-3, "{g:?} vs {b:?} max {max}");
                }
            }
            n += 1;
        }
    }

    fn box_world() -> World {
        // 10×10 cells of 0.1 m, solid border.
        let mut occ = vec![false; 100];
        for i in 0..10 {
            occ[i] = true;
            occ[90 + i] = true;
            occ[i * 10] = true;
            occ[i * 10 + 9] = true;
        }
        World::from_grid("box", 10, 10, 0.1, 0.0, 0.0, occ)
    }

    #[test]
    fn axis_aligned_rays() {
        let w = box_world();
        let (x, y) = (0.43, 0.52);
        let r = |a: f64| raycast(&w, x, y, a, 5.0, &[], 0.1, |_, _| {}).unwrap();
        assert!((r(0.0) - (0.9 - x)).abs() < 1e-12);
        assert!((r(std::f64::consts::FRAC_PI_2) - (0.9 - y)).abs() < 1e-9);
        assert!((r(std::f64::consts::PI) - (x - 0.1)).abs() < 1e-9);
        assert!((r(-std::f64::consts::FRAC_PI_2) - (y - 0.1)).abs() < 1e-9);
        // Short range: no return.
        assert_eq!(raycast(&w, x, y, 0.0, 0.4, &[], 0.1, |_, _| {}), None);
        // Visits every traversed cell, including the hit cell.
        let mut cells = vec![];
        raycast(&w, x, y, 0.0, 5.0, &[], 0.1, |cx, cy| cells.push((cx, cy)));
        assert_eq!(cells, (4..=9).map(|cx| (cx, 5)).collect::<Vec<_>>());
    }

    #[test]
    fn rays_through_corners() {
        let w = box_world();
        // Start exactly on a cell corner, diagonal ray.
        let d = raycast(
            &w,
            0.3,
            0.3,
            std::f64::consts::FRAC_PI_4,
            5.0,
            &[],
            0.1,
            |_, _| {},
        )
        .unwrap();
        assert!((d - 0.6 * std::f64::consts::SQRT_2).abs() < 1e-9, "{d}");
        // Start on a cell edge, going left (into the lower-index cell at t = 0).
        let d = raycast(
            &w,
            0.3,
            0.55,
            std::f64::consts::PI,
            5.0,
            &[],
            0.1,
            |_, _| {},
        )
        .unwrap();
        assert!((d - 0.2).abs() < 1e-9, "{d}");
        for k in 0..50 {
            let a = k as f64 * 0.1257;
            let (x, y) = (0.2 + 1e-12, 0.4 - 1e-12);
            let g = raycast(&w, x, y, a, 5.0, &[], 0.1, |_, _| {}).unwrap();
            let b = brute(&w, x, y, a, 5.0, &[], 0.1).unwrap();
            assert!((g - b).abs() < 1e-3, "{a}: {g} vs {b}");
        }
    }

    #[test]
    fn robot_discs_occlude() {
        let w = box_world();
        let d = raycast(&w, 0.2, 0.5, 0.0, 5.0, &[(0.6, 0.5)], 0.1, |_, _| {}).unwrap();
        assert!((d - 0.3).abs() < 1e-12);
        // Grazing miss.
        let d = raycast(&w, 0.2, 0.5, 0.0, 5.0, &[(0.6, 0.61)], 0.1, |_, _| {}).unwrap();
        assert!((d - 0.7).abs() < 1e-12);
        // Behind the sensor: ignored.
        let d = raycast(&w, 0.5, 0.5, 0.0, 5.0, &[(0.25, 0.5)], 0.1, |_, _| {}).unwrap();
        assert!((d - 0.4).abs() < 1e-12);
        // Disc beyond the range limit: no return.
        let big = World::from_grid("open", 200, 200, 0.1, 0.0, 0.0, vec![false; 40_000]);
        assert_eq!(
            raycast(&big, 1.0, 1.0, 0.0, 5.0, &[(6.2, 1.0)], 0.1, |_, _| {}),
            None
        );
        let d = raycast(&big, 1.0, 1.0, 0.0, 5.0, &[(5.9, 1.0)], 0.1, |_, _| {}).unwrap();
        assert!((d - 4.8).abs() < 1e-12);
    }

    #[test]
    fn scan_noise_and_no_return() {
        let big = World::from_grid("open", 200, 200, 0.1, 0.0, 0.0, vec![false; 40_000]);
        let cfg = LidarConfig::default();
        let mut out = vec![0f32; cfg.beams];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // Facing +x near the left border: beams pointing left-ish hit the outside.
        scan(
            &big,
            Pose2::new(10.0, 10.0, 0.0),
            &cfg,
            &[(11.0, 10.0)],
            0.105,
            &mut rng,
            &mut out,
            |_, _| {},
        );
        let mid = out[cfg.beams / 2];
        assert!((mid - 0.895).abs() < 0.06, "{mid}");
        assert!(out[0].is_infinite() && out[cfg.beams - 1].is_infinite());
        assert!(out
            .iter()
            .all(|&r| r.is_infinite() || (0.0..=5.0).contains(&r)));
    }
}
