//! The orchestrator: the SEAL swarm's command line (DESIGN §1, §7–9), in three parts.
//!
//! * [`runtime`]: spawn, supervise, observe, meter and tear down a run; the control
//!   clients; running the bench matrix;
//! * [`evaluation`]: metrics, SSIM, the report schema and writers, map images, figures and
//!   the bench's Table I;
//! * [`recording`]: `recording.mcap`, the live Foxglove view and `orchestrator replay`
//!   (issue 16).
//!
//! [`cli`] parses the command line and dispatches. Dependencies go one way only:
//! `cli → runtime → recording → evaluation` (nothing reaches back), and
//! inside each half they form a DAG described in its module docs.

pub mod cli;
pub mod evaluation;
pub mod recording;
pub mod runtime;
