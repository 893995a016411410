//! Pose-graph micro-benchmarks (issue 13.3): one optimization after a loop closure on a
//! chain of 300 key frames (150 m at 0.5 m, a bookstore-to-25 m-world run) and of 1500 (the
//! key-frame cap), each closed by one loop edge; and the point-to-line ICP of a closure
//! (and of the optional scan-to-key-frame tracking): fitting the lines of a submap of 7 key
//! frames (3500 points) and registering 400 points against it. Needs `[[bench]] name =
//! "posegraph", harness = false`.

use criterion::{criterion_group, criterion_main, Criterion};
use ipc_types::frames::Pose2;
use nalgebra::{Matrix3, Vector3};
use robot_agent::localization::graph::icp::{self, IcpConfig, PointIndex};
use robot_agent::localization::graph::{GraphConfig, PoseGraph};

/// Points on the walls of a 6 m × 4 m room rotated by 0.3 rad, seen from `eye` (every 1 cm
/// of wall, a deterministic ±1 cm ripple), in `eye`'s frame; `n` of them at most.
fn room_points(eye: Pose2, n: usize) -> Vec<(f64, f64)> {
    let room = Pose2::new(0.0, 0.0, 0.3);
    let corners = [(0.0, 0.0), (6.0, 0.0), (6.0, 4.0), (0.0, 4.0)];
    let mut pts = Vec::new();
    for k in 0..4 {
        let (a, b): ((f64, f64), (f64, f64)) = (corners[k], corners[(k + 1) % 4]);
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        for i in 0..(len / 0.01) as usize {
            let f = i as f64 * 0.01 / len;
            let ripple = 0.01 * ((i * 7919) % 200) as f64 / 100.0 - 0.01;
            let (x, y) = (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1) + ripple);
            let (wx, wy) = room.transform_point(x, y);
            pts.push(eye.inverse().transform_point(wx, wy));
        }
    }
    let step = (pts.len() / n.max(1)).max(1);
    pts.into_iter().step_by(step).take(n).collect()
}

fn bench_icp(c: &mut Criterion) {
    let cfg = IcpConfig::default();
    let old = room_points(Pose2::IDENTITY, 3500);
    c.bench_function("icp: lines of a 3500-point submap", |b| {
        b.iter(|| PointIndex::new(old.clone(), &cfg))
    });
    let index = PointIndex::new(old, &cfg);
    let eye = Pose2::new(1.0, 1.5, 0.2);
    let local = room_points(eye, 400);
    let start = Pose2::new(1.03, 1.48, 0.21);
    c.bench_function("icp: register 400 points", |b| {
        b.iter(|| icp::refine(&index, &local, start, 50, &cfg))
    });
}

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

criterion_group!(benches, bench, bench_icp);
criterion_main!(benches);
