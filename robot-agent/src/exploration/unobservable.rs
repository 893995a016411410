//! Frontiers that cannot be observed. A frontier cell is a free cell next to unknown space;
//! when that unknown neighbour lies in the lidar's field of view at close range and the
//! straight line to it crosses only free cells, beams have passed through free space right
//! up to it, and it normally clears at once. Some never clear — the unknown cells under or
//! between shelves, the band where the GP map's mean crosses zero between a wall and the
//! free space before it, a sliver the map's smoothing keeps unknown — and a robot sent to
//! them returns again and again while the team cannot declare done.
//!
//! [`LookCounter`] counts such looks per cell, at most one per `min_interval_ticks`; a cell
//! looked at `looks` times that is still a frontier is *unobservable*: the brain removes it
//! from its frontier clusters (and logs the drop with reason `unobservable`). The cell stays
//! unknown in the map, so the report's unexplored reachable fraction still shows it.

use rustc_hash::FxHashMap as HashMap;

use ipc_types::frames::{normalize_angle, Pose2};

use super::FrontierCluster;
use crate::mapping::{cell_center, cell_of};

/// Parameters of the look counter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LookConfig {
    /// A look counts from at most this distance (m). Default 1.5.
    pub range_m: f64,
    /// ... within this angle of the heading (rad). Default 1.3 (the lidar sees ±π/2).
    pub half_fov_rad: f64,
    /// Looks after which a cell that is still a frontier is unobservable. Default 3.
    pub looks: u8,
    /// Ticks between two counted looks at one cell. Default 5 (1 s).
    pub min_interval_ticks: u64,
}

impl Default for LookConfig {
    fn default() -> Self {
        Self {
            range_m: 1.5,
            half_fov_rad: 1.3,
            looks: 3,
            min_interval_ticks: 5,
        }
    }
}

/// Looks per frontier cell: (count, tick of the last counted look).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LookCounter {
    cells: HashMap<(i64, i64), (u8, u64)>,
}

impl LookCounter {
    /// Whether `cell` has been found unobservable.
    pub fn unobservable(&self, cell: (i64, i64), cfg: &LookConfig) -> bool {
        self.cells
            .get(&cell)
            .is_some_and(|&(n, _)| n >= cfg.looks.max(1))
    }

    /// Whether the cell holding `p` or one of its 8 neighbours is unobservable.
    pub fn near_unobservable(&self, p: (f64, f64), cfg: &LookConfig) -> bool {
        let Some((x, y)) = cell_of(p.0, p.1) else {
            return false;
        };
        (-1..=1).any(|dy| (-1..=1).any(|dx| self.unobservable((x + dx, y + dy), cfg)))
    }

    /// Whether `cell` lies within range and field of view of `pose`.
    pub fn in_view(pose: Pose2, cell: (i64, i64), cfg: &LookConfig) -> bool {
        let c = cell_center(cell.0, cell.1);
        let (dx, dy) = (c.0 - pose.x_m, c.1 - pose.y_m);
        let d = dx.hypot(dy);
        d > 1e-6
            && d <= cfg.range_m
            && normalize_angle(dy.atan2(dx) - pose.yaw_rad).abs() <= cfg.half_fov_rad
    }

    /// Counts this replan's looks at the clusters' cells from `pose`; `looked_at(cell)`: an
    /// unknown neighbour of the frontier cell is in view with a line of free cells to it.
    /// Returns, per cluster index, the cells that became unobservable now.
    pub fn count(
        &mut self,
        tick: u64,
        pose: Pose2,
        clusters: &[FrontierCluster],
        looked_at: impl Fn((i64, i64)) -> bool,
        cfg: &LookConfig,
    ) -> Vec<(usize, Vec<(i64, i64)>)> {
        let mut out = Vec::new();
        for (ci, c) in clusters.iter().enumerate() {
            let cells = c.members.iter().map(|&(cell, _)| cell);
            let newly = self.count_cells(tick, pose, cells, &looked_at, cfg);
            if !newly.is_empty() {
                out.push((ci, newly));
            }
        }
        out
    }

    /// Counts looks at `cells` from `pose` (see [`Self::count`]); returns the cells that
    /// became unobservable now. The brain calls it at replans with the fresh clusters and
    /// on the ticks between with the last replan's frontier cells, so a robot that stands
    /// at a frontier for a few seconds — reaching it, turning to face it — counts its looks
    /// there, not only the one or two of the replans that happen to fall in that time.
    pub fn count_cells(
        &mut self,
        tick: u64,
        pose: Pose2,
        cells: impl Iterator<Item = (i64, i64)>,
        looked_at: impl Fn((i64, i64)) -> bool,
        cfg: &LookConfig,
    ) -> Vec<(i64, i64)> {
        let mut newly = Vec::new();
        if !pose.is_finite() {
            return newly;
        }
        let looks = cfg.looks.max(1);
        for cell in cells {
            if !Self::in_view(pose, cell, cfg) {
                continue;
            }
            if let Some(&(n, last)) = self.cells.get(&cell) {
                if n >= looks || (n > 0 && tick.saturating_sub(last) < cfg.min_interval_ticks) {
                    continue;
                }
            }
            if !looked_at(cell) {
                continue;
            }
            let e = self.cells.entry(cell).or_insert((0, 0));
            *e = (e.0 + 1, tick);
            if e.0 >= looks {
                newly.push(cell);
            }
        }
        newly
    }

