//! Multiscale retinex (Jobson, Rahman, Woodell 1997; paper §3.2):
//! `R = Σ wᵢ (log I − log(Gσᵢ * I))`, stretched to 8 bits around its mean by ±k standard deviations.
//!
//! The surround Gaussians (15/80/250 px at full resolution) are computed on an image shrunk by a
//! power of two so that the shrunk σ stays ≥ `min_small_sigma`; the test `fast_gaussian_matches_direct`
//! bounds the difference to a direct Gaussian.

use crate::pipeline::{check_range, PipelineError};
use opencv::core::{self, Mat, Size};
use opencv::imgproc;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

/// Settings of multiscale retinex.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MsrConfig {
    /// Run MSR. Default false (icesight: on the conductor crop it adds nothing CLAHE does not);
    /// the paper's preset turns it on.
    pub enabled: bool,
    /// Surround Gaussian σ at full input resolution (px), multiplied by the preprocess scale `s`.
    /// Default [15, 80, 250] (Jobson et al. 1997, the paper's choice).
    pub sigmas_px: Vec<f64>,
    /// Output stretch: `mean ± k·sd` of R maps to 0..255. Default 3.0 (unitless).
    pub stretch_sd: f64,
    /// Smallest σ (px) kept on the shrunk image of the fast Gaussian; larger = more exact.
    /// Default 4.0. 0 disables shrinking (direct Gaussian, slow for 250 px).
    pub min_small_sigma: f64,
}

impl Default for MsrConfig {
    fn default() -> Self {
        MsrConfig { enabled: false, sigmas_px: vec![15.0, 80.0, 250.0], stretch_sd: 3.0, min_small_sigma: 4.0 }
    }
}

impl MsrConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), PipelineError> {
        if self.sigmas_px.is_empty() || self.sigmas_px.len() > 8 {
            return Err(PipelineError::Config { field: "msr.sigmas_px", message: "need 1 to 8 scales".into() });
        }
        for &s in &self.sigmas_px {
            check_range("msr.sigmas_px", s, 0.3, 2000.0)?;
        }
        check_range("msr.stretch_sd", self.stretch_sd, 0.1, 20.0)?;
        check_range("msr.min_small_sigma", self.min_small_sigma, 0.0, 100.0)
    }
}

/// MSR with its buffers (all reused across frames).
#[derive(Default)]
pub struct Msr {
    f: Mat,
    blur: Mat,
    ratio: Vec<f32>,
    small: Mat,
    small2: Mat,
}

/// Power-of-two shrink factor for a Gaussian of `sigma` on a `w`×`h` image.
pub fn shrink_factor(sigma: f64, min_small_sigma: f64, w: i32, h: i32) -> i32 {
    let mut f = 1;
    if min_small_sigma <= 0.0 {
        return 1;
    }
    while sigma / (2 * f) as f64 >= min_small_sigma && w / (2 * f) >= 16 && h / (2 * f) >= 16 && f < 64 {
        f *= 2;
    }
    f
}

/// Gaussian blur of a float image, computed on a shrunk copy when σ is large.
///
/// Area-averaging by `f` adds a variance of 1/12 shrunk px², removed from the shrunk σ.
pub fn fast_gaussian(src: &Mat, dst: &mut Mat, sigma: f64, min_small_sigma: f64, small: &mut Mat, small2: &mut Mat) -> Result<(), PipelineError> {
    let (w, h) = (src.cols(), src.rows());
    let f = shrink_factor(sigma, min_small_sigma, w, h);
    if f == 1 {
        imgproc::gaussian_blur(src, dst, Size::new(0, 0), sigma, sigma, core::BORDER_REFLECT)?;
        return Ok(());
    }
    let sw = (w + f - 1) / f;
    let sh = (h + f - 1) / f;
    imgproc::resize(src, small, Size::new(sw, sh), 0.0, 0.0, imgproc::INTER_AREA)?;
    let ss = ((sigma / f as f64).powi(2) - 1.0 / 12.0).max(0.25).sqrt();
    imgproc::gaussian_blur(small, small2, Size::new(0, 0), ss, ss, core::BORDER_REFLECT)?;
    imgproc::resize(small2, dst, Size::new(w, h), 0.0, 0.0, imgproc::INTER_LINEAR)?;
    Ok(())
}

