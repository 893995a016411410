//! The runtime side of the orchestrator: everything that starts, watches and stops
//! processes. It depends on [`crate::evaluation`] (to record a run and write its
//! directory), never the other way round.
//!
//! * [`up`]: the `up` flags, resolving a run, its folder and registry entry;
//! * [`supervise`]: one run in named phases (start, observe ticks, housekeeping, teardown,
//!   record), over [`bus`] (the run's iceoryx2 ports), [`children`] (the child command
//!   lines, built from [`ipc_types::cli`]), [`agents`] (per-agent state), [`observe`]
//!   (per-tick bookkeeping), [`serve`] (answering control requests) and [`display`];
//! * [`procs`]: spawning, `wait4` reaping with rusage, /proc metering, the stop ladder;
//! * [`runs`]: the registry of active runs and iceoryx2 cleanup;
//! * [`control`]: the `status`, `kill`, `restart`, `down` clients;
//! * [`bench`]: running the bench matrix (each run an `orchestrator up` child).

use std::path::Path;

use anyhow::{Context, Result};

pub mod agents;
pub mod bench;
pub mod bus;
pub mod children;
pub mod control;
pub mod display;
pub mod observe;
pub mod procs;
pub mod runs;
pub mod serve;
pub mod supervise;
pub mod up;

/// Removes a folder tree; one that does not exist is fine.
pub(crate) fn remove_dir_if_any(dir: &Path) -> Result<()> {
    match std::fs::remove_dir_all(dir) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e).with_context(|| format!("cannot remove {}", dir.display())),
    }
}
