//! The wall-direction heading reference (on in the agent by default, `SEAL_TUNE=heading_ref=0`
//! turns it off; [`HeadingConfig::enabled`] is false in a bare [`super::PfConfig`]).
//!
//! Most buildings are drawn on a grid: their long walls run in two perpendicular directions.
//! The agent's own frame starts at its true start pose, so the directions of the walls in the
//! first scans are known exactly in that frame, modulo 90°. Every later scan whose straight
//! segments agree on one direction modulo 90° then measures the robot's heading modulo 90°
//! to a fraction of a degree, with no drift: `yaw ≡ θ_ref − θ_scan (mod 90°)`.
//!
//! Without it the filter's heading drifts about a degree in the first 20–30 s (the map it
//! matches against is built at its own drifting estimates), and an early degree counts along
//! the whole path: on the generated 25 m worlds the unaligned ATE was 3–5 times the aligned
//! one.
//!
//! * **Segments** ([`wall_direction`]): the scan's returns in beam order are cut at gaps,
//!   split where they bend (split-and-merge), and each straight run of at least
//!   [`HeadingConfig::min_segment_points`] points and [`HeadingConfig::min_segment_len_m`]
//!   is fitted by total least squares; runs whose residual exceeds
//!   [`HeadingConfig::max_rms_m`] are not walls. The directions are folded modulo 90° (as
//!   `4φ` on the circle) and averaged, weighted by their precision, around the strongest
//!   one; the segments within [`HeadingConfig::inlier_window_rad`] of it are the inliers.
//!   A scan is a fix only with [`HeadingConfig::min_inlier_len_m`] of inlier wall and at
//!   least half of its segment length inlying.
//! * **Reference**: the precision-weighted mean of the first
//!   [`HeadingConfig::learn_fixes`] fixes at the filter's estimate, then fixed. The first
//!   scan is taken at the start pose, where the own frame is exact by definition; a later
//!   one already carries the odometry's rotation error (0.4–0.6° after one tick of the
//!   robots' first turn in place on the bookstore, which is why one fix is the default).
//!   Only scans before the robot has turned [`HeadingConfig::learn_max_rot_rad`] or driven
//!   [`HeadingConfig::learn_max_trans_m`] may fix it; without a fix by then none is used
//!   (a reference learned later held the heading at the odometry's error of that moment: on
//!   a world drawn at 23° to the grid the first fixes came after 50–90 s and the ATE rose
//!   0.28 → 0.37 m). A checkpoint keeps it ([`HeadingState`]): the restarted agent's own
//!   frame is the one the reference was learned in, so it continues with it (before, it was
//!   learned again at the restored estimate, which by then carried the drift of the run).
//! * **Use**: a fix whose innovation at the estimate is within [`HeadingConfig::gate_rad`]
//!   multiplies every particle's weight by `exp(−e²/2σ²)` (`e` the particle's innovation,
//!   `σ² = σ²_fix + σ²_model`) and enters the estimate's refinement with the same term. A
//!   fix outside the gate (a slanted wall, clutter, a building that is not a grid) is not
//!   used, unless the last fixes all measure the same error (the estimate is off: see
//!   [`HeadingConfig::persist_fixes`]). Every [`HeadingConfig::judge_after`] fixes, a reference that fewer than
//!   [`HeadingConfig::min_agree_share`] of all fixes so far agreed with is switched off for
//!   good, with a log line: the building is not drawn on one grid.

use ipc_types::frames::Pose2;
use ipc_types::scan::Scan;

