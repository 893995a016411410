//! Dijkstra distance field over a [`Costmap`].
//!
//! 8-connected; an edge costs its length in cells (1 or √2) times the mean of the two cells'
//! costs (quantised to 1/16 of a free cell). Diagonal moves may not cut a lethal corner.
//! Neighbours are visited in a fixed order and buckets are FIFO, so ties always break the
//! same way and runs are deterministic.

use super::costmap::{CellClass, Costmap};
use crate::scratch;

/// No parent / not reached.
const NONE: u8 = u8::MAX;

/// Result of a search: distances (in cost-weighted cells) and parents over the costmap,
/// kept on the search's padded grid (no copy into the costmap's layout: the distances read
/// the same, [`Padded::distance`], and the copy doubled the search's peak memory).
#[derive(Debug, Clone)]
pub struct DistanceField {
    rect: crate::mapping::CellRect,
    width: usize,
    grid: Padded,
    start: (i64, i64),
    requested_start: (i64, i64),
}

impl DistanceField {
    /// The cell the search started from (the robot cell, or the recovered cell near it).
    pub fn start(&self) -> (i64, i64) {
        self.start
    }

    /// Whether the start had to be moved off a lethal cell.
    pub fn start_recovered(&self) -> bool {
        self.start != self.requested_start
    }

    fn index(&self, gx: i64, gy: i64) -> Option<usize> {
        self.rect.contains(gx, gy).then(|| {
            ((gy - self.rect.min_gy) as usize) * self.width + (gx - self.rect.min_gx) as usize
        })
    }

    /// Cost-weighted path distance to a cell in cells (`None` if unreachable).
    pub fn distance(&self, gx: i64, gy: i64) -> Option<f32> {
        self.grid.distance(self.index(gx, gy)?)
    }

    /// Whether a cell was reached.
    pub fn reachable(&self, gx: i64, gy: i64) -> bool {
        self.distance(gx, gy).is_some()
    }

    /// The path from the start to a goal cell (both included), `None` if unreachable.
    pub fn path_to(&self, gx: i64, gy: i64) -> Option<Vec<(i64, i64)>> {
        let i = self.index(gx, gy)?;
        self.grid.distance(i)?;
        let pw = self.grid.w + 2;
        let mut p = self.grid.at(i);
        let mut out = Vec::new();
        // A parent chain is acyclic by construction; the bound is belt and braces.
        for _ in 0..self.grid.dist.len() {
            out.push((
                self.rect.min_gx + (p % pw) as i64 - 1,
                self.rect.min_gy + (p / pw) as i64 - 1,
            ));
            let Some(&off) = self
                .grid
                .parent
                .get(p)
                .and_then(|&k| self.grid.moves.get(k as usize))
            else {
                out.reverse();
                return Some(out);
            };
            // The parent is the cell the move came from: one step back along it.
            p = p.wrapping_add_signed(-off);
        }
        None
    }
}

/// Runs Dijkstra from `start`. If the start cell is lethal (the robot stands inside the
/// inflation of a wall) the search starts from the nearest non-lethal cell within
/// `recovery_radius_cells` that a 4-connected walk through non-occupied cells reaches (never
/// one behind a wall; ties by lower (y, x)); `None` if there is none or the
/// costmap is empty.
pub fn dijkstra(
    cm: &Costmap,
    start: (i64, i64),
    recovery_radius_cells: i64,
) -> Option<DistanceField> {
    let (s, si) = search_start(cm, start, recovery_radius_cells)?;
    Some(DistanceField {
        rect: cm.rect(),
        width: cm.width(),
        grid: search(cm, si, &[], true),
        start: s,
        requested_start: start,
    })
}

