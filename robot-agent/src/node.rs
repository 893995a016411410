//! The agent's iceoryx2 loop: one control tick per wake-up from the world (DESIGN §2–3).
//!
//! Tick `k`: read odom, scan and radio of tick `k`; consume the neighbours' share envelopes
//! stamped before `k`, in (tick, sender) order, keeping only those the radio delivered;
//! update the map, decide; every share period checkpoint, then broadcast an envelope;
//! publish status; answer the world with the command for tick `k`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use ipc_types::config::{
    LidarConfig, Localization, Mapping, OdomNoiseConfig, RadioConfig, RobotConfig, Strategy,
};
use ipc_types::envelope::{self, EnvelopeHeader, ShareBody};
use ipc_types::msg::{
    AgentState, CmdMsg, OdomMsg, RadioMsg, ScanHeader, StatusMsg, CMD_CONTROL, CMD_HELLO,
};
use ipc_types::names;
use ipc_types::transport::{self, BusSpec, BytesSub, Pub, ScanSub, Sub};
use ipc_types::Pose2;
use tracing::{info, warn};

use crate::brain::{Brain, BrainConfig, NeighbourView};
use crate::checkpoint::{self, Checkpoint};
use crate::localization::manager::{Localizer, LocalizerConfig};
use crate::share::{Extras, Inbox, Outbox};

/// Everything the agent needs, resolved by `main`.
#[derive(Debug, Clone)]
pub struct AgentArgs {
    pub robot_id: usize,
    pub robots: usize,
    pub bus: BusSpec,
    pub strategy: Strategy,
    pub localization: Localization,
    pub mapping: Mapping,
    /// Known start poses in `world` (only in `known-start` mode).
    pub known_starts: Option<Vec<Pose2>>,
    /// Incarnation number (1 for the first start); the share epoch.
    pub incarnation: u32,
    /// Folder for checkpoints.
    pub checkpoint_dir: Option<PathBuf>,
    /// Folder for debug pictures (`--strategy seal`: `hull-<id>-<t>s.png` at a few moments
    /// and `hull-<id>.png` at the end).
    pub debug_dir: Option<PathBuf>,
    pub robot: RobotConfig,
    pub lidar: LidarConfig,
    /// Radio calibration (path-loss model for RSSI ranging).
    pub radio: RadioConfig,
    /// Odometry noise calibration (the particle filter's motion model).
    pub odom_noise: OdomNoiseConfig,
    /// Share every this many ticks.
    pub share_period_ticks: u64,
    /// Exit when no tick arrives for this long (the world is gone).
    pub idle_exit: Duration,
    pub extent_m: f64,
}

/// Envelopes received but not yet due (stamped at or after the current tick).
struct Pending {
    tick: u64,
    sender: u32,
    header: EnvelopeHeader,
    body: ShareBody,
    bytes: usize,
}

const MAX_PENDING: usize = 256;

#[derive(Default)]
struct Counters {
    bytes_sent: u64,
    bytes_received: u64,
    envelopes_sent: u64,
    envelopes_received: u64,
    envelopes_rejected: u64,
    max_envelope_bytes: u64,
}

