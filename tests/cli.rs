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
