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
//! of frontiers shares them) — except, with `hold_when_announced`, those a teammate has
//! announced: when only such frontiers are left the robot holds ([`Award::Hold`]) rather
//! than drive after the teammate to the same last frontier.
//!
//! A frontier within `sweep_m` of a bidder's path gets `sweep_bonus_m` in that bidder's bid:
//! small frontiers passed on the way are cleared then, not left behind as crumbs that cost
//! long trips at the end of a run.

use ipc_types::tiles::CELL_M;

use super::super::strategy::PlanContext;
use crate::mapping::{cell_center, cell_of};
use crate::planning::dijkstra::distances_to;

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
    /// Frontiers whose path from a bidder is at most this (m) get [`Self::sweep_bonus_m`]
    /// in that bidder's bid: a small frontier passed on the way is cleared now instead of
    /// being left behind for a long trip at the end of the run. Default 0 (off). Tried at
    /// 2.5 m (half the lidar's range): on the tuning worlds (generator seeds 1000–1005, run
    /// seed 101) the six mapping times went from 5024 s to 4741 s in sum, but on the
    /// evaluation worlds 2000–2009 the mean went from 794 s to 845 s, so it is not on.
    pub sweep_m: f64,
    /// The bonus of a frontier within [`Self::sweep_m`] (m). Default 5 (the gain of a
    /// whole visit at the default gain weight: near frontiers come first, ranked among
    /// themselves by gain and path).
    pub sweep_bonus_m: f64,
    /// When every frontier went to a teammate, share only those no teammate announced; hold
    /// when none is left. Default false.
    pub hold_when_announced: bool,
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
            sweep_m: 0.0,
            sweep_bonus_m: 5.0,
            hold_when_announced: false,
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

/// A teammate as a bidder: its position and announced goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mate {
    pub at: (f64, f64),
    pub goal: Option<(f64, f64)>,
}

/// The teammates with a known position, nearest first (the bidding order).
pub fn mates(ctx: &PlanContext<'_>) -> Vec<Mate> {
    let me = (ctx.pose.x_m, ctx.pose.y_m);
    let mut mates: Vec<(f64, Mate)> = ctx
        .team
        .iter()
        .filter_map(|n| n.pose.filter(|p| p.is_finite()).map(|p| (p, n.goal)))
        .map(|(p, goal)| {
            let at = (p.x_m, p.y_m);
            ((at.0 - me.0).hypot(at.1 - me.1), Mate { at, goal })
        })
        .collect();
    mates.sort_by(|a, b| a.0.total_cmp(&b.0));
    mates.into_iter().map(|(_, m)| m).collect()
}

/// The path lengths (cells) from each of the nearest `max_searches` teammates to the
/// candidate cells `cells`, on `costmap`; `None` where no search ran (farther teammates, a
/// position off the costmap). A pure function of its inputs, so it may run beside the
/// rest of the goal choice ([`super::SealRegions`] runs it on a second thread).
pub fn mate_searches(
    costmap: &crate::planning::Costmap,
    mates: &[Mate],
    cells: &[(i64, i64)],
    cfg: &AuctionConfig,
) -> Vec<Option<Vec<Option<f32>>>> {
    mates
        .iter()
        .enumerate()
        .map(|(k, m)| {
            (k < cfg.max_searches)
                .then(|| cell_of(m.at.0, m.at.1))
                .flatten()
                .and_then(|c| distances_to(costmap, c, 8, cells))
        })
        .collect()
}

/// The bidders: this robot first, then every teammate with a known position.
pub fn bidders(
    ctx: &PlanContext<'_>,
    current_goal: Option<(f64, f64)>,
    cfg: &AuctionConfig,
) -> Vec<Bidder> {
    let mates = mates(ctx);
    let cells: Vec<(i64, i64)> = ctx.candidates.iter().map(|c| c.cell).collect();
    let searches = mate_searches(ctx.costmap, &mates, &cells, cfg);
    bidders_with(ctx, current_goal, cfg, &mates, searches)
}

/// [`bidders`] with the teammates and their searches ([`mates`], [`mate_searches`]) given.
pub fn bidders_with(
    ctx: &PlanContext<'_>,
    current_goal: Option<(f64, f64)>,
    cfg: &AuctionConfig,
    mates: &[Mate],
    searches: Vec<Option<Vec<Option<f32>>>>,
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
    let mut searches = searches.into_iter();
    for m in mates {
        let cost_m = match searches.next().flatten() {
            Some(f) => f
                .into_iter()
                .map(|d| d.map(|d| d as f64 * CELL_M))
                .collect(),
            None => goals
                .iter()
                .map(|g| Some((g.0 - m.at.0).hypot(g.1 - m.at.1) * cfg.detour_factor))
                .collect(),
        };
        out.push(Bidder {
            me: false,
            cost_m,
            favourite: named(m.goal),
        });
    }
    out
}

/// What the auction gives this robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Award {
    /// A candidate and the bid that won it (or shared it, when every frontier went to a
    /// teammate first).
    Goal(usize, f64),
    /// Every frontier left is a teammate's announced goal (`hold_when_announced`).
    Hold,
}

