//! Structured share bodies: realistic ones, and ones whose tiles, trajectory, frame
//! estimates or resync bookkeeping are hostile while the frame around them stays valid.
//!
//! Roughly half of the hostile values are finite (huge, tiny, subnormal, out of order,
//! duplicated, out of the team), so they pass the decoder's validation and reach the
//! receiving agent's inbox, team map and localization; the rest must be refused.

use std::f32::consts::PI;

use ipc_types::config::MAX_ROBOTS;
use ipc_types::envelope::{
    EnvelopeHeader, FrameEstimate, KnownSummary, ResyncCover, ResyncRequest, ShareBody, TrajPoint,
    MAX_TILES_PER_ENVELOPE, MAX_TRAJECTORY_POINTS,
};
use ipc_types::tiles::{Tile, GP_TILE_AREA, HIT_BITS_LEN, TILE_AREA};
use ipc_types::Pose2;
use rand::Rng;

use super::{hostile_f32, hostile_f64, hostile_i32, hostile_u32, hostile_u64, pick, Ctx};

/// Tile indices that fall inside the lane agent's map (its extent is
/// [`crate::lane::EXTENT_M`], centred on the start).
const NEAR_TILE: i32 = 9;

/// Cell data for a tile of `encoding` (a valid length for the known encodings): blobs of
/// observed cells in an unknown background, as real maps look, or pure noise.
fn tile_data(rng: &mut impl Rng, encoding: u8, len: usize) -> Vec<u8> {
    match rng.gen_range(0..4) {
        0 => (0..len).map(|_| rng.gen()).collect(),
        1 => vec![pick(rng, &[0u8, 1, 127, 128, 255]); len],
        _ => {
            let (bg, fg) = if encoding >= 2 {
                (127u8, rng.gen_range(0..=254u8))
            } else {
                (0u8, pick(rng, &[20u8, 236, 127, 129, 1, 255]))
            };
            let mut d = vec![bg; len];
            let start = rng.gen_range(0..=len);
            let end = rng.gen_range(start..=len);
            d[start..end].fill(fg);
            if encoding >= 2 && len >= 2 * GP_TILE_AREA {
                // Variance half (and hit bits): anything.
                for v in &mut d[GP_TILE_AREA..] {
                    *v = rng.gen_range(0..=255);
                }
            }
            d
        }
    }
}

/// The data length of a known encoding (1 log-odds, 2 GP, 3 GP with hit bits).
fn data_len(encoding: u8) -> usize {
    match encoding {
        1 => TILE_AREA,
        2 => 2 * GP_TILE_AREA,
        _ => 2 * GP_TILE_AREA + HIT_BITS_LEN,
    }
}

fn valid_tile(rng: &mut impl Rng, max_version: u64) -> Tile {
    let encoding = pick(rng, &[1u8, 2, 3]);
    let len = data_len(encoding);
    Tile {
        tx: rng.gen_range(-NEAR_TILE..=NEAR_TILE),
        ty: rng.gen_range(-NEAR_TILE..=NEAR_TILE),
        version: rng.gen_range(1..=max_version.max(1)),
        encoding,
        data: tile_data(rng, encoding, len),
    }
}

fn plausible_pose(rng: &mut impl Rng) -> Pose2 {
    Pose2::new(
        rng.gen_range(-10.0..10.0),
        rng.gen_range(-10.0..10.0),
        rng.gen_range(-3.2..3.2),
    )
}

/// A header the lane agent will consume: a teammate, its epoch, a sequence number in step
/// with the tick, stamped just before the lane's current tick.
pub fn plausible_header(rng: &mut impl Rng, ctx: &Ctx) -> EnvelopeHeader {
    // Mostly the teammates whose epochs are never forged (see `Ctx::sacrificial`).
    let others: Vec<u32> = (0..ctx.robots)
        .filter(|&r| r != ctx.me && (r != ctx.sacrificial() || rng.gen_bool(0.1)))
        .collect();
    EnvelopeHeader {
        sender: if others.is_empty() {
            ctx.sacrificial()
        } else {
            pick(rng, &others)
        },
        // The sender restarts halfway through the lane agent's life (a new epoch); a few
        // late envelopes of the old one still arrive.
        epoch: if ctx.tick >= ctx.restart_tick && rng.gen_bool(0.97) {
            2
        } else {
            1
        },
        seq: ctx.tick / 5 + rng.gen_range(0..3),
        tick: ctx.tick.saturating_sub(rng.gen_range(0..3)),
    }
}

