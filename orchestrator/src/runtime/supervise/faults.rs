//! Faults of a run (issue 14): injecting `--chaos` faults at their ticks, restarting a
//! world-server that ended from its checkpoint, noticing when the victims are back, and the
//! run's [`RobustnessRecord`].

use std::time::{Duration, Instant};

use ipc_types::transport;
use tracing::{info, warn};

use super::{tail, Supervisor, WorldProc};
use crate::evaluation::record::{AgentRobustness, FaultRecord, RobustnessRecord};
use crate::runtime::chaos::{signal_label, Target};
use crate::runtime::observe::End;
use crate::runtime::procs::{self, Exit};

/// Beyond the agents' answer timeout, how long a fault waits for the world's checkpoint of
/// its tick before it is injected anyway (then not at a reproducible point).
const CHECKPOINT_WAIT_SLACK: Duration = Duration::from_secs(10);

impl WorldProc {
    /// Books a reaped world-server's resource usage (summed CPU, maximum peak RSS).
    pub(super) fn book_exit(&mut self, e: &Exit) {
        self.stats.cpu_s = Some(self.stats.cpu_s.unwrap_or(0.0) + e.cpu_s);
        let peak = e.peak_rss_mb.max(self.sample.peak_rss_mb);
        self.stats.peak_rss_mb = Some(self.stats.peak_rss_mb.map_or(peak, |p| p.max(peak)));
        self.sample = procs::ProcSample::default();
    }
}

