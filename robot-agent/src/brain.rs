//! The baseline robot brain: nearest-frontier exploration (explore_lite style) on the
//! fused log-odds team map, with a Dijkstra planner, pure-pursuit following and a lidar
//! safety filter. Pure algorithms, no I/O; time comes only from the `tick` argument
//! (0.2 s per tick), so the same inputs always give the same decisions.
//!
//! Per tick the caller integrates the scan with [`Brain::on_scan`] and then asks
//! [`Brain::decide`] for a command. `decide` replans (refresh the fused grid, build a
//! bbox-limited costmap, one Dijkstra, frontier clustering, goal choice) only every
//! `replan_period_ticks` or when an event demands it; the ticks in between only run the
//! follower and the safety filter.
//!
//! Goal choice: each frontier cluster's goal is its nearest reachable non-blacklisted cell;
//! the cluster score is `path_cost·CELL_M − gain_weight·√size·CELL_M`, plus
//! `neighbour_penalty_m` when the goal lies within `neighbour_radius_m` of a neighbour's
//! pose or announced goal, minus `hysteresis_m` for the goal being pursued (so the choice
//! does not flicker). A goal counts as reached when the robot is within `goal_reached_m`
//! *and* faces the cluster's unknown side (the lidar sees only 180° ahead); a reached
//! goal's neighbourhood is blacklisted so an unobservable frontier cannot trap the robot.
//! Goals without progress for `no_progress_ticks`, or that cannot be planned to, are
//! blacklisted for `blacklist_ticks`. A spot blacklisted again is excluded four times as
//! long, and from its third strike for good: a frontier that two visits could not clear
//! (one the lidar cannot see into, or one left by odometry drift) must not keep the robot
//! — and with it the team — wandering back to it forever.
//!
//! `done` is reported when no eligible reachable frontier cluster remains — but never before
//! the robot has turned through a full circle, so a first scan that sees only the half-plane
//! ahead (or a scan that is all garbage) cannot end the exploration.

use ipc_types::config::{Mapping, RobotConfig};
use ipc_types::frames::{normalize_angle, Pose2};
use ipc_types::msg::ScanHeader;
use ipc_types::tiles::CELL_M;

use crate::control::follower::rotate_towards;
use crate::control::{FollowerConfig, PathFollower, SafetyConfig, SafetyFilter};
use crate::exploration::find_frontiers;
use crate::mapping::{cell_center, cell_of, FusionConfig, GpConfig, GpMap, LogOddsMap, TeamMap};
use crate::planning::{dijkstra, Costmap, CostmapConfig};

/// Brain parameters (all with documented defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrainConfig {
    /// The body (radius and velocity limits). Default [`RobotConfig::default`].
    pub robot: RobotConfig,
    /// Side of the own map square (m). Default 64.
    pub extent_m: f64,
    /// Map representation: log-odds (default) or the GP exploration map. Frontiers,
    /// costmap, planner and `done` read the same i8 view for both.
    pub mapping: Mapping,
    /// GP map parameters (used with [`Mapping::Gp`]).
    pub gp: GpConfig,
    /// GP fusion (Eq. 7) parameters (used with [`Mapping::Gp`]).
    pub fusion: FusionConfig,
    /// Replan at least every this many ticks. Default 15 (3 s at 5 Hz; bookstore seeds 1–2:
    /// explored 96.4 / 98.0 % in 265 / 297 s, against 98.2 / 95.8 % in 301 / 467 s with 10,
    /// and about a fifth less CPU per agent); reaching a goal or
    /// a blocked path replans at once.
    pub replan_period_ticks: u32,
    /// Offset of the periodic replans within the period (the node uses the robot id).
    pub replan_phase: u32,
    /// Goal choice (`--strategy`): nearest-frontier, rrt or voronoi.
    pub strategy: ipc_types::config::Strategy,
    /// Seed of the RRT strategy's trees (the node uses the robot id).
    pub rrt_seed: u64,
    pub rrt: crate::exploration::rrt::RrtConfig,
    /// Planner cost of unknown cells relative to free ones. Default 4.
    pub unknown_cost: f64,
    /// Frontier clusters smaller than this are ignored. Default 12 (0.6 m of frontier): on the
    /// bookstore, smaller slivers between shelf speckles cost minutes of wandering for a
    /// fraction of a percent of area (seeds 1–4: mapping time 301–467 s with 12 against
    /// 364–571 s with 5, explored 95.8–98.9 %).
    pub min_frontier_cells: usize,
    /// Distance at which a goal counts as reached (m). Default 0.25.
    pub goal_reached_m: f64,
    /// Weight of the cluster size term (m per √cell·cell). Default 1.0.
    pub gain_weight: f64,
    /// Goals within this distance of a neighbour's pose or goal are penalised (m). Default 1.5.
    pub neighbour_radius_m: f64,
    /// The penalty (m of path). Default 3.0.
    pub neighbour_penalty_m: f64,
    /// Bonus for keeping the current goal (m of path). Default 0.5.
    pub hysteresis_m: f64,
    /// A goal with no progress for this many ticks is blacklisted. Default 50 (10 s).
    pub no_progress_ticks: u32,
    /// How long a blacklisted goal stays excluded (ticks). Default 300 (60 s).
    pub blacklist_ticks: u32,
    /// Frontier cells within this distance of a blacklisted goal are excluded (m). Default 0.4.
    pub blacklist_radius_m: f64,
    /// Replan after the safety filter blocked forward motion this many ticks in a row.
    /// Default 3.
    pub blocked_replan_ticks: u32,
    /// Heading tolerance for facing a reached frontier (rad). Default 0.5.
    pub look_tolerance_rad: f64,
    /// Start-cell recovery radius when the robot stands in a lethal cell (cells). Default 8.
    pub recovery_radius_cells: i64,
    /// Costmap parameters (its `robot_radius_m` and `unknown_cost` are overridden by
    /// `robot.radius_m` and `unknown_cost`).
    pub costmap: CostmapConfig,
    /// Path follower parameters.
    pub follower: FollowerConfig,
    /// Safety filter parameters.
    pub safety: SafetyConfig,
    /// Algorithm 2 parameters (`--strategy seal`).
    pub hull: crate::exploration::hull::HullConfig,
    /// Region utility weights (`--strategy seal`).
    pub utility: crate::exploration::hull::Utility,
    /// Barrier-certificate filter (`--strategy seal`).
    pub cbf: crate::control::cbf::CbfConfig,
}

