//! Office: long corridors along the long side about every 13 m, cross corridors about
//! every 16 m present per band (so the grid has loops and gaps), some of them dead-end
//! stubs that stop at a room; the blocks between are rows of rooms on both sides.
//! Rooms over 30 m² are meeting rooms, under 7 m² storage; the largest room by a
//! corridor is the lobby (the start room).

use rand::Rng;

use crate::generate::geom::{Frame, Rect};
use crate::generate::plan::{near, pick, subdivide, CellParams, Ctx, LinkKind, Plan, RoomKind};

/// A piece of a band `[u0, u1)` and the stub inside it, if any.
type Piece = (i32, i32, Option<(usize, Seg)>);

#[derive(Clone, Copy)]
enum Seg {
    Full,
    Stub { from_below: bool, len: i32 },
}

/// The long corridors of a frame and the cross-corridor columns shared by every band.
struct Grid {
    f: Frame,
    zone: usize,
    /// Local u extent of the frame.
    lu: i32,
    /// The long corridors' room ids, bottom to top.
    corridors: Vec<usize>,
    /// The walls `(below, above)` each long corridor.
    walls: Vec<(i32, i32)>,
    /// Cross corridor columns `[u0, u1)`.
    cols: Vec<(i32, i32)>,
}

/// A band of rooms between long corridors (local v `[v0, v1)`), with the corridor and
/// its wall below and above, if any.
#[derive(Clone, Copy)]
struct Band {
    v0: i32,
    v1: i32,
    below: Option<(usize, i32)>,
    above: Option<(usize, i32)>,
}

impl Band {
    fn inner(&self) -> bool {
        self.below.is_some() && self.above.is_some()
    }
    /// Local v range of a full cross corridor through this band (through its walls).
    fn span(&self) -> (i32, i32) {
        (
            self.v0 - self.below.map_or(0, |b| b.1),
            self.v1 + self.above.map_or(0, |a| a.1),
        )
    }
}

/// Lays out an office in `area`: long corridors and bands of rooms between them, cross
/// corridors and stubs through the bands, then the room kinds.
pub fn plan(area: Rect, zone: usize, cx: &mut Ctx, plan: &mut Plan) {
    let c = cx.c;
    let f = Frame::random(area, true, &mut cx.rng);
    let (lu, lv) = (f.len_u(), f.len_v());
    let rmin = c.room.0;
    let inner_min = 2 * rmin + c.wall.1;
    let n = corridor_count(lv, &c);
    let mut cws: Vec<i32> = (0..n).map(|_| c.corridor(&mut cx.rng)).collect();
    let walls: Vec<(i32, i32)> = (0..n)
        .map(|_| (c.wall(&mut cx.rng), c.wall(&mut cx.rng)))
        .collect();
    let mins: Vec<i32> = (0..=n)
        .map(|i| if i == 0 || i == n { rmin } else { inner_min })
        .collect();
    let used = |cws: &[i32]| -> i32 { cws.iter().zip(&walls).map(|(cw, (a, b))| cw + a + b).sum() };
    if lv - used(&cws) < mins.iter().sum::<i32>() {
        cws.iter_mut().for_each(|w| *w = c.corridor.0);
    }
    let space = lv - used(&cws);
    if space < mins.iter().sum::<i32>() {
        // Too thin for a corridor with rooms on both sides: one row of offices.
        let rooms: Vec<usize> = subdivide(area, cx, 0.1)
            .into_iter()
            .map(|r| plan.room(r, RoomKind::Office, zone))
            .collect();
        assign_kinds(&rooms, &[], cx, plan);
        return;
    }
    let weights: Vec<f64> = (0..=n)
        .map(|i| if i == 0 || i == n { 1.0 } else { 2.0 })
        .collect();
    let bands = shares(space, &weights, &mins, cx);
    let (band_v, corridors) = long_corridors(&f, zone, &bands, &cws, &walls, plan);
    debug_assert_eq!(band_v.last().map(|b| b.1), Some(lv));
    let cols = cross_columns(lu, cx);
    let g = Grid {
        f,
        zone,
        lu,
        corridors,
        walls,
        cols,
    };
    let mut all_corr = g.corridors.clone();
    let mut rooms = Vec::new();
    for (i, &(v0, v1)) in band_v.iter().enumerate() {
        let band = Band {
            v0,
            v1,
            below: (i > 0).then(|| (g.corridors[i - 1], g.walls[i - 1].1)),
            above: (i < n).then(|| (g.corridors[i], g.walls[i].0)),
        };
        fill_band(&g, band, cx, plan, &mut all_corr, &mut rooms);
    }
    let corr_rects: Vec<Rect> = all_corr.iter().map(|&i| plan.rooms[i].rect).collect();
    assign_kinds(&rooms, &corr_rects, cx, plan);
}

