//! Exact scene geometry and the ground truth it implies: correspondences, silhouettes, diameter.
//!
//! Frames: the left camera frame is the world frame (metres, x right, y down, z forward);
//! `X_right = R · X_left + T`.

use crate::stereo::camera::Camera;
use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// What lies behind the conductor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Background {
    /// Sky at infinity (lab backdrop, overcast sky).
    Sky,
    /// A textured plane z = `wall_z_m` in the left camera frame.
    Wall,
}

/// A true correspondence of a left pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    /// Right image x (px, input coordinates).
    pub x_right: f64,
    /// Right image y (px, input coordinates).
    pub y_right: f64,
    /// The surface point is on the conductor (not the background).
    pub on_conductor: bool,
}

/// Which camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Eye {
    /// Left (reference) camera.
    Left,
    /// Right (second) camera.
    Right,
}

/// The geometry of a rendered scene, enough to answer every ground-truth question.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Left camera intrinsics.
    pub left: Camera,
    /// Right camera intrinsics.
    pub right: Camera,
    /// Rotation left → right.
    pub r: Matrix3<f64>,
    /// Translation left → right (m).
    pub t: Vector3<f64>,
    /// A point on the cylinder axis (m, left frame).
    pub axis_point: Point3<f64>,
    /// Unit direction of the axis.
    pub axis_dir: Vector3<f64>,
    /// Iced diameter (m).
    pub diameter_m: f64,
    /// Background kind.
    pub background: Background,
    /// Wall depth (m), used when `background` is `Wall`.
    pub wall_z_m: f64,
}

/// What a ray hits first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hit {
    /// The conductor surface at this point (left frame).
    Conductor(Point3<f64>),
    /// The wall at this point.
    Wall(Point3<f64>),
    /// The sky in this direction (left frame, unit).
    Sky(Vector3<f64>),
}

impl Truth {
    /// The right camera centre in the left frame.
    pub fn right_centre(&self) -> Point3<f64> {
        Point3::from(-(self.r.transpose() * self.t))
    }

    /// Origin and unit direction (left frame) of the ray through pixel (u, v) of a camera.
    pub fn ray(&self, eye: Eye, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        match eye {
            Eye::Left => (Point3::origin(), self.left.ray(u, v)),
            Eye::Right => (self.right_centre(), self.r.transpose() * self.right.ray(u, v)),
        }
    }

    /// Distance along a unit ray to the cylinder's near surface, if it is hit in front.
    pub fn hit_cylinder(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
        let a = self.axis_dir;
        let w = o - self.axis_point;
        let dp = d - a * d.dot(&a);
        let wp = w - a * w.dot(&a);
        let qa = dp.dot(&dp);
        if qa < 1e-15 {
            return None;
        }
        let r = self.diameter_m / 2.0;
        let qb = 2.0 * wp.dot(&dp);
        let qc = wp.dot(&wp) - r * r;
        let disc = qb * qb - 4.0 * qa * qc;
        if disc < 0.0 {
            return None;
        }
        let t = (-qb - disc.sqrt()) / (2.0 * qa);
        (t > 1e-9).then_some(t)
    }

    /// What the ray through (u, v) of a camera sees first.
    pub fn trace(&self, eye: Eye, u: f64, v: f64) -> Hit {
        let (o, d) = self.ray(eye, u, v);
        self.trace_ray(&o, &d)
    }

    /// What a ray (left frame) sees first.
    pub fn trace_ray(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Hit {
        if let Some(t) = self.hit_cylinder(o, d) {
            return Hit::Conductor(o + d * t);
        }
        if self.background == Background::Wall && d.z > 1e-9 {
            let t = (self.wall_z_m - o.z) / d.z;
            if t > 0.0 {
                return Hit::Wall(o + d * t);
            }
        }
        Hit::Sky(*d)
    }

    /// Outward unit normal of the cylinder at a surface point.
    pub fn normal(&self, p: &Point3<f64>) -> Vector3<f64> {
        let w = p - self.axis_point;
        (w - self.axis_dir * w.dot(&self.axis_dir)).normalize()
    }

    fn in_image(&self, u: f64, v: f64) -> bool {
        u >= 0.0 && v >= 0.0 && u <= self.width as f64 - 1.0 && v <= self.height as f64 - 1.0
    }

    /// The true right-image position of what left pixel (x, y) sees, or `None` when that point
    /// is hidden from the right camera or falls outside its image.
    pub fn correspond(&self, x: f64, y: f64) -> Option<Correspondence> {
        let c_r = self.right_centre();
        let (pixel, on_conductor) = match self.trace(Eye::Left, x, y) {
            Hit::Conductor(p) => {
                if self.normal(&p).dot(&(c_r - p)) <= 0.0 {
                    return None;
                }
                (self.right.project(&Point3::from(self.r * p.coords + self.t))?, true)
            }
            Hit::Wall(p) => {
                let d = (p - c_r).normalize();
                if self.hit_cylinder(&c_r, &d).is_some_and(|t| t < (p - c_r).norm()) {
                    return None;
                }
                (self.right.project(&Point3::from(self.r * p.coords + self.t))?, false)
            }
            Hit::Sky(d) => {
                if self.hit_cylinder(&c_r, &d).is_some() {
                    return None;
                }
                (self.right.project(&Point3::from(self.r * d))?, false)
            }
        };
        self.in_image(pixel.x, pixel.y).then_some(Correspondence { x_right: pixel.x, y_right: pixel.y, on_conductor })
    }

    /// True when left pixel (x, y) sees the conductor.
    pub fn on_conductor_left(&self, x: f64, y: f64) -> bool {
        matches!(self.trace(Eye::Left, x, y), Hit::Conductor(_))
    }

    /// The exact rows where the conductor's silhouette crosses image column `u` of a camera
    /// (top, bottom), found by bisection on the ray–cylinder test to 1e-7 px.
    pub fn silhouette_rows(&self, eye: Eye, u: f64) -> Option<(f64, f64)> {
        let hits = |v: f64| {
            let (o, d) = self.ray(eye, u, v);
            self.hit_cylinder(&o, &d).is_some()
        };
        // Find one row inside by scanning, then bisect both ways.
        let h = self.height as f64;
        let step = 0.5;
        let mut inside = None;
        let mut v = -0.5 * h;
        while v < 1.5 * h {
            if hits(v) {
                inside = Some(v);
                break;
            }
            v += step;
        }
        let inside = inside?;
        let bisect = |mut a: f64, mut b: f64| {
            // a inside, b outside
            for _ in 0..60 {
                let m = 0.5 * (a + b);
                if hits(m) {
                    a = m;
                } else {
                    b = m;
                }
            }
            0.5 * (a + b)
        };
        let mut out_top = inside - step;
        while hits(out_top) {
            out_top -= step;
        }
        let mut out_bot = inside + step;
        while hits(out_bot) {
            out_bot += step;
        }
        Some((bisect(inside, out_top), bisect(inside, out_bot)))
    }

    /// Distance from the left camera centre to the axis (m).
    pub fn axis_distance_m(&self) -> f64 {
        let w = Point3::origin() - self.axis_point;
        (w - self.axis_dir * w.dot(&self.axis_dir)).norm()
    }
}
