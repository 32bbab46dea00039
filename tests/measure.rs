//! The measurement against exact synthetic ground truth.

use icesight::measure::{measure_rectified, Details, MeasureConfig, Quality, Reason, Workspace};
use icesight::stereo::Rectifier;
use icesight::synth::{self, Eye, Preset, SceneConfig};
use opencv::core::Mat;

fn run(cfg: &SceneConfig) -> (icesight::measure::Measurement, icesight::measure::Details, synth::Scene, Rectifier) {
    let scene = synth::render(cfg).expect("render");
    let rect = Rectifier::new(&scene.calib, cfg.width, cfg.height).expect("rectifier");
    let (mut l, mut r) = (Mat::default(), Mat::default());
    rect.remap_pair(&scene.left, &scene.right, &mut l, &mut r).expect("remap");
    let mut d = Details::default();
    let m = measure_rectified(&mut Workspace::default(), &rect, &l, &r, &[], &MeasureConfig::default(), &mut d);
    (m, d, scene, rect)
}

#[test]
fn silhouette_edges_are_subpixel_accurate() {
    for (name, cfg) in [("lab", SceneConfig::preset(Preset::Lab, 1)), ("lab pose", { let mut c = SceneConfig::preset(Preset::Lab, 3); c.random_pose = true; c })] {
        let (_, d, scene, rect) = run(&cfg);
        let (sil, _) = d.silhouettes.expect("silhouettes");
        let mut errs = Vec::new();
        for e in [&sil.a, &sil.b] {
            for &(x, y) in e.points.iter().step_by(5) {
                let (u, v) = rect.left_to_input(x, y);
                let (top, bottom) = scene.truth.silhouette_rows(Eye::Left, u).expect("truth");
                errs.push((v - top).abs().min((v - bottom).abs()));
            }
        }
        errs.sort_by(f64::total_cmp);
        let median = errs[errs.len() / 2];
        eprintln!("{name}: edge error median {median:.3} px, 90% {:.3} px over {}", errs[errs.len() * 9 / 10], errs.len());
        assert!(median < 0.1, "{name}: median edge error {median:.3} px");
    }
}

fn lab(seed: u64, f: impl Fn(&mut SceneConfig)) -> SceneConfig {
    let mut c = SceneConfig::preset(Preset::Lab, seed);
    f(&mut c);
    c
}

/// Sub-millimetre diameter (so thickness within half of that) on the lab rig, over poses, raw
/// (distorted, rotated) rigs, blur, snow and a vertical baseline; every number flagged ok.
#[test]
fn lab_diameter_is_within_one_millimetre_of_truth() {
    let cases = [
        ("clean", lab(1, |_| {})),
        ("pose", lab(3, |c| c.random_pose = true)),
        ("raw dim", lab(2, |c| { c.raw = true; c.random_pose = true; c.gain = 0.6; })),
        ("blur", lab(5, |c| c.blur_sigma = 1.5)),
        ("snow", lab(6, |c| c.snow_flakes = 60)),
        ("raw pose", lab(7, |c| { c.raw = true; c.random_pose = true; })),
        ("vertical", lab(8, |c| c.vertical_baseline = true)),
    ];
    for (name, cfg) in cases {
        let (m, _, scene, _) = run(&cfg);
        let truth_mm = scene.truth.diameter_m * 1000.0;
        let err = m.diameter_mm - truth_mm;
        eprintln!("{name}: D {:.3} ± {:.3} mm (error {err:+.3}), distance {:.4} m (truth {:.4}), {:?}", m.diameter_mm, m.diameter_sigma_mm, m.distance_m, scene.truth.axis_distance_m(), m.quality);
        assert_eq!(m.quality, Quality::Ok, "{name}: {:?}", m.reason);
        assert!(err.abs() < 1.0, "{name}: diameter error {err:+.3} mm");
        assert!((m.distance_m - scene.truth.axis_distance_m()).abs() < 0.005, "{name}: distance {:.4}", m.distance_m);
        assert!(m.diameter_sigma_mm > 0.0 && m.diameter_sigma_mm < 1.0);
        let t_err = m.radial_thickness_mm - (truth_mm - 28.1) / 2.0;
        assert!(t_err.abs() < 0.5, "{name}: thickness error {t_err:+.3} mm");
    }
}

