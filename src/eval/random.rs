//! The randomized evaluation (issue 14): render N scenes drawn from consecutive seeds, measure
//! each with the call `icesight measure` makes (default method), and judge every answer against
//! the exact truth. Rendering the next scene runs beside measuring the current one.

use crate::device::{Chain, Lanes};
use crate::measure::{MeasureConfig, Measurement, Quality, Reason};
use crate::pipeline::Method;
use crate::stereo::Rectifier;
use crate::synth::{describe, render, Preset, Scene, SceneConfig};
use opencv::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Floor of the "wrong ok" bound (mm): an `ok` answer is wrong when off by more than
/// max(this, 3σ) (issue 14's target).
pub const WRONG_OK_FLOOR_MM: f64 = 3.0;

/// The four classes the table is split into.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    /// Lab rig, side by side.
    LabHorizontal,
    /// Lab rig, one camera above the other.
    LabVertical,
    /// Field rig, side by side.
    FieldHorizontal,
    /// Field rig, one camera above the other.
    FieldVertical,
}

impl Class {
    /// The class of a configuration.
    pub fn of(c: &SceneConfig) -> Class {
        match (c.preset, c.vertical_baseline) {
            (Preset::Lab, false) => Class::LabHorizontal,
            (Preset::Lab, true) => Class::LabVertical,
            (Preset::Field, false) => Class::FieldHorizontal,
            (Preset::Field, true) => Class::FieldVertical,
        }
    }

    /// Table label.
    pub fn label(self) -> &'static str {
        match self {
            Class::LabHorizontal => "lab horizontal",
            Class::LabVertical => "lab vertical",
            Class::FieldHorizontal => "field horizontal",
            Class::FieldVertical => "field vertical",
        }
    }

    /// All classes in table order.
    pub const ALL: [Class; 4] = [Class::LabHorizontal, Class::LabVertical, Class::FieldHorizontal, Class::FieldVertical];
}

/// How an answer stands against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// `ok` within max(3 mm, 3σ), or `degraded` within 3σ.
    Right,
    /// `ok` off by more than max(3 mm, 3σ).
    WrongOk,
    /// `degraded` off by more than 3σ.
    WrongDegraded,
    /// `invalid`: no number.
    Invalid,
}

/// |err_mm| ≤ limit_mm; false when either is NaN (a NaN answer is never right).
fn within(err_mm: f64, limit_mm: f64) -> bool {
    err_mm.abs() <= limit_mm
}

/// The verdict on one answer with error `err_mm` (measured − true).
pub fn verdict(m: &Measurement, err_mm: f64) -> Verdict {
    let three_sigma = 3.0 * m.diameter_sigma_mm;
    match m.quality {
        Quality::Invalid => Verdict::Invalid,
        Quality::Ok if !within(err_mm, three_sigma.max(WRONG_OK_FLOOR_MM)) => Verdict::WrongOk,
        Quality::Degraded if !within(err_mm, three_sigma) => Verdict::WrongDegraded,
        _ => Verdict::Right,
    }
}

/// One scene's parameters, truth, answer and verdict: enough to replay it
/// (`icesight synth --randomize DIR --seed SEED`).
#[derive(Debug, Clone, Serialize)]
pub struct SceneRecord {
    /// Seed of the scene.
    pub seed: u64,
    /// Rig class.
    pub class: Class,
    /// One-line summary of the scene.
    pub summary: String,
    /// True diameter: the section's width across the view (mm).
    pub true_diameter_mm: f64,
    /// Area-equivalent diameter of the section (mm).
    pub true_area_equivalent_mm: f64,
    /// True distance to the axis (m).
    pub true_distance_m: f64,
    /// Conductor width in the left image (px, approximately f·D/Z).
    pub width_px: f64,
    /// The measurement.
    pub answer: Measurement,
    /// Measured − true diameter (mm; NaN when invalid).
    pub error_mm: f64,
    /// Measured − true distance (m; NaN when invalid).
    pub distance_error_m: f64,
    /// The verdict.
    pub verdict: Verdict,
    /// Where a wrong or missing answer most likely went astray: `locate`, `edges` or `range`
    /// (from the reason, and for numbers from the distance and diameter errors), or empty.
    pub stage: &'static str,
    /// Render time (s).
    pub render_s: f64,
    /// Measurement time (s).
    pub measure_s: f64,
    /// Every parameter of the scene.
    pub config: SceneConfig,
}

/// The stage a wrong or invalid answer points to. For numbers: the range when the distance is
/// off by more than 3 %, the locator when the diameter is off by more than half (another object
/// measured), the edges otherwise.
pub fn likely_stage(m: &Measurement, verdict: Verdict, err_mm: f64, true_d_mm: f64, dist_err_m: f64, true_z_m: f64) -> &'static str {
    match verdict {
        Verdict::Right => "",
        Verdict::Invalid => match m.reason {
            Reason::ConductorNotFound => "locate",
            Reason::EdgesNotFound => "edges",
            Reason::TooFewMatches | Reason::DisparityOutOfRange | Reason::HighSpread => "range",
            _ => "other",
        },
        _ if dist_err_m.abs() > 0.03 * true_z_m => "range",
        _ if err_mm.abs() > 0.5 * true_d_mm => "locate",
        _ => "edges",
    }
}

