//! Chaos mode (issue 14 item 1): faults injected by the orchestrator at fixed *simulated*
//! times, so a lockstep chaos run replays.
//!
//! `--chaos kill-agent-every=20s[,kill-world-every=60s][,signal=KILL][,seed=N]`
//!
//! * `kill-agent-every=D`: every `D` of simulated time (ticks `m · round(D / dt)`, m ≥ 1) a
//!   signal to one agent, chosen by a seeded draw over the whole team (a draw that names an
//!   agent that is down — budget exhausted — is recorded and skipped);
//! * `kill-world-every=D`: the same for the world-server; when both fall on one tick the
//!   agent's fault moves to the next tick;
//! * `signal=S`: `KILL` (default), `TERM`, `INT`, `ABRT`, `SEGV`, `QUIT` or `HUP`;
//! * `seed=N`: the draw's seed (default: the run's `--seed`).
//!
//! Durations are a number with an optional unit `ms`, `s` (default) or `m`; at least one
//! `kill-…-every` is required. [`ChaosSpec`]'s `Display` writes the canonical form, which
//! parses back to the same spec (the bench and config.json use it).
//!
//! How a fault stays at the same point of the simulation on every replay: the orchestrator
//! is the lockstep observer, so the world cannot step past tick `k` before it acknowledges
//! `k`. At a fault tick it first waits until the world has written its checkpoint of `k`,
//! which the world does once every live agent has answered `k` — so the victim has sent its
//! command of `k` and does nothing until tick `k + 1`. Then, for an agent, it tells the
//! world that agent is restarting (the world steps `k` with the command it has and holds
//! tick `k + 1` until the new incarnation said hello), sends the signal and acknowledges
//! `k`; for the world-server it sends the signal without acknowledging, and the restarted
//! world resumes from that very checkpoint. See `ARCHITECTURE.md` § Faults.

use std::fmt;
use std::str::FromStr;

/// A parsed `--chaos` value.
#[derive(Debug, Clone, PartialEq)]
pub struct ChaosSpec {
    pub kill_agent_every_s: Option<f64>,
    pub kill_world_every_s: Option<f64>,
    pub signal: i32,
    pub seed: Option<u64>,
}

/// Signals chaos may send, by name.
const SIGNALS: [(&str, i32); 7] = [
    ("KILL", libc::SIGKILL),
    ("TERM", libc::SIGTERM),
    ("INT", libc::SIGINT),
    ("ABRT", libc::SIGABRT),
    ("SEGV", libc::SIGSEGV),
    ("QUIT", libc::SIGQUIT),
    ("HUP", libc::SIGHUP),
];

/// "SIGKILL" for 9, …
pub fn signal_label(sig: i32) -> String {
    SIGNALS
        .iter()
        .find(|(_, s)| *s == sig)
        .map_or(format!("signal {sig}"), |(n, _)| format!("SIG{n}"))
}

fn parse_signal(s: &str) -> Result<i32, String> {
    let name = s.trim().to_ascii_uppercase();
    let name = name.trim_start_matches("SIG");
    SIGNALS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, v)| *v)
        .ok_or_else(|| {
            format!(
                "unknown signal {s:?}; one of {}",
                SIGNALS.map(|(n, _)| n).join(", ")
            )
        })
}

/// "20s", "20", "500ms", "1.5m" → seconds (> 0, finite).
fn parse_duration_s(s: &str) -> Result<f64, String> {
    let t = s.trim();
    let (num, scale) = if let Some(v) = t.strip_suffix("ms") {
        (v, 1e-3)
    } else if let Some(v) = t.strip_suffix('s') {
        (v, 1.0)
    } else if let Some(v) = t.strip_suffix('m') {
        (v, 60.0)
    } else {
        (t, 1.0)
    };
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a duration (e.g. 20s, 500ms, 1.5m)"))?;
    let secs = v * scale;
    if secs.is_finite() && secs > 0.0 {
        Ok(secs)
    } else {
        Err(format!("duration {s:?} must be positive"))
    }
}

