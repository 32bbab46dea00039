//! Capture above the ioctl layer (format negotiation, controls, MJPEG/YUYV decode, side-by-side
//! split, pairing by timestamp), the fault injector, and a real camera when one is plugged in.

use icesight::board::PixelFormat;
use icesight::capture::faulty::{Fault, Faulty, Schedule};
use icesight::capture::frames::*;
use icesight::capture::replay::Replay;
use icesight::capture::{CaptureError, FrameSource, StereoPair};
use opencv::core::{Mat, Scalar, CV_8UC3};
use opencv::prelude::*;
use std::time::Instant;

fn offer(fcc: [u8; 4], sizes: &[(u32, u32)]) -> FormatOffer {
    FormatOffer { fourcc: fcc, sizes: sizes.iter().map(|&(width, height)| SizeOffer::Discrete { width, height }).collect() }
}

#[test]
fn negotiation_prefers_the_board_format_then_the_other_at_the_same_size() {
    let both = [offer(FOURCC_YUYV, &[(640, 480), (2560, 960)]), offer(FOURCC_MJPG, &[(2560, 960), (1280, 480)])];
    let n = negotiate(&both, PixelFormat::Mjpeg, 2560, 960).expect("mjpeg offered");
    assert_eq!((n.pixel_format, n.fallback), (PixelFormat::Mjpeg, false));
    let n = negotiate(&both, PixelFormat::Mjpeg, 640, 480).expect("yuyv at that size");
    assert_eq!((n.pixel_format, n.fallback), (PixelFormat::Yuyv, true));
    let e = negotiate(&[offer(*b"GREY", &[(640, 480)])], PixelFormat::Yuyv, 640, 480).expect_err("nothing decodable");
    assert!(e.to_string().contains("GREY"), "{e}");
    assert!(negotiate(&both, PixelFormat::Mjpeg, 1920, 1080).is_err(), "the calibrated size never changes");
    let step = SizeOffer::Stepwise { min_width: 160, max_width: 3840, step_width: 16, min_height: 120, max_height: 2160, step_height: 8 };
    assert!(step.allows(2560, 960) && !step.allows(2561, 960) && !step.allows(4000, 960));
}

#[test]
fn applied_format_is_checked() {
    let n = Negotiated { pixel_format: PixelFormat::Mjpeg, width: 2560, height: 960, fallback: false };
    assert!(check_applied(&n, FOURCC_MJPG, 2560, 960).is_ok());
    assert!(matches!(check_applied(&n, FOURCC_MJPG, 1280, 480), Err(CaptureError::WrongSize { width: 1280, .. })));
    assert!(matches!(check_applied(&n, FOURCC_YUYV, 2560, 960), Err(CaptureError::Config(_))));
}

#[test]
fn exposure_and_gain_controls_are_planned_within_the_driver_ranges() {
    let all = [
        ControlOffer { id: CID_EXPOSURE_AUTO, minimum: 0, maximum: 3 },
        ControlOffer { id: CID_EXPOSURE_ABSOLUTE, minimum: 3, maximum: 2047 },
        ControlOffer { id: CID_GAIN, minimum: 0, maximum: 100 },
    ];
    let (w, notes) = plan_controls(&all, Some(10_000), Some(250));
    assert_eq!(w, vec![(CID_EXPOSURE_AUTO, EXPOSURE_MANUAL), (CID_EXPOSURE_ABSOLUTE, 100), (CID_GAIN, 100)]);
    assert_eq!(notes.len(), 1, "gain clamped: {notes:?}");
    let (w, _) = plan_controls(&all, None, None);
    assert_eq!(w, vec![(CID_EXPOSURE_AUTO, EXPOSURE_APERTURE_PRIORITY)]);
    let (w, notes) = plan_controls(&[], Some(5000), Some(3));
    assert!(w.is_empty() && notes.len() == 2, "no controls offered: {notes:?}");
}

