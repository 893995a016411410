//! The recorder: a thread that turns the observer's [`Event`]s into messages on the
//! channels of [`topics`] and logs them to one `foxglove::Context` whose sinks are the
//! MCAP file and (with `--view`) the live server.
//!
//! The observer only copies (a few statuses, the radio views, at the map rate a clone of a
//! changed map) and sends; encoding, compression and the file are here. The queue is
//! bounded and a full queue blocks the observer, so a recording never loses data — it can
//! only slow the lockstep, which never changes what the run computes.
//!
//! Durability: the MCAP writer finishes a chunk every ~1 MiB and the recorder flushes at
//! least every [`FLUSH_EVERY`]; teardown (normal end, `down`, Ctrl-C/SIGTERM) writes the
//! summary and footer. After a `kill -9` of the orchestrator the file lacks its summary
//! (and the last, unflushed chunk): Foxglove and `mcap` readers still read the chunks
//! before it, and `orchestrator replay` reads such a file too.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use foxglove::messages::{FrameTransforms, Grid, LaserScan, Log, PoseInFrame, SceneUpdate};
use foxglove::{Channel, Context, McapWriteOptions, McapWriterHandle, RawChannel, Schema};
use ipc_types::msg::{RadioMsg, StatusMsg};
use ipc_types::tiles::TileStore;
use ipc_types::Pose2;
use thiserror::Error;
use tracing::{info, warn};

use crate::evaluation::figures::series_colour;
use crate::recording::live::{LiveError, LiveServer};
use crate::recording::sample::{
    map_fingerprint, Event, FinalSample, LogLine, RobotSample, RunHeader, TickSample,
};
use crate::recording::schemas::json::{
    finite, AgentMetrics, RadioLinkView, RadioView, TeamProgress, METRICS_SCHEMA, PROGRESS_SCHEMA,
    RADIO_SCHEMA,
};
use crate::recording::schemas::scene::{self, Link, RobotMark};
use crate::recording::schemas::{self as fx, grids};
use crate::recording::{
    sim_nanos, topics, Rates, RecordLevel, METRICS_EVERY_TICKS, WORLD_MAP_EVERY_TICKS,
};

/// Ticks the observer may run ahead of the recorder before it waits.
const QUEUE_TICKS: usize = 256;
/// The file is flushed (current chunk finished) at least this often.
const FLUSH_EVERY: Duration = Duration::from_secs(10);
/// Topic of the run description (one JSON message at the start).
pub const RUN_INFO: &str = "/run/info";

/// What to record and serve.
#[derive(Debug, Clone)]
pub struct RecorderOptions {
    pub level: RecordLevel,
    /// The MCAP file (`None`: no recording).
    pub file: Option<PathBuf>,
    /// Serve live on this address.
    pub view: Option<SocketAddr>,
    pub header: RunHeader,
    /// The run uses the GP map (belief grids are written).
    pub gp: bool,
}

#[derive(Debug, Error)]
pub enum RecorderError {
    #[error("cannot create the recording {path}: {reason}")]
    File { path: PathBuf, reason: String },
    #[error(transparent)]
    Live(#[from] LiveError),
    #[error("cannot start the recorder thread: {0}")]
    Thread(std::io::Error),
}

/// What a finished recording wrote.
#[derive(Debug, Clone, Default)]
pub struct RecordingSummary {
    pub file: Option<PathBuf>,
    pub file_bytes: u64,
    pub messages: u64,
    pub ticks: u64,
    pub live_addr: Option<SocketAddr>,
    pub max_live_clients: usize,
}

enum Msg {
    Event(Event),
    Finish(Box<FinalSample>),
}

/// The observer's handle on the recorder thread.
pub struct Recorder {
    tx: Option<SyncSender<Msg>>,
    worker: Option<JoinHandle<RecordingSummary>>,
    rates: Rates,
    live_addr: Option<SocketAddr>,
}

impl Recorder {
    /// Creates the file and starts the live server (errors are the user's: a folder that
    /// cannot be written, a port in use), then the thread. With neither a file nor a view
    /// there is nothing to start and [`Self::active`] is false.
    pub fn start(opts: RecorderOptions) -> Result<Recorder, RecorderError> {
        let rates = opts.level.rates();
        if opts.file.is_none() && opts.view.is_none() {
            return Ok(Recorder {
                tx: None,
                worker: None,
                rates,
                live_addr: None,
            });
        }
        let ctx = Context::new();
        let mcap = match &opts.file {
            Some(path) => Some(open_file(&ctx, path, &opts)?),
            None => None,
        };
        let live = match opts.view {
            Some(addr) => Some(LiveServer::start(&ctx, addr, server_info(&opts))?),
            None => None,
        };
        let live_addr = live.as_ref().map(|l| l.addr);
        if let Some(a) = live_addr {
            info!("live view on ws://{a} (Foxglove: Open connection → Foxglove WebSocket)");
        }
        let channels = Channels::new(&ctx, &opts, rates);
        let (tx, rx) = mpsc::sync_channel(QUEUE_TICKS);
        let mut w = Writer {
            ch: channels,
            header: opts.header,
            rates,
            mcap,
            file: opts.file,
            live,
            last_flush: Instant::now(),
            messages: 0,
            ticks: 0,
            max_clients: 0,
            fingerprints: HashMap::new(),
            last_estimate_tick: HashMap::new(),
            _ctx: ctx,
        };
        w.write_run_info();
        let worker = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || w.run(rx))
            .map_err(RecorderError::Thread)?;
        Ok(Recorder {
            tx: Some(tx),
            worker: Some(worker),
            rates,
            live_addr,
        })
    }

