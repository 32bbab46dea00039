//! PNG through libpng 1.6's simplified API (`png_image_*`): errors come back in the struct, so no
//! `setjmp` crosses into Rust; libpng allocates on the C heap only.

use super::{check_encodable, check_size, prepare, ImageError, Mode, PngCompression};
use opencv::core::{Mat, CV_16UC1, CV_16UC3, CV_8U, CV_8UC1, CV_8UC2, CV_8UC3, CV_8UC4};
use opencv::imgproc;
use opencv::prelude::*;
use std::ffi::{c_char, c_int, c_void, CStr};

const PNG_IMAGE_VERSION: u32 = 1;
const FORMAT_FLAG_ALPHA: u32 = 0x01;
const FORMAT_FLAG_COLOR: u32 = 0x02;
const FORMAT_FLAG_LINEAR: u32 = 0x04;
const FORMAT_FLAG_BGR: u32 = 0x10;
const FORMAT_GRAY: u32 = 0;
const FORMAT_GA: u32 = FORMAT_FLAG_ALPHA;
const FORMAT_BGR: u32 = FORMAT_FLAG_COLOR | FORMAT_FLAG_BGR;
const FORMAT_BGRA: u32 = FORMAT_BGR | FORMAT_FLAG_ALPHA;
const IMAGE_FLAG_FAST: u32 = 0x02;
const IMAGE_FLAG_16BIT_SRGB: u32 = 0x04;

/// `png_image` of png.h (libpng 1.6, `PNG_IMAGE_VERSION` 1).
#[repr(C)]
struct PngImage {
    opaque: *mut c_void,
    version: u32,
    width: u32,
    height: u32,
    format: u32,
    flags: u32,
    colormap_entries: u32,
    warning_or_error: u32,
    message: [c_char; 64],
}

#[link(name = "png16")]
extern "C" {
    fn png_image_begin_read_from_memory(image: *mut PngImage, memory: *const c_void, size: usize) -> c_int;
    fn png_image_finish_read(image: *mut PngImage, background: *const c_void, buffer: *mut c_void, row_stride: i32, colormap: *mut c_void) -> c_int;
    fn png_image_free(image: *mut PngImage);
    fn png_image_write_to_memory(image: *mut PngImage, memory: *mut c_void, memory_bytes: *mut usize, convert_to_8_bit: c_int, buffer: *const c_void, row_stride: i32, colormap: *const c_void) -> c_int;
}

/// A `png_image` that frees what libpng holds when dropped.
struct Image(PngImage);

impl Image {
    fn new() -> Image {
        Image(PngImage { opaque: std::ptr::null_mut(), version: PNG_IMAGE_VERSION, width: 0, height: 0, format: 0, flags: 0, colormap_entries: 0, warning_or_error: 0, message: [0; 64] })
    }

    /// libpng's message after a failed call, or `fallback` when it left none.
    fn message(&self, fallback: &str) -> String {
        // SAFETY: `message` is a plain array inside the struct; libpng writes a NUL-terminated
        // string into it, and the cast only reinterprets `c_char` as `u8` of the same size.
        let bytes: &[u8; 64] = unsafe { &*(&self.0.message as *const [c_char; 64] as *const [u8; 64]) };
        let text = CStr::from_bytes_until_nul(bytes).map(|c| c.to_string_lossy().into_owned()).unwrap_or_default();
        if text.is_empty() {
            fallback.to_string()
        } else {
            text
        }
    }

    fn corrupt(&self, fallback: &str) -> ImageError {
        ImageError::Corrupt { format: "PNG", message: self.message(fallback) }
    }

    /// Reads the header of `bytes`; the image then borrows `bytes` until it is finished or dropped.
    fn begin<'a>(bytes: &'a [u8]) -> Result<Reader<'a>, ImageError> {
        let mut img = Image::new();
        // SAFETY: `img` is initialised as png.h asks (version set, opaque NULL); libpng reads
        // at most `bytes.len()` bytes from `bytes`, which `Reader` borrows for as long as libpng
        // may read them (until `finish` or drop).
        let ok = unsafe { png_image_begin_read_from_memory(&mut img.0, bytes.as_ptr().cast(), bytes.len()) };
        if ok == 0 {
            return Err(img.corrupt("bad header"));
        }
        check_size(u64::from(img.0.width), u64::from(img.0.height))?;
        Ok(Reader { img, _bytes: std::marker::PhantomData })
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        // SAFETY: the struct was initialised by `Image::new`; png_image_free accepts a NULL or a
        // live `opaque` and sets it to NULL.
        unsafe { png_image_free(&mut self.0) };
    }
}

