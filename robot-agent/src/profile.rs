//! Where an agent's CPU goes (issue 15, item 1): thread CPU time per stage of the tick.
//!
//! A stage is entered with [`scope`] (an RAII guard); nested stages are charged
//! exclusively — time spent in an inner stage is not charged to the outer one — so the
//! stages add up to the CPU time of everything measured. The clock is the thread's CPU
//! time (`CLOCK_THREAD_CPUTIME_ID`): a process waiting for its turn on a loaded machine
//! is not charged, so the breakdown reads the same under load. The agent runs on one
//! thread, but for the helper threads of a replan (`exploration::pending`, the seal
//! auction's searches), whose CPU the waiting thread adds to its stage ([`timed`],
//! [`charge`]); the tick figures ([`Profile::max_tick_ns`], the histogram, what makes a
//! tick heavy) are the agent thread's own CPU — the part of a tick that holds the team
//! up, less any wait for a helper. The accumulator is thread-local, so unit tests that
//! drive several agents on one thread get one mixed profile (harmless: only the binary
//! reports it).
//!
//! Nothing the agent decides depends on these numbers (lockstep runs stay deterministic).

use std::cell::RefCell;

/// The stages of an agent's tick (and of its loop around it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stage {
    /// The iceoryx2 loop: draining sensors, publishing, wake-ups (not the waiting).
    Ipc,
    /// Decoding the neighbours' share envelopes (CRC, zstd, bincode).
    Decode,
    /// Accepting delivered envelopes: inbox bookkeeping, tiles stored, range edges paired.
    Accept,
    /// Own pose: particle filter predict + correct.
    ParticleFilter,
    /// Integrating the scan into the own map (GP update or log-odds).
    MapUpdate,
    /// Fusing the neighbours' tiles into the team map (refresh).
    Fusion,
    /// Costmap, Dijkstra and frontier detection of a replan.
    Planning,
    /// The strategy's goal choice (SEAL: hull prediction, regions, auction).
    GoalChoice,
    /// Path following, barrier filter, safety stop.
    Control,
    /// Frame solves (DGORL) of the neighbours due this tick.
    FrameSolve,
    /// Map matching of the neighbours' maps (likelihood field, points, branch and bound).
    MapMatch,
    /// Building the share envelope (tiles, zstd, bincode).
    ShareBuild,
    /// Taking and writing the checkpoint.
    Checkpoint,
    /// Status, viz frame, decision log, pictures.
    Report,
    /// The rest of the tick.
    Tick,
}

impl Stage {
    /// Every stage, in report order.
    pub const ALL: [Stage; 15] = [
        Stage::Ipc,
        Stage::Decode,
        Stage::Accept,
        Stage::ParticleFilter,
        Stage::MapUpdate,
        Stage::Fusion,
        Stage::Planning,
        Stage::GoalChoice,
        Stage::Control,
        Stage::FrameSolve,
        Stage::MapMatch,
        Stage::ShareBuild,
        Stage::Checkpoint,
        Stage::Report,
        Stage::Tick,
    ];

    /// The stage's name in the profile file.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Ipc => "ipc",
            Stage::Decode => "decode",
            Stage::Accept => "accept",
            Stage::ParticleFilter => "particle_filter",
            Stage::MapUpdate => "map_update",
            Stage::Fusion => "fusion",
            Stage::Planning => "planning",
            Stage::GoalChoice => "goal_choice",
            Stage::Control => "control",
            Stage::FrameSolve => "frame_solve",
            Stage::MapMatch => "map_match",
            Stage::ShareBuild => "share_build",
            Stage::Checkpoint => "checkpoint",
            Stage::Report => "report",
            Stage::Tick => "tick",
        }
    }

    fn index(self) -> usize {
        Stage::ALL.iter().position(|s| *s == self).unwrap_or(0)
    }
}

/// Accumulated exclusive CPU time and entries per stage.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Profile {
    /// Exclusive CPU nanoseconds per stage, indexed like [`Stage::ALL`].
    pub cpu_ns: [u64; 15],
    /// Times each stage was entered.
    pub calls: [u64; 15],
    /// The longest single tick half (the agent thread's CPU ns inside the outermost
    /// [`Stage::Tick`]).
    pub max_tick_ns: u64,
    /// Tick halves (one [`Stage::Tick`] scope each) by CPU time: under 1, 2, 4, …, 64 ms
    /// and 64 ms or more ([`TICK_BUCKETS_MS`]). In lockstep the team waits for its slowest
    /// agent, so the heavy tail costs wall time well beyond its CPU share.
    pub tick_hist: [u64; 8],
    /// Exclusive CPU ns per stage inside the tick halves of [`HEAVY_TICK_NS`] or more
    /// (helper threads' CPU included): what makes a heavy tick heavy.
    pub heavy_cpu_ns: [u64; 15],
    /// How many tick halves were heavy.
    pub heavy_ticks: u64,
}

/// Upper bounds (ms) of the first seven buckets of [`Profile::tick_hist`].
pub const TICK_BUCKETS_MS: [u64; 7] = [1, 2, 4, 8, 16, 32, 64];

