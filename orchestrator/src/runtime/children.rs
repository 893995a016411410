//! The two kinds of child process of a run and their command lines, built from the structs
//! the children parse ([`ipc_types::cli`]) — never re-spelled flags.

use std::path::PathBuf;

use anyhow::Result;
use ipc_types::cli::{RobotAgentCli, WorldServerCli, DEFAULT_WORLD};
use ipc_types::config::Strategy;
use ipc_types::frames::format_poses;

use crate::runtime::plan::RunPlan;
use crate::runtime::procs;

/// Share period of the agents (the robot-agent's default, stated here so the orchestrator
/// passes every flag explicitly).
const SHARE_PERIOD_TICKS: u64 = 5;

/// How to start the world-server and any agent of one run.
pub struct Children {
    world_bin: PathBuf,
    agent_bin: PathBuf,
    logs: PathBuf,
    world: WorldServerCli,
    /// Robot 0, first incarnation; [`Children::agent_cli`] sets the rest.
    agent: RobotAgentCli,
}

impl Children {
    /// Locates both binaries and builds both command lines of `plan`.
    pub fn new(plan: &RunPlan) -> Result<Children> {
        Ok(Children {
            world_bin: procs::binary("world-server")?,
            agent_bin: procs::binary("robot-agent")?,
            logs: plan.logs_dir(),
            world: world_cli(plan),
            agent: agent_cli(plan),
        })
    }

    /// The world-server's command line.
    pub fn world_cli(&self) -> &WorldServerCli {
        &self.world
    }

    /// Agent `robot`'s command line for its `incarnation`-th start.
    pub fn agent_cli(&self, robot: usize, incarnation: u32) -> RobotAgentCli {
        RobotAgentCli {
            robot_id: robot,
            incarnation,
            log_file: Some(self.logs.join(format!("robot-agent-{robot}.jsonl"))),
            ..self.agent.clone()
        }
    }

    /// Where the world-server's stderr goes.
    pub fn world_stderr(&self) -> PathBuf {
        self.logs.join("world-server.stderr.log")
    }

    fn agent_stderr(&self, robot: usize) -> PathBuf {
        self.logs.join(format!("robot-agent-{robot}.stderr.log"))
    }

    /// Starts the world-server (`resume`: a restart that continues from the world
    /// checkpoint); returns its pid.
    pub fn spawn_world(&self, resume: bool) -> Result<u32> {
        let cli = WorldServerCli {
            resume,
            ..self.world.clone()
        };
        procs::spawn(&self.world_bin, &cli.to_args(), &self.world_stderr())
    }

    /// The world-server's checkpoint file.
    pub fn world_checkpoint(&self) -> Option<&std::path::Path> {
        self.world.checkpoint.as_deref()
    }

    /// Starts agent `robot` (incarnation 1 for its first start); returns its pid.
    pub fn spawn_agent(&self, robot: usize, incarnation: u32) -> Result<u32> {
        procs::spawn(
            &self.agent_bin,
            &self.agent_cli(robot, incarnation).to_args(),
            &self.agent_stderr(robot),
        )
    }
}

/// The world-server of `plan`: its world, team, start poses and seed, the run's bus, the
/// orchestrator as lockstep observer.
fn world_cli(plan: &RunPlan) -> WorldServerCli {
    let args = &plan.args;
    WorldServerCli {
        world: match &args.map {
            Some(_) => DEFAULT_WORLD.to_string(),
            None => args.world.clone(),
        },
        map: args.map.clone(),
        robots: plan.robots(),
        starts: Some(format_poses(&plan.starts)),
        seed: args.seed,
        config: Some(plan.sim_cfg_path.clone()),
        prefix: plan.bus.prefix.clone(),
        root: plan.bus.root_path.clone(),
        real_time: args.real_time,
        observer: true,
        max_ticks: None,
        log_file: Some(plan.logs_dir().join("world-server.jsonl")),
        checkpoint: Some(world_server::checkpoint::path_in(&plan.checkpoint_dir())),
        resume: false,
    }
}

