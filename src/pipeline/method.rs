//! The named methods and the [`Pipeline`] that runs a [`PipelineConfig`] on a stereo pair.
//!
//! `orb`, `sift`: the detector on the raw image; `orb2`: enhance + crop + ORB; `paper`: the full
//! chain of Nusantika et al. (colour enhancement, crop, ORB ∪ SIFT, multi-threshold MAGSAC
//! homography). The baselines share the paper's refinement so the comparison isolates the earlier
//! stages. `icesight`: rectify, grey at s = 0.5, crop to the conductor (detection masked to its
//! inside, a correlation patch's reach off each silhouette that crosses the epipolar lines),
//! CLAHE + wavelet on the crop only, SIFT, ratio-test matching in the epipolar band, a
//! second pass in a disparity window propagated from the first, sub-pixel correlation along the
//! epipolar line, neighbour-consistency of disparity; a fundamental matrix on raw pairs.
//! `general`: rectified pairs that are not a conductor view (no crop, s = 1, SIFT in the epipolar
//! band) with the stages that make kept matches right: mutual best match, uniqueness of the
//! correlation peak along the epipolar line, sub-pixel refinement, agreement of off-centre
//! windows (depth edges), neighbour disparity consensus.

use super::crop::{CropConfig, Cropper};
use super::enhance::{EnhanceConfig, Enhancer};
use super::features::{Detector, FeatureConfig, FeatureSet, Features};
use super::geometry::Geometry;
use super::matching::{Band, MatchConfig, Matcher, Tentative, NO_KEYPOINT};
use super::preprocess::{check_input, unscale, Channels, PreprocessConfig, Preprocessor};
use super::refine::{Model, RefineConfig, Refiner};
use super::{ms_since, Match, MatchResult, PipelineError};
use opencv::core::{Mat, Rect};
use opencv::imgproc;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// A named composition of the stages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// ORB on the raw image.
    Orb,
    /// SIFT on the raw image.
    Sift,
    /// Enhancement + crop + ORB.
    Orb2,
    /// The paper's full chain with homography refinement.
    Paper,
    /// icesight's default (epipolar geometry).
    Icesight,
    /// Rectified pairs of general scenes (no conductor): full frame, epipolar band, mutual best
    /// match, correlation uniqueness, sub-pixel refinement, off-centre windows, disparity consensus.
    General,
}

impl Method {
    /// Every method, in table order.
    pub const ALL: [Method; 6] = [Method::Orb, Method::Sift, Method::Orb2, Method::Paper, Method::Icesight, Method::General];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Method::Orb => "orb",
            Method::Sift => "sift",
            Method::Orb2 => "orb2",
            Method::Paper => "paper",
            Method::Icesight => "icesight",
            Method::General => "general",
        }
    }

    /// True when the method matches on rectified images (rows correspond) when a calibration
    /// is given; the others fit their model to the raw pair, as the paper does.
    pub fn rectifies(self) -> bool {
        matches!(self, Method::Icesight | Method::General)
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Every stage's settings: the `[pipeline]` section of a board file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    /// Colour conversion and resize.
    pub preprocess: PreprocessConfig,
    /// Enhancement chain.
    pub enhance: EnhanceConfig,
    /// Conductor crop.
    pub crop: CropConfig,
    /// Key points.
    pub features: FeatureConfig,
    /// Matching.
    pub matching: MatchConfig,
    /// Refinement.
    pub refine: RefineConfig,
    /// Crop the preprocessed image and enhance only the crop (fast, icesight); false enhances the
    /// whole frame and crops the result (the paper's order). Default true.
    pub crop_first: bool,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig::preset(Method::Icesight)
    }
}

/// The `general` preset's correlation uniqueness ratio (see [`RefineConfig::uniqueness`]).
pub const GENERAL_UNIQUENESS: f64 = 0.75;