#[test]
fn no_conductor_and_uniform_images_are_invalid_not_numbers() {
    let cfg = lab(1, |c| { c.width = 320; c.height = 240; c.focal_px = 325.0; });
    let scene = synth::render(&cfg).expect("render");
    let rect = Rectifier::new(&scene.calib, 320, 240).expect("rect");
    let sky = Mat::new_rows_cols_with_default(240, 320, opencv::core::CV_8UC3, opencv::core::Scalar::all(235.0)).unwrap();
    let black = Mat::new_rows_cols_with_default(240, 320, opencv::core::CV_8UC3, opencv::core::Scalar::all(0.0)).unwrap();
    for (name, img, reason) in [("sky", &sky, Reason::ConductorNotFound), ("black", &black, Reason::TooDark)] {
        let m = measure_rectified(&mut Workspace::default(), &rect, img, img, &[], &MeasureConfig::default(), &mut Details::default());
        assert_eq!(m.quality, Quality::Invalid, "{name}");
        assert_eq!(m.reason, reason, "{name}");
        assert!(m.diameter_mm.is_nan());
    }
    let small = Mat::new_rows_cols_with_default(100, 100, opencv::core::CV_8UC3, opencv::core::Scalar::all(128.0)).unwrap();
    let m = measure_rectified(&mut Workspace::default(), &rect, &small, &small, &[], &MeasureConfig::default(), &mut Details::default());
    assert_eq!(m.reason, Reason::CalibrationMismatch);
}

/// Scenes from a renderer that is not ours: numbers flagged ok are within 1.5 mm, degraded ones
/// within 3σ, and the scenes we cannot measure say so instead of giving a number. Three of the
/// four give a number (`ok` or `degraded`); `field-4-raw-snow` is `ok` (0.85 mm low, σ 0.86) or
/// `degraded` (σ 2.6) as one of its right image's silhouettes falls just under or just over
/// the lopsided-gradient margin (inner / outer half 1.2; see `measure::outside`), which small
/// changes of the edges move it across.
#[test]
fn shared_scenes_from_another_renderer_measure_or_say_why_not() {
    let Some(data) = crate::common::shared_data("shared_scenes_from_another_renderer_measure_or_say_why_not") else { return };
    let mut numbers = 0;
    for name in ["lab-1", "lab-2-raw-dim", "field-3", "field-4-raw-snow"] {
        let dir = data.join("scenes").join(name);
        let truth = synth::Truth::load(&dir).expect("truth");
        let calib = icesight::calib::StereoCalib::load(&dir.join("calib.yml")).expect("calib");
        let read = |f: &str| icesight::image::read(dir.join(f), icesight::image::Mode::Colour).expect("image");
        let rect = Rectifier::new(&calib, truth.width, truth.height).expect("rectifier");
        let (mut l, mut r) = (Mat::default(), Mat::default());
        rect.remap_pair(&read("left.png"), &read("right.png"), &mut l, &mut r).expect("remap");
        let m = measure_rectified(&mut Workspace::default(), &rect, &l, &r, &[], &MeasureConfig::default(), &mut Details::default());
        let err = m.diameter_mm - truth.diameter_m * 1000.0;
        eprintln!("{name}: D {:.3} ± {:.3} mm (error {err:+.3}), {:?} {:?}", m.diameter_mm, m.diameter_sigma_mm, m.quality, m.reason);
        match m.quality {
            Quality::Ok => assert!(err.abs() < 1.5, "{name}: ok with an error of {err:+.3} mm"),
            Quality::Degraded => assert!(err.abs() <= 3.0 * m.diameter_sigma_mm, "{name}: degraded with an error of {err:+.3} mm, σ {:.3}", m.diameter_sigma_mm),
            Quality::Invalid => assert_ne!(m.reason, Reason::None, "{name}: invalid but no reason"),
        }
        numbers += usize::from(m.quality != Quality::Invalid);
    }
    assert!(numbers >= 3, "only {numbers} of 4 shared scenes measured");
}

