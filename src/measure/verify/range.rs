//! The range check of [`super`]: the left band carried onto the right image through the fitted
//! surface, compared at disparity offsets around the fitted one, must match best at the fitted
//! disparity with one sharp peak.

use super::super::cylinder::CylinderFit;
use super::super::locate::{Band, Gray};
use nalgebra::{Matrix3x4, Point3, Vector3};

/// A second photo-consistency peak of at least this share of the main peak makes the range
/// ambiguous.
pub const MAX_SECOND_PEAK_SHARE: f64 = 0.7;

/// Profiles drawn from the blocks with replacement to tell how well they fix the best offset.
pub const BOOTSTRAP_DRAWS: usize = 64;

/// Smallest photo-consistency peak that says the texture was matched at all (block-wise
/// normalised correlation with the shading removed; pure sensor noise gives about 0).
pub const MIN_PEAK: f64 = 0.25;

/// What the range check found.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct RangeAgreement {
    /// Whether the check applies (the baseline runs along the conductor, so the range rests on
    /// the images' texture rather than on the silhouettes).
    pub applies: bool,
    /// Samples compared.
    pub samples: u32,
    /// Correlation of the two images through the fitted surface, at the fitted disparity.
    pub peak: f64,
    /// Offset of the best correlation from the fitted disparity (px).
    pub peak_offset_px: f64,
    /// Highest correlation away from the peak (beyond its half-height width).
    pub second: f64,
    /// Half width of the peak at half its height (px); infinite for a plateau.
    pub half_width_px: f64,
    /// How well the blocks fix the best match's offset (px): the RMS distance of the best
    /// offset of [`BOOTSTRAP_DRAWS`] profiles, each from the blocks drawn with replacement
    /// (a bootstrap), from `peak_offset_px`. A peak broad against the blocks' disagreement
    /// (streaks along the conductor) leaves the range open by this much however well its top
    /// sits at the fitted disparity.
    pub peak_sigma_px: f64,
    /// The disparity uncertainty the silhouettes alone leave (px): their position uncertainty
    /// over the sine of the angle between the conductor and the epipolar lines; infinite (or
    /// zero when not set) where they run along them.
    pub silhouette_sigma_px: f64,
}

impl RangeAgreement {
    /// Whether the texture fixes the range: one sharp peak at the fitted disparity.
    pub fn texture_fixes(&self) -> bool {
        let peak_here = self.peak_offset_px.abs() <= (0.5 * self.half_width_px).max(1.0);
        self.peak >= MIN_PEAK && peak_here && self.second < MAX_SECOND_PEAK_SHARE * self.peak && self.half_width_px.is_finite()
    }

    /// Whether the silhouettes settle what the texture leaves open: they fix the range on their
    /// own (a conductor crossing the epipolar lines at an angle), and the texture's best match,
    /// strong enough to count, lies at the fitted disparity within three of their σ, so its
    /// plateau or second peak is told apart by them. Texture that says nothing (smooth ice)
    /// settles nothing: the silhouettes alone could be those of a wrong band.
    pub(super) fn silhouettes_settle(&self) -> bool {
        let fixed = self.silhouette_sigma_px > 0.0 && self.silhouette_sigma_px.is_finite();
        fixed && self.peak >= MIN_PEAK && self.peak_offset_px.abs() <= (3.0 * self.silhouette_sigma_px).max(0.5 * self.half_width_px).max(1.0)
    }
}

/// Buffers of the range check, reused from one hypothesis to the next.
#[derive(Default)]
pub struct VerifyScratch {
    samples: Vec<Sample>,
    cells: Vec<(f64, f64, u32)>,
    blocks: Vec<(f64, f64, f64)>,
    profile: Vec<f64>,
    /// Each block's correlation at each offset (offset-major; NaN where it says nothing).
    block_corr: Vec<f64>,
    /// Draws of one bootstrap profile: how often each block was drawn.
    weights: Vec<u32>,
    resampled: Vec<f64>,
}

/// The nearest intersection of the ray `t·dir` (t > 0, from the left camera centre) with the
/// fitted cylinder.
fn ray_hit(fit: &CylinderFit, dir: &Vector3<f64>) -> Option<Point3<f64>> {
    let u = fit.axis_dir;
    let w = -fit.axis_point.coords;
    let (du, wu) = (dir.cross(&u), w.cross(&u));
    let a = du.norm_squared();
    let b = 2.0 * du.dot(&wu);
    let c = wu.norm_squared() - fit.radius_m.powi(2);
    let disc = b * b - 4.0 * a * c;
    if a < 1e-18 || disc < 0.0 {
        return None;
    }
    let t = (-b - disc.sqrt()) / (2.0 * a);
    (t > 0.0).then(|| Point3::from(dir * t))
}

