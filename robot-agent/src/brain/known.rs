//! Cells the costmap has seen known: once a cell of the fused map is known (free,
//! uncertain or occupied) it no longer counts as unknown for frontiers, even when the
//! fused view later says unknown again.
//!
//! Why: the fused view is not monotone. A neighbour's frame is re-solved every few
//! seconds and its tiles move by centimetres, a GP cell's belief hovers at θ, a teammate's
//! tile is replaced by a newer one — and at the edge of what is known cells flip between
//! unknown and known from one replan to the next. The frontier clusters made of them come
//! and go, and a robot heading for one 4 m away turns to another 25 m away when it
//! vanishes and back when it returns (generated tuning house 1000, nearest-frontier: after
//! 97 % was explored, 1200–1500 s per robot on such goals and 2–10 goals reached in
//! 1800 s). Exploration only ever adds knowledge, so the frontier rule may keep it.
//!
//! The planner is unaffected (an unknown and an uncertain cell cost the same); only the
//! frontier rule, the enclosed-pocket test and the look counter read the difference.
//! One bit per cell over the map's extent.
//!
//! Teammates' knowledge enters too (issue 15): a robot shares a [`KnownSummary`] of these
//! bits — its own map's and the fused teammates' maps' — and a receiver marks the cells it
//! covers ([`KnownCells::mark_summary`]) in a second set, the cells it was told of. Knowing
//! is idempotent, so what a robot fused from one teammate reaches the next one it meets —
//! knowledge travels beyond radio range without a relayed map being fused twice. Told
//! cells are not passed on: one hop, so a wrong frame misplaces knowledge once.

use ipc_types::knownwire::KnownSummary;
use ipc_types::Pose2;

use ipc_types::tiles::CELL_M;

use crate::mapping::{cell_center, CellRect};
use crate::planning::{CellClass, Costmap};

/// Side of a summary block in cells (0.2 m).
pub const SUMMARY_BLOCK_CELLS: i64 = 4;
/// Blocks of margin a summary leaves at the edge of the known (2: 0.4–0.6 m; one block
/// left 1.4 % of the office s4040 unexplored with 6 robots, whose own poses were up to
/// 1 m off).
pub const SUMMARY_MARGIN_BLOCKS: usize = 2;

impl super::Brain {
    /// Whether cell (gx, gy) of the own frame has been known (own, fused or told).
    pub fn known_cell(&self, gx: i64, gy: i64) -> bool {
        self.known.get(gx, gy) || self.told.get(gx, gy)
    }

    /// Whether cell (gx, gy) is known only because a teammate's summary told of it.
    pub fn told_only(&self, gx: i64, gy: i64) -> bool {
        self.told.get(gx, gy) && !self.known.get(gx, gy)
    }

    /// What this robot knows from its own map and the teammates' maps it fused, for
    /// teammates (issue 15); `None` while nothing is known or known cells are not kept.
    /// What teammates' summaries told it is left out: knowledge goes one hop, so a wrong
    /// frame misplaces it once, not again at every robot it reaches.
    pub fn known_summary(&self) -> Option<KnownSummary> {
        self.cfg
            .known_memory
            .then(|| self.known.summary())
            .flatten()
    }

    /// Marks a teammate's knowledge as told here (its cells are no frontiers), placed by
    /// `t` (`odom_self_from_odom_j`). Returns the cells it newly made known (told and not
    /// known from the own or fused maps).
    pub fn mark_known_summary(&mut self, s: &KnownSummary, t: &Pose2) -> usize {
        if !self.cfg.known_memory {
            return 0;
        }
        let bounds = self.map.bounds();
        let known = &self.known;
        self.told
            .mark_summary_counting(s, t, bounds, |gx, gy| !known.get(gx, gy))
    }

