//! Map accuracy that discriminates (issue 13, item 1; DESIGN §7): wall distances, wall
//! precision / recall, free-space IoU, false free space, closed doorways and SSIM over the
//! explored area, for one final fused map against the ground truth.
//!
//! The map is placed in `world` exactly as for `map_ssim` (its agent's true start pose, each
//! world cell read at its centre, [`maps::classify_agent_map`]): occupied = value ≥
//! `LOGODDS_OCCUPIED_Q`, free = negative, unknown = 0, weakly positive = uncertain (neither
//! wall nor free, but explored). Definitions (distances between cell centres, in metres):
//!
//! * **true wall cells**: solid cells 8-adjacent to a free cell — the walls of the
//!   ground-truth image (`maps/ground_truth.png`); **seen** true wall cells: those some
//!   robot's lidar ended a beam in ([`crate::evaluation::seen`]), the walls a map could
//!   know;
//! * `wall_error_m` = ½ (mean over occupied map cells of the distance to the nearest true
//!   wall cell + mean over seen true wall cells of the distance to the nearest occupied map
//!   cell) — a symmetric Chamfer distance; `wall_error_p95_m` the 95th percentile (nearest
//!   rank) of both sets of distances pooled. Null when the map has no occupied cell or no
//!   true wall was seen;
//! * `wall_precision` = share of occupied map cells within [`WALL_TOLERANCE_M`] (0.10 m) of
//!   a true wall cell (null without occupied cells); `wall_recall` = share of seen true wall
//!   cells within 0.10 m of an occupied map cell (null when no wall was seen); `wall_f1`
//!   their harmonic mean (0 when both are 0; a map without occupied cells has F1 0; null
//!   when recall is);
//! * `free_iou` = |map-free ∧ truly free| / |map-free ∨ truly free| over the cells the map
//!   explored (free, uncertain or occupied — the `explored_fraction` rule), so what the map
//!   never saw is left to `explored_fraction`; `false_free_fraction` = share of the map's free
//!   cells that are truly solid;
//! * `doorways_closed`: true doorways ([`crate::evaluation::doorways`]) with an occupied
//!   map cell among the gap's free cells farther than the 0.10 m tolerance from every true
//!   wall — a jamb drawn a cell thick does not close a door, a wall across it does;
//! * `map_ssim_explored`: `map_ssim`'s SSIM map averaged over the pixels the map explored
//!   ([`ssim::map_ssim_with_explored`]).

use ipc_types::raster::GreyImage;
use world_server::world::World;

use crate::evaluation::doorways::{find_doorways, Doorway};
use crate::evaluation::edt::{squared_distance, NO_SOURCE};
use crate::evaluation::maps::{self, CellClass};
use crate::evaluation::schema::MapAccuracy;
use crate::evaluation::ssim;

/// Tolerance of wall precision and recall, and of doorway closing (issue 13).
pub const WALL_TOLERANCE_M: f64 = 0.10;

/// Percentile of `wall_error_p95_m`.
pub const WALL_ERROR_PERCENTILE: f64 = 0.95;

/// The ground truth prepared once per run.
pub struct TruthGrid {
    pub width: usize,
    pub height: usize,
    pub resolution_m: f64,
    /// True wall cells (indexed like `world.occupied`).
    pub wall: Vec<bool>,
    /// Squared distance in cells to the nearest true wall cell.
    pub wall_d2: Vec<u64>,
    /// True wall cells some lidar saw.
    pub seen_wall: Vec<bool>,
    pub seen_wall_count: usize,
    /// Truly solid cells.
    pub solid: Vec<bool>,
    pub doorways: Vec<Doorway>,
    /// Per doorway, its gap cells farther than the tolerance from every true wall.
    pub door_cores: Vec<Vec<usize>>,
    /// The ground truth as `map_ssim` renders it.
    pub image: GreyImage,
}

