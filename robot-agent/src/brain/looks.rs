//! Looks at frontier cells that do not clear (see [`crate::exploration::unobservable`]).
//!
//! At a replan the fresh clusters' cells are counted on the replan's costmap; on the ticks
//! between, the last replan's frontier cells are counted on the same classification read
//! from the maps ([`Brain::planning_q`]). Counting only at replans gave a cell one or two
//! looks per visit: a robot reaching a band of GP-wall frontier cells a few centimetres
//! below a wall, turning to face it and leaving for the next cell 0.4 m along, struck five
//! or two cells per visit and spent the rest of the run on the band (generated house 2000,
//! nearest-frontier: 1300 s of 1800 on goals like these after 97 % was explored).

use ipc_types::frames::Pose2;

use super::{Brain, BrainEvent, DropReason};
use crate::exploration::unobservable::clear_line;
use crate::exploration::{FrontierCluster, LookConfig, LookCounter, N8};
use crate::mapping::{cell_center, cell_of};
use crate::planning::{CellClass, Costmap};

/// Whether an unknown neighbour of frontier cell `c` is in view from `pose` with free cells
/// all the way to it, `class` classifying cells.
fn looked_at(
    pose: Pose2,
    me: (i64, i64),
    c: (i64, i64),
    class: &impl Fn(i64, i64) -> CellClass,
    cfg: &LookConfig,
) -> bool {
    N8.iter().any(|(dx, dy)| {
        let u = (c.0 + dx, c.1 + dy);
        class(u.0, u.1) == CellClass::Unknown
            && LookCounter::in_view(pose, u, cfg)
            && clear_line(me, u, |x, y| class(x, y) == CellClass::Free)
    })
}

impl Brain {
    /// Counts this replan's close looks at the frontier cells, logs the cells that became
    /// unobservable (one drop per cluster, at their centroid) and removes them.
    pub(super) fn drop_unobservable(
        &mut self,
        tick: u64,
        pose: Pose2,
        cm: &Costmap,
        clusters: Vec<FrontierCluster>,
        min_cells: usize,
    ) -> Vec<FrontierCluster> {
        let cfg = self.cfg.looks;
        if let Some(me) = cell_of(pose.x_m, pose.y_m) {
            let class = |x, y| cm.class(x, y);
            let seen = |c| looked_at(pose, me, c, &class, &cfg);
            for (_, cells) in self.looks.count(tick, pose, &clusters, seen, &cfg) {
                self.log_unobservable(tick, &cells);
            }
        }
        self.looks.filter(clusters, min_cells, &cfg)
    }

    /// Between replans: counts looks at the last replan's frontier cells; a cell that
    /// becomes unobservable within `commit_radius_m` of the goal asks for a replan.
    pub(super) fn count_looks(&mut self, tick: u64, pose: Pose2) {
        let Some(me) = cell_of(pose.x_m, pose.y_m) else {
            return;
        };
        if self.look_cells.is_empty() {
            return;
        }
        let cfg = self.cfg.looks;
        let cells = std::mem::take(&mut self.look_cells);
        let mut looks = std::mem::take(&mut self.looks);
        let newly = {
            let class = |x, y| CellClass::of(self.planning_q(x, y));
            let seen = |c| looked_at(pose, me, c, &class, &cfg);
            looks.count_cells(tick, pose, cells.iter().copied(), seen, &cfg)
        };
        self.looks = looks;
        self.look_cells = cells;
        if newly.is_empty() {
            return;
        }
        if let Some(g) = self.goal {
            let r = self.cfg.commit_radius_m;
            self.replan_now |= newly.iter().any(|c| {
                let p = cell_center(c.0, c.1);
                (p.0 - g.point.0).hypot(p.1 - g.point.1) <= r
            });
        }
        self.log_unobservable(tick, &newly);
    }

    /// One `unobservable` drop at the centroid of `cells`.
    fn log_unobservable(&mut self, tick: u64, cells: &[(i64, i64)]) {
        let n = cells.len();
        if n == 0 {
            return;
        }
        let (sx, sy) = cells.iter().fold((0.0, 0.0), |(x, y), c| {
            let p = cell_center(c.0, c.1);
            (x + p.0, y + p.1)
        });
        self.stats.unobservable_cells += n as u64;
        self.events.push(BrainEvent::Drop {
            tick,
            x_m: sx / n as f64,
            y_m: sy / n as f64,
            reason: DropReason::Unobservable,
            count: n,
        });
    }
}
