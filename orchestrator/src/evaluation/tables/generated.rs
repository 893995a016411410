//! The summary over all generated worlds (issue 12, item 6.2): per column the mean ± std
//! over the worlds of each world's trial mean (mapping time, distance), the finished runs,
//! the mean explored area, and a paired comparison with the first column (the reference,
//! SEAL by default): per world the ratio column ÷ reference, how many worlds the column
//! beats or loses against the reference, and the geometric mean of the ratios.

use serde::{Deserialize, Serialize};

use super::rows::mean_std;
use super::stacks::Column;
use super::FoundRun;

/// A generated world of the bench (from the `building.json` next to its map).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneratedWorld {
    pub name: String,
    pub style: String,
    /// The generator's seed.
    pub seed: u64,
}

/// Mean ± std over the worlds that have a value, and how many that is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OverWorlds {
    pub mean: Option<f64>,
    pub std: Option<f64>,
    pub worlds: usize,
}

impl OverWorlds {
    fn of(per_world: &[Option<f64>]) -> OverWorlds {
        let v: Vec<f64> = per_world.iter().flatten().copied().collect();
        let (mean, std) = mean_std(&v);
        OverWorlds {
            mean,
            std,
            worlds: v.len(),
        }
    }
}

/// A paired comparison of a lower-is-better value with the reference column over the
/// worlds where both have one (and the reference's is positive).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Paired {
    /// Worlds with a ratio.
    pub worlds: usize,
    /// Worlds where the column's value is below the reference's (ratio < 1).
    pub wins: usize,
    /// Worlds where it is above (ratio > 1).
    pub losses: usize,
    pub ties: usize,
    /// exp(mean ln ratio); `None` without paired worlds.
    pub geometric_mean_ratio: Option<f64>,
}

/// Per world the ratio `other ÷ reference` (`None` where either is missing or the
/// reference is not positive), and the paired summary of those ratios.
pub fn paired(reference: &[Option<f64>], other: &[Option<f64>]) -> (Vec<Option<f64>>, Paired) {
    let ratios: Vec<Option<f64>> = reference
        .iter()
        .zip(other)
        .map(|(r, o)| match (r, o) {
            (Some(r), Some(o)) if *r > 0.0 && *o >= 0.0 => Some(o / r),
            _ => None,
        })
        .collect();
    let known: Vec<f64> = ratios.iter().flatten().copied().collect();
    let tol = 1e-9;
    // A zero ratio has no logarithm: the geometric mean is then 0.
    let geometric_mean_ratio = (!known.is_empty()).then(|| {
        if known.contains(&0.0) {
            0.0
        } else {
            (known.iter().map(|q| q.ln()).sum::<f64>() / known.len() as f64).exp()
        }
    });
    let summary = Paired {
        worlds: known.len(),
        wins: known.iter().filter(|&&q| q < 1.0 - tol).count(),
        losses: known.iter().filter(|&&q| q > 1.0 + tol).count(),
        ties: known.iter().filter(|&&q| (q - 1.0).abs() <= tol).count(),
        geometric_mean_ratio,
    };
    (ratios, summary)
}

/// One column of the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ColumnSummary {
    pub column: String,
    /// Generated worlds with at least one run of this column.
    pub worlds_with_runs: usize,
    pub runs: usize,
    pub finished: usize,
    pub mapping_time_s: OverWorlds,
    pub total_distance_m: OverWorlds,
    /// Mean over the worlds of the trial-mean explored area, %.
    pub explored_percent: OverWorlds,
    /// `None` for the reference column itself.
    pub mapping_time_vs_reference: Option<Paired>,
    pub distance_vs_reference: Option<Paired>,
}

/// The ratios of one world, one per column (the reference's own are 1 where it has a value).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldRatios {
    pub world: GeneratedWorld,
    pub mapping_time_ratio: Vec<Option<f64>>,
    pub distance_ratio: Vec<Option<f64>>,
}

/// The summary over all generated worlds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneratedSummary {
    pub worlds: Vec<GeneratedWorld>,
    pub columns: Vec<String>,
    /// The reference column (the first).
    pub reference: String,
    pub per_column: Vec<ColumnSummary>,
    pub per_world: Vec<WorldRatios>,
}

/// Per world, the mean over the column's runs in it of `read`.
fn per_world(
    worlds: &[GeneratedWorld],
    column: &Column,
    runs: &[&FoundRun],
    read: impl Fn(&serde_json::Value) -> Option<f64>,
) -> Vec<Option<f64>> {
    worlds
        .iter()
        .map(|w| {
            let v: Vec<f64> = runs
                .iter()
                .filter(|r| r.world == w.name && r.stack == column.stack)
                .filter_map(|r| read(&r.report).filter(|x| x.is_finite()))
                .collect();
            mean_std(&v).0
        })
        .collect()
}

