//! The agent core: one robot's whole tick as a pure step, no IPC (STYLE §11; the model is
//! `world-server`'s `Sim`). [`Agent`] owns the brain, the localization, the share inbox and
//! outbox; the iceoryx2 loop in [`crate::node`] only moves messages in and out.
//!
//! Tick `k` ([`Agent::step`]):
//! 1. the radio of tick `k` is recorded (RSSI for ranging, links for delivery);
//! 2. the neighbours' envelopes stamped before `k` are consumed in (tick, sender) order —
//!    only those the radio says were delivered ([`exchange`]);
//! 3. the own pose is estimated (odometry, or the particle filter against the own map),
//!    the scan is integrated at it, and the brain decides;
//! 4. every share period a checkpoint is taken and then an envelope built;
//! 5. the neighbours' frames are re-solved where due, and the status is assembled.
//!
//! Envelopes are handed over as they arrive ([`Agent::receive`]); they wait until their
//! tick is due. Everything an agent does depends only on these inputs, so a lockstep run
//! replays exactly, and unit tests can drive an agent from a `world-server` `Sim`.

mod exchange;
mod relay;
mod report;

use std::collections::BTreeMap;

use ipc_types::config::{
    Localization, Mapping, OdomNoiseConfig, RadioConfig, RobotConfig, Strategy,
};
use ipc_types::msg::{AgentState, CmdMsg, RadioMsg, ScanHeader, StatusMsg, CMD_CONTROL};
use ipc_types::scan::Scan;
use ipc_types::Pose2;
use tracing::warn;

use crate::brain::{Brain, BrainConfig, BrainEvent};
use crate::checkpoint::Checkpoint;
use crate::localization::manager::{Localizer, LocalizerConfig};
use crate::profile::{self, Stage};
use crate::share::{Inbox, Outbox};
use crate::timing::{rescale_ticks, DEFAULT_CONTROL_PERIOD_S};

pub use exchange::Counters;
pub use relay::RelayStats;
pub use report::HullPicture;

/// Every this many ticks (10 s at 5 Hz) the used frames are checked through teammates and
/// contradicted ones logged ([`Agent::log_frame_check`]).
const FRAME_CHECK_TICKS: u64 = 50;

/// Everything an agent is, resolved by `main`.
#[derive(Debug, Clone)]
pub struct AgentConfig {
    pub robot_id: usize,
    pub robots: usize,
    pub strategy: Strategy,
    pub localization: Localization,
    pub mapping: Mapping,
    /// Known start poses in `world` (only in `known-start` mode).
    pub known_starts: Option<Vec<Pose2>>,
    /// Incarnation number (1 for the first start); the share epoch.
    pub incarnation: u32,
    pub robot: RobotConfig,
    /// Radio calibration (path-loss model for RSSI ranging).
    pub radio: RadioConfig,
    /// Odometry noise calibration (the particle filter's motion model).
    pub odom_noise: OdomNoiseConfig,
    /// Share every this many ticks.
    pub share_period_ticks: u64,
    /// With no teammate in radio range, send only heartbeats (issue 15.2). Off by default:
    /// the orchestrator's explored fraction and map mirror are built from the shared
    /// tiles, so a lone robot's run reported 0 % explored with it on (bookstore, 1 robot,
    /// seed 101). On once the orchestrator has another source of the agents' maps.
    pub quiet_when_alone: bool,
    /// The team map is fully re-fused every this many ticks (and at every replan, which
    /// refreshes first); the ticks in between re-fuse only own tiles no neighbour covers
    /// ([`crate::mapping::TeamMap::refresh_local`], issue 15). Default 5 (1 s at 5 Hz),
    /// staggered by robot id; written for 5 Hz and rescaled to the control period.
    pub fuse_period_ticks: u64,
    /// Simulated seconds per control tick (the world's `clock.control_period_s`).
    pub control_period_s: f64,
    /// Side of the square the own map can cover, centred on the start (m).
    pub extent_m: f64,
    /// Simulated times (s) at which a `seal` agent draws its Algorithm 2 state.
    pub hull_picture_times_s: Vec<f64>,
    /// Take a checkpoint at every share (the caller writes it; off when nobody would).
    pub checkpoints: bool,
    /// A viz frame every this many ticks (0: never). Default 5 (1 s at 5 Hz).
    pub viz_period_ticks: u64,
    /// Experiment overrides of brain parameters, `name=value` pairs (see
    /// [`apply_tuning`]); empty for the defaults.
    pub tuning: Vec<(String, f64)>,
}

