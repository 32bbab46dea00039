//! A YUYV buffer of any length from the driver: `icesight_frames::decode_yuyv` (length, stride
//! and width checks, the buffer read in place, BT.601 YUYV → BGR with OpenCV's fixed-point
//! coefficients), what `capture::frames::decode_yuyv` runs into a `Mat`; here into a `Frame`.
//!
//! Input: `[width: u16 LE][height: u16 LE][stride: u16 LE][buffer...]`, width and height capped
//! at 1024 (the buffer must hold stride × height bytes anyway). Checks: no panic, no read past the
//! buffer; a buffer too short, a stride below 2 bytes a pixel or odd, an odd width or a zero size
//! is a `Corrupt` error and leaves the output empty; otherwise the frame is width × height 8-bit
//! BGR, and a grey input (U = V = 128) gives grey pixels.
#![no_main]

use std::cell::RefCell;

use icesight_frames::{decode_yuyv, Frame, FrameError};
use libfuzzer_sys::fuzz_target;

thread_local! {
    static OUT: RefCell<Frame> = RefCell::new(Frame::default());
}

fuzz_target!(|data: &[u8]| {
    if data.len() < 6 {
        return;
    }
    let field = |i: usize| u32::from(u16::from_le_bytes([data[i], data[i + 1]]));
    let (w, h, stride) = (field(0) % 1025, field(2) % 1025, field(4));
    let buffer = &data[6..];
    let effective = if stride == 0 { w * 2 } else { stride };
    let fits = w > 0 && h > 0 && w % 2 == 0 && effective >= w * 2 && effective % 2 == 0 && buffer.len() >= effective as usize * h as usize;
    OUT.with(|o| {
        let mut out = o.borrow_mut();
        match decode_yuyv(buffer, w, h, stride, &mut *out) {
            Ok(()) => {
                assert!(fits, "accepted {w}x{h} stride {stride} from {} bytes", buffer.len());
                assert_eq!((out.width(), out.height(), out.channels(), out.data().len()), (w, h, 3, w as usize * h as usize * 3));
                let grey = buffer.chunks(effective as usize).take(h as usize).all(|row| row[..w as usize * 2].chunks_exact(2).all(|p| p[1] == 128));
                if grey {
                    assert!(out.data().chunks_exact(3).all(|p| p[0] == p[1] && p[1] == p[2]), "grey YUYV gave colour");
                }
            }
            Err(e) => {
                assert!(!fits && matches!(e, FrameError::Corrupt(_)), "refused a good buffer {w}x{h} stride {stride} ({} bytes): {e}", buffer.len());
                assert!(out.is_empty(), "a refused buffer left a picture behind");
            }
        }
    });
});
