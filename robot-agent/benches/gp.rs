//! GP map benchmarks: one 1500-beam scan integrated into the GP map (raycast in a small
//! synthetic room with furniture, the robot turning on the spot and moving), the Eq. 7 fusion
//! of one tile from 3 sources, and the encoded size of a typical GP tile (printed, raw and
//! zstd-compressed). Needs `[[bench]] name = "gp", harness = false`.
// Benchmarks unwrap their fixtures: a broken fixture should stop the bench loudly.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ipc_types::frames::Pose2;
use ipc_types::msg::ScanHeader;
use ipc_types::scan::Scan;
use ipc_types::tiles::CELL_M;
use robot_agent::mapping::team::{fuse_tile_em, FusionConfig};
use robot_agent::mapping::{GpConfig, GpMap};

/// The default lidar's header (1500 beams over 180°, 5 m).
fn header() -> ScanHeader {
    ipc_types::config::LidarConfig::default().scan_header()
}

/// A 7 m × 5 m room (0.05 m cells) with a shelf and a table; `true` = wall.
struct Room {
    w: i64,
    h: i64,
}

impl Room {
    fn occupied(&self, x: i64, y: i64) -> bool {
        let outer = x < 2 || y < 2 || x >= self.w - 2 || y >= self.h - 2;
        let shelf = (60..64).contains(&x) && (10..60).contains(&y);
        let table = (90..110).contains(&x) && (60..75).contains(&y);
        outer || shelf || table
    }

    /// Exact grid traversal from (x, y) (m, room frame) along `a`.
    fn raycast(&self, x: f64, y: f64, a: f64, max: f64) -> f64 {
        let (s, c) = a.sin_cos();
        let (x0, y0) = (x / CELL_M, y / CELL_M);
        let (mut ix, mut iy) = (x0.floor() as i64, y0.floor() as i64);
        let sx = if c > 0.0 { 1 } else { -1 };
        let sy = if s > 0.0 { 1 } else { -1 };
        let tdx = if c != 0.0 {
            1.0 / c.abs()
        } else {
            f64::INFINITY
        };
        let tdy = if s != 0.0 {
            1.0 / s.abs()
        } else {
            f64::INFINITY
        };
        let mut tmx = if c > 0.0 {
            (ix as f64 + 1.0 - x0) * tdx
        } else {
            (x0 - ix as f64) * tdx
        };
        let mut tmy = if s > 0.0 {
            (iy as f64 + 1.0 - y0) * tdy
        } else {
            (y0 - iy as f64) * tdy
        };
        loop {
            let t = if tmx < tmy {
                ix += sx;
                let t = tmx;
                tmx += tdx;
                t
            } else {
                iy += sy;
                let t = tmy;
                tmy += tdy;
                t
            };
            if t * CELL_M > max {
                return f64::INFINITY;
            }
            if self.occupied(ix, iy) {
                return t * CELL_M;
            }
        }
    }
}

/// 64 scans along a loop through the room (pose in the room frame = odom frame).
fn scans() -> Vec<(Pose2, Vec<f32>)> {
    let room = Room { w: 140, h: 100 };
    let h = header();
    (0..64)
        .map(|k| {
            let t = k as f64 / 64.0 * std::f64::consts::TAU;
            let p = Pose2::new(3.5 + 2.0 * t.cos(), 2.5 + 1.2 * t.sin(), t + 1.2);
            let r = (0..h.beams)
                .map(|i| {
                    let a = p.yaw_rad + (h.angle_min_rad + h.angle_increment_rad * i as f32) as f64;
                    room.raycast(p.x_m, p.y_m, a, 5.0) as f32
                })
                .collect();
            (p, r)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let h = header();
    let data = scans();
    let mut map = GpMap::new(64.0, GpConfig::default());
    // Warm the map up with one lap so the bench measures the steady state.
    for (p, r) in &data {
        map.integrate_scan(*p, &Scan::new(&h, r).expect("valid bench scan"));
    }
    let mut k = 0usize;
    c.bench_function("gp_update_1500_beams", |b| {
        b.iter(|| {
            k += 1;
            let (p, r) = &data[k % data.len()];
            map.integrate_scan(black_box(*p), &Scan::new(&h, r).expect("valid bench scan"));
        })
    });

    // Encoded bytes of the tiles of the room map.
    let tiles = map.all_tiles(1);
    let raw: usize = tiles.iter().map(|t| t.data.len()).sum();
    let z: usize = tiles
        .iter()
        .map(|t| zstd::bulk::compress(&t.data, 3).map_or(t.data.len(), |v| v.len()))
        .sum();
    let mut sizes: Vec<usize> = tiles
        .iter()
        .map(|t| zstd::bulk::compress(&t.data, 3).map_or(t.data.len(), |v| v.len()))
        .collect();
    sizes.sort_unstable();
    eprintln!(
        "GP tile bytes: {} tiles, raw {} B/tile, zstd-3 mean {:.0} B/tile (median {} B, max {} B); \
         whole room map raw {raw} B, zstd per tile {z} B",
        tiles.len(),
        tiles.first().map_or(0, |t| t.data.len()),
        z as f64 / tiles.len().max(1) as f64,
        sizes.get(sizes.len() / 2).copied().unwrap_or(0),
        sizes.last().copied().unwrap_or(0),
    );

    // Fusion of one tile (16 × 16 GP cells) from 3 sources: own, a neighbour that agrees,
    // one that disagrees on a band.
    let t = tiles
        .iter()
        .max_by_key(|t| t.data[256..].iter().filter(|&&v| v < 128).count())
        .expect("a tile");
    let mut vals = Vec::with_capacity(256 * 3);
    for i in 0..256 {
        let m = ipc_types::tiles::gp_dequantize_mean(t.data[i]);
        let v = ipc_types::tiles::gp_dequantize_var_ratio(t.data[256 + i]);
        vals.push((m, v));
        vals.push((m * 0.9, (v * 1.2).min(1.0)));
        vals.push(if i % 16 < 4 { (-m, v) } else { (0.0, 1.0) });
    }
    let cfg = FusionConfig::default();
    let conf = [1.0f32, 1.0, 0.8];
    let (mut out, mut w) = (Vec::new(), Vec::new());
    c.bench_function("gp_fuse_tile_3_sources", |b| {
        b.iter(|| {
            fuse_tile_em(black_box(&vals), 3, &conf, &cfg, &mut out, &mut w);
            black_box(&out);
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
