//! The iceoryx2 server loop: lockstep clock, sensors out, commands in, truth to the
//! orchestrator (DESIGN §2–3).
//!
//! One control tick `k`:
//! 0. hold: if the supervisor announced that an agent is being restarted, wait (bounded by
//!    the clock's `startup_timeout_ms`) until it has said hello, so it receives tick `k`;
//! 1. publish `odom`, `scan`, `radio` of tick `k` for every robot and wake its agent;
//!    publish `truth` of tick `k` and wake the observer (the orchestrator);
//! 2. wait until every live agent has answered tick `k` with a command and the observer has
//!    acknowledged tick `k` — an agent silent past `agent_timeout_ms` is marked absent, its
//!    robot stops and the world no longer waits for it until it speaks again; as soon as
//!    every live agent has answered, write the world checkpoint (state of `k` + commands);
//! 3. step the physics one control period with those commands.
//!
//! The same seed therefore gives the same run however fast the machine is. A server
//! started with `resume` continues from the checkpoint instead of the start-up handshake:
//! it steps the checkpointed tick with the recorded commands and goes on with the next one
//! ([`crate::checkpoint`]).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use ipc_types::config::SimConfig;
use ipc_types::msg::{
    CmdMsg, OdomMsg, RadioMsg, SupervisorMsg, TruthMsg, CMD_CONTROL, CMD_HELLO, SUP_ACK,
    SUP_AGENT_ANSWERED, SUP_AGENT_DOWN, SUP_AGENT_RESTARTING, SUP_SHUTDOWN,
};
use ipc_types::names;
use ipc_types::transport::{self, BestEffort, BusSpec, Pub, ScanPub, Sub};
use ipc_types::Pose2;
use tracing::{info, warn};

use crate::checkpoint::{self, SlotState, WorldCheckpoint};
use crate::sim::Sim;
use crate::timing::{LockstepTiming, Phase};
use crate::world::World;

/// Everything the server needs, resolved by `main`.
pub struct ServerArgs {
    pub world: World,
    pub starts: Vec<Pose2>,
    pub seed: u64,
    pub cfg: SimConfig,
    pub bus: BusSpec,
    /// Pace simulated time at this multiple of real time (None: as fast as lockstep allows).
    pub real_time_factor: Option<f64>,
    /// Wait for the observer's acknowledgement of every tick (the orchestrator's lockstep).
    pub observer: bool,
    /// Stop after this many ticks (None: until told to stop).
    pub max_ticks: Option<u64>,
    /// Write the world checkpoint here every tick.
    pub checkpoint: Option<PathBuf>,
    /// Continue from `checkpoint` if it exists (a restart after a crash).
    pub resume: bool,
}

struct RobotPorts {
    odom: Pub<OdomMsg>,
    scan: ScanPub,
    radio: Pub<RadioMsg>,
    cmd: Sub<CmdMsg>,
    wake: iceoryx2::port::notifier::Notifier<transport::Ipc>,
}

/// Every port of the world-server; the node is kept alive with them.
struct Ports {
    robots: Vec<RobotPorts>,
    truth: Pub<TruthMsg>,
    supervisor: Sub<SupervisorMsg>,
    observer_wake: iceoryx2::port::notifier::Notifier<transport::Ipc>,
    world_wake: iceoryx2::port::listener::Listener<transport::Ipc>,
    _node: transport::IpcNode,
}