/// Long corridors about every 13 m across local v (`lv` cells), fewer while the bands
/// between them could not hold a room on each side.
fn corridor_count(lv: i32, c: &CellParams) -> usize {
    let rmin = c.room.0;
    let inner_min = 2 * rmin + c.wall.1;
    let mut n = ((lv as f64 * c.res - 4.0) / 13.0).round().max(1.0) as usize;
    while n > 1
        && 2 * rmin + (n as i32 - 1) * inner_min + n as i32 * (c.corridor.1 + 2 * c.wall.1) > lv
    {
        n -= 1;
    }
    n
}

/// Adds the long corridors (widths `cws`, walls `walls`) between bands of depths
/// `bands`; returns the bands' local v ranges and the corridors' room ids.
fn long_corridors(
    f: &Frame,
    zone: usize,
    bands: &[i32],
    cws: &[i32],
    walls: &[(i32, i32)],
    plan: &mut Plan,
) -> (Vec<(i32, i32)>, Vec<usize>) {
    let n = cws.len();
    let mut v = 0;
    let mut band_v = Vec::with_capacity(n + 1);
    let mut corridors = Vec::with_capacity(n);
    for i in 0..=n {
        band_v.push((v, v + bands[i]));
        v += bands[i];
        if i < n {
            v += walls[i].0;
            let r = f.global_of(Rect::new(0, v, f.len_u(), v + cws[i]));
            corridors.push(plan.room(r, RoomKind::Corridor, zone));
            v += cws[i] + walls[i].1;
        }
    }
    (band_v, corridors)
}

/// Cross corridor columns about every 16 m along local u (`lu` cells), jittered by up
/// to an eighth of their spacing.
fn cross_columns(lu: i32, cx: &mut Ctx) -> Vec<(i32, i32)> {
    let c = cx.c;
    let m = ((lu as f64 * c.res - 6.0) / 16.0).round().max(0.0) as usize;
    let spacing = lu / (m as i32 + 1);
    (0..m)
        .map(|k| {
            let w = c.corridor(&mut cx.rng);
            let j = cx.rng.gen_range(-spacing / 8..=spacing / 8);
            let u0 = spacing * (k as i32 + 1) + j - w / 2;
            (u0, u0 + w)
        })
        .collect()
}

/// One band: which columns cross it, its full cross corridors, stubs and rooms.
fn fill_band(
    g: &Grid,
    band: Band,
    cx: &mut Ctx,
    plan: &mut Plan,
    all_corr: &mut Vec<usize>,
    rooms: &mut Vec<usize>,
) {
    let segs = band_segments(band, g.cols.len(), cx);
    let pieces = band_pieces(g, &segs, cx);
    full_cross_corridors(g, band, &segs, plan, all_corr);
    let blocks = band_blocks(g, band, &pieces, cx, plan, all_corr);
    for b in blocks {
        for r in subdivide(g.f.global_of(b), cx, 0.12) {
            rooms.push(plan.room(r, RoomKind::Office, g.zone));
        }
    }
}

