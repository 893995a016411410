//! One replan: refresh the fused grid, build the bbox-limited costmap, one Dijkstra from
//! the robot, cluster the frontiers, score the eligible clusters, let the strategy choose,
//! plan the path.

use ipc_types::frames::Pose2;
use ipc_types::tiles::CELL_M;

use super::{Brain, GoalState, NeighbourView};
use crate::exploration::strategy::{Candidate, GoalChoice, LookAt, PlanContext};
use crate::exploration::{find_frontiers, FrontierCluster};
use crate::mapping::{cell_center, cell_of, CellRect};
use crate::planning::{dijkstra, Costmap, DistanceField};

impl Brain {
    /// Refresh, costmap, Dijkstra, frontiers, goal choice, path. Leaves `self.goal = None`
    /// when nothing is eligible.
    pub(super) fn replan(&mut self, tick: u64, pose: Pose2, neighbours: &[NeighbourView]) {
        self.stats.replans += 1;
        self.last_replan = Some(tick);
        self.replan_now = false;
        self.plan_failed = true;
        self.map.refresh();
        let Some((rect, cm, df)) = self.plan_field(pose, neighbours) else {
            self.goal = None;
            return;
        };
        self.plan_failed = false;
        let clusters = find_frontiers(&cm, &df, self.cfg.min_frontier_cells);
        let candidates = self.candidates(tick, &clusters, neighbours);
        self.frontiers = candidates.len();
        let choice = if candidates.is_empty() {
            None
        } else {
            let ctx = PlanContext {
                tick,
                pose,
                rect,
                map: &self.map,
                costmap: &cm,
                dist: &df,
                clusters: &clusters,
                candidates: &candidates,
                neighbours,
                blacklist: &self.blacklist,
            };
            self.strategy.choose(&ctx)
        };
        let Some(choice) = choice else {
            self.goal = None;
            self.follower.clear();
            return;
        };
        self.set_goal(tick, pose, &choice, &clusters, &df);
    }

    /// The planning window, its costmap (neighbours' bodies are obstacles: our centre must
    /// stay two radii away) and the distance field from the robot; `None` when the robot is
    /// off the grid or boxed in.
    fn plan_field(
        &self,
        pose: Pose2,
        neighbours: &[NeighbourView],
    ) -> Option<(CellRect, Costmap, DistanceField)> {
        let robot_cell = cell_of(pose.x_m, pose.y_m)?;
        let mut rect = CellRect::point(robot_cell.0, robot_cell.1);
        if let Some(b) = self.map.fused_bbox() {
            rect = rect.union(&b);
        }
        let rect = rect
            .expand(self.cfg.costmap.margin_cells.max(1))
            .intersect(&self.map.bounds())?;
        let body = 2.0 * self.cfg.robot.radius_m + self.cfg.costmap.lethal_margin_m;
        let discs: Vec<(f64, f64, f64)> = neighbours
            .iter()
            .filter_map(|n| n.pose)
            .filter(|p| p.is_finite())
            .map(|p| (p.x_m, p.y_m, body))
            .collect();
        let map = &self.map;
        let cm = Costmap::build(rect, &self.cfg.costmap, |x, y| map.fused_cell(x, y), &discs);
        let df = dijkstra(&cm, robot_cell, self.cfg.recovery_radius_cells)?;
        Some((rect, cm, df))
    }

    /// Every cluster with a reachable, non-blacklisted member, with its goal cell (nearest
    /// member; ties by lower (gy, gx)) and nearest-frontier score.
    fn candidates(
        &self,
        tick: u64,
        clusters: &[FrontierCluster],
        neighbours: &[NeighbourView],
    ) -> Vec<Candidate> {
        let others: Vec<(f64, f64)> = neighbours
            .iter()
            .flat_map(|n| [n.pose.map(|p| (p.x_m, p.y_m)), n.goal])
            .flatten()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        let current = self.goal.map(|g| g.point);
        let mut out = Vec::new();
        for (ci, c) in clusters.iter().enumerate() {
            let mut goal: Option<((i64, i64), f32)> = None;
            for &(cell, d) in &c.members {
                if !d.is_finite() || self.blacklist.contains(cell_center(cell.0, cell.1), tick) {
                    continue;
                }
                if goal.is_none_or(|(gc, gd)| (d, cell.1, cell.0) < (gd, gc.1, gc.0)) {
                    goal = Some((cell, d));
                }
            }
            let Some((cell, d)) = goal else {
                continue;
            };
            let p = cell_center(cell.0, cell.1);
            let mut score =
                d as f64 * CELL_M - self.cfg.gain_weight * (c.size() as f64).sqrt() * CELL_M;
            if others
                .iter()
                .any(|o| (o.0 - p.0).hypot(o.1 - p.1) <= self.cfg.neighbour_radius_m)
            {
                score += self.cfg.neighbour_penalty_m;
            }
            if current.is_some_and(|g| (g.0 - p.0).hypot(g.1 - p.1) <= 0.5) {
                score -= self.cfg.hysteresis_m;
            }
            out.push(Candidate {
                cluster: ci,
                cell,
                dist_cells: d,
                score,
            });
        }
        out
    }

    /// Plans to the chosen cell and makes it the goal (keeping the progress clock of a goal
    /// in the same area, so a goal that keeps sliding without the robot getting closer still
    /// times out).
    fn set_goal(
        &mut self,
        tick: u64,
        pose: Pose2,
        choice: &GoalChoice,
        clusters: &[FrontierCluster],
        df: &DistanceField,
    ) {
        let (gx, gy) = choice.cell;
        let Some(path) = df.path_to(gx, gy) else {
            // Cannot happen for a reachable member, but never trust it blindly.
            self.blacklist.add(cell_center(gx, gy), tick);
            self.stats.blacklisted += 1;
            self.goal = None;
            return;
        };
        let point = cell_center(gx, gy);
        let toward_goal = (point.1 - pose.y_m).atan2(point.0 - pose.x_m);
        let look_yaw = match choice.look {
            LookAt::Yaw(y) => y,
            LookAt::ClusterNormal(ci) => {
                let n = clusters.get(ci).map_or((0.0, 0.0), |c| c.normal);
                if n.0.hypot(n.1) > 1e-9 {
                    n.1.atan2(n.0)
                } else {
                    toward_goal
                }
            }
        };
        let dist = (point.0 - pose.x_m).hypot(point.1 - pose.y_m);
        let keep = self
            .goal
            .filter(|g| (g.point.0 - point.0).hypot(g.point.1 - point.1) <= 0.5);
        self.goal = Some(GoalState {
            point,
            look_yaw,
            best_dist: keep.map_or(dist, |g| g.best_dist.min(dist)),
            last_progress_tick: keep.map_or(tick, |g| g.last_progress_tick),
            source: choice.source,
        });
        self.follower
            .set_path(path.into_iter().map(|(x, y)| cell_center(x, y)).collect());
    }
}