/// Issue 6: the workspace and details are reused from one measurement to the next; a reused pair
/// gives exactly the answer of fresh ones, whatever was measured before (other scenes, an
/// invalid one, one or two locator hypotheses).
#[test]
fn a_reused_workspace_gives_the_answers_of_fresh_ones() {
    let half = |c: &mut SceneConfig| { c.width = 640; c.height = 480; c.focal_px /= 2.0; };
    let configs = [lab(1, half), lab(3, |c| { half(c); c.random_pose = true; }), lab(7, |c| { half(c); c.raw = true; c.random_pose = true; }), lab(8, |c| { half(c); c.vertical_baseline = true; })];
    let mut pairs = Vec::new();
    for cfg in &configs {
        let scene = synth::render(cfg).expect("render");
        let rect = Rectifier::new(&scene.calib, cfg.width, cfg.height).expect("rectifier");
        let (mut l, mut r) = (Mat::default(), Mat::default());
        rect.remap_pair(&scene.left, &scene.right, &mut l, &mut r).expect("remap");
        pairs.push((rect, l, r));
    }
    // A full-size fixture whose second hypothesis wins, and a sky without a conductor.
    let dir = crate::common::fixtures().join("lab-2-raw-dim");
    let read = |f: &str| icesight::image::read(dir.join(f), icesight::image::Mode::Colour).expect("image");
    let rect = Rectifier::new(&icesight::calib::StereoCalib::load(&dir.join("calib.yml")).expect("calib"), 1280, 960).expect("rectifier");
    let (mut l, mut r) = (Mat::default(), Mat::default());
    rect.remap_pair(&read("left.png"), &read("right.png"), &mut l, &mut r).expect("remap");
    pairs.push((rect, l, r));
    let sky = Mat::new_rows_cols_with_default(480, 640, opencv::core::CV_8UC3, opencv::core::Scalar::all(235.0)).unwrap();
    let (mut ws, mut details) = (Workspace::default(), Details::default());
    let cfg = MeasureConfig::default();
    const SKY: usize = 5;
    for (k, i) in [0, 4, 1, SKY, 2, 4, 3, 0, 2, SKY, 1, 3, 4].into_iter().enumerate() {
        let (rect, l, r) = &pairs[if i == SKY { 0 } else { i }];
        let (l, r) = if i == SKY { (&sky, &sky) } else { (l, r) };
        let reused = measure_rectified(&mut ws, rect, l, r, &[], &cfg, &mut details);
        let mut fresh_details = Details::default();
        let fresh = measure_rectified(&mut Workspace::default(), rect, l, r, &[], &cfg, &mut fresh_details);
        eprintln!("measurement {k} (pair {i}): {:?} ({:?}), D {:.3} mm", reused.quality, reused.reason, reused.diameter_mm);
        // Debug text compares the numbers bit for bit, NaN included.
        assert_eq!(format!("{reused:?}"), format!("{fresh:?}"), "measurement {k} (pair {i})");
        assert_eq!((details.bands, &details.silhouettes, &details.texture), (fresh_details.bands, &fresh_details.silhouettes, &fresh_details.texture), "details of measurement {k} (pair {i})");
        assert_eq!(details.fit.map(|f| format!("{:?}", f.fit)), fresh_details.fit.map(|f| format!("{:?}", f.fit)), "fit of measurement {k} (pair {i})");
    }
}

/// A locator that finds the conductor in one camera and a texture line in the other must not
/// fit a cylinder to the two: the field rig with a vertical baseline, seed 20, once reported
/// D 4.25 mm "ok" (truth 70 mm) from a left band crossing the right one at 30°. Now the two
/// cameras' bands must run the same way; whatever comes out, no wrong number is "ok".
#[test]
fn bands_that_disagree_between_the_cameras_give_no_ok_number() {
    let mut cfg = SceneConfig::preset(Preset::Field, 20);
    cfg.vertical_baseline = true;
    let (m, d, scene, _) = run(&cfg);
    let truth_mm = scene.truth.diameter_m * 1000.0;
    eprintln!("field vertical seed 20: D {:.3} mm (truth {truth_mm}), {:?} {:?}", m.diameter_mm, m.quality, m.reason);
    if m.quality == Quality::Ok {
        assert!((m.diameter_mm - truth_mm).abs() < 3.0, "ok with D {:.3} mm against {truth_mm}", m.diameter_mm);
    }
    if let Some((l, r)) = d.bands {
        let angle = (l.axis.theta - r.axis.theta).rem_euclid(std::f64::consts::PI).to_degrees();
        assert!(angle.min(180.0 - angle) <= icesight::measure::MAX_AXIS_DISAGREEMENT_DEG, "bands {angle:.1}° apart");
    }
}

