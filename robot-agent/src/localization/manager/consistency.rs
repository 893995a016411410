//! Do the teammates place a neighbour where we do? A check of the used frames through third
//! robots, for the log (issue 15: in buildings whose rooms repeat, a map match may lock onto
//! the wrong room, and an agent with teammates placed metres off fuses their maps there,
//! plans over a window grown by them and needs half again the memory).
//!
//! For a neighbour j with a used frame `T_sj` and a teammate k ≠ j whose frame `T_sk` is
//! used and map-supported and whose shared, map-supported estimate of j is `T_kj`, the
//! composition `T_sk ∘ T_kj` is a second opinion on `T_sj`. The two are compared where it
//! matters, at j's newest own pose `p_j` (its odom frame): the distance between
//! `T_sj · p_j` and `T_sk ∘ T_kj · p_j`, and the heading difference. The check changes
//! nothing; [`check_frames`] is a pure function of its inputs, so a lockstep run logs the
//! same lines every time.

use ipc_types::envelope::FrameEstimate;
use ipc_types::frames::Pose2;

/// Two placements of a neighbour farther apart than this disagree (m).
pub const DISAGREE_M: f64 = 2.0;
/// A distrusted frame holds for this many solves of its neighbour (≈ 1 min at the 5 s
/// solve period), so a right frame that wrong teammates outvoted is not lost for good.
pub const DISTRUST_SOLVES: u32 = 12;

/// One second opinion on the frame of `peer`, through teammate `via`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameOpinion {
    pub peer: u32,
    pub via: u32,
    /// Distance between where our frame and the composition put the neighbour's pose (m).
    pub offset_m: f64,
    /// Heading difference of the two frames (rad, in [0, π]).
    pub dyaw_rad: f64,
    /// `T_sk ∘ T_kj`.
    pub composed: Pose2,
}

/// What [`check_frames`] needs of one neighbour: its used frame (if any), whether map
/// matching supports it, its newest own pose, and its shared estimates of other robots.
#[derive(Debug, Clone, Copy)]
pub struct PeerView<'a> {
    pub id: u32,
    pub used_frame: Option<Pose2>,
    pub map_supported: bool,
    pub newest_pose: Option<Pose2>,
    pub shared: &'a [FrameEstimate],
}

