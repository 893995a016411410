//! Loop-closure detection for the newest key frame: the candidate, the match, the gates.
//!
//! 1. **Candidate**: the key frame nearest to the newest one (within
//!    [`ClosureConfig::reach_m`] and a heading difference under 90°, so the two scans can
//!    overlap) among those at least [`ClosureConfig::min_gap_nodes`] key frames back and
//!    [`ClosureConfig::min_path_m`] of travel or [`ClosureConfig::min_turn_rad`] of turning
//!    away along the chain (a loop, not the last few metres).
//! 2. **Match**: the local map (the newest [`super::GraphConfig::local_keyframes`] scans in
//!    the newest key frame's frame) against the submap of the candidate and its
//!    [`ClosureConfig::submap_half`] neighbours each side (at their graph poses) —
//!    correlative search ([`crate::localization::mapmatch::match_map`]) in a window of
//!    `search_base + search_per_m · (travel since the candidate)`, then point-to-line ICP
//!    against the submap's raw scan points ([`super::icp`]: the hit-cell distance field is
//!    quantised to 5 cm and biased the heading by up to a degree), which also gives the
//!    edge's information (its Hessian, divided by [`ClosureConfig::correlation`] because
//!    neighbouring points are not independent measurements).
//! 3. **Gates**: inlier share, overlap, RMS residual, how far the match would move the
//!    newest key frame against the drift the travel since the old one allows
//!    ([`ClosureConfig::max_jump_per_m`]), degeneracy. An edge that passes enters the graph;
//!    the graph's robust kernel and χ² test may still drop it.

use ipc_types::frames::{normalize_angle, Pose2};
use ipc_types::tiles::CELL_M;
use nalgebra::Matrix3;

use super::icp::{self, IcpConfig, PointIndex};
use super::PoseGraph;
use crate::localization::field::LikelihoodField;
use crate::localization::mapmatch::{self, MatchConfig, SearchWindow};
use crate::mapping::{cell_of, CellRect};

/// Parameters of loop-closure detection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosureConfig {
    /// Candidates are at least this many key frames older than the newest (10).
    pub min_gap_nodes: usize,
    /// … and at least this much travel (4 m) …
    pub min_path_m: f64,
    /// … or this much turning (5 rad: the end of the start spin closes on its beginning)
    /// away along the chain.
    pub min_turn_rad: f64,
    /// Candidates lie within this distance of the newest key frame (2 m).
    pub reach_m: f64,
    /// Key frames each side of the candidate in its submap (3).
    pub submap_half: usize,
    /// Half width of the translation search: base (0.25 m) …
    pub search_base_m: f64,
    /// … plus this per metre travelled since the candidate (0.02) …
    pub search_per_m: f64,
    /// … at most this (1.0 m).
    pub search_max_m: f64,
    /// Half width of the yaw search: base (3°) plus 0.2° per metre, at most 10°.
    pub yaw_base_rad: f64,
    pub yaw_per_m_rad: f64,
    pub yaw_max_rad: f64,
    /// Minimum share of overlapping points near a submap wall (0.7).
    pub min_inliers: f64,
    /// Minimum overlapping points (80).
    pub min_overlap: usize,
    /// Maximum RMS distance of the inlier points to the submap walls after refinement
    /// (0.03 m).
    pub max_rms_m: f64,
    /// The point-to-line refinement after the correlative match ([`icp`]).
    pub icp: IcpConfig,
    /// σ of a point's distance to the wall (0.02 m: the 5 cm cells and the lidar noise).
    pub point_sigma_m: f64,
    /// Points per independent measurement (10): the information is the Hessian divided by
    /// this.
    pub correlation: f64,
    /// Points of the local map used at most (400).
    pub max_points: usize,
    /// A match is kept only when its covariance (the inverse information) has a position
    /// σ under this along every direction (0.03 m) …
    pub max_sigma_xy_m: f64,
    /// … and a yaw σ under this (0.3°): a corridor or a single wall leaves the match free
    /// along it, and the correlative search then picks any point of that valley.
    pub max_sigma_yaw_rad: f64,
    /// After an accepted closure, this many key frames pass before the next attempt (3).
    pub cooldown_nodes: usize,
    /// A match may move the newest key frame at most this far (0.06 m) …
    pub max_jump_base_m: f64,
    /// … plus this per metre travelled since the old key frame (0.01): the filter, which
    /// localizes against the same old walls, drifts about a centimetre per metre, so a
    /// match asking for more has most likely snapped onto a look-alike (measured on the
    /// tuning world office seed 1006: every closure that moved a key frame by more than
    /// this — 0.30 m after 6.9 m, 0.40 m after 16 m — put the robot off by as much).
    pub max_jump_per_m: f64,
}

