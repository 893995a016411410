//! What a run is asked to do ([`UpArgs`], the flags `orchestrator up` parses and the bench
//! writes) and what it resolves to ([`RunPlan`]: world, start poses, config, run folder,
//! iceoryx2 prefix).

use std::ffi::OsString;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, ValueEnum};
use ipc_types::config::{Localization, Mapping, SimConfig, Strategy, MAX_ROBOTS};
use ipc_types::transport::BusSpec;
use ipc_types::Pose2;
use world_server::starts;

use crate::runtime::chaos::ChaosSpec;
use world_server::world::World;

use crate::recording::{RecordLevel, DEFAULT_VIEW_ADDR};

/// When a dead agent is started again.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RestartPolicy {
    Always,
    OnFailure,
    Never,
}

/// Everything `up` is asked to do: the flags of `orchestrator up` (the bench builds the same
/// struct for its runs and writes it back with [`UpArgs::to_args`]).
#[derive(Parser, Debug, Clone, PartialEq)]
#[command(name = "up")]
pub struct UpArgs {
    #[arg(long, default_value_t = 3)]
    pub robots: usize,
    /// Built-in world: bookstore or small-house.
    #[arg(long, default_value = ipc_types::cli::DEFAULT_WORLD, conflicts_with = "map")]
    pub world: String,
    /// A ROS map_server map (YAML next to its PGM) instead of a built-in world.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Start poses in the world frame, "x,y,yaw;x,y,yaw;…" (yaw in radians).
    #[arg(long, allow_hyphen_values = true)]
    pub starts: Option<String>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Exploration strategy; the default is SEAL's hull goals.
    #[arg(long, default_value = "seal")]
    pub strategy: Strategy,
    /// Localization mode; the default is SEAL's (no start poses given).
    #[arg(long, default_value = "seal")]
    pub localization: Localization,
    /// Map representation; the default is SEAL's GP exploration map.
    #[arg(long, default_value = "gp")]
    pub mapping: Mapping,
    /// Give up after this much simulated time (the run then counts as not finished).
    #[arg(long = "max-sim-time", default_value_t = 1800.0)]
    pub max_sim_time_s: f64,
    #[arg(long, value_enum, default_value = "always")]
    pub restart: RestartPolicy,
    /// Restarts allowed per agent (and for the world-server); one more failure ends the run
    /// as "restart budget exhausted".
    #[arg(long, default_value_t = 100)]
    pub max_restarts: u32,
    /// Inject faults at simulated times, seeded (a lockstep chaos run replays):
    /// `kill-agent-every=20s[,kill-world-every=60s][,signal=KILL][,seed=N]`.
    #[arg(long, value_parser = ChaosSpec::parse)]
    pub chaos: Option<ChaosSpec>,
    /// Run directory (default runs/<run-id>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Pace the clock at this multiple of real time (default: lockstep, as fast as possible).
    #[arg(long)]
    pub real_time: Option<f64>,
    /// Simulation config (JSON with SimConfig fields).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// No progress display (also off when stderr is not a terminal, then a line every 10 s).
    #[arg(long)]
    pub quiet: bool,
    /// Seconds the team may take to start (wall clock).
    #[arg(long = "startup-timeout", default_value_t = 60)]
    pub startup_timeout_s: u64,
    // --- issue 16: recording and live view (crate::recording) ---
    /// What `recording.mcap` holds: off, light (poses, plans, maps every 5 s) or full (maps
    /// and GP beliefs every second, lidar scans).
    #[arg(long, value_enum, default_value = "light")]
    pub record: RecordLevel,
    /// Serve the run live over the Foxglove WebSocket protocol (default 127.0.0.1:8765).
    #[arg(long, num_args = 0..=1, default_missing_value = DEFAULT_VIEW_ADDR)]
    pub view: Option<std::net::SocketAddr>,
    // --- end issue 16 ---
    // --- issue 17: agents on other hosts (crate::runtime::remote) ---
    /// Robots whose agents run on hosts that `orchestrator join` this run, e.g. `2` or
    /// `3,4,5`; the others run here.
    #[arg(long, value_delimiter = ',')]
    pub remote: Vec<usize>,
    /// Where this run's bridge listens for joined hosts, e.g. tcp/0.0.0.0:7447 (needed with
    /// --remote).
    #[arg(long)]
    pub zenoh_listen: Option<String>,
}

