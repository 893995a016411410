//! The evaluation side of the orchestrator: from what a run recorded to its metrics,
//! report and pictures (DESIGN §7–8), and the bench's Table I. Nothing here starts or
//! talks to a process.
//!
//! Module dependencies form a chain (each uses only modules before it):
//!
//! ```text
//! record → placement → maps → ssim → schema → edt → doorways → seen → mapmetrics
//!        → unexplored → decisions → metrics → report → figures → plots → tables
//! ```
//!
//! * [`record`] — what a run collected (the input);
//! * [`placement`] — agents' maps placed in `world` by their true start poses;
//! * [`maps`] — map images on the world grid, map_server PGM+YAML;
//! * [`ssim`] — SSIM (Wang et al. 2004) as DESIGN §7;
//! * [`schema`] — report.json;
//! * [`edt`] — exact Euclidean distance transform;
//! * [`doorways`] — the true doorways of a world;
//! * [`seen`] — the true walls the lidars saw (a replay of the recorded true poses);
//! * [`mapmetrics`] — map accuracy of a fused map: wall distances, precision / recall,
//!   free IoU, closed doorways, SSIM over the explored area;
//! * [`unexplored`] — the reachable area the team left unexplored;
//! * [`decisions`] — the agents' decision logs counted;
//! * [`frames`] — their decisions about neighbours' frames scored against the truth;
//! * [`metrics`] — every report.json metric from a record and the world;
//! * [`report`] — the run directory (report.json/md, progress.csv, maps, TUM trajectories);
//! * [`figures`] — drawing line plots, image grids and trajectory plots;
//! * [`plots`] — which figures a run and a bench get;
//! * [`tables`] — the bench folder and Table I aggregation.
//!
//! Every image is encoded by [`ipc_types::raster`].

use std::path::Path;

use tracing::warn;
use world_server::world::World;

pub mod decisions;
pub mod doorways;
pub mod edt;
pub mod figures;
#[cfg(test)]
#[allow(clippy::unwrap_used)]
pub(crate) mod fixtures;
pub mod frames;
pub mod lockstep;
pub mod mapmetrics;
pub mod maps;
pub mod metrics;
pub mod placement;
pub mod plots;
pub mod record;
pub mod report;
pub mod schema;
pub mod seen;
pub mod ssim;
pub mod tables;
pub mod unexplored;

/// Evaluates a finished run and writes its directory: the metrics with the agents' decision
/// logs (`logs/decisions-<i>.jsonl`), [`report::write_run_dir`], then the wall-error maps,
/// the plots and (with GP mapping) the GP maps, which are only warned about when they fail.
pub fn evaluate_and_write(
    run_dir: &Path,
    record: &record::RunRecord,
    world: &World,
    gp_maps: bool,
) -> anyhow::Result<schema::Report> {
    let reachable = metrics::reachable_of(record, world);
    let truth = metrics::truth_of(record, world);
    let mut rep = metrics::evaluate_with_truth(record, world, &reachable, &truth);
    let tallies = decisions::read_logs(&run_dir.join("logs"), rep.agents.iter().map(|a| a.id));
    decisions::fill(&mut rep, &tallies);
    frames::fill(&mut rep, &tallies, record);
    report::write_run_dir(run_dir, record, world, &rep)?;
    if let Err(e) = report::wall_error::write_wall_error_maps(run_dir, record, world, &truth) {
        warn!("cannot draw the wall-error maps: {e:#}");
    }
    if let Err(e) = plots::write_run_plots(run_dir, record, world) {
        warn!("cannot draw the run's plots: {e:#}");
    }
    if gp_maps {
        if let Err(e) = plots::write_gp_maps(run_dir, record, world) {
            warn!("cannot draw the GP maps: {e:#}");
        }
    }
    Ok(rep)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::fixtures::{boxed_world, sample_record, stamped};

    #[test]
    fn evaluate_and_write_counts_decisions_and_draws_wall_errors() {
        let world = boxed_world(40, 30, 0.0, 0.0);
        let mut record = sample_record(&world);
        // Agent 1 left its final fused map; both drove a little.
        record.agents[1].fused_map = Some(record.agents[1].map.clone());
        for (k, a) in record.agents.iter_mut().enumerate() {
            let y = 0.5 + 0.5 * k as f64;
            a.truth = vec![stamped(0.0, 0.5, y, 0.0), stamped(0.2, 0.6, y, 0.3)];
        }
        let tmp = tempfile::tempdir().unwrap();
        let logs = tmp.path().join("logs");
        std::fs::create_dir_all(&logs).unwrap();
        std::fs::write(
            logs.join("decisions-1.jsonl"),
            "{\"event\":\"goal\",\"kept\":false,\"source\":\"region\",\"tick\":1}\n\
             {\"event\":\"done\",\"tick\":2}\n",
        )
        .unwrap();
        let rep = evaluate_and_write(tmp.path(), &record, &world, false).unwrap();
        assert!(tmp.path().join("maps/wall-error-1.png").is_file());
        assert!(!tmp.path().join("maps/wall-error-0.png").exists());
        assert_eq!(rep.team.region_goal_share, Some(1.0));
        assert_eq!(rep.agents[1].decisions.done_declarations, Some(1));
        assert_eq!(rep.agents[0].decisions.goal_sources, None);
        assert!(rep.agents[1].map_accuracy.doorways_closed.is_some());
        assert!(rep.team.map_accuracy.wall_recall.is_some());
        let back = schema::Report::load(&tmp.path().join("report.json")).unwrap();
        assert_eq!(back.team.region_goal_share, Some(1.0));
        // (serde_json may read a float back an ulp off.)
        let (a, b) = (&back.agents[1].map_accuracy, &rep.agents[1].map_accuracy);
        assert_eq!(
            (a.wall_f1, a.doorways_closed),
            (b.wall_f1, b.doorways_closed)
        );
        assert!((a.wall_error_m.unwrap() - b.wall_error_m.unwrap()).abs() < 1e-12);
    }
}
