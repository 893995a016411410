//! The agent's iceoryx2 loop (DESIGN §2–3): ports and files only; every decision is in
//! [`crate::agent::Agent`].
//!
//! Each wake-up: drain the sensors and the neighbours' share envelopes (handed to the agent
//! as they arrive); once odom, scan and radio of a new tick are all in, step the agent,
//! write its checkpoint (share ticks), publish its envelope, status and command and wake the
//! world; then, while the world steps on, write the decision log and picture and finish the
//! tick
//! ([`Agent::finish_tick`]: frame solves and map fusion, whose results first count at the
//! next tick either way). On a termination request: final checkpoint, hull picture and fused
//! map, then exit.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use ipc_types::config::{
    LidarConfig, Localization, Mapping, OdomNoiseConfig, RadioConfig, RobotConfig, Strategy,
};
use ipc_types::msg::{CmdMsg, OdomMsg, RadioMsg, ScanHeader, StatusMsg, CMD_HELLO};
use ipc_types::names;
use ipc_types::transport::{self, BusSpec, BytesPub, BytesSub, Pub, ScanSub, Sub};
use ipc_types::Pose2;
use tracing::{info, warn};

use crate::agent::{Agent, AgentConfig, HullPicture, TickInput, TickOutput};
use crate::checkpoint;
use crate::profile::{self, Stage};

/// Everything the agent needs, resolved by `main`.
#[derive(Debug, Clone)]
pub struct AgentArgs {
    pub robot_id: usize,
    pub robots: usize,
    pub bus: BusSpec,
    pub strategy: Strategy,
    pub localization: Localization,
    pub mapping: Mapping,
    /// Known start poses in `world` (only in `known-start` mode).
    pub known_starts: Option<Vec<Pose2>>,
    /// Incarnation number (1 for the first start); the share epoch.
    pub incarnation: u32,
    /// Folder for checkpoints.
    pub checkpoint_dir: Option<PathBuf>,
    /// Folder for debug pictures (`--strategy seal`: `hull-<id>-<t>s.png` at a few moments
    /// and `hull-<id>.png` at the end).
    pub debug_dir: Option<PathBuf>,
    /// The decision log (JSON lines, appended to: a restarted agent continues it).
    pub decision_log: Option<PathBuf>,
    pub robot: RobotConfig,
    pub lidar: LidarConfig,
    /// Radio calibration (path-loss model for RSSI ranging).
    pub radio: RadioConfig,
    /// Odometry noise calibration (the particle filter's motion model).
    pub odom_noise: OdomNoiseConfig,
    /// Simulated seconds per control tick (the world's clock).
    pub control_period_s: f64,
    /// Share every this many ticks.
    pub share_period_ticks: u64,
    /// Exit when no tick arrives for this long (the world is gone).
    pub idle_exit: Duration,
    pub extent_m: f64,
}

impl AgentArgs {
    /// The agent core's configuration.
    fn agent_config(&self) -> AgentConfig {
        AgentConfig {
            strategy: self.strategy,
            localization: self.localization,
            mapping: self.mapping,
            known_starts: self.known_starts.clone(),
            incarnation: self.incarnation,
            robot: self.robot,
            radio: self.radio,
            odom_noise: self.odom_noise,
            share_period_ticks: self.share_period_ticks.max(1),
            control_period_s: self.control_period_s,
            extent_m: self.extent_m,
            checkpoints: self.checkpoint_dir.is_some(),
            tuning: tuning_from_env(),
            ..AgentConfig::new(self.robot_id, self.robots)
        }
    }
}

/// Brain parameter overrides for experiments: `SEAL_TUNE="seal.gain_weight=0.5,…"` (names
/// in [`crate::agent::apply_tuning`]). Unset for the defaults; a malformed value is logged
/// and ignored.
fn tuning_from_env() -> Vec<(String, f64)> {
    let Ok(text) = std::env::var("SEAL_TUNE") else {
        return Vec::new();
    };
    match crate::agent::parse_tuning(&text) {
        Ok(t) => {
            info!(?t, "SEAL_TUNE overrides");
            t
        }
        Err(e) => {
            warn!("SEAL_TUNE ignored: {e}");
            Vec::new()
        }
    }
}

