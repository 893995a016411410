//! Correlative map matching (DESIGN §6.5, the map coupling of paper §V-C): where does a
//! neighbour's map fit into the own map?
//!
//! The neighbour's occupied cells become a point set in its frame ([`occupied_points`],
//! [`occupied_points_of_store`]); a transform `own_from_neighbour` is scored by
//! `Σ exp(−d²/2σ²) / n` with `d` the distance of a transformed point to the nearest own
//! occupied cell (from a [`LikelihoodField`] of the own map).
//!
//! [`match_map`] searches a [`SearchWindow`] of transforms in two stages:
//!
//! 1. **Coarse**: every yaw of a grid of step [`MatchConfig::coarse_yaw_step_rad`] (points
//!    rotated once per yaw) × every translation of a grid of step
//!    [`MatchConfig::coarse_xy_step_m`], with points snapped to cells and scored by a table of
//!    `exp(−d²/2σ²)` per field cell. The grid is searched exactly but not exhaustively:
//!    branch and bound over the translations (Olson 2009, "Real-time correlative scan
//!    matching"; Hess et al. 2016, Cartographer), best-first across all yaws, with max-pooled
//!    tables whose entry at height `h` is the maximum of the score table over the `2^h × 2^h`
//!    translations a node covers — an upper bound of every leaf below it (the tables are
//!    padded by the window's reach so that points a node's lowest translation puts outside
//!    the field still bound it). Leaves come out best first; the first
//!    [`MatchConfig::keep_best`] that are mutually distinct (more than 4 coarse steps or 3 yaw
//!    steps apart) are kept.
//! 2. **Fine**: each kept candidate is refined by hill climbing on the continuous score
//!    (bilinear interpolation of the table) with steps halving from half the coarse steps down
//!    to [`MatchConfig::fine_xy_step_m`] / [`MatchConfig::fine_yaw_step_rad`]. Yaw steps rotate
//!    about the points' centroid (rotating about the neighbour's origin, possibly metres away,
//!    would drag the points sideways and stall the climb), and the climb stays within its
//!    coarse cell and the window.
//!
//! The best refined candidate whose overlap (points in cells the own map knows) reaches
//! [`MatchConfig::min_overlap`] is returned.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use ipc_types::frames::{normalize_angle, Pose2};
use ipc_types::tiles::{TileStore, CELL_M, LOGODDS_OCCUPIED_Q, TILE_CELLS};

use super::field::{floor_fast, LikelihoodField, KNOWN};
use super::OccupancyView;
use crate::mapping::{cell_center, CellRect};
use crate::scratch;

/// Parameters of [`match_map`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchConfig {
    /// Points used at most (600); more are thinned deterministically (every k-th).
    pub max_points: usize,
    /// σ of the score kernel (0.1 m: two cells, wide enough for the coarse 0.1 m grid and
    /// for walls re-rasterised in another frame).
    pub sigma_m: f64,
    /// Translation step of the coarse grid (0.1 m = σ).
    pub coarse_xy_step_m: f64,
    /// Yaw step of the coarse grid (2°: a point 3 m from the neighbour origin moves 0.1 m).
    pub coarse_yaw_step_rad: f64,
    /// Final translation step of the refinement (0.025 m, half a cell).
    pub fine_xy_step_m: f64,
    /// Final yaw step of the refinement (0.5°).
    pub fine_yaw_step_rad: f64,
    /// Distinct coarse candidates refined (4: the refinement can reorder close candidates).
    pub keep_best: usize,
    /// Minimum number of points landing in known own cells for a result (40 ≈ 2 m of wall).
    pub min_overlap: usize,
    /// Safety bound on branch-and-bound node evaluations (2 000 000); when hit, the best
    /// leaves found so far are used.
    pub max_evaluations: usize,
}

impl Default for MatchConfig {
    fn default() -> Self {
        Self {
            max_points: 600,
            sigma_m: 0.1,
            coarse_xy_step_m: 0.1,
            coarse_yaw_step_rad: 2f64.to_radians(),
            fine_xy_step_m: 0.025,
            fine_yaw_step_rad: 0.5f64.to_radians(),
            keep_best: 4,
            min_overlap: 40,
            max_evaluations: 2_000_000,
        }
    }
}

