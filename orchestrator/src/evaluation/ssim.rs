//! Structural similarity (SSIM) between map images, exactly as DESIGN §7.
//!
//! Wang et al. 2004 with an 11×11 Gaussian window (σ = 1.5), K1 = 0.01, K2 = 0.03,
//! L = 255, computed the way scikit-image's
//! `structural_similarity(a, b, gaussian_weights=True, sigma=1.5,
//! use_sample_covariance=False, data_range=255)` does it:
//!
//! * local statistics by `scipy.ndimage.gaussian_filter(·, sigma=1.5, truncate=3.5,
//!   mode='reflect')`: a separable, normalised 1-D kernel of radius 5 applied along rows
//!   (axis 0) then columns (axis 1), borders extended half-sample symmetric
//!   (`d c b a | a b c d | d c b a`);
//! * μx, μy, E[x²], E[y²], E[xy] in `f64`; σx² = E[x²] − μx², σy², σxy likewise (population
//!   covariance);
//! * the SSIM map `(2μxμy + C1)(2σxy + C2) / ((μx² + μy² + C1)(σx² + σy² + C2))` with
//!   C1 = (K1·L)², C2 = (K2·L)²;
//! * the mean over the map cropped by 5 pixels on every side.
//!
//! The unit tests compare with values scikit-image computed on fixed images
//! (`orchestrator/tests/data/ssim_reference.json`, made by `make_ssim_reference.py` beside it).

use ipc_types::raster::GreyImage;

use crate::evaluation::maps::{FREE, OCCUPIED, UNKNOWN};

/// Gaussian standard deviation of the window, in pixels.
pub const SIGMA: f64 = 1.5;
/// scipy's default `truncate`: the kernel radius is `round(truncate · σ)` = 5.
pub const TRUNCATE: f64 = 3.5;
/// Window radius: `int(truncate · σ + 0.5)` = 5.
pub const RADIUS: usize = 5;
/// Window side: 2·radius + 1 = 11. Images must be at least this wide and tall.
pub const WIN_SIZE: usize = 2 * RADIUS + 1;
/// Wang et al.'s K1.
pub const K1: f64 = 0.01;
/// Wang et al.'s K2.
pub const K2: f64 = 0.03;
/// Dynamic range L of 8-bit images.
pub const DATA_RANGE: f64 = 255.0;

/// Why an SSIM could not be computed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SsimError {
    /// The two images differ in size.
    #[error(
        "SSIM needs images of the same size, got {a_width}×{a_height} and {b_width}×{b_height}"
    )]
    SizeMismatch {
        a_width: usize,
        a_height: usize,
        b_width: usize,
        b_height: usize,
    },
    /// An image is smaller than the 11×11 window.
    #[error("SSIM needs images of at least {min}×{min} pixels (the Gaussian window), got {width}×{height}")]
    TooSmall {
        width: usize,
        height: usize,
        min: usize,
    },
    /// A pixel buffer's length does not match its stated size.
    #[error("image buffer has {len} pixels but is stated as {width}×{height}")]
    BadBuffer {
        len: usize,
        width: usize,
        height: usize,
    },
    /// The ground truth has no known (non-unknown) pixel, so there is no box to compare.
    #[error("the ground truth has no known pixel (every pixel is the unknown level {unknown})")]
    NoKnownArea { unknown: u8 },
}

/// scipy's `_gaussian_kernel1d(sigma, 0, radius)`: `exp(-0.5 / σ² · x²)` for
/// x = −radius..=radius, normalised to sum 1.
fn gaussian_kernel() -> [f64; WIN_SIZE] {
    let sigma2 = SIGMA * SIGMA;
    let mut k = [0.0f64; WIN_SIZE];
    for (i, w) in k.iter_mut().enumerate() {
        let x = i as f64 - RADIUS as f64;
        *w = (-0.5 / sigma2 * x * x).exp();
    }
    let sum: f64 = k.iter().sum();
    for w in &mut k {
        *w /= sum;
    }
    k
}

