//! One replan: refresh the fused grid, build the bbox-limited costmap, one Dijkstra from
//! the robot, cluster the frontiers, score the eligible clusters, let the strategy choose,
//! plan the path.

use ipc_types::frames::Pose2;
use ipc_types::tiles::{CELL_M, LOGODDS_OCCUPIED_Q};

use super::{Brain, BrainEvent, DropReason, GoalState, NeighbourView, ReplanReason, Views};
use crate::exploration::frontier::{all_frontier_clusters, opens_onto_unknown};
use crate::exploration::hull::observe_window;
use crate::exploration::pending::{PendingPrediction, PredictionSource};
use crate::exploration::strategy::{Candidate, GoalChoice, LookAt, PlanContext};
use crate::exploration::{find_frontiers, FrontierCluster};
use crate::mapping::{cell_center, cell_of, CellRect};
use crate::planning::{dijkstra, Costmap, CostmapConfig, DistanceField};
use crate::profile::{self, Stage};

/// The planning window, its costmap and the distance field from the robot.
type Field = (CellRect, Costmap, DistanceField);

/// Positions (m) in the own `odom` frame.
type Points = Vec<(f64, f64)>;

impl Brain {
    /// Refresh, costmap, Dijkstra, frontiers, goal choice, path. Leaves `self.goal = None`
    /// when nothing is eligible, even on the tight costmap (then `self.leftovers` says
    /// what frontiers remain and why they do not count).
    pub(super) fn replan(
        &mut self,
        tick: u64,
        pose: Pose2,
        views: &Views<'_>,
        reason: ReplanReason,
    ) {
        self.stats.replans += 1;
        self.last_replan = Some(tick);
        self.replan_now = false;
        let failed_before = std::mem::replace(&mut self.plan_failed, true);
        let was_holding = std::mem::take(&mut self.holding);
        {
            let _s = profile::scope(Stage::Fusion);
            self.map.refresh();
        }
        let _s = profile::scope(Stage::Planning);
        // A strategy that predicts regions gets its prediction started beside the
        // planning (`exploration::pending`), when the last replan's choice found a goal
        // among candidates (otherwise this choice is often not made at all).
        let hull = self.strategy.hull_config().filter(|_| self.frontiers > 0);
        let window = hull.and_then(|cfg| Some((cfg, self.plan_rect(pose, &self.cfg.costmap)?)));
        std::thread::scope(|scope| {
            let pending = window.and_then(|(cfg, rect)| {
                let robot_xy = (pose.x_m, pose.y_m);
                let obs = {
                    let _g = profile::scope(Stage::GoalChoice);
                    let map = &self.map;
                    observe_window(&|x: i64, y: i64| map.fused_cell(x, y), rect, robot_xy)
                };
                PendingPrediction::spawn(scope, obs, rect, robot_xy, cfg)
            });
            let source = pending.as_ref().map(|p| p as &dyn PredictionSource);
            self.plan_and_choose(tick, pose, views, reason, was_holding, source);
            if let Some(p) = &pending {
                let _g = profile::scope(Stage::GoalChoice);
                p.finish();
            }
        });
        if self.done && self.plan_failed && !failed_before {
            tracing::info!(
                tick,
                x_m = pose.x_m,
                y_m = pose.y_m,
                "re-check while done found no way out of the robot's cell on the costmap: \
                 staying done, re-checking"
            );
        }
    }

