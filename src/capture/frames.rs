//! Camera logic above the ioctl layer: format negotiation, side-by-side split, MJPEG/YUYV decode,
//! pairing two devices by timestamp, exposure/gain control plans. Pure functions, tested on the host.

use super::CaptureError;
use crate::board::PixelFormat;
use crate::image::MatRaster;
use icesight_frames::FrameError;
use opencv::core::Mat;
use opencv::prelude::*;

/// V4L2 FourCC of Motion JPEG.
pub const FOURCC_MJPG: [u8; 4] = *b"MJPG";
/// V4L2 FourCC of YUYV 4:2:2.
pub const FOURCC_YUYV: [u8; 4] = *b"YUYV";

/// V4L2 `V4L2_CID_EXPOSURE_AUTO` (menu): 1 manual, 3 aperture priority (auto).
pub const CID_EXPOSURE_AUTO: u32 = 0x009a_0901;
/// V4L2 `V4L2_CID_EXPOSURE_ABSOLUTE`, in units of 100 µs.
pub const CID_EXPOSURE_ABSOLUTE: u32 = 0x009a_0902;
/// V4L2 `V4L2_CID_AUTOGAIN` (boolean).
pub const CID_AUTOGAIN: u32 = 0x0098_0912;
/// V4L2 `V4L2_CID_GAIN`, in the driver's units.
pub const CID_GAIN: u32 = 0x0098_0913;
/// `V4L2_EXPOSURE_MANUAL`.
pub const EXPOSURE_MANUAL: i64 = 1;
/// `V4L2_EXPOSURE_APERTURE_PRIORITY`: the auto mode UVC cameras offer.
pub const EXPOSURE_APERTURE_PRIORITY: i64 = 3;

/// FourCC of a board pixel format.
pub fn fourcc_of(p: PixelFormat) -> [u8; 4] {
    match p {
        PixelFormat::Mjpeg => FOURCC_MJPG,
        PixelFormat::Yuyv => FOURCC_YUYV,
    }
}

/// A frame size a device offers for one format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SizeOffer {
    /// Exactly this size (px).
    Discrete {
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
    },
    /// Any size in a range with a step (px).
    Stepwise {
        /// Smallest width (px).
        min_width: u32,
        /// Largest width (px).
        max_width: u32,
        /// Width step (px).
        step_width: u32,
        /// Smallest height (px).
        min_height: u32,
        /// Largest height (px).
        max_height: u32,
        /// Height step (px).
        step_height: u32,
    },
}

impl SizeOffer {
    /// True when `width`×`height` is one of the sizes offered.
    pub fn allows(&self, width: u32, height: u32) -> bool {
        let fits = |v: u32, lo: u32, hi: u32, step: u32| v >= lo && v <= hi && (v - lo) % step.max(1) == 0;
        match *self {
            SizeOffer::Discrete { width: w, height: h } => (w, h) == (width, height),
            SizeOffer::Stepwise { min_width, max_width, step_width, min_height, max_height, step_height } => {
                fits(width, min_width, max_width, step_width) && fits(height, min_height, max_height, step_height)
            }
        }
    }
}

/// One pixel format a device offers, with its sizes (from `VIDIOC_ENUM_FMT` / `ENUM_FRAMESIZES`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FormatOffer {
    /// FourCC.
    pub fourcc: [u8; 4],
    /// Sizes offered for it.
    pub sizes: Vec<SizeOffer>,
}

/// The format chosen for a device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Negotiated {
    /// The format to request.
    pub pixel_format: PixelFormat,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// True when the board's format is not offered at this size and the other one is used.
    pub fallback: bool,
}

/// Picks the format: the board's at the board's size, else the other decodable format at that
/// size (the calibration fixes the size, so the size never changes). Errors list what is offered.
pub fn negotiate(offers: &[FormatOffer], want: PixelFormat, width: u32, height: u32) -> Result<Negotiated, CaptureError> {
    let other = match want {
        PixelFormat::Mjpeg => PixelFormat::Yuyv,
        PixelFormat::Yuyv => PixelFormat::Mjpeg,
    };
    for (pf, fallback) in [(want, false), (other, true)] {
        let fcc = fourcc_of(pf);
        if offers.iter().any(|o| o.fourcc == fcc && o.sizes.iter().any(|s| s.allows(width, height))) {
            return Ok(Negotiated { pixel_format: pf, width, height, fallback });
        }
    }
    let listed: Vec<String> = offers.iter().map(|o| String::from_utf8_lossy(&o.fourcc).into_owned()).collect();
    Err(CaptureError::Config(format!("no MJPG or YUYV format at {width}x{height} px (device offers: {})", listed.join(", "))))
}

