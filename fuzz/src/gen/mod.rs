//! The generators: one per input family, each a pure function of (seed, case index), so
//! any case replays on its own (`--from <case> --cases 1`).
//!
//! Case `i` runs generator `ALL[i mod ALL.len()]`; every generator gets the same share.

pub mod body;
pub mod files;
pub mod maps;
pub mod wire;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One input family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Generator {
    /// Realistic valid bodies: must decode to exactly what was encoded.
    ValidBody,
    /// Valid frame, hostile tiles: coordinates, versions, encodings, lengths, counts.
    Tiles,
    /// Valid frame, hostile trajectories: NaN/∞/huge poses, ticks, counts.
    Trajectory,
    /// Valid frame, hostile frame estimates: ids, transforms, confidences, counts.
    Frames,
    /// Valid frame, hostile resync requests/covers, pose, goal, confidence, and header
    /// sender/epoch/seq/tick.
    Resync,
    /// Header edits on a valid envelope: magic, version, flags, length, CRC, truncation.
    Header,
    /// Byte mutations of the compressed body, length and CRC recomputed.
    BodyBytes,
    /// Byte and varint mutations of the bincode body, recompressed into a valid zstd frame.
    BincodeBytes,
    /// zstd frame tricks: split/concatenated frames, skippable frames, bombs, non-zstd.
    ZstdFrames,
    /// `ipc_types::tilefile` files, structured and mutated.
    TileFile,
    /// `robot_agent::checkpoint` files on disk, structured and mutated; some restored into
    /// an agent.
    Checkpoint,
    /// PGM images (P5/P2) through `parse_pgm`, and some through `World::load_yaml`.
    MapPgm,
    /// Map YAML files (and hostile image paths) through `World::load_yaml`.
    MapYaml,
}

impl Generator {
    pub const ALL: [Generator; 13] = [
        Generator::ValidBody,
        Generator::Tiles,
        Generator::Trajectory,
        Generator::Frames,
        Generator::Resync,
        Generator::Header,
        Generator::BodyBytes,
        Generator::BincodeBytes,
        Generator::ZstdFrames,
        Generator::TileFile,
        Generator::Checkpoint,
        Generator::MapPgm,
        Generator::MapYaml,
    ];

    pub fn of_case(case: u64) -> Generator {
        Self::ALL[(case % Self::ALL.len() as u64) as usize]
    }

    pub fn name(self) -> &'static str {
        match self {
            Generator::ValidBody => "valid-body",
            Generator::Tiles => "tiles",
            Generator::Trajectory => "trajectory",
            Generator::Frames => "frames",
            Generator::Resync => "resync",
            Generator::Header => "header",
            Generator::BodyBytes => "body-bytes",
            Generator::BincodeBytes => "bincode-bytes",
            Generator::ZstdFrames => "zstd-frames",
            Generator::TileFile => "tile-file",
            Generator::Checkpoint => "checkpoint",
            Generator::MapPgm => "map-pgm",
            Generator::MapYaml => "map-yaml",
        }
    }

    pub fn from_name(name: &str) -> Option<Generator> {
        Self::ALL.iter().copied().find(|g| g.name() == name)
    }

    /// Whether the generator makes share envelopes (which may go on to the agent lane).
    pub fn is_envelope(self) -> bool {
        !matches!(
            self,
            Generator::TileFile | Generator::Checkpoint | Generator::MapPgm | Generator::MapYaml
        )
    }
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The random stream of one case.
pub fn case_rng(seed: u64, case: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(splitmix(seed ^ splitmix(case)))
}

/// What a generator knows about the receiving agent, so that its envelopes can be
/// plausible enough to get past the inbox (the tick they are due, team ids).
#[derive(Debug, Clone, Copy)]
pub struct Ctx {
    /// The agent lane's current tick (envelopes stamped before it are consumed next step).
    pub tick: u64,
    /// Receiver id and team size of the lane agent.
    pub me: u32,
    pub robots: u32,
    /// The tick from which the teammates are in their second incarnation (epoch 2).
    pub restart_tick: u64,
}

