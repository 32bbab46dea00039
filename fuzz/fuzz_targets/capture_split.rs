//! The side-by-side split of one stereo camera's frame: `capture::frames::split_side_by_side`.
//!
//! Input: `[width: u8][height: u8][channels: u8][pixels...]`: a frame of (width + 1) × (height + 1)
//! pixels of 1 or 3 channels filled from the bytes (repeated, or zero when there are none).
//! Checks: no panic; an even width splits into two halves of half the width, each exactly the
//! frame's left or right part, continuous (the pipeline needs it); an odd width is a `WrongSize`
//! error.
#![no_main]

use icesight::capture::frames::split_side_by_side;
use icesight::capture::CaptureError;
use libfuzzer_sys::fuzz_target;
use opencv::core::{Mat, Rect, Scalar, CV_8UC1, CV_8UC3};
use opencv::prelude::*;

fuzz_target!(|data: &[u8]| {
    if data.len() < 3 {
        return;
    }
    let (w, h) = (i32::from(data[0]) + 1, i32::from(data[1]) + 1);
    let typ = if data[2] & 1 == 0 { CV_8UC1 } else { CV_8UC3 };
    let pixels = &data[3..];
    let Ok(mut frame) = Mat::new_rows_cols_with_default(h, w, typ, Scalar::all(0.0)) else { return };
    if !pixels.is_empty() {
        let Ok(bytes) = frame.data_bytes_mut() else { return };
        for (b, p) in bytes.iter_mut().zip(pixels.iter().cycle()) {
            *b = *p;
        }
    }
    let (mut left, mut right) = (Mat::default(), Mat::default());
    match split_side_by_side(&frame, &mut left, &mut right) {
        Ok(()) => {
            assert!(w % 2 == 0, "an odd width {w} was split");
            for (half, x0) in [(&left, 0), (&right, w / 2)] {
                assert_eq!((half.cols(), half.rows(), half.typ()), (w / 2, h, typ));
                assert!(half.is_continuous(), "a half is not continuous");
                let part = frame.roi(Rect::new(x0, 0, w / 2, h)).expect("roi").try_clone().expect("copy");
                assert_eq!(half.data_bytes().expect("bytes"), part.data_bytes().expect("bytes"), "a half is not the frame's part");
            }
        }
        Err(e) => assert!(w % 2 != 0 && matches!(e, CaptureError::WrongSize { .. }), "an even width {w} was refused: {e}"),
    }
});