/// A tick half of this much CPU or more counts as heavy (8 ms; a tick is 200 ms simulated,
/// so at 40× real time the whole tick of every agent has 5 ms of wall time).
pub const HEAVY_TICK_NS: u64 = 8_000_000;

impl Profile {
    /// Total CPU nanoseconds over all stages.
    pub fn total_ns(&self) -> u64 {
        self.cpu_ns.iter().sum()
    }

    /// The profile as JSON: per stage the CPU seconds, share and entries, and per
    /// simulated second the CPU milliseconds (`sim_s`: the simulated time covered).
    pub fn to_json(&self, sim_s: f64) -> serde_json::Value {
        let total = self.total_ns().max(1) as f64;
        let stages: serde_json::Map<String, serde_json::Value> = Stage::ALL
            .iter()
            .map(|s| {
                let ns = self.cpu_ns[s.index()] as f64;
                let per_sim = if sim_s > 0.0 {
                    ns / 1e6 / sim_s
                } else {
                    f64::NAN
                };
                (
                    s.name().to_string(),
                    serde_json::json!({
                        "cpu_s": ns / 1e9,
                        "share": ns / total,
                        "calls": self.calls[s.index()],
                        "cpu_ms_per_sim_s": finite_or_null(per_sim),
                    }),
                )
            })
            .collect();
        serde_json::json!({
            "sim_s": sim_s,
            "cpu_s": total / 1e9,
            "cpu_ms_per_sim_s": finite_or_null(if sim_s > 0.0 { total / 1e6 / sim_s } else { f64::NAN }),
            "max_tick_ms": self.max_tick_ns as f64 / 1e6,
            "stages": stages,
            "tick_cpu_histogram": self.histogram_json(),
            "heavy_ticks": self.heavy_json(sim_s),
        })
    }

    /// `{"<1 ms": n, "1-2 ms": n, …, ">=64 ms": n}` of the tick halves.
    fn histogram_json(&self) -> serde_json::Value {
        let mut m = serde_json::Map::new();
        let mut lo = 0;
        for (k, n) in self.tick_hist.iter().enumerate() {
            let key = match TICK_BUCKETS_MS.get(k) {
                Some(&hi) if lo == 0 => format!("<{hi} ms"),
                Some(&hi) => format!("{lo}-{hi} ms"),
                None => format!(">={lo} ms"),
            };
            m.insert(key, serde_json::json!(n));
            lo = TICK_BUCKETS_MS.get(k).copied().unwrap_or(lo);
        }
        serde_json::Value::Object(m)
    }

    /// The heavy tick halves: count, CPU and per stage the CPU ms per simulated second.
    fn heavy_json(&self, sim_s: f64) -> serde_json::Value {
        let stages: serde_json::Map<String, serde_json::Value> = Stage::ALL
            .iter()
            .filter(|s| self.heavy_cpu_ns[s.index()] > 0)
            .map(|s| {
                let ms = self.heavy_cpu_ns[s.index()] as f64 / 1e6;
                let v = if sim_s > 0.0 { ms / sim_s } else { f64::NAN };
                (s.name().to_string(), finite_or_null(v))
            })
            .collect();
        serde_json::json!({
            "threshold_ms": HEAVY_TICK_NS as f64 / 1e6,
            "count": self.heavy_ticks,
            "cpu_s": self.heavy_cpu_ns.iter().sum::<u64>() as f64 / 1e9,
            "cpu_ms_per_sim_s": stages,
        })
    }
}

fn finite_or_null(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::Value::Null
    }
}

#[derive(Default)]
struct State {
    profile: Profile,
    stack: Vec<(Stage, u64)>,
    last_ns: u64,
    /// The per-stage CPU when the outermost [`Stage::Tick`] was entered.
    tick_start: [u64; 15],
}

impl State {
    /// Whether a [`Stage::Tick`] is on the stack (the loop's IPC stage encloses the tick).
    fn in_tick(&self) -> bool {
        self.stack.iter().any(|(st, _)| *st == Stage::Tick)
    }

    /// Books a finished outermost tick half of `whole` CPU ns.
    fn end_tick(&mut self, whole: u64) {
        let p = &mut self.profile;
        p.max_tick_ns = p.max_tick_ns.max(whole);
        let ms = whole / 1_000_000;
        let k = TICK_BUCKETS_MS
            .iter()
            .position(|&hi| ms < hi)
            .unwrap_or(TICK_BUCKETS_MS.len());
        p.tick_hist[k] += 1;
        if whole >= HEAVY_TICK_NS {
            p.heavy_ticks += 1;
            for (h, (now, then)) in p
                .heavy_cpu_ns
                .iter_mut()
                .zip(p.cpu_ns.iter().zip(&self.tick_start))
            {
                *h += now.saturating_sub(*then);
            }
        }
    }
}

thread_local! {
    static STATE: RefCell<State> = RefCell::new(State::default());
}

