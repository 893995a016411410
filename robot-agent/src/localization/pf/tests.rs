//! Tests of the particle filter (the fixtures are in [`super::fixtures`], re-exported here).

use super::beam::{scan_points, BeamModel};
use super::refine::refine;
use super::scan_map::SEED_Q;
use super::*;
use crate::mapping::LogOddsMap;
use ipc_types::msg::ScanHeader;

pub(crate) use super::fixtures::*;

/// A log-odds map of the building built from scans at true poses, in the odom frame of
/// [`START`].
fn true_pose_map(rng: &mut ChaCha8Rng) -> LogOddsMap {
    let world = building();
    let mut map = LogOddsMap::new(40.0);
    for p in drive(START, &TOUR).iter().step_by(5) {
        let (header, ranges) = world.scan(*p, 720, rng);
        map.integrate_scan(START.inverse().compose(p), &view(&header, &ranges));
    }
    map
}

#[test]
fn slam_beats_odometry() {
    // Odometry twice as noisy as the filter's calibration, 1 % scale error and a heading
    // bias of 0.002 rad/m; the map is built from the filter's own estimates.
    let r = run(PfConfig::default(), None, (2.0, 0.002, 99));
    let msg = format!("{r:?}").replace(&format!("{:?}", r.estimates), "..");
    eprintln!("{msg}");
    assert!(r.path_m > 30.0, "{msg}");
    assert!(
        r.odom_rms > 0.3 && r.odom_final > 0.5,
        "odometry should drift: {msg}"
    );
    assert!(r.pf_rms < 0.07, "{msg}");
    assert!(r.pf_rms < 0.2 * r.odom_rms, "{msg}");
    assert!(r.pf_final < 0.1 && r.pf_final < 0.2 * r.odom_final, "{msg}");
    // Stationary turns and the first scan are the only skips.
    assert!(
        r.corrections as f64 > 0.9 * r.estimates.len() as f64,
        "{msg}"
    );
}

#[test]
fn slam_with_calibrated_odometry() {
    // The simulator's own noise (the filter's calibration), no bias.
    for seed in [3, 4] {
        let r = run(
            PfConfig {
                seed,
                ..Default::default()
            },
            None,
            (1.0, 0.0, seed),
        );
        let msg = format!(
            "seed {seed}: rms {:.3} final {:.3}, odom rms {:.3} final {:.3}",
            r.pf_rms, r.pf_final, r.odom_rms, r.odom_final
        );
        eprintln!("{msg}");
        assert!(r.pf_rms < 0.07 && r.pf_rms < 0.5 * r.odom_rms, "{msg}");
    }
}

#[test]
fn slam_on_the_gp_map() {
    // SEAL's own map: the GP map's i8 view (0.1 m GP cells upsampled to 0.05 m).
    let map = TestMap::Gp(Box::new(crate::mapping::GpMap::new(
        40.0,
        crate::mapping::GpConfig::default(),
    )));
    let r = run_on(PfConfig::default(), None, (1.0, 0.0, 3), map);
    let msg = format!(
        "rms {:.3} final {:.3}, odom rms {:.3} final {:.3}, {} corrections, {:.0} µs",
        r.pf_rms, r.pf_final, r.odom_rms, r.odom_final, r.corrections, r.mean_us
    );
    eprintln!("gp: {msg}");
    assert!(r.pf_rms < 0.07 && r.pf_rms < 0.3 * r.odom_rms, "{msg}");
}

#[test]
fn tracks_on_a_given_map() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let logodds = true_pose_map(&mut rng);
    let map = |gx: i64, gy: i64| logodds.cell(gx, gy);
    let world = building();
    let truth = drive(START, &TOUR);
    let odom = odometry(&truth, 2.0, 0.002, 5);
    let mut pf = ParticleFilter::new(
        PfConfig {
            map_source: MapSource::Caller,
            ..Default::default()
        },
        Pose2::IDENTITY,
    );
    let (mut se, mut se_odom) = (0.0, 0.0);
    for k in 0..truth.len() {
        if k > 0 {
            pf.predict(odom[k - 1], odom[k]);
        }
        let (header, ranges) = world.scan(truth[k], 720, &mut rng);
        pf.correct(&map, &view(&header, &ranges));
        let want = START.inverse().compose(&truth[k]);
        se += pf.estimate().distance_to(&want).powi(2);
        se_odom += odom[k].distance_to(&want).powi(2);
    }
    let n = truth.len() as f64;
    let (rms, rms_odom) = ((se / n).sqrt(), (se_odom / n).sqrt());
    assert!(
        rms < 0.03 && rms < 0.1 * rms_odom,
        "rms {rms:.3} odom {rms_odom:.3}"
    );
}

