//! The debug picture of one run of Algorithm 2: map, prediction grid, hulls, Hough lines,
//! corners and goals as an RGB raster.

use ipc_types::tiles::{CELL_M, LOGODDS_OCCUPIED_Q};

use super::geometry::dist;
use super::prediction::{PREDICTED_FREE, PREDICTED_OCC};
use super::HullPrediction;
use crate::localization::OccupancyView;

/// An RGB image (row 0 = the window's top row, `max_gy`) of a prediction for debugging:
/// map grey levels (free white, unknown mid-grey, uncertain light grey, occupied black),
/// predicted-free cells light green, predicted-occupied dark green, region goals cyan, the
/// observed hull light blue, the predicted hull blue, Hough lines red, corners yellow and
/// `goal` magenta. Returns `(width, height, rgb bytes)`.
pub fn debug_rgb<V: OccupancyView + ?Sized>(
    pred: &HullPrediction,
    map: &V,
    goal: Option<(f64, f64)>,
) -> (usize, usize, Vec<u8>) {
    let rect = pred.rect;
    let (w, h) = (rect.width(), rect.height());
    let mut img = vec![0u8; w * h * 3];
    let mut put = |gx: i64, gy: i64, rgb: [u8; 3]| {
        if rect.contains(gx, gy) {
            let px = (gx - rect.min_gx) as usize;
            let py = (rect.max_gy - gy) as usize;
            let o = (py * w + px) * 3;
            img[o..o + 3].copy_from_slice(&rgb);
        }
    };
    for gy in rect.min_gy..=rect.max_gy {
        for gx in rect.min_gx..=rect.max_gx {
            let rgb = match pred.class(gx, gy) {
                PREDICTED_FREE => [170, 230, 170],
                PREDICTED_OCC => [40, 120, 40],
                _ => {
                    let q = map.cell(gx, gy);
                    let g = if q >= LOGODDS_OCCUPIED_Q {
                        0
                    } else if q < 0 {
                        255
                    } else if q > 0 {
                        190
                    } else {
                        128
                    };
                    [g, g, g]
                }
            };
            put(gx, gy, rgb);
        }
    }
    for reg in &pred.regions {
        marker(&mut put, reg.goal, 0, [0, 200, 200]);
    }
    for (poly, rgb) in [
        (&pred.observed_hull, [140, 140, 255]),
        (&pred.predicted_hull, [0, 0, 255]),
    ] {
        for k in 0..poly.len() {
            draw_seg(&mut put, poly[k], poly[(k + 1) % poly.len()], rgb);
        }
    }
    for l in &pred.lines {
        draw_seg(&mut put, l.a, l.b, [255, 0, 0]);
    }
    for &c in &pred.corners {
        marker(&mut put, c, 1, [255, 255, 0]);
    }
    if let Some(g) = goal {
        marker(&mut put, g, 2, [255, 0, 255]);
    }
    (w, h, img)
}

/// Plots a segment into a debug image through `put`.
fn draw_seg(put: &mut dyn FnMut(i64, i64, [u8; 3]), a: (f64, f64), b: (f64, f64), rgb: [u8; 3]) {
    let steps = (dist(a, b) / (0.5 * CELL_M)).ceil().clamp(0.0, 1e5) as usize;
    for s in 0..=steps {
        let t = if steps == 0 {
            0.0
        } else {
            s as f64 / steps as f64
        };
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        if x.is_finite() && y.is_finite() {
            put(
                (x / CELL_M).floor() as i64,
                (y / CELL_M).floor() as i64,
                rgb,
            );
        }
    }
}

/// Plots a `(2r + 1)²` square marker into a debug image through `put`.
fn marker(put: &mut dyn FnMut(i64, i64, [u8; 3]), p: (f64, f64), r: i64, rgb: [u8; 3]) {
    if !(p.0.is_finite() && p.1.is_finite() && p.0.abs() < 1e9 && p.1.abs() < 1e9) {
        return;
    }
    let (cx, cy) = ((p.0 / CELL_M).floor() as i64, (p.1 / CELL_M).floor() as i64);
    for dy in -r..=r {
        for dx in -r..=r {
            put(cx + dx, cy + dy, rgb);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{bookstore, half_seen_room};
    use super::super::{predict, HullConfig};
    use super::*;

    #[test]
    fn bookstore_window_yields_regions_and_a_debug_image() {
        // Cost: `hull_predict_384x384` in benches/brain.rs.
        let (g, win) = bookstore();
        let pred = predict(&g, win, (5.0, 3.8), &HullConfig::default());
        assert!(!pred.regions.is_empty());
        let (w, h, rgb) = debug_rgb(&pred, &g, Some((5.0, 3.8)));
        assert_eq!((w, h, rgb.len()), (400, 300, 400 * 300 * 3));
    }

    #[test]
    fn debug_image_colours() {
        let (g, win) = half_seen_room();
        let pred = predict(&g, win, (1.5, 1.5), &HullConfig::default());
        let goal = pred.regions[0].goal;
        let (w, h, rgb) = debug_rgb(&pred, &g, Some(goal));
        assert_eq!((w, h), (win.width(), win.height()));
        let px = |gx: i64, gy: i64| {
            let o = (((win.max_gy - gy) as usize) * w + (gx - win.min_gx) as usize) * 3;
            [rgb[o], rgb[o + 1], rgb[o + 2]]
        };
        assert_eq!(px(100, 70), [170, 230, 170]);
        assert_eq!(px(40, 40), [255, 255, 255]);
        assert_eq!(px(125, 85), [128, 128, 128]);
        let gx = (goal.0 / CELL_M).floor() as i64;
        let gy = (goal.1 / CELL_M).floor() as i64;
        assert_eq!(px(gx, gy), [255, 0, 255]);
        assert_eq!(px(120, 80), [255, 255, 0]);
        assert!(rgb.chunks(3).any(|p| p == [255, 0, 0]));
        assert!(rgb.chunks(3).any(|p| p == [0, 0, 255]));
    }
}