/// Issue 4, field scene with snow: crossing snow streaks in the right image once made a pair
/// that passed the locator's judges, and the widest passing pair of any direction cut short the
/// judging of the conductor's own (narrower) pairs, so the right band was a streak pair at 30°
/// (before: θ 2.00 rad, 25 px off at the image centre). Directions are now judged apart: the
/// right band's edges lie within 3 px (one reduced pixel at 640 of 1920 px) of the exact
/// silhouettes, inside the edge search's reach.
#[test]
fn snow_streaks_do_not_hide_the_conductor_from_the_locator() {
    use icesight::measure::locate::{Hypotheses, Locator};
    let mut cfg = SceneConfig::preset(Preset::Field, 2);
    cfg.random_pose = true;
    cfg.raw = true;
    cfg.snow_flakes = 40;
    let scene = synth::render(&cfg).expect("render");
    let rect = Rectifier::new(&scene.calib, cfg.width, cfg.height).expect("rectifier");
    let (mut l, mut r) = (Mat::default(), Mat::default());
    rect.remap_pair(&scene.left, &scene.right, &mut l, &mut r).expect("remap");
    let (mut grey, mut tmp) = (Mat::default(), Mat::default());
    opencv::imgproc::cvt_color(&r, &mut tmp, opencv::imgproc::COLOR_BGR2GRAY, 0).unwrap();
    opencv::core::normalize(&tmp, &mut grey, 0.0, 255.0, opencv::core::NORM_MINMAX, -1, &opencv::core::no_array()).unwrap();
    let mut bands = Hypotheses::new();
    Locator::default().locate(&grey, MeasureConfig::default().locate_width_px, &mut bands).expect("located");
    let x = cfg.width as f64 / 2.0;
    let (u, _) = rect.right_to_input(x, cfg.height as f64 / 2.0);
    let (top, bottom) = scene.truth.silhouette_rows(Eye::Right, u).expect("truth");
    let (top, bottom) = (rect.right_to_rectified(u, top).1, rect.right_to_rectified(u, bottom).1);
    let row = |l: &icesight::measure::locate::Line| (l.rho - l.theta.cos() * x) / l.theta.sin();
    let found = bands.iter().any(|b| {
        let (a, c) = (row(&b.edge_a), row(&b.edge_b));
        let (a, c) = (a.min(c), a.max(c));
        eprintln!("band θ {:.4}: rows {a:.2} .. {c:.2} (exact {top:.2} .. {bottom:.2})", b.axis.theta);
        (a - top).abs() < 3.0 && (c - bottom).abs() < 3.0
    });
    assert!(found, "no right band on the conductor's silhouettes");
}

/// Issue 4, field scene in fog: the lit top limb is a rim 1–3 px wide a few tens of grey levels
/// above the fog, with the shading drop inside it the stronger step, so the edge search took the
/// drop (4–9 px inside, where the locator's line also lay) and the scene was invalid
/// (`edges_not_found`). The silhouette is now the outermost step seen along the whole line: the
/// left silhouettes lie within half a pixel (median) of the exact ones and the diameter is a
/// number within 1.5 mm (−0.54 and −0.38 mm when written), flagged degraded at most, not invalid.
#[test]
fn a_lit_rim_in_fog_is_the_silhouette_not_the_shading_inside_it() {
    for seed in [3, 4] {
        let mut cfg = SceneConfig::preset(Preset::Field, seed);
        cfg.fog_density = 0.05;
        let (m, d, scene, rect) = run(&cfg);
        let err = m.diameter_mm - scene.truth.diameter_m * 1000.0;
        eprintln!("field fog seed {seed}: D {:.3} ± {:.3} mm (error {err:+.3}), {:?} {:?}", m.diameter_mm, m.diameter_sigma_mm, m.quality, m.reason);
        assert_ne!(m.quality, Quality::Invalid, "seed {seed}: {:?}", m.reason);
        assert!(err.abs() < 1.5, "seed {seed}: error {err:+.3} mm");
        let (sil, _) = d.silhouettes.expect("silhouettes");
        for (name, e) in [("a", &sil.a), ("b", &sil.b)] {
            let mut errs: Vec<f64> = e.points.iter().filter_map(|&(x, y)| {
                let (u, v) = rect.left_to_input(x, y);
                let (top, bottom) = scene.truth.silhouette_rows(Eye::Left, u)?;
                Some((v - top).abs().min((v - bottom).abs()))
            }).collect();
            errs.sort_by(f64::total_cmp);
            let median = errs[errs.len() / 2];
            eprintln!("  edge {name}: median error {median:.3} px over {}", errs.len());
            assert!(median < 0.5, "seed {seed}, edge {name}: median edge error {median:.3} px");
        }
    }
}

