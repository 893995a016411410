//! 8-bit raster images and their files: the one place the project encodes a PNG.
//!
//! A [`Raster`] is row-major, top row first, one or three bytes per pixel: [`GreyImage`]
//! (map_server maps, GP maps, SSIM input) and [`RgbImage`] (figures, the agent's hull
//! picture). Its size and buffer always agree (checked once, at construction), so writing
//! one fails only on I/O. Files are written atomically — a temporary file beside the target,
//! then a rename — so a reader never sees half an image.
//!
//! ```no_run
//! # fn demo(w: usize, h: usize, rgb: Vec<u8>) -> Result<(), ipc_types::raster::RasterError> {
//! use ipc_types::raster::RgbImage;
//! RgbImage::from_raw(w, h, rgb)?.save_png(std::path::Path::new("hull-0.png"))?;
//! # Ok(()) }
//! ```
//!
//! Drawing (lines, text) is not here: the orchestrator's figures draw with tiny-skia and
//! hand their pixels over; an agent builds its picture's bytes itself.

use std::fmt;
use std::io::Write;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Why an image could not be built, encoded, written or read.
#[derive(Debug, thiserror::Error)]
pub enum RasterError {
    /// The buffer does not hold `width × height × channels` bytes (or that overflows).
    #[error("a {width}×{height} image of {channels} byte(s) per pixel needs {expected:?} bytes, got {actual}")]
    Size {
        width: usize,
        height: usize,
        channels: usize,
        /// `None` when the product overflows.
        expected: Option<usize>,
        actual: usize,
    },
    /// The PNG encoder refused the image (e.g. a side of 0 or beyond `u32`).
    #[error("cannot encode the image as PNG: {0}")]
    Png(#[from] png::EncodingError),
    /// The file (or its temporary sibling) could not be written or read.
    #[error("cannot write or read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A file is not a binary PGM this reader accepts.
    #[error("{path} is not a readable binary PGM: {reason}")]
    Pgm { path: PathBuf, reason: PgmError },
}

/// What is wrong with a PGM file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PgmError {
    #[error("truncated header")]
    TruncatedHeader,
    #[error("magic {0:?} is not P5")]
    Magic(String),
    #[error("bad {what} {text:?}")]
    BadNumber { what: &'static str, text: String },
    #[error("unsupported maxval {0} (1..=255 only)")]
    Maxval(usize),
    #[error("dimensions {width}×{height} overflow")]
    Overflow { width: usize, height: usize },
    #[error("expected {expected} pixels, found {found}")]
    Truncated { expected: usize, found: usize },
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for super::Grey8 {}
    impl Sealed for super::Rgb8 {}
}

/// A pixel layout of [`Raster`]: [`Grey8`] or [`Rgb8`].
pub trait Format: sealed::Sealed + Copy + fmt::Debug + PartialEq + Eq + 'static {
    /// One pixel's value: `u8` grey level or `[r, g, b]`.
    type Pixel: Copy + PartialEq + fmt::Debug;
    /// Bytes per pixel.
    const CHANNELS: usize;
    /// The pixel stored at the start of `bytes` (at least [`Self::CHANNELS`] long).
    fn load(bytes: &[u8]) -> Self::Pixel;
    /// Stores `pixel` at the start of `bytes`.
    fn store(pixel: Self::Pixel, bytes: &mut [u8]);
}

/// One grey byte per pixel (0 black, 255 white).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Grey8;

/// Three bytes per pixel, red, green, blue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb8;

impl Format for Grey8 {
    type Pixel = u8;
    const CHANNELS: usize = 1;
    fn load(bytes: &[u8]) -> u8 {
        bytes[0]
    }
    fn store(pixel: u8, bytes: &mut [u8]) {
        bytes[0] = pixel;
    }
}

impl Format for Rgb8 {
    type Pixel = [u8; 3];
    const CHANNELS: usize = 3;
    fn load(bytes: &[u8]) -> [u8; 3] {
        [bytes[0], bytes[1], bytes[2]]
    }
    fn store(pixel: [u8; 3], bytes: &mut [u8]) {
        bytes[..3].copy_from_slice(&pixel);
    }
}

