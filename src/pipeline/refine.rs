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
    /// Rectified pairs: refine each right point along the epipolar line by normalised
    /// cross-correlation of a patch around the left point, to a sub-pixel parabola peak, and put
    /// it on the left point's row. Default true.
    pub subpixel: bool,
    /// Half-size of the correlation patch (px, working image). Default 7 (a 15×15 patch).
    pub patch_half_px: i32,
    /// Search ± this many px around the descriptor match (working image). Default 3.
    pub search_px: i32,
    /// Drop a match whose correlation peak is below this (−1..1). Default 0.5.
    pub min_ncc: f64,
    /// Search ± this many px for a correlation-only candidate (covers the propagated window). Default 8.
    pub fill_search_px: i32,
    /// A correlation-only candidate must reach this correlation peak. Default 0.8.
    pub fill_min_ncc: f64,
    /// Smallest curvature `2·s(0) − s(−1) − s(+1)` of the correlation peak (NCC per px²): a flat
    /// peak (texture running along the epipolar line) cannot locate the match. Default 0.005
    /// (on the lab suite: 0.01 trades 4 points of recall for 1 of precision).
    pub min_peak_curvature: f64,
    /// Uniqueness of the correlation peak along the whole epipolar line (the disparity range):
    /// with ρ₁ the peak and ρ₂ the best other local maximum more than `search_px` from it, keep
    /// the match when √((1 − ρ₁)/(1 − ρ₂)) < this. For zero-mean unit-norm patches
    /// ‖a − b‖² = 2n(1 − ρ), so this is Lowe's ratio test on patch distances; the `general`
    /// preset uses Lowe's 0.75. 0 disables (default): the conductor's texture repeats along it.
    pub uniqueness: f64,
    /// Off-centre windows (Fusiello, Roberto & Trucco 1997, "Efficient stereo with multiple
    /// windowing"): the four correlation patches that have the key point at the middle of an
    /// edge (shifted by `patch_half_px` left, right, up, down) are each matched over the whole
    /// disparity range; a match is dropped when one whose peak reaches `min_ncc` lands more than
    /// `windows_agree_px` from it. Near a depth edge the centred patch and the descriptor see
    /// the nearer surface and take its disparity for a point of the farther one; a patch that
    /// lies on one side of the edge does not. 0 disables (default).
    pub windows_agree_px: f64,
    /// Distinctness of the correlation peak (`flank.rs`): with ρ₂ the best correlation anywhere
    /// on the band's disparity range more than `flank_px` from the peak (its own flanks
    /// included, not only other local maxima as in `uniqueness`), keep the match when
    /// √((1 − ρ₁)/(1 − ρ₂)) < this. 0 disables (default); the `icesight` preset uses Lowe's 0.75.
    pub flank_ratio: f64,
    /// Distance from the peak beyond which the flank test looks (px, working image). Default 2.
    pub flank_px: i64,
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
            subpixel: true,
            patch_half_px: 7,
            search_px: 3,
            min_ncc: 0.5,
            fill_search_px: 8,
            fill_min_ncc: 0.8,
            min_peak_curvature: 0.005,
            uniqueness: 0.0,
            windows_agree_px: 0.0,
            flank_ratio: 0.0,
            flank_px: 2,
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
        check_range("refine.neighbours", self.neighbours as f64, 1.0, 100.0)?;
        check_range("refine.patch_half_px", self.patch_half_px as f64, 1.0, 32.0)?;
        check_range("refine.search_px", self.search_px as f64, 1.0, 64.0)?;
        check_range("refine.min_ncc", self.min_ncc, -1.0, 1.0)?;
        check_range("refine.fill_search_px", self.fill_search_px as f64, 1.0, 64.0)?;
        check_range("refine.fill_min_ncc", self.fill_min_ncc, -1.0, 1.0)?;
        check_range("refine.min_peak_curvature", self.min_peak_curvature, 0.0, 4.0)?;
        check_range("refine.uniqueness", self.uniqueness, 0.0, 1.0)?;
        check_range("refine.windows_agree_px", self.windows_agree_px, 0.0, 100.0)?;
        check_range("refine.flank_ratio", self.flank_ratio, 0.0, 1.0)?;
        check_range("refine.flank_px", self.flank_px as f64, 1.0, 64.0)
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
    kept: Vec<(f64, f64, f64)>,
    verdict: Vec<bool>,
    scores: Vec<f64>,
    flank: super::flank::FlankScratch,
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
    /// `band` is the epipolar band when the pair is rectified; `scale` is `s`; `images` are the
    /// grey working images for the sub-pixel step, which may move `right[i]`; `weak[i]` marks
    /// correlation-only candidates (wider search, stricter peak; must be confirmed by correlation).
    #[allow(clippy::too_many_arguments)]
    pub fn refine(&mut self, cfg: &RefineConfig, band: Option<&Band>, scale: f64, images: Option<(&Mat, &Mat)>, left: &[(f32, f32)], right: &mut [(f32, f32)], weak: &[bool], inliers: &mut Vec<bool>) -> Result<(), PipelineError> {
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
                let mut confirmed = false;
                let correlate = cfg.subpixel || cfg.uniqueness > 0.0 || cfg.windows_agree_px > 0.0 || cfg.flank_ratio > 0.0;
                if let (true, Some((li, ri))) = (correlate, images) {
                    if li.typ() == opencv::core::CV_8UC1 && ri.typ() == opencv::core::CV_8UC1 {
                        subpixel(cfg, &b, li, ri, left, right, weak, &mut self.scores, &mut self.flank)?;
                        confirmed = cfg.subpixel;
                    }
                }
                if !confirmed {
                    // Without correlation a correlation-only candidate has nothing to stand on.
                    for (r, _) in right.iter_mut().zip(weak).filter(|(_, &w)| w) {
                        *r = (f32::NAN, f32::NAN);
                    }
                }
                for i in 0..n {
                    inliers[i] = right[i].0.is_finite() && b.admits(left[i], right[i]);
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
        let Refiner { near, kept, verdict, .. } = self;
        kept.clear();
        kept.extend((0..inliers.len()).filter(|&i| inliers[i]).map(|i| {
            let ((ul, vl), (ur, _)) = (band.uv(left[i]), band.uv(right[i]));
            (ul, vl, ul - ur)
        }));
        let k = cfg.neighbours.max(1);
        if kept.len() <= k {
            return;
        }
        verdict.clear();
        for (i, &(u, v, d)) in kept.iter().enumerate() {
            near.clear();
            near.extend(kept.iter().enumerate().filter(|&(j, _)| j != i).map(|(_, &(u2, v2, d2))| ((u2 - u).powi(2) + (v2 - v).powi(2), d2)));
            near.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
            let nb = &mut near[..k];
            nb.sort_by(|a, b| a.1.total_cmp(&b.1));
            let med = nb[k / 2].1;
            verdict.push((d - med).abs() <= cfg.consistency_px * scale + cfg.consistency_frac * med.abs());
        }
        let mut it = verdict.iter().copied();
        for flag in inliers.iter_mut().filter(|f| **f) {
            *flag = it.next().unwrap_or(false);
        }
    }
}

