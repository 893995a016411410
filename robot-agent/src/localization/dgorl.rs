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

use std::cell::RefCell;
use std::collections::HashMap;
use std::f64::consts::{LN_10, TAU};

use ipc_types::config::RadioConfig;
use ipc_types::frames::{normalize_angle, Pose2};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

/// Shortest range the model distinguishes (the `max(d, 0.1)` of the path-loss model).
pub const MIN_RANGE_M: f64 = 0.1;
const MIN_RANGE_SQ: f64 = MIN_RANGE_M * MIN_RANGE_M;
/// Longest range [`RadioModel::range_from_rssi`] returns (keeps absurd RSSI finite).
const MAX_RANGE_M: f64 = 1.0e4;
/// LM stops when a step moves the translation less than this …
const STEP_TOL_M: f64 = 1e-7;
/// … and the yaw less than this.
const STEP_TOL_RAD: f64 = 1e-8;
/// Relative cost decrease below which an accepted step counts as converged.
const REL_COST_TOL: f64 = 1e-12;
/// Damping beyond which no descent is possible any more (a minimum to numerical precision).
const MAX_LAMBDA: f64 = 1e10;

/// The log-distance path-loss model the RSSI edges are explained with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RadioModel {
    /// RSSI at 1 m.
    pub p0_dbm: f64,
    /// Path-loss exponent `n`.
    pub path_loss_exponent: f64,
    /// Attenuation per wall between the robots.
    pub wall_loss_db: f64,
    /// Standard deviation of one RSSI sample around the model (shadowing and fading).
    pub sigma_db: f64,
}

impl RadioModel {
    /// The model of the simulated radio: `σ = √(σ_shadow² + σ_fading²)`.
    pub fn from_config(c: &RadioConfig) -> Self {
        Self {
            p0_dbm: c.p0_dbm,
            path_loss_exponent: c.path_loss_exponent,
            wall_loss_db: c.wall_loss_db,
            sigma_db: c.shadowing_sigma_db.hypot(c.fading_sigma_db),
        }
    }

    /// `P0 − 10·n·log10(max(d, 0.1)) − W·walls`.
    pub fn expected_rssi(&self, d_m: f64, walls: f64) -> f64 {
        self.p0_dbm
            - 10.0 * self.path_loss_exponent * d_m.max(MIN_RANGE_M).log10()
            - self.wall_loss_db * walls
    }

    /// The range at which the model expects `rssi_dbm` through `walls` walls, clamped to
    /// `[0.1 m, 10 km]` (the inverse of [`Self::expected_rssi`] inside that interval).
    pub fn range_from_rssi(&self, rssi_dbm: f64, walls: f64) -> f64 {
        let n10 = 10.0 * self.path_loss_exponent;
        if n10 <= 0.0 || !n10.is_finite() {
            return MAX_RANGE_M;
        }
        let e = (self.p0_dbm - self.wall_loss_db * walls - rssi_dbm) / n10;
        10f64.powf(e).clamp(MIN_RANGE_M, MAX_RANGE_M)
    }
}

impl Default for RadioModel {
    fn default() -> Self {
        Self::from_config(&RadioConfig::default())
    }
}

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

/// A walls closure: wall count between our position and the neighbour's placed position.
type WallsFn<'a> = dyn Fn((f64, f64), (f64, f64)) -> f64 + 'a;

/// The walls closure of one solve, memoised per edge and placed-neighbour cell (the closure is
/// asked at the cell centre, so the answer is a function of the key alone: deterministic).
struct WallOracle<'a, 'f> {
    f: &'a WallsFn<'f>,
    /// Cell size of the memo; 0 asks the closure at the exact point every time.
    quantum: f64,
    memo: RefCell<HashMap<(usize, i64, i64), f64>>,
}

impl<'a, 'f> WallOracle<'a, 'f> {
    fn new(f: &'a WallsFn<'f>, quantum: f64) -> Self {
        Self {
            f,
            quantum: if quantum.is_finite() && quantum > 0.0 {
                quantum
            } else {
                0.0
            },
            memo: RefCell::new(HashMap::new()),
        }
    }

    fn ask(&self, o: &Obs, q: (f64, f64)) -> f64 {
        let w = (self.f)((o.ox, o.oy), q);
        if w.is_finite() && w >= 0.0 {
            w
        } else {
            o.walls
        }
    }

    /// Wall counts of every edge with the neighbour placed by `x` (the edge's own count where
    /// the closure answers something non-finite or negative).
    fn walls_at(&self, obs: &[Obs], x: &Vector3<f64>) -> Vec<f64> {
        let qm = self.quantum;
        let mut memo = self.memo.borrow_mut();
        obs.iter()
            .enumerate()
            .map(|(i, o)| {
                let q = place(x, (o.px, o.py));
                if qm == 0.0 {
                    return self.ask(o, q);
                }
                let (gx, gy) = ((q.0 / qm).floor(), (q.1 / qm).floor());
                if !(gx.abs() < 1e15 && gy.abs() < 1e15) {
                    return self.ask(o, q);
                }
                *memo
                    .entry((i, gx as i64, gy as i64))
                    .or_insert_with(|| self.ask(o, ((gx + 0.5) * qm, (gy + 0.5) * qm)))
            })
            .collect()
    }
}

/// One edge, prepared for the solver.
#[derive(Clone, Copy, Debug)]
struct Obs {
    ox: f64,
    oy: f64,
    px: f64,
    py: f64,
    rssi: f64,
    walls: f64,
}

/// Residuals of a fixed wall assignment: `r = bias + ks·½·ln(max(d², 0.01))`.
struct Residuals<'a> {
    obs: &'a [Obs],
    /// `(s − P0 + W·walls)/σ` per edge.
    bias: Vec<f64>,
    /// `10·n/(σ·ln 10)`.
    ks: f64,
    /// Cauchy scale² (σ units).
    c2: f64,
}

#[derive(Clone, Copy, Debug)]
struct Eval {
    cost: f64,
    h: Matrix3<f64>,
    g: Vector3<f64>,
    /// `Σ w r²`.
    wr2: f64,
}

#[derive(Clone, Copy, Debug)]
struct LmOut {
    x: Vector3<f64>,
    eval: Eval,
}

/// A refined candidate.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    x: Vector3<f64>,
    eval: Eval,
    /// The previous hypothesis it was warm-started from.
    origin: Option<usize>,
}

struct Cluster {
    rep: Candidate,
    origins: Vec<usize>,
}

impl<'a> Residuals<'a> {
    fn new(obs: &'a [Obs], walls: &[f64], model: &RadioModel, scale_sigma: f64) -> Self {
        let sigma = if model.sigma_db.is_finite() && model.sigma_db > 1e-6 {
            model.sigma_db
        } else {
            1e-6
        };
        let inv = 1.0 / sigma;
        let bias = obs
            .iter()
            .zip(walls)
            .map(|(o, w)| (o.rssi - model.p0_dbm + model.wall_loss_db * w) * inv)
            .collect();
        let c = if scale_sigma.is_finite() && scale_sigma > 0.0 {
            scale_sigma
        } else {
            2.0
        };
        Self {
            obs,
            bias,
            ks: 10.0 * model.path_loss_exponent / LN_10 * inv,
            c2: c * c,
        }
    }

