//! What an agent reports about itself: the status of a tick, its checkpoint, its final
//! fused map (the one `map_ssim` scores) and its Algorithm 2 picture.

use ipc_types::msg::{RadioMsg, StatusMsg};
use ipc_types::tiles::{split_cell, Tile, TileEncoding, TILE_AREA, TILE_CELLS};
use ipc_types::Pose2;
use tracing::info;

use ipc_types::viz::VizFrame;

use super::Agent;
use crate::checkpoint::Checkpoint;
use crate::exploration::NeighbourView;

/// An RGB picture (row-major, 3 bytes a pixel, top row first).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HullPicture {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

impl Agent {
    /// The status of `tick` (the caller fills in its pid).
    pub(super) fn status(&self, tick: u64, pose: Pose2, radio: Option<&RadioMsg>) -> StatusMsg {
        let c = &self.counters;
        let estimates = self.loc.neighbour_estimates(&self.loc.latest_peer_poses());
        let mut status = StatusMsg {
            robot_id: self.cfg.robot_id as u32,
            state: self.state as u32,
            tick,
            epoch: self.cfg.incarnation,
            x_m: pose.x_m,
            y_m: pose.y_m,
            yaw_rad: pose.yaw_rad,
            pose_sigma_m: self.loc.pose_sigma_m(),
            pose_entropy: self.loc.pose_entropy(),
            explored_cells: self.brain.map().explored_cells() as u64,
            bytes_sent: c.bytes_sent,
            bytes_received: c.bytes_received,
            envelopes_sent: c.envelopes_sent,
            envelopes_received: c.envelopes_received,
            envelopes_rejected: c.envelopes_rejected,
            max_envelope_bytes: c.max_envelope_bytes,
            neighbours_mask: neighbours_in_range(radio),
            frontiers: self.frontiers,
            ..StatusMsg::default()
        };
        for (slot, e) in status.neighbour.iter_mut().zip(&estimates) {
            *slot = *e;
        }
        status.neighbours = estimates.len().min(status.neighbour.len()) as u32;
        status
    }

    /// What this agent shows of its mind at `tick` ([`ipc_types::viz`]).
    pub fn viz_frame(&self, tick: u64, pose: Pose2, neighbours: &[NeighbourView]) -> VizFrame {
        let f = |p: (f64, f64)| (p.0 as f32, p.1 as f32);
        VizFrame {
            robot: self.cfg.robot_id as u32,
            tick,
            pose,
            goal: self.brain.goal().map(f),
            goal_source: self
                .brain
                .goal_source()
                .map_or(String::new(), |s| s.as_str().to_string()),
            path: self.brain.path().iter().map(|&p| f(p)).collect(),
            frontiers: self
                .brain
                .frontier_clusters()
                .iter()
                .map(|&(c, n)| (c.0 as f32, c.1 as f32, n as u32))
                .collect(),
            hull: self.brain.last_hull().map_or(Vec::new(), |h| {
                h.predicted_hull.iter().map(|&p| f(p)).collect()
            }),
            neighbours: neighbours
                .iter()
                .filter_map(|n| n.pose.map(|p| (n.id, p.x_m as f32, p.y_m as f32)))
                .collect(),
            state: self.state.as_str().to_string(),
        }
    }

    /// The state a restarted incarnation continues from (own map, share bookkeeping,
    /// localization) as of `tick`.
    pub fn checkpoint(&self, tick: u64) -> Checkpoint {
        Checkpoint {
            robot_id: self.cfg.robot_id as u32,
            epoch: self.outbox.epoch,
            seq: self.outbox.seq,
            tick,
            own_tiles: self.brain.map().own().all_tiles(0),
            tile_seq: self.outbox.tile_seq(),
            unsent: self.outbox.unsent(),
            localization: self.loc.checkpoint(),
            blacklist: self.brain.blacklist().entries(),
        }
    }

    /// The last Algorithm 2 prediction drawn over the fused map with the current goal.
    pub fn hull_picture(&self) -> Option<HullPicture> {
        let pred = self.brain.last_hull()?;
        let map = self.brain.map();
        let view = |x: i64, y: i64| map.fused_cell(x, y);
        let (width, height, rgb) =
            crate::exploration::hull::debug_rgb(pred, &view, self.brain.goal());
        Some(HullPicture { width, height, rgb })
    }

