//! Evaluation: metrics of a run against ground truth (DESIGN §7).
//!
//! Agents' maps and pose estimates live in their own `odom_i` frames; they are placed in
//! `world` with the agent's true start pose (`world_from_odom_i = starts[i]`) and nothing
//! else, so drift shows (DESIGN §4).

use ipc_types::tiles::TileStore;
use ipc_types::Pose2;
use world_server::world::World;

use crate::evaluation::mapmetrics::{self, MapComparison, TruthGrid};
use crate::evaluation::maps;
use crate::evaluation::placement::{placed_maps, start_of, PlacedMap};
use crate::evaluation::record::{ProgressSample, RelativeSample, RunRecord, Stamped};
use crate::evaluation::schema::{
    AgentReport, DoorwayReport, MapAccuracy, ProcessReport, Report, RobustnessReport, RunReport,
    TeamReport,
};
use crate::evaluation::{seen, unexplored};

/// Samples of two trajectories are paired when their simulated times differ by at most this.
pub const TIME_MATCH_TOLERANCE_S: f64 = 1e-6;

/// Explored-fraction threshold of `time_to_90_s` (Explore-Bench).
pub const TIME_TO_90_THRESHOLD: f64 = 0.9;

/// Precomputed reachable cells of a world, for evaluating explored fractions many times
/// during a run (once per simulated second).
#[derive(Debug, Clone)]
pub struct Coverage {
    /// World-frame centres of the reachable free cells.
    centers: Vec<(f64, f64)>,
}

impl Coverage {
    /// `reachable` is indexed like `world.occupied` (from [`World::reachable_free`]); cells
    /// beyond its length count as unreachable.
    pub fn new(world: &World, reachable: &[bool]) -> Self {
        let mut centers = Vec::new();
        for cy in 0..world.height {
            for cx in 0..world.width {
                if reachable
                    .get(cy * world.width + cx)
                    .copied()
                    .unwrap_or(false)
                {
                    centers.push(world.cell_center(cx as i64, cy as i64));
                }
            }
        }
        Coverage { centers }
    }

    /// Number of reachable free cells.
    pub fn reachable_cells(&self) -> usize {
        self.centers.len()
    }

    /// Share of reachable free cells that any of the maps marks observed; 0 when nothing is
    /// reachable. Each map comes with its `world_from_odom` (the agent's true start pose).
    pub fn team_fraction(&self, maps: &[(&TileStore, Pose2)]) -> f64 {
        self.fractions(maps).0
    }

    /// The team fraction and each map's own share of reachable free cells observed: one
    /// lookup per map and cell serves both ([`Self::team_fraction`] and
    /// [`Self::agent_fraction`] are its parts).
    pub fn fractions(&self, maps: &[(&TileStore, Pose2)]) -> (f64, Vec<f64>) {
        if self.centers.is_empty() {
            return (0.0, vec![0.0; maps.len()]);
        }
        let mut team = vec![false; self.centers.len()];
        let mut own = Vec::with_capacity(maps.len());
        for (m, p) in maps {
            if m.tiles.is_empty() {
                own.push(0.0);
                continue;
            }
            let placed = PlacedMap::new(m, *p);
            let mut seen = 0usize;
            for (t, &(x, y)) in team.iter_mut().zip(&self.centers) {
                if placed.at_world(x, y) != 0 {
                    seen += 1;
                    *t = true;
                }
            }
            own.push(seen as f64 / self.centers.len() as f64);
        }
        let seen = team.iter().filter(|&&t| t).count();
        (seen as f64 / self.centers.len() as f64, own)
    }

    /// Share of reachable free cells that one map marks observed.
    pub fn agent_fraction(&self, map: &TileStore, world_from_odom: Pose2) -> f64 {
        self.team_fraction(&[(map, world_from_odom)])
    }
}

