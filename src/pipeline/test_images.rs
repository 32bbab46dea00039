//! Constructed grey images for the pipeline's unit tests.

use opencv::core::{Mat, Scalar, CV_8UC1};
use opencv::prelude::*;

/// A grey image from a function of (x, y), rounded and clamped to 0..=255.
pub fn image(w: i32, h: i32, f: impl Fn(i32, i32) -> f64) -> Mat {
    let mut m = Mat::new_rows_cols_with_default(h, w, CV_8UC1, Scalar::all(0.0)).unwrap();
    for y in 0..h {
        for x in 0..w {
            *m.at_2d_mut::<u8>(y, x).unwrap() = f(x, y).round().clamp(0.0, 255.0) as u8;
        }
    }
    m
}

/// Uniform noise in −1..1 on a `w`×`h` grid (clamped outside), from a seed.
pub fn uniform_noise(w: i32, h: i32, seed: u64) -> impl Fn(i32, i32) -> f64 {
    let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    let raw: Vec<f64> = (0..w * h)
        .map(|_| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 33) as f64 / (1u64 << 31) as f64) * 2.0 - 1.0
        })
        .collect();
    move |x, y| raw[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize]
}
