//! Map-metric benchmarks (issue 13, done-when "criterion benches for the wall metric"): the
//! once-per-run ground-truth preparation ([`TruthGrid::new`]: wall cells, their distance
//! transform, doorways) and the per-map comparison ([`compare`]: wall Chamfer error,
//! precision/recall/F1, free IoU, closed doorways, `map_ssim` and `map_ssim_explored`) on the
//! bookstore (384 × 384 cells), for a perfect map, the perfect map moved by one cell and a
//! map whose walls are drawn one cell thicker into the free space. Needs `[[bench]] name =
//! "mapmetrics", harness = false`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use orchestrator::evaluation::mapmetrics::{compare, TruthGrid};
use orchestrator::evaluation::maps::CellClass;
use world_server::world::World;

/// The ground truth as a map: true walls occupied, other solid cells unknown, free free.
fn perfect(world: &World, truth: &TruthGrid) -> Vec<CellClass> {
    (0..world.width * world.height)
        .map(|i| match (truth.wall[i], world.occupied[i]) {
            (true, _) => CellClass::Occupied,
            (false, true) => CellClass::Unknown,
            (false, false) => CellClass::Free,
        })
        .collect()
}

/// `classes` moved by one cell along x (cells moved in are unknown).
fn shifted(world: &World, classes: &[CellClass]) -> Vec<CellClass> {
    let w = world.width;
    (0..classes.len())
        .map(|i| match i % w {
            0 => CellClass::Unknown,
            _ => classes[i - 1],
        })
        .collect()
}

/// Free cells next to an occupied one become occupied: walls one cell thicker.
fn thickened(world: &World, classes: &[CellClass]) -> Vec<CellClass> {
    let (w, h) = (world.width as i64, world.height as i64);
    let occupied = |x: i64, y: i64| {
        x >= 0 && y >= 0 && x < w && y < h && classes[(y * w + x) as usize] == CellClass::Occupied
    };
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let c = classes[i as usize];
            let next_to_wall = [(-1, 0), (1, 0), (0, -1), (0, 1)]
                .iter()
                .any(|&(dx, dy)| occupied(x + dx, y + dy));
            if c == CellClass::Free && next_to_wall {
                CellClass::Occupied
            } else {
                c
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let world = World::builtin("bookstore").expect("the bookstore is built in");
    let seen = vec![true; world.width * world.height];
    c.bench_function(
        "map metrics: truth grid of the bookstore (once per run)",
        |b| b.iter(|| TruthGrid::new(&world, &seen)),
    );
    let truth = TruthGrid::new(&world, &seen);
    let exact = perfect(&world, &truth);
    let maps = [
        ("perfect", exact.clone()),
        ("moved one cell", shifted(&world, &exact)),
        ("walls one cell thicker", thickened(&world, &exact)),
    ];
    for (name, map) in &maps {
        let m = compare(&truth, map);
        eprintln!(
            "{name}: wall_error {:?} m, wall_f1 {:?}, map_ssim {:?}",
            m.accuracy.wall_error_m, m.accuracy.wall_f1, m.map_ssim
        );
        c.bench_function(&format!("map metrics: compare one map ({name})"), |b| {
            b.iter(|| compare(&truth, map))
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
