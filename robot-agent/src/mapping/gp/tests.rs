//! Tests of the GP map: the regression against a naive GP, thinning, beliefs and tiles.

use super::*;
use ipc_types::msg::ScanHeader;
use ipc_types::tiles::{TileEncoding, LOGODDS_OCCUPIED_Q};
use nalgebra::DMatrix;

/// Tiny deterministic generator for test data.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Naive exact GP: explicit inverse of `K + σ²_n I` with the exact kernel.
fn naive(cfg: &GpConfig, pts: &[TrainPoint], q: (f64, f64)) -> (f64, f64) {
    let n = pts.len();
    let d = |a: (f64, f64), b: (f64, f64)| ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
    let k = DMatrix::from_fn(n, n, |i, j| {
        kernel(cfg, d((pts[i].x, pts[i].y), (pts[j].x, pts[j].y)))
            + if i == j { cfg.noise_var } else { 0.0 }
    });
    let kinv = k.try_inverse().unwrap();
    let ks = nalgebra::DVector::from_fn(n, |i, _| kernel(cfg, d((pts[i].x, pts[i].y), q)));
    let y = nalgebra::DVector::from_fn(n, |i, _| pts[i].target);
    let mu = (ks.transpose() * &kinv * y)[0];
    let var = kernel(cfg, 0.0) - (ks.transpose() * &kinv * &ks)[0];
    (mu, var)
}

#[test]
fn local_gp_matches_naive_exact_gp() {
    let cfg = GpConfig::default();
    let table = KernelTable::new(&cfg);
    let mut rng = Lcg(7);
    for trial in 0..5 {
        let pts: Vec<TrainPoint> = (0..20 + trial * 5)
            .map(|_| TrainPoint {
                x: rng.next() * 0.8,
                y: rng.next() * 0.8,
                target: if rng.next() < 0.4 { 1.0 } else { -1.0 },
            })
            .collect();
        let gp = LocalGp::fit(&table, &cfg, &pts).unwrap();
        let queries: Vec<(f64, f64)> = (0..30)
            .map(|_| (rng.next() * 1.6 - 0.4, rng.next() * 1.6 - 0.4))
            .collect();
        let pred = gp.predict(&table, &queries);
        for (q, (m, v)) in queries.iter().zip(pred) {
            let (nm, nv) = naive(&cfg, &pts, *q);
            assert!((m - nm).abs() < 1e-4, "mean {m} vs {nm}");
            assert!((v - nv.max(0.0)).abs() < 1e-4, "var {v} vs {nv}");
        }
    }
    // Beyond the cut-off: the prior.
    let gp = LocalGp::fit(
        &table,
        &cfg,
        &[TrainPoint {
            x: 0.0,
            y: 0.0,
            target: 1.0,
        }],
    )
    .unwrap();
    assert_eq!(gp.predict(&table, &[(5.0, 5.0)]), vec![(0.0, 1.0)]);
}

#[test]
fn kernel_table_is_accurate() {
    let cfg = GpConfig::default();
    let t = KernelTable::new(&cfg);
    for i in 0..1000 {
        let d = i as f64 * 0.001;
        assert!((t.eval_d2(d * d) - kernel(&cfg, d)).abs() < 1e-6, "d {d}");
    }
    assert_eq!(t.eval_d2(f64::NAN), 0.0);
    assert_eq!(kernel(&cfg, cfg.cutoff_m), 0.0);
}

/// Integrates a scan whose header the test knows to be valid.
fn integrate(m: &mut GpMap, pose: Pose2, h: &ScanHeader, ranges: &[f32]) {
    m.integrate_scan(pose, &Scan::new(h, ranges).expect("valid test header"));
}

fn header(beams: u32) -> ScanHeader {
    ScanHeader {
        beams,
        angle_min_rad: -std::f32::consts::FRAC_PI_2,
        angle_increment_rad: std::f32::consts::PI / (beams - 1) as f32,
        range_max_m: 5.0,
        ..Default::default()
    }
}

/// Ranges of a robot at (0, 0) facing +x in a box |x| ≤ 2, |y| ≤ 1.5.
fn box_scan(h: &ScanHeader) -> Vec<f32> {
    box_scan_from(h, 0.0)
}