/// What the run is asked to do.
#[derive(Debug, Clone)]
pub struct RandomOptions {
    /// Scenes to render and measure.
    pub count: usize,
    /// Seed of the first scene; scene i has seed `first_seed + i`.
    pub first_seed: u64,
    /// Only lab or only field scenes (else drawn per seed).
    pub preset: Option<Preset>,
    /// Folder to write every wrong or invalid scene into, one `seed-N` folder each, as
    /// `icesight measure` reads them.
    pub dump: Option<PathBuf>,
}

/// What can stop the run.
#[derive(Debug, thiserror::Error)]
pub enum RandomEvalError {
    /// A scene could not be rendered.
    #[error("scene seed {seed}: {source}")]
    Render {
        /// Its seed.
        seed: u64,
        /// Why.
        source: crate::synth::SynthError,
    },
    /// The measuring chain could not be built.
    #[error("chain: {0}")]
    Chain(String),
    /// A dump folder could not be written.
    #[error("dump: {0}")]
    Dump(String),
}

/// Measures one rendered scene exactly as `icesight measure` does.
fn measure_scene(chain: &mut Chain, scene: &Scene) -> Measurement {
    let (w, h) = (scene.left.cols() as u32, scene.left.rows() as u32);
    match Rectifier::new(&scene.calib, w, h) {
        Ok(rect) => chain.run(&rect, &scene.left, &scene.right, &MeasureConfig::default()),
        Err(_) => Measurement::invalid(Reason::CalibrationMismatch),
    }
}

fn record(scene: &Scene, m: Measurement, render_s: f64, measure_s: f64) -> SceneRecord {
    let c = &scene.config;
    let t = &scene.truth;
    let true_d_mm = t.extent_m() * 1000.0;
    let true_z = t.axis_distance_m();
    let valid = m.quality != Quality::Invalid;
    let err = if valid { m.diameter_mm - true_d_mm } else { f64::NAN };
    let derr = if valid { m.distance_m - true_z } else { f64::NAN };
    let v = verdict(&m, err);
    SceneRecord {
        seed: c.seed,
        class: Class::of(c),
        summary: describe(c),
        true_diameter_mm: true_d_mm,
        true_area_equivalent_mm: t.area_equivalent_diameter_m() * 1000.0,
        true_distance_m: true_z,
        width_px: c.focal_px * t.extent_m() / true_z,
        stage: likely_stage(&m, v, err, true_d_mm, derr, true_z),
        answer: m,
        error_mm: err,
        distance_error_m: derr,
        verdict: v,
        render_s,
        measure_s,
        config: c.clone(),
    }
}

/// Renders and measures the scenes; `progress` is called after each one.
pub fn run_random(opts: &RandomOptions, mut progress: impl FnMut(&SceneRecord)) -> Result<Vec<SceneRecord>, RandomEvalError> {
    let mut chain = Chain::for_method(Method::Icesight).map_err(|e| RandomEvalError::Chain(e.to_string()))?.with_lanes(Lanes::for_threads(-1));
    let mut out = Vec::with_capacity(opts.count);
    render_ahead(opts.count, opts.first_seed, opts.preset, |scene, render_s| {
        let t0 = Instant::now();
        let m = measure_scene(&mut chain, &scene);
        let rec = record(&scene, m, render_s, t0.elapsed().as_secs_f64());
        if let Some(dir) = &opts.dump {
            if rec.verdict != Verdict::Right {
                dump(dir, &scene, &rec)?;
            }
        }
        progress(&rec);
        out.push(rec);
        Ok(())
    })?;
    Ok(out)
}

/// Renders the scenes of seeds `first_seed`, `first_seed + 1`, … (`count` of them) and hands
/// each to `each` with its render time (s); the next scene renders on its own thread while the
/// current one is used. Stops at the first error.
pub fn render_ahead(count: usize, first_seed: u64, preset: Option<Preset>, mut each: impl FnMut(Scene, f64) -> Result<(), RandomEvalError>) -> Result<(), RandomEvalError> {
    let seeds: Vec<u64> = (0..count as u64).map(|i| first_seed.wrapping_add(i)).collect();
    let (tx, rx) = std::sync::mpsc::sync_channel::<(u64, Result<Scene, crate::synth::SynthError>, f64)>(1);
    std::thread::scope(|s| -> Result<(), RandomEvalError> {
        s.spawn(move || {
            for seed in seeds {
                let t0 = Instant::now();
                let scene = render(&SceneConfig::random(seed, preset));
                if tx.send((seed, scene, t0.elapsed().as_secs_f64())).is_err() {
                    return;
                }
            }
        });
        // Owned here, so that an early return drops it before the scope joins the renderer,
        // whose next send then fails and ends it (borrowed, it would block the join forever).
        let rx = rx;
        for (seed, scene, render_s) in rx.iter() {
            let scene = scene.map_err(|source| RandomEvalError::Render { seed, source })?;
            each(scene, render_s)?;
        }
        Ok(())
    })
}

/// Writes a scene folder `DIR/seed-N` with the measurement beside it (`answer.json`).
fn dump(dir: &Path, scene: &Scene, rec: &SceneRecord) -> Result<(), RandomEvalError> {
    let folder = dir.join(format!("seed-{}", rec.seed));
    scene.write(&folder).map_err(|e| RandomEvalError::Dump(e.to_string()))?;
    let text = serde_json::to_string_pretty(rec).map_err(|e| RandomEvalError::Dump(e.to_string()))?;
    std::fs::write(folder.join("answer.json"), text).map_err(|e| RandomEvalError::Dump(format!("{}: {e}", folder.display())))
}
