//! Watching a run: the MCAP recording, the live Foxglove view and the offline replay
//! (issue 16).
//!
//! The lockstep observer ([`crate::runtime::supervise`]) hands one [`sample::Event`] per
//! tick to a [`writer::Recorder`]; the recorder's thread turns it into Foxglove well-known
//! messages ([`schemas`]) on the channels of [`topics`] and logs them to one
//! `foxglove::Context`, whose sinks are the MCAP file (`recording.mcap` in the run folder)
//! and, with `up --view`, the WebSocket server ([`live`]). Nothing here is read back by the
//! run: the recording only observes, so the lockstep results are the same with and without
//! it. [`replay`] reads a recording back and draws it as PNG frames and an HTML page.
//!
//! Times: every message's log and publish time and every header stamp is the simulated
//! time of its tick (`tick · control_period`), as nanoseconds since 0 — a recording starts
//! at 1970-01-01 00:00:00 in tools that show dates.
//!
//! Dependencies: `runtime → recording → evaluation::figures` (the replay draws through the
//! figure canvas); nothing here knows the runtime's types.

pub mod live;
pub mod replay;
pub mod sample;
pub mod schemas;
pub mod topics;
pub mod writer;

pub use writer::{Recorder, RecorderOptions, RecordingSummary};

/// File name of the recording in the run folder.
pub const RECORDING_FILE: &str = "recording.mcap";

/// Where `up --view` listens when no address is given.
pub const DEFAULT_VIEW_ADDR: &str = "127.0.0.1:8765";

/// How much `recording.mcap` holds (`up --record`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum RecordLevel {
    /// No file.
    Off,
    /// Poses and transforms every tick, plans/frontiers/hulls as the agents send them,
    /// links, metrics and progress every second, maps and GP beliefs every 5 s.
    #[default]
    Light,
    /// As light, plus maps and beliefs every second, links every tick and every lidar scan.
    Full,
}

impl RecordLevel {
    pub fn as_str(self) -> &'static str {
        match self {
            RecordLevel::Off => "off",
            RecordLevel::Light => "light",
            RecordLevel::Full => "full",
        }
    }

    /// What is written how often. `Off` has the rates of `Light` (they are what a live view
    /// without a recording gets).
    pub fn rates(self) -> Rates {
        match self {
            RecordLevel::Off | RecordLevel::Light => Rates {
                maps_every_ticks: 25,
                links_every_ticks: 5,
                scans: false,
            },
            RecordLevel::Full => Rates {
                maps_every_ticks: 5,
                links_every_ticks: 1,
                scans: true,
            },
        }
    }
}

/// Sample periods of the channel groups, in control ticks (0.2 s by default); poses and
/// transforms are written every tick, metrics and progress every [`METRICS_EVERY_TICKS`],
/// the ground-truth map every [`WORLD_MAP_EVERY_TICKS`], agents' viz frames as they come.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rates {
    /// Own-map and belief grids (an agent whose map did not change since its last grid is
    /// skipped).
    pub maps_every_ticks: u64,
    /// Radio links (scene and per-robot RSSI).
    pub links_every_ticks: u64,
    /// Every lidar scan on `/robot_i/scan`.
    pub scans: bool,
}

/// Metrics (CPU, RSS, bytes) and progress every this many ticks: 1 s of simulated time at
/// the default 5 Hz, the observer's progress-sample period.
pub const METRICS_EVERY_TICKS: u64 = 5;

/// The ground-truth map again every this many ticks (10 s), so a viewer that connects late
/// or seeks still gets it.
pub const WORLD_MAP_EVERY_TICKS: u64 = 50;

/// Simulated seconds → nanoseconds (log time of every message); negative or non-finite
/// times are 0.
pub fn sim_nanos(sim_time_s: f64) -> u64 {
    if sim_time_s.is_finite() && sim_time_s > 0.0 {
        (sim_time_s * 1e9).round() as u64
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nanos_of_ticks_are_exact() {
        assert_eq!(sim_nanos(0.0), 0);
        assert_eq!(sim_nanos(3.0 * 0.2), 600_000_000);
        assert_eq!(sim_nanos(12345.0 * 0.2), 2_469_000_000_000);
        assert_eq!(sim_nanos(f64::NAN), 0);
        assert_eq!(sim_nanos(-1.0), 0);
    }

    #[test]
    fn full_is_denser_than_light() {
        let (l, f) = (RecordLevel::Light.rates(), RecordLevel::Full.rates());
        assert!(f.maps_every_ticks < l.maps_every_ticks);
        assert!(f.scans && !l.scans);
        assert_eq!(RecordLevel::Off.rates(), l);
    }
}
