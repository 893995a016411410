use super::*;

#[test]
fn walls_are_counted_as_transitions() {
    // Two one-cell walls at x = 1.0 m and x = 2.0 m.
    let map = |gx: i64, _gy: i64| if gx == 20 || gx == 40 { 20i8 } else { -5 };
    assert_eq!(count_walls(&map, (0.5, 0.5), (2.5, 0.5)), 2);
    assert_eq!(count_walls(&map, (0.5, 0.5), (1.5, 0.5)), 1);
    assert_eq!(count_walls(&map, (0.2, 0.5), (0.9, 0.5)), 0);
}

#[test]
fn dead_reckoning_modes_follow_odometry_and_restore() {
    let mut loc = Localizer::new(
        LocalizerConfig::new(Localization::Odometry, 0),
        BTreeMap::new(),
    );
    let empty = |_: i64, _: i64| 0i8;
    let p = loc.update_own(1, Pose2::new(1.0, 0.0, 0.1), &empty, None);
    assert_eq!(p, Pose2::new(1.0, 0.0, 0.1));
    assert!(
        loc.trajectory_to_share().is_empty(),
        "odometry mode shares no trajectory"
    );
    let ck = loc.checkpoint().unwrap();
    // A restarted agent whose estimate had been corrected continues from it.
    let mut again = Localizer::new(
        LocalizerConfig::new(Localization::Dgorl, 0),
        BTreeMap::new(),
    );
    again.restore(&LocalizationCheckpoint {
        estimate: Pose2::new(2.0, 0.0, 0.1),
        ..ck
    });
    let q = again.update_own(5, Pose2::new(1.5, 0.0, 0.1), &empty, None);
    assert!((q.x_m - 2.5).abs() < 1e-9 && q.y_m.abs() < 1e-9, "{q:?}");
    assert_eq!(again.trajectory_to_share().len(), 1);
}
