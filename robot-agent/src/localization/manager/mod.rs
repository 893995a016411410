//! One agent's localization, per `--localization` mode (DESIGN §6.4–6.5).
//!
//! | mode | own pose | neighbours' frames `odom_self_from_odom_j` |
//! |---|---|---|
//! | `known-start` | dead reckoning | from the start poses handed over |
//! | `odometry` | dead reckoning | none: neighbours' maps are kept but never placed |
//! | `dgorl` | dead reckoning | RSSI pose graph ([`super::dgorl`]) only |
//! | `seal` | particle filter ([`super::pf`]) | DGORL with walls from the map in the RSSI model, hypotheses scored and refined by map matching ([`super::mapmatch`]) |
//!
//! Data flow: every tick the own estimate is stored (`history`) and the RSSI of every
//! neighbour in range is kept until that neighbour's shared trajectory brings its own
//! estimate of the same tick; the pair becomes a [`RangeEdge`]. Every
//! [`LocalizerConfig::solve_period_ticks`] (staggered per neighbour) the neighbour's frame is
//! re-solved and, when good enough, set on the [`TeamMap`] (which re-places its tiles).

use std::collections::BTreeMap;

use ipc_types::config::{Localization, Mapping, OdomNoiseConfig, RadioConfig};
use ipc_types::envelope::FrameEstimate;
use ipc_types::scan::Scan;
use ipc_types::Pose2;

use super::dgorl::{Dgorl, DgorlConfig, RadioModel};
use super::graph::{ClosureConfig, ClosureEvent, ClosureStats, GraphConfig, LoopCloser};
use super::mapmatch::MatchResult;
use super::pf::{MapSource, ParticleFilter, PfConfig};
use super::OccupancyView;
use crate::checkpoint::LocalizationCheckpoint;

pub mod consistency;
mod exchange;
mod frames;
mod gate;
mod walls;

pub use walls::count_walls;

/// Teams of at least this many robots use the two-readings map-match gate by default:
/// the line the solve back-off draws too (`backoff_min_neighbours` + 1), between the team
/// sizes where the gate measured better (12 robots) and worse (3 robots); at 6 it was
/// mixed (`gate::MatchGate`).
pub const TWO_READINGS_MIN_ROBOTS: usize = 5;

/// Walls between two points of the own frame (the map coupling of the RSSI model).
type WallsFn<'a> = &'a dyn Fn((f64, f64), (f64, f64)) -> f64;

