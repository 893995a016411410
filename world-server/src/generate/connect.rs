//! The door stage: where rooms face each other across a wall, which pairs get a door
//! (a minimum spanning tree over kind-weighted random costs, then loops), and the
//! hard-but-fair features.

use std::collections::{BTreeSet, VecDeque};

use rand::seq::SliceRandom;
use rand::Rng;

use super::geom::{Canvas, Cell, Rect};
use super::plan::{pick, Ctx, LinkKind, Plan, RoomKind};

const NONE: u32 = u32::MAX;

/// Side of a room's rectangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Left,
    Right,
    Bottom,
    Top,
}

/// A stretch of wall between room `a`'s `side` and room `b`: positions `[s, e)` along
/// the wall (y for left/right, x for bottom/top), `gap` wall cells thick.
#[derive(Debug, Clone, Copy)]
struct Interval {
    a: usize,
    b: usize,
    side: Side,
    gap: i32,
    s: i32,
    e: i32,
}

impl Interval {
    fn len(&self) -> i32 {
        self.e - self.s
    }
    /// The wall runs along y.
    fn vertical(&self) -> bool {
        matches!(self.side, Side::Left | Side::Right)
    }
    /// The carved passage of a door at `[p, p + w)` along the wall.
    fn door_rect(&self, rooms: &[Rect], p: i32, w: i32) -> Rect {
        let r = rooms[self.a];
        match self.side {
            Side::Right => Rect::new(r.x1, p, r.x1 + self.gap, p + w),
            Side::Left => Rect::new(r.x0 - self.gap, p, r.x0, p + w),
            Side::Top => Rect::new(p, r.y1, p + w, r.y1 + self.gap),
            Side::Bottom => Rect::new(p, r.y0 - self.gap, p + w, r.y0),
        }
    }
}

/// How a door is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DoorKind {
    /// A doorway within the door width range.
    Door,
    /// A full-width opening between two maze cells.
    Opening,
}

/// A carved connection between two rooms.
#[derive(Debug, Clone)]
pub struct DoorRec {
    pub a: usize,
    pub b: usize,
    /// The carved cells (the wall gap under the door).
    pub rect: Rect,
    pub kind: DoorKind,
    /// The wall runs along y (the passage along x).
    pub vertical_wall: bool,
    /// Jamb to jamb, cells.
    pub width: i32,
}

impl DoorRec {
    /// Thickness of the wall under the door (its passage length), cells.
    pub fn wall_cells(&self) -> i32 {
        if self.vertical_wall {
            self.rect.w()
        } else {
            self.rect.h()
        }
    }
}

/// The door stage's product.
#[derive(Debug, Clone, Default)]
pub struct Connections {
    pub doors: Vec<DoorRec>,
    /// `(room, door, corridor)`.
    pub grazing: Option<(usize, usize, usize)>,
    /// `(room, door, corridor)`.
    pub narrow: Option<(usize, usize, usize)>,
    /// Independent cycles of the room graph (doors and links).
    pub cycles: usize,
}

struct Uf(Vec<usize>);

impl Uf {
    fn find(&mut self, mut i: usize) -> usize {
        while self.0[i] != i {
            self.0[i] = self.0[self.0[i]];
            i = self.0[i];
        }
        i
    }
    /// Joins; false when already joined.
    fn union(&mut self, a: usize, b: usize) -> bool {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra == rb {
            return false;
        }
        self.0[ra.max(rb)] = ra.min(rb);
        true
    }
}

/// A door decided on a wall: `(interval, position along it, width)`, cells.
type Pick = (usize, i32, i32);

/// The rooms and the walls between them, as the door stage sees them.
struct Walls {
    rects: Vec<Rect>,
    kinds: Vec<RoomKind>,
    ivs: Vec<Interval>,
    /// The intervals long enough for the narrowest door and its jambs.
    usable: Vec<usize>,
}

impl Walls {
    fn n(&self) -> usize {
        self.rects.len()
    }
    /// Either end of interval `i` is one of `rooms`.
    fn touches(&self, i: usize, rooms: &[usize]) -> bool {
        rooms.contains(&self.ivs[i].a) || rooms.contains(&self.ivs[i].b)
    }
}

