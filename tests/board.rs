//! Board files: every shipped board parses, unknown keys are named, `inherit` merges, cycles and
//! truncated files are errors, `check` compares the calibration with the camera.

use icesight::board::{Baseline, Board, BoardError, Layout, MAX_INHERIT_DEPTH};
use icesight::calib::StereoCalib;
use icesight::stereo::camera::Camera;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

fn boards_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("boards")
}

/// A fresh folder under the system temp dir, holding a copy of `boards/base.toml`.
fn scratch() -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!("icesight-board-{}-{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed)));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    std::fs::copy(boards_dir().join("base.toml"), dir.join("base.toml")).expect("copy base.toml");
    dir
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write board");
    p
}

/// A complete small board on top of base.toml; `extra` is appended (later tables merge in).
fn board_text(extra: &str) -> String {
    format!(
        r#"inherit = "base.toml"
[board]
name = "t"
target = "aarch64-unknown-linux-gnu"
[camera]
layout = "side_by_side"
devices = ["/dev/video0"]
pixel_format = "mjpeg"
width = 2560
height = 960
{extra}"#
    )
}

#[test]
fn every_shipped_board_parses_and_validates() {
    let mut n = 0;
    for entry in std::fs::read_dir(boards_dir()).expect("boards/") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "toml") && path.file_name().is_some_and(|n| n != "base.toml") {
            let b = Board::load(&path);
            assert!(b.is_ok(), "{}: {}", path.display(), b.err().map(|e| e.to_string()).unwrap_or_default());
            n += 1;
        }
    }
    assert!(n >= 3, "expected sim + two device boards, found {n}");
}

#[test]
fn shipped_boards_say_what_the_issue_asks() {
    let sbs = Board::load(&boards_dir().join("rpi4-usb-sbs.toml")).expect("rpi4-usb-sbs");
    assert_eq!(sbs.board.target, "aarch64-unknown-linux-gnu");
    assert_eq!(sbs.camera.layout, Layout::SideBySide);
    assert_eq!(sbs.camera.eye_size(), (1280, 960));
    assert_eq!(sbs.modbus["rtu"]["path"].as_str(), Some("/dev/ttyAMA0"));
    assert_eq!(sbs.modbus["rtu"]["enabled"].as_bool(), Some(true));
    assert_eq!(sbs.modbus["tcp"]["port"].as_integer(), Some(502));
    let two = Board::load(&boards_dir().join("rpi4-two-cam.toml")).expect("rpi4-two-cam");
    assert_eq!(two.camera.layout, Layout::TwoDevices);
    assert_eq!(two.camera.devices, [PathBuf::from("/dev/video0"), PathBuf::from("/dev/video1")]);
    let sim = Board::embedded_default().expect("embedded sim");
    assert_eq!(sim.camera.layout, Layout::Replay);
    assert_eq!(sim.modbus["tcp"]["port"].as_integer(), Some(1502));
    assert_eq!(sim.modbus["tcp"]["bind_addr"].as_str(), Some("127.0.0.1"));
    assert_eq!(sim.measure.interval_s, 3.0);
    // The built-in copy is the file in boards/ (whose replay folder resolves against boards/).
    let mut file = Board::load(&boards_dir().join("sim.toml")).expect("sim.toml");
    assert_eq!(file.camera.devices, [boards_dir().parent().expect("repo").join("fixtures")]);
    file.camera.devices.clone_from(&sim.camera.devices);
    assert_eq!((file.board, file.camera, file.measure), (sim.board, sim.camera, sim.measure));
}

#[test]
fn unknown_key_is_rejected_with_its_name_and_file() {
    let dir = scratch();
    let p = write(&dir, "typo.toml", &board_text("fsp = 15\n"));
    match Board::load(&p) {
        Err(BoardError::UnknownKey { path, key }) => {
            assert_eq!(key, "camera.fsp");
            assert_eq!(path, p);
        }
        other => panic!("expected UnknownKey, got {other:?}"),
    }
    // An unknown section; and the message names the key.
    let p = write(&dir, "section.toml", &board_text("[camra]\nfps = 1\n"));
    let err = Board::load(&p).expect_err("unknown section");
    assert!(err.to_string().contains("unknown key `camra`"), "{err}");
    // A typo in the inherited file is reported against that file, even though `name` is also a
    // legitimate key elsewhere ([board] name).
    let base = std::fs::read_to_string(dir.join("base.toml")).expect("base");
    write(&dir, "base.toml", &base.replace("[frame]\n", "[frame]\nname = \"x\"\n"));
    let p = write(&dir, "ok.toml", &board_text(""));
    match Board::load(&p) {
        Err(BoardError::UnknownKey { path, key }) => {
            assert_eq!(key, "frame.name");
            assert_eq!(path, dir.join("base.toml"));
        }
        other => panic!("expected UnknownKey in base.toml, got {other:?}"),
    }
}

