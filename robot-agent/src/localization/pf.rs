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

use ipc_types::config::OdomNoiseConfig;
use ipc_types::frames::{normalize_angle, Pose2};
use ipc_types::scan::Scan;
use ipc_types::tiles::CELL_M;
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::field::{floor_fast, LikelihoodField, KNOWN};
use super::OccupancyView;
use crate::mapping::{cell_of, CellRect};

/// Parameters of the particle filter. See the module docs and the field docs for the
/// defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PfConfig {
    /// Number of particles (100: the posterior after a correction spans a few centimetres
    /// and a degree, which 100 particles cover; cost is linear in it).
    pub particles: usize,
    /// Beams with a return used per correction, evenly spaced over the returns (120 of the
    /// lidar's 1500: one every 1.5° of a 180° scan, far more than the scan's independent
    /// information; cost is linear in it).
    pub beams_used: usize,
    /// σ of the beam likelihood's Gaussian (the density blur or the distance kernel; 0.04 m,
    /// a little under a map cell, which dominates the lidar's 0.01 m noise; 0.03–0.05 m gave
    /// the same accuracy on the test tour).
    pub sigma_hit_m: f64,
    /// Distance-transform cap of the likelihood field (0.5 m: far beyond where the Gaussian
    /// matters, 10 σ).
    pub max_dist_m: f64,
    /// Weight of the Gaussian term (0.9).
    pub z_hit: f64,
    /// Constant floor of a beam's likelihood (0.1): an endpoint far from any wall (a person,
    /// another robot, a map error) costs a bounded amount.
    pub z_rand: f64,
    /// Likelihood of an endpoint in an unknown cell (0.4, the distance mixture's value at
    /// d ≈ 1.5 σ): unknown space neither confirms nor contradicts a pose, so it should beat
    /// an endpoint in known free space far from walls but never beat a good match.
    pub unknown_likelihood: f64,
    /// Divisor of the scan log-likelihood (8: a scan of 120 beams counts as ≈ 15
    /// independent measurements; see the module docs; 4–16 all gave the same accuracy on
    /// the test tour, lower values deplete the particles faster).
    pub temperature: f64,
    /// Resample when the effective sample size falls below this fraction of the particles
    /// (0.5, the usual choice).
    pub resample_ess_fraction: f64,
    /// Minimum translation since the last correction (0.01 m).
    pub min_trans_m: f64,
    /// Minimum rotation since the last correction (0.01 rad).
    pub min_rot_rad: f64,
    /// σ of the isotropic position jitter added per prediction while moving (0.002 m).
    pub jitter_xy_m: f64,
    /// σ of the yaw jitter added per prediction while moving (0.001 rad).
    pub jitter_yaw_rad: f64,
    /// The agent's own odometry calibration (the simulator's defaults).
    pub noise: OdomNoiseConfig,
    /// Multiplier of the α-model standard deviations (2: the calibration is never exact, and
    /// a too narrow proposal loses track while a too wide one only costs some accuracy).
    pub noise_inflation: f64,
    /// Seed of the filter's random stream.
    pub seed: u64,
    /// Position bin of the Eq. 14 entropy (0.05 m, the map resolution).
    pub entropy_bin_xy_m: f64,
    /// Yaw bin of the Eq. 14 entropy (2°).
    pub entropy_bin_yaw_rad: f64,
    /// Corrections are skipped while the field around the robot has fewer occupied cells
    /// (30: a couple of metres of wall).
    pub min_occupied_cells: usize,
    /// Corrections are skipped with fewer usable beams than this (10).
    pub min_beams: usize,
    /// Margin added to the lidar range and the key-frame distance for the likelihood window
    /// (0.3 m).
    pub field_margin_m: f64,
    /// Step-halving levels of the hill-climbing refinement of the estimate (5: from
    /// 2 cm / 0.01 rad down to 1.25 mm / 0.6 mrad; 0 disables it, which costs ≈ 30 % in
    /// accuracy on the test tour).
    pub refine_levels: usize,
    /// How the beam likelihood is derived from the map ([`BeamLikelihood::Density`]: ≈ 30 %
    /// lower error than the distance field on the test tour).
    pub likelihood: BeamLikelihood,
    /// Cap of the normalised hit density (2: a wall two cells thick is as good as it gets).
    pub density_cap: f64,
    /// Start the refinement at the previous refined estimate carried by the odometry (true).
    pub refine_from_track: bool,
    /// The likelihood table is rebuilt from the map when the estimate has moved this far
    /// from where it was last built (1 m; 0 rebuilds at every correction; 2 m was worse:
    /// too much new map missing from the table).
    pub keyframe_dist_m: f64,
    /// … or turned this much (1 rad).
    pub keyframe_yaw_rad: f64,
    /// Which map the scans are matched against ([`MapSource::Own`]).
    pub map_source: MapSource,
    /// Side of the filter's own scan map ([`crate::mapping::logodds::DEFAULT_EXTENT_M`],
    /// 64 m, like the agent's map).
    pub scan_map_extent_m: f64,
    /// Every this many beams go into the own scan map (1: all).
    pub scan_map_beam_stride: usize,
    /// Radius of the caller's map copied into the own scan map after a [`reset`] (12 m; after
    /// a checkpoint restore the own map continues the caller's, at low confidence so the
    /// filter's own scans take over within a few observations).
    ///
    /// [`reset`]: ParticleFilter::reset
    pub seed_radius_m: f64,
    /// Endpoints are evaluated this far beyond the measured range
    /// ([`crate::mapping::logodds::HIT_NUDGE_M`], half a cell): both own maps mark a return
    /// half a cell behind the wall surface it measured, so the filter looks for it there too
    /// (otherwise every wall would pull the endpoints half a cell towards it).
    pub endpoint_offset_m: f64,
}

impl Default for PfConfig {
    fn default() -> Self {
        Self {
            particles: 100,
            beams_used: 120,
            sigma_hit_m: 0.04,
            max_dist_m: 0.5,
            z_hit: 0.9,
            z_rand: 0.1,
            unknown_likelihood: 0.4,
            temperature: 8.0,
            resample_ess_fraction: 0.5,
            min_trans_m: 0.01,
            min_rot_rad: 0.01,
            jitter_xy_m: 0.002,
            jitter_yaw_rad: 0.001,
            noise: OdomNoiseConfig::default(),
            noise_inflation: 2.0,
            seed: 0x5ea1,
            entropy_bin_xy_m: 0.05,
            entropy_bin_yaw_rad: 2f64.to_radians(),
            min_occupied_cells: 30,
            min_beams: 10,
            field_margin_m: 0.3,
            refine_levels: 5,
            likelihood: BeamLikelihood::Density,
            density_cap: 2.0,
            refine_from_track: true,
            keyframe_dist_m: 1.0,
            keyframe_yaw_rad: 1.0,
            endpoint_offset_m: crate::mapping::logodds::HIT_NUDGE_M,
            map_source: MapSource::Own,
            scan_map_extent_m: crate::mapping::logodds::DEFAULT_EXTENT_M,
            scan_map_beam_stride: 1,
            seed_radius_m: 12.0,
        }
    }
}

/// Which map the particles are weighted against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapSource {
    /// The filter's own log-odds scan map ([`crate::mapping::LogOddsMap`]), into which every
    /// corrected scan is integrated at the posterior estimate (the map of the pose filter in
    /// the Rao-Blackwellized factorisation). With `--mapping log-odds` it is the same map the
    /// agent builds; with `--mapping gp` the GP belief view (0.1 m cells, smoothed, walls
    /// fattened towards the side they were seen from by an amount that depends on the
    /// incidence angle) cannot be matched self-consistently: the estimate and the map drift
    /// together (≈ 0.15–0.2 m RMS on the test tour, against ≈ 0.05 m with this map). The
    /// caller's map only seeds the scan map after a [`reset`] (checkpoint restore). Costs
    /// ≈ 0.4 ms per scan (1500 beams) and ≈ 5 MB for the 64 m square.
    ///
    /// [`reset`]: ParticleFilter::reset
    Own,
    /// The map passed to [`ParticleFilter::correct`].
    Caller,
}

