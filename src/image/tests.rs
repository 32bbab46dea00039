use super::*;
use opencv::core::{Scalar, Vec3b, Vec4b, CV_8UC1, CV_8UC3, CV_8UC4};

/// A BGR test card: a gradient plus a bright rectangle.
fn card(w: i32, h: i32) -> Mat {
    let mut m = Mat::new_rows_cols_with_default(h, w, CV_8UC3, Scalar::all(0.0)).unwrap();
    for y in 0..h {
        for x in 0..w {
            *m.at_2d_mut::<Vec3b>(y, x).unwrap() = Vec3b::from([(x * 7) as u8, (y * 5) as u8, ((x + y) * 3) as u8]);
        }
    }
    m
}

fn max_diff(a: &Mat, b: &Mat) -> f64 {
    let mut d = Mat::default();
    opencv::core::absdiff(a, b, &mut d).unwrap();
    let mut max = 0.0;
    opencv::core::min_max_loc(&d.reshape(1, 0).unwrap(), None, Some(&mut max), None, None, &opencv::core::no_array()).unwrap();
    max
}

#[test]
fn png_round_trips_grey_bgr_and_bgra_exactly() {
    let bgr = card(37, 23);
    let mut grey = Mat::default();
    opencv::imgproc::cvt_color(&bgr, &mut grey, opencv::imgproc::COLOR_BGR2GRAY, 0).unwrap();
    let (mut bytes, mut out) = (Vec::new(), Mat::default());
    for level in [PngCompression::Fast, PngCompression::Small] {
        encode_png(&bgr, level, &mut bytes).unwrap();
        decode(&bytes, Mode::Colour, &mut out).unwrap();
        assert_eq!((out.typ(), max_diff(&out, &bgr)), (CV_8UC3, 0.0));
        encode_png(&grey, level, &mut bytes).unwrap();
        decode(&bytes, Mode::Grey, &mut out).unwrap();
        assert_eq!((out.typ(), max_diff(&out, &grey)), (CV_8UC1, 0.0));
        // A grey file read as colour: the level replicated in B, G and R.
        decode(&bytes, Mode::Colour, &mut out).unwrap();
        let p = *out.at_2d::<Vec3b>(10, 20).unwrap();
        assert_eq!(p, Vec3b::from([*grey.at_2d::<u8>(10, 20).unwrap(); 3]));
    }
    // BGRA: the alpha is dropped, never composited (a transparent pixel keeps its colour).
    let mut bgra = Mat::default();
    opencv::imgproc::cvt_color(&bgr, &mut bgra, opencv::imgproc::COLOR_BGR2BGRA, 0).unwrap();
    *bgra.at_2d_mut::<Vec4b>(5, 5).unwrap() = Vec4b::from([10, 20, 30, 0]);
    encode_png(&bgra, PngCompression::Fast, &mut bytes).unwrap();
    decode(&bytes, Mode::Colour, &mut out).unwrap();
    assert_eq!(*out.at_2d::<Vec3b>(5, 5).unwrap(), Vec3b::from([10, 20, 30]));
    // Colour read as grey: libpng's truncating 0.299/0.587/0.114 weights, as imgcodecs had.
    decode(&bytes, Mode::Grey, &mut out).unwrap();
    assert_eq!(*out.at_2d::<u8>(5, 5).unwrap(), ((9797 * 30 + 19234 * 20 + 3737 * 10) >> 15) as u8);
}

#[test]
fn decoding_reuses_the_output_buffer() {
    let bgr = card(64, 48);
    let (mut png, mut jpg, mut out) = (Vec::new(), Vec::new(), Mat::default());
    encode_png(&bgr, PngCompression::Fast, &mut png).unwrap();
    encode_jpeg(&bgr, 95, &mut jpg).unwrap();
    decode(&png, Mode::Colour, &mut out).unwrap();
    let ptr = out.data();
    decode(&jpg, Mode::Colour, &mut out).unwrap();
    decode(&png, Mode::Colour, &mut out).unwrap();
    assert_eq!(ptr, out.data(), "same size and type: same buffer");
    assert!(max_diff(&out, &bgr) == 0.0);
    decode(&jpg, Mode::Colour, &mut out).unwrap();
    let mut d = Mat::default();
    opencv::core::absdiff(&out, &bgr, &mut d).unwrap();
    let mean = opencv::core::mean(&d, &opencv::core::no_array()).unwrap();
    assert!((0..3).all(|c| mean[c] < 8.0), "JPEG at quality 95 stays close (the card wraps sharply): {mean:?}");
    assert_eq!(dimensions(&jpg).unwrap(), (64, 48));
    assert_eq!(dimensions(&png).unwrap(), (64, 48));
    decode(&jpg, Mode::Grey, &mut out).unwrap();
    assert_eq!((out.typ(), out.cols(), out.rows()), (CV_8UC1, 64, 48));
}

