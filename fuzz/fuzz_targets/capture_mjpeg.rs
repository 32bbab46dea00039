//! The camera's MJPEG frame alone: `icesight_frames::decode_mjpeg` (header walk, size check,
//! TurboJPEG into the frame reused across inputs) and `decode` as grey, on arbitrary bytes. The
//! same code icesight runs with an OpenCV `Mat` as the buffer (`capture::frames::decode_mjpeg`);
//! here the buffer is a plain `Frame`, so the target needs no OpenCV.
//!
//! Input: `[flags][frame bytes]`. Bit 0 of flags: also decode as grey. The expected size is the
//! frame's own header size (as a camera negotiated it), capped at 1024×1024 so that one input stays
//! fast; bit 1 asks for another size instead, which must be a `WrongSize` error. Checks: no panic,
//! hang or runaway memory; a frame that decodes is exactly the size asked, 8-bit BGR; a frame that
//! fails leaves no picture (the output is empty), never the previous frame.
#![no_main]

use std::cell::RefCell;

use icesight_frames::{decode, decode_mjpeg, jpeg_size, Frame, FrameError, Mode};
use libfuzzer_sys::fuzz_target;

thread_local! {
    // Reused across inputs, as the capture thread reuses its frame.
    static OUT: RefCell<Frame> = RefCell::new(Frame::default());
}

fuzz_target!(|data: &[u8]| {
    let Some((&flags, frame)) = data.split_first() else { return };
    OUT.with(|o| {
        let mut out = o.borrow_mut();
        let shape = |f: &Frame| (f.width(), f.height(), f.channels(), f.data().len());
        let Some((w, h)) = jpeg_size(frame) else {
            assert!(decode_mjpeg(frame, 64, 48, &mut *out).is_err(), "no frame header, yet decoded");
            assert!(out.is_empty(), "a refused frame left a picture behind");
            return;
        };
        if w > 1024 || h > 1024 {
            return;
        }
        if flags & 2 != 0 {
            let r = decode_mjpeg(frame, w + 1, h, &mut *out);
            assert!(matches!(r, Err(FrameError::WrongSize { .. })), "another size must be refused: {r:?}");
            assert!(out.is_empty(), "a refused frame left a picture behind");
            return;
        }
        match decode_mjpeg(frame, w, h, &mut *out) {
            Ok(()) => assert_eq!(shape(&out), (w, h, 3, w as usize * h as usize * 3), "decoded frame"),
            Err(e) => assert!(out.is_empty(), "a failed decode left a picture behind: {e}"),
        }
        if flags & 1 != 0 {
            match decode(frame, Mode::Grey, &mut *out) {
                Ok(()) => assert_eq!((out.channels(), out.data().len()), (1, out.width() as usize * out.height() as usize), "decoded grey"),
                Err(_) => assert!(out.is_empty(), "a failed decode left a picture behind"),
            }
        }
    });
});
