//! The drawing surface of every figure: shapes by tiny-skia (anti-aliased), text by
//! ab_glyph with the bundled DejaVu Sans, greyscale images resampled in; saved through
//! [`ipc_types::raster`].

use std::path::Path;

use ab_glyph::{point, Font, FontRef, PxScale, ScaleFont};
use anyhow::Context;
use ipc_types::raster::{GreyImage, RgbImage};
use tiny_skia::{
    FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Rect, Stroke, StrokeDash, Transform,
};

use super::{LEGEND_SIZE, TEXT, WHITE};

/// DejaVu Sans 2.37 (Bitstream Vera licence, see `assets/LICENSE-DejaVuSans.txt`).
static FONT_TTF: &[u8] = include_bytes!("../../../assets/DejaVuSans.ttf");

/// Horizontal anchor of a text.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum HAlign {
    Left,
    Centre,
    Right,
}

/// Vertical anchor of a text.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum VAlign {
    Top,
    Middle,
}

/// Anti-aliased text coverage, `width × height`, row-major.
struct TextMask {
    width: usize,
    height: usize,
    coverage: Vec<f32>,
}

/// An RGB figure being drawn (tiny-skia pixmap) with the bundled font.
pub(super) struct Canvas {
    pix: Pixmap,
    font: FontRef<'static>,
}

impl Canvas {
    pub(super) fn new(width: u32, height: u32) -> anyhow::Result<Self> {
        let mut pix = Pixmap::new(width.max(1), height.max(1))
            .with_context(|| format!("cannot allocate a {width}×{height} figure"))?;
        pix.fill(tiny_skia::Color::WHITE);
        let font = FontRef::try_from_slice(FONT_TTF).context("bundled font does not parse")?;
        Ok(Canvas { pix, font })
    }

    pub(super) fn width(&self) -> u32 {
        self.pix.width()
    }

    pub(super) fn height(&self) -> u32 {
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
    pub(super) fn text_width(&self, text: &str, size: f32) -> f32 {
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
    pub(super) fn fit_text(&self, text: &str, size: f32, max_width: f32) -> String {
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
    pub(super) fn text(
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
    pub(super) fn text_vertical(
        &mut self,
        text: &str,
        cx: f32,
        cy: f32,
        size: f32,
        colour: [u8; 3],
    ) {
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

    pub(super) fn fill_rect(&mut self, x: f32, y: f32, w: f32, h: f32, colour: [u8; 3], alpha: u8) {
        if let Some(r) = Rect::from_xywh(x, y, w, h) {
            self.pix
                .fill_rect(r, &Self::paint(colour, alpha), Transform::identity(), None);
        }
    }

    pub(super) fn stroke_rect(
        &mut self,
        x: f32,
        y: f32,
        w: f32,
        h: f32,
        colour: [u8; 3],
        width: f32,
    ) {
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
    pub(super) fn hv_line(&mut self, x0: f32, y0: f32, x1: f32, y1: f32, colour: [u8; 3]) {
        let (xa, xb) = (x0.min(x1).round() as i64, x0.max(x1).round() as i64);
        let (ya, yb) = (y0.min(y1).round() as i64, y0.max(y1).round() as i64);
        for y in ya..=yb {
            for x in xa..=xb {
                self.blend(x, y, colour, 1.0);
            }
        }
    }

    pub(super) fn polyline(
        &mut self,
        pts: &[(f32, f32)],
        colour: [u8; 3],
        width: f32,
        dash: Option<&[f32]>,
    ) {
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

    pub(super) fn circle(
        &mut self,
        x: f32,
        y: f32,
        r: f32,
        fill: [u8; 3],
        outline: Option<[u8; 3]>,
    ) {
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
    pub(super) fn grey_image(
        &mut self,
        img: &GreyImage,
        x: usize,
        y: usize,
        out_w: usize,
        out_h: usize,
    ) {
        let pixels = resample_grey(img, out_w, out_h);
        for oy in 0..out_h {
            for ox in 0..out_w {
                let g = pixels[oy * out_w + ox];
                self.set_pixel(x + ox, y + oy, [g, g, g]);
            }
        }
    }

    /// Writes the figure as an 8-bit RGB PNG (every pixel is opaque: the canvas starts
    /// white and only blends onto it).
    pub(super) fn save(&self, path: &Path) -> anyhow::Result<()> {
        let (w, h) = (self.width() as usize, self.height() as usize);
        RgbImage::from_rgba(w, h, self.pix.data())?
            .save_png(path)
            .with_context(|| format!("cannot write the figure {}", path.display()))
    }
}

/// Box-filter resampling of a greyscale image (nearest neighbour when enlarging).
pub(super) fn resample_grey(img: &GreyImage, out_w: usize, out_h: usize) -> Vec<u8> {
    let (sw, sh) = (img.width(), img.height());
    let pixels = img.as_bytes();
    if sw == 0 || sh == 0 || out_w == 0 || out_h == 0 {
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
                for &v in &pixels[y * sw + x0..y * sw + x1] {
                    sum += u64::from(v);
                }
            }
            let n = ((y1 - y0) * (x1 - x0)) as u64;
            out.push(((sum + n / 2) / n) as u8);
        }
    }
    out
}

/// One legend entry: a line sample and its label.
pub(super) struct LegendEntry {
    pub(super) label: String,
    pub(super) colour: [u8; 3],
    pub(super) width: f32,
    pub(super) dash: Option<Vec<f32>>,
}

pub(super) const LEGEND_ROW: f32 = 22.0;
const LEGEND_SAMPLE: f32 = 30.0;
const LEGEND_MAX_LABEL: f32 = 260.0;

pub(super) fn legend_width(c: &Canvas, entries: &[LegendEntry]) -> f32 {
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
pub(super) fn draw_legend(c: &mut Canvas, x: f32, y: f32, entries: &[LegendEntry]) {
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
