//! Rectification: `stereoRectify` once, maps kept for the life of the process, `remap` per frame,
//! and the point transforms between input and rectified pixels.

use super::StereoError;
use crate::calib::StereoCalib;
use crate::stereo::camera::Camera;
use nalgebra::{Matrix3, Matrix3x4, Point3, Vector3};
use opencv::core::{Mat, Rect, Scalar, Size, BORDER_CONSTANT, CV_16SC2};
use opencv::prelude::*;

fn mat3(m: &Matrix3<f64>) -> Result<Mat, StereoError> {
    let rows: Vec<[f64; 3]> = (0..3).map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]]).collect();
    Ok(Mat::from_slice_2d(&rows)?)
}

fn read<const R: usize, const C: usize>(m: &Mat) -> Result<[[f64; C]; R], StereoError> {
    let mut out = [[0.0; C]; R];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = *m.at_2d::<f64>(i as i32, j as i32)?;
        }
    }
    Ok(out)
}

/// A rectified stereo rig at one image size: maps, rectified projections, point transforms.
///
/// The rectified images may be a fixed window of the full rectified frame ([`Rectifier::cropped`]):
/// the maps then cover only that window, and every rectified coordinate (p1, p2, matches) is in
/// the window's pixels.
pub struct Rectifier {
    calib: StereoCalib,
    /// Input image size.
    input: Size,
    /// Rectified (output) image size.
    size: Size,
    /// Top-left of the output window in the full rectified frame.
    origin: (i32, i32),
    k: [Mat; 2],
    d: [Mat; 2],
    r: [Mat; 2],
    r1: Matrix3<f64>,
    r2: Matrix3<f64>,
    p1: Matrix3x4<f64>,
    p2: Matrix3x4<f64>,
    map_l: (Mat, Mat),
    map_r: (Mat, Mat),
    vertical: bool,
}

impl Rectifier {
    /// Computes the rectification for images of `width`×`height` and builds the remap tables.
    pub fn new(calib: &StereoCalib, width: u32, height: u32) -> Result<Rectifier, StereoError> {
        Rectifier::with_window(calib, width, height, None)
    }

    /// As [`Rectifier::new`], with maps for the window `(x, y, width, height)` of the rectified
    /// frame only (see [`Rectifier::cropped`]); the full-frame maps are never built.
    pub fn with_window(calib: &StereoCalib, width: u32, height: u32, window: Option<(u32, u32, u32, u32)>) -> Result<Rectifier, StereoError> {
        calib.validate().map_err(|e| StereoError::Calibration(e.to_string()))?;
        if calib.width != 0 && (calib.width != width || calib.height != height) {
            return Err(StereoError::SizeMismatch { calib_width: calib.width, calib_height: calib.height, width, height });
        }
        let size = Size::new(width as i32, height as i32);
        let (k1, k2) = (mat3(&calib.left.k())?, mat3(&calib.right.k())?);
        let (d1, d2) = (Mat::from_slice_2d(&[calib.left.dist])?, Mat::from_slice_2d(&[calib.right.dist])?);
        let r = mat3(&calib.r_matrix())?;
        let t = Mat::from_slice_2d(&[[calib.t[0]], [calib.t[1]], [calib.t[2]]])?;
        let (mut r1, mut r2, mut p1, mut p2, mut q) = (Mat::default(), Mat::default(), Mat::default(), Mat::default(), Mat::default());
        let (mut roi1, mut roi2) = (Rect::default(), Rect::default());
        opencv::calib3d::stereo_rectify(
            &k1, &d1, &k2, &d2, size, &r, &t, &mut r1, &mut r2, &mut p1, &mut p2, &mut q,
            opencv::calib3d::CALIB_ZERO_DISPARITY, 0.0, size, Some(&mut roi1), Some(&mut roi2),
        )?;
        let to3 = |a: [[f64; 3]; 3]| Matrix3::from_fn(|i, j| a[i][j]);
        let to34 = |a: [[f64; 4]; 3]| Matrix3x4::from_fn(|i, j| a[i][j]);
        let p2m = to34(read::<3, 4>(&p2)?);
        let mut out = Rectifier {
            calib: calib.clone(),
            input: size,
            size,
            origin: (0, 0),
            r1: to3(read::<3, 3>(&r1)?),
            r2: to3(read::<3, 3>(&r2)?),
            p1: to34(read::<3, 4>(&p1)?),
            vertical: p2m[(1, 3)].abs() > p2m[(0, 3)].abs(),
            p2: p2m,
            k: [k1, k2],
            d: [d1, d2],
            r: [r1, r2],
            map_l: (Mat::default(), Mat::default()),
            map_r: (Mat::default(), Mat::default()),
        };
        if let Some((x, y, w, h)) = window {
            out.set_window(x, y, w, h)?;
        }
        out.build_maps()?;
        Ok(out)
    }

