//! The live obstacle layer: cells the robot's own lidar hit lately, close to the robot, are
//! walls in the costmap whatever the fused team map says.
//!
//! Why: the costmap is built from the fused map, and that map can be wrong right in front
//! of the robot — a neighbour's tiles placed a little off paint free cells over a wall, the
//! GP smooths a thin table leg away, a cell's wall evidence was taken back. The planner then
//! routes through something the lidar sees: the safety stop holds the robot at the wall,
//! the goal times out or wedges, the next frontier cell 0.4 m along is picked, and the robot
//! pushes against the same wall until the time cap (generated world 2031, seed 101, before
//! this layer: robot 2 held at one spot for 1500 s). Like the obstacle layer of a ROS
//! costmap, the layer keeps the returns of the last `memory_ticks` within `range_m`, drops
//! a cell once a later beam passes through it (something that moved) or the robot is more
//! than `keep_radius_m` away (pose drift makes old returns meaningless), and never marks a
//! return within `neighbour_clear_m` of a teammate's position (teammates are obstacles only
//! while their pose is fresh, see `body_max_age_ticks`). The layer is not checkpointed: a
//! restarted agent starts with the map only and rebuilds it within a turn.

use rustc_hash::FxHashMap as HashMap;

use ipc_types::frames::{normalize_angle, Pose2};
use ipc_types::scan::{BeamKind, Scan};
use ipc_types::tiles::CELL_M;

use crate::mapping::{cell_center, cell_of, CellRect};

/// Parameters of the live obstacle layer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveConfig {
    /// Whether the layer is used. Default true.
    pub enabled: bool,
    /// Returns within this range are kept (m). Default 2.0 (where a wrong map costs a
    /// wedge; farther returns are in the map long before the robot gets there).
    pub range_m: f64,
    /// A kept return is forgotten after this many ticks. Default 150 (30 s at 5 Hz).
    pub memory_ticks: u64,
    /// … or when the robot is farther than this from it (m). Default 3.0.
    pub keep_radius_m: f64,
    /// Returns this close to a teammate's position are not kept (m). Default 0.35 (a body
    /// radius and a pose error).
    pub neighbour_clear_m: f64,
}

impl Default for LiveConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            range_m: 2.0,
            memory_ticks: 150,
            keep_radius_m: 3.0,
            neighbour_clear_m: 0.35,
        }
    }
}

/// Cells hit lately, with the tick of their last hit.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LiveObstacles {
    cells: HashMap<(i64, i64), u64>,
}

impl LiveObstacles {
    /// Whether `cell` is a live obstacle.
    pub fn contains(&self, cell: (i64, i64)) -> bool {
        self.cells.contains_key(&cell)
    }

    /// The held cells inside `rect` as a row-major mask over it (all false when none is):
    /// the costmap reads one entry per cell instead of hashing every cell of the window.
    pub fn mask(&self, rect: &CellRect) -> Vec<bool> {
        let w = rect.width();
        let mut m = vec![false; w * rect.height()];
        for &(x, y) in self.cells.keys() {
            if rect.contains(x, y) {
                m[(y - rect.min_gy) as usize * w + (x - rect.min_gx) as usize] = true;
            }
        }
        m
    }

    /// Cells held.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// No cell held.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Takes this tick's scan at `pose` (odom frame); `others`: teammates' positions.
    pub fn update(
        &mut self,
        cfg: &LiveConfig,
        tick: u64,
        pose: Pose2,
        scan: &Scan,
        others: &[(f64, f64)],
    ) {
        if !cfg.enabled || !pose.is_finite() {
            return;
        }
        self.forget(cfg, tick, pose, scan);
        let near_other = |p: (f64, f64)| {
            others
                .iter()
                .any(|o| (o.0 - p.0).hypot(o.1 - p.1) <= cfg.neighbour_clear_m)
        };
        for b in scan.beams() {
            let BeamKind::Hit(r) = b.classify(cfg.range_m) else {
                continue;
            };
            if r <= 0.0 {
                continue;
            }
            let a = b.heading_rad(pose.yaw_rad);
            let p = (pose.x_m + r * a.cos(), pose.y_m + r * a.sin());
            if near_other(p) {
                continue;
            }
            if let Some(c) = cell_of(p.0, p.1) {
                self.cells.insert(c, tick);
            }
        }
    }