/// Issue 14: a 40 mm conductor at 8 m before a textured wall. The left band paired the conductor
/// with a background line far below it while the right band was the conductor alone, and the
/// answer was 519 mm `degraded` (σ 2.5 mm). No cylinder explains both images' silhouettes, so the
/// verification must withhold the number, or give the conductor's.
#[test]
fn a_band_that_one_camera_alone_sees_wider_gives_no_number() {
    let mut cfg = SceneConfig::preset(Preset::Field, 43);
    cfg.diameter_m = 0.040;
    cfg.distance_m = 8.0;
    let (m, d, scene, _) = run(&cfg);
    let truth_mm = scene.truth.diameter_m * 1000.0;
    eprintln!("field 43: {:.2} ± {:.2} mm {:?} {:?} (truth {truth_mm:.1}), checks {:?}", m.diameter_mm, m.diameter_sigma_mm, m.quality, m.reason, d.checks);
    match m.quality {
        Quality::Invalid => assert!(matches!(m.reason, Reason::Inconsistent | Reason::AmbiguousRange | Reason::EdgesNotFound | Reason::ConductorNotFound), "{:?}", m.reason),
        _ => assert!((m.diameter_mm - truth_mm).abs() <= 3.0f64.max(3.0 * m.diameter_sigma_mm), "{:.2} ± {:.2} mm against {truth_mm:.1}", m.diameter_mm, m.diameter_sigma_mm),
    }
    let checks = d.checks.expect("a fitted hypothesis was verified");
    assert!(checks.left.edges_judged + checks.right.edges_judged >= 3, "{checks:?}");
}

/// The board's aim: with the conductor expected along the image's x axis (default ± 20°), a line
/// at 90° is never a candidate; with the aim turned to 90° the horizontal conductor is not seen.
#[test]
fn a_line_outside_the_boards_aim_is_not_the_conductor() {
    let cfg = lab(1, |_| {});
    let scene = synth::render(&cfg).expect("render");
    let rect = Rectifier::new(&scene.calib, cfg.width, cfg.height).expect("rectifier");
    let (mut l, mut r) = (Mat::default(), Mat::default());
    rect.remap_pair(&scene.left, &scene.right, &mut l, &mut r).expect("remap");
    let mut d = Details::default();
    let aimed = MeasureConfig { axis_angle_deg: 90.0, axis_tolerance_deg: 30.0, ..MeasureConfig::default() };
    let m = measure_rectified(&mut Workspace::default(), &rect, &l, &r, &[], &aimed, &mut d);
    assert_eq!((m.quality, m.reason), (Quality::Invalid, Reason::ConductorNotFound));
    let m = measure_rectified(&mut Workspace::default(), &rect, &l, &r, &[], &MeasureConfig::default(), &mut d);
    assert_eq!(m.quality, Quality::Ok, "{m:?}");
}

