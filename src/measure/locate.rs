//! Locating the conductor: its two silhouette lines in a rectified grey image (Canny + Hough).

use super::MeasureError;
use super::hough::Hough;
use opencv::core::{Mat, Size};
use opencv::prelude::*;

/// A borrowed 8-bit grey image with bilinear sampling.
#[derive(Clone, Copy)]
pub struct Gray<'a> {
    /// Row-major pixels.
    pub data: &'a [u8],
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
}

impl<'a> Gray<'a> {
    /// Views a continuous CV_8UC1 Mat.
    pub fn of(m: &'a Mat) -> Result<Gray<'a>, MeasureError> {
        if m.typ() != opencv::core::CV_8UC1 || !m.is_continuous() {
            return Err(MeasureError::Input("expected a continuous 8-bit grey image".into()));
        }
        Ok(Gray { data: m.data_bytes()?, width: m.cols() as usize, height: m.rows() as usize })
    }

    /// Bilinear sample at (x, y); `None` outside the image.
    pub fn sample(&self, x: f64, y: f64) -> Option<f64> {
        if !(x >= 0.0 && y >= 0.0 && x <= (self.width - 1) as f64 && y <= (self.height - 1) as f64) {
            return None;
        }
        // Truncation is the floor here: both are ≥ 0.
        let (x0, y0) = (x as usize, y as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let p = |xx: usize, yy: usize| self.data[yy * self.width + xx] as f64;
        Some((p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx) * (1.0 - fy) + (p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx) * fy)
    }
}

/// An image line `n · p = rho` with unit normal n = (cos θ, sin θ).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Line {
    /// Angle of the normal (rad).
    pub theta: f64,
    /// Signed distance from the origin (px).
    pub rho: f64,
}

impl Line {
    /// Unit normal.
    pub fn normal(&self) -> (f64, f64) {
        (self.theta.cos(), self.theta.sin())
    }
    /// Unit direction along the line (x-positive for near-horizontal lines).
    pub fn direction(&self) -> (f64, f64) {
        let (nx, ny) = self.normal();
        if ny >= 0.0 { (ny, -nx) } else { (-ny, nx) }
    }
    /// Signed distance of a point from the line (px).
    pub fn distance(&self, x: f64, y: f64) -> f64 {
        let (nx, ny) = self.normal();
        nx * x + ny * y - self.rho
    }
    /// +1 where this line's normal, at (x, y), points away from `other` (outward of a band whose
    /// other edge `other` is), else −1.
    pub fn away_from(&self, other: &Line, x: f64, y: f64) -> f64 {
        let (nx, ny) = self.normal();
        if other.distance(x + nx, y + ny).abs() > other.distance(x, y).abs() {
            1.0
        } else {
            -1.0
        }
    }
    /// [`Line::away_from`] at the foot of the perpendicular from the origin.
    pub fn outward_from(&self, other: &Line) -> f64 {
        let (nx, ny) = self.normal();
        self.away_from(other, self.rho * nx, self.rho * ny)
    }
    /// The same line with its normal turned to agree with `other`'s (θ and θ+π are one line).
    pub fn aligned_to(&self, other: &Line) -> Line {
        let (a, b) = (self.normal(), other.normal());
        if a.0 * b.0 + a.1 * b.1 >= 0.0 {
            *self
        } else {
            Line { theta: self.theta + std::f64::consts::PI, rho: -self.rho }
        }
    }
    /// Homogeneous coefficients (a, b, c) with a x + b y + c = 0.
    pub fn homogeneous(&self) -> [f64; 3] {
        let (nx, ny) = self.normal();
        [nx, ny, -self.rho]
    }
}

/// The conductor in one image: its two silhouette lines and the axis between them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Band {
    /// The axis (mid-line) of the band.
    pub axis: Line,
    /// Half the width across the band where it crosses the image centre (px).
    pub half_width_px: f64,
    /// The silhouette on the negative side of the axis normal (same normal orientation).
    pub edge_a: Line,
    /// The silhouette on the positive side.
    pub edge_b: Line,
}

