//! A PNG file alone (a stored pair, a diagnostics picture): `icesight_frames::Decoder` (kept
//! across inputs, as the replay keeps it: its inflater and row buffers reused, so a bug in their
//! reset shows), into a `Frame`, against the png crate's reader as the reference, then
//! `encode_png` and back.
//!
//! Input: `[flags][file bytes]`. Bit 0: grey instead of colour; bit 1: the fast encoder. Files
//! whose header claims more than 1024×1024 are skipped (`dimensions` first; the decoder's own
//! limit is tested in the library). Checks: no panic, hang or runaway memory; a failed decode
//! leaves the output empty; when both decoders accept a file they give the same pixels (either
//! may refuse what the other accepts: ours checks the zlib checksum and refuses unknown critical
//! chunks as libpng does, the png crate does neither); a decoded image is the header's size,
//! 8-bit BGR or grey, and encoding it and decoding again gives the same pixels.
#![no_main]

use std::cell::RefCell;

use icesight_frames::{decode_png_with_reader, dimensions, encode_png, Decoder, Frame, Mode, PngCompression};
use libfuzzer_sys::fuzz_target;

struct Bufs {
    decoder: Decoder,
    out: Frame,
    reference: Frame,
    again: Frame,
    bytes: Vec<u8>,
}

thread_local! {
    static BUFS: RefCell<Bufs> = RefCell::new(Bufs { decoder: Decoder::new(), out: Frame::default(), reference: Frame::default(), again: Frame::default(), bytes: Vec::new() });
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
        let Bufs { decoder, out, reference, again, bytes } = &mut *b.borrow_mut();
        let ours = decoder.decode(file, mode, out);
        let theirs = decode_png_with_reader(file, mode, reference);
        assert!(theirs.is_ok() || reference.is_empty(), "a failed reference decode left a picture behind");
        if ours.is_err() {
            assert!(out.is_empty(), "a failed decode left a picture behind");
            return;
        }
        if theirs.is_ok() {
            assert_eq!(out, reference, "the kept-buffer decoder and the png crate's reader differ");
        }
        assert_eq!((out.width(), out.height(), out.channels()), (w, h, mode.channels()), "decoded image");
        encode_png(w, h, out.channels(), out.data(), compression, bytes).expect("a decoded image encodes");
        decoder.decode(bytes, mode, again).expect("what we wrote decodes");
        assert_eq!(out.data(), again.data(), "round trip changed pixels");
    });
});