/// The summary over the runs' generated worlds; `None` when no run is on one.
pub fn generated_summary(columns: &[Column], runs: &[&FoundRun]) -> Option<GeneratedSummary> {
    let mut worlds: Vec<GeneratedWorld> = Vec::new();
    for r in runs {
        if let Some(g) = &r.generated {
            if !worlds.iter().any(|w| w.name == g.name) {
                worlds.push(g.clone());
            }
        }
    }
    if worlds.is_empty() || columns.is_empty() {
        return None;
    }
    worlds.sort_by(|a, b| a.name.cmp(&b.name));
    let gen_runs: Vec<&FoundRun> = runs
        .iter()
        .copied()
        .filter(|r| r.generated.is_some())
        .collect();
    let time = |r: &serde_json::Value| r["team"]["mapping_time_s"].as_f64();
    let dist = |r: &serde_json::Value| r["team"]["total_distance_m"].as_f64();
    let explored =
        |r: &serde_json::Value| r["team"]["explored_fraction"].as_f64().map(|f| f * 100.0);
    let times: Vec<Vec<Option<f64>>> = columns
        .iter()
        .map(|c| per_world(&worlds, c, &gen_runs, time))
        .collect();
    let dists: Vec<Vec<Option<f64>>> = columns
        .iter()
        .map(|c| per_world(&worlds, c, &gen_runs, dist))
        .collect();
    let mut per_column = Vec::new();
    let mut time_ratios = Vec::new();
    let mut dist_ratios = Vec::new();
    for (i, c) in columns.iter().enumerate() {
        let of: Vec<&&FoundRun> = gen_runs.iter().filter(|r| r.stack == c.stack).collect();
        let (tr, tp) = paired(&times[0], &times[i]);
        let (dr, dp) = paired(&dists[0], &dists[i]);
        time_ratios.push(tr);
        dist_ratios.push(dr);
        per_column.push(ColumnSummary {
            column: c.label(),
            worlds_with_runs: worlds
                .iter()
                .filter(|w| of.iter().any(|r| r.world == w.name))
                .count(),
            runs: of.len(),
            finished: of
                .iter()
                .filter(|r| r.report["run"]["finished"].as_bool() == Some(true))
                .count(),
            mapping_time_s: OverWorlds::of(&times[i]),
            total_distance_m: OverWorlds::of(&dists[i]),
            explored_percent: OverWorlds::of(&per_world(&worlds, c, &gen_runs, explored)),
            mapping_time_vs_reference: (i > 0).then_some(tp),
            distance_vs_reference: (i > 0).then_some(dp),
        });
    }
    let per_world = worlds
        .iter()
        .enumerate()
        .map(|(w, world)| WorldRatios {
            world: world.clone(),
            mapping_time_ratio: time_ratios.iter().map(|r| r[w]).collect(),
            distance_ratio: dist_ratios.iter().map(|r| r[w]).collect(),
        })
        .collect();
    Some(GeneratedSummary {
        worlds,
        columns: columns.iter().map(Column::label).collect(),
        reference: columns[0].label(),
        per_column,
        per_world,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn paired_ratios_wins_losses_and_geometric_mean() {
        // Reference 100, 200, 50, missing, 80; other 50, 400, 50, 10, missing.
        let reference = [Some(100.0), Some(200.0), Some(50.0), None, Some(80.0)];
        let other = [Some(50.0), Some(400.0), Some(50.0), Some(10.0), None];
        let (ratios, p) = paired(&reference, &other);
        assert_eq!(ratios, vec![Some(0.5), Some(2.0), Some(1.0), None, None]);
        assert_eq!((p.worlds, p.wins, p.losses, p.ties), (3, 1, 1, 1));
        // (0.5 · 2 · 1)^(1/3) = 1.
        assert!((p.geometric_mean_ratio.unwrap() - 1.0).abs() < 1e-12);
        let (_, p) = paired(&[Some(10.0), Some(10.0)], &[Some(20.0), Some(40.0)]);
        // √(2 · 4) = 2√2.
        assert!((p.geometric_mean_ratio.unwrap() - 8f64.sqrt()).abs() < 1e-12);
        assert_eq!((p.wins, p.losses), (0, 2));
        let (_, p) = paired(&[None], &[Some(1.0)]);
        assert_eq!((p.worlds, p.geometric_mean_ratio), (0, None));
        // A zero reference cannot be divided by.
        let (r, _) = paired(&[Some(0.0)], &[Some(1.0)]);
        assert_eq!(r, vec![None]);
    }
}