impl Band {
    /// A band from two lines with the same normal orientation.
    pub fn from_edges(a: Line, b: Line) -> Band {
        let (a, b) = if a.rho <= b.rho { (a, b) } else { (b, a) };
        Band { axis: Line { theta: 0.5 * (a.theta + b.theta), rho: 0.5 * (a.rho + b.rho) }, half_width_px: 0.5 * (b.rho - a.rho), edge_a: a, edge_b: b }
    }
}

/// Most locator hypotheses per image: one per selector (see [`Locator::locate`]).
pub const MAX_HYPOTHESES: usize = 2;

/// Most Hough lines considered as silhouette candidates (the strongest first).
pub const MAX_CANDIDATE_LINES: usize = 60;

/// The bands the locator proposes for one image, best first.
pub type Hypotheses = heapless::Vec<Band, MAX_HYPOTHESES>;

/// The locator with its buffers: the reduced image, its edges, the Hough lines and the candidate
/// lists, reused from one image to the next.
#[derive(Default)]
pub struct Locator {
    /// The reduced grey image (also free for a caller's scratch use between calls).
    pub(super) small: Mat,
    edges: Mat,
    hough: Hough,
    cand: heapless::Vec<Line, MAX_CANDIDATE_LINES>,
    pairs: Vec<Band>,
    order: Vec<usize>,
    support: Support,
    /// Where the camera is aimed: (normal angle θ of the expected axis, tolerance), both in
    /// radians; lines outside it are never candidates. `None`: any direction.
    pub aim: Option<(f64, f64)>,
}

