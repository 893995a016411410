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

/// Carves the pre-decided links, decides the doors and carves them into `canvas`.
pub fn connect(canvas: &mut Canvas, plan: &Plan, cx: &mut Ctx) -> Result<Connections, String> {
    let c = cx.c;
    let rects: Vec<Rect> = plan.rooms.iter().map(|r| r.rect).collect();
    let kinds: Vec<RoomKind> = plan.rooms.iter().map(|r| r.kind).collect();
    let n = rects.len();
    let mut out = Connections::default();
    for l in &plan.links {
        match l.kind {
            LinkKind::Open => {}
            LinkKind::Opening(r) | LinkKind::Door(r) => {
                canvas.fill(r, Cell::Free);
                let vertical_wall = passage_vertical_wall(&rects[l.a], &rects[l.b], r.h() > r.w());
                out.doors.push(DoorRec {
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
    let owner = owners(canvas, &rects);
    let ivs = intervals(canvas, &owner, &rects, c.wall.1);
    let min_len = c.door.0 + 2 * c.jamb;
    let usable: Vec<usize> = (0..ivs.len())
        .filter(|&i| ivs[i].len() >= min_len)
        .collect();

    // Hard features: choose the rooms and their doors first.
    let mut forced: Vec<(usize, i32, i32)> = Vec::new(); // (interval, position, width)
    let mut single: Vec<usize> = Vec::new();
    let mut narrow: Option<(usize, usize)> = None; // (room, corridor)
    let mut grazing: Option<(usize, usize)> = None;
    if let Some((corr, room)) = plan.forced_narrow {
        let pick_iv = usable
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
        let w = pick(
            &mut cx.rng,
            c.door.0,
            c.narrow_max.min(ivs[pick_iv].len() - 2 * c.jamb),
        );
        let p = centred(&ivs[pick_iv], w, c.jamb, &mut cx.rng);
        forced.push((pick_iv, p, w));
        single.push(room);
        narrow = Some((room, corr));
    } else if cx.p.hard_features {
        let avoid: Vec<usize> = plan.start_room.into_iter().collect();
        if let Some((i, p, w, room, corr)) = pick_narrow(&ivs, &usable, &rects, &kinds, &avoid, cx)
        {
            forced.push((i, p, w));
            single.push(room);
            narrow = Some((room, corr));
        }
    }
    // The scenario stays as documented: its narrow door is its only feature.
    if cx.p.hard_features && plan.forced_narrow.is_none() {
        let avoid: Vec<usize> = single.iter().copied().chain(plan.start_room).collect();
        if let Some((i, p, w, room, corr)) = pick_grazing(&ivs, &usable, &rects, &kinds, &avoid, cx)
        {
            forced.push((i, p, w));
            single.push(room);
            grazing = Some((room, corr));
        }
    }

    // Spanning tree over weighted candidates; drop features that would cut a room off.
    let mut cands: Vec<(f64, usize)> = usable
        .iter()
        .filter_map(|&i| {
            let iv = &ivs[i];
            tree_weight(kinds[iv.a], kinds[iv.b]).map(|w| (w + cx.rng.gen_range(0.0..1.0), i))
        })
        .collect();
    cands.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    let mut chosen: Vec<(usize, i32, i32)>;
    loop {
        let mut uf = Uf((0..n).collect());
        for l in &plan.links {
            uf.union(l.a, l.b);
        }
        chosen = forced.clone();
        for &(i, _, _) in &forced {
            uf.union(ivs[i].a, ivs[i].b);
        }
        for &(_, i) in &cands {
            let iv = &ivs[i];
            if single.contains(&iv.a) || single.contains(&iv.b) {
                continue;
            }
            if uf.union(iv.a, iv.b) {
                let w = door_width(&c, iv.len(), cx);
                let p = door_pos(iv, w, c.jamb, cx);
                chosen.push((i, p, w));
            }
        }
        let root = uf.find(0);
        if (1..n).all(|r| uf.find(r) == root) {
            break;
        }
        // Drop the last feature (grazing first, then narrow unless the scenario forces it).
        if grazing.is_some() {
            grazing = None;
        } else if narrow.is_some() && plan.forced_narrow.is_none() {
            narrow = None;
        } else {
            return Err(format!(
                "the rooms cannot all be joined by doors ({n} rooms)"
            ));
        }
        let keep: Vec<usize> = [narrow.map(|x| x.0), grazing.map(|x| x.0)]
            .into_iter()
            .flatten()
            .collect();
        forced.retain(|&(i, _, _)| keep.contains(&ivs[i].a) || keep.contains(&ivs[i].b));
        single = keep;
    }

    // Loops: extra doors between pairs not yet joined by a door.
    let mut joined: BTreeSet<(usize, usize)> =
        chosen.iter().map(|&(i, _, _)| pair(&ivs[i])).collect();
    for l in &plan.links {
        joined.insert(sorted(l.a, l.b));
    }
    let mut rest: Vec<usize> = Vec::new();
    for &i in &usable {
        let iv = &ivs[i];
        if single.contains(&iv.a) || single.contains(&iv.b) || joined.contains(&pair(iv)) {
            continue;
        }
        let f = loop_factor(kinds[iv.a], kinds[iv.b]);
        if f <= 0.0 {
            continue;
        }
        if cx.rng.gen_bool((cx.p.loop_probability * f).clamp(0.0, 1.0)) {
            let w = door_width(&c, iv.len(), cx);
            let p = door_pos(iv, w, c.jamb, cx);
            chosen.push((i, p, w));
            joined.insert(pair(iv));
        } else {
            rest.push(i);
        }
    }
    let edges_now = plan.links.len() + chosen.len();
    let long_m = canvas.w.max(canvas.h) as f64 * c.res;
    if edges_now < n && long_m >= 19.5 {
        // No loop yet: of a few candidates, the door joining rooms furthest apart.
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
        rest.retain(|&i| loop_factor(kinds[ivs[i].a], kinds[ivs[i].b]) > 0.0);
        rest.shuffle(&mut cx.rng);
        let best = rest
            .iter()
            .take(48)
            .map(|&i| (hops(&adj, ivs[i].a, ivs[i].b), i))
            .max_by(|x, y| x.0.cmp(&y.0).then(y.1.cmp(&x.1)));
        if let Some((_, i)) = best {
            let w = door_width(&c, ivs[i].len(), cx);
            let p = door_pos(&ivs[i], w, c.jamb, cx);
            chosen.push((i, p, w));
        }
    }

    for &(i, p, w) in &chosen {
        let iv = &ivs[i];
        let rect = iv.door_rect(&rects, p, w);
        canvas.fill(rect, Cell::Free);
        out.doors.push(DoorRec {
            a: iv.a,
            b: iv.b,
            rect,
            kind: DoorKind::Door,
            vertical_wall: iv.vertical(),
            width: w,
        });
    }
    let door_of = |room: usize, doors: &[DoorRec]| {
        doors
            .iter()
            .position(|d| d.a == room || d.b == room)
            .unwrap_or(usize::MAX)
    };
    out.narrow = narrow.map(|(r, c)| (r, door_of(r, &out.doors), c));
    out.grazing = grazing.map(|(r, c)| (r, door_of(r, &out.doors), c));
    out.cycles = (plan.links.len() + chosen.len() + 1).saturating_sub(n);
    Ok(out)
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
