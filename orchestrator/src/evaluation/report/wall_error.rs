//! `maps/wall-error-<i>.png` (issue 13, item 4): where an agent's final fused map is wrong.
//!
//! On the world grid, north up, each cell drawn as a `SCALE × SCALE` block:
//!
//! * background, the ground truth in greys: free light, true walls mid grey, the rest (solid
//!   interior, outside) between;
//! * the map's occupied cells coloured by their distance to the nearest true wall: green up
//!   to 0.05 m (one cell), through yellow (0.125 m) to red from 0.2 m on;
//! * seen true wall cells with no occupied map cell within 0.10 m (missed walls): magenta;
//! * closed doorways: a blue ring around the gap.

use std::path::Path;

use anyhow::Context;
use ipc_types::raster::RgbImage;
use world_server::world::World;

use crate::evaluation::edt::NO_SOURCE;
use crate::evaluation::mapmetrics::{occupied_d2, TruthGrid, WALL_TOLERANCE_M};
use crate::evaluation::maps::{self, CellClass};
use crate::evaluation::placement::start_of;
use crate::evaluation::record::RunRecord;

/// Truly free cells.
pub const FREE_RGB: [u8; 3] = [246, 246, 246];
/// True wall cells.
pub const WALL_RGB: [u8; 3] = [150, 150, 150];
/// Solid interior and outside.
pub const SOLID_RGB: [u8; 3] = [212, 212, 212];
/// Occupied map cell on a true wall (≤ 0.05 m).
pub const GOOD_RGB: [u8; 3] = [0, 170, 0];
/// Occupied map cell 0.125 m from a true wall.
pub const MID_RGB: [u8; 3] = [235, 200, 0];
/// Occupied map cell ≥ 0.2 m from any true wall.
pub const BAD_RGB: [u8; 3] = [220, 0, 0];
/// A seen true wall the map missed.
pub const MISSED_RGB: [u8; 3] = [255, 0, 255];
/// Ring around a closed doorway.
pub const DOOR_RGB: [u8; 3] = [0, 90, 255];

/// Distance up to which an occupied cell is green, metres.
pub const GOOD_M: f64 = 0.05;
/// Distance from which an occupied cell is red, metres.
pub const BAD_M: f64 = 0.2;

/// Pixels per cell: 2 for worlds up to 800 cells across (so single cells show), else 1.
fn scale_of(world: &World) -> usize {
    if world.width.max(world.height) <= 800 {
        2
    } else {
        1
    }
}

fn lerp(a: [u8; 3], b: [u8; 3], t: f64) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let mut out = [0u8; 3];
    for k in 0..3 {
        out[k] = (a[k] as f64 + (b[k] as f64 - a[k] as f64) * t).round() as u8;
    }
    out
}

/// Colour of an occupied map cell `d_m` from the nearest true wall.
pub fn error_colour(d_m: f64) -> [u8; 3] {
    let mid = (GOOD_M + BAD_M) / 2.0;
    if !d_m.is_finite() || d_m >= BAD_M {
        BAD_RGB
    } else if d_m <= GOOD_M {
        GOOD_RGB
    } else if d_m <= mid {
        lerp(GOOD_RGB, MID_RGB, (d_m - GOOD_M) / (mid - GOOD_M))
    } else {
        lerp(MID_RGB, BAD_RGB, (d_m - mid) / (BAD_M - mid))
    }
}

/// The wall-error picture of one classified map (indexed like `world.occupied`).
pub fn wall_error_image(world: &World, truth: &TruthGrid, classes: &[CellClass]) -> RgbImage {
    let (w, h) = (world.width, world.height);
    let s = scale_of(world);
    let res = world.resolution_m;
    let mut img = RgbImage::filled(w * s, h * s, SOLID_RGB);
    let map_d2 = occupied_d2(truth, classes);
    let tol = WALL_TOLERANCE_M / res;
    let tol2 = tol * tol + 1e-6;
    let put_cell = |img: &mut RgbImage, cx: usize, cy: usize, rgb: [u8; 3]| {
        let row = (h - 1 - cy) * s;
        for dy in 0..s {
            for dx in 0..s {
                img.put(cx * s + dx, row + dy, rgb);
            }
        }
    };
    for cy in 0..h {
        for cx in 0..w {
            let i = cy * w + cx;
            let class = classes.get(i).copied().unwrap_or(CellClass::Unknown);
            let rgb = if class == CellClass::Occupied {
                let d2 = truth.wall_d2[i];
                if d2 == NO_SOURCE {
                    BAD_RGB
                } else {
                    error_colour((d2 as f64).sqrt() * res)
                }
            } else if truth.seen_wall[i] && (map_d2[i] == NO_SOURCE || map_d2[i] as f64 > tol2) {
                MISSED_RGB
            } else if truth.wall[i] {
                WALL_RGB
            } else if truth.solid[i] {
                SOLID_RGB
            } else {
                FREE_RGB
            };
            put_cell(&mut img, cx, cy, rgb);
        }
    }
    // Rings around the closed doorways.
    for (d, core) in truth.doorways.iter().zip(&truth.door_cores) {
        if !core
            .iter()
            .any(|&i| classes.get(i) == Some(&CellClass::Occupied))
        {
            continue;
        }
        let radius_px = (d.width_m / 2.0 + 0.15) / res * s as f64;
        let cx_px = (d.center_m.0 - world.origin_x_m) / res * s as f64;
        let cy_px = (h * s) as f64 - (d.center_m.1 - world.origin_y_m) / res * s as f64;
        ring(&mut img, cx_px, cy_px, radius_px, 1.0 + s as f64, DOOR_RGB);
    }
    img
}

