//! YUYV → BGR of one 1280×960 camera frame (the rpi4-two-cam board's format): icesight-frames'
//! `decode_yuyv` against OpenCV's `cvtColor(COLOR_YUV2BGR_YUYV)` on the same bytes, OpenCV on one
//! thread and on its default pool. Median and best of 200 runs after 20 (ms). Run:
//! `cargo bench --bench yuyv` (checks the two give the same pixels first).
use icesight_frames::{decode_yuyv, Frame};
use opencv::core::Mat;
use opencv::prelude::*;
use std::time::Instant;

const RUNS: usize = 200;
const WARM_UP: usize = 20;

/// Median and best time (ms) of `f`.
fn time(mut f: impl FnMut()) -> (f64, f64) {
    for _ in 0..WARM_UP {
        f();
    }
    let mut ms: Vec<f64> = (0..RUNS)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    (ms[RUNS / 2], ms[0])
}

fn main() -> opencv::Result<()> {
    let (w, h) = (1280u32, 960u32);
    // Pseudo-random bytes: every branch of the clamping is taken, as on a real scene's edges.
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let bytes: Vec<u8> = (0..w as usize * h as usize * 2)
        .map(|_| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 24) as u8
        })
        .collect();
    let mut ours = Frame::default();
    let flat = Mat::new_rows_cols_with_data(1, bytes.len() as i32, &bytes)?;
    let two = flat.reshape(2, h as i32)?;
    let mut theirs = Mat::default();
    decode_yuyv(&bytes, w, h, 0, &mut ours).expect("converts");
    opencv::imgproc::cvt_color(&two, &mut theirs, opencv::imgproc::COLOR_YUV2BGR_YUYV, 0)?;
    assert_eq!(ours.data(), theirs.data_bytes()?, "the same pixels as OpenCV");
    let (med, best) = time(|| decode_yuyv(&bytes, w, h, 0, &mut ours).expect("converts"));
    println!("icesight-frames decode_yuyv 1280x960: median {med:.3} ms, best {best:.3} ms");
    let pool = opencv::core::get_num_threads()?;
    for threads in [1, pool] {
        opencv::core::set_num_threads(threads)?;
        let (med, best) = time(|| opencv::imgproc::cvt_color(&two, &mut theirs, opencv::imgproc::COLOR_YUV2BGR_YUYV, 0).expect("cvtColor"));
        println!("OpenCV cvtColor YUV2BGR_YUYV 1280x960, {threads} thread(s): median {med:.3} ms, best {best:.3} ms");
    }
    Ok(())
}