impl Ports {
    fn open(bus: &BusSpec, robots: usize, beams: usize) -> Result<Ports> {
        let node = bus.node("world-server")?;
        let mut ports = Vec::with_capacity(robots);
        for i in 0..robots {
            ports.push(RobotPorts {
                odom: transport::publisher(
                    bus,
                    &node,
                    &names::odom(i),
                    transport::point_to_point(),
                )?,
                scan: transport::scan_publisher(bus, &node, &names::scan(i), beams)?,
                radio: transport::publisher(
                    bus,
                    &node,
                    &names::radio(i),
                    transport::point_to_point(),
                )?,
                cmd: transport::subscriber(
                    bus,
                    &node,
                    &names::cmd(i),
                    transport::point_to_point(),
                )?,
                wake: transport::notifier(bus, &node, &names::wake(i))?,
            });
        }
        Ok(Ports {
            robots: ports,
            truth: transport::publisher(bus, &node, names::TRUTH, transport::point_to_point())?,
            supervisor: transport::subscriber(
                bus,
                &node,
                names::SUPERVISOR,
                transport::point_to_point(),
            )?,
            observer_wake: transport::notifier(bus, &node, names::OBSERVER_WAKE)?,
            world_wake: transport::listener(bus, &node, names::WORLD_WAKE)?,
            _node: node,
        })
    }
}

/// Per-robot lockstep bookkeeping.
#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    /// The world waits for this robot's agent.
    live: bool,
    /// Said hello while a tick was in flight: live from the next tick on.
    live_next: bool,
    /// Its agent is being restarted: the next tick is not published before it said hello.
    hold: bool,
    /// Command received for the tick in flight.
    cmd: Option<(f64, f64)>,
}

impl Slot {
    fn state(&self) -> SlotState {
        SlotState {
            live: self.live,
            live_next: self.live_next,
            hold: self.hold,
        }
    }

    fn from_state(s: SlotState, cmd: Option<(f64, f64)>) -> Slot {
        Slot {
            live: s.live,
            live_next: s.live_next,
            hold: s.hold,
            cmd,
        }
    }
}

/// How waiting for a tick's answers ended.
enum Answered {
    /// Every live agent and the observer answered: step the physics.
    Step,
    /// The supervisor asked for shutdown, or the process for termination.
    Stop,
}

/// The lockstep loop's state.
struct Server {
    sim: Sim,
    ports: Ports,
    slots: Vec<Slot>,
    scan_buf: Vec<f32>,
    cfg: SimConfig,
    observer: bool,
    real_time_factor: Option<f64>,
    max_ticks: Option<u64>,
    checkpoint: Option<PathBuf>,
    checkpoint_warned: bool,
    resume: bool,
    wall_start: Instant,
    /// Notifying the agents and the observer; a lost wake-up only delays them.
    notify: BestEffort,
    /// Waiting on `world/wake`; a failed wait only makes the loop poll.
    wait: BestEffort,
    /// Where the wall time goes, logged at the end ([`crate::timing`]).
    timing: LockstepTiming,
    /// When each agent's answer to the tick in flight was read, after the publication.
    answered_after: Vec<Option<Duration>>,
}

/// Runs the world until the supervisor or a signal stops it, or `max_ticks` pass.
pub fn run(args: ServerArgs) -> Result<()> {
    let n = args.starts.len();
    let sim = Sim::new(args.world, args.starts, args.cfg, args.seed)
        .context("cannot set up the simulation")?;
    let ports = Ports::open(&args.bus, n, args.cfg.lidar.beams)?;
    let mut server = Server {
        sim,
        ports,
        slots: vec![Slot::default(); n],
        scan_buf: vec![0f32; args.cfg.lidar.beams],
        cfg: args.cfg,
        observer: args.observer,
        real_time_factor: args.real_time_factor,
        max_ticks: args.max_ticks,
        checkpoint: args.checkpoint,
        checkpoint_warned: false,
        resume: args.resume,
        wall_start: Instant::now(),
        notify: BestEffort::new("notify the agents or the observer"),
        wait: BestEffort::new("wait on world/wake"),
        timing: LockstepTiming::new(n),
        answered_after: vec![None; n],
    };
    let result = server.run();
    if server.timing.ticks() > 0 {
        let t = &server.timing;
        // The fields are what the orchestrator reads back into report.json
        // (`world_server.lockstep`); the message is for people.
        info!(
            ticks = t.ticks(),
            publish_s = t.phase_s(Phase::Publish),
            agents_s = t.phase_s(Phase::Agents),
            observer_s = t.phase_s(Phase::Observer),
            checkpoint_s = t.phase_s(Phase::Checkpoint),
            physics_s = t.phase_s(Phase::Physics),
            first_to_last_s = t.spread_s(),
            last_answers = %t.last_answers_json(),
            "lockstep timing: {}",
            t.summary()
        );
    }
    server.notify.report();
    server.wait.report();
    result
}

