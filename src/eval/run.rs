//! Runs methods over scene folders: loads each pair (errors become a zero-match outcome, never a
//! panic), runs one long-lived pipeline per method, scores, and optionally draws.

use super::metrics::{score, PairScore, TOLERANCE_PX};
use super::truth::GroundTruth;
use super::{plots, EvalError, EvalReport};
use crate::calib::StereoCalib;
use crate::pipeline::{Geometry, MatchResult, Method, Pipeline, PipelineConfig, Timings};
use crate::stereo::Rectifier;
use crate::synth::Truth;
use opencv::core::Mat;
use opencv::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One stereo pair with everything needed to score it.
pub struct Pair {
    /// Display name (the folder name).
    pub name: String,
    /// Left input image (8-bit BGR).
    pub left: Mat,
    /// Right input image.
    pub right: Mat,
    /// The rig's calibration, when the folder has one.
    pub calib: Option<StereoCalib>,
    /// The ground truth.
    pub truth: Box<dyn GroundTruth>,
}

/// What to run.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Methods, in table order.
    pub methods: Vec<Method>,
    /// Stage switches applied on top of every method's preset (`name`, on).
    pub stages: Vec<(String, bool)>,
    /// Folder for charts and annotated images.
    pub plots: Option<PathBuf>,
    /// Settings for the `icesight` method instead of its preset (a board file's `[pipeline]`).
    pub icesight_config: Option<PipelineConfig>,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions { methods: vec![Method::Icesight], stages: Vec::new(), plots: None, icesight_config: None }
    }
}

/// One method on one pair.
#[derive(Debug, Clone, Serialize)]
pub struct PairOutcome {
    /// Pair name.
    pub pair: String,
    /// Method.
    pub method: Method,
    /// Counts and rates (all zero on error).
    pub score: PairScore,
    /// Stage times (ms).
    pub timings: Timings,
    /// Why the pair failed, if it did.
    pub error: Option<String>,
}

fn file_err(p: &Path, m: impl ToString) -> EvalError {
    EvalError::File { path: p.to_path_buf(), message: m.to_string() }
}

fn read_image(p: &Path) -> Result<Mat, EvalError> {
    if !p.is_file() {
        return Err(file_err(p, "missing"));
    }
    Ok(crate::image::read(p, crate::image::Mode::Colour)?)
}

/// Loads a scene folder: `left.png`, `right.png`, `truth.json`, and `calib.yml` when present.
pub fn load_scene(dir: &Path) -> Result<Pair, EvalError> {
    let name = dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| dir.display().to_string());
    if !dir.is_dir() {
        return Err(file_err(dir, "not a folder"));
    }
    let left = read_image(&dir.join("left.png"))?;
    let right = read_image(&dir.join("right.png"))?;
    let truth = Truth::load(dir).map_err(|e| file_err(&dir.join("truth.json"), e))?;
    let cp = dir.join("calib.yml");
    let calib = if cp.is_file() { Some(StereoCalib::load(&cp).map_err(|e| file_err(&cp, e))?) } else { None };
    Ok(Pair { name, left, right, calib, truth: Box::new(truth) })
}

/// Runs one method's pipeline on a pair; `rect` is the pair's rectifier for `icesight`.
pub fn evaluate_pair(pair: &Pair, method: Method, pipeline: &mut Pipeline, rect: Option<&Rectifier>, out: &mut MatchResult) -> PairOutcome {
    let geom = match (method, rect) {
        (m, Some(r)) if m.rectifies() => Geometry::Calibrated(r),
        _ => Geometry::Raw,
    };
    let mut outcome = PairOutcome { pair: pair.name.clone(), method, score: PairScore::default(), timings: Timings::default(), error: None };
    match pipeline.run_into(&pair.left, &pair.right, &geom, out) {
        Ok(()) => {
            outcome.score = score(out, pair.truth.as_ref(), TOLERANCE_PX);
            outcome.timings = out.timings;
        }
        Err(e) => {
            out.clear();
            outcome.error = Some(e.to_string());
        }
    }
    outcome
}

