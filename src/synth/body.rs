//! The geometry beyond a plain cylinder: an elliptic (eccentric) ice shell, a bare stranded
//! conductor, icicles, a member crossing in front, and a tree line; exact ray hits and the
//! section's true extent.
//!
//! Section coordinates: `u` is gravity (+y of the left camera) made perpendicular to the axis,
//! `v = axis × u`; a point's axial coordinate is `s = (p − axis_point) · axis`.

use nalgebra::{Point3, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// The conductor's outer cross-section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Section {
    /// A circle of the truth's `diameter_m` about the axis (today's scenes).
    #[default]
    Circle,
    /// An elliptic ice shell (eccentric ice): semi-axes (m), the major axis at `angle_rad` from
    /// `u` towards `v`, its centre `offset_m` (u, v) from the conductor axis.
    Ellipse {
        /// Semi-major axis (m).
        semi_major_m: f64,
        /// Semi-minor axis (m).
        semi_minor_m: f64,
        /// Angle of the major axis from `u` towards `v` (rad).
        angle_rad: f64,
        /// Centre of the shell relative to the conductor axis, (u, v) in m.
        offset_m: [f64; 2],
    },
    /// A bare stranded conductor: an outer layer of `strands` wires whose centres lie on a circle
    /// of `layer_radius_m`, laid helically with lay length `lay_m`, over a core of that radius.
    /// A point belongs to a wire when its distance to the wire's centre line, measured in the
    /// section plane, is at most `wire_radius_m` (the solid the renderer and the truth share).
    Stranded {
        /// Wires in the outer layer.
        strands: u32,
        /// Wire radius (m).
        wire_radius_m: f64,
        /// Radius of the wire centres (m).
        layer_radius_m: f64,
        /// Lay length: axial distance of one full turn (m).
        lay_m: f64,
        /// Angle of wire 0 at s = 0 (rad).
        phase_rad: f64,
    },
}

/// A cone of ice hanging straight down (+y) from the bottom of the shell.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Icicle {
    /// Centre of the cone's base, inside the shell (m, left frame).
    pub base: [f64; 3],
    /// Base radius (m).
    pub radius_m: f64,
    /// Length from base to tip (m).
    pub length_m: f64,
}

/// An infinite cylinder between the cameras and the conductor (a lattice member, a spacer rod).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Occluder {
    /// A point on its axis (m, left frame).
    pub point: [f64; 3],
    /// Unit direction of its axis.
    pub dir: [f64; 3],
    /// Radius (m).
    pub radius_m: f64,
}

/// A tree line on the background plane: foliage where a noise field exceeds a threshold, sky
/// through the gaps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Trees {
    /// Seed of the foliage field.
    pub seed: u64,
    /// Threshold of the foliage field (lower: denser foliage), in [-1, 1].
    pub threshold: f64,
    /// Spatial frequency of the foliage field (cycles per metre on the plane).
    pub scale_per_m: f64,
}

impl Trees {
    /// True when the background plane at (x, y) holds leaves.
    pub fn leaf(&self, x: f64, y: f64) -> bool {
        super::texture::fractal3(self.seed, [x, y, 0.0], self.scale_per_m, 5, 0.6) > self.threshold
    }
}

/// Which part of the scene a ray hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// The conductor's shell or strands.
    Body,
    /// An icicle (ice, part of the conductor).
    Icicle,
    /// The occluding member.
    Occluder,
}

/// A ray's first hit on a foreground object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// Distance along the unit ray (m).
    pub t: f64,
    /// Outward unit normal.
    pub normal: Vector3<f64>,
    /// What was hit.
    pub part: Part,
}

/// The section basis (u, v) for an axis direction.
pub fn basis(axis: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let g = Vector3::new(0.0, 1.0, 0.0);
    let u = (g - axis * g.dot(axis)).try_normalize(1e-12).unwrap_or_else(|| Vector3::new(1.0, 0.0, 0.0));
    (u, axis.cross(&u))
}

/// Entry and exit distances of a ray through an infinite circular cylinder.
pub fn cylinder_interval(o: &Point3<f64>, d: &Vector3<f64>, p0: &Point3<f64>, a: &Vector3<f64>, r: f64) -> Option<(f64, f64)> {
    let w = o - p0;
    let dp = d - a * d.dot(a);
    let wp = w - a * w.dot(a);
    let qa = dp.dot(&dp);
    if qa < 1e-15 {
        return None;
    }
    let qb = 2.0 * wp.dot(&dp);
    let qc = wp.dot(&wp) - r * r;
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    Some(((-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa)))
}