fn test_image(w: i32, h: i32) -> Mat {
    let mut m = Mat::new_rows_cols_with_default(h, w, CV_8UC3, Scalar::new(40.0, 120.0, 200.0, 0.0)).expect("mat");
    opencv::imgproc::rectangle(&mut m, opencv::core::Rect::new(w / 4, h / 4, w / 2, h / 2), Scalar::all(250.0), -1, 8, 0).expect("draw");
    m
}

#[test]
fn mjpeg_decodes_in_place_and_bad_frames_are_typed_errors() {
    let img = test_image(320, 240);
    let mut jpg = Vec::new();
    icesight::image::encode_jpeg(&img, 95, &mut jpg).expect("encode");
    let mut out = Mat::default();
    decode_mjpeg(jpg.as_slice(), 320, 240, &mut out, "test").expect("decodes");
    let ptr = out.data();
    decode_mjpeg(jpg.as_slice(), 320, 240, &mut out, "test").expect("decodes again");
    assert_eq!(ptr, out.data(), "the output buffer is reused");
    let centre = *out.at_2d::<opencv::core::Vec3b>(120, 160).expect("px");
    assert!(centre.iter().all(|&c| c > 235), "{centre:?}");
    assert!(matches!(decode_mjpeg(jpg.as_slice(), 640, 480, &mut out, "test"), Err(CaptureError::WrongSize { width: 320, height: 240, .. })));
    let mut bad = jpg.to_vec();
    bad[..16].fill(0);
    assert!(matches!(decode_mjpeg(&bad, 320, 240, &mut out, "test"), Err(CaptureError::Corrupt { .. })));
    let mut garbage = vec![0xFF, 0xD8];
    garbage.extend(std::iter::repeat(0x55).take(500));
    assert!(matches!(decode_mjpeg(&garbage, 320, 240, &mut out, "test"), Err(CaptureError::Corrupt { .. })), "a SOI marker alone is not a JPEG");
    assert_eq!(jpeg_size(jpg.as_slice()), Some((320, 240)));
    assert_eq!(jpeg_size(&jpg.as_slice()[..3]), None, "truncated header");
}

#[test]
fn yuyv_is_wrapped_converted_and_length_checked() {
    let (w, h, stride) = (8u32, 4u32, 24u32); // 8 bytes of padding per row
    let mut bytes = vec![0u8; (stride * h) as usize];
    for row in 0..h as usize {
        for px in 0..w as usize {
            // Y = 200 on the right half, 50 on the left; U = V = 128 (no colour).
            bytes[row * stride as usize + 2 * px] = if px >= 4 { 200 } else { 50 };
            bytes[row * stride as usize + 2 * px + 1] = 128;
        }
    }
    let mut out = Mat::default();
    decode_yuyv(&bytes, w, h, stride, &mut out, "test").expect("converts");
    assert_eq!((out.cols(), out.rows(), out.channels()), (8, 4, 3));
    let l = out.at_2d::<opencv::core::Vec3b>(2, 1).expect("px")[1];
    let r = out.at_2d::<opencv::core::Vec3b>(2, 6).expect("px")[1];
    // BT.601 video range: Y 16..235 maps to 0..255.
    let expect = |y: f64| ((y - 16.0) * 255.0 / 219.0).round() as i32;
    assert!((l as i32 - expect(50.0)).abs() <= 2 && (r as i32 - expect(200.0)).abs() <= 2, "grey levels {l} {r}");
    assert!(matches!(decode_yuyv(&bytes[..40], w, h, stride, &mut out, "test"), Err(CaptureError::Corrupt { .. })));
    assert!(decode_yuyv(&bytes, w, h, 10, &mut out, "test").is_err(), "stride below 2 bytes/px");
}

