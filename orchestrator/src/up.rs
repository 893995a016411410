//! `orchestrator up`: spawn, supervise, meter and evaluate one run (DESIGN §1, §7–9).
//!
//! The orchestrator is the lockstep observer: the world waits for its acknowledgement of
//! every tick, after it has consumed the truth of that tick and every status and share
//! envelope stamped before it. Progress, trajectories and map mirrors are therefore the
//! same for the same seed on any machine.

use std::collections::VecDeque;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use ipc_types::config::{Localization, Mapping, SimConfig, Strategy, MAX_ROBOTS};
use ipc_types::envelope;
use ipc_types::msg::{
    AgentRow, AgentState, ControlRequest, ControlResponse, StatusMsg, SupervisorMsg, TruthMsg,
    CTL_DOWN, CTL_KILL, CTL_RESTART, CTL_STATUS, SUP_ACK, SUP_AGENT_DOWN, SUP_SHUTDOWN,
};
use ipc_types::names;
use ipc_types::tiles::composite_version;
use ipc_types::transport::{self, BusSpec, BytesSub, ControlServer, Pub, Sub};
use ipc_types::Pose2;
use tracing::{info, warn};
use world_server::starts;
use world_server::world::World;

use crate::eval;
use crate::procs::{self, Exit};
use crate::record::{AgentRecord, ProcStats, ProgressSample, RunInfo, RunRecord, Stamped};
use crate::report;
use crate::runs::{self, ActiveRun};

/// When a dead agent is started again.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RestartPolicy {
    Always,
    OnFailure,
    Never,
}

/// Everything `up` is asked to do.
#[derive(Debug, Clone)]
pub struct UpArgs {
    pub robots: usize,
    pub world: String,
    pub map: Option<PathBuf>,
    pub starts: Option<String>,
    pub seed: u64,
    pub strategy: Strategy,
    pub localization: Localization,
    pub mapping: Mapping,
    pub max_sim_time_s: f64,
    pub restart: RestartPolicy,
    pub out: Option<PathBuf>,
    pub real_time: Option<f64>,
    pub config: Option<PathBuf>,
    /// No progress bar (also off when stderr is not a terminal, then a line every 10 s).
    pub quiet: bool,
    /// Wall-clock bound for the agents' and world's start-up.
    pub startup_timeout: Duration,
}

/// Outcome of `up`, for the exit code.
pub struct UpOutcome {
    pub finished: bool,
    pub run_dir: PathBuf,
    pub message: String,
}

const MAX_RESTARTS: u32 = 20;
const STOP_GRACE: Duration = Duration::from_secs(5);
/// Progress sample every this many ticks (1 s of simulated time at 5 Hz).
const PROGRESS_EVERY_TICKS: u64 = 5;

struct AgentSlot {
    id: usize,
    pid: Option<u32>,
    incarnation: u32,
    restarts: u32,
    restart_at: Option<Instant>,
    /// Restart regardless of policy when it exits (from `orchestrator restart`).
    force_restart: bool,
    /// Totals of finished incarnations.
    done_cpu_s: f64,
    peak_rss_mb: f64,
    pids: Vec<u32>,
    live_sample: procs::ProcSample,
    /// Byte counters of finished incarnations, and the last status of the current one.
    base_sent: u64,
    base_received: u64,
    base_rejected: u64,
    max_envelope: u64,
    cur_epoch: u32,
    last_status: Option<StatusMsg>,
    pending_status: VecDeque<StatusMsg>,
    pending_shares: Vec<(u64, Vec<u8>)>,
    // Rates for `status`.
    rate_mark: Option<(Instant, u64, u64, f64)>,
    bytes_in_per_s: f64,
    bytes_out_per_s: f64,
    cpu_percent: f64,
    record: AgentRecord,
}

impl AgentSlot {
    fn bytes_sent(&self) -> u64 {
        self.base_sent + self.last_status.map_or(0, |s| s.bytes_sent)
    }
    fn bytes_received(&self) -> u64 {
        self.base_received + self.last_status.map_or(0, |s| s.bytes_received)
    }
    fn state(&self) -> &'static str {
        if self.pid.is_none() {
            return if self.restart_at.is_some() {
                "restarting"
            } else {
                "dead"
            };
        }
        match self.last_status.and_then(|s| AgentState::from_u32(s.state)) {
            Some(s) => s.as_str(),
            None => "starting",
        }
    }
}

/// The run's iceoryx2 ports, dropped before the run's shared memory is removed.
struct Bus {
    truth: Sub<TruthMsg>,
    status: Vec<Sub<StatusMsg>>,
    share: Vec<BytesSub>,
    supervisor: Pub<SupervisorMsg>,
    observer_wake: iceoryx2::port::listener::Listener<transport::Ipc>,
    world_wake: iceoryx2::port::notifier::Notifier<transport::Ipc>,
    control: ControlServer,
    _node: transport::IpcNode,
}

fn run_id(seed: u64) -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    let secs = now.as_secs() as i64;
    let (y, m, d) = civil_from_days(secs.div_euclid(86_400));
    let sod = secs.rem_euclid(86_400);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}-s{seed}-{:04x}",
        sod / 3600,
        (sod / 60) % 60,
        sod % 60,
        (std::process::id() ^ now.subsec_nanos()) & 0xffff
    )
}

