//! One robot's brain (DESIGN §1, §6): a library with a thin `main`.
//!
//! `node` is the iceoryx2 tick loop; `share` the share protocol; `checkpoint` crash-safe
//! state; `mapping`, `exploration`, `planning`, `control` and `brain` the robot's
//! algorithms, reachable from unit tests without spawning anything.

pub mod brain;
pub mod checkpoint;
pub mod control;
pub mod exploration;
pub mod localization;
pub mod mapping;
pub mod node;
pub mod planning;
pub mod share;
