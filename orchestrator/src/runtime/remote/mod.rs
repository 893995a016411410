//! Agents on other hosts (issue 17). The main host's `up` keeps the world-server and the
//! orchestrator; robots named by `--remote` run on hosts that `orchestrator join` it, each
//! in its own iceoryx2 domain, behind a bridge per domain that forwards the run's
//! services over zenoh ([`seal_bridge`]).
//!
//! * [`bridge`]: `orchestrator bridge`, the main host's end (a child of `up`);
//! * [`join`]: `orchestrator join`, a joined host's end and the supervisor of its agents;
//! * [`RemoteTeam`] (here): what `up` does about them — write the placement, run and
//!   restart the bridge, turn the joined hosts' reports into the agents' slots (pids,
//!   incarnations, exits, /proc readings), send orders, and at the end stop them and wait
//!   for their files.

pub mod bridge;
pub mod join;

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use ipc_types::names;
use ipc_types::transport::{self, BytesPub, BytesSub};
use seal_bridge::control::{self, Control, Placement};
use tracing::{info, warn};

use crate::evaluation::record::RemoteRecord;
use crate::runtime::agents::AgentSlot;
use crate::runtime::children::Children;
use crate::runtime::plan::RunPlan;
use crate::runtime::procs::{self, Exit};

use self::bridge::BridgeArgs;

/// How long teardown waits for the joined hosts to stop their agents and send files.
const STOP_WAIT: Duration = Duration::from_secs(20);

/// The error of `up --remote`, `join` and `bridge` in a binary built without zenoh.
pub fn not_built() -> anyhow::Error {
    anyhow::anyhow!(
        "built without the `remote` feature; build with `cargo build --release --features remote`"
    )
}

/// What a joined host reported that the supervisor acts on.
#[derive(Debug)]
pub enum RemoteEvent {
    /// An agent incarnation ended on its host (`restart`: the host starts the next one).
    Exited {
        robot: usize,
        pid: u32,
        how: String,
        restart: bool,
    },
}

/// The bridge process and the remote agents' bookkeeping.
pub struct RemoteTeam {
    pub robots: Vec<usize>,
    pub bridge_pid: Option<u32>,
    bridge_args: BridgeArgs,
    stderr: PathBuf,
    report: BytesSub,
    order: BytesPub,
    _node: transport::IpcNode,
    /// Host of each remote robot (from its `Started`).
    pub hosts: BTreeMap<usize, String>,
    stopped: BTreeSet<usize>,
    pub bridge_restarts: u32,
    /// Reports that did not parse, dropped.
    pub unreadable: u64,
}

impl RemoteTeam {
    /// With `--remote`: writes the placement, opens the report/order services, starts the
    /// bridge. None without remote robots.
    pub fn start(plan: &RunPlan, children: &Children) -> Result<Option<RemoteTeam>> {
        let args = &plan.args;
        if args.remote.is_empty() {
            return Ok(None);
        }
        let listen = args
            .zenoh_listen
            .clone()
            .context("--remote needs --zenoh-listen tcp/HOST:PORT")?;
        let placement = Placement {
            run_id: plan.run_id.clone(),
            robots: plan.robots(),
            remote: args.remote.clone(),
            agent_args: children
                .agent_cli(0, 1)
                .to_args()
                .into_iter()
                .map(|a| a.to_string_lossy().into_owned())
                .collect(),
            sim_config: serde_json::to_value(plan.sim_cfg)?,
            max_restarts: args.max_restarts,
        };
        let placement_path = plan.run_dir.join("placement.json");
        std::fs::write(&placement_path, serde_json::to_vec_pretty(&placement)?)
            .with_context(|| format!("cannot write {}", placement_path.display()))?;
        let node = plan.bus.node("orchestrator-remote")?;
        let report = transport::control_subscriber(&plan.bus, &node, names::REMOTE_REPORT)?;
        let order = transport::control_publisher(&plan.bus, &node, names::REMOTE_ORDER)?;
        let mut team = RemoteTeam {
            robots: args.remote.clone(),
            bridge_pid: None,
            bridge_args: BridgeArgs {
                prefix: plan.bus.prefix.clone(),
                root: plan.bus.root_path.clone(),
                robots: plan.robots(),
                remote: args.remote.clone(),
                zenoh_listen: listen,
                placement: placement_path,
                run_dir: plan.run_dir.clone(),
            },
            stderr: plan.logs_dir().join("bridge.stderr.log"),
            report,
            order,
            _node: node,
            hosts: BTreeMap::new(),
            stopped: BTreeSet::new(),
            bridge_restarts: 0,
            unreadable: 0,
        };
        team.spawn_bridge()?;
        Ok(Some(team))
    }

