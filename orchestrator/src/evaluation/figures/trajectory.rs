//! True and estimated paths per agent over a greyscale map (the paper's Fig. 5).

use std::path::Path;

use anyhow::bail;
use ipc_types::raster::GreyImage;

use super::axes::{clip_polylines, good_point};
use super::canvas::{draw_legend, legend_width, Canvas, HAlign, LegendEntry, VAlign, LEGEND_ROW};
use super::grid::{GRID_MAX_WIDTH, GRID_MIN_WIDTH, GRID_TITLE_HEIGHT};
use super::{series_colour, BLACK, TITLE_SIZE};

/// One agent's `(label, true_path, estimated_path)` for [`write_trajectory_plot`], world
/// positions in metres.
pub type AgentPaths = (String, Vec<(f64, f64)>, Vec<(f64, f64)>);

/// One accepted loop closure of an agent's pose graph: its two key frames' world positions
/// (m), drawn as a line between them.
pub type ClosureSegment = ((f64, f64), (f64, f64));

/// Colour of the loop-closure lines (not in the series palette, so it reads as its own
/// layer over every agent's paths).
pub const CLOSURE_COLOUR: [u8; 3] = [0xff, 0x00, 0xff];

/// Largest background drawn by [`write_trajectory_plot`], in pixels.
const TRAJ_MAX_W: f64 = 860.0;
const TRAJ_MAX_H: f64 = 680.0;

/// Writes agents' trajectories over a greyscale map: for each `(label, true_path,
/// estimated_path)` the true path is a solid line and the estimate a dashed line of the same
/// colour, the true start a dot; legend on the right. `world_to_pixel(x, y)` maps a world
/// position to continuous pixel coordinates of `background` (column, row from the top; (0, 0)
/// is the top-left corner of the top-left pixel, so pixel (c, r)'s centre is
/// (c + 0.5, r + 0.5)). The background is enlarged by an integer factor or shrunk to fit
/// about 860×680; paths are clipped to it; non-finite points break a line.
pub fn write_trajectory_plot(
    path: &Path,
    title: &str,
    background: &GreyImage,
    world_to_pixel: impl Fn(f64, f64) -> (f64, f64),
    paths: &[AgentPaths],
) -> anyhow::Result<()> {
    write_trajectory_plot_with_closures(path, title, background, world_to_pixel, paths, &[])
}

