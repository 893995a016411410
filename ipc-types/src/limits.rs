//! Hard bounds that size the fixed-size messages and the preallocated shared memory
//! (DESIGN §2). Also re-exported by [`crate::config`]; apart so that [`crate::msg`] and
//! [`crate::config`] do not depend on each other.

/// Hard bound on the team size (sizes fixed-size messages such as [`crate::msg::TruthMsg`]).
pub const MAX_ROBOTS: usize = 64;
/// Hard bound on lidar beams per scan (sizes the scan slice publisher).
pub const MAX_BEAMS: usize = 4096;
/// Hard bound on one share envelope, header included.
pub const MAX_ENVELOPE_BYTES: usize = 256 * 1024;
/// Hard bound on one control message between the orchestrator and its bridge (a joined
/// host's report or an order; JSON of a few hundred bytes, a bridge meter a few kB).
pub const MAX_CONTROL_BYTES: usize = 64 * 1024;