/// Settings of the range check.
#[derive(Debug, Clone, Copy)]
pub struct RangeParams {
    /// Disparity offsets searched on each side of the fitted one (px).
    pub search_px: f64,
    /// Most samples taken in the band (their spacing along the axis follows).
    pub max_samples: usize,
    /// Use offsets across the band up to this fraction of its half width.
    pub band_fraction: f64,
}

/// The photo-consistency of the two images through the fitted surface, as a function of a
/// disparity offset from the fitted one. Each left sample in the band is carried onto the right
/// image by the cylinder, and compared in blocks along the band a few band widths long: inside
/// a block each across-band row has its mean removed (the shading across a cylinder is the same
/// along it, and slow changes along it are not the ice's texture), and the normalised
/// correlation of the block's left and right samples is averaged over the blocks. Offsets are
/// whole pixels near the fitted disparity and every second pixel farther out.
#[allow(clippy::too_many_arguments)]
pub fn range_agreement(gl: &Gray, gr: &Gray, band: &Band, fit: &CylinderFit, p1: &Matrix3x4<f64>, p2: &Matrix3x4<f64>, vertical: bool, params: &RangeParams, s: &mut VerifyScratch) -> RangeAgreement {
    let mut out = RangeAgreement { applies: true, samples: 0, peak: 0.0, peak_offset_px: f64::NAN, second: 0.0, silhouette_sigma_px: f64::INFINITY, half_width_px: f64::INFINITY, peak_sigma_px: f64::INFINITY };
    let VerifyScratch { samples, cells, blocks, profile, block_corr, weights, resampled } = s;
    samples.clear();
    let (f, fy, cx, cy) = (p1[(0, 0)], p1[(1, 1)], p1[(0, 2)], p1[(1, 2)]);
    let (nx, ny) = band.axis.normal();
    let (tx, ty) = band.axis.direction();
    let (x0, y0) = (band.axis.rho * nx, band.axis.rho * ny);
    let max_off = band.half_width_px * params.band_fraction;
    let rows = ((2.0 * max_off).floor().max(0.0) as usize + 1).min(64);
    let row_step = if rows > 1 { 2.0 * max_off / (rows - 1) as f64 } else { 0.0 };
    // The part of the axis inside the image, sampled so that at most `max_samples` are taken.
    let diag = ((gl.width.pow(2) + gl.height.pow(2)) as f64).sqrt();
    let (mut t_lo, mut t_hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut t = -diag;
    while t < diag {
        if gl.sample(x0 + t * tx, y0 + t * ty).is_some() {
            t_lo = t_lo.min(t);
            t_hi = t_hi.max(t);
        }
        t += 1.0;
    }
    // Both are finite or ±∞ (min/max of finite steps from ±∞), never NaN.
    if t_hi <= t_lo {
        return out;
    }
    let step = ((t_hi - t_lo) * rows as f64 / params.max_samples.max(1) as f64).max(1.0);
    let block_px = (4.0 * band.half_width_px).clamp(16.0, 128.0);
    let per_block = ((block_px / step).round() as usize).max(3);
    let mut k = 0usize;
    let mut t = t_lo;
    while t <= t_hi {
        for row in 0..rows {
            let o = -max_off + row as f64 * row_step;
            let (x, y) = (x0 + t * tx + o * nx, y0 + t * ty + o * ny);
            let Some(l) = gl.sample(x, y) else { continue };
            let Some(hit) = ray_hit(fit, &Vector3::new((x - cx) / f, (y - cy) / fy, 1.0)) else { continue };
            let q = p2 * hit.to_homogeneous();
            if q.z > 0.0 {
                samples.push(Sample { l, xr: q.x / q.z, yr: q.y / q.z, cell: (k / per_block) * rows + row, r: f64::NAN });
            }
        }
        t += step;
        k += 1;
    }
    let n_cells = (k / per_block + 1) * rows;
    let reach = params.search_px.round().max(2.0) as i64;
    let n_blocks = n_cells / rows;
    profile.clear();
    block_corr.clear();
    for off in -reach..=reach {
        if off.abs() > 8 && off % 2 != 0 {
            profile.push(f64::NAN);
            block_corr.resize(block_corr.len() + n_blocks, f64::NAN);
            continue;
        }
        let off = off as f64;
        // Per cell (block × row): Σl, Σr, count; then per block: Σl'r', Σl'², Σr'².
        cells.clear();
        cells.resize(n_cells, (0.0, 0.0, 0));
        let mut valid = 0usize;
        for sm in samples.iter_mut() {
            let (xs, ys) = if vertical { (sm.xr, sm.yr - off) } else { (sm.xr - off, sm.yr) };
            let r = gr.sample(xs, ys).unwrap_or(f64::NAN);
            sm.r = r;
            if r.is_finite() {
                let c = &mut cells[sm.cell];
                *c = (c.0 + sm.l, c.1 + r, c.2 + 1);
                valid += 1;
            }
        }
        blocks.clear();
        blocks.resize(n_blocks, (0.0, 0.0, 0.0));
        for sm in samples.iter() {
            let r = sm.r;
            if !r.is_finite() {
                continue;
            }
            let (sl, sr, n) = cells[sm.cell];
            let (dl, dr) = (sm.l - sl / n as f64, r - sr / n as f64);
            let b = &mut blocks[sm.cell / rows];
            *b = (b.0 + dl * dr, b.1 + dl * dl, b.2 + dr * dr);
        }
        let (mut sum, mut count) = (0.0, 0usize);
        // Offsets that leave most samples outside the right image say nothing.
        let counts = valid * 2 >= samples.len();
        for &(lr, ll, rr) in blocks.iter() {
            let c = if counts && ll > 0.0 && rr > 0.0 { lr / (ll * rr).sqrt() } else { f64::NAN };
            block_corr.push(c);
            if c.is_finite() {
                sum += c;
                count += 1;
            }
        }
        profile.push(if count > 0 { sum / count as f64 } else { f64::NAN });
    }
    out.samples = samples.len() as u32;
    tracing::trace!(reach, ?profile, "range check: photo-consistency by disparity offset");
    summarise(profile, reach as usize, &mut out);
    if out.peak_offset_px.is_finite() {
        out.peak_sigma_px = bootstrap_sigma(block_corr, n_blocks, reach as usize, out.peak_offset_px, weights, resampled);
    }
    out
}

/// The RMS distance from `peak_offset` of the best offset of [`BOOTSTRAP_DRAWS`] profiles, each
/// the mean over `n_blocks` blocks drawn with replacement from `block_corr` (offset-major, NaN
/// where a block says nothing). The draws come from a fixed generator: the same images give the
/// same figure.
fn bootstrap_sigma(block_corr: &[f64], n_blocks: usize, centre: usize, peak_offset: f64, weights: &mut Vec<u32>, resampled: &mut Vec<f64>) -> f64 {
    if n_blocks == 0 {
        return f64::INFINITY;
    }
    let mut rng = crate::synth::Rng::new(0);
    let mut sq = 0.0;
    for _ in 0..BOOTSTRAP_DRAWS {
        weights.clear();
        weights.resize(n_blocks, 0);
        for _ in 0..n_blocks {
            weights[(rng.next_u64() % n_blocks as u64) as usize] += 1;
        }
        resampled.clear();
        resampled.extend(block_corr.chunks_exact(n_blocks).map(|row| {
            let (mut sum, mut n) = (0.0, 0u32);
            for (&c, &w) in row.iter().zip(weights.iter()) {
                if w > 0 && c.is_finite() {
                    sum += f64::from(w) * c;
                    n += w;
                }
            }
            if n > 0 { sum / f64::from(n) } else { f64::NAN }
        }));
        let Some((offset, _)) = best_offset(resampled, centre) else { return f64::INFINITY };
        sq += (offset - peak_offset).powi(2);
    }
    (sq / BOOTSTRAP_DRAWS as f64).sqrt()
}

/// The best offset of a profile whose element `centre` is offset 0, to a fraction of a pixel
/// (a parabola through the best element and its neighbours), and its index and value.
fn best_offset(profile: &[f64], centre: usize) -> Option<(f64, (usize, f64))> {
    let (ip, &peak) = profile.iter().enumerate().filter(|(_, v)| v.is_finite()).max_by(|a, b| a.1.total_cmp(b.1))?;
    let sub = if ip > 0 && ip + 1 < profile.len() && profile[ip - 1].is_finite() && profile[ip + 1].is_finite() {
        let (a, b, c) = (profile[ip - 1], peak, profile[ip + 1]);
        let den = a - 2.0 * b + c;
        if den.abs() > 1e-12 { (0.5 * (a - c) / den).clamp(-0.5, 0.5) } else { 0.0 }
    } else {
        0.0
    };
    Some((ip as f64 + sub - centre as f64, (ip, peak)))
}

/// One left sample of the range check: its grey value, where the fitted surface puts it in the
/// right image, its cell (block along the band × row across it), and the right value read at
/// the offset being tried.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    l: f64,
    xr: f64,
    yr: f64,
    cell: usize,
    r: f64,
}

