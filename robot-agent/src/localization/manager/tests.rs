use super::frames::{is_quiet, next_interval, wants_search, Settled};
use super::*;
use crate::mapping::TeamMap;
use ipc_types::envelope::FrameEstimate;

/// The filter's scan map covers the world the agent is told about: a robot starting at
/// one wall of a 40 m building can drive 38 m from its start (it used to be 64 m whatever
/// the world, so such a robot drove off the filter's map).
#[test]
fn the_filters_scan_map_grows_with_the_world() {
    let loc = |extent_m: f64| {
        let mut cfg = LocalizerConfig::new(Localization::Seal, 0).for_world_extent(extent_m);
        cfg.mapping = Mapping::Gp;
        Localizer::new(cfg, BTreeMap::new())
    };
    let side = |extent_m: f64| {
        loc(extent_m)
            .pf
            .as_ref()
            .and_then(|p| p.scan_map_extent_m())
    };
    assert_eq!(side(42.4), Some(64.0), "small worlds keep the default map");
    assert!(side(84.0).is_some_and(|s| s >= 84.0), "{:?}", side(84.0));
    assert_eq!(side(f64::NAN), Some(64.0));
}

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

/// A restarted seal agent continues with the heading reference it had learned (its own
/// frame is the same), not one learned again at the restored estimate.
#[test]
fn the_heading_reference_survives_a_checkpoint_restore() {
    let seal = || {
        let mut cfg = LocalizerConfig::new(Localization::Seal, 0);
        cfg.mapping = Mapping::Gp;
        Localizer::new(cfg, BTreeMap::new())
    };
    let empty = |_: i64, _: i64| 0i8;
    let learned = crate::localization::pf::heading::HeadingState {
        reference: Some(0.25),
        judged: 12,
        agreed: 11,
        moved_m: 3.0,
        turned_rad: 2.0,
        ..Default::default()
    };
    let mut loc = seal();
    assert!(loc.pf.as_mut().unwrap().restore_heading(&learned));
    loc.update_own(1, Pose2::new(1.0, 0.0, 0.1), &empty, None);
    let ck = loc.checkpoint().unwrap();
    assert_eq!(ck.heading, Some(learned));
    let reference = |l: &Localizer| l.pf.as_ref().unwrap().heading().reference();
    let mut again = seal();
    again.restore(&ck);
    again.update_own(9, Pose2::new(1.5, 0.0, 0.1), &empty, None);
    assert_eq!(reference(&again), Some(0.25));
    // A checkpoint without one (an older agent's) learns again.
    let mut older = seal();
    older.restore(&LocalizationCheckpoint {
        heading: None,
        ..ck.clone()
    });
    older.update_own(9, Pose2::new(1.5, 0.0, 0.1), &empty, None);
    assert_eq!(reference(&older), None);
    assert!(!older.pf.as_ref().unwrap().heading().is_off());
}

const T_TRUE: Pose2 = Pose2 {
    x_m: 1.0,
    y_m: -2.0,
    yaw_rad: 0.4,
};
const WALLS_BETWEEN: f64 = 2.0;

/// Fills neighbour 1 with edges measured through `WALLS_BETWEEN` walls the edges do not
/// carry, and solves its DGORL with a walls closure that knows them (as seal's is).
fn filled_peer(loc: &mut Localizer) {
    filled_peer_id(loc, 1);
}

/// [`filled_peer`] for neighbour `id`.
fn filled_peer_id(loc: &mut Localizer, id: u32) {
    let model = loc.model;
    let p = loc.peer(id);
    for k in 0..120u64 {
        let s = k as f64 * 0.1;
        let own = Pose2::new(s.cos() * 3.0, s.sin() * 2.0, s);
        let peer = Pose2::new(4.0 - 0.05 * k as f64, 1.0 + (0.3 * s).sin(), 0.0);
        let q = T_TRUE.transform_point(peer.x_m, peer.y_m);
        let d = (own.x_m - q.0).hypot(own.y_m - q.1);
        assert!(p.dgorl.add_edge(super::super::dgorl::RangeEdge {
            tick: k,
            own,
            peer,
            rssi_dbm: model.expected_rssi(d, WALLS_BETWEEN),
            walls: 0.0,
        }));
    }
    assert!(p.dgorl.solve(&[T_TRUE], Some(&walls_between)) > 0);
    let best = p.dgorl.best().unwrap().transform;
    assert!(best.distance_to(&T_TRUE) < 0.05, "{best:?}");
}

