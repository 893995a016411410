//! Tests of the generator over styles, seeds and sizes: determinism, fairness measured
//! on the grid, door widths and wall thicknesses measured on the grid, the map_server
//! round trip, start placement and the hard features.

use super::*;
use crate::starts::{default_starts, validate_starts};
use crate::world::World;
use ipc_types::frames::Pose2;

const ROBOT_RADIUS_M: f64 = 0.105;

/// The building styles (the scenario is tested on its own).
const STYLES: [Style; 5] = [
    Style::House,
    Style::Office,
    Style::Warehouse,
    Style::Maze,
    Style::Mixed,
];

/// Every style at a few seeds and sizes (`None`: seeded size).
fn cases() -> Vec<GenParams> {
    let sizes = [
        None,
        Some((10.0, 10.0)),
        Some((24.0, 17.5)),
        Some((60.0, 12.0)),
    ];
    let mut out = Vec::new();
    for style in Style::ALL {
        for seed in 0..3u64 {
            for size in sizes {
                let mut p = GenParams::new(seed * 7 + 1, style);
                p.size_m = size;
                out.push(p);
            }
        }
    }
    out
}

fn gen(p: &GenParams) -> Building {
    generate(p).unwrap_or_else(|e| panic!("{} seed {} {:?}: {e}", p.style, p.seed, p.size_m))
}

fn what(b: &Building) -> String {
    format!("{} seed {} {:?}", b.params.style, b.params.seed, b.size_m)
}

#[test]
fn same_params_give_byte_identical_maps() {
    for style in Style::ALL {
        let p = GenParams::new(42, style);
        let (a, b) = (gen(&p), gen(&p));
        assert_eq!(a.pgm_bytes(), b.pgm_bytes(), "{style}");
        assert_eq!(a.json_text(), b.json_text(), "{style}");
        let c = gen(&GenParams::new(43, style));
        assert_ne!(
            a.pgm_bytes(),
            c.pgm_bytes(),
            "{style}: seeds 42 and 43 agree"
        );
    }
    // The size is part of the parameters, the seed drives the rest.
    let a = gen(&GenParams::new(5, Style::Office).with_size(30.0, 20.0));
    let b = gen(&GenParams::new(5, Style::Office).with_size(30.0, 20.0));
    assert_eq!(a.pgm_bytes(), b.pgm_bytes());
}

#[test]
fn every_style_is_fair_for_the_robot() {
    for p in cases() {
        let b = gen(&p);
        let w = b.to_world();
        // Recomputed from the world alone, not from the generator's bookkeeping.
        let r = check_world(&w, p.robot_clearance_m, p.min_passage_m);
        assert!(r.is_fair(), "{}: {}", what(&b), r.problems());
        assert_eq!(
            r,
            FairReport {
                loops: r.loops,
                ..b.fairness.clone()
            }
        );
        // Closed: no free cell on the grid's edge or next to the outside.
        for y in 0..b.height as i64 {
            for x in 0..b.width as i64 {
                if b.cell(x, y) != Cell::Free {
                    continue;
                }
                let edge = x == 0 || y == 0 || x + 1 == b.width as i64 || y + 1 == b.height as i64;
                assert!(!edge, "{}: free cell ({x}, {y}) on the edge", what(&b));
                for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                    assert_ne!(
                        b.cell(x + dx, y + dy),
                        Cell::Outside,
                        "{}: open at ({x}, {y})",
                        what(&b)
                    );
                }
            }
        }
        // Every free cell is reachable from the start region.
        let (sx, sy) = b.start_region_m.center_m();
        assert!(
            w.is_free_disc(sx, sy, p.robot_clearance_m),
            "{}: start not free",
            what(&b)
        );
        let reach = w.reachable_free(&[(sx, sy)]);
        assert_eq!(
            reach.iter().filter(|&&r| r).count(),
            w.free_cells(),
            "{}",
            what(&b)
        );
    }
}

