//! Likelihood field: the Euclidean distance from every cell of a window of an occupancy
//! view to the nearest occupied cell (DESIGN §6.5), the basis of the lidar likelihood of the
//! own-pose particle filter ([`super::pf`]) and of map matching ([`super::mapmatch`]).
//!
//! The distance transform is exact (Felzenszwalb & Huttenlocher 2012, "Distance Transforms
//! of Sampled Functions"): a 1-D nearest-occupied pass along every column followed by the
//! lower envelope of parabolas along every row, both linear in the number of cells. Distances
//! are between cell centres, stored as squared cell counts (`u16`) capped at
//! `⌈max_dist / CELL_M⌉²`; the cap is applied before the row pass, which is exact because
//! `DT(min(f, C)) = min(DT(f), C)`. Occupied cells (`q ≥ LOGODDS_OCCUPIED_Q`) outside the
//! window are not seen, so distances near the window border can be overestimated: callers
//! pad the window by a margin.
//!
//! Besides the distance, the field remembers per cell whether the view knows it (`q != 0`)
//! and whether it is occupied.

use ipc_types::tiles::{CELL_M, LOGODDS_OCCUPIED_Q};

use super::OccupancyView;
use crate::mapping::CellRect;

/// `v.floor()` without the libm call baseline x86-64 (no SSE4.1) makes of `f64::floor`:
/// truncation corrected for negative non-integers. Exact for finite `|v| < 2⁶³`; callers
/// must reject non-finite input themselves (NaN maps to 0).
#[inline(always)]
pub(crate) fn floor_fast(v: f64) -> f64 {
    let t = v as i64 as f64;
    if t > v {
        t - 1.0
    } else {
        t
    }
}

/// Largest supported capping distance: the squared cell count must fit a `u16`.
pub const MAX_FIELD_DIST_M: f64 = 12.5;

/// Per-cell flag: the view knows the cell (`q != 0`).
pub(crate) const KNOWN: u8 = 1;
/// Per-cell flag: the cell is occupied (`q ≥ LOGODDS_OCCUPIED_Q`).
pub(crate) const OCCUPIED: u8 = 2;

/// Distance to the nearest occupied cell over a [`CellRect`] window of a view. See the module
/// docs.
#[derive(Debug, Clone)]
pub struct LikelihoodField {
    rect: CellRect,
    width: usize,
    height: usize,
    /// Squared distance in cells to the nearest occupied cell centre, capped at `cap2`.
    d2: Vec<u16>,
    /// [`KNOWN`] | [`OCCUPIED`] flags per cell.
    flags: Vec<u8>,
    /// The cap of `d2` (`⌈max_dist / CELL_M⌉²`).
    cap2: u16,
    max_dist_m: f64,
    occupied: usize,
}

impl LikelihoodField {
    /// Builds the field over `rect` (an empty rectangle gives an empty field). `max_dist_m`
    /// is clamped to `[0, MAX_FIELD_DIST_M]` (non-finite → the maximum); distances are capped
    /// at it. Cost: one `view.cell` per cell plus two linear passes.
    pub fn build<V: OccupancyView + ?Sized>(view: &V, rect: CellRect, max_dist_m: f64) -> Self {
        let max_dist_m = if max_dist_m.is_finite() {
            max_dist_m.clamp(0.0, MAX_FIELD_DIST_M)
        } else {
            MAX_FIELD_DIST_M
        };
        let (width, height) = (rect.width(), rect.height());
        let n = width * height;
        let cap_cells = (max_dist_m / CELL_M).ceil() as u32;
        let cap2 = (cap_cells * cap_cells).min(u16::MAX as u32) as u16;
        let mut flags = vec![0u8; n];
        let mut occupied = 0;
        for (row, gy) in (rect.min_gy..=rect.max_gy).enumerate().take(height) {
            let line = &mut flags[row * width..(row + 1) * width];
            for (f, gx) in line.iter_mut().zip(rect.min_gx..=rect.max_gx) {
                let q = view.cell(gx, gy);
                if q >= LOGODDS_OCCUPIED_Q {
                    *f = KNOWN | OCCUPIED;
                    occupied += 1;
                } else if q != 0 {
                    *f = KNOWN;
                }
            }
        }
        let d2 = if occupied == 0 {
            vec![cap2; n]
        } else {
            edt(&flags, width, height, cap_cells, cap2)
        };
        LikelihoodField {
            rect,
            width,
            height,
            d2,
            flags,
            cap2,
            max_dist_m,
            occupied,
        }
    }

