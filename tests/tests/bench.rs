//! `orchestrator bench` end to end on a small world (issue: reproduce Table I) and on a
//! generated one (issue 12, item 6), and `orchestrator world generate`.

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
        "figures/trajectories-two-rooms-nearest-frontier_seal_gp.png",
    ] {
        assert!(b.join(f).exists(), "{f} missing");
    }
    let md = std::fs::read_to_string(b.join("table.md")).unwrap();
    assert!(
        md.contains("| Mapping time (s) |") && md.contains("missing"),
        "{md}"
    );
    // Columns name the whole stack; trial k ran with evaluation seed 100 + k.
    assert!(
        md.contains("| nearest-frontier / seal / gp | learned-drl / seal / gp |"),
        "{md}"
    );
    assert!(md.contains("Run seeds: 101–102."), "{md}");
    // The world's table carries the Map SSIM scale of its own ground truth.
    assert!(md.contains("Map SSIM scale of this world"), "{md}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("table.json")).unwrap()).unwrap();
    let refs = &summary["tables"];
    let r = &refs[1]["ssim_references"];
    let empty = r["all_unknown"].as_f64().unwrap();
    let shifted = r["truth_shifted_one_cell"].as_f64().unwrap();
    assert!(empty > 0.0 && empty < shifted && shifted < 1.0, "{r}");
    assert!(
        refs[0]["ssim_references"].is_null(),
        "no scale for the all-worlds table"
    );
    let cell = &refs[0]["rows"][0]["cells"][0];
    assert_eq!(cell["runs"], 2, "two trials of nearest-frontier aggregated");
    assert_eq!(
        cell["sources"].as_array().unwrap().len(),
        2,
        "every cell traces to its runs"
    );

    // An interrupted bench: trial 2 never completed. The rerun only runs trial 2.
    let t2 = b.join("runs/two-rooms/nearest-frontier/seal/gp/trial-2");
    std::fs::remove_file(t2.join(".bench-complete")).unwrap();
    let out = bench(dir.path(), &map, "2");
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("trial 1: done before, skipped"), "{err}");
    assert!(!err.contains("trial 2: done before"), "{err}");
    assert!(t2.join(".bench-complete").exists());
}

#[test]
fn world_generate_writes_a_map_server_map() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("maze");
    let run = || {
        Command::new(orchestrator())
            .args(["world", "generate", "--seed", "5", "--style", "maze"])
            .args(["--size-m", "12,11", "--out"])
            .arg(&out)
            .output()
            .expect("run world generate")
    };
    let o = run();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let line = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(line.starts_with("maze-s5: 12 × 11 m"), "{line}");
    assert!(line.contains("rooms") && line.contains("doors") && line.contains("loops"));
    let pgm = std::fs::read(out.join("map.pgm")).unwrap();
    assert!(pgm.starts_with(b"P5\n"));
    let yaml = std::fs::read_to_string(out.join("map.yaml")).unwrap();
    assert!(yaml.contains("image: map.pgm") && yaml.contains("resolution: 0.05"));
    let building: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("building.json")).unwrap()).unwrap();
    assert_eq!(building["params"]["seed"], 5);
    assert_eq!(building["style"], "maze");
    // Deterministic: the same flags write the same map.
    assert!(run().status.success());
    assert_eq!(std::fs::read(out.join("map.pgm")).unwrap(), pgm);
    // A size out of range is refused with the limits.
    let bad = Command::new(orchestrator())
        .args([
            "world", "generate", "--seed", "1", "--size-m", "80,10", "--out",
        ])
        .arg(dir.path().join("bad"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("10–60"));
}

#[test]
fn bench_on_a_generated_world_keys_columns_and_summarizes() {
    let dir = tempfile::tempdir().unwrap();
    let b = dir.path().join("bench");
    let run = || {
        Command::new(orchestrator())
            .args([
                "bench",
                "--generated",
                "1",
                "--size-m",
                "10,10",
                "--styles",
                "house",
            ])
            .args([
                "--methods",
                "seal,nearest-frontier",
                "--trials",
                "1",
                "--robots",
                "2",
            ])
            .args(["--max-sim-time", "90", "--out"])
            .arg(&b)
            .env("SEAL_STATE_DIR", dir.path().join("state"))
            .output()
            .expect("run bench")
    };
    let out = run();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{err}");
    let name = "house-s2000-10x10m";
    let w = b.join("worlds").join(name);
    for f in [
        format!("{name}.yaml"),
        format!("{name}.pgm"),
        "building.json".into(),
    ] {
        assert!(w.join(&f).exists(), "{f} missing");
    }
    assert!(err.contains(&format!("world {name} generated")), "{err}");
    for f in [
        "table.md",
        "table.json",
        "runs.csv",
        "runs/house-s2000-10x10m/seal/seal/gp/trial-1/report.json",
        "runs/house-s2000-10x10m/nearest-frontier/seal/gp/trial-1/report.json",
    ] {
        assert!(b.join(f).exists(), "{f} missing");
    }
    let md = std::fs::read_to_string(b.join("table.md")).unwrap();
    assert!(
        md.contains("| seal / seal / gp | nearest-frontier / seal / gp |"),
        "{md}"
    );
    assert!(
        md.contains(&format!("## All generated worlds (1: {name})")),
        "{md}"
    );
    assert!(
        md.contains("Mapping time ÷ reference, geometric mean"),
        "{md}"
    );
    assert!(md.contains("| house-s2000-10x10m (house, 2000) |"), "{md}");
    let csv = std::fs::read_to_string(b.join("runs.csv")).unwrap();
    let mut lines = csv.lines();
    let head = lines.next().unwrap();
    assert!(
        head.starts_with(
            "world,style,seed,run_seed,method,strategy,localization,mapping,finished,\
             explored_fraction,mapping_time_s,total_distance_m,collisions"
        ),
        "{head}"
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 2, "{csv}");
    assert!(
        rows.iter()
            .all(|r| r.starts_with(&format!("{name},house,2000,101,"))),
        "{csv}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("table.json")).unwrap()).unwrap();
    let g = &summary["generated"];
    assert_eq!(g["reference"], "seal / seal / gp");
    assert_eq!(g["per_column"].as_array().unwrap().len(), 2);
    assert_eq!(g["per_column"][1]["runs"], 1);

    // Again: the world is reused and every run skipped.
    let out = run();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains(&format!("world {name} present, reused")),
        "{err}"
    );
    assert_eq!(err.matches("done before, skipped").count(), 2, "{err}");
}