/// Parameters of the per-mode localization.
#[derive(Debug, Clone)]
pub struct LocalizerConfig {
    pub mode: Localization,
    pub me: u32,
    /// The agent's own map kind: with log-odds the particle filter weighs scans against that
    /// map; with GP it keeps a log-odds scan map of its own (see [`MapSource::Own`]).
    pub mapping: Mapping,
    /// The agent's radio calibration (path-loss model); matches the world's defaults.
    pub radio: RadioConfig,
    /// The agent's odometry noise calibration (the particle filter's motion model).
    pub odom_noise: OdomNoiseConfig,
    pub seed: u64,
    /// Every this many beams go into the particle filter's own scan map
    /// ([`PfConfig::scan_map_beam_stride`]; `SEAL_TUNE=pf.scan_map_stride=N`).
    pub scan_map_beam_stride: usize,
    /// Side (m) of the particle filter's own scan map, centred on the start: at least
    /// twice the farthest the robot can get from its start ([`Self::for_world_extent`]).
    pub scan_map_extent_m: f64,
    /// Re-solve a neighbour's frame every this many ticks (25 = 5 s), staggered per neighbour.
    pub solve_period_ticks: u64,
    /// A map-supported frame that a solve left in place is re-solved at twice the previous
    /// interval, up to this many times `solve_period_ticks` (8: 40 s); a frame that moved,
    /// is not map-supported or lost its support goes back to `solve_period_ticks` (issue
    /// 15: a confident, stable frame is not re-solved every 5 s).
    pub max_solve_backoff: u64,
    /// The back-off applies only with at least this many neighbours (default 4: teams of 5
    /// or more). Small teams keep re-solving every frame every period: it is cheap there,
    /// and in a two-robot restart (`agent::tests::a_restarted_agent_resumes_…`) the
    /// back-off made the restarted team take 120 ticks instead of < 40 to be done again —
    /// a cause not yet understood (issue 15 note).
    pub backoff_min_neighbours: usize,
    /// In the same large teams, a frame without map support whose last solve was *quiet*
    /// (its best hypothesis moved by at most `stable_m` and the maps confirmed nothing) is
    /// re-solved at twice the previous interval too, up to this many times
    /// `solve_period_ticks` (4: 20 s), and its next solve only tracks the hypotheses
    /// unless `search_every` solves have passed since the last search. At 16 robots the
    /// searches of such frames (pairs whose maps never overlap, robots that are done) were
    /// most of an agent's frame-solve CPU (issue 15: solves by need). 1 turns this quiet
    /// schedule off (`SEAL_TUNE=quiet_backoff=1`).
    pub max_quiet_backoff: u64,
    /// At most this many neighbours' frames are solved in one tick; the others wait for
    /// the next ticks, most overdue first (bounds one tick's cost in a large team, where
    /// the lockstep clock would wait for it). Default 1.
    pub max_solves_per_tick: usize,
    /// A map-supported frame's DGORL solve only tracks the current hypotheses
    /// ([`super::dgorl::Dgorl::track`]: no multi-start, no wall pattern search), with a
    /// full search every this many solves (default 4), so a basin that only new edges
    /// reveal is still found. Frames without map support are always searched. On the
    /// bookstore (3 robots, seed 101) the full search was 9.7 of 39 ms of an agent's CPU
    /// per simulated second (issue 15).
    pub search_every: u64,
    /// In teams with at least `backoff_min_neighbours` neighbours a map-supported frame is
    /// only tracked, never searched: the maps place it, the hypotheses only cross-check
    /// it, and with 15 neighbours these searches were a third of an agent's DGORL CPU
    /// (issue 15). `SEAL_TUNE=track_supported=0` searches them every `search_every`
    /// solves as small teams do.
    pub track_supported_in_large_teams: bool,
    /// Ticks of own-pose history (and of RSSI waiting for a neighbour's pose) kept: 300 =
    /// 60 s, far longer than a share round trip.
    pub history_ticks: u64,
    /// Own-pose points per share envelope: two share periods, so one lost envelope loses
    /// no pose.
    pub share_points: usize,
    /// A DGORL-only frame is used (fused, planned with) from this hypothesis belief on …
    pub fuse_min_belief: f64,
    /// … and this position uncertainty (1 σ, m) down …
    pub fuse_max_sigma_m: f64,
    /// … when the best transform of the last `stable_solves` solves …
    pub stable_solves: usize,
    /// … stayed within this distance (m) of the current one.
    pub stable_m: f64,
    /// A map match is accepted when at least this share of the neighbour's overlapping
    /// occupied cells lie next to own occupied cells (0.6; 0.8 with the two-readings gate,
    /// see `gate::MatchGate`) …
    pub match_min_inliers: f64,
    /// … and at least this many of its points overlap the own known area.
    pub match_min_overlap: usize,
    /// Occupied points of a neighbour's map used for matching.
    pub match_points: usize,
    /// Log-likelihood a fully supported map match adds to the hypothesis it refines (Eq. 13:
    /// the map belief scores the hypotheses).
    pub map_support_gain: f64,
    /// A map-refined frame is rejected when its robust RSSI cost exceeds the best
    /// hypothesis' by more than this (the map found a look-alike place the radio rules
    /// out; see `gate::MatchGate`).
    pub rssi_slack: f64,
    /// The two-readings gate (on in teams of [`TWO_READINGS_MIN_ROBOTS`] or more,
    /// `SEAL_TUNE=match_gate=0|1` forces it; see `gate::MatchGate`): the match's and the
    /// best hypothesis' costs are scored alike, without walls and with the own map's, and
    /// the radio rules a place out only when both readings do.
    pub radio_two_readings: bool,
    /// A map-supported frame loses its support when this many re-matches in a row around
    /// it are ruled out by the radio (the map locked onto a look-alike before the radio
    /// had the edges to tell; a correct frame's re-match is ruled out now and then, not
    /// in a row). 0 keeps a frame whatever the radio says later (teams under
    /// [`TWO_READINGS_MIN_ROBOTS`]); 3 with the two-readings gate.
    pub radio_vetoes_to_drop: u32,
    /// In teams with at least `backoff_min_neighbours` neighbours, a neighbour's frame
    /// without map support of its own is taken through a teammate (`Localizer::relayed_frame`):
    /// matched in a narrow window around the composed transform and, until a match
    /// confirms it, used as it is unless the radio rules it out. In a large team most
    /// pairs' own maps never overlap, so without it an agent fused only part of the
    /// team's maps and kept chasing frontiers its teammates had explored (issue 15,
    /// item 4). Off by default: it made the frames better (bookstore, 16 robots, seed
    /// 101: ALE 1.27 → 0.41 m) but the runs longer (193.6 → 220.0 s; 12 robots: 193.6 →
    /// 367.6 s); `SEAL_TUNE=relay_frames=1` turns it on (see the README).
    pub relay_frames: bool,
    /// A relayed frame needs at least this product of the two frames' confidences.
    pub relay_min_confidence: f64,
    /// In teams with at least `budget_min_neighbours` neighbours, a due solve is skipped
    /// when nothing it reads changed since the neighbour's last solve: no new range edge,
    /// the same stored map of the neighbour, the same teammates' placements of it, an own
    /// map grown by less than `unchanged_own_growth` of its observed cells, and no distrust
    /// (`SolveInputs`; the current frame, a start of the solve too, is what the last solve
    /// made of the same inputs). Re-solving then would only apply the same evidence to the
    /// hypotheses once more. Such neighbours are mostly out of radio range (issue 15:
    /// solves by need). At 16 robots it would skip 5 % of the solves (office s4040, 300
    /// s), too few to matter. `SEAL_TUNE=skip_unchanged=0` turns it off.
    pub skip_unchanged: bool,
    /// See `skip_unchanged` (default 0.05: 5 % more of the own map observed).
    pub unchanged_own_growth: f64,
    /// `skip_unchanged` and the match and search budgets below apply with at least this
    /// many neighbours
    /// (default 24: teams of 25 or more). At 16 robots (office s4040, 300 s) they bound
    /// work that was not yet the limit and cost exploration (explored 75.2 → 72.2 % with
    /// a wide-match period of 10 ticks, 68.3 % with 5; ALE 0.71 → 1.08 / 0.90 m); at 64
    /// robots they are what lets a team run at all (see the README).
    pub budget_min_neighbours: usize,
    /// In teams with at least `budget_min_neighbours` neighbours, at most one *wide* map
    /// match (the windows around the DGORL hypotheses of a frame without map support or
    /// teammates' placement, ±1–3 m and ±15° up to every yaw) runs per this many ticks
    /// (default 10: 2 s); a solve that finds the budget spent keeps its DGORL result, is
    /// counted (`wide_matches_deferred`) and matched at a later solve. Narrow re-matches
    /// (a map-supported frame, a teammate's placement) are not limited. Without it the
    /// wide matches grew with the team: at 64 robots they were 80 % of an agent's CPU
    /// (issue 15: map matches capped per tick). 0 turns the budget off
    /// (`SEAL_TUNE=wide_match_period=0`).
    pub wide_match_period_ticks: u64,
    /// In the same teams, at most one DGORL *search* (multi-start and wall pattern
    /// search) runs per this many ticks (default 5: 1 s); a solve that wants one while
    /// the budget is spent only tracks the hypotheses it has (counted,
    /// `searches_deferred`). A neighbour without hypotheses yet is always searched. At 64
    /// robots, once the wide matches were budgeted, the searches were most of an agent's
    /// CPU (issue 15). 0 turns it off (`SEAL_TUNE=search_period=0`).
    pub search_period_ticks: u64,
    /// Run the own pose graph ([`super::graph`]) where it applies (`seal` with `--mapping
    /// gp`). On by default (see the README for the measurements);
    /// `SEAL_TUNE=loop_closure=0` turns it off.
    pub loop_closure: bool,
    /// Scan-to-key-frame tracking in the pose graph ([`super::graph::track`]); off by
    /// default, `SEAL_TUNE=tracking=1` turns it on.
    pub tracking: bool,
    /// The filter's wall-direction heading reference ([`super::pf::heading`]); on by
    /// default, `SEAL_TUNE=heading_ref=0` turns it off (evaluation worlds 2000–2006, run
    /// seed 101: unaligned ATE 0.28 → 0.07 m mean; see the README).
    pub heading_ref: bool,
}