/// The body's geometry: axis, section and its basis.
#[derive(Debug, Clone, Copy)]
pub struct Body<'a> {
    /// A point on the conductor axis.
    pub p0: Point3<f64>,
    /// Unit axis.
    pub a: Vector3<f64>,
    /// Nominal diameter (m), used by `Section::Circle`.
    pub diameter_m: f64,
    /// The section.
    pub section: &'a Section,
}

impl Body<'_> {
    /// Radius of a circle about the axis containing the whole section (m).
    pub fn bounding_radius_m(&self) -> f64 {
        match *self.section {
            Section::Circle => self.diameter_m / 2.0,
            Section::Ellipse { semi_major_m, offset_m, .. } => semi_major_m + Vector2::from(offset_m).norm(),
            Section::Stranded { wire_radius_m, layer_radius_m, .. } => layer_radius_m + wire_radius_m,
        }
    }

    /// Where a unit ray from inside an ice shell (circular or elliptic) leaves it, with the
    /// outward normal there; `None` for a stranded section or a ray that does not leave.
    pub fn exit(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        match *self.section {
            Section::Stranded { .. } => None,
            _ => self.shell_crossing(o, d, true),
        }
    }

    /// First hit of a unit ray on the body, with the outward normal.
    pub fn hit(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        match *self.section {
            Section::Stranded { .. } => self.hit_stranded(o, d),
            _ => self.shell_crossing(o, d, false),
        }
    }

    /// Where a unit ray crosses a circular or elliptic shell in front of its origin, the nearer
    /// crossing or (`far`) the farther, with the outward normal; `None` for a stranded section.
    fn shell_crossing(&self, o: &Point3<f64>, d: &Vector3<f64>, far: bool) -> Option<(f64, Vector3<f64>)> {
        match *self.section {
            Section::Circle => {
                let (near, beyond) = cylinder_interval(o, d, &self.p0, &self.a, self.diameter_m / 2.0)?;
                let t = if far { beyond } else { near };
                if t <= 1e-9 {
                    return None;
                }
                let w = (o + d * t) - self.p0;
                Some((t, (w - self.a * w.dot(&self.a)).normalize()))
            }
            Section::Ellipse { semi_major_m, semi_minor_m, angle_rad, offset_m } => {
                let (u, v) = basis(&self.a);
                let w = o - self.p0;
                let (c, s) = (angle_rad.cos(), angle_rad.sin());
                // Ray in the shell's scaled frame, where the shell is the unit circle.
                let to_unit = |x: f64, y: f64| Vector2::new((x * c + y * s) / semi_major_m, (-x * s + y * c) / semi_minor_m);
                let q0 = to_unit(w.dot(&u) - offset_m[0], w.dot(&v) - offset_m[1]);
                let dq = to_unit(d.dot(&u), d.dot(&v));
                let qa = dq.dot(&dq);
                if qa < 1e-15 {
                    return None;
                }
                let qb = 2.0 * q0.dot(&dq);
                let disc = qb * qb - 4.0 * qa * (q0.dot(&q0) - 1.0);
                if disc < 0.0 {
                    return None;
                }
                let t = if far { (-qb + disc.sqrt()) / (2.0 * qa) } else { (-qb - disc.sqrt()) / (2.0 * qa) };
                if t <= 1e-9 {
                    return None;
                }
                let q = q0 + dq * t;
                // Gradient of |q|² back in (u, v).
                let (gx, gy) = (q.x / semi_major_m, q.y / semi_minor_m);
                let n = u * (gx * c - gy * s) + v * (gx * s + gy * c);
                Some((t, n.normalize()))
            }
            Section::Stranded { .. } => None,
        }
    }

    /// Signed distance in the section plane to the stranded solid, and its section normal.
    fn stranded_distance(&self, p: &Point3<f64>) -> (f64, Vector2<f64>) {
        let Section::Stranded { strands, wire_radius_m, layer_radius_m, lay_m, phase_rad } = *self.section else {
            return (f64::INFINITY, Vector2::zeros());
        };
        let (u, v) = basis(&self.a);
        let w = p - self.p0;
        let q = Vector2::new(w.dot(&u), w.dot(&v));
        let turn = phase_rad + TAU * w.dot(&self.a) / lay_m;
        let n = strands as f64;
        let rq = q.norm();
        let mut best = (rq - layer_radius_m, if rq > 0.0 { q / rq } else { Vector2::new(1.0, 0.0) });
        let k = ((q.y.atan2(q.x) - turn) * n / TAU).round();
        for j in [k - 1.0, k, k + 1.0] {
            let phi = turn + TAU * j / n;
            let diff = q - Vector2::new(phi.cos(), phi.sin()) * layer_radius_m;
            let dist = diff.norm() - wire_radius_m;
            if dist < best.0 {
                best = (dist, diff / diff.norm().max(1e-15));
            }
        }
        best
    }

    /// Sphere tracing inside the circumscribed cylinder: the section distance changes by at most
    /// `sqrt(1 + (2π R / lay)²)` per metre along any ray, so a step of distance / that bound never
    /// passes through a wire.
    fn hit_stranded(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        let Section::Stranded { wire_radius_m, layer_radius_m, lay_m, .. } = *self.section else { return None };
        let outer = layer_radius_m + wire_radius_m;
        let (t0, t1) = cylinder_interval(o, d, &self.p0, &self.a, outer)?;
        if t1 <= 1e-9 {
            return None;
        }
        let lipschitz = (1.0 + (TAU * outer / lay_m).powi(2)).sqrt() * 1.02;
        let mut t = t0.max(1e-9);
        for _ in 0..2000 {
            let p = o + d * t;
            let (dist, n2) = self.stranded_distance(&p);
            if dist < 1e-9 {
                let (u, v) = basis(&self.a);
                return Some((t, (u * n2.x + v * n2.y).normalize()));
            }
            t += (dist / lipschitz).max(1e-9);
            if t > t1 {
                return None;
            }
        }
        None
    }

    /// Width of the section perpendicular to the direction `view` from a camera centre, averaged
    /// along the axis for a stranded conductor (its outline turns with the lay).
    pub fn extent_m(&self, camera: &Point3<f64>) -> f64 {
        let (u, v) = basis(&self.a);
        let w = self.p0 - camera;
        let view = w - self.a * w.dot(&self.a);
        let view2 = Vector2::new(view.dot(&u), view.dot(&v)).normalize();
        let n = Vector2::new(-view2.y, view2.x);
        match *self.section {
            Section::Circle => self.diameter_m,
            Section::Ellipse { semi_major_m, semi_minor_m, angle_rad, .. } => {
                let (c, s) = (angle_rad.cos(), angle_rad.sin());
                let (nx, ny) = (n.x * c + n.y * s, -n.x * s + n.y * c);
                2.0 * ((semi_major_m * nx).powi(2) + (semi_minor_m * ny).powi(2)).sqrt()
            }
            Section::Stranded { strands, wire_radius_m, layer_radius_m, .. } => {
                const SAMPLES: usize = 512;
                let k = strands as f64;
                let mut sum = 0.0;
                for i in 0..SAMPLES {
                    let turn = TAU / k * i as f64 / SAMPLES as f64;
                    let (mut top, mut bottom) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
                    for j in 0..strands {
                        let phi = turn + TAU * j as f64 / k;
                        let along = layer_radius_m * (phi.cos() * n.x + phi.sin() * n.y);
                        top = top.max(along);
                        bottom = bottom.max(-along);
                    }
                    sum += top + bottom + 2.0 * wire_radius_m;
                }
                sum / SAMPLES as f64
            }
        }
    }

    /// Diameter of the circle with the section's area (m).
    pub fn area_equivalent_diameter_m(&self) -> f64 {
        match *self.section {
            Section::Circle => self.diameter_m,
            Section::Ellipse { semi_major_m, semi_minor_m, .. } => 2.0 * (semi_major_m * semi_minor_m).sqrt(),
            Section::Stranded { strands, wire_radius_m, layer_radius_m, .. } => {
                // Core disc plus the part of each wire outside it (numerically, a wire's area
                // outside the core circle through its centre is half its disc, to first order in
                // the core's curvature; the exact lens is computed).
                let (r, a) = (layer_radius_m, wire_radius_m);
                let lens = circle_overlap(r, a, r);
                let area = std::f64::consts::PI * r * r + strands as f64 * (std::f64::consts::PI * a * a - lens);
                2.0 * (area / std::f64::consts::PI).sqrt()
            }
        }
    }

    /// The lowest point of the section (along gravity) at axial coordinate `s`.
    pub fn bottom(&self, s: f64) -> Point3<f64> {
        let (u, v) = basis(&self.a);
        let centre = self.p0 + self.a * s;
        match *self.section {
            Section::Ellipse { semi_major_m, semi_minor_m, angle_rad, offset_m } => {
                let (c, sn) = (angle_rad.cos(), angle_rad.sin());
                // Support point of the ellipse in direction u: c + M⁻¹u / sqrt(uᵀM⁻¹u).
                let e1 = Vector2::new(c, sn);
                let e2 = Vector2::new(-sn, c);
                let g = Vector2::new(1.0, 0.0);
                let minv_g = e1 * (semi_major_m.powi(2) * e1.dot(&g)) + e2 * (semi_minor_m.powi(2) * e2.dot(&g));
                let q = Vector2::from(offset_m) + minv_g / g.dot(&minv_g).sqrt();
                centre + u * q.x + v * q.y
            }
            _ => centre + u * self.bounding_radius_m(),
        }
    }
}