/// Which of the `m` columns cross `band`, and how (full, or a stub); every inner band
/// gets a full cross corridor, so the grid has loops.
fn band_segments(band: Band, m: usize, cx: &mut Ctx) -> Vec<(usize, Seg)> {
    let c = cx.c;
    let rmin = c.room.0;
    let depth = band.v1 - band.v0;
    let inner = band.inner();
    let mut segs: Vec<(usize, Seg)> = Vec::new();
    for k in 0..m {
        if !cx.rng.gen_bool(if inner { 0.75 } else { 0.35 }) {
            continue;
        }
        let stub_len_max = depth - rmin - c.wall.1;
        if cx.rng.gen_bool(0.3) && stub_len_max >= c.m(2.0) {
            let from_below = match (band.below, band.above) {
                (Some(_), Some(_)) => cx.rng.gen_bool(0.5),
                (Some(_), None) => true,
                _ => false,
            };
            let len =
                pick(&mut cx.rng, c.m(2.0).max(depth * 35 / 100), stub_len_max).min(stub_len_max);
            segs.push((k, Seg::Stub { from_below, len }));
        } else {
            segs.push((k, Seg::Full));
        }
    }
    if inner && m > 0 && !segs.iter().any(|s| matches!(s.1, Seg::Full)) {
        let k = cx.rng.gen_range(0..m);
        segs.retain(|s| s.0 != k);
        segs.push((k, Seg::Full));
        segs.sort_by_key(|s| s.0);
    }
    segs
}

/// The pieces of a band between its full cross corridors, each holding at most one stub
/// that leaves a room's width on both sides.
fn band_pieces(g: &Grid, segs: &[(usize, Seg)], cx: &mut Ctx) -> Vec<Piece> {
    let c = cx.c;
    let rmin = c.room.0;
    let mut pieces: Vec<Piece> = Vec::new();
    let mut a = 0;
    for &(k, s) in segs {
        if let Seg::Full = s {
            let (u0, u1) = g.cols[k];
            pieces.push((a, u0 - c.wall(&mut cx.rng), None));
            a = u1 + c.wall(&mut cx.rng);
        }
    }
    pieces.push((a, g.lu, None));
    for &(k, s) in segs {
        if let Seg::Stub { .. } = s {
            let (u0, u1) = g.cols[k];
            let fits = |p: &Piece| {
                p.2.is_none() && u0 - c.wall.1 - p.0 >= rmin && p.1 - u1 - c.wall.1 >= rmin
            };
            if let Some(p) = pieces.iter_mut().find(|p| fits(p)) {
                p.2 = Some((k, s));
            }
        }
    }
    pieces
}

/// Adds the band's full cross corridors, open to the long corridors below and above.
fn full_cross_corridors(
    g: &Grid,
    band: Band,
    segs: &[(usize, Seg)],
    plan: &mut Plan,
    all_corr: &mut Vec<usize>,
) {
    let (lo, hi) = band.span();
    for &(k, s) in segs {
        if let Seg::Full = s {
            let (u0, u1) = g.cols[k];
            let id = plan.room(
                g.f.global_of(Rect::new(u0, lo, u1, hi)),
                RoomKind::Corridor,
                g.zone,
            );
            all_corr.push(id);
            for (other, _) in band.below.iter().chain(band.above.iter()) {
                plan.link(id, *other, LinkKind::Open);
            }
        }
    }
}