/// The calling thread's CPU time (ns); 0 when the clock cannot be read.
pub fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the call only writes it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64).saturating_mul(1_000_000_000) + ts.tv_nsec as u64
}

/// Guard of an entered stage; leaving it (drop) charges the stage.
#[must_use = "the stage ends when the guard is dropped"]
pub struct Scope(());

/// Enters `stage` until the returned guard is dropped.
pub fn scope(stage: Stage) -> Scope {
    let now = thread_cpu_ns();
    STATE.with(|s| {
        let mut s = s.borrow_mut();
        if let Some(&(top, _)) = s.stack.last() {
            let d = now.saturating_sub(s.last_ns);
            s.profile.cpu_ns[top.index()] += d;
        }
        s.profile.calls[stage.index()] += 1;
        if stage == Stage::Tick && !s.in_tick() {
            s.tick_start = s.profile.cpu_ns;
        }
        s.stack.push((stage, now));
        s.last_ns = now;
    });
    Scope(())
}

impl Drop for Scope {
    fn drop(&mut self) {
        let now = thread_cpu_ns();
        STATE.with(|s| {
            let mut s = s.borrow_mut();
            if let Some((top, entered)) = s.stack.pop() {
                let d = now.saturating_sub(s.last_ns);
                s.profile.cpu_ns[top.index()] += d;
                if top == Stage::Tick && !s.in_tick() {
                    let whole = now.saturating_sub(entered);
                    s.end_tick(whole);
                }
            }
            s.last_ns = now;
        });
    }
}

/// Runs `f` and returns its result with the CPU time (ns) it took on the calling thread: a
/// worker thread's share of a stage, for [`charge`] on the thread that waits for it.
pub fn timed<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let t0 = thread_cpu_ns();
    let r = f();
    (r, thread_cpu_ns().saturating_sub(t0))
}

/// Charges `ns` of a worker thread's CPU to the stage the calling thread is in (dropped
/// outside every stage), so the profile counts work done beside the stage too.
pub fn charge(ns: u64) {
    STATE.with(|s| {
        let mut s = s.borrow_mut();
        if let Some(&(top, _)) = s.stack.last() {
            s.profile.cpu_ns[top.index()] += ns;
        }
    });
}

/// The calling thread's profile so far.
pub fn snapshot() -> Profile {
    STATE.with(|s| s.borrow().profile.clone())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn spin(ns: u64) {
        let t0 = thread_cpu_ns();
        let mut x = 0u64;
        while thread_cpu_ns() - t0 < ns {
            x = std::hint::black_box(x.wrapping_add(1));
        }
    }

    #[test]
    fn nested_stages_are_charged_exclusively() {
        let before = snapshot();
        {
            let _t = scope(Stage::Tick);
            spin(2_000_000);
            {
                let _p = scope(Stage::Planning);
                spin(6_000_000);
            }
        }
        let p = snapshot();
        let tick = p.cpu_ns[Stage::Tick.index()] - before.cpu_ns[Stage::Tick.index()];
        let plan = p.cpu_ns[Stage::Planning.index()] - before.cpu_ns[Stage::Planning.index()];
        assert!(plan >= 6_000_000, "planning {plan}");
        assert!((2_000_000..6_000_000).contains(&tick), "tick {tick}");
        assert!(p.max_tick_ns >= 8_000_000);
        assert_eq!(
            p.calls[Stage::Planning.index()] - before.calls[Stage::Planning.index()],
            1
        );
        let j = p.to_json(1.0);
        assert!(
            j["stages"]["planning"]["cpu_ms_per_sim_s"]
                .as_f64()
                .unwrap()
                >= 6.0
        );
    }

    #[test]
    fn heavy_ticks_are_counted_and_attributed() {
        let before = snapshot();
        {
            // The loop's IPC scope encloses the tick, as in the agent.
            let _ipc = scope(Stage::Ipc);
            {
                let _t = scope(Stage::Tick);
                spin(500_000);
            }
            let _t = scope(Stage::Tick);
            let _g = scope(Stage::GoalChoice);
            spin(9_000_000);
        }
        let p = snapshot();
        let hist = |k: usize| p.tick_hist[k] - before.tick_hist[k];
        assert_eq!(hist(0), 1, "the light tick is under 1 ms");
        assert_eq!(hist(4), 1, "the heavy one is 8-16 ms");
        assert_eq!(p.heavy_ticks - before.heavy_ticks, 1);
        let heavy = |st: Stage| p.heavy_cpu_ns[st.index()] - before.heavy_cpu_ns[st.index()];
        assert!(heavy(Stage::GoalChoice) >= 9_000_000);
        assert_eq!(
            heavy(Stage::Ipc),
            0,
            "the enclosing IPC stage is not the tick's"
        );
        let j = p.to_json(1.0);
        assert!(j["tick_cpu_histogram"]["8-16 ms"].as_u64().unwrap() >= 1);
        assert!(
            j["heavy_ticks"]["cpu_ms_per_sim_s"]["goal_choice"]
                .as_f64()
                .unwrap()
                >= 9.0
        );
    }
}