/// The YUYV conversion (pure Rust, in icesight-frames) gives OpenCV's pixels exactly: every Y,
/// U and V value, sizes with and without row padding, widths that are whole 16-pair blocks and
/// widths with a tail of 1 and 15 pairs after them, against `cvtColor(COLOR_YUV2BGR_YUYV)` on the
/// same bytes.
#[test]
fn yuyv_conversion_is_opencvs_pixel_for_pixel() {
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let mut byte = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 24) as u8
    };
    for (w, h, stride) in [(256u32, 256u32, 0u32), (2, 1, 0), (640, 48, 1288), (1280, 16, 0), (18, 7, 40), (34, 3, 0), (62, 4, 128), (1282, 2, 2600)] {
        let row = if stride == 0 { w * 2 } else { stride } as usize;
        let mut bytes: Vec<u8> = (0..row * h as usize).map(|_| byte()).collect();
        if (w, h) == (256, 256) {
            // Every (Y, U) and (Y, V) pair once: row r holds Y = column, U = V = r.
            for r in 0..256usize {
                for x in 0..256usize {
                    bytes[r * 512 + 2 * x] = x as u8;
                    bytes[r * 512 + 2 * x + 1] = r as u8;
                }
            }
        }
        let mut ours = Mat::default();
        decode_yuyv(&bytes, w, h, stride, &mut ours, "test").expect("converts");
        let packed: Vec<u8> = bytes.chunks(row).flat_map(|r| r[..w as usize * 2].to_vec()).collect();
        let flat = Mat::new_rows_cols_with_data(1, packed.len() as i32, &packed).expect("wrap");
        let two = flat.reshape(2, h as i32).expect("reshape");
        let mut theirs = Mat::default();
        opencv::imgproc::cvt_color(&two, &mut theirs, opencv::imgproc::COLOR_YUV2BGR_YUYV, 0).expect("opencv");
        let diff = ours.data_bytes().expect("bytes").iter().zip(theirs.data_bytes().expect("bytes")).filter(|(a, b)| a != b).count();
        assert_eq!(diff, 0, "{w}x{h} stride {stride}: {diff} bytes differ from OpenCV");
    }
}

#[test]
fn side_by_side_frames_split_into_two_eyes() {
    let mut frame = Mat::new_rows_cols_with_default(6, 10, CV_8UC3, Scalar::all(10.0)).expect("mat");
    opencv::imgproc::rectangle(&mut frame, opencv::core::Rect::new(5, 0, 5, 6), Scalar::all(200.0), -1, 8, 0).expect("draw");
    let (mut l, mut r) = (Mat::default(), Mat::default());
    split_side_by_side(&frame, &mut l, &mut r).expect("splits");
    assert_eq!((l.cols(), l.rows(), r.cols()), (5, 6, 5));
    assert!(l.is_continuous() && r.is_continuous());
    assert_eq!(opencv::core::mean(&l, &opencv::core::no_array()).expect("mean")[0], 10.0);
    assert_eq!(opencv::core::mean(&r, &opencv::core::no_array()).expect("mean")[0], 200.0);
    let odd = Mat::new_rows_cols_with_default(6, 9, CV_8UC3, Scalar::all(0.0)).expect("mat");
    assert!(matches!(split_side_by_side(&odd, &mut l, &mut r), Err(CaptureError::WrongSize { .. })));
}

#[test]
fn two_devices_pair_by_timestamp_within_the_tolerance() {
    assert_eq!(pair_action(1_000_000, 1_004_000, 5_000), PairAction::Pair);
    assert_eq!(pair_action(1_000_000, 1_066_000, 5_000), PairAction::NextLeft);
    assert_eq!(pair_action(1_066_000, 1_000_000, 5_000), PairAction::NextRight);
    // The right camera started one frame (66.7 ms at 15 frames/s) later: one more left frame pairs.
    let mut left = [1_066_700i64, 1_133_400].into_iter();
    let skew = pair_streams(1_000_000, 1_068_000, 5_000, || left.next().ok_or(CaptureError::EndOfStream), || Err(CaptureError::EndOfStream)).expect("pairs");
    assert_eq!(skew, -1_300);
    // Free-running at different rates never lines up within 1 ms: Unpaired, not a wrong pair.
    let (mut tl, mut tr) = (0i64, 30_000i64);
    let e = pair_streams(0, 30_000, 1_000, || { tl += 66_000; Ok(tl) }, || { tr += 50_000; Ok(tr) }).expect_err("never pairs");
    assert!(matches!(e, CaptureError::Unpaired { tolerance_ms: 1, .. }), "{e}");
    // A device error while pairing is passed on.
    let e = pair_streams(0, 100_000, 1_000, || Err(CaptureError::Timeout { ms: 2000 }), || Ok(0)).expect_err("timeout");
    assert!(matches!(e, CaptureError::Timeout { ms: 2000 }));
}