impl AgentConfig {
    /// Defaults for robot `robot_id` of a team of `robots` (SEAL's modes, 5 Hz).
    pub fn new(robot_id: usize, robots: usize) -> Self {
        AgentConfig {
            robot_id,
            robots,
            strategy: Strategy::Seal,
            localization: Localization::Seal,
            mapping: Mapping::Gp,
            known_starts: None,
            incarnation: 1,
            robot: RobotConfig::default(),
            radio: RadioConfig::default(),
            odom_noise: OdomNoiseConfig::default(),
            share_period_ticks: 5,
            quiet_when_alone: false,
            fuse_period_ticks: 5,
            control_period_s: DEFAULT_CONTROL_PERIOD_S,
            extent_m: crate::mapping::logodds::DEFAULT_EXTENT_M,
            hull_picture_times_s: vec![30.0, 90.0, 180.0],
            checkpoints: true,
            viz_period_ticks: 5,
            tuning: Vec::new(),
        }
    }
}

/// The sensor messages of one tick. The caller assembles them: all three belong to `tick`.
#[derive(Debug, Clone, Copy)]
pub struct TickInput<'a> {
    pub tick: u64,
    /// Odometry pose of this tick (odom frame).
    pub odom: Pose2,
    /// The scan header and its ranges (the scan counts when its header carries `tick`).
    pub scan_header: ScanHeader,
    pub ranges: &'a [f32],
    /// The radio view of this tick.
    pub radio: Option<RadioMsg>,
}

/// What one tick produced, in the order the caller must act on it: write the checkpoint,
/// then publish the envelope, the status and the command.
#[derive(Debug, Clone)]
pub struct TickOutput {
    /// The command for this tick (to the world).
    pub cmd: CmdMsg,
    /// Status of this tick (to the orchestrator).
    pub status: StatusMsg,
    /// A share envelope to broadcast, if one is due.
    pub envelope: Option<Vec<u8>>,
    /// A checkpoint to write *before* the envelope goes out, so nothing shared is lost.
    pub checkpoint: Option<Checkpoint>,
    /// An Algorithm 2 picture due at this tick (`seal`), with its file stem.
    pub picture: Option<(String, HullPicture)>,
    /// The brain's decision-log entries of this tick.
    pub events: Vec<BrainEvent>,
    /// A viz frame ([`ipc_types::viz`]) every `viz_period_ticks`.
    pub viz: Option<Vec<u8>>,
}

/// Why a checkpoint was not restored.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RestoreError {
    #[error("checkpoint belongs to robot {found}, not {me}")]
    OtherRobot { found: u32, me: u32 },
}

