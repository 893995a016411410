//! Training points (steps 1–2 of the module docs): hits and free samples of a scan thinned on
//! two grids into the per-scan scratch, and the per-block selection of step 3.

use ipc_types::frames::Pose2;
use ipc_types::scan::{BeamKind, Scan};
use ipc_types::tiles::GP_CELL_M;

use super::{GpMap, TrainPoint};

/// Per-scan scratch (reused, so a scan allocates only the per-block matrices).
#[derive(Debug, Clone, Default)]
pub(super) struct Scratch {
    /// Hit bins (one per GP cell) over the window around the robot: (d² to centre, x, y).
    pub(super) hit_bins: Vec<(f32, f32, f32)>,
    pub(super) free_bins: Vec<(f32, f32, f32)>,
    pub(super) touched_hits: Vec<u32>,
    pub(super) touched_free: Vec<u32>,
    /// (block slot, point) pairs and the counting-sort output.
    pub(super) pairs: Vec<(u32, TrainPoint)>,
    pub(super) counts: Vec<u32>,
    pub(super) sorted: Vec<TrainPoint>,
    /// Map cells (dense view index) a return ended in this scan, to mark after the update.
    pub(super) hit_cells: Vec<usize>,
    /// Map cells a beam passed through just before its return this scan ([`super::hits`]).
    pub(super) pass_cells: Vec<usize>,
    /// Per beam of the scan: `(sin, cos)` of its heading, where a pass needs it.
    pub(super) trig: Vec<Option<(f64, f64)>>,
}

