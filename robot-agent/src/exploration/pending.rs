//! SEAL's region prediction computed beside the replan (issue 15.3).
//!
//! In lockstep the team waits for its slowest agent, and an agent's heaviest tick is a
//! replan: costmap, Dijkstra, frontiers, then the strategy's choice, whose Algorithm 2
//! prediction ([`super::hull::predict`]) reads the fused map but nothing the planning
//! computes. So the replan reads the prediction's window from the map first
//! ([`super::hull::observe_window`], on the agent's thread) and runs the rest of the
//! prediction on a second thread while it plans; the strategy takes the result when it
//! needs it. The prediction's inputs are the ones the strategy would have used (the same
//! window and robot position, checked), so every run is the same as with the prediction
//! computed inline.

use std::cell::Cell;
use std::thread::{Scope, ScopedJoinHandle};

use super::hull::{predict_observed, HullConfig, HullPrediction, Observation};
use crate::mapping::CellRect;

/// A prediction a strategy may take instead of computing its own.
pub trait PredictionSource {
    /// Whether it was computed for the window `rect` and the robot at `robot_xy`.
    fn covers(&self, rect: CellRect, robot_xy: (f64, f64)) -> bool;
    /// The prediction, moved out (waits for it); `None` once taken, and the strategy
    /// predicts inline again (a replan's second, tight attempt: the same inputs, the same
    /// prediction). Moved, not copied: on a 40 m world it is a megabyte.
    fn take(&self) -> Option<HullPrediction>;
}

impl std::fmt::Debug for dyn PredictionSource + '_ {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("PredictionSource")
    }
}

/// A prediction running on a scoped thread.
pub struct PendingPrediction<'s> {
    rect: CellRect,
    robot_xy: (f64, f64),
    handle: Cell<Option<ScopedJoinHandle<'s, (HullPrediction, u64)>>>,
}

impl<'s> PendingPrediction<'s> {
    /// Starts the rest of the prediction of `obs` (observed on `rect` around `robot_xy`);
    /// `None` when no thread can be started (the strategy then predicts inline).
    pub fn spawn<'e>(
        scope: &'s Scope<'s, 'e>,
        obs: Observation,
        rect: CellRect,
        robot_xy: (f64, f64),
        cfg: HullConfig,
    ) -> Option<Self> {
        let work = move || crate::profile::timed(|| predict_observed(obs, robot_xy, &cfg));
        let handle = match std::thread::Builder::new().spawn_scoped(scope, work) {
            Ok(h) => h,
            Err(e) => {
                tracing::warn!("no thread for the region prediction ({e}); predicting inline");
                return None;
            }
        };
        Some(PendingPrediction {
            rect,
            robot_xy,
            handle: Cell::new(Some(handle)),
        })
    }

    /// Waits for the thread (if nobody has yet) and charges its CPU to the calling stage. A
    /// replan that ends without a choice waits too (the scope joins its threads), which is
    /// why the replan starts a prediction only when the last one had candidates.
    pub fn finish(&self) {
        drop(self.take());
    }
}

impl PredictionSource for PendingPrediction<'_> {
    fn covers(&self, rect: CellRect, robot_xy: (f64, f64)) -> bool {
        self.rect == rect && self.robot_xy == robot_xy
    }

    fn take(&self) -> Option<HullPrediction> {
        let (p, ns) = self
            .handle
            .take()?
            .join()
            .unwrap_or_else(|e| std::panic::resume_unwind(e));
        crate::profile::charge(ns);
        Some(p)
    }
}
