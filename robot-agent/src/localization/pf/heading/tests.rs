use super::*;
use crate::localization::pf::fixtures::{building, run, view, GridWorld};
use crate::localization::pf::PfConfig;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The default configuration, switched on.
fn enabled() -> HeadingConfig {
    HeadingConfig {
        enabled: true,
        ..Default::default()
    }
}

fn deg(a: f64) -> f64 {
    a.to_degrees()
}

#[test]
fn wrap_quarter_folds_directions_modulo_ninety_degrees() {
    for (a, want) in [
        (0.0, 0.0),
        (80.0, -10.0),
        (100.0, 10.0),
        (-50.0, 40.0),
        (45.0, 45.0),
    ] {
        let got = deg(wrap_quarter(f64::to_radians(a)));
        assert!((got - want).abs() < 1e-9, "{a}° → {got}°, want {want}°");
    }
}

#[test]
fn the_walls_of_a_room_give_the_robots_heading_modulo_ninety_degrees() {
    // The test building's walls run along x and y; seen from a robot turned by `yaw`, they
    // run at −yaw (mod 90°) in the robot frame, whichever walls the scan catches.
    let world = building();
    let cfg = HeadingConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for (x, y, yaw_deg) in [
        (1.0, 1.0, 17.2),
        (5.5, 4.0, -63.0),
        (9.0, 4.2, 101.5),
        (2.5, 7.8, 0.4),
    ] {
        let p = Pose2::new(x, y, f64::to_radians(yaw_deg));
        let (h, r) = world.scan(p, 1500, &mut rng);
        let d = wall_direction(&view(&h, &r), &cfg).expect("walls in view");
        let err = deg(wrap_quarter(d.theta_rad + p.yaw_rad));
        assert!(
            err.abs() < 0.2,
            "at {p:?}: walls at {:.3}°, error {err:.3}°",
            deg(d.theta_rad)
        );
        assert!(d.sigma_rad < f64::to_radians(0.2), "{d:?}");
        assert!(d.inlier_len_m >= cfg.min_inlier_len_m, "{d:?}");
    }
}

#[test]
fn a_scan_without_straight_walls_is_no_fix() {
    let cfg = HeadingConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    // Open space: nothing within range.
    let open = GridWorld::new(30.0, 30.0);
    let (h, r) = open.scan(Pose2::new(15.0, 15.0, 0.0), 1500, &mut rng);
    assert_eq!(wall_direction(&view(&h, &r), &cfg), None);
    // Returns that scatter like clutter: alternating ranges.
    let r: Vec<f32> = (0..1500)
        .map(|i| if i % 2 == 0 { 1.0 } else { 3.0 })
        .collect();
    assert_eq!(wall_direction(&view(&h, &r), &cfg), None);
}

fn fix(theta_deg: f64) -> WallDirection {
    WallDirection {
        theta_rad: f64::to_radians(theta_deg).rem_euclid(std::f64::consts::FRAC_PI_2),
        sigma_rad: f64::to_radians(0.1),
        inlier_len_m: 4.0,
        total_len_m: 5.0,
    }
}

#[test]
fn the_reference_is_learned_then_applied_within_the_gate_only() {
    let cfg = HeadingConfig {
        enabled: true,
        learn_fixes: 3,
        ..Default::default()
    };
    let mut r = HeadingRef::default();
    let at = |yaw_deg: f64| Pose2::new(0.0, 0.0, f64::to_radians(yaw_deg));
    for _ in 1..cfg.learn_fixes {
        assert_eq!(r.take(&cfg, at(0.0), &fix(30.0)), FixUse::Learned);
    }
    let FixUse::Fixed { theta_rad, fixes } = r.take(&cfg, at(0.0), &fix(30.0)) else {
        panic!(
            "the reference should be fixed after {} fixes",
            cfg.learn_fixes
        );
    };
    assert_eq!(fixes, cfg.learn_fixes);
    assert!((deg(theta_rad) - 30.0).abs() < 1e-9);
    // The robot turned 40° and its estimate says 41°: the walls measure 1° of error.
    let FixUse::Applied {
        innovation_rad,
        sigma_rad,
        recovering: false,
        ..
    } = r.take(&cfg, at(41.0), &fix(-10.0))
    else {
        panic!("a 1° innovation is within the gate");
    };
    assert!((deg(innovation_rad) - 1.0).abs() < 1e-9);
    assert!(sigma_rad > f64::to_radians(0.3) && sigma_rad < f64::to_radians(0.33));
    // A slanted wall (25° off the grid) is not used, and walls 90° around are the same.
    assert!(matches!(
        r.take(&cfg, at(0.0), &fix(55.0)),
        FixUse::Gated { .. }
    ));
    assert!(matches!(
        r.take(&cfg, at(90.0), &fix(30.0)),
        FixUse::Applied { .. }
    ));
    assert_eq!((r.applied, r.gated), (2, 1));
    // Off: nothing is taken.
    let off = HeadingConfig::default();
    assert_eq!(
        HeadingRef::default().take(&off, at(0.0), &fix(30.0)),
        FixUse::Off
    );
}

