//! Stage 4 (paper §3.4): key points and descriptors, ORB (Rublee et al. 2011), SIFT (Lowe 2004)
//! or their union ("hybrid", the paper's choice), capped per image.

use super::{check_range, PipelineError};
use opencv::core::{self, KeyPoint, Mat, Ptr, Vector};
use opencv::features2d::{self, KeyPointsFilter, ORB, SIFT};
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

/// Which detector(s) to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Detector {
    /// ORB only (binary descriptors, Hamming distance).
    Orb,
    /// SIFT only (float descriptors, L2 distance).
    Sift,
    /// Both; each set is matched with its own norm and the matches are joined.
    Hybrid,
}

/// Settings of the feature stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FeatureConfig {
    /// Run detection; off = no key points (the pair yields no matches). Default true.
    pub enabled: bool,
    /// Detector(s). Default SIFT (icesight: on the lab suite it beat the hybrid set, whose ORB
    /// corners crowd the conductor with poorly repeatable points); the paper's preset uses hybrid.
    pub detector: Detector,
    /// ORB `nfeatures` (count). Default 3000.
    pub orb_features: i32,
    /// ORB FAST threshold (grey levels). Default 20 (OpenCV's).
    pub orb_fast_threshold: i32,
    /// ORB pyramid levels. Default 8 (OpenCV's).
    pub orb_levels: i32,
    /// ORB pyramid scale factor. Default 1.2 (OpenCV's).
    pub orb_scale_factor: f64,
    /// SIFT contrast threshold (unitless, OpenCV's). Default 0.005 (icesight: the ice texture is
    /// faint, and low light leaves little contrast); OpenCV's and the paper's 0.04 in their presets.
    pub sift_contrast_threshold: f64,
    /// SIFT edge threshold (OpenCV's). Default 10.
    pub sift_edge_threshold: f64,
    /// Cap on key points per image over all detectors, strongest kept (count). Default 800
    /// (icesight: fewer, stronger points are more repeatable); 4000 in the other presets.
    pub max_per_image: i32,
    /// Hybrid only: describe the ORB key points with SIFT too, so that every key point lives in
    /// one descriptor space and any left point can match any right one (icesight). Default false
    /// (the paper: ORB with ORB, SIFT with SIFT).
    pub sift_describes_all: bool,
    /// Support size given to ORB key points described by SIFT (px, working image). Default 12.
    pub orb_sift_size_px: f32,
    /// ORB key points closer than this to a SIFT key point are dropped as duplicates (px). Default 1.5.
    pub duplicate_px: f32,
    /// Detect and describe on a copy of the image resized by this factor, key points mapped back
    /// (unitless, 0.25–1). SIFT doubles its input first, so 0.5 skips that finest octave: about a
    /// quarter of the time and of the scale space's memory, a quarter of the key points (lab
    /// pairs: 106 instead of 482, precision unchanged). Default 1 (a board's knob for a slow box).
    pub detect_scale: f64,
}

impl Default for FeatureConfig {
    fn default() -> Self {
        FeatureConfig {
            enabled: true,
            detector: Detector::Sift,
            orb_features: 3000,
            orb_fast_threshold: 20,
            orb_levels: 8,
            orb_scale_factor: 1.2,
            sift_contrast_threshold: 0.005,
            sift_edge_threshold: 10.0,
            max_per_image: 800,
            sift_describes_all: false,
            orb_sift_size_px: 12.0,
            duplicate_px: 1.5,
            detect_scale: 1.0,
        }
    }
}

