//! The device loop end to end: replayed pairs through capture → rectify → measure → alarm →
//! Modbus, read back with a real client; a camera lost and back; heap allocations per measurement;
//! the soak; the README's main command.

use icesight::board::Board;
use icesight::capture::faulty::{Fault, Faulty, Schedule};
use icesight::device::{source, Backoff, Calibrations, Device, DeviceConfig, Engine, Report};
use icesight::measure::Quality;
use icesight::modbus::map::{self, INPUT_LEN};
use icesight::modbus::RegisterSnapshot;
use icesight::settings::SettingsStore;
use icesight::synth::{self, Preset, SceneConfig};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio_modbus::prelude::*;

// ---- a counting allocator: counts only on threads that opt in, so parallel tests do not interfere.
struct Counting;
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}
// SAFETY: forwards every call to the system allocator unchanged; the counter is a const
// thread-local without destructor, which never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = COUNTING.try_with(|c| c.get() && ALLOCS.try_with(|a| a.set(a.get() + 1)).is_ok());
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        let _ = COUNTING.try_with(|c| c.get() && ALLOCS.try_with(|a| a.set(a.get() + 1)).is_ok());
        System.realloc(p, l, n)
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

/// Heap allocations (Rust side) made by `f` on this thread.
fn allocations(f: impl FnOnce()) -> u64 {
    let before = ALLOCS.with(Cell::get);
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCS.with(Cell::get) - before
}

/// Two small lab scenes (a quarter of 1280×960) with calib.yml and truth.json, rendered once.
fn small_scenes(name: &str) -> PathBuf {
    let dir = crate::common::scratch(name);
    for (sub, seed, raw) in [("a", 1u64, false), ("b", 2, true)] {
        let mut c = SceneConfig::preset(Preset::Lab, seed);
        (c.width, c.height, c.focal_px, c.raw) = (320, 240, c.focal_px / 4.0, raw);
        synth::render(&c).expect("render").write(&dir.join(sub)).expect("write");
    }
    dir
}

fn config(port0: bool, interval_s: f64, dir: &Path) -> DeviceConfig {
    let board = Board::embedded_default().expect("sim board");
    let mut cfg = DeviceConfig::from_board(&board).expect("config");
    cfg.interval_s = interval_s;
    cfg.interval_from_settings = false;
    cfg.settings_path = Some(dir.join("settings.bin"));
    cfg.diagnostics_dir = Some(dir.join("diagnostics"));
    if port0 {
        cfg.modbus.tcp.port = 0;
    }
    cfg
}

fn calibs_for(opened: &source::Opened, cfg: &DeviceConfig) -> Calibrations {
    let default = opened.pair_calibrations.first().cloned().unwrap_or_else(|| cfg.calibration.clone());
    Calibrations::load(&default, &opened.pair_calibrations, false, cfg.eye_size, cfg.downscale)
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime")
}

async fn read_inputs(addr: std::net::SocketAddr) -> Result<Vec<u16>, String> {
    let mut ctx = tokio::time::timeout(Duration::from_secs(3), tcp::connect(addr)).await.map_err(|_| "connect timeout")?.map_err(|e| e.to_string())?;
    let r = tokio::time::timeout(Duration::from_secs(3), ctx.read_input_registers(0, INPUT_LEN)).await.map_err(|_| "read timeout")?;
    let regs = r.map_err(|e| e.to_string())?.map_err(|e| format!("exception {e:?}"))?;
    let _ = ctx.disconnect().await;
    Ok(regs)
}

fn value(regs: &[u16], p: &map::Point) -> Option<f64> {
    p.decode(regs)
}