impl UpArgs {
    /// Every flag at its default.
    pub fn defaults() -> Result<UpArgs, clap::Error> {
        UpArgs::try_parse_from(["up"])
    }

    pub fn startup_timeout(&self) -> Duration {
        Duration::from_secs(self.startup_timeout_s)
    }

    /// The arguments after `up` that parse back into `self` (`--flag=value`, as
    /// [`ipc_types::cli`] writes the children's); `world` is left out when `map` is set.
    pub fn to_args(&self) -> Vec<OsString> {
        let mut a: Vec<OsString> = Vec::new();
        let mut value = |flag: &str, v: &dyn AsRef<std::ffi::OsStr>| {
            let mut arg = OsString::from(format!("--{flag}="));
            arg.push(v.as_ref());
            a.push(arg);
        };
        value("robots", &self.robots.to_string());
        match &self.map {
            Some(m) => value("map", m),
            None => value("world", &self.world),
        }
        if let Some(s) = &self.starts {
            value("starts", s);
        }
        value("seed", &self.seed.to_string());
        value("strategy", &self.strategy.as_str());
        value("localization", &self.localization.as_str());
        value("mapping", &self.mapping.as_str());
        value("max-sim-time", &self.max_sim_time_s.to_string());
        if let Some(p) = self.restart.to_possible_value() {
            value("restart", &p.get_name());
        }
        value("max-restarts", &self.max_restarts.to_string());
        if let Some(c) = &self.chaos {
            value("chaos", &c.to_string());
        }
        if let Some(o) = &self.out {
            value("out", o);
        }
        if let Some(f) = self.real_time {
            value("real-time", &f.to_string());
        }
        if let Some(c) = &self.config {
            value("config", c);
        }
        value("startup-timeout", &self.startup_timeout_s.to_string());
        // issue 16
        if let Some(p) = self.record.to_possible_value() {
            value("record", &p.get_name());
        }
        if let Some(addr) = self.view {
            value("view", &addr.to_string());
        }
        if !self.remote.is_empty() {
            let r: Vec<String> = self.remote.iter().map(|r| r.to_string()).collect();
            value("remote", &r.join(","));
        }
        if let Some(l) = &self.zenoh_listen {
            value("zenoh-listen", l);
        }
        if self.quiet {
            a.push("--quiet".into());
        }
        a
    }

    /// `--remote` and `--zenoh-listen` make sense together and with the team.
    pub fn check_remote(&self) -> Result<()> {
        if self.remote.is_empty() {
            anyhow::ensure!(
                self.zenoh_listen.is_none(),
                "--zenoh-listen without --remote: no agent runs on another host"
            );
            return Ok(());
        }
        if cfg!(not(feature = "remote")) {
            return Err(crate::runtime::remote::not_built().context("--remote"));
        }
        anyhow::ensure!(
            self.zenoh_listen.is_some(),
            "--remote needs --zenoh-listen tcp/HOST:PORT (where joined hosts connect)"
        );
        if let Some(r) = self.remote.iter().find(|&&r| r >= self.robots) {
            anyhow::bail!(
                "--remote {r}: the team has robots 0..{}",
                self.robots.saturating_sub(1)
            );
        }
        anyhow::ensure!(
            self.chaos.is_none(),
            "--chaos with --remote is not supported: faults are injected by pid on this host"
        );
        Ok(())
    }
}

/// A run resolved from its [`UpArgs`]: what the supervisor starts and the evaluation reads.
pub struct RunPlan {
    pub args: UpArgs,
    pub world: World,
    /// The built-in world's name, or the map file's world name.
    pub world_label: String,
    /// True start poses in `world` (they define each agent's `odom` frame).
    pub starts: Vec<Pose2>,
    pub sim_cfg: SimConfig,
    /// `sim-config.json` in the run folder, read by both children.
    pub sim_cfg_path: PathBuf,
    pub run_dir: PathBuf,
    pub run_id: String,
    pub bus: BusSpec,
}

