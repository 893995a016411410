//! report.json (DESIGN §8): the schema of a run's evaluation. [`crate::evaluation::metrics`]
//! fills it, [`crate::evaluation::report`] writes it, `orchestrator report` and the bench read
//! it back. Fields a mode cannot compute are `None` → JSON `null`, never invented.

use std::collections::BTreeMap;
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
    /// Map accuracy (DESIGN §7): each field the mean over the agents whose final fused map
    /// is known, but `doorways_closed`, the number of true doorways that at least one of
    /// those maps closes.
    #[serde(flatten)]
    pub map_accuracy: MapAccuracy,
    /// True doorways of the world found on the ground-truth grid
    /// ([`crate::evaluation::doorways`]).
    #[serde(default)]
    pub doorways_total: usize,
    /// Every true doorway, with the agents whose final fused map closes it.
    #[serde(default)]
    pub doorways: Vec<DoorwayReport>,
    /// Share of the reachable free cells (the denominator of `explored_fraction`) that no
    /// agent's map explored when the team stopped (= 1 − `explored_fraction`); null when
    /// nothing is reachable.
    #[serde(default)]
    pub unexplored_reachable_fraction: Option<f64>,
    /// The largest 4-connected unexplored reachable regions of at least
    /// [`crate::evaluation::unexplored::MIN_REGION_M2`], largest first, at most
    /// [`crate::evaluation::unexplored::MAX_REGIONS`].
    #[serde(default)]
    pub unexplored_regions: Vec<UnexploredRegion>,
    /// How many unexplored regions reach the minimum area (before the list is cut).
    #[serde(default)]
    pub unexplored_region_count: usize,
    /// The agents' decision logs summed (null fields when no agent left a log).
    #[serde(flatten)]
    pub decisions: DecisionCounts,
    /// Goals from predicted regions over all new goals (`goal_sources.region` / their sum);
    /// 0 for strategies without regions, null without any new goal.
    #[serde(default)]
    pub region_goal_share: Option<f64>,
}

/// Map accuracy of a final fused map against the ground truth (DESIGN §7), on the map
/// placed in `world` exactly as `map_ssim` places it; see
/// [`crate::evaluation::mapmetrics`] for the definitions. Null when the map is unknown
/// or the quantity is undefined (e.g. precision of a map without any occupied cell).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MapAccuracy {
    /// Symmetric Chamfer distance: the mean of `wall_error_map_to_truth_m` and
    /// `wall_error_truth_to_map_m`.
    #[serde(default)]
    pub wall_error_m: Option<f64>,
    /// 95th percentile (nearest rank) of the pooled distances of both directions.
    #[serde(default)]
    pub wall_error_p95_m: Option<f64>,
    /// Mean distance from an occupied map cell to the nearest true wall cell.
    #[serde(default)]
    pub wall_error_map_to_truth_m: Option<f64>,
    /// Mean distance from a true wall cell some lidar saw to the nearest occupied map cell.
    #[serde(default)]
    pub wall_error_truth_to_map_m: Option<f64>,
    /// Share of occupied map cells within 0.10 m of a true wall cell.
    #[serde(default)]
    pub wall_precision: Option<f64>,
    /// Share of seen true wall cells within 0.10 m of an occupied map cell.
    #[serde(default)]
    pub wall_recall: Option<f64>,
    /// Harmonic mean of precision and recall.
    #[serde(default)]
    pub wall_f1: Option<f64>,
    /// IoU of map-free and truly free cells among the cells the map explored.
    #[serde(default)]
    pub free_iou: Option<f64>,
    /// Share of the map's free cells that are truly solid.
    #[serde(default)]
    pub false_free_fraction: Option<f64>,
    /// True doorways the map marks occupied inside the gap.
    #[serde(default)]
    pub doorways_closed: Option<usize>,
    /// `map_ssim`'s SSIM map averaged over the pixels the map explored.
    #[serde(default)]
    pub map_ssim_explored: Option<f64>,
}

/// A true doorway (report.json `team.doorways[]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DoorwayReport {
    /// Centre of the gap in `world`, metres.
    pub center_m: [f64; 2],
    /// Free width between the jambs, metres.
    pub width_m: f64,
    /// Length of the passage through the wall, metres.
    pub depth_m: f64,
    /// Direction a robot passes through it: "x" (a wall along y) or "y".
    pub passage_axis: String,
    /// Agents whose final fused map closes it.
    #[serde(default)]
    pub closed_by: Vec<usize>,
}

/// A connected unexplored reachable region (report.json `team.unexplored_regions[]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UnexploredRegion {
    /// Centroid of its cells in `world`, metres.
    pub centroid_m: [f64; 2],
    /// Bounding box of its cells in `world`: [x_min, y_min, x_max, y_max], metres (cell
    /// edges).
    pub bbox_m: [f64; 4],
    pub area_m2: f64,
}

