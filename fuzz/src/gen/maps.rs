//! Hostile map files for the world loader (`world_server::world`): PGM images (P5 and
//! P2) rendered from a spec — then with hostile header tokens, claimed sizes far beyond
//! the data, truncated or out-of-range rasters, comments and odd whitespace everywhere,
//! byte mutations — and map YAML documents with missing, duplicated, unknown or
//! wrongly typed fields, NaN/negative/huge numbers, absurd origins, hostile image paths
//! (traversal, missing, a directory, device files, a FIFO) and YAML-level junk.
//!
//! A well-formed image must decode to exactly its pixels; anything the loader accepts
//! must be a usable grid ([`oracle::world_violation`]).

use std::path::{Path, PathBuf};

use rand::Rng;
use world_server::world::{self, Pgm, World};

use super::wire::mutate_bytes;
use super::{pick, Outcome};
use crate::oracle;

/// One PGM case in this many also goes through `World::load_yaml` from files.
pub const LOAD_EVERY: u64 = 8;

struct PgmSpec {
    binary: bool,
    width: usize,
    height: usize,
    maxval: u32,
    pixels: Vec<u16>,
}

fn spec(rng: &mut impl Rng) -> PgmSpec {
    let width = rng.gen_range(1..=40);
    let height = rng.gen_range(1..=40);
    let maxval = pick(rng, &[1u32, 15, 255, 255, 255, 256, 1000, 65535]);
    let pixels = (0..width * height)
        .map(|_| match rng.gen_range(0..4) {
            0 => 0,
            1 => maxval as u16,
            _ => rng.gen_range(0..=maxval) as u16,
        })
        .collect();
    PgmSpec {
        binary: rng.gen_bool(0.6),
        width,
        height,
        maxval,
        pixels,
    }
}

fn separator(rng: &mut impl Rng, comments: bool) -> Vec<u8> {
    let mut s: Vec<u8> = pick(
        rng,
        &[&b" "[..], b"\n", b"\t", b"\r\n", b"  ", b"\x0c", b"\r"],
    )
    .to_vec();
    if comments && rng.gen_bool(0.3) {
        s.push(b'#');
        let n = rng.gen_range(0..40);
        s.extend((0..n).map(|_| {
            let c: u8 = rng.gen_range(0x20..0x7f);
            c
        }));
        s.push(pick(rng, b"\n\r"));
        if rng.gen_bool(0.3) {
            s.push(b' ');
        }
    }
    s
}

/// The header tokens and raster of a spec, before rendering.
struct Parts {
    tokens: [Vec<u8>; 4],
    raster: Vec<Vec<u8>>,
}

fn parts(s: &PgmSpec) -> Parts {
    let magic = if s.binary {
        b"P5".to_vec()
    } else {
        b"P2".to_vec()
    };
    let raster = if s.binary {
        let mut r = Vec::new();
        for &p in &s.pixels {
            if s.maxval <= 255 {
                r.push(p as u8);
            } else {
                r.extend_from_slice(&p.to_be_bytes());
            }
        }
        vec![r]
    } else {
        s.pixels
            .iter()
            .map(|p| p.to_string().into_bytes())
            .collect()
    };
    Parts {
        tokens: [
            magic,
            s.width.to_string().into_bytes(),
            s.height.to_string().into_bytes(),
            s.maxval.to_string().into_bytes(),
        ],
        raster,
    }
}

fn render(rng: &mut impl Rng, binary: bool, p: &Parts, comments: bool) -> Vec<u8> {
    let mut out = Vec::new();
    for (i, t) in p.tokens.iter().enumerate() {
        if i > 0 {
            out.extend(separator(rng, comments));
        }
        out.extend_from_slice(t);
    }
    if binary {
        // Exactly one whitespace byte before the raster.
        out.push(pick(rng, b"\n \t\r"));
        if let Some(r) = p.raster.first() {
            out.extend_from_slice(r);
        }
    } else {
        for t in &p.raster {
            out.extend(separator(rng, comments));
            out.extend_from_slice(t);
        }
        if rng.gen_bool(0.5) {
            out.push(b'\n');
        }
    }
    out
}