/// An 8-bit image of `width × height` pixels, row-major, top row first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Raster<F: Format> {
    width: usize,
    height: usize,
    data: Vec<u8>,
    format: PhantomData<F>,
}

/// A greyscale image.
pub type GreyImage = Raster<Grey8>;
/// An RGB image.
pub type RgbImage = Raster<Rgb8>;

impl<F: Format> Raster<F> {
    /// An image filled with one pixel value.
    pub fn filled(width: usize, height: usize, pixel: F::Pixel) -> Self {
        let n = width.saturating_mul(height);
        let mut data = vec![0; n.saturating_mul(F::CHANNELS)];
        for chunk in data.chunks_exact_mut(F::CHANNELS) {
            F::store(pixel, chunk);
        }
        Raster {
            width,
            height,
            data,
            format: PhantomData,
        }
    }

    /// An image over `data` (`width × height × channels` bytes, row-major, top row first).
    pub fn from_raw(width: usize, height: usize, data: Vec<u8>) -> Result<Self, RasterError> {
        let expected = width
            .checked_mul(height)
            .and_then(|n| n.checked_mul(F::CHANNELS));
        if expected != Some(data.len()) {
            return Err(RasterError::Size {
                width,
                height,
                channels: F::CHANNELS,
                expected,
                actual: data.len(),
            });
        }
        Ok(Raster {
            width,
            height,
            data,
            format: PhantomData,
        })
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// The raw bytes, row-major, top row first.
    pub fn as_bytes(&self) -> &[u8] {
        &self.data
    }

    /// The raw bytes, mutable (the size cannot change).
    pub fn as_bytes_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    pub fn into_raw(self) -> Vec<u8> {
        self.data
    }

    fn offset(&self, col: usize, row: usize) -> Option<usize> {
        (col < self.width && row < self.height).then(|| (row * self.width + col) * F::CHANNELS)
    }

    /// Pixel at (column, row from the top); `None` outside the image.
    pub fn get(&self, col: usize, row: usize) -> Option<F::Pixel> {
        self.offset(col, row).map(|i| F::load(&self.data[i..]))
    }

    /// Sets the pixel at (column, row from the top); a pixel outside the image is ignored.
    pub fn put(&mut self, col: usize, row: usize, pixel: F::Pixel) {
        if let Some(i) = self.offset(col, row) {
            F::store(pixel, &mut self.data[i..]);
        }
    }

    /// Every pixel, row-major, top row first.
    pub fn pixels(&self) -> impl Iterator<Item = F::Pixel> + '_ {
        self.data.chunks_exact(F::CHANNELS).map(F::load)
    }

    /// The image as PNG bytes (8 bits per channel, greyscale or RGB).
    pub fn encode_png(&self) -> Result<Vec<u8>, RasterError> {
        let too_large = || RasterError::Size {
            width: self.width,
            height: self.height,
            channels: F::CHANNELS,
            expected: None,
            actual: self.data.len(),
        };
        let w = u32::try_from(self.width).map_err(|_| too_large())?;
        let h = u32::try_from(self.height).map_err(|_| too_large())?;
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(if F::CHANNELS == 1 {
            png::ColorType::Grayscale
        } else {
            png::ColorType::Rgb
        });
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header()?;
        writer.write_image_data(&self.data)?;
        writer.finish()?;
        Ok(out)
    }

    /// Writes the image as a PNG file, atomically.
    pub fn save_png(&self, path: &Path) -> Result<(), RasterError> {
        let bytes = self.encode_png()?;
        write_atomic(path, &[&bytes])
    }
}

impl RgbImage {
    /// An RGB image from RGBA bytes (alpha dropped: the pixels are taken as opaque).
    pub fn from_rgba(width: usize, height: usize, rgba: &[u8]) -> Result<Self, RasterError> {
        let expected = width.checked_mul(height).and_then(|n| n.checked_mul(4));
        if expected != Some(rgba.len()) {
            return Err(RasterError::Size {
                width,
                height,
                channels: 4,
                expected,
                actual: rgba.len(),
            });
        }
        let data = rgba
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        Self::from_raw(width, height, data)
    }
}

