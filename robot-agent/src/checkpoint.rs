//! Agent checkpoints (DESIGN §9): the agent's own map and share bookkeeping, written
//! atomically (temp file + rename), versioned and checksummed, so a killed agent resumes
//! with everything it ever shared.
//!
//! File layout: magic `SEALCKPT` (8 bytes), format version (u32 LE), CRC-32 of the payload
//! (u32 LE), payload = zstd(bincode-2 standard([`Checkpoint`])); the frame is
//! [`ipc_types::ckptfile`], shared with the world's checkpoint.

use std::path::{Path, PathBuf};

use ipc_types::ckptfile::{self, CkptFileError};
use ipc_types::tiles::Tile;
use serde::{Deserialize, Serialize};

const MAGIC: &[u8; 8] = b"SEALCKPT";
const VERSION: u32 = 4;
const MAX_CHECKPOINT_BYTES: usize = 64 * 1024 * 1024;

#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Checkpoint {
    pub robot_id: u32,
    pub epoch: u32,
    /// Last envelope sequence number used.
    pub seq: u64,
    pub tick: u64,
    /// Every non-empty tile of the agent's own map.
    pub own_tiles: Vec<Tile>,
    /// Per own tile: sequence number of the envelope that last carried a change of it.
    pub tile_seq: Vec<((i32, i32), u64)>,
    /// Tiles changed but not yet shared.
    pub unsent: Vec<(i32, i32)>,
    /// Localization state at `tick` (modes that estimate poses).
    pub localization: Option<LocalizationCheckpoint>,
    /// The brain's goal blacklist: (point in the own odom frame, until tick, strikes), so a
    /// restarted agent does not walk back to the frontiers it already gave up.
    pub blacklist: Vec<((f64, f64), u64, u32)>,
}

/// What a restarted agent needs to continue its pose estimate: the estimate and the raw
/// odometry at the checkpoint tick (the world's odometry keeps integrating while the agent
/// is down, so `estimate ∘ odom⁻¹ ∘ odom_now` continues it) and the frames of neighbours.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct LocalizationCheckpoint {
    pub estimate: ipc_types::Pose2,
    pub odom: ipc_types::Pose2,
    /// (robot, `odom_self_from_odom_robot`, confidence, map-supported).
    pub frames: Vec<(u32, ipc_types::Pose2, f64, bool)>,
    /// The own-pose filter's wall-direction heading reference (modes with the filter).
    pub heading: Option<crate::localization::pf::heading::HeadingState>,
}

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("checkpoint {path} cannot be read or written: {reason}")]
    Io { path: PathBuf, reason: String },
    #[error("checkpoint {path} is corrupt: {reason}")]
    Corrupt { path: PathBuf, reason: String },
}

pub fn path_for(dir: &Path, robot: usize) -> PathBuf {
    dir.join(format!("agent-{robot}.ckpt"))
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_CHECKPOINT_BYTES>()
}

/// Writes `ckpt` to `path` atomically ([`ipc_types::ckptfile`]).
pub fn write(path: &Path, ckpt: &Checkpoint) -> Result<(), CheckpointError> {
    let io = |reason: String| CheckpointError::Io {
        path: path.to_path_buf(),
        reason,
    };
    let raw = bincode::serde::encode_to_vec(ckpt, config()).map_err(|e| io(e.to_string()))?;
    let payload = zstd::bulk::compress(&raw, 1).map_err(|e| io(e.to_string()))?;
    ckptfile::write(path, MAGIC, VERSION, &[&payload]).map_err(|e| file_error(path, e))
}

/// The shared file frame's error as this checkpoint's.
fn file_error(path: &Path, e: CkptFileError) -> CheckpointError {
    match e {
        CkptFileError::Io { source, .. } => CheckpointError::Io {
            path: path.to_path_buf(),
            reason: source.to_string(),
        },
        e => CheckpointError::Corrupt {
            path: path.to_path_buf(),
            reason: e.to_string(),
        },
    }
}

/// Loads a checkpoint; `Ok(None)` when there is none.
pub fn read(path: &Path) -> Result<Option<Checkpoint>, CheckpointError> {
    let Some(bytes) = ckptfile::read_bytes(path).map_err(|e| file_error(path, e))? else {
        return Ok(None);
    };
    let corrupt = |reason: String| CheckpointError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let payload = ckptfile::body(&bytes, MAGIC, VERSION).map_err(|e| file_error(path, e))?;
    let raw = zstd::bulk::decompress(payload, MAX_CHECKPOINT_BYTES)
        .map_err(|e| corrupt(e.to_string()))?;
    let (ckpt, _): (Checkpoint, usize) =
        bincode::serde::decode_from_slice(&raw, config()).map_err(|e| corrupt(e.to_string()))?;
    for t in &ckpt.own_tiles {
        t.validate().map_err(corrupt)?;
    }
    Ok(Some(ckpt))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::tiles::TILE_AREA;

    fn sample() -> Checkpoint {
        Checkpoint {
            robot_id: 2,
            epoch: 3,
            seq: 99,
            tick: 1234,
            own_tiles: vec![Tile {
                tx: -1,
                ty: 4,
                version: 98,
                encoding: 1,
                data: vec![5; TILE_AREA],
            }],
            tile_seq: vec![((-1, 4), 98)],
            unsent: vec![(0, 0)],
            localization: Some(LocalizationCheckpoint {
                estimate: ipc_types::Pose2::new(1.0, 2.0, 0.5),
                odom: ipc_types::Pose2::new(1.1, 1.9, 0.45),
                frames: vec![(1, ipc_types::Pose2::new(0.0, 0.8, 0.0), 0.9, true)],
                heading: Some(crate::localization::pf::heading::HeadingState {
                    reference: Some(0.3),
                    judged: 40,
                    agreed: 38,
                    moved_m: 12.5,
                    turned_rad: 9.0,
                    applied: 38,
                    gated: 2,
                    ..Default::default()
                }),
            }),
            blacklist: vec![((1.5, -0.5), 900, 1)],
        }
    }

    #[test]
    fn round_trip_and_missing() {
        let dir = tempfile::tempdir().unwrap();
        let p = path_for(dir.path(), 2);
        assert!(read(&p).unwrap().is_none());
        write(&p, &sample()).unwrap();
        assert_eq!(read(&p).unwrap().unwrap(), sample());
    }

    #[test]
    fn corruption_is_detected() {
        let dir = tempfile::tempdir().unwrap();
        let p = path_for(dir.path(), 0);
        write(&p, &sample()).unwrap();
        let mut bytes = std::fs::read(&p).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 0xff;
        std::fs::write(&p, &bytes).unwrap();
        assert!(matches!(read(&p), Err(CheckpointError::Corrupt { .. })));
        std::fs::write(&p, b"garbage").unwrap();
        assert!(matches!(read(&p), Err(CheckpointError::Corrupt { .. })));
    }
}
