//! Fixed-size messages (`#[repr(C)]`, `ZeroCopySend`, stable type names; DESIGN §2).
//!
//! Every message is stamped with the tick it belongs to. Counters are cumulative within one
//! process incarnation.

use iceoryx2::prelude::ZeroCopySend;

use crate::limits::MAX_ROBOTS;

/// World → agent: the robot's odometry pose, integrated from noisy wheel odometry, in its
/// own `odom` frame (origin = its true start pose, which the agent is not told).
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("seal.OdomMsg.v1")]
#[repr(C)]
pub struct OdomMsg {
    pub robot_id: u32,
    pub _pad: u32,
    pub tick: u64,
    pub sim_time_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    /// Measured (noisy) velocities over the last tick.
    pub v_mps: f64,
    pub omega_rps: f64,
}

/// User header of a scan sample; the payload is `beams` ranges in metres (f32). A beam that
/// hit nothing within range reads `range_max_m`... plus a little: any value > `range_max_m`
/// means "no return".
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("seal.ScanHeader.v1")]
#[repr(C)]
pub struct ScanHeader {
    pub robot_id: u32,
    pub beams: u32,
    pub tick: u64,
    pub sim_time_s: f64,
    pub angle_min_rad: f32,
    pub angle_increment_rad: f32,
    pub range_max_m: f32,
    pub _pad: u32,
}

/// One radio link as the receiver sees it.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("seal.RadioLink.v1")]
#[repr(C)]
pub struct RadioLink {
    pub peer: u32,
    /// 1 when the received power is above the sensitivity.
    pub in_range: u8,
    /// 1 when a share envelope sent by `peer` in the previous tick reaches this robot.
    pub delivered: u8,
    pub _pad: [u8; 2],
    /// Received signal strength; meaningful only when `in_range` is 1.
    pub rssi_dbm: f32,
}

/// World → agent: radio view of every other robot for one tick.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("seal.RadioMsg.v1")]
#[repr(C)]
pub struct RadioMsg {
    pub robot_id: u32,
    pub links: u32,
    pub tick: u64,
    pub link: [RadioLink; MAX_ROBOTS],
}

impl Default for RadioMsg {
    fn default() -> Self {
        Self {
            robot_id: 0,
            links: 0,
            tick: 0,
            link: [RadioLink::default(); MAX_ROBOTS],
        }
    }
}

impl RadioMsg {
    pub fn links(&self) -> &[RadioLink] {
        &self.link[..(self.links as usize).min(MAX_ROBOTS)]
    }
}

/// Kind of a [`CmdMsg`].
pub const CMD_CONTROL: u32 = 0;
/// The agent has opened all its ports and is ready for ticks.
pub const CMD_HELLO: u32 = 1;

/// Agent → world: velocity command answering a tick.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("seal.CmdMsg.v1")]
#[repr(C)]
pub struct CmdMsg {
    pub robot_id: u32,
    pub kind: u32,
    pub tick: u64,
    pub v_mps: f64,
    pub omega_rps: f64,
    pub pid: u32,
    pub _pad: u32,
}

/// Agent lifecycle state as reported in [`StatusMsg`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum AgentState {
    Starting = 0,
    Exploring = 1,
    Done = 2,
    Stopping = 3,
}

impl AgentState {
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => Self::Starting,
            1 => Self::Exploring,
            2 => Self::Done,
            3 => Self::Stopping,
            _ => return None,
        })
    }
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Starting => "starting",
            Self::Exploring => "exploring",
            Self::Done => "done",
            Self::Stopping => "stopping",
        }
    }
}

/// An agent's estimate of where a neighbour is relative to itself (for `ale_m`, DESIGN §7).
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("seal.NeighbourEstimate.v1")]
#[repr(C)]
pub struct NeighbourEstimate {
    pub peer: u32,
    /// 1 when the estimate is present.
    pub valid: u8,
    pub _pad: [u8; 3],
    /// The tick of the neighbour's pose the estimate is built on.
    pub tick: u64,
    /// Neighbour position minus own position at `tick`, along the own `odom` axes (m).
    pub dx_m: f32,
    pub dy_m: f32,
    /// Confidence of the frame estimate in `[0, 1]`.
    pub confidence: f32,
    pub _pad2: u32,
}