/// Index into `0..n` of position `i` (may be outside) under scipy's mode 'reflect'
/// (half-sample symmetric: `d c b a | a b c d | d c b a`).
fn reflect_index(i: isize, n: usize) -> usize {
    let n = n as isize;
    if n == 1 {
        return 0;
    }
    let period = 2 * n;
    let mut m = i.rem_euclid(period);
    if m >= n {
        m = period - 1 - m;
    }
    m as usize
}

/// Correlates one line with the symmetric kernel the way scipy's `NI_Correlate1D` does for
/// symmetric weights: `x[i]·w0 + Σ_j (x[i−j] + x[i+j])·w_j`.
fn correlate_line(input: &[f64], kernel: &[f64; WIN_SIZE], out: &mut [f64]) {
    let n = input.len();
    let r = RADIUS as isize;
    // Extended line with `RADIUS` reflected samples on each side.
    let ext: Vec<f64> = (-r..n as isize + r)
        .map(|i| input[reflect_index(i, n)])
        .collect();
    let centre = kernel[RADIUS];
    for (i, o) in out.iter_mut().enumerate() {
        let c = i + RADIUS;
        let mut acc = ext[c] * centre;
        for j in 1..=RADIUS {
            acc += (ext[c - j] + ext[c + j]) * kernel[RADIUS - j];
        }
        *o = acc;
    }
}

/// `scipy.ndimage.gaussian_filter(img, 1.5, mode='reflect', truncate=3.5)` on a row-major
/// `height × width` array: along axis 0 (down the columns) first, then along axis 1.
fn gaussian_filter(img: &[f64], width: usize, height: usize, kernel: &[f64; WIN_SIZE]) -> Vec<f64> {
    let mut tmp = vec![0.0f64; width * height];
    let mut col_in = vec![0.0f64; height];
    let mut col_out = vec![0.0f64; height];
    for x in 0..width {
        for y in 0..height {
            col_in[y] = img[y * width + x];
        }
        correlate_line(&col_in, kernel, &mut col_out);
        for y in 0..height {
            tmp[y * width + x] = col_out[y];
        }
    }
    let mut out = vec![0.0f64; width * height];
    for y in 0..height {
        let row = y * width..(y + 1) * width;
        correlate_line(&tmp[row.clone()], kernel, &mut out[row]);
    }
    out
}

/// Mean SSIM of two 8-bit greyscale images of `width × height` pixels (row-major), as
/// scikit-image computes it (see the module doc). Identical images give exactly 1.0 up to
/// rounding; the result lies in [−1, 1].
pub fn ssim(a: &[u8], b: &[u8], width: usize, height: usize) -> Result<f64, SsimError> {
    let map = ssim_index_map(a, b, width, height)?;
    // Summed in row-major order of the cropped map, as before the map was kept.
    let sum: f64 = map.iter().sum();
    Ok(sum / map.len() as f64)
}