#[test]
fn scan_maps_free_space_and_walls() {
    let mut m = GpMap::new(16.0, GpConfig::default());
    let h = header(1500);
    integrate(&mut m, Pose2::IDENTITY, &h, &box_scan(&h));
    // Free inside, occupied on the wall at x = 2, unknown behind the robot / far away.
    let free = m.gp_at(1.0, 0.3);
    assert!(free.0 < -0.3 && free.1 < 0.5, "free {free:?}");
    assert!(m.cell(20, 6) < 0);
    let wall = m.gp_at(2.02, 0.2);
    assert!(wall.0 > 0.2 && wall.1 < 0.5, "wall {wall:?}");
    assert!(m.cell(40, 4) >= ipc_types::tiles::LOGODDS_OCCUPIED_Q);
    assert_eq!(m.gp_at(-1.0, 0.0), (0.0, 1.0));
    assert_eq!(m.cell(-20, 0), 0);
    assert_eq!(m.cell(100, 0), 0);
    assert!(m.observed_cells() > 1500);
    // Repeated scans converge and stay bounded.
    for _ in 0..100 {
        integrate(&mut m, Pose2::IDENTITY, &h, &box_scan(&h));
    }
    let (mu, v) = m.gp_at(1.0, 0.3);
    assert!(
        mu < -0.5 && (1.0 / 50.0 - 1e-6..0.05).contains(&v),
        "{mu} {v}"
    );
    assert_eq!(m.stats().integrated, 101);
}

#[test]
fn tiles_round_trip_and_dirty() {
    let mut m = GpMap::new(16.0, GpConfig::default());
    let h = header(1500);
    integrate(&mut m, Pose2::new(0.3, -0.2, 0.4), &h, &box_scan(&h));
    let dirty = m.take_dirty_tiles();
    assert!(!dirty.is_empty());
    assert!(m.take_dirty_tiles().is_empty());
    let tiles = m.all_tiles(3);
    let mut r = GpMap::new(16.0, GpConfig::default());
    for t in &tiles {
        assert_eq!(t.validate(), Ok(TileEncoding::GpMeanVarHitsU8));
        assert!(r.restore_tile(t));
    }
    // Returns survive the round trip, so the restored view has the same walls.
    assert_eq!(m.hits, r.hits);
    let occupied = |g: &GpMap| g.raw().iter().filter(|&&q| q >= LOGODDS_OCCUPIED_Q).count();
    assert_eq!(occupied(&m), occupied(&r));
    for ggy in -80..80 {
        for ggx in -80..80 {
            let (a, b) = (m.gp_cell(ggx, ggy), r.gp_cell(ggx, ggy));
            assert!((a.0.clamp(-1.0, 1.0) - b.0).abs() <= 1.0 / 254.0 + 1e-5);
            assert!((a.1 - b.1).abs() <= 1.0 / 510.0 + 1e-5);
        }
    }
    let diff = m
        .raw()
        .iter()
        .zip(r.raw())
        .filter(|(a, b)| (**a != 0) != (**b != 0))
        .count();
    assert!(diff < 100, "explored disagreement {diff}");
    let mut bad = tiles[0].clone();
    bad.tx = i32::MAX;
    assert!(!r.restore_tile(&bad));
    bad = tiles[0].clone();
    bad.encoding = TileEncoding::LogOddsI8 as u8;
    assert!(!r.restore_tile(&bad));
    assert!(m.tile(1000, 0, 0).is_none());
    // A tile without hit bits (encoding 2, an older checkpoint) still restores.
    let mut old = tiles[0].clone();
    old.encoding = TileEncoding::GpMeanVarU8 as u8;
    old.data.truncate(2 * ipc_types::tiles::GP_TILE_AREA);
    assert!(r.restore_tile(&old));
}

/// A wall seen from one side is drawn where the returns ended: at most two map cells
/// thick, where the GP's mean alone smears it over several.
#[test]
fn walls_are_anchored_to_the_returns() {
    let mut m = GpMap::new(16.0, GpConfig::default());
    let h = header(1500);
    for _ in 0..8 {
        integrate(&mut m, Pose2::IDENTITY, &h, &box_scan(&h));
    }
    // The box's +x wall is at x = 2.0 (cells 40..): count occupied cells along a row.
    for gy in [-10i64, 0, 10] {
        let occ: Vec<i64> = (30..50)
            .filter(|&gx| m.cell(gx, gy) >= LOGODDS_OCCUPIED_Q)
            .collect();
        assert!(
            !occ.is_empty() && occ.len() <= 2,
            "row {gy}: occupied {occ:?}"
        );
        assert!(
            occ.iter().all(|&gx| (39..=41).contains(&gx)),
            "row {gy}: {occ:?}"
        );
        // The GP's smear next to it is uncertain (not free, not a wall).
        let (mu, _) = m.gp_at(1.9, gy as f64 * 0.05);
        if mu > 0.19 {
            assert_eq!(m.cell(38, gy), ipc_types::tiles::GP_SMEAR_Q);
        }
    }
}