impl Locator {
    /// Finds the conductor as the strongest pair of long, near-parallel straight edges; writes
    /// the hypotheses into `out`.
    ///
    /// Hough runs on a copy downscaled to at most `work_width` px wide; the conductor spans the
    /// frame, so its silhouettes collect the most votes among straight lines.
    ///
    /// Two selectors judge the candidate pairs and each names its best band (the same band once
    /// when they agree): the caller measures each hypothesis and keeps the one that fits (see
    /// `run.rs`).
    pub fn locate(&mut self, grey: &Mat, work_width: i32, out: &mut Hypotheses) -> Result<(), MeasureError> {
        out.clear();
        let scale = (work_width as f64 / grey.cols().max(1) as f64).min(1.0);
        opencv::imgproc::resize(grey, &mut self.small, Size::new(0, 0), scale, scale, opencv::imgproc::INTER_AREA)?;
        opencv::imgproc::canny(&self.small, &mut self.edges, 20.0, 60.0, 3, true)?;
        let min_votes = (self.small.cols().max(self.small.rows()) as f64 * 0.25) as i32;
        self.cand.clear();
        for (rho, theta) in self.hough.lines(&self.edges, std::f64::consts::PI / 720.0, min_votes.max(10), MAX_CANDIDATE_LINES)? {
            if self.aim.is_some_and(|(aim, tol)| angle_between(theta, aim) > tol) {
                continue;
            }
            // Cannot fail: at most MAX_CANDIDATE_LINES.
            let _ = self.cand.push(Line { rho: rho / scale, theta });
        }
        let max_gap = grey.rows().max(grey.cols()) as f64 * 0.5;
        let img = Gray::of(grey)?;
        // Every near-parallel pair is a candidate. A conductor is one object along its whole
        // length: the intensity profile across it (its shading) repeats at every station, and both
        // of its silhouettes are steps at most stations — of either sign, since a shaded limb can
        // be darker or brighter than a textured background. Of the pairs that pass, the widest
        // wins: any other passing pair (a shading boundary and one silhouette, duplicates of an
        // edge) lies within it.
        self.pairs.clear();
        self.pairs.extend(pairs(&self.cand, max_gap));
        // Hough's lines come in near-duplicates a pixel or two apart: among the pairs nearly as
        // wide as the widest, the one whose lines sit on the steps most often is on the
        // silhouettes (a pair overshooting into a uniform sky still looks consistent, but steps
        // less often). So the pairs are judged widest first, down to 0.8 of the widest that
        // passes in the same direction; ties go to the later pair in Hough's order. Directions
        // are kept apart: a passing pair of crossing streaks (snow) says nothing about how wide
        // the conductor's near-duplicates are, and must not stop its pairs being judged.
        self.order.clear();
        self.order.extend(0..self.pairs.len());
        self.order.sort_unstable_by(|&i, &j| self.pairs[j].half_width_px.total_cmp(&self.pairs[i].half_width_px));
        let mut best: Option<(f64, usize)> = None;
        // (axis θ, width) of the widest passing pair of each direction seen.
        let mut widest: heapless::Vec<(f64, f64), MAX_DIRECTIONS> = heapless::Vec::new();
        for &i in &self.order {
            let band = &self.pairs[i];
            let width = 2.0 * band.half_width_px;
            let group = widest.iter().position(|&(theta, _)| same_direction(theta, band.axis.theta));
            if group.is_some_and(|g| width < 0.8 * widest[g].1) {
                // Every wider pair of this direction has been judged; others may remain.
                continue;
            }
            let (consistency, steps) = support(&img, band, &mut self.support);
            if consistency >= 0.6 && steps >= MIN_STEP_FRACTION {
                if group.is_none() {
                    // A direction beyond MAX_DIRECTIONS is still judged, only never cut short.
                    let _ = widest.push((band.axis.theta, width));
                }
                if best.map_or(true, |(bs, bi)| steps.total_cmp(&bs).then(width.total_cmp(&(2.0 * self.pairs[bi].half_width_px))).then(i.cmp(&bi)).is_gt()) {
                    best = Some((steps, i));
                }
            }
        }
        let by_profile = best.map(|(_, i)| self.pairs[i]);
        // Second opinion: the pair whose two edges step with one sign most strongly and most often
        // (ice darker or brighter than a uniform backdrop on both sides).
        let mut by_step: Option<(f64, Band)> = None;
        for band in &self.pairs {
            let score = step_support(&img, band);
            if score > by_step.map_or(0.0, |b| b.0) {
                by_step = Some((score, *band));
            }
        }
        if let Some(b) = by_profile {
            // Cannot fail: the first of MAX_HYPOTHESES.
            let _ = out.push(b);
        }
        if let Some((_, b)) = by_step {
            if !out.iter().any(|o| (o.edge_a.rho - b.edge_a.rho).abs() < 3.0 && (o.edge_b.rho - b.edge_b.rho).abs() < 3.0) {
                // Cannot fail: at most the second of MAX_HYPOTHESES.
                let _ = out.push(b);
            }
        }
        if out.is_empty() {
            return Err(MeasureError::ConductorNotFound);
        }
        Ok(())
    }
}

/// The band in one image of the conductor another image of the same rig shows as `like`, or
/// `None`: for the other camera's locator found nothing (a faint silhouette in fog that Canny
/// broke into pieces too short for Hough). Both rectified images see one straight conductor
/// from nearly one direction and at one range, so its image there runs within
/// [`BAND_LIKE_TILT_DEG`] of `like`'s axis and is as wide within [`BAND_LIKE_WIDTH`] (and a
/// pixel): the gradient across that direction, summed along every line of it (1 px apart), has
/// a significant peak at each silhouette — a faint edge adds up over the whole length, where the
/// background's steps do not. The pair of peaks at that width with the largest sum wins; each
/// must stand [`BAND_LIKE_MIN_Z`] robust standard deviations above the profile's own scatter
/// (every line's sum over the square root of its length, so that short lines at the image's
/// corners have noise's spread, not more).
/// Every check downstream judges the band as any located one.
pub fn band_like(img: &Gray, like: &Band, scratch: &mut LikeScratch) -> Option<Band> {
    let width = 2.0 * like.half_width_px;
    let widths = (((width * (1.0 - BAND_LIKE_WIDTH)) - 1.0).floor().max(3.0) as usize, ((width * (1.0 + BAND_LIKE_WIDTH)) + 1.0).ceil() as usize);
    let steps = (BAND_LIKE_TILT_DEG / BAND_LIKE_TILT_STEP_DEG).round() as i32;
    let mut best: Option<(f64, Band)> = None;
    for k in -steps..=steps {
        let theta = like.axis.theta + (k as f64 * BAND_LIKE_TILT_STEP_DEG).to_radians();
        if let Some((score, band)) = best_pair(img, theta, widths, scratch) {
            if best.map_or(true, |(s, _)| score > s) {
                best = Some((score, band));
            }
        }
    }
    best.map(|(_, b)| b)
}

