//! True doorways of a world, found on its ground-truth grid (issue 13, item 1): the narrow
//! openings of a wall a map must keep open, for `doorways_closed`.
//!
//! A doorway is a short, axis-aligned passage through a wall. On every grid line of one
//! axis (rows for gaps along x, columns for gaps along y):
//!
//! 1. **Constricted segment**: a maximal run of free cells, solid at both ends, whose width
//!    is within [`MIN_WIDTH_M`, `MAX_WIDTH_M`] (0.6–1.5 m); each jamb is solid for at
//!    least [`JAMB_M`] (0.15 m) outward along the line, and one of them belongs to a solid
//!    structure (8-connected) at least [`STRUCTURE_M`] (0.5 m) across — so the gap between
//!    two chair legs or posts is no doorway, the one beside the corner pillar between two
//!    doors is.
//! 2. **Passage**: segments of consecutive lines whose two ends each move by at most one
//!    cell are one passage (the gap through the wall's thickness).
//! 3. **Short**: the passage is at most [`MAX_DEPTH_M`] (0.3 m, twice the generator's
//!    thickest wall) long — a corridor, or the gap beside a deep shelf, is longer.
//! 4. **Open on both sides**: past each end of the passage, the cells across its span are
//!    free for [`CLEAR_M`] (0.3 m, the robot's approach).
//! 5. **Through a wall**: a jamb *ends* when, on the first line past both ends of the
//!    passage, the free run goes on at least [`WIDEN_M`] (0.1 m, the generator's shortest
//!    jamb) beyond it. Both jambs end (a door in a wall), or one ends and is a wall end — a
//!    run of solid at least [`WALL_END_M`] (0.5 m) long along the gap's line, at most
//!    [`WALL_END_DEPTH_M`] (0.2 m) thick — while the other goes on (the gap between a
//!    wall's end and a crossing wall). The gap between a box or a cabinet and a wall that
//!    goes on is none.
//!
//! Diagonal doorways are not found (the worlds here are axis-aligned). The generator's
//! `building.json` lists the doors it carved; the tests check the detector against it.

use world_server::world::World;

/// Narrowest opening counted (issue 13: gaps ≥ 0.6 m between walls).
pub const MIN_WIDTH_M: f64 = 0.6;
/// Widest opening counted as a doorway (wider ones are openings of a room, not doors).
pub const MAX_WIDTH_M: f64 = 1.5;
/// Longest passage through the wall.
pub const MAX_DEPTH_M: f64 = 0.3;
/// Solid extent of each jamb along the gap's line.
pub const JAMB_M: f64 = 0.15;
/// Free depth in front of each end of the passage.
pub const CLEAR_M: f64 = 0.3;
/// How far the first line past each end must go on beyond a jamb for the jamb to end.
pub const WIDEN_M: f64 = 0.1;
/// Smallest extent (longer side of the bounding box) of the solid structure of a jamb.
pub const STRUCTURE_M: f64 = 0.5;
/// Shortest wall end beside a gap whose other side is a wall that goes on.
pub const WALL_END_M: f64 = 0.5;
/// Thickest wall end beside such a gap (a wall, not a cabinet).
pub const WALL_END_DEPTH_M: f64 = 0.2;

/// The axis along which a robot passes through a doorway.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PassageAxis {
    /// Through a wall running along y (gap cells on a column).
    X,
    /// Through a wall running along x (gap cells on a row).
    Y,
}

impl PassageAxis {
    pub fn as_str(self) -> &'static str {
        match self {
            PassageAxis::X => "x",
            PassageAxis::Y => "y",
        }
    }
}

/// One true doorway.
#[derive(Debug, Clone, PartialEq)]
pub struct Doorway {
    /// The free cells of the gap (indices into `world.occupied`), line by line.
    pub cells: Vec<usize>,
    /// Centre of the gap in `world`, metres.
    pub center_m: (f64, f64),
    /// Narrowest free width between the jambs, metres.
    pub width_m: f64,
    /// Passage length through the wall, metres.
    pub depth_m: f64,
    pub axis: PassageAxis,
}

/// A grid seen along one passage axis: `u` runs along the gap, `v` through the wall.
struct Lines<'a> {
    world: &'a World,
    axis: PassageAxis,
    /// Per solid cell: its structure is at least [`STRUCTURE_M`] across.
    big: &'a [bool],
}

