//! World checkpoints (DESIGN §9, issue 14 item 3): what a restarted world-server needs to
//! continue a run exactly where the crashed one was.
//!
//! The server writes one every tick, at the moment every live agent has answered it (after
//! its sensors went out, before the physics step): the [`SimState`] of tick `k`, the commands that step `k → k+1`, and
//! the lockstep bookkeeping of every robot. A restarted server steps `k` with those
//! commands and publishes `k + 1`, so agents (which ignore ticks they have already seen)
//! and the orchestrator see the ticks continue. Cheap enough for every tick: the seen-cell
//! bitsets dominate (a bit per world cell per robot, ≈ 60 kB for the bookstore's team of
//! three), written to the page cache.
//!
//! File layout (all little-endian): magic `SEALWCKP` (8 bytes), format version (u32), CRC-32
//! of everything after it (u32), the checkpoint's tick (u64, so the orchestrator can poll
//! it cheaply with [`peek_tick`]), payload = bincode-2 standard([`WorldCheckpoint`]).
//! The frame (magic, version, CRC; temporary file + rename) is [`ipc_types::ckptfile`],
//! shared with the agents' checkpoints.

use std::io::Read;
use std::path::{Path, PathBuf};

use ipc_types::ckptfile::{self, CkptFileError};
use serde::{Deserialize, Serialize};

use crate::sim::SimState;

const MAGIC: &[u8; 8] = b"SEALWCKP";
const VERSION: u32 = 1;
const HEADER_BYTES: usize = 24;
const MAX_CHECKPOINT_BYTES: usize = 256 * 1024 * 1024;

/// Per robot: the server's lockstep bookkeeping at the checkpoint.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SlotState {
    /// The world waited for this robot's agent at the checkpoint's tick.
    pub live: bool,
    /// Its agent said hello during that tick: waited for from the next tick on.
    pub live_next: bool,
    /// The next tick is held until its agent (being restarted) says hello.
    pub hold: bool,
}

/// Everything a restarted world-server continues from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldCheckpoint {
    /// The simulation at tick `sim.tick`, that tick's sensors computed (its scans' cells
    /// are seen).
    pub sim: SimState,
    /// Per robot, the command that steps `sim.tick → sim.tick + 1` (`None`: the robot stood
    /// still, its agent did not answer).
    pub cmds: Vec<Option<(f64, f64)>>,
    pub slots: Vec<SlotState>,
}

impl WorldCheckpoint {
    pub fn tick(&self) -> u64 {
        self.sim.tick
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("world checkpoint {path} cannot be read or written: {reason}")]
    Io { path: PathBuf, reason: String },
    #[error("world checkpoint {path} is corrupt: {reason}")]
    Corrupt { path: PathBuf, reason: String },
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_CHECKPOINT_BYTES>()
}

