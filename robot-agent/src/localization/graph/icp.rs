//! Point-to-line ICP of a loop closure's local points against the old key frames' raw
//! scan points (issue 13.3): the refinement after the correlative match.
//!
//! Why not the distance field the correlative search used: its walls are 5 cm hit cells,
//! and a wall surface cuts them at every offset, so the distance to the nearest hit-cell
//! centre carries a staircase of ±2.5 cm along any wall that is not grid-aligned. Gauss–
//! Newton on it settles wherever the stairs of the two maps interlock; over a 3 m lever
//! arm that is up to a degree of heading, systematically, whatever the point count (on the
//! bookstore, 11 of 25 accepted closures made the heading error worse, by up to 0.7°).
//! The lidar itself is good to 1 cm, so lines fitted through the old points' neighbours
//! give the wall surface to a few millimetres and the heading to a few hundredths of a
//! degree.
//!
//! Per iteration every local point, moved by the current pose, is associated with the
//! old points within [`IcpConfig::radius_m`] (at most [`IcpConfig::neighbours`] nearest);
//! a line is fitted through them (principal axis), kept when they are line-like
//! ([`IcpConfig::max_flatness`]: not a corner or a cluster), and the residual is the
//! point's signed distance to that line. Gauss–Newton on the residuals with a Huber weight,
//! points farther than a trim distance left out (wide for the first iterations, then
//! [`IcpConfig::trim_m`]); re-associated every iteration until the step is below
//! [`IcpConfig::converged_step`].

use rustc_hash::FxHashMap as HashMap;

use ipc_types::frames::{normalize_angle, Pose2};
use nalgebra::{Matrix3, Vector3};

/// Parameters of the point-to-line refinement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpConfig {
    /// Each old point's line is fitted through the old points within this distance (0.15 m)
    /// …
    pub radius_m: f64,
    /// … at most this many nearest of them (24) …
    pub neighbours: usize,
    /// … and at least this many (5).
    pub min_neighbours: usize,
    /// A fit is a line when its smaller spread is at most this share of the larger (0.3,
    /// as standard deviations; a corner or a cluster is not a line).
    pub max_flatness: f64,
    /// A local point is associated with the nearest old point with a line within this
    /// distance (0.12 m).
    pub associate_m: f64,
    /// Points farther than this from their line are left out during the first
    /// [`IcpConfig::wide_iterations`] iterations (0.08 m: the coarse match's cell and yaw
    /// step) …
    pub wide_trim_m: f64,
    pub wide_iterations: usize,
    /// … and farther than this afterwards (0.04 m).
    pub trim_m: f64,
    /// Residuals above this are down-weighted (Huber, 0.015 m).
    pub huber_m: f64,
    /// Iterations at most (20).
    pub max_iterations: usize,
    /// Stop when the step is below this (m + rad, 1e-5).
    pub converged_step: f64,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self {
            radius_m: 0.15,
            neighbours: 24,
            min_neighbours: 5,
            max_flatness: 0.3,
            associate_m: 0.12,
            wide_trim_m: 0.08,
            wide_iterations: 3,
            trim_m: 0.04,
            huber_m: 0.015,
            max_iterations: 20,
            converged_step: 1e-5,
        }
    }
}

/// The old points, bucketed for neighbour queries, each with the line fitted through its
/// neighbourhood (when it has one).
#[derive(Debug, Clone)]
pub struct PointIndex {
    bucket_m: f64,
    buckets: HashMap<(i64, i64), Vec<u32>>,
    points: Vec<(f64, f64)>,
    /// Per point: (a point on its line, the line's unit normal).
    lines: Vec<Option<Line>>,
}

type Line = ((f64, f64), (f64, f64));

impl PointIndex {
    /// An index of `points` with their lines (`cfg`'s radius, neighbours, flatness).
    /// Non-finite points are left out.
    pub fn new(points: Vec<(f64, f64)>, cfg: &IcpConfig) -> Self {
        let bucket_m = cfg.radius_m.max(cfg.associate_m);
        let bucket_m = if bucket_m.is_finite() && bucket_m > 0.0 {
            bucket_m
        } else {
            0.15
        };
        let points: Vec<(f64, f64)> = points
            .into_iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        let mut buckets: HashMap<(i64, i64), Vec<u32>> = HashMap::default();
        for (i, &(x, y)) in points.iter().enumerate() {
            buckets
                .entry(Self::key(bucket_m, x, y))
                .or_default()
                .push(i as u32);
        }
        let mut idx = Self {
            bucket_m,
            buckets,
            points,
            lines: Vec::new(),
        };
        let mut near = Vec::with_capacity(64);
        idx.lines = (0..idx.points.len())
            .map(|i| {
                let (x, y) = idx.points[i];
                idx.within(x, y, cfg.radius_m, &mut near);
                if near.len() > cfg.neighbours {
                    near.select_nth_unstable_by(cfg.neighbours, |a, b| a.0.total_cmp(&b.0));
                    near.truncate(cfg.neighbours);
                }
                fit_line_of(&idx.points, &near, cfg)
            })
            .collect();
        idx
    }