impl Lines<'_> {
    /// (cells along the gap, lines).
    fn dims(&self) -> (i64, i64) {
        let (w, h) = (self.world.width as i64, self.world.height as i64);
        match self.axis {
            PassageAxis::Y => (w, h),
            PassageAxis::X => (h, w),
        }
    }
    fn cell(&self, u: i64, v: i64) -> (i64, i64) {
        match self.axis {
            PassageAxis::Y => (u, v),
            PassageAxis::X => (v, u),
        }
    }
    /// Solid (outside the grid too).
    fn solid(&self, u: i64, v: i64) -> bool {
        let (cx, cy) = self.cell(u, v);
        self.world.is_occupied(cx, cy)
    }
    /// Solid and part of a large structure (outside the grid is the largest).
    fn big(&self, u: i64, v: i64) -> bool {
        let (cx, cy) = self.cell(u, v);
        match self.world.index(cx, cy) {
            Some(i) => self.big[i],
            None => true,
        }
    }
}

/// Per cell (indexed like `world.occupied`): solid and in an 8-connected solid structure
/// whose bounding box is at least `min_cells` on its longer side, or touching the grid's
/// edge (the outside is solid without end).
fn big_structures(world: &World, min_cells: i64) -> Vec<bool> {
    let (w, h) = (world.width, world.height);
    let mut label = vec![usize::MAX; w * h];
    let mut big_of = Vec::new();
    let mut stack = Vec::new();
    let mut members = Vec::new();
    for start in 0..w * h {
        if !world.occupied[start] || label[start] != usize::MAX {
            continue;
        }
        let id = big_of.len();
        label[start] = id;
        stack.push(start);
        members.clear();
        let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
        let mut edge = false;
        while let Some(i) = stack.pop() {
            members.push(i);
            let (cx, cy) = ((i % w) as i64, (i / w) as i64);
            x0 = x0.min(cx);
            y0 = y0.min(cy);
            x1 = x1.max(cx);
            y1 = y1.max(cy);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (cx + dx, cy + dy);
                    match world.index(nx, ny) {
                        None => edge = true,
                        Some(j) => {
                            if world.occupied[j] && label[j] == usize::MAX {
                                label[j] = id;
                                stack.push(j);
                            }
                        }
                    }
                }
            }
        }
        big_of.push(edge || (x1 - x0 + 1).max(y1 - y0 + 1) >= min_cells);
    }
    label
        .iter()
        .map(|&l| l != usize::MAX && big_of[l])
        .collect()
}

/// A constricted segment: free cells `u0..=u1` of line `v`.
#[derive(Debug, Clone, Copy)]
struct Segment {
    v: i64,
    u0: i64,
    u1: i64,
}

/// Cells of a length in metres, at least one (rounded to the nearest cell, with a little
/// slack so 0.6 m at 0.05 m is 12 cells).
fn cells_of(world: &World, m: f64) -> i64 {
    ((m / world.resolution_m) + 1e-6).floor().max(1.0) as i64
}

/// Every true doorway of `world` (both axes), in a deterministic order (axis, then line,
/// then position along the line).
pub fn find_doorways(world: &World) -> Vec<Doorway> {
    let big = big_structures(world, cells_of(world, STRUCTURE_M));
    let mut out = Vec::new();
    for axis in [PassageAxis::X, PassageAxis::Y] {
        out.extend(find_along(&Lines {
            world,
            axis,
            big: &big,
        }));
    }
    out
}