    /// The maps for the output window (`size` at `origin`): the rectified projections with the
    /// principal point moved by the window's origin.
    fn build_maps(&mut self) -> Result<(), StereoError> {
        let mat34 = |p: &Matrix3x4<f64>| Mat::from_slice_2d(&[[p[(0, 0)], p[(0, 1)], p[(0, 2)], p[(0, 3)]], [p[(1, 0)], p[(1, 1)], p[(1, 2)], p[(1, 3)]], [p[(2, 0)], p[(2, 1)], p[(2, 2)], p[(2, 3)]]]);
        let (p1, p2) = (mat34(&self.p1)?, mat34(&self.p2)?);
        let [k1, k2] = &self.k;
        let [d1, d2] = &self.d;
        let [r1, r2] = &self.r;
        opencv::calib3d::init_undistort_rectify_map(k1, d1, r1, &p1, self.size, CV_16SC2, &mut self.map_l.0, &mut self.map_l.1)?;
        opencv::calib3d::init_undistort_rectify_map(k2, d2, r2, &p2, self.size, CV_16SC2, &mut self.map_r.0, &mut self.map_r.1)?;
        Ok(())
    }

    /// The same rig rectifying only the window `width`×`height` at (`x`, `y`) of the full
    /// rectified frame: maps, buffers and every later stage work on the window alone.
    pub fn cropped(mut self, x: u32, y: u32, width: u32, height: u32) -> Result<Rectifier, StereoError> {
        self.set_window(x, y, width, height)?;
        self.build_maps()?;
        Ok(self)
    }

    fn set_window(&mut self, x: u32, y: u32, width: u32, height: u32) -> Result<(), StereoError> {
        let (fw, fh) = (self.input.width as u32, self.input.height as u32);
        if width == 0 || height == 0 || x.saturating_add(width) > fw || y.saturating_add(height) > fh {
            return Err(StereoError::Calibration(format!("crop {width}x{height} at ({x}, {y}) does not fit the {fw}x{fh} px frame")));
        }
        let (dx, dy) = (f64::from(x) - f64::from(self.origin.0), f64::from(y) - f64::from(self.origin.1));
        for p in [&mut self.p1, &mut self.p2] {
            // P' = S·P with S shifting pixels by −(dx, dy): only the principal point moves.
            p[(0, 2)] -= dx;
            p[(1, 2)] -= dy;
        }
        self.origin = (x as i32, y as i32);
        self.size = Size::new(width as i32, height as i32);
        Ok(())
    }

    /// Rectified (output) image size (px).
    pub fn size(&self) -> (u32, u32) {
        (self.size.width as u32, self.size.height as u32)
    }

    /// Input image size (px): the frames [`Rectifier::remap_pair`] accepts.
    pub fn input_size(&self) -> (u32, u32) {
        (self.input.width as u32, self.input.height as u32)
    }

    /// Top-left of the output window in the full rectified frame (px).
    pub fn origin(&self) -> (u32, u32) {
        (self.origin.0 as u32, self.origin.1 as u32)
    }

    /// True when the rectified pair is stacked vertically (disparity along y).
    pub fn is_vertical(&self) -> bool {
        self.vertical
    }

    /// Rectified focal length (px).
    pub fn focal_px(&self) -> f64 {
        self.p1[(0, 0)]
    }

    /// Rectified baseline (m), positive.
    pub fn baseline_m(&self) -> f64 {
        let i = if self.vertical { 1 } else { 0 };
        (self.p2[(i, 3)] / self.p2[(i, i)]).abs()
    }

    /// Left rectified projection matrix (3×4): the rectified left frame is the reference frame.
    pub fn p1(&self) -> &Matrix3x4<f64> {
        &self.p1
    }

    /// Right rectified projection matrix (3×4), mapping rectified-left-frame points to right pixels.
    pub fn p2(&self) -> &Matrix3x4<f64> {
        &self.p2
    }

    /// The right camera centre in the rectified left frame (m).
    pub fn right_centre_rectified(&self) -> Point3<f64> {
        Point3::new(-self.p2[(0, 3)] / self.p2[(0, 0)], -self.p2[(1, 3)] / self.p2[(1, 1)], 0.0)
    }

    /// Triangulates a rectified match in the rectified left frame (m); `None` for disparity ≤ 0.
    pub fn triangulate_rectified(&self, left: (f64, f64), right: (f64, f64)) -> Option<Point3<f64>> {
        let d = self.disparity(left, right);
        if d <= 1e-9 {
            return None;
        }
        let (f, fy) = (self.p1[(0, 0)], self.p1[(1, 1)]);
        let z = f * self.baseline_m() / d;
        Some(Point3::new((left.0 - self.p1[(0, 2)]) * z / f, (left.1 - self.p1[(1, 2)]) * z / fy, z))
    }

