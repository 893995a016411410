//! Localization benchmarks on the bookstore map (`worlds/bookstore`, 384 × 384 cells of
//! 0.05 m; a synthetic building of the same size when the file is missing):
//!
//! * `pf_correct_1500_beams`: one particle-filter correction (100 particles, 120 of 1500
//!   beams weighted, all 1500 integrated into the filter's own scan map) in the steady state,
//!   likelihood table of the key frame reused; `pf_correct_1500_beams_rebuild`: the same with
//!   the table rebuilt from the map every time (a key-frame correction, the worst case);
//!   `pf_correct_1500_beams_given_map`: weighting against the bookstore map itself
//!   ([`MapSource::Caller`], nothing integrated); `pf_correct_1500_beams_heading_ref`: the
//!   steady-state correction with the walls' heading reference (the agent's default), and
//!   `pf_wall_direction_1500_beams` the scan's wall direction alone (segments, fits).
//! * `field_build_210`: a 210 × 210 likelihood field (the PF's per-key-frame window).
//! * `mapmatch_local`: 600 points of a neighbour's map (re-rasterised in a frame rotated and
//!   translated against the own one) matched in a ±1 m / ±15° window against the whole own
//!   map; `mapmatch_global`: 300 points, ±4 m and every yaw.
//!
//! Needs `[[bench]] name = "localization", harness = false`.
// Benchmarks unwrap their fixtures: a broken fixture should stop the bench loudly.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ipc_types::frames::Pose2;
use ipc_types::msg::ScanHeader;
use ipc_types::scan::Scan;
use ipc_types::tiles::CELL_M;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use robot_agent::localization::field::LikelihoodField;
use robot_agent::localization::mapmatch::{match_map, occupied_points, MatchConfig, SearchWindow};
use robot_agent::localization::pf::heading::{wall_direction, HeadingConfig};
use robot_agent::localization::pf::{Correction, MapSource, ParticleFilter, PfConfig};
use robot_agent::mapping::{cell_center, CellRect};

/// An occupancy grid in the global-cell convention (`g = floor(x / CELL_M)`): `occ[i]` is
/// cell `(min_g + i % w, min_g + i / w)`; `known` likewise.
struct Grid {
    min_gx: i64,
    min_gy: i64,
    w: i64,
    h: i64,
    occ: Vec<bool>,
    known: Vec<bool>,
}

impl Grid {
    /// The bookstore (ROS map_server PGM, origin (−10, −10), 0.05 m), or a synthetic
    /// building of the same size.
    fn bookstore() -> Grid {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../worlds/bookstore/map.pgm");
        match std::fs::read(path).ok().and_then(|b| read_pgm(&b)) {
            Some((w, h, px)) => {
                let mut g = Grid {
                    min_gx: -200,
                    min_gy: -200,
                    w: w as i64,
                    h: h as i64,
                    occ: vec![false; w * h],
                    known: vec![false; w * h],
                };
                for r in 0..h {
                    for c in 0..w {
                        // Image row 0 is the top (largest y).
                        let v = px[r * w + c] as f64 / 255.0;
                        let p_occ = 1.0 - v;
                        let i = (h - 1 - r) * w + c;
                        g.occ[i] = p_occ > 0.65;
                        g.known[i] = !(0.196..=0.65).contains(&p_occ);
                    }
                }
                g
            }
            None => Grid::synthetic(),
        }
    }

    fn synthetic() -> Grid {
        let (w, h) = (384i64, 384i64);
        let mut g = Grid {
            min_gx: -200,
            min_gy: -200,
            w,
            h,
            occ: vec![false; (w * h) as usize],
            known: vec![true; (w * h) as usize],
        };
        for y in 0..h {
            for x in 0..w {
                let wall = x < 3 || y < 3 || x >= w - 3 || y >= h - 3;
                let shelf = (x % 60 < 4 && (40..300).contains(&y) && x > 30 && x < 340)
                    || ((150..154).contains(&y) && (200..330).contains(&x));
                g.occ[(y * w + x) as usize] = wall || shelf;
            }
        }
        g
    }

    fn cell(&self, gx: i64, gy: i64) -> i8 {
        let (x, y) = (gx - self.min_gx, gy - self.min_gy);
        if x < 0 || y < 0 || x >= self.w || y >= self.h {
            return 0;
        }
        let i = (y * self.w + x) as usize;
        if self.occ[i] {
            80
        } else if self.known[i] {
            -60
        } else {
            0
        }
    }

    fn solid(&self, gx: i64, gy: i64) -> bool {
        let (x, y) = (gx - self.min_gx, gy - self.min_gy);
        x < 0 || y < 0 || x >= self.w || y >= self.h || self.occ[(y * self.w + x) as usize]
    }

