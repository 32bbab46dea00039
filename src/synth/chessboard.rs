//! Calibration scenes: a planar chessboard at a chosen pose seen by the scene's two cameras.

use super::texture::Rng;
use super::truth::{Eye, Truth};
use super::SynthError;
use nalgebra::{Point3, Rotation3, Unit, Vector3};
use opencv::core::{Mat, Scalar, CV_8UC3};
use opencv::prelude::*;

/// A chessboard: `cols`×`rows` inner corners of squares `square_m` wide, posed in the left frame.
#[derive(Debug, Clone, Copy)]
pub struct Chessboard {
    /// Inner corners along the board's x.
    pub cols: u32,
    /// Inner corners along the board's y.
    pub rows: u32,
    /// Square side (m).
    pub square_m: f64,
    /// Rotation board → left camera.
    pub rotation: Rotation3<f64>,
    /// Position of the board's first inner corner in the left frame (m).
    pub origin: Point3<f64>,
}

impl Chessboard {
    /// A random pose for a seed: facing the rig within ±25°, centred near `distance_m`.
    pub fn random(cols: u32, rows: u32, square_m: f64, distance_m: f64, rng: &mut Rng) -> Chessboard {
        let axis = Vector3::new(rng.normal(), rng.normal(), 0.3 * rng.normal());
        let rotation = Rotation3::from_axis_angle(&Unit::new_normalize(axis), rng.range(5.0, 25.0).to_radians());
        let centre = Point3::new(rng.range(-0.1, 0.1) * distance_m, rng.range(-0.07, 0.07) * distance_m, distance_m * rng.range(0.9, 1.15));
        let half = Vector3::new(0.5 * (cols - 1) as f64 * square_m, 0.5 * (rows - 1) as f64 * square_m, 0.0);
        Chessboard { cols, rows, square_m, rotation, origin: centre - rotation * half }
    }

    /// The inner corners in the left frame, row by row (OpenCV's order).
    pub fn corners(&self) -> Vec<Point3<f64>> {
        let mut out = Vec::with_capacity((self.cols * self.rows) as usize);
        for r in 0..self.rows {
            for c in 0..self.cols {
                out.push(self.origin + self.rotation * Vector3::new(c as f64 * self.square_m, r as f64 * self.square_m, 0.0));
            }
        }
        out
    }

    /// Reflectance seen along a ray: squares, a one-square white border, or `None` off the board.
    fn shade(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
        let n = self.rotation * Vector3::z();
        let den = n.dot(d);
        if den.abs() < 1e-12 {
            return None;
        }
        let t = n.dot(&(self.origin - o)) / den;
        if t <= 0.0 {
            return None;
        }
        let local = self.rotation.inverse() * ((o + d * t) - self.origin);
        let (u, v) = (local.x / self.square_m + 1.0, local.y / self.square_m + 1.0);
        let (nu, nv) = ((self.cols + 1) as f64, (self.rows + 1) as f64);
        if u < -1.0 || v < -1.0 || u > nu + 1.0 || v > nv + 1.0 {
            return None;
        }
        if u < 0.0 || v < 0.0 || u > nu || v > nv {
            return Some(0.9);
        }
        Some(if (u.floor() as i64 + v.floor() as i64) % 2 == 0 { 0.08 } else { 0.9 })
    }
}

/// Renders the board in one camera of `truth` (its cylinder is ignored), 4×4 supersampled,
/// with sensor noise `noise_sigma` (grey levels).
pub fn render_board(truth: &Truth, board: &Chessboard, eye: Eye, noise_sigma: f64, seed: u64) -> Result<Mat, SynthError> {
    let (w, h) = (truth.width as usize, truth.height as usize);
    let mut bytes = vec![0u8; w * h * 3];
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).clamp(1, 8);
    let rows_per = h.div_ceil(threads);
    std::thread::scope(|s| {
        for (chunk, out) in bytes.chunks_mut(rows_per * w * 3).enumerate() {
            s.spawn(move || {
                let mut rng = Rng::new(seed.wrapping_add(chunk as u64 * 7_919));
                let n = 4;
                for (r, row) in out.chunks_mut(w * 3).enumerate() {
                    let v = chunk * rows_per + r;
                    for u in 0..w {
                        let mut acc = 0.0;
                        for sy in 0..n {
                            for sx in 0..n {
                                let pu = u as f64 - 0.5 + (sx as f64 + 0.5) / n as f64;
                                let pv = v as f64 - 0.5 + (sy as f64 + 0.5) / n as f64;
                                let (o, d) = truth.ray(eye, pu, pv);
                                acc += board.shade(&o, &d).unwrap_or(0.6);
                            }
                        }
                        let g = (acc / (n * n) as f64 * 255.0 + noise_sigma * rng.normal()).round().clamp(0.0, 255.0) as u8;
                        row[u * 3..u * 3 + 3].copy_from_slice(&[g, g, g]);
                    }
                }
            });
        }
    });
    let mut m = Mat::new_rows_cols_with_default(h as i32, w as i32, CV_8UC3, Scalar::all(0.0))?;
    m.data_bytes_mut()?.copy_from_slice(&bytes);
    Ok(m)
}
