//! PNG figures for reports and benches (issue 6; the paper's Figs. 3–5).
//!
//! * [`write_line_plot`]: line plots with axes, ticks, tick labels, axis titles, a title and a
//!   legend (exploration progress and localization error over time, Fig. 4);
//! * [`write_image_grid`]: a grid of labelled greyscale images (final maps per method ×
//!   world, Fig. 3);
//! * [`write_trajectory_plot`]: true (solid) and estimated (dashed) paths per agent over a
//!   greyscale map (Fig. 5).
//!
//! Drawing is pure Rust: shapes by `tiny-skia` (anti-aliased, no system libraries), text by
//! `ab_glyph` with the DejaVu Sans font bundled in `orchestrator/assets/` (licence beside it),
//! so nothing is looked up on the machine or downloaded. Bad input never panics: non-finite
//! points are skipped (they break a line), degenerate ranges are widened, empty series are
//! listed in the legend as "(no data)".

use std::io::BufWriter;
use std::path::Path;

use ab_glyph::{point, Font, FontRef, PxScale, ScaleFont};
use anyhow::{bail, Context};
use tiny_skia::{
    FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Rect, Stroke, StrokeDash, Transform,
};

use crate::report::images::GreyImage;

/// DejaVu Sans 2.37 (Bitstream Vera licence, see `assets/LICENSE-DejaVuSans.txt`).
static FONT_TTF: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Width of a line plot, in pixels.
pub const PLOT_WIDTH: u32 = 900;
/// Height of a line plot, in pixels.
pub const PLOT_HEIGHT: u32 = 600;

/// Series colours (matplotlib's "tab10"), used in order; after ten the colours repeat with a
/// dash pattern so every series stays distinguishable.
pub const PALETTE: [[u8; 3]; 10] = [
    [0x1f, 0x77, 0xb4],
    [0xff, 0x7f, 0x0e],
    [0x2c, 0xa0, 0x2c],
    [0xd6, 0x27, 0x28],
    [0x94, 0x67, 0xbd],
    [0x8c, 0x56, 0x4b],
    [0xe3, 0x77, 0xc2],
    [0x7f, 0x7f, 0x7f],
    [0xbc, 0xbd, 0x22],
    [0x17, 0xbe, 0xcf],
];

/// Colour of the `i`-th series (or agent).
pub fn series_colour(i: usize) -> [u8; 3] {
    PALETTE[i % PALETTE.len()]
}

/// Dash pattern of the `i`-th line-plot series: solid for the first ten, then dashed variants.
fn series_dash(i: usize) -> Option<Vec<f32>> {
    match (i / PALETTE.len()) % 4 {
        0 => None,
        1 => Some(vec![10.0, 5.0]),
        2 => Some(vec![3.0, 3.0]),
        _ => Some(vec![10.0, 4.0, 3.0, 4.0]),
    }
}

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

const BLACK: [u8; 3] = [0, 0, 0];
const TEXT: [u8; 3] = [0x20, 0x20, 0x20];
const GRID: [u8; 3] = [0xe4, 0xe4, 0xe4];
const AXIS: [u8; 3] = [0x40, 0x40, 0x40];
const WHITE: [u8; 3] = [0xff, 0xff, 0xff];

const TITLE_SIZE: f32 = 20.0;
const LABEL_SIZE: f32 = 15.0;
const TICK_SIZE: f32 = 12.5;
const LEGEND_SIZE: f32 = 13.0;

/// Coordinates beyond this magnitude are treated as bad points.
const MAX_COORD: f64 = 1e300;

#[derive(Clone, Copy, PartialEq, Eq)]
enum HAlign {
    Left,
    Centre,
    Right,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum VAlign {
    Top,
    Middle,
}

/// Anti-aliased text coverage, `width × height`, row-major.
struct TextMask {
    width: usize,
    height: usize,
    coverage: Vec<f32>,
}

struct Canvas {
    pix: Pixmap,
    font: FontRef<'static>,
}

impl Canvas {
    fn new(width: u32, height: u32) -> anyhow::Result<Self> {
        let mut pix = Pixmap::new(width.max(1), height.max(1))
            .with_context(|| format!("cannot allocate a {width}×{height} figure"))?;
        pix.fill(tiny_skia::Color::WHITE);
        let font = FontRef::try_from_slice(FONT_TTF).context("bundled font does not parse")?;
        Ok(Canvas { pix, font })
    }

    fn width(&self) -> u32 {
        self.pix.width()
    }

    fn height(&self) -> u32 {
        self.pix.height()
    }

    fn paint(colour: [u8; 3], alpha: u8) -> Paint<'static> {
        let mut p = Paint::default();
        p.set_color_rgba8(colour[0], colour[1], colour[2], alpha);
        p.anti_alias = true;
        p
    }

    /// Blends `colour` into pixel (x, y) with coverage `a` ∈ [0, 1]; outside is ignored.
    fn blend(&mut self, x: i64, y: i64, colour: [u8; 3], a: f32) {
        if x < 0 || y < 0 || x >= i64::from(self.width()) || y >= i64::from(self.height()) {
            return;
        }
        let a = a.clamp(0.0, 1.0);
        if a <= 0.0 {
            return;
        }
        let i = (y as usize * self.width() as usize + x as usize) * 4;
        let data = self.pix.data_mut();
        for k in 0..3 {
            let d = f32::from(data[i + k]);
            let s = f32::from(colour[k]);
            data[i + k] = (d + (s - d) * a).round().clamp(0.0, 255.0) as u8;
        }
        data[i + 3] = 255;
    }

    fn set_pixel(&mut self, x: usize, y: usize, colour: [u8; 3]) {
        if x >= self.width() as usize || y >= self.height() as usize {
            return;
        }
        let i = (y * self.width() as usize + x) * 4;
        let data = self.pix.data_mut();
        data[i..i + 3].copy_from_slice(&colour);
        data[i + 3] = 255;
    }

