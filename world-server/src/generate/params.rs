//! Generator parameters, styles, their validation and the generator's errors.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Supported building side, metres (each of width and height).
pub const SIZE_RANGE_M: (f64, f64) = (10.0, 60.0);

/// What kind of building to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Style {
    /// Rooms off a hall, 10–25 m; sometimes an L-shaped footprint.
    House,
    /// A corridor grid with rooms on both sides, loops and dead-end stubs, 20–60 m.
    #[default]
    Office,
    /// One large hall with shelf rows, and a strip of offices, 20–60 m.
    Warehouse,
    /// Corridors 1–2 m wide on an irregular grid, with loops, dead ends and a plaza.
    Maze,
    /// Two or three zones of different styles side by side (one style when small).
    Mixed,
    /// The fixed scenario of [`super::narrow_door_scenario`]: a start hall, a cluttered
    /// corridor and, at its end, a room whose only door is 0.7–0.8 m wide.
    NarrowDoor,
}

impl Style {
    /// Every style, in the order of [`Style::name`]'s list.
    pub const ALL: [Style; 6] = [
        Style::House,
        Style::Office,
        Style::Warehouse,
        Style::Maze,
        Style::Mixed,
        Style::NarrowDoor,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Style::House => "house",
            Style::Office => "office",
            Style::Warehouse => "warehouse",
            Style::Maze => "maze",
            Style::Mixed => "mixed",
            Style::NarrowDoor => "narrow-door",
        }
    }
    /// Side range (m) a seeded size is drawn from when [`GenParams::size_m`] is `None`.
    pub fn default_size_range_m(self) -> (f64, f64) {
        match self {
            Style::House => (10.0, 25.0),
            Style::Office | Style::Warehouse => (20.0, 60.0),
            Style::Maze => (10.0, 40.0),
            Style::Mixed => (25.0, 60.0),
            Style::NarrowDoor => (12.0, 20.0),
        }
    }
}

impl fmt::Display for Style {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Style {
    type Err = GenError;
    fn from_str(s: &str) -> Result<Style, GenError> {
        let t = s.trim().to_ascii_lowercase();
        Style::ALL
            .into_iter()
            .find(|st| st.name() == t)
            .ok_or_else(|| GenError::UnknownStyle {
                name: s.to_string(),
            })
    }
}

/// Parameters of [`super::generate`]. All lengths in metres; ranges are `(min, max)`,
/// inclusive. `GenParams::default()` is a seeded office of a seeded size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GenParams {
    /// Seed of everything; the same parameters give a byte-identical map. Default 0.
    pub seed: u64,
    /// Building style. Default `office`.
    pub style: Style,
    /// Outer size `(width, height)` including the exterior walls, each side within
    /// [`SIZE_RANGE_M`] (10–60 m). `None` (default): drawn from the seed within
    /// [`Style::default_size_range_m`].
    pub size_m: Option<(f64, f64)>,
    /// Cell size, 0.025–0.1 m. Default 0.05 (the tested value).
    pub resolution_m: f64,
    /// Door width as the free gap between the wall faces (jamb to jamb), 0.6–2.0 m.
    /// Default (0.7, 1.2).
    pub door_width_m: (f64, f64),
    /// Share of doors drawn from the narrow end `[min, min + 0.1 m]` of `door_width_m`
    /// instead of the whole range, 0–1. Default 0.3.
    pub narrow_door_fraction: f64,
    /// Interior and exterior wall thickness, at least one cell, at most 0.5 m. Each
    /// interior wall draws its own; exterior walls take the maximum. Default (0.05, 0.15).
    pub wall_thickness_m: (f64, f64),
    /// Corridor and hall width (office, house, warehouse), 1.0–3.0 m. Default (1.2, 2.4).
    pub corridor_width_m: (f64, f64),
    /// Maze corridor width (per maze row and column), 0.8–3.0 m. Default (1.0, 2.0).
    pub maze_corridor_m: (f64, f64),
    /// Room side (house, office, warehouse offices), 1.5–15 m; rows deeper than the max
    /// are split, a few rooms (open plan, meeting) grow to 1.8 × max. Default (2.5, 6.0).
    pub room_size_m: (f64, f64),
    /// Furniture per floor area, 0–1: 0 empty rooms, 0.5 the nominal furnishing (an
    /// office gets about a desk per 7 m², a cabinet per 12 m², a box per 10 m²), 1 twice
    /// that. Items that would break the guarantees are left out. Default 0.5.
    pub clutter_density: f64,
    /// Probability that a pair of adjacent spaces not joined by the spanning tree of
    /// doors gets an extra door (a loop), 0–1; the maze removes `0.4 ×` this share of its
    /// remaining walls. Buildings ≥ 20 m get at least one loop regardless. Default 0.15.
    pub loop_probability: f64,
    /// Add the hard-but-fair features: a room whose only door opens off a long corridor
    /// ≥ 3 m from its ends (seen at a grazing angle), and a room whose only door is
    /// 0.7–0.8 m wide at the end of a cluttered corridor. Default true.
    pub hard_features: bool,
    /// Clearance of the robot disc used by the fairness guarantee (radius 0.105 m + a
    /// margin), 0.05–0.5 m. Default 0.15.
    pub robot_clearance_m: f64,
    /// Clutter never narrows a passage below this width (checked with a disc of this
    /// diameter centred on cell corners, which must still get everywhere it got before),
    /// `2 × robot_clearance_m + resolution_m` … `door_width_m.0`. Default 0.7.
    pub min_passage_m: f64,
}