    fn spawn_bridge(&mut self) -> Result<()> {
        let exe = std::env::current_exe().context("cannot locate the orchestrator executable")?;
        let mut a: Vec<std::ffi::OsString> = vec!["bridge".into()];
        a.extend(self.bridge_args.to_args());
        let pid = procs::spawn(&exe, &a, &self.stderr)?;
        info!(
            pid,
            listen = self.bridge_args.zenoh_listen,
            "bridge started"
        );
        self.bridge_pid = Some(pid);
        Ok(())
    }

    pub fn is_remote(&self, robot: usize) -> bool {
        self.robots.contains(&robot)
    }

    /// The bridge process ended: it is restarted (a link failure is recorded by the
    /// caller). Returns the exit.
    pub fn reap_bridge(&mut self) -> Option<Exit> {
        let e = procs::try_reap(self.bridge_pid?)?;
        self.bridge_pid = None;
        self.bridge_restarts += 1;
        let bus = transport::BusSpec {
            prefix: self.bridge_args.prefix.clone(),
            root_path: self.bridge_args.root.clone(),
            robots: self.bridge_args.robots,
        };
        // The dead bridge's ports would hold slots its successor needs.
        if let Err(err) = transport::cleanup_dead_nodes(&bus) {
            warn!("dead-node cleanup after the bridge failed: {err}");
        }
        if let Err(err) = self.spawn_bridge() {
            warn!("bridge restart failed: {err:#}");
        }
        Some(e)
    }

    /// Sends an order to the joined hosts (through the bridge).
    pub fn order(&self, c: &Control) {
        let p = control::encode(c, None);
        let sent = self
            .order
            .loan_slice_uninit(p.len())
            .map(|s| s.write_from_slice(&p).send());
        if !matches!(sent, Ok(Ok(_))) {
            warn!("cannot hand an order for the joined hosts to the bridge");
        }
    }

    /// Applies every waiting report to the agents' slots; returns what the supervisor
    /// must act on.
    pub fn drain(&mut self, agents: &mut [AgentSlot]) -> Vec<RemoteEvent> {
        let mut events = Vec::new();
        while let Ok(Some(s)) = self.report.receive() {
            match control::decode(s.payload()) {
                Ok((c, _)) => self.apply(c, agents, &mut events),
                Err(_) => self.unreadable += 1,
            }
        }
        events
    }

