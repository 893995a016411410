//! The iceoryx2 server loop: lockstep clock, sensors out, commands in, truth to the
//! orchestrator (DESIGN §2–3).
//!
//! One control tick `k`:
//! 1. publish `odom`, `scan`, `radio` of tick `k` for every robot and wake its agent;
//!    publish `truth` of tick `k` and wake the observer (the orchestrator);
//! 2. wait until every live agent has answered tick `k` with a command and the observer has
//!    acknowledged tick `k` — an agent silent past `agent_timeout_ms` is marked absent, its
//!    robot stops and the world no longer waits for it until it speaks again;
//! 3. step the physics one control period with those commands.
//!
//! The same seed therefore gives the same run however fast the machine is.

use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use ipc_types::config::SimConfig;
use ipc_types::msg::{
    CmdMsg, OdomMsg, RadioMsg, SupervisorMsg, TruthMsg, CMD_CONTROL, CMD_HELLO, SUP_ACK,
    SUP_AGENT_DOWN, SUP_SHUTDOWN,
};
use ipc_types::names;
use ipc_types::transport::{self, BestEffort, BusSpec, Pub, ScanPub, Sub};
use ipc_types::Pose2;
use tracing::{info, warn};

use crate::sim::Sim;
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
    /// Command received for the tick in flight.
    cmd: Option<(f64, f64)>,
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
    wall_start: Instant,
    /// Notifying the agents and the observer; a lost wake-up only delays them.
    notify: BestEffort,
    /// Waiting on `world/wake`; a failed wait only makes the loop poll.
    wait: BestEffort,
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
        wall_start: Instant::now(),
        notify: BestEffort::new("notify the agents or the observer"),
        wait: BestEffort::new("wait on world/wake"),
    };
    let result = server.run();
    server.notify.report();
    server.wait.report();
    result
}

impl Server {
    fn run(&mut self) -> Result<()> {
        if !self.await_hellos()? {
            return Ok(());
        }
        info!("all agents ready; starting the clock");
        self.wall_start = Instant::now();
        loop {
            let tick = self.begin_tick();
            self.publish_tick()?;
            match self.await_answers(tick)? {
                Answered::Stop => return Ok(()),
                Answered::Step => {}
            }
            if self.max_ticks.is_some_and(|m| tick + 1 >= m) {
                info!(tick, "max ticks reached");
                return Ok(());
            }
            self.step();
        }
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

    /// Step 1: sensors and truth of this tick, then the wake-ups.
    fn publish_tick(&mut self) -> Result<()> {
        for (i, p) in self.ports.robots.iter().enumerate() {
            let header = self.sim.scan(i, &mut self.scan_buf);
            let mut sample = p
                .scan
                .loan_slice_uninit(self.scan_buf.len())
                .context("scan loan")?;
            *sample.user_header_mut() = header;
            let sample = sample.write_from_slice(&self.scan_buf);
            sample.send().context("scan publish")?;
            p.radio
                .send_copy(self.sim.radio(i))
                .context("radio publish")?;
            // Odometry last: an agent takes the tick from it (and waits for the other two).
            p.odom.send_copy(self.sim.odom(i)).context("odom publish")?;
        }
        self.ports
            .truth
            .send_copy(self.sim.truth())
            .context("truth publish")?;
        for p in &self.ports.robots {
            self.notify.check(p.wake.notify());
        }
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
        loop {
            self.collect_commands(tick);
            let shutdown = self.read_supervisor(tick, &mut observer_acked);
            let agents_answered = self.slots.iter().all(|s| !s.live || s.cmd.is_some());
            if shutdown {
                info!(tick, "supervisor asked for shutdown");
                return Ok(Answered::Stop);
            }
            if agents_answered && observer_acked {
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
    fn collect_commands(&mut self, tick: u64) {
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
                        info!(robot = m.robot, "supervisor: agent is down");
                    }
                }
                _ => {}
            }
        }
        shutdown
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
