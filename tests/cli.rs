//! The command line as a user runs it: exit codes, JSON fields, the annotated picture.

use std::process::Command;

fn icesight() -> Command {
    Command::new(env!("CARGO_BIN_EXE_icesight"))
}

#[test]
fn measure_json_has_the_documented_fields_and_annotate_writes_both_images() {
    let fx = crate::common::fixtures().join("lab-1");
    let out = crate::common::scratch("cli-measure").join("annotated.png");
    let o = icesight().args(["measure", "--json", "--calib"]).arg(fx.join("calib.yml")).arg(fx.join("left.png")).arg(fx.join("right.png")).arg("--annotate").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in ["diameter_mm", "diameter_sigma_mm", "radial_thickness_mm", "ice_load_kg_per_m", "distance_m", "quality", "reason", "timings_ms", "matches"] {
        assert!(v.get(k).is_some(), "missing {k}");
    }
    assert_eq!(v["quality"], "ok");
    assert!((v["diameter_mm"].as_f64().unwrap() - 82.0).abs() < 1.0);
    let m = v["matches"].as_array().unwrap();
    assert!(m.len() > 30 && m[0].as_array().unwrap().len() == 4);
    let img = icesight::image::read(&out, icesight::image::Mode::Colour).unwrap();
    use opencv::prelude::*;
    assert_eq!((img.cols(), img.rows()), (2560, 960));
}

