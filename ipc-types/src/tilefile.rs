//! A set of map tiles as bytes: how an agent hands its final fused map to the orchestrator
//! (`maps/agent-<i>.fused` in the run's checkpoint folder; DESIGN §7 `map_ssim` compares
//! "each agent's final fused map" with the ground truth).
//!
//! Layout: magic `SEALTILE` (8 bytes), format version (u32 LE), robot id (u32 LE), tick
//! (u64 LE), CRC-32 of the payload (u32 LE), payload = zstd(bincode-2 standard(`Vec<Tile>`)).
//! Decoding never panics; every tile is validated.

use crate::tiles::Tile;

const MAGIC: &[u8; 8] = b"SEALTILE";
const VERSION: u32 = 1;
const HEADER: usize = 8 + 4 + 4 + 8 + 4;
const MAX_BYTES: usize = 64 * 1024 * 1024;

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum TileFileError {
    #[error("not a tile file (bad magic or too short)")]
    BadMagic,
    #[error("unsupported tile-file version {0}")]
    Version(u32),
    #[error("tile file checksum mismatch")]
    Checksum,
    #[error("tile file body is invalid: {0}")]
    Body(String),
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_BYTES>()
}

pub fn encode(robot: u32, tick: u64, tiles: &[Tile]) -> Result<Vec<u8>, TileFileError> {
    let raw = bincode::serde::encode_to_vec(tiles, config())
        .map_err(|e| TileFileError::Body(e.to_string()))?;
    let payload = zstd::bulk::compress(&raw, 3).map_err(|e| TileFileError::Body(e.to_string()))?;
    let mut out = Vec::with_capacity(HEADER + payload.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&robot.to_le_bytes());
    out.extend_from_slice(&tick.to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// Returns (robot id, tick, tiles).
pub fn decode(bytes: &[u8]) -> Result<(u32, u64, Vec<Tile>), TileFileError> {
    if bytes.len() < HEADER || &bytes[..8] != MAGIC {
        return Err(TileFileError::BadMagic);
    }
    let u32_at =
        |i: usize| u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    let version = u32_at(8);
    if version != VERSION {
        return Err(TileFileError::Version(version));
    }
    let robot = u32_at(12);
    let mut t = [0u8; 8];
    t.copy_from_slice(&bytes[16..24]);
    let tick = u64::from_le_bytes(t);
    let payload = &bytes[HEADER..];
    if crc32fast::hash(payload) != u32_at(24) {
        return Err(TileFileError::Checksum);
    }
    let raw = zstd::bulk::decompress(payload, MAX_BYTES)
        .map_err(|e| TileFileError::Body(e.to_string()))?;
    let (tiles, _): (Vec<Tile>, usize) = bincode::serde::decode_from_slice(&raw, config())
        .map_err(|e| TileFileError::Body(e.to_string()))?;
    for tile in &tiles {
        tile.validate().map_err(TileFileError::Body)?;
    }
    Ok((robot, tick, tiles))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::tiles::TILE_AREA;

    #[test]
    fn round_trip_and_corruption() {
        let tiles = vec![Tile {
            tx: 1,
            ty: -2,
            version: 0,
            encoding: 1,
            data: vec![3; TILE_AREA],
        }];
        let bytes = encode(4, 99, &tiles).unwrap();
        assert_eq!(decode(&bytes).unwrap(), (4, 99, tiles));
        let mut bad = bytes.clone();
        let last = bad.len() - 1;
        bad[last] ^= 1;
        assert_eq!(decode(&bad), Err(TileFileError::Checksum));
        for n in 0..bytes.len() {
            assert!(decode(&bytes[..n]).is_err());
        }
    }
}