    /// A free cell centre with free cells around it (a robot position), searched from the
    /// middle of the map.
    fn free_spot(&self) -> (f64, f64) {
        for r in 0..self.w {
            for (dx, dy) in [(r, 0), (-r, 0), (0, r), (0, -r)] {
                let (gx, gy) = (self.min_gx + self.w / 2 + dx, self.min_gy + self.h / 2 + dy);
                let clear = (-4..=4).all(|a| (-4..=4).all(|b| self.cell(gx + a, gy + b) < 0));
                if clear {
                    return cell_center(gx, gy);
                }
            }
        }
        cell_center(self.min_gx + self.w / 2, self.min_gy + self.h / 2)
    }

    /// Range along a ray by sampling at a quarter cell (good enough for a benchmark scan).
    fn raycast(&self, x: f64, y: f64, a: f64, max: f64) -> Option<f64> {
        let (s, c) = a.sin_cos();
        let step = CELL_M * 0.25;
        let mut t = 0.0;
        while t <= max {
            let (px, py) = (x + t * c, y + t * s);
            if self.solid((px / CELL_M).floor() as i64, (py / CELL_M).floor() as i64) {
                return Some(t);
            }
            t += step;
        }
        None
    }
}

/// Binary PGM (`P5`, maxval ≤ 255): `(width, height, pixels)`.
fn read_pgm(b: &[u8]) -> Option<(usize, usize, Vec<u8>)> {
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 && i < b.len() {
        if b[i] == b'#' {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i].is_ascii_whitespace() {
            i += 1;
        } else {
            let s = i;
            while i < b.len() && !b[i].is_ascii_whitespace() {
                i += 1;
            }
            fields.push(std::str::from_utf8(&b[s..i]).ok()?.to_string());
        }
    }
    if fields.len() < 4 || fields[0] != "P5" {
        return None;
    }
    let (w, h, max): (usize, usize, usize) = (
        fields[1].parse().ok()?,
        fields[2].parse().ok()?,
        fields[3].parse().ok()?,
    );
    if max > 255 {
        return None;
    }
    let data = b.get(i + 1..i + 1 + w * h)?.to_vec();
    Some((w, h, data))
}

/// The default lidar's header (1500 beams over 180°, 5 m).
fn header() -> ScanHeader {
    ipc_types::config::LidarConfig::default().scan_header()
}

fn scan(g: &Grid, p: Pose2, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let h = header();
    (0..1500)
        .map(|i| {
            let a = p.yaw_rad + h.angle_min_rad as f64 + i as f64 * h.angle_increment_rad as f64;
            match g.raycast(p.x_m, p.y_m, a, 5.0) {
                Some(r) => (r + 0.01 * rng.sample::<f64, _>(StandardNormal)).clamp(0.0, 5.0) as f32,
                None => f32::INFINITY,
            }
        })
        .collect()
}

