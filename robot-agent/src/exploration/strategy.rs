//! The one entry point every exploration strategy implements (`--strategy`).
//!
//! At each replan the brain builds what all strategies share — the costmap, one Dijkstra
//! distance field from the robot, the frontier clusters and, per cluster, its nearest
//! reachable non-blacklisted cell with the nearest-frontier score — and hands it to the
//! strategy as a [`PlanContext`]. The strategy returns the goal cell ([`GoalChoice`]); the
//! brain plans the path, follows it and decides "done". Adding a strategy is one new file
//! with a [`GoalStrategy`] and one arm in [`make_strategy`].

use ipc_types::config::Strategy;
use ipc_types::frames::Pose2;
use ipc_types::tiles::CELL_M;
use serde::Serialize;

use super::blacklist::Blacklist;
use super::frontier::FrontierCluster;
use super::unobservable::{LookConfig, LookCounter};
use crate::mapping::{CellRect, TeamMap};
use crate::planning::{Costmap, DistanceField};

/// What the brain knows about a neighbour, in MY odom frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeighbourView {
    /// Robot id.
    pub id: u32,
    /// Its pose, if known.
    pub pose: Option<Pose2>,
    /// Its announced goal, if any.
    pub goal: Option<(f64, f64)>,
    /// Ticks since it was last heard from (its pose and goal are that old).
    pub age_ticks: u64,
}

/// The known, finite positions `(x, y)` of `neighbours` (MY odom frame), in order.
pub fn positions(neighbours: &[NeighbourView]) -> impl Iterator<Item = (f64, f64)> + '_ {
    neighbours
        .iter()
        .filter_map(|n| n.pose)
        .filter(|p| p.is_finite())
        .map(|p| (p.x_m, p.y_m))
}

/// One eligible frontier cluster: its goal cell (the nearest reachable, non-blacklisted
/// member) and its nearest-frontier score (lower is better).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Index into [`PlanContext::clusters`].
    pub cluster: usize,
    /// Goal cell (global cell coordinates of the own map).
    pub cell: (i64, i64),
    /// Path length to the goal cell (cells).
    pub dist_cells: f32,
    /// `path − gain·√size` (+ neighbour penalty, − hysteresis), in metres.
    pub score: f64,
    /// Its size term `gain_weight·√size·CELL_M` (m).
    pub gain_m: f64,
    /// Neighbour penalty minus hysteresis bonus (m).
    pub penalty_m: f64,
}

impl Candidate {
    /// The nearest-frontier terms of this candidate.
    pub fn terms(&self) -> GoalTerms {
        GoalTerms {
            path_m: Some(self.dist_cells as f64 * CELL_M),
            gain: Some(self.gain_m),
            overlap: Some(self.penalty_m),
            utility: Some(-self.score),
        }
    }
}

/// The terms a goal was chosen by (each strategy's own units; `None` where a strategy has
/// no such term). `utility` is "higher is better" for every strategy (nearest-frontier:
/// minus its score).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct GoalTerms {
    /// Path length from the robot (m).
    pub path_m: Option<f64>,
    /// Information gain (nearest-frontier: m of size bonus; seal: GP variance × m²; rrt:
    /// unknown m² around the point).
    pub gain: Option<f64>,
    /// Coordination term (nearest-frontier: neighbour penalty − hysteresis, m; seal: overlap
    /// with the neighbours' goals).
    pub overlap: Option<f64>,
    pub utility: Option<f64>,
}

/// Where a goal came from (for the decision log and the report).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GoalSource {
    /// The nearest-frontier rule (the strategy's own rule, or seal where the hull predicts
    /// nothing).
    Frontier,
    /// A predicted region of Algorithm 2 (`seal`).
    Region,
    /// The RRT market (`rrt`).
    Market,
    /// The strategy's own rule found nothing (no bid, nothing in the own Voronoi cell) and
    /// the nearest-frontier choice was taken instead.
    Fallback,
}

impl GoalSource {
    /// Stable lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            GoalSource::Frontier => "frontier",
            GoalSource::Region => "region",
            GoalSource::Market => "market",
            GoalSource::Fallback => "fallback",
        }
    }
}

