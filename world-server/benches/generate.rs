//! Criterion benches of the building generator: every style at 20 m and 60 m.
// Benchmarks unwrap their fixtures: a broken fixture should stop the bench loudly.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use world_server::generate::{generate, GenParams, Style};

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("generate");
    g.sample_size(10);
    for style in [
        Style::House,
        Style::Office,
        Style::Warehouse,
        Style::Maze,
        Style::Mixed,
    ] {
        for side_m in [20.0, 60.0] {
            let p = GenParams::new(1, style).with_size(side_m, side_m);
            g.bench_with_input(
                BenchmarkId::new(style.name(), format!("{side_m}m")),
                &p,
                |b, p| b.iter(|| generate(black_box(p)).expect("generate")),
            );
        }
    }
    g.finish();
}

criterion_group!(generate_benches, benches);
criterion_main!(generate_benches);
