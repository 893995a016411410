//! The clutter stage: furniture per room kind, shelf rows in warehouses, boxes along the
//! corridor to the narrow door — each item accepted only if it keeps the building fair.
//!
//! An item is a set of solid rectangles (a table is its four one-cell legs under a free
//! top) inside one room, away from door keep-outs and the start region; [`placer`]
//! draws it only if the building stays fair.

use rand::Rng;
use serde::Serialize;

mod placer;

use placer::{Item, Placer};

use super::connect::Connections;
use super::fair;
use super::geom::{Canvas, Rect};
use super::plan::{pick, Ctx, Plan, RoomKind, Shelving};

/// What a piece of clutter is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClutterKind {
    /// Four (or six) one-cell legs; free underneath.
    Table,
    /// A table against a wall (legs only).
    Desk,
    /// A long thin block against a wall.
    Shelf,
    /// A warehouse shelf row (free-standing long block).
    ShelfRow,
    Cabinet,
    Box,
    Bed,
    Sofa,
    Counter,
    Pallet,
}

/// A placed item.
#[derive(Debug, Clone)]
pub struct Placed {
    pub kind: ClutterKind,
    pub room: usize,
    /// Footprint (a table's top).
    pub bbox: Rect,
}

/// Random length in cells between two lengths in metres.
fn len(cx: &mut Ctx, lo_m: f64, hi_m: f64) -> i32 {
    let (a, b) = (cx.c.m(lo_m), cx.c.m(hi_m));
    pick(&mut cx.rng, a, b).max(1)
}

/// `along` × `depth` cells flush against a random side of `room` (or one of `sides`:
/// 0 bottom, 1 top, 2 left, 3 right).
fn against_wall(room: Rect, along: i32, depth: i32, sides: &[u8], cx: &mut Ctx) -> Option<Rect> {
    let side = sides[cx.rng.gen_range(0..sides.len())];
    let horizontal = side < 2;
    let (span, room_depth) = if horizontal {
        (room.w(), room.h())
    } else {
        (room.h(), room.w())
    };
    if along > span || depth > room_depth {
        return None;
    }
    let p = if horizontal {
        pick(&mut cx.rng, room.x0, room.x1 - along)
    } else {
        pick(&mut cx.rng, room.y0, room.y1 - along)
    };
    Some(match side {
        0 => Rect::new(p, room.y0, p + along, room.y0 + depth),
        1 => Rect::new(p, room.y1 - depth, p + along, room.y1),
        2 => Rect::new(room.x0, p, room.x0 + depth, p + along),
        _ => Rect::new(room.x1 - depth, p, room.x1, p + along),
    })
}

/// `a` × `b` cells (either way round) anywhere `inset` cells inside `room`.
fn anywhere(room: Rect, a: i32, b: i32, inset: i32, cx: &mut Ctx) -> Option<Rect> {
    let (w, h) = if cx.rng.gen_bool(0.5) { (a, b) } else { (b, a) };
    let r = room.expand(-inset);
    if w > r.w() || h > r.h() {
        return None;
    }
    let x = pick(&mut cx.rng, r.x0, r.x1 - w);
    let y = pick(&mut cx.rng, r.y0, r.y1 - h);
    Some(Rect::new(x, y, x + w, y + h))
}

/// `expected × 2 × clutter_density` items, rounded at random.
fn count(cx: &mut Ctx, expected: f64) -> usize {
    let e = expected * 2.0 * cx.p.clutter_density;
    let base = e.floor();
    base as usize + cx.rng.gen_bool((e - base).clamp(0.0, 1.0)) as usize
}

const ALL_SIDES: [u8; 4] = [0, 1, 2, 3];

/// Tries `n` items from `make`, each up to 8 placements.
fn place_n(
    placer: &mut Placer,
    cx: &mut Ctx,
    room: usize,
    within: Rect,
    n: usize,
    make: &mut dyn FnMut(&mut Ctx) -> Option<Item>,
) {
    for _ in 0..n {
        for _ in 0..8 {
            if let Some(item) = make(cx) {
                if placer.try_place(item, room, within) {
                    break;
                }
            }
        }
    }
}

