//! `icesight eval --random N` (issue 16): the key-point methods on N randomized scenes rendered
//! in memory (`SceneConfig::random`, the generator `eval --measure --random` measures), each
//! kept match judged against the scene's exact geometry — true when its right point lies within
//! [`TOLERANCE_PX`] (2 px) of the true correspondence of its left point (what the left pixel
//! sees, traced through the cylinder, the background and the rig, hidden from the right camera
//! = no correspondence) — as the 20-pair `eval` judges a scene folder; then the paper's Table 1
//! per rig (lab, field, all) with the share of pairs with ≥ 30 true conductor matches.

use super::metrics::TOLERANCE_PX;
use super::random::{render_ahead, Class, RandomEvalError};
use super::report::{MethodSummary, CONDUCTOR_MATCHES_NEEDED};
use super::run::{evaluate_pair, pipelines, EvalOptions, Pair, PairOutcome};
use super::EvalReport;
use crate::pipeline::{MatchResult, Method, Timings};
use crate::stereo::Rectifier;
use crate::synth::{describe, Preset};
use opencv::prelude::*;
use serde::Serialize;
use std::fmt::Write;

/// What the run is asked to do.
#[derive(Debug, Clone)]
pub struct MatchOptions {
    /// Scenes to render.
    pub count: usize,
    /// Seed of the first scene; scene i has seed `first_seed + i`.
    pub first_seed: u64,
    /// Only lab or only field scenes (else drawn per seed).
    pub preset: Option<Preset>,
    /// Methods, in table order.
    pub methods: Vec<Method>,
    /// Stage switches applied on top of every method's preset (`name`, on).
    pub stages: Vec<(String, bool)>,
}

/// One scene: what it is and every method's score on it.
#[derive(Debug, Clone, Serialize)]
pub struct MatchRecord {
    /// Seed (`icesight synth --randomize DIR --seed SEED` writes the scene).
    pub seed: u64,
    /// Rig class.
    pub class: Class,
    /// One-line summary of the scene.
    pub summary: String,
    /// Render time (s).
    pub render_s: f64,
    /// One outcome per method, in the options' order.
    pub outcomes: Vec<PairOutcome>,
}

impl MatchRecord {
    /// True for the lab rig.
    pub fn is_lab(&self) -> bool {
        matches!(self.class, Class::LabHorizontal | Class::LabVertical)
    }
}

/// Renders the scenes and runs every method on each; `progress` is called after each scene.
pub fn run_random_matches(opts: &MatchOptions, mut progress: impl FnMut(&MatchRecord)) -> Result<Vec<MatchRecord>, RandomEvalError> {
    let eval_opts = EvalOptions { methods: opts.methods.clone(), stages: opts.stages.clone(), plots: None, icesight_config: None };
    let mut pipes = pipelines(&eval_opts).map_err(|e| RandomEvalError::Chain(e.to_string()))?;
    let mut result = MatchResult::default();
    let mut out = Vec::with_capacity(opts.count);
    render_ahead(opts.count, opts.first_seed, opts.preset, |scene, render_s| {
        let (seed, class, summary) = (scene.config.seed, Class::of(&scene.config), describe(&scene.config));
        let (w, h) = (scene.left.cols().max(0) as u32, scene.left.rows().max(0) as u32);
        let rect = Rectifier::new(&scene.calib, w, h);
        let pair = Pair { name: format!("seed-{seed}"), left: scene.left, right: scene.right, calib: Some(scene.calib), truth: Box::new(scene.truth) };
        let mut outcomes = Vec::with_capacity(pipes.len());
        for (m, pipe) in pipes.iter_mut() {
            let o = match (&rect, m.rectifies()) {
                (Err(e), true) => PairOutcome { pair: pair.name.clone(), method: *m, score: Default::default(), timings: Timings::default(), error: Some(format!("rectification: {e}")) },
                (Ok(r), _) => evaluate_pair(&pair, *m, pipe, Some(r), &mut result),
                (Err(_), false) => evaluate_pair(&pair, *m, pipe, None, &mut result),
            };
            outcomes.push(o);
        }
        let rec = MatchRecord { seed, class, summary, render_s, outcomes };
        progress(&rec);
        out.push(rec);
        Ok(())
    })?;
    Ok(out)
}

/// The rows of one rig: the paper's Table 1 over its pairs.
pub fn summarise<'a>(records: impl IntoIterator<Item = &'a MatchRecord>, methods: &[Method]) -> Vec<MethodSummary> {
    let outcomes: Vec<PairOutcome> = records.into_iter().flat_map(|r| r.outcomes.iter().cloned()).collect();
    EvalReport::new(outcomes, methods).summary
}

/// The rigs of the table: lab, field, all.
pub fn rigs(records: &[MatchRecord], methods: &[Method]) -> Vec<(&'static str, Vec<MethodSummary>)> {
    vec![
        ("lab", summarise(records.iter().filter(|r| r.is_lab()), methods)),
        ("field", summarise(records.iter().filter(|r| !r.is_lab()), methods)),
        ("all", summarise(records, methods)),
    ]
}

/// The table per rig and method, as Markdown.
pub fn table(records: &[MatchRecord], methods: &[Method]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| rig | method | pairs | precision | precision (pairs with matches) | pooled precision | recall | F1 | time / pair (ms) | true conductor matches | pairs with ≥ {CONDUCTOR_MATCHES_NEEDED} | pairs without matches |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (rig, rows) in rigs(records, methods) {
        for s in rows.iter().filter(|s| s.pairs > 0) {
            let _ = writeln!(
                out,
                "| {rig} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.0} | {:.0} | {:.0} % | {} |",
                s.method.name(),
                s.pairs,
                s.precision,
                s.precision_kept,
                s.pooled_precision,
                s.recall,
                s.f1,
                s.time_ms,
                s.conductor_tp,
                100.0 * s.conductor_ok_fraction,
                s.empty
            );
        }
    }
    let _ = writeln!(out, "\na match is true when its right point is within {TOLERANCE_PX} px of the true correspondence of its left point (the scene's exact geometry)");
    out
}

/// One line per scene and method: kept, TP, FP, precision, true conductor matches.
pub fn scene_lines(records: &[MatchRecord]) -> String {
    let mut out = String::new();
    for r in records {
        for o in &r.outcomes {
            let sc = &o.score;
            let _ = write!(out, "seed {:>5} {:<16} {:<9} kept {:>5} tp {:>5} fp {:>4} P {:.3} cond {:>5}", r.seed, r.class.label(), o.method.name(), sc.kept, sc.tp, sc.fp, sc.precision, sc.conductor_tp);
            if let Some(e) = &o.error {
                let _ = write!(out, " ERROR {e}");
            }
            out.push('\n');
        }
    }
    out
}
