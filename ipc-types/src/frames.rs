//! Frames and rigid 2-D transforms (DESIGN §4).
//!
//! A [`Pose2`] named `a_from_b` maps coordinates expressed in frame `b` into frame `a`.
//! `world` exists only in the world-server and the orchestrator; each agent lives in its own
//! `odom_i` frame whose origin is its true start pose.

use serde::{Deserialize, Serialize};

/// A rigid 2-D transform / pose: translation in metres, rotation in radians.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
}

impl Pose2 {
    pub const IDENTITY: Pose2 = Pose2 {
        x_m: 0.0,
        y_m: 0.0,
        yaw_rad: 0.0,
    };

    pub fn new(x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self {
            x_m,
            y_m,
            yaw_rad: normalize_angle(yaw_rad),
        }
    }

    /// `self ∘ other`: if `self` is `a_from_b` and `other` is `b_from_c`, returns `a_from_c`.
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        let (s, c) = self.yaw_rad.sin_cos();
        Pose2::new(
            self.x_m + c * other.x_m - s * other.y_m,
            self.y_m + s * other.x_m + c * other.y_m,
            self.yaw_rad + other.yaw_rad,
        )
    }

    /// The inverse transform: `a_from_b` becomes `b_from_a`.
    pub fn inverse(&self) -> Pose2 {
        let (s, c) = self.yaw_rad.sin_cos();
        Pose2::new(
            -(c * self.x_m + s * self.y_m),
            s * self.x_m - c * self.y_m,
            -self.yaw_rad,
        )
    }

    /// Maps a point given in frame `b` into frame `a` (for `self` = `a_from_b`).
    pub fn transform_point(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        self.point_transform().apply(x_m, y_m)
    }

    /// This transform with its rotation evaluated once, for mapping many points: the same
    /// numbers as [`Self::transform_point`], one `sin_cos` instead of one per point.
    pub fn point_transform(&self) -> PointTransform {
        let (sin, cos) = self.yaw_rad.sin_cos();
        PointTransform {
            x_m: self.x_m,
            y_m: self.y_m,
            sin,
            cos,
        }
    }

    pub fn distance_to(&self, other: &Pose2) -> f64 {
        (self.x_m - other.x_m).hypot(self.y_m - other.y_m)
    }

    pub fn is_finite(&self) -> bool {
        self.x_m.is_finite() && self.y_m.is_finite() && self.yaw_rad.is_finite()
    }
}

/// A [`Pose2`] ready to map points ([`Pose2::point_transform`]). Fusing a neighbour's map
/// maps every cell of a tile through its frame; with a `sin_cos` per cell that was a tenth
/// of an agent's CPU in a team of 16 (issue 15).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointTransform {
    x_m: f64,
    y_m: f64,
    sin: f64,
    cos: f64,
}

impl PointTransform {
    /// Maps a point given in frame `b` into frame `a` (for a transform `a_from_b`).
    #[inline]
    pub fn apply(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        (
            self.x_m + self.cos * x_m - self.sin * y_m,
            self.y_m + self.sin * x_m + self.cos * y_m,
        )
    }
}

/// `(δrot1, δtrans, δrot2)` of the motion from `a` to `b` for the odometry motion model of
/// Probabilistic Robotics (Table 5.6): `δrot1 = 0` for `δtrans < 1e-6`; backward motion is a
/// negative `δtrans` with `δrot1` folded into (−π/2, π/2], so reversing does not look like a
/// half turn. The simulator's odometry noise and the agents' particle filter both use it.
pub fn decompose_motion(a: Pose2, b: Pose2) -> (f64, f64, f64) {
    let (dx, dy) = (b.x_m - a.x_m, b.y_m - a.y_m);
    let mut trans = dx.hypot(dy);
    let dtheta = normalize_angle(b.yaw_rad - a.yaw_rad);
    let mut rot1 = if trans < 1e-6 {
        trans = 0.0;
        0.0
    } else {
        normalize_angle(dy.atan2(dx) - a.yaw_rad)
    };
    if rot1.abs() > std::f64::consts::FRAC_PI_2 {
        rot1 = normalize_angle(rot1 + std::f64::consts::PI);
        trans = -trans;
    }
    (rot1, trans, normalize_angle(dtheta - rot1))
}

/// Why a pose list (`"x,y,yaw;…"`) does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PosesError {
    #[error("no poses")]
    Empty,
    #[error("pose {index} is empty")]
    EmptyPose { index: usize },
    #[error("pose {index} {text:?} has {fields} fields, expected x,y,yaw")]
    FieldCount {
        index: usize,
        text: String,
        fields: usize,
    },
    #[error("pose {index}: {text:?} is not a number")]
    NotANumber { index: usize, text: String },
    #[error("pose {index}: {text:?} is not finite")]
    NotFinite { index: usize, text: String },
}