const HOSTILE_MAGIC: &[&[u8]] = &[
    b"P6", b"P1", b"P3", b"P4", b"P7", b"p5", b"P", b"P55", b"", b"\0P5", b"P5\0", b"\xefP5",
];
const HOSTILE_DIM: &[&[u8]] = &[
    b"0",
    b"-3",
    b"3.5",
    b"0x10",
    b"1e3",
    b"+3",
    b"",
    b"16384",
    b"16385",
    b"65535",
    b"100000",
    b"1048576",
    b"99999999999",
    b"999999999999",
    b"9999999999999",
    b"18446744073709551616",
    b"000000000003",
    b"\xef\xbc\x94",
];
const HOSTILE_MAXVAL: &[&[u8]] = &[
    b"0",
    b"1",
    b"255",
    b"256",
    b"65535",
    b"65536",
    b"99999",
    b"-1",
    b"4294967296",
    b"",
    b"255.0",
];

/// The claimed sizes that pass the cell cap but have (almost) no data behind them.
const CLAIMED: &[(usize, usize)] = &[(16384, 16384), (1 << 20, 256), (65535, 4096), (1, 1 << 28)];

/// A PGM case: `(bytes, expected pixels when the image is well-formed)`.
fn pgm_case(rng: &mut impl Rng) -> (Vec<u8>, Option<Pgm>) {
    let s = spec(rng);
    let mut p = parts(&s);
    let comments = rng.gen_bool(0.5);
    let exact = Pgm {
        width: s.width,
        height: s.height,
        maxval: s.maxval,
        pixels: s.pixels.clone(),
    };
    match rng.gen_range(0..12) {
        0 | 1 => (render(rng, s.binary, &p, comments), Some(exact)),
        2 => {
            p.tokens[0] = pick(rng, HOSTILE_MAGIC).to_vec();
            (render(rng, s.binary, &p, comments), None)
        }
        3 => {
            let i = rng.gen_range(1..3);
            p.tokens[i] = pick(rng, HOSTILE_DIM).to_vec();
            (render(rng, s.binary, &p, comments), None)
        }
        4 => {
            p.tokens[3] = pick(rng, HOSTILE_MAXVAL).to_vec();
            (render(rng, s.binary, &p, comments), None)
        }
        5 => {
            let (w, h) = pick(rng, CLAIMED);
            p.tokens[1] = w.to_string().into_bytes();
            p.tokens[2] = h.to_string().into_bytes();
            (render(rng, s.binary, &p, comments), None)
        }
        6 => {
            // Truncated raster.
            let mut b = render(rng, s.binary, &p, comments);
            let cut = rng.gen_range(1..=b.len().min(64));
            b.truncate(b.len() - cut);
            (b, None)
        }
        7 => {
            // Trailing data after a complete raster is ignored.
            let mut b = render(rng, s.binary, &p, comments);
            if !s.binary {
                b.push(b' ');
            }
            let n = rng.gen_range(1..64);
            b.extend((0..n).map(|_| rng.gen::<u8>()));
            (b, Some(exact))
        }
        8 => {
            // A pixel above maxval (impossible at the type's top, where it stays valid).
            let i = rng.gen_range(0..s.pixels.len());
            let top = if s.binary && s.maxval <= 255 {
                255
            } else {
                65535
            };
            if !s.binary {
                let bad = pick(
                    rng,
                    &[&b"65536"[..], b"-1", b"x", b"1.5", b"99999999999999"],
                );
                p.raster[i] = bad.to_vec();
                if s.maxval < 65535 && rng.gen_bool(0.5) {
                    p.raster[i] = (s.maxval + 1).to_string().into_bytes();
                }
                (render(rng, s.binary, &p, comments), None)
            } else if s.maxval < top {
                let v = s.maxval + 1;
                if s.maxval <= 255 {
                    p.raster[0][i] = v as u8;
                } else {
                    p.raster[0][2 * i..2 * i + 2].copy_from_slice(&(v as u16).to_be_bytes());
                }
                (render(rng, s.binary, &p, comments), None)
            } else {
                let mut e = exact;
                e.pixels[i] = top as u16;
                if s.maxval <= 255 {
                    p.raster[0][i] = top as u8;
                } else {
                    p.raster[0][2 * i..2 * i + 2].copy_from_slice(&(top as u16).to_be_bytes());
                }
                (render(rng, s.binary, &p, comments), Some(e))
            }
        }
        9 => {
            // Header only, or nothing.
            let mut b = render(rng, s.binary, &p, comments);
            let cut = rng.gen_range(0..b.len().min(20));
            b.truncate(cut);
            (b, None)
        }
        _ => {
            let mut b = render(rng, s.binary, &p, comments);
            mutate_bytes(rng, &mut b);
            (b, None)
        }
    }
}