    /// The fused occupancy view (what planning uses) as log-odds tiles in this agent's
    /// frame: the final map `map_ssim` scores.
    pub fn fused_tiles(&mut self) -> Vec<Tile> {
        self.brain.map_mut().refresh();
        let map = self.brain.map();
        let Some(b) = map.fused_bbox() else {
            return Vec::new();
        };
        let (tx0, _) = split_cell(b.min_gx);
        let (tx1, _) = split_cell(b.max_gx);
        let (ty0, _) = split_cell(b.min_gy);
        let (ty1, _) = split_cell(b.max_gy);
        let mut out = Vec::new();
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                let mut data = vec![0u8; TILE_AREA];
                let mut any = false;
                for cy in 0..TILE_CELLS {
                    for cx in 0..TILE_CELLS {
                        let gx = tx as i64 * TILE_CELLS as i64 + cx as i64;
                        let gy = ty as i64 * TILE_CELLS as i64 + cy as i64;
                        let q = map.fused_cell(gx, gy);
                        any |= q != 0;
                        data[cy * TILE_CELLS + cx] = q as u8;
                    }
                }
                if any {
                    out.push(Tile {
                        tx,
                        ty,
                        version: 0,
                        encoding: TileEncoding::LogOddsI8 as u8,
                        data,
                    });
                }
            }
        }
        out
    }

    /// Logs what the localization did over the incarnation.
    pub fn log_summary(&self) {
        let st = self.loc.stats();
        info!(
            mode = %self.loc.mode(),
            corrections = st.corrections,
            range_edges = st.edges,
            solves = st.solves,
            tracked_solves = st.tracked_solves,
            searches = st.searches,
            searches_unsupported = st.searches_unsupported,
            matches_tried = st.matches_tried,
            matches_accepted = st.matches_accepted,
            matches_rejected_by_rssi = st.matches_rejected_by_rssi,
            frames_dropped_by_rssi = st.frames_dropped_by_rssi,
            frames_applied = st.frames_applied,
            frames_reweighted = st.frames_reweighted,
            relayed_frames = st.relayed_frames,
            frame_opinions = st.frame_opinions,
            frames_contradicted = st.frames_contradicted,
            frames_distrusted = st.frames_distrusted,
            solves_unchanged = st.solves_unchanged,
            wide_matches_deferred = st.wide_matches_deferred,
            searches_deferred = st.searches_deferred,
            scans_rejected = self.scans_rejected,
            "localization summary"
        );
        let out = self.outbox.stats;
        info!(
            delta_tiles = out.delta_tiles,
            full_tiles = out.full_tiles,
            unchanged_skipped = self.outbox.unchanged_skipped(),
            frames_left_out = self.outbox.frames_skipped,
            neighbour_tiles_base_missing = self.counters.tiles_base_missing,
            bytes_sent = self.counters.bytes_sent,
            knowledge_summaries_sent = self.relay.stats.sent,
            knowledge_summaries_received = self.relay.stats.received,
            knowledge_summaries_placed = self.relay.stats.applied,
            knowledge_summaries_unneeded = self.relay.stats.unneeded,
            knowledge_cells_marked = self.relay.stats.cells_marked,
            "share summary"
        );
        if let Some((applied, gated, recovered)) = self.loc.heading_counts() {
            info!(
                heading_fixes_applied = applied,
                heading_fixes_gated = gated,
                heading_fixes_recovering = recovered,
                "heading reference summary"
            );
        }
        if let Some(c) = self.loc.closure_stats() {
            info!(
                keyframes = c.keyframes,
                attempts = c.attempts,
                accepted = c.accepted,
                gated = c.gated,
                rejected = c.rejected,
                map_rebuilds = c.map_rebuilds,
                "loop closure summary"
            );
        }
        if let Some(t) = self.loc.track_stats() {
            info!(
                attempts = t.attempts,
                applied = t.applied,
                too_few_inliers = t.too_few,
                residual_too_large = t.residual,
                correction_too_large = t.outside,
                submaps = t.submaps,
                "scan-to-key-frame tracking summary"
            );
        }
    }
}

/// Bit `j` set for every teammate `j < 64` whose radio signal is in range.
fn neighbours_in_range(radio: Option<&RadioMsg>) -> u64 {
    radio.map_or(0, |r| {
        r.links()
            .iter()
            .filter(|l| l.in_range == 1 && (l.peer as usize) < 64)
            .fold(0u64, |m, l| m | (1u64 << l.peer))
    })
}
