//! Safety-stop recovery: a robot that has a goal, does not move, and whose forward motion
//! the lidar safety filter keeps stopping is wedged — typically facing a wall or an
//! obstacle the path leads into (a path planned from a start cell the planner moved, a
//! pose estimate that drifted against a thin wall, an obstacle the map does not hold yet).
//! Replanning alone gives the same path from the same spot, so the robot would stand there
//! until the time cap. The recovery, for every strategy:
//!
//! 1. **Back off** along the robot's own recent trail, straight backwards, at most
//!    `backoff_m`. The lidar sees only the 180° ahead, so every step is checked behind the
//!    body first ([`rear_clear`]): each point of the step must lie on the recorded trail
//!    (the body stood there, so it was free), no occupied cell of the robot's own map may
//!    lie within the body radius plus a margin, and no teammate may be near. When the check
//!    fails the back-off ends where it is.
//! 2. **Turn** in place towards the freest heading the current scan shows
//!    ([`freest_heading`]); a round body turning in place never touches anything.
//! 3. Then the brain replans. At the same spot again and again (`max_attempts`), it gives
//!    the goal up (blacklisted, logged as `wedged`).
//!
//! Everything here is pure: positions, the scan and the map come in as arguments.

use ipc_types::config::RobotConfig;
use ipc_types::frames::{normalize_angle, Pose2};
use ipc_types::scan::Scan;

/// Parameters of the safety-stop recovery (durations in 5 Hz control ticks).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnstickConfig {
    /// Wedged after the safety filter stopped forward motion on this many ticks while the
    /// body moved less than `min_motion_m`. Default 10 (2 s).
    pub blocked_ticks: u32,
    /// Motion that resets the count (m). Default 0.05.
    pub min_motion_m: f64,
    /// Longest back-off (m). Default 0.3.
    pub backoff_m: f64,
    /// Back-off speed (m/s). Default 0.08.
    pub backoff_v_mps: f64,
    /// Each back-off step checks this far behind the body (m). Default 0.08 (one 0.2 s tick
    /// at `backoff_v_mps` is 0.016 m).
    pub rear_check_m: f64,
    /// A rear point counts as on the trail within this distance of it (m). Default 0.04.
    pub trail_tolerance_m: f64,
    /// Occupied map cells must stay this far beyond the body radius (m). Default 0.02.
    pub rear_margin_m: f64,
    /// Teammates' estimated centres must stay this far beyond two radii (m). Default 0.3.
    pub neighbour_margin_m: f64,
    /// Trail points kept (one per `trail_spacing_m` of motion). Default 100.
    pub trail_points: usize,
    /// Spacing of trail points (m). Default 0.02.
    pub trail_spacing_m: f64,
    /// Trail segments longer than this are pose jumps, not motion (m). Default 0.1.
    pub trail_gap_m: f64,
    /// Longest back-off phase (ticks). Default 25 (5 s).
    pub backoff_ticks: u32,
    /// Longest turn phase (ticks). Default 15 (3 s).
    pub turn_ticks: u32,
    /// Heading error at which the turn ends (rad). Default 0.15.
    pub turn_tolerance_rad: f64,
    /// Recoveries within `spot_radius_m` of each other before the goal is given up.
    /// Default 2 (the third wedge at the same spot drops the goal).
    pub max_attempts: u32,
    /// Radius of "the same spot" (m). Default 0.3.
    pub spot_radius_m: f64,
}

impl Default for UnstickConfig {
    fn default() -> Self {
        Self {
            blocked_ticks: 10,
            min_motion_m: 0.05,
            backoff_m: 0.3,
            backoff_v_mps: 0.08,
            rear_check_m: 0.08,
            trail_tolerance_m: 0.04,
            rear_margin_m: 0.02,
            neighbour_margin_m: 0.3,
            trail_points: 100,
            trail_spacing_m: 0.02,
            trail_gap_m: 0.1,
            backoff_ticks: 25,
            turn_ticks: 15,
            turn_tolerance_rad: 0.15,
            max_attempts: 2,
            spot_radius_m: 0.3,
        }
    }
}

/// What the world around the robot looks like: behind it for [`rear_clear`], and which way
/// to prefer when turning.
pub struct Around<'a> {
    /// Recent positions of the body (odom frame), oldest first.
    pub trail: &'a [(f64, f64)],
    /// Whether the robot's own map holds an occupied cell within `r` m of a point.
    pub occupied_near: &'a dyn Fn((f64, f64), f64) -> bool,
    /// Teammates' estimated positions (odom frame).
    pub others: &'a [(f64, f64)],
    /// Heading offset (rad, robot frame) to prefer when turning.
    pub prefer_rad: f64,
}

