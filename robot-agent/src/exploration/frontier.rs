//! Frontier detection and clustering.
//!
//! A frontier cell is a known-free cell ([`CellClass::Free`]) with at least one unknown
//! 8-neighbour that is reachable in the distance field (so frontier cells inside a wall's
//! lethal inflation never become goals). Frontier cells are clustered by 8-connectivity;
//! clusters smaller than `min_cells` are dropped as noise.
//!
//! Goal choice inside a cluster: the member with the smallest path distance (ties: lower
//! `(gy, gx)`). That is the frontier point the robot reaches first; driving there while facing
//! the cluster's `normal` (mean direction from its cells towards their unknown neighbours)
//! puts the unknown side into the 180° field of view — reaching the centroid of a long,
//! curved cluster may not even be possible.

use super::strategy::{GoalSource, GoalStrategy, PlanContext, StrategyAnswer};
use super::N8;
use crate::mapping::cell_center;
use crate::planning::{CellClass, Costmap, DistanceField};

/// One frontier cluster.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierCluster {
    /// Reachable frontier cells with their path distances (cost-weighted cells), in
    /// discovery order.
    pub members: Vec<((i64, i64), f32)>,
    /// Mean of the member cell centres (m, own odom frame).
    pub centroid_m: (f64, f64),
    /// Member with the smallest path distance.
    pub goal_cell: (i64, i64),
    /// Its path distance (cost-weighted cells).
    pub goal_distance: f32,
    /// Unit vector pointing from the frontier into the unknown (may be (0, 0) if the
    /// contributions cancel).
    pub normal: (f64, f64),
}

impl FrontierCluster {
    /// Number of frontier cells.
    pub fn size(&self) -> usize {
        self.members.len()
    }
}

