//! Brain tests of the end of exploration: done and resumed, frontiers that never clear,
//! holding for a teammate (helpers from [`super::tests`]).
use super::tests::{corridor, header, nf_config, view};
use super::*;
use ipc_types::config::Strategy;

/// A nearest-frontier brain (live layer off) that has looked around, in the test corridor
/// with its west end walled off and its east end `east_open` cells open (0: closed).
fn corridor_brain(east_open: i64) -> Brain {
    let mut brain = Brain::new(BrainConfig {
        live: LiveConfig {
            enabled: false,
            ..LiveConfig::default()
        },
        ..nf_config()
    });
    walled_corridor(&mut brain, east_open);
    brain.spun_rad = std::f64::consts::TAU;
    brain
}

/// The test corridor with its west end walled off.
fn walled_corridor(brain: &mut Brain, east_open: i64) {
    corridor(brain, east_open);
    for gy in -12i64..=12 {
        brain.map_mut().own_mut().set_cell(-40, gy, 60);
    }
}

#[test]
fn a_done_robot_resumes_only_when_two_rechecks_in_a_row_find_the_goal() {
    let h = header();
    let none = vec![f32::INFINITY; h.beams as usize];
    let me = Pose2::new(0.3, 0.0, 0.0);
    // A closed corridor: nothing to explore.
    let mut brain = corridor_brain(0);
    let d = brain.decide(0, me, view(&h, &none).as_ref(), &[]);
    assert!(d.done, "{d:?}");
    // The east end opens (a neighbour's map, say).
    walled_corridor(&mut brain, 20);
    let period = brain.config().replan_period_ticks as u64;
    let mut resumed_at = None;
    let mut pending = 0;
    for tick in 1..=3 * period {
        let d = brain.decide(tick, me, view(&h, &none).as_ref(), &[]);
        pending += brain
            .take_events()
            .iter()
            .filter(|e| {
                matches!(
                    e,
                    BrainEvent::Drop {
                        reason: DropReason::ResumePending,
                        ..
                    }
                )
            })
            .count();
        if !d.done {
            resumed_at = Some(tick);
            break;
        }
    }
    assert_eq!(pending, 1, "one re-check waits for its confirmation");
    assert_eq!(
        resumed_at,
        Some(2 * period),
        "resumed at the second re-check"
    );
}

#[test]
fn a_frontier_in_plain_view_that_never_clears_is_dropped_between_replans() {
    // The corridor's east end (x = 2.0 m) is open onto unknown cells that never clear (no
    // scan is integrated): the robot stands 0.5 m before it, facing it. Looks are counted
    // on the ticks between replans too, so the cells are unobservable after three looks
    // `min_interval_ticks` apart — before the next periodic replan.
    let h = header();
    let none = vec![f32::INFINITY; h.beams as usize];
    let me = Pose2::new(1.5, 0.0, 0.0);
    let mut brain = Brain::new(BrainConfig {
        live: LiveConfig {
            enabled: false,
            ..LiveConfig::default()
        },
        ..nf_config()
    });
    corridor(&mut brain, 20);
    brain.spun_rad = std::f64::consts::TAU;
    let interval = brain.config().looks.min_interval_ticks;
    let period = brain.config().replan_period_ticks as u64;
    assert!(
        2 * interval < period,
        "the test needs looks between replans"
    );
    let mut dropped = 0;
    for tick in 0..=2 * interval {
        brain.decide(tick, me, view(&h, &none).as_ref(), &[]);
        for e in brain.take_events() {
            if let BrainEvent::Drop {
                reason: DropReason::Unobservable,
                count,
                x_m,
                ..
            } = e
            {
                assert!(x_m > 1.8, "only the east end is in view: {x_m}");
                dropped += count;
            }
        }
    }
    assert_eq!(brain.stats().replans, 1, "no replan after the first");
    assert!(
        dropped >= 10,
        "the east end's cells in view are dropped: {dropped}"
    );
}

