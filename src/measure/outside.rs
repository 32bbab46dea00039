//! How far a found silhouette may lie from the true outline because of blur and shading.
//!
//! Outside an opaque object's outline there is only background, so the outer half of the
//! gradient across a silhouette is the blur's own spread: its second moment is the blur's σ²,
//! whatever the object's shading inside. Inside, the shading of a cylinder slopes towards the
//! limb; blurred together with the step, a slope s (grey levels per px, outward) moves the
//! gradient's peak — the edge found — by s σ² / C from the outline, C the step from just inside
//! to the background (the blurred step plus ramp: the peak is where the step's Gaussian slope
//! equals the ramp's, x* = s σ² / C). That shift is the systematic error of the edge: sharp
//! images (σ ≈ 0.5 px) barely move, but a blurred, thin, shaded band moves by a pixel or more on
//! each side, the same way in both cameras, and the conductor looks narrower than it is.

use super::edges::EdgeFit;
use super::locate::{Gray, Line};
use super::median;

/// Samples per px across the edge.
const PER_PX: usize = 2;
/// Samples outward of each station's edge point (px).
const OUT_PX: usize = 8;
/// Samples inward of it (px).
const IN_PX: usize = 12;
const N: usize = (OUT_PX + IN_PX) * PER_PX + 1;
const AT: usize = IN_PX * PER_PX;

/// One edge's blur and shading, and the shift of its line they imply.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct EdgeSpread {
    /// The blur's σ from the outer half of the gradient (px).
    pub blur_px: f64,
    /// The step from just inside the edge to the background (grey levels).
    pub step: f64,
    /// The shading's slope inside, beyond the blur's reach, outward (grey levels per px).
    pub slope: f64,
    /// Where the line found lies outward of the outline (px): slope · blur² / step; negative
    /// when the edge was found inside the object.
    pub shift_px: f64,
    /// The inside beyond the blur's reach lies past the band's middle: the band is not resolved
    /// and the edge could lie anywhere within the blur.
    pub unresolved: bool,
    /// The inner half's spread (px): the second moment, about the peak, of the gradient inward
    /// of it above the shading's own slope. A blurred step is symmetric about its peak (one PSF
    /// on both sides), so this is `blur_px` where the edge is a step.
    pub inner_px: f64,
    /// How far the outer tenth of the edge's stations lies beyond their median (px), beyond what
    /// each station's own noise explains: the 90th percentile of the stations' outward offsets
    /// from the fitted line less their median, with the same of normal noise of the stations'
    /// own scatter (from neighbouring stations' differences) taken off in quadrature.
    pub outer_px: f64,
}

/// How much wider than the outer half the inner half of the gradient may be before the peak is
/// taken to lie on shading rather than at the outline (a blurred step gives 1; the margin is for
/// noise in the two moments).
pub const MAX_INNER_TO_OUTER: f64 = 1.2;

/// What a resolved step's position is known to at best, per px of its blur (`blur_px`). A smooth
/// body's shading near its limb goes as the square root of the distance from it (the surface
/// normal turns as √u), too steep at the limb for the first-order shift: blurred by a Gaussian
/// σ, a limb C·step + g·√u has its gradient peak inside the outline by 0.20 σ at ρ = g√σ/C = 0.5,
/// 0.32 σ at 1, 0.46 σ at 2, 0.68 σ at 10, and 0.76 σ where the limb has no step of its own
/// (the 1D profile integrated numerically). How steep the shading is within the blur is not seen
/// in the profile, so the offset is taken as unknown between 0 and 0.76 σ: its standard
/// deviation, 0.76 σ/√12. On 500 randomized renders the answers' edges (diameter error less
/// the range's share, in px) lay 0.2 px off at the median and 1.1 px at the 90th percentile, the
/// blurred ones the most and mostly inside; the measured blur of a sharp render is 0.6–0.7 px.
pub const LIMB_PER_BLUR: f64 = 0.76 / 3.464_101_615_137_754_6;

/// The share of an edge's stations whose outward offset from the fitted line bounds the outer
/// spread (`EdgeSpread::outer_px`): the 90th percentile, so that a tenth of the stations may be
/// noise or a step of the background beyond the outline.
pub const OUTER_QUANTILE: f64 = 0.9;

