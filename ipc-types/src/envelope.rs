//! The share envelope: the only thing that crosses between agents (DESIGN §2).
//!
//! Wire layout (little endian):
//!
//! | offset | bytes | field |
//! |---|---|---|
//! | 0 | 4 | magic `SEAL` |
//! | 4 | 2 | protocol version ([`PROTOCOL_VERSION`]) |
//! | 6 | 2 | flags (0) |
//! | 8 | 4 | sender robot id |
//! | 12 | 4 | sender epoch (incarnation) |
//! | 16 | 8 | sequence number (per epoch, from 1) |
//! | 24 | 8 | tick the envelope was produced in |
//! | 32 | 4 | body length |
//! | 36 | 4 | CRC-32 of the body |
//! | 40 | … | body: zstd frame, with the share dictionary ([`crate::sharedict`]), of the bincode-2 (standard config) encoding of [`ShareBody`] |
//!
//! Decoding never panics; every malformed input maps to an [`EnvelopeError`].

use serde::{Deserialize, Serialize};

use crate::config::MAX_ENVELOPE_BYTES;
use crate::frames::Pose2;
pub use crate::knownwire::KnownSummary;
use crate::tiles::Tile;

pub const MAGIC: [u8; 4] = *b"SEAL";
/// 6: [`ShareBody::known`], the sender's knowledge summary, and [`ShareBody::wants_known`].
/// 5: [`ShareBody::frames`] is optional (`None`: as in the sender's previous envelope).
/// 4: the body is compressed with the share dictionary ([`crate::sharedict`]); 3 without.
/// 3: tiles may be deltas against the sender's previous version of them
/// ([`crate::tiledelta`]) and the trajectory is packed ([`crate::trajwire`]); 2 had full
/// tiles only and the trajectory point by point.
pub const PROTOCOL_VERSION: u16 = 6;
pub const HEADER_LEN: usize = 40;
/// Upper bound on the decompressed body, so a hostile zstd frame cannot balloon memory.
pub const MAX_BODY_DECOMPRESSED: usize = 8 * 1024 * 1024;
/// Upper bound on tiles in one envelope.
pub const MAX_TILES_PER_ENVELOPE: usize = 4096;
/// Upper bound on trajectory points in one envelope.
pub const MAX_TRAJECTORY_POINTS: usize = 256;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EnvelopeHeader {
    pub sender: u32,
    pub epoch: u32,
    pub seq: u64,
    pub tick: u64,
}

/// Ask robot `to` for every tile it changed after `since_seq` of its epoch `since_epoch`
/// (`since_seq` 0: a full resync).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ResyncRequest {
    pub to: u32,
    pub since_epoch: u32,
    pub since_seq: u64,
}

/// "This envelope, together with what you had up to `since_seq`, brings you up to date":
/// the answer to a [`ResyncRequest`] of robot `for_robot`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ResyncCover {
    pub for_robot: u32,
    pub since_seq: u64,
}

/// One of the sender's own-pose estimates (its `odom` frame) at a tick: the trajectory
/// neighbours pair with their RSSI measurements (DGORL range edges, DESIGN §6.4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajPoint {
    pub tick: u64,
    pub x_m: f32,
    pub y_m: f32,
    pub yaw_rad: f32,
}

/// The sender's current estimate of another robot's frame, `odom_sender_from_odom_robot`,
/// with its confidence in `[0, 1]` (used for the consistency of triples of robots).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameEstimate {
    pub robot: u32,
    pub transform: Pose2,
    pub confidence: f32,
    /// Confirmed by the sender's map matching (what a teammate may relay).
    pub map_supported: bool,
}