/// The agent's iceoryx2 ports.
struct Ports {
    odom: Sub<OdomMsg>,
    scan: ScanSub,
    radio: Sub<RadioMsg>,
    wake: iceoryx2::port::listener::Listener<transport::Ipc>,
    cmd: Pub<CmdMsg>,
    status: Pub<StatusMsg>,
    share: BytesPub,
    viz: BytesPub,
    world_wake: iceoryx2::port::notifier::Notifier<transport::Ipc>,
    /// (sender, its share service).
    shares: Vec<(u32, BytesSub)>,
    _node: transport::IpcNode,
}

impl Ports {
    fn open(bus: &BusSpec, me: usize, robots: usize) -> Result<Ports> {
        let node = bus.node(&format!("robot-agent-{me}"))?;
        let p2p = transport::point_to_point;
        let mut shares = Vec::new();
        for j in (0..robots).filter(|&j| j != me) {
            shares.push((
                j as u32,
                transport::bytes_subscriber(bus, &node, &names::share(j))?,
            ));
        }
        Ok(Ports {
            odom: transport::subscriber(bus, &node, &names::odom(me), p2p())?,
            scan: transport::scan_subscriber(bus, &node, &names::scan(me))?,
            radio: transport::subscriber(bus, &node, &names::radio(me), p2p())?,
            wake: transport::listener(bus, &node, &names::wake(me))?,
            cmd: transport::publisher(bus, &node, &names::cmd(me), p2p())?,
            status: transport::publisher(bus, &node, &names::status(me), p2p())?,
            share: transport::bytes_publisher(bus, &node, &names::share(me))?,
            viz: transport::viz_publisher(bus, &node, &names::viz(me))?,
            world_wake: transport::notifier(bus, &node, names::WORLD_WAKE)?,
            shares,
            _node: node,
        })
    }

    /// Wakes the world (a lost wake-up only delays it until its own timeout).
    fn wake_world(&self, warned: &mut bool) {
        if let Err(e) = self.world_wake.notify() {
            if !std::mem::replace(warned, true) {
                warn!("cannot wake the world-server: {e:?}");
            }
        }
    }
}

/// The latest sensor messages, assembled into a tick.
struct Sensors {
    odom: Option<OdomMsg>,
    radio: Option<RadioMsg>,
    scan_header: ScanHeader,
    ranges: Vec<f32>,
}

impl Sensors {
    fn drain(&mut self, ports: &Ports) {
        while let Ok(Some(s)) = ports.odom.receive() {
            self.odom = Some(*s.payload());
        }
        while let Ok(Some(s)) = ports.radio.receive() {
            self.radio = Some(*s.payload());
        }
        while let Ok(Some(s)) = ports.scan.receive() {
            self.scan_header = *s.user_header();
            self.ranges.clear();
            self.ranges.extend_from_slice(s.payload());
        }
    }

    /// The tick, once all three of its sensor messages are in: a wake-up that races the
    /// world's publishing would otherwise see this tick's odometry with the previous tick's
    /// scan or radio, and the run would depend on timing.
    fn complete(&self) -> Option<TickInput<'_>> {
        let o = self.odom?;
        let tick = o.tick;
        let complete = self.scan_header.tick == tick && self.radio.is_some_and(|r| r.tick == tick);
        complete.then_some(TickInput {
            tick,
            odom: Pose2::new(o.x_m, o.y_m, o.yaw_rad),
            scan_header: self.scan_header,
            ranges: &self.ranges,
            radio: self.radio,
        })
    }
}

/// Large transient buffers (costmaps, distance fields, frontier and hull grids of a replan)
/// go straight to `mmap` and back to the system when freed (issue 15: RSS). glibc's default
/// raises its mmap threshold to the size of every freed mapping (up to 32 MiB), after which
/// such buffers come from the heap and stay resident after the replan; a fixed threshold
/// turns that off, and a 1 MiB trim threshold returns a heap top left free. One arena: the
/// replan's helper threads (`exploration::pending`, the seal auction's searches) would
/// each get an arena of their own, resident after their first allocation, for work that
/// allocates a few large buffers (which go to `mmap` anyway).
fn fix_malloc_thresholds() {
    // SAFETY: mallopt only sets allocator parameters; called before the agent's threads
    // and allocations of note exist.
    let ok = unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 * 1024) == 1
            && libc::mallopt(libc::M_TRIM_THRESHOLD, 1024 * 1024) == 1
            && libc::mallopt(libc::M_ARENA_MAX, 1) == 1
    };
    if !ok {
        warn!(
            "mallopt refused the malloc thresholds or the arena limit; transient buffers \
             may stay resident"
        );
    }
}

