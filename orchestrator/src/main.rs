//! `orchestrator`: the SEAL swarm command line.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use ipc_types::config::{Localization, Mapping, Strategy};
use ipc_types::msg::{
    ControlRequest, ControlResponse, CTL_DOWN, CTL_KILL, CTL_RESTART, CTL_STATUS,
};
use orchestrator::up::{RestartPolicy, UpArgs};
use orchestrator::{control, runs, up};

#[derive(Parser, Debug)]
#[command(
    name = "orchestrator",
    about = "Run, supervise and evaluate a SEAL robot swarm"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Spawn a world-server and N robot agents, run until exploration is complete, report.
    Up {
        #[arg(long, default_value_t = 3)]
        robots: usize,
        /// Built-in world: bookstore or small-house.
        #[arg(long, default_value = "bookstore", conflicts_with = "map")]
        world: String,
        /// A ROS map_server map (YAML next to its PGM) instead of a built-in world.
        #[arg(long)]
        map: Option<PathBuf>,
        /// Start poses in the world frame, "x,y,yaw;x,y,yaw;…" (yaw in radians).
        #[arg(long, allow_hyphen_values = true)]
        starts: Option<String>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Exploration strategy; the default is SEAL's hull goals.
        #[arg(long, default_value = "seal")]
        strategy: Strategy,
        /// Localization mode; the default is SEAL's (no start poses given).
        #[arg(long, default_value = "seal")]
        localization: Localization,
        /// Map representation; the default is SEAL's GP exploration map.
        #[arg(long, default_value = "gp")]
        mapping: Mapping,
        /// Give up after this much simulated time (the run then counts as not finished).
        #[arg(long, default_value_t = 1800.0)]
        max_sim_time: f64,
        #[arg(long, value_enum, default_value = "always")]
        restart: RestartPolicy,
        /// Run directory (default runs/<run-id>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Pace the clock at this multiple of real time (default: lockstep, as fast as possible).
        #[arg(long)]
        real_time: Option<f64>,
        /// Simulation config (JSON with SimConfig fields).
        #[arg(long)]
        config: Option<PathBuf>,
        /// No progress display.
        #[arg(long)]
        quiet: bool,
        /// Seconds the team may take to start.
        #[arg(long, default_value_t = 60)]
        startup_timeout: u64,
    },
    /// Per agent of a running `up`: pid, state, CPU %, RSS, bytes/s, neighbours.
    Status {
        /// Run id or run folder (needed only when several runs are active).
        #[arg(long)]
        run: Option<String>,
    },
    /// Send a signal to one agent of a running `up` (it is restarted per --restart).
    Kill {
        #[arg(long)]
        robot: u32,
        #[arg(long, default_value = "KILL")]
        signal: String,
        #[arg(long)]
        run: Option<String>,
    },
    /// Gracefully restart one agent of a running `up`.
    Restart {
        #[arg(long)]
        robot: u32,
        #[arg(long)]
        run: Option<String>,
    },
    /// Tear a running `up` down (it still writes its report).
    Down {
        #[arg(long)]
        run: Option<String>,
    },
    /// Run the matrix worlds × methods × trials and write Table I (table.md/.csv/.json).
    Bench {
        /// Comma-separated built-in worlds or map YAML files.
        #[arg(long, default_value = "bookstore,small-house", value_delimiter = ',')]
        worlds: Vec<String>,
        /// Comma-separated methods (strategies); ones this build lacks are shown as missing.
        #[arg(
            long,
            default_value = "seal,rrt,voronoi,nearest-frontier",
            value_delimiter = ','
        )]
        methods: Vec<String>,
        #[arg(long, default_value = "seal")]
        localization: String,
        #[arg(long, default_value_t = 5)]
        trials: u32,
        #[arg(long, default_value_t = 3)]
        robots: usize,
        #[arg(long, default_value_t = 1800.0)]
        max_sim_time: f64,
        #[arg(long, default_value = "bench")]
        out: PathBuf,
        /// Only rebuild the tables from the runs already in this folder.
        #[arg(long)]
        summarize: Option<PathBuf>,
    },
    /// Re-render report.md of a run directory from its report.json.
    Report { run_dir: PathBuf },
}

