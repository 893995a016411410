//! Messages between the main orchestrator and the hosts that joined its run, carried in
//! [`crate::frame::Kind::Control`] frames as JSON, optionally followed by a NUL byte and
//! raw data (a file sent back at the end of a run).

use serde::{Deserialize, Serialize};

/// Everything the joined host needs to start its agents.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Placement {
    pub run_id: String,
    pub robots: usize,
    /// Robots whose agents run on joined hosts.
    pub remote: Vec<usize>,
    /// The agent command line (robot 0, first incarnation), as `robot-agent` parses it;
    /// the joined host replaces the id, incarnation, bus and folders.
    pub agent_args: Vec<String>,
    /// The run's `sim-config.json`, written on the joined host for its agents.
    pub sim_config: serde_json::Value,
    /// Restarts allowed per agent (`--max-restarts`).
    pub max_restarts: u32,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Control {
    /// Joined host → main: "I am here; which robots are mine?" (repeated until answered).
    Join {
        domain: String,
        host: String,
        /// Robots it asks for (None: every remote robot).
        robots: Option<Vec<usize>>,
    },
    /// Main → joined host `domain`: the run and its robots.
    Placed {
        domain: String,
        robots: Vec<usize>,
        placement: Placement,
    },
    /// Joined host → main: an incarnation of an agent started.
    Started {
        robot: usize,
        pid: u32,
        incarnation: u32,
        host: String,
    },
    /// Joined host → main: an incarnation ended; `restart` tells whether it will start again.
    Exited {
        robot: usize,
        pid: u32,
        incarnation: u32,
        how: String,
        success: bool,
        restart: bool,
        cpu_s: f64,
        peak_rss_mb: f64,
    },
    /// Joined host → main, every half second: live /proc readings of an agent.
    Meter {
        robot: usize,
        cpu_percent: f64,
        rss_mb: f64,
    },
    /// Main → joined host: signal an agent (`orchestrator kill`).
    Kill { robot: usize, signal: i32 },
    /// Main → joined hosts: the run is over; stop the agents and send their files.
    Stop,
    /// Joined host → main: a file of the run (the fused map, the decision log), data after
    /// the JSON; the main bridge writes it into the run directory.
    File { robot: usize, name: String },
    /// Joined host → main: agent `robot` has stopped for good; its files were sent.
    /// `cpu_s` / `peak_rss_mb`: the last incarnation's, read when it was stopped (earlier
    /// incarnations came with their `Exited`).
    Stopped {
        robot: usize,
        #[serde(default)]
        cpu_s: f64,
        #[serde(default)]
        peak_rss_mb: f64,
    },
    /// Joined host → main: its bridge meter (sent at the end of the run).
    BridgeMeter { snapshot: serde_json::Value },
}

/// `c` as a frame payload, with `data` after a NUL byte.
pub fn encode(c: &Control, data: Option<&[u8]>) -> Vec<u8> {
    let mut out = serde_json::to_vec(c).unwrap_or_default();
    if let Some(d) = data {
        out.push(0);
        out.extend_from_slice(d);
    }
    out
}

/// The control message of a payload and its data (a malformed one is an error).
pub fn decode(p: &[u8]) -> Result<(Control, &[u8]), serde_json::Error> {
    let (json, data) = match p.iter().position(|&b| b == 0) {
        Some(i) => (&p[..i], &p[i + 1..]),
        None => (p, &p[p.len()..]),
    };
    Ok((serde_json::from_slice(json)?, data))
}

/// A file name a joined host may send back: a plain name, no path.
pub fn safe_file_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        && !name.starts_with('.')
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn control_round_trips_with_data_and_refuses_paths() {
        let c = Control::File {
            robot: 2,
            name: "agent-2.fused".into(),
        };
        let p = encode(&c, Some(&[0, 1, 2, 0]));
        let (back, data) = decode(&p).unwrap();
        assert_eq!(back, c);
        assert_eq!(data, &[0, 1, 2, 0]);
        assert!(decode(b"{not json").is_err());
        assert!(safe_file_name("decisions-2.jsonl"));
        assert!(!safe_file_name("../etc/passwd"));
        assert!(!safe_file_name("a/b"));
    }

    #[test]
    fn stopped_carries_the_last_incarnations_cpu_and_reads_without_it() {
        let c = Control::Stopped {
            robot: 7,
            cpu_s: 12.5,
            peak_rss_mb: 27.1,
        };
        assert_eq!(decode(&encode(&c, None)).unwrap().0, c);
        // A joined host of the previous release sends only the robot.
        let old = encode(&c, None);
        let text = String::from_utf8_lossy(&old).replace(r#","cpu_s":12.5,"peak_rss_mb":27.1"#, "");
        let (back, _) = decode(text.as_bytes()).unwrap();
        assert_eq!(
            back,
            Control::Stopped {
                robot: 7,
                cpu_s: 0.0,
                peak_rss_mb: 0.0
            }
        );
    }
}
