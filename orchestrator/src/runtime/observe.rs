//! The lockstep observer's bookkeeping per tick (DESIGN §3, §7): true poses, progress
//! samples (explored fractions, own-pose and neighbour-position errors) and the completion
//! check. Everything here is a function of the ticks seen, never of the wall clock (but for
//! the progress samples' wall-time column), so the same seed gives the same record.

use std::time::Instant;

use ipc_types::msg::TruthMsg;
use ipc_types::tiles::TileStore;
use ipc_types::Pose2;
use world_server::world::World;

use crate::evaluation::metrics::Coverage;
use crate::evaluation::record::{ProgressSample, RelativeSample, Stamped};
use crate::runtime::agents::AgentSlot;

/// Progress sample every this many ticks (1 s of simulated time at 5 Hz).
pub const PROGRESS_EVERY_TICKS: u64 = 5;

/// Estimates older than this many ticks are not counted (the agent has not heard from that
/// neighbour for 10 s).
const RELATIVE_MAX_AGE_TICKS: u64 = 50;

/// Why a run ended.
#[derive(Debug, Clone, PartialEq)]
pub struct End {
    pub finished: bool,
    pub reason: String,
}

impl End {
    pub fn failed(reason: impl Into<String>) -> End {
        End {
            finished: false,
            reason: reason.into(),
        }
    }
}

/// What the observer has seen of the run so far.
pub struct Observer {
    coverage: Coverage,
    reachable_count: usize,
    /// Control period (s): tick k is at `k · dt`.
    dt: f64,
    pub progress: Vec<ProgressSample>,
    /// Team explored fraction at the last progress sample.
    pub explored_now: f64,
    pub last_truth: Option<TruthMsg>,
    pub first_truth_at: Option<Instant>,
    pub last_truth_at: Instant,
    pub mapping_time_s: Option<f64>,
}

impl Observer {
    /// Precomputes the reachable cells of `world` seen from the true starts.
    pub fn new(world: &World, starts: &[Pose2], dt: f64) -> Observer {
        let reachable =
            world.reachable_free(&starts.iter().map(|p| (p.x_m, p.y_m)).collect::<Vec<_>>());
        Observer {
            reachable_count: reachable.iter().filter(|&&r| r).count().max(1),
            coverage: Coverage::new(world, &reachable),
            dt,
            progress: Vec::new(),
            explored_now: 0.0,
            last_truth: None,
            first_truth_at: None,
            last_truth_at: Instant::now(),
            mapping_time_s: None,
        }
    }

    /// Simulated time of the last truth seen (0 before the clock started).
    pub fn sim_time_s(&self) -> f64 {
        self.last_truth.map_or(0.0, |t| t.sim_time_s)
    }

    /// Appends every robot's true pose, distance and collisions of `truth`.
    pub fn record_truth(&self, agents: &mut [AgentSlot], truth: &TruthMsg) {
        for (i, r) in truth.robots().iter().enumerate().take(agents.len()) {
            agents[i].record.truth.push(Stamped {
                sim_time_s: truth.sim_time_s,
                pose: Pose2::new(r.x_m, r.y_m, r.yaw_rad),
            });
            agents[i].record.distance_m = r.distance_m;
            agents[i].record.collisions = r.collisions;
        }
    }

    /// One progress sample at `truth`'s tick: team and per-agent explored fractions, own-pose
    /// errors, neighbour-position errors, lidar coverage.
    pub fn sample_progress(
        &mut self,
        agents: &mut [AgentSlot],
        starts: &[Pose2],
        truth: &TruthMsg,
        wall_start: Instant,
    ) {
        let dt = self.dt;
        let maps: Vec<(&TileStore, Pose2)> = agents
            .iter()
            .zip(starts)
            .map(|(a, s)| (&a.record.map, *s))
            .collect();
        let (team, per_agent) = self.coverage.fractions(&maps);
        self.explored_now = team;
        let errors: Vec<Option<f64>> = agents
            .iter()
            .zip(starts)
            .map(|(a, s)| pose_error(a, s, dt))
            .collect();
        let rel_errors = sample_relative(agents, starts, truth.tick, dt);
        self.progress.push(ProgressSample {
            sim_time_s: truth.sim_time_s,
            wall_time_s: wall_start.elapsed().as_secs_f64(),
            explored_fraction: self.explored_now,
            agent_explored_fraction: per_agent,
            agent_pose_error_m: errors,
            lidar_coverage_fraction: truth.team_seen_cells as f64 / self.reachable_count as f64,
            agent_relative_error_m: rel_errors,
        });
    }