impl RunPlan {
    pub fn robots(&self) -> usize {
        self.args.robots
    }

    pub fn logs_dir(&self) -> PathBuf {
        self.run_dir.join("logs")
    }

    pub fn checkpoint_dir(&self) -> PathBuf {
        self.run_dir.join("checkpoints")
    }
}

/// The world, its start poses and the simulation config of a run.
pub struct ResolvedWorld {
    pub world: World,
    /// `Some(name)` for a built-in world.
    pub builtin: Option<String>,
    pub starts: Vec<Pose2>,
    pub sim_cfg: SimConfig,
}

/// Resolves the world, its start poses and the simulation config; errors are the user's.
pub fn resolve_world(args: &UpArgs) -> Result<ResolvedWorld> {
    let (world, builtin) = match &args.map {
        Some(p) => (World::load_yaml(p)?, None),
        None => (World::builtin(&args.world)?, Some(args.world.clone())),
    };
    let sim_cfg: SimConfig = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read config {}", p.display()))?;
            serde_json::from_str(&text).with_context(|| {
                format!("config {} is invalid (JSON, SimConfig fields)", p.display())
            })?
        }
        None => {
            let mut cfg = SimConfig::default();
            cfg.clock = cfg.clock.for_team(args.robots);
            cfg
        }
    };
    anyhow::ensure!(
        (1..=MAX_ROBOTS).contains(&args.robots),
        "--robots must be between 1 and {MAX_ROBOTS}"
    );
    let starts = match &args.starts {
        Some(s) => starts::parse_starts(s)?,
        None => starts::default_starts(
            &world,
            builtin.as_deref(),
            args.robots,
            args.seed,
            sim_cfg.robot.radius_m,
        )?,
    };
    anyhow::ensure!(
        starts.len() == args.robots,
        "--starts gives {} poses for --robots {}",
        starts.len(),
        args.robots
    );
    starts::validate_starts(&world, &starts, sim_cfg.robot.radius_m)?;
    Ok(ResolvedWorld {
        world,
        builtin,
        starts,
        sim_cfg,
    })
}

/// Resolves the run and prepares its folder: `logs/` (and the orchestrator's log file),
/// `maps/`, `trajectories/`, an empty `checkpoints/`, `sim-config.json`.
pub fn prepare(args: UpArgs) -> Result<RunPlan> {
    args.check_remote()?;
    let ResolvedWorld {
        world,
        builtin,
        starts,
        sim_cfg,
    } = resolve_world(&args)?;
    let world_label = builtin.unwrap_or_else(|| world.name.clone());
    let run_id = run_id(args.seed);
    let run_dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&run_id));
    for sub in ["logs", "maps", "trajectories"] {
        std::fs::create_dir_all(run_dir.join(sub))
            .with_context(|| format!("cannot create {}", run_dir.join(sub).display()))?;
    }
    if let Err(e) = ipc_types::logging::init(Some(&run_dir.join("logs").join("orchestrator.jsonl")))
    {
        eprintln!("orchestrator: cannot open its log file: {e}");
    }
    // A reused --out folder must not hand old checkpoints to the new agents.
    let ckpt_dir = run_dir.join("checkpoints");
    remove_dir_if_any(&ckpt_dir)?;
    std::fs::create_dir_all(&ckpt_dir)
        .with_context(|| format!("cannot create {}", ckpt_dir.display()))?;
    let sim_cfg_path = run_dir.join("sim-config.json");
    std::fs::write(&sim_cfg_path, serde_json::to_vec_pretty(&sim_cfg)?)
        .with_context(|| format!("cannot write {}", sim_cfg_path.display()))?;
    let bus = BusSpec {
        prefix: fresh_prefix(),
        root_path: format!("/tmp/seal-iox2/{run_id}/"),
        robots: args.robots,
    };
    Ok(RunPlan {
        args,
        world,
        world_label,
        starts,
        sim_cfg,
        sim_cfg_path,
        run_dir,
        run_id,
        bus,
    })
}