/// Magnitude of the log-odds a seeded cell of the own scan map gets (20: occupied until two
/// misses, free until two hits).
const SEED_Q: i8 = 20;

/// The filter's own scan map (a wrapper so that `Debug` does not print a million cells).
#[derive(Clone)]
struct ScanMap(crate::mapping::LogOddsMap);

impl std::fmt::Debug for ScanMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ScanMap")
            .field("extent_m", &self.0.extent_m())
            .field("observed_cells", &self.0.observed_cells())
            .finish()
    }
}

impl OccupancyView for ScanMap {
    fn cell(&self, gx: i64, gy: i64) -> i8 {
        self.0.cell(gx, gy)
    }
}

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

pub use ipc_types::frames::decompose_motion;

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
    }

    /// The own scan map's value of a cell (0 in [`MapSource::Caller`] mode).
    pub fn scan_map_cell(&self, gx: i64, gy: i64) -> i8 {
        self.scan_map.as_ref().map_or(0, |m| m.0.cell(gx, gy))
    }

    /// Copies the caller's map within `seed_radius_m` of `at` into the (empty) own scan map.
    fn seed<V: OccupancyView + ?Sized>(&mut self, map: &V, at: Pose2) {
        use ipc_types::tiles::{split_cell, Tile, TileEncoding, TILE_AREA, TILE_CELLS};
        let Some(sm) = self.scan_map.as_mut() else {
            return;
        };
        let Some((gx, gy)) = cell_of(at.x_m, at.y_m) else {
            return;
        };
        let r = (self.cfg.seed_radius_m.clamp(0.0, 100.0) / CELL_M).ceil() as i64;
        let (tx0, _) = split_cell(gx - r);
        let (tx1, _) = split_cell(gx + r);
        let (ty0, _) = split_cell(gy - r);
        let (ty1, _) = split_cell(gy + r);
        let t = TILE_CELLS as i64;
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                let mut data = Vec::with_capacity(TILE_AREA);
                for cy in 0..t {
                    for cx in 0..t {
                        // Seeded cells keep their sign at low confidence, so the filter's own
                        // scans take over within a few observations.
                        let q = map.cell(tx as i64 * t + cx, ty as i64 * t + cy);
                        data.push(q.clamp(-SEED_Q, SEED_Q) as u8);
                    }
                }
                if data.iter().any(|&b| b != 0) {
                    sm.0.restore_tile(&Tile {
                        tx,
                        ty,
                        version: 0,
                        encoding: TileEncoding::LogOddsI8 as u8,
                        data,
                    });
                }
            }
        }
    }

    /// Integrates a scan into the own scan map at `pose` (every `scan_map_beam_stride`-th
    /// beam).
    fn integrate(&mut self, pose: Pose2, scan: &Scan) {
        let Some(sm) = self.scan_map.as_mut() else {
            return;
        };
        let k = self.cfg.scan_map_beam_stride.max(1);
        if k == 1 {
            sm.0.integrate_scan(pose, scan);
            return;
        }
        let sub = scan.strided(k);
        if let Ok(view) = sub.view() {
            sm.0.integrate_scan(pose, &view);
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

    fn gauss(&mut self, sigma: f64) -> f64 {
        if sigma > 0.0 && sigma.is_finite() {
            sigma * self.rng.sample::<f64, _>(StandardNormal)
        } else {
            0.0
        }
    }

    /// Propagates every particle by the odometry motion from `odom_prev` to `odom_now`
    /// (both in the odometry frame), sampling the α-model. Non-finite input and zero motion
    /// leave the particles untouched.
    pub fn predict(&mut self, odom_prev: Pose2, odom_now: Pose2) {
        if !odom_prev.is_finite() || !odom_now.is_finite() {
            return;
        }
        let (r1, t, r2) = decompose_motion(odom_prev, odom_now);
        if t == 0.0 && r1 == 0.0 && r2.abs() < 1e-12 {
            return;
        }
        self.since_trans_m += t.abs();
        self.since_rot_rad += r1.abs() + r2.abs();
        let a = self.cfg.noise;
        let k = self.cfg.noise_inflation.max(0.0);
        let s_r1 = k * (a.alpha1 * r1 * r1 + a.alpha2 * t * t).max(0.0).sqrt();
        let s_t = k
            * (a.alpha3 * t * t + a.alpha4 * (r1 * r1 + r2 * r2))
                .max(0.0)
                .sqrt();
        let s_r2 = k * (a.alpha1 * r2 * r2 + a.alpha2 * t * t).max(0.0).sqrt();
        let (jxy, jyaw) = (self.cfg.jitter_xy_m, self.cfg.jitter_yaw_rad);
        for i in 0..self.particles.len() {
            let r1h = r1 - self.gauss(s_r1);
            let th = t - self.gauss(s_t);
            let r2h = r2 - self.gauss(s_r2);
            let (jx, jy, jt) = (self.gauss(jxy), self.gauss(jxy), self.gauss(jyaw));
            let p = &mut self.particles[i].0;
            let heading = p.yaw_rad + r1h;
            *p = Pose2::new(
                p.x_m + th * heading.cos() + jx,
                p.y_m + th * heading.sin() + jy,
                p.yaw_rad + r1h + r2h + jt,
            );
        }
        if let Some(r) = self.refined {
            self.refined = Some(r.compose(&odom_prev.inverse().compose(&odom_now)));
        }
    }

    /// Weights the particles by a scan against `map` (see the module docs). `ranges` are the
    /// scan's ranges in metres; values above `range_max`, infinities, NaN and negative values
    /// are no returns and are skipped.
    pub fn correct<V: OccupancyView + ?Sized>(&mut self, map: &V, scan: &Scan) -> Correction {
        if self.since_trans_m < self.cfg.min_trans_m && self.since_rot_rad < self.cfg.min_rot_rad {
            return Correction::Skipped;
        }
        let points = scan_points(scan, self.cfg.beams_used, self.cfg.endpoint_offset_m);
        if points.len() < self.cfg.min_beams.max(1) {
            return Correction::Skipped;
        }
        let rmax = scan.range_max_m().min(30.0);
        let mean = self.mean();
        let Some((gx, gy)) = cell_of(mean.x_m, mean.y_m) else {
            return Correction::Skipped;
        };
        if self.scan_map.is_some() && !self.seeded {
            self.seed(map, mean);
            self.seeded = true;
        }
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
        if self.reference.as_ref().expect("just built").occupied < self.cfg.min_occupied_cells {
            // Too little map: the first scans build it (own scan map) at the estimate.
            if self.scan_map.is_some() {
                self.integrate(self.estimate(), scan);
                self.since_trans_m = 0.0;
                self.since_rot_rad = 0.0;
            }
            return Correction::Skipped;
        }
        let reference = self.reference.as_ref().expect("just built");
        let model = &reference.model;
        let inv_t = 1.0 / self.cfg.temperature.max(1e-6);
        let mut logw: Vec<f64> = self
            .particles
            .iter()
            .map(|(p, w)| w.max(1e-300).ln() + inv_t * model.scan_loglik(p, &points))
            .collect();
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
        let ess = 1.0 / sq;
        self.since_trans_m = 0.0;
        self.since_rot_rad = 0.0;
        self.corrections += 1;

        // Refine the estimate from the weighted mean, inside the cloud.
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
            let refined = refine(model, start, &points, self.cfg.refine_levels);
            if inside(&refined) {
                self.refined = Some(refined);
            }
        }

        let n = self.particles.len() as f64;
        let resampled = ess < self.cfg.resample_ess_fraction * n;
        if resampled {
            self.resample();
        }
        if self.scan_map.is_some() {
            self.integrate(self.estimate(), scan);
        }
        Correction::Updated { ess, resampled }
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

    /// Weighted mean of the particles (circular mean for yaw).
    pub fn mean(&self) -> Pose2 {
        let (mut x, mut y, mut s, mut c) = (0.0, 0.0, 0.0, 0.0);
        for (p, w) in &self.particles {
            x += w * p.x_m;
            y += w * p.y_m;
            s += w * p.yaw_rad.sin();
            c += w * p.yaw_rad.cos();
        }
        let yaw = if s == 0.0 && c == 0.0 {
            self.particles[0].0.yaw_rad
        } else {
            s.atan2(c)
        };
        Pose2::new(x, y, yaw)
    }

    /// The pose estimate: the refined mode of the last correction carried along by the
    /// odometry, or the weighted mean when there is none.
    pub fn estimate(&self) -> Pose2 {
        self.refined.unwrap_or_else(|| self.mean())
    }

    /// Weighted covariance of `(x, y, yaw)` about the weighted mean (yaw differences
    /// wrapped).
    pub fn covariance(&self) -> Matrix3<f64> {
        let m = self.mean();
        let mut cov = Matrix3::zeros();
        for (p, w) in &self.particles {
            let d = Vector3::new(
                p.x_m - m.x_m,
                p.y_m - m.y_m,
                normalize_angle(p.yaw_rad - m.yaw_rad),
            );
            cov += *w * d * d.transpose();
        }
        cov
    }

    /// Position standard deviation `sqrt(σxx + σyy)`.
    pub fn pose_sigma_m(&self) -> f64 {
        let c = self.covariance();
        (c[(0, 0)] + c[(1, 1)]).max(0.0).sqrt()
    }

    /// Paper Eq. 14 "in a discretized way": `H = −Σ_b ω_b ln ω_b`, with `ω_b` the normalised
    /// weight mass of the particles in pose bin `b` (bins of `entropy_bin_xy_m` ×
    /// `entropy_bin_xy_m` × `entropy_bin_yaw_rad`, anchored at the frame origin). 0 when every
    /// particle shares a bin, `ln N` for N equally weighted particles in distinct bins.
    pub fn entropy(&self) -> f64 {
        let bxy = self.cfg.entropy_bin_xy_m.max(1e-6);
        let byaw = self.cfg.entropy_bin_yaw_rad.max(1e-6);
        let mut bins: Vec<((i64, i64, i64), f64)> = self
            .particles
            .iter()
            .map(|(p, w)| {
                let key = (
                    (p.x_m / bxy).floor() as i64,
                    (p.y_m / bxy).floor() as i64,
                    (normalize_angle(p.yaw_rad) / byaw).floor() as i64,
                );
                (key, *w)
            })
            .collect();
        bins.sort_unstable_by_key(|b| b.0);
        let total: f64 = bins.iter().map(|b| b.1).sum();
        if total.is_nan() || total <= 0.0 {
            return 0.0;
        }
        let mut h = 0.0;
        let mut i = 0;
        while i < bins.len() {
            let mut mass = 0.0;
            let key = bins[i].0;
            while i < bins.len() && bins[i].0 == key {
                mass += bins[i].1;
                i += 1;
            }
            let p = mass / total;
            if p > 0.0 {
                h -= p * p.ln();
            }
        }
        h.max(0.0)
    }

    /// Pose confidence `exp(−H)` ∈ (0, 1] (1 when every particle shares a bin).
    pub fn confidence(&self) -> f64 {
        (-self.entropy()).exp()
    }
}

/// Endpoints `(x, y)` in the robot frame (ranges extended by `offset_m`) of up to
/// `max_beams` beams with a return, evenly spaced over the returns.
fn scan_points(scan: &Scan, max_beams: usize, offset_m: f64) -> Vec<(f64, f64)> {
    let rmax = scan.range_max_m();
    let valid: Vec<(f64, f64)> = scan
        .beams()
        .filter_map(|b| b.positive_hit(rmax).map(|r| (b.angle_rad(), r)))
        .collect();
    let m = valid.len();
    let take = max_beams.max(1).min(m);
    (0..take)
        .map(|k| {
            let (a, r) = valid[((2 * k + 1) * m) / (2 * take)];
            let r = r + offset_m;
            (r * a.cos(), r * a.sin())
        })
        .collect()
}

/// How the per-cell beam likelihood is derived from the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BeamLikelihood {
    /// The likelihood field of Thrun et al.: `z_hit·exp(−d²/2σ²) + z_rand` with `d` the
    /// distance to the nearest occupied cell centre.
    Distance,
    /// The occupied cells blurred by a Gaussian of σ = `sigma_hit_m` (a hit density),
    /// normalised so a one-cell-thick wall peaks at 1 and capped at `density_cap`:
    /// `z_hit·min(B/B_wall, cap) + z_rand`. Unlike the distance, which is flat (zero) across a
    /// wall that is two or three cells thick, the density peaks at the middle of the wall,
    /// so the likelihood keeps a sub-cell optimum.
    Density,
}