/// Every second opinion on every used frame (peers in the order given, then teammates in
/// that order).
pub fn check_frames(peers: &[PeerView<'_>]) -> Vec<FrameOpinion> {
    let mut out = Vec::new();
    for j in peers {
        let (Some(t_sj), Some(p_j)) = (j.used_frame, j.newest_pose) else {
            continue;
        };
        for k in peers.iter().filter(|k| k.id != j.id && k.map_supported) {
            let Some(t_sk) = k.used_frame else {
                continue;
            };
            for fe in k
                .shared
                .iter()
                .filter(|fe| fe.robot == j.id && fe.map_supported)
            {
                let composed = t_sk.compose(&fe.transform);
                if let Some(o) = opinion(j.id, k.id, t_sj, composed, p_j) {
                    out.push(o);
                }
            }
        }
    }
    out
}

fn opinion(peer: u32, via: u32, ours: Pose2, composed: Pose2, p: Pose2) -> Option<FrameOpinion> {
    if !(ours.is_finite() && composed.is_finite() && p.is_finite()) {
        return None;
    }
    let (ax, ay) = ours.transform_point(p.x_m, p.y_m);
    let (bx, by) = composed.transform_point(p.x_m, p.y_m);
    let d = composed.yaw_rad - ours.yaw_rad;
    let dyaw_rad = d.sin().atan2(d.cos()).abs();
    Some(FrameOpinion {
        peer,
        via,
        offset_m: (ax - bx).hypot(ay - by),
        dyaw_rad,
        composed,
    })
}

impl super::Localizer {
    /// [`check_frames`] over the current neighbours (ascending ids), counted in
    /// [`super::LocalizerStats`]: `frame_opinions`, and `frames_contradicted` for each
    /// neighbour some opinion disagrees with.
    pub fn check_frames(&mut self) -> Vec<FrameOpinion> {
        let views: Vec<PeerView<'_>> = self
            .peers
            .iter()
            .map(|(&id, p)| PeerView {
                id,
                used_frame: p.frame.filter(|f| f.used).map(|f| f.transform),
                map_supported: p.frame.is_some_and(|f| f.used && f.map_supported),
                newest_pose: p.traj.last_key_value().map(|(_, &q)| q),
                shared: &p.frames_of_peer,
            })
            .collect();
        let ops = check_frames(&views);
        self.stats.frame_opinions += ops.len() as u64;
        self.stats.frames_contradicted += tally(&ops).iter().filter(|t| t.2 > 0).count() as u64;
        ops
    }

    /// Takes the used frame of `peer` out of use (its map off the team map at the next
    /// tick) and remembers it: while solves land near it, it stays unused
    /// ([`keep_distrust`]); `(agree, disagree)` are the opinions that decided it, for the
    /// decision log ([`FrameEvent`]). False when there is no used frame.
    pub fn distrust_frame(&mut self, peer: u32, tick: u64, opinions: (usize, usize)) -> bool {
        let Some(p) = self.peers.get_mut(&peer) else {
            return false;
        };
        let Some(f) = p.frame.as_mut().filter(|f| f.used) else {
            return false;
        };
        self.frame_events.push(FrameEvent {
            tick,
            peer,
            decision: FrameDecision::Distrusted,
            via: None,
            x_m: f.transform.x_m,
            y_m: f.transform.y_m,
            yaw_rad: f.transform.yaw_rad,
            agree: Some(opinions.0),
            disagree: Some(opinions.1),
        });
        p.distrusted = Some((f.transform, DISTRUST_SOLVES));
        f.used = false;
        f.map_supported = false;
        p.next_solve = Some(tick + 1);
        self.stats.frames_distrusted += 1;
        true
    }

    /// Our used frame of `peer`.
    pub fn used_frame(&self, peer: u32) -> Option<Pose2> {
        self.peers
            .get(&peer)?
            .frame
            .filter(|f| f.used)
            .map(|f| f.transform)
    }
}

/// A solve's frame of a neighbour whose frame was distrusted: unused while it lies within
/// [`DISAGREE_M`] of the distrusted one at the neighbour's newest pose; the first of our
/// own that lies elsewhere, or the solve after [`DISTRUST_SOLVES`], clears the distrust.
/// A frame taken through a teammate (`PeerLoc::relayed_via`; a distrusted neighbour's
/// solves consult the teammates' placement, see `Localizer::relayed_frame`) is used but
/// does not clear it: the next solves keep matching our map where the teammates place the
/// neighbour, until a match there confirms it.
pub(super) fn keep_distrust(
    p: &mut super::PeerLoc,
    frame: Option<super::FrameState>,
) -> Option<super::FrameState> {
    let Some((d, left)) = p.distrusted else {
        return frame;
    };
    let Some(mut f) = frame else {
        return frame;
    };
    let pose = p.traj.last_key_value().map(|(_, &q)| q);
    let near = pose
        .and_then(|q| opinion(0, 0, d, f.transform, q))
        .is_none_or(|o| o.offset_m <= DISAGREE_M);
    if near && left > 0 {
        f.used = false;
        f.map_supported = false;
        p.distrusted = Some((d, left - 1));
    } else if p.relayed_via.is_some() && left > 0 {
        p.distrusted = Some((d, left - 1));
    } else {
        p.distrusted = None;
    }
    Some(f)
}

/// What was decided about a neighbour's frame ([`FrameEvent`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrameDecision {
    /// Taken out of use: the teammates' opinions disagreed ([`distrusts`]).
    Distrusted,
    /// Taken through a teammate (`via`) before a map match of our own.
    Relayed,
}

/// One decision about a neighbour's frame, for the decision log (`frame` events): the
/// frame `odom_self_from_odom_peer` it concerns (the one distrusted, the one taken), so
/// the evaluation can score it against the truth.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FrameEvent {
    pub tick: u64,
    pub peer: u32,
    pub decision: FrameDecision,
    /// The teammate a relayed frame goes through.
    pub via: Option<u32>,
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    /// The opinions that agreed and disagreed (distrusted frames).
    pub agree: Option<usize>,
    pub disagree: Option<usize>,
}

/// Whether a frame with `agree` agreeing and `disagree` disagreeing opinions is distrusted:
/// at least two disagree and more than twice as many as agree. In large teams a wrong
/// frame often kept one agreeing opinion (a teammate that placed the neighbour through the
/// same wrong place), so "none agrees" left most wrong frames in use: 16 robots, office
/// s4040, seed 101, checks scored against the truth — none-agrees picked 17 of 866 wrong
/// frames' checks, this rule 846, and 1 of 9888 right ones; 6 robots (office s4040, warehouse
/// s4042): 300 / 311 and 78 / 138 wrong, no right one.
pub fn distrusts(agree: usize, disagree: usize) -> bool {
    disagree >= 2 && disagree > 2 * agree
}