#[test]
fn wrong_values_are_errors_naming_the_field() {
    let dir = scratch();
    let p = write(&dir, "layout.toml", &board_text("").replace("side_by_side", "stacked"));
    let err = Board::load(&p).expect_err("bad layout");
    assert!(matches!(err, BoardError::Schema { .. }) && err.to_string().contains("`camera.layout`: unknown variant `stacked`"), "{err}");
    let p = write(&dir, "devices.toml", &board_text("").replace("layout = \"side_by_side\"", "layout = \"two_devices\"\npairing_tolerance_ms = 20"));
    let err = Board::load(&p).expect_err("two_devices with one device");
    assert!(matches!(err, BoardError::Invalid { field: "camera.devices", .. }), "{err}");
    let p = write(&dir, "crop.toml", &board_text("[frame]\ndownscale = 2\n"));
    let err = Board::load(&p).expect_err("1024x512 crop cannot fit a 640x480 eye");
    assert!(matches!(err, BoardError::Invalid { field: "frame.crop_width", .. }), "{err}");
    let p = write(&dir, "cropx.toml", &board_text("[frame]\ncrop_x = 300\n"));
    let err = Board::load(&p).expect_err("1024 px from x = 300 leaves a 1280 px eye");
    assert!(matches!(err, BoardError::Invalid { field: "frame.crop_x", .. }) && err.to_string().contains("(300, 224)"), "{err}");
    let p = write(&dir, "cropxy.toml", &board_text("[frame]\ncrop_x = 256\ncrop_y = 10\n"));
    let b = Board::load(&p).expect("a crop that fits");
    assert_eq!(b.frame.crop_window(1280, 960), (256, 10, 1024, 512));
    assert_eq!(Board::embedded_default().expect("sim").frame.crop_window(1280, 960), (0, 224, 1280, 512), "centred when not given");
    // 5120x2880 MJPEG: four capture buffers alone are 118 MB.
    let big = board_text("").replace("[board]\n", "[board]\nmemory_budget_mb = 64\n").replace("height = 960", "height = 2880").replace("2560", "5120");
    let p = write(&dir, "mem.toml", &big);
    let err = Board::load(&p).expect_err("over budget");
    assert!(matches!(err, BoardError::MemoryBudget { budget_mb: 64, .. }), "{err}");
    let p = write(&dir, "type.toml", &board_text("").replace("width = 2560", "width = \"wide\""));
    let err = Board::load(&p).expect_err("string width");
    assert!(matches!(err, BoardError::Schema { .. }) && err.to_string().contains("`camera.width`: invalid type"), "{err}");
    let p = write(&dir, "noname.toml", &board_text("").replace("name = \"t\"\n", ""));
    let err = Board::load(&p).expect_err("no name");
    assert!(err.to_string().contains("`board`: missing field `name`"), "{err}");
}

#[test]
fn inherit_merges_tables_recursively() {
    let dir = scratch();
    let p = write(&dir, "child.toml", &board_text("[measure]\ninterval_s = 5.0\n[modbus.tcp]\nport = 1502\n"));
    let b = Board::load(&p).expect("child");
    assert_eq!(b.measure.interval_s, 5.0); // the child's
    assert_eq!(b.measure.bare_diameter_mm, 28.14); // the base's, same table
    assert_eq!(b.measure.baseline, Baseline::Horizontal);
    assert_eq!(b.modbus["tcp"]["port"].as_integer(), Some(1502));
    assert_eq!(b.modbus["tcp"]["bind_addr"].as_str(), Some("0.0.0.0")); // nested table merged
    assert_eq!(b.camera.fps, 15); // from base's [camera]
    assert_eq!(b.files, [p, dir.join("base.toml")]);
    // Two levels: a grandchild of base through a relative path in another folder.
    std::fs::create_dir_all(dir.join("site")).expect("site dir");
    let g = write(&dir.join("site"), "pole-17.toml", "inherit = \"../child.toml\"\n[measure]\nbare_diameter_mm = 18.3\n");
    let b = Board::load(&g).expect("grandchild");
    assert_eq!((b.measure.interval_s, b.measure.bare_diameter_mm), (5.0, 18.3));
    assert_eq!(b.files.len(), 3);
}

