//! The runtime side of the orchestrator: everything that starts, watches and stops
//! processes. It depends on [`crate::evaluation`] (to record a run and write its
//! directory), never the other way round.
//!
//! * [`plan`]: the `up` flags and the run they resolve to (world, starts, folder, prefix);
//! * [`up`]: prepare, register, supervise and clean up one run;
//! * [`supervise`]: one run in named phases (start, observe ticks, housekeeping, teardown,
//!   record), over [`bus`] (the run's iceoryx2 ports), [`children`] (the child command
//!   lines, built from [`ipc_types::cli`]), [`agents`] (per-agent state), [`observe`]
//!   (per-tick bookkeeping), [`serve`] (answering control requests) and [`display`];
//! * [`chaos`]: `--chaos` specs and their fault timetable in ticks;
//! * [`recorder`]: what the observer copies out for `recording.mcap` and the live view
//!   ([`crate::recording`]);
//! * [`procs`]: spawning, `wait4` reaping with rusage, /proc metering, the stop ladder;
//! * [`runs`]: the registry of active runs, iceoryx2 cleanup, and cleanup after crashed
//!   orchestrators (`orchestrator clean`);
//! * [`control`]: the `status`, `kill`, `restart`, `down` clients;
//! * [`bench`]: running the bench matrix (each run an `orchestrator up` child);
//! * [`worlds`]: generated worlds (`world generate`, the bench's `--generated`);
//! * [`remote`]: agents on other hosts over zenoh (`up --remote`, `bridge`, `join`).

pub mod agents;
pub mod bench;
pub mod bus;
pub mod chaos;
pub mod children;
pub mod control;
pub mod display;
pub mod observe;
pub mod plan;
pub mod procs;
pub mod recorder;
pub mod remote;
pub mod runs;
pub mod scale;
pub mod serve;
pub mod supervise;
pub mod up;
pub mod worlds;