    /// The rest of [`Self::replan`]: costmaps, frontiers, the strategy's choice, the path.
    fn plan_and_choose(
        &mut self,
        tick: u64,
        pose: Pose2,
        views: &Views<'_>,
        reason: ReplanReason,
        was_holding: bool,
        prediction: Option<&dyn PredictionSource>,
    ) {
        let Some(field) = self.plan_field(pose, views.fresh, &self.cfg.costmap) else {
            self.goal = None;
            return;
        };
        self.plan_failed = false;
        if self.cfg.known_memory {
            self.mark_known(&field.1);
        }
        let tight_cfg = CostmapConfig {
            lethal_margin_m: self.cfg.tight_lethal_margin_m,
            ..self.cfg.costmap
        };
        // First the usual clearance, then the bare body radius for narrow passages.
        let mut field = Some(field);
        for tight in [false, true] {
            // The tight attempt also plans through teammates' bodies: a teammate standing in
            // a doorway must not make the room behind it look unreachable (it moves on; the
            // barrier and safety filters keep the robots apart).
            let bodies: &[NeighbourView] = if self.cfg.tight_ignores_neighbours {
                &[]
            } else {
                views.fresh
            };
            let Some(f) = field.take().or_else(|| {
                tight
                    .then(|| self.plan_field(pose, bodies, &tight_cfg))
                    .flatten()
            }) else {
                break;
            };
            if let Some((choice, clusters, df)) = self.attempt(tick, pose, views, f, prediction) {
                if self.resume_confirmed(tick, &choice)
                    && self.set_goal(tick, pose, &choice, &clusters, &df)
                {
                    self.log_goal(tick, &choice, reason, tight);
                }
                return;
            }
            if self.holding {
                self.hold(tick, was_holding);
                return;
            }
        }
        self.resume_pending = None;
        self.goal = None;
        self.follower.clear();
    }

    /// No goal and not done: teammates are on their way to every frontier left. The
    /// frontiers are logged (`taken`) when the hold begins.
    fn hold(&mut self, tick: u64, was_holding: bool) {
        if !was_holding {
            self.log_leftovers(tick);
        }
        self.resume_pending = None;
        self.goal = None;
        self.follower.clear();
    }

    /// Whether a goal found while done may end "done": only when the same goal area
    /// (within `commit_radius_m` × 2) was found at the previous re-check too. A frontier that
    /// is eligible at one replan and not at the next — its size at the threshold, its
    /// predicted gain at `min_gain_m2` — otherwise ends and resumes "done" every few seconds
    /// (generated warehouse 2002, seal, before: 34 declarations, 33 resumptions, never
    /// finished). A goal waiting for its confirmation is logged as a `resume-pending` drop.
    fn resume_confirmed(&mut self, tick: u64, choice: &GoalChoice) -> bool {
        if !self.done || self.cfg.resume_confirmations < 2 {
            return true;
        }
        let p = cell_center(choice.cell.0, choice.cell.1);
        let r = 2.0 * self.cfg.commit_radius_m;
        let (count, _) = match self.resume_pending {
            Some((n, q)) if (q.0 - p.0).hypot(q.1 - p.1) <= r => (n + 1, q),
            _ => (1, p),
        };
        if count >= self.cfg.resume_confirmations {
            self.resume_pending = None;
            return true;
        }
        self.resume_pending = Some((count, p));
        self.events.push(BrainEvent::Drop {
            tick,
            x_m: p.0,
            y_m: p.1,
            reason: DropReason::ResumePending,
            count: count as usize,
        });
        self.goal = None;
        self.follower.clear();
        false
    }