/// Checks what the driver applied after `VIDIOC_S_FMT` against what was asked.
pub fn check_applied(asked: &Negotiated, fourcc: [u8; 4], width: u32, height: u32) -> Result<(), CaptureError> {
    if fourcc != fourcc_of(asked.pixel_format) {
        return Err(CaptureError::Config(format!("driver set format {} instead of {}", String::from_utf8_lossy(&fourcc), String::from_utf8_lossy(&fourcc_of(asked.pixel_format)))));
    }
    if (width, height) != (asked.width, asked.height) {
        return Err(CaptureError::WrongSize { width: width as i32, height: height as i32, expected_width: asked.width as i32, expected_height: asked.height as i32 });
    }
    Ok(())
}

/// A control the device offers: id and integer range (from `VIDIOC_QUERYCTRL`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControlOffer {
    /// Control id.
    pub id: u32,
    /// Smallest value.
    pub minimum: i64,
    /// Largest value.
    pub maximum: i64,
}

/// The control writes for the board's exposure and gain, clamped to what the device offers, and
/// one note per request the device cannot honour (logged, not an error: the camera still works).
pub fn plan_controls(offered: &[ControlOffer], exposure_us: Option<u32>, gain: Option<i32>) -> (Vec<(u32, i64)>, Vec<String>) {
    let find = |id: u32| offered.iter().find(|c| c.id == id);
    let (mut writes, mut notes) = (Vec::new(), Vec::new());
    match (exposure_us, find(CID_EXPOSURE_ABSOLUTE)) {
        (Some(us), Some(c)) => {
            if find(CID_EXPOSURE_AUTO).is_some() {
                writes.push((CID_EXPOSURE_AUTO, EXPOSURE_MANUAL));
            }
            // V4L2 exposure_absolute is in 100 µs units.
            let v = (i64::from(us) + 50) / 100;
            let clamped = v.clamp(c.minimum, c.maximum);
            if clamped != v {
                notes.push(format!("exposure {us} µs clamped to {} µs", clamped * 100));
            }
            writes.push((CID_EXPOSURE_ABSOLUTE, clamped));
        }
        (Some(us), None) => notes.push(format!("exposure {us} µs requested but the device has no exposure control")),
        (None, _) => {
            if find(CID_EXPOSURE_AUTO).is_some() {
                writes.push((CID_EXPOSURE_AUTO, EXPOSURE_APERTURE_PRIORITY));
            }
        }
    }
    match (gain, find(CID_GAIN)) {
        (Some(g), Some(c)) => {
            if find(CID_AUTOGAIN).is_some() {
                writes.push((CID_AUTOGAIN, 0));
            }
            let clamped = i64::from(g).clamp(c.minimum, c.maximum);
            if clamped != i64::from(g) {
                notes.push(format!("gain {g} clamped to {clamped}"));
            }
            writes.push((CID_GAIN, clamped));
        }
        (Some(g), None) => notes.push(format!("gain {g} requested but the device has no gain control")),
        (None, _) => {
            if find(CID_AUTOGAIN).is_some() {
                writes.push((CID_AUTOGAIN, 1));
            }
        }
    }
    (writes, notes)
}

pub use icesight_frames::jpeg_size;

/// A camera-frame error from `icesight-frames` as this stream's.
fn frame_error(e: FrameError, source_name: &str) -> CaptureError {
    let px = |v: u32| i32::try_from(v).unwrap_or(i32::MAX);
    match e {
        FrameError::Corrupt(message) => CaptureError::Corrupt { source_name: source_name.to_string(), message },
        FrameError::WrongSize { width, height, expected_width, expected_height } => CaptureError::WrongSize { width: px(width), height: px(height), expected_width: px(expected_width), expected_height: px(expected_height) },
    }
}

/// Decodes one MJPEG frame into `out` (8-bit BGR, reused) without copying the bytes
/// ([`icesight_frames::decode_mjpeg`]).
///
/// The header is parsed first, so that a frame of another size is a `WrongSize` error before
/// anything is decoded; a frame the decoder rejects leaves `out` empty, never holding the
/// previous frame. Damage inside the entropy-coded data decodes with artefacts, as with any JPEG
/// decoder.
pub fn decode_mjpeg(bytes: &[u8], width: u32, height: u32, out: &mut Mat, source_name: &str) -> Result<(), CaptureError> {
    icesight_frames::decode_mjpeg(bytes, width, height, &mut MatRaster(out)).map_err(|e| frame_error(e, source_name))
}

