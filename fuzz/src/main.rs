//! `seal-fuzz`: the structure-aware fuzzer (see the library docs).

use std::time::Duration;

use anyhow::bail;
use clap::Parser;
use seal_fuzz::gen::Generator;
use seal_fuzz::lane::LaneConfig;
use seal_fuzz::Options;

#[global_allocator]
static ALLOC: seal_fuzz::alloc::PeakAlloc = seal_fuzz::alloc::PeakAlloc;

/// Structure-aware fuzzing of share envelopes (through a receiving agent), tile files,
/// checkpoints and map files.
#[derive(Parser, Debug)]
#[command(name = "seal-fuzz")]
struct Args {
    /// Number of cases.
    #[arg(long, default_value_t = 1_000_000)]
    cases: u64,
    /// Seed of the run.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// First case index (to replay a reported case).
    #[arg(long, default_value_t = 0)]
    from: u64,
    /// Run only this generator's cases (repeatable).
    #[arg(long = "generator", value_name = "NAME")]
    generators: Vec<String>,
    /// Decode only: no agent lane.
    #[arg(long)]
    no_agent: bool,
    /// Cases per agent step.
    #[arg(long, default_value_t = 78)]
    step_every: u64,
    /// Steps per agent before a fresh one.
    #[arg(long, default_value_t = 60)]
    agent_steps: u64,
    /// A case running longer than this (ms) is a hang: the process exits with 3.
    #[arg(long, default_value_t = 10_000)]
    hang_ms: u64,
    /// Progress on stderr every this many cases.
    #[arg(long, default_value_t = 0)]
    progress: u64,
    /// Parallel jobs (default: the available cores, at most 2); the figures do not depend
    /// on it.
    #[arg(long)]
    jobs: Option<usize>,
    /// Directory for the fixture files (default: /dev/shm when present, else the temp dir).
    #[arg(long)]
    tmp_dir: Option<std::path::PathBuf>,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let mut only = Vec::new();
    for name in &args.generators {
        match Generator::from_name(name) {
            Some(g) => only.push(g),
            None => bail!(
                "unknown generator {name:?}; known: {}",
                Generator::ALL.map(|g| g.name()).join(", ")
            ),
        }
    }
    if args.step_every == 0 || args.agent_steps == 0 {
        bail!("--step-every and --agent-steps must be positive");
    }
    let opts = Options {
        seed: args.seed,
        from: args.from,
        cases: args.cases,
        only,
        agent_lane: !args.no_agent,
        lane: LaneConfig {
            span: args.step_every * args.agent_steps,
            step_every: args.step_every,
        },
        hang: Duration::from_millis(args.hang_ms),
        progress_every: args.progress,
        tmp_base: args.tmp_dir,
        jobs: args
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get().min(2))),
        ..Options::default()
    };
    let summary = seal_fuzz::run(&opts)?;
    print!("{summary}");
    if !summary.clean() {
        std::process::exit(1);
    }
    Ok(())
}
