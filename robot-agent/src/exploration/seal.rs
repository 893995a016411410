//! The `seal` strategy (Algorithm 2, DESIGN §6.6): the predicted unexplored regions inside
//! the linearized hull of the observations, chosen by gain − travel − overlap with the
//! neighbours' announced goals ([`super::hull::choose_region`]). Only regions a live
//! frontier opens onto count; where the hull predicts nothing (an open boundary at lidar
//! range) the nearest-frontier choice is taken. Commands pass the barrier-certificate
//! filter (§6.7).

use ipc_types::tiles::CELL_M;

use super::hull::{choose_region, predict, region_utility, HullConfig, HullPrediction, Utility};
use super::strategy::{GoalChoice, GoalSource, GoalStrategy, GoalTerms, LookAt, PlanContext};
use crate::mapping::{cell_center, cell_of};

/// A region counts when a live frontier cell lies within this many cells of its goal: a
/// region behind a wall (inside the convex hull but outside the building) opens onto no
/// frontier and would otherwise be revisited until blacklisted.
const OPENS_ONTO_CELLS: i64 = 10;

/// SEAL's region goals.
#[derive(Debug, Clone)]
pub struct SealRegions {
    hull: HullConfig,
    utility: Utility,
    /// The last prediction, for debug pictures.
    last: Option<HullPrediction>,
}

impl SealRegions {
    pub fn new(hull: HullConfig, utility: Utility) -> Self {
        SealRegions {
            hull,
            utility,
            last: None,
        }
    }
}

/// Reachable, not blacklisted frontier cells of the eligible clusters.
fn live_frontier_cells(ctx: &PlanContext<'_>) -> Vec<(i64, i64)> {
    let mut cells = Vec::new();
    for c in ctx.candidates {
        cells.extend(
            ctx.clusters[c.cluster]
                .members
                .iter()
                .filter(|(m, d)| d.is_finite() && !ctx.blacklisted(cell_center(m.0, m.1)))
                .map(|(m, _)| *m),
        );
    }
    cells
}

impl GoalStrategy for SealRegions {
    fn choose(&mut self, ctx: &PlanContext<'_>) -> Option<GoalChoice> {
        let map = ctx.map;
        let view = |x: i64, y: i64| map.fused_cell(x, y);
        let pred = predict(&view, ctx.rect, (ctx.pose.x_m, ctx.pose.y_m), &self.hull);
        let frontier_cells = live_frontier_cells(ctx);
        let goals: Vec<(f64, f64)> = ctx.neighbours.iter().filter_map(|n| n.goal).collect();
        let n = pred.regions.len();
        let (mut gains, mut travel, mut cells) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for r in &pred.regions {
            let cell = cell_of(r.goal.0, r.goal.1).filter(|&(x, y)| {
                frontier_cells.iter().any(|&(fx, fy)| {
                    (fx - x).abs() <= OPENS_ONTO_CELLS && (fy - y).abs() <= OPENS_ONTO_CELLS
                })
            });
            let d = cell
                .filter(|_| !ctx.blacklisted(r.goal))
                .and_then(|(x, y)| ctx.dist.distance(x, y))
                .filter(|d| d.is_finite());
            // Gain: the GP variance left in the region where the map has one, else its
            // unknown area (m²).
            let gain = match map.fused_gp_at(r.centroid.0, r.centroid.1) {
                Some((_, var)) => var.clamp(0.0, 1.0) as f64 * r.area_m2(),
                None => r.area_m2(),
            };
            gains.push(gain);
            travel.push(d.map(|d| d as f64 * CELL_M));
            cells.push(cell);
        }
        let chosen = choose_region(&pred.regions, &gains, &travel, &goals, &self.utility)
            .and_then(|i| cells[i].map(|c| (i, c)));
        let goal = match chosen {
            Some((i, cell)) => {
                let reg = &pred.regions[i];
                let (g, t) = (reg.goal, reg.centroid);
                let path_m = travel[i];
                let scored =
                    path_m.and_then(|p| region_utility(reg, gains[i], p, &goals, &self.utility));
                Some(GoalChoice {
                    cell,
                    look: LookAt::Yaw((t.1 - g.1).atan2(t.0 - g.0)),
                    source: GoalSource::Region,
                    terms: GoalTerms {
                        path_m,
                        gain: Some(gains[i]),
                        overlap: scored.map(|s| s.0),
                        utility: scored.map(|s| s.1),
                    },
                })
            }
            None => ctx.nearest_frontier(GoalSource::Frontier),
        };
        self.last = Some(pred);
        goal
    }

    fn barrier_filter(&self) -> bool {
        true
    }

    fn hull(&self) -> Option<&HullPrediction> {
        self.last.as_ref()
    }

    fn clone_box(&self) -> Box<dyn GoalStrategy> {
        Box::new(self.clone())
    }
}
