//! The evaluation side of the orchestrator: from what a run recorded to its metrics,
//! report and pictures (DESIGN §7–8), and the bench's Table I. Nothing here starts or
//! talks to a process.
//!
//! Module dependencies form a chain (each uses only modules before it):
//!
//! ```text
//! record → placement → maps → ssim → schema → metrics → report → figures → plots → tables
//! ```
//!
//! * [`record`] — what a run collected (the input);
//! * [`placement`] — agents' maps placed in `world` by their true start poses;
//! * [`maps`] — map images on the world grid, map_server PGM+YAML;
//! * [`ssim`] — SSIM (Wang et al. 2004) as DESIGN §7;
//! * [`schema`] — report.json;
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

pub mod figures;
#[cfg(test)]
#[allow(clippy::unwrap_used)]
pub(crate) mod fixtures;
pub mod maps;
pub mod metrics;
pub mod placement;
pub mod plots;
pub mod record;
pub mod report;
pub mod schema;
pub mod ssim;
pub mod tables;

/// Evaluates a finished run and writes its directory: [`report::write_run_dir`], then the
/// plots and (with GP mapping) the GP maps, which are only warned about when they fail.
pub fn evaluate_and_write(
    run_dir: &Path,
    record: &record::RunRecord,
    world: &World,
    gp_maps: bool,
) -> anyhow::Result<schema::Report> {
    let rep = metrics::evaluate(record, world);
    report::write_run_dir(run_dir, record, world, &rep)?;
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
