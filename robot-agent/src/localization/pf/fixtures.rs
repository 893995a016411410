//! Test fixtures of the particle filter, shared by other tests: a grid world with an exact
//! raycaster, the test building and tour, noisy odometry and a whole SLAM run.

use super::*;
use crate::mapping::LogOddsMap;
use ipc_types::config::OdomNoiseConfig;
use ipc_types::msg::ScanHeader;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// The validated view of a test scan (the test worlds write valid headers).
pub(crate) fn view<'a>(h: &ScanHeader, ranges: &'a [f32]) -> Scan<'a> {
    Scan::new(h, ranges).expect("valid test header")
}

/// A grid world at the map resolution (cell `(i, j)` covers `[i·CELL_M, (i+1)·CELL_M)`),
/// with an exact grid raycaster.
pub(crate) struct GridWorld {
    pub w: i64,
    pub h: i64,
    pub occ: Vec<bool>,
}

impl GridWorld {
    /// A `w_m` × `h_m` box with 0.1 m outer walls.
    pub fn new(w_m: f64, h_m: f64) -> Self {
        let (w, h) = ((w_m / CELL_M).round() as i64, (h_m / CELL_M).round() as i64);
        let mut g = GridWorld {
            w,
            h,
            occ: vec![false; (w * h) as usize],
        };
        g.fill(0.0, 0.0, w_m, 0.1);
        g.fill(0.0, h_m - 0.1, w_m, h_m);
        g.fill(0.0, 0.0, 0.1, h_m);
        g.fill(w_m - 0.1, 0.0, w_m, h_m);
        g
    }

    /// Marks the axis-aligned box `[x0, x1) × [y0, y1)` solid.
    pub fn fill(&mut self, x0: f64, y0: f64, x1: f64, y1: f64) {
        let c = |v: f64| (v / CELL_M).round() as i64;
        for j in c(y0).max(0)..c(y1).min(self.h) {
            for i in c(x0).max(0)..c(x1).min(self.w) {
                self.occ[(j * self.w + i) as usize] = true;
            }
        }
    }

    /// Whether a cell is solid (outside the grid counts as solid).
    pub fn solid(&self, i: i64, j: i64) -> bool {
        i < 0 || j < 0 || i >= self.w || j >= self.h || self.occ[(j * self.w + i) as usize]
    }

    /// Exact distance along the ray to the first solid cell, `None` beyond `max`.
    pub fn raycast(&self, x: f64, y: f64, a: f64, max: f64) -> Option<f64> {
        let (dy, dx) = a.sin_cos();
        let (gx, gy) = (x / CELL_M, y / CELL_M);
        let (mut i, mut j) = (gx.floor() as i64, gy.floor() as i64);
        let (si, tdx, mut tmx) = if dx > 0.0 {
            (1, CELL_M / dx, ((i + 1) as f64 - gx) * CELL_M / dx)
        } else if dx < 0.0 {
            (-1, -CELL_M / dx, (i as f64 - gx) * CELL_M / dx)
        } else {
            (0, f64::INFINITY, f64::INFINITY)
        };
        let (sj, tdy, mut tmy) = if dy > 0.0 {
            (1, CELL_M / dy, ((j + 1) as f64 - gy) * CELL_M / dy)
        } else if dy < 0.0 {
            (-1, -CELL_M / dy, (j as f64 - gy) * CELL_M / dy)
        } else {
            (0, f64::INFINITY, f64::INFINITY)
        };
        let mut t = 0.0;
        loop {
            if self.solid(i, j) {
                return Some(t);
            }
            if tmx < tmy {
                t = tmx;
                i += si;
                tmx += tdx;
            } else {
                t = tmy;
                j += sj;
                tmy += tdy;
            }
            if t > max {
                return None;
            }
        }
    }

    /// A lidar scan (180°, `beams` beams, 5 m, σ = 0.01 m, no return = +∞) from a world
    /// pose, like the simulator's.
    pub fn scan(&self, p: Pose2, beams: usize, rng: &mut ChaCha8Rng) -> (ScanHeader, Vec<f32>) {
        let header = ScanHeader {
            beams: beams as u32,
            angle_min_rad: -std::f32::consts::FRAC_PI_2,
            angle_increment_rad: std::f32::consts::PI / (beams - 1) as f32,
            range_max_m: 5.0,
            ..Default::default()
        };
        let ranges = (0..beams)
            .map(|i| {
                let a = p.yaw_rad
                    + header.angle_min_rad as f64
                    + i as f64 * header.angle_increment_rad as f64;
                match self.raycast(p.x_m, p.y_m, a, 5.0) {
                    Some(r) => {
                        (r + 0.01 * rng.sample::<f64, _>(StandardNormal)).clamp(0.0, 5.0) as f32
                    }
                    None => f32::INFINITY,
                }
            })
            .collect();
        (header, ranges)
    }
}

