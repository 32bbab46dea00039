//! A YUYV buffer of any length from the driver: `capture::frames::decode_yuyv` (length and
//! stride checks, the buffer wrapped without a copy, OpenCV's YUYV → BGR).
//!
//! Input: `[width: u16 LE][height: u16 LE][stride: u16 LE][buffer...]`, width and height capped
//! at 1024 (the buffer must hold stride × height bytes anyway). Checks: no panic, no read past the
//! buffer (AddressSanitizer); a buffer too short, a stride below 2 bytes a pixel or odd, or a zero
//! size is a `Corrupt` error; otherwise the frame is width × height 8-bit BGR.
#![no_main]

use icesight::capture::frames::decode_yuyv;
use icesight::capture::CaptureError;
use libfuzzer_sys::fuzz_target;
use opencv::core::{Mat, CV_8UC3};
use opencv::prelude::*;

fuzz_target!(|data: &[u8]| {
    if data.len() < 6 {
        return;
    }
    let field = |i: usize| u32::from(u16::from_le_bytes([data[i], data[i + 1]]));
    let (w, h, stride) = (field(0) % 1025, field(2) % 1025, field(4));
    let buffer = &data[6..];
    let mut out = Mat::default();
    let effective = if stride == 0 { w * 2 } else { stride };
    let fits = w > 0 && h > 0 && effective >= w * 2 && effective % 2 == 0 && buffer.len() >= effective as usize * h as usize;
    match decode_yuyv(buffer, w, h, stride, &mut out, "fuzz") {
        Ok(()) => {
            assert!(fits, "accepted {w}x{h} stride {stride} from {} bytes", buffer.len());
            assert_eq!((out.cols(), out.rows(), out.typ()), (w as i32, h as i32, CV_8UC3));
        }
        Err(e) => assert!(!fits && matches!(e, CaptureError::Corrupt { .. }), "refused a good buffer {w}x{h} stride {stride} ({} bytes): {e}", buffer.len()),
    }
});
