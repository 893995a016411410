//! `orchestrator up`: prepares the run ([`super::plan`]), registers it for the control
//! clients, supervises it to the end ([`super::supervise`]), then removes its iceoryx2
//! resources and registry entry.

use anyhow::Result;
use tracing::info;

use crate::runtime::plan::{self, UpArgs};
use crate::runtime::runs::{self, ActiveRun};
use crate::runtime::supervise::{self, UpOutcome};

/// Runs `up`: resolves the run, prepares its folder, registers it for the control clients,
/// supervises it to the end, then removes its iceoryx2 resources and registry entry.
pub fn up(args: UpArgs) -> Result<UpOutcome> {
    let plan = plan::prepare(args)?;
    let active = ActiveRun {
        run_id: plan.run_id.clone(),
        pid: std::process::id(),
        prefix: plan.bus.prefix.clone(),
        root_path: plan.bus.root_path.clone(),
        run_dir: std::fs::canonicalize(&plan.run_dir).unwrap_or(plan.run_dir.clone()),
        robots: plan.robots(),
        pid_start_ticks: runs::process_start_ticks(std::process::id()),
        control_ready: false,
    };
    runs::register(&active)?;
    info!(
        run_id = plan.run_id,
        prefix = plan.bus.prefix,
        run_dir = %plan.run_dir.display(),
        "run starting"
    );
    let result = supervise::supervise(&plan, &active);
    let removed = runs::cleanup_iceoryx(&plan.bus.prefix, &plan.bus.root_path);
    info!(removed, "iceoryx2 resources of the run removed");
    runs::unregister(&plan.run_id);
    result
}