/// The transforms searched: `|t.xy − center.xy| ≤ half_xy_m` per axis and
/// `|t.yaw − center.yaw| ≤ half_yaw_rad` (`≥ π`: every yaw).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchWindow {
    /// Guess of `own_from_neighbour`.
    pub center: Pose2,
    pub half_xy_m: f64,
    pub half_yaw_rad: f64,
}

/// The best transform found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchResult {
    /// `own_from_neighbour`.
    pub transform: Pose2,
    /// `Σ exp(−d²/2σ²) / n_points` over all (thinned) points, in `[0, 1]`.
    pub score: f64,
    /// Points landing in cells the own map knows.
    pub overlap: usize,
    /// Fraction of the overlapping points within 2σ of an own occupied cell.
    pub inlier_fraction: f64,
    /// Score evaluations spent (coarse nodes and refinement steps).
    pub evaluated: usize,
}

/// Deterministic thinning: at most `max` items, evenly spaced.
fn thin<T: Copy>(v: Vec<T>, max: usize) -> Vec<T> {
    let n = v.len();
    if n <= max {
        return v;
    }
    if max == 0 {
        return Vec::new();
    }
    (0..max).map(|k| v[((2 * k + 1) * n) / (2 * max)]).collect()
}

/// Cell centres of the occupied cells (`q ≥ LOGODDS_OCCUPIED_Q`) of `rect` in row-major
/// order, thinned evenly to at most `max_points`.
pub fn occupied_points<V: OccupancyView + ?Sized>(
    view: &V,
    rect: CellRect,
    max_points: usize,
) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    if rect.width() == 0 || rect.height() == 0 {
        return out;
    }
    for gy in rect.min_gy..=rect.max_gy {
        for gx in rect.min_gx..=rect.max_gx {
            if view.cell(gx, gy) >= LOGODDS_OCCUPIED_Q {
                out.push(cell_center(gx, gy));
            }
        }
    }
    thin(out, max_points)
}

/// Cell centres of the occupied cells of a neighbour's tiles (tiles in key order, cells
/// row-major), thinned evenly to at most `max_points`.
pub fn occupied_points_of_store(store: &TileStore, max_points: usize) -> Vec<(f64, f64)> {
    let t = TILE_CELLS as i64;
    let mut out = Vec::new();
    for &(tx, ty) in store.tiles.keys() {
        let Some(cells) = store.view(tx, ty) else {
            continue;
        };
        for (i, &q) in cells.iter().enumerate().take(TILE_CELLS * TILE_CELLS) {
            if q >= LOGODDS_OCCUPIED_Q {
                let (cx, cy) = ((i % TILE_CELLS) as i64, (i / TILE_CELLS) as i64);
                out.push(cell_center(tx as i64 * t + cx, ty as i64 * t + cy));
            }
        }
    }
    thin(out, max_points)
}

/// A branch-and-bound node: translations `[a, a + 2^h) × [b, b + 2^h)` at yaw `yaw`.
#[derive(Debug, Clone, Copy)]
struct Node {
    bound: f32,
    yaw: u32,
    h: u8,
    a: u32,
    b: u32,
}