    /// Marks the cells the costmap knows, except those it knows only because a summary
    /// told it (they stay out of [`Self::known_summary`]).
    pub(super) fn mark_known(&mut self, cm: &Costmap) {
        let bounds = self.map.bounds();
        let (known, told, map) = (&mut self.known, &self.told, &self.map);
        known.mark_where(cm, bounds, |gx, gy| {
            !told.get(gx, gy) || map.fused_cell(gx, gy) != 0
        });
    }
}

/// One bit per map cell: known at some replan.
#[derive(Debug, Clone, Default)]
pub struct KnownCells {
    rect: Option<CellRect>,
    width: usize,
    bits: Vec<u64>,
}

impl KnownCells {
    /// Whether the cell has been known.
    #[inline]
    pub fn get(&self, gx: i64, gy: i64) -> bool {
        self.index(gx, gy)
            .is_some_and(|i| self.bits[i / 64] >> (i % 64) & 1 == 1)
    }

    /// Marks every cell the costmap does not class unknown; `bounds` is the map's extent
    /// (allocated at the first call).
    #[cfg(test)]
    pub fn mark(&mut self, cm: &Costmap, bounds: CellRect) {
        self.mark_where(cm, bounds, |_, _| true);
    }

    /// [`Self::mark`] for the cells `keep` accepts.
    pub fn mark_where(
        &mut self,
        cm: &Costmap,
        bounds: CellRect,
        mut keep: impl FnMut(i64, i64) -> bool,
    ) {
        self.allocate(bounds);
        for i in 0..cm.width() * cm.height() {
            if cm.class_at(i) == CellClass::Unknown {
                continue;
            }
            let (gx, gy) = cm.cell_of_index(i);
            if !keep(gx, gy) {
                continue;
            }
            if let Some(j) = self.index(gx, gy) {
                self.bits[j / 64] |= 1 << (j % 64);
            }
        }
    }

    /// What is known, for teammates: the blocks of [`SUMMARY_BLOCK_CELLS`] whose cells are
    /// all known and whose neighbouring blocks out to [`SUMMARY_MARGIN_BLOCKS`] are too. The
    /// margin (0.4–0.6 m) keeps a receiver that places the summary a little off from
    /// covering a frontier at the edge of this robot's knowledge. `None` while no block
    /// qualifies.
    pub fn summary(&self) -> Option<KnownSummary> {
        let r = self.rect?;
        let b = SUMMARY_BLOCK_CELLS;
        let (bx0, by0) = (r.min_gx.div_euclid(b), r.min_gy.div_euclid(b));
        let bw = (r.max_gx.div_euclid(b) - bx0 + 1) as usize;
        let bh = (r.max_gy.div_euclid(b) - by0 + 1) as usize;
        let full: Vec<bool> = (0..bw * bh)
            .map(|i| {
                let (bx, by) = (bx0 + (i % bw) as i64, by0 + (i / bw) as i64);
                (0..b * b).all(|c| self.get(bx * b + c % b, by * b + c / b))
            })
            .collect();
        let m = SUMMARY_MARGIN_BLOCKS;
        let d = 2 * m + 1;
        let kept = |x: usize, y: usize| {
            (x >= m && y >= m && x + m < bw && y + m < bh)
                && (0..d * d).all(|k| full[(y + k / d - m) * bw + x + k % d - m])
        };
        let mut bbox: Option<(usize, usize, usize, usize)> = None;
        for y in 0..bh {
            for x in (0..bw).filter(|&x| kept(x, y)) {
                let e = bbox.get_or_insert((x, y, x, y));
                *e = (e.0.min(x), e.1.min(y), e.2.max(x), e.3.max(y));
            }
        }
        let (x0, y0, x1, y1) = bbox?;
        let (w, h) = (
            u16::try_from(x1 - x0 + 1).ok()?,
            u16::try_from(y1 - y0 + 1).ok()?,
        );
        let origin = (
            i32::try_from(bx0 + x0 as i64).ok()?,
            i32::try_from(by0 + y0 as i64).ok()?,
        );
        Some(KnownSummary::from_fn(b as u8, origin, (w, h), |bx, by| {
            kept((bx as i64 - bx0) as usize, (by as i64 - by0) as usize)
        }))
    }

