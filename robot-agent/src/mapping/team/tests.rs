//! Tests of the team map: placement, incremental fusion and the GP mixture.

use super::*;
use ipc_types::msg::ScanHeader;
use ipc_types::tiles::{TileEncoding, TILE_AREA};

/// A 361-beam scan of `ranges` with [`scan_header`]'s geometry.
fn scan(ranges: &[f32]) -> Scan<'_> {
    Scan::new(&scan_header(), ranges).expect("valid test header")
}

fn scan_header() -> ScanHeader {
    ScanHeader {
        beams: 361,
        angle_min_rad: -std::f32::consts::FRAC_PI_2,
        angle_increment_rad: std::f32::consts::PI / 360.0,
        range_max_m: 5.0,
        ..Default::default()
    }
}

fn uniform_tile(tx: i32, ty: i32, v: i8, version: u64) -> Tile {
    Tile {
        tx,
        ty,
        version,
        encoding: TileEncoding::LogOddsI8 as u8,
        data: vec![v as u8; TILE_AREA],
    }
}

#[test]
fn own_only_fusion_matches_own() {
    let mut t = TeamMap::new(LogOddsMap::new(20.0));
    t.integrate_scan(Pose2::new(0.3, 0.1, 0.2), &scan(&[2.0; 361]));
    t.refresh();
    assert_eq!(t.explored_cells(), t.own().observed_cells());
    for gy in -50..50 {
        for gx in -50..50 {
            assert_eq!(t.fused_cell(gx, gy), t.own().cell(gx, gy));
        }
    }
    assert_eq!(t.fused_bbox(), t.own().observed_bbox());
}

#[test]
fn neighbour_tiles_are_placed_and_summed() {
    let mut t = TeamMap::new(LogOddsMap::new(20.0));
    // Neighbour frame shifted by +1.6 m (one tile) in x.
    assert!(t.set_neighbour_transform(3, Pose2::new(1.6, 0.0, 0.0)));
    assert!(t.insert_neighbour_tile(3, &uniform_tile(0, 0, -20, 1)));
    assert!(
        !t.insert_neighbour_tile(3, &uniform_tile(0, 0, -20, 1)),
        "not newer"
    );
    t.refresh();
    assert_eq!(t.fused_cell(32, 0), -20);
    assert_eq!(t.fused_cell(63, 31), -20);
    assert_eq!(t.fused_cell(31, 0), 0);
    assert_eq!(t.explored_cells(), TILE_AREA);
    // Second neighbour overlapping: sums and clamps.
    t.set_neighbour_transform(4, Pose2::new(1.6, 0.0, 0.0));
    t.insert_neighbour_tile(4, &uniform_tile(0, 0, -120, 1));
    t.refresh();
    assert_eq!(t.fused_cell(40, 10), -127);
    // Cancelling sources stay observed.
    t.insert_neighbour_tile(4, &uniform_tile(0, 0, 20, 2));
    t.refresh();
    assert_eq!(t.fused_cell(40, 10), 1);
    // Transform change re-places everything.
    t.set_neighbour_transform(3, Pose2::new(0.0, 0.0, 0.0));
    t.set_neighbour_transform(4, Pose2::new(0.0, 0.0, 0.0));
    t.refresh();
    assert_eq!(t.fused_cell(40, 10), 0);
    assert_eq!(t.fused_cell(5, 5), 1);
    assert_eq!(t.explored_cells(), TILE_AREA);
    t.forget_neighbour(3);
    t.forget_neighbour(4);
    t.refresh();
    assert_eq!(t.explored_cells(), 0);
}

