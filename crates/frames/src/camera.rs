//! What a camera's driver hands over, into a [`Raster`]: an MJPEG frame (its size checked from
//! the header before decoding), a YUYV buffer of any length, a side-by-side frame split in two.

use super::{decode, Mode, Raster};

/// What is wrong with a camera frame.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The frame cannot be decoded (not a JPEG, damaged, a buffer too short for its format).
    #[error("{0}")]
    Corrupt(String),
    /// The frame has a size other than the configured one.
    #[error("frame is {width}x{height}, expected {expected_width}x{expected_height}")]
    WrongSize {
        /// Width received (px).
        width: u32,
        /// Height received (px).
        height: u32,
        /// Expected width (px).
        expected_width: u32,
        /// Expected height (px).
        expected_height: u32,
    },
}

/// The frame size in a JPEG's header (the first SOFn segment before the scan), walking the
/// marker segments; `None` when the bytes are not a well-formed JPEG header.
pub fn jpeg_size(bytes: &[u8]) -> Option<(u32, u32)> {
    if bytes.len() < 4 || bytes[0] != 0xFF || bytes[1] != 0xD8 {
        return None;
    }
    let mut i = 2;
    while i + 4 <= bytes.len() {
        if bytes[i] != 0xFF {
            return None;
        }
        let m = bytes[i + 1];
        if m == 0xFF {
            i += 1; // fill byte
            continue;
        }
        if m == 0x01 || (0xD0..=0xD8).contains(&m) {
            i += 2; // markers without a length
            continue;
        }
        let len = usize::from(u16::from_be_bytes([bytes[i + 2], bytes[i + 3]]));
        if len < 2 {
            return None;
        }
        let is_sof = (0xC0..=0xCF).contains(&m) && !matches!(m, 0xC4 | 0xC8 | 0xCC);
        if is_sof {
            let seg = bytes.get(i + 4..i + 2 + len)?;
            if seg.len() < 5 {
                return None;
            }
            let h = u16::from_be_bytes([seg[1], seg[2]]);
            let w = u16::from_be_bytes([seg[3], seg[4]]);
            return (w > 0 && h > 0).then_some((u32::from(w), u32::from(h)));
        }
        if m == 0xDA || m == 0xD9 {
            return None; // scan or end before any frame header
        }
        i += 2 + len;
    }
    None
}

/// A [`Raster`] that remembers the size the decoder asked for.
struct Asked<'a, R> {
    inner: &'a mut R,
    size: Option<(u32, u32)>,
}

impl<R: Raster> Raster for Asked<'_, R> {
    fn pixels_for(&mut self, width: u32, height: u32, channels: usize) -> Result<&mut [u8], crate::ImageError> {
        self.size = Some((width, height));
        self.inner.pixels_for(width, height, channels)
    }
    fn release(&mut self) {
        self.inner.release();
    }
}

/// Decodes one MJPEG frame into `out` (8-bit BGR, reused) without copying the bytes.
///
/// The header is walked here first, so that a frame of another size is a `WrongSize` error
/// before anything is decoded; a frame the decoder rejects, or decodes at another size than the
/// header walk found, leaves `out` released (empty), never holding the previous frame. Damage
/// inside the entropy-coded data decodes with artefacts, as with any JPEG decoder.
pub fn decode_mjpeg(bytes: &[u8], width: u32, height: u32, out: &mut impl Raster) -> Result<(), FrameError> {
    let Some((w, h)) = jpeg_size(bytes) else {
        out.release();
        return Err(FrameError::Corrupt("not a JPEG (no frame header)".into()));
    };
    if (w, h) != (width, height) {
        out.release();
        return Err(FrameError::WrongSize { width: w, height: h, expected_width: width, expected_height: height });
    }
    let mut asked = Asked { inner: out, size: None };
    decode(bytes, Mode::Colour, &mut asked).map_err(|e| FrameError::Corrupt(e.to_string()))?;
    match asked.size {
        Some(s) if s == (width, height) => Ok(()),
        other => {
            asked.release();
            let (dw, dh) = other.unwrap_or((0, 0));
            Err(FrameError::WrongSize { width: dw, height: dh, expected_width: width, expected_height: height })
        }
    }
}