/// The hard-but-fair features decided before the tree: their doors and rooms.
#[derive(Default)]
struct Features {
    /// The features' doors, placed before any other.
    forced: Vec<Pick>,
    /// Rooms that keep exactly their feature door.
    single: Vec<usize>,
    /// `(room, corridor)`.
    narrow: Option<(usize, usize)>,
    /// `(room, corridor)`.
    grazing: Option<(usize, usize)>,
}

/// Carves the pre-decided links, decides the doors and carves them into `canvas`.
///
/// Stages (the random draws happen in this order): the links, the hard features, the
/// spanning tree (dropping features that would cut a room off), the loops, the far loop,
/// then the carving of the decided doors.
pub fn connect(canvas: &mut Canvas, plan: &Plan, cx: &mut Ctx) -> Result<Connections, String> {
    let c = cx.c;
    let rects: Vec<Rect> = plan.rooms.iter().map(|r| r.rect).collect();
    let kinds: Vec<RoomKind> = plan.rooms.iter().map(|r| r.kind).collect();
    let mut out = Connections {
        doors: carve_links(canvas, plan, &rects),
        ..Connections::default()
    };
    let owner = owners(canvas, &rects);
    let ivs = intervals(canvas, &owner, &rects, c.wall.1);
    let min_len = c.door.0 + 2 * c.jamb;
    let usable: Vec<usize> = (0..ivs.len())
        .filter(|&i| ivs[i].len() >= min_len)
        .collect();
    let w = Walls {
        rects,
        kinds,
        ivs,
        usable,
    };
    let mut feats = hard_features(&w, plan, cx)?;
    let mut chosen = spanning_tree(&w, plan, &mut feats, cx)?;
    let rest = add_loops(&w, plan, &feats.single, &mut chosen, cx);
    let long_m = canvas.w.max(canvas.h) as f64 * c.res;
    far_loop(&w, plan, long_m, rest, &mut chosen, cx);
    carve_doors(canvas, &w, &chosen, &mut out.doors);
    let door_of = |room: usize, doors: &[DoorRec]| {
        doors
            .iter()
            .position(|d| d.a == room || d.b == room)
            .unwrap_or(usize::MAX)
    };
    out.narrow = feats.narrow.map(|(r, c)| (r, door_of(r, &out.doors), c));
    out.grazing = feats.grazing.map(|(r, c)| (r, door_of(r, &out.doors), c));
    out.cycles = (plan.links.len() + chosen.len() + 1).saturating_sub(w.n());
    Ok(out)
}

/// Carves the plan's pre-decided openings and doorways; returns them as doors.
fn carve_links(canvas: &mut Canvas, plan: &Plan, rects: &[Rect]) -> Vec<DoorRec> {
    let mut doors = Vec::new();
    for l in &plan.links {
        match l.kind {
            LinkKind::Open => {}
            LinkKind::Opening(r) | LinkKind::Door(r) => {
                canvas.fill(r, Cell::Free);
                let vertical_wall = passage_vertical_wall(&rects[l.a], &rects[l.b], r.h() > r.w());
                doors.push(DoorRec {
                    a: l.a,
                    b: l.b,
                    rect: r,
                    kind: if matches!(l.kind, LinkKind::Door(_)) {
                        DoorKind::Door
                    } else {
                        DoorKind::Opening
                    },
                    vertical_wall,
                    width: if vertical_wall { r.h() } else { r.w() },
                });
            }
        }
    }
    doors
}

/// Hard features: the scenario's forced narrow door, or (with `hard_features`) a narrow
/// door at a corridor end and a door grazing a long corridor, each its room's only door.
fn hard_features(w: &Walls, plan: &Plan, cx: &mut Ctx) -> Result<Features, String> {
    let c = cx.c;
    let (ivs, rects) = (&w.ivs, &w.rects);
    let mut f = Features::default();
    if let Some((corr, room)) = plan.forced_narrow {
        let pick_iv = w
            .usable
            .iter()
            .copied()
            .filter(|&i| pair(&ivs[i]) == sorted(corr, room))
            .max_by_key(|&i| {
                (
                    end_side(&ivs[i], &rects[corr]),
                    ivs[i].len(),
                    std::cmp::Reverse(i),
                )
            })
            .ok_or("the scenario's target room does not face its corridor")?;
        let dw = pick(
            &mut cx.rng,
            c.door.0,
            c.narrow_max.min(ivs[pick_iv].len() - 2 * c.jamb),
        );
        let p = centred(&ivs[pick_iv], dw, c.jamb, &mut cx.rng);
        f.forced.push((pick_iv, p, dw));
        f.single.push(room);
        f.narrow = Some((room, corr));
    } else if cx.p.hard_features {
        let avoid: Vec<usize> = plan.start_room.into_iter().collect();
        if let Some((i, p, dw, room, corr)) =
            pick_narrow(ivs, &w.usable, rects, &w.kinds, &avoid, cx)
        {
            f.forced.push((i, p, dw));
            f.single.push(room);
            f.narrow = Some((room, corr));
        }
    }
    // The scenario stays as documented: its narrow door is its only feature.
    if cx.p.hard_features && plan.forced_narrow.is_none() {
        let avoid: Vec<usize> = f.single.iter().copied().chain(plan.start_room).collect();
        if let Some((i, p, dw, room, corr)) =
            pick_grazing(ivs, &w.usable, rects, &w.kinds, &avoid, cx)
        {
            f.forced.push((i, p, dw));
            f.single.push(room);
            f.grazing = Some((room, corr));
        }
    }
    Ok(f)
}

