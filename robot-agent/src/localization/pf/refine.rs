//! The estimate's refinement: hill climbing on the scan log-likelihood from the weighted
//! mean or the tracked previous estimate, between the particles.

use ipc_types::frames::{normalize_angle, Pose2};
use ipc_types::tiles::CELL_M;

use super::beam::BeamModel;
use super::{HeadingPrior, ParticleFilter};

impl ParticleFilter {
    /// Refines the estimate from the weighted mean, inside the cloud: hill climbing from the
    /// previous refined estimate (while inside) or the mean, accepted within 3 σ of the mean.
    pub(super) fn refine_estimate(&mut self, points: &[(f64, f64)], prior: Option<HeadingPrior>) {
        let mean = self.mean();
        let previous = self.refined.take();
        if self.cfg.refine_levels > 0 {
            let cov = self.covariance();
            // Accept within 3 σ of the cloud (with floors of a cell and half a degree so a
            // collapsed cloud can still be refined by a sub-cell amount).
            let sxy = (cov[(0, 0)] + cov[(1, 1)]).max(0.0).sqrt().max(CELL_M);
            let syaw = cov[(2, 2)].max(0.0).sqrt().max(0.5f64.to_radians());
            let inside = |p: &Pose2| {
                p.distance_to(&mean) <= 3.0 * sxy
                    && normalize_angle(p.yaw_rad - mean.yaw_rad).abs() <= 3.0 * syaw
            };
            let start = match previous {
                Some(p) if self.cfg.refine_from_track && inside(&p) => p,
                _ => mean,
            };
            let Some(reference) = self.reference.as_ref() else {
                return; // no key frame: nothing to refine against
            };
            let refined = match prior {
                None => refine(
                    &reference.model,
                    start,
                    points,
                    self.cfg.refine_levels,
                    |_| 0.0,
                ),
                // The weights' objective, scaled by the temperature: the scan's
                // log-likelihood plus T times the heading's.
                Some(h) => {
                    let t = self.cfg.temperature.max(1e-6);
                    refine(
                        &reference.model,
                        start,
                        points,
                        self.cfg.refine_levels,
                        |p| t * h.loglik(p),
                    )
                }
            };
            if inside(&refined) {
                self.refined = Some(refined);
            }
        }
    }
}

/// Hill climbing on the scan log-likelihood (the same bilinear per-cell table the particles
/// are weighted with) from `start`: try ± a step in x, y and yaw, move to the best
/// improvement, halve the steps when none improves; `levels` halvings from 0.02 m / 0.01 rad
/// (5 levels end at 1.25 mm / 0.6 mrad). `prior(pose)` is added to the objective (0 for
/// none: then the climb is exactly the scan's).
pub(super) fn refine(
    model: &BeamModel,
    start: Pose2,
    points: &[(f64, f64)],
    levels: usize,
    prior: impl Fn(&Pose2) -> f64,
) -> Pose2 {
    let mut best = start;
    let mut best_ll = model.scan_loglik(&best, points) + prior(&best);
    let (mut sxy, mut syaw) = (0.02, 0.01);
    for _ in 0..levels {
        for _ in 0..8 {
            let mut cand_best = None;
            for (dx, dy, dt) in [
                (sxy, 0.0, 0.0),
                (-sxy, 0.0, 0.0),
                (0.0, sxy, 0.0),
                (0.0, -sxy, 0.0),
                (0.0, 0.0, syaw),
                (0.0, 0.0, -syaw),
            ] {
                let c = Pose2::new(best.x_m + dx, best.y_m + dy, best.yaw_rad + dt);
                let l = model.scan_loglik(&c, points) + prior(&c);
                if l > best_ll + 1e-9 && cand_best.is_none_or(|(_, bl)| l > bl) {
                    cand_best = Some((c, l));
                }
            }
            match cand_best {
                Some((c, l)) => {
                    best = c;
                    best_ll = l;
                }
                None => break,
            }
        }
        sxy *= 0.5;
        syaw *= 0.5;
    }
    best
}