impl FromStr for ChaosSpec {
    type Err = String;

    fn from_str(text: &str) -> Result<ChaosSpec, String> {
        let mut spec = ChaosSpec {
            kill_agent_every_s: None,
            kill_world_every_s: None,
            signal: libc::SIGKILL,
            seed: None,
        };
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (key, value) = part
                .split_once('=')
                .ok_or_else(|| format!("{part:?}: expected key=value"))?;
            match key.trim() {
                "kill-agent-every" => spec.kill_agent_every_s = Some(parse_duration_s(value)?),
                "kill-world-every" => spec.kill_world_every_s = Some(parse_duration_s(value)?),
                "signal" => spec.signal = parse_signal(value)?,
                "seed" => {
                    spec.seed = Some(
                        value
                            .trim()
                            .parse()
                            .map_err(|_| format!("seed {value:?} is not an integer"))?,
                    )
                }
                other => {
                    return Err(format!(
                        "unknown chaos key {other:?}; keys: kill-agent-every, kill-world-every, \
                         signal, seed"
                    ))
                }
            }
        }
        if spec.kill_agent_every_s.is_none() && spec.kill_world_every_s.is_none() {
            return Err("chaos needs kill-agent-every=… and/or kill-world-every=…".into());
        }
        Ok(spec)
    }
}

impl fmt::Display for ChaosSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        if let Some(s) = self.kill_agent_every_s {
            parts.push(format!("kill-agent-every={s}s"));
        }
        if let Some(s) = self.kill_world_every_s {
            parts.push(format!("kill-world-every={s}s"));
        }
        let sig = signal_label(self.signal);
        parts.push(format!("signal={}", sig.trim_start_matches("SIG")));
        if let Some(seed) = self.seed {
            parts.push(format!("seed={seed}"));
        }
        f.write_str(&parts.join(","))
    }
}

impl ChaosSpec {
    /// For clap's `value_parser`.
    pub fn parse(text: &str) -> Result<ChaosSpec, String> {
        text.parse()
    }
}

/// Who a fault hits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Target {
    Agent(usize),
    World,
}

/// One fault due at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Planned {
    pub target: Target,
    pub signal: i32,
}

/// Stream purpose of the agent draw (beside the world's, see `world_server::sim`).
const STREAM_CHAOS: u64 = 0xC4A0;

/// The fault timetable of one run, in ticks.
#[derive(Debug, Clone)]
pub struct Schedule {
    agent_every: Option<u64>,
    world_every: Option<u64>,
    next_agent: u64,
    next_world: u64,
    agent_faults: u64,
    robots: usize,
    seed: u64,
    signal: i32,
}

impl Schedule {
    /// The timetable of `spec` for a team of `robots` at `dt` seconds per tick; the draw's
    /// seed defaults to `run_seed`.
    pub fn new(spec: &ChaosSpec, robots: usize, dt: f64, run_seed: u64) -> Schedule {
        let ticks = |s: f64| ((s / dt).round() as u64).max(1);
        let agent_every = spec.kill_agent_every_s.map(ticks);
        let world_every = spec.kill_world_every_s.map(ticks);
        Schedule {
            agent_every,
            world_every,
            next_agent: agent_every.unwrap_or(u64::MAX),
            next_world: world_every.unwrap_or(u64::MAX),
            agent_faults: 0,
            robots: robots.max(1),
            seed: spec.seed.unwrap_or(run_seed),
            signal: spec.signal,
        }
    }

