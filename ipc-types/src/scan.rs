//! A validated view of one lidar scan: the header's geometry and its ranges, with a beams
//! iterator, so every consumer (maps, localization, safety, the barrier filter) reads a beam
//! the same way.
//!
//! Beam `i` points at `angle_min + i·increment` in the robot frame. Its range is a *hit*
//! when `0 ≤ r ≤ range_max`, a *no return* when `r` is NaN or beyond `range_max` (∞
//! included), and *invalid* when negative. Consumers that clip the range further (a map
//! that trusts only the first metres) classify against their own limit with
//! [`Beam::classify`].

use crate::msg::ScanHeader;

/// Why a scan header cannot be used.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ScanError {
    /// `angle_min_rad` or `angle_increment_rad` is NaN or infinite.
    #[error(
        "scan geometry is not finite (angle_min {angle_min_rad}, increment {angle_increment_rad})"
    )]
    NonFiniteAngles {
        angle_min_rad: f32,
        angle_increment_rad: f32,
    },
    /// `range_max_m` is NaN, infinite, zero or negative.
    #[error("scan range_max {range_max_m} m must be finite and positive")]
    BadRangeMax { range_max_m: f32 },
}

/// One scan: a header with finite angles and a finite positive maximum range, and the
/// ranges of its first `min(header.beams, ranges.len())` beams.
#[derive(Debug, Clone, Copy)]
pub struct Scan<'a> {
    header: ScanHeader,
    ranges: &'a [f32],
}

impl<'a> Scan<'a> {
    /// Validates `header`; extra ranges beyond `header.beams` are ignored, missing ones
    /// shorten the scan.
    pub fn new(header: &ScanHeader, ranges: &'a [f32]) -> Result<Scan<'a>, ScanError> {
        if !(header.angle_min_rad.is_finite() && header.angle_increment_rad.is_finite()) {
            return Err(ScanError::NonFiniteAngles {
                angle_min_rad: header.angle_min_rad,
                angle_increment_rad: header.angle_increment_rad,
            });
        }
        if !(header.range_max_m.is_finite() && header.range_max_m > 0.0) {
            return Err(ScanError::BadRangeMax {
                range_max_m: header.range_max_m,
            });
        }
        let n = (header.beams as usize).min(ranges.len());
        Ok(Scan {
            header: *header,
            ranges: &ranges[..n],
        })
    }

    /// The header as received (its `beams` may exceed [`Self::len`]).
    pub fn header(&self) -> &ScanHeader {
        &self.header
    }

    /// The tick the scan was taken at.
    pub fn tick(&self) -> u64 {
        self.header.tick
    }

    /// Usable beams.
    pub fn len(&self) -> usize {
        self.ranges.len()
    }

    /// No usable beam.
    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }

    /// The usable ranges (m).
    pub fn ranges(&self) -> &'a [f32] {
        self.ranges
    }

    /// Maximum range (m), finite and positive.
    pub fn range_max_m(&self) -> f64 {
        self.header.range_max_m as f64
    }

    /// Angle of beam 0 in the robot frame (rad).
    pub fn angle_min_rad(&self) -> f64 {
        self.header.angle_min_rad as f64
    }

    /// Angle between consecutive beams (rad).
    pub fn angle_increment_rad(&self) -> f64 {
        self.header.angle_increment_rad as f64
    }

    /// Beam `i`, if usable.
    pub fn beam(&self, i: usize) -> Option<Beam> {
        self.ranges.get(i).map(|&r| self.make_beam(i, r))
    }

    /// Every usable beam in order.
    pub fn beams(&self) -> impl Iterator<Item = Beam> + '_ {
        self.ranges
            .iter()
            .enumerate()
            .map(|(i, &r)| self.make_beam(i, r))
    }

    fn make_beam(&self, index: usize, range_m: f32) -> Beam {
        Beam {
            index,
            range_m,
            angle_min_rad: self.angle_min_rad(),
            angle_increment_rad: self.angle_increment_rad(),
            range_max_m: self.header.range_max_m,
        }
    }

    /// Every `k`-th beam (k ≥ 1) as a scan of its own: same first angle and range, the
    /// increment multiplied by `k`.
    pub fn strided(&self, k: usize) -> OwnedScan {
        let k = k.max(1);
        let ranges: Vec<f32> = self.ranges.iter().step_by(k).copied().collect();
        OwnedScan {
            header: ScanHeader {
                beams: ranges.len() as u32,
                angle_increment_rad: self.header.angle_increment_rad * k as f32,
                ..self.header
            },
            ranges,
        }
    }
}

/// A scan that owns its ranges (see [`Scan::strided`]).
#[derive(Debug, Clone)]
pub struct OwnedScan {
    pub header: ScanHeader,
    pub ranges: Vec<f32>,
}

impl OwnedScan {
    /// The validated view (the geometry was valid when this was derived from a [`Scan`]).
    pub fn view(&self) -> Result<Scan<'_>, ScanError> {
        Scan::new(&self.header, &self.ranges)
    }
}

