//! `icesight eval --random N` (issue 16 part 2): the key-point methods on randomized scenes,
//! judged against the scene's exact geometry; the `icesight` precision floor on a CI subset.

use icesight::eval::random_match::{rigs, run_random_matches, scene_lines, table, MatchOptions};
use icesight::eval::{evaluate_pair, Pair, PairScore};
use icesight::pipeline::{MatchResult, Method, Pipeline, PipelineConfig};
use icesight::stereo::Rectifier;
use icesight::synth::{self, Preset, SceneConfig};
use opencv::prelude::*;
use std::process::Command;

/// The `icesight` method on six randomized lab scenes (seeds 1–6; about 40 s here): pooled
/// precision at 2 px at least 0.9 over at least 150 judged matches, and at least two pairs with
/// ≥ 30 true conductor matches. Measured on these six at the commit that added the test
/// (`icesight eval --random 6 --seed 1 --preset lab --method icesight --json`): pooled precision
/// 0.993 (299 of 301), three pairs with ≥ 30 (149, 85, 65); with `--stage lines=off --stage
/// flank=off --stage min_width=off` (the Otsu crop of issue 3, no flank test, s = 0.5 always)
/// 0.806 (850 of 1054) and one pair (124) — so both asserts fail on that chain.
#[test]
fn randomized_lab_subset_keeps_icesight_precision() {
    let opts = MatchOptions { count: 6, first_seed: 1, preset: Some(Preset::Lab), methods: vec![Method::Icesight], stages: Vec::new() };
    let records = run_random_matches(&opts, |_| {}).expect("renders and matches");
    eprintln!("{}\n{}", scene_lines(&records), table(&records, &opts.methods));
    let (tp, judged) = records.iter().flat_map(|r| &r.outcomes).fold((0, 0), |(t, j), o| (t + o.score.tp, j + o.score.tp + o.score.fp));
    let pooled = tp as f64 / judged.max(1) as f64;
    assert!(judged >= 150, "only {judged} judged matches on six lab scenes");
    assert!(pooled >= 0.9, "pooled precision {pooled:.3} ({tp} of {judged})");
    let lab = &rigs(&records, &opts.methods)[0];
    assert_eq!(lab.0, "lab");
    let with_30 = records.iter().filter(|r| r.outcomes[0].score.conductor_tp >= 30).count();
    assert!(with_30 >= 2, "{with_30} of 6 pairs with ≥ 30 true conductor matches");
    assert_eq!(lab.1[0].pairs, 6);
}

/// The command line: the table names every method per rig and says the tolerance; `--json`
/// holds the rigs and each scene's scores.
#[test]
fn eval_random_prints_the_table_for_the_methods() {
    let run = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_icesight")).args(args).output().expect("runs");
    let o = run(&["eval", "--random", "1", "--seed", "3", "--preset", "lab", "--method", "orb,icesight"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("| lab | orb | 1 |") && text.contains("| lab | icesight | 1 |"), "{text}");
    assert!(text.contains("within 2 px"), "{text}");
    let o = run(&["eval", "--random", "1", "--seed", "3", "--preset", "lab", "--method", "icesight", "--json"]);
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(doc["tolerance_px"], 2.0);
    assert_eq!(doc["scenes"][0]["seed"], 3);
    assert!(doc["rigs"]["lab"][0]["pooled_precision"].is_number(), "{doc}");
}

/// The `icesight` method's score on the scene of `cfg` with the pipeline stage `stage` on and off.
fn with_and_without(cfg: &SceneConfig, stage: &str) -> (PairScore, PairScore) {
    let scene = synth::render(cfg).expect("renders");
    let (w, h) = (scene.left.cols() as u32, scene.left.rows() as u32);
    let rect = Rectifier::new(&scene.calib, w, h).expect("rectifies");
    let pair = Pair { name: stage.into(), left: scene.left, right: scene.right, calib: Some(scene.calib), truth: Box::new(scene.truth) };
    let run = |on: bool| {
        let mut c = PipelineConfig::preset(Method::Icesight);
        c.set_stage(stage, on).expect("a stage");
        let mut p = Pipeline::new(c).expect("a pipeline");
        let o = evaluate_pair(&pair, Method::Icesight, &mut p, Some(&rect), &mut MatchResult::default());
        assert!(o.error.is_none(), "{o:?}");
        o.score
    };
    (run(true), run(false))
}

/// The `min_width` stage (`crop.lines_min_width_px`, the `icesight` preset's 30 px): a lab
/// conductor 41 px across at full size (2.6 m away), 20 px at the preset's s = 0.5, is worked at
/// the scale that makes it 30 px wide (s ≈ 0.73); the crop's mask keeps only its inner 70 %, so
/// at s = 0.5 the 15 px correlation patches around its key points lie half on the sky.
#[test]
fn a_narrow_conductor_is_worked_at_a_larger_scale() {
    let mut cfg = SceneConfig::preset(Preset::Lab, 3);
    (cfg.distance_m, cfg.wall_z_m) = (2.6, 6.0);
    let (with, without) = with_and_without(&cfg, "min_width");
    eprintln!("with: {with:?}\nwithout: {without:?}");
    assert!(with.precision >= 0.95, "precision {:.3} with the stage", with.precision);
    assert!(with.conductor_tp >= 30, "{} true conductor matches with the stage", with.conductor_tp);
    assert!(with.conductor_tp as f64 >= 1.5 * without.conductor_tp as f64, "{} true conductor matches with the stage, {} without", with.conductor_tp, without.conductor_tp);
}

/// The `limb` stage (`crop.lines_patch_clear_px`, the `icesight` preset's patch half-size 7): a
/// lab conductor of 120 mm at 0.8 m with a wall 1.5 m away and the second camera below (the
/// epipolar lines across the conductor). A correlation patch that takes in a silhouette is held
/// at the limb's disparity, and the limb is farther than the surface a key point a few px inside
/// it sees, so those matches land 2–3 px off. Measured at the commit that added the test: with
/// the stage 721 of 722 kept matches true, without 659 of 683 (precision 0.965): the first
/// assert fails without the stage.
#[test]
fn matches_off_the_limb_stay_true_on_a_vertical_baseline() {
    let mut cfg = SceneConfig::preset(Preset::Lab, 1);
    (cfg.vertical_baseline, cfg.distance_m, cfg.diameter_m) = (true, 0.8, 0.12);
    (cfg.background, cfg.wall_z_m) = (synth::Background::Wall, 1.5);
    let (with, without) = with_and_without(&cfg, "limb");
    eprintln!("with: {with:?}\nwithout: {without:?}");
    assert!(with.precision >= 0.99, "precision {:.3} ({} of {}) with the stage", with.precision, with.tp, with.kept);
    assert!(with.conductor_tp >= 300, "{} true conductor matches with the stage", with.conductor_tp);
    assert!(without.fp >= 5 * with.fp.max(1), "{} wrong matches without the stage, {} with", without.fp, with.fp);
}
