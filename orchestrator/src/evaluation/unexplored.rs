//! What the team left unexplored (issue 12, item 2): `unexplored_reachable_fraction` and
//! the largest unexplored reachable regions, so a run declared complete too early says so.
//!
//! The cells are those of `explored_fraction` (DESIGN §7): the world's reachable free cells
//! (4-connected to a true start), explored when any agent's map (placed by its true start
//! pose) marks the cell centre observed. The unexplored ones are grouped 4-connected, as
//! reachability is.

use ipc_types::tiles::TileStore;
use ipc_types::Pose2;
use world_server::world::World;

use crate::evaluation::placement::PlacedMap;
use crate::evaluation::schema::UnexploredRegion;

/// Smallest region listed, m².
pub const MIN_REGION_M2: f64 = 0.25;
/// Most regions listed.
pub const MAX_REGIONS: usize = 10;

/// The unexplored part of the reachable area.
#[derive(Debug, Clone, PartialEq)]
pub struct Unexplored {
    /// Share of reachable cells no map explored; None when nothing is reachable.
    pub fraction: Option<f64>,
    /// The largest regions of at least [`MIN_REGION_M2`], largest first (ties: lowest first
    /// cell), at most [`MAX_REGIONS`].
    pub regions: Vec<UnexploredRegion>,
    /// Regions of at least [`MIN_REGION_M2`] before the list was cut.
    pub region_count: usize,
}

