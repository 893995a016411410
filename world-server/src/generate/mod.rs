//! A seeded, deterministic building generator (issue 12, item 1): rooms and corridors,
//! doorways, loops, dead ends, thin walls and clutter, written as a ROS map_server map.
//!
//! ```no_run
//! use world_server::generate::{generate, write_map_server, GenParams, Style};
//! let b = generate(&GenParams::new(7, Style::Office).with_size(40.0, 30.0))?;
//! let yaml = write_map_server(&b, std::path::Path::new("/tmp/office-7"), "map")?;
//! let world = world_server::world::World::load_yaml(&yaml)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Pipeline
//!
//! 1. **Layout** (`styles`): the grid (size / resolution cells) starts solid; the style
//!    cuts rooms as free rectangles into the interior (inside exterior walls of
//!    `wall_thickness_m.1`). Walls are the gaps left between rooms, so a wall is exactly
//!    as thick as the gap the style drew for it (each from `wall_thickness_m`).
//! 2. **Doors** (`connect`): every stretch of wall between two rooms long enough for a
//!    door and its jambs (0.1 m each side) is a candidate; a minimum spanning tree over
//!    kind-weighted random costs picks one door per needed pair (rooms prefer corridors),
//!    then each other pair gets a loop door with `loop_probability` (× 0.4 between a
//!    corridor and a room); a building ≥ 20 m with no loop gets one, between the rooms
//!    furthest apart among a few candidates. The hard features are chosen first.
//! 3. **Clutter** (`clutter`): furniture per room kind, shelf rows in warehouses, boxes
//!    along the corridor to the narrow door; every item is accepted only if the
//!    guarantees below still hold around it. Doors keep 0.6 m clear on both sides (and
//!    0.2 m past the jambs); the start region stays clear.
//! 4. **Check**: the whole grid is checked (below); a draw that fails is redrawn with
//!    the next attempt's stream of the same seed (recorded as `attempt`), up to 12 times.
//!
//! # Styles
//!
//! See [`Style`]: `house` (a hall with rooms on one or both sides and across its end,
//! back rooms behind front rooms, sometimes L-shaped), `office` (a corridor grid with
//! loops and dead-end stubs, rows of offices, meeting rooms, storage, a lobby),
//! `warehouse` (offices — with a corridor when there is room — along one long side, a
//! hall of shelf rows with a perimeter aisle and a loading zone), `maze` (an irregular
//! 1–2 m corridor grid carved depth-first, with loops, dead ends, some doorways and a
//! plaza), `mixed` (two or three zones of different styles side by side) and
//! `narrow-door` (the scenario of [`narrow_door_scenario`]).
//!
//! # Parameters
//!
//! [`GenParams`] documents every field with its limits; the defaults are:
//!
//! | field | default | meaning |
//! |---|---|---|
//! | `seed` | 0 | everything is drawn from it |
//! | `style` | office | see above |
//! | `size_m` | seeded in the style's range | outer (width, height), 10–60 m each |
//! | `resolution_m` | 0.05 | cell size |
//! | `door_width_m` | (0.7, 1.2) | free gap between wall faces |
//! | `narrow_door_fraction` | 0.3 | share of doors within 0.1 m of the minimum |
//! | `wall_thickness_m` | (0.05, 0.15) | per wall; exterior walls take the max |
//! | `corridor_width_m` | (1.2, 2.4) | corridors and halls |
//! | `maze_corridor_m` | (1.0, 2.0) | maze rows and columns |
//! | `room_size_m` | (2.5, 6.0) | room sides; a few rooms reach 1.8 × max |
//! | `clutter_density` | 0.5 | 0 empty, 0.5 nominal, 1 twice nominal |
//! | `loop_probability` | 0.15 | extra door per adjacent pair not in the tree |
//! | `hard_features` | true | narrow door behind clutter, grazing-angle door |
//! | `robot_clearance_m` | 0.15 | disc of the fairness guarantee (0.105 m + margin) |
//! | `min_passage_m` | 0.7 | clutter never narrows a passage below this |
//!
//! # Guarantees
//!
//! Checked on every generated grid ([`FairReport`], `building.json`'s `fairness`):
//!
//! * **Connected for the robot**: the cells where a disc of `robot_clearance_m` fits (the
//!   exact distance from the cell centre to every solid cell's square is ≥ the radius,
//!   as [`crate::world::World::is_free_disc`]) form one 4-connected region.
//! * **Passages stay passable**: the same holds for a disc of diameter `min_passage_m`
//!   centred on cell corners (which passes a straight gap exactly when it is at least
//!   `min_passage_m` wide): every door passes it, and clutter never narrows a corridor, a
//!   door's approach or any other way below `min_passage_m`.
//! * **No hidden pockets**: the free cells are one 4-connected region, and every free
//!   cell is within `ceil(robot_clearance_m / resolution_m) + 1` cells (Chebyshev) of a
//!   cell where the robot disc fits, so the robot can touch or see all of it.
//! * **Closed**: exterior walls surround everything; no free cell touches the grid's
//!   edge or the outside.
//! * **Doors**: every door's width is its free gap between the wall faces (jamb to
//!   jamb), within `door_width_m` (rounded inward to whole cells); the maze's full-width
//!   openings are `maze_corridor_m` wide. Every wall is 1 … `wall_thickness_m.1 /
//!   resolution_m` cells thick, at least `wall_thickness_m.0`.
//! * **Start**: the start region is a clutter-free square of up to 2.4 m in the lobby,
//!   living room, plaza or loading zone; with the default room sizes it holds 8 robots
//!   on a 0.6 m lattice ([`Building::suggested_starts`], which says so when it cannot);
//!   [`crate::starts::default_starts`] works on every generated map (tested for 3 and
//!   16 robots).
//! * **Loops**: a building ≥ 20 m across has at least one loop (a room-graph cycle,
//!   also counted on the grid as `fairness.loops`) and at least one dead-end room.
//! * **Deterministic**: the same parameters give a byte-identical PGM and JSON (one
//!   ChaCha8 stream per stage, no hash-map order).
//!
//! # Output
//!
//! [`write_map_server`] writes `DIR/{name}.pgm` (binary P5: free 254, walls and clutter
//! 0, outside 205 — unknown, solid for `World`), `DIR/{name}.yaml` (`image`,
//! `resolution`, `origin: [0.0, 0.0, 0.0]`, `negate: 0`, `occupied_thresh: 0.65`,
//! `free_thresh: 0.196`) and `DIR/building.json`: the resolved parameters, zones, rooms
//! (kind, rectangle in metres, doors), doors (rooms, centre, width, wall thickness),
//! clutter, the start region, room-graph cycles, dead-end rooms, the features (e.g.
//! `features.narrow_door.room`, "the room behind the narrow door") and the fairness
//! figures, including `loops` (obstacles with a wall a robot can drive around).
//!
//! # For the command line
//!
//! `Style` parses from its name (`FromStr`, `Display`), [`parse_size_m`] reads
//! `--size-m W,H`, [`parse_seeds`] reads `--generated-seeds A..B`, `GenParams` is a
//! serde struct with defaults and `deny_unknown_fields` (a config file, or the
//! `params` of a `building.json`, regenerates the same map) and [`Building::name`] is
//! `"{style}-s{seed}"`. [`Building::preview_ppm`] draws a colour picture for reports.

