//! The `seal` strategy (Algorithm 2, DESIGN §6.6): goals from the linearized-convex-hull
//! prediction of the explorable space, allocated over the team.
//!
//! 1. [`predict`] runs Algorithm 2 on the planning window: observed hull, Hough wall lines,
//!    projected corners, the linearized predicted hull, predicted-free and inferred-occupied
//!    cells.
//! 2. Every eligible frontier is scored by the predicted-free space it opens onto — the GP
//!    variance left there, not a fixed block ([`gain`]); a frontier whose unknown side
//!    leaves the predicted hull is worth a whole visit.
//! 3. A greedy auction over the team ([`assign`]) — this robot and every teammate whose
//!    position it knows, teammates bidding for their announced goals — gives this robot its
//!    frontier, so robots keep out of each other's predicted regions.
//!
//! A goal is a *region* goal when the frontier leads into predicted-free space inside the
//! hull, a *frontier* goal when it leaves the prediction (or the auction found nothing and
//! the nearest frontier is taken). Commands pass the barrier-certificate filter (§6.7).

pub mod assign;
pub mod gain;

use super::hull::{predict, HullConfig, HullPrediction};
use super::strategy::{
    DropReason, GoalChoice, GoalSource, GoalStrategy, GoalTerms, LookAt, PlanContext,
    StrategyAnswer,
};
use crate::mapping::cell_center;

pub use assign::AuctionConfig;

/// Parameters of the `seal` strategy besides Algorithm 2's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SealConfig {
    /// The most predicted gain one frontier is credited with (m²): what one visit can
    /// reveal. Default 20 (a 5 m lidar half-disc, less occlusion).
    pub visit_cap_m2: f64,
    /// A frontier inside the predicted hull with less predicted gain than this (m²) leads
    /// nowhere (its unknown side is unseen wall depth or a shelf's inside) … Default 0.25
    /// (100 cells, half a metre square).
    pub min_gain_m2: f64,
    /// … and is visited only when its path is shorter than this (m), a look on the way;
    /// farther ones are dropped as predicted occupied until the robot comes near. Default
    /// 1.
    pub local_m: f64,
    /// A frontier opening onto a predicted-free component that reaches the hull's boundary
    /// counts as open (worth a visit) too. Default true.
    pub component_open: bool,
    /// This robot bids only for the frontiers of its own Voronoi cell of the team (the
    /// points nearer to it than to any teammate within [`super::voronoi::COMM_RANGE_M`])
    /// while that cell has any it can reach; teammates' bids are unchanged. Only teammates
    /// with an announced goal partition. Default false.
    pub own_cell_first: bool,
    pub auction: AuctionConfig,
}

impl Default for SealConfig {
    fn default() -> Self {
        Self {
            visit_cap_m2: 20.0,
            min_gain_m2: 0.25,
            local_m: 1.0,
            component_open: true,
            own_cell_first: false,
            auction: AuctionConfig::default(),
        }
    }
}

/// SEAL's goal choice.
#[derive(Debug, Clone)]
pub struct SealRegions {
    hull: HullConfig,
    cfg: SealConfig,
    /// The last prediction, for debug pictures.
    last: Option<HullPrediction>,
}

impl SealRegions {
    pub fn new(hull: HullConfig, cfg: SealConfig) -> Self {
        SealRegions {
            hull,
            cfg,
            last: None,
        }
    }
}

impl SealRegions {
    /// The region prediction and the teammates' path searches of a choice. The two are
    /// independent (the searches need only the costmap), so they run side by side: with a
    /// prediction the replan started beside its planning, the searches run here and the
    /// prediction is taken after them; otherwise the searches run on a second thread
    /// while this one predicts. In lockstep the team waits for its slowest agent, and an
    /// agent's heaviest tick is a replan. Same inputs, same results, either way.
    fn predict_and_search(
        &self,
        ctx: &PlanContext<'_>,
        mates: &[assign::Mate],
    ) -> (HullPrediction, Vec<Option<Vec<Option<f32>>>>) {
        let robot_xy = (ctx.pose.x_m, ctx.pose.y_m);
        let cells: Vec<(i64, i64)> = ctx.candidates.iter().map(|c| c.cell).collect();
        let auction = self.cfg.auction;
        let costmap = ctx.costmap;
        if let Some(p) = ctx.prediction.filter(|p| p.covers(ctx.rect, robot_xy)) {
            let searches = assign::mate_searches(costmap, mates, &cells, &auction);
            if let Some(pred) = p.take() {
                return (pred, searches);
            }
            let map = ctx.map;
            let view = |x: i64, y: i64| map.fused_cell(x, y);
            return (predict(&view, ctx.rect, robot_xy, &self.hull), searches);
        }
        let map = ctx.map;
        let view = |x: i64, y: i64| map.fused_cell(x, y);
        let searches = || assign::mate_searches(costmap, mates, &cells, &auction);
        std::thread::scope(|s| {
            let worker = std::thread::Builder::new()
                .spawn_scoped(s, || crate::profile::timed(searches))
                .map_err(|e| tracing::warn!("no thread for the auction's searches ({e})"))
                .ok();
            let pred = predict(&view, ctx.rect, robot_xy, &self.hull);
            let searches = match worker {
                Some(w) => {
                    let (searches, ns) = w.join().unwrap_or_else(|e| std::panic::resume_unwind(e));
                    crate::profile::charge(ns);
                    searches
                }
                None => searches(),
            };
            (pred, searches)
        })
    }
}