/// The walls between any two points: `WALLS_BETWEEN` (what the own map counts).
fn walls_between(_: (f64, f64), _: (f64, f64)) -> f64 {
    WALLS_BETWEEN
}

/// A seal localizer with neighbour 1 filled ([`filled_peer`]).
fn gated_localizer(cfg: &LocalizerConfig) -> Localizer {
    let mut loc = Localizer::new(cfg.clone(), BTreeMap::new());
    filled_peer(&mut loc);
    loc
}

fn gate_of(cfg: &LocalizerConfig) -> super::gate::MatchGate<'_> {
    super::gate::MatchGate {
        cfg,
        peer: 1,
        walls: &walls_between,
    }
}

fn match_at(t: Pose2, inliers: f64) -> MatchResult {
    MatchResult {
        transform: t,
        score: inliers,
        overlap: 300,
        inlier_fraction: inliers,
        evaluated: 1,
    }
}

/// What the two-readings gate makes of a match at `t` with `inliers` from the window of
/// the best hypothesis, with no frame yet.
fn gate_outcome(t: Pose2, inliers: f64) -> (Option<FrameState>, LocalizerStats) {
    gate_outcome_with(
        LocalizerConfig::new(Localization::Seal, 0).with_two_readings_gate(),
        t,
        inliers,
    )
}

fn gate_outcome_with(
    cfg: LocalizerConfig,
    t: Pose2,
    inliers: f64,
) -> (Option<FrameState>, LocalizerStats) {
    let mut loc = gated_localizer(&cfg);
    let gate = gate_of(&cfg);
    let mut stats = LocalizerStats::default();
    let frame = gate.accept(&mut stats, loc.peer(1), Some(0), match_at(t, inliers), None);
    (frame, stats)
}

#[test]
fn a_map_supported_frame_the_radio_keeps_ruling_out_loses_its_support() {
    let cfg = LocalizerConfig::new(Localization::Seal, 0).with_two_readings_gate();
    let mut loc = gated_localizer(&cfg);
    let gate = gate_of(&cfg);
    let wrong = Pose2::new(-1.0, -1.0, 0.0);
    let mut frame = Some(FrameState {
        transform: wrong,
        confidence: 0.9,
        sigma_m: 0.05,
        map_supported: true,
        used: true,
    });
    let mut stats = LocalizerStats::default();
    // A correct re-match in between resets the count: one veto is not enough.
    frame = gate.accept(&mut stats, loc.peer(1), None, match_at(wrong, 0.95), frame);
    let right = gate.accept(&mut stats, loc.peer(1), None, match_at(T_TRUE, 0.95), frame);
    assert!(right.is_some_and(|f| f.map_supported && f.transform == T_TRUE));
    for k in 1..cfg.radio_vetoes_to_drop {
        frame = gate.accept(&mut stats, loc.peer(1), None, match_at(wrong, 0.95), frame);
        assert!(frame.is_some_and(|f| f.map_supported && f.used), "veto {k}");
    }
    assert_eq!(stats.frames_dropped_by_rssi, 0);
    frame = gate.accept(&mut stats, loc.peer(1), None, match_at(wrong, 0.95), frame);
    let f = frame.expect("a frame");
    assert!(!f.map_supported && !f.used, "{f:?}");
    assert_eq!(stats.frames_dropped_by_rssi, 1);
    assert_eq!(
        stats.matches_rejected_by_rssi,
        1 + cfg.radio_vetoes_to_drop as u64
    );
}

#[test]
fn a_correct_match_through_walls_is_accepted() {
    // The hypotheses were scored with the walls; the match is scored like the best
    // hypothesis' transform, not without walls against a cost with them.
    let (frame, stats) = gate_outcome(T_TRUE, 0.9);
    let f = frame.expect("a frame");
    assert!(f.map_supported && f.used, "{f:?}");
    assert_eq!(
        (stats.matches_accepted, stats.matches_rejected_by_rssi),
        (1, 0)
    );
}