/// Furnishes every room; returns the placed items.
/// `masks`: the robot-disc and passage-disc masks of `canvas` before any clutter.
pub fn furnish(
    canvas: &mut Canvas,
    masks: (Vec<bool>, Vec<bool>),
    plan: &Plan,
    conns: &Connections,
    start_region: Rect,
    cx: &mut Ctx,
) -> Vec<Placed> {
    let c = cx.c;
    let (rr, rp, reach) = fair::radii(cx.p.robot_clearance_m, cx.p.min_passage_m, c.res);
    let mut placer = Placer::new(canvas, masks.0, masks.1, rr, rp, reach);
    for d in &conns.doors {
        let depth = c.m(0.6);
        let side = c.m(0.2);
        let r = d.rect;
        placer.reserve(if d.vertical_wall {
            Rect::new(r.x0 - depth, r.y0 - side, r.x1 + depth, r.y1 + side)
        } else {
            Rect::new(r.x0 - side, r.y0 - depth, r.x1 + side, r.y1 + depth)
        });
    }
    placer.reserve(start_region);
    for r in &plan.keep_free {
        placer.reserve(*r);
    }
    if cx.p.clutter_density <= 0.0 {
        return placer.placed;
    }
    // The corridor to the narrow door first, so it is cluttered.
    if let Some((_, door, corr)) = conns.narrow {
        if let Some(d) = conns.doors.get(door) {
            cluttered_corridor(
                &mut placer,
                cx,
                plan,
                corr,
                d.rect,
                plan.forced_narrow.is_some(),
            );
        }
    }
    for sh in &plan.shelving {
        shelf_rows(&mut placer, cx, sh);
    }
    for (id, room) in plan.rooms.iter().enumerate() {
        furnish_room(&mut placer, cx, id, room.kind, room.rect);
    }
    placer.placed
}

fn cluttered_corridor(
    placer: &mut Placer,
    cx: &mut Ctx,
    plan: &Plan,
    corr: usize,
    door: Rect,
    whole: bool,
) {
    let c = cx.c;
    let cr = plan.rooms[corr].rect;
    let zone = if whole {
        cr
    } else {
        cr.intersect(&door.expand(c.m(7.0)))
    };
    let horizontal = cr.w() >= cr.h();
    let sides: [u8; 2] = if horizontal { [0, 1] } else { [2, 3] };
    let run = if horizontal { zone.w() } else { zone.h() };
    let n = (run as f64 / c.m(0.9).max(1) as f64).ceil() as usize;
    for k in 0..n {
        let side = [sides[k % 2]];
        for _ in 0..8 {
            let along = len(cx, 0.4, 0.9);
            let depth = len(cx, 0.3, 0.5);
            let kind = if cx.rng.gen_bool(0.6) {
                ClutterKind::Box
            } else {
                ClutterKind::Cabinet
            };
            if let Some(r) = against_wall(zone, along, depth, &side, cx) {
                if placer.try_place(Item::solid(kind, r), corr, cr) {
                    break;
                }
            }
        }
    }
}

fn shelf_rows(placer: &mut Placer, cx: &mut Ctx, sh: &Shelving) {
    let a = sh.area;
    let (len_c, depth_c) = if sh.rows_along_x {
        (a.w(), a.h())
    } else {
        (a.h(), a.w())
    };
    let sd = if cx.rng.gen_bool(0.7) {
        len(cx, 0.9, 1.2)
    } else {
        len(cx, 0.4, 0.6)
    };
    let aisle = len(cx, 1.2, 2.4);
    let cross = len(cx, 1.5, 2.5);
    let mut segs = Vec::new();
    let mut u = 0;
    while u < len_c {
        let l = len(cx, 4.0, 12.0).min(len_c - u);
        if l >= cx.c.m(1.5) {
            segs.push((u, u + l));
        }
        u += l + cross;
    }
    let rows = ((depth_c + aisle) / (sd + aisle)).max(0);
    let used = rows * (sd + aisle) - aisle;
    let mut v = (depth_c - used).max(0) / 2;
    for _ in 0..rows {
        for &(u0, u1) in &segs {
            let r = if sh.rows_along_x {
                Rect::new(a.x0 + u0, a.y0 + v, a.x0 + u1, a.y0 + v + sd)
            } else {
                Rect::new(a.x0 + v, a.y0 + u0, a.x0 + v + sd, a.y0 + u1)
            };
            placer.try_place(Item::solid(ClutterKind::ShelfRow, r), sh.room, a);
        }
        v += sd + aisle;
    }
}

/// One room being furnished: where it is, and the item makers its kinds share.
struct Room {
    id: usize,
    rect: Rect,
    res: f64,
    area_m2: f64,
    /// How far a free-standing table keeps from the walls, cells.
    inset: i32,
}