fn find_along(lines: &Lines) -> Vec<Doorway> {
    let world = lines.world;
    let (nu, nv) = lines.dims();
    let min_w = cells_of(world, MIN_WIDTH_M);
    let max_w = cells_of(world, MAX_WIDTH_M);
    let max_depth = cells_of(world, MAX_DEPTH_M);
    let jamb = cells_of(world, JAMB_M);
    let clear = cells_of(world, CLEAR_M);
    let widen = cells_of(world, WIDEN_M);
    let wall_end = cells_of(world, WALL_END_M);
    let wall_end_depth = cells_of(world, WALL_END_DEPTH_M);

    // 1. Constricted segments, per line.
    let mut by_line: Vec<Vec<Segment>> = Vec::with_capacity(nv as usize);
    for v in 0..nv {
        let mut segs = Vec::new();
        let mut u = 0;
        while u < nu {
            if lines.solid(u, v) {
                u += 1;
                continue;
            }
            let u0 = u;
            while u < nu && !lines.solid(u, v) {
                u += 1;
            }
            let u1 = u - 1;
            let width = u1 - u0 + 1;
            let jambs = (0..jamb).all(|k| lines.solid(u0 - 1 - k, v) && lines.solid(u1 + 1 + k, v))
                && (lines.big(u0 - 1, v) || lines.big(u1 + 1, v));
            if (min_w..=max_w).contains(&width) && jambs {
                segs.push(Segment { v, u0, u1 });
            }
        }
        by_line.push(segs);
    }

    // 2. Passages: chains of segments on consecutive lines with ends within one cell.
    let linked = |a: &Segment, b: &Segment| (a.u0 - b.u0).abs() <= 1 && (a.u1 - b.u1).abs() <= 1;
    let mut used: Vec<Vec<bool>> = by_line.iter().map(|l| vec![false; l.len()]).collect();
    let mut out = Vec::new();
    for v in 0..nv as usize {
        for k in 0..by_line[v].len() {
            if used[v][k] {
                continue;
            }
            used[v][k] = true;
            let mut chain = vec![by_line[v][k]];
            let mut line = v + 1;
            while line < nv as usize {
                let last = chain[chain.len() - 1];
                let Some(j) = (0..by_line[line].len())
                    .find(|&j| !used[line][j] && linked(&last, &by_line[line][j]))
                else {
                    break;
                };
                used[line][j] = true;
                chain.push(by_line[line][j]);
                line += 1;
            }
            // 3. Short.
            if chain.len() as i64 > max_depth {
                continue;
            }
            // 4. Open on both sides.
            let first = chain[0];
            let last = chain[chain.len() - 1];
            if !clear_past(lines, &first, -1, clear) || !clear_past(lines, &last, 1, clear) {
                continue;
            }
            // 5. Through a wall.
            let low_ends = (1..=widen).all(|k| {
                !lines.solid(first.u0 - k, first.v - 1) && !lines.solid(last.u0 - k, last.v + 1)
            });
            let high_ends = (1..=widen).all(|k| {
                !lines.solid(first.u1 + k, first.v - 1) && !lines.solid(last.u1 + k, last.v + 1)
            });
            let mid = chain[chain.len() / 2];
            let wall_end_low = (1..=wall_end).all(|k| lines.solid(mid.u0 - k, mid.v));
            let wall_end_high = (1..=wall_end).all(|k| lines.solid(mid.u1 + k, mid.v));
            let thin = chain.len() as i64 <= wall_end_depth;
            let through = (low_ends && high_ends)
                || (thin && low_ends && wall_end_low)
                || (thin && high_ends && wall_end_high);
            if through {
                out.push(doorway_of(lines, &chain));
            }
        }
    }
    out
}

/// Past `seg` in direction `dir` (±1 line): `clear` free lines across its span.
fn clear_past(lines: &Lines, seg: &Segment, dir: i64, clear: i64) -> bool {
    (1..=clear).all(|d| (seg.u0..=seg.u1).all(|u| !lines.solid(u, seg.v + dir * d)))
}

