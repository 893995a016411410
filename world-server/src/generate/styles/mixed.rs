//! Mixed: a building ≥ 24 m long is split across its long side into two zones (three,
//! 60 % of the time, from 45 m), each of a different style among house, office,
//! warehouse and maze; the doors between zones come from the shared door stage. A smaller
//! building takes one of those styles, drawn from the seed.

use rand::seq::SliceRandom;
use rand::Rng;

use crate::generate::geom::{partition_exact, Rect};
use crate::generate::params::Style;
use crate::generate::plan::{Ctx, Plan};

const ZONE_STYLES: [Style; 4] = [Style::House, Style::Office, Style::Warehouse, Style::Maze];

pub fn plan(area: Rect, cx: &mut Ctx, plan: &mut Plan) {
    let c = cx.c;
    let long = area.long();
    let mut styles = ZONE_STYLES;
    styles.shuffle(&mut cx.rng);
    let n = if long as f64 * c.res >= 45.0 && cx.rng.gen_bool(0.6) {
        3
    } else if long as f64 * c.res >= 24.0 {
        2
    } else {
        1
    };
    let walls: Vec<i32> = (1..n).map(|_| c.wall(&mut cx.rng)).collect();
    let parts = partition_exact(long, n, c.m(9.5), long, &walls, &mut cx.rng)
        .unwrap_or_else(|| vec![(0, long)]);
    let along_x = area.w() >= area.h();
    for (k, &(p0, len)) in parts.iter().enumerate() {
        let r = if along_x {
            Rect::new(area.x0 + p0, area.y0, area.x0 + p0 + len, area.y1)
        } else {
            Rect::new(area.x0, area.y0 + p0, area.x1, area.y0 + p0 + len)
        };
        let style = styles[k % styles.len()];
        plan.zones.push((style, r));
        let zone = plan.zones.len() - 1;
        super::plan(style, r, zone, false, cx, plan);
    }
}