fn main() {
    let cli = Cli::parse();
    // `up` logs to its run directory once it exists; the client commands to stderr only.
    if !matches!(cli.cmd, Cmd::Up { .. }) {
        let _ = ipc_types::logging::init(None);
    }
    ipc_types::transport::install_termination_handler();
    match run(cli) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("orchestrator: error: {e:#}");
            std::process::exit(2);
        }
    }
}

fn run(cli: Cli) -> Result<i32> {
    match cli.cmd {
        Cmd::Up {
            robots,
            world,
            map,
            starts,
            seed,
            strategy,
            localization,
            mapping,
            max_sim_time,
            restart,
            out,
            real_time,
            config,
            quiet,
            startup_timeout,
        } => {
            let outcome = up::up(UpArgs {
                robots,
                world,
                map,
                starts,
                seed,
                strategy,
                localization,
                mapping,
                max_sim_time_s: max_sim_time,
                restart,
                out,
                real_time,
                config,
                quiet,
                startup_timeout: Duration::from_secs(startup_timeout),
            })?;
            if outcome.finished {
                println!("finished: {}", outcome.message);
                Ok(0)
            } else {
                eprintln!(
                    "orchestrator: run did not finish: {} (report in {})",
                    outcome.message,
                    outcome.run_dir.display()
                );
                Ok(1)
            }
        }
        Cmd::Status { run } => {
            let (r, resp) = ask(run.as_deref(), CTL_STATUS, 0, 0)?;
            control::print_status(&r, &resp);
            Ok(0)
        }
        Cmd::Kill { robot, signal, run } => {
            let sig = control::parse_signal(&signal)?;
            acted(run.as_deref(), CTL_KILL, robot, sig)
        }
        Cmd::Restart { robot, run } => acted(run.as_deref(), CTL_RESTART, robot, 0),
        Cmd::Bench {
            worlds,
            methods,
            localization,
            trials,
            robots,
            max_sim_time,
            out,
            summarize,
        } => {
            let tables = match summarize {
                Some(dir) => orchestrator::bench::summarize(&dir, &methods)?,
                None => orchestrator::bench::bench(&orchestrator::bench::BenchArgs {
                    worlds,
                    methods,
                    localization,
                    trials,
                    robots,
                    out,
                    max_sim_time_s: max_sim_time,
                })?,
            };
            println!("{}", orchestrator::bench::render_markdown(&tables));
            Ok(0)
        }
        Cmd::Report { run_dir } => {
            let path = run_dir.join("report.json");
            let rep = orchestrator::report::Report::load(&path)?;
            let md = orchestrator::report::render_markdown(&rep);
            std::fs::write(run_dir.join("report.md"), &md)
                .with_context(|| format!("cannot write {}", run_dir.join("report.md").display()))?;
            println!("{}", orchestrator::report::summary_table(&rep));
            println!("re-rendered {}", run_dir.join("report.md").display());
            Ok(0)
        }
        Cmd::Down { run } => acted(run.as_deref(), CTL_DOWN, 0, 0),
    }
}

/// Sends one control request to the selected running `up`.
fn ask(
    run: Option<&str>,
    kind: u32,
    robot: u32,
    signal: i32,
) -> Result<(runs::ActiveRun, ControlResponse)> {
    let r = runs::resolve(run)?;
    let resp = control::request(
        &r,
        ControlRequest {
            kind,
            robot,
            signal,
            _pad: 0,
        },
    )?;
    Ok((r, resp))
}

/// A request that acts on the run (`kill`, `restart`, `down`): fails when the run refused it.
fn acted(run: Option<&str>, kind: u32, robot: u32, signal: i32) -> Result<i32> {
    let (_, resp) = ask(run, kind, robot, signal)?;
    control::check(&resp)?;
    println!("{}", resp.message());
    Ok(0)
}
