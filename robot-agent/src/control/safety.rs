//! Lidar safety filter: the last word on every velocity command.
//!
//! Forward motion is limited so that the robot's footprint, swept straight ahead over
//! `horizon_s`, stays clear of every lidar return by `front_margin_m`: returns inside the
//! corridor `|y| ≤ radius + lateral_margin`, `x > 0` (robot frame) bound the speed by
//! `v ≤ (x_min − radius − front_margin) / horizon_s`, and at zero clearance forward motion
//! stops. Rotation in place is always allowed — a rotating disc cannot newly collide. The
//! filter never commands reverse (`v ≥ 0`), and the output is clamped to the body's limits;
//! the only backward motion is the brain's safety-stop recovery, which checks the space
//! behind the body itself ([`crate::control::unstick`]).

use ipc_types::config::RobotConfig;
use ipc_types::scan::Scan;

/// Safety filter parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyConfig {
    /// Extra half-width of the corridor beyond the radius (m). Default 0.02.
    pub lateral_margin_m: f64,
    /// Clearance kept in front of the body (m). Default 0.03.
    pub front_margin_m: f64,
    /// Time over which the forward sweep must stay clear (s); ≥ one control tick (0.2 s)
    /// plus slack. Default 0.4.
    pub horizon_s: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            lateral_margin_m: 0.02,
            front_margin_m: 0.03,
            horizon_s: 0.4,
        }
    }
}

/// The filtered command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyOutput {
    /// Forward speed after filtering.
    pub v_mps: f64,
    /// Turn rate after clamping.
    pub omega_rps: f64,
    /// Forward motion was requested but fully stopped.
    pub blocked: bool,
    /// Free distance ahead of the body in the corridor (m; ∞ if nothing is in it).
    pub clearance_m: f64,
}

/// The safety filter (stateless apart from its parameters).
#[derive(Debug, Clone, Copy, Default)]
pub struct SafetyFilter {
    /// Parameters.
    pub cfg: SafetyConfig,
}

impl SafetyFilter {
    /// Free distance between the front of the body and the nearest return in the corridor
    /// (negative when a return is inside the front margin; ∞ if none). `None` without a
    /// usable scan, which callers must treat as "not clear".
    pub fn clearance(&self, scan: Option<&Scan>, robot: &RobotConfig) -> Option<f64> {
        let scan = scan?;
        let rmax = scan.range_max_m();
        let half_w = robot.radius_m + self.cfg.lateral_margin_m;
        let mut x_min = f64::INFINITY;
        for b in scan.beams() {
            // No return (> max, ∞, NaN) or nonsense (negative) cannot block.
            let Some(r) = b.positive_hit(rmax) else {
                continue;
            };
            let (s, c) = b.angle_rad().sin_cos();
            let (x, y) = (r * c, r * s);
            if x > 0.0 && y.abs() <= half_w && x < x_min {
                x_min = x;
            }
        }
        Some(x_min - robot.radius_m - self.cfg.front_margin_m)
    }

    /// Filters a command against the latest scan (robot frame); without one, forward
    /// motion stops.
    pub fn filter(
        &self,
        v_mps: f64,
        omega_rps: f64,
        scan: Option<&Scan>,
        robot: &RobotConfig,
    ) -> SafetyOutput {
        let vmax = robot.max_v_mps.abs();
        let wmax = robot.max_omega_rps.abs();
        let v = if v_mps.is_finite() {
            v_mps.clamp(0.0, vmax)
        } else {
            0.0
        };
        let w = if omega_rps.is_finite() {
            omega_rps.clamp(-wmax, wmax)
        } else {
            0.0
        };
        let clearance = self.clearance(scan, robot);
        let allowed = match clearance {
            Some(c) if c > 0.0 => c / self.cfg.horizon_s.max(1e-3),
            _ => 0.0,
        };
        let v_out = v.min(allowed);
        SafetyOutput {
            v_mps: v_out,
            omega_rps: w,
            blocked: v > 0.0 && v_out <= 0.0,
            clearance_m: clearance.unwrap_or(f64::NEG_INFINITY),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::msg::ScanHeader;

    fn filter(
        f: &SafetyFilter,
        v: f64,
        w: f64,
        h: &ScanHeader,
        r: &[f32],
        robot: &RobotConfig,
    ) -> SafetyOutput {
        f.filter(v, w, Scan::new(h, r).ok().as_ref(), robot)
    }

    fn scan_wall(dist: f32) -> (ScanHeader, Vec<f32>) {
        // A flat wall at x = dist in front of the robot.
        let h = ipc_types::config::LidarConfig::default().scan_header();
        let r = (0..1500)
            .map(|i| {
                let a = h.angle_min_rad + h.angle_increment_rad * i as f32;
                let c = a.cos();
                if c > 1e-3 && dist / c <= 5.0 {
                    dist / c
                } else {
                    f32::INFINITY
                }
            })
            .collect();
        (h, r)
    }

    #[test]
    fn stops_before_wall_and_passes_clear() {
        let robot = RobotConfig::default();
        let f = SafetyFilter::default();
        let (h, r) = scan_wall(0.13);
        let o = filter(&f, 0.2, 0.3, &h, &r, &robot);
        assert_eq!(o.v_mps, 0.0);
        assert!(o.blocked);
        assert_eq!(o.omega_rps, 0.3, "rotation stays allowed");
        let (h, r) = scan_wall(4.0);
        let o = filter(&f, 0.2, -0.3, &h, &r, &robot);
        assert_eq!((o.v_mps, o.omega_rps, o.blocked), (0.2, -0.3, false));
        // Slows down on approach.
        let (h, r) = scan_wall(0.2);
        let o = filter(&f, 0.2, 0.0, &h, &r, &robot);
        assert!(o.v_mps > 0.0 && o.v_mps < 0.2);
    }

    #[test]
    fn approach_never_touches() {
        let robot = RobotConfig::default();
        let f = SafetyFilter::default();
        let mut x = 0.0f64;
        let wall = 1.0f64;
        for _ in 0..200 {
            let (h, r) = scan_wall((wall - x) as f32);
            let o = filter(&f, 0.2, 0.0, &h, &r, &robot);
            x += o.v_mps * 0.2;
            assert!(wall - x > robot.radius_m, "touched the wall at {x}");
        }
        assert!(wall - x < robot.radius_m + 0.05, "stopped too early at {x}");
    }

    #[test]
    fn garbage_is_safe() {
        let robot = RobotConfig::default();
        let f = SafetyFilter::default();
        let (mut h, r) = scan_wall(2.0);
        let o = filter(&f, f64::NAN, f64::INFINITY, &h, &r, &robot);
        assert_eq!((o.v_mps, o.omega_rps), (0.0, 0.0));
        let o = filter(&f, 5.0, 5.0, &h, &r[..3], &robot);
        assert_eq!((o.v_mps, o.omega_rps), (0.2, 0.8));
        h.angle_increment_rad = f32::NAN;
        let o = filter(&f, 0.2, 0.0, &h, &r, &robot);
        assert_eq!(o.v_mps, 0.0);
        let o = filter(&f, -0.2, 0.0, &h, &[], &robot);
        assert_eq!(o.v_mps, 0.0);
    }
}