    /// Frontiers, candidates and the strategy's choice on one costmap; `None` (with
    /// `self.leftovers` saying why) when nothing is worth going to.
    fn attempt(
        &mut self,
        tick: u64,
        pose: Pose2,
        views: &Views<'_>,
        field: Field,
        prediction: Option<&dyn PredictionSource>,
    ) -> Option<(GoalChoice, Vec<FrontierCluster>, DistanceField)> {
        let (field, clusters, candidates) = self.frontiers_on(tick, pose, field, views.recent);
        let (rect, cm, df) = field;
        self.frontiers = candidates.len();
        self.last_frontiers = candidates
            .iter()
            .filter_map(|c| clusters.get(c.cluster).map(|k| (k.centroid_m, k.size())))
            .collect();
        if candidates.is_empty() {
            self.leftovers = self.leftovers_on(tick, &cm, &df);
            return None;
        }
        let ctx = PlanContext {
            tick,
            pose,
            rect,
            map: &self.map,
            costmap: &cm,
            dist: &df,
            clusters: &clusters,
            candidates: &candidates,
            neighbours: views.recent,
            team: views.team,
            blacklist: &self.blacklist,
            looks: &self.looks,
            look_cfg: &self.cfg.looks,
            current_goal: self.goal.map(|g| g.point),
            prediction,
        };
        let answer = {
            let _s = profile::scope(Stage::GoalChoice);
            self.strategy.choose(&ctx)
        };
        let Some(choice) = answer.goal else {
            self.holding = answer.hold;
            self.leftovers = answer
                .dropped
                .iter()
                .filter_map(|&(i, why)| {
                    let c = candidates.get(i)?;
                    let n = clusters.get(c.cluster)?.size();
                    Some((n, clusters[c.cluster].centroid_m, why))
                })
                .collect();
            self.frontiers = 0;
            return None;
        };
        Some((choice, clusters, df))
    }

    /// Frontier clusters and eligible candidates on one costmap.
    fn frontiers_on(
        &mut self,
        tick: u64,
        pose: Pose2,
        field: Field,
        neighbours: &[NeighbourView],
    ) -> (Field, Vec<FrontierCluster>, Vec<Candidate>) {
        let floor = self.cfg.commit_min_cells.min(self.cfg.min_frontier_cells);
        let pocket = self.cfg.pocket_min_cells;
        let clusters: Vec<FrontierCluster> = find_frontiers(&field.1, &field.2, floor)
            .into_iter()
            .filter(|c| opens_onto_unknown(&field.1, c.members.iter().map(|m| m.0), pocket))
            .collect();
        let clusters = self.drop_unobservable(tick, pose, &field.1, clusters, floor);
        self.look_cells = clusters
            .iter()
            .flat_map(|c| c.members.iter().map(|&(m, _)| m))
            .collect();
        let clusters = self.committed_or_large(clusters);
        let candidates = self.candidates(tick, &clusters, neighbours);
        (field, clusters, candidates)
    }

    /// The clusters of at least `min_frontier_cells`, and the one the current goal lies on
    /// down to `commit_min_cells`: a frontier that shrinks below the size threshold as the
    /// robot comes near (it sees part of it on the way) is finished — reached, looked at and
    /// blacklisted — rather than left for another one 10–20 m away, to come back to when it
    /// grows again in a neighbour's map (the hop-and-return and the done/resumed flicker of
    /// nearest-frontier on 25 m worlds).
    fn committed_or_large(&self, clusters: Vec<FrontierCluster>) -> Vec<FrontierCluster> {
        let goal = self.goal.map(|g| g.point);
        let on_goal = |c: &FrontierCluster| {
            goal.is_some_and(|g| {
                c.members.iter().any(|&(m, _)| {
                    let p = cell_center(m.0, m.1);
                    (p.0 - g.0).hypot(p.1 - g.1) <= self.cfg.commit_radius_m
                })
            })
        };
        clusters
            .into_iter()
            .filter(|c| c.size() >= self.cfg.min_frontier_cells || on_goal(c))
            .collect()
    }

