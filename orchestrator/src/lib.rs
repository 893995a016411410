//! The orchestrator: the SEAL swarm's command line (DESIGN §1, §7–9), in two halves.
//!
//! * [`runtime`]: spawn, supervise, observe, meter and tear down a run; the control
//!   clients; running the bench matrix;
//! * [`evaluation`]: metrics, SSIM, the report schema and writers, map images, figures and
//!   the bench's Table I.
//!
//! [`cli`] parses the command line and dispatches. Dependencies go one way only:
//! `cli → runtime → evaluation` (the evaluation never reaches back into the runtime), and
//! inside each half they form a DAG described in its module docs.

pub mod cli;
pub mod evaluation;
pub mod runtime;
