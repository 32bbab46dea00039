//! Stage 6 (paper §3.6): geometric refinement of the tentative matches.
//!
//! The paper fits a homography (MAGSAC at several thresholds, the best kept), which is only
//! right for a planar scene; it stays for the `paper` method. The correct models for a stereo
//! pair are the epipolar constraint on rectified images (same row within a tolerance, disparity
//! within the calibrated range, and consistent with its neighbours) and, on raw images, a
//! fundamental matrix estimated with MAGSAC (Baráth et al. 2019).

use super::matching::Band;
use super::{check_range, PipelineError};
use opencv::calib3d;
use opencv::core::{Mat, Point2f, Vector};
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

/// The geometric model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Model {
    /// Epipolar band when the pair is rectified, fundamental matrix otherwise.
    Auto,
    /// A plane-induced homography (the paper's choice; exact only for planar scenes).
    Homography,
    /// A fundamental matrix (raw stereo pairs).
    Fundamental,
    /// Rows correspond (rectified pairs only; falls back to fundamental on raw ones).
    Epipolar,
}

/// The robust estimator for homography and fundamental matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Robust {
    /// `USAC_MAGSAC`.
    Magsac,
    /// RANSAC.
    Ransac,
    /// Least median of squares (no threshold).
    Lmeds,
}

/// Settings of the refinement stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RefineConfig {
    /// Run refinement; off = every tentative match is kept. Default true.
    pub enabled: bool,
    /// Model. Default auto.
    pub model: Model,
    /// Robust estimator. Default MAGSAC.
    pub robust: Robust,
    /// Reprojection thresholds tried (input px); the model with most matches within the
    /// smallest one is kept (the paper's multi-threshold MAGSAC). Default [1, 2, 3, 5].
    pub thresholds_px: Vec<f64>,
    /// Fundamental-matrix threshold (input px, epipolar distance). Default 1.0.
    pub fundamental_threshold_px: f64,
    /// Robust estimator confidence. Default 0.999.
    pub confidence: f64,
    /// Robust estimator iteration cap. Default 5000.
    pub max_iters: i32,
    /// Epipolar row tolerance (input px). Default 1.5.
    pub row_tol_px: f64,
    /// Nearest conductor depth for the disparity range (m). Default 0.3.
    pub min_depth_m: f64,
    /// Farthest depth for the disparity range (m). Default 200.
    pub max_depth_m: f64,
    /// Neighbour consistency: reject a match whose disparity differs from the median of its
    /// `neighbours` nearest kept matches by more than this (input px) plus `consistency_frac`
    /// of that median. 0 disables. Default 3.0.
    pub consistency_px: f64,
    /// Relative part of the consistency tolerance (unitless). Default 0.05.
    pub consistency_frac: f64,
    /// Neighbours for the consistency check (count). Default 8.
    pub neighbours: usize,
}

impl Default for RefineConfig {
    fn default() -> Self {
        RefineConfig {
            enabled: true,
            model: Model::Auto,
            robust: Robust::Magsac,
            thresholds_px: vec![1.0, 2.0, 3.0, 5.0],
            fundamental_threshold_px: 1.0,
            confidence: 0.999,
            max_iters: 5000,
            row_tol_px: 1.5,
            min_depth_m: 0.3,
            max_depth_m: 200.0,
            consistency_px: 3.0,
            consistency_frac: 0.05,
            neighbours: 8,
        }
    }
}

impl RefineConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), PipelineError> {
        if self.thresholds_px.is_empty() || self.thresholds_px.len() > 16 {
            return Err(PipelineError::Config { field: "refine.thresholds_px", message: "need 1 to 16 thresholds".into() });
        }
        for &t in &self.thresholds_px {
            check_range("refine.thresholds_px", t, 0.05, 100.0)?;
        }
        check_range("refine.fundamental_threshold_px", self.fundamental_threshold_px, 0.05, 100.0)?;
        check_range("refine.confidence", self.confidence, 0.5, 0.999999)?;
        check_range("refine.max_iters", self.max_iters as f64, 1.0, 1e6)?;
        check_range("refine.row_tol_px", self.row_tol_px, 0.0, 100.0)?;
        check_range("refine.min_depth_m", self.min_depth_m, 1e-3, 1e4)?;
        check_range("refine.max_depth_m", self.max_depth_m, self.min_depth_m, 1e6)?;
        check_range("refine.consistency_px", self.consistency_px, 0.0, 1000.0)?;
        check_range("refine.consistency_frac", self.consistency_frac, 0.0, 10.0)?;
        check_range("refine.neighbours", self.neighbours as f64, 1.0, 100.0)
    }
}

/// The refinement stage with its point buffers.
#[derive(Default)]
pub struct Refiner {
    pl: Vector<Point2f>,
    pr: Vector<Point2f>,
    mask: Mat,
    best_mask: Vec<bool>,
    near: Vec<(f64, f64)>,
}