impl Room {
    /// Tries `count(expected)` items from `make` (the count drawn first).
    fn place(
        &self,
        p: &mut Placer,
        cx: &mut Ctx,
        expected: f64,
        make: &mut dyn FnMut(&mut Ctx) -> Option<Item>,
    ) {
        let n = count(cx, expected);
        place_n(p, cx, self.id, self.rect, n, make);
    }
    /// A desk against a wall.
    fn desk(&self, cx: &mut Ctx) -> Option<Item> {
        let (a, d) = (len(cx, 1.2, 1.6), len(cx, 0.6, 0.8));
        against_wall(self.rect, a, d, &ALL_SIDES, cx)
            .map(|r| Item::table(ClutterKind::Desk, r, self.res))
    }
    /// A free-standing table `lo`–`hi` m long, 0.6–0.9 m wide.
    fn table(&self, lo: f64, hi: f64, cx: &mut Ctx) -> Option<Item> {
        let (a, b) = (len(cx, lo, hi), len(cx, 0.6, 0.9));
        anywhere(self.rect, a, b, self.inset, cx)
            .map(|r| Item::table(ClutterKind::Table, r, self.res))
    }
    /// A solid item of `k` against a wall, `along` × `depth` m.
    fn flush(
        &self,
        k: ClutterKind,
        along: (f64, f64),
        depth: (f64, f64),
        cx: &mut Ctx,
    ) -> Option<Item> {
        let (a, d) = (len(cx, along.0, along.1), len(cx, depth.0, depth.1));
        against_wall(self.rect, a, d, &ALL_SIDES, cx).map(|r| Item::solid(k, r))
    }
    /// A box against a wall or anywhere.
    fn boxes(&self, cx: &mut Ctx) -> Option<Item> {
        let (a, b) = (len(cx, 0.3, 0.6), len(cx, 0.3, 0.6));
        if cx.rng.gen_bool(0.5) {
            against_wall(self.rect, a, b, &ALL_SIDES, cx)
        } else {
            anywhere(self.rect, a, b, 0, cx)
        }
        .map(|r| Item::solid(ClutterKind::Box, r))
    }
    /// The meeting table: centred (±0.3 m), 45–65 % of the long side (≤ 4.5 m).
    fn meeting_table(&self, cx: &mut Ctx) -> Option<Item> {
        let rect = self.rect;
        let long = (rect.long() as f64 * cx.rng.gen_range(0.45..0.65)).min(4.5 / self.res) as i32;
        let wide = len(cx, 1.0, 1.4);
        let (w, h) = if rect.w() >= rect.h() {
            (long, wide)
        } else {
            (wide, long)
        };
        let (cxm, cym) = rect.center();
        let j = cx.c.m(0.3);
        let x = cxm as i32 - w / 2 + pick(&mut cx.rng, -j, j);
        let y = cym as i32 - h / 2 + pick(&mut cx.rng, -j, j);
        Some(Item::table(
            ClutterKind::Table,
            Rect::new(x, y, x + w, y + h),
            self.res,
        ))
    }
}

/// Furnishes one room by its kind (every kind is listed here, so a new kind must be
/// given its furniture).
fn furnish_room(placer: &mut Placer, cx: &mut Ctx, id: usize, kind: RoomKind, rect: Rect) {
    let res = cx.c.res;
    let room = Room {
        id,
        rect,
        res,
        area_m2: rect.area() as f64 * res * res,
        inset: cx.c.m(0.5),
    };
    match kind {
        RoomKind::Office | RoomKind::Meeting | RoomKind::Lobby => {
            furnish_work(placer, cx, &room, kind)
        }
        RoomKind::Living | RoomKind::Bedroom | RoomKind::Kitchen | RoomKind::Bath => {
            furnish_home(placer, cx, &room, kind)
        }
        RoomKind::Storage
        | RoomKind::Corridor
        | RoomKind::Hall
        | RoomKind::Warehouse
        | RoomKind::MazeCell
        | RoomKind::Plaza => furnish_other(placer, cx, &room, kind),
    }
}

/// Offices (desks, cabinets, boxes), meeting rooms (one big table, cabinets) and lobbies
/// (sofas, small tables, boxes).
fn furnish_work(p: &mut Placer, cx: &mut Ctx, room: &Room, kind: RoomKind) {
    use ClutterKind as K;
    let a = room.area_m2;
    match kind {
        RoomKind::Office => {
            room.place(p, cx, a / 7.0, &mut |cx| room.desk(cx));
            room.place(p, cx, a / 12.0, &mut |cx| {
                room.flush(K::Cabinet, (0.8, 2.0), (0.4, 0.5), cx)
            });
            room.place(p, cx, a / 10.0, &mut |cx| room.boxes(cx));
        }
        RoomKind::Meeting => {
            let n = count(cx, 0.5);
            place_n(p, cx, room.id, room.rect, n.max(1), &mut |cx| {
                room.meeting_table(cx)
            });
            room.place(p, cx, a / 20.0, &mut |cx| {
                room.flush(K::Cabinet, (0.8, 2.0), (0.4, 0.5), cx)
            });
        }
        RoomKind::Lobby => {
            room.place(p, cx, (a / 20.0).min(1.0), &mut |cx| {
                room.flush(K::Sofa, (1.6, 2.2), (0.8, 0.9), cx)
            });
            room.place(p, cx, a / 25.0, &mut |cx| room.table(0.6, 0.9, cx));
            room.place(p, cx, a / 15.0, &mut |cx| room.boxes(cx));
        }
        _ => {}
    }
}