fn fixtures_replay() -> Replay {
    Replay::open(&crate::common::fixtures(), false).expect("fixtures")
}

#[test]
fn faulty_source_injects_each_fault_on_schedule() {
    let schedule = Schedule::new()
        .at(1, Fault::Drop)
        .at(2, Fault::Timeout { ms: 50 })
        .at(3, Fault::CorruptJpeg)
        .at(4, Fault::WrongSize { width: 64, height: 48 })
        .at(5, Fault::Vanish { attempts: 3 });
    let mut src = Faulty::new(fixtures_replay(), schedule);
    let mut pair = StereoPair::default();
    src.next_into(&mut pair).expect("call 0 is clean");
    assert_eq!(pair.sequence, 1);
    src.next_into(&mut pair).expect("a drop still delivers the following pair");
    assert_eq!(pair.sequence, 3, "one pair was lost");
    let t = Instant::now();
    assert!(matches!(src.next_into(&mut pair), Err(CaptureError::Timeout { ms: 50 })));
    assert!(t.elapsed().as_millis() >= 50, "a timeout blocks like a camera");
    assert!(matches!(src.next_into(&mut pair), Err(CaptureError::Corrupt { .. })));
    src.next_into(&mut pair).expect("a wrong-size frame is delivered unchecked");
    assert_eq!((pair.left.cols(), pair.left.rows()), (64, 48));
    assert!(matches!(src.next_into(&mut pair), Err(CaptureError::Disconnected { .. })));
    assert!(src.reopen().is_err() && src.vanished(), "still gone");
    assert!(src.next_into(&mut pair).is_err());
    assert!(!src.vanished(), "three failed calls, then back");
    src.reopen().expect("reopens");
    src.next_into(&mut pair).expect("delivers again");
    assert_eq!((pair.left.cols(), pair.left.rows()), (1280, 960));
    let inj = src.injected();
    assert_eq!((inj.faults, inj.vanished_calls), (5, 3));
}

#[test]
fn a_real_camera_streams_when_one_is_plugged_in() {
    let Some(dev) = (0..8).map(|i| std::path::PathBuf::from(format!("/dev/video{i}"))).find(|p| p.exists()) else {
        eprintln!("SKIP a_real_camera_streams_when_one_is_plugged_in: no /dev/video* on this machine");
        return;
    };
    #[cfg(all(feature = "v4l", target_os = "linux"))]
    {
        let board = icesight::board::Board::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("boards/rpi4-usb-sbs.toml")).expect("board");
        let mut cam = board.camera.clone();
        cam.devices = vec![dev.clone()];
        match icesight::capture::v4l::V4lSource::open(&cam) {
            Ok(mut src) => {
                let mut pair = StereoPair::default();
                let r = src.next_into(&mut pair);
                eprintln!("{}: {r:?}, eyes {}x{}", dev.display(), pair.left.cols(), pair.left.rows());
                if r.is_ok() {
                    assert_eq!((pair.left.cols() as u32, pair.left.rows() as u32), cam.eye_size());
                }
            }
            // A camera of another model need not offer the board's format: say so, do not fail.
            Err(e) => eprintln!("SKIP {}: not the board's camera: {e}", dev.display()),
        }
    }
}
