//! Exploration goals: frontier clusters, and one goal strategy per `--strategy` behind
//! [`strategy::GoalStrategy`] — nearest-frontier (explore_lite style, `frontier`), RRT
//! frontier detection with market assignment (`rrt`), Voronoi-cell frontiers (`voronoi`),
//! the multi-robot potential field (`mmpf`), coordinated cost-utility frontiers
//! (`utility`) and SEAL's hull goals (Algorithm 2: `hull` predicts, `seal` chooses).

pub mod blacklist;
pub mod frontier;
pub mod hull;
pub mod mmpf;
pub mod pending;
pub mod rrt;
pub mod seal;
pub mod strategy;
pub mod unobservable;
pub mod utility;
pub mod voronoi;

pub use blacklist::Blacklist;
pub use frontier::{find_frontiers, FrontierCluster};
pub use strategy::{make_strategy, GoalChoice, GoalSource, GoalStrategy, NeighbourView};
pub use unobservable::{LookConfig, LookCounter};

/// The 8-neighbourhood of a grid cell, 4-neighbours first (frontier clustering, hull regions).
pub(crate) const N8: [(i64, i64); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (-1, 1),
    (1, -1),
    (-1, -1),
];