/// Free run through cell `(x, y)` along x (`along_x`) or y.
fn free_run(b: &Building, x: i64, y: i64, along_x: bool) -> i64 {
    let (dx, dy) = if along_x { (1, 0) } else { (0, 1) };
    let mut n = 0;
    for dir in [-1, 1] {
        let (mut cx, mut cy) = (x, y);
        while b.cell(cx, cy) == Cell::Free {
            n += 1;
            cx += dir * dx;
            cy += dir * dy;
        }
    }
    n - 1
}

#[test]
fn door_widths_are_measured_gaps_within_range() {
    let mut seen = (0usize, 0usize, f64::INFINITY, 0f64);
    for p in cases() {
        let b = gen(&p);
        let res = b.resolution_m;
        for d in &b.doors {
            // The middle of the passage, inside the wall.
            let (x, y) = (
                d.rect.x0 as i64 + d.rect.w() as i64 / 2,
                d.rect.y0 as i64 + d.rect.h() as i64 / 2,
            );
            let gap = free_run(&b, x, y, !d.vertical_wall) as f64 * res;
            assert!(
                (gap - d.width_m).abs() < 1e-9,
                "{} door {}: gap {gap} ≠ {}",
                what(&b),
                d.id,
                d.width_m
            );
            let (lo, hi) = match d.kind {
                DoorKind::Door => p.door_width_m,
                DoorKind::Opening => p.maze_corridor_m,
            };
            assert!(
                gap >= lo - 1e-9 && gap <= hi + 1e-9,
                "{} door {} ({:?}): {gap} m outside {lo}–{hi}",
                what(&b),
                d.id,
                d.kind
            );
            // It goes through: free on both sides of the wall.
            let t = d.wall_thickness_m / res;
            assert!(
                t >= 1.0 && t <= p.wall_thickness_m.1 / res + 1e-9,
                "{}: door {} wall {t}",
                what(&b),
                d.id
            );
            if d.kind == DoorKind::Door {
                seen.0 += 1;
                seen.2 = seen.2.min(gap);
                seen.3 = seen.3.max(gap);
            } else {
                seen.1 += 1;
            }
        }
    }
    // Both ends of the range occur.
    assert!(seen.0 > 100 && seen.1 > 100, "{seen:?}");
    assert!(seen.2 < 0.75 && seen.3 > 1.1, "{seen:?}");
}

