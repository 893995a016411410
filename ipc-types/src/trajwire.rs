//! The wire form of a share envelope's trajectory (issue 15.2): lossless, but arranged so
//! zstd can compress it. Points of one envelope are consecutive own-pose estimates, so
//! their ticks differ by one and their coordinates by millimetres; written point by point
//! as bincode does (a tick, then three `f32`), every float's four bytes look random to the
//! compressor. Packed instead:
//!
//! `n` (LEB128) · the ticks as zigzag LEB128 differences to the previous tick (the first to
//! 0) · then for x, y and yaw in turn the `n` float bit patterns, each XORed with the
//! previous point's (the first with 0) and split into byte planes (all lowest bytes, …,
//! all highest bytes) — the high planes of nearby values are zeros.
//!
//! Every bit pattern comes back as it was sent (NaN payloads included: validation, not the
//! codec, refuses non-finite points). A blob that ends early, declares more points than
//! its bytes can hold or carries bytes after its last plane is an error, never a panic.

use serde::{de, Deserialize, Deserializer, Serialize, Serializer};

use crate::envelope::TrajPoint;

/// Serde adapter for `Vec<TrajPoint>` (`#[serde(with = "crate::trajwire")]`).
pub fn serialize<S: Serializer>(points: &[TrajPoint], s: S) -> Result<S::Ok, S::Error> {
    pack(points).serialize(s)
}

/// Serde adapter for `Vec<TrajPoint>`.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<TrajPoint>, D::Error> {
    let blob: Vec<u8> = Deserialize::deserialize(d)?;
    unpack(&blob).map_err(de::Error::custom)
}

/// The packed bytes of `points`.
pub fn pack(points: &[TrajPoint]) -> Vec<u8> {
    let n = points.len();
    let mut out = Vec::with_capacity(2 + 2 * n + 12 * n);
    put_leb(&mut out, n as u64);
    let mut prev = 0u64;
    for p in points {
        let d = p.tick.wrapping_sub(prev) as i64;
        put_leb(&mut out, ((d << 1) ^ (d >> 63)) as u64);
        prev = p.tick;
    }
    let fields: [fn(&TrajPoint) -> f32; 3] = [|p| p.x_m, |p| p.y_m, |p| p.yaw_rad];
    for field in fields {
        let mut last = 0u32;
        let xored: Vec<u32> = points
            .iter()
            .map(|p| {
                let b = field(p).to_bits();
                let x = b ^ last;
                last = b;
                x
            })
            .collect();
        for byte in 0..4 {
            out.extend(xored.iter().map(|v| (v >> (8 * byte)) as u8));
        }
    }
    out
}

/// The points of a packed blob.
pub fn unpack(blob: &[u8]) -> Result<Vec<TrajPoint>, String> {
    let mut at = 0usize;
    let n = get_leb(blob, &mut at)?;
    // Each point takes at least one tick byte and twelve float bytes.
    let n = usize::try_from(n)
        .ok()
        .filter(|&n| n <= blob.len() / 13)
        .ok_or_else(|| format!("trajectory declares {n} points in {} bytes", blob.len()))?;
    let mut ticks = Vec::with_capacity(n);
    let mut prev = 0u64;
    for _ in 0..n {
        let z = get_leb(blob, &mut at)?;
        let d = ((z >> 1) as i64) ^ -((z & 1) as i64);
        prev = prev.wrapping_add(d as u64);
        ticks.push(prev);
    }
    let planes = blob
        .get(at..)
        .filter(|rest| rest.len() == 12 * n)
        .ok_or_else(|| {
            format!(
                "trajectory of {n} points needs {} float bytes, has {}",
                12 * n,
                blob.len() - at.min(blob.len())
            )
        })?;
    let field = |f: usize| -> Vec<f32> {
        let base = 4 * n * f;
        let mut last = 0u32;
        (0..n)
            .map(|i| {
                let x = (0..4).fold(0u32, |v, byte| {
                    v | (planes[base + byte * n + i] as u32) << (8 * byte)
                });
                last ^= x;
                f32::from_bits(last)
            })
            .collect()
    };
    let (xs, ys, yaws) = (field(0), field(1), field(2));
    Ok((0..n)
        .map(|i| TrajPoint {
            tick: ticks[i],
            x_m: xs[i],
            y_m: ys[i],
            yaw_rad: yaws[i],
        })
        .collect())
}