/// An asymmetric two-room building, 12 m × 9 m.
pub(crate) fn building() -> GridWorld {
    let mut g = GridWorld::new(12.0, 9.0);
    // Dividing wall at x = 7 with a door at y ∈ [3.5, 4.7].
    g.fill(7.0, 0.0, 7.1, 3.5);
    g.fill(7.0, 4.7, 7.1, 9.0);
    // Pillars, boxes, a thin wall.
    g.fill(2.0, 2.0, 2.3, 2.3);
    g.fill(4.5, 6.0, 5.5, 6.4);
    g.fill(3.0, 4.5, 3.2, 7.5);
    g.fill(9.0, 2.0, 10.5, 2.6);
    g.fill(10.0, 6.0, 10.3, 8.0);
    g.fill(8.2, 6.8, 8.5, 7.1);
    g
}

/// A tour of both rooms (world frame, ≈ 39 m from `(1, 1)`), clear of every obstacle.
pub(crate) const TOUR: [(f64, f64); 13] = [
    (5.5, 1.2),
    (6.0, 4.1),
    (8.0, 4.1),
    (11.0, 3.2),
    (11.2, 1.0),
    (8.5, 1.2),
    (8.5, 5.5),
    (8.0, 4.1),
    (6.0, 4.1),
    (4.0, 3.8),
    (4.0, 7.8),
    (1.5, 8.2),
    (1.2, 3.0),
];

/// The true start pose of the tour.
pub(crate) const START: Pose2 = Pose2 {
    x_m: 1.0,
    y_m: 1.0,
    yaw_rad: 0.3,
};

/// Drives a list of waypoints: the true pose per 0.2 s tick, with a turn-then-go
/// controller (0.2 m/s, 0.8 rad/s).
pub(crate) fn drive(start: Pose2, waypoints: &[(f64, f64)]) -> Vec<Pose2> {
    let dt = 0.2;
    let mut p = start;
    let mut out = vec![p];
    for &(wx, wy) in waypoints {
        for _ in 0..2000 {
            let d = (wx - p.x_m).hypot(wy - p.y_m);
            if d < 0.05 {
                break;
            }
            let err = normalize_angle((wy - p.y_m).atan2(wx - p.x_m) - p.yaw_rad);
            let w = (2.0 * err).clamp(-0.8, 0.8);
            let v = if err.abs() < 0.3 {
                0.2f64.min(d / dt)
            } else {
                0.0
            };
            let yaw = p.yaw_rad + 0.5 * w * dt;
            p = Pose2::new(
                p.x_m + v * dt * yaw.cos(),
                p.y_m + v * dt * yaw.sin(),
                p.yaw_rad + w * dt,
            );
            out.push(p);
        }
    }
    out
}

/// Noisy, biased odometry of a true trajectory (odom frame = the true start): the α-model
/// with `alpha_scale` × the default α, a 1 % distance scale error and a heading bias of
/// `yaw_bias` rad per metre — none of which the filter knows beyond the default α.
pub(crate) fn odometry(truth: &[Pose2], alpha_scale: f64, yaw_bias: f64, seed: u64) -> Vec<Pose2> {
    let a = OdomNoiseConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut o = Pose2::IDENTITY;
    let mut out = vec![o];
    for w in truth.windows(2) {
        let (r1, t, r2) = decompose_motion(w[0], w[1]);
        let mut g = |var: f64| {
            if var > 0.0 {
                (alpha_scale * var).sqrt() * rng.sample::<f64, _>(StandardNormal)
            } else {
                0.0
            }
        };
        let r1h = r1 - g(a.alpha1 * r1 * r1 + a.alpha2 * t * t);
        let th = 1.01 * (t - g(a.alpha3 * t * t + a.alpha4 * (r1 * r1 + r2 * r2)));
        let r2h = r2 - g(a.alpha1 * r2 * r2 + a.alpha2 * t * t) + yaw_bias * t.abs();
        let h = o.yaw_rad + r1h;
        o = Pose2::new(
            o.x_m + th * h.cos(),
            o.y_m + th * h.sin(),
            o.yaw_rad + r1h + r2h,
        );
        out.push(o);
    }
    out
}

#[derive(Debug)]
pub(crate) struct RunResult {
    pub pf_rms: f64,
    pub pf_final: f64,
    pub odom_rms: f64,
    pub odom_final: f64,
    pub path_m: f64,
    pub corrections: u64,
    pub skipped: u64,
    pub estimates: Vec<Pose2>,
    pub mean_us: f64,
}

/// The agent's map kinds.
pub(crate) enum TestMap {
    LogOdds(Box<LogOddsMap>),
    Gp(Box<crate::mapping::GpMap>),
}

