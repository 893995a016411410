//! DGORL — relative localization from RSSI range edges (DESIGN §6.4, paper §V-B).
//!
//! Robot `i` (us) estimates `T = odom_i_from_odom_j`, the rigid 2-D transform that places a
//! neighbour's odometry frame in ours. Its evidence are *range edges*: at tick `t` we know
//! our own pose `p_i(t)` (in `odom_i`), the neighbour's pose `p_j(t)` (in `odom_j`, shared
//! by the neighbour) and the RSSI `s(t)` we measured from `j`. With the log-distance model
//!
//! ```text
//! s = P0 − 10·n·log10(max(d, 0.1)) − W·walls + ε,    d = ‖pos p_i(t) − T·pos p_j(t)‖
//! ```
//!
//! every edge is one scalar residual `r = (s − ŝ(d(T), walls)) / σ` and `T` is the robust
//! least-squares fit over the edges of a time window (the pose graph of the robot and one
//! neighbour, the range edges between the two trajectories).
//!
//! A single RSSI edge constrains nothing but a circle and even a whole window of edges can be
//! ambiguous (straight trajectories cannot tell a transform from its mirror image), so
//! [`Dgorl::solve`] keeps several hypotheses — the "expanded graph" of the paper:
//!
//! 1. **Coarse multi-start.** `init_rotations × init_bearings` starts place the neighbour's
//!    first-edge position at the RSSI range (median of the first few edges) from our first-edge
//!    position, under every rotation; each runs robust Levenberg–Marquardt on an evenly spaced
//!    subsample of at most `coarse_max_edges` edges with the edges' own wall counts. The
//!    converged solutions are clustered and the `coarse_keep` cheapest cluster representatives
//!    survive.
//! 2. **Refinement.** The current hypotheses (warm starts), the caller's `extra_inits` and the
//!    coarse survivors run LM on all edges. With a walls closure (map coupling) the wall count
//!    of every edge is re-evaluated at the candidate's estimate between LM rounds (walls are
//!    piecewise constant in `T`, so LM runs with them fixed) until they stop changing. As the
//!    cost then has steps, fixed-wall rounds can settle next to the best wall cell; a small
//!    pattern search (10 restarts `wall_search_m` / `wall_search_rad` away) around every
//!    relevant solution crosses them. The closure is memoised per edge on a 5 cm grid of the
//!    placed neighbour position within a solve.
//! 3. **Hypotheses.** The refined solutions are clustered again; the best `max_hypotheses`
//!    by belief are kept, each with the covariance `s²·(JᵀWJ)⁻¹` and the belief
//!    `bel_h ∝ bel_prior(h) · exp(−½(cost_h − cost_min))`.
//!
//! The LM is IRLS with a Cauchy loss: `cost = Σ c²·ln(1 + r²/c²)` (≈ `Σ r²` for inliers, so
//! `exp(−½ Δcost)` is a likelihood ratio), weights `w = 1/(1 + r²/c²)`, normal equations
//! `(H + λ·diag H)·δ = −g` with `H = Σ w JᵀJ`, `g = Σ w Jᵀr` (= ½ ∇cost), λ ÷10 on an accepted
//! step and ×10 on a rejected one. Everything is deterministic: no RNG, nothing iterates a hash
//! map (the walls memo is only looked up), ties are broken by candidate order.
//!
//! Two hypotheses are "the same" when they place the centroid of the neighbour's window
//! positions within `cluster_radius_m` of each other and their yaws differ by at most
//! `cluster_yaw_rad`. (Comparing the raw translations would make the test depend on how far
//! the neighbour is from its odometry origin.)
//!
//! Stages, one file each: `model` (the path-loss model), `edges` (the edge window), `lm`
//! (residuals and the robust Levenberg–Marquardt), `walls` (the memoised walls closure),
//! `solve` (multi-start, refinement, wall pattern search) and `hypotheses` (clustering,
//! covariance, beliefs and their map-coupling updates).

mod edges;
mod hypotheses;
mod lm;
mod model;
mod solve;
mod walls;

#[cfg(test)]
mod tests;

pub use edges::RangeEdge;
pub use model::{RadioModel, MIN_RANGE_M};

use ipc_types::frames::{normalize_angle, Pose2};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use lm::{to_vec, Residuals};
use walls::WallOracle;

