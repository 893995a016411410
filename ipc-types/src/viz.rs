//! What an agent shows of its mind, for live views and recordings (agent → orchestrator,
//! `robot/{i}/viz`, about once a second): its pose estimate, goal, planned path, frontier
//! clusters, Algorithm 2's predicted hull and where it believes its neighbours are — all in
//! its own `odom` frame. Nothing here feeds back into any decision.
//!
//! Wire format: magic `SVIZ`, format version (u16 LE), then the bincode-2 (standard config)
//! encoding of [`VizFrame`]. Decoding never panics; lists are bounded.

use serde::{Deserialize, Serialize};

use crate::frames::Pose2;

pub const VIZ_MAGIC: [u8; 4] = *b"SVIZ";
pub const VIZ_VERSION: u16 = 1;
/// Largest encoded frame (the service's slice bound).
pub const MAX_VIZ_BYTES: usize = 64 * 1024;
/// Points of a path, frontiers, hull vertices or neighbours kept at most.
pub const MAX_VIZ_POINTS: usize = 256;

/// One agent's view at a tick.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct VizFrame {
    pub robot: u32,
    pub tick: u64,
    /// Own pose estimate (odom frame).
    pub pose: Pose2,
    /// The goal being pursued and where it came from ("frontier", "region", "market",
    /// "fallback"; empty without a goal).
    pub goal: Option<(f32, f32)>,
    pub goal_source: String,
    /// The planned path, subsampled.
    pub path: Vec<(f32, f32)>,
    /// Eligible frontier clusters at the last replan: centroid and size in cells.
    pub frontiers: Vec<(f32, f32, u32)>,
    /// Algorithm 2's linearized predicted hull (`seal`), CCW.
    pub hull: Vec<(f32, f32)>,
    /// Estimated neighbour positions: (robot, x, y).
    pub neighbours: Vec<(u32, f32, f32)>,
    /// "exploring", "done", …
    pub state: String,
}

/// Why a viz frame was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum VizError {
    #[error("viz frame of {len} bytes is shorter than its 6-byte header")]
    Short { len: usize },
    #[error("viz frame magic {found:?} is not SVIZ")]
    Magic { found: [u8; 4] },
    #[error("viz frame version {found} is not {VIZ_VERSION}")]
    Version { found: u16 },
    #[error("viz frame of {len} bytes exceeds {MAX_VIZ_BYTES}")]
    TooLong { len: usize },
    #[error("viz frame body does not decode: {reason}")]
    Body { reason: String },
    #[error("viz frame list {list} has {len} entries, more than {MAX_VIZ_POINTS}")]
    TooMany { list: &'static str, len: usize },
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_VIZ_BYTES>()
}

impl VizFrame {
    /// Encodes the frame; lists longer than [`MAX_VIZ_POINTS`] are evenly thinned.
    pub fn encode(&self) -> Result<Vec<u8>, VizError> {
        let mut f = self.clone();
        thin(&mut f.path);
        thin(&mut f.frontiers);
        thin(&mut f.hull);
        thin(&mut f.neighbours);
        let mut out = VIZ_MAGIC.to_vec();
        out.extend_from_slice(&VIZ_VERSION.to_le_bytes());
        let body = bincode::serde::encode_to_vec(&f, config()).map_err(|e| VizError::Body {
            reason: e.to_string(),
        })?;
        out.extend_from_slice(&body);
        if out.len() > MAX_VIZ_BYTES {
            return Err(VizError::TooLong { len: out.len() });
        }
        Ok(out)
    }

    /// Decodes a frame; every malformed input is an error, never a panic.
    pub fn decode(bytes: &[u8]) -> Result<VizFrame, VizError> {
        if bytes.len() > MAX_VIZ_BYTES {
            return Err(VizError::TooLong { len: bytes.len() });
        }
        let (Some(magic), Some(version)) = (bytes.get(..4), bytes.get(4..6)) else {
            return Err(VizError::Short { len: bytes.len() });
        };
        let mut m = [0u8; 4];
        m.copy_from_slice(magic);
        if m != VIZ_MAGIC {
            return Err(VizError::Magic { found: m });
        }
        let v = u16::from_le_bytes([version[0], version[1]]);
        if v != VIZ_VERSION {
            return Err(VizError::Version { found: v });
        }
        let (f, _): (VizFrame, usize) = bincode::serde::decode_from_slice(&bytes[6..], config())
            .map_err(|e| VizError::Body {
                reason: e.to_string(),
            })?;
        for (list, len) in [
            ("path", f.path.len()),
            ("frontiers", f.frontiers.len()),
            ("hull", f.hull.len()),
            ("neighbours", f.neighbours.len()),
        ] {
            if len > MAX_VIZ_POINTS {
                return Err(VizError::TooMany { list, len });
            }
        }
        Ok(f)
    }
}

/// Keeps at most [`MAX_VIZ_POINTS`] evenly spaced entries (first and last kept).
fn thin<T: Clone>(v: &mut Vec<T>) {
    let n = v.len();
    if n <= MAX_VIZ_POINTS {
        return;
    }
    let k = MAX_VIZ_POINTS;
    *v = (0..k).map(|i| v[i * (n - 1) / (k - 1)].clone()).collect();
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_thins() {
        let f = VizFrame {
            robot: 2,
            tick: 77,
            pose: Pose2::new(1.0, -2.0, 0.5),
            goal: Some((3.0, 4.0)),
            goal_source: "region".into(),
            path: (0..1000).map(|i| (i as f32, 0.0)).collect(),
            frontiers: vec![(1.0, 1.0, 12)],
            hull: vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)],
            neighbours: vec![(0, 0.5, 0.5)],
            state: "exploring".into(),
        };
        let bytes = f.encode().unwrap();
        let back = VizFrame::decode(&bytes).unwrap();
        assert_eq!(back.path.len(), MAX_VIZ_POINTS);
        assert_eq!(back.path.first(), Some(&(0.0, 0.0)));
        assert_eq!(back.path.last(), Some(&(999.0, 0.0)));
        assert_eq!(back.frontiers, f.frontiers);
        assert_eq!(back.goal_source, "region");
    }

    #[test]
    fn garbage_is_refused() {
        assert!(matches!(
            VizFrame::decode(b"SV"),
            Err(VizError::Short { .. })
        ));
        assert!(matches!(
            VizFrame::decode(b"NOPE\x01\x00"),
            Err(VizError::Magic { .. })
        ));
        assert!(matches!(
            VizFrame::decode(b"SVIZ\x09\x00"),
            Err(VizError::Version { found: 9 })
        ));
        let mut b = VizFrame::default().encode().unwrap();
        b.truncate(b.len() - 1);
        assert!(VizFrame::decode(&b).is_err());
        for len in 0..64 {
            let junk: Vec<u8> = (0..len).map(|i| (i * 37 + 11) as u8).collect();
            let mut with_header = b"SVIZ\x01\x00".to_vec();
            with_header.extend_from_slice(&junk);
            // Whatever it returns, it must return.
            drop(VizFrame::decode(&with_header));
        }
    }
}
