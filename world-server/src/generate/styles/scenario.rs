//! The narrow-door scenario: a start hall at one end (the lobby), a corridor 1.4–1.7 m
//! wide leading from it along the long side, offices on both sides of the corridor, and
//! at the corridor's far end, across its end wall, the target room spanning the
//! building's width. The door stage gives the target room exactly one door, 0.7–0.8 m
//! (the narrow end of the door range), in that end wall; the clutter stage lines the
//! corridor with boxes and cabinets leaving at least `min_passage_m`.

use crate::generate::geom::{Frame, Rect};
use crate::generate::plan::{pick, subdivide, Ctx, LinkKind, Plan, RoomKind};

pub fn plan(area: Rect, zone: usize, cx: &mut Ctx, plan: &mut Plan) {
    let c = cx.c;
    let f = Frame::random(area, true, &mut cx.rng);
    let (lu, lv) = (f.len_u(), f.len_v());
    let hall_len = ((lu as f64 * 0.22) as i32).max(c.m(3.0));
    let target_len = ((lu as f64 * 0.22) as i32).clamp(c.m(3.0), c.m(5.0));
    // 1.4–1.7 m within the corridor range, and always room for the door and its jambs.
    let fit = c.narrow_max + 2 * c.jamb + 2;
    let cw_lo = c.corridor.0.max(c.m(1.4)).min(c.corridor.1).max(fit);
    let cw = pick(&mut cx.rng, cw_lo, c.corridor.1.min(c.m(1.7)).max(cw_lo));
    let (t1, t2, t3) = (
        c.wall(&mut cx.rng),
        c.wall(&mut cx.rng),
        c.wall(&mut cx.rng),
    );
    let slack = (lv - cw) / 2 - c.room.0 - c.wall.1;
    let vc = (lv - cw) / 2 + pick(&mut cx.rng, -slack.max(0) / 2, slack.max(0) / 2);
    let cu1 = lu - target_len - t1;
    let hall = plan.room(
        f.global_of(Rect::new(0, 0, hall_len, lv)),
        RoomKind::Lobby,
        zone,
    );
    let corridor = plan.room(
        f.global_of(Rect::new(hall_len, vc, cu1, vc + cw)),
        RoomKind::Corridor,
        zone,
    );
    plan.link(hall, corridor, LinkKind::Open);
    let target = plan.room(
        f.global_of(Rect::new(lu - target_len, 0, lu, lv)),
        RoomKind::Storage,
        zone,
    );
    let side_u0 = hall_len + c.wall(&mut cx.rng);
    for b in [
        Rect::new(side_u0, 0, cu1, vc - t2),
        Rect::new(side_u0, vc + cw + t3, cu1, lv),
    ] {
        for r in subdivide(f.global_of(b), cx, 0.0) {
            plan.room(r, RoomKind::Office, zone);
        }
    }
    plan.start_room = Some(hall);
    plan.forced_narrow = Some((corridor, target));
}