impl GpMap {
    /// Steps 1–2 of the module docs: thinned hits and free samples in the scratch bins.
    pub(super) fn collect_points(&self, sc: &mut Scratch, pose: Pose2, rmax: f64, scan: &Scan) {
        let cfg = &self.cfg;
        // Bin windows centred on the robot, covering rmax + one bin.
        let hb = GP_CELL_M;
        let fb = cfg.free_bin_m;
        let hn = 2 * ((rmax / hb).ceil() as i64 + 2) + 1;
        let fnn = 2 * ((rmax / fb).ceil() as i64 + 2) + 1;
        let h0x = (pose.x_m / hb).floor() as i64 - hn / 2;
        let h0y = (pose.y_m / hb).floor() as i64 - hn / 2;
        let f0x = (pose.x_m / fb).floor() as i64 - fnn / 2;
        let f0y = (pose.y_m / fb).floor() as i64 - fnn / 2;
        let empty = (f32::INFINITY, 0.0, 0.0);
        if sc.hit_bins.len() < (hn * hn) as usize {
            sc.hit_bins = vec![empty; (hn * hn) as usize];
        }
        if sc.free_bins.len() < (fnn * fnn) as usize {
            sc.free_bins = vec![empty; (fnn * fnn) as usize];
        }
        sc.touched_hits.clear();
        sc.touched_free.clear();
        sc.hit_cells.clear();
        sc.pass_cells.clear();
        let bounds = self.bounds();
        let inside = |x: f64, y: f64| {
            crate::mapping::cell_of(x, y).is_some_and(|(gx, gy)| bounds.contains(gx, gy))
        };
        // Each beam's direction once for both passes (hits, and the free samples of every
        // `free_beam_stride`-th beam): the same `sin_cos` of the same angle either way.
        let stride = cfg.free_beam_stride;
        sc.trig.clear();
        sc.trig.extend(scan.beams().map(|b| {
            let wanted = match b.classify(rmax) {
                BeamKind::Hit(_) => true,
                BeamKind::NoReturn => b.index % stride == 0,
                BeamKind::Invalid => false,
            };
            wanted.then(|| b.heading_rad(pose.yaw_rad).sin_cos())
        }));
        // Hits.
        for b in scan.beams() {
            let BeamKind::Hit(r) = b.classify(rmax) else {
                continue;
            };
            let Some((s, c)) = sc.trig[b.index] else {
                continue;
            };
            // Inside the wall, like the log-odds map ([`crate::mapping::logodds::HIT_NUDGE_M`]).
            let rh = r + crate::mapping::logodds::HIT_NUDGE_M;
            let (x, y) = (pose.x_m + c * rh, pose.y_m + s * rh);
            if !inside(x, y) {
                continue;
            }
            let cell = |t: f64| {
                crate::mapping::cell_of(pose.x_m + c * t, pose.y_m + s * t)
                    .and_then(|(gx, gy)| self.index(gx, gy))
            };
            if let Some(j) = cell(rh) {
                sc.hit_cells.push(j);
                sc.pass_cells.extend(
                    super::hits::pass_samples(r)
                        .filter_map(cell)
                        .filter(|&p| p != j),
                );
            }
            let bx = (x / hb).floor() as i64 - h0x;
            let by = (y / hb).floor() as i64 - h0y;
            if bx < 0 || by < 0 || bx >= hn || by >= hn {
                continue;
            }
            let cx = (bx + h0x) as f64 * hb + 0.5 * hb;
            let cy = (by + h0y) as f64 * hb + 0.5 * hb;
            let d2 = ((x - cx).powi(2) + (y - cy).powi(2)) as f32;
            let k = (by * hn + bx) as usize;
            let slot = &mut sc.hit_bins[k];
            if slot.0.is_infinite() {
                sc.touched_hits.push(k as u32);
            }
            if d2 < slot.0 {
                *slot = (d2, x as f32, y as f32);
            }
        }
        // Free samples.
        let step = cfg.free_step_m;
        for b in scan.beams() {
            if b.index % stride != 0 {
                continue;
            }
            let len = match b.classify(rmax) {
                BeamKind::NoReturn => rmax,
                BeamKind::Hit(r) => r - cfg.free_margin_m,
                BeamKind::Invalid => continue,
            };
            let Some((s, c)) = sc.trig[b.index] else {
                continue;
            };
            let mut t = 0.5 * step;
            while t <= len {
                let (x, y) = (pose.x_m + c * t, pose.y_m + s * t);
                t += step;
                if !inside(x, y) {
                    break;
                }
                let hx = (x / hb).floor() as i64 - h0x;
                let hy = (y / hb).floor() as i64 - h0y;
                if hx >= 0 && hy >= 0 && hx < hn && hy < hn {
                    if sc.hit_bins[(hy * hn + hx) as usize].0.is_finite() {
                        continue;
                    }
                } else {
                    continue;
                }
                let bx = (x / fb).floor() as i64 - f0x;
                let by = (y / fb).floor() as i64 - f0y;
                if bx < 0 || by < 0 || bx >= fnn || by >= fnn {
                    continue;
                }
                let cx = (bx + f0x) as f64 * fb + 0.5 * fb;
                let cy = (by + f0y) as f64 * fb + 0.5 * fb;
                let d2 = ((x - cx).powi(2) + (y - cy).powi(2)) as f32;
                let k = (by * fnn + bx) as usize;
                let slot = &mut sc.free_bins[k];
                if slot.0.is_infinite() {
                    sc.touched_free.push(k as u32);
                }
                if d2 < slot.0 {
                    *slot = (d2, x as f32, y as f32);
                }
            }
        }
    }
}

/// Picks at most `max` training points: hits first (`pts[..nh]`), at least a third free
/// when available, each group evenly decimated.
pub(super) fn select(pts: &[TrainPoint], nh: usize, max: usize, out: &mut Vec<TrainPoint>) {
    out.clear();
    let (hits, free) = pts.split_at(nh);
    let qf = free
        .len()
        .min((max.saturating_sub(hits.len())).max(max / 3));
    let qh = hits.len().min(max - qf);
    for (group, q) in [(hits, qh), (free, qf)] {
        for k in 0..q {
            out.push(group[k * group.len() / q]);
        }
    }
}