#[test]
fn a_look_alike_place_is_refused() {
    // Few inliers: refused whatever the radio says.
    let (frame, stats) = gate_outcome(T_TRUE, 0.7);
    assert!(frame.is_none(), "{frame:?}");
    assert_eq!(
        (stats.matches_accepted, stats.matches_rejected_by_rssi),
        (0, 0)
    );
    // Many inliers 2.2 m and 23° away from where the radio puts the neighbour (nearer to
    // the own path than the RSSI allows under either reading): refused and counted.
    let (frame, stats) = gate_outcome(Pose2::new(-1.0, -1.0, 0.0), 0.95);
    assert!(frame.is_none(), "{frame:?}");
    assert_eq!(
        (stats.matches_accepted, stats.matches_rejected_by_rssi),
        (0, 1)
    );
}

#[test]
fn the_default_gate_reads_the_match_without_the_walls_the_hypotheses_had() {
    // The default's known flaw (see `gate::MatchGate`): the correct match between robots
    // with walls between them is scored without walls against a cost with them.
    let (frame, stats) =
        gate_outcome_with(LocalizerConfig::new(Localization::Seal, 0), T_TRUE, 0.9);
    assert!(frame.is_none(), "{frame:?}");
    assert_eq!(
        (stats.matches_accepted, stats.matches_rejected_by_rssi),
        (0, 1)
    );
}

#[test]
fn large_teams_get_the_two_readings_gate_unless_forced() {
    let base = LocalizerConfig::new(Localization::Seal, 0);
    let gate = |c: &LocalizerConfig| {
        (
            c.radio_two_readings,
            c.match_min_inliers,
            c.radio_vetoes_to_drop,
        )
    };
    let off = gate(&base);
    let on = gate(&base.clone().with_two_readings_gate());
    assert_ne!(off, on);
    let team = |n: usize, forced: Option<bool>| gate(&base.clone().with_gate_for_team(n, forced));
    assert_eq!(team(3, None), off);
    assert_eq!(team(TWO_READINGS_MIN_ROBOTS - 1, None), off);
    assert_eq!(team(TWO_READINGS_MIN_ROBOTS, None), on);
    assert_eq!(team(12, None), on);
    assert_eq!(team(12, Some(false)), off);
    assert_eq!(team(3, Some(true)), on);
    // Forcing it off restores the defaults after it was on.
    let back = base
        .with_two_readings_gate()
        .with_gate_for_team(12, Some(false));
    assert_eq!(gate(&back), off);
}

/// The ticks at which neighbour 1's frame is solved over `ticks` ticks of
/// [`Localizer::update_frames`], with neighbours 2–4 present (a large team) or not.
fn solve_ticks_of_peer_1(large: bool, ticks: u64) -> (Vec<u64>, LocalizerStats) {
    // The quiet schedule alone: solves with unchanged inputs are not skipped here.
    let cfg = LocalizerConfig {
        skip_unchanged: false,
        ..LocalizerConfig::new(Localization::Dgorl, 0)
    };
    let mut loc = Localizer::new(cfg, BTreeMap::new());
    filled_peer(&mut loc);
    if large {
        for id in 2..=4 {
            loc.peer(id);
        }
    }
    let mut team = TeamMap::new(crate::mapping::LogOddsMap::new(20.0));
    let mut at = Vec::new();
    for tick in 0..ticks {
        let before = loc.peers[&1].next_solve;
        loc.update_frames(tick, &mut team);
        if loc.peers[&1].next_solve != before && before.is_some() {
            at.push(tick);
        }
    }
    (at, loc.stats())
}

#[test]
fn a_quiet_frame_in_a_large_team_is_solved_less_often_and_mostly_tracked() {
    // Nothing new arrives: every solve of neighbour 1 leaves its best hypothesis in place.
    let (small, small_stats) = solve_ticks_of_peer_1(false, 400);
    let gaps = |t: &[u64]| t.windows(2).map(|w| w[1] - w[0]).collect::<Vec<_>>();
    assert!(gaps(&small).iter().all(|&g| g == 25), "{small:?}");
    assert_eq!(small_stats.tracked_solves, 0, "small teams always search");
    let (large, large_stats) = solve_ticks_of_peer_1(true, 400);
    let g = gaps(&large);
    assert_eq!(&g[..3], &[25, 50, 100], "{large:?}");
    assert!(large.len() < small.len() / 2, "{large:?} vs {small:?}");
    // Neighbours 2–4 have no edges (never quiet): every tracked solve is neighbour 1's,
    // and one in `search_every` of its solves still searches.
    assert!(large_stats.tracked_solves >= 2, "{large_stats:?}");
}