/// Days since 1970-01-01 → (year, month, day) (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (if m <= 2 { y + 1 } else { y }, m, d)
}

fn fresh_prefix() -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in now
        .as_nanos()
        .to_le_bytes()
        .iter()
        .chain(std::process::id().to_le_bytes().iter())
    {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    format!("seal_{:08x}_", h as u32)
}

fn starts_spec(starts: &[Pose2]) -> String {
    starts
        .iter()
        .map(|p| format!("{},{},{}", p.x_m, p.y_m, p.yaw_rad))
        .collect::<Vec<_>>()
        .join(";")
}

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}

/// Resolves the world, its start poses and the simulation config; errors are the user's.
pub fn resolve_world(args: &UpArgs) -> Result<(World, Option<String>, Vec<Pose2>, SimConfig)> {
    let (world, builtin) = match &args.map {
        Some(p) => (World::load_yaml(p)?, None),
        None => (World::builtin(&args.world)?, Some(args.world.clone())),
    };
    let cfg: SimConfig = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read config {}", p.display()))?;
            serde_json::from_str(&text).with_context(|| {
                format!("config {} is invalid (JSON, SimConfig fields)", p.display())
            })?
        }
        None => SimConfig::default(),
    };
    anyhow::ensure!(
        (1..=MAX_ROBOTS).contains(&args.robots),
        "--robots must be between 1 and {MAX_ROBOTS}"
    );
    let starts = match &args.starts {
        Some(s) => starts::parse_starts(s)?,
        None => starts::default_starts(
            &world,
            builtin.as_deref(),
            args.robots,
            args.seed,
            cfg.robot.radius_m,
        )?,
    };
    anyhow::ensure!(
        starts.len() == args.robots,
        "--starts gives {} poses for --robots {}",
        starts.len(),
        args.robots
    );
    starts::validate_starts(&world, &starts, cfg.robot.radius_m)?;
    Ok((world, builtin, starts, cfg))
}

pub fn up(args: UpArgs) -> Result<UpOutcome> {
    let (world, builtin, starts, sim_cfg) = resolve_world(&args)?;
    let n = args.robots;
    let world_label = builtin.clone().unwrap_or_else(|| world.name.clone());
    let run_id = run_id(args.seed);
    let run_dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&run_id));
    for sub in ["logs", "maps", "trajectories"] {
        std::fs::create_dir_all(run_dir.join(sub))
            .with_context(|| format!("cannot create {}", run_dir.join(sub).display()))?;
    }
    if let Err(e) = ipc_types::logging::init(Some(&run_dir.join("logs").join("orchestrator.jsonl")))
    {
        eprintln!("orchestrator: cannot open its log file: {e}");
    }
    // A reused --out folder must not hand old checkpoints to the new agents.
    let ckpt_dir = run_dir.join("checkpoints");
    let _ = std::fs::remove_dir_all(&ckpt_dir);
    std::fs::create_dir_all(&ckpt_dir)?;
    let sim_cfg_path = run_dir.join("sim-config.json");
    std::fs::write(&sim_cfg_path, serde_json::to_vec_pretty(&sim_cfg)?)?;

    let prefix = fresh_prefix();
    let root_path = format!("/tmp/seal-iox2/{run_id}/");
    let spec = BusSpec {
        prefix: prefix.clone(),
        root_path: root_path.clone(),
        robots: n,
    };
    let active = ActiveRun {
        run_id: run_id.clone(),
        pid: std::process::id(),
        prefix: prefix.clone(),
        root_path: root_path.clone(),
        run_dir: std::fs::canonicalize(&run_dir).unwrap_or(run_dir.clone()),
        robots: n,
    };
    runs::register(&active)?;
    info!(run_id, prefix, run_dir = %run_dir.display(), "run starting");

    let result = supervise(
        &args,
        &spec,
        &world,
        &world_label,
        &starts,
        &sim_cfg,
        &sim_cfg_path,
        &run_dir,
        &run_id,
    );
    let removed = runs::cleanup_iceoryx(&prefix, &root_path);
    info!(removed, "iceoryx2 resources of the run removed");
    runs::unregister(&run_id);
    result
}

