//! The brain's side of the safety-stop recovery ([`crate::control::unstick`]): notice the
//! wedge, log it, give the goal up after repeated wedges at one spot, run the back-off and
//! the turn, and replan when they end.

use ipc_types::frames::{normalize_angle, Pose2};
use ipc_types::scan::Scan;
use ipc_types::tiles::{CELL_M, LOGODDS_OCCUPIED_Q};

use super::{Brain, BrainEvent, Decision, DropReason, RecoveryKind, ReplanReason, Views};
use crate::control::unstick::{Around, Phase};
use crate::mapping::{cell_center, cell_of};

impl Brain {
    /// Bookkeeping of an ordinary tick; `held`: the safety filter stopped the forward motion
    /// asked for. A wedge is logged and starts the recovery; the wedge after
    /// `max_attempts` at one spot also gives the goal up.
    pub(super) fn watch_wedge(&mut self, tick: u64, pose: Pose2, held: bool) {
        let pos = (pose.x_m, pose.y_m);
        let cfg = self.cfg.unstick;
        let Some(w) = self.unstick.watch(&cfg, pos, self.goal.is_some(), held) else {
            return;
        };
        self.stats.backoffs += 1;
        self.events.push(BrainEvent::Recovery {
            tick,
            x_m: pos.0,
            y_m: pos.1,
            kind: RecoveryKind::BackOff,
            ticks: cfg.backoff_ticks,
            attempt: w.attempt,
        });
        if w.give_up {
            if let Some(g) = self.goal {
                self.stats.wedged += 1;
                self.drop_goal(tick, g.point, DropReason::Wedged);
            }
        }
        self.unstick.start(&cfg, tick, pos);
    }

    /// While a recovery runs, its command (the back-off is rear-checked and so bypasses the
    /// forward-looking safety filter; the turn goes through it). When it has just ended,
    /// replans and returns `None` so the tick continues as usual.
    pub(super) fn recovering(
        &mut self,
        tick: u64,
        pose: Pose2,
        scan: Option<&Scan>,
        views: &Views<'_>,
    ) -> Option<Decision> {
        if self.unstick.phase() == Phase::Idle {
            return None;
        }
        let trail = self.unstick.trail.points().to_vec();
        let others: Vec<(f64, f64)> =
            crate::exploration::strategy::positions(views.recent).collect();
        let map = &self.map;
        let occupied_near =
            |p: (f64, f64), r: f64| occupied_within(p, r, |x, y| map.fused_cell(x, y));
        let prefer_rad = self.goal.map_or(0.0, |g| {
            normalize_angle((g.point.1 - pose.y_m).atan2(g.point.0 - pose.x_m) - pose.yaw_rad)
        });
        let around = Around {
            trail: &trail,
            occupied_near: &occupied_near,
            others: &others,
            prefer_rad,
        };
        let cfg = self.cfg.unstick;
        let robot = self.cfg.robot;
        let cmd = self
            .unstick
            .command(&cfg, tick, pose, scan, &around, &robot);
        self.unstick
            .trail
            .record((pose.x_m, pose.y_m), cfg.trail_spacing_m, cfg.trail_points);
        let Some((v, w)) = cmd else {
            self.follower.clear();
            self.replan(tick, pose, views, ReplanReason::Recovered);
            return None;
        };
        let (v, w) = if v < 0.0 {
            (v, w)
        } else {
            let s = self.safety.filter(v, w, scan, &robot);
            (s.v_mps, s.omega_rps)
        };
        Some(Decision {
            v_mps: v,
            omega_rps: w,
            goal: self.goal.map(|g| g.point),
            done: false,
            frontiers: self.frontiers,
        })
    }
}

/// Whether a cell whose centre lies within `r` (plus half a cell diagonal, so a cell the
/// disc only clips counts) of `p` holds `q ≥ LOGODDS_OCCUPIED_Q`.
pub(super) fn occupied_within(p: (f64, f64), r: f64, q: impl Fn(i64, i64) -> i8) -> bool {
    let Some((cx, cy)) = cell_of(p.0, p.1) else {
        return true;
    };
    let reach = r + 0.71 * CELL_M;
    let k = (reach / CELL_M).ceil() as i64;
    for gy in cy - k..=cy + k {
        for gx in cx - k..=cx + k {
            let c = cell_center(gx, gy);
            if (c.0 - p.0).hypot(c.1 - p.1) <= reach && q(gx, gy) >= LOGODDS_OCCUPIED_Q {
                return true;
            }
        }
    }
    false
}