/// The thinnest wall, in cells. Per wall cell, the shorter of its horizontal and vertical
/// runs of wall cells is the wall's thickness there and must be in `tmin..=tmax`; a cell
/// where both runs exceed `tmax` is a junction, and a blob of junctions must be at most
/// `tmax` across one way (a thicker wall would be thicker both ways).
fn wall_check(b: &Building, tmin: i64, tmax: i64) -> Result<i64, String> {
    let (w, h) = (b.width, b.height);
    let wall = |i: usize| b.cells[i] == Cell::Wall;
    let mut hrun = vec![0i64; w * h];
    let mut vrun = vec![0i64; w * h];
    for y in 0..h {
        let mut x = 0;
        while x < w {
            if !wall(y * w + x) {
                x += 1;
                continue;
            }
            let x0 = x;
            while x < w && wall(y * w + x) {
                x += 1;
            }
            for k in x0..x {
                hrun[y * w + k] = (x - x0) as i64;
            }
        }
    }
    for x in 0..w {
        let mut y = 0;
        while y < h {
            if !wall(y * w + x) {
                y += 1;
                continue;
            }
            let y0 = y;
            while y < h && wall(y * w + x) {
                y += 1;
            }
            for k in y0..y {
                vrun[k * w + x] = (y - y0) as i64;
            }
        }
    }
    let mut thinnest = i64::MAX;
    let mut junction = vec![false; w * h];
    for i in 0..w * h {
        if !wall(i) {
            continue;
        }
        let t = hrun[i].min(vrun[i]);
        if t <= tmax {
            if t < tmin {
                return Err(format!("wall {t} cells thick at ({}, {})", i % w, i / w));
            }
            thinnest = thinnest.min(t);
        } else {
            junction[i] = true;
        }
    }
    // Junction blobs: bounding box at most tmax × tmax.
    let mut seen = vec![false; w * h];
    for s in 0..w * h {
        if !junction[s] || seen[s] {
            continue;
        }
        let (mut x0, mut y0, mut x1, mut y1) = (s % w, s / w, s % w, s / w);
        let mut stack = vec![s];
        seen[s] = true;
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            for (dx, dy) in [
                (-1i64, 0i64),
                (1, 0),
                (0, -1),
                (0, 1),
                (1, 1),
                (-1, -1),
                (1, -1),
                (-1, 1),
            ] {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                    continue;
                }
                let j = ny as usize * w + nx as usize;
                if junction[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        // Neighbouring T junctions chain along one wall; a thick wall is thick both ways.
        let (bw, bh) = ((x1 - x0 + 1) as i64, (y1 - y0 + 1) as i64);
        if bw.min(bh) > tmax {
            return Err(format!("a wall blob {bw} × {bh} cells at ({x0}, {y0})"));
        }
    }
    Ok(thinnest)
}

#[test]
fn walls_are_within_the_thickness_range() {
    let mut thinnest = i64::MAX;
    for p in cases() {
        let b = gen(&p);
        let t = wall_check(&b, 1, 3).unwrap_or_else(|e| panic!("{}: {e}", what(&b)));
        thinnest = thinnest.min(t);
    }
    assert_eq!(thinnest, 1, "no one-cell (0.05 m) wall anywhere");
    // Another range: 0.1–0.2 m is 2–4 cells.
    for style in STYLES {
        for seed in 0..3 {
            let p = GenParams {
                wall_thickness_m: (0.1, 0.2),
                ..GenParams::new(seed, style)
            };
            let b = gen(&p);
            let t = wall_check(&b, 2, 4).unwrap_or_else(|e| panic!("{}: {e}", what(&b)));
            assert!(t >= 2, "{}", what(&b));
        }
    }
}

#[test]
fn map_server_files_round_trip_through_load_yaml() {
    let dir = tempfile::tempdir().unwrap();
    for (k, style) in Style::ALL.into_iter().enumerate() {
        let b = gen(&GenParams::new(3, style));
        let sub = dir.path().join(format!("w{k}"));
        let yaml = write_map_server(&b, &sub, "map").unwrap();
        assert_eq!(yaml, sub.join("map.yaml"));
        let text = std::fs::read_to_string(&yaml).unwrap();
        for want in [
            "image: map.pgm",
            "resolution: 0.05",
            "origin: [0.0, 0.0, 0.0]",
            "negate: 0",
            "occupied_thresh: 0.65",
            "free_thresh: 0.196",
        ] {
            assert!(text.contains(want), "{text}");
        }
        let w = World::load_yaml(&yaml).unwrap();
        let truth = b.to_world();
        assert_eq!((w.width, w.height), (b.width, b.height));
        assert_eq!(w.resolution_m, 0.05);
        assert_eq!((w.origin_x_m, w.origin_y_m), (0.0, 0.0));
        assert_eq!(w.occupied, truth.occupied, "{style}");
        let pgm = std::fs::read(sub.join("map.pgm")).unwrap();
        assert!(pgm.starts_with(b"P5"));
        assert!(pgm.ends_with(&b.pgm_bytes()[b.pgm_bytes().len() - 64..]));
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(sub.join("building.json")).unwrap())
                .unwrap();
        assert_eq!(json["style"], style.name());
        assert_eq!(json["params"]["seed"], 3);
        assert_eq!(json["rooms"].as_array().unwrap().len(), b.rooms.len());
        assert_eq!(json["doors"].as_array().unwrap().len(), b.doors.len());
        assert!(json["fairness"]["robot_components"] == 1);
        assert!(json["start_region_m"]["x_min_m"].is_number());
        // The written params regenerate the same map.
        let p: GenParams = serde_json::from_value(json["params"].clone()).unwrap();
        assert_eq!(gen(&p).pgm_bytes(), b.pgm_bytes());
    }
    let b = gen(&GenParams::new(1, Style::House));
    assert!(matches!(
        write_map_server(&b, dir.path(), "a/b"),
        Err(GenError::BadName { .. })
    ));
}