#[allow(clippy::too_many_arguments)]
fn supervise(
    args: &UpArgs,
    spec: &BusSpec,
    world: &World,
    world_label: &str,
    starts: &[Pose2],
    sim_cfg: &SimConfig,
    sim_cfg_path: &Path,
    run_dir: &Path,
    run_id: &str,
) -> Result<UpOutcome> {
    let n = args.robots;
    let dt = sim_cfg.clock.control_period_s;
    let node = spec.node("orchestrator")?;
    let bus = Bus {
        truth: transport::subscriber(spec, &node, names::TRUTH, transport::point_to_point())?,
        status: (0..n)
            .map(|i| {
                transport::subscriber(spec, &node, &names::status(i), transport::point_to_point())
            })
            .collect::<Result<_, _>>()?,
        share: (0..n)
            .map(|i| transport::bytes_subscriber(spec, &node, &names::share(i)))
            .collect::<Result<_, _>>()?,
        supervisor: transport::publisher(
            spec,
            &node,
            names::SUPERVISOR,
            transport::point_to_point(),
        )?,
        observer_wake: transport::listener(spec, &node, names::OBSERVER_WAKE)?,
        world_wake: transport::notifier(spec, &node, names::WORLD_WAKE)?,
        control: transport::control_server(spec, &node)?,
        _node: node,
    };

    let logs = run_dir.join("logs");
    let world_bin = procs::binary("world-server")?;
    let agent_bin = procs::binary("robot-agent")?;
    let mut world_args: Vec<String> = vec![
        "--robots".into(),
        n.to_string(),
        "--starts".into(),
        starts_spec(starts),
        "--seed".into(),
        args.seed.to_string(),
        "--prefix".into(),
        spec.prefix.clone(),
        "--root".into(),
        spec.root_path.clone(),
        "--observer".into(),
        "--config".into(),
        sim_cfg_path.display().to_string(),
        "--log-file".into(),
        logs.join("world-server.jsonl").display().to_string(),
    ];
    match &args.map {
        Some(m) => {
            world_args.push("--map".into());
            world_args.push(m.display().to_string());
        }
        None => {
            world_args.push("--world".into());
            world_args.push(args.world.clone());
        }
    }
    if let Some(f) = args.real_time {
        world_args.push("--real-time".into());
        world_args.push(f.to_string());
    }
    let world_stderr = logs.join("world-server.stderr.log");
    let world_pid = procs::spawn(&world_bin, &world_args, &world_stderr)?;
    let mut world_stats = ProcStats {
        pids: vec![world_pid],
        ..ProcStats::default()
    };
    let mut world_sample = procs::ProcSample::default();

    // The agents' map must hold the whole world seen from any start.
    let world_w = world.width as f64 * world.resolution_m;
    let world_h = world.height as f64 * world.resolution_m;
    let extent_m = (2.0 * world_w.max(world_h) + 4.0).min(200.0);
    let agent_args = |i: usize, incarnation: u32| -> Vec<String> {
        let mut a: Vec<String> = vec![
            "--robot-id".into(),
            i.to_string(),
            "--robots".into(),
            n.to_string(),
            "--prefix".into(),
            spec.prefix.clone(),
            "--root".into(),
            spec.root_path.clone(),
            "--strategy".into(),
            args.strategy.to_string(),
            "--localization".into(),
            args.localization.to_string(),
            "--mapping".into(),
            args.mapping.to_string(),
            "--incarnation".into(),
            incarnation.to_string(),
            "--checkpoint-dir".into(),
            run_dir.join("checkpoints").display().to_string(),
            "--config".into(),
            sim_cfg_path.display().to_string(),
            "--extent-m".into(),
            format!("{extent_m:.1}"),
            "--log-file".into(),
            logs.join(format!("robot-agent-{i}.jsonl"))
                .display()
                .to_string(),
        ];
        if args.strategy == Strategy::Seal {
            a.push("--debug-dir".into());
            a.push(run_dir.join("maps").display().to_string());
        }
        if args.localization == Localization::KnownStart {
            a.push("--known-starts".into());
            a.push(starts_spec(starts));
        }
        a
    };
    let agent_stderr = |i: usize| logs.join(format!("robot-agent-{i}.stderr.log"));

    let mut agents: Vec<AgentSlot> = Vec::with_capacity(n);
    for i in 0..n {
        let pid = procs::spawn(&agent_bin, &agent_args(i, 1), &agent_stderr(i))?;
        agents.push(AgentSlot {
            id: i,
            pid: Some(pid),
            incarnation: 1,
            restarts: 0,
            restart_at: None,
            force_restart: false,
            done_cpu_s: 0.0,
            peak_rss_mb: 0.0,
            pids: vec![pid],
            live_sample: procs::ProcSample::default(),
            base_sent: 0,
            base_received: 0,
            base_rejected: 0,
            max_envelope: 0,
            cur_epoch: 1,
            last_status: None,
            pending_status: VecDeque::new(),
            pending_shares: Vec::new(),
            rate_mark: None,
            bytes_in_per_s: 0.0,
            bytes_out_per_s: 0.0,
            cpu_percent: 0.0,
            record: AgentRecord {
                id: i,
                ..AgentRecord::default()
            },
        });
    }

    let reachable =
        world.reachable_free(&starts.iter().map(|p| (p.x_m, p.y_m)).collect::<Vec<_>>());
    let reachable_count = reachable.iter().filter(|&&r| r).count().max(1);
    let coverage = eval::Coverage::new(world, &reachable);
    let mut progress: Vec<ProgressSample> = Vec::new();
    let wall_start = Instant::now();
    let mut first_truth: Option<Instant> = None;
    let mut last_truth_at = Instant::now();
    let mut last_truth: Option<TruthMsg> = None;
    let mut last_house = Instant::now() - Duration::from_secs(1);
    let mut last_meter = Instant::now() - Duration::from_secs(1);
    let mut last_bar = Instant::now() - Duration::from_secs(1);
    let mut last_line = Instant::now();
    let tty = std::io::stderr().is_terminal() && !args.quiet;
    let mut end: Option<(bool, String)> = None;
    let mut mapping_time_s: Option<f64> = None;
    let mut world_exit: Option<Exit> = None;
    let mut explored_now = 0.0;
    let mut interrupted_by_down = false;

    while end.is_none() {
        let _ = bus
            .observer_wake
            .timed_wait(|_| {}, Duration::from_millis(20));

        // Shares and statuses first (they were sent before the truth that follows them).
        drain_agents(&bus, &mut agents);
        while let Ok(Some(sample)) = bus.truth.receive() {
            let truth = *sample.payload();
            drop(sample);
            if first_truth.is_none() {
                first_truth = Some(Instant::now());
                info!("all agents ready; clock running");
            }
            last_truth_at = Instant::now();
            let k = truth.tick;
            // Late statuses and shares of this tick may still be in the buffers.
            drain_agents(&bus, &mut agents);
            for a in agents.iter_mut() {
                consume_due(a, k, dt);
            }
            for (i, r) in truth.robots().iter().enumerate().take(n) {
                agents[i].record.truth.push(Stamped {
                    sim_time_s: truth.sim_time_s,
                    pose: Pose2::new(r.x_m, r.y_m, r.yaw_rad),
                });
                agents[i].record.distance_m = r.distance_m;
                agents[i].record.collisions = r.collisions;
            }
            if k % PROGRESS_EVERY_TICKS == 0 {
                let maps: Vec<(&ipc_types::tiles::TileStore, Pose2)> = agents
                    .iter()
                    .zip(starts)
                    .map(|(a, s)| (&a.record.map, *s))
                    .collect();
                explored_now = coverage.team_fraction(&maps);
                let per_agent: Vec<f64> = maps
                    .iter()
                    .map(|(m, s)| coverage.agent_fraction(m, *s))
                    .collect();
                let errors: Vec<Option<f64>> = agents
                    .iter()
                    .zip(starts)
                    .map(|(a, s)| pose_error(a, s, &truth, dt))
                    .collect();
                let rel_errors = sample_relative(&mut agents, starts, k, dt);
                progress.push(ProgressSample {
                    sim_time_s: truth.sim_time_s,
                    wall_time_s: wall_start.elapsed().as_secs_f64(),
                    explored_fraction: explored_now,
                    agent_explored_fraction: per_agent,
                    agent_pose_error_m: errors,
                    lidar_coverage_fraction: truth.team_seen_cells as f64 / reachable_count as f64,
                    agent_relative_error_m: rel_errors,
                });
            }
            // Finished: every agent alive and done as of the previous tick.
            let all_done = agents.iter().all(|a| {
                a.pid.is_some()
                    && a.restart_at.is_none()
                    && a.last_status.is_some_and(|s| {
                        s.epoch == a.incarnation && s.state == AgentState::Done as u32
                    })
            });
            if all_done && k > 0 {
                mapping_time_s = Some((k - 1) as f64 * dt);
                end = Some((
                    true,
                    "exploration complete: every agent reports no reachable frontier".into(),
                ));
            } else if truth.sim_time_s >= args.max_sim_time_s {
                end = Some((
                    false,
                    format!("max sim time {} s reached", args.max_sim_time_s),
                ));
            }
            last_truth = Some(truth);
            // Acknowledge: the world may step on.
            let _ = bus.supervisor.send_copy(SupervisorMsg {
                kind: SUP_ACK,
                robot: 0,
                tick: k,
            });
            let _ = bus.world_wake.notify();
            if end.is_some() {
                break;
            }
        }
        if end.is_some() {
            break;
        }

        if last_house.elapsed() >= Duration::from_millis(100) {
            last_house = Instant::now();
            // The world-server.
            if let Some(e) = procs::try_reap(world_pid) {
                world_stats.cpu_s = Some(e.cpu_s);
                world_stats.peak_rss_mb = Some(e.peak_rss_mb);
                world_exit = Some(e);
                let why = tail(&world_stderr, 5);
                end = Some((
                    false,
                    format!(
                        "world-server {}{}",
                        e.describe(),
                        if why.is_empty() {
                            String::new()
                        } else {
                            format!(": {why}")
                        }
                    ),
                ));
                break;
            }
            // Agents: reap, restart.
            for a in agents.iter_mut() {
                if let Some(pid) = a.pid {
                    if let Some(e) = procs::try_reap(pid) {
                        a.done_cpu_s += e.cpu_s;
                        a.peak_rss_mb = a.peak_rss_mb.max(e.peak_rss_mb);
                        a.pid = None;
                        let _ = bus.supervisor.send_copy(SupervisorMsg {
                            kind: SUP_AGENT_DOWN,
                            robot: a.id as u32,
                            tick: 0,
                        });
                        let _ = bus.world_wake.notify();
                        match transport::cleanup_dead_nodes(spec) {
                            Ok(c) => {
                                info!(robot = a.id, cleaned = c, "dead iceoryx2 nodes cleaned")
                            }
                            Err(e) => warn!("dead-node cleanup failed: {e}"),
                        }
                        let restart = a.force_restart
                            || match args.restart {
                                RestartPolicy::Always => true,
                                RestartPolicy::OnFailure => !e.success(),
                                RestartPolicy::Never => false,
                            };
                        warn!(robot = a.id, pid, "agent {}", e.describe());
                        if restart && a.restarts < MAX_RESTARTS {
                            let backoff = if a.force_restart {
                                Duration::from_millis(50)
                            } else {
                                Duration::from_millis((250u64 << a.restarts.min(4)).min(4000))
                            };
                            a.restart_at = Some(Instant::now() + backoff);
                        } else if !restart {
                            info!(robot = a.id, "not restarted (policy {:?})", args.restart);
                        }
                        a.force_restart = false;
                    }
                }
                if a.pid.is_none() && a.restart_at.is_some_and(|t| Instant::now() >= t) {
                    a.restart_at = None;
                    a.incarnation += 1;
                    a.restarts += 1;
                    match procs::spawn(
                        &agent_bin,
                        &agent_args(a.id, a.incarnation),
                        &agent_stderr(a.id),
                    ) {
                        Ok(pid) => {
                            info!(
                                robot = a.id,
                                pid,
                                incarnation = a.incarnation,
                                "agent restarted"
                            );
                            a.pid = Some(pid);
                            a.pids.push(pid);
                        }
                        Err(e) => warn!(robot = a.id, "restart failed: {e:#}"),
                    }
                }
            }
            if agents
                .iter()
                .all(|a| a.pid.is_none() && a.restart_at.is_none())
            {
                end = Some((
                    false,
                    "every agent is dead and none will be restarted".into(),
                ));
                break;
            }
            // Metering.
            if last_meter.elapsed() >= Duration::from_millis(500) {
                let dt_wall = last_meter.elapsed().as_secs_f64();
                last_meter = Instant::now();
                if let Some(s) = procs::sample(world_pid) {
                    world_sample = s;
                }
                for a in agents.iter_mut() {
                    if let Some(pid) = a.pid {
                        if let Some(s) = procs::sample(pid) {
                            let prev_cpu = a.live_sample.cpu_s;
                            a.live_sample = s;
                            a.peak_rss_mb = a.peak_rss_mb.max(s.peak_rss_mb);
                            a.cpu_percent = ((s.cpu_s - prev_cpu).max(0.0) / dt_wall) * 100.0;
                        }
                    }
                    let now = Instant::now();
                    let (sent, recv) = (a.bytes_sent(), a.bytes_received());
                    if let Some((t0, s0, r0, _)) = a.rate_mark {
                        let el = now.duration_since(t0).as_secs_f64().max(1e-3);
                        a.bytes_out_per_s = (sent.saturating_sub(s0)) as f64 / el;
                        a.bytes_in_per_s = (recv.saturating_sub(r0)) as f64 / el;
                    }
                    a.rate_mark = Some((now, sent, recv, 0.0));
                }
            }
            // Control requests from other terminals.
            while let Ok(Some(req)) = bus.control.receive() {
                let r: ControlRequest = *req.payload();
                let mut resp = ControlResponse::default();
                match r.kind {
                    CTL_STATUS => {
                        resp.ok = 1;
                    }
                    CTL_KILL | CTL_RESTART => match agents.get_mut(r.robot as usize) {
                        Some(a) => match a.pid {
                            Some(pid) => {
                                let sig = if r.kind == CTL_RESTART {
                                    a.force_restart = true;
                                    libc::SIGTERM
                                } else if r.signal == libc::SIGTERM {
                                    libc::SIGTERM
                                } else {
                                    libc::SIGKILL
                                };
                                procs::send_signal(pid, sig);
                                resp.ok = 1;
                                resp.set_message(&format!(
                                    "sent {} to robot {} (pid {pid})",
                                    procs::signal_name(sig),
                                    a.id
                                ));
                                info!(robot = a.id, pid, sig, "control: signal sent");
                            }
                            None => resp.set_message(&format!("robot {} has no live agent", a.id)),
                        },
                        None => resp.set_message(&format!(
                            "no robot {} (the team has {n}: 0..{})",
                            r.robot,
                            n.saturating_sub(1)
                        )),
                    },
                    CTL_DOWN => {
                        resp.ok = 1;
                        resp.set_message("tearing the team down");
                        interrupted_by_down = true;
                    }
                    other => resp.set_message(&format!("unknown control request {other}")),
                }
                fill_status(
                    &mut resp,
                    &agents,
                    last_truth.as_ref(),
                    explored_now,
                    wall_start,
                    world_pid,
                );
                if let Ok(l) = req.loan_uninit() {
                    let _ = l.write_payload(resp).send();
                }
            }
            if interrupted_by_down {
                end = Some((false, "stopped by `orchestrator down`".into()));
                break;
            }
            if transport::termination_requested() {
                end = Some((false, "interrupted (Ctrl-C / SIGTERM)".into()));
                break;
            }
            match first_truth {
                None if wall_start.elapsed() > args.startup_timeout => {
                    end = Some((
                        false,
                        format!(
                            "the team did not start within {:?} (see {})",
                            args.startup_timeout,
                            logs.display()
                        ),
                    ));
                    break;
                }
                Some(_) if last_truth_at.elapsed() > Duration::from_secs(90) => {
                    end = Some((
                        false,
                        "the world-server stopped advancing the clock for 90 s".into(),
                    ));
                    break;
                }
                _ => {}
            }
            // Progress display.
            let sim_t = last_truth.map_or(0.0, |t| t.sim_time_s);
            let rtf = first_truth.map_or(0.0, |t0| sim_t / t0.elapsed().as_secs_f64().max(1e-3));
            if tty && last_bar.elapsed() >= Duration::from_millis(250) {
                last_bar = Instant::now();
                let width = 24usize;
                let filled = ((explored_now.clamp(0.0, 1.0)) * width as f64).round() as usize;
                let live = agents.iter().filter(|a| a.pid.is_some()).count();
                let done = agents.iter().filter(|a| a.state() == "done").count();
                eprint!(
                    "\r[{}{}] explored {:5.1}% | sim {:7.1} s | {:5.1}x real time | agents {live}/{n} live, {done} done ",
                    "#".repeat(filled),
                    "-".repeat(width - filled),
                    explored_now * 100.0,
                    sim_t,
                    rtf
                );
                let _ = std::io::stderr().flush();
            } else if !tty && !args.quiet && last_line.elapsed() >= Duration::from_secs(10) {
                last_line = Instant::now();
                eprintln!(
                    "explored {:5.1}% | sim {:7.1} s | {:5.1}x real time",
                    explored_now * 100.0,
                    sim_t,
                    rtf
                );
            }
        }
    }
    if tty {
        eprintln!();
    }
    let (finished, reason) = end.unwrap_or((false, "ended".into()));

    // Teardown: ask the world to stop, then the stop ladder for everyone.
    let _ = bus.supervisor.send_copy(SupervisorMsg {
        kind: SUP_SHUTDOWN,
        robot: 0,
        tick: 0,
    });
    let _ = bus.world_wake.notify();
    let mut pids: Vec<u32> = agents.iter().filter_map(|a| a.pid).collect();
    if world_exit.is_none() {
        pids.push(world_pid);
    }
    let exits = procs::stop_all(&pids, STOP_GRACE);
    for e in exits {
        if e.pid == world_pid {
            world_stats.cpu_s = Some(e.cpu_s);
            world_stats.peak_rss_mb = Some(e.peak_rss_mb.max(world_sample.peak_rss_mb));
        } else if let Some(a) = agents.iter_mut().find(|a| a.pid == Some(e.pid)) {
            a.done_cpu_s += e.cpu_s;
            a.peak_rss_mb = a.peak_rss_mb.max(e.peak_rss_mb);
            a.pid = None;
        }
    }
    // Final statuses and shares still in flight.
    drain_agents(&bus, &mut agents);
    for a in agents.iter_mut() {
        consume_due(a, u64::MAX, dt);
    }
    drop(bus);

    let sim_time_s = last_truth.map_or(0.0, |t| t.sim_time_s);
    let wall_time_s = wall_start.elapsed().as_secs_f64();
    let agent_records: Vec<AgentRecord> = agents
        .into_iter()
        .map(|a| {
            let sent = a.bytes_sent();
            let received = a.bytes_received();
            // The state the agent itself last reported (teardown stopped every process).
            let state = a
                .last_status
                .and_then(|s| AgentState::from_u32(s.state))
                .map_or("never reported", |s| s.as_str())
                .to_string();
            let rejected = a.base_rejected + a.last_status.map_or(0, |s| s.envelopes_rejected);
            let fused_map = read_fused_map(&run_dir.join("checkpoints"), a.id);
            let mut r = a.record;
            r.fused_map = fused_map;
            r.proc = ProcStats {
                pids: a.pids,
                peak_rss_mb: (a.peak_rss_mb > 0.0).then_some(a.peak_rss_mb),
                cpu_s: Some(a.done_cpu_s),
            };
            r.restarts = a.restarts;
            r.bytes_sent = sent;
            r.bytes_received = received;
            r.max_envelope_bytes = a.max_envelope;
            r.envelopes_rejected = rejected;
            r.final_state = state;
            r
        })
        .collect();
    let record = RunRecord {
        run: RunInfo {
            run_id: run_id.to_string(),
            world: world_label.to_string(),
            robots: n,
            seed: args.seed,
            strategy: args.strategy.to_string(),
            localization: args.localization.to_string(),
            mapping: args.mapping.to_string(),
            sim_time_s,
            wall_time_s,
            finished,
            end_reason: reason.clone(),
        },
        starts: starts.to_vec(),
        agents: agent_records,
        world_server: world_stats,
        progress,
        mapping_time_s,
        config: serde_json::json!({
            "run_id": run_id,
            "world": world_label,
            "map": args.map.as_ref().map(|p| p.display().to_string()),
            "robots": n,
            "starts": starts,
            "seed": args.seed,
            "strategy": args.strategy.to_string(),
            "localization": args.localization.to_string(),
            "mapping": args.mapping.to_string(),
            "max_sim_time_s": args.max_sim_time_s,
            "restart": format!("{:?}", args.restart),
            "real_time": args.real_time,
            "sim": sim_cfg,
            "iceoryx2_prefix": spec.prefix,
        }),
    };
    let rep = eval::evaluate(&record, world);
    report::write_run_dir(run_dir, &record, world, &rep)
        .with_context(|| format!("cannot write the run directory {}", run_dir.display()))?;
    if let Err(e) = crate::plots::write_run_plots(run_dir, &record, world) {
        warn!("cannot draw the run's plots: {e:#}");
    }
    if args.mapping == Mapping::Gp {
        if let Err(e) = crate::plots::write_gp_maps(run_dir, &record, world) {
            warn!("cannot draw the GP maps: {e:#}");
        }
    }
    println!("{}", report::summary_table(&rep));
    println!("run directory: {}", run_dir.display());
    Ok(UpOutcome {
        finished,
        run_dir: run_dir.to_path_buf(),
        message: reason,
    })
}