/// Team explored fraction (DESIGN §7): share of reachable free world cells that any agent's
/// map marks observed (value ≠ 0) at the cell centre mapped into that agent's `odom` frame.
/// `maps` pairs each map with its agent's true start pose. For repeated calls on the same
/// world, build a [`Coverage`] once instead.
pub fn explored_fraction(world: &World, reachable: &[bool], maps: &[(&TileStore, Pose2)]) -> f64 {
    let placed: Vec<PlacedMap> = maps.iter().map(|(m, p)| PlacedMap::new(m, *p)).collect();
    let (mut total, mut seen) = (0usize, 0usize);
    for cy in 0..world.height {
        for cx in 0..world.width {
            if !reachable
                .get(cy * world.width + cx)
                .copied()
                .unwrap_or(false)
            {
                continue;
            }
            total += 1;
            let (x, y) = world.cell_center(cx as i64, cy as i64);
            if placed.iter().any(|m| m.at_world(x, y) != 0) {
                seen += 1;
            }
        }
    }
    if total == 0 {
        0.0
    } else {
        seen as f64 / total as f64
    }
}

/// Explored fraction of one agent's map alone.
pub fn agent_explored_fraction(
    world: &World,
    reachable: &[bool],
    map: &TileStore,
    start: Pose2,
) -> f64 {
    explored_fraction(world, reachable, &[(map, start)])
}

/// Position error (m) of one estimate in `odom` against the true pose in `world`.
pub fn pose_error_m(truth: &Pose2, estimate_odom: &Pose2, start: &Pose2) -> f64 {
    start.compose(estimate_odom).distance_to(truth)
}

/// Pairs of (truth, estimate in `odom`) samples with equal simulated time (within
/// [`TIME_MATCH_TOLERANCE_S`]); each sample is used at most once, unmatched ones are skipped.
fn matched_pairs<'a>(truth: &'a [Stamped], estimate: &'a [Stamped]) -> Vec<(&'a Pose2, &'a Pose2)> {
    let sorted = |v: &'a [Stamped]| {
        let mut s: Vec<&Stamped> = v.iter().filter(|s| s.sim_time_s.is_finite()).collect();
        s.sort_by(|a, b| a.sim_time_s.total_cmp(&b.sim_time_s));
        s
    };
    let (t, e) = (sorted(truth), sorted(estimate));
    let (mut i, mut j) = (0, 0);
    let mut pairs = Vec::with_capacity(t.len().min(e.len()));
    while i < t.len() && j < e.len() {
        let dt = t[i].sim_time_s - e[j].sim_time_s;
        if dt.abs() <= TIME_MATCH_TOLERANCE_S {
            pairs.push((&t[i].pose, &e[j].pose));
            i += 1;
            j += 1;
        } else if dt < 0.0 {
            i += 1;
        } else {
            j += 1;
        }
    }
    pairs
}

/// Mean error of an agent's relative-position estimates (DESIGN §7 `ale_m`); None without
/// any estimate (e.g. the odometry mode, which places no neighbour).
pub fn ale_m(samples: &[RelativeSample]) -> Option<f64> {
    let errs: Vec<f64> = samples
        .iter()
        .map(|s| s.error_m)
        .filter(|e| e.is_finite())
        .collect();
    (!errs.is_empty()).then(|| errs.iter().sum::<f64>() / errs.len() as f64)
}

/// Share of the (sample, teammate) slots that had an estimate; None without slots.
fn coverage_of(estimated: u64, slots: u64) -> Option<f64> {
    (slots > 0).then(|| estimated as f64 / slots as f64)
}

/// Absolute trajectory error: RMSE of position error, the estimate mapped into `world` by
/// `start ∘ estimate`. None when no sample pair matches (or none is finite).
pub fn ate_m(truth: &[Stamped], estimate_odom: &[Stamped], start: Pose2) -> Option<f64> {
    let (mut sum_sq, mut n) = (0.0, 0usize);
    for (t, e) in matched_pairs(truth, estimate_odom) {
        let err = pose_error_m(t, e, &start);
        if err.is_finite() {
            sum_sq += err * err;
            n += 1;
        }
    }
    (n > 0).then(|| (sum_sq / n as f64).sqrt())
}

