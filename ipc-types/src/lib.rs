//! The shared vocabulary of the SEAL swarm (DESIGN §1–2).
//!
//! Message structs and service names every process agrees on, the share-envelope codec
//! (bincode 2 + zstd, versioned, checksummed), the map-tile encoding, the configuration
//! structs with their documented defaults, and frame/transform types. This crate does no
//! algorithm work; [`transport`] only opens iceoryx2 ports by the contracts defined here,
//! [`cli`] defines the child binaries' command lines once (they parse it, the orchestrator
//! writes it) and [`raster`] is the one PNG encoder of the project; [`ckptfile`] is the checkpoint file
//! frame (atomic, versioned, checksummed) of the world-server and the agents.

pub mod ckptfile;
pub mod cli;
pub mod config;
pub mod envelope;
pub mod frames;
pub mod knownwire;
pub mod limits;
pub mod logging;
pub mod msg;
pub mod names;
pub mod raster;
pub mod scan;
pub mod sharedict;
pub mod tiledelta;
pub mod tilefile;
pub mod tiles;
pub mod trajwire;
pub mod transport;
pub mod viz;

pub use frames::Pose2;
