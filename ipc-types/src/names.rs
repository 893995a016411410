//! Service names, relative to a run's iceoryx2 prefix (DESIGN §2).

/// World → agent i: noisy odometry pose in `odom_i` (fixed size).
pub fn odom(robot: usize) -> String {
    format!("seal/robot/{robot}/odom")
}
/// World → agent i: lidar ranges (slice of f32 with a [`crate::msg::ScanHeader`]).
pub fn scan(robot: usize) -> String {
    format!("seal/robot/{robot}/scan")
}
/// World → agent i: RSSI and link state to every other robot.
pub fn radio(robot: usize) -> String {
    format!("seal/robot/{robot}/radio")
}
/// Event: world → agent i, "tick data is published".
pub fn wake(robot: usize) -> String {
    format!("seal/robot/{robot}/wake")
}
/// Agent i → world: velocity command for a tick, or hello.
pub fn cmd(robot: usize) -> String {
    format!("seal/robot/{robot}/cmd")
}
/// Agent i → every agent and the orchestrator: share envelopes (slice of u8).
pub fn share(robot: usize) -> String {
    format!("seal/robot/{robot}/share")
}
/// Agent i → orchestrator: status.
pub fn status(robot: usize) -> String {
    format!("seal/robot/{robot}/status")
}
/// Agent i → orchestrator: what the agent shows of its mind ([`crate::viz::VizFrame`]), for
/// live views and recordings.
pub fn viz(robot: usize) -> String {
    format!("seal/robot/{robot}/viz")
}
/// Event: agents and orchestrator → world, "I answered a tick".
pub const WORLD_WAKE: &str = "seal/world/wake";
/// World → orchestrator only: ground truth.
pub const TRUTH: &str = "seal/truth";
/// Event: world → orchestrator, "truth for a tick is published".
pub const OBSERVER_WAKE: &str = "seal/observer/wake";
/// Orchestrator → world: tick acknowledgements and supervisor commands.
pub const SUPERVISOR: &str = "seal/supervisor";
/// Request-response: another orchestrator invocation → the running `up`.
pub const CONTROL: &str = "seal/control";
/// issue 17, main host: the bridge → orchestrator, reports of joined hosts (JSON bytes).
pub const REMOTE_REPORT: &str = "seal/remote/report";
/// issue 17, main host: orchestrator → the bridge, orders for joined hosts (JSON bytes).
pub const REMOTE_ORDER: &str = "seal/remote/order";