    fn key(bucket_m: f64, x: f64, y: f64) -> (i64, i64) {
        ((x / bucket_m).floor() as i64, (y / bucket_m).floor() as i64)
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The points within `r` (≤ the bucket size) of `(x, y)`, written to `out` as
    /// (squared distance, index).
    fn within(&self, x: f64, y: f64, r: f64, out: &mut Vec<(f64, usize)>) {
        out.clear();
        let (bx, by) = Self::key(self.bucket_m, x, y);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let Some(b) = self.buckets.get(&(bx + dx, by + dy)) else {
                    continue;
                };
                for &i in b {
                    let p = self.points[i as usize];
                    let d2 = (p.0 - x).powi(2) + (p.1 - y).powi(2);
                    if d2 <= r * r {
                        out.push((d2, i as usize));
                    }
                }
            }
        }
    }

    /// The line of the nearest point within `r` of `(x, y)` that has one.
    fn nearest_line(
        &self,
        x: f64,
        y: f64,
        r: f64,
        scratch: &mut Vec<(f64, usize)>,
    ) -> Option<Line> {
        self.within(x, y, r, scratch);
        scratch
            .iter()
            .filter_map(|&(d2, i)| Some((d2, self.lines[i]?)))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, l)| l)
    }
}

/// `points` thinned evenly to at most `max` (all of them when `max` is 0).
pub fn thin_evenly(points: Vec<(f64, f64)>, max: usize) -> Vec<(f64, f64)> {
    let n = points.len();
    if n <= max || max == 0 {
        return points;
    }
    (0..max)
        .map(|k| points[((2 * k + 1) * n) / (2 * max)])
        .collect()
}

/// What the refinement found: the pose, the Hessian `Σ JᵀJ` of the inliers (unit
/// weights: the geometry's information per unit point variance), their RMS distance to
/// their lines and their number.
#[derive(Debug, Clone, Copy)]
pub struct IcpResult {
    pub pose: Pose2,
    pub hessian: Matrix3<f64>,
    pub rms_m: f64,
    pub inliers: usize,
}

/// A line through the points `near` (squared distance, index into `pts`): (their
/// centroid, the unit normal), `None` when they are too few or not line-like.
fn fit_line_of(pts: &[(f64, f64)], near: &[(f64, usize)], cfg: &IcpConfig) -> Option<Line> {
    let pts: Vec<(f64, f64)> = near.iter().map(|&(_, i)| pts[i]).collect();
    if pts.len() < cfg.min_neighbours.max(2) {
        return None;
    }
    let n = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (cx, cy) = (sx / n, sy / n);
    let (mut a, mut b, mut d) = (0.0, 0.0, 0.0);
    for (x, y) in &pts {
        let (u, v) = (x - cx, y - cy);
        a += u * u;
        b += u * v;
        d += v * v;
    }
    let (a, b, d) = (a / n, b / n, d / n);
    let mid = 0.5 * (a + d);
    let half = (0.25 * (a - d).powi(2) + b * b).sqrt();
    let (lmax, lmin) = (mid + half, (mid - half).max(0.0));
    if lmax.is_nan() || lmax <= 1e-12 || lmin.sqrt() > cfg.max_flatness * lmax.sqrt() {
        return None;
    }
    // The normal is the eigenvector of the smaller eigenvalue.
    let (nx, ny) = if b.abs() > 1e-15 {
        (lmin - d, b)
    } else if a < d {
        (1.0, 0.0)
    } else {
        (0.0, 1.0)
    };
    let len = nx.hypot(ny);
    (len > 0.0).then(|| ((cx, cy), (nx / len, ny / len)))
}

