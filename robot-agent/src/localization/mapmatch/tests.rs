//! Tests of the correlative map matcher.

use super::*;
use ipc_types::tiles::{Tile, TileEncoding, TILE_AREA};

/// An asymmetric building, 14 m × 10 m, as solid boxes `(x0, y0, x1, y1)` (world frame).
const BOXES: [(f64, f64, f64, f64); 17] = [
    (0.0, 0.0, 14.0, 0.15),
    (0.0, 9.85, 14.0, 10.0),
    (0.0, 0.0, 0.15, 10.0),
    (13.85, 0.0, 14.0, 10.0),
    // Interior walls with doors.
    (5.0, 0.0, 5.15, 3.0),
    (5.0, 4.2, 5.15, 10.0),
    (9.0, 0.0, 9.15, 6.0),
    (9.0, 7.3, 9.15, 10.0),
    (5.15, 6.5, 7.5, 6.65),
    (11.0, 4.0, 13.85, 4.15),
    (0.15, 7.2, 1.8, 7.35),
    // Furniture.
    (1.5, 2.0, 2.7, 2.6),
    (2.2, 6.5, 2.5, 8.8),
    (6.5, 1.5, 7.0, 2.0),
    (7.6, 8.2, 8.4, 8.5),
    (10.5, 2.5, 12.8, 3.0),
    (11.5, 7.0, 11.9, 7.4),
];

fn solid(x: f64, y: f64) -> bool {
    BOXES
        .iter()
        .any(|&(x0, y0, x1, y1)| x >= x0 && x < x1 && y >= y0 && y < y1)
}

/// A partial map of the building seen from frame `world_from_map`: cells whose centre lies
/// in the world box `[xmin, xmax) × [0, 10)` are known; occupied where solid.
fn partial_map(world_from_map: Pose2, xmin: f64, xmax: f64) -> (impl Fn(i64, i64) -> i8, CellRect) {
    let f = move |gx: i64, gy: i64| {
        let (cx, cy) = cell_center(gx, gy);
        let (x, y) = world_from_map.transform_point(cx, cy);
        if !(x >= xmin && x < xmax && (0.0..10.0).contains(&y)) {
            0
        } else if solid(x, y) {
            60
        } else {
            -40
        }
    };
    // The map frame's bounding rectangle of the world box.
    let inv = world_from_map.inverse();
    let mut rect: Option<CellRect> = None;
    for (x, y) in [(xmin, 0.0), (xmax, 0.0), (xmin, 10.0), (xmax, 10.0)] {
        let (mx, my) = inv.transform_point(x, y);
        let (gx, gy) = ((mx / CELL_M).floor() as i64, (my / CELL_M).floor() as i64);
        match &mut rect {
            Some(r) => r.include(gx, gy),
            None => rect = Some(CellRect::point(gx, gy)),
        }
    }
    (f, rect.unwrap().expand(2))
}

fn store_of(view: &impl Fn(i64, i64) -> i8, rect: CellRect) -> TileStore {
    let mut store = TileStore::default();
    let t = TILE_CELLS as i64;
    for ty in rect.min_gy.div_euclid(t)..=rect.max_gy.div_euclid(t) {
        for tx in rect.min_gx.div_euclid(t)..=rect.max_gx.div_euclid(t) {
            let mut data = Vec::with_capacity(TILE_AREA);
            for cy in 0..t {
                for cx in 0..t {
                    data.push(view(tx * t + cx, ty * t + cy) as u8);
                }
            }
            if data.iter().any(|&b| b != 0) {
                store.insert(&Tile {
                    tx: tx as i32,
                    ty: ty as i32,
                    version: 1,
                    encoding: TileEncoding::LogOddsI8 as u8,
                    data,
                });
            }
        }
    }
    store
}

/// The neighbour's frame: `own_from_neighbour` (the own frame is the world).
const T: Pose2 = Pose2 {
    x_m: 2.6,
    y_m: -1.3,
    yaw_rad: 0.7,
};

fn setup() -> (LikelihoodField, Vec<(f64, f64)>) {
    let (own_view, own_rect) = partial_map(Pose2::IDENTITY, 0.0, 10.5);
    let field = LikelihoodField::build(&own_view, own_rect, 0.5);
    let (nb_view, nb_rect) = partial_map(T, 3.0, 14.0);
    let store = store_of(&nb_view, nb_rect);
    let pts = occupied_points_of_store(&store, 600);
    (field, pts)
}

fn close(a: &Pose2, b: &Pose2, xy: f64, yaw_deg: f64) -> bool {
    a.distance_to(b) < xy && normalize_angle(a.yaw_rad - b.yaw_rad).abs() < yaw_deg.to_radians()
}

/// Issue 14 fuzzing (`seal-fuzz`, overflow-checked build): a finite but absurd search
/// centre or neighbour point (1e30 m, from a hostile trajectory or frame estimate)
/// overflowed the cell index arithmetic in `rotated_cells` and `Tables::bilinear` (a
/// panic with overflow checks, e.g. `cargo test` without `--release`).
#[test]
fn absurd_but_finite_coordinates_do_not_overflow() {
    let (field, pts) = setup();
    let far = SearchWindow {
        center: Pose2::new(1e30, -1e30, 0.3),
        half_xy_m: 1.0,
        half_yaw_rad: 0.1,
    };
    let m = match_map(&field, &pts, &far, &MatchConfig::default());
    assert!(m.is_none_or(|m| m.overlap == 0), "{m:?}");
    let w = SearchWindow {
        center: T,
        half_xy_m: 1.0,
        half_yaw_rad: 0.1,
    };
    let huge: Vec<(f64, f64)> = vec![(1e30, 1e30), (-1e30, 3.0), (f64::MAX, -f64::MAX)];
    let m = match_map(&field, &huge, &w, &MatchConfig::default());
    assert!(m.is_none_or(|m| m.overlap == 0), "{m:?}");
}

