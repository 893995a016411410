//! `orchestrator bench` end to end on a small world (issue: reproduce Table I).

use std::process::Command;

use seal_tests::{orchestrator, two_rooms};

fn bench(dir: &std::path::Path, map: &std::path::Path, trials: &str) -> std::process::Output {
    Command::new(orchestrator())
        .args([
            "bench",
            "--worlds",
            map.to_str().unwrap(),
            "--methods",
            "nearest-frontier,learned-drl",
        ])
        .args([
            "--trials",
            trials,
            "--robots",
            "2",
            "--max-sim-time",
            "600",
            "--out",
        ])
        .arg(dir.join("bench"))
        .env("SEAL_STATE_DIR", dir.join("state"))
        .output()
        .expect("run bench")
}

#[test]
fn bench_writes_the_tables_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let out = bench(dir.path(), &map, "2");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let b = dir.path().join("bench");
    for f in [
        "table.md",
        "table.csv",
        "table.json",
        "figures/progress-two-rooms.png",
        "figures/localization-two-rooms.png",
        "figures/relative-localization-two-rooms.png",
        "figures/maps-two-rooms.png",
        "figures/trajectories-two-rooms-nearest-frontier.png",
    ] {
        assert!(b.join(f).exists(), "{f} missing");
    }
    let md = std::fs::read_to_string(b.join("table.md")).unwrap();
    assert!(
        md.contains("| Mapping time (s) |") && md.contains("missing"),
        "{md}"
    );
    // The world's table carries the Map SSIM scale of its own ground truth.
    assert!(md.contains("Map SSIM scale of this world"), "{md}");
    let refs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("table.json")).unwrap()).unwrap();
    let r = &refs[1]["ssim_references"];
    let empty = r["all_unknown"].as_f64().unwrap();
    let shifted = r["truth_shifted_one_cell"].as_f64().unwrap();
    assert!(empty > 0.0 && empty < shifted && shifted < 1.0, "{r}");
    assert!(
        refs[0]["ssim_references"].is_null(),
        "no scale for the all-worlds table"
    );
    let tables: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("table.json")).unwrap()).unwrap();
    let cell = &tables[0]["rows"][0]["cells"][0];
    assert_eq!(cell["runs"], 2, "two trials of nearest-frontier aggregated");
    assert_eq!(
        cell["sources"].as_array().unwrap().len(),
        2,
        "every cell traces to its runs"
    );

    // An interrupted bench: trial 2 never completed. The rerun only runs trial 2.
    let t2 = b.join("runs/two-rooms/nearest-frontier/seal/trial-2");
    std::fs::remove_file(t2.join(".bench-complete")).unwrap();
    let out = bench(dir.path(), &map, "2");
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("trial 1: done before, skipped"), "{err}");
    assert!(!err.contains("trial 2: done before"), "{err}");
    assert!(t2.join(".bench-complete").exists());
}
