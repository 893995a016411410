//! Dijkstra distance field over a [`Costmap`].
//!
//! 8-connected; an edge costs its length in cells (1 or √2) times the mean of the two cells'
//! costs (quantised to 1/16 of a free cell). Diagonal moves may not cut a lethal corner.
//! Neighbours are visited in a fixed order and buckets are FIFO, so ties always break the
//! same way and runs are deterministic.

use super::costmap::{CellClass, Costmap};

/// No parent / not reached.
const NONE: u32 = u32::MAX;

/// Result of a search: distances (in cost-weighted cells) and parents over the costmap.
#[derive(Debug, Clone)]
pub struct DistanceField {
    rect: crate::mapping::CellRect,
    width: usize,
    dist: Vec<f32>,
    parent: Vec<u32>,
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
        let d = self.dist[self.index(gx, gy)?];
        d.is_finite().then_some(d)
    }

    /// Whether a cell was reached.
    pub fn reachable(&self, gx: i64, gy: i64) -> bool {
        self.distance(gx, gy).is_some()
    }

    /// The path from the start to a goal cell (both included), `None` if unreachable.
    pub fn path_to(&self, gx: i64, gy: i64) -> Option<Vec<(i64, i64)>> {
        let mut i = self.index(gx, gy)?;
        if !self.dist[i].is_finite() {
            return None;
        }
        let mut out = Vec::new();
        // A parent chain is acyclic by construction; the bound is belt and braces.
        for _ in 0..self.dist.len() {
            out.push((
                self.rect.min_gx + (i % self.width) as i64,
                self.rect.min_gy + (i / self.width) as i64,
            ));
            let p = self.parent[i];
            if p == NONE {
                out.reverse();
                return Some(out);
            }
            i = p as usize;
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
    let n = cm.width() * cm.height();
    if n == 0 || n >= NONE as usize {
        return None;
    }
    let s = if cm.is_lethal(start.0, start.1) {
        nearest_free(cm, start, recovery_radius_cells)?
    } else {
        start
    };
    let si = cm.index(s.0, s.1)?;
    let w = cm.width() as i64;
    let h = cm.height() as i64;
    // Dial's algorithm: edge costs quantised to 1/SCALE of a free cell, a circular array of
    // buckets indexed by distance. Every edge weighs at least SCALE > 0, so a bucket never
    // receives items while it is being processed. Several times faster than a binary heap
    // on these maps, and just as deterministic (fixed neighbour order, FIFO buckets).
    const SCALE: f32 = 16.0;
    const LETHAL_Q: u32 = u32::MAX;
    // Half of each cell's cost in 1/SCALE units; an edge weighs the sum of its two cells'
    // halves (× √2 ≈ 181/128 on diagonals).
    let qc: Vec<u32> = (0..n)
        .map(|i| {
            let c = cm.cost_at(i);
            if c.is_finite() {
                ((c.min(1e4) * SCALE * 0.5).round() as u32).max(1)
            } else {
                LETHAL_Q
            }
        })
        .collect();
    let max_q = qc
        .iter()
        .copied()
        .filter(|&q| q != LETHAL_Q)
        .max()
        .unwrap_or(1);
    let buckets_n = (((2 * max_q as usize) * 181) >> 7) + 2;
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); buckets_n];
    let mut dist = vec![u32::MAX; n];
    let mut parent = vec![NONE; n];
    let mut queued = 1usize;
    dist[si] = 0;
    buckets[0].push(si as u32);
    const NB: [(i64, i64, bool); 8] = [
        (1, 0, false),
        (-1, 0, false),
        (0, 1, false),
        (0, -1, false),
        (1, 1, true),
        (-1, 1, true),
        (1, -1, true),
        (-1, -1, true),
    ];
    let mut cur: u64 = 0;
    while queued > 0 {
        let b = (cur % buckets_n as u64) as usize;
        let items = std::mem::take(&mut buckets[b]);
        queued -= items.len();
        for &iu in &items {
            let i = iu as usize;
            if dist[i] as u64 != cur {
                continue; // stale entry: reached more cheaply already
            }
            let d = dist[i];
            let x = i as i64 % w;
            let y = i as i64 / w;
            let qi = qc[i];
            for &(dx, dy, diagonal) in &NB {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w || ny >= h {
                    continue;
                }
                let j = (ny * w + nx) as usize;
                let qj = qc[j];
                if qj == LETHAL_Q {
                    continue;
                }
                let step = if diagonal {
                    let a = (y * w + nx) as usize;
                    let b = (ny * w + x) as usize;
                    if qc[a] == LETHAL_Q || qc[b] == LETHAL_Q {
                        continue;
                    }
                    (((qi as u64 + qj as u64) * 181) >> 7) as u32
                } else {
                    qi + qj
                };
                let nd = d.saturating_add(step.max(1));
                if nd < dist[j] {
                    dist[j] = nd;
                    parent[j] = iu;
                    buckets[(nd as u64 % buckets_n as u64) as usize].push(j as u32);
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
    }
    let dist: Vec<f32> = dist
        .into_iter()
        .map(|d| {
            if d == u32::MAX {
                f32::INFINITY
            } else {
                d as f32 / SCALE
            }
        })
        .collect();
    Some(DistanceField {
        rect: cm.rect(),
        width: cm.width(),
        dist,
        parent,
        start: s,
        requested_start: start,
    })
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
}
