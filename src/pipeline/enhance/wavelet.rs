//! Wavelet denoising (paper §3.2): an orthonormal 2-D Haar transform written here, soft
//! thresholding of the detail coefficients (Donoho 1995), inverse transform.
//!
//! The threshold is `k · σ̂` with σ̂ = median(|HH₁|)/0.6745 estimated from the finest diagonal
//! band, or a fixed value in grey levels.

use crate::pipeline::{check_range, PipelineError};
use opencv::core::{self, Mat, Scalar};
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

/// Settings of wavelet denoising.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WaveletConfig {
    /// Run wavelet denoising. Default true.
    pub enabled: bool,
    /// Decomposition levels. Default 2.
    pub levels: u32,
    /// Threshold in multiples of the estimated noise σ (unitless). Default 1.5.
    pub threshold_k: f64,
    /// Fixed threshold (grey levels); used instead of `threshold_k · σ̂` when > 0. Default 0.
    pub threshold: f64,
}

impl Default for WaveletConfig {
    fn default() -> Self {
        WaveletConfig { enabled: true, levels: 2, threshold_k: 1.5, threshold: 0.0 }
    }
}

impl WaveletConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), PipelineError> {
        check_range("wavelet.levels", self.levels as f64, 1.0, 6.0)?;
        check_range("wavelet.threshold_k", self.threshold_k, 0.0, 20.0)?;
        check_range("wavelet.threshold", self.threshold, 0.0, 255.0)
    }
}

/// Haar denoiser with its buffers.
#[derive(Default)]
pub struct Wavelet {
    padded: Mat,
    buf: Vec<f32>,
    line: Vec<f32>,
    sample: Vec<f32>,
}

const SQRT1_2: f32 = std::f32::consts::FRAC_1_SQRT_2;

/// One forward Haar step on `n` samples at `data[start + i*stride]`: averages first, details after.
fn haar_fwd(data: &mut [f32], start: usize, stride: usize, n: usize, line: &mut Vec<f32>) {
    line.clear();
    line.extend((0..n).map(|i| data[start + i * stride]));
    let h = n / 2;
    for i in 0..h {
        let (a, b) = (line[2 * i], line[2 * i + 1]);
        data[start + i * stride] = (a + b) * SQRT1_2;
        data[start + (h + i) * stride] = (a - b) * SQRT1_2;
    }
}

/// Inverse of [`haar_fwd`].
fn haar_inv(data: &mut [f32], start: usize, stride: usize, n: usize, line: &mut Vec<f32>) {
    line.clear();
    line.extend((0..n).map(|i| data[start + i * stride]));
    let h = n / 2;
    for i in 0..h {
        let (s, d) = (line[i], line[h + i]);
        data[start + 2 * i * stride] = (s + d) * SQRT1_2;
        data[start + (2 * i + 1) * stride] = (s - d) * SQRT1_2;
    }
}

impl Wavelet {
    /// Forward transform of `levels` levels of a `w`×`h`×`cn` interleaved buffer (w, h divisible by 2^levels).
    pub fn forward(buf: &mut [f32], w: usize, h: usize, cn: usize, levels: u32, line: &mut Vec<f32>) {
        for lev in 0..levels {
            let (cw, chh) = (w >> lev, h >> lev);
            for c in 0..cn {
                for y in 0..chh {
                    haar_fwd(buf, y * w * cn + c, cn, cw, line);
                }
                for x in 0..cw {
                    haar_fwd(buf, x * cn + c, w * cn, chh, line);
                }
            }
        }
    }

    /// Inverse of [`Wavelet::forward`].
    pub fn inverse(buf: &mut [f32], w: usize, h: usize, cn: usize, levels: u32, line: &mut Vec<f32>) {
        for lev in (0..levels).rev() {
            let (cw, chh) = (w >> lev, h >> lev);
            for c in 0..cn {
                for x in 0..cw {
                    haar_inv(buf, x * cn + c, w * cn, chh, line);
                }
                for y in 0..chh {
                    haar_inv(buf, y * w * cn + c, cn, cw, line);
                }
            }
        }
    }