/// A body as a healthy teammate would send it.
pub fn valid_body(rng: &mut impl Rng, ctx: &Ctx, header: &EnvelopeHeader) -> ShareBody {
    let n_tiles = pick(rng, &[0usize, 0, 1, 2, 3, 6]);
    let n_traj = rng.gen_range(0..=20u64);
    ShareBody {
        pose_odom: rng.gen_bool(0.9).then(|| plausible_pose(rng)),
        goal_odom: rng
            .gen_bool(0.7)
            .then(|| (rng.gen_range(-10.0..10.0), rng.gen_range(-10.0..10.0))),
        done: rng.gen_bool(0.1),
        tiles: (0..n_tiles).map(|_| valid_tile(rng, header.seq)).collect(),
        resync_requests: (0..rng.gen_range(0..=2))
            .map(|_| ResyncRequest {
                to: rng.gen_range(0..ctx.robots),
                since_epoch: 1,
                since_seq: rng.gen_range(0..=header.seq),
            })
            .collect(),
        covers: (0..rng.gen_range(0..=1))
            .map(|_| ResyncCover {
                for_robot: rng.gen_range(0..ctx.robots),
                since_seq: rng.gen_range(0..=header.seq),
            })
            .collect(),
        trajectory: (0..n_traj)
            .map(|k| {
                let p = plausible_pose(rng);
                TrajPoint {
                    tick: ctx.tick.saturating_sub(n_traj - k),
                    x_m: p.x_m as f32,
                    y_m: p.y_m as f32,
                    yaw_rad: p.yaw_rad as f32,
                }
            })
            .collect(),
        // `None` (unchanged since the previous envelope) now and then.
        frames: rng.gen_bool(0.8).then(|| {
            (0..rng.gen_range(0..=2))
                .map(|_| FrameEstimate {
                    robot: rng.gen_range(0..ctx.robots),
                    transform: plausible_pose(rng),
                    confidence: rng.gen_range(0.0..=1.0),
                    map_supported: rng.gen_bool(0.5),
                })
                .collect()
        }),
        pose_confidence: rng.gen_range(0.0..=1.0),
        known: rng.gen_bool(0.2).then(|| valid_summary(rng)),
        wants_known: rng.gen_bool(0.5),
    }
}

/// A knowledge summary as a teammate would send it: a few hundred blocks around its start.
fn valid_summary(rng: &mut impl Rng) -> KnownSummary {
    let (w, h) = (rng.gen_range(0..60u16), rng.gen_range(0..60u16));
    let origin = (rng.gen_range(-100..100), rng.gen_range(-100..100));
    let fill = rng.gen_range(0.0..=1.0);
    KnownSummary::from_fn(4, origin, (w, h), |_, _| rng.gen_bool(fill))
}

/// A summary with hostile limits: any block size, extent, origin and bit count.
fn hostile_summary(rng: &mut impl Rng) -> KnownSummary {
    let n = rng.gen_range(0..4096usize);
    let any = hostile_i32(rng);
    KnownSummary {
        block_cells: pick(rng, &[0u8, 1, 4, 32, 33, u8::MAX]),
        min_bx: pick(rng, &[0, -1, i32::MIN, i32::MAX, any]),
        min_by: pick(rng, &[0, 1, i32::MIN, i32::MAX]),
        width: pick(rng, &[0u16, 1, 64, u16::MAX]),
        height: pick(rng, &[0u16, 1, 64, u16::MAX]),
        bits: (0..n).map(|_| rng.gen()).collect(),
    }
}

/// A finite hostile `f32` (passes validation) or, when `finite` is false, any.
fn f32_value(rng: &mut impl Rng, finite: bool) -> f32 {
    loop {
        let v = hostile_f32(rng);
        if !finite || v.is_finite() {
            return v;
        }
    }
}

pub fn f64_value(rng: &mut impl Rng, finite: bool) -> f64 {
    loop {
        let v = hostile_f64(rng);
        if !finite || v.is_finite() {
            return v;
        }
    }
}

