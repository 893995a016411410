//! Opening iceoryx2 ports by the contracts of this crate (DESIGN §2).
//!
//! Every process of a run calls these with the run's prefix and root path, so service
//! capacities are identical wherever a service is opened or created, and runs never see
//! each other. Capacities are derived from the team size: shared memory is preallocated per
//! publisher, so they are kept tight, with one spare slot where a restarted agent may meet
//! the not-yet-cleaned ports of its dead predecessor.

use core::fmt::Debug;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::limits::{MAX_BEAMS, MAX_CONTROL_BYTES, MAX_ENVELOPE_BYTES};
use crate::msg::ScanHeader;

pub type Ipc = ipc::Service;
pub type IpcNode = Node<ipc::Service>;
pub type Pub<T> = Publisher<Ipc, T, ()>;
pub type Sub<T> = Subscriber<Ipc, T, ()>;
pub type ScanPub = Publisher<Ipc, [f32], ScanHeader>;
pub type ScanSub = Subscriber<Ipc, [f32], ScanHeader>;
pub type BytesPub = Publisher<Ipc, [u8], ()>;
pub type BytesSub = Subscriber<Ipc, [u8], ()>;

#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("invalid iceoryx2 setting {what} = {value:?}")]
    Setting { what: &'static str, value: String },
    #[error("cannot create the iceoryx2 node {name}: {reason}")]
    Node { name: String, reason: String },
    #[error("cannot open service {service}: {reason}")]
    Service { service: String, reason: String },
    #[error("cannot create a port on {service}: {reason}")]
    Port { service: String, reason: String },
}

/// Where a run's iceoryx2 resources live.
#[derive(Debug, Clone)]
pub struct BusSpec {
    /// File-name prefix of every shared-memory object of the run (e.g. `seal_<run-id>_`).
    pub prefix: String,
    /// Folder for iceoryx2's non-shm files; one per run so teardown can remove it whole.
    pub root_path: String,
    /// Team size, from which capacities are derived.
    pub robots: usize,
}

impl BusSpec {
    pub fn config(&self) -> Result<Config, TransportError> {
        let mut cfg = Config::default();
        cfg.global.prefix =
            FileName::new(self.prefix.as_bytes()).map_err(|_| TransportError::Setting {
                what: "prefix",
                value: self.prefix.clone(),
            })?;
        let mut root = self.root_path.clone();
        if !root.ends_with('/') {
            root.push('/');
        }
        let path = Path::new(root.as_bytes()).map_err(|_| TransportError::Setting {
            what: "root_path",
            value: root.clone(),
        })?;
        cfg.global.set_root_path(&path);
        Ok(cfg)
    }

    /// Creates this process's node. Signal handling is left to the process itself.
    pub fn node(&self, name: &str) -> Result<IpcNode, TransportError> {
        let cfg = self.config()?;
        let node_name = NodeName::new(name).map_err(|_| TransportError::Setting {
            what: "node name",
            value: name.to_string(),
        })?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| TransportError::Node {
                name: name.to_string(),
                reason: format!("{e:?}"),
            })
    }

    fn max_nodes(&self) -> usize {
        2 * self.robots + 6
    }
}

/// Capacities of one publish-subscribe service.
#[derive(Debug, Clone, Copy)]
pub struct Caps {
    pub publishers: usize,
    pub subscribers: usize,
    pub buffer: usize,
}

/// A service between one writer and one reader (sensors, cmd, status, truth, supervisor).
pub fn point_to_point() -> Caps {
    Caps {
        publishers: 2,
        subscribers: 2,
        buffer: 4,
    }
}

/// A share service: read by every other agent and by the orchestrator.
pub fn broadcast(robots: usize) -> Caps {
    Caps {
        publishers: 2,
        subscribers: robots + 2,
        buffer: 4,
    }
}

/// A control channel between the orchestrator and its bridge (joined hosts' reports, the
/// orders for them): one writer, one reader, with room for a burst from every robot. A
/// joined host announces all its agents at once (a `Started` and a meter each, every
/// 2 s); with a buffer of 4 the oldest two of six `Started` were overwritten before the
/// orchestrator read them, every time, and that agent was never seen as running.
pub fn control_channel(robots: usize) -> Caps {
    Caps {
        publishers: 2,
        subscribers: 2,
        buffer: 8 + 4 * robots,
    }
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|_| TransportError::Setting {
        what: "service name",
        value: name.to_string(),
    })
}

fn svc_err(name: &str, e: impl Debug) -> TransportError {
    TransportError::Service {
        service: name.to_string(),
        reason: format!("{e:?}"),
    }
}

fn port_err(name: &str, e: impl Debug) -> TransportError {
    TransportError::Port {
        service: name.to_string(),
        reason: format!("{e:?}"),
    }
}

