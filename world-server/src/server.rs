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
use ipc_types::transport::{self, BusSpec, Pub, ScanPub, Sub};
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

/// Per-robot lockstep bookkeeping.
#[derive(Debug, Clone, Copy)]
struct Slot {
    /// The world waits for this robot's agent.
    live: bool,
    /// Said hello while a tick was in flight: live from the next tick on.
    live_next: bool,
    /// Command received for the tick in flight.
    cmd: Option<(f64, f64)>,
}

pub fn run(args: ServerArgs) -> Result<()> {
    let n = args.starts.len();
    let mut sim = Sim::new(args.world, args.starts, args.cfg, args.seed)
        .context("cannot set up the simulation")?;
    let bus = &args.bus;
    let node = bus.node("world-server")?;

    let mut ports = Vec::with_capacity(n);
    for i in 0..n {
        ports.push(RobotPorts {
            odom: transport::publisher(bus, &node, &names::odom(i), transport::point_to_point())?,
            scan: transport::scan_publisher(bus, &node, &names::scan(i), args.cfg.lidar.beams)?,
            radio: transport::publisher(bus, &node, &names::radio(i), transport::point_to_point())?,
            cmd: transport::subscriber(bus, &node, &names::cmd(i), transport::point_to_point())?,
            wake: transport::notifier(bus, &node, &names::wake(i))?,
        });
    }
    let truth_pub: Pub<TruthMsg> =
        transport::publisher(bus, &node, names::TRUTH, transport::point_to_point())?;
    let supervisor: Sub<SupervisorMsg> =
        transport::subscriber(bus, &node, names::SUPERVISOR, transport::point_to_point())?;
    let observer_wake = transport::notifier(bus, &node, names::OBSERVER_WAKE)?;
    let world_wake = transport::listener(bus, &node, names::WORLD_WAKE)?;

    let mut slots = vec![
        Slot {
            live: false,
            live_next: false,
            cmd: None,
        };
        n
    ];

    // Start-up handshake: every agent says hello once all its ports exist, so nothing it
    // must see is published before it is connected.
    let startup_deadline =
        Instant::now() + Duration::from_millis(args.cfg.clock.startup_timeout_ms);
    info!(robots = n, "waiting for agents to say hello");
    loop {
        if transport::termination_requested() {
            info!("termination requested during start-up");
            return Ok(());
        }
        let _ = world_wake.timed_wait(|_| {}, Duration::from_millis(20));
        for (i, p) in ports.iter().enumerate() {
            while let Ok(Some(s)) = p.cmd.receive() {
                if s.payload().kind == CMD_HELLO {
                    slots[i].live = true;
                }
            }
        }
        if slots.iter().all(|s| s.live) {
            break;
        }
        if Instant::now() > startup_deadline {
            let missing: Vec<usize> = (0..n).filter(|&i| !slots[i].live).collect();
            bail!(
                "agents {missing:?} did not say hello within {} ms",
                args.cfg.clock.startup_timeout_ms
            );
        }
    }
    info!("all agents ready; starting the clock");

    let mut scan_buf = vec![0f32; args.cfg.lidar.beams];
    let agent_timeout = Duration::from_millis(args.cfg.clock.agent_timeout_ms);
    let observer_timeout = Duration::from_secs(60);
    let wall_start = Instant::now();
    let mut shutdown = false;

    loop {
        let tick = sim.tick();
        for (i, s) in slots.iter_mut().enumerate() {
            s.cmd = None;
            if s.live_next {
                s.live = true;
                s.live_next = false;
            }
            sim.set_agent_live(i, s.live);
        }
        // 1. Sensors and truth of this tick.
        for (i, p) in ports.iter().enumerate() {
            let header = sim.scan(i, &mut scan_buf);
            let mut sample = p
                .scan
                .loan_slice_uninit(scan_buf.len())
                .context("scan loan")?;
            *sample.user_header_mut() = header;
            let sample = sample.write_from_slice(&scan_buf);
            sample.send().context("scan publish")?;
            p.radio.send_copy(sim.radio(i)).context("radio publish")?;
            // Odometry last: an agent takes the tick from it (and waits for the other two).
            p.odom.send_copy(sim.odom(i)).context("odom publish")?;
        }
        truth_pub.send_copy(sim.truth()).context("truth publish")?;
        for p in &ports {
            let _ = p.wake.notify();
        }
        let _ = observer_wake.notify();

        // 2. Wait for the answers.
        let published = Instant::now();
        let mut observer_acked = !args.observer;
        loop {
            for (i, p) in ports.iter().enumerate() {
                while let Ok(Some(s)) = p.cmd.receive() {
                    let c = *s.payload();
                    if c.kind == CMD_HELLO {
                        // A (re)started agent: it missed this tick's data, so wait for it
                        // from the next tick on.
                        slots[i].live_next = true;
                        info!(robot = i, pid = c.pid, "agent said hello");
                    } else if c.kind == CMD_CONTROL && c.tick == tick {
                        slots[i].cmd = Some((c.v_mps, c.omega_rps));
                        if !slots[i].live {
                            slots[i].live = true;
                            info!(robot = i, "agent is answering again");
                        }
                    } else if c.kind == CMD_CONTROL && c.tick < tick && !slots[i].live {
                        // A late answer: the agent is alive, but this tick it stands still.
                        slots[i].live_next = true;
                    }
                }
            }
            while let Ok(Some(s)) = supervisor.receive() {
                let m = *s.payload();
                match m.kind {
                    SUP_ACK if m.tick >= tick => observer_acked = true,
                    SUP_SHUTDOWN => shutdown = true,
                    SUP_AGENT_DOWN => {
                        if let Some(slot) = slots.get_mut(m.robot as usize) {
                            slot.live = false;
                            slot.live_next = false;
                            info!(robot = m.robot, "supervisor: agent is down");
                        }
                    }
                    _ => {}
                }
            }
            let agents_answered = slots.iter().all(|s| !s.live || s.cmd.is_some());
            if (agents_answered && observer_acked) || shutdown {
                break;
            }
            if transport::termination_requested() {
                info!(tick, "termination requested");
                return Ok(());
            }
            let waited = published.elapsed();
            if !agents_answered && waited > agent_timeout {
                for (i, s) in slots.iter_mut().enumerate() {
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
            if !observer_acked && waited > observer_timeout {
                bail!(
                    "the orchestrator did not acknowledge tick {tick} within {observer_timeout:?}"
                );
            }
            let _ = world_wake.timed_wait(|_| {}, Duration::from_millis(20));
        }
        if shutdown {
            info!(tick, "supervisor asked for shutdown");
            return Ok(());
        }
        if args.max_ticks.is_some_and(|m| tick + 1 >= m) {
            info!(tick, "max ticks reached");
            return Ok(());
        }

        // 3. Physics.
        let cmds: Vec<Option<(f64, f64)>> = slots.iter().map(|s| s.cmd).collect();
        sim.step_control(&cmds);

        if let Some(factor) = args.real_time_factor {
            if factor > 0.0 {
                let target = Duration::from_secs_f64(sim.sim_time_s() / factor);
                let elapsed = wall_start.elapsed();
                if target > elapsed {
                    std::thread::sleep(target - elapsed);
                }
            }
        }
    }
}
