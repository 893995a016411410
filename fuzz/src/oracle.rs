//! What the decoders promise, written down a second time from their documentation
//! (`ipc_types::envelope`, `ipc_types::tiles`, `world_server::world`), so a case is judged
//! by more than "it did not panic": an accepted input must satisfy these rules, and a
//! generated input that satisfies them must be accepted unchanged.

use ipc_types::config::MAX_ROBOTS;
use ipc_types::envelope::{
    EnvelopeError, KnownSummary, ShareBody, MAX_BODY_DECOMPRESSED, MAX_TILES_PER_ENVELOPE,
    MAX_TRAJECTORY_POINTS,
};
use ipc_types::tiles::{Tile, GP_TILE_AREA, HIT_BITS_LEN, TILE_AREA};
use ipc_types::Pose2;

/// A tile is valid when its encoding is known and its data has that encoding's length; a
/// delta tile (high bit of the encoding set) carries 12 bytes (base sequence number and
/// checksum) before data of the full encoding's length.
pub fn tile_ok(t: &Tile) -> bool {
    if t.encoding & 0x80 != 0 {
        let full = Tile {
            encoding: t.encoding & 0x7f,
            data: t.data.get(12..).map(<[u8]>::to_vec).unwrap_or_default(),
            ..t.clone()
        };
        return t.data.len() >= 12 && tile_ok(&full);
    }
    match t.encoding {
        1 => t.data.len() == TILE_AREA,
        2 => t.data.len() == 2 * GP_TILE_AREA,
        3 => t.data.len() == 2 * GP_TILE_AREA + HIT_BITS_LEN,
        _ => false,
    }
}

fn finite_pose(p: &Pose2) -> bool {
    p.x_m.is_finite() && p.y_m.is_finite() && p.yaw_rad.is_finite()
}

fn unit(v: f32) -> bool {
    (0.0..=1.0).contains(&v)
}

/// Why a body breaks the envelope contract, or `None` when it keeps it.
pub fn body_violation(b: &ShareBody) -> Option<&'static str> {
    if b.tiles.len() > MAX_TILES_PER_ENVELOPE {
        return Some("too many tiles");
    }
    if b.trajectory.len() > MAX_TRAJECTORY_POINTS {
        return Some("too many trajectory points");
    }
    if b.trajectory
        .iter()
        .any(|p| !(p.x_m.is_finite() && p.y_m.is_finite() && p.yaw_rad.is_finite()))
    {
        return Some("non-finite trajectory point");
    }
    let frames = b.frames.as_deref().unwrap_or_default();
    if frames.len() > MAX_ROBOTS {
        return Some("too many frames");
    }
    if frames
        .iter()
        .any(|f| !finite_pose(&f.transform) || !unit(f.confidence))
    {
        return Some("bad frame estimate");
    }
    if !unit(b.pose_confidence) {
        return Some("pose confidence outside [0, 1]");
    }
    if b.pose_odom.as_ref().is_some_and(|p| !finite_pose(p)) {
        return Some("non-finite pose");
    }
    if b.goal_odom
        .is_some_and(|(x, y)| !(x.is_finite() && y.is_finite()))
    {
        return Some("non-finite goal");
    }
    if b.tiles.iter().any(|t| !tile_ok(t)) {
        return Some("bad tile");
    }
    if b.known.as_ref().is_some_and(|k| !summary_ok(k)) {
        return Some("bad knowledge summary");
    }
    None
}

/// A knowledge summary by its documented limits: blocks of 1–32 cells, at most 2²²
/// blocks, one bit each (rounded up to bytes), every edge inside the i32 cell range.
fn summary_ok(k: &KnownSummary) -> bool {
    let n = k.width as usize * k.height as usize;
    let b = k.block_cells as i64;
    let inside = |m: i32, w: u16| {
        [m as i64 * b, (m as i64 + w as i64) * b]
            .iter()
            .all(|v| v.abs() <= i32::MAX as i64)
    };
    (1..=32).contains(&k.block_cells)
        && n <= 1 << 22
        && k.bits.len() == n.div_ceil(8)
        && inside(k.min_bx, k.width)
        && inside(k.min_by, k.height)
}

