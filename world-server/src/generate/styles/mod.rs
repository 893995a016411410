//! One layout per style behind [`plan`]: each fills a zone's interior rectangle with rooms.

mod house;
mod maze;
mod mixed;
mod office;
mod scenario;
mod warehouse;

use super::geom::Rect;
use super::params::Style;
use super::plan::{Ctx, Plan};

/// Lays out `style` over the interior rectangle `area` (walls around it already solid).
/// `whole` is true for the whole building (a house may then take an L-shaped footprint).
pub fn plan(style: Style, area: Rect, zone: usize, whole: bool, cx: &mut Ctx, plan: &mut Plan) {
    if whole && style != Style::Mixed {
        plan.zones.push((style, area));
    }
    match style {
        Style::House => house::plan(area, zone, whole, cx, plan),
        Style::Office => office::plan(area, zone, cx, plan),
        Style::Warehouse => warehouse::plan(area, zone, cx, plan),
        Style::Maze => maze::plan(area, zone, cx, plan),
        Style::Mixed => mixed::plan(area, cx, plan),
        Style::NarrowDoor => scenario::plan(area, zone, cx, plan),
    }
}
