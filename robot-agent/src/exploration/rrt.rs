//! RRT frontier detection and market goal choice, after the rrt_exploration package
//! (Umari & Mukhopadhyay 2017), the `rrt` baseline of the paper's Table I.
//!
//! * Two trees grow on the current map: a **global** tree rooted at the robot's start that
//!   is never reset, and a **local** tree rooted at the robot that is reset to the robot's
//!   position whenever it finds a frontier. Each iteration samples a point uniformly in the
//!   map's bounds, steers from the nearest node by at most `eta_m`, and checks the segment
//!   on the grid: through unknown space → the new point is a frontier point; through an
//!   obstacle → discarded; free → a new node.
//! * Detected points are filtered by **mean shift** (flat kernel of `bandwidth_m`); centres
//!   that are no longer next to unknown space, or sit in an obstacle's inflation, are dropped.
//! * **Market assignment**: a robot's revenue for a point is
//!   `revenue_gain · information_gain − cost`, with the information gain the unknown area
//!   (m²) within `info_radius_m`, the cost the planner's path length (m), and the gain
//!   multiplied by `hysteresis_gain` for points within `hysteresis_radius_m` of the robot
//!   (rrt_exploration's assigner defaults: 3, 1 m, 3 m, 2). Points a neighbour has announced
//!   as its goal are taken.
//!
//! Randomness comes from a seeded SplitMix64, so runs are deterministic.

use ipc_types::tiles::CELL_M;

use super::strategy::{
    GoalChoice, GoalSource, GoalStrategy, GoalTerms, LookAt, PlanContext, StrategyAnswer,
};
use crate::mapping::{cell_center, cell_of};
use crate::planning::{CellClass, Costmap, DistanceField};

/// Parameters (defaults from rrt_exploration's launch files and assigner).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RrtConfig {
    /// Steering step η of both trees.
    pub eta_m: f64,
    /// Tree iterations per call of [`RrtDetector::grow`] and tree.
    pub iterations: usize,
    /// Node cap of the global tree (it is never reset).
    pub max_global_nodes: usize,
    pub bandwidth_m: f64,
    pub info_radius_m: f64,
    pub revenue_gain: f64,
    pub hysteresis_radius_m: f64,
    pub hysteresis_gain: f64,
    /// Points announced by a neighbour within this distance are taken.
    pub taken_radius_m: f64,
    /// Points with less unknown area around them are dropped (rrt_exploration's filter
    /// drops points below an information threshold too).
    pub min_info_gain_m2: f64,
}

impl Default for RrtConfig {
    fn default() -> Self {
        Self {
            eta_m: 0.5,
            iterations: 60,
            max_global_nodes: 1500,
            bandwidth_m: 0.3,
            info_radius_m: 1.0,
            revenue_gain: 3.0,
            hysteresis_radius_m: 3.0,
            hysteresis_gain: 2.0,
            taken_radius_m: 1.0,
            min_info_gain_m2: 0.25,
        }
    }
}

/// Deterministic pseudo-random numbers (SplitMix64).
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// What a segment crosses on the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Segment {
    Free,
    Unknown,
    Blocked,
}

/// Classifies the segment a→b by sampling it at a quarter cell (obstacles win over unknown).
pub fn check_segment(cm: &Costmap, a: (f64, f64), b: (f64, f64)) -> Segment {
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    let steps = ((len / (ipc_types::tiles::CELL_M * 0.25)).ceil() as usize).max(1);
    let mut unknown = false;
    for k in 0..=steps {
        let t = k as f64 / steps as f64;
        let p = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
        let Some((gx, gy)) = cell_of(p.0, p.1) else {
            return Segment::Blocked;
        };
        if !cm.rect().contains(gx, gy) {
            return Segment::Blocked;
        }
        match cm.class(gx, gy) {
            CellClass::Unknown => unknown = true,
            CellClass::Free => {
                if cm.is_lethal(gx, gy) && !unknown {
                    return Segment::Blocked;
                }
            }
            _ => return Segment::Blocked,
        }
        if unknown {
            return Segment::Unknown;
        }
    }
    Segment::Free
}

#[derive(Debug, Clone, Default)]
struct Tree {
    nodes: Vec<(f64, f64)>,
}

impl Tree {
    fn nearest(&self, p: (f64, f64)) -> Option<(f64, f64)> {
        self.nodes.iter().copied().min_by(|a, b| {
            let da = (a.0 - p.0).powi(2) + (a.1 - p.1).powi(2);
            let db = (b.0 - p.0).powi(2) + (b.1 - p.1).powi(2);
            da.total_cmp(&db)
        })
    }
}

