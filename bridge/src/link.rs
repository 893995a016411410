//! The zenoh session of one bridge: peer mode, TCP endpoints given on the command line,
//! scouting off (no multicast, no gossip: a bridge reaches exactly the endpoints it was
//! told, which is what keeps tests on loopback and runs on a LAN from finding strangers),
//! and reconnection (zenoh's default back-off, 1 s growing to 4 s) while the other end is
//! away.

use anyhow::{anyhow, Context, Result};
use zenoh::Wait;

/// Where this bridge's session listens and what it connects to (`tcp/HOST:PORT`).
#[derive(Debug, Clone, Default)]
pub struct Endpoints {
    pub listen: Vec<String>,
    pub connect: Vec<String>,
}

impl Endpoints {
    /// Checks that every endpoint is a TCP one (the only transport built in).
    pub fn validate(&self) -> Result<()> {
        for e in self.listen.iter().chain(&self.connect) {
            if !e.starts_with("tcp/") {
                return Err(anyhow!(
                    "zenoh endpoint {e:?}: only tcp/HOST:PORT is supported (the bridge is \
                     built with zenoh's TCP transport only)"
                ));
            }
        }
        if self.listen.is_empty() && self.connect.is_empty() {
            return Err(anyhow!(
                "a bridge needs a zenoh endpoint to listen on or connect to"
            ));
        }
        Ok(())
    }
}

fn json_list(v: &[String]) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "[]".into())
}

fn set(cfg: &mut zenoh::Config, key: &str, value: &str) -> Result<()> {
    cfg.insert_json5(key, value)
        .map_err(|e| anyhow!("zenoh config {key} = {value}: {e}"))
}

/// Opens the session.
pub fn open(ep: &Endpoints) -> Result<zenoh::Session> {
    ep.validate()?;
    let mut cfg = zenoh::Config::default();
    set(&mut cfg, "mode", "\"peer\"")?;
    set(&mut cfg, "scouting/multicast/enabled", "false")?;
    set(&mut cfg, "scouting/gossip/enabled", "false")?;
    set(&mut cfg, "listen/endpoints", &json_list(&ep.listen))?;
    set(&mut cfg, "connect/endpoints", &json_list(&ep.connect))?;
    // Keep trying while the other end is down (a restarted bridge is found again): -1
    // connects in the background for ever; 0 would try once at open, and a join started
    // before the main bridge listened would never connect.
    set(&mut cfg, "connect/timeout_ms", "-1")?;
    set(&mut cfg, "connect/exit_on_failure", "false")?;
    set(&mut cfg, "listen/exit_on_failure", "true")?;
    zenoh::open(cfg)
        .wait()
        .map_err(|e| anyhow!("{e}"))
        .with_context(|| format!("cannot open the zenoh session ({ep:?})"))
}

/// Key expressions of a run on the hop.
pub mod keys {
    /// Main host → every joined host: sensors, wake-ups and shares for remote agents,
    /// placement and stop.
    pub fn down(run: &str) -> String {
        format!("seal/{run}/down")
    }
    /// Joined host `domain` → main host: its agents' commands, shares, statuses, viz
    /// frames, and its reports.
    pub fn up(run: &str, domain: &str) -> String {
        format!("seal/{run}/up/{domain}")
    }
    /// What the main host listens to: every joined host.
    pub fn up_all(run: &str) -> String {
        format!("seal/{run}/up/*")
    }
    /// A host that joins, before it knows the run: "here I am" (answered on the run's
    /// down key, which it listens to as `seal/*/down`).
    pub fn join(domain: &str) -> String {
        format!("seal/join/{domain}")
    }
    pub const JOIN_ALL: &str = "seal/join/*";
    pub const DOWN_ANY: &str = "seal/*/down";
}
