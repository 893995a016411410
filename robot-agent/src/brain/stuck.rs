//! The stuck watch: a robot that has a goal but whose body has not moved for a while is
//! stuck — typically the barrier certificates and the path pull against each other at a
//! wall corner beside a doorway (the barrier keeps the point ahead of the axle out of the
//! corner's margin, the path leads past the corner, and the relaxed barrier solution creeps
//! at millimetres per second). The watch then opens a short recovery window in which the
//! barrier ignores the static scan points; neighbours stay barriers and the lidar safety
//! filter stays the last word on forward motion, so walls still cannot be driven into.

/// Parameters of the stuck watch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StuckConfig {
    /// The body is stuck when it moved less than this (m) ... Default 0.10.
    pub min_motion_m: f64,
    /// ... over this many ticks with a goal. Default 40 (8 s, before the 10 s no-progress
    /// rule gives the goal up).
    pub stuck_ticks: u32,
    /// Length of the recovery window (ticks). Default 15 (3 s).
    pub recovery_ticks: u32,
}

impl Default for StuckConfig {
    fn default() -> Self {
        Self {
            min_motion_m: 0.10,
            stuck_ticks: 40,
            recovery_ticks: 15,
        }
    }
}

/// Where and since when the body has stayed, and the recovery window.
#[derive(Debug, Clone, Copy, Default)]
pub struct StuckWatch {
    anchor: Option<(u64, (f64, f64))>,
    recover_until: u64,
}

impl StuckWatch {
    /// Bookkeeping for tick `tick` at `pos`; `has_goal`: the robot is trying to move.
    /// Returns true when a new recovery window opens this tick.
    pub fn update(
        &mut self,
        cfg: &StuckConfig,
        tick: u64,
        pos: (f64, f64),
        has_goal: bool,
    ) -> bool {
        if !has_goal {
            self.anchor = None;
            return false;
        }
        let (since, at) = *self.anchor.get_or_insert((tick, pos));
        if (pos.0 - at.0).hypot(pos.1 - at.1) >= cfg.min_motion_m {
            self.anchor = Some((tick, pos));
            return false;
        }
        if tick.saturating_sub(since) < cfg.stuck_ticks.max(1) as u64 || self.recovering(tick) {
            return false;
        }
        self.recover_until = tick + cfg.recovery_ticks as u64;
        self.anchor = Some((tick, pos));
        true
    }

    /// Inside a recovery window.
    pub fn recovering(&self, tick: u64) -> bool {
        tick < self.recover_until
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_body_that_stays_opens_one_window_and_another_only_after_staying_again() {
        let cfg = StuckConfig::default();
        let mut w = StuckWatch::default();
        let mut opened = Vec::new();
        for t in 0..120 {
            if w.update(&cfg, t, (1.0, 1.0 + 0.0005 * t as f64), true) {
                opened.push(t);
            }
        }
        assert_eq!(opened, vec![40, 80]);
        assert!(w.recovering(81) && w.recovering(94) && !w.recovering(95));
    }

    #[test]
    fn a_moving_body_or_no_goal_is_never_stuck() {
        let cfg = StuckConfig::default();
        let mut w = StuckWatch::default();
        for t in 0..200 {
            assert!(!w.update(&cfg, t, (0.01 * t as f64, 0.0), true));
        }
        for t in 200..400 {
            assert!(!w.update(&cfg, t, (2.0, 0.0), false));
        }
    }
}
