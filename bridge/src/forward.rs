//! The two directions of one bridge, each on its own thread with its own iceoryx2 node
//! (ports are `!Send`):
//!
//! * **outbound** (iceoryx2 → zenoh): what leaves this domain, read in the reverse of the
//!   order its writers publish it and sent in their order, so a frame never overtakes one
//!   written before it (an agent writes share, viz, status, then cmd; the world writes
//!   sensors only after every share of the previous tick was written);
//! * **inbound** (zenoh → iceoryx2): frames from the other side, published in arrival
//!   order on the same services the local processes use, with the same wake-ups.
//!
//! On the main host (world-server and orchestrator here) the bridge sends the sensors and
//! wake-ups of remote robots and the local agents' shares; it publishes the remote agents'
//! commands (then wakes the world), shares, statuses and viz frames. On a joined host it
//! does the reverse for the agents it hosts. Radio delivery is not decided here: every
//! share crosses, and the receiving agent keeps only those its radio message (from the
//! world) says were delivered, exactly as on one host.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, Result};
use iceoryx2::prelude::*;
use ipc_types::limits::MAX_BEAMS;
use ipc_types::msg::{CmdMsg, OdomMsg, RadioMsg, StatusMsg};
use ipc_types::names;
use ipc_types::transport::{self, BusSpec, BytesPub, BytesSub, Pub, ScanPub, ScanSub, Sub};
use tracing::warn;
use zenoh::Wait;

use crate::frame::{self, Header, Kind};
use crate::meter::Meter;
use crate::wire;

/// Which side of the hop a bridge is on.
#[derive(Debug, Clone)]
pub struct Side {
    pub bus: BusSpec,
    /// The run id (part of every key expression).
    pub run: String,
    /// This domain's name on the hop (`main` on the main host).
    pub domain: String,
    /// Robots whose agents run in this domain.
    pub here: Vec<usize>,
    /// The world-server and orchestrator run in this domain.
    pub main: bool,
}

impl Side {
    fn robots(&self) -> usize {
        self.bus.robots
    }
    fn away(&self) -> Vec<usize> {
        (0..self.robots())
            .filter(|r| !self.here.contains(r))
            .collect()
    }
    fn out_key(&self) -> String {
        if self.main {
            crate::link::keys::down(&self.run)
        } else {
            crate::link::keys::up(&self.run, &self.domain)
        }
    }
    fn in_key(&self) -> String {
        if self.main {
            crate::link::keys::up_all(&self.run)
        } else {
            crate::link::keys::down(&self.run)
        }
    }
}