impl Award {
    /// The candidate awarded, if any.
    pub fn goal(self) -> Option<usize> {
        match self {
            Award::Goal(c, _) => Some(c),
            Award::Hold => None,
        }
    }
}

/// The greedy auction (see the module docs): the candidate this robot wins, with its bid.
pub fn auction(
    bidders: &[Bidder],
    gains_m2: &[f64],
    goals: &[(f64, f64)],
    cfg: &AuctionConfig,
) -> Option<Award> {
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
        let sweep = if cost <= cfg.sweep_m {
            cfg.sweep_bonus_m
        } else {
            0.0
        };
        let v = cfg.gain_weight * gain[c] - cost + bonus + sweep;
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
            return Some(Award::Goal(c, v));
        }
        active.remove(k);
        taken[c] = true;
        discount(&mut gain, goals, c, cfg.sensor_range_m);
    }
    // Every frontier went to a teammate first: share, with the discounted gains.
    let me = bidders.iter().find(|b| b.me)?;
    let announced = |c: usize| bidders.iter().any(|b| !b.me && b.favourite == Some(c));
    let biddable: Vec<(usize, f64)> = (0..n)
        .filter_map(|c| bid(me, c, &gain).map(|v| (c, v)))
        .collect();
    let shared = biddable
        .iter()
        .filter(|(c, _)| !(cfg.hold_when_announced && announced(*c)))
        .fold(None, |best: Option<(usize, f64)>, &(c, v)| match best {
            Some(b) if b.1 >= v => Some(b),
            _ => Some((c, v)),
        });
    match shared {
        Some((c, v)) => Some(Award::Goal(c, v)),
        None if !biddable.is_empty() => Some(Award::Hold),
        None => None,
    }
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
            auction(std::slice::from_ref(&me), &[0.0, 0.0], &goals, &cfg).and_then(Award::goal),
            Some(0)
        );
        assert_eq!(
            auction(&[me, mate], &[0.0, 0.0], &goals, &cfg).and_then(Award::goal),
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
            auction(&[me.clone(), mate.clone()], &[0.0, 0.0], &goals, &cfg).and_then(Award::goal),
            Some(0)
        );
        // … unless the teammate announced it.
        mate.favourite = Some(0);
        assert_eq!(
            auction(&[me.clone(), mate], &[0.0, 0.0], &goals, &cfg).and_then(Award::goal),
            Some(1)
        );
        // Alone, a large predicted region outweighs a little travel.
        assert_eq!(
            auction(&[me], &[0.0, 20.0], &goals, &cfg).and_then(Award::goal),
            Some(1)
        );
    }

    #[test]
    fn a_small_frontier_passed_on_the_way_is_cleared_first() {
        // A crumb 1.5 m away (little gain) and a whole room 6 m away: by gain alone the room
        // wins and the crumb is left for a long trip later; within the sweep radius the
        // crumb comes first. Beyond the radius the gain decides again.
        let goals = [(1.5, 0.0), (6.0, 0.0)];
        let gains = [0.5, 20.0];
        let mut cfg = AuctionConfig {
            sweep_m: 0.0,
            ..AuctionConfig::default()
        };
        let me = bidder(true, &[1.5, 6.0]);
        assert_eq!(
            auction(std::slice::from_ref(&me), &gains, &goals, &cfg).and_then(Award::goal),
            Some(1)
        );
        cfg.sweep_m = 2.5;
        assert_eq!(
            auction(std::slice::from_ref(&me), &gains, &goals, &cfg).and_then(Award::goal),
            Some(0)
        );
        let far = bidder(true, &[3.0, 6.0]);
        assert_eq!(
            auction(&[far], &gains, &goals, &cfg).and_then(Award::goal),
            Some(1)
        );
    }

    #[test]
    fn the_last_frontier_a_teammate_announced_is_not_doubled_when_holding() {
        // One frontier left, a nearer teammate going there: by default this robot shares it
        // (drives after the teammate); with `hold_when_announced` it holds. A frontier the
        // teammate has not announced is still shared.
        let goals = [(0.0, 0.0)];
        let mut cfg = AuctionConfig::default();
        let me = bidder(true, &[8.0]);
        let mut mate = bidder(false, &[2.0]);
        mate.favourite = Some(0);
        let both = [me.clone(), mate.clone()];
        assert_eq!(
            auction(&both, &[1.0], &goals, &cfg).and_then(Award::goal),
            Some(0)
        );
        cfg.hold_when_announced = true;
        assert_eq!(auction(&both, &[1.0], &goals, &cfg), Some(Award::Hold));
        mate.favourite = None;
        assert_eq!(
            auction(&[me, mate], &[1.0], &goals, &cfg).and_then(Award::goal),
            Some(0)
        );
    }

    #[test]
    fn more_robots_than_frontiers_share_and_unreachable_never_wins() {
        let goals = [(0.0, 0.0)];
        let cfg = AuctionConfig::default();
        let me = bidder(true, &[5.0]);
        let mate = bidder(false, &[1.0]);
        assert_eq!(
            auction(&[me, mate], &[1.0], &goals, &cfg).and_then(Award::goal),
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