/// Retries a service open that races with a concurrent dead-node cleanup (NOTES-iceoryx2).
fn retry<T, E: Debug>(mut f: impl FnMut() -> Result<T, E>) -> Result<T, E> {
    const ATTEMPTS: u64 = 20;
    for attempt in 0..ATTEMPTS - 1 {
        match f() {
            Ok(v) => return Ok(v),
            Err(_) => std::thread::sleep(std::time::Duration::from_millis(10 + 10 * attempt)),
        }
    }
    f()
}

/// Opens (or creates) a publish-subscribe service with the run's capacities; every port of
/// a service is created through here, so all processes request identical settings.
macro_rules! pubsub_factory {
    ($spec:expr, $node:expr, $name:expr, $caps:expr, $payload:ty $(, $header:ty)?) => {{
        let caps: Caps = $caps;
        let sn = service_name($name)?;
        retry(|| {
            $node
                .service_builder(&sn)
                .publish_subscribe::<$payload>()
                $(.user_header::<$header>())?
                .max_publishers(caps.publishers)
                .max_subscribers(caps.subscribers)
                .subscriber_max_buffer_size(caps.buffer)
                .history_size(0)
                .max_nodes($spec.max_nodes())
                .open_or_create()
        })
        .map_err(|e| svc_err($name, e))?
    }};
}

pub fn publisher<T: Debug + ZeroCopySend + 'static>(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
    caps: Caps,
) -> Result<Pub<T>, TransportError> {
    pubsub_factory!(spec, node, name, caps, T)
        .publisher_builder()
        .create()
        .map_err(|e| port_err(name, e))
}

pub fn subscriber<T: Debug + ZeroCopySend + 'static>(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
    caps: Caps,
) -> Result<Sub<T>, TransportError> {
    pubsub_factory!(spec, node, name, caps, T)
        .subscriber_builder()
        .buffer_size(caps.buffer)
        .create()
        .map_err(|e| port_err(name, e))
}

pub fn scan_publisher(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
    beams: usize,
) -> Result<ScanPub, TransportError> {
    pubsub_factory!(spec, node, name, point_to_point(), [f32], ScanHeader)
        .publisher_builder()
        .initial_max_slice_len(beams.clamp(1, MAX_BEAMS))
        .allocation_strategy(AllocationStrategy::Static)
        .create()
        .map_err(|e| port_err(name, e))
}

pub fn scan_subscriber(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
) -> Result<ScanSub, TransportError> {
    pubsub_factory!(spec, node, name, point_to_point(), [f32], ScanHeader)
        .subscriber_builder()
        .buffer_size(point_to_point().buffer)
        .create()
        .map_err(|e| port_err(name, e))
}

/// A publisher of byte slices up to `max_len` on a service with capacities `caps`.
fn slice_publisher(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
    caps: Caps,
    max_len: usize,
) -> Result<BytesPub, TransportError> {
    pubsub_factory!(spec, node, name, caps, [u8])
        .publisher_builder()
        .initial_max_slice_len(max_len)
        .allocation_strategy(AllocationStrategy::Static)
        .create()
        .map_err(|e| port_err(name, e))
}

/// A subscriber of byte slices on a service with capacities `caps`.
fn slice_subscriber(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
    caps: Caps,
) -> Result<BytesSub, TransportError> {
    pubsub_factory!(spec, node, name, caps, [u8])
        .subscriber_builder()
        .buffer_size(caps.buffer)
        .create()
        .map_err(|e| port_err(name, e))
}

/// Share-envelope publisher: slices bounded by [`MAX_ENVELOPE_BYTES`].
pub fn bytes_publisher(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
) -> Result<BytesPub, TransportError> {
    slice_publisher(spec, node, name, broadcast(spec.robots), MAX_ENVELOPE_BYTES)
}

pub fn bytes_subscriber(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
) -> Result<BytesSub, TransportError> {
    slice_subscriber(spec, node, name, broadcast(spec.robots))
}

/// Control-channel publisher ([`control_channel`]): slices up to [`MAX_CONTROL_BYTES`].
pub fn control_publisher(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
) -> Result<BytesPub, TransportError> {
    slice_publisher(
        spec,
        node,
        name,
        control_channel(spec.robots),
        MAX_CONTROL_BYTES,
    )
}

pub fn control_subscriber(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
) -> Result<BytesSub, TransportError> {
    slice_subscriber(spec, node, name, control_channel(spec.robots))
}

/// A viz service (agent → orchestrator, [`crate::viz`]): point to point, slices up to
/// [`crate::viz::MAX_VIZ_BYTES`].
pub fn viz_publisher(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
) -> Result<BytesPub, TransportError> {
    slice_publisher(
        spec,
        node,
        name,
        point_to_point(),
        crate::viz::MAX_VIZ_BYTES,
    )
}

/// The orchestrator's end of a viz service.
pub fn viz_subscriber(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
) -> Result<BytesSub, TransportError> {
    slice_subscriber(spec, node, name, point_to_point())
}