    /// Whether anything is recorded or served.
    pub fn active(&self) -> bool {
        self.tx.is_some()
    }

    pub fn rates(&self) -> Rates {
        self.rates
    }

    /// Where the live view listens (its port when `--view` asked for port 0).
    pub fn live_addr(&self) -> Option<SocketAddr> {
        self.live_addr
    }

    /// Hands an event to the recorder thread (waits while its queue is full).
    pub fn send(&mut self, e: Event) {
        let Some(tx) = &self.tx else {
            return;
        };
        if tx.send(Msg::Event(e)).is_err() {
            warn!("the recorder thread has stopped; nothing more is recorded");
            self.tx = None;
        }
    }

    /// Writes the final maps and the end, closes the file and stops the live server.
    pub fn finish(mut self, f: FinalSample) -> RecordingSummary {
        if let Some(tx) = self.tx.take() {
            if tx.send(Msg::Finish(Box::new(f))).is_err() {
                warn!("the recorder thread has stopped; the recording lacks the final maps");
            }
        }
        match self.worker.take().map(JoinHandle::join) {
            Some(Ok(s)) => s,
            Some(Err(_)) => {
                warn!("the recorder thread panicked; the recording may lack its end");
                RecordingSummary::default()
            }
            None => RecordingSummary::default(),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // Closing the queue lets the thread finish the file.
        self.tx.take();
        if let Some(w) = self.worker.take() {
            if w.join().is_err() {
                warn!("the recorder thread panicked; the recording may lack its end");
            }
        }
    }
}

fn open_file(
    ctx: &Arc<Context>,
    path: &Path,
    opts: &RecorderOptions,
) -> Result<McapWriterHandle<BufWriter<File>>, RecorderError> {
    let err = |e: &dyn std::fmt::Display| RecorderError::File {
        path: path.to_path_buf(),
        reason: e.to_string(),
    };
    // A reused --out folder: the old recording goes.
    match std::fs::remove_file(path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(err(&e)),
    }
    let handle = ctx
        .mcap_writer_with_options(McapWriteOptions::new().profile(""))
        .create_new_buffered_file(path)
        .map_err(|e| err(&e))?;
    let meta: BTreeMap<String, String> = run_metadata(opts).into_iter().collect();
    if let Err(e) = handle.write_metadata("seal_run", meta) {
        warn!("cannot write the recording's metadata: {e}");
    }
    Ok(handle)
}

/// The run described as key–value pairs (MCAP metadata, the live server's info).
fn run_metadata(opts: &RecorderOptions) -> Vec<(String, String)> {
    let h = &opts.header;
    let starts: Vec<String> = h
        .starts
        .iter()
        .map(|p| format!("{:.4},{:.4},{:.5}", p.x_m, p.y_m, p.yaw_rad))
        .collect();
    vec![
        ("run_id".into(), h.run_id.clone()),
        ("world".into(), h.world.clone()),
        ("robots".into(), h.starts.len().to_string()),
        ("strategy".into(), h.strategy.clone()),
        ("localization".into(), h.localization.clone()),
        ("mapping".into(), h.mapping.clone()),
        ("seed".into(), h.seed.to_string()),
        ("control_period_s".into(), h.dt_s.to_string()),
        ("record".into(), opts.level.as_str().into()),
        ("starts_world".into(), starts.join(";")),
        (
            "time".into(),
            "simulated seconds since the start of the run".into(),
        ),
        (
            "odom_frames".into(),
            "odom_i is placed in world at robot i's true start pose (evaluation placement)".into(),
        ),
    ]
}

fn server_info(opts: &RecorderOptions) -> HashMap<String, String> {
    run_metadata(opts).into_iter().collect()
}

/// The per-robot channels.
struct RobotChannels {
    pose_truth: Channel<PoseInFrame>,
    pose_estimate: Channel<PoseInFrame>,
    map: Channel<Grid>,
    belief: Option<Channel<Grid>>,
    map_fused: Channel<Grid>,
    plan: Channel<SceneUpdate>,
    frontiers: Channel<SceneUpdate>,
    hull: Channel<SceneUpdate>,
    neighbours: Channel<SceneUpdate>,
    scan: Option<Channel<LaserScan>>,
    radio: Arc<RawChannel>,
    metrics: Arc<RawChannel>,
}

/// Every channel of the run, created at the start so a live client sees them all.
struct Channels {
    tf: Channel<FrameTransforms>,
    robots: Channel<SceneUpdate>,
    links: Channel<SceneUpdate>,
    world_map: Channel<Grid>,
    progress: Arc<RawChannel>,
    run_info: Arc<RawChannel>,
    log: Channel<Log>,
    robot: Vec<RobotChannels>,
}

fn json_channel(
    ctx: &Arc<Context>,
    topic: &str,
    name: &str,
    schema: &'static str,
) -> Arc<RawChannel> {
    let built = ctx
        .channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(name, "jsonschema", schema.as_bytes()))
        .build_raw();
    match built {
        Ok(c) => c,
        // Only a missing encoding fails, and it is set above.
        Err(e) => unreachable!("json channel {topic}: {e}"),
    }
}