/// What a beam's range says, against some maximum range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BeamKind {
    /// A return at this range (m), `0 ≤ r ≤ max`.
    Hit(f64),
    /// Nothing within the maximum range (NaN, ∞ or beyond it).
    NoReturn,
    /// A negative range: nonsense, to be skipped.
    Invalid,
}

/// One beam of a [`Scan`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam {
    /// Index in the scan.
    pub index: usize,
    /// Range as measured (m; may be NaN, ∞ or negative).
    pub range_m: f32,
    angle_min_rad: f64,
    angle_increment_rad: f64,
    range_max_m: f32,
}

impl Beam {
    /// Direction in the robot frame (rad).
    pub fn angle_rad(&self) -> f64 {
        self.angle_min_rad + self.angle_increment_rad * self.index as f64
    }

    /// Direction in a frame where the robot's heading is `yaw_rad`, evaluated as
    /// `(yaw + angle_min) + index·increment` (the order every map has always used).
    pub fn heading_rad(&self, yaw_rad: f64) -> f64 {
        yaw_rad + self.angle_min_rad + self.angle_increment_rad * self.index as f64
    }

    /// The range against the scan's own maximum range.
    pub fn kind(&self) -> BeamKind {
        self.classify(self.range_max_m as f64)
    }

    /// The range against `max_m` (a consumer's own, possibly shorter, limit).
    pub fn classify(&self, max_m: f64) -> BeamKind {
        let r = self.range_m as f64;
        if r.is_nan() || r > max_m {
            BeamKind::NoReturn
        } else if r >= 0.0 {
            BeamKind::Hit(r)
        } else {
            BeamKind::Invalid
        }
    }

    /// A return at a positive range within `max_m` (what can block or be matched).
    pub fn positive_hit(&self, max_m: f64) -> Option<f64> {
        match self.classify(max_m) {
            BeamKind::Hit(r) if r > 0.0 => Some(r),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(beams: u32) -> ScanHeader {
        ScanHeader {
            beams,
            angle_min_rad: -1.0,
            angle_increment_rad: 0.5,
            range_max_m: 5.0,
            ..ScanHeader::default()
        }
    }

    #[test]
    fn beams_carry_angle_range_and_kind() {
        let ranges = [1.0, f32::NAN, 6.0, -0.5, 5.0];
        let h = header(5);
        let scan = Scan::new(&h, &ranges).expect("valid");
        let b: Vec<Beam> = scan.beams().collect();
        assert_eq!(b.len(), 5);
        assert_eq!(b[2].angle_rad(), 0.0);
        assert_eq!(b[0].kind(), BeamKind::Hit(1.0));
        assert_eq!(b[1].kind(), BeamKind::NoReturn);
        assert_eq!(b[2].kind(), BeamKind::NoReturn);
        assert_eq!(b[3].kind(), BeamKind::Invalid);
        assert_eq!(b[4].kind(), BeamKind::Hit(5.0));
        assert_eq!(b[4].classify(4.0), BeamKind::NoReturn);
        assert_eq!(b[0].positive_hit(5.0), Some(1.0));
        assert_eq!(b[3].positive_hit(5.0), None);
        assert_eq!(b[1].heading_rad(1.0), 1.0 + -1.0 + 0.5);
    }

    #[test]
    fn beam_count_is_the_smaller_of_header_and_ranges() {
        let ranges = [1.0; 4];
        assert_eq!(Scan::new(&header(9), &ranges).map(|s| s.len()), Ok(4));
        assert_eq!(Scan::new(&header(2), &ranges).map(|s| s.len()), Ok(2));
        assert!(Scan::new(&header(0), &ranges).is_ok_and(|s| s.is_empty()));
    }

    #[test]
    fn bad_geometry_is_refused_with_the_value() {
        let mut h = header(3);
        h.angle_increment_rad = f32::NAN;
        assert!(matches!(
            Scan::new(&h, &[1.0; 3]),
            Err(ScanError::NonFiniteAngles { .. })
        ));
        let mut h = header(3);
        h.range_max_m = 0.0;
        let e = Scan::new(&h, &[1.0; 3]).expect_err("zero range");
        assert!(e.to_string().contains("range_max 0"), "{e}");
        h.range_max_m = f32::INFINITY;
        assert!(Scan::new(&h, &[1.0; 3]).is_err());
    }

    #[test]
    fn strided_keeps_the_first_angle_and_scales_the_increment() {
        let ranges: Vec<f32> = (0..7).map(|i| i as f32).collect();
        let h = header(7);
        let scan = Scan::new(&h, &ranges).expect("valid");
        let s = scan.strided(3);
        assert_eq!(s.ranges, vec![0.0, 3.0, 6.0]);
        let v = s.view().expect("valid");
        assert_eq!(v.len(), 3);
        assert_eq!(v.beam(1).map(|b| b.angle_rad()), Some(-1.0 + 1.5));
    }
}