#[test]
fn default_starts_fit_3_and_16_robots_and_8_fit_the_start_region() {
    for p in cases() {
        let b = gen(&p);
        let w = b.to_world();
        // `default_starts` checks every cell's disc: one seed per style and size is enough.
        let counts: &[usize] = if p.seed == 1 { &[3, 16] } else { &[] };
        for &n in counts {
            let s = default_starts(&w, None, n, p.seed, ROBOT_RADIUS_M)
                .unwrap_or_else(|e| panic!("{} {n} robots: {e}", what(&b)));
            assert_eq!(s.len(), n);
        }
        let pts = b
            .suggested_starts(8)
            .unwrap_or_else(|e| panic!("{}: {e}", what(&b)));
        let poses: Vec<Pose2> = pts.iter().map(|&(x, y)| Pose2::new(x, y, 0.0)).collect();
        validate_starts(&w, &poses, ROBOT_RADIUS_M).unwrap_or_else(|e| panic!("{}: {e}", what(&b)));
        for &(x, y) in &pts {
            assert!(b.start_region_m.contains(x, y), "{}", what(&b));
        }
    }
    let b = gen(&GenParams::new(1, Style::Maze).with_size(10.0, 10.0));
    assert!(matches!(
        b.suggested_starts(10_000),
        Err(GenError::TooManyStarts { .. })
    ));
}

#[test]
fn sixty_metre_worlds_generate() {
    // No time limit here (speed belongs to benches/generate.rs); this shows the size works.
    for style in STYLES {
        let t = std::time::Instant::now();
        let b = gen(&GenParams::new(9, style).with_size(60.0, 60.0));
        println!(
            "{style} 60 × 60 m: {} rooms, {} doors, {} items in {:?}",
            b.rooms.len(),
            b.doors.len(),
            b.clutter.len(),
            t.elapsed()
        );
        assert_eq!(b.grid, [1200, 1200]);
        assert!(b.fairness.is_fair());
    }
}

#[test]
fn narrow_door_scenario_is_a_narrow_door_at_a_cluttered_corridor_end() {
    for seed in 0..8 {
        let b = narrow_door_scenario(seed).unwrap();
        let f = b
            .features
            .narrow_door
            .as_ref()
            .unwrap_or_else(|| panic!("seed {seed}"));
        let room = b.room_behind_narrow_door().unwrap();
        assert_eq!(room.id, f.room);
        assert_eq!(
            room.doors,
            vec![f.door],
            "seed {seed}: the room has other doors"
        );
        assert!(room.open_to.is_empty());
        let door = &b.doors[f.door];
        assert!(
            door.width_m >= 0.7 - 1e-9 && door.width_m <= 0.8 + 1e-9,
            "seed {seed}: {}",
            door.width_m
        );
        assert!(door.rooms.contains(&f.corridor));
        assert_eq!(b.rooms[f.corridor].kind, RoomKind::Corridor);
        // The door closes the corridor's end.
        assert!(
            f.distance_to_corridor_end_m < 1e-9,
            "seed {seed}: {}",
            f.distance_to_corridor_end_m
        );
        let in_corridor = b.clutter.iter().filter(|c| c.room == f.corridor).count();
        assert!(
            in_corridor >= 3,
            "seed {seed}: {in_corridor} items in the corridor"
        );
        // The team starts in the hall, away from the target room.
        assert_ne!(b.start_room, f.room);
        assert!(b.fairness.is_fair());
    }
}