/// A hostile pose; not normalised (the wire carries any yaw).
pub fn hostile_pose(rng: &mut impl Rng, finite: bool) -> Pose2 {
    Pose2 {
        x_m: f64_value(rng, finite),
        y_m: f64_value(rng, finite),
        yaw_rad: f64_value(rng, finite),
    }
}

/// A count: mostly small, sometimes right at or just past `limit`.
fn count_near(rng: &mut impl Rng, small: usize, limit: usize) -> usize {
    match rng.gen_range(0..200) {
        0 => limit,
        1 => limit + 1,
        2 => limit - 1,
        3..=6 => rng.gen_range(small..=limit),
        _ => rng.gen_range(0..=small),
    }
}

/// Valid frame, hostile tiles.
pub fn hostile_tiles(rng: &mut impl Rng, ctx: &Ctx) -> (EnvelopeHeader, ShareBody) {
    let header = plausible_header(rng, ctx);
    let mut body = valid_body(rng, ctx, &header);
    // Near-limit counts use compressible, valid tiles so the envelope still fits; they
    // are rare because each costs milliseconds to build and decode.
    let n = match rng.gen_range(0..1000) {
        0 => MAX_TILES_PER_ENVELOPE,
        1 => MAX_TILES_PER_ENVELOPE + 1,
        2..=5 => rng.gen_range(100..1000),
        _ => rng.gen_range(0..=8),
    };
    if n > 64 {
        body.tiles = (0..n)
            .map(|i| Tile {
                tx: (i % 19) as i32 - NEAR_TILE,
                ty: (i / 19 % 19) as i32 - NEAR_TILE,
                version: i as u64,
                encoding: 1,
                data: vec![pick(rng, &[0u8, 20, 236]); TILE_AREA],
            })
            .collect();
        return (header, body);
    }
    let mut tiles: Vec<Tile> = Vec::with_capacity(n);
    for _ in 0..n {
        if !tiles.is_empty() && rng.gen_bool(0.15) {
            // The same tile again: another version, other content.
            let mut t = tiles[rng.gen_range(0..tiles.len())].clone();
            t.version = hostile_u64(rng);
            let len = t.data.len();
            t.data = tile_data(rng, t.encoding, len);
            tiles.push(t);
            continue;
        }
        let mut t = valid_tile(rng, header.seq);
        if rng.gen_bool(0.4) {
            t.tx = hostile_i32(rng);
        }
        if rng.gen_bool(0.4) {
            t.ty = hostile_i32(rng);
        }
        if rng.gen_bool(0.4) {
            t.version = hostile_u64(rng);
        }
        if rng.gen_bool(0.2) {
            let any = rng.gen();
            t.encoding = pick(rng, &[0u8, 1, 2, 3, 4, 255, any]);
        }
        if rng.gen_bool(0.2) {
            let len = t.data.len();
            let new_len = match rng.gen_range(0..6) {
                0 => 0,
                1 => len - 1,
                2 => len + 1,
                // Another encoding's length.
                3 => data_len(pick(rng, &[1u8, 2, 3])),
                4 => rng.gen_range(0..2 * TILE_AREA),
                _ => 1,
            };
            let fill = rng.gen();
            t.data.resize(new_len, fill);
        }
        tiles.push(t);
    }
    body.tiles = tiles;
    (header, body)
}

fn coordinate(rng: &mut impl Rng, hostile: bool, finite: bool) -> f32 {
    if hostile {
        f32_value(rng, finite)
    } else {
        rng.gen_range(-10.0..10.0)
    }
}

/// Valid frame, hostile trajectory.
pub fn hostile_trajectory(rng: &mut impl Rng, ctx: &Ctx) -> (EnvelopeHeader, ShareBody) {
    let header = plausible_header(rng, ctx);
    let mut body = valid_body(rng, ctx, &header);
    let finite = rng.gen_bool(0.5);
    let n = count_near(rng, 30, MAX_TRAJECTORY_POINTS);
    let n = if rng.gen_range(0..500) == 0 { 5000 } else { n };
    let order = rng.gen_range(0..4);
    body.trajectory = (0..n)
        .map(|k| {
            let k = k as u64;
            let tick = match order {
                // In order, ending at the current tick: pairs with recorded RSSI.
                0 => ctx.tick.saturating_sub(n as u64 - k),
                // Backwards.
                1 => ctx.tick.saturating_sub(k),
                // All the same tick.
                2 => ctx.tick.saturating_sub(1),
                _ => hostile_u64(rng),
            };
            let hostile = rng.gen_bool(0.3);
            let x_m = coordinate(rng, hostile, finite);
            let y_m = coordinate(rng, hostile, finite);
            let yaw_rad = if rng.gen_bool(0.5) {
                coordinate(rng, hostile, finite)
            } else {
                rng.gen_range(-PI..PI)
            };
            TrajPoint {
                tick,
                x_m,
                y_m,
                yaw_rad,
            }
        })
        .collect();
    (header, body)
}

