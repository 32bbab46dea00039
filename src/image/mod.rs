//! Image files in and out, into OpenCV `Mat`s: the decoders and encoders are in the
//! `icesight-frames` crate (`crates/frames`: PNG through the `png` crate, JPEG through
//! libjpeg-turbo, no OpenCV), writing straight into a reused `Mat` through [`MatRaster`] (what
//! `opencv::imgcodecs` did, without the 140 libraries it loads). No `unsafe` here.
//!
//! Decoding matches imgcodecs' `IMREAD_COLOR` / `IMREAD_GRAYSCALE` for what this project reads
//! (tested pixel for pixel against OpenCV's Python `cv2` on the shared images); see the crate.
#![forbid(unsafe_code)]

use icesight_frames::Raster;
use opencv::core::Mat;
use opencv::prelude::*;
use std::path::Path;

pub use icesight_frames::{check_size, dimensions, Decoder, ImageError, Mode, PngCompression, MAX_PIXELS, MAX_SIDE_PX};

/// A `Mat` as the decoders' output: made a continuous 8-bit `Mat` of the asked size and channel
/// count, reallocated (zeroed) only when it is not that already; released to an empty `Mat`.
pub struct MatRaster<'a>(pub &'a mut Mat);

impl Raster for MatRaster<'_> {
    fn pixels_for(&mut self, width: u32, height: u32, channels: usize) -> Result<&mut [u8], ImageError> {
        check_size(u64::from(width), u64::from(height))?;
        let buffer = |e: opencv::Error| ImageError::Buffer(e.to_string());
        // check_size bounds both sides by MAX_SIDE_PX (2^15): they fit in i32.
        let (w, h) = (width as i32, height as i32);
        let typ = opencv::core::CV_MAKETYPE(opencv::core::CV_8U, channels as i32);
        let out = &mut *self.0;
        if out.cols() != w || out.rows() != h || out.typ() != typ || out.dims() != 2 || !out.is_continuous() {
            *out = Mat::new_rows_cols_with_default(h, w, typ, opencv::core::Scalar::all(0.0)).map_err(buffer)?;
        }
        out.data_bytes_mut().map_err(buffer)
    }

    fn release(&mut self) {
        *self.0 = Mat::default();
    }
}

/// Decodes a PNG or JPEG held in memory into `out`, reused when it already has the size and type.
/// On error `out` is released (empty), never left holding an older image.
pub fn decode(bytes: &[u8], mode: Mode, out: &mut Mat) -> Result<(), ImageError> {
    icesight_frames::decode(bytes, mode, &mut MatRaster(out))
}

/// [`decode`] with the buffers of `decoder`, kept across frames: decoding same-size PNG or JPEG
/// files into the same `Mat` again then makes no Rust heap allocation (`tests/device.rs`).
pub fn decode_with(decoder: &mut Decoder, bytes: &[u8], mode: Mode, out: &mut Mat) -> Result<(), ImageError> {
    decoder.decode(bytes, mode, &mut MatRaster(out))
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
    let (w, h, channels, pixels) = check_encodable(img, "PNG", &[1, 3, 4])?;
    icesight_frames::encode_png(w, h, channels, &pixels, compression, out)
}

/// Encodes an 8-bit grey or BGR `Mat` as baseline JPEG (4:2:0 for colour) at `quality` (1–100)
/// into `out` (cleared first; its capacity is reused).
pub fn encode_jpeg(img: &Mat, quality: u8, out: &mut Vec<u8>) -> Result<(), ImageError> {
    let (w, h, channels, pixels) = check_encodable(img, "JPEG", &[1, 3])?;
    icesight_frames::encode_jpeg(w, h, channels, &pixels, quality, out)
}

/// Writes `img` as a PNG file (adaptive filters, zlib level 6); errors name the file.
pub fn write_png(path: impl AsRef<Path>, img: &Mat) -> Result<(), ImageError> {
    let path = path.as_ref();
    let mut bytes = Vec::new();
    encode_png(img, PngCompression::Small, &mut bytes).map_err(|e| e.in_file(path))?;
    std::fs::write(path, &bytes).map_err(|source| ImageError::Io { path: path.to_path_buf(), source })
}

/// Width, height (px), channels and the pixels (rows packed) of an image to encode.
type Packed<'a> = (u32, u32, usize, std::borrow::Cow<'a, [u8]>);

/// An 8-bit `Mat` whose channel count is `allowed`, packed; a view is copied to make its rows
/// contiguous.
fn check_encodable<'a>(img: &'a Mat, format: &'static str, allowed: &[i32]) -> Result<Packed<'a>, ImageError> {
    let bad = |m: String| ImageError::Encode { format, message: m };
    if img.dims() != 2 || img.empty() {
        return Err(bad(format!("empty or not 2-D ({}x{})", img.cols(), img.rows())));
    }
    if img.depth() != opencv::core::CV_8U || !allowed.contains(&img.channels()) {
        return Err(bad(format!("type {} is not 8-bit with {:?} channels", img.typ(), allowed)));
    }
    let (w, h) = (img.cols() as u32, img.rows() as u32);
    check_size(u64::from(w), u64::from(h))?;
    let buffer = |e: opencv::Error| ImageError::Buffer(e.to_string());
    let pixels = if img.is_continuous() {
        std::borrow::Cow::Borrowed(img.data_bytes().map_err(buffer)?)
    } else {
        std::borrow::Cow::Owned(img.try_clone().map_err(buffer)?.data_bytes().map_err(buffer)?.to_vec())
    };
    Ok((w, h, img.channels() as usize, pixels))
}

#[cfg(test)]
mod tests;