    /// The window the field covers.
    pub fn rect(&self) -> CellRect {
        self.rect
    }

    /// Cells per row.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The capping distance.
    pub fn max_dist_m(&self) -> f64 {
        self.max_dist_m
    }

    /// Number of occupied cells in the window.
    pub fn occupied_count(&self) -> usize {
        self.occupied
    }

    /// Dense index of the cell containing a metric point, `None` outside the window or for
    /// non-finite input.
    #[inline]
    pub(crate) fn index_of(&self, x_m: f64, y_m: f64) -> Option<usize> {
        if !(x_m.is_finite() && y_m.is_finite()) {
            return None;
        }
        let u = floor_fast(x_m / CELL_M) - self.rect.min_gx as f64;
        let v = floor_fast(y_m / CELL_M) - self.rect.min_gy as f64;
        if u >= 0.0 && v >= 0.0 && u < self.width as f64 && v < self.height as f64 {
            Some(v as usize * self.width + u as usize)
        } else {
            None
        }
    }

    /// Dense index of a global cell, `None` outside the window.
    #[inline]
    pub(crate) fn index_of_cell(&self, gx: i64, gy: i64) -> Option<usize> {
        self.rect.contains(gx, gy).then(|| {
            (gy - self.rect.min_gy) as usize * self.width + (gx - self.rect.min_gx) as usize
        })
    }

    /// Squared distance (cells²) of a dense index, capped at [`Self::cap2`].
    #[inline]
    pub(crate) fn d2_at_index(&self, i: usize) -> u16 {
        self.d2[i]
    }

    /// Flags ([`KNOWN`], [`OCCUPIED`]) of a dense index.
    #[inline]
    pub(crate) fn flags_at_index(&self, i: usize) -> u8 {
        self.flags[i]
    }

    /// The cap of the squared cell distances.
    pub(crate) fn cap2(&self) -> u16 {
        self.cap2
    }

    /// Distance in metres of a squared cell distance (capped at `max_dist_m`).
    #[inline]
    fn metres(&self, d2: u16) -> f32 {
        if d2 >= self.cap2 {
            self.max_dist_m as f32
        } else {
            ((d2 as f64).sqrt() * CELL_M).min(self.max_dist_m) as f32
        }
    }

    /// Distance (m) from the cell containing the point to the nearest occupied cell, capped
    /// at `max_dist_m`; `None` outside the window or for non-finite input.
    pub fn distance_at(&self, x_m: f64, y_m: f64) -> Option<f32> {
        self.index_of(x_m, y_m).map(|i| self.metres(self.d2[i]))
    }

    /// Distance (m) of a global cell, `None` outside the window.
    pub fn distance_at_cell(&self, gx: i64, gy: i64) -> Option<f32> {
        self.index_of_cell(gx, gy).map(|i| self.metres(self.d2[i]))
    }

    /// Whether the view knows the cell containing the point (false outside the window).
    pub fn is_known(&self, x_m: f64, y_m: f64) -> bool {
        self.index_of(x_m, y_m)
            .is_some_and(|i| self.flags[i] & KNOWN != 0)
    }

    /// Whether the cell containing the point is occupied (false outside the window).
    pub fn is_occupied(&self, x_m: f64, y_m: f64) -> bool {
        self.index_of(x_m, y_m)
            .is_some_and(|i| self.flags[i] & OCCUPIED != 0)
    }