/// The body of a share envelope.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ShareBody {
    /// Sender's pose estimate in its own odom frame.
    pub pose_odom: Option<Pose2>,
    /// Sender's current goal in its own odom frame.
    pub goal_odom: Option<(f64, f64)>,
    /// The sender has no reachable frontier left.
    pub done: bool,
    pub tiles: Vec<Tile>,
    pub resync_requests: Vec<ResyncRequest>,
    pub covers: Vec<ResyncCover>,
    /// The sender's recent own-pose estimates, oldest first (localization modes without
    /// known start poses; empty otherwise). On the wire packed by [`crate::trajwire`].
    #[serde(with = "crate::trajwire")]
    pub trajectory: Vec<TrajPoint>,
    /// The sender's estimates of other robots' frames; `None` when they are the same as in
    /// its previous envelope (the receiver keeps what it has; issue 15: frames are sent
    /// when they change and on heartbeats, not in every envelope).
    pub frames: Option<Vec<FrameEstimate>>,
    /// The sender's own-pose confidence in `[0, 1]` (1 − normalised Eq. 14 entropy of its
    /// particle filter; 1 in modes without one): weights its map in the receivers' fusion.
    pub pose_confidence: f32,
    /// What the sender knows of the building, its own and its teammates' knowledge
    /// ([`crate::knownwire`]; protocol 6): sent, while a neighbour wants summaries, when
    /// a teammate is met and every 30 s if it changed; `None` otherwise.
    pub known: Option<KnownSummary>,
    /// The sender wants its neighbours' knowledge summaries: it has not heard every
    /// teammate lately, so its fused map may lack what they know (protocol 6).
    pub wants_known: bool,
}

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum EnvelopeError {
    #[error("envelope is {0} bytes, shorter than the {HEADER_LEN}-byte header")]
    TooShort(usize),
    #[error("envelope is {0} bytes, over the {MAX_ENVELOPE_BYTES}-byte limit")]
    TooLarge(usize),
    #[error("bad magic {0:?}")]
    BadMagic([u8; 4]),
    #[error("unsupported protocol version {0} (this build speaks {PROTOCOL_VERSION})")]
    UnsupportedVersion(u16),
    #[error("header says {declared} body bytes, envelope carries {actual}")]
    BodyLength { declared: usize, actual: usize },
    #[error("body checksum mismatch")]
    Checksum,
    #[error("body does not decompress: {0}")]
    Decompress(String),
    #[error("body does not decode: {0}")]
    Decode(String),
    #[error("body is invalid: {0}")]
    Invalid(String),
    #[error("body encodes to {0} bytes, over the envelope limit")]
    EncodeTooLarge(usize),
    #[error("body does not encode: {0}")]
    Encode(String),
}

fn bincode_config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_BODY_DECOMPRESSED>()
}

/// Encodes an envelope. `level` is the zstd level (1–3 are the sensible range here).
pub fn encode(
    header: &EnvelopeHeader,
    body: &ShareBody,
    level: i32,
) -> Result<Vec<u8>, EnvelopeError> {
    let raw = bincode::serde::encode_to_vec(body, bincode_config())
        .map_err(|e| EnvelopeError::Encode(e.to_string()))?;
    crate::sharedict::maybe_keep_sample(header.sender, header.seq, &raw);
    let compressed = crate::sharedict::compress(&raw, level)
        .map_err(|e| EnvelopeError::Encode(e.to_string()))?;
    let total = HEADER_LEN + compressed.len();
    if total > MAX_ENVELOPE_BYTES {
        return Err(EnvelopeError::EncodeTooLarge(total));
    }
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&PROTOCOL_VERSION.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&header.sender.to_le_bytes());
    out.extend_from_slice(&header.epoch.to_le_bytes());
    out.extend_from_slice(&header.seq.to_le_bytes());
    out.extend_from_slice(&header.tick.to_le_bytes());
    out.extend_from_slice(&(compressed.len() as u32).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&compressed).to_le_bytes());
    out.extend_from_slice(&compressed);
    Ok(out)
}

fn le_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}
fn le_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// Reads and checks the header only (cheap; no decompression).
pub fn decode_header(bytes: &[u8]) -> Result<EnvelopeHeader, EnvelopeError> {
    if bytes.len() < HEADER_LEN {
        return Err(EnvelopeError::TooShort(bytes.len()));
    }
    if bytes.len() > MAX_ENVELOPE_BYTES {
        return Err(EnvelopeError::TooLarge(bytes.len()));
    }
    let magic = [bytes[0], bytes[1], bytes[2], bytes[3]];
    if magic != MAGIC {
        return Err(EnvelopeError::BadMagic(magic));
    }
    let version = le_u16(bytes, 4);
    if version != PROTOCOL_VERSION {
        return Err(EnvelopeError::UnsupportedVersion(version));
    }
    let flags = le_u16(bytes, 6);
    if flags != 0 {
        return Err(EnvelopeError::Invalid(format!(
            "unknown header flags {flags:#06x}"
        )));
    }
    let declared = le_u32(bytes, 32) as usize;
    let actual = bytes.len() - HEADER_LEN;
    if declared != actual {
        return Err(EnvelopeError::BodyLength { declared, actual });
    }
    Ok(EnvelopeHeader {
        sender: le_u32(bytes, 8),
        epoch: le_u32(bytes, 12),
        seq: le_u64(bytes, 16),
        tick: le_u64(bytes, 24),
    })
}