/// Zero-mean normalised cross-correlation of two `(2h+1)²` patches centred at integer pixels;
/// `None` when a patch leaves the image or is flat.
///
/// The five sums are of integers, taken in integers (at most 65² · 255² < 2³², the largest
/// patch `patch_half_px` allows) and then converted: the same `f64` values as summing in `f64`,
/// which holds every integer below 2⁵³ exactly.
pub(super) fn ncc(a: &[u8], b: &[u8], w: usize, hgt: usize, (ax, ay): (i64, i64), (bx, by): (i64, i64), h: i64) -> Option<f64> {
    let inside = |x: i64, y: i64| x - h >= 0 && y - h >= 0 && x + h < w as i64 && y + h < hgt as i64;
    if !inside(ax, ay) || !inside(bx, by) {
        return None;
    }
    let side = (2 * h + 1) as usize;
    let (mut sa, mut sb, mut saa, mut sbb, mut sab) = (0u32, 0u32, 0u32, 0u32, 0u32);
    for dy in -h..=h {
        let ra = ((ay + dy) as usize) * w + (ax - h) as usize;
        let rb = ((by + dy) as usize) * w + (bx - h) as usize;
        for (&va, &vb) in a[ra..ra + side].iter().zip(&b[rb..rb + side]) {
            let (va, vb) = (va as u32, vb as u32);
            sa += va;
            sb += vb;
            saa += va * va;
            sbb += vb * vb;
            sab += va * vb;
        }
    }
    let (sa, sb, saa, sbb, sab) = (sa as f64, sb as f64, saa as f64, sbb as f64, sab as f64);
    let n = ((2 * h + 1) * (2 * h + 1)) as f64;
    let cov = sab - sa * sb / n;
    let den = ((saa - sa * sa / n) * (sbb - sb * sb / n)).sqrt();
    (den > 1e-6).then(|| cov / den)
}