/// The `general` preset's off-centre window agreement (px, see [`RefineConfig::windows_agree_px`]):
/// issue 3's 2 px, the accuracy a match is judged correct by.
pub const GENERAL_WINDOWS_AGREE_PX: f64 = 2.0;

/// The `icesight` preset's distinctness of the correlation peak (see [`RefineConfig::flank_ratio`]):
/// Lowe's 0.75 on patch distances.
pub const ICESIGHT_FLANK_RATIO: f64 = 0.75;

/// The `icesight` preset's narrowest working width of the located conductor (px): two
/// correlation patches across (`refine.patch_half_px` 7: 2 × 15 px), so that a patch around a
/// key point inside the mask lies mostly on the conductor. On `eval --random` seeds 1–60 (lab):
/// one patch (15 px) gave 7 of 34 pairs with ≥ 30 true conductor matches and pooled precision
/// 0.952, two 9 of 34 and 0.970, full size always 8 of 34 and 0.982 at twice the time.
pub const ICESIGHT_MIN_WIDTH_PX: f64 = 30.0;

/// Names accepted by [`PipelineConfig::set_stage`].
pub const STAGE_NAMES: [&str; 21] = ["preprocess", "enhance", "msr", "clahe", "unsharp", "wavelet", "bilateral", "guided", "crop", "features", "matching", "refine", "mutual", "uniqueness", "subpixel", "consensus", "windows", "flank", "lines", "min_width", "limb"];

impl PipelineConfig {
    /// The settings of a named method. The stage structs' defaults are icesight's choices; the
    /// other methods state theirs here.
    pub fn preset(method: Method) -> PipelineConfig {
        let full = PreprocessConfig { scale: 1.0, ..PreprocessConfig::default() };
        let off = EnhanceConfig { enabled: false, ..EnhanceConfig::default() };
        // The paper's crop: the threshold component's bounding box, unmasked.
        let bbox_crop = CropConfig { mask_features: false, lines: false, ..CropConfig::default() };
        let base = PipelineConfig {
            preprocess: full.clone(),
            enhance: off,
            crop: CropConfig { enabled: false, ..bbox_crop.clone() },
            features: FeatureConfig::opencv(Detector::Orb),
            matching: MatchConfig { guided: false, ..MatchConfig::default() },
            refine: RefineConfig { model: Model::Homography, ..RefineConfig::default() },
            crop_first: false,
        };
        match method {
            Method::Orb => base,
            Method::Sift => PipelineConfig { features: FeatureConfig::opencv(Detector::Sift), ..base },
            Method::Orb2 => PipelineConfig { enhance: EnhanceConfig::paper(), crop: bbox_crop, ..base },
            Method::Paper => PipelineConfig {
                preprocess: PreprocessConfig { grey: false, ..full },
                enhance: EnhanceConfig::paper(),
                crop: bbox_crop,
                features: FeatureConfig::opencv(Detector::Hybrid),
                ..base
            },
            Method::Icesight => PipelineConfig {
                preprocess: PreprocessConfig::default(),
                enhance: EnhanceConfig::default(),
                crop: CropConfig { lines: true, lines_min_width_px: ICESIGHT_MIN_WIDTH_PX, lines_patch_clear_px: RefineConfig::default().patch_half_px as f64, ..CropConfig::default() },
                features: FeatureConfig::default(),
                matching: MatchConfig::default(),
                refine: RefineConfig { flank_ratio: ICESIGHT_FLANK_RATIO, ..RefineConfig::default() },
                crop_first: true,
            },
            Method::General => PipelineConfig {
                preprocess: PreprocessConfig { scale: 1.0, ..PreprocessConfig::default() },
                enhance: EnhanceConfig { enabled: false, ..EnhanceConfig::default() },
                crop: CropConfig { enabled: false, ..CropConfig::default() },
                features: FeatureConfig { max_per_image: 4000, ..FeatureConfig::default() },
                // No propagation or fill: they predict a disparity from the neighbours, which holds
                // on one conductor and excludes true partners across the depth edges of a scene.
                matching: MatchConfig { cross_check: true, propagate: false, fill: false, ..MatchConfig::default() },
                refine: RefineConfig { uniqueness: GENERAL_UNIQUENESS, windows_agree_px: GENERAL_WINDOWS_AGREE_PX, ..RefineConfig::default() },
                crop_first: true,
            },
        }
    }

