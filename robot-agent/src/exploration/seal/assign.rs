//! The team's goal assignment as this robot sees it: a greedy auction over the eligible
//! frontiers of its fused map, with every teammate whose position it knows as a bidder.
//!
//! A bid is `gain_weight·gain − path` (m). This robot's paths come from its own Dijkstra
//! field; the nearest `max_searches` teammates get a Dijkstra of their own on the same
//! costmap, farther ones a straight-line estimate times `detour_factor`. A teammate bids
//! `commit_bonus_m` more for the frontier it has announced (it is going there whatever this
//! robot computes), this robot `hysteresis_m` more for its current goal. The best bid of all
//! wins its frontier; the winner leaves the auction and the gains of frontiers within
//! `sensor_range_m` of the won one shrink by the chance the winner sees them
//! (`× d / range`, Burgard et al. 2005). The auction stops when this robot wins; if every
//! frontier is taken first, it bids again on the taken ones (a team larger than the number
//! of frontiers shares them).

use ipc_types::tiles::CELL_M;

use super::super::strategy::PlanContext;
use crate::mapping::{cell_center, cell_of};
use crate::planning::dijkstra;

/// Auction parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AuctionConfig {
    /// Metres of travel one m² of predicted gain is worth. Default 0.25.
    pub gain_weight: f64,
    /// Teammates (nearest first) whose path costs get a Dijkstra. Default 3.
    pub max_searches: usize,
    /// Straight-line estimate factor for the other teammates. Default 1.5.
    pub detour_factor: f64,
    /// Bonus of a teammate's announced frontier (m). Default 3.
    pub commit_bonus_m: f64,
    /// Bonus of this robot's current goal (m). Default 1.
    pub hysteresis_m: f64,
    /// Radius of the visibility discount (m). Default 3.
    pub sensor_range_m: f64,
    /// A teammate's announced goal within this of a frontier's goal cell names it (m).
    /// Default 1.
    pub commit_radius_m: f64,
}

impl Default for AuctionConfig {
    fn default() -> Self {
        Self {
            gain_weight: 0.25,
            max_searches: 3,
            detour_factor: 1.5,
            commit_bonus_m: 3.0,
            hysteresis_m: 1.0,
            sensor_range_m: 3.0,
            commit_radius_m: 1.0,
        }
    }
}

/// A bidder: path cost (m) to every candidate, and the candidate it is committed to.
#[derive(Debug, Clone, PartialEq)]
pub struct Bidder {
    pub me: bool,
    pub cost_m: Vec<Option<f64>>,
    /// Candidate index whose bid gets the commitment (teammates) or hysteresis (me) bonus.
    pub favourite: Option<usize>,
}

/// The bidders: this robot first, then every teammate with a known position.
pub fn bidders(
    ctx: &PlanContext<'_>,
    current_goal: Option<(f64, f64)>,
    cfg: &AuctionConfig,
) -> Vec<Bidder> {
    let goals: Vec<(f64, f64)> = ctx
        .candidates
        .iter()
        .map(|c| cell_center(c.cell.0, c.cell.1))
        .collect();
    // A goal names the candidate whose frontier passes nearest to it (within the radius): a
    // cluster's goal cell moves as the robot approaches and the map grows, its cells stay.
    let named = |p: Option<(f64, f64)>| -> Option<usize> {
        let p = p.filter(|p| p.0.is_finite() && p.1.is_finite())?;
        let (i, d) = ctx
            .candidates
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let d = ctx.clusters[c.cluster]
                    .members
                    .iter()
                    .map(|&(m, _)| {
                        let q = cell_center(m.0, m.1);
                        (q.0 - p.0).hypot(q.1 - p.1)
                    })
                    .fold(f64::INFINITY, f64::min);
                (i, d)
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        (d <= cfg.commit_radius_m).then_some(i)
    };
    let mut out = vec![Bidder {
        me: true,
        cost_m: ctx.candidates.iter().map(|c| ctx.path_m(c.cell)).collect(),
        favourite: named(current_goal),
    }];
    let me = (ctx.pose.x_m, ctx.pose.y_m);
    // (distance from me, position, announced goal)
    type Mate = (f64, (f64, f64), Option<(f64, f64)>);
    let mut mates: Vec<Mate> = ctx
        .team
        .iter()
        .filter_map(|n| n.pose.filter(|p| p.is_finite()).map(|p| (p, n.goal)))
        .map(|(p, g)| ((p.x_m - me.0).hypot(p.y_m - me.1), (p.x_m, p.y_m), g))
        .collect();
    mates.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (k, (_, at, goal)) in mates.into_iter().enumerate() {
        let field = (k < cfg.max_searches)
            .then(|| cell_of(at.0, at.1))
            .flatten()
            .and_then(|c| dijkstra(ctx.costmap, c, 8));
        let cost_m = match &field {
            Some(f) => ctx
                .candidates
                .iter()
                .map(|c| f.distance(c.cell.0, c.cell.1).map(|d| d as f64 * CELL_M))
                .collect(),
            None => goals
                .iter()
                .map(|g| Some((g.0 - at.0).hypot(g.1 - at.1) * cfg.detour_factor))
                .collect(),
        };
        out.push(Bidder {
            me: false,
            cost_m,
            favourite: named(goal),
        });
    }
    out
}