    /// Robust cost, IRLS normal equations and `Σ w r²` at `x = (tx, ty, yaw)`.
    fn eval(&self, x: &Vector3<f64>) -> Eval {
        let (s, c) = x[2].sin_cos();
        let (mut cost, mut wr2) = (0.0, 0.0);
        let (mut hxx, mut hxy, mut hxt, mut hyy, mut hyt, mut htt) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let (mut gx, mut gy, mut gt) = (0.0, 0.0, 0.0);
        for (o, &b) in self.obs.iter().zip(&self.bias) {
            let rpx = c * o.px - s * o.py;
            let rpy = s * o.px + c * o.py;
            let dx = o.ox - (x[0] + rpx);
            let dy = o.oy - (x[1] + rpy);
            let d2 = dx * dx + dy * dy;
            let r = b + self.ks * 0.5 * d2.max(MIN_RANGE_SQ).ln();
            let u = r * r / self.c2;
            cost += self.c2 * u.ln_1p();
            let w = 1.0 / (1.0 + u);
            wr2 += w * r * r;
            if d2 > MIN_RANGE_SQ {
                // r = b + ks·½·ln d²; ∂d²/∂t = −2·diff, ∂d²/∂yaw = −2·diff·(R'p), R'p = (−rpy, rpx).
                let f = -self.ks / d2;
                let jx = f * dx;
                let jy = f * dy;
                let jt = f * (-dx * rpy + dy * rpx);
                hxx += w * jx * jx;
                hxy += w * jx * jy;
                hxt += w * jx * jt;
                hyy += w * jy * jy;
                hyt += w * jy * jt;
                htt += w * jt * jt;
                gx += w * jx * r;
                gy += w * jy * r;
                gt += w * jt * r;
            }
        }
        Eval {
            cost,
            h: Matrix3::new(hxx, hxy, hxt, hxy, hyy, hyt, hxt, hyt, htt),
            g: Vector3::new(gx, gy, gt),
            wr2,
        }
    }

    /// Robust Levenberg–Marquardt from `x0`; at most `max_iters` candidate steps.
    fn lm(&self, x0: Vector3<f64>, max_iters: usize) -> LmOut {
        self.lm_until(x0, max_iters, &|_| false).0
    }

    /// [`Self::lm`] that gives up (returning true) as soon as an accepted step satisfies `stop`.
    fn lm_until(
        &self,
        x0: Vector3<f64>,
        max_iters: usize,
        stop: &dyn Fn(&Vector3<f64>) -> bool,
    ) -> (LmOut, bool) {
        let mut x = x0;
        x[2] = normalize_angle(x[2]);
        let mut cur = self.eval(&x);
        let mut lambda = 1e-3;
        for _ in 0..max_iters {
            if !cur.cost.is_finite() || cur.cost <= 1e-30 {
                break;
            }
            let mut a = cur.h;
            for i in 0..3 {
                a[(i, i)] += lambda * (cur.h[(i, i)] + 1e-9);
            }
            let Some(ch) = a.cholesky() else {
                lambda *= 10.0;
                if lambda > MAX_LAMBDA {
                    break;
                }
                continue;
            };
            let delta = ch.solve(&(-cur.g));
            let mut xn = x + delta;
            xn[2] = normalize_angle(xn[2]);
            let cand = self.eval(&xn);
            if cand.cost.is_finite() && cand.cost < cur.cost {
                let small = delta[0].hypot(delta[1]) < STEP_TOL_M && delta[2].abs() < STEP_TOL_RAD;
                let flat = cur.cost - cand.cost <= REL_COST_TOL * cur.cost;
                x = xn;
                cur = cand;
                lambda = (lambda * 0.1).max(1e-12);
                if small || flat {
                    break;
                }
                if stop(&x) {
                    return (LmOut { x, eval: cur }, true);
                }
            } else {
                lambda *= 10.0;
                if lambda > MAX_LAMBDA {
                    break;
                }
            }
        }
        (LmOut { x, eval: cur }, false)
    }
}

fn to_vec(p: &Pose2) -> Vector3<f64> {
    Vector3::new(p.x_m, p.y_m, p.yaw_rad)
}

fn to_pose(x: &Vector3<f64>) -> Pose2 {
    Pose2::new(x[0], x[1], x[2])
}

