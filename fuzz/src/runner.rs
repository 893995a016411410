//! The case loop: every case under `catch_unwind` with its panic message and location
//! captured, timed, its allocations measured, and watched by a thread that ends the
//! process (exit code 3) naming the case when one runs past the hang budget.

use std::cell::RefCell;
use std::panic::{self, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use ipc_types::envelope::{self, EnvelopeError, EnvelopeHeader, ShareBody};
use rand::Rng;

use crate::alloc;
use crate::gen::wire::{self, EnvCase, Expect};
use crate::gen::{body, case_rng, files, maps, Generator, Outcome};
use crate::lane::{Lane, LaneConfig};
use crate::oracle::{self, ErrKind};
use crate::summary::{Failure, FailureKind, Summary};

/// What to run.
#[derive(Debug, Clone)]
pub struct Options {
    pub seed: u64,
    /// First case index (replays start here).
    pub from: u64,
    pub cases: u64,
    /// Only these generators (all when empty); the others' cases are skipped.
    pub only: Vec<Generator>,
    /// The agent lane (off: decoding and the file readers only).
    pub agent_lane: bool,
    pub lane: LaneConfig,
    /// A case running longer than this ends the process.
    pub hang: Duration,
    /// Failures kept with details (all are counted).
    pub max_reports: usize,
    /// Progress on stderr every this many cases (0: none).
    pub progress_every: u64,
    /// Parallel jobs (each takes whole lane spans; the figures do not depend on it).
    pub jobs: usize,
    /// Where the fixture directory is made (default: `/dev/shm` when present — the
    /// checkpoint cases write and rename files, which a disk turns into I/O waits — else
    /// the system temp dir).
    pub tmp_base: Option<PathBuf>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            seed: 1,
            from: 0,
            cases: 1_000_000,
            only: Vec::new(),
            agent_lane: true,
            lane: LaneConfig::default(),
            hang: Duration::from_secs(10),
            max_reports: 20,
            progress_every: 0,
            tmp_base: None,
            jobs: 1,
        }
    }
}

/// Largest single allocation a case of `g` may make (bytes). The envelope decoder
/// reserves [`envelope::MAX_BODY_DECOMPRESSED`] for zstd by design, the file readers
/// their 64 MiB limits; a map parse gets what its input justifies (returned with it).
fn alloc_budget(g: Generator) -> usize {
    match g {
        Generator::TileFile | Generator::Checkpoint => 80 << 20,
        Generator::MapYaml => 16 << 20,
        _ => 2 * envelope::MAX_BODY_DECOMPRESSED,
    }
}

const STEP_SALT: u64 = 0x5354_4550;

/// The watchdog's view of the case in flight.
struct Activity {
    base: Instant,
    /// Nanoseconds since `base` when the case started, 0 when idle.
    started: AtomicU64,
    case: AtomicU64,
    /// Index into `Generator::ALL`, or `u64::MAX` for an agent step.
    what: AtomicU64,
    done: AtomicBool,
}

impl Activity {
    fn begin(&self, case: u64, what: u64) {
        self.case.store(case, Ordering::Relaxed);
        self.what.store(what, Ordering::Relaxed);
        let ns = self.base.elapsed().as_nanos().max(1) as u64;
        self.started.store(ns, Ordering::Release);
    }
    fn end(&self) {
        self.started.store(0, Ordering::Release);
    }
}

fn watchdog(
    activities: Vec<Arc<Activity>>,
    hang: Duration,
    seed: u64,
    lane: LaneConfig,
    dir: PathBuf,
) {
    while !activities.iter().all(|a| a.done.load(Ordering::Relaxed)) {
        std::thread::sleep(Duration::from_millis(50));
        for activity in &activities {
            check(activity, hang, seed, lane, &dir);
        }
    }
}

fn check(activity: &Activity, hang: Duration, seed: u64, lane: LaneConfig, dir: &Path) {
    let started = activity.started.load(Ordering::Acquire);
    if started == 0 {
        return;
    }
    let now = activity.base.elapsed().as_nanos() as u64;
    if now.saturating_sub(started) > hang.as_nanos() as u64 {
        let case = activity.case.load(Ordering::Relaxed);
        let what = activity.what.load(Ordering::Relaxed);
        let (name, replay) = if what == u64::MAX {
            let s = lane.span_start(case);
            (
                "agent step".to_string(),
                format!("--seed {seed} --from {s} --cases {}", case - s + 1),
            )
        } else {
            (
                Generator::ALL[what as usize].name().to_string(),
                format!("--seed {seed} --from {case} --cases 1"),
            )
        };
        eprintln!(
            "seal-fuzz: HANG: case {case} ({name}) has run for more than {:.1} s; replay with {replay}",
            hang.as_secs_f64()
        );
        // `exit` runs no destructors: remove the fixtures here.
        if let Err(e) = std::fs::remove_dir_all(dir) {
            eprintln!("seal-fuzz: could not remove {}: {e}", dir.display());
        }
        std::process::exit(3);
    }
}

