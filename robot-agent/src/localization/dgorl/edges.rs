//! Range edges: the window of RSSI edges between the two trajectories (ordering, window,
//! spatial thinning) and their solver form ([`Obs`]).

use ipc_types::frames::Pose2;

use super::Dgorl;

/// One RSSI range edge between our trajectory and the neighbour's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeEdge {
    /// Control tick of the measurement (the window is counted in ticks).
    pub tick: u64,
    /// Our pose at `tick`, in `odom_i`.
    pub own: Pose2,
    /// The neighbour's pose at `tick`, in `odom_j`.
    pub peer: Pose2,
    /// The RSSI we measured from the neighbour.
    pub rssi_dbm: f64,
    /// Walls between the robots if the caller knows them (used when `solve` gets no walls
    /// closure; a closure replaces it).
    pub walls: f64,
}

/// One edge, prepared for the solver.
#[derive(Clone, Copy, Debug)]
pub(super) struct Obs {
    pub(super) ox: f64,
    pub(super) oy: f64,
    pub(super) px: f64,
    pub(super) py: f64,
    pub(super) rssi: f64,
    pub(super) walls: f64,
}

impl Dgorl {
    /// Adds an edge. Returns false for a non-finite edge (or negative walls; counted in
    /// [`Self::rejected`]) and for an edge older than the window (not counted). Edges are kept
    /// sorted by tick; those older than the newest edge by more than `window_ticks` are dropped,
    /// then the window is thinned to `max_edges`.
    pub fn add_edge(&mut self, e: RangeEdge) -> bool {
        let finite = e.own.is_finite()
            && e.peer.is_finite()
            && e.rssi_dbm.is_finite()
            && e.walls.is_finite()
            && e.walls >= 0.0;
        if !finite {
            self.rejected += 1;
            return false;
        }
        let newest = self.newest_tick.map_or(e.tick, |t| t.max(e.tick));
        let window = self.cfg.window_ticks;
        if newest - e.tick > window {
            return false;
        }
        self.newest_tick = Some(newest);
        let at = self.edges.partition_point(|x| x.tick <= e.tick);
        self.edges.insert(at, e);
        let cut = self.edges.partition_point(|x| newest - x.tick > window);
        self.edges.drain(..cut);
        let cap = self.cfg.max_edges.max(1);
        while self.edges.len() > cap {
            self.drop_one();
        }
        true
    }

    /// Removes one edge: the interior edge whose geometry is closest to a neighbouring edge's
    /// (if thinning), else the oldest.
    fn drop_one(&mut self) {
        let n = self.edges.len();
        if !self.cfg.thin_spatially || n < 3 {
            self.edges.remove(0);
            return;
        }
        let step = |a: &RangeEdge, b: &RangeEdge| {
            (a.own.x_m - b.own.x_m).hypot(a.own.y_m - b.own.y_m)
                + (a.peer.x_m - b.peer.x_m).hypot(a.peer.y_m - b.peer.y_m)
        };
        let mut best = (f64::INFINITY, 1);
        let mut prev = step(&self.edges[0], &self.edges[1]);
        for i in 1..n - 1 {
            let next = step(&self.edges[i], &self.edges[i + 1]);
            let score = prev.min(next);
            if score < best.0 {
                best = (score, i);
            }
            prev = next;
        }
        self.edges.remove(best.1);
    }

    pub fn edge_count(&self) -> usize {
        self.edges.len()
    }

    /// The window's edges, oldest first.
    pub fn edges(&self) -> &[RangeEdge] {
        &self.edges
    }

    /// Non-finite edges refused since construction (kept across [`Self::clear`]).
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    pub(super) fn observations(&self) -> Vec<Obs> {
        self.edges
            .iter()
            .map(|e| Obs {
                ox: e.own.x_m,
                oy: e.own.y_m,
                px: e.peer.x_m,
                py: e.peer.y_m,
                rssi: e.rssi_dbm,
                walls: e.walls,
            })
            .collect()
    }

    /// Centroid of the neighbour's window positions (odom_j): the point hypotheses are compared at.
    pub(super) fn reference(obs: &[Obs]) -> (f64, f64) {
        let n = obs.len().max(1) as f64;
        let (sx, sy) = obs.iter().fold((0.0, 0.0), |a, o| (a.0 + o.px, a.1 + o.py));
        (sx / n, sy / n)
    }
}