/// Agent → orchestrator: what the agent believes and how much it talked, once per tick.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("seal.StatusMsg.v2")]
#[repr(C)]
pub struct StatusMsg {
    pub robot_id: u32,
    pub state: u32,
    pub tick: u64,
    pub pid: u32,
    /// Incarnation counter, restored from the checkpoint and incremented at every start.
    pub epoch: u32,
    /// Pose estimate in the agent's own `odom` frame.
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    /// Pose uncertainty (m, 1-σ position), NaN when the mode has none.
    pub pose_sigma_m: f64,
    /// Entropy of the own-pose belief (paper Eq. 14, nats), NaN when the mode has none.
    pub pose_entropy: f64,
    /// Cells the agent's (fused) map marks explored.
    pub explored_cells: u64,
    pub bytes_sent: u64,
    pub bytes_received: u64,
    pub envelopes_sent: u64,
    pub envelopes_received: u64,
    pub envelopes_rejected: u64,
    pub max_envelope_bytes: u64,
    /// Bit j set: robot j is inside radio range this tick.
    pub neighbours_mask: u64,
    pub frontiers: u32,
    /// Entries used in `neighbour`.
    pub neighbours: u32,
    pub neighbour: [NeighbourEstimate; MAX_ROBOTS],
}

impl Default for StatusMsg {
    fn default() -> Self {
        Self {
            robot_id: 0,
            state: 0,
            tick: 0,
            pid: 0,
            epoch: 0,
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: 0.0,
            pose_sigma_m: f64::NAN,
            pose_entropy: f64::NAN,
            explored_cells: 0,
            bytes_sent: 0,
            bytes_received: 0,
            envelopes_sent: 0,
            envelopes_received: 0,
            envelopes_rejected: 0,
            max_envelope_bytes: 0,
            neighbours_mask: 0,
            frontiers: 0,
            neighbours: 0,
            neighbour: [NeighbourEstimate::default(); MAX_ROBOTS],
        }
    }
}

impl StatusMsg {
    /// The used neighbour estimates (bounded by [`MAX_ROBOTS`] whatever `neighbours` says).
    pub fn neighbour_estimates(&self) -> &[NeighbourEstimate] {
        &self.neighbour[..(self.neighbours as usize).min(MAX_ROBOTS)]
    }
}

/// Ground truth of one robot.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("seal.TruthRobot.v2")]
#[repr(C)]
pub struct TruthRobot {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    pub distance_m: f64,
    pub collisions: u32,
    /// 1 when the world received this robot's command for the previous tick.
    pub agent_live: u8,
    pub _pad: [u8; 3],
    /// Reachable free world cells this robot's lidar has traversed so far.
    pub seen_cells: u64,
    /// Control ticks so far the world stepped without a command from this robot's agent
    /// (dead, restarting or silent: the robot stood still) — the agent's downtime in
    /// simulated ticks.
    pub ticks_uncommanded: u64,
}

/// World → orchestrator only: the truth at the start of a tick.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("seal.TruthMsg.v2")]
#[repr(C)]
pub struct TruthMsg {
    pub tick: u64,
    pub sim_time_s: f64,
    pub robots: u32,
    pub _pad: u32,
    /// Reachable free cells seen by any lidar so far.
    pub team_seen_cells: u64,
    pub robot: [TruthRobot; MAX_ROBOTS],
}

impl Default for TruthMsg {
    fn default() -> Self {
        Self {
            tick: 0,
            sim_time_s: 0.0,
            robots: 0,
            _pad: 0,
            team_seen_cells: 0,
            robot: [TruthRobot::default(); MAX_ROBOTS],
        }
    }
}

impl TruthMsg {
    pub fn robots(&self) -> &[TruthRobot] {
        &self.robot[..(self.robots as usize).min(MAX_ROBOTS)]
    }
}

/// Supervisor command kinds.
pub const SUP_ACK: u32 = 0;
/// Ask the world to stop after this tick.
pub const SUP_SHUTDOWN: u32 = 1;
/// The orchestrator saw agent `robot` die: do not wait for it.
pub const SUP_AGENT_DOWN: u32 = 2;
/// Agent `robot` is (about to be) restarted: do not wait for it this tick, and hold the
/// next tick's publication until it has said hello (bounded by the clock's
/// `startup_timeout_ms`), so the ticks it misses do not depend on how fast it restarts.
pub const SUP_AGENT_RESTARTING: u32 = 3;
/// Agent `robot` already answered tick `tick` — to a world-server that died before stepping
/// it — and will not answer it again: do not wait for it this tick (its robot stands
/// still), wait for it from the next one.
pub const SUP_AGENT_ANSWERED: u32 = 4;

