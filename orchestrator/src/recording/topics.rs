//! Channel (topic) and frame names of a recording, shared by the writer, the replay, the
//! Foxglove layout in `foxglove/` and the tests.
//!
//! Frames (DESIGN §4):
//! * `world` — the simulation's frame (the orchestrator knows it; the agents never do);
//! * `odom_i` — agent i's own frame. It is placed in `world` at robot i's **true start
//!   pose**: the evaluation's placement, not something the agent knows, so a drifting
//!   estimate shows as the estimate leaving the true body;
//! * `base_i` — robot i's true body (`world → base_i`);
//! * `base_est_i` — robot i's own pose estimate (`odom_i → base_est_i`).

/// The simulation's frame.
pub const WORLD: &str = "world";

pub fn odom(i: usize) -> String {
    format!("odom_{i}")
}

pub fn base(i: usize) -> String {
    format!("base_{i}")
}

pub fn base_est(i: usize) -> String {
    format!("base_est_{i}")
}

/// `foxglove.FrameTransforms`, every tick: `world → odom_i`, `world → base_i`,
/// `odom_i → base_est_i` for every robot.
pub const TF: &str = "/tf";
/// `foxglove.SceneUpdate` in `base_i`/`base_est_i`: true bodies and estimate ghosts.
pub const ROBOTS: &str = "/robots";
/// `foxglove.SceneUpdate` in `world`: radio links between true positions, coloured by RSSI.
pub const LINKS: &str = "/radio/links";
/// `foxglove.Grid` in `world`: the ground truth.
pub const WORLD_MAP: &str = "/world/map";
/// JSON: team explored fraction and lidar coverage.
pub const PROGRESS: &str = "/team/progress";
/// `foxglove.Log`: agent state changes, restarts, the end of the run.
pub const LOG: &str = "/log";

/// `foxglove.PoseInFrame` in `world`: robot i's true pose.
pub fn pose_truth(i: usize) -> String {
    format!("/robot_{i}/pose_truth")
}
/// `foxglove.PoseInFrame` in `odom_i`: robot i's own estimate.
pub fn pose_estimate(i: usize) -> String {
    format!("/robot_{i}/pose_estimate")
}
/// `foxglove.Grid` in `odom_i`: the agent's own map (the tiles it shares).
pub fn map(i: usize) -> String {
    format!("/robot_{i}/map")
}
/// `foxglove.Grid` in `odom_i`: the GP exploration belief of the own map (`gp` mapping).
pub fn belief(i: usize) -> String {
    format!("/robot_{i}/belief")
}
/// `foxglove.Grid` in `odom_i`, once at the end: the agent's final fused map (the one
/// `map_ssim` scores).
pub fn map_fused(i: usize) -> String {
    format!("/robot_{i}/map_fused")
}
/// `foxglove.SceneUpdate` in `odom_i`: goal (with its source) and planned path.
pub fn plan(i: usize) -> String {
    format!("/robot_{i}/plan")
}
/// `foxglove.SceneUpdate` in `odom_i`: frontier clusters.
pub fn frontiers(i: usize) -> String {
    format!("/robot_{i}/frontiers")
}
/// `foxglove.SceneUpdate` in `odom_i`: Algorithm 2's predicted hull (`seal`).
pub fn hull(i: usize) -> String {
    format!("/robot_{i}/hull")
}
/// `foxglove.SceneUpdate` in `odom_i`: where the agent believes its neighbours are.
pub fn neighbours(i: usize) -> String {
    format!("/robot_{i}/neighbours")
}
/// `foxglove.LaserScan` in `base_i` (`--record full`).
pub fn scan(i: usize) -> String {
    format!("/robot_{i}/scan")
}
/// JSON: robot i's radio view (RSSI, in range, delivered per peer).
pub fn radio(i: usize) -> String {
    format!("/robot_{i}/radio")
}
/// JSON: robot i's agent process (CPU, RSS, bytes, state, pose uncertainty).
pub fn metrics(i: usize) -> String {
    format!("/robot_{i}/metrics")
}

/// Robot index of a per-robot topic (`/robot_3/map` → 3).
pub fn robot_of(topic: &str) -> Option<usize> {
    let rest = topic.strip_prefix("/robot_")?;
    let (id, _) = rest.split_once('/')?;
    id.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_topics_parse_back() {
        assert_eq!(robot_of(&map(3)), Some(3));
        assert_eq!(robot_of(&metrics(12)), Some(12));
        assert_eq!(robot_of(TF), None);
        assert_eq!(robot_of("/robot_x/map"), None);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod layout_tests {
    use super::*;

    /// Every topic the shipped Foxglove layout names is one the recorder writes.
    #[test]
    fn the_shipped_layout_names_only_recorded_topics() {
        let text = include_str!("../../../foxglove/seal-swarm-layout.json");
        let v: serde_json::Value = serde_json::from_str(text).unwrap();
        let known = |t: &str| {
            [TF, ROBOTS, LINKS, WORLD_MAP, PROGRESS, LOG].contains(&t)
                || robot_of(t).is_some_and(|i| {
                    [
                        pose_truth(i),
                        pose_estimate(i),
                        map(i),
                        belief(i),
                        map_fused(i),
                        plan(i),
                        frontiers(i),
                        hull(i),
                        neighbours(i),
                        scan(i),
                        radio(i),
                        metrics(i),
                    ]
                    .iter()
                    .any(|k| k == t)
                })
        };
        let cfg = v["configById"].as_object().unwrap();
        let mut seen = 0;
        for (panel, c) in cfg {
            if let Some(topics) = c["topics"].as_object() {
                for t in topics.keys() {
                    assert!(known(t), "{panel} names unknown topic {t}");
                    seen += 1;
                }
            }
            for p in c["paths"].as_array().into_iter().flatten() {
                let path = p["value"].as_str().unwrap();
                let topic = path.split('.').next().unwrap();
                assert!(known(topic), "{panel} plots unknown topic {topic}");
                seen += 1;
            }
        }
        assert!(seen > 20);
    }
}
