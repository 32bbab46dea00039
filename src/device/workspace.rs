//! The loop's fixed memory: every image buffer and the rectification maps, allocated once at start
//! from the board's sizes and reused by every measurement.

use super::annotate::Canvas;
use super::DeviceError;
use crate::calib::StereoCalib;
use crate::capture::StereoPair;
use crate::stereo::Rectifier;
use opencv::core::{Mat, Scalar, CV_8UC3};
use opencv::prelude::*;
use std::path::{Path, PathBuf};

/// Most distinct calibrations the loop keeps rectification maps for (a replay folder whose pairs
/// carry their own `calib.yml`; a camera has one). Maps cost 6 bytes/px each eye, so this is
/// bounded, and built before the first measurement.
pub const MAX_CALIBRATIONS: usize = 8;

/// A calibration brought to the working size: `downscale` divides the focal lengths and moves the
/// principal point to the centre-of-pixel convention of the reduced image.
pub fn scale_calibration(c: &StereoCalib, downscale: u32) -> StereoCalib {
    let s = f64::from(downscale.max(1));
    let mut out = c.clone();
    for cam in [&mut out.left, &mut out.right] {
        cam.fx /= s;
        cam.fy /= s;
        cam.cx = (cam.cx + 0.5) / s - 0.5;
        cam.cy = (cam.cy + 0.5) / s - 0.5;
    }
    out.width = c.width / downscale.max(1);
    out.height = c.height / downscale.max(1);
    out.rect = None;
    out
}

/// The rectifiers the loop may need, built at start-up: the board's calibration and, for stored
/// pairs, each pair's own.
pub struct Calibrations {
    entries: heapless::Vec<(PathBuf, Rectifier), MAX_CALIBRATIONS>,
    /// Index of the board's calibration, when it loaded.
    default: Option<usize>,
    /// Ignore per-pair calibrations (a `--calib` override).
    fixed: bool,
    downscale: u32,
    /// The board's `[frame]`: the crop window of the working eye.
    crop: Option<crate::board::FrameConfig>,
}

impl Calibrations {
    /// Loads `default` and every path in `per_pair` (duplicates once). A calibration that fails
    /// to load is logged and left out: pairs needing it measure as "calibration invalid".
    pub fn load(default: &Path, per_pair: &[PathBuf], fixed: bool, eye_size: (u32, u32), downscale: u32) -> Calibrations {
        Calibrations::load_cropped(default, per_pair, fixed, eye_size, downscale, None)
    }

    /// As [`Calibrations::load`], every rectifier mapping only the board's crop window of the
    /// working eye (see [`crate::board::FrameConfig::crop_window`]).
    pub fn load_cropped(default: &Path, per_pair: &[PathBuf], fixed: bool, eye_size: (u32, u32), downscale: u32, crop: Option<&crate::board::FrameConfig>) -> Calibrations {
        let crop = crop.cloned();
        let mut c = Calibrations { entries: heapless::Vec::new(), default: None, fixed, downscale: downscale.max(1), crop };
        c.default = c.add(default, eye_size);
        if !fixed {
            for p in per_pair {
                c.add(p, eye_size);
            }
        }
        c
    }

    fn add(&mut self, path: &Path, eye_size: (u32, u32)) -> Option<usize> {
        if let Some(i) = self.entries.iter().position(|e| e.0 == path) {
            return Some(i);
        }
        let built = StereoCalib::load(path).map_err(|e| e.to_string()).and_then(|calib| {
            let (w, h) = if calib.width == 0 { eye_size } else { (calib.width, calib.height) };
            let ds = self.downscale;
            if w % ds != 0 || h % ds != 0 {
                return Err(format!("{w}x{h} px is not divisible by downscale {ds}"));
            }
            let window = self.window(w / ds, h / ds);
            Rectifier::with_window(&scale_calibration(&calib, ds), w / ds, h / ds, window).map_err(|e| e.to_string())
        });
        match built {
            Ok(r) => {
                if self.entries.push((path.to_path_buf(), r)).is_err() {
                    tracing::warn!(calibration = %path.display(), "more than {MAX_CALIBRATIONS} calibrations; ignored");
                    return None;
                }
                tracing::info!(calibration = %path.display(), "rectification maps built");
                Some(self.entries.len() - 1)
            }
            Err(e) => {
                tracing::error!(calibration = %path.display(), "calibration unusable: {e}");
                None
            }
        }
    }

