//! Tests of DGORL: the radio model, the LM, multi-start and hypotheses, walls and the window.

use super::*;
use ipc_types::config::RadioConfig;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const DT: f64 = 0.2;

fn model() -> RadioModel {
    RadioModel::from_config(&RadioConfig::default())
}

/// Unicycle path from `start` with `(v, ω)` of time, `n` poses `DT` apart.
fn path(start: Pose2, n: usize, ctrl: impl Fn(f64) -> (f64, f64)) -> Vec<Pose2> {
    let mut p = start;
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

/// Edges of two paths under the true transform, RSSI with Gaussian noise `sigma`, true
/// walls from `walls` (the edges themselves carry walls = 0).
#[allow(clippy::too_many_arguments)]
fn make_edges(
    own: &[Pose2],
    peer: &[Pose2],
    t_true: &Pose2,
    sigma: f64,
    seed: u64,
    tick0: u64,
    walls: &dyn Fn((f64, f64), (f64, f64)) -> f64,
) -> Vec<RangeEdge> {
    let m = model();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, sigma.max(1e-12)).unwrap();
    own.iter()
        .zip(peer)
        .enumerate()
        .map(|(k, (o, p))| {
            let q = t_true.transform_point(p.x_m, p.y_m);
            let d = (o.x_m - q.0).hypot(o.y_m - q.1);
            let w = walls((o.x_m, o.y_m), q);
            let e = if sigma > 0.0 {
                noise.sample(&mut rng)
            } else {
                0.0
            };
            RangeEdge {
                tick: tick0 + k as u64,
                own: *o,
                peer: *p,
                rssi_dbm: m.expected_rssi(d, w) + e,
                walls: 0.0,
            }
        })
        .collect()
}

fn no_walls(_: (f64, f64), _: (f64, f64)) -> f64 {
    0.0
}

fn err(a: &Pose2, b: &Pose2) -> (f64, f64) {
    (
        (a.x_m - b.x_m).hypot(a.y_m - b.y_m),
        normalize_angle(a.yaw_rad - b.yaw_rad).abs(),
    )
}

fn t_true() -> Pose2 {
    Pose2::new(3.0, -1.5, 0.7)
}

/// Two curved trajectories (120 s at 5 Hz) that stay within radio range.
fn curved(n: usize) -> (Vec<Pose2>, Vec<Pose2>) {
    let own = path(Pose2::IDENTITY, n, |t| (0.4, 0.25 * (0.06 * t).sin()));
    let peer = path(Pose2::IDENTITY, n, |t| {
        (0.35, 0.18 + 0.12 * (0.09 * t).cos())
    });
    (own, peer)
}

fn filled(edges: &[RangeEdge]) -> Dgorl {
    let mut d = Dgorl::new(DgorlConfig::default(), model());
    for e in edges {
        assert!(d.add_edge(*e));
    }
    d
}

#[test]
fn radio_model_round_trips() {
    let m = model();
    assert!((m.sigma_db - 13f64.sqrt()).abs() < 1e-12);
    for &(d, w) in &[(0.5, 0.0), (3.0, 1.0), (12.0, 2.0)] {
        let s = m.expected_rssi(d, w);
        assert!((m.range_from_rssi(s, w) - d).abs() < 1e-9 * d);
    }
    assert_eq!(
        m.expected_rssi(0.01, 0.0),
        m.expected_rssi(MIN_RANGE_M, 0.0)
    );
    assert_eq!(m.expected_rssi(1.0, 0.0), m.p0_dbm);
    assert_eq!(m.range_from_rssi(0.0, 0.0), MIN_RANGE_M);
    assert!((m.expected_rssi(10.0, 0.0) - (-75.0)).abs() < 1e-12);
}

