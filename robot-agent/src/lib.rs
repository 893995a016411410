//! One robot's brain (DESIGN §1, §6): a library with a thin `main`.
//!
//! `agent` is one robot's whole tick as a pure step (no IPC); `node` the iceoryx2 loop
//! around it; `share` the share protocol; `checkpoint` crash-safe state; `mapping`,
//! `localization`, `exploration`, `planning`, `control` and `brain` the robot's algorithms,
//! reachable from unit tests without spawning anything.

pub mod agent;
pub mod brain;
pub mod checkpoint;
pub mod control;
pub mod exploration;
pub mod localization;
pub mod mapping;
pub mod node;
pub mod planning;
pub mod profile;
pub mod scratch;
pub mod share;
pub mod timing;