/// Converts one YUYV frame (`stride` bytes a row; 0: packed) into `out` (8-bit BGR, reused),
/// reading the driver's buffer in place. A buffer shorter than `stride` × `height`, a stride
/// below 2 bytes a pixel or odd, an odd width (YUYV pairs pixels) or a zero size is `Corrupt`,
/// and `out` is released.
///
/// Plain Rust over 16-pair blocks the compiler vectorises (`yuyv.rs`): on the shared x86 machine
/// (2 cores, loaded) a 1280×960 frame of pseudo-random bytes takes 2.1–2.2 ms (median; the
/// pair-by-pair loop before it 5.8–10 ms) against 0.65–0.8 ms for OpenCV's `cvtColor` on one
/// thread (`cargo bench --bench yuyv`): the price of reading the driver's buffer through safe
/// slices instead of OpenCV's hand-written SIMD.
pub fn decode_yuyv(bytes: &[u8], width: u32, height: u32, stride: u32, out: &mut impl Raster) -> Result<(), FrameError> {
    let row_bytes = u64::from(width) * 2;
    let stride = if stride == 0 { row_bytes } else { u64::from(stride) };
    let need = stride * u64::from(height);
    if width == 0 || height == 0 || width % 2 != 0 || stride < row_bytes || stride % 2 != 0 || (bytes.len() as u64) < need {
        out.release();
        return Err(FrameError::Corrupt(format!("YUYV frame of {} bytes, need {need} ({width}x{height}, stride {stride})", bytes.len())));
    }
    let dst = match out.pixels_for(width, height, 3) {
        Ok(d) => d,
        Err(e) => {
            out.release();
            return Err(FrameError::Corrupt(e.to_string()));
        }
    };
    // need ≤ bytes.len(): stride and row_bytes fit in usize.
    let (stride, row_bytes) = (stride as usize, row_bytes as usize);
    for (src, dst) in bytes.chunks(stride).zip(dst.chunks_exact_mut(width as usize * 3)) {
        crate::yuyv::row(&src[..row_bytes], dst);
    }
    Ok(())
}

/// Splits a packed side-by-side frame (`channels` bytes a pixel) into its left and right halves,
/// copied into `left` and `right` (reused). An odd or too small width is `WrongSize`, a buffer
/// that is not `width` × `height` × `channels` bytes `Corrupt`.
pub fn split_side_by_side(frame: &[u8], width: u32, height: u32, channels: usize, left: &mut impl Raster, right: &mut impl Raster) -> Result<(), FrameError> {
    if width < 2 || width % 2 != 0 || height < 1 {
        return Err(FrameError::WrongSize { width, height, expected_width: width + width % 2, expected_height: height.max(1) });
    }
    let row = width as usize * channels;
    if channels == 0 || frame.len() != row * height as usize {
        return Err(FrameError::Corrupt(format!("{} bytes for a {width}x{height} frame of {channels} bytes a pixel", frame.len())));
    }
    let half = width / 2;
    let fail = |e: crate::ImageError| FrameError::Corrupt(e.to_string());
    let l = match left.pixels_for(half, height, channels) {
        Ok(l) => l,
        Err(e) => {
            left.release();
            right.release();
            return Err(fail(e));
        }
    };
    let r = match right.pixels_for(half, height, channels) {
        Ok(r) => r,
        Err(e) => {
            left.release();
            return Err(fail(e));
        }
    };
    let half_row = row / 2;
    for ((src, l), r) in frame.chunks_exact(row).zip(l.chunks_exact_mut(half_row)).zip(r.chunks_exact_mut(half_row)) {
        l.copy_from_slice(&src[..half_row]);
        r.copy_from_slice(&src[half_row..]);
    }
    Ok(())
}
