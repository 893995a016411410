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

mod events;
mod known;
mod live;
mod looks;
mod replan;
mod stuck;
mod wedge;

pub use events::{BrainEvent, DropReason, RecoveryKind, ReplanReason};
pub use live::{LiveConfig, LiveObstacles};

use ipc_types::config::{Mapping, RobotConfig, Strategy};
use ipc_types::frames::{normalize_angle, Pose2};
use ipc_types::scan::Scan;

use crate::control::follower::rotate_towards;
use crate::control::unstick::{Unstick, UnstickConfig};
use crate::control::{FollowerConfig, PathFollower, SafetyConfig, SafetyFilter};
use crate::exploration::strategy::StrategyParams;
use crate::exploration::{
    make_strategy, Blacklist, GoalSource, GoalStrategy, LookConfig, LookCounter,
};
use crate::mapping::{FusionConfig, GpConfig, GpMap, LogOddsMap, TeamMap};
use crate::planning::CostmapConfig;
use crate::timing::rescale_ticks;
pub use stuck::StuckConfig;
use stuck::StuckWatch;

pub use crate::exploration::NeighbourView;

/// Brain parameters (all with documented defaults). Durations are in control ticks of
/// the default 5 Hz; [`BrainConfig::with_control_period`] rescales them for another period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrainConfig {
    /// The body (radius and velocity limits). Default [`RobotConfig::default`].
    pub robot: RobotConfig,
    /// Side of the own map square (m). Default 64.
    pub extent_m: f64,
    /// Map representation: the GP exploration map (default, SEAL's) or log-odds. Frontiers,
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
    /// Offset of the periodic replans within the period (the agent uses the robot id).
    pub replan_phase: u32,
    /// Goal choice (`--strategy`). Default seal (SEAL's Algorithm 2).
    pub strategy: Strategy,
    /// Seed of the RRT strategy's trees (the agent uses the robot id).
    pub rrt_seed: u64,
    pub rrt: crate::exploration::rrt::RrtConfig,
    /// Planner cost of unknown cells relative to free ones. Default 4.
    pub unknown_cost: f64,
    /// Frontier clusters smaller than this are ignored. Default 12 (0.6 m of frontier): on the
    /// bookstore, smaller slivers between shelf speckles cost minutes of wandering for a
    /// fraction of a percent of area (seeds 1–4: mapping time 301–467 s with 12 against
    /// 364–571 s with 5, explored 95.8–98.9 %).
    pub min_frontier_cells: usize,
    /// A frontier counts only when the unknown behind it holds at least this many cells or
    /// is unbounded ([`crate::exploration::frontier::opens_onto_unknown`]). Default 100
    /// (0.25 m²: an enclosed pocket can hide no more floor than that, 0.05 % of a 25 m
    /// building, and the pockets left at the end of a run are almost all obstacle
    /// interiors); 0 turns the test off. Not tuned.
    pub pocket_min_cells: usize,
    /// Whether a cell once known stays known for the frontier rule (`brain/known.rs`).
    /// Default on.
    pub known_memory: bool,
    /// The cluster of the goal being pursued stays eligible down to this size (cells), so
    /// a frontier that shrinks as the robot comes near is finished, not abandoned for a
    /// far one (see `committed_or_large` in `brain/replan.rs`). Default 3: not tuned, the
    /// smallest cluster that still has a direction.
    pub commit_min_cells: usize,
    /// A cluster counts as the goal's when a member lies within this of the goal (m).
    /// Default 0.5 (the hysteresis radius).
    pub commit_radius_m: f64,
    /// Distance at which a goal counts as reached (m). Default 0.25.
    pub goal_reached_m: f64,
    /// Weight of the cluster size term (m per √cell·cell). Default 1.0.
    pub gain_weight: f64,
    /// Goals within this distance of a neighbour's pose or goal are penalised (m). Default 1.5.
    pub neighbour_radius_m: f64,
    /// The penalty (m of path). Default 3.0.
    pub neighbour_penalty_m: f64,
    /// A teammate's body is impassable to the planner when it is within this distance
    /// (m) or announces no goal (standing still: done, holding); a teammate farther away
    /// that is on its way somewhere will have moved on by the time the robot gets there,
    /// so its body only costs [`Self::moving_body_cost_m`] to cross. Default infinite
    /// (every body impassable; 2 m was tried on three tuning worlds: one better, one worse,
    /// one the same).
    pub moving_body_lethal_within_m: f64,
    /// The path cost of crossing a moving teammate's body (m). Default 10 (a detour
    /// longer than that is worse than following the teammate down a corridor).
    pub moving_body_cost_m: f64,
    /// A failed goal takes the cells of its frontier within this distance along into the
    /// blacklist (m). Default 1.0 (not tuned: the width of a doorway and its frame).
    pub failure_spread_m: f64,
    /// Bonus for keeping the current goal (m of path). Default 0.5.
    pub hysteresis_m: f64,
    /// A goal with no progress for this many ticks is blacklisted. Default 50 (10 s).
    pub no_progress_ticks: u32,
    /// How long a blacklisted goal stays excluded (ticks). Default 300 (60 s).
    pub blacklist_ticks: u32,
    /// Frontier cells within this distance of a blacklisted goal are excluded (m). Default 0.4.
    pub blacklist_radius_m: f64,
    /// A neighbour's body is an obstacle (costmap, barrier) while its pose is at most this
    /// old (ticks). Default 5 (1 s): an older pose is not where the robot is, and a stale
    /// disc in a doorway closes it for nothing.
    pub body_max_age_ticks: u64,
    /// Neighbours heard within this many ticks take part in goal choice (penalties,
    /// Voronoi cells, potentials). Default 50 (10 s).
    pub view_max_age_ticks: u64,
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
    /// When no frontier is eligible on the costmap, the replan tries once more with the
    /// lethal zone shrunk to the body radius plus this margin (m), so a narrow doorway the
    /// usual clearance closes is still explored before "done". Default 0 (the bare radius;
    /// the safety and barrier filters still act on the real scan).
    pub tight_lethal_margin_m: f64,
    /// The tight attempt plans through teammates' bodies (a teammate in a doorway must not
    /// make the room behind it look unreachable). Default true.
    pub tight_ignores_neighbours: bool,
    /// A done robot resumes only when this many re-checks in a row (one replan period
    /// apart) found a goal in the same area. Default 2 (not tuned; 1 resumes at once).
    pub resume_confirmations: u32,
    /// While done, re-check for frontiers only every replan period (a done robot otherwise
    /// replans every tick). Default true.
    pub done_recheck_periodic: bool,
    /// Path follower parameters.
    pub follower: FollowerConfig,
    /// Safety filter parameters.
    pub safety: SafetyConfig,
    /// Algorithm 2 parameters (`--strategy seal`).
    pub hull: crate::exploration::hull::HullConfig,
    /// Goal gain and team auction (`--strategy seal`).
    pub seal: crate::exploration::seal::SealConfig,
    /// Barrier-certificate filter (`--strategy seal`).
    pub cbf: crate::control::cbf::CbfConfig,
    /// When a robot that has a goal counts as stuck, and its recovery window.
    pub stuck: StuckConfig,
    /// When the lidar safety stop has wedged a robot, and how it backs off and turns.
    pub unstick: UnstickConfig,
    /// When a frontier cell looked at from close range counts as unobservable.
    pub looks: LookConfig,
    /// The live obstacle layer: the own lidar's recent returns are walls in the costmap.
    pub live: LiveConfig,
}

