//! Modbus server end to end on 127.0.0.1 port 0: real clients (tokio-modbus, mbpoll, pymodbus), malformed frames, limits, RTU over a pty.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use icesight::alarm::{AlarmConfig, AlarmMachine};
use icesight::measure::{Measurement, Quality, Reason};
use icesight::modbus::map::{self, INPUT_LEN};
use icesight::modbus::{Command, ModbusConfig, RegisterSnapshot, Server, ServerHandles, SnapshotSource};
use icesight::settings::{Settings, SettingsStore};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::sync::{mpsc, watch};
use tokio::time::timeout;
use tokio_modbus::prelude::*;

const T: Duration = Duration::from_secs(5);

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("icesight-{tag}-{}-{:?}", std::process::id(), Instant::now()));
    let _ = std::fs::create_dir_all(&d);
    d
}

fn measurement(t_mm: f64) -> Measurement {
    Measurement {
        diameter_mm: 28.1 + 2.0 * t_mm,
        diameter_sigma_mm: 0.3,
        radial_thickness_mm: t_mm,
        radial_thickness_sigma_mm: 0.15,
        ice_load_kg_per_m: 900.0 * std::f64::consts::PI * t_mm * (28.1e-3 + t_mm * 1e-3) * 1e-3,
        distance_m: 9.5,
        quality: Quality::Ok,
        reason: Reason::None,
        matches_used: 120,
        stations_used: 16,
    }
}

/// Snapshot as the loop would build it, `count` in measurement_count and heartbeat.
fn snapshot(t_mm: f64, count: u32) -> RegisterSnapshot {
    let mut alarm = AlarmMachine::new(AlarmConfig::default(), 0.0);
    let m = measurement(t_mm);
    let status = alarm.observe(&m, &Settings::default().thresholds(), 1.0);
    RegisterSnapshot::build(&SnapshotSource {
        measurement: Some(&m),
        alarm: &status,
        measurement_count: count,
        heartbeat: count as u16,
        measured_at: Some(Instant::now()),
        frames_stale: false,
    })
}

struct Fixture {
    server: Server,
    addr: std::net::SocketAddr,
    snap: watch::Sender<RegisterSnapshot>,
    store: Arc<SettingsStore>,
    commands: mpsc::Receiver<Command>,
    dir: PathBuf,
}

async fn start(tweak: impl FnOnce(&mut ModbusConfig)) -> Fixture {
    let dir = temp_dir("mb");
    let (store, _) = SettingsStore::open(&dir.join("settings.bin"), Settings::default());
    let store = Arc::new(store);
    let (snap, rx) = watch::channel(snapshot(5.5, 1));
    let (cmd_tx, commands) = mpsc::channel(8);
    let mut cfg = ModbusConfig::default();
    cfg.tcp.port = 0;
    tweak(&mut cfg);
    let handles = ServerHandles { snapshot: rx, settings: Arc::clone(&store), commands: cmd_tx };
    let server = Server::spawn(&cfg, handles).await.expect("server starts");
    let addr = server.tcp_addr().expect("tcp bound");
    Fixture { server, addr, snap, store, commands, dir }
}

/// Send one raw ADU and read one response ADU (or `None` when the server closed the connection).
async fn raw_once(s: &mut TcpStream, adu: &[u8]) -> Option<Vec<u8>> {
    s.write_all(adu).await.ok()?;
    read_adu(s).await
}

async fn read_adu(s: &mut TcpStream) -> Option<Vec<u8>> {
    let mut hdr = [0u8; 6];
    timeout(T, s.read_exact(&mut hdr)).await.ok()?.ok()?;
    let len = usize::from(u16::from_be_bytes([hdr[4], hdr[5]]));
    let mut rest = vec![0u8; len];
    timeout(T, s.read_exact(&mut rest)).await.ok()?.ok()?;
    Some(rest[1..].to_vec()) // the PDU
}

fn mbap(tid: u16, pdu: &[u8]) -> Vec<u8> {
    let mut v = tid.to_be_bytes().to_vec();
    v.extend_from_slice(&[0, 0]);
    v.extend_from_slice(&((pdu.len() + 1) as u16).to_be_bytes());
    v.push(1);
    v.extend_from_slice(pdu);
    v
}

