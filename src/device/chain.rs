//! One measurement from an input pair: rectify → key-point pipeline → measurement, as the loop,
//! `icesight measure --method` and `icesight bench` run it. The frame is remapped once, by the
//! chain, and both the pipeline (the `icesight` method; a method that matches raw images, the
//! paper's homography, gets the raw pair) and the measurement work on that.
//!
//! With two [`Lanes`] the work runs side by side: the left and right remaps, then the
//! measurement's image-only part (locate, edges, texture: [`trace_rectified`]) on the worker
//! while the pipeline runs here; only the cylinder fit ([`finish_rectified`]) waits for the
//! pipeline's matches. The results are those of one lane, bit for bit.
//!
//! The pipeline's kept matches enter the cylinder fit as extra surface points (only those inside
//! the conductor's strip count); the measurement's dense correlation along the strip supplies the
//! rest, so a pipeline that finds nothing degrades the point count, not the number.

use super::lanes::Lanes;
use crate::measure::{finish_rectified, trace_rectified, Details, MeasureConfig, Measurement, Reason, Workspace};
use crate::pipeline::{Geometry, MatchResult, Method, Pipeline, PipelineConfig, PipelineError, Timings};
use crate::stereo::Rectifier;
use opencv::core::Mat;
use std::time::Instant;

/// Stage times of one [`Chain::run`] (ms). With two lanes the stages overlap: `total_ms` is the
/// wall time, less than the sum.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ChainTimings {
    /// The pipeline's stages.
    pub pipeline: Timings,
    /// The remap of both images (wall time).
    pub rectify_ms: f64,
    /// The measurement (its trace and its fit).
    pub measure_ms: f64,
    /// Everything.
    pub total_ms: f64,
}

/// The pipeline and the measurement with every buffer they need, reused from pair to pair.
pub struct Chain {
    pipeline: Option<Pipeline>,
    rectifies: bool,
    lanes: Lanes,
    result: MatchResult,
    kept: Vec<[f64; 4]>,
    rect: [Mat; 2],
    grey: [Mat; 2],
    measure: Workspace,
    details: Details,
    timings: ChainTimings,
}

impl Chain {
    /// A chain running `pipeline` (`None`: the measurement alone, on its own correlation), on
    /// one lane. Without a `method` label the pipeline is taken to be an epipolar one (a board's
    /// `[pipeline]`, derived from the `icesight` preset) and runs on the rectified pair.
    pub fn new(pipeline: Option<PipelineConfig>, method: Option<Method>) -> Result<Chain, PipelineError> {
        let pipeline = match pipeline {
            Some(cfg) => {
                let p = Pipeline::new(cfg)?;
                Some(match method {
                    Some(m) => p.with_method(m),
                    None => p,
                })
            }
            None => None,
        };
        // Only the epipolar method matches on rectified images; the others fit their model to the
        // raw pair, as the paper does.
        let rectifies = pipeline.is_some() && method.map_or(true, Method::rectifies);
        Ok(Chain { pipeline, rectifies, lanes: Lanes::new(1), result: MatchResult::default(), kept: Vec::new(), rect: Default::default(), grey: Default::default(), measure: Workspace::default(), details: Details::default(), timings: ChainTimings::default() })
    }

    /// A chain for a named method's preset.
    pub fn for_method(method: Method) -> Result<Chain, PipelineError> {
        Chain::new(Some(PipelineConfig::preset(method)), Some(method))
    }

    /// The same chain on `n` lanes (2: a worker thread is started and kept; 1: none).
    pub fn with_lanes(mut self, n: usize) -> Chain {
        self.lanes = Lanes::new(n);
        self
    }

    /// Lanes the chain runs on.
    pub fn lanes(&self) -> usize {
        self.lanes.count()
    }

