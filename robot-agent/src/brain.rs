//! The robot brain: what every exploration strategy shares — the fused team map, the
//! inflated costmap and Dijkstra planner, frontier clusters, the goal blacklist, path
//! following, the lidar safety filter and the "done" rule — around one goal strategy
//! ([`crate::exploration::GoalStrategy`], chosen once by `--strategy`). Pure algorithms, no
//! I/O; time comes only from the `tick` argument, so the same inputs always give the same
//! decisions.
//!
//! Per tick the caller integrates the scan with [`Brain::on_scan`] and then asks
//! [`Brain::decide`] for a command. `decide` replans (refresh the fused grid, build a
//! bbox-limited costmap, one Dijkstra, frontier clustering, the strategy's goal choice) only
//! every `replan_period_ticks` or when an event demands it; the ticks in between only run the
//! follower and the safety filter (and, for `seal`, the barrier-certificate filter).
//!
//! Eligible clusters: each frontier cluster's goal is its nearest reachable non-blacklisted
//! cell, scored `path_cost·CELL_M − gain_weight·√size·CELL_M`, plus `neighbour_penalty_m`
//! when the goal lies within `neighbour_radius_m` of a neighbour's pose or announced goal,
//! minus `hysteresis_m` for the goal being pursued (so the choice does not flicker). The
//! nearest-frontier strategy takes the best score; the others choose their own way (see
//! `exploration/`). A goal counts as reached when the robot is within `goal_reached_m`
//! *and* faces the goal's look direction (the lidar sees only 180° ahead); a reached goal's
//! neighbourhood is blacklisted so an unobservable frontier cannot trap the robot. Goals
//! without progress for `no_progress_ticks`, or that cannot be planned to, are blacklisted
//! ([`crate::exploration::Blacklist`]: longer on every strike, for good from the third).
//!
//! Two watches free a robot that has a goal but does not move: the stuck watch
//! (`brain/stuck.rs`, the barrier lets the walls go for a window) and the safety-stop
//! recovery (`brain/wedge.rs` around [`crate::control::unstick`]: back off along the own
//! trail, turn, replan; the third wedge at one spot gives the goal up as `wedged`). Frontier
//! cells looked at in plain view without clearing are dropped as `unobservable`
//! ([`crate::exploration::unobservable`]).
//!
//! `done` is reported when no eligible reachable frontier cluster remains — but never before
//! the robot has turned through a full circle, so a first scan that sees only the half-plane
//! ahead (or a scan that is all garbage) cannot end the exploration. A done robot resumes
//! only when two re-checks in a row find a goal in the same area (`resume_confirmations`).
//!
//! What keeps a robot from chasing a goal forever (issue 12): the costmap's walls include
//! the own map's walls and the own lidar's recent returns (`brain/live.rs`), so a neighbour's
//! misplaced free cells cannot route it through a wall; progress counts along the path too;
//! a goal left for another keeps its no-progress clock (`remember_goal`); a failed goal
//! strikes the frontier cells within `failure_spread_m` with it; and the goal's own cluster
//! stays eligible down to `commit_min_cells`, so it is finished rather than abandoned.
//! What keeps frontiers honest: a cell once known stays known for the frontier rule
//! (`brain/known.rs`), so clusters do not flicker as the fused view does; a frontier onto
//! an enclosed unknown pocket smaller than `pocket_min_cells` (an obstacle's interior, a
//! wall's depth) does not count (`enclosed`); and looks are counted on every tick, not
//! only at replans (`brain/looks.rs`).

mod config;
mod events;
mod known;
mod live;
mod looks;
mod replan;
mod stuck;
mod wedge;

pub use config::BrainConfig;
pub use events::{BrainEvent, DropReason, RecoveryKind, ReplanReason};
pub use live::{LiveConfig, LiveObstacles};

use ipc_types::config::Mapping;
use ipc_types::frames::{normalize_angle, Pose2};
use ipc_types::scan::Scan;

use crate::control::follower::rotate_towards;
use crate::control::unstick::Unstick;
use crate::control::{PathFollower, SafetyFilter};
use crate::exploration::strategy::StrategyParams;
use crate::exploration::{make_strategy, Blacklist, GoalSource, GoalStrategy, LookCounter};
use crate::mapping::{GpMap, LogOddsMap, TeamMap};
pub use stuck::StuckConfig;
use stuck::StuckWatch;

