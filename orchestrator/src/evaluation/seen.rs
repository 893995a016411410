//! The true wall cells some robot's lidar saw (the truth side of `wall_recall` and
//! `wall_error_m`, DESIGN §7).
//!
//! The world-server only counts the cells its beams cross (`truth` carries counts), so the
//! set is rebuilt here by replaying the lidar on the ground truth: every recorded true pose
//! of every agent (the record holds one per tick, the rate the world-server scans at),
//! every beam of the run's lidar configuration (`config.json` → `sim.lidar`), the other
//! robots' discs of the same tick occluding, exactly as [`world_server::lidar::scan`]
//! casts them (noise changes ranges, not which cell a beam ends in). A wall cell is seen
//! when a beam ends in it within range. Consecutive identical poses of an agent (a robot
//! standing still) are cast once.

use ipc_types::config::{SimConfig, MAX_BEAMS};
use world_server::lidar;
use world_server::world::World;

use crate::evaluation::record::RunRecord;

/// Teammates' poses within this of a pose's simulated time are of the same tick.
const SAME_TICK_S: f64 = 1e-6;

/// The simulation configuration a run used (`config.json` → `sim`), or the defaults when
/// the record does not carry a readable one.
pub fn sim_config_of(record: &RunRecord) -> SimConfig {
    record
        .config
        .get("sim")
        .and_then(|v| serde_json::from_value(v.clone()).ok())
        .unwrap_or_default()
}