/// Unexplored reachable cells of `maps` (each with its agent's true start pose); `reachable`
/// is indexed like `world.occupied` (missing cells count as unreachable).
pub fn unexplored(world: &World, reachable: &[bool], maps: &[(&TileStore, Pose2)]) -> Unexplored {
    let placed: Vec<PlacedMap> = maps
        .iter()
        .filter(|(m, _)| !m.tiles.is_empty())
        .map(|(m, p)| PlacedMap::new(m, *p))
        .collect();
    let (w, h) = (world.width, world.height);
    let mut open = vec![false; w * h];
    let (mut total, mut left) = (0usize, 0usize);
    for cy in 0..h {
        for cx in 0..w {
            let i = cy * w + cx;
            if !reachable.get(i).copied().unwrap_or(false) {
                continue;
            }
            total += 1;
            let (x, y) = world.cell_center(cx as i64, cy as i64);
            if !placed.iter().any(|m| m.at_world(x, y) != 0) {
                open[i] = true;
                left += 1;
            }
        }
    }
    let cell_m2 = world.resolution_m * world.resolution_m;
    let mut regions: Vec<(usize, usize, UnexploredRegion)> = Vec::new();
    let mut label = vec![false; w * h];
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !open[start] || label[start] {
            continue;
        }
        label[start] = true;
        stack.push(start);
        let (mut n, mut sx, mut sy) = (0usize, 0.0f64, 0.0f64);
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0usize, 0usize);
        while let Some(i) = stack.pop() {
            let (cx, cy) = (i % w, i / w);
            n += 1;
            let (x, y) = world.cell_center(cx as i64, cy as i64);
            sx += x;
            sy += y;
            x0 = x0.min(cx);
            y0 = y0.min(cy);
            x1 = x1.max(cx);
            y1 = y1.max(cy);
            let mut visit = |j: usize| {
                if open[j] && !label[j] {
                    label[j] = true;
                    stack.push(j);
                }
            };
            if cx > 0 {
                visit(i - 1);
            }
            if cx + 1 < w {
                visit(i + 1);
            }
            if cy > 0 {
                visit(i - w);
            }
            if cy + 1 < h {
                visit(i + w);
            }
        }
        let area_m2 = n as f64 * cell_m2;
        if area_m2 + 1e-9 < MIN_REGION_M2 {
            continue;
        }
        let res = world.resolution_m;
        let edge = |c: usize, o: f64| o + c as f64 * res;
        regions.push((
            n,
            start,
            UnexploredRegion {
                centroid_m: [sx / n as f64, sy / n as f64],
                bbox_m: [
                    edge(x0, world.origin_x_m),
                    edge(y0, world.origin_y_m),
                    edge(x1 + 1, world.origin_x_m),
                    edge(y1 + 1, world.origin_y_m),
                ],
                area_m2,
            },
        ));
    }
    regions.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    let region_count = regions.len();
    Unexplored {
        fraction: (total > 0).then(|| left as f64 / total as f64),
        regions: regions
            .into_iter()
            .take(MAX_REGIONS)
            .map(|(_, _, r)| r)
            .collect(),
        region_count,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::fixtures::{boxed_world, flood, store_with};

    #[test]
    fn regions_of_a_half_explored_box() {
        // 40 × 40 box, 38 × 38 reachable; the map explored columns 1..=20 (world), leaving a
        // 18 × 38 block on the right, and a 5 × 5 hole (0.0625 m², too small) on the left.
        let world = boxed_world(40, 40, 1.0, -2.0);
        let start = Pose2::new(1.0, -2.0, 0.0);
        let reachable = flood(&world, &[(1.5, -1.5)]);
        let cells: Vec<(i64, i64)> = (1..=20)
            .flat_map(|cx| (1..=38).map(move |cy| (cx, cy)))
            .filter(|&(cx, cy)| !((5..10).contains(&cx) && (5..10).contains(&cy)))
            .collect();
        let map = store_with(&cells, -20);
        let u = unexplored(&world, &reachable, &[(&map, start)]);
        let total = 38.0 * 38.0;
        let left = 18.0 * 38.0 + 25.0;
        assert!((u.fraction.unwrap() - left / total).abs() < 1e-12);
        assert_eq!(u.region_count, 1);
        let r = &u.regions[0];
        assert!((r.area_m2 - 18.0 * 38.0 * 0.0025).abs() < 1e-9);
        assert_eq!(
            r.bbox_m,
            [
                1.0 + 21.0 * 0.05,
                -2.0 + 0.05,
                1.0 + 39.0 * 0.05,
                -2.0 + 39.0 * 0.05
            ]
        );
        assert!((r.centroid_m[0] - (1.0 + 30.0 * 0.05)).abs() < 1e-9);
        assert!((r.centroid_m[1] - (-2.0 + 20.0 * 0.05)).abs() < 1e-9);
        // Nothing explored: everything is one region; nothing reachable: no fraction.
        let none = unexplored(&world, &reachable, &[]);
        assert_eq!(none.fraction, Some(1.0));
        assert_eq!(none.regions.len(), 1);
        let empty = unexplored(&world, &[], &[(&map, start)]);
        assert_eq!(empty.fraction, None);
        assert!(empty.regions.is_empty());
    }

    #[test]
    fn at_most_ten_regions_largest_first() {
        // A map that explores everything but 12 separate squares of growing size.
        let world = boxed_world(200, 40, 0.0, 0.0);
        let reachable = flood(&world, &[(0.5, 0.5)]);
        let mut holes = Vec::new();
        for k in 0..12i64 {
            let side = 10 + k; // 10 cells = 0.5 m → 0.25 m²
            let x0 = 2 + k * 16;
            for cx in x0..x0 + side.min(14) {
                for cy in 2..2 + side {
                    holes.push((cx, cy));
                }
            }
        }
        let cells: Vec<(i64, i64)> = (1..199)
            .flat_map(|cx| (1..39).map(move |cy| (cx, cy)))
            .filter(|c| !holes.contains(c))
            .collect();
        let map = store_with(&cells, -20);
        let u = unexplored(&world, &reachable, &[(&map, Pose2::IDENTITY)]);
        assert_eq!(u.region_count, 12);
        assert_eq!(u.regions.len(), MAX_REGIONS);
        assert!(u.regions.windows(2).all(|w| w[0].area_m2 >= w[1].area_m2));
    }
}
