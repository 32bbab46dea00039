//! Thin-line localization in one grey image (a conductor a few pixels wide, e.g. on a UAV
//! photograph): scale-normalized ridges propose lines, and a line test asks for support along
//! the line's whole length, with no contrast threshold.
//!
//! Proposals: at each scale σ of [`RIDGE_SIGMAS_PX`] the Hessian's eigenvalue of largest
//! magnitude, times σ² (Lindeberg's scale normalization: a bar's response at its own scale is
//! proportional to its contrast, whatever its width), marks bright (negative) and dark (positive)
//! ridges; pixels whose response exceeds the image's own spread of that response (1.4826 × its
//! median absolute deviation, the robust σ of the response over the whole image) vote in a Hough
//! transform, and the strongest lines of each map are candidates.
//!
//! The line test: at stations every [`STATION_STEP_PX`] along the candidate's whole length
//! inside the image, the smoothed intensity on the line is compared with the intensity one bar
//! width (2√3 σ) to either side; the station supports a bright (dark) line when the centre is
//! brighter (darker) than both sides. In clutter with no line the centre is the extreme of three
//! samples about one time in three ([`NULL_RATE`]), so the count of supporting stations is judged
//! as a binomial against that rate: z = (k − n/3) / √(n · 2/9). A step edge (a kerb, a roof's
//! edge) supports nowhere — its centre lies between its sides —, texture supports at the null
//! rate, and a line must hold along its length to reach a high z. The best few candidates are
//! refined (a line fitted to the ridge's sub-pixel crest at each station, outliers trimmed) and
//! the most significant refined line wins; below [`MIN_SIGNIFICANCE`] nothing is found.

use super::hough::Hough;
use super::locate::Line;
use super::MeasureError;
use opencv::core::{Mat, Point, CV_32F};
use opencv::imgproc;
use opencv::prelude::*;

/// Scales σ of the ridge filters (px): bars about 2√3 σ wide, 3.5 to 16 px.
pub const RIDGE_SIGMAS_PX: [f64; 5] = [1.0, 1.5, 2.0, 3.0, 4.5];
/// Hough candidates kept per ridge map (one map per scale and polarity).
const CANDIDATES_PER_MAP: usize = 20;
/// Candidates of each ridge map (the most significant first) refined before the final choice:
/// each scale and polarity proposes its own, so a bar's finer scales (whose crests hug its
/// edges) cannot crowd out the scale that fits it.
const REFINED_PER_MAP: usize = 2;
/// Station spacing along a candidate (px).
pub const STATION_STEP_PX: f64 = 2.0;
/// Chance that a station supports a line where there is none: the centre of three samples of
/// clutter is their extreme (in the line's sense) one time in three.
pub const NULL_RATE: f64 = 1.0 / 3.0;
/// Least significance (binomial z against [`NULL_RATE`]) of a found line: 5σ.
pub const MIN_SIGNIFICANCE: f64 = 5.0;
/// Fewest stations inside the image for a line to be judged at the common spacing.
const MIN_STATIONS: usize = 20;
/// Fewest stations 3σ apart for the significance test: with 12, all supporting gives z = 4.9,
/// short of [`MIN_SIGNIFICANCE`], so a line this short is never found.
const MIN_INDEPENDENT_STATIONS: usize = 12;
/// Reach of the crest search across the line when refining (px).
const CREST_REACH_PX: f64 = 3.0;
/// Step of the crest search (px).
const CREST_STEP_PX: f64 = 0.5;
/// Crest points are kept within three robust σ of the fitted line, and within this at least (px).
const TRIM_MIN_PX: f64 = 0.5;

/// A thin line found in one image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThinLine {
    /// The line (its axis).
    pub line: Line,
    /// Width of the bar the winning scale is tuned to, 2√3 σ (px).
    pub width_px: f64,
    /// Fraction of the stations along the line that support it.
    pub consistency: f64,
    /// Binomial z of the supporting stations against [`NULL_RATE`].
    pub significance: f64,
    /// Median signed contrast of the centre against the nearer side (grey levels; negative:
    /// darker than its sides).
    pub contrast: f64,
}

/// One scale's maps: the smoothed image and the scale-normalized ridge response.
#[derive(Default)]
struct ScaleMaps {
    smooth: Mat,
    ridge: Vec<f32>,
}

