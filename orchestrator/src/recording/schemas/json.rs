//! The plot-able messages without a well-known schema, as JSON (message encoding `json`)
//! with a JSON Schema (`jsonschema`): Foxglove's Plot panel reads paths such as
//! `/robot_0/metrics.cpu_percent` or `/robot_1/radio.links[:]{peer==0}.rssi_dbm` from them,
//! and the replay decodes them with serde.

use serde::{Deserialize, Serialize};

/// `/robot_i/radio`: what robot i's radio hears this tick (world → agent i).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RadioView {
    pub robot: usize,
    pub sim_time_s: f64,
    pub links: Vec<RadioLinkView>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RadioLinkView {
    pub peer: u32,
    /// Received power above the sensitivity.
    pub in_range: bool,
    /// A share envelope sent by `peer` in the previous tick reaches this robot.
    pub delivered: bool,
    /// Received signal strength (only when in range).
    pub rssi_dbm: Option<f32>,
}

/// `/robot_i/metrics`: the agent process and what it reports of itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentMetrics {
    pub robot: usize,
    pub sim_time_s: f64,
    pub state: String,
    pub alive: bool,
    pub pid: u32,
    pub restarts: u32,
    /// CPU of the live process over the last metering interval (% of one core, wall time).
    pub cpu_percent: f64,
    pub rss_mb: f64,
    /// Share-envelope bytes, summed over incarnations.
    pub bytes_sent: u64,
    pub bytes_received: u64,
    pub bytes_out_per_s: f64,
    pub bytes_in_per_s: f64,
    /// From the agent's last status.
    pub explored_cells: Option<u64>,
    pub frontiers: Option<u32>,
    pub pose_sigma_m: Option<f64>,
    pub pose_entropy: Option<f64>,
    pub neighbours_in_range: Option<u32>,
    /// True path length and contacts so far.
    pub distance_m: f64,
    pub collisions: u32,
}

/// `/team/progress`: the observer's progress sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeamProgress {
    pub sim_time_s: f64,
    /// Share of the reachable free cells the team's maps mark explored (DESIGN §7).
    pub explored_fraction: f64,
    /// Share of the reachable free cells some lidar has swept (ground truth).
    pub lidar_coverage_fraction: f64,
}

pub const RADIO_SCHEMA: &str = r#"{
  "title": "seal.RadioView", "type": "object",
  "properties": {
    "robot": {"type": "integer"}, "sim_time_s": {"type": "number"},
    "links": {"type": "array", "items": {"type": "object", "properties": {
      "peer": {"type": "integer"}, "in_range": {"type": "boolean"},
      "delivered": {"type": "boolean"}, "rssi_dbm": {"type": ["number", "null"]}}}}
  }
}"#;

pub const METRICS_SCHEMA: &str = r#"{
  "title": "seal.AgentMetrics", "type": "object",
  "properties": {
    "robot": {"type": "integer"}, "sim_time_s": {"type": "number"},
    "state": {"type": "string"}, "alive": {"type": "boolean"}, "pid": {"type": "integer"},
    "restarts": {"type": "integer"}, "cpu_percent": {"type": "number"},
    "rss_mb": {"type": "number"}, "bytes_sent": {"type": "integer"},
    "bytes_received": {"type": "integer"}, "bytes_out_per_s": {"type": "number"},
    "bytes_in_per_s": {"type": "number"}, "explored_cells": {"type": ["integer", "null"]},
    "frontiers": {"type": ["integer", "null"]}, "pose_sigma_m": {"type": ["number", "null"]},
    "pose_entropy": {"type": ["number", "null"]},
    "neighbours_in_range": {"type": ["integer", "null"]},
    "distance_m": {"type": "number"}, "collisions": {"type": "integer"}
  }
}"#;

pub const PROGRESS_SCHEMA: &str = r#"{
  "title": "seal.TeamProgress", "type": "object",
  "properties": {
    "sim_time_s": {"type": "number"}, "explored_fraction": {"type": "number"},
    "lidar_coverage_fraction": {"type": "number"}
  }
}"#;

/// A finite value, or `None` (JSON has no NaN).
pub fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn schemas_are_json_and_messages_round_trip() {
        for s in [RADIO_SCHEMA, METRICS_SCHEMA, PROGRESS_SCHEMA] {
            let v: serde_json::Value = serde_json::from_str(s).unwrap();
            assert_eq!(v["type"], "object");
        }
        let r = RadioView {
            robot: 1,
            sim_time_s: 2.0,
            links: vec![RadioLinkView {
                peer: 0,
                in_range: true,
                delivered: false,
                rssi_dbm: Some(-71.5),
            }],
        };
        let back: RadioView = serde_json::from_slice(&serde_json::to_vec(&r).unwrap()).unwrap();
        assert_eq!(back, r);
        assert_eq!(finite(f64::NAN), None);
    }
}