#[test]
fn a_solve_with_nothing_new_is_skipped_in_a_large_team_until_an_edge_arrives() {
    let cfg = LocalizerConfig {
        budget_min_neighbours: 4,
        ..LocalizerConfig::new(Localization::Dgorl, 0)
    };
    let mut loc = Localizer::new(cfg.clone(), BTreeMap::new());
    filled_peer(&mut loc);
    for id in 2..=4 {
        loc.peer(id);
    }
    let mut team = TeamMap::new(crate::mapping::LogOddsMap::new(20.0));
    for tick in 0..200 {
        loc.update_frames(tick, &mut team);
    }
    // Neighbours 2–4 have no edges and neighbour 1 no new ones: once neighbour 1's frame
    // (a start of its own solve) has settled, every due solve reads what the last one read.
    let settled = loc.stats();
    assert!(settled.solves_unchanged >= 4, "{settled:?}");
    for tick in 200..400 {
        loc.update_frames(tick, &mut team);
    }
    let st = loc.stats();
    assert_eq!(st.solves, settled.solves, "{st:?}");
    assert!(st.solves_unchanged > settled.solves_unchanged, "{st:?}");
    // A new edge is something to solve for.
    loc.peers.get_mut(&1).unwrap().new_edges = 1;
    for tick in 400..600 {
        loc.update_frames(tick, &mut team);
    }
    assert_eq!(loc.stats().solves, st.solves + 1, "{:?}", loc.stats());
    // In a small team (neighbour 1 alone) nothing is skipped.
    let mut small = Localizer::new(cfg, BTreeMap::new());
    filled_peer(&mut small);
    for tick in 0..200 {
        small.update_frames(tick, &mut team);
    }
    assert_eq!(small.stats().solves_unchanged, 0);
    assert_eq!(small.stats().solves, 8);
}

/// Matches tried and wide matches deferred over 200 ticks of a seal team of five whose
/// four neighbours have DGORL hypotheses (no map support) and maps of their own.
fn wide_matches_over_200_ticks(period: u64) -> LocalizerStats {
    budgets_over_200_ticks(period, 0)
}

/// [`wide_matches_over_200_ticks`] with a search budget too.
fn budgets_over_200_ticks(period: u64, search_period: u64) -> LocalizerStats {
    let cfg = LocalizerConfig {
        skip_unchanged: false,
        wide_match_period_ticks: period,
        search_period_ticks: search_period,
        budget_min_neighbours: 4,
        ..LocalizerConfig::new(Localization::Seal, 0)
    };
    let mut loc = Localizer::new(cfg, BTreeMap::new());
    let mut team = TeamMap::new(crate::mapping::LogOddsMap::new(20.0));
    for id in 1..=4 {
        filled_peer_id(&mut loc, id);
        let tile = ipc_types::tiles::Tile {
            tx: 0,
            ty: 0,
            version: 1,
            encoding: ipc_types::tiles::TileEncoding::LogOddsI8 as u8,
            data: vec![100u8; ipc_types::tiles::TILE_AREA],
        };
        assert!(team.insert_neighbour_tile(id, &tile));
    }
    for tick in 0..200 {
        loc.update_frames(tick, &mut team);
    }
    loc.stats()
}

#[test]
fn wide_map_matches_are_budgeted_in_a_large_team() {
    assert_eq!(
        LocalizerConfig::new(Localization::Seal, 0).budget_min_neighbours,
        24,
        "teams under 25 are not budgeted"
    );
    let free = wide_matches_over_200_ticks(0);
    assert_eq!(free.wide_matches_deferred, 0);
    let budgeted = wide_matches_over_200_ticks(10);
    assert!(budgeted.wide_matches_deferred > 0, "{budgeted:?}");
    assert_eq!(budgeted.solves, free.solves, "every solve still runs");
    assert!(
        budgeted.matches_tried < free.matches_tried,
        "{budgeted:?} vs {free:?}"
    );
    // At most one wide match (up to three windows) per 10 ticks.
    assert!(budgeted.matches_tried <= 3 * (200 / 10 + 1), "{budgeted:?}");
}

