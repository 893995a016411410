//! The figures of a run directory (`plots/`) and of a bench (`figures/`): exploration
//! progress over time (paper Fig. 4 left), localization error over time (Fig. 4 right),
//! final maps side by side (Fig. 3) and true vs estimated trajectories (Fig. 5).

use std::path::{Path, PathBuf};

use anyhow::Result;
use ipc_types::raster::GreyImage;
use ipc_types::Pose2;
use world_server::world::World;

use crate::evaluation::decisions;
use crate::evaluation::figures::{self, AgentPaths, ClosureSegment, LinePlot, Series};
use crate::evaluation::maps::render_ground_truth;
use crate::evaluation::record::{ProgressSample, RunRecord};
use crate::evaluation::report::csv::{read_progress, ProgressRow};

/// Continuous pixel coordinates of a world point on an image rendered on the world grid
/// (top row = largest y).
pub fn world_to_pixel(world: &World) -> impl Fn(f64, f64) -> (f64, f64) + '_ {
    move |x, y| {
        let c = (x - world.origin_x_m) / world.resolution_m;
        let r = world.height as f64 - (y - world.origin_y_m) / world.resolution_m;
        (c, r)
    }
}

/// `plots/progress.png`, `plots/localization.png`, `plots/trajectories.png` of one run.
pub fn write_run_plots(dir: &Path, record: &RunRecord, world: &World) -> Result<()> {
    let plots = dir.join("plots");
    std::fs::create_dir_all(&plots)?;
    let title = format!(
        "{} · {} · {} · {} robots · seed {}",
        record.run.world,
        record.run.strategy,
        record.run.localization,
        record.run.robots,
        record.run.seed
    );
    let mut progress = vec![Series {
        label: "team".into(),
        points: record
            .progress
            .iter()
            .map(|p| (p.sim_time_s, p.explored_fraction * 100.0))
            .collect(),
    }];
    for a in &record.agents {
        progress.push(Series {
            label: format!("agent {} alone", a.id),
            points: record
                .progress
                .iter()
                .filter_map(|p| {
                    p.agent_explored_fraction
                        .get(a.id)
                        .map(|f| (p.sim_time_s, f * 100.0))
                })
                .collect(),
        });
    }
    figures::write_line_plot(
        &plots.join("progress.png"),
        &LinePlot {
            title: format!("Explored area — {title}"),
            x_label: "simulated time (s)".into(),
            y_label: "explored (% of reachable free area)".into(),
            series: progress,
            y_range: Some((0.0, 100.0)),
        },
    )?;
    let errors = per_agent_series(record, |p| &p.agent_pose_error_m);
    figures::write_line_plot(
        &plots.join("localization.png"),
        &LinePlot {
            title: format!("Own-pose error ({}) — {title}", record.run.localization),
            x_label: "simulated time (s)".into(),
            y_label: "position error (m)".into(),
            series: errors,
            y_range: None,
        },
    )?;
    let relative = per_agent_series(record, |p| &p.agent_relative_error_m);
    figures::write_line_plot(
        &plots.join("relative-localization.png"),
        &LinePlot {
            title: format!(
                "Neighbour-position error ({}) — {title}",
                record.run.localization
            ),
            x_label: "simulated time (s)".into(),
            y_label: "relative position error (m)".into(),
            series: relative,
            y_range: None,
        },
    )?;
    let paths: Vec<AgentPaths> = record
        .agents
        .iter()
        .map(|a| {
            let start = record.starts.get(a.id).copied().unwrap_or(Pose2::IDENTITY);
            (
                format!("agent {}", a.id),
                a.truth.iter().map(|s| (s.pose.x_m, s.pose.y_m)).collect(),
                a.estimate_odom
                    .iter()
                    .map(|s| {
                        let w = start.compose(&s.pose);
                        (w.x_m, w.y_m)
                    })
                    .collect(),
            )
        })
        .collect();
    let closures = closure_segments(dir, record);
    let what = if closures.is_empty() {
        String::new()
    } else {
        ", loop closures (magenta)".to_string()
    };
    figures::write_trajectory_plot_with_closures(
        &plots.join("trajectories.png"),
        &format!("True (solid) and estimated (dashed) paths{what} — {title}"),
        &render_ground_truth(world),
        world_to_pixel(world),
        &paths,
        &closures,
    )?;
    Ok(())
}