pub use crate::exploration::NeighbourView;

/// One tick's decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// Forward speed (m/s, ≥ 0, safety-filtered).
    pub v_mps: f64,
    /// Turn rate (rad/s).
    pub omega_rps: f64,
    /// The goal being pursued (odom frame), to announce to neighbours.
    pub goal: Option<(f64, f64)>,
    /// Exploration finished: no eligible reachable frontier remains (v = ω = 0).
    pub done: bool,
    /// Eligible frontier clusters found at the last replan.
    pub frontiers: usize,
}

/// Counters for status reports and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BrainStats {
    /// Replans run.
    pub replans: u64,
    /// Goals blacklisted (no progress or unplannable).
    pub blacklisted: u64,
    /// Goals reached.
    pub reached: u64,
    /// Ticks on which the safety filter stopped forward motion.
    pub blocked_ticks: u64,
    /// Ticks on which the barrier certificates changed the command (`seal`).
    pub barrier_ticks: u64,
    /// Recovery windows opened because the body stayed put with a goal.
    pub recoveries: u64,
    /// Safety-stop recoveries (back off, turn, replan).
    pub backoffs: u64,
    /// Goals given up after repeated safety-stop recoveries at one spot.
    pub wedged: u64,
    /// Frontier cells found unobservable.
    pub unobservable_cells: u64,
}

#[derive(Debug, Clone, Copy)]
struct GoalState {
    point: (f64, f64),
    /// Yaw to face once there (towards the unknown side of the frontier).
    look_yaw: f64,
    best_dist: f64,
    /// Shortest path length still ahead seen for this goal (m).
    best_path_m: f64,
    last_progress_tick: u64,
    source: GoalSource,
}

/// The teammates as each part of the brain sees them.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Views<'a> {
    /// Heard within `view_max_age_ticks`: goal choice.
    pub recent: &'a [NeighbourView],
    /// Heard within `body_max_age_ticks`: obstacles.
    pub fresh: &'a [NeighbourView],
    /// Everyone the agent passed in.
    pub team: &'a [NeighbourView],
}

/// The brain. See the module docs.
#[derive(Debug, Clone)]
pub struct Brain {
    cfg: BrainConfig,
    map: TeamMap,
    follower: PathFollower,
    safety: SafetyFilter,
    strategy: Box<dyn GoalStrategy>,
    goal: Option<GoalState>,
    /// Frontier cells around the goal (thinned to the blacklist's spacing), struck with it
    /// when it fails.
    goal_area: Vec<(f64, f64)>,
    /// Goals left for another one lately, with the tick they were left (their progress
    /// clocks keep running; see `remember_goal` in `brain/replan.rs`).
    recent_goals: Vec<(GoalState, u64)>,
    blacklist: Blacklist,
    looks: LookCounter,
    /// The frontier cells of the last replan, whose looks are counted on the ticks between
    /// replans (`brain/looks.rs`).
    look_cells: Vec<(i64, i64)>,
    /// Cells known at some replan (`brain/known.rs`).
    known: known::KnownCells,
    /// Cells teammates' knowledge summaries told of (`brain/known.rs`).
    told: known::KnownCells,
    /// The own lidar's recent returns near the robot (see `brain/live.rs`).
    live: LiveObstacles,
    last_replan: Option<u64>,
    replan_now: bool,
    /// The last replan could not plan at all (robot off the grid or boxed in by lethal
    /// cells): that is not "done", so the robot keeps turning and retries every tick.
    plan_failed: bool,
    frontiers: usize,
    blocked_run: u32,
    stuck: StuckWatch,
    unstick: Unstick,
    spun_rad: f64,
    last_yaw: Option<f64>,
    stats: BrainStats,
    /// The decision log since the last [`Brain::take_events`].
    events: Vec<BrainEvent>,
    /// Exploration was declared done (and not resumed since).
    done: bool,
    /// While done: the goal found at the last re-check and how many re-checks in a row
    /// found it (see `resume_confirmed` in `brain/replan.rs`).
    resume_pending: Option<(u32, (f64, f64))>,
    /// Frontiers left when the last replan found none eligible: (cells, position, reason).
    leftovers: Vec<(usize, (f64, f64), DropReason)>,
    /// The strategy holds the robot in place (teammates are on their way to every frontier
    /// left): no goal, not done, periodic re-checks.
    holding: bool,
    /// Eligible frontier clusters of the last replan: (centroid, cells), for the viz.
    last_frontiers: Vec<((f64, f64), usize)>,
}

