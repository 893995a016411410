//! Own-pose particle filter (DESIGN §6.5, paper §V-C): the pose half of the
//! Rao-Blackwellized factorisation `p(s, m | z, u) = p(s | z, u) · p(m | s, z)` with a single
//! map integrated at the posterior estimate ([`ParticleFilter::estimate`]).
//!
//! * **Which map.** By default ([`MapSource::Own`]) the filter keeps that map itself: a
//!   log-odds scan map ([`crate::mapping::LogOddsMap`], the agent's own log-odds code) into
//!   which it integrates every scan it corrects with, at its estimate. With
//!   `--mapping log-odds` this is exactly the map the agent builds; with `--mapping gp` the
//!   GP belief view cannot be matched self-consistently (see [`MapSource::Own`]).
//!   [`MapSource::Caller`] weights against the map passed to [`ParticleFilter::correct`].
//!   Self-consistency is everything here: matching scans against a map that places their
//!   own hits even half a cell differently (the maps mark a hit half a cell behind the wall
//!   surface, [`PfConfig::endpoint_offset_m`]) quintupled the error on the test tour.
//! * **Prediction** samples the odometry motion model of Probabilistic Robotics (Table 5.6,
//!   `sample_motion_model_odometry`) per particle: the odometry delta is split into
//!   `(δrot1, δtrans, δrot2)` exactly as the simulator does ([`decompose_motion`]: backward
//!   motion folded into a negative `δtrans`), each component is perturbed with the
//!   α-variances of the agent's own calibration ([`PfConfig::noise`]) with standard deviations
//!   times [`PfConfig::noise_inflation`], plus a small isotropic jitter floor that keeps the
//!   cloud from collapsing while the robot moves. A robot that does not move is not perturbed.
//! * **Correction** weights every particle by the endpoint likelihood of an evenly spaced
//!   subset of the beams with a return ([`PfConfig::beams_used`]). The per-cell likelihood is
//!   tabulated once per key frame over a window of the map around the estimate (a
//!   [`LikelihoodField`] of `range_max + keyframe_dist_m + field_margin_m` radius) and
//!   interpolated bilinearly between cell centres:
//!   - [`BeamLikelihood::Density`] (default): `z_hit·min(B/B_wall, cap) + z_rand` with `B` the
//!     occupied cells blurred by a Gaussian of σ = [`PfConfig::sigma_hit_m`] and `B_wall` its
//!     value on a one-cell-thick wall. The map's walls are one to three cells thick (a wall
//!     surface cuts cells at any offset, lidar noise spreads hits over the neighbours); the
//!     distance to the nearest occupied cell is zero across all of them, so it has a flat top
//!     several centimetres wide, while the density peaks in the middle of the wall.
//!   - [`BeamLikelihood::Distance`]: the classic likelihood field (Thrun et al. §6.4),
//!     `z_hit·exp(−d²/2σ²) + z_rand` with `d` the distance to the nearest occupied cell.
//!
//!   An endpoint in a cell the map does not know gets `max(p, unknown_likelihood)` (no
//!   evidence either way). Beams are far from independent (neighbouring beams hit the same
//!   wall, the map is built from earlier scans at earlier estimates and quantised to 5 cm),
//!   so the scan log-likelihood is divided by [`PfConfig::temperature`]: a scan counts as
//!   about `beams_used / temperature` independent measurements, which keeps the posterior as
//!   wide as its real uncertainty instead of collapsing onto one particle. Weights are
//!   normalised, the entropy of Eq. 14 is [`ParticleFilter::entropy`], and systematic
//!   (low-variance) resampling runs when `ESS < resample_ess_fraction · N`.
//!
//!   No correction runs while the robot has moved less than [`PfConfig::min_trans_m`] /
//!   [`PfConfig::min_rot_rad`] since the last one (the same scan again is not new evidence),
//!   nor with fewer than [`PfConfig::min_beams`] returns, nor while the map has fewer than
//!   [`PfConfig::min_occupied_cells`] occupied cells around the robot (the first scans build
//!   the map).
//! * **Key frames.** The likelihood table is rebuilt from the map only when the estimate has
//!   moved [`PfConfig::keyframe_dist_m`] (1 m) or turned [`PfConfig::keyframe_yaw_rad`]
//!   (1 rad) since it was last built. Between key frames the filter matches against the map as
//!   it was, not against the cells the last few scans just added at the last few estimates:
//!   with one map integrated at the estimate, matching every scan against the freshest map
//!   lets the estimate and the map wander together (a feedback loop with no restoring force
//!   inside the few-centimetre flat of the likelihood). On the test tour (39 m, odometry
//!   drifting 0.4–2 m) key frames halve the error (RMS ≈ 0.05 m instead of ≈ 0.11 m) and make
//!   most corrections cheaper.
//! * **Estimate**: the weighted mean (circular mean for yaw), refined by hill climbing on the
//!   same scan likelihood (the particles sample the posterior at a few-centimetre spacing; the
//!   refinement finds its mode between them). The refinement starts from the previous refined
//!   estimate carried along by the odometry (while that lies inside the cloud), so inside the
//!   likelihood's flat top the estimate follows the odometry instead of the particles'
//!   sampling noise; the result is accepted only within 3 σ of the particle mean. The
//!   particles, weights and entropy are never altered by it.
//!
//! Deterministic: one ChaCha8 stream seeded from [`PfConfig::seed`].
//!
//! Stages, one file each: `config` (parameters), `motion` (prediction), `beam` (the
//! per-cell beam likelihood and the scan log-likelihood), this file (the filter: key frames,
//! weighting, resampling), `refine` (the estimate's hill climbing), `posterior` (mean,
//! covariance, Eq. 14 entropy) and `scan_map` (the filter's own scan map).

