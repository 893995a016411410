//! DGORL benches: solves over 300 RSSI range edges of two curved trajectories (60 s at 5 Hz,
//! ranges 0.2–13 m, σ = 3.6 dB), cold (multi-start only), warm (the previous hypotheses
//! present) and with a walls closure (one wall line crossed on part of the path).
// Benchmarks unwrap their fixtures: a broken fixture should stop the bench loudly.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use ipc_types::config::RadioConfig;
use ipc_types::frames::Pose2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use robot_agent::localization::dgorl::{Dgorl, DgorlConfig, RadioModel, RangeEdge};

const DT: f64 = 0.2;
const EDGES: usize = 300;

fn path(n: usize, ctrl: impl Fn(f64) -> (f64, f64)) -> Vec<Pose2> {
    let mut p = Pose2::IDENTITY;
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        out.push(p);
        let (v, w) = ctrl(k as f64 * DT);
        p = Pose2::new(
            p.x_m + v * DT * p.yaw_rad.cos(),
            p.y_m + v * DT * p.yaw_rad.sin(),
            p.yaw_rad + w * DT,
        );
    }
    out
}

/// One wall on x = 4 (odom_i), y ∈ [−20, 20].
fn wall(a: (f64, f64), b: (f64, f64)) -> f64 {
    if (a.0 - 4.0) * (b.0 - 4.0) >= 0.0 {
        return 0.0;
    }
    let s = (4.0 - a.0) / (b.0 - a.0);
    let y = a.1 + s * (b.1 - a.1);
    if (-20.0..=20.0).contains(&y) {
        1.0
    } else {
        0.0
    }
}

fn filled(with_walls: bool) -> Dgorl {
    let model = RadioModel::from_config(&RadioConfig::default());
    let t = Pose2::new(3.0, -1.5, 0.7);
    let own = path(EDGES, |t| (0.4, 0.25 * (0.06 * t).sin()));
    let peer = path(EDGES, |t| (0.35, 0.18 + 0.12 * (0.09 * t).cos()));
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let noise = Normal::new(0.0, model.sigma_db).unwrap();
    let mut d = Dgorl::new(DgorlConfig::default(), model);
    for (k, (o, p)) in own.iter().zip(&peer).enumerate() {
        let q = t.transform_point(p.x_m, p.y_m);
        let dist = (o.x_m - q.0).hypot(o.y_m - q.1);
        let w = if with_walls {
            wall((o.x_m, o.y_m), q)
        } else {
            0.0
        };
        assert!(d.add_edge(RangeEdge {
            tick: k as u64,
            own: *o,
            peer: *p,
            rssi_dbm: model.expected_rssi(dist, w) + noise.sample(&mut rng),
            walls: 0.0,
        }));
    }
    d
}

fn solve(c: &mut Criterion) {
    let cold = filled(false);
    c.bench_function("dgorl_solve_300_edges", |b| {
        b.iter_batched(
            || cold.clone(),
            |mut d| black_box(d.solve(&[], None)),
            BatchSize::SmallInput,
        )
    });
    let mut warm = filled(false);
    assert!(warm.solve(&[], None) > 0);
    c.bench_function("dgorl_solve_warm_300_edges", |b| {
        b.iter_batched(
            || warm.clone(),
            |mut d| black_box(d.solve(&[], None)),
            BatchSize::SmallInput,
        )
    });
    let mut walled = filled(true);
    assert!(walled.solve(&[], Some(&wall)) > 0);
    c.bench_function("dgorl_solve_warm_walls_300_edges", |b| {
        b.iter_batched(
            || walled.clone(),
            |mut d| black_box(d.solve(&[], Some(&wall))),
            BatchSize::SmallInput,
        )
    });
    // Issue 15: the re-solve of a map-supported frame only tracks its hypotheses.
    c.bench_function("dgorl_track_warm_walls_300_edges", |b| {
        b.iter_batched(
            || walled.clone(),
            |mut d| black_box(d.track(&[], Some(&wall))),
            BatchSize::SmallInput,
        )
    });
}

criterion_group!(benches, solve);
criterion_main!(benches);