#[test]
fn local_match_recovers_the_transform() {
    let (field, pts) = setup();
    assert_eq!(pts.len(), 600);
    let guess = Pose2::new(T.x_m + 0.8, T.y_m - 0.6, T.yaw_rad + 15f64.to_radians());
    let w = SearchWindow {
        center: guess,
        half_xy_m: 1.5,
        half_yaw_rad: 20f64.to_radians(),
    };
    let t0 = std::time::Instant::now();
    let m = match_map(&field, &pts, &w, &MatchConfig::default()).expect("a match");
    eprintln!("local: {m:?} in {:?}", t0.elapsed());
    assert!(close(&m.transform, &T, 0.05, 1.0), "{m:?}");
    // About 60 % of the neighbour's map lies in the own map.
    assert!(m.score > 0.45 && m.score <= 1.0, "{m:?}");
    assert!(m.overlap >= 200 && m.inlier_fraction > 0.9, "{m:?}");
    // Deterministic.
    assert_eq!(
        match_map(&field, &pts, &w, &MatchConfig::default()),
        Some(m)
    );
    // A guess outside the window's reach does not find it.
    let far = SearchWindow {
        center: Pose2::new(T.x_m + 3.0, T.y_m, T.yaw_rad + 1.0),
        half_xy_m: 0.5,
        half_yaw_rad: 5f64.to_radians(),
    };
    let bad = match_map(&field, &pts, &far, &MatchConfig::default());
    assert!(
        bad.is_none_or(|b| b.score < 0.5 * m.score && !close(&b.transform, &T, 0.3, 5.0)),
        "{bad:?}"
    );
}

#[test]
fn global_match_recovers_the_transform() {
    let (field, pts) = setup();
    let pts = thin(pts, 300);
    let w = SearchWindow {
        center: Pose2::IDENTITY,
        half_xy_m: 4.0,
        half_yaw_rad: std::f64::consts::PI,
    };
    let cfg = MatchConfig {
        max_points: 300,
        ..Default::default()
    };
    // Cost: `mapmatch_global` in benches/localization.rs.
    let m = match_map(&field, &pts, &w, &cfg).expect("a match");
    assert!(close(&m.transform, &T, 0.05, 1.0), "{m:?}");
    assert!(m.score > 0.45, "{m:?}");
}

#[test]
fn disjoint_maps_do_not_match_well() {
    // Own: the west part; neighbour: only the east room, which the own map never saw.
    let (own_view, own_rect) = partial_map(Pose2::IDENTITY, 0.0, 8.5);
    let field = LikelihoodField::build(&own_view, own_rect, 0.5);
    let (nb_view, nb_rect) = partial_map(T, 9.3, 14.0);
    let pts = occupied_points(&nb_view, nb_rect, 300);
    let (_, good_pts) = setup();
    let cfg = MatchConfig {
        max_points: 300,
        ..Default::default()
    };
    let w = SearchWindow {
        center: T,
        half_xy_m: 1.0,
        half_yaw_rad: 10f64.to_radians(),
    };
    let good = match_map(&field, &thin(good_pts, 300), &w, &cfg).expect("overlapping maps match");
    // At the true transform the east room lands in unknown own space: no overlap.
    match match_map(&field, &pts, &w, &cfg) {
        None => {}
        Some(b) => assert!(b.score < 0.5 * good.score, "{b:?} vs {good:?}"),
    }
    let global = SearchWindow {
        center: Pose2::IDENTITY,
        half_xy_m: 4.0,
        half_yaw_rad: std::f64::consts::PI,
    };
    // Globally the east room fits the middle room about as well as the true overlap
    // scores (a shift by a room), but most of its points miss the own walls.
    assert!(good.inlier_fraction > 0.95, "{good:?}");
    if let Some(b) = match_map(&field, &pts, &global, &cfg) {
        assert!(b.inlier_fraction < 0.6, "{b:?} vs {good:?}");
    }
    // No points, or no own map: nothing.
    assert_eq!(match_map(&field, &[], &w, &cfg), None);
    let empty = LikelihoodField::build(&|_: i64, _: i64| 0i8, own_rect, 0.5);
    assert_eq!(match_map(&empty, &pts, &w, &cfg), None);
}

#[test]
fn point_extraction_is_deterministic_and_bounded() {
    let (view, rect) = partial_map(T, 4.0, 14.0);
    let all = occupied_points(&view, rect, usize::MAX);
    let n_occ = (rect.min_gy..=rect.max_gy)
        .flat_map(|gy| (rect.min_gx..=rect.max_gx).map(move |gx| (gx, gy)))
        .filter(|&(gx, gy)| view(gx, gy) >= LOGODDS_OCCUPIED_Q)
        .count();
    assert_eq!(all.len(), n_occ);
    let some = occupied_points(&view, rect, 100);
    assert_eq!(some.len(), 100);
    assert_eq!(some, occupied_points(&view, rect, 100));
    assert!(some.iter().all(|p| all.contains(p)));
    let store = store_of(&view, rect);
    let from_store = occupied_points_of_store(&store, usize::MAX);
    assert_eq!(from_store.len(), n_occ);
    let mut a = all.clone();
    let mut b = from_store.clone();
    a.sort_by(|p, q| p.partial_cmp(q).unwrap());
    b.sort_by(|p, q| p.partial_cmp(q).unwrap());
    assert_eq!(a, b);
    assert_eq!(occupied_points_of_store(&store, 50).len(), 50);
    assert!(occupied_points_of_store(&TileStore::default(), 50).is_empty());
}