/// An image whose header has been read, borrowing the file's bytes.
struct Reader<'a> {
    img: Image,
    _bytes: std::marker::PhantomData<&'a [u8]>,
}

impl Reader<'_> {
    /// Decodes into `out` as `format` (`typ` the matching Mat type), reusing `out` when it fits.
    fn finish(mut self, format: u32, typ: i32, out: &mut Mat) -> Result<(), ImageError> {
        let (w, h) = (self.img.0.width, self.img.0.height);
        let stride_bytes = prepare(out, w, h, typ)?;
        let component = if format & FORMAT_FLAG_LINEAR != 0 { 2 } else { 1 };
        let stride = i32::try_from(stride_bytes / component).map_err(|_| ImageError::BadSize { width: w.into(), height: h.into() })?;
        self.img.0.format = format;
        // SAFETY: `out` is a `h`×`w` Mat of `typ` (channels and component size of `format`), with
        // `stride` components between rows, so libpng's `h` rows of `w` pixels fit in its buffer;
        // the header's bytes are still borrowed by `self`.
        let ok = unsafe { png_image_finish_read(&mut self.img.0, std::ptr::null(), out.data_mut().cast(), stride, std::ptr::null_mut()) };
        if ok == 0 {
            return Err(self.img.corrupt("decode failed"));
        }
        Ok(())
    }
}

/// Width and height (px) in the header.
pub(super) fn dimensions(bytes: &[u8]) -> Result<(u32, u32), ImageError> {
    let r = Image::begin(bytes)?;
    Ok((r.img.0.width, r.img.0.height))
}

/// Decodes as imgcodecs' `IMREAD_COLOR` / `IMREAD_GRAYSCALE` did with the same libpng: alpha
/// stripped (never composited), 16 bits cut to their high byte, colour → grey with libpng's
/// truncating 0.299/0.587 weights. The common files (8-bit grey or RGB, no alpha) go straight
/// into `out`; the rest through one temporary.
pub(super) fn decode(bytes: &[u8], mode: Mode, out: &mut Mat) -> Result<(), ImageError> {
    let mut r = Image::begin(bytes)?;
    let file = r.img.0.format;
    let (colour, alpha, wide) = (file & FORMAT_FLAG_COLOR != 0, file & FORMAT_FLAG_ALPHA != 0, file & FORMAT_FLAG_LINEAR != 0);
    if wide && !alpha {
        // 16-bit, no alpha: read the samples as they are (linear in, linear out: no gamma step)
        // and keep the high byte, as `png_set_strip_16` did.
        let mut wide16 = Mat::default();
        let (f, t) = if colour { (FORMAT_BGR | FORMAT_FLAG_LINEAR, CV_16UC3) } else { (FORMAT_GRAY | FORMAT_FLAG_LINEAR, CV_16UC1) };
        r.finish(f, t, &mut wide16)?;
        let mut narrow = Mat::default();
        // v/256 - 0.498 rounds to floor(v/256) for every 16-bit v: the high byte.
        wide16.convert_to(&mut narrow, CV_8U, 1.0 / 256.0, -0.498)?;
        return from_8bit(&narrow, colour, mode, out);
    }
    // 16-bit with alpha (rare): libpng scales to 8 bits (rounding, within one level of the high
    // byte), the samples taken as sRGB. Alpha is always requested when the file has it: asked for
    // a format without alpha, libpng would composite onto black.
    r.img.0.flags |= IMAGE_FLAG_16BIT_SRGB;
    match (mode, colour, alpha) {
        (Mode::Colour, _, false) => r.finish(FORMAT_BGR, CV_8UC3, out),
        (Mode::Grey, false, false) => r.finish(FORMAT_GRAY, CV_8UC1, out),
        (Mode::Colour, _, true) => {
            let mut bgra = Mat::default();
            r.finish(FORMAT_BGRA, CV_8UC4, &mut bgra)?;
            imgproc::cvt_color(&bgra, out, imgproc::COLOR_BGRA2BGR, 0)?;
            Ok(())
        }
        (Mode::Grey, false, true) => {
            let mut ga = Mat::default();
            r.finish(FORMAT_GA, CV_8UC2, &mut ga)?;
            opencv::core::extract_channel(&ga, out, 0)?;
            Ok(())
        }
        (Mode::Grey, true, false) => {
            let mut bgr = Mat::default();
            r.finish(FORMAT_BGR, CV_8UC3, &mut bgr)?;
            grey_like_libpng(&bgr, out)
        }
        (Mode::Grey, true, true) => {
            let (mut bgra, mut bgr) = (Mat::default(), Mat::default());
            r.finish(FORMAT_BGRA, CV_8UC4, &mut bgra)?;
            imgproc::cvt_color(&bgra, &mut bgr, imgproc::COLOR_BGRA2BGR, 0)?;
            grey_like_libpng(&bgr, out)
        }
    }
}

