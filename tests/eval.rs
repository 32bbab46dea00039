//! Evaluation: counting on a hand-computable case, bad input, and the lab-suite targets.

use icesight::eval::{self, score, EvalOptions, GroundTruth, TOLERANCE_PX};
use icesight::pipeline::{Match, MatchResult, Method};
use std::path::PathBuf;

/// Truth: right = left shifted by (−10, 0); invisible for x ≥ 100; the conductor is y < 50.
struct Shift;

impl GroundTruth for Shift {
    fn correspond(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        (x < 100.0).then_some((x - 10.0, y))
    }
    fn on_conductor(&self, _x: f64, y: f64) -> bool {
        y < 50.0
    }
}

fn m(l: usize, r: usize, res: &MatchResult, inlier: bool) -> Match {
    Match { left: res.keypoints_left[l], right: res.keypoints_right[r], left_index: l as u32, right_index: r as u32, distance: 1.0, inlier }
}

#[test]
fn counting_by_hand() {
    let mut res = MatchResult::default();
    // Left key points: 0..3 visible with a right key point at their truth; 4 visible but no right key
    // point near its truth; 5 invisible (x ≥ 100).
    res.keypoints_left = vec![[20.0, 10.0], [30.0, 60.0], [40.0, 70.0], [50.0, 20.0], [60.0, 80.0], [120.0, 5.0]];
    res.keypoints_right = vec![[10.5, 10.0], [20.0, 61.5], [30.0, 70.0], [40.0, 20.0], [90.0, 90.0]];
    res.matches = vec![
        m(0, 0, &res, true),  // TP (0.5 px), on conductor
        m(1, 1, &res, true),  // TP (1.5 px), off conductor
        m(2, 3, &res, true),  // FP: wrong partner; left 2 stays a FN
        m(3, 3, &res, false), // correct but not kept: left 3 is a FN
        m(5, 4, &res, true),  // FP: no truth for an invisible point
        m(4, 4, &res, true),  // FP
    ];
    let s = score(&res, &Shift, TOLERANCE_PX);
    assert_eq!((s.kept, s.tp, s.fp), (5, 2, 3));
    // Matchable: left 0, 1, 2, 3 (left 4's truth (50, 80) has no right key point within 2 px).
    assert_eq!((s.matchable, s.fn_), (4, 2));
    assert!((s.precision - 0.4).abs() < 1e-12);
    assert!((s.recall - 0.5).abs() < 1e-12);
    assert!((s.f1 - 2.0 * 0.4 * 0.5 / 0.9).abs() < 1e-12);
    assert_eq!(s.conductor_tp, 1);
    let none = score(&MatchResult::default(), &Shift, TOLERANCE_PX);
    assert_eq!((none.precision, none.recall, none.f1), (0.0, 0.0, 0.0));
}

#[test]
fn bad_folders_fail_per_pair_and_eval_goes_on() {
    let root = crate::common::scratch("eval_bad");
    let empty = root.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    // A folder with unreadable images.
    let junk = root.join("junk");
    std::fs::create_dir_all(&junk).unwrap();
    std::fs::write(junk.join("left.png"), b"not a png").unwrap();
    std::fs::write(junk.join("right.png"), b"not a png").unwrap();
    // A uniform pair with valid truth: no key points, a zero-match result, not an error.
    let uniform = root.join("uniform");
    let scene = icesight::synth::render(&icesight::synth::SceneConfig::preset(icesight::synth::Preset::Lab, 1)).unwrap();
    scene.write(&uniform).unwrap();
    let grey = opencv::core::Mat::new_rows_cols_with_default(960, 1280, opencv::core::CV_8UC3, opencv::core::Scalar::all(200.0)).unwrap();
    for n in ["left.png", "right.png"] {
        icesight::image::write_png(uniform.join(n), &grey).unwrap();
    }
    // Mismatched sizes.
    let mismatch = root.join("mismatch");
    scene.write(&mismatch).unwrap();
    let small = opencv::core::Mat::new_rows_cols_with_default(100, 100, opencv::core::CV_8UC3, opencv::core::Scalar::all(200.0)).unwrap();
    icesight::image::write_png(mismatch.join("right.png"), &small).unwrap();
    let dirs: Vec<PathBuf> = vec![root.join("missing"), empty, junk, uniform, mismatch];
    let opts = EvalOptions { methods: Method::ALL.to_vec(), ..Default::default() };
    let report = eval::evaluate_dirs(&dirs, &opts).expect("eval runs");
    assert_eq!(report.pairs.len(), 5 * Method::ALL.len());
    let failed: Vec<&str> = report.failures().map(|f| f.0).collect();
    for name in ["missing", "empty", "junk", "mismatch"] {
        assert_eq!(failed.iter().filter(|&&f| f == name).count(), Method::ALL.len(), "{name} should fail for every method: {failed:?}");
    }
    for o in report.pairs.iter().filter(|o| o.pair == "uniform") {
        assert!(o.error.is_none(), "{:?}", o.error);
        assert_eq!(o.score.kept, 0);
    }
    assert!(report.pair_table().contains("ERROR"));
}

/// Issue 3's targets on the 20-pair mixed lab suite, every method reported.
/// `cargo test --release --test tests eval::lab_suite_targets -- --ignored --nocapture`
#[test]
#[ignore = "renders 20 scenes and runs 5 methods (~1 min); run explicitly"]
fn lab_suite_targets() {
    // Rendered once into the target folder and reused (the renderer is deterministic per seed).
    let root = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("lab_suite");
    let mut dirs = Vec::new();
    for (name, cfg) in eval::lab_suite(20) {
        let d = root.join(&name);
        if !d.join("truth.json").is_file() {
            icesight::synth::render(&cfg).unwrap().write(&d).unwrap();
        }
        dirs.push(d);
    }
    if let Ok(only) = std::env::var("ICESIGHT_PAIRS") {
        let keep: Vec<&str> = only.split(',').collect();
        dirs.retain(|d| keep.iter().any(|k| d.to_string_lossy().ends_with(k)));
    }
    let icesight_config = std::env::var("ICESIGHT_CONFIG").ok().map(|p| toml::from_str(&std::fs::read_to_string(p).unwrap()).unwrap());
    let plots = std::env::var_os("ICESIGHT_PLOTS").map(PathBuf::from);
    let methods = match std::env::var("ICESIGHT_METHODS") {
        Ok(s) => s.split(',').map(|n| Method::ALL.into_iter().find(|m| m.name() == n).expect("method name")).collect(),
        Err(_) => Method::ALL.to_vec(),
    };
    let opts = EvalOptions { methods, plots, icesight_config, ..Default::default() };
    let report = eval::evaluate_dirs(&dirs, &opts).unwrap();
    println!("{}", report.pair_table());
    println!("{}", report.summary_table());
    if let Some(ice) = report.summary.iter().find(|s| s.method == Method::Icesight) {
        assert_eq!(ice.failed, 0);
        assert!(ice.precision.mean >= 0.95, "precision {}", ice.precision);
        assert!(ice.recall.mean >= 0.85, "recall {}", ice.recall);
        assert!(ice.conductor_ok_fraction >= 0.95, "≥30 conductor matches in {:.0} % of pairs", 100.0 * ice.conductor_ok_fraction);
    }
}