/// Per-cell beam log-likelihood table over the field window (cell centres).
#[derive(Clone)]
struct BeamModel {
    w: usize,
    h: usize,
    /// Continuous cell coordinate of the window's first cell centre.
    ox: f64,
    oy: f64,
    /// ln p per cell (unknown cells: ln max(p, unknown_likelihood)).
    ll: Vec<f32>,
    /// ln of the likelihood outside the window.
    outside: f64,
}

impl std::fmt::Debug for BeamModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BeamModel")
            .field("w", &self.w)
            .field("h", &self.h)
            .finish_non_exhaustive()
    }
}

impl BeamModel {
    fn new(cfg: &PfConfig, field: &LikelihoodField) -> Self {
        let sigma = cfg.sigma_hit_m.max(1e-3);
        let z_hit = cfg.z_hit.max(0.0);
        let z_rand = cfg.z_rand.max(1e-9);
        let unk = cfg.unknown_likelihood.max(1e-9);
        let (w, h) = (field.width(), field.height());
        let n = w * h;
        let mut ll = vec![0f32; n];
        match cfg.likelihood {
            BeamLikelihood::Distance => {
                let cap2 = field.cap2() as usize;
                let mut lk = Vec::with_capacity(cap2 + 1);
                let mut lu = Vec::with_capacity(cap2 + 1);
                for d2 in 0..=cap2 {
                    let d2m = d2 as f64 * CELL_M * CELL_M;
                    let p = if d2 == cap2 {
                        z_rand
                    } else {
                        z_hit * (-d2m / (2.0 * sigma * sigma)).exp() + z_rand
                    };
                    lk.push(p.ln() as f32);
                    lu.push(p.max(unk).ln() as f32);
                }
                for (i, l) in ll.iter_mut().enumerate() {
                    let d2 = field.d2_at_index(i) as usize;
                    *l = if field.flags_at_index(i) & KNOWN != 0 {
                        lk[d2]
                    } else {
                        lu[d2]
                    };
                }
            }
            BeamLikelihood::Density => {
                // Separable Gaussian blur of the occupancy (σ in cells), ±3σ.
                let sc = sigma / CELL_M;
                let r = (3.0 * sc).ceil() as usize;
                let kern: Vec<f32> = (0..=2 * r)
                    .map(|k| {
                        let d = k as f64 - r as f64;
                        (-d * d / (2.0 * sc * sc)).exp() as f32
                    })
                    .collect();
                let line: f32 = kern.iter().sum();
                let occ: Vec<f32> = (0..n)
                    .map(|i| {
                        if field.flags_at_index(i) & super::field::OCCUPIED != 0 {
                            1.0
                        } else {
                            0.0
                        }
                    })
                    .collect();
                let mut tmp = vec![0f32; n];
                for y in 0..h {
                    let row = &occ[y * w..(y + 1) * w];
                    let out = &mut tmp[y * w..(y + 1) * w];
                    for (x, &v) in row.iter().enumerate() {
                        if v == 0.0 {
                            continue;
                        }
                        let lo = x.saturating_sub(r);
                        let hi = (x + r).min(w - 1);
                        for (xx, o) in out.iter_mut().enumerate().take(hi + 1).skip(lo) {
                            *o += kern[xx + r - x];
                        }
                    }
                }
                let mut blur = vec![0f32; n];
                for y in 0..h {
                    let lo = y.saturating_sub(r);
                    let hi = (y + r).min(h - 1);
                    for yy in lo..=hi {
                        let k = kern[yy + r - y];
                        let src = &tmp[yy * w..(yy + 1) * w];
                        let dst = &mut blur[y * w..(y + 1) * w];
                        for (d, &s) in dst.iter_mut().zip(src) {
                            *d += k * s;
                        }
                    }
                }
                // A straight one-cell-thick wall along x blurs to Σ_x' kern(x − x') · kern(0)
                // = line on its cells: normalise by that.
                let norm = 1.0 / line;
                let cap = cfg.density_cap.max(1.0) as f32;
                const Q: usize = 256;
                let qmax = (cap * Q as f32) as usize;
                let lut_k: Vec<f32> = (0..=qmax)
                    .map(|q| (z_hit * q as f64 / Q as f64 + z_rand).ln() as f32)
                    .collect();
                let lut_u: Vec<f32> = (0..=qmax)
                    .map(|q| (z_hit * q as f64 / Q as f64 + z_rand).max(unk).ln() as f32)
                    .collect();
                for (i, (l, &b)) in ll.iter_mut().zip(&blur).enumerate() {
                    let q = (((b * norm).min(cap) * Q as f32) as usize).min(qmax);
                    *l = if field.flags_at_index(i) & KNOWN != 0 {
                        lut_k[q]
                    } else {
                        lut_u[q]
                    };
                }
            }
        }
        let r = field.rect();
        BeamModel {
            w,
            h,
            ox: r.min_gx as f64 + 0.5,
            oy: r.min_gy as f64 + 0.5,
            ll,
            outside: unk.ln(),
        }
    }