/// A ring of `thickness_px` at radius `radius_px` around the pixel point (cx, cy).
fn ring(img: &mut RgbImage, cx: f64, cy: f64, radius_px: f64, thickness_px: f64, rgb: [u8; 3]) {
    let reach = radius_px + thickness_px;
    let (c0, c1) = ((cx - reach).floor().max(0.0), (cx + reach).ceil());
    let (r0, r1) = ((cy - reach).floor().max(0.0), (cy + reach).ceil());
    for row in r0 as usize..(r1 as usize).min(img.height()) {
        for col in c0 as usize..(c1 as usize).min(img.width()) {
            let d = (col as f64 + 0.5 - cx).hypot(row as f64 + 0.5 - cy);
            if (d - radius_px).abs() <= thickness_px / 2.0 {
                img.put(col, row, rgb);
            }
        }
    }
}

/// Writes `maps/wall-error-<id>.png` for every agent whose final fused map is known.
pub fn write_wall_error_maps(
    dir: &Path,
    record: &RunRecord,
    world: &World,
    truth: &TruthGrid,
) -> anyhow::Result<()> {
    let maps_dir = dir.join("maps");
    std::fs::create_dir_all(&maps_dir)
        .with_context(|| format!("cannot create {}", maps_dir.display()))?;
    for agent in &record.agents {
        let (Some(fused), Some(start)) = (&agent.fused_map, start_of(record, agent.id)) else {
            continue;
        };
        let classes = maps::classify_agent_map(world, fused, start);
        let img = wall_error_image(world, truth, &classes);
        img.save_png(&maps_dir.join(format!("wall-error-{}.png", agent.id)))?;
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::evaluation::doorways::tests::two_rooms;

    #[test]
    fn colours_run_green_yellow_red() {
        assert_eq!(error_colour(0.0), GOOD_RGB);
        assert_eq!(error_colour(0.05), GOOD_RGB);
        assert_eq!(error_colour(0.125), MID_RGB);
        assert_eq!(error_colour(0.2), BAD_RGB);
        assert_eq!(error_colour(f64::INFINITY), BAD_RGB);
        let c = error_colour(0.16);
        assert!(c[0] > MID_RGB[0] - 20 && c[1] < MID_RGB[1] && c[1] > 0);
    }

    #[test]
    fn picture_marks_errors_misses_and_closed_doors() {
        let world = two_rooms(40, 2, 18, 20);
        let seen = vec![true; world.width * world.height];
        let truth = TruthGrid::new(&world, &seen);
        let (w, h) = (world.width, world.height);
        // The map: the left border only (on the wall), a false wall 0.5 m inside the left
        // room, and the door closed.
        let mut classes = vec![CellClass::Unknown; w * h];
        for cy in 0..h {
            classes[cy * w] = CellClass::Occupied;
            classes[cy * w + 10] = CellClass::Occupied;
        }
        for &i in &truth.doorways[0].cells {
            classes[i] = CellClass::Occupied;
        }
        let img = wall_error_image(&world, &truth, &classes);
        let s = scale_of(&world);
        assert_eq!((img.width(), img.height()), (w * s, h * s));
        let px = |cx: usize, cy: usize| img.get(cx * s, (h - 1 - cy) * s).unwrap();
        assert_eq!(px(0, 20), GOOD_RGB);
        assert_eq!(px(10, 20), BAD_RGB);
        // The right border was seen and not mapped.
        assert_eq!(px(w - 1, 20), MISSED_RGB);
        // Free cells far from anything keep the truth's background.
        assert_eq!(px(20, 30), FREE_RGB);
        assert!(img.pixels().any(|p| p == DOOR_RGB));
        let dir = tempfile::tempdir().unwrap();
        img.save_png(&dir.path().join("w.png")).unwrap();
        // An open door gets no ring.
        for &i in &truth.doorways[0].cells {
            classes[i] = CellClass::Free;
        }
        assert!(!wall_error_image(&world, &truth, &classes)
            .pixels()
            .any(|p| p == DOOR_RGB));
    }
}
