//! The supervisor's side of agents on joined hosts (issue 17): their exits become faults
//! and world notices exactly as a local agent's reaping does; the bridge's exit is a link
//! failure, and the bridge is restarted; `kill` of a remote agent goes to its host.

use std::time::Instant;

use ipc_types::msg::{ControlRequest, ControlResponse, CTL_KILL, CTL_RESTART};
use seal_bridge::control::Control;
use tracing::warn;

use super::Supervisor;
use crate::evaluation::record::FaultRecord;
use crate::runtime::remote::RemoteEvent;

impl Supervisor<'_> {
    /// Applies the joined hosts' reports; an agent that ended there is a fault, and the
    /// world is told it is restarting (its host starts the next incarnation) or down.
    pub(super) fn drain_remote(&mut self) {
        let Some(r) = self.remote.as_mut() else {
            return;
        };
        for ev in r.drain(&mut self.agents) {
            let RemoteEvent::Exited {
                robot,
                pid,
                how,
                restart,
            } = ev;
            warn!(robot, pid, restart, "remote agent {how}");
            let tick = self.obs.last_truth.map_or(0, |t| t.tick);
            let a = &mut self.agents[robot];
            let went_down = a.incarnation;
            a.down_since
                .get_or_insert_with(|| (Instant::now(), went_down));
            if a.open_fault.is_none() {
                self.faults.push(FaultRecord {
                    tick,
                    sim_time_s: self.obs.sim_time_s(),
                    target: format!("agent-{robot}"),
                    robot: Some(robot),
                    pid,
                    signal: how,
                    injected: false,
                    at_checkpointed_tick: false,
                    restarted: restart,
                    recovery_wall_s: None,
                });
                a.open_fault = Some(self.faults.len() - 1);
            }
            if restart {
                self.bus.agent_restarting(robot);
            } else {
                self.bus.agent_down(robot);
            }
        }
    }

    /// The bridge ended: a link failure, recorded as a fault; the bridge is restarted and
    /// the joined hosts reconnect to it.
    pub(super) fn reap_bridge(&mut self) {
        let Some(r) = self.remote.as_mut() else {
            return;
        };
        let Some(e) = r.reap_bridge() else {
            return;
        };
        warn!(
            pid = e.pid,
            "link failure: the zenoh bridge {}; restarted ({} restarts)",
            e.describe(),
            r.bridge_restarts
        );
        self.faults.push(FaultRecord {
            tick: self.obs.last_truth.map_or(0, |t| t.tick),
            sim_time_s: self.obs.sim_time_s(),
            target: "bridge".into(),
            robot: None,
            pid: e.pid,
            signal: format!("link failure: bridge {}", e.describe()),
            injected: false,
            at_checkpointed_tick: false,
            restarted: r.bridge_pid.is_some(),
            recovery_wall_s: None,
        });
    }

    /// `kill`/`restart` of an agent on a joined host: the signal is sent there.
    pub(super) fn remote_act(&self, req: &ControlRequest) -> Option<ControlResponse> {
        let r = self.remote.as_ref()?;
        let robot = req.robot as usize;
        if !matches!(req.kind, CTL_KILL | CTL_RESTART) || !r.is_remote(robot) {
            return None;
        }
        let signal = if req.kind == CTL_RESTART {
            libc::SIGTERM
        } else {
            req.signal
        };
        r.order(&Control::Kill { robot, signal });
        let host = r.hosts.get(&robot).cloned().unwrap_or_else(|| "?".into());
        let mut resp = ControlResponse {
            ok: 1,
            ..ControlResponse::default()
        };
        resp.set_message(&format!(
            "signal {signal} sent to agent {robot} on host {host} (restarted there)"
        ));
        Some(resp)
    }
}
