//! Axis arithmetic shared by the plots: ranges, "nice" ticks and their labels, clipping of
//! polylines to a plot area.

use super::MAX_COORD;

/// A finite, non-degenerate, ordered range: non-finite bounds give (0, 1), reversed bounds
/// are swapped, an empty range is widened by 10 % of its magnitude (±1 around 0).
pub fn widen_range(lo: f64, hi: f64) -> (f64, f64) {
    if !lo.is_finite() || !hi.is_finite() || lo.abs() > MAX_COORD || hi.abs() > MAX_COORD {
        return (0.0, 1.0);
    }
    let (lo, hi) = if hi < lo { (hi, lo) } else { (lo, hi) };
    let scale = lo.abs().max(hi.abs());
    if hi - lo <= scale * 1e-12 {
        let d = if scale == 0.0 { 1.0 } else { scale * 0.1 };
        return (lo - d, hi + d);
    }
    (lo, hi)
}

/// "Nice" tick positions (1, 2 or 5 × 10^k apart) covering `[lo, hi]`, about `target` of
/// them, and their spacing.
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, f64) {
    let (lo, hi) = widen_range(lo, hi);
    let rough = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(rough.log10().floor());
    let norm = rough / mag;
    let step = mag
        * if norm < 1.5 {
            1.0
        } else if norm < 3.0 {
            2.0
        } else if norm < 7.0 {
            5.0
        } else {
            10.0
        };
    if !step.is_finite() || step <= 0.0 {
        return (vec![lo, hi], hi - lo);
    }
    let first = (lo / step - 1e-9).ceil();
    let mut ticks = Vec::new();
    let mut k = 0.0;
    while ticks.len() < 50 {
        let v = (first + k) * step;
        if v > hi + step * 1e-9 {
            break;
        }
        // Avoid "-0" and 0.30000000000000004.
        ticks.push(if v.abs() < step * 1e-9 { 0.0 } else { v });
        k += 1.0;
    }
    (ticks, step)
}

/// Tick label for `v` on an axis with spacing `step`.
pub fn format_tick(v: f64, step: f64) -> String {
    if v == 0.0 {
        return "0".to_string();
    }
    let a = v.abs();
    if !(1e-4..1e7).contains(&a) {
        return format!("{v:.1e}");
    }
    let decimals = if step > 0.0 && step.is_finite() {
        (-(step.log10().floor())).clamp(0.0, 6.0) as usize
    } else {
        2
    };
    format!("{v:.decimals$}")
}

/// Liang–Barsky: the part of segment p→q inside `[x0, x1] × [y0, y1]`, if any.
pub(super) fn clip_segment(
    p: (f64, f64),
    q: (f64, f64),
    (x0, y0, x1, y1): (f64, f64, f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (q.0 - p.0, q.1 - p.1);
    let mut t0 = 0.0f64;
    let mut t1 = 1.0f64;
    for (pk, qk) in [
        (-dx, p.0 - x0),
        (dx, x1 - p.0),
        (-dy, p.1 - y0),
        (dy, y1 - p.1),
    ] {
        if pk == 0.0 {
            if qk < 0.0 {
                return None;
            }
        } else {
            let r = qk / pk;
            if pk < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((
        (p.0 + t0 * dx, p.1 + t0 * dy),
        (p.0 + t1 * dx, p.1 + t1 * dy),
    ))
}

/// Clipped polylines and isolated points, in canvas pixels.
pub(super) type Polylines = (Vec<Vec<(f32, f32)>>, Vec<(f32, f32)>);

/// Splits a sequence of pixel-space points into drawable polylines clipped to `rect`:
/// non-finite points break the line; isolated points inside `rect` are returned separately
/// (to be drawn as markers).
pub(super) fn clip_polylines(
    pts: impl IntoIterator<Item = Option<(f64, f64)>>,
    rect: (f64, f64, f64, f64),
) -> Polylines {
    let inside = |p: (f64, f64)| p.0 >= rect.0 && p.0 <= rect.2 && p.1 >= rect.1 && p.1 <= rect.3;
    let mut lines: Vec<Vec<(f32, f32)>> = Vec::new();
    let mut singles = Vec::new();
    // Runs of consecutive good points.
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut run: Vec<(f64, f64)> = Vec::new();
    for p in pts {
        match p {
            Some(p) if p.0.is_finite() && p.1.is_finite() => run.push(p),
            _ => runs.push(std::mem::take(&mut run)),
        }
    }
    runs.push(run);
    for run in runs {
        if run.len() == 1 {
            if inside(run[0]) {
                singles.push((run[0].0 as f32, run[0].1 as f32));
            }
            continue;
        }
        let mut current: Vec<(f32, f32)> = Vec::new();
        for w in run.windows(2) {
            match clip_segment(w[0], w[1], rect) {
                Some((a, b)) => {
                    let a32 = (a.0 as f32, a.1 as f32);
                    let b32 = (b.0 as f32, b.1 as f32);
                    let continues = current
                        .last()
                        .is_some_and(|l| (l.0 - a32.0).abs() < 1e-3 && (l.1 - a32.1).abs() < 1e-3);
                    if !continues && !current.is_empty() {
                        lines.push(std::mem::take(&mut current));
                    }
                    if current.is_empty() {
                        current.push(a32);
                    }
                    current.push(b32);
                }
                None => {
                    if !current.is_empty() {
                        lines.push(std::mem::take(&mut current));
                    }
                }
            }
        }
        if !current.is_empty() {
            lines.push(current);
        }
    }
    (lines, singles)
}

/// A finite point within [`MAX_COORD`].
pub(super) fn good_point(p: (f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite() && p.0.abs() <= MAX_COORD && p.1.abs() <= MAX_COORD
}