impl Default for ClosureConfig {
    fn default() -> Self {
        Self {
            min_gap_nodes: 10,
            min_path_m: 4.0,
            min_turn_rad: 5.0,
            reach_m: 2.0,
            submap_half: 3,
            search_base_m: 0.25,
            search_per_m: 0.02,
            search_max_m: 1.0,
            yaw_base_rad: 3f64.to_radians(),
            yaw_per_m_rad: 0.2f64.to_radians(),
            yaw_max_rad: 10f64.to_radians(),
            min_inliers: 0.7,
            min_overlap: 80,
            max_rms_m: 0.03,
            icp: IcpConfig::default(),
            point_sigma_m: 0.02,
            correlation: 10.0,
            max_points: 400,
            max_sigma_xy_m: 0.03,
            max_sigma_yaw_rad: 0.3f64.to_radians(),
            cooldown_nodes: 3,
            max_jump_base_m: 0.06,
            max_jump_per_m: 0.01,
        }
    }
}

/// A loop-closure edge found for the newest key frame (not yet in the graph).
#[derive(Debug, Clone, Copy)]
pub struct ClosureCandidate {
    pub old: usize,
    pub new: usize,
    /// `pose_old⁻¹ ∘ pose_new` as matched.
    pub z: Pose2,
    pub info: Matrix3<f64>,
    pub inliers: f64,
    pub overlap: usize,
    pub rms_m: f64,
    /// The newest key frame's pose the match implies.
    pub matched: Pose2,
}

/// What an attempt for the newest key frame found.
#[derive(Debug, Clone, Copy)]
pub enum ClosureOutcome {
    /// No old key frame qualifies.
    NoCandidate,
    /// The match failed a gate (why, and the candidate).
    Gated {
        old: usize,
        reason: &'static str,
        inliers: f64,
        overlap: usize,
        rms_m: f64,
    },
    /// A loop edge to add.
    Found(ClosureCandidate),
}

