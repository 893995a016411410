//! The `mmpf` baseline: multi-robot multi-target potential field (Yu et al. 2021,
//! SMMR-Explore, as implemented in Explore-Bench's `mmpf_node`).
//!
//! Every eligible frontier cluster `j` is a target at its member nearest the cluster's
//! centroid, with information gain `n_j` (its number of frontier cells). A wave-front (BFS,
//! 4-connected) distance `D_j(x)` is grown from every target over the traversable cells of
//! the costmap. The potential of a cell is
//!
//! `P(x) = −Σ_j k·n_j / D_j(x) + Σ_teammates max(0, R − |x − r|₁) + 5·g·visits(x)`
//!
//! (attraction of every frontier, repulsion of teammates within `R` cells, and the
//! "river-flow" penalty on cells the descent already visited, `g` growing every time the
//! descent is stuck). Starting at the robot's cell, the descent steps to the 4-neighbour of
//! lowest potential while that lowers the current potential, until it is next to a target
//! (`min_j D_j ≤ 1`) or after `max_iterations`. The goal is the cell where it stops. Where
//! the descent stalls away from every frontier (the known weakness of potential fields) the
//! target pulling hardest at the robot is taken instead, logged as a fallback.
//!
//! Differences from the ROS node: distances are over the inflated costmap's traversable
//! cells (the node uses the raw map and filters targets by the costmap), targets are the
//! brain's eligible clusters (reachable, not blacklisted, at least `min_frontier_cells`),
//! and at most `max_targets` of the largest clusters attract (bounding the BFS work).

use std::collections::VecDeque;

use super::strategy::{
    GoalChoice, GoalSource, GoalStrategy, GoalTerms, LookAt, PlanContext, StrategyAnswer,
};
use crate::mapping::{cell_center, CellRect};
use crate::planning::Costmap;

/// MMPF parameters (Explore-Bench's defaults, in 0.05 m cells).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MmpfConfig {
    /// Attraction gain `k`. Default 1.
    pub k_attract: f64,
    /// Teammate repulsion radius `R` (cells, Manhattan). Default 50 (2.5 m).
    pub robot_radius_cells: i64,
    /// Descent steps at most. Default 3000.
    pub max_iterations: usize,
    /// Largest clusters that attract. Default 24.
    pub max_targets: usize,
}

impl Default for MmpfConfig {
    fn default() -> Self {
        Self {
            k_attract: 1.0,
            robot_radius_cells: 50,
            max_iterations: 3000,
            max_targets: 24,
        }
    }
}

/// The `mmpf` strategy.
#[derive(Debug, Clone, Copy, Default)]
pub struct Mmpf {
    pub cfg: MmpfConfig,
}

/// One target: its cell, gain and wave-front distances (0 = not reached / the target).
struct Target {
    candidate: usize,
    cell: (i64, i64),
    gain: f64,
    dist: Vec<u32>,
}

/// Wave-front distances from `from` over the traversable cells of `cm` (4-connected).
fn wavefront(cm: &Costmap, from: (i64, i64)) -> Vec<u32> {
    let rect = cm.rect();
    let w = rect.width();
    let mut dist = vec![u32::MAX; w * rect.height()];
    let Some(s) = cm.index(from.0, from.1) else {
        return dist;
    };
    dist[s] = 0;
    let mut queue = VecDeque::from([s]);
    while let Some(i) = queue.pop_front() {
        let (gx, gy) = cm.cell_of_index(i);
        for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let Some(j) = cm.index(gx + dx, gy + dy) else {
                continue;
            };
            if dist[j] == u32::MAX && cm.cost_at(j).is_finite() {
                dist[j] = dist[i] + 1;
                queue.push_back(j);
            }
        }
    }
    dist
}

/// The member of a cluster nearest its centroid (Manhattan, first wins), as the ROS node.
fn centre_cell(members: &[((i64, i64), f32)], centroid_m: (f64, f64)) -> (i64, i64) {
    let mut best = members[0].0;
    let mut best_d = f64::INFINITY;
    for &(c, _) in members {
        let p = cell_center(c.0, c.1);
        let d = (p.0 - centroid_m.0).abs() + (p.1 - centroid_m.1).abs();
        if d < best_d {
            best_d = d;
            best = c;
        }
    }
    best
}

impl Mmpf {
    fn targets(&self, ctx: &PlanContext<'_>) -> Vec<Target> {
        let mut order: Vec<usize> = (0..ctx.candidates.len()).collect();
        // Largest first (stable: ties keep cluster order).
        order.sort_by_key(|&i| std::cmp::Reverse(ctx.clusters[ctx.candidates[i].cluster].size()));
        order.truncate(self.cfg.max_targets.max(1));
        order.sort_unstable();
        order
            .into_iter()
            .map(|i| {
                let c = &ctx.clusters[ctx.candidates[i].cluster];
                let cell = centre_cell(&c.members, c.centroid_m);
                Target {
                    candidate: i,
                    cell,
                    gain: c.size() as f64,
                    dist: wavefront(ctx.costmap, cell),
                }
            })
            .collect()
    }

