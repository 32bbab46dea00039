//! Image decoding plus the pipeline and the measurement on arbitrary small images.
//!
//! Input: `[flags][n: u16 LE][n bytes: left image file][rest: right image file]` (a right image
//! that does not decode is replaced by the left one). Flags: bits 0..2 the decode mode (colour,
//! grey, colour, grey), bits 2..5 the pipeline method, bit 5 calibrated (rectify first) or raw
//! geometry. `icesight::image` decodes; images whose header claims more than 512×512 are skipped
//! (`image::dimensions` first): the device decodes only its own camera's frames, the cap keeps one
//! input fast, and the decoder's own size limit is tested in the library.
//! The pair then goes through `Pipeline::run` and, resized to the rig's 160×120, through
//! `measure_rectified`. Checks: no panic, no hang (`-timeout`), no unbounded memory (`-rss_limit_mb`);
//! an invalid measurement carries NaN numbers, a valid one finite numbers.
#![no_main]

use std::cell::RefCell;

use icesight::calib::StereoCalib;
use icesight::measure::{measure_rectified, Details, MeasureConfig, Quality, Workspace};
use icesight::pipeline::{Geometry, Method, Pipeline, PipelineError, Rectify};
use icesight::stereo::camera::Camera;
use icesight::stereo::Rectifier;
use libfuzzer_sys::fuzz_target;
use icesight::image::{self, Mode};
use opencv::core::{Mat, Size};
use opencv::prelude::*;

const W: u32 = 160;
const H: u32 = 120;

struct State {
    rect: Rectifier,
    pipelines: Vec<Pipeline>,
    ws: Workspace,
    details: Details,
    cfg: MeasureConfig,
}

/// A 160×120 horizontal rig, 10 cm baseline, ideal cameras.
fn state() -> State {
    let cam = Camera::ideal(150.0, 79.5, 59.5);
    let calib = StereoCalib {
        width: W,
        height: H,
        left: cam,
        right: cam,
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [-0.1, 0.0, 0.0],
        rect: None,
    };
    let rect = Rectifier::new(&calib, W, H).expect("ideal rig rectifies");
    let pipelines = Method::ALL.iter().map(|&m| Pipeline::for_method(m).expect("preset")).collect();
    let cfg = MeasureConfig { min_stations: 5, min_points: 5, ..MeasureConfig::default() };
    State { rect, pipelines, ws: Workspace::default(), details: Details::default(), cfg }
}

/// The rig as the pipeline's rectification (an adapter of our own, so that this target does not
/// depend on which impls the library has).
struct Rig<'a>(&'a Rectifier);

impl Rectify for Rig<'_> {
    fn remap_pair(&self, left: &Mat, right: &Mat, out_left: &mut Mat, out_right: &mut Mat) -> Result<(), PipelineError> {
        self.0.remap_pair(left, right, out_left, out_right).map_err(|e| PipelineError::Rectify(e.to_string()))
    }
    fn left_to_input(&self, x: f64, y: f64) -> (f64, f64) {
        self.0.left_to_input(x, y)
    }
    fn right_to_input(&self, x: f64, y: f64) -> (f64, f64) {
        self.0.right_to_input(x, y)
    }
    fn disparity_range_px(&self, min_depth_m: f64, max_depth_m: f64) -> (f64, f64) {
        self.0.disparity_range_px(min_depth_m, max_depth_m)
    }
    fn is_vertical(&self) -> bool {
        self.0.is_vertical()
    }
}

thread_local! {
    static STATE: RefCell<Option<State>> = const { RefCell::new(None) };
}

fn decode(bytes: &[u8], mode: Mode) -> Option<Mat> {
    let (w, h) = image::dimensions(bytes).ok()?;
    if w > 512 || h > 512 {
        return None;
    }
    let mut m = Mat::default();
    image::decode(bytes, mode, &mut m).ok()?;
    assert!(!m.empty(), "a decode that succeeds gives pixels");
    Some(m)
}

fn to_rig(m: &Mat) -> Mat {
    if m.cols() == W as i32 && m.rows() == H as i32 {
        return m.clone();
    }
    let mut out = Mat::default();
    match opencv::imgproc::resize(m, &mut out, Size::new(W as i32, H as i32), 0.0, 0.0, opencv::imgproc::INTER_AREA) {
        Ok(()) => out,
        Err(_) => m.clone(),
    }
}

fuzz_target!(
    init: {
        let _ = opencv::core::set_num_threads(1);
    },
    |data: &[u8]| {
    if data.len() < 3 {
        return;
    }
    let flags = data[0];
    let n = usize::from(u16::from_le_bytes([data[1], data[2]])).min(data.len() - 3);
    let (left_bytes, right_bytes) = data[3..].split_at(n);
    let mode = [Mode::Colour, Mode::Grey][usize::from(flags & 1)];
    let Some(left) = decode(left_bytes, mode) else { return };
    assert!(left.cols() <= 512 && left.rows() <= 512, "decoded past the cap: {}x{}", left.cols(), left.rows());
    let right = decode(right_bytes, mode).unwrap_or_else(|| left.clone());
    STATE.with(|s| {
        let mut s = s.borrow_mut();
        let st = s.get_or_insert_with(state);
        let method = usize::from((flags >> 2) & 7) % st.pipelines.len();
        let calibrated = flags & 0x20 != 0;
        let (l, r) = (to_rig(&left), to_rig(&right));
        {
            let State { rect, pipelines, .. } = &mut *st;
            let _ = if calibrated {
                pipelines[method].run(&l, &r, &Geometry::Calibrated(&Rig(rect)))
            } else {
                pipelines[method].run(&left, &right, &Geometry::Raw)
            };
        }
        let State { rect, ws, details, cfg, .. } = &mut *st;
        let m = measure_rectified(ws, rect, &l, &r, &[], cfg, details);
        if m.quality == Quality::Invalid {
            assert!(m.diameter_mm.is_nan(), "invalid measurement with a number: {m:?}");
        } else {
            assert!(m.diameter_mm.is_finite() && m.distance_m.is_finite(), "valid measurement without numbers: {m:?}");
        }
    });
});
