//! Step 7 of Algorithm 2 and the goal choice: the reachable predicted-free cells split into
//! block-aligned regions with goals ([`find_regions`]), and the region of maximal
//! gain − travel − overlap ([`choose_region`]).

use ipc_types::tiles::CELL_M;

use super::geometry::dist;
use super::nearest::NearestIndex;
use super::prediction::{Win, OBSERVED_FREE, OBSERVED_OCC, PREDICTED_FREE};
use super::{finite_or, HullConfig};
use crate::exploration::N8;
use crate::mapping::cell_center;
use crate::scratch;

/// An unexplored predicted-free region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    /// Mean of the region's cell centres (m).
    pub centroid: (f64, f64),
    /// Number of predicted-free cells.
    pub cells: usize,
    /// Centre of the goal cell (m): the reachable observed-free cell 8-adjacent to the region
    /// nearest its centroid, preferring cells with `goal_clearance_m`; if no observed cell
    /// touches the region, the nearest such cell bordering any predicted-free space; if there
    /// is none at all, the region's own cell nearest its centroid.
    pub goal: (f64, f64),
    /// Index of the `region_cell_m` block holding the region (`floor(g / block_cells)`):
    /// stable while the window moves, usable for hysteresis.
    pub block: (i64, i64),
}

impl Region {
    /// Predicted-free area (m²).
    pub fn area_m2(&self) -> f64 {
        self.cells as f64 * CELL_M * CELL_M
    }
}

/// Weights of [`choose_region`]: utility = `gain_weight·gain − cost_weight·travel −
/// overlap_weight·overlap`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Utility {
    /// Per unit of the caller's gain. Default 3 (gain in m² of unknown area: a full 1 m block
    /// is worth 3 m of travel, the rrt_exploration ratio).
    pub gain_weight: f64,
    /// Per metre of travel. Default 1.
    pub cost_weight: f64,
    /// Per unit of overlap (0..1 per neighbour goal). Default 5: a region a neighbour already
    /// heads for is worth less than any free one nearby.
    pub overlap_weight: f64,
    /// Neighbour goals closer than this overlap a region (m). Default 1.5 (1.5 blocks).
    pub overlap_radius_m: f64,
}

impl Default for Utility {
    fn default() -> Self {
        Self {
            gain_weight: 3.0,
            cost_weight: 1.0,
            overlap_weight: 5.0,
            overlap_radius_m: 1.5,
        }
    }
}

/// Picks the region of maximal utility (ties: lowest index). `gains[i]` is supplied by the
/// caller (GP variance sum or unknown area); `travel_m[i] == None` marks an unreachable
/// region (skipped); regions with a missing or non-finite gain or travel are skipped too.
/// A region's overlap sums over the neighbour goals `max(0, 1 − d/r)` with `d` the distance
/// from the goal to the nearer of the region's centroid and goal, `r = overlap_radius_m`.
pub fn choose_region(
    regions: &[Region],
    gains: &[f64],
    travel_m: &[Option<f64>],
    neighbour_goals: &[(f64, f64)],
    u: &Utility,
) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, reg) in regions.iter().enumerate() {
        let (Some(&gain), Some(&Some(travel))) = (gains.get(i), travel_m.get(i)) else {
            continue;
        };
        let Some((_, util)) = region_utility(reg, gain, travel, neighbour_goals, u) else {
            continue;
        };
        if best.is_none_or(|(_, b)| util > b) {
            best = Some((i, util));
        }
    }
    best.map(|(i, _)| i)
}

/// `(overlap, utility)` of one region (see [`choose_region`]); `None` when gain, travel or
/// the utility is not finite.
pub fn region_utility(
    reg: &Region,
    gain: f64,
    travel: f64,
    neighbour_goals: &[(f64, f64)],
    u: &Utility,
) -> Option<(f64, f64)> {
    if !gain.is_finite() || !travel.is_finite() {
        return None;
    }
    let r = u.overlap_radius_m;
    let mut overlap = 0.0;
    if r.is_finite() && r > 0.0 {
        for &g in neighbour_goals {
            let d = dist(reg.centroid, g).min(dist(reg.goal, g));
            if d.is_finite() {
                overlap += (1.0 - d / r).max(0.0);
            }
        }
    }
    let util = u.gain_weight * gain - u.cost_weight * travel - u.overlap_weight * overlap;
    util.is_finite().then_some((overlap, util))
}

