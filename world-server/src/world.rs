//! The world grid: ROS map_server maps (`.yaml` + `.pgm`), built-in worlds, geometry queries.
//!
//! Cell `(cx, cy)` has `cy = 0` at the bottom (smallest y) — the PGM's last row — and covers
//! `x ∈ [origin_x + cx·r, origin_x + (cx+1)·r)`, `y ∈ [origin_y + cy·r, …)`.
//! Unknown cells (between the free and occupied thresholds) are solid; so is everything
//! outside the grid.
//!
//! Map loading follows ROS map_server: the YAML gives `image` (a regular file, relative to
//! the YAML's folder unless absolute), `resolution` (> 0), `origin: [x, y, yaw]` (yaw must be
//! 0 — a rotated grid is rejected; origin and resolution must leave the grid representable
//! in f64 metres), `negate` (0/1 or bool, default 0), `occupied_thresh` (default
//! 0.65), `free_thresh` (default 0.196) and an optional `mode` (`trinary` or `scale`, which
//! give the same occupied/free/unknown split here; `raw` is rejected). The image is a PGM,
//! binary `P5` (maxval ≤ 65535, two big-endian bytes per pixel above 255) or ASCII `P2`, with
//! `#` comments allowed in the header. A pixel `v` has occupancy `p = (maxval − v)/maxval`
//! (`v/maxval` with `negate`); `p > occupied_thresh` is occupied, `p < free_thresh` free,
//! anything else unknown (solid).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// Names of the worlds compiled into the binary.
pub const BUILTIN_WORLDS: &[&str] = &["bookstore", "small-house"];

const BOOKSTORE_YAML: &str = include_str!("../../worlds/bookstore/map.yaml");
const BOOKSTORE_PGM: &[u8] = include_bytes!("../../worlds/bookstore/map.pgm");
const SMALL_HOUSE_YAML: &str = include_str!("../../worlds/small-house/map.yaml");
const SMALL_HOUSE_PGM: &[u8] = include_bytes!("../../worlds/small-house/map.pgm");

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

/// The parsed map YAML (ROS map_server fields).
#[derive(Debug, Clone, PartialEq)]
pub struct MapMeta {
    pub image: String,
    pub resolution_m: f64,
    pub origin: [f64; 3],
    pub negate: bool,
    pub occupied_thresh: f64,
    pub free_thresh: f64,
}

/// A decoded PGM image: `pixels` row-major, row 0 at the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Pgm {
    pub width: usize,
    pub height: usize,
    pub maxval: u32,
    pub pixels: Vec<u16>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMeta {
    image: String,
    resolution: f64,
    origin: Vec<f64>,
    #[serde(default)]
    negate: Option<serde_yaml::Value>,
    #[serde(default)]
    occupied_thresh: Option<f64>,
    #[serde(default)]
    free_thresh: Option<f64>,
    #[serde(default)]
    mode: Option<String>,
}