/// ATE after the rigid motion (rotation + translation in the plane, no scale) that best fits
/// the placed estimate onto the truth (Umeyama/Kabsch in 2-D; `evo_ape tum … --align` does
/// the same in 3-D): what is left of the error once a constant offset of the whole
/// trajectory (e.g. an early heading error) is taken out. Not DESIGN §7's `ate_m`, which
/// aligns nothing; reported beside it for comparison with papers that align. None without
/// two finite matched pairs.
pub fn ate_aligned_m(truth: &[Stamped], estimate_odom: &[Stamped], start: Pose2) -> Option<f64> {
    let pairs: Vec<((f64, f64), (f64, f64))> = matched_pairs(truth, estimate_odom)
        .into_iter()
        .map(|(t, e)| {
            let p = start.compose(e);
            ((p.x_m, p.y_m), (t.x_m, t.y_m))
        })
        .filter(|((ex, ey), (tx, ty))| {
            ex.is_finite() && ey.is_finite() && tx.is_finite() && ty.is_finite()
        })
        .collect();
    if pairs.len() < 2 {
        return None;
    }
    let n = pairs.len() as f64;
    let (mut ecx, mut ecy, mut tcx, mut tcy) = (0.0, 0.0, 0.0, 0.0);
    for ((ex, ey), (tx, ty)) in &pairs {
        ecx += ex;
        ecy += ey;
        tcx += tx;
        tcy += ty;
    }
    let (ecx, ecy, tcx, tcy) = (ecx / n, ecy / n, tcx / n, tcy / n);
    // The rotation R(θ) minimising Σ |R e' − t'|² over centred points.
    let (mut dot, mut cross) = (0.0, 0.0);
    for ((ex, ey), (tx, ty)) in &pairs {
        let (ex, ey, tx, ty) = (ex - ecx, ey - ecy, tx - tcx, ty - tcy);
        dot += ex * tx + ey * ty;
        cross += ex * ty - ey * tx;
    }
    let (s, c) = cross.atan2(dot).sin_cos();
    let sum_sq: f64 = pairs
        .iter()
        .map(|((ex, ey), (tx, ty))| {
            let (ex, ey) = (ex - ecx, ey - ecy);
            let (rx, ry) = (c * ex - s * ey, s * ex + c * ey);
            (rx - (tx - tcx)).powi(2) + (ry - (ty - tcy)).powi(2)
        })
        .sum();
    Some((sum_sq / n).sqrt())
}

/// Simulated time of the first progress sample whose team explored fraction reaches 0.9.
pub fn time_to_90_s(progress: &[ProgressSample]) -> Option<f64> {
    time_to_fraction_s(progress, TIME_TO_90_THRESHOLD)
}

/// Simulated time of the first progress sample whose team explored fraction reaches
/// `fraction`.
pub fn time_to_fraction_s(progress: &[ProgressSample], fraction: f64) -> Option<f64> {
    progress
        .iter()
        .find(|p| p.explored_fraction >= fraction && p.sim_time_s.is_finite())
        .map(|p| p.sim_time_s)
}

/// Length of a trajectory (sum of consecutive position steps; non-finite steps skipped).
pub fn path_length_m(trajectory: &[Stamped]) -> f64 {
    trajectory
        .windows(2)
        .map(|w| w[0].pose.distance_to(&w[1].pose))
        .filter(|d| d.is_finite())
        .sum()
}

/// Sum of the agents' true path lengths (DESIGN §7 `total_distance_m`).
pub fn total_distance_m(record: &RunRecord) -> f64 {
    record
        .agents
        .iter()
        .map(|a| a.distance_m)
        .filter(|d| d.is_finite())
        .sum()
}

/// CPU seconds per simulated second × 100 (DESIGN §7); None if unknown or no simulated time.
pub fn cpu_percent_realtime(cpu_s: Option<f64>, sim_time_s: f64) -> Option<f64> {
    let cpu_s = cpu_s?;
    (sim_time_s > 0.0 && sim_time_s.is_finite() && cpu_s.is_finite())
        .then(|| cpu_s / sim_time_s * 100.0)
}

