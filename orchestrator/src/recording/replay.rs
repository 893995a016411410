//! `orchestrator replay RUN_DIR`: a run seen without Foxglove (issue 16). Reads the run's
//! `recording.mcap` with the `mcap` crate and draws one PNG every few simulated seconds —
//! the team map at that moment (every agent's own map placed by its true start, rendered
//! by the evaluation's own [`render_team_map`]) over the ground truth's walls, the robots'
//! true bodies and trails, their goals and planned paths, and the radio links coloured by
//! RSSI — plus `index.html`, a self-contained page (plain JavaScript, no network) that
//! plays them.
//!
//! Everything comes from the recording: the ground truth from `/world/map`, the placements
//! from `/tf` (`world → odom_i`), so a recording is enough. A file cut short (the
//! orchestrator was killed) is read up to its last complete chunk.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use foxglove::messages::{FrameTransforms, Grid, SceneUpdate};
use foxglove::Decode;
use ipc_types::raster::GreyImage;
use ipc_types::tiles::TileStore;
use ipc_types::Pose2;
use mcap::read::Options;
use tracing::warn;
use world_server::world::World;

use crate::evaluation::figures::{
    series_colour, write_replay_frame, ReplayFrame, ReplayLink, ReplayRobot,
};
use crate::evaluation::maps::{render_team_map, UNKNOWN};
use crate::recording::schemas::json::{AgentMetrics, RadioView, TeamProgress};
use crate::recording::schemas::{grids, scene, transform_pose};
use crate::recording::writer::RUN_INFO;
use crate::recording::{topics, RECORDING_FILE};

/// Frames written at most (a very long run at a short period is thinned to this).
pub const MAX_FRAMES: usize = 2000;
/// Grey of a true wall the team has not mapped yet.
const UNMAPPED_WALL: u8 = 160;
/// A radio view older than this (s) no longer draws a link.
const LINK_MAX_AGE_S: f64 = 1.5;

/// What `replay` is asked to do.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// Simulated seconds between frames.
    pub every_s: f64,
    /// Output folder (default `RUN_DIR/replay`).
    pub out_dir: Option<PathBuf>,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            every_s: 5.0,
            out_dir: None,
        }
    }
}

/// What `replay` wrote.
#[derive(Debug, Clone)]
pub struct ReplaySummary {
    pub out_dir: PathBuf,
    pub frames: usize,
    pub end_s: f64,
    /// Why reading stopped early (a file cut short), if it did.
    pub read_error: Option<String>,
}

/// Replays `input` (a run folder holding `recording.mcap`, or an `.mcap` file).
pub fn replay(input: &Path, opts: &ReplayOptions) -> Result<ReplaySummary> {
    let file = if input.is_dir() {
        input.join(RECORDING_FILE)
    } else {
        input.to_path_buf()
    };
    let out_dir = match &opts.out_dir {
        Some(d) => d.clone(),
        None => file
            .parent()
            .unwrap_or_else(|| Path::new("."))
            .join("replay"),
    };
    if !(opts.every_s.is_finite() && opts.every_s > 0.0) {
        bail!("--every must be a positive number of seconds");
    }
    let bytes = std::fs::read(&file).with_context(|| {
        format!(
            "cannot read {} (was the run recorded? `up --record light|full`)",
            file.display()
        )
    })?;
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    clear_old_frames(&out_dir)?;

    let stream = mcap::MessageStream::new_with_options(&bytes, Options::IgnoreEndMagic.into())
        .with_context(|| format!("{} is not an MCAP file", file.display()))?;
    // A long run at a short period is thinned to MAX_FRAMES (the summary knows the end).
    let end_s = mcap::read::Summary::read(&bytes)
        .ok()
        .flatten()
        .and_then(|s| s.stats)
        .map_or(0.0, |s| s.message_end_time as f64 * 1e-9);
    let every = opts.every_s.max(end_s / MAX_FRAMES as f64);
    let mut st = State::default();
    let mut frames: Vec<FrameInfo> = Vec::new();
    let mut next_t = 0.0;
    let mut last_t = 0.0f64;
    let mut read_error = None;
    for m in stream {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                read_error = Some(e.to_string());
                break;
            }
        };
        let t = m.log_time as f64 * 1e-9;
        while t > next_t + 1e-6 && st.world.is_some() && frames.len() < MAX_FRAMES {
            frames.push(st.render(&out_dir, frames.len(), next_t)?);
            next_t += every;
        }
        last_t = last_t.max(t);
        st.apply(&m.channel.topic, t, &m.data);
    }
    if let Some(e) = &read_error {
        warn!(
            "{}: reading stopped early ({e}); replaying what came before",
            file.display()
        );
    }
    if st.world.is_none() {
        bail!(
            "{} has no /world/map message: not a SEAL swarm recording, or cut short at once",
            file.display()
        );
    }
    if frames.last().is_none_or(|f| f.t_s + 1e-6 < last_t) {
        frames.push(st.render(&out_dir, frames.len(), last_t)?);
    }
    write_index(&out_dir, &st, &frames, every)?;
    Ok(ReplaySummary {
        out_dir,
        frames: frames.len(),
        end_s: last_t,
        read_error,
    })
}

