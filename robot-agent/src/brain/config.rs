//! The brain's parameters ([`BrainConfig`]), their defaults and their rescaling to another
//! control period.

use ipc_types::config::{Mapping, RobotConfig, Strategy};

use super::{LiveConfig, StuckConfig};
use crate::control::unstick::UnstickConfig;
use crate::control::{FollowerConfig, SafetyConfig};
use crate::exploration::LookConfig;
use crate::mapping::{FusionConfig, GpConfig};
use crate::planning::CostmapConfig;
use crate::timing::rescale_ticks;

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
