//! What the brain decided and why, for the agent's decision log (`logs/decisions-<i>.jsonl`,
//! one JSON object a line): every goal it picks with its source and utility terms and the
//! reason of the replan, every goal or frontier it drops with the reason and position, and
//! the moment it declares exploration done with what frontiers were left and why they did
//! not count; every loop closure of the own pose graph, accepted or refused, with its
//! key frames, score and correction; and every neighbour's frame distrusted or taken
//! through a teammate, with the frame. Positions are in the agent's own `odom` frame.

use serde::Serialize;

pub use crate::exploration::strategy::DropReason;
use crate::exploration::strategy::GoalTerms;
use crate::exploration::GoalSource;
pub use crate::localization::graph::ClosureEvent;
pub use crate::localization::manager::consistency::FrameEvent;

/// Why a replan ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReplanReason {
    /// The first replan.
    Start,
    /// No goal (the last one was reached, dropped or never found).
    NoGoal,
    /// The periodic replan.
    Periodic,
    /// The goal was reached and faced.
    GoalReached,
    /// The safety filter blocked forward motion for several ticks.
    Blocked,
    /// The previous replan could not plan at all (off the grid, boxed in).
    NoPlan,
    /// A safety-stop recovery (back off, turn) has just ended.
    Recovered,
}

/// What a recovery does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RecoveryKind {
    /// The body stayed put with a goal: for `ticks` the barrier ignores the walls' scan
    /// points (neighbours and the lidar safety filter still apply).
    Barrier,
    /// The lidar safety stop held a robot with a goal in place: it backs off along its own
    /// trail (rear-checked against the trail, its map and its teammates), turns to the
    /// freest heading the scan shows, and replans.
    BackOff,
}

/// One entry of the decision log.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "kebab-case")]
pub enum BrainEvent {
    /// A goal was picked.
    Goal {
        tick: u64,
        x_m: f64,
        y_m: f64,
        source: GoalSource,
        reason: ReplanReason,
        /// The same goal area as before (the progress clock keeps running).
        kept: bool,
        /// Found only on the costmap inflated by the bare body radius (a narrow passage).
        tight: bool,
        /// Eligible frontier clusters at this replan.
        frontiers: usize,
        terms: GoalTerms,
    },
    /// A goal or a frontier was dropped.
    Drop {
        tick: u64,
        x_m: f64,
        y_m: f64,
        reason: DropReason,
        /// Frontier cells (frontier drops) or blacklist strikes (goal drops).
        count: usize,
    },
    /// Exploration declared done: no eligible reachable frontier is left.
    Done {
        tick: u64,
        /// Frontier clusters left on the map, each dropped for a reason logged with it.
        frontiers_left: usize,
    },
    /// Frontiers appeared again after "done" (a neighbour's map, a changed map).
    Resumed { tick: u64 },
    /// A stuck robot's recovery (see [`RecoveryKind`]); `ticks`: the barrier window
    /// (barrier) or the longest back-off (back-off); `attempt`: recoveries at this spot
    /// (back-off; 1 for barrier windows).
    Recovery {
        tick: u64,
        x_m: f64,
        y_m: f64,
        kind: RecoveryKind,
        ticks: u32,
        attempt: u32,
    },
    /// A loop-closure attempt of the own pose graph that found a candidate: accepted (with
    /// its correction) or refused (with the gate or χ² test that refused it). Written by
    /// the localization, logged here so every decision of the agent is in one file.
    LoopClosure(ClosureEvent),
    /// A neighbour's frame distrusted or taken through a teammate (see
    /// [`FrameEvent`]). Written by the localization, like the loop closures.
    Frame(FrameEvent),
}