impl GoalStrategy for SealRegions {
    fn choose(&mut self, ctx: &PlanContext<'_>) -> StrategyAnswer {
        let mates = assign::mates(ctx);
        let (pred, searches) = self.predict_and_search(ctx, &mates);
        let gains =
            gain::frontier_gains(ctx, &pred, self.cfg.visit_cap_m2, self.cfg.component_open);
        self.last = Some(pred);
        let far = |i: usize| {
            ctx.path_m(ctx.candidates[i].cell)
                .is_none_or(|p| p > self.cfg.local_m)
        };
        let worthless =
            |i: usize| !gains[i].open && gains[i].gain_m2 < self.cfg.min_gain_m2 && far(i);
        let dropped: Vec<(usize, DropReason)> = (0..gains.len())
            .filter(|&i| worthless(i))
            .map(|i| (i, DropReason::PredictedOccupied))
            .collect();
        let mut bidders =
            assign::bidders_with(ctx, ctx.current_goal, &self.cfg.auction, &mates, searches);
        if self.cfg.own_cell_first {
            own_cell_only(ctx, &mut bidders[0].cost_m, |i| !worthless(i));
        }
        let goals: Vec<(f64, f64)> = ctx
            .candidates
            .iter()
            .map(|c| cell_center(c.cell.0, c.cell.1))
            .collect();
        // A worthless frontier cannot be won (its gain is NaN, so its bid is refused).
        let g: Vec<f64> = (0..gains.len())
            .map(|i| {
                if worthless(i) {
                    f64::NAN
                } else {
                    gains[i].gain_m2
                }
            })
            .collect();
        let award = assign::auction(&bidders, &g, &goals, &self.cfg.auction);
        let hold = award == Some(assign::Award::Hold);
        let won = match award {
            Some(assign::Award::Goal(i, bid)) => Some((i, bid)),
            _ => None,
        };
        let goal = won.map(|(i, bid)| {
            let c = &ctx.candidates[i];
            let region = !gains[i].open && gains[i].predicted_cells > 0;
            GoalChoice {
                cell: c.cell,
                look: LookAt::ClusterNormal(c.cluster),
                source: if region {
                    GoalSource::Region
                } else {
                    GoalSource::Frontier
                },
                terms: GoalTerms {
                    path_m: ctx.path_m(c.cell),
                    gain: Some(gains[i].gain_m2),
                    overlap: None,
                    utility: Some(bid),
                },
            }
        });
        let dropped = if hold {
            // Everything eligible is a teammate's: say so for each candidate left.
            let mut all = dropped;
            all.extend(
                (0..gains.len())
                    .filter(|&i| !worthless(i))
                    .map(|i| (i, DropReason::Taken)),
            );
            all
        } else {
            dropped
        };
        StrategyAnswer {
            goal,
            dropped,
            hold,
        }
    }

    fn hull_config(&self) -> Option<HullConfig> {
        Some(self.hull)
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

/// Keeps this robot's path costs only for the candidates in its own Voronoi cell of the
/// team, when at least one `eligible` candidate there is reachable (else leaves them all).
/// Only teammates on their way somewhere (an announced goal) take part: a done teammate's
/// cell would otherwise shift with this robot's position and make its goal flip between
/// far frontiers (generated maze 1003).
fn own_cell_only(
    ctx: &PlanContext<'_>,
    cost_m: &mut [Option<f64>],
    eligible: impl Fn(usize) -> bool,
) {
    let teammates = super::voronoi::teammates(ctx.neighbours.iter().filter(|n| n.goal.is_some()));
    let me = (u32::MAX, (ctx.pose.x_m, ctx.pose.y_m));
    let mine: Vec<bool> = ctx
        .candidates
        .iter()
        .map(|c| {
            super::voronoi::in_own_cell(
                cell_center(c.cell.0, c.cell.1),
                me,
                &teammates,
                super::voronoi::COMM_RANGE_M,
            )
        })
        .collect();
    let any = (0..cost_m.len()).any(|i| mine[i] && eligible(i) && cost_m[i].is_some());
    if any {
        for (i, c) in cost_m.iter_mut().enumerate() {
            if !mine[i] {
                *c = None;
            }
        }
    }
}