#[test]
fn jacobian_matches_finite_differences() {
    let (own, peer) = curved(50);
    let edges = make_edges(&own, &peer, &t_true(), 2.0, 1, 0, &no_walls);
    let d = filled(&edges);
    let obs = d.observations();
    let w = vec![0.0; obs.len()];
    let res = Residuals::new(&obs, &w, &d.model, 2.0);
    let x = Vector3::new(2.0, -1.0, 0.5);
    let e = res.eval(&x);
    for i in 0..3 {
        let h = 1e-6;
        let mut xp = x;
        xp[i] += h;
        let mut xm = x;
        xm[i] -= h;
        let num = (res.eval(&xp).cost - res.eval(&xm).cost) / (2.0 * h);
        // g = ½ ∇cost.
        assert!(
            (num - 2.0 * e.g[i]).abs() < 1e-5 * (1.0 + num.abs()),
            "param {i}: {num} vs {}",
            2.0 * e.g[i]
        );
    }
}

#[test]
fn recovers_transform_from_noise_free_edges() {
    let (own, peer) = curved(400);
    let edges = make_edges(&own, &peer, &t_true(), 0.0, 0, 0, &no_walls);
    let mut d = filled(&edges);
    assert!(d.solve(&[], None) >= 1);
    let best = d.best().unwrap();
    let (et, ey) = err(&best.transform, &t_true());
    assert!(et < 1e-4 && ey < 1e-4, "{:?} err {et} {ey}", best.transform);
    assert!(best.belief > 0.9, "{:?}", d.hypotheses());
    assert!(best.cost < 1e-10);
}

#[test]
fn recovers_transform_from_noisy_edges() {
    let (own, peer) = curved(600);
    let mut worst: (f64, f64) = (0.0, 0.0);
    for seed in 0..4 {
        let edges = make_edges(&own, &peer, &t_true(), 3.6, 100 + seed, 0, &no_walls);
        let mut d = filled(&edges);
        assert_eq!(d.edge_count(), 400);
        assert!(d.solve(&[], None) >= 1);
        let best = *d.best().unwrap();
        let (et, ey) = err(&best.transform, &t_true());
        assert!(
            et < 0.3 && ey < 0.1,
            "seed {seed}: {:?} err {et} {ey}",
            best.transform
        );
        assert!(best.belief > 0.9, "seed {seed}: {:?}", d.hypotheses());
        // The covariance is positive definite and not absurdly optimistic or pessimistic.
        let sx = best.covariance[(0, 0)].sqrt();
        assert!(best.covariance.cholesky().is_some());
        assert!(sx > 0.005 && sx < 1.0, "σx {sx}");
        worst = (worst.0.max(et), worst.1.max(ey));
        // A warm re-solve stays put.
        d.solve(&[], None);
        let again = d.best().unwrap();
        assert!(err(&again.transform, &best.transform).0 < 1e-3);
    }
    eprintln!("noisy worst error {worst:?}");
}

/// The mirror image of `t` for straight-line data: own line through the odom_i origin along
/// x, peer line through the odom_j origin at heading `phi` (reflect both, compose).
fn mirror(t: &Pose2, phi: f64) -> Pose2 {
    let refl = |p: (f64, f64), a: f64| {
        let (s, c) = (2.0 * a).sin_cos();
        (c * p.0 + s * p.1, s * p.0 - c * p.1)
    };
    let f = |p: (f64, f64)| {
        let q = refl(p, phi);
        let q = t.transform_point(q.0, q.1);
        refl(q, 0.0)
    };
    let o = f((0.0, 0.0));
    let e = f((1.0, 0.0));
    Pose2::new(o.0, o.1, (e.1 - o.1).atan2(e.0 - o.0))
}