impl LocalizerConfig {
    /// The two-readings gate with its thresholds: inliers ≥ 0.8, the radio read with and
    /// without the own map's walls, three vetoes in a row drop a map-supported frame.
    pub fn with_two_readings_gate(self) -> Self {
        Self {
            match_min_inliers: 0.8,
            radio_two_readings: true,
            radio_vetoes_to_drop: 3,
            ..self
        }
    }

    /// The filter's scan map for a world whose maps are `extent_m` across (the agent's
    /// `--extent-m`: twice the world's larger side and a margin, so a robot anywhere in it
    /// stays inside a map centred on its start). Never smaller than the default 64 m, so
    /// the built-in worlds keep their map. It had been 64 m for every world: on a 40 m
    /// building robots starting at its east wall drove up to 38 m west, off the filter's
    /// map, and its corrections stopped there (own-pose error 1 → 7 m).
    pub fn for_world_extent(self, extent_m: f64) -> Self {
        let default = PfConfig::default().scan_map_extent_m;
        let scan_map_extent_m = if extent_m.is_finite() {
            extent_m.max(default)
        } else {
            default
        };
        Self {
            scan_map_extent_m,
            ..self
        }
    }

    /// The map-match gate for a team of `robots` (`SEAL_TUNE=match_gate=0|1` forces it):
    /// the two-readings gate from [`TWO_READINGS_MIN_ROBOTS`] robots on, the single
    /// reading below (see `gate::MatchGate` for the measurements behind the split).
    pub fn with_gate_for_team(self, robots: usize, forced: Option<bool>) -> Self {
        if forced.unwrap_or(robots >= TWO_READINGS_MIN_ROBOTS) {
            self.with_two_readings_gate()
        } else {
            let d = Self::new(self.mode, self.me);
            Self {
                match_min_inliers: d.match_min_inliers,
                radio_two_readings: d.radio_two_readings,
                radio_vetoes_to_drop: d.radio_vetoes_to_drop,
                ..self
            }
        }
    }