#[test]
fn a_seal_robot_holds_instead_of_doubling_a_teammates_last_frontier() {
    // A corridor closed at −x and open at +x: one frontier, which a teammate nearer to it
    // has announced. With `hold_when_announced` the robot stands still without declaring
    // done and logs the frontier as taken; without it, it drives after the teammate.
    let h = header();
    let none = vec![f32::INFINITY; h.beams as usize];
    let me = Pose2::new(-1.5, 0.0, 0.0);
    // Heard from 10 ticks ago: its goal counts, its body is not an obstacle.
    let mate = [NeighbourView {
        id: 7,
        pose: Some(Pose2::new(1.0, 0.0, 0.0)),
        goal: Some((1.9, 0.0)),
        age_ticks: 10,
    }];
    let make = |hold: bool| {
        let mut cfg = BrainConfig {
            strategy: Strategy::Seal,
            mapping: Mapping::LogOdds,
            live: LiveConfig {
                enabled: false,
                ..LiveConfig::default()
            },
            ..BrainConfig::default()
        };
        cfg.seal.auction.hold_when_announced = hold;
        let mut brain = Brain::new(cfg);
        corridor(&mut brain, 20);
        for gy in -12i64..=12 {
            brain.map_mut().own_mut().set_cell(-40, gy, 60);
        }
        brain.spun_rad = std::f64::consts::TAU;
        brain
    };
    let mut doubling = make(false);
    let d = doubling.decide(0, me, view(&h, &none).as_ref(), &mate);
    assert!(d.goal.is_some_and(|g| g.0 > 1.0), "{d:?}");
    let mut holding = make(true);
    let mut taken = 0;
    for tick in 0..20 {
        let d = holding.decide(tick, me, view(&h, &none).as_ref(), &mate);
        assert!(!d.done && d.goal.is_none(), "tick {tick}: {d:?}");
        assert_eq!((d.v_mps, d.omega_rps), (0.0, 0.0), "tick {tick}");
        taken += holding
            .take_events()
            .iter()
            .filter(|e| {
                matches!(
                    e,
                    BrainEvent::Drop {
                        reason: DropReason::Taken,
                        ..
                    }
                )
            })
            .count();
    }
    assert_eq!(taken, 1, "the hold is logged once, when it begins");
    // The teammate gives the frontier up: the robot goes.
    let gone = [NeighbourView {
        goal: None,
        ..mate[0]
    }];
    let period = holding.config().replan_period_ticks as u64;
    let moved = (20..20 + 3 * period).any(|tick| {
        let d = holding.decide(tick, me, view(&h, &none).as_ref(), &gone);
        d.goal.is_some_and(|g| g.0 > 1.0)
    });
    assert!(moved, "free again, the frontier is taken up");
}

#[test]
fn a_done_robot_whose_recheck_cannot_plan_stays_done() {
    let h = header();
    let none = vec![f32::INFINITY; h.beams as usize];
    let me = Pose2::new(0.3, 0.0, 0.0);
    let mut brain = corridor_brain(0);
    let d = brain.decide(0, me, view(&h, &none).as_ref(), &[]);
    assert!(d.done, "{d:?}");
    // A neighbour's map placed a little off draws a wall over the robot, so no re-check
    // can plan from the robot's cell.
    let block = |brain: &mut Brain, q: i8| {
        for gx in -2i64..=14 {
            for gy in -8i64..=8 {
                brain.map_mut().own_mut().set_cell(gx, gy, q);
            }
        }
    };
    block(&mut brain, 60);
    let period = brain.config().replan_period_ticks as u64;
    for tick in 1..=3 * period {
        let d = brain.decide(tick, me, view(&h, &none).as_ref(), &[]);
        assert!(d.done, "tick {tick}: {d:?}");
        assert_eq!((d.v_mps, d.omega_rps), (0.0, 0.0), "tick {tick}");
    }
    assert!(brain.plan_failed, "the re-checks could not plan");
    // The wall goes (the map re-placed) and the east end opens: the robot resumes.
    walled_corridor(&mut brain, 20);
    let resumed = (3 * period + 1..=6 * period)
        .any(|tick| !brain.decide(tick, me, view(&h, &none).as_ref(), &[]).done);
    assert!(resumed, "a reachable frontier still ends done");
}

#[test]
fn a_robot_whose_body_a_teammate_mapped_as_a_wall_still_plans() {
    let h = header();
    let none = vec![f32::INFINITY; h.beams as usize];
    let me = Pose2::new(0.3, 0.0, 0.0);
    // The corridor's east end is open: a frontier to go to.
    let mut brain = corridor_brain(20);
    // The 0.2 m block a teammate's lidar saw of the robot's body, on the robot itself.
    for gx in 4..=7 {
        for gy in -2..=1 {
            brain.map_mut().own_mut().set_cell(gx, gy, 60);
        }
    }
    let d = brain.decide(0, me, view(&h, &none).as_ref(), &[]);
    assert!(!brain.plan_failed, "the footprint is clear for planning");
    let goal = d.goal.expect("a goal towards the open end");
    assert!(goal.0 > 1.0, "{goal:?}");
    // A wall next to the robot, outside its footprint, is still a wall.
    let wall = ipc_types::tiles::LOGODDS_OCCUPIED_Q;
    brain.map_mut().own_mut().set_cell(10, 0, 60);
    assert!(brain.footprint_q(me, 10, 0) >= wall);
    assert!(brain.footprint_q(me, 6, 0) < wall);
}
