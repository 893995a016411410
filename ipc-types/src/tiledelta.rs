//! Delta tiles (issue 15.2): a changed tile sent as its byte-wise difference to the content
//! the sender last sent for the same tile, which every receiver holding that version holds
//! byte for byte. Most cells of a changed tile are unchanged, so the difference is mostly
//! zeros and compresses far better than the tile itself (bookstore, 3 robots, seed 1: the
//! envelopes' tile bytes fall by about a third).
//!
//! Wire form: a [`Tile`] whose `encoding` byte is the full encoding with [`DELTA_FLAG`] set
//! and whose `data` is
//! `base_seq (u64 LE) | crc32 of the full data (u32 LE) | full[i] − base[i] (wrapping, u8)`,
//! [`DELTA_PREFIX_LEN`] + the full encoding's length in all. `base_seq` is the sender's
//! sequence number of the tile version the difference is taken against (the receiver's
//! stored version of the tile, within the sender's epoch); the checksum is of the
//! reconstructed tile, so a receiver that applies the difference to anything but the exact
//! base learns it and drops the tile instead of storing a wrong one
//! ([`crate::tiles::TileStore::insert_checked`] says [`Inserted::BaseMissing`]; the agent then
//! asks for a resync from before the tile's version, whose answer carries it in full).

use crate::tiles::{Tile, TileEncoding};

/// Set in the `encoding` byte of a delta tile.
pub const DELTA_FLAG: u8 = 0x80;
/// Bytes before the differences: base sequence number and checksum.
pub const DELTA_PREFIX_LEN: usize = 12;

/// The outcome of [`crate::tiles::TileStore::insert_checked`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inserted {
    /// Stored (a full tile, or a delta applied to its base).
    Stored,
    /// Not newer than the stored version: ignored.
    Stale,
    /// Malformed (unknown encoding or wrong length): ignored.
    Invalid,
    /// A delta whose base version is not the stored one, or whose reconstruction fails its
    /// checksum: ignored; the receiver needs the tile in full.
    BaseMissing,
}

/// Whether `t` is a delta tile.
pub fn is_delta(t: &Tile) -> bool {
    t.encoding & DELTA_FLAG != 0
}

/// The full encoding a delta tile reconstructs to, and its base sequence number (`None`
/// for a full tile or a malformed delta).
pub fn parts(t: &Tile) -> Option<(TileEncoding, u64)> {
    if !is_delta(t) {
        return None;
    }
    let enc = TileEncoding::from_u8(t.encoding & !DELTA_FLAG)?;
    if t.data.len() != DELTA_PREFIX_LEN + enc.data_len() {
        return None;
    }
    let mut b = [0u8; 8];
    b.copy_from_slice(&t.data[..8]);
    Some((enc, u64::from_le_bytes(b)))
}

/// Checks a delta tile's shape (encoding and length); the counterpart of
/// [`Tile::validate`] for deltas.
pub fn validate(t: &Tile) -> Result<TileEncoding, String> {
    parts(t).map(|(enc, _)| enc).ok_or_else(|| {
        format!(
            "delta tile ({}, {}) of encoding {} carries {} bytes: unknown encoding or wrong length",
            t.tx,
            t.ty,
            t.encoding,
            t.data.len()
        )
    })
}

/// The delta that turns `base` (the content last sent, at the sender's sequence number
/// `base_seq`) into `target`; `None` when the two are not full tiles of one encoding and
/// one position.
pub fn encode(base: &Tile, target: &Tile, base_seq: u64) -> Option<Tile> {
    let enc = target.validate().ok()?;
    if base.validate().ok()? != enc || (base.tx, base.ty) != (target.tx, target.ty) {
        return None;
    }
    let mut data = Vec::with_capacity(DELTA_PREFIX_LEN + target.data.len());
    data.extend_from_slice(&base_seq.to_le_bytes());
    data.extend_from_slice(&crc32fast::hash(&target.data).to_le_bytes());
    data.extend(
        target
            .data
            .iter()
            .zip(&base.data)
            .map(|(t, b)| t.wrapping_sub(*b)),
    );
    Some(Tile {
        tx: target.tx,
        ty: target.ty,
        version: target.version,
        encoding: enc as u8 | DELTA_FLAG,
        data,
    })
}