/// Every agent's command line but its id, incarnation and log file.
fn agent_cli(plan: &RunPlan) -> RobotAgentCli {
    let args = &plan.args;
    RobotAgentCli {
        robot_id: 0,
        robots: plan.robots(),
        prefix: plan.bus.prefix.clone(),
        root: plan.bus.root_path.clone(),
        strategy: args.strategy,
        localization: args.localization,
        mapping: args.mapping,
        known_starts: args
            .localization
            .uses_known_starts()
            .then(|| format_poses(&plan.starts)),
        incarnation: 1,
        checkpoint_dir: Some(plan.checkpoint_dir()),
        debug_dir: (args.strategy == Strategy::Seal).then(|| plan.run_dir.join("maps")),
        config: Some(plan.sim_cfg_path.clone()),
        share_period_ticks: SHARE_PERIOD_TICKS,
        extent_m: map_extent_m(&plan.world),
        log_file: None,
    }
}

/// Side of the square an agent's map covers: the whole world seen from any start (twice
/// its larger side plus 4 m, at most 200 m), to 0.1 m as the agents have always been told
/// it.
fn map_extent_m(world: &world_server::world::World) -> f64 {
    let world_w = world.width as f64 * world.resolution_m;
    let world_h = world.height as f64 * world.resolution_m;
    let extent_m = (2.0 * world_w.max(world_h) + 4.0).min(200.0);
    // Rounded through its one-decimal text so the value is exactly what `{:.1}` gave.
    format!("{extent_m:.1}").parse().unwrap_or(extent_m)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::runtime::plan::{resolve_world, UpArgs};
    use clap::Parser;
    use ipc_types::transport::BusSpec;
    use std::path::Path;

    fn plan(args: UpArgs) -> RunPlan {
        let w = resolve_world(&args).unwrap();
        RunPlan {
            world_label: w.builtin.unwrap_or_default(),
            world: w.world,
            starts: w.starts,
            sim_cfg: w.sim_cfg,
            sim_cfg_path: "/tmp/a run/sim-config.json".into(),
            run_dir: "/tmp/a run".into(),
            run_id: "r".into(),
            bus: BusSpec {
                prefix: "seal_00000000_".into(),
                root_path: "/tmp/seal-iox2/r/".into(),
                robots: args.robots,
            },
            args,
        }
    }

    #[test]
    fn extent_is_rounded_to_a_tenth() {
        let world = world_server::world::World::builtin("bookstore").unwrap();
        let e = map_extent_m(&world);
        assert_eq!(e, format!("{e:.1}").parse::<f64>().unwrap());
        assert!(e > 4.0 && e <= 200.0);
    }

    #[test]
    fn children_parse_what_the_orchestrator_writes() {
        let p = plan(UpArgs::defaults().unwrap());
        let world = world_cli(&p);
        let parsed = WorldServerCli::try_parse_from(
            std::iter::once("world-server".into()).chain(world.to_args()),
        )
        .unwrap();
        assert_eq!(parsed, world);
        assert!(world.observer && world.map.is_none() && world.world == "bookstore");
        assert_eq!(
            ipc_types::frames::parse_poses(world.starts.as_deref().unwrap()).unwrap(),
            p.starts
        );
        let agent = RobotAgentCli {
            robot_id: 2,
            incarnation: 3,
            ..agent_cli(&p)
        };
        let parsed = RobotAgentCli::try_parse_from(
            std::iter::once("robot-agent".into()).chain(agent.to_args()),
        )
        .unwrap();
        assert_eq!(parsed, agent);
        // SEAL's defaults: hull pictures into maps/, no start poses handed over.
        assert_eq!(
            agent.debug_dir.as_deref(),
            Some(Path::new("/tmp/a run/maps"))
        );
        assert!(agent.known_starts.is_none());
        let known = plan(UpArgs {
            strategy: Strategy::NearestFrontier,
            localization: ipc_types::config::Localization::KnownStart,
            ..UpArgs::defaults().unwrap()
        });
        let agent = agent_cli(&known);
        assert!(agent.debug_dir.is_none());
        assert_eq!(
            ipc_types::frames::parse_poses(agent.known_starts.as_deref().unwrap()).unwrap(),
            known.starts
        );
    }
}