/// New goals (decision-log `goal` events with `"kept": false`) by source.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct GoalSources {
    pub frontier: u64,
    pub region: u64,
    pub market: u64,
    pub fallback: u64,
}

impl GoalSources {
    /// All new goals.
    pub fn total(&self) -> u64 {
        self.frontier + self.region + self.market + self.fallback
    }
}

/// What an agent's decision log (`logs/decisions-<i>.jsonl`) counts; every field null when
/// there is no log ([`crate::evaluation::decisions`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DecisionCounts {
    /// New goals by source.
    #[serde(default)]
    pub goal_sources: Option<GoalSources>,
    /// Every goal event, kept goals included.
    #[serde(default)]
    pub goals_total: Option<u64>,
    /// Drop events by reason ("no-progress", "reached", "no-path", …).
    #[serde(default)]
    pub drops: Option<BTreeMap<String, u64>>,
    /// "done" events: exploration declared complete.
    #[serde(default)]
    pub done_declarations: Option<u64>,
    /// "resumed" events: frontiers came back after "done".
    #[serde(default)]
    pub resumptions: Option<u64>,
    /// "recovery" events: the body stayed put with a goal and the barrier let the walls go
    /// for a short window (`kind` barrier), or the lidar safety stop held it and it backed
    /// off along its trail and turned (`kind` back-off).
    #[serde(default)]
    pub recoveries: Option<u64>,
    /// "loop-closure" events accepted by the own pose graph (issue 13.3) …
    #[serde(default)]
    pub loop_closures_accepted: Option<u64>,
    /// … and refused (a match gate or the χ² test after optimization). Both 0 when the
    /// agent logged but its pose graph did not run or found no candidate.
    #[serde(default)]
    pub loop_closures_rejected: Option<u64>,
    /// Lines of the log that were skipped (not a JSON object of a known event).
    #[serde(default)]
    pub decision_log_malformed_lines: Option<u64>,
    /// "frame" events: neighbours' frames distrusted (the teammates' opinions disagreed) …
    #[serde(default)]
    pub frames_distrusted: Option<u64>,
    /// … of them wrong by the truth ([`crate::evaluation::frames`]: the frame placed the
    /// neighbour's estimated pose more than 2 m from where the true frame places it), so
    /// rightly distrusted;
    #[serde(default)]
    pub frames_distrusted_wrong: Option<u64>,
    /// … frames taken through a teammate before a map match of our own …
    #[serde(default)]
    pub frames_relayed: Option<u64>,
    /// … of them wrong by the same test;
    #[serde(default)]
    pub frames_relayed_wrong: Option<u64>,
    /// … and decisions that could not be scored (no estimate of the neighbour's pose by then).
    #[serde(default)]
    pub frame_decisions_unscored: Option<u64>,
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
    /// The sampled peak of the agent's own memory (`RssAnon`, MB), without the pages of
    /// the binary and libraries every agent shares; null when not metered (remote agents,
    /// reports from before it).
    #[serde(default)]
    pub peak_anon_rss_mb: Option<f64>,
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
    /// Statuses on the agent's status service that no incarnation of it sent (another id,
    /// a stranger's pid, an unknown state, a non-finite pose), dropped by the orchestrator.
    #[serde(default)]
    pub statuses_rejected: u64,
    /// Messages on the agent's share service whose envelope header did not parse, dropped
    /// by the orchestrator (the receiving agents count their own rejections).
    #[serde(default)]
    pub share_messages_unparsed: u64,
    /// Delta tiles of the agent the orchestrator's mirror of its map could not apply (no
    /// base); 0 in reports from before delta tiles.
    #[serde(default)]
    pub map_tiles_unapplied: u64,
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
    /// Accuracy of this agent's final fused map (DESIGN §7).
    #[serde(flatten)]
    pub map_accuracy: MapAccuracy,
    /// This agent's decision log.
    #[serde(flatten)]
    pub decisions: DecisionCounts,
}

/// report.json `world_server`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessReport {
    pub pid: Option<u32>,
    #[serde(default)]
    pub pids: Vec<u32>,
    pub peak_rss_mb: Option<f64>,
    pub cpu_percent_realtime: Option<f64>,
    /// Where the lockstep clock's wall time went ([`crate::evaluation::lockstep`]); null
    /// when no world-server incarnation ended cleanly, and in reports from before it.
    #[serde(default)]
    pub lockstep: Option<crate::evaluation::lockstep::LockstepReport>,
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
    /// Agents on other hosts and the zenoh bridges (issue 17); null for one-host runs.
    #[serde(default)]
    pub remote: Option<crate::evaluation::record::RemoteRecord>,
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