#[test]
fn entropy_and_confidence() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let logodds = true_pose_map(&mut rng);
    let map = |gx: i64, gy: i64| logodds.cell(gx, gy);
    let world = building();
    let p0 = START.inverse().compose(&Pose2::new(0.8, 6.8, -0.4));
    let caller = PfConfig {
        map_source: MapSource::Caller,
        ..Default::default()
    };
    let mut pf = ParticleFilter::new(caller, p0);
    // All particles in one bin.
    assert_eq!(pf.entropy(), 0.0);
    assert_eq!(pf.confidence(), 1.0);
    assert!(pf.pose_sigma_m() < 1e-9);
    // Moving without corrections spreads the cloud.
    let mut truth = START.compose(&p0);
    let mut odom = p0;
    for _ in 0..40 {
        let next = Pose2::new(
            truth.x_m + 0.04 * truth.yaw_rad.cos(),
            truth.y_m + 0.04 * truth.yaw_rad.sin(),
            truth.yaw_rad + 0.01,
        );
        let o2 = odom.compose(&truth.inverse().compose(&next));
        pf.predict(odom, o2);
        odom = o2;
        truth = next;
    }
    let (h_spread, c_spread, s_spread) = (pf.entropy(), pf.confidence(), pf.pose_sigma_m());
    eprintln!("spread: H {h_spread:.2} conf {c_spread:.3} sigma {s_spread:.3}");
    assert!(
        h_spread > 2.0 && h_spread <= (100f64).ln() + 1e-9,
        "{h_spread}"
    );
    assert!(c_spread < 0.15, "{c_spread}");
    // Corrections at the same place concentrate it again (a small motion each time so
    // they are not skipped).
    for _ in 0..5 {
        let next = Pose2::new(
            truth.x_m + 0.02 * truth.yaw_rad.cos(),
            truth.y_m + 0.02 * truth.yaw_rad.sin(),
            truth.yaw_rad,
        );
        let o2 = odom.compose(&truth.inverse().compose(&next));
        pf.predict(odom, o2);
        odom = o2;
        truth = next;
        let (header, ranges) = world.scan(truth, 720, &mut rng);
        assert!(matches!(
            pf.correct(&map, &view(&header, &ranges)),
            Correction::Updated { .. }
        ));
    }
    eprintln!(
        "corrected: H {:.2} conf {:.3} sigma {:.3} err {:.3}",
        pf.entropy(),
        pf.confidence(),
        pf.pose_sigma_m(),
        pf.estimate().distance_to(&START.inverse().compose(&truth))
    );
    assert!(
        pf.confidence() > 2.0 * c_spread,
        "{} vs {c_spread}",
        pf.confidence()
    );
    assert!(
        pf.pose_sigma_m() < 0.5 * s_spread,
        "{} vs {s_spread}",
        pf.pose_sigma_m()
    );
    let want = START.inverse().compose(&truth);
    assert!(
        pf.estimate().distance_to(&want) < 0.03,
        "{:?} vs {want:?}",
        pf.estimate()
    );
    // The covariance is a symmetric positive semi-definite matrix consistent with σ.
    let c = pf.covariance();
    assert!((c - c.transpose()).norm() < 1e-15);
    assert!(c.symmetric_eigenvalues().iter().all(|&e| e > -1e-12));
    assert!(((c[(0, 0)] + c[(1, 1)]).sqrt() - pf.pose_sigma_m()).abs() < 1e-12);
    let wsum: f64 = pf.particles().iter().map(|p| p.1).sum();
    assert!((wsum - 1.0).abs() < 1e-9);
}

