//! The command lines of the two child binaries, defined once (STYLE §14).
//!
//! `world-server` and `robot-agent` parse these structs; the orchestrator fills the same
//! structs and turns them into arguments with `to_args`, so a flag cannot be spelled two
//! ways. `to_args` writes every field that differs from "absent" (optional flags only when
//! set, switches only when on, everything else always, defaults included) as
//! `--flag=value`, so values that start with `-` (negative coordinates in `--starts`) and
//! paths with spaces pass unchanged; `Cli::try_parse_from(to_args(x)) == x` (unit tests).

use std::ffi::{OsStr, OsString};
use std::path::PathBuf;

use clap::Parser;

use crate::config::{Localization, Mapping, Strategy};

/// Default world of `--world`.
pub const DEFAULT_WORLD: &str = "bookstore";

/// `world-server`: simulates the building, the robots and their sensors for one run.
#[derive(Parser, Debug, Clone, PartialEq)]
#[command(
    name = "world-server",
    about = "SEAL swarm world simulator (one per run)"
)]
pub struct WorldServerCli {
    /// Built-in world name.
    #[arg(long, default_value = DEFAULT_WORLD, conflicts_with = "map")]
    pub world: String,
    /// A ROS map_server map (.yaml next to its .pgm). With it, `world` stays at its default.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Team size.
    #[arg(long, default_value_t = 3)]
    pub robots: usize,
    /// Start poses in the world frame, "x,y,yaw;x,y,yaw;…" (yaw in radians; see
    /// [`crate::frames::format_poses`]).
    #[arg(long, allow_hyphen_values = true)]
    pub starts: Option<String>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Simulation config (YAML or JSON, fields of SimConfig; unknown fields are errors).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// iceoryx2 prefix of the run.
    #[arg(long)]
    pub prefix: String,
    /// iceoryx2 root path of the run.
    #[arg(long)]
    pub root: String,
    /// Pace the clock at this multiple of real time instead of lockstep-as-fast-as-possible.
    #[arg(long, allow_negative_numbers = true)]
    pub real_time: Option<f64>,
    /// Wait for the orchestrator's acknowledgement of every tick.
    #[arg(long)]
    pub observer: bool,
    #[arg(long)]
    pub max_ticks: Option<u64>,
    /// JSON-lines log file.
    #[arg(long)]
    pub log_file: Option<PathBuf>,
    /// The world's checkpoint file, rewritten every tick once every live agent has
    /// answered (atomic write + rename).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Continue from `--checkpoint` (a restart after a crash): step the checkpointed tick
    /// with its recorded commands and carry on from the next one, without the start-up
    /// handshake. Without a checkpoint file the world starts afresh.
    #[arg(long, requires = "checkpoint")]
    pub resume: bool,
}

impl WorldServerCli {
    /// The arguments (without the program name) that parse back into `self`. `world` is
    /// left out when `map` is set (clap refuses both).
    pub fn to_args(&self) -> Vec<OsString> {
        let mut a = Args::default();
        match &self.map {
            Some(map) => a.value("map", map),
            None => a.value("world", &self.world),
        }
        a.value("robots", self.robots.to_string());
        a.opt("starts", self.starts.as_ref());
        a.value("seed", self.seed.to_string());
        a.opt("config", self.config.as_ref());
        a.value("prefix", &self.prefix);
        a.value("root", &self.root);
        a.opt("real-time", self.real_time.map(|f| f.to_string()));
        a.switch("observer", self.observer);
        a.opt("max-ticks", self.max_ticks.map(|t| t.to_string()));
        a.opt("log-file", self.log_file.as_ref());
        a.opt("checkpoint", self.checkpoint.as_ref());
        a.switch("resume", self.resume);
        a.0
    }
}

/// `robot-agent`: one robot's brain, one process per robot. The mode defaults are SEAL's,
/// as the orchestrator's.
#[derive(Parser, Debug, Clone, PartialEq)]
#[command(name = "robot-agent", about = "SEAL swarm robot agent (one per robot)")]
pub struct RobotAgentCli {
    /// This robot's id (0-based).
    #[arg(long)]
    pub robot_id: usize,
    /// Team size.
    #[arg(long)]
    pub robots: usize,
    #[arg(long)]
    pub prefix: String,
    #[arg(long)]
    pub root: String,
    #[arg(long, default_value = "seal")]
    pub strategy: Strategy,
    #[arg(long, default_value = "seal")]
    pub localization: Localization,
    #[arg(long, default_value = "gp")]
    pub mapping: Mapping,
    /// Start poses of the whole team in the world frame, "x,y,yaw;…" (known-start mode only).
    #[arg(long, allow_hyphen_values = true)]
    pub known_starts: Option<String>,
    /// Incarnation number (1 for the first start).
    #[arg(long, default_value_t = 1)]
    pub incarnation: u32,
    /// Folder for this agent's checkpoint.
    #[arg(long)]
    pub checkpoint_dir: Option<PathBuf>,
    /// Folder for debug pictures (the hull of `--strategy seal`).
    #[arg(long)]
    pub debug_dir: Option<PathBuf>,
    /// Robot, lidar and radio calibration (JSON, SimConfig fields).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Share every this many control ticks.
    #[arg(long, default_value_t = 5)]
    pub share_period_ticks: u64,
    /// Side of the square the agent's map can cover, centred on its start.
    #[arg(long, default_value_t = 64.0, allow_negative_numbers = true)]
    pub extent_m: f64,
    #[arg(long)]
    pub log_file: Option<PathBuf>,
}