/// The final fused map an agent left at its graceful stop (see robot-agent's node).
fn read_fused_map(dir: &Path, robot: usize) -> Option<ipc_types::tiles::TileStore> {
    let path = dir.join(format!("agent-{robot}.fused"));
    let bytes = std::fs::read(&path).ok()?;
    match ipc_types::tilefile::decode(&bytes) {
        Ok((id, _, tiles)) if id as usize == robot => {
            let mut store = ipc_types::tiles::TileStore::default();
            for t in &tiles {
                store.insert(t);
            }
            Some(store)
        }
        Ok(_) => {
            warn!("{} belongs to another robot; ignored", path.display());
            None
        }
        Err(e) => {
            warn!("{}: {e}; map_ssim of robot {robot} unknown", path.display());
            None
        }
    }
}

/// Moves every status and share envelope waiting in the subscribers into the agents'
/// pending queues (an envelope whose header does not even parse is dropped here).
fn drain_agents(bus: &Bus, agents: &mut [AgentSlot]) {
    for (i, a) in agents.iter_mut().enumerate() {
        while let Ok(Some(s)) = bus.status[i].receive() {
            a.pending_status.push_back(*s.payload());
        }
        while let Ok(Some(s)) = bus.share[i].receive() {
            let bytes = s.payload();
            if let Ok(h) = envelope::decode_header(bytes) {
                a.pending_shares.push((h.tick, bytes.to_vec()));
            }
        }
    }
}

