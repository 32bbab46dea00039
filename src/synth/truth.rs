//! Exact scene geometry and the ground truth it implies: correspondences, silhouettes, diameter.
//!
//! Frames: the left camera frame is the world frame (metres, x right, y down, z forward);
//! `X_right = R · X_left + T`.

use super::body::{self, Body, Icicle, Occluder, Part, Section, SurfaceHit, Trees};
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
    /// A tree line on the plane z = `wall_z_m`: leaves where `Truth::trees` says, sky between.
    Trees,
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
    /// Wall depth (m), used when `background` is `Wall` or `Trees`.
    pub wall_z_m: f64,
    /// The conductor's cross-section (`Circle`: a cylinder of `diameter_m`).
    pub section: Section,
    /// Icicles hanging from the shell, sorted by axial coordinate.
    pub icicles: Vec<Icicle>,
    /// Members crossing between the cameras and the conductor.
    pub occluders: Vec<Occluder>,
    /// The foliage of a `Trees` background.
    pub trees: Option<Trees>,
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
    /// A member crossing in front of the conductor at this point.
    Occluder(Point3<f64>),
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
        if self.is_plain() {
            if let Some(t) = self.hit_cylinder(o, d) {
                return Hit::Conductor(o + d * t);
            }
        } else if let Some(h) = self.hit_foreground(o, d) {
            let p = o + d * h.t;
            return if h.part == Part::Occluder { Hit::Occluder(p) } else { Hit::Conductor(p) };
        }
        self.background_hit(o, d)
    }

    /// What a ray that misses every foreground object sees.
    pub fn background_hit(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Hit {
        if matches!(self.background, Background::Wall | Background::Trees) && d.z > 1e-9 {
            let t = (self.wall_z_m - o.z) / d.z;
            if t > 0.0 {
                let p = o + d * t;
                match (self.background, &self.trees) {
                    (Background::Trees, Some(tr)) if !tr.leaf(p.x, p.y) => {}
                    _ => return Hit::Wall(p),
                }
            }
        }
        Hit::Sky(*d)
    }

    /// True for today's scenes: a circular cylinder and nothing else in front of the background
    /// (their rays take the original code path, so they render bit for bit as before).
    pub fn is_plain(&self) -> bool {
        self.section == Section::Circle && self.icicles.is_empty() && self.occluders.is_empty()
    }

    /// The conductor body as the ray tracer sees it.
    pub fn body(&self) -> Body<'_> {
        Body { p0: self.axis_point, a: self.axis_dir, diameter_m: self.diameter_m, section: &self.section }
    }

    /// First hit of a ray on the body, an icicle or an occluder, with its normal.
    pub fn hit_foreground(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<SurfaceHit> {
        let mut best: Option<SurfaceHit> = self.body().hit(o, d).map(|(t, normal)| SurfaceHit { t, normal, part: Part::Body });
        let mut take = |h: Option<(f64, Vector3<f64>)>, part: Part| {
            if let Some((t, normal)) = h {
                if best.map_or(true, |b| t < b.t) {
                    best = Some(SurfaceHit { t, normal, part });
                }
            }
        };
        for ic in self.icicles_near(o, d) {
            take(body::hit_icicle(o, d, ic), Part::Icicle);
        }
        for oc in &self.occluders {
            take(body::hit_occluder(o, d, oc), Part::Occluder);
        }
        best
    }

    /// The icicles a ray can reach: those whose axial coordinate lies within reach of where the
    /// ray passes the axis (the list is sorted by it).
    fn icicles_near(&self, o: &Point3<f64>, d: &Vector3<f64>) -> &[Icicle] {
        if self.icicles.is_empty() {
            return &[];
        }
        let reach = self.icicles.iter().map(|i| i.length_m + i.radius_m).fold(0.0, f64::max) + self.body().bounding_radius_m();
        let a = self.axis_dir;
        let w = o - self.axis_point;
        let b = d.dot(&a);
        let denom = 1.0 - b * b;
        if denom < 1e-6 {
            return &self.icicles;
        }
        let t = (b * w.dot(&a) - w.dot(d)) / denom;
        let closest = (w + d * t) - a * (w.dot(&a) + t * b);
        if closest.norm() > reach * 1.5 {
            return &[];
        }
        let s_c = w.dot(&a) + t * b;
        let half = reach * 1.5 / denom.sqrt();
        let s_of = |i: &Icicle| (Point3::from(i.base) - self.axis_point).dot(&a);
        let lo = self.icicles.partition_point(|i| s_of(i) < s_c - half);
        let hi = self.icicles.partition_point(|i| s_of(i) <= s_c + half);
        &self.icicles[lo..hi.max(lo)]
    }

    /// The section's width perpendicular to the view, mean of the two cameras (m): what a
    /// measurement of the silhouettes should report. Equal to `diameter_m` for a circle.
    pub fn extent_m(&self) -> f64 {
        let (l, r) = self.extents_m();
        if self.section == Section::Circle {
            return self.diameter_m;
        }
        0.5 * (l + r)
    }

    /// The section's width perpendicular to each camera's view (left, right) (m).
    pub fn extents_m(&self) -> (f64, f64) {
        let b = self.body();
        (b.extent_m(&Point3::origin()), b.extent_m(&self.right_centre()))
    }

    /// Diameter of the circle with the section's area (m), icicles not included.
    pub fn area_equivalent_diameter_m(&self) -> f64 {
        self.body().area_equivalent_diameter_m()
    }

    /// True when nothing lies between camera centre `c` and point `p` (m, left frame).
    fn visible_from(&self, c: &Point3<f64>, p: &Point3<f64>) -> bool {
        let dist = (p - c).norm();
        let d = (p - c) / dist;
        self.hit_foreground(c, &d).map_or(true, |h| h.t > dist - 1e-7 * dist.max(1.0))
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
        if !self.is_plain() || self.background == Background::Trees {
            return self.correspond_general(x, y);
        }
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
            Hit::Occluder(_) => return None,
            Hit::Sky(d) => {
                if self.hit_cylinder(&c_r, &d).is_some() {
                    return None;
                }
                (self.right.project(&Point3::from(self.r * d))?, false)
            }
        };
        self.in_image(pixel.x, pixel.y).then_some(Correspondence { x_right: pixel.x, y_right: pixel.y, on_conductor })
    }

    /// `correspond` for scenes with icicles, occluders or a non-circular section: visibility
    /// from the right camera by tracing back from it.
    fn correspond_general(&self, x: f64, y: f64) -> Option<Correspondence> {
        let c_r = self.right_centre();
        let (point, on_conductor) = match self.trace(Eye::Left, x, y) {
            Hit::Conductor(p) => (Some(p), true),
            Hit::Wall(p) | Hit::Occluder(p) => (Some(p), false),
            Hit::Sky(d) => {
                if self.hit_foreground(&c_r, &d).is_some() {
                    return None;
                }
                if let Hit::Wall(_) = self.background_hit(&c_r, &d) {
                    return None;
                }
                (None, false)
            }
        };
        let pixel = match point {
            Some(p) => {
                if !self.visible_from(&c_r, &p) {
                    return None;
                }
                self.right.project(&Point3::from(self.r * p.coords + self.t))?
            }
            None => {
                let Hit::Sky(d) = self.trace(Eye::Left, x, y) else { return None };
                self.right.project(&Point3::from(self.r * d))?
            }
        };
        self.in_image(pixel.x, pixel.y).then_some(Correspondence { x_right: pixel.x, y_right: pixel.y, on_conductor })
    }

    /// True when left pixel (x, y) sees the conductor.
    pub fn on_conductor_left(&self, x: f64, y: f64) -> bool {
        matches!(self.trace(Eye::Left, x, y), Hit::Conductor(_))
    }

    /// The exact rows where the conductor's silhouette crosses image column `u` of a camera
    /// (top, bottom), found by bisection on the ray–cylinder test to 1e-7 px. The body alone:
    /// icicles and occluders are not part of the silhouette.
    pub fn silhouette_rows(&self, eye: Eye, u: f64) -> Option<(f64, f64)> {
        let hits = |v: f64| {
            let (o, d) = self.ray(eye, u, v);
            if self.section == Section::Circle {
                self.hit_cylinder(&o, &d).is_some()
            } else {
                self.body().hit(&o, &d).is_some()
            }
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
