//! Exact Euclidean distance transform on a grid (Felzenszwalb & Huttenlocher 2012,
//! "Distance Transforms of Sampled Functions"): a 1-D nearest-source pass along every
//! column, then the lower envelope of parabolas along every row; both linear in the cells.
//!
//! The same algorithm as the agent's likelihood field (`robot-agent/src/localization/
//! field.rs`), uncapped and on the world grid; the orchestrator keeps its own small copy so
//! evaluation does not depend on the agent.

/// Squared distance (in cells) of a cell with no source anywhere on the grid.
pub const NO_SOURCE: u64 = u64::MAX;

/// Squared Euclidean distance, in cells between cell centres, from every cell of a
/// `width × height` row-major grid to the nearest cell with `source[i]`; [`NO_SOURCE`]
/// everywhere when there is no source. `source.len()` must be `width * height` (a shorter
/// slice counts its missing cells as non-sources).
pub fn squared_distance(source: &[bool], width: usize, height: usize) -> Vec<u64> {
    let n = width * height;
    if n == 0 {
        return Vec::new();
    }
    // Column pass: vertical distance to the nearest source of the same column.
    let far = (width + height + 1) as u64;
    let mut g = vec![far; n];
    for x in 0..width {
        let mut last: Option<usize> = None;
        for y in 0..height {
            if source.get(y * width + x).copied().unwrap_or(false) {
                last = Some(y);
            }
            if let Some(l) = last {
                g[y * width + x] = (y - l) as u64;
            }
        }
        let mut next: Option<usize> = None;
        for y in (0..height).rev() {
            if source.get(y * width + x).copied().unwrap_or(false) {
                next = Some(y);
            }
            if let Some(nx) = next {
                let d = (nx - y) as u64;
                if d < g[y * width + x] {
                    g[y * width + x] = d;
                }
            }
        }
    }
    // Row pass: d²(x) = min_q (x − q)² + g(q)², the lower envelope of parabolas.
    let mut out = vec![NO_SOURCE; n];
    let mut f = vec![0i128; width];
    let mut v = vec![0usize; width];
    let mut z = vec![0f64; width + 1];
    for y in 0..height {
        let row = &g[y * width..(y + 1) * width];
        if row.iter().all(|&d| d >= far) {
            continue;
        }
        for (fq, &d) in f.iter_mut().zip(row) {
            // Columns without a source carry a value no row distance can beat.
            *fq = if d >= far {
                i128::MAX / 4
            } else {
                (d * d) as i128
            };
        }
        // Lower envelope over the columns that have a source.
        let mut k: isize = -1;
        for (q, &gq) in row.iter().enumerate() {
            if gq >= far {
                continue;
            }
            let mut s = f64::NEG_INFINITY;
            while k >= 0 {
                let p = v[k as usize];
                s = intersection(&f, p, q);
                if s <= z[k as usize] {
                    k -= 1;
                } else {
                    break;
                }
            }
            k += 1;
            v[k as usize] = q;
            z[k as usize] = if k == 0 { f64::NEG_INFINITY } else { s };
            z[k as usize + 1] = f64::INFINITY;
        }
        let mut j = 0usize;
        let orow = &mut out[y * width..(y + 1) * width];
        for (x, o) in orow.iter_mut().enumerate() {
            while z[j + 1] < x as f64 {
                j += 1;
            }
            let q = v[j];
            let dx = x as i128 - q as i128;
            *o = (dx * dx + f[q]) as u64;
        }
    }
    out
}

/// Abscissa where the parabolas rooted at columns `p < q` meet.
fn intersection(f: &[i128], p: usize, q: usize) -> f64 {
    let (pf, qf) = (p as f64, q as f64);
    ((f[q] as f64 + qf * qf) - (f[p] as f64 + pf * pf)) / (2.0 * (qf - pf))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(source: &[bool], w: usize, h: usize) -> Vec<u64> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                (0..w * h)
                    .filter(|&j| source[j])
                    .map(|j| {
                        let (sx, sy) = ((j % w) as i64, (j / w) as i64);
                        ((x - sx).pow(2) + (y - sy).pow(2)) as u64
                    })
                    .min()
                    .unwrap_or(NO_SOURCE)
            })
            .collect()
    }

    #[test]
    fn matches_brute_force_on_pseudo_random_grids() {
        let mut state = 12345u64;
        for (w, h, density) in [(1, 1, 2), (7, 1, 3), (1, 9, 3), (13, 11, 9), (31, 17, 40)] {
            for _ in 0..5 {
                let src: Vec<bool> = (0..w * h)
                    .map(|_| {
                        state = state
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(1442695040888963407);
                        (state >> 33).is_multiple_of(density)
                    })
                    .collect();
                assert_eq!(squared_distance(&src, w, h), brute(&src, w, h), "{w}×{h}");
            }
        }
    }

    #[test]
    fn no_source_and_single_source() {
        assert!(squared_distance(&[false; 12], 4, 3)
            .iter()
            .all(|&d| d == NO_SOURCE));
        assert!(squared_distance(&[], 0, 0).is_empty());
        let mut src = vec![false; 25];
        src[12] = true;
        let d = squared_distance(&src, 5, 5);
        assert_eq!(d[12], 0);
        assert_eq!(d[0], 8);
        assert_eq!(d[2], 4);
        assert_eq!(d[13], 1);
    }
}