    pub fn new(mode: Localization, me: u32) -> Self {
        Self {
            mode,
            me,
            mapping: Mapping::LogOdds,
            radio: RadioConfig::default(),
            odom_noise: OdomNoiseConfig::default(),
            seed: me as u64,
            scan_map_beam_stride: PfConfig::default().scan_map_beam_stride,
            scan_map_extent_m: PfConfig::default().scan_map_extent_m,
            solve_period_ticks: 25,
            max_solve_backoff: 8,
            backoff_min_neighbours: 4,
            max_quiet_backoff: 4,
            max_solves_per_tick: 1,
            search_every: 4,
            track_supported_in_large_teams: true,
            history_ticks: 300,
            share_points: 10,
            fuse_min_belief: 0.9,
            fuse_max_sigma_m: 0.3,
            stable_solves: 4,
            stable_m: 0.3,
            match_min_inliers: 0.6,
            match_min_overlap: 60,
            match_points: 400,
            map_support_gain: 20.0,
            rssi_slack: 30.0,
            radio_two_readings: false,
            radio_vetoes_to_drop: 0,
            relay_frames: false,
            relay_min_confidence: 0.5,
            skip_unchanged: true,
            unchanged_own_growth: 0.05,
            budget_min_neighbours: 24,
            wide_match_period_ticks: 10,
            search_period_ticks: 5,
            loop_closure: true,
            tracking: false,
            heading_ref: true,
        }
    }

    /// The tick-valued periods rescaled from the default 5 Hz to a control period of
    /// `period_s` (same durations in seconds; unchanged at 0.2 s).
    pub fn with_control_period(self, period_s: f64) -> Self {
        use crate::timing::rescale_ticks;
        Self {
            solve_period_ticks: rescale_ticks(self.solve_period_ticks, period_s),
            wide_match_period_ticks: rescale_ticks(self.wide_match_period_ticks, period_s),
            search_period_ticks: rescale_ticks(self.search_period_ticks, period_s),
            history_ticks: rescale_ticks(self.history_ticks, period_s),
            ..self
        }
    }
}