/// Parameters of the heading reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingConfig {
    /// Whether the reference is used at all (false in a bare filter's configuration; the
    /// agent's localizer turns it on, [`crate::localization::manager::LocalizerConfig::heading_ref`]).
    pub enabled: bool,
    /// Consecutive returns farther apart than this start a new run (0.10 m).
    pub max_gap_m: f64,
    /// A run is split where a point lies farther than this from the chord (0.03 m).
    pub split_m: f64,
    /// Points of the shortest segment used (15).
    pub min_segment_points: usize,
    /// Length of the shortest segment used (0.5 m).
    pub min_segment_len_m: f64,
    /// Largest RMS residual of a segment's line fit (0.015 m; the lidar's σ is 0.01 m).
    /// A wall drawn at a slant on the world's 5 cm grid is a staircase that fails it (so
    /// does 0.03 m with 0.05 m splits, which also let clutter in: bookstore seeds 1 and 3,
    /// 6–59 fixes per agent gated instead of none, wall F1 0.991 → 0.969).
    pub max_rms_m: f64,
    /// Segments within this of the dominant direction (mod 90°) are its inliers (2°).
    pub inlier_window_rad: f64,
    /// Inlier wall length a fix needs (2 m).
    pub min_inlier_len_m: f64,
    /// Fixes averaged into the reference (1: the first scan with walls in view).
    pub learn_fixes: u32,
    /// The reference is learned only before the robot has turned this much since the
    /// filter started (30°) …
    pub learn_max_rot_rad: f64,
    /// … or driven this far (0.3 m); after that the odometry's error is in the estimate,
    /// and a reference learned there would hold the heading at that error for good, so
    /// none is used.
    pub learn_max_trans_m: f64,
    /// Fixes whose innovation at the estimate is larger are not used (2°) …
    pub gate_rad: f64,
    /// … unless the last [`Self::persist_fixes`] fixes all measured the same error within
    /// [`Self::persist_spread_rad`] and it is below [`Self::recover_max_rad`]: then it is the
    /// estimate that is off, not the walls (a turn in a shelf hall once left one agent 2.4°
    /// off, every later fix was gated and its heading drifted to 5°), and the fix is used
    /// (5 fixes, 1°, 8°).
    pub persist_fixes: usize,
    pub persist_spread_rad: f64,
    pub recover_max_rad: f64,
    /// Model error added to a fix's own σ (0.3°: walls a little off square, the lidar's
    /// angular quantisation).
    pub sigma_model_rad: f64,
    /// Fixes before the reference is judged (30).
    pub judge_after: u32,
    /// Share of gated-in fixes below which the reference is switched off (0.5).
    pub min_agree_share: f64,
}

impl Default for HeadingConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            max_gap_m: 0.10,
            split_m: 0.03,
            min_segment_points: 15,
            min_segment_len_m: 0.5,
            max_rms_m: 0.015,
            inlier_window_rad: 2f64.to_radians(),
            min_inlier_len_m: 2.0,
            learn_fixes: 1,
            learn_max_rot_rad: 30f64.to_radians(),
            learn_max_trans_m: 0.3,
            gate_rad: 2f64.to_radians(),
            persist_fixes: 5,
            persist_spread_rad: 1f64.to_radians(),
            recover_max_rad: 8f64.to_radians(),
            sigma_model_rad: 0.3f64.to_radians(),
            judge_after: 30,
            min_agree_share: 0.5,
        }
    }
}

/// A scan's dominant wall direction in the robot frame, modulo 90°.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallDirection {
    /// Direction in `[0, π/2)` (rad).
    pub theta_rad: f64,
    /// 1-σ of `theta_rad` from the segments' fits (rad).
    pub sigma_rad: f64,
    /// Length of the inlier segments (m).
    pub inlier_len_m: f64,
    /// Length of all segments (m).
    pub total_len_m: f64,
}

/// `a` wrapped into `(−π/4, π/4]`: the difference of two directions modulo 90°.
pub fn wrap_quarter(a: f64) -> f64 {
    let q = std::f64::consts::FRAC_PI_2;
    let r = a.rem_euclid(q);
    if r > q / 2.0 {
        r - q
    } else {
        r
    }
}

/// A fitted straight segment: direction `φ` (mod π), length, and its direction's σ.
#[derive(Debug, Clone, Copy)]
struct Segment {
    phi: f64,
    len: f64,
    sigma: f64,
}

/// The dominant wall direction of a scan (see the module docs); `None` without enough
/// straight wall agreeing on one direction.
pub fn wall_direction(scan: &Scan, cfg: &HeadingConfig) -> Option<WallDirection> {
    let rmax = scan.range_max_m();
    let mut segments = Vec::new();
    let mut run: Vec<(f64, f64)> = Vec::with_capacity(scan.len());
    for b in scan.beams() {
        let Some(r) = b.positive_hit(rmax) else {
            continue;
        };
        let a = b.angle_rad();
        let p = (r * a.cos(), r * a.sin());
        if let Some(&q) = run.last() {
            if (p.0 - q.0).hypot(p.1 - q.1) > cfg.max_gap_m {
                split_and_fit(&run, cfg, &mut segments);
                run.clear();
            }
        }
        run.push(p);
    }
    split_and_fit(&run, cfg, &mut segments);
    dominant(&segments, cfg)
}

