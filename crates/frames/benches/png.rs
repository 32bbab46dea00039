//! PNG decode of the two bundled 1280×960 lab pairs (`fixtures/lab-1`, `fixtures/lab-2-raw-dim`,
//! colour): icesight-frames' own row decoding over miniz_oxide with one kept `Decoder`, against
//! the png crate's `Reader` (what `decode` used before, and still the reference). Median and best
//! ms per pair (left + right) of 30 rounds after 3, the two alternating within each round so that
//! the load of a shared machine falls on both alike. Run: `cargo bench -p icesight-frames --bench png`.
use icesight_frames::{decode_png_with_reader, Decoder, Frame, Mode};
use std::time::Instant;

const ROUNDS: usize = 30;
const WARM_UP: usize = 3;

fn main() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures");
    let mut decoder = Decoder::new();
    let (mut l, mut r) = (Frame::default(), Frame::default());
    for pair in ["lab-1", "lab-2-raw-dim"] {
        let read = |f: &str| std::fs::read(root.join(pair).join(f)).expect("fixture PNG");
        let (left, right) = (read("left.png"), read("right.png"));
        let mut ours = || {
            decoder.decode(&left, Mode::Colour, &mut l).expect("decodes");
            decoder.decode(&right, Mode::Colour, &mut r).expect("decodes");
        };
        let (mut l2, mut r2) = (Frame::default(), Frame::default());
        let mut reader = || {
            decode_png_with_reader(&left, Mode::Colour, &mut l2).expect("decodes");
            decode_png_with_reader(&right, Mode::Colour, &mut r2).expect("decodes");
        };
        let ms = |f: &mut dyn FnMut()| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        };
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for round in 0..WARM_UP + ROUNDS {
            let (x, y) = (ms(&mut ours), ms(&mut reader));
            if round >= WARM_UP {
                a.push(x);
                b.push(y);
            }
        }
        let (lp, rp) = (l.data().to_vec(), r.data().to_vec());
        reader();
        assert!(lp == l2.data() && rp == r2.data(), "{pair}: the two decoders give the same pixels");
        for v in [&mut a, &mut b] {
            v.sort_by(f64::total_cmp);
        }
        println!("{pair}: miniz rows + kept Decoder median {:.1} ms, best {:.1} ms per pair", a[ROUNDS / 2], a[0]);
        println!("{pair}: png crate Reader          median {:.1} ms, best {:.1} ms per pair", b[ROUNDS / 2], b[0]);
    }
}
