//! A grid of labelled greyscale images at one common scale (final maps per method × world,
//! the paper's Fig. 3).

use std::path::Path;

use ipc_types::raster::GreyImage;

use super::canvas::{Canvas, HAlign, VAlign};
use super::{BLACK, LABEL_SIZE, LEGEND_SIZE, TEXT, TITLE_SIZE};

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

/// Writes a grid of labelled greyscale images (row-major order, `columns` per row), all at
/// one common scale (see [`grid_layout`]), with `title` on top and each label under its
/// image. An empty `cells` gives a small figure saying "no images".
pub fn write_image_grid(
    path: &Path,
    title: &str,
    cells: &[(String, GreyImage)],
    columns: usize,
) -> anyhow::Result<()> {
    let sizes: Vec<(usize, usize)> = cells.iter().map(|(_, i)| (i.width(), i.height())).collect();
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
        let iw = ((img.width() as f64 * layout.scale).round() as usize).max(1);
        let ih = ((img.height() as f64 * layout.scale).round() as usize).max(1);
        let ix = cx + GRID_PAD + (layout.image_width.saturating_sub(iw)) / 2;
        let iy = cy + GRID_PAD + (layout.image_height.saturating_sub(ih)) / 2;
        if img.width() > 0 && img.height() > 0 {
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
