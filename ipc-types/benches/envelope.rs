//! Share-envelope encode + decode of the full bookstore map (every tile of the world as
//! log-odds tiles), and the encoded size; delta tiles built and applied.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test and bench code may unwrap

use criterion::{criterion_group, criterion_main, Criterion};
use ipc_types::envelope::{self, EnvelopeHeader, ShareBody};
use ipc_types::tiles::{quantize_logodds, Tile, TileEncoding, TILE_CELLS};

/// Bookstore ground truth as quantised log-odds tiles (free −2.5, occupied +6, unknown 0).
fn bookstore_tiles() -> Vec<Tile> {
    let pgm: &[u8] = include_bytes!("../../worlds/bookstore/map.pgm");
    // P5 header: magic, a comment line, "W H", maxval; then W·H bytes.
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 {
        while pgm[i].is_ascii_whitespace() {
            i += 1;
        }
        if pgm[i] == b'#' {
            while pgm[i] != b'\n' {
                i += 1;
            }
            continue;
        }
        let s = i;
        while !pgm[i].is_ascii_whitespace() {
            i += 1;
        }
        fields.push(String::from_utf8_lossy(&pgm[s..i]).into_owned());
    }
    let (w, h): (usize, usize) = (fields[1].parse().unwrap(), fields[2].parse().unwrap());
    let px = &pgm[i + 1..i + 1 + w * h];
    let mut tiles = Vec::new();
    for ty in 0..h.div_ceil(TILE_CELLS) {
        for tx in 0..w.div_ceil(TILE_CELLS) {
            let mut data = vec![0u8; TILE_CELLS * TILE_CELLS];
            for cy in 0..TILE_CELLS {
                for cx in 0..TILE_CELLS {
                    let (x, y) = (tx * TILE_CELLS + cx, ty * TILE_CELLS + cy);
                    if x >= w || y >= h {
                        continue;
                    }
                    let v = px[(h - 1 - y) * w + x];
                    let q = match v {
                        0 => quantize_logodds(6.0, true),
                        254 => quantize_logodds(-2.5, true),
                        _ => 0,
                    };
                    data[cy * TILE_CELLS + cx] = q as u8;
                }
            }
            tiles.push(Tile {
                tx: tx as i32,
                ty: ty as i32,
                version: 1,
                encoding: TileEncoding::LogOddsI8 as u8,
                data,
            });
        }
    }
    tiles
}

fn bench(c: &mut Criterion) {
    let body = ShareBody {
        tiles: bookstore_tiles(),
        ..ShareBody::default()
    };
    let header = EnvelopeHeader {
        sender: 0,
        epoch: 1,
        seq: 1,
        tick: 1,
    };
    let bytes = envelope::encode(&header, &body, 3).unwrap();
    eprintln!(
        "full bookstore map: {} tiles, {} raw cell bytes, {} envelope bytes",
        body.tiles.len(),
        body.tiles.len() * TILE_CELLS * TILE_CELLS,
        bytes.len()
    );
    c.bench_function("envelope_encode_full_bookstore", |b| {
        b.iter(|| envelope::encode(&header, &body, 3).unwrap())
    });
    c.bench_function("envelope_decode_full_bookstore", |b| {
        b.iter(|| envelope::decode(&bytes).unwrap())
    });
    bench_delta(c);
}

/// Delta tiles (issue 15.2): a GP tile with a quarter of its cells changed, as a delta
/// built and applied to its base (the bytes saved are measured on real runs: README).
fn bench_delta(c: &mut Criterion) {
    use ipc_types::tiledelta;
    use ipc_types::tiles::{GP_TILE_AREA, HIT_BITS_LEN};
    let tile = |seed: usize, changed: bool| {
        let mut data = vec![0u8; 2 * GP_TILE_AREA + HIT_BITS_LEN];
        for (k, d) in data.iter_mut().enumerate() {
            let x = (k * 2_654_435_761 + seed * 40_503) >> 7;
            *d = (x % 97) as u8 + if changed && k % 4 == 0 { 3 } else { 0 };
        }
        Tile {
            tx: seed as i32,
            ty: 0,
            version: 2,
            encoding: TileEncoding::GpMeanVarHitsU8 as u8,
            data,
        }
    };
    let (base, target) = (tile(0, false), tile(0, true));
    let delta = tiledelta::encode(&base, &target, 1).unwrap();
    c.bench_function("tile_delta_encode_gp", |b| {
        b.iter(|| tiledelta::encode(&base, &target, 1).unwrap())
    });
    c.bench_function("tile_delta_apply_gp", |b| {
        b.iter(|| tiledelta::apply(&delta, &base.data).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