/// Runs one agent until the world is gone or termination is requested.
pub fn run(args: AgentArgs) -> Result<()> {
    fix_malloc_thresholds();
    let me = args.robot_id;
    let ports = Ports::open(&args.bus, me, args.robots)?;
    let mut agent = Agent::new(args.agent_config());
    let ckpt_path = args
        .checkpoint_dir
        .as_ref()
        .map(|d| checkpoint::path_for(d, me));
    if let Some(path) = &ckpt_path {
        resume(&mut agent, path);
    }
    let pid = std::process::id();
    let hello = CmdMsg {
        robot_id: me as u32,
        kind: CMD_HELLO,
        pid,
        ..CmdMsg::default()
    };
    ports.cmd.send_copy(hello).context("hello")?;
    let mut wake_warned = false;
    ports.wake_world(&mut wake_warned);
    let mut last_hello = Instant::now();
    info!(robot = me, pid, epoch = args.incarnation, "agent ready");

    let mut sensors = Sensors {
        odom: None,
        radio: None,
        scan_header: ScanHeader::default(),
        ranges: Vec::with_capacity(args.lidar.beams),
    };
    let mut decisions = DecisionLog::open(args.decision_log.as_deref(), me);
    let ckpt_delay = checkpoint_delay_from_env();
    let mut last_activity = Instant::now();
    let mut wakeups = 0u64;
    loop {
        if transport::termination_requested() {
            write_profile(&args, &agent, wakeups);
            finish(&mut agent, &args, ckpt_path.as_deref());
            return Ok(());
        }
        if let Err(e) = ports.wake.timed_wait(|_| {}, Duration::from_millis(50)) {
            warn!("wake-up wait failed: {e:?}");
        }
        wakeups += 1;
        let _ipc = profile::scope(Stage::Ipc);
        sensors.drain(&ports);
        for (sender, sub) in &ports.shares {
            while let Ok(Some(s)) = sub.receive() {
                agent.receive(*sender, s.payload());
            }
        }
        if sensors.odom.is_none() && last_hello.elapsed() > Duration::from_millis(200) {
            // The world may not have been listening yet: say hello until the first tick.
            last_hello = Instant::now();
            if let Err(e) = ports.cmd.send_copy(hello) {
                warn!("hello failed: {e:?}");
            }
            ports.wake_world(&mut wake_warned);
        }
        let Some(input) = sensors.complete().filter(|i| agent.is_new_tick(i.tick)) else {
            if world_gone(last_activity, args.idle_exit) {
                write_profile(&args, &agent, wakeups);
                return Ok(());
            }
            continue;
        };
        last_activity = Instant::now();
        let Some(out) = agent.step(&input) else {
            continue;
        };
        let tick = out.cmd.tick;
        // The checkpoint goes to disk before the tick is answered (and before its envelope
        // goes out, so nothing shared is lost): a fault injected once the world has every
        // answer of tick k (chaos) then always finds the victim's checkpoint of k, and a
        // chaos run replays. About 1 ms per share period on the critical path.
        write_checkpoint(&out, ckpt_path.as_deref(), ckpt_delay);
        publish(&ports, &mut agent, &out, pid)?;
        ports.wake_world(&mut wake_warned);
        // The world steps on while this agent writes its files and finishes the tick
        // (issue 15.3); nothing below changes what it sent.
        {
            let _s = profile::scope(Stage::Report);
            decisions.write(&out.events, args.control_period_s);
        }
        write_picture_of(&out, &args);
        agent.finish_tick(tick);
    }
}

/// The decision log file: one JSON object a line, `{"robot", "sim_time_s", "event", …}`.
struct DecisionLog {
    robot: usize,
    out: Option<std::io::BufWriter<std::fs::File>>,
}

impl DecisionLog {
    fn open(path: Option<&Path>, robot: usize) -> DecisionLog {
        let out = path.and_then(|p| {
            match std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(p)
            {
                Ok(f) => Some(std::io::BufWriter::new(f)),
                Err(e) => {
                    warn!("cannot open the decision log {}: {e}", p.display());
                    None
                }
            }
        });
        DecisionLog { robot, out }
    }

