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

/// The block-wise conversion equals the pair-by-pair one for every width from 1 to 80 pairs
/// (whole 16-pair blocks, a tail of any length after them, a tail alone), with row padding.
#[test]
fn yuyv_blocks_and_tails_agree_with_pairs() {
    let mut seed = 0x2545_f491_u32;
    for pairs in 1..=80usize {
        let (w, h, stride) = (2 * pairs, 3usize, 4 * pairs + 6);
        let bytes: Vec<u8> = (0..stride * h)
            .map(|_| {
                seed ^= seed << 13;
                seed ^= seed >> 17;
                seed ^= seed << 5;
                (seed >> 8) as u8
            })
            .collect();
        let mut f = Frame::default();
        decode_yuyv(&bytes, w as u32, h as u32, stride as u32, &mut f).expect("converts");
        let mut expect = vec![0u8; w * h * 3];
        for (src, dst) in bytes.chunks(stride).zip(expect.chunks_exact_mut(w * 3)) {
            for (p, d) in src[..w * 2].chunks_exact(4).zip(dst.chunks_exact_mut(6)) {
                crate::yuyv::pair(p, d);
            }
        }
        assert_eq!(f.data(), &expect[..], "{pairs} pairs");
    }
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

/// A PNG of every colour type and bit depth, written by the png crate with each row filter (and
/// once in small IDAT chunks), `width` px wide: pseudo-random samples, palettes of 5 entries (so
/// some indices fall beyond it) with a tRNS, grey and RGB files with one.
fn png_variants(width: u32) -> Vec<(String, Vec<u8>)> {
    use ::png::{BitDepth, ColorType, Filter};
    let mut seed = 0x2545_f491_u32;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        seed as u8
    };
    let kinds = [
        (ColorType::Grayscale, [1, 2, 4, 8, 16].as_slice()),
        (ColorType::Rgb, &[8, 16]),
        (ColorType::Indexed, &[1, 2, 4, 8]),
        (ColorType::GrayscaleAlpha, &[8, 16]),
        (ColorType::Rgba, &[8, 16]),
    ];
    let height = 6;
    let mut files = Vec::new();
    for (colour, depths) in kinds {
        for &depth in depths {
            let bits = depth as usize * colour.samples();
            let len = (width as usize * bits).div_ceil(8) * height as usize;
            let pixels: Vec<u8> = (0..len).map(|_| next()).collect();
            for (f, filter) in [Filter::NoFilter, Filter::Sub, Filter::Up, Filter::Avg, Filter::Paeth, Filter::Adaptive].into_iter().enumerate() {
                let mut bytes = Vec::new();
                let mut enc = ::png::Encoder::new(&mut bytes, width, height);
                enc.set_color(colour);
                enc.set_depth(BitDepth::from_u8(depth).expect("depth"));
                enc.set_filter(filter);
                let palette: Vec<u8> = (0..15).map(|i| (i * 17) as u8).collect();
                match colour {
                    ColorType::Indexed => {
                        enc.set_palette(palette);
                        enc.set_trns(vec![0u8, 128]);
                    }
                    ColorType::Grayscale if depth == 8 => enc.set_trns(vec![0u8, 7]),
                    ColorType::Rgb if depth == 8 => enc.set_trns(vec![0u8, 1, 0, 2, 0, 3]),
                    _ => {}
                }
                {
                    let mut w = enc.write_header().expect("header");
                    if f == 5 {
                        use std::io::Write;
                        let mut s = w.stream_writer_with_size(7).expect("stream");
                        s.write_all(&pixels).expect("rows");
                        s.finish().expect("finish");
                    } else {
                        w.write_image_data(&pixels).expect("rows");
                        w.finish().expect("finish");
                    }
                }
                files.push((format!("{colour:?} {depth}-bit {filter:?} {width} px"), bytes));
            }
        }
    }
    files
}

/// The kept-buffer PNG path gives the png crate reader's pixels for every colour type, bit depth
/// and row filter, as colour and as grey, with one [`Decoder`] across all the files (its buffers
/// reused across sizes); the reader's expansion is itself checked against OpenCV's on the shared
/// images (`tests/image.rs`).
#[test]
fn png_rows_match_the_png_crate_reader() {
    let mut decoder = Decoder::new();
    let (mut ours, mut reference) = (Frame::default(), Frame::default());
    let mut n = 0;
    for width in [1, 3, 8, 33] {
        for (name, bytes) in png_variants(width) {
            for mode in [Mode::Colour, Mode::Grey] {
                decoder.decode(&bytes, mode, &mut ours).unwrap_or_else(|e| panic!("{name} {mode:?}: {e}"));
                decode_png_with_reader(&bytes, mode, &mut reference).unwrap_or_else(|e| panic!("{name} {mode:?} (reader): {e}"));
                assert_eq!(ours, reference, "{name} {mode:?}");
                n += 1;
            }
        }
    }
    assert_eq!(n, 4 * 15 * 6 * 2, "4 widths, 15 colour type × bit depth pairs, 6 filter choices, 2 modes");
}

/// Damage the kept-buffer path refuses (an error, the output released), where libpng refuses it:
/// a critical chunk's CRC, a truncated file, rows missing, an unknown filter type, a second IHDR.
#[test]
fn png_rows_refuse_damage() {
    let (_, good) = png_variants(8).swap_remove(3 * 6 + 1); // 8-bit grey, Sub filter
    let mut f = Frame::default();
    decode(&good, Mode::Grey, &mut f).expect("the intact file decodes");
    let idat = good.windows(4).position(|w| w == b"IDAT").expect("IDAT");
    let mut bad_crc = good.clone();
    bad_crc[idat + 6] ^= 1;
    let mut two_ihdr = good[..33].to_vec();
    two_ihdr.extend_from_slice(&good[8..]);
    let cases: [(&str, &[u8]); 3] = [("IDAT CRC", &bad_crc), ("truncated", &good[..good.len() - 20]), ("two IHDR", &two_ihdr)];
    for (name, bytes) in cases {
        let r = decode(bytes, Mode::Grey, &mut f);
        assert!(matches!(r, Err(ImageError::Corrupt { format: "PNG", .. })) && f.is_empty(), "{name}: {r:?}");
    }
    // One row's filter byte 9 (the zlib data rewritten, CRCs recomputed).
    let mut rows: Vec<u8> = vec![0; 6 * 9];
    rows[9] = 9;
    // A zlib stream of one stored block (RFC 1950/1951) and its Adler-32.
    let (mut a, mut b) = (1u32, 0u32);
    for &x in &rows {
        a = (a + u32::from(x)) % 65521;
        b = (b + a) % 65521;
    }
    let len = rows.len() as u16;
    let mut deflated = vec![0x78, 0x01, 0x01];
    deflated.extend_from_slice(&len.to_le_bytes());
    deflated.extend_from_slice(&(!len).to_le_bytes());
    deflated.extend_from_slice(&rows);
    deflated.extend_from_slice(&((b << 16) | a).to_be_bytes());
    let mut file = good[..33].to_vec();
    for (kind, data) in [(b"IDAT", &deflated[..]), (b"IEND", &[][..])] {
        file.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut h = crc32fast::Hasher::new();
        h.update(kind);
        h.update(data);
        file.extend_from_slice(kind);
        file.extend_from_slice(data);
        file.extend_from_slice(&h.finalize().to_be_bytes());
    }
    let r = decode(&file, Mode::Grey, &mut f);
    assert!(matches!(&r, Err(ImageError::Corrupt { message, .. }) if message.contains("filter type 9")), "{r:?}");
}
