//! Stereo geometry: cameras, rectification maps, triangulation.

pub mod camera;
pub mod rectify;

pub use rectify::Rectifier;

/// What can go wrong with stereo geometry.
#[derive(Debug, thiserror::Error)]
pub enum StereoError {
    /// The calibration is not usable.
    #[error("calibration: {0}")]
    Calibration(String),
    /// The calibration was made for another image size.
    #[error("calibration is for {calib_width}x{calib_height} images, got {width}x{height}")]
    SizeMismatch {
        /// Calibrated width (px).
        calib_width: u32,
        /// Calibrated height (px).
        calib_height: u32,
        /// Frame width (px).
        width: u32,
        /// Frame height (px).
        height: u32,
    },
    /// OpenCV failed.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
}