impl Default for BrainConfig {
    fn default() -> Self {
        Self {
            robot: RobotConfig::default(),
            extent_m: crate::mapping::logodds::DEFAULT_EXTENT_M,
            mapping: Mapping::LogOdds,
            gp: GpConfig::default(),
            fusion: FusionConfig::default(),
            replan_period_ticks: 15,
            replan_phase: 0,
            strategy: ipc_types::config::Strategy::NearestFrontier,
            rrt_seed: 0,
            rrt: crate::exploration::rrt::RrtConfig::default(),
            unknown_cost: 4.0,
            min_frontier_cells: 12,
            goal_reached_m: 0.25,
            gain_weight: 1.0,
            neighbour_radius_m: 1.5,
            neighbour_penalty_m: 3.0,
            hysteresis_m: 0.5,
            no_progress_ticks: 50,
            blacklist_ticks: 300,
            blacklist_radius_m: 0.4,
            blocked_replan_ticks: 3,
            look_tolerance_rad: 0.5,
            recovery_radius_cells: 8,
            costmap: CostmapConfig::default(),
            follower: FollowerConfig::default(),
            safety: SafetyConfig::default(),
            hull: crate::exploration::hull::HullConfig::default(),
            utility: crate::exploration::hull::Utility::default(),
            cbf: crate::control::cbf::CbfConfig::default(),
        }
    }
}

/// What the brain knows about a neighbour, in MY odom frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeighbourView {
    /// Robot id.
    pub id: u32,
    /// Its pose, if known.
    pub pose: Option<Pose2>,
    /// Its announced goal, if any.
    pub goal: Option<(f64, f64)>,
}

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
}

#[derive(Debug, Clone, Copy)]
struct GoalState {
    point: (f64, f64),
    /// Yaw to face once there (towards the unknown side of the frontier).
    look_yaw: f64,
    best_dist: f64,
    last_progress_tick: u64,
}

#[derive(Debug, Clone, Copy)]
struct Blacklisted {
    point: (f64, f64),
    until_tick: u64,
    /// How many times this spot has been blacklisted.
    strikes: u32,
}

/// Strikes after which a spot is blacklisted for good.
const PERMANENT_STRIKES: u32 = 3;