/// Spanning tree over the kind-weighted, randomly jittered candidate walls, after the
/// links and the features' doors; drops features (grazing first) while a room is cut off.
fn spanning_tree(
    w: &Walls,
    plan: &Plan,
    feats: &mut Features,
    cx: &mut Ctx,
) -> Result<Vec<Pick>, String> {
    let c = cx.c;
    let (ivs, n) = (&w.ivs, w.n());
    let mut cands: Vec<(f64, usize)> = w
        .usable
        .iter()
        .filter_map(|&i| {
            let iv = &ivs[i];
            tree_weight(w.kinds[iv.a], w.kinds[iv.b]).map(|t| (t + cx.rng.gen_range(0.0..1.0), i))
        })
        .collect();
    cands.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    loop {
        let mut uf = Uf((0..n).collect());
        for l in &plan.links {
            uf.union(l.a, l.b);
        }
        let mut chosen = feats.forced.clone();
        for &(i, _, _) in &feats.forced {
            uf.union(ivs[i].a, ivs[i].b);
        }
        for &(_, i) in &cands {
            let iv = &ivs[i];
            if w.touches(i, &feats.single) {
                continue;
            }
            if uf.union(iv.a, iv.b) {
                let dw = door_width(&c, iv.len(), cx);
                let p = door_pos(iv, dw, c.jamb, cx);
                chosen.push((i, p, dw));
            }
        }
        let root = uf.find(0);
        if (1..n).all(|r| uf.find(r) == root) {
            return Ok(chosen);
        }
        drop_feature(w, plan, feats)?;
    }
}

/// Drops the last feature (grazing first, then narrow unless the scenario forces it), or
/// fails when none is left to drop.
fn drop_feature(w: &Walls, plan: &Plan, feats: &mut Features) -> Result<(), String> {
    if feats.grazing.is_some() {
        feats.grazing = None;
    } else if feats.narrow.is_some() && plan.forced_narrow.is_none() {
        feats.narrow = None;
    } else {
        return Err(format!(
            "the rooms cannot all be joined by doors ({} rooms)",
            w.n()
        ));
    }
    let keep: Vec<usize> = [feats.narrow.map(|x| x.0), feats.grazing.map(|x| x.0)]
        .into_iter()
        .flatten()
        .collect();
    feats.forced.retain(|&(i, _, _)| w.touches(i, &keep));
    feats.single = keep;
    Ok(())
}

/// Loops: an extra door on each usable wall between rooms not yet joined, with
/// probability `loop_probability × loop_factor`; returns the walls that drew none.
fn add_loops(
    w: &Walls,
    plan: &Plan,
    single: &[usize],
    chosen: &mut Vec<Pick>,
    cx: &mut Ctx,
) -> Vec<usize> {
    let c = cx.c;
    let ivs = &w.ivs;
    let mut joined: BTreeSet<(usize, usize)> =
        chosen.iter().map(|&(i, _, _)| pair(&ivs[i])).collect();
    for l in &plan.links {
        joined.insert(sorted(l.a, l.b));
    }
    let mut rest: Vec<usize> = Vec::new();
    for &i in &w.usable {
        let iv = &ivs[i];
        if w.touches(i, single) || joined.contains(&pair(iv)) {
            continue;
        }
        let f = loop_factor(w.kinds[iv.a], w.kinds[iv.b]);
        if f <= 0.0 {
            continue;
        }
        if cx.rng.gen_bool((cx.p.loop_probability * f).clamp(0.0, 1.0)) {
            let dw = door_width(&c, iv.len(), cx);
            let p = door_pos(iv, dw, c.jamb, cx);
            chosen.push((i, p, dw));
            joined.insert(pair(iv));
        } else {
            rest.push(i);
        }
    }
    rest
}