/// Bucket side of the index of all goal candidates (m): about a region block.
const NEAREST_BUCKET_M: f64 = 1.0;

/// The cells within a goal's clearance radius, as offsets.
struct Clearance {
    offsets: Vec<(i64, i64)>,
}

impl Clearance {
    /// Offsets of the cells nearer than `clearance_m` (clamped to 0..2 m).
    fn new(clearance_m: f64) -> Self {
        let clearance = clearance_m.clamp(0.0, 2.0);
        let rc = (clearance / CELL_M).ceil() as i64;
        let offsets = (-rc..=rc)
            .flat_map(|dy| (-rc..=rc).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| (((dx * dx + dy * dy) as f64).sqrt() * CELL_M) < clearance)
            .collect();
        Clearance { offsets }
    }

    /// No observed-occupied cell within the clearance of cell `i`.
    fn is_clear(&self, win: &Win, class: &[u8], i: usize) -> bool {
        let (gx, gy) = win.cell(i);
        self.offsets.iter().all(|&(dx, dy)| {
            win.idx(gx + dx, gy + dy)
                .is_none_or(|j| class[j] != OBSERVED_OCC)
        })
    }
}

/// Goal candidates: reachable observed-free cells bordering predicted-free space, as a
/// per-cell mark and a list (cell, clear) in cell order.
fn goal_candidates(
    win: &Win,
    class: &[u8],
    reach: &[bool],
    is_clear: &dyn Fn(usize) -> bool,
) -> (Vec<bool>, Vec<(usize, bool)>) {
    let n = class.len();
    let mut is_candidate = scratch::BOOL.filled(n, false);
    let mut candidates: Vec<(usize, bool)> = Vec::new();
    for i in 0..n {
        if class[i] != OBSERVED_FREE || !reach[i] {
            continue;
        }
        if win
            .n8(i)
            .into_iter()
            .flatten()
            .any(|j| class[j] == PREDICTED_FREE)
        {
            is_candidate[i] = true;
            candidates.push((i, is_clear(i)));
        }
    }
    (is_candidate, candidates)
}

/// The fallback over all candidates, from a bucket grid (same answer as the scan).
fn candidate_index(win: &Win, candidates: &[(usize, bool)]) -> NearestIndex {
    NearestIndex::new(
        candidates
            .iter()
            .map(|&(i, _)| {
                let (gx, gy) = win.cell(i);
                cell_center(gx, gy)
            })
            .collect(),
        candidates.iter().map(|&(_, clear)| clear).collect(),
        NEAREST_BUCKET_M,
    )
}

