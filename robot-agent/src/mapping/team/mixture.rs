//! GP fusion (Eq. 7): the own GP tiles re-fused with the placed neighbours' GP tiles by a
//! per-tile EM mixture weighted by information and pose confidence.

use std::collections::BTreeSet;

use ipc_types::frames::PointTransform;
use ipc_types::tiles::{
    gp_dequantize_mean, gp_dequantize_var_ratio, gp_view, hits_view_of, TileStore, GP_CELL_FACTOR,
    GP_CELL_M, GP_TILE_AREA, GP_TILE_CELLS,
};

use super::{placed_tile_rect, FusionConfig, TeamMap};
use crate::mapping::{CellRect, LogOddsMap};

impl TeamMap {
    /// GP branch of [`Self::refresh`]: re-fuses the own tiles touched by own scans or by
    /// newly placed neighbour tiles (all of them after a transform change).
    pub(super) fn refresh_gp(&mut self) {
        let mut tiles: BTreeSet<(i32, i32)> = BTreeSet::new();
        let mut rects = Vec::new();
        if self.full {
            self.full = false;
            self.rebox = false;
            self.pending.clear();
            self.pending_tiles.clear();
            self.own.take_fuse_dirty();
            let (Some(g), Some(own)) = (self.gp.as_mut(), self.own.as_gp()) else {
                return;
            };
            for i in 0..g.mu.len() {
                let (m, v) = own.gp_value_at_index(i);
                g.set(i, m, v);
            }
            super::copy_changed(&mut self.fused, own.raw());
            self.fused_observed = own.observed_cells();
            self.fused_bbox = own.observed_bbox();
            for nb in self.neighbours.values() {
                if let Some(t) = nb.transform {
                    for &(tx, ty) in nb.store.gp.keys() {
                        if let Some(r) = placed_tile_rect(&t, tx, ty) {
                            rects.push(r);
                        }
                    }
                }
            }
        } else {
            tiles.extend(self.own.take_fuse_dirty());
            tiles.append(&mut self.pending_tiles);
            rects.append(&mut self.pending);
        }
        let bounds = self.own.bounds();
        for r in rects {
            let Some(r) = r.intersect(&bounds) else {
                continue;
            };
            let (t0x, t0y) = LogOddsMap::tile_of(r.min_gx, r.min_gy);
            let (t1x, t1y) = LogOddsMap::tile_of(r.max_gx, r.max_gy);
            for ty in t0y..=t1y {
                for tx in t0x..=t1x {
                    tiles.insert((tx, ty));
                }
            }
        }
        self.refresh_gp_tiles(tiles);
        self.rebox_if_needed();
    }

    /// Re-fuses the given own tiles (GP branch).
    pub(super) fn refresh_gp_tiles(&mut self, tiles: impl IntoIterator<Item = (i32, i32)>) {
        let mut scratch = FuseScratch::default();
        for (tx, ty) in tiles {
            self.recompute_gp_tile(tx, ty, &mut scratch);
        }
    }

