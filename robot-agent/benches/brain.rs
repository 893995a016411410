//! Brain micro-benchmarks: one 1500-beam scan integration, one replan on a bookstore-sized
//! (384 × 384 cells) map, one Dijkstra distance field on such a costmap, and one SEAL
//! Algorithm 2 prediction (hull, Hough lines, corners, regions) on the same map; the
//! costmap, distance field and prediction again on a 44.8 m office (`large_office_896`). Needs
//! `[[bench]] name = "brain", harness = false`.
// Benchmarks unwrap their fixtures: a broken fixture should stop the bench loudly.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ipc_types::config::{Mapping, Strategy};
use ipc_types::frames::Pose2;
use ipc_types::msg::ScanHeader;
use ipc_types::scan::Scan;
use ipc_types::tiles::TileStore;
use ipc_types::tiles::{Tile, TileEncoding, TILE_AREA, TILE_CELLS};
use robot_agent::brain::{Brain, BrainConfig};
use robot_agent::exploration::hull::{predict, HullConfig};
use robot_agent::mapping::{CellRect, LogOddsMap};
use robot_agent::planning::{dijkstra, Costmap, CostmapConfig};

/// The default lidar's header (1500 beams over 180°, 5 m).
fn header() -> ScanHeader {
    ipc_types::config::LidarConfig::default().scan_header()
}

/// Ranges of a robot at the centre of a 6 m × 4 m room facing +x (every 7th beam no return).
fn ranges() -> Vec<f32> {
    let h = header();
    (0..1500)
        .map(|i| {
            if i % 7 == 0 {
                return f32::INFINITY;
            }
            let a = (h.angle_min_rad + h.angle_increment_rad * i as f32) as f64;
            let (s, c) = a.sin_cos();
            let tx = if c.abs() > 1e-9 {
                3.0 / c.abs()
            } else {
                f64::INFINITY
            };
            let ty = if s.abs() > 1e-9 {
                2.0 / s.abs()
            } else {
                f64::INFINITY
            };
            tx.min(ty) as f32
        })
        .collect()
}

/// A 384 × 384 cell map (tiles 0..12 on both axes): free aisles, shelf rows every 3 m, and
/// unknown where `unknown(gx, gy)` says so (frontiers exist along its edge).
fn bookstore_tiles(unknown: impl Fn(usize, usize) -> bool) -> Vec<Tile> {
    log_odds_tiles(12, |gx, gy| {
        if unknown(gx, gy) {
            0
        } else if gx < 2 || gy < 2 || gx > 381 || (gx % 60 < 5 && gy > 20 && gy < 200) {
            80
        } else {
            -80
        }
    })
}

/// `n` × `n` log-odds tiles from 0, each cell `value(gx, gy)`.
fn log_odds_tiles(n: i32, value: impl Fn(usize, usize) -> i8) -> Vec<Tile> {
    let mut out = Vec::new();
    for ty in 0..n {
        for tx in 0..n {
            let mut data = vec![0u8; TILE_AREA];
            for cy in 0..TILE_CELLS {
                for cx in 0..TILE_CELLS {
                    let gx = tx as usize * TILE_CELLS + cx;
                    let gy = ty as usize * TILE_CELLS + cy;
                    data[cy * TILE_CELLS + cx] = value(gx, gy) as u8;
                }
            }
            out.push(Tile {
                tx,
                ty,
                version: 1,
                encoding: TileEncoding::LogOddsI8 as u8,
                data,
            });
        }
    }
    out
}