impl RobotAgentCli {
    /// The arguments (without the program name) that parse back into `self`.
    pub fn to_args(&self) -> Vec<OsString> {
        let mut a = Args::default();
        a.value("robot-id", self.robot_id.to_string());
        a.value("robots", self.robots.to_string());
        a.value("prefix", &self.prefix);
        a.value("root", &self.root);
        a.value("strategy", self.strategy.as_str());
        a.value("localization", self.localization.as_str());
        a.value("mapping", self.mapping.as_str());
        a.opt("known-starts", self.known_starts.as_ref());
        a.value("incarnation", self.incarnation.to_string());
        a.opt("checkpoint-dir", self.checkpoint_dir.as_ref());
        a.opt("debug-dir", self.debug_dir.as_ref());
        a.opt("config", self.config.as_ref());
        a.value("share-period-ticks", self.share_period_ticks.to_string());
        a.value("extent-m", self.extent_m.to_string());
        a.opt("log-file", self.log_file.as_ref());
        a.0
    }
}

/// Builder of `--flag=value` arguments.
#[derive(Default)]
struct Args(Vec<OsString>);

impl Args {
    fn value(&mut self, flag: &str, value: impl AsRef<OsStr>) {
        let mut arg = OsString::from(format!("--{flag}="));
        arg.push(value.as_ref());
        self.0.push(arg);
    }

    fn opt(&mut self, flag: &str, value: Option<impl AsRef<OsStr>>) {
        if let Some(v) = value {
            self.value(flag, v);
        }
    }