#[test]
fn loop_serves_the_measured_diameter_within_one_millimetre_of_truth() {
    let dir = crate::common::scratch("device-e2e");
    let pair = crate::common::fixtures().join("lab-1");
    let truth: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(pair.join("truth.json")).expect("truth")).expect("json");
    let truth_mm = truth["diameter_mm"].as_f64().expect("diameter_mm");
    // A long interval: the first measurement is immediate, the second only comes from the coil.
    let cfg = config(true, 60.0, &dir);
    let opened = source::stored(&pair, false).expect("stored pair");
    let calibs = calibs_for(&opened, &cfg);
    let device = Device::start(cfg, opened.source, calibs, false, Box::new(|_| {})).expect("device starts");
    let addr = device.tcp_addr().expect("tcp");
    let rt = rt();
    let regs = rt.block_on(async {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let regs = read_inputs(addr).await.expect("registers answered");
            if value(&regs, &map::MEASUREMENT_COUNT) >= Some(1.0) || Instant::now() > deadline {
                return regs;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    });
    let d = value(&regs, &map::DIAMETER_MM_F32).expect("a diameter is served");
    let sigma = value(&regs, &map::DIAMETER_SIGMA_MM_F32).expect("sigma");
    eprintln!("served D {d:.3} ± {sigma:.3} mm, truth {truth_mm} mm");
    assert!((d - truth_mm).abs() < 1.0, "D {d} vs truth {truth_mm}");
    assert!((d - value(&regs, &map::DIAMETER_MM).expect("u16 form")).abs() <= 0.05 + 1e-9);
    assert_eq!(value(&regs, &map::QUALITY), Some(0.0));
    assert_eq!(value(&regs, &map::FAULT_CODE), Some(0.0));
    // The "measure now" coil triggers a measurement long before the 60 s interval.
    let count = rt.block_on(async {
        let mut ctx = tcp::connect(addr).await.expect("connect");
        ctx.write_single_coil(map::MEASURE_NOW.address, true).await.expect("io").expect("coil accepted");
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let regs = read_inputs(addr).await.expect("registers");
            let n = value(&regs, &map::MEASUREMENT_COUNT).unwrap_or(0.0);
            if n >= 2.0 || Instant::now() > deadline {
                return n;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    });
    assert_eq!(count, 2.0, "measure_now coil");
    let summary = device.shutdown().expect("clean shutdown");
    // After the loop stopped (the picture is written just after the registers are published).
    let png = dir.join("diagnostics").join(icesight::device::annotate::LATEST_PNG);
    assert!(std::fs::metadata(&png).map(|m| m.len() > 1000).unwrap_or(false), "annotated PNG at {}", png.display());
    assert_eq!(std::fs::read_dir(dir.join("diagnostics")).expect("dir").count(), 1, "one file, overwritten");
    assert_eq!(summary.measurements, 2);
    assert!(dir.join("settings.bin").is_file(), "settings saved at shutdown");
}

/// Camera lost for 10 attempts then back, at a 0.2 s interval: the fault is published at the
/// first failed capture, every poll is answered, and the fault clears once frames return.
#[test]
fn camera_lost_for_ten_intervals_is_a_fault_then_clears() {
    let dir = small_scenes("device-fault");
    let mut cfg = config(true, 0.2, &dir);
    cfg.backoff = Backoff { first_s: 0.2, max_s: 0.4 };
    cfg.diagnostics_dir = None;
    let opened = source::stored(&dir, false).expect("stored");
    let calibs = calibs_for(&opened, &cfg);
    let faulty = Faulty::new(opened.source, Schedule::new().at(5, Fault::Vanish { attempts: 10 }));
    let reports: Arc<Mutex<Vec<(Instant, bool, Quality)>>> = Arc::default();
    let r2 = Arc::clone(&reports);
    let observer = Box::new(move |r: &Report| {
        if let Ok(mut v) = r2.lock() {
            v.push((Instant::now(), r.error.is_some(), r.measurement.quality));
        }
    });
    let device = Device::start(cfg, Box::new(faulty), calibs, false, observer).expect("device");
    let addr = device.tcp_addr().expect("tcp");
    // Poll every 20 ms until the fault has come and gone and three good measurements followed.
    let polls = rt().block_on(async {
        let mut seen = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(40);
        let (mut faulted, mut cleared_at) = (false, None);
        while Instant::now() < deadline {
            let regs = read_inputs(addr).await.expect("answered throughout");
            let fault = value(&regs, &map::FAULT_CODE) == Some(1.0);
            let n = value(&regs, &map::MEASUREMENT_COUNT).unwrap_or(0.0);
            faulted |= fault;
            if faulted && !fault && cleared_at.is_none() {
                cleared_at = Some(n);
            }
            seen.push((fault, value(&regs, &map::CAMERA_HEALTH), value(&regs, &map::QUALITY)));
            if cleared_at.is_some_and(|c| n >= c + 3.0) {
                break;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        seen
    });
    let summary = device.shutdown().expect("no crash: clean shutdown");
    let reports = reports.lock().map(|v| v.clone()).unwrap_or_default();
    let first_fault = reports.iter().position(|r| r.1).expect("a camera fault was reported");
    let gap = reports[first_fault].0 - reports[first_fault - 1].0;
    eprintln!("{} cycles, {} camera faults, first fault {:.0} ms after the last good pair; {} polls", reports.len(), summary.camera_faults, gap.as_secs_f64() * 1e3, polls.len());
    assert!(gap.as_secs_f64() < 0.2 + 0.25, "the failed capture came one interval after the last good one");
    assert_eq!(summary.camera_faults, 10, "ten failed attempts (reopen included)");
    assert!(polls.iter().any(|p| p.0 && p.1 == Some(1.0) && p.2 == Some(2.0)), "fault, camera failed, quality invalid seen over Modbus");
    let last = polls.last().expect("polled");
    assert_eq!((last.0, last.1, last.2), (false, Some(0.0), Some(0.0)), "cleared after recovery");
    assert!(reports[first_fault..].iter().any(|r| !r.1 && r.2 == Quality::Ok), "measuring again");
}

/// Issue 15: a camera lost for an hour under the virtual clock shows `fault` (code 1) on every
/// lost interval and `loop_stale` once no frame has come for 2 x interval + 30 s of the loop's
/// clock, read over Modbus TCP with a real client after each cycle; the level and the filter
/// do not move on no data, and both bits clear with the next frame.
#[test]
fn camera_lost_for_an_hour_on_the_virtual_clock_is_fault_and_loop_stale() {
    let dir = small_scenes("device-virtual-dropout");
    let mut cfg = config(true, 600.0, &dir);
    (cfg.virtual_clock, cfg.diagnostics_dir, cfg.settings_path) = (true, None, None);
    let opened = source::stored(&dir, false).expect("stored");
    let calibs = calibs_for(&opened, &cfg);
    // Calls 0-2 measure, 3-8 (six intervals of 10 min) fail, 9-11 measure again.
    let faulty = Faulty::new(opened.source, Schedule::new().at(3, Fault::Vanish { attempts: 6 }));
    let store = Arc::new(SettingsStore::in_memory(cfg.default_settings()));
    let (tx, rx) = tokio::sync::watch::channel(RegisterSnapshot::empty());
    let modbus = cfg.modbus.clone();
    let mut engine = Engine::new(cfg, Box::new(faulty), calibs, tx, store.subscribe()).expect("engine");
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().expect("runtime");
    let (cmd_tx, _cmd_rx) = tokio::sync::mpsc::channel(8);
    let server = rt.block_on(icesight::modbus::Server::spawn(&modbus, icesight::modbus::ServerHandles { snapshot: rx, settings: Arc::clone(&store), commands: cmd_tx })).expect("server");
    let addr = server.tcp_addr().expect("tcp");
    let mut rows = Vec::new();
    for cycle in 0..12 {
        let mut seen = None;
        engine.measure_once(&mut |r: &Report| seen = Some((r.time_s, r.error.is_some(), r.loop_stale)));
        let (time_s, lost, stale_reported) = seen.expect("a report per cycle");
        let (regs, bits) = rt.block_on(async {
            let mut ctx = tcp::connect(addr).await.expect("connect");
            let regs = ctx.read_input_registers(0, INPUT_LEN).await.expect("io").expect("no exception");
            let bits = ctx.read_discrete_inputs(0, map::DISCRETE_LEN).await.expect("io").expect("no exception");
            let _ = ctx.disconnect().await;
            (regs, bits)
        });
        let (fault, loop_stale) = (bits[3], bits[9]);
        assert_eq!(loop_stale, stale_reported, "cycle {cycle}: the bit served is the one the loop reported");
        rows.push((cycle, time_s, lost, fault, value(&regs, &map::FAULT_CODE), loop_stale, value(&regs, &map::ICE_LEVEL), value(&regs, &map::FILTERED_COUNT)));
    }
    drop(server);
    for r in &rows {
        eprintln!("cycle {:>2} t {:>5.0} s lost {} fault {} code {:?} loop_stale {} ice {:?} filtered_count {:?}", r.0, r.1, r.2, r.3, r.4, r.5, r.6, r.7);
    }
    let lost: Vec<usize> = rows.iter().filter(|r| r.2).map(|r| r.0).collect();
    assert_eq!(lost, (3..9).collect::<Vec<_>>(), "an hour of lost frames");
    let last_frame_s = rows[2].1;
    for r in &rows[3..9] {
        assert!(r.3 && r.4 == Some(1.0), "cycle {}: fault, camera failed", r.0);
        assert_eq!(r.5, r.1 - last_frame_s > 2.0 * 600.0 + 30.0, "cycle {}: loop_stale after 2 x 600 + 30 s without a frame", r.0);
        assert_eq!((r.6, r.7), (rows[2].6, rows[2].7), "cycle {}: no data, no change of level or filter", r.0);
    }
    assert!(rows[5].5 && !rows[4].5, "loop_stale from the third lost interval");
    for r in rows[..3].iter().chain(&rows[9..]) {
        assert!(!r.5 && r.4 != Some(1.0), "cycle {}: a measured frame is neither stale nor a camera fault", r.0);
    }
    assert_eq!(rows[9].6, rows[2].6, "the level after the gap is the one before it");
}

/// Rust heap allocations of each of `runs` calls of `f` after `warm_up` calls.
fn steady(warm_up: usize, runs: usize, mut f: impl FnMut()) -> Vec<u64> {
    for _ in 0..warm_up {
        f();
    }
    (0..runs).map(|_| allocations(&mut f)).collect()
}

/// Rust heap allocations per measurement in steady state (same-size pairs, after a warm-up),
/// counted on the loop's own thread: none for the whole cycle — the replay's two PNG decodes
/// (`icesight_frames::Decoder`, its inflater and row buffers kept across files), rectify, measure,
/// alarm, snapshot — and none for `measure_rectified` alone. The camera's path (MJPEG through
/// TurboJPEG, YUYV, the side-by-side split) makes none either: `camera_path_makes_no_allocation`.
/// The annotation adds a fixed count (the PNG encoder's buffers and the `opencv` crate's C
/// strings for its text).
///
/// What the counter cannot see is OpenCV's C++ heap. Output `Mat`s and `std::vector`s kept in the
/// workspaces are reused when size and type match, so no image buffer is allocated again; inside
/// the calls OpenCV allocates and frees temporaries. Measured with heaptrack on this 320×240 pair
/// (55 measurements against 5): about 390 C++ allocations per measurement — some 340 in Canny (its
/// per-stripe Sobel buffers and edge-tracking stacks, partly on OpenCV's worker threads), about 25
/// in HoughLines, about 25 the `opencv` crate's `_InputArray`/`_OutputArray` argument wrappers —
/// none outliving its call: peak heap and bytes still held at exit were the same after 5 and after
/// 55 measurements. The soak tests below show resident memory flat over hundreds of cycles.
/// The sim board runs the chain on two lanes: the engine cycle's count is the calling thread's;
/// the worker lane runs the measurement's trace, whose share is the `measure_rectified` count.
#[test]
fn steady_state_allocations_per_measurement() {
    let dir = small_scenes("device-alloc");
    let pair = dir.join("b");
    // The pair's two PNG decodes by themselves, with one kept decoder into reused buffers.
    let files: Vec<Vec<u8>> = ["left.png", "right.png"].iter().map(|f| std::fs::read(pair.join(f)).expect("png")).collect();
    let (mut l, mut r) = (opencv::core::Mat::default(), opencv::core::Mat::default());
    let mut decoder = icesight::image::Decoder::new();
    let decodes = steady(3, 3, || {
        icesight::image::decode_with(&mut decoder, &files[0], icesight::image::Mode::Colour, &mut l).expect("decode");
        icesight::image::decode_with(&mut decoder, &files[1], icesight::image::Mode::Colour, &mut r).expect("decode");
    });
    eprintln!("the pair's two PNG decodes alone: {decodes:?} Rust heap allocations");
    assert!(decodes.iter().all(|&n| n == 0), "decoding same-size PNGs with a kept decoder must not allocate: {decodes:?}");
    let mut annotation = 0;
    for annotate in [false, true] {
        let mut cfg = config(true, 1.0, &dir);
        cfg.settings_path = None;
        cfg.diagnostics_dir = annotate.then(|| dir.join("diagnostics"));
        let opened = source::stored(&pair, false).expect("stored");
        let calibs = calibs_for(&opened, &cfg);
        let store = SettingsStore::in_memory(cfg.default_settings());
        let (tx, rx) = tokio::sync::watch::channel(RegisterSnapshot::empty());
        let mut engine = Engine::new(cfg, opened.source, calibs, tx, store.subscribe()).expect("engine");
        let mut noop = |_: &Report| {};
        let cycle = steady(10, 5, || {
            engine.measure_once(&mut noop);
        });
        eprintln!("annotate {annotate}: engine cycle {cycle:?} Rust heap allocations");
        // A number (ok or degraded: both come out of the fit and the verification, the whole
        // path); this 320×240 raw pair gives 82.08 mm degraded, σ 1.05 mm, a weak edge's
        // blur-and-shading term just above the 1 mm of `ok`.
        assert!(engine.last().is_some_and(|m| m.quality != Quality::Invalid), "the steady state measures");
        assert_eq!(rx.borrow().input[usize::from(map::MEASUREMENT_COUNT.address) + 1], 15, "published every measurement");
        if annotate {
            assert!(cycle.iter().all(|&n| n == cycle[0]), "annotation: a fixed count per cycle, got {cycle:?}");
            annotation = cycle[0];
        } else {
            assert!(cycle.iter().all(|&n| n == 0), "capture (two PNG decodes), rectify, pipeline, measure, alarm and snapshot must not allocate: {cycle:?} per cycle");
        }
        // The measurement alone on the same rectified pair, with its own workspace and details.
        let (l, r) = engine.rectified();
        let (l, r) = (l.clone(), r.clone());
        let rect = icesight::stereo::Rectifier::new(&icesight::calib::StereoCalib::load(&pair.join("calib.yml")).expect("calib"), 320, 240).expect("rect");
        let (mut mws, mut details) = (icesight::measure::Workspace::default(), icesight::measure::Details::default());
        let cfgm = icesight::measure::MeasureConfig::default();
        let mut quality = Quality::Invalid;
        let measure = steady(3, 3, || {
            quality = icesight::measure::measure_rectified(&mut mws, &rect, &l, &r, &[], &cfgm, &mut details).quality;
        });
        eprintln!("measure_rectified alone {measure:?} Rust heap allocations");
        assert_ne!(quality, Quality::Invalid, "measure_rectified measures");
        assert!(details.silhouettes.is_some() && !details.texture.is_empty(), "details filled");
        assert!(measure.iter().all(|&n| n == 0), "measure_rectified must not allocate in steady state: {measure:?} per pair");
    }
    eprintln!("annotation alone: {annotation} Rust heap allocations per cycle");
    assert!(annotation <= 40, "annotation: the PNG encoder's buffers and a few C strings per image, got {annotation}");
}

/// The camera's path in steady state: an MJPEG frame decoded by TurboJPEG into the reused BGR
/// frame, a YUYV frame converted, a side-by-side frame split: no Rust heap allocation (the
/// TurboJPEG instance and OpenCV's temporaries live on the C heap).
#[test]
fn camera_path_makes_no_allocation() {
    use icesight::capture::frames::{decode_mjpeg, decode_yuyv, split_side_by_side};
    use opencv::prelude::*;
    let pair = crate::common::fixtures().join("lab-1");
    let img = icesight::image::read(pair.join("left.png"), icesight::image::Mode::Colour).expect("png");
    let (w, h) = (img.cols() as u32, img.rows() as u32);
    let mut jpg = Vec::new();
    icesight::image::encode_jpeg(&img, 85, &mut jpg).expect("jpeg");
    let yuyv: Vec<u8> = (0..w as usize * h as usize * 2).map(|i| (i * 7 % 251) as u8).collect();
    let (mut frame, mut left, mut right) = (opencv::core::Mat::default(), opencv::core::Mat::default(), opencv::core::Mat::default());
    let counts = steady(3, 5, || {
        decode_mjpeg(&jpg, w, h, &mut frame, "test").expect("mjpeg");
        split_side_by_side(&frame, &mut left, &mut right).expect("split");
        decode_yuyv(&yuyv, w, h, 0, &mut frame, "test").expect("yuyv");
    });
    eprintln!("MJPEG decode + split + YUYV: {counts:?} Rust heap allocations");
    assert!(counts.iter().all(|&n| n == 0), "the camera path must not allocate: {counts:?}");
}

/// Rust heap allocations of the `icesight` key-point pipeline in steady state: none, with the
/// pipeline rectifying a raw pair (calibrated geometry) and on an already-rectified pair, reusing
/// one `MatchResult`. OpenCV's C++ heap is not seen here: measured with heaptrack on this
/// 1280×960 pair (53 runs against 3), about 17 600 C++ allocations per run — SIFT's detection and
/// description some 7 000, and the `opencv` crate's accessors some 8 000 (each `Mat::at_row`
/// bounds check builds a `MatSize`, each key point read from a `Vector<KeyPoint>` is a boxed copy)
/// — all freed within the run: peak heap and bytes still held at exit did not change.
#[test]
fn steady_state_allocations_per_pipeline_run() {
    use icesight::pipeline::{Geometry, MatchResult, Method, Pipeline};
    use opencv::prelude::*;
    let pair = crate::common::fixtures().join("lab-2-raw-dim");
    let read = |f: &str| icesight::image::read(pair.join(f), icesight::image::Mode::Colour).expect("image");
    let (left, right) = (read("left.png"), read("right.png"));
    let calib = icesight::calib::StereoCalib::load(&pair.join("calib.yml")).expect("calib");
    let rect = icesight::stereo::Rectifier::new(&calib, left.cols() as u32, left.rows() as u32).expect("rect");
    let (mut rl, mut rr) = (opencv::core::Mat::default(), opencv::core::Mat::default());
    rect.remap_pair(&left, &right, &mut rl, &mut rr).expect("remap");
    let (lo, hi) = rect.disparity_range_px(0.3, 200.0);
    let rectified = Geometry::Rectified { disparity_px: (lo.min(hi), lo.max(hi)), vertical: rect.is_vertical() };
    let mut pipe = Pipeline::for_method(Method::Icesight).expect("pipeline");
    let mut out = MatchResult::default();
    for (name, (l, r), geom) in [("calibrated", (&left, &right), Geometry::Calibrated(&rect)), ("rectified", (&rl, &rr), rectified)] {
        let counts = steady(3, 3, || {
            pipe.run_into(l, r, &geom, &mut out).expect("pipeline runs");
        });
        eprintln!("{name}: Pipeline::run_into {counts:?} Rust heap allocations, {} of {} matches kept", out.kept_count(), out.matches.len());
        assert!(out.kept_count() > 50, "{name}: the pipeline matches ({} kept)", out.kept_count());
        assert!(counts.iter().all(|&n| n == 0), "{name}: Pipeline::run_into must not allocate in steady state: {counts:?} per pair");
    }
}

/// Two lanes (the measurement's trace on a worker thread beside the pipeline) give the results
/// of one lane exactly: number, quality, the kept matches handed to the fit, the texture matches.
#[test]
fn two_lanes_measure_exactly_as_one() {
    use icesight::device::Chain;
    use icesight::pipeline::Method;
    use opencv::prelude::*;
    for scene in ["lab-1", "lab-2-raw-dim"] {
        let pair = crate::common::fixtures().join(scene);
        let read = |f: &str| icesight::image::read(pair.join(f), icesight::image::Mode::Colour).expect("image");
        let (left, right) = (read("left.png"), read("right.png"));
        let calib = icesight::calib::StereoCalib::load(&pair.join("calib.yml")).expect("calib");
        let rect = icesight::stereo::Rectifier::new(&calib, left.cols() as u32, left.rows() as u32).expect("rect");
        let cfg = icesight::measure::MeasureConfig::default();
        for method in [Some(Method::Icesight), Some(Method::Orb), None] {
            let chain = |lanes| match method {
                Some(m) => Chain::for_method(m).expect("chain").with_lanes(lanes),
                None => Chain::new(None, None).expect("chain").with_lanes(lanes),
            };
            let (mut one, mut two) = (chain(1), chain(2));
            assert_eq!((one.lanes(), two.lanes()), (1, 2));
            for run in 0..2 {
                let (a, b) = (one.run(&rect, &left, &right, &cfg), two.run(&rect, &left, &right, &cfg));
                let what = format!("{scene} {method:?} run {run}");
                assert_eq!(a, b, "{what}");
                assert_eq!(one.kept_rectified(), two.kept_rectified(), "{what}");
                assert_eq!(one.details().texture, two.details().texture, "{what}");
                assert_eq!(one.matches().matches.len(), two.matches().matches.len(), "{what}");
                if method == Some(Method::Icesight) && a.quality == Quality::Ok {
                    assert!(!one.kept_rectified().is_empty(), "{what}: the pipeline's matches reach the fit");
                }
            }
        }
    }
}

fn soak(measurements: &str) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_icesight"))
        .args(["soak", "--measurements", measurements, "--max-growth-kb", "1024"])
        .env("RUST_LOG", "warn")
        .output()
        .expect("runs icesight soak");
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "soak failed (growth over 1 MB, or no valid measurement)");
    assert!(text.contains("growth"), "figures printed");
}

/// The CI-sized soak: 500 measurements (about 30 s), resident memory growth under 1 MB between
/// measurement 100 and the last.
#[test]
fn soak_resident_memory_grows_less_than_one_megabyte() {
    soak("500");
}

/// The full soak of issue 6 (2000 measurements, 1–3 min): `bash tools/soak.sh`, or
/// `cargo test --release --test tests soak_two_thousand -- --ignored`.
#[test]
#[ignore = "minutes long: run by tools/soak.sh"]
fn soak_two_thousand_measurements() {
    soak("2000");
}

#[test]
fn readme_main_command_prints_measurements_and_served_registers() {
    let dir = crate::common::scratch("device-readme");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_icesight"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["simulate", "--once", "--modbus", "127.0.0.1:0", "--interval", "0.2"])
        .env("RUST_LOG", "warn")
        .env("TMPDIR", &dir)
        .output()
        .expect("runs icesight simulate");
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("{text}");
    assert!(out.status.success(), "exit 0: {}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(text.lines().filter(|l| l.contains(": diameter ")).count(), 2, "one line per bundled pair");
    assert!(text.contains("read back over TCP") && text.contains("diameter_mm_f32"), "registers served and read back");
    assert!(!text.contains("NaN"), "never a made-up number");
}