    /// Whether tick `truth.tick` ends the run: every agent alive and done as of the previous
    /// tick (exploration complete; the mapping time is that tick's), or the time bound.
    pub fn completion(
        &mut self,
        agents: &[AgentSlot],
        truth: &TruthMsg,
        max_sim_time_s: f64,
    ) -> Option<End> {
        let k = truth.tick;
        if agents.iter().all(AgentSlot::is_done) && k > 0 {
            self.mapping_time_s = Some((k - 1) as f64 * self.dt);
            Some(End {
                finished: true,
                reason: "exploration complete: every agent reports no reachable frontier".into(),
            })
        } else if truth.sim_time_s >= max_sim_time_s {
            Some(End::failed(format!(
                "max sim time {max_sim_time_s} s reached"
            )))
        } else {
            None
        }
    }
}

/// True pose of a robot at a tick, from the recorded truth.
fn truth_at(a: &AgentSlot, tick: u64, dt: f64) -> Option<Pose2> {
    let t = tick as f64 * dt;
    let tr = &a.record.truth;
    let i = tr.partition_point(|s| s.sim_time_s < t - dt * 0.25);
    tr.get(i)
        .filter(|s| (s.sim_time_s - t).abs() < dt * 0.25)
        .map(|s| s.pose)
}

/// Records every running agent's estimates of its neighbours' relative positions at a
/// progress sample (DESIGN §7 `ale_m`): the estimated vector from the agent to the
/// neighbour, along the agent's `odom` axes, against the true vector of the same tick
/// rotated into those axes by the agent's true start. Returns each agent's mean error.
fn sample_relative(
    agents: &mut [AgentSlot],
    starts: &[Pose2],
    k: u64,
    dt: f64,
) -> Vec<Option<f64>> {
    let n = agents.len();
    let mut out = vec![None; n];
    for i in 0..n {
        let Some(s) = agents[i].last_status else {
            continue;
        };
        if agents[i].pid.is_none() || s.epoch != agents[i].incarnation {
            continue;
        }
        let mut errs = Vec::new();
        let mut samples = Vec::new();
        for e in s.neighbour_estimates() {
            let j = e.peer as usize;
            if e.valid != 1 || j >= n || j == i || e.tick + RELATIVE_MAX_AGE_TICKS < k {
                continue;
            }
            let (Some(ti), Some(tj)) = (
                truth_at(&agents[i], e.tick, dt),
                truth_at(&agents[j], e.tick, dt),
            ) else {
                continue;
            };
            let (dx, dy) = (e.dx_m as f64, e.dy_m as f64);
            if !(dx.is_finite() && dy.is_finite()) {
                continue;
            }
            let (sn, cs) = starts[i].yaw_rad.sin_cos();
            let (wx, wy) = (tj.x_m - ti.x_m, tj.y_m - ti.y_m);
            let (tx, ty) = (cs * wx + sn * wy, -sn * wx + cs * wy);
            let err = (dx - tx).hypot(dy - ty);
            errs.push(err);
            samples.push(RelativeSample {
                sim_time_s: k as f64 * dt,
                peer: j,
                error_m: err,
                confidence: e.confidence as f64,
            });
        }
        let a = &mut agents[i];
        a.record.relative_slots += (n - 1) as u64;
        a.record.relative.extend(samples);
        if !errs.is_empty() {
            out[i] = Some(errs.iter().sum::<f64>() / errs.len() as f64);
        }
    }
    out
}

/// Position error of the agent's latest estimate against the truth of the same tick.
fn pose_error(a: &AgentSlot, start: &Pose2, dt: f64) -> Option<f64> {
    let est = a.record.estimate_odom.last()?;
    let t = a
        .record
        .truth
        .iter()
        .rev()
        .find(|t| (t.sim_time_s - est.sim_time_s).abs() < dt * 0.25)?;
    let w = start.compose(&est.pose);
    Some(w.distance_to(&t.pose))
}