/// The pair of lines at normal angle `theta`, `widths` (px, inclusive) apart, whose summed
/// gradient across them stands out most from the profile's scatter (the sum of their two z
/// values, each at least [`BAND_LIKE_MIN_Z`] and a local peak within 2 px), with that sum.
fn best_pair(img: &Gray, theta: f64, widths: (usize, usize), scratch: &mut LikeScratch) -> Option<(f64, Band)> {
    let LikeScratch { profile, mean, values } = scratch;
    let (w, h) = (img.width, img.height);
    if w < 3 || h < 3 {
        return None;
    }
    let diag = ((w * w + h * h) as f64).sqrt();
    let (c, sn) = (theta.cos(), theta.sin());
    // ρ = x cos θ + y sin θ spans at most ±diag over the image.
    profile.clear();
    profile.resize(2 * diag.ceil() as usize + 2, (0.0, 0));
    let at = |x: usize, y: usize| f64::from(img.data[y * w + x]);
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let g = 0.5 * ((at(x + 1, y) - at(x - 1, y)) * c + (at(x, y + 1) - at(x, y - 1)) * sn);
            let rho = x as f64 * c + y as f64 * sn;
            let e = &mut profile[(rho + diag).floor() as usize];
            e.0 += g;
            e.1 += 1;
        }
    }
    // Each line's sum over √n (noise gives every line, long or short, one spread), over lines at
    // least a quarter of the longest.
    let longest = profile.iter().map(|e| e.1).max().unwrap_or(0);
    mean.clear();
    mean.extend(profile.iter().map(|&(sum, n)| if n > 0 && 4 * n >= longest { sum / f64::from(n).sqrt() } else { f64::NAN }));
    values.clear();
    values.extend(mean.iter().copied().filter(|v| !v.is_nan()));
    if values.len() < 8 {
        return None;
    }
    let median = super::median(values);
    for v in values.iter_mut() {
        *v = (*v - median).abs();
    }
    let sigma = 1.4826 * super::median(values);
    if sigma <= 0.0 {
        return None;
    }
    let dev = |i: usize| mean.get(i).copied().filter(|v| !v.is_nan()).map(|v| (v - median).abs() / sigma);
    // A local peak of the deviation within ±2 bins, at least BAND_LIKE_MIN_Z.
    let peak = |i: usize| {
        let z = dev(i)?;
        let lower = i.saturating_sub(2);
        (z >= BAND_LIKE_MIN_Z && (lower..=i + 2).all(|k| k == i || dev(k).map_or(true, |o| o <= z))).then_some(z)
    };
    let mut best: Option<(f64, usize, usize)> = None;
    for i in 0..mean.len() {
        let Some(za) = peak(i) else { continue };
        for j in i + widths.0..=(i + widths.1).min(mean.len().saturating_sub(1)) {
            let Some(zb) = peak(j) else { continue };
            let sc = za + zb;
            if best.map_or(true, |(s, _, _)| sc > s) {
                best = Some((sc, i, j));
            }
        }
    }
    // A bin holds the lines from its ρ to ρ + 1: the edge at its middle.
    let line = |b: usize| Line { theta, rho: b as f64 - diag + 0.5 };
    best.map(|(sc, i, j)| (sc, Band::from_edges(line(i), line(j))))
}