mod beam;
mod config;
pub mod heading;
mod motion;
mod posterior;
mod refine;
mod scan_map;

#[cfg(test)]
pub(crate) mod fixtures;
#[cfg(test)]
pub(crate) mod tests;

pub use beam::BeamLikelihood;
pub use config::{MapSource, PfConfig};
pub use ipc_types::frames::decompose_motion;

use ipc_types::frames::{normalize_angle, Pose2};
use ipc_types::scan::Scan;
use ipc_types::tiles::CELL_M;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::field::LikelihoodField;
use super::OccupancyView;
use crate::mapping::{cell_of, CellRect};
use beam::{scan_points, BeamModel};
use scan_map::ScanMap;

/// What a [`ParticleFilter::correct`] call did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Correction {
    /// Not enough motion since the last correction, too few usable beams, or too little map
    /// near the robot.
    Skipped,
    /// Particles were weighted: the effective sample size after weighting and whether the
    /// set was resampled.
    Updated { ess: f64, resampled: bool },
}

/// The own-pose particle filter. See the module docs.
#[derive(Debug, Clone)]
pub struct ParticleFilter {
    cfg: PfConfig,
    /// Particles with normalised weights (summing to 1).
    particles: Vec<(Pose2, f64)>,
    rng: ChaCha8Rng,
    /// Motion accumulated since the last correction.
    since_trans_m: f64,
    since_rot_rad: f64,
    /// The refined estimate of the last correction, carried along by the odometry.
    refined: Option<Pose2>,
    corrections: u64,
    /// The likelihood table of the last key frame.
    reference: Option<Reference>,
    /// The own scan map ([`MapSource::Own`]).
    scan_map: Option<ScanMap>,
    /// Whether the own scan map has been seeded from the caller's map since the last reset.
    seeded: bool,
    /// The wall-direction heading reference ([`heading`]; off by default).
    heading: heading::HeadingRef,
    /// What the last correction's fix did (for the caller's log).
    last_heading: Option<heading::FixUse>,
}

/// A fix applied to this correction: reference, the scan's direction, σ (rad).
#[derive(Debug, Clone, Copy)]
pub(super) struct HeadingPrior {
    reference: f64,
    theta_scan: f64,
    sigma: f64,
}

impl HeadingPrior {
    /// The heading log-likelihood of pose `p`.
    #[inline]
    fn loglik(&self, p: &Pose2) -> f64 {
        heading::heading_loglik(self.reference, self.theta_scan, self.sigma, p)
    }
}

/// The beam likelihood table over the map as it was at a key frame.
#[derive(Debug, Clone)]
struct Reference {
    model: BeamModel,
    /// The estimate the table was built around.
    at: Pose2,
    occupied: usize,
    rmax: f64,
}

impl ParticleFilter {
    /// All particles at `initial` with equal weights. A zero particle count is raised to 1.
    pub fn new(cfg: PfConfig, initial: Pose2) -> Self {
        let cfg = PfConfig {
            particles: cfg.particles.max(1),
            ..cfg
        };
        let mut pf = ParticleFilter {
            cfg,
            particles: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            since_trans_m: 0.0,
            since_rot_rad: 0.0,
            refined: None,
            corrections: 0,
            reference: None,
            scan_map: None,
            seeded: false,
            heading: heading::HeadingRef::default(),
            last_heading: None,
        };
        pf.reset(initial);
        // A new filter starts a new map; only a reset (checkpoint restore) continues the
        // caller's.
        pf.seeded = true;
        pf
    }

