//! The locator's standard Hough transform: the lines OpenCV 4.6's `HoughLines` finds (ρ step
//! 1 px, θ over [0, π), no multi-scale), bit for bit, at about half its cost on dense edges.
//!
//! OpenCV votes pixel by pixel across all angles, one accumulator row after another; here the
//! votes go angle by angle over a list of the edge pixels, the row in use stays in cache, the
//! cells of all pixels are computed in one loop (it vectorises) and the increments are spread
//! over copies of the row (neighbouring pixels vote for one cell, and increments of one cell wait
//! on each other). The sine and cosine tables, the rounding, the local-maximum test and the order
//! of the lines are OpenCV's (modules/imgproc/src/hough.cpp, `HoughLinesStandard`).

use opencv::core::Mat;
use opencv::prelude::*;

/// Buffers of [`Hough::lines`], reused from one image to the next.
#[derive(Default)]
pub struct Hough {
    xs: Vec<f32>,
    ys: Vec<f32>,
    accum: Vec<i32>,
    peaks: Vec<(i32, usize)>,
    split: Vec<i32>,
    cells: Vec<u32>,
}

impl Hough {
    /// The `max_lines` strongest lines (ρ px, θ rad) of an 8-bit edge image at θ steps of
    /// `theta_step` over [0, π), with more than `threshold` votes, most votes first.
    pub fn lines(&mut self, edges: &Mat, theta_step: f64, threshold: i32, max_lines: usize) -> opencv::Result<impl Iterator<Item = (f64, f64)> + '_> {
        let (w, h) = (edges.cols() as usize, edges.rows() as usize);
        let data = edges.data_bytes()?;
        self.xs.clear();
        self.ys.clear();
        for (i, row) in data.chunks_exact(w.max(1)).take(h).enumerate() {
            for (j, _) in row.iter().enumerate().filter(|(_, &v)| v != 0) {
                self.xs.push(j as f32);
                self.ys.push(i as f32);
            }
        }
        let step = theta_step as f32;
        let numangle = angle_count(theta_step);
        let numrho = 2 * (w + h) + 1;
        let stride = numrho + 2;
        // Three accumulator rows in turn (angles n − 1, n, n + 1, zero beyond either end): the
        // local-maximum test of a row needs only its two neighbours, so the rows are judged as
        // the votes come in instead of being kept for all angles (megabytes written and read
        // back once).
        self.accum.clear();
        self.accum.resize(3 * stride, 0);
        self.peaks.clear();
        // OpenCV sums the angle in single precision and takes sin and cos in double.
        let mut ang = 0.0f32;
        let off = (w + h) as i32 + 1;
        // Neighbouring pixels often vote for one cell, and increments of one cell wait on each
        // other: the votes are spread over four copies of the row, summed (and zeroed) after
        // each angle.
        self.split.clear();
        self.split.resize(4 * stride, 0);
        self.cells.clear();
        self.cells.resize(self.xs.len(), 0);
        let (r0, rest) = self.split.split_at_mut(stride);
        let (r1, rest) = rest.split_at_mut(stride);
        let (r2, r3) = rest.split_at_mut(stride);
        for n in 0..=numangle {
            // Row n (all zero past the last angle) into slot n % 3.
            let slot = n % 3;
            if n < numangle {
                let (s, c) = ((ang as f64).sin() as f32, (ang as f64).cos() as f32);
                ang += step;
                // The cells first, in a loop of their own (it vectorises), then the votes.
                for ((v, &x), &y) in self.cells.iter_mut().zip(&self.xs).zip(&self.ys) {
                    *v = (round_ties_even(x * c + y * s) + off) as u32;
                }
                let quads = self.cells.chunks_exact(4);
                for &v in quads.remainder() {
                    r0[v as usize] += 1;
                }
                for q in quads {
                    r0[q[0] as usize] += 1;
                    r1[q[1] as usize] += 1;
                    r2[q[2] as usize] += 1;
                    r3[q[3] as usize] += 1;
                }
                let row = &mut self.accum[slot * stride..(slot + 1) * stride];
                for ((((v, a), b), c), d) in row.iter_mut().zip(r0.iter_mut()).zip(r1.iter_mut()).zip(r2.iter_mut()).zip(r3.iter_mut()) {
                    *v = *a + *b + *c + *d;
                    (*a, *b, *c, *d) = (0, 0, 0, 0);
                }
            } else {
                self.accum[slot * stride..(slot + 1) * stride].fill(0);
            }
            if n == 0 {
                continue;
            }
            // Judge row m = n − 1 against rows m − 1 and n. For m = 0 the slot of row m − 1 is
            // slot 2, not written before n = 2: it holds the zeros the accumulator was cleared to.
            let m = n - 1;
            let (mid, next, prev) = (m % 3, n % 3, (m + 2) % 3);
            let a: &[i32] = &self.accum;
            // Most cells are at or below the threshold: runs of 16 with none above are skipped
            // in one vectorised test; the rest are judged cell by cell, in the same order.
            for (c, chunk) in a[mid * stride + 1..mid * stride + 1 + numrho].chunks(16).enumerate() {
                if chunk.iter().fold(false, |any, &v| any | (v > threshold)) {
                    for (i, &v) in chunk.iter().enumerate() {
                        let r = 1 + 16 * c + i;
                        if v > threshold && v > a[mid * stride + r - 1] && v >= a[mid * stride + r + 1] && v > a[prev * stride + r] && v >= a[next * stride + r] {
                            // The cell's index in a layout of all angles (a zero row before the
                            // first): angle, then distance, as OpenCV orders ties.
                            self.peaks.push((v, (m + 1) * stride + r));
                        }
                    }
                }
            }
        }
        // Most votes first, ties by index (angle, then distance), as OpenCV sorts.
        let key = |p: &(i32, usize), q: &(i32, usize)| q.0.cmp(&p.0).then(p.1.cmp(&q.1));
        let keep = max_lines.min(self.peaks.len());
        if keep > 0 && keep < self.peaks.len() {
            self.peaks.select_nth_unstable_by(keep - 1, key);
        }
        self.peaks[..keep].sort_unstable_by(key);
        Ok(self.peaks[..keep].iter().map(move |&(_, base)| {
            let (n, r) = (base / stride - 1, base % stride - 1);
            let rho = r as f32 - (numrho - 1) as f32 * 0.5;
            (rho as f64, (n as f32 * step) as f64)
        }))
    }
}


