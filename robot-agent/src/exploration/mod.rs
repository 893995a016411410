//! Exploration goals: frontier clusters (the nearest-frontier baseline, explore_lite style),
//! RRT frontier detection, Voronoi-cell frontiers and SEAL's hull goals (Algorithm 2).

pub mod frontier;

pub use frontier::{find_frontiers, FrontierCluster};
pub mod hull;
pub mod rrt;
pub mod voronoi;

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
