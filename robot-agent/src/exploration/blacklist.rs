//! Goals that failed, excluded for a while: a spot blacklisted again is excluded four times
//! as long, and from its third strike for good — a frontier that two visits could not clear
//! (one the lidar cannot see into, or one left by odometry drift) must not keep the robot,
//! and with it the team, wandering back to it forever.

/// Strikes after which a spot is blacklisted for good.
pub const PERMANENT_STRIKES: u32 = 3;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    point: (f64, f64),
    until_tick: u64,
    /// How many times this spot has been blacklisted.
    strikes: u32,
}

/// Blacklisted points (odom frame). Expired entries stay (inactive) so their strikes are
/// remembered.
#[derive(Debug, Clone, PartialEq)]
pub struct Blacklist {
    /// Points within this distance of an entry are excluded (m).
    radius_m: f64,
    /// First exclusion (ticks); the n-th strike lasts `4^(n−1)` times as long.
    base_ticks: u64,
    entries: Vec<Entry>,
}

impl Blacklist {
    /// An empty blacklist.
    pub fn new(radius_m: f64, base_ticks: u64) -> Blacklist {
        Blacklist {
            radius_m,
            base_ticks,
            entries: Vec::new(),
        }
    }

    /// Excludes the neighbourhood of `point` from `tick` on; returns the strike count.
    pub fn add(&mut self, point: (f64, f64), tick: u64) -> u32 {
        self.add_area(&[point], tick)
    }

    /// Excludes the neighbourhoods of all `points` from `tick` on as one strike: the area
    /// gets one more strike than the most struck entry near any of its points (so a spot
    /// struck before is excluded longer, but the points of one area do not strike each
    /// other). Returns the strike count (0 for no points).
    pub fn add_area(&mut self, points: &[(f64, f64)], tick: u64) -> u32 {
        let r = self.radius_m;
        let points: Vec<(f64, f64)> = points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        if points.is_empty() {
            return 0;
        }
        let strikes = 1 + self
            .entries
            .iter()
            .filter(|b| {
                points
                    .iter()
                    .any(|p| (b.point.0 - p.0).hypot(b.point.1 - p.1) <= r)
            })
            .map(|b| b.strikes)
            .max()
            .unwrap_or(0)
            .min(PERMANENT_STRIKES - 1);
        let until_tick = if strikes >= PERMANENT_STRIKES {
            u64::MAX
        } else {
            tick.saturating_add(self.base_ticks << (2 * (strikes - 1)))
        };
        self.entries.extend(points.into_iter().map(|point| Entry {
            point,
            until_tick,
            strikes,
        }));
        strikes
    }

    /// Radius of an entry (m).
    pub fn radius_m(&self) -> f64 {
        self.radius_m
    }

    /// Whether `p` is excluded at tick `now`.
    pub fn contains(&self, p: (f64, f64), now: u64) -> bool {
        let r = self.radius_m;
        self.entries
            .iter()
            .any(|b| b.until_tick > now && (b.point.0 - p.0).hypot(b.point.1 - p.1) <= r)
    }

    /// Every entry as (point, until tick, strikes), for checkpoints.
    pub fn entries(&self) -> Vec<((f64, f64), u64, u32)> {
        self.entries
            .iter()
            .map(|e| (e.point, e.until_tick, e.strikes))
            .collect()
    }

    /// Restores checkpointed entries (non-finite points are dropped).
    pub fn restore(&mut self, entries: &[((f64, f64), u64, u32)]) {
        self.entries.extend(
            entries
                .iter()
                .filter(|(p, _, _)| p.0.is_finite() && p.1.is_finite())
                .map(|&(point, until_tick, strikes)| Entry {
                    point,
                    until_tick,
                    strikes: strikes.clamp(1, PERMANENT_STRIKES),
                }),
        );
    }

    /// Entries ever added (active or not).
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// No entry was ever added.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strikes_lengthen_the_exclusion_and_the_third_is_permanent() {
        let mut b = Blacklist::new(0.4, 100);
        assert_eq!(b.add((1.0, 1.0), 0), 1);
        assert!(b.contains((1.2, 1.0), 99));
        assert!(!b.contains((1.2, 1.0), 100), "first strike lasts 100 ticks");
        assert!(!b.contains((2.0, 1.0), 0), "outside the radius");
        assert_eq!(b.add((1.1, 1.0), 100), 2);
        assert!(b.contains((1.0, 1.0), 499) && !b.contains((1.0, 1.0), 500));
        assert_eq!(b.add((1.0, 1.1), 500), 3);
        assert!(b.contains((1.0, 1.0), u64::MAX - 1));
        assert_eq!(b.len(), 3);
    }

    #[test]
    fn an_area_is_one_strike_and_remembers_the_strikes_of_any_of_its_points() {
        let mut b = Blacklist::new(0.4, 100);
        let area = [(0.0, 0.0), (0.35, 0.0), (0.7, 0.0)];
        assert_eq!(
            b.add_area(&area, 0),
            1,
            "its points do not strike each other"
        );
        assert!(b.contains((1.0, 0.0), 50) && !b.contains((1.2, 0.0), 50));
        assert!(!b.contains((0.7, 0.0), 100));
        // A later failure next to one of them is the second strike of the whole area.
        assert_eq!(b.add_area(&[(1.0, 0.0), (1.35, 0.0)], 200), 2);
        assert!(b.contains((1.35, 0.0), 599) && !b.contains((1.35, 0.0), 600));
        assert_eq!(b.add_area(&[], 0), 0);
        assert_eq!(b.add_area(&[(f64::NAN, 0.0)], 0), 0);
    }
}
