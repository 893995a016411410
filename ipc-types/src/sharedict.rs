//! The zstd dictionary of share-envelope bodies (protocol 4, issue 15: bytes per agent).
//!
//! An envelope body is a few kB of bincode (tiles, deltas, a packed trajectory, frames)
//! that zstd compresses on its own, so every frame pays for its own entropy tables. A
//! dictionary trained on such bodies primes them: on held-out bodies of generated worlds it
//! saves 6.8 % of the compressed bytes at level 9, and compresses faster (0.12 against
//! 0.18 ms per body). Sender and receiver must hold the same dictionary; the frame carries
//! its id, so a body compressed with another one fails to decode with a clear error, and
//! [`crate::envelope::PROTOCOL_VERSION`] changed with it.
//!
//! **Where it comes from.** `dict/share-v4.zdict` (16 KiB, id 2062709151) was trained on
//! 1832 bodies of three generated worlds the bench does not evaluate on (`house` seed 2000,
//! `office` 2017, `warehouse` 2005; 3 robots, run seed 7, 200 s each), none from the
//! built-in worlds, with zstd's fastCover trainer and its parameter search (PyPI
//! `zstandard` 0.26; the training is deterministic, the same samples give the same file):
//!
//! ```text
//! SEAL_SHARE_SAMPLES=/tmp/samples orchestrator up --map WORLD/map.yaml --robots 3 --seed 7 --max-sim-time 200
//! python3 -c "import zstandard as z,glob; d=z.train_dictionary(16384,[open(f,'rb').read() for f in sorted(glob.glob('/tmp/samples/*.bin'))],level=9); open('share-v4.zdict','wb').write(d.as_bytes())"
//! cargo run --release -p ipc-types --example check_share_dict -- share-v4.zdict DIR…
//! ```
//!
//! (Trained on half of those bodies, it saves 6.8 % on the other half; the `zstd` crate's
//! own trainer, without the parameter search, 4.7 %.)
//!
//! With `SEAL_SHARE_SAMPLES=DIR` every body an agent encodes is also written, uncompressed,
//! to `DIR/<pid>-<sender>-<seq>.bin` (a development aid; a sample that cannot be written is
//! skipped).
//!
//! Contexts are kept per thread, so a body costs no context set-up.

use std::cell::RefCell;
use std::io;
use std::path::PathBuf;
use std::sync::OnceLock;

use zstd::bulk::{Compressor, Decompressor};

/// The dictionary (see the module docs).
pub const SHARE_DICT: &[u8] = include_bytes!("../dict/share-v4.zdict");

thread_local! {
    static COMPRESSOR: RefCell<Option<(i32, Compressor<'static>)>> = const { RefCell::new(None) };
    static DECOMPRESSOR: RefCell<Option<Decompressor<'static>>> = const { RefCell::new(None) };
}

/// Compresses a body with the dictionary at `level`.
pub fn compress(raw: &[u8], level: i32) -> io::Result<Vec<u8>> {
    COMPRESSOR.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.as_ref().map(|(l, _)| *l) != Some(level) {
            *slot = Some((level, Compressor::with_dictionary(level, SHARE_DICT)?));
        }
        match slot.as_mut() {
            Some((_, c)) => c.compress(raw),
            None => Err(io::Error::other("no compressor")),
        }
    })
}

/// Decompresses a body compressed by [`compress`]; at most `max` bytes (a frame that
/// declares more, or produces more, is an error).
pub fn decompress(body: &[u8], max: usize) -> io::Result<Vec<u8>> {
    // A single frame declares its size (the sender's `compress` writes it): allocate that,
    // not the bound, so a small body does not map megabytes. Several concatenated frames
    // (never sent by an agent, but valid zstd) get the bound.
    let single = zstd::zstd_safe::find_frame_compressed_size(body).is_ok_and(|n| n == body.len());
    let capacity = match zstd::zstd_safe::get_frame_content_size(body) {
        Ok(Some(n)) if n > max as u64 => {
            return Err(io::Error::other(format!(
                "the frame declares {n} bytes, over the {max}-byte bound"
            )))
        }
        Ok(Some(n)) if single => n as usize,
        _ => max,
    };
    DECOMPRESSOR.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.is_none() {
            *slot = Some(Decompressor::with_dictionary(SHARE_DICT)?);
        }
        match slot.as_mut() {
            Some(d) => {
                let mut out = Vec::with_capacity(capacity);
                d.decompress_to_buffer(body, &mut out)?;
                Ok(out)
            }
            None => Err(io::Error::other("no decompressor")),
        }
    })
}

/// Writes `raw` as a training sample when `SEAL_SHARE_SAMPLES` names a directory.
pub fn maybe_keep_sample(sender: u32, seq: u64, raw: &[u8]) {
    static DIR: OnceLock<Option<PathBuf>> = OnceLock::new();
    let dir = DIR.get_or_init(|| std::env::var_os("SEAL_SHARE_SAMPLES").map(PathBuf::from));
    if let Some(d) = dir {
        let path = d.join(format!("{}-{sender}-{seq}.bin", std::process::id()));
        if std::fs::write(path, raw).is_err() {
            // A development aid: a sample that cannot be written is skipped.
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bodies_round_trip_and_the_bound_holds() {
        let raw: Vec<u8> = (0..5000u32).map(|i| (i % 7 * 31 + i / 100) as u8).collect();
        let z = compress(&raw, 9).unwrap();
        assert_eq!(decompress(&z, raw.len()).unwrap(), raw);
        // Another level on the same thread gets its own context.
        let z1 = compress(&raw, 1).unwrap();
        assert_eq!(decompress(&z1, raw.len()).unwrap(), raw);
        // A frame that declares more than the bound is refused before any work.
        let err = decompress(&z, raw.len() - 1).unwrap_err();
        assert!(err.to_string().contains("over the"), "{err}");
    }
}