    /// Fuses one own-frame tile from the own GP map and every placed neighbour (Eq. 7).
    fn recompute_gp_tile(&mut self, tx: i32, ty: i32, sc: &mut FuseScratch) {
        let Some(own) = self.own.as_gp() else {
            return;
        };
        // The sources of a tile are the own map and the placed neighbours covering it. A
        // neighbour that covers none of it would read as the prior in every cell: no
        // weight in any E-step, and in the M-step only a floored mixing proportion that
        // scales every other source alike — it changes nothing but float rounding, and
        // leaving it out makes a tile's fusion independent of neighbours elsewhere (so a
        // re-placement recomputes only the tiles it touches).
        let placed: Vec<(&TileStore, PointTransform, f32)> = self
            .neighbours
            .values()
            .filter(|n| n.covers.contains(&(tx, ty)))
            .filter_map(|n| {
                n.inverse
                    .map(|inv| (&n.store, inv.point_transform(), n.confidence))
            })
            .filter(|(s, _, _)| !s.gp.is_empty())
            .collect();
        let s = 1 + placed.len();
        let mut samplers: Vec<GpSampler> = placed.iter().map(|p| GpSampler::new(p.0)).collect();
        let t = GP_TILE_CELLS as i64;
        let (g0x, g0y) = (tx as i64 * t, ty as i64 * t);
        sc.cells.clear();
        sc.vals.clear();
        for cy in 0..t {
            for cx in 0..t {
                let (ggx, ggy) = (g0x + cx, g0y + cy);
                let Some(i) = own.gp_index(ggx, ggy) else {
                    continue;
                };
                sc.cells.push((i, ggx, ggy));
                sc.vals.push(own.gp_value_at_index(i));
                let (x, y) = (
                    (ggx as f64 + 0.5) * GP_CELL_M,
                    (ggy as f64 + 0.5) * GP_CELL_M,
                );
                for (k, (_, inv, _)) in placed.iter().enumerate() {
                    let (xj, yj) = inv.apply(x, y);
                    sc.vals
                        .push(samplers[k].gp_at(xj, yj).unwrap_or((0.0, 1.0)));
                }
            }
        }
        let conf: Vec<f32> = std::iter::once(1.0)
            .chain(placed.iter().map(|p| p.2))
            .collect();
        if s == 1 {
            sc.out.clear();
            sc.out.extend_from_slice(&sc.vals);
        } else {
            fuse_tile_em(
                &sc.vals,
                s,
                &conf,
                &self.fusion,
                &mut sc.out,
                &mut sc.weights,
            );
        }
        let (side, min_g) = {
            let b = own.bounds();
            (b.width(), b.min_gx)
        };
        let (gside, min_gg) = own.gp_geometry();
        // Returns ended in a map cell, in the own map or a placed neighbour's (looked up
        // only where the fused GP is not free: elsewhere a return does not change the view).
        let hit_in = |mx: usize, my: usize| -> bool {
            let (gx, gy) = (min_g + mx as i64, min_g + my as i64);
            own.hit_cell(gx, gy)
                || placed.iter().any(|(store, inv, _)| {
                    let (x, y) = crate::mapping::cell_center(gx, gy);
                    let (xj, yj) = inv.apply(x, y);
                    store.hit_at(xj, yj)
                })
        };
        let views: Vec<(usize, [i8; GP_CELL_FACTOR * GP_CELL_FACTOR])> = sc
            .cells
            .iter()
            .enumerate()
            .map(|(k, &(i, _, _))| {
                let (m, v) = sc.out[k];
                let q = gp_view(m, v, self.gp.as_ref().map_or(0.5, |g| g.theta));
                let (lx, ly) = (i % gside, i / gside);
                let mut cells = [q; GP_CELL_FACTOR * GP_CELL_FACTOR];
                if q > 0 {
                    for (d, c) in cells.iter_mut().enumerate() {
                        let (dx, dy) = (d % GP_CELL_FACTOR, d / GP_CELL_FACTOR);
                        let hit = hit_in(lx * GP_CELL_FACTOR + dx, ly * GP_CELL_FACTOR + dy);
                        *c = hits_view_of(q, hit);
                    }
                }
                (i, cells)
            })
            .collect();
        let _ = min_gg;
        let Some(g) = self.gp.as_mut() else {
            return;
        };
        for (k, (i, cells)) in views.into_iter().enumerate() {
            let (m, v) = sc.out[k];
            g.set(i, m, v);
            let (lx, ly) = (i % gside, i / gside);
            for (d, &q) in cells.iter().enumerate() {
                let (dx, dy) = (d % GP_CELL_FACTOR, d / GP_CELL_FACTOR);
                let (mx, my) = (lx * GP_CELL_FACTOR + dx, ly * GP_CELL_FACTOR + dy);
                let j = my * side + mx;
                let old = self.fused[j];
                if old != q {
                    if old == 0 {
                        self.fused_observed += 1;
                    } else if q == 0 {
                        self.fused_observed -= 1;
                    }
                    self.fused[j] = q;
                }
                if q != 0 {
                    let (gx, gy) = (min_g + mx as i64, min_g + my as i64);
                    match &mut self.fused_bbox {
                        Some(b) => b.include(gx, gy),
                        None => self.fused_bbox = Some(CellRect::point(gx, gy)),
                    }
                }
            }
        }
    }
}

type LastTile<'a> = ((i32, i32), Option<&'a [u8]>);

/// Point lookups of GP values in one neighbour's tiles, remembering the last tile: the
/// cells of one own tile fall into a few of the neighbour's tiles, so most lookups skip the
/// map search (issue 15: it was the largest single cost of fusion at 12 robots). Returns
/// exactly what [`TileStore::gp_at`] returns.
pub(super) struct GpSampler<'a> {
    store: &'a TileStore,
    /// The last tile looked up and its data (`None`: not stored).
    last: Option<LastTile<'a>>,
}

impl<'a> GpSampler<'a> {
    pub(super) fn new(store: &'a TileStore) -> Self {
        Self { store, last: None }
    }

    /// As [`TileStore::gp_at`].
    pub(super) fn gp_at(&mut self, x_m: f64, y_m: f64) -> Option<(f32, f32)> {
        let gx = (x_m / GP_CELL_M).floor();
        let gy = (y_m / GP_CELL_M).floor();
        if !(gx.is_finite() && gy.is_finite() && gx.abs() < 1e12 && gy.abs() < 1e12) {
            return None;
        }
        let (gx, gy) = (gx as i64, gy as i64);
        let t = GP_TILE_CELLS as i64;
        let key = (gx.div_euclid(t) as i32, gy.div_euclid(t) as i32);
        let data = match self.last {
            Some((k, d)) if k == key => d,
            _ => {
                let d = self.store.gp.get(&key).map(Vec::as_slice);
                self.last = Some((key, d));
                d
            }
        }?;
        let i = gy.rem_euclid(t) as usize * GP_TILE_CELLS + gx.rem_euclid(t) as usize;
        Some((
            gp_dequantize_mean(*data.get(i)?),
            gp_dequantize_var_ratio(*data.get(GP_TILE_AREA + i)?),
        ))
    }
}