/// No loop yet in a building whose long side is ≥ 19.5 m: of up to 48 shuffled remaining
/// walls, the door joining the rooms furthest apart.
fn far_loop(
    w: &Walls,
    plan: &Plan,
    long_m: f64,
    mut rest: Vec<usize>,
    chosen: &mut Vec<Pick>,
    cx: &mut Ctx,
) {
    let (c, ivs, n) = (cx.c, &w.ivs, w.n());
    if plan.links.len() + chosen.len() >= n || long_m < 19.5 {
        return;
    }
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (a, b) in plan
        .links
        .iter()
        .map(|l| (l.a, l.b))
        .chain(chosen.iter().map(|&(i, _, _)| (ivs[i].a, ivs[i].b)))
    {
        adj[a].push(b);
        adj[b].push(a);
    }
    rest.retain(|&i| loop_factor(w.kinds[ivs[i].a], w.kinds[ivs[i].b]) > 0.0);
    rest.shuffle(&mut cx.rng);
    let best = rest
        .iter()
        .take(48)
        .map(|&i| (hops(&adj, ivs[i].a, ivs[i].b), i))
        .max_by(|x, y| x.0.cmp(&y.0).then(y.1.cmp(&x.1)));
    if let Some((_, i)) = best {
        let dw = door_width(&c, ivs[i].len(), cx);
        let p = door_pos(&ivs[i], dw, c.jamb, cx);
        chosen.push((i, p, dw));
    }
}

/// Carves the decided doors into `canvas` and appends them to `doors`.
fn carve_doors(canvas: &mut Canvas, w: &Walls, chosen: &[Pick], doors: &mut Vec<DoorRec>) {
    for &(i, p, dw) in chosen {
        let iv = &w.ivs[i];
        let rect = iv.door_rect(&w.rects, p, dw);
        canvas.fill(rect, Cell::Free);
        doors.push(DoorRec {
            a: iv.a,
            b: iv.b,
            rect,
            kind: DoorKind::Door,
            vertical_wall: iv.vertical(),
            width: dw,
        });
    }
}

/// For a link's carved rectangle: is the wall under it vertical (rooms side by side in x)?
fn passage_vertical_wall(a: &Rect, b: &Rect, fallback: bool) -> bool {
    if a.x1 <= b.x0 || b.x1 <= a.x0 {
        true
    } else if a.y1 <= b.y0 || b.y1 <= a.y0 {
        false
    } else {
        fallback
    }
}

fn sorted(a: usize, b: usize) -> (usize, usize) {
    (a.min(b), a.max(b))
}

fn pair(iv: &Interval) -> (usize, usize) {
    sorted(iv.a, iv.b)
}

/// The room that owns each free cell (the first room listed wins an overlap).
fn owners(canvas: &Canvas, rects: &[Rect]) -> Vec<u32> {
    let mut owner = vec![NONE; canvas.cells.len()];
    for (id, r) in rects.iter().enumerate() {
        let r = r.intersect(&canvas.bounds());
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                let i = canvas.idx(x, y);
                if owner[i] == NONE {
                    owner[i] = id as u32;
                }
            }
        }
    }
    owner
}

