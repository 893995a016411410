//! Grid planning on the fused map: an inflated costmap and a Dijkstra distance field
//! (DESIGN §6.7, baseline navigation).

pub mod costmap;
pub mod dijkstra;

pub use costmap::{CellClass, Costmap, CostmapConfig};
pub use dijkstra::{dijkstra, DistanceField};