impl Brain {
    /// A brain with an empty map.
    pub fn new(cfg: BrainConfig) -> Brain {
        let mut costmap = cfg.costmap;
        costmap.robot_radius_m = cfg.robot.radius_m;
        costmap.unknown_cost = cfg.unknown_cost;
        let cfg = BrainConfig { costmap, ..cfg };
        let map = match cfg.mapping {
            Mapping::LogOdds => TeamMap::new(LogOddsMap::new(cfg.extent_m)),
            Mapping::Gp => {
                let mut m = TeamMap::new(GpMap::new(cfg.extent_m, cfg.gp));
                m.set_fusion_config(cfg.fusion);
                m
            }
        };
        let strategy = make_strategy(
            cfg.strategy,
            &StrategyParams {
                rrt_seed: cfg.rrt_seed,
                rrt: cfg.rrt,
                hull: cfg.hull,
                seal: cfg.seal,
            },
        );
        Brain {
            map,
            follower: PathFollower::new(cfg.follower),
            safety: SafetyFilter { cfg: cfg.safety },
            strategy,
            blacklist: Blacklist::new(cfg.blacklist_radius_m, cfg.blacklist_ticks as u64),
            looks: LookCounter::default(),
            look_cells: Vec::new(),
            known: known::KnownCells::default(),
            told: known::KnownCells::default(),
            live: LiveObstacles::default(),
            cfg,
            goal: None,
            goal_area: Vec::new(),
            recent_goals: Vec::new(),
            last_replan: None,
            replan_now: true,
            plan_failed: false,
            frontiers: 0,
            blocked_run: 0,
            stuck: StuckWatch::default(),
            unstick: Unstick::default(),
            spun_rad: 0.0,
            last_yaw: None,
            stats: BrainStats::default(),
            events: Vec::new(),
            done: false,
            resume_pending: None,
            leftovers: Vec::new(),
            holding: false,
            last_frontiers: Vec::new(),
        }
    }

    /// Eligible frontier clusters of the last replan: (centroid, cells).
    pub fn frontier_clusters(&self) -> &[((f64, f64), usize)] {
        &self.last_frontiers
    }

    /// The goal blacklist (for checkpoints).
    pub fn blacklist(&self) -> &Blacklist {
        &self.blacklist
    }

    /// Continues after a restart: the checkpointed blacklist comes back, and the initial
    /// full turn is not required again (the restored map already holds what it would show).
    pub fn resume(&mut self, blacklist: &[((f64, f64), u64, u32)]) {
        self.blacklist.restore(blacklist);
        self.spun_rad = std::f64::consts::TAU;
    }

    /// The decision-log entries since the last call.
    pub fn take_events(&mut self) -> Vec<BrainEvent> {
        std::mem::take(&mut self.events)
    }

    /// The last Algorithm 2 prediction (`--strategy seal`), for debug pictures.
    pub fn last_hull(&self) -> Option<&crate::exploration::hull::HullPrediction> {
        self.strategy.hull()
    }

    /// Exploration is declared done (and not resumed since).
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The current goal, if any.
    pub fn goal(&self) -> Option<(f64, f64)> {
        self.goal.map(|g| g.point)
    }

    /// Where the current goal came from.
    pub fn goal_source(&self) -> Option<GoalSource> {
        self.goal.map(|g| g.source)
    }

    /// The effective configuration.
    pub fn config(&self) -> &BrainConfig {
        &self.cfg
    }

    /// The team map.
    pub fn map(&self) -> &TeamMap {
        &self.map
    }

    /// The team map, mutable (neighbour tiles and transforms, checkpoint restore).
    pub fn map_mut(&mut self) -> &mut TeamMap {
        &mut self.map
    }