/// Removes `frame-*.png` of an earlier replay, so the folder holds this one only.
fn clear_old_frames(dir: &Path) -> Result<()> {
    for e in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let p = e?.path();
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.starts_with("frame-") && name.ends_with(".png") {
            std::fs::remove_file(&p).with_context(|| format!("cannot remove {}", p.display()))?;
        }
    }
    Ok(())
}

/// One written frame, for the page.
struct FrameInfo {
    file: String,
    t_s: f64,
    caption: String,
}

/// Everything known at the replay's current time.
#[derive(Default)]
struct State {
    info: Option<serde_json::Value>,
    world: Option<World>,
    /// Truth walls (solid next to free), row-major like `world.occupied`.
    walls: Vec<bool>,
    starts: BTreeMap<usize, Pose2>,
    truth: BTreeMap<usize, Pose2>,
    trails: BTreeMap<usize, Vec<(f64, f64)>>,
    maps: BTreeMap<usize, TileStore>,
    goals: BTreeMap<usize, Option<(f64, f64)>>,
    paths: BTreeMap<usize, Vec<(f64, f64)>>,
    /// (hearer, peer) → (time, RSSI).
    heard: BTreeMap<(usize, usize), (f64, f64)>,
    states: BTreeMap<usize, String>,
    explored: Option<f64>,
}

impl State {
    fn apply(&mut self, topic: &str, t: f64, data: &[u8]) {
        match topic {
            RUN_INFO => self.info = serde_json::from_slice(data).ok(),
            topics::WORLD_MAP if self.world.is_none() => {
                if let Ok(g) = Grid::decode(data) {
                    self.set_world(&g);
                }
            }
            topics::TF => {
                if let Ok(tf) = FrameTransforms::decode(data) {
                    self.transforms(&tf);
                }
            }
            topics::PROGRESS => {
                if let Ok(p) = serde_json::from_slice::<TeamProgress>(data) {
                    self.explored = Some(p.explored_fraction);
                }
            }
            _ => self.robot_topic(topic, t, data),
        }
    }

    fn robot_topic(&mut self, topic: &str, t: f64, data: &[u8]) {
        let Some(i) = topics::robot_of(topic) else {
            return;
        };
        if topic == topics::map(i) {
            match Grid::decode(data)
                .map_err(|e| e.to_string())
                .and_then(|g| grids::store_from_occupancy(&g).map_err(|e| e.to_string()))
            {
                Ok(s) => {
                    self.maps.insert(i, s);
                }
                Err(e) => warn!("{topic}: {e}"),
            }
        } else if topic == topics::plan(i) {
            if let Ok(u) = SceneUpdate::decode(data) {
                let p = scene::read_plan(&u);
                if let Some(g) = p.goal {
                    self.goals.insert(i, g);
                }
                if let Some(path) = p.path {
                    self.paths.insert(i, path);
                }
            }
        } else if topic == topics::radio(i) {
            if let Ok(r) = serde_json::from_slice::<RadioView>(data) {
                for l in r.links {
                    match (l.in_range, l.rssi_dbm) {
                        (true, Some(rssi)) => {
                            self.heard.insert((i, l.peer as usize), (t, rssi as f64));
                        }
                        _ => {
                            self.heard.remove(&(i, l.peer as usize));
                        }
                    }
                }
            }
        } else if topic == topics::metrics(i) {
            if let Ok(m) = serde_json::from_slice::<AgentMetrics>(data) {
                self.states.insert(i, m.state);
            }
        }
    }

