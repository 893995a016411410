//! What the supervisor knows of each agent: its process(es), restart state, the statuses and
//! share envelopes it sent (applied in tick order, DESIGN §3), metering, and the
//! [`AgentRecord`] the evaluation gets at the end.

use std::collections::VecDeque;
use std::path::Path;
use std::time::{Duration, Instant};

use ipc_types::envelope;
use ipc_types::msg::{AgentState, StatusMsg};
use ipc_types::tiledelta::Inserted;
use ipc_types::tiles::{composite_version, TileStore};
use ipc_types::Pose2;
use tracing::warn;

use crate::evaluation::record::{AgentRecord, ProcStats, Stamped};
use crate::runtime::procs::{self, Exit};

/// One robot's agent across its incarnations.
pub struct AgentSlot {
    pub id: usize,
    pub pid: Option<u32>,
    pub incarnation: u32,
    pub restarts: u32,
    pub restart_at: Option<Instant>,
    /// Restart regardless of policy when it exits (from `orchestrator restart`).
    pub force_restart: bool,
    /// Killed by `--chaos`: restarted at once, regardless of policy.
    pub chaos_kill: bool,
    /// Since when no incarnation of it is running and has reported (a fault or an exit),
    /// and the incarnation that went down: a later one's first status ends the downtime.
    pub down_since: Option<(Instant, u32)>,
    /// Wall seconds it was down, summed over its faults.
    pub downtime_wall_s: f64,
    /// The fault (index into the run's fault list) it is down from.
    pub open_fault: Option<usize>,
    /// Its restart budget ran out.
    pub budget_exhausted: bool,
    /// Bytes of every envelope the orchestrator received on its share service.
    pub bytes_published: u64,
    /// Totals of finished incarnations.
    pub done_cpu_s: f64,
    pub peak_rss_mb: f64,
    /// Largest `RssAnon` sampled ([`procs::ProcSample::anon_rss_mb`]).
    pub peak_anon_mb: f64,
    pub pids: Vec<u32>,
    pub live_sample: procs::ProcSample,
    /// Byte counters of finished incarnations, and the last status of the current one.
    base_sent: u64,
    base_received: u64,
    base_rejected: u64,
    max_envelope: u64,
    cur_epoch: u32,
    pub last_status: Option<StatusMsg>,
    pub pending_status: VecDeque<StatusMsg>,
    pub pending_shares: Vec<(u64, Vec<u8>)>,
    // Rates for `status`.
    rate_mark: Option<(Instant, u64, u64)>,
    pub bytes_in_per_s: f64,
    pub bytes_out_per_s: f64,
    pub cpu_percent: f64,
    pub record: AgentRecord,
    /// Statuses on its service that no incarnation of it sent (wrong id, a stranger's pid,
    /// an unknown state, a non-finite pose), dropped: (count, the first reason).
    pub statuses_rejected: (u64, Option<&'static str>),
    /// Messages on its share service whose envelope header did not parse, dropped.
    pub shares_unparsed: u64,
    /// Delta tiles of this agent its map mirror could not apply (no base).
    pub tiles_unapplied: u64,
    /// issue 17: runs on a joined host; its pids are that host's, its process is started,
    /// reaped and metered there (reported through the bridge).
    pub remote: bool,
    /// The joined host it runs on (None: this host).
    pub host: Option<String>,
}

impl AgentSlot {
    /// The first incarnation of agent `id`, started as `pid`.
    pub fn new(id: usize, pid: u32) -> AgentSlot {
        AgentSlot {
            id,
            pid: Some(pid),
            incarnation: 1,
            restarts: 0,
            restart_at: None,
            force_restart: false,
            chaos_kill: false,
            down_since: None,
            downtime_wall_s: 0.0,
            open_fault: None,
            budget_exhausted: false,
            bytes_published: 0,
            done_cpu_s: 0.0,
            peak_rss_mb: 0.0,
            peak_anon_mb: 0.0,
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
                id,
                ..AgentRecord::default()
            },
            statuses_rejected: (0, None),
            shares_unparsed: 0,
            tiles_unapplied: 0,
            remote: false,
            host: None,
        }
    }

