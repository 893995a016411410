//! The fixed iceoryx2 messages as bytes on the hop, unchanged: a `#[repr(C)]` message of
//! `ipc_types::msg` is its memory, so both ends (the same build of the same types) agree
//! byte for byte and nothing is re-encoded.

use ipc_types::msg::{CmdMsg, OdomMsg, RadioMsg, ScanHeader, StatusMsg};

/// A fixed message that may cross the hop as its bytes: every field is an integer, a float
/// or an array of them, padding is spelled out as `_pad` fields, so any byte pattern of the
/// right length is a value (a malformed one is refused by its receiver's own checks, as on
/// one host).
///
/// # Safety
/// Implement only for `#[repr(C)]` `Copy` types with no implicit padding, no references,
/// no `bool`/`char`/enums and no niche.
pub unsafe trait Plain: Copy + 'static {}

// SAFETY: all five are `#[repr(C)]` structs of u32/u64/f32/f64/u8 fields and arrays of
// such structs, with their padding as explicit `_pad` fields (ipc_types::msg).
unsafe impl Plain for OdomMsg {}
// SAFETY: as above.
unsafe impl Plain for ScanHeader {}
// SAFETY: as above.
unsafe impl Plain for RadioMsg {}
// SAFETY: as above.
unsafe impl Plain for CmdMsg {}
// SAFETY: as above.
unsafe impl Plain for StatusMsg {}

/// The bytes of `v`.
pub fn bytes_of<T: Plain>(v: &T) -> &[u8] {
    // SAFETY: `T: Plain` has no uninitialised bytes; the slice borrows `v`.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

/// The value whose bytes are `b`, if `b` has exactly its size.
pub fn from_bytes<T: Plain>(b: &[u8]) -> Option<T> {
    (b.len() == std::mem::size_of::<T>())
        // SAFETY: length checked; every bit pattern is a `T: Plain`; unaligned read.
        .then(|| unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<T>()) })
}

/// A scan as one payload: header bytes, then the ranges.
pub fn scan_bytes(h: &ScanHeader, ranges: &[f32]) -> Vec<u8> {
    let mut out = Vec::with_capacity(std::mem::size_of::<ScanHeader>() + 4 * ranges.len());
    out.extend_from_slice(bytes_of(h));
    for r in ranges {
        out.extend_from_slice(&r.to_ne_bytes());
    }
    out
}

/// The header and ranges of a scan payload (None: not a scan).
pub fn scan_from(b: &[u8]) -> Option<(ScanHeader, Vec<f32>)> {
    let n = std::mem::size_of::<ScanHeader>();
    if b.len() < n || !(b.len() - n).is_multiple_of(4) {
        return None;
    }
    let h = from_bytes::<ScanHeader>(&b[..n])?;
    let ranges = b[n..]
        .chunks_exact(4)
        .map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Some((h, ranges))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn messages_cross_as_their_bytes() {
        let c = CmdMsg {
            robot_id: 3,
            kind: 1,
            tick: 99,
            v_mps: 0.25,
            omega_rps: -0.5,
            pid: 1234,
            _pad: 0,
        };
        let back: CmdMsg = from_bytes(bytes_of(&c)).unwrap();
        assert_eq!(bytes_of(&back), bytes_of(&c));
        assert!(from_bytes::<CmdMsg>(&bytes_of(&c)[1..]).is_none());
        let h = ScanHeader {
            robot_id: 1,
            beams: 3,
            tick: 5,
            ..ScanHeader::default()
        };
        let (h2, r) = scan_from(&scan_bytes(&h, &[1.0, 2.5, 9.0])).unwrap();
        assert_eq!((h2.tick, h2.beams, r), (5, 3, vec![1.0, 2.5, 9.0]));
        assert!(scan_from(&[0u8; 3]).is_none());
    }
}