impl FeatureConfig {
    /// OpenCV's detector defaults with a given detector, capped at 4000: the paper and baselines.
    pub fn opencv(detector: Detector) -> FeatureConfig {
        FeatureConfig { detector, sift_contrast_threshold: 0.04, max_per_image: 4000, ..FeatureConfig::default() }
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<(), PipelineError> {
        check_range("features.orb_features", self.orb_features as f64, 1.0, 100_000.0)?;
        check_range("features.orb_fast_threshold", self.orb_fast_threshold as f64, 1.0, 255.0)?;
        check_range("features.orb_levels", self.orb_levels as f64, 1.0, 16.0)?;
        check_range("features.orb_scale_factor", self.orb_scale_factor, 1.01, 2.0)?;
        check_range("features.sift_contrast_threshold", self.sift_contrast_threshold, 0.0, 1.0)?;
        check_range("features.sift_edge_threshold", self.sift_edge_threshold, 1.0, 100.0)?;
        check_range("features.max_per_image", self.max_per_image as f64, 1.0, 100_000.0)?;
        check_range("features.orb_sift_size_px", self.orb_sift_size_px as f64, 1.0, 200.0)?;
        check_range("features.duplicate_px", self.duplicate_px as f64, 0.0, 50.0)?;
        check_range("features.detect_scale", self.detect_scale, 0.25, 1.0)
    }

    fn runs_orb(&self) -> bool {
        matches!(self.detector, Detector::Orb | Detector::Hybrid)
    }

    fn runs_sift(&self) -> bool {
        matches!(self.detector, Detector::Sift | Detector::Hybrid)
    }
}

/// Key points and descriptors of one image; ORB first, then SIFT, in one index space.
#[derive(Default)]
pub struct FeatureSet {
    /// ORB key points (working-image pixels).
    pub orb_kp: Vector<KeyPoint>,
    /// ORB descriptors, one 32-byte row per key point.
    pub orb_desc: Mat,
    /// SIFT key points (working-image pixels).
    pub sift_kp: Vector<KeyPoint>,
    /// SIFT descriptors, one 128-float row per key point.
    pub sift_desc: Mat,
}

impl FeatureSet {
    /// Total key points.
    pub fn len(&self) -> usize {
        self.orb_kp.len() + self.sift_kp.len()
    }

    /// True when there are no key points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Position of key point `i` in the joint index space (ORB first).
    pub fn point(&self, i: usize) -> Option<(f32, f32)> {
        let kp = if i < self.orb_kp.len() { self.orb_kp.get(i) } else { self.sift_kp.get(i - self.orb_kp.len()) };
        kp.ok().map(|k| (k.pt().x, k.pt().y))
    }