/// Applies the statuses and share envelopes of `a` stamped before tick `k`.
fn consume_due(a: &mut AgentSlot, k: u64, dt: f64) {
    while a.pending_status.front().is_some_and(|s| s.tick < k) {
        let Some(s) = a.pending_status.pop_front() else {
            break;
        };
        if s.epoch != a.cur_epoch {
            // A new incarnation: its counters start again at zero.
            if let Some(prev) = a.last_status {
                a.base_sent += prev.bytes_sent;
                a.base_received += prev.bytes_received;
                a.base_rejected += prev.envelopes_rejected;
            }
            a.cur_epoch = s.epoch;
        }
        a.max_envelope = a.max_envelope.max(s.max_envelope_bytes);
        let pose = Pose2::new(s.x_m, s.y_m, s.yaw_rad);
        if pose.is_finite() {
            a.record.estimate_odom.push(Stamped {
                sim_time_s: s.tick as f64 * dt,
                pose,
            });
        }
        a.last_status = Some(s);
    }
    if a.pending_shares.iter().any(|(t, _)| *t < k) {
        a.pending_shares.sort_by_key(|(t, _)| *t);
        let split = a.pending_shares.partition_point(|(t, _)| *t < k);
        let due: Vec<(u64, Vec<u8>)> = a.pending_shares.drain(..split).collect();
        for (_, bytes) in due {
            if let Ok((h, body)) = envelope::decode(&bytes) {
                for mut t in body.tiles {
                    t.version = composite_version(h.epoch, t.version);
                    a.record.map.insert(&t);
                }
            }
        }
    }
}