impl Server {
    fn run(&mut self) -> Result<()> {
        if self.resume_from_checkpoint()? {
            info!(tick = self.sim.tick(), "resumed from the world checkpoint");
        } else {
            if !self.await_hellos()? {
                return Ok(());
            }
            info!("all agents ready; starting the clock");
        }
        self.reset_pacing();
        loop {
            let tick = self.begin_tick();
            if let Answered::Stop = self.await_held_agents(tick) {
                return Ok(());
            }
            let t0 = Instant::now();
            self.publish_tick()?;
            self.timing.add(Phase::Publish, t0.elapsed());
            match self.await_answers(tick)? {
                Answered::Stop => return Ok(()),
                Answered::Step => {}
            }
            if self.max_ticks.is_some_and(|m| tick + 1 >= m) {
                info!(tick, "max ticks reached");
                return Ok(());
            }
            let t0 = Instant::now();
            self.step();
            self.timing.add(Phase::Physics, t0.elapsed());
            self.timing.end_tick(&self.answered_after);
        }
    }

    /// With `resume` and a checkpoint: restores it and steps its tick with its commands, so
    /// the loop goes on with the next tick. False when there is nothing to resume from.
    fn resume_from_checkpoint(&mut self) -> Result<bool> {
        let Some(path) = self.checkpoint.as_ref().filter(|_| self.resume) else {
            return Ok(false);
        };
        let Some(ck) = checkpoint::read(path)? else {
            warn!(path = %path.display(), "no world checkpoint to resume from; starting afresh");
            return Ok(false);
        };
        anyhow::ensure!(
            ck.slots.len() == self.slots.len(),
            "the world checkpoint {} has {} robots, this run {}",
            path.display(),
            ck.slots.len(),
            self.slots.len()
        );
        self.sim
            .restore(&ck.sim)
            .with_context(|| format!("cannot resume from {}", path.display()))?;
        for (slot, (s, cmd)) in self.slots.iter_mut().zip(ck.slots.iter().zip(&ck.cmds)) {
            *slot = Slot::from_state(*s, *cmd);
        }
        info!(
            tick = ck.tick(),
            "stepping the checkpointed tick with its recorded commands"
        );
        let cmds: Vec<Option<(f64, f64)>> = self.slots.iter().map(|s| s.cmd).collect();
        self.sim.step_control(&cmds);
        Ok(true)
    }

    /// Real-time pacing goes on from the current simulated time, now.
    fn reset_pacing(&mut self) {
        let now = Instant::now();
        let behind = match self.real_time_factor {
            Some(f) if f > 0.0 => {
                Duration::try_from_secs_f64(self.sim.sim_time_s() / f).unwrap_or_default()
            }
            _ => Duration::ZERO,
        };
        self.wall_start = now.checked_sub(behind).unwrap_or(now);
    }

