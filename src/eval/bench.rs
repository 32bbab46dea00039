//! The benchmark behind `icesight bench`: every method's whole chain (decode, rectify, pipeline
//! stage by stage, measurement) on stored pairs at their native sizes, and in the same run the
//! floor, the cheapest pass over the same pixels: one remap and one 5×5 filter of both frames.
//!
//! Times are wall-clock medians with the 10th and 90th percentiles, after one warm-up run of
//! each (pair, method) that is not counted.

use super::metrics::{score, TOLERANCE_PX};
use super::truth::GroundTruth;
use super::EvalError;
use crate::calib::StereoCalib;
use crate::device::Chain;
use crate::measure::{MeasureConfig, Quality};
use crate::pipeline::Method;
use crate::stereo::Rectifier;
use crate::synth::Truth;
use crate::image::{self, Mode};
use opencv::core::{Mat, Size};
use opencv::prelude::*;
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

/// Columns of a [`Sample`], in table order. `chain` is everything after decoding; `chain+decode`
/// adds decoding both PNGs from memory.
pub const COLUMNS: [&str; 18] =
    ["decode", "rectify", "preprocess", "enhance", "msr", "clahe", "unsharp", "wavelet", "bilateral", "guided", "crop", "detect", "match", "refine", "pipeline", "measure", "chain", "chain+decode"];

/// Index of a column in [`COLUMNS`].
pub fn column(name: &str) -> Option<usize> {
    COLUMNS.iter().position(|c| *c == name)
}

/// A pair as the benchmark runs it: the encoded files (decode is timed) and the decoded images.
pub struct BenchPair {
    /// Folder name.
    pub name: String,
    /// "lab" or "field" (from the truth's preset), or "other".
    pub preset: String,
    left_png: Vec<u8>,
    right_png: Vec<u8>,
    left: Mat,
    right: Mat,
    rect: Rectifier,
    truth: Truth,
}

impl BenchPair {
    /// Loads `left.png`, `right.png`, `calib.yml` and `truth.json` from a scene folder.
    pub fn load(dir: &Path) -> Result<BenchPair, EvalError> {
        let err = |p: &Path, m: String| EvalError::File { path: p.to_path_buf(), message: m };
        let read = |n: &str| {
            let p = dir.join(n);
            std::fs::read(&p).map_err(|e| err(&p, e.to_string()))
        };
        let (left_png, right_png) = (read("left.png")?, read("right.png")?);
        let decode = |v: &[u8], n: &str| -> Result<Mat, EvalError> {
            let mut m = Mat::default();
            image::decode(v, Mode::Colour, &mut m).map_err(|e| err(&dir.join(n), e.to_string()))?;
            Ok(m)
        };
        let (left, right) = (decode(&left_png, "left.png")?, decode(&right_png, "right.png")?);
        let cp = dir.join("calib.yml");
        let calib = StereoCalib::load(&cp).map_err(|e| err(&cp, e.to_string()))?;
        let rect = Rectifier::new(&calib, left.cols().max(0) as u32, left.rows().max(0) as u32).map_err(|e| err(&cp, e.to_string()))?;
        let truth = Truth::load(dir).map_err(|e| err(&dir.join("truth.json"), e.to_string()))?;
        let name = dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().to_string());
        let preset = ["lab", "field"].into_iter().find(|p| name.starts_with(p)).unwrap_or("other").to_string();
        Ok(BenchPair { name, preset, left_png, right_png, left, right, rect, truth })
    }

    /// Image size (px).
    pub fn size(&self) -> (i32, i32) {
        (self.left.cols(), self.left.rows())
    }

    /// Scores a match result against this pair's truth.
    pub fn score(&self, r: &crate::pipeline::MatchResult) -> super::PairScore {
        score(r, &self.truth as &dyn GroundTruth, TOLERANCE_PX)
    }

    /// True diameter (mm).
    pub fn true_diameter_mm(&self) -> f64 {
        self.truth.diameter_m * 1000.0
    }
}

