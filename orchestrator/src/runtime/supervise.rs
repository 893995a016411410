//! Supervision of one run, in named phases (DESIGN §1, §3, §9):
//!
//! 1. [`Supervisor::start`]: open the bus, spawn the world-server and the team;
//! 2. [`Supervisor::run_until_end`], alternating
//!    * [`Supervisor::observe_ticks`]: per truth sample, the statuses and shares stamped
//!      before it, the true poses, a progress sample every second, the completion check and
//!      the acknowledgement that lets the world step on (the orchestrator is the lockstep
//!      observer, so the record is the same for the same seed on any machine);
//!    * [`Supervisor::housekeeping`] every 100 ms: reap and restart processes (the
//!      world-server too, from its checkpoint), meter them, serve control requests, check
//!      the stop conditions, show progress;
//!    * faults of `--chaos` are injected while a tick is observed ([`faults`]);
//! 3. [`Supervisor::teardown`]: let the agents finish the last tick, stop everyone, drain
//!    the last statuses and shares;
//! 4. [`assemble_record`]: the [`RunRecord`] the evaluation turns into the run directory.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use ipc_types::config::Mapping;
use ipc_types::msg::{ControlRequest, TruthMsg};
use ipc_types::transport;
use tracing::{info, warn};

use crate::evaluation;
use crate::evaluation::record::{
    AgentRecord, FaultRecord, ProcStats, RobustnessRecord, RunInfo, RunRecord,
};
use crate::runtime::agents::AgentSlot;
use crate::runtime::bus::Bus;
use crate::runtime::chaos::Schedule;
use crate::runtime::children::Children;
use crate::runtime::display::{Display, Every, Progress};
use crate::runtime::observe::{End, Observer, PROGRESS_EVERY_TICKS};
use crate::runtime::plan::{RestartPolicy, RunPlan};
use crate::runtime::procs::{self, Exit};
use crate::runtime::recorder::RunRecorder;
use crate::runtime::remote::RemoteTeam;
use crate::runtime::runs::{self, ActiveRun};
use crate::runtime::serve::{self, RunView};

mod faults;
mod remote;

/// SIGTERM → SIGKILL grace at teardown.
const STOP_GRACE: Duration = Duration::from_secs(5);
/// How long teardown waits for the agents' statuses of the last tick.
const FINAL_TICK_WAIT: Duration = Duration::from_secs(10);
/// A clock that has not advanced for this long ends the run.
const STALLED_CLOCK: Duration = Duration::from_secs(90);

/// Outcome of `up`, for the exit code.
pub struct UpOutcome {
    pub finished: bool,
    pub run_dir: PathBuf,
    pub message: String,
}

/// Runs `plan` (registered as `active`) to its end and writes its run directory.
pub fn supervise(plan: &RunPlan, active: &ActiveRun) -> Result<UpOutcome> {
    let mut supervisor = Supervisor::start(plan, active)?;
    supervisor.run_until_end();
    let recorder = supervisor.recorder.take(); // issue 16
    let collected = supervisor.teardown();
    let end = collected.end.clone();
    let record = assemble_record(plan, collected);
    if let Some(r) = recorder {
        r.finish(&record, &end); // issue 16: final maps, then the file is closed
    }
    let report = evaluation::evaluate_and_write(
        &plan.run_dir,
        &record,
        &plan.world,
        plan.args.mapping == Mapping::Gp,
    )
    .with_context(|| format!("cannot write the run directory {}", plan.run_dir.display()))?;
    println!("{}", evaluation::report::summary_table(&report));
    println!("run directory: {}", plan.run_dir.display());
    Ok(UpOutcome {
        finished: end.finished,
        run_dir: plan.run_dir.clone(),
        message: end.reason,
    })
}

/// The world-server process, across its restarts.
struct WorldProc {
    pid: u32,
    /// Summed over incarnations (CPU), maximum (peak RSS).
    stats: ProcStats,
    sample: procs::ProcSample,
    /// The current process has ended and no other is running.
    exit: Option<Exit>,
    restarts: u32,
    /// Killed by `--chaos`: the fault it is down from.
    chaos_kill: Option<usize>,
    /// Down since (until the restarted world's first truth), and the fault it is down from.
    down_since: Option<(Instant, Option<usize>)>,
    downtime_wall_s: f64,
    resumed_at_ticks: Vec<u64>,
}