/// Split-and-merge of one run of consecutive points into straight segments, each fitted.
fn split_and_fit(run: &[(f64, f64)], cfg: &HeadingConfig, out: &mut Vec<Segment>) {
    let mut stack = vec![(0usize, run.len())];
    while let Some((lo, hi)) = stack.pop() {
        if hi - lo < cfg.min_segment_points.max(3) {
            continue;
        }
        let pts = &run[lo..hi];
        let (a, b) = (pts[0], pts[pts.len() - 1]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let chord = dx.hypot(dy);
        if chord < cfg.min_segment_len_m {
            continue;
        }
        let (k, dev) = pts
            .iter()
            .enumerate()
            .map(|(k, p)| (k, ((p.0 - a.0) * dy - (p.1 - a.1) * dx).abs() / chord))
            .fold((0, 0.0), |m, c| if c.1 > m.1 { c } else { m });
        if dev > cfg.split_m && k > 0 && k + 1 < pts.len() {
            stack.push((lo, lo + k + 1));
            stack.push((lo + k, hi));
            continue;
        }
        if let Some(s) = fit(pts, cfg) {
            out.push(s);
        }
    }
}

/// Total-least-squares line through `pts`; `None` when it is not straight enough.
fn fit(pts: &[(f64, f64)], cfg: &HeadingConfig) -> Option<Segment> {
    let n = pts.len() as f64;
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |(x, y), p| (x + p.0 / n, y + p.1 / n));
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in pts {
        let (u, v) = (p.0 - mx, p.1 - my);
        sxx += u * u;
        syy += v * v;
        sxy += u * v;
    }
    let phi = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let tr = sxx + syy;
    let det = sxx * syy - sxy * sxy;
    let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
    let (big, small) = (tr / 2.0 + disc, (tr / 2.0 - disc).max(0.0));
    let rms = (small / n).sqrt();
    let len = (12.0 * big / n).sqrt();
    if rms > cfg.max_rms_m || len < cfg.min_segment_len_m {
        return None;
    }
    // The slope of n points spread over `len` with residual σ: σ / (len·√(n/12)).
    let sigma = rms.max(0.005) / (len * (n / 12.0).sqrt());
    Some(Segment { phi, len, sigma })
}

/// The precision-weighted mean direction (mod 90°) around the strongest segment.
fn dominant(segments: &[Segment], cfg: &HeadingConfig) -> Option<WallDirection> {
    let strongest = segments
        .iter()
        .max_by(|a, b| a.sigma.total_cmp(&b.sigma).reverse())?;
    let total_len_m: f64 = segments.iter().map(|s| s.len).sum();
    let mut centre = strongest.phi;
    let mut result = None;
    for _ in 0..2 {
        let (mut s, mut c, mut w_sum, mut len) = (0.0, 0.0, 0.0, 0.0);
        for seg in segments {
            if wrap_quarter(seg.phi - centre).abs() > cfg.inlier_window_rad {
                continue;
            }
            let w = 1.0 / (seg.sigma * seg.sigma);
            s += w * (4.0 * seg.phi).sin();
            c += w * (4.0 * seg.phi).cos();
            w_sum += w;
            len += seg.len;
        }
        if w_sum <= 0.0 {
            return None;
        }
        centre = (s.atan2(c) / 4.0).rem_euclid(std::f64::consts::FRAC_PI_2);
        result = Some(WallDirection {
            theta_rad: centre,
            sigma_rad: 1.0 / w_sum.sqrt(),
            inlier_len_m: len,
            total_len_m,
        });
    }
    result.filter(|d| d.inlier_len_m >= cfg.min_inlier_len_m && 2.0 * d.inlier_len_m >= total_len_m)
}