impl Default for GenParams {
    fn default() -> GenParams {
        GenParams {
            seed: 0,
            style: Style::Office,
            size_m: None,
            resolution_m: 0.05,
            door_width_m: (0.7, 1.2),
            narrow_door_fraction: 0.3,
            wall_thickness_m: (0.05, 0.15),
            corridor_width_m: (1.2, 2.4),
            maze_corridor_m: (1.0, 2.0),
            room_size_m: (2.5, 6.0),
            clutter_density: 0.5,
            loop_probability: 0.15,
            hard_features: true,
            robot_clearance_m: 0.15,
            min_passage_m: 0.7,
        }
    }
}

impl GenParams {
    /// Default parameters of `style` at `seed`.
    pub fn new(seed: u64, style: Style) -> GenParams {
        GenParams {
            seed,
            style,
            ..GenParams::default()
        }
    }
    /// The same with a fixed size.
    pub fn with_size(mut self, w_m: f64, h_m: f64) -> GenParams {
        self.size_m = Some((w_m, h_m));
        self
    }

    /// Checks every field against its documented limits.
    pub fn validate(&self) -> Result<(), GenError> {
        if let Some((w, h)) = self.size_m {
            let (lo, hi) = SIZE_RANGE_M;
            if !(w.is_finite() && h.is_finite() && (lo..=hi).contains(&w) && (lo..=hi).contains(&h))
            {
                return Err(GenError::SizeOutOfRange {
                    w_m: w,
                    h_m: h,
                    min_m: lo,
                    max_m: hi,
                });
            }
        }
        in_range("resolution_m", self.resolution_m, 0.025, 0.1)?;
        let res = self.resolution_m;
        range("door_width_m", self.door_width_m, 0.6, 2.0)?;
        in_range("narrow_door_fraction", self.narrow_door_fraction, 0.0, 1.0)?;
        range("wall_thickness_m", self.wall_thickness_m, res, 0.5)?;
        range("corridor_width_m", self.corridor_width_m, 1.0, 3.0)?;
        range("maze_corridor_m", self.maze_corridor_m, 0.8, 3.0)?;
        range("room_size_m", self.room_size_m, 1.5, 15.0)?;
        in_range("clutter_density", self.clutter_density, 0.0, 1.0)?;
        in_range("loop_probability", self.loop_probability, 0.0, 1.0)?;
        in_range("robot_clearance_m", self.robot_clearance_m, 0.05, 0.5)?;
        in_range(
            "min_passage_m",
            self.min_passage_m,
            2.0 * self.robot_clearance_m + res,
            self.door_width_m.0,
        )?;
        // Every space must take a door with its jambs.
        in_range(
            "room_size_m.0",
            self.room_size_m.0,
            self.door_width_m.1 + 0.4,
            15.0,
        )?;
        Ok(())
    }
}

