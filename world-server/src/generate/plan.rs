//! The layout stage's product: rooms as free rectangles, pre-decided links between them,
//! and the context (seeded RNG, lengths in cells) every style draws with.
//!
//! A building is solid inside its footprint except for the rooms' rectangles; the walls
//! are the gaps the styles leave between rooms, so a wall's thickness is simply the gap.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::geom::{split_run, Rect};
use super::params::{GenParams, Style};

/// What a space is used for; drives door preferences and furniture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RoomKind {
    Corridor,
    /// A house's hall (a corridor).
    Hall,
    Lobby,
    Office,
    Meeting,
    Storage,
    Living,
    Kitchen,
    Bedroom,
    Bath,
    /// A warehouse's shelf hall.
    Warehouse,
    MazeCell,
    /// The maze's open start area.
    Plaza,
}

impl RoomKind {
    /// Corridor-like: rooms prefer their door here; candidates for the hard features.
    pub fn is_corridor(self) -> bool {
        matches!(self, RoomKind::Corridor | RoomKind::Hall)
    }
    /// An ordinary room that may be the one behind a hard-feature door.
    pub fn is_room(self) -> bool {
        matches!(
            self,
            RoomKind::Office
                | RoomKind::Meeting
                | RoomKind::Storage
                | RoomKind::Living
                | RoomKind::Kitchen
                | RoomKind::Bedroom
                | RoomKind::Bath
        )
    }
    pub fn is_maze(self) -> bool {
        matches!(self, RoomKind::MazeCell | RoomKind::Plaza)
    }
}

#[derive(Debug, Clone)]
pub struct PlanRoom {
    pub rect: Rect,
    pub kind: RoomKind,
    pub zone: usize,
}

/// How a pre-decided link joins two rooms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LinkKind {
    /// The rectangles touch or overlap: their union is one open space.
    Open,
    /// A full-width opening carved through the wall (maze passages).
    Opening(Rect),
    /// A doorway carved through the wall (width within the door range).
    Door(Rect),
}

#[derive(Debug, Clone, Copy)]
pub struct Link {
    pub a: usize,
    pub b: usize,
    pub kind: LinkKind,
}

/// A warehouse area to fill with shelf rows.
#[derive(Debug, Clone, Copy)]
pub struct Shelving {
    pub room: usize,
    pub area: Rect,
    pub rows_along_x: bool,
}

#[derive(Debug, Clone, Default)]
pub struct Plan {
    pub rooms: Vec<PlanRoom>,
    pub links: Vec<Link>,
    /// Rectangles painted as outside (an L-shaped footprint's missing corner).
    pub outside: Vec<Rect>,
    /// `(style, interior rectangle)` of each zone.
    pub zones: Vec<(Style, Rect)>,
    /// The room the team starts in.
    pub start_room: Option<usize>,
    /// The start region (kept free of clutter); the start room's centre when `None`.
    pub start_region: Option<Rect>,
    /// Rectangles kept free of clutter (a loading zone).
    pub keep_free: Vec<Rect>,
    pub shelving: Vec<Shelving>,
    /// `(corridor, room)`: the room's only door must be narrow, in the wall it shares
    /// with the corridor (the scenario style).
    pub forced_narrow: Option<(usize, usize)>,
}

impl Plan {
    pub fn room(&mut self, rect: Rect, kind: RoomKind, zone: usize) -> usize {
        self.rooms.push(PlanRoom { rect, kind, zone });
        self.rooms.len() - 1
    }
    pub fn link(&mut self, a: usize, b: usize, kind: LinkKind) {
        self.links.push(Link { a, b, kind });
    }
}