pub fn run(args: AgentArgs) -> Result<()> {
    let me = args.robot_id;
    let bus = &args.bus;
    let node = bus.node(&format!("robot-agent-{me}"))?;
    let odom_sub: Sub<OdomMsg> =
        transport::subscriber(bus, &node, &names::odom(me), transport::point_to_point())?;
    let scan_sub: ScanSub = transport::scan_subscriber(bus, &node, &names::scan(me))?;
    let radio_sub: Sub<RadioMsg> =
        transport::subscriber(bus, &node, &names::radio(me), transport::point_to_point())?;
    let wake = transport::listener(bus, &node, &names::wake(me))?;
    let cmd_pub: Pub<CmdMsg> =
        transport::publisher(bus, &node, &names::cmd(me), transport::point_to_point())?;
    let status_pub: Pub<StatusMsg> =
        transport::publisher(bus, &node, &names::status(me), transport::point_to_point())?;
    let share_pub = transport::bytes_publisher(bus, &node, &names::share(me))?;
    let world_wake = transport::notifier(bus, &node, names::WORLD_WAKE)?;
    let mut share_subs: Vec<(u32, BytesSub)> = Vec::new();
    for j in 0..args.robots {
        if j != me {
            share_subs.push((
                j as u32,
                transport::bytes_subscriber(bus, &node, &names::share(j))?,
            ));
        }
    }

    let mut brain = Brain::new(BrainConfig {
        robot: args.robot,
        extent_m: args.extent_m,
        // Agents replan and share on different ticks, so the lockstep clock does not wait
        // for every agent's heavy tick at once.
        replan_phase: me as u32,
        mapping: args.mapping,
        strategy: args.strategy,
        rrt_seed: me as u64,
        ..BrainConfig::default()
    });
    // Frames of the neighbours, where this mode knows them.
    let my_start = args.known_starts.as_ref().and_then(|s| s.get(me).copied());
    let mut known = BTreeMap::new();
    if let (Some(starts), Some(my_start)) = (&args.known_starts, my_start) {
        for (j, s) in starts.iter().enumerate() {
            if j != me {
                known.insert(j as u32, my_start.inverse().compose(s));
            }
        }
    }
    let mut loc = Localizer::new(
        LocalizerConfig {
            radio: args.radio,
            odom_noise: args.odom_noise,
            mapping: args.mapping,
            ..LocalizerConfig::new(args.localization, me as u32)
        },
        known.clone(),
    );
    for (&j, t) in &known {
        brain.map_mut().set_neighbour_transform(j, *t);
    }
    let mut outbox = Outbox::new(me as u32, args.incarnation);
    let mut inbox = Inbox::new(me as u32, args.robots as u32);
    let ckpt_path = args
        .checkpoint_dir
        .as_ref()
        .map(|d| checkpoint::path_for(d, me));
    if let Some(path) = &ckpt_path {
        match checkpoint::read(path) {
            Ok(Some(ck)) if ck.robot_id == me as u32 => {
                for t in &ck.own_tiles {
                    brain.map_mut().own_mut().restore_tile(t);
                }
                outbox.restore(ck.seq, &ck.tile_seq, &ck.unsent);
                if let Some(l) = &ck.localization {
                    loc.restore(l);
                }
                info!(
                    tiles = ck.own_tiles.len(),
                    seq = ck.seq,
                    tick = ck.tick,
                    "resumed from checkpoint"
                );
            }
            Ok(Some(ck)) => warn!(
                found = ck.robot_id,
                "checkpoint belongs to another robot; starting fresh"
            ),
            Ok(None) => {}
            Err(e) => warn!("{e}; starting fresh"),
        }
        // Restored tiles were shared before; nothing new to send for them.
        let _ = brain.map_mut().own_mut().take_dirty_tiles();
    }
    let pid = std::process::id();
    let hello = CmdMsg {
        robot_id: me as u32,
        kind: CMD_HELLO,
        pid,
        ..CmdMsg::default()
    };
    cmd_pub.send_copy(hello).context("hello")?;
    let _ = world_wake.notify();
    let mut last_hello = Instant::now();
    info!(robot = me, pid, epoch = args.incarnation, "agent ready");

    let mut counters = Counters::default();
    let mut pending: Vec<Pending> = Vec::new();
    let mut last_tick: Option<u64> = None;
    let mut last_activity = Instant::now();
    let mut odom: Option<OdomMsg> = None;
    let mut radio: Option<RadioMsg> = None;
    let mut scan_header = ScanHeader::default();
    let mut ranges: Vec<f32> = Vec::with_capacity(args.lidar.beams);
    let mut state = AgentState::Starting;
    let mut decision_goal: Option<(f64, f64)> = None;
    let mut done = false;
    let mut frontiers = 0u32;
    let mut logged_reject: BTreeMap<String, ()> = BTreeMap::new();

    loop {
        if transport::termination_requested() {
            info!("termination requested; writing checkpoint and final fused map");
            let st = loc.stats();
            info!(
                mode = %loc.mode(),
                corrections = st.corrections,
                range_edges = st.edges,
                solves = st.solves,
                matches_tried = st.matches_tried,
                matches_accepted = st.matches_accepted,
                matches_rejected_by_rssi = st.matches_rejected_by_rssi,
                "localization summary"
            );
            if let Some(path) = &ckpt_path {
                write_checkpoint(path, me, &brain, &outbox, &loc, last_tick.unwrap_or(0));
            }
            if let (Some(dir), Some(h)) = (&args.debug_dir, brain.last_hull()) {
                write_hull_png(&dir.join(format!("hull-{me}.png")), h, &brain);
            }
            if let Some(dir) = &args.checkpoint_dir {
                write_fused_map(
                    &fused_map_path(dir, me),
                    me,
                    &mut brain,
                    last_tick.unwrap_or(0),
                );
            }
            return Ok(());
        }
        let _ = wake.timed_wait(|_| {}, Duration::from_millis(50));
        // Latest sensor data; the tick is the odom's.
        while let Ok(Some(s)) = odom_sub.receive() {
            odom = Some(*s.payload());
        }
        while let Ok(Some(s)) = radio_sub.receive() {
            radio = Some(*s.payload());
        }
        while let Ok(Some(s)) = scan_sub.receive() {
            scan_header = *s.user_header();
            ranges.clear();
            ranges.extend_from_slice(s.payload());
        }
        for (sender, sub) in &share_subs {
            while let Ok(Some(s)) = sub.receive() {
                let bytes = s.payload();
                counters.bytes_received += bytes.len() as u64;
                counters.envelopes_received += 1;
                match envelope::decode(bytes) {
                    Ok((header, body)) if header.sender == *sender => {
                        if pending.len() >= MAX_PENDING {
                            pending.remove(0);
                            counters.envelopes_rejected += 1;
                        }
                        pending.push(Pending {
                            tick: header.tick,
                            sender: header.sender,
                            header,
                            body,
                            bytes: bytes.len(),
                        });
                    }
                    Ok((header, _)) => {
                        counters.envelopes_rejected += 1;
                        log_reject_once(
                            &mut logged_reject,
                            format!(
                                "envelope on robot {sender}'s service claims sender {}",
                                header.sender
                            ),
                        );
                    }
                    Err(e) => {
                        counters.envelopes_rejected += 1;
                        log_reject_once(&mut logged_reject, format!("from robot {sender}: {e}"));
                    }
                }
            }
        }

        let Some(o) = odom else {
            // The world may not have been listening yet: say hello until the first tick.
            if last_hello.elapsed() > Duration::from_millis(200) {
                last_hello = Instant::now();
                let _ = cmd_pub.send_copy(hello);
                let _ = world_wake.notify();
            }
            if world_gone(last_activity, args.idle_exit) {
                return Ok(());
            }
            continue;
        };
        let tick = o.tick;
        if last_tick.is_some_and(|t| tick <= t) {
            if world_gone(last_activity, args.idle_exit) {
                return Ok(());
            }
            continue;
        }
        // A tick is processed only once all three of its sensor messages are in: a wake-up
        // that races the world's publishing would otherwise see this tick's odometry with
        // the previous tick's scan or radio, and the run would depend on timing.
        let complete = scan_header.tick == tick && radio.is_some_and(|r| r.tick == tick);
        if !complete {
            if world_gone(last_activity, args.idle_exit) {
                return Ok(());
            }
            continue;
        }
        last_tick = Some(tick);
        last_activity = Instant::now();
        let odom_pose = Pose2::new(o.x_m, o.y_m, o.yaw_rad);
        let radio_now = radio.filter(|r| r.tick == tick);
        if let Some(r) = &radio_now {
            loc.record_radio(tick, r);
        }

        // Envelopes from earlier ticks, in (tick, sender) order, filtered by the radio.
        pending.sort_by_key(|p| (p.tick, p.sender));
        let due: Vec<Pending> = {
            let (due, later): (Vec<_>, Vec<_>) = pending.drain(..).partition(|p| p.tick < tick);
            pending = later;
            due
        };
        for p in due {
            let delivered = radio_now
                .as_ref()
                .and_then(|r| r.links().iter().find(|l| l.peer == p.sender))
                .is_some_and(|l| l.delivered == 1);
            if !delivered {
                continue;
            }
            let _ = p.bytes;
            match inbox.accept(tick, &p.header, p.body) {
                Ok(acc) => {
                    loc.on_share(
                        acc.sender,
                        &acc.trajectory,
                        &acc.frames,
                        acc.pose_confidence,
                    );
                    if acc.new_epoch {
                        if let Some(t) = loc.transform_of(acc.sender) {
                            brain.map_mut().set_neighbour_transform(acc.sender, t);
                        }
                    }
                    for t in &acc.tiles {
                        brain.map_mut().insert_neighbour_tile(acc.sender, t);
                    }
                    for (since_epoch, since_seq) in acc.requests_for_me {
                        outbox.request_from(acc.sender, since_epoch, since_seq);
                    }
                }
                Err(e) => {
                    counters.envelopes_rejected += 1;
                    log_reject_once(&mut logged_reject, e);
                }
            }
        }

        // Map and decision. The scan belongs to this tick when its stamp says so.
        let scan_ok = scan_header.tick == tick && !ranges.is_empty();
        let pose = loc.update_own(
            tick,
            odom_pose,
            brain.map().own(),
            &scan_header,
            if scan_ok { &ranges } else { &[] },
        );
        if scan_ok {
            brain.on_scan(pose, &scan_header, &ranges);
        }
        let neighbours: Vec<NeighbourView> = inbox
            .peers
            .iter()
            .filter(|(_, p)| p.last_heard_tick + 50 >= tick)
            .map(|(&id, p)| {
                let t = loc.transform_of(id);
                NeighbourView {
                    id,
                    pose: match (t, p.pose_odom) {
                        (Some(t), Some(q)) => Some(t.compose(&q)),
                        _ => None,
                    },
                    goal: match (t, p.goal_odom) {
                        (Some(t), Some((gx, gy))) => Some(t.transform_point(gx, gy)),
                        _ => None,
                    },
                }
            })
            .collect();
        let (v, w) = if scan_ok {
            let d = brain.decide(tick, pose, &scan_header, &ranges, &neighbours);
            decision_goal = d.goal;
            done = d.done;
            frontiers = d.frontiers as u32;
            state = if d.done {
                AgentState::Done
            } else {
                AgentState::Exploring
            };
            (d.v_mps, d.omega_rps)
        } else {
            (0.0, 0.0)
        };

        // Share: checkpoint first, so nothing shared is ever lost by a crash.
        let share_due = (tick + me as u64).is_multiple_of(args.share_period_ticks.max(1))
            || outbox.has_answers();
        if share_due {
            outbox.mark_dirty(brain.map_mut().own_mut().take_dirty_tiles());
            if let Some(path) = &ckpt_path {
                write_checkpoint(path, me, &brain, &outbox, &loc, tick);
            }
            let extras = Extras {
                pose_odom: Some(pose),
                goal_odom: decision_goal,
                done,
                requests: inbox.requests(tick),
                trajectory: loc.trajectory_to_share(),
                frames: loc.frames_to_share(),
                pose_confidence: loc.pose_confidence() as f32,
            };
            let heartbeat = tick % (args.share_period_ticks.max(1) * 5) == 0;
            let map = brain.map();
            match outbox.build(tick, extras, heartbeat, |tx, ty, v| {
                map.own().tile(tx, ty, v)
            }) {
                Ok(Some(bytes)) => match share_pub.loan_slice_uninit(bytes.len()) {
                    Ok(sample) => {
                        let sample = sample.write_from_slice(&bytes);
                        if let Err(e) = sample.send() {
                            warn!("share publish failed: {e:?}");
                        } else {
                            counters.bytes_sent += bytes.len() as u64;
                            counters.envelopes_sent += 1;
                            counters.max_envelope_bytes =
                                counters.max_envelope_bytes.max(bytes.len() as u64);
                        }
                    }
                    Err(e) => warn!("share loan of {} bytes failed: {e:?}", bytes.len()),
                },
                Ok(None) => {}
                Err(e) => warn!("cannot build a share envelope: {e}"),
            }
        }

        let mask = radio_now
            .as_ref()
            .map(|r| {
                r.links()
                    .iter()
                    .filter(|l| l.in_range == 1 && (l.peer as usize) < 64)
                    .fold(0u64, |m, l| m | (1u64 << l.peer))
            })
            .unwrap_or(0);
        if let (Some(dir), Some(h)) = (&args.debug_dir, brain.last_hull()) {
            if HULL_PICTURE_TICKS.contains(&tick) {
                let t = tick as f64 * 0.2;
                write_hull_png(&dir.join(format!("hull-{me}-{t:.0}s.png")), h, &brain);
            }
        }
        loc.update_frames(tick, brain.map_mut());
        brain.map_mut().refresh();
        let estimates = loc.neighbour_estimates(&loc.latest_peer_poses());
        let mut status = StatusMsg {
            robot_id: me as u32,
            state: state as u32,
            tick,
            pid,
            epoch: args.incarnation,
            x_m: pose.x_m,
            y_m: pose.y_m,
            yaw_rad: pose.yaw_rad,
            pose_sigma_m: loc.pose_sigma_m(),
            pose_entropy: loc.pose_entropy(),
            explored_cells: brain.map().explored_cells() as u64,
            bytes_sent: counters.bytes_sent,
            bytes_received: counters.bytes_received,
            envelopes_sent: counters.envelopes_sent,
            envelopes_received: counters.envelopes_received,
            envelopes_rejected: counters.envelopes_rejected,
            max_envelope_bytes: counters.max_envelope_bytes,
            neighbours_mask: mask,
            frontiers,
            ..StatusMsg::default()
        };
        for (slot, e) in status.neighbour.iter_mut().zip(&estimates) {
            *slot = *e;
        }
        status.neighbours = estimates.len().min(status.neighbour.len()) as u32;
        let _ = status_pub.send_copy(status);
        cmd_pub
            .send_copy(CmdMsg {
                robot_id: me as u32,
                kind: CMD_CONTROL,
                tick,
                v_mps: v,
                omega_rps: w,
                pid,
                _pad: 0,
            })
            .context("cmd publish")?;
        let _ = world_wake.notify();
    }
}