/// Buffers of [`band_like`], reused.
#[derive(Default)]
pub struct LikeScratch {
    profile: Vec<(f64, u32)>,
    mean: Vec<f64>,
    values: Vec<f64>,
}

/// How far the other image's axis may turn from the located one in [`band_like`] (degrees),
/// searched in steps of [`BAND_LIKE_TILT_STEP_DEG`]: the two axes agree within a degree on the
/// rigs measured (depth varying along the line turns them).
pub const BAND_LIKE_TILT_DEG: f64 = 1.0;
/// Step of that search (degrees): over a 1280 px line a quarter degree moves the ends by 2.8 px.
pub const BAND_LIKE_TILT_STEP_DEG: f64 = 0.25;
/// Relative difference of the two images' band widths [`band_like`] allows: one range, a
/// baseline a small fraction of it.
pub const BAND_LIKE_WIDTH: f64 = 0.1;
/// Robust standard deviations a silhouette's summed gradient must stand out by in [`band_like`].
pub const BAND_LIKE_MIN_Z: f64 = 5.0;

/// Largest angle between the two lines of a candidate pair (degrees).
const PAIR_PARALLEL_DEG: f64 = 1.5;

/// Directions whose widest passing pair is remembered (see [`Locator::locate`]).
const MAX_DIRECTIONS: usize = 8;

/// Whether two axis angles (rad) are one direction: within [`PAIR_PARALLEL_DEG`], θ and θ + π
/// being one line.
fn same_direction(a: f64, b: f64) -> bool {
    angle_between(a, b) < PAIR_PARALLEL_DEG.to_radians()
}

/// Angle between two line normals θ (rad), 0..=π/2: θ and θ + π are one line.
pub fn angle_between(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::PI);
    d.min(std::f64::consts::PI - d)
}

/// Every pair of candidate lines within 1.5° of parallel and 3 px to `max_gap` apart, as a band.
fn pairs(cand: &[Line], max_gap: f64) -> impl Iterator<Item = Band> + '_ {
    cand.iter().enumerate().flat_map(move |(i, a)| {
        cand.iter().skip(i + 1).filter_map(move |b| {
            let (b_theta, b_rho) = align(a, b);
            let gap = (b_rho - a.rho).abs();
            ((b_theta - a.theta).abs() < PAIR_PARALLEL_DEG.to_radians() && gap > 3.0 && gap < max_gap).then(|| Band::from_edges(*a, Line { theta: b_theta, rho: b_rho }))
        })
    })
}

/// Same-sign step support: at stations along the band, the step just across each edge (inside
/// minus outside, ±3 px at most), counted where both edges step with the majority's sign, times
/// the squared fraction of stations that agree.
fn step_support(img: &Gray, band: &Band) -> f64 {
    let (tx, ty) = band.axis.direction();
    let (nx, ny) = band.axis.normal();
    let (x0, y0) = (band.axis.rho * nx, band.axis.rho * ny);
    let diag = ((img.width.pow(2) + img.height.pow(2)) as f64).sqrt();
    let margin = (band.half_width_px * 0.25).clamp(1.5, 3.0);
    let (mut pos, mut neg, mut total, mut sum_pos, mut sum_neg) = (0usize, 0usize, 0usize, 0.0, 0.0);
    let mut s = -diag;
    while s < diag {
        let (cx, cy) = (x0 + s * tx, y0 + s * ty);
        s += diag / 48.0;
        let at = |line: &Line, off: f64| {
            let d = line.distance(cx, cy);
            img.sample(cx - (d - off) * nx, cy - (d - off) * ny)
        };
        let (Some(ia), Some(oa), Some(ib), Some(ob)) = (at(&band.edge_a, margin), at(&band.edge_a, -margin), at(&band.edge_b, -margin), at(&band.edge_b, margin)) else { continue };
        total += 1;
        let (ca, cb) = (ia - oa, ib - ob);
        if ca > 4.0 && cb > 4.0 {
            pos += 1;
            sum_pos += ca.min(cb);
        } else if ca < -4.0 && cb < -4.0 {
            neg += 1;
            sum_neg += (-ca).min(-cb);
        }
    }
    if total < 8 {
        return 0.0;
    }
    let (agree, sum) = if pos >= neg { (pos, sum_pos) } else { (neg, sum_neg) };
    let frac = agree as f64 / total as f64;
    if frac < 0.6 {
        return 0.0;
    }
    frac * frac * sum / agree.max(1) as f64
}