#[test]
fn mirror_ambiguity_until_the_robots_turn() {
    // Robot j first turned in place to heading φ, then both drive straight lines that are
    // parallel in odom_i (j's speed varies, so only the mirror stays ambiguous).
    let t = Pose2::new(1.0, 4.0, 0.7);
    let phi = -0.7;
    let n1 = 300;
    let own1 = path(Pose2::IDENTITY, n1, |_| (0.5, 0.0));
    let peer1 = path(Pose2::new(0.0, 0.0, phi), n1, |t| {
        (0.3 + 0.15 * (0.15 * t).sin(), 0.0)
    });
    let m = mirror(&t, phi);
    assert!(err(&m, &t).0 > 5.0);
    let edges = make_edges(&own1, &peer1, &t, 3.6, 7, 0, &no_walls);
    let mut d = filled(&edges);
    assert!(d.solve(&[], None) >= 2, "{:?}", d.hypotheses());
    let near = |d: &Dgorl, x: &Pose2| {
        d.hypotheses()
            .iter()
            .find(|h| {
                let (et, ey) = err(&h.transform, x);
                et < 0.6 && ey < 0.2
            })
            .copied()
    };
    eprintln!("straight: {:#?}", d.hypotheses());
    let ht = near(&d, &t).unwrap_or_else(|| panic!("no true hyp: {:?}", d.hypotheses()));
    let hm = near(&d, &m).unwrap_or_else(|| panic!("no mirror hyp: {:?}", d.hypotheses()));
    assert!(ht.belief < 0.9 && hm.belief < 0.9, "{:?}", d.hypotheses());
    assert!((ht.belief / hm.belief).ln().abs() < 1.0, "{ht:?} vs {hm:?}");
    assert!((ht.cost - hm.cost).abs() < 1e-3 * ht.cost);

    // Then both turn (curved segments): the true hypothesis wins.
    let n2 = 250;
    let own2 = path(*own1.last().unwrap(), n2, |t| {
        (0.5, 0.25 * (0.08 * t).cos())
    });
    let peer2 = path(*peer1.last().unwrap(), n2, |t| {
        (0.3, -0.2 + 0.05 * t.min(5.0))
    });
    let edges2 = make_edges(&own2, &peer2, &t, 3.6, 8, n1 as u64, &no_walls);
    for e in &edges2 {
        assert!(d.add_edge(*e));
    }
    d.solve(&[], None);
    eprintln!("turned: {:#?}", d.hypotheses());
    let best = d.best().unwrap();
    let (et, ey) = err(&best.transform, &t);
    assert!(et < 0.3 && ey < 0.1, "{:?}", d.hypotheses());
    assert!(best.belief > 0.9, "{:?}", d.hypotheses());
}

#[test]
fn gross_outliers_barely_move_the_solution() {
    let (own, peer) = curved(600);
    for seed in 0..3 {
        let clean = make_edges(&own, &peer, &t_true(), 3.6, 21 + seed, 0, &no_walls);
        let mut dirty = clean.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(99 + seed);
        let mut count = 0;
        for e in &mut dirty {
            if rand::Rng::gen_bool(&mut rng, 0.15) {
                e.rssi_dbm += 20.0;
                count += 1;
            }
        }
        assert!(count > 60);
        let mut dc = filled(&clean);
        let mut dd = filled(&dirty);
        dc.solve(&[], None);
        dd.solve(&[], None);
        let bc = dc.best().unwrap().transform;
        let bd = dd.best().unwrap().transform;
        let (et, ey) = err(&bc, &bd);
        let ed = err(&bd, &t_true());
        // Plain least squares (a huge Cauchy scale) on the same dirty edges.
        let mut ls = Dgorl::new(
            DgorlConfig {
                robust_scale_sigma: 1e6,
                ..DgorlConfig::default()
            },
            model(),
        );
        for e in &dirty {
            ls.add_edge(*e);
        }
        ls.solve(&[], None);
        let bl = ls.best().unwrap().transform;
        let el = err(&bl, &t_true());
        eprintln!(
            "seed {seed}: robust shift {et:.3} m {ey:.3} rad, robust err {ed:?}, least-squares err {el:?}"
        );
        // The clean fit differs from the dirty one by about its own noise (~2 CRLB σ) …
        assert!(et < 0.2 && ey < 0.08, "clean {bc:?} dirty {bd:?}");
        assert!(ed.0 < 0.3 && ed.1 < 0.1, "dirty {bd:?}");
        // … while plain least squares is pulled much further: the robust loss matters.
        assert!(el.0 > ed.0 && el.1 > 2.0 * ed.1, "ls {bl:?} robust {bd:?}");
    }
}