/// Writes `ck` to `path` atomically ([`ipc_types::ckptfile`]).
pub fn write(path: &Path, ck: &WorldCheckpoint) -> Result<(), CheckpointError> {
    let payload = bincode::serde::encode_to_vec(ck, config()).map_err(|e| CheckpointError::Io {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    let tick = ck.tick().to_le_bytes();
    ckptfile::write(path, MAGIC, VERSION, &[&tick, &payload]).map_err(|e| match e {
        CkptFileError::Io { source, .. } => CheckpointError::Io {
            path: path.to_path_buf(),
            reason: source.to_string(),
        },
        e => CheckpointError::Corrupt {
            path: path.to_path_buf(),
            reason: e.to_string(),
        },
    })
}

/// Loads a checkpoint; `Ok(None)` when there is none.
pub fn read(path: &Path) -> Result<Option<WorldCheckpoint>, CheckpointError> {
    let bytes = ckptfile::read_bytes(path).map_err(|e| CheckpointError::Io {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    let Some(bytes) = bytes else {
        return Ok(None);
    };
    decode(&bytes)
        .map(Some)
        .map_err(|reason| CheckpointError::Corrupt {
            path: path.to_path_buf(),
            reason,
        })
}

fn decode(bytes: &[u8]) -> Result<WorldCheckpoint, String> {
    let tick = header_tick(bytes)?;
    ckptfile::body(bytes, MAGIC, VERSION).map_err(|e| e.to_string())?;
    let (ck, used): (WorldCheckpoint, usize) =
        bincode::serde::decode_from_slice(&bytes[HEADER_BYTES..], config())
            .map_err(|e| e.to_string())?;
    if used != bytes.len() - HEADER_BYTES {
        return Err("trailing bytes after the payload".into());
    }
    if ck.tick() != tick {
        return Err(format!(
            "header says tick {tick}, payload tick {}",
            ck.tick()
        ));
    }
    let n = ck.sim.bodies.len();
    if ck.cmds.len() != n || ck.slots.len() != n {
        return Err(format!(
            "{n} robots but {} commands and {} slots",
            ck.cmds.len(),
            ck.slots.len()
        ));
    }
    Ok(ck)
}

/// Magic and version checked; the header's tick.
fn header_tick(bytes: &[u8]) -> Result<u64, String> {
    if bytes.len() < HEADER_BYTES {
        return Err("bad magic (not a world checkpoint)".into());
    }
    ckptfile::check_header(bytes, MAGIC, VERSION).map_err(|e| e.to_string())?;
    let mut t = [0u8; 8];
    t.copy_from_slice(&bytes[16..24]);
    Ok(u64::from_le_bytes(t))
}

/// The tick of the checkpoint at `path` from its header alone (`None`: no readable
/// checkpoint). For the orchestrator, which waits until the world has checkpointed a tick
/// before it injects a fault there.
pub fn peek_tick(path: &Path) -> Option<u64> {
    let mut f = std::fs::File::open(path).ok()?;
    let mut head = [0u8; HEADER_BYTES];
    f.read_exact(&mut head).ok()?;
    header_tick(&head).ok()
}

/// Where a run keeps its world checkpoint, beside the agents' ones.
pub fn path_in(checkpoint_dir: &Path) -> PathBuf {
    checkpoint_dir.join("world.ckpt")
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::sim::Sim;
    use crate::starts::default_starts;
    use crate::world::World;
    use ipc_types::config::SimConfig;

    fn sim() -> Sim {
        let w = World::builtin("bookstore").unwrap();
        let cfg = SimConfig::default();
        let s = default_starts(&w, Some("bookstore"), 3, 4, cfg.robot.radius_m).unwrap();
        Sim::new(w, s, cfg, 4).unwrap()
    }

    fn drive(sim: &mut Sim, ticks: u64) {
        let mut out = vec![0f32; 1500];
        for t in 0..ticks {
            for r in 0..3 {
                sim.scan(r, &mut out);
            }
            let cmd = |i: u64| match (t / 7 + i) % 3 {
                0 => Some((0.2, 0.1)),
                1 => None,
                _ => Some((0.1, -0.5)),
            };
            sim.step_control(&[cmd(0), cmd(1), cmd(2)]);
        }
    }

    fn checkpoint_of(sim: &Sim) -> WorldCheckpoint {
        WorldCheckpoint {
            sim: sim.snapshot(),
            cmds: vec![Some((0.2, 0.0)), None, Some((-0.1, 0.3))],
            slots: vec![
                SlotState {
                    live: true,
                    ..SlotState::default()
                },
                SlotState {
                    hold: true,
                    ..SlotState::default()
                },
                SlotState::default(),
            ],
        }
    }

    /// A restored sim continues bit for bit like the original.
    #[test]
    fn restore_continues_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = path_in(dir.path());
        let mut a = sim();
        drive(&mut a, 40);
        let ck = checkpoint_of(&a);
        write(&path, &ck).unwrap();
        assert_eq!(peek_tick(&path), Some(40));
        let back = read(&path).unwrap().unwrap();
        assert_eq!(back, ck);
        let mut b = sim();
        b.restore(&back.sim).unwrap();
        assert_eq!(b.snapshot(), a.snapshot());
        drive(&mut a, 30);
        drive(&mut b, 30);
        assert_eq!(a.snapshot(), b.snapshot());
        let (ta, tb) = (a.truth(), b.truth());
        for (x, y) in ta.robots().iter().zip(tb.robots()) {
            assert_eq!(x.x_m.to_bits(), y.x_m.to_bits());
            assert_eq!(x.ticks_uncommanded, y.ticks_uncommanded);
        }
        assert!(ta.robots()[0].ticks_uncommanded > 0);
        let (mut sa, mut sb) = (vec![0f32; 1500], vec![0f32; 1500]);
        a.scan(1, &mut sa);
        b.scan(1, &mut sb);
        assert_eq!(sa, sb);
        assert_eq!(
            a.radio(2).links()[0].rssi_dbm,
            b.radio(2).links()[0].rssi_dbm
        );
    }

    #[test]
    fn corrupt_or_foreign_checkpoints_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = path_in(dir.path());
        assert!(read(&path).unwrap().is_none());
        assert_eq!(peek_tick(&path), None);
        let mut a = sim();
        drive(&mut a, 3);
        write(&path, &checkpoint_of(&a)).unwrap();
        let good = std::fs::read(&path).unwrap();
        for at in [0, 9, 13, 20, good.len() / 2, good.len() - 1] {
            let mut bad = good.clone();
            bad[at] ^= 0x40;
            std::fs::write(&path, &bad).unwrap();
            assert!(read(&path).is_err(), "flipped byte {at} accepted");
        }
        std::fs::write(&path, &good[..good.len() - 5]).unwrap();
        assert!(read(&path).is_err());
        // Another seed's sim refuses the snapshot and stays as it was.
        let w = World::builtin("bookstore").unwrap();
        let cfg = SimConfig::default();
        let s = default_starts(&w, Some("bookstore"), 3, 4, cfg.robot.radius_m).unwrap();
        let mut other = Sim::new(w, s, cfg, 5).unwrap();
        let before = other.snapshot();
        let e = other.restore(&a.snapshot()).unwrap_err().to_string();
        assert!(e.contains("another run"), "{e}");
        assert_eq!(other.snapshot(), before);
    }
}
