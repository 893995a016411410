//! The runtime's side of the recording and the live view (issue 16, [`crate::recording`]):
//! what the lockstep observer copies out of each tick.
//!
//! Besides the truth and the statuses the supervisor already has, it reads three more
//! streams with its own iceoryx2 node: every agent's viz frames (`robot/{i}/viz`, only
//! read here), every robot's radio view (`robot/{i}/radio`, world → agent; the
//! orchestrator is its second subscriber) and, with `--record full`, the lidar scans
//! (`robot/{i}/scan`, likewise). Publishers never wait for subscribers (iceoryx2's safe
//! overflow), so these extra readers cannot hold the world up. A stream that cannot be
//! opened is left out of the recording with a warning; the run goes on.

use anyhow::{Context, Result};
use ipc_types::msg::{RadioMsg, TruthMsg};
use ipc_types::transport::{self, BytesSub, IpcNode, ScanSub, Sub};
use ipc_types::viz::VizFrame;
use ipc_types::{names, Pose2};
use tracing::warn;

use crate::evaluation::record::RunRecord;
use crate::recording::sample::{
    map_fingerprint, Event, FinalSample, LogLine, ProcSample, RobotSample, RunHeader, ScanSample,
    TickSample, WorldGrid,
};
use crate::recording::{RecordLevel, Recorder, RecorderOptions, RecordingSummary, RECORDING_FILE};
use crate::runtime::agents::AgentSlot;
use crate::runtime::observe::{End, Observer, PROGRESS_EVERY_TICKS};
use crate::runtime::plan::RunPlan;

/// The extra subscribers; `None` entries could not be opened.
struct Taps {
    viz: Vec<Option<BytesSub>>,
    radio: Vec<Option<Sub<RadioMsg>>>,
    scan: Vec<Option<ScanSub>>,
    bad_viz: u64,
    _node: IpcNode,
}

impl Taps {
    fn open(plan: &RunPlan, scans: bool) -> Option<Taps> {
        let spec = &plan.bus;
        let node = match spec.node("orchestrator-recorder") {
            Ok(n) => n,
            Err(e) => {
                warn!("recording without viz, radio and scans: {e}");
                return None;
            }
        };
        let n = plan.robots();
        let viz = (0..n)
            .map(|i| {
                keep(
                    "viz frames",
                    i,
                    transport::viz_subscriber(spec, &node, &names::viz(i)),
                )
            })
            .collect();
        let radio = (0..n)
            .map(|i| {
                keep(
                    "radio",
                    i,
                    transport::subscriber(
                        spec,
                        &node,
                        &names::radio(i),
                        transport::point_to_point(),
                    ),
                )
            })
            .collect();
        let scan = (0..n)
            .map(|i| {
                if scans {
                    keep(
                        "scans",
                        i,
                        transport::scan_subscriber(spec, &node, &names::scan(i)),
                    )
                } else {
                    None
                }
            })
            .collect();
        Some(Taps {
            viz,
            radio,
            scan,
            bad_viz: 0,
            _node: node,
        })
    }

    /// Robot `i`'s radio view of tick `k` (the newest up to `k`).
    fn radio(&self, i: usize, k: u64) -> Option<RadioMsg> {
        let sub = self.radio.get(i)?.as_ref()?;
        let mut best = None;
        while let Ok(Some(s)) = sub.receive() {
            let m: RadioMsg = *s.payload();
            if m.tick <= k {
                best = Some(m);
            }
        }
        best
    }

    /// Robot `i`'s scan of tick `k` (the newest up to `k`).
    fn scan(&self, i: usize, k: u64) -> Option<ScanSample> {
        let sub = self.scan.get(i)?.as_ref()?;
        let mut best = None;
        while let Ok(Some(s)) = sub.receive() {
            let h = *s.user_header();
            if h.tick <= k {
                best = Some(ScanSample {
                    tick: h.tick,
                    angle_min_rad: h.angle_min_rad,
                    angle_increment_rad: h.angle_increment_rad,
                    range_max_m: h.range_max_m,
                    ranges_m: s.payload().to_vec(),
                });
            }
        }
        best
    }

    /// Robot `i`'s viz frames since the last call (a frame that does not decode is
    /// counted and dropped).
    fn viz(&mut self, i: usize) -> Vec<VizFrame> {
        let mut out = Vec::new();
        let Some(Some(sub)) = self.viz.get(i) else {
            return out;
        };
        while let Ok(Some(s)) = sub.receive() {
            match VizFrame::decode(s.payload()) {
                Ok(f) if f.robot as usize == i => out.push(f),
                Ok(_) | Err(_) => {
                    if self.bad_viz == 0 {
                        warn!(robot = i, "a viz frame does not decode; dropped (counted)");
                    }
                    self.bad_viz += 1;
                }
            }
        }
        out
    }
}

/// A port that opened, or a warning and `None`.
fn keep<T>(what: &str, i: usize, r: Result<T, transport::TransportError>) -> Option<T> {
    match r {
        Ok(s) => Some(s),
        Err(e) => {
            warn!(robot = i, "recording without robot {i}'s {what}: {e}");
            None
        }
    }
}