    /// The crop window for a working eye of `ww`×`wh` px (`None`: the whole eye). A stored pair
    /// of another size than the board's camera gets the crop centred.
    fn window(&self, ww: u32, wh: u32) -> Option<(u32, u32, u32, u32)> {
        let (mut x, mut y, cw, ch) = self.crop.as_ref()?.crop_window(ww, wh);
        if x + cw > ww || y + ch > wh {
            (x, y) = ((ww - cw) / 2, (wh - ch) / 2);
        }
        ((x, y, cw, ch) != (0, 0, ww, wh)).then_some((x, y, cw, ch))
    }

    /// The rectifier for a pair carrying `pair_calib` (or the board's when `None` or fixed).
    pub fn for_pair(&self, pair_calib: Option<&Path>) -> Option<&Rectifier> {
        let idx = match pair_calib {
            Some(p) if !self.fixed => self.entries.iter().position(|e| e.0 == p),
            _ => self.default,
        };
        idx.and_then(|i| self.entries.get(i)).map(|e| &e.1)
    }

    /// Integer reduction applied before rectification.
    pub fn downscale(&self) -> u32 {
        self.downscale
    }

    /// Largest rectified (output) size among the rectifiers (px), for sizing buffers.
    pub fn max_size(&self) -> Option<(u32, u32)> {
        self.entries.iter().map(|e| e.1.size()).max_by_key(|s| u64::from(s.0) * u64::from(s.1))
    }

    /// Largest input size among the rectifiers (px, working eye after downscale).
    pub fn max_input_size(&self) -> Option<(u32, u32)> {
        self.entries.iter().map(|e| e.1.input_size()).max_by_key(|s| u64::from(s.0) * u64::from(s.1))
    }

    /// Number of rectifiers built.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when no calibration loaded.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

/// Every buffer of one measurement. Allocated once; OpenCV reuses an output `Mat` whose size and
/// type match, so after the first pair no image buffer is allocated again.
pub struct Workspace {
    /// The captured pair (the source decodes into these).
    pub pair: StereoPair,
    /// Left eye reduced by the board's downscale (unused at downscale 1).
    pub small_l: Mat,
    /// Right eye reduced.
    pub small_r: Mat,
    /// Rectify → pipeline → measure, with their buffers (the rectified crop, key points, matches,
    /// the measurement's scratch and details).
    pub chain: super::Chain,
    /// The annotated diagnostic image and its PNG bytes.
    pub canvas: Option<Canvas>,
}

fn bgr(w: u32, h: u32) -> Result<Mat, DeviceError> {
    Ok(Mat::new_rows_cols_with_default(h as i32, w as i32, CV_8UC3, Scalar::all(0.0))?)
}

impl Workspace {
    /// Buffers for eyes of `eye_size` reduced by `downscale` to `work_size` and rectified into
    /// `rect_size` (the crop window); a canvas when
    /// `diagnostics` names a folder (created here).
    pub fn new(eye_size: (u32, u32), work_size: (u32, u32), rect_size: (u32, u32), downscale: u32, diagnostics: Option<&Path>, chain: super::Chain) -> Result<Workspace, DeviceError> {
        let (ew, eh) = eye_size;
        let (ww, wh) = work_size;
        let (rw, rh) = rect_size;
        let pair = StereoPair { left: bgr(ew, eh)?, right: bgr(ew, eh)?, ..StereoPair::default() };
        let (small_l, small_r) = if downscale > 1 { (bgr(ww, wh)?, bgr(ww, wh)?) } else { (Mat::default(), Mat::default()) };
        let canvas = match diagnostics {
            Some(dir) => Some(Canvas::new(dir, rw, rh)?),
            None => None,
        };
        Ok(Workspace { pair, small_l, small_r, chain, canvas })
    }

    /// Bytes held by the image buffers (an estimate from their sizes; the maps are in the
    /// rectifiers).
    pub fn image_bytes(&self) -> usize {
        let b = |m: &Mat| m.total() * m.elem_size().unwrap_or(0);
        let (rl, rr) = self.chain.rectified();
        b(&self.pair.left) + b(&self.pair.right) + b(&self.small_l) + b(&self.small_r) + b(rl) + b(rr) + self.canvas.as_ref().map_or(0, Canvas::bytes)
    }
}