/// The accepted loop closures of every agent's decision log (`logs/decisions-<i>.jsonl`),
/// placed in `world` by the agent's true start pose as its estimated path is.
fn closure_segments(dir: &Path, record: &RunRecord) -> Vec<ClosureSegment> {
    let ids: Vec<usize> = record.agents.iter().map(|a| a.id).collect();
    let tallies = decisions::read_logs(&dir.join("logs"), ids.iter().copied());
    let mut out = Vec::new();
    for (id, tally) in ids.iter().zip(tallies) {
        let start = record.starts.get(*id).copied().unwrap_or(Pose2::IDENTITY);
        let place = |(x, y): (f64, f64)| start.transform_point(x, y);
        for (a, b) in tally.map(|t| t.closure_lines).unwrap_or_default() {
            out.push((place(a), place(b)));
        }
    }
    out
}

/// One series per agent of an optional per-agent progress column over simulated time.
fn per_agent_series(
    record: &RunRecord,
    column: impl Fn(&ProgressSample) -> &Vec<Option<f64>>,
) -> Vec<Series> {
    record
        .agents
        .iter()
        .map(|a| Series {
            label: format!("agent {}", a.id),
            points: record
                .progress
                .iter()
                .filter_map(|p| {
                    column(p)
                        .get(a.id)
                        .copied()
                        .flatten()
                        .map(|e| (p.sim_time_s, e))
                })
                .collect(),
        })
        .collect()
}

/// Mean over runs of a per-run time series, sampled every `step_s`; a run that ended holds
/// its last value (it finished: its area no longer grows).
pub fn mean_series(runs: &[Vec<(f64, f64)>], step_s: f64) -> Vec<(f64, f64)> {
    let end = runs
        .iter()
        .filter_map(|r| r.last().map(|p| p.0))
        .fold(0.0f64, f64::max);
    let mut out = Vec::new();
    let mut t = 0.0;
    while t <= end + 1e-9 && !runs.is_empty() {
        let mut sum = 0.0;
        let mut n = 0usize;
        for r in runs {
            // Last sample at or before t.
            if let Some(p) = r.iter().take_while(|p| p.0 <= t + 1e-9).last() {
                sum += p.1;
                n += 1;
            }
        }
        if n > 0 {
            out.push((t, sum / n as f64));
        }
        t += step_s;
    }
    out
}

/// Mean-over-trials series of one method for the bench's three line plots.
struct MethodSeries {
    progress: Series,
    errors: Series,
    relative: Series,
}

/// Reads the progress.csv of every run of `method` and averages each column over the runs
/// that have it (a run holds its last value once it ended).
fn method_series(method: &str, runs: &[PathBuf]) -> MethodSeries {
    let series: Vec<Vec<ProgressRow>> = runs
        .iter()
        .map(|r| read_progress(&r.join("progress.csv")))
        .collect();
    let explored: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|s| s.iter().map(|p| (p.t_s, p.explored * 100.0)).collect())
        .collect();
    // Per run, the points where `value` is known; runs without any are left out.
    let known = |value: fn(&ProgressRow) -> Option<f64>| -> Vec<Vec<(f64, f64)>> {
        series
            .iter()
            .map(|s| {
                s.iter()
                    .filter_map(|p| value(p).map(|e| (p.t_s, e)))
                    .collect()
            })
            .filter(|s: &Vec<(f64, f64)>| !s.is_empty())
            .collect()
    };
    let (err, rel) = (known(|p| p.pose_error_m), known(|p| p.relative_error_m));
    MethodSeries {
        progress: Series {
            label: format!("{method} ({} runs)", runs.len()),
            points: mean_series(&explored, 5.0),
        },
        errors: Series {
            label: format!("{method} ({} runs)", err.len()),
            points: mean_series(&err, 5.0),
        },
        relative: Series {
            label: format!("{method} ({} runs)", rel.len()),
            points: mean_series(&rel, 5.0),
        },
    }
}

