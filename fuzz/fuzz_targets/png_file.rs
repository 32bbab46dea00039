//! A PNG file alone (a stored pair, a diagnostics picture): `image::decode` through the png crate,
//! then `image::encode_png` and back.
//!
//! Input: `[flags][file bytes]`. Bit 0: grey instead of colour; bit 1: the fast encoder. Files
//! whose header claims more than 1024×1024 are skipped (`image::dimensions` first; the decoder's
//! own limit is tested in the library). Checks: no panic, hang or runaway memory; a failed decode
//! leaves the output empty; a decoded image is the header's size, 8-bit BGR or grey, and encoding
//! it and decoding again gives the same pixels.
#![no_main]

use std::cell::RefCell;

use icesight::image::{self, Mode, PngCompression};
use libfuzzer_sys::fuzz_target;
use opencv::core::{Mat, CV_8UC1, CV_8UC3};
use opencv::prelude::*;

thread_local! {
    static BUFS: RefCell<(Mat, Mat, Vec<u8>)> = RefCell::new((Mat::default(), Mat::default(), Vec::new()));
}

fuzz_target!(|data: &[u8]| {
    let Some((&flags, file)) = data.split_first() else { return };
    let Ok((w, h)) = image::dimensions(file) else { return };
    if w > 1024 || h > 1024 {
        return;
    }
    let (mode, typ) = if flags & 1 == 0 { (Mode::Colour, CV_8UC3) } else { (Mode::Grey, CV_8UC1) };
    let compression = if flags & 2 == 0 { PngCompression::Small } else { PngCompression::Fast };
    BUFS.with(|b| {
        let (out, again, bytes) = &mut *b.borrow_mut();
        if image::decode(file, mode, out).is_err() {
            assert!(out.empty(), "a failed decode left a picture behind");
            return;
        }
        assert_eq!((out.cols(), out.rows(), out.typ()), (w as i32, h as i32, typ), "decoded image");
        image::encode_png(out, compression, bytes).expect("a decoded image encodes");
        image::decode(bytes, mode, again).expect("what we wrote decodes");
        assert_eq!(out.data_bytes().expect("bytes"), again.data_bytes().expect("bytes"), "round trip changed pixels");
    });
});
