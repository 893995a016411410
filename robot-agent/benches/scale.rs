//! Scale benchmarks (issue 15): the per-neighbour work of a team map as the team grows.
//! `replace_one_neighbour/<n>`: one neighbour's frame moves (a map match refined it) in a
//! GP team map holding `n` placed neighbours of 36 tiles each (6 m × 6 m, overlapping),
//! then the refresh. Since re-placement recomputes only that neighbour's cover, the time
//! should grow with the overlap of the neighbours (sources per tile), not with re-fusing the
//! whole team's area. Needs `[[bench]] name = "scale", harness = false`.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use ipc_types::frames::Pose2;
use ipc_types::tiles::{gp_quantize_mean, gp_quantize_var_ratio, Tile, TileEncoding, GP_TILE_AREA};
use robot_agent::mapping::{GpConfig, GpMap, TeamMap};

fn gp_tile(tx: i32, ty: i32, mu: f32, v: f32) -> Tile {
    let mut data = vec![gp_quantize_mean(mu); GP_TILE_AREA];
    data.extend(vec![gp_quantize_var_ratio(v); GP_TILE_AREA]);
    Tile {
        tx,
        ty,
        version: 1,
        encoding: TileEncoding::GpMeanVarU8 as u8,
        data,
    }
}

/// A GP team map (40 m extent) with `n` neighbours, each 6 × 6 tiles, placed in a ring.
fn team(n: usize) -> TeamMap {
    let mut t = TeamMap::new(GpMap::new(40.0, GpConfig::default()));
    for j in 0..n {
        let a = j as f64 / n as f64 * std::f64::consts::TAU;
        let pose = Pose2::new(6.0 * a.cos(), 6.0 * a.sin(), a);
        t.set_neighbour_estimate(j as u32 + 1, pose, 0.9);
        for ty in 0..6 {
            for tx in 0..6 {
                let mu = if (tx + ty + j as i32) % 3 == 0 {
                    0.6
                } else {
                    -0.6
                };
                t.insert_neighbour_tile(j as u32 + 1, &gp_tile(tx, ty, mu, 0.2));
            }
        }
    }
    t.refresh();
    t
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("replace_one_neighbour");
    g.sample_size(10);
    for n in [2usize, 5, 11, 23] {
        let mut t = team(n);
        let mut k = 0u64;
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                k += 1;
                let dx = if k.is_multiple_of(2) { 0.02 } else { -0.02 };
                t.set_neighbour_estimate(1, Pose2::new(6.0 + dx, 0.0, 0.0), 0.9);
                t.refresh();
                black_box(t.explored_cells())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
