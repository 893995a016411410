//! The generated building, its description (`building.json`) and the map_server files.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::clutter::ClutterKind;
use super::connect::DoorKind;
use super::fair::FairReport;
use super::geom::{Cell, Rect};
use super::params::{GenError, GenParams, Style};
use super::plan::RoomKind;
use crate::world::World;

/// PGM value of free floor.
pub const PGM_FREE: u8 = 254;
/// PGM value of walls and clutter.
pub const PGM_OCCUPIED: u8 = 0;
/// PGM value outside the building (unknown; solid for [`World`]).
pub const PGM_OUTSIDE: u8 = 205;

/// An axis-aligned rectangle in the map frame (origin at the grid's bottom-left corner).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RectM {
    pub x_min_m: f64,
    pub y_min_m: f64,
    pub x_max_m: f64,
    pub y_max_m: f64,
}

/// Metres rounded to the micrometre, so `building.json` reads 13.2, not 13.200000000000001.
pub(crate) fn tidy(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

impl RectM {
    pub fn of(r: Rect, res: f64) -> RectM {
        RectM {
            x_min_m: tidy(r.x0 as f64 * res),
            y_min_m: tidy(r.y0 as f64 * res),
            x_max_m: tidy(r.x1 as f64 * res),
            y_max_m: tidy(r.y1 as f64 * res),
        }
    }
    pub fn width_m(&self) -> f64 {
        self.x_max_m - self.x_min_m
    }
    pub fn height_m(&self) -> f64 {
        self.y_max_m - self.y_min_m
    }
    pub fn center_m(&self) -> (f64, f64) {
        (
            (self.x_min_m + self.x_max_m) / 2.0,
            (self.y_min_m + self.y_max_m) / 2.0,
        )
    }
    pub fn contains(&self, x_m: f64, y_m: f64) -> bool {
        x_m >= self.x_min_m && x_m < self.x_max_m && y_m >= self.y_min_m && y_m < self.y_max_m
    }
}

/// One zone of the building and the style it was drawn in.
#[derive(Debug, Clone, Serialize)]
pub struct ZoneInfo {
    pub style: Style,
    pub rect_m: RectM,
}

/// A room, corridor, hall or maze cell: a free rectangle (clutter may stand in it).
#[derive(Debug, Clone, Serialize)]
pub struct RoomInfo {
    pub id: usize,
    pub kind: RoomKind,
    pub zone: usize,
    pub rect_m: RectM,
    /// Cells of `rect`, rows × columns.
    #[serde(skip)]
    pub rect: Rect,
    pub area_m2: f64,
    /// Doors and openings of this room (ids into `doors`).
    pub doors: Vec<usize>,
    /// Rooms joined without any wall (corridor junctions, the scenario's hall).
    pub open_to: Vec<usize>,
}

/// A doorway or a maze opening.
#[derive(Debug, Clone, Serialize)]
pub struct DoorInfo {
    pub id: usize,
    pub rooms: [usize; 2],
    pub kind: DoorKind,
    pub center_m: [f64; 2],
    /// Free gap between the wall faces (jamb to jamb).
    pub width_m: f64,
    /// Thickness of the wall the door goes through (its passage length).
    pub wall_thickness_m: f64,
    /// The wall runs along y (the passage along x).
    pub vertical_wall: bool,
    /// The carved cells.
    pub rect_m: RectM,
    #[serde(skip)]
    pub rect: Rect,
}

/// A piece of furniture or stock.
#[derive(Debug, Clone, Serialize)]
pub struct ClutterInfo {
    pub kind: ClutterKind,
    pub room: usize,
    /// Footprint (a table's top; only its legs are solid).
    pub rect_m: RectM,
}

/// A hard-but-fair door: the only door of `room`, off `corridor`.
#[derive(Debug, Clone, Serialize)]
pub struct FeatureDoor {
    pub room: usize,
    pub door: usize,
    pub corridor: usize,
    pub width_m: f64,
    /// Along the corridor's long axis, from the door's centre to the nearer corridor end.
    pub distance_to_corridor_end_m: f64,
}

/// The hard-but-fair features present.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Features {
    /// A room reachable only through a door of the narrow end of the range (0.7–0.8 m by
    /// default) at the end of a cluttered corridor.
    pub narrow_door: Option<FeatureDoor>,
    /// A room whose only door opens off a long corridor ≥ 3 m from its ends, so it is
    /// seen at a grazing angle from most of the corridor.
    pub grazing_door: Option<FeatureDoor>,
}

/// A generated building: the grid and its description. Serializes as `building.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Building {
    pub generator: &'static str,
    /// The parameters, with `size_m` resolved.
    pub params: GenParams,
    pub style: Style,
    pub zones: Vec<ZoneInfo>,
    pub size_m: [f64; 2],
    pub resolution_m: f64,
    /// Grid columns and rows.
    pub grid: [usize; 2],
    /// Which draw of the seed passed the checks (0 almost always).
    pub attempt: u32,
    pub rooms: Vec<RoomInfo>,
    pub doors: Vec<DoorInfo>,
    pub clutter: Vec<ClutterInfo>,
    /// Where the team starts: a clutter-free square of up to 2.4 m in the start room.
    pub start_region_m: RectM,
    pub start_room: usize,
    /// Independent cycles of the room graph (doors, openings and open joins).
    pub room_graph_cycles: usize,
    /// Rooms with one connection.
    pub dead_end_rooms: Vec<usize>,
    pub features: Features,
    pub free_area_m2: f64,
    pub fairness: FairReport,
    #[serde(skip)]
    pub width: usize,
    #[serde(skip)]
    pub height: usize,
    /// Row-major, `y = 0` at the bottom (as [`World::occupied`]).
    #[serde(skip)]
    pub cells: Vec<Cell>,
}

