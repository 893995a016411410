//! The agent's own files: `ipc_types::tilefile` (final fused maps) and
//! `robot_agent::checkpoint` (crash-safe state, on disk). Each case builds a structured
//! file — valid or with hostile content — with the real writer, optionally mutates it
//! (header edits, truncation, payload mutations with the CRC recomputed, bincode
//! mutations recompressed), and reads it back.

use std::path::Path;

use ipc_types::tilefile::{self, TileFileError};
use ipc_types::tiles::Tile;
use rand::Rng;
use robot_agent::checkpoint::{self, Checkpoint, CheckpointError, LocalizationCheckpoint};
use robot_agent::localization::pf::heading::HeadingState;

use super::body::{self, f64_value, hostile_pose};
use super::wire::{compress, mutate_bytes};
use super::{hostile_i32, hostile_u32, hostile_u64, pick, Ctx, Outcome};
use crate::lane;
use crate::oracle::tile_ok;

/// A restored checkpoint is stepped in a fresh agent once in this many readable ones.
pub const RESTORE_EVERY: u64 = 16;

fn some_tiles(rng: &mut impl Rng) -> Vec<Tile> {
    let ctx = Ctx {
        tick: rng.gen_range(1..10_000),
        me: 0,
        robots: lane::ROBOTS,
        restart_tick: u64::MAX,
    };
    if rng.gen_bool(0.5) {
        body::hostile_tiles(rng, &ctx).1.tiles
    } else {
        let h = body::plausible_header(rng, &ctx);
        body::valid_body(rng, &ctx, &h).tiles
    }
}

fn tiles_raw(tiles: &[Tile]) -> Vec<u8> {
    bincode::serde::encode_to_vec(tiles, bincode::config::standard()).expect("tiles encode")
}

fn checkpoint_raw(ck: &Checkpoint) -> Vec<u8> {
    bincode::serde::encode_to_vec(ck, bincode::config::standard()).expect("checkpoints encode")
}

/// How a file is damaged after the real writer produced it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Damage {
    None,
    Magic,
    Version,
    Crc,
    Truncate,
    Payload,
    Raw,
}

fn damage(rng: &mut impl Rng) -> Damage {
    pick(
        rng,
        &[
            Damage::None,
            Damage::None,
            Damage::Magic,
            Damage::Version,
            Damage::Crc,
            Damage::Truncate,
            Damage::Payload,
            Damage::Payload,
            Damage::Raw,
            Damage::Raw,
        ],
    )
}

/// Applies `d` to a file of `header` bytes (ending with the payload CRC at `crc_at`)
/// whose payload is zstd(`raw`); returns whether the bytes still equal the original.
fn apply(
    rng: &mut impl Rng,
    d: Damage,
    bytes: &mut Vec<u8>,
    header: usize,
    crc_at: usize,
    version_at: usize,
    raw: &[u8],
) -> bool {
    let original = bytes.clone();
    match d {
        Damage::None => {}
        Damage::Magic => bytes[rng.gen_range(0..8)] ^= 1 << rng.gen_range(0..8),
        Damage::Version => {
            let v = pick(rng, &[0u32, 3, 99, u32::MAX]);
            bytes[version_at..version_at + 4].copy_from_slice(&v.to_le_bytes());
        }
        Damage::Crc => bytes[crc_at + rng.gen_range(0..4)] ^= 1 << rng.gen_range(0..8),
        Damage::Truncate => {
            let n = rng.gen_range(0..bytes.len());
            bytes.truncate(n);
        }
        Damage::Payload | Damage::Raw => {
            let payload = if d == Damage::Payload {
                let mut p = bytes[header..].to_vec();
                mutate_bytes(rng, &mut p);
                p
            } else {
                let mut r = raw.to_vec();
                mutate_bytes(rng, &mut r);
                compress(&r, pick(rng, &[1, 3]))
            };
            bytes.truncate(header);
            bytes.extend_from_slice(&payload);
            if rng.gen_bool(0.95) {
                bytes[crc_at..crc_at + 4].copy_from_slice(&crc32fast::hash(&payload).to_le_bytes());
            }
        }
    }
    *bytes == original
}