impl TruthGrid {
    /// `seen` marks the cells some lidar ended a beam in ([`crate::evaluation::seen`]);
    /// only true wall cells of it count.
    pub fn new(world: &World, seen: &[bool]) -> TruthGrid {
        let (w, h) = (world.width, world.height);
        let mut wall = vec![false; w * h];
        for cy in 0..h as i64 {
            for cx in 0..w as i64 {
                if !world.is_occupied(cx, cy) {
                    continue;
                }
                let touches_free = (-1..=1)
                    .flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)))
                    .any(|(dx, dy)| (dx, dy) != (0, 0) && !world.is_occupied(cx + dx, cy + dy));
                wall[cy as usize * w + cx as usize] = touches_free;
            }
        }
        let wall_d2 = squared_distance(&wall, w, h);
        let seen_wall: Vec<bool> = wall
            .iter()
            .enumerate()
            .map(|(i, &is_wall)| is_wall && seen.get(i).copied().unwrap_or(false))
            .collect();
        let seen_wall_count = seen_wall.iter().filter(|&&s| s).count();
        let tol2 = tolerance_cells2(world.resolution_m);
        let doorways = find_doorways(world);
        let door_cores = doorways
            .iter()
            .map(|d| {
                d.cells
                    .iter()
                    .copied()
                    .filter(|&i| wall_d2[i] != NO_SOURCE && wall_d2[i] as f64 > tol2)
                    .collect()
            })
            .collect();
        TruthGrid {
            width: w,
            height: h,
            resolution_m: world.resolution_m,
            wall,
            wall_d2,
            seen_wall,
            seen_wall_count,
            solid: world.occupied.clone(),
            doorways,
            door_cores,
            image: maps::render_ground_truth(world),
        }
    }
}

/// The tolerance as a squared cell count, with slack for rounding (0.10 m at 0.05 m is
/// exactly 2 cells).
fn tolerance_cells2(resolution_m: f64) -> f64 {
    let t = WALL_TOLERANCE_M / resolution_m;
    t * t + 1e-6
}

/// One map against the truth.
#[derive(Debug, Clone, PartialEq)]
pub struct MapComparison {
    pub accuracy: MapAccuracy,
    /// `map_ssim` of the same map (computed with the SSIM map of `map_ssim_explored`).
    pub map_ssim: Option<f64>,
    /// Indices into [`TruthGrid::doorways`] of the doorways this map closes.
    pub closed_doorways: Vec<usize>,
}

/// The image of a classified map on the world grid (north up), identical to
/// [`maps::render_agent_map`] of the same map.
pub fn image_of_classes(truth: &TruthGrid, classes: &[CellClass]) -> GreyImage {
    let (w, h) = (truth.width, truth.height);
    let mut img = GreyImage::filled(w, h, maps::UNKNOWN);
    for cy in 0..h {
        for cx in 0..w {
            let c = classes
                .get(cy * w + cx)
                .copied()
                .unwrap_or(CellClass::Unknown);
            img.put(cx, h - 1 - cy, maps::grey_of_class(c));
        }
    }
    img
}

/// Squared distance (cells) from every cell to the nearest occupied cell of `classes`.
pub fn occupied_d2(truth: &TruthGrid, classes: &[CellClass]) -> Vec<u64> {
    let occ: Vec<bool> = classes.iter().map(|&c| c == CellClass::Occupied).collect();
    squared_distance(&occ, truth.width, truth.height)
}

/// Nearest-rank percentile of unsorted values (`q` in (0, 1]); None when empty.
pub fn percentile(values: &mut [f64], q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let rank = ((q * values.len() as f64).ceil() as usize).clamp(1, values.len());
    Some(values[rank - 1])
}