/// The two trees and the frontier points they found.
#[derive(Debug, Clone)]
pub struct RrtDetector {
    pub cfg: RrtConfig,
    global: Tree,
    local: Tree,
    rng: SplitMix64,
    detected: Vec<(f64, f64)>,
}

impl RrtDetector {
    pub fn new(cfg: RrtConfig, seed: u64, start: (f64, f64)) -> Self {
        Self {
            cfg,
            global: Tree { nodes: vec![start] },
            local: Tree { nodes: vec![start] },
            rng: SplitMix64::new(seed),
            detected: Vec::new(),
        }
    }

    /// Grows both trees by `cfg.iterations` samples on the current map.
    pub fn grow(&mut self, cm: &Costmap, robot: (f64, f64)) {
        if self.local.nodes.is_empty() {
            self.local.nodes.push(robot);
        }
        let r = cm.rect();
        let cell = ipc_types::tiles::CELL_M;
        let (x0, y0) = (r.min_gx as f64 * cell, r.min_gy as f64 * cell);
        let (x1, y1) = ((r.max_gx + 1) as f64 * cell, (r.max_gy + 1) as f64 * cell);
        for _ in 0..self.cfg.iterations {
            for local in [false, true] {
                let sample = (
                    x0 + (x1 - x0) * self.rng.unit(),
                    y0 + (y1 - y0) * self.rng.unit(),
                );
                let tree = if local { &self.local } else { &self.global };
                let Some(near) = tree.nearest(sample) else {
                    continue;
                };
                let d = (sample.0 - near.0).hypot(sample.1 - near.1);
                let new = if d <= self.cfg.eta_m || d == 0.0 {
                    sample
                } else {
                    let k = self.cfg.eta_m / d;
                    (
                        near.0 + (sample.0 - near.0) * k,
                        near.1 + (sample.1 - near.1) * k,
                    )
                };
                match check_segment(cm, near, new) {
                    Segment::Unknown => {
                        self.detected.push(new);
                        if local {
                            self.local.nodes.clear();
                            self.local.nodes.push(robot);
                        }
                    }
                    Segment::Free => {
                        let tree = if local {
                            &mut self.local
                        } else {
                            &mut self.global
                        };
                        if local || tree.nodes.len() < self.cfg.max_global_nodes {
                            tree.nodes.push(new);
                        }
                    }
                    Segment::Blocked => {}
                }
            }
        }
        // Bound memory: keep the newest detections.
        if self.detected.len() > 4000 {
            let cut = self.detected.len() - 4000;
            self.detected.drain(..cut);
        }
    }

    /// Mean-shift centres of the detected points that are still frontiers on `cm`.
    pub fn frontiers(&mut self, cm: &Costmap) -> Vec<(f64, f64)> {
        // Forget points that are no longer frontiers before clustering.
        self.detected.retain(|&p| still_frontier(cm, p));
        let centres = mean_shift(&self.detected, self.cfg.bandwidth_m);
        centres
            .into_iter()
            .filter(|&p| still_frontier(cm, p))
            .collect()
    }

    pub fn detected(&self) -> usize {
        self.detected.len()
    }
}

/// Unknown space within 0.15 m, and not inside an obstacle.
fn still_frontier(cm: &Costmap, p: (f64, f64)) -> bool {
    let Some((gx, gy)) = cell_of(p.0, p.1) else {
        return false;
    };
    if matches!(cm.class(gx, gy), CellClass::Occupied | CellClass::Uncertain) {
        return false;
    }
    let r = 3;
    (-r..=r).any(|dy| {
        (-r..=r).any(|dx| {
            cm.rect().contains(gx + dx, gy + dy) && cm.class(gx + dx, gy + dy) == CellClass::Unknown
        })
    })
}