/// The detector with its buffers, reused from one image to the next.
#[derive(Default)]
pub struct ThinLocator {
    grey: Mat,
    hxx: Mat,
    hyy: Mat,
    hxy: Mat,
    mask: Mat,
    scales: Vec<ScaleMaps>,
    hough: Hough,
    scratch: Vec<f32>,
    points: Vec<(f64, f64)>,
    residuals: Vec<f64>,
    profile: Vec<f64>,
}

/// A float image with clamped bilinear sampling (the edge pixels repeat outside).
struct Float<'a> {
    data: &'a [f32],
    w: usize,
    h: usize,
}

impl Float<'_> {
    fn at(&self, x: f64, y: f64) -> f64 {
        let x = x.clamp(0.0, (self.w - 1) as f64);
        let y = y.clamp(0.0, (self.h - 1) as f64);
        let (x0, y0) = (x as usize, y as usize);
        let (x1, y1) = ((x0 + 1).min(self.w - 1), (y0 + 1).min(self.h - 1));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let p = |xx: usize, yy: usize| f64::from(self.data[yy * self.w + xx]);
        (p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx) * (1.0 - fy) + (p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx) * fy
    }
}

/// Gaussian, first and second derivative kernels of scale `sigma` (px), ±3σ.
fn kernels(sigma: f64) -> [Vec<f32>; 3] {
    let r = (3.0 * sigma).ceil() as i32;
    let g: Vec<f64> = (-r..=r).map(|x| (-(f64::from(x).powi(2)) / (2.0 * sigma * sigma)).exp()).collect();
    let sum: f64 = g.iter().sum();
    let (mut k0, mut k1, mut k2): (Vec<f32>, Vec<f32>, Vec<f32>) = (Vec::new(), Vec::new(), Vec::new());
    for (i, gi) in g.iter().enumerate() {
        let x = f64::from(i as i32 - r);
        let gi = gi / sum;
        k0.push(gi as f32);
        k1.push((-x / (sigma * sigma) * gi) as f32);
        k2.push(((x * x / sigma.powi(4) - 1.0 / (sigma * sigma)) * gi) as f32);
    }
    // Cut at ±3σ the second derivative no longer sums to zero, and a flat bright area would look
    // like a bright ridge: take the mean out, then scale it to measure x²/2 as 1 (an exact second
    // derivative), as the first derivative is scaled to measure x as 1.
    let mean = k2.iter().map(|&v| f64::from(v)).sum::<f64>() / k2.len() as f64;
    let moment2: f64 = k2.iter().enumerate().map(|(i, &v)| (f64::from(v) - mean) * 0.5 * f64::from(i as i32 - r).powi(2)).sum();
    let moment1: f64 = k1.iter().enumerate().map(|(i, &v)| -f64::from(v) * f64::from(i as i32 - r)).sum();
    let k2 = k2.iter().map(|&v| ((f64::from(v) - mean) / moment2) as f32).collect();
    let k1 = k1.iter().map(|&v| (f64::from(v) / moment1) as f32).collect();
    [k0, k1, k2]
}

/// The stations along `line` inside a `w`×`h` image: (x, y) every `step_px`.
fn stations(line: &Line, w: usize, h: usize, step_px: f64) -> impl Iterator<Item = (f64, f64)> {
    let (nx, ny) = line.normal();
    let (tx, ty) = line.direction();
    let (x0, y0) = (line.rho * nx, line.rho * ny);
    let (wf, hf) = ((w - 1) as f64, (h - 1) as f64);
    let reach = (w + h) as f64;
    let n = (2.0 * reach / step_px) as usize;
    (0..n).map(move |i| -reach + i as f64 * step_px).map(move |s| (x0 + s * tx, y0 + s * ty)).filter(move |&(x, y)| x >= 0.0 && y >= 0.0 && x <= wf && y <= hf)
}

/// Binomial z of `k` supporting stations of `n` against [`NULL_RATE`].
fn significance(k: usize, n: usize) -> f64 {
    (k as f64 - n as f64 * NULL_RATE) / (n as f64 * NULL_RATE * (1.0 - NULL_RATE)).sqrt()
}