impl Ctx {
    /// The teammate whose id carries forged epochs: the inbox refuses every envelope of
    /// an epoch older than the newest it has seen, so one forged `u32::MAX` epoch silences
    /// that sender for the receiver's life. Keeping forgeries on one id lets the others'
    /// envelopes keep reaching the inbox.
    pub fn sacrificial(&self) -> u32 {
        self.robots - 1
    }
}

/// Picks one of `choices` uniformly.
pub fn pick<T: Copy>(rng: &mut impl Rng, choices: &[T]) -> T {
    choices[rng.gen_range(0..choices.len())]
}

/// A hostile `f32`: NaN, ±∞, extremes, subnormals, −0, or an ordinary value.
pub fn hostile_f32(rng: &mut impl Rng) -> f32 {
    match rng.gen_range(0..12) {
        0 => f32::NAN,
        1 => f32::INFINITY,
        2 => f32::NEG_INFINITY,
        3 => pick(rng, &[f32::MAX, f32::MIN, 3.0e38, -3.0e38]),
        4 => pick(rng, &[f32::MIN_POSITIVE, 1.0e-45, -1.0e-45, -0.0]),
        5 => f32::from_bits(rng.gen()),
        6 => pick(rng, &[1.0e7, -1.0e7, 1.0e20, -1.0e20, 16_777_217.0]),
        _ => rng.gen_range(-10.0f32..10.0),
    }
}

/// A hostile `f64`, as [`hostile_f32`].
pub fn hostile_f64(rng: &mut impl Rng) -> f64 {
    match rng.gen_range(0..12) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => pick(rng, &[f64::MAX, f64::MIN, 1.0e308, -1.0e308]),
        4 => pick(rng, &[f64::MIN_POSITIVE, 5.0e-324, -5.0e-324, -0.0]),
        5 => f64::from_bits(rng.gen()),
        6 => pick(
            rng,
            &[1.0e9, -1.0e9, 1.0e18, -1.0e18, 9.007_199_254_740_993e15],
        ),
        _ => rng.gen_range(-10.0..10.0),
    }
}

/// A hostile `u64`: the edges, powers of two around them, or anything.
pub fn hostile_u64(rng: &mut impl Rng) -> u64 {
    match rng.gen_range(0..8) {
        0 => pick(rng, &[0, 1, u64::MAX, u64::MAX - 1, i64::MAX as u64]),
        1 => {
            let b = rng.gen_range(0..64);
            (1u64 << b).wrapping_add(pick(rng, &[0u64, 1, u64::MAX]))
        }
        2 => pick(
            rng,
            &[(1 << 40) - 1, 1 << 40, (1 << 40) + 1, u32::MAX as u64],
        ),
        3 => rng.gen(),
        _ => rng.gen_range(0..64),
    }
}

/// A hostile `u32`.
pub fn hostile_u32(rng: &mut impl Rng) -> u32 {
    match rng.gen_range(0..6) {
        0 => pick(
            rng,
            &[0, 1, u32::MAX, u32::MAX - 1, i32::MAX as u32, 64, 65],
        ),
        1 => rng.gen(),
        _ => rng.gen_range(0..8),
    }
}

/// A hostile `i32`.
pub fn hostile_i32(rng: &mut impl Rng) -> i32 {
    match rng.gen_range(0..6) {
        0 => pick(
            rng,
            &[i32::MIN, i32::MAX, i32::MIN + 1, i32::MAX - 1, 0, -1],
        ),
        1 => rng.gen(),
        2 => rng.gen_range(-70_000..70_000),
        _ => rng.gen_range(-20..20),
    }
}

/// How a case ended: the stage that accepted or rejected it, and a broken promise (an
/// accepted input that breaks the contract, a valid one refused, a wrong error kind).
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    pub stage: &'static str,
    pub violation: Option<String>,
}

impl Outcome {
    pub fn at(stage: &'static str) -> Outcome {
        Outcome {
            stage,
            violation: None,
        }
    }
    pub fn violated(stage: &'static str, why: impl Into<String>) -> Outcome {
        Outcome {
            stage,
            violation: Some(why.into()),
        }
    }
}