/// A lattice member crossing in front of the conductor at 30° in the image is a cylinder that
/// explains both images as well as the conductor does: only the aim tells them apart. Within the
/// default aim (0 ± 20°) it is never measured; let in (± 40°, the default before 2026-12-19,
/// when randomized seeds 92 and 165 gave the member's 26.4 and 37.5 mm `ok`) it is.
#[test]
fn a_member_crossing_in_front_is_not_measured_within_the_aim() {
    let cfg = lab(1, |c| {
        c.shape.occluder = Some(synth::OccluderConfig { depth_m: 0.7 * c.distance_m, diameter_m: 0.6 * c.diameter_m, angle_deg: 30.0, along_m: 0.0 });
        c.look.occluder_albedo = 0.3;
    });
    let scene = synth::render(&cfg).expect("render");
    let rect = Rectifier::new(&scene.calib, cfg.width, cfg.height).expect("rectifier");
    let (mut l, mut r) = (Mat::default(), Mat::default());
    rect.remap_pair(&scene.left, &scene.right, &mut l, &mut r).expect("remap");
    let truth_mm = scene.truth.diameter_m * 1000.0;
    let member_mm = 600.0 * cfg.diameter_m;
    let mut d = Details::default();
    let loose = MeasureConfig { axis_tolerance_deg: 40.0, ..MeasureConfig::default() };
    let m = measure_rectified(&mut Workspace::default(), &rect, &l, &r, &[], &loose, &mut d);
    eprintln!("± 40°: {:.2} ± {:.2} mm {:?} {:?} (conductor {truth_mm:.1}, member {member_mm:.1})", m.diameter_mm, m.diameter_sigma_mm, m.quality, m.reason);
    assert!(m.quality != Quality::Invalid && (m.diameter_mm - member_mm).abs() < 3.0, "the member was expected to be measured at ± 40°");
    let m = measure_rectified(&mut Workspace::default(), &rect, &l, &r, &[], &MeasureConfig::default(), &mut d);
    eprintln!("± 20°: {:.2} ± {:.2} mm {:?} {:?}", m.diameter_mm, m.diameter_sigma_mm, m.quality, m.reason);
    if m.quality != Quality::Invalid {
        assert!((m.diameter_mm - truth_mm).abs() <= 3.0f64.max(3.0 * m.diameter_sigma_mm), "{:.2} ± {:.2} mm against {truth_mm:.1}", m.diameter_mm, m.diameter_sigma_mm);
    }
}

/// Every scene of the other renderer's `scenes-b` gives a number within its bound (ok: max(3 mm,
/// 3σ); degraded: 3σ) or no number with a reason. A refit without one silhouette once made
/// `icesight measure` (with key-point matches) give 81.1 mm `degraded` (σ 1.2) on `field-08-smooth-wall`'s 70 mm: the outer of two disagreeing
/// edges was the wrong one.
#[test]
fn the_other_renderers_scenes_give_right_numbers_or_none() {
    let Some(data) = crate::common::shared_data("the_other_renderers_scenes_give_right_numbers_or_none") else { return };
    let mut dirs: Vec<_> = std::fs::read_dir(data.join("scenes-b")).expect("scenes-b").flatten().map(|e| e.path()).filter(|p| p.join("truth.json").is_file()).collect();
    dirs.sort();
    assert!(!dirs.is_empty(), "no scenes in scenes-b");
    for dir in dirs {
        let truth = synth::Truth::load(&dir).expect("truth");
        let calib = icesight::calib::StereoCalib::load(&dir.join("calib.yml")).expect("calib");
        let read = |f: &str| icesight::image::read(dir.join(f), icesight::image::Mode::Colour).expect("image");
        let rect = Rectifier::new(&calib, truth.width, truth.height).expect("rectifier");
        let (mut l, mut r) = (Mat::default(), Mat::default());
        rect.remap_pair(&read("left.png"), &read("right.png"), &mut l, &mut r).expect("remap");
        let m = measure_rectified(&mut Workspace::default(), &rect, &l, &r, &[], &MeasureConfig::default(), &mut Details::default());
        let err = m.diameter_mm - truth.diameter_m * 1000.0;
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        eprintln!("{name}: D {:.3} ± {:.3} mm (error {err:+.3}), {:?} {:?}", m.diameter_mm, m.diameter_sigma_mm, m.quality, m.reason);
        match m.quality {
            Quality::Ok => assert!(err.abs() <= 3f64.max(3.0 * m.diameter_sigma_mm), "{name}: ok {err:+.3} mm, σ {:.3}", m.diameter_sigma_mm),
            Quality::Degraded => assert!(err.abs() <= 3.0 * m.diameter_sigma_mm, "{name}: degraded {err:+.3} mm, σ {:.3}", m.diameter_sigma_mm),
            Quality::Invalid => assert_ne!(m.reason, Reason::None, "{name}: invalid without a reason"),
        }
    }
}

