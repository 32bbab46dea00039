//! The soak with faults (issue 9): `icesight run` as its own process on replayed pairs, measuring
//! every second, 32 Modbus clients polling on loopback, a settings write every 3 s, and injected
//! faults — the camera lost and back, a corrupt frame, a pair with no conductor, and the process
//! killed with SIGKILL (a torn `settings.bin.tmp` left behind, as a power cut mid-write leaves it)
//! and restarted. Prints the figures and fails if any acknowledged setting is lost.
//!
//! `tools/soak-faults.sh [SECONDS]` (default 600) runs it; it is `#[ignore]`d in the suite.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use icesight::modbus::map::{self, INPUT_LEN};
use opencv::core::{Mat, Scalar, CV_8UC3};
use tokio::time::{sleep, timeout};
use tokio_modbus::prelude::*;

const CLIENTS: usize = 32;
const POLL: Duration = Duration::from_millis(250);
const WRITE_EVERY: Duration = Duration::from_secs(3);
const T: Duration = Duration::from_secs(3);

/// What the clients and the fault driver count.
#[derive(Default)]
struct Tally {
    responses: AtomicU64,
    writes_acked: AtomicU64,
    errors: Mutex<BTreeMap<String, u64>>,
    /// Highest `measurement_count` seen from the current process.
    count_now: AtomicU32,
    /// Measurements of the processes already killed.
    count_before: AtomicU64,
    /// Reason codes of the measurements seen (one poller counts each new measurement).
    reasons: Mutex<BTreeMap<u16, u64>>,
    stop: AtomicBool,
    /// The writer waits while the driver restarts the process and checks the settings.
    paused: AtomicBool,
    /// Last acknowledged warning threshold (raw register) and the writes attempted since.
    acked: Mutex<(Option<u16>, Vec<u16>)>,
}

impl Tally {
    fn error(&self, kind: &str) {
        *self.errors.lock().expect("tally").entry(kind.to_string()).or_default() += 1;
    }
}

fn binary() -> PathBuf {
    // Cargo sets CARGO_BIN_EXE_<name> for the package's own integration tests.
    let built = option_env!("CARGO_BIN_EXE_icesight").map(PathBuf::from);
    std::env::var_os("ICESIGHT_BIN").map(PathBuf::from).or(built).expect("ICESIGHT_BIN or a cargo test build")
}

fn rss_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("free port")
}

/// Replayed pairs: a clean lab scene, a raw (distorted) one, and one with no conductor (sky).
fn frames(dir: &Path) -> PathBuf {
    let frames = dir.join("frames");
    for (name, seed, raw) in [("a-clean", 1u64, false), ("b-raw", 2, true)] {
        let mut c = icesight::synth::SceneConfig::preset(icesight::synth::Preset::Lab, seed);
        c.width = 320;
        c.height = 240;
        c.focal_px *= 0.25;
        c.raw = raw;
        icesight::synth::render(&c).expect("render").write(&frames.join(name)).expect("write scene");
    }
    let sky = frames.join("c-no-conductor");
    std::fs::create_dir_all(&sky).expect("sky dir");
    let img = Mat::new_rows_cols_with_default(240, 320, CV_8UC3, Scalar::all(225.0)).expect("sky");
    for eye in ["left.png", "right.png"] {
        icesight::image::write_png(sky.join(eye), &img).expect("write PNG");
    }
    std::fs::copy(frames.join("a-clean/calib.yml"), sky.join("calib.yml")).expect("calib");
    frames
}

