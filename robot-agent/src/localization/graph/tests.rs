//! Synthetic loops: biased odometry corrected by a loop edge, a false loop edge dropped,
//! bounded work per solve, and closure detection on simulated scans.

use super::closure::{detect, ClosureConfig, ClosureOutcome};
use super::*;
use crate::localization::pf::fixtures::{building, drive};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Key frames every 0.5 m around a 5 m square (40 nodes, the last back at the start).
fn square_truth() -> Vec<Pose2> {
    let mut v = Vec::new();
    let mut p = Pose2::IDENTITY;
    v.push(p);
    for side in 0..4 {
        for k in 0..10 {
            let turn = if k == 9 && side < 3 {
                std::f64::consts::FRAC_PI_2
            } else {
                0.0
            };
            p = p.compose(&Pose2::new(0.5, 0.0, turn));
            v.push(p);
        }
    }
    v
}

/// A graph from `truth` whose odometry edges carry a yaw bias per step and a scale error.
fn biased_graph(truth: &[Pose2], yaw_bias: f64, scale: f64) -> PoseGraph {
    let mut g = PoseGraph::new(GraphConfig::default());
    let mut est = truth[0];
    g.add_keyframe(0, est, None, Vec::new(), None);
    for (k, w) in truth.windows(2).enumerate() {
        let d = w[0].inverse().compose(&w[1]);
        let d = Pose2::new(d.x_m * scale, d.y_m * scale, d.yaw_rad + yaw_bias);
        est = est.compose(&d);
        g.add_keyframe(k as u64 + 1, est, Some(d), Vec::new(), None);
    }
    g
}

fn rms_error(g: &PoseGraph, truth: &[Pose2]) -> f64 {
    let s: f64 = g
        .nodes()
        .iter()
        .zip(truth)
        .map(|(n, t)| n.pose.distance_to(t).powi(2))
        .sum();
    (s / truth.len() as f64).sqrt()
}

fn loop_info() -> Matrix3<f64> {
    Matrix3::from_diagonal(&nalgebra::Vector3::new(2500.0, 2500.0, 10_000.0))
}

#[test]
fn a_loop_edge_corrects_a_square_of_biased_odometry() {
    let truth = square_truth();
    let mut g = biased_graph(&truth, 0.25f64.to_radians(), 1.02);
    let last = truth.len() - 1;
    let before_end = g.nodes()[last].pose.distance_to(&truth[last]);
    let before = rms_error(&g, &truth);
    assert!(
        before_end > 0.5,
        "the biased loop must not close by itself: {before_end}"
    );
    let z = truth[0].inverse().compose(&truth[last]);
    g.add_loop(0, last, z, loop_info()).unwrap();
    let out = g.optimize();
    assert!(out.rejected.is_empty(), "{:?}", out.rejected);
    let after_end = g.nodes()[last].pose.distance_to(&truth[last]);
    let after = rms_error(&g, &truth);
    assert!(
        after_end < 0.05,
        "end error {before_end:.3} → {after_end:.3} m"
    );
    assert!(after < before / 2.0, "rms {before:.3} → {after:.3} m");
    assert_eq!(g.nodes()[0].pose, truth[0], "node 0 is the gauge");
}

#[test]
fn a_false_loop_edge_is_dropped_by_the_robust_test() {
    let truth = square_truth();
    let last = truth.len() - 1;
    let mut good = biased_graph(&truth, 0.25f64.to_radians(), 1.02);
    good.add_loop(
        0,
        last,
        truth[0].inverse().compose(&truth[last]),
        loop_info(),
    );
    good.optimize();
    let mut g = biased_graph(&truth, 0.25f64.to_radians(), 1.02);
    g.add_loop(
        0,
        last,
        truth[0].inverse().compose(&truth[last]),
        loop_info(),
    );
    // A look-alike place: nodes 5 and 25 (opposite sides of the square, 5 m apart) claimed
    // to be the same pose.
    let bad = g
        .add_loop(
            5,
            25,
            Pose2::new(0.0, 0.0, std::f64::consts::PI),
            loop_info(),
        )
        .unwrap();
    let out = g.optimize();
    assert_eq!(
        out.rejected.first().map(|r| r.0),
        Some(bad),
        "{:?}",
        out.rejected
    );
    assert!(!g.edges()[bad].active);
    let (e_good, e_bad) = (rms_error(&good, &truth), rms_error(&g, &truth));
    assert!(
        (e_bad - e_good).abs() < 0.01,
        "with the false edge {e_bad:.3} m, without {e_good:.3} m"
    );
}