/// One robot's brain, localization and share state. See the module docs.
pub struct Agent {
    cfg: AgentConfig,
    brain: Brain,
    loc: Localizer,
    outbox: Outbox,
    inbox: Inbox,
    pending: Vec<exchange::Pending>,
    counters: Counters,
    rejects: exchange::RejectLog,
    last_tick: Option<u64>,
    /// Take a frame out of use and look for the neighbour where the teammates place it,
    /// when the teammates' opinions contradict it (`consistency::distrusts`; on by default;
    /// `SEAL_TUNE=frame_distrust=0` turns it off).
    frame_distrust: bool,
    /// The last tick whose [`Agent::finish_tick`] ran.
    finished_tick: Option<u64>,
    state: AgentState,
    decision_goal: Option<(f64, f64)>,
    done: bool,
    frontiers: u32,
    /// Ticks at which a hull picture is due.
    picture_ticks: Vec<u64>,
    /// A teammate not heard from for this many ticks is left out of planning (30 s: the
    /// brain uses the last 10 s for most things, the seal auction the whole window).
    neighbour_stale_ticks: u64,
    /// Scans whose header could not be used.
    scans_rejected: u64,
    /// Ticks stepped by this incarnation.
    stepped: u64,
    /// The last tick whose radio had a teammate in range (sharing to nobody is skipped).
    last_in_range_tick: Option<u64>,
    /// `cfg.fuse_period_ticks` rescaled to the control period (at least 1).
    fuse_period_ticks: u64,
    /// Knowledge summaries out and in ([`relay`]).
    relay: relay::KnowledgeRelay,
}

impl Agent {
    /// A fresh agent (empty map; known frames only in `known-start` mode).
    pub fn new(cfg: AgentConfig) -> Agent {
        let me = cfg.robot_id;
        let dt = cfg.control_period_s;
        let mut brain_cfg = BrainConfig {
            robot: cfg.robot,
            extent_m: cfg.extent_m,
            // Agents replan and share on different ticks, so the lockstep clock does not
            // wait for every agent's heavy tick at once.
            replan_phase: me as u32,
            mapping: cfg.mapping,
            strategy: cfg.strategy,
            rrt_seed: me as u64,
            ..BrainConfig::default()
        }
        .with_control_period(dt);
        // The pose graph is on by default (`SEAL_TUNE=loop_closure=0` turns it off) since
        // its matches are held to the drift the travel allows: office seed 1006 (tuning)
        // ATE 0.332 → 0.183 m, bookstore seeds 1–3 0.078 → 0.070 m (see the README).
        let mut loop_closure = true;
        let mut tracking = false;
        // The walls' heading reference is on by default (`SEAL_TUNE=heading_ref=0` turns it
        // off): the first scan's wall directions hold the heading modulo 90°.
        let mut heading_ref = true;
        // Delta tiles (`SEAL_TUNE=share_delta=0` sends every changed tile in full).
        let mut share_delta = true;
        // A frame the teammates contradict is distrusted and looked for where they place
        // the neighbour (`SEAL_TUNE=frame_distrust=0` turns it off); it cannot fire in a
        // team of 3. 6 robots, generated 40 m worlds, run seed 101: the wrong frames were
        // gone after one distrust each, mapping time −6 … +3 % (see the README).
        let mut frame_distrust = true;
        // Knowledge summaries (`SEAL_TUNE=known_relay=0` sends and places none).
        let mut known_relay = true;
        let mut known_period_s = relay::PERIOD_S;
        let mut loc_cfg = LocalizerConfig::new(cfg.localization, me as u32)
            .with_gate_for_team(cfg.robots, None)
            .for_world_extent(cfg.extent_m);
        for (name, value) in &cfg.tuning {
            if name == "match_gate" {
                loc_cfg = loc_cfg.with_gate_for_team(cfg.robots, Some(*value != 0.0));
            } else if name == "match_min_inliers" {
                loc_cfg.match_min_inliers = *value;
            } else if name == "rssi_slack" {
                loc_cfg.rssi_slack = *value;
            } else if name == "radio_vetoes_to_drop" {
                loc_cfg.radio_vetoes_to_drop = *value as u32;
            } else if name == "track_supported" {
                loc_cfg.track_supported_in_large_teams = *value != 0.0;
            } else if name == "relay_frames" {
                loc_cfg.relay_frames = *value != 0.0;
            } else if name == "skip_unchanged" {
                loc_cfg.skip_unchanged = *value != 0.0;
            } else if name == "wide_match_period" {
                loc_cfg.wide_match_period_ticks = value.max(0.0) as u64;
            } else if name == "search_period" {
                loc_cfg.search_period_ticks = value.max(0.0) as u64;
            } else if name == "budget_min_neighbours" {
                loc_cfg.budget_min_neighbours = value.max(0.0) as usize;
            } else if name == "pf.scan_map_stride" {
                loc_cfg.scan_map_beam_stride = value.max(1.0) as usize;
            } else if name == "quiet_backoff" {
                loc_cfg.max_quiet_backoff = value.max(1.0) as u64;
            } else if name == "loop_closure" {
                loop_closure = *value != 0.0;
            } else if name == "tracking" {
                tracking = *value != 0.0;
            } else if name == "heading_ref" {
                heading_ref = *value != 0.0;
            } else if name == "share_delta" {
                share_delta = *value != 0.0;
            } else if name == "frame_distrust" {
                frame_distrust = *value != 0.0;
            } else if name == "known_relay" {
                known_relay = *value != 0.0;
            } else if name == "known_period_s" {
                known_period_s = *value;
            } else if name == "scratch_keep" {
                crate::scratch::set_keeping(*value != 0.0);
            } else if !apply_tuning(&mut brain_cfg, name, *value) {
                warn!("unknown tuning parameter {name:?} ignored");
            }
        }
        let mut brain = Brain::new(brain_cfg);
        let known = known_frames(&cfg);
        let loc = Localizer::new(
            LocalizerConfig {
                radio: cfg.radio,
                odom_noise: cfg.odom_noise,
                mapping: cfg.mapping,
                loop_closure,
                tracking,
                heading_ref,
                ..loc_cfg
            }
            .with_control_period(dt),
            known.clone(),
        );
        for (&j, t) in &known {
            brain.map_mut().set_neighbour_transform(j, *t);
        }
        let picture_ticks = cfg
            .hull_picture_times_s
            .iter()
            .filter(|t| t.is_finite() && **t >= 0.0)
            .map(|t| (t / dt).round() as u64)
            .collect();
        let mut outbox = Outbox::new(me as u32, cfg.incarnation);
        outbox.delta = share_delta;
        Agent {
            outbox,
            inbox: Inbox::new(me as u32, cfg.robots as u32),
            brain,
            loc,
            pending: Vec::new(),
            counters: Counters::default(),
            rejects: exchange::RejectLog::default(),
            last_tick: None,
            frame_distrust,
            finished_tick: None,
            state: AgentState::Starting,
            decision_goal: None,
            done: false,
            frontiers: 0,
            picture_ticks,
            neighbour_stale_ticks: rescale_ticks(150, dt),
            scans_rejected: 0,
            stepped: 0,
            last_in_range_tick: None,
            fuse_period_ticks: rescale_ticks(cfg.fuse_period_ticks, dt).max(1),
            relay: relay::KnowledgeRelay::new(known_relay, known_period_s, dt),
            cfg,
        }
    }

