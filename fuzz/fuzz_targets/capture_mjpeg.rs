//! The camera's MJPEG frame alone: `capture::frames::decode_mjpeg` (header walk, size check,
//! TurboJPEG into the reused BGR frame) and `image::decode` as grey, on arbitrary bytes.
//!
//! Input: `[flags][frame bytes]`. Bit 0 of flags: also decode as grey. The expected size is the
//! frame's own header size (as a camera negotiated it), capped at 1024×1024 so that one input stays
//! fast; bit 1 asks for another size instead, which must be a `WrongSize` error. Checks: no panic,
//! hang or runaway memory; a frame that decodes is exactly the size asked, 8-bit BGR; a frame that
//! fails leaves no picture (the output is empty), never the previous frame, unless the decoder
//! read another size than the header walk found (then a `WrongSize` error).
#![no_main]

use std::cell::RefCell;

use icesight::capture::frames::{decode_mjpeg, jpeg_size};
use icesight::capture::CaptureError;
use icesight::image::{self, Mode};
use libfuzzer_sys::fuzz_target;
use opencv::core::{Mat, CV_8UC1, CV_8UC3};
use opencv::prelude::*;

thread_local! {
    // Reused across inputs, as the capture thread reuses its frame.
    static OUT: RefCell<Mat> = RefCell::new(Mat::default());
}

fuzz_target!(|data: &[u8]| {
    let Some((&flags, frame)) = data.split_first() else { return };
    let Some((w, h)) = jpeg_size(frame) else {
        assert!(OUT.with(|o| decode_mjpeg(frame, 64, 48, &mut o.borrow_mut(), "fuzz")).is_err(), "no frame header, yet decoded");
        return;
    };
    if w > 1024 || h > 1024 {
        return;
    }
    OUT.with(|o| {
        let mut out = o.borrow_mut();
        if flags & 2 != 0 {
            let r = decode_mjpeg(frame, w + 1, h, &mut out, "fuzz");
            assert!(matches!(r, Err(CaptureError::WrongSize { .. })), "another size must be refused: {r:?}");
            return;
        }
        match decode_mjpeg(frame, w, h, &mut out, "fuzz") {
            Ok(()) => assert_eq!((out.cols(), out.rows(), out.typ()), (w as i32, h as i32, CV_8UC3), "decoded frame"),
            // The decoder read another size than our header walk: refused, whatever it decoded.
            Err(CaptureError::WrongSize { .. }) if !out.empty() => assert_ne!((out.cols(), out.rows()), (w as i32, h as i32)),
            Err(e) => assert!(out.empty(), "a failed decode left a picture behind: {e}"),
        }
        if flags & 1 != 0 {
            match image::decode(frame, Mode::Grey, &mut out) {
                Ok(()) => assert_eq!((out.cols(), out.rows(), out.typ()), (w as i32, h as i32, CV_8UC1), "decoded grey"),
                Err(_) => assert!(out.empty(), "a failed decode left a picture behind"),
            }
        }
    });
});