/// Estimates older than this many ticks are not counted (the agent has not heard from that
/// neighbour for 10 s).
const RELATIVE_MAX_AGE_TICKS: u64 = 50;

/// True pose of a robot at a tick, from the recorded truth.
fn truth_at(a: &AgentSlot, tick: u64, dt: f64) -> Option<Pose2> {
    let t = tick as f64 * dt;
    let tr = &a.record.truth;
    let i = tr.partition_point(|s| s.sim_time_s < t - dt * 0.25);
    tr.get(i)
        .filter(|s| (s.sim_time_s - t).abs() < dt * 0.25)
        .map(|s| s.pose)
}

/// Records every running agent's estimates of its neighbours' relative positions at a
/// progress sample (DESIGN §7 `ale_m`): the estimated vector from the agent to the
/// neighbour, along the agent's `odom` axes, against the true vector of the same tick
/// rotated into those axes by the agent's true start. Returns each agent's mean error.
fn sample_relative(
    agents: &mut [AgentSlot],
    starts: &[Pose2],
    k: u64,
    dt: f64,
) -> Vec<Option<f64>> {
    let n = agents.len();
    let mut out = vec![None; n];
    for i in 0..n {
        let Some(s) = agents[i].last_status else {
            continue;
        };
        if agents[i].pid.is_none() || s.epoch != agents[i].incarnation {
            continue;
        }
        let mut errs = Vec::new();
        let mut samples = Vec::new();
        for e in s.neighbour_estimates() {
            let j = e.peer as usize;
            if e.valid != 1 || j >= n || j == i || e.tick + RELATIVE_MAX_AGE_TICKS < k {
                continue;
            }
            let (Some(ti), Some(tj)) = (
                truth_at(&agents[i], e.tick, dt),
                truth_at(&agents[j], e.tick, dt),
            ) else {
                continue;
            };
            let (dx, dy) = (e.dx_m as f64, e.dy_m as f64);
            if !(dx.is_finite() && dy.is_finite()) {
                continue;
            }
            let (sn, cs) = starts[i].yaw_rad.sin_cos();
            let (wx, wy) = (tj.x_m - ti.x_m, tj.y_m - ti.y_m);
            let (tx, ty) = (cs * wx + sn * wy, -sn * wx + cs * wy);
            let err = (dx - tx).hypot(dy - ty);
            errs.push(err);
            samples.push(crate::record::RelativeSample {
                sim_time_s: k as f64 * dt,
                peer: j,
                error_m: err,
                confidence: e.confidence as f64,
            });
        }
        let a = &mut agents[i];
        a.record.relative_slots += (n - 1) as u64;
        a.record.relative.extend(samples);
        if !errs.is_empty() {
            out[i] = Some(errs.iter().sum::<f64>() / errs.len() as f64);
        }
    }
    out
}