#[test]
fn inherit_cycles_and_depth_are_detected() {
    let dir = scratch();
    write(&dir, "a.toml", "inherit = \"b.toml\"\n");
    let a = dir.join("a.toml");
    write(&dir, "b.toml", "inherit = \"./a.toml\"\n");
    match Board::load(&a) {
        Err(BoardError::InheritCycle { path, chain }) => {
            assert_eq!(path, dir.join("b.toml"));
            assert!(chain.contains("a.toml") && chain.contains("b.toml"), "{chain}");
        }
        other => panic!("expected a cycle, got {other:?}"),
    }
    let selfish = write(&dir, "self.toml", "inherit = \"self.toml\"\n");
    assert!(matches!(Board::load(&selfish), Err(BoardError::InheritCycle { .. })));
    for i in 0..MAX_INHERIT_DEPTH + 2 {
        write(&dir, &format!("d{i}.toml"), &format!("inherit = \"d{}.toml\"\n", i + 1));
    }
    assert!(matches!(Board::load(&dir.join("d0.toml")), Err(BoardError::InheritDepth { .. })));
    let p = write(&dir, "num.toml", "inherit = 3\n");
    assert!(matches!(Board::load(&p), Err(BoardError::InheritNotString { .. })));
    let p = write(&dir, "missing.toml", "inherit = \"nope.toml\"\n");
    match Board::load(&p) {
        Err(BoardError::Io { path, .. }) => assert_eq!(path, dir.join("nope.toml")),
        other => panic!("expected Io for the missing base, got {other:?}"),
    }
}

#[test]
fn truncated_files_give_errors_not_panics() {
    let dir = scratch();
    let full = std::fs::read_to_string(boards_dir().join("rpi4-usb-sbs.toml")).expect("board");
    let mut errors = 0;
    for cut in (0..full.len()).step_by(7) {
        if !full.is_char_boundary(cut) {
            continue;
        }
        let p = write(&dir, "cut.toml", &full[..cut]);
        match Board::load(&p) {
            Ok(_) => {}
            Err(e) => {
                assert!(!e.to_string().is_empty());
                errors += 1;
            }
        }
    }
    assert!(errors > 0);
    // Cut inside a string: a syntax error naming the file.
    let at = full.find("\"side_by_side\"").expect("layout line") + 5;
    let p = write(&dir, "cut.toml", &full[..at]);
    match Board::load(&p) {
        Err(e @ BoardError::Syntax { .. }) => assert!(e.to_string().starts_with(&p.display().to_string()), "{e}"),
        other => panic!("expected Syntax, got {other:?}"),
    }
    // Not UTF-8 at all.
    std::fs::write(&p, [0xff, 0xfe, 0x00]).expect("write");
    assert!(matches!(Board::load(&p), Err(BoardError::Io { .. })));
}

fn calib(width: u32, height: u32, t: [f64; 3]) -> StereoCalib {
    let cam = Camera::ideal(1400.0, 639.5, 479.5);
    StereoCalib { width, height, left: cam, right: cam, r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], t, rect: None }
}

#[test]
fn check_compares_the_calibration_with_each_eye() {
    let dir = scratch();
    let cal = dir.join("calib.yml");
    calib(1280, 960, [-0.12, 0.0, 0.0]).save(&cal).expect("save calib");
    let with_cal = |extra: &str| board_text(&format!("[paths]\ncalibration = \"{}\"\n{extra}", cal.display()));
    let p = write(&dir, "ok.toml", &with_cal(""));
    let report = Board::load(&p).expect("board").check().expect("check");
    let text = report.to_string();
    assert!(text.contains("eyes 1280x960 px") && text.contains("baseline 0.1200 m Horizontal"), "{text}");
    // The calibration is per eye: a 2560x960 calibration on a side-by-side camera is wrong.
    calib(2560, 960, [-0.12, 0.0, 0.0]).save(&cal).expect("save calib");
    match Board::load(&p).expect("board").check() {
        Err(BoardError::CalibrationSize { calib_width: 2560, eye_width: 1280, .. }) => {}
        other => panic!("expected CalibrationSize, got {other:?}"),
    }
    // A vertical baseline on a board that says horizontal.
    calib(1280, 960, [0.0, -0.12, 0.0]).save(&cal).expect("save calib");
    assert!(matches!(Board::load(&p).expect("board").check(), Err(BoardError::BaselineMismatch { calib: Baseline::Vertical, .. })));
    // No calibration at all.
    std::fs::remove_file(&cal).expect("rm calib");
    assert!(matches!(Board::load(&p).expect("board").check(), Err(BoardError::Calibration { .. })));
}