/// Fraction of its stations at which a band's two edges must both step.
const MIN_STEP_FRACTION: f64 = 0.5;

/// Samples across the band in one station's profile.
const PROFILE_SAMPLES: usize = 11;

/// Buffers of [`support`]: the stations that count, their profiles and the median scratch.
#[derive(Default)]
struct Support {
    stations: Vec<(f64, f64, f64, f64)>,
    profiles: Vec<[f64; PROFILE_SAMPLES]>,
    col: Vec<f64>,
    cs: Vec<f64>,
}

/// (median correlation of each station's cross-band profile with the median profile, fraction of
/// stations where both edges step by more than 4 grey levels within ±2 px). A band that steps at
/// fewer than half its stations fails whatever its profiles, so they are not sampled then.
fn support(img: &Gray, band: &Band, buf: &mut Support) -> (f64, f64) {
    const N: usize = PROFILE_SAMPLES;
    let (tx, ty) = band.axis.direction();
    let (nx, ny) = band.axis.normal();
    let (x0, y0) = (band.axis.rho * nx, band.axis.rho * ny);
    let diag = ((img.width.pow(2) + img.height.pow(2)) as f64).sqrt();
    let stations = &mut buf.stations;
    stations.clear();
    let mut steps = 0usize;
    let mut s = -diag;
    while s < diag {
        let (cx, cy) = (x0 + s * tx, y0 + s * ty);
        s += diag / 64.0;
        // Offsets of the two edges from the station along the normal.
        let (oa, ob) = (-band.edge_a.distance(cx, cy), -band.edge_b.distance(cx, cy));
        let at = |o: f64| img.sample(cx + o * nx, cy + o * ny);
        let step = |o: f64, dir: f64| -> Option<f64> { Some((at(o + dir * 2.0)? - at(o - dir * 2.0)?).abs()) };
        // The step samples span the profile's, and the image is convex: the profile is inside.
        if let (Some(sa), Some(sb)) = (step(oa, 1.0), step(ob, -1.0)) {
            if sa > 4.0 && sb > 4.0 {
                steps += 1;
            }
            stations.push((cx, cy, oa, ob));
        }
    }
    let total = stations.len();
    if total < 8 {
        return (0.0, 0.0);
    }
    let step_fraction = steps as f64 / total as f64;
    if step_fraction < MIN_STEP_FRACTION {
        return (0.0, step_fraction);
    }
    let profiles = &mut buf.profiles;
    profiles.clear();
    for &(cx, cy, oa, ob) in stations.iter() {
        let mut prof = [0.0; N];
        for (k, p) in prof.iter_mut().enumerate() {
            let o = oa + (ob - oa) * (k as f64 + 0.5) / N as f64;
            *p = img.sample(cx + o * nx, cy + o * ny).unwrap_or(0.0);
        }
        profiles.push(prof);
    }
    let mut median = [0.0; N];
    let col = &mut buf.col;
    for (k, m) in median.iter_mut().enumerate() {
        col.clear();
        col.extend(profiles.iter().map(|p| p[k]));
        let mid = col.len() / 2;
        *m = *col.select_nth_unstable_by(mid, f64::total_cmp).1;
    }
    let corr = |p: &[f64; N]| {
        let (ma, mb) = (p.iter().sum::<f64>() / N as f64, median.iter().sum::<f64>() / N as f64);
        let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
        for k in 0..N {
            let (x, y) = (p[k] - ma, median[k] - mb);
            sab += x * y;
            saa += x * x;
            sbb += y * y;
        }
        if saa < 1e-9 || sbb < 1e-9 { 0.0 } else { sab / (saa * sbb).sqrt() }
    };
    let cs = &mut buf.cs;
    cs.clear();
    cs.extend(profiles.iter().map(corr));
    let mid = cs.len() / 2;
    (*cs.select_nth_unstable_by(mid, f64::total_cmp).1, step_fraction)
}