impl EdgeSpread {
    /// What the edge's position is known to (px) for blur and shading: the shift; where the band
    /// is not resolved, or the step is no larger than what the shading changes across the blur
    /// (2σ), the step cannot be told from a bend of the shading, and the outline may lie anywhere
    /// within the blur or out to where the shading, carried on, meets the background (at most
    /// 2σ). The shift is not used there: s·σ²/C is the first order in σ·s/C, and diverges as the
    /// step C vanishes (a limb lit to the background's own level), where the gradient's peak is
    /// the shading's steepest point at the limb and the outer half of the gradient (`blur_px`)
    /// already spans the rest out to the outline.
    ///
    /// Where the gradient's inner half is wider than its outer half (more than
    /// [`MAX_INNER_TO_OUTER`]), the peak is not a blurred step's but the shading's steepest point
    /// before the limb (a cylinder's shading steepens towards its limb; lit or shaded to the
    /// background's own level, the limb shows no step of its own): the outline lies somewhere
    /// within the outer half, and the term is at least √3 `blur_px`, the farthest a spread of
    /// that second moment reaches when it is even over the distance (a gradient as strong at the
    /// outline as at the peak).
    ///
    /// The outline is where the object ends: a station can find its edge inside it (on a limb
    /// lit or shaded to the background's level, on texture, on a highlight) but not beyond it,
    /// where there is only background. A line fitted through stations that scatter inwards lies
    /// inside the outline by about as far as its outer stations lie beyond its median where
    /// that spread is more than each station's own noise (which the fit averages down), so the
    /// term is at least that excess (`outer_px`).
    pub fn systematic_px(&self) -> f64 {
        let shading_across_blur = self.slope.abs() * 2.0 * self.blur_px;
        let term = if self.unresolved || self.step.abs() <= shading_across_blur {
            let to_background = if self.slope.abs() > 1e-9 { self.step.abs() / self.slope.abs() } else { 0.0 };
            self.blur_px.max(to_background.min(2.0 * self.blur_px))
        } else {
            self.shift_px.abs()
        };
        let term = term.max(LIMB_PER_BLUR * self.blur_px).max(self.outer_px);
        if self.inner_px > MAX_INNER_TO_OUTER * self.blur_px {
            term.max(3f64.sqrt() * self.blur_px)
        } else {
            term
        }
    }
}

/// Per-station samples, reused across calls.
#[derive(Default)]
pub struct SpreadScratch {
    rows: Vec<[f64; N]>,
    column: Vec<f64>,
}