thread_local! {
    /// This thread's last panic message and location, kept by the hook instead of printed.
    static LAST_PANIC: RefCell<Option<String>> = const { RefCell::new(None) };
}

fn install_hook() {
    panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "(non-string panic payload)".into());
        let loc = info
            .location()
            .map(|l| format!("{}:{}", l.file(), l.line()))
            .unwrap_or_default();
        LAST_PANIC
            .try_with(|p| *p.borrow_mut() = Some(format!("{msg} at {loc}")))
            .ok();
    }));
}

fn take_panic() -> String {
    LAST_PANIC
        .with(|p| p.borrow_mut().take())
        .unwrap_or_else(|| "(no message)".into())
}

/// The envelope of an envelope generator's case, and any violation found building it.
fn envelope_case(
    g: Generator,
    rng: &mut impl Rng,
    ctx: &crate::gen::Ctx,
    case: u64,
) -> (EnvCase, Option<String>) {
    let check_encoder = case % 16 < Generator::ALL.len() as u64;
    match g {
        Generator::ValidBody => {
            let h = body::plausible_header(rng, ctx);
            let b = body::valid_body(rng, ctx, &h);
            wire::structured(rng, h, b, true)
        }
        Generator::Tiles => {
            let (h, b) = body::hostile_tiles(rng, ctx);
            wire::structured(rng, h, b, check_encoder)
        }
        Generator::Trajectory => {
            let (h, b) = body::hostile_trajectory(rng, ctx);
            wire::structured(rng, h, b, check_encoder)
        }
        Generator::Frames => {
            let (h, b) = body::hostile_frames(rng, ctx);
            wire::structured(rng, h, b, check_encoder)
        }
        Generator::Resync => {
            let (h, b) = body::hostile_resync(rng, ctx);
            let (mut c, v) = wire::structured(rng, h, b, check_encoder);
            if rng.gen_range(0..8) == 0 {
                c.service = rng.gen_range(0..crate::lane::ROBOTS + 1);
            }
            (c, v)
        }
        Generator::Header => (wire::header_edits(rng, ctx), None),
        Generator::BodyBytes => (wire::body_bytes(rng, ctx), None),
        Generator::BincodeBytes => (wire::bincode_bytes(rng, ctx), None),
        _ => (wire::zstd_frames(rng, ctx), None),
    }
}

/// Judges a decode against its expectation.
fn judge(expect: &Expect, got: &Result<(EnvelopeHeader, ShareBody), EnvelopeError>) -> Outcome {
    let stage = match got {
        Ok(_) => "accepted",
        Err(e) => ErrKind::of(e).name(),
    };
    match (expect, got) {
        (Expect::Exact(h, b), Ok((h2, b2))) => {
            if h == h2 && **b == *b2 {
                Outcome::at(stage)
            } else {
                Outcome::violated(stage, "decoded to something else than was encoded")
            }
        }
        (Expect::Exact(..), Err(e)) => {
            Outcome::violated(stage, format!("refused a valid envelope: {e}"))
        }
        (Expect::Err(k), Err(e)) if ErrKind::of(e) == *k => Outcome::at(stage),
        (Expect::Err(k), Err(e)) => {
            Outcome::violated(stage, format!("expected a {} error, got: {e}", k.name()))
        }
        (Expect::Err(k), Ok(_)) => {
            Outcome::violated(stage, format!("accepted, expected a {} error", k.name()))
        }
        (Expect::AnyErr, Ok(_)) => {
            Outcome::violated(stage, "accepted an envelope that must be refused")
        }
        (_, Err(_)) => Outcome::at(stage),
        (Expect::Any, Ok((h, b))) => {
            if let Some(v) = oracle::body_violation(b) {
                return Outcome::violated(
                    stage,
                    format!("accepted a body that breaks the contract: {v}"),
                );
            }
            // What was accepted survives a round trip unchanged.
            match envelope::encode(h, b, 1).map(|bytes| envelope::decode(&bytes)) {
                Ok(Ok((h2, b2))) if h2 == *h && b2 == *b => Outcome::at(stage),
                Err(EnvelopeError::EncodeTooLarge(_)) => Outcome::at(stage),
                _ => Outcome::violated(stage, "an accepted body does not survive a round trip"),
            }
        }
    }
}

/// Everything a case may touch besides its random stream.
struct Env {
    lane: Option<Lane>,
    maps: maps::MapDir,
    ck_dir: std::path::PathBuf,
}

