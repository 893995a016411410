//! Criterion benches of the pure simulation on the bookstore.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test and bench code may unwrap

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use ipc_types::config::{LidarConfig, SimConfig};
use ipc_types::frames::Pose2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use world_server::lidar;
use world_server::sim::Sim;
use world_server::starts::default_starts;
use world_server::world::World;

fn sim(n: usize) -> Sim {
    let w = World::builtin("bookstore").expect("bookstore");
    let cfg = SimConfig::default();
    let s = default_starts(&w, Some("bookstore"), n, 1, cfg.robot.radius_m).expect("starts");
    Sim::new(w, s, cfg, 1).expect("sim")
}

fn cmds(n: usize, k: u64) -> Vec<Option<(f64, f64)>> {
    (0..n)
        .map(|i| {
            if (k / 20 + i as u64).is_multiple_of(3) {
                Some((0.2, 0.3))
            } else {
                Some((0.15, -0.5))
            }
        })
        .collect()
}

fn benches(c: &mut Criterion) {
    let w = World::builtin("bookstore").expect("bookstore");
    let cfg = LidarConfig::default();
    let mut out = vec![0f32; cfg.beams];
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let pose = Pose2::new(0.5, 2.5, 0.3);
    let mut seen = 0u64;
    c.bench_function("lidar_scan_1500_beams_bookstore", |b| {
        b.iter(|| {
            lidar::scan(
                &w,
                black_box(pose),
                &cfg,
                &[(0.5, 1.7), (0.5, 3.3)],
                0.105,
                &mut rng,
                &mut out,
                |cx, _| seen = seen.wrapping_add(cx as u64),
            );
            black_box(&out);
        })
    });
    black_box(seen);

    let mut g = c.benchmark_group("physics_substep");
    for n in [3, 32] {
        let mut s = sim(n);
        let mut k = 0u64;
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, &n| {
            b.iter(|| {
                k += 1;
                s.physics_step(&cmds(n, k / 10));
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("control_tick_with_sensors");
    for n in [3, 32] {
        let mut s = sim(n);
        let mut out = vec![0f32; s.config().lidar.beams];
        let mut k = 0u64;
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, &n| {
            b.iter(|| {
                k += 1;
                s.step_control(&cmds(n, k));
                for r in 0..n {
                    black_box(s.odom(r));
                    black_box(s.scan(r, &mut out));
                    black_box(s.radio(r));
                }
            })
        });
    }
    g.finish();
}

criterion_group!(sim_benches, benches);
criterion_main!(sim_benches);
