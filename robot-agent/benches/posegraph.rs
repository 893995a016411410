//! Pose-graph micro-benchmarks (issue 13.3): one optimization after a loop closure on a
//! chain of 300 key frames (150 m at 0.5 m, a bookstore-to-25 m-world run) and of 1500 (the
//! key-frame cap), each closed by one loop edge. Needs `[[bench]] name = "posegraph",
//! harness = false`.

use criterion::{criterion_group, criterion_main, Criterion};
use ipc_types::frames::Pose2;
use nalgebra::{Matrix3, Vector3};
use robot_agent::localization::graph::{GraphConfig, PoseGraph};

/// A chain of `n` key frames curving round with a small heading bias, closed by one edge
/// from the last key frame to the first.
fn looped_chain(n: usize) -> PoseGraph {
    let mut g = PoseGraph::new(GraphConfig {
        max_nodes: n + 1,
        ..GraphConfig::default()
    });
    let mut p = Pose2::IDENTITY;
    g.add_keyframe(0, p, None, Vec::new(), None);
    let turn = 2.0 * std::f64::consts::PI / n as f64;
    for k in 1..n {
        let d = Pose2::new(0.5, 0.0, turn + 0.002);
        p = p.compose(&d);
        g.add_keyframe(k as u64, p, Some(d), Vec::new(), None);
    }
    let info = Matrix3::from_diagonal(&Vector3::new(2500.0, 2500.0, 10_000.0));
    g.add_loop(0, n - 1, Pose2::new(-0.5, 0.0, -turn), info);
    g
}

fn bench(c: &mut Criterion) {
    for n in [300, 1500] {
        let g = looped_chain(n);
        c.bench_function(
            &format!("pose graph optimize after a closure ({n} key frames)"),
            |b| {
                b.iter_batched(
                    || g.clone(),
                    |mut g| g.optimize(),
                    criterion::BatchSize::SmallInput,
                )
            },
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