impl Supervisor<'_> {
    /// Injects the `--chaos` faults due at tick `k` (whose truth was just observed and not
    /// yet acknowledged). Returns true when the world-server was hit: tick `k` then stays
    /// unacknowledged and the restarted world resumes from its checkpoint of `k`.
    pub(super) fn inject_faults(&mut self, k: u64) -> bool {
        let Some(due) = self.chaos.as_mut().map(|c| c.due(k)) else {
            return false;
        };
        if due.is_empty() {
            return false;
        }
        let checkpointed = self.wait_world_checkpoint(k);
        let sim_time_s = self.obs.sim_time_s();
        let mut world_hit = false;
        for p in due {
            let mut fault = FaultRecord {
                tick: k,
                sim_time_s,
                target: String::new(),
                robot: None,
                pid: 0,
                signal: signal_label(p.signal),
                injected: true,
                at_checkpointed_tick: checkpointed,
                restarted: false,
                recovery_wall_s: None,
            };
            match p.target {
                Target::World => {
                    fault.target = "world-server".into();
                    fault.pid = self.world.pid;
                    procs::send_signal(self.world.pid, p.signal);
                    self.faults.push(fault);
                    self.world.chaos_kill = Some(self.faults.len() - 1);
                    world_hit = true;
                }
                Target::Agent(i) => {
                    let a = &mut self.agents[i];
                    fault.target = format!("agent-{i}");
                    fault.robot = Some(i);
                    let Some(pid) = a.pid.filter(|_| a.is_running()) else {
                        fault.signal = format!("{} (not sent: agent down)", fault.signal);
                        self.faults.push(fault);
                        continue;
                    };
                    fault.pid = pid;
                    // Before the signal, so the world holds tick k + 1 for the new incarnation
                    // (its command of tick k is in). Past the budget the hold stays until the
                    // run ends on the reap: the run stops at tick k on every replay.
                    a.chaos_kill = true;
                    self.bus.agent_restarting(i);
                    procs::send_signal(pid, p.signal);
                    a.down_since = Some((Instant::now(), a.incarnation));
                    self.faults.push(fault);
                    a.open_fault = Some(self.faults.len() - 1);
                }
            }
            info!(tick = k, fault = ?self.faults.last(), "chaos: fault injected");
        }
        world_hit
    }

    /// Waits (bounded) until the world has checkpointed tick `k`, which it does once every
    /// live agent has answered `k`. False on timeout.
    fn wait_world_checkpoint(&self, k: u64) -> bool {
        let Some(path) = self.children.world_checkpoint() else {
            return false;
        };
        let bound =
            Duration::from_millis(self.plan.sim_cfg.clock.agent_timeout_ms) + CHECKPOINT_WAIT_SLACK;
        let deadline = Instant::now() + bound;
        loop {
            if world_server::checkpoint::peek_tick(path).is_some_and(|t| t >= k) {
                return true;
            }
            if Instant::now() >= deadline || self.world.exit.is_some() {
                warn!(
                    tick = k,
                    "the world did not checkpoint tick {k} within {bound:?}; fault injected anyway"
                );
                return false;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// A world-server that ended is restarted from its checkpoint (it steps the
    /// checkpointed tick with the recorded commands and goes on with the next); without a
    /// checkpoint, or past `--max-restarts`, the run ends. True when the run ended.
    pub(super) fn reap_world(&mut self) -> bool {
        if self.world.exit.is_some() {
            return false;
        }
        let Some(e) = procs::try_reap(self.world.pid) else {
            return false;
        };
        self.world.book_exit(&e);
        self.world.exit = Some(e);
        let fault = match self.world.chaos_kill.take() {
            Some(f) => f,
            None => {
                warn!(pid = e.pid, "world-server {}", e.describe());
                self.faults.push(FaultRecord {
                    tick: self.obs.last_truth.map_or(0, |t| t.tick),
                    sim_time_s: self.obs.sim_time_s(),
                    target: "world-server".into(),
                    robot: None,
                    pid: e.pid,
                    signal: e.describe(),
                    injected: false,
                    at_checkpointed_tick: false,
                    restarted: false,
                    recovery_wall_s: None,
                });
                self.faults.len() - 1
            }
        };
        let max_restarts = self.plan.args.max_restarts;
        let checkpoint_tick = self
            .children
            .world_checkpoint()
            .and_then(world_server::checkpoint::peek_tick);
        let why = if self.world.restarts >= max_restarts {
            Some(format!(
                "restart budget exhausted: the world-server {} after {} restarts \
                 (--max-restarts {max_restarts})",
                e.describe(),
                self.world.restarts
            ))
        } else if checkpoint_tick.is_none() {
            let stderr = tail(&self.children.world_stderr(), 5);
            Some(format!(
                "world-server {} before its first checkpoint{}",
                e.describe(),
                if stderr.is_empty() {
                    String::new()
                } else {
                    format!(": {stderr}")
                }
            ))
        } else {
            None
        };
        if let Some(why) = why {
            self.end = Some(End::failed(why));
            return true;
        }
        match transport::cleanup_dead_nodes(&self.plan.bus) {
            Ok(c) => info!(
                cleaned = c,
                "dead iceoryx2 nodes of the world-server cleaned"
            ),
            Err(e) => warn!("dead-node cleanup failed: {e}"),
        }
        match self.children.spawn_world(true) {
            Ok(pid) => {
                let resume = checkpoint_tick.unwrap_or(0);
                info!(
                    pid,
                    checkpoint_tick = resume,
                    "world-server restarted from its checkpoint"
                );
                self.world.pid = pid;
                self.world.stats.pids.push(pid);
                self.world.exit = None;
                self.world.restarts += 1;
                self.world.resumed_at_ticks.push(resume);
                self.world.down_since = Some((Instant::now(), Some(fault)));
                self.faults[fault].restarted = true;
                false
            }
            Err(err) => {
                self.end = Some(End::failed(format!(
                    "world-server {}, and its restart failed: {err:#}",
                    e.describe()
                )));
                true
            }
        }
    }

    /// At the first truth (of tick `k`) of a restarted world-server: closes its downtime
    /// and tells it what its checkpoint cannot know — which agents are down or restarting,
    /// and which answered `k` already (a world killed at a random moment may have published
    /// `k` before it died; they ignore the repeated tick, and would be waited for in vain).
    pub(super) fn world_is_back(&mut self, k: u64) {
        let Some((since, fault)) = self.world.down_since.take() else {
            return;
        };
        let s = since.elapsed().as_secs_f64();
        self.world.downtime_wall_s += s;
        if let Some(f) = fault.and_then(|f| self.faults.get_mut(f)) {
            f.recovery_wall_s = Some(s);
        }
        for a in &self.agents {
            match (a.pid, a.restart_at) {
                (None, Some(_)) => self.bus.agent_restarting(a.id),
                (None, None) => self.bus.agent_down(a.id),
                _ if a.reported(k) => self.bus.agent_answered(a.id, k),
                _ => {}
            }
        }
    }

    /// Closes the downtime of every agent whose new incarnation has reported.
    pub(super) fn note_recoveries(&mut self) {
        for a in self.agents.iter_mut() {
            if let Some((fault, s)) = a.note_recovery() {
                if let Some(f) = fault.and_then(|f| self.faults.get_mut(f)) {
                    f.recovery_wall_s = Some(s);
                }
                info!(robot = a.id, wall_s = s, "agent back");
            }
        }
    }

    /// The run's faults, restarts, downtime and the orchestrator's byte meter.
    pub(super) fn robustness(&self) -> RobustnessRecord {
        let truth = self.obs.last_truth;
        RobustnessRecord {
            chaos: self.plan.args.chaos.as_ref().map(|c| c.to_string()),
            max_restarts: self.plan.args.max_restarts,
            faults: self.faults.clone(),
            agents: self
                .agents
                .iter()
                .map(|a| AgentRobustness {
                    id: a.id,
                    restarts: a.restarts,
                    downtime_wall_s: a.downtime_wall_s
                        + a.down_since.map_or(0.0, |(t, _)| t.elapsed().as_secs_f64()),
                    ticks_uncommanded: truth
                        .and_then(|t| t.robots().get(a.id).map(|r| r.ticks_uncommanded))
                        .unwrap_or(0),
                    restart_budget_exhausted: a.budget_exhausted,
                    bytes_published: a.bytes_published,
                })
                .collect(),
            world_restarts: self.world.restarts,
            world_downtime_wall_s: self.world.downtime_wall_s,
            world_resumed_at_ticks: self.world.resumed_at_ticks.clone(),
        }
    }
}
