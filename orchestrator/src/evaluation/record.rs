//! What one `up` run collected: the input of evaluation and reporting.
//!
//! The supervisor fills a [`RunRecord`] as the run goes; `metrics` turns it into a report
//! and `report` writes the run directory (DESIGN §7–8).

use ipc_types::tiles::TileStore;
use ipc_types::Pose2;
use serde::{Deserialize, Serialize};

/// Identity and outcome of a run (report.json `run`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunInfo {
    pub run_id: String,
    pub world: String,
    pub robots: usize,
    pub seed: u64,
    pub strategy: String,
    pub localization: String,
    pub mapping: String,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub finished: bool,
    /// Why the run ended: "exploration complete", "max sim time reached", "interrupted", …
    pub end_reason: String,
}

/// One pose sample with its simulated time.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Stamped {
    pub sim_time_s: f64,
    pub pose: Pose2,
}

/// One row of progress.csv.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ProgressSample {
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    /// Team explored fraction (DESIGN §7) at this time.
    pub explored_fraction: f64,
    /// Per agent: explored fraction of its own map alone.
    pub agent_explored_fraction: Vec<f64>,
    /// Per agent: position error of its own pose estimate, in metres (None if unknown).
    pub agent_pose_error_m: Vec<Option<f64>>,
    /// Fraction of reachable free cells any lidar has seen (ground-truth coverage).
    pub lidar_coverage_fraction: f64,
    /// Per agent: mean error of its estimates of its neighbours' relative positions at this
    /// sample (None when it has none).
    #[serde(default)]
    pub agent_relative_error_m: Vec<Option<f64>>,
}

/// One relative-localization sample (DESIGN §7 `ale_m`): an agent's estimate of where a
/// neighbour was relative to itself at some tick, against the truth of that tick.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct RelativeSample {
    pub sim_time_s: f64,
    pub peer: usize,
    pub error_m: f64,
    pub confidence: f64,
}

/// Process metering of one OS process (summed over incarnations for an agent).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ProcStats {
    /// Every pid this role had, in order.
    pub pids: Vec<u32>,
    /// Peak resident set size over all incarnations, MB (None if never measured).
    pub peak_rss_mb: Option<f64>,
    /// Largest `RssAnon` seen by the orchestrator's metering (every 0.5 s of wall time), MB:
    /// the process's own memory, without the shared pages of its binary and libraries.
    /// A sampled peak, so it can miss a spike shorter than the metering period.
    #[serde(default)]
    pub peak_anon_rss_mb: Option<f64>,
    /// CPU seconds (user + system) over all incarnations.
    pub cpu_s: Option<f64>,
    /// Where the lockstep clock's wall time went (the world server only; issue 15).
    #[serde(default)]
    pub lockstep: Option<crate::evaluation::lockstep::LockstepReport>,
}

/// Everything known about one agent at the end of a run.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct AgentRecord {
    pub id: usize,
    pub proc: ProcStats,
    pub restarts: u32,
    pub bytes_sent: u64,
    pub bytes_received: u64,
    pub max_envelope_bytes: u64,
    pub envelopes_rejected: u64,
    /// Statuses on the agent's service that were not its own (dropped).
    pub statuses_rejected: u64,
    /// Messages on its share service whose header did not parse (dropped).
    pub share_messages_unparsed: u64,
    /// The agent's delta tiles the orchestrator's mirror of its map could not apply (their
    /// base was not there); the map evaluated misses their content until a full copy.
    pub map_tiles_unapplied: u64,
    /// True trajectory in `world`.
    pub truth: Vec<Stamped>,
    /// The agent's own pose estimate in its `odom` frame, as reported in its status.
    pub estimate_odom: Vec<Stamped>,
    /// Estimates of neighbours' relative positions, taken at the progress samples.
    #[serde(default)]
    pub relative: Vec<RelativeSample>,
    /// (progress sample, teammate) pairs at which this agent was running: the denominator
    /// of `ale_coverage`.
    #[serde(default)]
    pub relative_slots: u64,
    /// True path length, metres.
    pub distance_m: f64,
    pub collisions: u32,
    /// Mirror of the agent's own map tiles (in its `odom` frame), from its share envelopes.
    #[serde(skip)]
    pub map: TileStore,
    /// The agent's final fused map (its own frame), as it left it on a graceful stop; None
    /// when it could not (killed at teardown).
    #[serde(skip)]
    pub fused_map: Option<TileStore>,
    /// Final state string ("done", "exploring", …).
    pub final_state: String,
}