/// Distance from `p` to the segment `a`–`b`.
fn segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 1e-12 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy)
}

/// Distance from `p` to the trail (its segments shorter than `gap_m`; ∞ without any).
pub fn trail_distance(p: (f64, f64), trail: &[(f64, f64)], gap_m: f64) -> f64 {
    let mut best = trail
        .iter()
        .map(|q| (q.0 - p.0).hypot(q.1 - p.1))
        .fold(f64::INFINITY, f64::min);
    for w in trail.windows(2) {
        if (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1) <= gap_m {
            best = best.min(segment_distance(p, w[0], w[1]));
        }
    }
    best
}

/// Whether backing straight off by `dist_m` from `pose` is known safe: every point of the
/// sweep (every 0.01 m) lies on the trail, is clear of occupied map cells by the radius plus
/// `rear_margin_m`, and of teammates by two radii plus `neighbour_margin_m`.
pub fn rear_clear(
    pose: Pose2,
    dist_m: f64,
    around: &Around<'_>,
    cfg: &UnstickConfig,
    robot: &RobotConfig,
) -> bool {
    if !pose.is_finite() || !dist_m.is_finite() || dist_m <= 0.0 {
        return false;
    }
    let (s, c) = pose.yaw_rad.sin_cos();
    let steps = (dist_m / 0.01).ceil().clamp(1.0, 1000.0) as usize;
    let body = robot.radius_m + cfg.rear_margin_m;
    let apart = 2.0 * robot.radius_m + cfg.neighbour_margin_m;
    (1..=steps).all(|k| {
        let d = dist_m * k as f64 / steps as f64;
        let p = (pose.x_m - d * c, pose.y_m - d * s);
        trail_distance(p, around.trail, cfg.trail_gap_m) <= cfg.trail_tolerance_m
            && !(around.occupied_near)(p, body)
            && around
                .others
                .iter()
                .all(|o| (o.0 - p.0).hypot(o.1 - p.1) >= apart)
    })
}

/// The heading offset (rad, robot frame, within ±1.5 rad) whose straight corridor of the
/// body's width is clear the furthest in the scan (in 5 cm steps, capped at 1.5 m; among
/// equally clear ones the offset closest to `prefer_rad` wins); `None` without a usable scan.
pub fn freest_heading(scan: Option<&Scan>, robot: &RobotConfig, prefer_rad: f64) -> Option<f64> {
    let scan = scan?;
    let rmax = scan.range_max_m();
    let half_w = robot.radius_m + 0.02;
    let points: Vec<(f64, f64)> = scan
        .beams()
        .filter_map(|b| {
            let r = b.positive_hit(rmax)?;
            let (s, c) = b.angle_rad().sin_cos();
            Some((r * c, r * s))
        })
        .collect();
    let prefer = if prefer_rad.is_finite() {
        prefer_rad
    } else {
        0.0
    };
    let mut best: Option<(f64, f64, f64)> = None; // (clearance, -|offset - prefer|, offset)
    for k in -15..=15 {
        let th = 0.1 * k as f64;
        let (s, c) = th.sin_cos();
        let clear = points
            .iter()
            .filter_map(|&(x, y)| {
                let (xr, yr) = (x * c + y * s, -x * s + y * c);
                (xr > 0.0 && yr.abs() <= half_w).then_some(xr)
            })
            .fold(f64::INFINITY, f64::min)
            .min(1.5);
        // In 5 cm steps, so nearly equal clearances tie and the preference decides.
        let clear = (clear / 0.05).floor();
        let key = (clear, -normalize_angle(th - prefer).abs(), th);
        if best.is_none_or(|b| (key.0, key.1) > (b.0, b.1)) {
            best = Some(key);
        }
    }
    best.map(|b| b.2)
}

/// The recent positions of the body, one per `trail_spacing_m` of motion.
#[derive(Debug, Clone, Default)]
pub struct Trail {
    points: Vec<(f64, f64)>,
}

impl Trail {
    /// Records `p` when it is `spacing_m` from the last point (at most `keep` points).
    pub fn record(&mut self, p: (f64, f64), spacing_m: f64, keep: usize) {
        if !(p.0.is_finite() && p.1.is_finite()) {
            return;
        }
        if self
            .points
            .last()
            .is_some_and(|q| (q.0 - p.0).hypot(q.1 - p.1) < spacing_m)
        {
            return;
        }
        self.points.push(p);
        if self.points.len() > keep.max(2) {
            let extra = self.points.len() - keep.max(2);
            self.points.drain(..extra);
        }
    }

