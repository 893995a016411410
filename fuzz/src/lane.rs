//! The agent lane: fuzzed envelopes handed to a real [`Agent`] as the bus would, and the
//! agent stepped with synthetic sensors, so the inbox, the team map's tile insertion and
//! fusion, and the localization's `on_share` / frame solving see what the decoder let
//! through.
//!
//! Schedule (a function of the case index only, so a run replays): a fresh agent (robot
//! 0 of [`ROBOTS`], one of four mode variants) every `span` cases; it steps once every
//! `step_every` cases, at tick `1 + (case mod span) / step_every`. Every envelope that
//! decodes is offered to it with `Agent::receive`, and one in eight of those that do
//! not; the radio of each step delivers the teammates' envelopes (`delivered = 1`),
//! so they are consumed at the next step after the tick they are stamped with. One step
//! in [`SCAN_EVERY`] carries a scan.

use ipc_types::config::{LidarConfig, Localization, Mapping, Strategy, MAX_ROBOTS};
use ipc_types::msg::{RadioLink, RadioMsg, ScanHeader};
use ipc_types::Pose2;
use rand::Rng;
use robot_agent::agent::{Agent, AgentConfig, TickInput};
use robot_agent::checkpoint::Checkpoint;

use crate::gen::{hostile_f32, hostile_u32, Ctx};

/// Team size of the lane agent (it is robot 0).
pub const ROBOTS: u32 = 4;
/// Side of the lane agent's own map (m).
pub const EXTENT_M: f64 = 24.0;
/// Half side of the square room the synthetic lidar sees (m).
const ROOM_HALF_M: f64 = 4.0;
/// Lane steps with a scan: one in this many.
pub const SCAN_EVERY: u64 = 4;
/// Beams of the synthetic lidar (180°; fewer than the paper's 1500 to keep steps cheap).
const BEAMS: usize = 181;

/// One of the four mode combinations an agent can run.
pub fn config(variant: u64, robot_id: usize) -> AgentConfig {
    let base = AgentConfig {
        extent_m: EXTENT_M,
        checkpoints: variant == 0,
        ..AgentConfig::new(robot_id, ROBOTS as usize)
    };
    match variant % 4 {
        0 => base,
        1 => AgentConfig {
            localization: Localization::KnownStart,
            mapping: Mapping::LogOdds,
            strategy: Strategy::NearestFrontier,
            known_starts: Some(
                (0..ROBOTS)
                    .map(|i| Pose2::new(i as f64 * 0.5, -(i as f64) * 0.3, i as f64 * 0.7))
                    .collect(),
            ),
            ..base
        },
        2 => AgentConfig {
            localization: Localization::Dgorl,
            strategy: Strategy::Voronoi,
            ..base
        },
        _ => AgentConfig {
            localization: Localization::Odometry,
            mapping: Mapping::LogOdds,
            strategy: Strategy::Rrt,
            ..base
        },
    }
}

/// Synthetic sensors: a robot circling slowly in a square room.
pub struct Sensors {
    ranges: Vec<f32>,
}

impl Default for Sensors {
    fn default() -> Self {
        Sensors {
            ranges: vec![0.0; BEAMS],
        }
    }
}

fn lidar() -> LidarConfig {
    LidarConfig {
        beams: BEAMS,
        ..LidarConfig::default()
    }
}

impl Sensors {
    /// The odometry pose of `tick`.
    pub fn odom(tick: u64) -> Pose2 {
        let a = tick as f64 * 0.02;
        Pose2::new(a.cos() - 1.0, a.sin(), a + std::f64::consts::FRAC_PI_2)
    }