/// A board over the repository's `boards/sim.toml`: these frames (320×240 a side, which the
/// board says, with a crop of the whole eye), files in `dir`, 1 s interval, room for the 32
/// clients and the writer.
fn board(dir: &Path, frames: &Path, port: u16) -> PathBuf {
    let sim = Path::new(env!("CARGO_MANIFEST_DIR")).join("boards/sim.toml");
    let text = format!(
        "inherit = {sim:?}\n[board]\nname = \"soak\"\n[camera]\ndevices = [{frames:?}]\nwidth = 320\nheight = 240\n[frame]\ncrop_width = 320\ncrop_height = 240\n[paths]\ncalibration = {calib:?}\nsettings = {settings:?}\ndiagnostics_dir = {diag:?}\n[measure]\ninterval_s = 1.0\n[modbus.tcp]\nbind_addr = \"127.0.0.1\"\nport = {port}\nmax_connections = 40\n",
        sim = sim.display().to_string(),
        frames = frames.display().to_string(),
        calib = frames.join("a-clean/calib.yml").display().to_string(),
        settings = dir.join("settings.bin").display().to_string(),
        diag = dir.join("diagnostics").display().to_string(),
    );
    let path = dir.join("board.toml");
    std::fs::write(&path, text).expect("board");
    path
}

/// Issue 17: the soak's board is one `icesight check` accepts (it said 1280×960 eyes, inherited
/// from the sim board, over 320×240 frames and calibration).
#[test]
fn soak_board_passes_check() {
    let dir = crate::common::scratch("soak-board-check");
    let frames = frames(&dir);
    let board = board(&dir, &frames, free_port());
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_icesight")).args(["check", "--board"]).arg(&board).output().expect("icesight check");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "icesight check refused the soak board: {}{out}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("320x240 px"), "{out}");
}

fn spawn(board: &Path, dir: &Path, n: u32) -> Child {
    let log = std::fs::File::create(dir.join(format!("icesight-{n}.log"))).expect("log");
    Command::new(binary())
        .args(["run", "--board"])
        .arg(board)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("icesight starts")
}

async fn connect(addr: SocketAddr) -> Option<client::Context> {
    timeout(T, tcp::connect(addr)).await.ok()?.ok()
}

async fn wait_up(addr: SocketAddr, within: Duration) -> bool {
    let end = Instant::now() + within;
    while Instant::now() < end {
        if let Some(mut c) = connect(addr).await {
            if matches!(timeout(T, c.read_input_registers(0, 1)).await, Ok(Ok(Ok(_)))) {
                return true;
            }
        }
        sleep(Duration::from_millis(200)).await;
    }
    false
}

async fn poller(addr: SocketAddr, tally: Arc<Tally>, counts_reasons: bool) {
    let mut ctx = None;
    let mut last_count = None;
    while !tally.stop.load(Ordering::Relaxed) {
        if ctx.is_none() {
            ctx = connect(addr).await;
            if ctx.is_none() {
                tally.error("connect failed (process down)");
                sleep(Duration::from_millis(500)).await;
                continue;
            }
        }
        let Some(c) = ctx.as_mut() else { continue };
        match timeout(T, c.read_input_registers(0, INPUT_LEN)).await {
            Ok(Ok(Ok(r))) => {
                tally.responses.fetch_add(1, Ordering::Relaxed);
                let count = map::MEASUREMENT_COUNT.decode(&r).unwrap_or(0.0) as u32;
                tally.count_now.fetch_max(count, Ordering::Relaxed);
                if counts_reasons && last_count != Some(count) && count > 0 {
                    let reason = map::REASON.decode(&r).unwrap_or(-1.0) as u16;
                    *tally.reasons.lock().expect("reasons").entry(reason).or_default() += 1;
                }
                last_count = Some(count);
            }
            Ok(Ok(Err(e))) => tally.error(&format!("exception {e:?}")),
            Ok(Err(_)) => {
                tally.error("connection lost");
                ctx = None;
            }
            Err(_) => {
                tally.error("timeout");
                ctx = None;
            }
        }
        sleep(POLL).await;
    }
}

/// Every 3 s: unlock, write the warning threshold (4.0..6.0 mm, raw 40..60).
async fn writer(addr: SocketAddr, tally: Arc<Tally>) {
    let mut v: u16 = 40;
    while !tally.stop.load(Ordering::Relaxed) {
        sleep(WRITE_EVERY).await;
        if tally.paused.load(Ordering::Relaxed) {
            continue;
        }
        v = if v >= 60 { 40 } else { v + 1 };
        tally.acked.lock().expect("acked").1.push(v);
        let Some(mut c) = connect(addr).await else {
            tally.error("settings write: connect failed");
            continue;
        };
        let unlocked = matches!(timeout(T, c.write_single_coil(map::SETTINGS_UNLOCK.address, true)).await, Ok(Ok(Ok(()))));
        let written = unlocked && matches!(timeout(T, c.write_single_register(map::WARNING_THRESHOLD_MM.address, v)).await, Ok(Ok(Ok(()))));
        if written {
            tally.responses.fetch_add(2, Ordering::Relaxed);
            tally.writes_acked.fetch_add(1, Ordering::Relaxed);
            *tally.acked.lock().expect("acked") = (Some(v), Vec::new());
        } else {
            tally.error("settings write not acknowledged");
        }
    }
}

