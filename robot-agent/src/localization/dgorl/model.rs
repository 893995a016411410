//! The log-distance path-loss model the RSSI edges are explained with.

use ipc_types::config::RadioConfig;
use serde::{Deserialize, Serialize};

/// Shortest range the model distinguishes (the `max(d, 0.1)` of the path-loss model).
pub const MIN_RANGE_M: f64 = 0.1;
pub(super) const MIN_RANGE_SQ: f64 = MIN_RANGE_M * MIN_RANGE_M;
/// Longest range [`RadioModel::range_from_rssi`] returns (keeps absurd RSSI finite).
const MAX_RANGE_M: f64 = 1.0e4;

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