    /// The input of `tick` for robot `me`; without `scan` the scan is last tick's (the
    /// agent skips integration and planning), `hostile` scrambles the scan and the radio.
    pub fn input(
        &mut self,
        rng: &mut impl Rng,
        tick: u64,
        me: u32,
        scan: bool,
        hostile: bool,
    ) -> TickInput<'_> {
        let odom = Self::odom(tick);
        let mut header = ScanHeader {
            robot_id: me,
            tick: if scan { tick } else { tick.wrapping_sub(1) },
            ..lidar().scan_header()
        };
        for (i, r) in self.ranges.iter_mut().enumerate() {
            let a = odom.yaw_rad
                + header.angle_min_rad as f64
                + i as f64 * header.angle_increment_rad as f64;
            let (s, c) = a.sin_cos();
            let mut t = f64::INFINITY;
            for (d, p) in [(c, odom.x_m), (s, odom.y_m)] {
                if d.abs() > 1e-9 {
                    let wall = if d > 0.0 { ROOM_HALF_M } else { -ROOM_HALF_M };
                    t = t.min((wall - p) / d);
                }
            }
            *r = if t <= header.range_max_m as f64 {
                t as f32
            } else {
                f32::INFINITY
            };
        }
        let mut radio = RadioMsg {
            robot_id: me,
            links: ROBOTS - 1,
            tick,
            ..RadioMsg::default()
        };
        for (slot, peer) in (0..ROBOTS).filter(|&p| p != me).enumerate() {
            radio.link[slot] = RadioLink {
                peer,
                in_range: 1,
                delivered: 1,
                _pad: [0; 2],
                rssi_dbm: -52.0 + rng.gen_range(-3.0..3.0),
            };
        }
        if hostile {
            match rng.gen_range(0..4) {
                0 => {
                    for r in &mut self.ranges {
                        if rng.gen_bool(0.3) {
                            *r = hostile_f32(rng);
                        }
                    }
                }
                1 => {
                    header.angle_increment_rad = hostile_f32(rng);
                    header.range_max_m = hostile_f32(rng);
                    header.beams = hostile_u32(rng);
                }
                2 => {
                    radio.links = hostile_u32(rng);
                    for l in &mut radio.link {
                        l.peer = hostile_u32(rng);
                        l.in_range = rng.gen();
                        l.delivered = rng.gen();
                        l.rssi_dbm = hostile_f32(rng);
                    }
                }
                _ => {
                    for l in radio.link.iter_mut().take(MAX_ROBOTS) {
                        l.rssi_dbm = hostile_f32(rng);
                    }
                }
            }
        }
        TickInput {
            tick,
            odom,
            scan_header: header,
            ranges: &self.ranges,
            radio: Some(radio),
        }
    }
}

/// Lane schedule.
#[derive(Debug, Clone, Copy)]
pub struct LaneConfig {
    /// Cases per agent (a multiple of `step_every`).
    pub span: u64,
    /// Cases per agent step.
    pub step_every: u64,
}

impl Default for LaneConfig {
    fn default() -> Self {
        LaneConfig {
            span: 78 * 60,
            step_every: 78,
        }
    }
}

impl LaneConfig {
    /// The lane's tick during case `case`.
    pub fn tick_of(&self, case: u64) -> u64 {
        1 + (case % self.span) / self.step_every
    }
    /// Whether the agent steps after case `case`.
    pub fn steps_after(&self, case: u64) -> bool {
        case % self.step_every == self.step_every - 1
    }
    /// First case of the span of `case` (where a replay must start).
    pub fn span_start(&self, case: u64) -> u64 {
        case - case % self.span
    }
    /// What generators may assume about the receiver during `case`.
    pub fn ctx(&self, case: u64) -> Ctx {
        Ctx {
            tick: self.tick_of(case),
            me: 0,
            robots: ROBOTS,
            restart_tick: 1 + self.span / self.step_every / 2,
        }
    }
}

/// Figures of the lane.
#[derive(Debug, Clone, Copy, Default)]
pub struct LaneStats {
    pub agents: u64,
    pub steps: u64,
    pub offered: u64,
    pub offered_valid: u64,
    /// Sums of the agents' own counters when they were retired.
    pub envelopes_received: u64,
    pub envelopes_rejected: u64,
    /// Neighbour tiles in the agents' team maps when they were retired.
    pub neighbour_tiles: u64,
    pub range_edges: u64,
    pub frame_solves: u64,
    /// Steps and their time per mode variant ([`config`]).
    pub variant_steps: [u64; 4],
    pub variant_time: [std::time::Duration; 4],
}