#[test]
fn hard_features_appear_regularly() {
    let (mut narrow, mut grazing, mut total) = (0, 0, 0);
    for style in [Style::Office, Style::House, Style::Warehouse, Style::Mixed] {
        for seed in 0..6 {
            let b = gen(&GenParams::new(seed, style));
            total += 1;
            for (f, kind) in [
                (&b.features.narrow_door, "narrow"),
                (&b.features.grazing_door, "grazing"),
            ] {
                let Some(f) = f else { continue };
                let room = &b.rooms[f.room];
                assert_eq!(
                    room.doors,
                    vec![f.door],
                    "{} {kind}: more than one door",
                    what(&b)
                );
                assert!(room.open_to.is_empty());
                assert_ne!(f.room, b.start_room, "{} {kind}", what(&b));
                assert!(
                    b.rooms[f.corridor].kind.is_corridor(),
                    "{} {kind}",
                    what(&b)
                );
                assert!(b.doors[f.door].rooms.contains(&f.corridor));
            }
            if let Some(f) = &b.features.narrow_door {
                narrow += 1;
                assert!(
                    f.width_m <= b.params.door_width_m.0 + 0.1 + 1e-9,
                    "{}",
                    what(&b)
                );
                assert!(f.distance_to_corridor_end_m <= 2.5 + 1e-9, "{}", what(&b));
                // Cluttered near the door.
                let (dx, dy) = (b.doors[f.door].center_m[0], b.doors[f.door].center_m[1]);
                let near = b
                    .clutter
                    .iter()
                    .filter(|c| c.room == f.corridor)
                    .filter(|c| {
                        let (x, y) = c.rect_m.center_m();
                        (x - dx).hypot(y - dy) < 7.5
                    })
                    .count();
                assert!(near >= 1, "{}: no clutter by the narrow door", what(&b));
            }
            if let Some(f) = &b.features.grazing_door {
                grazing += 1;
                assert!(f.distance_to_corridor_end_m >= 3.0 - 1e-9, "{}", what(&b));
                let c = &b.rooms[f.corridor].rect_m;
                assert!(c.width_m().max(c.height_m()) >= 8.0 - 1e-9);
            }
        }
    }
    println!("narrow {narrow}/{total}, grazing {grazing}/{total}");
    assert!(
        narrow * 4 >= total * 3 && grazing * 4 >= total * 3,
        "narrow {narrow}, grazing {grazing} of {total}"
    );
    // They can be switched off.
    let b = gen(&GenParams {
        hard_features: false,
        ..GenParams::new(1, Style::Office)
    });
    assert!(b.features.narrow_door.is_none() && b.features.grazing_door.is_none());
}

#[test]
fn loops_and_dead_ends() {
    for p in cases() {
        let b = gen(&p);
        if b.size_m[0].max(b.size_m[1]) >= 20.0 {
            assert!(b.room_graph_cycles >= 1, "{}: no loop", what(&b));
            assert!(
                b.fairness.loops >= 1,
                "{}: no loop measured on the grid",
                what(&b)
            );
            assert!(!b.dead_end_rooms.is_empty(), "{}: no dead end", what(&b));
        }
    }
    // The maze has dead-end corridor cells.
    let b = gen(&GenParams::new(2, Style::Maze).with_size(30.0, 30.0));
    assert!(
        b.dead_end_rooms
            .iter()
            .filter(|&&r| b.rooms[r].kind == RoomKind::MazeCell)
            .count()
            >= 5
    );
}