    fn ascent_descent(&self, size: f32) -> (f32, f32) {
        let sf = self.font.as_scaled(PxScale::from(size));
        (sf.ascent(), sf.descent())
    }

    /// Advance width of `text` at `size` pixels.
    fn text_width(&self, text: &str, size: f32) -> f32 {
        let sf = self.font.as_scaled(PxScale::from(size));
        let mut x = 0.0;
        let mut prev = None;
        for c in text.chars().filter(|c| !c.is_control()) {
            let id = sf.glyph_id(c);
            if let Some(p) = prev {
                x += sf.kern(p, id);
            }
            x += sf.h_advance(id);
            prev = Some(id);
        }
        x
    }

    /// `text` shortened with "…" so that it is at most `max_width` pixels wide.
    fn fit_text(&self, text: &str, size: f32, max_width: f32) -> String {
        if self.text_width(text, size) <= max_width {
            return text.to_string();
        }
        let mut chars: Vec<char> = text.chars().collect();
        while !chars.is_empty() {
            chars.pop();
            let s: String = chars.iter().collect::<String>() + "…";
            if self.text_width(&s, size) <= max_width {
                return s;
            }
        }
        String::new()
    }

    /// Rasterises one line of text; the baseline is at `1 + ascent` from the mask's top.
    fn text_mask(&self, text: &str, size: f32) -> TextMask {
        let scale = PxScale::from(size);
        let sf = self.font.as_scaled(scale);
        let (ascent, descent) = (sf.ascent(), sf.descent());
        let width = (self.text_width(text, size).ceil() as usize) + 3;
        let height = ((ascent - descent).ceil() as usize) + 3;
        let mut coverage = vec![0.0f32; width * height];
        let mut x = 1.0f32;
        let mut prev = None;
        for c in text.chars().filter(|c| !c.is_control()) {
            let id = sf.glyph_id(c);
            if let Some(p) = prev {
                x += sf.kern(p, id);
            }
            let glyph = id.with_scale_and_position(scale, point(x, 1.0 + ascent));
            x += sf.h_advance(id);
            prev = Some(id);
            if let Some(og) = self.font.outline_glyph(glyph) {
                let b = og.px_bounds();
                og.draw(|gx, gy, c| {
                    let px = b.min.x as i64 + i64::from(gx);
                    let py = b.min.y as i64 + i64::from(gy);
                    if px >= 0 && py >= 0 && (px as usize) < width && (py as usize) < height {
                        let cell = &mut coverage[py as usize * width + px as usize];
                        *cell = (*cell + c).min(1.0);
                    }
                });
            }
        }
        TextMask {
            width,
            height,
            coverage,
        }
    }

    /// Draws `text` horizontally anchored at (x, y) by `h` and `v`.
    #[allow(clippy::too_many_arguments)] // private; each call reads better with plain args
    fn text(
        &mut self,
        text: &str,
        x: f32,
        y: f32,
        size: f32,
        colour: [u8; 3],
        h: HAlign,
        v: VAlign,
    ) {
        if text.is_empty() {
            return;
        }
        let m = self.text_mask(text, size);
        let (ascent, descent) = self.ascent_descent(size);
        let w = m.width as f32 - 3.0;
        let x0 = match h {
            HAlign::Left => x,
            HAlign::Centre => x - w / 2.0,
            HAlign::Right => x - w,
        } - 1.0;
        let y0 = match v {
            VAlign::Top => y,
            VAlign::Middle => y - (ascent - descent) / 2.0,
        } - 1.0;
        let (x0, y0) = (x0.round() as i64, y0.round() as i64);
        for my in 0..m.height {
            for mx in 0..m.width {
                let c = m.coverage[my * m.width + mx];
                if c > 0.0 {
                    self.blend(x0 + mx as i64, y0 + my as i64, colour, c);
                }
            }
        }
    }

    /// Draws `text` rotated 90° counter-clockwise (reading upwards), centred on (cx, cy).
    fn text_vertical(&mut self, text: &str, cx: f32, cy: f32, size: f32, colour: [u8; 3]) {
        if text.is_empty() {
            return;
        }
        let m = self.text_mask(text, size);
        let x0 = (cx - m.height as f32 / 2.0).round() as i64;
        let y0 = (cy - m.width as f32 / 2.0).round() as i64;
        for my in 0..m.height {
            for mx in 0..m.width {
                let c = m.coverage[my * m.width + mx];
                if c > 0.0 {
                    self.blend(x0 + my as i64, y0 + (m.width - 1 - mx) as i64, colour, c);
                }
            }
        }
    }

    fn fill_rect(&mut self, x: f32, y: f32, w: f32, h: f32, colour: [u8; 3], alpha: u8) {
        if let Some(r) = Rect::from_xywh(x, y, w, h) {
            self.pix
                .fill_rect(r, &Self::paint(colour, alpha), Transform::identity(), None);
        }
    }

    fn stroke_rect(&mut self, x: f32, y: f32, w: f32, h: f32, colour: [u8; 3], width: f32) {
        if let Some(r) = Rect::from_xywh(x, y, w, h) {
            let path = PathBuilder::from_rect(r);
            let stroke = Stroke {
                width,
                ..Stroke::default()
            };
            let mut paint = Self::paint(colour, 255);
            paint.anti_alias = false;
            self.pix
                .stroke_path(&path, &paint, &stroke, Transform::identity(), None);
        }
    }

    /// Axis-aligned 1-pixel line (crisp, no anti-aliasing) from (x0, y0) to (x1, y1).
    fn hv_line(&mut self, x0: f32, y0: f32, x1: f32, y1: f32, colour: [u8; 3]) {
        let (xa, xb) = (x0.min(x1).round() as i64, x0.max(x1).round() as i64);
        let (ya, yb) = (y0.min(y1).round() as i64, y0.max(y1).round() as i64);
        for y in ya..=yb {
            for x in xa..=xb {
                self.blend(x, y, colour, 1.0);
            }
        }
    }

