//! Regression tests for what fuzzing (`fuzz/`) and the security review caught, one per finding,
//! named after it. Inputs found by a fuzzer are kept here as literal bytes.

use std::sync::Arc;
use std::time::Duration;

use icesight::modbus::{ModbusConfig, RegisterSnapshot, Server, ServerHandles};
use icesight::settings::{Settings, SettingsStore};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::{mpsc, watch};
use tokio::time::timeout;
use tokio_serial::{SerialPort, SerialStream};

const MODBUS_CRC: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_MODBUS);

/// `unit pdu crc` as sent on the line (CRC low byte first).
fn rtu_frame(unit: u8, pdu: &[u8]) -> Vec<u8> {
    let mut f = vec![unit];
    f.extend_from_slice(pdu);
    let crc = MODBUS_CRC.checksum(&f);
    f.extend_from_slice(&crc.to_le_bytes());
    f
}

/// An RTU server on a pty whose restart delay (10 s) is longer than any wait below, so a server
/// that stopped (error or panic) shows as a missing answer. Returns the master side.
async fn rtu_server() -> (SerialStream, SerialStream, Server) {
    let (master, slave) = SerialStream::pair().expect("pty pair");
    let (_snap, rx) = watch::channel(RegisterSnapshot::empty());
    let (cmd_tx, _cmd_rx) = mpsc::channel(8);
    let store = Arc::new(SettingsStore::in_memory(Settings::default()));
    let mut cfg = ModbusConfig::default();
    cfg.tcp.enabled = false;
    cfg.rtu.enabled = true;
    cfg.rtu.path = slave.name().expect("pty slave has a path");
    cfg.rtu.restart_delay_ms = 10_000;
    let handles = ServerHandles { snapshot: rx, settings: store, commands: cmd_tx };
    let server = Server::spawn(&cfg, handles).await.expect("server starts");
    tokio::time::sleep(Duration::from_millis(200)).await; // let it open the line
    (master, slave, server)
}

/// Send `frame`, read `len` answer bytes (or `None` after 2 s).
async fn rtu_exchange(master: &mut SerialStream, frame: &[u8], len: usize) -> Option<Vec<u8>> {
    master.write_all(frame).await.ok()?;
    let mut buf = vec![0u8; len];
    timeout(Duration::from_secs(2), master.read_exact(&mut buf)).await.ok()?.ok()?;
    Some(buf)
}

/// A read of input register 0 is answered: the server is still running.
async fn rtu_alive(master: &mut SerialStream) -> bool {
    let answer = rtu_exchange(master, &rtu_frame(1, &[0x04, 0, 0, 0, 1]), 7).await;
    answer.is_some_and(|a| a[..3] == [1, 0x04, 2])
}

/// tokio-modbus 0.17's RTU request decoder unpacks `quantity` coils from `byte count` bytes
/// without comparing them (`decode_packed_coils` indexes `bytes[i / 8]`): FC 15 with quantity
/// 0xFFFF and no data bytes panicked the RTU server task in release builds too, so any device
/// on the RS-485 line could silence the server for `restart_delay_ms` with one 9-byte frame.
/// Same root cause as slowtec/tokio-modbus#298 (client side).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rtu_write_multiple_coils_quantity_beyond_its_bytes_is_answered_not_a_panic() {
    let (mut master, _slave, _server) = rtu_server().await;
    let frame = rtu_frame(1, &[0x0F, 0, 0, 0xFF, 0xFF, 0]);
    let answer = rtu_exchange(&mut master, &frame, 5).await;
    assert_eq!(answer.as_deref().map(|a| &a[..3]), Some(&[1, 0x8F, 0x03][..]), "exception 03, not silence");
    assert!(rtu_alive(&mut master).await, "the RTU server still answers");
}

/// A well-framed request with a malformed PDU (FC 5 with a coil value other than 0x0000/0xFF00)
/// stopped tokio-modbus's RTU server ("unrecoverable"); on TCP it is exception 03, and now on
/// RTU as well.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rtu_malformed_pdu_is_an_exception_not_a_server_restart() {
    let (mut master, _slave, _server) = rtu_server().await;
    let answer = rtu_exchange(&mut master, &rtu_frame(1, &[0x05, 0, 2, 0x12, 0x34]), 5).await;
    assert_eq!(answer.as_deref().map(|a| &a[..3]), Some(&[1, 0x85, 0x03][..]));
    assert!(rtu_alive(&mut master).await, "the RTU server still answers");
}

