//! The beam model: the per-cell beam log-likelihood table of a key frame (distance field or
//! hit density, [`BeamLikelihood`]), the scan endpoints used and the scan log-likelihood.

use ipc_types::frames::Pose2;
use ipc_types::scan::Scan;
use ipc_types::tiles::CELL_M;

use super::PfConfig;
use crate::localization::field::{floor_fast, LikelihoodField, KNOWN, OCCUPIED};
use crate::scratch;

/// Endpoints `(x, y)` in the robot frame (ranges extended by `offset_m`) of up to
/// `max_beams` beams with a return, evenly spaced over the returns.
pub(super) fn scan_points(scan: &Scan, max_beams: usize, offset_m: f64) -> Vec<(f64, f64)> {
    let rmax = scan.range_max_m();
    let valid: Vec<(f64, f64)> = scan
        .beams()
        .filter_map(|b| b.positive_hit(rmax).map(|r| (b.angle_rad(), r)))
        .collect();
    let m = valid.len();
    let take = max_beams.max(1).min(m);
    (0..take)
        .map(|k| {
            let (a, r) = valid[((2 * k + 1) * m) / (2 * take)];
            let r = r + offset_m;
            (r * a.cos(), r * a.sin())
        })
        .collect()
}

/// How the per-cell beam likelihood is derived from the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BeamLikelihood {
    /// The likelihood field of Thrun et al.: `z_hit·exp(−d²/2σ²) + z_rand` with `d` the
    /// distance to the nearest occupied cell centre.
    Distance,
    /// The occupied cells blurred by a Gaussian of σ = `sigma_hit_m` (a hit density),
    /// normalised so a one-cell-thick wall peaks at 1 and capped at `density_cap`:
    /// `z_hit·min(B/B_wall, cap) + z_rand`. Unlike the distance, which is flat (zero) across a
    /// wall that is two or three cells thick, the density peaks at the middle of the wall,
    /// so the likelihood keeps a sub-cell optimum.
    Density,
}

/// Per-cell beam log-likelihood table over the field window (cell centres).
#[derive(Clone)]
pub(super) struct BeamModel {
    w: usize,
    h: usize,
    /// Continuous cell coordinate of the window's first cell centre.
    ox: f64,
    oy: f64,
    /// ln p per cell (unknown cells: ln max(p, unknown_likelihood)).
    ll: Vec<f32>,
    /// ln of the likelihood outside the window.
    outside: f64,
}

impl std::fmt::Debug for BeamModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BeamModel")
            .field("w", &self.w)
            .field("h", &self.h)
            .finish_non_exhaustive()
    }
}

impl Drop for BeamModel {
    fn drop(&mut self) {
        scratch::give_words(std::mem::take(&mut self.ll));
    }
}

impl BeamModel {
    pub(super) fn new(cfg: &PfConfig, field: &LikelihoodField) -> Self {
        let mix = Mixture::of(cfg);
        let (w, h) = (field.width(), field.height());
        let ll = match cfg.likelihood {
            BeamLikelihood::Distance => distance_table(&mix, field),
            BeamLikelihood::Density => density_table(&mix, cfg.density_cap, field),
        };
        let r = field.rect();
        BeamModel {
            w,
            h,
            ox: r.min_gx as f64 + 0.5,
            oy: r.min_gy as f64 + 0.5,
            ll,
            outside: mix.unk.ln(),
        }
    }

    /// Σ ln p over the scan points seen from pose `p`, the per-cell values interpolated
    /// bilinearly between cell centres (nearest cell at the window border).
    #[inline]
    pub(super) fn scan_loglik(&self, p: &Pose2, points: &[(f64, f64)]) -> f64 {
        let (s, c) = p.yaw_rad.sin_cos();
        let inv = 1.0 / CELL_M;
        let (w, h) = (self.w, self.h);
        let mut ll = 0.0f64;
        for &(ex, ey) in points {
            let x = p.x_m + c * ex - s * ey;
            let y = p.y_m + s * ex + c * ey;
            let u = x * inv - self.ox;
            let v = y * inv - self.oy;
            let (u0, v0) = (floor_fast(u), floor_fast(v));
            if u0 >= 0.0 && v0 >= 0.0 && u0 + 1.0 < w as f64 && v0 + 1.0 < h as f64 {
                let (fu, fv) = ((u - u0) as f32, (v - v0) as f32);
                let i = v0 as usize * w + u0 as usize;
                let t = &self.ll;
                let top = t[i] + (t[i + 1] - t[i]) * fu;
                let bot = t[i + w] + (t[i + w + 1] - t[i + w]) * fu;
                ll += (top + (bot - top) * fv) as f64;
            } else {
                let (iu, iv) = (floor_fast(u + 0.5), floor_fast(v + 0.5));
                ll += if iu >= 0.0 && iv >= 0.0 && iu < w as f64 && iv < h as f64 {
                    self.ll[iv as usize * w + iu as usize] as f64
                } else {
                    self.outside
                };
            }
        }
        ll
    }
}

/// The beam mixture's parameters, floored as the tables use them.
#[derive(Clone, Copy)]
struct Mixture {
    sigma: f64,
    z_hit: f64,
    z_rand: f64,
    /// Likelihood floor of an unknown cell.
    unk: f64,
}