#[test]
fn dgorl_searches_are_budgeted_in_a_large_team_once_a_neighbour_has_hypotheses() {
    let free = budgets_over_200_ticks(0, 0);
    assert_eq!(free.searches_deferred, 0);
    let budgeted = budgets_over_200_ticks(0, 50);
    assert!(budgeted.searches_deferred > 0, "{budgeted:?}");
    assert_eq!(budgeted.solves, free.solves, "{budgeted:?} vs {free:?}");
    assert!(
        budgeted.searches < free.searches,
        "{budgeted:?} vs {free:?}"
    );
    // The neighbours' first searches (they have no hypotheses yet) run; after that at
    // most one per 50 ticks.
    assert!(budgeted.searches <= 4 + 200 / 50 + 1, "{budgeted:?}");
}

#[test]
fn solve_inputs_change_with_the_neighbours_map_the_starts_and_the_own_map() {
    use super::frames::SolveInputs;
    let mut store = ipc_types::tiles::TileStore::default();
    store.tiles.insert((0, 0), (3, Vec::new()));
    let t = [Pose2::new(1.0, 0.0, 0.0)];
    let a = SolveInputs::of(Some(&store), 1000, &t);
    assert!(a.unchanged(&SolveInputs::of(Some(&store), 1049, &t), 0.05));
    assert!(!a.unchanged(&SolveInputs::of(Some(&store), 1050, &t), 0.05));
    assert!(!a.unchanged(&SolveInputs::of(Some(&store), 1000, &[]), 0.05));
    assert!(!a.unchanged(&SolveInputs::of(None, 1000, &t), 0.05));
    store.tiles.insert((0, 0), (4, Vec::new()));
    assert!(!a.unchanged(&SolveInputs::of(Some(&store), 1000, &t), 0.05));
}

#[test]
fn a_frame_is_quiet_only_while_unsupported_and_in_place() {
    let cfg = LocalizerConfig::new(Localization::Seal, 0);
    let frame = |map_supported| {
        Some(FrameState {
            transform: T_TRUE,
            confidence: 0.5,
            sigma_m: 0.5,
            map_supported,
            used: false,
        })
    };
    let near = Pose2::new(T_TRUE.x_m + 0.5 * cfg.stable_m, T_TRUE.y_m, T_TRUE.yaw_rad);
    let far = Pose2::new(T_TRUE.x_m + 2.0 * cfg.stable_m, T_TRUE.y_m, T_TRUE.yaw_rad);
    assert!(is_quiet(&cfg, Some(T_TRUE), Some(near), frame(false)));
    assert!(!is_quiet(&cfg, Some(T_TRUE), Some(far), frame(false)));
    assert!(!is_quiet(&cfg, Some(T_TRUE), Some(near), frame(true)));
    assert!(!is_quiet(&cfg, None, Some(near), frame(false)));
    assert!(!is_quiet(&cfg, Some(T_TRUE), Some(near), None));
    // The interval: doubled up to the caps in large teams, the base period otherwise.
    let base = cfg.solve_period_ticks;
    let quiet_cap = base * cfg.max_quiet_backoff;
    assert_eq!(next_interval(&cfg, true, 0, Settled::Quiet), base);
    assert_eq!(next_interval(&cfg, true, base, Settled::Quiet), 2 * base);
    assert_eq!(
        next_interval(&cfg, true, quiet_cap, Settled::Quiet),
        quiet_cap
    );
    assert_eq!(
        next_interval(&cfg, true, quiet_cap, Settled::Supported),
        2 * quiet_cap
    );
    assert_eq!(next_interval(&cfg, true, quiet_cap, Settled::Moved), base);
    assert_eq!(next_interval(&cfg, false, base, Settled::Quiet), base);
}

fn supported(t: Pose2, confidence: f64) -> Option<FrameState> {
    Some(FrameState {
        transform: t,
        confidence,
        sigma_m: 0.05,
        map_supported: true,
        used: true,
    })
}

fn shared(robot: u32, t: Pose2, confidence: f32, map_supported: bool) -> FrameEstimate {
    FrameEstimate {
        robot,
        transform: t,
        confidence,
        map_supported,
    }
}