#[test]
fn too_few_edges_give_no_hypotheses() {
    let (own, peer) = curved(9);
    let edges = make_edges(&own, &peer, &t_true(), 3.6, 3, 0, &no_walls);
    let mut d = filled(&edges);
    assert_eq!(d.solve(&[], None), 0);
    assert!(d.hypotheses().is_empty() && d.best().is_none());
    let (own, peer) = curved(10);
    let edges = make_edges(&own, &peer, &t_true(), 3.6, 3, 0, &no_walls);
    let mut d = filled(&edges);
    assert!(d.solve(&[], None) > 0);
    d.clear();
    assert_eq!(d.edge_count(), 0);
    assert_eq!(d.solve(&[], None), 0);
    assert!(d.best().is_none());
}

#[test]
fn non_finite_edges_are_rejected_and_counted() {
    let mut d = Dgorl::new(DgorlConfig::default(), model());
    let good = RangeEdge {
        tick: 5,
        own: Pose2::IDENTITY,
        peer: Pose2::IDENTITY,
        rssi_dbm: -60.0,
        walls: 0.0,
    };
    assert!(d.add_edge(good));
    let bad = [
        RangeEdge {
            rssi_dbm: f64::NAN,
            ..good
        },
        RangeEdge {
            rssi_dbm: f64::NEG_INFINITY,
            ..good
        },
        RangeEdge {
            own: Pose2 {
                x_m: f64::INFINITY,
                ..Pose2::IDENTITY
            },
            ..good
        },
        RangeEdge {
            peer: Pose2 {
                yaw_rad: f64::NAN,
                ..Pose2::IDENTITY
            },
            ..good
        },
        RangeEdge {
            walls: f64::NAN,
            ..good
        },
        RangeEdge {
            walls: -1.0,
            ..good
        },
    ];
    for b in bad {
        assert!(!d.add_edge(b));
    }
    assert_eq!(d.rejected(), 6);
    assert_eq!(d.edge_count(), 1);
    d.clear();
    assert_eq!(d.rejected(), 6);
}

#[test]
fn window_drops_old_edges_and_thinning_caps_the_count() {
    let edge = |tick: u64, x: f64| RangeEdge {
        tick,
        own: Pose2::new(x, 0.0, 0.0),
        peer: Pose2::new(0.0, x, 0.0),
        rssi_dbm: -60.0,
        walls: 0.0,
    };
    let cfg = DgorlConfig {
        max_edges: 10_000,
        ..DgorlConfig::default()
    };
    let mut d = Dgorl::new(cfg, model());
    for t in 0..=1000 {
        assert!(d.add_edge(edge(t, t as f64 * 0.1)));
    }
    assert_eq!(d.edge_count(), 601);
    assert_eq!(d.edges()[0].tick, 400);
    // Older than the window: refused, not counted as rejected.
    assert!(!d.add_edge(edge(300, 0.0)));
    assert_eq!(d.rejected(), 0);
    // Out of order but inside: sorted in.
    assert!(d.add_edge(edge(500, 0.0)));
    assert!(d.edges().windows(2).all(|w| w[0].tick <= w[1].tick));
    // A jump forward drops everything older than the window.
    assert!(d.add_edge(edge(5000, 0.0)));
    assert_eq!(d.edge_count(), 1);

    // Cap: oldest dropped without thinning …
    let cfg = DgorlConfig {
        max_edges: 50,
        thin_spatially: false,
        ..DgorlConfig::default()
    };
    let mut d = Dgorl::new(cfg, model());
    for t in 0..200 {
        d.add_edge(edge(t, t as f64 * 0.1));
    }
    assert_eq!(d.edge_count(), 50);
    assert_eq!(d.edges()[0].tick, 150);
    // … with thinning, stationary repeats go first and the span survives.
    let cfg = DgorlConfig {
        max_edges: 50,
        ..DgorlConfig::default()
    };
    let mut d = Dgorl::new(cfg, model());
    for t in 0..200 {
        let x = if (50..150).contains(&t) {
            5.0
        } else {
            t as f64 * 0.1
        };
        d.add_edge(edge(t, x));
    }
    assert_eq!(d.edge_count(), 50);
    assert_eq!(d.edges()[0].tick, 0);
    assert_eq!(d.edges().last().unwrap().tick, 199);
    let parked = d
        .edges()
        .iter()
        .filter(|e| (51..150).contains(&e.tick))
        .count();
    assert!(parked <= 2, "{parked} parked edges kept");
}

