//! Measures a share-envelope dictionary ([`ipc_types::sharedict`]) on body samples
//! (`SEAL_SHARE_SAMPLES=DIR` on the agents): the compressed bytes at the agents' level with
//! and without it.
//!
//! ```text
//! cargo run --release -p ipc-types --example check_share_dict -- DICT DIR [DIR…]
//! ```

use std::path::Path;

const LEVEL: i32 = 9;

fn samples(dir: &Path) -> std::io::Result<Vec<Vec<u8>>> {
    let mut paths: Vec<_> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "bin"))
        .collect();
    paths.sort();
    paths.iter().map(std::fs::read).collect()
}

fn compressed_bytes(bodies: &[Vec<u8>], dict: Option<&[u8]>) -> std::io::Result<usize> {
    let mut c = match dict {
        Some(d) => zstd::bulk::Compressor::with_dictionary(LEVEL, d)?,
        None => zstd::bulk::Compressor::new(LEVEL)?,
    };
    let mut total = 0;
    for b in bodies {
        total += c.compress(b)?.len();
    }
    Ok(total)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some((dict, dirs)) = args.split_first().filter(|(_, d)| !d.is_empty()) else {
        return Err("usage: check_share_dict DICT DIR [DIR…]".into());
    };
    let dict = std::fs::read(dict)?;
    let mut all = Vec::new();
    for d in dirs {
        all.extend(samples(Path::new(d))?);
    }
    let raw: usize = all.iter().map(Vec::len).sum();
    let without = compressed_bytes(&all, None)?;
    let with = compressed_bytes(&all, Some(&dict))?;
    println!(
        "{} samples, {raw} bytes raw; level {LEVEL}: {without} bytes without the dictionary, {with} with ({:.1} % fewer)",
        all.len(),
        100.0 * (1.0 - with as f64 / without as f64)
    );
    Ok(())
}
