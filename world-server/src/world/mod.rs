//! The world grid: built-in worlds, ROS map_server maps (parsed in [`mapfile`]), geometry
//! queries.
//!
//! Cell `(cx, cy)` has `cy = 0` at the bottom (smallest y) — the PGM's last row — and covers
//! `x ∈ [origin_x + cx·r, origin_x + (cx+1)·r)`, `y ∈ [origin_y + cy·r, …)`.
//! Unknown cells (between the free and occupied thresholds) are solid; so is everything
//! outside the grid.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

mod mapfile;

use mapfile::{check_extent, read_capped};
pub use mapfile::{parse_map_yaml, parse_pgm, MapMeta, Pgm};

/// Names of the worlds compiled into the binary.
pub const BUILTIN_WORLDS: &[&str] = &["bookstore", "small-house"];

const BOOKSTORE_YAML: &str = include_str!("../../../worlds/bookstore/map.yaml");
const BOOKSTORE_PGM: &[u8] = include_bytes!("../../../worlds/bookstore/map.pgm");
const SMALL_HOUSE_YAML: &str = include_str!("../../../worlds/small-house/map.yaml");
const SMALL_HOUSE_PGM: &[u8] = include_bytes!("../../../worlds/small-house/map.pgm");

/// Largest grid accepted from a file (cells), so a hostile header cannot exhaust memory.
pub const MAX_CELLS: usize = 1 << 28;
/// Largest map YAML read (bytes).
pub const MAX_YAML_BYTES: u64 = 1 << 20;
/// Deepest `[`/`{` nesting accepted in a map YAML.
pub const MAX_YAML_NESTING: usize = 32;
/// Largest PGM file read (bytes): a 16-bit P5 of [`MAX_CELLS`] pixels, with room for an
/// ASCII P2 or comments.
pub const MAX_PGM_BYTES: u64 = 1 << 30;

#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    #[error("map file {path} cannot be read: {reason}")]
    Io { path: PathBuf, reason: String },
    #[error("map YAML {path} is invalid: {reason}")]
    Yaml { path: PathBuf, reason: String },
    #[error("PGM image {path} has a bad header: {reason}")]
    PgmHeader { path: PathBuf, reason: String },
    #[error("PGM image {path} is truncated: expected {expected} pixels, found {found}")]
    PgmTruncated {
        path: PathBuf,
        expected: usize,
        found: usize,
    },
    #[error("map file {path} is over the {limit}-byte limit; use a smaller map")]
    TooLarge { path: PathBuf, limit: u64 },
    #[error("unknown world {name:?}; built-in worlds: {}", BUILTIN_WORLDS.join(", "))]
    UnknownWorld { name: String },
    #[error("start pose {index} ({x_m:.2}, {y_m:.2}) is not free in {world}: {reason}")]
    StartNotFree {
        world: String,
        index: usize,
        x_m: f64,
        y_m: f64,
        reason: String,
    },
    #[error("bad --starts {spec:?}: {reason}")]
    StartsSyntax {
        spec: String,
        reason: ipc_types::frames::PosesError,
    },
    #[error("the start pattern of {world} fits only {fits} robots, {requested} requested")]
    PatternTooSmall {
        world: String,
        fits: usize,
        requested: usize,
    },
    #[error("{world} has no free cells")]
    NoFreeCells { world: String },
    #[error("{world} has no cell with {clearance_m:.2} m clearance")]
    NoClearance { world: String, clearance_m: f64 },
    #[error("{world} has room for only {fits} robots with {clearance_m:.2} m clearance")]
    NoRoom {
        world: String,
        fits: usize,
        clearance_m: f64,
    },
}

/// An occupancy grid of the true world.
#[derive(Debug, Clone)]
pub struct World {
    /// "bookstore", "small-house", or the map file's stem.
    pub name: String,
    pub width: usize,
    pub height: usize,
    pub resolution_m: f64,
    pub origin_x_m: f64,
    pub origin_y_m: f64,
    /// Row-major, `cy` outer, `cy = 0` at the bottom. true = solid.
    pub occupied: Vec<bool>,
}