/// Moves each right point to the correlation peak along the epipolar line through its left
/// point (sub-pixel by a parabola through the peak and its neighbours); NaN when the peak is
/// below `min_ncc` or at the search border, or when the peak fails the uniqueness or the
/// off-centre window test (when on). With `subpixel` off only those two tests run and the point
/// stays where the descriptor put it. `scores` and `flank` are scratch space.
#[allow(clippy::too_many_arguments)]
fn subpixel(cfg: &RefineConfig, band: &Band, li: &Mat, ri: &Mat, left: &[(f32, f32)], right: &mut [(f32, f32)], weak: &[bool], scores: &mut Vec<f64>, flank: &mut super::flank::FlankScratch) -> Result<(), PipelineError> {
    let (w, h) = (li.cols() as usize, li.rows() as usize);
    if ri.cols() as usize != w || ri.rows() as usize != h || !li.is_continuous() || !ri.is_continuous() {
        return Ok(());
    }
    let (a, b) = (li.data_typed::<u8>()?, ri.data_typed::<u8>()?);
    let ph = cfg.patch_half_px as i64;
    for (i, (l, rp)) in left.iter().zip(right.iter_mut()).enumerate() {
        let is_weak = weak.get(i).copied().unwrap_or(false);
        let (r, min_ncc) = if is_weak { (cfg.fill_search_px as i64, cfg.fill_min_ncc) } else { (cfg.search_px as i64, cfg.min_ncc) };
        if !rp.0.is_finite() || !rp.1.is_finite() {
            continue;
        }
        let (lx, ly) = (l.0.round() as i64, l.1.round() as i64);
        let (ul, _) = band.uv(*l);
        let d0 = (ul - band.uv(*rp).0).round() as i64;
        scores.clear();
        for k in -r..=r {
            let d = d0 + k;
            let c = if band.vertical { (lx, ly - d) } else { (lx - d, ly) };
            scores.push(ncc(a, b, w, h, (lx, ly), c, ph).unwrap_or(f64::NEG_INFINITY));
        }
        let (best_k, best) = scores.iter().enumerate().fold((0, f64::NEG_INFINITY), |acc, (i, &v)| if v > acc.1 { (i, v) } else { acc });
        let d_peak = d0 + best_k as i64 - r;
        // With `subpixel` off the checks below still run on the peak, but the point stays put.
        let mut frac = 0.0;
        if cfg.subpixel {
            if best < min_ncc || best_k == 0 || best_k == scores.len() - 1 {
                *rp = (f32::NAN, f32::NAN);
                continue;
            }
            let (s0, s1, s2) = (scores[best_k - 1], best, scores[best_k + 1]);
            let den = s0 - 2.0 * s1 + s2;
            if -den < cfg.min_peak_curvature {
                *rp = (f32::NAN, f32::NAN);
                continue;
            }
            frac = if den.abs() > 1e-12 { (0.5 * (s0 - s2) / den).clamp(-0.5, 0.5) } else { 0.0 };
        } else if !best.is_finite() {
            *rp = (f32::NAN, f32::NAN);
            continue;
        }
        if cfg.uniqueness > 0.0 && !is_weak && !unique(cfg, band, (a, b), (w, h), (lx, ly), d_peak, best) {
            *rp = (f32::NAN, f32::NAN);
            continue;
        }
        if cfg.flank_ratio > 0.0 && !super::flank::distinct(cfg, band, (a, b), (w, h), (lx, ly), d_peak, best, flank) {
            *rp = (f32::NAN, f32::NAN);
            continue;
        }
        if cfg.windows_agree_px > 0.0 && !is_weak && !windows_agree(cfg, band, (a, b), (w, h), (lx, ly), d_peak) {
            *rp = (f32::NAN, f32::NAN);
            continue;
        }
        if !cfg.subpixel {
            continue;
        }
        // Disparity of the integer left pixel, applied at the key point's exact position.
        let d = d_peak as f64 + frac;
        *rp = if band.vertical { (l.0, (l.1 as f64 - d) as f32) } else { ((l.0 as f64 - d) as f32, l.1) };
    }
    Ok(())
}

