//! Key-point matches checked against the fitted cylinder (issue 16, part 3): a match joins the
//! fit only when its disparity agrees, within its uncertainty, with the disparity the cylinder's
//! near surface has at its left pixel; the others are counted and left out.

use super::cylinder::CylinderFit;
use crate::stereo::Rectifier;
use nalgebra::{Matrix3x4, Vector3};

/// 1σ of a key-point match's disparity (px): the bound on the NCC parabola's pull towards whole
/// pixels (about 0.3 px, `pipeline::refine`'s sub-pixel test).
pub const MATCH_SIGMA_PX: f64 = 0.3;

/// A match within this many σ of the surface is consistent with it (3σ: 99.7 % of a Gaussian).
pub const CONSISTENT_SIGMAS: f64 = 3.0;

/// Depth (m, along the rectified left optical axis) where the ray through left rectified pixel
/// `(x, y)` first meets the cylinder; `None` when it misses.
pub fn near_surface_depth(fit: &CylinderFit, p1: &Matrix3x4<f64>, x: f64, y: f64) -> Option<f64> {
    let v = Vector3::new((x - p1[(0, 2)]) / p1[(0, 0)], (y - p1[(1, 2)]) / p1[(1, 1)], 1.0);
    let u = fit.axis_dir.normalize();
    let a = fit.axis_point.coords;
    // |(t·v − a)⊥u|² = r², a quadratic in t; the smaller root is the near surface.
    let (vp, ap) = (v - u * v.dot(&u), a - u * a.dot(&u));
    let (qa, qb, qc) = (vp.norm_squared(), -2.0 * vp.dot(&ap), ap.norm_squared() - fit.radius_m * fit.radius_m);
    let disc = qb * qb - 4.0 * qa * qc;
    if qa < 1e-18 || disc < 0.0 {
        return None;
    }
    let t = (-qb - disc.sqrt()) / (2.0 * qa);
    (t > 0.0).then_some(t)
}

/// True when the rectified match `[x_l, y_l, x_r, y_r]` lies on the fitted surface: its disparity
/// within [`CONSISTENT_SIGMAS`] σ of the predicted one, σ combining [`MATCH_SIGMA_PX`] with the
/// fit's own point scatter expressed as disparity at that depth (σ_d = d · σ_Z / Z).
pub fn consistent(fit: &CylinderFit, rect: &Rectifier, m: &[f64; 4]) -> bool {
    let Some(z) = near_surface_depth(fit, rect.p1(), m[0], m[1]) else { return false };
    let predicted = rect.disparity_at_px(z);
    let measured = rect.disparity((m[0], m[1]), (m[2], m[3]));
    let sigma = MATCH_SIGMA_PX.hypot(predicted * fit.point_sigma_m / z);
    (measured - predicted).abs() <= CONSISTENT_SIGMAS * sigma
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    fn fit() -> CylinderFit {
        // A 30 mm conductor along x, 5 m ahead.
        CylinderFit { axis_point: Point3::new(0.0, 0.0, 5.0), axis_dir: Vector3::new(1.0, 0.0, 0.0), radius_m: 0.015, radius_sigma_m: 0.0, distance_sigma_m: 0.0, points_used: 0, point_sigma_m: 0.0 }
    }

    #[test]
    fn the_ray_meets_the_near_surface() {
        let p1 = Matrix3x4::new(1000.0, 0.0, 640.0, 0.0, 0.0, 1000.0, 480.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        // The pixel on the axis' image: the near surface is r in front of the axis.
        let z = near_surface_depth(&fit(), &p1, 700.0, 480.0).unwrap();
        assert!((z - 4.985).abs() < 1e-9, "{z}");
        // 10 px above the axis' image (2 r = 6 px across at 5 m): the ray misses.
        assert!(near_surface_depth(&fit(), &p1, 700.0, 470.0).is_none());
    }
}