/// Why a goal or frontier was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DropReason {
    /// No progress towards the goal for `no_progress_ticks`: blacklisted.
    NoProgress,
    /// Reached and looked at: its neighbourhood is blacklisted so it cannot trap the robot.
    Reached,
    /// The planner found no path to the chosen cell: blacklisted.
    NoPath,
    /// A frontier cluster smaller than `min_frontier_cells`.
    TooSmall,
    /// A frontier no path reaches, even with the body's bare radius as clearance.
    Unreachable,
    /// The unknown behind the frontier is an enclosed pocket smaller than
    /// `pocket_min_cells` (the inside of an obstacle, a wall's unseen depth): see
    /// [`super::frontier::opens_onto_unknown`].
    Enclosed,
    /// Every reachable cell of the frontier is blacklisted.
    Blacklisted,
    /// The strategy predicts nothing worth seeing behind it (`seal`: the unknown side is
    /// predicted occupied — unseen wall depth, shelf interiors).
    PredictedOccupied,
    /// The lidar safety stop held the robot at the same spot through repeated recoveries
    /// (back off, turn, replan): the goal is given up and blacklisted.
    Wedged,
    /// Frontier cells the robot looked at from close range, in view and in line of sight,
    /// several times without them clearing (under or between shelves, seen through a
    /// gap): they cannot be observed and no longer count.
    Unobservable,
    /// Found while done, not yet resumed for: a done robot resumes only when consecutive
    /// re-checks find the same goal area (`count`: re-checks so far).
    ResumePending,
    /// Every frontier left is the announced goal of a teammate that wins it in this robot's
    /// auction (`seal`): the robot holds its position — not done — instead of doubling the
    /// teammate's trip, and goes again when a frontier is free.
    Taken,
}

/// A strategy's answer at one replan: the goal, and the candidates it refused and why.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StrategyAnswer {
    pub goal: Option<GoalChoice>,
    /// (candidate index, reason) of candidates the strategy will not go to.
    pub dropped: Vec<(usize, DropReason)>,
    /// With no goal: hold position and re-check at the periodic replans, not "done"
    /// (teammates are on their way to every frontier left).
    pub hold: bool,
}

impl From<Option<GoalChoice>> for StrategyAnswer {
    fn from(goal: Option<GoalChoice>) -> Self {
        StrategyAnswer {
            goal,
            dropped: Vec::new(),
            hold: false,
        }
    }
}

/// Which way to face once at the goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LookAt {
    /// Along the outward normal of this cluster (towards its unknown side).
    ClusterNormal(usize),
    /// This yaw (rad, odom frame).
    Yaw(f64),
}

/// A strategy's goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalChoice {
    /// Goal cell; must be reachable in [`PlanContext::dist`].
    pub cell: (i64, i64),
    pub look: LookAt,
    pub source: GoalSource,
    pub terms: GoalTerms,
}

/// Everything a strategy may read at a replan (all in the own odom frame).
#[derive(Debug)]
pub struct PlanContext<'a> {
    pub tick: u64,
    pub pose: Pose2,
    /// The planning window (the costmap's rectangle).
    pub rect: CellRect,
    /// The fused team map.
    pub map: &'a TeamMap,
    pub costmap: &'a Costmap,
    /// Dijkstra distances from the robot's cell.
    pub dist: &'a DistanceField,
    pub clusters: &'a [FrontierCluster],
    /// The eligible clusters, in cluster order.
    pub candidates: &'a [Candidate],
    /// Neighbours heard from recently (the brain's `view_max_age_ticks`).
    pub neighbours: &'a [NeighbourView],
    /// Every teammate heard from at all lately (`team_max_age_ticks`): older positions, but
    /// their announced goals still say where they are heading.
    pub team: &'a [NeighbourView],
    pub blacklist: &'a Blacklist,
    /// Frontier cells found unobservable (see [`super::unobservable`]).
    pub looks: &'a LookCounter,
    pub look_cfg: &'a LookConfig,
    /// The goal being pursued before this replan.
    pub current_goal: Option<(f64, f64)>,
    /// SEAL's region prediction, when the replan computed it beside the planning
    /// ([`super::pending`]; a strategy checks that it covers its window).
    pub prediction: Option<&'a dyn super::pending::PredictionSource>,
}