impl PartialEq for Node {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Node {
    fn cmp(&self, o: &Self) -> Ordering {
        // Highest bound first; ties: leaves first, then by index (deterministic).
        self.bound
            .total_cmp(&o.bound)
            .then_with(|| o.h.cmp(&self.h))
            .then_with(|| o.yaw.cmp(&self.yaw))
            .then_with(|| o.a.cmp(&self.a))
            .then_with(|| o.b.cmp(&self.b))
    }
}

/// Score table and its max-pooled pyramid over the field's cells.
struct Tables {
    /// Zero cells added below and left of the field, so that a point the lowest translation
    /// of a node puts outside the field still bounds the translations that bring it in.
    pad: i64,
    /// Padded dimensions.
    w: i64,
    h: i64,
    /// `levels[h][c]` = max of the score table over `c + (u·s, v·s)`, `0 ≤ u, v < 2^h`.
    levels: Vec<Vec<f32>>,
}

impl Drop for Tables {
    fn drop(&mut self) {
        for level in self.levels.drain(..) {
            scratch::give_words(level);
        }
    }
}

impl Tables {
    /// Tables for translation steps of `step_cells` cells, `height` pooling levels and a
    /// translation range of `reach` cells.
    fn new(
        field: &LikelihoodField,
        sigma: f64,
        step_cells: i64,
        height: usize,
        reach: i64,
    ) -> Self {
        let (fw, fh) = (field.width(), field.height());
        let pad = reach.max(0) as usize;
        let (w, h) = (fw + pad, fh + pad);
        let cap2 = field.cap2();
        let lut: Vec<f32> = (0..=cap2)
            .map(|d2| {
                if d2 == cap2 {
                    0.0
                } else {
                    let d2m = d2 as f64 * CELL_M * CELL_M;
                    (-d2m / (2.0 * sigma * sigma)).exp() as f32
                }
            })
            .collect();
        let mut base = scratch::words(w * h, 0f32);
        for y in 0..fh {
            let row = &mut base[(y + pad) * w + pad..(y + pad) * w + pad + fw];
            for (x, b) in row.iter_mut().enumerate() {
                *b = lut[field.d2_at_index(y * fw + x) as usize];
            }
        }
        let mut levels = vec![base];
        for lvl in 0..height {
            let off = (step_cells << lvl) as usize;
            // Max with the entry `off` further along x (into a new buffer), then along y (in
            // place: ascending rows read every partner row before it is overwritten).
            let prev = &levels[lvl];
            let mut next = scratch::words_with_capacity(prev.len());
            next.extend_from_slice(prev);
            if off < w {
                for (src, dst) in prev.chunks_exact(w).zip(next.chunks_exact_mut(w)) {
                    for ((d, &a), &b) in dst[..w - off].iter_mut().zip(src).zip(&src[off..]) {
                        *d = a.max(b);
                    }
                }
            }
            if off < h {
                for y in 0..h - off {
                    let (head, tail) = next.split_at_mut((y + off) * w);
                    let dst = &mut head[y * w..(y + 1) * w];
                    for (d, &s) in dst.iter_mut().zip(&tail[..w]) {
                        *d = d.max(s);
                    }
                }
            }
            levels.push(next);
        }
        Tables {
            pad: pad as i64,
            w: w as i64,
            h: h as i64,
            levels,
        }
    }

    /// Σ over the points (cells relative to the field's min corner) offset by `(ox, oy)`.
    #[inline]
    fn sum(&self, level: usize, cells: &[(i32, i32)], ox: i64, oy: i64) -> f32 {
        let t = &self.levels[level];
        let mut s = 0.0;
        let (ox, oy) = (ox + self.pad, oy + self.pad);
        for &(cx, cy) in cells {
            let x = cx as i64 + ox;
            let y = cy as i64 + oy;
            if x >= 0 && y >= 0 && x < self.w && y < self.h {
                s += t[(y * self.w + x) as usize];
            }
        }
        s
    }