/// The blur and shading at `edge`; `other` is the conductor's other silhouette (it says which
/// side is outside and where the middle is); `along_half_px` the averaging along the line, as in
/// the edge search. `None` with fewer than 3 stations whose samples lie in the image, or without
/// a step outside.
pub fn spread(img: &Gray, edge: &EdgeFit, other: &Line, along_half_px: i32, scratch: &mut SpreadScratch) -> Option<EdgeSpread> {
    let (nx, ny) = edge.line.normal();
    let (tx, ty) = edge.line.direction();
    let SpreadScratch { rows, column } = scratch;
    rows.clear();
    // +1 where the edge's normal points away from the other silhouette (outward), else −1.
    let outward = |px: f64, py: f64| edge.line.away_from(other, px, py);
    let mut half_width = 0.0;
    'station: for &(px, py) in &edge.points {
        let out = outward(px, py);
        let mut row = [0.0; N];
        for (i, v) in row.iter_mut().enumerate() {
            let o = out * (i as f64 - AT as f64) / PER_PX as f64;
            let mut acc = 0.0;
            for k in -along_half_px..=along_half_px {
                let Some(x) = img.sample(px + o * nx + k as f64 * tx, py + o * ny + k as f64 * ty) else { continue 'station };
                acc += x;
            }
            *v = acc / (2 * along_half_px + 1) as f64;
        }
        half_width += 0.5 * other.distance(px, py).abs();
        rows.push(row);
    }
    if rows.len() < 3 {
        return None;
    }
    half_width /= rows.len() as f64;
    // The median profile over the stations, aligned on each station's own edge point.
    let mut esf = [0.0; N];
    for (i, e) in esf.iter_mut().enumerate() {
        column.clear();
        column.extend(rows.iter().map(|r| r[i]));
        *e = median(column);
    }
    let h = 1.0 / PER_PX as f64;
    let grad = |i: usize| (esf[i + 1] - esf[i - 1]) / (2.0 * h);
    // The peak within half a pixel of the points (they are the stations' own peaks).
    let peak = (AT - PER_PX / 2..=AT + PER_PX / 2).max_by(|&a, &b| grad(a).abs().total_cmp(&grad(b).abs()))?;
    let sign = grad(peak).signum();
    // The second moment about the peak of one half of the gradient, above `base`: outward
    // (from the peak out) or inward, while it keeps the step's sign.
    let half = |outward: bool, base: f64| {
        let (mut m0, mut m2) = (0.0, 0.0);
        let len = if outward { N - 1 - peak } else { peak.saturating_sub(1) };
        for j in 0..len {
            let g = sign * grad(if outward { peak + j } else { peak - j }) - base;
            if g <= 0.0 {
                break;
            }
            let w = if j == 0 { 0.5 } else { 1.0 };
            let d = j as f64 * h;
            m0 += w * g * h;
            m2 += w * g * h * d * d;
        }
        (m0 > 0.0).then(|| (m2 / m0).sqrt())
    };
    // The outer half: outside an opaque outline there is only background.
    let blur = half(true, 0.0)?;
    // Beyond the blur's reach (2σ, and the pixel's own box and the sampling's pixel).
    let reach = 2.0 * blur + 1.0;
    let unresolved = reach + 1.0 > half_width || reach + 2.0 > IN_PX as f64 - 1.0;
    let at = |d: f64| {
        // Level at d px outward of the peak (negative: inward).
        let x = (peak as f64 + d * PER_PX as f64).clamp(0.0, (N - 1) as f64);
        let (i, f) = (x.floor() as usize, x.fract());
        esf[i] + f * (esf[(i + 1).min(N - 1)] - esf[i])
    };
    // Outward slope inside: the level nearer the edge minus the level farther in, per px.
    let near = reach.min(half_width);
    let far = (reach + 2.0).min(half_width).max(near + 0.5);
    let slope = (at(-near) - at(-far)) / (far - near);
    // The step: the inside's level carried out to the edge along that slope, minus the
    // background's beyond the blur.
    let out_from = reach.min(OUT_PX as f64 - 2.0);
    let background = (0..=4).map(|k| at(out_from + 0.5 * k as f64)).sum::<f64>() / 5.0;
    let step = at(-near) + slope * near - background;
    let shift = if step.abs() > 1e-9 { slope * blur * blur / step } else { 0.0 };
    // The inner half, above the shading's slope along the step's sign.
    let inner_px = half(false, (sign * slope).max(0.0)).unwrap_or(0.0);
    // Every station's outward offset from the fitted line, in the stations' order along it.
    let offset = |&(px, py): &(f64, f64)| outward(px, py) * edge.line.distance(px, py);
    column.clear();
    column.extend(edge.points.windows(2).map(|w| (offset(&w[1]) - offset(&w[0])).abs()));
    let noise = station_noise(column);
    column.clear();
    column.extend(edge.points.iter().map(offset));
    let spread = outer_spread(column);
    let outer_px = (spread * spread - (NOISE_TO_OUTER * noise).powi(2)).max(0.0).sqrt();
    Some(EdgeSpread { blur_px: blur, step, slope, shift_px: shift, unresolved, inner_px, outer_px })
}

/// How far the [`OUTER_QUANTILE`] of normal noise lies beyond its median, in its standard
/// deviations.
const NOISE_TO_OUTER: f64 = 1.281_551_565_545;

/// How far the [`OUTER_QUANTILE`] of `offsets` lies beyond their median (0 for fewer than 3).
fn outer_spread(offsets: &mut [f64]) -> f64 {
    if offsets.len() < 3 {
        return 0.0;
    }
    offsets.sort_by(f64::total_cmp);
    let at = |f: f64| offsets[((offsets.len() - 1) as f64 * f).round() as usize];
    (at(OUTER_QUANTILE) - at(0.5)).max(0.0)
}