/// The nearest-frontier brain. See the module docs.
#[derive(Debug, Clone)]
pub struct Brain {
    cfg: BrainConfig,
    map: TeamMap,
    follower: PathFollower,
    safety: SafetyFilter,
    goal: Option<GoalState>,
    blacklist: Vec<Blacklisted>,
    /// The RRT strategy's trees (created at the first replan).
    rrt: Option<crate::exploration::rrt::RrtDetector>,
    /// The tick of the latest `decide`, for blacklist expiry.
    last_tick_seen: u64,
    last_replan: Option<u64>,
    replan_now: bool,
    /// The last replan could not plan at all (robot off the grid or boxed in by lethal
    /// cells): that is not "done", so the robot keeps turning and retries every tick.
    plan_failed: bool,
    frontiers: usize,
    blocked_run: u32,
    spun_rad: f64,
    last_yaw: Option<f64>,
    stats: BrainStats,
    /// Predicted regions at the last replan (`seal`).
    regions: usize,
    /// The last Algorithm 2 prediction (`seal`), for debug pictures.
    last_hull: Option<crate::exploration::hull::HullPrediction>,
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
        Brain {
            map,
            follower: PathFollower::new(cfg.follower),
            safety: SafetyFilter { cfg: cfg.safety },
            cfg,
            goal: None,
            blacklist: Vec::new(),
            rrt: None,
            last_tick_seen: 0,
            last_replan: None,
            replan_now: true,
            plan_failed: false,
            frontiers: 0,
            blocked_run: 0,
            spun_rad: 0.0,
            last_yaw: None,
            stats: BrainStats::default(),
            regions: 0,
            last_hull: None,
        }
    }

    /// The last Algorithm 2 prediction (`--strategy seal`), for debug pictures.
    pub fn last_hull(&self) -> Option<&crate::exploration::hull::HullPrediction> {
        self.last_hull.as_ref()
    }

    /// The current goal, if any.
    pub fn goal(&self) -> Option<(f64, f64)> {
        self.goal.map(|g| g.point)
    }

    /// Predicted unexplored regions at the last replan (`--strategy seal`).
    pub fn regions(&self) -> usize {
        self.regions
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
    pub fn on_scan(&mut self, pose_odom: Pose2, header: &ScanHeader, ranges: &[f32]) {
        self.map.integrate_scan(pose_odom, header, ranges);
    }

    /// The command for this tick. `header`/`ranges` are the latest scan (robot frame), used
    /// by the safety filter only — integrate it with [`Self::on_scan`] first.
    pub fn decide(
        &mut self,
        tick: u64,
        pose_odom: Pose2,
        header: &ScanHeader,
        ranges: &[f32],
        neighbours: &[NeighbourView],
    ) -> Decision {
        let stop = |frontiers, done| Decision {
            v_mps: 0.0,
            omega_rps: 0.0,
            goal: None,
            done,
            frontiers,
        };
        if !pose_odom.is_finite() {
            return stop(self.frontiers, false);
        }
        if let Some(y) = self.last_yaw {
            self.spun_rad += normalize_angle(pose_odom.yaw_rad - y).abs();
        }
        self.last_yaw = Some(pose_odom.yaw_rad);
        // Expired blacklist entries stay (inactive) so their strikes are remembered.
        self.last_tick_seen = tick;

        // Progress bookkeeping and the no-progress rule.
        if let Some(g) = &mut self.goal {
            let d = (g.point.0 - pose_odom.x_m).hypot(g.point.1 - pose_odom.y_m);
            if d < g.best_dist - 0.05 {
                g.best_dist = d;
                g.last_progress_tick = tick;
            }
            if tick.saturating_sub(g.last_progress_tick) > self.cfg.no_progress_ticks as u64 {
                let p = g.point;
                self.blacklist_point(p, tick);
                self.stats.blacklisted += 1;
                self.goal = None;
            }
        }

        // Periodic replans fall on ticks where (tick + phase) is a multiple of the period, so
        // a team whose agents have different phases spreads its replans over the ticks.
        let period = self.cfg.replan_period_ticks.max(1) as u64;
        let due = match self.last_replan {
            None => true,
            Some(t) => {
                tick.saturating_sub(t) >= 2 * period
                    || (tick > t && (tick + self.cfg.replan_phase as u64).is_multiple_of(period))
            }
        };
        if self.goal.is_none() || due || self.replan_now || self.plan_failed {
            self.replan(tick, pose_odom, neighbours);
        }

        // A reached goal (close and facing the unknown) triggers an immediate replan; at most
        // one more per tick so a degenerate map cannot loop.
        let mut cmd = None;
        for _ in 0..2 {
            let Some(g) = self.goal else {
                break;
            };
            let d = (g.point.0 - pose_odom.x_m).hypot(g.point.1 - pose_odom.y_m);
            if d <= self.cfg.goal_reached_m {
                let err = normalize_angle(g.look_yaw - pose_odom.yaw_rad);
                if err.abs() <= self.cfg.look_tolerance_rad {
                    self.stats.reached += 1;
                    self.blacklist_point(g.point, tick);
                    self.goal = None;
                    self.replan(tick, pose_odom, neighbours);
                    continue;
                }
                cmd = Some((0.0, rotate_towards(err, 2.0, &self.cfg.robot)));
            } else {
                let o = self.follower.step(pose_odom, &self.cfg.robot);
                cmd = Some((o.v_mps, o.omega_rps));
            }
            break;
        }

        let (v, w) = match (cmd, self.goal) {
            (Some(c), Some(_)) => c,
            _ => {
                if self.spun_rad < std::f64::consts::TAU || self.plan_failed {
                    // No goal yet (or no plan possible): look around, never declare done.
                    (0.0, self.cfg.robot.max_omega_rps.abs())
                } else {
                    return stop(self.frontiers, true);
                }
            }
        };
        let (v, w) = if self.cfg.strategy == ipc_types::config::Strategy::Seal {
            self.barrier(pose_odom, v, w, header, ranges, neighbours)
        } else {
            (v, w)
        };
        let s = self.safety.filter(v, w, header, ranges, &self.cfg.robot);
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

    /// The barrier-certificate filter (DESIGN §6.7) against the neighbours' estimated
    /// positions and the scan's nearby returns, both in the own `odom` frame.
    fn barrier(
        &mut self,
        pose: Pose2,
        v: f64,
        w: f64,
        header: &ScanHeader,
        ranges: &[f32],
        neighbours: &[NeighbourView],
    ) -> (f64, f64) {
        use crate::control::cbf::{filter, Obstacle};
        let mut cfg = self.cfg.cbf;
        cfg.v_max = self.cfg.robot.max_v_mps;
        cfg.omega_max = self.cfg.robot.max_omega_rps;
        let others: Vec<Obstacle> = neighbours
            .iter()
            .filter_map(|n| n.pose)
            .filter(|p| p.is_finite())
            .map(|p| Obstacle {
                x: p.x_m,
                y: p.y_m,
                vx: 0.0,
                vy: 0.0,
                radius_m: self.cfg.robot.radius_m,
            })
            .collect();
        let amin = header.angle_min_rad as f64;
        let inc = header.angle_increment_rad as f64;
        let points: Vec<(f64, f64)> = ranges
            .iter()
            .enumerate()
            .take(header.beams as usize)
            .step_by(5)
            .filter(|(_, r)| r.is_finite() && (**r as f64) <= cfg.obstacle_range_m)
            .map(|(i, &r)| {
                let a = pose.yaw_rad + amin + inc * i as f64;
                (pose.x_m + r as f64 * a.cos(), pose.y_m + r as f64 * a.sin())
            })
            .collect();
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

    fn blacklist_point(&mut self, point: (f64, f64), tick: u64) {
        let r = self.cfg.blacklist_radius_m;
        let strikes = 1 + self
            .blacklist
            .iter()
            .filter(|b| (b.point.0 - point.0).hypot(b.point.1 - point.1) <= r)
            .map(|b| b.strikes)
            .max()
            .unwrap_or(0);
        let until_tick = if strikes >= PERMANENT_STRIKES {
            u64::MAX
        } else {
            let base = self.cfg.blacklist_ticks as u64;
            tick.saturating_add(base << (2 * (strikes - 1)))
        };
        self.blacklist.push(Blacklisted {
            point,
            until_tick,
            strikes,
        });
    }

    fn blacklisted(&self, p: (f64, f64)) -> bool {
        let r = self.cfg.blacklist_radius_m;
        let now = self.last_tick_seen;
        self.blacklist
            .iter()
            .any(|b| b.until_tick > now && (b.point.0 - p.0).hypot(b.point.1 - p.1) <= r)
    }

    /// Refresh, costmap, Dijkstra, frontiers, goal choice, path. Leaves `self.goal = None`
    /// when nothing is eligible.
    fn replan(&mut self, tick: u64, pose: Pose2, neighbours: &[NeighbourView]) {
        self.stats.replans += 1;
        self.last_replan = Some(tick);
        self.replan_now = false;
        self.plan_failed = true;
        self.map.refresh();
        let Some(robot_cell) = cell_of(pose.x_m, pose.y_m) else {
            self.goal = None;
            return;
        };
        let mut rect = crate::mapping::CellRect::point(robot_cell.0, robot_cell.1);
        if let Some(b) = self.map.fused_bbox() {
            rect = rect.union(&b);
        }
        let Some(rect) = rect
            .expand(self.cfg.costmap.margin_cells.max(1))
            .intersect(&self.map.bounds())
        else {
            self.goal = None;
            return;
        };
        // Neighbours' bodies are obstacles for planning: our centre must stay 2 radii away.
        let body = 2.0 * self.cfg.robot.radius_m + self.cfg.costmap.lethal_margin_m;
        let discs: Vec<(f64, f64, f64)> = neighbours
            .iter()
            .filter_map(|n| n.pose)
            .filter(|p| p.is_finite())
            .map(|p| (p.x_m, p.y_m, body))
            .collect();
        let map = &self.map;
        let cm = Costmap::build(rect, &self.cfg.costmap, |x, y| map.fused_cell(x, y), &discs);
        let Some(df) = dijkstra(&cm, robot_cell, self.cfg.recovery_radius_cells) else {
            self.goal = None;
            return;
        };
        self.plan_failed = false;
        let clusters = find_frontiers(&cm, &df, self.cfg.min_frontier_cells);

        let others: Vec<(f64, f64)> = neighbours
            .iter()
            .flat_map(|n| [n.pose.map(|p| (p.x_m, p.y_m)), n.goal])
            .flatten()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        // Voronoi strategy: only clusters whose goal lies in this robot's cell of the team
        // (falling back to all when its own cell has none left, so it never idles while
        // the team still has frontiers).
        let teammates: Vec<(u32, (f64, f64))> = neighbours
            .iter()
            .filter_map(|n| {
                n.pose
                    .filter(|p| p.is_finite())
                    .map(|p| (n.id, (p.x_m, p.y_m)))
            })
            .collect();
        let me = (u32::MAX, (pose.x_m, pose.y_m));
        let in_cell = |p: (f64, f64)| {
            crate::exploration::voronoi::in_own_cell(
                p,
                me,
                &teammates,
                crate::exploration::voronoi::COMM_RANGE_M,
            )
        };
        let current = self.goal.map(|g| g.point);
        // (score, gy, gx, cluster index), per restriction.
        let mut best: Option<(f64, i64, i64, usize)> = None;
        let mut best_in_cell: Option<(f64, i64, i64, usize)> = None;
        let mut eligible = 0usize;
        // Reachable, not blacklisted frontier cells of the eligible clusters (seal: the
        // predicted regions worth a visit are the ones a real frontier opens onto).
        let mut frontier_cells: Vec<(i64, i64)> = Vec::new();
        for (ci, c) in clusters.iter().enumerate() {
            let mut goal: Option<((i64, i64), f32)> = None;
            for &(cell, d) in &c.members {
                if !d.is_finite() || self.blacklisted(cell_center(cell.0, cell.1)) {
                    continue;
                }
                if goal.is_none_or(|(gc, gd)| (d, cell.1, cell.0) < (gd, gc.1, gc.0)) {
                    goal = Some((cell, d));
                }
            }
            let Some((cell, d)) = goal else {
                continue;
            };
            eligible += 1;
            if self.cfg.strategy == ipc_types::config::Strategy::Seal {
                frontier_cells.extend(
                    c.members
                        .iter()
                        .filter(|(m, d)| d.is_finite() && !self.blacklisted(cell_center(m.0, m.1)))
                        .map(|(m, _)| *m),
                );
            }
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
            let key = (score, cell.1, cell.0, ci);
            if best.is_none_or(|b| (key.0, key.1, key.2) < (b.0, b.1, b.2)) {
                best = Some(key);
            }
            if in_cell(p) && best_in_cell.is_none_or(|b| (key.0, key.1, key.2) < (b.0, b.1, b.2)) {
                best_in_cell = Some(key);
            }
        }
        self.frontiers = eligible;
        if self.cfg.strategy == ipc_types::config::Strategy::Voronoi && best_in_cell.is_some() {
            best = best_in_cell;
        }
        let Some((_, mut gx, mut gy, ci)) = best.map(|(s, gy, gx, ci)| (s, gx, gy, ci)) else {
            self.goal = None;
            self.follower.clear();
            return;
        };
        let n = clusters[ci].normal;
        let mut look_yaw_override: Option<f64> = None;
        // RRT strategy: the trees' frontier points, chosen by market revenue; the frontier
        // clusters above only decide when exploration is over (no reachable frontier left).
        if self.cfg.strategy == ipc_types::config::Strategy::Rrt {
            use crate::exploration::rrt::{info_gain, reachable_near, revenue, RrtDetector};
            let rcfg = self.cfg.rrt;
            let det = self.rrt.get_or_insert_with(|| {
                RrtDetector::new(rcfg, self.cfg.rrt_seed ^ 0x5eed, (pose.x_m, pose.y_m))
            });
            det.grow(&cm, (pose.x_m, pose.y_m));
            let points = det.frontiers(&cm);
            // (revenue, goal cell, frontier point)
            type Bid = (f64, (i64, i64), (f64, f64));
            let mut market: Option<Bid> = None;
            for p in points {
                if others
                    .iter()
                    .any(|o| (o.0 - p.0).hypot(o.1 - p.1) <= rcfg.taken_radius_m)
                    || self.blacklisted(p)
                {
                    continue;
                }
                let Some((cell, d)) = reachable_near(&df, p, 0.5) else {
                    continue;
                };
                if self.blacklisted(cell_center(cell.0, cell.1)) {
                    continue;
                }
                let dist = (p.0 - pose.x_m).hypot(p.1 - pose.y_m);
                let gain = info_gain(&cm, p, rcfg.info_radius_m);
                if gain < rcfg.min_info_gain_m2 {
                    continue;
                }
                let r = revenue(&rcfg, gain, d as f64 * CELL_M, dist);
                if market.is_none_or(|m| r > m.0) {
                    market = Some((r, cell, p));
                }
            }
            if let Some((_, cell, p)) = market {
                (gx, gy) = cell;
                let c = cell_center(cell.0, cell.1);
                look_yaw_override = Some((p.1 - c.1).atan2(p.0 - c.0));
            }
        }
        // SEAL strategy (Algorithm 2): the predicted unexplored regions inside the linearized
        // hull, chosen by gain − travel − overlap with the neighbours' goals; the frontier
        // clusters above remain the fallback where the hull predicts nothing (an open
        // boundary at lidar range) and decide, with the regions, when exploration is over.
        if self.cfg.strategy == ipc_types::config::Strategy::Seal {
            use crate::exploration::hull::{choose_region, predict};
            let map = &self.map;
            let view = |x: i64, y: i64| map.fused_cell(x, y);
            let pred = predict(&view, rect, (pose.x_m, pose.y_m), &self.cfg.hull);
            let goals: Vec<(f64, f64)> = neighbours.iter().filter_map(|n| n.goal).collect();
            let mut gains = Vec::with_capacity(pred.regions.len());
            let mut travel = Vec::with_capacity(pred.regions.len());
            let mut cells = Vec::with_capacity(pred.regions.len());
            // A region counts when a live frontier cell lies within this many cells of its
            // goal: a region behind a wall (inside the convex hull but outside the building)
            // opens onto no frontier and would otherwise be revisited until blacklisted.
            const OPENS_ONTO_CELLS: i64 = 10;
            for r in &pred.regions {
                let cell = cell_of(r.goal.0, r.goal.1).filter(|&(x, y)| {
                    frontier_cells.iter().any(|&(fx, fy)| {
                        (fx - x).abs() <= OPENS_ONTO_CELLS && (fy - y).abs() <= OPENS_ONTO_CELLS
                    })
                });
                let d = cell
                    .filter(|_| !self.blacklisted(r.goal))
                    .and_then(|(x, y)| df.distance(x, y))
                    .filter(|d| d.is_finite());
                // Gain: the GP variance left in the region where the map has one, else its
                // unknown area (m²).
                let gain = match map.fused_gp_at(r.centroid.0, r.centroid.1) {
                    Some((_, var)) => var.clamp(0.0, 1.0) as f64 * r.area_m2(),
                    None => r.area_m2(),
                };
                gains.push(gain);
                travel.push(d.map(|d| d as f64 * CELL_M));
                cells.push(cell);
            }
            self.regions = pred.regions.len();
            if let Some(i) =
                choose_region(&pred.regions, &gains, &travel, &goals, &self.cfg.utility)
            {
                if let Some(c) = cells[i] {
                    (gx, gy) = c;
                    let g = pred.regions[i].goal;
                    let t = pred.regions[i].centroid;
                    look_yaw_override = Some((t.1 - g.1).atan2(t.0 - g.0));
                }
            }
            self.last_hull = Some(pred);
        }
        let Some(path) = df.path_to(gx, gy) else {
            // Cannot happen for a reachable member, but never trust it blindly.
            self.blacklist_point(cell_center(gx, gy), tick);
            self.stats.blacklisted += 1;
            self.goal = None;
            return;
        };
        let point = cell_center(gx, gy);
        let look_yaw = if let Some(y) = look_yaw_override {
            y
        } else if n.0.hypot(n.1) > 1e-9 {
            n.1.atan2(n.0)
        } else {
            (point.1 - pose.y_m).atan2(point.0 - pose.x_m)
        };
        let dist = (point.0 - pose.x_m).hypot(point.1 - pose.y_m);
        let keep = self
            .goal
            .filter(|g| (g.point.0 - point.0).hypot(g.point.1 - point.1) <= 0.5);
        self.goal = Some(match keep {
            // Same goal area: keep the progress clock running so a goal that keeps
            // sliding around without the robot getting closer still times out.
            Some(g) => GoalState {
                point,
                look_yaw,
                best_dist: g.best_dist.min(dist),
                last_progress_tick: g.last_progress_tick,
            },
            None => GoalState {
                point,
                look_yaw,
                best_dist: dist,
                last_progress_tick: tick,
            },
        });
        self.follower
            .set_path(path.into_iter().map(|(x, y)| cell_center(x, y)).collect());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-made world: two 3 m × 3 m rooms side by side joined by a 0.8 m door, a box
    /// obstacle in the right room. Cells of 0.05 m, `true` = wall.
    struct World {
        w: i64,
        h: i64,
        occ: Vec<bool>,
    }

    impl World {
        fn two_rooms() -> World {
            // 6.4 m × 3.4 m including outer walls; divider at x ∈ [3.0, 3.1) m with a door
            // y ∈ [1.3, 2.1) m; a 0.4 m box in the right room.
            World::build(128, 68, |x, y| {
                ((60..62).contains(&x) && !(26..42).contains(&y))
                    || ((90..98).contains(&x) && (40..48).contains(&y))
            })
        }

        /// A larger variant: 12.4 m × 5.4 m, rooms deeper than the lidar range, the door
        /// near the top of the divider, shelves in both rooms.
        fn two_big_rooms() -> World {
            World::build(248, 108, |x, y| {
                let divider = (120..123).contains(&x) && !(70..86).contains(&y);
                let shelf_a = (40..44).contains(&x) && (2..60).contains(&y);
                let shelf_b = (70..100).contains(&x) && (60..64).contains(&y);
                let box_c = (170..182).contains(&x) && (30..42).contains(&y);
                let shelf_d = (205..209).contains(&x) && (40..106).contains(&y);
                divider || shelf_a || shelf_b || box_c || shelf_d
            })
        }

        /// Bookstore-sized (384 × 384 cells = 19.2 m square) with rows of shelves.
        fn bookstore_like() -> World {
            World::build(384, 384, |x, y| {
                let shelves = (40..340).contains(&x)
                    && (x % 60) < 6
                    && (30..350).contains(&y)
                    && !(170..200).contains(&y);
                let tables = (x % 90 > 70) && (y % 80 > 60) && (20..360).contains(&x);
                shelves || tables
            })
        }

        fn build(w: i64, h: i64, inner: impl Fn(i64, i64) -> bool) -> World {
            let mut occ = vec![false; (w * h) as usize];
            for y in 0..h {
                for x in 0..w {
                    let outer = x < 2 || y < 2 || x >= w - 2 || y >= h - 2;
                    occ[(y * w + x) as usize] = outer || inner(x, y);
                }
            }
            World { w, h, occ }
        }

        fn occupied(&self, x: i64, y: i64) -> bool {
            x < 0 || y < 0 || x >= self.w || y >= self.h || self.occ[(y * self.w + x) as usize]
        }

        /// Exact grid traversal from (x, y) along angle a; distance to the first wall.
        fn raycast(&self, x: f64, y: f64, a: f64, max: f64) -> f64 {
            let (s, c) = a.sin_cos();
            let (x0, y0) = (x / CELL_M, y / CELL_M);
            let (mut ix, mut iy) = (x0.floor() as i64, y0.floor() as i64);
            let sx = if c > 0.0 { 1 } else { -1 };
            let sy = if s > 0.0 { 1 } else { -1 };
            let tdx = if c != 0.0 {
                1.0 / c.abs()
            } else {
                f64::INFINITY
            };
            let tdy = if s != 0.0 {
                1.0 / s.abs()
            } else {
                f64::INFINITY
            };
            let mut tmx = if c > 0.0 {
                (ix as f64 + 1.0 - x0) * tdx
            } else {
                (x0 - ix as f64) * tdx
            };
            let mut tmy = if s > 0.0 {
                (iy as f64 + 1.0 - y0) * tdy
            } else {
                (y0 - iy as f64) * tdy
            };
            loop {
                let t = if tmx < tmy {
                    ix += sx;
                    let t = tmx;
                    tmx += tdx;
                    t
                } else {
                    iy += sy;
                    let t = tmy;
                    tmy += tdy;
                    t
                };
                if t * CELL_M > max {
                    return f64::INFINITY;
                }
                if self.occupied(ix, iy) {
                    return t * CELL_M;
                }
            }
        }

        /// Whether a disc of radius r at (x, y) overlaps any wall cell.
        fn collides(&self, x: f64, y: f64, r: f64) -> bool {
            let (cx, cy) = ((x / CELL_M).floor() as i64, (y / CELL_M).floor() as i64);
            let k = (r / CELL_M).ceil() as i64 + 1;
            for gy in cy - k..=cy + k {
                for gx in cx - k..=cx + k {
                    if !self.occupied(gx, gy) {
                        continue;
                    }
                    // Closest point of the cell square to the centre.
                    let px = x.clamp(gx as f64 * CELL_M, (gx + 1) as f64 * CELL_M);
                    let py = y.clamp(gy as f64 * CELL_M, (gy + 1) as f64 * CELL_M);
                    if (px - x).hypot(py - y) < r {
                        return true;
                    }
                }
            }
            false
        }
    }

    /// The default lidar's header (1500 beams over 180°, 5 m).
    fn header() -> ScanHeader {
        ipc_types::config::LidarConfig::default().scan_header()
    }

    fn scan(world: &World, p: Pose2, h: &ScanHeader) -> Vec<f32> {
        (0..h.beams)
            .map(|i| {
                let a = p.yaw_rad + (h.angle_min_rad + h.angle_increment_rad * i as f32) as f64;
                world.raycast(p.x_m, p.y_m, a, h.range_max_m as f64) as f32
            })
            .collect()
    }

    struct RunResult {
        done_tick: Option<u64>,
        coverage: f64,
        trace: Vec<(u64, u64)>,
        min_clearance: f64,
    }

    /// Runs one brain in the two-room world from world pose `start` for at most `ticks`.
    fn run(world: &World, start: Pose2, ticks: u64) -> RunResult {
        run_with(world, start, ticks, Mapping::LogOdds)
    }

    fn run_with(world: &World, start: Pose2, ticks: u64, mapping: Mapping) -> RunResult {
        let h = header();
        let robot = RobotConfig::default();
        let mut brain = Brain::new(BrainConfig {
            mapping,
            ..BrainConfig::default()
        });
        let mut truth = start;
        let odom_from_world = start.inverse();
        let mut done_tick = None;
        let mut trace = Vec::new();
        let mut min_clearance = f64::INFINITY;
        for tick in 0..ticks {
            let odom = odom_from_world.compose(&truth);
            let ranges = scan(world, truth, &h);
            brain.on_scan(odom, &h, &ranges);
            let d = brain.decide(tick, odom, &h, &ranges, &[]);
            assert!(d.v_mps >= 0.0 && d.v_mps <= robot.max_v_mps + 1e-9);
            assert!(d.omega_rps.abs() <= robot.max_omega_rps + 1e-9);
            trace.push((d.v_mps.to_bits(), d.omega_rps.to_bits()));
            if d.done {
                done_tick = Some(tick);
                break;
            }
            // Unicycle integration in 10 physics substeps, checking contact at each.
            for _ in 0..10 {
                let dt = 0.02;
                let next = Pose2::new(
                    truth.x_m + d.v_mps * dt * truth.yaw_rad.cos(),
                    truth.y_m + d.v_mps * dt * truth.yaw_rad.sin(),
                    truth.yaw_rad + d.omega_rps * dt,
                );
                assert!(
                    !world.collides(next.x_m, next.y_m, robot.radius_m),
                    "collision at tick {tick}: {next:?}"
                );
                truth = next;
            }
            for k in 0..16 {
                let a = k as f64 * std::f64::consts::TAU / 16.0;
                let r = world.raycast(truth.x_m, truth.y_m, a, 1.0);
                min_clearance = min_clearance.min(r - robot.radius_m);
            }
        }
        brain.map_mut().refresh();
        // Coverage of the world's free cells by the fused map (odom = world shifted by start).
        let (mut free, mut seen) = (0usize, 0usize);
        for gy in 0..world.h {
            for gx in 0..world.w {
                if world.occupied(gx, gy) {
                    continue;
                }
                free += 1;
                let (x, y) = cell_center(gx, gy);
                let (ox, oy) = odom_from_world.transform_point(x, y);
                if let Some((cx, cy)) = cell_of(ox, oy) {
                    if brain.map().fused_cell(cx, cy) != 0 {
                        seen += 1;
                    }
                }
            }
        }
        RunResult {
            done_tick,
            coverage: seen as f64 / free as f64,
            trace,
            min_clearance,
        }
    }

    #[test]
    fn explores_two_rooms_until_done() {
        let t0 = std::time::Instant::now();
        let r = run(&World::two_rooms(), Pose2::new(0.8, 1.5, 0.3), 4000);
        eprintln!(
            "done at tick {:?}, coverage {:.3}, min clearance {:.3} m, {:?}",
            r.done_tick,
            r.coverage,
            r.min_clearance,
            t0.elapsed()
        );
        assert!(r.done_tick.is_some(), "never finished");
        assert!(r.coverage >= 0.9, "coverage {}", r.coverage);
        assert!(r.min_clearance > 0.0);
    }

    #[test]
    fn gp_explores_two_rooms_until_done() {
        let t0 = std::time::Instant::now();
        let r = run_with(
            &World::two_rooms(),
            Pose2::new(0.8, 1.5, 0.3),
            4000,
            Mapping::Gp,
        );
        eprintln!(
            "gp: done at tick {:?}, coverage {:.3}, min clearance {:.3} m, {:?}",
            r.done_tick,
            r.coverage,
            r.min_clearance,
            t0.elapsed()
        );
        assert!(r.done_tick.is_some(), "never finished");
        assert!(r.coverage >= 0.9, "coverage {}", r.coverage);
        assert!(r.min_clearance > 0.0);
    }

    #[test]
    fn gp_explores_big_rooms_until_done() {
        let t0 = std::time::Instant::now();
        let r = run_with(
            &World::two_big_rooms(),
            Pose2::new(0.6, 0.6, 0.0),
            12_000,
            Mapping::Gp,
        );
        eprintln!(
            "gp big: done at tick {:?}, coverage {:.3}, min clearance {:.3} m, {:?}",
            r.done_tick,
            r.coverage,
            r.min_clearance,
            t0.elapsed()
        );
        assert!(r.done_tick.is_some(), "never finished");
        assert!(r.coverage >= 0.9, "coverage {}", r.coverage);
        assert!(r.min_clearance > 0.0);
    }

    /// GP run on the bookstore-sized world (`--ignored --nocapture` in release).
    #[test]
    #[ignore]
    fn gp_bookstore_sized_until_done() {
        let t0 = std::time::Instant::now();
        let r = run_with(
            &World::bookstore_like(),
            Pose2::new(1.0, 1.0, 0.3),
            12_000,
            Mapping::Gp,
        );
        eprintln!(
            "gp bookstore: done at tick {:?}, coverage {:.3}, min clearance {:.3} m, {:?}",
            r.done_tick,
            r.coverage,
            r.min_clearance,
            t0.elapsed()
        );
        assert!(r.done_tick.is_some(), "never finished");
        assert!(r.coverage >= 0.9, "coverage {}", r.coverage);
    }

    #[test]
    fn gp_deterministic() {
        let w = World::two_big_rooms();
        let a = run_with(&w, Pose2::new(4.5, 0.8, 2.0), 300, Mapping::Gp);
        let b = run_with(&w, Pose2::new(4.5, 0.8, 2.0), 300, Mapping::Gp);
        assert_eq!(a.trace, b.trace);
    }

    #[test]
    fn explores_big_rooms_until_done() {
        let t0 = std::time::Instant::now();
        let r = run(&World::two_big_rooms(), Pose2::new(0.6, 0.6, 0.0), 12_000);
        eprintln!(
            "big: done at tick {:?}, coverage {:.3}, min clearance {:.3} m, {:?}",
            r.done_tick,
            r.coverage,
            r.min_clearance,
            t0.elapsed()
        );
        assert!(r.done_tick.is_some(), "never finished");
        assert!(r.coverage >= 0.9, "coverage {}", r.coverage);
        assert!(r.min_clearance > 0.0);
        // Sanity check of the coverage measure: one scan sees only a fraction.
        let first = run(&World::two_big_rooms(), Pose2::new(0.6, 0.6, 0.0), 1);
        assert!(
            first.coverage < 0.3,
            "first-scan coverage {}",
            first.coverage
        );
    }

    /// Timing report on a bookstore-sized world (run with `--ignored --nocapture` in release).
    #[test]
    #[ignore]
    fn perf_bookstore_sized() {
        use std::time::Instant;
        let world = World::bookstore_like();
        let h = header();
        let start = Pose2::new(1.0, 1.0, 0.3);
        let odom_from_world = start.inverse();
        let mut brain = Brain::new(BrainConfig::default());
        let mut truth = start;
        let (mut scan_t, mut scans) = (0.0f64, 0u32);
        let (mut replan_t, mut replan_max, mut replans) = (0.0f64, 0.0f64, 0u32);
        let (mut other_t, mut others) = (0.0f64, 0u32);
        let mut done = None;
        for tick in 0..6000u64 {
            let odom = odom_from_world.compose(&truth);
            let ranges = scan(&world, truth, &h);
            let t = Instant::now();
            brain.on_scan(odom, &h, &ranges);
            scan_t += t.elapsed().as_secs_f64();
            scans += 1;
            let before = brain.stats().replans;
            let t = Instant::now();
            let d = brain.decide(tick, odom, &h, &ranges, &[]);
            let e = t.elapsed().as_secs_f64();
            if brain.stats().replans > before {
                replan_t += e;
                replan_max = replan_max.max(e);
                replans += 1;
            } else {
                other_t += e;
                others += 1;
            }
            if d.done {
                done = Some(tick);
                break;
            }
            for _ in 0..10 {
                let dt = 0.02;
                truth = Pose2::new(
                    truth.x_m + d.v_mps * dt * truth.yaw_rad.cos(),
                    truth.y_m + d.v_mps * dt * truth.yaw_rad.sin(),
                    truth.yaw_rad + d.omega_rps * dt,
                );
                assert!(!world.collides(truth.x_m, truth.y_m, 0.105), "collision");
            }
        }
        let bbox = brain.map().fused_bbox().unwrap();
        eprintln!(
            "own bbox {:?} fused {:?}",
            brain.map().own().observed_bbox(),
            bbox
        );
        {
            let map = brain.map();
            let rect = bbox.expand(20);
            let cfg = brain.config().costmap;
            let t = Instant::now();
            let cm = Costmap::build(rect, &cfg, |x, y| map.fused_cell(x, y), &[]);
            let t_cm = t.elapsed();
            let t = Instant::now();
            let df = dijkstra(&cm, (20, 20), 8).unwrap();
            let t_df = t.elapsed();
            let t = Instant::now();
            let fr = find_frontiers(&cm, &df, 5);
            eprintln!(
                "components on {}x{}: costmap {:?}, dijkstra {:?}, frontiers {:?} ({})",
                rect.width(),
                rect.height(),
                t_cm,
                t_df,
                t.elapsed(),
                fr.len()
            );
        }
        eprintln!(
            "done {done:?}; explored {} cells, bbox {}x{}; integrate_scan mean {:.3} ms; \
             replan decide mean {:.2} ms max {:.2} ms ({replans}); other decide mean {:.3} ms",
            brain.map().explored_cells(),
            bbox.width(),
            bbox.height(),
            1e3 * scan_t / scans as f64,
            1e3 * replan_t / replans.max(1) as f64,
            1e3 * replan_max,
            1e3 * other_t / others.max(1) as f64,
        );
    }

    #[test]
    fn deterministic() {
        let w = World::two_big_rooms();
        let a = run(&w, Pose2::new(4.5, 0.8, 2.0), 300);
        let b = run(&w, Pose2::new(4.5, 0.8, 2.0), 300);
        assert_eq!(a.trace, b.trace);
    }

    #[test]
    fn first_scan_does_not_end_exploration() {
        let world = World::two_rooms();
        let h = header();
        let mut brain = Brain::new(BrainConfig::default());
        let start = Pose2::new(0.8, 1.5, 0.0);
        let ranges = scan(&world, start, &h);
        brain.on_scan(Pose2::IDENTITY, &h, &ranges);
        let d = brain.decide(0, Pose2::IDENTITY, &h, &ranges, &[]);
        assert!(!d.done);
        assert!(d.goal.is_some());
        // Garbage scans: still not done, the robot turns to look.
        let mut b2 = Brain::new(BrainConfig::default());
        let bad = vec![f32::NAN; 1500];
        let mut hb = h;
        hb.range_max_m = f32::NAN;
        b2.on_scan(Pose2::IDENTITY, &hb, &bad);
        let d = b2.decide(0, Pose2::IDENTITY, &hb, &bad, &[]);
        assert!(!d.done);
        assert_eq!(d.v_mps, 0.0);
        let d = b2.decide(1, Pose2::new(f64::NAN, 0.0, 0.0), &hb, &bad[..3], &[]);
        assert!(!d.done && d.v_mps == 0.0 && d.omega_rps == 0.0);
    }

    #[test]
    fn boxed_in_is_not_done() {
        // Occupied cells all round the robot: no start cell within the recovery radius.
        let mut brain = Brain::new(BrainConfig::default());
        for gx in -20i64..=20 {
            for gy in -20i64..=20 {
                brain.map_mut().own_mut().set_cell(gx, gy, 60);
            }
        }
        let h = header();
        let r = vec![f32::INFINITY; 1500];
        for tick in 0..100 {
            let yaw = tick as f64 * 0.16;
            let d = brain.decide(tick, Pose2::new(0.0, 0.0, yaw), &h, &r, &[]);
            assert!(!d.done && d.v_mps == 0.0, "tick {tick}: {d:?}");
        }
    }

    #[test]
    fn neighbour_goals_spread_choice() {
        // A 4 m long, 1 m wide corridor along x, walled at y = ±0.55 m, open (unknown)
        // at both ends.
        let mut brain = Brain::new(BrainConfig::default());
        let h = ScanHeader {
            beams: 2,
            angle_min_rad: 0.0,
            angle_increment_rad: std::f32::consts::PI,
            range_max_m: 2.0,
            ..Default::default()
        };
        for gx in -40..=40 {
            for gy in -12i64..=12 {
                let v = if gy.abs() >= 11 { 60 } else { -60 };
                brain.map_mut().own_mut().set_cell(gx, gy, v);
            }
        }
        let me = Pose2::new(0.3, 0.0, 0.0);
        let d = brain.decide(0, me, &h, &[f32::INFINITY; 2], &[]);
        let g = d.goal.unwrap();
        assert!(g.0 > 0.0, "nearest frontier is +x: {g:?}");
        let mut brain2 = brain.clone();
        brain2.goal = None;
        let n = [NeighbourView {
            id: 7,
            pose: None,
            goal: Some((2.0, 0.0)),
        }];
        let d = brain2.decide(100, me, &h, &[f32::INFINITY; 2], &n);
        let g = d.goal.unwrap();
        assert!(g.0 < 0.0, "neighbour takes +x, so go -x: {g:?}");
    }
}
