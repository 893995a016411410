//! Radio links: log-distance path loss with walls counted on the world grid, a fixed
//! spatially correlated shadowing field and per-message fading (DESIGN §5, [`RadioConfig`]).
//!
//! `P = P0 − 10·n·log10(max(d, 0.1 m)) − W·min(walls, max_walls) + shadowing + fading`.
//!
//! * `walls` = number of free→solid transitions along the exact grid traversal of the
//!   segment between the two robots ([`count_walls`]); a bookstore shelf (a solid outline
//!   around unknown = solid cells) counts as one wall.
//! * shadowing: a Gaussian field of σ = `shadowing_sigma_db` drawn once from the seed on a
//!   lattice of spacing `shadowing_correlation_m` covering the world plus one lattice cell
//!   of margin, bilinearly interpolated (so its σ between lattice nodes is somewhat below
//!   the nominal one); a link's value is the mean of the field at both ends — symmetric and
//!   stable over time.
//! * fading: a fresh Gaussian of σ = `fading_sigma_db` per directed link per tick.
//! * `in_range ⇔ P ≥ sensitivity_dbm`; delivered with probability
//!   `clamp((P − sensitivity)/(full_delivery − sensitivity), 0, 1)`, drawn per directed link
//!   per tick.
//!
//! # What the defaults give in the bookstore
//!
//! (`P0 = −40`, `n = 3.5`, `W = 6`, sensitivity −85, full delivery −77; numbers from the
//! `bookstore_link_budget` test, shadowing and fading left out.)
//!
//! * Line of sight holds to 10^(45/35) ≈ 19.3 m — the largest distance between reachable
//!   free cells — and is fully delivered to ≈ 11.4 m, so distance alone degrades links.
//! * At 8 m (−71.6 dBm) 2 shelves degrade a link (−83.6 dBm, ≈ 18 % delivery) and 3 break
//!   it (≈ 40 % of 8 m pairs cross 3 or more); at 4 m (−61.1 dBm) 4 shelves break it;
//!   ≈ 40 % of all random pairs of reachable free cells are out of range.
//! * The earlier candidate (`n = 3`, `W = 4`, −88/−78) never broke a line-of-sight link in
//!   the bookstore and only ≈ 2 % of 8 m links through shelves, so it was not adopted.

use ipc_types::config::RadioConfig;
use rand::Rng;
use rand_distr::StandardNormal;

use crate::lidar::traverse;
use crate::world::World;

/// Largest shadowing lattice (nodes); the spacing grows when a world would need more.
const MAX_FIELD_NODES: usize = 1 << 22;

/// Free→solid transitions along the grid traversal of the segment `a → b`.
pub fn count_walls(world: &World, a: (f64, f64), b: (f64, f64)) -> u32 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let d = dx.hypot(dy);
    if !d.is_finite() {
        return 0;
    }
    let (start_cx, start_cy) = world.cell_of(a.0, a.1);
    let mut prev_solid = world.is_occupied(start_cx, start_cy);
    if d == 0.0 {
        return 0;
    }
    let mut walls = 0u32;
    traverse(world, a.0, a.1, dx / d, dy / d, d, |cx, cy, _| {
        let solid = world.is_occupied(cx, cy);
        if solid && !prev_solid {
            walls += 1;
        }
        prev_solid = solid;
        false
    });
    walls
}

/// A fixed Gaussian random field on a lattice, bilinearly interpolated.
#[derive(Debug, Clone)]
pub struct ShadowField {
    x0: f64,
    y0: f64,
    spacing: f64,
    nx: usize,
    ny: usize,
    values: Vec<f64>,
}