/// Every stretch of wall at most `max_gap` cells thick between two rooms (seen from the
/// room with the smaller id).
fn intervals(canvas: &Canvas, owner: &[u32], rects: &[Rect], max_gap: i32) -> Vec<Interval> {
    let mut out = Vec::new();
    for (a, r) in rects.iter().enumerate() {
        for side in [Side::Left, Side::Right, Side::Bottom, Side::Top] {
            let (along, fixed, dx, dy) = match side {
                Side::Right => (r.y0..r.y1, r.x1, 1, 0),
                Side::Left => (r.y0..r.y1, r.x0 - 1, -1, 0),
                Side::Top => (r.x0..r.x1, r.y1, 0, 1),
                Side::Bottom => (r.x0..r.x1, r.y0 - 1, 0, -1),
            };
            let walk = |p: i32| -> Option<(usize, i32)> {
                let (mut x, mut y) = if dx != 0 { (fixed, p) } else { (p, fixed) };
                for k in 0..=max_gap {
                    match canvas.get(x, y) {
                        Cell::Wall => {}
                        Cell::Free => {
                            let o = owner[canvas.idx(x, y)];
                            return (k >= 1 && o != NONE && o as usize > a)
                                .then_some((o as usize, k));
                        }
                        _ => return None,
                    }
                    x += dx;
                    y += dy;
                }
                None
            };
            let mut cur: Option<(usize, i32, i32)> = None;
            let end = along.end;
            for p in along {
                let hit = walk(p);
                match (cur, hit) {
                    (Some((b, g, _)), Some((hb, hg))) if b == hb && g == hg => {}
                    _ => {
                        if let Some((b, gap, s)) = cur.take() {
                            out.push(Interval {
                                a,
                                b,
                                side,
                                gap,
                                s,
                                e: p,
                            });
                        }
                        cur = hit.map(|(b, g)| (b, g, p));
                    }
                }
            }
            if let Some((b, gap, s)) = cur {
                out.push(Interval {
                    a,
                    b,
                    side,
                    gap,
                    s,
                    e: end,
                });
            }
        }
    }
    out
}

/// Cost class of a door between two kinds in the spanning tree (`None`: never).
fn tree_weight(a: RoomKind, b: RoomKind) -> Option<f64> {
    use RoomKind::*;
    let one = |k: RoomKind, o: RoomKind| -> Option<f64> {
        Some(match (k, o) {
            (x, y) if x.is_maze() && y.is_maze() => return None,
            (x, y) if x.is_corridor() && y.is_corridor() => 3.0,
            (x, _) if x.is_corridor() => 0.0,
            (Warehouse, Warehouse) => 3.0,
            (Warehouse, _) => 0.5,
            (x, _) if x.is_maze() => 2.0,
            (Lobby, _) => 1.0,
            _ => 2.0,
        })
    };
    match (one(a, b), one(b, a)) {
        (Some(x), Some(y)) => Some(x.min(y)),
        _ => None,
    }
}

/// Loop-door probability factor of a pair (`0`: never).
fn loop_factor(a: RoomKind, b: RoomKind) -> f64 {
    if a.is_maze() && b.is_maze() {
        0.0
    } else if a.is_corridor() != b.is_corridor() {
        0.4
    } else if a == RoomKind::Warehouse || b == RoomKind::Warehouse {
        0.6
    } else {
        1.0
    }
}

/// A door width in cells: `narrow_door_fraction` of them from the narrow end.
fn door_width(c: &super::plan::CellParams, room_for: i32, cx: &mut Ctx) -> i32 {
    let hi = c.door.1.min(room_for - 2 * c.jamb).max(c.door.0);
    if cx.rng.gen_bool(cx.p.narrow_door_fraction) {
        pick(&mut cx.rng, c.door.0, c.narrow_max.min(hi))
    } else {
        pick(&mut cx.rng, c.door.0, hi)
    }
}

/// Half the doors sit near a corner (as real doors do), the others anywhere.
fn door_pos(iv: &Interval, w: i32, jamb: i32, cx: &mut Ctx) -> i32 {
    let (lo, hi) = (iv.s + jamb, iv.e - jamb - w);
    if cx.rng.gen_bool(0.5) {
        let near = pick(&mut cx.rng, 0, 4 * jamb);
        if cx.rng.gen_bool(0.5) {
            (lo + near).min(hi)
        } else {
            (hi - near).max(lo)
        }
    } else {
        pick(&mut cx.rng, lo, hi)
    }
}

fn centred(iv: &Interval, w: i32, jamb: i32, rng: &mut rand_chacha::ChaCha8Rng) -> i32 {
    let (lo, hi) = (iv.s + jamb, iv.e - jamb - w);
    let mid = (lo + hi) / 2;
    let j = (hi - lo) / 4;
    pick(rng, mid - j, mid + j).clamp(lo, hi.max(lo))
}

/// The wall of `iv` closes the corridor `corr`'s short end.
fn end_side(iv: &Interval, corr: &Rect) -> bool {
    let corridor_vertical = corr.h() > corr.w();
    // A vertical wall ends a horizontal corridor and vice versa.
    iv.vertical() != corridor_vertical
}