    /// The faults due at tick `k` (ticks are asked for in increasing order; one the
    /// observer skipped is caught up at the next). At most one world and one agent fault,
    /// never both at one tick.
    pub fn due(&mut self, k: u64) -> Vec<Planned> {
        let mut out = Vec::new();
        let world_now = k >= self.next_world;
        if world_now {
            out.push(Planned {
                target: Target::World,
                signal: self.signal,
            });
            while self.next_world <= k {
                self.next_world = self
                    .next_world
                    .saturating_add(self.world_every.unwrap_or(u64::MAX));
            }
        }
        if k >= self.next_agent && !world_now {
            let draw =
                world_server::sim::stream_seed(self.seed, self.agent_faults, STREAM_CHAOS, 0);
            out.push(Planned {
                target: Target::Agent((draw % self.robots as u64) as usize),
                signal: self.signal,
            });
            self.agent_faults += 1;
            while self.next_agent <= k {
                self.next_agent = self
                    .next_agent
                    .saturating_add(self.agent_every.unwrap_or(u64::MAX));
            }
        }
        out
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_round_trip() {
        let s: ChaosSpec = "kill-agent-every=20s".parse().unwrap();
        assert_eq!(s.kill_agent_every_s, Some(20.0));
        assert_eq!(s.signal, libc::SIGKILL);
        assert_eq!(s.to_string(), "kill-agent-every=20s,signal=KILL");
        let s: ChaosSpec = " kill-world-every=1.5m , signal=sigterm,seed=7,kill-agent-every=500ms"
            .parse()
            .unwrap();
        assert_eq!(s.kill_world_every_s, Some(90.0));
        assert_eq!(s.kill_agent_every_s, Some(0.5));
        assert_eq!(s.signal, libc::SIGTERM);
        assert_eq!(s.seed, Some(7));
        assert_eq!(s.to_string().parse::<ChaosSpec>().unwrap(), s);
        for bad in [
            "",
            "signal=KILL",
            "kill-agent-every=0s",
            "kill-agent-every=-3",
            "kill-agent-every=soon",
            "kill-agent-every=20s,signal=STOP",
            "kill-agents-every=20s",
            "kill-agent-every",
            "kill-agent-every=20s,seed=x",
        ] {
            assert!(bad.parse::<ChaosSpec>().is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn schedule_is_seeded_in_ticks_and_never_doubles_up() {
        let spec: ChaosSpec = "kill-agent-every=2s,kill-world-every=3s,seed=5"
            .parse()
            .unwrap();
        let run = |seed| {
            let mut s = Schedule::new(&spec, 3, 0.2, seed);
            (0..200u64)
                .flat_map(|k| s.due(k).into_iter().map(move |p| (k, p.target)))
                .collect::<Vec<_>>()
        };
        let a = run(1);
        assert_eq!(a, run(99), "the spec's seed wins over the run's");
        // World faults every 15 ticks, agent faults every 10 (moved on by one at 30, 60, …).
        let world: Vec<u64> = a
            .iter()
            .filter(|(_, t)| *t == Target::World)
            .map(|(k, _)| *k)
            .collect();
        assert_eq!(world, (1..14).map(|m| 15 * m).collect::<Vec<_>>());
        let agents: Vec<u64> = a
            .iter()
            .filter(|(_, t)| *t != Target::World)
            .map(|(k, _)| *k)
            .collect();
        assert_eq!(&agents[..4], &[10, 20, 31, 40]);
        assert!(agents.iter().all(|k| !world.contains(k)));
        let victims: std::collections::BTreeSet<Target> = a
            .iter()
            .map(|(_, t)| *t)
            .filter(|t| *t != Target::World)
            .collect();
        assert_eq!(victims.len(), 3, "every agent gets hit: {victims:?}");
        // Without a seed of its own, the run's seed decides.
        let plain: ChaosSpec = "kill-agent-every=2s".parse().unwrap();
        let draw = |seed| {
            let mut s = Schedule::new(&plain, 3, 0.2, seed);
            (0..400u64).flat_map(|k| s.due(k)).collect::<Vec<_>>()
        };
        assert_eq!(draw(1), draw(1));
        assert_ne!(draw(1), draw(2));
    }
}