#[test]
fn triple_residual_flags_inconsistent_triples() {
    let t_ij = Pose2::new(3.0, -1.5, 0.7);
    let t_jk = Pose2::new(-2.0, 4.0, -2.1);
    let t_ik = t_ij.compose(&t_jk);
    let (et, ey) = triple_residual(&t_ij, &t_jk, &t_ik);
    assert!(et < 1e-12 && ey < 1e-12);
    let off = Pose2::new(t_ik.x_m + 1.0, t_ik.y_m, t_ik.yaw_rad);
    let (et, ey) = triple_residual(&t_ij, &t_jk, &off);
    assert!((et - 1.0).abs() < 1e-9 && ey < 1e-12);
    let rot = Pose2::new(t_ik.x_m, t_ik.y_m, t_ik.yaw_rad + 0.5);
    let (et, ey) = triple_residual(&t_ij, &t_jk, &rot);
    assert!(et < 1e-12 && (ey - 0.5).abs() < 1e-9);
    let (et, ey) = triple_residual(&t_ij, &t_jk, &t_ij);
    assert!(et > 1.0 && ey > 0.5);
}

/// Walls crossed by the segment a–b: one wall on x = 4 for y ∈ [−20, 20].
fn wall_x4(a: (f64, f64), b: (f64, f64)) -> f64 {
    let (x0, y0, x1, y1) = (a.0, a.1, b.0, b.1);
    if (x0 - 4.0) * (x1 - 4.0) >= 0.0 {
        return 0.0;
    }
    let s = (4.0 - x0) / (x1 - x0);
    let y = y0 + s * (y1 - y0);
    if (-20.0..=20.0).contains(&y) {
        1.0
    } else {
        0.0
    }
}

#[test]
fn walls_closure_improves_accuracy() {
    let (own, peer) = curved(400);
    let crossings = own
        .iter()
        .zip(&peer)
        .filter(|(o, p)| {
            let q = t_true().transform_point(p.x_m, p.y_m);
            wall_x4((o.x_m, o.y_m), q) > 0.0
        })
        .count();
    assert!(
        crossings > 60 && crossings < 340,
        "wall between the robots on {crossings} of 400 edges"
    );
    let mut e_with = 0.0;
    let mut e_without = 0.0;
    for seed in 0..3 {
        let edges = make_edges(&own, &peer, &t_true(), 2.0, 300 + seed, 0, &wall_x4);
        let mut a = filled(&edges);
        let mut b = filled(&edges);
        a.solve(&[], Some(&wall_x4));
        b.solve(&[], None);
        let ea = err(&a.best().unwrap().transform, &t_true());
        let eb = err(&b.best().unwrap().transform, &t_true());
        eprintln!("seed {seed}: with walls {ea:?}, without {eb:?}");
        assert!(ea.0 < 0.3 && ea.1 < 0.1, "with walls {ea:?}");
        e_with += ea.0 + ea.1;
        e_without += eb.0 + eb.1;
        // The closure's cost at the truth beats the closure-free cost there.
        assert!(
            a.cost_of_with(t_true(), Some(&wall_x4)) < b.cost_of(t_true()),
            "walls explain the data"
        );
    }
    assert!(
        e_with * 2.0 < e_without,
        "with {e_with} without {e_without}"
    );
}