    /// Marks the cells a teammate's summary covers, placed by `t` (`odom_self_from_odom_j`);
    /// `bounds` as in [`Self::mark`]. A cell is marked when its centre, taken into the
    /// teammate's frame, falls in a known block. Returns the cells newly marked.
    #[cfg(test)]
    pub fn mark_summary(&mut self, s: &KnownSummary, t: &Pose2, bounds: CellRect) -> usize {
        self.mark_summary_counting(s, t, bounds, |_, _| true)
    }

    /// [`Self::mark_summary`], counting only the newly marked cells `counts` accepts.
    pub fn mark_summary_counting(
        &mut self,
        s: &KnownSummary,
        t: &Pose2,
        bounds: CellRect,
        counts: impl Fn(i64, i64) -> bool,
    ) -> usize {
        if !t.is_finite() || s.validate().is_err() || s.known_blocks() == 0 {
            return 0;
        }
        self.allocate(bounds);
        let Some(r) = self.rect else {
            return 0;
        };
        let side = s.block_cells as f64 * CELL_M;
        let (x0, y0) = (s.min_bx as f64 * side, s.min_by as f64 * side);
        let (x1, y1) = (x0 + s.width as f64 * side, y0 + s.height as f64 * side);
        let corners =
            [(x0, y0), (x1, y0), (x0, y1), (x1, y1)].map(|(x, y)| t.transform_point(x, y));
        let lo = |f: fn(&(f64, f64)) -> f64| corners.iter().map(f).fold(f64::INFINITY, f64::min);
        let hi =
            |f: fn(&(f64, f64)) -> f64| corners.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
        let cell = |v: f64, min: i64, max: i64| ((v / CELL_M).floor() as i64).clamp(min, max);
        let (gx0, gx1) = (
            cell(lo(|c| c.0), r.min_gx, r.max_gx),
            cell(hi(|c| c.0), r.min_gx, r.max_gx),
        );
        let (gy0, gy1) = (
            cell(lo(|c| c.1), r.min_gy, r.max_gy),
            cell(hi(|c| c.1), r.min_gy, r.max_gy),
        );
        let inv = t.inverse();
        let b = s.block_cells as i64;
        let mut marked = 0;
        for gy in gy0..=gy1 {
            for gx in gx0..=gx1 {
                let (cx, cy) = cell_center(gx, gy);
                let (sx, sy) = inv.transform_point(cx, cy);
                let (sgx, sgy) = ((sx / CELL_M).floor() as i64, (sy / CELL_M).floor() as i64);
                if !s.get(sgx.div_euclid(b), sgy.div_euclid(b)) {
                    continue;
                }
                if let Some(j) = self.index(gx, gy) {
                    if self.bits[j / 64] >> (j % 64) & 1 == 0 {
                        self.bits[j / 64] |= 1 << (j % 64);
                        marked += counts(gx, gy) as usize;
                    }
                }
            }
        }
        marked
    }

    fn allocate(&mut self, bounds: CellRect) {
        if self.rect.is_none() {
            let n = bounds.width() * bounds.height();
            self.rect = Some(bounds);
            self.width = bounds.width();
            self.bits = vec![0; n.div_ceil(64)];
        }
    }

