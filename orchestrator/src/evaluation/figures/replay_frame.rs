//! One frame of `orchestrator replay` (issue 16): the team map at that moment over the
//! world, every robot's true body and trail, its goal and planned path, and the radio
//! links between the robots coloured by RSSI; a title line and a legend.

use std::path::Path;

use anyhow::bail;
use ipc_types::raster::GreyImage;

use super::axes::{clip_polylines, good_point};
use super::canvas::{draw_legend, legend_width, Canvas, HAlign, LegendEntry, VAlign, LEGEND_ROW};
use super::grid::{GRID_MIN_WIDTH, GRID_TITLE_HEIGHT};
use super::BLACK;

/// Largest map drawn, in pixels (the background is enlarged by an integer factor or shrunk
/// to fit).
const MAX_W: f64 = 860.0;
const MAX_H: f64 = 680.0;
const TITLE_SIZE: f32 = 16.0;

/// One robot in a replay frame; positions in `world` metres.
#[derive(Debug, Clone, Default)]
pub struct ReplayRobot {
    pub label: String,
    pub colour: [u8; 3],
    /// True pose `(x, y, yaw)`.
    pub pose: Option<(f64, f64, f64)>,
    /// True positions so far.
    pub trail: Vec<(f64, f64)>,
    pub goal: Option<(f64, f64)>,
    pub path: Vec<(f64, f64)>,
}

/// A radio link between two true positions.
#[derive(Debug, Clone, Copy)]
pub struct ReplayLink {
    pub a: (f64, f64),
    pub b: (f64, f64),
    pub colour: [u8; 3],
}

/// What [`write_replay_frame`] draws.
pub struct ReplayFrame<'a> {
    pub title: String,
    /// The map on the world grid, north up (row 0 is the largest y).
    pub background: &'a GreyImage,
    /// World position → continuous pixel of `background` (column, row from the top).
    pub world_to_pixel: &'a dyn Fn(f64, f64) -> (f64, f64),
    /// Robot radius in background pixels (drawn at least 4 px).
    pub robot_radius_px: f64,
    pub robots: Vec<ReplayRobot>,
    pub links: Vec<ReplayLink>,
    /// Extra legend lines under the robots (e.g. the link colour scale).
    pub notes: Vec<(String, [u8; 3])>,
}

