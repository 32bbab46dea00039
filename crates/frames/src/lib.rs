//! icesight's camera and image input, without OpenCV: PNG decoded here over `miniz_oxide`'s
//! inflater (interlaced files and encoding through the `png` crate; pure Rust),
//! JPEG through libjpeg-turbo (the `turbojpeg` crate), the MJPEG header walk, YUYV → BGR and the
//! side-by-side split, each writing into a [`Raster`]: a buffer reused across frames. icesight
//! implements [`Raster`] for its OpenCV `Mat`; [`Frame`] is a plain `Vec<u8>` one, for the fuzz
//! targets (which then need no OpenCV) and for callers without OpenCV. No `unsafe` here: both
//! crates' interfaces are safe.
//!
//! Decoding matches imgcodecs' `IMREAD_COLOR` / `IMREAD_GRAYSCALE` for what this project reads
//! (tested pixel for pixel against OpenCV's Python `cv2` on the shared images): [`Mode::Colour`]
//! gives 8-bit BGR whatever the file holds (grey replicated, alpha dropped, palette expanded, 16
//! bits cut to their high byte), [`Mode::Grey`] 8-bit single-channel (colour weighted
//! 0.299/0.587/0.114 as imgcodecs asks libpng, JPEG's own luma). Not carried over: EXIF
//! orientation (imgcodecs rotates such JPEGs; cameras here write none) and CMYK JPEGs (an error).
#![forbid(unsafe_code)]
#![warn(missing_docs)]
// Every input reaches this crate: no unwrap/expect/panic! outside the tests.
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

mod camera;
mod jpeg;
mod png;
mod yuyv;

pub use camera::{decode_mjpeg, decode_yuyv, jpeg_size, split_side_by_side, FrameError};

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

impl Mode {
    /// Bytes a pixel.
    pub fn channels(self) -> usize {
        match self {
            Mode::Colour => 3,
            Mode::Grey => 1,
        }
    }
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
    /// The output buffer could not be made (OpenCV failed to allocate or convert it).
    #[error("output buffer: {0}")]
    Buffer(String),
}

impl ImageError {
    /// This error as one in the file `path` (I/O and file errors already name theirs).
    pub fn in_file(self, path: &Path) -> ImageError {
        match self {
            e @ (ImageError::Io { .. } | ImageError::File { .. }) => e,
            e => ImageError::File { path: path.to_path_buf(), error: Box::new(e) },
        }
    }
}

/// An 8-bit image buffer that decoders write into, reused across frames.
pub trait Raster {
    /// Makes the buffer a packed `width`×`height` image of `channels` (1, 3 or 4) 8-bit channels,
    /// reallocating only when it is not that already, and returns its bytes (rows packed, no
    /// padding). Called after [`check_size`]; what the bytes hold before the decoder writes them
    /// is unspecified (an older picture of the same shape).
    fn pixels_for(&mut self, width: u32, height: u32, channels: usize) -> Result<&mut [u8], ImageError>;
    /// Drops the picture: afterwards the buffer holds no image (a failed decode leaves this,
    /// never an older frame).
    fn release(&mut self);
}

/// A plain [`Raster`]: width, height, channels and the packed bytes. [`Frame::release`] keeps the
/// capacity, so a frame that failed and the next that decodes reuse the same allocation.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Frame {
    width: u32,
    height: u32,
    channels: usize,
    data: Vec<u8>,
}

impl Frame {
    /// Width (px); 0 when empty.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Height (px); 0 when empty.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// Bytes a pixel; 0 when empty.
    pub fn channels(&self) -> usize {
        self.channels
    }
    /// True when it holds no picture.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    /// The pixels, rows packed.
    pub fn data(&self) -> &[u8] {
        &self.data
    }
}

impl Raster for Frame {
    fn pixels_for(&mut self, width: u32, height: u32, channels: usize) -> Result<&mut [u8], ImageError> {
        check_size(u64::from(width), u64::from(height))?;
        if (self.width, self.height, self.channels) != (width, height, channels) || self.data.is_empty() {
            let n = width as usize * height as usize * channels;
            self.data.clear();
            self.data.resize(n, 0);
            (self.width, self.height, self.channels) = (width, height, channels);
        }
        Ok(&mut self.data)
    }

    fn release(&mut self) {
        self.data.clear();
        (self.width, self.height, self.channels) = (0, 0, 0);
    }
}

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

fn is_png(bytes: &[u8]) -> bool {
    bytes.starts_with(&PNG_SIGNATURE)
}

fn is_jpeg(bytes: &[u8]) -> bool {
    bytes.starts_with(&[0xff, 0xd8, 0xff])
}

