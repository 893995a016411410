//! The orchestrator: the SEAL swarm's command line (DESIGN §1, §7–9).

pub mod eval;
pub mod record;
pub mod report;
