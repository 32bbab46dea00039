//! The scene generator against its own exact geometry and against the shared renderer's scenes.

use icesight::stereo::Rectifier;
use icesight::synth::{self, Eye, Hit, Preset, SceneConfig, Truth};
use opencv::prelude::*;

fn quiet(preset: Preset, seed: u64) -> SceneConfig {
    let mut c = SceneConfig::preset(preset, seed);
    c.noise_sigma = 0.0;
    c
}

#[test]
fn rendered_silhouette_width_matches_projected_cylinder_within_quarter_pixel() {
    for cfg in [quiet(Preset::Lab, 1), { let mut c = quiet(Preset::Lab, 5); c.random_pose = true; c.raw = true; c }] {
        let scene = synth::render(&cfg).expect("render");
        let mask = scene.left_mask.data_bytes().expect("mask");
        let w = cfg.width as usize;
        let mut worst: f64 = 0.0;
        for u in (60..w - 60).step_by(40) {
            let rendered: f64 = (0..cfg.height as usize).map(|v| mask[v * w + u] as f64 / 255.0).sum();
            let (top, bottom) = scene.truth.silhouette_rows(Eye::Left, u as f64).expect("conductor crosses the column");
            worst = worst.max((rendered - (bottom - top)).abs());
        }
        assert!(worst < 0.25, "rendered width differs from the projection by {worst:.3} px (raw={})", cfg.raw);
    }
}

#[test]
fn ground_truth_correspondence_reprojects_to_the_same_surface_point() {
    let mut cfg = quiet(Preset::Field, 3);
    cfg.raw = true;
    cfg.random_pose = true;
    let t = synth::geometry(&cfg).expect("geometry");
    let (mut on, mut off) = (0, 0);
    for v in (0..cfg.height).step_by(7) {
        for u in (0..cfg.width).step_by(53) {
            let (u, v) = (u as f64 + 0.3, v as f64 + 0.6);
            let Some(c) = t.correspond(u, v) else { continue };
            let left_hit = t.trace(Eye::Left, u, v);
            let right_hit = t.trace(Eye::Right, c.x_right, c.y_right);
            match (left_hit, right_hit) {
                (Hit::Conductor(a), Hit::Conductor(b)) | (Hit::Wall(a), Hit::Wall(b)) => {
                    assert!((a - b).norm() < 1e-7, "({u},{v}) -> ({},{}) hits points {} m apart", c.x_right, c.y_right, (a - b).norm());
                    if c.on_conductor { on += 1 } else { off += 1 }
                }
                other => panic!("({u},{v}): left and right see different things: {other:?}"),
            }
        }
    }
    assert!(on > 20 && off > 1000, "too few points checked: {on} on the conductor, {off} off");
}

#[test]
fn raw_scene_rectified_by_opencv_puts_correspondences_on_one_row() {
    let mut cfg = quiet(Preset::Lab, 7);
    cfg.raw = true;
    cfg.random_pose = true;
    let t = synth::geometry(&cfg).expect("geometry");
    let calib = synth::calibration(&t);
    let rect = Rectifier::new(&calib, cfg.width, cfg.height).expect("rectify");
    let mut worst: f64 = 0.0;
    let mut n = 0;
    for v in (20..cfg.height - 20).step_by(23) {
        for u in (20..cfg.width - 20).step_by(31) {
            let Some(c) = t.correspond(u as f64, v as f64) else { continue };
            let l = rect.left_to_rectified(u as f64, v as f64);
            let r = rect.right_to_rectified(c.x_right, c.y_right);
            worst = worst.max((l.1 - r.1).abs());
            n += 1;
        }
    }
    assert!(n > 500, "only {n} correspondences");
    assert!(worst < 0.1, "rectified rows differ by up to {worst:.4} px");
}

#[test]
fn rendering_is_deterministic_for_a_seed() {
    let mut cfg = SceneConfig::preset(Preset::Lab, 11);
    cfg.width = 320;
    cfg.height = 240;
    cfg.focal_px = 325.0;
    cfg.snow_flakes = 20;
    let a = synth::render(&cfg).expect("render");
    let b = synth::render(&cfg).expect("render");
    assert_eq!(a.left.data_bytes().unwrap(), b.left.data_bytes().unwrap());
    assert_eq!(a.right.data_bytes().unwrap(), b.right.data_bytes().unwrap());
    cfg.seed = 12;
    let c = synth::render(&cfg).expect("render");
    assert_ne!(a.left.data_bytes().unwrap(), c.left.data_bytes().unwrap());
}

#[test]
fn written_truth_file_reads_back_as_the_same_geometry() {
    let mut cfg = SceneConfig::preset(Preset::Lab, 4);
    cfg.width = 320;
    cfg.height = 240;
    cfg.focal_px = 325.0;
    cfg.raw = true;
    let scene = synth::render(&cfg).expect("render");
    let dir = crate::common::scratch("synth-truth-roundtrip");
    scene.write(&dir).expect("write");
    let back = Truth::load(&dir).expect("load truth");
    assert_eq!(back.width, scene.truth.width);
    assert!((back.r - scene.truth.r).abs().max() < 1e-12);
    assert!((back.axis_point - scene.truth.axis_point).norm() < 1e-12);
    let calib = icesight::calib::StereoCalib::load(&dir.join("calib.yml")).expect("calib");
    assert_eq!(calib, scene.calib);
}

/// The shared scenes come from a renderer that is not ours: our geometry must reproduce their masks.
#[test]
fn shared_scenes_silhouettes_match_our_geometry() {
    let Some(data) = crate::common::shared_data("shared_scenes_silhouettes_match_our_geometry") else { return };
    for name in ["lab-1", "lab-2-raw-dim", "field-3", "field-4-raw-snow"] {
        let dir = data.join("scenes").join(name);
        let truth = Truth::load(&dir).expect("shared truth.json");
        let mask = icesight::image::read(dir.join("left_mask.png"), icesight::image::Mode::Grey).expect("mask");
        let bytes = mask.data_bytes().expect("bytes");
        let w = truth.width as usize;
        let mut worst: f64 = 0.0;
        for u in (100..w - 100).step_by(97) {
            let covered: f64 = (0..truth.height as usize).map(|v| bytes[v * w + u] as f64 / 255.0).sum();
            let (top, bottom) = truth.silhouette_rows(Eye::Left, u as f64).expect("crosses");
            worst = worst.max((covered - (bottom - top)).abs());
        }
        assert!(worst < 1.0, "{name}: shared mask width differs from our projection by {worst:.2} px");
    }
}