    fn polyline(&mut self, pts: &[(f32, f32)], colour: [u8; 3], width: f32, dash: Option<&[f32]>) {
        if pts.len() < 2 {
            return;
        }
        let mut pb = PathBuilder::new();
        pb.move_to(pts[0].0, pts[0].1);
        for p in &pts[1..] {
            pb.line_to(p.0, p.1);
        }
        let Some(path) = pb.finish() else {
            return;
        };
        let stroke = Stroke {
            width,
            line_cap: if dash.is_some() {
                LineCap::Butt
            } else {
                LineCap::Round
            },
            line_join: LineJoin::Round,
            dash: dash.and_then(|d| StrokeDash::new(d.to_vec(), 0.0)),
            ..Stroke::default()
        };
        self.pix.stroke_path(
            &path,
            &Self::paint(colour, 255),
            &stroke,
            Transform::identity(),
            None,
        );
    }

    fn circle(&mut self, x: f32, y: f32, r: f32, fill: [u8; 3], outline: Option<[u8; 3]>) {
        let Some(path) = PathBuilder::from_circle(x, y, r) else {
            return;
        };
        self.pix.fill_path(
            &path,
            &Self::paint(fill, 255),
            FillRule::Winding,
            Transform::identity(),
            None,
        );
        if let Some(o) = outline {
            let stroke = Stroke {
                width: 1.2,
                ..Stroke::default()
            };
            self.pix.stroke_path(
                &path,
                &Self::paint(o, 255),
                &stroke,
                Transform::identity(),
                None,
            );
        }
    }

    /// Draws `img` resampled to `out_w × out_h` with its top-left corner at (x, y).
    fn grey_image(&mut self, img: &GreyImage, x: usize, y: usize, out_w: usize, out_h: usize) {
        let pixels = resample_grey(img, out_w, out_h);
        for oy in 0..out_h {
            for ox in 0..out_w {
                let g = pixels[oy * out_w + ox];
                self.set_pixel(x + ox, y + oy, [g, g, g]);
            }
        }
    }