fn bench(c: &mut Criterion) {
    let h = header();
    let r = ranges();
    let scan = Scan::new(&h, &r).expect("valid bench scan");
    let mut map = LogOddsMap::default();
    let mut k = 0u64;
    c.bench_function("integrate_scan_1500", |b| {
        b.iter(|| {
            k += 1;
            let yaw = (k % 64) as f64 * 0.1;
            map.integrate_scan(black_box(Pose2::new(0.0, 0.0, yaw)), &scan);
        })
    });

    // The nearest-frontier log-odds brain: the replan's shared part (costmap, Dijkstra,
    // frontiers) on a bookstore-sized log-odds map.
    let nf = BrainConfig {
        strategy: Strategy::NearestFrontier,
        mapping: Mapping::LogOdds,
        ..BrainConfig::default()
    };
    let mut brain = Brain::new(nf);
    for t in bookstore_tiles(|_, gy| gy > 256) {
        brain.map_mut().own_mut().restore_tile(&t);
    }
    let pose = Pose2::new(1.0, 1.0, 0.0);
    let period = BrainConfig::default().replan_period_ticks as u64;
    let mut tick = 0u64;
    c.bench_function("replan_384x384", |b| {
        b.iter(|| {
            // Advancing by the replan period makes every call a full replan.
            tick += period;
            black_box(brain.decide(tick, pose, Some(&scan), &[]))
        })
    });

    // One distance field on a bookstore-sized costmap (the own plan and every teammate's
    // bid in a SEAL replan run one each).
    let rect = CellRect {
        min_gx: 0,
        min_gy: 0,
        max_gx: 383,
        max_gy: 383,
    };
    let shelves = |gx: i64, gy: i64| -> i8 {
        if gx < 2 || gy < 2 || gx > 381 || gy > 381 || (gx % 60 < 5 && gy > 20 && gy < 300) {
            80
        } else if gy > 340 {
            0
        } else {
            -80
        }
    };
    let cm = Costmap::build(rect, &CostmapConfig::default(), shelves, &[]);
    c.bench_function("dijkstra_384x384", |b| {
        b.iter(|| black_box(dijkstra(&cm, (30, 30), 8)))
    });

    // The top-right quarter unknown: the observed area is an L, so the hull of the
    // observations encloses unknown cells for Algorithm 2 to predict.
    let mut store = TileStore::default();
    for t in bookstore_tiles(|gx, gy| gy > 192 && gx > 192) {
        store.insert(&t);
    }
    let cfg = HullConfig::default();
    // The scene must give the algorithm real work: walls to find and regions to predict.
    let p = predict(&store, rect, (1.0, 1.0), &cfg);
    assert!(!p.lines.is_empty() && !p.regions.is_empty());
    eprintln!(
        "hull_predict_384x384: {} lines, {} corners, {} regions",
        p.lines.len(),
        p.corners.len(),
        p.regions.len()
    );
    c.bench_function("hull_predict_384x384", |b| {
        b.iter(|| black_box(predict(&store, rect, (1.0, 1.0), &cfg)))
    });
}

/// An office-like 896 × 896 cell map (44.8 m, tiles 0..28): 4 m rooms with 0.1 m walls and
/// a 1 m doorway in the middle of every wall, the cells where `unknown` says so unknown.
fn office_tiles(unknown: impl Fn(usize, usize) -> bool) -> Vec<Tile> {
    let wall = |g: usize| g % 80 < 2;
    let door = |g: usize| (30..50).contains(&(g % 80));
    let occupied = |gx: usize, gy: usize| {
        gx < 2
            || gy < 2
            || gx > 893
            || gy > 893
            || (wall(gx) && !door(gy))
            || (wall(gy) && !door(gx))
    };
    log_odds_tiles(28, |gx, gy| {
        if unknown(gx, gy) {
            0
        } else if occupied(gx, gy) {
            80
        } else {
            -80
        }
    })
}

/// The planner's and Algorithm 2's grids on a large building (issue 15: a 40 m office made
/// them the largest stages of an agent): costmap, distance field and hull prediction on
/// the 896 × 896 office, its top-right quarter unknown.
fn bench_large(c: &mut Criterion) {
    let rect = CellRect {
        min_gx: 0,
        min_gy: 0,
        max_gx: 895,
        max_gy: 895,
    };
    let unknown = |gx: usize, gy: usize| gx > 448 && gy > 448;
    let mut store = TileStore::default();
    for t in office_tiles(unknown) {
        store.insert(&t);
    }
    let q = |gx: i64, gy: i64| -> i8 { store.cell(gx, gy) };
    let mut g = c.benchmark_group("large_office_896");
    g.sample_size(20);
    g.bench_function("costmap_build", |b| {
        b.iter(|| black_box(Costmap::build(rect, &CostmapConfig::default(), q, &[])))
    });
    let cm = Costmap::build(rect, &CostmapConfig::default(), q, &[]);
    g.bench_function("dijkstra", |b| {
        b.iter(|| black_box(dijkstra(&cm, (40, 40), 8)))
    });
    let cfg = HullConfig::default();
    let p = predict(&store, rect, (2.0, 2.0), &cfg);
    assert!(!p.lines.is_empty() && !p.regions.is_empty());
    eprintln!(
        "large_office_896/hull_predict: {} lines, {} corners, {} regions",
        p.lines.len(),
        p.corners.len(),
        p.regions.len()
    );
    g.bench_function("hull_predict", |b| {
        b.iter(|| black_box(predict(&store, rect, (2.0, 2.0), &cfg)))
    });
    g.finish();
}

criterion_group!(benches, bench, bench_large);
criterion_main!(benches);