impl Mixture {
    fn of(cfg: &PfConfig) -> Self {
        Mixture {
            sigma: cfg.sigma_hit_m.max(1e-3),
            z_hit: cfg.z_hit.max(0.0),
            z_rand: cfg.z_rand.max(1e-9),
            unk: cfg.unknown_likelihood.max(1e-9),
        }
    }
}

/// [`BeamLikelihood::Distance`]: `ln(z_hit·exp(−d²/2σ²) + z_rand)` per cell (unknown cells:
/// at least `ln unk`).
fn distance_table(mix: &Mixture, field: &LikelihoodField) -> Vec<f32> {
    let Mixture {
        sigma,
        z_hit,
        z_rand,
        unk,
    } = *mix;
    let n = field.width() * field.height();
    let mut ll = scratch::words(n, 0f32);
    let cap2 = field.cap2() as usize;
    let mut lk = Vec::with_capacity(cap2 + 1);
    let mut lu = Vec::with_capacity(cap2 + 1);
    for d2 in 0..=cap2 {
        let d2m = d2 as f64 * CELL_M * CELL_M;
        let p = if d2 == cap2 {
            z_rand
        } else {
            z_hit * (-d2m / (2.0 * sigma * sigma)).exp() + z_rand
        };
        lk.push(p.ln() as f32);
        lu.push(p.max(unk).ln() as f32);
    }
    for (i, l) in ll.iter_mut().enumerate() {
        let d2 = field.d2_at_index(i) as usize;
        *l = if field.flags_at_index(i) & KNOWN != 0 {
            lk[d2]
        } else {
            lu[d2]
        };
    }
    ll
}

/// [`BeamLikelihood::Density`]: `ln(z_hit·min(B/B_wall, cap) + z_rand)` per cell with `B` the
/// blurred occupancy (unknown cells: at least `ln unk`).
fn density_table(mix: &Mixture, density_cap: f64, field: &LikelihoodField) -> Vec<f32> {
    let Mixture {
        sigma,
        z_hit,
        z_rand,
        unk,
    } = *mix;
    let n = field.width() * field.height();
    let mut ll = scratch::words(n, 0f32);
    let (blur, line) = blurred_occupancy(field, sigma);
    // A straight one-cell-thick wall along x blurs to Σ_x' kern(x − x') · kern(0)
    // = line on its cells: normalise by that.
    let norm = 1.0 / line;
    let cap = density_cap.max(1.0) as f32;
    const Q: usize = 256;
    let qmax = (cap * Q as f32) as usize;
    let lut_k: Vec<f32> = (0..=qmax)
        .map(|q| (z_hit * q as f64 / Q as f64 + z_rand).ln() as f32)
        .collect();
    let lut_u: Vec<f32> = (0..=qmax)
        .map(|q| (z_hit * q as f64 / Q as f64 + z_rand).max(unk).ln() as f32)
        .collect();
    for (i, (l, &b)) in ll.iter_mut().zip(&blur).enumerate() {
        let q = (((b * norm).min(cap) * Q as f32) as usize).min(qmax);
        *l = if field.flags_at_index(i) & KNOWN != 0 {
            lut_k[q]
        } else {
            lut_u[q]
        };
    }
    scratch::give_words(blur);
    ll
}

/// The occupied cells blurred by a separable Gaussian of σ = `sigma` (m), ±3σ, and the sum
/// `line` of the 1-D kernel (the blur of a one-cell-thick straight wall on its cells).
fn blurred_occupancy(field: &LikelihoodField, sigma: f64) -> (Vec<f32>, f32) {
    let (w, h) = (field.width(), field.height());
    let n = w * h;
    // Separable Gaussian blur of the occupancy (σ in cells), ±3σ.
    let sc = sigma / CELL_M;
    let r = (3.0 * sc).ceil() as usize;
    let kern: Vec<f32> = (0..=2 * r)
        .map(|k| {
            let d = k as f64 - r as f64;
            (-d * d / (2.0 * sc * sc)).exp() as f32
        })
        .collect();
    let line: f32 = kern.iter().sum();
    let mut occ = scratch::words_with_capacity(n);
    occ.extend((0..n).map(|i| {
        if field.flags_at_index(i) & OCCUPIED != 0 {
            1.0f32
        } else {
            0.0
        }
    }));
    let mut tmp = scratch::words(n, 0f32);
    for y in 0..h {
        let row = &occ[y * w..(y + 1) * w];
        let out = &mut tmp[y * w..(y + 1) * w];
        for (x, &v) in row.iter().enumerate() {
            if v == 0.0 {
                continue;
            }
            let lo = x.saturating_sub(r);
            let hi = (x + r).min(w - 1);
            for (xx, o) in out.iter_mut().enumerate().take(hi + 1).skip(lo) {
                *o += kern[xx + r - x];
            }
        }
    }
    scratch::give_words(occ);
    let mut blur = scratch::words(n, 0f32);
    for y in 0..h {
        let lo = y.saturating_sub(r);
        let hi = (y + r).min(h - 1);
        for yy in lo..=hi {
            let k = kern[yy + r - y];
            let src = &tmp[yy * w..(yy + 1) * w];
            let dst = &mut blur[y * w..(y + 1) * w];
            for (d, &s) in dst.iter_mut().zip(src) {
                *d += k * s;
            }
        }
    }
    scratch::give_words(tmp);
    (blur, line)
}