/// Orchestrator → world.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("seal.SupervisorMsg.v1")]
#[repr(C)]
pub struct SupervisorMsg {
    pub kind: u32,
    pub robot: u32,
    /// For [`SUP_ACK`]: the truth tick the orchestrator has fully consumed.
    pub tick: u64,
}

/// Control request kinds (`orchestrator status|kill|restart|down`).
pub const CTL_STATUS: u32 = 0;
pub const CTL_KILL: u32 = 1;
pub const CTL_RESTART: u32 = 2;
pub const CTL_DOWN: u32 = 3;

#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("seal.ControlRequest.v1")]
#[repr(C)]
pub struct ControlRequest {
    pub kind: u32,
    pub robot: u32,
    pub signal: i32,
    pub _pad: u32,
}

/// One agent row of `orchestrator status`.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("seal.AgentRow.v2")]
#[repr(C)]
pub struct AgentRow {
    pub id: u32,
    pub pid: u32,
    pub state: u32,
    pub restarts: u32,
    pub alive: u32,
    pub neighbours: u32,
    pub cpu_percent: f32,
    pub rss_mb: f32,
    pub bytes_in_per_s: f32,
    pub bytes_out_per_s: f32,
    pub bytes_sent: u64,
    pub bytes_received: u64,
    /// The agent's own-pose uncertainty (m, 1 σ) and Eq. 14 entropy; NaN without a filter.
    pub pose_sigma_m: f32,
    pub pose_entropy: f32,
    /// issue 17: the host the agent runs on (UTF-8, NUL-padded, cut to 16 bytes).
    pub host: [u8; AGENT_HOST_LEN],
}

pub const AGENT_HOST_LEN: usize = 16;

impl AgentRow {
    pub fn set_host(&mut self, s: &str) {
        let mut n = s.len().min(AGENT_HOST_LEN);
        while n > 0 && !s.is_char_boundary(n) {
            n -= 1;
        }
        self.host = [0; AGENT_HOST_LEN];
        self.host[..n].copy_from_slice(&s.as_bytes()[..n]);
    }
    pub fn host(&self) -> String {
        let n = self
            .host
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(AGENT_HOST_LEN);
        String::from_utf8_lossy(&self.host[..n]).into_owned()
    }
}

pub const CONTROL_MESSAGE_LEN: usize = 160;

#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("seal.ControlResponse.v3")]
#[repr(C)]
pub struct ControlResponse {
    pub ok: u32,
    pub agents: u32,
    pub tick: u64,
    pub sim_time_s: f64,
    pub explored_fraction: f64,
    pub real_time_factor: f64,
    pub world_pid: u32,
    pub message_len: u32,
    pub message: [u8; CONTROL_MESSAGE_LEN],
    pub agent: [AgentRow; MAX_ROBOTS],
}

impl Default for ControlResponse {
    fn default() -> Self {
        Self {
            ok: 0,
            agents: 0,
            tick: 0,
            sim_time_s: 0.0,
            explored_fraction: 0.0,
            real_time_factor: 0.0,
            world_pid: 0,
            message_len: 0,
            message: [0; CONTROL_MESSAGE_LEN],
            agent: [AgentRow::default(); MAX_ROBOTS],
        }
    }
}

impl ControlResponse {
    pub fn set_message(&mut self, s: &str) {
        let b = s.as_bytes();
        let mut n = b.len().min(CONTROL_MESSAGE_LEN);
        while n > 0 && !s.is_char_boundary(n) {
            n -= 1;
        }
        self.message[..n].copy_from_slice(&b[..n]);
        self.message_len = n as u32;
    }
    pub fn message(&self) -> String {
        let n = (self.message_len as usize).min(CONTROL_MESSAGE_LEN);
        String::from_utf8_lossy(&self.message[..n]).into_owned()
    }
    pub fn agents(&self) -> &[AgentRow] {
        &self.agent[..(self.agents as usize).min(MAX_ROBOTS)]
    }
}