    /// Appends and flushes (a killed agent loses no entry of a finished tick).
    fn write(&mut self, events: &[crate::brain::BrainEvent], period_s: f64) {
        use std::io::Write;
        let Some(out) = self.out.as_mut().filter(|_| !events.is_empty()) else {
            return;
        };
        let mut result = Ok(());
        for e in events {
            let mut v = serde_json::to_value(e).unwrap_or_default();
            if let Some(obj) = v.as_object_mut() {
                let tick = obj.get("tick").and_then(|t| t.as_u64()).unwrap_or(0);
                obj.insert("robot".into(), self.robot.into());
                obj.insert("sim_time_s".into(), (tick as f64 * period_s).into());
            }
            result = result.and_then(|_| writeln!(out, "{v}"));
        }
        if let Err(e) = result.and_then(|_| out.flush()) {
            warn!("decision log write failed ({e}); no more entries");
            self.out = None;
        }
    }
}

/// `SEAL_CHECKPOINT_DELAY_MS=N`: every checkpoint write first sleeps N ms (a slow disk, for
/// tests: a chaos fault must still find the victim's checkpoint of its tick). Unset, 0 or
/// malformed: no delay (a malformed value is logged once); at most 10 s.
fn checkpoint_delay_from_env() -> Duration {
    let Ok(text) = std::env::var("SEAL_CHECKPOINT_DELAY_MS") else {
        return Duration::ZERO;
    };
    match text.trim().parse::<u64>() {
        Ok(ms) => {
            info!(
                ms,
                "SEAL_CHECKPOINT_DELAY_MS: every checkpoint write is delayed"
            );
            Duration::from_millis(ms.min(10_000))
        }
        Err(e) => {
            warn!("SEAL_CHECKPOINT_DELAY_MS ignored ({text:?}: {e})");
            Duration::ZERO
        }
    }
}

/// Writes one tick's checkpoint, if it has one, after `delay` ([`checkpoint_delay_from_env`]).
fn write_checkpoint(out: &TickOutput, ckpt_path: Option<&Path>, delay: Duration) {
    if let (Some(ck), Some(path)) = (&out.checkpoint, ckpt_path) {
        if !delay.is_zero() {
            std::thread::sleep(delay);
        }
        let _s = profile::scope(Stage::Checkpoint);
        if let Err(e) = checkpoint::write(path, ck) {
            warn!("{e}");
        }
    }
}

/// Writes one tick's hull picture, if it has one (debug folder only).
fn write_picture_of(out: &TickOutput, args: &AgentArgs) {
    if let (Some(dir), Some((stem, pic))) = (&args.debug_dir, &out.picture) {
        write_picture(&dir.join(format!("{stem}.png")), pic);
    }
}

/// Sends one tick's share envelope, viz frame, status and, last, its command (the world
/// steps on once every command of the tick is in).
fn publish(ports: &Ports, agent: &mut Agent, out: &TickOutput, pid: u32) -> Result<()> {
    if let Some(bytes) = &out.envelope {
        if let Err(e) = send_bytes(&ports.share, bytes) {
            warn!("share publish of {} bytes failed: {e}", bytes.len());
            agent.unpublished(bytes.len());
        }
    }
    if let Some(bytes) = &out.viz {
        if let Err(e) = send_bytes(&ports.viz, bytes) {
            warn!("viz publish failed: {e}");
        }
    }
    let status = StatusMsg { pid, ..out.status };
    if let Err(e) = ports.status.send_copy(status) {
        warn!("status publish failed: {e:?}");
    }
    ports
        .cmd
        .send_copy(CmdMsg { pid, ..out.cmd })
        .context("cmd publish")?;
    Ok(())
}

fn send_bytes(publisher: &BytesPub, bytes: &[u8]) -> Result<(), String> {
    let sample = publisher
        .loan_slice_uninit(bytes.len())
        .map_err(|e| format!("loan: {e:?}"))?;
    sample
        .write_from_slice(bytes)
        .send()
        .map(|_| ())
        .map_err(|e| format!("send: {e:?}"))
}

/// Restores the checkpoint of a previous incarnation, if there is one.
fn resume(agent: &mut Agent, path: &Path) {
    match checkpoint::read(path) {
        Ok(Some(ck)) => match agent.restore(&ck) {
            Ok(()) => info!(
                tiles = ck.own_tiles.len(),
                seq = ck.seq,
                tick = ck.tick,
                "resumed from checkpoint"
            ),
            Err(e) => warn!("{e}; starting fresh"),
        },
        Ok(None) => {}
        Err(e) => warn!("{e}; starting fresh"),
    }
}