impl Building {
    /// `"{style}-s{seed}"`.
    pub fn name(&self) -> String {
        format!("{}-s{}", self.params.style, self.params.seed)
    }
    pub fn cell(&self, x: i64, y: i64) -> Cell {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            Cell::Outside
        } else {
            self.cells[y as usize * self.width + x as usize]
        }
    }
    /// The ground-truth world (walls, clutter and outside are solid), origin (0, 0).
    pub fn to_world(&self) -> World {
        World::from_grid(
            &self.name(),
            self.width,
            self.height,
            self.resolution_m,
            0.0,
            0.0,
            self.cells.iter().map(|&c| c != Cell::Free).collect(),
        )
    }
    /// The binary P5 PGM: free 254, walls and clutter 0, outside 205; top row first.
    pub fn pgm_bytes(&self) -> Vec<u8> {
        let mut out = format!(
            "P5\n# SEAL swarm generated {} seed {}\n{} {}\n255\n",
            self.params.style, self.params.seed, self.width, self.height
        )
        .into_bytes();
        out.reserve(self.width * self.height);
        for y in (0..self.height).rev() {
            out.extend(
                self.cells[y * self.width..(y + 1) * self.width]
                    .iter()
                    .map(|c| match c {
                        Cell::Free => PGM_FREE,
                        Cell::Outside => PGM_OUTSIDE,
                        Cell::Wall | Cell::Clutter => PGM_OCCUPIED,
                    }),
            );
        }
        out
    }
    /// The map_server YAML naming `image` (relative to the YAML's folder).
    pub fn yaml_text(&self, image: &str) -> String {
        format!(
            "image: {image}\nresolution: {}\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
            self.resolution_m
        )
    }
    /// `building.json`'s text.
    pub fn json_text(&self) -> String {
        // Serializing plain structs of numbers and strings cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
    /// The room behind the narrow-door feature, if there is one.
    pub fn room_behind_narrow_door(&self) -> Option<&RoomInfo> {
        self.features
            .narrow_door
            .as_ref()
            .and_then(|f| self.rooms.get(f.room))
    }
    /// Up to `n` start positions (metres) in the start region on a 0.6 m lattice, centre
    /// out; each a free disc of 0.25 m, pairwise 0.6 m apart.
    pub fn suggested_starts(&self, n: usize) -> Result<Vec<(f64, f64)>, GenError> {
        let r = self.start_region_m;
        let step = 0.6;
        let (cx, cy) = r.center_m();
        let world = self.to_world();
        let mut pts = Vec::new();
        let kx = ((r.width_m() - 0.3) / step / 2.0).floor().max(0.0) as i64;
        let ky = ((r.height_m() - 0.3) / step / 2.0).floor().max(0.0) as i64;
        for j in -ky..=ky {
            for i in -kx..=kx {
                let (x, y) = (cx + i as f64 * step, cy + j as f64 * step);
                if world.is_free_disc(x, y, 0.25) {
                    pts.push((x, y));
                }
            }
        }
        pts.sort_by(|a, b| {
            let da = (a.0 - cx).hypot(a.1 - cy);
            let db = (b.0 - cx).hypot(b.1 - cy);
            da.total_cmp(&db)
                .then(a.1.total_cmp(&b.1))
                .then(a.0.total_cmp(&b.0))
        });
        if pts.len() < n {
            return Err(GenError::TooManyStarts {
                style: self.params.style,
                seed: self.params.seed,
                have: pts.len(),
                want: n,
            });
        }
        pts.truncate(n);
        Ok(pts)
    }
}

/// Writes `DIR/{name}.yaml`, `DIR/{name}.pgm` and `DIR/building.json` (creating `dir`);
/// returns the YAML's path, which `World::load_yaml` and `up --map` take.
pub fn write_map_server(b: &Building, dir: &Path, name: &str) -> Result<PathBuf, GenError> {
    if name.is_empty() || name.contains(['/', '\\']) || name == "." || name == ".." {
        return Err(GenError::BadName {
            name: name.to_string(),
        });
    }
    let io = |path: &Path, e: std::io::Error| GenError::Io {
        path: path.to_path_buf(),
        reason: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let pgm = format!("{name}.pgm");
    let pgm_path = dir.join(&pgm);
    std::fs::write(&pgm_path, b.pgm_bytes()).map_err(|e| io(&pgm_path, e))?;
    let json_path = dir.join("building.json");
    std::fs::write(&json_path, b.json_text()).map_err(|e| io(&json_path, e))?;
    let yaml_path = dir.join(format!("{name}.yaml"));
    std::fs::write(&yaml_path, b.yaml_text(&pgm)).map_err(|e| io(&yaml_path, e))?;
    Ok(yaml_path)
}
