//! Traversal costmap over (part of) the fused grid.
//!
//! Cell classes from the fused quantised log-odds `q`:
//! * occupied: `q ≥ LOGODDS_OCCUPIED_Q` — inflated by the lethal radius (robot radius +
//!   margin) into impassable cells, plus a soft band out to `soft_radius_m` whose cost decays
//!   quadratically so paths keep off walls;
//! * free: `q < 0` (negative evidence) — base cost 1;
//! * unknown (`q == 0`) or weakly positive (`0 < q < LOGODDS_OCCUPIED_Q`) — traversable at
//!   `unknown_cost` within `unknown_reach_m` of a free cell, so the planner may bridge a
//!   gap the map has not seen yet (a door's cells, a sliver under a table); deeper ones are
//!   impassable. Without the bound a frontier painted outside the building (a wall's gap
//!   in the map, a neighbour's misplaced tiles) was "reachable" through tens of metres of
//!   unknown, and robots drove 60–170 m paths at it until the no-progress clock gave up,
//!   one goal after another (generated tuning warehouse 1002, seal: 600 s of one robot's
//!   run).
//!
//! The costmap covers a rectangle (the observed bounding box plus a margin, clipped to the
//! grid); everything outside it is impassable.

use ipc_types::tiles::{CELL_M, LOGODDS_OCCUPIED_Q};

use crate::mapping::CellRect;
use crate::scratch;

/// Cost of a lethal (impassable) cell.
pub const LETHAL: f32 = f32::INFINITY;

/// Costmap parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostmapConfig {
    /// Robot body radius (m).
    pub robot_radius_m: f64,
    /// Extra clearance added to the radius for the lethal zone (m). Default 0.05.
    pub lethal_margin_m: f64,
    /// Distance from an occupied cell centre where the soft cost reaches 0 (m). Default 0.35.
    pub soft_radius_m: f64,
    /// Extra cost just outside the lethal zone, decaying quadratically to 0 at
    /// `soft_radius_m`. Default 8.
    pub soft_max_cost: f64,
    /// Base cost of unknown / uncertain cells (free cells cost 1). Default 4.
    pub unknown_cost: f64,
    /// Cells added around the observed bounding box. Default 20 (1 m).
    pub margin_cells: i64,
    /// Unknown and uncertain cells farther than this from every free cell are impassable
    /// (m). Default 0.5: gaps up to 1 m are bridged. Infinite: no bound.
    pub unknown_reach_m: f64,
}

impl Default for CostmapConfig {
    fn default() -> Self {
        Self {
            robot_radius_m: 0.105,
            lethal_margin_m: 0.05,
            soft_radius_m: 0.35,
            soft_max_cost: 8.0,
            unknown_cost: 4.0,
            margin_cells: 20,
            unknown_reach_m: 0.5,
        }
    }
}

impl CostmapConfig {
    /// Lethal radius: robot radius + margin.
    pub fn lethal_radius_m(&self) -> f64 {
        self.robot_radius_m + self.lethal_margin_m
    }
}

/// Per-cell classification kept next to the cost (frontier detection needs it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum CellClass {
    /// Never observed.
    Unknown = 0,
    /// Negative evidence (`q < 0`).
    Free = 1,
    /// Observed, weakly positive: neither free nor occupied yet.
    Uncertain = 2,
    /// `q ≥ LOGODDS_OCCUPIED_Q`.
    Occupied = 3,
}

impl CellClass {
    /// The class of a fused quantised value (the rule [`Costmap::build`] applies).
    #[inline]
    pub fn of(v: i8) -> CellClass {
        if v >= LOGODDS_OCCUPIED_Q {
            CellClass::Occupied
        } else if v < 0 {
            CellClass::Free
        } else if v > 0 {
            CellClass::Uncertain
        } else {
            CellClass::Unknown
        }
    }
}

/// Costs over an inclusive rectangle of global cells.
#[derive(Debug, Clone)]
pub struct Costmap {
    rect: CellRect,
    width: usize,
    cost: Vec<f32>,
    class: Vec<CellClass>,
}