/// Peak, its offset, its half width and the highest value beyond it, from a profile whose
/// element `centre` is offset 0.
fn summarise(profile: &[f64], centre: usize, out: &mut RangeAgreement) {
    (out.peak, out.peak_offset_px, out.second, out.half_width_px) = (0.0, f64::NAN, 0.0, f64::INFINITY);
    let Some((offset, (ip, peak))) = best_offset(profile, centre) else { return };
    out.peak = peak;
    out.peak_offset_px = offset;
    if peak <= 0.0 {
        return;
    }
    let half = 0.5 * peak;
    let below = |i: usize| profile[i].is_finite() && profile[i] < half;
    let lo = (0..ip).rev().find(|&i| below(i));
    let hi = (ip + 1..profile.len()).find(|&i| below(i));
    let (Some(lo), Some(hi)) = (lo, hi) else { return };
    out.half_width_px = 0.5 * (hi - lo) as f64;
    out.second = profile.iter().enumerate().filter(|(i, v)| (*i < lo || *i > hi) && v.is_finite()).map(|(_, &v)| v).fold(0.0, f64::max);
}

#[cfg(test)]
mod tests {
    use super::super::tests::{cylinder, ok_sil};
    use super::super::{Checks, Failure};
    use super::*;
    use crate::measure::locate::Line;