impl PlanContext<'_> {
    /// The nearest-frontier choice: the lowest score, ties broken by (gy, gx), first wins.
    pub fn best_candidate(&self) -> Option<&Candidate> {
        best_of(self.candidates.iter())
    }

    /// The nearest-frontier choice as a goal.
    pub fn nearest_frontier(&self, source: GoalSource) -> Option<GoalChoice> {
        self.best_candidate().map(|c| GoalChoice {
            cell: c.cell,
            look: LookAt::ClusterNormal(c.cluster),
            source,
            terms: c.terms(),
        })
    }

    /// Positions of the neighbours and their announced goals (finite ones).
    pub fn neighbour_points(&self) -> Vec<(f64, f64)> {
        self.neighbours
            .iter()
            .flat_map(|n| [n.pose.map(|p| (p.x_m, p.y_m)), n.goal])
            .flatten()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect()
    }

    /// Whether a point (odom frame, m) is blacklisted now, or next to a frontier cell
    /// found unobservable.
    pub fn blacklisted(&self, p: (f64, f64)) -> bool {
        self.blacklist.contains(p, self.tick) || self.looks.near_unobservable(p, self.look_cfg)
    }

    /// Path length (m) from the robot to a cell, if reachable.
    pub fn path_m(&self, cell: (i64, i64)) -> Option<f64> {
        self.dist
            .distance(cell.0, cell.1)
            .filter(|d| d.is_finite())
            .map(|d| d as f64 * CELL_M)
    }
}

/// The candidate with the lowest (score, gy, gx); the first of equal keys wins.
pub fn best_of<'c>(candidates: impl Iterator<Item = &'c Candidate>) -> Option<&'c Candidate> {
    let mut best: Option<&Candidate> = None;
    for c in candidates {
        let key = (c.score, c.cell.1, c.cell.0);
        if best.is_none_or(|b| key < (b.score, b.cell.1, b.cell.0)) {
            best = Some(c);
        }
    }
    best
}

/// A goal-choice rule. Called at every replan that found at least one eligible frontier
/// cluster; no goal means "nothing worth going to" (the brain then tries the tight costmap,
/// and declares done when that gives nothing either).
pub trait GoalStrategy: std::fmt::Debug + Send {
    /// The goal for this replan, and the candidates refused.
    fn choose(&mut self, ctx: &PlanContext<'_>) -> StrategyAnswer;

    /// Whether commands pass the barrier-certificate filter (SEAL's navigation, §6.7).
    fn barrier_filter(&self) -> bool {
        false
    }

    /// The prediction parameters, for a strategy that predicts regions (`seal`): the
    /// replan then starts the prediction beside its planning ([`super::pending`]).
    fn hull_config(&self) -> Option<super::hull::HullConfig> {
        None
    }

    /// The last Algorithm 2 prediction, for debug pictures (`seal` only).
    fn hull(&self) -> Option<&super::hull::HullPrediction> {
        None
    }

    /// A copy of this strategy with its state (the brain is `Clone`).
    fn clone_box(&self) -> Box<dyn GoalStrategy>;
}

impl Clone for Box<dyn GoalStrategy> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// Parameters the strategies take from the brain's configuration.
#[derive(Debug, Clone, Copy)]
pub struct StrategyParams {
    /// Seed of the RRT trees.
    pub rrt_seed: u64,
    pub rrt: super::rrt::RrtConfig,
    pub hull: super::hull::HullConfig,
    pub seal: super::seal::SealConfig,
}

/// The strategy named on the command line.
pub fn make_strategy(kind: Strategy, p: &StrategyParams) -> Box<dyn GoalStrategy> {
    match kind {
        Strategy::NearestFrontier => Box::new(super::frontier::NearestFrontier),
        Strategy::Voronoi => Box::new(super::voronoi::VoronoiCells),
        Strategy::Rrt => Box::new(super::rrt::RrtMarket::new(p.rrt, p.rrt_seed)),
        Strategy::Seal => Box::new(super::seal::SealRegions::new(p.hull, p.seal)),
        Strategy::Mmpf => Box::new(super::mmpf::Mmpf::default()),
        Strategy::Utility => Box::new(super::utility::CostUtility::default()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cand(cluster: usize, cell: (i64, i64), score: f64) -> Candidate {
        Candidate {
            cluster,
            cell,
            dist_cells: 0.0,
            score,
            gain_m: 0.0,
            penalty_m: 0.0,
        }
    }

    #[test]
    fn best_is_lowest_score_then_row_then_column_first_wins() {
        let cs = [
            cand(0, (5, 2), 1.0),
            cand(1, (3, 2), 1.0),
            cand(2, (9, 1), 1.0),
            cand(3, (9, 1), 1.0),
            cand(4, (0, 0), 2.0),
        ];
        assert_eq!(best_of(cs.iter()).map(|c| c.cluster), Some(2));
        assert_eq!(best_of(cs[..2].iter()).map(|c| c.cluster), Some(1));
        assert!(best_of([].iter()).is_none());
    }
}