/// Scores one classified map (indexed like `world.occupied`, from
/// [`maps::classify_agent_map`]) against the truth. See the module docs.
pub fn compare(truth: &TruthGrid, classes: &[CellClass]) -> MapComparison {
    let n = truth.width * truth.height;
    let res = truth.resolution_m;
    let tol2 = tolerance_cells2(res);
    let class = |i: usize| classes.get(i).copied().unwrap_or(CellClass::Unknown);
    let dist = |d2: u64| (d2 as f64).sqrt() * res;

    // Map → truth.
    let mut map_to_truth = Vec::new();
    let mut near_wall = 0usize;
    let walls_exist = truth.wall.iter().any(|&w| w);
    for i in 0..n {
        if class(i) == CellClass::Occupied && walls_exist {
            let d2 = truth.wall_d2[i];
            map_to_truth.push(dist(d2));
            if d2 as f64 <= tol2 {
                near_wall += 1;
            }
        }
    }
    // Truth → map.
    let map_d2 = occupied_d2(truth, classes);
    let has_occupied = map_d2.first().is_some_and(|&d| d != NO_SOURCE);
    let mut truth_to_map = Vec::new();
    let mut found = 0usize;
    for i in (0..n).filter(|&i| truth.seen_wall[i]) {
        let d2 = map_d2[i];
        if d2 != NO_SOURCE {
            truth_to_map.push(dist(d2));
        }
        if d2 != NO_SOURCE && d2 as f64 <= tol2 {
            found += 1;
        }
    }
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let precision =
        (!map_to_truth.is_empty()).then(|| near_wall as f64 / map_to_truth.len() as f64);
    let recall = (truth.seen_wall_count > 0).then(|| found as f64 / truth.seen_wall_count as f64);
    let f1 = recall.map(|r| {
        let p = precision.unwrap_or(0.0);
        if p + r > 0.0 {
            2.0 * p * r / (p + r)
        } else {
            0.0
        }
    });
    let both = has_occupied && truth.seen_wall_count > 0 && !map_to_truth.is_empty();
    let (m2t, t2m) = (mean(&map_to_truth), mean(&truth_to_map));
    let wall_error_m = if both {
        m2t.zip(t2m).map(|(a, b)| (a + b) / 2.0)
    } else {
        None
    };
    let wall_error_p95_m = if both {
        let mut pooled: Vec<f64> = map_to_truth.iter().chain(&truth_to_map).copied().collect();
        percentile(&mut pooled, WALL_ERROR_PERCENTILE)
    } else {
        None
    };

    // Free space.
    let (mut inter, mut union, mut map_free, mut false_free) = (0usize, 0usize, 0usize, 0usize);
    for i in 0..n {
        let c = class(i);
        if !c.explored() {
            continue;
        }
        let a = c == CellClass::Free;
        let t = !truth.solid[i];
        if a && t {
            inter += 1;
        }
        if a || t {
            union += 1;
        }
        if a {
            map_free += 1;
            if !t {
                false_free += 1;
            }
        }
    }

    // Doorways.
    let closed_doorways: Vec<usize> = truth
        .door_cores
        .iter()
        .enumerate()
        .filter(|(_, core)| core.iter().any(|&i| class(i) == CellClass::Occupied))
        .map(|(k, _)| k)
        .collect();

    // SSIM, whole box and explored pixels.
    let image = image_of_classes(truth, classes);
    let (w, h) = (truth.width, truth.height);
    let mut explored_px = vec![false; n];
    for cy in 0..h {
        for cx in 0..w {
            explored_px[(h - 1 - cy) * w + cx] = class(cy * w + cx).explored();
        }
    }
    let (map_ssim, map_ssim_explored) =
        match ssim::map_ssim_with_explored(&truth.image, &image, &explored_px) {
            Ok((all, part)) => (Some(all), part),
            Err(_) => (None, None),
        };

    MapComparison {
        accuracy: MapAccuracy {
            wall_error_m,
            wall_error_p95_m,
            wall_error_map_to_truth_m: if walls_exist { m2t } else { None },
            wall_error_truth_to_map_m: if has_occupied { t2m } else { None },
            wall_precision: precision,
            wall_recall: recall,
            wall_f1: f1,
            free_iou: (union > 0).then(|| inter as f64 / union as f64),
            false_free_fraction: (map_free > 0).then(|| false_free as f64 / map_free as f64),
            doorways_closed: Some(closed_doorways.len()),
            map_ssim_explored,
        },
        map_ssim,
        closed_doorways,
    }
}

/// Mean of the known values; None when there is none.
fn mean_known(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in values.flatten().filter(|v| v.is_finite()) {
        sum += v;
        n += 1;
    }
    (n > 0).then(|| sum / n as f64)
}

