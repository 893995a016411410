//! The filter's own log-odds scan map ([`super::MapSource::Own`]): seeded from the caller's
//! map after a reset, integrated with every corrected scan at the estimate.

use ipc_types::frames::Pose2;
use ipc_types::scan::Scan;
use ipc_types::tiles::CELL_M;

use super::ParticleFilter;
use crate::localization::OccupancyView;
use crate::mapping::cell_of;

/// Magnitude of the log-odds a seeded cell of the own scan map gets (20: occupied until two
/// misses, free until two hits).
pub(super) const SEED_Q: i8 = 20;

/// The filter's own scan map (a wrapper so that `Debug` does not print a million cells).
#[derive(Clone)]
pub(super) struct ScanMap(pub(super) crate::mapping::LogOddsMap);

impl std::fmt::Debug for ScanMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ScanMap")
            .field("extent_m", &self.0.extent_m())
            .field("observed_cells", &self.0.observed_cells())
            .finish()
    }
}

impl OccupancyView for ScanMap {
    fn cell(&self, gx: i64, gy: i64) -> i8 {
        self.0.cell(gx, gy)
    }
}

impl ParticleFilter {
    /// The own scan map's value of a cell (0 in [`MapSource::Caller`] mode).
    pub fn scan_map_cell(&self, gx: i64, gy: i64) -> i8 {
        self.scan_map.as_ref().map_or(0, |m| m.0.cell(gx, gy))
    }

    /// Copies the caller's map within `seed_radius_m` of `at` into the (empty) own scan map.
    pub(super) fn seed<V: OccupancyView + ?Sized>(&mut self, map: &V, at: Pose2) {
        use ipc_types::tiles::{split_cell, Tile, TileEncoding, TILE_AREA, TILE_CELLS};
        let Some(sm) = self.scan_map.as_mut() else {
            return;
        };
        let Some((gx, gy)) = cell_of(at.x_m, at.y_m) else {
            return;
        };
        let r = (self.cfg.seed_radius_m.clamp(0.0, 100.0) / CELL_M).ceil() as i64;
        let (tx0, _) = split_cell(gx - r);
        let (tx1, _) = split_cell(gx + r);
        let (ty0, _) = split_cell(gy - r);
        let (ty1, _) = split_cell(gy + r);
        let t = TILE_CELLS as i64;
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                let mut data = Vec::with_capacity(TILE_AREA);
                for cy in 0..t {
                    for cx in 0..t {
                        // Seeded cells keep their sign at low confidence, so the filter's own
                        // scans take over within a few observations.
                        let q = map.cell(tx as i64 * t + cx, ty as i64 * t + cy);
                        data.push(q.clamp(-SEED_Q, SEED_Q) as u8);
                    }
                }
                if data.iter().any(|&b| b != 0) {
                    sm.0.restore_tile(&Tile {
                        tx,
                        ty,
                        version: 0,
                        encoding: TileEncoding::LogOddsI8 as u8,
                        data,
                    });
                }
            }
        }
    }

    /// Integrates a scan into the own scan map at `pose` (every `scan_map_beam_stride`-th
    /// beam).
    pub(super) fn integrate(&mut self, pose: Pose2, scan: &Scan) {
        let Some(sm) = self.scan_map.as_mut() else {
            return;
        };
        let k = self.cfg.scan_map_beam_stride.max(1);
        if k == 1 {
            sm.0.integrate_scan(pose, scan);
            return;
        }
        let sub = scan.strided(k);
        if let Ok(view) = sub.view() {
            sm.0.integrate_scan(pose, &view);
        }
    }
}

impl ParticleFilter {
    /// Moves the whole belief rigidly by `world_from_old` (a loop closure's correction of
    /// the newest key frame): every particle and the carried refined estimate; the
    /// likelihood table is rebuilt at the next correction.
    pub fn shift(&mut self, world_from_old: Pose2) {
        if self.move_rigidly(world_from_old) {
            self.reference = None;
        }
    }

    /// Moves every particle and the carried refined estimate by `world_from_old`, keeping
    /// the likelihood table (a nudge of a few millimetres, not a re-anchoring). False for a
    /// non-finite move (ignored).
    pub(super) fn move_rigidly(&mut self, world_from_old: Pose2) -> bool {
        if !world_from_old.is_finite() {
            return false;
        }
        for (p, _) in &mut self.particles {
            *p = world_from_old.compose(p);
        }
        self.refined = self.refined.map(|r| world_from_old.compose(&r));
        true
    }

    /// Re-anchors the own scan map ([`MapSource::Own`]): a fresh map with `scans`
    /// integrated at their poses, oldest first. No-op in [`MapSource::Caller`] mode.
    ///
    /// [`MapSource::Own`]: super::MapSource::Own
    /// [`MapSource::Caller`]: super::MapSource::Caller
    pub fn rebuild_scan_map<'a>(&mut self, scans: impl Iterator<Item = (Pose2, Scan<'a>)>) {
        // The old map goes first: building the new one beside it held both (≈ 5 MB each,
        // the touched part resident) and set the agent's peak RSS (issue 15).
        if self.scan_map.take().is_none() {
            return;
        }
        let mut map = crate::mapping::LogOddsMap::new(self.cfg.scan_map_extent_m);
        for (pose, scan) in scans {
            map.integrate_scan(pose, &scan);
        }
        self.scan_map = Some(ScanMap(map));
        self.reference = None;
    }
}

impl super::ParticleFilter {
    /// Side (m) of the filter's own scan map (`None` in [`super::MapSource::Caller`] mode).
    pub fn scan_map_extent_m(&self) -> Option<f64> {
        self.scan_map.as_ref().map(|m| m.0.extent_m())
    }
}