#[test]
fn clutter_is_tables_on_thin_legs_shelves_and_boxes() {
    let mut kinds = std::collections::BTreeSet::new();
    for style in STYLES {
        for seed in 0..3 {
            let b = gen(&GenParams::new(seed, style));
            let res = b.resolution_m;
            for c in &b.clutter {
                kinds.insert(format!("{:?}", c.kind));
                let r = &c.rect_m;
                let cell =
                    |x: f64, y: f64| b.cell((x / res).floor() as i64, (y / res).floor() as i64);
                let h = res / 2.0;
                match c.kind {
                    ClutterKind::Table | ClutterKind::Desk => {
                        // One-cell legs in the corners, free between and under.
                        for (x, y) in [
                            (r.x_min_m + h, r.y_min_m + h),
                            (r.x_max_m - h, r.y_min_m + h),
                            (r.x_min_m + h, r.y_max_m - h),
                            (r.x_max_m - h, r.y_max_m - h),
                        ] {
                            assert_eq!(cell(x, y), Cell::Clutter, "{}", what(&b));
                        }
                        assert_eq!(cell(r.x_min_m + 3.0 * h, r.y_min_m + h), Cell::Free);
                        assert_eq!(cell(r.x_min_m + h, r.y_min_m + 3.0 * h), Cell::Free);
                        let (mx, my) = r.center_m();
                        assert_eq!(cell(mx, my), Cell::Free, "{}: under the table", what(&b));
                    }
                    ClutterKind::Shelf | ClutterKind::ShelfRow => {
                        let (a, d) = (r.width_m().max(r.height_m()), r.width_m().min(r.height_m()));
                        assert!(
                            a >= 2.0 * d && d <= 1.2 + 1e-9,
                            "{}: shelf {a} × {d}",
                            what(&b)
                        );
                    }
                    _ => {}
                }
            }
        }
    }
    for k in [
        "Table", "Desk", "Shelf", "ShelfRow", "Box", "Cabinet", "Bed",
    ] {
        assert!(kinds.contains(k), "no {k}: {kinds:?}");
    }
    // Density 0: nothing.
    let b = gen(&GenParams {
        clutter_density: 0.0,
        ..GenParams::new(1, Style::Office)
    });
    assert!(b.clutter.is_empty());
}

#[test]
fn mixed_puts_styles_side_by_side() {
    let b = gen(&GenParams::new(4, Style::Mixed).with_size(50.0, 30.0));
    assert!(b.zones.len() >= 2, "{:?}", b.zones);
    assert!(b.zones.windows(2).all(|z| z[0].style != z[1].style));
    assert!(b.rooms.iter().any(|r| r.zone == 1));
    let b = gen(&GenParams::new(4, Style::Mixed).with_size(15.0, 12.0));
    assert_eq!(b.zones.len(), 1);
    assert_ne!(b.zones[0].style, Style::Mixed);
}

#[test]
fn bad_parameters_are_refused_before_drawing() {
    let e = generate(&GenParams::new(1, Style::House).with_size(5.0, 12.0)).unwrap_err();
    assert!(matches!(e, GenError::SizeOutOfRange { .. }), "{e}");
    let e = generate(&GenParams {
        door_width_m: (1.2, 0.7),
        ..GenParams::default()
    })
    .unwrap_err();
    assert!(e.to_string().contains("door_width_m"), "{e}");
}

#[test]
fn any_valid_parameters_give_a_fair_building() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
    let range = |lo: f64, hi: f64, rng: &mut rand_chacha::ChaCha8Rng| {
        let (a, b) = (rng.gen_range(lo..=hi), rng.gen_range(lo..=hi));
        (a.min(b), a.max(b))
    };
    for k in 0..40u64 {
        let door = range(0.6, 1.5, &mut rng);
        let p = GenParams {
            seed: k,
            style: Style::ALL[k as usize % Style::ALL.len()],
            size_m: Some((rng.gen_range(10.0..=40.0), rng.gen_range(10.0..=40.0))),
            door_width_m: door,
            narrow_door_fraction: rng.gen_range(0.0..=1.0),
            wall_thickness_m: range(0.05, 0.3, &mut rng),
            corridor_width_m: range(1.0, 3.0, &mut rng),
            maze_corridor_m: range(0.8, 3.0, &mut rng),
            room_size_m: {
                let lo = rng.gen_range(door.1 + 0.4..=5.0);
                (lo, rng.gen_range(lo..=9.0))
            },
            clutter_density: rng.gen_range(0.0..=1.0),
            loop_probability: rng.gen_range(0.0..=1.0),
            hard_features: rng.gen_bool(0.7),
            robot_clearance_m: rng.gen_range(0.1..=0.2),
            min_passage_m: 0.0,
            ..GenParams::default()
        };
        let p = GenParams {
            min_passage_m: rng.gen_range(2.0 * p.robot_clearance_m + 0.05..=door.0),
            ..p
        };
        p.validate().unwrap();
        let b = gen(&p);
        let r = check_world(&b.to_world(), p.robot_clearance_m, p.min_passage_m);
        assert!(r.is_fair(), "{p:?}: {}", r.problems());
        // Within the range, rounded inward to cells (a range under one cell: its middle).
        let slack = if door.1 - door.0 < p.resolution_m {
            p.resolution_m
        } else {
            1e-9
        };
        for d in b.doors.iter().filter(|d| d.kind == DoorKind::Door) {
            assert!(
                d.width_m >= door.0 - slack && d.width_m <= door.1 + slack,
                "{p:?}: door {}",
                d.width_m
            );
        }
    }
}

