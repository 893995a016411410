//! The orchestrator: the SEAL swarm's command line (DESIGN §1, §7–9).
//!
//! `up` spawns and supervises a run, `control` talks to a running `up`, `procs` meters and
//! signals OS processes, `runs` keeps the registry of active runs, `eval` computes the
//! metrics of DESIGN §7 and `report` writes the run directory of DESIGN §8.

pub mod bench;
pub mod control;
pub mod eval;
pub mod figures;
pub mod plots;
pub mod procs;
pub mod record;
pub mod report;
pub mod runs;
pub mod ssim;
pub mod up;