/// Runs one case; returns its outcome and its allocation budget.
fn run_case(
    g: Generator,
    rng: &mut rand_chacha::ChaCha8Rng,
    case: u64,
    env: &mut Env,
    lane_cfg: &LaneConfig,
) -> (Outcome, usize) {
    let budget = alloc_budget(g);
    match g {
        Generator::TileFile => (files::tile_file(rng), budget),
        Generator::Checkpoint => (files::checkpoint_file(rng, &env.ck_dir, case), budget),
        Generator::MapPgm => maps::map_pgm(rng, &env.maps, case),
        Generator::MapYaml => (maps::map_yaml(rng, &env.maps), budget),
        _ => {
            let ctx = lane_cfg.ctx(case);
            let (c, built) = envelope_case(g, rng, &ctx, case);
            let got = envelope::decode(&c.bytes);
            let mut outcome = judge(&c.expect, &got);
            if let Some(v) = built {
                outcome.violation.get_or_insert(v);
            }
            if let Some(lane) = &mut env.lane {
                if got.is_ok() || rng.gen_range(0..8) == 0 {
                    lane.offer(case, c.service, &c.bytes, got.is_ok());
                }
            }
            (outcome, budget)
        }
    }
}

/// Runs the cases of `opts`; `Err` only when the fixtures cannot be set up.
pub fn run(opts: &Options) -> anyhow::Result<Summary> {
    let base = opts.tmp_base.clone().unwrap_or_else(|| {
        let shm = PathBuf::from("/dev/shm");
        if shm.is_dir() {
            shm
        } else {
            std::env::temp_dir()
        }
    });
    let tmp = tempfile::Builder::new()
        .prefix("seal-fuzz-")
        .tempdir_in(&base)
        .with_context(|| format!("cannot create the fuzzer's temp dir in {}", base.display()))?;
    run_in(opts, tmp.path())
}

/// The cases of job `job` of `jobs`: whole lane spans, every `jobs`-th one, so each span's
/// agent sees its cases in order and the figures do not depend on the number of jobs.
fn job_cases(opts: &Options, job: u64, jobs: u64) -> impl Iterator<Item = u64> + '_ {
    let span = opts.lane.span;
    let end = opts.from + opts.cases;
    (opts.from / span..end.div_ceil(span))
        .filter(move |s| s % jobs == job)
        .flat_map(move |s| (s * span).max(opts.from)..((s + 1) * span).min(end))
}

fn run_in(opts: &Options, dir: &Path) -> anyhow::Result<Summary> {
    let jobs = opts.jobs.max(1) as u64;
    let activities: Vec<Arc<Activity>> = (0..jobs)
        .map(|_| {
            Arc::new(Activity {
                base: Instant::now(),
                started: AtomicU64::new(0),
                case: AtomicU64::new(0),
                what: AtomicU64::new(0),
                done: AtomicBool::new(false),
            })
        })
        .collect();
    let dog = {
        let a = activities.clone();
        let (hang, seed, lane, dir) = (opts.hang, opts.seed, opts.lane, dir.to_path_buf());
        std::thread::spawn(move || watchdog(a, hang, seed, lane, dir))
    };
    let previous_hook = panic::take_hook();
    install_hook();
    let done = AtomicU64::new(0);
    let started = Instant::now();
    let results: Vec<anyhow::Result<Summary>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..jobs)
            .map(|j| {
                let activity = activities[j as usize].clone();
                let done = &done;
                let dir = dir.join(format!("job-{j}"));
                scope.spawn(move || run_job(opts, j, jobs, &dir, &activity, done, started))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(anyhow::anyhow!("a fuzzing job panicked outside a case"))
                })
            })
            .collect()
    });
    for a in &activities {
        a.done.store(true, Ordering::Relaxed);
    }
    if dog.join().is_err() {
        eprintln!("seal-fuzz: the hang watchdog panicked");
    }
    panic::set_hook(previous_hook);
    let mut s = Summary {
        seed: opts.seed,
        from: opts.from,
        hang_budget: opts.hang,
        jobs: jobs as usize,
        alloc_measured: alloc::installed(),
        ..Summary::default()
    };
    for r in results {
        s.merge(r?);
    }
    s.failures.sort_by_key(|f| f.case);
    s.failures.truncate(opts.max_reports);
    s.wall = started.elapsed();
    Ok(s)
}

fn fail(s: &mut Summary, max_reports: usize, f: Failure) {
    match f.kind {
        FailureKind::Panic => s.panics += 1,
        FailureKind::Violation => s.violations += 1,
        FailureKind::Allocation => s.allocations += 1,
    }
    if s.failures.len() < max_reports {
        s.failures.push(f);
    }
}

