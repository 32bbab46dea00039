//! JPEG through libjpeg-turbo's TurboJPEG API by the `turbojpeg` crate's safe bindings (the
//! library imgcodecs decodes with): accurate integer DCT and fancy upsampling, libjpeg's
//! defaults, so the pixels are the same as OpenCV's.
#![forbid(unsafe_code)]

use super::{check_size, ImageError, Mode, Raster};
use turbojpeg::{Colorspace, Compressor, Decompressor, Image, PixelFormat, Subsamp};

fn corrupt(e: &turbojpeg::Error) -> ImageError {
    ImageError::Corrupt { format: "JPEG", message: message(e) }
}

/// The library's own words (the crate's `Display` adds a "TurboJPEG error:" prefix).
fn message(e: &turbojpeg::Error) -> String {
    match e {
        turbojpeg::Error::TurboJpegError(m) => m.clone(),
        other => other.to_string(),
    }
}

/// How libjpeg's warnings (`JWRN_*` in jerror.h, unchanged for decades) begin. A warning is
/// damage the decoder worked around, writing every row (a webcam's "extraneous bytes before
/// marker 0xd9" is one); the crate reports it as a failure with the message alone, so the message
/// tells it from a fatal error, whose message replaces the warning's. Misreading one only rejects
/// a frame that could have been shown, or shows one with artefacts: never the previous frame.
const WARNINGS: [&str; 7] = [
    "Corrupt JPEG data",
    "Premature end of JPEG file",
    "Warning: unknown JFIF revision",
    "Invalid SOS parameters for sequential JPEG",
    "Inconsistent progression sequence",
    "Unknown Adobe color transform code",
    "Application transferred too many scanlines",
];

fn is_warning(e: &turbojpeg::Error) -> bool {
    matches!(e, turbojpeg::Error::TurboJpegError(m) if WARNINGS.iter().any(|w| m.starts_with(w)))
}

/// Width, height (px) and colour space of the JPEG in `bytes`, within the decoder's limits.
fn header(d: &mut Decompressor, bytes: &[u8]) -> Result<(u32, u32, Colorspace), ImageError> {
    let h = d.read_header(bytes).map_err(|e| corrupt(&e))?;
    let (w64, h64) = (u64::try_from(h.width).unwrap_or(u64::MAX), u64::try_from(h.height).unwrap_or(u64::MAX));
    check_size(w64, h64)?;
    // check_size bounds both sides by MAX_SIDE_PX, so they fit in u32.
    Ok((w64 as u32, h64 as u32, h.colorspace))
}

fn decompressor() -> Result<Decompressor, ImageError> {
    Decompressor::new().map_err(|e| corrupt(&e))
}

/// Width and height (px) in the header.
pub(super) fn dimensions(bytes: &[u8]) -> Result<(u32, u32), ImageError> {
    let (w, h, _) = header(&mut decompressor()?, bytes)?;
    Ok((w, h))
}

/// Decodes into `out` (8-bit BGR or grey), reused when it fits. TurboJPEG's instance lives on
/// the C heap: a successful decode makes no Rust allocation.
pub(super) fn decode(bytes: &[u8], mode: Mode, out: &mut impl Raster) -> Result<(), ImageError> {
    let mut d = decompressor()?;
    let (w, h, cs) = header(&mut d, bytes)?;
    if matches!(cs, Colorspace::CMYK | Colorspace::YCCK) {
        return Err(ImageError::Corrupt { format: "JPEG", message: "CMYK JPEGs are not supported".into() });
    }
    let (format, channels) = match mode {
        Mode::Colour => (PixelFormat::BGR, 3),
        Mode::Grey => (PixelFormat::GRAY, 1),
    };
    let pixels = out.pixels_for(w, h, channels)?;
    let (width, height) = (w as usize, h as usize);
    let pitch = width * channels;
    match d.decompress(bytes, Image { pixels: &mut *pixels, width, pitch, height, format }) {
        Ok(()) => Ok(()),
        Err(e) if is_warning(&e) => {
            // Damaged data, worked around. Decoded once more into zeros, so that whatever the
            // decoder did not write is black, never the previous frame's pixels.
            pixels.fill(0);
            match d.decompress(bytes, Image { pixels, width, pitch, height, format }) {
                Ok(()) => Ok(()),
                Err(e) if is_warning(&e) => Ok(()),
                Err(e) => Err(corrupt(&e)),
            }
        }
        Err(e) => Err(corrupt(&e)),
    }
}

/// Encodes packed 8-bit grey or BGR `pixels` (checked by the caller) into `out` at `quality`
/// (clamped to 1–100): baseline, 4:2:0 for colour, as imgcodecs wrote.
pub(super) fn encode(w: u32, h: u32, channels: usize, pixels: &[u8], quality: u8, out: &mut Vec<u8>) -> Result<(), ImageError> {
    let bad = |e: turbojpeg::Error| ImageError::Encode { format: "JPEG", message: message(&e) };
    let (format, subsamp) = if channels == 1 { (PixelFormat::GRAY, Subsamp::Gray) } else { (PixelFormat::BGR, Subsamp::Sub2x2) };
    let mut c = Compressor::new().map_err(bad)?;
    c.set_quality(i32::from(quality.clamp(1, 100))).map_err(bad)?;
    c.set_subsamp(subsamp).map_err(bad)?;
    let (width, height) = (w as usize, h as usize);
    // TurboJPEG's own worst case for this size and subsampling: one pass always fits.
    let bound = c.buf_len(width, height).map_err(bad)?;
    out.clear();
    out.resize(bound, 0);
    let image = Image { pixels, width, pitch: width * channels, height, format };
    match c.compress_to_slice(image, out) {
        Ok(n) => {
            out.truncate(n);
            Ok(())
        }
        Err(e) => {
            out.clear();
            Err(bad(e))
        }
    }
}
