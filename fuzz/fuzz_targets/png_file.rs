//! A PNG file alone (a stored pair, a diagnostics picture): `icesight_frames::decode` through the
//! png crate (what `image::decode` runs into a `Mat`; here into a `Frame`), then `encode_png` and
//! back.
//!
//! Input: `[flags][file bytes]`. Bit 0: grey instead of colour; bit 1: the fast encoder. Files
//! whose header claims more than 1024×1024 are skipped (`dimensions` first; the decoder's own
//! limit is tested in the library). Checks: no panic, hang or runaway memory; a failed decode
//! leaves the output empty; a decoded image is the header's size, 8-bit BGR or grey, and encoding
//! it and decoding again gives the same pixels.
#![no_main]

use std::cell::RefCell;

use icesight_frames::{decode, dimensions, encode_png, Frame, Mode, PngCompression};
use libfuzzer_sys::fuzz_target;

thread_local! {
    static BUFS: RefCell<(Frame, Frame, Vec<u8>)> = RefCell::new((Frame::default(), Frame::default(), Vec::new()));
}

fuzz_target!(|data: &[u8]| {
    let Some((&flags, file)) = data.split_first() else { return };
    let Ok((w, h)) = dimensions(file) else { return };
    if w > 1024 || h > 1024 {
        return;
    }
    let mode = if flags & 1 == 0 { Mode::Colour } else { Mode::Grey };
    let compression = if flags & 2 == 0 { PngCompression::Small } else { PngCompression::Fast };
    BUFS.with(|b| {
        let (out, again, bytes) = &mut *b.borrow_mut();
        if decode(file, mode, out).is_err() {
            assert!(out.is_empty(), "a failed decode left a picture behind");
            return;
        }
        assert_eq!((out.width(), out.height(), out.channels()), (w, h, mode.channels()), "decoded image");
        encode_png(w, h, out.channels(), out.data(), compression, bytes).expect("a decoded image encodes");
        decode(bytes, mode, again).expect("what we wrote decodes");
        assert_eq!(out.data(), again.data(), "round trip changed pixels");
    });
});
