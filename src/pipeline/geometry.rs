//! How the two images relate: raw (fundamental matrix), already rectified (rows correspond),
//! or calibrated (rectify first, then rows correspond); and the mapping back to input pixels.

use super::PipelineError;
use opencv::core::Mat;

/// A rectification the pipeline can use: the maps, and the way back to input pixels.
///
/// Implemented for [`crate::stereo::rectify::Rectifier`]; tests use small fakes.
pub trait Rectify {
    /// Remaps both input images into the rectified frame (buffers reused when size and type match).
    fn remap_pair(&self, left: &Mat, right: &Mat, out_left: &mut Mat, out_right: &mut Mat) -> Result<(), PipelineError>;
    /// Rectified left pixel → input (raw, distorted) left pixel.
    fn left_to_input(&self, x: f64, y: f64) -> (f64, f64);
    /// Rectified right pixel → input right pixel.
    fn right_to_input(&self, x: f64, y: f64) -> (f64, f64);
    /// Disparity range (px, rectified frame) of points between the two depths (m).
    fn disparity_range_px(&self, min_depth_m: f64, max_depth_m: f64) -> (f64, f64);
    /// True when the baseline is vertical: epipolar lines are columns, disparity is along y.
    fn is_vertical(&self) -> bool;
}

impl Rectify for crate::stereo::rectify::Rectifier {
    fn remap_pair(&self, left: &Mat, right: &Mat, out_left: &mut Mat, out_right: &mut Mat) -> Result<(), PipelineError> {
        crate::stereo::rectify::Rectifier::remap_pair(self, left, right, out_left, out_right).map_err(|e| PipelineError::Rectify(e.to_string()))
    }
    fn left_to_input(&self, x: f64, y: f64) -> (f64, f64) {
        crate::stereo::rectify::Rectifier::left_to_input(self, x, y)
    }
    fn right_to_input(&self, x: f64, y: f64) -> (f64, f64) {
        crate::stereo::rectify::Rectifier::right_to_input(self, x, y)
    }
    fn disparity_range_px(&self, min_depth_m: f64, max_depth_m: f64) -> (f64, f64) {
        crate::stereo::rectify::Rectifier::disparity_range_px(self, min_depth_m, max_depth_m)
    }
    fn is_vertical(&self) -> bool {
        crate::stereo::rectify::Rectifier::is_vertical(self)
    }
}

/// The relation between the two input images.
#[derive(Clone, Copy)]
pub enum Geometry<'a> {
    /// Raw images, no calibration: refinement fits a fundamental matrix.
    Raw,
    /// The input rows (or columns when `vertical`) already correspond.
    Rectified {
        /// Allowed disparity `u_left − u_right` (px, input frame), `u` = x (or y when vertical).
        disparity_px: (f64, f64),
        /// Baseline vertical: disparity along y.
        vertical: bool,
    },
    /// Calibrated: the pipeline rectifies first with this.
    Calibrated(&'a dyn Rectify),
}

impl std::fmt::Debug for Geometry<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Geometry::Raw => write!(f, "Raw"),
            Geometry::Rectified { disparity_px, vertical } => write!(f, "Rectified {{ disparity_px: {disparity_px:?}, vertical: {vertical} }}"),
            Geometry::Calibrated(r) => write!(f, "Calibrated {{ vertical: {} }}", r.is_vertical()),
        }
    }
}

impl Geometry<'_> {
    /// Rectified input with any positive disparity up to `max_px` (horizontal baseline).
    pub fn rectified(max_px: f64) -> Geometry<'static> {
        Geometry::Rectified { disparity_px: (0.0, max_px), vertical: false }
    }

    /// True when rows (or columns) correspond after the pipeline's own rectification.
    pub fn is_rectified(&self) -> bool {
        !matches!(self, Geometry::Raw)
    }

    /// Whether disparity runs along y.
    pub fn is_vertical(&self) -> bool {
        match self {
            Geometry::Raw => false,
            Geometry::Rectified { vertical, .. } => *vertical,
            Geometry::Calibrated(r) => r.is_vertical(),
        }
    }

    /// The disparity window (px, working frame before scaling) for the given depth range (m).
    pub fn disparity_window(&self, min_depth_m: f64, max_depth_m: f64) -> (f64, f64) {
        match self {
            Geometry::Raw => (f64::NEG_INFINITY, f64::INFINITY),
            Geometry::Rectified { disparity_px, .. } => *disparity_px,
            Geometry::Calibrated(r) => {
                let (a, b) = r.disparity_range_px(min_depth_m, max_depth_m);
                (a.min(b), a.max(b))
            }
        }
    }

    /// Working-frame (rectified, unscaled) left pixel → input pixel.
    pub fn left_to_input(&self, x: f64, y: f64) -> (f64, f64) {
        match self {
            Geometry::Calibrated(r) => r.left_to_input(x, y),
            _ => (x, y),
        }
    }

    /// Working-frame right pixel → input pixel.
    pub fn right_to_input(&self, x: f64, y: f64) -> (f64, f64) {
        match self {
            Geometry::Calibrated(r) => r.right_to_input(x, y),
            _ => (x, y),
        }
    }
}