/// Living rooms, bedrooms, kitchens and bathrooms.
fn furnish_home(p: &mut Placer, cx: &mut Ctx, room: &Room, kind: RoomKind) {
    use ClutterKind as K;
    let a = room.area_m2;
    match kind {
        RoomKind::Living => {
            room.place(p, cx, 0.75, &mut |cx| {
                room.flush(K::Sofa, (1.6, 2.2), (0.8, 0.9), cx)
            });
            room.place(p, cx, 0.5, &mut |cx| room.table(0.9, 1.2, cx));
            room.place(p, cx, a / 10.0, &mut |cx| {
                room.flush(K::Shelf, (1.0, 2.0), (0.35, 0.45), cx)
            });
        }
        RoomKind::Bedroom => {
            room.place(p, cx, 0.5, &mut |cx| {
                room.flush(K::Bed, (1.4, 1.8), (1.9, 2.1), cx)
            });
            room.place(p, cx, 0.5, &mut |cx| {
                room.flush(K::Cabinet, (1.0, 2.0), (0.55, 0.65), cx)
            });
            room.place(p, cx, a / 24.0, &mut |cx| room.desk(cx));
            room.place(p, cx, a / 12.0, &mut |cx| room.boxes(cx));
        }
        RoomKind::Kitchen => {
            room.place(p, cx, 1.0, &mut |cx| {
                room.flush(K::Counter, (1.5, 3.5), (0.6, 0.6), cx)
            });
            room.place(p, cx, 0.5, &mut |cx| room.table(0.8, 1.2, cx));
        }
        RoomKind::Bath => {
            room.place(p, cx, 0.5, &mut |cx| {
                room.flush(K::Cabinet, (0.4, 0.6), (0.4, 0.5), cx)
            });
        }
        _ => {}
    }
}

/// Storage, corridors and halls, warehouses and maze cells (plazas stay empty).
fn furnish_other(p: &mut Placer, cx: &mut Ctx, room: &Room, kind: RoomKind) {
    use ClutterKind as K;
    let (a, rect) = (room.area_m2, room.rect);
    match kind {
        RoomKind::Storage => {
            room.place(p, cx, a / 3.0, &mut |cx| {
                room.flush(K::Shelf, (1.0, 3.0), (0.3, 0.45), cx)
            });
            room.place(p, cx, a / 3.0, &mut |cx| room.boxes(cx));
        }
        RoomKind::Corridor | RoomKind::Hall => {
            room.place(p, cx, a / 25.0, &mut |cx| {
                let (l, d) = (len(cx, 0.4, 1.0), len(cx, 0.3, 0.45));
                let horizontal = rect.w() >= rect.h();
                let sides: &[u8] = if horizontal { &[0, 1] } else { &[2, 3] };
                against_wall(rect, l, d, sides, cx).map(|r| Item::solid(K::Cabinet, r))
            });
        }
        RoomKind::Warehouse => {
            room.place(p, cx, a / 50.0, &mut |cx| {
                room.flush(K::Shelf, (2.0, 6.0), (0.4, 0.6), cx)
            });
            room.place(p, cx, a / 40.0, &mut |cx| {
                let s = len(cx, 1.0, 1.2);
                if cx.rng.gen_bool(0.5) {
                    against_wall(rect, s, s, &ALL_SIDES, cx)
                } else {
                    anywhere(rect, s, s, cx.c.m(0.3), cx)
                }
                .map(|r| Item::solid(K::Pallet, r))
            });
            room.place(p, cx, a / 60.0, &mut |cx| room.boxes(cx));
        }
        RoomKind::MazeCell => {
            room.place(p, cx, a / 25.0, &mut |cx| {
                let (l, b) = (len(cx, 0.3, 0.5), len(cx, 0.3, 0.5));
                against_wall(rect, l, b, &ALL_SIDES, cx).map(|r| Item::solid(K::Box, r))
            });
        }
        _ => {}
    }
}