/// The band's blocks of rooms (local): whole pieces, or three around a stub (whose
/// corridor this adds, open to the long corridor it starts from).
fn band_blocks(
    g: &Grid,
    band: Band,
    pieces: &[Piece],
    cx: &mut Ctx,
    plan: &mut Plan,
    all_corr: &mut Vec<usize>,
) -> Vec<Rect> {
    let c = cx.c;
    let (bv0, bv1) = (band.v0, band.v1);
    let (lo, hi) = band.span();
    let mut blocks = Vec::new();
    for &(pa, pb, stub) in pieces {
        if pb - pa <= 0 {
            continue;
        }
        let Some((k, Seg::Stub { from_below, len })) = stub else {
            blocks.push(Rect::new(pa, bv0, pb, bv1));
            continue;
        };
        let (u0, u1) = g.cols[k];
        let (tl, tr, te) = (
            c.wall(&mut cx.rng),
            c.wall(&mut cx.rng),
            c.wall(&mut cx.rng),
        );
        let (corr, sv0, sv1, side_v0, side_v1, end_v0, end_v1) = if from_below {
            let Some((corr, _)) = band.below else {
                continue;
            };
            (corr, lo, bv0 + len, bv0, bv0 + len, bv0 + len + te, bv1)
        } else {
            let Some((corr, _)) = band.above else {
                continue;
            };
            (corr, bv1 - len, hi, bv1 - len, bv1, bv0, bv1 - len - te)
        };
        let id = plan.room(
            g.f.global_of(Rect::new(u0, sv0, u1, sv1)),
            RoomKind::Corridor,
            g.zone,
        );
        all_corr.push(id);
        plan.link(id, corr, LinkKind::Open);
        blocks.push(Rect::new(pa, side_v0, u0 - tl, side_v1));
        blocks.push(Rect::new(u1 + tr, side_v0, pb, side_v1));
        blocks.push(Rect::new(pa, end_v0, pb, end_v1));
    }
    blocks
}

/// Splits `space` cells in proportion to `weights` (jittered ±15 %), each at least its
/// minimum, summing exactly to `space` (the caller checked `space ≥ Σ mins`).
fn shares(space: i32, weights: &[f64], mins: &[i32], cx: &mut Ctx) -> Vec<i32> {
    let total: f64 = weights.iter().sum();
    let mut b: Vec<i32> = weights
        .iter()
        .zip(mins)
        .map(|(w, &lo)| ((space as f64 * w / total * cx.rng.gen_range(0.85..1.15)) as i32).max(lo))
        .collect();
    let mut diff = space - b.iter().sum::<i32>();
    let n = b.len();
    let mut i = 0usize;
    let mut stall = 0usize;
    while diff != 0 && stall <= n {
        let k = i % n;
        if diff > 0 {
            b[k] += 1;
            diff -= 1;
            stall = 0;
        } else if b[k] > mins[k] {
            b[k] -= 1;
            diff += 1;
            stall = 0;
        } else {
            stall += 1;
        }
        i += 1;
    }
    b
}

/// Meeting rooms over 30 m², storage under 7 m², the largest room by a corridor a lobby.
fn assign_kinds(rooms: &[usize], corridors: &[Rect], cx: &mut Ctx, plan: &mut Plan) {
    let m2 = cx.c.res * cx.c.res;
    for &i in rooms {
        let a = plan.rooms[i].rect.area() as f64 * m2;
        plan.rooms[i].kind = if a > 30.0 {
            RoomKind::Meeting
        } else if a < 7.0 {
            RoomKind::Storage
        } else {
            RoomKind::Office
        };
    }
    let gap = cx.c.wall.1;
    let by_corridor = |i: usize| corridors.iter().any(|r| near(&plan.rooms[i].rect, r, gap));
    let lobby = rooms
        .iter()
        .copied()
        .filter(|&i| by_corridor(i))
        .max_by_key(|&i| (plan.rooms[i].rect.area(), std::cmp::Reverse(i)))
        .or_else(|| {
            rooms
                .iter()
                .copied()
                .max_by_key(|&i| (plan.rooms[i].rect.area(), std::cmp::Reverse(i)))
        });
    if let Some(l) = lobby {
        plan.rooms[l].kind = RoomKind::Lobby;
        if plan.start_room.is_none() {
            plan.start_room = Some(l);
        }
    }
}