/// True when the server closes `s` within `within`.
async fn closed_by_server(s: &mut TcpStream, within: Duration) -> bool {
    let mut b = [0u8; 16];
    matches!(timeout(within, s.read(&mut b)).await, Ok(Ok(0)) | Ok(Err(_)))
}

async fn good_read(addr: std::net::SocketAddr) -> bool {
    let Ok(Ok(mut ctx)) = timeout(T, tcp::connect(addr)).await else { return false };
    matches!(timeout(T, ctx.read_input_registers(0, INPUT_LEN)).await, Ok(Ok(Ok(v))) if v.len() == usize::from(INPUT_LEN))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reads_measurement_through_the_map() {
    let f = start(|_| {}).await;
    let mut ctx = tcp::connect(f.addr).await.expect("connect");
    let r = ctx.read_input_registers(0, INPUT_LEN).await.expect("io").expect("no exception");
    let get = |name: &str| map::find(name).and_then(|p| p.decode(&r));
    assert_eq!(get("diameter_mm"), Some(39.1));
    assert_eq!(get("radial_thickness_mm"), Some(5.5));
    assert_eq!(get("radial_thickness_mm_f32"), Some(5.5));
    assert_eq!(get("quality"), Some(0.0));
    assert_eq!(get("alarm_level"), Some(0.0));
    assert_eq!(get("measurement_count"), Some(1.0));
    assert_eq!(get("last_measurement_age_s"), Some(0.0));
    assert_eq!(get("settings_defaulted"), Some(1.0), "no file yet: defaults");
    let h = ctx.read_holding_registers(0, map::HOLDING_LEN).await.expect("io").expect("ok");
    assert_eq!(&h[..2], &[64, 102]);
    let d = ctx.read_discrete_inputs(0, map::DISCRETE_LEN).await.expect("io").expect("ok");
    assert!(d[0] && !d[2] && d[4] && d[5] && d[6], "{d:?}");
    // Publishing a new snapshot is seen by the next read.
    f.snap.send_replace(snapshot(12.0, 2));
    let r = ctx.read_input_registers(8, 1).await.expect("io").expect("ok");
    assert_eq!(r, vec![120]);
    drop(f.server);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn exceptions_follow_the_specification() {
    let f = start(|_| {}).await;
    let mut s = TcpStream::connect(f.addr).await.expect("connect");
    let cases: &[(&[u8], &[u8])] = &[
        (&[4, 0, 0, 0, 126], &[0x84, 3]),              // quantity 126
        (&[4, 0, 0, 0, 0], &[0x84, 3]),                // quantity 0
        (&[1, 0, 0, 0x07, 0xD1], &[0x81, 3]),          // 2001 coils
        (&[4, 0, 52, 0, 1], &[0x84, 2]),               // past the input map
        (&[4, 0xFF, 0xFF, 0, 2], &[0x84, 2]),          // address overflow
        (&[3, 0, 8, 0, 2], &[0x83, 2]),                // past the holding map
        (&[2, 0, 0, 0, 11], &[0x82, 2]),               // past the discrete inputs
        (&[0x41, 1, 2], &[0xC1, 1]),                   // unknown function
        (&[0x07], &[0x87, 1]),                         // read exception status: not supported
        (&[0x10, 0, 0, 0, 2, 3, 0, 1, 0], &[0x90, 3]), // byte count does not match
        (&[0x10, 0, 0, 0x80, 0, 0], &[0x90, 3]),       // quantity 0x8000
        (&[5, 0, 0, 0x12, 0x34], &[0x85, 3]),          // coil value not 0 / FF00
        (&[6, 0, 0, 0, 80], &[0x86, 1]),               // settings locked
        (&[5, 0, 3, 0xFF, 0], &[0x85, 2]),             // no such coil
    ];
    for (i, (req, want)) in cases.iter().enumerate() {
        let got = raw_once(&mut s, &mbap(i as u16, req)).await;
        assert_eq!(got.as_deref(), Some(*want), "case {i}: {req:02x?}");
    }
    // Device identification, basic stream: vendor, product code, version.
    let got = raw_once(&mut s, &mbap(99, &[0x2B, 0x0E, 1, 0])).await.unwrap_or_default();
    assert_eq!(&got[..7], &[0x2B, 0x0E, 1, 0x82, 0, 0, 3]);
    assert!(got.windows(8).any(|w| w == b"icesight"));
    assert!(got.windows(env!("CARGO_PKG_VERSION").len()).any(|w| w == env!("CARGO_PKG_VERSION").as_bytes()));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn settings_writes_are_locked_validated_persisted_and_published() {
    let mut f = start(|c| c.unlock_timeout_s = 1.0).await;
    let mut loop_rx = f.store.subscribe();
    let mut ctx = tcp::connect(f.addr).await.expect("connect");
    let locked = ctx.write_single_register(0, 50).await.expect("io");
    assert_eq!(locked, Err(ExceptionCode::IllegalFunction));
    ctx.write_single_coil(2, true).await.expect("io").expect("unlock");
    assert_eq!(ctx.read_coils(0, 3).await.expect("io").expect("ok")[..3], [false, false, true]);
    let bad = ctx.write_multiple_registers(0, &[110, 100]).await.expect("io");
    assert_eq!(bad, Err(ExceptionCode::IllegalDataValue), "warning above alarm");
    assert_eq!(ctx.write_single_register(8, 0).await.expect("io"), Err(ExceptionCode::IllegalDataValue));
    ctx.write_multiple_registers(0, &[50, 90, 5]).await.expect("io").expect("valid write");
    // Persisted before the reply, published to the loop.
    let on_disk = std::fs::read(f.dir.join("settings.bin")).expect("file written");
    let s = Settings::decode(&on_disk).expect("decodes");
    assert_eq!((s.warning_threshold_mm, s.alarm_threshold_mm, s.hysteresis_mm), (5.0, 9.0, 0.5));
    assert!(loop_rx.has_changed().unwrap_or(false));
    assert_eq!(loop_rx.borrow_and_update().alarm_threshold_mm, 9.0);
    let r = ctx.read_input_registers(map::SETTINGS_DEFAULTED.address, 1).await.expect("io").expect("ok");
    assert_eq!(r, vec![0], "a successful save clears the defaulted flag");
    // Commands reach the loop.
    ctx.write_single_coil(0, true).await.expect("io").expect("ack");
    ctx.write_multiple_coils(1, &[true]).await.expect("io").expect("measure now");
    assert_eq!(f.commands.try_recv().ok(), Some(Command::AcknowledgeAlarm));
    assert_eq!(f.commands.try_recv().ok(), Some(Command::MeasureNow));
    // The unlock expires.
    tokio::time::sleep(Duration::from_millis(1100)).await;
    assert_eq!(ctx.write_single_register(0, 51).await.expect("io"), Err(ExceptionCode::IllegalFunction));
    // Survives a restart ("power loss"): a new store on the same file loads the written values.
    let (again, err) = SettingsStore::open(&f.dir.join("settings.bin"), Settings::default());
    assert!(err.is_none() && !again.defaulted());
    assert_eq!(again.current().warning_threshold_mm, 5.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn read_only_mode_refuses_writes() {
    let f = start(|c| c.read_only = true).await;
    let mut ctx = tcp::connect(f.addr).await.expect("connect");
    assert_eq!(ctx.write_single_coil(2, true).await.expect("io"), Err(ExceptionCode::IllegalFunction));
    assert_eq!(ctx.write_single_register(0, 50).await.expect("io"), Err(ExceptionCode::IllegalFunction));
    assert!(ctx.read_input_registers(0, 1).await.expect("io").is_ok());
}

#[test]
fn settings_file_cut_at_every_offset_loads_defaults_with_flag() {
    let dir = temp_dir("cut");
    let path = dir.join("settings.bin");
    let written = Settings { warning_threshold_mm: 3.0, unit_id: 7, ..Settings::default() };
    written.save(&path).expect("save");
    let full = std::fs::read(&path).expect("read");
    let loaded = Settings::load_or(&path, Settings::default());
    assert!(!loaded.defaulted && loaded.settings == written);
    for cut in 0..full.len() {
        std::fs::write(&path, &full[..cut]).expect("write");
        let l = Settings::load_or(&path, Settings::default());
        assert!(l.defaulted && l.error.is_some(), "cut at {cut}");
        assert_eq!(l.settings, Settings::default(), "cut at {cut}");
    }
    for i in 0..full.len() {
        let mut b = full.clone();
        b[i] ^= 0x40; // one flipped bit anywhere: the CRC catches it
        std::fs::write(&path, &b).expect("write");
        assert!(Settings::load_or(&path, Settings::default()).defaulted, "flip at {i}");
    }
    let _ = std::fs::remove_file(&path);
    assert!(Settings::load_or(&path, Settings::default()).defaulted, "missing file");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sixty_four_clients_poll_without_error_or_loss() {
    let f = start(|c| c.tcp.max_connections = 80).await;
    // The "loop": a new snapshot every 5 ms; each one is internally consistent
    // (heartbeat = measurement_count, thickness = count/10 mm) so a torn read would show.
    let snap = f.snap.clone();
    let publisher = tokio::spawn(async move {
        for n in 1..=u32::MAX {
            snap.send_replace(snapshot(f64::from(n % 500) / 10.0, n));
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    });
    let deadline = Instant::now() + Duration::from_secs(3);
    let mut tasks = Vec::new();
    for _ in 0..64 {
        let addr = f.addr;
        tasks.push(tokio::spawn(async move {
            let mut ctx =
                timeout(T, tcp::connect(addr)).await.map_err(|_| "connect timeout")?.map_err(|_| "connect")?;
            let (mut ok, mut last) = (0u32, 0u32);
            while Instant::now() < deadline {
                let r = timeout(T, ctx.read_input_registers(0, INPUT_LEN)).await;
                let r = match r {
                    Ok(Ok(Ok(r))) if r.len() == usize::from(INPUT_LEN) => r,
                    _ => return Err("bad or lost response"),
                };
                let count = map::MEASUREMENT_COUNT.decode(&r).unwrap_or(-1.0) as u32;
                let hb = map::HEARTBEAT.decode(&r).unwrap_or(-1.0) as u32;
                let t = map::RADIAL_THICKNESS_MM.decode(&r).unwrap_or(-1.0);
                if hb != count % 65_536 || (t - f64::from(count % 500) / 10.0).abs() > 1e-9 || count < last {
                    return Err("inconsistent snapshot");
                }
                last = count;
                ok += 1;
                tokio::time::sleep(Duration::from_millis(2)).await;
            }
            Ok::<u32, &str>(ok)
        }));
    }
    let mut total = 0;
    for t in tasks {
        total += t.await.expect("client task").expect("client polled cleanly");
    }
    publisher.abort();
    println!("64 clients, 3 s: {total} responses ({:.0}/s), no error, no loss", f64::from(total) / 3.0);
    assert!(total >= 64 * 10, "only {total} responses");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_frames_never_stop_the_server_or_other_clients() {
    let f = start(|c| c.tcp.frame_timeout_ms = 500).await;
    // A well-behaved client polls throughout.
    let addr = f.addr;
    let stop = Instant::now() + Duration::from_secs(4);
    let poller = tokio::spawn(async move {
        let mut ctx = tcp::connect(addr).await.map_err(|_| 0u32)?;
        let mut n = 0u32;
        while Instant::now() < stop {
            match timeout(T, ctx.read_input_registers(0, INPUT_LEN)).await {
                Ok(Ok(Ok(_))) => n += 1,
                _ => return Err(n),
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        Ok(n)
    });
    let header = |len: u16| {
        let mut v = vec![0, 1, 0, 0];
        v.extend_from_slice(&len.to_be_bytes());
        v.push(1);
        v
    };
    let mut long = header(0xFFFF);
    long.extend(std::iter::repeat_n(0x04u8, 300));
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("length 0", header(0)),
        ("length 1", header(1)),
        ("length 255", [header(255), vec![4; 254]].concat()),
        ("length 0xFFFF", long),
        ("protocol id 1", vec![0, 1, 0, 1, 0, 6, 1, 4, 0, 0, 0, 1]),
        ("garbage", (0..200u32).map(|i| (i * 37 + 11) as u8).collect()),
        ("truncated", vec![0, 1, 0, 0, 0, 6, 1, 4, 0]),
    ];
    for (what, bytes) in cases {
        let mut s = TcpStream::connect(f.addr).await.expect("connect");
        let _ = s.write_all(&bytes).await;
        assert!(closed_by_server(&mut s, Duration::from_secs(2)).await, "{what}: server must drop the connection");
        assert!(good_read(f.addr).await, "{what}: server still answers");
    }
    // A PDU-level error is answered and the connection stays usable.
    let mut s = TcpStream::connect(f.addr).await.expect("connect");
    assert_eq!(raw_once(&mut s, &mbap(1, &[0x10, 0, 0, 0, 1, 1, 0])).await, Some(vec![0x90, 3]));
    assert_eq!(raw_once(&mut s, &mbap(2, &[4, 0, 8, 0, 1])).await.map(|v| v.len()), Some(4));
    // Pipelined requests in one segment: every one answered, in order.
    let burst: Vec<u8> = (0..20u16).flat_map(|i| mbap(100 + i, &[4, 0, 0, 0, 1])).collect();
    s.write_all(&burst).await.expect("write");
    for _ in 0..20 {
        assert!(read_adu(&mut s).await.is_some());
    }
    // A byte every 100 ms: dropped by the frame timeout, nobody else notices.
    let mut slow = TcpStream::connect(f.addr).await.expect("connect");
    let adu = mbap(7, &[4, 0, 0, 0, 1]);
    let mut dropped = false;
    for b in adu {
        if slow.write_all(&[b]).await.is_err() {
            dropped = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    dropped = dropped || closed_by_server(&mut slow, Duration::from_secs(2)).await;
    assert!(dropped, "slow sender is cut off by the frame timeout");
    let polled = poller.await.expect("poller task");
    assert!(matches!(polled, Ok(n) if n > 20), "the other client kept being served: {polled:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_timeout_connection_limit_and_allow_list() {
    let f = start(|c| {
        c.tcp.idle_timeout_s = 0.5;
        c.tcp.max_connections = 2;
    })
    .await;
    let mut idle = TcpStream::connect(f.addr).await.expect("connect");
    assert!(closed_by_server(&mut idle, Duration::from_secs(2)).await, "idle connection closed");
    let mut a = tcp::connect(f.addr).await.expect("a");
    let mut b = tcp::connect(f.addr).await.expect("b");
    assert!(a.read_input_registers(0, 1).await.is_ok() && b.read_input_registers(0, 1).await.is_ok());
    let mut third = TcpStream::connect(f.addr).await.expect("tcp accept happens in the kernel");
    assert!(closed_by_server(&mut third, Duration::from_secs(1)).await, "third connection rejected");
    drop(a);
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert!(good_read(f.addr).await, "a slot frees when a client leaves");
    assert!(b.read_input_registers(0, 1).await.is_ok());

    let g = start(|c| c.tcp.allow = vec!["10.9.8.7".parse().expect("ip")]).await;
    let mut s = TcpStream::connect(g.addr).await.expect("connect");
    assert!(closed_by_server(&mut s, Duration::from_secs(1)).await, "not in the allow list");
    let h = start(|c| c.tcp.allow = vec!["127.0.0.1".parse().expect("ip")]).await;
    assert!(good_read(h.addr).await, "in the allow list");
}

/// `Some(reason)` when third-party clients should be skipped; panics instead when
/// `ICESIGHT_REQUIRE_CLIENTS=1` (CI).
fn skip(reason: String) -> Option<String> {
    if std::env::var("ICESIGHT_REQUIRE_CLIENTS").as_deref() == Ok("1") {
        panic!("required client missing: {reason}");
    }
    println!("SKIP: {reason}");
    Some(reason)
}

async fn run(cmd: &str, args: Vec<String>) -> Option<std::process::Output> {
    let cmd = cmd.to_string();
    let out = tokio::task::spawn_blocking(move || std::process::Command::new(cmd).args(args).output());
    timeout(Duration::from_secs(30), out).await.ok()?.ok()?.ok()
}

/// `mbpoll` output lines `[ref]: value` as (ref, value text).
fn mbpoll_values(out: &std::process::Output) -> Vec<(u16, String)> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let (r, v) = l.trim().strip_prefix('[')?.split_once("]:")?;
            Some((r.parse().ok()?, v.trim().to_string()))
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mbpoll_reads_int16_and_float_and_writes_a_threshold() {
    if run("mbpoll", vec!["-V".into()]).await.is_none() {
        skip("mbpoll not installed (Debian package mbpoll)".into());
        return;
    }
    let f = start(|_| {}).await;
    f.snap.send_replace(snapshot(-0.4, 3)); // a negative thickness exercises int16
                                            // `c = 0`: a write (mbpoll refuses -c when writing; the values follow the host).
    let base = |t: &str, r: u16, c: u16| -> Vec<String> {
        let port = f.addr.port().to_string();
        let count = (c > 0).then(|| format!("-c{c}"));
        ["-m", "tcp", "-p", &port, "-a", "1", "-0", "-1", "-o", "2", "-t", t, "-B"]
            .iter()
            .map(|s| s.to_string())
            .chain([format!("-r{r}")])
            .chain(count)
            .chain(["127.0.0.1".to_string()])
            .collect()
    };
    let out = run("mbpoll", base("3", 6, 4)).await.expect("mbpoll runs");
    let v = mbpoll_values(&out);
    assert!(out.status.success(), "{out:?}");
    // mbpoll prints a 16-bit register as unsigned with the signed value in brackets.
    assert_eq!(v.iter().find(|(r, _)| *r == 8).map(|(_, v)| v.as_str()), Some("65532 (-4)"), "int16 thickness: {v:?}");
    assert_eq!(v.iter().find(|(r, _)| *r == 6).map(|(_, v)| v.as_str()), Some("273"), "diameter 27.3 mm: {v:?}");
    let out = run("mbpoll", base("3:float", 24, 1)).await.expect("mbpoll runs");
    let v = mbpoll_values(&out);
    let t: f64 = v.first().and_then(|(_, s)| s.parse().ok()).unwrap_or(f64::NAN);
    assert!((t + 0.4).abs() < 1e-6, "float thickness (high word first): {v:?}");
    // Write the warning threshold: unlock coil, then the holding register.
    let mut unlock = base("0", 2, 0);
    unlock.push("1".into());
    let out = run("mbpoll", unlock).await.expect("mbpoll runs");
    assert!(out.status.success(), "{out:?}");
    let mut write = base("4", 0, 0);
    write.push("72".into());
    let out = run("mbpoll", write).await.expect("mbpoll runs");
    assert!(out.status.success(), "{out:?}");
    assert_eq!(f.store.current().warning_threshold_mm, 7.2);
    let mut bad = base("4", 0, 0);
    bad.push("150".into()); // 15.0 mm > alarm threshold: refused
    let out = run("mbpoll", bad).await.expect("mbpoll runs");
    assert!(!out.status.success() || String::from_utf8_lossy(&out.stderr).contains("Illegal data value"));
    assert_eq!(f.store.current().warning_threshold_mm, 7.2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pymodbus_reads_every_block_and_gets_exceptions() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let venv = root.join(".venv/bin/python");
    let python = std::env::var("ICESIGHT_PYTHON").unwrap_or_else(|_| {
        if venv.exists() {
            venv.display().to_string()
        } else {
            "python3".into()
        }
    });
    let f = start(|_| {}).await;
    let script = root.join("tests/clients/pymodbus_check.py").display().to_string();
    let Some(out) = run(&python, vec![script, "127.0.0.1".into(), f.addr.port().to_string()]).await else {
        skip(format!("python interpreter {python} not runnable"));
        return;
    };
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    if out.status.code() == Some(77) {
        skip(format!("{python}: {stdout}"));
        return;
    }
    assert!(out.status.success(), "pymodbus check failed: {stdout} {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).expect("one JSON line");
    println!("pymodbus {}: ok", v["pymodbus"]);
    assert_eq!(v["radial_thickness_mm_f32"].as_f64(), Some(5.5));
    assert_eq!(v["count_126"], 3);
    assert_eq!(v["past_map"], 2);
    assert_eq!(v["invalid_threshold"], 3);
    assert_eq!(v["device_id"]["1"], "icesight");
    assert_eq!(v["device_id"]["2"], env!("CARGO_PKG_VERSION"));
    assert_eq!((f.store.current().warning_threshold_mm, f.store.current().alarm_threshold_mm), (5.0, 9.0));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rtu_over_a_pty_answers_own_unit_only_and_restarts() {
    use tokio_serial::{SerialPort, SerialStream};
    let (master, slave) = SerialStream::pair().expect("pty pair");
    let path = slave.name().expect("pty slave has a path");
    let dir = temp_dir("rtu");
    let (store, _) = SettingsStore::open(&dir.join("settings.bin"), Settings::default());
    let store = Arc::new(store);
    let (_snap, rx) = watch::channel(snapshot(5.5, 1));
    let (cmd_tx, _cmd_rx) = mpsc::channel(8);
    let mut cfg = ModbusConfig::default();
    cfg.tcp.enabled = false;
    cfg.rtu.enabled = true;
    cfg.rtu.path = path;
    cfg.rtu.restart_delay_ms = 100;
    let handles = ServerHandles { snapshot: rx, settings: Arc::clone(&store), commands: cmd_tx };
    let _server = Server::spawn(&cfg, handles).await.expect("server starts");
    tokio::time::sleep(Duration::from_millis(200)).await; // let it open the line

    // Line noise first: 0xFF is no function code, and after 20 dropped bytes tokio-modbus's RTU
    // server gives up with an error; the restart loop must bring it back.
    let mut master = master;
    master.write_all(&[0xFF; 64]).await.expect("noise");
    tokio::time::sleep(Duration::from_millis(500)).await;
    let short = Duration::from_millis(500);
    let mut ctx = rtu::attach_slave(master, Slave(1));
    let mut answered = None;
    for _ in 0..5 {
        if let Ok(Ok(Ok(r))) = timeout(Duration::from_secs(1), ctx.read_input_registers(0, INPUT_LEN)).await {
            answered = Some(r);
            break;
        }
    }
    let r = answered.expect("the server answers again after the noise");
    assert_eq!(map::RADIAL_THICKNESS_MM.decode(&r), Some(5.5));
    assert_eq!(
        timeout(T, ctx.read_input_registers(0, 126)).await.expect("answered").expect("io"),
        Err(ExceptionCode::IllegalDataValue)
    );
    // Another unit id: no answer.
    ctx.set_slave(Slave(2));
    assert!(timeout(short, ctx.read_input_registers(0, 1)).await.is_err(), "unit 2 must be ignored");
    // Broadcast: executed, never answered.
    ctx.set_slave(Slave(0));
    assert!(timeout(short, ctx.write_single_coil(2, true)).await.is_err(), "broadcast must not be answered");
    ctx.set_slave(Slave(1));
    let w = timeout(T, ctx.write_single_register(8, 5)).await.expect("answered").expect("io");
    assert_eq!(w, Ok(()), "broadcast unlock took effect; unit id becomes 5");
    assert_eq!(store.current().unit_id, 5);
    ctx.set_slave(Slave(5));
    let r = timeout(T, ctx.read_holding_registers(8, 1)).await.expect("answered").expect("io");
    assert_eq!(r, Ok(vec![5]), "the new unit id applies at once");
    drop(slave);
}

#[test]
fn board_sections_deserialize_into_the_configs() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("boards");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).expect("boards/").flatten() {
        let text = std::fs::read_to_string(entry.path()).expect("read board");
        let board: toml::Table = toml::from_str(&text).expect("board is TOML");
        let section = |k: &str| board.get(k).cloned().unwrap_or(toml::Value::Table(toml::Table::new()));
        let alarm: AlarmConfig = section("alarm").try_into().expect("[alarm] matches AlarmConfig");
        let modbus: ModbusConfig = section("modbus").try_into().expect("[modbus] matches ModbusConfig");
        assert!(alarm.validate().is_ok() && modbus.validate().is_ok(), "{:?}", entry.path());
        assert!(modbus.default_settings(&alarm).validate().is_ok());
        seen += 1;
    }
    assert!(seen > 0);
    let bad: Result<ModbusConfig, _> = toml::from_str("[tcp]\nprot = 502\n");
    assert!(bad.is_err(), "unknown keys are rejected");
}

/// A `MakeWriter` into a shared buffer, to read the log lines a test caused.
#[derive(Clone, Default)]
struct Captured(Arc<std::sync::Mutex<Vec<u8>>>);

impl std::io::Write for Captured {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().expect("log buffer").extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for Captured {
    type Writer = Captured;
    fn make_writer(&'a self) -> Captured {
        self.clone()
    }
}

/// Issue 17: every unlock and every settings write leaves an audit line naming who (the TCP
/// peer's address, or "rtu"), what, and the old and new value; refused writes too.
#[test]
fn unlocks_and_settings_writes_are_audited_with_who_what_old_and_new() {
    let log = Captured::default();
    let subscriber = tracing_subscriber::fmt().with_writer(log.clone()).with_ansi(false).with_max_level(tracing::Level::INFO).finish();
    tracing::subscriber::with_default(subscriber, || {
        // One thread: the server's tasks log through this thread's subscriber.
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
        rt.block_on(async {
            let f = start(|_| {}).await;
            let mut ctx = tcp::connect(f.addr).await.expect("connect");
            assert_eq!(ctx.write_single_register(0, 50).await.expect("io"), Err(ExceptionCode::IllegalFunction));
            ctx.write_single_coil(map::SETTINGS_UNLOCK.address, true).await.expect("io").expect("unlock");
            ctx.write_multiple_registers(0, &[50, 90, 5]).await.expect("io").expect("valid write");
            let local = ctx.disconnect().await;
            drop(local);
            // The RS-485 line carries no address: "rtu".
            let svc = icesight::modbus::ModbusService::new(
                ServerHandles { snapshot: f.snap.subscribe(), settings: Arc::clone(&f.store), commands: mpsc::channel(1).0 },
                icesight::modbus::ServicePolicy { read_only: false, unlock_timeout: Duration::from_secs(60) },
            );
            svc.handle_from(icesight::modbus::Origin::Rtu, Request::WriteSingleCoil(map::SETTINGS_UNLOCK.address, true)).await.expect("unlock");
            svc.handle_from(icesight::modbus::Origin::Rtu, Request::WriteSingleRegister(0, 60)).await.expect("write");
        });
    });
    let text = String::from_utf8(log.0.lock().expect("log").clone()).expect("utf-8");
    let audit: Vec<&str> = text.lines().filter(|l| l.contains("icesight::audit")).collect();
    let find = |parts: &[&str]| audit.iter().any(|l| parts.iter().all(|p| l.contains(p)));
    assert!(find(&["127.0.0.1:", "what=\"settings\"", "locked", "refused"]), "a locked write is audited:\n{text}");
    assert!(find(&["127.0.0.1:", "what=\"settings_unlock\"", "old=false", "new=true"]), "the unlock over TCP:\n{text}");
    let default = Settings::default();
    for (field, old, new) in [("warning_threshold_mm", default.warning_threshold_mm, 5.0), ("alarm_threshold_mm", default.alarm_threshold_mm, 9.0), ("hysteresis_mm", default.hysteresis_mm, 0.5)] {
        let tail = format!("what=\"{field}\" old={old} new={new}");
        assert!(audit.iter().any(|l| l.contains("127.0.0.1:") && l.ends_with(&tail)), "{tail} over TCP:\n{text}");
    }
    assert!(find(&["who=rtu", "what=\"settings_unlock\"", "new=true"]), "the unlock over RTU:\n{text}");
    assert!(audit.iter().any(|l| l.contains("who=rtu") && l.ends_with("what=\"warning_threshold_mm\" old=5 new=6")), "a write over RTU:\n{text}");
}

/// Issue 17: tokio-modbus's RTU server (which panicked on malformed frames) is not built into
/// the library: the RTU line has its own framing; only the tests take its RTU client.
#[test]
fn tokio_modbus_is_built_without_its_rtu_server() {
    let manifest: toml::Value = toml::from_str(include_str!("../Cargo.toml")).expect("Cargo.toml");
    let features = manifest["dependencies"]["tokio-modbus"]["features"].as_array().expect("features");
    let features: Vec<&str> = features.iter().filter_map(|v| v.as_str()).collect();
    assert_eq!(features, ["tcp-server"], "library features of tokio-modbus");
}
