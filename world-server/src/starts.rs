//! Start poses: `--starts` parsing, validation and the default team placement.
//!
//! Default placements (all validated: discs free, pairwise > 2·radius, one reachable
//! component):
//!
//! * `bookstore`: the paper's poses (0.5, 1.7), (0.5, 2.5), (0.5, 3.3), yaw 0, world frame,
//!   continued as a column pattern of 0.8 m: robot k goes to y = 1.7 + 0.8·k in column
//!   x = 0.5; the first pose of a column that is not free (or not reachable from robot 0)
//!   ends the column and the pattern continues in the next column x += 0.8 starting again
//!   at y = 1.7; a column whose first pose is not free is skipped. Columns run right up to
//!   the map's edge, then left from x = 0.5 − 0.8. (3 robots: exactly the paper's poses.)
//! * `small-house`: the same pattern in the open centre of the house starting at
//!   (−1.5, 0.0): columns x = −1.5, −0.7, 0.1, … and rows y = 0.0 + 0.8·k (upward, towards
//!   the top room; the central island below y ≈ −0.8 is avoided).
//! * any other world: seeded — a random free cell with clearance ≥ radius + 0.15 m in the
//!   largest 4-connected free component, then the others at the cells met by a BFS
//!   outward from it over cells with that clearance, each ≥ max(0.6 m, 2·radius + 0.05 m)
//!   from all earlier ones, so the team starts close together (within radio range).

use std::collections::VecDeque;

use ipc_types::frames::Pose2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::world::{World, WorldError};

/// Parses `"x,y,yaw;x,y,yaw"` (metres, radians; whitespace tolerated, a trailing `;`
/// allowed).
pub fn parse_starts(spec: &str) -> Result<Vec<Pose2>, WorldError> {
    ipc_types::frames::parse_poses(spec).map_err(|reason| WorldError::StartsSyntax {
        spec: spec.to_string(),
        reason,
    })
}

/// Checks each start's disc is free, the discs do not overlap (centre distance >
/// 2·radius) and all starts are mutually reachable through free cells.
pub fn validate_starts(world: &World, starts: &[Pose2], radius_m: f64) -> Result<(), WorldError> {
    let fail = |index: usize, p: &Pose2, reason: String| WorldError::StartNotFree {
        world: world.name.clone(),
        index,
        x_m: p.x_m,
        y_m: p.y_m,
        reason,
    };
    for (i, p) in starts.iter().enumerate() {
        if !p.is_finite() {
            return Err(fail(i, p, "not finite".into()));
        }
        if !world.is_free_disc(p.x_m, p.y_m, radius_m) {
            return Err(fail(
                i,
                p,
                format!("a disc of radius {radius_m} m there touches a wall or unknown space"),
            ));
        }
        for (j, q) in starts[..i].iter().enumerate() {
            let d = p.distance_to(q);
            if d <= 2.0 * radius_m {
                return Err(fail(
                    i,
                    p,
                    format!(
                        "{d:.3} m from start {j}, robots need more than {:.3} m",
                        2.0 * radius_m
                    ),
                ));
            }
        }
    }
    if let Some(first) = starts.first() {
        let reach = world.reachable_free(&[(first.x_m, first.y_m)]);
        for (i, p) in starts.iter().enumerate().skip(1) {
            let (cx, cy) = world.cell_of(p.x_m, p.y_m);
            if !world.index(cx, cy).is_some_and(|k| reach[k]) {
                return Err(fail(i, p, "not reachable from start 0".into()));
            }
        }
    }
    Ok(())
}