/// Errors unless `width`×`height` is within the limits (at least 1 px, at most [`MAX_SIDE_PX`] a
/// side and [`MAX_PIXELS`] in all).
pub fn check_size(width: u64, height: u64) -> Result<(), ImageError> {
    let side = u64::from(MAX_SIDE_PX);
    if width == 0 || height == 0 || width > side || height > side || width * height > MAX_PIXELS {
        return Err(ImageError::BadSize { width, height });
    }
    Ok(())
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

/// Decoding state kept across images, so that decoding files of one size again allocates
/// nothing: the PNG inflater, its 64 KiB window and a few row buffers (about 90 kB at 1280 px a
/// row), made at the first PNG, so that a decoder that only ever sees JPEGs (the MJPEG camera
/// path, which makes a fresh one per frame through [`decode`]) allocates nothing. JPEG needs none
/// here (TurboJPEG's instance lives on the C heap).
#[derive(Default)]
pub struct Decoder {
    png: Option<png::Scratch>,
}

impl std::fmt::Debug for Decoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Decoder")
    }
}

impl Decoder {
    /// A decoder; its buffers grow to the first image's rows.
    pub fn new() -> Decoder {
        Decoder::default()
    }

    /// Decodes a PNG or JPEG held in memory into `out`, reused when it already has the size and
    /// type. On error `out` is released (empty), never left holding an older image.
    pub fn decode(&mut self, bytes: &[u8], mode: Mode, out: &mut impl Raster) -> Result<(), ImageError> {
        let r = if is_png(bytes) {
            png::decode(bytes, mode, out, self.png.get_or_insert_with(png::Scratch::default))
        } else if is_jpeg(bytes) {
            jpeg::decode(bytes, mode, out)
        } else {
            Err(ImageError::UnknownFormat { len: bytes.len() })
        };
        if r.is_err() {
            out.release();
        }
        r
    }
}

/// Decodes a PNG or JPEG held in memory into `out` with a fresh [`Decoder`] (a loop decoding
/// frame after frame keeps one instead). On error `out` is released (empty).
pub fn decode(bytes: &[u8], mode: Mode, out: &mut impl Raster) -> Result<(), ImageError> {
    Decoder::new().decode(bytes, mode, out)
}

/// A PNG decoded by the `png` crate's reader alone, the reference [`decode`]'s own PNG path is
/// tested and fuzzed against (same pixels, or an error). Not for use: it allocates per file.
#[doc(hidden)]
pub fn decode_png_with_reader(bytes: &[u8], mode: Mode, out: &mut impl Raster) -> Result<(), ImageError> {
    let r = if is_png(bytes) { png::decode_with_reader(bytes, mode, out) } else { Err(ImageError::UnknownFormat { len: bytes.len() }) };
    if r.is_err() {
        out.release();
    }
    r
}

/// Errors unless `pixels` is a packed `width`×`height` image of one of the `allowed` channel
/// counts, within the size limits.
fn check_encodable(format: &'static str, width: u32, height: u32, channels: usize, pixels: &[u8], allowed: &[usize]) -> Result<(), ImageError> {
    if !allowed.contains(&channels) {
        return Err(ImageError::Encode { format, message: format!("{channels} channels is not one of {allowed:?}") });
    }
    check_size(u64::from(width), u64::from(height))?;
    if pixels.len() != width as usize * height as usize * channels {
        return Err(ImageError::Encode { format, message: format!("{} bytes for {width}x{height}x{channels}", pixels.len()) });
    }
    Ok(())
}

/// Encodes a packed 8-bit image of 1 (grey), 3 (BGR) or 4 (BGRA) channels as PNG into `out`
/// (cleared first; its capacity is reused).
pub fn encode_png(width: u32, height: u32, channels: usize, pixels: &[u8], compression: PngCompression, out: &mut Vec<u8>) -> Result<(), ImageError> {
    check_encodable("PNG", width, height, channels, pixels, &[1, 3, 4])?;
    png::encode(width, height, channels, pixels, compression, out)
}

/// Encodes a packed 8-bit grey (1 channel) or BGR (3) image as baseline JPEG (4:2:0 for colour)
/// at `quality` (1–100) into `out` (cleared first; its capacity is reused).
pub fn encode_jpeg(width: u32, height: u32, channels: usize, pixels: &[u8], quality: u8, out: &mut Vec<u8>) -> Result<(), ImageError> {
    check_encodable("JPEG", width, height, channels, pixels, &[1, 3])?;
    jpeg::encode(width, height, channels, pixels, quality, out)
}

#[cfg(test)]
mod tests;
