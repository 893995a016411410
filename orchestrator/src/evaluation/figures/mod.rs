//! PNG figures for reports and benches (issue 6; the paper's Figs. 3–5).
//!
//! * [`write_line_plot`]: line plots with axes, ticks, tick labels, axis titles, a title and a
//!   legend (exploration progress and localization error over time, Fig. 4);
//! * [`write_image_grid`]: a grid of labelled greyscale images (final maps per method ×
//!   world, Fig. 3);
//! * [`write_trajectory_plot`]: true (solid) and estimated (dashed) paths per agent over a
//!   greyscale map (Fig. 5);
//! * [`write_replay_frame`]: one frame of `orchestrator replay` (issue 16).
//!
//! Drawing is pure Rust: shapes by `tiny-skia` (anti-aliased, no system libraries), text by
//! `ab_glyph` with the DejaVu Sans font bundled in `orchestrator/assets/` (licence beside it),
//! so nothing is looked up on the machine or downloaded. Bad input never panics: non-finite
//! points are skipped (they break a line), degenerate ranges are widened, empty series are
//! listed in the legend as "(no data)".
//!
//! `canvas` is the drawing surface (the only user of tiny-skia and ab_glyph), `axes` the
//! range/tick/clipping arithmetic; `line_plot`, `grid` and `trajectory` are one figure kind
//! each.

mod axes;
mod canvas;
mod grid;
mod line_plot;
mod replay_frame;
mod trajectory;

pub use axes::{format_tick, nice_ticks, widen_range};
pub use grid::{
    grid_layout, write_image_grid, GridLayout, GRID_LABEL_HEIGHT, GRID_MAX_WIDTH, GRID_MIN_WIDTH,
    GRID_PAD, GRID_TITLE_HEIGHT,
};
pub use line_plot::{write_line_plot, LinePlot, Series};
pub use replay_frame::{write_replay_frame, ReplayFrame, ReplayLink, ReplayRobot};
pub use trajectory::{
    write_trajectory_plot, write_trajectory_plot_with_closures, AgentPaths, ClosureSegment,
    CLOSURE_COLOUR,
};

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

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::axes::{clip_polylines, clip_segment};
    use super::canvas::resample_grey;
    use super::*;
    use ipc_types::raster::GreyImage;
    use std::path::Path;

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
                img.put(x, y, if wall { 0 } else { 254 });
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
        // An image whose buffer does not match its size cannot even be built.
        assert!(GreyImage::from_raw(10, 10, vec![0; 5]).is_err());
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

    /// Accepted loop closures are drawn (and only then): the closure colour appears on the
    /// plot with closures, nowhere without them, and a closure half outside is clipped.
    #[test]
    fn trajectory_plot_draws_loop_closures() {
        let dir = tempfile::tempdir().unwrap();
        let bg = map_image(100, 80, 3);
        let to_px = |x: f64, y: f64| (x / 0.05, 80.0 - y / 0.05);
        let truth: Vec<(f64, f64)> = (0..50).map(|i| (0.5 + i as f64 * 0.05, 1.0)).collect();
        let paths = vec![("robot 0".to_string(), truth.clone(), truth)];
        let p = dir.path().join("traj.png");
        write_trajectory_plot(&p, "no closures", &bg, to_px, &paths).unwrap();
        assert_eq!(count_colour(&decode(&p), CLOSURE_COLOUR), 0);
        let closures = [((1.0, 1.0), (3.0, 3.0)), ((4.0, 3.0), (40.0, 3.0))];
        write_trajectory_plot_with_closures(&p, "closures", &bg, to_px, &paths, &closures[..1])
            .unwrap();
        let one = count_colour(&decode(&p), CLOSURE_COLOUR);
        // A 2.8 m line at 8 px per 0.05 m cell is 450 px long; most of its pixels are
        // exactly the closure colour (the antialiased edges are not).
        assert!(one > 250, "{one} closure pixels");
        write_trajectory_plot_with_closures(&p, "closures", &bg, to_px, &paths, &closures).unwrap();
        let two = count_colour(&decode(&p), CLOSURE_COLOUR);
        assert!(two > one + 10, "{two} vs {one}");
    }

    #[test]
    fn resample_box_filter() {
        let img = GreyImage::from_raw(4, 2, vec![0, 100, 200, 250, 0, 100, 200, 250]).unwrap();
        assert_eq!(resample_grey(&img, 2, 1), vec![50, 225]);
        assert_eq!(
            resample_grey(&img, 8, 2)[..8],
            [0, 0, 100, 100, 200, 200, 250, 250]
        );
        let empty = GreyImage::filled(0, 3, 0);
        assert_eq!(resample_grey(&empty, 2, 2), vec![205; 4]);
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