    /// The configuration in use.
    pub fn config(&self) -> &PfConfig {
        &self.cfg
    }

    /// Puts every particle at `pose` with equal weights (checkpoint restore). The own scan map
    /// ([`MapSource::Own`]) starts afresh and is seeded from the caller's map around `pose` at
    /// the next correction. A non-finite pose is ignored.
    pub fn reset(&mut self, pose: Pose2) {
        if !pose.is_finite() {
            return;
        }
        let n = self.cfg.particles;
        let pose = Pose2::new(pose.x_m, pose.y_m, pose.yaw_rad);
        self.particles = vec![(pose, 1.0 / n as f64); n];
        self.since_trans_m = 0.0;
        self.since_rot_rad = 0.0;
        self.refined = None;
        self.reference = None;
        self.scan_map = (self.cfg.map_source == MapSource::Own)
            .then(|| ScanMap(crate::mapping::LogOddsMap::new(self.cfg.scan_map_extent_m)));
        self.seeded = false;
        self.heading.reset();
    }

    /// The heading reference's state.
    pub fn heading(&self) -> &heading::HeadingRef {
        &self.heading
    }

    /// Continues the heading reference from a checkpoint's state (after [`Self::reset`]);
    /// `false` when the state is refused ([`heading::HeadingRef::restore`]).
    pub fn restore_heading(&mut self, state: &heading::HeadingState) -> bool {
        self.heading.restore(state)
    }

    /// What the last correction's wall-direction fix did (`None`: no fix in that scan, or
    /// the reference is off), taken once.
    pub fn take_heading_use(&mut self) -> Option<heading::FixUse> {
        self.last_heading.take()
    }

    /// The scan's wall-direction fix at the estimate, taken by the heading reference
    /// (every scan until the reference is learned, whether the filter corrects with it or
    /// not: the first scan is taken where the own frame is exact); `Some` when it is to be
    /// applied to this correction.
    fn heading_fix(&mut self, scan: &Scan, correcting: bool) -> Option<HeadingPrior> {
        let cfg = self.cfg.heading;
        let learning = self.heading.reference().is_none();
        if let Some(given_up) = self.heading.window_closed(&cfg) {
            self.last_heading = Some(given_up);
        }
        if !cfg.enabled || self.heading.is_off() || !(learning || correcting) {
            return None;
        }
        let fix = heading::wall_direction(scan, &cfg)?;
        let used = self.heading.take(&cfg, self.estimate(), &fix);
        self.last_heading = Some(used);
        match used {
            heading::FixUse::Applied { sigma_rad, .. } if correcting => Some(HeadingPrior {
                reference: self.heading.reference()?,
                theta_scan: fix.theta_rad,
                sigma: sigma_rad,
            }),
            _ => None,
        }
    }

    /// The particles and their normalised weights.
    pub fn particles(&self) -> &[(Pose2, f64)] {
        &self.particles
    }

    /// Corrections applied so far.
    pub fn corrections(&self) -> u64 {
        self.corrections
    }

    /// Weights the particles by a scan against `map` (see the module docs). `ranges` are the
    /// scan's ranges in metres; values above `range_max`, infinities, NaN and negative values
    /// are no returns and are skipped.
    pub fn correct<V: OccupancyView + ?Sized>(&mut self, map: &V, scan: &Scan) -> Correction {
        self.correct_polished(map, scan, |_, _| None)
    }

