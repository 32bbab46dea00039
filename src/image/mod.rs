//! Image files in and out: PNG through the `png` crate (pure Rust), JPEG through libjpeg-turbo
//! (the `turbojpeg` crate), decoded straight into a reused `Mat` (what `opencv::imgcodecs` did,
//! without the 140 libraries it loads). No `unsafe` here: both crates' interfaces are safe.
//!
//! Decoding matches imgcodecs' `IMREAD_COLOR` / `IMREAD_GRAYSCALE` for what this project reads
//! (tested pixel for pixel against OpenCV's Python `cv2` on the shared images): [`Mode::Colour`]
//! gives 8-bit BGR whatever the file holds (grey replicated, alpha dropped, palette expanded, 16
//! bits cut to their high byte), [`Mode::Grey`] 8-bit single-channel (colour weighted
//! 0.299/0.587/0.114 as imgcodecs asks libpng, JPEG's own luma). Not carried over: EXIF
//! orientation (imgcodecs rotates such JPEGs; cameras here write none) and CMYK JPEGs (an error).
#![forbid(unsafe_code)]

mod jpeg;
mod png;

use opencv::core::Mat;
use opencv::prelude::*;
use std::path::{Path, PathBuf};

/// Largest image decoded (px, width × height): 32 Mpx (96 MB as BGR), far above any camera the
/// boards list (1920×1080); a header claiming more is rejected before anything is allocated.
pub const MAX_PIXELS: u64 = 1 << 25;

/// Largest width or height decoded (px).
pub const MAX_SIDE_PX: u32 = 1 << 15;

/// What to decode into.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// 8-bit BGR, 3 channels (`CV_8UC3`).
    Colour,
    /// 8-bit grey, 1 channel (`CV_8UC1`).
    Grey,
}

/// PNG encoder effort.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PngCompression {
    /// The png crate's `Fast` (its own PNG-tuned deflate): for files a person looks at once.
    Fast,
    /// The png crate's `Balanced` (adaptive row filters, zlib-like level): for files kept and read again.
    Small,
}

/// What can go wrong reading or writing an image.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The bytes start with neither the PNG nor the JPEG signature.
    #[error("not a PNG or JPEG image ({len} bytes)")]
    UnknownFormat {
        /// Length of the data (bytes).
        len: usize,
    },
    /// The decoder rejected the data (truncated, corrupt, unsupported variant).
    #[error("{format}: {message}")]
    Corrupt {
        /// "PNG" or "JPEG".
        format: &'static str,
        /// The library's message.
        message: String,
    },
    /// The header claims a size over [`MAX_PIXELS`] or [`MAX_SIDE_PX`], or zero.
    #[error("{width}x{height} px is outside the decoder's limits (1..={MAX_SIDE_PX} px a side, {MAX_PIXELS} px)")]
    BadSize {
        /// Width in the header (px).
        width: u64,
        /// Height in the header (px).
        height: u64,
    },
    /// The image cannot be encoded (type, size, or the library failed).
    #[error("{format} encoder: {message}")]
    Encode {
        /// "PNG" or "JPEG".
        format: &'static str,
        /// What is wrong.
        message: String,
    },
    /// One of the above, in a named file.
    #[error("{}: {error}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong with it.
        error: Box<ImageError>,
    },
    /// OpenCV failed to allocate or convert the output.
    #[error(transparent)]
    OpenCv(#[from] opencv::Error),
}

impl ImageError {
    fn in_file(self, path: &Path) -> ImageError {
        match self {
            e @ (ImageError::Io { .. } | ImageError::File { .. }) => e,
            e => ImageError::File { path: path.to_path_buf(), error: Box::new(e) },
        }
    }
}

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

fn is_png(bytes: &[u8]) -> bool {
    bytes.starts_with(&PNG_SIGNATURE)
}

fn is_jpeg(bytes: &[u8]) -> bool {
    bytes.starts_with(&[0xff, 0xd8, 0xff])
}

/// Errors unless `width`×`height` is within the limits.
fn check_size(width: u64, height: u64) -> Result<(), ImageError> {
    let side = u64::from(MAX_SIDE_PX);
    if width == 0 || height == 0 || width > side || height > side || width * height > MAX_PIXELS {
        return Err(ImageError::BadSize { width, height });
    }
    Ok(())
}