/// How a line ranks: (Wilson bound of its supporting fraction, one station's share of it, signed
/// contrast).
type RankKey = (f64, f64, f64);

/// Wilson's lower bound (2σ) of the fraction `k` of `n`.
fn wilson_lower(k: usize, n: usize) -> f64 {
    let (f, n, z2) = (k as f64 / n as f64, n as f64, 4.0);
    (f + z2 / (2.0 * n) - 2.0 * (f * (1.0 - f) / n + z2 / (4.0 * n * n)).sqrt()) / (1.0 + z2 / n)
}

/// The line test (see the module note) with stations every `step_px`: (supporting stations,
/// stations, median signed contrast), or `None` with fewer than [`MIN_STATIONS`] stations
/// ([`MIN_INDEPENDENT_STATIONS`] when they are farther apart than the common spacing).
/// `bright` is the line's polarity, `d_px` the distance to the sides.
fn line_test(smooth: &Float, line: &Line, d_px: f64, bright: bool, step_px: f64, scratch: &mut Vec<f32>) -> Option<(usize, usize, f64)> {
    let min_stations = if step_px > STATION_STEP_PX { MIN_INDEPENDENT_STATIONS } else { MIN_STATIONS };
    let (nx, ny) = line.normal();
    let sign = if bright { 1.0 } else { -1.0 };
    scratch.clear();
    let mut k = 0usize;
    for (x, y) in stations(line, smooth.w, smooth.h, step_px) {
        let c = smooth.at(x, y);
        let l = smooth.at(x - d_px * nx, y - d_px * ny);
        let r = smooth.at(x + d_px * nx, y + d_px * ny);
        let v = (sign * (c - l)).min(sign * (c - r));
        if v > 0.0 {
            k += 1;
        }
        scratch.push(v as f32);
    }
    let n = scratch.len();
    if n < min_stations {
        return None;
    }
    let mid = n / 2;
    let median = f64::from(*scratch.select_nth_unstable_by(mid, f32::total_cmp).1);
    Some((k, n, sign * median))
}