/// One bench column's runs in one world, for the bench figures.
#[derive(Debug, Clone)]
pub struct BenchSeries {
    /// The column's heading (its stack, and the paper's name under `--protocol paper`).
    pub label: String,
    /// File-name key of the column ([`crate::evaluation::tables::Stack::slug`]).
    pub slug: String,
    /// Run folders, sorted (the first is "trial 1" of the figures).
    pub runs: Vec<PathBuf>,
}

/// The maps of a column's first trial for the bench's map grid (team map and, with GP
/// mapping, the team's GP belief: Fig. 3), and a copy of its trajectory plot (Fig. 5).
fn first_trial_maps(
    figs: &Path,
    world_label: &str,
    column: &BenchSeries,
    first: &Path,
    maps: &mut Vec<(String, GreyImage)>,
) -> Result<()> {
    let label = &column.label;
    if let Ok(img) = GreyImage::read_pgm(&first.join("maps/team.pgm")) {
        maps.push((format!("{label} (team map, trial 1)"), img));
    }
    // Fig. 3's SEAL belief map (GP mapping only): white where the team's GP is sure.
    if let Ok(img) = GreyImage::read_pgm(&first.join("maps/gp-belief-team.pgm")) {
        maps.push((format!("{label} (GP belief, trial 1)"), img));
    }
    // Fig. 5: true and estimated paths of the column's first trial, as that run drew them.
    let traj = first.join("plots/trajectories.png");
    if traj.exists() {
        std::fs::copy(
            &traj,
            figs.join(format!("trajectories-{world_label}-{}.png", column.slug)),
        )?;
    }
    Ok(())
}

/// Figures of a bench for one world: progress, own-pose error and neighbour-position error
/// per column (mean over trials), the final team maps and team GP belief maps of trial 1
/// per column next to the ground truth, and trial 1's trajectories per column
/// (`trajectories-<world>-<strategy>_<localization>_<mapping>.png`).
pub fn write_bench_figures(
    dir: &Path,
    world_label: &str,
    world: Option<&World>,
    columns: &[BenchSeries],
) -> Result<()> {
    let figs = dir.join("figures");
    std::fs::create_dir_all(&figs)?;
    let (mut progress, mut errors, mut relative) = (Vec::new(), Vec::new(), Vec::new());
    let mut maps: Vec<(String, GreyImage)> = Vec::new();
    if let Some(w) = world {
        maps.push(("ground truth".into(), render_ground_truth(w)));
    }
    for column in columns {
        let m = method_series(&column.label, &column.runs);
        progress.push(m.progress);
        errors.push(m.errors);
        relative.push(m.relative);
        if let Some(first) = column.runs.first() {
            first_trial_maps(&figs, world_label, column, first, &mut maps)?;
        }
    }
    figures::write_line_plot(
        &figs.join(format!("progress-{world_label}.png")),
        &LinePlot {
            title: format!("Exploration progress — {world_label} (mean over trials)"),
            x_label: "simulated time (s)".into(),
            y_label: "explored (% of reachable free area)".into(),
            series: progress,
            y_range: Some((0.0, 100.0)),
        },
    )?;
    figures::write_line_plot(
        &figs.join(format!("localization-{world_label}.png")),
        &LinePlot {
            title: format!("Own-pose error — {world_label} (mean over agents and trials)"),
            x_label: "simulated time (s)".into(),
            y_label: "position error (m)".into(),
            series: errors,
            y_range: None,
        },
    )?;
    figures::write_line_plot(
        &figs.join(format!("relative-localization-{world_label}.png")),
        &LinePlot {
            title: format!(
                "Neighbour-position error — {world_label} (mean over agents and trials)"
            ),
            x_label: "simulated time (s)".into(),
            y_label: "relative position error (m)".into(),
            series: relative,
            y_range: None,
        },
    )?;
    if !maps.is_empty() {
        let cols = maps.len().min(3);
        figures::write_image_grid(
            &figs.join(format!("maps-{world_label}.png")),
            &format!("Final maps — {world_label}"),
            &maps,
            cols,
        )?;
    }
    Ok(())
}