    fn index(&self, gx: i64, gy: i64) -> Option<usize> {
        let r = self.rect.as_ref()?;
        r.contains(gx, gy)
            .then(|| (gy - r.min_gy) as usize * self.width + (gx - r.min_gx) as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::CostmapConfig;

    #[test]
    fn a_cell_once_known_stays_known_and_nothing_else_is() {
        let rect = square(-5, 5);
        let bounds = square(-100, 100);
        let cm = Costmap::build(
            rect,
            &CostmapConfig::default(),
            |x, y| if x == 2 && y == -3 { -40 } else { 0 },
            &[],
        );
        let mut k = KnownCells::default();
        assert!(!k.get(2, -3));
        k.mark(&cm, bounds);
        assert!(k.get(2, -3));
        assert!(!k.get(3, -3) && !k.get(2, -2) && !k.get(1000, 0));
        // Unknown again in a later costmap: still known.
        let later = Costmap::build(rect, &CostmapConfig::default(), |_, _| 0, &[]);
        k.mark(&later, bounds);
        assert!(k.get(2, -3));
    }

    /// Cells `min..=max` in x and y.
    fn square(min: i64, max: i64) -> CellRect {
        CellRect {
            min_gx: min,
            min_gy: min,
            max_gx: max,
            max_gy: max,
        }
    }

    fn bounds() -> CellRect {
        square(-200, 199)
    }

    /// Known cells of a costmap with the cells of `known` known (log-odds −40), the rest
    /// unknown.
    fn known_where(known: impl Fn(i64, i64) -> bool) -> KnownCells {
        let cm = Costmap::build(
            square(-100, 99),
            &CostmapConfig::default(),
            |x, y| if known(x, y) { -40 } else { 0 },
            &[],
        );
        let mut k = KnownCells::default();
        k.mark(&cm, bounds());
        k
    }

    /// Issue 15: the summary covers the known area less a margin of one to two blocks, and
    /// a receiver placing it with the identity marks only cells the sender knows.
    #[test]
    fn a_summary_marks_what_the_sender_knows_less_a_margin() {
        let square = |x: i64, y: i64| (0..40).contains(&x) && (-20..20).contains(&y);
        let sender = known_where(square);
        let s = sender.summary().unwrap();
        assert_eq!(s.block_cells as i64, SUMMARY_BLOCK_CELLS);
        assert_eq!(s.known_blocks(), 6 * 6, "10 × 10 blocks less two rings");
        let mut recv = KnownCells::default();
        let marked = recv.mark_summary(&s, &Pose2::IDENTITY, bounds());
        assert_eq!(marked, 24 * 24);
        for (x, y) in (-60..60).flat_map(|x| (-60..60).map(move |y| (x, y))) {
            let inner = (8..32).contains(&x) && (-12..12).contains(&y);
            assert_eq!(recv.get(x, y), inner, "({x}, {y})");
        }
        assert_eq!(recv.mark_summary(&s, &Pose2::IDENTITY, bounds()), 0);
        assert!(KnownCells::default().summary().is_none());
        assert!(
            known_where(|x, y| (0..16).contains(&x) && (0..16).contains(&y))
                .summary()
                .is_none()
        );
    }

    /// A rotated, shifted placement marks cells whose centres map back into the sender's
    /// known blocks, and about as many as the blocks hold; a non-finite one marks none.
    #[test]
    fn a_placed_summary_follows_the_frame() {
        let sender = known_where(|x, y| (-30..30).contains(&x) && (-10..40).contains(&y));
        let s = sender.summary().unwrap();
        let t = Pose2::new(1.234, -0.77, 0.6);
        let mut recv = KnownCells::default();
        let marked = recv.mark_summary(&s, &t, bounds());
        let area = s.known_blocks() * 16;
        assert!(
            marked.abs_diff(area) * 50 < area,
            "{marked} cells for {area}"
        );
        let inv = t.inverse();
        for (x, y) in (-150..150).flat_map(|x| (-150..150).map(move |y| (x, y))) {
            if recv.get(x, y) {
                let (cx, cy) = cell_center(x, y);
                let (sx, sy) = inv.transform_point(cx, cy);
                let (gx, gy) = ((sx / CELL_M).floor() as i64, (sy / CELL_M).floor() as i64);
                assert!(sender.get(gx, gy), "({x}, {y}) ← ({gx}, {gy})");
            }
        }
        let bad = Pose2::new(f64::NAN, 0.0, 0.0);
        assert_eq!(KnownCells::default().mark_summary(&s, &bad, bounds()), 0);
    }
}