    /// Continues from a checkpoint of this robot: the own map, the share bookkeeping and
    /// the localization state.
    pub fn restore(&mut self, ck: &Checkpoint) -> Result<(), RestoreError> {
        let me = self.cfg.robot_id as u32;
        if ck.robot_id != me {
            return Err(RestoreError::OtherRobot {
                found: ck.robot_id,
                me,
            });
        }
        for t in &ck.own_tiles {
            self.brain.map_mut().own_mut().restore_tile(t);
        }
        self.outbox.restore(ck.seq, &ck.tile_seq, &ck.unsent);
        if let Some(l) = &ck.localization {
            self.loc.restore(l);
        }
        self.brain.resume(&ck.blacklist);
        // Restored tiles were shared before; nothing new to send for them.
        self.brain.map_mut().own_mut().take_dirty_tiles();
        Ok(())
    }

    /// The configuration.
    pub fn config(&self) -> &AgentConfig {
        &self.cfg
    }

    /// The brain (map, goal, statistics).
    pub fn brain(&self) -> &Brain {
        &self.brain
    }

    /// The localization.
    pub fn localizer(&self) -> &Localizer {
        &self.loc
    }

    /// Knowledge-summary counters ([`relay`]).
    pub fn relay_stats(&self) -> RelayStats {
        self.relay.stats
    }