/// Parses a map_server YAML document; `path` only names it in errors.
pub fn parse_map_yaml(text: &str, path: &Path) -> Result<MapMeta, WorldError> {
    let err = |reason: String| WorldError::Yaml {
        path: path.to_path_buf(),
        reason,
    };
    // The YAML scanner's time grows with flow nesting depth × length (100 000 unclosed
    // `[` took 48 s); a map needs two levels. Counted on raw bytes, quotes included.
    let mut depth = 0usize;
    for b in text.bytes() {
        match b {
            b'[' | b'{' => depth += 1,
            b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
        if depth > MAX_YAML_NESTING {
            return Err(err(format!(
                "brackets nest deeper than {MAX_YAML_NESTING} levels"
            )));
        }
    }
    let raw: RawMeta = serde_yaml::from_str(text).map_err(|e| err(e.to_string()))?;
    if raw.image.trim().is_empty() {
        return Err(err("`image` is empty".into()));
    }
    if !(raw.resolution.is_finite() && raw.resolution > 0.0) {
        return Err(err(format!(
            "`resolution` must be a positive number, got {}",
            raw.resolution
        )));
    }
    if raw.origin.len() != 3 || raw.origin.iter().any(|v| !v.is_finite()) {
        return Err(err(format!(
            "`origin` must be three finite numbers [x, y, yaw], got {:?}",
            raw.origin
        )));
    }
    if raw.origin[2].abs() > 1e-9 {
        return Err(err(format!(
            "`origin` yaw {} is not supported (only axis-aligned maps, yaw 0)",
            raw.origin[2]
        )));
    }
    let negate = match &raw.negate {
        None => false,
        Some(serde_yaml::Value::Bool(b)) => *b,
        Some(serde_yaml::Value::Number(n)) if n.as_i64() == Some(0) => false,
        Some(serde_yaml::Value::Number(n)) if n.as_i64() == Some(1) => true,
        Some(other) => return Err(err(format!("`negate` must be 0 or 1, got {other:?}"))),
    };
    let occupied_thresh = raw.occupied_thresh.unwrap_or(0.65);
    let free_thresh = raw.free_thresh.unwrap_or(0.196);
    for (name, v) in [
        ("occupied_thresh", occupied_thresh),
        ("free_thresh", free_thresh),
    ] {
        if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
            return Err(err(format!("`{name}` must be in [0, 1], got {v}")));
        }
    }
    if free_thresh > occupied_thresh {
        return Err(err(format!(
            "`free_thresh` {free_thresh} is above `occupied_thresh` {occupied_thresh}"
        )));
    }
    match raw.mode.as_deref() {
        None | Some("trinary") | Some("scale") => {}
        Some(m) => {
            return Err(err(format!(
                "`mode: {m}` is not supported (trinary or scale)"
            )))
        }
    }
    Ok(MapMeta {
        image: raw.image,
        resolution_m: raw.resolution,
        origin: [raw.origin[0], raw.origin[1], raw.origin[2]],
        negate,
        occupied_thresh,
        free_thresh,
    })
}

/// Skips whitespace and `#` comments of a PGM, then reads one token.
fn pgm_token<'a>(bytes: &'a [u8], pos: &mut usize) -> Option<&'a [u8]> {
    loop {
        while *pos < bytes.len() && bytes[*pos].is_ascii_whitespace() {
            *pos += 1;
        }
        if *pos < bytes.len() && bytes[*pos] == b'#' {
            while *pos < bytes.len() && bytes[*pos] != b'\n' && bytes[*pos] != b'\r' {
                *pos += 1;
            }
            continue;
        }
        break;
    }
    let start = *pos;
    while *pos < bytes.len() && !bytes[*pos].is_ascii_whitespace() && bytes[*pos] != b'#' {
        *pos += 1;
    }
    (*pos > start).then(|| &bytes[start..*pos])
}

/// A decimal PGM number of at most 12 digits.
fn pgm_number(t: Option<&[u8]>) -> Option<u64> {
    let t = t?;
    if t.len() > 12 || !t.iter().all(u8::is_ascii_digit) {
        return None;
    }
    std::str::from_utf8(t).ok()?.parse().ok()
}

/// A PGM header: raster encoding and size.
struct PgmHeader {
    binary: bool,
    width: usize,
    height: usize,
    maxval: u64,
}

fn pgm_header_error(path: &Path, reason: String) -> WorldError {
    WorldError::PgmHeader {
        path: path.to_path_buf(),
        reason,
    }
}