    /// Start-up handshake: every agent says hello once all its ports exist, so nothing it
    /// must see is published before it is connected. False when terminated meanwhile.
    fn await_hellos(&mut self) -> Result<bool> {
        let n = self.slots.len();
        let timeout_ms = self.cfg.clock.startup_timeout_ms;
        let startup_deadline = Instant::now() + Duration::from_millis(timeout_ms);
        info!(robots = n, "waiting for agents to say hello");
        loop {
            if transport::termination_requested() {
                info!("termination requested during start-up");
                return Ok(false);
            }
            self.wait_for_wake();
            for (i, p) in self.ports.robots.iter().enumerate() {
                while let Ok(Some(s)) = p.cmd.receive() {
                    if s.payload().kind == CMD_HELLO {
                        self.slots[i].live = true;
                    }
                }
            }
            if self.slots.iter().all(|s| s.live) {
                return Ok(true);
            }
            if Instant::now() > startup_deadline {
                let missing: Vec<usize> = (0..n).filter(|&i| !self.slots[i].live).collect();
                bail!("agents {missing:?} did not say hello within {timeout_ms} ms");
            }
        }
    }

    fn wait_for_wake(&mut self) {
        let r = self
            .ports
            .world_wake
            .timed_wait(|_| {}, Duration::from_millis(20));
        self.wait.check(r);
    }

    /// Step 0: while an agent that is being restarted has not said hello, the tick is not
    /// published (so the ticks it misses do not depend on how long its restart takes). A
    /// hello (or an answer) releases it: its ports exist, it receives this tick. Bounded by
    /// `startup_timeout_ms`, after which the tick goes on without it; the supervisor's
    /// "agent down" releases it at once.
    fn await_held_agents(&mut self, tick: u64) -> Answered {
        if !self.slots.iter().any(|s| s.hold) {
            return Answered::Step;
        }
        let bound = Duration::from_millis(self.cfg.clock.startup_timeout_ms);
        let since = Instant::now();
        let held: Vec<usize> = (0..self.slots.len())
            .filter(|&i| self.slots[i].hold)
            .collect();
        info!(tick, ?held, "holding the clock for restarting agents");
        loop {
            let mut ignored_ack = false;
            if self.read_supervisor(tick, &mut ignored_ack) {
                info!(tick, "supervisor asked for shutdown");
                return Answered::Stop;
            }
            for (i, p) in self.ports.robots.iter().enumerate() {
                while let Ok(Some(s)) = p.cmd.receive() {
                    let c = *s.payload();
                    let slot = &mut self.slots[i];
                    if c.kind == CMD_HELLO || (c.kind == CMD_CONTROL && slot.hold) {
                        // Nothing of this tick is out yet: the agent receives all of it.
                        if slot.hold {
                            info!(robot = i, pid = c.pid, tick, "restarted agent said hello");
                        }
                        slot.hold = false;
                        slot.live = true;
                        slot.live_next = false;
                    }
                }
            }
            if !self.slots.iter().any(|s| s.hold) {
                break;
            }
            if transport::termination_requested() {
                info!(tick, "termination requested");
                return Answered::Stop;
            }
            if since.elapsed() > bound {
                for (i, s) in self.slots.iter_mut().enumerate().filter(|(_, s)| s.hold) {
                    warn!(
                        robot = i,
                        tick,
                        "restarting agent did not say hello within {bound:?}; going on without it"
                    );
                    s.hold = false;
                    s.live = false;
                }
                break;
            }
            self.wait_for_wake();
        }
        for (i, s) in self.slots.iter().enumerate() {
            self.sim.set_agent_live(i, s.live);
        }
        // Real-time pacing: the hold is not simulated time.
        self.wall_start += since.elapsed();
        Answered::Step
    }

    /// Clears last tick's commands and promotes agents that said hello; returns the tick.
    fn begin_tick(&mut self) -> u64 {
        let tick = self.sim.tick();
        for (i, s) in self.slots.iter_mut().enumerate() {
            s.cmd = None;
            if s.live_next {
                s.live = true;
                s.live_next = false;
            }
            self.sim.set_agent_live(i, s.live);
        }
        tick
    }

