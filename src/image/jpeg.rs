//! JPEG through TurboJPEG (libjpeg-turbo's `tj*` API, the library imgcodecs decodes with):
//! accurate integer DCT and fancy upsampling, libjpeg's defaults, so the pixels are the same.

use super::{check_encodable, check_size, prepare, ImageError, Mode};
use opencv::core::{Mat, CV_8UC1, CV_8UC3};
use opencv::prelude::*;
use std::ffi::{c_char, c_int, c_ulong, c_void, CStr};

type TjHandle = *mut c_void;

const TJPF_BGR: c_int = 1;
const TJPF_GRAY: c_int = 6;
const TJSAMP_420: c_int = 2;
const TJSAMP_GRAY: c_int = 3;
const TJCS_CMYK: c_int = 3;
const TJCS_YCCK: c_int = 4;
const TJFLAG_NOREALLOC: c_int = 1024;
const TJERR_WARNING: c_int = 0;

#[link(name = "turbojpeg")]
extern "C" {
    fn tjInitDecompress() -> TjHandle;
    fn tjInitCompress() -> TjHandle;
    fn tjDestroy(handle: TjHandle) -> c_int;
    fn tjDecompressHeader3(handle: TjHandle, jpeg: *const u8, size: c_ulong, width: *mut c_int, height: *mut c_int, subsamp: *mut c_int, colorspace: *mut c_int) -> c_int;
    fn tjDecompress2(handle: TjHandle, jpeg: *const u8, size: c_ulong, dst: *mut u8, width: c_int, pitch: c_int, height: c_int, pixel_format: c_int, flags: c_int) -> c_int;
    fn tjCompress2(handle: TjHandle, src: *const u8, width: c_int, pitch: c_int, height: c_int, pixel_format: c_int, jpeg: *mut *mut u8, size: *mut c_ulong, subsamp: c_int, quality: c_int, flags: c_int) -> c_int;
    fn tjBufSize(width: c_int, height: c_int, subsamp: c_int) -> c_ulong;
    fn tjGetErrorStr2(handle: TjHandle) -> *mut c_char;
    fn tjGetErrorCode(handle: TjHandle) -> c_int;
}

/// A TurboJPEG instance, destroyed when dropped.
struct Handle(TjHandle);

impl Handle {
    fn new(compress: bool) -> Result<Handle, ImageError> {
        // SAFETY: plain constructors without arguments; NULL is checked below.
        let h = unsafe {
            if compress {
                tjInitCompress()
            } else {
                tjInitDecompress()
            }
        };
        if h.is_null() {
            return Err(ImageError::Corrupt { format: "JPEG", message: "TurboJPEG could not start (out of memory?)".into() });
        }
        Ok(Handle(h))
    }