    /// Agent `id` on a joined host, not started yet (its host reports when it is).
    pub fn remote(id: usize) -> AgentSlot {
        let mut a = AgentSlot::new(id, 0);
        a.pid = None;
        a.pids.clear();
        a.incarnation = 0;
        a.remote = true;
        // "restarting" (not "dead") until its host starts it.
        a.restart_at = Some(Instant::now() + Duration::from_secs(86_400));
        a
    }

    pub fn bytes_sent(&self) -> u64 {
        self.base_sent + self.last_status.map_or(0, |s| s.bytes_sent)
    }

    pub fn bytes_received(&self) -> u64 {
        self.base_received + self.last_status.map_or(0, |s| s.bytes_received)
    }

    /// "starting", "exploring", "done", "stopping", "restarting" or "dead".
    pub fn state(&self) -> &'static str {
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

    /// The current incarnation is alive and reports itself done.
    pub fn is_done(&self) -> bool {
        self.pid.is_some()
            && self.restart_at.is_none()
            && self
                .last_status
                .is_some_and(|s| s.epoch == self.incarnation && s.state == AgentState::Done as u32)
    }

    /// Why `s`, read on this agent's status service, is not a status of any incarnation
    /// of it (None: it is). Statuses are not authenticated; this keeps out what another
    /// process on the bus publishes there by mistake or malice without forging a pid.
    pub fn status_rejection(&self, s: &StatusMsg) -> Option<&'static str> {
        if s.robot_id as usize != self.id {
            Some("another robot's id")
        } else if !self.pids.contains(&s.pid) {
            Some("the pid of no incarnation of this agent")
        } else if AgentState::from_u32(s.state).is_none() {
            Some("an unknown state")
        } else if !(s.x_m.is_finite() && s.y_m.is_finite() && s.yaw_rad.is_finite()) {
            Some("a non-finite pose")
        } else if s.neighbours as usize > s.neighbour.len() {
            Some("more neighbour entries than the message holds")
        } else {
            None
        }
    }

    /// Queues a status read on this agent's service, or drops and counts it.
    pub fn admit_status(&mut self, s: StatusMsg) {
        match self.status_rejection(&s) {
            None => self.pending_status.push_back(s),
            Some(why) => {
                if self.statuses_rejected.0 == 0 {
                    tracing::warn!(
                        "agent {}: dropped a status on its service from pid {} ({why}); \
                         further ones are counted in report.json",
                        self.id,
                        s.pid
                    );
                }
                self.statuses_rejected.0 += 1;
                self.statuses_rejected.1.get_or_insert(why);
            }
        }
    }

    /// The current incarnation has reported tick `tick` (or a later one).
    pub fn reported(&self, tick: u64) -> bool {
        let current = |s: &StatusMsg| s.epoch == self.incarnation && s.tick >= tick;
        self.pending_status.iter().any(current) || self.last_status.as_ref().is_some_and(current)
    }

    /// Running and will not be restarted: chaos may hit it.
    pub fn is_running(&self) -> bool {
        self.pid.is_some() && self.restart_at.is_none()
    }

    /// If it was down and its current incarnation has reported: closes the downtime and
    /// returns (the fault it came back from, the wall seconds it took).
    pub fn note_recovery(&mut self) -> Option<(Option<usize>, f64)> {
        let (since, went_down) = self.down_since?;
        if self.pid.is_none() || self.incarnation <= went_down || !self.reported(0) {
            return None;
        }
        let s = since.elapsed().as_secs_f64();
        self.downtime_wall_s += s;
        self.down_since = None;
        Some((self.open_fault.take(), s))
    }

    /// Books a reaped process's resource usage; the slot has no live process afterwards.
    pub fn ended(&mut self, e: &Exit) {
        self.done_cpu_s += e.cpu_s;
        self.peak_rss_mb = self.peak_rss_mb.max(e.peak_rss_mb);
        self.pid = None;
    }

    /// Applies the statuses and share envelopes stamped before tick `k`: the estimate
    /// trajectory, byte counters (summed over incarnations) and the map mirror.
    pub fn consume_due(&mut self, k: u64, dt: f64) {
        while self.pending_status.front().is_some_and(|s| s.tick < k) {
            let Some(s) = self.pending_status.pop_front() else {
                break;
            };
            if s.epoch != self.cur_epoch {
                // A new incarnation: its counters start again at zero.
                if let Some(prev) = self.last_status {
                    self.base_sent += prev.bytes_sent;
                    self.base_received += prev.bytes_received;
                    self.base_rejected += prev.envelopes_rejected;
                }
                self.cur_epoch = s.epoch;
            }
            self.max_envelope = self.max_envelope.max(s.max_envelope_bytes);
            let pose = Pose2::new(s.x_m, s.y_m, s.yaw_rad);
            if pose.is_finite() {
                self.record.estimate_odom.push(Stamped {
                    sim_time_s: s.tick as f64 * dt,
                    pose,
                });
            }
            self.last_status = Some(s);
        }
        if self.pending_shares.iter().any(|(t, _)| *t < k) {
            self.pending_shares.sort_by_key(|(t, _)| *t);
            let split = self.pending_shares.partition_point(|(t, _)| *t < k);
            let due: Vec<(u64, Vec<u8>)> = self.pending_shares.drain(..split).collect();
            for (_, bytes) in due {
                if let Ok((h, body)) = envelope::decode(&bytes) {
                    for mut t in body.tiles {
                        t.version = composite_version(h.epoch, t.version);
                        if self.record.map.insert_checked(&t) == Inserted::BaseMissing {
                            self.tiles_unapplied += 1;
                        }
                    }
                }
            }
        }
    }

    /// Samples the live process (CPU %, RSS) and the byte rates for `status`; `dt_wall` is
    /// the wall time since the previous sample.
    pub fn meter(&mut self, dt_wall: Duration) {
        if let Some(pid) = self.pid.filter(|_| !self.remote) {
            if let Some(s) = procs::sample(pid) {
                let prev_cpu = self.live_sample.cpu_s;
                self.live_sample = s;
                self.peak_rss_mb = self.peak_rss_mb.max(s.peak_rss_mb);
                self.peak_anon_mb = self.peak_anon_mb.max(s.anon_rss_mb);
                self.cpu_percent = ((s.cpu_s - prev_cpu).max(0.0) / dt_wall.as_secs_f64()) * 100.0;
            }
        }
        let now = Instant::now();
        let (sent, recv) = (self.bytes_sent(), self.bytes_received());
        if let Some((t0, s0, r0)) = self.rate_mark {
            let el = now.duration_since(t0).as_secs_f64().max(1e-3);
            self.bytes_out_per_s = (sent.saturating_sub(s0)) as f64 / el;
            self.bytes_in_per_s = (recv.saturating_sub(r0)) as f64 / el;
        }
        self.rate_mark = Some((now, sent, recv));
    }

    /// The agent's record at the end of the run, with its final fused map read from the
    /// checkpoint folder.
    pub fn into_record(self, checkpoint_dir: &Path) -> AgentRecord {
        let sent = self.bytes_sent();
        let received = self.bytes_received();
        // The state the agent itself last reported (teardown stopped every process).
        let state = self
            .last_status
            .and_then(|s| AgentState::from_u32(s.state))
            .map_or("never reported", |s| s.as_str())
            .to_string();
        let rejected = self.base_rejected + self.last_status.map_or(0, |s| s.envelopes_rejected);
        let fused_map = read_fused_map(checkpoint_dir, self.id);
        let mut r = self.record;
        r.fused_map = fused_map;
        r.proc = ProcStats {
            pids: self.pids,
            peak_rss_mb: (self.peak_rss_mb > 0.0).then_some(self.peak_rss_mb),
            peak_anon_rss_mb: (self.peak_anon_mb > 0.0).then_some(self.peak_anon_mb),
            cpu_s: Some(self.done_cpu_s),
            lockstep: None,
        };
        r.restarts = self.restarts;
        r.bytes_sent = sent;
        r.bytes_received = received;
        r.max_envelope_bytes = self.max_envelope;
        r.envelopes_rejected = rejected;
        r.statuses_rejected = self.statuses_rejected.0;
        r.share_messages_unparsed = self.shares_unparsed;
        r.map_tiles_unapplied = self.tiles_unapplied;
        r.final_state = state;
        r
    }
}

/// The final fused map an agent left at its graceful stop (see robot-agent's node).
fn read_fused_map(dir: &Path, robot: usize) -> Option<TileStore> {
    let path = dir.join(format!("agent-{robot}.fused"));
    let bytes = std::fs::read(&path).ok()?;
    match ipc_types::tilefile::decode(&bytes) {
        Ok((id, _, tiles)) if id as usize == robot => {
            let mut store = TileStore::default();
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