/// The SSIM map of [`ssim`] cropped by [`RADIUS`] pixels on every side: row-major,
/// `(width − 2·RADIUS) × (height − 2·RADIUS)` values; entry `(x, y)` belongs to pixel
/// `(x + RADIUS, y + RADIUS)` of the images.
pub fn ssim_index_map(
    a: &[u8],
    b: &[u8],
    width: usize,
    height: usize,
) -> Result<Vec<f64>, SsimError> {
    for buf in [a, b] {
        if Some(buf.len()) != width.checked_mul(height) {
            return Err(SsimError::BadBuffer {
                len: buf.len(),
                width,
                height,
            });
        }
    }
    if width < WIN_SIZE || height < WIN_SIZE {
        return Err(SsimError::TooSmall {
            width,
            height,
            min: WIN_SIZE,
        });
    }
    let kernel = gaussian_kernel();
    let fa: Vec<f64> = a.iter().map(|&v| f64::from(v)).collect();
    let fb: Vec<f64> = b.iter().map(|&v| f64::from(v)).collect();
    let faa: Vec<f64> = fa.iter().map(|v| v * v).collect();
    let fbb: Vec<f64> = fb.iter().map(|v| v * v).collect();
    let fab: Vec<f64> = fa.iter().zip(&fb).map(|(x, y)| x * y).collect();

    let ux = gaussian_filter(&fa, width, height, &kernel);
    let uy = gaussian_filter(&fb, width, height, &kernel);
    let uxx = gaussian_filter(&faa, width, height, &kernel);
    let uyy = gaussian_filter(&fbb, width, height, &kernel);
    let uxy = gaussian_filter(&fab, width, height, &kernel);

    let c1 = (K1 * DATA_RANGE).powi(2);
    let c2 = (K2 * DATA_RANGE).powi(2);
    let mut out = Vec::with_capacity((width - 2 * RADIUS) * (height - 2 * RADIUS));
    for y in RADIUS..height - RADIUS {
        for x in RADIUS..width - RADIUS {
            let i = y * width + x;
            let (mx, my) = (ux[i], uy[i]);
            // use_sample_covariance=False: cov_norm = 1.
            let vx = uxx[i] - mx * mx;
            let vy = uyy[i] - my * my;
            let vxy = uxy[i] - mx * my;
            let a1 = 2.0 * mx * my + c1;
            let a2 = 2.0 * vxy + c2;
            let b1 = mx * mx + my * my + c1;
            let b2 = vx + vy + c2;
            out.push((a1 * a2) / (b1 * b2));
        }
    }
    Ok(out)
}

/// [`ssim`] of two [`GreyImage`]s of the same size (whole images, no cropping).
pub fn ssim_map_images(truth: &GreyImage, map: &GreyImage) -> Result<f64, SsimError> {
    same_size(truth, map)?;
    ssim(
        truth.as_bytes(),
        map.as_bytes(),
        truth.width(),
        truth.height(),
    )
}

fn same_size(a: &GreyImage, b: &GreyImage) -> Result<(), SsimError> {
    if a.width() != b.width() || a.height() != b.height() {
        return Err(SsimError::SizeMismatch {
            a_width: a.width(),
            a_height: a.height(),
            b_width: b.width(),
            b_height: b.height(),
        });
    }
    Ok(())
}

/// Bounding box `(x0, y0, x1, y1)`, inclusive, in pixels (column, row from the top), of the
/// pixels of `truth` that are not `unknown`; `None` when every pixel is unknown.
pub fn known_bbox(truth: &GreyImage, unknown: u8) -> Option<(usize, usize, usize, usize)> {
    let mut bbox: Option<(usize, usize, usize, usize)> = None;
    for (y, row) in truth
        .as_bytes()
        .chunks_exact(truth.width().max(1))
        .enumerate()
    {
        for (x, &v) in row.iter().enumerate() {
            if v != unknown {
                bbox = Some(match bbox {
                    None => (x, y, x, y),
                    Some((x0, y0, x1, y1)) => (x0.min(x), y0.min(y), x1.max(x), y1.max(y)),
                });
            }
        }
    }
    bbox
}

/// The pixels of the inclusive box `(x0, y0, x1, y1)` of `img`, row-major, and the box's
/// width and height.
fn crop(
    img: &GreyImage,
    (x0, y0, x1, y1): (usize, usize, usize, usize),
) -> (Vec<u8>, usize, usize) {
    let width = x1 - x0 + 1;
    let height = y1 - y0 + 1;
    let (bytes, w) = (img.as_bytes(), img.width());
    let mut pixels = Vec::with_capacity(width * height);
    for y in y0..=y1 {
        pixels.extend_from_slice(&bytes[y * w + x0..=y * w + x1]);
    }
    (pixels, width, height)
}

