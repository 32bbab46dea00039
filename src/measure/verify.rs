//! Verification of a fitted cylinder against both images, by geometry alone.
//!
//! A hypothesis (a band in each image, a range from texture, matches or silhouettes) becomes a
//! number only when one cylinder explains both images. Two checks, neither of which depends on how
//! the ice, the light or the background look:
//!
//! - **Silhouettes**: the cylinder's tangent planes through each camera centre predict four image
//!   lines; the edge points found in each image must lie on them (most stations within a few
//!   tenths of a pixel of their own scatter). A band that pairs the conductor with a background
//!   line in one image and not in the other, or two bands of different widths, fails here.
//! - **Range**: the left image seen through the fitted surface must match the right image best at
//!   the fitted disparity, with one sharp peak: a plateau (ice streaks along a conductor parallel
//!   to the baseline: the aperture problem) or a second peak (repeated texture) means the range is
//!   not determined by the images, and the number is withheld.

use super::cylinder::CylinderFit;
use super::edges::{EdgeFit, Silhouette};
use super::locate::Line;
use nalgebra::{Matrix3, Matrix3x4, Point3, Vector3};

pub(super) mod outline;
mod range;
pub use outline::{outline_beyond, second_outline, Beyond, OutlineScratch};
pub use range::{range_agreement, RangeAgreement, RangeParams, Sample, VerifyScratch, MAX_SECOND_PEAK_SHARE, MIN_PEAK};

/// Smallest share of an edge's stations that must lie on the predicted silhouette.
pub const MIN_AGREEING_SHARE: f64 = 0.6;

/// A station agrees with the predicted silhouette within this many times its edge's own scatter
/// (and never less than [`MIN_STATION_TOL_PX`]).
pub const STATION_TOL_SIGMAS: f64 = 3.0;

/// Smallest station tolerance (px): sub-pixel edges on real images are rarely better.
pub const MIN_STATION_TOL_PX: f64 = 1.0;

/// What the silhouette check found in one image.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct SilhouetteAgreement {
    /// Edges with enough stations to be judged (0–2).
    pub edges_judged: u8,
    /// Smallest share of an edge's stations within tolerance of its predicted line.
    pub min_share: f64,
    /// Largest median station residual of an edge from its predicted line (px).
    pub max_median_px: f64,
}

/// Both checks of one fitted hypothesis.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Checks {
    /// Left image silhouettes against the cylinder.
    pub left: SilhouetteAgreement,
    /// Right image silhouettes against the cylinder.
    pub right: SilhouetteAgreement,
    /// Photo-consistency of the range.
    pub range: RangeAgreement,
    /// The most significant line beyond each chosen silhouette (left a, left b, right a, right
    /// b), `None` where the image ends first; see [`second_outline`].
    pub beyond: [Option<Beyond>; 4],
}

/// Why a hypothesis fails verification.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Failure {
    /// The silhouettes of the two images are not those of one cylinder.
    Inconsistent,
    /// The images do not fix the range (plateau, second peak, or a best match elsewhere).
    AmbiguousRange,
}

impl Checks {
    /// The first failed check, if any. `min_edges` is the number of the four silhouettes that must
    /// have been judged.
    pub fn failure(&self, min_edges: u8) -> Option<Failure> {
        let sil_ok = |s: &SilhouetteAgreement| s.edges_judged == 0 || s.min_share >= MIN_AGREEING_SHARE;
        if !sil_ok(&self.left) || !sil_ok(&self.right) || self.left.edges_judged + self.right.edges_judged < min_edges {
            return Some(Failure::Inconsistent);
        }
        let r = &self.range;
        if r.applies && !r.texture_fixes() && !r.silhouettes_settle() {
            return Some(Failure::AmbiguousRange);
        }
        None
    }