impl GreyImage {
    /// The image as a binary PGM (P5, maxval 255).
    pub fn encode_pgm(&self) -> Vec<u8> {
        let mut out = format!("P5\n{} {}\n255\n", self.width, self.height).into_bytes();
        out.extend_from_slice(&self.data);
        out
    }

    /// Writes the image as a binary PGM file (P5, maxval 255), atomically.
    pub fn save_pgm(&self, path: &Path) -> Result<(), RasterError> {
        write_atomic(path, &[&self.encode_pgm()])
    }

    /// Parses a binary PGM (P5, maxval ≤ 255; `#` comments allowed in the header). Pixel
    /// values are taken as they are (not rescaled to maxval).
    pub fn decode_pgm(bytes: &[u8]) -> Result<GreyImage, PgmError> {
        let mut pos = 0usize;
        let mut tokens: Vec<String> = Vec::with_capacity(4);
        while tokens.len() < 4 {
            while pos < bytes.len() && (bytes[pos].is_ascii_whitespace() || bytes[pos] == b'#') {
                if bytes[pos] == b'#' {
                    while pos < bytes.len() && bytes[pos] != b'\n' {
                        pos += 1;
                    }
                } else {
                    pos += 1;
                }
            }
            let begin = pos;
            while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
                pos += 1;
            }
            if begin == pos {
                return Err(PgmError::TruncatedHeader);
            }
            tokens.push(String::from_utf8_lossy(&bytes[begin..pos]).into_owned());
        }
        if tokens[0] != "P5" {
            return Err(PgmError::Magic(tokens[0].clone()));
        }
        let number = |text: &str, what: &'static str| {
            text.parse::<usize>().map_err(|_| PgmError::BadNumber {
                what,
                text: text.to_string(),
            })
        };
        let width = number(&tokens[1], "width")?;
        let height = number(&tokens[2], "height")?;
        let maxval = number(&tokens[3], "maxval")?;
        if maxval == 0 || maxval > 255 {
            return Err(PgmError::Maxval(maxval));
        }
        pos += 1; // the single whitespace after maxval
        let n = width
            .checked_mul(height)
            .ok_or(PgmError::Overflow { width, height })?;
        let data = pos
            .checked_add(n)
            .and_then(|end| bytes.get(pos..end))
            .ok_or(PgmError::Truncated {
                expected: n,
                found: bytes.len().saturating_sub(pos),
            })?;
        Ok(Raster {
            width,
            height,
            data: data.to_vec(),
            format: PhantomData,
        })
    }

    /// Reads a binary PGM file (see [`GreyImage::decode_pgm`]).
    pub fn read_pgm(path: &Path) -> Result<GreyImage, RasterError> {
        let bytes = std::fs::read(path).map_err(|source| RasterError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::decode_pgm(&bytes).map_err(|reason| RasterError::Pgm {
            path: path.to_path_buf(),
            reason,
        })
    }
}