#[test]
fn the_seeded_size_stays_in_the_style_range() {
    for style in Style::ALL {
        let (lo, hi) = style.default_size_range_m();
        for seed in 0..20 {
            let b = gen(&GenParams::new(seed, style));
            for s in b.size_m {
                assert!(s >= lo - 1e-9 && s <= hi + 1e-9, "{style} seed {seed}: {s}");
            }
            assert_eq!(b.params.size_m, Some((b.size_m[0], b.size_m[1])));
        }
    }
}

/// Statistics over many seeds (attempts, features, loops); not run by default.
#[test]
#[ignore]
fn sweep() {
    for style in Style::ALL {
        let (mut attempts, mut narrow, mut grazing, mut worst) = (0u32, 0, 0, 0u32);
        let n = 60;
        let t = std::time::Instant::now();
        for seed in 0..n {
            let b = gen(&GenParams::new(seed, style));
            attempts += b.attempt;
            worst = worst.max(b.attempt);
            narrow += b.features.narrow_door.is_some() as usize;
            grazing += b.features.grazing_door.is_some() as usize;
        }
        println!(
            "{style}: redraws {attempts} (worst {worst}), narrow {narrow}/{n}, grazing {grazing}/{n}, {:?} each",
            t.elapsed() / n as u32
        );
    }
}

/// Writes PPM previews to $GEN_PREVIEW_DIR (for looking at worlds; not run by default).
/// `GEN_PREVIEW="office:1:40x30,maze:2"` picks style, seed and optional size.
#[test]
#[ignore]
fn render_previews() {
    let Ok(dir) = std::env::var("GEN_PREVIEW_DIR") else {
        return;
    };
    let dir = std::path::PathBuf::from(dir);
    std::fs::create_dir_all(&dir).unwrap();
    let spec = std::env::var("GEN_PREVIEW").unwrap_or_else(|_| "office:1:40x30".into());
    for item in spec.split(',') {
        let parts: Vec<&str> = item.split(':').collect();
        let style: Style = parts[0].parse().unwrap();
        let seed: u64 = parts[1].parse().unwrap();
        let mut p = GenParams::new(seed, style);
        if let Some(s) = parts.get(2) {
            let (w, h) = s.split_once('x').unwrap();
            p = p.with_size(w.parse().unwrap(), h.parse().unwrap());
        }
        let t = std::time::Instant::now();
        let b = gen(&p);
        eprintln!(
            "{item}: {:?} attempt {} zones {:?} rooms {} doors {} clutter {} loops {} cycles {} dead {} narrow {:?} grazing {:?} in {:?}",
            b.size_m,
            b.attempt,
            b.zones.iter().map(|z| z.style).collect::<Vec<_>>(),
            b.rooms.len(),
            b.doors.len(),
            b.clutter.len(),
            b.fairness.loops,
            b.room_graph_cycles,
            b.dead_end_rooms.len(),
            b.features.narrow_door.as_ref().map(|f| (f.room, f.width_m)),
            b.features.grazing_door.as_ref().map(|f| (f.room, f.distance_to_corridor_end_m)),
            t.elapsed()
        );
        let name = item.replace(':', "_");
        std::fs::write(dir.join(format!("{name}.ppm")), b.preview_ppm(1)).unwrap();
        write_map_server(&b, &dir.join(&name), "map").unwrap();
    }
}