/// Flat-kernel mean shift; centres closer than half the bandwidth are merged. Output order
/// is deterministic (sorted).
pub fn mean_shift(points: &[(f64, f64)], bandwidth: f64) -> Vec<(f64, f64)> {
    let bw2 = bandwidth * bandwidth;
    let mut centres: Vec<(f64, f64)> = Vec::new();
    for &start in points {
        let mut c = start;
        for _ in 0..10 {
            let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
            for &q in points {
                if (q.0 - c.0).powi(2) + (q.1 - c.1).powi(2) <= bw2 {
                    sx += q.0;
                    sy += q.1;
                    n += 1;
                }
            }
            if n == 0 {
                break;
            }
            let nc = (sx / n as f64, sy / n as f64);
            let moved = (nc.0 - c.0).hypot(nc.1 - c.1);
            c = nc;
            if moved < 1e-3 {
                break;
            }
        }
        if !centres
            .iter()
            .any(|k| (k.0 - c.0).hypot(k.1 - c.1) < bandwidth * 0.5)
        {
            centres.push(c);
        }
    }
    centres.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    centres
}

/// Unknown area (m²) within `radius` of `p` on the costmap.
pub fn info_gain(cm: &Costmap, p: (f64, f64), radius: f64) -> f64 {
    let Some((gx, gy)) = cell_of(p.0, p.1) else {
        return 0.0;
    };
    let cell = ipc_types::tiles::CELL_M;
    let r = (radius / cell).ceil() as i64;
    let mut n = 0usize;
    for dy in -r..=r {
        for dx in -r..=r {
            if dx * dx + dy * dy > r * r {
                continue;
            }
            let (x, y) = (gx + dx, gy + dy);
            if cm.rect().contains(x, y) && cm.class(x, y) == CellClass::Unknown {
                n += 1;
            }
        }
    }
    n as f64 * cell * cell
}

/// The reachable cell nearest in path cost to `p`, within `radius` of it.
pub fn reachable_near(df: &DistanceField, p: (f64, f64), radius: f64) -> Option<((i64, i64), f32)> {
    let (gx, gy) = cell_of(p.0, p.1)?;
    let r = (radius / ipc_types::tiles::CELL_M).ceil() as i64;
    let mut best: Option<((i64, i64), f32)> = None;
    for dy in -r..=r {
        for dx in -r..=r {
            if dx * dx + dy * dy > r * r {
                continue;
            }
            if let Some(d) = df.distance(gx + dx, gy + dy) {
                let better = match best {
                    None => true,
                    Some((c, bd)) => d < bd || (d == bd && (gy + dy, gx + dx) < (c.1, c.0)),
                };
                if better {
                    best = Some(((gx + dx, gy + dy), d));
                }
            }
        }
    }
    best
}

/// rrt_exploration's revenue of a frontier point for one robot.
pub fn revenue(cfg: &RrtConfig, gain_m2: f64, cost_m: f64, distance_to_robot_m: f64) -> f64 {
    let gain = if distance_to_robot_m <= cfg.hysteresis_radius_m {
        gain_m2 * cfg.hysteresis_gain
    } else {
        gain_m2
    };
    cfg.revenue_gain * gain - cost_m
}

/// The `rrt` strategy: the trees' frontier points, chosen by market revenue; where no point
/// bids, the nearest-frontier choice. The frontier clusters alone decide when exploration
/// is over (no reachable frontier left).
#[derive(Debug, Clone)]
pub struct RrtMarket {
    cfg: RrtConfig,
    seed: u64,
    /// The trees, created at the first replan (rooted at the robot's position then).
    detector: Option<RrtDetector>,
}

impl RrtMarket {
    pub fn new(cfg: RrtConfig, seed: u64) -> Self {
        RrtMarket {
            cfg,
            seed,
            detector: None,
        }
    }
}

impl GoalStrategy for RrtMarket {
    fn choose(&mut self, ctx: &PlanContext<'_>) -> StrategyAnswer {
        self.choose_goal(ctx).into()
    }

    fn clone_box(&self) -> Box<dyn GoalStrategy> {
        Box::new(self.clone())
    }
}