/// tokio-modbus's RTU server gave up after 20 undecodable bytes: 64 bytes of line noise (a
/// miswired or chattering RS-485 device) stopped it until the restart delay. Noise is now
/// skipped byte by byte and the next good frame is answered at once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rtu_line_noise_never_stops_the_server() {
    let (mut master, _slave, _server) = rtu_server().await;
    master.write_all(&[0xFF; 64]).await.expect("noise");
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(rtu_alive(&mut master).await, "answered right after the noise");
}

/// Writes the seed corpora under `fuzz/corpus/<target>/` from the project's own files and
/// encoders (fixtures' calibrations, the boards, settings and calibrations as the code writes
/// them, Modbus frames, tiny PNG/JPEG pairs rendered by the scene generator). Not a check: run
/// it when a format changes, `cargo test --release --test tests fuzz_regressions::write_fuzz_seed_corpus -- --ignored`.
#[test]
#[ignore]
fn write_fuzz_seed_corpus() {
    use icesight::board::Board;
    use icesight::calib::{encode_compact, to_filestorage, StereoCalib};
    use opencv::prelude::*;
    use std::path::{Path, PathBuf};

    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let put = |target: &str, name: &str, bytes: &[u8]| {
        let dir: PathBuf = root.join("fuzz/corpus").join(target);
        std::fs::create_dir_all(&dir).expect("corpus dir");
        std::fs::write(dir.join(name), bytes).expect("write seed");
    };
    // Odd mode byte: the target appends the CRC itself (see fuzz_targets/settings.rs).
    let without_crc = |b: &[u8]| [&[1u8][..], &b[..b.len() - 4]].concat();

    // Calibrations: the fixtures' files as they are, and what we write.
    let mut calibs = Vec::new();
    for folder in ["fixtures", "calib"] {
        let Ok(rigs) = std::fs::read_dir(root.join(folder)) else { continue };
        for rig in rigs.flatten() {
            let path = rig.path().join("calib.yml");
            let Ok(bytes) = std::fs::read(&path) else { continue };
            let rig = rig.file_name().to_string_lossy().to_string();
            put("calib_yaml", &format!("{rig}.yml"), &bytes);
            calibs.push((rig, StereoCalib::load(&path).expect("calibration in the repository loads")));
        }
    }
    let scene_cfg = {
        let mut c = icesight::synth::SceneConfig::preset(icesight::synth::Preset::Lab, 1);
        c.width = 160;
        c.height = 120;
        c.focal_px = 162.0;
        c
    };
    let scene = icesight::synth::render(&scene_cfg).expect("render");
    calibs.push(("synth-160".into(), scene.calib.clone()));
    for (name, c) in &calibs {
        put("calib_yaml", &format!("{name}-written.yml"), to_filestorage(c).as_bytes());
        let bin = encode_compact(c).expect("compact");
        put("calib_compact", &format!("{name}.bin"), &[&[0u8][..], &bin].concat());
        put("calib_compact", &format!("{name}-nocrc.bin"), &without_crc(&bin));
    }

    // Boards: each board merged with what it inherits, as one self-contained file.
    for entry in std::fs::read_dir(root.join("boards")).expect("boards/").flatten() {
        let path = entry.path();
        put("board", &entry.file_name().to_string_lossy(), &std::fs::read(&path).expect("board"));
        if let Ok(b) = Board::load(&path) {
            let text = toml::to_string(&b).expect("board serialises");
            put("board", &format!("merged-{}", entry.file_name().to_string_lossy()), text.as_bytes());
        }
    }

    // Settings as the code writes them.
    let d = Settings::default();
    for (name, s) in [
        ("default", d),
        ("site", Settings { warning_threshold_mm: 3.0, alarm_threshold_mm: 12.5, unit_id: 7, measurement_interval_s: 600, ..d }),
    ] {
        let b = s.encode().expect("encode");
        put("settings", &format!("{name}.bin"), &[&[0u8][..], &b].concat());
        put("settings", &format!("{name}-nocrc.bin"), &without_crc(&b));
    }

    // Modbus requests (PDUs), framed as MBAP for TCP and as RTU frames.
    let pdus: Vec<(&str, Vec<u8>)> = vec![
        ("read-input-all", vec![0x04, 0, 0, 0, 46]),
        ("read-input-float", vec![0x04, 0, 20, 0, 2]),
        ("read-holding", vec![0x03, 0, 0, 0, 9]),
        ("read-coils", vec![0x01, 0, 0, 0, 3]),
        ("read-discrete", vec![0x02, 0, 0, 0, 10]),
        ("unlock", vec![0x05, 0, 2, 0xFF, 0x00]),
        ("write-threshold", vec![0x06, 0, 0, 0, 50]),
        ("write-multiple", vec![0x10, 0, 0, 0, 2, 4, 0, 40, 0, 110]),
        ("write-coils", vec![0x0F, 0, 0, 0, 3, 1, 0b101]),
        ("device-id", vec![0x2B, 0x0E, 1, 0]),
        ("bad-coil-quantity", vec![0x0F, 0, 0, 0xFF, 0xFF, 0]),
        ("unknown-function", vec![0x41]),
    ];
    let mbap = |tid: u16, pdu: &[u8]| {
        let mut v = tid.to_be_bytes().to_vec();
        v.extend_from_slice(&[0, 0]);
        v.extend_from_slice(&((pdu.len() + 1) as u16).to_be_bytes());
        v.push(1);
        v.extend_from_slice(pdu);
        v
    };
    for (i, (name, pdu)) in pdus.iter().enumerate() {
        put("modbus_tcp", name, &[&[0u8][..], &mbap(i as u16, pdu)].concat());
        put("modbus_rtu", name, &[&[0u8][..], &rtu_frame(1, pdu)].concat());
    }
    // An unlock followed by a settings write, in one stream (also read-only mode, and split reads on RTU).
    let session: Vec<&Vec<u8>> = [5, 7, 1].iter().map(|&i| &pdus[i].1).collect();
    let tcp: Vec<u8> = session.iter().enumerate().flat_map(|(i, p)| mbap(i as u16, p)).collect();
    let rtu: Vec<u8> = session.iter().flat_map(|p| rtu_frame(1, p)).collect();
    put("modbus_tcp", "unlock-write-read", &[&[0u8][..], &tcp].concat());
    put("modbus_tcp", "unlock-write-read-ro", &[&[1u8][..], &tcp].concat());
    put("modbus_rtu", "unlock-write-read", &[&[0u8][..], &rtu].concat());
    put("modbus_rtu", "unlock-write-read-split", &[&[0x31u8][..], &rtu].concat());
    put("modbus_rtu", "broadcast-and-other-unit", &[&[0u8][..], &rtu_frame(0, &pdus[5].1), &rtu_frame(2, &pdus[0].1)].concat());

    // Image pairs: the 160x120 synthetic scene as PNG and JPEG, colour and grey.
    let encode = |m: &Mat, ext: &str| {
        let mut buf = Vec::new();
        match ext {
            ".png" => icesight::image::encode_png(m, icesight::image::PngCompression::Fast, &mut buf).expect("encode PNG"),
            _ => icesight::image::encode_jpeg(m, 95, &mut buf).expect("encode JPEG"),
        }
        buf
    };
    let pair = |flags: u8, l: &[u8], r: &[u8]| {
        let mut v = vec![flags];
        v.extend_from_slice(&(l.len() as u16).to_le_bytes());
        v.extend_from_slice(l);
        v.extend_from_slice(r);
        v
    };
    let (lp, rp) = (encode(&scene.left, ".png"), encode(&scene.right, ".png"));
    let (lj, rj) = (encode(&scene.left, ".jpg"), encode(&scene.right, ".jpg"));
    put("image_pipeline", "synth-png-calibrated", &pair(0x20 | (4 << 2), &lp, &rp));
    put("image_pipeline", "synth-png-raw-orb", &pair(0, &lp, &rp));
    put("image_pipeline", "synth-jpg-grey-calibrated", &pair(0x21, &lj, &rj));
    put("image_pipeline", "synth-jpg-unchanged-sift", &pair(0x02 | (1 << 2), &lj, &rj));
    let mut tiny = Mat::default();
    opencv::imgproc::resize(&scene.left, &mut tiny, opencv::core::Size::new(16, 12), 0.0, 0.0, opencv::imgproc::INTER_AREA).expect("resize");
    put("image_pipeline", "tiny-png", &pair(0x20, &encode(&tiny, ".png"), &[]));
}