/// What the reference did with one fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FixUse {
    /// Averaged into the reference being learned.
    Learned,
    /// The reference was just fixed at this direction (rad, `[0, π/2)`) from `fixes` fixes.
    Fixed { theta_rad: f64, fixes: u32 },
    /// Used: the innovation at the estimate (rad) and the σ to weigh with; `recovering`
    /// when it is beyond the gate but the last fixes agree on it (see
    /// [`HeadingConfig::persist_fixes`]), `recovery_started` on the first such fix in a row.
    Applied {
        innovation_rad: f64,
        sigma_rad: f64,
        recovering: bool,
        recovery_started: bool,
    },
    /// Outside the gate (rad): not used.
    Gated { innovation_rad: f64 },
    /// The reference was switched off now: `agreed` of `fixes` fixes were within the gate.
    SwitchedOff { agreed: u32, fixes: u32 },
    /// No fix came before the robot had moved too far to learn one (see
    /// [`HeadingConfig::learn_max_rot_rad`]): no reference is used.
    NotLearned,
    /// Off (disabled, or switched off earlier).
    Off,
}

/// The reference's state (see the module docs).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HeadingRef {
    /// The reference direction in the own frame, `[0, π/2)`, once learned.
    reference: Option<f64>,
    /// Learning: Σ w·sin 4θ, Σ w·cos 4θ, fixes.
    learn: (f64, f64, u32),
    /// Fixes judged against the reference, and how many were within the gate.
    judged: u32,
    agreed: u32,
    off: bool,
    /// Odometry motion since the filter started: distance (m) and turning (rad).
    moved: (f64, f64),
    /// The innovations of the last fixes (newest last), and whether the last fix used was a
    /// recovery.
    recent: std::collections::VecDeque<f64>,
    recovering: bool,
    /// Counters for the localization summary.
    pub applied: u64,
    pub gated: u64,
    /// Fixes of them used beyond the gate (recoveries).
    pub recovered: u64,
}

/// What a checkpoint keeps of the reference: a restarted agent continues in the same own
/// frame, so the reference learned there (or the decision that none is used) still holds.
/// A fix average in progress and the recent innovations are not kept (learning starts its
/// sum again; recovery collects its evidence again).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HeadingState {
    /// The reference direction in the own frame, `[0, π/2)`, once learned.
    pub reference: Option<f64>,
    /// Switched off, or given up for want of walls in the learning window.
    pub off: bool,
    /// Fixes judged against the reference, and how many were used.
    pub judged: u32,
    pub agreed: u32,
    /// Odometry motion since the filter first started: distance (m) and turning (rad).
    pub moved_m: f64,
    pub turned_rad: f64,
    /// The summary's counters.
    pub applied: u64,
    pub gated: u64,
    pub recovered: u64,
}

impl HeadingRef {
    /// Forgets the reference (the filter was reset to a restored pose).
    pub fn reset(&mut self) {
        *self = HeadingRef {
            applied: self.applied,
            gated: self.gated,
            recovered: self.recovered,
            off: self.off,
            ..HeadingRef::default()
        };
    }

    /// The state a checkpoint keeps.
    pub fn state(&self) -> HeadingState {
        HeadingState {
            reference: self.reference,
            off: self.off,
            judged: self.judged,
            agreed: self.agreed,
            moved_m: self.moved.0,
            turned_rad: self.moved.1,
            applied: self.applied,
            gated: self.gated,
            recovered: self.recovered,
        }
    }

    /// Continues from a checkpoint's state. A state with a non-finite number, a reference
    /// outside `[0, π/2)` or more agreements than fixes is refused (`false`: the reference
    /// stays as it was, and is learned again).
    pub fn restore(&mut self, s: &HeadingState) -> bool {
        let finite = s.moved_m.is_finite() && s.turned_rad.is_finite();
        let reference_ok = s
            .reference
            .is_none_or(|r| (0.0..std::f64::consts::FRAC_PI_2).contains(&r));
        if !finite || !reference_ok || s.agreed > s.judged {
            return false;
        }
        *self = HeadingRef {
            reference: s.reference,
            judged: s.judged,
            agreed: s.agreed,
            off: s.off,
            moved: (s.moved_m.abs(), s.turned_rad.abs()),
            applied: s.applied,
            gated: s.gated,
            recovered: s.recovered,
            ..HeadingRef::default()
        };
        true
    }