/// A pipeline per method with the stage switches applied.
pub(crate) fn pipelines(opts: &EvalOptions) -> Result<Vec<(Method, Pipeline)>, EvalError> {
    let mut v = Vec::new();
    for &m in &opts.methods {
        let mut cfg = match (&opts.icesight_config, m) {
            (Some(c), Method::Icesight) => c.clone(),
            _ => PipelineConfig::preset(m),
        };
        for (name, on) in &opts.stages {
            cfg.set_stage(name, *on)?;
        }
        v.push((m, Pipeline::new(cfg)?.with_method(m)));
    }
    Ok(v)
}

/// Evaluates every method on every folder. A folder that cannot be loaded gives a failed,
/// zero-match outcome for each method and evaluation goes on.
pub fn evaluate_dirs(dirs: &[PathBuf], opts: &EvalOptions) -> Result<EvalReport, EvalError> {
    let mut pipes = pipelines(opts)?;
    let mut outcomes = Vec::new();
    let mut result = MatchResult::default();
    if let Some(p) = &opts.plots {
        std::fs::create_dir_all(p).map_err(|e| file_err(p, e))?;
    }
    for dir in dirs {
        let pair = match load_scene(dir) {
            Ok(p) => p,
            Err(e) => {
                let name = dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| dir.display().to_string());
                for (m, _) in &pipes {
                    outcomes.push(PairOutcome { pair: name.clone(), method: *m, score: PairScore::default(), timings: Timings::default(), error: Some(e.to_string()) });
                }
                continue;
            }
        };
        let rect = pair.calib.as_ref().map(|c| Rectifier::new(c, pair.left.cols().max(0) as u32, pair.left.rows().max(0) as u32));
        for (m, pipe) in pipes.iter_mut() {
            let r = match (&rect, *m) {
                (Some(Err(e)), mm) if mm.rectifies() => {
                    outcomes.push(PairOutcome { pair: pair.name.clone(), method: *m, score: PairScore::default(), timings: Timings::default(), error: Some(format!("rectification: {e}")) });
                    continue;
                }
                (Some(Ok(r)), _) => Some(r),
                _ => None,
            };
            let o = evaluate_pair(&pair, *m, pipe, r, &mut result);
            if let (Some(dir), None) = (&opts.plots, &o.error) {
                let path = dir.join(format!("{}_{}.png", pair.name, m.name()));
                if let Err(e) = plots::annotated(&pair, &result, &path) {
                    tracing::warn!("{}: {e}", path.display());
                }
            }
            outcomes.push(o);
        }
    }
    let report = EvalReport::new(outcomes, &opts.methods);
    if let Some(dir) = &opts.plots {
        plots::charts(&report, dir)?;
    }
    Ok(report)
}

/// The mixed lab suite of issue 3 (fixed seeds 1..=n): clean, low light (gain 0.25, noise σ 6),
/// blur (σ 1.5 px), snow (60 flakes), random pose, raw (distortion + small rotation), in turn.
pub fn lab_suite(n: usize) -> Vec<(String, crate::synth::SceneConfig)> {
    use crate::synth::{Preset, SceneConfig};
    (1..=n as u64)
        .map(|seed| {
            let mut c = SceneConfig::preset(Preset::Lab, seed);
            let kind = match seed % 6 {
                1 => "clean",
                2 => {
                    c.gain = 0.25;
                    c.noise_sigma = 6.0;
                    "dim"
                }
                3 => {
                    c.blur_sigma = 1.5;
                    "blur"
                }
                4 => {
                    c.snow_flakes = 60;
                    "snow"
                }
                5 => {
                    c.random_pose = true;
                    "pose"
                }
                _ => {
                    c.raw = true;
                    c.random_pose = true;
                    "raw"
                }
            };
            (format!("lab-{seed:02}-{kind}"), c)
        })
        .collect()
}
