//! The side-by-side split of one stereo camera's frame: `icesight_frames::split_side_by_side`
//! (what `capture::frames::split_side_by_side` runs on a `Mat`'s bytes), into plain `Frame`s.
//!
//! Input: `[width: u8][height: u8][channels: u8][pixels...]`: a frame of (width + 1) × (height + 1)
//! pixels of 1, 3 or 4 bytes (channels % 3: 0 → 1, 1 → 3, 2 → 4) filled from the bytes (repeated,
//! or zero when there are none); bit 7 of channels cuts the last byte off the buffer. Checks: no
//! panic; an even width splits into two halves of half the width, each exactly the frame's left
//! or right part; an odd width is a `WrongSize` error, a buffer of the wrong length `Corrupt`.
#![no_main]

use std::cell::RefCell;

use icesight_frames::{split_side_by_side, Frame, FrameError};
use libfuzzer_sys::fuzz_target;

thread_local! {
    static BUFS: RefCell<(Vec<u8>, Frame, Frame)> = RefCell::new((Vec::new(), Frame::default(), Frame::default()));
}

fuzz_target!(|data: &[u8]| {
    if data.len() < 3 {
        return;
    }
    let (w, h) = (u32::from(data[0]) + 1, u32::from(data[1]) + 1);
    let channels = [1usize, 3, 4][usize::from(data[2] & 0x7f) % 3];
    let short = data[2] & 0x80 != 0;
    let pixels = &data[3..];
    BUFS.with(|b| {
        let (frame, left, right) = &mut *b.borrow_mut();
        frame.clear();
        let n = w as usize * h as usize * channels;
        if pixels.is_empty() {
            frame.resize(n, 0);
        }
        while frame.len() < n {
            // The bytes repeated, a slice at a time (a byte at a time is slow under the sanitizer).
            let k = (n - frame.len()).min(pixels.len());
            frame.extend_from_slice(&pixels[..k]);
        }
        if short {
            frame.pop();
        }
        match split_side_by_side(frame, w, h, channels, left, right) {
            Ok(()) => {
                assert!(w % 2 == 0 && !short, "an odd width {w} or a short buffer was split");
                let half_row = (w / 2) as usize * channels;
                for (half, x0) in [(&*left, 0), (&*right, half_row)] {
                    assert_eq!((half.width(), half.height(), half.channels()), (w / 2, h, channels));
                    for (y, row) in half.data().chunks_exact(half_row).enumerate() {
                        let start = y * 2 * half_row + x0;
                        assert_eq!(row, &frame[start..start + half_row], "a half is not the frame's part");
                    }
                }
            }
            Err(FrameError::WrongSize { .. }) => assert!(w % 2 != 0, "an even width {w} was refused"),
            Err(FrameError::Corrupt(m)) => assert!(short && w % 2 == 0, "refused {w}x{h}x{channels}: {m}"),
        }
    });
});