impl LaneStats {
    /// Adds another lane's figures.
    pub fn merge(&mut self, o: &LaneStats) {
        self.agents += o.agents;
        self.steps += o.steps;
        self.offered += o.offered;
        self.offered_valid += o.offered_valid;
        self.envelopes_received += o.envelopes_received;
        self.envelopes_rejected += o.envelopes_rejected;
        self.neighbour_tiles += o.neighbour_tiles;
        self.range_edges += o.range_edges;
        self.frame_solves += o.frame_solves;
        for v in 0..4 {
            self.variant_steps[v] += o.variant_steps[v];
            self.variant_time[v] += o.variant_time[v];
        }
    }
}

/// The lane: one agent at a time.
pub struct Lane {
    pub cfg: LaneConfig,
    agent: Option<(u64, Agent)>,
    sensors: Sensors,
    pub stats: LaneStats,
}

impl Lane {
    pub fn new(cfg: LaneConfig) -> Lane {
        Lane {
            cfg,
            agent: None,
            sensors: Sensors::default(),
            stats: LaneStats::default(),
        }
    }

    fn retire(&mut self) {
        if let Some((_, a)) = self.agent.take() {
            let c = a.counters();
            self.stats.envelopes_received += c.envelopes_received;
            self.stats.envelopes_rejected += c.envelopes_rejected;
            let map = a.brain().map();
            self.stats.neighbour_tiles += map
                .neighbour_ids()
                .iter()
                .filter_map(|&id| map.neighbour_store(id))
                .map(|s| s.tiles.len() as u64)
                .sum::<u64>();
            let s = a.localizer().stats();
            self.stats.range_edges += s.edges;
            self.stats.frame_solves += s.solves;
        }
    }

    /// Drops the agent without reading it (after a panic it may be inconsistent).
    pub fn discard(&mut self) {
        self.agent = None;
    }

    fn agent_for(&mut self, case: u64) -> &mut Agent {
        let span = case / self.cfg.span;
        if self.agent.as_ref().is_some_and(|(s, _)| *s != span) {
            self.retire();
        }
        if self.agent.is_none() {
            self.stats.agents += 1;
            self.agent = Some((span, Agent::new(config(span, 0))));
        }
        &mut self.agent.as_mut().expect("just created").1
    }

    /// Makes sure the agent of `case`'s span exists (so its creation is not measured as
    /// part of a case).
    pub fn prepare(&mut self, case: u64) {
        self.agent_for(case);
    }

    /// Hands an envelope to the agent as the share service of robot `service` would.
    pub fn offer(&mut self, case: u64, service: u32, bytes: &[u8], valid: bool) {
        self.stats.offered += 1;
        self.stats.offered_valid += valid as u64;
        self.agent_for(case).receive(service, bytes);
    }

    /// One agent step at the tick of `case`. One step in [`SCAN_EVERY`] carries a scan (the
    /// own map grows and the brain plans; planning is not what is fuzzed here and costs
    /// most of a step), the others consume envelopes, localize and fuse only; one step
    /// in sixteen gets hostile sensors.
    pub fn step(&mut self, rng: &mut impl Rng, case: u64) {
        let tick = self.cfg.tick_of(case);
        let hostile = rng.gen_range(0..16) == 0;
        // Borrow the agent and the sensors separately.
        self.agent_for(case);
        let scan = tick % SCAN_EVERY == 1;
        let input = self.sensors.input(rng, tick, 0, scan, hostile);
        let (span, agent) = self.agent.as_mut().expect("created above");
        let variant = (*span % 4) as usize;
        let t0 = std::time::Instant::now();
        agent.step(&input);
        self.stats.variant_time[variant] += t0.elapsed();
        self.stats.variant_steps[variant] += 1;
        self.stats.steps += 1;
    }

    /// Retires the current agent (end of the run).
    pub fn finish(&mut self) {
        self.retire();
    }
}

/// Restores a checkpoint into a fresh agent and steps it a few ticks; `Err` when the
/// agent refuses it (another robot's).
pub fn restore_and_step(rng: &mut impl Rng, ck: &Checkpoint, variant: u64) -> Result<(), String> {
    let me = (ck.robot_id as usize).min(ROBOTS as usize - 1);
    let mut agent = Agent::new(config(variant, me));
    agent.restore(ck).map_err(|e| e.to_string())?;
    let mut sensors = Sensors::default();
    for tick in 1..=3 {
        let input = sensors.input(rng, tick, me as u32, true, false);
        agent.step(&input);
    }
    Ok(())
}