    /// Drops cells too old, too far, or that a beam of this scan passes through.
    fn forget(&mut self, cfg: &LiveConfig, tick: u64, pose: Pose2, scan: &Scan) {
        let inc = scan.angle_increment_rad();
        let amin = scan.angle_min_rad();
        let ranges = scan.ranges();
        let max = scan.range_max_m();
        self.cells.retain(|&c, &mut t| {
            let p = cell_center(c.0, c.1);
            let (dx, dy) = (p.0 - pose.x_m, p.1 - pose.y_m);
            let d = dx.hypot(dy);
            if tick.saturating_sub(t) > cfg.memory_ticks || d > cfg.keep_radius_m {
                return false;
            }
            if t == tick || inc.abs() < 1e-9 || d < CELL_M {
                return true;
            }
            let k = (normalize_angle(dy.atan2(dx) - pose.yaw_rad) - amin) / inc;
            if !(0.0..ranges.len() as f64).contains(&k.round()) {
                return true;
            }
            // A beam towards the cell that ends clearly beyond it, or returns nothing.
            let r = ranges[k.round() as usize] as f64;
            let through = r.is_nan() || r > max || r > d + 1.5 * CELL_M;
            !through
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::msg::ScanHeader;

    fn scan_header(beams: u32) -> ScanHeader {
        ScanHeader {
            beams,
            angle_min_rad: -std::f32::consts::FRAC_PI_2,
            angle_increment_rad: std::f32::consts::PI / (beams - 1) as f32,
            range_max_m: 5.0,
            ..ScanHeader::default()
        }
    }

    /// A scan of a straight wall `dist` ahead (x = dist in the robot frame).
    fn wall_ahead(dist: f32, beams: usize) -> Vec<f32> {
        let h = scan_header(beams as u32);
        (0..beams)
            .map(|i| {
                let a = h.angle_min_rad + h.angle_increment_rad * i as f32;
                if a.cos() > 1e-3 {
                    (dist / a.cos()).min(10.0)
                } else {
                    f32::NAN
                }
            })
            .collect()
    }

    #[test]
    fn a_wall_seen_ahead_is_kept_and_forgotten_when_a_beam_passes_or_it_ages() {
        let cfg = LiveConfig::default();
        let mut live = LiveObstacles::default();
        let h = scan_header(361);
        let ranges = wall_ahead(0.5, 361);
        let scan = Scan::new(&h, &ranges).unwrap();
        live.update(&cfg, 1, Pose2::IDENTITY, &scan, &[]);
        let ahead = cell_of(0.51, 0.0).unwrap();
        assert!(
            live.contains(ahead),
            "the wall 0.5 m ahead is a live obstacle"
        );
        assert!(!live.contains(cell_of(0.2, 0.0).unwrap()));
        // Returns near a teammate are not kept.
        let mut with_mate = LiveObstacles::default();
        with_mate.update(&cfg, 1, Pose2::IDENTITY, &scan, &[(0.6, 0.0)]);
        assert!(!with_mate.contains(ahead));
        // The wall is gone: beams now pass through it.
        let open = wall_ahead(3.0, 361);
        let scan2 = Scan::new(&h, &open).unwrap();
        live.update(&cfg, 2, Pose2::IDENTITY, &scan2, &[]);
        assert!(!live.contains(ahead), "a beam passed through it");
        // Looking away keeps what was seen, until it ages.
        let mut l2 = LiveObstacles::default();
        l2.update(&cfg, 1, Pose2::IDENTITY, &scan, &[]);
        let away = Pose2::new(0.0, 0.0, std::f64::consts::PI);
        let none = vec![f32::NAN; 361];
        let blind = Scan::new(&h, &none).unwrap();
        l2.update(&cfg, 50, away, &blind, &[]);
        assert!(
            l2.contains(ahead),
            "behind the robot: not seen through, kept"
        );
        l2.update(&cfg, 1 + cfg.memory_ticks + 1, away, &blind, &[]);
        assert!(l2.is_empty(), "aged out");
    }

    #[test]
    fn far_returns_and_disabled_layers_keep_nothing() {
        let h = scan_header(181);
        let ranges = wall_ahead(2.5, 181);
        let scan = Scan::new(&h, &ranges).unwrap();
        let mut live = LiveObstacles::default();
        live.update(&LiveConfig::default(), 1, Pose2::IDENTITY, &scan, &[]);
        assert!(
            !live.contains(cell_of(2.51, 0.0).unwrap()),
            "beyond range_m"
        );
        let off = LiveConfig {
            enabled: false,
            ..LiveConfig::default()
        };
        let near = wall_ahead(0.5, 181);
        let scan = Scan::new(&h, &near).unwrap();
        let mut l = LiveObstacles::default();
        l.update(&off, 1, Pose2::IDENTITY, &scan, &[]);
        assert!(l.is_empty());
    }
}