/// Where `x` places the odom_j point `p` in odom_i.
fn place(x: &Vector3<f64>, p: (f64, f64)) -> (f64, f64) {
    let (s, c) = x[2].sin_cos();
    (x[0] + c * p.0 - s * p.1, x[1] + s * p.0 + c * p.1)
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

    fn observations(&self) -> Vec<Obs> {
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
    fn reference(obs: &[Obs]) -> (f64, f64) {
        let n = obs.len().max(1) as f64;
        let (sx, sy) = obs.iter().fold((0.0, 0.0), |a, o| (a.0 + o.px, a.1 + o.py));
        (sx / n, sy / n)
    }

    /// Distance of the placed reference point if `a` and `b` are one hypothesis.
    fn same(&self, a: &Vector3<f64>, b: &Vector3<f64>, refp: (f64, f64)) -> Option<f64> {
        let pa = place(a, refp);
        let pb = place(b, refp);
        let d = (pa.0 - pb.0).hypot(pa.1 - pb.1);
        let dyaw = normalize_angle(a[2] - b[2]).abs();
        (d <= self.cfg.cluster_radius_m && dyaw <= self.cfg.cluster_yaw_rad).then_some(d)
    }

    /// LM on all edges from `x0`, with wall rounds if a closure is given.
    fn refine_from(&self, obs: &[Obs], x0: Vector3<f64>, walls: Option<&WallOracle>) -> LmOut {
        let scale = self.cfg.robust_scale_sigma;
        let iters = self.cfg.lm_max_iters;
        let Some(f) = walls else {
            let w: Vec<f64> = obs.iter().map(|o| o.walls).collect();
            return Residuals::new(obs, &w, &self.model, scale).lm(x0, iters);
        };
        let mut w = f.walls_at(obs, &x0);
        let mut out = Residuals::new(obs, &w, &self.model, scale).lm(x0, iters);
        for round in 0..self.cfg.wall_rounds.max(1) {
            let nw = f.walls_at(obs, &out.x);
            if nw == w {
                break;
            }
            w = nw;
            let res = Residuals::new(obs, &w, &self.model, scale);
            if round + 1 < self.cfg.wall_rounds.max(1) {
                out = res.lm(out.x, iters);
            } else {
                // Out of rounds: keep the estimate, but score it with the walls it implies.
                out.eval = res.eval(&out.x);
            }
        }
        out
    }

    /// Greedy clustering, cheapest first (stable: equal costs keep the candidate order); each
    /// cluster is represented by its cheapest member and remembers the warm-start origins.
    fn cluster(&self, cands: &[Candidate], refp: (f64, f64)) -> Vec<Cluster> {
        let mut order: Vec<usize> = (0..cands.len()).collect();
        order.sort_by(|&a, &b| cands[a].eval.cost.total_cmp(&cands[b].eval.cost));
        let mut clusters: Vec<Cluster> = Vec::new();
        for i in order {
            let c = cands[i];
            match clusters
                .iter_mut()
                .find(|cl| self.same(&cl.rep.x, &c.x, refp).is_some())
            {
                Some(cl) => cl.origins.extend(c.origin),
                None => clusters.push(Cluster {
                    rep: c,
                    origins: c.origin.into_iter().collect(),
                }),
            }
        }
        clusters
    }

    /// Pattern search across wall-count steps: restarts `wall_search_m` / `wall_search_rad`
    /// away from `from` (8 translations, 2 rotations), moving on from any cheaper result,
    /// `wall_search_iters` times at most. Returns every result.
    fn wall_search(&self, obs: &[Obs], from: Candidate, f: &WallOracle) -> Vec<Candidate> {
        let r = self.cfg.wall_search_m;
        let a = self.cfg.wall_search_rad;
        let d = r * std::f64::consts::FRAC_1_SQRT_2;
        let pattern = [
            Vector3::new(r, 0.0, 0.0),
            Vector3::new(-r, 0.0, 0.0),
            Vector3::new(0.0, r, 0.0),
            Vector3::new(0.0, -r, 0.0),
            Vector3::new(d, d, 0.0),
            Vector3::new(-d, d, 0.0),
            Vector3::new(d, -d, 0.0),
            Vector3::new(-d, -d, 0.0),
            Vector3::new(0.0, 0.0, a),
            Vector3::new(0.0, 0.0, -a),
        ];
        let mut out = Vec::new();
        let mut best = from;
        for _ in 0..self.cfg.wall_search_iters {
            let centre = best;
            for p in &pattern {
                let res = self.refine_from(obs, centre.x + p, Some(f));
                if !(res.eval.cost.is_finite() && res.x.iter().all(|v| v.is_finite())) {
                    continue;
                }
                let c = Candidate {
                    x: res.x,
                    eval: res.eval,
                    origin: None,
                };
                if c.eval.cost < best.eval.cost {
                    best = c;
                }
                out.push(c);
            }
            // Stop unless the best moved by more than numerical noise.
            if centre.eval.cost - best.eval.cost <= 1e-9 * centre.eval.cost.abs().max(1.0) {
                break;
            }
        }
        out
    }

    /// Covariance `s²·(JᵀWJ)⁻¹`, eigen-pseudo-inverse with `singular_variance` for
    /// unconstrained directions.
    fn covariance(&self, e: &Eval, n: usize) -> Matrix3<f64> {
        let big = self.cfg.singular_variance;
        let dof = n.saturating_sub(3).max(1) as f64;
        let s2 = (e.wr2 / dof).max(self.cfg.min_variance_factor);
        if !e.h.iter().all(|v| v.is_finite()) {
            return Matrix3::identity() * big;
        }
        let eig = SymmetricEigen::new(e.h);
        let max = eig.eigenvalues.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let inv = eig.eigenvalues.map(|l| {
            if l > 1e-9 * max && l > 1e-300 {
                (s2 / l).min(big)
            } else {
                big
            }
        });
        let v = eig.eigenvectors;
        v * Matrix3::from_diagonal(&inv) * v.transpose()
    }

    /// Re-solves: multi-start robust LM from (a) `init_rotations × init_bearings` starts placing
    /// the neighbour's first-edge position at the RSSI range from our first-edge position,
    /// (b) the current hypotheses (warm start), (c) `extra_inits` (e.g. transforms composed
    /// through a third robot). Converged solutions are clustered, up to `max_hypotheses` kept,
    /// each with covariance `s²·(JᵀWJ)⁻¹` (pseudo-inverse, `singular_variance` where singular),
    /// and beliefs `bel_h ∝ bel_prior(h) · exp(−½(cost_h − cost_min))` with `bel_prior` the summed
    /// belief of the previous hypotheses warm-started into the cluster, else that of the nearest
    /// previous hypothesis within the cluster radius, else (and at least) `belief_floor`;
    /// normalised to sum 1, sorted by belief descending. `walls`, if given, returns the wall count
    /// between two points of odom_i (own position, neighbour position placed by T); it replaces
    /// the edges' `walls` and is re-evaluated at each candidate's current estimate between LM
    /// rounds (the coarse multi-start uses the edges' `walls`). Returns the number of
    /// hypotheses; fewer than `min_edges` edges → no hypotheses (returns 0). Deterministic.
    #[allow(clippy::type_complexity)] // the closure type is spelled out in the public API
    pub fn solve(
        &mut self,
        extra_inits: &[Pose2],
        walls: Option<&dyn Fn((f64, f64), (f64, f64)) -> f64>,
    ) -> usize {
        let n = self.edges.len();
        if n < self.cfg.min_edges.max(1) {
            self.hypotheses.clear();
            return 0;
        }
        let obs = self.observations();
        let refp = Self::reference(&obs);
        let scale = self.cfg.robust_scale_sigma;

        // (a) Coarse multi-start on a subsample with the edges' own walls.
        let m = self.cfg.coarse_max_edges.max(3).min(n);
        let coarse_obs: Vec<Obs> = (0..m).map(|k| obs[k * n / m]).collect();
        let coarse_walls: Vec<f64> = coarse_obs.iter().map(|o| o.walls).collect();
        let coarse = Residuals::new(&coarse_obs, &coarse_walls, &self.model, scale);
        let first = obs[0];
        let k = self.cfg.init_range_edges.clamp(1, n);
        let mut firsts: Vec<f64> = obs[..k].iter().map(|o| o.rssi).collect();
        firsts.sort_by(f64::total_cmp);
        let r0 = self.model.range_from_rssi(firsts[k / 2], first.walls);
        let rots = self.cfg.init_rotations;
        let bears = self.cfg.init_bearings;
        let mut coarse_out: Vec<LmOut> = Vec::with_capacity(rots * bears);
        for a in 0..rots {
            let yaw = normalize_angle(a as f64 * TAU / rots as f64);
            let (s, c) = yaw.sin_cos();
            let rp = (c * first.px - s * first.py, s * first.px + c * first.py);
            for b in 0..bears {
                let bearing = b as f64 * TAU / bears as f64;
                let x0 = Vector3::new(
                    first.ox + r0 * bearing.cos() - rp.0,
                    first.oy + r0 * bearing.sin() - rp.1,
                    yaw,
                );
                // A start that walks into a basin already found ends there: stop it early.
                let known = |x: &Vector3<f64>| {
                    coarse_out
                        .iter()
                        .any(|o| self.same(&o.x, x, refp).is_some())
                };
                let (out, dup) = coarse.lm_until(x0, self.cfg.lm_max_iters, &known);
                if !dup && out.eval.cost.is_finite() && out.x.iter().all(|v| v.is_finite()) {
                    coarse_out.push(out);
                }
            }
        }
        let mut order: Vec<usize> = (0..coarse_out.len()).collect();
        order.sort_by(|&i, &j| coarse_out[i].eval.cost.total_cmp(&coarse_out[j].eval.cost));
        let mut coarse_reps: Vec<Vector3<f64>> = Vec::new();
        for i in order {
            if coarse_reps.len() >= self.cfg.coarse_keep {
                break;
            }
            let x = coarse_out[i].x;
            if !coarse_reps.iter().any(|r| self.same(r, &x, refp).is_some()) {
                coarse_reps.push(x);
            }
        }

        // (b) warm starts, (c) extra inits, then the coarse survivors not already covered.
        let mut starts: Vec<(Vector3<f64>, Option<usize>)> = Vec::new();
        for (h, hyp) in self.hypotheses.iter().enumerate() {
            if hyp.transform.is_finite() {
                starts.push((to_vec(&hyp.transform), Some(h)));
            }
        }
        for t in extra_inits.iter().filter(|t| t.is_finite()) {
            starts.push((to_vec(t), None));
        }
        for x in coarse_reps {
            if !starts.iter().any(|(s, _)| self.same(s, &x, refp).is_some()) {
                starts.push((x, None));
            }
        }
        let oracle = walls.map(|f| WallOracle::new(f, self.cfg.walls_memo_m));
        let mut cands: Vec<Candidate> = starts
            .iter()
            .map(|&(x0, origin)| {
                let out = self.refine_from(&obs, x0, oracle.as_ref());
                Candidate {
                    x: out.x,
                    eval: out.eval,
                    origin,
                }
            })
            .filter(|c| c.eval.cost.is_finite() && c.x.iter().all(|v| v.is_finite()))
            .collect();
        let mut clusters = self.cluster(&cands, refp);
        if let Some(f) = &oracle {
            // Wall counts make the cost piecewise: fixed-wall LM rounds can settle in a cell next
            // to the best one. A small pattern search around each relevant hypothesis crosses
            // such steps; its results join the candidates.
            let gate = -2.0
                * (self.cfg.prune_belief * self.cfg.belief_floor)
                    .max(1e-300)
                    .ln();
            let cmin = clusters.first().map_or(0.0, |c| c.rep.eval.cost);
            let reps: Vec<Candidate> = clusters
                .iter()
                .take(self.cfg.max_hypotheses.max(1))
                .filter(|c| c.rep.eval.cost - cmin <= gate)
                .map(|c| c.rep)
                .collect();
            for rep in reps {
                cands.extend(self.wall_search(&obs, rep, f));
            }
            clusters = self.cluster(&cands, refp);
        }
        if clusters.is_empty() {
            self.hypotheses.clear();
            return 0;
        }

        // Beliefs.
        let floor = self.cfg.belief_floor.max(1e-300);
        let cost_min = clusters[0].rep.eval.cost;
        let prev = &self.hypotheses;
        let mut scored: Vec<(f64, usize)> = clusters
            .iter()
            .enumerate()
            .map(|(ci, cl)| {
                let mut prior: f64 = cl.origins.iter().map(|&h| prev[h].belief).sum();
                if cl.origins.is_empty() {
                    let mut nearest: Option<(f64, f64)> = None;
                    for p in prev {
                        if let Some(d) = self.same(&to_vec(&p.transform), &cl.rep.x, refp) {
                            if nearest.is_none_or(|(nd, _)| d < nd) {
                                nearest = Some((d, p.belief));
                            }
                        }
                    }
                    prior = nearest.map_or(0.0, |(_, b)| b);
                }
                let prior = if prior.is_finite() {
                    prior.max(floor)
                } else {
                    floor
                };
                (prior.ln() - 0.5 * (cl.rep.eval.cost - cost_min), ci)
            })
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        scored.truncate(self.cfg.max_hypotheses.max(1));
        let lmax = scored[0].0;
        let total: f64 = scored.iter().map(|s| (s.0 - lmax).exp()).sum();
        let mut hyps: Vec<Hypothesis> = scored
            .iter()
            .map(|&(lb, ci)| {
                let rep = &clusters[ci].rep;
                Hypothesis {
                    transform: to_pose(&rep.x),
                    covariance: self.covariance(&rep.eval, n),
                    cost: rep.eval.cost,
                    belief: (lb - lmax).exp() / total,
                    edges: n,
                }
            })
            .collect();
        let prune = self.cfg.prune_belief;
        let mut k = 0;
        hyps.retain(|h| {
            k += 1;
            k == 1 || h.belief >= prune
        });
        let total: f64 = hyps.iter().map(|h| h.belief).sum();
        for h in &mut hyps {
            h.belief /= total;
        }
        self.hypotheses = hyps;
        self.hypotheses.len()
    }

    /// Hypotheses, highest belief first.
    pub fn hypotheses(&self) -> &[Hypothesis] {
        &self.hypotheses
    }

    pub fn best(&self) -> Option<&Hypothesis> {
        self.hypotheses.first()
    }

    fn sort_hypotheses(&mut self) {
        self.hypotheses.sort_by(|a, b| {
            b.belief
                .total_cmp(&a.belief)
                .then(a.cost.total_cmp(&b.cost))
        });
    }

    /// Map coupling: multiplies each hypothesis' belief by `exp(log_lik[h])` (entries beyond the
    /// hypotheses are ignored, missing ones and NaN count as 0; `+∞` shares the belief among
    /// the hypotheses that have it), renormalises and
    /// re-sorts. If every belief would vanish the beliefs stay as they were.
    pub fn apply_log_likelihoods(&mut self, log_lik: &[f64]) {
        let lls: Vec<f64> = (0..self.hypotheses.len())
            .map(|h| {
                log_lik
                    .get(h)
                    .copied()
                    .filter(|l| !l.is_nan())
                    .unwrap_or(0.0)
            })
            .collect();
        let infinite = self
            .hypotheses
            .iter()
            .zip(&lls)
            .any(|(hyp, &l)| l == f64::INFINITY && hyp.belief > 0.0);
        let logs: Vec<f64> = self
            .hypotheses
            .iter()
            .zip(&lls)
            .map(
                |(hyp, &l)| match (infinite, l == f64::INFINITY && hyp.belief > 0.0) {
                    (true, true) => 0.0,
                    (true, false) => f64::NEG_INFINITY,
                    (false, _) => hyp.belief.ln() + l,
                },
            )
            .collect();
        let lmax = logs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !lmax.is_finite() {
            return;
        }
        let w: Vec<f64> = logs.iter().map(|l| (l - lmax).exp()).collect();
        let total: f64 = w.iter().sum();
        for (hyp, w) in self.hypotheses.iter_mut().zip(w) {
            hyp.belief = w / total;
        }
        self.sort_hypotheses();
    }

    /// Replaces hypothesis `idx`'s transform (e.g. refined by map matching) and optionally its
    /// covariance; cost and belief stay (the next `solve` warm-starts from the new transform).
    /// Out-of-range indices and non-finite values are ignored.
    pub fn refine(&mut self, idx: usize, transform: Pose2, covariance: Option<Matrix3<f64>>) {
        let Some(h) = self.hypotheses.get_mut(idx) else {
            return;
        };
        if !transform.is_finite() {
            return;
        }
        h.transform = Pose2::new(transform.x_m, transform.y_m, transform.yaw_rad);
        if let Some(c) = covariance.filter(|c| c.iter().all(|v| v.is_finite())) {
            h.covariance = c;
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    const DT: f64 = 0.2;

    fn model() -> RadioModel {
        RadioModel::from_config(&RadioConfig::default())
    }

    /// Unicycle path from `start` with `(v, ω)` of time, `n` poses `DT` apart.
    fn path(start: Pose2, n: usize, ctrl: impl Fn(f64) -> (f64, f64)) -> Vec<Pose2> {
        let mut p = start;
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            out.push(p);
            let (v, w) = ctrl(k as f64 * DT);
            p = Pose2::new(
                p.x_m + v * DT * p.yaw_rad.cos(),
                p.y_m + v * DT * p.yaw_rad.sin(),
                p.yaw_rad + w * DT,
            );
        }
        out
    }

    /// Edges of two paths under the true transform, RSSI with Gaussian noise `sigma`, true
    /// walls from `walls` (the edges themselves carry walls = 0).
    #[allow(clippy::too_many_arguments)]
    fn make_edges(
        own: &[Pose2],
        peer: &[Pose2],
        t_true: &Pose2,
        sigma: f64,
        seed: u64,
        tick0: u64,
        walls: &dyn Fn((f64, f64), (f64, f64)) -> f64,
    ) -> Vec<RangeEdge> {
        let m = model();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, sigma.max(1e-12)).unwrap();
        own.iter()
            .zip(peer)
            .enumerate()
            .map(|(k, (o, p))| {
                let q = t_true.transform_point(p.x_m, p.y_m);
                let d = (o.x_m - q.0).hypot(o.y_m - q.1);
                let w = walls((o.x_m, o.y_m), q);
                let e = if sigma > 0.0 {
                    noise.sample(&mut rng)
                } else {
                    0.0
                };
                RangeEdge {
                    tick: tick0 + k as u64,
                    own: *o,
                    peer: *p,
                    rssi_dbm: m.expected_rssi(d, w) + e,
                    walls: 0.0,
                }
            })
            .collect()
    }

    fn no_walls(_: (f64, f64), _: (f64, f64)) -> f64 {
        0.0
    }

    fn err(a: &Pose2, b: &Pose2) -> (f64, f64) {
        (
            (a.x_m - b.x_m).hypot(a.y_m - b.y_m),
            normalize_angle(a.yaw_rad - b.yaw_rad).abs(),
        )
    }

    fn t_true() -> Pose2 {
        Pose2::new(3.0, -1.5, 0.7)
    }

    /// Two curved trajectories (120 s at 5 Hz) that stay within radio range.
    fn curved(n: usize) -> (Vec<Pose2>, Vec<Pose2>) {
        let own = path(Pose2::IDENTITY, n, |t| (0.4, 0.25 * (0.06 * t).sin()));
        let peer = path(Pose2::IDENTITY, n, |t| {
            (0.35, 0.18 + 0.12 * (0.09 * t).cos())
        });
        (own, peer)
    }

    fn filled(edges: &[RangeEdge]) -> Dgorl {
        let mut d = Dgorl::new(DgorlConfig::default(), model());
        for e in edges {
            assert!(d.add_edge(*e));
        }
        d
    }

    #[test]
    fn radio_model_round_trips() {
        let m = model();
        assert!((m.sigma_db - 13f64.sqrt()).abs() < 1e-12);
        for &(d, w) in &[(0.5, 0.0), (3.0, 1.0), (12.0, 2.0)] {
            let s = m.expected_rssi(d, w);
            assert!((m.range_from_rssi(s, w) - d).abs() < 1e-9 * d);
        }
        assert_eq!(
            m.expected_rssi(0.01, 0.0),
            m.expected_rssi(MIN_RANGE_M, 0.0)
        );
        assert_eq!(m.expected_rssi(1.0, 0.0), m.p0_dbm);
        assert_eq!(m.range_from_rssi(0.0, 0.0), MIN_RANGE_M);
        assert!((m.expected_rssi(10.0, 0.0) - (-75.0)).abs() < 1e-12);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let (own, peer) = curved(50);
        let edges = make_edges(&own, &peer, &t_true(), 2.0, 1, 0, &no_walls);
        let d = filled(&edges);
        let obs = d.observations();
        let w = vec![0.0; obs.len()];
        let res = Residuals::new(&obs, &w, &d.model, 2.0);
        let x = Vector3::new(2.0, -1.0, 0.5);
        let e = res.eval(&x);
        for i in 0..3 {
            let h = 1e-6;
            let mut xp = x;
            xp[i] += h;
            let mut xm = x;
            xm[i] -= h;
            let num = (res.eval(&xp).cost - res.eval(&xm).cost) / (2.0 * h);
            // g = ½ ∇cost.
            assert!(
                (num - 2.0 * e.g[i]).abs() < 1e-5 * (1.0 + num.abs()),
                "param {i}: {num} vs {}",
                2.0 * e.g[i]
            );
        }
    }

    #[test]
    fn recovers_transform_from_noise_free_edges() {
        let (own, peer) = curved(400);
        let edges = make_edges(&own, &peer, &t_true(), 0.0, 0, 0, &no_walls);
        let mut d = filled(&edges);
        assert!(d.solve(&[], None) >= 1);
        let best = d.best().unwrap();
        let (et, ey) = err(&best.transform, &t_true());
        assert!(et < 1e-4 && ey < 1e-4, "{:?} err {et} {ey}", best.transform);
        assert!(best.belief > 0.9, "{:?}", d.hypotheses());
        assert!(best.cost < 1e-10);
    }

    #[test]
    fn recovers_transform_from_noisy_edges() {
        let (own, peer) = curved(600);
        let mut worst: (f64, f64) = (0.0, 0.0);
        for seed in 0..4 {
            let edges = make_edges(&own, &peer, &t_true(), 3.6, 100 + seed, 0, &no_walls);
            let mut d = filled(&edges);
            assert_eq!(d.edge_count(), 400);
            assert!(d.solve(&[], None) >= 1);
            let best = *d.best().unwrap();
            let (et, ey) = err(&best.transform, &t_true());
            assert!(
                et < 0.3 && ey < 0.1,
                "seed {seed}: {:?} err {et} {ey}",
                best.transform
            );
            assert!(best.belief > 0.9, "seed {seed}: {:?}", d.hypotheses());
            // The covariance is positive definite and not absurdly optimistic or pessimistic.
            let sx = best.covariance[(0, 0)].sqrt();
            assert!(best.covariance.cholesky().is_some());
            assert!(sx > 0.005 && sx < 1.0, "σx {sx}");
            worst = (worst.0.max(et), worst.1.max(ey));
            // A warm re-solve stays put.
            d.solve(&[], None);
            let again = d.best().unwrap();
            assert!(err(&again.transform, &best.transform).0 < 1e-3);
        }
        eprintln!("noisy worst error {worst:?}");
    }

    /// The mirror image of `t` for straight-line data: own line through the odom_i origin along
    /// x, peer line through the odom_j origin at heading `phi` (reflect both, compose).
    fn mirror(t: &Pose2, phi: f64) -> Pose2 {
        let refl = |p: (f64, f64), a: f64| {
            let (s, c) = (2.0 * a).sin_cos();
            (c * p.0 + s * p.1, s * p.0 - c * p.1)
        };
        let f = |p: (f64, f64)| {
            let q = refl(p, phi);
            let q = t.transform_point(q.0, q.1);
            refl(q, 0.0)
        };
        let o = f((0.0, 0.0));
        let e = f((1.0, 0.0));
        Pose2::new(o.0, o.1, (e.1 - o.1).atan2(e.0 - o.0))
    }

    #[test]
    fn mirror_ambiguity_until_the_robots_turn() {
        // Robot j first turned in place to heading φ, then both drive straight lines that are
        // parallel in odom_i (j's speed varies, so only the mirror stays ambiguous).
        let t = Pose2::new(1.0, 4.0, 0.7);
        let phi = -0.7;
        let n1 = 300;
        let own1 = path(Pose2::IDENTITY, n1, |_| (0.5, 0.0));
        let peer1 = path(Pose2::new(0.0, 0.0, phi), n1, |t| {
            (0.3 + 0.15 * (0.15 * t).sin(), 0.0)
        });
        let m = mirror(&t, phi);
        assert!(err(&m, &t).0 > 5.0);
        let edges = make_edges(&own1, &peer1, &t, 3.6, 7, 0, &no_walls);
        let mut d = filled(&edges);
        assert!(d.solve(&[], None) >= 2, "{:?}", d.hypotheses());
        let near = |d: &Dgorl, x: &Pose2| {
            d.hypotheses()
                .iter()
                .find(|h| {
                    let (et, ey) = err(&h.transform, x);
                    et < 0.6 && ey < 0.2
                })
                .copied()
        };
        eprintln!("straight: {:#?}", d.hypotheses());
        let ht = near(&d, &t).unwrap_or_else(|| panic!("no true hyp: {:?}", d.hypotheses()));
        let hm = near(&d, &m).unwrap_or_else(|| panic!("no mirror hyp: {:?}", d.hypotheses()));
        assert!(ht.belief < 0.9 && hm.belief < 0.9, "{:?}", d.hypotheses());
        assert!((ht.belief / hm.belief).ln().abs() < 1.0, "{ht:?} vs {hm:?}");
        assert!((ht.cost - hm.cost).abs() < 1e-3 * ht.cost);

        // Then both turn (curved segments): the true hypothesis wins.
        let n2 = 250;
        let own2 = path(*own1.last().unwrap(), n2, |t| {
            (0.5, 0.25 * (0.08 * t).cos())
        });
        let peer2 = path(*peer1.last().unwrap(), n2, |t| {
            (0.3, -0.2 + 0.05 * t.min(5.0))
        });
        let edges2 = make_edges(&own2, &peer2, &t, 3.6, 8, n1 as u64, &no_walls);
        for e in &edges2 {
            assert!(d.add_edge(*e));
        }
        d.solve(&[], None);
        eprintln!("turned: {:#?}", d.hypotheses());
        let best = d.best().unwrap();
        let (et, ey) = err(&best.transform, &t);
        assert!(et < 0.3 && ey < 0.1, "{:?}", d.hypotheses());
        assert!(best.belief > 0.9, "{:?}", d.hypotheses());
    }

    #[test]
    fn gross_outliers_barely_move_the_solution() {
        let (own, peer) = curved(600);
        for seed in 0..3 {
            let clean = make_edges(&own, &peer, &t_true(), 3.6, 21 + seed, 0, &no_walls);
            let mut dirty = clean.clone();
            let mut rng = ChaCha8Rng::seed_from_u64(99 + seed);
            let mut count = 0;
            for e in &mut dirty {
                if rand::Rng::gen_bool(&mut rng, 0.15) {
                    e.rssi_dbm += 20.0;
                    count += 1;
                }
            }
            assert!(count > 60);
            let mut dc = filled(&clean);
            let mut dd = filled(&dirty);
            dc.solve(&[], None);
            dd.solve(&[], None);
            let bc = dc.best().unwrap().transform;
            let bd = dd.best().unwrap().transform;
            let (et, ey) = err(&bc, &bd);
            let ed = err(&bd, &t_true());
            // Plain least squares (a huge Cauchy scale) on the same dirty edges.
            let mut ls = Dgorl::new(
                DgorlConfig {
                    robust_scale_sigma: 1e6,
                    ..DgorlConfig::default()
                },
                model(),
            );
            for e in &dirty {
                ls.add_edge(*e);
            }
            ls.solve(&[], None);
            let bl = ls.best().unwrap().transform;
            let el = err(&bl, &t_true());
            eprintln!(
                "seed {seed}: robust shift {et:.3} m {ey:.3} rad, robust err {ed:?}, least-squares err {el:?}"
            );
            // The clean fit differs from the dirty one by about its own noise (~2 CRLB σ) …
            assert!(et < 0.2 && ey < 0.08, "clean {bc:?} dirty {bd:?}");
            assert!(ed.0 < 0.3 && ed.1 < 0.1, "dirty {bd:?}");
            // … while plain least squares is pulled much further: the robust loss matters.
            assert!(el.0 > ed.0 && el.1 > 2.0 * ed.1, "ls {bl:?} robust {bd:?}");
        }
    }

    #[test]
    fn too_few_edges_give_no_hypotheses() {
        let (own, peer) = curved(9);
        let edges = make_edges(&own, &peer, &t_true(), 3.6, 3, 0, &no_walls);
        let mut d = filled(&edges);
        assert_eq!(d.solve(&[], None), 0);
        assert!(d.hypotheses().is_empty() && d.best().is_none());
        let (own, peer) = curved(10);
        let edges = make_edges(&own, &peer, &t_true(), 3.6, 3, 0, &no_walls);
        let mut d = filled(&edges);
        assert!(d.solve(&[], None) > 0);
        d.clear();
        assert_eq!(d.edge_count(), 0);
        assert_eq!(d.solve(&[], None), 0);
        assert!(d.best().is_none());
    }

    #[test]
    fn non_finite_edges_are_rejected_and_counted() {
        let mut d = Dgorl::new(DgorlConfig::default(), model());
        let good = RangeEdge {
            tick: 5,
            own: Pose2::IDENTITY,
            peer: Pose2::IDENTITY,
            rssi_dbm: -60.0,
            walls: 0.0,
        };
        assert!(d.add_edge(good));
        let bad = [
            RangeEdge {
                rssi_dbm: f64::NAN,
                ..good
            },
            RangeEdge {
                rssi_dbm: f64::NEG_INFINITY,
                ..good
            },
            RangeEdge {
                own: Pose2 {
                    x_m: f64::INFINITY,
                    ..Pose2::IDENTITY
                },
                ..good
            },
            RangeEdge {
                peer: Pose2 {
                    yaw_rad: f64::NAN,
                    ..Pose2::IDENTITY
                },
                ..good
            },
            RangeEdge {
                walls: f64::NAN,
                ..good
            },
            RangeEdge {
                walls: -1.0,
                ..good
            },
        ];
        for b in bad {
            assert!(!d.add_edge(b));
        }
        assert_eq!(d.rejected(), 6);
        assert_eq!(d.edge_count(), 1);
        d.clear();
        assert_eq!(d.rejected(), 6);
    }

    #[test]
    fn window_drops_old_edges_and_thinning_caps_the_count() {
        let edge = |tick: u64, x: f64| RangeEdge {
            tick,
            own: Pose2::new(x, 0.0, 0.0),
            peer: Pose2::new(0.0, x, 0.0),
            rssi_dbm: -60.0,
            walls: 0.0,
        };
        let cfg = DgorlConfig {
            max_edges: 10_000,
            ..DgorlConfig::default()
        };
        let mut d = Dgorl::new(cfg, model());
        for t in 0..=1000 {
            assert!(d.add_edge(edge(t, t as f64 * 0.1)));
        }
        assert_eq!(d.edge_count(), 601);
        assert_eq!(d.edges()[0].tick, 400);
        // Older than the window: refused, not counted as rejected.
        assert!(!d.add_edge(edge(300, 0.0)));
        assert_eq!(d.rejected(), 0);
        // Out of order but inside: sorted in.
        assert!(d.add_edge(edge(500, 0.0)));
        assert!(d.edges().windows(2).all(|w| w[0].tick <= w[1].tick));
        // A jump forward drops everything older than the window.
        assert!(d.add_edge(edge(5000, 0.0)));
        assert_eq!(d.edge_count(), 1);

        // Cap: oldest dropped without thinning …
        let cfg = DgorlConfig {
            max_edges: 50,
            thin_spatially: false,
            ..DgorlConfig::default()
        };
        let mut d = Dgorl::new(cfg, model());
        for t in 0..200 {
            d.add_edge(edge(t, t as f64 * 0.1));
        }
        assert_eq!(d.edge_count(), 50);
        assert_eq!(d.edges()[0].tick, 150);
        // … with thinning, stationary repeats go first and the span survives.
        let cfg = DgorlConfig {
            max_edges: 50,
            ..DgorlConfig::default()
        };
        let mut d = Dgorl::new(cfg, model());
        for t in 0..200 {
            let x = if (50..150).contains(&t) {
                5.0
            } else {
                t as f64 * 0.1
            };
            d.add_edge(edge(t, x));
        }
        assert_eq!(d.edge_count(), 50);
        assert_eq!(d.edges()[0].tick, 0);
        assert_eq!(d.edges().last().unwrap().tick, 199);
        let parked = d
            .edges()
            .iter()
            .filter(|e| (51..150).contains(&e.tick))
            .count();
        assert!(parked <= 2, "{parked} parked edges kept");
    }

    #[test]
    fn triple_residual_flags_inconsistent_triples() {
        let t_ij = Pose2::new(3.0, -1.5, 0.7);
        let t_jk = Pose2::new(-2.0, 4.0, -2.1);
        let t_ik = t_ij.compose(&t_jk);
        let (et, ey) = triple_residual(&t_ij, &t_jk, &t_ik);
        assert!(et < 1e-12 && ey < 1e-12);
        let off = Pose2::new(t_ik.x_m + 1.0, t_ik.y_m, t_ik.yaw_rad);
        let (et, ey) = triple_residual(&t_ij, &t_jk, &off);
        assert!((et - 1.0).abs() < 1e-9 && ey < 1e-12);
        let rot = Pose2::new(t_ik.x_m, t_ik.y_m, t_ik.yaw_rad + 0.5);
        let (et, ey) = triple_residual(&t_ij, &t_jk, &rot);
        assert!(et < 1e-12 && (ey - 0.5).abs() < 1e-9);
        let (et, ey) = triple_residual(&t_ij, &t_jk, &t_ij);
        assert!(et > 1.0 && ey > 0.5);
    }

    /// Walls crossed by the segment a–b: one wall on x = 4 for y ∈ [−20, 20].
    fn wall_x4(a: (f64, f64), b: (f64, f64)) -> f64 {
        let (x0, y0, x1, y1) = (a.0, a.1, b.0, b.1);
        if (x0 - 4.0) * (x1 - 4.0) >= 0.0 {
            return 0.0;
        }
        let s = (4.0 - x0) / (x1 - x0);
        let y = y0 + s * (y1 - y0);
        if (-20.0..=20.0).contains(&y) {
            1.0
        } else {
            0.0
        }
    }

    #[test]
    fn walls_closure_improves_accuracy() {
        let (own, peer) = curved(400);
        let crossings = own
            .iter()
            .zip(&peer)
            .filter(|(o, p)| {
                let q = t_true().transform_point(p.x_m, p.y_m);
                wall_x4((o.x_m, o.y_m), q) > 0.0
            })
            .count();
        assert!(
            crossings > 60 && crossings < 340,
            "wall between the robots on {crossings} of 400 edges"
        );
        let mut e_with = 0.0;
        let mut e_without = 0.0;
        for seed in 0..3 {
            let edges = make_edges(&own, &peer, &t_true(), 2.0, 300 + seed, 0, &wall_x4);
            let mut a = filled(&edges);
            let mut b = filled(&edges);
            a.solve(&[], Some(&wall_x4));
            b.solve(&[], None);
            let ea = err(&a.best().unwrap().transform, &t_true());
            let eb = err(&b.best().unwrap().transform, &t_true());
            eprintln!("seed {seed}: with walls {ea:?}, without {eb:?}");
            assert!(ea.0 < 0.3 && ea.1 < 0.1, "with walls {ea:?}");
            e_with += ea.0 + ea.1;
            e_without += eb.0 + eb.1;
            // The closure's cost at the truth beats the closure-free cost there.
            assert!(
                a.cost_of_with(t_true(), Some(&wall_x4)) < b.cost_of(t_true()),
                "walls explain the data"
            );
        }
        assert!(
            e_with * 2.0 < e_without,
            "with {e_with} without {e_without}"
        );
    }

    #[test]
    fn warm_starts_extra_inits_and_determinism() {
        let (own, peer) = curved(300);
        let edges = make_edges(&own, &peer, &t_true(), 3.6, 5, 0, &no_walls);
        let mut a = filled(&edges);
        let mut b = filled(&edges);
        a.solve(&[], None);
        b.solve(&[], None);
        assert_eq!(a.hypotheses(), b.hypotheses());
        // An extra init at the truth lands in the best cluster; no extra hypotheses appear.
        let n = a.hypotheses().len();
        a.solve(&[t_true()], None);
        assert!(a.hypotheses().len() <= n + 1);
        assert!(err(&a.best().unwrap().transform, &t_true()).0 < 0.3);
        // Extra inits alone (no multi-start) still converge.
        let mut c = Dgorl::new(
            DgorlConfig {
                init_rotations: 0,
                init_bearings: 0,
                ..DgorlConfig::default()
            },
            model(),
        );
        for e in &edges {
            c.add_edge(*e);
        }
        assert_eq!(c.solve(&[], None), 0);
        assert_eq!(c.solve(&[Pose2::new(2.0, -1.0, 0.4)], None), 1);
        assert!(err(&c.best().unwrap().transform, &t_true()).0 < 0.3);
        // Re-solving from the warm start alone keeps it.
        assert_eq!(c.solve(&[], None), 1);
    }

    #[test]
    fn log_likelihoods_reweight_and_refine_replaces() {
        let (own, peer) = curved(300);
        let edges = make_edges(&own, &peer, &t_true(), 3.6, 5, 0, &no_walls);
        let mut d = filled(&edges);
        d.hypotheses = vec![
            Hypothesis {
                transform: t_true(),
                covariance: Matrix3::identity(),
                cost: 1.0,
                belief: 0.7,
                edges: 10,
            },
            Hypothesis {
                transform: Pose2::new(0.0, 0.0, 0.0),
                covariance: Matrix3::identity(),
                cost: 2.0,
                belief: 0.3,
                edges: 10,
            },
        ];
        d.apply_log_likelihoods(&[0.0, 3.0, 100.0]);
        let hs = d.hypotheses();
        assert_eq!(hs[0].transform, Pose2::new(0.0, 0.0, 0.0));
        let expect = 0.3 * 3f64.exp() / (0.3 * 3f64.exp() + 0.7);
        assert!((hs[0].belief - expect).abs() < 1e-12);
        assert!((hs.iter().map(|h| h.belief).sum::<f64>() - 1.0).abs() < 1e-12);
        // Missing entries count as 0; all −∞ keeps the beliefs.
        d.apply_log_likelihoods(&[]);
        assert!((d.hypotheses()[0].belief - expect).abs() < 1e-12);
        d.apply_log_likelihoods(&[f64::NEG_INFINITY, f64::NEG_INFINITY]);
        assert!((d.hypotheses()[0].belief - expect).abs() < 1e-12);
        // refine replaces; the next solve warm-starts from it.
        d.refine(
            0,
            Pose2::new(1.0, 2.0, 0.3),
            Some(Matrix3::identity() * 0.5),
        );
        d.refine(7, Pose2::IDENTITY, None);
        d.refine(1, Pose2::new(f64::NAN, 0.0, 0.0), None);
        assert_eq!(d.hypotheses()[0].transform, Pose2::new(1.0, 2.0, 0.3));
        assert_eq!(d.hypotheses()[0].covariance, Matrix3::identity() * 0.5);
        assert_eq!(d.hypotheses()[1].transform, t_true());
        // The true transform has the warm prior 0.7·… and the lowest cost.
        d.solve(&[], None);
        assert!(err(&d.best().unwrap().transform, &t_true()).0 < 0.3);
        assert!(d.cost_of(t_true()) < d.cost_of(Pose2::new(1.0, 2.0, 0.3)));
    }

    #[test]
    fn singular_geometry_gives_large_covariance() {
        // Both robots parked: every edge is the same range, the transform is a circle.
        let e = RangeEdge {
            tick: 0,
            own: Pose2::IDENTITY,
            peer: Pose2::IDENTITY,
            rssi_dbm: model().expected_rssi(5.0, 0.0),
            walls: 0.0,
        };
        let mut d = Dgorl::new(DgorlConfig::default(), model());
        for t in 0..30 {
            d.add_edge(RangeEdge { tick: t, ..e });
        }
        assert!(d.solve(&[], None) >= 1);
        for h in d.hypotheses() {
            assert!(h.covariance.iter().all(|v| v.is_finite()));
            let (tx, ty) = (h.transform.x_m, h.transform.y_m);
            assert!((tx.hypot(ty) - 5.0).abs() < 1e-3, "{h:?}");
            let max = h.covariance.diagonal().max();
            assert!(max > 1e3, "{:?}", h.covariance);
        }
        let total: f64 = d.hypotheses().iter().map(|h| h.belief).sum();
        assert!((total - 1.0).abs() < 1e-9);
    }

    #[test]
    fn walls_memo_saves_closure_calls() {
        let (own, peer) = curved(300);
        let edges = make_edges(&own, &peer, &t_true(), 3.6, 42, 0, &wall_x4);
        let calls = std::cell::Cell::new(0usize);
        let f = |a: (f64, f64), b: (f64, f64)| {
            calls.set(calls.get() + 1);
            wall_x4(a, b)
        };
        let mut memo = filled(&edges);
        let mut exact = Dgorl::new(
            DgorlConfig {
                walls_memo_m: 0.0,
                ..DgorlConfig::default()
            },
            model(),
        );
        for e in &edges {
            exact.add_edge(*e);
        }
        memo.solve(&[], Some(&f));
        let cold = calls.replace(0);
        memo.solve(&[], Some(&f));
        let warm = calls.replace(0);
        exact.solve(&[], Some(&f));
        let unmemoised = calls.replace(0);
        eprintln!("closure calls per solve: cold {cold}, warm {warm}, without memo {unmemoised}");
        assert!(cold * 2 < unmemoised, "{cold} vs {unmemoised}");
        let (et, ey) = err(
            &memo.best().unwrap().transform,
            &exact.best().unwrap().transform,
        );
        assert!(
            et < 0.05 && ey < 0.02,
            "memo moved the solution by {et} m {ey} rad"
        );
        assert!(err(&memo.best().unwrap().transform, &t_true()).0 < 0.3);
    }
}
