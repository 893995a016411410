//! The `orchestrator` command line and what each subcommand does: `up` and the control
//! clients are [`crate::runtime`], `report` is [`crate::evaluation`], `bench` both,
//! `world generate` is [`crate::runtime::worlds`].

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use ipc_types::msg::{
    ControlRequest, ControlResponse, CTL_DOWN, CTL_KILL, CTL_RESTART, CTL_STATUS,
};

use crate::evaluation::{report, schema, tables};
use crate::recording::replay;
use crate::runtime::bench::BenchCli;
use crate::runtime::plan::UpArgs;
use crate::runtime::remote::bridge::BridgeArgs;
use crate::runtime::remote::join::JoinArgs;
use crate::runtime::up;
use crate::runtime::worlds::{self, GenerateArgs};
use crate::runtime::{control, runs};

#[derive(Parser, Debug)]
#[command(
    name = "orchestrator",
    about = "Run, supervise and evaluate a SEAL robot swarm"
)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
}

#[derive(Subcommand, Debug)]
pub enum Cmd {
    /// Spawn a world-server and N robot agents, run until exploration is complete, report.
    Up(UpArgs),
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
    /// Run a run's agents named by `up --remote` on this host, in its own iceoryx2 domain,
    /// connected to the main host's bridge over zenoh (issue 17).
    Join(JoinArgs),
    /// The main host's zenoh bridge of a run (started by `up --remote`, not by hand).
    #[command(hide = true)]
    Bridge(BridgeArgs),
    /// Run the matrix worlds × methods × trials and write Table I (table.md/.csv/.json,
    /// runs.csv, figures/).
    Bench(BenchCli),
    /// Generated worlds.
    World {
        #[command(subcommand)]
        cmd: WorldCmd,
    },
    /// Re-render report.md of a run directory from its report.json.
    Report { run_dir: PathBuf },
    /// Remove what runs whose orchestrator died left behind (their processes, /dev/shm
    /// files, iceoryx2 root folder, registry entry); live runs are not touched. Every other
    /// subcommand does the same quietly first.
    Clean,
    /// Draw a recorded run (RUN_DIR/recording.mcap) as PNG frames and an HTML page that
    /// plays them (RUN_DIR/replay/index.html), for watching without Foxglove.
    Replay {
        /// Run folder (or an .mcap file).
        run_dir: PathBuf,
        /// Simulated seconds between frames.
        #[arg(long, default_value_t = 5.0)]
        every: f64,
        /// Output folder (default RUN_DIR/replay).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// `orchestrator world …`.
#[derive(Subcommand, Debug)]
pub enum WorldCmd {
    /// Generate a building (seeded, deterministic) as a ROS map_server map: DIR/map.yaml,
    /// DIR/map.pgm, DIR/building.json; prints a one-line summary.
    Generate(GenerateArgs),
}

impl Cli {
    /// `up` logs to its run directory once it exists; the other commands to stderr only.
    pub fn logs_to_stderr_only(&self) -> bool {
        !matches!(self.cmd, Cmd::Up(_) | Cmd::Bridge(_))
    }
}

/// Runs one subcommand; returns the process exit code.
pub fn run(cli: Cli) -> Result<i32> {
    // Issue 14 item 4: leftovers of crashed orchestrators go before anything else starts.
    let orphans = runs::clean_orphans();
    if !matches!(cli.cmd, Cmd::Clean) {
        // Logging may not be set up yet (`up` logs to its run folder): a line on stderr.
        for o in &orphans {
            eprintln!("orchestrator: {}", orphan_line(o));
        }
    }
    match cli.cmd {
        Cmd::Clean => {
            print_cleaned(&orphans);
            Ok(0)
        }
        Cmd::Up(args) => run_up(args),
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
        Cmd::Bench(args) if args.scale.is_some() => {
            println!("{}", crate::runtime::scale::run(&args)?);
            Ok(0)
        }
        Cmd::Bench(args) => {
            println!("{}", tables::render_markdown(&args.run()?));
            Ok(0)
        }
        Cmd::World {
            cmd: WorldCmd::Generate(args),
        } => {
            println!("{}", worlds::generate_world(&args)?);
            Ok(0)
        }
        Cmd::Report { run_dir } => rerender_report(&run_dir),
        Cmd::Replay {
            run_dir,
            every,
            out,
        } => {
            let s = replay::replay(
                &run_dir,
                &replay::ReplayOptions {
                    every_s: every,
                    out_dir: out,
                },
            )?;
            println!(
                "{} frames up to t = {:.0} s: open {}",
                s.frames,
                s.end_s,
                s.out_dir.join("index.html").display()
            );
            Ok(0)
        }
        Cmd::Down { run } => acted(run.as_deref(), CTL_DOWN, 0, 0),
        Cmd::Join(args) => crate::runtime::remote::join::run(&args),
        Cmd::Bridge(args) => crate::runtime::remote::bridge::run(&args),
    }
}

/// `clean`: one paragraph per run cleaned up.
fn print_cleaned(orphans: &[runs::Orphan]) {
    if orphans.is_empty() {
        println!("nothing to clean (no run whose orchestrator is gone)");
    }
    for o in orphans {
        println!("{}", orphan_line(o));
        for p in &o.removed {
            println!("  {}", p.display());
        }
    }
}

/// What was cleaned up after one run whose orchestrator is gone.
fn orphan_line(o: &runs::Orphan) -> String {
    format!(
        "cleaned up after run {} (orchestrator pid {} gone, prefix {}): killed {:?}, removed {} entries",
        o.run.run_id,
        o.run.pid,
        o.run.prefix,
        o.killed,
        o.removed.len()
    )
}

/// `up`: 0 when exploration completed, 1 when the run ended otherwise.
fn run_up(args: UpArgs) -> Result<i32> {
    let outcome = up::up(args)?;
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

/// `report`: report.md again from report.json.
fn rerender_report(run_dir: &std::path::Path) -> Result<i32> {
    let rep = schema::Report::load(&run_dir.join("report.json"))?;
    let md_path = run_dir.join("report.md");
    std::fs::write(&md_path, report::render_markdown(&rep))
        .with_context(|| format!("cannot write {}", md_path.display()))?;
    println!("{}", report::summary_table(&rep));
    println!("re-rendered {}", md_path.display());
    Ok(0)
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
