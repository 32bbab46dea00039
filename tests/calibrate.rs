//! `calibrate` on real chessboard pairs (OpenCV's samples) and on pairs the generator renders.

use icesight::calib::calibrate::{calibrate, BoardSpec};
use icesight::synth::chessboard::{render_board, Chessboard};
use icesight::synth::{self, Eye, Preset, Rng, SceneConfig};

#[test]
fn opencv_sample_pairs_calibrate_below_one_pixel() {
    let Some(data) = crate::common::shared_data("opencv_sample_pairs_calibrate_below_one_pixel") else { return };
    let dir = data.join("opencv-stereo");
    let mut pairs = Vec::new();
    for i in [1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14] {
        let read = |side: &str| icesight::image::read(dir.join(format!("{side}{i:02}.jpg")), icesight::image::Mode::Colour).expect("read");
        pairs.push((format!("{i:02}"), read("left"), read("right")));
    }
    let rep = calibrate(&pairs, &BoardSpec { cols: 9, rows: 6, square_m: 0.025 }).expect("calibrate");
    eprintln!("opencv samples: {} used, rejected {:?}, RMS {:.3} px, epipolar {:.3} px, rows mean {:.3} max {:.3} px, f {:.1}, B {:.4} m", rep.used.len(), rep.rejected, rep.rms_px, rep.epipolar_px, rep.rectified_rows_px.0, rep.rectified_rows_px.1, rep.calib.left.fx, rep.calib.baseline_m());
    assert!(rep.used.len() >= 10, "used only {:?}", rep.used);
    assert!(rep.rms_px < 1.0, "RMS {:.3} px", rep.rms_px);
    assert!(rep.rectified_rows_px.1 < 1.0, "rectified rows differ by up to {:.3} px", rep.rectified_rows_px.1);
}

#[test]
fn rendered_chessboards_give_back_focal_length_and_baseline_within_half_a_percent() {
    let mut cfg = SceneConfig::preset(Preset::Lab, 21);
    cfg.width = 800;
    cfg.height = 600;
    cfg.focal_px = 812.5;
    cfg.raw = true;
    let truth = synth::geometry(&cfg).expect("geometry");
    let mut rng = Rng::new(5);
    let mut pairs = Vec::new();
    for i in 0..12 {
        let board = Chessboard::random(9, 6, 0.04, 0.9, &mut rng);
        let l = render_board(&truth, &board, Eye::Left, 1.0, 100 + i).expect("left");
        let r = render_board(&truth, &board, Eye::Right, 1.0, 200 + i).expect("right");
        pairs.push((format!("pose{i}"), l, r));
    }
    // A pair without a board is rejected with its reason, not fatal.
    let blank = opencv::core::Mat::new_rows_cols_with_default(600, 800, opencv::core::CV_8UC3, opencv::core::Scalar::all(128.0)).unwrap();
    pairs.push(("blank".into(), blank.clone(), blank));
    let rep = calibrate(&pairs, &BoardSpec { cols: 9, rows: 6, square_m: 0.04 }).expect("calibrate");
    let c = &rep.calib;
    let rel = |a: f64, b: f64| (a - b).abs() / b;
    eprintln!("rendered: {} used, RMS {:.3} px, fx {:.2} (truth {:.2}), fx2 {:.2} (truth {:.2}), B {:.5} (truth {:.5})", rep.used.len(), rep.rms_px, c.left.fx, truth.left.fx, c.right.fx, truth.right.fx, c.baseline_m(), truth.t.norm());
    assert_eq!(rep.rejected.len(), 1);
    assert!(rep.rejected[0].1.contains("not found"), "{:?}", rep.rejected);
    assert!(rel(c.left.fx, truth.left.fx) < 0.005 && rel(c.left.fy, truth.left.fy) < 0.005, "left focal off");
    assert!(rel(c.right.fx, truth.right.fx) < 0.005 && rel(c.right.fy, truth.right.fy) < 0.005, "right focal off");
    assert!(rel(c.baseline_m(), truth.t.norm()) < 0.005, "baseline {:.5} vs {:.5}", c.baseline_m(), truth.t.norm());
    assert!(rep.rms_px < 0.5);
}