/// The greedy auction (see the module docs): the candidate this robot wins, with its bid.
pub fn auction(
    bidders: &[Bidder],
    gains_m2: &[f64],
    goals: &[(f64, f64)],
    cfg: &AuctionConfig,
) -> Option<(usize, f64)> {
    let n = gains_m2.len();
    let mut gain = gains_m2.to_vec();
    let mut taken = vec![false; n];
    let mut active: Vec<usize> = (0..bidders.len()).collect();
    let bid = |b: &Bidder, c: usize, gain: &[f64]| -> Option<f64> {
        let cost = b.cost_m.get(c).copied().flatten()?;
        let bonus = match (b.favourite == Some(c), b.me) {
            (true, true) => cfg.hysteresis_m,
            (true, false) => cfg.commit_bonus_m,
            _ => 0.0,
        };
        let v = cfg.gain_weight * gain[c] - cost + bonus;
        v.is_finite().then_some(v)
    };
    loop {
        let mut best: Option<(usize, usize, f64)> = None;
        for (k, &bi) in active.iter().enumerate() {
            for c in (0..n).filter(|&c| !taken[c]) {
                if let Some(v) = bid(&bidders[bi], c, &gain) {
                    if best.is_none_or(|b| v > b.2) {
                        best = Some((k, c, v));
                    }
                }
            }
        }
        let Some((k, c, v)) = best else {
            break;
        };
        if bidders[active[k]].me {
            return Some((c, v));
        }
        active.remove(k);
        taken[c] = true;
        discount(&mut gain, goals, c, cfg.sensor_range_m);
    }
    // Every frontier went to a teammate first: share, with the discounted gains.
    let me = bidders.iter().find(|b| b.me)?;
    (0..n)
        .filter_map(|c| bid(me, c, &gain).map(|v| (c, v)))
        .fold(None, |best: Option<(usize, f64)>, (c, v)| match best {
            Some(b) if b.1 >= v => Some(b),
            _ => Some((c, v)),
        })
}

/// Shrinks the gains near a won frontier by the chance its winner sees them.
fn discount(gain: &mut [f64], goals: &[(f64, f64)], won: usize, range_m: f64) {
    if !(range_m.is_finite() && range_m > 0.0) {
        return;
    }
    let g = goals[won];
    for (c, v) in gain.iter_mut().enumerate() {
        let d = (goals[c].0 - g.0).hypot(goals[c].1 - g.1);
        if d < range_m {
            *v *= d / range_m;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bidder(me: bool, cost: &[f64]) -> Bidder {
        Bidder {
            me,
            cost_m: cost.iter().map(|&c| Some(c)).collect(),
            favourite: None,
        }
    }

    #[test]
    fn a_nearer_teammate_takes_the_shared_nearest_frontier() {
        // Two frontiers 10 m apart; both robots are nearest to frontier 0, the teammate more
        // so: this robot goes to frontier 1.
        let goals = [(0.0, 0.0), (10.0, 0.0)];
        let cfg = AuctionConfig::default();
        let me = bidder(true, &[3.0, 6.0]);
        let mate = bidder(false, &[1.0, 9.0]);
        assert_eq!(
            auction(std::slice::from_ref(&me), &[0.0, 0.0], &goals, &cfg).map(|w| w.0),
            Some(0)
        );
        assert_eq!(
            auction(&[me, mate], &[0.0, 0.0], &goals, &cfg).map(|w| w.0),
            Some(1)
        );
    }

    #[test]
    fn an_announced_goal_is_left_to_its_teammate_and_gains_matter() {
        let goals = [(0.0, 0.0), (10.0, 0.0)];
        let cfg = AuctionConfig::default();
        let me = bidder(true, &[1.0, 2.5]);
        let mut mate = bidder(false, &[2.0, 9.0]);
        // Nearer to frontier 0 than the teammate: it is mine …
        assert_eq!(
            auction(&[me.clone(), mate.clone()], &[0.0, 0.0], &goals, &cfg).map(|w| w.0),
            Some(0)
        );
        // … unless the teammate announced it.
        mate.favourite = Some(0);
        assert_eq!(
            auction(&[me.clone(), mate], &[0.0, 0.0], &goals, &cfg).map(|w| w.0),
            Some(1)
        );
        // Alone, a large predicted region outweighs a little travel.
        assert_eq!(
            auction(&[me], &[0.0, 20.0], &goals, &cfg).map(|w| w.0),
            Some(1)
        );
    }

    #[test]
    fn more_robots_than_frontiers_share_and_unreachable_never_wins() {
        let goals = [(0.0, 0.0)];
        let cfg = AuctionConfig::default();
        let me = bidder(true, &[5.0]);
        let mate = bidder(false, &[1.0]);
        assert_eq!(
            auction(&[me, mate], &[1.0], &goals, &cfg).map(|w| w.0),
            Some(0)
        );
        let blocked = Bidder {
            me: true,
            cost_m: vec![None],
            favourite: None,
        };
        assert_eq!(auction(&[blocked], &[1.0], &goals, &cfg), None);
    }
}
