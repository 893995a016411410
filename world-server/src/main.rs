//! `world-server`: simulates the building, the robots and their sensors for one run.

use anyhow::{Context, Result};
use clap::Parser;
use ipc_types::cli::WorldServerCli;
use ipc_types::config::SimConfig;
use ipc_types::transport::{self, BusSpec};
use world_server::server::{self, ServerArgs};
use world_server::starts;
use world_server::world::World;

fn main() {
    let args = WorldServerCli::parse();
    if let Err(e) = ipc_types::logging::init(args.log_file.as_deref()) {
        eprintln!("world-server: cannot open the log file: {e}");
    }
    transport::install_termination_handler();
    if let Err(e) = run(args) {
        tracing::error!("{e:#}");
        eprintln!("world-server: error: {e:#}");
        std::process::exit(1);
    }
}

fn run(args: WorldServerCli) -> Result<()> {
    let (world, builtin) = match &args.map {
        Some(path) => (World::load_yaml(path)?, None),
        None => (World::builtin(&args.world)?, Some(args.world.as_str())),
    };
    let cfg: SimConfig = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read config {}", path.display()))?;
            serde_yaml::from_str(&text)
                .with_context(|| format!("config {} is invalid", path.display()))?
        }
        None => SimConfig::default(),
    };
    let starts = match &args.starts {
        Some(spec) => starts::parse_starts(spec)?,
        None => {
            starts::default_starts(&world, builtin, args.robots, args.seed, cfg.robot.radius_m)?
        }
    };
    starts::validate_starts(&world, &starts, cfg.robot.radius_m)?;
    let bus = BusSpec {
        prefix: args.prefix,
        root_path: args.root,
        robots: starts.len(),
    };
    server::run(ServerArgs {
        world,
        starts,
        seed: args.seed,
        cfg,
        bus,
        real_time_factor: args.real_time,
        observer: args.observer,
        max_ticks: args.max_ticks,
        checkpoint: args.checkpoint,
        resume: args.resume,
    })
}