impl ShadowField {
    /// Draws a field of σ = `sigma_db` with lattice `spacing_m` over `world` (+ margin).
    pub fn new(world: &World, sigma_db: f64, spacing_m: f64, rng: &mut impl Rng) -> ShadowField {
        let (xmin, ymin, xmax, ymax) = world.bounds();
        let mut spacing = if spacing_m.is_finite() && spacing_m > 0.0 {
            spacing_m
        } else {
            world.resolution_m.max(1e-3)
        };
        let dims = |s: f64| {
            (
                ((xmax - xmin) / s).ceil() as usize + 3,
                ((ymax - ymin) / s).ceil() as usize + 3,
            )
        };
        let (mut nx, mut ny) = dims(spacing);
        while nx.saturating_mul(ny) > MAX_FIELD_NODES {
            spacing *= 2.0;
            (nx, ny) = dims(spacing);
        }
        let sigma = if sigma_db.is_finite() && sigma_db > 0.0 {
            sigma_db
        } else {
            0.0
        };
        let values = (0..nx * ny)
            .map(|_| sigma * rng.sample::<f64, _>(StandardNormal))
            .collect();
        ShadowField {
            x0: xmin - spacing,
            y0: ymin - spacing,
            spacing,
            nx,
            ny,
            values,
        }
    }

    /// The field at a point (clamped to the lattice).
    pub fn at(&self, x: f64, y: f64) -> f64 {
        if !(x.is_finite() && y.is_finite()) {
            return 0.0;
        }
        let fx = ((x - self.x0) / self.spacing).clamp(0.0, (self.nx - 1) as f64);
        let fy = ((y - self.y0) / self.spacing).clamp(0.0, (self.ny - 1) as f64);
        let (ix, iy) = (
            (fx as usize).min(self.nx - 2),
            (fy as usize).min(self.ny - 2),
        );
        let (tx, ty) = (fx - ix as f64, fy - iy as f64);
        let v = |i: usize, j: usize| self.values[j * self.nx + i];
        let a = v(ix, iy) * (1.0 - tx) + v(ix + 1, iy) * tx;
        let b = v(ix, iy + 1) * (1.0 - tx) + v(ix + 1, iy + 1) * tx;
        a * (1.0 - ty) + b * ty
    }
}

/// The radio model of one run.
#[derive(Debug, Clone)]
pub struct Radio {
    pub cfg: RadioConfig,
    pub field: ShadowField,
}

/// One directed link sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkSample {
    pub rssi_dbm: f64,
    pub in_range: bool,
    pub delivered: bool,
}

impl Radio {
    /// Draws the shadowing field from `rng`.
    pub fn new(world: &World, cfg: RadioConfig, rng: &mut impl Rng) -> Radio {
        let field = ShadowField::new(
            world,
            cfg.shadowing_sigma_db,
            cfg.shadowing_correlation_m,
            rng,
        );
        Radio { cfg, field }
    }

    /// Path loss and walls only (no shadowing, no fading).
    pub fn path_rssi(&self, distance_m: f64, walls: u32) -> f64 {
        let c = &self.cfg;
        c.p0_dbm
            - 10.0 * c.path_loss_exponent * distance_m.max(0.1).log10()
            - c.wall_loss_db * walls.min(c.max_walls) as f64
    }

    /// The symmetric, time-invariant part of a link: path loss, walls and shadowing.
    pub fn mean_rssi(&self, world: &World, a: (f64, f64), b: (f64, f64)) -> f64 {
        let d = (a.0 - b.0).hypot(a.1 - b.1);
        let walls = count_walls(world, a, b);
        self.path_rssi(d, walls) + 0.5 * (self.field.at(a.0, a.1) + self.field.at(b.0, b.1))
    }

    /// Delivery probability at a received power.
    pub fn delivery_probability(&self, rssi_dbm: f64) -> f64 {
        let c = &self.cfg;
        if rssi_dbm.is_nan() || rssi_dbm < c.sensitivity_dbm {
            return 0.0;
        }
        let span = c.full_delivery_dbm - c.sensitivity_dbm;
        if span <= 0.0 {
            return 1.0;
        }
        ((rssi_dbm - c.sensitivity_dbm) / span).clamp(0.0, 1.0)
    }

