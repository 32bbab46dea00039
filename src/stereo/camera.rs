//! The pinhole camera with OpenCV's radial–tangential distortion (k1 k2 p1 p2 k3).

use nalgebra::{Matrix3, Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// One camera's intrinsics: the camera matrix K (pixels) and the 5 distortion coefficients.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Focal length along x (px).
    pub fx: f64,
    /// Focal length along y (px).
    pub fy: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
    /// Distortion k1 k2 p1 p2 k3, OpenCV order.
    pub dist: [f64; 5],
}

impl Camera {
    /// A distortion-free camera.
    pub fn ideal(f: f64, cx: f64, cy: f64) -> Self {
        Camera { fx: f, fy: f, cx, cy, dist: [0.0; 5] }
    }

    /// The 3×3 camera matrix.
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// True when all distortion coefficients are zero.
    pub fn is_ideal(&self) -> bool {
        self.dist.iter().all(|&d| d == 0.0)
    }

    /// Applies the distortion model to normalized coordinates (x/z, y/z).
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        (xd, yd)
    }

    /// Inverts [`Camera::distort`] by Newton's method (fixed-point iteration, as in OpenCV's
    /// `undistortPoints`, stalls near the image corners of strongly distorted lenses).
    pub fn undistort_normalized(&self, xd: f64, yd: f64) -> (f64, f64) {
        if self.is_ideal() {
            return (xd, yd);
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..25 {
            let (fx, fy) = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-14 && ey.abs() < 1e-14 {
                break;
            }
            let h = 1e-7;
            let (ax, ay) = self.distort(x + h, y);
            let (bx, by) = self.distort(x, y + h);
            let (j11, j21, j12, j22) = ((ax - fx) / h, (ay - fy) / h, (bx - fx) / h, (by - fy) / h);
            let det = j11 * j22 - j12 * j21;
            if det.abs() < 1e-12 {
                break;
            }
            x -= (j22 * ex - j12 * ey) / det;
            y -= (-j21 * ex + j11 * ey) / det;
        }
        (x, y)
    }

    /// Projects a point in this camera's frame (metres) to pixels; `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        if p.z <= 1e-9 {
            return None;
        }
        let (xd, yd) = self.distort(p.x / p.z, p.y / p.z);
        Some(Point2::new(self.fx * xd + self.cx, self.fy * yd + self.cy))
    }

    /// The viewing ray (unit vector, camera frame) through a pixel.
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        let (x, y) = self.undistort_normalized((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        Vector3::new(x, y, 1.0).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_and_project_are_inverse_with_distortion() {
        let cam = Camera { fx: 1300.0, fy: 1290.0, cx: 640.0, cy: 480.0, dist: [-0.06, 0.036, 0.001, -0.0005, 0.0] };
        for &(u, v) in &[(0.0, 0.0), (640.0, 480.0), (1279.0, 959.0), (100.0, 800.0)] {
            let r = cam.ray(u, v);
            let p = cam.project(&Point3::from(r * 2.5)).unwrap();
            assert!((p.x - u).abs() < 1e-6 && (p.y - v).abs() < 1e-6, "{u},{v} -> {p}");
        }
    }
}
