//! The key-point pipeline (Nusantika et al. 2024, §3): preprocess → enhance → crop → features →
//! match → refine, one file per stage; [`method`] composes them into the named methods.
//!
//! Every stage writes into buffers owned by a long-lived struct, so a [`Pipeline`] created once
//! allocates nothing new per frame once the frame size is stable. Every coordinate in a
//! [`MatchResult`] is in the *input* image's pixels (before rectification, scaling and crop).

pub mod crop;
pub mod crop_lines;
pub mod enhance;
pub mod features;
mod flank;
pub mod geometry;
pub mod matching;
pub mod method;
pub mod preprocess;
pub mod refine;
#[cfg(test)]
mod test_images;

pub use geometry::{Geometry, Rectify};
pub use method::{Method, Pipeline, PipelineConfig};

use serde::Serialize;

/// What can go wrong running the pipeline on one pair.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// OpenCV reported an error.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
    /// An input image has no pixels.
    #[error("{which} image is empty")]
    EmptyImage {
        /// "left" or "right".
        which: &'static str,
    },
    /// An input image is not 8-bit with 1, 3 or 4 channels.
    #[error("{which} image has unsupported type {typ} (need 8-bit, 1/3/4 channels)")]
    UnsupportedType {
        /// "left" or "right".
        which: &'static str,
        /// The OpenCV type code.
        typ: i32,
    },
    /// The two images differ in size.
    #[error("image sizes differ: left {left_w}x{left_h}, right {right_w}x{right_h}")]
    SizeMismatch {
        /// Left width (px).
        left_w: i32,
        /// Left height (px).
        left_h: i32,
        /// Right width (px).
        right_w: i32,
        /// Right height (px).
        right_h: i32,
    },
    /// A configuration value is out of range.
    #[error("config {field}: {message}")]
    Config {
        /// The offending field, e.g. `preprocess.scale`.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// Rectification failed (calibration does not fit the images, ...).
    #[error("rectification: {0}")]
    Rectify(String),
}

/// Per-stage wall time of one pair (ms). A disabled stage reports 0.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Timings {
    /// Rectification remap of both images (ms).
    pub rectify_ms: f64,
    /// Colour conversion and resize (ms).
    pub preprocess_ms: f64,
    /// All enhancement filters (ms).
    pub enhance_ms: f64,
    /// Each filter (ms), in [`enhance::STAGES`] order; both images summed.
    pub enhance_stages_ms: [f64; 6],
    /// Conductor crop (ms).
    pub crop_ms: f64,
    /// Key-point detection and description (ms).
    pub features_ms: f64,
    /// Descriptor matching (ms).
    pub matching_ms: f64,
    /// Geometric refinement (ms).
    pub refine_ms: f64,
    /// The whole pair, including bookkeeping (ms).
    pub total_ms: f64,
}

impl Timings {
    /// `(name, ms)` for every stage, in pipeline order (total last).
    pub fn stages(&self) -> [(&'static str, f64); 8] {
        [
            ("rectify", self.rectify_ms),
            ("preprocess", self.preprocess_ms),
            ("enhance", self.enhance_ms),
            ("crop", self.crop_ms),
            ("features", self.features_ms),
            ("matching", self.matching_ms),
            ("refine", self.refine_ms),
            ("total", self.total_ms),
        ]
    }
}

/// One tentative match (after the ratio test), in input-image pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Match {
    /// Left point (x, y) in input pixels.
    pub left: [f64; 2],
    /// Right point (x, y) in input pixels.
    pub right: [f64; 2],
    /// Index into [`MatchResult::keypoints_left`].
    pub left_index: u32,
    /// Index into [`MatchResult::keypoints_right`]; `u32::MAX` when the right point was found by
    /// correlation along the epipolar line and is not a detected key point.
    pub right_index: u32,
    /// Descriptor distance (Hamming bits for ORB, L2 for SIFT).
    pub distance: f32,
    /// Kept by the refinement stage.
    pub inlier: bool,
}

/// The pipeline's answer for one pair.
#[derive(Debug, Clone, Default, Serialize)]
pub struct MatchResult {
    /// Method that produced it.
    pub method: Option<Method>,
    /// Left key points (x, y) in input pixels.
    pub keypoints_left: Vec<[f64; 2]>,
    /// Right key points (x, y) in input pixels.
    pub keypoints_right: Vec<[f64; 2]>,
    /// Tentative matches sorted by descriptor distance; `inlier` marks the kept ones.
    pub matches: Vec<Match>,
    /// Left crop rectangle `[x, y, w, h]` in working (rectified, scaled) pixels.
    pub crop_left: [i32; 4],
    /// Right crop rectangle `[x, y, w, h]` in working pixels.
    pub crop_right: [i32; 4],
    /// Stage times.
    pub timings: Timings,
}

impl MatchResult {
    /// The kept matches as `[x_left, y_left, x_right, y_right]` (input pixels).
    pub fn kept(&self) -> impl Iterator<Item = [f64; 4]> + '_ {
        self.matches.iter().filter(|m| m.inlier).map(|m| [m.left[0], m.left[1], m.right[0], m.right[1]])
    }

    /// Number of kept matches.
    pub fn kept_count(&self) -> usize {
        self.matches.iter().filter(|m| m.inlier).count()
    }

    /// Empties every list, keeping the allocations for the next pair.
    pub fn clear(&mut self) {
        self.method = None;
        self.keypoints_left.clear();
        self.keypoints_right.clear();
        self.matches.clear();
        self.crop_left = [0; 4];
        self.crop_right = [0; 4];
        self.timings = Timings::default();
    }
}

/// Milliseconds elapsed since `t`.
pub(crate) fn ms_since(t: std::time::Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Checks a config value lies in `[lo, hi]`.
pub(crate) fn check_range(field: &'static str, v: f64, lo: f64, hi: f64) -> Result<(), PipelineError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(PipelineError::Config { field, message: format!("{v} is outside [{lo}, {hi}]") })
    }
}