#[test]
fn a_frame_is_relayed_only_through_two_map_supported_frames() {
    let mut loc = Localizer::new(LocalizerConfig::new(Localization::Seal, 0), BTreeMap::new());
    let t_0k = Pose2::new(2.0, 1.0, 0.3);
    let t_kj = Pose2::new(-1.0, 0.5, -0.2);
    loc.peer(2).frame = supported(t_0k, 0.9);
    loc.peer(2).frames_of_peer = vec![shared(1, t_kj, 0.9, true)];
    loc.peer(1);
    let (t, c, via) = loc.relayed_frame(1).expect("a relay through 2");
    assert_eq!((t, via), (t_0k.compose(&t_kj), 2));
    assert!((c - 0.81).abs() < 1e-6, "{c}");
    // The more confident of two relays wins.
    loc.peer(3).frame = supported(Pose2::IDENTITY, 0.95);
    loc.peer(3).frames_of_peer = vec![shared(1, t_kj, 0.95, true)];
    assert_eq!(loc.relayed_frame(1).map(|r| r.2), Some(3));
    // k's frame of j must be map-supported, and ours of k too (a relay never is).
    loc.peer(3).frames_of_peer = vec![shared(1, t_kj, 0.95, false)];
    assert_eq!(loc.relayed_frame(1).map(|r| r.2), Some(2));
    loc.peer(2).frame.as_mut().unwrap().map_supported = false;
    assert_eq!(loc.relayed_frame(1), None);
    // Too little confidence in the chain.
    loc.peer(2).frame = supported(t_0k, 0.9);
    loc.peer(2).frames_of_peer = vec![shared(1, t_kj, 0.5, true)];
    assert_eq!(loc.relayed_frame(1), None);
}

#[test]
fn relayed_frames_are_not_shared_on() {
    let mut loc = Localizer::new(LocalizerConfig::new(Localization::Seal, 0), BTreeMap::new());
    loc.peer(1).frame = supported(Pose2::new(1.0, 0.0, 0.0), 0.9);
    loc.peer(2).frame = Some(FrameState {
        map_supported: false,
        ..supported(Pose2::new(2.0, 0.0, 0.0), 0.8).unwrap()
    });
    loc.peer(2).relayed_via = Some(1);
    let shared = loc.frames_to_share();
    assert_eq!(shared.len(), 1, "{shared:?}");
    assert_eq!((shared[0].robot, shared[0].map_supported), (1, true));
}

#[test]
fn large_teams_search_by_need() {
    let cfg = LocalizerConfig::new(Localization::Seal, 0);
    let due = cfg.search_every - 1;
    // (large, supported, quiet, solves since the last search) → searches?
    let cases = [
        ((false, false, false, 0), true),
        ((false, false, true, 0), true),
        ((false, true, false, 0), false),
        ((false, true, false, due), true),
        ((true, false, false, 0), true),
        ((true, false, true, 0), false),
        ((true, false, true, due), true),
        ((true, true, false, 0), false),
        ((true, true, false, due), false),
    ];
    for ((large, supported, quiet, since), want) in cases {
        let got = wants_search(&cfg, large, supported, quiet, since);
        assert_eq!(
            got, want,
            "large {large} supported {supported} quiet {quiet} since {since}"
        );
    }
    let small_like = LocalizerConfig {
        track_supported_in_large_teams: false,
        max_quiet_backoff: 1,
        ..cfg
    };
    assert!(wants_search(&small_like, true, true, false, due));
    assert!(wants_search(&small_like, true, false, true, 0));
}