/// Parses a `--size-m` value: `"W,H"` in metres (`"W"` alone: a square), each side
/// within [`SIZE_RANGE_M`].
pub fn parse_size_m(spec: &str) -> Result<(f64, f64), GenError> {
    let bad = |reason: &str| GenError::BadSize {
        spec: spec.to_string(),
        reason: reason.to_string(),
    };
    let parts: Vec<&str> = spec.split(',').map(str::trim).collect();
    let nums: Vec<f64> = parts
        .iter()
        .map(|t| {
            t.parse::<f64>()
                .map_err(|_| bad("give W,H in metres, e.g. 40,30"))
        })
        .collect::<Result<_, _>>()?;
    let (w, h) = match nums[..] {
        [w] => (w, w),
        [w, h] => (w, h),
        _ => return Err(bad("give W,H in metres, e.g. 40,30")),
    };
    GenParams::default().with_size(w, h).validate()?;
    Ok((w, h))
}

/// Parses a `--generated-seeds` value: `"A..B"` (B excluded, as Rust ranges) or
/// `"A..=B"` (B included), `A ≤ B`.
pub fn parse_seeds(spec: &str) -> Result<std::ops::Range<u64>, GenError> {
    let bad = |reason: &str| GenError::BadSeeds {
        spec: spec.to_string(),
        reason: reason.to_string(),
    };
    let t = spec.trim();
    let (a, b, inclusive) = if let Some((a, b)) = t.split_once("..=") {
        (a, b, true)
    } else if let Some((a, b)) = t.split_once("..") {
        (a, b, false)
    } else {
        return Err(bad("give A..B (B excluded) or A..=B"));
    };
    let num = |v: &str| {
        v.trim()
            .parse::<u64>()
            .map_err(|_| bad("seeds are whole numbers ≥ 0"))
    };
    let (a, b) = (num(a)?, num(b)?);
    let end = if inclusive {
        b.checked_add(1)
            .ok_or_else(|| bad("the last seed is too large"))?
    } else {
        b
    };
    if a > end {
        return Err(bad("the first seed is after the last"));
    }
    Ok(a..end)
}

fn in_range(name: &'static str, value: f64, min: f64, max: f64) -> Result<(), GenError> {
    // A small tolerance so limits computed from other fields accept their own value.
    let eps = 1e-9;
    if value.is_finite() && value >= min - eps && value <= max + eps {
        Ok(())
    } else {
        Err(GenError::OutOfRange {
            name,
            value,
            min,
            max,
        })
    }
}

fn range(name: &'static str, (lo, hi): (f64, f64), min: f64, max: f64) -> Result<(), GenError> {
    in_range(name, lo, min, max)?;
    in_range(name, hi, min, max)?;
    if lo > hi {
        return Err(GenError::RangeInverted {
            name,
            min: lo,
            max: hi,
        });
    }
    Ok(())
}