/// A neighbour's frame as currently estimated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameState {
    /// `odom_self_from_odom_j`.
    pub transform: Pose2,
    pub confidence: f64,
    /// Position uncertainty (1 σ, m) of the estimate.
    pub sigma_m: f64,
    /// Refined and confirmed by map matching.
    pub map_supported: bool,
    /// Good enough to place the neighbour's map and position (fusion, planning).
    pub used: bool,
}

#[derive(Debug)]
struct PeerLoc {
    /// The neighbour's shared own-pose estimates by tick.
    traj: BTreeMap<u64, Pose2>,
    /// Our RSSI of the neighbour by tick, waiting for its pose of that tick.
    rssi: BTreeMap<u64, f64>,
    dgorl: Dgorl,
    frame: Option<FrameState>,
    /// The neighbour's estimates of other robots' frames.
    frames_of_peer: Vec<FrameEstimate>,
    new_edges: usize,
    last_match: Option<MatchResult>,
    /// Re-matches of the map-supported frame in a row that the radio ruled out.
    radio_vetoes: u32,
    /// Best DGORL transforms of the last solves (stability gate).
    recent: std::collections::VecDeque<Pose2>,
    /// The neighbour's own-pose confidence, from its last share.
    pose_confidence: f64,
    /// What was last set on the team map: (frame, fusion confidence).
    applied: Option<(Pose2, f64)>,
    /// Tick at which the frame is next solved (`None`: not scheduled yet).
    next_solve: Option<u64>,
    /// Current re-solve interval (ticks).
    solve_interval: u64,
    /// Solves since the last full DGORL search (see [`LocalizerConfig::search_every`]).
    since_search: u64,
    /// The last solve left an unsupported frame where it was (see
    /// [`LocalizerConfig::max_quiet_backoff`]).
    quiet: bool,
    /// The frame is relayed through this teammate ([`LocalizerConfig::relay_frames`]).
    relayed_via: Option<u32>,
    /// A frame the teammates' opinions contradicted ([`consistency::distrusts`]; on by default,
    /// `SEAL_TUNE=frame_distrust=0` turns it off) and the solves it still holds for:
    /// solves that land within [`consistency::DISAGREE_M`] of it stay unused until one
    /// lands elsewhere or [`consistency::DISTRUST_SOLVES`] have passed (then it is checked
    /// again). Meanwhile its solves are matched, and the frame used, where the teammates
    /// place it (`Localizer::relayed_frame`).
    distrusted: Option<(Pose2, u32)>,
    /// What the last solve read (`LocalizerConfig::skip_unchanged`); not checkpointed.
    last_inputs: Option<frames::SolveInputs>,
}

/// Counters of what the localization did (for logs and tests).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LocalizerStats {
    pub corrections: u64,
    pub edges: u64,
    pub solves: u64,
    /// Solves of them that only tracked the hypotheses ([`LocalizerConfig::search_every`]).
    pub tracked_solves: u64,
    /// Solves of them that searched (multi-start and wall pattern search) …
    pub searches: u64,
    /// … of them for a frame without map support.
    pub searches_unsupported: u64,
    pub matches_tried: u64,
    pub matches_accepted: u64,
    pub matches_rejected_by_rssi: u64,
    /// Map-supported frames dropped by the radio ([`LocalizerConfig::radio_vetoes_to_drop`]).
    pub frames_dropped_by_rssi: u64,
    /// Frames set on (or taken off) the team map: each re-places that neighbour's tiles.
    pub frames_applied: u64,
    /// … of them with the same transform, only the fusion weight changed.
    pub frames_reweighted: u64,
    /// Times a neighbour's frame started to be taken through a teammate.
    pub relayed_frames: u64,
    /// Second opinions on used frames through teammates ([`consistency`]) …
    pub frame_opinions: u64,
    /// … and checks in which some opinion disagreed with a neighbour's frame.
    pub frames_contradicted: u64,
    /// Frames taken out of use because the opinions on them disagreed ([`consistency::distrusts`])
    /// (on by default; `SEAL_TUNE=frame_distrust=0` turns it off).
    pub frames_distrusted: u64,
    /// Due solves skipped because nothing they read had changed
    /// ([`LocalizerConfig::skip_unchanged`]).
    pub solves_unchanged: u64,
    /// Wide map matches left for a later solve: the budget was spent
    /// ([`LocalizerConfig::wide_match_period_ticks`]).
    pub wide_matches_deferred: u64,
    /// DGORL searches replaced by tracking: the budget was spent
    /// ([`LocalizerConfig::search_period_ticks`]).
    pub searches_deferred: u64,
}

