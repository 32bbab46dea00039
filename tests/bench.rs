//! `icesight bench` and the Python anchor: the numbers add up, the ratios are computed from the
//! medians they name, the anchor script runs the paper's chain. Speed itself is not asserted here
//! (a benchmark's business, not a test's).

use std::process::Command;

fn icesight() -> Command {
    Command::new(env!("CARGO_BIN_EXE_icesight"))
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

#[test]
fn bench_reports_every_stage_the_floor_and_ratios_against_an_anchor() {
    let dir = crate::common::scratch("bench");
    let scenes = dir.join("scenes");
    // A Python result for the generated pair: 1 s per stage, 9 s in all, one wrong match.
    let anchor = serde_json::json!({ "python": "3.x", "opencv": "4.6.0", "runs": [{
        "pair": "lab-01-clean",
        "stages_ms": { "load": 50.0, "preprocess": 1000.0, "msr": 1000.0, "clahe": 1000.0, "unsharp": 1000.0, "wavelet": 1000.0,
                       "bilateral": 1000.0, "guided": 1000.0, "crop": 1000.0, "detect": 1000.0 },
        "total_ms": 9000.0, "kept": [[10.0, 10.0, 500.0, 900.0]] }] });
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("py.json"), anchor.to_string()).unwrap();
    let out = dir.join("bench.json");
    let o = icesight()
        .args(["bench", "--lab", "1", "--field", "0", "--methods", "icesight,paper", "--repeat", "2", "--no-simulate", "--scenes"])
        .arg(&scenes)
        .arg("--anchor")
        .arg(dir.join("py.json"))
        .arg("--json")
        .arg(&out)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}\n{}", text, String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("×floor") && text.contains("faster than python") && text.contains("enhance by filter"), "{text}");
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let cols: Vec<String> = serde_json::from_value(v["columns"].clone()).unwrap();
    let col = |name: &str| cols.iter().position(|c| c == name).unwrap();
    let samples = v["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 3 * 2, "icesight, paper and the floor, twice each");
    for s in samples {
        let ms = s["ms"].as_array().unwrap();
        assert!(ms.iter().all(|x| f(x) >= 0.0), "every time is a number ≥ 0: {s}");
        let at = |c: &str| f(&ms[col(c)]);
        if s["method"].is_null() {
            assert!(at("chain") > 0.0 && at("chain") == at("rectify"), "the floor is one remap + filter pass: {s}");
            continue;
        }
        assert!(at("pipeline") > 0.0 && at("measure") > 0.0 && at("decode") > 0.0);
        // On two lanes the measurement's trace runs beside the pipeline: the chain takes at
        // least the longer of the two and at most both after the remap.
        assert!(at("chain") + 1e-6 >= at("rectify") + at("pipeline").max(at("measure")) && at("chain") <= at("pipeline") + at("measure") + at("rectify") + 50.0, "chain = remap + pipeline beside measure: {s}");
        assert!((at("chain+decode") - at("chain") - at("decode")).abs() < 1e-6);
        let enhance_parts: f64 = ["msr", "clahe", "unsharp", "wavelet", "bilateral", "guided"].iter().map(|c| at(c)).sum();
        assert!(enhance_parts <= at("enhance") + 1e-6 && enhance_parts >= 0.9 * at("enhance"), "the filters make up the enhancement: {s}");
        assert!(s["kept"].as_u64().unwrap() >= 30, "{s}");
        assert!(f(&s["error_mm"]).abs() < 1.5, "the chain measures: {s}");
    }
    let first_icesight = samples.iter().find(|s| s["method"] == "icesight").unwrap();
    assert!(f(&first_icesight["precision"]) > 0.9, "{first_icesight}");
    let a = &v["anchor"]["lab"];
    assert!((f(&a["python_over_paper"]) - 9000.0 / f(&a["paper_pipeline_ms"])).abs() < 1e-9, "{a}");
    assert!((f(&a["python_over_icesight_chain"]) - 9000.0 / f(&a["icesight_chain_ms"])).abs() < 1e-9);
    assert!((f(&a["icesight_chain_over_floor"]) - f(&a["icesight_chain_ms"]) / f(&a["floor_ms"])).abs() < 1e-9);
    assert_eq!(f(&a["precision_python"]), 0.0, "the one Python match is wrong and is scored so");
    assert_eq!(f(&a["python_stages_ms"]["decode"]), 50.0, "Python's load is the decode column");
}

/// The anchor script itself, on one generated pair at a quarter of its size (the stages are
/// the same at any size): it needs .venv with OpenCV and PyWavelets (`tools/setup.sh --test`).
#[test]
fn python_anchor_runs_the_paper_chain_and_keeps_true_matches() {
    let Some(py) = std::env::var_os("ICESIGHT_PYTHON").filter(|p| std::path::Path::new(p).exists()) else {
        assert!(std::env::var_os("ICESIGHT_REQUIRE_CLIENTS").is_none(), "ICESIGHT_PYTHON must name .venv/bin/python under CI");
        eprintln!("SKIP python_anchor: ICESIGHT_PYTHON unset (run tools/test.sh, which makes .venv)");
        return;
    };
    let probe = Command::new(&py).args(["-c", "import cv2, pywt; cv2.ximgproc.guidedFilter"]).status().unwrap();
    if !probe.success() {
        assert!(std::env::var_os("ICESIGHT_REQUIRE_CLIENTS").is_none(), "{py:?} lacks cv2 (contrib) or pywt: run tools/setup.sh --test");
        eprintln!("SKIP python_anchor: {py:?} lacks cv2 or pywt");
        return;
    }
    let dir = crate::common::scratch("bench-python");
    let o = icesight().args(["bench", "--lab", "1", "--field", "0", "--scenes-only", "--scenes"]).arg(dir.join("scenes")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let scene = String::from_utf8_lossy(&o.stdout).trim().to_string();
    let out = dir.join("py.json");
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/paper_chain.py");
    let o = Command::new(&py).arg(script).args(["--scale", "0.5", "--json"]).arg(&out).arg(&scene).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let run = &v["runs"][0];
    for k in ["load", "preprocess", "msr", "clahe", "unsharp", "wavelet", "bilateral", "guided", "crop", "detect", "match", "refine"] {
        assert!(f(&run["stages_ms"][k]) >= 0.0, "stage {k} timed: {run}");
    }
    let sum: f64 = run["stages_ms"].as_object().unwrap().iter().filter(|(k, _)| *k != "load").map(|(_, x)| f(x)).sum();
    assert!((sum - f(&run["total_ms"])).abs() < 1e-6, "total excludes load");
    // The kept matches are in input pixels: on this rectified lab pair (horizontal baseline) a
    // true match has equal rows and a disparity near f·B/Z = 1300·0.12/1.2 = 130 px.
    let kept = run["kept"].as_array().unwrap();
    assert!(kept.len() >= 10, "{} kept", kept.len());
    let good = kept.iter().filter(|m| (f(&m[1]) - f(&m[3])).abs() < 2.0 && (f(&m[0]) - f(&m[2]) - 130.0).abs() < 40.0).count();
    assert!(good * 10 >= kept.len() * 8, "{good} of {} kept matches are plausible", kept.len());
}