    /// The library's message for the last call on this instance.
    fn message(&self) -> String {
        // SAFETY: `self.0` is a live instance; the string it returns is NUL-terminated and lives
        // in the instance (or is static), and is copied out before the instance can change.
        let p = unsafe { tjGetErrorStr2(self.0) };
        if p.is_null() {
            return "unknown TurboJPEG error".into();
        }
        // SAFETY: see above.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }

    /// Width, height (px) and colour space of the JPEG in `bytes`.
    fn header(&self, bytes: &[u8]) -> Result<(u32, u32, c_int), ImageError> {
        let (mut w, mut h, mut subsamp, mut cs) = (0, 0, 0, 0);
        let len = c_ulong::try_from(bytes.len()).map_err(|_| ImageError::UnknownFormat { len: bytes.len() })?;
        // SAFETY: the instance is live; TurboJPEG reads at most `len` bytes from `bytes` and
        // writes the four integers.
        let r = unsafe { tjDecompressHeader3(self.0, bytes.as_ptr(), len, &mut w, &mut h, &mut subsamp, &mut cs) };
        if r != 0 {
            return Err(ImageError::Corrupt { format: "JPEG", message: self.message() });
        }
        check_size(u64::try_from(w).unwrap_or(0), u64::try_from(h).unwrap_or(0))?;
        Ok((w as u32, h as u32, cs))
    }
}

impl Drop for Handle {
    fn drop(&mut self) {
        // SAFETY: `self.0` came from tjInit* and is destroyed once, here.
        unsafe { tjDestroy(self.0) };
    }
}

/// Width and height (px) in the header.
pub(super) fn dimensions(bytes: &[u8]) -> Result<(u32, u32), ImageError> {
    let (w, h, _) = Handle::new(false)?.header(bytes)?;
    Ok((w, h))
}

/// Decodes into `out` (8-bit BGR or grey), reused when it fits. Damage inside the entropy-coded
/// data is a libjpeg warning: the image decodes with artefacts, as it did through imgcodecs.
pub(super) fn decode(bytes: &[u8], mode: Mode, out: &mut Mat) -> Result<(), ImageError> {
    let tj = Handle::new(false)?;
    let (w, h, cs) = tj.header(bytes)?;
    if cs == TJCS_CMYK || cs == TJCS_YCCK {
        return Err(ImageError::Corrupt { format: "JPEG", message: "CMYK JPEGs are not supported".into() });
    }
    let (pf, typ) = match mode {
        Mode::Colour => (TJPF_BGR, CV_8UC3),
        Mode::Grey => (TJPF_GRAY, CV_8UC1),
    };
    let pitch = prepare(out, w, h, typ)?;
    let pitch = c_int::try_from(pitch).map_err(|_| ImageError::BadSize { width: w.into(), height: h.into() })?;
    // `header` accepted the length already.
    let len = bytes.len() as c_ulong;
    let run = |out: &mut Mat| {
        // SAFETY: `out` is `h` rows `pitch` bytes apart of `w` pixels of `pf`'s size (3 or 1
        // bytes), which is exactly what TurboJPEG writes; it reads at most `len` bytes of `bytes`.
        let r = unsafe { tjDecompress2(tj.0, bytes.as_ptr(), len, out.data_mut(), w as c_int, pitch, h as c_int, pf, 0) };
        // SAFETY: the instance is live.
        (r == 0, unsafe { tjGetErrorCode(tj.0) } == TJERR_WARNING)
    };
    let (ok, warned) = run(out);
    if ok {
        return Ok(());
    }
    if !warned {
        return Err(ImageError::Corrupt { format: "JPEG", message: tj.message() });
    }
    // Warnings (damaged data): TurboJPEG also reports a fatal error that follows a warning as a
    // warning, with rows possibly unwritten. Decode once more into a zeroed buffer, so that rows
    // the decoder never reached are black, never the previous frame's.
    out.set_to(&opencv::core::Scalar::all(0.0), &opencv::core::no_array())?;
    let (ok, warned) = run(out);
    if ok || warned {
        Ok(())
    } else {
        Err(ImageError::Corrupt { format: "JPEG", message: tj.message() })
    }
}

/// Encodes an 8-bit grey or BGR `img` into `out` at `quality` (clamped to 1–100).
pub(super) fn encode(img: &Mat, quality: u8, out: &mut Vec<u8>) -> Result<(), ImageError> {
    let (w, h, pitch) = check_encodable(img, "JPEG", &[1, 3])?;
    let (pf, subsamp) = if img.typ() == CV_8UC1 { (TJPF_GRAY, TJSAMP_GRAY) } else { (TJPF_BGR, TJSAMP_420) };
    let bad = |m: String| ImageError::Encode { format: "JPEG", message: m };
    let pitch = c_int::try_from(pitch).map_err(|_| bad(format!("row stride {pitch} bytes")))?;
    let tj = Handle::new(true)?;
    // SAFETY: a pure function of its arguments.
    let bound = unsafe { tjBufSize(w as c_int, h as c_int, subsamp) };
    let bound = usize::try_from(bound).map_err(|_| bad("size bound overflows".into()))?;
    out.clear();
    out.resize(bound, 0);
    let mut buf = out.as_mut_ptr();
    let mut size = bound as c_ulong;
    // SAFETY: `img` holds `h` rows `pitch` bytes apart of `w` pixels of `pf`; `buf` points to
    // `bound` writable bytes, TurboJPEG's own worst case for this size and subsampling, and with
    // TJFLAG_NOREALLOC it never frees or replaces that buffer.
    let r = unsafe { tjCompress2(tj.0, img.data(), w as c_int, pitch, h as c_int, pf, &mut buf, &mut size, subsamp, c_int::from(quality.clamp(1, 100)), TJFLAG_NOREALLOC) };
    if r != 0 {
        out.clear();
        return Err(bad(tj.message()));
    }
    out.truncate(usize::try_from(size).unwrap_or(0));
    Ok(())
}