/// Reads magic, width, height and maxval, leaving `pos` just after maxval.
fn parse_pgm_header(bytes: &[u8], pos: &mut usize, path: &Path) -> Result<PgmHeader, WorldError> {
    let header = |reason: String| pgm_header_error(path, reason);
    let binary = match pgm_token(bytes, pos) {
        Some(b"P5") => true,
        Some(b"P2") => false,
        Some(m) => {
            return Err(header(format!(
                "magic {:?} is not P5 or P2 (greyscale PGM)",
                String::from_utf8_lossy(m)
            )))
        }
        None => return Err(header("empty file".into())),
    };
    let mut dims = [0u64; 3];
    for (i, name) in ["width", "height", "maxval"].iter().enumerate() {
        dims[i] = pgm_number(pgm_token(bytes, pos))
            .ok_or_else(|| header(format!("missing or non-numeric {name}")))?;
    }
    let [w, h, maxval] = dims;
    if w == 0 || h == 0 {
        return Err(header(format!("empty image {w}×{h}")));
    }
    if w.saturating_mul(h) > MAX_CELLS as u64 {
        return Err(header(format!(
            "image {w}×{h} is over the limit of {MAX_CELLS} cells"
        )));
    }
    if maxval == 0 || maxval > 65535 {
        return Err(header(format!("maxval {maxval} is not in 1..=65535")));
    }
    Ok(PgmHeader {
        binary,
        width: w as usize,
        height: h as usize,
        maxval,
    })
}

/// The binary (P5) raster after the header: bytes, or big-endian pairs above maxval 255.
fn read_pgm_binary(
    bytes: &[u8],
    pos: usize,
    h: &PgmHeader,
    path: &Path,
) -> Result<Vec<u16>, WorldError> {
    let expected = h.width * h.height;
    let truncated = |found: usize| WorldError::PgmTruncated {
        path: path.to_path_buf(),
        expected,
        found,
    };
    // Exactly one whitespace byte separates the header from the raster.
    if pos >= bytes.len() || !bytes[pos].is_ascii_whitespace() {
        return Err(truncated(0));
    }
    let data = &bytes[pos + 1..];
    if h.maxval <= 255 {
        if data.len() < expected {
            return Err(truncated(data.len()));
        }
        Ok(data[..expected].iter().map(|&b| b as u16).collect())
    } else {
        if data.len() < 2 * expected {
            return Err(truncated(data.len() / 2));
        }
        Ok(data[..2 * expected]
            .chunks_exact(2)
            .map(|c| u16::from_be_bytes([c[0], c[1]]))
            .collect())
    }
}

/// The ASCII (P2) raster after the header: one number per pixel, each at most maxval.
fn read_pgm_ascii(
    bytes: &[u8],
    mut pos: usize,
    h: &PgmHeader,
    path: &Path,
) -> Result<Vec<u16>, WorldError> {
    let expected = h.width * h.height;
    // Reserve only what the data can hold (a pixel takes at least two bytes), so a header
    // claiming a huge image over a few bytes allocates nothing large.
    let mut pixels = Vec::with_capacity(expected.min(bytes.len().saturating_sub(pos) / 2 + 1));
    while pixels.len() < expected {
        let Some(t) = pgm_token(bytes, &mut pos) else {
            return Err(WorldError::PgmTruncated {
                path: path.to_path_buf(),
                expected,
                found: pixels.len(),
            });
        };
        let v = pgm_number(Some(t)).ok_or_else(|| {
            pgm_header_error(
                path,
                format!(
                    "pixel {} is not a number: {:?}",
                    pixels.len(),
                    String::from_utf8_lossy(t)
                ),
            )
        })?;
        if v > h.maxval {
            return Err(pgm_header_error(
                path,
                format!(
                    "pixel {} value {v} exceeds maxval {}",
                    pixels.len(),
                    h.maxval
                ),
            ));
        }
        pixels.push(v as u16);
    }
    Ok(pixels)
}

/// Decodes a PGM (`P5` binary or `P2` ASCII); `path` only names it in errors.
pub fn parse_pgm(bytes: &[u8], path: &Path) -> Result<Pgm, WorldError> {
    let mut pos = 0usize;
    let h = parse_pgm_header(bytes, &mut pos, path)?;
    let pixels = if h.binary {
        read_pgm_binary(bytes, pos, &h, path)?
    } else {
        read_pgm_ascii(bytes, pos, &h, path)?
    };
    let maxval = h.maxval;
    for (i, &p) in pixels.iter().enumerate() {
        if p as u64 > maxval {
            return Err(pgm_header_error(
                path,
                format!("pixel {i} value {p} exceeds maxval {maxval}"),
            ));
        }
    }
    Ok(Pgm {
        width: h.width,
        height: h.height,
        maxval: maxval as u32,
        pixels,
    })
}

