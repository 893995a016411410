//! `orchestrator bridge`: the main host's end of the hop (issue 17), a child of `up`.
//!
//! It runs the two forwarding directions of [`seal_bridge::forward`] for the run's domain,
//! answers hosts that join (`Join` → `Placed`, from the placement file `up` wrote), writes
//! the files they send back into the run directory, hands every other report to `up` on
//! `seal/remote/report`, forwards `up`'s orders (`Stop`, `Kill`) from `seal/remote/order`,
//! and keeps its meter in `logs/bridge-main.json`.

use std::path::{Path, PathBuf};

use clap::Parser;

#[cfg(feature = "remote")]
mod serve;
#[cfg(feature = "remote")]
pub use serve::run;

#[derive(Parser, Debug, Clone, PartialEq)]
pub struct BridgeArgs {
    #[arg(long)]
    pub prefix: String,
    #[arg(long)]
    pub root: String,
    #[arg(long)]
    pub robots: usize,
    /// Robots whose agents run on joined hosts.
    #[arg(long, value_delimiter = ',', required = true)]
    pub remote: Vec<usize>,
    #[arg(long)]
    pub zenoh_listen: String,
    /// The placement `up` wrote (the agents' command line, the sim config).
    #[arg(long)]
    pub placement: PathBuf,
    /// The run directory (files sent back go to its checkpoints/ and logs/).
    #[arg(long)]
    pub run_dir: PathBuf,
}

impl BridgeArgs {
    pub fn to_args(&self) -> Vec<std::ffi::OsString> {
        let remote: Vec<String> = self.remote.iter().map(|r| r.to_string()).collect();
        [
            format!("--prefix={}", self.prefix),
            format!("--root={}", self.root),
            format!("--robots={}", self.robots),
            format!("--remote={}", remote.join(",")),
            format!("--zenoh-listen={}", self.zenoh_listen),
            format!("--placement={}", self.placement.display()),
            format!("--run-dir={}", self.run_dir.display()),
        ]
        .into_iter()
        .map(Into::into)
        .collect()
    }
}

/// Where the main bridge keeps its meter.
pub fn meter_path(run_dir: &Path) -> PathBuf {
    run_dir.join("logs").join("bridge-main.json")
}

/// Where a joined host's meter is kept (what it sent at the end).
pub fn joined_meter_path(run_dir: &Path, domain: &str) -> PathBuf {
    run_dir.join("logs").join(format!("bridge-{domain}.json"))
}

/// Without the `remote` feature there is no zenoh in the binary: a clear error.
#[cfg(not(feature = "remote"))]
pub fn run(_args: &BridgeArgs) -> anyhow::Result<i32> {
    Err(super::not_built())
}
