//! PNG, delivering the samples imgcodecs had libpng deliver for `IMREAD_COLOR` /
//! `IMREAD_GRAYSCALE`: decoding in [`rows`] (buffers kept across files) or, for interlaced files,
//! through the `png` crate's reader; encoding through the `png` crate. Palette and 1/2/4-bit grey expanded, 16 bits
//! cut to their high byte (`png_set_strip_16`), alpha dropped (never composited), colour → grey
//! with libpng's truncating weights, no gamma step.
#![forbid(unsafe_code)]

use super::{ImageError, Mode, PngCompression, Raster};
use png::{BitDepth, ColorType, Transformations};
use std::io::{Cursor, Write};

mod rows;
pub(crate) use rows::Scratch;

/// Most the decoder may hold for ancillary chunks (text, ICC profile; bytes): a file can claim
/// any chunk length, and the pixels themselves are bounded by `MAX_PIXELS` before any is read.
const CHUNK_LIMIT_BYTES: usize = 16 << 20;

fn corrupt(e: &png::DecodingError) -> ImageError {
    ImageError::Corrupt { format: "PNG", message: e.to_string() }
}

fn decoder(bytes: &[u8]) -> png::Decoder<Cursor<&[u8]>> {
    png::Decoder::new_with_limits(Cursor::new(bytes), png::Limits { bytes: CHUNK_LIMIT_BYTES })
}

/// Width and height (px) in the header.
pub(super) fn dimensions(bytes: &[u8]) -> Result<(u32, u32), ImageError> {
    let head = rows::header(bytes)?;
    Ok((head.width, head.height))
}

/// Decodes into `out` (8-bit BGR or grey as `mode` asks), reused when it fits: non-interlaced
/// files (every file a camera, the simulation or icesight writes) through [`rows`] with the
/// buffers of `scratch`, Adam7-interlaced ones through the png crate's reader. The header is
/// checked against the size limits before anything is allocated.
pub(super) fn decode(bytes: &[u8], mode: Mode, out: &mut impl Raster, scratch: &mut Scratch) -> Result<(), ImageError> {
    let head = rows::header(bytes)?;
    if head.interlaced {
        return decode_with_reader(bytes, mode, out);
    }
    rows::decode(scratch, bytes, &head, mode, out)
}

/// Decodes through the png crate's `Reader` (its own buffers, 16–17 allocations a file): for
/// Adam7-interlaced files, and as the reference [`rows`] is tested and fuzzed against.
pub(super) fn decode_with_reader(bytes: &[u8], mode: Mode, out: &mut impl Raster) -> Result<(), ImageError> {
    let head = rows::header(bytes)?;
    let mut d = decoder(bytes);
    let info = d.read_header_info().map_err(|e| corrupt(&e))?;
    let (w, h, interlaced) = (info.width, info.height, info.interlaced);
    // 16-bit colour read as grey: libpng weighs the 16-bit samples, then strips (below).
    let wide_grey = mode == Mode::Grey && info.bit_depth == BitDepth::Sixteen && matches!(info.color_type, ColorType::Rgb | ColorType::Rgba);
    d.set_transformations(if wide_grey { Transformations::EXPAND } else { Transformations::EXPAND | Transformations::STRIP_16 });
    let mut r = d.read_info().map_err(|e| corrupt(&e))?;
    let info = r.info();
    rows::check_palette(&head, info.palette.as_deref(), info.trns.as_ref().map_or(0, |t| t.len()))?;
    let colour = match r.output_color_type() {
        (c @ (ColorType::Grayscale | ColorType::GrayscaleAlpha | ColorType::Rgb | ColorType::Rgba), BitDepth::Eight) => Samples::Narrow(c),
        (c @ (ColorType::Rgb | ColorType::Rgba), BitDepth::Sixteen) if wide_grey => Samples::WideColour(c),
        (c, b) => return Err(ImageError::Corrupt { format: "PNG", message: format!("unexpected decoded samples {c:?} {b:?}") }),
    };
    let channels = mode.channels();
    let pixels = out.pixels_for(w, h, channels)?;
    let row_len = w as usize * channels;
    let short = || ImageError::Corrupt { format: "PNG", message: "fewer rows than the header says".into() };
    if interlaced {
        let size = r.output_buffer_size().ok_or_else(short)?;
        let mut all = vec![0u8; size];
        let frame = r.next_frame(&mut all).map_err(|e| corrupt(&e))?;
        for (src, dst) in all.chunks_exact(frame.line_size).zip(pixels.chunks_exact_mut(row_len)) {
            convert(src, colour, mode, dst);
        }
    } else {
        for dst in pixels.chunks_exact_mut(row_len) {
            let row = r.next_row().map_err(|e| corrupt(&e))?.ok_or_else(short)?;
            convert(row.data(), colour, mode, dst);
        }
    }
    // The rest of the stream (the end of the zlib data, IEND) as libpng's `png_read_end` checked it.
    r.finish().map_err(|e| corrupt(&e))
}