impl Default for BrainConfig {
    fn default() -> Self {
        Self {
            robot: RobotConfig::default(),
            extent_m: crate::mapping::logodds::DEFAULT_EXTENT_M,
            mapping: Mapping::Gp,
            gp: GpConfig::default(),
            fusion: FusionConfig::default(),
            replan_period_ticks: 15,
            replan_phase: 0,
            strategy: Strategy::Seal,
            rrt_seed: 0,
            rrt: crate::exploration::rrt::RrtConfig::default(),
            unknown_cost: 4.0,
            min_frontier_cells: 12,
            pocket_min_cells: 100,
            known_memory: true,
            commit_min_cells: 3,
            commit_radius_m: 0.5,
            goal_reached_m: 0.25,
            gain_weight: 1.0,
            neighbour_radius_m: 1.5,
            neighbour_penalty_m: 3.0,
            moving_body_lethal_within_m: f64::INFINITY,
            moving_body_cost_m: 10.0,
            hysteresis_m: 0.5,
            failure_spread_m: 1.0,
            no_progress_ticks: 50,
            blacklist_ticks: 300,
            blacklist_radius_m: 0.4,
            body_max_age_ticks: 5,
            view_max_age_ticks: 50,
            blocked_replan_ticks: 3,
            look_tolerance_rad: 0.5,
            recovery_radius_cells: 8,
            costmap: CostmapConfig::default(),
            tight_lethal_margin_m: 0.0,
            tight_ignores_neighbours: true,
            done_recheck_periodic: true,
            resume_confirmations: 2,
            follower: FollowerConfig::default(),
            safety: SafetyConfig::default(),
            hull: crate::exploration::hull::HullConfig::default(),
            seal: crate::exploration::seal::SealConfig::default(),
            cbf: crate::control::cbf::CbfConfig::default(),
            stuck: StuckConfig::default(),
            unstick: UnstickConfig::default(),
            looks: LookConfig::default(),
            live: LiveConfig::default(),
        }
    }
}

impl BrainConfig {
    /// The tick-valued durations rescaled from the default 5 Hz to a control
    /// period of `period_s` (same durations in seconds; unchanged at 0.2 s).
    pub fn with_control_period(self, period_s: f64) -> Self {
        let scale = |ticks: u32| rescale_ticks(ticks as u64, period_s) as u32;
        Self {
            replan_period_ticks: scale(self.replan_period_ticks),
            no_progress_ticks: scale(self.no_progress_ticks),
            blacklist_ticks: scale(self.blacklist_ticks),
            body_max_age_ticks: rescale_ticks(self.body_max_age_ticks, period_s),
            view_max_age_ticks: rescale_ticks(self.view_max_age_ticks, period_s),
            stuck: StuckConfig {
                stuck_ticks: scale(self.stuck.stuck_ticks),
                recovery_ticks: scale(self.stuck.recovery_ticks),
                ..self.stuck
            },
            unstick: UnstickConfig {
                blocked_ticks: scale(self.unstick.blocked_ticks),
                backoff_ticks: scale(self.unstick.backoff_ticks),
                turn_ticks: scale(self.unstick.turn_ticks),
                ..self.unstick
            },
            looks: LookConfig {
                min_interval_ticks: rescale_ticks(self.looks.min_interval_ticks, period_s),
                ..self.looks
            },
            live: LiveConfig {
                memory_ticks: rescale_ticks(self.live.memory_ticks, period_s),
                ..self.live
            },
            ..self
        }
    }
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
