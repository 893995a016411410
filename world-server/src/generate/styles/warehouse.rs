//! Warehouse: a strip of offices (with a corridor in front of them 75 % of the time when
//! there is room) along one long side, and a hall with shelf rows (placed by the clutter
//! stage over [`Shelving`]) around a perimeter aisle, and a loading zone at one end where
//! the team starts.

use rand::Rng;

use crate::generate::geom::{Frame, Rect};
use crate::generate::plan::{pick, subdivide, Ctx, Plan, RoomKind, Shelving};

pub fn plan(area: Rect, zone: usize, cx: &mut Ctx, plan: &mut Plan) {
    let c = cx.c;
    let f = Frame::random(area, true, &mut cx.rng);
    let (lu, lv) = (f.len_u(), f.len_v());
    let rmin = c.room.0;
    let t = c.wall(&mut cx.rng);
    // Office strip depth: a quarter of the short side, 3–6 m, leaving ≥ 6 m of hall.
    let mut sd = ((lv as f64 * 0.25) as i32).clamp(c.m(3.0).max(rmin), c.m(6.0).max(rmin));
    if lv - sd - t < c.m(6.0) {
        sd = 0;
    }
    let mut offices = Vec::new();
    if sd > 0 {
        let with_corridor = sd >= c.m(5.0)
            && lu >= c.m(20.0)
            && sd - c.corridor.0 - c.wall.1 >= rmin
            && cx.rng.gen_bool(0.75);
        let strip_depth = if with_corridor {
            let cw = pick(
                &mut cx.rng,
                c.corridor.0,
                c.corridor.1.min(c.corridor.0 + c.m(0.4)),
            );
            let t2 = c.wall(&mut cx.rng);
            let od = sd - cw - t2;
            plan.room(
                f.global_of(Rect::new(0, od + t2, lu, sd)),
                RoomKind::Corridor,
                zone,
            );
            od
        } else {
            sd
        };
        for r in subdivide(f.global_of(Rect::new(0, 0, lu, strip_depth)), cx, 0.1) {
            offices.push(plan.room(r, RoomKind::Office, zone));
        }
    }
    let hv0 = if sd > 0 { sd + t } else { 0 };
    let hall_local = Rect::new(0, hv0, lu, lv);
    let hall = plan.room(f.global_of(hall_local), RoomKind::Warehouse, zone);
    // Smallest office: storage.
    if let Some(&s) = offices
        .iter()
        .min_by_key(|&&i| (plan.rooms[i].rect.area(), i))
    {
        if offices.len() > 2 {
            plan.rooms[s].kind = RoomKind::Storage;
        }
    }
    // Loading zone at the far end, start region in it.
    let lz = pick(&mut cx.rng, c.m(4.0), c.m(6.0))
        .min(lu / 3)
        .max(c.m(3.0));
    let zone_local = Rect::new(lu - lz, hv0, lu, lv);
    plan.keep_free.push(f.global_of(zone_local));
    let s = c.m(2.4).min(lz - c.m(0.6)).min(hall_local.h() - c.m(0.6));
    let (zu, zv) = (lu - lz / 2, (hv0 + lv) / 2);
    plan.start_region = Some(f.global_of(Rect::new(
        zu - s / 2,
        zv - s / 2,
        zu - s / 2 + s,
        zv - s / 2 + s,
    )));
    plan.start_room = Some(hall);
    // Shelving inside a perimeter aisle, short of the loading zone.
    let pa = pick(&mut cx.rng, c.m(1.5), c.m(2.5));
    let shelf_local = Rect::new(pa, hv0 + pa, lu - lz - c.m(1.5), lv - pa);
    if shelf_local.w() >= c.m(2.0) && shelf_local.h() >= c.m(2.0) {
        let along_u = cx.rng.gen_bool(0.7);
        plan.shelving.push(Shelving {
            room: hall,
            area: f.global_of(shelf_local),
            rows_along_x: along_u != f.transpose,
        });
    }
}