/// `img` (8-bit grey or BGR, continuous) as `mode` into `out`.
fn from_8bit(img: &Mat, colour: bool, mode: Mode, out: &mut Mat) -> Result<(), ImageError> {
    match (mode, colour) {
        (Mode::Colour, true) | (Mode::Grey, false) => img.copy_to(out)?,
        (Mode::Colour, false) => imgproc::cvt_color(img, out, imgproc::COLOR_GRAY2BGR, 0)?,
        (Mode::Grey, true) => grey_like_libpng(img, out)?,
    }
    Ok(())
}

/// Grey from BGR as imgcodecs had libpng do it (`png_set_rgb_to_gray(.., 0.299, 0.587)`, no
/// gamma): weights 9797/19234/3737 of 32768, truncated; a grey pixel stays exactly itself.
fn grey_like_libpng(bgr: &Mat, out: &mut Mat) -> Result<(), ImageError> {
    const RC: u32 = 9797;
    const GC: u32 = 19234;
    const BC: u32 = 32768 - RC - GC;
    let (w, h) = (bgr.cols(), bgr.rows());
    prepare(out, w as u32, h as u32, CV_8UC1)?;
    for y in 0..h {
        let src = bgr.at_row::<opencv::core::Vec3b>(y)?;
        let dst = out.at_row_mut::<u8>(y)?;
        for (d, p) in dst.iter_mut().zip(src) {
            let (b, g, r) = (u32::from(p[0]), u32::from(p[1]), u32::from(p[2]));
            *d = if r == g && r == b { p[2] } else { ((RC * r + GC * g + BC * b) >> 15) as u8 };
        }
    }
    Ok(())
}

/// Encodes an 8-bit grey, BGR or BGRA `img` into `out`.
pub(super) fn encode(img: &Mat, compression: PngCompression, out: &mut Vec<u8>) -> Result<(), ImageError> {
    let (w, h, stride) = check_encodable(img, "PNG", &[1, 3, 4])?;
    let format = match img.typ() {
        CV_8UC1 => FORMAT_GRAY,
        CV_8UC3 => FORMAT_BGR,
        _ => FORMAT_BGRA,
    };
    let stride = i32::try_from(stride).map_err(|_| ImageError::BadSize { width: w.into(), height: h.into() })?;
    // Room for the stored (filtered) rows plus zlib's and the chunks' overhead: one pass nearly
    // always; if not, libpng says how much it needs and the second pass fits.
    let raw = h as usize * (w as usize * img.channels() as usize + 1);
    let mut want = out.capacity().max(raw + raw / 512 + 4096);
    for _ in 0..2 {
        out.clear();
        out.resize(want, 0);
        let mut image = Image::new();
        image.0.width = w;
        image.0.height = h;
        image.0.format = format;
        image.0.flags = if compression == PngCompression::Fast { IMAGE_FLAG_FAST } else { 0 };
        let mut size = out.len();
        // SAFETY: `img` is an 8-bit Mat of `h` rows `stride` bytes apart holding `w` pixels of
        // `format`'s channels; `out` has `size` writable bytes, and libpng writes at most that.
        let ok = unsafe { png_image_write_to_memory(&mut image.0, out.as_mut_ptr().cast(), &mut size, 0, img.data().cast(), stride, std::ptr::null()) };
        if ok != 0 {
            out.truncate(size);
            return Ok(());
        }
        if size <= want {
            out.clear();
            return Err(ImageError::Encode { format: "PNG", message: image.message("write failed") });
        }
        want = size;
    }
    out.clear();
    Err(ImageError::Encode { format: "PNG", message: "output larger than libpng's own estimate".into() })
}