/// Rename every pair's left image away for `secs` (the camera is gone), then back.
async fn camera_lost(frames: &Path, secs: u64) {
    let lefts: Vec<PathBuf> = std::fs::read_dir(frames).expect("frames").flatten().map(|e| e.path().join("left.png")).collect();
    for l in &lefts {
        let _ = std::fs::rename(l, l.with_extension("lost"));
    }
    sleep(Duration::from_secs(secs)).await;
    for l in &lefts {
        let _ = std::fs::rename(l.with_extension("lost"), l);
    }
}

/// Replace one left image by a damaged file for `secs`, then restore it.
async fn corrupt_frame(frames: &Path, secs: u64) {
    let l = frames.join("a-clean/left.png");
    let good = std::fs::read(&l).expect("left.png");
    let mut bad = good[..good.len() / 3].to_vec();
    bad.extend(std::iter::repeat(0xA5u8).take(512));
    std::fs::write(&l, &bad).expect("corrupt");
    sleep(Duration::from_secs(secs)).await;
    std::fs::write(&l, &good).expect("restore");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "long: tools/soak-faults.sh"]
async fn soak_with_faults() {
    let secs: u64 = std::env::var("ICESIGHT_SOAK_S").ok().and_then(|s| s.parse().ok()).unwrap_or(600);
    let kill_every = Duration::from_secs((secs / 6).clamp(30, 120));
    let dir = std::env::temp_dir().join(format!("icesight-soak-faults-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let frames = tokio::task::spawn_blocking({
        let dir = dir.clone();
        move || frames(&dir)
    })
    .await
    .expect("frames");
    let port = free_port();
    let addr: SocketAddr = ([127, 0, 0, 1], port).into();
    let board = board(&dir, &frames, port);
    let settings = dir.join("settings.bin");

    let mut n = 0u32;
    let mut child = spawn(&board, &dir, n);
    assert!(wait_up(addr, Duration::from_secs(60)).await, "icesight did not come up: see {}", dir.join("icesight-0.log").display());
    let tally = Arc::new(Tally::default());
    let mut tasks: Vec<_> = (0..CLIENTS).map(|i| tokio::spawn(poller(addr, Arc::clone(&tally), i == 0))).collect();
    tasks.push(tokio::spawn(writer(addr, Arc::clone(&tally))));

    sleep(Duration::from_secs(10)).await;
    // Resident memory of each process: 10 s after it came up, and just before it was killed.
    let mut rss: Vec<(u64, u64)> = Vec::new();
    let mut rss_start = rss_kb(child.id()).unwrap_or(0);
    let (mut restarts, mut settings_checked, mut settings_lost, mut camera_losses, mut corrupt_frames) = (0u32, 0u32, 0u32, 0u32, 0u32);
    let t0 = Instant::now();
    let end = t0 + Duration::from_secs(secs);
    let mut next_kill = t0 + kill_every;
    let mut fault = 0u32;
    while Instant::now() < end {
        sleep(Duration::from_secs(12)).await;
        if Instant::now() >= end {
            break;
        }
        if Instant::now() >= next_kill {
            // SIGKILL at whatever point the writer is at, a torn temporary file left behind.
            rss.push((rss_start, rss_kb(child.id()).unwrap_or(0)));
            let _ = child.kill();
            let _ = child.wait();
            tally.paused.store(true, Ordering::Relaxed);
            let before = tally.count_now.swap(0, Ordering::Relaxed);
            tally.count_before.fetch_add(u64::from(before), Ordering::Relaxed);
            if let Ok(b) = std::fs::read(&settings) {
                let _ = std::fs::write(dir.join("settings.bin.tmp"), &b[..b.len() / 2]);
            }
            n += 1;
            child = spawn(&board, &dir, n);
            assert!(wait_up(addr, Duration::from_secs(60)).await, "no restart: see {}", dir.join(format!("icesight-{n}.log")).display());
            restarts += 1;
            let up = Instant::now();
            let (acked, pending) = tally.acked.lock().expect("acked").clone();
            if let Some(mut c) = connect(addr).await {
                let h = timeout(T, c.read_holding_registers(map::WARNING_THRESHOLD_MM.address, 1)).await;
                let d = timeout(T, c.read_input_registers(map::SETTINGS_DEFAULTED.address, 1)).await;
                if let (Ok(Ok(Ok(h))), Ok(Ok(Ok(d)))) = (h, d) {
                    settings_checked += 1;
                    let ok = d[0] == 0 && (acked.is_none() || acked == Some(h[0]) || pending.contains(&h[0]));
                    if !ok {
                        settings_lost += 1;
                        eprintln!("settings lost after restart {restarts}: register {} (defaulted {}), acknowledged {acked:?}, pending {pending:?}", h[0], d[0]);
                    }
                }
            }
            tally.paused.store(false, Ordering::Relaxed);
            sleep(Duration::from_secs(10).saturating_sub(up.elapsed())).await;
            rss_start = rss_kb(child.id()).unwrap_or(0);
            next_kill = Instant::now() + kill_every;
        } else {
            match fault % 2 {
                0 => {
                    camera_lost(&frames, 5).await;
                    camera_losses += 1;
                }
                _ => {
                    corrupt_frame(&frames, 3).await;
                    corrupt_frames += 1;
                }
            }
            fault += 1;
        }
    }
    rss.push((rss_start, rss_kb(child.id()).unwrap_or(0)));
    tally.stop.store(true, Ordering::Relaxed);
    for t in tasks {
        let _ = timeout(Duration::from_secs(10), t).await;
    }
    let measured = tally.count_before.load(Ordering::Relaxed) + u64::from(tally.count_now.load(Ordering::Relaxed));
    let _ = Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
    let clean = matches!(child.wait(), Ok(s) if s.success());

    let errors = tally.errors.lock().expect("tally").clone();
    let reasons = tally.reasons.lock().expect("reasons").clone();
    println!("soak with faults: {secs} s, {CLIENTS} clients polling every {} ms, a settings write every {} s", POLL.as_millis(), WRITE_EVERY.as_secs());
    println!("  measurements made     {measured} (by reason code: {reasons:?}; 0 ok/degraded, 1 no conductor, 8 camera fault)");
    println!("  responses served      {}", tally.responses.load(Ordering::Relaxed));
    println!("  settings writes acked {}", tally.writes_acked.load(Ordering::Relaxed));
    println!("  client errors by kind {errors:?}");
    println!("  faults injected       camera lost and back {camera_losses}, corrupt frame {corrupt_frames}, no-conductor pair every cycle of 3, SIGKILL + torn settings.bin.tmp {restarts}");
    println!("  restarts survived     {restarts}");
    println!("  settings lost         {settings_lost} (of {settings_checked} checked after restarts)");
    let mb: Vec<String> = rss.iter().map(|(a, b)| format!("{:.1}→{:.1}", *a as f64 / 1024.0, *b as f64 / 1024.0)).collect();
    println!("  resident memory (MB)  per process, 10 s after start → at its end: {}", mb.join(", "));
    println!("  clean shutdown (SIGTERM) {clean}; logs in {}", dir.display());
    assert_eq!(settings_lost, 0, "an acknowledged settings write was lost");
    assert!(measured > secs / 4, "too few measurements: {measured}");
    assert!(settings_checked == restarts && restarts > 0, "settings not checked after every restart");
    assert!(clean, "icesight did not stop cleanly on SIGTERM");
    assert!(tally.writes_acked.load(Ordering::Relaxed) > 0, "no settings write was acknowledged");
}