impl Channels {
    fn new(ctx: &Arc<Context>, opts: &RecorderOptions, rates: Rates) -> Channels {
        let n = opts.header.starts.len();
        let robot = (0..n)
            .map(|i| RobotChannels {
                pose_truth: ctx.channel_builder(topics::pose_truth(i)).build(),
                pose_estimate: ctx.channel_builder(topics::pose_estimate(i)).build(),
                map: ctx.channel_builder(topics::map(i)).build(),
                belief: opts
                    .gp
                    .then(|| ctx.channel_builder(topics::belief(i)).build()),
                map_fused: ctx.channel_builder(topics::map_fused(i)).build(),
                plan: ctx.channel_builder(topics::plan(i)).build(),
                frontiers: ctx.channel_builder(topics::frontiers(i)).build(),
                hull: ctx.channel_builder(topics::hull(i)).build(),
                neighbours: ctx.channel_builder(topics::neighbours(i)).build(),
                scan: rates
                    .scans
                    .then(|| ctx.channel_builder(topics::scan(i)).build()),
                radio: json_channel(ctx, &topics::radio(i), "seal.RadioView", RADIO_SCHEMA),
                metrics: json_channel(
                    ctx,
                    &topics::metrics(i),
                    "seal.AgentMetrics",
                    METRICS_SCHEMA,
                ),
            })
            .collect();
        Channels {
            tf: ctx.channel_builder(topics::TF).build(),
            robots: ctx.channel_builder(topics::ROBOTS).build(),
            links: ctx.channel_builder(topics::LINKS).build(),
            world_map: ctx.channel_builder(topics::WORLD_MAP).build(),
            progress: json_channel(ctx, topics::PROGRESS, "seal.TeamProgress", PROGRESS_SCHEMA),
            run_info: json_channel(
                ctx,
                RUN_INFO,
                "seal.RunInfo",
                r#"{"title": "seal.RunInfo", "type": "object"}"#,
            ),
            log: ctx.channel_builder(topics::LOG).build(),
            robot,
        }
    }
}

/// The recorder thread's state.
struct Writer {
    ch: Channels,
    header: RunHeader,
    rates: Rates,
    mcap: Option<McapWriterHandle<BufWriter<File>>>,
    file: Option<PathBuf>,
    live: Option<LiveServer>,
    last_flush: Instant,
    messages: u64,
    ticks: u64,
    max_clients: usize,
    /// Per robot: the map last written as a grid.
    fingerprints: HashMap<usize, (usize, u64)>,
    /// Per robot: the status tick whose estimate was last written.
    last_estimate_tick: HashMap<usize, u64>,
    _ctx: Arc<Context>,
}