    #[test]
    fn a_plateau_or_a_second_peak_is_ambiguous() {
        let mut r = RangeAgreement::default();
        // A sharp single peak at 0.
        let sharp: Vec<f64> = (-10..=10).map(|i: i32| (0.9 * (-(i as f64).powi(2) / 4.0).exp()).max(0.02)).collect();
        summarise(&sharp, 10, &mut r);
        r.applies = true;
        assert!(r.peak_offset_px.abs() < 0.01 && r.half_width_px < 3.0 && r.second < 0.1, "{r:?}");
        assert_eq!(Checks { left: ok_sil(), right: ok_sil(), range: r, ..Checks::default() }.failure(4), None);
        // A plateau: never falls to half.
        let flat: Vec<f64> = (-10..=10).map(|i: i32| 0.8 - 0.01 * (i as f64).abs()).collect();
        let mut p = RangeAgreement { applies: true, ..Default::default() };
        summarise(&flat, 10, &mut p);
        assert_eq!(Checks { left: ok_sil(), right: ok_sil(), range: p, ..Checks::default() }.failure(4), Some(Failure::AmbiguousRange));
        // Two peaks of similar height.
        let two: Vec<f64> = (-10..=10).map(|i: i32| 0.9 * (-(i as f64).powi(2) / 2.0).exp() + 0.8 * (-((i - 7) as f64).powi(2) / 2.0).exp()).collect();
        let mut q = RangeAgreement { applies: true, ..Default::default() };
        summarise(&two, 10, &mut q);
        assert_eq!(Checks { left: ok_sil(), right: ok_sil(), range: q, ..Checks::default() }.failure(4), Some(Failure::AmbiguousRange), "{q:?}");
        // The best agreement 5 px away from the fitted disparity.
        let off: Vec<f64> = (-10..=10).map(|i: i32| 0.9 * (-((i - 5) as f64).powi(2) / 2.0).exp()).collect();
        let mut o = RangeAgreement { applies: true, ..Default::default() };
        summarise(&off, 10, &mut o);
        assert_eq!(Checks { left: ok_sil(), right: ok_sil(), range: o, ..Checks::default() }.failure(4), Some(Failure::AmbiguousRange));
        // Where the silhouettes fix the disparity to 1.5 px (a conductor across the epipolar
        // lines), they settle a plateau or a second peak whose best match lies at the fit, and σ
        // is theirs...
        let with_sil = |mut r: RangeAgreement, sigma: f64| {
            r.silhouette_sigma_px = sigma;
            Checks { left: ok_sil(), right: ok_sil(), range: r, ..Checks::default() }
        };
        assert_eq!(with_sil(p, 1.5).failure(4), None);
        assert_eq!(with_sil(p, 1.5).range_sigma_px(), 1.5);
        assert_eq!(with_sil(q, 1.5).failure(4), None);
        // ... but not a best match beyond three of their σ,
        assert_eq!(with_sil(o, 1.5).failure(4), Some(Failure::AmbiguousRange));
        assert_eq!(with_sil(o, 2.0).failure(4), None, "5 px is within 3σ of 2 px");
        // nor texture too weak to count (smooth ice: the silhouettes alone could be a wrong band's),
        let weak = RangeAgreement { peak: 0.5 * MIN_PEAK, ..p };
        assert_eq!(with_sil(weak, 1.5).failure(4), Some(Failure::AmbiguousRange));
        // and silhouettes along the epipolar lines fix nothing.
        assert_eq!(with_sil(p, f64::INFINITY).failure(4), Some(Failure::AmbiguousRange));
        // A sharp peak at the fit keeps the texture's own σ.
        assert_eq!(with_sil(r, 1.5).range_sigma_px(), r.peak_offset_px.abs());
    }

