//! The figures of a run and their report.

use std::collections::BTreeMap;
use std::fmt;
use std::time::Duration;

use crate::gen::Generator;
use crate::lane::{LaneConfig, LaneStats};

/// What went wrong in one case.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureKind {
    Panic,
    /// A broken promise (see [`crate::gen::Outcome`]).
    Violation,
    /// An allocation over the generator's budget.
    Allocation,
}

/// One failing case, with what it takes to replay it.
#[derive(Debug, Clone)]
pub struct Failure {
    pub case: u64,
    pub what: String,
    pub kind: FailureKind,
    pub message: String,
    pub replay: String,
}

/// Per-generator figures.
#[derive(Debug, Clone, Default)]
pub struct GenStats {
    pub cases: u64,
    pub time: Duration,
    pub max_time: Duration,
    pub max_case: u64,
    pub largest_alloc: usize,
    pub peak_live: usize,
    pub stages: BTreeMap<&'static str, u64>,
}

/// The whole run.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    pub seed: u64,
    pub from: u64,
    pub cases: u64,
    pub wall: Duration,
    pub gens: BTreeMap<Generator, GenStats>,
    pub lane: Option<(LaneConfig, LaneStats)>,
    pub step_time: Duration,
    pub step_max: Duration,
    pub step_max_case: u64,
    pub panics: u64,
    pub violations: u64,
    pub allocations: u64,
    pub failures: Vec<Failure>,
    /// Whether allocation figures were measured (the counting allocator is installed).
    pub alloc_measured: bool,
    pub hang_budget: Duration,
    pub jobs: usize,
}

impl Summary {
    /// Adds a job's figures.
    pub fn merge(&mut self, o: Summary) {
        self.cases += o.cases;
        for (g, x) in o.gens {
            let st = self.gens.entry(g).or_default();
            st.cases += x.cases;
            st.time += x.time;
            if x.max_time > st.max_time {
                st.max_time = x.max_time;
                st.max_case = x.max_case;
            }
            st.largest_alloc = st.largest_alloc.max(x.largest_alloc);
            st.peak_live = st.peak_live.max(x.peak_live);
            for (k, v) in x.stages {
                *st.stages.entry(k).or_default() += v;
            }
        }
        match (&mut self.lane, o.lane) {
            (Some((_, l)), Some((_, x))) => l.merge(&x),
            (none @ None, Some(x)) => *none = Some(x),
            _ => {}
        }
        self.step_time += o.step_time;
        if o.step_max > self.step_max {
            self.step_max = o.step_max;
            self.step_max_case = o.step_max_case;
        }
        self.panics += o.panics;
        self.violations += o.violations;
        self.allocations += o.allocations;
        self.failures.extend(o.failures);
    }

    /// Whether the run found nothing.
    pub fn clean(&self) -> bool {
        self.panics == 0 && self.violations == 0 && self.allocations == 0
    }

    /// The slowest case: (case, generator, time).
    pub fn slowest(&self) -> Option<(u64, Generator, Duration)> {
        self.gens
            .iter()
            .map(|(g, s)| (s.max_case, *g, s.max_time))
            .max_by_key(|(_, _, t)| *t)
    }
}

fn mib(b: usize) -> String {
    if b >= 1 << 20 {
        format!("{:.1} MiB", b as f64 / (1u64 << 20) as f64)
    } else {
        format!("{:.1} KiB", b as f64 / 1024.0)
    }
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let secs = self.wall.as_secs_f64();
        writeln!(
            f,
            "seal-fuzz: seed {}, cases {}..{} ({} cases) in {:.1} s ({:.0} cases/s, {} jobs)",
            self.seed,
            self.from,
            self.from + self.cases,
            self.cases,
            secs,
            self.cases as f64 / secs.max(1e-9),
            self.jobs
        )?;
        writeln!(
            f,
            "{:<14} {:>8} {:>8} {:>9} {:>11}  outcomes (stage: cases)",
            "generator", "cases", "sum s", "max ms", "max alloc"
        )?;
        for (g, s) in &self.gens {
            let stages: Vec<String> = s.stages.iter().map(|(k, v)| format!("{k}: {v}")).collect();
            writeln!(
                f,
                "{:<14} {:>8} {:>8.1} {:>9.2} {:>11}  {}",
                g.name(),
                s.cases,
                s.time.as_secs_f64(),
                s.max_time.as_secs_f64() * 1e3,
                if self.alloc_measured {
                    mib(s.largest_alloc)
                } else {
                    "-".into()
                },
                stages.join(", ")
            )?;
        }
        let mut totals: BTreeMap<&str, u64> = BTreeMap::new();
        for s in self
            .gens
            .iter()
            .filter(|(g, _)| g.is_envelope())
            .map(|(_, s)| s)
        {
            for (k, v) in &s.stages {
                *totals.entry(k).or_default() += v;
            }
        }
        if !totals.is_empty() {
            let n: u64 = totals.values().sum();
            let parts: Vec<String> = totals
                .iter()
                .map(|(k, v)| format!("{k} {v} ({:.1} %)", 100.0 * *v as f64 / n as f64))
                .collect();
            writeln!(f, "envelopes ({n}) by decode stage: {}", parts.join(", "))?;
        }
        if let Some((cfg, l)) = &self.lane {
            writeln!(
                f,
                "agent lane: {} agents (one per {} cases, 4 mode variants), {} steps (one per {} cases) in {:.1} s (max {:.1} ms at case {})",
                l.agents,
                cfg.span,
                l.steps,
                cfg.step_every,
                self.step_time.as_secs_f64(),
                self.step_max.as_secs_f64() * 1e3,
                self.step_max_case
            )?;
            writeln!(
                f,
                "  offered {} envelopes via Agent::receive ({} that decode, every one of them; 1 in 8 of the rest); the agents counted {} received (radio-delivered), {} rejected; {} neighbour tiles stored, {} range edges, {} frame solves",
                l.offered,
                l.offered_valid,
                l.envelopes_received,
                l.envelopes_rejected,
                l.neighbour_tiles,
                l.range_edges,
                l.frame_solves
            )?;
            let per: Vec<String> = [
                "seal/gp/seal",
                "known-start/log-odds/nearest",
                "dgorl/gp/voronoi",
                "odometry/log-odds/rrt",
            ]
            .iter()
            .enumerate()
            .map(|(v, name)| {
                let n = l.variant_steps[v].max(1) as f64;
                format!("{name} {:.2} ms", l.variant_time[v].as_secs_f64() * 1e3 / n)
            })
            .collect();
            writeln!(
                f,
                "  mean step time by mode (localization/mapping/strategy): {}",
                per.join(", ")
            )?;
        } else {
            writeln!(f, "agent lane: off")?;
        }
        if let Some((case, g, t)) = self.slowest() {
            writeln!(
                f,
                "slowest case: {case} ({}) {:.2} ms; hang budget {:.0} s per case (watchdog)",
                g.name(),
                t.as_secs_f64() * 1e3,
                self.hang_budget.as_secs_f64()
            )?;
        }
        writeln!(
            f,
            "panics: {}, contract violations: {}, over-budget allocations: {}, hangs: 0 (a hang ends the run with exit code 3)",
            self.panics, self.violations, self.allocations
        )?;
        for x in &self.failures {
            writeln!(
                f,
                "  {:?} in case {} ({}): {}\n    replay: {}",
                x.kind, x.case, x.what, x.message, x.replay
            )?;
        }
        Ok(())
    }
}