/// A tile file: encoded by `tilefile::encode`, maybe damaged, decoded.
pub fn tile_file(rng: &mut impl Rng) -> Outcome {
    let tiles = some_tiles(rng);
    let robot = hostile_u32(rng);
    let tick = hostile_u64(rng);
    let mut bytes = match tilefile::encode(robot, tick, &tiles) {
        Ok(b) => b,
        Err(e) => return Outcome::violated("encode", format!("tilefile::encode failed: {e}")),
    };
    let raw = tiles_raw(&tiles);
    let d = damage(rng);
    let intact = apply(rng, d, &mut bytes, 28, 24, 8, &raw);
    let all_valid = tiles.iter().all(tile_ok);
    match tilefile::decode(&bytes) {
        Ok((r, t, decoded)) => {
            if let Some(bad) = decoded.iter().find(|t| !tile_ok(t)) {
                return Outcome::violated(
                    "ok",
                    format!("accepted an invalid tile ({}, {})", bad.tx, bad.ty),
                );
            }
            if intact && !all_valid {
                return Outcome::violated("ok", "accepted a file with an invalid tile");
            }
            if intact && (r, t, &decoded) != (robot, tick, &tiles) {
                return Outcome::violated("ok", "round trip changed the file's content");
            }
            Outcome::at("ok")
        }
        Err(e) => {
            let stage = match e {
                TileFileError::BadMagic => "bad-magic",
                TileFileError::Version(_) => "version",
                TileFileError::Checksum => "checksum",
                TileFileError::Body(_) => "body",
            };
            if intact && all_valid {
                return Outcome::violated(stage, format!("refused an intact valid file: {e}"));
            }
            let expected = match d {
                Damage::Magic => Some("bad-magic"),
                Damage::Version => Some("version"),
                Damage::Crc => Some("checksum"),
                _ => None,
            };
            match expected {
                Some(x) if x != stage => Outcome::violated(stage, format!("expected {x}, got {e}")),
                _ => Outcome::at(stage),
            }
        }
    }
}

fn hostile_checkpoint(rng: &mut impl Rng) -> Checkpoint {
    let finite = rng.gen_bool(0.5);
    Checkpoint {
        robot_id: if rng.gen_bool(0.85) {
            rng.gen_range(0..lane::ROBOTS)
        } else {
            hostile_u32(rng)
        },
        epoch: if rng.gen_bool(0.8) {
            rng.gen_range(1..4)
        } else {
            hostile_u32(rng)
        },
        seq: hostile_u64(rng),
        tick: hostile_u64(rng),
        own_tiles: some_tiles(rng),
        tile_seq: (0..rng.gen_range(0..10))
            .map(|_| (coord(rng), hostile_u64(rng)))
            .collect(),
        unsent: (0..rng.gen_range(0..10)).map(|_| coord(rng)).collect(),
        blacklist: (0..rng.gen_range(0..6))
            .map(|_| {
                let p = hostile_pose(rng, finite);
                ((p.x_m, p.y_m), hostile_u64(rng), hostile_u32(rng))
            })
            .collect(),
        localization: rng.gen_bool(0.7).then(|| LocalizationCheckpoint {
            estimate: hostile_pose(rng, finite),
            odom: hostile_pose(rng, finite),
            frames: (0..rng.gen_range(0..5))
                .map(|_| {
                    (
                        if rng.gen_bool(0.7) {
                            rng.gen_range(0..lane::ROBOTS)
                        } else {
                            hostile_u32(rng)
                        },
                        hostile_pose(rng, finite),
                        f64_value(rng, finite),
                        rng.gen(),
                    )
                })
                .collect(),
            heading: rng.gen_bool(0.7).then(|| HeadingState {
                reference: rng.gen_bool(0.8).then(|| f64_value(rng, finite)),
                off: rng.gen(),
                judged: hostile_u32(rng),
                agreed: hostile_u32(rng),
                moved_m: f64_value(rng, finite),
                turned_rad: f64_value(rng, finite),
                applied: hostile_u64(rng),
                gated: hostile_u64(rng),
                recovered: hostile_u64(rng),
            }),
        }),
    }
}

