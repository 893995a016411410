//! The run's data as Foxglove well-known messages (protobuf `foxglove.*` schemas, so a
//! recording opens in Foxglove without any extension), plus small JSON messages for what
//! has no well-known schema (RSSI per link, process metrics, progress) — JSON with a JSON
//! schema, which Foxglove's Plot and Raw Messages panels read as they are.
//!
//! Pure functions, one file per kind: [`grids`] (maps, beliefs, the ground truth),
//! [`scene`] (bodies, goals, paths, frontiers, hulls, links), [`json`]; this file has time,
//! poses, transforms, scans and log lines.

pub mod grids;
pub mod json;
pub mod scene;

use foxglove::messages::{
    log, FrameTransform, LaserScan, Log, Pose, PoseInFrame, Quaternion, Timestamp, Vector3,
};
use ipc_types::Pose2;

use crate::recording::sample::ScanSample;
use crate::recording::sim_nanos;

/// A header stamp of simulated time.
pub fn stamp(sim_time_s: f64) -> Timestamp {
    let ns = sim_nanos(sim_time_s);
    Timestamp::new(
        (ns / 1_000_000_000).min(u32::MAX as u64) as u32,
        (ns % 1_000_000_000) as u32,
    )
}

/// Rotation by `yaw` about +z.
pub fn yaw_quaternion(yaw_rad: f64) -> Quaternion {
    let (s, c) = (yaw_rad / 2.0).sin_cos();
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

/// Yaw of a rotation about +z (the inverse of [`yaw_quaternion`]).
pub fn quaternion_yaw(q: &Quaternion) -> f64 {
    2.0 * q.z.atan2(q.w)
}

pub fn vec3(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

/// A planar pose at height `z_m`.
pub fn pose3(p: Pose2, z_m: f64) -> Pose {
    Pose {
        position: Some(vec3(p.x_m, p.y_m, z_m)),
        orientation: Some(yaw_quaternion(p.yaw_rad)),
    }
}

/// A planar position at height `z_m`, no rotation.
pub fn at(x_m: f64, y_m: f64, z_m: f64) -> Pose {
    pose3(Pose2::new(x_m, y_m, 0.0), z_m)
}

/// `parent_from_child` as a transform.
pub fn frame_transform(
    parent: &str,
    child: &str,
    parent_from_child: Pose2,
    sim_time_s: f64,
) -> FrameTransform {
    FrameTransform {
        timestamp: Some(stamp(sim_time_s)),
        parent_frame_id: parent.to_string(),
        child_frame_id: child.to_string(),
        translation: Some(vec3(parent_from_child.x_m, parent_from_child.y_m, 0.0)),
        rotation: Some(yaw_quaternion(parent_from_child.yaw_rad)),
    }
}

/// The planar pose of a transform (what the replay reads back).
pub fn transform_pose(t: &FrameTransform) -> Option<Pose2> {
    let (tr, q) = (t.translation.as_ref()?, t.rotation.as_ref()?);
    let p = Pose2::new(tr.x, tr.y, quaternion_yaw(q));
    p.is_finite().then_some(p)
}

pub fn pose_in_frame(frame: &str, p: Pose2, sim_time_s: f64) -> PoseInFrame {
    PoseInFrame {
        timestamp: Some(stamp(sim_time_s)),
        frame_id: frame.to_string(),
        pose: Some(pose3(p, 0.0)),
    }
}

/// A lidar scan in the robot's (true) body frame; a beam without a return is `+∞`.
pub fn laser_scan(frame: &str, scan: &ScanSample, sim_time_s: f64) -> LaserScan {
    let n = scan.ranges_m.len();
    let start = scan.angle_min_rad as f64;
    let end = start + scan.angle_increment_rad as f64 * n.saturating_sub(1) as f64;
    let max = scan.range_max_m;
    LaserScan {
        timestamp: Some(stamp(sim_time_s)),
        frame_id: frame.to_string(),
        pose: Some(pose3(Pose2::IDENTITY, 0.1)),
        start_angle: start,
        end_angle: end,
        ranges: scan
            .ranges_m
            .iter()
            .map(|&r| {
                if r.is_finite() && r <= max {
                    r as f64
                } else {
                    f64::INFINITY
                }
            })
            .collect(),
        intensities: Vec::new(),
    }
}

pub fn log_line(sim_time_s: f64, warning: bool, name: &str, message: &str) -> Log {
    Log {
        timestamp: Some(stamp(sim_time_s)),
        level: if warning {
            log::Level::Warning as i32
        } else {
            log::Level::Info as i32
        },
        message: message.to_string(),
        name: name.to_string(),
        file: String::new(),
        line: 0,
    }
}

/// An sRGB colour with alpha, components in `[0, 1]`.
pub fn colour(rgb: [u8; 3], alpha: f64) -> foxglove::messages::Color {
    foxglove::messages::Color {
        r: rgb[0] as f64 / 255.0,
        g: rgb[1] as f64 / 255.0,
        b: rgb[2] as f64 / 255.0,
        a: alpha,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_are_simulated_time() {
        let s = stamp(12.4);
        assert_eq!((s.sec(), s.nsec()), (12, 400_000_000));
        let s = stamp(0.0);
        assert_eq!((s.sec(), s.nsec()), (0, 0));
    }

    #[test]
    fn transforms_round_trip() {
        let p = Pose2::new(1.5, -2.0, 2.5);
        let t = frame_transform("world", "odom_0", p, 1.0);
        let back = transform_pose(&t).unwrap_or_default();
        assert!((back.x_m - p.x_m).abs() < 1e-12 && (back.y_m - p.y_m).abs() < 1e-12);
        assert!((back.yaw_rad - p.yaw_rad).abs() < 1e-12);
    }

    #[test]
    fn missing_returns_are_infinite() {
        let scan = ScanSample {
            tick: 3,
            angle_min_rad: -1.0,
            angle_increment_rad: 0.5,
            range_max_m: 5.0,
            ranges_m: vec![1.0, 5.01, f32::NAN, 4.0, 2.0],
        };
        let m = laser_scan("base_0", &scan, 0.6);
        assert_eq!(m.ranges.len(), 5);
        assert!(m.ranges[1].is_infinite() && m.ranges[2].is_infinite());
        assert_eq!(m.ranges[3], 4.0);
        assert!((m.end_angle - 1.0).abs() < 1e-6);
    }
}
