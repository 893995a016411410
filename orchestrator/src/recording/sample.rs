//! What the lockstep observer hands to the recorder: owned copies of one tick's truth,
//! statuses, radio, scans, viz frames and (at the map rate) map snapshots. Building these is
//! all the observer does for a recording; encoding and writing happen on the recorder's
//! thread.

use ipc_types::msg::{RadioMsg, StatusMsg};
use ipc_types::tiles::TileStore;
use ipc_types::viz::VizFrame;
use ipc_types::Pose2;

/// The run as a recording describes it (MCAP metadata `seal_run`, the live view's server
/// info), and what the recorder needs to place things.
#[derive(Debug, Clone)]
pub struct RunHeader {
    pub run_id: String,
    pub world: String,
    pub strategy: String,
    pub localization: String,
    pub mapping: String,
    pub seed: u64,
    /// Control period (s): tick k is at `k · dt_s`.
    pub dt_s: f64,
    /// True start poses in `world`: `world_from_odom_i`.
    pub starts: Vec<Pose2>,
    pub robot_radius_m: f64,
    pub world_map: WorldGrid,
}

/// The ground-truth grid (`true` = solid), row-major with row 0 at `origin_y_m`.
#[derive(Debug, Clone, Default)]
pub struct WorldGrid {
    pub width: usize,
    pub height: usize,
    pub resolution_m: f64,
    pub origin_x_m: f64,
    pub origin_y_m: f64,
    pub occupied: Vec<bool>,
}

/// One lidar scan as the world cast it.
#[derive(Debug, Clone)]
pub struct ScanSample {
    pub tick: u64,
    pub angle_min_rad: f32,
    pub angle_increment_rad: f32,
    pub range_max_m: f32,
    pub ranges_m: Vec<f32>,
}

/// The agent's process as the supervisor meters it.
#[derive(Debug, Clone, Copy, Default)]
pub struct ProcSample {
    pub alive: bool,
    pub pid: u32,
    pub restarts: u32,
    pub cpu_percent: f64,
    pub rss_mb: f64,
    pub bytes_in_per_s: f64,
    pub bytes_out_per_s: f64,
    /// Summed over incarnations.
    pub bytes_sent: u64,
    pub bytes_received: u64,
}

/// One robot at one tick.
#[derive(Debug, Clone)]
pub struct RobotSample {
    /// True pose in `world`.
    pub truth: Pose2,
    pub distance_m: f64,
    pub collisions: u32,
    /// The agent's latest status (its tick is before this tick), if it ever reported.
    pub status: Option<StatusMsg>,
    /// "starting", "exploring", "done", "restarting", "dead", …
    pub state: &'static str,
    pub proc: ProcSample,
    /// This tick's radio view of the robot (world → agent), when it was read.
    pub radio: Option<RadioMsg>,
    pub scan: Option<ScanSample>,
    /// Viz frames that arrived since the previous tick.
    pub viz: Vec<VizFrame>,
    /// The own-map mirror, at the map rate and only when it changed.
    pub map: Option<TileStore>,
}

/// One observed tick.
#[derive(Debug, Clone)]
pub struct TickSample {
    pub tick: u64,
    pub sim_time_s: f64,
    pub robots: Vec<RobotSample>,
    /// At progress ticks: the team explored fraction and the lidar coverage.
    pub progress: Option<(f64, f64)>,
}

/// A line for `/log`.
#[derive(Debug, Clone)]
pub struct LogLine {
    pub sim_time_s: f64,
    pub warning: bool,
    /// "robot_2", "orchestrator", …
    pub name: String,
    pub message: String,
}

/// The end of the run.
#[derive(Debug, Clone)]
pub struct FinalSample {
    pub sim_time_s: f64,
    /// Each agent's own map as the orchestrator mirrored it last.
    pub own_maps: Vec<Option<TileStore>>,
    /// Each agent's final fused map (`checkpoints/agent-<i>.fused`).
    pub fused_maps: Vec<Option<TileStore>>,
    pub finished: bool,
    pub reason: String,
}

/// What travels from the observer to the recorder's thread.
#[derive(Debug, Clone)]
pub enum Event {
    Tick(Box<TickSample>),
    Log(LogLine),
}

/// Identifies a map's content cheaply: tile count and the sum of tile versions (a stored
/// tile is only ever replaced by a newer version, so any change moves the sum).
pub fn map_fingerprint(m: &TileStore) -> (usize, u64) {
    let sum = m
        .tiles
        .values()
        .fold(0u64, |acc, (v, _)| acc.wrapping_add(*v));
    (m.tiles.len(), sum)
}
