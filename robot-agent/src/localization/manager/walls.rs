//! Walls between two points on a map (the map coupling of the RSSI model).

use ipc_types::tiles::{CELL_M, LOGODDS_OCCUPIED_Q};

use super::super::OccupancyView;

/// Walls between two points of the own frame on a map: free→occupied transitions along the
/// segment (the world-server's radio model counts walls the same way on the true grid).
pub fn count_walls<V: OccupancyView + ?Sized>(map: &V, a: (f64, f64), b: (f64, f64)) -> u32 {
    // Amanatides–Woo traversal of the cells the segment crosses.
    let (x0, y0) = (a.0 / CELL_M, a.1 / CELL_M);
    let (x1, y1) = (b.0 / CELL_M, b.1 / CELL_M);
    let (dx, dy) = (x1 - x0, y1 - y0);
    if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite())
        || dx.abs() + dy.abs() > 1e5
    {
        return 0;
    }
    let (mut ix, mut iy) = (x0.floor() as i64, y0.floor() as i64);
    let (ex, ey) = (x1.floor() as i64, y1.floor() as i64);
    let step_x: i64 = if dx > 0.0 { 1 } else { -1 };
    let step_y: i64 = if dy > 0.0 { 1 } else { -1 };
    let t_delta_x = if dx != 0.0 {
        (1.0 / dx).abs()
    } else {
        f64::INFINITY
    };
    let t_delta_y = if dy != 0.0 {
        (1.0 / dy).abs()
    } else {
        f64::INFINITY
    };
    let mut t_max_x = if dx > 0.0 {
        (ix as f64 + 1.0 - x0) * t_delta_x
    } else if dx < 0.0 {
        (x0 - ix as f64) * t_delta_x
    } else {
        f64::INFINITY
    };
    let mut t_max_y = if dy > 0.0 {
        (iy as f64 + 1.0 - y0) * t_delta_y
    } else if dy < 0.0 {
        (y0 - iy as f64) * t_delta_y
    } else {
        f64::INFINITY
    };
    let max_steps = (ex - ix).unsigned_abs() + (ey - iy).unsigned_abs();
    let mut walls = 0;
    // The robots' own cells never count as a wall.
    let mut inside = true;
    for _ in 0..=max_steps {
        let occ = map.cell(ix, iy) >= LOGODDS_OCCUPIED_Q;
        if occ && !inside {
            walls += 1;
        }
        inside = occ;
        if ix == ex && iy == ey {
            break;
        }
        if t_max_x < t_max_y {
            ix += step_x;
            t_max_x += t_delta_x;
        } else {
            iy += step_y;
            t_max_y += t_delta_y;
        }
    }
    walls
}
