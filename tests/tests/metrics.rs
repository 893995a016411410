//! The report's map accuracy, completion and decision fields on a short real run (issues 12
//! and 13): two robots in the two-rooms world for a bounded simulated time.

use std::time::Duration;

use seal_tests::Run;

fn unit(v: &serde_json::Value, what: &str) -> f64 {
    let x = v
        .as_f64()
        .unwrap_or_else(|| panic!("{what} is not a number: {v}"));
    assert!((0.0..=1.0).contains(&x), "{what} = {x} outside [0, 1]");
    x
}

#[test]
fn a_short_run_reports_map_accuracy_completion_and_decisions() {
    let mut run = Run::in_two_rooms(2, &["--seed", "3", "--max-sim-time", "120"]);
    // 0: explored everything; 1: stopped at the simulated-time bound. Both report.
    let code = run.wait(Duration::from_secs(600));
    assert!(
        code == 0 || code == 1,
        "up failed ({code}); stderr:\n{}",
        run.stderr()
    );
    let r = run.report();
    let team = &r["team"];

    // Map accuracy of the final fused maps.
    for k in ["wall_f1", "wall_precision", "wall_recall", "free_iou"] {
        unit(&team[k], k);
    }
    unit(&team["false_free_fraction"], "false_free_fraction");
    let err = team["wall_error_m"].as_f64().expect("wall_error_m");
    let p95 = team["wall_error_p95_m"].as_f64().expect("wall_error_p95_m");
    assert!(err >= 0.0 && p95 >= 0.0 && err.is_finite() && p95.is_finite());
    assert!(
        team["map_ssim_explored"].as_f64().is_some() && team["map_ssim"].as_f64().is_some(),
        "{team}"
    );
    // The world's one doorway: a 1 m gap through the 0.1 m wall at x = 4.05 m.
    assert_eq!(team["doorways_total"], 1, "{}", team["doorways"]);
    let door = &team["doorways"][0];
    assert!(
        (door["center_m"][0].as_f64().unwrap() - 4.05).abs() < 1e-9,
        "{door}"
    );
    assert!(
        (door["center_m"][1].as_f64().unwrap() - 2.5).abs() < 1e-9,
        "{door}"
    );
    assert!(
        (door["width_m"].as_f64().unwrap() - 1.0).abs() < 1e-9,
        "{door}"
    );
    assert!(team["doorways_closed"].as_u64().unwrap() <= 1);

    // Completion: the unexplored share is the complement of the explored one.
    let left = unit(&team["unexplored_reachable_fraction"], "unexplored");
    let explored = team["explored_fraction"].as_f64().unwrap();
    assert!((left + explored - 1.0).abs() < 1e-9, "{left} + {explored}");
    let regions = team["unexplored_regions"].as_array().unwrap();
    assert!(regions.len() <= 10);
    for g in regions {
        assert!(g["area_m2"].as_f64().unwrap() >= 0.25, "{g}");
    }

    // Decisions: every agent logged its goals.
    let sources = &team["goal_sources"];
    let total: u64 = ["frontier", "region", "market", "fallback"]
        .iter()
        .map(|k| sources[*k].as_u64().unwrap_or(0))
        .sum();
    assert!(total > 0, "no new goal counted: {sources}");
    assert!(team["goals_total"].as_u64().unwrap() >= total);
    assert_eq!(team["decision_log_malformed_lines"], 0);
    unit(&team["region_goal_share"], "region_goal_share");

    let agents = r["agents"].as_array().unwrap();
    assert_eq!(agents.len(), 2);
    for a in agents {
        let id = a["id"].as_u64().unwrap();
        assert!(a["goal_sources"].is_object(), "agent {id}: {a}");
        assert!(a["drops"].is_object(), "agent {id}");
        if a["wall_f1"].is_number() {
            unit(&a["wall_f1"], "agents[].wall_f1");
            let png = run.out.join(format!("maps/wall-error-{id}.png"));
            assert!(png.is_file(), "{} missing", png.display());
        }
    }
    let md = std::fs::read_to_string(run.out.join("report.md")).unwrap();
    assert!(md.contains("**Outcome:**") && md.contains("## Map accuracy"));
}
