//! Unit tests of `Sim`: determinism whatever the call order, tick bounds, odometry, rejected starts and configs.

use super::*;
use crate::starts::default_starts;

fn bookstore_sim(n: usize, seed: u64) -> Sim {
    let w = World::builtin("bookstore").unwrap();
    let cfg = SimConfig::default();
    let s = default_starts(&w, Some("bookstore"), n, seed, cfg.robot.radius_m).unwrap();
    Sim::new(w, s, cfg, seed).unwrap()
}

fn cmds(tick: u64, n: usize) -> Vec<Option<(f64, f64)>> {
    (0..n)
        .map(|i| match (tick / 10 + i as u64) % 4 {
            0 => Some((0.2, 0.0)),
            1 => Some((0.1, 0.6)),
            2 => None,
            _ => Some((-0.1, -0.4)),
        })
        .collect()
}

fn run(seed: u64, order_flip: bool) -> (Vec<TruthMsg>, Vec<Vec<f32>>, Vec<OdomMsg>, Vec<RadioMsg>) {
    let n = 3;
    let mut sim = bookstore_sim(n, seed);
    let (mut truths, mut scans, mut odoms, mut radios) = (vec![], vec![], vec![], vec![]);
    for t in 0..60 {
        let robots: Vec<usize> = if order_flip {
            (0..n).rev().collect()
        } else {
            (0..n).collect()
        };
        let mut tick_scans = vec![vec![]; n];
        for &r in &robots {
            let mut out = vec![0f32; 1500];
            let h = sim.scan(r, &mut out);
            assert_eq!(h.beams, 1500);
            tick_scans[r] = out;
            if order_flip {
                let mut again = vec![0f32; 1500];
                sim.scan(r, &mut again);
                assert_eq!(again, tick_scans[r]);
            }
        }
        scans.extend(tick_scans);
        for r in 0..n {
            odoms.push(sim.odom(r));
            radios.push(sim.radio(r));
        }
        truths.push(sim.truth());
        sim.step_control(&cmds(t, n));
    }
    (truths, scans, odoms, radios)
}

fn truth_key(t: &TruthMsg) -> Vec<(u64, u64, u64, u64, u32, u64)> {
    t.robots()
        .iter()
        .map(|r| {
            (
                r.x_m.to_bits(),
                r.y_m.to_bits(),
                r.yaw_rad.to_bits(),
                r.distance_m.to_bits(),
                r.collisions,
                r.seen_cells,
            )
        })
        .chain([(t.tick, t.team_seen_cells, 0, 0, 0, 0)])
        .collect()
}

