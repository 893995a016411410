//! The `utility` baseline: coordinated cost-utility frontier assignment after Burgard,
//! Moors, Stachniss & Schneider (2005), "Coordinated multi-robot exploration", in its
//! decentralised form (each robot knows its teammates' announced goals).
//!
//! Every eligible frontier cluster `t` starts with utility `U_t = 1`. Every teammate goal
//! `g` discounts the utility of the targets it will probably see: `U_t ← U_t − P(|t − g|)`
//! with `P(d) = max(0, 1 − d / range)` (the chance that a target at distance `d` of `g` is
//! inside the teammate's sensor range, the paper's linear visibility model). The robot
//! takes the target of maximal `U_t − β·V_t`, where `V_t` is its path length divided by the
//! sensor range (the paper's cost, normalised so that β trades one sensor range of travel
//! against one whole unit of utility).

use super::strategy::{
    GoalChoice, GoalSource, GoalStrategy, GoalTerms, LookAt, PlanContext, StrategyAnswer,
};
use crate::mapping::cell_center;

/// Parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UtilityConfig {
    /// Sensor range of the visibility model (m). Default 5 (the lidar's).
    pub range_m: f64,
    /// Weight β of the normalised travel cost. Default 1.
    pub beta: f64,
}

impl Default for UtilityConfig {
    fn default() -> Self {
        Self {
            range_m: 5.0,
            beta: 1.0,
        }
    }
}

/// The `utility` strategy.
#[derive(Debug, Clone, Copy, Default)]
pub struct CostUtility {
    pub cfg: UtilityConfig,
}

impl GoalStrategy for CostUtility {
    fn choose(&mut self, ctx: &PlanContext<'_>) -> StrategyAnswer {
        self.choose_goal(ctx).into()
    }

    fn clone_box(&self) -> Box<dyn GoalStrategy> {
        Box::new(*self)
    }
}

impl CostUtility {
    fn choose_goal(&mut self, ctx: &PlanContext<'_>) -> Option<GoalChoice> {
        let range = if self.cfg.range_m.is_finite() && self.cfg.range_m > 0.0 {
            self.cfg.range_m
        } else {
            UtilityConfig::default().range_m
        };
        let goals: Vec<(f64, f64)> = ctx
            .neighbours
            .iter()
            .filter_map(|n| n.goal)
            .filter(|g| g.0.is_finite() && g.1.is_finite())
            .collect();
        let mut best: Option<(f64, GoalChoice)> = None;
        for c in ctx.candidates {
            let p = cell_center(c.cell.0, c.cell.1);
            let discount: f64 = goals
                .iter()
                .map(|g| (1.0 - (g.0 - p.0).hypot(g.1 - p.1) / range).max(0.0))
                .sum();
            let utility = 1.0 - discount;
            let path_m = c.dist_cells as f64 * ipc_types::tiles::CELL_M;
            let value = utility - self.cfg.beta * path_m / range;
            if best.as_ref().is_none_or(|b| value > b.0) {
                let choice = GoalChoice {
                    cell: c.cell,
                    look: LookAt::ClusterNormal(c.cluster),
                    source: GoalSource::Frontier,
                    terms: GoalTerms {
                        path_m: Some(path_m),
                        gain: Some(utility),
                        overlap: Some(discount),
                        utility: Some(value),
                    },
                };
                best = Some((value, choice));
            }
        }
        best.map(|b| b.1)
    }
}