    /// Every frontier left on the map, with the reason it is not eligible.
    fn leftovers_on(
        &self,
        tick: u64,
        cm: &Costmap,
        df: &DistanceField,
    ) -> Vec<(usize, (f64, f64), DropReason)> {
        let mut out = Vec::new();
        for cells in all_frontier_clusters(cm) {
            let reachable: Vec<&(i64, i64)> =
                cells.iter().filter(|c| df.reachable(c.0, c.1)).collect();
            let observable: Vec<&&(i64, i64)> = reachable
                .iter()
                .filter(|c| !self.looks.unobservable(***c, &self.cfg.looks))
                .collect();
            let open = observable
                .iter()
                .filter(|c| !self.blacklist.contains(cell_center(c.0, c.1), tick))
                .count();
            let reason = if reachable.is_empty() {
                DropReason::Unreachable
            } else if !opens_onto_unknown(cm, cells.iter().copied(), self.cfg.pocket_min_cells) {
                DropReason::Enclosed
            } else if observable.is_empty() {
                DropReason::Unobservable
            } else if open == 0 {
                DropReason::Blacklisted
            } else {
                DropReason::TooSmall
            };
            let n = cells.len() as f64;
            let (sx, sy) = cells.iter().fold((0.0, 0.0), |(x, y), c| {
                let p = cell_center(c.0, c.1);
                (x + p.0, y + p.1)
            });
            out.push((cells.len(), (sx / n, sy / n), reason));
        }
        out
    }

    fn log_goal(&mut self, tick: u64, choice: &GoalChoice, reason: ReplanReason, tight: bool) {
        let Some(g) = self.goal else {
            return;
        };
        if self.done {
            self.done = false;
            self.events.push(BrainEvent::Resumed { tick });
        }
        self.events.push(BrainEvent::Goal {
            tick,
            x_m: g.point.0,
            y_m: g.point.1,
            source: choice.source,
            reason,
            kept: g.last_progress_tick != tick,
            tight,
            frontiers: self.frontiers,
            terms: choice.terms,
        });
    }

    /// The planning window, its costmap (neighbours' bodies are obstacles: our centre must
    /// stay two radii away) and the distance field from the robot; `None` when the robot is
    /// off the grid or boxed in.
    fn plan_field(
        &self,
        pose: Pose2,
        neighbours: &[NeighbourView],
        costmap: &CostmapConfig,
    ) -> Option<Field> {
        let robot_cell = cell_of(pose.x_m, pose.y_m)?;
        let rect = self.plan_rect(pose, costmap)?;
        let body = 2.0 * self.cfg.robot.radius_m + costmap.lethal_margin_m;
        let (lethal, moving) = self.teammate_bodies(pose, neighbours);
        let discs: Vec<(f64, f64, f64)> = lethal.iter().map(|&(x, y)| (x, y, body)).collect();
        // No mask (and no test per cell) while nothing is held.
        let live = (!self.live.is_empty()).then(|| self.live.mask(&rect));
        let w = rect.width();
        let is_live = |x: i64, y: i64| {
            live.as_ref()
                .is_some_and(|m| m[(y - rect.min_gy) as usize * w + (x - rect.min_gx) as usize])
        };
        let mut cm = Costmap::build(
            rect,
            costmap,
            |x, y| self.footprint_q_with(pose, x, y, is_live(x, y)),
            &discs,
        );
        // Per cell, so that crossing the body's diameter costs `moving_body_cost_m`.
        let extra = (self.cfg.moving_body_cost_m / (2.0 * body)).max(0.0) as f32;
        for &(x, y) in &moving {
            cm.add_disc_cost(x, y, body, extra);
        }
        let df = dijkstra(&cm, robot_cell, self.cfg.recovery_radius_cells)?;
        Some((rect, cm, df))
    }

    /// [`Self::planning_q`] with the robot's own footprint clear (ROS costmaps clear the
    /// footprint too): nothing static can stand where the robot stands. Teammates' lidars
    /// see the robot's body and their maps, fused, paint it as a 0.2 m block of wall on
    /// the robot itself; a robot that has not moved since cannot plan out of it (small
    /// house, 12 robots, seed 103: two robots turned on the spot from 5 s on, and their
    /// team never finished).
    #[cfg(test)]
    pub(super) fn footprint_q(&self, pose: Pose2, x: i64, y: i64) -> i8 {
        self.footprint_q_with(pose, x, y, self.is_live(x, y))
    }