    /// Counters.
    pub fn stats(&self) -> BrainStats {
        self.stats
    }

    /// The current path (odom frame), for visualisation.
    pub fn path(&self) -> &[(f64, f64)] {
        self.follower.path()
    }

    /// Integrates a scan into the own map. Call it before [`Self::decide`] each tick.
    pub fn on_scan(&mut self, pose_odom: Pose2, scan: &Scan) {
        self.map.integrate_scan(pose_odom, scan);
    }

    /// The command for this tick. `scan` is the latest scan (robot frame), used by the
    /// safety and barrier filters only — integrate it with [`Self::on_scan`] first; without
    /// a usable scan forward motion stops. `team`: every teammate heard from lately, with
    /// its age (recent ones take part in goal choice, fresh ones are obstacles).
    pub fn decide(
        &mut self,
        tick: u64,
        pose_odom: Pose2,
        scan: Option<&Scan>,
        team: &[NeighbourView],
    ) -> Decision {
        let recent: Vec<NeighbourView> = team
            .iter()
            .filter(|n| n.age_ticks <= self.cfg.view_max_age_ticks)
            .copied()
            .collect();
        let fresh: Vec<NeighbourView> = team
            .iter()
            .filter(|n| n.age_ticks <= self.cfg.body_max_age_ticks)
            .copied()
            .collect();
        let views = Views {
            recent: &recent,
            fresh: &fresh,
            team,
        };
        self.decide_with(tick, pose_odom, scan, &views)
    }

    fn decide_with(
        &mut self,
        tick: u64,
        pose_odom: Pose2,
        scan: Option<&Scan>,
        neighbours: &Views<'_>,
    ) -> Decision {
        if !pose_odom.is_finite() {
            return self.stopped(false);
        }
        if let Some(y) = self.last_yaw {
            self.spun_rad += normalize_angle(pose_odom.yaw_rad - y).abs();
        }
        self.last_yaw = Some(pose_odom.yaw_rad);
        if let Some(s) = scan {
            let others: Vec<(f64, f64)> =
                crate::exploration::strategy::positions(neighbours.recent).collect();
            self.live
                .update(&self.cfg.live, tick, pose_odom, s, &others);
        }
        self.check_progress(tick, pose_odom);
        if let Some(reason) = self.replan_reason(tick) {
            self.replan(tick, pose_odom, neighbours, reason);
        } else {
            self.count_looks(tick, pose_odom);
        }
        let _control = crate::profile::scope(crate::profile::Stage::Control);
        if let Some(d) = self.recovering(tick, pose_odom, scan, neighbours) {
            return d;
        }
        let Some((v, w)) = self.steer(tick, pose_odom, neighbours) else {
            self.declare_done(tick);
            return self.stopped(true);
        };
        self.watch_stuck(tick, pose_odom);
        let (v, w) = if self.strategy.barrier_filter() {
            let walls = if self.stuck.recovering(tick) {
                None
            } else {
                scan
            };
            self.barrier(pose_odom, v, w, walls, neighbours.fresh)
        } else {
            (v, w)
        };
        let s = self.safety.filter(v, w, scan, &self.cfg.robot);
        self.watch_wedge(tick, pose_odom, v > 0.02 && s.v_mps < 0.01);
        if s.blocked {
            self.stats.blocked_ticks += 1;
            self.blocked_run += 1;
            if self.blocked_run >= self.cfg.blocked_replan_ticks.max(1) {
                self.replan_now = true;
                self.blocked_run = 0;
            }
        } else {
            self.blocked_run = 0;
        }
        Decision {
            v_mps: s.v_mps,
            omega_rps: s.omega_rps,
            goal: self.goal.map(|g| g.point),
            done: false,
            frontiers: self.frontiers,
        }
    }

    fn stopped(&self, done: bool) -> Decision {
        Decision {
            v_mps: 0.0,
            omega_rps: 0.0,
            goal: None,
            done,
            frontiers: self.frontiers,
        }
    }