    /// Denoises an 8-bit image (1 or 3 channels) into `dst` (same type and size).
    pub fn apply(&mut self, cfg: &WaveletConfig, src: &Mat, dst: &mut Mat) -> Result<(), PipelineError> {
        let levels = cfg.levels.clamp(1, 6);
        let p = 1i32 << levels;
        let (w0, h0) = (src.cols(), src.rows());
        let (w, h) = ((w0 + p - 1) / p * p, (h0 + p - 1) / p * p);
        core::copy_make_border(src, &mut self.padded, 0, h - h0, 0, w - w0, core::BORDER_REFLECT, Scalar::all(0.0))?;
        let cn = self.padded.channels() as usize;
        let (w, h) = (w as usize, h as usize);
        self.buf.clear();
        self.buf.extend(self.padded.data_bytes()?.iter().map(|&v| v as f32));
        Self::forward(&mut self.buf, w, h, cn, levels, &mut self.line);
        let t = if cfg.threshold > 0.0 { cfg.threshold as f32 } else { cfg.threshold_k as f32 * self.noise_sigma(w, h, cn) };
        if t > 0.0 {
            let (lw, lh) = (w >> levels, h >> levels);
            for y in 0..h {
                for x in 0..w {
                    if x < lw && y < lh {
                        continue; // the coarse approximation band is kept
                    }
                    for c in 0..cn {
                        let v = &mut self.buf[(y * w + x) * cn + c];
                        *v = v.signum() * (v.abs() - t).max(0.0);
                    }
                }
            }
        }
        Self::inverse(&mut self.buf, w, h, cn, levels, &mut self.line);
        {
            let out = self.padded.data_bytes_mut()?;
            for (o, &v) in out.iter_mut().zip(&self.buf) {
                *o = v.round().clamp(0.0, 255.0) as u8;
            }
        }
        let roi = Mat::roi(&self.padded, core::Rect::new(0, 0, w0, h0))?;
        roi.copy_to(dst)?;
        Ok(())
    }

    /// σ̂ = median |HH₁| / 0.6745 over (a subsample of) the finest diagonal band.
    fn noise_sigma(&mut self, w: usize, h: usize, cn: usize) -> f32 {
        self.sample.clear();
        let step = ((w * h / 4) / 20_000).max(1);
        let mut i = 0usize;
        for y in h / 2..h {
            for x in w / 2..w {
                i += 1;
                if i % step == 0 {
                    for c in 0..cn {
                        self.sample.push(self.buf[(y * w + x) * cn + c].abs());
                    }
                }
            }
        }
        if self.sample.is_empty() {
            return 0.0;
        }
        let mid = self.sample.len() / 2;
        let (_, m, _) = self.sample.select_nth_unstable_by(mid, f32::total_cmp);
        *m / 0.6745
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_reconstruction_at_zero_threshold() {
        let (w, h, cn) = (24usize, 16usize, 3usize);
        let orig: Vec<f32> = (0..w * h * cn).map(|i| ((i * 7919) % 251) as f32).collect();
        let mut buf = orig.clone();
        let mut line = Vec::new();
        Wavelet::forward(&mut buf, w, h, cn, 3, &mut line);
        assert!(buf.iter().zip(&orig).any(|(a, b)| (a - b).abs() > 1.0), "forward transform did nothing");
        Wavelet::inverse(&mut buf, w, h, cn, 3, &mut line);
        let err = buf.iter().zip(&orig).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(err < 1e-3, "max reconstruction error {err}");
        // And through the 8-bit path, with an odd size that needs padding.
        let img = super::super::msr::tests::texture(37, 29);
        let mut out = Mat::default();
        Wavelet::default().apply(&WaveletConfig { threshold_k: 0.0, levels: 3, ..Default::default() }, &img, &mut out).unwrap();
        assert_eq!(img.data_typed::<u8>().unwrap(), out.data_typed::<u8>().unwrap());
    }

    #[test]
    fn soft_threshold_reduces_noise() {
        use opencv::core::{Scalar, CV_8UC1};
        let mut img = Mat::new_rows_cols_with_default(64, 64, CV_8UC1, Scalar::all(128.0)).unwrap();
        let mut noise = Mat::new_rows_cols_with_default(64, 64, core::CV_32FC1, Scalar::all(0.0)).unwrap();
        core::randn(&mut noise, &Scalar::all(0.0), &Scalar::all(8.0)).unwrap();
        let mut base = Mat::default();
        img.convert_to(&mut base, core::CV_32FC1, 1.0, 0.0).unwrap();
        let mut noisy = Mat::default();
        core::add(&base, &noise, &mut noisy, &core::no_array(), -1).unwrap();
        noisy.convert_to(&mut img, CV_8UC1, 1.0, 0.0).unwrap();
        let mut out = Mat::default();
        Wavelet::default().apply(&WaveletConfig::default(), &img, &mut out).unwrap();
        let dev = |m: &Mat| m.data_typed::<u8>().unwrap().iter().map(|&v| (v as f64 - 128.0).powi(2)).sum::<f64>().sqrt();
        assert!(dev(&out) < 0.7 * dev(&img), "noise {} -> {}", dev(&img), dev(&out));
    }
}
