//! Configuration structs with their documented defaults (DESIGN §5).
//!
//! One validated place for the simulation parameters the world-server uses and the parts
//! of them an agent may legitimately know as its own calibration (its body, its lidar, its
//! radio model). Every struct denies unknown fields so a typo in a config file is an error.

use serde::{Deserialize, Serialize};

pub use crate::limits::{MAX_BEAMS, MAX_ENVELOPE_BYTES, MAX_ROBOTS};

/// Differential-drive body (paper §VI: TurtleBot3 Burger-like).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    pub radius_m: f64,
    pub max_v_mps: f64,
    pub max_omega_rps: f64,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            radius_m: 0.105,
            max_v_mps: 0.2,
            max_omega_rps: 0.8,
        }
    }
}

/// Planar lidar (paper §VI: 180° field of view, 5 m, 1500 beams, σ = 0.01 m, 5 Hz).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarConfig {
    pub fov_rad: f64,
    pub range_max_m: f64,
    pub beams: usize,
    pub sigma_m: f64,
    pub rate_hz: f64,
}

impl Default for LidarConfig {
    fn default() -> Self {
        Self {
            fov_rad: std::f64::consts::PI,
            range_max_m: 5.0,
            beams: 1500,
            sigma_m: 0.01,
            rate_hz: 5.0,
        }
    }
}

impl LidarConfig {
    pub fn angle_min_rad(&self) -> f64 {
        -self.fov_rad / 2.0
    }
    pub fn angle_increment_rad(&self) -> f64 {
        if self.beams > 1 {
            self.fov_rad / (self.beams - 1) as f64
        } else {
            0.0
        }
    }
    /// A scan header with this lidar's geometry (`beams`, angles, range); robot, tick and
    /// time left at zero for the caller to fill.
    pub fn scan_header(&self) -> crate::msg::ScanHeader {
        crate::msg::ScanHeader {
            beams: self.beams.min(u32::MAX as usize) as u32,
            angle_min_rad: self.angle_min_rad() as f32,
            angle_increment_rad: self.angle_increment_rad() as f32,
            range_max_m: self.range_max_m as f32,
            ..Default::default()
        }
    }
}

/// Odometry noise, the velocity-proportional α-model of Probabilistic Robotics (Thrun et
/// al., Table 5.5, odometry motion model): per control step, rotation noise variance
/// `α1·δrot² + α2·δtrans²` and translation noise variance `α3·δtrans² + α4·δrot²`.
/// The defaults make dead reckoning drift by decimetres over a bookstore run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdomNoiseConfig {
    pub alpha1: f64,
    pub alpha2: f64,
    pub alpha3: f64,
    pub alpha4: f64,
}

impl Default for OdomNoiseConfig {
    fn default() -> Self {
        Self {
            alpha1: 0.002,
            alpha2: 0.002,
            alpha3: 0.002,
            alpha4: 0.001,
        }
    }
}

/// Radio model: log-distance path loss
/// `P(d) = P0 − 10·n·log10(d/1 m) − W·walls + shadowing + fading` (DESIGN §5).
///
/// Defaults: `P0 = −40 dBm` at 1 m (2.4 GHz, 0 dBm transmitter), indoor exponent `n = 3.5`,
/// `W = 6 dB` per wall crossing counted on the world grid (at most 8), a fixed shadowing
/// field of σ = 3 dB correlated over 2 m, per-message fading σ = 2 dB, sensitivity −85 dBm,
/// full delivery above −77 dBm with delivery probability falling linearly to 0 at the
/// sensitivity. In the bookstore (mean power, no shadowing or fading): a line of sight
/// holds across the whole building (19.3 m) and is fully delivered to 11.4 m; at 8 m two
/// shelves degrade a link to ~18 % delivery and three break it; at 4 m four break it;
/// about 40 % of random pairs of reachable cells are out of range
/// (`world-server` test `bookstore_link_budget`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RadioConfig {
    pub p0_dbm: f64,
    pub path_loss_exponent: f64,
    pub wall_loss_db: f64,
    pub max_walls: u32,
    pub shadowing_sigma_db: f64,
    pub shadowing_correlation_m: f64,
    pub fading_sigma_db: f64,
    pub sensitivity_dbm: f64,
    pub full_delivery_dbm: f64,
}