    /// Bilinear interpolation of the base table at continuous cell coordinates (cell centres
    /// at integers + 0.5 relative to the min corner); 0 outside.
    #[inline]
    fn bilinear(&self, u: f64, v: f64) -> f64 {
        let (u, v) = (u - 0.5 + self.pad as f64, v - 0.5 + self.pad as f64);
        // Far outside any table (absurd but finite coordinates, or NaN): 0, before the
        // integer neighbours below could overflow.
        if !(u.abs() < 1e15 && v.abs() < 1e15) {
            return 0.0;
        }
        let (u0, v0) = (floor_fast(u), floor_fast(v));
        let (fu, fv) = (u - u0, v - v0);
        let (x0, y0) = (u0 as i64, v0 as i64);
        let t = &self.levels[0];
        let at = |x: i64, y: i64| -> f64 {
            if x >= 0 && y >= 0 && x < self.w && y < self.h {
                t[(y * self.w + x) as usize] as f64
            } else {
                0.0
            }
        };
        let a = at(x0, y0) + (at(x0 + 1, y0) - at(x0, y0)) * fu;
        let b = at(x0, y0 + 1) + (at(x0 + 1, y0 + 1) - at(x0, y0 + 1)) * fu;
        a + (b - a) * fv
    }
}

/// Continuous score sum of a transform (bilinear table).
fn score_sum(tables: &Tables, field: &LikelihoodField, points: &[(f64, f64)], t: &Pose2) -> f64 {
    let r = field.rect();
    let (s, c) = t.yaw_rad.sin_cos();
    let (mx, my) = (r.min_gx as f64, r.min_gy as f64);
    points
        .iter()
        .map(|&(px, py)| {
            let x = t.x_m + c * px - s * py;
            let y = t.y_m + s * px + c * py;
            tables.bilinear(x / CELL_M - mx, y / CELL_M - my)
        })
        .sum()
}

/// `t` followed by a rotation by `d` about the own-frame point `c`.
fn rotate_about(t: &Pose2, c: (f64, f64), d: f64) -> Pose2 {
    let (s, co) = d.sin_cos();
    let (x, y) = (t.x_m - c.0, t.y_m - c.1);
    Pose2::new(c.0 + co * x - s * y, c.1 + s * x + co * y, t.yaw_rad + d)
}

/// Hill climbing on the continuous score from `start`, steps halving from `(xy0, yaw0)` to
/// `(xy1, yaw1)`; yaw steps rotate about the points' centroid (`centroid`, neighbour frame),
/// so they do not drag the points sideways. Candidates must satisfy `allowed`. Returns the
/// pose, its score sum and the evaluations spent.
#[allow(clippy::too_many_arguments)]
fn refine(
    tables: &Tables,
    field: &LikelihoodField,
    points: &[(f64, f64)],
    centroid: (f64, f64),
    start: Pose2,
    (xy0, yaw0): (f64, f64),
    (xy1, yaw1): (f64, f64),
    allowed: impl Fn(&Pose2) -> bool,
) -> (Pose2, f64, usize) {
    let mut best = start;
    let mut best_s = score_sum(tables, field, points, &best);
    let mut evals = 1;
    let (mut sxy, mut syaw) = (xy0.max(xy1), yaw0.max(yaw1));
    loop {
        for _ in 0..50 {
            let mut step: Option<(Pose2, f64)> = None;
            let c = best.transform_point(centroid.0, centroid.1);
            for (dx, dy, dt) in [
                (sxy, 0.0, 0.0),
                (-sxy, 0.0, 0.0),
                (0.0, sxy, 0.0),
                (0.0, -sxy, 0.0),
                (0.0, 0.0, syaw),
                (0.0, 0.0, -syaw),
            ] {
                let cand = if dt != 0.0 {
                    rotate_about(&best, c, dt)
                } else {
                    Pose2::new(best.x_m + dx, best.y_m + dy, best.yaw_rad)
                };
                if !allowed(&cand) {
                    continue;
                }
                let s = score_sum(tables, field, points, &cand);
                evals += 1;
                if s > best_s + 1e-9 && step.is_none_or(|(_, bs)| s > bs) {
                    step = Some((cand, s));
                }
            }
            match step {
                Some((p, s)) => {
                    best = p;
                    best_s = s;
                }
                None => break,
            }
        }
        if sxy <= xy1 * 1.0001 && syaw <= yaw1 * 1.0001 {
            break;
        }
        sxy = (sxy * 0.5).max(xy1);
        syaw = (syaw * 0.5).max(yaw1);
    }
    (best, best_s, evals)
}

/// The neighbour's finite points, thinned to at most `max_points` (at least one).
fn usable_points(points: &[(f64, f64)], max_points: usize) -> Vec<(f64, f64)> {
    thin(
        points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect(),
        max_points.max(1),
    )
}

/// Whether the window is searchable: a finite centre, a finite non-negative translation
/// half-width and a non-negative yaw half-width.
fn window_is_valid(window: &SearchWindow) -> bool {
    window.center.is_finite()
        && window.half_xy_m.is_finite()
        && window.half_xy_m >= 0.0
        && !window.half_yaw_rad.is_nan()
        && window.half_yaw_rad >= 0.0
}

/// Whether the window covers every yaw.
fn is_global_yaw(window: &SearchWindow) -> bool {
    window.half_yaw_rad >= std::f64::consts::PI - 1e-9
}

/// The coarse grid of a window: translations `origin + (a, b)·step_m` for `a, b < l`, and
/// the yaw list.
struct CoarseGrid {
    /// Translation step in cells and metres.
    step_cells: i64,
    step_m: f64,
    /// Steps from the window centre to its edge: `l = 2m + 1` translations per axis.
    m: i64,
    l: u32,
    /// Pooling levels: `2^height ≥ l`.
    height: usize,
    yaw_step: f64,
    yaws: Vec<f64>,
    /// Translation of index (0, 0) (= center.xy − m steps).
    origin_x: f64,
    origin_y: f64,
}

impl CoarseGrid {
    fn new(window: &SearchWindow, cfg: &MatchConfig) -> Self {
        let c = window.center;
        let step_cells = ((cfg.coarse_xy_step_m / CELL_M).round() as i64).max(1);
        let step_m = step_cells as f64 * CELL_M;
        // A window of more than 50 m per side is a configuration error; bound the work.
        let m = ((window.half_xy_m.min(50.0) / step_m).ceil() as i64).max(0);
        let l = (2 * m + 1) as u32;
        let height = (32 - (l - 1).leading_zeros()) as usize; // 2^height ≥ l
        let yaw_step = cfg.coarse_yaw_step_rad.max(1e-3);
        CoarseGrid {
            step_cells,
            step_m,
            m,
            l,
            height,
            yaw_step,
            yaws: yaw_list(window, yaw_step),
            origin_x: c.x_m - m as f64 * step_m,
            origin_y: c.y_m - m as f64 * step_m,
        }
    }