/// The team's map accuracy: each value the mean over the scored maps, but
/// `doorways_closed` = doorways closed by at least one of them (`closed_by_any`); all null
/// when no map was scored.
pub fn team_accuracy(scored: &[&MapAccuracy], closed_by_any: usize) -> MapAccuracy {
    if scored.is_empty() {
        return MapAccuracy::default();
    }
    let m = |f: fn(&MapAccuracy) -> Option<f64>| mean_known(scored.iter().map(|a| f(a)));
    MapAccuracy {
        wall_error_m: m(|a| a.wall_error_m),
        wall_error_p95_m: m(|a| a.wall_error_p95_m),
        wall_error_map_to_truth_m: m(|a| a.wall_error_map_to_truth_m),
        wall_error_truth_to_map_m: m(|a| a.wall_error_truth_to_map_m),
        wall_precision: m(|a| a.wall_precision),
        wall_recall: m(|a| a.wall_recall),
        wall_f1: m(|a| a.wall_f1),
        free_iou: m(|a| a.free_iou),
        false_free_fraction: m(|a| a.false_free_fraction),
        doorways_closed: Some(closed_by_any),
        map_ssim_explored: m(|a| a.map_ssim_explored),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::doorways::tests::two_rooms;

    /// The map a perfect robot makes: every free cell free, every true wall occupied.
    fn perfect(world: &World, truth: &TruthGrid) -> Vec<CellClass> {
        (0..world.width * world.height)
            .map(|i| {
                if truth.wall[i] {
                    CellClass::Occupied
                } else if world.occupied[i] {
                    CellClass::Unknown
                } else {
                    CellClass::Free
                }
            })
            .collect()
    }

    /// `classes` moved by (dx, dy) cells; cells moved in are unknown.
    fn shifted(world: &World, classes: &[CellClass], dx: i64, dy: i64) -> Vec<CellClass> {
        let (w, h) = (world.width as i64, world.height as i64);
        (0..w * h)
            .map(|i| {
                let (cx, cy) = (i % w - dx, i / w - dy);
                if cx < 0 || cy < 0 || cx >= w || cy >= h {
                    CellClass::Unknown
                } else {
                    classes[(cy * w + cx) as usize]
                }
            })
            .collect()
    }

    fn all_seen(world: &World) -> Vec<bool> {
        vec![true; world.width * world.height]
    }

    #[test]
    fn a_perfect_map_scores_zero_and_one() {
        let world = two_rooms(40, 2, 18, 20);
        let truth = TruthGrid::new(&world, &all_seen(&world));
        assert_eq!(truth.doorways.len(), 1);
        let c = compare(&truth, &perfect(&world, &truth));
        let a = &c.accuracy;
        assert_eq!(a.wall_error_m, Some(0.0));
        assert_eq!(a.wall_error_p95_m, Some(0.0));
        assert_eq!(a.wall_precision, Some(1.0));
        assert_eq!(a.wall_recall, Some(1.0));
        assert_eq!(a.wall_f1, Some(1.0));
        assert_eq!(a.free_iou, Some(1.0));
        assert_eq!(a.false_free_fraction, Some(0.0));
        assert_eq!(a.doorways_closed, Some(0));
        assert!((a.map_ssim_explored.unwrap() - 1.0).abs() < 1e-12);
        assert!((c.map_ssim.unwrap() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_map_one_cell_off_scores_one_cell() {
        // A free band between two walls along x spanning the grid (rows 5 and 34; solid
        // beyond them): a map moved by one cell across the walls has every wall cell one
        // cell (0.05 m) from the truth, both ways.
        let (w, h) = (60, 40);
        let occ: Vec<bool> = (0..w * h).map(|i| !(6..=33).contains(&(i / w))).collect();
        let world = World::from_grid("band", w, h, 0.05, 0.0, 0.0, occ);
        let truth = TruthGrid::new(&world, &all_seen(&world));
        assert_eq!(truth.wall.iter().filter(|&&x| x).count(), 2 * w);
        let p = perfect(&world, &truth);
        for dy in [1, -1] {
            let a = compare(&truth, &shifted(&world, &p, 0, dy)).accuracy;
            for v in [
                a.wall_error_m,
                a.wall_error_p95_m,
                a.wall_error_map_to_truth_m,
                a.wall_error_truth_to_map_m,
            ] {
                assert!((v.unwrap() - 0.05).abs() < 1e-12, "{a:?}");
            }
            // One cell is inside the 0.10 m tolerance.
            assert_eq!((a.wall_precision, a.wall_recall), (Some(1.0), Some(1.0)));
            // One of the 28 free rows moved onto a wall; one wall row became free.
            assert!((a.false_free_fraction.unwrap() - 1.0 / 28.0).abs() < 1e-12);
            assert!((a.free_iou.unwrap() - 27.0 / 29.0).abs() < 1e-12);
        }
        // Along the walls nothing changes (but the cells moved in at the edge).
        let a = compare(&truth, &shifted(&world, &p, 1, 0)).accuracy;
        assert_eq!(a.wall_precision, Some(1.0));
        assert!(a.wall_error_m.unwrap() < 0.05 / 10.0);
        // Three cells (0.15 m) off is outside the tolerance.
        let a = compare(&truth, &shifted(&world, &p, 0, 3)).accuracy;
        assert_eq!(
            (a.wall_precision, a.wall_recall, a.wall_f1),
            (Some(0.0), Some(0.0), Some(0.0))
        );
        assert!((a.wall_error_m.unwrap() - 0.15).abs() < 1e-12);
    }

    #[test]
    fn an_empty_map_scores_recall_zero() {
        let world = two_rooms(40, 2, 18, 20);
        let truth = TruthGrid::new(&world, &all_seen(&world));
        let empty = vec![CellClass::Unknown; world.width * world.height];
        let a = compare(&truth, &empty).accuracy;
        assert_eq!(a.wall_recall, Some(0.0));
        assert_eq!(a.wall_precision, None);
        assert_eq!(a.wall_f1, Some(0.0));
        assert_eq!(a.wall_error_m, None);
        assert_eq!(a.free_iou, None);
        assert_eq!(a.false_free_fraction, None);
        assert_eq!(a.map_ssim_explored, None);
        assert_eq!(a.doorways_closed, Some(0));
        // All free (a map that never marks a wall): recall 0, false free = solid share.
        let free = vec![CellClass::Free; world.width * world.height];
        let a = compare(&truth, &free).accuracy;
        assert_eq!(a.wall_recall, Some(0.0));
        assert_eq!(a.wall_f1, Some(0.0));
        let solid = world.occupied.iter().filter(|&&o| o).count() as f64;
        let ff = a.false_free_fraction.unwrap();
        assert!((ff - solid / world.occupied.len() as f64).abs() < 1e-12);
        assert!((a.free_iou.unwrap() - (1.0 - ff)).abs() < 1e-12);
    }

    #[test]
    fn recall_counts_only_the_walls_a_lidar_saw() {
        let world = two_rooms(40, 2, 18, 20);
        // Only the left room's walls were seen (x < 2 m); the map knows the left room.
        let seen: Vec<bool> = (0..world.width * world.height)
            .map(|i| (i % world.width) < 41)
            .collect();
        let truth = TruthGrid::new(&world, &seen);
        let mut map = perfect(&world, &truth);
        for (i, c) in map.iter_mut().enumerate() {
            if i % world.width >= 41 {
                *c = CellClass::Unknown;
            }
        }
        let a = compare(&truth, &map).accuracy;
        assert_eq!(a.wall_recall, Some(1.0));
        assert_eq!(a.wall_precision, Some(1.0));
        // Nothing seen: recall and F1 unknown, precision still known.
        let truth = TruthGrid::new(&world, &[]);
        let a = compare(&truth, &map).accuracy;
        assert_eq!(
            (a.wall_recall, a.wall_f1, a.wall_error_m),
            (None, None, None)
        );
        assert_eq!(a.wall_precision, Some(1.0));
    }

    #[test]
    fn a_closed_door_is_counted_and_a_thick_jamb_is_not() {
        let world = two_rooms(40, 2, 18, 20);
        let truth = TruthGrid::new(&world, &all_seen(&world));
        let door = truth.doorways[0].clone();
        // Jambs drawn one cell thicker: the door stays open.
        let mut map = perfect(&world, &truth);
        for &i in &door.cells {
            if truth.wall_d2[i] <= 1 {
                map[i] = CellClass::Occupied;
            }
        }
        let c = compare(&truth, &map);
        assert_eq!(c.accuracy.doorways_closed, Some(0));
        // A wall across the middle of the gap closes it.
        let mut map = perfect(&world, &truth);
        for &i in &door.cells {
            map[i] = CellClass::Occupied;
        }
        let c = compare(&truth, &map);
        assert_eq!(c.accuracy.doorways_closed, Some(1));
        assert_eq!(c.closed_doorways, vec![0]);
        // One occupied cell in the middle closes it too; an unknown gap does not.
        let mut map = perfect(&world, &truth);
        let mid = door.cells[door.cells.len() / 4];
        map[mid] = CellClass::Occupied;
        assert_eq!(compare(&truth, &map).accuracy.doorways_closed, Some(1));
        let mut map = perfect(&world, &truth);
        for &i in &door.cells {
            map[i] = CellClass::Unknown;
        }
        assert_eq!(compare(&truth, &map).accuracy.doorways_closed, Some(0));
    }

    #[test]
    fn percentile_is_nearest_rank() {
        let mut v: Vec<f64> = (1..=20).map(f64::from).collect();
        assert_eq!(percentile(&mut v, 0.95), Some(19.0));
        assert_eq!(percentile(&mut [3.0], 0.95), Some(3.0));
        assert_eq!(percentile(&mut [], 0.95), None);
        let mut w = vec![5.0, 1.0, 4.0, 2.0, 3.0];
        assert_eq!(percentile(&mut w, 0.5), Some(3.0));
    }

    #[test]
    fn team_accuracy_means_and_counts() {
        let a = MapAccuracy {
            wall_f1: Some(0.5),
            free_iou: Some(0.9),
            doorways_closed: Some(1),
            ..MapAccuracy::default()
        };
        let b = MapAccuracy {
            wall_f1: Some(0.7),
            free_iou: None,
            doorways_closed: Some(0),
            ..MapAccuracy::default()
        };
        let t = team_accuracy(&[&a, &b], 1);
        assert!((t.wall_f1.unwrap() - 0.6).abs() < 1e-12);
        assert_eq!(t.free_iou, Some(0.9));
        assert_eq!(t.doorways_closed, Some(1));
        assert_eq!(team_accuracy(&[], 0), MapAccuracy::default());
    }
}
