//! Evaluation against exact ground truth: precision / recall / F1 per pair (issue 3's
//! definitions), the paper's Table 1 as mean ± sd per method, PNG charts and annotated images.

pub mod bench;
pub mod event;
pub mod event_plot;
pub mod event_score;
pub mod metrics;
pub mod plots;
pub mod random;
pub mod random_match;
pub mod random_report;
pub mod report;
pub mod run;
pub mod truth;

pub use metrics::{score, MeanSd, PairScore, TOLERANCE_PX};
pub use report::{EvalReport, MethodSummary};
pub use run::{evaluate_dirs, evaluate_pair, lab_suite, load_scene, EvalOptions, Pair, PairOutcome};
pub use truth::{DisparityTruth, GroundTruth, HomographyTruth};

use std::path::PathBuf;

/// What can go wrong evaluating.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file is missing, unreadable or malformed.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The pipeline failed on the pair.
    #[error("pipeline: {0}")]
    Pipeline(#[from] crate::pipeline::PipelineError),
    /// OpenCV failed while drawing or writing a figure.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
    /// An image file could not be read or written.
    #[error(transparent)]
    Image(#[from] crate::image::ImageError),
}