/// Largest allocation a PGM parse may make: its pixels (at most two bytes a pixel, and a
/// pixel takes at least one byte of input) and some slack.
fn pgm_budget(input_len: usize) -> usize {
    (1 << 20) + 4 * input_len
}

/// A fixture directory for the file-based loads: a valid image, a text file, a
/// subdirectory and a FIFO.
pub struct MapDir {
    pub dir: PathBuf,
}

pub const GOOD_PGM: &[u8] = b"P5\n4 3\n255\n\x00\xfe\xfe\x00\xfe\xfe\xfe\xfe\x00\xfe\x00\xfe";

impl MapDir {
    pub fn new(dir: &Path) -> std::io::Result<MapDir> {
        let dir = dir.join("maps");
        std::fs::create_dir_all(dir.join("sub"))?;
        std::fs::write(dir.join("m.pgm"), GOOD_PGM)?;
        std::fs::write(dir.join("text.pgm"), b"hello, not an image\n")?;
        let fifo = dir.join("fifo");
        if !fifo.exists() {
            let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes().to_vec())
                .map_err(std::io::Error::other)?;
            // SAFETY: `c` is a valid NUL-terminated path; mkfifo only reads it.
            if unsafe { libc::mkfifo(c.as_ptr(), 0o600) } != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
        Ok(MapDir { dir })
    }
}

/// A PGM case: parsed in memory; one in [`LOAD_EVERY`] also loaded from files.
pub fn map_pgm(rng: &mut impl Rng, dir: &MapDir, case: u64) -> (Outcome, usize) {
    let (bytes, exact) = pgm_case(rng);
    let budget = pgm_budget(bytes.len());
    let parsed = world::parse_pgm(&bytes, Path::new("fuzz.pgm"));
    let outcome = match (&parsed, &exact) {
        (Ok(p), _) if oracle::pgm_violation(p).is_some() => Outcome::violated(
            "ok",
            format!(
                "accepted a broken image: {}",
                oracle::pgm_violation(p).unwrap_or("")
            ),
        ),
        (Ok(p), Some(e)) if p != e => Outcome::violated("ok", "decoded other pixels than encoded"),
        (Ok(_), _) => Outcome::at("ok"),
        (Err(e), Some(_)) => {
            Outcome::violated("error", format!("refused a well-formed image: {e}"))
        }
        (Err(e), None) => Outcome::at(pgm_stage(e)),
    };
    if outcome.violation.is_some()
        || !(case / super::Generator::ALL.len() as u64).is_multiple_of(LOAD_EVERY)
    {
        return (outcome, budget);
    }
    // The same image through the whole loader.
    let img = dir.dir.join("case.pgm");
    let yaml = dir.dir.join("case.yaml");
    let text = "image: case.pgm\nresolution: 0.05\norigin: [-1.0, -2.0, 0.0]\n";
    if std::fs::write(&img, &bytes)
        .and_then(|_| std::fs::write(&yaml, text))
        .is_err()
    {
        return (Outcome::violated("io", "cannot write the fixture"), budget);
    }
    let loaded = World::load_yaml(&yaml);
    let outcome = match (&loaded, &parsed) {
        (Ok(w), Ok(_)) => match oracle::world_violation(w) {
            Some(v) => Outcome::violated("loaded", format!("accepted a broken world: {v}")),
            None => Outcome::at("loaded"),
        },
        (Err(_), Err(_)) => outcome,
        (Ok(_), Err(_)) => Outcome::violated("loaded", "loader accepted what parse_pgm refused"),
        (Err(e), Ok(_)) => Outcome::violated("error", format!("loader refused a good image: {e}")),
    };
    (outcome, budget + 2 * bytes.len() + (1 << 20))
}

