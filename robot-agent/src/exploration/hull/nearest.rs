//! The goal candidate nearest a point, exactly as a linear scan finds it, from a bucket grid.
//!
//! [`super::regions::find_regions`] gives every region the candidate nearest its centroid;
//! a region that touches no candidate falls back to the nearest of *all* candidates. A
//! linear scan per region made that step quadratic: on a generated 40 m office (82 rooms,
//! 3 robots) `find_regions` and its `hypot` calls were 17 % of an agent's CPU samples
//! (`perf`). [`NearestIndex`] buckets the candidates once and searches rings of buckets
//! outwards, stopping when no unvisited bucket can hold a nearer one. It returns what the
//! scan returns: the first candidate (in list order) of least distance, the distance being
//! the same [`dist`] call on the same cell centre.

use super::geometry::dist;

/// Candidates (cell centres in m, "clear" flags) in a grid of square buckets.
#[derive(Debug)]
pub(super) struct NearestIndex {
    centres: Vec<(f64, f64)>,
    clear: Vec<bool>,
    origin: (f64, f64),
    bucket_m: f64,
    nbx: usize,
    nby: usize,
    /// Bucket `b` holds `members[start[b]..start[b + 1]]`, positions in list order.
    start: Vec<u32>,
    members: Vec<u32>,
}

/// Slack (m) on the rings' lower bound against rounding: a bucket is skipped only when it
/// is farther than the best distance by more than this.
const SLACK_M: f64 = 1e-6;

impl NearestIndex {
    /// Indexes `centres` (with their `clear` flags, same length) in buckets of `bucket_m`.
    pub(super) fn new(centres: Vec<(f64, f64)>, clear: Vec<bool>, bucket_m: f64) -> Self {
        let bucket_m = if bucket_m.is_finite() && bucket_m > 0.0 {
            bucket_m
        } else {
            1.0
        };
        let finite = centres.iter().all(|c| c.0.is_finite() && c.1.is_finite());
        let lo = |f: fn(&(f64, f64)) -> f64| centres.iter().map(f).fold(f64::INFINITY, f64::min);
        let hi =
            |f: fn(&(f64, f64)) -> f64| centres.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
        let (ox, oy) = (lo(|c| c.0), lo(|c| c.1));
        let span = |a: f64, b: f64| -> usize {
            if !(finite && b >= a) {
                return 1;
            }
            (((b - a) / bucket_m).floor() as usize)
                .saturating_add(1)
                .min(1 << 16)
        };
        let (nbx, nby) = (span(ox, hi(|c| c.0)), span(oy, hi(|c| c.1)));
        let mut index = NearestIndex {
            centres,
            clear,
            origin: (ox, oy),
            bucket_m,
            nbx,
            nby,
            start: Vec::new(),
            members: Vec::new(),
        };
        if !finite {
            // Every candidate in one bucket: the search degenerates to the linear scan.
            index.nbx = 1;
            index.nby = 1;
        }
        index.fill();
        index
    }

    fn bucket_of(&self, c: (f64, f64)) -> (usize, usize) {
        let b = |v: f64, o: f64, n: usize| -> usize {
            let k = ((v - o) / self.bucket_m).floor();
            if k.is_nan() || k < 0.0 {
                0
            } else {
                (k as usize).min(n - 1)
            }
        };
        (
            b(c.0, self.origin.0, self.nbx),
            b(c.1, self.origin.1, self.nby),
        )
    }

    /// Counting sort of the positions into their buckets (list order kept in each).
    fn fill(&mut self) {
        let nb = self.nbx * self.nby;
        let of: Vec<usize> = self
            .centres
            .iter()
            .map(|&c| {
                let (bx, by) = self.bucket_of(c);
                by * self.nbx + bx
            })
            .collect();
        let mut start = vec![0u32; nb + 1];
        for &b in &of {
            start[b + 1] += 1;
        }
        for b in 0..nb {
            start[b + 1] += start[b];
        }
        let mut next = start.clone();
        let mut members = vec![0u32; of.len()];
        for (pos, &b) in of.iter().enumerate() {
            members[next[b] as usize] = pos as u32;
            next[b] += 1;
        }
        self.start = start;
        self.members = members;
    }

    /// Position of the first candidate of least `dist(centre, c)` (only clear ones when
    /// `need_clear`); `None` when there is none.
    pub(super) fn nearest(&self, c: (f64, f64), need_clear: bool) -> Option<usize> {
        if !(c.0.is_finite() && c.1.is_finite()) || self.centres.len() > u32::MAX as usize {
            return self.scan(c, need_clear);
        }
        let (qx, qy) = self.bucket_of(c);
        let mut best: Option<(f64, usize)> = None;
        let rings = self.nbx.max(self.nby);
        for r in 0..rings {
            self.visit_ring(qx, qy, r, c, need_clear, &mut best);
            // Unvisited buckets are r + 1 or more buckets away from the one holding `c`
            // (clamped into the grid, which brings it no farther from any candidate).
            if let Some((d, _)) = best {
                if r as f64 * self.bucket_m > d + SLACK_M {
                    break;
                }
            }
        }
        best.map(|(_, i)| i)
    }