/// The localization of one agent.
pub struct Localizer {
    cfg: LocalizerConfig,
    model: RadioModel,
    pf: Option<ParticleFilter>,
    last_odom: Option<Pose2>,
    /// `estimate = offset ∘ odom` in the dead-reckoning modes (identity unless restored).
    offset: Pose2,
    restore: Option<LocalizationCheckpoint>,
    estimate: Pose2,
    history: BTreeMap<u64, Pose2>,
    peers: BTreeMap<u32, PeerLoc>,
    known: BTreeMap<u32, Pose2>,
    stats: LocalizerStats,
    /// The tick of the frame update in progress and the first tick at which the next wide
    /// map match may run ([`LocalizerConfig::wide_match_period_ticks`]).
    wide_budget: (u64, u64),
    /// The first tick at which the next DGORL search may run
    /// ([`LocalizerConfig::search_period_ticks`]).
    search_ready_at: u64,
    /// Frame decisions not yet taken ([`Self::take_frame_events`]).
    frame_events: Vec<consistency::FrameEvent>,
    /// The own pose graph ([`super::graph`]): `seal` with the filter's own scan map only.
    closer: Option<LoopCloser>,
}

impl Localizer {
    /// `known`: neighbours' frames handed over (known-start mode only).
    pub fn new(cfg: LocalizerConfig, known: BTreeMap<u32, Pose2>) -> Self {
        let model = RadioModel::from_config(&cfg.radio);
        let pf = matches!(cfg.mode, Localization::Seal | Localization::SlamKnownStart).then(|| {
            ParticleFilter::new(
                PfConfig {
                    noise: cfg.odom_noise,
                    seed: cfg.seed,
                    map_source: match cfg.mapping {
                        Mapping::LogOdds => MapSource::Caller,
                        Mapping::Gp => MapSource::Own,
                    },
                    scan_map_beam_stride: cfg.scan_map_beam_stride.max(1),
                    scan_map_extent_m: cfg.scan_map_extent_m,
                    heading: super::pf::heading::HeadingConfig {
                        enabled: cfg.heading_ref,
                        ..Default::default()
                    },
                    ..PfConfig::default()
                },
                Pose2::IDENTITY,
            )
        });
        Self {
            model,
            pf,
            last_odom: None,
            offset: Pose2::IDENTITY,
            restore: None,
            estimate: Pose2::IDENTITY,
            history: BTreeMap::new(),
            peers: BTreeMap::new(),
            known,
            stats: LocalizerStats::default(),
            wide_budget: (0, 0),
            search_ready_at: 0,
            frame_events: Vec::new(),
            closer: (cfg.loop_closure
                && cfg.mode == Localization::Seal
                && cfg.mapping == Mapping::Gp)
                .then(|| {
                    let mut lc = LoopCloser::new(GraphConfig::default(), ClosureConfig::default());
                    if cfg.tracking {
                        lc.tracker = Some(super::graph::track::Tracker::default());
                    }
                    lc
                }),
            cfg,
        }
    }

    /// Counters of the scan-to-key-frame tracking (`None` when it is off).
    pub fn track_stats(&self) -> Option<super::graph::track::TrackStats> {
        let lc = self.closer.as_ref()?;
        lc.tracker.as_ref().map(|t| t.stats())
    }

    /// What the loop closure did (`None` where it does not run).
    pub fn closure_stats(&self) -> Option<ClosureStats> {
        self.closer.as_ref().map(|c| c.stats())
    }

    /// The loop-closure attempts since the last call (for the decision log).
    /// The frame decisions since the last call (the decision log's `frame` events).
    pub fn take_frame_events(&mut self) -> Vec<consistency::FrameEvent> {
        std::mem::take(&mut self.frame_events)
    }

    pub fn take_closure_events(&mut self) -> Vec<ClosureEvent> {
        self.closer
            .as_mut()
            .map(LoopCloser::take_events)
            .unwrap_or_default()
    }

    pub fn mode(&self) -> Localization {
        self.cfg.mode
    }

    pub fn stats(&self) -> LocalizerStats {
        self.stats
    }