/// Simulated seconds per wall second; None when the wall time is zero or unknown.
pub fn real_time_factor(sim_time_s: f64, wall_time_s: f64) -> Option<f64> {
    (wall_time_s > 0.0 && wall_time_s.is_finite() && sim_time_s.is_finite())
        .then(|| sim_time_s / wall_time_s)
}

/// Mean of the known values; None when there is none.
fn mean_known(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in values.flatten().filter(|v| v.is_finite()) {
        sum += v;
        n += 1;
    }
    (n > 0).then(|| sum / n as f64)
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|v| v.is_finite())
}

/// The reachable free cells of DESIGN §7: [`World::reachable_free`] seeded at the true
/// start positions (nothing without a finite start).
pub fn reachable_of(record: &RunRecord, world: &World) -> Vec<bool> {
    let from: Vec<(f64, f64)> = record
        .starts
        .iter()
        .filter(|p| p.is_finite())
        .map(|p| (p.x_m, p.y_m))
        .collect();
    if from.is_empty() {
        vec![false; world.width * world.height]
    } else {
        world.reachable_free(&from)
    }
}

/// The ground truth the map metrics compare with: walls, the walls the lidars saw
/// (replayed from the record, [`seen::seen_wall_cells`]) and doorways.
pub fn truth_of(record: &RunRecord, world: &World) -> TruthGrid {
    TruthGrid::new(world, &seen::seen_wall_cells(world, record))
}

/// Computes every report.json metric but the decision-log counts
/// ([`crate::evaluation::decisions`]). The reachable mask comes from [`reachable_of`].
pub fn evaluate(record: &RunRecord, world: &World) -> Report {
    evaluate_with_reachable(record, world, &reachable_of(record, world))
}

/// [`evaluate`] with a precomputed reachable mask (indexed like `world.occupied`).
pub fn evaluate_with_reachable(record: &RunRecord, world: &World, reachable: &[bool]) -> Report {
    evaluate_with_truth(record, world, reachable, &truth_of(record, world))
}

