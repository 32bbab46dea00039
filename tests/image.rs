//! `icesight::image` against OpenCV's own decoders: every PNG and JPEG of the shared data, the
//! fixtures, and hand-made files of the kinds a camera or a person may hand us (palette with
//! transparency, 1-bit grey, 16-bit colour with and without alpha, grey + alpha, progressive
//! JPEG), decoded as colour and as grey, must give OpenCV's pixels exactly. OpenCV's Python `cv2`
//! in `.venv` (`tools/setup.sh --test`) gives the reference, as imgcodecs is not linked here.

use icesight::image::{self, Mode};
use opencv::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn images_under(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    let mut entries: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            images_under(&p, out);
        } else if p.extension().and_then(|e| e.to_str()).is_some_and(|e| ["png", "jpg", "jpeg"].contains(&e.to_ascii_lowercase().as_str())) {
            out.push(p);
        }
    }
}

/// A PNG of `color`/`depth` with the given samples, written by the png crate.
fn png_file(path: &Path, w: u32, h: u32, color: png::ColorType, depth: png::BitDepth, data: &[u8], palette: Option<(&[u8], &[u8])>) {
    let f = std::fs::File::create(path).expect("create");
    let mut e = png::Encoder::new(std::io::BufWriter::new(f), w, h);
    e.set_color(color);
    e.set_depth(depth);
    if let Some((plte, trns)) = palette {
        e.set_palette(plte.to_vec());
        e.set_trns(trns.to_vec());
    }
    e.write_header().expect("header").write_image_data(data).expect("data");
}

/// Hand-made files beside the shared ones: the variants the shared data does not have.
fn hand_made(dir: &Path) -> Vec<PathBuf> {
    use png::{BitDepth as B, ColorType as C};
    let (w, h) = (37u32, 23u32);
    let n = (w * h) as usize;
    let wave = |i: usize, k: usize| ((i * k + i / 7 * 13) % 256) as u8;
    let mut files = Vec::new();
    let mut add = |name: &str, f: &dyn Fn(&Path)| {
        let p = dir.join(name);
        f(&p);
        files.push(p);
    };
    add("palette-trns.png", &|p| {
        let plte: Vec<u8> = (0..16).flat_map(|i| [i * 16, 255 - i * 16, i * 7]).collect();
        let idx: Vec<u8> = (0..h as usize).flat_map(|y| (0..w.div_ceil(2) as usize).map(move |x| ((((x + y) % 16) << 4) | ((x * 3 + y) % 16)) as u8)).collect();
        png_file(p, w, h, C::Indexed, B::Four, &idx, Some((&plte, &[0, 128, 255, 7])));
    });
    add("grey-1bit.png", &|p| {
        let bits: Vec<u8> = (0..h as usize * w.div_ceil(8) as usize).map(|i| wave(i, 37)).collect();
        png_file(p, w, h, C::Grayscale, B::One, &bits, None);
    });
    add("rgb-16bit.png", &|p| png_file(p, w, h, C::Rgb, B::Sixteen, &(0..n * 6).map(|i| wave(i, 11)).collect::<Vec<_>>(), None));
    add("rgba-16bit.png", &|p| png_file(p, w, h, C::Rgba, B::Sixteen, &(0..n * 8).map(|i| wave(i, 5)).collect::<Vec<_>>(), None));
    add("grey-alpha.png", &|p| png_file(p, w, h, C::GrayscaleAlpha, B::Eight, &(0..n * 2).map(|i| wave(i, 3)).collect::<Vec<_>>(), None));
    add("rgba.png", &|p| png_file(p, w, h, C::Rgba, B::Eight, &(0..n * 4).map(|i| wave(i, 9)).collect::<Vec<_>>(), None));
    add("progressive.jpg", &|p| {
        let rgb: Vec<u8> = (0..n * 3).map(|i| wave(i, 2)).collect();
        let mut c = turbojpeg::Compressor::new().expect("compressor");
        c.set_progressive(true).expect("progressive");
        c.set_quality(90).expect("quality");
        let img = turbojpeg::Image { pixels: &rgb[..], width: w as usize, pitch: w as usize * 3, height: h as usize, format: turbojpeg::PixelFormat::RGB };
        std::fs::write(p, c.compress_to_vec(img).expect("compress")).expect("write");
    });
    files
}

#[test]
fn decoders_give_opencvs_pixels_on_every_shared_image() {
    let Some(py) = std::env::var_os("ICESIGHT_PYTHON").filter(|p| Path::new(p).exists()) else {
        assert!(std::env::var_os("ICESIGHT_REQUIRE_CLIENTS").is_none(), "ICESIGHT_PYTHON must name .venv/bin/python under CI");
        eprintln!("SKIP decoders_give_opencvs_pixels: ICESIGHT_PYTHON unset (run tools/test.sh, which makes .venv)");
        return;
    };
    let dir = crate::common::scratch("image-reference");
    let mut files = hand_made(&dir);
    images_under(&crate::common::fixtures(), &mut files);
    match crate::common::shared_data("decoders_give_opencvs_pixels_on_every_shared_image") {
        Some(data) => images_under(&data, &mut files),
        None => eprintln!("(comparing the fixtures and hand-made files only)"),
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/clients/decode_reference.py");
    let mut child = Command::new(&py).arg(&script).arg(&dir).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("python");
    {
        let mut stdin = child.stdin.take().expect("stdin");
        for f in &files {
            writeln!(stdin, "{}", f.display()).expect("list");
        }
    }
    let o = child.wait_with_output().expect("python runs");
    assert!(o.status.success(), "decode_reference.py: {}", String::from_utf8_lossy(&o.stderr));
    let listing = String::from_utf8_lossy(&o.stdout);
    let (mut compared, mut bad) = (0, Vec::new());
    let mut out = opencv::core::Mat::default();
    for line in listing.lines() {
        let mut it = line.split_whitespace();
        let n: usize = it.next().and_then(|v| v.parse().ok()).expect("index");
        let file = &files[n];
        if it.next() == Some("none") {
            assert!(image::read(file, Mode::Colour).is_err(), "{}: OpenCV cannot read it, we can", file.display());
            continue;
        }
        for (mode, ext) in [(Mode::Colour, "colour"), (Mode::Grey, "grey")] {
            let want = std::fs::read(dir.join(format!("{n}.{ext}"))).expect("reference pixels");
            let bytes = std::fs::read(file).expect("file");
            image::decode(&bytes, mode, &mut out).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            let got = out.data_bytes().expect("continuous");
            let differ = got.len() != want.len() || got != want.as_slice();
            if differ {
                let max = got.iter().zip(&want).map(|(a, b)| a.abs_diff(*b)).max().unwrap_or(0);
                bad.push(format!("{} as {ext}: {} vs {} bytes, max difference {max}", file.display(), got.len(), want.len()));
            }
            compared += 1;
        }
    }
    eprintln!("{compared} decodes of {} files compared with OpenCV's", files.len());
    assert!(bad.is_empty(), "pixels differ from OpenCV's:\n{}", bad.join("\n"));
    assert!(compared >= 2 * 7, "the hand-made files at least");
}