    fn switch(&mut self, flag: &str, on: bool) {
        if on {
            self.0.push(OsString::from(format!("--{flag}")));
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use proptest::prelude::{any, prop_assert_eq, prop_oneof, proptest};
    use proptest::strategy::Strategy as Gen;

    fn parse<C: Parser>(name: &str, args: Vec<OsString>) -> Result<C, clap::Error> {
        C::try_parse_from(std::iter::once(OsString::from(name)).chain(args))
    }

    fn world_cli() -> WorldServerCli {
        WorldServerCli {
            world: "small-house".into(),
            map: None,
            robots: 3,
            starts: Some("-1.5,2,0;0.5,-2.5,-3.1;-0,1e-7,3.14".into()),
            seed: 7,
            config: Some("/tmp/run dir/sim config.json".into()),
            prefix: "seal_0badf00d_".into(),
            root: "/tmp/seal-iox2/run 1/".into(),
            real_time: Some(-2.5),
            observer: true,
            max_ticks: Some(10),
            log_file: Some("/tmp/run dir/logs/world-server.jsonl".into()),
            checkpoint: Some("/tmp/run dir/checkpoints/world.ckpt".into()),
            resume: true,
        }
    }

    fn agent_cli() -> RobotAgentCli {
        RobotAgentCli {
            robot_id: 2,
            robots: 3,
            prefix: "seal_0badf00d_".into(),
            root: "/tmp/seal-iox2/run 1/".into(),
            strategy: Strategy::Rrt,
            localization: Localization::KnownStart,
            mapping: Mapping::LogOdds,
            known_starts: Some("-0.5,-1.7,0;0.5,2.5,-1".into()),
            incarnation: 4,
            checkpoint_dir: Some("/tmp/run dir/checkpoints".into()),
            debug_dir: Some("-weird dir/maps".into()),
            config: None,
            share_period_ticks: 5,
            extent_m: 50.3,
            log_file: None,
        }
    }

    #[test]
    fn world_server_round_trips() {
        let full = world_cli();
        assert_eq!(parse::<WorldServerCli>("w", full.to_args()).unwrap(), full);
        // Optional flags absent, a map instead of a built-in world.
        let bare = WorldServerCli {
            world: DEFAULT_WORLD.into(),
            map: Some("maps/my map.yaml".into()),
            starts: None,
            config: None,
            real_time: None,
            observer: false,
            max_ticks: None,
            log_file: None,
            checkpoint: None,
            resume: false,
            ..full
        };
        let args = bare.to_args();
        assert!(!args
            .iter()
            .any(|a| a.to_string_lossy().starts_with("--world")));
        assert_eq!(parse::<WorldServerCli>("w", args).unwrap(), bare);
    }

    #[test]
    fn robot_agent_round_trips_and_defaults_are_seal() {
        let full = agent_cli();
        assert_eq!(parse::<RobotAgentCli>("a", full.to_args()).unwrap(), full);
        let minimal = parse::<RobotAgentCli>(
            "a",
            [
                "--robot-id",
                "0",
                "--robots",
                "1",
                "--prefix",
                "p",
                "--root",
                "r",
            ]
            .map(OsString::from)
            .to_vec(),
        )
        .unwrap();
        assert_eq!(minimal.strategy, Strategy::Seal);
        assert_eq!(minimal.localization, Localization::Seal);
        assert_eq!(minimal.mapping, Mapping::Gp);
        assert_eq!(minimal.extent_m, 64.0);
        assert_eq!(
            parse::<RobotAgentCli>("a", minimal.to_args()).unwrap(),
            minimal
        );
    }

    #[test]
    fn every_mode_name_round_trips() {
        for s in Strategy::all() {
            let mut c = agent_cli();
            c.strategy = s.parse().unwrap();
            assert_eq!(parse::<RobotAgentCli>("a", c.to_args()).unwrap(), c);
        }
        for l in Localization::all() {
            let mut c = agent_cli();
            c.localization = l.parse().unwrap();
            assert_eq!(parse::<RobotAgentCli>("a", c.to_args()).unwrap(), c);
        }
        for m in Mapping::all() {
            let mut c = agent_cli();
            c.mapping = m.parse().unwrap();
            assert_eq!(parse::<RobotAgentCli>("a", c.to_args()).unwrap(), c);
        }
    }

    #[test]
    fn hand_written_command_lines_still_parse() {
        // The space-separated form people type (and the orchestrator used to write).
        let c = parse::<WorldServerCli>(
            "w",
            [
                "--robots",
                "2",
                "--starts",
                "-1,2,0;1,-2,0",
                "--prefix",
                "p",
                "--root",
                "r",
                "--observer",
            ]
            .map(OsString::from)
            .to_vec(),
        )
        .unwrap();
        assert_eq!(c.starts.as_deref(), Some("-1,2,0;1,-2,0"));
        assert!(c.observer);
        assert!(parse::<WorldServerCli>(
            "w",
            ["--world", "x", "--map", "m.yaml", "--prefix", "p", "--root", "r"]
                .map(OsString::from)
                .to_vec()
        )
        .is_err());
    }

    fn text() -> impl Gen<Value = String> {
        // Printable text, including spaces, '=', leading '-' and non-ASCII.
        "[ -~äé]{1,12}"
    }

    fn finite() -> impl Gen<Value = f64> {
        prop_oneof![
            -1e6..1e6f64,
            any::<f64>().prop_filter("finite", |f| f.is_finite())
        ]
    }

    proptest! {
        #[test]
        fn world_server_property(
            world in "[a-z][a-z-]{0,10}", map in proptest::option::of(text()),
            robots in 0usize..20, starts in proptest::option::of(text()), seed in any::<u64>(),
            prefix in text(), root in text(), real_time in proptest::option::of(finite()),
            observer in any::<bool>(), max_ticks in proptest::option::of(any::<u64>()),
            log_file in proptest::option::of(text()), resume in any::<bool>(),
        ) {
            let x = WorldServerCli {
                world: if map.is_some() { DEFAULT_WORLD.into() } else { world },
                map: map.map(PathBuf::from),
                robots, starts, seed, config: None, prefix, root, real_time, observer, max_ticks,
                checkpoint: (resume || log_file.is_some())
                    .then(|| PathBuf::from(log_file.clone().unwrap_or_default() + ".ckpt")),
                log_file: log_file.map(PathBuf::from),
                resume,
            };
            prop_assert_eq!(parse::<WorldServerCli>("w", x.to_args()).unwrap(), x);
        }

        #[test]
        fn robot_agent_property(
            robot_id in any::<usize>(), robots in any::<usize>(), prefix in text(),
            root in text(), known_starts in proptest::option::of(text()),
            incarnation in any::<u32>(), dirs in proptest::option::of(text()),
            share_period_ticks in any::<u64>(), extent_m in finite(),
        ) {
            let x = RobotAgentCli {
                robot_id, robots, prefix, root,
                strategy: Strategy::Voronoi, localization: Localization::Dgorl,
                mapping: Mapping::Gp, known_starts, incarnation,
                checkpoint_dir: dirs.clone().map(PathBuf::from),
                debug_dir: dirs.clone().map(PathBuf::from),
                config: dirs.map(PathBuf::from),
                share_period_ticks, extent_m, log_file: None,
            };
            prop_assert_eq!(parse::<RobotAgentCli>("a", x.to_args()).unwrap(), x);
        }
    }
}
