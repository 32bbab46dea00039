//! Unsharp masking (paper §3.2): `I + λ (I − Gσ * I)`, saturated to 8 bits.

use crate::pipeline::{check_range, PipelineError};
use opencv::core::{self, Mat, Size};
use opencv::imgproc;
use serde::{Deserialize, Serialize};

/// Settings of unsharp masking.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UnsharpConfig {
    /// Run unsharp masking. Default false (icesight); the paper's preset turns it on.
    pub enabled: bool,
    /// Blur σ at full input resolution (px), multiplied by `s`. Default 2.0.
    pub sigma_px: f64,
    /// Amount λ (unitless). Default 1.0 (the paper's "I + (I − blur)").
    pub amount: f64,
}

impl Default for UnsharpConfig {
    fn default() -> Self {
        UnsharpConfig { enabled: false, sigma_px: 2.0, amount: 1.0 }
    }
}

impl UnsharpConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), PipelineError> {
        check_range("unsharp.sigma_px", self.sigma_px, 0.1, 50.0)?;
        check_range("unsharp.amount", self.amount, 0.0, 10.0)
    }
}

/// Unsharp masking with its blur buffer.
#[derive(Default)]
pub struct Unsharp {
    blur: Mat,
}

impl Unsharp {
    /// Sharpens `src` into `dst` (same type).
    pub fn apply(&mut self, cfg: &UnsharpConfig, src: &Mat, dst: &mut Mat, scale: f64) -> Result<(), PipelineError> {
        let s = (cfg.sigma_px * scale).max(0.3);
        imgproc::gaussian_blur(src, &mut self.blur, Size::new(0, 0), s, s, core::BORDER_REFLECT)?;
        core::add_weighted(src, 1.0 + cfg.amount, &self.blur, -cfg.amount, 0.0, dst, -1)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Rect, Scalar, CV_8UC1};
    use opencv::prelude::*;

    #[test]
    fn flat_is_unchanged_and_edges_overshoot_with_amount() {
        let mut img = Mat::new_rows_cols_with_default(32, 64, CV_8UC1, Scalar::all(100.0)).unwrap();
        let mut out = Mat::default();
        let mut u = Unsharp::default();
        u.apply(&UnsharpConfig::default(), &img, &mut out, 1.0).unwrap();
        assert_eq!(*out.at_2d::<u8>(10, 10).unwrap(), 100);
        imgproc::rectangle(&mut img, Rect::new(32, 0, 32, 32), Scalar::all(150.0), -1, imgproc::LINE_8, 0).unwrap();
        let mut over = Vec::new();
        for amount in [0.0, 0.5, 1.5] {
            u.apply(&UnsharpConfig { amount, ..Default::default() }, &img, &mut out, 1.0).unwrap();
            over.push(*out.at_2d::<u8>(16, 33).unwrap() as i32 - 150);
        }
        assert_eq!(over[0], 0);
        assert!(over[1] > 0 && over[2] > over[1], "overshoot should grow with λ: {over:?}");
    }
}
