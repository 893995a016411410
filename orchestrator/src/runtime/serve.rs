//! The running `up`'s side of the control service: answering `status`, `kill`, `restart`
//! and `down` from other terminals ([`super::control`] is the client side).

use std::time::Instant;

use ipc_types::config::MAX_ROBOTS;
use ipc_types::msg::{
    AgentRow, ControlRequest, ControlResponse, TruthMsg, CTL_DOWN, CTL_KILL, CTL_RESTART,
    CTL_STATUS,
};
use tracing::info;

use crate::runtime::agents::AgentSlot;
use crate::runtime::procs;

/// [`AgentRow::state`] codes and their names.
const STATES: [(u32, &str); 6] = [
    (0, "starting"),
    (1, "exploring"),
    (2, "done"),
    (3, "stopping"),
    (10, "restarting"),
    (11, "dead"),
];

/// Name of an [`AgentRow::state`] code (unknown codes read as "dead").
pub fn state_name(code: u32) -> &'static str {
    STATES
        .iter()
        .find(|(c, _)| *c == code)
        .map_or("dead", |(_, n)| n)
}

/// [`AgentRow::state`] code of an [`AgentSlot::state`] name.
fn state_code(name: &str) -> u32 {
    STATES
        .iter()
        .find(|(_, n)| *n == name)
        .map_or(11, |(c, _)| *c)
}

/// The run as a status answer shows it.
pub struct RunView<'a> {
    pub agents: &'a [AgentSlot],
    pub truth: Option<&'a TruthMsg>,
    pub explored: f64,
    pub wall_start: Instant,
    pub world_pid: u32,
}

/// Acts on one request; returns the answer (without the status part) and whether the run
/// was asked to come down.
pub fn act(req: &ControlRequest, agents: &mut [AgentSlot]) -> (ControlResponse, bool) {
    let n = agents.len();
    let mut resp = ControlResponse::default();
    let mut down = false;
    match req.kind {
        CTL_STATUS => resp.ok = 1,
        CTL_KILL | CTL_RESTART => match agents.get_mut(req.robot as usize) {
            Some(a) => signal_agent(req, a, &mut resp),
            None => resp.set_message(&format!(
                "no robot {} (the team has {n}: 0..{})",
                req.robot,
                n.saturating_sub(1)
            )),
        },
        CTL_DOWN => {
            resp.ok = 1;
            resp.set_message("tearing the team down");
            down = true;
        }
        other => resp.set_message(&format!("unknown control request {other}")),
    }
    (resp, down)
}

/// `kill` (SIGKILL, or SIGTERM if asked) or `restart` (SIGTERM, then restarted whatever the
/// policy) of one agent.
fn signal_agent(req: &ControlRequest, a: &mut AgentSlot, resp: &mut ControlResponse) {
    let Some(pid) = a.pid else {
        resp.set_message(&format!("robot {} has no live agent", a.id));
        return;
    };
    let sig = if req.kind == CTL_RESTART {
        a.force_restart = true;
        libc::SIGTERM
    } else if req.signal == libc::SIGTERM {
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

/// Fills the status part of an answer: clock, progress and one row per agent.
pub fn fill_status(resp: &mut ControlResponse, run: &RunView) {
    resp.tick = run.truth.map_or(0, |t| t.tick);
    resp.sim_time_s = run.truth.map_or(0.0, |t| t.sim_time_s);
    resp.explored_fraction = run.explored;
    resp.real_time_factor = resp.sim_time_s / run.wall_start.elapsed().as_secs_f64().max(1e-3);
    resp.world_pid = run.world_pid;
    resp.agents = run.agents.len().min(MAX_ROBOTS) as u32;
    let here = crate::runtime::remote::join::host_name();
    for (row, a) in resp.agent.iter_mut().zip(run.agents) {
        *row = AgentRow {
            id: a.id as u32,
            pid: a.pid.unwrap_or(0),
            state: state_code(a.state()),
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
            host: [0; ipc_types::msg::AGENT_HOST_LEN],
        };
        row.set_host(a.host.as_deref().unwrap_or(&here));
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn state_codes_round_trip() {
        for (code, name) in STATES {
            assert_eq!(state_name(code), name);
            assert_eq!(state_code(name), code);
        }
        assert_eq!(state_name(99), "dead");
        assert_eq!(state_code("never heard of"), 11);
    }

    #[test]
    fn requests_for_missing_robots_are_refused() {
        let mut agents = vec![AgentSlot::new(0, u32::MAX)];
        agents[0].pid = None;
        let req = |kind, robot| ControlRequest {
            kind,
            robot,
            signal: 0,
            _pad: 0,
        };
        let (r, down) = act(&req(CTL_KILL, 5), &mut agents);
        assert!(r.ok == 0 && !down && r.message().contains("no robot 5"));
        let (r, _) = act(&req(CTL_RESTART, 0), &mut agents);
        assert!(r.ok == 0 && r.message().contains("no live agent"));
        let (r, down) = act(&req(CTL_DOWN, 0), &mut agents);
        assert!(r.ok == 1 && down);
        let (r, _) = act(&req(77, 0), &mut agents);
        assert!(r.ok == 0 && r.message().contains("unknown"));
    }
}