    #[test]
    fn blocks_that_disagree_on_the_best_offset_leave_the_range_open() {
        // 40 blocks, offsets -20..=20: each block's correlation a bump at its own best offset.
        let (n, reach) = (40usize, 20i32);
        let profile_of = |width: f64, scatter: f64| {
            let mut rng = crate::synth::Rng::new(3);
            let mut best: Vec<f64> = (0..n).map(|_| scatter * rng.normal()).collect();
            // Centred: the blocks' mean best offset is the fitted disparity.
            let centre = best.iter().sum::<f64>() / n as f64;
            best.iter_mut().for_each(|b| *b -= centre);
            let mut corr = Vec::new();
            for o in -reach..=reach {
                corr.extend(best.iter().map(|b| 0.8 * (-(f64::from(o) - b).powi(2) / (2.0 * width * width)).exp()));
            }
            let mean: Vec<f64> = corr.chunks_exact(n).map(|row| row.iter().sum::<f64>() / n as f64).collect();
            let mut r = RangeAgreement { applies: true, ..Default::default() };
            summarise(&mean, reach as usize, &mut r);
            r.peak_sigma_px = bootstrap_sigma(&corr, n, reach as usize, r.peak_offset_px, &mut Vec::new(), &mut Vec::new());
            r
        };
        // Blocks that agree to 0.2 px: the best offset is known to a few hundredths.
        let sharp = profile_of(1.5, 0.2);
        assert!(sharp.peak_sigma_px < 0.1, "{sharp:?}");
        // A broad peak (streaks along the conductor) whose blocks scatter by 6 px: its top sits
        // at the fit, yet the 40 blocks fix it only to about 6/√40 ≈ 0.95 px.
        let broad = profile_of(8.0, 6.0);
        assert!(broad.peak_offset_px.abs() < 0.2 && (0.5..2.0).contains(&broad.peak_sigma_px), "{broad:?}");
        let checks = Checks { left: ok_sil(), right: ok_sil(), range: broad, ..Checks::default() };
        assert_eq!(checks.failure(4), None, "one peak: the texture fixes the range, {broad:?}");
        assert_eq!(checks.range_sigma_px(), broad.peak_sigma_px, "to the blocks' agreement, not the offset of the top");
        // The same generator gives the same figure.
        assert_eq!(profile_of(8.0, 6.0).peak_sigma_px, broad.peak_sigma_px);
    }

    /// Renders what the rectified pair of [`rig`] sees of the cylinder, textured by `tex(x along
    /// the axis (m), angle around it (rad))`, before a background of independent noise.
    fn small_rig() -> (Matrix3x4<f64>, Matrix3x4<f64>, Point3<f64>) {
        let (f, cx, cy, b) = (500.0, 100.0, 50.0, 0.1);
        let p1 = Matrix3x4::new(f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0);
        let p2 = Matrix3x4::new(f, 0.0, cx, -f * b, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0);
        (p1, p2, Point3::new(b, 0.0, 0.0))
    }