/// Total-least-squares line through `pts`, or `None` when they are too few or coincide.
fn fit_line(pts: &[(f64, f64)]) -> Option<Line> {
    if pts.len() < MIN_STATIONS {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for &(x, y) in pts {
        sxx += (x - mx) * (x - mx);
        syy += (y - my) * (y - my);
        sxy += (x - mx) * (y - my);
    }
    if sxx + syy < 1e-9 {
        return None;
    }
    // The normal is the direction of least spread.
    let phi = 0.5 * (2.0 * sxy).atan2(sxx - syy) + std::f64::consts::FRAC_PI_2;
    let theta = phi.rem_euclid(std::f64::consts::PI);
    Some(Line { theta, rho: theta.cos() * mx + theta.sin() * my })
}

impl ThinLocator {
    /// The most significant thin straight line in an 8-bit grey image, or `None`.
    pub fn locate(&mut self, grey: &Mat) -> Result<Option<ThinLine>, MeasureError> {
        if grey.typ() != opencv::core::CV_8UC1 || grey.rows() < 16 || grey.cols() < 16 {
            return Err(MeasureError::Input("expected an 8-bit grey image of at least 16x16 px".into()));
        }
        let (w, h) = (grey.cols() as usize, grey.rows() as usize);
        grey.convert_to(&mut self.grey, CV_32F, 1.0, 0.0)?;
        self.scales.resize_with(RIDGE_SIGMAS_PX.len(), ScaleMaps::default);
        let min_votes = (0.1 * w.min(h) as f64) as i32;
        // (z, scale index, bright, line): the best REFINED_PER_MAP candidates of every map.
        let mut cands: Vec<(f64, usize, bool, Line)> = Vec::new();
        for (si, &sigma) in RIDGE_SIGMAS_PX.iter().enumerate() {
            let [k0, k1, k2] = kernels(sigma);
            let (k0, k1, k2) = (Mat::from_slice(&k0)?.try_clone()?, Mat::from_slice(&k1)?.try_clone()?, Mat::from_slice(&k2)?.try_clone()?);
            let sep = |src: &Mat, dst: &mut Mat, kx: &Mat, ky: &Mat| imgproc::sep_filter_2d(src, dst, CV_32F, kx, ky, Point::new(-1, -1), 0.0, opencv::core::BORDER_DEFAULT);
            let maps = &mut self.scales[si];
            sep(&self.grey, &mut maps.smooth, &k0, &k0)?;
            sep(&self.grey, &mut self.hxx, &k2, &k0)?;
            sep(&self.grey, &mut self.hyy, &k0, &k2)?;
            sep(&self.grey, &mut self.hxy, &k1, &k1)?;
            let (xx, yy, xy) = (self.hxx.data_typed::<f32>()?, self.hyy.data_typed::<f32>()?, self.hxy.data_typed::<f32>()?);
            let s2 = (sigma * sigma) as f32;
            maps.ridge.clear();
            maps.ridge.extend(xx.iter().zip(yy).zip(xy).map(|((&a, &c), &b)| {
                // The eigenvalue of larger magnitude: tr/2 ± √((a−c)²/4 + b²), the sign of tr.
                let half = 0.5 * (a + c);
                let d = (0.25 * (a - c) * (a - c) + b * b).sqrt();
                s2 * if half >= 0.0 { half + d } else { half - d }
            }));
            // The response's robust spread over the whole image (1.4826 × MAD).
            self.scratch.clear();
            self.scratch.extend_from_slice(&maps.ridge);
            let mid = self.scratch.len() / 2;
            let med = *self.scratch.select_nth_unstable_by(mid, f32::total_cmp).1;
            for v in self.scratch.iter_mut() {
                *v = (*v - med).abs();
            }
            let spread = 1.4826 * *self.scratch.select_nth_unstable_by(mid, f32::total_cmp).1;
            let smooth = Float { data: maps.smooth.data_typed::<f32>()?, w, h };
            let d_px = 2.0 * 3f64.sqrt() * sigma;
            for bright in [true, false] {
                // A bright ridge curves down: negative response.
                let sign = if bright { -1.0 } else { 1.0 };
                if self.mask.rows() != h as i32 || self.mask.cols() != w as i32 {
                    self.mask = Mat::new_rows_cols_with_default(h as i32, w as i32, opencv::core::CV_8UC1, opencv::core::Scalar::all(0.0))?;
                }
                for (m, &r) in self.mask.data_bytes_mut()?.iter_mut().zip(&maps.ridge) {
                    *m = if sign * r > spread { 255 } else { 0 };
                }
                let first = cands.len();
                for (rho, theta) in self.hough.lines(&self.mask, std::f64::consts::PI / 360.0, min_votes.max(10), CANDIDATES_PER_MAP)? {
                    let line = Line { rho, theta };
                    if let Some((k, n, _)) = line_test(&smooth, &line, d_px, bright, STATION_STEP_PX, &mut self.scratch) {
                        cands.push((significance(k, n), si, bright, line));
                    }
                }
                cands[first..].sort_by(|a, b| b.0.total_cmp(&a.0));
                cands.truncate(first + REFINED_PER_MAP);
            }
        }
        // Ranked by the supporting fraction at the common station spacing, as a lower bound
        // (Wilson's, 2σ: a long line holding at most stations beats a short one holding at all);
        // bounds within one station of each other tie, and the stronger centre then wins (a
        // line off the bar's centre, or at a scale that does not fit it, has less contrast).
        // Found only when significant with stations far enough apart (3σ) that their noise is
        // nearly independent, as the binomial assumes.
        let mut best: Option<(f64, f64, ThinLine)> = None;
        let better = |a: (f64, f64, f64), b: (f64, f64, f64)| if (a.0 - b.0).abs() > a.1.max(b.1) { a.0 > b.0 } else { a.2.abs() > b.2.abs() };
        for &(_, si, bright, found) in &cands {
            let sigma = RIDGE_SIGMAS_PX[si];
            let d_px = 2.0 * 3f64.sqrt() * sigma;
            let refined = self.refine(si, bright, found, w, h)?;
            let smooth = Float { data: self.scales[si].smooth.data_typed::<f32>()?, w, h };
            // Hough's line stands in for its refinement only when it tests better by more than
            // a station (at a scale finer than the bar, the crest lies inside one edge of it);
            // otherwise the refinement, Hough's line being a guess on a 0.5° grid.
            let mut pick: Option<(RankKey, usize, usize, Line)> = None;
            for line in [refined, found] {
                let Some((k, n, contrast)) = line_test(&smooth, &line, d_px, bright, STATION_STEP_PX, &mut self.scratch) else { continue };
                let key = (wilson_lower(k, n), 1.0 / n as f64, contrast);
                if pick.as_ref().map_or(true, |p| key.0 - p.0 .0 > key.1.max(p.0 .1)) {
                    pick = Some((key, k, n, line));
                }
            }
            let Some((key, k, n, line)) = pick else { continue };
            let Some((ki, ni, _)) = line_test(&smooth, &line, d_px, bright, STATION_STEP_PX.max(3.0 * sigma), &mut self.scratch) else { continue };
            let z = significance(ki, ni);
            if z >= MIN_SIGNIFICANCE && best.as_ref().map_or(true, |b| better(key, (b.0, b.1, b.2.contrast))) {
                best = Some((key.0, key.1, ThinLine { line, width_px: d_px, consistency: k as f64 / n as f64, significance: z, contrast: key.2 }));
            }
        }
        Ok(best.map(|b| b.2))
    }

    /// The line test of the module note applied to a given line as a bar `width_px` wide (either
    /// polarity, the better): (supporting fraction, z with stations 3σ apart), or `None` when the
    /// line has too few stations in the image. For judging another locator's band by the same
    /// rule as the thin lines.
    pub fn judge(&mut self, grey: &Mat, line: &Line, width_px: f64) -> Result<Option<(f64, f64)>, MeasureError> {
        if grey.typ() != opencv::core::CV_8UC1 || grey.rows() < 16 || grey.cols() < 16 {
            return Err(MeasureError::Input("expected an 8-bit grey image of at least 16x16 px".into()));
        }
        let sigma = (width_px / (2.0 * 3f64.sqrt())).max(0.5);
        grey.convert_to(&mut self.grey, CV_32F, 1.0, 0.0)?;
        imgproc::gaussian_blur(&self.grey, &mut self.hxx, opencv::core::Size::new(0, 0), sigma, sigma, opencv::core::BORDER_DEFAULT)?;
        let smooth = Float { data: self.hxx.data_typed::<f32>()?, w: grey.cols() as usize, h: grey.rows() as usize };
        let mut best: Option<(f64, f64)> = None;
        for bright in [true, false] {
            let (Some((k, n, _)), Some((ki, ni, _))) = (line_test(&smooth, line, width_px, bright, STATION_STEP_PX, &mut self.scratch), line_test(&smooth, line, width_px, bright, (STATION_STEP_PX + 1e-9).max(3.0 * sigma), &mut self.scratch)) else { continue };
            let (frac, z) = (k as f64 / n as f64, significance(ki, ni));
            if best.map_or(true, |b| z > b.1) {
                best = Some((frac, z));
            }
        }
        Ok(best)
    }

    /// `line` fitted to the ridge's crest: at each station the strongest response of the line's
    /// polarity within ±[`CREST_REACH_PX`] across it (half-pixel steps), three times over, the
    /// crest points beyond three robust σ of each fit dropped before the next.
    fn refine(&mut self, si: usize, bright: bool, mut line: Line, w: usize, h: usize) -> Result<Line, MeasureError> {
        let sign = if bright { -1.0 } else { 1.0 };
        let ridge = Float { data: &self.scales[si].ridge, w, h };
        let steps = (2.0 * CREST_REACH_PX / CREST_STEP_PX) as usize;
        let offset = |i: usize| -CREST_REACH_PX + CREST_STEP_PX * i as f64;
        self.profile.resize(steps + 1, 0.0);
        for _ in 0..3 {
            let (nx, ny) = line.normal();
            self.points.clear();
            for (x, y) in stations(&line, w, h, STATION_STEP_PX) {
                for (i, v) in self.profile.iter_mut().enumerate() {
                    *v = sign * ridge.at(x + offset(i) * nx, y + offset(i) * ny);
                }
                let Some((peak, &pv)) = self.profile.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)) else { continue };
                // A crest at the end of the reach is not this line's.
                if pv <= 0.0 || peak == 0 || peak == steps {
                    continue;
                }
                // The centroid of the positive lobe around the peak: the bar's centre, also
                // where a wide bar's response is flat on top and noise moves the peak.
                let (mut a, mut b) = (peak, peak);
                while a > 0 && self.profile[a - 1] > 0.0 {
                    a -= 1;
                }
                while b < steps && self.profile[b + 1] > 0.0 {
                    b += 1;
                }
                let (sw, so) = (a..=b).fold((0.0, 0.0), |acc, i| (acc.0 + self.profile[i], acc.1 + self.profile[i] * offset(i)));
                let o = so / sw;
                self.points.push((x + o * nx, y + o * ny));
            }
            let Some(mut fit) = fit_line(&self.points) else { break };
            for _ in 0..3 {
                // Outliers: beyond three robust σ of the residuals (half a pixel at least).
                self.residuals.clear();
                self.residuals.extend(self.points.iter().map(|&(x, y)| fit.distance(x, y).abs()));
                let mid = self.residuals.len() / 2;
                let mad = *self.residuals.select_nth_unstable_by(mid, f64::total_cmp).1;
                let limit = (3.0 * 1.4826 * mad).max(TRIM_MIN_PX);
                let before = self.points.len();
                self.points.retain(|&(x, y)| fit.distance(x, y).abs() < limit);
                if self.points.len() == before {
                    break;
                }
                match fit_line(&self.points) {
                    Some(f) => fit = f,
                    None => break,
                }
            }
            line = fit;
        }
        Ok(line)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, CV_8UC1};

    fn image_with_line(dark: bool, width: i32) -> Mat {
        let mut m = Mat::new_rows_cols_with_default(240, 320, CV_8UC1, Scalar::all(128.0)).unwrap();
        // A step edge (not a ridge) and a noisy background.
        imgproc::rectangle(&mut m, opencv::core::Rect::new(0, 0, 120, 240), Scalar::all(90.0), -1, imgproc::LINE_8, 0).unwrap();
        let mut noise = Mat::new_rows_cols_with_default(240, 320, CV_8UC1, Scalar::all(0.0)).unwrap();
        opencv::core::randn(&mut noise, &Scalar::all(0.0), &Scalar::all(6.0)).unwrap();
        let v = if dark { 40.0 } else { 220.0 };
        imgproc::line(&mut m, Point::new(0, 60), Point::new(319, 180), Scalar::all(v), width, imgproc::LINE_8, 0).unwrap();
        let mut out = Mat::default();
        opencv::core::add(&m, &noise, &mut out, &opencv::core::no_array(), -1).unwrap();
        out
    }

    #[test]
    fn finds_a_thin_or_wide_dark_or_bright_line_and_not_the_step_edge() {
        for dark in [true, false] {
            for width in [3, 9] {
                let img = image_with_line(dark, width);
                let Some(t) = ThinLocator::default().locate(&img).unwrap() else { panic!("dark {dark} width {width}: not found") };
                for (x, y) in [(0.0, 60.0), (160.0, 120.2), (319.0, 180.0)] {
                    assert!(t.line.distance(x, y).abs() < 2.0, "dark {dark} width {width}: {t:?} misses ({x}, {y})");
                }
                assert_eq!(t.contrast < 0.0, dark, "{t:?}");
                assert!(t.consistency > 0.9 && t.significance > MIN_SIGNIFICANCE, "{t:?}");
            }
        }
    }

    #[test]
    fn flat_noise_and_tiny_images_give_none_or_an_error() {
        let flat = Mat::new_rows_cols_with_default(100, 100, CV_8UC1, Scalar::all(100.0)).unwrap();
        assert_eq!(ThinLocator::default().locate(&flat).unwrap(), None);
        // Texture alone: stations support at about the null rate, far below 5σ.
        let mut noise = Mat::new_rows_cols_with_default(240, 320, CV_8UC1, Scalar::all(0.0)).unwrap();
        opencv::core::randu(&mut noise, &Scalar::all(0.0), &Scalar::all(255.0)).unwrap();
        assert_eq!(ThinLocator::default().locate(&noise).unwrap(), None);
        let tiny = Mat::new_rows_cols_with_default(8, 8, CV_8UC1, Scalar::all(100.0)).unwrap();
        assert!(ThinLocator::default().locate(&tiny).is_err());
    }
}