/// The sending end: one publisher, one sequence, frames in the order they are put.
pub struct Sender {
    inner: Mutex<(zenoh::pubsub::Publisher<'static>, u64)>,
    meter: Arc<Mutex<Meter>>,
}

impl Sender {
    /// Sends one frame; false if zenoh refused it (counted by the caller's log).
    pub fn send(&self, kind: Kind, robot: usize, payload: &[u8]) -> bool {
        let Ok(mut g) = self.inner.lock() else {
            return false;
        };
        let h = Header {
            kind,
            robot: robot as u16,
            seq: g.1,
            sent_unix_ns: frame::now_unix_ns(),
        };
        let bytes = frame::encode(&h, payload);
        let n = bytes.len();
        let ok = g.0.put(bytes).wait().is_ok();
        if ok {
            g.1 += 1;
            if let Ok(mut m) = self.meter.lock() {
                m.sent(kind, n);
            }
        }
        ok
    }
}

/// A received control frame: (sending domain, robot field, JSON-and-data payload).
pub type ControlIn = (String, usize, Vec<u8>);

/// A running bridge: its two threads, its meter, control frames for its owner.
pub struct Bridge {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<Result<()>>>,
    pub meter: Arc<Mutex<Meter>>,
    pub sender: Arc<Sender>,
    pub control: mpsc::Receiver<ControlIn>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl Bridge {
    /// Declares the key expressions on `session` and starts both directions.
    pub fn start(session: &zenoh::Session, side: Side) -> Result<Bridge> {
        let meter = Arc::new(Mutex::new(Meter::new(&side.domain)));
        let publisher = session
            .declare_publisher(side.out_key())
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(|e| anyhow!("zenoh publisher {}: {e}", side.out_key()))?;
        let sender = Arc::new(Sender {
            inner: Mutex::new((publisher, 0)),
            meter: meter.clone(),
        });
        let (frames_tx, frames_rx) = mpsc::channel::<(String, Vec<u8>)>();
        let subscriber = session
            .declare_subscriber(side.in_key())
            .callback(move |s| {
                let from = s.key_expr().as_str().to_string();
                // The receiving thread is gone only while the bridge shuts down.
                frames_tx
                    .send((from, s.payload().to_bytes().into_owned()))
                    .ok();
            })
            .wait()
            .map_err(|e| anyhow!("zenoh subscriber {}: {e}", side.in_key()))?;
        let stop = Arc::new(AtomicBool::new(false));
        let (control_tx, control_rx) = mpsc::channel();
        let out = {
            let (side, stop, sender) = (side.clone(), stop.clone(), sender.clone());
            std::thread::Builder::new()
                .name("bridge-out".into())
                .spawn(move || outbound(&side, &stop, &sender))?
        };
        let inb = {
            let (side, stop, meter, sender) =
                (side.clone(), stop.clone(), meter.clone(), sender.clone());
            std::thread::Builder::new()
                .name("bridge-in".into())
                .spawn(move || inbound(&side, &stop, &frames_rx, &meter, &control_tx, &sender))?
        };
        Ok(Bridge {
            stop,
            threads: vec![out, inb],
            meter,
            sender,
            control: control_rx,
            _subscriber: subscriber,
        })
    }

    /// A thread ended (with its error) before it was asked to stop.
    pub fn failed(&self) -> bool {
        self.threads.iter().any(|t| t.is_finished())
    }

    /// Stops both threads; the first error either ended with.
    pub fn stop(self) -> Result<()> {
        self.stop.store(true, Ordering::SeqCst);
        let mut first = Ok(());
        for t in self.threads {
            let r = t.join().map_err(|_| anyhow!("a bridge thread panicked"))?;
            if first.is_ok() {
                first = r;
            }
        }
        first
    }
}

/// What the main host reads for one remote robot.
struct WorldOut {
    robot: usize,
    odom: Sub<OdomMsg>,
    scan: ScanSub,
    radio: Sub<RadioMsg>,
    wake: iceoryx2::port::listener::Listener<transport::Ipc>,
}

/// What a joined host reads from one of its agents.
struct AgentOut {
    robot: usize,
    cmd: Sub<CmdMsg>,
    status: Sub<StatusMsg>,
    viz: BytesSub,
    share: BytesSub,
}

fn send_or_warn(sender: &Sender, kind: Kind, robot: usize, payload: &[u8], warned: &mut bool) {
    if !sender.send(kind, robot, payload) && !std::mem::replace(warned, true) {
        warn!(
            "zenoh refused a {} frame; further refusals are not logged",
            kind.name()
        );
    }
}

fn outbound(side: &Side, stop: &AtomicBool, sender: &Sender) -> Result<()> {
    let node = side.bus.node(&format!("bridge-out-{}", side.domain))?;
    if side.main {
        outbound_main(side, &node, stop, sender)
    } else {
        outbound_joined(side, &node, stop, sender)
    }
}

fn outbound_main(
    side: &Side,
    node: &transport::IpcNode,
    stop: &AtomicBool,
    sender: &Sender,
) -> Result<()> {
    let bus = &side.bus;
    let p2p = transport::point_to_point;
    let mut world = Vec::new();
    for r in side.away() {
        world.push(WorldOut {
            robot: r,
            odom: transport::subscriber(bus, node, &names::odom(r), p2p())?,
            scan: transport::scan_subscriber(bus, node, &names::scan(r))?,
            radio: transport::subscriber(bus, node, &names::radio(r), p2p())?,
            wake: transport::listener(bus, node, &names::wake(r))?,
        });
    }
    let shares: Vec<(usize, BytesSub)> = side
        .here
        .iter()
        .map(|&j| Ok((j, transport::bytes_subscriber(bus, node, &names::share(j))?)))
        .collect::<Result<_>>()?;
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("waitset: {e:?}"))?;
    let _guards = world
        .iter()
        .map(|w| waitset.attach_notification(&w.wake))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| anyhow!("waitset attach: {e:?}"))?;
    let mut warned = false;
    let mut buf: Vec<(Kind, usize, Vec<u8>)> = Vec::new();
    while !stop.load(Ordering::SeqCst) {
        if world.is_empty() {
            std::thread::sleep(Duration::from_millis(5));
        } else if let Err(e) = waitset.wait_and_process_once_with_timeout(
            |_| CallbackProgression::Continue,
            Duration::from_millis(20),
        ) {
            warn!("bridge wait failed: {e:?}");
            std::thread::sleep(Duration::from_millis(5));
        }
        buf.clear();
        // Sensors first: any sensor read here was published after every share of the
        // previous tick, so the share drain below sees those shares.
        for w in &world {
            let mut woke = false;
            if w.wake.try_wait(|_| woke = true).is_err() {
                woke = true;
            }
            let before = buf.len();
            while let Ok(Some(s)) = w.odom.receive() {
                buf.push((Kind::Odom, w.robot, wire::bytes_of(s.payload()).to_vec()));
            }
            while let Ok(Some(s)) = w.scan.receive() {
                buf.push((
                    Kind::Scan,
                    w.robot,
                    wire::scan_bytes(s.user_header(), s.payload()),
                ));
            }
            while let Ok(Some(s)) = w.radio.receive() {
                buf.push((Kind::Radio, w.robot, wire::bytes_of(s.payload()).to_vec()));
            }
            if woke || buf.len() > before {
                buf.push((Kind::Wake, w.robot, Vec::new()));
            }
        }
        for (j, sub) in &shares {
            while let Ok(Some(s)) = sub.receive() {
                send_or_warn(sender, Kind::Share, *j, s.payload(), &mut warned);
            }
        }
        for (kind, robot, payload) in &buf {
            send_or_warn(sender, *kind, *robot, payload, &mut warned);
        }
    }
    Ok(())
}