    /// Traffic counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The last tick stepped.
    pub fn last_tick(&self) -> Option<u64> {
        self.last_tick
    }

    /// Ticks stepped by this incarnation.
    pub fn ticks_stepped(&self) -> u64 {
        self.stepped
    }

    /// Whether `tick` is new (ticks are stepped once, in increasing order).
    pub fn is_new_tick(&self, tick: u64) -> bool {
        self.last_tick.is_none_or(|t| tick > t)
    }

    /// One control tick. Ticks that are not new are ignored (`None`).
    pub fn step(&mut self, input: &TickInput<'_>) -> Option<TickOutput> {
        let tick = input.tick;
        if !self.is_new_tick(tick) {
            return None;
        }
        if let Some(prev) = self.last_tick {
            // A caller that did not finish the previous tick (tests): finish it now, so the
            // order of the work is the same either way.
            self.finish_tick(prev);
        }
        let _tick_scope = profile::scope(Stage::Tick);
        self.stepped += 1;
        self.last_tick = Some(tick);
        let radio_now = input.radio.filter(|r| r.tick == tick);
        if let Some(r) = &radio_now {
            self.loc.record_radio(tick, r);
            let me = self.cfg.robot_id as u32;
            if r.links().iter().any(|l| l.in_range == 1 && l.peer != me) {
                self.last_in_range_tick = Some(tick);
            }
        }
        {
            let _s = profile::scope(Stage::Accept);
            self.consume_due(tick, radio_now.as_ref());
        }

        let scan_ok = input.scan_header.tick == tick && !input.ranges.is_empty();
        let scan = if scan_ok {
            self.validate_scan(input)
        } else {
            None
        };
        let pose = {
            let _s = profile::scope(Stage::ParticleFilter);
            self.loc
                .update_own(tick, input.odom, self.brain.map().own(), scan.as_ref())
        };
        if let Some(s) = &scan {
            let _s = profile::scope(Stage::MapUpdate);
            self.brain.on_scan(pose, s);
        }
        let neighbours = self.neighbour_views(tick);
        let (v, w) = if scan_ok {
            let d = self.brain.decide(tick, pose, scan.as_ref(), &neighbours);
            self.decision_goal = d.goal;
            self.done = d.done;
            self.frontiers = d.frontiers as u32;
            self.state = if d.done {
                AgentState::Done
            } else {
                AgentState::Exploring
            };
            (d.v_mps, d.omega_rps)
        } else {
            (0.0, 0.0)
        };

        let (checkpoint, envelope) = self.share(tick, pose);
        let picture = {
            let _s = profile::scope(Stage::Report);
            self.picture_due(tick)
        };
        let _report = profile::scope(Stage::Report);
        let status = self.status(tick, pose, radio_now.as_ref());
        let viz = (self.cfg.viz_period_ticks > 0 && tick.is_multiple_of(self.cfg.viz_period_ticks))
            .then(|| self.viz_frame(tick, pose, &neighbours).encode())
            .and_then(|r| r.map_err(|e| warn!("viz frame not built: {e}")).ok());
        let cmd = CmdMsg {
            robot_id: self.cfg.robot_id as u32,
            kind: CMD_CONTROL,
            tick,
            v_mps: v,
            omega_rps: w,
            pid: 0,
            _pad: 0,
        };
        Some(TickOutput {
            cmd,
            status,
            envelope,
            checkpoint,
            picture,
            events: self.take_events(),
            viz,
        })
    }

