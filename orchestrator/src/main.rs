//! `orchestrator`: the SEAL swarm command line (see [`orchestrator::cli`]).

use clap::Parser;
use orchestrator::cli::{self, Cli};

fn main() {
    let cli = Cli::parse();
    if cli.logs_to_stderr_only() {
        if let Err(e) = ipc_types::logging::init(None) {
            eprintln!("orchestrator: cannot set up logging: {e}");
        }
    }
    ipc_types::transport::install_termination_handler();
    match cli::run(cli) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("orchestrator: error: {e:#}");
            std::process::exit(2);
        }
    }
}
