//! The gate a map match passes before it becomes a neighbour's map-supported frame, and
//! the frame it then gives.

use ipc_types::Pose2;
use tracing::{debug, info};

use super::super::dgorl::Hypothesis;
use super::super::mapmatch::MatchResult;
use super::frames::match_support;
use super::{FrameState, LocalizerConfig, LocalizerStats, PeerLoc, WallsFn};

/// The gate a map match passes before it becomes the map-supported frame (seal's map
/// coupling): at least `match_min_inliers` of its overlapping points next to own walls,
/// `match_min_overlap` points of overlap, and a radio that does not rule the place out —
/// by default the match's robust RSSI cost (the edges' own walls, i.e. none) within
/// `rssi_slack` of the best hypothesis' cost (solved with the own map's walls).
///
/// Those two costs are of two different models, and against the truth (issue 15; every
/// match the maps accepted, logged by a debug build; bookstore, 12 robots, run seed 101:
/// 2623 matches within 0.3 m of the true frame, 477 look-alikes) the default let only 1126
/// correct ones through (and 30 look-alikes): the walls counted on the own map miss most
/// walls in a large team, and DGORL's best hypothesis was within 0.5 m of the truth for
/// only 947 of the correct matches. The two-readings gate (`radio_two_readings`;
/// `SEAL_TUNE=match_gate=0|1` forces it) scores both transforms alike under two readings
/// of the walls — none, and the own map's — and rules a place out only when both say so,
/// with inliers
/// ≥ 0.8 (look-alikes matched with a median 0.65, correct ones 0.92): 2300 correct and 22
/// look-alikes through. As a look-alike can still pass while the radio has few edges
/// (generated house-s2000, 6 robots: one at 11 edges, 2 m off, held for the rest of the
/// run), three re-matches in a row that the radio rules out take a map-supported frame's
/// support away (`radio_vetoes_to_drop`). It is the default from
/// [`super::TWO_READINGS_MIN_ROBOTS`] robots on, off below: better in large teams
/// (bookstore 12 robots seeds 101/102: mapping time 268.6 s / did not finish in 600 s →
/// 208.6 / 183.0 s, ALE 1.20 / 1.41 → 0.66 / 0.69 m; office-s2017, 6 robots: ALE 4.22 →
/// 0.26 m), worse with 3 robots (bookstore seeds 1–10: mean mapping time 141.7 → 149.5 s,
/// wall F1 0.915 → 0.887, and on seeds 9 and 10 a look-alike held, ALE 0.11 / 0.06 →
/// 0.70 / 0.39 m); mixed at 6 robots. The thresholds were chosen on bookstore 12 robots
/// seed 101 and bookstore and small house with 3 robots seed 1; the rest were evaluation
/// runs (README).
pub(super) struct MatchGate<'a> {
    pub(super) cfg: &'a LocalizerConfig,
    pub(super) peer: u32,
    /// The walls the own map counts between two points of the own frame.
    pub(super) walls: WallsFn<'a>,
}