/// Writes `parts` to `path` through a temporary file in the same folder and a rename.
fn write_atomic(path: &Path, parts: &[&[u8]]) -> Result<(), RasterError> {
    static SEQ: AtomicU64 = AtomicU64::new(0);
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |source| RasterError::Io { path: p, source }
    };
    let name = path
        .file_name()
        .ok_or_else(|| {
            io(path)(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "the path names no file",
            ))
        })?
        .to_string_lossy();
    let tmp = path.with_file_name(format!(
        ".{name}.{}-{}.tmp",
        std::process::id(),
        SEQ.fetch_add(1, Ordering::Relaxed)
    ));
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        for part in parts {
            f.write_all(part)?;
        }
        f.flush()
    });
    if let Err(source) = written.and_then(|()| std::fs::rename(&tmp, path)) {
        // Best effort: the temporary file may not even exist.
        std::fs::remove_file(&tmp).ok();
        return Err(io(path)(source));
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn decode_png(bytes: &[u8]) -> (png::OutputInfo, Vec<u8>) {
        let mut reader = png::Decoder::new(bytes).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        buf.truncate(info.buffer_size());
        (info, buf)
    }

    #[test]
    fn grey_and_rgb_round_trip_through_png() {
        let dir = tempfile::tempdir().unwrap();
        let grey = GreyImage::from_raw(3, 2, vec![0, 205, 254, 10, 20, 30]).unwrap();
        let path = dir.path().join("g.png");
        grey.save_png(&path).unwrap();
        let (info, buf) = decode_png(&std::fs::read(&path).unwrap());
        assert_eq!((info.width, info.height), (3, 2));
        assert_eq!(info.color_type, png::ColorType::Grayscale);
        assert_eq!(buf, grey.as_bytes());

        let mut rgb = RgbImage::filled(2, 2, [1, 2, 3]);
        rgb.put(1, 0, [200, 100, 50]);
        rgb.put(9, 9, [0, 0, 0]); // outside: ignored
        assert_eq!(rgb.get(1, 0), Some([200, 100, 50]));
        assert_eq!(rgb.get(2, 0), None);
        let path = dir.path().join("c.png");
        rgb.save_png(&path).unwrap();
        let (info, buf) = decode_png(&std::fs::read(&path).unwrap());
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(buf, rgb.as_bytes());
        assert_eq!(&buf[3..6], &[200, 100, 50]);
        // No temporary file is left behind.
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
    }

    #[test]
    fn wrong_sizes_are_errors_not_panics() {
        assert!(matches!(
            RgbImage::from_raw(2, 2, vec![0; 11]),
            Err(RasterError::Size {
                expected: Some(12),
                actual: 11,
                ..
            })
        ));
        assert!(GreyImage::from_raw(usize::MAX, 2, vec![]).is_err());
        assert!(RgbImage::from_rgba(1, 1, &[1, 2, 3]).is_err());
        assert_eq!(
            RgbImage::from_rgba(1, 1, &[1, 2, 3, 255])
                .unwrap()
                .get(0, 0),
            Some([1, 2, 3])
        );
        // A 0×0 image has nothing to encode; a missing folder is an I/O error.
        assert!(GreyImage::filled(0, 0, 0).encode_png().is_err());
        let e = GreyImage::filled(1, 1, 0).save_png(Path::new("/nonexistent-dir/x.png"));
        assert!(matches!(e, Err(RasterError::Io { .. })), "{e:?}");
    }

    #[test]
    fn pgm_round_trip_and_bad_files() {
        let dir = tempfile::tempdir().unwrap();
        let img = GreyImage::from_raw(3, 2, vec![0, 205, 254, 10, 20, 30]).unwrap();
        let path = dir.path().join("m.pgm");
        img.save_pgm(&path).unwrap();
        assert_eq!(std::fs::read(&path).unwrap()[..11], *b"P5\n3 2\n255\n");
        assert_eq!(GreyImage::read_pgm(&path).unwrap(), img);
        let commented = b"P5\n# made by hand\n3 2\n255\n\x00\xcd\xfe\x0a\x14\x1e";
        assert_eq!(GreyImage::decode_pgm(commented).unwrap(), img);
        assert_eq!(
            GreyImage::decode_pgm(b"P5\n3 2\n255\n\x00"),
            Err(PgmError::Truncated {
                expected: 6,
                found: 1
            })
        );
        assert!(matches!(
            GreyImage::decode_pgm(b"P2\n1 1\n255\n0"),
            Err(PgmError::Magic(_))
        ));
        assert_eq!(
            GreyImage::decode_pgm(b"P5\n1 1\n256\n\x00"),
            Err(PgmError::Maxval(256))
        );
        assert_eq!(
            GreyImage::decode_pgm(b"P5\n1"),
            Err(PgmError::TruncatedHeader)
        );
        assert!(matches!(
            GreyImage::read_pgm(&dir.path().join("missing.pgm")),
            Err(RasterError::Io { .. })
        ));
    }

    #[test]
    fn pixels_iterate_row_major() {
        let mut g = GreyImage::filled(2, 2, 7);
        g.put(1, 1, 9);
        assert_eq!(g.pixels().collect::<Vec<_>>(), vec![7, 7, 7, 9]);
        assert_eq!(g.get(1, 1), Some(9));
        g.as_bytes_mut()[0] = 1;
        assert_eq!(g.into_raw(), vec![1, 7, 7, 9]);
    }
}