    /// [`Self::footprint_q`] with the live-obstacle test done by the caller.
    fn footprint_q_with(&self, pose: Pose2, x: i64, y: i64, live: bool) -> i8 {
        let q = self.planning_q_with(x, y, live);
        if q < LOGODDS_OCCUPIED_Q {
            return q;
        }
        let c = cell_center(x, y);
        let under =
            (c.0 - pose.x_m).hypot(c.1 - pose.y_m) <= self.cfg.robot.radius_m + 0.71 * CELL_M;
        if under {
            -1
        } else {
            q
        }
    }

    /// The planning window: the fused map's bounding box and the robot's cell, grown by the
    /// costmap's margin, within the grid.
    fn plan_rect(&self, pose: Pose2, costmap: &CostmapConfig) -> Option<CellRect> {
        let robot_cell = cell_of(pose.x_m, pose.y_m)?;
        let mut rect = CellRect::point(robot_cell.0, robot_cell.1);
        if let Some(b) = self.map.fused_bbox() {
            rect = rect.union(&b);
        }
        rect.expand(costmap.margin_cells.max(1))
            .intersect(&self.map.bounds())
    }

    /// The teammates' positions split into impassable bodies (near, or announcing no goal)
    /// and moving ones farther than `moving_body_lethal_within_m`.
    fn teammate_bodies(&self, pose: Pose2, neighbours: &[NeighbourView]) -> (Points, Points) {
        let near = self.cfg.moving_body_lethal_within_m;
        let mut lethal = Vec::new();
        let mut moving = Vec::new();
        for n in neighbours {
            let Some(p) = n.pose.filter(|p| p.is_finite()) else {
                continue;
            };
            let d = (p.x_m - pose.x_m).hypot(p.y_m - pose.y_m);
            if n.goal.is_some() && d > near {
                moving.push((p.x_m, p.y_m));
            } else {
                lethal.push((p.x_m, p.y_m));
            }
        }
        (lethal, moving)
    }

    /// The value the costmap classifies a cell by: the fused map's, except that the own
    /// lidar's recent returns and the own map's walls are walls whatever the neighbours'
    /// maps fused over them say (a neighbour placed metres off paints free cells across
    /// walls: generated world 2031, seed 101).
    /// A cell known at an earlier replan and unknown now reads 1 ("uncertain",
    /// `brain/known.rs`).
    pub(super) fn planning_q(&self, x: i64, y: i64) -> i8 {
        self.planning_q_with(x, y, self.is_live(x, y))
    }

    /// Whether the own lidar hit `(x, y)` lately.
    fn is_live(&self, x: i64, y: i64) -> bool {
        !self.live.is_empty() && self.live.contains((x, y))
    }