fn run_job(
    opts: &Options,
    job: u64,
    jobs: u64,
    dir: &Path,
    activity: &Activity,
    done: &AtomicU64,
    started: Instant,
) -> anyhow::Result<Summary> {
    let ck_dir = dir.join("checkpoints");
    std::fs::create_dir_all(&ck_dir)
        .with_context(|| format!("cannot create {}", ck_dir.display()))?;
    let map_dir = maps::MapDir::new(dir)
        .with_context(|| format!("cannot set up map fixtures in {}", dir.display()))?;
    let selected = |g: Generator| opts.only.is_empty() || opts.only.contains(&g);
    let lane_on = opts.agent_lane
        && Generator::ALL
            .iter()
            .any(|&g| g.is_envelope() && selected(g));
    let mut env = Env {
        lane: lane_on.then(|| Lane::new(opts.lane)),
        maps: map_dir,
        ck_dir,
    };
    let mut s = Summary::default();
    for case in job_cases(opts, job, jobs) {
        let g = Generator::of_case(case);
        if selected(g) {
            run_one(opts, g, case, &mut env, activity, &mut s);
        }
        if let Some(lane) = &mut env.lane {
            if lane.cfg.steps_after(case) {
                step_lane(opts, lane, case, activity, &mut s);
            }
        }
        s.cases += 1;
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        if opts.progress_every > 0 && n.is_multiple_of(opts.progress_every) {
            eprintln!(
                "seal-fuzz: {n} cases, {:.1} s, {} panics and {} violations in job {job}",
                started.elapsed().as_secs_f64(),
                s.panics,
                s.violations
            );
        }
    }
    if let Some(lane) = &mut env.lane {
        lane.finish();
        s.lane = Some((lane.cfg, lane.stats));
    }
    Ok(s)
}

/// One generator case, measured.
fn run_one(
    opts: &Options,
    g: Generator,
    case: u64,
    env: &mut Env,
    activity: &Activity,
    s: &mut Summary,
) {
    let gi = Generator::ALL.iter().position(|&x| x == g).unwrap_or(0) as u64;
    if let Some(lane) = &mut env.lane {
        // Agent creation is not the case's work.
        lane.prepare(case);
    }
    let mut rng = case_rng(opts.seed, case);
    let live0 = alloc::reset();
    activity.begin(case, gi);
    let t0 = Instant::now();
    let lane_cfg = opts.lane;
    let r = panic::catch_unwind(AssertUnwindSafe(|| {
        run_case(g, &mut rng, case, env, &lane_cfg)
    }));
    let dt = t0.elapsed();
    activity.end();
    let (largest, peak) = alloc::window(live0);
    let st = s.gens.entry(g).or_default();
    st.cases += 1;
    st.time += dt;
    if dt > st.max_time {
        st.max_time = dt;
        st.max_case = case;
    }
    st.largest_alloc = st.largest_alloc.max(largest);
    st.peak_live = st.peak_live.max(peak);
    let replay = format!("--seed {} --from {case} --cases 1", opts.seed);
    let failure = |kind, message| Failure {
        case,
        what: g.name().into(),
        kind,
        message,
        replay: replay.clone(),
    };
    match r {
        Ok((outcome, budget)) => {
            *st.stages.entry(outcome.stage).or_insert(0) += 1;
            if let Some(v) = outcome.violation {
                fail(s, opts.max_reports, failure(FailureKind::Violation, v));
            }
            if alloc::installed() && largest > budget {
                let m = format!("one allocation of {largest} bytes, over the budget of {budget}");
                fail(s, opts.max_reports, failure(FailureKind::Allocation, m));
            }
        }
        Err(_) => {
            *st.stages.entry("PANIC").or_insert(0) += 1;
            if let Some(lane) = &mut env.lane {
                lane.discard();
            }
            fail(
                s,
                opts.max_reports,
                failure(FailureKind::Panic, take_panic()),
            );
        }
    }
}

/// One agent step of the lane, measured.
fn step_lane(opts: &Options, lane: &mut Lane, case: u64, activity: &Activity, s: &mut Summary) {
    let mut rng = case_rng(opts.seed ^ STEP_SALT, case);
    activity.begin(case, u64::MAX);
    let t0 = Instant::now();
    let r = panic::catch_unwind(AssertUnwindSafe(|| lane.step(&mut rng, case)));
    let dt = t0.elapsed();
    activity.end();
    s.step_time += dt;
    if dt > s.step_max {
        s.step_max = dt;
        s.step_max_case = case;
    }
    if r.is_err() {
        lane.discard();
        let start = lane.cfg.span_start(case);
        let f = Failure {
            case,
            what: format!("agent step at tick {}", lane.cfg.tick_of(case)),
            kind: FailureKind::Panic,
            message: take_panic(),
            replay: format!(
                "--seed {} --from {start} --cases {}",
                opts.seed,
                case - start + 1
            ),
        };
        fail(s, opts.max_reports, f);
    }
}