/// Per neighbour with at least one opinion: (peer, opinions that agree, that disagree), in
/// the order the peers first appear.
pub fn tally(opinions: &[FrameOpinion]) -> Vec<(u32, usize, usize)> {
    let mut out: Vec<(u32, usize, usize)> = Vec::new();
    for o in opinions {
        let bad = o.offset_m > DISAGREE_M;
        match out.iter_mut().find(|(p, _, _)| *p == o.peer) {
            Some(t) => {
                if bad {
                    t.2 += 1;
                } else {
                    t.1 += 1;
                }
            }
            None => out.push((o.peer, usize::from(!bad), usize::from(bad))),
        }
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn shared(robot: u32, t: Pose2, supported: bool) -> FrameEstimate {
        FrameEstimate {
            robot,
            transform: t,
            confidence: 0.9,
            map_supported: supported,
        }
    }

    /// Robots 1, 2, 3 with true frames in our odom frame; robot 2 and 3 share their
    /// (true) frames of the others.
    fn team(ours_of_1: Pose2) -> (Vec<Pose2>, Vec<Vec<FrameEstimate>>) {
        let t = [
            Pose2::new(4.0, 1.0, 0.3),
            Pose2::new(-2.0, 5.0, -1.2),
            Pose2::new(7.0, -3.0, 2.5),
        ];
        let of = |a: usize, b: usize| t[a].inverse().compose(&t[b]);
        let shared_by = |k: usize| {
            (0..3)
                .filter(|&j| j != k)
                .map(|j| shared(j as u32 + 1, of(k, j), true))
                .collect()
        };
        (
            vec![ours_of_1, t[1], t[2]],
            vec![Vec::new(), shared_by(1), shared_by(2)],
        )
    }

    fn views<'a>(frames: &[Pose2], shared: &'a [Vec<FrameEstimate>]) -> Vec<PeerView<'a>> {
        (0..3)
            .map(|i| PeerView {
                id: i as u32 + 1,
                used_frame: Some(frames[i]),
                map_supported: true,
                newest_pose: Some(Pose2::new(1.0, 2.0, 0.0)),
                shared: &shared[i],
            })
            .collect()
    }

    #[test]
    fn consistent_frames_agree_everywhere() {
        let (frames, shared) = team(Pose2::new(4.0, 1.0, 0.3));
        let ops = check_frames(&views(&frames, &shared));
        // Each robot gets an opinion from each of the two others that share (1 has none).
        assert_eq!(ops.len(), 4);
        assert!(ops.iter().all(|o| o.offset_m < 1e-9 && o.dyaw_rad < 1e-9));
        assert_eq!(tally(&ops), vec![(1, 2, 0), (2, 1, 0), (3, 1, 0)]);
    }

    #[test]
    fn a_frame_placed_one_room_off_is_contradicted_by_both_teammates() {
        // Our frame of robot 1 is 8 m off (the next room); 2 and 3 place it right.
        let (frames, shared) = team(Pose2::new(12.0, 1.0, 0.3));
        let ops = check_frames(&views(&frames, &shared));
        let on_1: Vec<&FrameOpinion> = ops.iter().filter(|o| o.peer == 1).collect();
        assert_eq!(on_1.len(), 2);
        assert!(on_1.iter().all(|o| (o.offset_m - 8.0).abs() < 1e-9));
        // Robot 1's wrong placement spoils no opinion on 2 or 3: 1 shares nothing.
        assert_eq!(tally(&ops), vec![(1, 0, 2), (2, 1, 0), (3, 1, 0)]);
    }

    #[test]
    fn a_frame_is_distrusted_when_disagreement_outweighs_agreement_twice() {
        assert!(!distrusts(0, 1), "one opinion alone decides nothing");
        assert!(distrusts(0, 2));
        assert!(!distrusts(1, 2));
        assert!(distrusts(1, 3));
        assert!(!distrusts(3, 6));
        assert!(distrusts(3, 7));
        assert!(!distrusts(5, 0));
    }

    #[test]
    fn unsupported_or_unused_frames_give_no_opinion() {
        let (frames, shared) = team(Pose2::new(4.0, 1.0, 0.3));
        let mut v = views(&frames, &shared);
        // 2's frame is not map-supported and 3's not used: nobody can vouch for anybody
        // (1 shares nothing), and 3 has nothing to be checked.
        v[1].map_supported = false;
        v[2].used_frame = None;
        assert!(check_frames(&v).is_empty());
        v[1].map_supported = true;
        let ops = check_frames(&v);
        assert_eq!(ops.len(), 1);
        assert_eq!((ops[0].peer, ops[0].via), (1, 2));
        // Without a finite pose of the neighbour there is nothing to compare.
        v[0].newest_pose = Some(Pose2::new(f64::NAN, 0.0, 0.0));
        assert!(check_frames(&v).is_empty());
    }
}
