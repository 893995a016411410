//! progress.csv: explored fraction and pose errors over simulated time.

use std::fmt::Write as _;

use crate::record::RunRecord;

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
        let _ = write!(
            out,
            ",agent_{id}_explored_fraction,agent_{id}_pose_error_m,agent_{id}_relative_error_m"
        );
    }
    out.push('\n');
    for p in &record.progress {
        let _ = write!(
            out,
            "{},{},{},{}",
            num(p.sim_time_s),
            num(p.wall_time_s),
            num(p.explored_fraction),
            num(p.lidar_coverage_fraction)
        );
        for i in 0..columns {
            let _ = write!(
                out,
                ",{},{},{}",
                opt(p.agent_explored_fraction.get(i).copied()),
                opt(p.agent_pose_error_m.get(i).copied().flatten()),
                opt(p.agent_relative_error_m.get(i).copied().flatten())
            );
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::tests::{boxed_world, sample_record};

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
}
