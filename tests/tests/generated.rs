//! Generated worlds through the real processes (issue 12): a room behind a narrow door at
//! the end of a cluttered corridor is explored, and the completion the team declares is
//! honest about what it left.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use seal_tests::{orchestrator, Run};

/// A binary PGM (P5, maxval 255, no comments): width, height, pixels (row 0 at the top).
fn read_pgm(path: &Path) -> (usize, usize, Vec<u8>) {
    let bytes = std::fs::read(path).unwrap();
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 {
        while bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        let start = i;
        while !bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        fields.push(String::from_utf8(bytes[start..i].to_vec()).unwrap());
    }
    assert_eq!(fields[0], "P5", "{}", path.display());
    let (w, h): (usize, usize) = (fields[1].parse().unwrap(), fields[2].parse().unwrap());
    let pixels = bytes[i + 1..].to_vec();
    assert_eq!(pixels.len(), w * h, "{}", path.display());
    (w, h, pixels)
}

/// Of the truly free cells inside `rect` (world metres), the fraction the team map marks free.
fn known_free_fraction(run_dir: &Path, rect: &serde_json::Value, resolution_m: f64) -> f64 {
    let (w, h, truth) = read_pgm(&run_dir.join("maps/ground_truth.pgm"));
    let (tw, th, team) = read_pgm(&run_dir.join("maps/team.pgm"));
    assert_eq!((w, h), (tw, th), "the team map is on the world grid");
    let f = |k: &str| rect[k].as_f64().unwrap();
    let (x0, y0, x1, y1) = (f("x_min_m"), f("y_min_m"), f("x_max_m"), f("y_max_m"));
    let (mut free, mut known) = (0usize, 0usize);
    for row in 0..h {
        let y = (h - 1 - row) as f64 * resolution_m + resolution_m / 2.0;
        for col in 0..w {
            let x = col as f64 * resolution_m + resolution_m / 2.0;
            if x < x0 || x > x1 || y < y0 || y > y1 || truth[row * w + col] != 254 {
                continue;
            }
            free += 1;
            known += usize::from(team[row * w + col] == 254);
        }
    }
    assert!(free > 1000, "the target room has {free} free cells");
    known as f64 / free as f64
}

#[test]
fn the_room_behind_a_narrow_door_at_the_end_of_a_cluttered_corridor_is_explored() {
    let dir = tempfile::tempdir().unwrap();
    let world = dir.path().join("narrow");
    // Generator seed 1 of the narrow-door scenario (not a tuning seed): an 18 × 13 m
    // building whose target room lies behind a 0.80 m door at the corridor's far end.
    let gen = Command::new(orchestrator())
        .args([
            "world",
            "generate",
            "--seed",
            "1",
            "--style",
            "narrow-door",
            "--out",
        ])
        .arg(&world)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        gen.status.success(),
        "{}",
        String::from_utf8_lossy(&gen.stderr)
    );
    let building: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(world.join("building.json")).unwrap())
            .unwrap();
    let feature = &building["features"]["narrow_door"];
    let room = feature["room"].as_u64().unwrap() as usize;
    let width = feature["width_m"].as_f64().unwrap();
    assert!((0.7..=0.8).contains(&width), "door {width} m");
    // The world is what the scenario promises: the room's only door is the narrow one.
    assert_eq!(
        building["rooms"][room]["doors"].as_array().unwrap().len(),
        1
    );

    let map = world.join("map.yaml");
    let mut run = Run::start(&[
        "--map",
        map.to_str().unwrap(),
        "--robots",
        "3",
        "--seed",
        "1",
        "--max-sim-time",
        "900",
    ]);
    let code = run.wait(Duration::from_secs(1200));
    assert_eq!(code, 0, "{}", run.stderr());
    let r = run.report();
    assert_eq!(r["team"]["collisions"], 0);
    let unexplored = r["team"]["unexplored_reachable_fraction"].as_f64().unwrap();
    assert!(unexplored < 0.03, "unexplored reachable {unexplored}");
    let res = building["resolution_m"].as_f64().unwrap();
    let seen = known_free_fraction(&run.out, &building["rooms"][room]["rect_m"], res);
    assert!(
        seen >= 0.85,
        "only {:.1} % of the room behind the {width} m door is mapped free",
        seen * 100.0
    );
    assert!(run.leftover_processes().is_empty());
    assert!(run.leftover_shm().is_empty());
}