    /// The second half of tick `tick`, after its output is out (issue 15: the world and the
    /// orchestrator step on meanwhile): the neighbours' frames and the fused map. Its
    /// results first count at the next tick, as they did when it ran before the output was
    /// built (the output never read them: shares and statuses carry the frames of the
    /// previous tick's solve), so splitting the tick changes no decision.
    pub fn finish_tick(&mut self, tick: u64) {
        if self.last_tick != Some(tick) || self.finished_tick == Some(tick) {
            return;
        }
        self.finished_tick = Some(tick);
        let _tick_scope = profile::scope(Stage::Tick);
        self.loc.update_frames(tick, self.brain.map_mut());
        if tick.is_multiple_of(FRAME_CHECK_TICKS) {
            self.log_frame_check(tick);
        }
        let _s = profile::scope(Stage::Fusion);
        if (tick + self.cfg.robot_id as u64).is_multiple_of(self.fuse_period_ticks) {
            self.brain.map_mut().refresh();
        } else {
            self.brain.map_mut().refresh_local();
        }
    }

    /// Logs each neighbour whose used frame a teammate's opinion contradicts
    /// (`localization::manager::consistency`; nothing is changed by it).
    fn log_frame_check(&mut self, tick: u64) {
        use crate::localization::manager::consistency::{distrusts, tally};
        let ops = self.loc.check_frames();
        for (peer, agree, disagree) in tally(&ops) {
            if disagree == 0 {
                continue;
            }
            let Some(ours) = self.loc.used_frame(peer) else {
                continue;
            };
            let worst = ops
                .iter()
                .filter(|o| o.peer == peer)
                .max_by(|a, b| a.offset_m.total_cmp(&b.offset_m));
            if let Some(w) = worst {
                tracing::info!(
                    tick,
                    peer,
                    agree,
                    disagree,
                    via = w.via,
                    offset_m = w.offset_m,
                    dyaw_deg = w.dyaw_rad.to_degrees(),
                    ours_x_m = ours.x_m,
                    ours_y_m = ours.y_m,
                    ours_yaw_rad = ours.yaw_rad,
                    via_x_m = w.composed.x_m,
                    via_y_m = w.composed.y_m,
                    via_yaw_rad = w.composed.yaw_rad,
                    "frame check: a teammate places this neighbour elsewhere"
                );
            }
            if self.frame_distrust
                && distrusts(agree, disagree)
                && self.loc.distrust_frame(peer, tick, (agree, disagree))
            {
                tracing::info!(
                    tick,
                    peer,
                    agree,
                    disagree,
                    "frame distrusted: teammates place this neighbour elsewhere; its map \
                     is taken off the team map, and the next solves match it where the \
                     teammates place it (used as they place it unless the radio rules that out)"
                );
            }
        }
    }

    /// The decision log of this tick: the brain's, then the loop closures and the frame
    /// decisions.
    fn take_events(&mut self) -> Vec<BrainEvent> {
        let mut events = self.brain.take_events();
        let closures = self.loc.take_closure_events();
        events.extend(closures.into_iter().map(BrainEvent::LoopClosure));
        let frames = self.loc.take_frame_events();
        events.extend(frames.into_iter().map(BrainEvent::Frame));
        events
    }

    /// The scan of this tick, if its header is usable (a bad one is counted and logged
    /// once).
    fn validate_scan<'a>(&mut self, input: &TickInput<'a>) -> Option<Scan<'a>> {
        match Scan::new(&input.scan_header, input.ranges) {
            Ok(s) => Some(s),
            Err(e) => {
                if self.scans_rejected == 0 {
                    warn!(tick = input.tick, "scan ignored: {e}");
                }
                self.scans_rejected += 1;
                None
            }
        }
    }

    /// A hull picture, when one is due at this tick.
    fn picture_due(&self, tick: u64) -> Option<(String, HullPicture)> {
        if !self.picture_ticks.contains(&tick) {
            return None;
        }
        let t = tick as f64 * self.cfg.control_period_s;
        let me = self.cfg.robot_id;
        self.hull_picture()
            .map(|p| (format!("hull-{me}-{t:.0}s"), p))
    }
}