    /// The points, oldest first.
    pub fn points(&self) -> &[(f64, f64)] {
        &self.points
    }
}

/// The recovery's phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// Watching.
    Idle,
    /// Backing off from `from` until `until` (tick).
    Back { from: (f64, f64), until: u64 },
    /// Turning to `yaw` (odom frame) until `until` (tick).
    Turn { yaw: f64, until: u64 },
}

/// Why a wedge was noticed, and what the brain should do about it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wedge {
    /// Recoveries at this spot so far, this one included.
    pub attempt: u32,
    /// The goal should be given up (`attempt > max_attempts`).
    pub give_up: bool,
}

/// The safety-stop watch and the recovery it runs.
#[derive(Debug, Clone)]
pub struct Unstick {
    anchor: Option<(f64, f64)>,
    blocked: u32,
    phase: Phase,
    spot: Option<((f64, f64), u32)>,
    /// The body's recent positions.
    pub trail: Trail,
}

impl Default for Unstick {
    fn default() -> Self {
        Self {
            anchor: None,
            blocked: 0,
            phase: Phase::Idle,
            spot: None,
            trail: Trail::default(),
        }
    }
}

impl Unstick {
    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Bookkeeping of one ordinary tick: `held` = the safety filter stopped the forward
    /// motion the robot asked for. Returns the wedge when one is noticed this tick (the
    /// caller then starts the recovery with [`Self::start`]).
    pub fn watch(
        &mut self,
        cfg: &UnstickConfig,
        pos: (f64, f64),
        has_goal: bool,
        held: bool,
    ) -> Option<Wedge> {
        self.trail
            .record(pos, cfg.trail_spacing_m, cfg.trail_points);
        let at = *self.anchor.get_or_insert(pos);
        if !has_goal || (pos.0 - at.0).hypot(pos.1 - at.1) >= cfg.min_motion_m {
            self.anchor = Some(pos);
            self.blocked = 0;
            return None;
        }
        if held {
            self.blocked += 1;
        }
        if self.blocked < cfg.blocked_ticks.max(1) {
            return None;
        }
        self.blocked = 0;
        let attempt = match self.spot {
            Some((s, n)) if (s.0 - pos.0).hypot(s.1 - pos.1) <= cfg.spot_radius_m => n + 1,
            _ => 1,
        };
        let give_up = attempt > cfg.max_attempts;
        self.spot = Some((pos, if give_up { 0 } else { attempt }));
        Some(Wedge { attempt, give_up })
    }

    /// Starts the recovery at `tick` from `pos`.
    pub fn start(&mut self, cfg: &UnstickConfig, tick: u64, pos: (f64, f64)) {
        self.phase = Phase::Back {
            from: pos,
            until: tick + cfg.backoff_ticks as u64,
        };
    }

    /// The recovery's command for this tick, `None` when no recovery runs (or it has just
    /// ended: the caller replans).
    pub fn command(
        &mut self,
        cfg: &UnstickConfig,
        tick: u64,
        pose: Pose2,
        scan: Option<&Scan>,
        around: &Around<'_>,
        robot: &RobotConfig,
    ) -> Option<(f64, f64)> {
        if let Phase::Back { from, until } = self.phase {
            let backed = (pose.x_m - from.0).hypot(pose.y_m - from.1);
            let step = cfg.rear_check_m.min(cfg.backoff_m - backed);
            if tick < until && step > 0.0 && rear_clear(pose, step, around, cfg, robot) {
                return Some((-cfg.backoff_v_mps.abs().min(robot.max_v_mps.abs()), 0.0));
            }
            let off = freest_heading(scan, robot, around.prefer_rad).unwrap_or(0.0);
            self.phase = Phase::Turn {
                yaw: normalize_angle(pose.yaw_rad + off),
                until: tick + cfg.turn_ticks as u64,
            };
        }
        if let Phase::Turn { yaw, until } = self.phase {
            let err = normalize_angle(yaw - pose.yaw_rad);
            if tick < until && err.abs() > cfg.turn_tolerance_rad {
                return Some((
                    0.0,
                    crate::control::follower::rotate_towards(err, 2.0, robot),
                ));
            }
        }
        self.phase = Phase::Idle;
        self.anchor = Some((pose.x_m, pose.y_m));
        None
    }
}

#[cfg(test)]
mod tests;