    /// Checks every stage's values.
    pub fn validate(&self) -> Result<(), PipelineError> {
        self.preprocess.validate()?;
        self.enhance.validate()?;
        self.crop.validate()?;
        self.features.validate()?;
        self.matching.validate()?;
        self.refine.validate()
    }

    /// Switches one stage (see [`STAGE_NAMES`]) on or off.
    pub fn set_stage(&mut self, name: &str, on: bool) -> Result<(), PipelineError> {
        let e = &mut self.enhance;
        let flag = match name {
            "preprocess" => &mut self.preprocess.enabled,
            "enhance" => &mut e.enabled,
            "msr" => &mut e.msr.enabled,
            "clahe" => &mut e.clahe.enabled,
            "unsharp" => &mut e.unsharp.enabled,
            "wavelet" => &mut e.wavelet.enabled,
            "bilateral" => &mut e.bilateral.enabled,
            "guided" => &mut e.guided.enabled,
            "crop" => &mut self.crop.enabled,
            "features" => &mut self.features.enabled,
            "matching" => &mut self.matching.enabled,
            "refine" => &mut self.refine.enabled,
            "mutual" => &mut self.matching.cross_check,
            "subpixel" => &mut self.refine.subpixel,
            "lines" => &mut self.crop.lines,
            "uniqueness" | "consensus" | "windows" | "flank" | "min_width" | "limb" => {
                let patch_px = self.refine.patch_half_px as f64;
                let (field, default) = match name {
                    "limb" => (&mut self.crop.lines_patch_clear_px, patch_px),
                    "uniqueness" => (&mut self.refine.uniqueness, GENERAL_UNIQUENESS),
                    "flank" => (&mut self.refine.flank_ratio, ICESIGHT_FLANK_RATIO),
                    "min_width" => (&mut self.crop.lines_min_width_px, ICESIGHT_MIN_WIDTH_PX),
                    "windows" => (&mut self.refine.windows_agree_px, GENERAL_WINDOWS_AGREE_PX),
                    _ => (&mut self.refine.consistency_px, RefineConfig::default().consistency_px),
                };
                // A switched-on stage with no value takes its preset's (general, or icesight's for
                // flank and min_width; limb the correlation patch's half-size).
                *field = match (on, *field > 0.0) {
                    (false, _) => 0.0,
                    (true, true) => *field,
                    (true, false) => default,
                };
                return Ok(());
            }
            _ => return Err(PipelineError::Config { field: "stage", message: format!("unknown stage {name:?}; known: {}", STAGE_NAMES.join(", ")) }),
        };
        *flag = on;
        if on && !matches!(name, "preprocess" | "crop" | "lines" | "features" | "matching" | "refine" | "mutual" | "subpixel") {
            e.enabled = true;
        }
        Ok(())
    }
}

fn add(sum: &mut [f64; 6], v: [f64; 6]) {
    for (s, v) in sum.iter_mut().zip(v) {
        *s += v;
    }
}

/// The pipeline with every buffer it needs, created once and reused for every pair.
pub struct Pipeline {
    cfg: PipelineConfig,
    method: Option<Method>,
    pre: Preprocessor,
    enh: Enhancer,
    cropper: Cropper,
    feats: Features,
    matcher: Matcher,
    refiner: Refiner,
    rect: [Mat; 2],
    work: [Mat; 2],
    enhanced: [Mat; 2],
    cropped: [Mat; 2],
    grey: [Mat; 2],
    sets: [FeatureSet; 2],
    tentative: Vec<Tentative>,
    pl: Vec<(f32, f32)>,
    pr: Vec<(f32, f32)>,
    weak: Vec<bool>,
    inliers: Vec<bool>,
    /// The working scale of the last run (`preprocess.scale`, or larger for a narrow conductor).
    scale: f64,
}