/// Step 7: block-wise connected components of the (reachable) predicted-free cells.
pub(super) fn find_regions(
    win: &Win,
    class: &[u8],
    reach: &[bool],
    cfg: &HullConfig,
) -> Vec<Region> {
    let dflt = HullConfig::default();
    let n = class.len();
    if n >= u32::MAX as usize {
        // Seeds are stamped as u32; no window comes near (Dijkstra refuses it first).
        return Vec::new();
    }
    let block = (finite_or(cfg.region_cell_m, dflt.region_cell_m) / CELL_M)
        .round()
        .clamp(1.0, 1e6) as i64;
    let min_cells = cfg.min_region_cells.max(1);
    let clear = Clearance::new(finite_or(cfg.goal_clearance_m, dflt.goal_clearance_m));
    let is_clear = |i: usize| clear.is_clear(win, class, i);
    let (is_candidate, candidates) = goal_candidates(win, class, reach, &is_clear);
    let all = candidate_index(win, &candidates);
    let nearest_of_all = |c: (f64, f64)| -> Option<usize> {
        all.nearest(c, true)
            .or_else(|| all.nearest(c, false))
            .map(|pos| candidates[pos].0)
    };
    let nearest = |set: &[(usize, bool)], c: (f64, f64)| -> Option<usize> {
        let pick = |need_clear: bool| {
            let mut best: Option<(f64, usize)> = None;
            for &(i, clear) in set {
                if need_clear && !clear {
                    continue;
                }
                let (gx, gy) = win.cell(i);
                let d = dist(cell_center(gx, gy), c);
                if best.is_none_or(|(b, _)| d < b) {
                    best = Some((d, i));
                }
            }
            best.map(|(_, i)| i)
        };
        pick(true).or_else(|| pick(false))
    };

    let mut seen = scratch::BOOL.filled(n, false);
    // Region seeds are cell indices of the window (below `u32::MAX` cells).
    let mut stamp = scratch::words(n, u32::MAX);
    let mut out = Vec::new();
    let mut stack = Vec::new();
    let mut cells = Vec::new();
    let mut adjacent: Vec<(usize, bool)> = Vec::new();
    for s in 0..n {
        if class[s] != PREDICTED_FREE || seen[s] {
            continue;
        }
        let (sx, sy) = win.cell(s);
        let blk = (sx.div_euclid(block), sy.div_euclid(block));
        seen[s] = true;
        stack.push(s);
        cells.clear();
        adjacent.clear();
        while let Some(i) = stack.pop() {
            cells.push(i);
            let (gx, gy) = win.cell(i);
            for ((dx, dy), j) in N8.into_iter().zip(win.n8(i)) {
                let Some(j) = j else {
                    continue;
                };
                if is_candidate[j] && stamp[j] != s as u32 {
                    stamp[j] = s as u32;
                    adjacent.push((j, false));
                }
                let four = dx == 0 || dy == 0;
                if four
                    && class[j] == PREDICTED_FREE
                    && !seen[j]
                    && ((gx + dx).div_euclid(block), (gy + dy).div_euclid(block)) == blk
                {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        if cells.len() < min_cells {
            continue;
        }
        let k = cells.len() as f64;
        let centroid = cells.iter().fold((0.0, 0.0), |acc, &i| {
            let (gx, gy) = win.cell(i);
            let c = cell_center(gx, gy);
            (acc.0 + c.0 / k, acc.1 + c.1 / k)
        });
        for a in adjacent.iter_mut() {
            a.1 = is_clear(a.0);
        }
        adjacent.sort_unstable();
        let goal_idx = nearest(&adjacent, centroid)
            .or_else(|| nearest_of_all(centroid))
            .unwrap_or_else(|| {
                let own: Vec<(usize, bool)> = cells.iter().map(|&i| (i, true)).collect();
                nearest(&own, centroid).unwrap_or(cells[0])
            });
        let (gx, gy) = win.cell(goal_idx);
        out.push(Region {
            centroid,
            cells: cells.len(),
            goal: cell_center(gx, gy),
            block: blk,
        });
    }
    scratch::BOOL.give(is_candidate);
    scratch::BOOL.give(seen);
    scratch::give_words(stamp);
    out
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{rect, Grid, FREE, OCC};
    use super::super::{debug_rgb, predict};
    use super::*;
    use crate::localization::OccupancyView;
    use crate::mapping::CellRect;

    fn region_at(x: f64, y: f64) -> Region {
        Region {
            centroid: (x, y),
            cells: 400,
            goal: (x - 0.5, y),
            block: (0, 0),
        }
    }

    #[test]
    fn choose_region_spreads_two_robots() {
        let regions = [region_at(0.0, 0.0), region_at(4.0, 0.0)];
        let gains = [1.0, 1.0];
        let u = Utility::default();
        let travel = |from: (f64, f64)| -> Vec<Option<f64>> {
            regions.iter().map(|r| Some(dist(from, r.goal))).collect()
        };
        let a = (-1.5, 0.0);
        let b = (1.0, 0.0);
        // Alone, both prefer region 0 (nearer).
        assert_eq!(
            choose_region(&regions, &gains, &travel(a), &[], &u),
            Some(0)
        );
        assert_eq!(
            choose_region(&regions, &gains, &travel(b), &[], &u),
            Some(0)
        );
        // A announces its goal first; B, seeing it, takes the other region; A, seeing B's
        // goal, keeps its own.
        let ga = regions[0].goal;
        let pb = choose_region(&regions, &gains, &travel(b), &[ga], &u).unwrap();
        assert_eq!(pb, 1);
        let gb = regions[pb].goal;
        let pa = choose_region(&regions, &gains, &travel(a), &[gb], &u).unwrap();
        assert_eq!(pa, 0);
        assert_ne!(pa, pb);
        // Unreachable / non-finite entries are skipped; nothing usable → None.
        assert_eq!(
            choose_region(&regions, &gains, &[None, Some(9.0)], &[], &u),
            Some(1)
        );
        assert_eq!(
            choose_region(&regions, &[f64::NAN, 1.0], &[Some(1.0), None], &[], &u),
            None
        );
        assert_eq!(choose_region(&regions, &gains, &[], &[], &u), None);
        // Gain matters: a much bigger gain outweighs a longer trip.
        assert_eq!(
            choose_region(&regions, &[1.0, 10.0], &travel(a), &[], &u),
            Some(1)
        );
    }

    /// The bookstore's full layout seen by 360° / 5 m ray casts from a few poses: ragged
    /// observation edges, occlusion shadows, many contour cells and lines.
    fn raycast_bookstore() -> (Grid, CellRect) {
        let win = rect(0, 0, 399, 299);
        let solid = |gx: i64, gy: i64| {
            let rows = [50, 100, 150, 200, 250];
            gx <= 0
                || gx >= 399
                || gy <= 0
                || gy >= 299
                || (rows.iter().any(|&r| (r..r + 4).contains(&gy))
                    && ((40..=160).contains(&gx) || (240..=360).contains(&gx)))
        };
        let mut g = Grid::new(win);
        for &(ox, oy) in &[
            (5.0, 3.7),
            (9.0, 6.2),
            (14.0, 3.7),
            (1.0, 1.2),
            (18.5, 13.8),
        ] {
            for k in 0..1440 {
                let a = k as f64 * std::f64::consts::TAU / 1440.0;
                let (dx, dy) = (a.cos(), a.sin());
                let mut t = 0.0;
                while t < 5.0 {
                    let (gx, gy) = (
                        ((ox + t * dx) / CELL_M).floor() as i64,
                        ((oy + t * dy) / CELL_M).floor() as i64,
                    );
                    if solid(gx, gy) {
                        g.set(gx, gy, OCC);
                        break;
                    }
                    if g.cell(gx, gy) != OCC {
                        g.set(gx, gy, FREE);
                    }
                    t += 0.5 * CELL_M;
                }
            }
        }
        (g, win)
    }

    #[test]
    fn raycast_bookstore_regions_have_reachable_goals() {
        let (g, win) = raycast_bookstore();
        let pred = predict(&g, win, (14.0, 3.7), &HullConfig::default());
        assert!(!pred.lines.is_empty() && !pred.regions.is_empty());
        // `HULL_DUMP_PPM=/tmp/x.ppm` writes the debug image (binary PPM) for a look.
        if let Ok(path) = std::env::var("HULL_DUMP_PPM") {
            let (w, h, rgb) = debug_rgb(&pred, &g, pred.regions.first().map(|r| r.goal));
            let mut f = format!("P6\n{w} {h}\n255\n").into_bytes();
            f.extend_from_slice(&rgb);
            std::fs::write(path, f).unwrap();
        }
        // Every region goal is a reachable observed-free cell.
        for r in &pred.regions {
            let gx = (r.goal.0 / CELL_M).floor() as i64;
            let gy = (r.goal.1 / CELL_M).floor() as i64;
            assert_eq!(pred.class(gx, gy), OBSERVED_FREE, "{r:?}");
        }
    }
}