    /// The descent from the robot's cell; `(end cell, reached a frontier, nearest target)`.
    fn descend(
        &self,
        ctx: &PlanContext<'_>,
        targets: &[Target],
    ) -> ((i64, i64), bool, Option<usize>) {
        let cm = ctx.costmap;
        let rect: CellRect = cm.rect();
        let robots: Vec<(i64, i64)> = super::strategy::positions(ctx.neighbours)
            .filter_map(|(x, y)| crate::mapping::cell_of(x, y))
            .collect();
        let mut visits = vec![0u32; rect.width() * rect.height()];
        let mut cur = ctx.dist.start();
        let mut gain = 1.0;
        let mut current = f64::INFINITY;
        let potential = |c: (i64, i64), visits: &[u32], gain: f64| -> f64 {
            let Some(i) = cm.index(c.0, c.1).filter(|&i| cm.cost_at(i).is_finite()) else {
                return f64::INFINITY;
            };
            let mut p = 0.0;
            for t in targets {
                let d = t.dist[i];
                if d >= 1 && d != u32::MAX {
                    p -= self.cfg.k_attract * t.gain / d as f64;
                }
            }
            p += 5.0 * gain * visits[i] as f64;
            for r in &robots {
                let d = (c.0 - r.0).abs() + (c.1 - r.1).abs();
                p += (self.cfg.robot_radius_cells - d).max(0) as f64;
            }
            p
        };
        if let Some(i) = cm.index(cur.0, cur.1) {
            visits[i] += 1;
        }
        let nearest = |c: (i64, i64)| -> Option<(usize, u32)> {
            let i = cm.index(c.0, c.1)?;
            (0..targets.len())
                .map(|k| (k, targets[k].dist[i]))
                .filter(|&(_, d)| d != u32::MAX)
                .min_by_key(|&(k, d)| (d, k))
        };
        for _ in 0..self.cfg.max_iterations {
            if nearest(cur).is_some_and(|(_, d)| d <= 1) {
                return (cur, true, nearest(cur).map(|n| n.0));
            }
            let mut best: Option<((i64, i64), f64)> = None;
            for (dx, dy) in [(0, 1), (-1, 0), (0, -1), (1, 0)] {
                let n = (cur.0 + dx, cur.1 + dy);
                let p = potential(n, &visits, gain);
                if best.is_none_or(|b| p < b.1) {
                    best = Some((n, p));
                }
            }
            match best {
                Some((n, p)) if p < current && p.is_finite() => {
                    cur = n;
                    current = p;
                    if let Some(i) = cm.index(n.0, n.1) {
                        visits[i] += 1;
                    }
                }
                _ => gain += 1.0,
            }
        }
        (cur, false, nearest(cur).map(|n| n.0))
    }
}

impl GoalStrategy for Mmpf {
    fn choose(&mut self, ctx: &PlanContext<'_>) -> StrategyAnswer {
        self.choose_goal(ctx).into()
    }

    fn clone_box(&self) -> Box<dyn GoalStrategy> {
        Box::new(*self)
    }
}

impl Mmpf {
    fn choose_goal(&mut self, ctx: &PlanContext<'_>) -> Option<GoalChoice> {
        let targets = self.targets(ctx);
        let (end, reached, near) = self.descend(ctx, &targets);
        let terms = |t: &Target| GoalTerms {
            path_m: ctx.path_m(t.cell),
            gain: Some(t.gain),
            overlap: None,
            utility: None,
        };
        if let (true, Some(k)) = (reached, near) {
            let t = &targets[k];
            let cell = if ctx.dist.reachable(end.0, end.1) {
                end
            } else {
                t.cell
            };
            if ctx.dist.reachable(cell.0, cell.1) {
                return Some(GoalChoice {
                    cell,
                    look: LookAt::ClusterNormal(ctx.candidates[t.candidate].cluster),
                    source: GoalSource::Frontier,
                    terms: terms(t),
                });
            }
        }
        // Stalled: the target pulling hardest at the robot (gain / distance).
        let start = ctx.costmap.index(ctx.dist.start().0, ctx.dist.start().1)?;
        let pull = |t: &Target| {
            let d = t.dist[start];
            if d == u32::MAX {
                0.0
            } else {
                t.gain / d.max(1) as f64
            }
        };
        let best = targets
            .iter()
            .filter(|t| ctx.dist.reachable(t.cell.0, t.cell.1))
            .max_by(|a, b| pull(a).total_cmp(&pull(b)))?;
        Some(GoalChoice {
            cell: best.cell,
            look: LookAt::ClusterNormal(ctx.candidates[best.candidate].cluster),
            source: GoalSource::Fallback,
            terms: terms(best),
        })
    }
}