    /// [`Self::planning_q`] with the live-obstacle test done by the caller.
    fn planning_q_with(&self, x: i64, y: i64, live: bool) -> i8 {
        if live || self.map.own().cell(x, y) >= LOGODDS_OCCUPIED_Q {
            LOGODDS_OCCUPIED_Q
        } else {
            match self.map.fused_cell(x, y) {
                0 if self.known.get(x, y) || self.told.get(x, y) => 1,
                v => v,
            }
        }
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
            let gain_m = self.cfg.gain_weight * (c.size() as f64).sqrt() * CELL_M;
            let mut score = d as f64 * CELL_M - gain_m;
            let mut penalty_m = 0.0;
            if others
                .iter()
                .any(|o| (o.0 - p.0).hypot(o.1 - p.1) <= self.cfg.neighbour_radius_m)
            {
                score += self.cfg.neighbour_penalty_m;
                penalty_m += self.cfg.neighbour_penalty_m;
            }
            if current.is_some_and(|g| (g.0 - p.0).hypot(g.1 - p.1) <= self.cfg.commit_radius_m) {
                score -= self.cfg.hysteresis_m;
                penalty_m -= self.cfg.hysteresis_m;
            }
            out.push(Candidate {
                cluster: ci,
                cell,
                dist_cells: d,
                score,
                gain_m,
                penalty_m,
            });
        }
        out
    }

    /// Plans to the chosen cell and makes it the goal (keeping the progress clock of a goal
    /// in the same area, so a goal that keeps sliding without the robot getting closer still
    /// times out). `false` when no path exists (the cell is blacklisted).
    fn set_goal(
        &mut self,
        tick: u64,
        pose: Pose2,
        choice: &GoalChoice,
        clusters: &[FrontierCluster],
        df: &DistanceField,
    ) -> bool {
        let (gx, gy) = choice.cell;
        let Some(path) = df.path_to(gx, gy) else {
            // Cannot happen for a reachable member, but never trust it blindly.
            self.drop_goal(tick, cell_center(gx, gy), DropReason::NoPath);
            return false;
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
        let near = |g: &GoalState| (g.point.0 - point.0).hypot(g.point.1 - point.1) <= 0.5;
        let keep = self
            .goal
            .filter(near)
            .or_else(|| self.recall_goal(tick, point));
        if let Some(old) = self.goal.filter(|g| !near(g)) {
            self.remember_goal(tick, old);
        }
        self.goal = Some(GoalState {
            point,
            look_yaw,
            best_dist: keep.map_or(dist, |g| g.best_dist.min(dist)),
            best_path_m: keep.map_or(f64::INFINITY, |g| g.best_path_m),
            last_progress_tick: keep.map_or(tick, |g| g.last_progress_tick),
            source: choice.source,
        });
        self.follower
            .set_path(path.into_iter().map(|(x, y)| cell_center(x, y)).collect());
        self.goal_area = clusters
            .iter()
            .find(|c| c.members.iter().any(|&(m, _)| m == choice.cell))
            .map_or_else(Vec::new, |c| {
                spread_points(
                    c,
                    point,
                    self.cfg.failure_spread_m,
                    self.blacklist.radius_m(),
                )
            });
        true
    }
}

impl Brain {
    /// A goal left for another one keeps its progress clock for `no_progress_ticks`: a
    /// robot that alternates between two goals it cannot get closer to (each replan picks
    /// the other) would otherwise restart the clock at every switch and never give either
    /// up (generated world 2031, seed 101: one robot alternated between two goals 22 m and
    /// 69 m away for 1000 s with a single drop).
    fn remember_goal(&mut self, tick: u64, g: GoalState) {
        let window = self.cfg.no_progress_ticks as u64;
        self.recent_goals
            .retain(|(_, left)| tick.saturating_sub(*left) <= window);
        self.recent_goals.push((g, tick));
        if self.recent_goals.len() > 16 {
            self.recent_goals.remove(0);
        }
    }

    /// The progress state of a goal left within the last `no_progress_ticks` near `p`.
    fn recall_goal(&mut self, tick: u64, p: (f64, f64)) -> Option<GoalState> {
        let window = self.cfg.no_progress_ticks as u64;
        let i = self.recent_goals.iter().position(|(g, left)| {
            tick.saturating_sub(*left) <= window && (g.point.0 - p.0).hypot(g.point.1 - p.1) <= 0.5
        })?;
        Some(self.recent_goals.remove(i).0)
    }
}

/// The members of `c` within `radius_m` of `goal`, thinned so that every one of them lies
/// within `spacing_m` (less a margin) of a returned point.
fn spread_points(
    c: &FrontierCluster,
    goal: (f64, f64),
    radius_m: f64,
    spacing_m: f64,
) -> Vec<(f64, f64)> {
    let step = (spacing_m - CELL_M).max(CELL_M);
    let mut out: Vec<(f64, f64)> = Vec::new();
    for &(m, _) in &c.members {
        let p = cell_center(m.0, m.1);
        if (p.0 - goal.0).hypot(p.1 - goal.1) > radius_m
            || (p.0 - goal.0).hypot(p.1 - goal.1) <= step
            || out.iter().any(|q| (q.0 - p.0).hypot(q.1 - p.1) <= step)
        {
            continue;
        }
        out.push(p);
    }
    out
}