/// Where an agent leaves its final fused map for evaluation (`map_ssim`, DESIGN §7).
pub fn fused_map_path(dir: &std::path::Path, robot: usize) -> PathBuf {
    dir.join(format!("agent-{robot}.fused"))
}

/// The fused occupancy view (what planning uses) as log-odds tiles in this agent's frame.
fn fused_tiles(brain: &mut Brain) -> Vec<ipc_types::tiles::Tile> {
    use ipc_types::tiles::{split_cell, Tile, TileEncoding, TILE_AREA, TILE_CELLS};
    brain.map_mut().refresh();
    let map = brain.map();
    let Some(b) = map.fused_bbox() else {
        return Vec::new();
    };
    let (tx0, _) = split_cell(b.min_gx);
    let (tx1, _) = split_cell(b.max_gx);
    let (ty0, _) = split_cell(b.min_gy);
    let (ty1, _) = split_cell(b.max_gy);
    let mut out = Vec::new();
    for ty in ty0..=ty1 {
        for tx in tx0..=tx1 {
            let mut data = vec![0u8; TILE_AREA];
            let mut any = false;
            for cy in 0..TILE_CELLS {
                for cx in 0..TILE_CELLS {
                    let gx = tx as i64 * TILE_CELLS as i64 + cx as i64;
                    let gy = ty as i64 * TILE_CELLS as i64 + cy as i64;
                    let q = map.fused_cell(gx, gy);
                    any |= q != 0;
                    data[cy * TILE_CELLS + cx] = q as u8;
                }
            }
            if any {
                out.push(Tile {
                    tx,
                    ty,
                    version: 0,
                    encoding: TileEncoding::LogOddsI8 as u8,
                    data,
                });
            }
        }
    }
    out
}