    /// Continues from a checkpoint: the next [`Self::update_own`] places the estimate at
    /// `estimate ∘ odom⁻¹ ∘ odom_now`; the neighbours' frames are restored as they were.
    pub fn restore(&mut self, ck: &LocalizationCheckpoint) {
        self.restore = Some(ck.clone());
        if self.closer.take().is_some() {
            // The graph is not checkpointed: a new one would start at the restored pose
            // without the scans the filter's seeded map holds, and its re-anchored map
            // would lose them.
            tracing::info!("loop closure off after a checkpoint restore");
        }
        for &(robot, t, conf, map_supported) in &ck.frames {
            if robot == self.cfg.me || !t.is_finite() || !conf.is_finite() {
                continue;
            }
            let used = map_supported || self.cfg.mode == Localization::Dgorl;
            let p = self.peer(robot);
            p.frame = Some(FrameState {
                transform: t,
                confidence: conf.clamp(0.0, 1.0),
                sigma_m: f64::NAN,
                map_supported,
                used,
            });
        }
    }

    /// What a checkpoint needs.
    pub fn checkpoint(&self) -> Option<LocalizationCheckpoint> {
        let odom = self.last_odom?;
        Some(LocalizationCheckpoint {
            estimate: self.estimate,
            odom,
            frames: self
                .peers
                .iter()
                .filter_map(|(&id, p)| {
                    p.frame
                        .map(|f| (id, f.transform, f.confidence, f.map_supported))
                })
                .collect(),
            heading: self.pf.as_ref().map(|pf| pf.heading().state()),
        })
    }

    fn peer(&mut self, id: u32) -> &mut PeerLoc {
        let model = self.model;
        self.peers.entry(id).or_insert_with(|| PeerLoc {
            traj: BTreeMap::new(),
            rssi: BTreeMap::new(),
            dgorl: Dgorl::new(DgorlConfig::default(), model),
            frame: None,
            frames_of_peer: Vec::new(),
            new_edges: 0,
            last_match: None,
            radio_vetoes: 0,
            recent: std::collections::VecDeque::new(),
            pose_confidence: 1.0,
            applied: None,
            next_solve: None,
            solve_interval: 0,
            since_search: 0,
            quiet: false,
            relayed_via: None,
            distrusted: None,
            last_inputs: None,
        })
    }

    /// The own pose of this tick, from the odometry of this tick and (seal) the scan
    /// against the own map before the scan is integrated.
    pub fn update_own<V: OccupancyView + ?Sized>(
        &mut self,
        tick: u64,
        odom: Pose2,
        own_map: &V,
        scan: Option<&Scan>,
    ) -> Pose2 {
        if let Some(ck) = self.restore.take() {
            self.offset = ck.estimate.compose(&ck.odom.inverse());
            if let Some(pf) = &mut self.pf {
                pf.reset(self.offset.compose(&odom));
                restore_heading(tick, pf, ck.heading.as_ref());
            }
            self.last_odom = Some(odom);
        }
        let est = match &mut self.pf {
            Some(pf) => {
                if let Some(prev) = self.last_odom {
                    pf.predict(prev, odom);
                }
                let mut corrected = None;
                if let Some(scan) = scan.filter(|s| s.tick() == tick && !s.is_empty()) {
                    let closer = &mut self.closer;
                    let polish = |est, cov| closer.as_mut()?.track(est, cov, scan, odom);
                    if let super::pf::Correction::Updated { .. } =
                        pf.correct_polished(own_map, scan, polish)
                    {
                        self.stats.corrections += 1;
                        corrected = Some(scan);
                    }
                    log_heading_use(tick, pf.take_heading_use());
                }
                if let (Some(lc), Some(scan)) = (&mut self.closer, corrected) {
                    if let Some(c) = lc.on_estimate(tick, pf.estimate(), scan) {
                        pf.shift(c.world_from_old);
                        if c.rebuild_map {
                            pf.rebuild_scan_map(lc.keyframe_scans());
                        }
                    }
                }
                pf.estimate()
            }
            None => self.offset.compose(&odom),
        };
        self.last_odom = Some(odom);
        self.estimate = est;
        self.history.insert(tick, est);
        let keep_from = tick.saturating_sub(self.cfg.history_ticks);
        while let Some((&t, _)) = self.history.first_key_value() {
            if t >= keep_from {
                break;
            }
            self.history.remove(&t);
        }
        est
    }