mod building;
mod clutter;
mod connect;
mod fair;
mod geom;
mod params;
mod plan;
mod preview;
mod styles;
#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests may unwrap
mod tests;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use building::{
    write_map_server, Building, ClutterInfo, DoorInfo, FeatureDoor, Features, RectM, RoomInfo,
    ZoneInfo, PGM_FREE, PGM_OCCUPIED, PGM_OUTSIDE,
};
pub use clutter::ClutterKind;
pub use connect::DoorKind;
pub use fair::{check_world, FairReport};
pub use geom::{Cell, Rect};
pub use params::{parse_seeds, parse_size_m, GenError, GenParams, Style, SIZE_RANGE_M};
pub use plan::RoomKind;

use building::tidy;
use geom::Canvas;
use plan::{CellParams, Ctx, Plan};

/// Draws of one seed tried before giving up.
pub const MAX_ATTEMPTS: u32 = 12;

/// Generates the building of `params` (validated first).
pub fn generate(params: &GenParams) -> Result<Building, GenError> {
    params.validate()?;
    let mut p = params.clone();
    p.size_m = Some(resolve_size(params));
    let mut last = String::new();
    for attempt in 0..MAX_ATTEMPTS {
        match build(&p, attempt) {
            Ok(b) => return Ok(b),
            Err(reason) => last = reason,
        }
    }
    Err(GenError::Unfair {
        style: p.style,
        seed: p.seed,
        attempts: MAX_ATTEMPTS,
        reason: last,
    })
}