/// Draws one frame and writes it as PNG.
pub fn write_replay_frame(path: &Path, f: &ReplayFrame<'_>) -> anyhow::Result<()> {
    let bg = f.background;
    if bg.width() == 0 || bg.height() == 0 {
        bail!(
            "replay background is empty ({}×{})",
            bg.width(),
            bg.height()
        );
    }
    let (bw, bh) = (bg.width() as f64, bg.height() as f64);
    let fit = (MAX_W / bw).min(MAX_H / bh);
    let s = if fit >= 1.0 { fit.floor() } else { fit };
    let iw = ((bw * s).round() as usize).max(1);
    let ih = ((bh * s).round() as usize).max(1);
    let (sx, sy) = (iw as f64 / bw, ih as f64 / bh);

    let mut entries: Vec<LegendEntry> = f
        .robots
        .iter()
        .map(|r| LegendEntry {
            label: r.label.clone(),
            colour: r.colour,
            width: 3.0,
            dash: None,
        })
        .collect();
    entries.extend(f.notes.iter().map(|(label, colour)| LegendEntry {
        label: label.clone(),
        colour: *colour,
        width: 2.0,
        dash: Some(vec![5.0, 3.0]),
    }));
    let pad = 14usize;
    let probe = Canvas::new(1, 1)?;
    let legend_w = legend_width(&probe, &entries).ceil() as usize;
    let legend_h = (entries.len() as f32 * LEGEND_ROW + 10.0).ceil() as usize;
    let width = (iw + 3 * pad + legend_w).max(GRID_MIN_WIDTH);
    let height = GRID_TITLE_HEIGHT + ih.max(legend_h) + 2 * pad;
    let mut c = Canvas::new(width as u32, height as u32)?;
    let title = c.fit_text(&f.title, TITLE_SIZE, width as f32 - 20.0);
    c.text(
        &title,
        width as f32 / 2.0,
        12.0,
        TITLE_SIZE,
        BLACK,
        HAlign::Centre,
        VAlign::Top,
    );
    let (ox, oy) = (pad, GRID_TITLE_HEIGHT + pad);
    c.grey_image(bg, ox, oy, iw, ih);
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
        let (u, v) = (f.world_to_pixel)(p.0, p.1);
        let q = (ox as f64 + u * sx, oy as f64 + v * sy);
        good_point(q).then_some(q)
    };
    let inside = |q: (f64, f64)| q.0 >= rect.0 && q.0 <= rect.2 && q.1 >= rect.1 && q.1 <= rect.3;

    for l in &f.links {
        let (lines, _) = clip_polylines([to_canvas(l.a), to_canvas(l.b)], rect);
        for seg in &lines {
            c.polyline(seg, l.colour, 2.5, Some(&[6.0, 4.0]));
        }
    }
    for r in &f.robots {
        let (lines, _) = clip_polylines(r.trail.iter().map(|&p| to_canvas(p)), rect);
        for l in &lines {
            c.polyline(l, r.colour, 1.5, None);
        }
        let (lines, _) = clip_polylines(r.path.iter().map(|&p| to_canvas(p)), rect);
        for l in &lines {
            c.polyline(l, r.colour, 2.0, Some(&[3.0, 3.0]));
        }
        if let Some(q) = r.goal.and_then(to_canvas).filter(|&q| inside(q)) {
            let (x, y, d) = (q.0 as f32, q.1 as f32, 7.0);
            c.polyline(&[(x - d, y - d), (x + d, y + d)], r.colour, 3.0, None);
            c.polyline(&[(x - d, y + d), (x + d, y - d)], r.colour, 3.0, None);
        }
    }
    let rad = (f.robot_radius_px * sx).max(4.0);
    for r in &f.robots {
        let Some((x, y, yaw)) = r.pose else {
            continue;
        };
        let Some(q) = to_canvas((x, y)).filter(|&q| inside(q)) else {
            continue;
        };
        c.circle(q.0 as f32, q.1 as f32, rad as f32, r.colour, Some(BLACK));
        // Heading: north-up image, so +y in the world is up on the canvas.
        let h = (q.0 + 1.8 * rad * yaw.cos(), q.1 - 1.8 * rad * yaw.sin());
        c.polyline(
            &[(q.0 as f32, q.1 as f32), (h.0 as f32, h.1 as f32)],
            BLACK,
            2.0,
            None,
        );
    }
    draw_legend(&mut c, (ox + iw + pad) as f32, oy as f32, &entries);
    c.save(path)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn draws_robots_goals_and_links() {
        let dir = tempfile::tempdir().unwrap();
        let bg = GreyImage::filled(40, 30, 205);
        let map = |x: f64, y: f64| (x / 0.05, 30.0 - y / 0.05);
        let frame = ReplayFrame {
            title: "t = 5 s".into(),
            background: &bg,
            world_to_pixel: &map,
            robot_radius_px: 2.0,
            robots: vec![ReplayRobot {
                label: "robot 0".into(),
                colour: [200, 30, 30],
                pose: Some((1.0, 0.7, 0.5)),
                trail: vec![(0.2, 0.2), (1.0, 0.7)],
                goal: Some((1.8, 1.2)),
                path: vec![(1.0, 0.7), (1.8, 1.2)],
            }],
            links: vec![ReplayLink {
                a: (1.0, 0.7),
                b: (0.3, 1.2),
                colour: [30, 200, 30],
            }],
            notes: vec![("link ≥ −50 dBm".into(), [30, 200, 30])],
        };
        let p = dir.path().join("f.png");
        write_replay_frame(&p, &frame).unwrap();
        assert!(std::fs::metadata(&p).unwrap().len() > 100);
        let empty = GreyImage::filled(0, 0, 0);
        let bad = ReplayFrame {
            background: &empty,
            ..frame
        };
        assert!(write_replay_frame(&p, &bad).is_err());
    }
}