    /// The transform of a leaf: yaw index and translation index `(a, b)`.
    fn pose(&self, yaw: u32, a: u32, b: u32) -> Pose2 {
        Pose2::new(
            self.origin_x + a as f64 * self.step_m,
            self.origin_y + b as f64 * self.step_m,
            self.yaws[yaw as usize],
        )
    }

    /// Candidates closer than this are one hypothesis (the refinement of the better one
    /// covers the other).
    fn distinct(&self, p: &Pose2, q: &Pose2) -> bool {
        p.distance_to(q) > 4.0 * self.step_m
            || normalize_angle(p.yaw_rad - q.yaw_rad).abs() > 3.0 * self.yaw_step
    }

    /// Points per yaw, as cells relative to the field's corner `r`, for translation index
    /// (0, 0).
    fn rotated_cells(&self, points: &[(f64, f64)], r: CellRect) -> Vec<Vec<(i32, i32)>> {
        let (origin_x, origin_y) = (self.origin_x, self.origin_y);
        self.yaws
            .iter()
            .map(|&yaw| {
                let (s, co) = yaw.sin_cos();
                points
                    .iter()
                    .map(|&(px, py)| {
                        let x = origin_x + co * px - s * py;
                        let y = origin_y + s * px + co * py;
                        // Saturating: a finite but absurd centre or point (1e30 m) makes
                        // the cell index i64::MAX.
                        let cell = |v: f64, min: i64| {
                            (floor_fast(v / CELL_M) as i64)
                                .saturating_sub(min)
                                .clamp(-(1 << 30), 1 << 30) as i32
                        };
                        (cell(x, r.min_gx), cell(y, r.min_gy))
                    })
                    .collect()
            })
            .collect()
    }
}

/// The coarse yaws of a window: every yaw in steps of at most `yaw_step` for a global window,
/// else `center ± k` steps of at most `yaw_step`.
fn yaw_list(window: &SearchWindow, yaw_step: f64) -> Vec<f64> {
    let c = window.center;
    if is_global_yaw(window) {
        let n = (std::f64::consts::TAU / yaw_step).ceil().max(1.0) as usize;
        (0..n)
            .map(|i| normalize_angle(c.yaw_rad + i as f64 * std::f64::consts::TAU / n as f64))
            .collect()
    } else {
        let k = (window.half_yaw_rad / yaw_step).ceil() as i64;
        let st = if k > 0 {
            window.half_yaw_rad / k as f64
        } else {
            0.0
        };
        (-k..=k)
            .map(|i| normalize_angle(c.yaw_rad + i as f64 * st))
            .collect()
    }
}

/// Branch and bound over the coarse grid, best first across all yaws: the first `keep`
/// mutually distinct leaves (pose, score sum), and the node evaluations spent. Stops early
/// (with the leaves found so far) after `max_evaluations` evaluations.
fn branch_and_bound(
    tables: &Tables,
    rotated: &[Vec<(i32, i32)>],
    grid: &CoarseGrid,
    keep: usize,
    max_evaluations: usize,
) -> (Vec<(Pose2, f32)>, usize) {
    let (height, l, step_cells) = (grid.height, grid.l, grid.step_cells);
    let mut heap = BinaryHeap::new();
    let mut evaluated = 0usize;
    for (yi, cells) in rotated.iter().enumerate() {
        let bound = tables.sum(height, cells, 0, 0);
        evaluated += 1;
        heap.push(Node {
            bound,
            yaw: yi as u32,
            h: height as u8,
            a: 0,
            b: 0,
        });
    }
    let mut leaves: Vec<(Pose2, f32)> = Vec::new();
    while let Some(n) = heap.pop() {
        if n.h == 0 {
            let p = grid.pose(n.yaw, n.a, n.b);
            if leaves.iter().all(|(q, _)| grid.distinct(&p, q)) {
                leaves.push((p, n.bound));
                if leaves.len() >= keep {
                    break;
                }
            }
            continue;
        }
        if evaluated >= max_evaluations {
            break;
        }
        let h = n.h - 1;
        let half = 1u32 << h;
        let cells = &rotated[n.yaw as usize];
        for (da, db) in [(0, 0), (half, 0), (0, half), (half, half)] {
            let (a, b) = (n.a + da, n.b + db);
            if a >= l || b >= l {
                continue;
            }
            let bound = tables.sum(
                h as usize,
                cells,
                a as i64 * step_cells,
                b as i64 * step_cells,
            );
            evaluated += 1;
            heap.push(Node {
                bound,
                yaw: n.yaw,
                h,
                a,
                b,
            });
        }
    }
    (leaves, evaluated)
}

/// One [`match_map`] call: its inputs, the coarse grid and the score tables.
struct Search<'a> {
    own: &'a LikelihoodField,
    points: &'a [(f64, f64)],
    window: &'a SearchWindow,
    cfg: &'a MatchConfig,
    sigma: f64,
    grid: &'a CoarseGrid,
    tables: &'a Tables,
}