fn pgm_stage(e: &world::WorldError) -> &'static str {
    match e {
        world::WorldError::PgmHeader { .. } => "pgm-header",
        world::WorldError::PgmTruncated { .. } => "pgm-truncated",
        world::WorldError::Yaml { .. } => "yaml",
        world::WorldError::Io { .. } => "io",
        _ => "other-error",
    }
}

/// A YAML field's hostile values.
fn hostile_value(rng: &mut impl Rng, key: &str) -> String {
    let common: &[&str] = &[
        "",
        "null",
        "~",
        "true",
        "[]",
        "{}",
        "\"x\"",
        "[1, [2]]",
        "!!binary aGk=",
    ];
    let specific: &[&str] = match key {
        "resolution" => &[
            "0",
            "-0.05",
            "-0.0",
            ".nan",
            ".inf",
            "-.inf",
            "1e-320",
            "5e-324",
            "1e308",
            "1e999",
            "\"0.05\"",
            "[0.05]",
            "0x10",
            "1_000",
            "0o7",
            "5",
            "!!float 0.05",
            "!!str 0.05",
            "0.05 # c",
            "18446744073709551616",
            "1e-300",
        ],
        "origin" => &[
            "[0, 0]",
            "[0, 0, 0, 0]",
            "[.nan, 0, 0]",
            "[1e308, 1e308, 0]",
            "[-1e308, 0, 0]",
            "[1e300, -1e300, 0]",
            "[0, 0, 1e-10]",
            "[0, 0, 3.14]",
            "[\"a\", 0, 0]",
            "0",
            "[[0], 0, 0]",
            "[0, 0, -0.0]",
            "[9007199254740993, 0, 0]",
            "[1e15, 1e15, 0]",
            "[.inf, 0, 0]",
            "{x: 0, y: 0, yaw: 0}",
            "[0, 0, .nan]",
            "[1e17, 1e17, 0]",
        ],
        "negate" => &[
            "0", "1", "2", "-1", "true", "false", "yes", "1.0", "0.0", "\"0\"", "[0]",
        ],
        "occupied_thresh" | "free_thresh" => &[
            "0.65", "0.196", "1", "0", "1.5", "-0.1", ".nan", ".inf", "\"0.5\"", "1e-300", "0.9",
            "0.1", "-0.0",
        ],
        "mode" => &["trinary", "scale", "raw", "Trinary", "[trinary]", "\"\""],
        _ => &[
            "missing.pgm",
            "../m.pgm",
            "../../../../../../../../etc/passwd",
            "/etc/hostname",
            ".",
            "sub",
            "sub/",
            "/dev/null",
            "/dev/zero",
            "/dev/urandom",
            "fifo",
            "text.pgm",
            "\"m.pgm\\0x\"",
            "\"\"",
            "\" \"",
            "m.pgm/",
            "./././m.pgm",
            "sub/../m.pgm",
        ],
    };
    if rng.gen_bool(0.15) {
        pick(rng, common).to_string()
    } else {
        pick(rng, specific).to_string()
    }
}

const KEYS: [&str; 7] = [
    "image",
    "resolution",
    "origin",
    "negate",
    "occupied_thresh",
    "free_thresh",
    "mode",
];

fn good_value(key: &str) -> &'static str {
    match key {
        "image" => "m.pgm",
        "resolution" => "0.05",
        "origin" => "[-1.0, -2.0, 0.0]",
        "negate" => "0",
        "occupied_thresh" => "0.65",
        "free_thresh" => "0.196",
        _ => "trinary",
    }
}

