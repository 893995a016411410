//! Voronoi-partitioned frontier assignment, after Hu et al. (2020), the `voronoi` baseline
//! of the paper's Table I (their "DRL" column). Each robot explores only the frontiers in
//! its own Voronoi cell of the team: the points closer to it than to any teammate within
//! communication range (8 m, as in their setup). Their learned (DRL) controller is not
//! reproduced; inside its cell a robot goes for the nearest frontier like the
//! nearest-frontier baseline.

/// Communication range of the partition (Hu et al.).
pub const COMM_RANGE_M: f64 = 8.0;

/// Is `p` inside `me`'s Voronoi cell, given the positions of the teammates (all in the same
/// frame)? Teammates farther than `comm_range_m` from `me` do not take part; ties go to the
/// robot with the lower id, so exactly one robot owns every point.
pub fn in_own_cell(
    p: (f64, f64),
    me: (u32, (f64, f64)),
    teammates: &[(u32, (f64, f64))],
    comm_range_m: f64,
) -> bool {
    let d2 = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2);
    let mine = d2(p, me.1);
    teammates
        .iter()
        .filter(|(id, q)| *id != me.0 && d2(*q, me.1) <= comm_range_m * comm_range_m)
        .all(|(id, q)| {
            let theirs = d2(p, *q);
            mine < theirs || (mine == theirs && me.0 < *id)
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_point_has_exactly_one_owner() {
        let team = [(0, (0.0, 0.0)), (1, (2.0, 0.0)), (2, (1.0, 2.0))];
        for k in 0..200 {
            let p = ((k % 20) as f64 * 0.2 - 1.0, (k / 20) as f64 * 0.3 - 0.5);
            let owners = team
                .iter()
                .filter(|m| in_own_cell(p, **m, &team, COMM_RANGE_M))
                .count();
            assert_eq!(owners, 1, "{p:?}");
        }
        assert!(in_own_cell((0.5, 0.0), team[0], &team, COMM_RANGE_M));
        assert!(!in_own_cell((1.6, 0.0), team[0], &team, COMM_RANGE_M));
    }

    #[test]
    fn teammates_out_of_range_do_not_partition() {
        let team = [(0, (0.0, 0.0)), (1, (20.0, 0.0))];
        assert!(in_own_cell((15.0, 0.0), team[0], &team, COMM_RANGE_M));
    }
}