/// Lengths of [`GenParams`] in cells.
#[derive(Debug, Clone, Copy)]
pub struct CellParams {
    pub res: f64,
    pub door: (i32, i32),
    /// Upper end of the narrow doors, `door.0 + 0.1 m`.
    pub narrow_max: i32,
    pub wall: (i32, i32),
    pub ext_wall: i32,
    pub corridor: (i32, i32),
    pub maze: (i32, i32),
    pub room: (i32, i32),
    /// Wall left beside each door (and between two doors' sides), cells.
    pub jamb: i32,
}

/// `(ceil(min), floor(max))` in cells; a range narrower than a cell collapses on its
/// middle.
fn cell_range((lo, hi): (f64, f64), res: f64) -> (i32, i32) {
    let a = (lo / res - 1e-6).ceil() as i32;
    let b = (hi / res + 1e-6).floor() as i32;
    if a <= b {
        (a.max(1), b.max(1))
    } else {
        let m = ((lo + hi) / 2.0 / res).round().max(1.0) as i32;
        (m, m)
    }
}

impl CellParams {
    pub fn new(p: &GenParams) -> CellParams {
        let res = p.resolution_m;
        let door = cell_range(p.door_width_m, res);
        let wall = cell_range(p.wall_thickness_m, res);
        CellParams {
            res,
            door,
            narrow_max: cell_range((p.door_width_m.0, p.door_width_m.0 + 0.1), res)
                .1
                .min(door.1),
            wall,
            ext_wall: wall.1,
            corridor: cell_range(p.corridor_width_m, res),
            maze: cell_range(p.maze_corridor_m, res),
            room: cell_range(p.room_size_m, res),
            jamb: ((0.1 / res).round() as i32).max(2),
        }
    }
    /// Metres to cells, rounded.
    pub fn m(&self, metres: f64) -> i32 {
        (metres / self.res).round() as i32
    }
    /// An interior wall thickness drawn from the range.
    pub fn wall(&self, rng: &mut ChaCha8Rng) -> i32 {
        rng.gen_range(self.wall.0..=self.wall.1)
    }
    pub fn corridor(&self, rng: &mut ChaCha8Rng) -> i32 {
        rng.gen_range(self.corridor.0..=self.corridor.1)
    }
}

/// What every style draws with.
pub struct Ctx {
    pub rng: ChaCha8Rng,
    pub c: CellParams,
    pub p: GenParams,
}

/// Divides a block into rows of rooms along its long side: row depths and room widths
/// within the room size range, walls of drawn thickness between them. Returns the rooms.
pub fn subdivide(block: Rect, cx: &mut Ctx, big_p: f64) -> Vec<Rect> {
    if block.is_empty() {
        return Vec::new();
    }
    let c = cx.c;
    let along_x = block.w() >= block.h();
    let (len, depth) = if along_x {
        (block.w(), block.h())
    } else {
        (block.h(), block.w())
    };
    let rows = split_run(depth, c.room.0, c.room.1, 0.0, &mut cx.rng, |r| c.wall(r));
    let mut out = Vec::new();
    for (r0, rd) in rows {
        let pieces = split_run(len, c.room.0, c.room.1, big_p, &mut cx.rng, |r| c.wall(r));
        for (p0, pl) in pieces {
            out.push(if along_x {
                Rect::new(
                    block.x0 + p0,
                    block.y0 + r0,
                    block.x0 + p0 + pl,
                    block.y0 + r0 + rd,
                )
            } else {
                Rect::new(
                    block.x0 + r0,
                    block.y0 + p0,
                    block.x0 + r0 + rd,
                    block.y0 + p0 + pl,
                )
            });
        }
    }
    out
}

/// True when `a` and `b` face each other across at most `gap` cells with an overlap.
pub fn near(a: &Rect, b: &Rect, gap: i32) -> bool {
    a.expand(gap).intersects(b)
}

/// A uniform draw from `lo..=hi`, or `lo` when the range is empty.
pub fn pick(rng: &mut ChaCha8Rng, lo: i32, hi: i32) -> i32 {
    if hi > lo {
        rng.gen_range(lo..=hi)
    } else {
        lo
    }
}