/// What can go wrong generating or writing a building.
#[derive(Debug, thiserror::Error)]
pub enum GenError {
    #[error(
        "unknown building style {name:?}; use house, office, warehouse, maze, mixed or narrow-door"
    )]
    UnknownStyle { name: String },
    #[error("building size {w_m} m × {h_m} m is outside the supported {min_m}–{max_m} m per side; choose a size within it")]
    SizeOutOfRange {
        w_m: f64,
        h_m: f64,
        min_m: f64,
        max_m: f64,
    },
    #[error("generator parameter `{name}` = {value} is outside its limits {min}–{max}")]
    OutOfRange {
        name: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("generator parameter `{name}` range ({min}, {max}) is inverted; give (min, max)")]
    RangeInverted {
        name: &'static str,
        min: f64,
        max: f64,
    },
    #[error("bad seed range {spec:?}: {reason}")]
    BadSeeds { spec: String, reason: String },
    #[error("bad building size {spec:?}: {reason}")]
    BadSize { spec: String, reason: String },
    #[error("map name {name:?} is not a plain file stem (no separators, not empty)")]
    BadName { name: String },
    #[error("the start region of {style} seed {seed} holds {have} robots, {want} requested; pass explicit starts or use world::starts::default_starts")]
    TooManyStarts {
        style: Style,
        seed: u64,
        have: usize,
        want: usize,
    },
    #[error("{style} seed {seed} failed its fairness check in all {attempts} attempts (last: {reason}); this is a generator bug, please report the seed")]
    Unfair {
        style: Style,
        seed: u64,
        attempts: u32,
        reason: String,
    },
    #[error("cannot write the generated map: {reason}: {path}")]
    Io { path: PathBuf, reason: String },
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests may unwrap
mod tests {
    use super::*;

    #[test]
    fn styles_round_trip_and_unknown_names_list_the_choices() {
        for s in Style::ALL {
            assert_eq!(s.to_string().parse::<Style>().unwrap(), s);
        }
        assert_eq!(" Maze ".parse::<Style>().unwrap(), Style::Maze);
        let e = "castle".parse::<Style>().unwrap_err().to_string();
        assert!(e.contains("castle") && e.contains("warehouse"), "{e}");
    }

    #[test]
    fn validation_names_the_limit() {
        assert!(GenParams::default().validate().is_ok());
        let e = GenParams::default()
            .with_size(70.0, 20.0)
            .validate()
            .unwrap_err()
            .to_string();
        assert!(e.contains("10–60") && e.contains("70"), "{e}");
        let e = GenParams::default()
            .with_size(f64::NAN, 20.0)
            .validate()
            .unwrap_err();
        assert!(matches!(e, GenError::SizeOutOfRange { .. }));
        let p = GenParams {
            door_width_m: (1.0, 0.8),
            ..GenParams::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("door_width_m") && e.contains("inverted"), "{e}");
        let p = GenParams {
            wall_thickness_m: (0.01, 0.1),
            ..GenParams::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("wall_thickness_m") && e.contains("0.05"), "{e}");
        let p = GenParams {
            clutter_density: 1.5,
            ..GenParams::default()
        };
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("clutter_density"));
        let p = GenParams {
            min_passage_m: 0.9,
            ..GenParams::default()
        };
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("min_passage_m"));
    }

    #[test]
    fn sizes_parse_and_check_the_limits() {
        assert_eq!(parse_size_m("40,30").unwrap(), (40.0, 30.0));
        assert_eq!(parse_size_m(" 25 ").unwrap(), (25.0, 25.0));
        assert!(matches!(
            parse_size_m("40x30"),
            Err(GenError::BadSize { .. })
        ));
        assert!(matches!(
            parse_size_m("1,2,3"),
            Err(GenError::BadSize { .. })
        ));
        assert!(matches!(
            parse_size_m("80,30"),
            Err(GenError::SizeOutOfRange { .. })
        ));
    }

    #[test]
    fn seed_ranges_parse() {
        assert_eq!(parse_seeds("3..7").unwrap(), 3..7);
        assert_eq!(parse_seeds(" 3..=7 ").unwrap(), 3..8);
        assert_eq!(parse_seeds("5..5").unwrap(), 5..5);
        for bad in ["7..3", "a..b", "3", "-1..4", "1..=18446744073709551615"] {
            assert!(
                matches!(parse_seeds(bad), Err(GenError::BadSeeds { .. })),
                "{bad}"
            );
        }
    }

    #[test]
    fn params_serde_rejects_unknown_fields() {
        let p: GenParams = serde_json::from_str(r#"{"seed": 4, "style": "maze"}"#).unwrap();
        assert_eq!((p.seed, p.style), (4, Style::Maze));
        assert_eq!(p.door_width_m, (0.7, 1.2));
        assert!(serde_json::from_str::<GenParams>(r#"{"sede": 4}"#).is_err());
    }
}
