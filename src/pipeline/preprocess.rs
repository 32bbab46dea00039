//! Stage 1 (paper §3.1): colour conversion (BGR→RGB, or straight to grey) and resize by `s`.

use super::{check_range, PipelineError};
use opencv::core::{Mat, Size};
use opencv::imgproc;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

/// Settings of the preprocessing stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PreprocessConfig {
    /// Run the stage; when off the image passes through unchanged (scale 1). Default true.
    pub enabled: bool,
    /// Resize factor `s` (1 = input size). Default 0.5 (icesight: halves the noise and quarters
    /// the work; matches are still located to a fraction of a pixel); the paper's preset uses 1.
    pub scale: f64,
    /// Convert straight to grey (the key-point detectors need only grey). Default true;
    /// false keeps colour as RGB, as the paper does before its colour enhancement.
    pub grey: bool,
}

impl Default for PreprocessConfig {
    fn default() -> Self {
        PreprocessConfig { enabled: true, scale: 0.5, grey: true }
    }
}

impl PreprocessConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), PipelineError> {
        check_range("preprocess.scale", self.scale, 0.05, 4.0)
    }

    /// True when the stage turns its input grey (a grey input loses nothing).
    pub fn wants_grey(&self) -> bool {
        self.enabled && self.grey
    }

    /// The scale actually applied.
    pub fn effective_scale(&self) -> f64 {
        if self.enabled {
            self.scale
        } else {
            1.0
        }
    }
}

/// Channel order of a working image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channels {
    /// One grey channel.
    Grey,
    /// Three channels in OpenCV's native BGR order.
    Bgr,
    /// Three channels in RGB order.
    Rgb,
}

/// Checks an input image: non-empty, 8-bit, 1/3/4 channels.
pub fn check_input(which: &'static str, img: &Mat) -> Result<(), PipelineError> {
    if img.empty() || img.rows() == 0 || img.cols() == 0 {
        return Err(PipelineError::EmptyImage { which });
    }
    if img.depth() != opencv::core::CV_8U || ![1, 3, 4].contains(&img.channels()) {
        return Err(PipelineError::UnsupportedType { which, typ: img.typ() });
    }
    Ok(())
}

/// The preprocessing stage with its scratch buffer.
#[derive(Default)]
pub struct Preprocessor {
    tmp: Mat,
}

impl Preprocessor {
    /// Converts and resizes `src` (8-bit BGR, BGRA or grey) into `dst`; returns the channel order of `dst`.
    pub fn apply(&mut self, cfg: &PreprocessConfig, src: &Mat, dst: &mut Mat) -> Result<Channels, PipelineError> {
        let cn = src.channels();
        let (code, out) = match (cn, cfg.enabled && cfg.grey, cfg.enabled) {
            (1, _, _) => (None, Channels::Grey),
            (3, true, _) => (Some(imgproc::COLOR_BGR2GRAY), Channels::Grey),
            (4, true, _) => (Some(imgproc::COLOR_BGRA2GRAY), Channels::Grey),
            (3, false, true) => (Some(imgproc::COLOR_BGR2RGB), Channels::Rgb),
            (4, false, true) => (Some(imgproc::COLOR_BGRA2RGB), Channels::Rgb),
            (4, false, false) => (Some(imgproc::COLOR_BGRA2BGR), Channels::Bgr),
            _ => (None, Channels::Bgr),
        };
        let s = cfg.effective_scale();
        let resize = (s - 1.0).abs() > 1e-9;
        let converted: &Mat = match code {
            Some(code) => {
                let target: &mut Mat = if resize { &mut self.tmp } else { &mut *dst };
                imgproc::cvt_color(src, target, code, 0)?;
                if resize {
                    &self.tmp
                } else {
                    return Ok(out);
                }
            }
            None => src,
        };
        if resize {
            let size = Size::new(((converted.cols() as f64 * s).round() as i32).max(1), ((converted.rows() as f64 * s).round() as i32).max(1));
            let interp = if s < 1.0 { imgproc::INTER_AREA } else { imgproc::INTER_LINEAR };
            imgproc::resize(converted, dst, size, 0.0, 0.0, interp)?;
        } else {
            converted.copy_to(dst)?;
        }
        Ok(out)
    }
}

/// Working pixel (after resize by `s`) → pixel before resize, for OpenCV's centre-aligned resize.
pub fn unscale(v: f64, s: f64) -> f64 {
    (v + 0.5) / s - 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, CV_8UC1, CV_8UC3};

    #[test]
    fn grey_and_scale() {
        let src = Mat::new_rows_cols_with_default(40, 60, CV_8UC3, Scalar::new(10.0, 20.0, 30.0, 0.0)).unwrap();
        let mut p = Preprocessor::default();
        let mut dst = Mat::default();
        let cfg = PreprocessConfig { scale: 0.5, ..Default::default() };
        let rgb_cfg = PreprocessConfig { grey: false, scale: 1.0, ..Default::default() };
        assert_eq!(p.apply(&cfg, &src, &mut dst).unwrap(), Channels::Grey);
        assert_eq!((dst.cols(), dst.rows(), dst.typ()), (30, 20, CV_8UC1));
        assert_eq!(p.apply(&rgb_cfg, &src, &mut dst).unwrap(), Channels::Rgb);
        assert_eq!(*dst.at_2d::<opencv::core::Vec3b>(0, 0).unwrap(), opencv::core::Vec3b::from([30, 20, 10]));
        assert!((unscale(unscale_inv(17.3, 0.5), 0.5) - 17.3).abs() < 1e-12);
    }

    fn unscale_inv(v: f64, s: f64) -> f64 {
        (v + 0.5) * s - 0.5
    }

    #[test]
    fn rejects_bad_input() {
        assert!(matches!(check_input("left", &Mat::default()), Err(PipelineError::EmptyImage { .. })));
        let f = Mat::new_rows_cols_with_default(4, 4, opencv::core::CV_32FC1, Scalar::all(0.0)).unwrap();
        assert!(matches!(check_input("left", &f), Err(PipelineError::UnsupportedType { .. })));
    }
}