#[test]
fn a_building_that_is_not_one_grid_switches_the_reference_off() {
    let cfg = enabled();
    let mut r = HeadingRef::default();
    let at = Pose2::new(0.0, 0.0, 0.0);
    for _ in 0..cfg.learn_fixes {
        r.take(&cfg, at, &fix(10.0));
    }
    let mut last = FixUse::Off;
    // Walls at 10°, 25°, 40°, …: two in three disagree with the reference.
    for k in 0..cfg.judge_after {
        last = r.take(&cfg, at, &fix(10.0 + 15.0 * (k % 3) as f64));
    }
    assert_eq!(
        last,
        FixUse::SwitchedOff {
            agreed: cfg.judge_after / 3,
            fixes: cfg.judge_after
        }
    );
    assert!(r.is_off() && r.reference().is_none());
    assert_eq!(r.take(&cfg, at, &fix(10.0)), FixUse::Off);
}

#[test]
fn the_heading_reference_keeps_a_biased_tour_on_its_heading() {
    // The tour of `slam_beats_odometry` (odometry twice as noisy as calibrated, a heading
    // bias of 0.002 rad/m) and the calibrated tours: the filter alone and with the walls'
    // heading reference.
    let on = PfConfig {
        heading: enabled(),
        ..Default::default()
    };
    for odom in [(2.0, 0.002, 99), (1.0, 0.0, 3), (1.0, 0.0, 4)] {
        let alone = run(PfConfig::default(), None, odom);
        let with = run(on, None, odom);
        let yaw_rms = |r: &crate::localization::pf::fixtures::RunResult| {
            let truth = crate::localization::pf::fixtures::drive(
                crate::localization::pf::fixtures::START,
                &crate::localization::pf::fixtures::TOUR,
            );
            let n = r.estimates.len() as f64;
            let se: f64 = r
                .estimates
                .iter()
                .zip(&truth)
                .map(|(e, t)| {
                    let want = crate::localization::pf::fixtures::START
                        .inverse()
                        .compose(t);
                    ipc_types::frames::normalize_angle(e.yaw_rad - want.yaw_rad).powi(2)
                })
                .sum();
            (se / n).sqrt().to_degrees()
        };
        let msg = format!(
            "odometry {odom:?}: alone rms {:.3} m, yaw {:.3}°; with the reference rms {:.3} m, yaw {:.3}°",
            alone.pf_rms,
            yaw_rms(&alone),
            with.pf_rms,
            yaw_rms(&with)
        );
        eprintln!("{msg}");
        assert!(with.pf_rms < 0.07, "{msg}");
        assert!(yaw_rms(&with) < yaw_rms(&alone), "{msg}");
    }
}

#[test]
fn no_reference_is_learned_after_the_robot_has_moved() {
    let cfg = enabled();
    let mut r = HeadingRef::default();
    r.on_motion(0.1, f64::to_radians(20.0));
    assert_eq!(
        r.window_closed(&cfg),
        None,
        "still inside the learning window"
    );
    r.on_motion(0.1, f64::to_radians(20.0));
    assert_eq!(r.window_closed(&cfg), Some(FixUse::NotLearned));
    assert_eq!(r.window_closed(&cfg), None, "given up once");
    assert!(r.is_off());
    assert_eq!(
        r.take(&cfg, Pose2::new(0.0, 0.0, 0.0), &fix(10.0)),
        FixUse::Off
    );
    // Learned in time, the window no longer matters.
    let mut r = HeadingRef::default();
    assert!(matches!(
        r.take(&cfg, Pose2::new(0.0, 0.0, 0.0), &fix(10.0)),
        FixUse::Fixed { .. }
    ));
    r.on_motion(5.0, 3.0);
    assert_eq!(r.window_closed(&cfg), None);
    assert!(r.reference().is_some());
}