#[test]
fn raw_sections_fit_the_typed_configs() {
    use icesight::{alarm::AlarmConfig, modbus::ModbusConfig, pipeline::PipelineConfig};
    for name in ["sim.toml", "rpi4-usb-sbs.toml", "rpi4-two-cam.toml"] {
        let b = Board::load(&boards_dir().join(name)).expect("board");
        let alarm: AlarmConfig = toml::Value::Table(b.alarm.clone()).try_into().unwrap_or_else(|e| panic!("{name} [alarm]: {e}"));
        alarm.validate().unwrap_or_else(|e| panic!("{name} [alarm]: {e}"));
        let modbus: ModbusConfig = toml::Value::Table(b.modbus.clone()).try_into().unwrap_or_else(|e| panic!("{name} [modbus]: {e}"));
        modbus.validate().unwrap_or_else(|e| panic!("{name} [modbus]: {e}"));
        let pipeline: PipelineConfig = toml::Value::Table(b.pipeline.clone()).try_into().unwrap_or_else(|e| panic!("{name} [pipeline]: {e}"));
        pipeline.validate().unwrap_or_else(|e| panic!("{name} [pipeline]: {e}"));
    }
}

#[test]
fn base_pipeline_is_the_icesight_preset() {
    use icesight::pipeline::{Method, PipelineConfig};
    let sim = Board::embedded_default().expect("sim");
    let p: PipelineConfig = toml::Value::Table(sim.pipeline).try_into().expect("[pipeline]");
    assert_eq!(p, PipelineConfig::preset(Method::Icesight), "boards/base.toml [pipeline] is out of date with the preset");
}

#[test]
fn sim_board_checks_against_the_bundled_fixture() {
    // cargo runs integration tests in the package root, where the sim board's relative paths point.
    let b = Board::load(&boards_dir().join("sim.toml")).expect("sim");
    let report = b.check().unwrap_or_else(|e| panic!("{e}"));
    let text = report.to_string();
    assert!(text.contains("fixtures/lab-1/calib.yml: 1280x960 px"), "{text}");
}

/// Issue 17: relative paths in a board file resolve against the folder of the file that holds
/// them (a base's against the base's), not the working directory: `icesight check` run from
/// another folder finds the calibration beside the board and the sim board's own fixtures.
#[test]
fn relative_paths_resolve_against_the_board_files_folder() {
    let dir = crate::common::scratch("board-relative-paths");
    let (boxdir, elsewhere) = (dir.join("box"), dir.join("elsewhere"));
    std::fs::create_dir_all(&boxdir).expect("box");
    std::fs::create_dir_all(&elsewhere).expect("elsewhere");
    std::fs::create_dir_all(dir.join("frames")).expect("frames");
    std::fs::copy(crate::common::fixtures().join("lab-1/calib.yml"), dir.join("calib.yml")).expect("calib");
    let sim = boards_dir().join("sim.toml");
    let board = boxdir.join("board.toml");
    std::fs::write(&board, format!("inherit = {:?}\n[camera]\ndevices = [\"../frames\"]\n[paths]\ncalibration = \"../calib.yml\"\nsettings = \"state/settings.bin\"\n", sim.display().to_string())).expect("board");
    let b = Board::load(&board).expect("loads");
    assert_eq!(b.paths.calibration, dir.join("calib.yml"));
    assert_eq!(b.paths.settings, boxdir.join("state/settings.bin"));
    assert_eq!(b.camera.devices, vec![dir.join("frames")]);
    // Inherited from boards/sim.toml: resolved against boards/.
    let root = boards_dir().parent().expect("repo").to_path_buf();
    assert_eq!(b.paths.diagnostics_dir, root.join("target/sim/diagnostics"));
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_icesight")).current_dir(&elsewhere).args(["check", "--board"]).arg(&board).output().expect("icesight check");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "check from another folder: {}{out}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains(&format!("{}: 1280x960 px", dir.join("calib.yml").display())), "{out}");
    // The built-in board still means the repository's fixtures from its root.
    let builtin = Board::embedded_default().expect("built-in");
    assert_eq!(builtin.camera.devices, vec![PathBuf::from("fixtures")]);
    assert_eq!(builtin.paths.calibration, PathBuf::from("fixtures/lab-1/calib.yml"));
}