    fn set_world(&mut self, g: &Grid) {
        let Ok(v) = grids::read_field(g, grids::SOLID) else {
            return;
        };
        let occupied: Vec<bool> = v.values.iter().map(|&s| s != 0).collect();
        let w = World::from_grid(
            "recorded",
            v.cols,
            v.rows,
            v.cell_m,
            v.origin.x_m,
            v.origin.y_m,
            occupied,
        );
        self.walls = (0..w.width * w.height)
            .map(|i| {
                let (cx, cy) = w.cell_of_index(i);
                w.is_occupied(cx, cy)
                    && (-1..=1)
                        .flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)))
                        .any(|(dx, dy)| !w.is_occupied(cx + dx, cy + dy))
            })
            .collect();
        self.world = Some(w);
    }

    fn transforms(&mut self, tf: &FrameTransforms) {
        for t in &tf.transforms {
            if t.parent_frame_id != topics::WORLD {
                continue;
            }
            let Some(p) = transform_pose(t) else {
                continue;
            };
            let child = t.child_frame_id.as_str();
            if let Some(i) = child.strip_prefix("odom_").and_then(|s| s.parse().ok()) {
                self.starts.insert(i, p);
            } else if let Some(i) = child.strip_prefix("base_").and_then(|s| s.parse().ok()) {
                self.truth.insert(i, p);
                self.trails.entry(i).or_default().push((p.x_m, p.y_m));
            }
        }
    }

    fn robot_ids(&self) -> Vec<usize> {
        let mut ids: Vec<usize> = self
            .truth
            .keys()
            .chain(self.starts.keys())
            .copied()
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    /// The team map over the walls not mapped yet.
    fn background(&self, world: &World) -> GreyImage {
        let maps: Vec<(&TileStore, Pose2)> = self
            .maps
            .iter()
            .filter_map(|(i, m)| Some((m, *self.starts.get(i)?)))
            .collect();
        let mut img = render_team_map(world, &maps);
        for row in 0..world.height {
            let cy = world.height - 1 - row;
            for col in 0..world.width {
                if self.walls[cy * world.width + col] && img.get(col, row) == Some(UNKNOWN) {
                    img.put(col, row, UNMAPPED_WALL);
                }
            }
        }
        img
    }

    fn links(&self, t: f64) -> Vec<ReplayLink> {
        let ids = self.robot_ids();
        let mut out = Vec::new();
        for (ai, &a) in ids.iter().enumerate() {
            for &b in &ids[ai + 1..] {
                let fresh = |k: (usize, usize)| {
                    self.heard
                        .get(&k)
                        .filter(|(ts, _)| t - ts <= LINK_MAX_AGE_S)
                        .map(|&(_, r)| r)
                };
                let got: Vec<f64> = [fresh((a, b)), fresh((b, a))]
                    .into_iter()
                    .flatten()
                    .collect();
                let (Some(pa), Some(pb)) = (self.truth.get(&a), self.truth.get(&b)) else {
                    continue;
                };
                if got.is_empty() {
                    continue;
                }
                let rssi = got.iter().sum::<f64>() / got.len() as f64;
                out.push(ReplayLink {
                    a: (pa.x_m, pa.y_m),
                    b: (pb.x_m, pb.y_m),
                    colour: scene::rssi_rgb(rssi),
                });
            }
        }
        out
    }

    fn render(&self, dir: &Path, index: usize, t: f64) -> Result<FrameInfo> {
        let Some(world) = &self.world else {
            bail!("no world to draw on");
        };
        let bg = self.background(world);
        let (ox, oy, res, h) = (
            world.origin_x_m,
            world.origin_y_m,
            world.resolution_m,
            world.height as f64,
        );
        let to_px = move |x: f64, y: f64| ((x - ox) / res, h - (y - oy) / res);
        let radius_m = self
            .info
            .as_ref()
            .and_then(|i| i["robot_radius_m"].as_f64())
            .unwrap_or(0.105);
        let robots = self
            .robot_ids()
            .into_iter()
            .map(|i| {
                let start = self.starts.get(&i).copied();
                let place = |p: (f64, f64)| start.map(|s| s.transform_point(p.0, p.1));
                let state = self.states.get(&i).map_or("", String::as_str);
                ReplayRobot {
                    label: if state.is_empty() {
                        format!("robot {i}")
                    } else {
                        format!("robot {i} ({state})")
                    },
                    colour: series_colour(i),
                    pose: self.truth.get(&i).map(|p| (p.x_m, p.y_m, p.yaw_rad)),
                    trail: self.trails.get(&i).cloned().unwrap_or_default(),
                    goal: self.goals.get(&i).copied().flatten().and_then(place),
                    path: self
                        .paths
                        .get(&i)
                        .map(|p| p.iter().filter_map(|&q| place(q)).collect())
                        .unwrap_or_default(),
                }
            })
            .collect();
        let caption = self.caption(t);
        let frame = ReplayFrame {
            title: caption.clone(),
            background: &bg,
            world_to_pixel: &to_px,
            robot_radius_px: radius_m / res,
            robots,
            links: self.links(t),
            notes: vec![
                ("link, strong (−40 dBm)".into(), scene::rssi_rgb(-40.0)),
                ("link, weak (−90 dBm)".into(), scene::rssi_rgb(-90.0)),
            ],
        };
        let file = format!("frame-{index:04}.png");
        write_replay_frame(&dir.join(&file), &frame)?;
        Ok(FrameInfo {
            file,
            t_s: t,
            caption,
        })
    }

    fn caption(&self, t: f64) -> String {
        let s = |k: &str| {
            self.info
                .as_ref()
                .and_then(|i| i[k].as_str().map(str::to_string))
                .unwrap_or_default()
        };
        let mut c = format!("{} · {} · t = {t:.0} s", s("world"), s("strategy"));
        if let Some(e) = self.explored {
            c.push_str(&format!(" · explored {:.0} %", e * 100.0));
        }
        c
    }
}