    fn render(fit: &CylinderFit, tex: &dyn Fn(f64, f64) -> f64) -> (Vec<u8>, Vec<u8>) {
        let (w, h) = (200usize, 100usize);
        let (p1, _, c2) = small_rig();
        let (f, cx, cy) = (p1[(0, 0)], p1[(0, 2)], p1[(1, 2)]);
        let mut rng = crate::synth::Rng::new(7);
        let mut img = |centre: Point3<f64>| {
            let mut out = vec![0u8; w * h];
            for (i, px) in out.iter_mut().enumerate() {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                let dir = Vector3::new((x - cx) / f, (y - cy) / f, 1.0);
                // The same cylinder seen from `centre`: shift it into that camera's frame.
                let shifted = CylinderFit { axis_point: fit.axis_point - centre.coords, ..*fit };
                *px = match ray_hit(&shifted, &dir) {
                    Some(hit) => {
                        let q = hit + centre.coords - fit.axis_point;
                        (128.0 + 60.0 * tex(q.x, q.z.atan2(q.y))).clamp(0.0, 255.0) as u8
                    }
                    None => rng.range(20.0, 230.0) as u8,
                };
            }
            out
        };
        (img(Point3::origin()), img(c2))
    }

    fn check_range(fit_true: &CylinderFit, fit_used: &CylinderFit, tex: &dyn Fn(f64, f64) -> f64) -> RangeAgreement {
        let (p1, p2, _) = small_rig();
        let (l, r) = render(fit_true, tex);
        let (gl, gr) = (Gray { data: &l, width: 200, height: 100 }, Gray { data: &r, width: 200, height: 100 });
        let band = Band::from_edges(Line { theta: std::f64::consts::FRAC_PI_2, rho: 40.0 }, Line { theta: std::f64::consts::FRAC_PI_2, rho: 60.0 });
        range_agreement(&gl, &gr, &band, fit_used, &p1, &p2, false, &RangeParams { search_px: 20.0, max_samples: 8000, band_fraction: 0.7 }, &mut VerifyScratch::default())
    }

    /// Ice texture that varies both along and around the conductor (a hash of a coarse grid).
    fn speckle(x: f64, a: f64) -> f64 {
        let (i, j) = ((x * 400.0).floor() as i64, (a * 12.0).floor() as i64);
        let v = (i.wrapping_mul(73_856_093) ^ j.wrapping_mul(19_349_663)).rem_euclid(1000) as f64 / 500.0 - 1.0;
        v + 0.5 * a.cos()
    }

    #[test]
    fn the_images_fix_the_range_of_textured_ice_and_not_of_streaks() {
        let truth = CylinderFit { axis_point: Point3::new(0.0, 0.0, 1.0), axis_dir: Vector3::x(), radius_m: 0.02, radius_sigma_m: 0.0, distance_sigma_m: 0.0, points_used: 0, point_sigma_m: 0.0 };
        let checks = |r: RangeAgreement| Checks { left: ok_sil(), right: ok_sil(), range: r, ..Checks::default() };
        // Textured ice, the true range: one sharp peak at the fitted disparity.
        let good = check_range(&truth, &truth, &speckle);
        assert!(good.peak > 0.5 && good.peak_offset_px.abs() < 0.5, "{good:?}");
        assert_eq!(checks(good).failure(4), None, "{good:?}");
        // The same images, a range 10 % too near (disparity 5 px too large): the best match is
        // not at the fitted disparity.
        let near = CylinderFit { axis_point: Point3::new(0.0, 0.0, 0.9), radius_m: 0.018, ..truth };
        let wrong = check_range(&truth, &near, &speckle);
        assert_eq!(checks(wrong).failure(4), Some(Failure::AmbiguousRange), "{wrong:?}");
        // Streaks along the axis (texture constant along it): every disparity matches as well.
        let streaks = check_range(&truth, &truth, &|_, a| (a * 12.0).sin());
        assert_eq!(checks(streaks).failure(4), Some(Failure::AmbiguousRange), "{streaks:?}");
        // Texture repeating along the conductor with a period of 10 px at the range: a second peak.
        let repeat = check_range(&truth, &truth, &|x, a| (x * 2.0 * std::f64::consts::PI * 50.0).sin() * (1.0 + 0.1 * a));
        assert_eq!(checks(repeat).failure(4), Some(Failure::AmbiguousRange), "{repeat:?}");
    }

    #[test]
    fn ray_hits_the_near_side() {
        let fit = cylinder(2.0, 0.05);
        let hit = ray_hit(&fit, &Vector3::new(0.0, 0.0, 1.0)).expect("hit");
        assert!((hit.z - 1.95).abs() < 1e-12);
        assert!(ray_hit(&fit, &Vector3::new(0.0, 0.2, 1.0)).is_none());
    }
}
