//! Control barrier function (barrier certificate) filter on the `(v, ω)` command
//! (DESIGN §6.7, paper §IV: "standard barrier certificates").
//!
//! **Model.** Unicycle `ẋ = v cos θ`, `ẏ = v sin θ`, `θ̇ = ω`. The point `p` offset
//! `l = lookahead_m` ahead of the axle has the fully actuated velocity
//! `ṗ = u = R(θ)·diag(1, l)·(v, ω) = v e_θ + l ω e_⊥`. The filter works in the rotated
//! coordinates `z = (v, l ω)` (so `u = R(θ) z` and `|u − u_ref| = |z − z_ref|`): the speed
//! limits are then the axis-aligned box `v_min ≤ z₁ ≤ v_max`, `|z₂| ≤ l ω_max`.
//!
//! **Barriers.** For an obstacle centre `c` of radius `r`, `h = |p − c|² − D²` with
//! `D = safety_distance_m + r` (the offset point keeps `D`; the body centre, `l` behind it,
//! then keeps at least `√(D² − l²)` from obstacles beside it and stops `D + l` before one
//! straight ahead; only an obstacle closing in from behind could get to `D − l`). The
//! condition is `ḣ + γ h ≥ 0`, `ḣ = 2(p − c)·(u − ċ)`:
//! * neighbours with `shared_responsibility` (every robot runs this filter): each robot
//!   takes half of the pair's decay budget and ignores the other's velocity,
//!   `2(p − c)·u ≥ −(γ/2) h` (Wang, Ames & Egerstedt 2017: the two halves add up to
//!   `ḣ ≥ −γ h`; a neighbour that does not move is still handled, with margin);
//! * neighbours without it: full responsibility for the given velocity,
//!   `2(p − c)·(u − ċ) ≥ −γ h`;
//! * scan points (static, `r = 0`): `2(p − c)·u ≥ −γ h`. Only points within
//!   `obstacle_range_m` of `p` count, and only the nearest one in each of `max_obstacles`
//!   equal angular sectors around `p` (so one close wall cannot use up the budget and hide
//!   the other side of a corridor).
//!
//! With the squared-distance barrier the sampled system stays safe for static obstacles
//! as long as `γ·Δt ≤ 1` (`h_{k+1} ≥ (1 − γΔt) h_k` for a constant velocity over Δt).
//!
//! **QP.** `min |z − z_ref|²` subject to the barrier half-planes and the box, solved exactly:
//! the optimum of a 2-variable QP is `z_ref`, the projection onto one violated constraint or
//! the intersection of two constraint lines, so every candidate is enumerated and the
//! feasible one closest to `z_ref` wins (`O(m³)` for `m` constraints, m ≲ 30). If the barriers
//! and the box have no common point (a neighbour approaching faster than the robot can
//! escape, or the robot already inside a margin and unable to back off), all barrier
//! half-planes are relaxed by the smallest common distance `δ` that makes them feasible
//! (bisection; `z = 0` is always in the box, so `δ` is bounded): the least-bad command,
//! typically slowing down or stopping while turning away.
//!
//! Non-finite inputs never produce NaN: a non-finite pose returns a stop, a non-finite
//! reference component counts as 0, non-finite obstacles or points are ignored.

use ipc_types::frames::Pose2;
use ipc_types::scan::{BeamKind, Scan};

/// Every this many beams of a scan become barrier points ([`scan_obstacles`]): 1500 beams
/// over 180° are 0.6° apart, so every fifth is 3° — about 5 cm at 1 m, finer than the body.
pub const SCAN_BEAM_STRIDE: usize = 5;

/// The returns of every [`SCAN_BEAM_STRIDE`]-th beam within `cfg.obstacle_range_m`, as points
/// in the frame `pose` lives in.
pub fn scan_obstacles(pose: Pose2, scan: &Scan, cfg: &CbfConfig) -> Vec<(f64, f64)> {
    scan.beams()
        .step_by(SCAN_BEAM_STRIDE)
        .filter_map(|b| match b.classify(cfg.obstacle_range_m) {
            BeamKind::Hit(r) => {
                let a = b.heading_rad(pose.yaw_rad);
                Some((pose.x_m + r * a.cos(), pose.y_m + r * a.sin()))
            }
            BeamKind::NoReturn | BeamKind::Invalid => None,
        })
        .collect()
}