    /// Bilinearly interpolated distance (m) between cell centres with its gradient
    /// `(d, ∂d/∂x, ∂d/∂y)`; `None` unless all four surrounding cell centres lie inside the
    /// window.
    pub fn interpolate(&self, x_m: f64, y_m: f64) -> Option<(f64, f64, f64)> {
        if !(x_m.is_finite() && y_m.is_finite()) {
            return None;
        }
        let u = x_m / CELL_M - 0.5 - self.rect.min_gx as f64;
        let v = y_m / CELL_M - 0.5 - self.rect.min_gy as f64;
        let (u0, v0) = (floor_fast(u), floor_fast(v));
        if !(u0 >= 0.0
            && v0 >= 0.0
            && u0 + 1.0 < self.width as f64
            && v0 + 1.0 < self.height as f64)
        {
            return None;
        }
        let (fu, fv) = (u - u0, v - v0);
        let i = v0 as usize * self.width + u0 as usize;
        let d = |k: usize| self.metres(self.d2[k]) as f64;
        let (d00, d10, d01, d11) = (d(i), d(i + 1), d(i + self.width), d(i + self.width + 1));
        let a = d00 + (d10 - d00) * fu;
        let b = d01 + (d11 - d01) * fu;
        let val = a + (b - a) * fv;
        let gx = ((d10 - d00) * (1.0 - fv) + (d11 - d01) * fv) / CELL_M;
        let gy = (b - a) / CELL_M;
        Some((val, gx, gy))
    }
}

/// Caps up to this many cells use the windowed row pass, larger ones the parabola envelope.
const WINDOWED_MAX_CAP: u32 = 32;

/// Exact squared Euclidean distance transform (cells²) of the occupied cells of `flags`,
/// capped at `cap2` (Felzenszwalb & Huttenlocher's separable decomposition
/// `d²(x, y) = min_q (x − q)² + g(q, y)²` with `g` the vertical distance).
///
/// * Column pass: `g` by a downward and an upward sweep, each row computed from the previous
///   one element-wise (contiguous, vectorisable), capped at `cap + 1`.
/// * Row pass: for small caps (≤ [`WINDOWED_MAX_CAP`] cells) the minimum over the `2·cap + 1`
///   shifts `|x − q| ≤ cap`, which is all that can beat the cap (again vectorisable); for
///   larger caps the lower envelope of the parabolas of the cells with `g² < cap2` (the others
///   can never beat the cap), with exact integer intersection tests.
fn edt(flags: &[u8], width: usize, height: usize, cap: u32, cap2: u16) -> Vec<u16> {
    let far = (cap + 1).min(u16::MAX as u32 - 1) as u16;
    let g = column_pass(flags, width, height, far);
    let mut out = vec![cap2; width * height];
    if cap <= WINDOWED_MAX_CAP {
        row_pass_windowed(&g, &mut out, (width, height), cap, cap2, far);
    } else {
        row_pass_envelope(&g, &mut out, (width, height), cap2);
    }
    out
}

/// Column pass of [`edt`]: the vertical distance (cells) to the nearest occupied cell of the
/// same column, capped at `far`.
fn column_pass(flags: &[u8], width: usize, height: usize, far: u16) -> Vec<u16> {
    let mut g = vec![far; width * height];
    for y in 0..height {
        let (done, rest) = g.split_at_mut(y * width);
        let out = &mut rest[..width];
        let row = &flags[y * width..(y + 1) * width];
        if y == 0 {
            for (o, &f) in out.iter_mut().zip(row) {
                *o = if f & OCCUPIED != 0 { 0 } else { far };
            }
        } else {
            let prev = &done[(y - 1) * width..];
            for ((o, &f), &p) in out.iter_mut().zip(row).zip(prev) {
                *o = if f & OCCUPIED != 0 {
                    0
                } else {
                    (p + 1).min(far)
                };
            }
        }
    }
    for y in (0..height.saturating_sub(1)).rev() {
        let (head, tail) = g.split_at_mut((y + 1) * width);
        let out = &mut head[y * width..];
        let below = &tail[..width];
        for (o, &b) in out.iter_mut().zip(below) {
            *o = (*o).min(b + 1);
        }
    }
    g
}