#[derive(Debug, Default)]
struct FuseScratch {
    cells: Vec<(usize, i64, i64)>,
    vals: Vec<(f32, f32)>,
    out: Vec<(f32, f32)>,
    weights: Vec<f32>,
}

/// Information a source holds about a cell: its precision gained over the prior,
/// `σ²_prior/σ² − 1` (0 for a cell it never observed).
#[inline]
fn information(v: f32) -> f32 {
    if v > 0.0 && v < 1.0 {
        1.0 / v - 1.0
    } else if v <= 0.0 {
        1e6
    } else {
        0.0
    }
}

/// One cell of Eq. 7. `src[j] = (μ_j, σ²_j/σ²_prior)`, `conf[j]` the sender's pose
/// confidence, `mix[j]` the tile's mixing proportion (M-step). E-step: the consensus
/// `μ⁰ = Σ w⁰_j μ_j` with `w⁰_j ∝ mix_j·conf_j·I_j` (`I_j` = [`information`]), then
/// `w_j ∝ mix_j·conf_j·I_j·N(μ⁰; μ_j, σ²_j + τ²)` — how well source j's GP explains the
/// consensus, times its confidence; a source that never saw the cell (I = 0) gets no weight.
/// When no source has weight, the first (own) source keeps the cell (the prior stays the
/// prior). Returns
/// `(μ', σ'²)` with `μ' = Σ w_j μ_j`, `σ'² = Σ w_j (σ²_j + (μ_j − μ')²)`; `w` (same length
/// as `src`) receives the weights, which sum to one.
pub fn fuse_cell(
    src: &[(f32, f32)],
    conf: &[f32],
    mix: &[f32],
    tau2: f32,
    w: &mut [f32],
) -> (f32, f32) {
    let n = src.len();
    let mut total = 0.0f32;
    for j in 0..n {
        w[j] = mix[j] * conf[j].max(0.0) * information(src[j].1);
        total += w[j];
    }
    if total > 0.0 && total.is_finite() {
        let mu0: f32 = (0..n).map(|j| w[j] * src[j].0).sum::<f32>() / total;
        let mut t2 = 0.0f32;
        for j in 0..n {
            if w[j] > 0.0 {
                let s2 = src[j].1.max(0.0) + tau2.max(1e-6);
                let d = mu0 - src[j].0;
                w[j] *= (-0.5 * d * d / s2).exp() / s2.sqrt();
            }
            t2 += w[j];
        }
        total = t2;
    }
    if !(total > 0.0 && total.is_finite()) {
        // Nobody explains the cell: it keeps the first (own) source's value, so an unseen
        // cell stays at the prior.
        w[..n].fill(0.0);
        w[0] = 1.0;
        total = 1.0;
    }
    for x in w.iter_mut().take(n) {
        *x /= total;
    }
    let mu: f32 = (0..n).map(|j| w[j] * src[j].0).sum();
    let var: f32 = (0..n)
        .map(|j| w[j] * (src[j].1 + (src[j].0 - mu).powi(2)))
        .sum();
    (mu, var)
}

/// Eq. 7 over one tile: `vals` holds `s` sources per cell (cell-major); `cfg.em_iters`
/// rounds of the E-step per cell ([`fuse_cell`]) and the M-step per tile (mixing
/// proportion of a source = its mean responsibility over the cells some source observed,
/// floored at `min_mix` and renormalised). `out` receives `(μ', σ'²)` per cell, `weights`
/// the final per-cell weights (cell-major).
pub fn fuse_tile_em(
    vals: &[(f32, f32)],
    s: usize,
    conf: &[f32],
    cfg: &FusionConfig,
    out: &mut Vec<(f32, f32)>,
    weights: &mut Vec<f32>,
) {
    let cells = vals.len().checked_div(s).unwrap_or(0);
    out.clear();
    out.resize(cells, (0.0, 1.0));
    weights.clear();
    weights.resize(cells * s, 0.0);
    if s == 0 {
        return;
    }
    let mut mix = vec![1.0 / s as f32; s];
    for it in 0..cfg.em_iters.max(1) {
        for c in 0..cells {
            let src = &vals[c * s..(c + 1) * s];
            out[c] = fuse_cell(src, conf, &mix, cfg.tau2, &mut weights[c * s..(c + 1) * s]);
        }
        if it + 1 == cfg.em_iters.max(1) {
            break;
        }
        // M-step.
        let mut acc = vec![0.0f32; s];
        let mut used = 0usize;
        for c in 0..cells {
            if vals[c * s..(c + 1) * s]
                .iter()
                .any(|v| information(v.1) > 0.0)
            {
                used += 1;
                for j in 0..s {
                    acc[j] += weights[c * s + j];
                }
            }
        }
        if used == 0 {
            break;
        }
        let mut sum = 0.0;
        for j in 0..s {
            mix[j] = (acc[j] / used as f32).max(cfg.min_mix);
            sum += mix[j];
        }
        for m in &mut mix {
            *m /= sum;
        }
    }
}
