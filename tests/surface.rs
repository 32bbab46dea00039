//! Issue 16, part 3: key-point matches join the measurement only where they lie on the fitted
//! cylinder; the others are counted and left out.

use icesight::measure::{measure_rectified, Details, MeasureConfig, Quality, Workspace};
use icesight::stereo::Rectifier;
use icesight::synth::{self, Preset, SceneConfig};
use opencv::core::Mat;

#[test]
fn matches_off_the_fitted_surface_are_counted_and_left_out() {
    let scene = synth::render(&SceneConfig::preset(Preset::Lab, 1)).expect("render");
    let rect = Rectifier::new(&scene.calib, 1280, 960).expect("rectifier");
    let (mut l, mut r) = (Mat::default(), Mat::default());
    rect.remap_pair(&scene.left, &scene.right, &mut l, &mut r).expect("remap");
    let cfg = MeasureConfig::default();
    // Stand-ins for the pipeline's matches: the measurement's own texture matches (on the
    // surface), and every fifth of them again with its right point 4 px off along the row
    // (a wrong partner in the band, 4 px of disparity in front of the conductor).
    let mut d = Details::default();
    let alone = measure_rectified(&mut Workspace::default(), &rect, &l, &r, &[], &cfg, &mut d);
    assert_eq!(alone.quality, Quality::Ok);
    let good: Vec<[f64; 4]> = d.texture.iter().map(|(m, _)| *m).collect();
    let wrong: Vec<[f64; 4]> = good.iter().step_by(5).map(|m| [m[0], m[1], m[2] - 4.0, m[3]]).collect();
    assert!(good.len() > 100, "{} texture matches", good.len());
    let extra: Vec<[f64; 4]> = good.iter().chain(&wrong).copied().collect();
    let mut d = Details::default();
    let m = measure_rectified(&mut Workspace::default(), &rect, &l, &r, &extra, &cfg, &mut d);
    eprintln!("{} good + {} wrong extra matches: {} verified, {} rejected; D {:.3} mm (alone {:.3}, truth {:.3})", good.len(), wrong.len(), d.matches_verified, d.matches_rejected, m.diameter_mm, alone.diameter_mm, scene.truth.diameter_m * 1e3);
    assert_eq!(m.quality, Quality::Ok, "{:?}", m.reason);
    assert_eq!(d.matches_verified + d.matches_rejected, extra.len(), "every match is inside the band");
    assert!(d.matches_rejected >= wrong.len(), "the {} wrong matches must be rejected ({} were)", wrong.len(), d.matches_rejected);
    assert!(d.matches_rejected <= wrong.len() + good.len() / 20, "at most 5 % of the good ones rejected ({} of {})", d.matches_rejected - wrong.len(), good.len());
    assert!((m.diameter_mm - scene.truth.diameter_m * 1e3).abs() < 1.0, "diameter {:.3} mm", m.diameter_mm);
}
