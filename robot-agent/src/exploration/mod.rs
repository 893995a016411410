//! Frontier detection for the nearest-frontier baseline (explore_lite style).

pub mod frontier;

pub use frontier::{find_frontiers, FrontierCluster};
pub mod hull;
pub mod rrt;
pub mod voronoi;