/// Row pass of [`edt`] for small caps: the minimum over the shifts `|x − q| ≤ cap` into `out`
/// (pre-filled with `cap2`; rows without any `g < far` stay so).
fn row_pass_windowed(
    g: &[u16],
    out: &mut [u16],
    (width, height): (usize, usize),
    cap: u32,
    cap2: u16,
    far: u16,
) {
    let c = cap as usize;
    let mut g2 = vec![0u16; width];
    for y in 0..height {
        let row = &g[y * width..(y + 1) * width];
        if row.iter().all(|&d| d >= far) {
            continue;
        }
        for (s, &d) in g2.iter_mut().zip(row) {
            *s = ((d as u32) * (d as u32)).min(cap2 as u32) as u16;
        }
        let orow = &mut out[y * width..(y + 1) * width];
        orow.copy_from_slice(&g2);
        for dx in 1..=c.min(width.saturating_sub(1)) {
            let add = (dx * dx) as u16;
            // out[x] = min(out[x], g2[x + dx] + dx²) and min(…, g2[x − dx] + dx²).
            for (o, &s) in orow[..width - dx].iter_mut().zip(&g2[dx..]) {
                *o = (*o).min(s.saturating_add(add));
            }
            for (o, &s) in orow[dx..].iter_mut().zip(&g2[..width - dx]) {
                *o = (*o).min(s.saturating_add(add));
            }
        }
        for o in orow.iter_mut() {
            *o = (*o).min(cap2);
        }
    }
}