fn outbound_joined(
    side: &Side,
    node: &transport::IpcNode,
    stop: &AtomicBool,
    sender: &Sender,
) -> Result<()> {
    let bus = &side.bus;
    let p2p = transport::point_to_point;
    let agents: Vec<AgentOut> = side
        .here
        .iter()
        .map(|&r| {
            Ok(AgentOut {
                robot: r,
                cmd: transport::subscriber(bus, node, &names::cmd(r), p2p())?,
                status: transport::subscriber(bus, node, &names::status(r), p2p())?,
                viz: transport::viz_subscriber(bus, node, &names::viz(r))?,
                share: transport::bytes_subscriber(bus, node, &names::share(r))?,
            })
        })
        .collect::<Result<_>>()?;
    let world_wake = transport::listener(bus, node, names::WORLD_WAKE)?;
    let mut warned = false;
    while !stop.load(Ordering::SeqCst) {
        if let Err(e) = world_wake.timed_wait(|_| {}, Duration::from_millis(20)) {
            warn!("bridge wait failed: {e:?}");
            std::thread::sleep(Duration::from_millis(5));
        }
        for a in &agents {
            // Read in the reverse of the agent's publishing order, send in its order.
            let (mut cmd, mut status, mut viz, mut share) = (vec![], vec![], vec![], vec![]);
            while let Ok(Some(s)) = a.cmd.receive() {
                cmd.push(wire::bytes_of(s.payload()).to_vec());
            }
            while let Ok(Some(s)) = a.status.receive() {
                status.push(wire::bytes_of(s.payload()).to_vec());
            }
            while let Ok(Some(s)) = a.viz.receive() {
                viz.push(s.payload().to_vec());
            }
            while let Ok(Some(s)) = a.share.receive() {
                share.push(s.payload().to_vec());
            }
            for (kind, list) in [
                (Kind::Share, share),
                (Kind::Viz, viz),
                (Kind::Status, status),
                (Kind::Cmd, cmd),
            ] {
                for payload in list {
                    send_or_warn(sender, kind, a.robot, &payload, &mut warned);
                }
            }
        }
    }
    Ok(())
}

