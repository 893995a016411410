//! The run directory (DESIGN §8, the report contract): report.json, report.md, config.json,
//! progress.csv, maps/, trajectories/. `logs/` belongs to the supervisor and is left alone.
//! The writers of each text format are beside this file (`markdown`, `csv`, `tum`); the map
//! images come from [`crate::evaluation::maps`], the wall-error pictures from
//! [`wall_error`].

pub mod csv;
pub mod markdown;
pub mod robustness;
pub mod tum;
pub mod wall_error;

use std::path::Path;

use anyhow::Context;
use world_server::world::World;

use crate::evaluation::maps;
use crate::evaluation::placement::{placed_maps, start_of};
use crate::evaluation::record::RunRecord;
use crate::evaluation::schema::Report;

pub use markdown::{render_markdown, summary_table};

/// Writes `path` atomically (temporary file + rename), so readers never see half a file.
fn write_atomic(path: &Path, contents: &[u8]) -> anyhow::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, contents).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
}

/// Writes the run directory (everything but `logs/`): report.json, config.json, report.md,
/// progress.csv, maps/{ground_truth,team,agent-<id>}.{png,pgm,yaml},
/// trajectories/agent-<id>-{truth,estimate}.tum. An agent whose true start is unknown gets
/// neither a map nor an estimate file (they cannot be placed in `world`).
pub fn write_run_dir(
    dir: &Path,
    record: &RunRecord,
    world: &World,
    report: &Report,
) -> anyhow::Result<()> {
    let maps_dir = dir.join("maps");
    let traj_dir = dir.join("trajectories");
    for d in [dir, &maps_dir, &traj_dir] {
        std::fs::create_dir_all(d)
            .with_context(|| format!("cannot create run directory {}", d.display()))?;
    }

    write_atomic(&dir.join("report.json"), report.to_json_pretty().as_bytes())?;
    let config = serde_json::to_string_pretty(&record.config).context("config.json")?;
    write_atomic(&dir.join("config.json"), config.as_bytes())?;
    write_atomic(&dir.join("report.md"), render_markdown(report).as_bytes())?;
    write_atomic(
        &dir.join("progress.csv"),
        csv::progress_csv(record).as_bytes(),
    )?;

    maps::write_map_files(
        &maps::render_ground_truth(world),
        &maps_dir,
        "ground_truth",
        world,
    )?;
    maps::write_map_files(
        &maps::render_team_map(world, &placed_maps(record)),
        &maps_dir,
        "team",
        world,
    )?;
    for agent in &record.agents {
        let truth_path = traj_dir.join(format!("agent-{}-truth.tum", agent.id));
        tum::write_tum(&truth_path, &agent.truth, &ipc_types::Pose2::IDENTITY)?;
        match start_of(record, agent.id) {
            Some(start) => {
                maps::write_map_files(
                    &maps::render_agent_map(world, &agent.map, start),
                    &maps_dir,
                    &format!("agent-{}", agent.id),
                    world,
                )?;
                // The map `map_ssim` scores: the agent's own final fused map.
                if let Some(fused) = &agent.fused_map {
                    maps::write_map_files(
                        &maps::render_agent_map(world, fused, start),
                        &maps_dir,
                        &format!("fused-{}", agent.id),
                        world,
                    )?;
                }
                let est_path = traj_dir.join(format!("agent-{}-estimate.tum", agent.id));
                tum::write_tum(&est_path, &agent.estimate_odom, &start)?;
            }
            None => tracing::warn!(
                agent = agent.id,
                "no true start pose: its map and estimate cannot be placed in world"
            ),
        }
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::fixtures::{boxed_world, flood, sample_record};
    use crate::evaluation::metrics::evaluate_with_reachable;
    use ipc_types::raster::GreyImage;

    /// serde_json's default float parsing may be off by an ulp: compare with a tolerance.
    fn assert_close(a: &Report, b: &Report) {
        fn close(a: &serde_json::Value, b: &serde_json::Value) -> bool {
            use serde_json::Value as V;
            match (a, b) {
                (V::Number(x), V::Number(y)) => match (x.as_f64(), y.as_f64()) {
                    (Some(x), Some(y)) => (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1.0),
                    _ => x == y,
                },
                (V::Array(x), V::Array(y)) => {
                    x.len() == y.len() && x.iter().zip(y).all(|(x, y)| close(x, y))
                }
                (V::Object(x), V::Object(y)) => {
                    x.len() == y.len()
                        && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| close(v, w)))
                }
                _ => a == b,
            }
        }
        let (va, vb) = (
            serde_json::to_value(a).unwrap(),
            serde_json::to_value(b).unwrap(),
        );
        assert!(close(&va, &vb), "{va:#}\n!=\n{vb:#}");
    }

    #[test]
    fn report_json_has_every_design_field() {
        let world = boxed_world(10, 10, 0.0, 0.0);
        let record = sample_record(&world);
        let report = evaluate_with_reachable(&record, &world, &flood(&world, &[(0.25, 0.25)]));
        let v: serde_json::Value = serde_json::from_str(&report.to_json_pretty()).unwrap();
        for key in [
            "world",
            "robots",
            "seed",
            "strategy",
            "localization",
            "mapping",
            "sim_time_s",
            "wall_time_s",
            "real_time_factor",
            "finished",
            "run_id",
            "end_reason",
        ] {
            assert!(v["run"].get(key).is_some(), "run.{key}");
        }
        for key in [
            "explored_fraction",
            "map_ssim",
            "mapping_time_s",
            "time_to_90_s",
            "total_distance_m",
            "ate_m",
            "ale_m",
            "ale_coverage",
            "collisions",
            "restarts",
            "lidar_coverage_fraction",
            "wall_error_m",
            "wall_error_p95_m",
            "wall_error_map_to_truth_m",
            "wall_error_truth_to_map_m",
            "wall_precision",
            "wall_recall",
            "wall_f1",
            "free_iou",
            "false_free_fraction",
            "doorways_closed",
            "doorways_total",
            "doorways",
            "map_ssim_explored",
            "unexplored_reachable_fraction",
            "unexplored_regions",
            "unexplored_region_count",
            "goal_sources",
            "goals_total",
            "drops",
            "done_declarations",
            "resumptions",
            "recoveries",
            "loop_closures_accepted",
            "loop_closures_rejected",
            "decision_log_malformed_lines",
            "region_goal_share",
        ] {
            assert!(v["team"].get(key).is_some(), "team.{key}");
        }
        assert!(v["team"]["map_ssim"].is_null());
        assert!((v["team"]["ale_m"].as_f64().unwrap() - 0.3).abs() < 1e-12);
        assert_eq!(v["team"]["ale_coverage"].as_f64(), Some(0.25));
        assert!(v["team"]["time_to_90_s"].is_null());
        for a in v["agents"].as_array().unwrap() {
            for key in [
                "id",
                "pid",
                "pids",
                "restarts",
                "peak_rss_mb",
                "peak_anon_rss_mb",
                "cpu_percent_realtime",
                "bytes_sent",
                "bytes_received",
                "max_envelope_bytes",
                "envelopes_rejected",
                "distance_m",
                "collisions",
                "ate_m",
                "final_state",
                "wall_error_m",
                "wall_f1",
                "free_iou",
                "doorways_closed",
                "map_ssim_explored",
                "goal_sources",
                "drops",
                "done_declarations",
            ] {
                assert!(a.get(key).is_some(), "agents[].{key}");
            }
        }
        for key in ["pid", "peak_rss_mb", "cpu_percent_realtime"] {
            assert!(v["world_server"].get(key).is_some(), "world_server.{key}");
        }
        assert!(v["world_server"]["cpu_percent_realtime"].is_null());
        assert_eq!(v["world_server"]["pid"], 42);
        let back: Report = serde_json::from_value(v).unwrap();
        assert_close(&back, &report);
    }

    #[test]
    fn report_loads_with_nulls_for_plain_numbers() {
        let world = boxed_world(4, 4, 0.0, 0.0);
        let mut record = sample_record(&world);
        record.run.sim_time_s = f64::NAN;
        let report = evaluate_with_reachable(&record, &world, &[]);
        let mut v: serde_json::Value = serde_json::from_str(&report.to_json_pretty()).unwrap();
        v["team"]["total_distance_m"] = serde_json::Value::Null;
        let back: Report = serde_json::from_value(v).unwrap();
        assert!(back.team.total_distance_m.is_nan());
        assert_eq!(back.run.sim_time_s, 0.0);
    }

    #[test]
    fn write_run_dir_produces_every_file() {
        let world = boxed_world(20, 20, 0.0, 0.0);
        let mut record = sample_record(&world);
        // Agent 1 left a final fused map (its own map, for the test); agent 0 none.
        record.agents[1].fused_map = Some(record.agents[1].map.clone());
        let report = evaluate_with_reachable(&record, &world, &flood(&world, &[(0.25, 0.25)]));
        assert!(report.agents[1].map_ssim.is_some() && report.agents[0].map_ssim.is_none());
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("run");
        std::fs::create_dir_all(dir.join("logs")).unwrap();
        std::fs::write(dir.join("logs/agent-0.jsonl"), "{}\n").unwrap();
        write_run_dir(&dir, &record, &world, &report).unwrap();
        let mut expected = vec![
            "report.json".to_string(),
            "config.json".into(),
            "report.md".into(),
            "progress.csv".into(),
        ];
        for stem in ["ground_truth", "team", "agent-0", "agent-1", "fused-1"] {
            for ext in ["png", "pgm", "yaml"] {
                expected.push(format!("maps/{stem}.{ext}"));
            }
        }
        assert!(!dir.join("maps/fused-0.png").exists());
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
        assert!(md.contains("maps/fused-1.png") && !md.contains("maps/fused-0.png"));
        for i in 0..2 {
            expected.push(format!("trajectories/agent-{i}-truth.tum"));
            expected.push(format!("trajectories/agent-{i}-estimate.tum"));
        }
        for f in &expected {
            assert!(dir.join(f).is_file(), "missing {f}");
        }
        assert_eq!(
            std::fs::read_to_string(dir.join("logs/agent-0.jsonl")).unwrap(),
            "{}\n"
        );
        let loaded = Report::load(&dir.join("report.json")).unwrap();
        assert_close(&loaded, &report);
        let gt = GreyImage::read_pgm(&dir.join("maps/ground_truth.pgm")).unwrap();
        assert_eq!((gt.width(), gt.height()), (20, 20));
        let config: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("config.json")).unwrap())
                .unwrap();
        assert_eq!(config["robots"], 2);
        // No leftover temporary files.
        assert!(std::fs::read_dir(&dir).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .ends_with(".tmp")));
    }

    #[test]
    fn write_run_dir_with_zero_agents() {
        let world = boxed_world(4, 4, 0.0, 0.0);
        let mut record = sample_record(&world);
        record.agents.clear();
        record.starts.clear();
        record.progress.clear();
        record.run.sim_time_s = 0.0;
        let report = evaluate_with_reachable(&record, &world, &[]);
        let tmp = tempfile::tempdir().unwrap();
        write_run_dir(tmp.path(), &record, &world, &report).unwrap();
        assert!(tmp.path().join("maps/team.png").is_file());
        assert!(!summary_table(&report).is_empty());
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod builtin_tests {
    use super::*;
    use crate::evaluation::fixtures::{flood, sample_record, store_with};
    use crate::evaluation::metrics::evaluate;
    use ipc_types::raster::GreyImage;
    use ipc_types::Pose2;

    #[test]
    fn bookstore_run_dir_end_to_end() {
        let Ok(world) = World::builtin("bookstore") else {
            panic!("bookstore must load");
        };
        let mut record = sample_record(&world);
        record.starts = vec![Pose2::new(0.5, 1.7, 0.0), Pose2::new(0.5, 2.5, 0.0)];
        // Agent 0 saw a 1 m disc around its start (free); agent 1 nothing.
        let cells: Vec<(i64, i64)> = (-20..20)
            .flat_map(|x| (-20..20).map(move |y| (x, y)))
            .filter(|&(x, y)| x * x + y * y <= 400)
            .collect();
        record.agents[0].map = store_with(&cells, -20);
        record.agents[1].map = Default::default();
        let from: Vec<(f64, f64)> = record.starts.iter().map(|p| (p.x_m, p.y_m)).collect();
        assert_eq!(world.reachable_free(&from), flood(&world, &from));
        let report = evaluate(&record, &world);
        assert!(report.team.explored_fraction > 0.0 && report.team.explored_fraction < 0.5);
        assert_eq!(report.agents[1].explored_fraction, Some(0.0));
        let tmp = tempfile::tempdir().unwrap();
        write_run_dir(tmp.path(), &record, &world, &report).unwrap();
        let gt = GreyImage::read_pgm(&tmp.path().join("maps/ground_truth.pgm")).unwrap();
        assert_eq!((gt.width(), gt.height()), (world.width, world.height));
        let team = GreyImage::read_pgm(&tmp.path().join("maps/team.pgm")).unwrap();
        let free = team.pixels().filter(|&p| p == maps::FREE).count();
        assert!(free > 1000, "{free}");
        if let Ok(out) = std::env::var("SEAL_REPORT_TEST_OUT") {
            write_run_dir(Path::new(&out), &record, &world, &report).unwrap();
        }
    }
}
