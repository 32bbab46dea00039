//! `icesight match`: the key-point pipeline alone on one pair; prints the key point counts, the
//! kept matches as `[x_left, y_left, x_right, y_right]` in input pixels, and the stage times.

use super::CliError;
use crate::calib::StereoCalib;
use crate::pipeline::{Geometry, Method, Pipeline, PipelineConfig};
use crate::stereo::Rectifier;
use opencv::prelude::*;
use std::path::{Path, PathBuf};

/// Arguments of `icesight match`.
#[derive(Debug, clap::Args)]
pub struct MatchArgs {
    /// Left image (any format OpenCV reads; 8-bit colour or grey).
    pub left: PathBuf,
    /// Right image, same size as the left one.
    pub right: PathBuf,
    /// Stereo calibration (FileStorage YAML, its folder, or the compact .bin). With it the
    /// `icesight` method rectifies first and applies the epipolar constraint; without it and
    /// without --rectified it fits a fundamental matrix.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Method: orb, sift, orb2, paper, icesight or general (rectified pairs of general scenes:
    /// use it with --rectified or --calib).
    #[arg(long, value_enum, default_value = "icesight")]
    pub method: Method,
    /// The input rows already correspond (a rectified pair): epipolar constraint, no rectification.
    #[arg(long, conflicts_with = "calib")]
    pub rectified: bool,
    /// With --rectified: largest disparity x_left − x_right (px) [default: a third of the width].
    #[arg(long, requires = "rectified")]
    pub max_disparity: Option<f64>,
    /// With --rectified: the baseline is vertical (disparity y_left − y_right).
    #[arg(long, requires = "rectified")]
    pub vertical: bool,
    /// Pipeline settings (TOML: a board file's `[pipeline]` section, or the section's body alone)
    /// used instead of the method's preset.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Switch a stage on or off, e.g. `--stage msr=on --stage crop=off` (stages: preprocess,
    /// enhance, msr, clahe, unsharp, wavelet, bilateral, guided, crop, features, matching, refine,
    /// and the checks of the `general` preset: mutual, uniqueness, subpixel, windows, consensus).
    #[arg(long = "stage", value_name = "NAME=on|off")]
    pub stages: Vec<String>,
    /// Ground-truth left disparity (PFM, Middlebury convention x_right = x − d): also print
    /// precision and recall of the kept matches at 2 px.
    #[arg(long, value_name = "PFM")]
    pub truth_disparity: Option<PathBuf>,
    /// With --truth-disparity: the MiddEval3 mask (255 visible, 128 occluded, 0 unknown).
    #[arg(long, value_name = "PNG", requires = "truth_disparity")]
    pub truth_mask: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Parses `NAME=on|off`.
pub fn parse_stage(s: &str) -> Result<(String, bool), CliError> {
    let (name, v) = s.split_once('=').ok_or_else(|| CliError::Input(format!("--stage {s:?}: expected NAME=on|off")))?;
    let on = match v {
        "on" | "true" | "1" => true,
        "off" | "false" | "0" => false,
        _ => return Err(CliError::Input(format!("--stage {s:?}: value must be on or off"))),
    };
    Ok((name.to_string(), on))
}

/// Reads pipeline settings from a TOML file: the `[pipeline]` table of a board file, or a bare one.
pub fn load_pipeline_config(path: &Path) -> Result<PipelineConfig, CliError> {
    let text = std::fs::read_to_string(path).map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?;
    let value: toml::Table = toml::from_str(&text).map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?;
    let section = match value.get("pipeline") {
        Some(toml::Value::Table(t)) => t.clone(),
        Some(_) => return Err(CliError::Input(format!("{}: [pipeline] is not a table", path.display()))),
        None => value,
    };
    section.try_into().map_err(|e| CliError::Input(format!("{}: [pipeline]: {e}", path.display())))
}

/// The settings for a method: the file's, or the preset, with the stage switches applied.
pub fn pipeline_config(method: Method, config: Option<&Path>, stages: &[String]) -> Result<PipelineConfig, CliError> {
    let mut cfg = match config {
        Some(p) => load_pipeline_config(p)?,
        None => PipelineConfig::preset(method),
    };
    for s in stages {
        let (name, on) = parse_stage(s)?;
        cfg.set_stage(&name, on).map_err(|e| CliError::Input(e.to_string()))?;
    }
    cfg.validate().map_err(|e| CliError::Input(e.to_string()))?;
    Ok(cfg)
}

fn read(path: &Path) -> Result<opencv::core::Mat, CliError> {
    crate::image::read(path, crate::image::Mode::Colour).map_err(|e| CliError::Input(e.to_string()))
}

/// Runs `icesight match`.
pub fn run(args: &MatchArgs) -> Result<(), CliError> {
    let cfg = pipeline_config(args.method, args.config.as_deref(), &args.stages)?;
    let mut pipe = Pipeline::new(cfg).map_err(|e| CliError::Input(e.to_string()))?.with_method(args.method);
    let (left, right) = (read(&args.left)?, read(&args.right)?);
    let rect = match &args.calib {
        Some(p) => {
            let calib = StereoCalib::load(p).map_err(|e| CliError::Input(format!("{}: {e}", p.display())))?;
            Some(Rectifier::new(&calib, left.cols().max(0) as u32, left.rows().max(0) as u32).map_err(|e| CliError::Input(format!("{}: {e}", p.display())))?)
        }
        None => None,
    };
    let geom = match (&rect, args.rectified) {
        (Some(r), _) => Geometry::Calibrated(r),
        (None, true) => Geometry::Rectified { disparity_px: (0.0, args.max_disparity.unwrap_or(left.cols() as f64 / 3.0)), vertical: args.vertical },
        (None, false) => Geometry::Raw,
    };
    let res = pipe.run(&left, &right, &geom).map_err(|e| CliError::Input(e.to_string()))?;
    let kept: Vec<[f64; 4]> = res.kept().collect();
    let score = match &args.truth_disparity {
        Some(p) => {
            let truth = crate::eval::DisparityTruth::load(p, args.truth_mask.as_deref()).map_err(|e| CliError::Input(e.to_string()))?;
            Some(crate::eval::score(&res, &truth, crate::eval::TOLERANCE_PX))
        }
        None => None,
    };
    if args.json {
        let timings: serde_json::Map<String, serde_json::Value> = res.timings.stages().iter().map(|(n, v)| (format!("{n}_ms"), serde_json::json!(v))).collect();
        let j = serde_json::json!({
            "method": args.method.name(),
            "geometry": format!("{geom:?}"),
            "keypoints_left": res.keypoints_left.len(),
            "keypoints_right": res.keypoints_right.len(),
            "tentative": res.matches.len(),
            "kept": kept.len(),
            "matches": kept,
            "crop_left": res.crop_left,
            "crop_right": res.crop_right,
            "timings": timings,
            "score": score,
        });
        println!("{j}");
    } else {
        println!("method {} ({geom:?})", args.method);
        println!("key points: left {}, right {}", res.keypoints_left.len(), res.keypoints_right.len());
        println!("matches: {} kept of {} tentative", kept.len(), res.matches.len());
        for m in &kept {
            println!("[{:.2}, {:.2}, {:.2}, {:.2}]", m[0], m[1], m[2], m[3]);
        }
        let t: Vec<String> = res.timings.stages().iter().map(|(n, v)| format!("{n} {v:.2}")).collect();
        println!("stage times (ms): {}", t.join(", "));
        if let Some(s) = score {
            println!("against the truth (2 px): precision {:.3} ({} true, {} false, {} on unknown pixels), recall {:.3}", s.precision, s.tp, s.fp, s.unknown, s.recall);
        }
    }
    Ok(())
}