impl Msr {
    /// Applies MSR to an 8-bit image (1 or 3 channels, any order) into `dst` (same type).
    /// `scale` is the preprocess factor `s` the σ are multiplied by.
    pub fn apply(&mut self, cfg: &MsrConfig, src: &Mat, dst: &mut Mat, scale: f64) -> Result<(), PipelineError> {
        // I + 1 keeps log finite on black pixels.
        src.convert_to(&mut self.f, core::CV_32F, 1.0, 1.0)?;
        let n = self.f.total() * self.f.channels() as usize;
        self.ratio.clear();
        self.ratio.resize(n, 1.0);
        let k = cfg.sigmas_px.len();
        for &sigma in &cfg.sigmas_px {
            let s = (sigma * scale).max(0.3);
            fast_gaussian(&self.f, &mut self.blur, s, cfg.min_small_sigma, &mut self.small, &mut self.small2)?;
            // One channel views: the products run over every sample of every channel.
            let (fv, bv) = (self.f.reshape_def(1)?, self.blur.reshape_def(1)?);
            let (fi, bi) = (fv.data_typed::<f32>()?, bv.data_typed::<f32>()?);
            // Equal weights 1/k: Σ (1/k) log(I/Gᵢ) = (1/k) log Π (I/Gᵢ): one log per pixel.
            for ((r, &a), &b) in self.ratio.iter_mut().zip(fi).zip(bi) {
                *r *= a / b.max(1e-3);
            }
        }
        let inv_k = 1.0 / k as f32;
        let mut sum = 0.0f64;
        let mut sum2 = 0.0f64;
        for r in self.ratio.iter_mut() {
            let v = r.max(1e-30).ln() * inv_k;
            *r = v;
            sum += v as f64;
            sum2 += (v as f64) * (v as f64);
        }
        let mean = sum / n.max(1) as f64;
        let sd = (sum2 / n.max(1) as f64 - mean * mean).max(0.0).sqrt().max(1e-6);
        let lo = mean - cfg.stretch_sd * sd;
        let alpha = 255.0 / (2.0 * cfg.stretch_sd * sd);
        // Write the stretched result through the f32 buffer, then saturate to 8 bits.
        self.f.reshape_def_mut(1)?.data_typed_mut::<f32>()?.copy_from_slice(&self.ratio);
        self.f.convert_to(dst, core::CV_8U, alpha, -lo * alpha)?;
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use opencv::core::{Scalar, CV_32FC1, CV_8UC1};

    /// A textured test image: smooth gradients plus sharp blocks, values in [40, 250].
    pub(crate) fn texture(w: i32, h: i32) -> Mat {
        let mut m = Mat::new_rows_cols_with_default(h, w, CV_8UC1, Scalar::all(0.0)).unwrap();
        for y in 0..h {
            for x in 0..w {
                let v = 140.0 + 60.0 * ((x as f64) / 37.0).sin() * ((y as f64) / 23.0).cos() + if (x / 50 + y / 40) % 2 == 0 { 45.0 } else { -45.0 };
                *m.at_2d_mut::<u8>(y, x).unwrap() = v.clamp(40.0, 250.0) as u8;
            }
        }
        m
    }

    #[test]
    fn fast_gaussian_matches_direct() {
        // Tolerance: max |fast − direct| ≤ 1.5 grey levels, mean ≤ 0.3, for σ ∈ {15, 80, 250}.
        let img = texture(640, 480);
        let mut f = Mat::default();
        img.convert_to(&mut f, CV_32FC1, 1.0, 0.0).unwrap();
        let (mut a, mut b, mut s1, mut s2) = (Mat::default(), Mat::default(), Mat::default(), Mat::default());
        for sigma in [15.0, 80.0, 250.0] {
            fast_gaussian(&f, &mut a, sigma, 4.0, &mut s1, &mut s2).unwrap();
            fast_gaussian(&f, &mut b, sigma, 0.0, &mut s1, &mut s2).unwrap();
            let (da, db) = (a.data_typed::<f32>().unwrap(), b.data_typed::<f32>().unwrap());
            let max = da.iter().zip(db).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
            let mean = da.iter().zip(db).map(|(x, y)| (x - y).abs() as f64).sum::<f64>() / da.len() as f64;
            assert!(max <= 1.5 && mean <= 0.3, "sigma {sigma}: max {max}, mean {mean}");
        }
    }

    #[test]
    fn colour_input_works() {
        let g = texture(64, 48);
        let mut rgb = Mat::default();
        imgproc::cvt_color(&g, &mut rgb, imgproc::COLOR_GRAY2RGB, 0).unwrap();
        let mut out = Mat::default();
        Msr::default().apply(&MsrConfig::default(), &rgb, &mut out, 0.5).unwrap();
        assert_eq!((out.channels(), out.rows(), out.cols()), (3, 48, 64));
    }

    #[test]
    fn output_range_and_gain_invariance() {
        let img = texture(320, 240);
        let mut dark = Mat::default();
        img.convert_to(&mut dark, CV_8UC1, 0.4, 0.0).unwrap();
        let mut msr = Msr::default();
        let cfg = MsrConfig { enabled: true, ..MsrConfig::default() };
        let (mut a, mut b) = (Mat::default(), Mat::default());
        msr.apply(&cfg, &img, &mut a, 0.5).unwrap();
        msr.apply(&cfg, &dark, &mut b, 0.5).unwrap();
        // The stretch maps mean ± 3 sd of R onto 0..255: mean ≈ 127.5, sd ≈ 255/6 (less what saturates).
        let (mut mean, mut sd) = (Mat::default(), Mat::default());
        core::mean_std_dev(&a, &mut mean, &mut sd, &core::no_array()).unwrap();
        let (m, s) = (*mean.at::<f64>(0).unwrap(), *sd.at::<f64>(0).unwrap());
        assert!((m - 127.5).abs() < 6.0 && (s - 42.5).abs() < 6.0, "MSR stretch: mean {m}, sd {s}");
        let (da, db) = (a.data_typed::<u8>().unwrap(), b.data_typed::<u8>().unwrap());
        let mean = da.iter().zip(db).map(|(x, y)| (*x as f64 - *y as f64).abs()).sum::<f64>() / da.len() as f64;
        // Gain 0.4 changes log I by a constant (up to the +1 offset and 8-bit rounding of the input).
        assert!(mean < 4.0, "MSR not gain invariant: mean |Δ| = {mean}");
    }
}