/// Row pass of [`edt`] for large caps: the lower envelope of the parabolas of the cells with
/// `g² < cap2`, into `out` (pre-filled with `cap2`).
fn row_pass_envelope(g: &[u16], out: &mut [u16], (width, height): (usize, usize), cap2: u16) {
    let cap2i = cap2 as i64;
    // Envelope: parabola vertices v[k] (column, f) and the left ends z[k] of their intervals
    // as fractions (num, den), den > 0; z[0] = −∞.
    let mut v: Vec<(i64, i64)> = Vec::with_capacity(width);
    let mut z: Vec<(i64, i64)> = Vec::with_capacity(width + 1);
    for y in 0..height {
        let row = &g[y * width..(y + 1) * width];
        v.clear();
        z.clear();
        for (q, &d) in row.iter().enumerate() {
            let fq = (d as i64) * (d as i64);
            if fq >= cap2i {
                continue;
            }
            let q = q as i64;
            if v.is_empty() {
                v.push((q, fq));
                z.push((i64::MIN, 1));
                continue;
            }
            // Both stacks are non-empty here and pop together, the first entry never.
            while let (Some(&(p, fp)), Some(&(zn, zd))) = (v.last(), z.last()) {
                // Intersection of the parabolas of p and q: s = num / den.
                let num = (fq + q * q) - (fp + p * p);
                let den = 2 * (q - p);
                // s <= z_k  ⇔  num·zd <= zn·den (both denominators positive; z[0] = −∞ is
                // never evaluated, and |num|, den ≤ 2·(cap2 + width²) keep the products far
                // inside i64 for any window up to ~10⁵ cells wide).
                if v.len() > 1 && num * zd <= zn * den {
                    v.pop();
                    z.pop();
                } else {
                    v.push((q, fq));
                    z.push((num, den));
                    break;
                }
            }
        }
        if v.is_empty() {
            continue;
        }
        let orow = &mut out[y * width..(y + 1) * width];
        let mut k = 0usize;
        for (x, o) in orow.iter_mut().enumerate() {
            let xi = x as i64;
            // Advance while the next interval starts at or before x: z[k+1] <= x.
            while k + 1 < v.len() && z[k + 1].0 <= xi * z[k + 1].1 {
                k += 1;
            }
            let (p, fp) = v[k];
            let dx = xi - p;
            *o = (dx * dx + fp).min(cap2i) as u16;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn rect(min_gx: i64, min_gy: i64, w: i64, h: i64) -> CellRect {
        CellRect {
            min_gx,
            min_gy,
            max_gx: min_gx + w - 1,
            max_gy: min_gy + h - 1,
        }
    }

    /// Brute-force capped distance (m) over the window's occupied cells.
    fn brute(occ: &[(i64, i64)], gx: i64, gy: i64, max_d: f64) -> f64 {
        let mut best = f64::INFINITY;
        for &(ox, oy) in occ {
            let d = (((ox - gx).pow(2) + (oy - gy).pow(2)) as f64).sqrt() * CELL_M;
            best = best.min(d);
        }
        best.min(max_d)
    }

    #[test]
    fn matches_brute_force_on_random_grids() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for trial in 0..30 {
            let (w, h) = (rng.gen_range(1..40), rng.gen_range(1..40));
            let r = rect(rng.gen_range(-50..50), rng.gen_range(-50..50), w, h);
            let p = [0.0, 0.01, 0.05, 0.3][trial % 4];
            let cells: Vec<i8> = (0..w * h)
                .map(|_| {
                    if rng.gen_bool(p) {
                        20
                    } else if rng.gen_bool(0.5) {
                        -5
                    } else {
                        0
                    }
                })
                .collect();
            let view = |gx: i64, gy: i64| {
                if r.contains(gx, gy) {
                    cells[((gy - r.min_gy) * w + gx - r.min_gx) as usize]
                } else {
                    // Outside the window: ignored by construction.
                    100
                }
            };
            let max_d = [0.3, 1.0, 12.5][trial % 3];
            let f = LikelihoodField::build(&view, r, max_d);
            let occ: Vec<(i64, i64)> = (r.min_gy..=r.max_gy)
                .flat_map(|gy| (r.min_gx..=r.max_gx).map(move |gx| (gx, gy)))
                .filter(|&(gx, gy)| view(gx, gy) >= LOGODDS_OCCUPIED_Q)
                .collect();
            assert_eq!(f.occupied_count(), occ.len());
            for gy in r.min_gy..=r.max_gy {
                for gx in r.min_gx..=r.max_gx {
                    let want = brute(&occ, gx, gy, max_d);
                    let got = f.distance_at_cell(gx, gy).unwrap() as f64;
                    // Exact up to the cap's rounding to whole cells.
                    if want < max_d - CELL_M {
                        assert!(
                            (got - want).abs() < 1e-4,
                            "{trial} ({gx},{gy}) {got} vs {want}"
                        );
                    } else {
                        assert!(got >= max_d - CELL_M - 1e-4, "{trial} {got} vs {want}");
                    }
                    let (x, y) = ((gx as f64 + 0.5) * CELL_M, (gy as f64 + 0.5) * CELL_M);
                    assert_eq!(f.distance_at(x, y), Some(got as f32));
                    assert_eq!(f.is_known(x, y), view(gx, gy) != 0);
                }
            }
        }
    }

    #[test]
    fn outside_and_non_finite_are_none() {
        let view = |gx: i64, gy: i64| if gx == 0 && gy == 0 { 50 } else { -1 };
        let f = LikelihoodField::build(&view, rect(-10, -10, 21, 21), 0.5);
        assert_eq!(f.rect(), rect(-10, -10, 21, 21));
        assert_eq!(f.occupied_count(), 1);
        assert_eq!(f.distance_at(0.01, 0.01), Some(0.0));
        assert!((f.distance_at(0.16, 0.01).unwrap() - 0.15).abs() < 1e-6);
        assert_eq!(f.distance_at(-0.3, 0.4), Some(0.5));
        assert_eq!(f.distance_at(0.6, 0.0), None);
        assert_eq!(f.distance_at(f64::NAN, 0.0), None);
        assert_eq!(f.distance_at(0.0, f64::INFINITY), None);
        assert!(!f.is_known(f64::NAN, 0.0));
        assert!(f.is_known(0.2, 0.2));
        assert!(f.is_occupied(0.02, 0.02));
        // Interpolation between cell centres is exact on a straight segment.
        let (d, gx, gy) = f.interpolate(0.1375, 0.025).unwrap();
        assert!((d - 0.1125).abs() < 1e-6 && (gx - 1.0).abs() < 1e-6 && gy > 0.0);
        assert!(f.interpolate(0.53, 0.0).is_none());
        assert!(f.interpolate(0.52, 0.0).is_some());
    }

    #[test]
    fn empty_view_and_empty_rect() {
        let view = |_: i64, _: i64| 0i8;
        let f = LikelihoodField::build(&view, rect(0, 0, 5, 5), 0.5);
        assert_eq!(f.occupied_count(), 0);
        assert_eq!(f.distance_at(0.1, 0.1), Some(0.5));
        assert!(!f.is_known(0.1, 0.1));
        let empty = CellRect {
            min_gx: 3,
            min_gy: 3,
            max_gx: 2,
            max_gy: 2,
        };
        let f = LikelihoodField::build(&view, empty, 0.5);
        assert_eq!(f.distance_at(0.15, 0.15), None);
    }
}