impl Drop for Costmap {
    fn drop(&mut self) {
        scratch::give_words(std::mem::take(&mut self.cost));
        scratch::CLASSES.give(std::mem::take(&mut self.class));
    }
}

/// Per cell: unknown or uncertain, and more than `reach` steps (8-connected, through
/// unknown or uncertain cells) from every free cell.
///
/// A breadth-first search seeded with the free cells that touch an open cell: a free cell
/// with none cannot start a path into the unknown, and the layers of a breadth-first search
/// do not depend on the order of its seeds, so skipping them changes no depth.
fn deep_unknown(class: &[CellClass], width: usize, reach: u32) -> Vec<bool> {
    let n = class.len();
    let height = n.checked_div(width).unwrap_or(0);
    let open = |c: CellClass| matches!(c, CellClass::Unknown | CellClass::Uncertain);
    let mut depth = scratch::words(n, u32::MAX);
    let mut queue = std::collections::VecDeque::new();
    for (i, c) in class.iter().enumerate() {
        if *c == CellClass::Free {
            depth[i] = 0;
        }
    }
    if reach > 0 {
        for (i, c) in class.iter().enumerate() {
            if *c == CellClass::Free {
                let mut touches = false;
                for_each_n8(i, width, height, |j| touches |= open(class[j]));
                if touches {
                    queue.push_back(i);
                }
            }
        }
    }
    while let Some(i) = queue.pop_front() {
        let d = depth[i];
        if d >= reach {
            continue;
        }
        for_each_n8(i, width, height, |j| {
            if depth[j] == u32::MAX && open(class[j]) {
                depth[j] = d + 1;
                queue.push_back(j);
            }
        });
    }
    let mut deep = scratch::BOOL.take(n);
    deep.extend(
        class
            .iter()
            .zip(&depth)
            .map(|(c, &d)| open(*c) && d == u32::MAX),
    );
    scratch::give_words(depth);
    deep
}

/// Calls `f` with the index of each 8-neighbour of cell `i` inside a `width` × `height`
/// grid, row by row (dy = −1, 0, 1; dx = −1, 0, 1 in each). Cells off the border take
/// fixed offsets; an iterator chain with a bounds filter per neighbour was, with the rest
/// of [`deep_unknown`], 9 % of an agent's CPU on a 40 m office.
#[inline]
fn for_each_n8(i: usize, width: usize, height: usize, mut f: impl FnMut(usize)) {
    let (x, y) = (i % width, i / width);
    if x > 0 && y > 0 && x + 1 < width && y + 1 < height {
        let (up, down) = (i - width, i + width);
        for j in [up - 1, up, up + 1, i - 1, i + 1, down - 1, down, down + 1] {
            f(j);
        }
        return;
    }
    for dy in -1i64..=1 {
        for dx in -1i64..=1 {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            if (dx, dy) != (0, 0) && nx >= 0 && ny >= 0 && nx < width as i64 && ny < height as i64 {
                f(ny as usize * width + nx as usize);
            }
        }
    }
}

/// Local indices (row-major over `rect`) of the cells whose centre lies within `r` (m) of
/// (`x`, `y`); none for a non-finite or non-positive input.
fn disc_indices(rect: &CellRect, x: f64, y: f64, r: f64) -> Vec<usize> {
    if !(x.is_finite() && y.is_finite() && r.is_finite()) || r <= 0.0 {
        return Vec::new();
    }
    let Some((cx, cy)) = crate::mapping::cell_of(x, y) else {
        return Vec::new();
    };
    let rc = (r / CELL_M).ceil() as i64;
    let w = rect.width() as i64;
    let mut out = Vec::new();
    for gy in cy - rc..=cy + rc {
        for gx in cx - rc..=cx + rc {
            let (px, py) = crate::mapping::cell_center(gx, gy);
            if rect.contains(gx, gy) && (px - x).hypot(py - y) <= r {
                out.push(((gy - rect.min_gy) * w + (gx - rect.min_gx)) as usize);
            }
        }
    }
    out
}