/// Filter parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CbfConfig {
    /// Barrier decay rate γ (1/s). Default 2: with the 0.2 s control tick γ·Δt = 0.4 ≤ 1
    /// keeps the sampled system safe, and the approach speed towards an obstacle is limited to
    /// about γ·(gap) — 0.2 m/s from 0.1 m out.
    pub gamma: f64,
    /// Distance kept between the controlled point and an obstacle's surface (m; a neighbour
    /// adds its radius). Default 0.13: the 0.105 m body radius + 0.025 m, so the centre keeps
    /// ≥ 0.12 m from a wall beside it and stops 0.18 m before one ahead — inside the
    /// planner's lethal radius (0.155 m), so the filter acts only when the follower cuts a
    /// corner or a neighbour approaches.
    pub safety_distance_m: f64,
    /// Offset `l` of the controlled point ahead of the axle (m). Default 0.05: small
    /// enough that the point stays close to the body, large enough that its lateral speed
    /// `l·ω_max` = 0.04 m/s lets the filter steer.
    pub lookahead_m: f64,
    /// Number of angular sectors (= most scan points used). Default 16 (22.5° each).
    pub max_obstacles: usize,
    /// Scan points farther than this from the controlled point are ignored (m). Default
    /// 1.0: with γ = 2 and 0.2 m/s a barrier cannot bind beyond `D + 0.1` m.
    pub obstacle_range_m: f64,
    /// Speed limit (m/s). Default 0.2 (paper §VI).
    pub v_max: f64,
    /// Turn-rate limit (rad/s). Default 0.8 (paper §VI).
    pub omega_max: f64,
    /// Neighbours run the same filter: each robot takes half of each pair's constraint and
    /// ignores the neighbour's velocity. Default true (every SEAL agent runs it).
    pub shared_responsibility: bool,
    /// Allow `v < 0`. Default false: the 180° lidar does not see behind the robot, so
    /// backing away from one obstacle could hit an unseen one.
    pub allow_reverse: bool,
}

impl Default for CbfConfig {
    fn default() -> Self {
        Self {
            gamma: 2.0,
            safety_distance_m: 0.13,
            lookahead_m: 0.05,
            max_obstacles: 16,
            obstacle_range_m: 1.0,
            v_max: 0.2,
            omega_max: 0.8,
            shared_responsibility: true,
            allow_reverse: false,
        }
    }
}

/// A moving disc (a neighbour robot), in the same frame as the pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// Centre (m).
    pub x: f64,
    pub y: f64,
    /// Velocity of the centre (m/s); used only without shared responsibility.
    pub vx: f64,
    pub vy: f64,
    /// Body radius (m).
    pub radius_m: f64,
}

/// A half-plane `a·z ≥ b` with unit `a`.
#[derive(Debug, Clone, Copy)]
struct Half {
    a: (f64, f64),
    b: f64,
}

impl Half {
    fn slack(&self, z: (f64, f64)) -> f64 {
        self.a.0 * z.0 + self.a.1 * z.1 - self.b
    }
}

/// Feasibility tolerance of the QP (the constraints are normalised; z is in m/s).
const EPS: f64 = 1e-9;

fn feasible(z: (f64, f64), cons: &[Half], box_: &[Half], relax: f64) -> bool {
    cons.iter().all(|c| c.slack(z) >= -relax - EPS) && box_.iter().all(|c| c.slack(z) >= -EPS)
}

/// Exact 2-variable QP `min |z − z_ref|²` s.t. `cons` (relaxed by `relax`) and `box_`.
fn qp(z_ref: (f64, f64), cons: &[Half], box_: &[Half], relax: f64) -> Option<(f64, f64)> {
    if feasible(z_ref, cons, box_, relax) {
        return Some(z_ref);
    }
    let all: Vec<Half> = cons
        .iter()
        .map(|c| Half {
            a: c.a,
            b: c.b - relax,
        })
        .chain(box_.iter().copied())
        .collect();
    let mut best: Option<((f64, f64), f64)> = None;
    let mut consider = |z: (f64, f64)| {
        if !(z.0.is_finite() && z.1.is_finite() && feasible(z, cons, box_, relax)) {
            return;
        }
        let d = (z.0 - z_ref.0).powi(2) + (z.1 - z_ref.1).powi(2);
        if best.is_none_or(|(_, bd)| d < bd) {
            best = Some((z, d));
        }
    };
    for c in &all {
        let s = c.slack(z_ref);
        if s < 0.0 {
            consider((z_ref.0 - s * c.a.0, z_ref.1 - s * c.a.1));
        }
    }
    for (i, ci) in all.iter().enumerate() {
        for cj in &all[i + 1..] {
            let det = ci.a.0 * cj.a.1 - ci.a.1 * cj.a.0;
            if det.abs() < 1e-12 {
                continue;
            }
            let z = (
                (ci.b * cj.a.1 - ci.a.1 * cj.b) / det,
                (ci.a.0 * cj.b - ci.b * cj.a.0) / det,
            );
            consider(z);
        }
    }
    best.map(|(z, _)| z)
}

