//! Voronoi-partitioned frontier assignment, after Hu et al. (2020), the `voronoi` baseline
//! of the paper's Table I (their "DRL" column). Each robot explores only the frontiers in
//! its own Voronoi cell of the team: the points closer to it than to any teammate within
//! communication range (8 m, as in their setup). Their learned (DRL) controller is not
//! reproduced; inside its cell a robot goes for the nearest frontier like the
//! nearest-frontier baseline.

use super::strategy::{
    best_of, GoalChoice, GoalSource, GoalStrategy, LookAt, NeighbourView, PlanContext,
    StrategyAnswer,
};
use crate::mapping::cell_center;

/// Communication range of the partition (Hu et al.).
pub const COMM_RANGE_M: f64 = 8.0;

/// Is `p` inside `me`'s Voronoi cell, given the positions of the teammates (all in the same
/// frame)? Teammates farther than `comm_range_m` from `me` do not take part; ties go to the
/// robot with the lower id, so exactly one robot owns every point.
pub fn in_own_cell(
    p: (f64, f64),
    me: (u32, (f64, f64)),
    teammates: &[(u32, (f64, f64))],
    comm_range_m: f64,
) -> bool {
    let d2 = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2);
    let mine = d2(p, me.1);
    teammates
        .iter()
        .filter(|(id, q)| *id != me.0 && d2(*q, me.1) <= comm_range_m * comm_range_m)
        .all(|(id, q)| {
            let theirs = d2(p, *q);
            mine < theirs || (mine == theirs && me.0 < *id)
        })
}

/// The `voronoi` strategy: the nearest-frontier choice among the clusters whose goal lies
/// in this robot's cell of the team, falling back to all clusters when its own cell has
/// none left (so it never idles while the team still has frontiers).
#[derive(Debug, Clone, Copy, Default)]
pub struct VoronoiCells;

impl GoalStrategy for VoronoiCells {
    fn choose(&mut self, ctx: &PlanContext<'_>) -> StrategyAnswer {
        self.choose_goal(ctx).into()
    }

    fn clone_box(&self) -> Box<dyn GoalStrategy> {
        Box::new(*self)
    }
}

/// `(id, position)` of the teammates with a known, finite position.
pub fn teammates<'a>(
    neighbours: impl IntoIterator<Item = &'a NeighbourView>,
) -> Vec<(u32, (f64, f64))> {
    neighbours
        .into_iter()
        .filter_map(|n| {
            n.pose
                .filter(|p| p.is_finite())
                .map(|p| (n.id, (p.x_m, p.y_m)))
        })
        .collect()
}

impl VoronoiCells {
    fn choose_goal(&mut self, ctx: &PlanContext<'_>) -> Option<GoalChoice> {
        let teammates = teammates(ctx.neighbours);
        let me = (u32::MAX, (ctx.pose.x_m, ctx.pose.y_m));
        let mine = ctx.candidates.iter().filter(|c| {
            in_own_cell(
                cell_center(c.cell.0, c.cell.1),
                me,
                &teammates,
                COMM_RANGE_M,
            )
        });
        match best_of(mine) {
            Some(c) => Some(GoalChoice {
                cell: c.cell,
                look: LookAt::ClusterNormal(c.cluster),
                source: GoalSource::Frontier,
                terms: c.terms(),
            }),
            None => ctx.nearest_frontier(GoalSource::Fallback),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_point_has_exactly_one_owner() {
        let team = [(0, (0.0, 0.0)), (1, (2.0, 0.0)), (2, (1.0, 2.0))];
        for k in 0..200 {
            let p = ((k % 20) as f64 * 0.2 - 1.0, (k / 20) as f64 * 0.3 - 0.5);
            let owners = team
                .iter()
                .filter(|m| in_own_cell(p, **m, &team, COMM_RANGE_M))
                .count();
            assert_eq!(owners, 1, "{p:?}");
        }
        assert!(in_own_cell((0.5, 0.0), team[0], &team, COMM_RANGE_M));
        assert!(!in_own_cell((1.6, 0.0), team[0], &team, COMM_RANGE_M));
    }

    #[test]
    fn teammates_out_of_range_do_not_partition() {
        let team = [(0, (0.0, 0.0)), (1, (20.0, 0.0))];
        assert!(in_own_cell((15.0, 0.0), team[0], &team, COMM_RANGE_M));
    }
}
