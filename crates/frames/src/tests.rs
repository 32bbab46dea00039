use super::*;

#[test]
fn a_frame_is_reused_and_released() {
    let mut f = Frame::default();
    let p = f.pixels_for(4, 2, 3).expect("fits").as_ptr();
    assert_eq!((f.width(), f.height(), f.channels(), f.data().len()), (4, 2, 3, 24));
    f.release();
    assert!(f.is_empty() && f.width() == 0);
    assert_eq!(f.pixels_for(4, 2, 3).expect("fits").as_ptr(), p, "the allocation is kept across a release");
    assert!(f.pixels_for(0, 2, 3).is_err() && f.pixels_for(MAX_SIDE_PX + 1, 1, 1).is_err());
}

#[test]
fn png_and_jpeg_round_trip_through_a_frame() {
    let (w, h) = (6u32, 4u32);
    let bgr: Vec<u8> = (0..w * h * 3).map(|i| (i * 37 % 256) as u8).collect();
    let mut bytes = Vec::new();
    encode_png(w, h, 3, &bgr, PngCompression::Fast, &mut bytes).expect("png");
    let mut f = Frame::default();
    decode(&bytes, Mode::Colour, &mut f).expect("decodes");
    assert_eq!(f.data(), &bgr[..]);
    encode_jpeg(w, h, 3, &bgr, 90, &mut bytes).expect("jpeg");
    assert_eq!(jpeg_size(&bytes), Some((w, h)));
    decode_mjpeg(&bytes, w, h, &mut f).expect("mjpeg");
    assert_eq!((f.width(), f.height(), f.channels()), (w, h, 3));
    assert!(matches!(decode_mjpeg(&bytes, w + 2, h, &mut f), Err(FrameError::WrongSize { .. })) && f.is_empty());
    assert!(decode(&bytes[..bytes.len() / 2], Mode::Grey, &mut f).is_err() && f.is_empty(), "a truncated JPEG leaves nothing");
    assert!(encode_png(w, h, 2, &bgr, PngCompression::Fast, &mut bytes).is_err());
    assert!(encode_jpeg(w, h, 3, &bgr[1..], 90, &mut bytes).is_err());
}

#[test]
fn yuyv_grey_and_colour_levels() {
    // Y 16 → 0, Y 235 → 255, U = V = 128 grey; a pure-V pixel pair is red-heavy.
    let bytes = [16u8, 128, 235, 128, 81, 90, 81, 240];
    let mut f = Frame::default();
    decode_yuyv(&bytes, 4, 1, 0, &mut f).expect("converts");
    assert_eq!(&f.data()[..6], &[0, 0, 0, 255, 255, 255]);
    let red = &f.data()[6..9];
    assert!(red[2] > 200 && red[0] < 20 && red[1] < 20, "{red:?}");
    assert!(decode_yuyv(&bytes, 3, 1, 0, &mut f).is_err() && f.is_empty(), "odd width");
    assert!(decode_yuyv(&bytes, 4, 2, 0, &mut f).is_err(), "too short");
    assert!(decode_yuyv(&bytes, 2, 2, 4, &mut f).is_ok(), "two rows of a 4-byte stride");
}

#[test]
fn side_by_side_splits_rows() {
    let frame: Vec<u8> = (0..4 * 2).collect(); // 4x2, one byte a pixel
    let (mut l, mut r) = (Frame::default(), Frame::default());
    split_side_by_side(&frame, 4, 2, 1, &mut l, &mut r).expect("splits");
    assert_eq!((l.data(), r.data()), (&[0, 1, 4, 5][..], &[2, 3, 6, 7][..]));
    assert!(matches!(split_side_by_side(&frame[..6], 3, 2, 1, &mut l, &mut r), Err(FrameError::WrongSize { .. })));
    assert!(matches!(split_side_by_side(&frame[..6], 4, 2, 1, &mut l, &mut r), Err(FrameError::Corrupt(_))));
}

/// Time of one 1280×960 YUYV → BGR conversion (the camera's full frame), best of 50:
/// `cargo test --release -p icesight-frames yuyv_frame_time -- --ignored --nocapture`.
#[test]
#[ignore = "timing: run by hand"]
fn yuyv_frame_time() {
    let (w, h) = (1280u32, 960u32);
    let bytes: Vec<u8> = (0..w as usize * h as usize * 2).map(|i| (i * 7 % 251) as u8).collect();
    let mut f = Frame::default();
    let best = (0..50)
        .map(|_| {
            let t = std::time::Instant::now();
            decode_yuyv(&bytes, w, h, 0, &mut f).expect("converts");
            t.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min);
    println!("YUYV 1280x960 -> BGR: {best:.2} ms (best of 50)");
}
