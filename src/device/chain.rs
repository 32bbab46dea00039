//! One measurement from an input pair: rectify → key-point pipeline → measurement, as the loop,
//! `icesight measure --method` and `icesight bench` run it. The frame is remapped once: the
//! `icesight` method rectifies inside the pipeline and the measurement works on those images;
//! a method that matches raw images (the paper's homography) is followed by one remap.
//!
//! The pipeline's kept matches enter the cylinder fit as extra surface points (only those inside
//! the conductor's strip count); the measurement's dense correlation along the strip supplies the
//! rest, so a pipeline that finds nothing degrades the point count, not the number.

use crate::measure::{measure_rectified, Details, MeasureConfig, Measurement, Reason, Workspace};
use crate::pipeline::{Geometry, MatchResult, Method, Pipeline, PipelineConfig, PipelineError, Timings};
use crate::stereo::Rectifier;
use opencv::core::Mat;
use std::time::Instant;

/// Stage times of one [`Chain::run`] (ms).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ChainTimings {
    /// The pipeline's stages (its `rectify_ms` is the one remap when the pipeline rectifies).
    pub pipeline: Timings,
    /// The remap done outside the pipeline (methods on raw images, or no pipeline).
    pub rectify_ms: f64,
    /// The measurement.
    pub measure_ms: f64,
    /// Everything.
    pub total_ms: f64,
}

/// The pipeline and the measurement with every buffer they need, reused from pair to pair.
pub struct Chain {
    pipeline: Option<Pipeline>,
    rectifies: bool,
    by_pipeline: bool,
    result: MatchResult,
    kept: Vec<[f64; 4]>,
    rect: [Mat; 2],
    measure: Workspace,
    details: Details,
    timings: ChainTimings,
}

impl Chain {
    /// A chain running `pipeline` (`None`: the measurement alone, on its own correlation).
    /// Without a `method` label the pipeline is taken to be an epipolar one (a board's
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
        let rectifies = pipeline.is_some() && method.map_or(true, |m| m == Method::Icesight);
        Ok(Chain { pipeline, rectifies, by_pipeline: false, result: MatchResult::default(), kept: Vec::new(), rect: Default::default(), measure: Workspace::default(), details: Details::default(), timings: ChainTimings::default() })
    }

    /// A chain for a named method's preset.
    pub fn for_method(method: Method) -> Result<Chain, PipelineError> {
        Chain::new(Some(PipelineConfig::preset(method)), Some(method))
    }

    /// Measures one input pair (the size `rect` was built for). Never fails: a pipeline error
    /// leaves the measurement to its own correlation, a remap error is "calibration mismatch".
    pub fn run(&mut self, rect: &Rectifier, left: &Mat, right: &Mat, cfg: &MeasureConfig) -> Measurement {
        let t0 = Instant::now();
        self.timings = ChainTimings::default();
        self.kept.clear();
        self.result.clear();
        self.by_pipeline = false;
        if let Some(p) = self.pipeline.as_mut() {
            let geom = if self.rectifies { Geometry::Calibrated(rect) } else { Geometry::Raw };
            match p.run_into(left, right, &geom, &mut self.result) {
                Ok(()) => {
                    self.by_pipeline = self.rectifies;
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
                Err(e) => tracing::warn!("pipeline: {e}"),
            }
            self.timings.pipeline = self.result.timings;
        }
        if !self.by_pipeline {
            let t = Instant::now();
            let [l, r] = &mut self.rect;
            if let Err(e) = rect.remap_pair(left, right, l, r) {
                tracing::warn!("rectification: {e}");
                self.details.clear();
                self.timings.total_ms = crate::pipeline::ms_since(t0);
                return Measurement::invalid(Reason::CalibrationMismatch);
            }
            self.timings.rectify_ms = crate::pipeline::ms_since(t);
        }
        let t = Instant::now();
        let (rl, rr) = rectified_of(&self.pipeline, self.by_pipeline, &self.rect);
        let m = measure_rectified(&mut self.measure, rect, rl, rr, &self.kept, cfg, &mut self.details);
        self.timings.measure_ms = crate::pipeline::ms_since(t);
        self.timings.total_ms = crate::pipeline::ms_since(t0);
        m
    }

    /// The rectified pair the last measurement used.
    pub fn rectified(&self) -> (&Mat, &Mat) {
        rectified_of(&self.pipeline, self.by_pipeline, &self.rect)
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

/// The pipeline's rectified pair when it did the remap, else the chain's own (a free function so
/// that `run` can borrow it beside the measurement's workspace).
fn rectified_of<'a>(pipeline: &'a Option<Pipeline>, by_pipeline: bool, own: &'a [Mat; 2]) -> (&'a Mat, &'a Mat) {
    match (pipeline, by_pipeline) {
        (Some(p), true) => p.rectified(),
        _ => (&own[0], &own[1]),
    }
}