    fn visit_ring(
        &self,
        qx: usize,
        qy: usize,
        r: usize,
        c: (f64, f64),
        need_clear: bool,
        best: &mut Option<(f64, usize)>,
    ) {
        let (qx, qy, r) = (qx as i64, qy as i64, r as i64);
        let (nx, ny) = (self.nbx as i64, self.nby as i64);
        for by in (qy - r).max(0)..=(qy + r).min(ny - 1) {
            let edge_row = (by - qy).abs() == r;
            let mut bx = (qx - r).max(0);
            while bx <= (qx + r).min(nx - 1) {
                if edge_row || (bx - qx).abs() == r {
                    self.visit_bucket((by * nx + bx) as usize, c, need_clear, best);
                }
                // Inside a ring's middle rows only the two end buckets belong to it.
                bx = if edge_row || bx >= qx + r {
                    bx + 1
                } else {
                    qx + r
                };
            }
        }
    }

    fn visit_bucket(
        &self,
        b: usize,
        c: (f64, f64),
        need_clear: bool,
        best: &mut Option<(f64, usize)>,
    ) {
        let (s, e) = (self.start[b] as usize, self.start[b + 1] as usize);
        for &pos in &self.members[s..e] {
            let pos = pos as usize;
            if need_clear && !self.clear[pos] {
                continue;
            }
            let d = dist(self.centres[pos], c);
            let better = match *best {
                None => true,
                Some((bd, bi)) => d < bd || (d == bd && pos < bi),
            };
            if better {
                *best = Some((d, pos));
            }
        }
    }

    /// The linear scan the index stands for.
    pub(super) fn scan(&self, c: (f64, f64), need_clear: bool) -> Option<usize> {
        let mut best: Option<(f64, usize)> = None;
        for (pos, &centre) in self.centres.iter().enumerate() {
            if need_clear && !self.clear[pos] {
                continue;
            }
            let d = dist(centre, c);
            if best.is_none_or(|(b, _)| d < b) {
                best = Some((d, pos));
            }
        }
        best.map(|(_, i)| i)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cells(v: &[(i32, i32, bool)]) -> (Vec<(f64, f64)>, Vec<bool>) {
        let centres = v
            .iter()
            .map(|&(x, y, _)| crate::mapping::cell_center(x as i64, y as i64))
            .collect();
        (centres, v.iter().map(|&(_, _, c)| c).collect())
    }

    proptest! {
        /// The index returns what the linear scan returns, ties included, for points inside
        /// and outside the candidates' box and any bucket size.
        #[test]
        fn index_agrees_with_the_scan(
            pts in prop::collection::vec((-60i32..60, -60i32..60, any::<bool>()), 0..120),
            qs in prop::collection::vec((-5.0f64..5.0, -5.0f64..5.0), 1..20),
            bucket in 0.05f64..3.0,
            need in any::<bool>(),
        ) {
            let (centres, clear) = cells(&pts);
            let idx = NearestIndex::new(centres, clear, bucket);
            for q in qs {
                prop_assert_eq!(idx.nearest(q, need), idx.scan(q, need));
            }
        }
    }

    #[test]
    fn ties_go_to_the_first_in_list_order() {
        // Cells 9 and -10 are equally far from x = 0; with 0.3 m buckets cell -10 lies one
        // ring out and cell 9 (listed first) two rings out: the later ring must still win.
        let (centres, clear) = cells(&[(9, 0, true), (-10, 0, true)]);
        let idx = NearestIndex::new(centres, clear, 0.3);
        assert_eq!(idx.scan((0.0, 0.0), false), Some(0));
        assert_eq!(idx.nearest((0.0, 0.0), false), Some(0));
    }

    #[test]
    fn clear_only_and_empty_sets() {
        let (centres, clear) = cells(&[(0, 0, false), (50, 50, true)]);
        let idx = NearestIndex::new(centres, clear, 0.5);
        assert_eq!(idx.nearest((0.0, 0.0), true), Some(1));
        assert_eq!(idx.nearest((0.0, 0.0), false), Some(0));
        let empty = NearestIndex::new(Vec::new(), Vec::new(), 0.5);
        assert_eq!(empty.nearest((0.0, 0.0), false), None);
        assert_eq!(empty.nearest((f64::NAN, 0.0), false), None);
    }
}