/// What decoding a well-framed envelope around `raw_len` bincode bytes of `body` must give,
/// when the whole envelope is `total` bytes.
pub fn expected_error(body: &ShareBody, raw_len: usize, total: usize) -> Option<ErrKind> {
    if total > ipc_types::config::MAX_ENVELOPE_BYTES {
        Some(ErrKind::TooLarge)
    } else if raw_len > MAX_BODY_DECOMPRESSED {
        Some(ErrKind::Decompress)
    } else if body_violation(body).is_some() {
        Some(ErrKind::Invalid)
    } else {
        None
    }
}

/// The kind of an [`EnvelopeError`], for counting and for expectations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum ErrKind {
    TooShort,
    TooLarge,
    BadMagic,
    UnsupportedVersion,
    BodyLength,
    Checksum,
    Decompress,
    Decode,
    Invalid,
    Encode,
}

impl ErrKind {
    pub fn of(e: &EnvelopeError) -> ErrKind {
        match e {
            EnvelopeError::TooShort(_) => ErrKind::TooShort,
            EnvelopeError::TooLarge(_) => ErrKind::TooLarge,
            EnvelopeError::BadMagic(_) => ErrKind::BadMagic,
            EnvelopeError::UnsupportedVersion(_) => ErrKind::UnsupportedVersion,
            EnvelopeError::BodyLength { .. } => ErrKind::BodyLength,
            EnvelopeError::Checksum => ErrKind::Checksum,
            EnvelopeError::Decompress(_) => ErrKind::Decompress,
            EnvelopeError::Decode(_) => ErrKind::Decode,
            EnvelopeError::Invalid(_) => ErrKind::Invalid,
            EnvelopeError::EncodeTooLarge(_) | EnvelopeError::Encode(_) => ErrKind::Encode,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ErrKind::TooShort => "too-short",
            ErrKind::TooLarge => "too-large",
            ErrKind::BadMagic => "bad-magic",
            ErrKind::UnsupportedVersion => "version",
            ErrKind::BodyLength => "body-length",
            ErrKind::Checksum => "checksum",
            ErrKind::Decompress => "zstd",
            ErrKind::Decode => "bincode",
            ErrKind::Invalid => "invalid",
            ErrKind::Encode => "encode",
        }
    }
}

/// Why a loaded world is not a usable grid, or `None`.
pub fn world_violation(w: &world_server::world::World) -> Option<&'static str> {
    if w.width == 0 || w.height == 0 {
        return Some("empty grid");
    }
    if w.width.checked_mul(w.height) != Some(w.occupied.len()) {
        return Some("grid size disagrees with width × height");
    }
    if w.width * w.height > world_server::world::MAX_CELLS {
        return Some("grid over MAX_CELLS");
    }
    if !(w.resolution_m.is_finite() && w.resolution_m > 0.0) {
        return Some("resolution not finite and positive");
    }
    let (x0, y0, x1, y1) = w.bounds();
    if ![x0, y0, x1, y1].iter().all(|v| v.is_finite()) {
        return Some("bounds not finite");
    }
    if !(x1 > x0 && y1 > y0) {
        return Some("bounds are empty");
    }
    None
}

/// Why a decoded PGM breaks its contract, or `None`.
pub fn pgm_violation(p: &world_server::world::Pgm) -> Option<&'static str> {
    if p.width == 0 || p.height == 0 {
        return Some("empty image");
    }
    if p.width.checked_mul(p.height) != Some(p.pixels.len()) {
        return Some("pixel count disagrees with width × height");
    }
    if p.maxval == 0 || p.maxval > 65535 {
        return Some("maxval outside 1..=65535");
    }
    if p.pixels.iter().any(|&v| v as u32 > p.maxval) {
        return Some("pixel above maxval");
    }
    None
}
