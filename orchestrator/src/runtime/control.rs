//! Client side of the control service: `status`, `kill`, `restart`, `down` talking to a
//! running `up` from another terminal.

use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use ipc_types::msg::{ControlRequest, ControlResponse};
use ipc_types::transport::{self, BusSpec};

use crate::runtime::runs::ActiveRun;
use crate::runtime::serve::state_name;

/// Sends one request to the run's `up` and waits (bounded) for its answer.
pub fn request(run: &ActiveRun, req: ControlRequest) -> Result<ControlResponse> {
    let spec = BusSpec {
        prefix: run.prefix.clone(),
        root_path: run.root_path.clone(),
        robots: run.robots,
    };
    let node = spec.node(&format!("orchestrator-ctl-{}", std::process::id()))?;
    let client = transport::control_client(&spec, &node)?;
    let pending = client
        .send_copy(req)
        .map_err(|e| anyhow::anyhow!("cannot send the control request: {e:?}"))?;
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(r) = pending
            .receive()
            .map_err(|e| anyhow::anyhow!("cannot receive the control response: {e:?}"))?
        {
            return Ok(*r.payload());
        }
        if Instant::now() > deadline {
            bail!("run {} did not answer within 10 s", run.run_id);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

pub fn print_status(run: &ActiveRun, r: &ControlResponse) {
    println!(
        "run {}  ({})\nsim {:.1} s (tick {})  explored {:.1}%  {:.1}x real time  world-server pid {}",
        run.run_id,
        run.run_dir.display(),
        r.sim_time_s,
        r.tick,
        r.explored_fraction * 100.0,
        r.real_time_factor,
        r.world_pid
    );
    println!(
        "{:>5} {:>8} {:>11} {:>8} {:>7} {:>8} {:>10} {:>10} {:>10} {:>9} {:>9} {:<16}",
        "robot",
        "pid",
        "state",
        "restarts",
        "CPU %",
        "RSS MB",
        "in B/s",
        "out B/s",
        "neighbours",
        "pose σ m",
        "pose H",
        "host"
    );
    for a in r.agents() {
        println!(
            "{:>5} {:>8} {:>11} {:>8} {:>7.1} {:>8.1} {:>10.0} {:>10.0} {:>10} {:>9} {:>9} {:<16}",
            a.id,
            if a.pid == 0 {
                "-".to_string()
            } else {
                a.pid.to_string()
            },
            state_name(a.state),
            a.restarts,
            a.cpu_percent,
            a.rss_mb,
            a.bytes_in_per_s,
            a.bytes_out_per_s,
            a.neighbours,
            finite_or_dash(a.pose_sigma_m, 3),
            finite_or_dash(a.pose_entropy, 2),
            a.host()
        );
    }
}

fn finite_or_dash(v: f32, decimals: usize) -> String {
    if v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        "-".to_string()
    }
}

pub fn parse_signal(s: &str) -> Result<i32> {
    match s.to_ascii_uppercase().trim_start_matches("SIG") {
        "KILL" | "9" => Ok(libc::SIGKILL),
        "TERM" | "15" => Ok(libc::SIGTERM),
        other => bail!("unsupported signal {other:?}: use KILL or TERM"),
    }
}

pub fn check(r: &ControlResponse) -> Result<()> {
    if r.ok == 1 {
        Ok(())
    } else {
        Err(anyhow::anyhow!("{}", r.message())).context("the run refused the request")
    }
}
