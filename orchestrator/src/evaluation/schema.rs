//! report.json (DESIGN §8): the schema of a run's evaluation. [`crate::evaluation::metrics`]
//! fills it, [`crate::evaluation::report`] writes it, `orchestrator report` and the bench read
//! it back. Fields a mode cannot compute are `None` → JSON `null`, never invented.

use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Deserializer, Serialize};

use crate::evaluation::record::{AgentRobustness, FaultRecord, RobustnessRecord};

/// Accepts `null` (what serde_json writes for a non-finite f64) as NaN, so every
/// report.json loads back.
fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// report.json `run`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    pub run_id: String,
    pub world: String,
    pub robots: usize,
    pub seed: u64,
    pub strategy: String,
    pub localization: String,
    pub mapping: String,
    #[serde(deserialize_with = "f64_or_nan")]
    pub sim_time_s: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub wall_time_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: Option<f64>,
    pub finished: bool,
    #[serde(default)]
    pub end_reason: String,
}

/// report.json `team`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeamReport {
    /// Share of reachable free cells the team's final maps mark observed (DESIGN §7).
    #[serde(deserialize_with = "f64_or_nan")]
    pub explored_fraction: f64,
    /// Mean over the agents whose final fused map is known (DESIGN §7); null otherwise.
    pub map_ssim: Option<f64>,
    pub mapping_time_s: Option<f64>,
    pub time_to_90_s: Option<f64>,
    #[serde(deserialize_with = "f64_or_nan")]
    pub total_distance_m: f64,
    /// Mean of the agents' known ATEs.
    pub ate_m: Option<f64>,
    /// Mean of the agents' ATEs after a best-fit rigid alignment ([`crate::evaluation::metrics::ate_aligned_m`]).
    #[serde(default)]
    pub ate_aligned_m: Option<f64>,
    /// Mean over agents of their mean relative-position error (DESIGN §7); null when no
    /// agent estimated a neighbour (odometry mode).
    pub ale_m: Option<f64>,
    /// Share of (progress sample, teammate) pairs for which the agents had an estimate of
    /// the teammate's relative position (so a low ALE from few estimates shows as such).
    #[serde(default)]
    pub ale_coverage: Option<f64>,
    pub collisions: u64,
    pub restarts: u64,
    /// Ground-truth lidar coverage at the last progress sample.
    #[serde(default)]
    pub lidar_coverage_fraction: Option<f64>,
}

/// One entry of report.json `agents`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentReport {
    pub id: usize,
    /// The last pid (after restarts).
    pub pid: Option<u32>,
    /// Every pid, in order.
    #[serde(default)]
    pub pids: Vec<u32>,
    pub restarts: u32,
    pub peak_rss_mb: Option<f64>,
    /// CPU seconds per simulated second × 100.
    pub cpu_percent_realtime: Option<f64>,
    pub bytes_sent: u64,
    pub bytes_received: u64,
    /// Bytes published on this agent's share service as the orchestrator counted them (its
    /// own meter, beside the agent's `bytes_sent`); null in reports from before issue 14.
    #[serde(default)]
    pub bytes_published: Option<u64>,
    #[serde(default)]
    pub max_envelope_bytes: u64,
    #[serde(default)]
    pub envelopes_rejected: u64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub distance_m: f64,
    #[serde(default)]
    pub collisions: u32,
    pub ate_m: Option<f64>,
    /// ATE after a best-fit rigid alignment ([`crate::evaluation::metrics::ate_aligned_m`]).
    #[serde(default)]
    pub ate_aligned_m: Option<f64>,
    /// Mean error of this agent's estimates of its neighbours' relative positions.
    #[serde(default)]
    pub ale_m: Option<f64>,
    #[serde(default)]
    pub ale_coverage: Option<f64>,
    /// SSIM of this agent's final fused map against the ground truth (DESIGN §7).
    #[serde(default)]
    pub map_ssim: Option<f64>,
    /// Explored fraction of this agent's final map alone (null if its start is unknown).
    #[serde(default)]
    pub explored_fraction: Option<f64>,
    #[serde(default)]
    pub final_state: String,
}

/// report.json `world_server`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessReport {
    pub pid: Option<u32>,
    #[serde(default)]
    pub pids: Vec<u32>,
    pub peak_rss_mb: Option<f64>,
    pub cpu_percent_realtime: Option<f64>,
}

/// The whole report.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub run: RunReport,
    pub team: TeamReport,
    pub agents: Vec<AgentReport>,
    pub world_server: ProcessReport,
    /// Faults, restarts and downtime (issue 14); null in reports from before it.
    #[serde(default)]
    pub robustness: Option<RobustnessReport>,
}

impl Report {
    /// Pretty JSON text of report.json.
    pub fn to_json_pretty(&self) -> String {
        // Serializing plain data with string keys cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_else(|_| "{}".into())
    }

    /// Loads a report.json.
    pub fn load(path: &Path) -> anyhow::Result<Report> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read report {}", path.display()))?;
        serde_json::from_str(&text)
            .with_context(|| format!("report {} is not a valid report.json", path.display()))
    }
}

// ---- Robustness (issue 14: chaos, restarts, downtime, independent meters) ----

/// report.json `robustness`: every fault of the run (injected by `--chaos` or noticed),
/// the restart budget, and per process its restarts and downtime.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustnessReport {
    /// The `--chaos` spec in canonical form (null without chaos).
    pub chaos: Option<String>,
    /// `--max-restarts`: restarts allowed per agent (and for the world-server).
    pub max_restarts: u32,
    pub faults_injected: usize,
    pub faults: Vec<FaultRecord>,
    pub agents: Vec<AgentRobustness>,
    pub world_server: WorldRobustness,
}

/// report.json `robustness.world_server`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WorldRobustness {
    pub restarts: u32,
    pub downtime_wall_s: f64,
    /// Checkpoint ticks the restarted world-servers resumed from.
    pub resumed_at_ticks: Vec<u64>,
}

impl RobustnessReport {
    pub fn from_record(r: &RobustnessRecord) -> RobustnessReport {
        RobustnessReport {
            chaos: r.chaos.clone(),
            max_restarts: r.max_restarts,
            faults_injected: r.faults.iter().filter(|f| f.injected).count(),
            faults: r.faults.clone(),
            agents: r.agents.clone(),
            world_server: WorldRobustness {
                restarts: r.world_restarts,
                downtime_wall_s: r.world_downtime_wall_s,
                resumed_at_ticks: r.world_resumed_at_ticks.clone(),
            },
        }
    }
}

impl RobustnessRecord {
    /// The orchestrator's count of agent `id`'s published bytes (None: not metered).
    pub fn bytes_published(&self, id: usize) -> Option<u64> {
        self.agents
            .iter()
            .find(|a| a.id == id)
            .map(|a| a.bytes_published)
    }
}