    /// Step 1: each robot's sensors of this tick and its wake-up, then the truth and the
    /// observer's wake-up.
    fn publish_tick(&mut self) -> Result<()> {
        let beams = self.scan_buf.len();
        let (sim, ports, notify) = (&mut self.sim, &self.ports, &mut self.notify);
        // The scans are cast on two threads (`sim::scans`); the radio and odometry messages
        // read the tick's state, which casting does not change.
        let radio: Vec<_> = (0..ports.robots.len()).map(|i| sim.radio(i)).collect();
        let odom: Vec<_> = (0..ports.robots.len()).map(|i| sim.odom(i)).collect();
        sim.scan_all(beams, |i, header, ranges| -> Result<()> {
            let Some(p) = ports.robots.get(i) else {
                return Ok(());
            };
            let mut sample = p
                .scan
                .loan_slice_uninit(ranges.len())
                .context("scan loan")?;
            *sample.user_header_mut() = header;
            let sample = sample.write_from_slice(ranges);
            sample.send().context("scan publish")?;
            p.radio.send_copy(radio[i]).context("radio publish")?;
            // Odometry last: an agent takes the tick from it (and waits for the other two).
            p.odom.send_copy(odom[i]).context("odom publish")?;
            // Woken at once: this agent computes while the next robots' scans are cast
            // (issue 15); what it reads of the tick is the same either way.
            notify.check(p.wake.notify());
            Ok(())
        })?;
        self.ports
            .truth
            .send_copy(self.sim.truth())
            .context("truth publish")?;
        self.notify.check(self.ports.observer_wake.notify());
        Ok(())
    }

    /// Step 2: waits until every live agent has answered `tick` and the observer
    /// acknowledged it; an agent silent past `agent_timeout_ms` is marked absent and its
    /// robot stops.
    fn await_answers(&mut self, tick: u64) -> Result<Answered> {
        let agent_timeout = Duration::from_millis(self.cfg.clock.agent_timeout_ms);
        let observer_timeout = Duration::from_secs(60);
        let published = Instant::now();
        let mut observer_acked = !self.observer;
        let mut checkpointed = None;
        self.answered_after.fill(None);
        loop {
            // The supervisor first: its "agent restarting" precedes that agent's new hello.
            let shutdown = self.read_supervisor(tick, &mut observer_acked);
            self.collect_commands(tick, published);
            let agents_answered = self.slots.iter().all(|s| !s.live || s.cmd.is_some());
            if shutdown {
                info!(tick, "supervisor asked for shutdown");
                return Ok(Answered::Stop);
            }
            if agents_answered && checkpointed.is_none() {
                self.timing.add(Phase::Agents, published.elapsed());
                // Before the observer's acknowledgement: the orchestrator waits for this
                // checkpoint before it injects a fault at this tick.
                let t0 = Instant::now();
                self.write_checkpoint();
                self.timing.add(Phase::Checkpoint, t0.elapsed());
                checkpointed = Some(Instant::now());
            }
            if let (Some(since), true) = (checkpointed, observer_acked) {
                self.timing.add(Phase::Observer, since.elapsed());
                return Ok(Answered::Step);
            }
            if transport::termination_requested() {
                info!(tick, "termination requested");
                return Ok(Answered::Stop);
            }
            let waited = published.elapsed();
            if !agents_answered && waited > agent_timeout {
                self.drop_silent_agents(tick, agent_timeout);
            }
            if !observer_acked && waited > observer_timeout {
                bail!(
                    "the orchestrator did not acknowledge tick {tick} within {observer_timeout:?}"
                );
            }
            self.wait_for_wake();
        }
    }