    /// Rotates a rectified-left-frame point into the left camera frame.
    pub fn rectified_to_left(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.r1.transpose() * p.coords)
    }

    /// Remaps both images into the rectified frame; outputs are reused when size and type match.
    pub fn remap_pair(&self, left: &Mat, right: &Mat, out_left: &mut Mat, out_right: &mut Mat) -> Result<(), StereoError> {
        for img in [left, right] {
            self.check_input(img)?;
        }
        self.remap_eye(true, left, out_left)?;
        self.remap_eye(false, right, out_right)
    }

    /// Remaps one image (`left` or right camera) into the rectified frame; `out` is reused when
    /// size and type match.
    pub fn remap_eye(&self, left: bool, img: &Mat, out: &mut Mat) -> Result<(), StereoError> {
        self.check_input(img)?;
        let map = if left { &self.map_l } else { &self.map_r };
        opencv::imgproc::remap(img, out, &map.0, &map.1, opencv::imgproc::INTER_LINEAR, BORDER_CONSTANT, Scalar::all(0.0))?;
        Ok(())
    }

    fn check_input(&self, img: &Mat) -> Result<(), StereoError> {
        if img.cols() != self.input.width || img.rows() != self.input.height {
            return Err(StereoError::SizeMismatch { calib_width: self.input.width as u32, calib_height: self.input.height as u32, width: img.cols().max(0) as u32, height: img.rows().max(0) as u32 });
        }
        Ok(())
    }

    fn to_input(cam: &Camera, r: &Matrix3<f64>, p: &Matrix3x4<f64>, x: f64, y: f64) -> (f64, f64) {
        let n = Vector3::new((x - p[(0, 2)]) / p[(0, 0)], (y - p[(1, 2)]) / p[(1, 1)], 1.0);
        let c = r.transpose() * n;
        let (xd, yd) = cam.distort(c.x / c.z, c.y / c.z);
        (cam.fx * xd + cam.cx, cam.fy * yd + cam.cy)
    }

    fn to_rectified(cam: &Camera, r: &Matrix3<f64>, p: &Matrix3x4<f64>, u: f64, v: f64) -> (f64, f64) {
        let (x, y) = cam.undistort_normalized((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy);
        let c = r * Vector3::new(x, y, 1.0);
        (p[(0, 0)] * c.x / c.z + p[(0, 2)], p[(1, 1)] * c.y / c.z + p[(1, 2)])
    }

    /// Left rectified pixel → left input pixel.
    pub fn left_to_input(&self, x: f64, y: f64) -> (f64, f64) {
        Self::to_input(&self.calib.left, &self.r1, &self.p1, x, y)
    }

    /// Right rectified pixel → right input pixel.
    pub fn right_to_input(&self, x: f64, y: f64) -> (f64, f64) {
        Self::to_input(&self.calib.right, &self.r2, &self.p2, x, y)
    }

    /// Left input pixel → left rectified pixel.
    pub fn left_to_rectified(&self, u: f64, v: f64) -> (f64, f64) {
        Self::to_rectified(&self.calib.left, &self.r1, &self.p1, u, v)
    }

    /// Right input pixel → right rectified pixel.
    pub fn right_to_rectified(&self, u: f64, v: f64) -> (f64, f64) {
        Self::to_rectified(&self.calib.right, &self.r2, &self.p2, u, v)
    }

    /// The disparity range (px) for depths between `min_depth_m` and `max_depth_m`.
    pub fn disparity_range_px(&self, min_depth_m: f64, max_depth_m: f64) -> (f64, f64) {
        (self.disparity_at_px(max_depth_m), self.disparity_at_px(min_depth_m))
    }

    /// Disparity (px) of a point at `depth_m` along the rectified optical axis: f·B / Z.
    pub fn disparity_at_px(&self, depth_m: f64) -> f64 {
        self.focal_px() * self.baseline_m() / depth_m.max(1e-6)
    }

    /// Disparity along the baseline of a rectified match (px): x_l − x_r, or y_l − y_r when vertical.
    pub fn disparity(&self, left: (f64, f64), right: (f64, f64)) -> f64 {
        if self.vertical {
            left.1 - right.1
        } else {
            left.0 - right.0
        }
    }

    /// Triangulates a rectified match into the left camera frame (m).
    pub fn triangulate(&self, left: (f64, f64), right: (f64, f64)) -> Option<Point3<f64>> {
        self.triangulate_rectified(left, right).map(|p| self.rectified_to_left(&p))
    }

    /// The ray (left camera frame, unit) through a left rectified pixel.
    pub fn left_ray(&self, x: f64, y: f64) -> Vector3<f64> {
        let n = Vector3::new((x - self.p1[(0, 2)]) / self.p1[(0, 0)], (y - self.p1[(1, 2)]) / self.p1[(1, 1)], 1.0);
        (self.r1.transpose() * n).normalize()
    }

    /// The ray (left camera frame, unit) through a right rectified pixel, and the right centre.
    pub fn right_ray(&self, x: f64, y: f64) -> (Point3<f64>, Vector3<f64>) {
        let n = Vector3::new((x - self.p2[(0, 2)]) / self.p2[(0, 0)], (y - self.p2[(1, 2)]) / self.p2[(1, 1)], 1.0);
        // Rectified right frame = R2 · right frame; left = Rᵀ(right − T).
        let r = self.calib.r_matrix();
        let dir = r.transpose() * (self.r2.transpose() * n);
        let centre = -(r.transpose() * self.calib.t_vector());
        (Point3::from(centre), dir.normalize())
    }
}
