//! Line plots over shared axes (exploration progress and localization error over time,
//! the paper's Fig. 4).

use std::path::Path;

use super::axes::{clip_polylines, format_tick, good_point, nice_ticks, widen_range};
use super::canvas::{draw_legend, legend_width, Canvas, HAlign, LegendEntry, VAlign};
use super::{
    series_colour, series_dash, AXIS, BLACK, GRID, LABEL_SIZE, PLOT_HEIGHT, PLOT_WIDTH, TEXT,
    TICK_SIZE, TITLE_SIZE,
};

/// One line of a [`LinePlot`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// A line plot: one or more series over shared axes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LinePlot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Fixed y range (e.g. `(0.0, 1.0)` for a fraction); `None` fits the data.
    pub y_range: Option<(f64, f64)>,
}

/// Data ranges and ticks of a plot.
struct Axes {
    xlo: f64,
    xhi: f64,
    ylo: f64,
    yhi: f64,
    xticks: Vec<f64>,
    xstep: f64,
    yticks: Vec<f64>,
    ylabels: Vec<String>,
    /// Whether any series has a drawable point.
    has_data: bool,
}

impl Axes {
    /// Ranges fitted to the good points (or the plot's fixed y range), "nice" ticks inside.
    fn fit(plot: &LinePlot) -> Axes {
        let good: Vec<(f64, f64)> = plot
            .series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .filter(|&p| good_point(p))
            .collect();
        let (mut xlo, mut xhi) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut ylo, mut yhi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(x, y) in &good {
            xlo = xlo.min(x);
            xhi = xhi.max(x);
            ylo = ylo.min(y);
            yhi = yhi.max(y);
        }
        let (xlo, xhi) = if good.is_empty() {
            (0.0, 1.0)
        } else {
            widen_range(xlo, xhi)
        };
        let (ylo, yhi) = match plot.y_range {
            Some((a, b)) if a.is_finite() && b.is_finite() => widen_range(a, b),
            _ if good.is_empty() => (0.0, 1.0),
            _ => {
                let (a, b) = widen_range(ylo, yhi);
                let pad = (b - a) * 0.05;
                (a - pad, b + pad)
            }
        };
        let (xticks, xstep) = nice_ticks(xlo, xhi, 8);
        let (yticks, ystep) = nice_ticks(ylo, yhi, 7);
        let xticks: Vec<f64> = xticks
            .into_iter()
            .filter(|v| *v >= xlo - xstep * 1e-9 && *v <= xhi + xstep * 1e-9)
            .collect();
        let yticks: Vec<f64> = yticks
            .into_iter()
            .filter(|v| *v >= ylo - ystep * 1e-9 && *v <= yhi + ystep * 1e-9)
            .collect();
        let ylabels: Vec<String> = yticks.iter().map(|&v| format_tick(v, ystep)).collect();
        Axes {
            xlo,
            xhi,
            ylo,
            yhi,
            xticks,
            xstep,
            yticks,
            ylabels,
            has_data: !good.is_empty(),
        }
    }
}

/// The plot area in canvas pixels.
struct Frame {
    left: f32,
    right: f32,
    top: f32,
    bottom: f32,
}

impl Frame {
    /// Room on the left for the y-axis title and tick labels, on the right for the legend.
    fn layout(c: &Canvas, axes: &Axes, legend_w: f32) -> Frame {
        let (w, h) = (PLOT_WIDTH as f32, PLOT_HEIGHT as f32);
        let ytick_w = axes
            .ylabels
            .iter()
            .map(|l| c.text_width(l, TICK_SIZE))
            .fold(0.0f32, f32::max);
        let left = (12.0 + LABEL_SIZE + 12.0 + ytick_w + 8.0).round();
        let right = (w - 20.0 - if legend_w > 0.0 { legend_w + 12.0 } else { 0.0 }).round();
        Frame {
            left,
            right: right.max(left + 100.0),
            top: 48.0,
            bottom: h - 62.0,
        }
    }

    fn width(&self) -> f32 {
        self.right - self.left
    }

    fn height(&self) -> f32 {
        self.bottom - self.top
    }

    /// Canvas position of a data point.
    fn to_px(&self, a: &Axes, x: f64, y: f64) -> (f64, f64) {
        (
            f64::from(self.left) + (x - a.xlo) / (a.xhi - a.xlo) * f64::from(self.width()),
            f64::from(self.bottom) - (y - a.ylo) / (a.yhi - a.ylo) * f64::from(self.height()),
        )
    }
}

/// One legend entry per series; a series without a drawable point says "(no data)".
fn legend_entries(plot: &LinePlot) -> Vec<LegendEntry> {
    plot.series
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let has_data = s.points.iter().any(|&p| good_point(p));
            let label = if s.label.is_empty() {
                format!("series {}", i + 1)
            } else {
                s.label.clone()
            };
            LegendEntry {
                label: if has_data {
                    label
                } else {
                    format!("{label} (no data)")
                },
                colour: series_colour(i),
                width: 2.5,
                dash: series_dash(i),
            }
        })
        .collect()
}