/// A wall drawn where one scan from a pose 0.1 m off put it is taken back by the next
/// scans from the right pose, whose beams pass through those cells just before their own
/// returns ([`super::hits`]); the wall where they end stays.
#[test]
fn passes_take_back_a_wall_drawn_from_a_wrong_pose() {
    let mut m = GpMap::new(16.0, GpConfig::default());
    let h = header(1500);
    let scan = box_scan(&h);
    let wall_cols =
        |m: &GpMap, gy: i64| -> Vec<i64> { (30..50).filter(|&gx| m.hit_cell(gx, gy)).collect() };
    // Believed 0.1 m short of the truth: the +x wall (x = 2.0) lands at x = 1.9.
    integrate(&mut m, Pose2::new(-0.1, 0.0, 0.0), &h, &scan);
    assert!(wall_cols(&m, 0).contains(&38), "{:?}", wall_cols(&m, 0));
    for k in 0..4 {
        // Slightly different poses, as a robot moving along gives.
        integrate(
            &mut m,
            Pose2::new(0.01 * k as f64, 0.0, 0.0),
            &h,
            &box_scan_from(&h, 0.01 * k as f64),
        );
    }
    for gy in [-10i64, 0, 10] {
        let cols = wall_cols(&m, gy);
        assert!(!cols.is_empty(), "row {gy}: the true wall must stay");
        assert!(cols.iter().all(|&gx| gx >= 40), "row {gy}: {cols:?}");
    }
}

/// [`box_scan`] of a robot at `(x, 0)` facing +x.
fn box_scan_from(h: &ScanHeader, x: f64) -> Vec<f32> {
    (0..h.beams)
        .map(|i| {
            let a = (h.angle_min_rad + h.angle_increment_rad * i as f32) as f64;
            let (s, c) = a.sin_cos();
            let tx = if c > 1e-9 {
                (2.0 - x) / c
            } else if c < -1e-9 {
                (-2.0 - x) / c
            } else {
                f64::INFINITY
            };
            let ty = if s.abs() > 1e-9 {
                1.5 / s.abs()
            } else {
                f64::INFINITY
            };
            tx.min(ty) as f32
        })
        .collect()
}

#[test]
fn hostile_input_never_panics() {
    let mut m = GpMap::new(8.0, GpConfig::default());
    let h = header(1500);
    let ranges: Vec<f32> = (0..1500)
        .map(|i| match i % 6 {
            0 => f32::NAN,
            1 => -1.0,
            2 => f32::MAX,
            3 => 1e-9,
            4 => 100.0,
            _ => 4.9,
        })
        .collect();
    integrate(&mut m, Pose2::new(3.9, -3.9, 1.0), &h, &ranges);
    integrate(&mut m, Pose2::new(f64::NAN, 0.0, 0.0), &h, &ranges);
    integrate(&mut m, Pose2::new(1e300, 0.0, 0.0), &h, &ranges);
    integrate(&mut m, Pose2::new(100.0, 0.0, 0.0), &h, &ranges);
    let mut bad = h;
    bad.range_max_m = f32::INFINITY;
    assert!(
        Scan::new(&bad, &ranges).is_err(),
        "refused before it reaches the map"
    );
    bad.range_max_m = f32::MAX;
    integrate(&mut m, Pose2::IDENTITY, &bad, &ranges);
    bad.beams = u32::MAX;
    integrate(&mut m, Pose2::IDENTITY, &bad, &ranges[..10]);
    let s = m.stats();
    assert_eq!(s.ignored_invalid, 2);
    assert_eq!(s.ignored_outside, 1);
    assert_eq!(s.integrated, 3);
    let hostile = GpConfig {
        length_scale_m: f64::NAN,
        block_cells: 3,
        max_train: 0,
        theta: 2.0,
        ..GpConfig::default()
    };
    assert_eq!(GpMap::new(8.0, hostile).config().block_cells, 4);
}

#[test]
fn deterministic() {
    let h = header(1500);
    let run = || {
        let mut m = GpMap::new(16.0, GpConfig::default());
        for k in 0..5 {
            integrate(
                &mut m,
                Pose2::new(0.1 * k as f64, 0.0, 0.2 * k as f64),
                &h,
                &box_scan(&h),
            );
        }
        (m.prec.clone(), m.eta.clone())
    };
    assert_eq!(run(), run());
}
