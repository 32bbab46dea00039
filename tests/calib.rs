//! Calibration files: FileStorage (both forms, OpenCV interop), the compact form, bad files.

use icesight::calib::{decode_compact, encode_compact, CalibError, StereoCalib};
use icesight::stereo::camera::Camera;
use opencv::core::{FileStorage, FileStorage_Mode, Mat};
use opencv::prelude::*;

fn sample() -> StereoCalib {
    StereoCalib {
        width: 1280,
        height: 960,
        left: Camera { fx: 1300.0, fy: 1300.5, cx: 640.25, cy: 479.75, dist: [-0.04, 0.01, 0.0005, -0.0002, 0.0] },
        right: Camera { fx: 1302.0, fy: 1299.0, cx: 638.5, cy: 481.0, dist: [-0.05, 0.02, 0.0, 0.0, 0.0] },
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [-0.12, 0.0005, -0.001],
        rect: None,
    }
}

#[test]
fn filestorage_round_trip_is_exact() {
    let dir = crate::common::scratch("calib-roundtrip");
    let p = dir.join("calib.yml");
    sample().save(&p).unwrap();
    assert_eq!(StereoCalib::load(&p).unwrap(), sample());
    assert_eq!(StereoCalib::load(&dir).unwrap(), sample(), "a folder holding calib.yml loads too");
}

#[test]
fn opencv_reads_our_file_and_we_read_opencvs_two_file_form() {
    let dir = crate::common::scratch("calib-interop");
    let p = dir.join("calib.yml");
    sample().save(&p).unwrap();
    let mut fs = FileStorage::new(&p, FileStorage_Mode::READ as i32, "").unwrap();
    let m1 = fs.get("M1").unwrap().mat().unwrap();
    assert_eq!(*m1.at_2d::<f64>(0, 2).unwrap(), 640.25);
    let t = fs.get("T").unwrap().mat().unwrap();
    assert_eq!(*t.at_2d::<f64>(0, 0).unwrap(), -0.12);
    fs.release().unwrap();

    // Written the way OpenCV's samples/cpp/stereo_calib.cpp does it.
    let s = sample();
    let k = |c: &Camera| Mat::from_slice_2d(&[[c.fx, 0.0, c.cx], [0.0, c.fy, c.cy], [0.0, 0.0, 1.0]]).unwrap();
    let d = |c: &Camera| Mat::from_slice_2d(&[c.dist]).unwrap();
    let mut fs = FileStorage::new(dir.join("intrinsics.yml"), FileStorage_Mode::WRITE as i32, "").unwrap();
    fs.write_mat("M1", &k(&s.left)).unwrap();
    fs.write_mat("D1", &d(&s.left)).unwrap();
    fs.write_mat("M2", &k(&s.right)).unwrap();
    fs.write_mat("D2", &d(&s.right)).unwrap();
    fs.release().unwrap();
    let mut fs = FileStorage::new(dir.join("extrinsics.yml"), FileStorage_Mode::WRITE as i32, "").unwrap();
    fs.write_mat("R", &Mat::from_slice_2d(&s.r).unwrap()).unwrap();
    fs.write_mat("T", &Mat::from_slice_2d(&[[s.t[0]], [s.t[1]], [s.t[2]]]).unwrap()).unwrap();
    fs.release().unwrap();
    let back = StereoCalib::load(&dir.join("intrinsics.yml")).unwrap();
    assert_eq!(back.left, s.left);
    assert_eq!(back.t, s.t);
    assert_eq!(back.width, 0, "stereo_calib.cpp's form carries no image size");
}

#[test]
fn shared_scene_calibrations_load() {
    let Some(data) = crate::common::shared_data("shared_scene_calibrations_load") else { return };
    for name in ["lab-1", "lab-2-raw-dim", "field-3", "field-4-raw-snow"] {
        let c = StereoCalib::load(&data.join("scenes").join(name).join("calib.yml")).unwrap();
        assert!(c.width > 0 && c.baseline_m() > 0.1, "{name}: {c:?}");
    }
}

fn load_text(text: &str) -> Result<StereoCalib, CalibError> {
    icesight::calib::parse_filestorage(text).and_then(|n| StereoCalib::from_nodes(&n))
}

#[test]
fn malformed_and_inconsistent_files_get_a_clear_error() {
    let good = icesight::calib::to_filestorage(&sample());
    let cases: Vec<(String, &str)> = vec![
        (good.replace("data: [ 1300.0,", "data: [ -1300.0,"), "focal length must be positive"),
        (good.replace("data: [ -0.12, 0.0005, -0.001 ]", "data: [ 0.0, 0.0, 0.0 ]"), "baseline |T| is zero"),
        (good.replace("data: [ -0.12, 0.0005, -0.001 ]", "data: [ .nan, 0.0, 0.0 ]"), "not a finite number"),
        (good.replacen("rows: 3\n   cols: 3", "rows: 1\n   cols: 9", 1), "M1 is 1x9, expected 3x3"),
        (good.replace("%YAML:1.0", "hello"), "no %YAML header"),
        (good.replace("M2: !!opencv-matrix", "M9: !!opencv-matrix"), "missing entry M2"),
        (good.replacen("data: [ 1300.0, 0.0, 640.25,", "data: [ 1300.0, 0.0,", 1), "8 values for a 3x3 matrix"),
    ];
    for (text, expected) in cases {
        let err = load_text(&text).expect_err(expected).to_string();
        assert!(err.contains(expected), "expected {expected:?}, got {err:?}");
    }
    // A file cut short at every byte offset is an error or (rarely) a still-complete prefix, never a panic.
    for cut in 0..good.len() {
        if let Ok(c) = load_text(&good[..cut]) {
            assert_eq!(c.t, sample().t, "a prefix that parses must be complete");
        }
    }
}

#[test]
fn compact_form_golden_bytes_and_damage() {
    let c = StereoCalib { rect: None, ..sample() };
    let bytes = encode_compact(&c).unwrap();
    assert_eq!(bytes[0], 1, "version byte");
    // Golden: the layout is a device format; a change must be deliberate (bump COMPACT_VERSION).
    let golden = "01800ac0070000000000509440000000000052944000000000000284400000000000fc7d407b14ae47e17aa4bf7b14ae47e17a843ffca9f1d24d62403f2d431cebe2362abf0000000000000000000000000058944000000000004c94400000000000f483400000000000107e409a9999999999a9bf7b14ae47e17a943f000000000000000000000000000000000000000000000000000000000000f03f000000000000000000000000000000000000000000000000000000000000f03f000000000000000000000000000000000000000000000000000000000000f03fb81e85eb51b8bebffca9f1d24d62403ffca9f1d24d6250bf00";
    let hex: String = bytes[..bytes.len() - 4].iter().map(|b| format!("{b:02x}")).collect();
    assert_eq!(hex, golden, "compact encoding changed");
    assert_eq!(decode_compact(&bytes).unwrap(), c);
    for i in 0..bytes.len() {
        let mut bad = bytes.clone();
        bad[i] ^= 0x10;
        assert!(decode_compact(&bad).is_err(), "flipped byte {i} not detected");
        assert!(decode_compact(&bytes[..i]).is_err(), "truncation at {i} not detected");
    }
}