fn bench_pf(c: &mut Criterion) {
    let g = Grid::bookstore();
    let view = |gx: i64, gy: i64| g.cell(gx, gy);
    let (x, y) = g.free_spot();
    let pose = Pose2::new(x, y, 0.4);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let ranges = scan(&g, pose, &mut rng);
    let h = header();
    for (name, keyframe, source, heading) in [
        ("pf_correct_1500_beams", 1.0, MapSource::Own, false),
        ("pf_correct_1500_beams_rebuild", 0.0, MapSource::Own, false),
        (
            "pf_correct_1500_beams_given_map",
            1.0,
            MapSource::Caller,
            false,
        ),
        (
            "pf_correct_1500_beams_heading_ref",
            1.0,
            MapSource::Own,
            true,
        ),
    ] {
        let cfg = PfConfig {
            keyframe_dist_m: keyframe,
            map_source: source,
            heading: HeadingConfig {
                enabled: heading,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut pf = ParticleFilter::new(cfg, pose);
        let fwd = Pose2::new(x + 0.02 * 0.4f64.cos(), y + 0.02 * 0.4f64.sin(), 0.4);
        let mut at_fwd = false;
        let mut step = |pf: &mut ParticleFilter| {
            // Alternate a 2 cm step forward and back so every call corrects.
            let (from, to) = if at_fwd { (fwd, pose) } else { (pose, fwd) };
            at_fwd = !at_fwd;
            pf.predict(from, to);
            pf.correct(
                &view,
                &Scan::new(&h, black_box(&ranges)).expect("valid bench scan"),
            )
        };
        // The first scans build the own scan map.
        for _ in 0..3 {
            step(&mut pf);
        }
        if heading {
            let cfg = HeadingConfig::default();
            let scan = Scan::new(&h, &ranges).expect("valid bench scan");
            assert!(
                wall_direction(&scan, &cfg).is_some(),
                "the bench scan sees walls"
            );
            c.bench_function("pf_wall_direction_1500_beams", |b| {
                b.iter(|| black_box(wall_direction(black_box(&scan), &cfg)))
            });
        }
        c.bench_function(name, |b| {
            b.iter(|| {
                let r = step(&mut pf);
                assert!(matches!(r, Correction::Updated { .. }));
                black_box(pf.estimate())
            })
        });
    }
}

fn bench_field(c: &mut Criterion) {
    let g = Grid::bookstore();
    let view = |gx: i64, gy: i64| g.cell(gx, gy);
    let (x, y) = g.free_spot();
    let (gx, gy) = ((x / CELL_M).floor() as i64, (y / CELL_M).floor() as i64);
    let rect = CellRect::point(gx, gy).expand(105).intersect(&CellRect {
        min_gx: g.min_gx,
        min_gy: g.min_gy,
        max_gx: g.min_gx + g.w - 1,
        max_gy: g.min_gy + g.h - 1,
    });
    let rect = rect.unwrap_or(CellRect::point(gx, gy).expand(104));
    let rect = CellRect {
        max_gx: rect.min_gx + 209,
        max_gy: rect.min_gy + 209,
        ..rect
    };
    c.bench_function("field_build_210", |b| {
        b.iter(|| black_box(LikelihoodField::build(&view, black_box(rect), 0.5).occupied_count()))
    });
}

fn bench_mapmatch(c: &mut Criterion) {
    let g = Grid::bookstore();
    let bounds = CellRect {
        min_gx: g.min_gx,
        min_gy: g.min_gy,
        max_gx: g.min_gx + g.w - 1,
        max_gy: g.min_gy + g.h - 1,
    };
    let own = |gx: i64, gy: i64| g.cell(gx, gy);
    let field = LikelihoodField::build(&own, bounds, 0.5);
    // The neighbour's map: the western two thirds of the bookstore seen from a frame
    // `own_from_neighbour` = t, re-rasterised.
    let t = Pose2::new(1.3, -0.7, 0.5);
    let x_limit = (g.min_gx as f64 + g.w as f64 * 0.66) * CELL_M;
    let neighbour = |gx: i64, gy: i64| {
        let (cx, cy) = cell_center(gx, gy);
        let (x, y) = t.transform_point(cx, cy);
        if x > x_limit {
            return 0;
        }
        g.cell((x / CELL_M).floor() as i64, (y / CELL_M).floor() as i64)
    };
    let inv = t.inverse();
    let mut nrect: Option<CellRect> = None;
    for (cx, cy) in [
        (bounds.min_gx, bounds.min_gy),
        (bounds.max_gx, bounds.min_gy),
        (bounds.min_gx, bounds.max_gy),
        (bounds.max_gx, bounds.max_gy),
    ] {
        let (x, y) = cell_center(cx, cy);
        let (nx, ny) = inv.transform_point(x, y);
        let (ngx, ngy) = ((nx / CELL_M).floor() as i64, (ny / CELL_M).floor() as i64);
        match &mut nrect {
            Some(r) => r.include(ngx, ngy),
            None => nrect = Some(CellRect::point(ngx, ngy)),
        }
    }
    let nrect = nrect.expect("four corners");
    for (name, n, window) in [
        (
            "mapmatch_local",
            600,
            SearchWindow {
                center: Pose2::new(t.x_m + 0.6, t.y_m - 0.5, t.yaw_rad + 10f64.to_radians()),
                half_xy_m: 1.0,
                half_yaw_rad: 15f64.to_radians(),
            },
        ),
        (
            "mapmatch_global",
            300,
            SearchWindow {
                center: Pose2::IDENTITY,
                half_xy_m: 4.0,
                half_yaw_rad: std::f64::consts::PI,
            },
        ),
    ] {
        let points = occupied_points(&neighbour, nrect, n);
        let cfg = MatchConfig {
            max_points: n,
            ..Default::default()
        };
        let m = match_map(&field, &points, &window, &cfg).expect("a match");
        let err = m.transform.distance_to(&t);
        let yaw_err = (m.transform.yaw_rad - t.yaw_rad).abs().to_degrees();
        println!(
            "{name}: {} points, error {err:.3} m / {yaw_err:.2}°, score {:.3}, inliers {:.2}, {} evaluations",
            points.len(),
            m.score,
            m.inlier_fraction,
            m.evaluated
        );
        c.bench_function(name, |b| {
            b.iter(|| black_box(match_map(&field, black_box(&points), &window, &cfg)))
        });
    }
}

criterion_group!(benches, bench_pf, bench_field, bench_mapmatch);
criterion_main!(benches);