/// DESIGN §7 `map_ssim` for one map: SSIM between the ground truth and `map` (same size, both
/// in map_server grey levels) over the ground truth's known bounding box ([`known_bbox`] with
/// [`UNKNOWN`] = 205). Errors when the sizes differ, the truth has no known pixel, or the box
/// is smaller than the 11×11 window.
pub fn map_ssim(truth: &GreyImage, map: &GreyImage) -> Result<f64, SsimError> {
    same_size(truth, map)?;
    let bbox = known_bbox(truth, UNKNOWN).ok_or(SsimError::NoKnownArea { unknown: UNKNOWN })?;
    let (a, width, height) = crop(truth, bbox);
    let (b, _, _) = crop(map, bbox);
    ssim(&a, &b, width, height)
}

/// [`map_ssim`] and the same SSIM map averaged over the explored pixels only
/// (`map_ssim_explored`, DESIGN §7): the mean of the cropped SSIM map of [`map_ssim`] (same
/// box, window, constants and 5-pixel crop) over the pixels whose `explored` flag is set
/// (row-major over the whole image, like its pixels) — windows centred on explored cells.
/// The second value is `None` when no explored pixel is left after the crop.
pub fn map_ssim_with_explored(
    truth: &GreyImage,
    map: &GreyImage,
    explored: &[bool],
) -> Result<(f64, Option<f64>), SsimError> {
    same_size(truth, map)?;
    let bbox = known_bbox(truth, UNKNOWN).ok_or(SsimError::NoKnownArea { unknown: UNKNOWN })?;
    let (a, width, height) = crop(truth, bbox);
    let (b, _, _) = crop(map, bbox);
    let index_map = ssim_index_map(&a, &b, width, height)?;
    let all = index_map.iter().sum::<f64>() / index_map.len() as f64;
    let inner_w = width - 2 * RADIUS;
    let (x0, y0) = (bbox.0 + RADIUS, bbox.1 + RADIUS);
    let (mut sum, mut n) = (0.0, 0usize);
    for (k, v) in index_map.iter().enumerate() {
        let (col, row) = (x0 + k % inner_w, y0 + k / inner_w);
        if explored
            .get(row * truth.width() + col)
            .copied()
            .unwrap_or(false)
        {
            sum += v;
            n += 1;
        }
    }
    Ok((all, (n > 0).then(|| sum / n as f64)))
}

/// What [`map_ssim`] gives a world's ground truth for three maps made from it, so a table's
/// Map SSIM can be read against this world's scale (the metric counts every flat pixel of
/// the box, so a map with no information at all already scores well above 0).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SsimReferences {
    /// A map that knows nothing: every pixel unknown (205).
    pub all_unknown: f64,
    /// The ground truth itself moved by one pixel (one map cell), mean over the four
    /// directions (pixels moved in are unknown): a perfect map one cell off.
    pub truth_shifted_one_cell: f64,
    /// The ground truth at twice the cell size (each 2×2 block occupied if any pixel is,
    /// else free if any pixel is, else unknown) drawn back at full size: a perfect map on the
    /// GP's 0.1 m grid.
    pub truth_at_double_cell: f64,
}

