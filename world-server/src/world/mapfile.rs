//! Map files: ROS map_server YAML and PGM parsing, with every size capped.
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

use std::path::Path;

use super::{WorldError, MAX_CELLS, MAX_YAML_NESTING};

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
pub(super) fn read_capped(
    path: &Path,
    limit: u64,
    of: Option<&Path>,
) -> Result<Vec<u8>, WorldError> {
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
pub(super) fn check_extent(meta: &MapMeta, img: &Pgm, path: &Path) -> Result<(), WorldError> {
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

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::super::*;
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
}