impl Default for RadioConfig {
    fn default() -> Self {
        Self {
            p0_dbm: -40.0,
            path_loss_exponent: 3.5,
            wall_loss_db: 6.0,
            max_walls: 8,
            shadowing_sigma_db: 3.0,
            shadowing_correlation_m: 2.0,
            fading_sigma_db: 2.0,
            sensitivity_dbm: -85.0,
            full_delivery_dbm: -77.0,
        }
    }
}

/// The simulation clock (DESIGN §3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClockConfig {
    /// Fixed physics step.
    pub physics_dt_s: f64,
    /// One control tick: sensors are published, agents answer with a command.
    pub control_period_s: f64,
    /// Lockstep: how long the world waits for a live agent's command before it stops that
    /// robot and carries on without it (wall-clock milliseconds).
    pub agent_timeout_ms: u64,
    /// How long the world waits at start-up for every agent to say hello.
    pub startup_timeout_ms: u64,
}

impl Default for ClockConfig {
    fn default() -> Self {
        Self {
            physics_dt_s: 0.02,
            control_period_s: 0.2,
            agent_timeout_ms: 3000,
            startup_timeout_ms: 60_000,
        }
    }
}

impl ClockConfig {
    pub fn substeps(&self) -> usize {
        ((self.control_period_s / self.physics_dt_s).round() as usize).max(1)
    }

    /// The default clock for a team of `robots` on one host: `agent_timeout_ms` grows by
    /// its 3 s for every 8 robots started (16 robots: 6 s, 64: 24 s). The agents share the
    /// host's cores, so a tick's wall time grows with the team: at 64 robots on 2 cores one
    /// tick took up to 5 s while every agent made its first solves, and a 3 s clock marked
    /// working agents absent (their robots stood still and the lockstep run was no longer
    /// reproducible). A config given with `--config` is used as it is.
    pub fn for_team(self, robots: usize) -> Self {
        let eights = robots.div_ceil(8).max(1) as u64;
        Self {
            agent_timeout_ms: self.agent_timeout_ms.saturating_mul(eights),
            ..self
        }
    }
}

/// Everything the world-server simulates.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    pub robot: RobotConfig,
    pub lidar: LidarConfig,
    pub odom_noise: OdomNoiseConfig,
    pub radio: RadioConfig,
    pub clock: ClockConfig,
}

/// Exploration strategy of the agents (`--strategy`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    NearestFrontier,
    /// RRT frontier detection with market assignment (rrt_exploration).
    Rrt,
    /// Frontiers inside the robot's own Voronoi cell of the team (Hu et al.).
    Voronoi,
    /// SEAL: Algorithm 2 linearized-convex-hull region goals, chosen by gain − travel −
    /// overlap with neighbours' goals, with a barrier-certificate velocity filter.
    Seal,
    /// Multi-robot multi-target potential field (Yu et al., SMMR-Explore; Explore-Bench's
    /// MMPF): wave-front attraction of every frontier weighted by its size, repulsion of
    /// teammates, gradient descent to a frontier.
    Mmpf,
    /// Coordinated cost-utility frontiers (Burgard et al. 2005): utility − β·travel, the
    /// utility of frontiers near a teammate's announced goal discounted by the chance that
    /// teammate sees them.
    Utility,
}

