//! Edge-preserving smoothing (paper §3.2): the bilateral filter (Tomasi & Manduchi 1998) and the
//! guided filter (He, Sun, Tang 2013), the image guiding itself, written on box filters as
//! OpenCV's `ximgproc::guidedFilter` computes it (whose module would load imgcodecs and 140
//! libraries with it).

use crate::pipeline::{check_range, PipelineError};
use opencv::core::{self, Mat, Point, Size, Vector, CV_32F};
use opencv::imgproc;
use opencv::prelude::*;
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
        guided_filter(src, r, self.eps, dst)
    }
}

/// Mean over the (2r+1)² window, reflected at the border (`BORDER_REFLECT`, as ximgproc).
fn window_mean(src: &Mat, r: i32, dst: &mut Mat) -> Result<(), PipelineError> {
    imgproc::box_filter(src, dst, CV_32F, Size::new(2 * r + 1, 2 * r + 1), Point::new(-1, -1), true, core::BORDER_REFLECT)?;
    Ok(())
}

/// The self-guided filter (He, Sun, Tang 2013, Algorithm 1) of an 8-bit grey or 3-channel `src`
/// into `dst` (same type), in `f32` on the 0–255 scale, `eps` in grey levels². Grey: a = var /
/// (var + ε), b = (1 − a)·mean. Three channels (the colour guide, eq. 14): per pixel
/// a = (Σ + εU)⁻¹ Σ_c for each channel c, b_c = mean_c − aᵀ·mean; then q = mean(a)·I + mean(b).
fn guided_filter(src: &Mat, r: i32, eps: f64, dst: &mut Mat) -> Result<(), PipelineError> {
    let n = src.channels();
    if n != 1 && n != 3 {
        return Err(PipelineError::UnsupportedType { which: "guided filter's", typ: src.typ() });
    }
    let mut i = Mat::default();
    src.convert_to(&mut i, CV_32F, 1.0, 0.0)?;
    if n == 1 {
        let (mut mean, mut ii, mut corr) = (Mat::default(), Mat::default(), Mat::default());
        window_mean(&i, r, &mut mean)?;
        core::multiply(&i, &i, &mut ii, 1.0, -1)?;
        window_mean(&ii, r, &mut corr)?;
        let (w, h) = (i.cols() as usize, i.rows() as usize);
        let (mut a, mut b) = (Mat::new_rows_cols_with_default(h as i32, w as i32, CV_32F, core::Scalar::all(0.0))?, Mat::default());
        a.copy_to(&mut b)?;
        {
            let (m, c) = (mean.data_typed::<f32>()?, corr.data_typed::<f32>()?);
            let (av, bv) = (a.data_typed_mut::<f32>()?, b.data_typed_mut::<f32>()?);
            let eps = eps as f32;
            for k in 0..w * h {
                let var = c[k] - m[k] * m[k];
                av[k] = var * (1.0 / (var + eps));
                bv[k] = m[k] - av[k] * m[k];
            }
        }
        let (mut ma, mut mb, mut t, mut q) = (Mat::default(), Mat::default(), Mat::default(), Mat::default());
        window_mean(&a, r, &mut ma)?;
        window_mean(&b, r, &mut mb)?;
        core::multiply(&ma, &i, &mut t, 1.0, -1)?;
        core::add(&t, &mb, &mut q, &core::no_array(), -1)?;
        q.convert_to(dst, src.depth(), 1.0, 0.0)?;
        return Ok(());
    }
    let mut ch = Vector::<Mat>::new();
    core::split(&i, &mut ch)?;
    let ch: Vec<Mat> = ch.to_vec();
    let mut means: Vec<Mat> = Vec::with_capacity(3);
    for c in &ch {
        let mut m = Mat::default();
        window_mean(c, r, &mut m)?;
        means.push(m);
    }
    // Second moments mean(I_j I_k), j ≤ k, in the order 00 01 02 11 12 22.
    const PAIRS: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
    let mut second: Vec<Mat> = Vec::with_capacity(6);
    for (j, k) in PAIRS {
        let (mut p, mut m) = (Mat::default(), Mat::default());
        core::multiply(&ch[j], &ch[k], &mut p, 1.0, -1)?;
        window_mean(&p, r, &mut m)?;
        second.push(m);
    }
    let (w, h) = (i.cols(), i.rows());
    let zero = Mat::new_rows_cols_with_default(h, w, CV_32F, core::Scalar::all(0.0))?;
    // a[c][k]: coefficient of guide channel k for output channel c; b[c].
    let mut a: Vec<Mat> = (0..9).map(|_| zero.clone()).collect();
    let mut b: Vec<Mat> = (0..3).map(|_| zero.clone()).collect();
    {
        let m: Vec<&[f32]> = means.iter().map(|m| m.data_typed::<f32>()).collect::<Result<_, _>>()?;
        let s: Vec<&[f32]> = second.iter().map(|m| m.data_typed::<f32>()).collect::<Result<_, _>>()?;
        let mut av: Vec<&mut [f32]> = a.iter_mut().map(|m| m.data_typed_mut::<f32>()).collect::<Result<_, _>>()?;
        let mut bv: Vec<&mut [f32]> = b.iter_mut().map(|m| m.data_typed_mut::<f32>()).collect::<Result<_, _>>()?;
        let eps = eps as f32;
        for p in 0..(w * h) as usize {
            let mu = [m[0][p], m[1][p], m[2][p]];
            let cov = |q: usize| s[q][p] - mu[PAIRS[q].0] * mu[PAIRS[q].1];
            let (s00, s01, s02, s11, s12, s22) = (cov(0), cov(1), cov(2), cov(3), cov(4), cov(5));
            let sigma = [[s00, s01, s02], [s01, s11, s12], [s02, s12, s22]];
            // (Σ + εU)⁻¹ by cofactors.
            let (e00, e11, e22) = (s00 + eps, s11 + eps, s22 + eps);
            let c00 = e11 * e22 - s12 * s12;
            let c01 = s02 * s12 - s01 * e22;
            let c02 = s01 * s12 - s02 * e11;
            let c11 = e00 * e22 - s02 * s02;
            let c12 = s02 * s01 - e00 * s12;
            let c22 = e00 * e11 - s01 * s01;
            let inv_det = 1.0 / (e00 * c00 + s01 * c01 + s02 * c02);
            let inv = [[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]].map(|row| row.map(|v| v * inv_det));
            for c in 0..3 {
                let mut bc = mu[c];
                for k in 0..3 {
                    let akc = inv[k][0] * sigma[0][c] + inv[k][1] * sigma[1][c] + inv[k][2] * sigma[2][c];
                    av[c * 3 + k][p] = akc;
                    bc -= akc * mu[k];
                }
                bv[c][p] = bc;
            }
        }
    }
    let mut out = Vector::<Mat>::new();
    let (mut ma, mut t, mut q, mut sum) = (Mat::default(), Mat::default(), Mat::default(), Mat::default());
    for c in 0..3 {
        window_mean(&b[c], r, &mut q)?;
        for k in 0..3 {
            window_mean(&a[c * 3 + k], r, &mut ma)?;
            core::multiply(&ma, &ch[k], &mut t, 1.0, -1)?;
            core::add(&q, &t, &mut sum, &core::no_array(), -1)?;
            std::mem::swap(&mut q, &mut sum);
        }
        let mut qc = Mat::default();
        q.convert_to(&mut qc, src.depth(), 1.0, 0.0)?;
        out.push(qc);
    }
    core::merge(&out, dst)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Rect, Scalar, Vec3b, CV_8UC1, CV_8UC3};

    /// `BORDER_REFLECT` (`fedcba|abcdef|fedcba`).
    fn reflect(i: i32, n: i32) -> usize {
        let i = if i < 0 { -i - 1 } else { i };
        (if i >= n { 2 * n - i - 1 } else { i }) as usize
    }

    /// He et al.'s Algorithm 1 computed directly, in f64, window by window: `img` is h×w pixels of
    /// `n` channels (row-major, interleaved); returns q rounded, same layout.
    fn brute_force(img: &[f64], w: i32, h: i32, n: usize, r: i32, eps: f64) -> Vec<u8> {
        let px = |x: i32, y: i32| reflect(y, h) * w as usize + reflect(x, w);
        let count = f64::from((2 * r + 1) * (2 * r + 1));
        // (a: n×n coefficients per output channel, b: n) per window centre.
        let mut coeffs = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let mut mean = vec![0.0; n];
                let mut second = nalgebra::DMatrix::<f64>::zeros(n, n);
                for dy in -r..=r {
                    for dx in -r..=r {
                        let p = px(x + dx, y + dy);
                        for j in 0..n {
                            mean[j] += img[p * n + j] / count;
                            for k in 0..n {
                                second[(j, k)] += img[p * n + j] * img[p * n + k] / count;
                            }
                        }
                    }
                }
                let mu = nalgebra::DVector::from_vec(mean);
                let sigma = &second - &mu * mu.transpose();
                let inv = (&sigma + nalgebra::DMatrix::identity(n, n) * eps).try_inverse().unwrap();
                // Column c of Σ is the covariance of the guide with channel c of the input.
                let a = &inv * &sigma; // a[(k, c)]
                let b: Vec<f64> = (0..n).map(|c| mu[c] - (0..n).map(|k| a[(k, c)] * mu[k]).sum::<f64>()).collect();
                coeffs.push((a, b));
            }
        }
        let mut out = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let p = (y * w + x) as usize;
                for c in 0..n {
                    let mut q = 0.0;
                    for dy in -r..=r {
                        for dx in -r..=r {
                            let (a, b) = &coeffs[px(x + dx, y + dy)];
                            q += (b[c] + (0..n).map(|k| a[(k, c)] * img[p * n + k]).sum::<f64>()) / count;
                        }
                    }
                    out.push(q.round().clamp(0.0, 255.0) as u8);
                }
            }
        }
        out
    }

    /// A small textured test image: gradient, a bright square, pseudo-random noise.
    fn test_card(w: i32, h: i32, typ: i32) -> Mat {
        let mut m = Mat::new_rows_cols_with_default(h, w, typ, Scalar::all(0.0)).unwrap();
        let mut seed = 12345u32;
        let mut noise = || {
            seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12345);
            ((seed >> 16) % 41) as i32 - 20
        };
        for y in 0..h {
            for x in 0..w {
                let base = if (4..12).contains(&x) && (3..9).contains(&y) { 200 } else { 40 + 4 * x + 2 * y };
                let v = |o: i32, n: i32| (base + o + n).clamp(0, 255) as u8;
                if typ == CV_8UC1 {
                    *m.at_2d_mut::<u8>(y, x).unwrap() = v(0, noise());
                } else {
                    *m.at_2d_mut::<Vec3b>(y, x).unwrap() = Vec3b::from([v(-30, noise()), v(0, noise()), v(25, noise())]);
                }
            }
        }
        m
    }

    /// The box-filter implementation against the direct window-by-window computation, grey and
    /// colour guides, several radii and ε: within one grey level (rounding of f32 against f64).
    #[test]
    fn guided_matches_the_direct_computation() {
        for typ in [CV_8UC1, CV_8UC3] {
            let img = test_card(17, 13, typ);
            let n = img.channels() as usize;
            let values: Vec<f64> = img.data_bytes().unwrap().iter().map(|&v| f64::from(v)).collect();
            for (r, eps) in [(1, 100.0), (2, 400.0), (4, 25.0), (3, 1e4)] {
                let mut out = Mat::default();
                guided_filter(&img, r, eps, &mut out).unwrap();
                assert_eq!(out.typ(), typ);
                let want = brute_force(&values, 17, 13, n, r, eps);
                let got = out.data_bytes().unwrap();
                let worst = got.iter().zip(&want).map(|(&g, &w)| (i32::from(g) - i32::from(w)).abs()).max().unwrap();
                assert!(worst <= 1, "channels {n}, r {r}, eps {eps}: off by {worst}");
            }
        }
    }

    /// A constant image is its own guided filter output, and ε → 0 returns the input (a = 1).
    #[test]
    fn guided_keeps_constant_images_and_tends_to_identity() {
        for typ in [CV_8UC1, CV_8UC3] {
            let flat = Mat::new_rows_cols_with_default(20, 30, typ, Scalar::all(77.0)).unwrap();
            let mut out = Mat::default();
            guided_filter(&flat, 4, 100.0, &mut out).unwrap();
            assert_eq!(out.data_bytes().unwrap(), flat.data_bytes().unwrap());
            let card = test_card(17, 13, typ);
            guided_filter(&card, 2, 1e-3, &mut out).unwrap();
            assert_eq!(out.data_bytes().unwrap(), card.data_bytes().unwrap(), "tiny ε: the input back");
        }
        let four = Mat::new_rows_cols_with_default(4, 4, opencv::core::CV_8UC4, Scalar::all(0.0)).unwrap();
        assert!(guided_filter(&four, 1, 100.0, &mut Mat::default()).is_err());
    }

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