    /// Progress bookkeeping and the no-progress rule. Progress is getting closer to the
    /// goal in a straight line *or* along the path: a goal behind a wall is first driven
    /// away from (generated world 2031, seed 101, before: goals 20–30 m along the path were
    /// dropped as no-progress every 10 s, one after the other, while the robot drove).
    fn check_progress(&mut self, tick: u64, pose: Pose2) {
        let remaining = self.follower.remaining_m(pose);
        let Some(g) = &mut self.goal else {
            return;
        };
        let d = (g.point.0 - pose.x_m).hypot(g.point.1 - pose.y_m);
        if d < g.best_dist - 0.05 {
            g.best_dist = d;
            g.last_progress_tick = tick;
        }
        if let Some(r) = remaining.filter(|r| *r < g.best_path_m - 0.05) {
            g.best_path_m = r;
            g.last_progress_tick = tick;
        }
        if tick.saturating_sub(g.last_progress_tick) > self.cfg.no_progress_ticks as u64 {
            let p = g.point;
            self.drop_goal(tick, p, DropReason::NoProgress);
        }
    }

    /// Opens a recovery window (logged) when the body has stayed put with a goal.
    fn watch_stuck(&mut self, tick: u64, pose: Pose2) {
        let pos = (pose.x_m, pose.y_m);
        if self
            .stuck
            .update(&self.cfg.stuck, tick, pos, self.goal.is_some())
        {
            self.stats.recoveries += 1;
            self.events.push(BrainEvent::Recovery {
                tick,
                x_m: pos.0,
                y_m: pos.1,
                kind: RecoveryKind::Barrier,
                ticks: self.cfg.stuck.recovery_ticks,
                attempt: 1,
            });
        }
    }

    /// Blacklists a goal point, logs why and clears the goal. A goal that failed (no
    /// progress, wedged, no path) takes the frontier around it along (`goal_area`, within
    /// `failure_spread_m`) as one strike: the next cell of the same frontier lies behind the
    /// same obstacle, and striking the cells one by one walked a robot along a long frontier
    /// 0.4 m per failure (generated world 2031, seed 101, before: five goals 0.4 m apart,
    /// each dropped after 10 s).
    fn drop_goal(&mut self, tick: u64, p: (f64, f64), reason: DropReason) {
        let failed = matches!(
            reason,
            DropReason::NoProgress | DropReason::Wedged | DropReason::NoPath
        );
        let mut area = vec![p];
        if failed && self.goal.is_some_and(|g| g.point == p) {
            area.extend(self.goal_area.iter().copied());
        }
        let strikes = self.blacklist.add_area(&area, tick);
        if reason != DropReason::Reached {
            self.stats.blacklisted += 1;
        }
        self.events.push(BrainEvent::Drop {
            tick,
            x_m: p.0,
            y_m: p.1,
            reason,
            count: strikes as usize,
        });
        self.goal = None;
        self.goal_area.clear();
    }

    /// Why this tick replans, if it does: no goal, the previous replan could not plan, a
    /// blocked path, or the periodic replan (while done, only the periodic one re-checks).
    fn replan_reason(&self, tick: u64) -> Option<ReplanReason> {
        if self.last_replan.is_none() {
            return Some(ReplanReason::Start);
        }
        if self.done && self.cfg.done_recheck_periodic {
            return self.replan_due(tick).then_some(ReplanReason::NoGoal);
        }
        if self.goal.is_none() && self.holding {
            self.replan_due(tick).then_some(ReplanReason::NoGoal)
        } else if self.goal.is_none() {
            Some(ReplanReason::NoGoal)
        } else if self.plan_failed {
            Some(ReplanReason::NoPlan)
        } else if self.replan_now {
            Some(ReplanReason::Blocked)
        } else {
            self.replan_due(tick).then_some(ReplanReason::Periodic)
        }
    }

    /// Logs the frontiers left and why each did not count, one drop line each.
    fn log_leftovers(&mut self, tick: u64) {
        for &(count, (x_m, y_m), reason) in &self.leftovers {
            self.events.push(BrainEvent::Drop {
                tick,
                x_m,
                y_m,
                reason,
                count,
            });
        }
    }

    /// Logs the transition to "done" with the frontiers left and why each did not count.
    fn declare_done(&mut self, tick: u64) {
        if self.done {
            return;
        }
        self.done = true;
        self.log_leftovers(tick);
        self.events.push(BrainEvent::Done {
            tick,
            frontiers_left: self.leftovers.len(),
        });
    }