#[test]
fn a_frame_every_teammate_contradicts_is_distrusted_until_a_solve_lands_elsewhere() {
    let mut loc = Localizer::new(LocalizerConfig::new(Localization::Seal, 0), BTreeMap::new());
    // True frames of robots 1, 2, 3; ours of 1 is 8 m off, 2 and 3 place 1 right.
    let t = [
        Pose2::new(4.0, 1.0, 0.3),
        Pose2::new(-2.0, 5.0, -1.2),
        Pose2::new(7.0, -3.0, 2.5),
    ];
    let wrong = Pose2::new(12.0, 1.0, 0.3);
    loc.peer(1).frame = supported(wrong, 0.9);
    loc.peer(1).traj.insert(10, Pose2::new(1.0, 2.0, 0.0));
    for k in [2u32, 3] {
        let tk = t[k as usize - 1];
        loc.peer(k).frame = supported(tk, 0.9);
        loc.peer(k).traj.insert(10, Pose2::new(0.0, 0.0, 0.0));
        loc.peer(k).frames_of_peer = vec![shared(1, tk.inverse().compose(&t[0]), 0.9, true)];
    }
    let ops = loc.check_frames();
    let on_1 = super::consistency::tally(&ops)
        .into_iter()
        .find(|x| x.0 == 1);
    assert_eq!(on_1, Some((1, 0, 2)));
    assert_eq!(loc.stats().frames_contradicted, 1);
    assert!(loc.distrust_frame(1, 20, (0, 2)));
    assert_eq!(loc.used_frame(1), None, "the map comes off the team map");
    // The decision log gets the frame distrusted, with the opinions that decided it.
    let events = loc.take_frame_events();
    assert_eq!(events.len(), 1, "{events:?}");
    let e = events[0];
    assert_eq!(
        (e.tick, e.peer, e.agree, e.disagree),
        (20, 1, Some(0), Some(2))
    );
    assert_eq!(e.decision, super::consistency::FrameDecision::Distrusted);
    assert!(Pose2::new(e.x_m, e.y_m, e.yaw_rad).distance_to(&wrong) < 1e-12);
    assert!(loc.take_frame_events().is_empty());
    let json = serde_json::to_value(crate::brain::BrainEvent::Frame(e)).unwrap();
    assert_eq!(json["event"], "frame");
    assert_eq!(json["decision"], "distrusted");
    assert!(
        !loc.distrust_frame(1, 21, (0, 2)),
        "nothing used is left to distrust"
    );
    // A solve that lands near the distrusted frame stays unused …
    let near = Pose2::new(12.5, 1.2, 0.31);
    let kept = super::consistency::keep_distrust(loc.peer(1), supported(near, 0.9));
    assert!(kept.is_some_and(|f| !f.used && !f.map_supported));
    // … the first one elsewhere is used and clears the distrust.
    let kept = super::consistency::keep_distrust(loc.peer(1), supported(t[0], 0.9));
    assert!(kept.is_some_and(|f| f.used));
    assert!(loc.peer(1).distrusted.is_none());
    assert_eq!(loc.stats().frames_distrusted, 1);
    // While distrusted, the teammates' placement is what a solve matches against; taken
    // through a teammate (no match of our own yet), it is used but keeps the distrust.
    loc.peer(1).frame = supported(wrong, 0.9);
    assert!(loc.distrust_frame(1, 25, (0, 2)));
    let relay = loc.relayed_frame(1).map(|r| r.0);
    assert!(
        relay.is_some_and(|r| r.distance_to(&t[0]) < 1e-9),
        "{relay:?}"
    );
    loc.peer(1).relayed_via = Some(2);
    let mut through = supported(t[0], 0.9);
    if let Some(f) = through.as_mut() {
        f.map_supported = false;
    }
    let kept = super::consistency::keep_distrust(loc.peer(1), through);
    assert!(kept.is_some_and(|f| f.used));
    assert!(loc.peer(1).distrusted.is_some(), "a relayed frame keeps it");
    loc.peer(1).relayed_via = None;
    let kept = super::consistency::keep_distrust(loc.peer(1), supported(t[0], 0.9));
    assert!(kept.is_some_and(|f| f.used && f.map_supported));
    assert!(
        loc.peer(1).distrusted.is_none(),
        "our own match there clears it"
    );
    // A distrust lasts DISTRUST_SOLVES solves near it; the next one is used again.
    loc.peer(1).frame = supported(wrong, 0.9);
    assert!(loc.distrust_frame(1, 30, (0, 2)));
    assert_eq!(loc.stats().frames_distrusted, 3);
    for _ in 0..super::consistency::DISTRUST_SOLVES {
        let kept = super::consistency::keep_distrust(loc.peer(1), supported(wrong, 0.9));
        assert!(kept.is_some_and(|f| !f.used));
    }
    let kept = super::consistency::keep_distrust(loc.peer(1), supported(wrong, 0.9));
    assert!(kept.is_some_and(|f| f.used));
}