    /// Σ ln p over the scan points seen from pose `p`, the per-cell values interpolated
    /// bilinearly between cell centres (nearest cell at the window border).
    #[inline]
    fn scan_loglik(&self, p: &Pose2, points: &[(f64, f64)]) -> f64 {
        let (s, c) = p.yaw_rad.sin_cos();
        let inv = 1.0 / CELL_M;
        let (w, h) = (self.w, self.h);
        let mut ll = 0.0f64;
        for &(ex, ey) in points {
            let x = p.x_m + c * ex - s * ey;
            let y = p.y_m + s * ex + c * ey;
            let u = x * inv - self.ox;
            let v = y * inv - self.oy;
            let (u0, v0) = (floor_fast(u), floor_fast(v));
            if u0 >= 0.0 && v0 >= 0.0 && u0 + 1.0 < w as f64 && v0 + 1.0 < h as f64 {
                let (fu, fv) = ((u - u0) as f32, (v - v0) as f32);
                let i = v0 as usize * w + u0 as usize;
                let t = &self.ll;
                let top = t[i] + (t[i + 1] - t[i]) * fu;
                let bot = t[i + w] + (t[i + w + 1] - t[i + w]) * fu;
                ll += (top + (bot - top) * fv) as f64;
            } else {
                let (iu, iv) = (floor_fast(u + 0.5), floor_fast(v + 0.5));
                ll += if iu >= 0.0 && iv >= 0.0 && iu < w as f64 && iv < h as f64 {
                    self.ll[iv as usize * w + iu as usize] as f64
                } else {
                    self.outside
                };
            }
        }
        ll
    }
}

