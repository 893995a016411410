//! progress.csv: explored fraction and pose errors over simulated time; written for every
//! run, read back by the bench figures.

use std::path::Path;

use crate::evaluation::record::RunRecord;

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        String::new()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map(num).unwrap_or_default()
}

/// The CSV text. Header: `sim_time_s,wall_time_s,explored_fraction,lidar_coverage_fraction`,
/// then per agent `agent_<id>_explored_fraction,agent_<id>_pose_error_m,agent_<id>_relative_error_m`
/// (the last: mean error of the agent's neighbour-position estimates, DESIGN §7 `ale_m`). Unknown values
/// (None, NaN, missing entries) are empty fields.
pub fn progress_csv(record: &RunRecord) -> String {
    let columns = record
        .progress
        .iter()
        .map(|p| {
            p.agent_explored_fraction
                .len()
                .max(p.agent_pose_error_m.len())
        })
        .max()
        .unwrap_or(0)
        .max(record.agents.len());
    let id_of = |i: usize| record.agents.get(i).map(|a| a.id).unwrap_or(i);

    let mut out = String::from("sim_time_s,wall_time_s,explored_fraction,lidar_coverage_fraction");
    for i in 0..columns {
        let id = id_of(i);
        out.push_str(&format!(
            ",agent_{id}_explored_fraction,agent_{id}_pose_error_m,agent_{id}_relative_error_m"
        ));
    }
    out.push('\n');
    for p in &record.progress {
        out.push_str(&format!(
            "{},{},{},{}",
            num(p.sim_time_s),
            num(p.wall_time_s),
            num(p.explored_fraction),
            num(p.lidar_coverage_fraction)
        ));
        for i in 0..columns {
            out.push_str(&format!(
                ",{},{},{}",
                opt(p.agent_explored_fraction.get(i).copied()),
                opt(p.agent_pose_error_m.get(i).copied().flatten()),
                opt(p.agent_relative_error_m.get(i).copied().flatten())
            ));
        }
        out.push('\n');
    }
    out
}

/// One row of a run's progress.csv as the bench figures use it: time, team explored
/// fraction, and the mean over agents of the own-pose and neighbour-position errors (None
/// where no agent had one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProgressRow {
    pub t_s: f64,
    pub explored: f64,
    pub pose_error_m: Option<f64>,
    pub relative_error_m: Option<f64>,
}

/// Reads `progress.csv` of a run: (sim time, team explored fraction, mean own-pose error
/// over the agents that have one).
pub fn read_progress(path: &Path) -> Vec<ProgressRow> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Vec::new();
    };
    let mut lines = text.lines();
    let Some(header) = lines.next() else {
        return Vec::new();
    };
    let cols: Vec<&str> = header.split(',').collect();
    let t = cols.iter().position(|c| *c == "sim_time_s");
    let e = cols.iter().position(|c| *c == "explored_fraction");
    let columns_ending = |suffix: &str| -> Vec<usize> {
        cols.iter()
            .enumerate()
            .filter(|(_, c)| c.ends_with(suffix))
            .map(|(i, _)| i)
            .collect()
    };
    let (pose_cols, rel_cols) = (
        columns_ending("_pose_error_m"),
        columns_ending("_relative_error_m"),
    );
    let (Some(t), Some(e)) = (t, e) else {
        return Vec::new();
    };
    lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let mean_of = |idx: &[usize]| {
                let vals: Vec<f64> = idx
                    .iter()
                    .filter_map(|&i| f.get(i)?.parse::<f64>().ok())
                    .collect();
                (!vals.is_empty()).then(|| vals.iter().sum::<f64>() / vals.len() as f64)
            };
            Some(ProgressRow {
                t_s: f.get(t)?.parse().ok()?,
                explored: f.get(e)?.parse().ok()?,
                pose_error_m: mean_of(&pose_cols),
                relative_error_m: mean_of(&rel_cols),
            })
        })
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::fixtures::{boxed_world, sample_record};

    #[test]
    fn header_and_empty_fields() {
        let record = sample_record(&boxed_world(4, 4, 0.0, 0.0));
        let csv = progress_csv(&record);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(
            lines[0],
            "sim_time_s,wall_time_s,explored_fraction,lidar_coverage_fraction,\
             agent_0_explored_fraction,agent_0_pose_error_m,agent_0_relative_error_m,\
             agent_1_explored_fraction,agent_1_pose_error_m,agent_1_relative_error_m"
        );
        assert_eq!(lines[1], "1,0.2,0.05,0.1,0.03,0.01,0.3,0.04,,");
        assert_eq!(lines.len(), 2);
        let mut empty = record.clone();
        empty.agents.clear();
        empty.progress.clear();
        assert_eq!(
            progress_csv(&empty),
            "sim_time_s,wall_time_s,explored_fraction,lidar_coverage_fraction\n"
        );
    }

    #[test]
    fn progress_csv_is_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("progress.csv");
        std::fs::write(
            &p,
            "sim_time_s,wall_time_s,explored_fraction,lidar_coverage_fraction,agent_0_explored_fraction,agent_0_pose_error_m,agent_1_explored_fraction,agent_1_pose_error_m\n\
             0,0.1,0,0,0,,0,\n1,0.2,0.5,0.6,0.3,0.1,0.2,0.3\n",
        )
        .unwrap();
        let r = read_progress(&p);
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].pose_error_m, None);
        assert!((r[1].pose_error_m.unwrap() - 0.2).abs() < 1e-12);
        assert_eq!(r[1].explored, 0.5);
        assert_eq!(r[1].relative_error_m, None, "no relative-error columns");
        std::fs::write(
            &p,
            "sim_time_s,explored_fraction,agent_0_pose_error_m,agent_0_relative_error_m,agent_1_pose_error_m,agent_1_relative_error_m\n\
             2,0.7,0.1,0.4,0.3,\n",
        )
        .unwrap();
        let r = read_progress(&p);
        assert_eq!(
            r[0].relative_error_m,
            Some(0.4),
            "mean over the agents that had one"
        );
    }
}