/// What the observer keeps for the recording.
pub struct RunRecorder {
    rec: Recorder,
    taps: Option<Taps>,
    dt_s: f64,
    /// Per agent: the map last handed over.
    map_marks: Vec<Option<(usize, u64)>>,
    /// Per agent: the state and incarnation last logged.
    states: Vec<(&'static str, u32)>,
}

impl RunRecorder {
    /// Opens `recording.mcap` (unless `--record off`), the live server (with `--view`) and
    /// the extra subscribers — before the children start, so nothing they send is missed.
    pub fn start(plan: &RunPlan) -> Result<RunRecorder> {
        let args = &plan.args;
        let file = (args.record != RecordLevel::Off).then(|| plan.run_dir.join(RECORDING_FILE));
        let w = &plan.world;
        let header = RunHeader {
            run_id: plan.run_id.clone(),
            world: plan.world_label.clone(),
            strategy: args.strategy.to_string(),
            localization: args.localization.to_string(),
            mapping: args.mapping.to_string(),
            seed: args.seed,
            dt_s: plan.sim_cfg.clock.control_period_s,
            starts: plan.starts.clone(),
            robot_radius_m: plan.sim_cfg.robot.radius_m,
            world_map: WorldGrid {
                width: w.width,
                height: w.height,
                resolution_m: w.resolution_m,
                origin_x_m: w.origin_x_m,
                origin_y_m: w.origin_y_m,
                occupied: w.occupied.clone(),
            },
        };
        let rec = Recorder::start(RecorderOptions {
            level: args.record,
            file,
            view: args.view,
            header,
            gp: args.mapping == ipc_types::config::Mapping::Gp,
        })
        .context("cannot start the recording / live view")?;
        let taps = if rec.active() {
            Taps::open(plan, rec.rates().scans)
        } else {
            None
        };
        let n = plan.robots();
        Ok(RunRecorder {
            rec,
            taps,
            dt_s: plan.sim_cfg.clock.control_period_s,
            map_marks: vec![None; n],
            states: vec![("", 0); n],
        })
    }

    /// Copies tick `truth.tick` out for the recorder: true poses, last statuses, process
    /// meters, radio, scans, viz frames, and changed maps at the map rate.
    pub fn tick(&mut self, truth: &TruthMsg, agents: &[AgentSlot], obs: &Observer) {
        if !self.rec.active() {
            return;
        }
        let (k, t) = (truth.tick, truth.sim_time_s);
        self.log_state_changes(agents, t);
        let maps_due = k % self.rec.rates().maps_every_ticks.max(1) == 0;
        let mut robots = Vec::with_capacity(agents.len());
        for (i, a) in agents.iter().enumerate() {
            let tr = truth.robots().get(i).copied().unwrap_or_default();
            let map = if maps_due {
                let fp = map_fingerprint(&a.record.map);
                (self.map_marks[i] != Some(fp) && !a.record.map.tiles.is_empty()).then(|| {
                    self.map_marks[i] = Some(fp);
                    a.record.map.clone()
                })
            } else {
                None
            };
            let (radio, scan, viz) = match self.taps.as_mut() {
                Some(tp) => (tp.radio(i, k), tp.scan(i, k), tp.viz(i)),
                None => (None, None, Vec::new()),
            };
            robots.push(RobotSample {
                truth: Pose2::new(tr.x_m, tr.y_m, tr.yaw_rad),
                distance_m: tr.distance_m,
                collisions: tr.collisions,
                status: a.last_status,
                state: a.state(),
                proc: ProcSample {
                    alive: a.pid.is_some(),
                    pid: a.pid.unwrap_or(0),
                    restarts: a.restarts,
                    cpu_percent: a.cpu_percent,
                    rss_mb: a.live_sample.rss_mb,
                    bytes_in_per_s: a.bytes_in_per_s,
                    bytes_out_per_s: a.bytes_out_per_s,
                    bytes_sent: a.bytes_sent(),
                    bytes_received: a.bytes_received(),
                },
                radio,
                scan,
                viz,
                map,
            });
        }
        let progress = (k % PROGRESS_EVERY_TICKS == 0)
            .then(|| obs.progress.last())
            .flatten()
            .filter(|p| (p.sim_time_s - t).abs() < self.dt_s * 0.25)
            .map(|p| (p.explored_fraction, p.lidar_coverage_fraction));
        self.rec.send(Event::Tick(Box::new(TickSample {
            tick: k,
            sim_time_s: t,
            robots,
            progress,
        })));
    }

    /// `/log` lines for state changes and restarts.
    fn log_state_changes(&mut self, agents: &[AgentSlot], t: f64) {
        for (i, a) in agents.iter().enumerate() {
            let now = (a.state(), a.incarnation);
            let before = self.states[i];
            if now == before {
                continue;
            }
            self.states[i] = now;
            let message = if before.1 != 0 && now.1 != before.1 {
                format!(
                    "agent {i} restarted (incarnation {}, pid {})",
                    now.1,
                    a.pid.unwrap_or(0)
                )
            } else {
                format!(
                    "agent {i}: {} → {}",
                    if before.0.is_empty() { "—" } else { before.0 },
                    now.0
                )
            };
            self.rec.send(Event::Log(LogLine {
                sim_time_s: t,
                warning: matches!(now.0, "dead" | "restarting"),
                name: format!("robot_{i}"),
                message,
            }));
        }
    }

    /// Writes the final maps (own mirror and fused map of every agent) and the end, and
    /// closes the file.
    pub fn finish(self, record: &RunRecord, end: &End) -> RecordingSummary {
        let summary = self.rec.finish(FinalSample {
            sim_time_s: record.run.sim_time_s,
            own_maps: record.agents.iter().map(|a| Some(a.map.clone())).collect(),
            fused_maps: record.agents.iter().map(|a| a.fused_map.clone()).collect(),
            finished: end.finished,
            reason: end.reason.clone(),
        });
        if let Some(f) = &summary.file {
            println!(
                "recording: {} ({:.1} MB, {} messages, {} ticks)",
                f.display(),
                summary.file_bytes as f64 / 1e6,
                summary.messages,
                summary.ticks
            );
        }
        summary
    }
}