/// Tuning of [`Dgorl`]; every default carries its reason.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DgorlConfig {
    /// Edges older than the newest edge by more than this many ticks are dropped.
    /// Default 600 (120 s at 5 Hz): long enough for the trajectories to bend, which breaks the
    /// mirror ambiguity, short enough that odometry drift inside the window stays small.
    pub window_ticks: u64,
    /// At most this many edges are kept. Default 400: bounds the cost of a solve (a few ms).
    pub max_edges: usize,
    /// Over `max_edges`, drop the edge whose geometry is closest to a neighbouring edge's
    /// (own + peer displacement) instead of the oldest. Default true: a stationary pair
    /// repeats the same geometry (and the same shadowing, which is spatially fixed), while
    /// spatial spread is what constrains the transform; the first and newest edges are kept.
    pub thin_spatially: bool,
    /// Fewer edges give no hypotheses. Default 10: three unknowns, σ ≈ 3.6 dB per edge.
    pub min_edges: usize,
    /// Rotations of the multi-start grid. Default 8 (45° apart): every basin of the range
    /// cost is reached from some start.
    pub init_rotations: usize,
    /// Bearings of the neighbour's first position around ours. Default 8 (45° apart).
    pub init_bearings: usize,
    /// The start range is the RSSI range of the median of this many first edges. Default 5:
    /// one gross outlier in the first edge must not put all starts at the wrong range.
    pub init_range_edges: usize,
    /// The coarse multi-start runs on an evenly spaced subsample of at most this many edges.
    /// Default 64: enough to find the basins, 5× cheaper than the full window.
    pub coarse_max_edges: usize,
    /// Coarse cluster representatives (cheapest first) that go on to refinement. Default 12:
    /// twice `max_hypotheses`, as the subsample may order near-equal basins differently.
    pub coarse_keep: usize,
    /// LM iterations (evaluated candidate steps) per run. Default 40: convergence from the
    /// multi-start grid takes ~10–25, from a warm start ~3–6.
    pub lm_max_iters: usize,
    /// Cauchy loss scale in σ units. Default 2.0 (≈ 7 dB): inliers keep full weight, a
    /// +20 dB outlier is down-weighted ~8×.
    pub robust_scale_sigma: f64,
    /// With a walls closure: at most this many LM rounds with walls re-evaluated in between.
    /// Default 3: the counts settle after one or two rounds unless `T` sits on a wall edge.
    pub wall_rounds: usize,
    /// With a walls closure: the pattern search around each hypothesis restarts this far away
    /// in translation … Default 0.3 m: the exact count is a step function of `T`, and
    /// fixed-wall LM rounds can settle in a cell a few decimetres from the best one.
    pub wall_search_m: f64,
    /// … and this far in yaw. Default 0.1 rad.
    pub wall_search_rad: f64,
    /// Within one solve, the walls closure is memoised per edge on a grid of this cell size
    /// (asked at the cell centre; 0 = ask at the exact point, no memo). Default 0.05 m, the
    /// occupancy cell: finer placement changes no wall count, and LM rounds and restarts that
    /// converge to the same transform stop paying for ray casts again.
    pub walls_memo_m: f64,
    /// Pattern-search passes (each 10 restarts; 0 disables). Default 2: one pass usually finds
    /// the better cell, a second confirms it.
    pub wall_search_iters: usize,
    /// Solutions that place the neighbour's window centroid closer than this are one
    /// hypothesis. Default 0.3 m: well below the spread of distinct basins, above LM noise.
    pub cluster_radius_m: f64,
    /// … and whose yaws differ by at most this. Default 0.15 rad.
    pub cluster_yaw_rad: f64,
    /// At most this many hypotheses are kept. Default 6: the multi-start finds up to four
    /// basins on straight trajectories (mirror × speed ambiguity), plus slack.
    pub max_hypotheses: usize,
    /// Prior belief of a hypothesis without a predecessor, and the lower bound of every prior.
    /// Default 0.05: a new hypothesis must earn its belief through the cost, yet a once
    /// unlikely hypothesis can recover when new edges favour it.
    pub belief_floor: f64,
    /// Hypotheses whose normalised belief falls below this are dropped (the best is always
    /// kept). Default 1e-3: below the resolution the map coupling acts on.
    pub prune_belief: f64,
    /// Lower bound of the variance factor `s²` of the covariance. Default 1.0: σ is the known
    /// noise of the radio; a lucky fit (or noise-free data) must not shrink the covariance
    /// below what the model promises.
    pub min_variance_factor: f64,
    /// Variance given to directions the edges do not constrain (m², rad²). Default 1e6.
    pub singular_variance: f64,
}