/// Area of the intersection of two discs of radii r1, r2 whose centres are `dist` apart.
fn circle_overlap(r1: f64, r2: f64, dist: f64) -> f64 {
    if dist >= r1 + r2 {
        return 0.0;
    }
    if dist <= (r1 - r2).abs() {
        return std::f64::consts::PI * r1.min(r2).powi(2);
    }
    let a1 = ((dist * dist + r1 * r1 - r2 * r2) / (2.0 * dist * r1)).clamp(-1.0, 1.0).acos();
    let a2 = ((dist * dist + r2 * r2 - r1 * r1) / (2.0 * dist * r2)).clamp(-1.0, 1.0).acos();
    r1 * r1 * (a1 - a1.sin() * a1.cos()) + r2 * r2 * (a2 - a2.sin() * a2.cos())
}

/// First hit of a unit ray on a hanging cone, with its outward normal.
pub fn hit_icicle(o: &Point3<f64>, d: &Vector3<f64>, ic: &Icicle) -> Option<(f64, Vector3<f64>)> {
    let (l, rb) = (ic.length_m, ic.radius_m);
    let k = rb / l;
    let w = o - Point3::from(ic.base);
    // Radial components in x and z, height h = w.y + t·d.y below the base.
    let qa = d.x * d.x + d.z * d.z - k * k * d.y * d.y;
    let qb = 2.0 * (w.x * d.x + w.z * d.z + k * k * (l - w.y) * d.y);
    let qc = w.x * w.x + w.z * w.z - k * k * (l - w.y).powi(2);
    let mut roots = [f64::NAN; 2];
    if qa.abs() < 1e-15 {
        roots[0] = -qc / qb;
    } else {
        let disc = qb * qb - 4.0 * qa * qc;
        if disc < 0.0 {
            return None;
        }
        let sq = disc.sqrt();
        roots = [(-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa)];
        if roots[0] > roots[1] {
            roots.swap(0, 1);
        }
    }
    for t in roots {
        let h = w.y + t * d.y;
        if t > 1e-9 && (0.0..=l).contains(&h) {
            let p = w + d * t;
            let radial = Vector3::new(p.x, 0.0, p.z);
            let rn = radial.norm();
            if rn < 1e-15 {
                continue;
            }
            return Some((t, (radial / rn + Vector3::new(0.0, k, 0.0)).normalize()));
        }
    }
    None
}

/// First hit of a unit ray on an occluding member, with its outward normal.
pub fn hit_occluder(o: &Point3<f64>, d: &Vector3<f64>, oc: &Occluder) -> Option<(f64, Vector3<f64>)> {
    let (p0, a) = (Point3::from(oc.point), Vector3::from(oc.dir));
    let (t, _) = cylinder_interval(o, d, &p0, &a, oc.radius_m)?;
    if t <= 1e-9 {
        return None;
    }
    let w = (o + d * t) - p0;
    Some((t, (w - a * w.dot(&a)).normalize()))
}