#[test]
fn the_kernel_alone_down_weights_a_false_edge() {
    // With the χ² test off, the Cauchy kernel still keeps the false edge from folding the
    // square: the error stays far below that of a quadratic cost.
    let truth = square_truth();
    let last = truth.len() - 1;
    let run = |cauchy: f64| {
        let mut g = biased_graph(&truth, 0.25f64.to_radians(), 1.02);
        g.cfg.reject_chi2 = f64::INFINITY;
        g.cfg.cauchy_c = cauchy;
        g.add_loop(
            0,
            last,
            truth[0].inverse().compose(&truth[last]),
            loop_info(),
        );
        g.add_loop(
            5,
            25,
            Pose2::new(0.0, 0.0, std::f64::consts::PI),
            loop_info(),
        );
        g.optimize();
        rms_error(&g, &truth)
    };
    let (robust, quadratic) = (run(2.0), run(1e6));
    assert!(
        quadratic > 5.0 * robust,
        "robust {robust:.3}, quadratic {quadratic:.3}"
    );
}

#[test]
fn work_per_solve_is_bounded() {
    // A long chain (1200 nodes) with one loop: the solve stops at its iteration caps.
    let mut g = PoseGraph::new(GraphConfig {
        max_iterations: 2,
        max_cg_iterations: 50,
        ..GraphConfig::default()
    });
    let mut p = Pose2::IDENTITY;
    g.add_keyframe(0, p, None, Vec::new(), None);
    for k in 1..1200 {
        let d = Pose2::new(0.5, 0.0, 0.01);
        p = p.compose(&d);
        g.add_keyframe(k, p, Some(d), Vec::new(), None);
    }
    g.add_loop(0, 1199, Pose2::new(1.0, 0.0, 0.0), loop_info());
    let out = g.optimize();
    // Up to four solves (the χ² rounds), each within its caps.
    assert!(out.stats.iterations <= 4 * 2, "{:?}", out.stats);
    assert!(out.stats.cg_iterations <= 4 * 2 * 50, "{:?}", out.stats);
}

#[test]
fn the_graph_stops_growing_at_its_node_cap() {
    let mut g = PoseGraph::new(GraphConfig {
        max_nodes: 3,
        ..GraphConfig::default()
    });
    let d = Some(Pose2::new(1.0, 0.0, 0.0));
    assert_eq!(
        g.add_keyframe(0, Pose2::IDENTITY, None, Vec::new(), None),
        Some(0)
    );
    assert!(g
        .add_keyframe(1, Pose2::new(1.0, 0.0, 0.0), d, Vec::new(), None)
        .is_some());
    assert!(g
        .add_keyframe(2, Pose2::new(2.0, 0.0, 0.0), d, Vec::new(), None)
        .is_some());
    assert_eq!(
        g.add_keyframe(3, Pose2::new(3.0, 0.0, 0.0), d, Vec::new(), None),
        None
    );
    assert!(g.is_full());
}

/// Scan endpoints in the robot frame, every third beam.
fn points_at(
    world: &crate::localization::pf::fixtures::GridWorld,
    p: Pose2,
    rng: &mut ChaCha8Rng,
) -> Vec<(f32, f32)> {
    let (h, r) = world.scan(p, 1500, rng);
    r.iter()
        .enumerate()
        .step_by(3)
        .filter(|(_, r)| r.is_finite())
        .map(|(i, &r)| {
            let a = h.angle_min_rad as f64 + i as f64 * h.angle_increment_rad as f64;
            ((r as f64 * a.cos()) as f32, (r as f64 * a.sin()) as f32)
        })
        .collect()
}