    /// The clusters without their unobservable cells; a cluster left with fewer than
    /// `min_cells` is removed. Goal cells and centroids are recomputed; the result is sorted
    /// like [`super::find_frontiers`]'s.
    pub fn filter(
        &self,
        clusters: Vec<FrontierCluster>,
        min_cells: usize,
        cfg: &LookConfig,
    ) -> Vec<FrontierCluster> {
        let mut out: Vec<FrontierCluster> = clusters
            .into_iter()
            .filter_map(|mut c| {
                let before = c.members.len();
                c.members.retain(|&(cell, _)| !self.unobservable(cell, cfg));
                if c.members.len() == before {
                    return Some(c);
                }
                if c.members.len() < min_cells.max(1) {
                    return None;
                }
                let &(goal, d) = c.members.iter().min_by(|a, b| {
                    (a.1, a.0 .1, a.0 .0)
                        .partial_cmp(&(b.1, b.0 .1, b.0 .0))
                        .unwrap_or(std::cmp::Ordering::Equal)
                })?;
                let n = c.members.len() as f64;
                let (sx, sy) = c.members.iter().fold((0.0, 0.0), |(x, y), &(m, _)| {
                    let p = cell_center(m.0, m.1);
                    (x + p.0, y + p.1)
                });
                c.goal_cell = goal;
                c.goal_distance = d;
                c.centroid_m = (sx / n, sy / n);
                Some(c)
            })
            .collect();
        out.sort_by(|a, b| {
            (a.goal_distance, a.goal_cell.1, a.goal_cell.0)
                .partial_cmp(&(b.goal_distance, b.goal_cell.1, b.goal_cell.0))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        out
    }

    /// Cells found unobservable so far.
    pub fn unobservable_cells(&self, cfg: &LookConfig) -> usize {
        self.cells
            .values()
            .filter(|&&(n, _)| n >= cfg.looks.max(1))
            .count()
    }
}

/// Whether the straight line between two cells crosses only cells `free` says are free
/// (the end cells themselves are not checked).
pub fn clear_line(from: (i64, i64), to: (i64, i64), free: impl Fn(i64, i64) -> bool) -> bool {
    let (dx, dy) = (to.0 - from.0, to.1 - from.1);
    let n = dx.abs().max(dy.abs());
    (1..n).all(|k| {
        let t = k as f64 / n as f64;
        let x = from.0 as f64 + t * dx as f64;
        let y = from.1 as f64 + t * dy as f64;
        free(x.round() as i64, y.round() as i64)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cluster(cells: &[(i64, i64)], normal: (f64, f64)) -> FrontierCluster {
        FrontierCluster {
            members: cells.iter().map(|&c| (c, c.0 as f32)).collect(),
            centroid_m: (0.0, 0.0),
            goal_cell: cells[0],
            goal_distance: 0.0,
            normal,
        }
    }

    #[test]
    fn cells_looked_at_often_enough_become_unobservable_and_leave_their_cluster() {
        let cfg = LookConfig::default();
        let mut lc = LookCounter::default();
        // A row of 20 frontier cells at y = 20 (1.0 m), the unknown above (+y); the robot at
        // the origin faces +y.
        let row: Vec<(i64, i64)> = (0..20).map(|x| (x, 20)).collect();
        let clusters = vec![cluster(&row, (0.0, 1.0))];
        let pose = Pose2::new(0.3, 0.0, std::f64::consts::FRAC_PI_2);
        let mut newly = Vec::new();
        for k in 0..8 {
            // Replans every 3 s (15 ticks); the second look of a pair 1 tick later is not
            // counted.
            for t in [15 * k, 15 * k + 1] {
                newly.extend(lc.count(t, pose, &clusters, |_| true, &cfg));
            }
        }
        assert_eq!(newly.len(), 1, "all at the third look: {newly:?}");
        let gone = &newly[0].1;
        assert!(gone.len() > 10, "cells within 1.5 m: {}", gone.len());
        assert!(lc.unobservable(gone[0], &cfg));
        let left = lc.filter(clusters.clone(), 5, &cfg);
        assert!(left
            .iter()
            .all(|c| c.members.iter().all(|m| !gone.contains(&m.0))));
        assert_eq!(
            lc.filter(clusters, 100, &cfg).len(),
            0,
            "too small once filtered"
        );
    }

    #[test]
    fn looks_from_behind_far_away_or_without_a_clear_view_do_not_count() {
        let cfg = LookConfig::default();
        let mut lc = LookCounter::default();
        let clusters = vec![cluster(&[(0, 20), (1, 20)], (0.0, 1.0))];
        for k in 0..10u64 {
            let t = 20 * k;
            // Facing away.
            lc.count(t, Pose2::new(0.0, 0.0, -1.57), &clusters, |_| true, &cfg);
            // Too far.
            lc.count(t, Pose2::new(0.0, -1.0, 1.57), &clusters, |_| true, &cfg);
            // No unknown neighbour in plain view.
            lc.count(t, Pose2::new(0.0, 0.0, 1.57), &clusters, |_| false, &cfg);
        }
        assert_eq!(lc.unobservable_cells(&cfg), 0);
    }

    #[test]
    fn clear_line_checks_the_cells_between() {
        assert!(clear_line((0, 0), (10, 3), |_, _| true));
        assert!(!clear_line((0, 0), (10, 0), |x, _| x != 5));
        assert!(clear_line((0, 0), (1, 0), |_, _| false), "no cell between");
    }
}