    /// Adds odometry motion (distance, turning) to what the learning window has seen.
    pub fn on_motion(&mut self, trans_m: f64, rot_rad: f64) {
        self.moved.0 += trans_m.abs();
        self.moved.1 += rot_rad.abs();
    }

    /// Before a fix: gives the learning up once the robot has moved past the learning window
    /// without a reference ([`FixUse::NotLearned`], once).
    pub fn window_closed(&mut self, cfg: &HeadingConfig) -> Option<FixUse> {
        let past = self.moved.0 > cfg.learn_max_trans_m || self.moved.1 > cfg.learn_max_rot_rad;
        (cfg.enabled && !self.off && self.reference.is_none() && past).then(|| {
            self.off = true;
            FixUse::NotLearned
        })
    }

    /// Whether the reference was switched off (the building is not one grid).
    pub fn is_off(&self) -> bool {
        self.off
    }

    /// The reference direction, once learned and while on.
    pub fn reference(&self) -> Option<f64> {
        self.reference.filter(|_| !self.off)
    }

    /// Takes one fix seen at the estimate `est`.
    pub fn take(&mut self, cfg: &HeadingConfig, est: Pose2, fix: &WallDirection) -> FixUse {
        if !cfg.enabled || self.off {
            return FixUse::Off;
        }
        let Some(reference) = self.reference else {
            let w = 1.0 / (fix.sigma_rad * fix.sigma_rad);
            let world = 4.0 * (est.yaw_rad + fix.theta_rad);
            self.learn.0 += w * world.sin();
            self.learn.1 += w * world.cos();
            self.learn.2 += 1;
            if self.learn.2 < cfg.learn_fixes.max(1) {
                return FixUse::Learned;
            }
            let theta =
                (self.learn.0.atan2(self.learn.1) / 4.0).rem_euclid(std::f64::consts::FRAC_PI_2);
            self.reference = Some(theta);
            return FixUse::Fixed {
                theta_rad: theta,
                fixes: self.learn.2,
            };
        };
        let e = innovation(reference, est.yaw_rad, fix.theta_rad);
        self.judged += 1;
        let persistent = self.recent.len() >= cfg.persist_fixes.max(1)
            && e.abs() <= cfg.recover_max_rad
            && self
                .recent
                .iter()
                .all(|r| (r - e).abs() <= cfg.persist_spread_rad);
        let within = e.abs() <= cfg.gate_rad;
        self.recent.push_back(e);
        while self.recent.len() > cfg.persist_fixes.max(1) {
            self.recent.pop_front();
        }
        let use_it = within || persistent;
        if use_it {
            self.agreed += 1;
        }
        if self.judged.is_multiple_of(cfg.judge_after.max(1))
            && (self.agreed as f64) < cfg.min_agree_share * self.judged as f64
        {
            self.off = true;
            return FixUse::SwitchedOff {
                agreed: self.agreed,
                fixes: self.judged,
            };
        }
        let recovering = use_it && !within;
        let recovery_started = recovering && !self.recovering;
        self.recovering = recovering;
        if use_it {
            self.applied += 1;
            self.recovered += u64::from(recovering);
            FixUse::Applied {
                innovation_rad: e,
                sigma_rad: fix.sigma_rad.hypot(cfg.sigma_model_rad),
                recovering,
                recovery_started,
            }
        } else {
            self.gated += 1;
            FixUse::Gated { innovation_rad: e }
        }
    }
}

/// The heading innovation of a pose of yaw `yaw` that sees walls at `theta_scan` (robot
/// frame) against the reference: `yaw + θ_scan − θ_ref`, modulo 90°.
pub fn innovation(reference: f64, yaw: f64, theta_scan: f64) -> f64 {
    wrap_quarter(yaw + theta_scan - reference)
}

/// The log-likelihood term of a pose's heading for a fix applied with σ `sigma`.
pub fn heading_loglik(reference: f64, theta_scan: f64, sigma: f64, p: &Pose2) -> f64 {
    let e = innovation(reference, p.yaw_rad, theta_scan);
    -0.5 * e * e / (sigma * sigma)
}

#[cfg(test)]
mod tests;
