//! Steps 1, 2, 4 and 5 of Algorithm 2, the hull geometry: the observed hull `C` (convex
//! hull), its contour walls `C_o`, the projected corners `I_o` of the Hough lines and the
//! linearization of the predicted hull `hull(C ∪ I_o)`.

use ipc_types::tiles::CELL_M;

use super::hough::Segment;
use super::prediction::{Win, OBSERVED_FREE, OBSERVED_OCC};
use super::{finite_or, HullConfig};
use crate::mapping::cell_center;

/// The z component of `(a − o) × (b − o)`: positive when `o → a → b` turns counter-clockwise.
pub(super) fn cross(o: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
}

/// Euclidean distance.
pub(super) fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

/// Convex hull by Andrew's monotone chain: CCW, starting at the lowest-x (then lowest-y)
/// point, without collinear or duplicate vertices. Non-finite points are ignored; fewer than
/// three distinct points come back sorted (0, 1 or 2 points).
pub fn convex_hull(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut p: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|q| q.0.is_finite() && q.1.is_finite())
        .collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(2 * p.len());
    for &q in &p {
        while hull.len() >= 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(q);
    }
    let lower = hull.len() + 1;
    for &q in p.iter().rev().skip(1) {
        while hull.len() >= lower && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(q);
    }
    hull.pop();
    hull
}