/// Converts one YUYV frame (`stride` bytes per row, 0: packed) into `out` (8-bit BGR, reused),
/// reading the buffer in place; the same pixels as OpenCV's `COLOR_YUV2BGR_YUYV`
/// ([`icesight_frames::decode_yuyv`]).
pub fn decode_yuyv(bytes: &[u8], width: u32, height: u32, stride: u32, out: &mut Mat, source_name: &str) -> Result<(), CaptureError> {
    icesight_frames::decode_yuyv(bytes, width, height, stride, &mut MatRaster(out)).map_err(|e| frame_error(e, source_name))
}

/// Errors unless `m` is `width`×`height`.
pub fn check_size(m: &Mat, width: u32, height: u32) -> Result<(), CaptureError> {
    if m.cols() != width as i32 || m.rows() != height as i32 {
        return Err(CaptureError::WrongSize { width: m.cols(), height: m.rows(), expected_width: width as i32, expected_height: height as i32 });
    }
    Ok(())
}

/// Splits an 8-bit side-by-side frame into its left and right halves (copies into reused,
/// continuous buffers; [`icesight_frames::split_side_by_side`]).
pub fn split_side_by_side(frame: &Mat, left: &mut Mat, right: &mut Mat) -> Result<(), CaptureError> {
    let (w, h) = (u32::try_from(frame.cols()).unwrap_or(0), u32::try_from(frame.rows()).unwrap_or(0));
    let sides = |e| frame_error(e, "side-by-side");
    if frame.empty() {
        return icesight_frames::split_side_by_side(&[], w, h, 1, &mut MatRaster(left), &mut MatRaster(right)).map_err(sides);
    }
    if frame.depth() != opencv::core::CV_8U || frame.dims() != 2 {
        return Err(CaptureError::Corrupt { source_name: "side-by-side".into(), message: format!("frame type {} is not 8-bit 2-D", frame.typ()) });
    }
    let copy;
    let bytes = if frame.is_continuous() {
        frame.data_bytes()?
    } else {
        copy = frame.try_clone()?;
        copy.data_bytes()?
    };
    icesight_frames::split_side_by_side(bytes, w, h, frame.channels() as usize, &mut MatRaster(left), &mut MatRaster(right)).map_err(sides)
}

/// What to do with the latest left and right frames of two free-running devices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairAction {
    /// The two frames are one instant: use them.
    Pair,
    /// The left frame is older than the tolerance allows: read another left frame.
    NextLeft,
    /// The right frame is older: read another right frame.
    NextRight,
}

/// Pairing rule for two devices by capture timestamp (µs, same clock): within `tolerance_us`
/// they pair, otherwise the older one is replaced.
pub fn pair_action(t_left_us: i64, t_right_us: i64, tolerance_us: i64) -> PairAction {
    let skew = t_left_us - t_right_us;
    if skew.abs() <= tolerance_us {
        PairAction::Pair
    } else if skew < 0 {
        PairAction::NextLeft
    } else {
        PairAction::NextRight
    }
}

/// Most frames read from either device while looking for a pair before giving up: a few frame
/// periods; two devices at the same rate pair within one or two reads.
pub const MAX_PAIRING_READS: usize = 6;

/// Pairs two timestamped streams: `next_left`/`next_right` read one more frame and return its
/// timestamp (µs). Returns the skew (µs) of the pair found, or `Unpaired` after
/// [`MAX_PAIRING_READS`] reads.
pub fn pair_streams(mut t_left: i64, mut t_right: i64, tolerance_us: i64, mut next_left: impl FnMut() -> Result<i64, CaptureError>, mut next_right: impl FnMut() -> Result<i64, CaptureError>) -> Result<i64, CaptureError> {
    for _ in 0..MAX_PAIRING_READS {
        match pair_action(t_left, t_right, tolerance_us) {
            PairAction::Pair => return Ok(t_left - t_right),
            PairAction::NextLeft => t_left = next_left()?,
            PairAction::NextRight => t_right = next_right()?,
        }
    }
    match pair_action(t_left, t_right, tolerance_us) {
        PairAction::Pair => Ok(t_left - t_right),
        _ => Err(CaptureError::Unpaired { skew_ms: (t_left - t_right).unsigned_abs() / 1000, tolerance_ms: tolerance_us.unsigned_abs() / 1000 }),
    }
}