    fn apply(&mut self, c: Control, agents: &mut [AgentSlot], events: &mut Vec<RemoteEvent>) {
        let slot = |agents: &mut [AgentSlot], r: usize| -> Option<usize> {
            (r < agents.len() && self.robots.contains(&r)).then_some(r)
        };
        match c {
            Control::Started {
                robot,
                pid,
                incarnation,
                host,
            } => {
                let Some(i) = slot(agents, robot) else { return };
                let a = &mut agents[i];
                // The joined host repeats `Started` (a first one may be lost on the hop):
                // a repeat, or one of an older incarnation, changes nothing.
                if incarnation < a.incarnation
                    || (incarnation == a.incarnation && a.pids.contains(&pid))
                {
                    return;
                }
                a.pid = Some(pid);
                a.pids.push(pid);
                a.restart_at = None;
                if incarnation > a.incarnation {
                    // Incarnations after the first are restarts; the slot starts at 0
                    // (nothing started yet), so the first `Started` is not one.
                    a.restarts += incarnation - a.incarnation.max(1);
                    a.incarnation = incarnation;
                }
                info!(robot, pid, incarnation, host, "remote agent started");
                a.host = Some(host.clone());
                self.hosts.insert(robot, host);
            }
            Control::Exited {
                robot,
                pid,
                how,
                restart,
                cpu_s,
                peak_rss_mb,
                ..
            } => {
                let Some(i) = slot(agents, robot) else { return };
                agents[i].ended(&Exit {
                    pid,
                    code: None,
                    signal: None,
                    cpu_s,
                    peak_rss_mb,
                });
                if restart {
                    // The joined host restarts it; `Started` clears this.
                    agents[i].restart_at = Some(Instant::now() + Duration::from_secs(86_400));
                }
                events.push(RemoteEvent::Exited {
                    robot,
                    pid,
                    how,
                    restart,
                });
            }
            Control::Meter {
                robot,
                cpu_percent,
                rss_mb,
            } => {
                let Some(i) = slot(agents, robot) else { return };
                let a = &mut agents[i];
                a.cpu_percent = cpu_percent;
                a.live_sample.rss_mb = rss_mb;
                a.peak_rss_mb = a.peak_rss_mb.max(rss_mb);
            }
            Control::Stopped {
                robot,
                cpu_s,
                peak_rss_mb,
            } => {
                // Once per robot: a repeated `Stopped` must not count its CPU twice.
                let first = self.stopped.insert(robot);
                if let Some(i) = slot(agents, robot).filter(|_| first) {
                    let a = &mut agents[i];
                    a.done_cpu_s += cpu_s.max(0.0);
                    a.peak_rss_mb = a.peak_rss_mb.max(peak_rss_mb);
                }
            }
            _ => {}
        }
    }

    /// Stops the remote agents (their hosts send the fused maps and decision logs first)
    /// and waits, bounded, until every one has stopped.
    pub fn stop_agents(&mut self, agents: &mut [AgentSlot]) {
        self.order(&Control::Stop);
        let deadline = Instant::now() + STOP_WAIT;
        let mut last_order = Instant::now();
        while Instant::now() < deadline {
            // Events after Stop are the agents' graceful exits: nothing to restart.
            drop(self.drain(agents));
            if self.robots.iter().all(|r| self.stopped.contains(r)) {
                info!("remote agents stopped");
                for &r in &self.robots {
                    if let Some(a) = agents.get_mut(r) {
                        a.pid = None;
                    }
                }
                return;
            }
            if last_order.elapsed() > Duration::from_secs(2) {
                // The bridge may have been restarting: say it again.
                self.order(&Control::Stop);
                last_order = Instant::now();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let missing: Vec<usize> = self
            .robots
            .iter()
            .copied()
            .filter(|r| !self.stopped.contains(r))
            .collect();
        warn!(
            ?missing,
            "remote agents did not confirm their stop within {STOP_WAIT:?}"
        );
        for r in missing {
            if let Some(a) = agents.get_mut(r) {
                a.pid = None;
            }
        }
    }

    /// What report.json says about the hop: hosts, bridge restarts, every bridge's meter
    /// (the main host's, then each joined host's, from their `logs/bridge-*.json`).
    pub fn record(&self, run_dir: &std::path::Path) -> RemoteRecord {
        let read = |p: &std::path::Path| -> Option<serde_json::Value> {
            serde_json::from_slice(&std::fs::read(p).ok()?).ok()
        };
        let mut bridges: Vec<serde_json::Value> =
            read(&bridge::meter_path(run_dir)).into_iter().collect();
        if let Ok(rd) = std::fs::read_dir(run_dir.join("logs")) {
            let mut joined: Vec<PathBuf> = rd
                .flatten()
                .map(|e| e.path())
                .filter(|p| {
                    let n = p.file_name().map(|n| n.to_string_lossy().into_owned());
                    n.is_some_and(|n| {
                        n.starts_with("bridge-") && n.ends_with(".json") && n != "bridge-main.json"
                    })
                })
                .collect();
            joined.sort();
            bridges.extend(joined.iter().filter_map(|p| read(p)));
        }
        RemoteRecord {
            hosts: self
                .hosts
                .iter()
                .map(|(r, h)| (r.to_string(), h.clone()))
                .collect(),
            bridge_restarts: self.bridge_restarts,
            bridges,
        }
    }
}