#[test]
fn warm_starts_extra_inits_and_determinism() {
    let (own, peer) = curved(300);
    let edges = make_edges(&own, &peer, &t_true(), 3.6, 5, 0, &no_walls);
    let mut a = filled(&edges);
    let mut b = filled(&edges);
    a.solve(&[], None);
    b.solve(&[], None);
    assert_eq!(a.hypotheses(), b.hypotheses());
    // An extra init at the truth lands in the best cluster; no extra hypotheses appear.
    let n = a.hypotheses().len();
    a.solve(&[t_true()], None);
    assert!(a.hypotheses().len() <= n + 1);
    assert!(err(&a.best().unwrap().transform, &t_true()).0 < 0.3);
    // Extra inits alone (no multi-start) still converge.
    let mut c = Dgorl::new(
        DgorlConfig {
            init_rotations: 0,
            init_bearings: 0,
            ..DgorlConfig::default()
        },
        model(),
    );
    for e in &edges {
        c.add_edge(*e);
    }
    assert_eq!(c.solve(&[], None), 0);
    assert_eq!(c.solve(&[Pose2::new(2.0, -1.0, 0.4)], None), 1);
    assert!(err(&c.best().unwrap().transform, &t_true()).0 < 0.3);
    // Re-solving from the warm start alone keeps it.
    assert_eq!(c.solve(&[], None), 1);
}

#[test]
fn log_likelihoods_reweight_and_refine_replaces() {
    let (own, peer) = curved(300);
    let edges = make_edges(&own, &peer, &t_true(), 3.6, 5, 0, &no_walls);
    let mut d = filled(&edges);
    d.hypotheses = vec![
        Hypothesis {
            transform: t_true(),
            covariance: Matrix3::identity(),
            cost: 1.0,
            belief: 0.7,
            edges: 10,
        },
        Hypothesis {
            transform: Pose2::new(0.0, 0.0, 0.0),
            covariance: Matrix3::identity(),
            cost: 2.0,
            belief: 0.3,
            edges: 10,
        },
    ];
    d.apply_log_likelihoods(&[0.0, 3.0, 100.0]);
    let hs = d.hypotheses();
    assert_eq!(hs[0].transform, Pose2::new(0.0, 0.0, 0.0));
    let expect = 0.3 * 3f64.exp() / (0.3 * 3f64.exp() + 0.7);
    assert!((hs[0].belief - expect).abs() < 1e-12);
    assert!((hs.iter().map(|h| h.belief).sum::<f64>() - 1.0).abs() < 1e-12);
    // Missing entries count as 0; all −∞ keeps the beliefs.
    d.apply_log_likelihoods(&[]);
    assert!((d.hypotheses()[0].belief - expect).abs() < 1e-12);
    d.apply_log_likelihoods(&[f64::NEG_INFINITY, f64::NEG_INFINITY]);
    assert!((d.hypotheses()[0].belief - expect).abs() < 1e-12);
    // refine replaces; the next solve warm-starts from it.
    d.refine(
        0,
        Pose2::new(1.0, 2.0, 0.3),
        Some(Matrix3::identity() * 0.5),
    );
    d.refine(7, Pose2::IDENTITY, None);
    d.refine(1, Pose2::new(f64::NAN, 0.0, 0.0), None);
    assert_eq!(d.hypotheses()[0].transform, Pose2::new(1.0, 2.0, 0.3));
    assert_eq!(d.hypotheses()[0].covariance, Matrix3::identity() * 0.5);
    assert_eq!(d.hypotheses()[1].transform, t_true());
    // The true transform has the warm prior 0.7·… and the lowest cost.
    d.solve(&[], None);
    assert!(err(&d.best().unwrap().transform, &t_true()).0 < 0.3);
    assert!(d.cost_of(t_true()) < d.cost_of(Pose2::new(1.0, 2.0, 0.3)));
}