impl TestMap {
    pub fn cell(&self, gx: i64, gy: i64) -> i8 {
        match self {
            TestMap::LogOdds(m) => m.cell(gx, gy),
            TestMap::Gp(m) => m.cell(gx, gy),
        }
    }

    pub fn integrate(&mut self, p: Pose2, h: &ScanHeader, r: &[f32]) {
        match self {
            TestMap::LogOdds(m) => m.integrate_scan(p, &view(h, r)),
            TestMap::Gp(m) => m.integrate_scan(p, &view(h, r)),
        }
    }
}

/// A SLAM run over `ticks` of the tour (all when `None`): the filter localizes against a
/// log-odds map that is integrated at the filter's own estimate after every scan (as the
/// agent does), from odometry `(alpha_scale, yaw_bias, seed)`.
pub(crate) fn run(cfg: PfConfig, ticks: Option<usize>, odom: (f64, f64, u64)) -> RunResult {
    run_on(
        cfg,
        ticks,
        odom,
        TestMap::LogOdds(Box::new(LogOddsMap::new(40.0))),
    )
}

/// As [`run`] on a given (empty) map.
pub(crate) fn run_on(
    cfg: PfConfig,
    ticks: Option<usize>,
    odom: (f64, f64, u64),
    map: TestMap,
) -> RunResult {
    run_with(cfg, ticks, odom, map, None)
}

/// As [`run_on`], with the pose graph in the loop as the agent runs it: the
/// scan-to-key-frame tracking polishes every correction, key frames and closures follow.
pub(crate) fn run_with(
    cfg: PfConfig,
    ticks: Option<usize>,
    odom: (f64, f64, u64),
    mut map: TestMap,
    mut closer: Option<crate::localization::graph::LoopCloser>,
) -> RunResult {
    let world = building();
    let mut truth = drive(START, &TOUR);
    if let Some(t) = ticks {
        truth.truncate(t);
    }
    // The path keeps clear of every wall (robot radius 0.105 m).
    for p in &truth {
        for k in 0..16 {
            let a = k as f64 * std::f64::consts::TAU / 16.0;
            let (x, y) = (p.x_m + 0.15 * a.cos(), p.y_m + 0.15 * a.sin());
            assert!(
                !world.solid((x / CELL_M).floor() as i64, (y / CELL_M).floor() as i64),
                "test path hits a wall at {p:?}"
            );
        }
    }
    let odometry = odometry(&truth, odom.0, odom.1, odom.2);
    let mut rng = ChaCha8Rng::seed_from_u64(odom.2 ^ 0xabc);
    let mut pf = ParticleFilter::new(cfg, Pose2::IDENTITY);
    let (mut se_pf, mut se_odom, mut path, mut us) = (0.0, 0.0, 0.0, 0.0);
    let mut r = RunResult {
        pf_rms: 0.0,
        pf_final: 0.0,
        odom_rms: 0.0,
        odom_final: 0.0,
        path_m: 0.0,
        corrections: 0,
        skipped: 0,
        estimates: Vec::new(),
        mean_us: 0.0,
    };
    for k in 0..truth.len() {
        let want = START.inverse().compose(&truth[k]);
        if k > 0 {
            pf.predict(odometry[k - 1], odometry[k]);
            path += truth[k].distance_to(&truth[k - 1]);
        }
        let (header, ranges) = world.scan(truth[k], 720, &mut rng);
        let t0 = std::time::Instant::now();
        let scan = view(&header, &ranges);
        let polish = |e, c| closer.as_mut()?.track(e, c, &scan, odometry[k]);
        let c = pf.correct_polished(&|gx, gy| map.cell(gx, gy), &scan, polish);
        if c == Correction::Skipped {
            r.skipped += 1;
        } else if let Some(lc) = closer.as_mut() {
            if let Some(fix) = lc.on_estimate(k as u64, pf.estimate(), &scan) {
                pf.shift(fix.world_from_old);
                if fix.rebuild_map {
                    pf.rebuild_scan_map(lc.keyframe_scans());
                }
            }
        }
        us += t0.elapsed().as_secs_f64() * 1e6;
        let est = pf.estimate();
        map.integrate(est, &header, &ranges);
        r.estimates.push(est);
        let (e, eo) = (est.distance_to(&want), odometry[k].distance_to(&want));
        se_pf += e * e;
        se_odom += eo * eo;
        r.pf_final = e;
        r.odom_final = eo;
    }
    let n = truth.len() as f64;
    r.pf_rms = (se_pf / n).sqrt();
    r.odom_rms = (se_odom / n).sqrt();
    r.path_m = path;
    r.corrections = pf.corrections();
    r.mean_us = us / n;
    r
}