/// The closure attempt for the newest key frame of `g`.
pub fn detect(g: &PoseGraph, cfg: &ClosureConfig) -> ClosureOutcome {
    let nodes = g.nodes();
    let Some(new) = nodes.len().checked_sub(1) else {
        return ClosureOutcome::NoCandidate;
    };
    let Some(old) = candidate(g, cfg, new) else {
        return ClosureOutcome::NoCandidate;
    };
    let local = local_points(g, new, cfg.max_points);
    let Some(field) = submap_field(g, old, new, cfg) else {
        return ClosureOutcome::NoCandidate;
    };
    let travel = nodes[new].path_m - nodes[old].path_m;
    let window = SearchWindow {
        center: nodes[new].pose,
        half_xy_m: (cfg.search_base_m + cfg.search_per_m * travel).min(cfg.search_max_m),
        half_yaw_rad: (cfg.yaw_base_rad + cfg.yaw_per_m_rad * travel).min(cfg.yaw_max_rad),
    };
    let mcfg = MatchConfig {
        max_points: cfg.max_points,
        min_overlap: cfg.min_overlap,
        ..MatchConfig::default()
    };
    let gated = |reason, inliers, overlap, rms_m| ClosureOutcome::Gated {
        old,
        reason,
        inliers,
        overlap,
        rms_m,
    };
    let Some(m) = mapmatch::match_map(&field, &local, &window, &mcfg) else {
        return gated("no match overlaps the submap", 0.0, 0, f64::NAN);
    };
    if m.inlier_fraction < cfg.min_inliers {
        return gated("too few inliers", m.inlier_fraction, m.overlap, f64::NAN);
    }
    let old_points = PointIndex::new(submap_points(g, old, new, cfg), &cfg.icp);
    let refined = icp::refine(
        &old_points,
        &local,
        m.transform,
        cfg.min_overlap / 2,
        &cfg.icp,
    );
    let Some(icp::IcpResult {
        pose,
        hessian: h,
        rms_m: rms,
        ..
    }) = refined.filter(|r| r.pose.distance_to(&m.transform) <= 2.0 * CELL_M + 0.05)
    else {
        return gated(
            "refinement lost the walls",
            m.inlier_fraction,
            m.overlap,
            f64::NAN,
        );
    };
    if rms > cfg.max_rms_m {
        return gated("residual too large", m.inlier_fraction, m.overlap, rms);
    }
    let jump = nodes[new].pose.distance_to(&pose);
    if jump > cfg.max_jump_base_m + cfg.max_jump_per_m * travel {
        return gated(
            "correction larger than the drift since the old key frame allows",
            m.inlier_fraction,
            m.overlap,
            rms,
        );
    }
    // The Hessian is over the world pose of the new key frame; the edge's error lives in
    // its own frame: Ω = Gᵀ H G with G = diag(R(yaw), 1).
    let (s, c) = pose.yaw_rad.sin_cos();
    let gm = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
    let info = gm.transpose() * h * gm / (cfg.point_sigma_m.powi(2) * cfg.correlation.max(1.0));
    if let Some(reason) = degenerate(&info, cfg) {
        return gated(reason, m.inlier_fraction, m.overlap, rms);
    }
    ClosureOutcome::Found(ClosureCandidate {
        old,
        new,
        z: nodes[old].pose.inverse().compose(&pose),
        info,
        inliers: m.inlier_fraction,
        overlap: m.overlap,
        rms_m: rms,
        matched: pose,
    })
}

/// Why a match's information is too weak in some direction (`None`: it is not).
fn degenerate(info: &Matrix3<f64>, cfg: &ClosureConfig) -> Option<&'static str> {
    let Some(cov) = info.try_inverse() else {
        return Some("singular match");
    };
    let xy = cov.fixed_view::<2, 2>(0, 0).into_owned();
    let worst = xy.symmetric_eigenvalues().max();
    if !(worst.is_finite() && worst.sqrt() <= cfg.max_sigma_xy_m) {
        return Some("degenerate match: position free along a direction");
    }
    if !(cov[(2, 2)].is_finite() && cov[(2, 2)].max(0.0).sqrt() <= cfg.max_sigma_yaw_rad) {
        return Some("degenerate match: heading weakly constrained");
    }
    None
}

/// The nearest qualifying old key frame (see the module docs).
fn candidate(g: &PoseGraph, cfg: &ClosureConfig, new: usize) -> Option<usize> {
    let nodes = g.nodes();
    let n = &nodes[new];
    let last = new.checked_sub(cfg.min_gap_nodes)?;
    (0..=last)
        .filter(|&i| {
            let o = &nodes[i];
            (n.path_m - o.path_m >= cfg.min_path_m || n.turn_rad - o.turn_rad >= cfg.min_turn_rad)
                && o.pose.distance_to(&n.pose) <= cfg.reach_m
                && normalize_angle(o.pose.yaw_rad - n.pose.yaw_rad).abs()
                    < std::f64::consts::FRAC_PI_2
        })
        .min_by(|&a, &b| {
            nodes[a]
                .pose
                .distance_to(&n.pose)
                .total_cmp(&nodes[b].pose.distance_to(&n.pose))
        })
}