impl MatchGate<'_> {
    /// Gates the best match `m` (from the window of hypothesis `h`, `None`: around the
    /// map-supported frame); an accepted match refines the nearest hypothesis and becomes
    /// the map-supported frame. Counts the outcome, logs a rejection by the radio and
    /// records the match on the peer.
    pub(super) fn accept(
        &self,
        stats: &mut LocalizerStats,
        p: &mut PeerLoc,
        h: Option<usize>,
        m: MatchResult,
        mut frame: Option<FrameState>,
    ) -> Option<FrameState> {
        let cfg = self.cfg;
        let accepted =
            m.inlier_fraction >= cfg.match_min_inliers && m.overlap >= cfg.match_min_overlap;
        if accepted {
            if let Some((bare, walled)) = self.radio_excess(p, &m.transform) {
                stats.matches_rejected_by_rssi += 1;
                info!(
                    peer = self.peer,
                    x_m = m.transform.x_m,
                    y_m = m.transform.y_m,
                    yaw_rad = m.transform.yaw_rad,
                    inliers = m.inlier_fraction,
                    rssi_excess_no_walls = bare,
                    rssi_excess_map_walls = ?walled,
                    slack = cfg.rssi_slack,
                    "map match rejected: the radio rules the place out"
                );
                p.last_match = Some(m);
                return self.veto(stats, p, h, frame);
            }
            p.radio_vetoes = 0;
            stats.matches_accepted += 1;
            if tracing::enabled!(tracing::Level::DEBUG) {
                self.log_accepted(p, &m);
            }
            if h.is_some() {
                // The hypotheses were re-sorted by the re-weighting: refine the one nearest
                // to the match.
                if let Some(idx) = nearest_hypothesis(p.dgorl.hypotheses(), &m.transform) {
                    p.dgorl.refine(idx, m.transform, None);
                }
            }
            frame = Some(supported_frame(cfg, frame, &m));
        }
        p.last_match = Some(m);
        frame
    }

    /// A re-match of the map-supported frame (`h = None`) ruled out by the radio: the
    /// `radio_vetoes_to_drop`-th in a row takes the map support away (the frame falls back
    /// to DGORL's best hypothesis, used only when DGORL alone is sure, and the next solves
    /// search around the hypotheses again).
    fn veto(
        &self,
        stats: &mut LocalizerStats,
        p: &mut PeerLoc,
        h: Option<usize>,
        frame: Option<FrameState>,
    ) -> Option<FrameState> {
        let Some(f) = frame.filter(|f| f.map_supported && h.is_none()) else {
            return frame;
        };
        if self.cfg.radio_vetoes_to_drop == 0 {
            return frame;
        }
        p.radio_vetoes += 1;
        if p.radio_vetoes < self.cfg.radio_vetoes_to_drop {
            return frame;
        }
        p.radio_vetoes = 0;
        stats.frames_dropped_by_rssi += 1;
        info!(
            peer = self.peer,
            x_m = f.transform.x_m,
            y_m = f.transform.y_m,
            yaw_rad = f.transform.yaw_rad,
            vetoes = self.cfg.radio_vetoes_to_drop,
            "map-supported frame dropped: the radio ruled it out at every re-match in a row"
        );
        p.recent.clear();
        Some(FrameState {
            map_supported: false,
            used: false,
            confidence: 0.0,
            ..f
        })
    }

    /// A debug line per accepted match (`SEAL_LOG=info,robot_agent::localization=debug`),
    /// with the radio's two readings, to check the gate against the truth afterwards.
    fn log_accepted(&self, p: &PeerLoc, m: &MatchResult) {
        let Some(b) = p.dgorl.best() else {
            return;
        };
        let t = m.transform;
        debug!(
            peer = self.peer,
            x_m = t.x_m,
            y_m = t.y_m,
            yaw_rad = t.yaw_rad,
            inliers = m.inlier_fraction,
            overlap = m.overlap,
            edges = b.edges,
            best_x_m = b.transform.x_m,
            best_y_m = b.transform.y_m,
            rssi_excess_no_walls = p.dgorl.cost_of(t) - p.dgorl.cost_of(b.transform),
            rssi_excess_map_walls = p.dgorl.cost_of_with(t, Some(self.walls)) - b.cost,
            "map match accepted"
        );
    }

    /// Whether the radio allows the neighbour's frame at `t` (see [`Self::radio_excess`]).
    pub(super) fn radio_allows(&self, p: &PeerLoc, t: &Pose2) -> bool {
        self.radio_excess(p, t).is_none()
    }

    /// `Some((no walls, own map's walls))`, the two cost excesses of `t` over the best
    /// hypothesis, when both exceed `rssi_slack`; `None` when the radio allows `t` (or
    /// there is no hypothesis). The walls are counted only when the first reading fails.
    /// The default gate has one excess (`(mixed, None)`).
    fn radio_excess(&self, p: &PeerLoc, t: &Pose2) -> Option<(f64, Option<f64>)> {
        let b = p.dgorl.best()?;
        if !self.cfg.radio_two_readings {
            // The default: the match without walls against the best hypothesis' cost
            // (with the own map's walls in seal).
            let mixed = p.dgorl.cost_of(*t) - b.cost;
            return (mixed > self.cfg.rssi_slack).then_some((mixed, None));
        }
        let bare = p.dgorl.cost_of(*t) - p.dgorl.cost_of(b.transform);
        if bare <= self.cfg.rssi_slack {
            return None;
        }
        let walled = p.dgorl.cost_of_with(*t, Some(self.walls)) - b.cost;
        (walled > self.cfg.rssi_slack).then_some((bare, Some(walled)))
    }
}

/// The map-supported frame of an accepted match; a tiny change keeps the old transform
/// (not worth re-placing the whole map).
fn supported_frame(
    cfg: &LocalizerConfig,
    frame: Option<FrameState>,
    m: &MatchResult,
) -> FrameState {
    let old = frame.filter(|f| f.map_supported).map(|f| f.transform);
    let t = match old {
        Some(o)
            if o.distance_to(&m.transform) < 0.01
                && ipc_types::frames::normalize_angle(o.yaw_rad - m.transform.yaw_rad).abs()
                    < 0.003 =>
        {
            o
        }
        _ => m.transform,
    };
    FrameState {
        transform: t,
        confidence: match_support(cfg, m).clamp(0.0, 1.0),
        sigma_m: 0.05,
        map_supported: true,
        used: true,
    }
}

fn nearest_hypothesis(hyps: &[Hypothesis], t: &Pose2) -> Option<usize> {
    hyps.iter()
        .enumerate()
        .map(|(i, h)| (i, h.transform.distance_to(t)))
        .filter(|(_, d)| *d < 1.0)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}