    /// Periodic replans fall on ticks where (tick + phase) is a multiple of the period, so
    /// a team whose agents have different phases spreads its replans over the ticks.
    fn replan_due(&self, tick: u64) -> bool {
        let period = self.cfg.replan_period_ticks.max(1) as u64;
        match self.last_replan {
            None => true,
            Some(t) => {
                tick.saturating_sub(t) >= 2 * period
                    || (tick > t && (tick + self.cfg.replan_phase as u64).is_multiple_of(period))
            }
        }
    }

    /// The unfiltered command: follow the path, or face the goal's look direction once
    /// there; without a goal, look around (`None` = done). A reached goal (close and facing
    /// the unknown) triggers an immediate replan; at most one more per tick so a degenerate
    /// map cannot loop.
    fn steer(&mut self, tick: u64, pose: Pose2, neighbours: &Views<'_>) -> Option<(f64, f64)> {
        let mut cmd = None;
        for _ in 0..2 {
            let Some(g) = self.goal else {
                break;
            };
            let d = (g.point.0 - pose.x_m).hypot(g.point.1 - pose.y_m);
            if d <= self.cfg.goal_reached_m {
                let err = normalize_angle(g.look_yaw - pose.yaw_rad);
                if err.abs() <= self.cfg.look_tolerance_rad {
                    self.stats.reached += 1;
                    self.drop_goal(tick, g.point, DropReason::Reached);
                    self.replan(tick, pose, neighbours, ReplanReason::GoalReached);
                    continue;
                }
                cmd = Some((0.0, rotate_towards(err, 2.0, &self.cfg.robot)));
            } else {
                let o = self.follower.step(pose, &self.cfg.robot);
                cmd = Some((o.v_mps, o.omega_rps));
            }
            break;
        }
        match (cmd, self.goal) {
            (Some(c), Some(_)) => Some(c),
            _ if !self.done && (self.spun_rad < std::f64::consts::TAU || self.plan_failed) => {
                // No goal yet (or no plan possible): look around, never declare done. A
                // robot already done stays done when a re-check cannot plan (a wall a
                // neighbour's map placed a little off drew over it, say): a plan that
                // cannot start shows no frontier, and the re-checks go on. Before, such a robot
                // turned on the spot, "exploring", and its team never finished (bookstore,
                // 12 robots, seed 101: two robots from 80 s and 98 s to the 600 s cap).
                Some((0.0, self.cfg.robot.max_omega_rps.abs()))
            }
            _ if self.holding => Some((0.0, 0.0)),
            _ => None,
        }
    }

    /// The barrier-certificate filter (DESIGN §6.7) against the neighbours' estimated
    /// positions and the scan's nearby returns, both in the own `odom` frame.
    fn barrier(
        &mut self,
        pose: Pose2,
        v: f64,
        w: f64,
        scan: Option<&Scan>,
        neighbours: &[NeighbourView],
    ) -> (f64, f64) {
        use crate::control::cbf::{filter, scan_obstacles, Obstacle};
        let mut cfg = self.cfg.cbf;
        cfg.v_max = self.cfg.robot.max_v_mps;
        cfg.omega_max = self.cfg.robot.max_omega_rps;
        let others: Vec<Obstacle> = crate::exploration::strategy::positions(neighbours)
            .map(|(x, y)| Obstacle {
                x,
                y,
                vx: 0.0,
                vy: 0.0,
                radius_m: self.cfg.robot.radius_m,
            })
            .collect();
        let points = scan.map_or_else(Vec::new, |s| scan_obstacles(pose, s, &cfg));
        let (v2, w2, modified) = filter(pose, v, w, &others, &points, &cfg);
        if modified {
            self.stats.barrier_ticks += 1;
        }
        // The barrier acts on a point ahead of the axle, so it can also refuse a turn next
        // to a wall; a round body turning in place never gets closer to anything, so once
        // forward motion is stopped the commanded turn is let through (otherwise the robot
        // can freeze in a corner).
        if v2.abs() < 1e-3 {
            return (0.0, w);
        }
        (v2, w2)
    }
}

#[cfg(test)]
mod endgame_tests;
#[cfg(test)]
mod tests;