impl Costmap {
    /// Builds the costmap over `rect` from a cell lookup `q(gx, gy)` (fused quantised
    /// log-odds). `extra_lethal` are additional discs (x, y, radius in metres; e.g.
    /// neighbours' bodies) marked impassable.
    pub fn build(
        rect: CellRect,
        cfg: &CostmapConfig,
        q: impl Fn(i64, i64) -> i8,
        extra_lethal: &[(f64, f64, f64)],
    ) -> Costmap {
        let width = rect.width();
        let height = rect.height();
        let n = width * height;
        let mut class = scratch::CLASSES.filled(n, CellClass::Unknown);
        for (ly, row) in class.chunks_mut(width.max(1)).enumerate() {
            let gy = rect.min_gy + ly as i64;
            for (lx, c) in row.iter_mut().enumerate() {
                *c = CellClass::of(q(rect.min_gx + lx as i64, gy));
            }
        }
        let unknown_cost = if cfg.unknown_cost.is_finite() {
            cfg.unknown_cost.max(1.0)
        } else {
            4.0
        };
        let mut cost = scratch::words_with_capacity(n);
        cost.extend(class.iter().map(|c| match c {
            CellClass::Free => 1.0,
            CellClass::Occupied => LETHAL,
            _ => unknown_cost as f32,
        }));

        // Inflation by stamping a precomputed disc kernel around every occupied cell that
        // borders a non-occupied one (interior wall cells cannot be the nearest obstacle).
        let lethal_c = (cfg.lethal_radius_m() / CELL_M).max(0.0);
        let soft_c = (cfg.soft_radius_m / CELL_M).max(lethal_c);
        let reach = soft_c.ceil() as i64;
        let mut kernel: Vec<(i64, i64, f32)> = Vec::new();
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                let d = ((dx * dx + dy * dy) as f64).sqrt();
                if d > soft_c || (dx == 0 && dy == 0) {
                    continue;
                }
                let extra = if d <= lethal_c {
                    LETHAL
                } else {
                    let t = (soft_c - d) / (soft_c - lethal_c).max(1e-9);
                    (cfg.soft_max_cost.max(0.0) * t * t) as f32
                };
                kernel.push((dx, dy, extra));
            }
        }
        // Extra penalty per cell (max over obstacles), added to the base cost at the end.
        let mut penalty = scratch::words(n, 0.0);
        let w = width as i64;
        let h = height as i64;
        let offsets: Vec<i64> = kernel.iter().map(|&(dx, dy, _)| dy * w + dx).collect();
        for ly in 0..h {
            for lx in 0..w {
                if class[(ly * w + lx) as usize] != CellClass::Occupied {
                    continue;
                }
                let border = [(-1, 0), (1, 0), (0, -1), (0, 1)].iter().any(|(dx, dy)| {
                    let (x, y) = (lx + dx, ly + dy);
                    x < 0
                        || y < 0
                        || x >= w
                        || y >= h
                        || class[(y * w + x) as usize] != CellClass::Occupied
                });
                if !border {
                    continue;
                }
                let inside = lx >= reach && ly >= reach && lx + reach < w && ly + reach < h;
                if inside {
                    // The whole disc lies in the window: no bounds test per kernel cell.
                    let at = ly * w + lx;
                    for (&off, &extra) in offsets.iter().zip(&kernel) {
                        let p = &mut penalty[(at + off) as usize];
                        if extra.2 > *p {
                            *p = extra.2;
                        }
                    }
                    continue;
                }
                for &(dx, dy, extra) in &kernel {
                    let (x, y) = (lx + dx, ly + dy);
                    if x < 0 || y < 0 || x >= w || y >= h {
                        continue;
                    }
                    let p = &mut penalty[(y * w + x) as usize];
                    if extra > *p {
                        *p = extra;
                    }
                }
            }
        }
        for &(x, y, r) in extra_lethal {
            for i in disc_indices(&rect, x, y, r) {
                penalty[i] = LETHAL;
            }
        }
        for (c, p) in cost.iter_mut().zip(&penalty) {
            *c += *p;
        }
        scratch::give_words(penalty);
        if cfg.unknown_reach_m.is_finite() {
            let reach = (cfg.unknown_reach_m.max(0.0) / CELL_M).round() as u32;
            let deep = deep_unknown(&class, width, reach);
            for (c, &deep) in cost.iter_mut().zip(&deep) {
                if deep {
                    *c = LETHAL;
                }
            }
            scratch::BOOL.give(deep);
        }
        Costmap {
            rect,
            width,
            cost,
            class,
        }
    }

    /// The covered rectangle.
    pub fn rect(&self) -> CellRect {
        self.rect
    }

    /// Width in cells.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in cells.
    pub fn height(&self) -> usize {
        self.rect.height()
    }

    /// Local index of a global cell, `None` outside.
    #[inline]
    pub fn index(&self, gx: i64, gy: i64) -> Option<usize> {
        self.rect.contains(gx, gy).then(|| {
            ((gy - self.rect.min_gy) as usize) * self.width + (gx - self.rect.min_gx) as usize
        })
    }

    /// Global cell of a local index.
    #[inline]
    pub fn cell_of_index(&self, i: usize) -> (i64, i64) {
        (
            self.rect.min_gx + (i % self.width) as i64,
            self.rect.min_gy + (i / self.width) as i64,
        )
    }

    /// Adds `extra` to the cost of every passable cell whose centre lies within `r_m` of
    /// (`x_m`, `y_m`) (a teammate's body that will have moved on: passable at a price).
    pub fn add_disc_cost(&mut self, x_m: f64, y_m: f64, r_m: f64, extra: f32) {
        if !(extra.is_finite() && extra > 0.0) {
            return;
        }
        for i in disc_indices(&self.rect, x_m, y_m, r_m) {
            if self.cost[i] < LETHAL {
                self.cost[i] += extra;
            }
        }
    }

    /// Cost of entering a cell ([`LETHAL`] when impassable or outside).
    #[inline]
    pub fn cost(&self, gx: i64, gy: i64) -> f32 {
        self.index(gx, gy).map_or(LETHAL, |i| self.cost[i])
    }

    /// Cost by local index.
    #[inline]
    pub fn cost_at(&self, i: usize) -> f32 {
        self.cost[i]
    }

    /// Whether a cell is impassable (or outside).
    #[inline]
    pub fn is_lethal(&self, gx: i64, gy: i64) -> bool {
        self.cost(gx, gy).is_infinite()
    }

    /// Whether a global cell lies inside the costmap's rectangle.
    #[inline]
    pub fn contains(&self, gx: i64, gy: i64) -> bool {
        self.rect.contains(gx, gy)
    }

    /// Class of a cell (`Unknown` outside).
    #[inline]
    pub fn class(&self, gx: i64, gy: i64) -> CellClass {
        self.index(gx, gy)
            .map_or(CellClass::Unknown, |i| self.class[i])
    }

    /// Class by local index.
    #[inline]
    pub fn class_at(&self, i: usize) -> CellClass {
        self.class[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition, computed another way: an open cell's distance (8-connected steps
    /// through open cells) from the nearest free cell, relaxed to a fixed point; deep when
    /// it exceeds `reach`.
    fn deep_unknown_reference(class: &[CellClass], width: usize, reach: u32) -> Vec<bool> {
        let height = class.len() / width;
        let open = |c: CellClass| matches!(c, CellClass::Unknown | CellClass::Uncertain);
        let mut dist: Vec<u64> = class
            .iter()
            .map(|c| if *c == CellClass::Free { 0 } else { u64::MAX })
            .collect();
        let mut changed = true;
        while changed {
            changed = false;
            for i in (0..class.len()).filter(|&i| open(class[i])) {
                let (x, y) = ((i % width) as i64, (i / width) as i64);
                let best = (-1i64..=1)
                    .flat_map(|dy| (-1i64..=1).map(move |dx| (x + dx, y + dy)))
                    .filter(|&(nx, ny)| {
                        nx >= 0 && ny >= 0 && nx < width as i64 && ny < height as i64
                    })
                    .map(|(nx, ny)| dist[ny as usize * width + nx as usize])
                    .min()
                    .unwrap_or(u64::MAX);
                let d = best.saturating_add(1);
                if d < dist[i] {
                    dist[i] = d;
                    changed = true;
                }
            }
        }
        class
            .iter()
            .zip(&dist)
            .map(|(c, &d)| open(*c) && d > reach as u64)
            .collect()
    }

    proptest::proptest! {
        #[test]
        fn deep_unknown_matches_its_definition(
            width in 1usize..24,
            cells in proptest::collection::vec(0u8..4, 1..400),
            reach in 0u32..6,
        ) {
            let n = cells.len() - cells.len() % width;
            proptest::prop_assume!(n > 0);
            let class: Vec<CellClass> = cells[..n]
                .iter()
                .map(|c| match c {
                    0 => CellClass::Unknown,
                    1 => CellClass::Free,
                    2 => CellClass::Uncertain,
                    _ => CellClass::Occupied,
                })
                .collect();
            proptest::prop_assert_eq!(
                deep_unknown(&class, width, reach),
                deep_unknown_reference(&class, width, reach)
            );
        }
    }

    #[test]
    fn inflation_lethal_and_soft() {
        let rect = CellRect {
            min_gx: 0,
            min_gy: 0,
            max_gx: 29,
            max_gy: 29,
        };
        // One occupied cell at (15, 15), everything else free.
        let cm = Costmap::build(
            rect,
            &CostmapConfig::default(),
            |x, y| if (x, y) == (15, 15) { 50 } else { -50 },
            &[],
        );
        assert!(cm.is_lethal(15, 15));
        assert!(cm.is_lethal(18, 15), "3 cells = 0.15 m < 0.155 m");
        assert!(!cm.is_lethal(19, 15));
        assert!(cm.cost(19, 15) > 1.0);
        assert!(cm.cost(19, 15) > cm.cost(21, 15));
        assert_eq!(cm.cost(23, 15), 1.0, "beyond the 0.35 m soft band");
        assert!(cm.is_lethal(-1, 0), "outside is impassable");
        assert_eq!(cm.class(15, 15), CellClass::Occupied);
        assert_eq!(cm.class(0, 0), CellClass::Free);
    }

    #[test]
    fn unknown_far_from_free_space_is_impassable() {
        // Free for x < 10, unknown beyond: with the default 0.5 m reach the unknown is
        // passable out to x = 19 (10 steps) and lethal from x = 20; without a bound it is
        // passable everywhere.
        let rect = CellRect {
            min_gx: 0,
            min_gy: 0,
            max_gx: 39,
            max_gy: 9,
        };
        let q = |x: i64, _y: i64| if x < 10 { -50 } else { 0 };
        let cfg = CostmapConfig::default();
        let cm = Costmap::build(rect, &cfg, q, &[]);
        assert_eq!(cm.cost(19, 5), cfg.unknown_cost as f32);
        assert!(cm.is_lethal(20, 5) && cm.is_lethal(39, 5));
        assert_eq!(
            cm.class(30, 5),
            CellClass::Unknown,
            "still unknown for frontiers"
        );
        let unbounded = CostmapConfig {
            unknown_reach_m: f64::INFINITY,
            ..cfg
        };
        let cm = Costmap::build(rect, &unbounded, q, &[]);
        assert!(!cm.is_lethal(39, 5));
    }

    #[test]
    fn unknown_cost_and_extra_discs() {
        let rect = CellRect {
            min_gx: -10,
            min_gy: -10,
            max_gx: 10,
            max_gy: 10,
        };
        let cfg = CostmapConfig {
            unknown_cost: 4.0,
            ..Default::default()
        };
        let cm = Costmap::build(
            rect,
            &cfg,
            |x, _| if x < 0 { -20 } else { 0 },
            &[(0.0, 0.0, 0.2)],
        );
        assert_eq!(cm.cost(-8, 8), 1.0);
        assert_eq!(cm.cost(8, 8), 4.0);
        assert!(cm.is_lethal(0, 0) && cm.is_lethal(-3, 0));
        assert!(!cm.is_lethal(-6, 0));
    }
}