/// `YYYYMMDD-HHMMSS-s<seed>-<4 hex digits>` (UTC).
fn run_id(seed: u64) -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    let secs = now.as_secs() as i64;
    let (y, m, d) = civil_from_days(secs.div_euclid(86_400));
    let sod = secs.rem_euclid(86_400);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}-s{seed}-{:04x}",
        sod / 3600,
        (sod / 60) % 60,
        sod % 60,
        (std::process::id() ^ now.subsec_nanos()) & 0xffff
    )
}

/// Days since 1970-01-01 → (year, month, day) (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (if m <= 2 { y + 1 } else { y }, m, d)
}

/// A short iceoryx2 prefix unique to this run (time and pid hashed).
pub(crate) fn fresh_prefix() -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in now
        .as_nanos()
        .to_le_bytes()
        .iter()
        .chain(std::process::id().to_le_bytes().iter())
    {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    format!("seal_{:08x}_", h as u32)
}

/// Removes a folder tree; one that does not exist is fine.
pub(crate) fn remove_dir_if_any(dir: &std::path::Path) -> Result<()> {
    match std::fs::remove_dir_all(dir) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e).with_context(|| format!("cannot remove {}", dir.display())),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(20_801), (2026, 12, 14));
    }

    #[test]
    fn prefixes_are_short_and_fresh() {
        let a = fresh_prefix();
        std::thread::sleep(Duration::from_millis(2));
        let b = fresh_prefix();
        assert!(a.starts_with("seal_") && a.len() == 14);
        assert_ne!(a, b);
    }

    #[test]
    fn unknown_world_is_a_clear_error() {
        let args = UpArgs {
            world: "atlantis".into(),
            strategy: Strategy::NearestFrontier,
            localization: Localization::KnownStart,
            mapping: Mapping::LogOdds,
            max_sim_time_s: 10.0,
            quiet: true,
            startup_timeout_s: 1,
            ..UpArgs::defaults().unwrap()
        };
        let Err(err) = resolve_world(&args) else {
            panic!("an unknown world must be refused")
        };
        assert!(format!("{err:#}").contains("atlantis"));
    }

    #[test]
    fn remote_without_the_feature_says_how_to_build_it() {
        let args = UpArgs {
            remote: vec![1],
            zenoh_listen: Some("tcp/127.0.0.1:7447".into()),
            ..UpArgs::defaults().unwrap()
        };
        let r = args.check_remote();
        if cfg!(feature = "remote") {
            r.unwrap();
        } else {
            let msg = format!("{:#}", r.unwrap_err());
            assert!(msg.contains("--features remote"), "{msg}");
        }
    }

    #[test]
    fn up_args_round_trip() {
        let parse = |a: Vec<OsString>| {
            UpArgs::try_parse_from(std::iter::once(OsString::from("up")).chain(a)).unwrap()
        };
        let d = UpArgs::defaults().unwrap();
        assert_eq!(d.strategy, Strategy::Seal);
        assert_eq!(d.max_sim_time_s, 1800.0);
        assert_eq!(parse(d.to_args()), d);
        let x = UpArgs {
            robots: 2,
            map: Some("/tmp/my maps/two rooms.yaml".into()),
            starts: Some("-1.5,2,0;0.5,-2.5,-3".into()),
            seed: 9,
            strategy: Strategy::Rrt,
            localization: Localization::Odometry,
            mapping: Mapping::LogOdds,
            max_sim_time_s: 600.5,
            restart: RestartPolicy::OnFailure,
            max_restarts: 7,
            chaos: Some(
                "kill-agent-every=10s,kill-world-every=1m,signal=TERM,seed=4"
                    .parse()
                    .unwrap(),
            ),
            out: Some("/tmp/bench dir/trial-1".into()),
            real_time: Some(2.5),
            config: Some("-odd.json".into()),
            quiet: true,
            startup_timeout_s: 5,
            record: RecordLevel::Full,
            view: Some("127.0.0.1:9001".parse().unwrap()),
            ..d
        };
        assert_eq!(parse(x.to_args()), x);
        let bare = UpArgs::try_parse_from(["up", "--view", "--quiet"]).unwrap();
        assert_eq!(bare.view, Some(DEFAULT_VIEW_ADDR.parse().unwrap()));
        assert_eq!(d.record, RecordLevel::Light);
    }
}