/// Where inbound frames go in this domain.
// One value per bridge process, built once: the variants' size difference costs nothing.
#[allow(clippy::large_enum_variant)]
enum InPorts {
    /// Main host: the remote agents' services.
    Main {
        cmd: Vec<(usize, Pub<CmdMsg>)>,
        status: Vec<(usize, Pub<StatusMsg>)>,
        viz: Vec<(usize, BytesPub)>,
        share: Vec<(usize, BytesPub)>,
        world_wake: iceoryx2::port::notifier::Notifier<transport::Ipc>,
    },
    /// Joined host: the world's services for its agents, the other agents' shares.
    Joined {
        odom: Vec<(usize, Pub<OdomMsg>)>,
        scan: Vec<(usize, ScanPub)>,
        radio: Vec<(usize, Pub<RadioMsg>)>,
        wake: Vec<(usize, iceoryx2::port::notifier::Notifier<transport::Ipc>)>,
        share: Vec<(usize, BytesPub)>,
    },
}

fn for_each<T>(
    robots: &[usize],
    mut f: impl FnMut(usize) -> Result<T, transport::TransportError>,
) -> Result<Vec<(usize, T)>> {
    robots.iter().map(|&r| Ok((r, f(r)?))).collect()
}

fn port<T>(list: &[(usize, T)], robot: usize) -> Option<&T> {
    list.iter().find(|(r, _)| *r == robot).map(|(_, p)| p)
}

impl InPorts {
    fn open(side: &Side, node: &transport::IpcNode) -> Result<InPorts> {
        let bus = &side.bus;
        let p2p = transport::point_to_point;
        let away = side.away();
        Ok(if side.main {
            InPorts::Main {
                cmd: for_each(&away, |r| {
                    transport::publisher(bus, node, &names::cmd(r), p2p())
                })?,
                status: for_each(&away, |r| {
                    transport::publisher(bus, node, &names::status(r), p2p())
                })?,
                viz: for_each(&away, |r| {
                    transport::viz_publisher(bus, node, &names::viz(r))
                })?,
                share: for_each(&away, |r| {
                    transport::bytes_publisher(bus, node, &names::share(r))
                })?,
                world_wake: transport::notifier(bus, node, names::WORLD_WAKE)?,
            }
        } else {
            let here = &side.here;
            InPorts::Joined {
                odom: for_each(here, |r| {
                    transport::publisher(bus, node, &names::odom(r), p2p())
                })?,
                scan: for_each(here, |r| {
                    transport::scan_publisher(bus, node, &names::scan(r), MAX_BEAMS)
                })?,
                radio: for_each(here, |r| {
                    transport::publisher(bus, node, &names::radio(r), p2p())
                })?,
                wake: for_each(here, |r| transport::notifier(bus, node, &names::wake(r)))?,
                share: for_each(&away, |r| {
                    transport::bytes_publisher(bus, node, &names::share(r))
                })?,
            }
        })
    }

