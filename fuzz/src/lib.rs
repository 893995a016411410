//! A deterministic, structure-aware fuzzer of every input the swarm takes from outside a
//! process (issue 14, item 5; DESIGN §2 "decoding never panics", §9 robustness contract).
//!
//! ```text
//! cargo run --release -p seal-fuzz -- --cases 1000000 --seed 1
//! ```
//!
//! The release profile wraps integer overflow silently; to make overflow a panic (how
//! three of the bugs below were found) build a checked profile into its own target folder:
//!
//! ```text
//! cargo run -p seal-fuzz --profile checked --config 'profile.checked.inherits="release"' \
//!     --config profile.checked.overflow-checks=true \
//!     --config profile.checked.debug-assertions=true -- --cases 200000 --seed 2
//! ```
//!
//! Case `i` of seed `s` runs generator `i mod 13` ([`gen::Generator`]) on a random
//! stream seeded from `(s, i)`, so every case replays alone
//! (`--seed s --from i --cases 1`). The generators build *well-formed* inputs — share
//! envelopes with the right magic, version, length and CRC around a valid zstd frame,
//! tile files and checkpoints written by the real writers, PGM/YAML maps — and then make
//! them hostile where it matters: tile coordinates, versions, encodings and lengths;
//! NaN/∞/huge poses in trajectories and frame estimates; duplicate, unsorted and
//! out-of-team ids; resync requests and covers with absurd sequence numbers and epochs;
//! counts at and past `MAX_TILES_PER_ENVELOPE`, `MAX_TRAJECTORY_POINTS`, `MAX_ROBOTS`,
//! `MAX_BODY_DECOMPRESSED` and `MAX_ENVELOPE_BYTES`; byte mutations after a valid encode
//! (compressed or bincode bytes, CRC recomputed so they reach zstd and bincode); header
//! edits; zstd frame tricks; hostile map headers, rasters, fields and image paths.
//!
//! Each case is judged by [`oracle`], not only by "no panic": a well-formed input must be
//! accepted unchanged, a broken one refused with the documented error kind, and whatever
//! is accepted must keep the contract. Envelopes that decode go on to a real
//! [`robot_agent::agent::Agent`] ([`lane`]), which steps on synthetic sensors so the
//! inbox, the team map and the localization consume them.
//!
//! Every case runs under `catch_unwind` (panic message and location kept), is timed, has
//! its largest allocation checked against a budget ([`alloc::PeakAlloc`]), and is watched
//! by a thread that ends the process with exit code 3 when one runs past the hang budget.
//! The binary exits with 1 when any case panicked, broke a promise or over-allocated.
//!
//! Options: `--from N` (first case), `--generator NAME` (repeatable; only those),
//! `--no-agent` (decode only), `--step-every N` / `--agent-steps N` (lane schedule),
//! `--jobs N` (whole lane spans per job; the figures do not depend on it), `--hang-ms N`,
//! `--progress N`, `--tmp-dir DIR` (fixtures; default `/dev/shm`).
//!
//! Found so far (each fixed in its own commit with a regression test): the PGM parser
//! reserving 512 MiB for a header claiming 16384×16384 over a few bytes; map paths naming
//! `/dev/zero` (memory exhaustion) or a FIFO (a hang); absurd map origins/resolutions
//! loading as empty or infinite worlds; map YAML flow nesting making the YAML scanner
//! quadratic (48 s for 100 KB); `synced_upto + 1` and `seq += 1` overflowing in the share
//! protocol at sequence u64::MAX (from an envelope, and from a restored checkpoint); map
//! matching's cell indices overflowing for finite but absurd (1e30 m) centres and points.

pub mod alloc;
pub mod gen;
pub mod lane;
pub mod oracle;
pub mod runner;
pub mod summary;

pub use runner::{run, Options};
pub use summary::Summary;