/// Hill climbing on the scan log-likelihood (the same bilinear per-cell table the particles
/// are weighted with) from `start`: try ± a step in x, y and yaw, move to the best
/// improvement, halve the steps when none improves; `levels` halvings from 0.02 m / 0.01 rad
/// (5 levels end at 1.25 mm / 0.6 mrad).
fn refine(model: &BeamModel, start: Pose2, points: &[(f64, f64)], levels: usize) -> Pose2 {
    let mut best = start;
    let mut best_ll = model.scan_loglik(&best, points);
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
                let l = model.scan_loglik(&c, points);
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::mapping::LogOddsMap;
    use ipc_types::msg::ScanHeader;

    /// The validated view of a test scan (the test worlds write valid headers).
    pub(crate) fn view<'a>(h: &ScanHeader, ranges: &'a [f32]) -> Scan<'a> {
        Scan::new(h, ranges).expect("valid test header")
    }

    /// A grid world at the map resolution (cell `(i, j)` covers `[i·CELL_M, (i+1)·CELL_M)`),
    /// with an exact grid raycaster.
    pub(crate) struct GridWorld {
        pub w: i64,
        pub h: i64,
        pub occ: Vec<bool>,
    }

    impl GridWorld {
        /// A `w_m` × `h_m` box with 0.1 m outer walls.
        pub fn new(w_m: f64, h_m: f64) -> Self {
            let (w, h) = ((w_m / CELL_M).round() as i64, (h_m / CELL_M).round() as i64);
            let mut g = GridWorld {
                w,
                h,
                occ: vec![false; (w * h) as usize],
            };
            g.fill(0.0, 0.0, w_m, 0.1);
            g.fill(0.0, h_m - 0.1, w_m, h_m);
            g.fill(0.0, 0.0, 0.1, h_m);
            g.fill(w_m - 0.1, 0.0, w_m, h_m);
            g
        }

        /// Marks the axis-aligned box `[x0, x1) × [y0, y1)` solid.
        pub fn fill(&mut self, x0: f64, y0: f64, x1: f64, y1: f64) {
            let c = |v: f64| (v / CELL_M).round() as i64;
            for j in c(y0).max(0)..c(y1).min(self.h) {
                for i in c(x0).max(0)..c(x1).min(self.w) {
                    self.occ[(j * self.w + i) as usize] = true;
                }
            }
        }

        /// Whether a cell is solid (outside the grid counts as solid).
        pub fn solid(&self, i: i64, j: i64) -> bool {
            i < 0 || j < 0 || i >= self.w || j >= self.h || self.occ[(j * self.w + i) as usize]
        }

        /// Exact distance along the ray to the first solid cell, `None` beyond `max`.
        pub fn raycast(&self, x: f64, y: f64, a: f64, max: f64) -> Option<f64> {
            let (dy, dx) = a.sin_cos();
            let (gx, gy) = (x / CELL_M, y / CELL_M);
            let (mut i, mut j) = (gx.floor() as i64, gy.floor() as i64);
            let (si, tdx, mut tmx) = if dx > 0.0 {
                (1, CELL_M / dx, ((i + 1) as f64 - gx) * CELL_M / dx)
            } else if dx < 0.0 {
                (-1, -CELL_M / dx, (i as f64 - gx) * CELL_M / dx)
            } else {
                (0, f64::INFINITY, f64::INFINITY)
            };
            let (sj, tdy, mut tmy) = if dy > 0.0 {
                (1, CELL_M / dy, ((j + 1) as f64 - gy) * CELL_M / dy)
            } else if dy < 0.0 {
                (-1, -CELL_M / dy, (j as f64 - gy) * CELL_M / dy)
            } else {
                (0, f64::INFINITY, f64::INFINITY)
            };
            let mut t = 0.0;
            loop {
                if self.solid(i, j) {
                    return Some(t);
                }
                if tmx < tmy {
                    t = tmx;
                    i += si;
                    tmx += tdx;
                } else {
                    t = tmy;
                    j += sj;
                    tmy += tdy;
                }
                if t > max {
                    return None;
                }
            }
        }

        /// A lidar scan (180°, `beams` beams, 5 m, σ = 0.01 m, no return = +∞) from a world
        /// pose, like the simulator's.
        pub fn scan(&self, p: Pose2, beams: usize, rng: &mut ChaCha8Rng) -> (ScanHeader, Vec<f32>) {
            let header = ScanHeader {
                beams: beams as u32,
                angle_min_rad: -std::f32::consts::FRAC_PI_2,
                angle_increment_rad: std::f32::consts::PI / (beams - 1) as f32,
                range_max_m: 5.0,
                ..Default::default()
            };
            let ranges = (0..beams)
                .map(|i| {
                    let a = p.yaw_rad
                        + header.angle_min_rad as f64
                        + i as f64 * header.angle_increment_rad as f64;
                    match self.raycast(p.x_m, p.y_m, a, 5.0) {
                        Some(r) => {
                            (r + 0.01 * rng.sample::<f64, _>(StandardNormal)).clamp(0.0, 5.0) as f32
                        }
                        None => f32::INFINITY,
                    }
                })
                .collect();
            (header, ranges)
        }
    }

    /// An asymmetric two-room building, 12 m × 9 m.
    pub(crate) fn building() -> GridWorld {
        let mut g = GridWorld::new(12.0, 9.0);
        // Dividing wall at x = 7 with a door at y ∈ [3.5, 4.7].
        g.fill(7.0, 0.0, 7.1, 3.5);
        g.fill(7.0, 4.7, 7.1, 9.0);
        // Pillars, boxes, a thin wall.
        g.fill(2.0, 2.0, 2.3, 2.3);
        g.fill(4.5, 6.0, 5.5, 6.4);
        g.fill(3.0, 4.5, 3.2, 7.5);
        g.fill(9.0, 2.0, 10.5, 2.6);
        g.fill(10.0, 6.0, 10.3, 8.0);
        g.fill(8.2, 6.8, 8.5, 7.1);
        g
    }

    /// A tour of both rooms (world frame, ≈ 39 m from `(1, 1)`), clear of every obstacle.
    pub(crate) const TOUR: [(f64, f64); 13] = [
        (5.5, 1.2),
        (6.0, 4.1),
        (8.0, 4.1),
        (11.0, 3.2),
        (11.2, 1.0),
        (8.5, 1.2),
        (8.5, 5.5),
        (8.0, 4.1),
        (6.0, 4.1),
        (4.0, 3.8),
        (4.0, 7.8),
        (1.5, 8.2),
        (1.2, 3.0),
    ];

    /// The true start pose of the tour.
    pub(crate) const START: Pose2 = Pose2 {
        x_m: 1.0,
        y_m: 1.0,
        yaw_rad: 0.3,
    };

    /// Drives a list of waypoints: the true pose per 0.2 s tick, with a turn-then-go
    /// controller (0.2 m/s, 0.8 rad/s).
    pub(crate) fn drive(start: Pose2, waypoints: &[(f64, f64)]) -> Vec<Pose2> {
        let dt = 0.2;
        let mut p = start;
        let mut out = vec![p];
        for &(wx, wy) in waypoints {
            for _ in 0..2000 {
                let d = (wx - p.x_m).hypot(wy - p.y_m);
                if d < 0.05 {
                    break;
                }
                let err = normalize_angle((wy - p.y_m).atan2(wx - p.x_m) - p.yaw_rad);
                let w = (2.0 * err).clamp(-0.8, 0.8);
                let v = if err.abs() < 0.3 {
                    0.2f64.min(d / dt)
                } else {
                    0.0
                };
                let yaw = p.yaw_rad + 0.5 * w * dt;
                p = Pose2::new(
                    p.x_m + v * dt * yaw.cos(),
                    p.y_m + v * dt * yaw.sin(),
                    p.yaw_rad + w * dt,
                );
                out.push(p);
            }
        }
        out
    }

    /// Noisy, biased odometry of a true trajectory (odom frame = the true start): the α-model
    /// with `alpha_scale` × the default α, a 1 % distance scale error and a heading bias of
    /// `yaw_bias` rad per metre — none of which the filter knows beyond the default α.
    pub(crate) fn odometry(
        truth: &[Pose2],
        alpha_scale: f64,
        yaw_bias: f64,
        seed: u64,
    ) -> Vec<Pose2> {
        let a = OdomNoiseConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut o = Pose2::IDENTITY;
        let mut out = vec![o];
        for w in truth.windows(2) {
            let (r1, t, r2) = decompose_motion(w[0], w[1]);
            let mut g = |var: f64| {
                if var > 0.0 {
                    (alpha_scale * var).sqrt() * rng.sample::<f64, _>(StandardNormal)
                } else {
                    0.0
                }
            };
            let r1h = r1 - g(a.alpha1 * r1 * r1 + a.alpha2 * t * t);
            let th = 1.01 * (t - g(a.alpha3 * t * t + a.alpha4 * (r1 * r1 + r2 * r2)));
            let r2h = r2 - g(a.alpha1 * r2 * r2 + a.alpha2 * t * t) + yaw_bias * t.abs();
            let h = o.yaw_rad + r1h;
            o = Pose2::new(
                o.x_m + th * h.cos(),
                o.y_m + th * h.sin(),
                o.yaw_rad + r1h + r2h,
            );
            out.push(o);
        }
        out
    }

    #[derive(Debug)]
    pub(crate) struct RunResult {
        pub pf_rms: f64,
        pub pf_final: f64,
        pub odom_rms: f64,
        pub odom_final: f64,
        pub path_m: f64,
        pub corrections: u64,
        pub skipped: u64,
        pub estimates: Vec<Pose2>,
        pub mean_us: f64,
    }

    /// The agent's map kinds.
    pub(crate) enum TestMap {
        LogOdds(LogOddsMap),
        Gp(Box<crate::mapping::GpMap>),
    }

    impl TestMap {
        pub fn cell(&self, gx: i64, gy: i64) -> i8 {
            match self {
                TestMap::LogOdds(m) => m.cell(gx, gy),
                TestMap::Gp(m) => m.cell(gx, gy),
            }
        }

        pub fn integrate(&mut self, p: Pose2, h: &ScanHeader, r: &[f32]) {
            match self {
                TestMap::LogOdds(m) => m.integrate_scan(p, &view(h, r)),
                TestMap::Gp(m) => m.integrate_scan(p, &view(h, r)),
            }
        }
    }

    /// A SLAM run over `ticks` of the tour (all when `None`): the filter localizes against a
    /// log-odds map that is integrated at the filter's own estimate after every scan (as the
    /// agent does), from odometry `(alpha_scale, yaw_bias, seed)`.
    pub(crate) fn run(cfg: PfConfig, ticks: Option<usize>, odom: (f64, f64, u64)) -> RunResult {
        run_on(cfg, ticks, odom, TestMap::LogOdds(LogOddsMap::new(40.0)))
    }

    /// As [`run`] on a given (empty) map.
    pub(crate) fn run_on(
        cfg: PfConfig,
        ticks: Option<usize>,
        odom: (f64, f64, u64),
        mut map: TestMap,
    ) -> RunResult {
        let world = building();
        let mut truth = drive(START, &TOUR);
        if let Some(t) = ticks {
            truth.truncate(t);
        }
        // The path keeps clear of every wall (robot radius 0.105 m).
        for p in &truth {
            for k in 0..16 {
                let a = k as f64 * std::f64::consts::TAU / 16.0;
                let (x, y) = (p.x_m + 0.15 * a.cos(), p.y_m + 0.15 * a.sin());
                assert!(
                    !world.solid((x / CELL_M).floor() as i64, (y / CELL_M).floor() as i64),
                    "test path hits a wall at {p:?}"
                );
            }
        }
        let odometry = odometry(&truth, odom.0, odom.1, odom.2);
        let mut rng = ChaCha8Rng::seed_from_u64(odom.2 ^ 0xabc);
        let mut pf = ParticleFilter::new(cfg, Pose2::IDENTITY);
        let (mut se_pf, mut se_odom, mut path, mut us) = (0.0, 0.0, 0.0, 0.0);
        let mut r = RunResult {
            pf_rms: 0.0,
            pf_final: 0.0,
            odom_rms: 0.0,
            odom_final: 0.0,
            path_m: 0.0,
            corrections: 0,
            skipped: 0,
            estimates: Vec::new(),
            mean_us: 0.0,
        };
        for k in 0..truth.len() {
            let want = START.inverse().compose(&truth[k]);
            if k > 0 {
                pf.predict(odometry[k - 1], odometry[k]);
                path += truth[k].distance_to(&truth[k - 1]);
            }
            let (header, ranges) = world.scan(truth[k], 720, &mut rng);
            let t0 = std::time::Instant::now();
            if pf.correct(&|gx, gy| map.cell(gx, gy), &view(&header, &ranges))
                == Correction::Skipped
            {
                r.skipped += 1;
            }
            us += t0.elapsed().as_secs_f64() * 1e6;
            let est = pf.estimate();
            map.integrate(est, &header, &ranges);
            r.estimates.push(est);
            let (e, eo) = (est.distance_to(&want), odometry[k].distance_to(&want));
            se_pf += e * e;
            se_odom += eo * eo;
            r.pf_final = e;
            r.odom_final = eo;
        }
        let n = truth.len() as f64;
        r.pf_rms = (se_pf / n).sqrt();
        r.odom_rms = (se_odom / n).sqrt();
        r.path_m = path;
        r.corrections = pf.corrections();
        r.mean_us = us / n;
        r
    }

    /// A log-odds map of the building built from scans at true poses, in the odom frame of
    /// [`START`].
    fn true_pose_map(rng: &mut ChaCha8Rng) -> LogOddsMap {
        let world = building();
        let mut map = LogOddsMap::new(40.0);
        for p in drive(START, &TOUR).iter().step_by(5) {
            let (header, ranges) = world.scan(*p, 720, rng);
            map.integrate_scan(START.inverse().compose(p), &view(&header, &ranges));
        }
        map
    }

    #[test]
    fn slam_beats_odometry() {
        // Odometry twice as noisy as the filter's calibration, 1 % scale error and a heading
        // bias of 0.002 rad/m; the map is built from the filter's own estimates.
        let r = run(PfConfig::default(), None, (2.0, 0.002, 99));
        let msg = format!("{r:?}").replace(&format!("{:?}", r.estimates), "..");
        eprintln!("{msg}");
        assert!(r.path_m > 30.0, "{msg}");
        assert!(
            r.odom_rms > 0.3 && r.odom_final > 0.5,
            "odometry should drift: {msg}"
        );
        assert!(r.pf_rms < 0.07, "{msg}");
        assert!(r.pf_rms < 0.2 * r.odom_rms, "{msg}");
        assert!(r.pf_final < 0.1 && r.pf_final < 0.2 * r.odom_final, "{msg}");
        // Stationary turns and the first scan are the only skips.
        assert!(
            r.corrections as f64 > 0.9 * r.estimates.len() as f64,
            "{msg}"
        );
    }

    #[test]
    fn slam_with_calibrated_odometry() {
        // The simulator's own noise (the filter's calibration), no bias.
        for seed in [3, 4] {
            let r = run(
                PfConfig {
                    seed,
                    ..Default::default()
                },
                None,
                (1.0, 0.0, seed),
            );
            let msg = format!(
                "seed {seed}: rms {:.3} final {:.3}, odom rms {:.3} final {:.3}",
                r.pf_rms, r.pf_final, r.odom_rms, r.odom_final
            );
            eprintln!("{msg}");
            assert!(r.pf_rms < 0.07 && r.pf_rms < 0.5 * r.odom_rms, "{msg}");
        }
    }

    #[test]
    fn slam_on_the_gp_map() {
        // SEAL's own map: the GP map's i8 view (0.1 m GP cells upsampled to 0.05 m).
        let map = TestMap::Gp(Box::new(crate::mapping::GpMap::new(
            40.0,
            crate::mapping::GpConfig::default(),
        )));
        let r = run_on(PfConfig::default(), None, (1.0, 0.0, 3), map);
        let msg = format!(
            "rms {:.3} final {:.3}, odom rms {:.3} final {:.3}, {} corrections, {:.0} µs",
            r.pf_rms, r.pf_final, r.odom_rms, r.odom_final, r.corrections, r.mean_us
        );
        eprintln!("gp: {msg}");
        assert!(r.pf_rms < 0.07 && r.pf_rms < 0.3 * r.odom_rms, "{msg}");
    }

    #[test]
    fn tracks_on_a_given_map() {
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let logodds = true_pose_map(&mut rng);
        let map = |gx: i64, gy: i64| logodds.cell(gx, gy);
        let world = building();
        let truth = drive(START, &TOUR);
        let odom = odometry(&truth, 2.0, 0.002, 5);
        let mut pf = ParticleFilter::new(
            PfConfig {
                map_source: MapSource::Caller,
                ..Default::default()
            },
            Pose2::IDENTITY,
        );
        let (mut se, mut se_odom) = (0.0, 0.0);
        for k in 0..truth.len() {
            if k > 0 {
                pf.predict(odom[k - 1], odom[k]);
            }
            let (header, ranges) = world.scan(truth[k], 720, &mut rng);
            pf.correct(&map, &view(&header, &ranges));
            let want = START.inverse().compose(&truth[k]);
            se += pf.estimate().distance_to(&want).powi(2);
            se_odom += odom[k].distance_to(&want).powi(2);
        }
        let n = truth.len() as f64;
        let (rms, rms_odom) = ((se / n).sqrt(), (se_odom / n).sqrt());
        assert!(
            rms < 0.03 && rms < 0.1 * rms_odom,
            "rms {rms:.3} odom {rms_odom:.3}"
        );
    }

    #[test]
    fn entropy_and_confidence() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let logodds = true_pose_map(&mut rng);
        let map = |gx: i64, gy: i64| logodds.cell(gx, gy);
        let world = building();
        let p0 = START.inverse().compose(&Pose2::new(0.8, 6.8, -0.4));
        let caller = PfConfig {
            map_source: MapSource::Caller,
            ..Default::default()
        };
        let mut pf = ParticleFilter::new(caller, p0);
        // All particles in one bin.
        assert_eq!(pf.entropy(), 0.0);
        assert_eq!(pf.confidence(), 1.0);
        assert!(pf.pose_sigma_m() < 1e-9);
        // Moving without corrections spreads the cloud.
        let mut truth = START.compose(&p0);
        let mut odom = p0;
        for _ in 0..40 {
            let next = Pose2::new(
                truth.x_m + 0.04 * truth.yaw_rad.cos(),
                truth.y_m + 0.04 * truth.yaw_rad.sin(),
                truth.yaw_rad + 0.01,
            );
            let o2 = odom.compose(&truth.inverse().compose(&next));
            pf.predict(odom, o2);
            odom = o2;
            truth = next;
        }
        let (h_spread, c_spread, s_spread) = (pf.entropy(), pf.confidence(), pf.pose_sigma_m());
        eprintln!("spread: H {h_spread:.2} conf {c_spread:.3} sigma {s_spread:.3}");
        assert!(
            h_spread > 2.0 && h_spread <= (100f64).ln() + 1e-9,
            "{h_spread}"
        );
        assert!(c_spread < 0.15, "{c_spread}");
        // Corrections at the same place concentrate it again (a small motion each time so
        // they are not skipped).
        for _ in 0..5 {
            let next = Pose2::new(
                truth.x_m + 0.02 * truth.yaw_rad.cos(),
                truth.y_m + 0.02 * truth.yaw_rad.sin(),
                truth.yaw_rad,
            );
            let o2 = odom.compose(&truth.inverse().compose(&next));
            pf.predict(odom, o2);
            odom = o2;
            truth = next;
            let (header, ranges) = world.scan(truth, 720, &mut rng);
            assert!(matches!(
                pf.correct(&map, &view(&header, &ranges)),
                Correction::Updated { .. }
            ));
        }
        eprintln!(
            "corrected: H {:.2} conf {:.3} sigma {:.3} err {:.3}",
            pf.entropy(),
            pf.confidence(),
            pf.pose_sigma_m(),
            pf.estimate().distance_to(&START.inverse().compose(&truth))
        );
        assert!(
            pf.confidence() > 2.0 * c_spread,
            "{} vs {c_spread}",
            pf.confidence()
        );
        assert!(
            pf.pose_sigma_m() < 0.5 * s_spread,
            "{} vs {s_spread}",
            pf.pose_sigma_m()
        );
        let want = START.inverse().compose(&truth);
        assert!(
            pf.estimate().distance_to(&want) < 0.03,
            "{:?} vs {want:?}",
            pf.estimate()
        );
        // The covariance is a symmetric positive semi-definite matrix consistent with σ.
        let c = pf.covariance();
        assert!((c - c.transpose()).norm() < 1e-15);
        assert!(c.symmetric_eigenvalues().iter().all(|&e| e > -1e-12));
        assert!(((c[(0, 0)] + c[(1, 1)]).sqrt() - pf.pose_sigma_m()).abs() < 1e-12);
        let wsum: f64 = pf.particles().iter().map(|p| p.1).sum();
        assert!((wsum - 1.0).abs() < 1e-9);
    }

    #[test]
    fn skips_while_stationary_and_without_map() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let logodds = true_pose_map(&mut rng);
        let map = |gx: i64, gy: i64| logodds.cell(gx, gy);
        let world = building();
        let p0 = Pose2::new(1.0, 0.5, 0.0);
        let (header, ranges) = world.scan(START.compose(&p0), 720, &mut rng);
        let caller = PfConfig {
            map_source: MapSource::Caller,
            ..Default::default()
        };
        let mut pf = ParticleFilter::new(caller, p0);
        // No motion since the start.
        assert_eq!(
            pf.correct(&map, &view(&header, &ranges)),
            Correction::Skipped
        );
        pf.predict(p0, p0);
        assert_eq!(
            pf.correct(&map, &view(&header, &ranges)),
            Correction::Skipped
        );
        // Tiny motions below both thresholds.
        let p1 = Pose2::new(1.004, 0.5, 0.003);
        pf.predict(p0, p1);
        assert_eq!(
            pf.correct(&map, &view(&header, &ranges)),
            Correction::Skipped
        );
        // Enough motion, but an empty map: skipped, and nothing moves.
        let p2 = Pose2::new(1.02, 0.5, 0.003);
        pf.predict(p1, p2);
        let empty = |_: i64, _: i64| 0i8;
        let before = pf.particles().to_vec();
        assert_eq!(
            pf.correct(&empty, &view(&header, &ranges)),
            Correction::Skipped
        );
        assert_eq!(pf.particles(), &before[..]);
        // With the map it corrects, then skips the same scan again.
        assert!(matches!(
            pf.correct(&map, &view(&header, &ranges)),
            Correction::Updated { .. }
        ));
        assert_eq!(
            pf.correct(&map, &view(&header, &ranges)),
            Correction::Skipped
        );
        // A pure rotation above the threshold counts as motion.
        let p3 = Pose2::new(1.02, 0.5, 0.02);
        pf.predict(p2, p3);
        assert!(matches!(
            pf.correct(&map, &view(&header, &ranges)),
            Correction::Updated { .. }
        ));
    }

    #[test]
    fn non_finite_ranges_are_ignored() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let logodds = true_pose_map(&mut rng);
        let map = |gx: i64, gy: i64| logodds.cell(gx, gy);
        let world = building();
        let p0 = START.inverse().compose(&Pose2::new(3.0, 3.0, 0.5));
        let (header, clean) = world.scan(START.compose(&p0), 720, &mut rng);
        // Every other beam garbage: NaN, ±∞, negative, beyond range_max.
        let garbage = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1.0, 7.5];
        let dirty: Vec<f32> = clean
            .iter()
            .enumerate()
            .map(|(i, &r)| {
                if i % 2 == 1 {
                    garbage[(i / 2) % garbage.len()]
                } else {
                    r
                }
            })
            .collect();
        let pts = scan_points(&view(&header, &dirty), 1000, 0.0);
        assert!(pts.iter().all(|p| p.0.is_finite() && p.1.is_finite()));
        let valid = clean.iter().step_by(2).filter(|r| r.is_finite()).count();
        assert_eq!(pts.len(), valid);
        let start = Pose2::new(p0.x_m + 0.03, p0.y_m - 0.02, p0.yaw_rad + 0.01);
        let caller = PfConfig {
            map_source: MapSource::Caller,
            ..Default::default()
        };
        let mut pf = ParticleFilter::new(caller, start);
        let p1 = Pose2::new(start.x_m + 0.02, start.y_m, start.yaw_rad);
        pf.predict(start, p1);
        assert!(matches!(
            pf.correct(&map, &view(&header, &dirty)),
            Correction::Updated { .. }
        ));
        let e = pf.estimate();
        assert!(
            e.is_finite()
                && pf
                    .particles()
                    .iter()
                    .all(|(p, w)| p.is_finite() && w.is_finite())
        );
        // Nothing but garbage: skipped.
        let all_bad = vec![f32::NAN; 720];
        let p2 = Pose2::new(p1.x_m + 0.02, p1.y_m, p1.yaw_rad);
        pf.predict(p1, p2);
        assert_eq!(
            pf.correct(&map, &view(&header, &all_bad)),
            Correction::Skipped
        );
        // Bad headers and non-finite odometry are ignored too.
        let bad_header = ScanHeader {
            range_max_m: f32::NAN,
            ..header
        };
        assert!(Scan::new(&bad_header, &clean).is_err());
        let before = pf.particles().to_vec();
        pf.predict(p2, Pose2::new(f64::NAN, 0.0, 0.0));
        assert_eq!(pf.particles(), &before[..]);
    }

    #[test]
    fn own_scan_map_starts_empty_and_reset_seeds_it() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let logodds = true_pose_map(&mut rng);
        let map = |gx: i64, gy: i64| logodds.cell(gx, gy);
        let world = building();
        let p0 = START.inverse().compose(&Pose2::new(2.0, 6.0, 0.0));
        let (header, ranges) = world.scan(START.compose(&p0), 720, &mut rng);
        let p1 = p0.compose(&Pose2::new(0.02, 0.0, 0.0));
        // A new filter builds its own map: the first scan is integrated, not matched.
        let mut pf = ParticleFilter::new(PfConfig::default(), p0);
        pf.predict(p0, p1);
        assert_eq!(
            pf.correct(&map, &view(&header, &ranges)),
            Correction::Skipped
        );
        let (gx, gy) = cell_of(p1.x_m, p1.y_m).unwrap();
        assert!(pf.scan_map_cell(gx, gy) < 0, "the robot's cell is free");
        // The next scan matches against it.
        let p2 = p1.compose(&Pose2::new(0.02, 0.0, 0.0));
        pf.predict(p1, p2);
        assert!(matches!(
            pf.correct(&map, &view(&header, &ranges)),
            Correction::Updated { .. }
        ));
        // After a reset (checkpoint restore) the own map continues the caller's, at low
        // confidence: a far wall this scan never saw is there at once.
        pf.reset(p2);
        let p3 = p2.compose(&Pose2::new(0.02, 0.0, 0.0));
        pf.predict(p2, p3);
        assert!(matches!(
            pf.correct(&map, &view(&header, &ranges)),
            Correction::Updated { .. }
        ));
        let far_wall = START.inverse().transform_point(6.0, 0.06);
        let (wx, wy) = cell_of(far_wall.0, far_wall.1).unwrap();
        let near = (-2..=2)
            .flat_map(|a| (-2..=2).map(move |b| (a, b)))
            .map(|(a, b)| pf.scan_map_cell(wx + a, wy + b))
            .max()
            .unwrap();
        assert_eq!(near, SEED_Q, "seeded wall at {far_wall:?}");
        // Caller mode keeps no map.
        let caller = ParticleFilter::new(
            PfConfig {
                map_source: MapSource::Caller,
                ..Default::default()
            },
            p0,
        );
        assert_eq!(caller.scan_map_cell(gx, gy), 0);
    }

    #[test]
    fn deterministic_for_a_seed() {
        let a = run(PfConfig::default(), Some(150), (2.0, 0.002, 7));
        let b = run(PfConfig::default(), Some(150), (2.0, 0.002, 7));
        assert_eq!(a.estimates, b.estimates);
        let c = run(
            PfConfig {
                seed: 12345,
                ..Default::default()
            },
            Some(150),
            (2.0, 0.002, 7),
        );
        assert_ne!(a.estimates, c.estimates);
    }

    #[test]
    fn reset_and_motion_model() {
        let mut pf = ParticleFilter::new(
            PfConfig {
                particles: 0,
                ..Default::default()
            },
            Pose2::IDENTITY,
        );
        assert_eq!(pf.particles().len(), 1);
        pf = ParticleFilter::new(PfConfig::default(), Pose2::IDENTITY);
        // Forward 1 m in 25 steps: the cloud's mean follows the odometry.
        let mut o = Pose2::IDENTITY;
        for _ in 0..25 {
            let n = o.compose(&Pose2::new(0.04, 0.0, 0.004));
            pf.predict(o, n);
            o = n;
        }
        let m = pf.mean();
        assert!(m.distance_to(&o) < 0.03, "{m:?} vs {o:?}");
        assert!(pf.pose_sigma_m() > 0.002);
        // Backward motion is a negative translation, not a half turn.
        let (r1, t, r2) = decompose_motion(Pose2::IDENTITY, Pose2::new(-0.05, 0.0, 0.0));
        assert_eq!((r1, t, r2), (0.0, -0.05, 0.0));
        let back = o.compose(&Pose2::new(-0.04, 0.0, 0.0));
        let before = pf.mean();
        pf.predict(o, back);
        let after = pf.mean();
        assert!((before.yaw_rad - after.yaw_rad).abs() < 0.02);
        // Reset puts every particle at the pose with equal weights.
        let p = Pose2::new(3.0, -2.0, 1.0);
        pf.reset(p);
        assert!(pf
            .particles()
            .iter()
            .all(|&(q, w)| q == p && (w - 0.01).abs() < 1e-12));
        assert!(pf.estimate().distance_to(&p) < 1e-9);
        assert_eq!(pf.entropy(), 0.0);
        pf.reset(Pose2::new(f64::NAN, 0.0, 0.0));
        assert!(pf.estimate().distance_to(&p) < 1e-9);
    }

    #[test]
    fn resampling_is_systematic() {
        let mut pf = ParticleFilter::new(
            PfConfig {
                particles: 4,
                ..Default::default()
            },
            Pose2::IDENTITY,
        );
        pf.particles = vec![
            (Pose2::new(0.0, 0.0, 0.0), 0.5),
            (Pose2::new(1.0, 0.0, 0.0), 0.25),
            (Pose2::new(2.0, 0.0, 0.0), 0.25),
            (Pose2::new(3.0, 0.0, 0.0), 0.0),
        ];
        pf.resample();
        let xs: Vec<f64> = pf.particles().iter().map(|p| p.0.x_m).collect();
        assert_eq!(xs, vec![0.0, 0.0, 1.0, 2.0]);
        assert!(pf.particles().iter().all(|p| p.1 == 0.25));
    }

    #[test]
    fn refinement_reaches_sub_cell_accuracy() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let logodds = true_pose_map(&mut rng);
        let map = |gx: i64, gy: i64| logodds.cell(gx, gy);
        let world = building();
        for mode in [BeamLikelihood::Density, BeamLikelihood::Distance] {
            let cfg = PfConfig {
                likelihood: mode,
                ..Default::default()
            };
            let mut errs = Vec::new();
            // Poses that see walls across both axes (along a single wall the likelihood is
            // flat, and so is any refinement).
            for truth_w in [
                Pose2::new(2.0, 6.0, 0.0),
                Pose2::new(5.0, 5.0, 2.0),
                Pose2::new(9.5, 4.0, -1.0),
            ] {
                let (header, ranges) = world.scan(truth_w, 720, &mut rng);
                let truth = START.inverse().compose(&truth_w);
                let pts = scan_points(&view(&header, &ranges), 120, cfg.endpoint_offset_m);
                let (gx, gy) = cell_of(truth.x_m, truth.y_m).unwrap();
                let field = LikelihoodField::build(&map, CellRect::point(gx, gy).expand(110), 0.5);
                let model = BeamModel::new(&cfg, &field);
                let start = Pose2::new(truth.x_m + 0.03, truth.y_m - 0.02, truth.yaw_rad + 0.01);
                let r = refine(&model, start, &pts, 5);
                assert!(model.scan_loglik(&r, &pts) >= model.scan_loglik(&start, &pts));
                errs.push((
                    r.distance_to(&truth),
                    normalize_angle(r.yaw_rad - truth.yaw_rad).abs(),
                ));
            }
            eprintln!("{mode:?}: {errs:?}");
            // From 0.036 m / 0.01 rad off to the likelihood's optimum, about a centimetre from
            // the truth with this map (every fifth scan of the tour at its true pose).
            let lim = if mode == BeamLikelihood::Density {
                0.025
            } else {
                0.03
            };
            assert!(
                errs.iter().all(|&(e, y)| e < lim && y < 0.01),
                "{mode:?}: {errs:?}"
            );
        }
    }
}
