//! Localization without global positions (DESIGN §6.4–6.5, paper §V-B–C).
//!
//! * [`pf`]: the own pose — a particle filter over the robot's pose, propagated with the
//!   odometry α-model and weighted by the lidar likelihood against the own map belief
//!   ([`field`] builds the likelihood field); the map is integrated at the posterior.
//! * [`dgorl`]: relative localization — RSSI range edges between the own and a neighbour's
//!   trajectory, `odom_i_from_odom_j` by robust Levenberg–Marquardt from several
//!   hypotheses, each with a belief.
//! * [`mapmatch`]: the map coupling — correlative matching of a neighbour's map against the
//!   own map around a hypothesis.

pub mod dgorl;
pub mod field;
pub mod graph;
pub mod manager;
pub mod mapmatch;
pub mod pf;

use ipc_types::tiles::TileStore;

use crate::mapping::{OwnMap, TeamMap};

/// Read access to an i8 occupancy view (the convention of the shared tiles): `0` unknown,
/// `q ≥ LOGODDS_OCCUPIED_Q` (10) occupied, `q < 0` free, `0 < q < 10` uncertain.
pub trait OccupancyView {
    /// Value of a global cell index (`floor(x / CELL_M)`) of the view's frame.
    fn cell(&self, gx: i64, gy: i64) -> i8;
}

impl OccupancyView for OwnMap {
    fn cell(&self, gx: i64, gy: i64) -> i8 {
        OwnMap::cell(self, gx, gy)
    }
}

impl OccupancyView for TileStore {
    fn cell(&self, gx: i64, gy: i64) -> i8 {
        TileStore::cell(self, gx, gy)
    }
}

/// The fused team view (as of its last refresh).
impl OccupancyView for TeamMap {
    fn cell(&self, gx: i64, gy: i64) -> i8 {
        self.fused_cell(gx, gy)
    }
}

impl<F: Fn(i64, i64) -> i8> OccupancyView for F {
    fn cell(&self, gx: i64, gy: i64) -> i8 {
        self(gx, gy)
    }
}