/// Logs `msg` on `ch` at simulated time `t` when some sink listens; counts it.
macro_rules! emit {
    ($w:expr, $ch:expr, $t:expr, $msg:expr) => {{
        let ch = &$ch;
        if ch.has_sinks() {
            ch.log_with_time(&$msg, sim_nanos($t));
            $w.messages += 1;
        }
    }};
}

impl Writer {
    fn run(mut self, rx: Receiver<Msg>) -> RecordingSummary {
        loop {
            match rx.recv_timeout(Duration::from_secs(1)) {
                Ok(Msg::Event(Event::Tick(t))) => self.tick(&t),
                Ok(Msg::Event(Event::Log(l))) => self.log(&l),
                Ok(Msg::Finish(f)) => {
                    self.finish(&f);
                    break;
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            if let Some(l) = &self.live {
                self.max_clients = self.max_clients.max(l.clients());
            }
            if self.last_flush.elapsed() >= FLUSH_EVERY {
                self.flush();
            }
        }
        self.close()
    }

    fn flush(&mut self) {
        self.last_flush = Instant::now();
        if let Some(m) = &self.mcap {
            if let Err(e) = m.flush() {
                warn!("cannot flush the recording: {e}");
            }
        }
    }

    fn close(mut self) -> RecordingSummary {
        let mut file_bytes = 0;
        if let Some(m) = self.mcap.take() {
            match m.close() {
                Ok(_) => {}
                Err(e) => warn!("cannot finish the recording: {e}"),
            }
            if let Some(p) = &self.file {
                file_bytes = std::fs::metadata(p).map_or(0, |m| m.len());
            }
        }
        let live_addr = self.live.as_ref().map(|l| l.addr);
        if let Some(l) = self.live.take() {
            l.stop();
        }
        RecordingSummary {
            file: self.file.clone(),
            file_bytes,
            messages: self.messages,
            ticks: self.ticks,
            live_addr,
            max_live_clients: self.max_clients,
        }
    }

    fn write_run_info(&mut self) {
        let h = &self.header;
        let info = serde_json::json!({
            "run_id": h.run_id,
            "world": h.world,
            "robots": h.starts.len(),
            "strategy": h.strategy,
            "localization": h.localization,
            "mapping": h.mapping,
            "seed": h.seed,
            "control_period_s": h.dt_s,
            "robot_radius_m": h.robot_radius_m,
            "record": {"maps_every_ticks": self.rates.maps_every_ticks,
                       "links_every_ticks": self.rates.links_every_ticks,
                       "scans": self.rates.scans},
            "starts_world": h.starts,
        });
        let bytes = info.to_string().into_bytes();
        if self.ch.run_info.has_sinks() {
            self.ch
                .run_info
                .log_with_meta(&bytes, foxglove::PartialMetadata::with_log_time(0u64));
            self.messages += 1;
        }
    }

    fn raw_json(&mut self, ch: &Arc<RawChannel>, t: f64, v: &impl serde::Serialize) {
        if !ch.has_sinks() {
            return;
        }
        match serde_json::to_vec(v) {
            Ok(b) => {
                ch.log_with_meta(&b, foxglove::PartialMetadata::with_log_time(sim_nanos(t)));
                self.messages += 1;
            }
            Err(e) => warn!("cannot encode a JSON message for {}: {e}", ch.topic()),
        }
    }

    fn log(&mut self, l: &LogLine) {
        let m = fx::log_line(l.sim_time_s, l.warning, &l.name, &l.message);
        emit!(self, self.ch.log, l.sim_time_s, m);
    }

    fn tick(&mut self, s: &TickSample) {
        self.ticks += 1;
        let (k, t) = (s.tick, s.sim_time_s);
        if let Some(l) = &self.live {
            l.broadcast_time(sim_nanos(t));
        }
        self.transforms(s);
        for (i, r) in s.robots.iter().enumerate().take(self.ch.robot.len()) {
            self.robot_tick(i, r, t);
        }
        if k % self.rates.links_every_ticks.max(1) == 0 {
            self.links(s);
        }
        if k % METRICS_EVERY_TICKS == 0 {
            self.metrics(s);
        }
        if k % WORLD_MAP_EVERY_TICKS == 0 {
            if let Some(g) = grids::world_grid(&self.header.world_map, topics::WORLD, t) {
                emit!(self, self.ch.world_map, t, g);
            }
        }
    }

    /// `/tf`: `world → odom_i` (true start), `world → base_i` (truth), `odom_i →
    /// base_est_i` (the last estimate).
    fn transforms(&mut self, s: &TickSample) {
        let t = s.sim_time_s;
        let mut transforms = Vec::with_capacity(3 * s.robots.len());
        for (i, r) in s.robots.iter().enumerate() {
            let start = self.header.starts.get(i).copied().unwrap_or_default();
            transforms.push(fx::frame_transform(
                topics::WORLD,
                &topics::odom(i),
                start,
                t,
            ));
            transforms.push(fx::frame_transform(
                topics::WORLD,
                &topics::base(i),
                r.truth,
                t,
            ));
            if let Some((st, p)) = estimate(r.status.as_ref()) {
                let ts = st as f64 * self.header.dt_s;
                transforms.push(fx::frame_transform(
                    &topics::odom(i),
                    &topics::base_est(i),
                    p,
                    ts,
                ));
            }
        }
        emit!(self, self.ch.tf, t, FrameTransforms { transforms });
    }

    fn robot_tick(&mut self, i: usize, r: &RobotSample, t: f64) {
        let dt = self.header.dt_s;
        let rgb = series_colour(i);
        let odom = topics::odom(i);
        let m = fx::pose_in_frame(topics::WORLD, r.truth, t);
        emit!(self, self.ch.robot[i].pose_truth, t, m);
        if let Some((st, p)) = estimate(r.status.as_ref()) {
            if self.last_estimate_tick.get(&i) != Some(&st) {
                self.last_estimate_tick.insert(i, st);
                let ts = st as f64 * dt;
                let m = fx::pose_in_frame(&odom, p, ts);
                emit!(self, self.ch.robot[i].pose_estimate, ts, m);
            }
        }
        if let (Some(scan), Some(_)) = (&r.scan, &self.ch.robot[i].scan) {
            let ts = scan.tick as f64 * dt;
            let m = fx::laser_scan(&topics::base(i), scan, ts);
            if let Some(ch) = &self.ch.robot[i].scan {
                if ch.has_sinks() {
                    ch.log_with_time(&m, sim_nanos(ts));
                    self.messages += 1;
                }
            }
        }
        for f in &r.viz {
            let ts = f.tick as f64 * dt;
            let u = scene::plan_scene(f, &odom, rgb, ts);
            emit!(self, self.ch.robot[i].plan, ts, u);
            let u = scene::frontiers_scene(f, &odom, rgb, ts);
            emit!(self, self.ch.robot[i].frontiers, ts, u);
            let u = scene::hull_scene(f, &odom, rgb, ts);
            emit!(self, self.ch.robot[i].hull, ts, u);
            let u = scene::neighbours_scene(f, &odom, series_colour, ts);
            emit!(self, self.ch.robot[i].neighbours, ts, u);
        }
        if let Some(map) = &r.map {
            self.map(i, map, t, false);
        }
    }

    /// The own map (and its belief) as grids, unless it is the one written last.
    fn map(&mut self, i: usize, map: &TileStore, t: f64, fused: bool) {
        let odom = topics::odom(i);
        if !fused {
            let fp = map_fingerprint(map);
            if self.fingerprints.get(&i) == Some(&fp) {
                return;
            }
            self.fingerprints.insert(i, fp);
        }
        // The fused map an agent leaves is log-odds only (no GP belief to show).
        let (occ, bel) = if fused {
            (&self.ch.robot[i].map_fused, None)
        } else {
            (&self.ch.robot[i].map, self.ch.robot[i].belief.as_ref())
        };
        let mut n = 0;
        if occ.has_sinks() {
            if let Some(g) = grids::occupancy_grid(map, &odom, t) {
                occ.log_with_time(&g, sim_nanos(t));
                n += 1;
            }
        }
        if let Some(bel) = bel.filter(|c| c.has_sinks()) {
            if let Some(g) = grids::belief_grid(map, &odom, t) {
                bel.log_with_time(&g, sim_nanos(t));
                n += 1;
            }
        }
        self.messages += n;
    }

    /// Links between true positions (either direction in range) and each robot's radio.
    fn links(&mut self, s: &TickSample) {
        let t = s.sim_time_s;
        let heard = |i: usize, j: usize| -> Option<(f64, bool)> {
            let r: &RadioMsg = s.robots.get(i)?.radio.as_ref()?;
            r.links()
                .iter()
                .find(|l| l.peer as usize == j && l.in_range == 1 && l.rssi_dbm.is_finite())
                .map(|l| (l.rssi_dbm as f64, l.delivered == 1))
        };
        let n = s.robots.len();
        let mut links = Vec::new();
        for a in 0..n {
            for b in a + 1..n {
                let (ab, ba) = (heard(a, b), heard(b, a));
                let got: Vec<(f64, bool)> = [ab, ba].into_iter().flatten().collect();
                if got.is_empty() {
                    continue;
                }
                let (ta, tb) = (s.robots[a].truth, s.robots[b].truth);
                links.push(Link {
                    a,
                    b,
                    a_xy: (ta.x_m, ta.y_m),
                    b_xy: (tb.x_m, tb.y_m),
                    rssi_dbm: got.iter().map(|g| g.0).sum::<f64>() / got.len() as f64,
                    delivered: got.iter().any(|g| g.1),
                });
            }
        }
        emit!(self, self.ch.links, t, scene::links_scene(&links, t));
        for (i, r) in s.robots.iter().enumerate().take(self.ch.robot.len()) {
            let Some(radio) = &r.radio else {
                continue;
            };
            let view = RadioView {
                robot: i,
                sim_time_s: t,
                links: radio
                    .links()
                    .iter()
                    .map(|l| RadioLinkView {
                        peer: l.peer,
                        in_range: l.in_range == 1,
                        delivered: l.delivered == 1,
                        rssi_dbm: (l.in_range == 1 && l.rssi_dbm.is_finite()).then_some(l.rssi_dbm),
                    })
                    .collect(),
            };
            let ch = self.ch.robot[i].radio.clone();
            self.raw_json(&ch, t, &view);
        }
    }

    /// Once a second: process metrics, bodies, team progress.
    fn metrics(&mut self, s: &TickSample) {
        let t = s.sim_time_s;
        let marks: Vec<RobotMark<'_>> = s
            .robots
            .iter()
            .enumerate()
            .map(|(i, r)| RobotMark {
                id: i,
                state: r.state,
                rgb: series_colour(i),
                has_estimate: estimate(r.status.as_ref()).is_some(),
            })
            .collect();
        let u = scene::robots_scene(&marks, self.header.robot_radius_m, t);
        emit!(self, self.ch.robots, t, u);
        for (i, r) in s.robots.iter().enumerate().take(self.ch.robot.len()) {
            let st = r.status.as_ref();
            let m = AgentMetrics {
                robot: i,
                sim_time_s: t,
                state: r.state.to_string(),
                alive: r.proc.alive,
                pid: r.proc.pid,
                restarts: r.proc.restarts,
                cpu_percent: r.proc.cpu_percent,
                rss_mb: r.proc.rss_mb,
                bytes_sent: r.proc.bytes_sent,
                bytes_received: r.proc.bytes_received,
                bytes_out_per_s: r.proc.bytes_out_per_s,
                bytes_in_per_s: r.proc.bytes_in_per_s,
                explored_cells: st.map(|s| s.explored_cells),
                frontiers: st.map(|s| s.frontiers),
                pose_sigma_m: st.and_then(|s| finite(s.pose_sigma_m)),
                pose_entropy: st.and_then(|s| finite(s.pose_entropy)),
                neighbours_in_range: st.map(|s| s.neighbours_mask.count_ones()),
                distance_m: r.distance_m,
                collisions: r.collisions,
            };
            let ch = self.ch.robot[i].metrics.clone();
            self.raw_json(&ch, t, &m);
        }
        if let Some((explored, lidar)) = s.progress {
            let p = TeamProgress {
                sim_time_s: t,
                explored_fraction: explored,
                lidar_coverage_fraction: lidar,
            };
            let ch = self.ch.progress.clone();
            self.raw_json(&ch, t, &p);
        }
    }

    fn finish(&mut self, f: &FinalSample) {
        let t = f.sim_time_s;
        for i in 0..self.ch.robot.len() {
            if let Some(Some(m)) = f.own_maps.get(i) {
                self.map(i, m, t, false);
            }
            if let Some(Some(m)) = f.fused_maps.get(i) {
                self.map(i, m, t, true);
            }
        }
        let line = LogLine {
            sim_time_s: t,
            warning: !f.finished,
            name: "orchestrator".into(),
            message: format!(
                "run {}: {}",
                if f.finished { "finished" } else { "ended" },
                f.reason
            ),
        };
        self.log(&line);
    }
}

/// The status's tick and pose estimate, when it has a finite one.
fn estimate(s: Option<&StatusMsg>) -> Option<(u64, Pose2)> {
    let s = s?;
    let p = Pose2::new(s.x_m, s.y_m, s.yaw_rad);
    p.is_finite().then_some((s.tick, p))
}