/// Decodes and validates a whole envelope.
pub fn decode(bytes: &[u8]) -> Result<(EnvelopeHeader, ShareBody), EnvelopeError> {
    let header = decode_header(bytes)?;
    let body_bytes = &bytes[HEADER_LEN..];
    if crc32fast::hash(body_bytes) != le_u32(bytes, 36) {
        return Err(EnvelopeError::Checksum);
    }
    let raw = crate::sharedict::decompress(body_bytes, MAX_BODY_DECOMPRESSED)
        .map_err(|e| EnvelopeError::Decompress(e.to_string()))?;
    let (body, used): (ShareBody, usize) =
        bincode::serde::decode_from_slice(&raw, bincode_config())
            .map_err(|e| EnvelopeError::Decode(e.to_string()))?;
    if used != raw.len() {
        return Err(EnvelopeError::Decode(format!(
            "{} trailing bytes after the body",
            raw.len() - used
        )));
    }
    validate(&body)?;
    Ok((header, body))
}

fn finite_pose(p: &Pose2) -> bool {
    p.is_finite()
}

fn validate(body: &ShareBody) -> Result<(), EnvelopeError> {
    if body.tiles.len() > MAX_TILES_PER_ENVELOPE {
        return Err(EnvelopeError::Invalid(format!(
            "{} tiles, over the limit of {MAX_TILES_PER_ENVELOPE}",
            body.tiles.len()
        )));
    }
    if body.trajectory.len() > MAX_TRAJECTORY_POINTS {
        return Err(EnvelopeError::Invalid(format!(
            "{} trajectory points, over the limit of {MAX_TRAJECTORY_POINTS}",
            body.trajectory.len()
        )));
    }
    if body
        .trajectory
        .iter()
        .any(|p| !(p.x_m.is_finite() && p.y_m.is_finite() && p.yaw_rad.is_finite()))
    {
        return Err(EnvelopeError::Invalid("non-finite trajectory point".into()));
    }
    let frames = body.frames.as_deref().unwrap_or_default();
    if frames.len() > crate::config::MAX_ROBOTS {
        return Err(EnvelopeError::Invalid(format!(
            "{} frame estimates, more than robots",
            frames.len()
        )));
    }
    if frames
        .iter()
        .any(|f| !f.transform.is_finite() || !(0.0..=1.0).contains(&f.confidence))
    {
        return Err(EnvelopeError::Invalid("invalid frame estimate".into()));
    }
    if !(0.0..=1.0).contains(&body.pose_confidence) {
        return Err(EnvelopeError::Invalid(
            "pose confidence outside [0, 1]".into(),
        ));
    }
    if let Some(p) = &body.pose_odom {
        if !finite_pose(p) {
            return Err(EnvelopeError::Invalid("non-finite pose".into()));
        }
    }
    if let Some((x, y)) = body.goal_odom {
        if !(x.is_finite() && y.is_finite()) {
            return Err(EnvelopeError::Invalid("non-finite goal".into()));
        }
    }
    if let Some(k) = &body.known {
        k.validate().map_err(EnvelopeError::Invalid)?;
    }
    for t in &body.tiles {
        if crate::tiledelta::is_delta(t) {
            crate::tiledelta::validate(t).map_err(EnvelopeError::Invalid)?;
        } else {
            t.validate().map_err(EnvelopeError::Invalid)?;
        }
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::tiles::{TileEncoding, TILE_AREA};
    use proptest::prelude::*;

    fn sample_body() -> ShareBody {
        ShareBody {
            pose_odom: Some(Pose2::new(1.0, -2.0, 0.3)),
            goal_odom: Some((3.0, 4.0)),
            done: false,
            tiles: (0..5)
                .map(|i| Tile {
                    tx: i,
                    ty: -i,
                    version: 7,
                    encoding: TileEncoding::LogOddsI8 as u8,
                    data: (0..TILE_AREA).map(|c| (c % 7) as u8).collect(),
                })
                .collect(),
            resync_requests: vec![ResyncRequest {
                to: 2,
                since_epoch: 1,
                since_seq: 0,
            }],
            covers: vec![ResyncCover {
                for_robot: 1,
                since_seq: 3,
            }],
            trajectory: vec![TrajPoint {
                tick: 4,
                x_m: 1.0,
                y_m: -2.0,
                yaw_rad: 0.3,
            }],
            frames: Some(vec![FrameEstimate {
                robot: 2,
                transform: Pose2::new(0.5, 0.8, -0.1),
                confidence: 0.9,
                map_supported: true,
            }]),
            pose_confidence: 0.7,
            known: Some(KnownSummary::from_fn(4, (-3, 2), (9, 5), |x, y| x > y)),
            wants_known: true,
        }
    }

    fn header() -> EnvelopeHeader {
        EnvelopeHeader {
            sender: 1,
            epoch: 2,
            seq: 42,
            tick: 1000,
        }
    }

    #[test]
    fn round_trip() {
        let bytes = encode(&header(), &sample_body(), 1).unwrap();
        let (h, b) = decode(&bytes).unwrap();
        assert_eq!(h, header());
        assert_eq!(b, sample_body());
    }

    #[test]
    fn truncation_is_rejected_at_every_length() {
        let bytes = encode(&header(), &sample_body(), 1).unwrap();
        for n in 0..bytes.len() {
            assert!(decode(&bytes[..n]).is_err(), "accepted a {n}-byte prefix");
        }
    }

    #[test]
    fn corrupt_body_fails_checksum() {
        let mut bytes = encode(&header(), &sample_body(), 1).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 0x55;
        assert_eq!(decode(&bytes), Err(EnvelopeError::Checksum));
    }

    #[test]
    fn oversized_is_rejected() {
        let bytes = vec![0u8; MAX_ENVELOPE_BYTES + 1];
        assert!(matches!(decode(&bytes), Err(EnvelopeError::TooLarge(_))));
    }

    #[test]
    fn wrong_version_is_rejected() {
        let mut bytes = encode(&header(), &sample_body(), 1).unwrap();
        bytes[4] = 9;
        assert_eq!(decode(&bytes), Err(EnvelopeError::UnsupportedVersion(9)));
    }

    /// A valid header and checksum around the compressed body bytes `compressed`.
    fn framed(compressed: &[u8]) -> Vec<u8> {
        let mut bytes = encode(&header(), &ShareBody::default(), 1).unwrap();
        bytes.truncate(HEADER_LEN);
        bytes[32..36].copy_from_slice(&(compressed.len() as u32).to_le_bytes());
        bytes[36..40].copy_from_slice(&crc32fast::hash(compressed).to_le_bytes());
        bytes.extend_from_slice(compressed);
        bytes
    }

    #[test]
    fn valid_frame_with_hostile_content_is_rejected() {
        // A correctly framed and checksummed body whose tile lies about its size.
        let mut body = sample_body();
        body.tiles[0].data.truncate(10);
        let raw = bincode::serde::encode_to_vec(&body, bincode_config()).unwrap();
        let compressed = crate::sharedict::compress(&raw, 1).unwrap();
        let bytes = framed(&compressed);
        assert!(matches!(decode(&bytes), Err(EnvelopeError::Invalid(_))));
    }

    /// Protocol 6: a knowledge summary whose bits do not match its extent is refused.
    #[test]
    fn summary_with_wrong_bit_count_is_rejected() {
        let mut body = sample_body();
        if let Some(k) = body.known.as_mut() {
            k.bits.push(0);
        }
        let raw = bincode::serde::encode_to_vec(&body, bincode_config()).unwrap();
        let compressed = crate::sharedict::compress(&raw, 1).unwrap();
        let bytes = framed(&compressed);
        match decode(&bytes) {
            Err(EnvelopeError::Invalid(m)) => assert!(m.contains("knowledge summary"), "{m}"),
            other => panic!("accepted: {other:?}"),
        }
    }

    #[test]
    fn zstd_bomb_is_bounded() {
        let raw = vec![0u8; MAX_BODY_DECOMPRESSED + 1024];
        let compressed = crate::sharedict::compress(&raw, 3).unwrap();
        let bytes = framed(&compressed);
        assert!(matches!(decode(&bytes), Err(EnvelopeError::Decompress(_))));
    }

    proptest! {
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
            // Random bytes never carry the magic: an error, not a panic.
            prop_assert!(decode(&bytes).is_err());
        }

        #[test]
        fn random_body_after_valid_header_never_panics(
            body in proptest::collection::vec(any::<u8>(), 0..512)
        ) {
            let mut bytes = encode(&header(), &ShareBody::default(), 1).unwrap();
            bytes.truncate(HEADER_LEN);
            bytes[32..36].copy_from_slice(&(body.len() as u32).to_le_bytes());
            bytes[36..40].copy_from_slice(&crc32fast::hash(&body).to_le_bytes());
            bytes.extend_from_slice(&body);
            // A random body is no zstd frame: an error, not a panic.
            prop_assert!(decode(&bytes).is_err());
        }

        #[test]
        fn bit_flips_are_rejected(pos in 0usize..4096, bit in 0u8..8) {
            let bytes = encode(&header(), &sample_body(), 1).unwrap();
            let mut b = bytes.clone();
            let p = pos % b.len();
            b[p] ^= 1 << bit;
            // Header fields (sender, epoch, seq, tick) are not covered by the checksum; a flip
            // there still yields a well-formed envelope. Everything else must be rejected.
            if !(8..32).contains(&p) {
                prop_assert!(decode(&b).is_err());
            }
        }
    }
}