/// The standard deviation of one station's own noise from `steps`, the absolute differences of
/// neighbouring stations' offsets (robustly: their median over 0.6745, over √2; 0 for none). What the edge
/// found on the object's surface (shading, texture, a limb lit to the background's level) extends
/// over more than one station step and barely differs from one station to the next; the noise
/// of each station's own profile does.
fn station_noise(steps: &mut [f64]) -> f64 {
    median(steps) / 0.674_489_750_196 / std::f64::consts::SQRT_2
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A horizontal band from `ya` to `yb` (rows) on a background of `bg`: inside, `mid` at the
    /// middle and `ramp` grey levels per px more towards either limb; blurred by a Gaussian of
    /// `sigma` px and integrated over each pixel, 8 bits. Returns the pixels, 64 columns wide.
    fn band(ya: f64, yb: f64, bg: f64, mid: f64, ramp: f64, sigma: f64, height: usize) -> Vec<u8> {
        band_shaded(ya, yb, bg, |u| mid + ramp * u.abs(), sigma, height)
    }

    /// As [`band`], with the inside's level `inside(u)` at `u` px from the band's middle.
    fn band_shaded(ya: f64, yb: f64, bg: f64, inside: impl Fn(f64) -> f64, sigma: f64, height: usize) -> Vec<u8> {
        let fine = 20;
        let at = |y: f64| if y < ya || y > yb { bg } else { inside(y - 0.5 * (ya + yb)) };
        let kernel: Vec<f64> = (-(6 * fine) as i64..=(6 * fine) as i64).map(|k| (-0.5 * (k as f64 / fine as f64 / sigma).powi(2)).exp()).collect();
        let ksum: f64 = kernel.iter().sum();
        let mut column = vec![0u8; height];
        for (row, v) in column.iter_mut().enumerate() {
            let mut acc = 0.0;
            for s in 0..fine {
                let y = row as f64 - 0.5 + (s as f64 + 0.5) / fine as f64;
                let blurred: f64 = kernel.iter().enumerate().map(|(i, w)| w * at(y + (i as f64 - 6.0 * fine as f64) / fine as f64)).sum::<f64>() / ksum;
                acc += blurred;
            }
            *v = (acc / fine as f64).round().clamp(0.0, 255.0) as u8;
        }
        (0..height).flat_map(|r| std::iter::repeat(column[r]).take(64)).collect()
    }

    /// The row of the gradient peak near `near`, as the edge search places it (parabola vertex
    /// through the central-difference gradient).
    fn peak(px: &[u8], near: usize) -> f64 {
        let v = |r: usize| px[r * 64] as f64;
        let g = |r: usize| (0.5 * (v(r + 1) - v(r - 1))).abs();
        let k = (near - 3..=near + 3).max_by(|&a, &b| g(a).total_cmp(&g(b))).unwrap();
        let (gm, g0, gp) = (g(k - 1), g(k), g(k + 1));
        k as f64 + 0.5 * (gm - gp) / (gm - 2.0 * g0 + gp)
    }

    fn edge_at(y: f64) -> EdgeFit {
        let line = Line { theta: std::f64::consts::FRAC_PI_2, rho: y };
        EdgeFit { line, points: (8..56).step_by(4).map(|x| (x as f64, y)).collect(), rms_px: 0.0, systematic_px: 0.0 }
    }

    /// The spread of the edge found near row `near` of a constructed band, against the edge found
    /// near row `other`.
    fn spread_near(px: &[u8], near: usize, other: usize) -> EdgeSpread {
        let img = Gray { data: px, width: 64, height: 90 };
        let (e, o) = (edge_at(peak(px, near)), edge_at(peak(px, other)));
        spread(&img, &e, &o.line, 2, &mut SpreadScratch::default()).unwrap()
    }

    #[test]
    fn a_shaded_blurred_limb_moves_the_edge_by_the_predicted_shift() {
        // A dark conductor against a bright sky, lighter towards its limbs (as a back-lit
        // cylinder is): the blurred ramp pulls each gradient peak inwards.
        let (ya, yb, sigma) = (30.0, 60.0, 1.6);
        let px = band(ya, yb, 200.0, 40.0, 8.0, sigma, 90);
        let img = Gray { data: &px, width: 64, height: 90 };
        let (fa, fb) = (peak(&px, 30), peak(&px, 60));
        let (ea, eb) = (edge_at(fa), edge_at(fb));
        let s = spread(&img, &ea, &eb.line, 2, &mut SpreadScratch::default()).unwrap();
        // The found edge lies well inside the outline (outward error negative)…
        let err_out = ya - fa;
        assert!(err_out < -0.4, "the ramp should pull the edge in: {err_out}");
        // …by about what blur and slope predict, and the blur is about the Gaussian's.
        // (first order in the shift: 0.63 px predicted for 0.75 here)
        assert!((s.shift_px - err_out).abs() < 0.1 + 0.25 * err_out.abs(), "{s:?} against {err_out}");
        // The outer half is measured from the shifted peak, which widens it a little.
        assert!((s.blur_px - (sigma * sigma + 1.0 / 12.0).sqrt()).abs() < 0.35, "{s:?}");
        assert!(!s.unresolved);
        assert!(s.systematic_px() >= 0.4);
    }

    #[test]
    fn stations_that_scatter_inwards_bound_the_line_by_their_outer_spread() {
        // The top outline at row 30; the stations found it there or up to 2 px inside, over
        // stretches of the line (a limb lit to the background's level on some of its length), so
        // the line through them lies 1 px inside.
        let px = band(30.0, 60.0, 200.0, 40.0, 0.0, 0.5, 90);
        let img = Gray { data: &px, width: 64, height: 90 };
        let other = edge_at(peak(&px, 60)).line;
        let edge = |inside: &dyn Fn(usize) -> f64| {
            let d: Vec<f64> = (0..40).map(inside).collect();
            let mean = d.iter().sum::<f64>() / d.len() as f64;
            let points = d.iter().enumerate().map(|(i, d)| (8.0 + i as f64, 30.0 + d)).collect();
            (EdgeFit { line: Line { theta: std::f64::consts::FRAC_PI_2, rho: 30.0 + mean }, points, rms_px: 0.0, systematic_px: 0.0 }, mean)
        };
        let (e, mean) = edge(&|i| 1.0 - (std::f64::consts::TAU * i as f64 / 20.0).cos());
        let s = spread(&img, &e, &other, 2, &mut SpreadScratch::default()).unwrap();
        assert!((0.6..=1.0).contains(&s.outer_px), "{s:?}");
        // Twice the term covers the line's offset (a sharp step: without the stations' spread
        // the term would be the limb's alone, a quarter of this).
        assert!(2.0 * s.systematic_px() >= mean, "{} against the line's {mean} px inside", s.systematic_px());
        assert!(s.systematic_px() > 3.0 * LIMB_PER_BLUR * s.blur_px, "{s:?}");
        // Stations scattered as widely, but each on its own (noise the fit averages down): no
        // outer spread beyond it.
        let (noisy, _) = edge(&|i| if i % 2 == 0 { 0.0 } else { 1.6 + 0.2 * (i % 3) as f64 });
        let s = spread(&img, &noisy, &other, 2, &mut SpreadScratch::default()).unwrap();
        assert!(s.outer_px < 0.15, "{s:?}");
        // Stations on one line have no outer spread.
        let tight = spread(&img, &edge_at(peak(&px, 30)), &other, 2, &mut SpreadScratch::default()).unwrap();
        assert!(tight.outer_px < 1e-9, "{tight:?}");
    }

    #[test]
    fn a_sharp_flat_band_has_no_shift() {
        let px = band(30.0, 60.0, 200.0, 40.0, 0.0, 0.5, 90);
        let s = spread_near(&px, 60, 30);
        assert!(s.shift_px.abs() < 0.05 && s.blur_px < 0.9 && !s.unresolved, "{s:?}");
    }

    #[test]
    fn a_thin_blurred_band_is_not_resolved() {
        // 6 px wide, σ 1.5 px: no inside beyond the blur's reach, the peaks mean little.
        let px = band(40.0, 46.0, 200.0, 40.0, 6.0, 1.5, 90);
        let s = spread_near(&px, 40, 46);
        assert!(s.unresolved && s.systematic_px() >= 1.0, "{s:?}");
    }

    #[test]
    fn a_vanishing_step_is_bounded_by_the_blur_not_by_the_diverging_shift() {
        // Measured on the lit top limb of a 29 mm conductor at 0.8 m (320×240, the `shed-regrow`
        // icing event's frame 22, left image): the shading rises to within 4 grey levels of the
        // sky at the limb. The first-order shift s·σ²/C is 2.5 px there (it made σ of D 4.8 mm on
        // a number 0.24 mm off); the term stays within 2σ.
        let s = EdgeSpread { blur_px: 0.683, step: -3.69, slope: 19.78, shift_px: 19.78 * 0.683 * 0.683 / -3.69, unresolved: false, inner_px: 0.683, outer_px: 0.0 };
        assert!(s.shift_px.abs() > 2.0 * s.blur_px);
        assert!(s.systematic_px() >= s.blur_px && s.systematic_px() <= 2.0 * s.blur_px, "{:.2}", s.systematic_px());
    }

    #[test]
    fn a_limb_shaded_to_the_backgrounds_level_widens_the_inner_half_and_the_term() {
        // A cylinder's shading, 150 grey levels darker in the middle, rising to exactly the
        // background's level at the limbs and steepening towards them (as cos θ does): no step.
        // The peak is the shading's steepest point, found inside the outline; the first-order
        // shift says almost nothing, the gradient's lopsided halves say it all.
        let (ya, yb, sigma) = (30.0, 60.0, 0.7);
        let r = 0.5 * (yb - ya);
        let px = band_shaded(ya, yb, 190.0, |u| 190.0 - 150.0 * (1.0 - (u / r).powi(2)).max(0.0).sqrt(), sigma, 90);
        let s = spread_near(&px, 30, 60);
        let err = ya - peak(&px, 30);
        assert!(err < -0.5, "the peak lies inside the outline: {err:+.2} px");
        assert!(s.shift_px.abs() < 0.5 * err.abs(), "the case the shift misses: {s:?}");
        assert!(s.inner_px > MAX_INNER_TO_OUTER * s.blur_px, "{s:?}");
        assert!(err.abs() <= s.systematic_px(), "{err:+.2} px against {:.2}: {s:?}", s.systematic_px());
        // With a strong step at the limb (the shading, 60 levels deep, meets 100; the background
        // is 230), the peak is the step's again and the halves agree.
        let px = band_shaded(ya, yb, 230.0, |u| 100.0 - 60.0 * (1.0 - (u / r).powi(2)).max(0.0).sqrt(), sigma, 90);
        let s = spread_near(&px, 30, 60);
        let err = ya - peak(&px, 30);
        assert!(err.abs() < 0.3 && s.inner_px <= MAX_INNER_TO_OUTER * s.blur_px, "{err:+.2} px, {s:?}");
    }

    #[test]
    fn a_limb_whose_shading_steepens_as_the_square_root_is_covered_by_the_blur_term() {
        // A conductor darker than the sky (250), its limb at 200 (a step of 50), darker inward
        // as 41·√(distance from the limb): ρ = g√σ/C = 1 at σ 1.5 px. The peak lies 0.59 px
        // inside the outline (0.34 of the measured 1.75 px blur; the 1D model says 0.32), twice
        // the first-order shift from the slope measured 4–6 px in (0.27); the blur term covers
        // it within 2 of its σ, the shift alone did not.
        let (ya, yb, sigma) = (30.0, 60.0, 1.5);
        let r = 0.5 * (yb - ya);
        let px = band_shaded(ya, yb, 250.0, |u| 200.0 - 41.0 * (r - u.abs()).max(0.0).sqrt(), sigma, 90);
        let s = spread_near(&px, 30, 60);
        let err = ya - peak(&px, 30);
        assert!(err < -0.2 && err.abs() > 2.0 * s.shift_px.abs(), "{err:+.2} px, {s:?}");
        assert!(s.inner_px <= MAX_INNER_TO_OUTER * s.blur_px, "a step's halves: {s:?}");
        assert!(err.abs() <= 2.0 * s.systematic_px(), "{err:+.2} px against {:.2}: {s:?}", s.systematic_px());
        assert!(s.systematic_px() >= LIMB_PER_BLUR * s.blur_px);
    }

    #[test]
    fn a_weak_step_on_a_strong_shading_is_not_trusted() {
        // A limb lit almost to the sky's level: a step of 10 on a ramp of 10 per px.
        let px = band(30.0, 60.0, 200.0, 40.0, 10.0, 1.2, 90);
        let s = spread_near(&px, 30, 60);
        assert!(!s.unresolved && s.systematic_px() >= s.blur_px, "{s:?}");
    }
}