fn event_service(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, TransportError> {
    let sn = service_name(name)?;
    let n = spec.max_nodes();
    retry(|| {
        node.service_builder(&sn)
            .event()
            .max_notifiers(n)
            .max_listeners(4)
            .max_nodes(n)
            .open_or_create()
    })
    .map_err(|e| svc_err(name, e))
}

pub fn notifier(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
) -> Result<Notifier<Ipc>, TransportError> {
    event_service(spec, node, name)?
        .notifier_builder()
        .create()
        .map_err(|e| port_err(name, e))
}

pub fn listener(
    spec: &BusSpec,
    node: &IpcNode,
    name: &str,
) -> Result<Listener<Ipc>, TransportError> {
    event_service(spec, node, name)?
        .listener_builder()
        .create()
        .map_err(|e| port_err(name, e))
}

/// Removes the stale resources of every dead node of this run; returns how many were cleaned.
pub fn cleanup_dead_nodes(spec: &BusSpec) -> Result<usize, TransportError> {
    let cfg = spec.config()?;
    let mut cleaned = 0;
    Node::<ipc::Service>::list(&cfg, |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError::Service {
        service: "node list".into(),
        reason: format!("{e:?}"),
    })?;
    Ok(cleaned)
}

static TERMINATION_REQUESTED: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

extern "C" fn on_termination_signal(_sig: libc::c_int) {
    TERMINATION_REQUESTED.store(true, std::sync::atomic::Ordering::SeqCst);
}

/// Installs SIGTERM/SIGINT handlers that only set a flag (iceoryx2's own signal handling is
/// disabled in [`BusSpec::node`]); loops poll [`termination_requested`] between waits.
pub fn install_termination_handler() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(
            libc::SIGTERM,
            on_termination_signal as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
        libc::signal(
            libc::SIGINT,
            on_termination_signal as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
    }
}

pub fn termination_requested() -> bool {
    TERMINATION_REQUESTED.load(std::sync::atomic::Ordering::SeqCst)
}

pub type ControlServer = iceoryx2::port::server::Server<
    Ipc,
    crate::msg::ControlRequest,
    (),
    crate::msg::ControlResponse,
    (),
>;
pub type ControlClient = iceoryx2::port::client::Client<
    Ipc,
    crate::msg::ControlRequest,
    (),
    crate::msg::ControlResponse,
    (),
>;

fn control_service(
    spec: &BusSpec,
    node: &IpcNode,
) -> Result<
    iceoryx2::service::port_factory::request_response::PortFactory<
        Ipc,
        crate::msg::ControlRequest,
        (),
        crate::msg::ControlResponse,
        (),
    >,
    TransportError,
> {
    let name = crate::names::CONTROL;
    let sn = service_name(name)?;
    retry(|| {
        node.service_builder(&sn)
            .request_response::<crate::msg::ControlRequest, crate::msg::ControlResponse>()
            .max_servers(1)
            .max_clients(8)
            .max_active_requests_per_client(2)
            .max_response_buffer_size(2)
            .max_nodes(spec.max_nodes() + 8)
            .open_or_create()
    })
    .map_err(|e| svc_err(name, e))
}

pub fn control_server(spec: &BusSpec, node: &IpcNode) -> Result<ControlServer, TransportError> {
    control_service(spec, node)?
        .server_builder()
        .create()
        .map_err(|e| port_err(crate::names::CONTROL, e))
}

pub fn control_client(spec: &BusSpec, node: &IpcNode) -> Result<ControlClient, TransportError> {
    control_service(spec, node)?
        .client_builder()
        .create()
        .map_err(|e| port_err(crate::names::CONTROL, e))
}

/// Outcome log of a best-effort IPC operation (a notify, a wake-up wait, a send whose loss
/// the protocol tolerates): the first failure is logged as a warning, later ones only
/// counted, so a broken port neither goes unnoticed nor floods the log.
#[derive(Debug)]
pub struct BestEffort {
    what: &'static str,
    failures: u64,
}

impl BestEffort {
    /// `what` names the operation in the warning ("notify the agents", …).
    pub const fn new(what: &'static str) -> Self {
        BestEffort { what, failures: 0 }
    }

    /// Passes `result` through as an `Option`, recording a failure.
    pub fn check<T, E: Debug>(&mut self, result: Result<T, E>) -> Option<T> {
        match result {
            Ok(v) => Some(v),
            Err(e) => {
                if self.failures == 0 {
                    tracing::warn!(
                        "cannot {}: {e:?} (further failures are only counted)",
                        self.what
                    );
                }
                self.failures += 1;
                None
            }
        }
    }

    /// How many times the operation failed.
    pub fn failures(&self) -> u64 {
        self.failures
    }

    /// Logs the failure count, if any (at the end of a run).
    pub fn report(&self) {
        if self.failures > 0 {
            tracing::warn!("{} time(s) could not {}", self.failures, self.what);
        }
    }
}