/// The narrow-doorway scenario at `seed` (default parameters, seeded size 12–20 m): a
/// start hall, a corridor cluttered along its length and, at its end, a room whose only
/// door is 0.7–0.8 m wide — `features.narrow_door` of the result.
pub fn narrow_door_scenario(seed: u64) -> Result<Building, GenError> {
    generate(&GenParams::new(seed, Style::NarrowDoor))
}

/// One ChaCha8 stream per (seed, attempt, stage), so stages do not shift each other.
fn stage_rng(seed: u64, attempt: u32, stage: u64) -> ChaCha8Rng {
    let mut z = seed
        ^ (attempt as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ stage.wrapping_mul(0xD1B5_4A32_D192_ED03);
    // splitmix64 finalizer
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ChaCha8Rng::seed_from_u64(z ^ (z >> 31))
}

/// The given size, or one drawn from the seed in the style's range (aspect ≤ 2.5,
/// multiples of 0.5 m).
fn resolve_size(p: &GenParams) -> (f64, f64) {
    if let Some(s) = p.size_m {
        return s;
    }
    let (lo, hi) = p.style.default_size_range_m();
    let mut rng = stage_rng(p.seed, 0, 0);
    let half = |v: f64| (v * 2.0).round() / 2.0;
    let w = half(rng.gen_range(lo..=hi));
    let h = half(rng.gen_range(lo.max(w / 2.5)..=hi.min(w * 2.5)));
    (w, h)
}

fn build(p: &GenParams, attempt: u32) -> Result<Building, String> {
    let c = CellParams::new(p);
    let (w_m, h_m) = p.size_m.unwrap_or(SIZE_RANGE_M);
    let (w, h) = ((w_m / c.res).round() as i32, (h_m / c.res).round() as i32);
    let mut cx = Ctx {
        rng: stage_rng(p.seed, attempt, 1),
        c,
        p: p.clone(),
    };
    let mut canvas = Canvas::new(w, h, Cell::Wall);
    let interior = canvas.bounds().expand(-c.ext_wall);
    let mut plan = Plan::default();
    styles::plan(p.style, interior, 0, true, &mut cx, &mut plan);
    for (i, r) in plan.rooms.iter().enumerate() {
        if r.rect.is_empty() || !interior.contains_rect(&r.rect) {
            return Err(format!("room {i} {:?} is outside the interior", r.rect));
        }
    }
    for r in &plan.outside {
        canvas.fill(*r, Cell::Outside);
    }
    for r in &plan.rooms {
        canvas.fill(r.rect, Cell::Free);
    }
    cx.rng = stage_rng(p.seed, attempt, 2);
    let conns = connect::connect(&mut canvas, &plan, &mut cx)?;
    let (uw, uh) = (w as usize, h as usize);
    let (rr, rp, reach) = fair::radii(p.robot_clearance_m, p.min_passage_m, c.res);
    let solid = canvas.solid_mask();
    let cr = fair::clearance_mask(&solid, uw, uh, rr);
    let cp = fair::passage_mask(&solid, uw, uh, rp);
    let structural = fair::report_masks(&solid, &cr, &cp, None, uw, uh, reach);
    if !structural.is_fair() {
        return Err(format!("walls and doors: {}", structural.problems()));
    }
    let start_room = plan.start_room.unwrap_or(0);
    let start = plan.start_region.unwrap_or_else(|| {
        let r = plan.rooms[start_room].rect;
        let s = c.m(2.4).min(r.w() - c.m(0.6)).min(r.h() - c.m(0.6)).max(1);
        let (x, y) = r.center();
        let (x0, y0) = (x as i32 - s / 2, y as i32 - s / 2);
        Rect::new(x0, y0, x0 + s, y0 + s)
    });
    cx.rng = stage_rng(p.seed, attempt, 3);
    let placed = clutter::furnish(&mut canvas, (cr, cp), &plan, &conns, start, &mut cx);
    let solid = canvas.solid_mask();
    let wall: Vec<bool> = canvas.cells.iter().map(|&c| c == Cell::Wall).collect();
    let report = fair::report(
        &solid,
        Some(&wall),
        uw,
        uh,
        p.robot_clearance_m,
        p.min_passage_m,
        c.res,
    );
    if !report.is_fair() {
        return Err(format!("with clutter: {}", report.problems()));
    }
    if let Some((x, y)) = open_cell(&canvas) {
        return Err(format!("free cell ({x}, {y}) touches the outside"));
    }
    Ok(describe(
        p, attempt, canvas, &plan, &conns, &placed, start, start_room, report,
    ))
}

/// A free cell on the grid's edge or next to the outside, if any.
fn open_cell(canvas: &Canvas) -> Option<(i32, i32)> {
    for y in 0..canvas.h {
        for x in 0..canvas.w {
            if canvas.get(x, y) != Cell::Free {
                continue;
            }
            let edge = x == 0 || y == 0 || x + 1 == canvas.w || y + 1 == canvas.h;
            let out = [(1, 0), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .any(|(dx, dy)| canvas.get(x + dx, y + dy) == Cell::Outside);
            if edge || out {
                return Some((x, y));
            }
        }
    }
    None
}

#[allow(clippy::too_many_arguments)]
fn describe(
    p: &GenParams,
    attempt: u32,
    canvas: Canvas,
    plan: &Plan,
    conns: &connect::Connections,
    placed: &[clutter::Placed],
    start: Rect,
    start_room: usize,
    fairness: FairReport,
) -> Building {
    let res = p.resolution_m;
    let doors: Vec<DoorInfo> = conns
        .doors
        .iter()
        .enumerate()
        .map(|(id, d)| {
            let (cx, cy) = d.rect.center();
            DoorInfo {
                id,
                rooms: [d.a, d.b],
                kind: d.kind,
                center_m: [tidy(cx * res), tidy(cy * res)],
                width_m: tidy(d.width as f64 * res),
                wall_thickness_m: tidy(d.wall_cells() as f64 * res),
                vertical_wall: d.vertical_wall,
                rect_m: RectM::of(d.rect, res),
                rect: d.rect,
            }
        })
        .collect();
    let rooms: Vec<RoomInfo> = plan
        .rooms
        .iter()
        .enumerate()
        .map(|(id, r)| RoomInfo {
            id,
            kind: r.kind,
            zone: r.zone,
            rect_m: RectM::of(r.rect, res),
            rect: r.rect,
            area_m2: tidy(r.rect.area() as f64 * res * res),
            doors: doors
                .iter()
                .filter(|d| d.rooms.contains(&id))
                .map(|d| d.id)
                .collect(),
            open_to: plan
                .links
                .iter()
                .filter(|l| l.kind == plan::LinkKind::Open && (l.a == id || l.b == id))
                .map(|l| if l.a == id { l.b } else { l.a })
                .collect(),
        })
        .collect();
    let dead_end_rooms = rooms
        .iter()
        .filter(|r| r.doors.len() + r.open_to.len() == 1)
        .map(|r| r.id)
        .collect();
    let feature = |f: Option<(usize, usize, usize)>| {
        let (room, door, corridor) = f?;
        let d = doors.get(door)?;
        let cr = plan.rooms.get(corridor)?.rect;
        let (dx, dy) = d.rect.center();
        let dist = if cr.h() > cr.w() {
            (dy - cr.y0 as f64).min(cr.y1 as f64 - dy)
        } else {
            (dx - cr.x0 as f64).min(cr.x1 as f64 - dx)
        };
        Some(FeatureDoor {
            room,
            door,
            corridor,
            width_m: d.width_m,
            distance_to_corridor_end_m: tidy(dist.max(0.0) * res),
        })
    };
    let features = Features {
        narrow_door: feature(conns.narrow),
        grazing_door: feature(conns.grazing),
    };
    let free = canvas.cells.iter().filter(|&&c| c == Cell::Free).count();
    Building {
        generator: "seal-swarm world generator 1",
        params: p.clone(),
        style: p.style,
        zones: plan
            .zones
            .iter()
            .map(|&(style, r)| ZoneInfo {
                style,
                rect_m: RectM::of(r, res),
            })
            .collect(),
        size_m: [tidy(canvas.w as f64 * res), tidy(canvas.h as f64 * res)],
        resolution_m: res,
        grid: [canvas.w as usize, canvas.h as usize],
        attempt,
        clutter: placed
            .iter()
            .map(|c| ClutterInfo {
                kind: c.kind,
                room: c.room,
                rect_m: RectM::of(c.bbox, res),
            })
            .collect(),
        rooms,
        doors,
        start_region_m: RectM::of(start, res),
        start_room,
        room_graph_cycles: conns.cycles,
        dead_end_rooms,
        features,
        free_area_m2: tidy(free as f64 * res * res),
        fairness,
        width: canvas.w as usize,
        height: canvas.h as usize,
        cells: canvas.cells,
    }
}