/// Makes `out` a continuous `width`×`height` Mat of `typ`, reallocating it (zeroed) only when it
/// is not that already, and returns its pixels.
fn prepare(out: &mut Mat, width: u32, height: u32, typ: i32) -> Result<&mut [u8], ImageError> {
    check_size(u64::from(width), u64::from(height))?;
    // check_size bounds both sides by MAX_SIDE_PX (2^15): they fit in i32.
    let (w, h) = (width as i32, height as i32);
    if out.cols() != w || out.rows() != h || out.typ() != typ || out.dims() != 2 || !out.is_continuous() {
        *out = Mat::new_rows_cols_with_default(h, w, typ, opencv::core::Scalar::all(0.0))?;
    }
    Ok(out.data_bytes_mut()?)
}

/// Width and height (px) from a PNG or JPEG header, without decoding.
pub fn dimensions(bytes: &[u8]) -> Result<(u32, u32), ImageError> {
    if is_png(bytes) {
        png::dimensions(bytes)
    } else if is_jpeg(bytes) {
        jpeg::dimensions(bytes)
    } else {
        Err(ImageError::UnknownFormat { len: bytes.len() })
    }
}

/// Decodes a PNG or JPEG held in memory into `out`, reused when it already has the size and type.
/// On error `out` is released (empty), never left holding an older image.
pub fn decode(bytes: &[u8], mode: Mode, out: &mut Mat) -> Result<(), ImageError> {
    let r = if is_png(bytes) {
        png::decode(bytes, mode, out)
    } else if is_jpeg(bytes) {
        jpeg::decode(bytes, mode, out)
    } else {
        Err(ImageError::UnknownFormat { len: bytes.len() })
    };
    if r.is_err() {
        *out = Mat::default();
    }
    r
}

/// Reads and decodes an image file; errors name the file.
pub fn read(path: impl AsRef<Path>, mode: Mode) -> Result<Mat, ImageError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| ImageError::Io { path: path.to_path_buf(), source })?;
    let mut out = Mat::default();
    decode(&bytes, mode, &mut out).map_err(|e| e.in_file(path))?;
    Ok(out)
}

/// Encodes an 8-bit 1-, 3- (BGR) or 4-channel (BGRA) `Mat` as PNG into `out` (cleared first; its
/// capacity is reused).
pub fn encode_png(img: &Mat, compression: PngCompression, out: &mut Vec<u8>) -> Result<(), ImageError> {
    png::encode(img, compression, out)
}

/// Encodes an 8-bit grey or BGR `Mat` as baseline JPEG (4:2:0 for colour) at `quality` (1–100)
/// into `out` (cleared first; its capacity is reused).
pub fn encode_jpeg(img: &Mat, quality: u8, out: &mut Vec<u8>) -> Result<(), ImageError> {
    jpeg::encode(img, quality, out)
}

/// Writes `img` as a PNG file (adaptive filters, zlib level 6); errors name the file.
pub fn write_png(path: impl AsRef<Path>, img: &Mat) -> Result<(), ImageError> {
    let path = path.as_ref();
    let mut bytes = Vec::new();
    encode_png(img, PngCompression::Small, &mut bytes).map_err(|e| e.in_file(path))?;
    std::fs::write(path, &bytes).map_err(|source| ImageError::Io { path: path.to_path_buf(), source })
}

/// Width, height (px) and the pixels (rows packed) of an 8-bit `Mat` whose channel count is
/// `allowed`; a view is copied to make its rows contiguous.
fn check_encodable<'a>(img: &'a Mat, format: &'static str, allowed: &[i32]) -> Result<(u32, u32, std::borrow::Cow<'a, [u8]>), ImageError> {
    let bad = |m: String| ImageError::Encode { format, message: m };
    if img.dims() != 2 || img.empty() {
        return Err(bad(format!("empty or not 2-D ({}x{})", img.cols(), img.rows())));
    }
    if img.depth() != opencv::core::CV_8U || !allowed.contains(&img.channels()) {
        return Err(bad(format!("type {} is not 8-bit with {:?} channels", img.typ(), allowed)));
    }
    let (w, h) = (img.cols() as u32, img.rows() as u32);
    check_size(u64::from(w), u64::from(h))?;
    let pixels = if img.is_continuous() { std::borrow::Cow::Borrowed(img.data_bytes()?) } else { std::borrow::Cow::Owned(img.try_clone()?.data_bytes()?.to_vec()) };
    Ok((w, h, pixels))
}

#[cfg(test)]
mod tests;