/// Expresses `b` with the same normal orientation as `a` (θ and θ+π describe one line).
fn align(a: &Line, b: &Line) -> (f64, f64) {
    let d = b.theta - a.theta;
    if d > std::f64::consts::FRAC_PI_2 {
        (b.theta - std::f64::consts::PI, -b.rho)
    } else if d < -std::f64::consts::FRAC_PI_2 {
        (b.theta + std::f64::consts::PI, -b.rho)
    } else {
        (b.theta, b.rho)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, CV_8UC1};

    /// 640×480 with pixel noise of σ 6 and, when `contrast` is not 0, a band 20 px wide at rows
    /// 250–270 tilted by 2°, `contrast` levels darker than the background.
    fn faint(contrast: f64) -> Mat {
        opencv::core::set_rng_seed(7).unwrap();
        let mut img = Mat::new_rows_cols_with_default(480, 640, CV_8UC1, Scalar::all(120.0)).unwrap();
        let tan = 2f64.to_radians().tan();
        let pts: Vec<opencv::core::Point> = [(0.0, 250.0), (639.0, 250.0 + 639.0 * tan), (639.0, 270.0 + 639.0 * tan), (0.0, 270.0)].iter().map(|&(x, y): &(f64, f64)| opencv::core::Point::new(x.round() as i32, y.round() as i32)).collect();
        if contrast != 0.0 {
            let poly = opencv::core::Vector::<opencv::core::Vector<opencv::core::Point>>::from_iter([opencv::core::Vector::from_iter(pts)]);
            opencv::imgproc::fill_poly(&mut img, &poly, Scalar::all(120.0 - contrast), opencv::imgproc::LINE_8, 0, opencv::core::Point::new(0, 0)).unwrap();
        }
        let mut noise = Mat::new_rows_cols_with_default(480, 640, opencv::core::CV_16SC1, Scalar::all(0.0)).unwrap();
        opencv::core::randn(&mut noise, &Scalar::all(0.0), &Scalar::all(6.0)).unwrap();
        let mut out = Mat::default();
        opencv::core::add(&img, &noise, &mut out, &opencv::core::no_array(), CV_8UC1).unwrap();
        out
    }

    #[test]
    fn a_band_too_faint_for_the_locator_is_found_like_the_other_images_band() {
        let img = faint(5.0);
        let mut bands = Hypotheses::new();
        assert!(matches!(Locator::default().locate(&img, 640, &mut bands), Err(MeasureError::ConductorNotFound)), "{bands:?}");
        // The other camera's band: the same direction and width, 30 px lower in its image.
        let theta = std::f64::consts::FRAC_PI_2 + 2f64.to_radians();
        let line = |y0: f64| Line { theta, rho: y0 * theta.sin() };
        let like = Band::from_edges(line(280.0), line(300.0));
        let found = band_like(&Gray::of(&img).unwrap(), &like, &mut LikeScratch::default()).expect("found");
        // Rows at x = 0 of the found edges: 250 and 270 (the polygon's pixel edges ±0.5).
        let row = |l: &Line| l.rho / l.theta.sin();
        let (a, b) = (row(&found.edge_a), row(&found.edge_b));
        assert!((a - 250.0).abs() <= 1.5 && (b - 270.0).abs() <= 1.5, "{a:.1} .. {b:.1}");
        // Noise alone gives nothing.
        assert_eq!(band_like(&Gray::of(&faint(0.0)).unwrap(), &like, &mut LikeScratch::default()), None);
    }
}