/// Parses poses written `"x,y,yaw;x,y,yaw;…"` (metres, radians; whitespace and one
/// trailing `;` tolerated). The error says which pose is wrong and why.
pub fn parse_poses(spec: &str) -> Result<Vec<Pose2>, PosesError> {
    let mut out = Vec::new();
    let parts: Vec<&str> = spec.split(';').map(str::trim).collect();
    for (index, part) in parts.iter().enumerate() {
        if part.is_empty() {
            if index + 1 == parts.len() && index > 0 {
                continue;
            }
            return Err(PosesError::EmptyPose { index });
        }
        let nums: Vec<&str> = part.split(',').map(str::trim).collect();
        if nums.len() != 3 {
            return Err(PosesError::FieldCount {
                index,
                text: part.to_string(),
                fields: nums.len(),
            });
        }
        let mut v = [0.0; 3];
        for (k, n) in nums.iter().enumerate() {
            let x: f64 = n.parse().map_err(|_| PosesError::NotANumber {
                index,
                text: n.to_string(),
            })?;
            if !x.is_finite() {
                return Err(PosesError::NotFinite {
                    index,
                    text: n.to_string(),
                });
            }
            v[k] = x;
        }
        out.push(Pose2::new(v[0], v[1], v[2]));
    }
    if out.is_empty() {
        return Err(PosesError::Empty);
    }
    Ok(out)
}

/// Writes poses the way [`parse_poses`] reads them (`"x,y,yaw;…"`). Every number is Rust's
/// shortest round-trip decimal, so `parse_poses(&format_poses(p)) == p` for finite poses
/// with normalised yaw.
pub fn format_poses(poses: &[Pose2]) -> String {
    poses
        .iter()
        .map(|p| format!("{},{},{}", p.x_m, p.y_m, p.yaw_rad))
        .collect::<Vec<_>>()
        .join(";")
}

/// Wraps an angle into (-π, π].
pub fn normalize_angle(a: f64) -> f64 {
    if !a.is_finite() {
        return a;
    }
    let mut r = a % std::f64::consts::TAU;
    if r > std::f64::consts::PI {
        r -= std::f64::consts::TAU;
    } else if r <= -std::f64::consts::PI {
        r += std::f64::consts::TAU;
    }
    r
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// The prepared transform gives the very numbers of the per-point formula it replaced
        /// in fusion and matching (one `sin_cos` per point), so runs stay the same to the bit.
        #[test]
        fn a_point_transform_matches_transform_point_to_the_bit(
            x in -1e3f64..1e3, y in -1e3f64..1e3, yaw in -10.0f64..10.0,
            px in -1e3f64..1e3, py in -1e3f64..1e3,
        ) {
            let t = Pose2::new(x, y, yaw);
            let (s, co) = t.yaw_rad.sin_cos();
            let (a, b) = (t.x_m + co * px - s * py, t.y_m + s * px + co * py);
            let (c, d) = t.point_transform().apply(px, py);
            proptest::prop_assert_eq!((a.to_bits(), b.to_bits()), (c.to_bits(), d.to_bits()));
        }
    }

    #[test]
    fn compose_with_inverse_is_identity() {
        let a_from_b = Pose2::new(1.5, -2.0, 0.7);
        let id = a_from_b.compose(&a_from_b.inverse());
        assert!(id.x_m.abs() < 1e-12 && id.y_m.abs() < 1e-12 && id.yaw_rad.abs() < 1e-12);
    }

    #[test]
    fn transform_point_matches_compose() {
        let a_from_b = Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2);
        let (x, y) = a_from_b.transform_point(1.0, 0.0);
        assert!((x - 1.0).abs() < 1e-12 && (y - 3.0).abs() < 1e-12);
        let p = a_from_b.compose(&Pose2::new(1.0, 0.0, 0.0));
        assert!((p.x_m - x).abs() < 1e-12 && (p.y_m - y).abs() < 1e-12);
    }

    #[test]
    fn poses_parse_and_refuse_garbage() {
        let p = parse_poses(" 0.5,1.7,0 ; -1,2,3.1;").unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p[1].x_m, -1.0);
        for bad in ["", "1,2", "1,2,x", "1,2,inf", ";1,2,3"] {
            assert!(parse_poses(bad).is_err(), "{bad:?}");
        }
        assert_eq!(parse_poses(""), Err(PosesError::EmptyPose { index: 0 }));
    }

    #[test]
    fn formatted_poses_parse_back_exactly() {
        let poses = vec![
            Pose2::new(0.5, 1.7, 0.0),
            Pose2::new(-1.25, 1e-9, -3.0),
            Pose2::new(0.1 + 0.2, -0.0, std::f64::consts::PI),
        ];
        assert_eq!(parse_poses(&format_poses(&poses)), Ok(poses));
    }

    #[test]
    fn normalize_wraps() {
        assert!((normalize_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-9);
        assert!((normalize_angle(-0.5) + 0.5).abs() < 1e-12);
    }
}