#[test]
fn bad_input_exits_2_with_the_file_named_and_a_failed_measurement_exits_0() {
    let fx = crate::common::fixtures().join("lab-1");
    let dir = crate::common::scratch("cli-bad");
    std::fs::write(dir.join("corrupt.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
    let o = icesight().args(["measure", "--calib"]).arg(fx.join("calib.yml")).arg(dir.join("corrupt.png")).arg(fx.join("right.png")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("corrupt.png"));
    let o = icesight().args(["measure", "--calib"]).arg(dir.join("missing.yml")).arg(fx.join("left.png")).arg(fx.join("right.png")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.yml"));
    // A calibration for another image size: the measurement fails, the program does not.
    let other = crate::common::fixtures().join("lab-1").join("calib.yml");
    let text = std::fs::read_to_string(&other).unwrap().replace("image_width: 1280", "image_width: 640").replace("image_height: 960", "image_height: 480");
    std::fs::write(dir.join("small.yml"), text).unwrap();
    let o = icesight().args(["measure", "--json", "--calib"]).arg(dir.join("small.yml")).arg(fx.join("left.png")).arg(fx.join("right.png")).output().unwrap();
    assert_eq!(o.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["quality"], "invalid");
    assert_eq!(v["reason"], "calibration_mismatch");
    let o = icesight().args(["synth"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "bad usage");
}

#[test]
fn measure_method_feeds_the_pipelines_matches_or_none() {
    let fx = crate::common::fixtures().join("lab-2-raw-dim");
    for (method, kept) in [("icesight", true), ("paper", true), ("none", false)] {
        let o = icesight().args(["measure", "--json", "--method", method, "--calib"]).arg(fx.join("calib.yml")).arg(fx.join("left.png")).arg(fx.join("right.png")).output().unwrap();
        assert!(o.status.success(), "{method}: {}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["method"], method);
        assert_eq!(v["quality"], "ok", "{method}: {v}");
        assert!((v["diameter_mm"].as_f64().unwrap() - 82.0).abs() < 1.0, "{method}: {}", v["diameter_mm"]);
        let n = v["matches"].as_array().unwrap().len();
        assert_eq!(n > 30, kept, "{method}: {n} kept key-point matches");
        assert!(v["texture_matches"].as_array().unwrap().len() > 100);
        // The pipeline's matches join the surface points: more of them than the texture alone.
        let points = v["matches_used"].as_u64().unwrap() as usize;
        assert!(if kept { points > v["texture_matches"].as_array().unwrap().len() } else { points > 0 }, "{method}: {points} points");
    }
    let o = icesight().args(["measure", "--method", "bogus", "--calib", "x", "a", "b"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("one of none, orb"));
}

/// A grey picture with one dark straight line from (0, 60) to (319, 180), 3 px wide.
fn line_picture(path: &std::path::Path) {
    use opencv::core::{Mat, Point, Scalar, CV_8UC1};
    let mut m = Mat::new_rows_cols_with_default(240, 320, CV_8UC1, Scalar::all(150.0)).unwrap();
    opencv::imgproc::rectangle(&mut m, opencv::core::Rect::new(0, 0, 120, 240), Scalar::all(110.0), -1, opencv::imgproc::LINE_8, 0).unwrap();
    opencv::imgproc::line(&mut m, Point::new(0, 60), Point::new(319, 180), Scalar::all(40.0), 3, opencv::imgproc::LINE_8, 0).unwrap();
    icesight::image::write_png(path, &m).unwrap();
}

#[test]
fn locate_json_gives_the_axis_of_a_thin_line_and_the_band_of_a_conductor() {
    let dir = crate::common::scratch("cli-locate");
    let pic = dir.join("line.png");
    line_picture(&pic);
    let out = dir.join("annotated.png");
    let o = icesight().args(["locate", "--json"]).arg(&pic).arg("--annotate").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["found"], true);
    assert_eq!(v["kind"], "thin");
    assert!(v["edges"].is_null());
    let a: Vec<f64> = v["axis"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    // Both points on the drawn line (y = 60 + 120 x / 319), within 2 px.
    for (x, y) in [(a[0], a[1]), (a[2], a[3])] {
        assert!((y - (60.0 + 120.0 * x / 319.0)).abs() < 2.0, "{a:?}");
    }
    assert!(icesight::image::read(&out, icesight::image::Mode::Colour).is_ok());
    // The lab conductor (about 90 px across): a band, its two silhouettes either side of the axis.
    let fx = crate::common::fixtures().join("lab-1");
    let o = icesight().args(["locate", "--json"]).arg(fx.join("left.png")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["kind"], "band", "{v}");
    let at = |l: &serde_json::Value, x: f64| {
        let p: Vec<f64> = l.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        p[1] + (p[3] - p[1]) * (x - p[0]) / (p[2] - p[0])
    };
    let e = v["edges"].as_array().unwrap();
    let (ya, y, yb) = (at(&e[0], 640.0), at(&v["axis"], 640.0), at(&e[1], 640.0));
    assert!(ya.min(yb) < y && y < ya.max(yb) && (ya - yb).abs() > 60.0, "{v}");
}

#[test]
fn locate_bad_input_exits_2_and_a_blank_image_is_not_found() {
    let dir = crate::common::scratch("cli-locate-bad");
    std::fs::write(dir.join("corrupt.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
    let o = icesight().args(["locate"]).arg(dir.join("corrupt.png")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("corrupt.png"));
    let o = icesight().args(["locate"]).arg(dir.join("missing.png")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let blank = opencv::core::Mat::new_rows_cols_with_default(120, 160, opencv::core::CV_8UC1, opencv::core::Scalar::all(90.0)).unwrap();
    icesight::image::write_png(dir.join("blank.png"), &blank).unwrap();
    let o = icesight().args(["locate", "--json"]).arg(dir.join("blank.png")).output().unwrap();
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((v["found"].clone(), v["axis"].clone(), v["edges"].clone()), (serde_json::json!(false), serde_json::Value::Null, serde_json::Value::Null));
}

#[test]
fn measure_roi_measures_inside_the_window_and_a_window_off_the_image_exits_2() {
    let fx = crate::common::fixtures().join("lab-1");
    let out = crate::common::scratch("cli-roi").join("annotated.png");
    let run = |extra: &[&str]| icesight().args(["measure", "--json", "--calib"]).arg(fx.join("calib.yml")).arg(fx.join("left.png")).arg(fx.join("right.png")).args(extra).output().unwrap();
    let o = run(&["--roi", "0,300,1280,360", "--annotate", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["quality"], "ok", "{v}");
    assert!((v["diameter_mm"].as_f64().unwrap() - 82.0).abs() < 1.0, "{v}");
    assert_eq!(v["roi"], serde_json::json!([0, 300, 1280, 360]));
    // Matches in the full image's pixels: the conductor's rows lie inside the window.
    let m = v["texture_matches"].as_array().unwrap();
    assert!(!m.is_empty() && m.iter().all(|p| (300.0..660.0).contains(&p[1].as_f64().unwrap())));
    // The picture is of the full frames, side by side.
    use opencv::prelude::*;
    let img = icesight::image::read(&out, icesight::image::Mode::Colour).unwrap();
    assert_eq!((img.cols(), img.rows()), (2560, 960));
    // A window that leaves the image, and one that is not four numbers.
    for bad in ["0,300,1280,700", "0,300,1280", "a,b,c,d", "0,0,0,10"] {
        let o = run(&["--roi", bad]);
        assert_eq!(o.status.code(), Some(2), "--roi {bad}");
    }
}

#[test]
fn measure_aim_turned_away_from_the_conductor_finds_none_and_a_bad_aim_exits_2() {
    let fx = crate::common::fixtures().join("lab-1");
    let run = |extra: &[&str]| icesight().args(["measure", "--json", "--method", "none", "--calib"]).arg(fx.join("calib.yml")).arg(fx.join("left.png")).arg(fx.join("right.png")).args(extra).output().unwrap();
    let o = run(&["--axis-angle", "-90", "--axis-tolerance", "30"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((v["quality"].as_str(), v["reason"].as_str()), (Some("invalid"), Some("conductor_not_found")), "{v}");
    let o = run(&["--axis-angle", "3", "--axis-tolerance", "10"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["quality"], "ok", "{v}");
    for bad in [&["--axis-angle", "200"][..], &["--axis-angle", "x"], &["--axis-tolerance", "0"], &["--axis-tolerance", "95"]] {
        let o = run(bad);
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
        assert!(!o.stderr.is_empty());
    }
}

/// Issue 14's real-photograph target: Middlebury 2014 `Pipes` (quarter size), the long horizontal
/// pipe in the window x 160–520, y 320–420 of im0.png, D = 126.9 mm at 4.22 m (a cylinder fitted
/// to the structured-light disparities); measured through `measure --roi` with the scene's own
/// calibration (`calib/middlebury-pipes`). Not met yet (2026-12-17: 12.2 mm `degraded`, the texture
/// range 9 px short; 2026-12-19: `invalid`, `edges_not_found`): the band locator pairs the top
/// silhouette with the shading line on the pipe's lower half (a 24 px band, rows 38–62 of the
/// window), and the lower silhouette, broken by the vertical posts in front, is not the band chosen.
/// Since 2026-12-20 that band is widened (the windows below it match at the pipe's range), but
/// the windows beyond the widened band still match: `edges_not_found` (with the widening alone,
/// before that day's outer-step change, a 60 mm cylinder 7.7 px inside both silhouettes, which
/// the verification called `inconsistent`).
#[test]
#[ignore = "issue 14 target not met yet: see the comment"]
fn middlebury_pipes_pipe_measures_within_2_percent_through_roi() {
    let Some(data) = crate::common::shared_data("middlebury_pipes_pipe_measures_within_2_percent_through_roi") else { return };
    let dir = data.join("middlebury").join("Pipes");
    let calib = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("calib").join("middlebury-pipes").join("calib.yml");
    let o = icesight().args(["measure", "--json", "--method", "none", "--roi", "160,320,360,100", "--calib"]).arg(&calib).arg(dir.join("im0.png")).arg(dir.join("im1.png")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let d = v["diameter_mm"].as_f64().unwrap_or(f64::NAN);
    eprintln!("Pipes: {d:.1} mm ({}, {}), distance {} m; truth 126.9 mm at 4.22 m", v["quality"], v["reason"], v["distance_m"]);
    assert_eq!(v["quality"], "ok", "{v}");
    assert!((d - 126.9).abs() <= 0.02 * 126.9, "{d} mm");
}
