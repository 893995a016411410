//! Hypotheses: clustering of the solutions, their covariance and beliefs, and the
//! map-coupling updates (re-weighting by log-likelihoods, refined transforms).

use ipc_types::frames::{normalize_angle, Pose2};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use super::lm::{place, to_pose, to_vec, Eval};
use super::{Dgorl, Hypothesis};

/// A refined candidate.
#[derive(Clone, Copy, Debug)]
pub(super) struct Candidate {
    pub(super) x: Vector3<f64>,
    pub(super) eval: Eval,
    /// The previous hypothesis it was warm-started from.
    pub(super) origin: Option<usize>,
}

pub(super) struct Cluster {
    pub(super) rep: Candidate,
    pub(super) origins: Vec<usize>,
}

impl Dgorl {
    /// Distance of the placed reference point if `a` and `b` are one hypothesis.
    pub(super) fn same(&self, a: &Vector3<f64>, b: &Vector3<f64>, refp: (f64, f64)) -> Option<f64> {
        // The yaw test first: it is cheap, and most pairs fail it.
        let dyaw = normalize_angle(a[2] - b[2]).abs();
        if dyaw.is_nan() || dyaw > self.cfg.cluster_yaw_rad {
            return None;
        }
        let pa = place(a, refp);
        let pb = place(b, refp);
        let d = (pa.0 - pb.0).hypot(pa.1 - pb.1);
        (d <= self.cfg.cluster_radius_m).then_some(d)
    }

    /// Greedy clustering, cheapest first (stable: equal costs keep the candidate order); each
    /// cluster is represented by its cheapest member and remembers the warm-start origins.
    pub(super) fn cluster(&self, cands: &[Candidate], refp: (f64, f64)) -> Vec<Cluster> {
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

    /// Covariance `s²·(JᵀWJ)⁻¹`, eigen-pseudo-inverse with `singular_variance` for
    /// unconstrained directions.
    pub(super) fn covariance(&self, e: &Eval, n: usize) -> Matrix3<f64> {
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

    /// The hypotheses of the clusters (cheapest first): beliefs
    /// `bel_h ∝ bel_prior(h) · exp(−½(cost_h − cost_min))` from the previous hypotheses, the
    /// best `max_hypotheses` kept, those below `prune_belief` dropped (the best always
    /// stays), renormalised; `n` edges.
    pub(super) fn beliefs(
        &self,
        clusters: &[Cluster],
        n: usize,
        refp: (f64, f64),
    ) -> Vec<Hypothesis> {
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
        hyps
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
}