#[test]
fn singular_geometry_gives_large_covariance() {
    // Both robots parked: every edge is the same range, the transform is a circle.
    let e = RangeEdge {
        tick: 0,
        own: Pose2::IDENTITY,
        peer: Pose2::IDENTITY,
        rssi_dbm: model().expected_rssi(5.0, 0.0),
        walls: 0.0,
    };
    let mut d = Dgorl::new(DgorlConfig::default(), model());
    for t in 0..30 {
        d.add_edge(RangeEdge { tick: t, ..e });
    }
    assert!(d.solve(&[], None) >= 1);
    for h in d.hypotheses() {
        assert!(h.covariance.iter().all(|v| v.is_finite()));
        let (tx, ty) = (h.transform.x_m, h.transform.y_m);
        assert!((tx.hypot(ty) - 5.0).abs() < 1e-3, "{h:?}");
        let max = h.covariance.diagonal().max();
        assert!(max > 1e3, "{:?}", h.covariance);
    }
    let total: f64 = d.hypotheses().iter().map(|h| h.belief).sum();
    assert!((total - 1.0).abs() < 1e-9);
}

#[test]
fn walls_memo_saves_closure_calls() {
    let (own, peer) = curved(300);
    let edges = make_edges(&own, &peer, &t_true(), 3.6, 42, 0, &wall_x4);
    let calls = std::cell::Cell::new(0usize);
    let f = |a: (f64, f64), b: (f64, f64)| {
        calls.set(calls.get() + 1);
        wall_x4(a, b)
    };
    let mut memo = filled(&edges);
    let mut exact = Dgorl::new(
        DgorlConfig {
            walls_memo_m: 0.0,
            ..DgorlConfig::default()
        },
        model(),
    );
    for e in &edges {
        exact.add_edge(*e);
    }
    memo.solve(&[], Some(&f));
    let cold = calls.replace(0);
    memo.solve(&[], Some(&f));
    let warm = calls.replace(0);
    exact.solve(&[], Some(&f));
    let unmemoised = calls.replace(0);
    eprintln!("closure calls per solve: cold {cold}, warm {warm}, without memo {unmemoised}");
    assert!(cold * 2 < unmemoised, "{cold} vs {unmemoised}");
    let (et, ey) = err(
        &memo.best().unwrap().transform,
        &exact.best().unwrap().transform,
    );
    assert!(
        et < 0.05 && ey < 0.02,
        "memo moved the solution by {et} m {ey} rad"
    );
    assert!(err(&memo.best().unwrap().transform, &t_true()).0 < 0.3);
}

/// `track` follows the hypotheses as edges arrive (same answer as a full solve within LM
/// noise, with walls too) while asking the walls closure far less; without hypotheses it
/// is a full solve.
#[test]
fn tracking_follows_the_full_solve_for_less() {
    let (own, peer) = curved(500);
    let edges = make_edges(&own, &peer, &t_true(), 2.0, 77, 0, &wall_x4);
    let calls = std::cell::Cell::new(0usize);
    let counted = |a: (f64, f64), b: (f64, f64)| {
        calls.set(calls.get() + 1);
        wall_x4(a, b)
    };
    let mut tracked = filled(&edges[..300]);
    assert!(
        tracked.track(&[], Some(&counted)) >= 1,
        "no hypotheses: full solve"
    );
    let mut full = filled(&edges[..300]);
    full.solve(&[], Some(&wall_x4));
    for e in &edges[300..] {
        assert!(tracked.add_edge(*e));
        assert!(full.add_edge(*e));
    }
    calls.set(0);
    assert!(tracked.track(&[], Some(&counted)) >= 1);
    let tracking_calls = calls.get();
    calls.set(0);
    full.solve(&[], Some(&counted));
    let full_calls = calls.get();
    let (t, f) = (tracked.best().unwrap(), full.best().unwrap());
    let (et, ey) = err(&t.transform, &f.transform);
    assert!(
        et < 0.05 && ey < 0.02,
        "tracked {:?} full {:?}",
        t.transform,
        f.transform
    );
    assert!(err(&t.transform, &t_true()).0 < 0.3);
    assert!(
        tracking_calls * 3 < full_calls,
        "closure calls: tracking {tracking_calls}, full {full_calls}"
    );
}