/// The whole run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunRecord {
    pub run: RunInfo,
    /// True start poses in `world` (they define each `odom_i` frame).
    pub starts: Vec<Pose2>,
    pub agents: Vec<AgentRecord>,
    pub world_server: ProcStats,
    pub progress: Vec<ProgressSample>,
    /// Simulated time at which the run finished (exploration complete), if it did.
    pub mapping_time_s: Option<f64>,
    /// The configuration the run resolved (written as config.json).
    pub config: serde_json::Value,
    /// Faults, restarts, downtime and the orchestrator's own byte meter (issue 14).
    #[serde(default)]
    pub robustness: RobustnessRecord,
    /// Agents on joined hosts and the zenoh hop (issue 17); None for one-host runs.
    #[serde(default)]
    pub remote: Option<RemoteRecord>,
}

/// report.json `remote` (issue 17): where the agents ran and what crossed the hop.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RemoteRecord {
    /// Robot id → the host its agent ran on (robots not listed ran on the main host).
    pub hosts: std::collections::BTreeMap<String, String>,
    /// Times the main host's bridge ended and was restarted (each a link failure).
    pub bridge_restarts: u32,
    /// Each bridge's meter (the main host's, then each joined host's): frames and bytes
    /// sent and received (by kind), frames lost, frames refused, and the one-way latency
    /// (p50/p99/max, µs) of the frames it received.
    pub bridges: Vec<serde_json::Value>,
}

// ---- Robustness (issue 14: chaos, restarts, independent meters) ----

/// One fault of a run: injected by `--chaos`, or a process that ended on its own.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultRecord {
    /// The tick at which it was injected (or noticed), and its simulated time.
    pub tick: u64,
    pub sim_time_s: f64,
    /// `"agent-<i>"` or `"world-server"`.
    pub target: String,
    pub robot: Option<usize>,
    pub pid: u32,
    /// The signal sent ("SIGKILL", …) for an injected fault; how the process ended for
    /// one that was noticed.
    pub signal: String,
    /// Injected by `--chaos` (false: the process ended without the orchestrator's doing).
    pub injected: bool,
    /// Injected at a tick the world had checkpointed with every live agent's command in,
    /// i.e. at the same point of the simulation on every replay (see `runtime::chaos`).
    pub at_checkpointed_tick: bool,
    /// Restarted after it (false: policy, budget exhausted, or the run ended first).
    pub restarted: bool,
    /// Wall seconds from the fault until the new process was back (an agent's first status,
    /// the world's first truth); `None` if it never came back.
    pub recovery_wall_s: Option<f64>,
}

/// Per agent: what the supervisor saw of its failures, and its own meter.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AgentRobustness {
    pub id: usize,
    pub restarts: u32,
    /// Wall seconds this agent had no running incarnation that had reported (summed).
    pub downtime_wall_s: f64,
    /// Control ticks the world stepped without a command from this agent (its robot stood
    /// still): the downtime in simulated time is this times the control period.
    pub ticks_uncommanded: u64,
    /// Its restart budget (`--max-restarts`) ran out.
    pub restart_budget_exhausted: bool,
    /// Bytes the orchestrator received on this agent's share service (its own meter: every
    /// envelope the agent published reaches the orchestrator's mirror).
    pub bytes_published: u64,
}

/// The run's robustness record.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RobustnessRecord {
    /// The `--chaos` spec in canonical form, if any.
    pub chaos: Option<String>,
    pub max_restarts: u32,
    pub faults: Vec<FaultRecord>,
    pub agents: Vec<AgentRobustness>,
    pub world_restarts: u32,
    pub world_downtime_wall_s: f64,
    /// Ticks after which a restarted world-server resumed (its checkpoint ticks).
    pub world_resumed_at_ticks: Vec<u64>,
}