fn robust_flag(r: Robust, fundamental: bool) -> i32 {
    match (r, fundamental) {
        (Robust::Magsac, _) => calib3d::USAC_MAGSAC,
        (Robust::Ransac, false) => calib3d::RANSAC,
        (Robust::Ransac, true) => calib3d::FM_RANSAC,
        (Robust::Lmeds, false) => calib3d::LMEDS,
        (Robust::Lmeds, true) => calib3d::FM_LMEDS,
    }
}

impl Refiner {
    /// Sets `inliers[i]` for every tentative match `(left[i], right[i])` (working pixels).
    /// `band` is the epipolar band when the pair is rectified; `scale` is `s`.
    pub fn refine(&mut self, cfg: &RefineConfig, band: Option<&Band>, scale: f64, left: &[(f32, f32)], right: &[(f32, f32)], inliers: &mut Vec<bool>) -> Result<(), PipelineError> {
        let n = left.len().min(right.len());
        inliers.clear();
        inliers.resize(n, !cfg.enabled);
        if !cfg.enabled || n == 0 {
            return Ok(());
        }
        let model = match (cfg.model, band) {
            (Model::Auto | Model::Epipolar, Some(_)) => Model::Epipolar,
            (Model::Auto | Model::Epipolar, None) => Model::Fundamental,
            (m, _) => m,
        };
        match (model, band) {
            (Model::Epipolar, Some(b)) => {
                let b = Band { half_px: cfg.row_tol_px * scale, ..*b };
                for i in 0..n {
                    inliers[i] = b.admits(left[i], right[i]);
                }
                if cfg.consistency_px > 0.0 {
                    self.consistency(cfg, &b, scale, left, right, inliers);
                }
            }
            (Model::Homography, _) => self.homography(cfg, scale, left, right, inliers)?,
            _ => self.fundamental(cfg, scale, left, right, inliers)?,
        }
        Ok(())
    }

    fn load(&mut self, left: &[(f32, f32)], right: &[(f32, f32)]) {
        self.pl.clear();
        self.pr.clear();
        for (&(a, b), &(c, d)) in left.iter().zip(right) {
            self.pl.push(Point2f::new(a, b));
            self.pr.push(Point2f::new(c, d));
        }
    }

    fn mask_to(&self, out: &mut [bool]) -> Result<(), PipelineError> {
        if self.mask.empty() {
            out.iter_mut().for_each(|v| *v = false);
            return Ok(());
        }
        let m = self.mask.data_typed::<u8>()?;
        for (o, &v) in out.iter_mut().zip(m) {
            *o = v != 0;
        }
        Ok(())
    }

    fn homography(&mut self, cfg: &RefineConfig, scale: f64, left: &[(f32, f32)], right: &[(f32, f32)], inliers: &mut [bool]) -> Result<(), PipelineError> {
        if left.len() < 4 {
            inliers.iter_mut().for_each(|v| *v = false);
            return Ok(());
        }
        self.load(left, right);
        let t_min = cfg.thresholds_px.iter().cloned().fold(f64::INFINITY, f64::min) * scale;
        let flag = robust_flag(cfg.robust, false);
        let runs: &[f64] = if cfg.robust == Robust::Lmeds { &cfg.thresholds_px[..1] } else { &cfg.thresholds_px };
        let mut best = (0usize, false);
        for &t in runs {
            let h = calib3d::find_homography_ext(&self.pl, &self.pr, flag, t * scale, &mut self.mask, cfg.max_iters, cfg.confidence)?;
            if h.empty() || h.rows() != 3 {
                continue;
            }
            let hm = h.data_typed::<f64>()?;
            // Score every model at the same (smallest) tolerance, so a loose threshold cannot win by looseness.
            let score = left
                .iter()
                .zip(right)
                .filter(|(&(x, y), &(u, v))| {
                    let (x, y) = (x as f64, y as f64);
                    let w = hm[6] * x + hm[7] * y + hm[8];
                    w.abs() > 1e-12 && (((hm[0] * x + hm[1] * y + hm[2]) / w - u as f64).powi(2) + ((hm[3] * x + hm[4] * y + hm[5]) / w - v as f64).powi(2)).sqrt() <= t_min
                })
                .count();
            if !best.1 || score > best.0 {
                best = (score, true);
                self.best_mask.clear();
                self.best_mask.resize(left.len(), false);
                let mut bm = std::mem::take(&mut self.best_mask);
                self.mask_to(&mut bm)?;
                self.best_mask = bm;
            }
        }
        if best.1 {
            inliers.copy_from_slice(&self.best_mask);
        } else {
            inliers.iter_mut().for_each(|v| *v = false);
        }
        Ok(())
    }