/// Position error of the agent's latest estimate against the truth of the same tick.
fn pose_error(a: &AgentSlot, start: &Pose2, truth: &TruthMsg, dt: f64) -> Option<f64> {
    let est = a.record.estimate_odom.last()?;
    let t = a
        .record
        .truth
        .iter()
        .rev()
        .find(|t| (t.sim_time_s - est.sim_time_s).abs() < dt * 0.25)?;
    let _ = truth;
    let w = start.compose(&est.pose);
    Some(w.distance_to(&t.pose))
}

fn fill_status(
    resp: &mut ControlResponse,
    agents: &[AgentSlot],
    truth: Option<&TruthMsg>,
    explored: f64,
    wall_start: Instant,
    world_pid: u32,
) {
    resp.tick = truth.map_or(0, |t| t.tick);
    resp.sim_time_s = truth.map_or(0.0, |t| t.sim_time_s);
    resp.explored_fraction = explored;
    resp.real_time_factor = resp.sim_time_s / wall_start.elapsed().as_secs_f64().max(1e-3);
    resp.world_pid = world_pid;
    resp.agents = agents.len().min(MAX_ROBOTS) as u32;
    for (row, a) in resp.agent.iter_mut().zip(agents) {
        *row = AgentRow {
            id: a.id as u32,
            pid: a.pid.unwrap_or(0),
            state: match a.state() {
                "starting" => 0,
                "exploring" => 1,
                "done" => 2,
                "stopping" => 3,
                "restarting" => 10,
                _ => 11,
            },
            restarts: a.restarts,
            alive: a.pid.is_some() as u32,
            neighbours: a.last_status.map_or(0, |s| s.neighbours_mask.count_ones()),
            pose_sigma_m: a.last_status.map_or(f32::NAN, |s| s.pose_sigma_m as f32),
            pose_entropy: a.last_status.map_or(f32::NAN, |s| s.pose_entropy as f32),
            cpu_percent: a.cpu_percent as f32,
            rss_mb: a.live_sample.rss_mb as f32,
            bytes_in_per_s: a.bytes_in_per_s as f32,
            bytes_out_per_s: a.bytes_out_per_s as f32,
            bytes_sent: a.bytes_sent(),
            bytes_received: a.bytes_received(),
        };
    }
}

