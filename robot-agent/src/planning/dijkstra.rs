//! Dijkstra distance field over a [`Costmap`].
//!
//! 8-connected; an edge costs its length in cells (1 or √2) times the mean of the two cells'
//! costs. Diagonal moves may not cut a lethal corner. The heap is ordered by
//! `(distance, cell index)`, so ties always break the same way and runs are deterministic.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use super::costmap::Costmap;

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
/// `recovery_radius_cells` (ties broken by scan order); `None` if there is none or the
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
    let mut dist = vec![f32::INFINITY; n];
    let mut parent = vec![NONE; n];
    let mut done = vec![false; n];
    let mut heap = BinaryHeap::new();
    dist[si] = 0.0;
    // Non-negative finite f32 order like their bit patterns, which gives a total order.
    heap.push(Reverse((0f32.to_bits(), si as u32)));
    const SQRT2: f32 = std::f32::consts::SQRT_2;
    const NB: [(i64, i64, f32); 8] = [
        (1, 0, 1.0),
        (-1, 0, 1.0),
        (0, 1, 1.0),
        (0, -1, 1.0),
        (1, 1, SQRT2),
        (-1, 1, SQRT2),
        (1, -1, SQRT2),
        (-1, -1, SQRT2),
    ];
    while let Some(Reverse((db, iu))) = heap.pop() {
        let i = iu as usize;
        if done[i] {
            continue;
        }
        done[i] = true;
        let d = f32::from_bits(db);
        let x = i as i64 % w;
        let y = i as i64 / w;
        let ci = cm.cost_at(i);
        for &(dx, dy, len) in &NB {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= w || ny >= h {
                continue;
            }
            let j = (ny * w + nx) as usize;
            if done[j] {
                continue;
            }
            let cj = cm.cost_at(j);
            if cj.is_infinite() {
                continue;
            }
            if dx != 0 && dy != 0 {
                let a = (y * w + nx) as usize;
                let b = (ny * w + x) as usize;
                if cm.cost_at(a).is_infinite() || cm.cost_at(b).is_infinite() {
                    continue;
                }
            }
            // The start may be lethal only if recovery failed, which returned above.
            let nd = d + len * 0.5 * (ci.min(1e6) + cj);
            if nd < dist[j] {
                dist[j] = nd;
                parent[j] = iu;
                heap.push(Reverse((nd.to_bits(), j as u32)));
            }
        }
    }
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
    let mut best: Option<(i64, (i64, i64))> = None;
    for dy in -radius..=radius {
        for dx in -radius..=radius {
            let d2 = dx * dx + dy * dy;
            if d2 > radius * radius {
                continue;
            }
            let p = (c.0 + dx, c.1 + dy);
            if cm.is_lethal(p.0, p.1) {
                continue;
            }
            if best.is_none_or(|(bd, _)| d2 < bd) {
                best = Some((d2, p));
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
        assert!((df.distance(2, 2).unwrap() - 2.0 * std::f32::consts::SQRT_2).abs() < 1e-5);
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
}