fn write_fused_map(path: &std::path::Path, me: usize, brain: &mut Brain, tick: u64) {
    let tiles = fused_tiles(brain);
    let result = ipc_types::tilefile::encode(me as u32, tick, &tiles)
        .map_err(|e| e.to_string())
        .and_then(|bytes| {
            let tmp = path.with_extension("fused.tmp");
            std::fs::write(&tmp, bytes)
                .and_then(|_| std::fs::rename(&tmp, path))
                .map_err(|e| e.to_string())
        });
    if let Err(e) = result {
        warn!("cannot write the final fused map {}: {e}", path.display());
    }
}

/// Ticks at which a SEAL agent draws its Algorithm 2 state (30, 90 and 180 s at 5 Hz).
const HULL_PICTURE_TICKS: [u64; 3] = [150, 450, 900];

/// Writes the last hull prediction over the fused map as a PNG (failures are logged).
fn write_hull_png(
    path: &std::path::Path,
    pred: &crate::exploration::hull::HullPrediction,
    brain: &Brain,
) {
    let map = brain.map();
    let view = |x: i64, y: i64| map.fused_cell(x, y);
    let (w, h, rgb) = crate::exploration::hull::debug_rgb(pred, &view, brain.goal());
    let result = std::fs::File::create(path)
        .map_err(|e| e.to_string())
        .and_then(|f| {
            let mut enc = png::Encoder::new(std::io::BufWriter::new(f), w as u32, h as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut wr = enc.write_header().map_err(|e| e.to_string())?;
            wr.write_image_data(&rgb).map_err(|e| e.to_string())
        });
    if let Err(e) = result {
        warn!("cannot write {}: {e}", path.display());
    }
}

/// No tick for `idle_exit`: the world-server is gone and this agent should exit.
fn world_gone(last_activity: Instant, idle_exit: Duration) -> bool {
    let gone = last_activity.elapsed() > idle_exit;
    if gone {
        warn!("no tick for {idle_exit:?}; the world is gone, exiting");
    }
    gone
}

fn write_checkpoint(
    path: &std::path::Path,
    me: usize,
    brain: &Brain,
    outbox: &Outbox,
    loc: &Localizer,
    tick: u64,
) {
    let own = brain.map().own();
    let ck = Checkpoint {
        robot_id: me as u32,
        epoch: outbox.epoch,
        seq: outbox.seq,
        tick,
        own_tiles: own.all_tiles(0),
        tile_seq: outbox.tile_seq(),
        unsent: outbox.unsent(),
        localization: loc.checkpoint(),
    };
    if let Err(e) = checkpoint::write(path, &ck) {
        warn!("{e}");
    }
}

fn log_reject_once(seen: &mut BTreeMap<String, ()>, what: String) {
    // Log each distinct kind of bad envelope once; every one is counted in the status.
    let key: String = what.chars().take(60).collect();
    if seen.len() < 64 && seen.insert(key, ()).is_none() {
        warn!("dropped share envelope: {what}");
    }
}