/// Name of an [`AgentRow::state`] code.
pub fn state_name(code: u32) -> &'static str {
    match code {
        0 => "starting",
        1 => "exploring",
        2 => "done",
        3 => "stopping",
        10 => "restarting",
        _ => "dead",
    }
}

/// Exit code and message of an `up` that could not even start (bad map, bad flags).
pub fn fail_message(e: &anyhow::Error) -> String {
    format!("orchestrator up: {e:#}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(20_801), (2026, 12, 14));
    }

    #[test]
    fn prefixes_are_short_and_fresh() {
        let a = fresh_prefix();
        std::thread::sleep(Duration::from_millis(2));
        let b = fresh_prefix();
        assert!(a.starts_with("seal_") && a.len() == 14);
        assert_ne!(a, b);
    }

    #[test]
    fn unknown_world_is_a_clear_error() {
        let args = UpArgs {
            robots: 3,
            world: "atlantis".into(),
            map: None,
            starts: None,
            seed: 1,
            strategy: Strategy::NearestFrontier,
            localization: Localization::KnownStart,
            mapping: Mapping::LogOdds,
            max_sim_time_s: 10.0,
            restart: RestartPolicy::Always,
            out: None,
            real_time: None,
            config: None,
            quiet: true,
            startup_timeout: Duration::from_secs(1),
        };
        let Err(err) = resolve_world(&args) else {
            panic!("an unknown world must be refused")
        };
        assert!(format!("{err:#}").contains("atlantis"));
    }
}
