//! Information gain of a frontier from Algorithm 2's prediction: the GP variance left in
//! the predicted-free space the frontier opens onto.
//!
//! The predicted-free cells of the window (unobserved, inside the linearized hull, not
//! inferred obstacles) are split into 4-connected components once. A frontier cluster opens
//! onto every component that touches one of its members' 8-neighbours; its predicted gain is
//! the sum, over those components, of the fused GP variance ratio σ²/σ²_prior of their cells
//! times the cell area (an unseen cell contributes its whole prior, a half-seen one less),
//! capped at what one visit can reveal (`visit_cap_m2`). A frontier whose unknown side lies
//! outside the predicted hull, or opens onto a component that reaches the hull's boundary
//! (the observations end at lidar range with no wall to extend), opens onto space the
//! prediction knows nothing about: it gets the cap, marked `open`.

use ipc_types::tiles::CELL_M;

use super::super::hull::{HullPrediction, OUTSIDE, PREDICTED_FREE};
use super::super::strategy::PlanContext;
use super::super::N8;
use crate::scratch;

/// Offsets of the two rings around a frontier cell searched for space outside the hull.
const OPEN_RING: [(i64, i64); 24] = {
    let mut out = [(0i64, 0i64); 24];
    let mut k = 0;
    let mut dy = -2;
    while dy <= 2 {
        let mut dx = -2;
        while dx <= 2 {
            if dx != 0 || dy != 0 {
                out[k] = (dx, dy);
                k += 1;
            }
            dx += 1;
        }
        dy += 1;
    }
    out
};

/// The predicted gain of one frontier cluster.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontierGain {
    /// GP variance × area of the predicted-free space behind it, capped (m²).
    pub gain_m2: f64,
    /// Predicted-free cells behind it (uncapped count).
    pub predicted_cells: usize,
    /// Its unknown side leaves the predicted hull.
    pub open: bool,
}

/// Component labels of the predicted-free cells (`u32::MAX` elsewhere) and each
/// component's GP-variance area (m²).
struct Components {
    label: Vec<u32>,
    cells: Vec<usize>,
    area_m2: Vec<f64>,
    /// The component reaches the predicted hull's boundary (space beyond it is unknown to
    /// the prediction) or the window's edge.
    open: Vec<bool>,
}

impl Drop for Components {
    fn drop(&mut self) {
        scratch::give_words(std::mem::take(&mut self.label));
    }
}

fn components(pred: &HullPrediction, var_ratio: &dyn Fn(i64, i64) -> f64) -> Components {
    let r = pred.rect;
    let (w, h) = (r.width(), r.height());
    let mut label = scratch::words(w * h, u32::MAX);
    let (mut cells, mut area_m2, mut open) = (Vec::new(), Vec::new(), Vec::new());
    let cell_area = CELL_M * CELL_M;
    let mut stack = Vec::new();
    for seed in 0..w * h {
        if pred.predicted[seed] != PREDICTED_FREE || label[seed] != u32::MAX {
            continue;
        }
        let id = cells.len() as u32;
        label[seed] = id;
        stack.push(seed);
        let (mut n, mut a, mut o) = (0usize, 0.0, false);
        while let Some(i) = stack.pop() {
            let (lx, ly) = ((i % w) as i64, (i / w) as i64);
            n += 1;
            a += var_ratio(r.min_gx + lx, r.min_gy + ly).clamp(0.0, 1.0) * cell_area;
            o = o
                || OPEN_RING.iter().any(|&(dx, dy)| {
                    let (x, y) = (lx + dx, ly + dy);
                    x < 0
                        || y < 0
                        || x >= w as i64
                        || y >= h as i64
                        || pred.predicted[y as usize * w + x as usize] == OUTSIDE
                });
            for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                let (x, y) = (lx + dx, ly + dy);
                if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                    continue;
                }
                let j = y as usize * w + x as usize;
                if pred.predicted[j] == PREDICTED_FREE && label[j] == u32::MAX {
                    label[j] = id;
                    stack.push(j);
                }
            }
        }
        cells.push(n);
        area_m2.push(a);
        open.push(o);
    }
    Components {
        label,
        cells,
        area_m2,
        open,
    }
}

/// The predicted gain of every candidate of `ctx`, in candidate order.
pub fn frontier_gains(
    ctx: &PlanContext<'_>,
    pred: &HullPrediction,
    visit_cap_m2: f64,
    component_open: bool,
) -> Vec<FrontierGain> {
    let map = ctx.map;
    let var = |gx: i64, gy: i64| -> f64 {
        let (x, y) = crate::mapping::cell_center(gx, gy);
        map.fused_gp_at(x, y).map_or(1.0, |(_, v)| v as f64)
    };
    let comps = components(pred, &var);
    let r = pred.rect;
    let w = r.width();
    let index = |gx: i64, gy: i64| {
        r.contains(gx, gy)
            .then(|| (gy - r.min_gy) as usize * w + (gx - r.min_gx) as usize)
    };
    ctx.candidates
        .iter()
        .map(|c| {
            let mut touched: Vec<u32> = Vec::new();
            let mut open = false;
            for &((gx, gy), _) in &ctx.clusters[c.cluster].members {
                for (dx, dy) in N8 {
                    let Some(i) = index(gx + dx, gy + dy) else {
                        open = true;
                        continue;
                    };
                    if pred.predicted[i] == PREDICTED_FREE {
                        let id = comps.label[i];
                        if !touched.contains(&id) {
                            touched.push(id);
                        }
                    }
                }
                // The hull's boundary is drawn as predicted-occupied cells, so "outside" is
                // looked for one ring further.
                open |= OPEN_RING.iter().any(|&(dx, dy)| {
                    index(gx + dx, gy + dy).is_none_or(|i| pred.predicted[i] == OUTSIDE)
                });
            }
            open |= component_open && touched.iter().any(|&id| comps.open[id as usize]);
            let area: f64 = touched.iter().map(|&id| comps.area_m2[id as usize]).sum();
            let cells = touched.iter().map(|&id| comps.cells[id as usize]).sum();
            FrontierGain {
                gain_m2: if open {
                    visit_cap_m2
                } else {
                    area.min(visit_cap_m2)
                },
                predicted_cells: cells,
                open,
            }
        })
        .collect()
}