/// The newest key frames' points in the newest key frame's frame (thinned evenly).
fn local_points(g: &PoseGraph, new: usize, max: usize) -> Vec<(f64, f64)> {
    let nodes = g.nodes();
    let inv = nodes[new].pose.inverse();
    let from = (new + 1).saturating_sub(g.cfg.local_keyframes.max(1));
    let mut pts = Vec::new();
    for kf in &nodes[from..=new] {
        let t = inv.compose(&kf.pose).point_transform();
        pts.extend(kf.points.iter().map(|&(x, y)| t.apply(x as f64, y as f64)));
    }
    icp::thin_evenly(pts, max)
}

/// The distance field of the submap around `old` (key frames older than the gap only):
/// their hits occupied, the cells their beams crossed free, the rest unknown (so that only
/// points where the submap looked count as overlap, and a point in its free space counts
/// against a match).
fn submap_field(
    g: &PoseGraph,
    old: usize,
    new: usize,
    cfg: &ClosureConfig,
) -> Option<LikelihoodField> {
    let nodes = g.nodes();
    let mut rays: Vec<((f64, f64), (i64, i64))> = Vec::new();
    for kf in &nodes[submap_range(old, new, cfg)] {
        let t = kf.pose.point_transform();
        for &(x, y) in &kf.points {
            let (wx, wy) = t.apply(x as f64, y as f64);
            if let Some(c) = cell_of(wx, wy) {
                rays.push(((kf.pose.x_m, kf.pose.y_m), c));
            }
        }
    }
    let &(_, (gx, gy)) = rays.first()?;
    let mut rect = CellRect::point(gx, gy);
    for &((ox, oy), (x, y)) in &rays {
        rect.include(x, y);
        if let Some((cx, cy)) = cell_of(ox, oy) {
            rect.include(cx, cy);
        }
    }
    let rect = rect.expand(4);
    let (w, h) = (rect.width(), rect.height());
    let mut grid = vec![0i8; w * h];
    let idx = |x: i64, y: i64| (y - rect.min_gy) as usize * w + (x - rect.min_gx) as usize;
    for &((ox, oy), (x, y)) in &rays {
        let (ex, ey) = crate::mapping::cell_center(x, y);
        let len = (ex - ox).hypot(ey - oy);
        let steps = (len / CELL_M).floor() as usize;
        for k in 0..steps {
            let f = k as f64 * CELL_M / len.max(1e-9);
            if let Some((cx, cy)) = cell_of(ox + f * (ex - ox), oy + f * (ey - oy)) {
                if rect.contains(cx, cy) && grid[idx(cx, cy)] == 0 {
                    grid[idx(cx, cy)] = -1;
                }
            }
        }
    }
    for &(_, (x, y)) in &rays {
        grid[idx(x, y)] = 20;
    }
    let view = |x: i64, y: i64| {
        if rect.contains(x, y) {
            grid[idx(x, y)]
        } else {
            0
        }
    };
    Some(LikelihoodField::build(&view, rect, 0.5))
}

/// The key frames of the submap around `old`: its neighbours each side, older than the
/// gap to `new`.
fn submap_range(old: usize, new: usize, cfg: &ClosureConfig) -> std::ops::RangeInclusive<usize> {
    let last = new.saturating_sub(cfg.min_gap_nodes);
    old.saturating_sub(cfg.submap_half)..=(old + cfg.submap_half).min(last)
}

/// The submap's scan endpoints at their key frames' poses (own `odom` frame).
fn submap_points(g: &PoseGraph, old: usize, new: usize, cfg: &ClosureConfig) -> Vec<(f64, f64)> {
    g.nodes()[submap_range(old, new, cfg)]
        .iter()
        .flat_map(|kf| {
            let t = kf.pose.point_transform();
            kf.points
                .iter()
                .map(move |&(x, y)| t.apply(x as f64, y as f64))
        })
        .collect()
}