    /// [`ParticleFilter::correct`] with a last step before the scan enters the own scan
    /// map: `polish(estimate, covariance)` may return a better pose for this scan (the
    /// scan-to-key-frame registration, [`crate::localization::graph::track`]), and the
    /// whole belief is then moved rigidly onto it, so the scan is integrated there.
    pub fn correct_polished<V, P>(&mut self, map: &V, scan: &Scan, polish: P) -> Correction
    where
        V: OccupancyView + ?Sized,
        P: FnOnce(Pose2, nalgebra::Matrix3<f64>) -> Option<Pose2>,
    {
        if self.since_trans_m < self.cfg.min_trans_m && self.since_rot_rad < self.cfg.min_rot_rad {
            self.heading_fix(scan, false);
            return Correction::Skipped;
        }
        let points = scan_points(scan, self.cfg.beams_used, self.cfg.endpoint_offset_m);
        if points.len() < self.cfg.min_beams.max(1) {
            return Correction::Skipped;
        }
        let rmax = scan.range_max_m().min(30.0);
        let mean = self.mean();
        let Some(cell) = cell_of(mean.x_m, mean.y_m) else {
            return Correction::Skipped;
        };
        if self.scan_map.is_some() && !self.seeded {
            self.seed(map, mean);
            self.seeded = true;
        }
        let prior = self.heading_fix(scan, true);
        self.update_reference(map, mean, cell, rmax);
        let occupied = self.reference.as_ref().map_or(0, |r| r.occupied);
        if occupied < self.cfg.min_occupied_cells {
            // Too little map: the first scans build it (own scan map) at the estimate.
            if self.scan_map.is_some() {
                self.integrate(self.estimate(), scan);
                self.since_trans_m = 0.0;
                self.since_rot_rad = 0.0;
            }
            return Correction::Skipped;
        }
        let ess = self.weigh(&points, prior);
        self.since_trans_m = 0.0;
        self.since_rot_rad = 0.0;
        self.corrections += 1;

        self.refine_estimate(&points, prior);

        let n = self.particles.len() as f64;
        let resampled = ess < self.cfg.resample_ess_fraction * n;
        if resampled {
            self.resample();
        }
        let est = self.estimate();
        if let Some(better) = polish(est, self.covariance()).filter(Pose2::is_finite) {
            self.move_rigidly(better.compose(&est.inverse()));
        }
        if self.scan_map.is_some() {
            self.integrate(self.estimate(), scan);
        }
        Correction::Updated { ess, resampled }
    }

    /// Key frames: rebuilds the likelihood table around `mean` (in cell `(gx, gy)`) unless
    /// the last one was built within the key-frame distance and yaw, for the same range and
    /// over enough map.
    fn update_reference<V: OccupancyView + ?Sized>(
        &mut self,
        map: &V,
        mean: Pose2,
        (gx, gy): (i64, i64),
        rmax: f64,
    ) {
        let kd = self.cfg.keyframe_dist_m.max(0.0);
        let stale = match &self.reference {
            None => true,
            Some(r) => {
                r.at.distance_to(&mean) > kd
                    || normalize_angle(r.at.yaw_rad - mean.yaw_rad).abs()
                        > self.cfg.keyframe_yaw_rad
                    || r.rmax != rmax
                    || r.occupied < 4 * self.cfg.min_occupied_cells
            }
        };
        if stale {
            let half = ((rmax + kd + self.cfg.field_margin_m.max(0.0)) / CELL_M).ceil() as i64;
            let rect = CellRect::point(gx, gy).expand(half);
            let field = match &self.scan_map {
                Some(sm) => LikelihoodField::build(sm, rect, self.cfg.max_dist_m),
                None => LikelihoodField::build(map, rect, self.cfg.max_dist_m),
            };
            self.reference = Some(Reference {
                model: BeamModel::new(&self.cfg, &field),
                at: mean,
                occupied: field.occupied_count(),
                rmax,
            });
        }
    }

    /// Multiplies the weights by the tempered scan likelihood of the key frame's table (and
    /// the heading fix's likelihood, when one applies) and normalises them; returns the
    /// effective sample size.
    fn weigh(&mut self, points: &[(f64, f64)], prior: Option<HeadingPrior>) -> f64 {
        let Some(reference) = self.reference.as_ref() else {
            // No key frame (update_reference always builds one): the weights stay.
            return self.particles.len() as f64;
        };
        let model = &reference.model;
        let inv_t = 1.0 / self.cfg.temperature.max(1e-6);
        let mut logw: Vec<f64> = self
            .particles
            .iter()
            .map(|(p, w)| w.max(1e-300).ln() + inv_t * model.scan_loglik(p, points))
            .collect();
        if let Some(h) = prior {
            for (l, (p, _)) in logw.iter_mut().zip(&self.particles) {
                *l += h.loglik(p);
            }
        }
        let max = logw.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let mut sum = 0.0;
        for l in logw.iter_mut() {
            *l = (*l - max).exp();
            sum += *l;
        }
        let mut sq = 0.0;
        for ((_, w), l) in self.particles.iter_mut().zip(&logw) {
            *w = l / sum;
            sq += *w * *w;
        }
        1.0 / sq
    }

    /// Systematic (low-variance) resampling.
    fn resample(&mut self) {
        let n = self.particles.len();
        let step = 1.0 / n as f64;
        let mut u = self.rng.gen_range(0.0..step);
        let mut out = Vec::with_capacity(n);
        let mut c = self.particles[0].1;
        let mut i = 0;
        for _ in 0..n {
            while u > c && i + 1 < n {
                i += 1;
                c += self.particles[i].1;
            }
            out.push((self.particles[i].0, step));
            u += step;
        }
        self.particles = out;
    }
}