/// Point-to-line ICP of `local` (points in the new key frame's frame) against `old` from
/// `start` (the new key frame's pose in the old points' frame). `None` when fewer than
/// `min_inliers` points find a line, or the solve breaks down.
pub fn refine(
    old: &PointIndex,
    local: &[(f64, f64)],
    start: Pose2,
    min_inliers: usize,
    cfg: &IcpConfig,
) -> Option<IcpResult> {
    let mut pose = start;
    let mut near = Vec::with_capacity(64);
    let mut out = None;
    for it in 0..cfg.max_iterations.max(1) {
        let trim = if it < cfg.wide_iterations {
            cfg.wide_trim_m
        } else {
            cfg.trim_m
        };
        let (s, c) = pose.yaw_rad.sin_cos();
        let mut h = Matrix3::zeros();
        let mut hw = Matrix3::zeros();
        let mut bw = Vector3::zeros();
        let (mut sum2, mut n) = (0.0, 0usize);
        for &(px, py) in local {
            let (wx, wy) = (c * px - s * py + pose.x_m, s * px + c * py + pose.y_m);
            let Some(((lx, ly), (nx, ny))) = old.nearest_line(wx, wy, cfg.associate_m, &mut near)
            else {
                continue;
            };
            let r = nx * (wx - lx) + ny * (wy - ly);
            if !r.is_finite() || r.abs() > trim {
                continue;
            }
            let j = Vector3::new(nx, ny, nx * (-s * px - c * py) + ny * (c * px - s * py));
            let w = if r.abs() <= cfg.huber_m {
                1.0
            } else {
                cfg.huber_m / r.abs()
            };
            h += j * j.transpose();
            hw += w * j * j.transpose();
            bw -= w * j * r;
            sum2 += r * r;
            n += 1;
        }
        if n < min_inliers.max(3) {
            return None;
        }
        out = Some(IcpResult {
            pose,
            hessian: h,
            rms_m: (sum2 / n as f64).sqrt(),
            inliers: n,
        });
        let damped = hw + Matrix3::identity() * 1e-9 * (hw.trace() / 3.0).max(1e-12);
        let step = damped.try_inverse().map(|m| m * bw)?;
        if !(step[0].is_finite() && step[1].is_finite() && step[2].is_finite()) {
            return None;
        }
        pose = Pose2::new(
            pose.x_m + step[0],
            pose.y_m + step[1],
            normalize_angle(pose.yaw_rad + step[2]),
        );
        if step.norm() < cfg.converged_step && it >= cfg.wide_iterations {
            break;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Points along the walls of a room whose walls are not grid-aligned (a rotated
    /// rectangle with a pillar), seen from `eye`, with 1 cm noise, in `eye`'s frame.
    fn room(eye: Pose2, rng: &mut ChaCha8Rng) -> Vec<(f64, f64)> {
        let corners: [(f64, f64); 4] = [(0.0, 0.0), (4.3, 0.6), (3.7, 4.9), (-0.6, 4.2)];
        let mut world = Vec::new();
        for k in 0..4 {
            let (a, b) = (corners[k], corners[(k + 1) % 4]);
            let len = (b.0 - a.0).hypot(b.1 - a.1);
            let steps = (len / 0.015) as usize;
            for i in 0..steps {
                let f = i as f64 / steps as f64;
                world.push((a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1)));
            }
        }
        for i in 0..60 {
            let f = i as f64 / 60.0;
            world.push((1.8 + 0.5 * f, 2.0 + 0.2 * f));
            world.push((1.8 + 0.2 * f, 2.0 - 0.5 * f + 0.5));
        }
        let inv = eye.inverse();
        world
            .into_iter()
            .map(|(x, y)| {
                let (u, v) = inv.transform_point(x, y);
                (
                    u + rng.gen_range(-0.017..0.017),
                    v + rng.gen_range(-0.017..0.017),
                )
            })
            .collect()
    }

    #[test]
    fn a_small_offset_between_two_views_is_recovered_to_millimetres_and_hundredths_of_a_degree() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let old_eye = Pose2::new(1.5, 1.5, 0.3);
        let new_eye = Pose2::new(2.0, 2.2, 0.9);
        let old = PointIndex::new(room(old_eye, &mut rng), &IcpConfig::default());
        let local = room(new_eye, &mut rng);
        let truth = old_eye.inverse().compose(&new_eye);
        // Start 3 cm and 0.8° off, as a coarse correlative match leaves it.
        let start = Pose2::new(truth.x_m + 0.03, truth.y_m - 0.02, truth.yaw_rad + 0.014);
        let r = refine(&old, &local, start, 50, &IcpConfig::default()).expect("converges");
        let dxy = r.pose.distance_to(&truth);
        let dyaw = normalize_angle(r.pose.yaw_rad - truth.yaw_rad).to_degrees();
        assert!(dxy < 0.004, "position error {dxy:.4} m");
        assert!(dyaw.abs() < 0.05, "heading error {dyaw:.3}°");
        assert!(r.rms_m < 0.015, "rms {:.4}", r.rms_m);
        assert!(r.inliers > local.len() / 2);
    }

    #[test]
    fn a_single_wall_leaves_the_pose_free_along_it() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let wall = |rng: &mut ChaCha8Rng| -> Vec<(f64, f64)> {
            (0..300)
                .map(|i| (i as f64 * 0.01 - 1.5, 1.0 + rng.gen_range(-0.01..0.01)))
                .collect()
        };
        let old = PointIndex::new(wall(&mut rng), &IcpConfig::default());
        let r = refine(
            &old,
            &wall(&mut rng),
            Pose2::new(0.0, 0.02, 0.0),
            50,
            &IcpConfig::default(),
        )
        .expect("converges");
        // Across the wall it is pinned; along it the information is (almost) zero.
        assert!(r.pose.y_m.abs() < 0.003, "across {:.4}", r.pose.y_m);
        assert!(r.hessian[(1, 1)] > 100.0 * r.hessian[(0, 0)].max(1e-9));
    }

    #[test]
    fn no_old_points_near_the_local_ones_is_no_result() {
        let old = PointIndex::new(vec![(10.0, 10.0), (10.1, 10.0)], &IcpConfig::default());
        let local: Vec<(f64, f64)> = (0..100).map(|i| (i as f64 * 0.01, 0.0)).collect();
        assert!(refine(&old, &local, Pose2::IDENTITY, 10, &IcpConfig::default()).is_none());
        let bad = PointIndex::new(vec![(f64::NAN, 0.0)], &IcpConfig::default());
        assert!(bad.is_empty());
    }
}
