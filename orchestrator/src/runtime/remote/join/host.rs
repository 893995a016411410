//! The joined host's process itself (built with the `remote` feature): placement, its
//! bridge, supervision of its agents and the end of the run.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use clap::Parser;
use ipc_types::cli::RobotAgentCli;
use ipc_types::transport::{self, BusSpec};
use seal_bridge::control::{self, Control, Placement};
use seal_bridge::forward::{Bridge, Side};
use seal_bridge::frame::{self, Kind};
use seal_bridge::link::{self, keys, Endpoints};
use tracing::{info, warn};
use zenoh::Wait;

use crate::runtime::procs;
use crate::runtime::runs;

use super::{host_name, JoinArgs};

/// SIGTERM → SIGKILL grace when stopping the agents.
const STOP_GRACE: Duration = Duration::from_secs(5);
/// Every agent's `Started` is repeated this often (see [`Join::announce`]).
const ANNOUNCE_EVERY: Duration = Duration::from_secs(2);
/// Once the run has started, the main host silent this long ends the join.
const MAIN_SILENT: Duration = Duration::from_secs(120);

/// A key-expression-safe name: letters, digits, `-` and `_`.
fn key_safe(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// One hosted agent across incarnations.
struct Hosted {
    robot: usize,
    pid: Option<u32>,
    incarnation: u32,
    restarts: u32,
    sample: procs::ProcSample,
    cpu_s: f64,
    peak_rss_mb: f64,
}

struct Join {
    domain: String,
    host: String,
    dir: PathBuf,
    bus: BusSpec,
    agent: RobotAgentCli,
    agent_bin: PathBuf,
    max_restarts: u32,
    agents: Vec<Hosted>,
}

/// Runs `join` to the end of the run; the exit code.
pub fn run(args: &JoinArgs) -> Result<i32> {
    transport::install_termination_handler();
    let host = host_name();
    let domain = key_safe(
        &args
            .domain
            .clone()
            .unwrap_or_else(|| format!("{host}-{}", std::process::id())),
    );
    let session = link::open(&Endpoints {
        listen: vec![],
        connect: vec![args.zenoh_connect.clone()],
    })?;
    let (robots, placement) = await_placement(&session, args, &domain, &host)?;
    info!(domain, ?robots, run = placement.run_id, "placed");
    let dir = args
        .dir
        .clone()
        .unwrap_or_else(|| PathBuf::from("seal-join"));
    let prefix = args
        .prefix
        .clone()
        .unwrap_or_else(crate::runtime::plan::fresh_prefix);
    let mut join = Join::prepare(&dir, &domain, &host, &placement, &robots, &prefix)?;
    let bridge = Bridge::start(
        &session,
        Side {
            bus: join.bus.clone(),
            run: placement.run_id.clone(),
            domain: domain.clone(),
            here: robots.clone(),
            main: false,
        },
    )?;
    let result = join.supervise(&bridge);
    join.finish(&bridge);
    // Let the last frames leave before the session closes.
    std::thread::sleep(Duration::from_millis(500));
    let stopped = bridge.stop();
    drop(session);
    let removed = runs::cleanup_iceoryx(&join.bus.prefix, &join.bus.root_path);
    info!(removed, "iceoryx2 resources of this host's domain removed");
    stopped?;
    result
}

/// Sends `Join` every half second until the main host answers this domain.
fn await_placement(
    session: &zenoh::Session,
    args: &JoinArgs,
    domain: &str,
    host: &str,
) -> Result<(Vec<usize>, Placement)> {
    let (tx, rx) = mpsc::channel::<Vec<u8>>();
    let sub = session
        .declare_subscriber(keys::DOWN_ANY)
        .callback(move |s| {
            tx.send(s.payload().to_bytes().into_owned()).ok();
        })
        .wait()
        .map_err(|e| anyhow!("zenoh subscriber: {e}"))?;
    let publisher = session
        .declare_publisher(keys::join(domain))
        .wait()
        .map_err(|e| anyhow!("zenoh publisher: {e}"))?;
    let ask = control::encode(
        &Control::Join {
            domain: domain.to_string(),
            host: host.to_string(),
            robots: args.robots.clone(),
        },
        None,
    );
    let deadline = Instant::now() + Duration::from_secs(args.placement_timeout_s);
    let header = |seq| frame::Header {
        kind: Kind::Control,
        robot: 0,
        seq,
        sent_unix_ns: frame::now_unix_ns(),
    };
    let mut seq = 0;
    while Instant::now() < deadline && !transport::termination_requested() {
        if let Err(e) = publisher.put(frame::encode(&header(seq), &ask)).wait() {
            warn!("join request not sent: {e}");
        }
        seq += 1;
        let until = Instant::now() + Duration::from_millis(500);
        while let Ok(bytes) = rx.recv_timeout(until.saturating_duration_since(Instant::now())) {
            if let Some(found) = placed_for(&bytes, domain) {
                drop(sub);
                return found;
            }
        }
    }
    Err(anyhow!(
        "no main host answered at {} within {} s",
        args.zenoh_connect,
        args.placement_timeout_s
    ))
}

/// The placement in a down frame, if it is addressed to `domain`.
fn placed_for(bytes: &[u8], domain: &str) -> Option<Result<(Vec<usize>, Placement)>> {
    let (h, p) = frame::decode(bytes).ok()?;
    if h.kind != Kind::Control {
        return None;
    }
    match control::decode(p).ok()?.0 {
        Control::Placed {
            domain: d,
            robots,
            placement,
        } if d == domain => Some(if robots.is_empty() {
            Err(anyhow!("the main host has no robots for this host"))
        } else {
            Ok((robots, placement))
        }),
        _ => None,
    }
}

impl Join {
    /// Folders, the sim config and the agent command line of this host.
    fn prepare(
        dir: &Path,
        domain: &str,
        host: &str,
        p: &Placement,
        robots: &[usize],
        prefix: &str,
    ) -> Result<Join> {
        for sub in ["logs", "maps", "checkpoints"] {
            std::fs::create_dir_all(dir.join(sub))
                .with_context(|| format!("cannot create {}", dir.join(sub).display()))?;
        }
        let cfg = dir.join("sim-config.json");
        std::fs::write(&cfg, serde_json::to_vec_pretty(&p.sim_config)?)
            .with_context(|| format!("cannot write {}", cfg.display()))?;
        let bus = BusSpec {
            prefix: prefix.to_string(),
            root_path: format!("/tmp/seal-iox2/{}-{domain}/", p.run_id),
            robots: p.robots,
        };
        let parsed = RobotAgentCli::try_parse_from(
            std::iter::once("robot-agent".to_string()).chain(p.agent_args.iter().cloned()),
        )
        .map_err(|e| anyhow!("the main host's agent command line does not parse: {e}"))?;
        let agent = RobotAgentCli {
            prefix: bus.prefix.clone(),
            root: bus.root_path.clone(),
            checkpoint_dir: Some(dir.join("checkpoints")),
            debug_dir: parsed.debug_dir.as_ref().map(|_| dir.join("maps")),
            config: Some(cfg),
            ..parsed
        };
        Ok(Join {
            domain: domain.to_string(),
            host: host.to_string(),
            dir: dir.to_path_buf(),
            bus,
            agent,
            agent_bin: procs::binary("robot-agent")?,
            max_restarts: p.max_restarts,
            agents: robots
                .iter()
                .map(|&robot| Hosted {
                    robot,
                    pid: None,
                    incarnation: 0,
                    restarts: 0,
                    sample: procs::ProcSample::default(),
                    cpu_s: 0.0,
                    peak_rss_mb: 0.0,
                })
                .collect(),
        })
    }

    fn send(&self, bridge: &Bridge, c: &Control, data: Option<&[u8]>) {
        if !bridge
            .sender
            .send(Kind::Control, 0, &control::encode(c, data))
        {
            warn!("a report to the main host was not sent");
        }
    }

    /// Starts agent `i`'s next incarnation and reports it.
    fn start_agent(&mut self, i: usize, bridge: &Bridge) -> Result<()> {
        let a = &mut self.agents[i];
        a.incarnation += 1;
        let cli = RobotAgentCli {
            robot_id: a.robot,
            incarnation: a.incarnation,
            log_file: Some(
                self.dir
                    .join("logs")
                    .join(format!("robot-agent-{}.jsonl", a.robot)),
            ),
            ..self.agent.clone()
        };
        let stderr = self
            .dir
            .join("logs")
            .join(format!("robot-agent-{}.stderr.log", a.robot));
        let pid = procs::spawn(&self.agent_bin, &cli.to_args(), &stderr)?;
        a.pid = Some(pid);
        info!(
            robot = a.robot,
            pid,
            incarnation = a.incarnation,
            "agent started"
        );
        self.announce(i, bridge);
        Ok(())
    }

    /// Says agent `i`'s current incarnation runs here (`Started`). Sent at its start and
    /// again every [`ANNOUNCE_EVERY`]: a frame put before zenoh has matched this host's
    /// publisher with the main host's subscriber (the first agents' starts, seen with 6
    /// agents on one host) or while the main bridge restarts is lost, and the main host
    /// would never learn that agent's pid and host. The main host takes a repeat as one.
    fn announce(&self, i: usize, bridge: &Bridge) {
        let a = &self.agents[i];
        let Some(pid) = a.pid else {
            return;
        };
        let c = Control::Started {
            robot: a.robot,
            pid,
            incarnation: a.incarnation,
            host: self.host.clone(),
        };
        self.send(bridge, &c, None);
    }

    /// Until `Stop`, SIGTERM, a silent main host or a failed bridge: reap, restart, meter.
    fn supervise(&mut self, bridge: &Bridge) -> Result<i32> {
        for i in 0..self.agents.len() {
            self.start_agent(i, bridge)?;
        }
        let started = Instant::now();
        let mut last_meter = Instant::now();
        let mut last_announce = Instant::now();
        loop {
            if transport::termination_requested() {
                warn!("terminated; stopping this host's agents");
                return Ok(1);
            }
            if bridge.failed() {
                return Err(anyhow!("this host's bridge failed"));
            }
            let heard = bridge
                .meter
                .lock()
                .ok()
                .and_then(|m| m.last_received())
                .unwrap_or(started);
            if heard.elapsed() > MAIN_SILENT {
                return Err(anyhow!(
                    "the main host has been silent for {} s; stopping",
                    MAIN_SILENT.as_secs()
                ));
            }
            while let Ok((_, _, payload)) = bridge.control.try_recv() {
                match control::decode(&payload).map(|(c, _)| c) {
                    Ok(Control::Stop) => return Ok(0),
                    Ok(Control::Kill { robot, signal }) => self.kill(robot, signal),
                    Ok(_) => {}
                    Err(e) => warn!("unreadable control message: {e}; dropped"),
                }
            }
            for i in 0..self.agents.len() {
                self.reap(i, bridge);
            }
            if last_meter.elapsed() >= Duration::from_millis(500) {
                self.meter(bridge, last_meter.elapsed());
                last_meter = Instant::now();
            }
            if last_announce.elapsed() >= ANNOUNCE_EVERY {
                for i in 0..self.agents.len() {
                    self.announce(i, bridge);
                }
                last_announce = Instant::now();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn kill(&self, robot: usize, signal: i32) {
        match self
            .agents
            .iter()
            .find(|a| a.robot == robot)
            .and_then(|a| a.pid)
        {
            Some(pid) => {
                info!(robot, pid, signal, "signal from the main host");
                procs::send_signal(pid, signal);
            }
            None => warn!(robot, "kill for an agent that is not running here"),
        }
    }

    /// Agent `i` ended: report, clean its dead node, restart within the budget.
    fn reap(&mut self, i: usize, bridge: &Bridge) {
        let Some(pid) = self.agents[i].pid else {
            return;
        };
        let Some(e) = procs::try_reap(pid) else {
            return;
        };
        let a = &mut self.agents[i];
        a.pid = None;
        a.cpu_s += e.cpu_s;
        a.peak_rss_mb = a.peak_rss_mb.max(e.peak_rss_mb);
        if let Err(err) = transport::cleanup_dead_nodes(&self.bus) {
            warn!("dead-node cleanup failed: {err}");
        }
        let restart = a.restarts < self.max_restarts;
        warn!(robot = a.robot, pid, restart, "agent {}", e.describe());
        let c = Control::Exited {
            robot: a.robot,
            pid,
            incarnation: a.incarnation,
            how: e.describe(),
            success: e.success(),
            restart,
            cpu_s: e.cpu_s,
            peak_rss_mb: e.peak_rss_mb,
        };
        self.send(bridge, &c, None);
        if restart {
            self.agents[i].restarts += 1;
            if let Err(err) = self.start_agent(i, bridge) {
                warn!("restart failed: {err:#}");
            }
        }
    }

    fn meter(&mut self, bridge: &Bridge, since: Duration) {
        let mut out = Vec::new();
        for a in self.agents.iter_mut() {
            let Some(s) = a.pid.and_then(procs::sample) else {
                continue;
            };
            let cpu = (s.cpu_s - a.sample.cpu_s).max(0.0) / since.as_secs_f64().max(1e-3);
            a.sample = s;
            a.peak_rss_mb = a.peak_rss_mb.max(s.peak_rss_mb);
            out.push(Control::Meter {
                robot: a.robot,
                cpu_percent: cpu * 100.0,
                rss_mb: s.rss_mb,
            });
        }
        for c in &out {
            self.send(bridge, c, None);
        }
    }

    /// Stops the agents, sends their files back, and says each has stopped.
    fn finish(&mut self, bridge: &Bridge) {
        let pids: Vec<u32> = self.agents.iter().filter_map(|a| a.pid).collect();
        // (cpu_s, peak RSS) of each agent's last incarnation, for its `Stopped`.
        let mut last = vec![(0.0, 0.0); self.agents.len()];
        for e in procs::stop_all(&pids, STOP_GRACE) {
            if let Some(i) = self.agents.iter().position(|a| a.pid == Some(e.pid)) {
                let a = &mut self.agents[i];
                a.pid = None;
                a.cpu_s += e.cpu_s;
                a.peak_rss_mb = a.peak_rss_mb.max(e.peak_rss_mb);
                last[i] = (e.cpu_s, e.peak_rss_mb);
            }
        }
        for a in &self.agents {
            let files = [
                self.dir
                    .join("checkpoints")
                    .join(format!("agent-{}.fused", a.robot)),
                self.dir
                    .join("logs")
                    .join(format!("decisions-{}.jsonl", a.robot)),
            ];
            for path in files {
                let Ok(data) = std::fs::read(&path) else {
                    continue;
                };
                let name = path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                self.send(
                    bridge,
                    &Control::File {
                        robot: a.robot,
                        name,
                    },
                    Some(&data),
                );
            }
        }
        // The meter before the last word, so the main host has it when it writes the report.
        if let Ok(snapshot) = bridge.meter.lock().map(|m| m.snapshot()) {
            let snapshot = serde_json::to_value(&snapshot).unwrap_or_default();
            self.send(bridge, &Control::BridgeMeter { snapshot }, None);
        }
        for (a, &(cpu_s, peak_rss_mb)) in self.agents.iter().zip(&last) {
            let c = Control::Stopped {
                robot: a.robot,
                cpu_s,
                peak_rss_mb,
            };
            self.send(bridge, &c, None);
        }
        info!(domain = self.domain, "agents stopped, files sent");
    }
}
