//! House: a hall (1.2–2 m) along the long side with rooms on one or both sides and a
//! row of rooms across its end; deep strips get back rooms reached through front rooms.
//! A whole-building house is L-shaped with probability 0.45 when both sides are ≥ 12 m.

use rand::Rng;

use crate::generate::geom::{Frame, Rect};
use crate::generate::plan::{subdivide, Ctx, Plan, RoomKind};

pub fn plan(area: Rect, zone: usize, whole: bool, cx: &mut Ctx, plan: &mut Plan) {
    let c = cx.c;
    let mut rooms = Vec::new();
    if whole && area.w() >= c.m(12.0) && area.h() >= c.m(12.0) && cx.rng.gen_bool(0.45) {
        // Local frame with the missing corner at high u, high v.
        let f = Frame::random(area, false, &mut cx.rng);
        let (lu, lv) = (f.len_u(), f.len_v());
        let kw = (lu as f64 * cx.rng.gen_range(0.3..0.45)) as i32;
        let kh = (lv as f64 * cx.rng.gen_range(0.3..0.45)) as i32;
        let t = c.wall(&mut cx.rng);
        let main = f.global_of(Rect::new(0, 0, lu, lv - kh));
        let wing = f.global_of(Rect::new(0, lv - kh + t, lu - kw, lv));
        let e = c.ext_wall;
        plan.outside
            .push(f.global_of(Rect::new(lu - kw + t, lv - kh + t, lu + e, lv + e)));
        core(main, zone, cx, plan, &mut rooms);
        for r in subdivide(wing, cx, 0.1) {
            rooms.push(plan.room(r, RoomKind::Bedroom, zone));
        }
    } else {
        core(area, zone, cx, plan, &mut rooms);
    }
    assign_kinds(&rooms, cx, plan);
}

/// The hall and the rooms around it; pushes the rooms (not the hall) to `rooms`.
fn core(area: Rect, zone: usize, cx: &mut Ctx, plan: &mut Plan, rooms: &mut Vec<usize>) {
    let c = cx.c;
    let f = Frame::random(area, true, &mut cx.rng);
    let (lu, lv) = (f.len_u(), f.len_v());
    let rmin = c.room.0;
    let hw_max = c.corridor.1.min(c.m(2.0)).max(c.corridor.0);
    let hw = cx.rng.gen_range(c.corridor.0..=hw_max);
    let (t1, t2, t3) = (
        c.wall(&mut cx.rng),
        c.wall(&mut cx.rng),
        c.wall(&mut cx.rng),
    );
    if lv < hw + t2 + rmin {
        // Too thin for a hall: one row of rooms.
        for r in subdivide(area, cx, 0.1) {
            rooms.push(plan.room(r, RoomKind::Bedroom, zone));
        }
        return;
    }
    let double = lv >= 2 * rmin + hw + t1 + t2;
    let vh = if double {
        let (lo, hi) = (rmin + t1, lv - rmin - t2 - hw);
        // Average of two draws: halls sit near the middle more often than at a side.
        (cx.rng.gen_range(lo..=hi) + cx.rng.gen_range(lo..=hi)) / 2
    } else {
        0
    };
    let mut hl = (lu as f64 * cx.rng.gen_range(0.55..1.0)) as i32;
    if lu - hl - t3 < rmin {
        hl = lu;
    }
    plan.room(
        f.global_of(Rect::new(0, vh, hl, vh + hw)),
        RoomKind::Hall,
        zone,
    );
    let mut blocks = vec![Rect::new(0, vh + hw + t2, hl, lv)];
    if double {
        blocks.push(Rect::new(0, 0, hl, vh - t1));
    }
    if hl < lu {
        blocks.push(Rect::new(hl + t3, 0, lu, lv));
    }
    for b in blocks {
        for r in subdivide(f.global_of(b), cx, 0.15) {
            rooms.push(plan.room(r, RoomKind::Bedroom, zone));
        }
    }
}

/// Largest room: living room (the start room); next: kitchen; rooms under 7 m²: baths.
fn assign_kinds(rooms: &[usize], cx: &mut Ctx, plan: &mut Plan) {
    let mut by_area: Vec<usize> = rooms.to_vec();
    by_area.sort_by_key(|&i| (std::cmp::Reverse(plan.rooms[i].rect.area()), i));
    let m2 = cx.c.res * cx.c.res;
    for (rank, &i) in by_area.iter().enumerate() {
        let area_m2 = plan.rooms[i].rect.area() as f64 * m2;
        plan.rooms[i].kind = match rank {
            0 => RoomKind::Living,
            1 => RoomKind::Kitchen,
            _ if area_m2 < 7.0 => RoomKind::Bath,
            _ => RoomKind::Bedroom,
        };
    }
    if let Some(&living) = by_area.first() {
        if plan.start_room.is_none() {
            plan.start_room = Some(living);
        }
    }
}