/// [`SsimReferences`] of `truth`.
pub fn reference_points(truth: &GreyImage) -> Result<SsimReferences, SsimError> {
    let (w, h) = (truth.width(), truth.height());
    let px = truth.as_bytes();
    let all_unknown = map_ssim(truth, &GreyImage::filled(w, h, UNKNOWN))?;
    let mut shifted = 0.0;
    for (dx, dy) in [(1isize, 0isize), (-1, 0), (0, 1), (0, -1)] {
        let mut img = GreyImage::filled(w, h, UNKNOWN);
        for row in 0..h {
            for col in 0..w {
                let (sc, sr) = (col as isize - dx, row as isize - dy);
                if sc >= 0 && sr >= 0 && (sc as usize) < w && (sr as usize) < h {
                    img.put(col, row, px[sr as usize * w + sc as usize]);
                }
            }
        }
        shifted += map_ssim(truth, &img)? / 4.0;
    }
    let mut coarse = GreyImage::filled(w, h, UNKNOWN);
    for by in (0..h).step_by(2) {
        for bx in (0..w).step_by(2) {
            let block: Vec<u8> = (by..(by + 2).min(h))
                .flat_map(|r| (bx..(bx + 2).min(w)).map(move |c| (r, c)))
                .map(|(r, c)| px[r * w + c])
                .collect();
            let v = if block.contains(&OCCUPIED) {
                OCCUPIED
            } else if block.contains(&FREE) {
                FREE
            } else {
                UNKNOWN
            };
            for r in by..(by + 2).min(h) {
                for c in bx..(bx + 2).min(w) {
                    coarse.put(c, r, v);
                }
            }
        }
    }
    Ok(SsimReferences {
        all_unknown,
        truth_shifted_one_cell: shifted,
        truth_at_double_cell: map_ssim(truth, &coarse)?,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use serde::Deserialize;

    const REFERENCE: &str = include_str!("../../tests/data/ssim_reference.json");
    const TOL: f64 = 1e-9;

    #[derive(Deserialize)]
    struct Case {
        name: String,
        width: usize,
        height: usize,
        a: Vec<u8>,
        b: Vec<u8>,
        ssim: f64,
    }

    #[derive(Deserialize)]
    struct MapCase {
        name: String,
        width: usize,
        height: usize,
        truth: Vec<u8>,
        map: Vec<u8>,
        bbox: [usize; 4],
        ssim: f64,
    }

    #[derive(Deserialize)]
    struct Reference {
        scikit_image_version: String,
        cases: Vec<Case>,
        map_cases: Vec<MapCase>,
    }

    fn reference() -> Reference {
        serde_json::from_str(REFERENCE).expect("ssim_reference.json parses")
    }

    fn lcg_image(width: usize, height: usize, mut seed: u64) -> Vec<u8> {
        (0..width * height)
            .map(|_| {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (seed >> 56) as u8
            })
            .collect()
    }

    #[test]
    fn kernel_is_normalised_and_symmetric() {
        let k = gaussian_kernel();
        assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        for j in 0..RADIUS {
            assert_eq!(k[j], k[WIN_SIZE - 1 - j]);
        }
        assert!(k[RADIUS] > k[RADIUS - 1]);
    }

    #[test]
    fn reflect_is_half_sample_symmetric() {
        // d c b a | a b c d | d c b a
        let n = 4;
        let got: Vec<usize> = (-4..8).map(|i| reflect_index(i, n)).collect();
        assert_eq!(got, vec![3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1, 0]);
        assert_eq!(reflect_index(-1, 1), 0);
        assert_eq!(reflect_index(5, 1), 0);
    }

    #[test]
    fn matches_scikit_image_reference() {
        let r = reference();
        assert!(!r.scikit_image_version.is_empty());
        assert!(r.cases.len() >= 5);
        let mut max_dev = 0.0f64;
        for c in &r.cases {
            let ours = ssim(&c.a, &c.b, c.width, c.height).unwrap();
            let dev = (ours - c.ssim).abs();
            max_dev = max_dev.max(dev);
            assert!(
                dev < TOL,
                "{}: ours {ours:.17} vs scikit-image {} {:.17} (|Δ| = {dev:e})",
                c.name,
                r.scikit_image_version,
                c.ssim
            );
        }
        println!(
            "max |ssim − scikit-image {}| = {max_dev:e} over {} cases",
            r.scikit_image_version,
            r.cases.len()
        );
    }

    #[test]
    fn map_ssim_matches_scikit_image_on_known_box() {
        let r = reference();
        assert!(!r.map_cases.is_empty());
        for c in &r.map_cases {
            let truth = GreyImage::from_raw(c.width, c.height, c.truth.clone()).unwrap();
            let map = GreyImage::from_raw(c.width, c.height, c.map.clone()).unwrap();
            let (x0, y0, x1, y1) = known_bbox(&truth, UNKNOWN).unwrap();
            assert_eq!([x0, y0, x1, y1], c.bbox, "{}", c.name);
            let ours = map_ssim(&truth, &map).unwrap();
            assert!(
                (ours - c.ssim).abs() < TOL,
                "{}: ours {ours:.17} vs scikit-image {:.17}",
                c.name,
                c.ssim
            );
        }
    }

    #[test]
    fn identical_images_give_one() {
        for (w, h) in [(11, 11), (16, 16), (23, 31), (64, 12)] {
            let a = lcg_image(w, h, (w * 1000 + h) as u64);
            let v = ssim(&a, &a, w, h).unwrap();
            assert!((v - 1.0).abs() < 1e-12, "{w}×{h}: {v}");
        }
        let c = vec![77u8; 20 * 20];
        assert!((ssim(&c, &c, 20, 20).unwrap() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn is_symmetric_and_bounded() {
        let (w, h) = (27, 19);
        let a = lcg_image(w, h, 1);
        let b = lcg_image(w, h, 2);
        let ab = ssim(&a, &b, w, h).unwrap();
        let ba = ssim(&b, &a, w, h).unwrap();
        assert!((ab - ba).abs() < 1e-15, "{ab} vs {ba}");
        assert!((-1.0..=1.0).contains(&ab));
        let inv: Vec<u8> = a.iter().map(|v| 255 - v).collect();
        let v = ssim(&a, &inv, w, h).unwrap();
        assert!((-1.0..0.0).contains(&v), "{v}");
    }

    #[test]
    fn rejects_size_mismatch() {
        let a = GreyImage::filled(20, 20, 254);
        let b = GreyImage::filled(20, 21, 254);
        let e = ssim_map_images(&a, &b).unwrap_err();
        assert!(matches!(e, SsimError::SizeMismatch { .. }), "{e}");
        assert!(e.to_string().contains("20×20") && e.to_string().contains("20×21"));
        assert!(matches!(
            map_ssim(&a, &b),
            Err(SsimError::SizeMismatch { .. })
        ));
        // Raw slices whose lengths disagree with the stated size.
        let e = ssim(&[0u8; 400], &[0u8; 399], 20, 20).unwrap_err();
        assert!(matches!(e, SsimError::BadBuffer { len: 399, .. }), "{e}");
    }

    #[test]
    fn rejects_too_small() {
        for (w, h) in [(10, 11), (11, 10), (1, 1), (0, 0), (100, 5)] {
            let a = vec![0u8; w * h];
            let e = ssim(&a, &a, w, h).unwrap_err();
            assert_eq!(
                e,
                SsimError::TooSmall {
                    width: w,
                    height: h,
                    min: 11
                }
            );
            assert!(e.to_string().contains("11×11"));
        }
        // A known box smaller than the window.
        let mut truth = GreyImage::filled(30, 30, UNKNOWN);
        for y in 5..10 {
            for x in 5..25 {
                truth.as_bytes_mut()[y * 30 + x] = 254;
            }
        }
        let map = truth.clone();
        assert!(matches!(
            map_ssim(&truth, &map),
            Err(SsimError::TooSmall {
                width: 20,
                height: 5,
                ..
            })
        ));
    }

    #[test]
    fn known_bbox_and_empty_truth() {
        let mut truth = GreyImage::filled(30, 20, UNKNOWN);
        assert_eq!(known_bbox(&truth, UNKNOWN), None);
        assert_eq!(
            map_ssim(&truth, &truth.clone()),
            Err(SsimError::NoKnownArea { unknown: 205 })
        );
        truth.as_bytes_mut()[3 * 30 + 4] = 0;
        truth.as_bytes_mut()[17 * 30 + 21] = 254;
        truth.as_bytes_mut()[10 * 30 + 2] = 254;
        assert_eq!(known_bbox(&truth, UNKNOWN), Some((2, 3, 21, 17)));
        let empty = GreyImage::from_raw(0, 0, vec![]).unwrap();
        assert_eq!(known_bbox(&empty, UNKNOWN), None);
    }

    #[test]
    fn map_ssim_ignores_outside_the_known_box() {
        let (w, h) = (40, 30);
        let mut truth = GreyImage::filled(w, h, UNKNOWN);
        let noise = lcg_image(w, h, 9);
        for y in 4..26 {
            for x in 6..34 {
                truth.as_bytes_mut()[y * w + x] = if noise[y * w + x] > 200 { 0 } else { 254 };
            }
        }
        let mut map = truth.clone();
        // Differences outside the truth's known box do not count.
        for y in 0..h {
            for x in 0..w {
                if !(6..34).contains(&x) || !(4..26).contains(&y) {
                    map.as_bytes_mut()[y * w + x] = 0;
                }
            }
        }
        assert!((map_ssim(&truth, &map).unwrap() - 1.0).abs() < 1e-12);
        assert!(ssim_map_images(&truth, &map).unwrap() < 0.9);
    }

    #[test]
    fn reference_points_order_a_perfect_a_shifted_and_an_empty_map() {
        // A room: free inside, one-pixel walls, unknown outside; walls on odd columns so the
        // double-cell version really differs.
        let (w, h) = (41, 33);
        let mut truth = GreyImage::filled(w, h, UNKNOWN);
        for r in 3..=29 {
            for c in 3..=37 {
                let wall = r == 3 || r == 29 || c == 3 || c == 37 || (c == 19 && r < 20);
                truth.as_bytes_mut()[r * w + c] = if wall { OCCUPIED } else { FREE };
            }
        }
        let refs = reference_points(&truth).unwrap();
        assert_eq!(
            refs.all_unknown,
            map_ssim(&truth, &GreyImage::filled(w, h, UNKNOWN)).unwrap()
        );
        assert!((map_ssim(&truth, &truth).unwrap() - 1.0).abs() < 1e-12);
        for v in [
            refs.all_unknown,
            refs.truth_shifted_one_cell,
            refs.truth_at_double_cell,
        ] {
            assert!(v > 0.0 && v < 1.0, "{refs:?}");
        }
        assert!(refs.truth_shifted_one_cell > refs.all_unknown, "{refs:?}");
        assert!(refs.truth_at_double_cell > refs.all_unknown, "{refs:?}");
        // A truth that has nothing known cannot be referenced.
        assert!(reference_points(&GreyImage::filled(w, h, UNKNOWN)).is_err());
    }

    #[test]
    fn explored_ssim_scores_only_the_explored_windows() {
        // A room whose right half the map knows perfectly and whose left half it never saw.
        let (w, h) = (41, 33);
        let mut truth = GreyImage::filled(w, h, UNKNOWN);
        for r in 3..=29 {
            for c in 3..=37 {
                let wall = r == 3 || r == 29 || c == 3 || c == 37 || (c == 19 && r < 20);
                truth.as_bytes_mut()[r * w + c] = if wall { OCCUPIED } else { FREE };
            }
        }
        let mut map = GreyImage::filled(w, h, UNKNOWN);
        let mut explored = vec![false; w * h];
        for r in 0..h {
            for c in 21..w {
                map.as_bytes_mut()[r * w + c] = truth.as_bytes()[r * w + c];
                explored[r * w + c] = true;
            }
        }
        let (all, part) = map_ssim_with_explored(&truth, &map, &explored).unwrap();
        assert_eq!(all, map_ssim(&truth, &map).unwrap());
        let part = part.unwrap();
        assert!(part > all, "explored {part} vs all {all}");
        // Every pixel explored: the plain map_ssim.
        let (all2, every) = map_ssim_with_explored(&truth, &map, &vec![true; w * h]).unwrap();
        assert_eq!(all2, all);
        assert!((every.unwrap() - all).abs() < 1e-12);
        // A perfect map scores 1 on its explored part; nothing explored gives None.
        let (_, perfect) = map_ssim_with_explored(&truth, &truth, &explored).unwrap();
        assert!((perfect.unwrap() - 1.0).abs() < 1e-12);
        let (_, none) = map_ssim_with_explored(&truth, &map, &vec![false; w * h]).unwrap();
        assert_eq!(none, None);
    }
}