fn column_pattern(
    world: &World,
    n: usize,
    x0: f64,
    y0: f64,
    step: f64,
    radius_m: f64,
) -> Result<Vec<Pose2>, WorldError> {
    let (xmin, _, xmax, ymax) = world.bounds();
    let mut out: Vec<Pose2> = Vec::with_capacity(n);
    let mut reach: Option<Vec<bool>> = None;
    let mut columns = Vec::new();
    let mut j = 0.0;
    while x0 + step * j < xmax {
        columns.push(x0 + step * j);
        j += 1.0;
    }
    let mut j = 1.0;
    while x0 - step * j > xmin {
        columns.push(x0 - step * j);
        j += 1.0;
    }
    'cols: for &x in &columns {
        let mut k = 0;
        while out.len() < n {
            let y = y0 + step * k as f64;
            if y >= ymax {
                break;
            }
            let ok_free = world.is_free_disc(x, y, radius_m);
            let ok_reach = match &reach {
                None => true,
                Some(r) => {
                    let (cx, cy) = world.cell_of(x, y);
                    world.index(cx, cy).is_some_and(|k| r[k])
                }
            };
            if !(ok_free && ok_reach) {
                continue 'cols;
            }
            out.push(Pose2::new(x, y, 0.0));
            if reach.is_none() {
                reach = Some(world.reachable_free(&[(x, y)]));
            }
            k += 1;
        }
        if out.len() >= n {
            break;
        }
    }
    if out.len() < n {
        return Err(WorldError::PatternTooSmall {
            world: world.name.clone(),
            fits: out.len(),
            requested: n,
        });
    }
    Ok(out)
}