/// SEAL's GP maps of every agent (paper Fig. 3): `maps/gp-mean-<i>.png` (μ from −1 free,
/// white, to +1 occupied, black), `maps/gp-variance-<i>.png` (σ²/σ²_prior, black = certain,
/// white = prior) and `maps/gp-belief-<i>.png` (b = 1 − σ²/σ²_prior, white = explored), in
/// `world` on the world grid, from the agents' own shared GP tiles. Returns how many agents
/// had GP tiles.
pub fn write_gp_maps(dir: &Path, record: &RunRecord, world: &World) -> Result<usize> {
    let maps = dir.join("maps");
    std::fs::create_dir_all(&maps)?;
    let mut written = 0;
    // The team's belief: per pixel the largest of the agents' beliefs.
    let mut team_belief = GreyImage::filled(world.width, world.height, 0);
    for a in &record.agents {
        if a.map.gp.is_empty() {
            continue;
        }
        let Some(start) = record.starts.get(a.id).copied() else {
            continue;
        };
        let odom_from_world = start.inverse();
        let mut mean = GreyImage::filled(world.width, world.height, 128);
        let mut var = GreyImage::filled(world.width, world.height, 255);
        let mut belief = GreyImage::filled(world.width, world.height, 0);
        for row in 0..world.height {
            let cy = (world.height - 1 - row) as i64;
            for col in 0..world.width {
                let (x, y) = world.cell_center(col as i64, cy);
                let (ox, oy) = odom_from_world.transform_point(x, y);
                if let Some((mu, v)) = a.map.gp_at(ox, oy) {
                    let i = row * world.width + col;
                    let b = ((1.0 - v.clamp(0.0, 1.0)) * 255.0).round() as u8;
                    mean.as_bytes_mut()[i] = ((1.0 - mu.clamp(-1.0, 1.0)) * 127.5).round() as u8;
                    var.as_bytes_mut()[i] = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
                    belief.as_bytes_mut()[i] = b;
                    let team = &mut team_belief.as_bytes_mut()[i];
                    *team = (*team).max(b);
                }
            }
        }
        mean.save_png(&maps.join(format!("gp-mean-{}.png", a.id)))?;
        var.save_png(&maps.join(format!("gp-variance-{}.png", a.id)))?;
        belief.save_png(&maps.join(format!("gp-belief-{}.png", a.id)))?;
        written += 1;
    }
    if written > 0 {
        team_belief.save_png(&maps.join("gp-belief-team.png"))?;
        team_belief.save_pgm(&maps.join("gp-belief-team.pgm"))?;
    }
    Ok(written)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::fixtures::{boxed_world, sample_record};

    #[test]
    fn gp_maps_show_a_gp_tile_where_it_is() {
        use ipc_types::tiles::{Tile, TileEncoding, GP_TILE_AREA};
        let world = boxed_world(40, 40, 0.0, 0.0);
        let mut record = sample_record(&world);
        record.agents.truncate(1);
        record.starts = vec![Pose2::IDENTITY];
        // One GP tile at the odom origin (1.6 m square): occupied (mean byte 254) and
        // certain (variance byte 0).
        let mut data = vec![254u8; GP_TILE_AREA];
        data.extend(vec![0u8; GP_TILE_AREA]);
        let mut store = ipc_types::tiles::TileStore::default();
        assert!(store.insert(&Tile {
            tx: 0,
            ty: 0,
            version: 1,
            encoding: TileEncoding::GpMeanVarU8 as u8,
            data,
        }));
        record.agents[0].map = store;
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(write_gp_maps(dir.path(), &record, &world).unwrap(), 1);
        let read = |name: &str| {
            let f = std::fs::File::open(dir.path().join("maps").join(name)).unwrap();
            let mut r = png::Decoder::new(std::io::BufReader::new(f))
                .read_info()
                .unwrap();
            let mut buf = vec![0; r.output_buffer_size()];
            r.next_frame(&mut buf).unwrap();
            buf
        };
        let (mean, var) = (read("gp-mean-0.png"), read("gp-variance-0.png"));
        // World cell (5, 5) (0.25 m, 0.25 m) is inside the tile: black mean, black variance;
        // cell (35, 35) (1.75 m) is outside: prior grey / white.
        let px = |img: &[u8], cx: usize, cy: usize| img[(world.height - 1 - cy) * world.width + cx];
        assert!(px(&mean, 5, 5) < 10 && px(&var, 5, 5) < 10);
        assert_eq!(px(&mean, 35, 35), 128);
        assert_eq!(px(&var, 35, 35), 255);
        // The team belief (the bench's Fig. 3 panel) is white where the agent was sure.
        let team = GreyImage::read_pgm(&dir.path().join("maps/gp-belief-team.pgm")).unwrap();
        assert!(team.get(5, world.height - 1 - 5).unwrap() > 245);
        assert_eq!(team.get(35, world.height - 1 - 35), Some(0));
    }

    /// The run's trajectory plot draws the accepted closures of the decision logs, placed
    /// by the agent's true start: magenta pixels with a closure logged, none without.
    #[test]
    fn run_trajectory_plot_draws_logged_closures() {
        let world = boxed_world(60, 60, 0.0, 0.0);
        let mut record = sample_record(&world);
        record.agents.truncate(1);
        record.starts = vec![Pose2::new(1.0, 1.0, 0.0)];
        let dir = tempfile::tempdir().unwrap();
        let magenta = |dir: &Path| {
            let f = std::fs::File::open(dir.join("plots/trajectories.png")).unwrap();
            let mut r = png::Decoder::new(std::io::BufReader::new(f))
                .read_info()
                .unwrap();
            let mut buf = vec![0; r.output_buffer_size()];
            let info = r.next_frame(&mut buf).unwrap();
            let ch = info.color_type.samples();
            buf[..info.buffer_size()]
                .chunks(ch)
                .filter(|p| p[..3] == figures::CLOSURE_COLOUR)
                .count()
        };
        write_run_plots(dir.path(), &record, &world).unwrap();
        assert_eq!(magenta(dir.path()), 0);
        std::fs::create_dir_all(dir.path().join("logs")).unwrap();
        std::fs::write(
            dir.path().join("logs/decisions-0.jsonl"),
            "{\"event\":\"loop-closure\",\"tick\":9,\"accepted\":true,\"old_x_m\":0.0,\
             \"old_y_m\":0.0,\"new_x_m\":1.5,\"new_y_m\":1.0}\n\
             {\"event\":\"loop-closure\",\"tick\":9,\"accepted\":false,\"old_x_m\":0.0,\
             \"old_y_m\":1.5,\"new_x_m\":1.5,\"new_y_m\":1.5}\n",
        )
        .unwrap();
        write_run_plots(dir.path(), &record, &world).unwrap();
        let n = magenta(dir.path());
        assert!(n > 100, "{n} closure pixels");
    }

    #[test]
    fn mean_series_holds_finished_runs() {
        let a = vec![(0.0, 0.0), (10.0, 50.0), (20.0, 100.0)];
        let b = vec![(0.0, 0.0), (10.0, 100.0)];
        let m = mean_series(&[a, b], 10.0);
        assert_eq!(m, vec![(0.0, 0.0), (10.0, 75.0), (20.0, 100.0)]);
    }
}