/// `index.html`: the frames played by a few lines of JavaScript (no network).
fn write_index(dir: &Path, st: &State, frames: &[FrameInfo], every_s: f64) -> Result<()> {
    let list: Vec<serde_json::Value> = frames
        .iter()
        .map(|f| serde_json::json!({"src": f.file, "t": f.t_s, "caption": f.caption}))
        .collect();
    let title = match &st.info {
        Some(i) => format!(
            "SEAL swarm replay — {} ({}, {} robots, {} / {} / {})",
            i["run_id"].as_str().unwrap_or(""),
            i["world"].as_str().unwrap_or(""),
            i["robots"].as_u64().unwrap_or(0),
            i["strategy"].as_str().unwrap_or(""),
            i["localization"].as_str().unwrap_or(""),
            i["mapping"].as_str().unwrap_or(""),
        ),
        None => "SEAL swarm replay".to_string(),
    };
    let html = INDEX_TEMPLATE
        .replace("{{TITLE}}", &html_escape(&title))
        .replace("{{EVERY}}", &format!("{every_s}"))
        .replace("{{FRAMES}}", &serde_json::Value::Array(list).to_string());
    let path = dir.join("index.html");
    std::fs::write(&path, html).with_context(|| format!("cannot write {}", path.display()))
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

const INDEX_TEMPLATE: &str = r#"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{{TITLE}}</title>
<style>
body { font-family: sans-serif; margin: 1.5em; color: #222; }
#frame { max-width: 100%; border: 1px solid #bbb; }
#bar { margin: .6em 0; display: flex; gap: .8em; align-items: center; }
#pos { flex: 1; }
p.legend { color: #555; font-size: 90%; }
</style></head>
<body>
<h2>{{TITLE}}</h2>
<div id="bar">
  <button id="play">⏸ pause</button>
  <input id="pos" type="range" min="0" value="0">
  <label>speed <select id="speed">
    <option value="1000">1 frame/s</option><option value="400" selected>2.5 frames/s</option>
    <option value="150">7 frames/s</option></select></label>
  <span id="time"></span>
</div>
<img id="frame" alt="replay frame">
<p class="legend">One frame every {{EVERY}} s of simulated time. Team map: every agent's own
map placed in the world by its true start pose (white free, black walls, light grey
unknown, mid grey true walls not mapped yet). Discs: true robot poses with heading and
trail; ×: each robot's goal, dotted: its planned path; dashed lines: radio links (green
strong, red weak RSSI). Keys: space play/pause, ←/→ step.</p>
<script>
const frames = {{FRAMES}};
const img = document.getElementById("frame"), pos = document.getElementById("pos");
const time = document.getElementById("time"), play = document.getElementById("play");
const speed = document.getElementById("speed");
const cache = frames.map(f => { const i = new Image(); i.src = f.src; return i; });
let k = 0, timer = null;
pos.max = Math.max(0, frames.length - 1);
function show(i) {
  k = (i + frames.length) % frames.length;
  img.src = frames[k].src; pos.value = k;
  time.textContent = frames[k].caption + "  (" + (k + 1) + "/" + frames.length + ")";
}
function start() { stop(); timer = setInterval(() => show(k + 1), +speed.value); play.textContent = "⏸ pause"; }
function stop() { if (timer) clearInterval(timer); timer = null; play.textContent = "▶ play"; }
play.onclick = () => timer ? stop() : start();
pos.oninput = () => { stop(); show(+pos.value); };
speed.onchange = () => { if (timer) start(); };
document.onkeydown = e => {
  if (e.key === " ") { e.preventDefault(); timer ? stop() : start(); }
  if (e.key === "ArrowRight") { stop(); show(k + 1); }
  if (e.key === "ArrowLeft") { stop(); show(k - 1); }
};
if (frames.length) { show(0); start(); }
</script>
</body></html>
"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_titles() {
        assert_eq!(html_escape("a<b>&"), "a&lt;b&gt;&amp;");
        assert!(INDEX_TEMPLATE.contains("{{FRAMES}}"));
    }
}
