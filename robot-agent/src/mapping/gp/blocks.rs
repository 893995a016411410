//! Blocks (steps 3–5 of the module docs): the thinned points distributed to the blocks
//! around the robot, exact GP regression per block and Bayesian-committee fusion into the
//! cells.

use ipc_types::frames::Pose2;
use ipc_types::tiles::GP_CELL_M;

use super::training::{select, Scratch};
use super::{GpConfig, GpMap, LocalGp, TrainPoint};

/// The blocks a scan can touch: `nb × nb` blocks of `block_m` from block `(bx0, by0)`.
#[derive(Debug, Clone, Copy)]
struct BlockWindow {
    block_m: f64,
    bx0: i64,
    by0: i64,
    nb: i64,
}

impl BlockWindow {
    /// The block window around the robot at `pose` for beams up to `rmax`.
    fn around(cfg: &GpConfig, pose: Pose2, rmax: f64) -> Self {
        let bc = cfg.block_cells as i64;
        let block_m = bc as f64 * GP_CELL_M;
        let border = cfg.border_m;
        // Block window around the robot.
        let reach = rmax + border + block_m;
        let bx0 = ((pose.x_m - reach) / block_m).floor() as i64;
        let by0 = ((pose.y_m - reach) / block_m).floor() as i64;
        let nb = (2.0 * reach / block_m).ceil() as i64 + 2;
        BlockWindow {
            block_m,
            bx0,
            by0,
            nb,
        }
    }
}

impl GpMap {
    /// Steps 3–5 of the module docs.
    pub(super) fn process_blocks(&mut self, sc: &mut Scratch, pose: Pose2, rmax: f64) {
        let cfg = self.cfg;
        let bc = cfg.block_cells as i64;
        let win = BlockWindow::around(&cfg, pose, rmax);
        let (bx0, by0, nb) = (win.bx0, win.by0, win.nb);
        distribute(sc, &win, cfg.border_m);
        let nslots = (nb * nb) as usize;
        let mut train: Vec<TrainPoint> = Vec::with_capacity(cfg.max_train);
        let mut queries: Vec<(f64, f64)> = Vec::with_capacity((bc * bc) as usize);
        let mut qidx: Vec<usize> = Vec::with_capacity((bc * bc) as usize);
        for slot in 0..nslots {
            let (a, b) = (sc.counts[slot] as usize, sc.counts[slot + 1] as usize);
            if a == b {
                continue;
            }
            let pts = &sc.sorted[a..b];
            let nh = pts.iter().take_while(|p| p.target > 0.0).count();
            select(pts, nh, cfg.max_train, &mut train);
            let bx = bx0 + (slot as i64 % nb);
            let by = by0 + (slot as i64 / nb);
            self.block_queries((bx, by), &mut queries, &mut qidx);
            if queries.is_empty() {
                continue;
            }
            let Some(gp) = LocalGp::fit(&self.kernel, &cfg, &train) else {
                continue;
            };
            let pred = gp.predict(&self.kernel, &queries);
            self.fuse_prediction(&qidx, &pred);
        }
    }

    /// The GP cells of block `(bx, by)` inside the grid: their centres and dense indices.
    fn block_queries(
        &self,
        (bx, by): (i64, i64),
        queries: &mut Vec<(f64, f64)>,
        qidx: &mut Vec<usize>,
    ) {
        let bc = self.cfg.block_cells as i64;
        queries.clear();
        qidx.clear();
        for cy in 0..bc {
            for cx in 0..bc {
                let ggx = bx * bc + cx;
                let ggy = by * bc + cy;
                if let Some(i) = self.gp_index(ggx, ggy) {
                    queries.push((
                        (ggx as f64 + 0.5) * GP_CELL_M,
                        (ggy as f64 + 0.5) * GP_CELL_M,
                    ));
                    qidx.push(i);
                }
            }
        }
    }

    /// Step 5: fuses a block's predictions `(μ, σ²)` into the cells `qidx` by the Bayesian
    /// committee machine, the precision capped at `max_precision_ratio`.
    fn fuse_prediction(&mut self, qidx: &[usize], pred: &[(f64, f64)]) {
        let cfg = self.cfg;
        for (&i, &(mu, var)) in qidx.iter().zip(pred) {
            let var = var.max(1e-6 * cfg.signal_var);
            if var >= cfg.signal_var {
                continue;
            }
            let pl = (cfg.signal_var / var) as f32;
            let mut p = self.prec_at(i) + (pl - 1.0);
            let mut e = self.eta[i] + mu as f32 * pl;
            if p > cfg.max_precision_ratio {
                let s = cfg.max_precision_ratio / p;
                p = cfg.max_precision_ratio;
                e *= s;
            }
            self.store_gp(i, p, e);
        }
    }
}

/// Step 3: every thinned point (bins cleared on the way) goes to each block of `win` whose
/// rectangle grown by `border` contains it; the (block slot, point) pairs are counting-sorted
/// by slot into `sc.sorted`, `sc.counts` holding each slot's offset.
fn distribute(sc: &mut Scratch, win: &BlockWindow, border: f64) {
    let BlockWindow {
        block_m,
        bx0,
        by0,
        nb,
    } = *win;
    sc.pairs.clear();
    let push = |pairs: &mut Vec<(u32, TrainPoint)>, x: f64, y: f64, target: f64| {
        let ax0 = ((x - border) / block_m).floor() as i64 - bx0;
        let ax1 = ((x + border) / block_m).floor() as i64 - bx0;
        let ay0 = ((y - border) / block_m).floor() as i64 - by0;
        let ay1 = ((y + border) / block_m).floor() as i64 - by0;
        for by in ay0.max(0)..=ay1.min(nb - 1) {
            for bx in ax0.max(0)..=ax1.min(nb - 1) {
                pairs.push(((by * nb + bx) as u32, TrainPoint { x, y, target }));
            }
        }
    };
    // Hits first: within a block's list, hits precede free samples.
    for &k in &sc.touched_hits {
        let (d2, x, y) = sc.hit_bins[k as usize];
        if d2.is_finite() {
            push(&mut sc.pairs, x as f64, y as f64, 1.0);
        }
        sc.hit_bins[k as usize].0 = f32::INFINITY;
    }
    for &k in &sc.touched_free {
        let (d2, x, y) = sc.free_bins[k as usize];
        if d2.is_finite() {
            push(&mut sc.pairs, x as f64, y as f64, -1.0);
        }
        sc.free_bins[k as usize].0 = f32::INFINITY;
    }
    // Counting sort by block slot (stable: hits stay before free samples).
    let nslots = (nb * nb) as usize;
    sc.counts.clear();
    sc.counts.resize(nslots + 1, 0);
    for (s, _) in &sc.pairs {
        sc.counts[*s as usize + 1] += 1;
    }
    for s in 0..nslots {
        sc.counts[s + 1] += sc.counts[s];
    }
    let mut fill = sc.counts.clone();
    sc.sorted.clear();
    sc.sorted.resize(
        sc.pairs.len(),
        TrainPoint {
            x: 0.0,
            y: 0.0,
            target: 0.0,
        },
    );
    for (s, p) in &sc.pairs {
        let f = &mut fill[*s as usize];
        sc.sorted[*f as usize] = *p;
        *f += 1;
    }
}