/// A YAML document (and whether it is the valid one).
fn yaml_doc(rng: &mut impl Rng) -> (Vec<u8>, bool) {
    let mut fields: Vec<(String, String)> = KEYS
        .iter()
        .filter(|k| matches!(**k, "image" | "resolution" | "origin") || rng.gen_bool(0.6))
        .map(|k| (k.to_string(), good_value(k).to_string()))
        .collect();
    let mut valid = true;
    let edits = pick(rng, &[0, 1, 1, 1, 2, 3]);
    for _ in 0..edits {
        valid = false;
        let i = rng.gen_range(0..fields.len().max(1));
        match rng.gen_range(0..8) {
            0 if !fields.is_empty() => {
                fields.remove(i);
            }
            1 if !fields.is_empty() => {
                let f = fields[i].clone();
                fields.push(f);
            }
            2 => fields.push((
                pick(rng, &["extra", "Resolution", "image ", "origin\t"]).into(),
                "1".into(),
            )),
            _ if !fields.is_empty() => {
                let v = hostile_value(rng, &fields[i].0);
                fields[i].1 = v;
            }
            _ => {}
        }
    }
    let mut doc: Vec<u8> = match rng.gen_range(0..6) {
        0 => format!(
            "{{{}}}",
            fields
                .iter()
                .map(|(k, v)| format!("{k}: {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
        .into_bytes(),
        _ => fields
            .iter()
            .map(|(k, v)| format!("{k}: {v}\n"))
            .collect::<String>()
            .into_bytes(),
    };
    if rng.gen_range(0..4) == 0 {
        valid = false;
        match rng.gen_range(0..12) {
            0 => doc.splice(0..0, b"%YAML 1.2\n---\n".iter().copied()).for_each(drop),
            1 => doc.extend_from_slice(b"---\nimage: other.pgm\n"),
            2 => doc.splice(0..0, b"\xef\xbb\xbf".iter().copied()).for_each(drop),
            3 => doc.extend_from_slice(b"\xff\xfe\x00bad utf-8\n"),
            4 => doc.extend_from_slice(b"extra: &a [x, x, x, x, x, x, x, x]\nmore: &b [*a, *a, *a, *a, *a, *a, *a, *a]\nlots: [*b, *b, *b, *b, *b, *b, *b, *b]\n"),
            5 => {
                let depth = pick(rng, &[16usize, 32, 33, 200, 100_000]);
                doc.extend_from_slice(b"extra: ");
                doc.extend(std::iter::repeat_n(b'[', depth));
                doc.extend(std::iter::repeat_n(b']', depth));
                doc.push(b'\n');
            }
            6 => {
                let n = pick(rng, &[1000usize, 100_000]);
                doc.extend_from_slice(b"image: ");
                doc.extend(std::iter::repeat_n(b'a', n));
                doc.push(b'\n');
            }
            7 => doc.extend_from_slice(b"\tresolution: 0.05\n"),
            8 => doc.extend_from_slice(b"resolution: &r 0.05\nfree_thresh: *r\n"),
            9 => doc.extend_from_slice(b"origin: *undefined\n"),
            10 => doc.insert(rng.gen_range(0..=doc.len()), 0),
            _ => mutate_bytes(rng, &mut doc),
        }
    }
    (doc, valid)
}

/// Where the YAML itself is (a hostile path now and then).
fn yaml_path(rng: &mut impl Rng, dir: &MapDir) -> (PathBuf, bool) {
    match rng.gen_range(0..40) {
        0 => (dir.dir.join("sub"), true),
        1 => (dir.dir.join("does-not-exist.yaml"), true),
        2 => (PathBuf::from("/dev/null"), true),
        3 => (PathBuf::from("/dev/zero"), true),
        4 => (dir.dir.join("fifo"), true),
        _ => (dir.dir.join("case.yaml"), false),
    }
}

/// A map YAML case through `World::load_yaml`.
pub fn map_yaml(rng: &mut impl Rng, dir: &MapDir) -> Outcome {
    let (doc, valid) = yaml_doc(rng);
    let (path, special) = yaml_path(rng, dir);
    if !special && std::fs::write(&path, &doc).is_err() {
        return Outcome::violated("io", "cannot write the fixture");
    }
    match World::load_yaml(&path) {
        Ok(w) => {
            if special {
                return Outcome::violated("loaded", format!("loaded {}", path.display()));
            }
            match oracle::world_violation(&w) {
                Some(v) => Outcome::violated("loaded", format!("accepted a broken world: {v}")),
                None if valid && (w.width, w.height, w.resolution_m) != (4, 3, 0.05) => {
                    Outcome::violated("loaded", "the valid map loaded wrong")
                }
                None => Outcome::at("loaded"),
            }
        }
        Err(e) if valid && !special => {
            Outcome::violated("error", format!("refused the valid map: {e}"))
        }
        Err(e) => Outcome::at(match &e {
            world::WorldError::Yaml { .. } => "yaml",
            world::WorldError::Io { .. } => "io",
            _ => pgm_stage(&e),
        }),
    }
}