/// cvRound of a float: to nearest, ties to even. Adding 1.5·2²³ leaves no fraction bits, so
/// the FPU's own rounding does it and the integer is in the low bits: two instructions that
/// vectorise (`f32::round_ties_even` is a library call without SSE4.1, `as i32` saturates).
/// Exact for |v| < 2²²; here |v| is at most the image's width plus height.
fn round_ties_even(v: f32) -> i32 {
    const MAGIC: f32 = 12_582_912.0;
    (v + MAGIC).to_bits() as i32 - MAGIC.to_bits() as i32
}

/// OpenCV's angle count over [0, π]: the last angle is dropped when it is π itself.
fn angle_count(theta_step: f64) -> usize {
    let step = theta_step as f32 as f64;
    let n = (std::f64::consts::PI / step).floor() as usize + 1;
    if n > 1 && (std::f64::consts::PI - (n - 1) as f64 * step).abs() < step / 2.0 { n - 1 } else { n }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, Vec2f, Vector, CV_8UC1};

    /// The same lines as OpenCV's `HoughLines`, bit for bit, on scattered edges with a few lines.
    #[test]
    fn same_lines_as_opencv() {
        let (w, h) = (320, 200);
        let mut img = Mat::new_rows_cols_with_default(h, w, CV_8UC1, Scalar::all(0.0)).unwrap();
        let mut seed = 12345u64;
        for y in 0..h {
            for x in 0..w {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let on_line = (y - x / 3 - 40).abs() < 1 || (y - 150 + x / 7).abs() < 1 || x == 200;
                if on_line || (seed >> 59) == 0 {
                    *img.at_2d_mut::<u8>(y, x).unwrap() = 255;
                }
            }
        }
        let step = std::f64::consts::PI / 720.0;
        let mut want = Vector::<Vec2f>::new();
        opencv::imgproc::hough_lines(&img, &mut want, 1.0, step, 40, 0.0, 0.0, 0.0, std::f64::consts::PI).unwrap();
        let want: Vec<(f64, f64)> = want.iter().take(60).map(|l| (l[0] as f64, l[1] as f64)).collect();
        let mut hough = Hough::default();
        let got: Vec<(f64, f64)> = hough.lines(&img, step, 40, 60).unwrap().collect();
        assert!(want.len() >= 10, "{} lines", want.len());
        assert_eq!(got, want);
    }
}