/// Along-wall extent `[lo, hi)` of a corridor's long axis.
fn corridor_span(corr: &Rect) -> (i32, i32) {
    if corr.h() > corr.w() {
        (corr.y0, corr.y1)
    } else {
        (corr.x0, corr.x1)
    }
}

fn corridor_and_room(iv: &Interval, kinds: &[RoomKind]) -> Option<(usize, usize)> {
    if kinds[iv.a].is_corridor() && kinds[iv.b].is_room() {
        Some((iv.a, iv.b))
    } else if kinds[iv.b].is_corridor() && kinds[iv.a].is_room() {
        Some((iv.b, iv.a))
    } else {
        None
    }
}

/// A room whose only door is narrow, at the end of a corridor (its end wall, or its side
/// within 2.5 m of an end). `(interval, position, width, room, corridor)`.
fn pick_narrow(
    ivs: &[Interval],
    usable: &[usize],
    rects: &[Rect],
    kinds: &[RoomKind],
    avoid: &[usize],
    cx: &mut Ctx,
) -> Option<(usize, i32, i32, usize, usize)> {
    let c = cx.c;
    let mut ends = Vec::new();
    let mut sides = Vec::new();
    for &i in usable {
        let iv = &ivs[i];
        let Some((corr, room)) = corridor_and_room(iv, kinds) else {
            continue;
        };
        if avoid.contains(&room) || rects[corr].long() < c.m(4.0) {
            continue;
        }
        if end_side(iv, &rects[corr]) {
            ends.push((i, corr, room, iv.s + c.jamb, iv.e - c.jamb));
        } else {
            let (lo, hi) = corridor_span(&rects[corr]);
            let reach = c.m(2.5);
            for (a, b) in [(lo, lo + reach), (hi - reach, hi)] {
                let (s, e) = (iv.s.max(a) + c.jamb, iv.e.min(b) - c.jamb);
                if e - s >= c.narrow_max {
                    sides.push((i, corr, room, s, e));
                }
            }
        }
    }
    let pool = if ends.is_empty() { &sides } else { &ends };
    let &(i, corr, room, s, e) = pool.choose(&mut cx.rng)?;
    let w = pick(&mut cx.rng, c.door.0, c.narrow_max.min(e - s));
    if e - s < w {
        return None;
    }
    let p = pick(&mut cx.rng, s, e - w);
    Some((i, p, w, room, corr))
}

/// A room whose only door is off a corridor ≥ 8 m long, ≥ 3 m from both its ends.
fn pick_grazing(
    ivs: &[Interval],
    usable: &[usize],
    rects: &[Rect],
    kinds: &[RoomKind],
    taken: &[usize],
    cx: &mut Ctx,
) -> Option<(usize, i32, i32, usize, usize)> {
    let c = cx.c;
    let w_hi = c.door.1.min(c.door.0 + c.m(0.2));
    let mut pool = Vec::new();
    for &i in usable {
        let iv = &ivs[i];
        let Some((corr, room)) = corridor_and_room(iv, kinds) else {
            continue;
        };
        if taken.contains(&room) || rects[corr].long() < c.m(8.0) || end_side(iv, &rects[corr]) {
            continue;
        }
        let (lo, hi) = corridor_span(&rects[corr]);
        let (s, e) = (
            iv.s.max(lo + c.m(3.0)) + c.jamb,
            iv.e.min(hi - c.m(3.0)) - c.jamb,
        );
        if e - s >= w_hi {
            pool.push((i, corr, room, s, e));
        }
    }
    let &(i, corr, room, s, e) = pool.choose(&mut cx.rng)?;
    let w = pick(&mut cx.rng, c.door.0, w_hi);
    let p = pick(&mut cx.rng, s, e - w);
    Some((i, p, w, room, corr))
}

/// Hops between rooms `a` and `b` in the room graph (`usize::MAX` when apart).
fn hops(adj: &[Vec<usize>], a: usize, b: usize) -> usize {
    let mut dist = vec![usize::MAX; adj.len()];
    dist[a] = 0;
    let mut q = VecDeque::from([a]);
    while let Some(r) = q.pop_front() {
        if r == b {
            return dist[r];
        }
        for &o in &adj[r] {
            if dist[o] == usize::MAX {
                dist[o] = dist[r] + 1;
                q.push_back(o);
            }
        }
    }
    usize::MAX
}
