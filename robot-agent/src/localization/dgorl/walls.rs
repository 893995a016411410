//! The walls closure of one solve (map coupling of the RSSI model), memoised per edge and
//! placed-neighbour cell.

use rustc_hash::FxHashMap as HashMap;
use std::cell::RefCell;

use nalgebra::Vector3;

use super::edges::Obs;

/// Entries the memo holds at most; a full memo starts over. An answer is a function of its
/// key alone, so forgetting one only costs asking again — while one solve of the README run
/// grew the memo to ≈ 130 k entries (6.5 MB with the table's growth copy; issue 15: RSS).
/// 7/8 of 32 768: the most a table of 32 768 buckets (1.1 MB) holds before it doubles
/// (2^15 entries took the next doubling, 3.2 MB with the growth copy, the agent's largest
/// heap block at its peak under heaptrack).
const MEMO_MAX: usize = (1 << 15) / 8 * 7;

/// The memo's key (edge, placed-neighbour cell) and its table.
type Memo = HashMap<(usize, i64, i64), f64>;

thread_local! {
    /// The last solve's memo table, emptied: the next solve on this thread fills it again
    /// without growing a table from nothing (each growth step a new allocation, its pages
    /// faulted in, every entry rehashed: 1.4 k of the README run's remaining page faults).
    static SPARE: RefCell<Option<Memo>> = const { RefCell::new(None) };
}

/// A walls closure: wall count between our position and the neighbour's placed position.
pub(super) type WallsFn<'a> = dyn Fn((f64, f64), (f64, f64)) -> f64 + 'a;

/// The walls closure of one solve, memoised per edge and placed-neighbour cell (the closure is
/// asked at the cell centre, so the answer is a function of the key alone: deterministic).
pub(super) struct WallOracle<'a, 'f> {
    f: &'a WallsFn<'f>,
    /// Cell size of the memo; 0 asks the closure at the exact point every time.
    quantum: f64,
    memo: RefCell<Memo>,
}

impl Drop for WallOracle<'_, '_> {
    fn drop(&mut self) {
        let mut memo = std::mem::take(self.memo.get_mut());
        memo.clear();
        // Inside a thread's teardown the slot may be gone: the table is dropped instead.
        if SPARE.try_with(|s| *s.borrow_mut() = Some(memo)).is_err() {
            tracing::trace!("walls memo not kept: the thread is ending");
        }
    }
}

impl<'a, 'f> WallOracle<'a, 'f> {
    pub(super) fn new(f: &'a WallsFn<'f>, quantum: f64) -> Self {
        Self {
            f,
            quantum: if quantum.is_finite() && quantum > 0.0 {
                quantum
            } else {
                0.0
            },
            memo: RefCell::new(
                SPARE
                    .try_with(|s| s.borrow_mut().take())
                    .ok()
                    .flatten()
                    .unwrap_or_default(),
            ),
        }
    }

    fn ask(&self, o: &Obs, q: (f64, f64)) -> f64 {
        let w = (self.f)((o.ox, o.oy), q);
        if w.is_finite() && w >= 0.0 {
            w
        } else {
            o.walls
        }
    }

    /// Wall counts of every edge with the neighbour placed by `x` (the edge's own count where
    /// the closure answers something non-finite or negative).
    pub(super) fn walls_at(&self, obs: &[Obs], x: &Vector3<f64>) -> Vec<f64> {
        let qm = self.quantum;
        let mut memo = self.memo.borrow_mut();
        if memo.len() + obs.len() > MEMO_MAX {
            // Keeps the table (cleared): it is refilled to the same size.
            memo.clear();
        }
        // `place` of every edge under the same `x`: one sin/cos for all of them.
        let (s, c) = x[2].sin_cos();
        obs.iter()
            .enumerate()
            .map(|(i, o)| {
                let q = (x[0] + c * o.px - s * o.py, x[1] + s * o.px + c * o.py);
                if qm == 0.0 {
                    return self.ask(o, q);
                }
                let (gx, gy) = ((q.0 / qm).floor(), (q.1 / qm).floor());
                if !(gx.abs() < 1e15 && gy.abs() < 1e15) {
                    return self.ask(o, q);
                }
                *memo
                    .entry((i, gx as i64, gy as i64))
                    .or_insert_with(|| self.ask(o, ((gx + 0.5) * qm, (gy + 0.5) * qm)))
            })
            .collect()
    }
}