/// The full tile of `delta` applied to the base content `base_data`; `None` when the
/// lengths do not fit or the checksum of the result is not the sender's.
pub fn apply(delta: &Tile, base_data: &[u8]) -> Option<Tile> {
    let (enc, _) = parts(delta)?;
    let diff = &delta.data[DELTA_PREFIX_LEN..];
    if base_data.len() != diff.len() {
        return None;
    }
    let data: Vec<u8> = base_data
        .iter()
        .zip(diff)
        .map(|(b, d)| b.wrapping_add(*d))
        .collect();
    let mut crc = [0u8; 4];
    crc.copy_from_slice(&delta.data[8..DELTA_PREFIX_LEN]);
    if crc32fast::hash(&data) != u32::from_le_bytes(crc) {
        return None;
    }
    Some(Tile {
        tx: delta.tx,
        ty: delta.ty,
        version: delta.version,
        encoding: enc as u8,
        data,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::tiles::{composite_version, TileStore, GP_TILE_AREA, HIT_BITS_LEN, TILE_AREA};
    use proptest::prelude::*;

    fn gp_tile(version: u64, data: Vec<u8>) -> Tile {
        Tile {
            tx: 2,
            ty: -3,
            version,
            encoding: TileEncoding::GpMeanVarHitsU8 as u8,
            data,
        }
    }

    const GP_LEN: usize = 2 * GP_TILE_AREA + HIT_BITS_LEN;

    proptest! {
        /// Applying the delta of any two tiles of one encoding to the base gives the target.
        #[test]
        fn a_delta_applied_to_its_base_is_the_target(
            base in proptest::collection::vec(any::<u8>(), GP_LEN),
            target in proptest::collection::vec(any::<u8>(), GP_LEN),
            seq in 1u64..1 << 40,
        ) {
            let b = gp_tile(seq, base.clone());
            let t = gp_tile(seq + 1, target);
            let d = encode(&b, &t, seq).unwrap();
            prop_assert!(is_delta(&d));
            prop_assert_eq!(parts(&d), Some((TileEncoding::GpMeanVarHitsU8, seq)));
            prop_assert_eq!(apply(&d, &base), Some(t));
        }

        /// A delta applied to a base that differs anywhere is refused (the checksum).
        #[test]
        fn a_delta_on_another_base_is_refused(
            base in proptest::collection::vec(any::<u8>(), GP_LEN),
            at in 0usize..GP_LEN,
            by in 1u8..=255,
        ) {
            let b = gp_tile(1, base.clone());
            let mut target = base.clone();
            target[GP_LEN - 1 - at] ^= 0x5a;
            let d = encode(&b, &gp_tile(2, target), 1).unwrap();
            let mut other = base;
            other[at] = other[at].wrapping_add(by);
            prop_assert_eq!(apply(&d, &other), None);
        }
    }

    #[test]
    fn only_full_tiles_of_one_encoding_and_place_make_a_delta() {
        let b = gp_tile(1, vec![0; GP_LEN]);
        let mut moved = gp_tile(2, vec![1; GP_LEN]);
        moved.tx += 1;
        assert!(encode(&b, &moved, 1).is_none());
        let logodds = Tile {
            tx: 2,
            ty: -3,
            version: 2,
            encoding: TileEncoding::LogOddsI8 as u8,
            data: vec![3; TILE_AREA],
        };
        assert!(encode(&b, &logodds, 1).is_none());
        let d = encode(&b, &gp_tile(2, vec![1; GP_LEN]), 1).unwrap();
        assert!(encode(&d, &gp_tile(3, vec![1; GP_LEN]), 2).is_none());
    }

    #[test]
    fn a_malformed_delta_is_invalid_not_a_panic() {
        let b = gp_tile(1, vec![0; GP_LEN]);
        let mut d = encode(&b, &gp_tile(2, vec![9; GP_LEN]), 1).unwrap();
        assert_eq!(validate(&d), Ok(TileEncoding::GpMeanVarHitsU8));
        d.data.pop();
        assert!(validate(&d).is_err());
        assert_eq!(apply(&d, &b.data), None);
        d.encoding = DELTA_FLAG | 77;
        assert!(validate(&d).is_err());
        assert_eq!(parts(&d), None);
    }

    /// The store applies a delta to the version it names, refuses it on any other, and
    /// stores exactly what the full tile would have stored.
    #[test]
    fn the_store_applies_a_delta_only_to_its_base() {
        let epoch = 3;
        let v = |seq| composite_version(epoch, seq);
        let base = gp_tile(v(5), (0..GP_LEN).map(|i| (i * 7) as u8).collect());
        let target = gp_tile(v(9), (0..GP_LEN).map(|i| (i * 7 + i / 100) as u8).collect());
        let delta = encode(&base, &target, 5).unwrap();

        let mut full = TileStore::default();
        assert_eq!(full.insert_checked(&base), Inserted::Stored);
        assert_eq!(full.insert_checked(&target), Inserted::Stored);

        let mut store = TileStore::default();
        assert_eq!(store.insert_checked(&delta), Inserted::BaseMissing);
        let older = gp_tile(v(4), base.data.clone());
        assert_eq!(store.insert_checked(&older), Inserted::Stored);
        assert_eq!(store.insert_checked(&delta), Inserted::BaseMissing);
        assert_eq!(store.insert_checked(&base), Inserted::Stored);
        assert_eq!(store.insert_checked(&delta), Inserted::Stored);
        assert_eq!(store.tiles, full.tiles);
        assert_eq!(store.gp, full.gp);
        assert_eq!(store.insert_checked(&delta), Inserted::Stale);

        // The base version of another epoch of the sender is another tile.
        let mut other_epoch = TileStore::default();
        let mut b4 = base.clone();
        b4.version = composite_version(epoch - 1, 5);
        assert_eq!(other_epoch.insert_checked(&b4), Inserted::Stored);
        assert_eq!(other_epoch.insert_checked(&delta), Inserted::BaseMissing);
    }
}