/// Distance from `p` to the segment `a`–`b`.
fn seg_dist(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (ux, uy) = (b.0 - a.0, b.1 - a.1);
    let l2 = ux * ux + uy * uy;
    let t = if l2 > 0.0 {
        (((p.0 - a.0) * ux + (p.1 - a.1) * uy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, (a.0 + t * ux, a.1 + t * uy))
}

/// Distance from `p` to the boundary of a closed polygon (∞ for an empty one).
fn boundary_dist(p: (f64, f64), poly: &[(f64, f64)]) -> f64 {
    match poly.len() {
        0 => f64::INFINITY,
        1 => dist(p, poly[0]),
        n => (0..n)
            .map(|i| seg_dist(p, poly[i], poly[(i + 1) % n]))
            .fold(f64::INFINITY, f64::min),
    }
}

/// Step 2: the occupied cells within `band` (m) of the observed hull's boundary.
pub(super) fn contour(
    occupied: &[(i64, i64)],
    observed_hull: &[(f64, f64)],
    band: f64,
) -> Vec<(i64, i64)> {
    occupied
        .iter()
        .copied()
        .filter(|&(gx, gy)| near_boundary(cell_center(gx, gy), observed_hull, band))
        .collect()
}

/// `boundary_dist(p, poly) <= band`, without the distance to every edge: an edge whose
/// bounding box, grown by `band`, misses `p` is farther than `band` (the nearest point of
/// an edge lies in its box, and `hypot(dx, dy) >= |dx|`), and the first edge within `band`
/// answers. On a 40 m office the full minimum over every edge for every occupied cell was
/// 4.6 % of an agent's CPU samples.
fn near_boundary(p: (f64, f64), poly: &[(f64, f64)], band: f64) -> bool {
    let n = poly.len();
    if n < 2 {
        return boundary_dist(p, poly) <= band;
    }
    // Rounding of the projected point can leave the box by an ulp or so.
    let grow = band + 1e-9;
    (0..n).any(|i| {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        let outside = p.0 < a.0.min(b.0) - grow
            || p.0 > a.0.max(b.0) + grow
            || p.1 < a.1.min(b.1) - grow
            || p.1 > a.1.max(b.1) + grow;
        !outside && seg_dist(p, a, b) <= band
    })
}

/// Closed-polygon Douglas–Peucker: keeps the first vertex and the vertex farthest from it,
/// then recursively every vertex farther than `tol_m` from the chord of its chain. The result
/// is a subset of the vertices in their order (a convex CCW input stays convex CCW); at least
/// a triangle is kept when the input has an area. Non-finite vertices are dropped; a
/// non-positive or non-finite tolerance returns the (cleaned) polygon unchanged.
pub fn linearize(polygon: &[(f64, f64)], tol_m: f64) -> Vec<(f64, f64)> {
    let mut p: Vec<(f64, f64)> = polygon
        .iter()
        .copied()
        .filter(|q| q.0.is_finite() && q.1.is_finite())
        .collect();
    p.dedup();
    while p.len() > 1 && p.first() == p.last() {
        p.pop();
    }
    let n = p.len();
    if n <= 3 || !(tol_m.is_finite() && tol_m > 0.0) {
        return p;
    }
    // Anchors: two vertices far apart (the farthest from vertex 0, then the farthest from
    // that one), so no arbitrary vertex is kept just for being first.
    let farthest = |from: usize| {
        (0..n)
            .max_by(|&i, &j| {
                dist(p[from], p[i])
                    .total_cmp(&dist(p[from], p[j]))
                    .then(j.cmp(&i))
            })
            .unwrap_or(from)
    };
    let a0 = farthest(0);
    let b0 = farthest(a0);
    let (first, far) = (a0.min(b0), a0.max(b0));
    if first == far {
        return p;
    }
    let mut keep = vec![false; n];
    keep[first] = true;
    keep[far] = true;
    // Chains as (start, end) positions along the closed polygon; positions ≥ n wrap.
    let mut stack = vec![(first, far), (far, first + n)];
    while let Some((s, e)) = stack.pop() {
        let (a, b) = (p[s % n], p[e % n]);
        let mut best = (0.0, 0usize);
        for i in s + 1..e {
            let d = seg_dist(p[i % n], a, b);
            if d > best.0 {
                best = (d, i);
            }
        }
        if best.0 > tol_m {
            keep[best.1 % n] = true;
            stack.push((s, best.1));
            stack.push((best.1, e));
        }
    }
    let mut out: Vec<(f64, f64)> = p
        .iter()
        .zip(&keep)
        .filter_map(|(&q, &k)| k.then_some(q))
        .collect();
    if out.len() < 3 {
        // Keep a triangle: the vertex farthest from the chord, if any has an offset.
        let (a, b) = (p[first], p[far]);
        let (d, i) = (0..n)
            .map(|i| (seg_dist(p[i], a, b), i))
            .fold((0.0, 0), |m, x| if x.0 > m.0 { x } else { m });
        if d > 0.0 {
            keep[i] = true;
            out = p
                .iter()
                .zip(&keep)
                .filter_map(|(&q, &k)| k.then_some(q))
                .collect();
        }
    }
    out
}

/// x-interval of a convex polygon at height `y` (`None` if the line misses it).
pub(super) fn span_at(poly: &[(f64, f64)], y: f64) -> Option<(f64, f64)> {
    if poly.len() < 3 {
        return None;
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let (y0, y1) = (a.1.min(b.1), a.1.max(b.1));
        if y < y0 || y > y1 {
            continue;
        }
        let x = if b.1 == a.1 {
            lo = lo.min(a.0.min(b.0));
            hi = hi.max(a.0.max(b.0));
            continue;
        } else {
            a.0 + (y - a.1) / (b.1 - a.1) * (b.0 - a.0)
        };
        lo = lo.min(x);
        hi = hi.max(x);
    }
    (lo <= hi).then_some((lo, hi))
}

/// Whether an observed cell lies within `r_m` of `p` (ring search around `p`'s cell).
fn near_observed(win: &Win, class: &[u8], p: (f64, f64), r_m: f64) -> bool {
    let cx = (p.0 / CELL_M).floor() as i64;
    let cy = (p.1 / CELL_M).floor() as i64;
    let rc = (r_m / CELL_M).ceil() as i64 + 1;
    for ring in 0..=rc {
        if (ring as f64 - 1.0) * CELL_M > r_m {
            break;
        }
        for dy in -ring..=ring {
            let step = if dy.abs() == ring { 1 } else { 2 * ring.max(1) };
            let mut dx = -ring;
            while dx <= ring {
                let (gx, gy) = (cx + dx, cy + dy);
                if let Some(i) = win.idx(gx, gy) {
                    let c = class[i];
                    if (c == OBSERVED_FREE || c == OBSERVED_OCC)
                        && dist(p, cell_center(gx, gy)) <= r_m
                    {
                        return true;
                    }
                }
                dx += step;
            }
        }
    }
    false
}

/// Step 4, projected corners: intersections of roughly perpendicular extended lines, inside the
/// window and near an observation (near-duplicates within a cell merged).
pub(super) fn project_corners(
    lines: &[Segment],
    win: &Win,
    class: &[u8],
    observed_hull: &[(f64, f64)],
    cfg: &HullConfig,
) -> Vec<(f64, f64)> {
    let d = HullConfig::default();
    let max_d = finite_or(cfg.corner_max_dist_m, d.corner_max_dist_m).clamp(0.0, 100.0);
    let tol = finite_or(cfg.corner_angle_tol_rad, d.corner_angle_tol_rad)
        .clamp(0.0, std::f64::consts::FRAC_PI_2);
    let min_sin = tol.cos();
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (i, li) in lines.iter().enumerate() {
        let di = (li.b.0 - li.a.0, li.b.1 - li.a.1);
        let ni = di.0.hypot(di.1);
        if ni.is_nan() || ni <= 0.0 {
            continue;
        }
        for lj in &lines[i + 1..] {
            let dj = (lj.b.0 - lj.a.0, lj.b.1 - lj.a.1);
            let nj = dj.0.hypot(dj.1);
            if nj.is_nan() || nj <= 0.0 {
                continue;
            }
            let den = di.0 * dj.1 - di.1 * dj.0;
            if (den / (ni * nj)).abs() < min_sin - 1e-12 {
                continue;
            }
            let t = ((lj.a.0 - li.a.0) * dj.1 - (lj.a.1 - li.a.1) * dj.0) / den;
            let c = (li.a.0 + t * di.0, li.a.1 + t * di.1);
            if !(c.0.is_finite() && c.1.is_finite()) || win.idx_of_m(c).is_none() {
                continue;
            }
            if out.iter().any(|&o| dist(o, c) < CELL_M) {
                continue;
            }
            // Outside the observed hull the hull distance bounds the observation distance.
            let inside = observed_hull.len() >= 3
                && (0..observed_hull.len()).all(|k| {
                    cross(
                        observed_hull[k],
                        observed_hull[(k + 1) % observed_hull.len()],
                        c,
                    ) >= 0.0
                });
            if !inside && boundary_dist(c, observed_hull) > max_d {
                continue;
            }
            if near_observed(win, class, c, max_d) {
                out.push(c);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The pruned band test answers as the full minimum over the edges does.
        #[test]
        fn near_boundary_is_the_band_test(
            poly in prop::collection::vec((-5.0f64..5.0, -5.0f64..5.0), 0..9),
            ps in prop::collection::vec((-7.0f64..7.0, -7.0f64..7.0), 1..30),
            band in 0.0f64..1.5,
        ) {
            for p in ps {
                prop_assert_eq!(near_boundary(p, &poly, band), boundary_dist(p, &poly) <= band);
            }
        }
    }

    #[test]
    fn convex_hull_basics() {
        let pts = [
            (0.0, 0.0),
            (1.0, 0.0),
            (2.0, 0.0),
            (2.0, 1.0),
            (2.0, 2.0),
            (0.0, 2.0),
            (1.0, 1.0),
            (0.5, 1.5),
            (f64::NAN, 5.0),
            (0.0, 0.0),
        ];
        let h = convex_hull(&pts);
        assert_eq!(h, vec![(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)]);
        // CCW: positive area.
        let area: f64 = (0..h.len())
            .map(|i| {
                let (a, b) = (h[i], h[(i + 1) % h.len()]);
                a.0 * b.1 - b.0 * a.1
            })
            .sum::<f64>()
            / 2.0;
        assert!((area - 4.0).abs() < 1e-12);
        assert!(convex_hull(&[]).is_empty());
        assert_eq!(convex_hull(&[(1.0, 1.0), (1.0, 1.0)]), vec![(1.0, 1.0)]);
        assert_eq!(convex_hull(&[(3.0, 0.0), (0.0, 0.0), (1.0, 0.0)]).len(), 2);
    }

    #[test]
    fn linearize_basics() {
        // A rectangle with slightly bulging, densely sampled sides → its 4 corners.
        let mut poly = Vec::new();
        let n = 40;
        for k in 0..n {
            let t = k as f64 / n as f64;
            poly.push((4.0 * t, -0.02 * (std::f64::consts::PI * t).sin()));
        }
        for k in 0..n {
            let t = k as f64 / n as f64;
            poly.push((4.0 + 0.02 * (std::f64::consts::PI * t).sin(), 3.0 * t));
        }
        for k in 0..n {
            let t = k as f64 / n as f64;
            poly.push((4.0 - 4.0 * t, 3.0 + 0.02 * (std::f64::consts::PI * t).sin()));
        }
        for k in 0..n {
            let t = k as f64 / n as f64;
            poly.push((-0.02 * (std::f64::consts::PI * t).sin(), 3.0 - 3.0 * t));
        }
        let hull = convex_hull(&poly);
        let lin = linearize(&hull, 0.05);
        assert_eq!(lin.len(), 4, "{lin:?}");
        for corner in [(0.0, 0.0), (4.0, 0.0), (4.0, 3.0), (0.0, 3.0)] {
            assert!(
                lin.iter().any(|&q| dist(q, corner) < 1e-9),
                "{corner:?} in {lin:?}"
            );
        }
        // Order preserved (CCW subset of the hull).
        let pos: Vec<usize> = lin
            .iter()
            .map(|q| hull.iter().position(|h| h == q).unwrap())
            .collect();
        assert!(pos.windows(2).all(|w| w[0] < w[1]));
        // Tolerance 0 or tiny polygons: unchanged.
        assert_eq!(linearize(&hull, 0.0), hull);
        let tri = vec![(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)];
        assert_eq!(linearize(&tri, 10.0), tri);
        // A huge tolerance still keeps a triangle.
        assert_eq!(linearize(&hull, 100.0).len(), 3);
    }
}