/// Per world cell (indexed like `world.occupied`): some beam of some robot ended in it.
/// Only solid cells can be set. The agents' replays are independent (the set is their
/// union), so they are split over two threads.
pub fn seen_wall_cells(world: &World, record: &RunRecord) -> Vec<bool> {
    let cfg = sim_config_of(record);
    let mut seen = vec![false; world.width * world.height];
    if !(cfg.lidar.range_max_m.is_finite() && cfg.lidar.range_max_m > 0.0) {
        return seen;
    }
    let n = record.agents.len();
    let replay = |agents: &mut dyn Iterator<Item = usize>, seen: &mut [bool]| {
        for a in agents {
            replay_agent(world, record, &cfg, a, seen);
        }
    };
    let other = std::thread::scope(|s| {
        let worker = std::thread::Builder::new().spawn_scoped(s, || {
            let mut part = vec![false; world.width * world.height];
            replay(&mut (1..n).step_by(2), &mut part);
            part
        });
        match worker {
            Ok(w) => {
                replay(&mut (0..n).step_by(2), &mut seen);
                Some(w.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            }
            Err(_) => {
                replay(&mut (0..n), &mut seen);
                None
            }
        }
    });
    if let Some(part) = other {
        for (a, b) in seen.iter_mut().zip(part) {
            *a |= b;
        }
    }
    seen
}

/// Marks in `seen` the wall cells agent `a_idx`'s beams ended in over the run.
fn replay_agent(
    world: &World,
    record: &RunRecord,
    cfg: &SimConfig,
    a_idx: usize,
    seen: &mut [bool],
) {
    let lidar_cfg = cfg.lidar;
    let radius_m = cfg.robot.radius_m;
    let beams = lidar_cfg.beams.min(MAX_BEAMS);
    let a_min = lidar_cfg.angle_min_rad();
    let inc = lidar_cfg.angle_increment_rad();
    let range = lidar_cfg.range_max_m;
    let Some(agent) = record.agents.get(a_idx) else {
        return;
    };
    let mut last: Option<ipc_types::Pose2> = None;
    for (k, s) in agent.truth.iter().enumerate() {
        let p = s.pose;
        if !p.is_finite() || last == Some(p) {
            continue;
        }
        last = Some(p);
        let others: Vec<(f64, f64)> = record
            .agents
            .iter()
            .enumerate()
            .filter(|&(b, _)| b != a_idx)
            .filter_map(|(_, b)| b.truth.get(k))
            .filter(|o| (o.sim_time_s - s.sim_time_s).abs() <= SAME_TICK_S)
            .filter(|o| o.pose.is_finite())
            .map(|o| (o.pose.x_m, o.pose.y_m))
            .filter(|&(x, y)| (x - p.x_m).hypot(y - p.y_m) <= range + radius_m)
            .collect();
        for i in 0..beams {
            let angle = p.yaw_rad + a_min + i as f64 * inc;
            lidar::raycast(
                world,
                p.x_m,
                p.y_m,
                angle,
                range,
                &others,
                radius_m,
                |cx, cy| {
                    // The traversal stops at the first solid cell: the one the beam ends in.
                    if world.is_occupied(cx, cy) {
                        if let Some(j) = world.index(cx, cy) {
                            seen[j] = true;
                        }
                    }
                },
            );
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::fixtures::{boxed_world, sample_record, stamped};

    #[test]
    fn a_robot_in_a_box_sees_the_walls_in_range_and_in_front() {
        // 3 m × 3 m box (60 cells), one robot at the centre facing +x, 180° lidar, 5 m.
        let world = boxed_world(60, 60, 0.0, 0.0);
        let mut record = sample_record(&world);
        record.agents.truncate(1);
        record.agents[0].truth = vec![stamped(0.0, 1.5, 1.5, 0.0), stamped(0.2, 1.5, 1.5, 0.0)];
        let seen = seen_wall_cells(&world, &record);
        let at = |cx: usize, cy: usize| seen[cy * 60 + cx];
        // The wall ahead (x = 59) is seen from end to end except the corners behind the
        // inner faces; the wall behind (x = 0) is not.
        assert!((1..59).all(|cy| at(59, cy)));
        assert!((1..59).all(|cy| !at(0, cy)));
        // Side walls: seen in front of the robot, not behind it.
        assert!(at(45, 0) && at(45, 59));
        assert!(!at(10, 0) && !at(10, 59));
        assert!(seen
            .iter()
            .enumerate()
            .all(|(i, &s)| !s || world.occupied[i]));
        // A short lidar sees nothing of walls 1.45 m away.
        record.config = serde_json::json!({"sim": {"lidar": {"range_max_m": 1.0}}});
        assert!(seen_wall_cells(&world, &record).iter().all(|&s| !s));
    }

    #[test]
    fn a_teammate_occludes_and_no_truth_sees_nothing() {
        let world = boxed_world(60, 60, 0.0, 0.0);
        let mut record = sample_record(&world);
        record.agents[0].truth = vec![stamped(0.0, 1.5, 1.5, 0.0)];
        record.agents[1].truth = vec![stamped(0.0, 1.8, 1.5, 0.0)];
        let seen = seen_wall_cells(&world, &record);
        // Agent 0's view straight ahead is blocked by agent 1's disc, but agent 1 itself
        // sees that wall.
        assert!(seen[30 * 60 + 59]);
        record.agents[1].truth = vec![stamped(0.0, 1.8, 1.5, std::f64::consts::PI)];
        let seen = seen_wall_cells(&world, &record);
        assert!(!seen[30 * 60 + 59]);
        assert!(seen[10 * 60 + 59]);
        for a in &mut record.agents {
            a.truth.clear();
        }
        assert!(seen_wall_cells(&world, &record).iter().all(|&s| !s));
    }

    #[test]
    fn the_split_replay_is_the_sequential_one() {
        let world = boxed_world(60, 60, 0.0, 0.0);
        let mut record = sample_record(&world);
        let template = record.agents[0].clone();
        while record.agents.len() < 5 {
            record.agents.push(template.clone());
        }
        for (a, agent) in record.agents.iter_mut().enumerate() {
            let x = 0.4 + 0.5 * a as f64;
            agent.truth = vec![
                stamped(0.0, x, 1.5, a as f64),
                stamped(0.2, x, 1.4, 1.0 + a as f64),
            ];
        }
        let cfg = sim_config_of(&record);
        let mut expect = vec![false; 60 * 60];
        for a in 0..record.agents.len() {
            replay_agent(&world, &record, &cfg, a, &mut expect);
        }
        assert!(expect.iter().filter(|&&s| s).count() > 100);
        assert_eq!(seen_wall_cells(&world, &record), expect);
    }
}