/// Filters a velocity command: returns `(v, ω, modified)`, the command closest to
/// `(v_ref, omega_ref)` (in the controlled point's velocity) that keeps the barriers of
/// `neighbours` and `scan_points` (both in the frame of `pose`, e.g. odom) and the limits.
/// `modified` is false exactly when the reference is returned unchanged (bit-exact): it was
/// within the limits and violated no barrier condition.
pub fn filter(
    pose: Pose2,
    v_ref: f64,
    omega_ref: f64,
    neighbours: &[Obstacle],
    scan_points: &[(f64, f64)],
    cfg: &CbfConfig,
) -> (f64, f64, bool) {
    let dflt = CbfConfig::default();
    let pos = |x: f64, d: f64| if x.is_finite() && x >= 0.0 { x } else { d };
    let v_max = pos(cfg.v_max, 0.0);
    let omega_max = pos(cfg.omega_max, 0.0);
    let v_min = if cfg.allow_reverse { -v_max } else { 0.0 };
    if !pose.is_finite() {
        return (0.0, 0.0, true);
    }
    let gamma = if cfg.gamma.is_finite() && cfg.gamma > 0.0 {
        cfg.gamma
    } else {
        dflt.gamma
    };
    let l = pos(cfg.lookahead_m, dflt.lookahead_m).clamp(1e-3, 1.0);
    let safety = pos(cfg.safety_distance_m, dflt.safety_distance_m);
    let range = pos(cfg.obstacle_range_m, dflt.obstacle_range_m);
    let (s, c) = pose.yaw_rad.sin_cos();
    let e_t = (c, s);
    let e_n = (-s, c);
    let p = (pose.x_m + l * c, pose.y_m + l * s);

    // World-frame barrier row `aw·u ≥ b` → unit half-plane in z.
    let mut cons: Vec<Half> = Vec::new();
    let mut push = |aw: (f64, f64), b: f64| {
        let a = (aw.0 * e_t.0 + aw.1 * e_t.1, aw.0 * e_n.0 + aw.1 * e_n.1);
        let n = a.0.hypot(a.1);
        // A zero normal (point exactly on the obstacle) cannot be acted on: dropped.
        if n > 1e-12 && n.is_finite() && b.is_finite() {
            cons.push(Half {
                a: (a.0 / n, a.1 / n),
                b: b / n,
            });
        }
    };
    for o in neighbours {
        if !(o.x.is_finite() && o.y.is_finite()) {
            continue;
        }
        let r = pos(o.radius_m, 0.0);
        let d = (p.0 - o.x, p.1 - o.y);
        let dd = safety + r;
        let h = d.0 * d.0 + d.1 * d.1 - dd * dd;
        let a = (2.0 * d.0, 2.0 * d.1);
        if cfg.shared_responsibility {
            push(a, -0.5 * gamma * h);
        } else {
            let vx = if o.vx.is_finite() { o.vx } else { 0.0 };
            let vy = if o.vy.is_finite() { o.vy } else { 0.0 };
            push(a, -gamma * h + a.0 * vx + a.1 * vy);
        }
    }
    let sectors = cfg.max_obstacles.min(1024);
    if sectors > 0 {
        let mut nearest: Vec<Option<(f64, (f64, f64))>> = vec![None; sectors];
        for &(x, y) in scan_points {
            if !(x.is_finite() && y.is_finite()) {
                continue;
            }
            let d = (x - p.0).hypot(y - p.1);
            if d.is_nan() || d > range {
                continue;
            }
            let ang = (y - p.1).atan2(x - p.0) + std::f64::consts::PI;
            let k = ((ang / std::f64::consts::TAU * sectors as f64) as usize).min(sectors - 1);
            if nearest[k].is_none_or(|(bd, _)| d < bd) {
                nearest[k] = Some((d, (x, y)));
            }
        }
        let dd = safety;
        for (_, (x, y)) in nearest.into_iter().flatten() {
            let d = (p.0 - x, p.1 - y);
            let h = d.0 * d.0 + d.1 * d.1 - dd * dd;
            push((2.0 * d.0, 2.0 * d.1), -gamma * h);
        }
    }

    let box_ = [
        Half {
            a: (-1.0, 0.0),
            b: -v_max,
        },
        Half {
            a: (1.0, 0.0),
            b: v_min,
        },
        Half {
            a: (0.0, -1.0),
            b: -l * omega_max,
        },
        Half {
            a: (0.0, 1.0),
            b: -l * omega_max,
        },
    ];
    let vr = if v_ref.is_finite() { v_ref } else { 0.0 };
    let wr = if omega_ref.is_finite() {
        omega_ref
    } else {
        0.0
    };
    let z_ref = (vr, l * wr);
    let in_limits = vr >= v_min && vr <= v_max && wr.abs() <= omega_max;
    if in_limits && cons.iter().all(|h| h.slack(z_ref) >= 0.0) {
        let same = vr == v_ref && wr == omega_ref;
        return (vr, wr, !same);
    }
    let z = qp(z_ref, &cons, &box_, 0.0).unwrap_or_else(|| {
        // Infeasible: smallest common relaxation δ (z = 0 is feasible at `hi`).
        let mut hi = cons.iter().map(|h| h.b.max(0.0)).fold(0.0, f64::max) + EPS;
        let mut lo = 0.0;
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if qp(z_ref, &cons, &box_, mid).is_some() {
                hi = mid;
            } else {
                lo = mid;
            }
            if hi - lo < 1e-9 {
                break;
            }
        }
        qp(z_ref, &cons, &box_, hi).unwrap_or((0.0, 0.0))
    });
    let fin = |x: f64| if x.is_finite() { x } else { 0.0 };
    let v = fin(z.0).clamp(v_min, v_max);
    let w = fin(z.1 / l).clamp(-omega_max, omega_max);
    (v, w, !(v == v_ref && w == omega_ref))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::frames::normalize_angle;
    use proptest::prelude::*;

    const RADIUS: f64 = 0.105;

    fn step(p: Pose2, v: f64, w: f64, dt: f64) -> Pose2 {
        Pose2::new(
            p.x_m + v * p.yaw_rad.cos() * dt,
            p.y_m + v * p.yaw_rad.sin() * dt,
            p.yaw_rad + w * dt,
        )
    }

    /// A go-to-goal reference (turn towards the goal, drive when roughly facing it).
    fn go_to(p: Pose2, goal: (f64, f64)) -> (f64, f64) {
        let (dx, dy) = (goal.0 - p.x_m, goal.1 - p.y_m);
        if dx.hypot(dy) < 0.05 {
            return (0.0, 0.0);
        }
        let e = normalize_angle(dy.atan2(dx) - p.yaw_rad);
        (0.2 * e.cos().max(0.0), (2.0 * e).clamp(-0.8, 0.8))
    }

    #[test]
    fn safe_command_is_unchanged() {
        let cfg = CbfConfig::default();
        let pose = Pose2::new(1.0, 2.0, 0.3);
        let (v, w, m) = filter(pose, 0.15, 0.3, &[], &[], &cfg);
        assert_eq!(
            (v.to_bits(), w.to_bits(), m),
            (0.15f64.to_bits(), 0.3f64.to_bits(), false)
        );
        let far = [Obstacle {
            x: 6.0,
            y: 2.0,
            vx: -0.2,
            vy: 0.0,
            radius_m: RADIUS,
        }];
        let pts: Vec<(f64, f64)> = (0..50).map(|k| (4.0, -1.0 + 0.1 * k as f64)).collect();
        for shared in [true, false] {
            let cfg = CbfConfig {
                shared_responsibility: shared,
                ..cfg
            };
            let v_ref = 0.1 + 1e-17;
            let (v, w, m) = filter(pose, v_ref, -0.123456789, &far, &pts, &cfg);
            assert_eq!(v.to_bits(), v_ref.to_bits());
            assert_eq!(w.to_bits(), (-0.123456789f64).to_bits());
            assert!(!m);
        }
    }

    #[test]
    fn output_within_limits() {
        let cfg = CbfConfig::default();
        let pose = Pose2::new(0.0, 0.0, 1.0);
        assert_eq!(filter(pose, 1.0, -5.0, &[], &[], &cfg), (0.2, -0.8, true));
        assert_eq!(filter(pose, -0.1, 0.0, &[], &[], &cfg), (0.0, 0.0, true));
        let rev = CbfConfig {
            allow_reverse: true,
            ..cfg
        };
        assert_eq!(filter(pose, -0.1, 0.0, &[], &[], &rev), (-0.1, 0.0, false));
        assert_eq!(filter(pose, -1.0, 2.0, &[], &[], &rev), (-0.2, 0.8, true));
        // Non-finite inputs.
        assert_eq!(
            filter(pose, f64::NAN, 0.1, &[], &[], &cfg),
            (0.0, 0.1, true)
        );
        let bad = Pose2 {
            x_m: f64::NAN,
            y_m: 0.0,
            yaw_rad: 0.0,
        };
        assert_eq!(filter(bad, 0.1, 0.1, &[], &[], &cfg), (0.0, 0.0, true));
    }

    fn head_on(shared: bool, lateral: f64) -> (f64, [Pose2; 2]) {
        let cfg = CbfConfig {
            shared_responsibility: shared,
            ..CbfConfig::default()
        };
        let mut p = [
            Pose2::new(-1.5, lateral, 0.0),
            Pose2::new(1.5, -lateral, std::f64::consts::PI),
        ];
        let goals = [(1.5, lateral), (-1.5, -lateral)];
        let mut cmd = [(0.0, 0.0); 2];
        let dt = 0.02;
        let mut min_d = f64::INFINITY;
        for _ in 0..(20.0 / dt) as usize {
            let mut next = cmd;
            for i in 0..2 {
                let j = 1 - i;
                let (vr, wr) = go_to(p[i], goals[i]);
                let other = Obstacle {
                    x: p[j].x_m,
                    y: p[j].y_m,
                    vx: cmd[j].0 * p[j].yaw_rad.cos(),
                    vy: cmd[j].0 * p[j].yaw_rad.sin(),
                    radius_m: RADIUS,
                };
                let (v, w, _) = filter(p[i], vr, wr, &[other], &[], &cfg);
                assert!(v.is_finite() && w.is_finite());
                assert!(v.abs() <= cfg.v_max && w.abs() <= cfg.omega_max);
                next[i] = (v, w);
            }
            cmd = next;
            for i in 0..2 {
                p[i] = step(p[i], cmd[i].0, cmd[i].1, dt);
                assert!(p[i].is_finite());
            }
            min_d = min_d.min(p[0].distance_to(&p[1]));
        }
        (min_d, p)
    }

    #[test]
    fn head_on_robots_keep_distance() {
        let cfg = CbfConfig::default();
        let d_safe = cfg.safety_distance_m + RADIUS;
        // The offset point keeps D from the other's centre; passing side by side the centres
        // can be √(D² − l²) apart (5 mm less); 1 mm for the Euler steps.
        let bound = (d_safe * d_safe - cfg.lookahead_m * cfg.lookahead_m).sqrt() - 0.001;
        for shared in [true, false] {
            for lateral in [0.0, 0.03] {
                let (min_d, end) = head_on(shared, lateral);
                eprintln!(
                    "shared {shared} lateral {lateral}: min centre distance {min_d:.4} \
                     (D {d_safe:.3}, bound {bound:.4}), end {end:?}"
                );
                assert!(min_d >= bound, "shared {shared} lateral {lateral}: {min_d}");
                if lateral != 0.0 {
                    // Slightly offset, they pass each other and arrive.
                    assert!(end[0].x_m > 1.3 && end[1].x_m < -1.3, "{end:?}");
                }
            }
        }
    }

    #[test]
    fn stops_before_wall() {
        let cfg = CbfConfig::default();
        let wall: Vec<(f64, f64)> = (0..=100).map(|k| (1.0, -1.0 + 0.02 * k as f64)).collect();
        let mut p = Pose2::new(0.0, 0.0, 0.0);
        let dt = 0.02;
        let mut last = (1.0, 1.0);
        for _ in 0..(20.0 / dt) as usize {
            let (v, w, _) = filter(p, 0.2, 0.0, &[], &wall, &cfg);
            p = step(p, v, w, dt);
            assert!(1.0 - p.x_m >= cfg.safety_distance_m - 0.003, "{p:?}");
            last = (v, w);
        }
        assert!(last.0.abs() < 1e-3, "still moving: {last:?} at {p:?}");
        assert!(
            1.0 - p.x_m < cfg.safety_distance_m + cfg.lookahead_m + 0.02,
            "{p:?}"
        );
        // Sideways drive along the wall at a safe distance is not touched.
        let along = Pose2::new(0.6, -0.5, std::f64::consts::FRAC_PI_2);
        let (v, w, m) = filter(along, 0.2, 0.0, &[], &wall, &cfg);
        assert_eq!((v, w, m), (0.2, 0.0, false));
    }

    #[test]
    fn approaching_wall_at_an_angle_turns_or_stops() {
        let cfg = CbfConfig::default();
        let wall: Vec<(f64, f64)> = (0..=200).map(|k| (1.0, -2.0 + 0.02 * k as f64)).collect();
        let mut p = Pose2::new(0.0, 0.0, 0.5);
        let dt = 0.02;
        for _ in 0..(20.0 / dt) as usize {
            let (v, w, _) = filter(p, 0.2, 0.0, &[], &wall, &cfg);
            p = step(p, v, w, dt);
            assert!(1.0 - p.x_m >= cfg.safety_distance_m - 0.003, "{p:?}");
        }
    }

    #[test]
    fn infeasible_is_least_bad_and_finite() {
        // Inside the margin of obstacles all around: no command satisfies every barrier.
        let cfg = CbfConfig::default();
        let ring: Vec<(f64, f64)> = (0..24)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 24.0;
                (0.12 * a.cos(), 0.12 * a.sin())
            })
            .collect();
        let (v, w, m) = filter(Pose2::new(0.0, 0.0, 0.0), 0.2, 0.5, &[], &ring, &cfg);
        assert!(m && v.is_finite() && w.is_finite());
        assert!(v.abs() < 0.05, "{v}");
        // A neighbour rushing in (no shared responsibility) while the robot sits at a wall.
        let nb = [Obstacle {
            x: 0.4,
            y: 0.0,
            vx: -1.0,
            vy: 0.0,
            radius_m: RADIUS,
        }];
        let wall: Vec<(f64, f64)> = (0..=40).map(|k| (-0.2, -0.4 + 0.02 * k as f64)).collect();
        let solo = CbfConfig {
            shared_responsibility: false,
            ..cfg
        };
        let (v, w, _) = filter(Pose2::new(0.0, 0.0, 0.0), 0.2, 0.0, &nb, &wall, &solo);
        assert!(v.is_finite() && w.is_finite());
        assert!((0.0..=solo.v_max).contains(&v) && w.abs() <= solo.omega_max);
    }

    fn finite_or_special() -> impl Strategy<Value = f64> {
        prop_oneof![
            8 => -3.0f64..3.0,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(0.0),
        ]
    }

    proptest! {
        #[test]
        fn prop_output_finite_within_limits(
            x in -10.0f64..10.0,
            y in -10.0f64..10.0,
            yaw in -10.0f64..10.0,
            v_ref in finite_or_special(),
            w_ref in finite_or_special(),
            nbs in proptest::collection::vec(
                (-1.0f64..1.0, -1.0f64..1.0, finite_or_special(), finite_or_special(), 0.0f64..0.3),
                0..4,
            ),
            pts in proptest::collection::vec((-1.5f64..1.5, -1.5f64..1.5), 0..60),
            shared in any::<bool>(),
            reverse in any::<bool>(),
            gamma in 0.1f64..10.0,
            k in 0usize..40,
        ) {
            let cfg = CbfConfig {
                gamma,
                shared_responsibility: shared,
                allow_reverse: reverse,
                max_obstacles: k,
                ..CbfConfig::default()
            };
            let pose = Pose2::new(x, y, yaw);
            let neighbours: Vec<Obstacle> = nbs
                .iter()
                .map(|&(dx, dy, vx, vy, r)| Obstacle { x: x + dx, y: y + dy, vx, vy, radius_m: r })
                .collect();
            let scan: Vec<(f64, f64)> = pts.iter().map(|&(dx, dy)| (x + dx, y + dy)).collect();
            let (v, w, m) = filter(pose, v_ref, w_ref, &neighbours, &scan, &cfg);
            prop_assert!(v.is_finite() && w.is_finite());
            let v_min = if reverse { -cfg.v_max } else { 0.0 };
            prop_assert!(v >= v_min && v <= cfg.v_max, "v {}", v);
            prop_assert!(w.abs() <= cfg.omega_max, "w {}", w);
            if !m {
                prop_assert!(v == v_ref && w == w_ref);
            }
        }
    }
}