impl Pipeline {
    /// A pipeline for a named method.
    pub fn for_method(method: Method) -> Result<Pipeline, PipelineError> {
        let mut p = Pipeline::new(PipelineConfig::preset(method))?;
        p.method = Some(method);
        Ok(p)
    }

    /// A pipeline for explicit settings (checked).
    pub fn new(cfg: PipelineConfig) -> Result<Pipeline, PipelineError> {
        cfg.validate()?;
        Ok(Pipeline {
            cfg,
            method: None,
            pre: Preprocessor::default(),
            enh: Enhancer::default(),
            cropper: Cropper::default(),
            feats: Features::default(),
            matcher: Matcher::default(),
            refiner: Refiner::default(),
            rect: Default::default(),
            work: Default::default(),
            enhanced: Default::default(),
            cropped: Default::default(),
            grey: Default::default(),
            sets: Default::default(),
            tentative: Vec::new(),
            pl: Vec::new(),
            pr: Vec::new(),
            weak: Vec::new(),
            inliers: Vec::new(),
            scale: 1.0,
        })
    }

    /// Labels results with a method name (for a custom config derived from a preset).
    pub fn with_method(mut self, method: Method) -> Pipeline {
        self.method = Some(method);
        self
    }

    /// The settings in use.
    pub fn config(&self) -> &PipelineConfig {
        &self.cfg
    }

    /// The last run's kept matches in the rectified frame (unscaled), as
    /// `[x_left, y_left, x_right, y_right]`, appended to `out`.
    pub fn kept_rectified(&self, out: &mut Vec<[f64; 4]>) {
        let s = self.scale;
        for (k, &keep) in self.inliers.iter().enumerate() {
            let (Some(l), Some(r)) = (self.pl.get(k), self.pr.get(k)) else { continue };
            if keep && l.0.is_finite() && r.0.is_finite() && r.1.is_finite() {
                out.push([unscale(l.0 as f64, s), unscale(l.1 as f64, s), unscale(r.0 as f64, s), unscale(r.1 as f64, s)]);
            }
        }
    }

    /// Runs the pipeline on one pair (8-bit BGR or grey images of the same size).
    pub fn run(&mut self, left: &Mat, right: &Mat, geom: &Geometry) -> Result<MatchResult, PipelineError> {
        let mut out = MatchResult::default();
        self.run_into(left, right, geom, &mut out)?;
        Ok(out)
    }

    /// As [`Pipeline::run`], writing into `out` and reusing its allocations.
    pub fn run_into(&mut self, left: &Mat, right: &Mat, geom: &Geometry, out: &mut MatchResult) -> Result<(), PipelineError> {
        let t0 = Instant::now();
        out.clear();
        out.method = self.method;
        check_pair(left, right)?;
        let mut rect = std::mem::take(&mut self.rect);
        let res = match geom {
            Geometry::Calibrated(r) => {
                let t = Instant::now();
                let [rl, rr] = &mut rect;
                let res = r.remap_pair(left, right, rl, rr);
                out.timings.rectify_ms = ms_since(t);
                res.and_then(|()| self.run_on(&rect[0], &rect[1], geom, out))
            }
            _ => self.run_on(left, right, geom, out),
        };
        self.rect = rect;
        out.timings.total_ms = ms_since(t0);
        res
    }

    /// As [`Pipeline::run_into`] with a calibrated `geom`, on a pair the caller has already
    /// rectified with it (so that the measurement can share the remap and run alongside).
    pub fn run_rectified_into(&mut self, left: &Mat, right: &Mat, geom: &Geometry, out: &mut MatchResult) -> Result<(), PipelineError> {
        let t0 = Instant::now();
        out.clear();
        out.method = self.method;
        check_pair(left, right)?;
        let res = self.run_on(left, right, geom, out);
        out.timings.total_ms = ms_since(t0);
        res
    }