/// The uniqueness test of [`RefineConfig::uniqueness`]: scans the NCC of the left patch at
/// `(lx, ly)` over every integer disparity of the band and compares the peak `best` (at `d_peak`)
/// with the best other local maximum farther than `search_px` from it.
fn unique(cfg: &RefineConfig, band: &Band, (a, b): (&[u8], &[u8]), (w, h): (usize, usize), (lx, ly): (i64, i64), d_peak: i64, best: f64) -> bool {
    let ph = cfg.patch_half_px as i64;
    let (lo, hi) = band_disparities(band, w, h);
    let at = |d: i64| {
        let c = if band.vertical { (lx, ly - d) } else { (lx - d, ly) };
        ncc(a, b, w, h, (lx, ly), c, ph).unwrap_or(f64::NEG_INFINITY)
    };
    let (mut prev, mut cur) = (f64::NEG_INFINITY, at(lo));
    let mut second = f64::NEG_INFINITY;
    for d in lo..=hi {
        let next = if d < hi { at(d + 1) } else { f64::NEG_INFINITY };
        if (d - d_peak).abs() > cfg.search_px as i64 && cur >= prev && cur >= next && cur > second {
            second = cur;
        }
        (prev, cur) = (cur, next);
    }
    distinct_from(best, second, cfg.uniqueness)
}

/// The integer disparities of `band` that can lie inside a `w`×`h` image.
pub(super) fn band_disparities(band: &Band, w: usize, h: usize) -> (i64, i64) {
    let along = if band.vertical { h } else { w } as f64;
    (band.min_disp.max(-along).floor() as i64, band.max_disp.min(along).ceil() as i64)
}

/// Lowe's ratio on patch distances (‖a − b‖² = 2n(1 − ρ)): the peak `best` is distinct from
/// the runner-up `second` when √((1 − best)/(1 − second)) < `ratio`; with no runner-up (−∞)
/// nothing says otherwise.
pub(super) fn distinct_from(best: f64, second: f64, ratio: f64) -> bool {
    if !second.is_finite() {
        return true;
    }
    if second >= best {
        return false;
    }
    ((1.0 - best).max(0.0) / (1.0 - second).max(1e-12)).sqrt() < ratio
}

/// The best integer disparity over the band of the left patch centred at `(x, y)`, with its
/// NCC; `None` when the patch leaves the image or is flat everywhere.
fn best_over_band(cfg: &RefineConfig, band: &Band, (a, b): (&[u8], &[u8]), (w, h): (usize, usize), (x, y): (i64, i64)) -> Option<(i64, f64)> {
    let (lo, hi) = band_disparities(band, w, h);
    let mut best: Option<(i64, f64)> = None;
    for d in lo..=hi {
        let c = if band.vertical { (x, y - d) } else { (x - d, y) };
        if let Some(v) = ncc(a, b, w, h, (x, y), c, cfg.patch_half_px as i64) {
            if best.map_or(true, |(_, bv)| v > bv) {
                best = Some((d, v));
            }
        }
    }
    best
}

/// The off-centre window test of [`RefineConfig::windows_agree_px`] for the match of left
/// pixel `(lx, ly)` at integer disparity `d_peak`.
fn windows_agree(cfg: &RefineConfig, band: &Band, img: (&[u8], &[u8]), size: (usize, usize), (lx, ly): (i64, i64), d_peak: i64) -> bool {
    let ph = cfg.patch_half_px as i64;
    [(-ph, 0), (ph, 0), (0, -ph), (0, ph)].into_iter().all(|(dx, dy)| match best_over_band(cfg, band, img, size, (lx + dx, ly + dy)) {
        Some((d, v)) if v >= cfg.min_ncc => ((d - d_peak).abs() as f64) <= cfg.windows_agree_px,
        _ => true,
    })
}

#[cfg(test)]
mod tests;