#[test]
fn corrupt_truncated_and_oversized_inputs_are_errors() {
    let bgr = card(32, 32);
    let (mut png, mut jpg, mut out) = (Vec::new(), Vec::new(), Mat::default());
    encode_png(&bgr, PngCompression::Small, &mut png).unwrap();
    encode_jpeg(&bgr, 90, &mut jpg).unwrap();
    for bytes in [&png[..png.len() / 2], &png[..8], &jpg[..4], &[][..], b"GIF89a...."] {
        decode(&png, Mode::Colour, &mut out).unwrap();
        assert!(decode(bytes, Mode::Colour, &mut out).is_err(), "{} bytes decoded", bytes.len());
        assert!(out.empty(), "a failed decode leaves no older image behind");
    }
    // A JPEG cut inside its entropy-coded data decodes with artefacts (a libjpeg warning), as
    // through imgcodecs.
    let sos = jpg.windows(2).position(|w| w == [0xFF, 0xDA]).unwrap();
    decode(&jpg[..(sos + jpg.len()) / 2], Mode::Colour, &mut out).unwrap();
    assert_eq!((out.cols(), out.rows(), out.typ()), (32, 32, CV_8UC3));
    assert!(decode(&jpg[..sos], Mode::Colour, &mut out).is_err(), "no scan at all: an error");
    // A JPEG whose frame header claims 65000×65000: rejected before anything is allocated.
    let sof = jpg.windows(2).position(|w| w == [0xFF, 0xC0]).unwrap();
    let mut huge = jpg.clone();
    huge[sof + 5..sof + 9].copy_from_slice(&[0xFD, 0xE8, 0xFD, 0xE8]);
    assert!(matches!(decode(&huge, Mode::Colour, &mut out), Err(ImageError::BadSize { width: 65000, height: 65000 })));
    // A PNG whose (CRC-correct) IHDR claims 30000×30000.
    let mut big = png.clone();
    big[16..24].copy_from_slice(&[0, 0, 0x75, 0x30, 0, 0, 0x75, 0x30]);
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(&big[12..29]);
    big[29..33].copy_from_slice(&crc.to_be_bytes());
    assert!(matches!(decode(&big, Mode::Grey, &mut out), Err(ImageError::BadSize { width: 30000, height: 30000 })));
    // Files: the error names the file.
    let missing = std::env::temp_dir().join("icesight-no-such-image.png");
    assert!(read(&missing, Mode::Colour).unwrap_err().to_string().contains("icesight-no-such-image.png"));
    let junk = std::env::temp_dir().join(format!("icesight-junk-{}.png", std::process::id()));
    std::fs::write(&junk, &png[..40]).unwrap();
    let e = read(&junk, Mode::Colour).unwrap_err().to_string();
    std::fs::remove_file(&junk).unwrap();
    assert!(e.contains("icesight-junk") && e.contains("PNG"), "{e}");
}

#[test]
fn encoders_reject_what_they_cannot_write() {
    let mut bytes = Vec::new();
    let f32img = Mat::new_rows_cols_with_default(4, 4, opencv::core::CV_32FC1, Scalar::all(0.0)).unwrap();
    assert!(encode_png(&f32img, PngCompression::Fast, &mut bytes).is_err());
    assert!(encode_jpeg(&Mat::default(), 90, &mut bytes).is_err());
    let bgra = Mat::new_rows_cols_with_default(4, 4, CV_8UC4, Scalar::all(0.0)).unwrap();
    assert!(encode_jpeg(&bgra, 90, &mut bytes).is_err());
}