    fn fundamental(&mut self, cfg: &RefineConfig, scale: f64, left: &[(f32, f32)], right: &[(f32, f32)], inliers: &mut [bool]) -> Result<(), PipelineError> {
        if left.len() < 8 {
            inliers.iter_mut().for_each(|v| *v = false);
            return Ok(());
        }
        self.load(left, right);
        let flag = robust_flag(cfg.robust, true);
        let f = calib3d::find_fundamental_mat(&self.pl, &self.pr, flag, cfg.fundamental_threshold_px * scale, cfg.confidence, cfg.max_iters, &mut self.mask)?;
        if f.empty() {
            inliers.iter_mut().for_each(|v| *v = false);
            return Ok(());
        }
        self.mask_to(inliers)
    }

    /// Rejects matches whose disparity disagrees with the median of their nearest kept neighbours.
    fn consistency(&mut self, cfg: &RefineConfig, band: &Band, scale: f64, left: &[(f32, f32)], right: &[(f32, f32)], inliers: &mut [bool]) {
        let kept: Vec<(f64, f64, f64)> = (0..inliers.len())
            .filter(|&i| inliers[i])
            .map(|i| {
                let ((ul, vl), (ur, _)) = (band.uv(left[i]), band.uv(right[i]));
                (ul, vl, ul - ur)
            })
            .collect();
        let k = cfg.neighbours.max(1);
        if kept.len() <= k {
            return;
        }
        let mut verdict = Vec::with_capacity(kept.len());
        for (i, &(u, v, d)) in kept.iter().enumerate() {
            self.near.clear();
            self.near.extend(kept.iter().enumerate().filter(|&(j, _)| j != i).map(|(_, &(u2, v2, d2))| ((u2 - u).powi(2) + (v2 - v).powi(2), d2)));
            self.near.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
            let nb = &mut self.near[..k];
            nb.sort_by(|a, b| a.1.total_cmp(&b.1));
            let med = nb[k / 2].1;
            verdict.push((d - med).abs() <= cfg.consistency_px * scale + cfg.consistency_frac * med.abs());
        }
        let mut it = verdict.into_iter();
        for flag in inliers.iter_mut().filter(|f| **f) {
            *flag = it.next().unwrap_or(false);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 60 matches of a known homography plus 20 gross outliers.
    fn planar() -> (Vec<(f32, f32)>, Vec<(f32, f32)>) {
        let (mut l, mut r) = (Vec::new(), Vec::new());
        for i in 0..60 {
            let (x, y) = ((i % 10) as f32 * 37.0 + 11.0, (i / 10) as f32 * 41.0 + 7.0);
            l.push((x, y));
            r.push((1.05 * x + 0.02 * y + 12.0, -0.03 * x + 0.98 * y + 5.0));
        }
        for i in 0..20 {
            l.push(((i * 53 % 370) as f32, (i * 29 % 240) as f32));
            r.push(((i * 97 % 370) as f32, (i * 61 % 240) as f32));
        }
        (l, r)
    }

    #[test]
    fn homography_rejects_injected_outliers() {
        let (l, r) = planar();
        let mut inl = Vec::new();
        for robust in [Robust::Magsac, Robust::Ransac, Robust::Lmeds] {
            let cfg = RefineConfig { model: Model::Homography, robust, ..Default::default() };
            Refiner::default().refine(&cfg, None, 1.0, &l, &r, &mut inl).unwrap();
            assert!(inl[..60].iter().filter(|&&v| v).count() >= 57, "{robust:?} lost inliers");
            assert!(inl[60..].iter().filter(|&&v| v).count() <= 1, "{robust:?} kept outliers");
        }
    }

    #[test]
    fn epipolar_rejects_off_row_out_of_range_and_inconsistent() {
        let band = Band { half_px: 0.0, min_disp: 5.0, max_disp: 60.0, vertical: false };
        let (mut l, mut r) = (Vec::new(), Vec::new());
        for i in 0..40 {
            let x = 100.0 + 10.0 * i as f32;
            l.push((x, 200.0));
            r.push((x - 30.0, 200.2)); // disparity 30, row within tolerance
        }
        l.push((150.0, 200.0));
        r.push((150.0 - 30.0, 205.0)); // off row
        l.push((160.0, 200.0));
        r.push((160.0 - 2.0, 200.0)); // disparity below range
        l.push((170.0, 200.0));
        r.push((170.0 - 50.0, 200.0)); // in range but inconsistent with its neighbours
        let mut inl = Vec::new();
        Refiner::default().refine(&RefineConfig::default(), Some(&band), 1.0, &l, &r, &mut inl).unwrap();
        assert!(inl[..40].iter().all(|&v| v));
        assert_eq!(&inl[40..], &[false, false, false]);
    }

    #[test]
    fn fundamental_needs_eight_points() {
        let (l, r) = planar();
        let mut inl = Vec::new();
        Refiner::default().refine(&RefineConfig::default(), None, 1.0, &l[..5], &r[..5], &mut inl).unwrap();
        assert_eq!(inl, vec![false; 5]);
    }
}