/// One timed run of one method on one pair.
#[derive(Debug, Clone, Serialize)]
pub struct Sample {
    /// Pair.
    pub pair: String,
    /// Preset.
    pub preset: String,
    /// Method (`floor` rows have none).
    pub method: Option<Method>,
    /// Milliseconds per [`COLUMNS`] entry.
    pub ms: Vec<f64>,
    /// Key points, left + right.
    pub keypoints: usize,
    /// Tentative matches.
    pub matches: usize,
    /// Kept (inlier) matches.
    pub kept: usize,
    /// Precision of the kept matches against the truth (2 px).
    pub precision: f64,
    /// Measured diameter (mm), NaN when invalid.
    pub diameter_mm: f64,
    /// Measured minus true diameter (mm), NaN when invalid.
    pub error_mm: f64,
    /// Measurement quality.
    pub quality: Quality,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Buffers of the timed decode and floor passes.
#[derive(Default)]
pub struct Scratch {
    dl: Mat,
    dr: Mat,
    rl: Mat,
    rr: Mat,
    fl: Mat,
    fr: Mat,
}

/// Decodes both PNGs from memory (ms).
fn decode(p: &BenchPair, s: &mut Scratch) -> Result<f64, EvalError> {
    let t = Instant::now();
    image::decode(&p.left_png, Mode::Colour, &mut s.dl)?;
    image::decode(&p.right_png, Mode::Colour, &mut s.dr)?;
    Ok(ms(t))
}

/// The floor: one remap and one 5×5 box filter of both full frames (ms).
pub fn floor_ms(p: &BenchPair, s: &mut Scratch) -> Result<f64, EvalError> {
    let t = Instant::now();
    p.rect.remap_pair(&p.left, &p.right, &mut s.rl, &mut s.rr).map_err(|e| EvalError::File { path: p.name.clone().into(), message: e.to_string() })?;
    let k = Size::new(5, 5);
    let anchor = opencv::core::Point::new(-1, -1);
    opencv::imgproc::blur(&s.rl, &mut s.fl, k, anchor, opencv::core::BORDER_DEFAULT)?;
    opencv::imgproc::blur(&s.rr, &mut s.fr, k, anchor, opencv::core::BORDER_DEFAULT)?;
    Ok(ms(t))
}

/// One run of `chain` (built for `method`) on `p`; `scored` computes precision (not timed).
pub fn run_once(p: &BenchPair, method: Method, chain: &mut Chain, cfg: &MeasureConfig, s: &mut Scratch, scored: bool) -> Result<Sample, EvalError> {
    let decode_ms = decode(p, s)?;
    let m = chain.run(&p.rect, &p.left, &p.right, cfg);
    let t = chain.timings();
    let pt = &t.pipeline;
    let mut v = vec![0.0; COLUMNS.len()];
    let mut set = |name: &str, x: f64| {
        if let Some(i) = column(name) {
            v[i] = x;
        }
    };
    set("decode", decode_ms);
    set("rectify", pt.rectify_ms + t.rectify_ms);
    set("preprocess", pt.preprocess_ms);
    set("enhance", pt.enhance_ms);
    for (name, x) in crate::pipeline::enhance::STAGES.iter().zip(pt.enhance_stages_ms) {
        set(name, x);
    }
    set("crop", pt.crop_ms);
    set("detect", pt.features_ms);
    set("match", pt.matching_ms);
    set("refine", pt.refine_ms);
    set("pipeline", pt.total_ms);
    set("measure", t.measure_ms);
    set("chain", t.total_ms);
    set("chain+decode", t.total_ms + decode_ms);
    let r = chain.matches();
    let precision = if scored { p.score(r).precision } else { f64::NAN };
    let valid = m.quality != Quality::Invalid;
    let d = if valid { m.diameter_mm } else { f64::NAN };
    Ok(Sample {
        pair: p.name.clone(),
        preset: p.preset.clone(),
        method: Some(method),
        ms: v,
        keypoints: r.keypoints_left.len() + r.keypoints_right.len(),
        matches: r.matches.len(),
        kept: r.kept_count(),
        precision,
        diameter_mm: d,
        error_mm: d - p.true_diameter_mm(),
        quality: m.quality,
    })
}

/// Runs every method `repeat` times on every pair (after one warm-up each) on `lanes` lanes, and
/// the floor as often. Returns the samples, method-major within each pair.
pub fn run(pairs: &[BenchPair], methods: &[Method], repeat: usize, lanes: usize, cfg: &MeasureConfig) -> Result<Vec<Sample>, EvalError> {
    let mut s = Scratch::default();
    let mut out = Vec::new();
    let mut chains = Vec::new();
    for &m in methods {
        chains.push((m, Chain::for_method(m)?.with_lanes(lanes)));
    }
    for p in pairs {
        floor_ms(p, &mut s)?;
        for _ in 0..repeat {
            let f = floor_ms(p, &mut s)?;
            let mut v = vec![0.0; COLUMNS.len()];
            for c in ["rectify", "chain"] {
                v[column(c).unwrap_or(0)] = f;
            }
            out.push(Sample { pair: p.name.clone(), preset: p.preset.clone(), method: None, ms: v, keypoints: 0, matches: 0, kept: 0, precision: f64::NAN, diameter_mm: f64::NAN, error_mm: f64::NAN, quality: Quality::Invalid });
        }
        for (m, chain) in chains.iter_mut() {
            run_once(p, *m, chain, cfg, &mut s, false)?;
            for k in 0..repeat {
                out.push(run_once(p, *m, chain, cfg, &mut s, k == 0)?);
            }
        }
    }
    Ok(out)
}

/// Median, 10th and 90th percentile (nearest rank) of finite values; NaNs when none.
pub fn spread(values: impl IntoIterator<Item = f64>) -> [f64; 3] {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return [f64::NAN; 3];
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
    [at(0.5), at(0.1), at(0.9)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_is_median_and_deciles() {
        let [m, lo, hi] = spread((1..=11).map(f64::from));
        assert_eq!((m, lo, hi), (6.0, 2.0, 10.0));
        assert!(spread([f64::NAN]).iter().all(|x| x.is_nan()));
        assert_eq!(spread([3.0, f64::NAN, 1.0, 2.0])[0], 2.0);
    }

    #[test]
    fn columns_are_unique() {
        for (i, c) in COLUMNS.iter().enumerate() {
            assert_eq!(column(c), Some(i));
        }
    }
}