impl Search<'_> {
    /// Refines every coarse leaf and returns the best-scoring refined candidate with enough
    /// overlap; adds the refinement's evaluations to `evaluated`.
    fn best_refined(
        &self,
        leaves: Vec<(Pose2, f32)>,
        evaluated: &mut usize,
    ) -> Option<MatchResult> {
        let (own, points, cfg) = (self.own, self.points, self.cfg);
        let npts = points.len() as f64;
        let centroid = (
            points.iter().map(|p| p.0).sum::<f64>() / npts,
            points.iter().map(|p| p.1).sum::<f64>() / npts,
        );
        let mut best: Option<MatchResult> = None;
        for (p, _) in leaves {
            let (t, s, ev) = self.refine_leaf(p, centroid);
            *evaluated += ev;
            let (overlap, inliers) = overlap_stats(own, points, &t, 2.0 * self.sigma);
            if overlap < cfg.min_overlap.max(1) {
                continue;
            }
            let score = (s / npts).clamp(0.0, 1.0);
            if best.as_ref().is_none_or(|b| score > b.score) {
                best = Some(MatchResult {
                    transform: t,
                    score,
                    overlap,
                    inlier_fraction: inliers as f64 / overlap as f64,
                    evaluated: 0,
                });
            }
        }
        best
    }

    /// Hill climbing from a coarse leaf `p`, staying in its coarse cell (its centroid image
    /// within 1.5 steps, yaw within a step) and in the window (by half a step).
    fn refine_leaf(&self, p: Pose2, centroid: (f64, f64)) -> (Pose2, f64, usize) {
        let (window, cfg) = (self.window, self.cfg);
        let (step_m, yaw_step) = (self.grid.step_m, self.grid.yaw_step);
        let c = window.center;
        let global_yaw = is_global_yaw(window);
        let q0 = p.transform_point(centroid.0, centroid.1);
        let allowed = |t: &Pose2| {
            let q = t.transform_point(centroid.0, centroid.1);
            (q.0 - q0.0).hypot(q.1 - q0.1) <= 1.5 * step_m
                && normalize_angle(t.yaw_rad - p.yaw_rad).abs() <= yaw_step
                && (t.x_m - c.x_m).abs() <= window.half_xy_m + 0.5 * step_m
                && (t.y_m - c.y_m).abs() <= window.half_xy_m + 0.5 * step_m
                && (global_yaw
                    || normalize_angle(t.yaw_rad - c.yaw_rad).abs()
                        <= window.half_yaw_rad + 0.5 * yaw_step)
        };
        refine(
            self.tables,
            self.own,
            self.points,
            centroid,
            p,
            (step_m * 0.5, yaw_step * 0.5),
            (
                cfg.fine_xy_step_m.max(1e-3),
                cfg.fine_yaw_step_rad.max(1e-4),
            ),
            allowed,
        )
    }
}