fn doorway_of(lines: &Lines, chain: &[Segment]) -> Doorway {
    let world = lines.world;
    let res = world.resolution_m;
    let mut cells = Vec::new();
    let mut u_mid_sum = 0.0;
    let mut min_width = i64::MAX;
    for s in chain {
        for u in s.u0..=s.u1 {
            let (cx, cy) = lines.cell(u, s.v);
            if let Some(i) = world.index(cx, cy) {
                cells.push(i);
            }
        }
        u_mid_sum += (s.u0 + s.u1 + 1) as f64 / 2.0;
        min_width = min_width.min(s.u1 - s.u0 + 1);
    }
    let u_mid = u_mid_sum / chain.len() as f64;
    let v_mid = (chain[0].v + chain[chain.len() - 1].v + 1) as f64 / 2.0;
    let (gx, gy) = match lines.axis {
        PassageAxis::Y => (u_mid, v_mid),
        PassageAxis::X => (v_mid, u_mid),
    };
    Doorway {
        cells,
        center_m: (world.origin_x_m + gx * res, world.origin_y_m + gy * res),
        width_m: min_width as f64 * res,
        depth_m: chain.len() as f64 * res,
        axis: lines.axis,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
pub(crate) mod tests {
    use super::*;

    /// A world from rows of text, top row first ('#' solid, anything else free), 0.05 m
    /// cells, origin (0, 0).
    pub(crate) fn world_of(rows: &[&str]) -> World {
        let (w, h) = (rows[0].len(), rows.len());
        let mut occ = vec![false; w * h];
        for (r, line) in rows.iter().enumerate() {
            assert_eq!(line.len(), w);
            let cy = h - 1 - r;
            for (cx, c) in line.chars().enumerate() {
                occ[cy * w + cx] = c == '#';
            }
        }
        World::from_grid("t", w, h, 0.05, 0.0, 0.0, occ)
    }

    /// Two rooms side by side (each `room` cells square inside), split by a wall of
    /// `thick` cells along y with a gap of `gap` cells centred at row `gap_at`.
    pub(crate) fn two_rooms(room: usize, thick: usize, gap: usize, gap_at: usize) -> World {
        let w = 2 * room + thick + 2;
        let h = room + 2;
        let mut occ = vec![false; w * h];
        for cy in 0..h {
            for cx in 0..w {
                let border = cx == 0 || cy == 0 || cx == w - 1 || cy == h - 1;
                let in_wall = (room + 1..room + 1 + thick).contains(&cx);
                let in_gap = cy >= gap_at - gap / 2 && cy < gap_at - gap / 2 + gap;
                occ[cy * w + cx] = border || (in_wall && !in_gap);
            }
        }
        World::from_grid("rooms", w, h, 0.05, 0.0, 0.0, occ)
    }

    #[test]
    fn finds_the_door_between_two_rooms() {
        // 2 × 2 m rooms, a 0.1 m wall, a 0.9 m door centred at row 20.
        let world = two_rooms(40, 2, 18, 20);
        let doors = find_doorways(&world);
        assert_eq!(doors.len(), 1, "{doors:?}");
        let d = &doors[0];
        assert_eq!(d.axis, PassageAxis::X);
        assert!((d.width_m - 0.9).abs() < 1e-9);
        assert!((d.depth_m - 0.1).abs() < 1e-9);
        // Wall columns 41..=42 → x centre 42 · 0.05; gap rows 11..=28 → y centre 20 · 0.05.
        assert!((d.center_m.0 - 2.1).abs() < 1e-9, "{:?}", d.center_m);
        assert!((d.center_m.1 - 1.0).abs() < 1e-9, "{:?}", d.center_m);
        assert_eq!(d.cells.len(), 36);
        // The same world turned by 90° finds it along the other axis.
        let t = World::from_grid(
            "t",
            world.height,
            world.width,
            0.05,
            0.0,
            0.0,
            (0..world.width * world.height)
                .map(|i| {
                    let (cx, cy) = (i % world.height, i / world.height);
                    world.is_occupied(cy as i64, cx as i64)
                })
                .collect(),
        );
        let td = find_doorways(&t);
        assert_eq!(td.len(), 1);
        assert_eq!(td[0].axis, PassageAxis::Y);
        assert!((td[0].center_m.0 - 1.0).abs() < 1e-9 && (td[0].center_m.1 - 2.1).abs() < 1e-9);
    }

    #[test]
    fn width_and_depth_limits() {
        // Too narrow (0.55 m), narrowest (0.6 m), widest (1.5 m), too wide (1.55 m).
        assert!(find_doorways(&two_rooms(40, 2, 11, 20)).is_empty());
        assert_eq!(find_doorways(&two_rooms(40, 2, 12, 20)).len(), 1);
        assert_eq!(find_doorways(&two_rooms(40, 2, 30, 20)).len(), 1);
        assert!(find_doorways(&two_rooms(40, 2, 31, 20)).is_empty());
        // A 0.3 m deep passage is a doorway, a 0.35 m one (a corridor stub) is not.
        assert_eq!(find_doorways(&two_rooms(40, 6, 18, 20)).len(), 1);
        assert!(find_doorways(&two_rooms(40, 7, 18, 20)).is_empty());
    }

    #[test]
    fn corridors_boxes_and_posts_are_no_doorways() {
        // A 1 m corridor joining two rooms is too long; a box near a wall leaves a 0.9 m gap
        // 0.5 m long; two 0.3 m posts 0.8 m apart are no wall.
        let mut rows: Vec<String> = Vec::new();
        let w = 100;
        for r in 0..60 {
            let mut line = String::new();
            for c in 0..w {
                let border = r == 0 || r == 59 || c == 0 || c == w - 1;
                // A wall along x at row 30, with a 1 m × 2 m corridor through it.
                let wall = (26..=34).contains(&r) && !(40..60).contains(&c);
                // A 0.5 m box 0.9 m from the left border in the upper room.
                let boxed = (5..15).contains(&r) && (19..29).contains(&c);
                // Two 0.3 m × 0.1 m posts 0.8 m apart in the lower room.
                let post =
                    (45..47).contains(&r) && ((56..62).contains(&c) || (78..84).contains(&c));
                line.push(if border || wall || boxed || post {
                    '#'
                } else {
                    '.'
                });
            }
            rows.push(line);
        }
        let refs: Vec<&str> = rows.iter().map(|s| s.as_str()).collect();
        let world = world_of(&refs);
        assert!(
            find_doorways(&world).is_empty(),
            "{:?}",
            find_doorways(&world)
        );
    }

    #[test]
    fn a_door_off_a_corridor_and_a_wall_end_gap() {
        // A 1.2 m corridor (rows 1..=24) along x, a room above behind a 0.1 m wall with a
        // 0.8 m door, and, further right, a wall that stops 0.7 m short of the border.
        let w = 120;
        let mut rows: Vec<String> = Vec::new();
        for r in 0..70 {
            let cy = 69 - r;
            let mut line = String::new();
            for c in 0..w {
                let border = cy == 0 || cy == 69 || c == 0 || c == w - 1;
                let wall = (25..27).contains(&cy) && !(20..36).contains(&c);
                let stub = (80..82).contains(&c) && (27..55).contains(&cy);
                line.push(if border || wall || stub { '#' } else { '.' });
            }
            rows.push(line);
        }
        let refs: Vec<&str> = rows.iter().map(|s| s.as_str()).collect();
        let world = world_of(&refs);
        let doors = find_doorways(&world);
        assert_eq!(doors.len(), 2, "{doors:?}");
        let door = doors.iter().find(|d| d.axis == PassageAxis::Y).unwrap();
        assert!((door.width_m - 0.8).abs() < 1e-9);
        assert!((door.center_m.0 - 1.4).abs() < 1e-9 && (door.center_m.1 - 1.3).abs() < 1e-9);
        let gap = doors.iter().find(|d| d.axis == PassageAxis::X).unwrap();
        assert!((gap.width_m - 0.7).abs() < 1e-9, "{gap:?}");
        assert!((gap.center_m.0 - 4.05).abs() < 1e-9 && (gap.center_m.1 - 3.1).abs() < 1e-9);
    }

    #[test]
    fn finds_the_doors_the_generator_made_and_nothing_else() {
        use world_server::generate::{generate, DoorKind, GenParams, Style};
        let near = |f: &Doorway, c: [f64; 2]| {
            (f.center_m.0 - c[0]).abs() <= 0.051 && (f.center_m.1 - c[1]).abs() <= 0.051
        };
        let mut checked = 0;
        for (seed, style, clutter) in [
            (1, Style::Office, 0.5),
            (2, Style::House, 0.5),
            (5, Style::Warehouse, 0.5),
            (6, Style::Maze, 0.5),
            (7, Style::Mixed, 0.5),
            (8, Style::Office, 0.0),
            (4, Style::NarrowDoor, 0.5),
        ] {
            let mut params = GenParams::new(seed, style);
            params.clutter_density = clutter;
            let b = generate(&params).unwrap();
            let found = find_doorways(&b.to_world());
            for d in b.doors.iter().filter(|d| d.kind == DoorKind::Door) {
                let Some(f) = found.iter().find(|f| near(f, d.center_m)) else {
                    panic!("{style} seed {seed}: door {d:?} not found among {found:?}");
                };
                assert!((f.width_m - d.width_m).abs() <= 0.051, "{d:?} vs {f:?}");
                assert_eq!(f.axis == PassageAxis::X, d.vertical_wall, "{d:?} vs {f:?}");
                checked += 1;
            }
            // Nothing else: no gap beside clutter, only (in the maze) the generator's own
            // narrow openings.
            for f in &found {
                assert!(
                    b.doors.iter().any(|d| near(f, d.center_m)),
                    "{style} seed {seed}: spurious doorway {f:?}"
                );
            }
        }
        assert!(checked >= 200, "{checked}");
    }

    #[test]
    fn the_bookstore_has_no_doorway() {
        // An open shop floor: shelves, tables and chairs, no wall with a door.
        let world = World::builtin("bookstore").unwrap();
        assert!(find_doorways(&world).is_empty());
    }
}