    /// Publishes one data frame; false if this domain does not take it.
    fn publish(&self, kind: Kind, robot: usize, p: &[u8]) -> bool {
        match self {
            InPorts::Main {
                cmd,
                status,
                viz,
                share,
                world_wake,
            } => match kind {
                Kind::Cmd => fixed(port(cmd, robot), p) && world_wake.notify().is_ok(),
                Kind::Status => fixed(port(status, robot), p),
                Kind::Viz => bytes(port(viz, robot), p),
                Kind::Share => bytes(port(share, robot), p),
                _ => false,
            },
            InPorts::Joined {
                odom,
                scan,
                radio,
                wake,
                share,
            } => match kind {
                Kind::Odom => fixed(port(odom, robot), p),
                Kind::Radio => fixed(port(radio, robot), p),
                Kind::Scan => match (port(scan, robot), wire::scan_from(p)) {
                    (Some(publisher), Some((h, ranges))) => send_scan(publisher, &h, &ranges),
                    _ => false,
                },
                Kind::Wake => port(wake, robot).is_some_and(|n| n.notify().is_ok()),
                // A share of one of this domain's own agents coming back: not taken.
                Kind::Share => bytes(port(share, robot), p),
                _ => false,
            },
        }
    }
}

fn fixed<T: wire::Plain + core::fmt::Debug + ZeroCopySend>(
    publisher: Option<&Pub<T>>,
    p: &[u8],
) -> bool {
    match (publisher, wire::from_bytes::<T>(p)) {
        (Some(publisher), Some(v)) => publisher.send_copy(v).is_ok(),
        _ => false,
    }
}

fn bytes(publisher: Option<&BytesPub>, p: &[u8]) -> bool {
    let Some(publisher) = publisher else {
        return false;
    };
    match publisher.loan_slice_uninit(p.len()) {
        Ok(s) => s.write_from_slice(p).send().is_ok(),
        Err(_) => false,
    }
}

fn send_scan(publisher: &ScanPub, h: &ipc_types::msg::ScanHeader, ranges: &[f32]) -> bool {
    match publisher.loan_slice_uninit(ranges.len()) {
        Ok(mut s) => {
            *s.user_header_mut() = *h;
            s.write_from_slice(ranges).send().is_ok()
        }
        Err(_) => false,
    }
}

/// The domain name in an inbound key (`…/up/<domain>`, or `main` for the down key).
fn sender_domain(key: &str) -> String {
    match key.rsplit_once("/up/") {
        Some((_, d)) => d.to_string(),
        None => "main".to_string(),
    }
}

fn inbound(
    side: &Side,
    stop: &AtomicBool,
    frames: &mpsc::Receiver<(String, Vec<u8>)>,
    meter: &Mutex<Meter>,
    control: &mpsc::Sender<ControlIn>,
    sender: &Sender,
) -> Result<()> {
    let node = side.bus.node(&format!("bridge-in-{}", side.domain))?;
    let ports = InPorts::open(side, &node)?;
    let mut domains: Vec<String> = Vec::new();
    let mut refused_logged = false;
    while !stop.load(Ordering::SeqCst) {
        let (key, bytes) = match frames.recv_timeout(Duration::from_millis(50)) {
            Ok(f) => f,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        };
        let now = frame::now_unix_ns();
        let from = sender_domain(&key);
        let Ok((h, payload)) = frame::decode(&bytes) else {
            if let Ok(mut m) = meter.lock() {
                m.refused();
            }
            continue;
        };
        if let Ok(mut m) = meter.lock() {
            m.received(&from, &h, bytes.len(), now);
        }
        let robot = h.robot as usize;
        if h.kind == Kind::Control {
            control.send((from, robot, payload.to_vec())).ok();
            continue;
        }
        // A joined host's own robots' shares come back only when the main host relays.
        let own_share = !side.main && h.kind == Kind::Share && side.here.contains(&robot);
        if !own_share && !ports.publish(h.kind, robot, payload) {
            if !std::mem::replace(&mut refused_logged, true) {
                warn!(
                    kind = h.kind.name(),
                    robot, "frame not taken by this domain; counted"
                );
            }
            if let Ok(mut m) = meter.lock() {
                m.refused();
            }
        }
        if side.main && h.kind == Kind::Share {
            // With two or more joined hosts, their agents hear each other through here;
            // relayed before the agent's command is published, so before the next tick.
            if !domains.contains(&from) {
                domains.push(from.clone());
            }
            if domains.len() > 1 {
                sender.send(Kind::Share, robot, payload);
            }
        }
    }
    Ok(())
}