    /// Measures one input pair (the size `rect` was built for). Never fails: a pipeline error
    /// leaves the measurement to its own correlation, a remap error is "calibration mismatch".
    pub fn run(&mut self, rect: &Rectifier, left: &Mat, right: &Mat, cfg: &MeasureConfig) -> Measurement {
        let t0 = Instant::now();
        self.timings = ChainTimings::default();
        self.kept.clear();
        self.result.clear();
        let lanes = &self.lanes;
        let grey = self.pipeline.as_ref().map_or(true, |p| !self.rectifies || p.config().preprocess.wants_grey());
        let [rl, rr] = &mut self.rect;
        let [gl, gr] = &mut self.grey;
        let mut left_done = Ok(());
        let right_done = lanes.join(|| left_done = rectify_eye(rect, true, left, grey, gl, rl), || rectify_eye(rect, false, right, grey, gr, rr));
        self.timings.rectify_ms = crate::pipeline::ms_since(t0);
        if let Err(e) = left_done.and(right_done) {
            tracing::warn!("rectification: {e}");
            self.details.clear();
            self.timings.total_ms = crate::pipeline::ms_since(t0);
            return Measurement::invalid(Reason::CalibrationMismatch);
        }
        let (rl, rr) = (&self.rect[0], &self.rect[1]);
        let (ws, details, result) = (&mut self.measure, &mut self.details, &mut self.result);
        let mut trace_ms = 0.0;
        let pipeline_ran = lanes.join(
            || {
                let t = Instant::now();
                trace_rectified(ws, rect, rl, rr, cfg, details);
                trace_ms = crate::pipeline::ms_since(t);
            },
            || {
                let p = self.pipeline.as_mut()?;
                let ran = if self.rectifies { p.run_rectified_into(rl, rr, &Geometry::Calibrated(rect), result) } else { p.run_into(left, right, &Geometry::Raw, result) };
                ran.map_err(|e| tracing::warn!("pipeline: {e}")).ok()
            },
        );
        if let (Some(()), Some(p)) = (pipeline_ran, self.pipeline.as_ref()) {
            if self.rectifies {
                p.kept_rectified(&mut self.kept);
            } else {
                self.kept.extend(self.result.kept().map(|m| {
                    let (xl, yl) = rect.left_to_rectified(m[0], m[1]);
                    let (xr, yr) = rect.right_to_rectified(m[2], m[3]);
                    [xl, yl, xr, yr]
                }));
            }
        }
        self.timings.pipeline = self.result.timings;
        let t = Instant::now();
        let m = finish_rectified(&mut self.measure, rect, &self.kept, cfg, &mut self.details);
        self.timings.measure_ms = trace_ms + crate::pipeline::ms_since(t);
        self.timings.total_ms = crate::pipeline::ms_since(t0);
        m
    }

    /// The rectified pair the last measurement used (grey unless the pipeline works in colour
    /// on it).
    pub fn rectified(&self) -> (&Mat, &Mat) {
        (&self.rect[0], &self.rect[1])
    }

    /// What the last measurement found (bands, edges, texture, fit).
    pub fn details(&self) -> &Details {
        &self.details
    }

    /// The pipeline's answer for the last pair (empty without a pipeline).
    pub fn matches(&self) -> &MatchResult {
        &self.result
    }

    /// The pipeline's kept matches in rectified pixels, as the measurement received them.
    pub fn kept_rectified(&self) -> &[[f64; 4]] {
        &self.kept
    }

    /// Stage times of the last pair.
    pub fn timings(&self) -> &ChainTimings {
        &self.timings
    }
}

/// Rectifies one eye into `out`; with `grey`, a colour image is made grey first (through
/// `tmp`): the measurement and a grey pipeline need no more, and the remap then moves a third of
/// the bytes.
fn rectify_eye(rect: &Rectifier, left: bool, img: &Mat, grey: bool, tmp: &mut Mat, out: &mut Mat) -> Result<(), crate::stereo::StereoError> {
    use opencv::prelude::*;
    if grey && img.channels() > 1 {
        let code = if img.channels() == 4 { opencv::imgproc::COLOR_BGRA2GRAY } else { opencv::imgproc::COLOR_BGR2GRAY };
        opencv::imgproc::cvt_color(img, tmp, code, 0)?;
        rect.remap_eye(left, tmp, out)?;
    } else {
        rect.remap_eye(left, img, out)?;
    }
    Ok(())
}
