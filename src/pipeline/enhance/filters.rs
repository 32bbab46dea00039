//! Edge-preserving smoothing (paper §3.2): the bilateral filter (Tomasi & Manduchi 1998) and the
//! guided filter (He, Sun, Tang 2013, OpenCV `ximgproc`), the image guiding itself.

use crate::pipeline::{check_range, PipelineError};
use opencv::core::{self, Mat};
use opencv::{imgproc, ximgproc};
use serde::{Deserialize, Serialize};

/// Settings of the bilateral filter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BilateralConfig {
    /// Run the bilateral filter. Default false (icesight: it erases the fine ice texture); the
    /// paper's preset turns it on.
    pub enabled: bool,
    /// Neighbourhood diameter at full resolution (px), scaled by `s`, at least 3. Default 5.
    pub diameter_px: f64,
    /// Range σ (grey levels). Default 20.
    pub sigma_color: f64,
    /// Spatial σ at full resolution (px), scaled by `s`. Default 3.
    pub sigma_space_px: f64,
}

impl Default for BilateralConfig {
    fn default() -> Self {
        BilateralConfig { enabled: false, diameter_px: 5.0, sigma_color: 20.0, sigma_space_px: 3.0 }
    }
}

impl BilateralConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), PipelineError> {
        check_range("bilateral.diameter_px", self.diameter_px, 1.0, 31.0)?;
        check_range("bilateral.sigma_color", self.sigma_color, 0.1, 255.0)?;
        check_range("bilateral.sigma_space_px", self.sigma_space_px, 0.1, 50.0)
    }

    /// Filters `src` into `dst` (must be different buffers).
    pub fn apply(&self, src: &Mat, dst: &mut Mat, scale: f64) -> Result<(), PipelineError> {
        let d = ((self.diameter_px * scale).round() as i32).max(3) | 1;
        imgproc::bilateral_filter(src, dst, d, self.sigma_color, (self.sigma_space_px * scale).max(0.5), core::BORDER_REFLECT)?;
        Ok(())
    }
}

/// Settings of the guided filter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuidedConfig {
    /// Run the guided filter. Default false (icesight); the paper's preset turns it on.
    pub enabled: bool,
    /// Window radius at full resolution (px), scaled by `s`, at least 1. Default 4.
    pub radius_px: f64,
    /// Regularisation ε (grey levels², 8-bit scale). Default 100 (= 10² grey levels).
    pub eps: f64,
}

impl Default for GuidedConfig {
    fn default() -> Self {
        GuidedConfig { enabled: false, radius_px: 4.0, eps: 100.0 }
    }
}

impl GuidedConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), PipelineError> {
        check_range("guided.radius_px", self.radius_px, 1.0, 64.0)?;
        check_range("guided.eps", self.eps, 1e-6, 65025.0)
    }

    /// Filters `src` into `dst` with `src` as its own guide.
    pub fn apply(&self, src: &Mat, dst: &mut Mat, scale: f64) -> Result<(), PipelineError> {
        let r = ((self.radius_px * scale).round() as i32).max(1);
        ximgproc::guided_filter(src, src, dst, r, self.eps, -1)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Rect, Scalar, CV_8UC1};
    use opencv::prelude::*;

    /// A step edge plus ±10 checker noise: both filters must smooth the noise and keep the edge.
    #[test]
    fn smooth_noise_keep_edge() {
        let mut img = Mat::new_rows_cols_with_default(40, 40, CV_8UC1, Scalar::all(60.0)).unwrap();
        imgproc::rectangle(&mut img, Rect::new(20, 0, 20, 40), Scalar::all(200.0), -1, imgproc::LINE_8, 0).unwrap();
        for y in 0..40 {
            for x in 0..40 {
                let v = img.at_2d_mut::<u8>(y, x).unwrap();
                *v = if (x + y) % 2 == 0 { *v + 10 } else { *v - 10 };
            }
        }
        let mut out = Mat::default();
        let b = BilateralConfig::default();
        b.apply(&img, &mut out, 1.0).unwrap();
        let g = GuidedConfig { eps: 400.0, ..Default::default() };
        let mut out2 = Mat::default();
        g.apply(&img, &mut out2, 1.0).unwrap();
        for m in [&out, &out2] {
            let a = *m.at_2d::<u8>(20, 8).unwrap() as i32;
            let c = *m.at_2d::<u8>(21, 8).unwrap() as i32;
            assert!((a - c).abs() <= 10, "noise not halved: {a} vs {c}");
            let left = *m.at_2d::<u8>(20, 17).unwrap() as i32;
            let right = *m.at_2d::<u8>(20, 22).unwrap() as i32;
            assert!(right - left > 100, "edge blurred: {left} -> {right}");
        }
    }
}