/// Reads a regular file of at most `limit` bytes (a FIFO, a device such as `/dev/zero`,
/// or a directory is refused before it is opened); `of` names the YAML an image belongs to.
fn read_capped(path: &Path, limit: u64, of: Option<&Path>) -> Result<Vec<u8>, WorldError> {
    use std::io::Read;
    let io = |reason: String| WorldError::Io {
        path: path.to_path_buf(),
        reason: match of {
            Some(y) => format!("{reason} (image of {})", y.display()),
            None => reason,
        },
    };
    let meta = std::fs::metadata(path).map_err(|e| io(e.to_string()))?;
    if !meta.is_file() {
        return Err(io("not a regular file".into()));
    }
    let too_large = || WorldError::TooLarge {
        path: path.to_path_buf(),
        limit,
    };
    if meta.len() > limit {
        return Err(too_large());
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    std::fs::File::open(path)
        .and_then(|f| f.take(limit + 1).read_to_end(&mut bytes))
        .map_err(|e| io(e.to_string()))?;
    if bytes.len() as u64 > limit {
        return Err(too_large());
    }
    Ok(bytes)
}

/// The grid must be representable in metres: its far edges finite, and every cell wider
/// than 1024 ulps at the grid's magnitude (so cells stay distinct points), which turns away
/// absurd origins (±1e300) and resolutions (1e308) that would yield an empty or infinite
/// world.
fn check_extent(meta: &MapMeta, img: &Pgm, path: &Path) -> Result<(), WorldError> {
    let r = meta.resolution_m;
    for (axis, origin, cells) in [
        ("x", meta.origin[0], img.width),
        ("y", meta.origin[1], img.height),
    ] {
        let end = origin + cells as f64 * r;
        let magnitude = origin.abs().max(end.abs());
        if !end.is_finite() || r <= magnitude * f64::EPSILON * 1024.0 {
            return Err(WorldError::Yaml {
                path: path.to_path_buf(),
                reason: format!(
                    "the grid is not representable: origin {axis} {origin} m with {cells} cells of \
                     {r} m; use an origin nearer 0 or a sensible resolution"
                ),
            });
        }
    }
    Ok(())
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
    use std::io::Write;

    fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
        let p = dir.join(name);
        let mut f = std::fs::File::create(&p).unwrap();
        f.write_all(bytes).unwrap();
        p
    }

    const YAML: &str = "image: m.pgm\nresolution: 0.5\norigin: [-1.0, -2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

    /// 3 wide × 2 high; top row: 0 254 205, bottom row: 254 254 0.
    fn p5() -> Vec<u8> {
        let mut v = b"P5\n# a comment\n3 2\n# another\n255\n".to_vec();
        v.extend_from_slice(&[0, 254, 205, 254, 254, 0]);
        v
    }

    #[test]
    fn p5_and_p2_parse_identically_and_flip() {
        let dir = tempfile::tempdir().unwrap();
        let y = write(dir.path(), "a.yaml", YAML.as_bytes());
        write(dir.path(), "m.pgm", &p5());
        let a = World::load_yaml(&y).unwrap();
        write(
            dir.path(),
            "m.pgm",
            b"P2\n3 2 # dims\n255\n0 254 205\n254 254 0\n",
        );
        let b = World::load_yaml(&y).unwrap();
        assert_eq!(a.occupied, b.occupied);
        assert_eq!((a.width, a.height), (3, 2));
        assert_eq!(a.name, "a");
        // cy = 0 is the bottom row (the PGM's last row).
        assert_eq!(a.occupied, vec![false, false, true, true, false, true]);
        assert_eq!(a.cell_of(-0.9, -1.9), (0, 0));
        assert_eq!(a.bounds(), (-1.0, -2.0, 0.5, -1.0));
    }

    #[test]
    fn negate_inverts() {
        let dir = tempfile::tempdir().unwrap();
        let y = write(
            dir.path(),
            "a.yaml",
            YAML.replace("negate: 0", "negate: 1").as_bytes(),
        );
        write(dir.path(), "m.pgm", &p5());
        let w = World::load_yaml(&y).unwrap();
        // 0 → free, 254 → occupied, 205 → p = 0.80 → occupied.
        assert_eq!(w.occupied, vec![true, true, false, false, true, true]);
    }

    #[test]
    fn sixteen_bit_p5() {
        let dir = tempfile::tempdir().unwrap();
        let y = write(dir.path(), "a.yaml", YAML.as_bytes());
        let mut v = b"P5 2 1 65535\n".to_vec();
        v.extend_from_slice(&[0, 0, 0xff, 0xfe]);
        write(dir.path(), "m.pgm", &v);
        let w = World::load_yaml(&y).unwrap();
        assert_eq!(w.occupied, vec![true, false]);
    }

    fn err_of(yaml: &str, pgm: Option<&[u8]>) -> (String, PathBuf, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let y = write(dir.path(), "bad.yaml", yaml.as_bytes());
        let img = dir.path().join("m.pgm");
        if let Some(p) = pgm {
            write(dir.path(), "m.pgm", p);
        }
        let e = World::load_yaml(&y).unwrap_err().to_string();
        (e, y, img)
    }

    #[test]
    fn errors_name_the_file() {
        // Missing YAML file.
        let e = World::load_yaml(Path::new("/nonexistent/x.yaml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/x.yaml"), "{e}");
        // Missing image.
        let (e, _, img) = err_of(YAML, None);
        assert!(e.contains(&img.display().to_string()), "{e}");
        // Bad YAML: missing field, wrong type, bad resolution, not YAML at all.
        for bad in [
            YAML.replace("resolution: 0.5\n", ""),
            YAML.replace("resolution: 0.5", "resolution: fine"),
            YAML.replace("resolution: 0.5", "resolution: -0.5"),
            YAML.replace("resolution: 0.5", "resolution: 0"),
            YAML.replace("[-1.0, -2.0, 0.0]", "[1.0]"),
            "::: not yaml [".to_string(),
            String::new(),
        ] {
            let (e, y, _) = err_of(&bad, Some(&p5()));
            assert!(e.contains(&y.display().to_string()), "{e}");
            assert!(e.contains("invalid"), "{e}");
        }
        // Bad PGM headers.
        for bad in [
            b"P6\n3 2\n255\n".to_vec(),
            b"P5\n3\n".to_vec(),
            b"P5\nx 2 255\n".to_vec(),
            b"P5\n3 2 0\n".to_vec(),
            b"P5\n0 2 255\n".to_vec(),
            b"".to_vec(),
            b"P2\n2 1 255\n0 256\n".to_vec(),
        ] {
            let (e, _, img) = err_of(YAML, Some(&bad));
            assert!(e.contains(&img.display().to_string()), "{e}");
            assert!(e.contains("bad header"), "{e}");
        }
        // Truncated pixels.
        for bad in [
            b"P5\n3 2\n255\n\x00\x00".to_vec(),
            b"P5\n3 2\n255".to_vec(),
            b"P2\n3 2\n255\n0 0 0 0".to_vec(),
        ] {
            let (e, _, img) = err_of(YAML, Some(&bad));
            assert!(e.contains(&img.display().to_string()), "{e}");
            assert!(e.contains("truncated"), "{e}");
        }
    }

    /// Issue 14 fuzzing: a header claiming 16384×16384 over a few bytes of data reserved
    /// 512 MiB before finding the data short (found by `seal-fuzz`'s allocation budget,
    /// which keeps guarding it); an image or YAML path naming `/dev/zero` read until memory
    /// ran out, and one naming a FIFO blocked the loader forever.
    #[test]
    fn hostile_sizes_and_special_files_are_refused() {
        for bad in [
            b"P5\n16384 16384\n255\n\x00\x00".to_vec(),
            b"P2\n16384 16384\n255\n0 0 0".to_vec(),
        ] {
            let e = parse_pgm(&bad, Path::new("x.pgm")).unwrap_err();
            assert!(matches!(e, WorldError::PgmTruncated { .. }), "{e}");
        }
        let e = parse_pgm(b"P5 16385 16384 255\n", Path::new("x.pgm")).unwrap_err();
        assert!(e.to_string().contains(&MAX_CELLS.to_string()), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        for image in ["/dev/zero", "fifo", "."] {
            let y = write(
                dir.path(),
                "a.yaml",
                YAML.replace("m.pgm", image).as_bytes(),
            );
            let e = World::load_yaml(&y).unwrap_err().to_string();
            assert!(e.contains("not a regular file"), "{image}: {e}");
        }
        for yaml in [Path::new("/dev/zero"), fifo.as_path(), dir.path()] {
            let e = World::load_yaml(yaml).unwrap_err().to_string();
            assert!(e.contains("not a regular file"), "{}: {e}", yaml.display());
        }
        let big = dir.path().join("big.yaml");
        std::fs::write(&big, vec![b'#'; MAX_YAML_BYTES as usize + 1]).unwrap();
        let e = World::load_yaml(&big).unwrap_err();
        assert!(matches!(e, WorldError::TooLarge { .. }), "{e}");
    }

    /// Issue 14 fuzzing (`seal-fuzz` map-yaml, its slowest cases): deeply nested flow
    /// collections made the YAML scanner quadratic — 100 000 unclosed `[` (100 KB) took
    /// 48 s to refuse.
    #[test]
    fn deep_flow_nesting_is_refused_before_parsing() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "m.pgm", &p5());
        for deep in ["[".repeat(100_000), "{a: ".repeat(20_000), "[".repeat(33)] {
            let y = write(
                dir.path(),
                "a.yaml",
                format!("{YAML}extra: {deep}\n").as_bytes(),
            );
            let e = World::load_yaml(&y).unwrap_err().to_string();
            assert!(e.contains("nest deeper than 32"), "{e}");
        }
        // Brackets that nest as deep as allowed reach the parser (and its own errors).
        let ok = format!("{}{}", "[".repeat(32), "]".repeat(32));
        let y = write(
            dir.path(),
            "a.yaml",
            format!("{YAML}extra: {ok}\n").as_bytes(),
        );
        let e = World::load_yaml(&y).unwrap_err().to_string();
        assert!(e.contains("unknown field `extra`"), "{e}");
    }

    /// Issue 14 fuzzing (`seal-fuzz` map-yaml): absurd but finite origins and resolutions
    /// loaded as worlds with empty or infinite bounds.
    #[test]
    fn absurd_extents_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "m.pgm", &p5());
        for (res, origin) in [
            ("0.05", "[1e300, 0.0, 0.0]"),
            ("0.05", "[0.0, 1e17, 0.0]"),
            ("1e308", "[0.0, 0.0, 0.0]"),
            ("0.5", "[-1e308, -1e308, 0.0]"),
        ] {
            let y = write(
                dir.path(),
                "a.yaml",
                YAML.replace("0.5", res)
                    .replace("[-1.0, -2.0, 0.0]", origin)
                    .as_bytes(),
            );
            let e = World::load_yaml(&y).unwrap_err().to_string();
            assert!(e.contains("not representable"), "{res} {origin}: {e}");
        }
        let y = write(
            dir.path(),
            "a.yaml",
            YAML.replace("[-1.0, -2.0, 0.0]", "[1e6, -1e6, 0.0]")
                .as_bytes(),
        );
        assert!(World::load_yaml(&y).is_ok(), "a far but sane origin loads");
    }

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