/// Issue 14, item 4: a member or spacer clamp crossing just in front of the conductor covers both
/// silhouettes over a stretch of stations; those stations must not pull the lines. Both rigs, a
/// thin and a thick member, dark and bright, crossing at 75° and 90°: the number is the one
/// measured without the member. When this test was written
/// every such case gave |error| ≤ 0.11 mm `ok` (36 cases: 60–90°, 0.5–2 × D, albedo 0.2 and 0.9),
/// and still passed with the line fit's 3σ rejection switched off: the covered stations find no
/// edge pair in their search window and drop out before the fit, so no RANSAC over stations is
/// needed for a crossing member.
#[test]
fn a_member_crossing_the_conductor_leaves_the_number_unchanged() {
    for (vertical, angle_deg, scale, albedo) in [(false, 75.0, 1.0, 0.2), (false, 90.0, 2.0, 0.9), (true, 75.0, 2.0, 0.2), (true, 90.0, 0.5, 0.9)] {
        let cfg = lab(1, |c| {
            c.vertical_baseline = vertical;
            let diameter_m = scale * c.diameter_m;
            c.shape.occluder = Some(synth::OccluderConfig { depth_m: c.distance_m - c.diameter_m - 0.5 * diameter_m - 0.01, diameter_m, angle_deg, along_m: 0.05 });
            c.look.occluder_albedo = albedo;
        });
        let (m, _, scene, _) = run(&cfg);
        let (clear, ..) = run(&lab(1, |c| c.vertical_baseline = vertical));
        let truth_mm = scene.truth.diameter_m * 1000.0;
        let err = m.diameter_mm - truth_mm;
        eprintln!("vertical {vertical}, {angle_deg}°, {scale} × D, albedo {albedo}: {:.2} ± {:.2} mm {:?} (error {err:+.2}; without the member {:.2} ± {:.2} mm {:?})", m.diameter_mm, m.diameter_sigma_mm, m.quality, clear.diameter_mm, clear.diameter_sigma_mm, clear.quality);
        // A number (since the silhouettes' blur term of 2026-12-20 the 2 × D bright member's σ
        // is 1.0 mm, `degraded` on the line), right, and the one measured without the member.
        assert_ne!(m.quality, Quality::Invalid, "{m:?}");
        assert!(err.abs() <= 1.0f64.max(3.0 * m.diameter_sigma_mm), "{err:+.2} mm");
        assert!((m.diameter_mm - clear.diameter_mm).abs() <= 0.25, "the member moved the number by {:+.2} mm", m.diameter_mm - clear.diameter_mm);
    }
}

/// A band whose one "silhouette" is a line inside the conductor (the textured windows beyond it
/// still match at the conductor's range) is widened to where that range ends and traced again:
/// randomized seeds 103 (an elliptic section before the sky) and 359 (a stranded conductor
/// before a wall) were `invalid` (`edges_not_found`) until 2026-12-20 and are right now.
#[test]
fn a_band_inside_the_conductor_is_widened_to_where_its_range_ends() {
    for seed in [103, 359] {
        randomized_seed_measures_right(seed);
    }
}

/// Randomized seed `seed` gives a number within max(1 mm, 3σ) of the section's extent seen
/// across the view (the truth files' diameter).
fn randomized_seed_measures_right(seed: u64) {
    let (m, _, scene, _) = run(&SceneConfig::random(seed, None));
    let err = m.diameter_mm - scene.truth.extent_m() * 1000.0;
    eprintln!("seed {seed}: {:.2} ± {:.2} mm {:?} (error {err:+.2})", m.diameter_mm, m.diameter_sigma_mm, m.quality);
    assert_ne!(m.quality, Quality::Invalid, "seed {seed}: {m:?}");
    assert!(err.abs() <= 1.0f64.max(3.0 * m.diameter_sigma_mm), "seed {seed}: {err:+.2} mm");
}

