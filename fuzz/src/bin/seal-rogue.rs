//! `seal-rogue`: a rogue process inside a live run (issue 14, item 5). It joins the run's
//! iceoryx2 domain as one more node and publishes, on one agent's share and status
//! services, what no agent would send: share envelopes from the fuzzer's header, body,
//! bincode and zstd generators (well-formed enough to get past the transport, broken where
//! a decoder must notice) and status messages with a wrong robot id, a stranger's pid,
//! non-finite poses or absurd ticks. The run must go on, finish, and count what it refused.
//!
//! ```text
//! seal-rogue --prefix seal_ab12cd34_ --root /tmp/iceoryx2/… --robots 3 --target 1 \
//!     --seconds 20 --period-ms 100
//! ```
//!
//! It prints one line at the end: how many envelopes and statuses it published.

use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use ipc_types::msg::StatusMsg;
use ipc_types::names;
use ipc_types::transport::{self, BusSpec};
use rand::Rng;
use seal_fuzz::gen::{case_rng, wire, Ctx};

/// A rogue publisher on one agent's share and status services.
#[derive(Parser, Debug)]
#[command(name = "seal-rogue")]
struct Args {
    /// iceoryx2 prefix of the run (report `config.json`, or the run registry).
    #[arg(long)]
    prefix: String,
    /// iceoryx2 root folder of the run.
    #[arg(long)]
    root: String,
    /// Team size of the run.
    #[arg(long)]
    robots: usize,
    /// The agent whose services it publishes on.
    #[arg(long, default_value_t = 0)]
    target: usize,
    /// How long it publishes (wall seconds).
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
    /// Pause between two rounds (one envelope and one status each), ms.
    #[arg(long, default_value_t = 100)]
    period_ms: u64,
    /// Seed of the garbage.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    anyhow::ensure!(a.target < a.robots, "--target must be below --robots");
    let spec = BusSpec {
        prefix: a.prefix.clone(),
        root_path: a.root.clone(),
        robots: a.robots,
    };
    let node = spec
        .node("seal-rogue")
        .context("joining the run's iceoryx2 domain")?;
    let share = transport::bytes_publisher(&spec, &node, &names::share(a.target))
        .context("the share service")?;
    let status = transport::publisher::<StatusMsg>(
        &spec,
        &node,
        &names::status(a.target),
        transport::point_to_point(),
    )
    .context("the status service")?;
    let end = Instant::now() + Duration::from_secs_f64(a.seconds.max(0.0));
    let (mut envelopes, mut statuses, mut failed) = (0u64, 0u64, 0u64);
    let mut case = 0u64;
    while Instant::now() < end {
        let mut rng = case_rng(a.seed, case);
        let bytes = garbage_envelope(&mut rng, a.target as u32, a.robots as u32);
        match share.loan_slice_uninit(bytes.len()) {
            Ok(s) => match s.write_from_slice(&bytes).send() {
                Ok(_) => envelopes += 1,
                Err(_) => failed += 1,
            },
            Err(_) => failed += 1,
        }
        match status.send_copy(garbage_status(&mut rng, a.target as u32)) {
            Ok(_) => statuses += 1,
            Err(_) => failed += 1,
        }
        case += 1;
        std::thread::sleep(Duration::from_millis(a.period_ms));
    }
    println!(
        "seal-rogue: published {envelopes} envelopes and {statuses} statuses on agent {}'s services ({failed} sends failed)",
        a.target
    );
    Ok(())
}

/// An envelope a decoder must refuse or sanitize: header edits, mutated compressed or
/// bincode bytes, zstd frame tricks (the fuzzer's generators).
fn garbage_envelope(rng: &mut impl Rng, target: u32, robots: u32) -> Vec<u8> {
    let ctx = Ctx {
        tick: 0,
        me: (target + 1) % robots.max(1),
        robots: robots.max(2),
        restart_tick: u64::MAX,
    };
    let case = match rng.gen_range(0..4) {
        0 => wire::header_edits(rng, &ctx),
        1 => wire::body_bytes(rng, &ctx),
        2 => wire::bincode_bytes(rng, &ctx),
        _ => wire::zstd_frames(rng, &ctx),
    };
    let mut bytes = case.bytes;
    bytes.truncate(ipc_types::limits::MAX_ENVELOPE_BYTES);
    bytes
}

/// A status no incarnation of `target` sent: someone else's id or pid, a tick from the
/// far future, non-finite numbers.
fn garbage_status(rng: &mut impl Rng, target: u32) -> StatusMsg {
    let mut s = StatusMsg {
        robot_id: target,
        state: rng.gen_range(0..8),
        tick: rng.gen(),
        pid: std::process::id(),
        epoch: rng.gen(),
        x_m: f64::NAN,
        y_m: f64::INFINITY,
        yaw_rad: rng.gen(),
        explored_cells: rng.gen(),
        bytes_sent: rng.gen(),
        bytes_received: rng.gen(),
        envelopes_rejected: rng.gen(),
        neighbours: rng.gen(),
        ..StatusMsg::default()
    };
    if rng.gen_bool(0.5) {
        s.robot_id = rng.gen();
    }
    s
}