    /// Every stage after rectification, on the pair the stages work on.
    fn run_on(&mut self, left: &Mat, right: &Mat, geom: &Geometry, out: &mut MatchResult) -> Result<(), PipelineError> {
        let cfg = &self.cfg;
        let mut pre_cfg = cfg.preprocess.clone();
        let mut s = cfg.preprocess.effective_scale();
        let min_w = cfg.crop.lines_min_width_px;
        // The left image preprocessed at the working scale and just located by the crop (its
        // channel order), when the width check leaves the scale as it was.
        let mut left_ready: Option<Channels> = None;
        if cfg.crop.enabled && cfg.crop.lines && min_w > 0.0 && s < 1.0 {
            // A conductor narrower than the correlation patch at this scale has too few key
            // points and patches that lie mostly on the background: work this pair at the
            // scale that makes it `min_w` wide (at most full size).
            let t = Instant::now();
            let ch = self.pre.apply(&pre_cfg, left, &mut self.work[0])?;
            out.timings.preprocess_ms += ms_since(t);
            let t = Instant::now();
            let width = self.cropper.located_width(&cfg.crop, &self.work[0])?;
            out.timings.crop_ms += ms_since(t);
            if let Some(w) = width.filter(|&w| w > 0.0 && w < min_w) {
                s = (s * min_w / w).min(1.0);
                pre_cfg.scale = s;
            } else {
                left_ready = Some(ch);
            }
        }
        self.scale = s;
        self.cropper.set_epipolar(geom.is_rectified().then(|| geom.is_vertical()));
        let inputs: [&Mat; 2] = [left, right];
        for (side, &input) in inputs.iter().enumerate() {
            let ready = if side == 0 { left_ready.take() } else { None };
            let ch = match ready {
                // The same conversion of the same image at the same scale: the same pixels.
                Some(ch) => ch,
                None => {
                    let t = Instant::now();
                    let ch = self.pre.apply(&pre_cfg, input, &mut self.work[side])?;
                    out.timings.preprocess_ms += ms_since(t);
                    ch
                }
            };
            let enhance = cfg.enhance.any();
            let masked;
            let (crop, img): (Rect, &Mat) = if cfg.crop_first || !enhance {
                let t = Instant::now();
                let c = match (side, ready) {
                    // The bands the width check located in this very image.
                    (0, Some(_)) => self.cropper.find_left_again(&cfg.crop, &self.work[0], s)?,
                    _ => self.cropper.find_side(&cfg.crop, &self.work[side], s, side == 1)?,
                };
                masked = c.masked;
                let crop = c.rect;
                out.timings.crop_ms += ms_since(t);
                if enhance {
                    let t = Instant::now();
                    Mat::roi(&self.work[side], crop)?.copy_to(&mut self.cropped[side])?;
                    self.enh.apply(&cfg.enhance, &self.cropped[side], &mut self.enhanced[side], s, ch)?;
                    out.timings.enhance_ms += ms_since(t);
                    add(&mut out.timings.enhance_stages_ms, self.enh.stage_ms());
                    (crop, &self.enhanced[side])
                } else {
                    Mat::roi(&self.work[side], crop)?.copy_to(&mut self.cropped[side])?;
                    (crop, &self.cropped[side])
                }
            } else {
                let t = Instant::now();
                self.enh.apply(&cfg.enhance, &self.work[side], &mut self.enhanced[side], s, ch)?;
                out.timings.enhance_ms += ms_since(t);
                add(&mut out.timings.enhance_stages_ms, self.enh.stage_ms());
                let t = Instant::now();
                let c = self.cropper.find_side(&cfg.crop, &self.enhanced[side], s, side == 1)?;
                masked = c.masked;
                let crop = c.rect;
                out.timings.crop_ms += ms_since(t);
                Mat::roi(&self.enhanced[side], crop)?.copy_to(&mut self.cropped[side])?;
                (crop, &self.cropped[side])
            };
            let r = [crop.x, crop.y, crop.width, crop.height];
            if side == 0 {
                out.crop_left = r;
            } else {
                out.crop_right = r;
            }
            let t = Instant::now();
            let grey_img: &Mat = if img.channels() == 1 {
                img
            } else {
                let code = if ch == Channels::Rgb { imgproc::COLOR_RGB2GRAY } else { imgproc::COLOR_BGR2GRAY };
                imgproc::cvt_color(img, &mut self.grey[side], code, 0)?;
                &self.grey[side]
            };
            let mask = masked.then(|| self.cropper.mask());
            self.feats.detect(&cfg.features, grey_img, mask, (crop.x, crop.y), &mut self.sets[side])?;
            out.timings.features_ms += ms_since(t);
        }

        let band = geom.is_rectified().then(|| {
            let (lo, hi) = geom.disparity_window(cfg.refine.min_depth_m, cfg.refine.max_depth_m);
            Band { half_px: cfg.matching.band_px, min_disp: lo * s, max_disp: hi * s, vertical: geom.is_vertical() }
        });
        let t = Instant::now();
        let [sl, sr] = &self.sets;
        match (&band, cfg.matching.guided) {
            (Some(b), true) => self.matcher.match_band(&cfg.matching, b, sl, sr, &mut self.tentative)?,
            _ => self.matcher.match_all(&cfg.matching, sl, sr, &mut self.tentative)?,
        }
        out.timings.matching_ms = ms_since(t);

        let t = Instant::now();
        self.pl.clear();
        self.pr.clear();
        self.weak.clear();
        for m in &self.tentative {
            self.pl.push(sl.point(m.left as usize).unwrap_or((f32::NAN, f32::NAN)));
            self.pr.push(m.hint);
            self.weak.push(m.right == NO_KEYPOINT);
        }
        let images = (self.work[0].channels() == 1).then_some((&self.work[0], &self.work[1]));
        self.refiner.refine(&cfg.refine, band.as_ref(), s, images, &self.pl, &mut self.pr, &self.weak, &mut self.inliers)?;
        out.timings.refine_ms = ms_since(t);

        let to_input = |p: (f32, f32), left: bool| {
            let (x, y) = (unscale(p.0 as f64, s), unscale(p.1 as f64, s));
            let (x, y) = if left { geom.left_to_input(x, y) } else { geom.right_to_input(x, y) };
            [x, y]
        };
        out.keypoints_left.extend((0..sl.len()).filter_map(|i| sl.point(i)).map(|p| to_input(p, true)));
        out.keypoints_right.extend((0..sr.len()).filter_map(|i| sr.point(i)).map(|p| to_input(p, false)));
        for (k, m) in self.tentative.iter().enumerate() {
            let Some(l) = out.keypoints_left.get(m.left as usize).copied() else { continue };
            // The refined right point when refinement moved it (sub-pixel), else the key point.
            let r = match self.pr.get(k) {
                Some(p) if p.0.is_finite() && p.1.is_finite() => to_input(*p, false),
                _ => match out.keypoints_right.get(m.right as usize) {
                    Some(r) => *r,
                    None => [f64::NAN, f64::NAN],
                },
            };
            out.matches.push(Match { left: l, right: r, left_index: m.left, right_index: m.right, distance: m.distance, inlier: self.inliers.get(k).copied().unwrap_or(false) });
        }
        Ok(())
    }
}

/// Both images usable and of one size.
fn check_pair(left: &Mat, right: &Mat) -> Result<(), PipelineError> {
    check_input("left", left)?;
    check_input("right", right)?;
    if left.size()? != right.size()? {
        return Err(PipelineError::SizeMismatch { left_w: left.cols(), left_h: left.rows(), right_w: right.cols(), right_h: right.rows() });
    }
    Ok(())
}
