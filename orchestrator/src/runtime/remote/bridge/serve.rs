//! The bridge process itself (built with the `remote` feature): the session, the two
//! forwarding directions, the control traffic and the meter.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use ipc_types::names;
use ipc_types::transport::{self, BusSpec, BytesPub};
use seal_bridge::control::{self, Control, Placement};
use seal_bridge::forward::{Bridge, Side};
use seal_bridge::frame::Kind;
use seal_bridge::link::{self, Endpoints};
use tracing::{info, warn};
use zenoh::Wait;

use super::{joined_meter_path, meter_path, BridgeArgs};

impl BridgeArgs {
    fn bus(&self) -> BusSpec {
        BusSpec {
            prefix: self.prefix.clone(),
            root_path: self.root.clone(),
            robots: self.robots,
        }
    }
}

/// Runs the bridge until SIGTERM.
pub fn run(args: &BridgeArgs) -> Result<i32> {
    transport::install_termination_handler();
    let log = args.run_dir.join("logs").join("bridge-main.jsonl");
    if let Err(e) = ipc_types::logging::init(Some(&log)) {
        eprintln!("orchestrator bridge: cannot open its log file: {e}");
    }
    let placement: Placement = serde_json::from_slice(
        &std::fs::read(&args.placement)
            .with_context(|| format!("cannot read {}", args.placement.display()))?,
    )
    .with_context(|| format!("{} is not a placement", args.placement.display()))?;
    let session = link::open(&Endpoints {
        listen: vec![args.zenoh_listen.clone()],
        connect: vec![],
    })?;
    let bus = args.bus();
    let side = Side {
        bus: bus.clone(),
        run: placement.run_id.clone(),
        domain: "main".into(),
        here: (0..args.robots)
            .filter(|r| !args.remote.contains(r))
            .collect(),
        main: true,
    };
    let bridge = Bridge::start(&session, side)?;
    // Hosts that join before they know the run id ask here.
    let (join_tx, join_rx) = std::sync::mpsc::channel::<(String, Vec<u8>)>();
    let _join_sub = session
        .declare_subscriber(link::keys::JOIN_ALL)
        .callback(move |s| {
            let key = s.key_expr().as_str().to_string();
            join_tx
                .send((key, s.payload().to_bytes().into_owned()))
                .ok();
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh subscriber: {e}"))?;
    let node = bus.node("bridge-ctl-main")?;
    let report = transport::control_publisher(&bus, &node, names::REMOTE_REPORT)?;
    let orders = transport::control_subscriber(&bus, &node, names::REMOTE_ORDER)?;
    info!(listen = args.zenoh_listen, remote = ?args.remote, "bridge up");
    let mut last_meter = Instant::now();
    while !transport::termination_requested() && !bridge.failed() {
        while let Ok((domain, _, payload)) = bridge.control.try_recv() {
            on_control(args, &placement, &bridge, &report, &domain, &payload);
        }
        while let Ok((key, bytes)) = join_rx.try_recv() {
            let domain = key.rsplit('/').next().unwrap_or_default().to_string();
            match seal_bridge::frame::decode(&bytes) {
                Ok((h, payload)) if h.kind == Kind::Control => {
                    on_control(args, &placement, &bridge, &report, &domain, payload)
                }
                _ => warn!(key, "not a join request; dropped"),
            }
        }
        while let Ok(Some(s)) = orders.receive() {
            // `up`'s orders go out as they are.
            bridge.sender.send(Kind::Control, 0, s.payload());
        }
        if last_meter.elapsed() > Duration::from_secs(1) {
            last_meter = Instant::now();
            write_meter(&bridge, &meter_path(&args.run_dir));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    write_meter(&bridge, &meter_path(&args.run_dir));
    let failed = bridge.failed();
    let result = bridge.stop();
    drop(session);
    match result {
        Err(e) => Err(e.context("the bridge failed")),
        Ok(()) if failed => Ok(1),
        Ok(()) => Ok(0),
    }
}

fn write_meter(bridge: &Bridge, path: &Path) {
    let Ok(snap) = bridge.meter.lock().map(|m| m.snapshot()) else {
        return;
    };
    write_json(path, &serde_json::to_value(&snap).unwrap_or_default());
}

/// Writes `v` to `path` atomically (a reader never sees half a file).
pub fn write_json(path: &Path, v: &serde_json::Value) {
    let tmp = path.with_extension("json.tmp");
    let r = serde_json::to_vec_pretty(v)
        .map_err(std::io::Error::other)
        .and_then(|b| std::fs::write(&tmp, b))
        .and_then(|_| std::fs::rename(&tmp, path));
    if let Err(e) = r {
        warn!("cannot write {}: {e}", path.display());
    }
}

fn on_control(
    args: &BridgeArgs,
    placement: &Placement,
    bridge: &Bridge,
    report: &BytesPub,
    domain: &str,
    payload: &[u8],
) {
    let (c, data) = match control::decode(payload) {
        Ok(v) => v,
        Err(e) => {
            warn!(domain, "unreadable control message: {e}; dropped");
            return;
        }
    };
    match c {
        Control::Join {
            domain: d, robots, ..
        } => {
            let robots = robots
                .unwrap_or_else(|| placement.remote.clone())
                .into_iter()
                .filter(|r| placement.remote.contains(r))
                .collect();
            let placed = Control::Placed {
                domain: d,
                robots,
                placement: placement.clone(),
            };
            bridge
                .sender
                .send(Kind::Control, 0, &control::encode(&placed, None));
        }
        Control::File { robot, name } => save_file(args, domain, robot, &name, data),
        Control::BridgeMeter { snapshot } => {
            write_json(&joined_meter_path(&args.run_dir, domain), &snapshot);
            publish(report, payload);
        }
        _ => publish(report, payload),
    }
}

fn publish(report: &BytesPub, payload: &[u8]) {
    let sent = report
        .loan_slice_uninit(payload.len())
        .map(|s| s.write_from_slice(payload).send());
    if !matches!(sent, Ok(Ok(_))) {
        warn!(
            bytes = payload.len(),
            limit = ipc_types::limits::MAX_CONTROL_BYTES,
            "cannot hand a remote report to the orchestrator; dropped"
        );
    }
}

/// A file sent back: the fused map into checkpoints/, the decision log into logs/.
fn save_file(args: &BridgeArgs, domain: &str, robot: usize, name: &str, data: &[u8]) {
    let expected = [
        format!("agent-{robot}.fused"),
        format!("decisions-{robot}.jsonl"),
    ];
    if !control::safe_file_name(name) || !expected.iter().any(|e| e == name) {
        warn!(
            domain,
            robot, name, "refused a file that is not one of the robot's"
        );
        return;
    }
    let dir = if name.ends_with(".fused") {
        "checkpoints"
    } else {
        "logs"
    };
    let path = args.run_dir.join(dir).join(name);
    match std::fs::write(&path, data) {
        Ok(()) => info!(
            domain,
            robot,
            bytes = data.len(),
            "wrote {}",
            path.display()
        ),
        Err(e) => warn!("cannot write {}: {e}", path.display()),
    }
}