/// Matches a neighbour's points (its frame) against the own likelihood field within a
/// window (see the module docs). `None` for empty input, a degenerate window, or when no
/// candidate overlaps the own known cells with at least `min_overlap` points.
pub fn match_map(
    own: &LikelihoodField,
    points: &[(f64, f64)],
    window: &SearchWindow,
    cfg: &MatchConfig,
) -> Option<MatchResult> {
    let points = usable_points(points, cfg.max_points);
    if points.is_empty() || own.width() == 0 || own.height() == 0 || !window_is_valid(window) {
        return None;
    }
    let sigma = cfg.sigma_m.max(0.01);
    let grid = CoarseGrid::new(window, cfg);
    let tables = Tables::new(
        own,
        sigma,
        grid.step_cells,
        grid.height,
        2 * grid.m * grid.step_cells,
    );
    let rotated = grid.rotated_cells(&points, own.rect());
    let (leaves, mut evaluated) = branch_and_bound(
        &tables,
        &rotated,
        &grid,
        cfg.keep_best.max(1),
        cfg.max_evaluations,
    );
    let search = Search {
        own,
        points: &points,
        window,
        cfg,
        sigma,
        grid: &grid,
        tables: &tables,
    };
    let best = search.best_refined(leaves, &mut evaluated);
    best.map(|b| MatchResult { evaluated, ..b })
}

/// Points landing in known own cells, and how many of those lie within `inlier_m` of an
/// own occupied cell.
fn overlap_stats(
    field: &LikelihoodField,
    points: &[(f64, f64)],
    t: &Pose2,
    inlier_m: f64,
) -> (usize, usize) {
    let (mut overlap, mut inliers) = (0, 0);
    let lim2 = (inlier_m / CELL_M).powi(2);
    let t = t.point_transform();
    for &(px, py) in points {
        let (x, y) = t.apply(px, py);
        if let Some(i) = field.index_of(x, y) {
            if field.flags_at_index(i) & KNOWN != 0 {
                overlap += 1;
                if (field.d2_at_index(i) as f64) <= lim2 && field.d2_at_index(i) < field.cap2() {
                    inliers += 1;
                }
            }
        }
    }
    (overlap, inliers)
}

#[cfg(test)]
mod tests;
