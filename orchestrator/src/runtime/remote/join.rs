//! `orchestrator join --zenoh-connect tcp/ADDR` (issue 17): a host that runs some of a
//! run's agents in its own iceoryx2 domain (own prefix and root), behind its own bridge.
//!
//! 1. asks the main host for its robots (`Join`, repeated until `Placed` arrives);
//! 2. writes the run's sim config, starts its bridge and its agents (the main host's
//!    agent command line with this host's bus and folders);
//! 3. supervises them: an agent that ends is reported (`Exited`) and restarted (next
//!    incarnation, from its own checkpoint) within the run's restart budget, its /proc
//!    readings are reported every half second (`Meter`);
//! 4. on `Stop` (or SIGTERM, or the main host silent for [`MAIN_SILENT`]): stops the
//!    agents, sends their fused maps and decision logs back (`File`, `Stopped`) and the
//!    bridge meter, removes its domain's shared memory and root folder.

use std::path::PathBuf;

use clap::Parser;

#[cfg(feature = "remote")]
mod host;
#[cfg(feature = "remote")]
pub use host::run;

#[derive(Parser, Debug, Clone, PartialEq)]
pub struct JoinArgs {
    /// The main host's bridge (`up --zenoh-listen`), e.g. tcp/192.168.1.10:7447.
    #[arg(long)]
    pub zenoh_connect: String,
    /// Folder for this host's logs, checkpoints and maps (default ./seal-join).
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Robots to take (default: every remote robot of the run).
    #[arg(long, value_delimiter = ',')]
    pub robots: Option<Vec<usize>>,
    /// This host's name on the hop (default: host name and pid).
    #[arg(long)]
    pub domain: Option<String>,
    /// This host's iceoryx2 prefix (default: a fresh `seal_<8 hex>_`).
    #[arg(long)]
    pub prefix: Option<String>,
    /// How long to wait for the main host to answer.
    #[arg(long = "placement-timeout", default_value_t = 120)]
    pub placement_timeout_s: u64,
}

/// This host's name (`status`'s host column, a joined host's default domain).
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "host".into())
}

/// Without the `remote` feature there is no zenoh in the binary: a clear error.
#[cfg(not(feature = "remote"))]
pub fn run(_args: &JoinArgs) -> anyhow::Result<i32> {
    Err(super::not_built())
}