#[test]
fn an_estimate_that_the_walls_agree_is_off_is_pulled_back() {
    let cfg = enabled();
    let mut r = HeadingRef::default();
    let at = |yaw_deg: f64| Pose2::new(0.0, 0.0, f64::to_radians(yaw_deg));
    r.take(&cfg, at(0.0), &fix(0.0));
    // The estimate is 2.5° off; the walls say so scan after scan (±0.2°).
    let mut uses = Vec::new();
    for k in 0..8 {
        let noise = [0.1, -0.2, 0.0, 0.2, -0.1, 0.1, 0.0, -0.1][k];
        uses.push(r.take(&cfg, at(2.5 + noise), &fix(0.0)));
    }
    for u in &uses[..cfg.persist_fixes] {
        assert!(matches!(u, FixUse::Gated { .. }), "{u:?}");
    }
    assert!(
        matches!(
            uses[cfg.persist_fixes],
            FixUse::Applied {
                recovering: true,
                recovery_started: true,
                ..
            }
        ),
        "{:?}",
        uses[cfg.persist_fixes]
    );
    assert!(matches!(
        uses[cfg.persist_fixes + 1],
        FixUse::Applied {
            recovering: true,
            recovery_started: false,
            ..
        }
    ));
    assert_eq!(r.recovered, 3);
    // Scattered outliers (a slanted wall now and then) never agree with each other.
    let mut r = HeadingRef::default();
    r.take(&cfg, at(0.0), &fix(0.0));
    for k in 0..12 {
        let off = if k % 2 == 0 { 4.0 } else { -3.0 };
        assert!(matches!(
            r.take(&cfg, at(0.0), &fix(off)),
            FixUse::Gated { .. }
        ));
    }
}

#[test]
fn a_checkpointed_reference_is_continued_after_a_restart() {
    let cfg = enabled();
    let mut r = HeadingRef::default();
    assert!(matches!(
        r.take(&cfg, Pose2::new(0.0, 0.0, 0.0), &fix(10.0)),
        FixUse::Fixed { .. }
    ));
    r.on_motion(5.0, 3.0);
    assert!(matches!(
        r.take(&cfg, Pose2::new(0.0, 0.0, 0.0), &fix(10.5)),
        FixUse::Applied { .. }
    ));
    let state = r.state();
    // A restarted agent's fresh reference takes the state: the same reference, window
    // and judgement, so it does not learn again where the robot is now.
    let mut again = HeadingRef::default();
    assert!(again.restore(&state));
    assert_eq!(again.state(), state);
    assert_eq!(again.reference(), r.reference());
    assert_eq!(again.window_closed(&cfg), None);
    assert!(matches!(
        again.take(&cfg, Pose2::new(0.0, 0.0, 0.0), &fix(9.5)),
        FixUse::Applied { .. }
    ));
    // A reference given up before the restart stays given up.
    let mut gave_up = HeadingRef::default();
    gave_up.on_motion(1.0, 0.0);
    assert_eq!(gave_up.window_closed(&cfg), Some(FixUse::NotLearned));
    let mut again = HeadingRef::default();
    assert!(again.restore(&gave_up.state()));
    assert!(again.is_off());
    assert_eq!(
        again.take(&cfg, Pose2::new(0.0, 0.0, 0.0), &fix(10.0)),
        FixUse::Off
    );
}

#[test]
fn an_invalid_checkpointed_state_is_refused() {
    let good = HeadingState {
        reference: Some(0.2),
        judged: 10,
        agreed: 9,
        ..Default::default()
    };
    for bad in [
        HeadingState {
            reference: Some(f64::NAN),
            ..good
        },
        HeadingState {
            reference: Some(2.0),
            ..good
        },
        HeadingState {
            reference: Some(-0.1),
            ..good
        },
        HeadingState {
            moved_m: f64::INFINITY,
            ..good
        },
        HeadingState { agreed: 11, ..good },
    ] {
        let mut r = HeadingRef::default();
        assert!(!r.restore(&bad), "{bad:?} should be refused");
        assert_eq!(r, HeadingRef::default(), "a refused state changes nothing");
    }
    assert!(HeadingRef::default().restore(&good));
}