    /// The disparity uncertainty the range check leaves (px): where the images agree best a
    /// little away from the fitted disparity (within the peak), the range is not known better
    /// than that offset, nor better than the blocks fix the best offset (a broad peak);
    /// where the texture does not fix it, what the silhouettes leave.
    pub fn range_sigma_px(&self) -> f64 {
        let r = &self.range;
        if !r.applies {
            0.0
        } else if r.texture_fixes() {
            r.peak_offset_px.abs().max(r.peak_sigma_px)
        } else if r.silhouettes_settle() {
            r.silhouette_sigma_px.max(r.peak_offset_px.abs())
        } else {
            f64::INFINITY
        }
    }
}

/// The image lines of the cylinder's two tangent planes through `centre`, seen by the rectified
/// camera `p` (whose rotation is the identity: both rectified cameras share the left's axes).
pub fn predicted_silhouettes(fit: &CylinderFit, p: &Matrix3x4<f64>, centre: &Point3<f64>) -> Option<[Line; 2]> {
    let u = fit.axis_dir.try_normalize(1e-12)?;
    let v = fit.axis_point - centre;
    let v_perp = v - u * v.dot(&u);
    let d = v_perp.norm();
    let r = fit.radius_m;
    if d.is_nan() || r.is_nan() || d <= r * 1.000_001 {
        return None;
    }
    let e1 = v_perp / d;
    let e2 = u.cross(&e1);
    let (sa, ca) = (r / d, (1.0 - (r / d).powi(2)).sqrt());
    let k: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into_owned();
    let k_inv_t = k.try_inverse()?.transpose();
    let line = |sign: f64| -> Option<Line> {
        let t = e1 * ca + e2 * (sign * sa);
        let n: Vector3<f64> = u.cross(&t);
        let l = k_inv_t * n;
        let norm = l.x.hypot(l.y);
        (norm > 1e-12).then(|| Line { theta: l.y.atan2(l.x), rho: -l.z / norm })
    };
    Some([line(-1.0)?, line(1.0)?])
}

/// How the found edges of one image agree with the two predicted lines. Each edge with at least
/// `min_points` stations is judged against the predicted line nearest to it; both edges nearest
/// to the same line agree with neither.
pub fn silhouette_agreement(sil: &Silhouette, predicted: &[Line; 2], min_points: usize) -> SilhouetteAgreement {
    let mut out = SilhouetteAgreement { edges_judged: 0, min_share: 1.0, max_median_px: 0.0 };
    let mut used = [false; 2];
    for e in [&sil.a, &sil.b] {
        if e.points.len() < min_points {
            continue;
        }
        out.edges_judged += 1;
        let (cx, cy) = centroid(e);
        let i = if predicted[0].distance(cx, cy).abs() <= predicted[1].distance(cx, cy).abs() { 0 } else { 1 };
        if used[i] {
            out.min_share = 0.0;
            continue;
        }
        used[i] = true;
        let tol = (STATION_TOL_SIGMAS * e.rms_px).max(MIN_STATION_TOL_PX);
        let line = &predicted[i];
        let agree = e.points.iter().filter(|&&(x, y)| line.distance(x, y).abs() <= tol).count();
        out.min_share = out.min_share.min(agree as f64 / e.points.len() as f64);
        out.max_median_px = out.max_median_px.max(median_abs_distance(line, &e.points));
    }
    if out.edges_judged == 0 {
        out.min_share = 0.0;
    }
    out
}

fn centroid(e: &EdgeFit) -> (f64, f64) {
    let n = e.points.len().max(1) as f64;
    let (sx, sy) = e.points.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    (sx / n, sy / n)
}