/// A tile index: near the map mostly, anywhere sometimes.
fn coord(rng: &mut impl Rng) -> (i32, i32) {
    if rng.gen_bool(0.7) {
        (rng.gen_range(-9..=9), rng.gen_range(-9..=9))
    } else {
        (hostile_i32(rng), hostile_i32(rng))
    }
}

/// A checkpoint file in `dir`: written by `checkpoint::write`, maybe damaged (or replaced
/// by a directory, removed, emptied), read by `checkpoint::read`; one readable checkpoint
/// in [`RESTORE_EVERY`] is restored into a fresh agent that then steps.
pub fn checkpoint_file(rng: &mut impl Rng, dir: &Path, case: u64) -> Outcome {
    let path = checkpoint::path_for(dir, 0);
    if path.is_dir() {
        std::fs::remove_dir_all(&path).ok(); // a damage that fails leaves the file as it was
    }
    let ck = hostile_checkpoint(rng);
    if let Err(e) = checkpoint::write(&path, &ck) {
        return Outcome::violated("write", format!("checkpoint::write failed: {e}"));
    }
    let raw = checkpoint_raw(&ck);
    let mut intact = true;
    let mut absent = false;
    match rng.gen_range(0..20) {
        0 => {
            std::fs::remove_file(&path).ok(); // a damage that fails leaves the file as it was
            absent = true;
        }
        1 => {
            std::fs::remove_file(&path).ok(); // a damage that fails leaves the file as it was
            std::fs::create_dir(&path).ok(); // a damage that fails leaves the file as it was
            intact = false;
        }
        2 => {
            std::fs::write(&path, b"").ok(); // a damage that fails leaves the file as it was
            intact = false;
        }
        _ => {
            let d = damage(rng);
            if d != Damage::None {
                let mut bytes = match std::fs::read(&path) {
                    Ok(b) => b,
                    Err(e) => return Outcome::violated("write", format!("cannot read back: {e}")),
                };
                intact = apply(rng, d, &mut bytes, 16, 12, 8, &raw);
                if let Err(e) = std::fs::write(&path, &bytes) {
                    return Outcome::violated("write", format!("cannot damage: {e}"));
                }
            }
        }
    }
    let all_valid = ck.own_tiles.iter().all(tile_ok);
    match checkpoint::read(&path) {
        Ok(None) if absent => Outcome::at("absent"),
        Ok(None) => Outcome::violated("absent", "an existing file read as no checkpoint"),
        Ok(Some(got)) => {
            if absent {
                return Outcome::violated("ok", "a removed file read as a checkpoint");
            }
            if let Some(bad) = got.own_tiles.iter().find(|t| !tile_ok(t)) {
                return Outcome::violated(
                    "ok",
                    format!("accepted an invalid tile ({}, {})", bad.tx, bad.ty),
                );
            }
            if intact && !all_valid {
                return Outcome::violated("ok", "accepted a checkpoint with an invalid tile");
            }
            if intact && checkpoint_raw(&got) != raw {
                return Outcome::violated("ok", "round trip changed the checkpoint");
            }
            if !(case / ROUNDS).is_multiple_of(RESTORE_EVERY) {
                return Outcome::at("ok");
            }
            let refuse = got.robot_id >= lane::ROBOTS;
            match lane::restore_and_step(rng, &got, case) {
                Ok(()) if !refuse => Outcome::at("restored"),
                Err(_) if refuse => Outcome::at("restore-refused"),
                Ok(()) => Outcome::violated("restored", "restored another robot's checkpoint"),
                Err(e) => Outcome::violated("restore-refused", format!("refused its own: {e}")),
            }
        }
        Err(e) => {
            let stage = match e {
                CheckpointError::Io { .. } => "io",
                CheckpointError::Corrupt { .. } => "corrupt",
            };
            if intact && all_valid && !absent {
                return Outcome::violated(stage, format!("refused an intact valid file: {e}"));
            }
            Outcome::at(stage)
        }
    }
}

/// Checkpoint cases come once per round of generators.
const ROUNDS: u64 = super::Generator::ALL.len() as u64;