/// Found by the `png_file` target (issue 17): an indexed PNG whose PLTE is 49 bytes (16 entries
/// and one byte) made the png crate 0.18.1 panic expanding the palette (`create_rgba_palette`,
/// index out of range) instead of returning an error; a tRNS with more entries than the palette
/// panics the same way. Both are refused now, as libpng refuses them ("invalid").
#[test]
fn png_palette_not_whole_entries_or_short_of_trns_is_an_error_not_a_panic() {
    use icesight::image::{decode, ImageError, Mode};
    let plte_49: &[u8] = &[
        0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48, 0x44, 0x52, 0x00, 0x00, 0x00, 0x25, 0x00, 0x00, 0x00, 0x17,
        0x04, 0x03, 0x00, 0x00, 0x00, 0x7e, 0x02, 0x9b, 0x96, 0x00, 0x00, 0x00, 0x31, 0x50, 0x4c, 0x54, 0x45, 0x00, 0xff, 0x00, 0x10, 0xef, 0x07, 0x20,
        0xdf, 0x0e, 0x30, 0xce, 0x15, 0x40, 0x1c, 0xbf, 0xe1, 0x23, 0x50, 0xaf, 0x60, 0x9f, 0x2a, 0x70, 0x8f, 0x31, 0x80, 0x7f, 0x38, 0x90, 0x6f, 0x3f,
        0xa0, 0x5f, 0x46, 0xb0, 0x4f, 0x4d, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x65, 0x62, 0xf0, 0x0f, 0x69, 0xa9, 0xe2, 0x1a, 0x29, 0x00, 0x00,
        0x00, 0x04, 0x74, 0x52, 0xb2, 0xac, 0xff, 0x7f, 0x00, 0xf8, 0xa0, 0x1b, 0x15, 0xcb, 0x00, 0x00, 0x00, 0x61, 0x49, 0x44, 0x41, 0x54, 0x78, 0x9c,
        0xc5, 0x90, 0xd1, 0x0d, 0x80, 0x40, 0x08, 0x43, 0x25, 0x74, 0x01, 0xd2, 0xfd, 0x77, 0x35, 0xa0, 0x3d, 0xab, 0x0e, 0x70, 0x7c, 0x90, 0x5c, 0x7b,
        0x4d, 0x5f, 0xc0, 0xc1, 0x9e, 0xf4, 0x85, 0xea, 0x89, 0xd9, 0x59, 0xd7, 0xe0, 0x79, 0x8d, 0xc1, 0x7c, 0x69, 0xbd, 0x18, 0xfa, 0xb7, 0xa2, 0x1c,
        0x03, 0x1e, 0x65, 0x7d, 0xb4, 0x6c, 0x29, 0xd4, 0x71, 0x47, 0x29, 0x17, 0x2b, 0xca, 0xfa, 0x69, 0xc6, 0x09, 0xe3, 0x52, 0x02, 0xc6, 0xa5, 0x32,
        0x18, 0x97, 0xca, 0x60, 0x5c, 0x32, 0x60, 0x5c, 0x32, 0x60, 0x5c, 0xe2, 0x84, 0x71, 0x89, 0x73, 0xd7, 0xfd, 0x4e, 0xfa, 0x67, 0x19, 0x69, 0x2b,
        0x30, 0x1d, 0xbf, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82,
    ];
    // A 1×1 indexed PNG, one palette entry, two tRNS entries (chunk CRCs computed here).
    let chunk = |kind: &[u8], body: &[u8]| {
        let mut c = (body.len() as u32).to_be_bytes().to_vec();
        c.extend_from_slice(kind);
        c.extend_from_slice(body);
        c.extend_from_slice(&crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(&c[4..]).to_be_bytes());
        c
    };
    let mut long_trns = vec![0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];
    long_trns.extend(chunk(b"IHDR", &[0, 0, 0, 1, 0, 0, 0, 1, 8, 3, 0, 0, 0]));
    long_trns.extend(chunk(b"PLTE", &[10, 20, 30]));
    long_trns.extend(chunk(b"tRNS", &[255, 0]));
    long_trns.extend(chunk(b"IDAT", &[0x78, 0x9c, 0x63, 0x60, 0x00, 0x00, 0x00, 0x02, 0x00, 0x01]));
    long_trns.extend(chunk(b"IEND", &[]));
    let mut out = opencv::core::Mat::default();
    for (name, file) in [("PLTE of 49 bytes", plte_49), ("tRNS of 2 for 1 entry", &long_trns[..])] {
        for mode in [Mode::Colour, Mode::Grey] {
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| decode(file, mode, &mut out)));
            let r = r.unwrap_or_else(|_| panic!("{name} ({mode:?}): the decoder panicked"));
            assert!(matches!(r, Err(ImageError::Corrupt { format: "PNG", .. })), "{name} ({mode:?}): {r:?}");
        }
    }
    // The same file with a whole palette and one tRNS entry decodes.
    let fine: Vec<u8> = long_trns.clone();
    let at = fine.windows(4).position(|w| w == b"tRNS").expect("tRNS") - 4;
    let mut fine = fine[..at].to_vec();
    fine.extend(chunk(b"tRNS", &[255]));
    fine.extend(chunk(b"IDAT", &[0x78, 0x9c, 0x63, 0x60, 0x00, 0x00, 0x00, 0x02, 0x00, 0x01]));
    fine.extend(chunk(b"IEND", &[]));
    decode(&fine, Mode::Colour, &mut out).expect("a valid indexed PNG");
    use opencv::prelude::*;
    assert_eq!(out.data_bytes().expect("bytes"), &[30, 20, 10], "BGR of the one entry");
}
