//! Parameters of the particle filter ([`PfConfig`]) and the choice of map it weighs against
//! ([`MapSource`]).

use ipc_types::config::OdomNoiseConfig;

use super::BeamLikelihood;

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
    /// [`reset`]: super::ParticleFilter::reset
    pub seed_radius_m: f64,
    /// Endpoints are evaluated this far beyond the measured range
    /// ([`crate::mapping::logodds::HIT_NUDGE_M`], half a cell): both own maps mark a return
    /// half a cell behind the wall surface it measured, so the filter looks for it there too
    /// (otherwise every wall would pull the endpoints half a cell towards it).
    pub endpoint_offset_m: f64,
    /// The wall-direction heading reference ([`super::heading`]; off by default).
    pub heading: super::heading::HeadingConfig,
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
            heading: super::heading::HeadingConfig::default(),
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
    /// [`reset`]: super::ParticleFilter::reset
    Own,
    /// The map passed to [`ParticleFilter::correct`](super::ParticleFilter::correct).
    Caller,
}