/// Finds the frontier clusters of `cm` reachable in `df`, sorted by `(goal_distance, goal_cell)`.
pub fn find_frontiers(cm: &Costmap, df: &DistanceField, min_cells: usize) -> Vec<FrontierCluster> {
    let n = cm.width() * cm.height();
    let mut is_frontier = vec![false; n];
    for (i, f) in is_frontier.iter_mut().enumerate() {
        if cm.class_at(i) != CellClass::Free {
            continue;
        }
        let (gx, gy) = cm.cell_of_index(i);
        if !df.reachable(gx, gy) {
            continue;
        }
        *f = N8
            .iter()
            .any(|(dx, dy)| cm.class(gx + dx, gy + dy) == CellClass::Unknown);
    }
    let mut seen = vec![false; n];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for seed in 0..n {
        if !is_frontier[seed] || seen[seed] {
            continue;
        }
        seen[seed] = true;
        stack.push(seed);
        let mut members = Vec::new();
        let (mut sx, mut sy) = (0.0, 0.0);
        let (mut nx, mut ny) = (0.0, 0.0);
        while let Some(i) = stack.pop() {
            let (gx, gy) = cm.cell_of_index(i);
            let d = df.distance(gx, gy).unwrap_or(f32::INFINITY);
            members.push(((gx, gy), d));
            let (cx, cy) = cell_center(gx, gy);
            sx += cx;
            sy += cy;
            for (dx, dy) in N8 {
                let (ax, ay) = (gx + dx, gy + dy);
                if cm.class(ax, ay) == CellClass::Unknown {
                    let l = ((dx * dx + dy * dy) as f64).sqrt();
                    nx += dx as f64 / l;
                    ny += dy as f64 / l;
                }
                if let Some(j) = cm.index(ax, ay) {
                    if is_frontier[j] && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if members.len() < min_cells.max(1) {
            continue;
        }
        let mut best = members[0];
        for &m in &members[1..] {
            if (m.1, m.0 .1, m.0 .0) < (best.1, best.0 .1, best.0 .0) {
                best = m;
            }
        }
        let k = members.len() as f64;
        let nl = nx.hypot(ny);
        out.push(FrontierCluster {
            centroid_m: (sx / k, sy / k),
            goal_cell: best.0,
            goal_distance: best.1,
            normal: if nl > 1e-9 {
                (nx / nl, ny / nl)
            } else {
                (0.0, 0.0)
            },
            members,
        });
    }
    out.sort_by(|a, b| {
        a.goal_distance
            .total_cmp(&b.goal_distance)
            .then((a.goal_cell.1, a.goal_cell.0).cmp(&(b.goal_cell.1, b.goal_cell.0)))
    });
    out
}

/// Whether the unknown space behind a frontier is open: the Unknown cells 4-connected to
/// the members' unknown 8-neighbours number at least `min_cells`, or reach the costmap's
/// edge (the map's unknown beyond it is unbounded). A frontier onto a smaller enclosed
/// pocket faces the inside of an obstacle (a shelf's or a box's unseen interior, a wall's
/// unseen depth, the band where the GP mean crosses zero between a wall and the free space
/// before it): no floor the robot could reach hides there. On the final fused maps of
/// generated tuning house 1000 about 130 of the 160–185 clusters of 12 cells or more
/// faced pockets under 100 cells (0.25 m²). The search stops at `min_cells`, so an open
/// frontier costs at most that many lookups.
pub fn opens_onto_unknown(
    cm: &Costmap,
    members: impl Iterator<Item = (i64, i64)>,
    min_cells: usize,
) -> bool {
    if min_cells == 0 {
        return true;
    }
    let mut seen: rustc_hash::FxHashSet<(i64, i64)> = rustc_hash::FxHashSet::default();
    let mut queue = std::collections::VecDeque::new();
    let mut visit = |u: (i64, i64), queue: &mut std::collections::VecDeque<(i64, i64)>| {
        if cm.class(u.0, u.1) != CellClass::Unknown || !seen.insert(u) {
            return None;
        }
        if !cm.contains(u.0, u.1) || seen.len() >= min_cells {
            return Some(true);
        }
        queue.push_back(u);
        None
    };
    for (gx, gy) in members {
        for (dx, dy) in N8 {
            if visit((gx + dx, gy + dy), &mut queue).is_some() {
                return true;
            }
        }
    }
    while let Some((x, y)) = queue.pop_front() {
        for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            if visit((x + dx, y + dy), &mut queue).is_some() {
                return true;
            }
        }
    }
    false
}

/// Every frontier of the costmap, reachable or not, as 8-connected clusters of cells (in
/// scan order of their first cell): what is left on the map when no cluster is eligible,
/// for the decision log.
pub fn all_frontier_clusters(cm: &Costmap) -> Vec<Vec<(i64, i64)>> {
    let n = cm.width() * cm.height();
    let is_frontier: Vec<bool> = (0..n)
        .map(|i| {
            let (gx, gy) = cm.cell_of_index(i);
            cm.class_at(i) == CellClass::Free
                && N8
                    .iter()
                    .any(|(dx, dy)| cm.class(gx + dx, gy + dy) == CellClass::Unknown)
        })
        .collect();
    let mut seen = vec![false; n];
    let mut out = Vec::new();
    for seed in 0..n {
        if !is_frontier[seed] || seen[seed] {
            continue;
        }
        seen[seed] = true;
        let mut stack = vec![seed];
        let mut cells = Vec::new();
        while let Some(i) = stack.pop() {
            let (gx, gy) = cm.cell_of_index(i);
            cells.push((gx, gy));
            for (dx, dy) in N8 {
                if let Some(j) = cm.index(gx + dx, gy + dy) {
                    if is_frontier[j] && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        out.push(cells);
    }
    out
}

/// The `nearest-frontier` strategy (explore_lite style): the eligible cluster with the
/// lowest `path − gain·√size` score (see [`super::strategy::Candidate`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct NearestFrontier;

impl GoalStrategy for NearestFrontier {
    fn choose(&mut self, ctx: &PlanContext<'_>) -> StrategyAnswer {
        ctx.nearest_frontier(GoalSource::Frontier).into()
    }

    fn clone_box(&self) -> Box<dyn GoalStrategy> {
        Box::new(*self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::CellRect;
    use crate::planning::{dijkstra, CostmapConfig};

    fn no_inflation() -> CostmapConfig {
        CostmapConfig {
            robot_radius_m: 0.0,
            lethal_margin_m: 0.0,
            soft_radius_m: 0.0,
            soft_max_cost: 0.0,
            unknown_cost: 4.0,
            margin_cells: 0,
            unknown_reach_m: f64::INFINITY,
        }
    }

    /// A 40 × 40 known-free square with an unknown pocket of `side` × `side` cells at
    /// (10, 10), walled or not, and an opening to the unknown outside at x = 39.
    fn pocket_map(side: i64, walled: bool) -> Costmap {
        let rect = CellRect {
            min_gx: 0,
            min_gy: 0,
            max_gx: 39,
            max_gy: 39,
        };
        let q = move |x: i64, y: i64| -> i8 {
            let inside = (10..10 + side).contains(&x) && (10..10 + side).contains(&y);
            let ring = (9..=10 + side).contains(&x) && (9..=10 + side).contains(&y);
            if inside || (x == 39 && (15..25).contains(&y)) {
                0
            } else if walled && ring && (x, y) != (9, 10) {
                100
            } else {
                -40
            }
        };
        Costmap::build(rect, &no_inflation(), q, &[])
    }

    #[test]
    fn a_frontier_onto_a_small_enclosed_pocket_is_not_open() {
        // The ring of free cells round a 4-cell pocket, and the door cell of a walled one.
        let small = pocket_map(2, false);
        let ring: Vec<(i64, i64)> = (9..=12)
            .flat_map(|x| (9..=12).map(move |y| (x, y)))
            .filter(|&(x, y)| small.class(x, y) == CellClass::Free)
            .collect();
        assert!(!opens_onto_unknown(&small, ring.iter().copied(), 100));
        assert!(opens_onto_unknown(&small, ring.iter().copied(), 4));
        assert!(opens_onto_unknown(&small, ring.iter().copied(), 0));
        // A 10 × 10 pocket behind a wall with a one-cell gap at (9, 10): 100 cells is enough.
        let big = pocket_map(10, true);
        assert!(opens_onto_unknown(&big, [(9, 10)].into_iter(), 100));
        assert!(!opens_onto_unknown(&big, [(9, 10)].into_iter(), 101));
        // The opening at x = 39 leads off the costmap: unbounded, whatever the threshold.
        assert!(opens_onto_unknown(&big, [(38, 20)].into_iter(), 1_000_000));
        // A cell with no unknown neighbour opens onto nothing.
        assert!(!opens_onto_unknown(&big, [(30, 30)].into_iter(), 1));
    }

    #[test]
    fn clusters_on_synthetic_map() {
        // 30×20 grid. Known free box x ∈ 0..=19, y ∈ 0..=19 walled at x = 20 except a gap
        // y ∈ 5..=9 leading into unknown (x ≥ 21); a tiny 2-cell unknown pocket at (5, 15)
        // and (6, 15); a walled-off unknown region behind x = 20 at y ≥ 12 is not adjacent
        // to free space anywhere but the wall.
        let rect = CellRect {
            min_gx: 0,
            min_gy: 0,
            max_gx: 29,
            max_gy: 19,
        };
        let q = |x: i64, y: i64| -> i8 {
            // Walls round the box (cells outside the costmap count as unknown).
            let wall =
                (x == 20 && !(5..=9).contains(&y)) || (x <= 20 && (x == 0 || y == 0 || y == 19));
            if wall {
                100
            } else if x > 20 || ((x == 5 || x == 6) && y == 15) {
                0
            } else {
                -40
            }
        };
        let cm = Costmap::build(rect, &no_inflation(), q, &[]);
        let df = dijkstra(&cm, (2, 2), 0).unwrap();
        let fr = find_frontiers(&cm, &df, 5);
        // The pocket's ring (10 cells) is nearer than the 5-cell gap column.
        assert_eq!(fr.len(), 2);
        assert_eq!(fr[0].size(), 10);
        let c = &fr[1];
        assert_eq!(c.size(), 5);
        // The gap column x = 20, y = 5..=9 is free and borders unknown at x = 21.
        assert!(c.members.iter().any(|m| m.0 == (20, 7)));
        assert!(
            c.normal.0 > 0.99,
            "normal points into the unknown (+x): {:?}",
            c.normal
        );
        assert_eq!(c.goal_cell, (20, 5), "nearest member to (2, 2)");
        assert!((c.centroid_m.0 - 1.025).abs() < 1e-9 && (c.centroid_m.1 - 0.375).abs() < 1e-9);
        assert!(fr[0].goal_distance <= fr[1].goal_distance);
    }

    #[test]
    fn small_clusters_dropped_and_unreachable_ignored() {
        let rect = CellRect {
            min_gx: 0,
            min_gy: 0,
            max_gx: 9,
            max_gy: 9,
        };
        // Single unknown cell at (5, 5) surrounded by free: 8 frontier cells.
        let border = |x: i64, y: i64| x == 0 || y == 0 || x == 9 || y == 9;
        let q = |x: i64, y: i64| {
            if (x, y) == (5, 5) {
                0
            } else if border(x, y) {
                100
            } else {
                -40
            }
        };
        let cm = Costmap::build(rect, &no_inflation(), q, &[]);
        let df = dijkstra(&cm, (1, 1), 0).unwrap();
        assert_eq!(find_frontiers(&cm, &df, 5).len(), 1);
        assert_eq!(find_frontiers(&cm, &df, 9).len(), 0);
        // Same, but the frontier ring is walled off from the robot.
        let q2 = |x: i64, y: i64| {
            if (x, y) == (5, 5) {
                0
            } else if border(x, y)
                || ((3..=7).contains(&x)
                    && (3..=7).contains(&y)
                    && (x == 3 || x == 7 || y == 3 || y == 7))
            {
                100
            } else {
                -40
            }
        };
        let cm = Costmap::build(rect, &no_inflation(), q2, &[]);
        let df = dijkstra(&cm, (1, 1), 0).unwrap();
        assert!(find_frontiers(&cm, &df, 1).is_empty());
    }
}