/// The distances from `start` to each of `targets` (cells; `None` unreachable or outside),
/// exactly as [`dijkstra`] gives them, with the search stopped once every target is
/// settled: a teammate's bid needs only the distances to the candidates, most of which lie
/// nearer than the far end of the map. `None` as [`dijkstra`].
pub fn distances_to(
    cm: &Costmap,
    start: (i64, i64),
    recovery_radius_cells: i64,
    targets: &[(i64, i64)],
) -> Option<Vec<Option<f32>>> {
    let (_, si) = search_start(cm, start, recovery_radius_cells)?;
    let idx: Vec<Option<usize>> = targets.iter().map(|&(x, y)| cm.index(x, y)).collect();
    let wanted: Vec<usize> = idx.iter().flatten().copied().collect();
    if wanted.is_empty() {
        return Some(vec![None; targets.len()]);
    }
    let found = search(cm, si, &wanted, false);
    Some(
        idx.iter()
            .map(|i| i.and_then(|i| found.distance(i)))
            .collect(),
    )
}

/// The cell a search starts from and its index: `start`, or the nearest non-lethal cell
/// when it is lethal ([`dijkstra`]); `None` for an empty costmap, one too large for the
/// padded grid's `u32` indices, or no start.
fn search_start(cm: &Costmap, start: (i64, i64), radius: i64) -> Option<((i64, i64), usize)> {
    let n = cm.width() * cm.height();
    // The search pads the grid by one cell on every side.
    if n == 0 || (cm.width() + 2) * (cm.height() + 2) >= u32::MAX as usize {
        return None;
    }
    let s = if cm.is_lethal(start.0, start.1) {
        nearest_free(cm, start, radius)?
    } else {
        start
    };
    Some((s, cm.index(s.0, s.1)?))
}

/// A search's result on the padded grid.
#[derive(Debug, Clone)]
struct Padded {
    /// Width of the costmap (the padded grid is two wider and two taller).
    w: usize,
    dist: Vec<u32>,
    /// Per cell, the move that reached it (an index into `moves`; [`NONE`] for the start
    /// and unreached cells). Empty when the search kept no parents ([`distances_to`]).
    /// One byte instead of a 4-byte parent index: 2.4 MB less per field on a 45 m window.
    parent: Vec<u8>,
    /// The search's moves as offsets on the padded grid.
    moves: [isize; 8],
}

impl Drop for Padded {
    fn drop(&mut self) {
        scratch::give_words(std::mem::take(&mut self.dist));
        scratch::BYTES.give(std::mem::take(&mut self.parent));
    }
}

impl Padded {
    fn at(&self, i: usize) -> usize {
        (i / self.w + 1) * (self.w + 2) + i % self.w + 1
    }

    /// Distance (cells) to costmap cell `i`, `None` unreached.
    fn distance(&self, i: usize) -> Option<f32> {
        let d = self.dist[self.at(i)];
        (d != u32::MAX).then(|| d as f32 / SCALE)
    }
}

/// Edge costs are quantised to 1/`SCALE` of a free cell.
const SCALE: f32 = 16.0;
/// An impassable cell in the quantised grid.
const LETHAL_Q: u32 = u32::MAX;

