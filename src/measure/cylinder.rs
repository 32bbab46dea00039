//! The cylinder from tangent planes and surface points, by weighted Gauss–Newton.
//!
//! Each silhouette line back-projects to a plane through its camera centre tangent to the
//! cylinder: the axis is parallel to every such plane and lies at distance r from it. Four planes
//! (two per camera) fix axis and radius when the baseline is not parallel to the axis (vertical
//! rig). With a horizontal baseline and a near-horizontal line the two cameras' planes nearly
//! coincide, so the range along the viewing direction comes from triangulated ice texture: each
//! surface point lies at distance r from the axis. Both kinds of residual enter one weighted
//! least-squares problem, each weighted by its own measured scatter, so the solver uses whichever
//! the geometry makes informative; the covariance of that fit is the reported uncertainty.

use super::texture::line_fit;
use nalgebra::{Matrix3, Point3, Vector2, Vector3, Vector4};

/// A tangent plane `n · X + d = 0` (|n| = 1) with its side and uncertainty.
#[derive(Debug, Clone, Copy)]
pub struct TangentPlane {
    /// Plane coefficients (n, d) in the rectified left frame (m).
    pub plane: Vector4<f64>,
    /// A direction from the plane's camera centre into the band (any point on the ray through
    /// the band's centre minus the centre): tells on which side of the plane the axis lies.
    pub inward: Vector3<f64>,
    /// 1σ position uncertainty of the plane at the conductor (m).
    pub sigma_m: f64,
    /// The systematic accuracy floor of the plane's position at the conductor (m): what its tilt
    /// is known to over the conductor's length, beyond the random `sigma_m`.
    pub floor_m: f64,
    /// The centre of the camera the plane comes from (m).
    pub centre: Point3<f64>,
}

/// The fitted cylinder.
#[derive(Debug, Clone, Copy)]
pub struct CylinderFit {
    /// A point on the axis: the foot of the perpendicular from the left camera centre (m).
    pub axis_point: Point3<f64>,
    /// Unit axis direction.
    pub axis_dir: Vector3<f64>,
    /// Radius (m).
    pub radius_m: f64,
    /// 1σ of the radius (m).
    pub radius_sigma_m: f64,
    /// 1σ of the distance from the left camera centre to the axis (m).
    pub distance_sigma_m: f64,
    /// Surface points given weight after robust reweighting.
    pub points_used: usize,
    /// Robust scatter of the point residuals (m).
    pub point_sigma_m: f64,
}

impl CylinderFit {
    /// How far `p` misses being tangent to this cylinder (m): the axis's distance from the plane
    /// less the radius, signed (positive: the plane passes outside the surface).
    pub fn plane_miss_m(&self, p: &TangentPlane) -> f64 {
        (p.plane.xyz().dot(&self.axis_point.coords) + p.plane.w).abs() - self.radius_m
    }
}

/// Why the cylinder could not be fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitFailure {
    /// Fewer than two planes, or planes that do not share a direction.
    BadPlanes,
    /// Too few surface points for a rig whose planes cannot fix the range.
    TooFewPoints,
    /// The normal equations are singular (degenerate geometry).
    Degenerate,
}

/// One plane as a 2D line across the axis: unit normal m, offset c, side s, σ (m·q + c = s·r).
type Line2 = (Vector2<f64>, f64, f64, f64);

/// Buffers of [`fit`], reused from one fit to the next.
#[derive(Default)]
pub struct FitScratch {
    lines: Vec<Line2>,
    q2: Vec<Vector2<f64>>,
    rhos: Vec<f64>,
    abs_res: Vec<f64>,
}