/// The state of a running `up`.
struct Supervisor<'a> {
    plan: &'a RunPlan,
    children: Children,
    bus: Bus,
    world: WorldProc,
    agents: Vec<AgentSlot>,
    obs: Observer,
    wall_start: Instant,
    house: Every,
    meter: Every,
    display: Display,
    end: Option<End>,
    /// The tick whose truth ended the run; it was not acknowledged, so the world stays there.
    final_tick: Option<u64>,
    /// `--chaos` timetable.
    chaos: Option<Schedule>,
    /// Every fault so far (injected or noticed).
    faults: Vec<FaultRecord>,
    /// issue 16: recording.mcap and the live view (only reads what the observer sees).
    recorder: Option<RunRecorder>,
    /// issue 17: agents on joined hosts and the bridge to them.
    remote: Option<RemoteTeam>,
}

/// What teardown leaves for the record.
struct Collected {
    agents: Vec<AgentSlot>,
    world_stats: ProcStats,
    robustness: RobustnessRecord,
    obs: Observer,
    end: End,
    wall_time_s: f64,
    remote: Option<crate::evaluation::record::RemoteRecord>,
}

impl<'a> Supervisor<'a> {
    /// Opens the bus (then tells the registry that control requests are served), then
    /// starts the world-server and every agent.
    fn start(plan: &'a RunPlan, active: &ActiveRun) -> Result<Supervisor<'a>> {
        let n = plan.robots();
        let bus = Bus::open(&plan.bus, n)?;
        runs::register(&ActiveRun {
            control_ready: true,
            ..active.clone()
        })?;
        let recorder = Some(RunRecorder::start(plan)?); // issue 16, before the children
        let children = Children::new(plan)?;
        let world_pid = children.spawn_world(false)?;
        let world = WorldProc {
            pid: world_pid,
            stats: ProcStats {
                pids: vec![world_pid],
                cpu_s: Some(0.0),
                ..ProcStats::default()
            },
            sample: procs::ProcSample::default(),
            exit: None,
            restarts: 0,
            chaos_kill: None,
            down_since: None,
            downtime_wall_s: 0.0,
            resumed_at_ticks: Vec::new(),
        };
        let remote = RemoteTeam::start(plan, &children)?;
        let agents = spawn_team(&children, n, remote.as_ref())?;
        let obs = Observer::new(
            &plan.world,
            &plan.starts,
            plan.sim_cfg.clock.control_period_s,
        );
        Ok(Supervisor {
            plan,
            children,
            bus,
            world,
            agents,
            obs,
            house: Every::now(Duration::from_millis(100)),
            meter: Every::now(Duration::from_millis(500)),
            display: Display::new(plan.args.quiet),
            wall_start: Instant::now(),
            end: None,
            final_tick: None,
            chaos: plan
                .args
                .chaos
                .as_ref()
                .map(|c| Schedule::new(c, n, plan.sim_cfg.clock.control_period_s, plan.args.seed)),
            faults: Vec::new(),
            recorder,
            remote,
        })
    }

    fn dt(&self) -> f64 {
        self.plan.sim_cfg.clock.control_period_s
    }

    /// Observes ticks and keeps house until something ends the run.
    fn run_until_end(&mut self) {
        while self.end.is_none() {
            self.bus.wait_for_truth(Duration::from_millis(20));
            self.observe_ticks();
            if self.end.is_none() && self.house.due().is_some() {
                self.housekeeping();
            }
        }
        self.display.finish();
    }

    /// Every truth sample waiting, in order, until one ends the run.
    fn observe_ticks(&mut self) {
        // Remote hosts' reports (pids of new incarnations) before their statuses.
        self.drain_remote();
        // Shares and statuses first (they were sent before the truth that follows them).
        self.bus.drain_agents(&mut self.agents);
        self.note_recoveries();
        while let Some(truth) = self.bus.next_truth() {
            self.observe_tick(truth);
            if self.end.is_some() {
                break;
            }
        }
    }

    /// One tick `k`: apply what the agents sent before `k`, record the truth, sample
    /// progress, check completion, and acknowledge `k` unless the run ends here.
    fn observe_tick(&mut self, truth: TruthMsg) {
        self.world_is_back(truth.tick);
        if self.obs.last_truth.is_some_and(|t| truth.tick <= t.tick) {
            // A world restarted from an older checkpoint repeats a tick already observed:
            // the record has it; the new world only needs the acknowledgement.
            self.bus.ack(truth.tick);
            return;
        }
        if self.obs.first_truth_at.is_none() {
            self.obs.first_truth_at = Some(Instant::now());
            info!("all agents ready; clock running");
        }
        self.obs.last_truth_at = Instant::now();
        let (k, dt) = (truth.tick, self.dt());
        // Late statuses and shares of this tick may still be in the buffers.
        self.bus.drain_agents(&mut self.agents);
        for a in self.agents.iter_mut() {
            a.consume_due(k, dt);
        }
        self.obs.record_truth(&mut self.agents, &truth);
        if k % PROGRESS_EVERY_TICKS == 0 {
            self.obs
                .sample_progress(&mut self.agents, &self.plan.starts, &truth, self.wall_start);
        }
        if let Some(r) = self.recorder.as_mut() {
            r.tick(&truth, &self.agents, &self.obs); // issue 16
        }
        let end = self
            .obs
            .completion(&self.agents, &truth, self.plan.args.max_sim_time_s);
        self.obs.last_truth = Some(truth);
        match end {
            // The world may step on (unless a chaos fault just killed it).
            None => {
                if !self.inject_faults(k) {
                    self.bus.ack(k);
                }
            }
            Some(e) => {
                self.final_tick = Some(k);
                self.end = Some(e);
            }
        }
    }

    /// Processes, metering, control requests, stop conditions and the display.
    fn housekeeping(&mut self) {
        if self.reap_world() {
            return;
        }
        self.drain_remote();
        self.reap_bridge();
        for i in 0..self.agents.len() {
            self.reap_agent(i);
            self.restart_if_due(i);
        }
        if self.end.is_some() {
            return;
        }
        if self
            .agents
            .iter()
            .all(|a| a.pid.is_none() && a.restart_at.is_none())
        {
            self.end = Some(End::failed(
                "every agent is dead and none will be restarted",
            ));
            return;
        }
        if let Some(since) = self.meter.due() {
            self.meter_processes(since);
        }
        let down = self.serve_control();
        if let Some(end) = self.stop_condition(down) {
            self.end = Some(end);
            return;
        }
        self.show_progress();
    }

    /// Reaps agent `i` if it ended: cleans its iceoryx2 leftovers, schedules its restart
    /// per policy (with back-off; at once after a chaos kill) and tells the world — which
    /// then holds the clock for the new incarnation — or, when it stays down, that it is
    /// down. A restart past `--max-restarts` ends the run.
    fn reap_agent(&mut self, i: usize) {
        let tick = self.obs.last_truth.map_or(0, |t| t.tick);
        let sim_time_s = self.obs.sim_time_s();
        let max_restarts = self.plan.args.max_restarts;
        let a = &mut self.agents[i];
        let Some(pid) = a.pid.filter(|_| !a.remote) else {
            return;
        };
        let Some(e) = procs::try_reap(pid) else {
            return;
        };
        a.ended(&e);
        let went_down = a.incarnation;
        a.down_since
            .get_or_insert_with(|| (Instant::now(), went_down));
        match transport::cleanup_dead_nodes(&self.plan.bus) {
            Ok(c) => info!(robot = a.id, cleaned = c, "dead iceoryx2 nodes cleaned"),
            Err(e) => warn!("dead-node cleanup failed: {e}"),
        }
        let chaos = std::mem::take(&mut a.chaos_kill);
        let policy = self.plan.args.restart;
        let restart = chaos
            || a.force_restart
            || match policy {
                RestartPolicy::Always => true,
                RestartPolicy::OnFailure => !e.success(),
                RestartPolicy::Never => false,
            };
        warn!(robot = a.id, pid, "agent {}", e.describe());
        if a.open_fault.is_none() {
            // Not injected: an outside kill, a crash or an exit.
            self.faults.push(FaultRecord {
                tick,
                sim_time_s,
                target: format!("agent-{}", a.id),
                robot: Some(a.id),
                pid,
                signal: e.describe(),
                injected: false,
                at_checkpointed_tick: false,
                restarted: false,
                recovery_wall_s: None,
            });
            a.open_fault = Some(self.faults.len() - 1);
        }
        let exhausted = restart && a.restarts >= max_restarts;
        if restart && !exhausted {
            let backoff = if chaos {
                Duration::ZERO
            } else if a.force_restart {
                Duration::from_millis(50)
            } else {
                Duration::from_millis((250u64 << a.restarts.min(4)).min(4000))
            };
            a.restart_at = Some(Instant::now() + backoff);
            if let Some(f) = a.open_fault.and_then(|f| self.faults.get_mut(f)) {
                f.restarted = true;
            }
            self.bus.agent_restarting(a.id);
        } else {
            if !(chaos && exhausted) {
                // A chaos victim past its budget keeps the world's hold: the run ends here.
                self.bus.agent_down(a.id);
            }
            if exhausted {
                a.budget_exhausted = true;
                let why = format!(
                    "restart budget exhausted: agent {} ended ({}) after {} restarts \
                     (--max-restarts {max_restarts})",
                    a.id,
                    e.describe(),
                    a.restarts
                );
                warn!("{why}");
                self.end = Some(End::failed(why));
            } else {
                info!(robot = a.id, "not restarted (policy {policy:?})");
            }
        }
        a.force_restart = false;
    }

    /// Starts agent `i`'s next incarnation once its back-off has passed.
    fn restart_if_due(&mut self, i: usize) {
        let a = &mut self.agents[i];
        if a.remote || a.pid.is_some() || a.restart_at.is_none_or(|t| Instant::now() < t) {
            return;
        }
        a.restart_at = None;
        a.incarnation += 1;
        a.restarts += 1;
        match self.children.spawn_agent(a.id, a.incarnation) {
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

    /// /proc readings of every live process; `since` is the time since the last ones.
    fn meter_processes(&mut self, since: Duration) {
        if let Some(s) = procs::sample(self.world.pid) {
            self.world.sample = s;
        }
        for a in self.agents.iter_mut() {
            a.meter(since);
        }
    }

    /// Answers every waiting control request; true when one asked the run to come down.
    fn serve_control(&mut self) -> bool {
        let mut down = false;
        while let Ok(Some(req)) = self.bus.control.receive() {
            let r: ControlRequest = *req.payload();
            let (mut resp, asked_down) = match self.remote_act(&r) {
                Some(resp) => (resp, false),
                None => serve::act(&r, &mut self.agents),
            };
            down |= asked_down;
            let view = RunView {
                agents: &self.agents,
                truth: self.obs.last_truth.as_ref(),
                explored: self.obs.explored_now,
                wall_start: self.wall_start,
                world_pid: self.world.pid,
            };
            serve::fill_status(&mut resp, &view);
            match req.loan_uninit() {
                Ok(l) => {
                    let sent = l.write_payload(resp).send();
                    self.bus.replies.check(sent);
                }
                Err(e) => {
                    self.bus.replies.check(Err::<(), _>(e));
                }
            }
        }
        down
    }

    /// `down`, a signal, a team that never started, or a clock that stopped.
    fn stop_condition(&self, down: bool) -> Option<End> {
        if down {
            return Some(End::failed("stopped by `orchestrator down`"));
        }
        if transport::termination_requested() {
            return Some(End::failed("interrupted (Ctrl-C / SIGTERM)"));
        }
        let startup_timeout = self.plan.args.startup_timeout();
        match self.obs.first_truth_at {
            None if self.wall_start.elapsed() > startup_timeout => Some(End::failed(format!(
                "the team did not start within {startup_timeout:?} (see {})",
                self.plan.logs_dir().display()
            ))),
            Some(_) if self.obs.last_truth_at.elapsed() > STALLED_CLOCK => Some(End::failed(
                "the world-server stopped advancing the clock for 90 s",
            )),
            _ => None,
        }
    }

    fn show_progress(&mut self) {
        let sim_time_s = self.obs.sim_time_s();
        let real_time_factor = self
            .obs
            .first_truth_at
            .map_or(0.0, |t0| sim_time_s / t0.elapsed().as_secs_f64().max(1e-3));
        self.display.show(&Progress {
            explored: self.obs.explored_now,
            sim_time_s,
            real_time_factor,
            live: self.agents.iter().filter(|a| a.pid.is_some()).count(),
            done: self.agents.iter().filter(|a| a.state() == "done").count(),
            robots: self.agents.len(),
        });
    }

    /// The run ended at tick `k`, which the world was not let past: waits (bounded) until
    /// every agent that was in lockstep (it reported tick `k − 1`, which it sends before
    /// its command, so before the world published `k`) has reported tick `k`, so the last
    /// statuses, shares and fused maps are those of tick `k` however loaded the machine is.
    fn await_final_statuses(&mut self, k: u64) {
        let in_lockstep: Vec<usize> = (0..self.agents.len())
            .filter(|&i| {
                let a = &self.agents[i];
                a.pid.is_some()
                    && a.last_status
                        .is_some_and(|s| s.epoch == a.incarnation && s.tick + 1 >= k)
            })
            .collect();
        let deadline = Instant::now() + FINAL_TICK_WAIT;
        loop {
            self.bus.drain_agents(&mut self.agents);
            let missing: Vec<usize> = in_lockstep
                .iter()
                .copied()
                .filter(|&i| !self.agents[i].reported(k))
                .collect();
            if missing.is_empty() {
                return;
            }
            if Instant::now() >= deadline {
                warn!(tick = k, ?missing, "agents did not report the last tick");
                return;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Stops the world and the team (SIGTERM, then SIGKILL after a grace), books their
    /// resource usage, and applies everything they sent; the bus is closed afterwards.
    fn teardown(mut self) -> Collected {
        if let Some(k) = self.final_tick {
            self.await_final_statuses(k);
        }
        self.bus.shutdown();
        if let Some(r) = self.remote.as_mut() {
            r.stop_agents(&mut self.agents);
        }
        let mut pids: Vec<u32> = self
            .agents
            .iter()
            .filter(|a| !a.remote)
            .filter_map(|a| a.pid)
            .collect();
        if self.world.exit.is_none() {
            pids.push(self.world.pid);
        }
        if let Some(b) = self.remote.as_ref().and_then(|r| r.bridge_pid) {
            pids.push(b);
        }
        for e in procs::stop_all(&pids, STOP_GRACE) {
            if e.pid == self.world.pid {
                self.world.book_exit(&e);
            } else if let Some(a) = self.agents.iter_mut().find(|a| a.pid == Some(e.pid)) {
                a.ended(&e);
            }
        }
        // Final statuses and shares still in flight.
        self.bus.drain_agents(&mut self.agents);
        let dt = self.dt();
        for a in self.agents.iter_mut() {
            a.consume_due(u64::MAX, dt);
        }
        self.bus.report_failures();
        self.note_recoveries();
        let robustness = self.robustness();
        let remote = self.remote.as_ref().map(|r| r.record(&self.plan.run_dir));
        let Supervisor {
            bus,
            agents,
            world,
            obs,
            end,
            wall_start,
            ..
        } = self;
        drop(bus);
        Collected {
            agents,
            world_stats: world.stats,
            robustness,
            obs,
            end: end.unwrap_or_else(|| End::failed("ended")),
            wall_time_s: wall_start.elapsed().as_secs_f64(),
            remote,
        }
    }
}

/// Starts agents `0..n`, first incarnation each (those on joined hosts are started there).
fn spawn_team(
    children: &Children,
    n: usize,
    remote: Option<&RemoteTeam>,
) -> Result<Vec<AgentSlot>> {
    (0..n)
        .map(|i| match remote.filter(|r| r.is_remote(i)) {
            Some(_) => Ok(AgentSlot::remote(i)),
            None => Ok(AgentSlot::new(i, children.spawn_agent(i, 1)?)),
        })
        .collect()
}

/// What the run collected, for the evaluation (DESIGN §7–8).
fn assemble_record(plan: &RunPlan, c: Collected) -> RunRecord {
    let args = &plan.args;
    let checkpoints = plan.checkpoint_dir();
    let agents: Vec<AgentRecord> = c
        .agents
        .into_iter()
        .map(|a| a.into_record(&checkpoints))
        .collect();
    RunRecord {
        robustness: c.robustness,
        run: RunInfo {
            run_id: plan.run_id.clone(),
            world: plan.world_label.clone(),
            robots: plan.robots(),
            seed: args.seed,
            strategy: args.strategy.to_string(),
            localization: args.localization.to_string(),
            mapping: args.mapping.to_string(),
            sim_time_s: c.obs.sim_time_s(),
            wall_time_s: c.wall_time_s,
            finished: c.end.finished,
            end_reason: c.end.reason,
        },
        starts: plan.starts.clone(),
        agents,
        world_server: ProcStats {
            lockstep: crate::evaluation::lockstep::read(
                &plan.logs_dir().join("world-server.jsonl"),
            ),
            ..c.world_stats
        },
        progress: c.obs.progress,
        mapping_time_s: c.obs.mapping_time_s,
        config: serde_json::json!({
            "run_id": plan.run_id,
            "world": plan.world_label,
            "map": args.map.as_ref().map(|p| p.display().to_string()),
            "robots": plan.robots(),
            "starts": plan.starts,
            "seed": args.seed,
            "strategy": args.strategy.to_string(),
            "localization": args.localization.to_string(),
            "mapping": args.mapping.to_string(),
            "max_sim_time_s": args.max_sim_time_s,
            "restart": format!("{:?}", args.restart),
            "max_restarts": args.max_restarts,
            "chaos": args.chaos.as_ref().map(|c| c.to_string()),
            "real_time": args.real_time,
            "sim": plan.sim_cfg,
            "iceoryx2_prefix": plan.bus.prefix,
            "iceoryx2_root": plan.bus.root_path,
            "remote": args.remote,
            "zenoh_listen": args.zenoh_listen,
        }),
        remote: c.remote,
    }
}

/// The last `lines` lines of a text file ("" if unreadable).
fn tail(path: &std::path::Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}