/// Grid lines, tick marks and tick labels of both axes.
fn draw_ticks(c: &mut Canvas, a: &Axes, f: &Frame) {
    for &v in &a.xticks {
        let (px, _) = f.to_px(a, v, a.ylo);
        let px = px as f32;
        c.hv_line(px, f.top, px, f.bottom, GRID);
        c.hv_line(px, f.bottom, px, f.bottom + 5.0, AXIS);
        c.text(
            &format_tick(v, a.xstep),
            px,
            f.bottom + 8.0,
            TICK_SIZE,
            TEXT,
            HAlign::Centre,
            VAlign::Top,
        );
    }
    for (&v, label) in a.yticks.iter().zip(&a.ylabels) {
        let (_, py) = f.to_px(a, a.xlo, v);
        let py = py as f32;
        c.hv_line(f.left, py, f.right, py, GRID);
        c.hv_line(f.left - 5.0, py, f.left, py, AXIS);
        c.text(
            label,
            f.left - 8.0,
            py,
            TICK_SIZE,
            TEXT,
            HAlign::Right,
            VAlign::Middle,
        );
    }
}

/// The x-axis title below the plot, the y-axis title on the left (reading upwards).
fn draw_axis_titles(c: &mut Canvas, plot: &LinePlot, f: &Frame) {
    let xl = c.fit_text(&plot.x_label, LABEL_SIZE, f.width());
    c.text(
        &xl,
        (f.left + f.right) / 2.0,
        f.bottom + 32.0,
        LABEL_SIZE,
        BLACK,
        HAlign::Centre,
        VAlign::Top,
    );
    let yl = c.fit_text(&plot.y_label, LABEL_SIZE, f.height());
    c.text_vertical(
        &yl,
        12.0 + LABEL_SIZE / 2.0 + 2.0,
        (f.top + f.bottom) / 2.0,
        LABEL_SIZE,
        BLACK,
    );
}

/// Every series, clipped to the plot area (a little slack for the line width); a lone point
/// is a dot.
fn draw_series(c: &mut Canvas, plot: &LinePlot, a: &Axes, f: &Frame) {
    let rect = (
        f64::from(f.left),
        f64::from(f.top) - 1.0,
        f64::from(f.right),
        f64::from(f.bottom) + 1.0,
    );
    for (i, s) in plot.series.iter().enumerate() {
        let pts = s
            .points
            .iter()
            .map(|&p| good_point(p).then(|| f.to_px(a, p.0, p.1)));
        let (lines, singles) = clip_polylines(pts, rect);
        let colour = series_colour(i);
        let dash = series_dash(i);
        for l in &lines {
            c.polyline(l, colour, 2.5, dash.as_deref());
        }
        for p in singles {
            c.circle(p.0, p.1, 3.5, colour, None);
        }
    }
    if !a.has_data {
        c.text(
            "no data",
            (f.left + f.right) / 2.0,
            (f.top + f.bottom) / 2.0,
            LABEL_SIZE,
            [0x90, 0x90, 0x90],
            HAlign::Centre,
            VAlign::Middle,
        );
    }
}

/// Writes `plot` as a 900×600 RGB PNG: title on top, y-axis title on the left (vertical),
/// x-axis title below, light grid lines at the ticks, one colour per series, legend on the
/// right. Non-finite points are skipped (breaking the line), a lone point is drawn as a dot,
/// points outside a fixed `y_range` are clipped.
pub fn write_line_plot(path: &Path, plot: &LinePlot) -> anyhow::Result<()> {
    let mut c = Canvas::new(PLOT_WIDTH, PLOT_HEIGHT)?;
    let axes = Axes::fit(plot);
    let entries = legend_entries(plot);
    let frame = Frame::layout(&c, &axes, legend_width(&c, &entries));
    let w = PLOT_WIDTH as f32;
    let title = c.fit_text(&plot.title, TITLE_SIZE, w - 20.0);
    c.text(
        &title,
        w / 2.0,
        12.0,
        TITLE_SIZE,
        BLACK,
        HAlign::Centre,
        VAlign::Top,
    );
    draw_ticks(&mut c, &axes, &frame);
    draw_axis_titles(&mut c, plot, &frame);
    draw_series(&mut c, plot, &axes, &frame);
    // Axes box on top of the data.
    let f = &frame;
    c.stroke_rect(
        f.left + 0.5,
        f.top + 0.5,
        f.width() - 1.0,
        f.height() - 1.0,
        AXIS,
        1.0,
    );
    draw_legend(&mut c, f.right + 12.0, f.top, &entries);
    c.save(path)
}