    /// Reads every agent's commands: hellos, answers to `tick`, late answers.
    fn collect_commands(&mut self, tick: u64, published: Instant) {
        for (i, p) in self.ports.robots.iter().enumerate() {
            while let Ok(Some(s)) = p.cmd.receive() {
                let c = *s.payload();
                let slot = &mut self.slots[i];
                if c.kind == CMD_HELLO {
                    // A (re)started agent: it missed this tick's data, so wait for it
                    // from the next tick on.
                    slot.live_next = true;
                    info!(robot = i, pid = c.pid, "agent said hello");
                } else if c.kind == CMD_CONTROL && c.tick == tick {
                    slot.cmd = Some((c.v_mps, c.omega_rps));
                    if let Some(a) = self.answered_after.get_mut(i) {
                        *a = Some(published.elapsed());
                    }
                    if !slot.live {
                        slot.live = true;
                        info!(robot = i, "agent is answering again");
                    }
                } else if c.kind == CMD_CONTROL && c.tick < tick && !slot.live {
                    // A late answer: the agent is alive, but this tick it stands still.
                    slot.live_next = true;
                }
            }
        }
    }

    /// Reads the supervisor's messages; true when it asked for shutdown.
    fn read_supervisor(&mut self, tick: u64, observer_acked: &mut bool) -> bool {
        let mut shutdown = false;
        while let Ok(Some(s)) = self.ports.supervisor.receive() {
            let m = *s.payload();
            match m.kind {
                SUP_ACK if m.tick >= tick => *observer_acked = true,
                SUP_SHUTDOWN => shutdown = true,
                SUP_AGENT_DOWN => {
                    if let Some(slot) = self.slots.get_mut(m.robot as usize) {
                        slot.live = false;
                        slot.live_next = false;
                        slot.hold = false;
                        info!(robot = m.robot, "supervisor: agent is down");
                    }
                }
                SUP_AGENT_ANSWERED if m.tick == tick => {
                    if let Some(slot) = self.slots.get_mut(m.robot as usize) {
                        if slot.cmd.is_none() && slot.live {
                            slot.live = false;
                            slot.live_next = true;
                            info!(
                                robot = m.robot,
                                tick, "agent answered this tick before the restart; not waited for"
                            );
                        }
                    }
                }
                SUP_AGENT_RESTARTING => {
                    if let Some(slot) = self.slots.get_mut(m.robot as usize) {
                        // A command it already sent for this tick still counts.
                        slot.live = false;
                        slot.live_next = false;
                        slot.hold = true;
                        info!(robot = m.robot, "supervisor: agent is restarting");
                    }
                }
                _ => {}
            }
        }
        shutdown
    }

    /// The world checkpoint of the tick in flight: its state (its sensors already computed,
    /// so its scans' seen cells are in) and its commands. A failed write is logged; the previous checkpoint stays.
    fn write_checkpoint(&mut self) {
        let Some(path) = &self.checkpoint else {
            return;
        };
        let ck = WorldCheckpoint {
            sim: self.sim.snapshot(),
            cmds: self.slots.iter().map(|s| s.cmd).collect(),
            slots: self.slots.iter().map(Slot::state).collect(),
        };
        if let Err(e) = checkpoint::write(path, &ck) {
            if !std::mem::replace(&mut self.checkpoint_warned, true) {
                warn!("{e} (further failures are not logged)");
            }
        }
    }

    fn drop_silent_agents(&mut self, tick: u64, agent_timeout: Duration) {
        for (i, s) in self.slots.iter_mut().enumerate() {
            if s.live && s.cmd.is_none() {
                warn!(
                    robot = i,
                    tick,
                    timeout_ms = agent_timeout.as_millis() as u64,
                    "agent silent; its robot stops and the clock no longer waits for it"
                );
                s.live = false;
            }
        }
    }

    /// Step 3: physics with this tick's commands, then the real-time pacing if asked for.
    fn step(&mut self) {
        let cmds: Vec<Option<(f64, f64)>> = self.slots.iter().map(|s| s.cmd).collect();
        self.sim.step_control(&cmds);
        if let Some(factor) = self.real_time_factor {
            if factor > 0.0 {
                let target = Duration::from_secs_f64(self.sim.sim_time_s() / factor);
                let elapsed = self.wall_start.elapsed();
                if target > elapsed {
                    std::thread::sleep(target - elapsed);
                }
            }
        }
    }
}