fn seeded_starts(
    world: &World,
    n: usize,
    seed: u64,
    radius_m: f64,
) -> Result<Vec<Pose2>, WorldError> {
    let clearance = radius_m + 0.15;
    let min_sep = (2.0 * radius_m + 0.05).max(0.6);
    let (labels, sizes) = world.free_components();
    let Some((best, _)) = sizes
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0)))
    else {
        return Err(WorldError::NoFreeCells {
            world: world.name.clone(),
        });
    };
    let ok: Vec<bool> = labels
        .iter()
        .enumerate()
        .map(|(i, &l)| {
            l == best as u32 && {
                let (cx, cy) = world.cell_of_index(i);
                let (x, y) = world.cell_center(cx, cy);
                world.is_free_disc(x, y, clearance)
            }
        })
        .collect();
    let candidates: Vec<usize> = (0..ok.len()).filter(|&i| ok[i]).collect();
    if candidates.is_empty() {
        return Err(WorldError::NoClearance {
            world: world.name.clone(),
            clearance_m: clearance,
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5354_4152_5453_0000);
    let first = candidates[rng.gen_range(0..candidates.len())];
    let mut seen = vec![false; ok.len()];
    let mut queue = VecDeque::from([first]);
    seen[first] = true;
    let mut out: Vec<Pose2> = Vec::with_capacity(n);
    let w = world.width;
    while let Some(i) = queue.pop_front() {
        let (cx, cy) = world.cell_of_index(i);
        let (x, y) = world.cell_center(cx, cy);
        if out.iter().all(|p| (p.x_m - x).hypot(p.y_m - y) >= min_sep) {
            out.push(Pose2::new(x, y, 0.0));
            if out.len() == n {
                break;
            }
        }
        let x = i % w;
        for (cond, j) in [
            (x > 0, i.wrapping_sub(1)),
            (x + 1 < w, i + 1),
            (i >= w, i.wrapping_sub(w)),
            (i + w < ok.len(), i + w),
        ] {
            if cond && ok[j] && !seen[j] {
                seen[j] = true;
                queue.push_back(j);
            }
        }
    }
    if out.len() < n {
        return Err(WorldError::NoRoom {
            world: world.name.clone(),
            fits: out.len(),
            clearance_m: clearance,
        });
    }
    Ok(out)
}

/// Default start poses for `n` robots (see the module docs); `builtin` names the built-in
/// world `world` was loaded from (`None` for a map file). The result is validated.
pub fn default_starts(
    world: &World,
    builtin: Option<&str>,
    n: usize,
    seed: u64,
    radius_m: f64,
) -> Result<Vec<Pose2>, WorldError> {
    let starts = match builtin {
        Some("bookstore") => column_pattern(world, n, 0.5, 1.7, 0.8, radius_m)?,
        Some("small-house") => column_pattern(world, n, -1.5, 0.0, 0.8, radius_m)?,
        Some(other) if !crate::world::BUILTIN_WORLDS.contains(&other) => {
            return Err(WorldError::UnknownWorld {
                name: other.to_string(),
            })
        }
        _ => seeded_starts(world, n, seed, radius_m)?,
    };
    validate_starts(world, &starts, radius_m)?;
    Ok(starts)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn parse_ok_and_errors() {
        let s = parse_starts(" 0.5, 1.7 ,0 ; 0.5,2.5,1.0;").unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[1], Pose2::new(0.5, 2.5, 1.0));
        for bad in [
            "",
            ";",
            "1,2",
            "1,2,3,4",
            "a,b,c",
            "1,2,nan",
            "1,2,inf",
            "1,2,3;;4,5,6",
        ] {
            let e = parse_starts(bad).unwrap_err().to_string();
            assert!(e.contains("bad --starts"), "{bad}: {e}");
        }
    }

    #[test]
    fn bookstore_defaults() {
        let w = World::builtin("bookstore").unwrap();
        let s = default_starts(&w, Some("bookstore"), 3, 0, 0.105).unwrap();
        let want = [(0.5, 1.7), (0.5, 2.5), (0.5, 3.3)];
        for (p, w) in s.iter().zip(want) {
            assert!((p.x_m - w.0).abs() < 1e-12 && (p.y_m - w.1).abs() < 1e-12);
            assert_eq!(p.yaw_rad, 0.0);
        }
        let s = default_starts(&w, Some("bookstore"), 32, 0, 0.105).unwrap();
        assert_eq!(s.len(), 32);
        println!("bookstore 32: {s:?}");
    }

    #[test]
    fn small_house_defaults() {
        let w = World::builtin("small-house").unwrap();
        for n in [1, 3, 32] {
            let s = default_starts(&w, Some("small-house"), n, 0, 0.105).unwrap();
            assert_eq!(s.len(), n);
            if n == 32 {
                println!("small-house 32: {s:?}");
            }
        }
    }

    #[test]
    fn seeded_defaults_are_deterministic_and_close() {
        let w = World::builtin("small-house").unwrap();
        let a = default_starts(&w, None, 8, 42, 0.105).unwrap();
        let b = default_starts(&w, None, 8, 42, 0.105).unwrap();
        let c = default_starts(&w, None, 8, 43, 0.105).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        for p in &a {
            assert!(p.distance_to(&a[0]) < 5.0);
        }
        let w = World::builtin("bookstore").unwrap();
        assert_eq!(default_starts(&w, None, 32, 1, 0.105).unwrap().len(), 32);
    }

    #[test]
    fn start_not_free_in_a_map_file_names_the_map() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("tiny.yaml"),
            "image: tiny.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        )
        .unwrap();
        // 6×4, a solid column at cx = 3.
        let mut pgm = b"P5\n6 4\n255\n".to_vec();
        for _ in 0..4 {
            pgm.extend_from_slice(&[254, 254, 254, 0, 254, 254]);
        }
        std::fs::write(dir.path().join("tiny.pgm"), pgm).unwrap();
        let w = World::load_yaml(&dir.path().join("tiny.yaml")).unwrap();
        let e = validate_starts(&w, &[Pose2::new(0.35, 0.2, 0.0)], 0.05)
            .unwrap_err()
            .to_string();
        assert!(e.contains("tiny") && e.contains("start pose 0"), "{e}");
        assert!(validate_starts(&w, &[Pose2::new(0.15, 0.2, 0.0)], 0.05).is_ok());
    }

    #[test]
    fn validation_errors() {
        let w = World::builtin("bookstore").unwrap();
        let e = validate_starts(
            &w,
            &[Pose2::new(0.5, 1.7, 0.0), Pose2::new(-50.0, 0.0, 0.0)],
            0.105,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("start pose 1") && e.contains("bookstore"), "{e}");
        let e = validate_starts(
            &w,
            &[Pose2::new(0.5, 1.7, 0.0), Pose2::new(0.6, 1.7, 0.0)],
            0.105,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("start pose 1"), "{e}");
        // Inside the solid round display: not free.
        let e = validate_starts(&w, &[Pose2::new(1.2, 5.0, 0.0)], 0.105)
            .unwrap_err()
            .to_string();
        assert!(e.contains("start pose 0"), "{e}");
        // Two separate rooms: not reachable.
        let mut occ = vec![false; 100];
        for cy in 0..10 {
            occ[cy * 10 + 5] = true;
        }
        let w2 = World::from_grid("split", 10, 10, 0.1, 0.0, 0.0, occ);
        let e = validate_starts(
            &w2,
            &[Pose2::new(0.25, 0.5, 0.0), Pose2::new(0.8, 0.5, 0.0)],
            0.1,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("reachable"), "{e}");
    }
}
