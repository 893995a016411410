//! The solve: coarse multi-start on a subsample, LM refinement of the warm starts, extra
//! inits and coarse survivors on all edges (wall rounds with a walls closure), and the
//! pattern search across wall-count steps.

use std::f64::consts::TAU;

use ipc_types::frames::{normalize_angle, Pose2};
use nalgebra::Vector3;

use super::edges::Obs;
use super::hypotheses::{Candidate, Cluster};
use super::lm::{to_vec, LmOut, Residuals};
use super::walls::WallOracle;
use super::Dgorl;

impl Dgorl {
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
        self.solve_with(extra_inits, walls, true)
    }

    /// The re-solve of a frame the maps already confirm (issue 15: scheduled by need): LM
    /// on all edges (wall rounds included) from the current hypotheses and `extra_inits`
    /// only — no coarse multi-start and no wall pattern search, which look for basins the
    /// hypotheses do not cover yet. Such a frame is placed by map matching; the hypotheses
    /// only cross-check it (RSSI cost of a match), so they need tracking, not searching.
    /// Without hypotheses this is [`Self::solve`]. Returns the number of hypotheses.
    #[allow(clippy::type_complexity)]
    pub fn track(
        &mut self,
        extra_inits: &[Pose2],
        walls: Option<&dyn Fn((f64, f64), (f64, f64)) -> f64>,
    ) -> usize {
        let full = self.hypotheses.is_empty();
        self.solve_with(extra_inits, walls, full)
    }

    #[allow(clippy::type_complexity)]
    fn solve_with(
        &mut self,
        extra_inits: &[Pose2],
        walls: Option<&dyn Fn((f64, f64), (f64, f64)) -> f64>,
        search: bool,
    ) -> usize {
        let n = self.edges.len();
        if n < self.cfg.min_edges.max(1) {
            self.hypotheses.clear();
            return 0;
        }
        let obs = self.observations();
        let refp = Self::reference(&obs);

        // (a) Coarse multi-start on a subsample with the edges' own walls.
        let coarse_reps = if search {
            self.coarse_survivors(&obs, refp)
        } else {
            Vec::new()
        };
        // (b) warm starts, (c) extra inits, then the coarse survivors not already covered.
        let starts = self.starts(extra_inits, coarse_reps, refp);
        let oracle = walls.map(|f| WallOracle::new(f, self.cfg.walls_memo_m));
        let clusters = self.refine_starts(&obs, &starts, oracle.as_ref(), refp, search);
        if clusters.is_empty() {
            self.hypotheses.clear();
            return 0;
        }
        self.hypotheses = self.beliefs(&clusters, n, refp);
        self.hypotheses.len()
    }

    /// The coarse multi-start: LM from `init_rotations × init_bearings` starts on an evenly
    /// spaced subsample of at most `coarse_max_edges` edges (their own walls); returns up to
    /// `coarse_keep` distinct converged solutions, cheapest first.
    fn coarse_survivors(&self, obs: &[Obs], refp: (f64, f64)) -> Vec<Vector3<f64>> {
        let n = obs.len();
        let scale = self.cfg.robust_scale_sigma;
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
        coarse_reps
    }

    /// The refinement starts: the current hypotheses (with their index), then the finite
    /// `extra_inits` and the coarse survivors that no start covers yet.
    fn starts(
        &self,
        extra_inits: &[Pose2],
        coarse_reps: Vec<Vector3<f64>>,
        refp: (f64, f64),
    ) -> Vec<(Vector3<f64>, Option<usize>)> {
        let mut starts: Vec<(Vector3<f64>, Option<usize>)> = Vec::new();
        for (h, hyp) in self.hypotheses.iter().enumerate() {
            if hyp.transform.is_finite() {
                starts.push((to_vec(&hyp.transform), Some(h)));
            }
        }
        // An extra init inside a basin a start already covers would converge into the
        // same cluster: in a large team most of them do (every neighbour relays its frame
        // of this one), and each costs a full LM with wall rounds (issue 15).
        for t in extra_inits.iter().filter(|t| t.is_finite()) {
            let x = to_vec(t);
            if !starts.iter().any(|(s, _)| self.same(s, &x, refp).is_some()) {
                starts.push((x, None));
            }
        }
        for x in coarse_reps {
            if !starts.iter().any(|(s, _)| self.same(s, &x, refp).is_some()) {
                starts.push((x, None));
            }
        }
        starts
    }

    /// LM on all edges from every start (wall rounds with a closure), clustered; with a
    /// closure the pattern search around the relevant clusters joins the candidates.
    fn refine_starts(
        &self,
        obs: &[Obs],
        starts: &[(Vector3<f64>, Option<usize>)],
        oracle: Option<&WallOracle>,
        refp: (f64, f64),
        pattern_search: bool,
    ) -> Vec<Cluster> {
        let mut cands: Vec<Candidate> = starts
            .iter()
            .map(|&(x0, origin)| {
                let out = self.refine_from(obs, x0, oracle);
                Candidate {
                    x: out.x,
                    eval: out.eval,
                    origin,
                }
            })
            .filter(|c| c.eval.cost.is_finite() && c.x.iter().all(|v| v.is_finite()))
            .collect();
        let mut clusters = self.cluster(&cands, refp);
        if let Some(f) = oracle.filter(|_| pattern_search) {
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
                cands.extend(self.wall_search(obs, rep, f));
            }
            clusters = self.cluster(&cands, refp);
        }
        clusters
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
}