/// On a termination request: the final checkpoint, hull picture and fused map.
fn finish(agent: &mut Agent, args: &AgentArgs, ckpt_path: Option<&Path>) {
    info!("termination requested; writing checkpoint and final fused map");
    agent.log_summary();
    let (buffers, bytes) = crate::scratch::kept_total();
    info!(
        buffers,
        kb = bytes / 1024,
        pools = ?crate::scratch::kept_by_pool(),
        "scratch buffers kept for the next replan"
    );
    let tick = agent.last_tick().unwrap_or(0);
    if let Some(path) = ckpt_path {
        if let Err(e) = checkpoint::write(path, &agent.checkpoint(tick)) {
            warn!("{e}");
        }
    }
    if let (Some(dir), Some(pic)) = (&args.debug_dir, agent.hull_picture()) {
        write_picture(&dir.join(format!("hull-{}.png", args.robot_id)), &pic);
    }
    if let Some(dir) = &args.checkpoint_dir {
        write_fused_map(&fused_map_path(dir, args.robot_id), agent, tick);
    }
}

/// Where an agent leaves its final fused map for evaluation (`map_ssim`, DESIGN §7).
pub fn fused_map_path(dir: &Path, robot: usize) -> PathBuf {
    dir.join(format!("agent-{robot}.fused"))
}

fn write_fused_map(path: &Path, agent: &mut Agent, tick: u64) {
    let me = agent.config().robot_id as u32;
    let tiles = agent.fused_tiles();
    let result = ipc_types::tilefile::encode(me, tick, &tiles)
        .map_err(|e| e.to_string())
        .and_then(|bytes| {
            let tmp = path.with_extension("fused.tmp");
            std::fs::write(&tmp, bytes)
                .and_then(|_| std::fs::rename(&tmp, path))
                .map_err(|e| e.to_string())
        });
    if let Err(e) = result {
        warn!("cannot write the final fused map {}: {e}", path.display());
    }
}

/// Writes an RGB picture as a PNG (failures are logged).
fn write_picture(path: &Path, pic: &HullPicture) {
    let result = ipc_types::raster::RgbImage::from_raw(pic.width, pic.height, pic.rgb.clone())
        .and_then(|img| img.save_png(path));
    if let Err(e) = result {
        warn!("cannot write {}: {e}", path.display());
    }
}

/// No tick for `idle_exit`: the world-server is gone and this agent should exit.
fn world_gone(last_activity: Instant, idle_exit: Duration) -> bool {
    let gone = last_activity.elapsed() > idle_exit;
    if gone {
        warn!("no tick for {idle_exit:?}; the world is gone, exiting");
    }
    gone
}

/// Where an agent leaves its CPU profile (issue 15): `profile-<id>.json` beside its
/// checkpoint.
pub fn profile_path(dir: &Path, robot: usize) -> PathBuf {
    dir.join(format!("profile-{robot}.json"))
}

/// Writes the stage profile ([`crate::profile`]) of this incarnation, with the simulated
/// time it covers, the loop's wake-ups and the process' CPU time (getrusage), and logs it.
fn write_profile(args: &AgentArgs, agent: &Agent, wakeups: u64) {
    let p = profile::snapshot();
    let ticks = agent.ticks_stepped();
    let sim_s = ticks as f64 * args.control_period_s;
    let mut j = p.to_json(sim_s);
    j["robot"] = args.robot_id.into();
    j["robots"] = args.robots.into();
    j["incarnation"] = args.incarnation.into();
    j["ticks"] = ticks.into();
    j["wakeups"] = wakeups.into();
    j["process_cpu_s"] = process_cpu_s().into();
    info!(profile = %j, "stage profile");
    let Some(dir) = &args.checkpoint_dir else {
        return;
    };
    let path = profile_path(dir, args.robot_id);
    let text = serde_json::to_string_pretty(&j).unwrap_or_default();
    if let Err(e) = std::fs::write(&path, text) {
        warn!("cannot write {}: {e}", path.display());
    }
}

/// User + system CPU seconds of this process so far.
fn process_cpu_s() -> f64 {
    // SAFETY: getrusage only writes the zeroed struct it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return f64::NAN;
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 / 1e6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}