/// Sets one brain parameter by name (experiments, `SEAL_TUNE`); `false` for an unknown name.
pub fn apply_tuning(cfg: &mut BrainConfig, name: &str, v: f64) -> bool {
    let s = &mut cfg.seal;
    match name {
        "seal.visit_cap_m2" => s.visit_cap_m2 = v,
        "seal.min_gain_m2" => s.min_gain_m2 = v,
        "seal.local_m" => s.local_m = v,
        "seal.component_open" => s.component_open = v != 0.0,
        "seal.own_cell_first" => s.own_cell_first = v != 0.0,
        "seal.gain_weight" => s.auction.gain_weight = v,
        "seal.commit_bonus_m" => s.auction.commit_bonus_m = v,
        "seal.hysteresis_m" => s.auction.hysteresis_m = v,
        "seal.sensor_range_m" => s.auction.sensor_range_m = v,
        "seal.sweep_m" => s.auction.sweep_m = v,
        "seal.sweep_bonus_m" => s.auction.sweep_bonus_m = v,
        "seal.hold_when_announced" => s.auction.hold_when_announced = v != 0.0,
        "seal.max_searches" => s.auction.max_searches = v.max(0.0) as usize,
        "gp.free_beam_stride" => cfg.gp.free_beam_stride = v.max(1.0) as usize,
        "min_frontier_cells" => cfg.min_frontier_cells = v.max(1.0) as usize,
        "tight_lethal_margin_m" => cfg.tight_lethal_margin_m = v,
        "tight_ignores_neighbours" => cfg.tight_ignores_neighbours = v != 0.0,
        "replan_period_ticks" => cfg.replan_period_ticks = v.max(1.0) as u32,
        "unknown_reach_m" => cfg.costmap.unknown_reach_m = v,
        "known_memory" => cfg.known_memory = v != 0.0,
        "pocket_min_cells" => cfg.pocket_min_cells = v.max(0.0) as usize,
        "hysteresis_m" => cfg.hysteresis_m = v,
        "commit_radius_m" => cfg.commit_radius_m = v,
        "commit_min_cells" => cfg.commit_min_cells = v.max(1.0) as usize,
        "neighbour_penalty_m" => cfg.neighbour_penalty_m = v,
        "moving_body_lethal_within_m" => cfg.moving_body_lethal_within_m = v,
        "moving_body_cost_m" => cfg.moving_body_cost_m = v,
        "no_progress_ticks" => cfg.no_progress_ticks = v.max(1.0) as u32,
        "looks.range_m" => cfg.looks.range_m = v,
        "looks.looks" => cfg.looks.looks = v.clamp(1.0, 255.0) as u8,
        "looks.min_interval_ticks" => cfg.looks.min_interval_ticks = v.max(0.0) as u64,
        _ => return false,
    }
    true
}

/// Parses `name=value,name=value` (the `SEAL_TUNE` environment variable).
pub fn parse_tuning(text: &str) -> Result<Vec<(String, f64)>, String> {
    text.split(',')
        .map(str::trim)
        .filter(|p| !p.is_empty())
        .map(|p| {
            let (k, v) = p
                .split_once('=')
                .ok_or_else(|| format!("{p:?} is not name=value"))?;
            let v: f64 = v
                .trim()
                .parse()
                .map_err(|_| format!("{p:?}: {v:?} is not a number"))?;
            Ok((k.trim().to_string(), v))
        })
        .collect()
}

/// `odom_me_from_odom_j` for every teammate, where the mode is told the start poses.
fn known_frames(cfg: &AgentConfig) -> BTreeMap<u32, Pose2> {
    let me = cfg.robot_id;
    let mut known = BTreeMap::new();
    let Some(starts) = &cfg.known_starts else {
        return known;
    };
    let Some(my_start) = starts.get(me).copied() else {
        return known;
    };
    for (j, s) in starts.iter().enumerate() {
        if j != me {
            known.insert(j as u32, my_start.inverse().compose(s));
        }
    }
    known
}

impl std::fmt::Debug for Agent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Agent")
            .field("robot_id", &self.cfg.robot_id)
            .field("last_tick", &self.last_tick)
            .field("state", &self.state)
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests;
