//! The neighbours' side of the localization: RSSI kept until the neighbour's trajectory
//! pairs it into range edges, what this agent shares (trajectory, frames) and the
//! neighbours' estimated positions.

use std::collections::BTreeMap;

use ipc_types::envelope::{FrameEstimate, TrajPoint};
use ipc_types::msg::{NeighbourEstimate, RadioMsg};
use ipc_types::Pose2;

use super::super::dgorl::RangeEdge;

use super::{FrameState, Localizer};

impl Localizer {
    /// Keeps this tick's RSSI of every neighbour in range.
    pub fn record_radio(&mut self, tick: u64, radio: &RadioMsg) {
        if !self.estimates_frames() {
            return;
        }
        let keep_from = tick.saturating_sub(self.cfg.history_ticks);
        for l in radio.links() {
            if l.in_range != 1 || l.peer == self.cfg.me || !l.rssi_dbm.is_finite() {
                continue;
            }
            let p = self.peer(l.peer);
            p.rssi.insert(tick, l.rssi_dbm as f64);
            while let Some((&t, _)) = p.rssi.first_key_value() {
                if t >= keep_from {
                    break;
                }
                p.rssi.remove(&t);
            }
        }
    }

    /// A neighbour's share: its trajectory pairs with the waiting RSSI into range edges.
    pub fn on_share(
        &mut self,
        peer: u32,
        trajectory: &[TrajPoint],
        frames: Option<&[FrameEstimate]>,
        pose_confidence: f32,
    ) {
        if peer == self.cfg.me || !self.shares_trajectory() {
            return;
        }
        let keep = self.cfg.history_ticks;
        let mut edges = Vec::new();
        let p = self.peer(peer);
        if let Some(frames) = frames {
            p.frames_of_peer = frames.to_vec();
        }
        if pose_confidence.is_finite() {
            p.pose_confidence = (pose_confidence as f64).clamp(0.0, 1.0);
        }
        for tp in trajectory {
            let pose = Pose2::new(tp.x_m as f64, tp.y_m as f64, tp.yaw_rad as f64);
            if !pose.is_finite() {
                continue;
            }
            p.traj.insert(tp.tick, pose);
            if let Some(rssi) = p.rssi.remove(&tp.tick) {
                edges.push((tp.tick, pose, rssi));
            }
        }
        if let Some((&newest, _)) = p.traj.last_key_value() {
            let keep_from = newest.saturating_sub(keep);
            while let Some((&t, _)) = p.traj.first_key_value() {
                if t >= keep_from {
                    break;
                }
                p.traj.remove(&t);
            }
        }
        let mut added = 0;
        for (tick, pose, rssi) in edges {
            let Some(own) = self.history.get(&tick).copied() else {
                continue;
            };
            let Some(p) = self.peers.get_mut(&peer) else {
                break;
            };
            if p.dgorl.add_edge(RangeEdge {
                tick,
                own,
                peer: pose,
                rssi_dbm: rssi,
                walls: 0.0,
            }) {
                p.new_edges += 1;
                added += 1;
            }
        }
        self.stats.edges += added;
    }

    /// `odom_self_from_odom_j` where this mode uses one (placing maps, positions, goals).
    pub fn transform_of(&self, peer: u32) -> Option<Pose2> {
        self.frame_where(peer, |f| f.used)
    }

    /// The frame a teammate's knowledge summary is placed by (issue 15): a known start, or
    /// a frame in use that map matching confirmed. A summary turns cells into
    /// no-frontiers for good, so the radio's estimate alone is not enough.
    pub fn summary_frame(&self, peer: u32) -> Option<Pose2> {
        self.frame_where(peer, |f| f.used && f.map_supported)
    }

    /// The known start of `peer`, else its frame estimate if `ok` accepts it.
    fn frame_where(&self, peer: u32, ok: impl Fn(&FrameState) -> bool) -> Option<Pose2> {
        if let Some(t) = self.known.get(&peer) {
            return Some(*t);
        }
        self.peers
            .get(&peer)
            .and_then(|p| p.frame)
            .filter(ok)
            .map(|f| f.transform)
    }

    /// A neighbour's current frame estimate (used or not).
    pub fn frame(&self, peer: u32) -> Option<FrameState> {
        self.peers.get(&peer).and_then(|p| p.frame)
    }

    /// Own estimates of the last ticks, for the share envelope.
    pub fn trajectory_to_share(&self) -> Vec<TrajPoint> {
        if !self.shares_trajectory() {
            return Vec::new();
        }
        let n = self.history.len();
        self.history
            .iter()
            .skip(n.saturating_sub(self.cfg.share_points))
            .map(|(&tick, p)| TrajPoint {
                tick,
                x_m: p.x_m as f32,
                y_m: p.y_m as f32,
                yaw_rad: p.yaw_rad as f32,
            })
            .collect()
    }

    /// The frames this agent uses, for the neighbours' triple consistency and relays (not
    /// the frames it relays itself).
    pub fn frames_to_share(&self) -> Vec<FrameEstimate> {
        if !self.estimates_frames() {
            return Vec::new();
        }
        self.peers
            .iter()
            .filter(|(_, p)| p.relayed_via.is_none())
            .filter_map(|(&id, p)| {
                let f = p.frame.filter(|f| f.used)?;
                Some(FrameEstimate {
                    robot: id,
                    transform: f.transform,
                    confidence: f.confidence.clamp(0.0, 1.0) as f32,
                    map_supported: f.map_supported,
                })
            })
            .collect()
    }

    /// Where each neighbour is relative to this robot (for `ale_m`): the neighbour's latest
    /// shared pose placed by the current frame estimate, minus the own estimate of the same
    /// tick. Known-start mode uses the known frames.
    pub fn neighbour_estimates(
        &self,
        latest_poses: &BTreeMap<u32, (u64, Pose2)>,
    ) -> Vec<NeighbourEstimate> {
        let mut out = Vec::new();
        for (&id, &(tick, pose)) in latest_poses {
            let frame = match self.known.get(&id) {
                Some(t) => Some((*t, 1.0)),
                None => self
                    .peers
                    .get(&id)
                    .and_then(|p| p.frame)
                    .map(|f| (f.transform, f.confidence)),
            };
            let (Some((t, conf)), Some(own)) = (frame, self.history.get(&tick)) else {
                continue;
            };
            let (x, y) = t.transform_point(pose.x_m, pose.y_m);
            out.push(NeighbourEstimate {
                peer: id,
                valid: 1,
                tick,
                dx_m: (x - own.x_m) as f32,
                dy_m: (y - own.y_m) as f32,
                confidence: conf as f32,
                ..NeighbourEstimate::default()
            });
        }
        out
    }

    /// The latest shared pose of every neighbour that shares a trajectory.
    pub fn latest_peer_poses(&self) -> BTreeMap<u32, (u64, Pose2)> {
        self.peers
            .iter()
            .filter_map(|(&id, p)| p.traj.last_key_value().map(|(&t, &q)| (id, (t, q))))
            .collect()
    }
}