#[test]
fn skips_while_stationary_and_without_map() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let logodds = true_pose_map(&mut rng);
    let map = |gx: i64, gy: i64| logodds.cell(gx, gy);
    let world = building();
    let p0 = Pose2::new(1.0, 0.5, 0.0);
    let (header, ranges) = world.scan(START.compose(&p0), 720, &mut rng);
    let caller = PfConfig {
        map_source: MapSource::Caller,
        ..Default::default()
    };
    let mut pf = ParticleFilter::new(caller, p0);
    // No motion since the start.
    assert_eq!(
        pf.correct(&map, &view(&header, &ranges)),
        Correction::Skipped
    );
    pf.predict(p0, p0);
    assert_eq!(
        pf.correct(&map, &view(&header, &ranges)),
        Correction::Skipped
    );
    // Tiny motions below both thresholds.
    let p1 = Pose2::new(1.004, 0.5, 0.003);
    pf.predict(p0, p1);
    assert_eq!(
        pf.correct(&map, &view(&header, &ranges)),
        Correction::Skipped
    );
    // Enough motion, but an empty map: skipped, and nothing moves.
    let p2 = Pose2::new(1.02, 0.5, 0.003);
    pf.predict(p1, p2);
    let empty = |_: i64, _: i64| 0i8;
    let before = pf.particles().to_vec();
    assert_eq!(
        pf.correct(&empty, &view(&header, &ranges)),
        Correction::Skipped
    );
    assert_eq!(pf.particles(), &before[..]);
    // With the map it corrects, then skips the same scan again.
    assert!(matches!(
        pf.correct(&map, &view(&header, &ranges)),
        Correction::Updated { .. }
    ));
    assert_eq!(
        pf.correct(&map, &view(&header, &ranges)),
        Correction::Skipped
    );
    // A pure rotation above the threshold counts as motion.
    let p3 = Pose2::new(1.02, 0.5, 0.02);
    pf.predict(p2, p3);
    assert!(matches!(
        pf.correct(&map, &view(&header, &ranges)),
        Correction::Updated { .. }
    ));
}

#[test]
fn non_finite_ranges_are_ignored() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let logodds = true_pose_map(&mut rng);
    let map = |gx: i64, gy: i64| logodds.cell(gx, gy);
    let world = building();
    let p0 = START.inverse().compose(&Pose2::new(3.0, 3.0, 0.5));
    let (header, clean) = world.scan(START.compose(&p0), 720, &mut rng);
    // Every other beam garbage: NaN, ±∞, negative, beyond range_max.
    let garbage = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1.0, 7.5];
    let dirty: Vec<f32> = clean
        .iter()
        .enumerate()
        .map(|(i, &r)| {
            if i % 2 == 1 {
                garbage[(i / 2) % garbage.len()]
            } else {
                r
            }
        })
        .collect();
    let pts = scan_points(&view(&header, &dirty), 1000, 0.0);
    assert!(pts.iter().all(|p| p.0.is_finite() && p.1.is_finite()));
    let valid = clean.iter().step_by(2).filter(|r| r.is_finite()).count();
    assert_eq!(pts.len(), valid);
    let start = Pose2::new(p0.x_m + 0.03, p0.y_m - 0.02, p0.yaw_rad + 0.01);
    let caller = PfConfig {
        map_source: MapSource::Caller,
        ..Default::default()
    };
    let mut pf = ParticleFilter::new(caller, start);
    let p1 = Pose2::new(start.x_m + 0.02, start.y_m, start.yaw_rad);
    pf.predict(start, p1);
    assert!(matches!(
        pf.correct(&map, &view(&header, &dirty)),
        Correction::Updated { .. }
    ));
    let e = pf.estimate();
    assert!(
        e.is_finite()
            && pf
                .particles()
                .iter()
                .all(|(p, w)| p.is_finite() && w.is_finite())
    );
    // Nothing but garbage: skipped.
    let all_bad = vec![f32::NAN; 720];
    let p2 = Pose2::new(p1.x_m + 0.02, p1.y_m, p1.yaw_rad);
    pf.predict(p1, p2);
    assert_eq!(
        pf.correct(&map, &view(&header, &all_bad)),
        Correction::Skipped
    );
    // Bad headers and non-finite odometry are ignored too.
    let bad_header = ScanHeader {
        range_max_m: f32::NAN,
        ..header
    };
    assert!(Scan::new(&bad_header, &clean).is_err());
    let before = pf.particles().to_vec();
    pf.predict(p2, Pose2::new(f64::NAN, 0.0, 0.0));
    assert_eq!(pf.particles(), &before[..]);
}