impl RrtMarket {
    fn choose_goal(&mut self, ctx: &PlanContext<'_>) -> Option<GoalChoice> {
        let rcfg = self.cfg;
        let robot = (ctx.pose.x_m, ctx.pose.y_m);
        let seed = self.seed;
        let det = self
            .detector
            .get_or_insert_with(|| RrtDetector::new(rcfg, seed ^ 0x5eed, robot));
        det.grow(ctx.costmap, robot);
        let points = det.frontiers(ctx.costmap);
        let others = ctx.neighbour_points();
        // (revenue, goal cell, frontier point, terms)
        type Bid = (f64, (i64, i64), (f64, f64), GoalTerms);
        let mut market: Option<Bid> = None;
        for p in points {
            if others
                .iter()
                .any(|o| (o.0 - p.0).hypot(o.1 - p.1) <= rcfg.taken_radius_m)
                || ctx.blacklisted(p)
            {
                continue;
            }
            let Some((cell, d)) = reachable_near(ctx.dist, p, 0.5) else {
                continue;
            };
            if ctx.blacklisted(cell_center(cell.0, cell.1)) {
                continue;
            }
            let dist = (p.0 - robot.0).hypot(p.1 - robot.1);
            let gain = info_gain(ctx.costmap, p, rcfg.info_radius_m);
            if gain < rcfg.min_info_gain_m2 {
                continue;
            }
            let r = revenue(&rcfg, gain, d as f64 * CELL_M, dist);
            if market.is_none_or(|m| r > m.0) {
                let terms = GoalTerms {
                    path_m: Some(d as f64 * CELL_M),
                    gain: Some(gain),
                    overlap: None,
                    utility: Some(r),
                };
                market = Some((r, cell, p, terms));
            }
        }
        match market {
            Some((_, cell, p, terms)) => {
                let c = cell_center(cell.0, cell.1);
                Some(GoalChoice {
                    cell,
                    look: LookAt::Yaw((p.1 - c.1).atan2(p.0 - c.0)),
                    source: GoalSource::Market,
                    terms,
                })
            }
            None => ctx.nearest_frontier(GoalSource::Fallback),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::CellRect;
    use crate::planning::{dijkstra, CostmapConfig};

    /// A 4 m × 2 m world: the left half known free, the right half unknown, walls around.
    fn half_known() -> Costmap {
        let rect = CellRect {
            min_gx: 0,
            min_gy: 0,
            max_gx: 79,
            max_gy: 39,
        };
        Costmap::build(
            rect,
            &CostmapConfig::default(),
            |x, y| {
                if x == 0 || y == 0 || y == 39 || x == 79 {
                    100
                } else if x < 40 {
                    -50
                } else {
                    0
                }
            },
            &[],
        )
    }

    #[test]
    fn segments_are_classified() {
        let cm = half_known();
        assert_eq!(check_segment(&cm, (0.5, 1.0), (1.5, 1.0)), Segment::Free);
        assert_eq!(check_segment(&cm, (1.5, 1.0), (2.5, 1.0)), Segment::Unknown);
        assert_eq!(
            check_segment(&cm, (0.5, 1.0), (-0.5, 1.0)),
            Segment::Blocked
        );
    }

    #[test]
    fn trees_find_the_frontier_and_mean_shift_condenses_it() {
        let cm = half_known();
        let mut d = RrtDetector::new(RrtConfig::default(), 7, (0.5, 1.0));
        for _ in 0..5 {
            d.grow(&cm, (0.5, 1.0));
        }
        assert!(d.detected() > 0);
        let f = d.frontiers(&cm);
        assert!(!f.is_empty());
        // Every centre lies near the known/unknown border at x = 2 m.
        for p in &f {
            assert!((p.0 - 2.0).abs() < 0.6, "{p:?}");
        }
        assert!(
            f.len() < d.detected(),
            "mean shift merges nearby detections"
        );
        // Same seed, same result.
        let mut d2 = RrtDetector::new(RrtConfig::default(), 7, (0.5, 1.0));
        for _ in 0..5 {
            d2.grow(&cm, (0.5, 1.0));
        }
        assert_eq!(d2.frontiers(&cm), f);
    }

    #[test]
    fn mean_shift_merges_clusters() {
        let pts = [
            (0.0, 0.0),
            (0.05, 0.0),
            (0.0, 0.05),
            (3.0, 3.0),
            (3.05, 3.0),
        ];
        let c = mean_shift(&pts, 0.3);
        assert_eq!(c.len(), 2);
    }

    #[test]
    fn revenue_prefers_gain_and_hysteresis() {
        let cfg = RrtConfig::default();
        assert!(revenue(&cfg, 1.0, 2.0, 2.0) > revenue(&cfg, 1.0, 2.0, 4.0));
        assert!(revenue(&cfg, 2.0, 5.0, 5.0) > revenue(&cfg, 1.0, 5.0, 5.0));
        let cm = half_known();
        assert!(info_gain(&cm, (2.5, 1.0), 1.0) > info_gain(&cm, (1.0, 1.0), 1.0));
        let df = dijkstra(&cm, (10, 20), 4).unwrap();
        assert!(reachable_near(&df, (1.9, 1.0), 0.5).is_some());
    }
}
