//! TUM trajectory files (`timestamp tx ty tz qx qy qz qw`), readable by `evo_ape tum`.

use std::path::Path;

use anyhow::Context;
use ipc_types::Pose2;

use crate::evaluation::record::Stamped;

/// One TUM line (no newline) for a planar pose: z = 0, quaternion from yaw about +z.
pub fn tum_line(sim_time_s: f64, pose: &Pose2) -> String {
    let half = pose.yaw_rad * 0.5;
    format!(
        "{:.6} {:.6} {:.6} 0.000000 0.000000 0.000000 {:.9} {:.9}",
        sim_time_s,
        pose.x_m,
        pose.y_m,
        half.sin(),
        half.cos()
    )
}

/// The whole file: one `#` header comment (evo skips it), then one line per finite sample,
/// each pose first mapped by `world_from_frame`.
pub fn tum_text(samples: &[Stamped], world_from_frame: &Pose2) -> String {
    let mut out = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for s in samples {
        let p = world_from_frame.compose(&s.pose);
        if s.sim_time_s.is_finite() && p.is_finite() {
            out.push_str(&tum_line(s.sim_time_s, &p));
            out.push('\n');
        }
    }
    out
}

/// Writes a TUM file of `samples` mapped into `world` by `world_from_frame` (identity for
/// a true trajectory, the true start pose for an `odom` estimate).
pub fn write_tum(path: &Path, samples: &[Stamped], world_from_frame: &Pose2) -> anyhow::Result<()> {
    std::fs::write(path, tum_text(samples, world_from_frame))
        .with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn tum_line_format() {
        let line = tum_line(12.5, &Pose2::new(1.0, -2.25, std::f64::consts::FRAC_PI_2));
        let f: Vec<f64> = line.split(' ').map(|t| t.parse().unwrap()).collect();
        assert_eq!(f.len(), 8);
        assert_eq!(&f[..4], &[12.5, 1.0, -2.25, 0.0]);
        assert_eq!(&f[4..6], &[0.0, 0.0]);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((f[6] - h).abs() < 1e-8 && (f[7] - h).abs() < 1e-8);
        assert!(line.starts_with("12.500000 1.000000 -2.250000 0.000000 "));
    }

    #[test]
    fn tum_text_maps_by_start_and_skips_nan() {
        let start = Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2);
        let samples = [
            Stamped {
                sim_time_s: 0.0,
                pose: Pose2::new(1.0, 0.0, 0.0),
            },
            Stamped {
                sim_time_s: f64::NAN,
                pose: Pose2::IDENTITY,
            },
        ];
        let text = tum_text(&samples, &start);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 2);
        assert!(lines[0].starts_with('#'));
        assert!(lines[1].starts_with("0.000000 1.000000 3.000000 "));
        assert_eq!(tum_text(&[], &start).lines().count(), 1);
    }
}