#[test]
fn deterministic_regardless_of_call_order() {
    let a = run(11, false);
    let b = run(11, true);
    assert_eq!(
        a.0.iter().map(truth_key).collect::<Vec<_>>(),
        b.0.iter().map(truth_key).collect::<Vec<_>>()
    );
    assert_eq!(
        a.1.iter()
            .map(|s| s.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
            .collect::<Vec<_>>(),
        b.1.iter()
            .map(|s| s.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    );
    let ok = |o: &Vec<OdomMsg>| {
        o.iter()
            .map(|m| {
                (
                    m.tick,
                    m.x_m.to_bits(),
                    m.y_m.to_bits(),
                    m.yaw_rad.to_bits(),
                    m.v_mps.to_bits(),
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(ok(&a.2), ok(&b.2));
    let rk = |o: &Vec<RadioMsg>| {
        o.iter()
            .flat_map(|m| {
                m.links()
                    .iter()
                    .map(|l| (l.peer, l.in_range, l.delivered, l.rssi_dbm.to_bits()))
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(rk(&a.3), rk(&b.3));
    let c = run(12, false);
    assert_ne!(a.1, c.1);
    // The robots moved and saw the world.
    let last = a.0.last().unwrap();
    assert!(last.robots().iter().all(|r| r.distance_m > 0.5));
    assert!(last.team_seen_cells > 5000);
    assert_eq!(last.tick, 59);
}

#[test]
fn tick_zero_is_valid_and_out_of_range_is_harmless() {
    let mut sim = bookstore_sim(3, 1);
    assert_eq!(sim.tick(), 0);
    let o = sim.odom(1);
    assert_eq!((o.robot_id, o.x_m, o.y_m, o.yaw_rad), (1, 0.0, 0.0, 0.0));
    let r = sim.radio(0);
    assert_eq!(r.links, 2);
    assert_eq!(r.links()[0].peer, 1);
    // Robots 0.8 m apart in the open: in range.
    assert!(r
        .links()
        .iter()
        .all(|l| l.in_range == 1 && l.rssi_dbm > -60.0));
    let mut out = vec![0f32; 1500];
    let h = sim.scan(0, &mut out);
    assert_eq!(h.beams, 1500);
    assert!(out.iter().any(|v| v.is_finite()));
    // Robot 1 is 0.8 m straight left of robot 0 (yaw 0 → beam at +90°).
    let up = out[1499];
    assert!((up - (0.8 - 0.105)).abs() < 0.05, "{up}");
    assert_eq!(sim.scan(7, &mut out).beams, 0);
    assert_eq!(sim.odom(7).robot_id, 7);
    assert_eq!(sim.radio(99).links, 0);
    sim.set_agent_live(99, true);
    sim.set_agent_live(2, true);
    assert_eq!(sim.truth().robot[2].agent_live, 1);
    assert_eq!(sim.true_pose(5), Pose2::IDENTITY);
    let mut short = vec![0f32; 10];
    assert_eq!(sim.scan(0, &mut short).beams, 10);
    sim.step_control(&[]);
    assert_eq!(sim.tick(), 1);
    assert!((sim.sim_time_s() - 0.2).abs() < 1e-12);
}

#[test]
fn odometry_follows_motion() {
    let mut sim = bookstore_sim(1, 3);
    for _ in 0..20 {
        sim.step_control(&[Some((0.2, 0.0))]);
    }
    let o = sim.odom(0);
    let t = sim.true_pose(0);
    assert!((t.x_m - 1.3).abs() < 1e-6, "{t:?}");
    assert!((o.x_m - 0.8).abs() < 0.1, "{o:?}");
    assert!((o.v_mps - 0.2).abs() < 0.05);
}

#[test]
fn rejects_bad_starts_and_config() {
    let w = World::builtin("bookstore").unwrap();
    let e = Sim::new(
        w.clone(),
        vec![Pose2::new(50.0, 0.0, 0.0)],
        SimConfig::default(),
        0,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("start pose 0") && e.contains("bookstore"), "{e}");
    assert!(Sim::new(w.clone(), vec![], SimConfig::default(), 0).is_err());
    let mut cfg = SimConfig::default();
    cfg.clock.physics_dt_s = 0.0;
    assert!(Sim::new(w, vec![Pose2::new(0.5, 1.7, 0.0)], cfg, 0).is_err());
}

fn header_key(h: &ScanHeader) -> (u32, u32, u64, u64, u32, u32) {
    (
        h.robot_id,
        h.beams,
        h.tick,
        h.sim_time_s.to_bits(),
        h.angle_min_rad.to_bits(),
        h.range_max_m.to_bits(),
    )
}

#[test]
fn scan_all_is_scan_robot_after_robot() {
    // Five robots: the second thread casts two of them, and the last one is even.
    for n in [1usize, 2, 5] {
        let mut a = bookstore_sim(n, 9);
        let mut b = bookstore_sim(n, 9);
        for t in 0..25 {
            let mut expect = Vec::new();
            for r in 0..n {
                let mut out = vec![0f32; 1500];
                let h = a.scan(r, &mut out);
                expect.push((r, header_key(&h), out));
            }
            let mut got = Vec::new();
            b.scan_all(1500, |r, h, ranges| -> Result<(), ()> {
                got.push((r, header_key(&h), ranges.to_vec()));
                Ok(())
            })
            .unwrap();
            assert_eq!(got, expect, "{n} robots, tick {t}");
            for r in 0..n {
                assert_eq!(a.seen_cells(r), b.seen_cells(r));
            }
            assert_eq!(a.team_seen_cells(), b.team_seen_cells());
            assert_eq!(a.snapshot(), b.snapshot(), "seen sets and all");
            a.step_control(&cmds(t, n));
            b.step_control(&cmds(t, n));
        }
    }
}

#[test]
fn scan_all_stops_publishing_at_the_first_error_but_casts_every_scan() {
    let mut a = bookstore_sim(4, 3);
    let mut b = bookstore_sim(4, 3);
    let mut out = vec![0f32; 1500];
    for r in 0..4 {
        a.scan(r, &mut out);
    }
    let mut calls = Vec::new();
    let r = b.scan_all(1500, |r, _, _| {
        calls.push(r);
        if r == 1 {
            Err("full")
        } else {
            Ok(())
        }
    });
    assert_eq!(r, Err("full"));
    assert_eq!(calls, vec![0, 1]);
    assert_eq!(a.snapshot(), b.snapshot());
}