/// [`write_trajectory_plot`] with the agents' accepted loop closures drawn over the paths:
/// a [`CLOSURE_COLOUR`] line between the two key frames of each, dots at both ends, and a
/// legend entry with their number.
pub fn write_trajectory_plot_with_closures(
    path: &Path,
    title: &str,
    background: &GreyImage,
    world_to_pixel: impl Fn(f64, f64) -> (f64, f64),
    paths: &[AgentPaths],
    closures: &[ClosureSegment],
) -> anyhow::Result<()> {
    if background.width() == 0 || background.height() == 0 {
        bail!(
            "trajectory background image is empty ({}×{})",
            background.width(),
            background.height()
        );
    }
    let (bw, bh) = (background.width() as f64, background.height() as f64);
    let fit = (TRAJ_MAX_W / bw).min(TRAJ_MAX_H / bh);
    let s = if fit >= 1.0 { fit.floor() } else { fit };
    let iw = ((bw * s).round() as usize).max(1);
    let ih = ((bh * s).round() as usize).max(1);
    let (sx, sy) = (iw as f64 / bw, ih as f64 / bh);

    let mut entries = path_legend(paths);
    if !closures.is_empty() {
        entries.push(LegendEntry {
            label: format!("loop closures ({})", closures.len()),
            colour: CLOSURE_COLOUR,
            width: 1.5,
            dash: None,
        });
    }
    let pad = 16usize;
    let probe = Canvas::new(1, 1)?;
    let legend_w = legend_width(&probe, &entries).ceil() as usize;
    let legend_h = (entries.len() as f32 * LEGEND_ROW + 10.0).ceil() as usize;
    let title_w = probe.text_width(title, TITLE_SIZE).ceil() as usize + 2 * pad;
    let width = (iw + 2 * pad + if legend_w > 0 { legend_w + pad } else { 0 })
        .max(title_w.min(GRID_MAX_WIDTH))
        .max(GRID_MIN_WIDTH);
    let height = GRID_TITLE_HEIGHT + ih.max(legend_h) + 2 * pad;
    let mut c = Canvas::new(width as u32, height as u32)?;
    let t = c.fit_text(title, TITLE_SIZE, width as f32 - 20.0);
    c.text(
        &t,
        width as f32 / 2.0,
        12.0,
        TITLE_SIZE,
        BLACK,
        HAlign::Centre,
        VAlign::Top,
    );

    let (ox, oy) = (pad, GRID_TITLE_HEIGHT + pad);
    c.grey_image(background, ox, oy, iw, ih);
    c.stroke_rect(
        ox as f32 - 0.5,
        oy as f32 - 0.5,
        iw as f32 + 1.0,
        ih as f32 + 1.0,
        [0x80, 0x80, 0x80],
        1.0,
    );
    let rect = (ox as f64, oy as f64, (ox + iw) as f64, (oy + ih) as f64);
    let to_canvas = |p: (f64, f64)| -> Option<(f64, f64)> {
        if !good_point(p) {
            return None;
        }
        let (u, v) = world_to_pixel(p.0, p.1);
        let q = (ox as f64 + u * sx, oy as f64 + v * sy);
        good_point(q).then_some(q)
    };
    draw_paths(&mut c, paths, rect, to_canvas);
    draw_closures(&mut c, closures, rect, to_canvas);
    draw_legend(&mut c, (ox + iw + pad) as f32, oy as f32, &entries);
    c.save(path)
}
/// Two legend entries per agent: its true path (solid) and its estimate (dashed).
fn path_legend(paths: &[AgentPaths]) -> Vec<LegendEntry> {
    let mut entries = Vec::new();
    for (i, (label, truth, est)) in paths.iter().enumerate() {
        let label = if label.is_empty() {
            format!("agent {}", i + 1)
        } else {
            label.clone()
        };
        let nodata = |p: &Vec<(f64, f64)>| {
            if p.iter().any(|&q| good_point(q)) {
                ""
            } else {
                " (no data)"
            }
        };
        entries.push(LegendEntry {
            label: format!("{label} true{}", nodata(truth)),
            colour: series_colour(i),
            width: 2.5,
            dash: None,
        });
        entries.push(LegendEntry {
            label: format!("{label} estimated{}", nodata(est)),
            colour: series_colour(i),
            width: 2.0,
            dash: Some(vec![7.0, 4.0]),
        });
    }
    entries
}

/// The closures' lines (clipped to `rect`) and their end dots.
fn draw_closures(
    c: &mut Canvas,
    closures: &[ClosureSegment],
    rect: (f64, f64, f64, f64),
    to_canvas: impl Fn((f64, f64)) -> Option<(f64, f64)>,
) {
    for &(a, b) in closures {
        let (lines, singles) = clip_polylines([to_canvas(a), to_canvas(b)], rect);
        for l in &lines {
            c.polyline(l, CLOSURE_COLOUR, 1.5, None);
            for p in [l.first(), l.last()].into_iter().flatten() {
                c.circle(p.0, p.1, 2.5, CLOSURE_COLOUR, None);
            }
        }
        for p in singles {
            c.circle(p.0, p.1, 2.5, CLOSURE_COLOUR, None);
        }
    }
}

/// Each agent's estimated (dashed) then true (solid) path, clipped to `rect`, and a dot on
/// its true start.
fn draw_paths(
    c: &mut Canvas,
    paths: &[AgentPaths],
    rect: (f64, f64, f64, f64),
    to_canvas: impl Fn((f64, f64)) -> Option<(f64, f64)>,
) {
    for (i, (_, truth, est)) in paths.iter().enumerate() {
        let colour = series_colour(i);
        let (lines, singles) = clip_polylines(est.iter().map(|&p| to_canvas(p)), rect);
        for l in &lines {
            c.polyline(l, colour, 2.0, Some(&[7.0, 4.0]));
        }
        for p in singles {
            c.circle(p.0, p.1, 2.5, colour, None);
        }
        let (lines, singles) = clip_polylines(truth.iter().map(|&p| to_canvas(p)), rect);
        for l in &lines {
            c.polyline(l, colour, 2.5, None);
        }
        for p in singles {
            c.circle(p.0, p.1, 3.0, colour, None);
        }
        // Start marker on the first good true point.
        if let Some(q) = truth.iter().find_map(|&p| to_canvas(p)) {
            if q.0 >= rect.0 && q.0 <= rect.2 && q.1 >= rect.1 && q.1 <= rect.3 {
                c.circle(q.0 as f32, q.1 as f32, 5.0, colour, Some(BLACK));
            }
        }
    }
}