/// How an agent knows where it and its neighbours are (`--localization`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Localization {
    /// Baseline: dead reckoning from start poses the orchestrator hands over; neighbours'
    /// frames are aligned with those start poses.
    KnownStart,
    /// Baseline: dead reckoning only; neighbours' frames are unknown, so their maps are not
    /// fused and their positions are not estimated.
    Odometry,
    /// Baseline: dead reckoning for the own pose, neighbours' frames from the RSSI pose
    /// graph alone (DGORL, no map coupling).
    Dgorl,
    /// SEAL: particle-filter own pose against the own map belief, DGORL frames coupled with
    /// the maps (wall attenuation in the RSSI likelihood, map-overlap scoring and refinement).
    Seal,
    /// Baseline "SLAM with known start poses" (the paper's SLAM+RRT stack): the own pose by
    /// the same particle filter against the own map, the neighbours' frames from the start
    /// poses the orchestrator hands over; no RSSI.
    SlamKnownStart,
}

impl Localization {
    /// Whether the mode is handed the team's start poses.
    pub fn uses_known_starts(&self) -> bool {
        matches!(
            self,
            Localization::KnownStart | Localization::SlamKnownStart
        )
    }
}

/// Map representation (`--mapping`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mapping {
    LogOdds,
    /// SEAL's Gaussian-process exploration map (DESIGN §6.1–6.3).
    Gp,
}

/// A `--strategy`, `--localization` or `--mapping` value that names no mode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown value {value:?}; expected one of: {}", expected.join(", "))]
pub struct UnknownName {
    pub value: String,
    pub expected: &'static [&'static str],
}

macro_rules! kebab_names {
    ($t:ty { $($v:ident => $s:literal),* $(,)? }) => {
        impl $t {
            pub fn as_str(&self) -> &'static str {
                match self { $(Self::$v => $s),* }
            }
            pub fn all() -> &'static [&'static str] { &[$($s),*] }
        }
        impl std::str::FromStr for $t {
            type Err = UnknownName;
            fn from_str(s: &str) -> Result<Self, UnknownName> {
                match s {
                    $($s => Ok(Self::$v),)*
                    other => Err(UnknownName {
                        value: other.to_string(),
                        expected: Self::all(),
                    }),
                }
            }
        }
        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

kebab_names!(Strategy { NearestFrontier => "nearest-frontier", Rrt => "rrt", Voronoi => "voronoi", Seal => "seal", Mmpf => "mmpf", Utility => "utility" });
kebab_names!(Localization { KnownStart => "known-start", Odometry => "odometry", Dgorl => "dgorl", Seal => "seal", SlamKnownStart => "slam-known-start" });
kebab_names!(Mapping { LogOdds => "log-odds", Gp => "gp" });

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {

    #[test]
    fn scan_header_carries_the_lidar_geometry() {
        let h = LidarConfig::default().scan_header();
        assert_eq!(h.beams, 1500);
        assert_eq!(h.angle_min_rad, -std::f32::consts::FRAC_PI_2);
        let last = h.angle_min_rad + h.angle_increment_rad * 1499.0;
        assert!((last - std::f32::consts::FRAC_PI_2).abs() < 1e-5, "{last}");
        assert_eq!(h.range_max_m, 5.0);
        assert_eq!((h.robot_id, h.tick, h.sim_time_s), (0, 0, 0.0));
    }
    use super::*;

    #[test]
    fn names_round_trip() {
        assert_eq!(
            "nearest-frontier".parse::<Strategy>().unwrap(),
            Strategy::NearestFrontier
        );
        assert!("bogus".parse::<Mapping>().is_err());
    }

    #[test]
    fn the_default_clock_waits_longer_for_larger_teams() {
        let c = ClockConfig::default();
        let timeout = |n: usize| c.for_team(n).agent_timeout_ms;
        assert_eq!((timeout(0), timeout(1), timeout(8)), (3000, 3000, 3000));
        assert_eq!((timeout(9), timeout(16), timeout(64)), (6000, 6000, 24_000));
        assert_eq!(c.for_team(64).startup_timeout_ms, c.startup_timeout_ms);
    }
}