    /// One directed link this tick: adds fading, decides range and delivery (two draws from
    /// `rng`, always, so the stream does not depend on the outcome).
    pub fn sample(&self, mean_rssi_dbm: f64, rng: &mut impl Rng) -> LinkSample {
        let fading: f64 = rng.sample(StandardNormal);
        let u: f64 = rng.gen();
        let sigma = if self.cfg.fading_sigma_db.is_finite() {
            self.cfg.fading_sigma_db.max(0.0)
        } else {
            0.0
        };
        let rssi = mean_rssi_dbm + sigma * fading;
        let in_range = rssi >= self.cfg.sensitivity_dbm;
        LinkSample {
            rssi_dbm: rssi,
            in_range,
            delivered: in_range && u < self.delivery_probability(rssi),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use ipc_types::frames::Pose2;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn walls_world() -> World {
        // 100×20 cells of 0.1 m, walls (2 cells thick) at cx = 30..32 and cx = 60.
        let (w, h) = (100, 20);
        let mut occ = vec![false; w * h];
        for cy in 0..h {
            for cx in [30, 31, 60] {
                occ[cy * w + cx] = true;
            }
        }
        World::from_grid("walls", w, h, 0.1, 0.0, 0.0, occ)
    }

    #[test]
    fn walls_are_counted_and_reduce_rssi() {
        let w = walls_world();
        assert_eq!(count_walls(&w, (1.0, 1.0), (2.5, 1.0)), 0);
        assert_eq!(count_walls(&w, (1.0, 1.0), (4.0, 1.5)), 1);
        assert_eq!(count_walls(&w, (1.0, 1.0), (8.0, 0.5)), 2);
        assert_eq!(count_walls(&w, (8.0, 0.5), (1.0, 1.0)), 2);
        let cfg = RadioConfig {
            shadowing_sigma_db: 0.0,
            ..RadioConfig::default()
        };
        let r = Radio::new(&w, cfg, &mut ChaCha8Rng::seed_from_u64(1));
        let open = r.mean_rssi(&w, (1.0, 1.0), (1.0 + 7.0, 1.0) /* crosses 2 */);
        let free = r.path_rssi(7.0, 0);
        assert!((free - open - 2.0 * cfg.wall_loss_db).abs() < 1e-9);
        assert!((r.path_rssi(1.0, 0) + 40.0).abs() < 1e-12);
        assert!((r.path_rssi(0.0, 0) - r.path_rssi(0.1, 0)).abs() < 1e-12);
        assert_eq!(r.path_rssi(1.0, 100), r.path_rssi(1.0, 8));
    }

    #[test]
    fn shadowing_is_symmetric_stable_and_seeded() {
        let w = World::builtin("bookstore").unwrap();
        let cfg = RadioConfig::default();
        let r1 = Radio::new(&w, cfg, &mut ChaCha8Rng::seed_from_u64(9));
        let r2 = Radio::new(&w, cfg, &mut ChaCha8Rng::seed_from_u64(9));
        let r3 = Radio::new(&w, cfg, &mut ChaCha8Rng::seed_from_u64(10));
        let (a, b) = ((0.5, 1.7), (-5.0, -3.0));
        assert_eq!(r1.mean_rssi(&w, a, b), r1.mean_rssi(&w, b, a));
        assert_eq!(r1.mean_rssi(&w, a, b), r2.mean_rssi(&w, a, b));
        assert_ne!(r1.mean_rssi(&w, a, b), r3.mean_rssi(&w, a, b));
        // Continuous: nearby points have nearby values.
        let f = &r1.field;
        assert!((f.at(1.0, 1.0) - f.at(1.01, 1.0)).abs() < 0.1);
        // Roughly the nominal σ at lattice nodes.
        let vals: Vec<f64> = (0..2000)
            .map(|k| f.at(-9.0 + (k % 40) as f64 * 0.47, -9.0 + (k / 40) as f64 * 0.37))
            .collect();
        let sd = (vals.iter().map(|v| v * v).sum::<f64>() / vals.len() as f64).sqrt();
        assert!(sd > 1.0 && sd < 4.0, "{sd}");
    }

    #[test]
    fn fading_and_delivery() {
        let w = walls_world();
        let cfg = RadioConfig::default();
        let r = Radio::new(&w, cfg, &mut ChaCha8Rng::seed_from_u64(1));
        let mid = 0.5 * (cfg.sensitivity_dbm + cfg.full_delivery_dbm);
        assert_eq!(r.delivery_probability(cfg.sensitivity_dbm - 2.0), 0.0);
        assert_eq!(r.delivery_probability(cfg.full_delivery_dbm + 2.0), 1.0);
        assert!((r.delivery_probability(mid) - 0.5).abs() < 1e-12);
        assert_eq!(r.delivery_probability(f64::NAN), 0.0);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let n = 20_000;
        let mut delivered = 0;
        let mut in_range = 0;
        for _ in 0..n {
            let s = r.sample(mid, &mut rng);
            delivered += s.delivered as usize;
            in_range += s.in_range as usize;
        }
        let (fd, fr) = (delivered as f64 / n as f64, in_range as f64 / n as f64);
        assert!(fd > 0.4 && fd < 0.6, "{fd}");
        // In range unless fading (σ) pulls the sample below the sensitivity: Φ(4 dB / 2 dB).
        assert!(fr > 0.95 && fr < 0.995, "{fr}");
        let a = r.sample(-80.0, &mut ChaCha8Rng::seed_from_u64(5));
        let b = r.sample(-80.0, &mut ChaCha8Rng::seed_from_u64(5));
        assert_eq!(a, b);
    }

    /// Link budget in the bookstore (prints the numbers quoted in the module docs).
    #[test]
    fn bookstore_link_budget() {
        let w = World::builtin("bookstore").unwrap();
        // The defaults must make walls *and* distance break links inside the bookstore
        // (DESIGN §5); the figures quoted in the module comment come from here.
        {
            let (label, cfg) = ("defaults", RadioConfig::default());
            let r = Radio::new(&w, cfg, &mut ChaCha8Rng::seed_from_u64(1));
            let los_break =
                10f64.powf((cfg.p0_dbm - cfg.sensitivity_dbm) / (10.0 * cfg.path_loss_exponent));
            let los_full =
                10f64.powf((cfg.p0_dbm - cfg.full_delivery_dbm) / (10.0 * cfg.path_loss_exponent));
            let walls_to_break_8m =
                ((r.path_rssi(8.0, 0) - cfg.sensitivity_dbm) / cfg.wall_loss_db).floor() + 1.0;
            // Random pairs of free points: how many links are out of range (mean power).
            let reach = w.reachable_free(&[(0.5, 1.7)]);
            let free: Vec<(f64, f64)> = reach
                .iter()
                .enumerate()
                .filter(|(_, &b)| b)
                .map(|(i, _)| {
                    let (cx, cy) = w.cell_of_index(i);
                    w.cell_center(cx, cy)
                })
                .collect();
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            let (mut pairs, mut out, mut max_d, mut max_walls) = (0, 0, 0f64, 0);
            let mut near8 = [0usize; 10];
            for _ in 0..20_000 {
                let a = free[rng.gen_range(0..free.len())];
                let b = free[rng.gen_range(0..free.len())];
                let d = (a.0 - b.0).hypot(a.1 - b.1);
                let walls = count_walls(&w, a, b);
                max_d = max_d.max(d);
                max_walls = max_walls.max(walls);
                if (7.5..8.5).contains(&d) {
                    near8[(walls as usize).min(9)] += 1;
                }
                pairs += 1;
                if r.path_rssi(d, walls) < cfg.sensitivity_dbm {
                    out += 1;
                }
            }
            println!(
                "{label}: LOS in range ≤ {los_break:.1} m, full delivery ≤ {los_full:.1} m, \
                 {walls_to_break_8m} walls break an 8 m link; random pairs out of range \
                 {:.1} %, max distance {max_d:.1} m, max walls {max_walls}; walls histogram \
                 at 8±0.5 m {near8:?}",
                100.0 * out as f64 / pairs as f64
            );
            assert!(los_full < max_d, "distance alone must degrade some links");
            assert!(
                walls_to_break_8m <= 3.0,
                "three shelves must break an 8 m link"
            );
            let out_share = out as f64 / pairs as f64;
            assert!(out_share > 0.2, "too few links out of range: {out_share}");
        }
        let _ = Pose2::IDENTITY;
    }
}
