//! `robot-agent`: one robot's brain, one process per robot.

use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use ipc_types::cli::RobotAgentCli;
use ipc_types::config::SimConfig;
use ipc_types::transport::{self, BusSpec};
use robot_agent::node::{self, AgentArgs};

fn main() {
    let args = RobotAgentCli::parse();
    if let Err(e) = ipc_types::logging::init(args.log_file.as_deref()) {
        eprintln!("robot-agent: cannot open the log file: {e}");
    }
    transport::install_termination_handler();
    if let Err(e) = run(args) {
        tracing::error!("{e:#}");
        eprintln!("robot-agent: error: {e:#}");
        std::process::exit(1);
    }
}

fn run(args: RobotAgentCli) -> Result<()> {
    anyhow::ensure!(
        args.robot_id < args.robots,
        "robot id {} is outside the team of {}",
        args.robot_id,
        args.robots
    );
    anyhow::ensure!(
        args.robots <= ipc_types::config::MAX_ROBOTS,
        "at most {} robots",
        ipc_types::config::MAX_ROBOTS
    );
    let cfg: SimConfig = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read config {}", path.display()))?;
            parse_config(&text).with_context(|| format!("config {} is invalid", path.display()))?
        }
        None => SimConfig::default(),
    };
    let known = args.localization.uses_known_starts();
    let known_starts = match (&args.localization, &args.known_starts) {
        (_, Some(s)) if known => Some(
            ipc_types::frames::parse_poses(s)
                .map_err(|e| anyhow::anyhow!("--known-starts {s:?}: {e}"))?,
        ),
        (mode, None) if known => {
            anyhow::bail!("--localization {mode} needs --known-starts")
        }
        (mode, Some(_)) => {
            anyhow::bail!(
                "--known-starts is only for --localization known-start or slam-known-start, \
                 not {mode}"
            )
        }
        (_, None) => None,
    };
    if let Some(s) = &known_starts {
        anyhow::ensure!(
            s.len() == args.robots,
            "--known-starts has {} poses for {} robots",
            s.len(),
            args.robots
        );
    }
    if let Some(dir) = &args.checkpoint_dir {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create checkpoint folder {}", dir.display()))?;
    }
    node::run(AgentArgs {
        robot_id: args.robot_id,
        robots: args.robots,
        bus: BusSpec {
            prefix: args.prefix,
            root_path: args.root,
            robots: args.robots,
        },
        strategy: args.strategy,
        localization: args.localization,
        mapping: args.mapping,
        known_starts,
        incarnation: args.incarnation.max(1),
        checkpoint_dir: args.checkpoint_dir,
        debug_dir: args.debug_dir,
        decision_log: args.log_file.as_ref().and_then(|p| {
            p.parent()
                .map(|d| d.join(format!("decisions-{}.jsonl", args.robot_id)))
        }),
        robot: cfg.robot,
        lidar: cfg.lidar,
        radio: cfg.radio,
        odom_noise: cfg.odom_noise,
        control_period_s: cfg.clock.control_period_s,
        share_period_ticks: args.share_period_ticks.max(1),
        idle_exit: Duration::from_secs(120),
        extent_m: args.extent_m,
    })
}

/// The config file is JSON (a subset of YAML), written by the orchestrator.
fn parse_config(text: &str) -> Result<SimConfig> {
    Ok(serde_json::from_str(text)?)
}