    pub fn estimate(&self) -> Pose2 {
        self.estimate
    }

    /// The heading reference's fixes used, gated and used beyond the gate (`None` without
    /// a filter or when disabled).
    pub fn heading_counts(&self) -> Option<(u64, u64, u64)> {
        let pf = self.pf.as_ref().filter(|p| p.config().heading.enabled)?;
        let h = pf.heading();
        Some((h.applied, h.gated, h.recovered))
    }

    /// 1-σ position uncertainty of the own pose (NaN in the dead-reckoning modes).
    pub fn pose_sigma_m(&self) -> f64 {
        self.pf.as_ref().map_or(f64::NAN, |p| p.pose_sigma_m())
    }

    /// Entropy of the own-pose belief (Eq. 14; NaN in the dead-reckoning modes).
    pub fn pose_entropy(&self) -> f64 {
        self.pf.as_ref().map_or(f64::NAN, |p| p.entropy())
    }

    /// Own-pose confidence in `[0, 1]`: one minus the Eq. 14 entropy normalised by its
    /// maximum `ln N` (0 when the particles are spread over as many bins as there are
    /// particles, 1 when they share one); 1 in the dead-reckoning modes. This is what weighs
    /// this robot's map in its neighbours' fusion.
    pub fn pose_confidence(&self) -> f64 {
        self.pf.as_ref().map_or(1.0, |p| {
            let n = p.particles().len().max(2) as f64;
            (1.0 - p.entropy() / n.ln()).clamp(0.0, 1.0)
        })
    }

    fn estimates_frames(&self) -> bool {
        matches!(self.cfg.mode, Localization::Dgorl | Localization::Seal)
    }

    /// Trajectories are shared where a neighbour can place them: the modes estimating
    /// frames (range edges) and known-start (its neighbours' positions, for `ale_m`).
    fn shares_trajectory(&self) -> bool {
        self.cfg.mode != Localization::Odometry
    }
}

#[cfg(test)]
mod tests;

/// Continues the filter's heading reference from a checkpoint, with a line saying how.
fn restore_heading(
    tick: u64,
    pf: &mut super::pf::ParticleFilter,
    state: Option<&super::pf::heading::HeadingState>,
) {
    let Some(state) = state else {
        tracing::info!(
            tick,
            "heading reference: the checkpoint has none; learned again at the restored estimate"
        );
        return;
    };
    if !pf.restore_heading(state) {
        tracing::warn!(
            tick,
            ?state,
            "heading reference: the checkpoint's state is invalid; learned again at the \
             restored estimate"
        );
        return;
    }
    match (state.reference, state.off) {
        (Some(r), false) => tracing::info!(
            tick,
            walls_deg = r.to_degrees(),
            fixes = state.judged,
            agreed = state.agreed,
            "heading reference restored from the checkpoint"
        ),
        (None, false) => tracing::info!(
            tick,
            "heading reference restored from the checkpoint: not learned yet (still in its window)"
        ),
        (_, true) => tracing::info!(
            tick,
            "heading reference restored from the checkpoint: not used (as before the restart)"
        ),
    }
}

/// A log line when the heading reference is fixed or switched off (the other uses are
/// counted in the localization summary).
fn log_heading_use(tick: u64, used: Option<super::pf::heading::FixUse>) {
    use super::pf::heading::FixUse;
    match used {
        Some(FixUse::Fixed { theta_rad, fixes }) => tracing::info!(
            tick,
            walls_deg = theta_rad.to_degrees(),
            fixes,
            "heading reference fixed: the walls run at this angle (mod 90°) in the own frame"
        ),
        Some(FixUse::SwitchedOff { agreed, fixes }) => tracing::info!(
            tick,
            agreed,
            fixes,
            "heading reference switched off: too few scans' walls agree with it (not one grid)"
        ),
        Some(FixUse::Applied {
            innovation_rad,
            recovery_started: true,
            ..
        }) => tracing::info!(
            tick,
            error_deg = innovation_rad.to_degrees(),
            "heading reference: the last scans' walls agree the estimate is off by this much; \
             pulling it back"
        ),
        Some(FixUse::NotLearned) => tracing::info!(
            tick,
            "heading reference not used: no straight walls in view before the robot had moved \
             (a reference learned later would keep the odometry's heading error)"
        ),
        _ => {}
    }
}