#[test]
fn rotated_neighbour_and_hostile_tiles() {
    let mut t = TeamMap::new(LogOddsMap::new(20.0));
    t.set_neighbour_transform(1, Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
    t.insert_neighbour_tile(1, &uniform_tile(0, 0, -30, 1));
    t.refresh();
    // Neighbour's +x is own +y: its tile (0..1.6, 0..1.6) lands at x ∈ (-1.6, 0).
    assert_eq!(t.fused_cell(-5, 5), -30);
    assert_eq!(t.fused_cell(5, 5), 0);
    assert!(!t.insert_neighbour_tile(1, &uniform_tile(i32::MAX, 0, -30, 9)));
    assert!(!t.insert_neighbour_tile(1, &uniform_tile(i32::MIN, i32::MIN, -30, 9)));
    let mut bad = uniform_tile(1, 0, -30, 9);
    bad.encoding = 7;
    assert!(!t.insert_neighbour_tile(1, &bad));
    assert!(!t.set_neighbour_transform(1, Pose2::new(f64::NAN, 0.0, 0.0)));
    // A far-away transform just places tiles outside the grid.
    t.set_neighbour_transform(2, Pose2::new(1e12, -1e12, 0.3));
    t.insert_neighbour_tile(2, &uniform_tile(0, 0, -30, 1));
    t.refresh();
    assert_eq!(t.explored_cells(), TILE_AREA);
}

#[test]
fn incremental_equals_full() {
    let mut a = TeamMap::new(LogOddsMap::new(20.0));
    a.set_neighbour_transform(2, Pose2::new(0.7, -0.4, 0.5));
    for (i, tx) in (-2..2).enumerate() {
        a.insert_neighbour_tile(2, &uniform_tile(tx, 0, -15 + i as i8 * 10, 1));
        a.integrate_scan(
            Pose2::new(0.1 * i as f64, 0.0, 0.3 * i as f64),
            &scan(&[2.5; 361]),
        );
        a.refresh();
    }
    let mut b = a.clone();
    b.full = true;
    b.refresh();
    assert_eq!(a.fused, b.fused);
    assert_eq!(a.explored_cells(), b.explored_cells());
}

// ---- GP fusion (Eq. 7) ----

use crate::mapping::{GpConfig, GpMap};
use ipc_types::tiles::{gp_quantize_mean, gp_quantize_var_ratio, GP_TILE_AREA};

fn gp_tile(tx: i32, ty: i32, mu: f32, v: f32, version: u64) -> Tile {
    let mut data = vec![gp_quantize_mean(mu); GP_TILE_AREA];
    data.extend(vec![gp_quantize_var_ratio(v); GP_TILE_AREA]);
    Tile {
        tx,
        ty,
        version,
        encoding: TileEncoding::GpMeanVarU8 as u8,
        data,
    }
}

#[test]
fn fusion_identical_inputs_add_no_variance() {
    let src = [(-0.7f32, 0.1f32), (-0.7, 0.1), (-0.7, 0.1)];
    let mut w = [0.0; 3];
    let (m, v) = fuse_cell(&src, &[1.0; 3], &[1.0 / 3.0; 3], 0.05, &mut w);
    assert!((m + 0.7).abs() < 1e-6 && (v - 0.1).abs() < 1e-6, "{m} {v}");
    assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
}

#[test]
fn fusion_disagreement_raises_variance_by_the_spread() {
    let src = [(0.8f32, 0.1f32), (-0.6, 0.1)];
    let mut w = [0.0; 2];
    let (m, v) = fuse_cell(&src, &[1.0; 2], &[0.5; 2], 0.05, &mut w);
    assert!((w[0] + w[1] - 1.0).abs() < 1e-6);
    assert!(w[0] > 0.0 && w[1] > 0.0);
    let expect_m = w[0] * 0.8 - w[1] * 0.6;
    let within = w[0] * 0.1 + w[1] * 0.1;
    let spread = w[0] * (0.8 - m).powi(2) + w[1] * (-0.6 - m).powi(2);
    assert!((m - expect_m).abs() < 1e-6);
    assert!((v - (within + spread)).abs() < 1e-6);
    assert!(spread > 0.3 && v > 0.1, "disagreement must show: {v}");
    // A zero-confidence neighbour does not count at all.
    let (m, v) = fuse_cell(&src, &[1.0, 0.0], &[0.5; 2], 0.05, &mut w);
    assert_eq!((m, v, w), (0.8, 0.1, [1.0, 0.0]));
}

#[test]
fn fusion_unseen_stays_prior_and_unseen_sources_are_ignored() {
    let mut w = [0.0; 3];
    let prior = [(0.0f32, 1.0f32); 3];
    assert_eq!(
        fuse_cell(&prior, &[1.0; 3], &[1.0 / 3.0; 3], 0.05, &mut w),
        (0.0, 1.0)
    );
    assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
    let src = [(-0.9f32, 0.04f32), (0.0, 1.0), (0.0, 1.0)];
    assert_eq!(
        fuse_cell(&src, &[1.0; 3], &[1.0 / 3.0; 3], 0.05, &mut w),
        (-0.9, 0.04)
    );
    // EM over a tile: weights per cell sum to one.
    let vals: Vec<(f32, f32)> = (0..256)
        .flat_map(|c| {
            let a = (c as f32 / 128.0) - 1.0;
            [(a, 0.1), (-a, 0.2), (0.0, 1.0)]
        })
        .collect();
    let (mut out, mut wt) = (Vec::new(), Vec::new());
    fuse_tile_em(
        &vals,
        3,
        &[1.0; 3],
        &FusionConfig::default(),
        &mut out,
        &mut wt,
    );
    assert_eq!(out.len(), 256);
    for c in 0..256 {
        let s: f32 = wt[c * 3..c * 3 + 3].iter().sum();
        assert!((s - 1.0).abs() < 1e-5);
        assert_eq!(wt[c * 3 + 2], 0.0, "unseen source weighted");
    }
}

fn gp_team() -> TeamMap {
    TeamMap::new(GpMap::new(20.0, GpConfig::default()))
}

#[test]
fn gp_neighbour_tiles_are_placed_fused_and_replaced() {
    let mut t = gp_team();
    assert!(t.set_neighbour_transform(3, Pose2::new(1.6, 0.0, 0.0)));
    assert!(t.insert_neighbour_tile(3, &gp_tile(0, 0, -0.8, 0.1, 1)));
    t.refresh();
    // Neighbour tile (0,0) lands on own GP cells 16..32 in x.
    let (m, v) = t.fused_gp_cell(20, 5).unwrap();
    assert!((m + 0.8).abs() < 0.01 && (v - 0.1).abs() < 0.01, "{m} {v}");
    assert!(t.fused_cell(40, 10) < 0);
    assert_eq!(t.fused_cell(10, 10), 0);
    assert_eq!(t.fused_gp_cell(5, 5), Some((0.0, 1.0)));
    assert_eq!(t.explored_cells(), TILE_AREA);
    // A second, disagreeing neighbour on the same place raises the variance.
    t.set_neighbour_transform(4, Pose2::new(1.6, 0.0, 0.0));
    t.insert_neighbour_tile(4, &gp_tile(0, 0, 0.8, 0.1, 1));
    t.refresh();
    let (m, v) = t.fused_gp_cell(20, 5).unwrap();
    assert!(m.abs() < 0.05 && v > 0.6, "{m} {v}");
    assert_eq!(t.fused_cell(40, 10), 0, "disagreement reads unexplored");
    // Low confidence in neighbour 4: neighbour 3 dominates again.
    t.set_neighbour_estimate(4, Pose2::new(1.6, 0.0, 0.0), 0.0);
    t.refresh();
    let (m, _) = t.fused_gp_cell(20, 5).unwrap();
    assert!((m + 0.8).abs() < 0.01);
    // Transform change re-places.
    t.set_neighbour_transform(3, Pose2::IDENTITY);
    t.refresh();
    assert!(t.fused_cell(5, 5) < 0);
    assert_eq!(t.fused_gp_cell(20, 5).unwrap().1, 1.0);
    t.forget_neighbour(3);
    t.forget_neighbour(4);
    t.refresh();
    assert_eq!(t.explored_cells(), 0);
    assert_eq!(t.fused_gp_cell(5, 5), Some((0.0, 1.0)));
}

#[test]
fn gp_own_only_and_incremental_equals_full() {
    let mut a = gp_team();
    a.integrate_scan(Pose2::new(0.3, 0.1, 0.2), &scan(&[2.0; 361]));
    a.refresh();
    assert_eq!(a.explored_cells(), a.own().observed_cells());
    for gy in -50..50 {
        for gx in -50..50 {
            assert_eq!(a.fused_cell(gx, gy), a.own().cell(gx, gy));
        }
    }
    a.set_neighbour_transform(2, Pose2::new(0.7, -0.4, 0.5));
    for (i, tx) in (-2..2).enumerate() {
        a.insert_neighbour_tile(2, &gp_tile(tx, 0, -0.5 + 0.3 * i as f32, 0.2, 1));
        a.integrate_scan(
            Pose2::new(0.1 * i as f64, 0.0, 0.3 * i as f64),
            &scan(&[2.5; 361]),
        );
        a.refresh();
    }
    let mut b = a.clone();
    b.full = true;
    b.refresh();
    let (ga, gb) = (a.gp.as_ref().unwrap(), b.gp.as_ref().unwrap());
    if let Some(i) = (0..ga.mu.len()).find(|&i| ga.mu[i] != gb.mu[i] || ga.var(i) != gb.var(i)) {
        panic!(
            "cell {i}: incremental ({}, {}) full ({}, {})",
            ga.mu[i],
            ga.var(i),
            gb.mu[i],
            gb.var(i)
        );
    }
    assert!(a.fused == b.fused);
    assert_eq!(a.explored_cells(), b.explored_cells());
    // Log-odds tiles sent to a GP team map are stored but carry no GP values.
    assert!(a.insert_neighbour_tile(5, &uniform_tile(0, 0, -20, 1)));
}

/// Re-placing, clearing and forgetting neighbours recomputes only their covers, and the
/// result (values, observed count, bounding box) equals a full recompute.
fn assert_equals_full(a: &TeamMap, what: &str) {
    let mut b = a.clone();
    b.full = true;
    b.refresh();
    if let (Some(ga), Some(gb)) = (a.gp.as_ref(), b.gp.as_ref()) {
        let diff = (0..ga.mu.len()).find(|&i| ga.mu[i] != gb.mu[i] || ga.var(i) != gb.var(i));
        assert!(diff.is_none(), "{what}: GP cell {diff:?} differs");
    }
    assert!(a.fused == b.fused, "{what}: fused views differ");
    assert_eq!(a.explored_cells(), b.explored_cells(), "{what}");
    assert_eq!(a.fused_bbox(), b.fused_bbox(), "{what}");
}

#[test]
fn replacing_a_neighbour_is_incremental_and_equals_full() {
    for gp in [false, true] {
        let mut a = if gp {
            gp_team()
        } else {
            TeamMap::new(LogOddsMap::new(20.0))
        };
        let tile = |tx: i32, ty: i32, k: usize| {
            if gp {
                gp_tile(tx, ty, -0.6 + 0.2 * k as f32, 0.2, 1)
            } else {
                uniform_tile(tx, ty, -20 + 9 * k as i8, 1)
            }
        };
        a.integrate_scan(Pose2::new(0.2, 0.0, 0.1), &scan(&[2.5; 361]));
        a.set_neighbour_transform(2, Pose2::new(0.7, -0.4, 0.5));
        a.set_neighbour_estimate(3, Pose2::new(-1.5, 0.8, -0.2), 0.7);
        for (k, tx) in (-2..2).enumerate() {
            a.insert_neighbour_tile(2, &tile(tx, 0, k));
            a.insert_neighbour_tile(3, &tile(tx, 1, k + 1));
        }
        a.refresh();
        assert_equals_full(&a, "placed");
        a.set_neighbour_transform(2, Pose2::new(3.0, 2.0, 1.2));
        a.refresh();
        assert!(a.pending_tiles.is_empty() && !a.full);
        assert_equals_full(&a, "moved");
        a.set_neighbour_estimate(3, Pose2::new(-1.5, 0.8, -0.2), 0.2);
        a.refresh();
        assert_equals_full(&a, "re-weighted");
        a.clear_neighbour_transform(2);
        a.refresh();
        assert_equals_full(&a, "cleared");
        a.forget_neighbour(3);
        a.refresh();
        assert_equals_full(&a, "forgotten");
        assert_eq!(a.explored_cells(), a.own().observed_cells());
    }
}

/// `refresh_local` re-fuses at once only own tiles no neighbour covers (there the fused map
/// is the own map) and leaves the rest for the next `refresh`, after which the map equals
/// one refreshed after every change.
#[test]
fn local_refresh_defers_shared_tiles_and_catches_up_exactly() {
    for gp in [false, true] {
        let mut a = if gp {
            gp_team()
        } else {
            TeamMap::new(LogOddsMap::new(20.0))
        };
        let tile = |tx: i32, k: usize| {
            if gp {
                gp_tile(tx, 0, -0.6 + 0.2 * k as f32, 0.2, 1 + k as u64)
            } else {
                uniform_tile(tx, 0, -20 + 9 * k as i8, 1 + k as u64)
            }
        };
        // The neighbour covers the tiles right of the origin only.
        a.set_neighbour_transform(2, Pose2::new(1.6, 0.0, 0.0));
        a.insert_neighbour_tile(2, &tile(0, 0));
        a.refresh();
        let mut every_tick = a.clone();
        for k in 0..4 {
            let pose = Pose2::new(0.1 * k as f64, 0.05, std::f64::consts::PI * (k % 2) as f64);
            let s = scan(&[2.5; 361]);
            a.integrate_scan(pose, &s);
            every_tick.integrate_scan(pose, &s);
            a.insert_neighbour_tile(2, &tile(k as i32 % 2, k + 1));
            every_tick.insert_neighbour_tile(2, &tile(k as i32 % 2, k + 1));
            a.refresh_local();
            every_tick.refresh();
            // Left of the neighbour's cover the local refresh is already exact.
            for gy in -40..40 {
                for gx in -60..-2 {
                    assert_eq!(
                        a.fused_cell(gx, gy),
                        every_tick.fused_cell(gx, gy),
                        "gp {gp}"
                    );
                }
            }
        }
        let (tiles, regions) = a.pending_work();
        assert!(
            tiles > 0 && regions > 0,
            "shared work waits: {tiles} {regions}"
        );
        a.refresh();
        assert_eq!(a.pending_work(), (0, 0));
        assert!(a.fused == every_tick.fused, "gp {gp}: caught up");
        assert_eq!(a.explored_cells(), every_tick.explored_cells());
        assert_equals_full(&a, "after local refreshes");
    }
}

/// The fusion's cached lookup returns exactly what `TileStore::gp_at` returns, inside,
/// between and outside stored tiles and for absurd coordinates.
#[test]
fn gp_sampler_equals_store_lookup() {
    let mut store = TileStore::default();
    for (k, (tx, ty)) in [(0, 0), (1, 0), (-1, -2), (3, 3)].into_iter().enumerate() {
        assert!(store.insert(&gp_tile(
            tx,
            ty,
            -0.7 + 0.4 * k as f32,
            0.1 + 0.2 * k as f32,
            1
        )));
    }
    let mut sampler = mixture::GpSampler::new(&store);
    let mut n = 0;
    for i in -90..90 {
        for j in -90..90 {
            let (x, y) = (i as f64 * 0.0731 + 0.013, j as f64 * 0.0587 - 0.007);
            assert_eq!(sampler.gp_at(x, y), store.gp_at(x, y), "at ({x}, {y})");
            n += store.gp_at(x, y).is_some() as usize;
        }
    }
    assert!(n > 1000, "{n} points inside tiles");
    for (x, y) in [(f64::NAN, 0.0), (1e300, 0.0), (0.0, -f64::INFINITY)] {
        assert_eq!(sampler.gp_at(x, y), None);
    }
}