/// The decoded samples of a row.
#[derive(Debug, Clone, Copy)]
enum Samples {
    /// 8 bits each, of this colour type.
    Narrow(ColorType),
    /// 16 bits each (big-endian), RGB or RGBA, to be read as grey.
    WideColour(ColorType),
}

/// One decoded row as `mode` into `dst` (3 or 1 bytes a pixel).
fn convert(src: &[u8], samples: Samples, mode: Mode, dst: &mut [u8]) {
    let colour = match samples {
        Samples::Narrow(c) => c,
        Samples::WideColour(c) => {
            // libpng's `png_do_rgb_to_gray` on 16-bit samples without gamma: rounded, then the
            // high byte kept by `png_set_strip_16`.
            for (d, s) in dst.iter_mut().zip(src.chunks_exact(2 * c.samples())) {
                let v = |i: usize| u32::from(u16::from_be_bytes([s[2 * i], s[2 * i + 1]]));
                let grey16 = (RC * v(0) + GC * v(1) + BC * v(2) + 16384) >> 15;
                *d = (grey16 >> 8) as u8;
            }
            return;
        }
    };
    let px = src.chunks_exact(colour.samples());
    match (mode, colour) {
        (Mode::Colour, ColorType::Grayscale | ColorType::GrayscaleAlpha) => {
            for (d, s) in dst.chunks_exact_mut(3).zip(px) {
                d.fill(s[0]);
            }
        }
        (Mode::Colour, _) => {
            for (d, s) in dst.chunks_exact_mut(3).zip(px) {
                d.copy_from_slice(&[s[2], s[1], s[0]]);
            }
        }
        (Mode::Grey, ColorType::Grayscale | ColorType::GrayscaleAlpha) => {
            for (d, s) in dst.iter_mut().zip(px) {
                *d = s[0];
            }
        }
        (Mode::Grey, _) => {
            for (d, s) in dst.iter_mut().zip(px) {
                *d = grey_like_libpng(s[0], s[1], s[2]);
            }
        }
    }
}

/// libpng's grey weights of R, G and B (of 32768) for `png_set_rgb_to_gray(.., 0.299, 0.587)`,
/// as imgcodecs asks: 0.299 and 0.587 of 32768 truncated, blue the rest.
const RC: u32 = 9797;
const GC: u32 = 19234;
const BC: u32 = 32768 - RC - GC;

/// Grey from 8-bit RGB as libpng computes it without gamma: truncated; a grey pixel stays
/// exactly itself.
fn grey_like_libpng(r: u8, g: u8, b: u8) -> u8 {
    if r == g && r == b {
        return r;
    }
    ((RC * u32::from(r) + GC * u32::from(g) + BC * u32::from(b)) >> 15) as u8
}

/// Encodes packed 8-bit grey, BGR or BGRA `pixels` (checked by the caller) into `out` (cleared
/// first; its capacity is reused).
pub(super) fn encode(w: u32, h: u32, channels: usize, pixels: &[u8], compression: PngCompression, out: &mut Vec<u8>) -> Result<(), ImageError> {
    let bad = |m: String| ImageError::Encode { format: "PNG", message: m };
    out.clear();
    let r = write(out, w, h, channels, compression, pixels).map_err(|e| bad(e.to_string()));
    if r.is_err() {
        out.clear();
    }
    r
}

fn write(out: &mut Vec<u8>, w: u32, h: u32, channels: usize, compression: PngCompression, pixels: &[u8]) -> Result<(), png::EncodingError> {
    let mut enc = png::Encoder::new(&mut *out, w, h);
    enc.set_color(match channels {
        1 => ColorType::Grayscale,
        3 => ColorType::Rgb,
        _ => ColorType::Rgba,
    });
    enc.set_depth(BitDepth::Eight);
    enc.set_compression(match compression {
        PngCompression::Fast => png::Compression::Fast,
        PngCompression::Small => png::Compression::Balanced,
    });
    let mut writer = enc.write_header()?;
    if channels == 1 {
        return writer.write_image_data(pixels);
    }
    // BGR(A) rows turned into RGB(A) one at a time.
    let row_len = w as usize * channels;
    let mut stream = writer.stream_writer()?;
    let mut row = vec![0u8; row_len];
    for src in pixels.chunks_exact(row_len) {
        for (d, s) in row.chunks_exact_mut(channels).zip(src.chunks_exact(channels)) {
            d[..3].copy_from_slice(&[s[2], s[1], s[0]]);
            if channels == 4 {
                d[3] = s[3];
            }
        }
        stream.write_all(&row)?;
    }
    stream.finish()
}