/// An edge whose stations lie inside the outline over stretches of the line (a limb lit to the
/// background's level, a stranded conductor's wires): the line through them lies inside the
/// outline too, and the stations' outer spread beyond their own noise enters σ. Randomized seeds
/// 165 (lab, stranded before a wall, one edge 0.7 px inside) and 296 (lab, vertical rig, a lit
/// limb 2–3 grey levels above the wall, one edge 1 px inside) were `ok` with their error outside
/// 2σ until 2026-12-25 (165 in memory −1.78 ± 0.81 mm; 296 −1.44 ± 0.50 mm from its stored
/// render); now 2σ covers it.
#[test]
fn stations_inside_the_outline_widen_sigma_to_cover_the_error() {
    for seed in [165, 296] {
        let (m, _, scene, _) = run(&SceneConfig::random(seed, None));
        let err = m.diameter_mm - scene.truth.extent_m() * 1000.0;
        eprintln!("seed {seed}: {:.2} ± {:.2} mm {:?} (error {err:+.2})", m.diameter_mm, m.diameter_sigma_mm, m.quality);
        assert_ne!(m.quality, Quality::Invalid, "seed {seed}: {m:?}");
        assert!(err.abs() <= 2.0 * m.diameter_sigma_mm, "seed {seed}: {err:+.2} mm against σ {:.2}", m.diameter_sigma_mm);
    }
}

/// One camera's locator finds the conductor and the other's does not: the other image is
/// searched for a band like the one found (same direction and width), and the checks judge it.
/// Randomized seeds 9 (the left image's locator finds nothing: trees and snow behind a vertical
/// rig) and 218 (the right one's: fog and snow before a sky) were `conductor_not_found` until
/// 2026-12-20 and are right now.
#[test]
fn a_conductor_one_camera_alone_locates_is_searched_for_in_the_other() {
    for seed in [9, 218] {
        randomized_seed_measures_right(seed);
    }
}

/// A line receding in depth: its two silhouettes converge in the image, and the shading boundary
/// inside need follow neither. At 30° and 40° yaw (side by side rig) the top limb runs at 1.5° to
/// the line the band was located on; until 2026-12-20 both were `inconsistent` (the outer step
/// looked for lines within ±3 px of that one's tilt). The vertical rig at these yaws finds no
/// conductor yet (`conductor_not_found`), which this test does not cover.
#[test]
fn a_line_receding_at_30_and_40_degrees_is_measured() {
    for yaw in [30.0, 40.0] {
        let cfg = lab(1, |c| c.yaw_deg = yaw);
        let (m, _, scene, _) = run(&cfg);
        let err = m.diameter_mm - scene.truth.extent_m() * 1000.0;
        eprintln!("yaw {yaw}°: {:.2} ± {:.2} mm {:?} (error {err:+.2}), distance {:.3} m", m.diameter_mm, m.diameter_sigma_mm, m.quality, m.distance_m);
        assert_eq!(m.quality, Quality::Ok, "yaw {yaw}: {m:?}");
        assert!(err.abs() <= 0.5f64.max(3.0 * m.diameter_sigma_mm), "yaw {yaw}: {err:+.2} mm");
    }
}

/// A second outline all along one silhouette, in both images at one distance from it
/// (`src/measure/verify/outline.rs`): the object goes on beyond the line measured, so there is no
/// number. Randomized seed 573 (field, vertical rig: one silhouette on a specular highlight's
/// boundary 11 px inside a smooth limb 16 grey levels from the wall) was −13.19 ± 1.27 mm
/// `degraded` until 2026-12-25, past the alarm's gate; seed 544 (lab, vertical rig, clear glaze
/// before the sky since the generator draws it: the bare conductor seen magnified through the ice,
/// the ice's own outline a few grey levels) −17.41 ± 0.91 mm `ok`.
#[test]
fn a_second_outline_beyond_a_silhouette_withholds_the_number() {
    for seed in [573, 544] {
        let (m, d, scene, _) = run(&SceneConfig::random(seed, None));
        eprintln!("seed {seed}: {:?} {:?} {:.2} mm (truth {:.2}), beyond {:?}", m.quality, m.reason, m.diameter_mm, scene.truth.extent_m() * 1000.0, d.checks.map(|c| c.beyond));
        assert_eq!((m.quality, m.reason), (Quality::Invalid, Reason::OutlineBeyond), "seed {seed}: {m:?}");
    }
}