#[test]
fn own_scan_map_starts_empty_and_reset_seeds_it() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let logodds = true_pose_map(&mut rng);
    let map = |gx: i64, gy: i64| logodds.cell(gx, gy);
    let world = building();
    let p0 = START.inverse().compose(&Pose2::new(2.0, 6.0, 0.0));
    let (header, ranges) = world.scan(START.compose(&p0), 720, &mut rng);
    let p1 = p0.compose(&Pose2::new(0.02, 0.0, 0.0));
    // A new filter builds its own map: the first scan is integrated, not matched.
    let mut pf = ParticleFilter::new(PfConfig::default(), p0);
    pf.predict(p0, p1);
    assert_eq!(
        pf.correct(&map, &view(&header, &ranges)),
        Correction::Skipped
    );
    let (gx, gy) = cell_of(p1.x_m, p1.y_m).unwrap();
    assert!(pf.scan_map_cell(gx, gy) < 0, "the robot's cell is free");
    // The next scan matches against it.
    let p2 = p1.compose(&Pose2::new(0.02, 0.0, 0.0));
    pf.predict(p1, p2);
    assert!(matches!(
        pf.correct(&map, &view(&header, &ranges)),
        Correction::Updated { .. }
    ));
    // After a reset (checkpoint restore) the own map continues the caller's, at low
    // confidence: a far wall this scan never saw is there at once.
    pf.reset(p2);
    let p3 = p2.compose(&Pose2::new(0.02, 0.0, 0.0));
    pf.predict(p2, p3);
    assert!(matches!(
        pf.correct(&map, &view(&header, &ranges)),
        Correction::Updated { .. }
    ));
    let far_wall = START.inverse().transform_point(6.0, 0.06);
    let (wx, wy) = cell_of(far_wall.0, far_wall.1).unwrap();
    let near = (-2..=2)
        .flat_map(|a| (-2..=2).map(move |b| (a, b)))
        .map(|(a, b)| pf.scan_map_cell(wx + a, wy + b))
        .max()
        .unwrap();
    assert_eq!(near, SEED_Q, "seeded wall at {far_wall:?}");
    // Caller mode keeps no map.
    let caller = ParticleFilter::new(
        PfConfig {
            map_source: MapSource::Caller,
            ..Default::default()
        },
        p0,
    );
    assert_eq!(caller.scan_map_cell(gx, gy), 0);
}

#[test]
fn deterministic_for_a_seed() {
    let a = run(PfConfig::default(), Some(150), (2.0, 0.002, 7));
    let b = run(PfConfig::default(), Some(150), (2.0, 0.002, 7));
    assert_eq!(a.estimates, b.estimates);
    let c = run(
        PfConfig {
            seed: 12345,
            ..Default::default()
        },
        Some(150),
        (2.0, 0.002, 7),
    );
    assert_ne!(a.estimates, c.estimates);
}

#[test]
fn reset_and_motion_model() {
    let mut pf = ParticleFilter::new(
        PfConfig {
            particles: 0,
            ..Default::default()
        },
        Pose2::IDENTITY,
    );
    assert_eq!(pf.particles().len(), 1);
    pf = ParticleFilter::new(PfConfig::default(), Pose2::IDENTITY);
    // Forward 1 m in 25 steps: the cloud's mean follows the odometry.
    let mut o = Pose2::IDENTITY;
    for _ in 0..25 {
        let n = o.compose(&Pose2::new(0.04, 0.0, 0.004));
        pf.predict(o, n);
        o = n;
    }
    let m = pf.mean();
    assert!(m.distance_to(&o) < 0.03, "{m:?} vs {o:?}");
    assert!(pf.pose_sigma_m() > 0.002);
    // Backward motion is a negative translation, not a half turn.
    let (r1, t, r2) = decompose_motion(Pose2::IDENTITY, Pose2::new(-0.05, 0.0, 0.0));
    assert_eq!((r1, t, r2), (0.0, -0.05, 0.0));
    let back = o.compose(&Pose2::new(-0.04, 0.0, 0.0));
    let before = pf.mean();
    pf.predict(o, back);
    let after = pf.mean();
    assert!((before.yaw_rad - after.yaw_rad).abs() < 0.02);
    // Reset puts every particle at the pose with equal weights.
    let p = Pose2::new(3.0, -2.0, 1.0);
    pf.reset(p);
    assert!(pf
        .particles()
        .iter()
        .all(|&(q, w)| q == p && (w - 0.01).abs() < 1e-12));
    assert!(pf.estimate().distance_to(&p) < 1e-9);
    assert_eq!(pf.entropy(), 0.0);
    pf.reset(Pose2::new(f64::NAN, 0.0, 0.0));
    assert!(pf.estimate().distance_to(&p) < 1e-9);
}

