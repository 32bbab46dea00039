//! The pipeline end to end: on rendered scenes (crop against the true silhouette, buffer reuse)
//! and on real data with ground truth no one here made (Middlebury, Oxford), when present.

use icesight::eval::{score, DisparityTruth, HomographyTruth, TOLERANCE_PX};
use icesight::pipeline::crop::{CropConfig, Cropper};
use icesight::pipeline::preprocess::{PreprocessConfig, Preprocessor};
use icesight::pipeline::{Geometry, MatchResult, Method, Pipeline, PipelineConfig};
use icesight::synth::{self, Preset, SceneConfig};
use opencv::prelude::*;
use std::path::Path;

#[test]
fn crop_contains_the_rendered_conductors_bounding_box() {
    for (seed, pose) in [(1, false), (5, true), (9, true)] {
        let mut cfg = SceneConfig::preset(Preset::Lab, seed);
        cfg.random_pose = pose;
        let scene = synth::render(&cfg).unwrap();
        // True bounding box of the silhouette (coverage > 0) in input pixels.
        let (w, h) = (scene.left_mask.cols(), scene.left_mask.rows());
        let m = scene.left_mask.data_bytes().unwrap();
        let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
        for y in 0..h {
            for x in 0..w {
                if m[(y * w + x) as usize] > 0 {
                    (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
                }
            }
        }
        let pre = PreprocessConfig::default();
        let s = pre.scale;
        let mut work = opencv::core::Mat::default();
        Preprocessor::default().apply(&pre, &scene.left, &mut work).unwrap();
        let crop = Cropper::default().find(&CropConfig::default(), &work, s).unwrap();
        assert!(crop.found, "seed {seed}: no conductor");
        let r = crop.rect;
        // Working pixel of input pixel p: (p + ½)s − ½; the box's far edge is x1 + 1.
        let (wx0, wy0) = ((x0 as f64 + 0.5) * s - 0.5, (y0 as f64 + 0.5) * s - 0.5);
        let (wx1, wy1) = ((x1 as f64 + 1.5) * s - 0.5, (y1 as f64 + 1.5) * s - 0.5);
        assert!(
            r.x as f64 <= wx0.max(0.0) && r.y as f64 <= wy0 && (r.x + r.width) as f64 >= wx1.min(work.cols() as f64) && (r.y + r.height) as f64 >= wy1,
            "seed {seed}: crop {r:?} misses the silhouette box ({wx0:.1},{wy0:.1})–({wx1:.1},{wy1:.1})"
        );
        assert!((r.height as f64) < 0.6 * work.rows() as f64, "seed {seed}: crop {r:?} is most of the frame (the sky?)");
    }
}

#[test]
fn rerun_reuses_buffers_and_gives_the_same_answer() {
    let scene = synth::render(&SceneConfig::preset(Preset::Lab, 2)).unwrap();
    let rect = icesight::stereo::Rectifier::new(&scene.calib, 1280, 960).unwrap();
    let mut p = Pipeline::for_method(Method::Icesight).unwrap();
    let mut a = MatchResult::default();
    let mut b = MatchResult::default();
    p.run_into(&scene.left, &scene.right, &Geometry::Calibrated(&rect), &mut a).unwrap();
    let cap = a.matches.capacity();
    p.run_into(&scene.left, &scene.right, &Geometry::Calibrated(&rect), &mut a).unwrap();
    p.run_into(&scene.left, &scene.right, &Geometry::Calibrated(&rect), &mut b).unwrap();
    // Debug text compares NaN right points (rejected correlation candidates) as equal.
    let diff = a.matches.iter().zip(&b.matches).filter(|(x, y)| format!("{x:?}") != format!("{y:?}")).count();
    assert!(a.matches.len() == b.matches.len() && diff == 0, "{} vs {} matches, {diff} differ; first: {:?}", a.matches.len(), b.matches.len(), a.matches.iter().zip(&b.matches).find(|(x, y)| format!("{x:?}") != format!("{y:?}")));
    assert_eq!(a.matches.capacity(), cap, "the result's buffers should be reused");
    assert!(a.kept_count() > 30);
}

#[test]
fn bad_images_are_errors_not_panics() {
    let mut p = Pipeline::new(PipelineConfig::default()).unwrap();
    let empty = opencv::core::Mat::default();
    let img = opencv::core::Mat::new_rows_cols_with_default(64, 64, opencv::core::CV_8UC3, opencv::core::Scalar::all(9.0)).unwrap();
    let small = opencv::core::Mat::new_rows_cols_with_default(32, 64, opencv::core::CV_8UC3, opencv::core::Scalar::all(9.0)).unwrap();
    assert!(p.run(&empty, &img, &Geometry::Raw).is_err());
    assert!(p.run(&img, &small, &Geometry::Raw).is_err());
    let r = p.run(&img, &img, &Geometry::rectified(20.0)).unwrap();
    assert_eq!(r.kept_count(), 0, "a uniform pair has nothing to match");
}

fn read(p: &Path) -> opencv::core::Mat {
    icesight::image::read(p, icesight::image::Mode::Colour).unwrap()
}

/// `ndisp=` from a Middlebury calib.txt (irregular spacing).
fn ndisp(calib: &Path) -> f64 {
    let text = std::fs::read_to_string(calib).unwrap();
    text.lines().find_map(|l| l.trim().strip_prefix("ndisp=").map(|v| v.trim().parse::<f64>().unwrap())).unwrap()
}

#[test]
fn middlebury_rectified_precision_at_least_0_9() {
    let Some(data) = crate::common::shared_data("middlebury_rectified_precision_at_least_0_9") else { return };
    // The conductor crop and its mask assume a conductor, s = 0.5 and the correlation fill are
    // tuned for 1280-px conductor frames: on these general 718-px scenes the icesight chain runs
    // with the crop off, s = 1 and no fill (`middlebury_variants` prints the other settings).
    let mut cfg = PipelineConfig::preset(Method::Icesight);
    cfg.set_stage("crop", false).unwrap();
    cfg.preprocess.scale = 1.0;
    cfg.matching.fill = false;
    let mut pipe = Pipeline::new(cfg).unwrap();
    let mut total = (0usize, 0usize);
    for scene in ["Adirondack", "ArtL", "Motorcycle", "Piano", "Pipes"] {
        let d = data.join("middlebury").join(scene);
        let truth = DisparityTruth::load(&d.join("disp0GT.pfm"), Some(&d.join("mask0nocc.png"))).unwrap();
        let (l, r) = (read(&d.join("im0.png")), read(&d.join("im1.png")));
        let geom = Geometry::rectified(ndisp(&d.join("calib.txt")));
        let res = pipe.run(&l, &r, &geom).unwrap();
        let s = score(&res, &truth, TOLERANCE_PX);
        println!("middlebury {scene:<11} icesight --rectified: kept {:>4}, precision {:.3}, recall {:.3}, {:.1} ms", s.kept, s.precision, s.recall, res.timings.total_ms);
        total = (total.0 + s.tp, total.1 + s.tp + s.fp);
        assert!(s.kept >= 20, "{scene}: only {} matches kept", s.kept);
        assert!(s.precision >= 0.8, "{scene}: precision {:.3} < 0.8", s.precision);
    }
    let pooled = total.0 as f64 / total.1.max(1) as f64;
    println!("middlebury pooled precision {pooled:.3}");
    assert!(pooled >= 0.9, "pooled precision over the five pairs {pooled:.3} < 0.9");
}

/// The pipeline's pooled precision on the five pairs, with the per-pair (name, kept, precision, ms).
fn middlebury_run(data: &Path, cfg: PipelineConfig) -> (f64, Vec<(&'static str, usize, f64, f64)>) {
    let mut pipe = Pipeline::new(cfg).unwrap();
    let (mut tp, mut judged, mut rows) = (0, 0, Vec::new());
    for scene in ["Adirondack", "ArtL", "Motorcycle", "Piano", "Pipes"] {
        let d = data.join("middlebury").join(scene);
        let truth = DisparityTruth::load(&d.join("disp0GT.pfm"), Some(&d.join("mask0nocc.png"))).unwrap();
        let res = pipe.run(&read(&d.join("im0.png")), &read(&d.join("im1.png")), &Geometry::rectified(ndisp(&d.join("calib.txt")))).unwrap();
        let s = score(&res, &truth, TOLERANCE_PX);
        (tp, judged) = (tp + s.tp, judged + s.tp + s.fp);
        rows.push((scene, s.kept, s.precision, res.timings.total_ms));
    }
    (tp as f64 / judged.max(1) as f64, rows)
}

/// Issue 16's target for the `general` preset: pooled precision ≥ 0.95 at 2 px on the five
/// Middlebury pairs with ≥ 150 kept matches on each; plain OpenCV SIFT + ratio + same row printed
/// beside it (`cargo test --release --test tests pipeline::middlebury_general -- --nocapture`).
#[test]
fn middlebury_general_precision_0_95_with_150_kept_per_pair() {
    let Some(data) = crate::common::shared_data("middlebury_general_precision_0_95_with_150_kept_per_pair") else { return };
    // The baseline: OpenCV's SIFT, brute force with Lowe's 0.75 over the whole right image,
    // then the same row (|Δy| ≤ 1.5 px) and 0 ≤ d ≤ ndisp; nothing else.
    let mut base = PipelineConfig::preset(Method::Sift);
    base.refine.model = icesight::pipeline::refine::Model::Epipolar;
    (base.refine.consistency_px, base.refine.subpixel) = (0.0, false);
    let (base_pooled, base_rows) = middlebury_run(&data, base);
    let (pooled, rows) = middlebury_run(&data, PipelineConfig::preset(Method::General));
    for ((scene, kept, p, ms), (_, bk, bp, bms)) in rows.iter().zip(&base_rows) {
        println!("middlebury {scene:<11} general: kept {kept:>5}, precision {p:.3}, {ms:>6.0} ms | sift+ratio+row: kept {bk:>4}, precision {bp:.3}, {bms:>5.0} ms");
    }
    println!("middlebury pooled precision: general {pooled:.3}, sift+ratio+row {base_pooled:.3}");
    for (scene, kept, _, _) in &rows {
        assert!(*kept >= 150, "{scene}: only {kept} matches kept (target ≥ 150)");
    }
    assert!(pooled >= 0.95, "pooled precision {pooled:.3} < 0.95");
}

#[test]
#[ignore = "exploration: cargo test --release --test tests pipeline::middlebury_variants -- --ignored --nocapture"]
fn middlebury_variants() {
    let Some(data) = crate::common::shared_data("middlebury_variants") else { return };
    type Variant<'a> = (&'a str, &'a dyn Fn(&mut PipelineConfig));
    let variants: [Variant; 4] = [
        ("crop off", &|_c| {}),
        ("crop off, s=1", &|c| c.preprocess.scale = 1.0),
        ("crop off, fill off", &|c| c.matching.fill = false),
        ("crop off, s=1, fill off", &|c| {
            c.preprocess.scale = 1.0;
            c.matching.fill = false
        }),
    ];
    for (name, f) in variants {
        let mut cfg = PipelineConfig::preset(Method::Icesight);
        cfg.set_stage("crop", false).unwrap();
        f(&mut cfg);
        let mut pipe = Pipeline::new(cfg).unwrap();
        let mut line = format!("{name:<24}");
        for scene in ["Adirondack", "ArtL", "Motorcycle", "Piano", "Pipes"] {
            let d = data.join("middlebury").join(scene);
            let truth = DisparityTruth::load(&d.join("disp0GT.pfm"), Some(&d.join("mask0nocc.png"))).unwrap();
            let res = pipe.run(&read(&d.join("im0.png")), &read(&d.join("im1.png")), &Geometry::rectified(ndisp(&d.join("calib.txt")))).unwrap();
            let s = score(&res, &truth, TOLERANCE_PX);
            line += &format!(" {scene} P {:.3} R {:.3} n {:>4} |", s.precision, s.recall, s.kept);
        }
        println!("{line}");
    }
}

#[test]
fn oxford_homography_precision_is_reported() {
    let Some(data) = crate::common::shared_data("oxford_homography_precision_is_reported") else { return };
    for method in [Method::Paper, Method::Icesight] {
        let mut pipe = Pipeline::for_method(method).unwrap();
        for seq in ["graf", "boat", "bikes"] {
            let d = data.join("oxford").join(seq);
            let l = read(&d.join("img1.png"));
            for n in [2, 4] {
                let r = read(&d.join(format!("img{n}.png")));
                let truth = HomographyTruth::load(&d.join(format!("H1to{n}p.xml")), r.cols() as f64, r.rows() as f64).unwrap();
                // Different sizes in a sequence are not a stereo pair: report, do not fail.
                match pipe.run(&l, &r, &Geometry::Raw) {
                    Ok(res) => {
                        let s = score(&res, &truth, TOLERANCE_PX);
                        println!("oxford {seq} 1→{n} {method:<8}: kept {:>4}, precision {:.3}, recall {:.3}", s.kept, s.precision, s.recall);
                    }
                    Err(e) => println!("oxford {seq} 1→{n} {method:<8}: {e}"),
                }
            }
        }
    }
}