impl Default for DgorlConfig {
    fn default() -> Self {
        Self {
            window_ticks: 600,
            max_edges: 400,
            thin_spatially: true,
            min_edges: 10,
            init_rotations: 8,
            init_bearings: 8,
            init_range_edges: 5,
            coarse_max_edges: 64,
            coarse_keep: 12,
            lm_max_iters: 40,
            robust_scale_sigma: 2.0,
            wall_rounds: 3,
            wall_search_m: 0.3,
            wall_search_rad: 0.1,
            wall_search_iters: 2,
            walls_memo_m: 0.05,
            cluster_radius_m: 0.3,
            cluster_yaw_rad: 0.15,
            max_hypotheses: 6,
            belief_floor: 0.05,
            prune_belief: 1e-3,
            min_variance_factor: 1.0,
            singular_variance: 1e6,
        }
    }
}

/// One candidate `odom_i_from_odom_j`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hypothesis {
    pub transform: Pose2,
    /// Covariance of (x, y, yaw): `s²·(JᵀWJ)⁻¹`.
    pub covariance: Matrix3<f64>,
    /// Robust cost `Σ c²·ln(1 + r²/c²)` of the window's edges under `transform`.
    pub cost: f64,
    /// Normalised belief (the hypotheses' beliefs sum to 1).
    pub belief: f64,
    /// Edges the solution was computed from.
    pub edges: usize,
}

/// Relative localization of one neighbour: the edge window and the hypotheses.
#[derive(Debug, Clone)]
pub struct Dgorl {
    cfg: DgorlConfig,
    model: RadioModel,
    /// Sorted by tick (stable for equal ticks).
    edges: Vec<RangeEdge>,
    newest_tick: Option<u64>,
    rejected: u64,
    hypotheses: Vec<Hypothesis>,
}

impl Dgorl {
    pub fn new(cfg: DgorlConfig, model: RadioModel) -> Self {
        Self {
            cfg,
            model,
            edges: Vec::new(),
            newest_tick: None,
            rejected: 0,
            hypotheses: Vec::new(),
        }
    }

    pub fn config(&self) -> &DgorlConfig {
        &self.cfg
    }

    pub fn model(&self) -> &RadioModel {
        &self.model
    }

    /// Robust cost of the current edges under `t` (same loss as the LM, the edges' own walls).
    pub fn cost_of(&self, t: Pose2) -> f64 {
        self.cost_of_with(t, None)
    }

    /// [`Self::cost_of`] with the walls of a closure evaluated at `t`.
    #[allow(clippy::type_complexity)]
    pub fn cost_of_with(
        &self,
        t: Pose2,
        walls: Option<&dyn Fn((f64, f64), (f64, f64)) -> f64>,
    ) -> f64 {
        let obs = self.observations();
        let x = to_vec(&t);
        let w = match walls {
            Some(f) => WallOracle::new(f, 0.0).walls_at(&obs, &x),
            None => obs.iter().map(|o| o.walls).collect(),
        };
        Residuals::new(&obs, &w, &self.model, self.cfg.robust_scale_sigma)
            .eval(&x)
            .cost
    }

    /// Drops the edges, the hypotheses and the window's newest tick (not the rejected count).
    pub fn clear(&mut self) {
        self.edges.clear();
        self.hypotheses.clear();
        self.newest_tick = None;
    }
}

/// Consistency of a triple: how far `T_ik` is from `T_ij ∘ T_jk` — the translation (m) and
/// the absolute yaw (rad) of `(T_ij ∘ T_jk)⁻¹ ∘ T_ik`.
pub fn triple_residual(t_ij: &Pose2, t_jk: &Pose2, t_ik: &Pose2) -> (f64, f64) {
    let e = t_ij.compose(t_jk).inverse().compose(t_ik);
    (e.x_m.hypot(e.y_m), normalize_angle(e.yaw_rad).abs())
}