/// Valid frame, hostile frame estimates.
pub fn hostile_frames(rng: &mut impl Rng, ctx: &Ctx) -> (EnvelopeHeader, ShareBody) {
    let header = plausible_header(rng, ctx);
    let mut body = valid_body(rng, ctx, &header);
    let finite = rng.gen_bool(0.5);
    let n = count_near(rng, 6, MAX_ROBOTS);
    let frames = (0..n)
        .map(|_| FrameEstimate {
            robot: match rng.gen_range(0..4) {
                0 => hostile_u32(rng),
                1 => ctx.me,
                _ => rng.gen_range(0..ctx.robots),
            },
            transform: if rng.gen_bool(0.5) {
                hostile_pose(rng, finite)
            } else {
                plausible_pose(rng)
            },
            confidence: match rng.gen_range(0..5) {
                0 => f32_value(rng, false),
                1 => pick(rng, &[0.0, -0.0, 1.0, 0.5, 0.500_000_1, 1.0e-45]),
                2 => 1.0 + f32::EPSILON,
                _ => rng.gen_range(0.0..=1.0),
            },
            map_supported: rng.gen_bool(0.5),
        })
        .collect();
    body.frames = Some(frames);
    (header, body)
}

/// The receiver, mostly; sometimes anybody.
fn addressee(rng: &mut impl Rng, ctx: &Ctx) -> u32 {
    match rng.gen_range(0..3) {
        0 => hostile_u32(rng),
        _ => ctx.me,
    }
}

/// Valid frame, hostile resync bookkeeping, pose, goal and confidence, and a hostile
/// header (sender, epoch, sequence, tick).
pub fn hostile_resync(rng: &mut impl Rng, ctx: &Ctx) -> (EnvelopeHeader, ShareBody) {
    let mut header = plausible_header(rng, ctx);
    let mut body = valid_body(rng, ctx, &header);
    // No limit bounds these lists but the decompressed size: a few bodies carry hundreds
    // of thousands of requests (megabytes of bincode).
    let n_req = match rng.gen_range(0..1000) {
        0 => 500_000,
        1..=10 => rng.gen_range(100..2000),
        _ => rng.gen_range(0..5),
    };
    body.resync_requests = (0..n_req)
        .map(|_| ResyncRequest {
            to: addressee(rng, ctx),
            since_epoch: hostile_u32(rng),
            since_seq: hostile_u64(rng),
        })
        .collect();
    body.covers = (0..rng.gen_range(0..5))
        .map(|_| ResyncCover {
            for_robot: addressee(rng, ctx),
            since_seq: hostile_u64(rng),
        })
        .collect();
    if rng.gen_bool(0.3) {
        let finite = rng.gen_bool(0.5);
        body.pose_odom = Some(hostile_pose(rng, finite));
    }
    if rng.gen_bool(0.3) {
        let finite = rng.gen_bool(0.5);
        body.goal_odom = Some((f64_value(rng, finite), f64_value(rng, finite)));
    }
    if rng.gen_bool(0.2) {
        let any = f32_value(rng, false);
        body.pose_confidence = pick(rng, &[any, 0.0, 1.0, -0.0, 1.0e-45]);
    }
    if rng.gen_bool(0.2) {
        body.known = Some(hostile_summary(rng));
    }
    if rng.gen_bool(0.4) {
        header.seq = hostile_u64(rng);
    }
    if rng.gen_bool(0.2) {
        header.sender = hostile_u32(rng);
    }
    if rng.gen_bool(0.3) {
        header.epoch = hostile_u32(rng);
        header.sender = ctx.sacrificial();
    }
    if rng.gen_bool(0.2) {
        let any = hostile_u64(rng);
        header.tick = pick(rng, &[0, u64::MAX, ctx.tick, ctx.tick + 1, any]);
    }
    (header, body)
}