impl World {
    /// Loads a built-in world by name.
    pub fn builtin(name: &str) -> Result<World, WorldError> {
        let (yaml, pgm) = match name {
            "bookstore" => (BOOKSTORE_YAML, BOOKSTORE_PGM),
            "small-house" => (SMALL_HOUSE_YAML, SMALL_HOUSE_PGM),
            _ => {
                return Err(WorldError::UnknownWorld {
                    name: name.to_string(),
                })
            }
        };
        let yaml_path = PathBuf::from(format!("<built-in>/{name}/map.yaml"));
        let meta = parse_map_yaml(yaml, &yaml_path)?;
        let pgm_path = PathBuf::from(format!("<built-in>/{name}/{}", meta.image));
        let img = parse_pgm(pgm, &pgm_path)?;
        Ok(World::from_map(name, &meta, &img))
    }
    /// Loads a ROS map_server map (YAML + PGM P5/P2, `image`, `resolution`, `origin`,
    /// `negate`, `occupied_thresh`, `free_thresh`).
    pub fn load_yaml(path: &Path) -> Result<World, WorldError> {
        let text = String::from_utf8(read_capped(path, MAX_YAML_BYTES, None)?).map_err(|e| {
            WorldError::Io {
                path: path.to_path_buf(),
                reason: e.to_string(),
            }
        })?;
        let meta = parse_map_yaml(&text, path)?;
        let image = Path::new(&meta.image);
        let image_path = if image.is_absolute() {
            image.to_path_buf()
        } else {
            path.parent().unwrap_or(Path::new(".")).join(image)
        };
        let bytes = read_capped(&image_path, MAX_PGM_BYTES, Some(path))?;
        let img = parse_pgm(&bytes, &image_path)?;
        check_extent(&meta, &img, path)?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "map".to_string());
        Ok(World::from_map(&name, &meta, &img))
    }
    /// Loads a built-in world by name, or else a map YAML by path.
    pub fn load(name_or_path: &str) -> Result<World, WorldError> {
        if BUILTIN_WORLDS.contains(&name_or_path) {
            World::builtin(name_or_path)
        } else if name_or_path.ends_with(".yaml") || name_or_path.ends_with(".yml") {
            World::load_yaml(Path::new(name_or_path))
        } else {
            Err(WorldError::UnknownWorld {
                name: name_or_path.to_string(),
            })
        }
    }
    /// Builds the grid from parsed map parts (the shared path of files and built-ins).
    pub fn from_map(name: &str, meta: &MapMeta, img: &Pgm) -> World {
        let (w, h) = (img.width, img.height);
        let maxval = img.maxval.max(1) as f64;
        let mut occupied = vec![true; w * h];
        for row in 0..h {
            let cy = h - 1 - row;
            for cx in 0..w {
                let v = img.pixels[row * w + cx] as f64;
                let p = if meta.negate {
                    v / maxval
                } else {
                    (maxval - v) / maxval
                };
                let free = p < meta.free_thresh && p <= meta.occupied_thresh;
                occupied[cy * w + cx] = !free;
            }
        }
        World::from_grid(
            name,
            w,
            h,
            meta.resolution_m,
            meta.origin[0],
            meta.origin[1],
            occupied,
        )
    }
    /// Builds a world from a grid (tests, benches).
    pub fn from_grid(
        name: &str,
        width: usize,
        height: usize,
        resolution_m: f64,
        origin_x_m: f64,
        origin_y_m: f64,
        occupied: Vec<bool>,
    ) -> World {
        World {
            name: name.to_string(),
            width,
            height,
            resolution_m,
            origin_x_m,
            origin_y_m,
            occupied,
        }
    }
    /// Solid? Out-of-grid cells are solid.
    pub fn is_occupied(&self, cx: i64, cy: i64) -> bool {
        if cx < 0 || cy < 0 || cx >= self.width as i64 || cy >= self.height as i64 {
            return true;
        }
        self.occupied[cy as usize * self.width + cx as usize]
    }
    /// Inside the grid?
    pub fn in_grid(&self, cx: i64, cy: i64) -> bool {
        cx >= 0 && cy >= 0 && cx < self.width as i64 && cy < self.height as i64
    }
    /// Index into `occupied` of an in-grid cell.
    pub fn index(&self, cx: i64, cy: i64) -> Option<usize> {
        self.in_grid(cx, cy)
            .then(|| cy as usize * self.width + cx as usize)
    }
    /// Cell of an index into `occupied`.
    pub fn cell_of_index(&self, i: usize) -> (i64, i64) {
        ((i % self.width) as i64, (i / self.width) as i64)
    }
    /// Cell containing a metric point (may be outside the grid).
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> (i64, i64) {
        (
            ((x_m - self.origin_x_m) / self.resolution_m).floor() as i64,
            ((y_m - self.origin_y_m) / self.resolution_m).floor() as i64,
        )
    }
    /// Centre of a cell.
    pub fn cell_center(&self, cx: i64, cy: i64) -> (f64, f64) {
        (
            self.origin_x_m + (cx as f64 + 0.5) * self.resolution_m,
            self.origin_y_m + (cy as f64 + 0.5) * self.resolution_m,
        )
    }
    /// Metric bounds of the grid: `(x_min, y_min, x_max, y_max)`.
    pub fn bounds(&self) -> (f64, f64, f64, f64) {
        (
            self.origin_x_m,
            self.origin_y_m,
            self.origin_x_m + self.width as f64 * self.resolution_m,
            self.origin_y_m + self.height as f64 * self.resolution_m,
        )
    }
    /// Number of free cells.
    pub fn free_cells(&self) -> usize {
        self.occupied.iter().filter(|&&o| !o).count()
    }
    /// True when a disc of `radius_m` at (x, y) touches no solid cell: the exact distance
    /// from the centre to every solid cell's square is at least `radius_m`. A non-finite
    /// input is never free.
    pub fn is_free_disc(&self, x_m: f64, y_m: f64, radius_m: f64) -> bool {
        if !(x_m.is_finite() && y_m.is_finite() && radius_m.is_finite()) {
            return false;
        }
        let r = radius_m.max(0.0);
        let res = self.resolution_m;
        let gx = (x_m - self.origin_x_m) / res;
        let gy = (y_m - self.origin_y_m) / res;
        let (x0, x1) = ((gx - r / res).floor(), (gx + r / res).floor());
        let (y0, y1) = ((gy - r / res).floor(), (gy + r / res).floor());
        // Far outside the grid (or absurd coordinates): solid.
        let lim = 4.0 * (self.width.max(self.height) as f64 + 1.0);
        if x0 < -lim || y0 < -lim || x1 > lim || y1 > lim {
            return false;
        }
        let (x0, x1, y0, y1) = (x0 as i64, x1 as i64, y0 as i64, y1 as i64);
        if self.is_occupied(gx.floor() as i64, gy.floor() as i64) {
            return false;
        }
        let r2 = (r / res) * (r / res);
        for cy in y0..=y1 {
            let dy = (cy as f64 - gy).max(0.0).max(gy - (cy + 1) as f64);
            let dy2 = dy * dy;
            if dy2 >= r2 && r2 > 0.0 {
                continue;
            }
            for cx in x0..=x1 {
                if !self.is_occupied(cx, cy) {
                    continue;
                }
                let dx = (cx as f64 - gx).max(0.0).max(gx - (cx + 1) as f64);
                if dx * dx + dy2 < r2 {
                    return false;
                }
            }
        }
        true
    }
    /// Free cells 4-connected through free cells to any of the given points: the
    /// "reachable free cells" of DESIGN §7. Indexed like `occupied`.
    pub fn reachable_free(&self, from: &[(f64, f64)]) -> Vec<bool> {
        let mut seen = vec![false; self.occupied.len()];
        let mut stack = Vec::new();
        for &(x, y) in from {
            if !(x.is_finite() && y.is_finite()) {
                continue;
            }
            let (cx, cy) = self.cell_of(x, y);
            if let Some(i) = self.index(cx, cy) {
                if !self.occupied[i] && !seen[i] {
                    seen[i] = true;
                    stack.push(i);
                }
            }
        }
        self.flood(&mut seen, &mut stack, |_| true);
        seen
    }
    /// 4-connected flood fill from the cells already on `stack` (marked in `seen`) through
    /// free cells accepted by `pass`.
    fn flood(&self, seen: &mut [bool], stack: &mut Vec<usize>, pass: impl Fn(usize) -> bool) {
        let w = self.width;
        let n = self.occupied.len();
        while let Some(i) = stack.pop() {
            let x = i % w;
            let mut push = |j: usize| {
                if !seen[j] && !self.occupied[j] && pass(j) {
                    seen[j] = true;
                    stack.push(j);
                }
            };
            if x > 0 {
                push(i - 1);
            }
            if x + 1 < w {
                push(i + 1);
            }
            if i >= w {
                push(i - w);
            }
            if i + w < n {
                push(i + w);
            }
        }
    }
    /// Labels the 4-connected components of free cells: `labels[i]` is the component of
    /// cell `i` (`u32::MAX` for solid cells), components numbered in cell-index order of
    /// their first cell. Returns the labels and each component's size.
    pub fn free_components(&self) -> (Vec<u32>, Vec<usize>) {
        let mut labels = vec![u32::MAX; self.occupied.len()];
        let mut sizes = Vec::new();
        let mut queue = VecDeque::new();
        let w = self.width;
        for start in 0..self.occupied.len() {
            if self.occupied[start] || labels[start] != u32::MAX {
                continue;
            }
            let label = sizes.len() as u32;
            let mut size = 0usize;
            labels[start] = label;
            queue.push_back(start);
            while let Some(i) = queue.pop_front() {
                size += 1;
                let x = i % w;
                let mut nb = [usize::MAX; 4];
                if x > 0 {
                    nb[0] = i - 1;
                }
                if x + 1 < w {
                    nb[1] = i + 1;
                }
                if i >= w {
                    nb[2] = i - w;
                }
                if i + w < self.occupied.len() {
                    nb[3] = i + w;
                }
                for j in nb {
                    if j != usize::MAX && !self.occupied[j] && labels[j] == u32::MAX {
                        labels[j] = label;
                        queue.push_back(j);
                    }
                }
            }
            sizes.push(size);
        }
        (labels, sizes)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn builtins_load() {
        let b = World::builtin("bookstore").unwrap();
        assert_eq!((b.width, b.height), (384, 384));
        assert_eq!(b.name, "bookstore");
        let s = World::builtin("small-house").unwrap();
        assert_eq!((s.width, s.height), (500, 500));
        assert!(b.free_cells() > 10_000 && s.free_cells() > 10_000);
        let e = World::builtin("moon").unwrap_err().to_string();
        assert!(e.contains("bookstore"), "{e}");
        // The paper's start pose is free.
        assert!(b.is_free_disc(0.5, 1.7, 0.105));
        assert!(!b.is_free_disc(-20.0, 0.0, 0.105));
    }

    #[test]
    fn disc_vs_squares() {
        // One solid cell at (5, 5) of a 10×10 grid of 1 m cells.
        let mut occ = vec![false; 100];
        occ[5 * 10 + 5] = true;
        let w = World::from_grid("t", 10, 10, 1.0, 0.0, 0.0, occ);
        assert!(w.is_free_disc(4.5, 5.5, 0.5)); // exactly touching: free
        assert!(!w.is_free_disc(4.51, 5.5, 0.5));
        // Diagonal to the corner (5, 5): distance √(0.3²+0.3²) ≈ 0.424.
        assert!(w.is_free_disc(4.7, 4.7, 0.42));
        assert!(!w.is_free_disc(4.7, 4.7, 0.43));
        assert!(!w.is_free_disc(5.5, 5.5, 0.0));
        assert!(!w.is_free_disc(0.3, 3.0, 0.31)); // the grid edge is solid
        assert!(!w.is_free_disc(f64::NAN, 3.0, 0.1));
        assert!(!w.is_free_disc(1e300, 3.0, 0.1));
    }

    #[test]
    fn reachable_flood_fill() {
        // A wall column at cx = 2 splits a 5×3 grid.
        let mut occ = vec![false; 15];
        for cy in 0..3 {
            occ[cy * 5 + 2] = true;
        }
        let w = World::from_grid("t", 5, 3, 1.0, 0.0, 0.0, occ);
        let r = w.reachable_free(&[(0.5, 0.5)]);
        assert_eq!(r.iter().filter(|&&b| b).count(), 6);
        assert!(!r[3]);
        let r = w.reachable_free(&[(2.5, 0.5)]);
        assert!(r.iter().all(|&b| !b));
        let r = w.reachable_free(&[(0.5, 0.5), (4.5, 2.5)]);
        assert_eq!(r.iter().filter(|&&b| b).count(), 12);
        let (labels, sizes) = w.free_components();
        assert_eq!(sizes, vec![6, 6]);
        assert_eq!(labels[2], u32::MAX);
    }
}