/// Dial's algorithm from cell `si`: the quantised distances (1/[`SCALE`] cells, `u32::MAX`
/// unreached) and parents of every cell, on the padded grid ([`Padded::at`] maps a costmap
/// index into it). Edge costs are quantised to 1/[`SCALE`] of a free cell and kept in a
/// circular array of buckets indexed by distance; every edge weighs at least one unit, so a
/// bucket never receives items while it is being processed. Several times faster than a
/// binary heap on these maps, and just as deterministic (fixed neighbour order, FIFO
/// buckets). The grid is padded with one lethal cell on every side, so a neighbour needs
/// no bounds check. With `targets` (costmap indices) non-empty, the search stops once all
/// of them are settled; the other cells' distances are then upper bounds or unreached.
/// Without `parents` no path can be read back (only distances are wanted).
fn search(cm: &Costmap, si: usize, targets: &[usize], parents: bool) -> Padded {
    let (w, h) = (cm.width(), cm.height());
    let pw = w + 2;
    let pad = |i: usize| (i / w + 1) * pw + i % w + 1;
    // Half of each cell's cost in 1/SCALE units; an edge weighs the sum of its two cells'
    // halves (× √2 ≈ 181/128 on diagonals).
    let mut qc = scratch::words(pw * (h + 2), LETHAL_Q);
    let mut max_q = 1;
    for i in 0..w * h {
        let c = cm.cost_at(i);
        if c.is_finite() {
            let q = ((c.min(1e4) * SCALE * 0.5).round() as u32).max(1);
            max_q = max_q.max(q);
            qc[pad(i)] = q;
        }
    }
    let buckets_n = (((2 * max_q as usize) * 181) >> 7) + 2;
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); buckets_n];
    let mut dist = scratch::words(qc.len(), u32::MAX);
    let mut parent = scratch::BYTES.filled(if parents { qc.len() } else { 0 }, NONE);
    let ps = pad(si);
    let mut is_target = scratch::BOOL.filled(if targets.is_empty() { 0 } else { qc.len() }, false);
    let mut remaining = 0usize;
    for &t in targets {
        let t = pad(t);
        if !is_target[t] {
            is_target[t] = true;
            remaining += 1;
        }
    }
    let mut queued = 1usize;
    dist[ps] = 0;
    buckets[0].push(ps as u32);
    let row = pw as isize;
    // (offset, diagonal's two side offsets or 0 for a straight move), in a fixed order.
    let nb: [(isize, isize, isize); 8] = [
        (1, 0, 0),
        (-1, 0, 0),
        (row, 0, 0),
        (-row, 0, 0),
        (row + 1, 1, row),
        (row - 1, -1, row),
        (1 - row, 1, -row),
        (-1 - row, -1, -row),
    ];
    let (mut cur, mut b) = (0u32, 0usize);
    while queued > 0 {
        let items = std::mem::take(&mut buckets[b]);
        queued -= items.len();
        for &iu in &items {
            let i = iu as usize;
            if dist[i] != cur {
                continue; // stale entry: reached more cheaply already
            }
            if remaining > 0 && is_target[i] {
                // Settled: a bucket is processed in increasing distance, so this is final.
                is_target[i] = false;
                remaining -= 1;
                if remaining == 0 {
                    queued = 0;
                    break;
                }
            }
            let qi = qc[i];
            for (k, &(off, sa, sb)) in nb.iter().enumerate() {
                let j = i.wrapping_add_signed(off);
                let qj = qc[j];
                if qj == LETHAL_Q {
                    continue;
                }
                let step = if sa != 0 {
                    if qc[i.wrapping_add_signed(sa)] == LETHAL_Q
                        || qc[i.wrapping_add_signed(sb)] == LETHAL_Q
                    {
                        continue;
                    }
                    (((qi as u64 + qj as u64) * 181) >> 7) as u32
                } else {
                    qi + qj
                };
                let nd = cur.saturating_add(step.max(1));
                if nd < dist[j] {
                    dist[j] = nd;
                    if parents {
                        parent[j] = k as u8;
                    }
                    // nd − cur < buckets_n: the bucket is b + (nd − cur), wrapped once.
                    let mut k = b + (nd - cur) as usize;
                    if k >= buckets_n {
                        k -= buckets_n;
                    }
                    buckets[k].push(j as u32);
                    queued += 1;
                }
            }
        }
        // Give the allocation back to the bucket for reuse.
        let mut items = items;
        items.clear();
        if buckets[b].is_empty() {
            buckets[b] = items;
        }
        cur += 1;
        b = if b + 1 == buckets_n { 0 } else { b + 1 };
    }
    scratch::give_words(qc);
    scratch::BOOL.give(is_target);
    let moves = nb.map(|(off, _, _)| off);
    Padded {
        w,
        dist,
        parent,
        moves,
    }
}

