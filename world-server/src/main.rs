//! `world-server`: simulates the building, the robots and their sensors for one run.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use ipc_types::config::SimConfig;
use ipc_types::transport::{self, BusSpec};
use world_server::server::{self, ServerArgs};
use world_server::starts;
use world_server::world::World;

#[derive(Parser, Debug)]
#[command(
    name = "world-server",
    about = "SEAL swarm world simulator (one per run)"
)]
struct Args {
    /// Built-in world name.
    #[arg(long, default_value = "bookstore", conflicts_with = "map")]
    world: String,
    /// A ROS map_server map (.yaml next to its .pgm).
    #[arg(long)]
    map: Option<PathBuf>,
    /// Team size.
    #[arg(long, default_value_t = 3)]
    robots: usize,
    /// Start poses in the world frame, "x,y,yaw;x,y,yaw;…" (yaw in radians).
    #[arg(long, allow_hyphen_values = true)]
    starts: Option<String>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulation config (YAML, fields of SimConfig; unknown fields are errors).
    #[arg(long)]
    config: Option<PathBuf>,
    /// iceoryx2 prefix of the run.
    #[arg(long)]
    prefix: String,
    /// iceoryx2 root path of the run.
    #[arg(long)]
    root: String,
    /// Pace the clock at this multiple of real time instead of lockstep-as-fast-as-possible.
    #[arg(long)]
    real_time: Option<f64>,
    /// Wait for the orchestrator's acknowledgement of every tick.
    #[arg(long)]
    observer: bool,
    #[arg(long)]
    max_ticks: Option<u64>,
    /// JSON-lines log file.
    #[arg(long)]
    log_file: Option<PathBuf>,
}

fn main() {
    let args = Args::parse();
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

fn run(args: Args) -> Result<()> {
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
    })
}