fn put_leb(out: &mut Vec<u8>, mut v: u64) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

fn get_leb(blob: &[u8], at: &mut usize) -> Result<u64, String> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let b = *blob
            .get(*at)
            .ok_or_else(|| "trajectory ends inside a number".to_string())?;
        *at += 1;
        v |= ((b & 0x7f) as u64) << shift;
        if b & 0x80 == 0 {
            return Ok(v);
        }
    }
    Err("trajectory number longer than 64 bits".into())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn bits(p: &[TrajPoint]) -> Vec<(u64, u32, u32, u32)> {
        p.iter()
            .map(|p| {
                (
                    p.tick,
                    p.x_m.to_bits(),
                    p.y_m.to_bits(),
                    p.yaw_rad.to_bits(),
                )
            })
            .collect()
    }

    proptest! {
        /// Any points — any ticks, any bit patterns — come back bit for bit.
        #[test]
        fn every_bit_pattern_survives(
            raw in proptest::collection::vec((any::<u64>(), any::<u32>(), any::<u32>(), any::<u32>()), 0..40)
        ) {
            let pts: Vec<TrajPoint> = raw
                .iter()
                .map(|&(tick, x, y, w)| TrajPoint {
                    tick,
                    x_m: f32::from_bits(x),
                    y_m: f32::from_bits(y),
                    yaw_rad: f32::from_bits(w),
                })
                .collect();
            prop_assert_eq!(bits(&unpack(&pack(&pts)).unwrap()), bits(&pts));
        }

        /// Cut or extended blobs are errors, not panics.
        #[test]
        fn a_damaged_blob_is_an_error(n in 1usize..12, cut in 1usize..40, extra in 1u8..=255) {
            let pts: Vec<TrajPoint> = (0..n)
                .map(|k| TrajPoint { tick: 100 + k as u64, x_m: k as f32, y_m: 2.0, yaw_rad: 0.1 })
                .collect();
            let blob = pack(&pts);
            let cut = cut.min(blob.len());
            prop_assert!(unpack(&blob[..blob.len() - cut]).is_err());
            let mut longer = blob.clone();
            longer.push(extra);
            prop_assert!(unpack(&longer).is_err());
        }
    }

    #[test]
    fn a_huge_point_count_is_refused_before_any_allocation() {
        let mut blob = Vec::new();
        put_leb(&mut blob, u64::MAX);
        assert!(unpack(&blob).unwrap_err().contains("declares"));
        assert!(unpack(&[0xff; 11]).is_err());
        assert_eq!(unpack(&[0]).unwrap(), vec![]);
    }

    /// Consecutive poses pack to far fewer compressed bytes than bincode's point-by-point
    /// form (the reason for the format).
    #[test]
    fn consecutive_poses_compress_better_packed() {
        let pts: Vec<TrajPoint> = (0..10)
            .map(|k| TrajPoint {
                tick: 840 + k,
                x_m: 3.217 + 0.031 * k as f32,
                y_m: -7.45 + 0.002 * (k * k) as f32,
                yaw_rad: 1.3 - 0.013 * k as f32,
            })
            .collect();
        let plain = bincode::serde::encode_to_vec(
            pts.iter()
                .map(|p| (p.tick, p.x_m, p.y_m, p.yaw_rad))
                .collect::<Vec<_>>(),
            bincode::config::standard(),
        )
        .unwrap();
        let z = |b: &[u8]| zstd::bulk::compress(b, 9).unwrap().len();
        let (packed, plain) = (z(&pack(&pts)), z(&plain));
        assert!(packed * 10 < plain * 8, "packed {packed} vs plain {plain}");
    }
}