    /// Empties both sets, keeping their buffers.
    pub fn clear(&mut self) {
        self.orb_kp.clear();
        self.sift_kp.clear();
    }
}

/// The settings an ORB detector was created with (recreated when they change).
type OrbKey = (i32, i32, i32, u64);

/// The feature stage: detectors created once, reused.
#[derive(Default)]
pub struct Features {
    orb: Option<(Ptr<ORB>, OrbKey)>,
    sift: Option<(Ptr<SIFT>, (u64, u64))>,
    sorted: Vec<(f32, f32)>,
    order: Vec<(f32, usize)>,
    kept_desc: Mat,
    small: Mat,
    small_mask: Mat,
}

/// Appends to `dst` the key points of `src` farther than `min_px` from every point of `dst`,
/// re-sized to `size` and put at octave 0 (so SIFT describes them at its base scale).
fn merge_into(dst: &mut Vector<KeyPoint>, src: &Vector<KeyPoint>, size: f32, min_px: f32, sorted: &mut Vec<(f32, f32)>) -> Result<(), PipelineError> {
    sorted.clear();
    sorted.extend(dst.iter().map(|k| (k.pt().x, k.pt().y)));
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let r2 = min_px * min_px;
    for mut k in src.iter() {
        let p = k.pt();
        let start = sorted.partition_point(|q| q.0 < p.x - min_px);
        let dup = sorted[start..].iter().take_while(|q| q.0 <= p.x + min_px).any(|q| (q.0 - p.x).powi(2) + (q.1 - p.y).powi(2) < r2);
        if !dup {
            k.set_size(size);
            k.set_octave(0);
            dst.push(k);
        }
    }
    Ok(())
}

/// Moves every key point by `(dx, dy)` (crop offset → working image).
fn shift(kps: &mut Vector<KeyPoint>, dx: f32, dy: f32) -> Result<(), PipelineError> {
    for i in 0..kps.len() {
        let mut k = kps.get(i)?;
        let p = k.pt();
        k.set_pt(core::Point2f::new(p.x + dx, p.y + dy));
        kps.set(i, k)?;
    }
    Ok(())
}

impl Features {
    /// Detects and describes key points of a grey image (an ROI is fine) into `out`;
    /// key points are moved by `offset` (the ROI's origin) into working-image pixels.
    /// `mask` (same size as `grey`, 255 = detect) restricts where key points may lie.
    pub fn detect(&mut self, cfg: &FeatureConfig, grey: &Mat, mask: Option<&Mat>, offset: (i32, i32), out: &mut FeatureSet) -> Result<(), PipelineError> {
        let no_mask = Mat::default();
        let mask: &Mat = match mask {
            Some(m) if m.size()? == grey.size()? => m,
            _ => &no_mask,
        };
        out.clear();
        if !cfg.enabled || grey.rows() < 16 || grey.cols() < 16 {
            return Ok(());
        }
        let ds = cfg.detect_scale;
        if (ds - 1.0).abs() > 1e-9 {
            let size = core::Size::new(((grey.cols() as f64 * ds).round() as i32).max(1), ((grey.rows() as f64 * ds).round() as i32).max(1));
            let mut small = std::mem::take(&mut self.small);
            let mut small_mask = std::mem::take(&mut self.small_mask);
            opencv::imgproc::resize(grey, &mut small, size, 0.0, 0.0, opencv::imgproc::INTER_AREA)?;
            let has_mask = !mask.empty();
            if has_mask {
                opencv::imgproc::resize(mask, &mut small_mask, size, 0.0, 0.0, opencv::imgproc::INTER_NEAREST)?;
            }
            let one = FeatureConfig { detect_scale: 1.0, ..cfg.clone() };
            let r = self.detect(&one, &small, has_mask.then_some(&small_mask), (0, 0), out);
            self.small = small;
            self.small_mask = small_mask;
            r?;
            let (sx, sy) = (grey.cols() as f32 / size.width as f32, grey.rows() as f32 / size.height as f32);
            for kps in [&mut out.orb_kp, &mut out.sift_kp] {
                for i in 0..kps.len() {
                    let mut k = kps.get(i)?;
                    let p = k.pt();
                    k.set_pt(core::Point2f::new((p.x + 0.5) * sx - 0.5, (p.y + 0.5) * sy - 0.5));
                    k.set_size(k.size() * sx);
                    kps.set(i, k)?;
                }
            }
            return finish(out, offset);
        }
        let cap = cfg.max_per_image.max(1);
        let orb_cap = if cfg.runs_sift() { (cap / 2).max(1) } else { cap };
        if cfg.runs_orb() {
            let key = (cfg.orb_features.min(orb_cap), cfg.orb_fast_threshold, cfg.orb_levels, cfg.orb_scale_factor.to_bits());
            if self.orb.as_ref().map_or(true, |(_, k)| *k != key) {
                let orb = ORB::create(key.0, cfg.orb_scale_factor as f32, cfg.orb_levels, 31, 0, 2, features2d::ORB_ScoreType::HARRIS_SCORE, 31, cfg.orb_fast_threshold)?;
                self.orb = Some((orb, key));
            }
            if let Some((orb, _)) = self.orb.as_mut() {
                if cfg.sift_describes_all && cfg.runs_sift() {
                    orb.detect(grey, &mut out.orb_kp, mask)?;
                } else {
                    orb.detect_and_compute(grey, mask, &mut out.orb_kp, &mut out.orb_desc, false)?;
                }
            }
        }
        if cfg.runs_sift() {
            let key = (cfg.sift_contrast_threshold.to_bits(), cfg.sift_edge_threshold.to_bits());
            if self.sift.as_ref().map_or(true, |(_, k)| *k != key) {
                self.sift = Some((SIFT::create(0, 3, cfg.sift_contrast_threshold, cfg.sift_edge_threshold, 1.6)?, key));
            }
            if let Some((sift, _)) = self.sift.as_mut() {
                let room = (cap - out.orb_kp.len() as i32).max(0);
                if !cfg.sift_describes_all {
                    if !mask.empty() {
                        // A crop masked to the conductor holds fewer points than the cap: one
                        // scale space for both, where `detect` then `compute` builds it twice (a
                        // third of the stage). OpenCV's own `nfeatures` cap would apply before the
                        // mask, so the cap is ours, after it.
                        sift.detect_and_compute(grey, mask, &mut out.sift_kp, &mut out.sift_desc, false)?;
                        if out.sift_kp.len() as i32 > room {
                            retain_strongest(&mut self.order, &mut self.kept_desc, room as usize, &mut out.sift_kp, Some(&mut out.sift_desc))?;
                        }
                    } else {
                        // A whole frame holds thousands: describe only the strongest.
                        sift.detect(grey, &mut out.sift_kp, mask)?;
                        if out.sift_kp.len() as i32 > room {
                            retain_strongest(&mut self.order, &mut self.kept_desc, room as usize, &mut out.sift_kp, None)?;
                        }
                        if !out.sift_kp.is_empty() {
                            sift.compute(grey, &mut out.sift_kp, &mut out.sift_desc)?;
                        }
                    }
                    return finish(out, offset);
                }
                sift.detect(grey, &mut out.sift_kp, mask)?;
                if out.sift_kp.len() as i32 > room {
                    KeyPointsFilter::retain_best(&mut out.sift_kp, room)?;
                    // retain_best keeps ties at the cut: enforce the cap exactly.
                    while out.sift_kp.len() as i32 > room {
                        out.sift_kp.remove(out.sift_kp.len() - 1)?;
                    }
                }
                if cfg.sift_describes_all {
                    merge_into(&mut out.sift_kp, &out.orb_kp, cfg.orb_sift_size_px, cfg.duplicate_px, &mut self.sorted)?;
                    out.orb_kp.clear();
                }
                if !out.sift_kp.is_empty() {
                    sift.compute(grey, &mut out.sift_kp, &mut out.sift_desc)?;
                }
            }
        }
        finish(out, offset)
    }
}

/// Keeps the `n` key points of strongest response (ties: the earlier one) in their original order,
/// with their descriptor rows when `desc` is given (`spare` takes the old rows).
fn retain_strongest(order: &mut Vec<(f32, usize)>, spare: &mut Mat, n: usize, kps: &mut Vector<KeyPoint>, desc: Option<&mut Mat>) -> Result<(), PipelineError> {
    order.clear();
    order.extend(kps.iter().enumerate().map(|(i, k)| (k.response(), i)));
    order.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    order.truncate(n);
    order.sort_by_key(|&(_, i)| i);
    let mut kept = Vector::<KeyPoint>::with_capacity(n);
    for &(_, i) in order.iter() {
        kept.push(kps.get(i)?);
    }
    *kps = kept;
    if let Some(desc) = desc {
        if spare.rows() != n as i32 || spare.cols() != desc.cols() || spare.typ() != desc.typ() {
            *spare = Mat::new_rows_cols_with_default(n as i32, desc.cols(), desc.typ(), core::Scalar::all(0.0))?;
        }
        for (row, &(_, i)) in order.iter().enumerate() {
            desc.row(i as i32)?.copy_to(&mut spare.row_mut(row as i32)?)?;
        }
        std::mem::swap(desc, spare);
    }
    Ok(())
}

/// Moves the key points by the ROI's origin into working-image pixels.
fn finish(out: &mut FeatureSet, offset: (i32, i32)) -> Result<(), PipelineError> {
    let (dx, dy) = (offset.0 as f32, offset.1 as f32);
    if dx != 0.0 || dy != 0.0 {
        shift(&mut out.orb_kp, dx, dy)?;
        shift(&mut out.sift_kp, dx, dy)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hybrid_respects_cap_and_offset() {
        let img = super::super::enhance::msr::tests::texture(200, 160);
        let mut f = Features::default();
        let mut set = FeatureSet::default();
        let cfg = FeatureConfig { max_per_image: 60, ..FeatureConfig::opencv(Detector::Hybrid) };
        f.detect(&cfg, &img, None, (0, 0), &mut set).unwrap();
        assert!(!set.orb_kp.is_empty() && !set.sift_kp.is_empty(), "orb {} sift {}", set.orb_kp.len(), set.sift_kp.len());
        assert!(set.len() <= 60, "cap exceeded: {}", set.len());
        assert_eq!(set.orb_desc.rows() as usize, set.orb_kp.len());
        assert_eq!(set.sift_desc.rows() as usize, set.sift_kp.len());
        let p0 = set.point(0).unwrap();
        f.detect(&cfg, &img, None, (100, 7), &mut set).unwrap();
        let p1 = set.point(0).unwrap();
        assert!((p1.0 - p0.0 - 100.0).abs() < 1e-3 && (p1.1 - p0.1 - 7.0).abs() < 1e-3);
        // One descriptor space: everything is SIFT-described; no ORB point (size 12) within 1.5 px
        // of another point (SIFT's own multi-orientation duplicates are legitimate).
        let one = FeatureConfig { sift_describes_all: true, max_per_image: 200, ..FeatureConfig::opencv(Detector::Hybrid) };
        f.detect(&one, &img, None, (0, 0), &mut set).unwrap();
        assert!(set.orb_kp.is_empty() && set.sift_kp.len() > 60);
        assert_eq!(set.sift_desc.rows() as usize, set.sift_kp.len());
        let pts: Vec<(f32, f32, bool)> = set.sift_kp.iter().map(|k| (k.pt().x, k.pt().y, k.size() == 12.0)).collect();
        assert!(pts.iter().any(|p| p.2), "no ORB point kept");
        let close = pts.iter().enumerate().flat_map(|(i, a)| pts[i + 1..].iter().map(move |b| ((a.0 - b.0).hypot(a.1 - b.1), a.2 != b.2))).filter(|&(d, mixed)| mixed && d < 1.4).count();
        assert_eq!(close, 0, "ORB points duplicating SIFT points");
    }

    /// A textured image shifted right by `dx` px (the uncovered strip repeats the first column).
    fn shifted(img: &Mat, dx: i32) -> Mat {
        let mut out = img.clone();
        for y in 0..img.rows() {
            for x in 0..img.cols() {
                *out.at_2d_mut::<u8>(y, x).unwrap() = *img.at_2d::<u8>(y, (x - dx).max(0)).unwrap();
            }
        }
        out
    }

    #[test]
    fn detect_and_compute_equals_detect_then_compute() {
        // Masked (a crop): one scale space for detection and description gives the same points
        // and descriptors as OpenCV's two calls (under the cap).
        let img = super::super::enhance::msr::tests::texture(240, 160);
        let all = Mat::new_rows_cols_with_default(img.rows(), img.cols(), opencv::core::CV_8UC1, core::Scalar::all(255.0)).unwrap();
        let cfg = FeatureConfig::default();
        let mut f = Features::default();
        let mut set = FeatureSet::default();
        f.detect(&cfg, &img, Some(&all), (0, 0), &mut set).unwrap();
        let mut sift = SIFT::create(0, 3, cfg.sift_contrast_threshold, cfg.sift_edge_threshold, 1.6).unwrap();
        let (mut kp, mut desc) = (Vector::<KeyPoint>::new(), Mat::default());
        sift.detect(&img, &mut kp, &Mat::default()).unwrap();
        sift.compute(&img, &mut kp, &mut desc).unwrap();
        assert!(kp.len() > 20 && kp.len() < cfg.max_per_image as usize, "{}", kp.len());
        assert_eq!(set.sift_kp.len(), kp.len());
        for (a, b) in set.sift_kp.iter().zip(kp.iter()) {
            assert_eq!((a.pt().x, a.pt().y, a.size(), a.angle()), (b.pt().x, b.pt().y, b.size(), b.angle()));
        }
        let diff = opencv::core::norm2(&set.sift_desc, &desc, opencv::core::NORM_INF, &Mat::default()).unwrap();
        assert_eq!(diff, 0.0);
        // Over the cap: the strongest kept, with their own descriptor rows.
        let capped = FeatureConfig { max_per_image: 10, ..cfg.clone() };
        f.detect(&capped, &img, Some(&all), (0, 0), &mut set).unwrap();
        assert_eq!((set.sift_kp.len(), set.sift_desc.rows()), (10, 10));
        let mut responses: Vec<f32> = kp.iter().map(|k| k.response()).collect();
        responses.sort_by(|a, b| b.total_cmp(a));
        for (row, k) in set.sift_kp.iter().enumerate() {
            assert!(k.response() >= responses[9], "weak point kept");
            let i = kp.iter().position(|q| q.pt() == k.pt() && q.angle() == k.angle()).unwrap();
            let d = opencv::core::norm2(&set.sift_desc.row(row as i32).unwrap(), &desc.row(i as i32).unwrap(), opencv::core::NORM_INF, &Mat::default()).unwrap();
            assert_eq!(d, 0.0, "descriptor row {row} is not its key point's");
        }
        // Unmasked (a whole frame): the same strongest points, described after the cut.
        let (mut whole, mut capped_masked) = (FeatureSet::default(), Vec::new());
        capped_masked.extend(set.sift_kp.iter().map(|k| (k.pt().x, k.pt().y, k.angle())));
        f.detect(&capped, &img, None, (0, 0), &mut whole).unwrap();
        assert_eq!((whole.sift_kp.len(), whole.sift_desc.rows()), (10, 10));
        let points: Vec<(f32, f32, f32)> = whole.sift_kp.iter().map(|k| (k.pt().x, k.pt().y, k.angle())).collect();
        assert_eq!(points, capped_masked);
    }

    #[test]
    fn detect_scale_maps_points_back() {
        // Detected at half size, the points are in full-size pixels: an image moved by 8 px
        // (4 px at half size, so the same pixels) gives the same points moved by 8 px.
        let img = super::super::enhance::msr::tests::texture(320, 200);
        let moved = shifted(&img, 8);
        let cfg = FeatureConfig { detect_scale: 0.5, ..FeatureConfig::default() };
        let mut f = Features::default();
        let (mut a, mut b) = (FeatureSet::default(), FeatureSet::default());
        f.detect(&cfg, &img, None, (0, 0), &mut a).unwrap();
        f.detect(&cfg, &moved, None, (0, 0), &mut b).unwrap();
        assert!(a.len() > 10, "{}", a.len());
        let (mut found, mut inside) = (0, 0);
        for k in a.sift_kp.iter().filter(|k| k.pt().x > 24.0 && k.pt().x < 290.0) {
            inside += 1;
            let (x, y) = (k.pt().x + 8.0, k.pt().y);
            if b.sift_kp.iter().any(|q| (q.pt().x - x).abs() < 0.05 && (q.pt().y - y).abs() < 0.05) {
                found += 1;
            }
        }
        assert!(inside > 10 && found * 10 >= inside * 9, "{found} of {inside} points moved with the image");
        assert!(a.sift_kp.iter().all(|k| k.pt().x >= -0.5 && k.pt().x < 320.0 && k.pt().y >= -0.5 && k.pt().y < 200.0 && k.size() > 3.0));
        assert!(FeatureConfig { detect_scale: 0.1, ..FeatureConfig::default() }.validate().is_err());
    }
}