/// Median of |distance| without sorting a copy: the points are few hundred at most, so a
/// selection by counting is cheap and needs no buffer.
fn median_abs_distance(line: &Line, pts: &[(f64, f64)]) -> f64 {
    let d = |p: &(f64, f64)| line.distance(p.0, p.1).abs();
    let half = pts.len() / 2;
    pts.iter().map(d).find(|&m| pts.iter().filter(|p| d(p) < m).count() <= half && pts.iter().filter(|p| d(p) <= m).count() > half).unwrap_or(0.0)
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use nalgebra::Vector3;

    pub(super) fn rig() -> (Matrix3x4<f64>, Matrix3x4<f64>, Point3<f64>) {
        let (f, cx, cy, b) = (1000.0, 320.0, 240.0, 0.1);
        let p1 = Matrix3x4::new(f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0);
        let p2 = Matrix3x4::new(f, 0.0, cx, -f * b, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0);
        (p1, p2, Point3::new(b, 0.0, 0.0))
    }

    pub(super) fn cylinder(z: f64, r: f64) -> CylinderFit {
        CylinderFit { axis_point: Point3::new(0.0, 0.0, z), axis_dir: Vector3::x(), radius_m: r, radius_sigma_m: 0.0, distance_sigma_m: 0.0, points_used: 0, point_sigma_m: 0.0 }
    }

    #[test]
    fn predicted_silhouettes_of_a_horizontal_cylinder_lie_at_f_r_over_z() {
        let (p1, p2, c2) = rig();
        let fit = cylinder(2.0, 0.05);
        let [a, b] = predicted_silhouettes(&fit, &p1, &Point3::origin()).expect("lines");
        // Horizontal lines at y = cy ± f·tan(asin(r/z)).
        let half = 1000.0 * (0.05f64 / 2.0).asin().tan();
        let ys = [a, b].map(|l| {
            let (nx, ny) = l.normal();
            assert!(nx.abs() < 1e-9, "horizontal line");
            l.rho / ny
        });
        let (lo, hi) = (ys[0].min(ys[1]), ys[0].max(ys[1]));
        assert!((lo - (240.0 - half)).abs() < 1e-6 && (hi - (240.0 + half)).abs() < 1e-6, "{lo} {hi} vs ±{half}");
        // The right camera sees the same lines (baseline along the axis).
        let [ra, rb] = predicted_silhouettes(&fit, &p2, &c2).expect("lines");
        for (l, r) in [(a, ra), (b, rb)] {
            assert!((l.distance(100.0, l.rho / l.normal().1) - r.distance(100.0, l.rho / l.normal().1)).abs() < 1e-6);
        }
    }

    fn edge(line: &Line, offset: f64, n: usize) -> EdgeFit {
        let (nx, ny) = line.normal();
        let points = (0..n).map(|i| {
            let x = 10.0 + 6.0 * i as f64;
            // On the line shifted by `offset` along its normal.
            let y = (line.rho + offset - nx * x) / ny;
            (x, y)
        });
        EdgeFit { line: *line, points: points.collect(), rms_px: 0.1, systematic_px: 0.0 }
    }

    #[test]
    fn silhouettes_that_are_not_the_cylinders_fail() {
        let (p1, _, _) = rig();
        let fit = cylinder(2.0, 0.05);
        let pred = predicted_silhouettes(&fit, &p1, &Point3::origin()).expect("lines");
        let good = Silhouette { a: edge(&pred[0], 0.2, 40), b: edge(&pred[1], -0.3, 40), stations: 40 };
        let g = silhouette_agreement(&good, &pred, 20);
        assert_eq!(g.edges_judged, 2);
        assert!(g.min_share == 1.0 && g.max_median_px < 0.31, "{g:?}");
        // One edge 6 px off (a band wider in this image than the cylinder allows).
        let bad = Silhouette { a: edge(&pred[0], 0.2, 40), b: edge(&pred[1], 6.0, 40), stations: 40 };
        let checks = Checks { left: g, right: silhouette_agreement(&bad, &pred, 20), range: RangeAgreement::default(), ..Checks::default() };
        assert_eq!(checks.failure(3), Some(Failure::Inconsistent));
        // Both edges on one line.
        let same = Silhouette { a: edge(&pred[0], 0.0, 40), b: edge(&pred[0], 0.5, 40), stations: 40 };
        assert_eq!(silhouette_agreement(&same, &pred, 20).min_share, 0.0);
        assert_eq!(Checks { left: g, right: g, range: RangeAgreement::default(), ..Checks::default() }.failure(3), None);
    }

    pub(super) fn ok_sil() -> SilhouetteAgreement {
        SilhouetteAgreement { edges_judged: 2, min_share: 1.0, max_median_px: 0.1 }
    }
}