/// [`evaluate`] with a precomputed reachable mask and ground truth.
pub fn evaluate_with_truth(
    record: &RunRecord,
    world: &World,
    reachable: &[bool],
    truth: &TruthGrid,
) -> Report {
    let info = &record.run;
    let sim_time_s = info.sim_time_s;
    let coverage = Coverage::new(world, reachable);

    // Each agent's final fused map against the truth (the map `map_ssim` scores).
    let comparisons: Vec<Option<MapComparison>> = record
        .agents
        .iter()
        .map(|a| match (&a.fused_map, start_of(record, a.id)) {
            (Some(m), Some(s)) => Some(mapmetrics::compare(
                truth,
                &maps::classify_agent_map(world, m, s),
            )),
            _ => None,
        })
        .collect();

    let agents: Vec<AgentReport> = record
        .agents
        .iter()
        .zip(&comparisons)
        .map(|(a, cmp)| {
            let start = start_of(record, a.id);
            AgentReport {
                id: a.id,
                pid: a.proc.pids.last().copied(),
                pids: a.proc.pids.clone(),
                restarts: a.restarts,
                peak_rss_mb: finite(a.proc.peak_rss_mb),
                peak_anon_rss_mb: finite(a.proc.peak_anon_rss_mb),
                cpu_percent_realtime: cpu_percent_realtime(a.proc.cpu_s, sim_time_s),
                bytes_sent: a.bytes_sent,
                bytes_received: a.bytes_received,
                bytes_published: record.robustness.bytes_published(a.id),
                max_envelope_bytes: a.max_envelope_bytes,
                envelopes_rejected: a.envelopes_rejected,
                statuses_rejected: a.statuses_rejected,
                share_messages_unparsed: a.share_messages_unparsed,
                map_tiles_unapplied: a.map_tiles_unapplied,
                distance_m: finite_or_zero(a.distance_m),
                collisions: a.collisions,
                ate_m: start.and_then(|s| ate_m(&a.truth, &a.estimate_odom, s)),
                ate_aligned_m: start.and_then(|s| ate_aligned_m(&a.truth, &a.estimate_odom, s)),
                ale_m: ale_m(&a.relative),
                ale_coverage: coverage_of(a.relative.len() as u64, a.relative_slots),
                map_ssim: cmp.as_ref().and_then(|c| c.map_ssim),
                explored_fraction: start.map(|s| coverage.agent_fraction(&a.map, s)),
                final_state: a.final_state.clone(),
                map_accuracy: cmp.as_ref().map(|c| c.accuracy.clone()).unwrap_or_default(),
                decisions: Default::default(),
            }
        })
        .collect();

    let doorways: Vec<DoorwayReport> = truth
        .doorways
        .iter()
        .enumerate()
        .map(|(k, d)| DoorwayReport {
            center_m: [d.center_m.0, d.center_m.1],
            width_m: d.width_m,
            depth_m: d.depth_m,
            passage_axis: d.axis.as_str().to_string(),
            closed_by: record
                .agents
                .iter()
                .zip(&comparisons)
                .filter(|(_, c)| c.as_ref().is_some_and(|c| c.closed_doorways.contains(&k)))
                .map(|(a, _)| a.id)
                .collect(),
        })
        .collect();
    let scored: Vec<&MapAccuracy> = comparisons.iter().flatten().map(|c| &c.accuracy).collect();
    let closed_by_any = doorways.iter().filter(|d| !d.closed_by.is_empty()).count();
    let left = unexplored::unexplored(world, reachable, &placed_maps(record));

    let team = TeamReport {
        explored_fraction: coverage.team_fraction(&placed_maps(record)),
        // DESIGN §7: mean over the agents whose final fused map is known.
        map_ssim: mean_known(agents.iter().map(|a| a.map_ssim)),
        mapping_time_s: finite(record.mapping_time_s),
        time_to_90_s: time_to_90_s(&record.progress),
        total_distance_m: total_distance_m(record),
        ate_m: mean_known(agents.iter().map(|a| a.ate_m)),
        ate_aligned_m: mean_known(agents.iter().map(|a| a.ate_aligned_m)),
        // DESIGN §7: mean over the agents that estimated any neighbour.
        ale_m: mean_known(agents.iter().map(|a| a.ale_m)),
        ale_coverage: coverage_of(
            record.agents.iter().map(|a| a.relative.len() as u64).sum(),
            record.agents.iter().map(|a| a.relative_slots).sum(),
        ),
        collisions: record.agents.iter().map(|a| a.collisions as u64).sum(),
        restarts: record.agents.iter().map(|a| a.restarts as u64).sum(),
        lidar_coverage_fraction: record
            .progress
            .last()
            .map(|p| p.lidar_coverage_fraction)
            .filter(|v| v.is_finite()),
        map_accuracy: mapmetrics::team_accuracy(&scored, closed_by_any),
        doorways_total: doorways.len(),
        doorways,
        unexplored_reachable_fraction: left.fraction,
        unexplored_regions: left.regions,
        unexplored_region_count: left.region_count,
        decisions: Default::default(),
        region_goal_share: None,
    };

    Report {
        run: RunReport {
            run_id: info.run_id.clone(),
            world: info.world.clone(),
            robots: info.robots,
            seed: info.seed,
            strategy: info.strategy.clone(),
            localization: info.localization.clone(),
            mapping: info.mapping.clone(),
            sim_time_s: finite_or_zero(sim_time_s),
            wall_time_s: finite_or_zero(info.wall_time_s),
            real_time_factor: real_time_factor(sim_time_s, info.wall_time_s),
            finished: info.finished,
            end_reason: info.end_reason.clone(),
        },
        team,
        agents,
        world_server: ProcessReport {
            pid: record.world_server.pids.last().copied(),
            pids: record.world_server.pids.clone(),
            peak_rss_mb: finite(record.world_server.peak_rss_mb),
            cpu_percent_realtime: cpu_percent_realtime(record.world_server.cpu_s, sim_time_s),
            lockstep: record.world_server.lockstep.clone(),
        },
        robustness: Some(RobustnessReport::from_record(&record.robustness)),
        remote: record.remote.clone(),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::fixtures::{boxed_world, flood, sample_record, stamped, store_with};
    use crate::evaluation::placement::TileLookup;
    use ipc_types::tiles::CELL_M;

    #[test]
    fn ate_of_straight_line_with_known_offset() {
        let start = Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2);
        // Truth drives along world +y from the start; the estimate (in odom, whose +x is
        // world +y) is 0.3 m short in odom x, i.e. 0.3 m behind in world y.
        let truth: Vec<Stamped> = (0..50)
            .map(|k| stamped(k as f64 * 0.2, 1.0, 2.0 + 0.02 * k as f64, 1.57))
            .collect();
        let est: Vec<Stamped> = (0..50)
            .map(|k| stamped(k as f64 * 0.2, 0.02 * k as f64 - 0.3, 0.0, 0.0))
            .collect();
        let ate = ate_m(&truth, &est, start).unwrap();
        assert!((ate - 0.3).abs() < 1e-9, "ate {ate}");
        // A constant 0.4 m lateral offset: odom +y is world −x.
        let est2: Vec<Stamped> = (0..50)
            .map(|k| stamped(k as f64 * 0.2, 0.02 * k as f64, 0.4, 0.0))
            .collect();
        assert!((ate_m(&truth, &est2, start).unwrap() - 0.4).abs() < 1e-9);
    }

    #[test]
    fn aligned_ate_removes_a_rigid_offset_and_keeps_the_rest() {
        // A curved true path; the estimate is the same path turned by 5° about a far point
        // and shifted: unaligned it is off by decimetres, aligned by nothing.
        let truth: Vec<Stamped> = (0..80)
            .map(|k| {
                let a = k as f64 * 0.05;
                stamped(k as f64 * 0.2, 2.0 * a.cos(), 3.0 * a.sin(), a)
            })
            .collect();
        let off = Pose2::new(0.3, -0.2, 5f64.to_radians());
        let est: Vec<Stamped> = truth
            .iter()
            .map(|s| Stamped {
                sim_time_s: s.sim_time_s,
                pose: off.compose(&s.pose),
            })
            .collect();
        let start = Pose2::IDENTITY;
        assert!(ate_m(&truth, &est, start).unwrap() > 0.2);
        let aligned = ate_aligned_m(&truth, &est, start).unwrap();
        assert!(aligned < 1e-9, "aligned {aligned}");
        // A non-rigid error (the estimate's y stretched by 10 %) survives the alignment, and
        // the alignment never makes the error larger.
        let stretched: Vec<Stamped> = truth
            .iter()
            .map(|s| stamped(s.sim_time_s, s.pose.x_m, 1.1 * s.pose.y_m, s.pose.yaw_rad))
            .collect();
        let (raw, fit) = (
            ate_m(&truth, &stretched, start).unwrap(),
            ate_aligned_m(&truth, &stretched, start).unwrap(),
        );
        assert!(fit > 0.05 && fit <= raw + 1e-12, "raw {raw} aligned {fit}");
        // Fewer than two matched pairs: nothing to align.
        assert_eq!(ate_aligned_m(&truth[..1], &est[..1], start), None);
    }

    #[test]
    fn ate_matches_only_equal_times() {
        let start = Pose2::IDENTITY;
        let truth = vec![stamped(0.0, 0.0, 0.0, 0.0), stamped(1.0, 1.0, 0.0, 0.0)];
        // t = 0.5 has no truth; t = 1.0 + 1e-9 matches; unsorted input.
        let est = vec![
            stamped(1.0 + 1e-9, 1.0, 2.0, 0.0),
            stamped(0.5, 100.0, 0.0, 0.0),
        ];
        assert!((ate_m(&truth, &est, start).unwrap() - 2.0).abs() < 1e-12);
        assert_eq!(ate_m(&truth, &[], start), None);
        assert_eq!(ate_m(&[], &[], start), None);
        assert_eq!(ate_m(&truth, &[stamped(0.3, 0.0, 0.0, 0.0)], start), None);
        let nan = vec![stamped(f64::NAN, 0.0, 0.0, 0.0)];
        assert_eq!(ate_m(&nan, &nan, start), None);
    }

    #[test]
    fn explored_fraction_places_maps_by_rotated_start() {
        // 10 × 10 world, interior 8 × 8 = 64 reachable cells, origin (-1, 2).
        let world = boxed_world(10, 10, -1.0, 2.0);
        let start = Pose2::new(-0.75, 2.25, std::f64::consts::FRAC_PI_2);
        let reachable = flood(&world, &[(start.x_m, start.y_m)]);
        assert_eq!(reachable.iter().filter(|&&r| r).count(), 64);
        // The start is the corner of world cells (4..5, 4..5). Odom +x is world +y, odom +y
        // is world −x. Odom cell (2, 0) (centre (0.125, 0.025)) ↦ world (−0.775, 2.375) =
        // cell (4, 7); odom (0, 1) ↦ world (−0.825, 2.275) = cell (3, 5); odom (−1, −1) ↦
        // world (−0.725, 2.225) = cell (5, 4).
        let store = store_with(&[(2, 0), (0, 1), (-1, -1)], -20);
        let maps = [(&store, start)];
        let frac = explored_fraction(&world, &reachable, &maps);
        assert!((frac - 3.0 / 64.0).abs() < 1e-12, "{frac}");
        let cov = Coverage::new(&world, &reachable);
        assert_eq!(cov.reachable_cells(), 64);
        assert!((cov.team_fraction(&maps) - frac).abs() < 1e-15);
        // Check the exact cells through the renderer-level lookup.
        let placed = PlacedMap::new(&store, start);
        let observed: Vec<(i64, i64)> = (0..10)
            .flat_map(|cy| (0..10).map(move |cx| (cx, cy)))
            .filter(|&(cx, cy)| {
                let (x, y) = world.cell_center(cx, cy);
                placed.at_world(x, y) != 0
            })
            .collect();
        assert_eq!(observed, vec![(5, 4), (3, 5), (4, 7)]);
        // Lookup agrees with TileStore::at everywhere.
        let lookup = TileLookup::new(&store);
        for gx in -40..40 {
            for gy in -40..40 {
                let (x, y) = ((gx as f64 + 0.5) * CELL_M, (gy as f64 + 0.5) * CELL_M);
                assert_eq!(lookup.at(x, y), store.at(x, y));
            }
        }
    }

    #[test]
    fn team_fraction_is_union_of_agents() {
        let world = boxed_world(10, 10, 0.0, 0.0);
        let reachable = flood(&world, &[(0.25, 0.25)]);
        let a = store_with(&[(0, 0), (1, 0)], -5);
        let b = store_with(&[(1, 0), (2, 0)], 30);
        // Start on a cell corner so world cell centres land on odom cell centres.
        let sa = Pose2::new(0.25, 0.25, 0.0);
        let sb = Pose2::new(0.25, 0.25, 0.0);
        let f = explored_fraction(&world, &reachable, &[(&a, sa), (&b, sb)]);
        assert!((f - 3.0 / 64.0).abs() < 1e-12);
        assert!((agent_explored_fraction(&world, &reachable, &a, sa) - 2.0 / 64.0).abs() < 1e-12);
        let cov = Coverage::new(&world, &reachable);
        let (team, own) = cov.fractions(&[(&a, sa), (&b, sb)]);
        assert!((team - 3.0 / 64.0).abs() < 1e-12);
        assert_eq!(team, cov.team_fraction(&[(&a, sa), (&b, sb)]));
        assert_eq!(own, vec![2.0 / 64.0, 2.0 / 64.0]);
        assert_eq!(cov.fractions(&[]), (0.0, vec![]));
        assert_eq!(explored_fraction(&world, &reachable, &[]), 0.0);
        assert_eq!(explored_fraction(&world, &[], &[(&a, sa)]), 0.0);
        let bad = Pose2 {
            x_m: f64::NAN,
            y_m: 0.0,
            yaw_rad: 0.0,
        };
        assert_eq!(explored_fraction(&world, &reachable, &[(&a, bad)]), 0.0);
    }

    #[test]
    fn time_to_90_and_helpers() {
        let sample = |t: f64, f: f64| ProgressSample {
            sim_time_s: t,
            wall_time_s: t / 10.0,
            explored_fraction: f,
            agent_explored_fraction: vec![],
            agent_pose_error_m: vec![],
            lidar_coverage_fraction: f,
            agent_relative_error_m: vec![],
        };
        let p = vec![sample(1.0, 0.5), sample(2.0, 0.9), sample(3.0, 0.95)];
        assert_eq!(time_to_90_s(&p), Some(2.0));
        assert_eq!(time_to_90_s(&p[..1]), None);
        assert_eq!(time_to_90_s(&[]), None);
        assert_eq!(cpu_percent_realtime(Some(5.0), 10.0), Some(50.0));
        assert_eq!(cpu_percent_realtime(Some(5.0), 0.0), None);
        assert_eq!(cpu_percent_realtime(None, 10.0), None);
        assert_eq!(real_time_factor(10.0, 0.0), None);
        let traj = vec![stamped(0.0, 0.0, 0.0, 0.0), stamped(1.0, 3.0, 4.0, 0.0)];
        assert!((path_length_m(&traj) - 5.0).abs() < 1e-12);
        assert_eq!(path_length_m(&[]), 0.0);
    }

    #[test]
    fn evaluate_fills_team_and_agents() {
        let world = boxed_world(10, 10, 0.0, 0.0);
        let record = sample_record(&world);
        let reachable = flood(&world, &[(0.25, 0.25)]);
        let r = evaluate_with_reachable(&record, &world, &reachable);
        assert_eq!(r.agents.len(), 2);
        assert_eq!(r.agents[0].pid, Some(200));
        assert_eq!(r.agents[0].cpu_percent_realtime, Some(30.0));
        assert_eq!(r.world_server.cpu_percent_realtime, None);
        assert_eq!(r.run.real_time_factor, Some(5.0));
        assert_eq!(r.team.collisions, 1);
        assert_eq!(r.team.restarts, 2);
        assert_eq!(r.team.map_ssim, None);
        // ALE: agent 0 estimated its neighbour twice (0.2 m, 0.4 m); agent 1 never did.
        assert!((r.agents[0].ale_m.unwrap() - 0.3).abs() < 1e-12);
        assert_eq!(r.agents[1].ale_m, None);
        assert!((r.team.ale_m.unwrap() - 0.3).abs() < 1e-12);
        assert_eq!(r.agents[0].ale_coverage, Some(0.5));
        assert_eq!(r.team.ale_coverage, Some(0.25));
        assert!(r.team.explored_fraction > 0.0);
        assert!(r.agents[0].ate_m.unwrap() < 0.02);
        assert!(r.team.ate_m.is_some());
        assert_eq!(r.team.lidar_coverage_fraction, Some(0.1));
    }

    #[test]
    fn evaluate_never_panics_on_odd_records() {
        let world = boxed_world(4, 4, 0.0, 0.0);
        let mut record = sample_record(&world);
        record.agents.clear();
        record.starts.clear();
        record.progress.clear();
        record.run.sim_time_s = 0.0;
        record.run.wall_time_s = 0.0;
        let r = evaluate(&record, &world);
        assert_eq!(r.team.explored_fraction, 0.0);
        assert_eq!(r.team.ate_m, None);
        assert_eq!(r.run.real_time_factor, None);
        // Agents without a start, empty trajectories, NaN distances.
        let mut record = sample_record(&world);
        record.starts.truncate(1);
        record.agents[0].truth.clear();
        record.agents[1].distance_m = f64::NAN;
        let reachable = flood(&world, &[(0.075, 0.075)]);
        let r = evaluate_with_reachable(&record, &world, &reachable);
        assert_eq!(r.agents[0].ate_m, None);
        assert_eq!(r.agents[1].ate_m, None);
        assert_eq!(r.agents[1].explored_fraction, None);
        assert!(r.team.total_distance_m.is_finite());
    }
}