#[test]
fn resampling_is_systematic() {
    let mut pf = ParticleFilter::new(
        PfConfig {
            particles: 4,
            ..Default::default()
        },
        Pose2::IDENTITY,
    );
    pf.particles = vec![
        (Pose2::new(0.0, 0.0, 0.0), 0.5),
        (Pose2::new(1.0, 0.0, 0.0), 0.25),
        (Pose2::new(2.0, 0.0, 0.0), 0.25),
        (Pose2::new(3.0, 0.0, 0.0), 0.0),
    ];
    pf.resample();
    let xs: Vec<f64> = pf.particles().iter().map(|p| p.0.x_m).collect();
    assert_eq!(xs, vec![0.0, 0.0, 1.0, 2.0]);
    assert!(pf.particles().iter().all(|p| p.1 == 0.25));
}

#[test]
fn refinement_reaches_sub_cell_accuracy() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let logodds = true_pose_map(&mut rng);
    let map = |gx: i64, gy: i64| logodds.cell(gx, gy);
    let world = building();
    for mode in [BeamLikelihood::Density, BeamLikelihood::Distance] {
        let cfg = PfConfig {
            likelihood: mode,
            ..Default::default()
        };
        let mut errs = Vec::new();
        // Poses that see walls across both axes (along a single wall the likelihood is
        // flat, and so is any refinement).
        for truth_w in [
            Pose2::new(2.0, 6.0, 0.0),
            Pose2::new(5.0, 5.0, 2.0),
            Pose2::new(9.5, 4.0, -1.0),
        ] {
            let (header, ranges) = world.scan(truth_w, 720, &mut rng);
            let truth = START.inverse().compose(&truth_w);
            let pts = scan_points(&view(&header, &ranges), 120, cfg.endpoint_offset_m);
            let (gx, gy) = cell_of(truth.x_m, truth.y_m).unwrap();
            let field = LikelihoodField::build(&map, CellRect::point(gx, gy).expand(110), 0.5);
            let model = BeamModel::new(&cfg, &field);
            let start = Pose2::new(truth.x_m + 0.03, truth.y_m - 0.02, truth.yaw_rad + 0.01);
            let r = refine(&model, start, &pts, 5, |_| 0.0);
            assert!(model.scan_loglik(&r, &pts) >= model.scan_loglik(&start, &pts));
            errs.push((
                r.distance_to(&truth),
                normalize_angle(r.yaw_rad - truth.yaw_rad).abs(),
            ));
        }
        eprintln!("{mode:?}: {errs:?}");
        // From 0.036 m / 0.01 rad off to the likelihood's optimum, about a centimetre from
        // the truth with this map (every fifth scan of the tour at its true pose).
        let lim = if mode == BeamLikelihood::Density {
            0.025
        } else {
            0.03
        };
        assert!(
            errs.iter().all(|&(e, y)| e < lim && y < 0.01),
            "{mode:?}: {errs:?}"
        );
    }
}

#[test]
fn the_pose_graph_in_the_loop_keeps_the_tour_on_its_walls() {
    // The tour of `slam_beats_odometry` and the calibrated one, the filter alone and with
    // the agent's pose graph (scan-to-key-frame tracking and loop closure) in the loop:
    // 0.052 → 0.038, 0.043 → 0.024, 0.052 → 0.047 m RMS (the tracking is off by default:
    // on the generated evaluation worlds it made the ATE worse, see `graph::track`).
    use crate::localization::graph::{ClosureConfig, GraphConfig, LoopCloser};
    for odom in [(2.0, 0.002, 99), (1.0, 0.0, 3), (1.0, 0.0, 4)] {
        let alone = run(PfConfig::default(), None, odom);
        let mut closer = LoopCloser::new(GraphConfig::default(), ClosureConfig::default());
        closer.tracker = Some(crate::localization::graph::track::Tracker::default());
        let with = super::fixtures::run_with(
            PfConfig::default(),
            None,
            odom,
            super::fixtures::TestMap::LogOdds(Box::new(crate::mapping::LogOddsMap::new(40.0))),
            Some(closer),
        );
        let msg = format!(
            "odometry {odom:?}: filter alone rms {:.3} final {:.3}; with the graph rms {:.3} final {:.3}",
            alone.pf_rms, alone.pf_final, with.pf_rms, with.pf_final
        );
        eprintln!("{msg}");
        assert!(with.pf_rms < 0.07, "{msg}");
    }
}