#[test]
fn a_revisit_is_detected_and_its_edge_recovers_the_drift() {
    // A tour of the test building's left room coming back to its start, key frames at
    // poses drifting by 0.06° per key frame; the scans are taken at the true poses.
    let world = building();
    let truth_all = drive(
        Pose2::new(1.0, 1.0, 0.0),
        &[(5.5, 1.0), (5.5, 7.5), (1.0, 7.5), (1.0, 1.2), (3.5, 1.0)],
    );
    let mut g = PoseGraph::new(GraphConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let cfg = ClosureConfig::default();
    let mut last_truth: Option<Pose2> = None;
    let mut est = Pose2::IDENTITY;
    let origin = truth_all[0];
    let mut found = None;
    for (tick, t) in truth_all.iter().enumerate() {
        let rel = origin.inverse().compose(t);
        if !g.wants_keyframe(last_truth.map(|l| origin.inverse().compose(&l)), rel) {
            continue;
        }
        let d = last_truth.map(|l| {
            let d = l.inverse().compose(t);
            Pose2::new(d.x_m, d.y_m, d.yaw_rad + 0.06f64.to_radians())
        });
        if let Some(d) = d {
            est = est.compose(&d);
        }
        last_truth = Some(*t);
        let new = g
            .add_keyframe(tick as u64, est, d, points_at(&world, *t, &mut rng), None)
            .unwrap();
        let o = detect(&g, &cfg);
        if let ClosureOutcome::Found(c) = o {
            found = Some((c, new, rel));
            break;
        }
    }
    let (c, new, rel) = found.expect("the revisit closes the loop");
    let truth_old = {
        // The old key frame's true pose relative to the origin: recompute from its tick.
        let t = truth_all[g.nodes()[c.old].tick as usize];
        origin.inverse().compose(&t)
    };
    let true_z = truth_old.inverse().compose(&rel);
    let err = (c.z.inverse().compose(&true_z))
        .x_m
        .hypot(c.z.inverse().compose(&true_z).y_m);
    let drift = g.nodes()[new].pose.distance_to(&rel);
    // The old key frame itself drifted a little; the edge is relative, so it should be
    // near the true relative pose.
    eprintln!(
        "edge xy error {err:.4} m, yaw error {:.3}°, drift {drift:.3} m, old {} new {new}",
        normalize_angle(c.z.yaw_rad - true_z.yaw_rad).to_degrees(),
        c.old
    );
    // (The submaps themselves carry the 0.06°-per-key-frame drift, so the edge is as good
    // as their internal consistency, not exact: 4 mm and 0.09° with the point-to-line
    // refinement; the hit-cell distance field it replaced gave 5.4 cm and 0.88° here.)
    assert!(err < 0.015, "edge error {err:.3} m (drift {drift:.3} m)");
    assert!(
        normalize_angle(c.z.yaw_rad - true_z.yaw_rad).abs() < 0.2f64.to_radians(),
        "edge yaw error {:.3}°",
        normalize_angle(c.z.yaw_rad - true_z.yaw_rad).to_degrees()
    );
    g.add_loop(c.old, c.new, c.z, c.info).unwrap();
    g.optimize();
    let after = g.nodes()[new].pose.distance_to(&rel);
    assert!(
        after < drift / 2.0,
        "newest key frame {drift:.3} → {after:.3} m"
    );
}

/// The loop closer leaves one event per attempt that found a candidate: on the drifting
/// tour above at least one accepted, with its two key frames' positions and correction,
/// written to the decision log as a `loop-closure` line.
#[test]
fn the_loop_closer_logs_every_attempt() {
    let world = building();
    let truth_all = drive(
        Pose2::new(1.0, 1.0, 0.0),
        &[(5.5, 1.0), (5.5, 7.5), (1.0, 7.5), (1.0, 1.2), (3.5, 1.0)],
    );
    let mut lc = LoopCloser::new(GraphConfig::default(), ClosureConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let origin = truth_all[0];
    let (mut est, mut prev) = (Pose2::IDENTITY, origin);
    let mut events = Vec::new();
    let mut corrections = 0;
    for (tick, t) in truth_all.iter().enumerate() {
        // Odometry drifting 0.003° per step (≈ 0.1° per key frame), corrected by whatever the closer hands back.
        let d = prev.inverse().compose(t);
        est = est.compose(&Pose2::new(d.x_m, d.y_m, d.yaw_rad + 0.003f64.to_radians()));
        prev = *t;
        let (h, r) = world.scan(*t, 1500, &mut rng);
        let scan = ipc_types::scan::Scan::new(&h, &r).unwrap();
        if let Some(c) = lc.on_estimate(tick as u64, est, &scan) {
            est = c.world_from_old.compose(&est);
            corrections += 1;
        }
        events.extend(lc.take_events());
    }
    let st = lc.stats();
    assert_eq!(events.len() as u64, st.attempts, "{st:?}");
    let accepted: Vec<&ClosureEvent> = events.iter().filter(|e| e.accepted).collect();
    assert_eq!(accepted.len() as u64, st.accepted);
    assert_eq!(accepted.len(), corrections);
    let reasons: Vec<_> = events.iter().map(|e| e.reason).collect();
    assert!(!accepted.is_empty(), "{st:?} {reasons:?}");
    for e in &events {
        assert!(e.old_keyframe < e.new_keyframe && e.travel_m > 0.0, "{e:?}");
        assert_eq!(e.accepted, e.reason.is_none(), "{e:?}");
    }
    let a = accepted[0];
    let (o, n) = (
        lc.graph().nodes()[a.old_keyframe].pose,
        Pose2::new(a.new_x_m, a.new_y_m, 0.0),
    );
    assert!(
        o.distance_to(&n) < 2.5,
        "closure spans {:.2} m",
        o.distance_to(&n)
    );
    assert!(a.chi2.is_some_and(|c| c.is_finite()) && a.rms_m.is_some());
    let line = serde_json::to_value(crate::brain::BrainEvent::LoopClosure(a.clone())).unwrap();
    assert_eq!(line["event"], "loop-closure");
    assert_eq!(line["accepted"], true);
    assert_eq!(line["new_keyframe"], a.new_keyframe);
    assert!(line["old_x_m"].is_f64() && line["dyaw_deg"].is_f64());
}