/// Nearest non-lethal cell to `c` within `radius` cells (Euclidean; ties in row-major order).
fn nearest_free(cm: &Costmap, c: (i64, i64), radius: i64) -> Option<(i64, i64)> {
    // Flood (4-connected) through cells that are not occupied, within the radius: the
    // nearest free cell on the other side of a thin wall is not where the robot is, and a
    // path from there leads the robot straight into the wall.
    let inside = |p: (i64, i64)| {
        let (dx, dy) = (p.0 - c.0, p.1 - c.1);
        dx * dx + dy * dy <= radius * radius && cm.index(p.0, p.1).is_some()
    };
    let mut seen = std::collections::HashSet::from([c]);
    let mut queue = std::collections::VecDeque::from([c]);
    let mut best: Option<(i64, (i64, i64))> = None;
    while let Some(p) = queue.pop_front() {
        let d2 = (p.0 - c.0).pow(2) + (p.1 - c.1).pow(2);
        if !cm.is_lethal(p.0, p.1) {
            if best.is_none_or(|(bd, bp)| (d2, p.1, p.0) < (bd, bp.1, bp.0)) {
                best = Some((d2, p));
            }
            continue;
        }
        for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let q = (p.0 + dx, p.1 + dy);
            if inside(q) && cm.class(q.0, q.1) != CellClass::Occupied && seen.insert(q) {
                queue.push_back(q);
            }
        }
    }
    best.map(|(_, p)| p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::CellRect;
    use crate::planning::costmap::{CostmapConfig, LETHAL};

    /// Costmap from ASCII rows (top row = highest y): '#' occupied, '.' free, '?' unknown.
    /// No inflation (zero radius) so distances are easy to reason about.
    fn grid(rows: &[&str], unknown_cost: f64) -> Costmap {
        let h = rows.len() as i64;
        let w = rows[0].len() as i64;
        let rect = CellRect {
            min_gx: 0,
            min_gy: 0,
            max_gx: w - 1,
            max_gy: h - 1,
        };
        let cfg = CostmapConfig {
            robot_radius_m: 0.0,
            lethal_margin_m: 0.0,
            soft_radius_m: 0.0,
            soft_max_cost: 0.0,
            unknown_cost,
            margin_cells: 0,
            unknown_reach_m: f64::INFINITY,
        };
        let rows: Vec<Vec<u8>> = rows.iter().map(|r| r.bytes().collect()).collect();
        Costmap::build(
            rect,
            &cfg,
            |x, y| match rows[(h - 1 - y) as usize][x as usize] {
                b'#' => 100,
                b'.' => -50,
                _ => 0,
            },
            &[],
        )
    }

    #[test]
    fn straight_and_diagonal_lengths() {
        let cm = grid(&[".....", ".....", "....."], 4.0);
        let df = dijkstra(&cm, (0, 0), 0).unwrap();
        assert_eq!(df.distance(4, 0), Some(4.0));
        // Edge costs are quantised to 1/16 of a cell.
        assert!((df.distance(2, 2).unwrap() - 2.0 * std::f32::consts::SQRT_2).abs() < 2.0 / 16.0);
        let p = df.path_to(4, 2).unwrap();
        assert_eq!(p.first(), Some(&(0, 0)));
        assert_eq!(p.last(), Some(&(4, 2)));
        assert_eq!(p.len(), 5);
    }

    #[test]
    fn walls_respected_and_unreachable() {
        let cm = grid(&["..#..", "..#..", "..#..", "....."], 4.0);
        // Start top-left (0,3), goal top-right (4,3): must go round the wall's bottom end.
        let df = dijkstra(&cm, (0, 3), 0).unwrap();
        let p = df.path_to(4, 3).unwrap();
        assert!(p.iter().all(|&(x, y)| cm.cost(x, y) != LETHAL));
        assert!(p.iter().any(|&(_, y)| y == 0));
        let closed = grid(&["..#..", "..#..", "..#.."], 4.0);
        let df = dijkstra(&closed, (0, 2), 0).unwrap();
        assert!(df.path_to(4, 2).is_none());
        assert!(df.distance(4, 0).is_none());
        assert!(df.path_to(2, 1).is_none(), "lethal goal");
        assert!(df.path_to(100, 100).is_none(), "outside");
    }

    #[test]
    fn no_corner_cutting() {
        let cm = grid(&[".#", "#."], 1.0);
        let df = dijkstra(&cm, (0, 1), 0).unwrap();
        assert!(df.path_to(1, 0).is_none());
    }

    #[test]
    fn unknown_allowed_at_cost() {
        let cm = grid(&["?????", "....."], 4.0);
        let df = dijkstra(&cm, (0, 0), 0).unwrap();
        // Through free cells: 4. Unknown cell directly above: entering costs 0.5·(1+4).
        assert_eq!(df.distance(4, 0), Some(4.0));
        assert_eq!(df.distance(0, 1), Some(2.5));
        assert!(df.path_to(4, 1).is_some());
    }

    #[test]
    fn start_in_inflation_recovers() {
        let rect = CellRect {
            min_gx: 0,
            min_gy: 0,
            max_gx: 19,
            max_gy: 19,
        };
        // Wall along x = 0..19 at y = 10; robot at (10, 12): within 0.155 m (3 cells).
        let cm = Costmap::build(
            rect,
            &CostmapConfig::default(),
            |_, y| if y == 10 { 60 } else { -60 },
            &[],
        );
        assert!(cm.is_lethal(10, 12));
        let df = dijkstra(&cm, (10, 12), 5).unwrap();
        assert!(df.start_recovered());
        assert_eq!(df.start(), (10, 14));
        assert!(df.path_to(10, 18).is_some());
        assert!(df.path_to(10, 5).is_none(), "wall blocks the other side");
        assert!(dijkstra(&cm, (10, 12), 1).is_none(), "radius too small");
    }

    #[test]
    fn start_recovery_never_jumps_a_thin_wall() {
        let rect = CellRect {
            min_gx: 0,
            min_gy: 0,
            max_gx: 29,
            max_gy: 29,
        };
        // A one-cell wall at y = 10 with free space on both sides; the robot at (10, 11)
        // hugs it. Above, a second wall at y = 16 (x ≤ 13) closes the gap with its
        // inflation, so the nearest non-lethal cell by distance alone is below the wall,
        // at (10, 6); the nearest on the robot's own side is past the second wall's end.
        let cm = Costmap::build(
            rect,
            &CostmapConfig::default(),
            |x, y| {
                if y == 10 || (y == 16 && x <= 13) {
                    60
                } else {
                    -60
                }
            },
            &[],
        );
        assert!(cm.is_lethal(10, 11));
        let df = dijkstra(&cm, (10, 11), 8).unwrap();
        assert!(df.start_recovered());
        assert!(
            df.start().1 > 10,
            "recovered onto its own side: {:?}",
            df.start()
        );
    }

    proptest::proptest! {
        /// The target-bounded search gives exactly the full search's distances to its
        /// targets (walls, unknown cells, inflation and all), however few or many.
        #[test]
        fn distances_to_agrees_with_the_full_search(
            cells in proptest::collection::vec(0u8..10, 24 * 18),
            start in (0i64..24, 0i64..18),
            targets in proptest::collection::vec((-2i64..26, -2i64..20), 0..12),
        ) {
            let rect = CellRect { min_gx: 0, min_gy: 0, max_gx: 23, max_gy: 17 };
            let q = |x: i64, y: i64| match cells[(y * 24 + x) as usize] {
                0 => 100,
                1 => 0,
                _ => -50,
            };
            // A thin inflation and a soft cost ring, so edge costs vary.
            let cfg = CostmapConfig {
                robot_radius_m: 0.0,
                lethal_margin_m: 0.0,
                soft_radius_m: 0.1,
                soft_max_cost: 3.0,
                unknown_cost: 4.0,
                margin_cells: 0,
                unknown_reach_m: f64::INFINITY,
            };
            let cm = Costmap::build(rect, &cfg, q, &[]);
            let full = dijkstra(&cm, start, 3);
            let some = distances_to(&cm, start, 3, &targets);
            proptest::prop_assert_eq!(full.is_some(), some.is_some());
            if let (Some(full), Some(some)) = (full, some) {
                for (t, d) in targets.iter().zip(&some) {
                    proptest::prop_assert_eq!(full.distance(t.0, t.1), *d, "target {:?}", t);
                }
            }
        }
    }
}