    /// Writes an 8-bit RGB PNG.
    fn save(&self, path: &Path) -> anyhow::Result<()> {
        let (w, h) = (self.width(), self.height());
        let rgb: Vec<u8> = self
            .pix
            .data()
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        let file = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let mut enc = png::Encoder::new(BufWriter::new(file), w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc
            .write_header()
            .with_context(|| format!("cannot write PNG header to {}", path.display()))?;
        writer
            .write_image_data(&rgb)
            .with_context(|| format!("cannot write PNG data to {}", path.display()))?;
        writer
            .finish()
            .with_context(|| format!("cannot finish PNG {}", path.display()))?;
        Ok(())
    }
}

/// Box-filter resampling of a greyscale image (nearest neighbour when enlarging).
fn resample_grey(img: &GreyImage, out_w: usize, out_h: usize) -> Vec<u8> {
    let (sw, sh) = (img.width, img.height);
    if sw == 0 || sh == 0 || out_w == 0 || out_h == 0 || img.pixels.len() != sw * sh {
        return vec![205; out_w * out_h];
    }
    let span = |o: usize, src: usize, out: usize| {
        let a = o * src / out;
        let b = ((o + 1) * src).div_ceil(out).clamp(a + 1, src);
        (a, b)
    };
    let mut out = Vec::with_capacity(out_w * out_h);
    for oy in 0..out_h {
        let (y0, y1) = span(oy, sh, out_h);
        for ox in 0..out_w {
            let (x0, x1) = span(ox, sw, out_w);
            let mut sum = 0u64;
            for y in y0..y1 {
                for &v in &img.pixels[y * sw + x0..y * sw + x1] {
                    sum += u64::from(v);
                }
            }
            let n = ((y1 - y0) * (x1 - x0)) as u64;
            out.push(((sum + n / 2) / n) as u8);
        }
    }
    out
}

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
fn clip_segment(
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
type Polylines = (Vec<Vec<(f32, f32)>>, Vec<(f32, f32)>);

/// Splits a sequence of pixel-space points into drawable polylines clipped to `rect`:
/// non-finite points break the line; isolated points inside `rect` are returned separately
/// (to be drawn as markers).
fn clip_polylines(
    pts: impl IntoIterator<Item = Option<(f64, f64)>>,
    rect: (f64, f64, f64, f64),
) -> Polylines {
    let inside = |p: (f64, f64)| p.0 >= rect.0 && p.0 <= rect.2 && p.1 >= rect.1 && p.1 <= rect.3;
    let mut lines: Vec<Vec<(f32, f32)>> = Vec::new();
    let mut singles = Vec::new();
    // Runs of consecutive good points.
    let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for p in pts {
        match p {
            Some(p) if p.0.is_finite() && p.1.is_finite() => runs.last_mut().unwrap().push(p),
            _ => runs.push(Vec::new()),
        }
    }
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

fn good_point(p: (f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite() && p.0.abs() <= MAX_COORD && p.1.abs() <= MAX_COORD
}

/// One legend entry: a line sample and its label.
struct LegendEntry {
    label: String,
    colour: [u8; 3],
    width: f32,
    dash: Option<Vec<f32>>,
}

const LEGEND_ROW: f32 = 22.0;
const LEGEND_SAMPLE: f32 = 30.0;
const LEGEND_MAX_LABEL: f32 = 260.0;

fn legend_width(c: &Canvas, entries: &[LegendEntry]) -> f32 {
    if entries.is_empty() {
        return 0.0;
    }
    let w = entries
        .iter()
        .map(|e| c.text_width(&e.label, LEGEND_SIZE).min(LEGEND_MAX_LABEL))
        .fold(0.0f32, f32::max);
    w + LEGEND_SAMPLE + 26.0
}

/// Draws the legend box with its top-left corner at (x, y).
fn draw_legend(c: &mut Canvas, x: f32, y: f32, entries: &[LegendEntry]) {
    if entries.is_empty() {
        return;
    }
    let w = legend_width(c, entries);
    let h = entries.len() as f32 * LEGEND_ROW + 10.0;
    c.fill_rect(x, y, w, h, WHITE, 235);
    c.stroke_rect(x + 0.5, y + 0.5, w - 1.0, h - 1.0, [0xb0, 0xb0, 0xb0], 1.0);
    for (i, e) in entries.iter().enumerate() {
        let cy = y + 5.0 + LEGEND_ROW * (i as f32 + 0.5);
        let sx = x + 8.0;
        c.polyline(
            &[(sx, cy), (sx + LEGEND_SAMPLE, cy)],
            e.colour,
            e.width,
            e.dash.as_deref(),
        );
        let label = c.fit_text(&e.label, LEGEND_SIZE, LEGEND_MAX_LABEL);
        c.text(
            &label,
            sx + LEGEND_SAMPLE + 8.0,
            cy,
            LEGEND_SIZE,
            TEXT,
            HAlign::Left,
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
    let (w, h) = (PLOT_WIDTH as f32, PLOT_HEIGHT as f32);

    // Data ranges.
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

    // Legend entries.
    let entries: Vec<LegendEntry> = plot
        .series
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
        .collect();

    // Layout.
    let ytick_w = ylabels
        .iter()
        .map(|l| c.text_width(l, TICK_SIZE))
        .fold(0.0f32, f32::max);
    let legend_w = legend_width(&c, &entries);
    let left = (12.0 + LABEL_SIZE + 12.0 + ytick_w + 8.0).round();
    let right = (w - 20.0 - if legend_w > 0.0 { legend_w + 12.0 } else { 0.0 }).round();
    let top = 48.0f32;
    let bottom = h - 62.0;
    let right = right.max(left + 100.0);
    let (pw, ph) = (right - left, bottom - top);
    let to_px = |x: f64, y: f64| -> (f64, f64) {
        (
            f64::from(left) + (x - xlo) / (xhi - xlo) * f64::from(pw),
            f64::from(bottom) - (y - ylo) / (yhi - ylo) * f64::from(ph),
        )
    };

    // Title.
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

    // Grid, ticks and tick labels.
    for &v in &xticks {
        let (px, _) = to_px(v, ylo);
        let px = px as f32;
        c.hv_line(px, top, px, bottom, GRID);
        c.hv_line(px, bottom, px, bottom + 5.0, AXIS);
        c.text(
            &format_tick(v, xstep),
            px,
            bottom + 8.0,
            TICK_SIZE,
            TEXT,
            HAlign::Centre,
            VAlign::Top,
        );
    }
    for (&v, label) in yticks.iter().zip(&ylabels) {
        let (_, py) = to_px(xlo, v);
        let py = py as f32;
        c.hv_line(left, py, right, py, GRID);
        c.hv_line(left - 5.0, py, left, py, AXIS);
        c.text(
            label,
            left - 8.0,
            py,
            TICK_SIZE,
            TEXT,
            HAlign::Right,
            VAlign::Middle,
        );
    }

    // Axis titles.
    let xl = c.fit_text(&plot.x_label, LABEL_SIZE, pw);
    c.text(
        &xl,
        (left + right) / 2.0,
        bottom + 32.0,
        LABEL_SIZE,
        BLACK,
        HAlign::Centre,
        VAlign::Top,
    );
    let yl = c.fit_text(&plot.y_label, LABEL_SIZE, ph);
    c.text_vertical(
        &yl,
        12.0 + LABEL_SIZE / 2.0 + 2.0,
        (top + bottom) / 2.0,
        LABEL_SIZE,
        BLACK,
    );

    // Series, clipped to the plot area (a little slack for the line width).
    let rect = (
        f64::from(left),
        f64::from(top) - 1.0,
        f64::from(right),
        f64::from(bottom) + 1.0,
    );
    for (i, s) in plot.series.iter().enumerate() {
        let pts = s
            .points
            .iter()
            .map(|&p| good_point(p).then(|| to_px(p.0, p.1)));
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
    if good.is_empty() {
        c.text(
            "no data",
            (left + right) / 2.0,
            (top + bottom) / 2.0,
            LABEL_SIZE,
            [0x90, 0x90, 0x90],
            HAlign::Centre,
            VAlign::Middle,
        );
    }

    // Axes box on top of the data.
    c.stroke_rect(left + 0.5, top + 0.5, pw - 1.0, ph - 1.0, AXIS, 1.0);

    draw_legend(&mut c, right + 12.0, top, &entries);
    c.save(path)
}

/// Padding around each image of a grid, in pixels.
pub const GRID_PAD: usize = 10;
/// Height of the label row under each image of a grid.
pub const GRID_LABEL_HEIGHT: usize = 24;
/// Height of the title band on top of a grid.
pub const GRID_TITLE_HEIGHT: usize = 44;
/// Minimum width of a grid figure.
pub const GRID_MIN_WIDTH: usize = 320;
/// Maximum width of a grid figure (images are shrunk to fit).
pub const GRID_MAX_WIDTH: usize = 4000;

/// Geometry of an image grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridLayout {
    pub columns: usize,
    pub rows: usize,
    /// Common scale of every image (the same for all, so sizes stay comparable).
    pub scale: f64,
    /// Size of the largest image after scaling (each cell's image area).
    pub image_width: usize,
    pub image_height: usize,
    pub cell_width: usize,
    pub cell_height: usize,
    /// Size of the whole figure (before widening for a long title).
    pub width: usize,
    pub height: usize,
}

/// Common scale for images of at most `max_w × max_h`: small images are enlarged by an
/// integer factor (crisp cells, the largest side reaching about 300 px), large ones shrunk
/// so the largest side is 400 px, and everything shrunk to fit `max_total_w`.
fn image_scale(max_w: usize, max_h: usize, columns: usize, max_total_w: usize) -> f64 {
    let side = max_w.max(max_h).max(1) as f64;
    let mut s = if side <= 200.0 {
        (300.0 / side).floor().max(1.0)
    } else if side > 400.0 {
        400.0 / side
    } else {
        1.0
    };
    let avail = (max_total_w / columns.max(1))
        .saturating_sub(2 * GRID_PAD)
        .max(16) as f64;
    if max_w as f64 * s > avail {
        s = avail / max_w as f64;
    }
    s
}

/// Layout of a grid of images of the given `(width, height)` sizes in `columns` columns
/// (0 is taken as 1; more columns than images are reduced to the number of images).
pub fn grid_layout(sizes: &[(usize, usize)], columns: usize) -> GridLayout {
    let n = sizes.len();
    let columns = columns.max(1).min(n.max(1));
    let rows = n.div_ceil(columns);
    let max_w = sizes.iter().map(|s| s.0).max().unwrap_or(0);
    let max_h = sizes.iter().map(|s| s.1).max().unwrap_or(0);
    let scale = image_scale(max_w, max_h, columns, GRID_MAX_WIDTH);
    let image_width = (max_w as f64 * scale).round() as usize;
    let image_height = (max_h as f64 * scale).round() as usize;
    let cell_width = image_width + 2 * GRID_PAD;
    let cell_height = image_height + GRID_LABEL_HEIGHT + 2 * GRID_PAD;
    let width = (columns * cell_width).max(GRID_MIN_WIDTH);
    let height = GRID_TITLE_HEIGHT + rows.max(1) * cell_height;
    GridLayout {
        columns,
        rows,
        scale,
        image_width,
        image_height,
        cell_width,
        cell_height,
        width,
        height,
    }
}

fn check_image(name: &str, img: &GreyImage) -> anyhow::Result<()> {
    if img.pixels.len() != img.width * img.height {
        bail!(
            "image {name:?} has {} pixels but is {}×{}",
            img.pixels.len(),
            img.width,
            img.height
        );
    }
    Ok(())
}

/// Writes a grid of labelled greyscale images (row-major order, `columns` per row), all at
/// one common scale (see [`grid_layout`]), with `title` on top and each label under its
/// image. An empty `cells` gives a small figure saying "no images".
pub fn write_image_grid(
    path: &Path,
    title: &str,
    cells: &[(String, GreyImage)],
    columns: usize,
) -> anyhow::Result<()> {
    for (name, img) in cells {
        check_image(name, img)?;
    }
    let sizes: Vec<(usize, usize)> = cells.iter().map(|(_, i)| (i.width, i.height)).collect();
    let layout = grid_layout(&sizes, columns);
    let probe = Canvas::new(1, 1)?;
    let title_w = probe.text_width(title, TITLE_SIZE).ceil() as usize + 2 * GRID_PAD;
    let width = layout.width.max(title_w.min(GRID_MAX_WIDTH));
    let height = if cells.is_empty() {
        GRID_TITLE_HEIGHT + 60
    } else {
        layout.height
    };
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
    if cells.is_empty() {
        c.text(
            "no images",
            width as f32 / 2.0,
            GRID_TITLE_HEIGHT as f32 + 30.0,
            LABEL_SIZE,
            [0x90, 0x90, 0x90],
            HAlign::Centre,
            VAlign::Middle,
        );
        return c.save(path);
    }
    // Centre the grid if the title made the figure wider.
    let x_off = (width - layout.columns * layout.cell_width) / 2;
    for (k, (label, img)) in cells.iter().enumerate() {
        let (col, row) = (k % layout.columns, k / layout.columns);
        let cx = x_off + col * layout.cell_width;
        let cy = GRID_TITLE_HEIGHT + row * layout.cell_height;
        let iw = ((img.width as f64 * layout.scale).round() as usize).max(1);
        let ih = ((img.height as f64 * layout.scale).round() as usize).max(1);
        let ix = cx + GRID_PAD + (layout.image_width.saturating_sub(iw)) / 2;
        let iy = cy + GRID_PAD + (layout.image_height.saturating_sub(ih)) / 2;
        if img.width > 0 && img.height > 0 {
            c.grey_image(img, ix, iy, iw, ih);
            c.stroke_rect(
                ix as f32 - 0.5,
                iy as f32 - 0.5,
                iw as f32 + 1.0,
                ih as f32 + 1.0,
                [0x80, 0x80, 0x80],
                1.0,
            );
        }
        let l = c.fit_text(label, LEGEND_SIZE, layout.cell_width as f32 - 6.0);
        c.text(
            &l,
            (cx + layout.cell_width / 2) as f32,
            (cy + GRID_PAD + layout.image_height + 5) as f32,
            LEGEND_SIZE,
            TEXT,
            HAlign::Centre,
            VAlign::Top,
        );
    }
    c.save(path)
}

/// One agent's `(label, true_path, estimated_path)` for [`write_trajectory_plot`], world
/// positions in metres.
pub type AgentPaths = (String, Vec<(f64, f64)>, Vec<(f64, f64)>);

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
    background: &crate::report::GreyImage,
    world_to_pixel: impl Fn(f64, f64) -> (f64, f64),
    paths: &[AgentPaths],
) -> anyhow::Result<()> {
    check_image("background", background)?;
    if background.width == 0 || background.height == 0 {
        bail!(
            "trajectory background image is empty ({}×{})",
            background.width,
            background.height
        );
    }
    let (bw, bh) = (background.width as f64, background.height as f64);
    let fit = (TRAJ_MAX_W / bw).min(TRAJ_MAX_H / bh);
    let s = if fit >= 1.0 { fit.floor() } else { fit };
    let iw = ((bw * s).round() as usize).max(1);
    let ih = ((bh * s).round() as usize).max(1);
    let (sx, sy) = (iw as f64 / bw, ih as f64 / bh);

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
    draw_legend(&mut c, (ox + iw + pad) as f32, oy as f32, &entries);
    c.save(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Decoded {
        width: u32,
        height: u32,
        rgb: Vec<u8>,
    }

    fn decode(path: &Path) -> Decoded {
        let file = std::fs::File::open(path).unwrap();
        let decoder = png::Decoder::new(std::io::BufReader::new(file));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        buf.truncate(info.buffer_size());
        Decoded {
            width: info.width,
            height: info.height,
            rgb: buf,
        }
    }

    fn count_colour(d: &Decoded, c: [u8; 3]) -> usize {
        d.rgb.chunks_exact(3).filter(|p| *p == c).count()
    }

    fn count_near(d: &Decoded, c: [u8; 3], tol: i32) -> usize {
        d.rgb
            .chunks_exact(3)
            .filter(|p| (0..3).all(|k| (i32::from(p[k]) - i32::from(c[k])).abs() <= tol))
            .count()
    }

    fn dark_pixels(d: &Decoded) -> usize {
        d.rgb
            .chunks_exact(3)
            .filter(|p| p.iter().all(|&v| v < 80))
            .count()
    }

    fn sample_plot() -> LinePlot {
        LinePlot {
            title: "Exploration progress — bookstore".into(),
            x_label: "simulated time [s]".into(),
            y_label: "explored fraction".into(),
            series: vec![
                Series {
                    label: "SEAL".into(),
                    points: (0..=100)
                        .map(|i| {
                            let t = i as f64 * 3.0;
                            (t, 1.0 - (-t / 80.0).exp())
                        })
                        .collect(),
                },
                Series {
                    label: "nearest-frontier".into(),
                    points: (0..=100)
                        .map(|i| {
                            let t = i as f64 * 3.0;
                            (t, 0.9 * (1.0 - (-t / 120.0).exp()))
                        })
                        .collect(),
                },
                Series {
                    label: "RRT".into(),
                    points: (0..=60)
                        .map(|i| {
                            let t = i as f64 * 5.0;
                            (t, (t / 300.0).sqrt() * 0.85)
                        })
                        .collect(),
                },
                Series {
                    label: "Voronoi".into(),
                    points: vec![],
                },
            ],
            y_range: Some((0.0, 1.0)),
        }
    }

    #[test]
    fn line_plot_is_a_png_of_the_expected_size_with_series_colours() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("progress.png");
        write_line_plot(&p, &sample_plot()).unwrap();
        let d = decode(&p);
        assert_eq!((d.width, d.height), (PLOT_WIDTH, PLOT_HEIGHT));
        assert_eq!(d.rgb.len(), (PLOT_WIDTH * PLOT_HEIGHT * 3) as usize);
        for i in 0..3 {
            let n = count_colour(&d, series_colour(i));
            assert!(n > 200, "series {i}: only {n} pixels of its colour");
        }
        // The empty series still has its legend sample.
        let n = count_colour(&d, series_colour(3));
        assert!(n > 20 && n < 200, "empty series legend sample: {n}");
        // Text and axes are present (dark pixels), and the background is mostly white.
        assert!(dark_pixels(&d) > 1000, "dark pixels {}", dark_pixels(&d));
        assert!(count_colour(&d, WHITE) > (PLOT_WIDTH * PLOT_HEIGHT / 2) as usize);
    }

    #[test]
    fn line_plot_survives_degenerate_input() {
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            LinePlot::default(),
            LinePlot {
                title: "nan".into(),
                series: vec![Series {
                    label: "bad".into(),
                    points: vec![
                        (f64::NAN, 1.0),
                        (0.0, f64::INFINITY),
                        (1.0, 2.0),
                        (f64::NAN, f64::NAN),
                        (2.0, 3.0),
                        (3.0, 1.0),
                        (1e305, 1.0),
                    ],
                }],
                ..Default::default()
            },
            LinePlot {
                title: "single point".into(),
                series: vec![Series {
                    label: "one".into(),
                    points: vec![(5.0, 5.0)],
                }],
                ..Default::default()
            },
            LinePlot {
                title: "zero ranges, reversed and non-finite y_range".into(),
                series: vec![
                    Series {
                        label: "flat".into(),
                        points: vec![(0.0, 0.0), (0.0, 0.0)],
                    },
                    Series {
                        label: String::new(),
                        points: vec![(0.0, 0.0); 3],
                    },
                ],
                y_range: Some((1.0, f64::NAN)),
                ..Default::default()
            },
            LinePlot {
                title: "reversed y range, points outside".into(),
                series: vec![Series {
                    label: "out".into(),
                    points: vec![(0.0, -5.0), (1.0, 0.5), (2.0, 50.0), (3.0, 0.2)],
                }],
                y_range: Some((1.0, 0.0)),
                ..Default::default()
            },
            LinePlot {
                title: "huge and tiny values".into(),
                series: vec![Series {
                    label: "tiny".into(),
                    points: vec![(1e-9, 1e-12), (2e-9, 3e-12), (3e-9, 2e-12)],
                }],
                ..Default::default()
            },
            LinePlot {
                title: "many series".into(),
                series: (0..25)
                    .map(|i| Series {
                        label: format!("a rather long series label number {i} that goes on"),
                        points: vec![(0.0, i as f64), (1.0, i as f64 + 1.0)],
                    })
                    .collect(),
                ..Default::default()
            },
        ];
        for (k, plot) in cases.iter().enumerate() {
            let p = dir.path().join(format!("p{k}.png"));
            write_line_plot(&p, plot).unwrap();
            let d = decode(&p);
            assert_eq!((d.width, d.height), (PLOT_WIDTH, PLOT_HEIGHT));
        }
        // The single point is drawn as a dot.
        let d = decode(&dir.path().join("p2.png"));
        assert!(count_colour(&d, series_colour(0)) > 20);
        // The NaN series still draws its good part.
        let d = decode(&dir.path().join("p1.png"));
        assert!(count_colour(&d, series_colour(0)) > 100);
    }

    #[test]
    fn ranges_and_ticks() {
        assert_eq!(widen_range(f64::NAN, 1.0), (0.0, 1.0));
        assert_eq!(widen_range(2.0, 1.0), (1.0, 2.0));
        assert_eq!(widen_range(0.0, 0.0), (-1.0, 1.0));
        let (a, b) = widen_range(10.0, 10.0);
        assert!((a - 9.0).abs() < 1e-12 && (b - 11.0).abs() < 1e-12);
        let (t, s) = nice_ticks(0.0, 1.0, 6);
        assert!((s - 0.2).abs() < 1e-12);
        assert_eq!(t.len(), 6);
        assert_eq!(format_tick(t[1], s), "0.2");
        assert_eq!(format_tick(t[0], s), "0");
        let (t, s) = nice_ticks(0.0, 350.0, 8);
        assert_eq!(s, 50.0);
        assert_eq!(t.first(), Some(&0.0));
        assert_eq!(t.last(), Some(&350.0));
        assert_eq!(format_tick(150.0, s), "150");
        assert_eq!(format_tick(-0.05, 0.01), "-0.05");
        assert_eq!(format_tick(2.5e8, 5e7), "2.5e8");
        let (t, _) = nice_ticks(f64::NAN, f64::INFINITY, 5);
        assert!(!t.is_empty() && t.len() <= 50);
    }

    #[test]
    fn clipping_splits_lines() {
        let rect = (0.0, 0.0, 10.0, 10.0);
        let (lines, singles) = clip_polylines(
            [
                Some((1.0, 1.0)),
                Some((5.0, 5.0)),
                None,
                Some((2.0, 2.0)),
                None,
                Some((1.0, 5.0)),
                Some((20.0, 5.0)),
                Some((20.0, 6.0)),
                Some((5.0, 6.0)),
            ],
            rect,
        );
        assert_eq!(singles, vec![(2.0, 2.0)]);
        assert_eq!(lines.len(), 3, "{lines:?}");
        assert_eq!(lines[0], vec![(1.0, 1.0), (5.0, 5.0)]);
        assert_eq!(lines[1], vec![(1.0, 5.0), (10.0, 5.0)]);
        assert_eq!(lines[2], vec![(10.0, 6.0), (5.0, 6.0)]);
        assert!(clip_segment((-1.0, -1.0), (-2.0, 20.0), rect).is_none());
    }

    #[test]
    fn grid_layout_arithmetic() {
        // 5 images of 40×30 in 3 columns: 2 rows, enlarged ×7 (300 / 40 = 7.5 → 7).
        let l = grid_layout(&[(40, 30); 5], 3);
        assert_eq!((l.columns, l.rows), (3, 2));
        assert_eq!(l.scale, 7.0);
        assert_eq!((l.image_width, l.image_height), (280, 210));
        assert_eq!(l.cell_width, 280 + 2 * GRID_PAD);
        assert_eq!(l.cell_height, 210 + GRID_LABEL_HEIGHT + 2 * GRID_PAD);
        assert_eq!(l.width, 3 * l.cell_width);
        assert_eq!(l.height, GRID_TITLE_HEIGHT + 2 * l.cell_height);
        // Large images are shrunk to 400 px on the longest side.
        let l = grid_layout(&[(800, 400), (400, 800)], 2);
        assert_eq!((l.columns, l.rows), (2, 1));
        assert_eq!(l.scale, 0.5);
        assert_eq!((l.image_width, l.image_height), (400, 400));
        // Columns clamp to [1, n]; a wide grid is shrunk to the maximum width.
        assert_eq!(grid_layout(&[(300, 300); 2], 0).columns, 1);
        assert_eq!(grid_layout(&[(300, 300); 2], 9).columns, 2);
        let l = grid_layout(&[(300, 300); 20], 20);
        assert!(l.width <= GRID_MAX_WIDTH, "{l:?}");
        // No images: a title-only figure.
        let l = grid_layout(&[], 4);
        assert_eq!((l.columns, l.rows), (1, 0));
        assert!(l.width >= GRID_MIN_WIDTH);
    }

    fn map_image(w: usize, h: usize, seed: usize) -> GreyImage {
        let mut img = GreyImage::filled(w, h, 205);
        for y in 2..h - 2 {
            for x in 2..w - 2 {
                let wall =
                    x == 2 || y == 2 || x == w - 3 || y == h - 3 || (x + seed).is_multiple_of(13);
                img.pixels[y * w + x] = if wall { 0 } else { 254 };
            }
        }
        img
    }

    #[test]
    fn image_grid_has_the_layout_size() {
        let dir = tempfile::tempdir().unwrap();
        let cells: Vec<(String, GreyImage)> = (0..5)
            .map(|k| (format!("method {k}"), map_image(40, 30, k)))
            .collect();
        let p = dir.path().join("grid.png");
        write_image_grid(&p, "Final maps", &cells, 3).unwrap();
        let d = decode(&p);
        let l = grid_layout(&[(40, 30); 5], 3);
        assert_eq!((d.width as usize, d.height as usize), (l.width, l.height));
        // The map's grey levels are there (enlarged ×7, so exact).
        assert!(count_colour(&d, [254, 254, 254]) > 5 * 100);
        assert!(count_colour(&d, [205, 205, 205]) > 5 * 100);
        // Mixed sizes, one empty image, an empty grid, and a bad buffer.
        let mixed = vec![
            ("big".to_string(), map_image(120, 60, 1)),
            ("small".to_string(), map_image(20, 20, 2)),
            ("empty".to_string(), GreyImage::filled(0, 0, 0)),
        ];
        write_image_grid(&dir.path().join("mixed.png"), "mixed", &mixed, 2).unwrap();
        let d = decode(&dir.path().join("mixed.png"));
        let l = grid_layout(&[(120, 60), (20, 20), (0, 0)], 2);
        assert_eq!((d.width as usize, d.height as usize), (l.width, l.height));
        write_image_grid(&dir.path().join("none.png"), "nothing here", &[], 3).unwrap();
        let d = decode(&dir.path().join("none.png"));
        assert!(d.width as usize >= GRID_MIN_WIDTH);
        let bad = vec![(
            "bad".to_string(),
            GreyImage {
                width: 10,
                height: 10,
                pixels: vec![0; 5],
            },
        )];
        let e = write_image_grid(&dir.path().join("bad.png"), "bad", &bad, 1).unwrap_err();
        assert!(e.to_string().contains("bad"), "{e}");
    }

    #[test]
    fn trajectory_plot_draws_paths_over_the_map() {
        let dir = tempfile::tempdir().unwrap();
        let bg = map_image(100, 80, 3);
        // World: 0.05 m cells, origin at (0, 0) = bottom-left corner; north up.
        let res = 0.05;
        let to_px = |x: f64, y: f64| (x / res, 80.0 - y / res);
        let truth1: Vec<(f64, f64)> = (0..200)
            .map(|i| {
                let t = i as f64 / 200.0 * std::f64::consts::TAU;
                (2.5 + 1.5 * t.cos(), 2.0 + 1.2 * t.sin())
            })
            .collect();
        let est1: Vec<(f64, f64)> = truth1.iter().map(|&(x, y)| (x + 0.1, y - 0.05)).collect();
        let truth2: Vec<(f64, f64)> = (0..100).map(|i| (0.5 + i as f64 * 0.03, 1.0)).collect();
        let mut est2 = truth2.clone();
        est2[50] = (f64::NAN, 1.0);
        let paths = vec![
            ("robot 0".to_string(), truth1, est1),
            ("robot 1".to_string(), truth2, est2),
            ("robot 2".to_string(), vec![], vec![(1e9, 1e9)]),
        ];
        let p = dir.path().join("traj.png");
        write_trajectory_plot(&p, "Trajectories — small-house", &bg, to_px, &paths).unwrap();
        let d = decode(&p);
        // 100×80 enlarged ×8 (860/100 = 8.6, 680/80 = 8.5 → 8).
        assert!(d.width >= 800 + 32 && d.height as usize >= GRID_TITLE_HEIGHT + 640 + 32);
        for i in 0..2 {
            let n = count_colour(&d, series_colour(i));
            assert!(n > 500, "agent {i}: {n} pixels");
        }
        assert!(count_near(&d, [205, 205, 205], 0) > 1000);
        // Empty background is a clear error, not a panic.
        let e = write_trajectory_plot(&p, "x", &GreyImage::filled(0, 0, 0), to_px, &paths);
        assert!(e.is_err());
        // A huge background is shrunk.
        let big = GreyImage::filled(3000, 1000, 254);
        write_trajectory_plot(&p, "big", &big, |x, y| (x, y), &[]).unwrap();
        let d = decode(&p);
        assert!(d.width < 1000, "{}", d.width);
    }

    #[test]
    fn resample_box_filter() {
        let img = GreyImage {
            width: 4,
            height: 2,
            pixels: vec![0, 100, 200, 250, 0, 100, 200, 250],
        };
        assert_eq!(resample_grey(&img, 2, 1), vec![50, 225]);
        assert_eq!(
            resample_grey(&img, 8, 2)[..8],
            [0, 0, 100, 100, 200, 200, 250, 250]
        );
        let bad = GreyImage {
            width: 3,
            height: 3,
            pixels: vec![],
        };
        assert_eq!(resample_grey(&bad, 2, 2), vec![205; 4]);
    }

    /// Writes sample figures to `$SEAL_FIGURES_DIR` for a visual check (skipped otherwise).
    #[test]
    fn write_samples_for_inspection() {
        let Ok(dir) = std::env::var("SEAL_FIGURES_DIR") else {
            return;
        };
        let dir = std::path::PathBuf::from(dir);
        std::fs::create_dir_all(&dir).unwrap();
        write_line_plot(&dir.join("line.png"), &sample_plot()).unwrap();
        let err = LinePlot {
            title: "Localization error".into(),
            x_label: "simulated time [s]".into(),
            y_label: "ATE [m]".into(),
            series: (0..4)
                .map(|k| Series {
                    label: format!("robot {k}"),
                    points: (0..300)
                        .map(|i| {
                            let t = i as f64;
                            (
                                t,
                                0.05 * (k + 1) as f64 * (1.0 + (t / 17.0 + k as f64).sin()),
                            )
                        })
                        .collect(),
                })
                .collect(),
            y_range: None,
        };
        write_line_plot(&dir.join("error.png"), &err).unwrap();
        let cells: Vec<(String, GreyImage)> = ["SEAL", "RRT", "Voronoi", "nearest-frontier"]
            .iter()
            .enumerate()
            .map(|(k, m)| (format!("{m} / bookstore"), map_image(90, 60, k)))
            .collect();
        write_image_grid(&dir.join("grid.png"), "Final maps (Fig. 3)", &cells, 2).unwrap();
        let bg = map_image(100, 80, 3);
        let truth: Vec<(f64, f64)> = (0..200)
            .map(|i| {
                let t = i as f64 / 200.0 * std::f64::consts::TAU;
                (2.5 + 1.5 * t.cos(), 2.0 + 1.2 * t.sin())
            })
            .collect();
        let est: Vec<(f64, f64)> = truth
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| (x + 0.001 * i as f64, y - 0.0005 * i as f64))
            .collect();
        write_trajectory_plot(
            &dir.join("traj.png"),
            "Trajectories (Fig. 5)",
            &bg,
            |x, y| (x / 0.05, 80.0 - y / 0.05),
            &[("robot 0".into(), truth, est)],
        )
        .unwrap();
    }
}