/// Fits the cylinder. Planes and points are in the rectified left frame (m); the first two planes
/// must be one camera's two silhouettes.
pub fn fit(planes: &[TangentPlane], points: &[Point3<f64>], min_points: usize, scratch: &mut FitScratch) -> Result<CylinderFit, FitFailure> {
    let FitScratch { lines, q2, rhos, abs_res } = scratch;
    if planes.len() < 2 {
        return Err(FitFailure::BadPlanes);
    }
    // Axis direction: the direction most nearly parallel to every plane.
    let mut m = Matrix3::zeros();
    for p in planes {
        let n = p.plane.xyz();
        m += n * n.transpose();
    }
    let eig = m.symmetric_eigen();
    let mut order = [0, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let mut a: Vector3<f64> = eig.eigenvectors.column(order[0]).into_owned();
    // Planes that nearly coincide (a baseline along the conductor) fix the axis direction only
    // across them; the tilt towards the second eigenvector comes from the points then.
    if points.len() >= min_points.max(10) {
        let mid: Vector3<f64> = eig.eigenvectors.column(order[1]).into_owned();
        let spread = (eig.eigenvalues[order[1]] - eig.eigenvalues[order[0]]).max(0.0);
        let sigma_n = planes.iter().map(|p| p.sigma_m.max(p.floor_m)).fold(0.0, f64::max);
        if let Some(k) = points_tilt(points, &a, &mid, spread, sigma_n, rhos, abs_res) {
            tracing::debug!(a_planes = ?a.as_slice(), mid = ?mid.as_slice(), k, spread, sigma_n, "axis tilt");
            a = (a + mid * k).normalize();
        }
    }
    if a.x < 0.0 {
        a = -a;
    }
    let e1 = if a.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let e1 = (e1 - a * e1.dot(&a)).normalize();
    let e2 = a.cross(&e1);
    let to2 = |v: &Vector3<f64>| Vector2::new(v.dot(&e1), v.dot(&e2));
    // 2D lines: m·q + c = s·r.
    lines.clear();
    for p in planes {
        let n2 = to2(&p.plane.xyz());
        let norm = n2.norm();
        if norm < 0.5 {
            return Err(FitFailure::BadPlanes);
        }
        let s = if n2.dot(&to2(&p.inward)) >= 0.0 { 1.0 } else { -1.0 };
        lines.push((n2 / norm, p.plane.w / norm, s, p.sigma_m.max(1e-7)));
    }
    q2.clear();
    q2.extend(points.iter().map(|p| to2(&p.coords)));

    // Initial guess from the first camera's two planes (through its centre c) and the points.
    let c = to2(&planes[0].centre.coords);
    let (m1, _, s1, _) = lines[0];
    let (m2, _, s2, _) = lines[1];
    let b = (m1 * s1 + m2 * s2).normalize();
    let sin_a = (s1 * m1.dot(&b)).clamp(1e-6, 0.999);
    let cos2 = 1.0 - sin_a * sin_a;
    rhos.clear();
    rhos.extend(
        q2.iter()
            .map(|q| {
                let q = q - c;
                let qb = q.dot(&b);
                (qb + (qb * qb - cos2 * q.norm_squared()).max(0.0).sqrt()) / cos2
            })
            .filter(|r| r.is_finite() && *r > 0.0),
    );
    let mut x = if rhos.len() >= min_points.max(3) {
        let rho = median(rhos);
        Vector3::new(c.x + rho * b.x, c.y + rho * b.y, rho * sin_a)
    } else if lines.len() >= 3 {
        // Linear solve of the planes alone.
        let mut ata = Matrix3::zeros();
        let mut atb = Vector3::zeros();
        for (m, c, s, sig) in lines.iter() {
            let row = Vector3::new(m.x, m.y, -s) / *sig;
            ata += row * row.transpose();
            atb += row * (-c / sig);
        }
        ata.try_inverse().ok_or(FitFailure::Degenerate)? * atb
    } else {
        return Err(FitFailure::TooFewPoints);
    };
    if rhos.len() < min_points && planes.len() < 4 {
        return Err(FitFailure::TooFewPoints);
    }

    // Robust scale of the point residuals at the initial guess.
    let resid = |x: &Vector3<f64>, q: &Vector2<f64>| (Vector2::new(x.x, x.y) - q).norm() - x.z;
    abs_res.clear();
    abs_res.extend(q2.iter().map(|q| resid(&x, q).abs()));
    let point_sigma = if abs_res.is_empty() { 1.0 } else { (1.4826 * median(abs_res)).max(1e-5) };
    let huber = 2.0 * point_sigma;
    let mut normal = Matrix3::zeros();
    let mut used = 0;
    for _ in 0..15 {
        normal = Matrix3::zeros();
        let mut g = Vector3::zeros();
        for (m, c, s, sig) in lines.iter() {
            let r = (m.dot(&Vector2::new(x.x, x.y)) + c - s * x.z) / sig;
            let j = Vector3::new(m.x, m.y, -s) / *sig;
            normal += j * j.transpose();
            g += j * r;
        }
        used = 0;
        for q in q2.iter() {
            let d = Vector2::new(x.x, x.y) - q;
            let dist = d.norm().max(1e-12);
            let r = dist - x.z;
            let w = if r.abs() <= huber { 1.0 } else if r.abs() < 6.0 * huber { huber / r.abs() } else { 0.0 };
            if w == 0.0 {
                continue;
            }
            used += 1;
            let j = Vector3::new(d.x / dist, d.y / dist, -1.0) / point_sigma;
            normal += j * j.transpose() * w;
            g += j * (r / point_sigma) * w;
        }
        let step = normal.try_inverse().ok_or(FitFailure::Degenerate)? * g;
        x -= step;
        if step.norm() < 1e-10 {
            break;
        }
    }
    let cov = normal.try_inverse().ok_or(FitFailure::Degenerate)?;
    let q = Vector2::new(x.x, x.y);
    let dist_dir = Vector2::new(x.x, x.y).normalize();
    let dist_var = dist_dir.x * dist_dir.x * cov[(0, 0)] + 2.0 * dist_dir.x * dist_dir.y * cov[(0, 1)] + dist_dir.y * dist_dir.y * cov[(1, 1)];
    if x.z.is_nan() || x.z <= 0.0 || !cov[(2, 2)].is_finite() {
        return Err(FitFailure::Degenerate);
    }
    Ok(CylinderFit {
        axis_point: Point3::from(e1 * q.x + e2 * q.y),
        axis_dir: a,
        radius_m: x.z,
        radius_sigma_m: cov[(2, 2)].max(0.0).sqrt(),
        distance_sigma_m: dist_var.max(0.0).sqrt(),
        points_used: used,
        point_sigma_m: point_sigma,
    })
}

/// The tilt k of the points' line towards `mid` (v = v₀ + k·u, u along `a`, v along `mid`),
/// robustly (the line through the medians of eight slices along the axis, then least squares
/// over the points within 3σ of it), shrunk towards the planes' own direction by how well they fix
/// it: planes whose normals spread by `spread` (eigenvalue gap of Σ n nᵀ) with a position scatter
/// `sigma_n` (m) over the points' length. `None` without a usable spread of points along the axis.
fn points_tilt(points: &[Point3<f64>], a: &Vector3<f64>, mid: &Vector3<f64>, spread: f64, sigma_n: f64, us: &mut Vec<f64>, res: &mut Vec<f64>) -> Option<f64> {
    us.clear();
    us.extend(points.iter().map(|p| p.coords.dot(a)));
    us.sort_by(|x, y| x.total_cmp(y));
    let n = us.len();
    let (lo, hi) = (us[n / 20], us[n - 1 - n / 20]);
    if hi.is_nan() || lo.is_nan() || hi <= lo {
        return None;
    }
    // Medians of v in eight slices along u.
    const SLICES: usize = 8;
    let mut meds = [(0.0, 0.0); SLICES];
    let mut count = 0;
    for (i, m) in meds.iter_mut().enumerate() {
        let (a0, a1) = (lo + (hi - lo) * i as f64 / SLICES as f64, lo + (hi - lo) * (i + 1) as f64 / SLICES as f64);
        res.clear();
        res.extend(points.iter().filter(|p| (a0..a1).contains(&p.coords.dot(a))).map(|p| p.coords.dot(mid)));
        if res.len() >= 3 {
            *m = (0.5 * (a0 + a1), median(res));
            count += 1;
        } else {
            *m = (f64::NAN, f64::NAN);
        }
    }
    if count < 3 {
        return None;
    }
    // The slices that had points, packed to the front.
    let mut packed = [(0.0, 0.0); SLICES];
    for (slot, m) in packed.iter_mut().zip(meds.iter().filter(|m| m.0.is_finite())) {
        *slot = *m;
    }
    let (mut v0, mut k) = line_fit(&packed[..count]);
    let uv = |p: &Point3<f64>| (p.coords.dot(a), p.coords.dot(mid));
    for _ in 0..3 {
        res.clear();
        res.extend(points.iter().map(|p| {
            let (u, v) = uv(p);
            (v - v0 - k * u).abs()
        }));
        let scale = (1.4826 * median(res)).max(1e-6);
        let inliers = points.iter().map(&uv).filter(|&(u, v)| (v - v0 - k * u).abs() < 3.0 * scale);
        let (n, su, sv) = inliers.clone().fold((0.0, 0.0, 0.0), |s, (u, v)| (s.0 + 1.0, s.1 + u, s.2 + v));
        if n < 10.0 {
            return None;
        }
        let (mu, mv) = (su / n, sv / n);
        let (sxx, sxy) = inliers.fold((0.0, 0.0), |s, (u, v)| (s.0 + (u - mu).powi(2), s.1 + (u - mu) * (v - mv)));
        // The planes' constraint on k: Σ(n·a)² grows by spread·k², each plane known to
        // sigma_n over the points' length.
        let length = (sxx / n).sqrt().max(1e-6);
        k = sxy / (sxx + scale.powi(2) * spread * (length / sigma_n.max(1e-9)).powi(2));
        v0 = mv - k * mu;
    }
    Some(k)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tangent_planes_from(centre: Point3<f64>, axis_p: Point3<f64>, a: Vector3<f64>, r: f64) -> [TangentPlane; 2] {
        // Two planes through `centre` containing direction a and tangent to the cylinder.
        let w = axis_p - centre;
        let perp = w - a * w.dot(&a);
        let d = perp.norm();
        let u = perp / d;
        let v = a.cross(&u);
        let sa = r / d;
        let ca = (1.0 - sa * sa).sqrt();
        [1.0, -1.0].map(|sgn| {
            let n = (u * sa * -1.0 + v * ca * sgn).normalize();
            let n = if n.dot(&perp) > 0.0 { -n } else { n };
            let n = n * 1.0;
            TangentPlane { plane: Vector4::new(n.x, n.y, n.z, -n.dot(&centre.coords)), inward: perp, sigma_m: 1e-5, floor_m: 1e-5, centre }
        })
    }

    #[test]
    fn four_planes_of_a_vertical_rig_fix_the_radius_without_points() {
        let (axis_p, a, r) = (Point3::new(0.0, 0.01, 1.5), Vector3::new(1.0, 0.02, 0.1).normalize(), 0.041);
        let mut planes = tangent_planes_from(Point3::origin(), axis_p, a, r).to_vec();
        planes.extend(tangent_planes_from(Point3::new(0.0, 0.2, 0.0), axis_p, a, r));
        let f = fit(&planes, &[], 20, &mut FitScratch::default()).expect("fit");
        assert!((f.radius_m - r).abs() < 1e-6, "radius {}", f.radius_m);
    }

    #[test]
    fn planes_no_one_cylinder_meets_miss_it() {
        let (axis_p, a, r) = (Point3::new(0.0, 0.01, 1.5), Vector3::new(1.0, 0.02, 0.1).normalize(), 0.041);
        let (c1, c2) = (Point3::origin(), Point3::new(0.0, 0.2, 0.0));
        let four = |r2: f64| {
            let mut planes = tangent_planes_from(c1, axis_p, a, r).to_vec();
            planes.extend(tangent_planes_from(c2, axis_p, a, r2));
            let f = fit(&planes, &[], 20, &mut FitScratch::default()).expect("fit");
            (f, planes.iter().map(|p| f.plane_miss_m(p)).collect::<Vec<_>>())
        };
        // One cylinder's silhouettes are its tangent planes.
        let (_, misses) = four(r);
        assert!(misses.iter().all(|m| m.abs() < 1e-7), "{misses:?}");
        // A section 4 mm wider seen from the second camera (ice out of round): no circle is
        // tangent to all four planes; the fit leaves each missing by a part of the 2 mm.
        let (wide, misses) = four(r + 0.002);
        let rms = (misses.iter().map(|m| m * m).sum::<f64>() / 4.0).sqrt();
        assert!(rms > 3e-4 && rms < 2e-3, "misses {misses:?} m, radius {}", wide.radius_m);
    }

    #[test]
    fn points_fix_the_depth_tilt_that_nearly_coinciding_planes_cannot() {
        // A conductor receding at 15° in depth before a horizontal rig: the four tangent planes
        // all nearly contain the baseline, so a 1.5 mrad turn of one plane (a pixel and a half
        // over a 1000 px line) swings the axis by degrees; the points hold it.
        let yaw: f64 = 15f64.to_radians();
        let (axis_p, a, r) = (Point3::new(0.0, 0.05, 1.5), Vector3::new(yaw.cos(), 0.0, yaw.sin()), 0.02);
        let mut planes = tangent_planes_from(Point3::origin(), axis_p, a, r).to_vec();
        planes.extend(tangent_planes_from(Point3::new(0.1, 0.0, 0.0), axis_p, a, r));
        let n = planes[1].plane.xyz();
        let tilted = (n + a * 1.5e-3).normalize();
        let c = planes[1].centre.coords;
        planes[1].plane = Vector4::new(tilted.x, tilted.y, tilted.z, -tilted.dot(&c));
        let mut rng = crate::synth::Rng::new(2);
        let pts: Vec<Point3<f64>> = (0..300)
            .map(|i| {
                // Points on the front of the surface along 0.8 m of the axis, 5 mm depth noise.
                let s = i as f64 / 300.0 * 0.8 - 0.4;
                let ang = rng.range(-1.0, 1.0);
                let on_axis = axis_p + a * s;
                let towards_camera = (Point3::origin() - on_axis).normalize();
                let side = a.cross(&towards_camera).normalize();
                let p = on_axis + (towards_camera * ang.cos() + side * ang.sin()) * r;
                p + p.coords.normalize() * (0.005 * rng.normal())
            })
            .collect();
        let f = fit(&planes, &pts, 20, &mut FitScratch::default()).expect("fit");
        let off = f.axis_dir.dot(&a).abs().min(1.0).acos().to_degrees();
        assert!(off < 1.0, "axis {off:.2}° off");
        assert!((f.radius_m - r).abs() < 0.02 * r, "radius {} vs {r}", f.radius_m);
    }

    #[test]
    fn horizontal_rig_uses_surface_points_for_range() {
        let (axis_p, a, r) = (Point3::new(0.0, 0.0, 1.2), Vector3::x(), 0.041);
        let mut planes = tangent_planes_from(Point3::origin(), axis_p, a, r).to_vec();
        planes.extend(tangent_planes_from(Point3::new(0.12, 0.0, 0.0), axis_p, a, r));
        let mut rng = crate::synth::Rng::new(1);
        let pts: Vec<Point3<f64>> = (0..200)
            .map(|i| {
                let ang = rng.range(-1.0, 1.0);
                let p = Point3::new(i as f64 * 0.004 - 0.4, -r * ang.sin(), 1.2 - r * ang.cos() + 0.003 * rng.normal());
                if i % 10 == 0 { Point3::new(p.x, p.y, p.z - 0.3) } else { p }
            })
            .collect();
        let f = fit(&planes, &pts, 20, &mut FitScratch::default()).expect("fit");
        assert!((f.radius_m - r).abs() < 2e-4, "radius {} vs {r}", f.radius_m);
        assert!(f.radius_sigma_m < 2e-4 && f.radius_sigma_m > 1e-6, "sigma {}", f.radius_sigma_m);
        assert!(f.points_used < 190, "outliers kept: {}", f.points_used);
    }
}
