//! Silhouette edges with subpixel precision at stations along the conductor axis.
//!
//! At each station the intensity profile across the band is sampled (averaged over a few pixels
//! along the axis); each edge is first found as the gradient maximum, then placed where the profile
//! crosses the local mid-level between straight-line fits of the inside and outside levels. On a
//! box-filtered (supersampled or blurred) step that crossing is the true edge even when shading
//! varies inside, which a gradient peak is not.

use super::locate::{Band, Gray, Line};
use super::MeasureError;

/// Settings of the edge search (px unless named otherwise).
#[derive(Debug, Clone, Copy)]
pub struct EdgeParams {
    /// Distance between stations along the axis (px).
    pub station_step_px: f64,
    /// How far each edge may lie from the located band's edge (px).
    pub search_px: f64,
    /// Smallest inside–outside contrast accepted (grey levels).
    pub min_contrast: f64,
    /// Half-length of the averaging along the axis (samples at ±1..this px).
    pub along_half_px: i32,
}

impl Default for EdgeParams {
    fn default() -> Self {
        EdgeParams { station_step_px: 6.0, search_px: 5.0, min_contrast: 8.0, along_half_px: 2 }
    }
}

/// One silhouette edge: its subpixel points and the straight line fitted through them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EdgeFit {
    /// The fitted line.
    pub line: Line,
    /// The accepted subpixel edge points (px).
    pub points: Vec<(f64, f64)>,
    /// RMS distance of the points from the line (px).
    pub rms_px: f64,
    /// Systematic uncertainty of the line's position (px): where the ice inside is textured
    /// about as strongly as it contrasts with the background, stations are found only where
    /// the texture happens to help, which shifts the line; half the median texture-to-contrast
    /// ratio over the stations bounds that shift (checked against exact scenes in the tests).
    pub systematic_px: f64,
}

/// Both silhouettes of the conductor in one image.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Silhouette {
    /// The edge on the negative side of the axis normal.
    pub a: EdgeFit,
    /// The edge on the positive side.
    pub b: EdgeFit,
    /// Stations where both edges were found.
    pub stations: usize,
}

/// Buffers of [`find_edges`], reused from one band to the next.
#[derive(Default)]
pub struct EdgeScratch {
    profile: Vec<f64>,
    ra: Vec<f64>,
    rb: Vec<f64>,
    second: Silhouette,
}

/// Finds both silhouette edges along the band into `out`: a first pass around the located lines,
/// then a second, narrower pass around the lines fitted to the first (the located lines may be a
/// pixel or two off and not quite parallel to the true edges, which matters at the ends of the
/// frame). On an error `out` holds nothing of use.
pub fn find_edges(img: &Gray, band: &Band, p: &EdgeParams, scratch: &mut EdgeScratch, out: &mut Silhouette) -> Result<(), MeasureError> {
    let EdgeScratch { profile, ra, rb, second } = scratch;
    find_edges_once(img, band, p, profile, (ra, rb), out)?;
    let refined = Band::from_edges(out.a.line, out.b.line.aligned_to(&out.a.line));
    if find_edges_once(img, &refined, &EdgeParams { search_px: 2.0, ..*p }, profile, (ra, rb), second).is_ok() {
        std::mem::swap(out, second);
    }
    Ok(())
}

/// One pass of [`find_edges`]; `profile` and `ratios` (each edge's texture-to-contrast ratios)
/// are scratch space.
fn find_edges_once(img: &Gray, band: &Band, p: &EdgeParams, profile: &mut Vec<f64>, ratios: (&mut Vec<f64>, &mut Vec<f64>), out: &mut Silhouette) -> Result<(), MeasureError> {
    let (nx, ny) = band.axis.normal();
    let (tx, ty) = band.axis.direction();
    let (x0, y0) = (band.axis.rho * nx, band.axis.rho * ny);
    let h = band.half_width_px;
    let reach = h * 1.6 + p.search_px + 7.0;
    let diag = ((img.width * img.width + img.height * img.height) as f64).sqrt();
    let (pa, pb) = (&mut out.a.points, &mut out.b.points);
    let (ra, rb) = ratios;
    pa.clear();
    pb.clear();
    ra.clear();
    rb.clear();
    let mut stations = 0;
    let mut s = -diag;
    while s < diag {
        let (cx, cy) = (x0 + s * tx, y0 + s * ty);
        s += p.station_step_px;
        // The profile across the band at whole-pixel offsets −reach + k, averaged along the axis.
        // A station counts only where the whole profile (at 0.5 px steps across) lies inside the
        // image: the image is convex, so the corners of that parallelogram decide.
        let n = (2.0 * reach / 0.5) as usize + 1;
        let far = -reach + 0.5 * (n - 1) as f64;
        let a = p.along_half_px as f64;
        let corner = |k: f64, o: f64| img.sample(cx + k * tx + o * nx, cy + k * ty + o * ny).is_some();
        if !(corner(-a, -reach) && corner(a, -reach) && corner(-a, far) && corner(a, far)) {
            continue;
        }
        // Expected offsets of the two edges at this station (they need not be parallel); only
        // the pixels an edge search can read (see `edge_in_profile`) are sampled.
        let ha = band.edge_a.distance(cx, cy);
        let hb = band.edge_b.distance(cx, cy);
        profile.clear();
        profile.resize(n.div_ceil(2), 0.0);
        for expect in [-ha, -hb] {
            let k_of = |o: f64| (o + reach).round() as isize;
            let lo = (k_of(expect - p.search_px) - PROFILE_MARGIN).max(0) as usize;
            let hi = ((k_of(expect + p.search_px) + PROFILE_MARGIN).max(-1) as usize + 1).min(profile.len());
            for (k, v) in profile.iter_mut().enumerate().take(hi).skip(lo) {
                let o = -reach + k as f64;
                let mut acc = 0.0;
                for j in -p.along_half_px..=p.along_half_px {
                    acc += img.sample(cx + j as f64 * tx + o * nx, cy + j as f64 * ty + o * ny).unwrap_or(0.0);
                }
                *v = acc / (2 * p.along_half_px + 1) as f64;
            }
        }
        let ea = edge_in_profile(profile, reach, -ha, p, -1.0);
        let eb = edge_in_profile(profile, reach, -hb, p, 1.0);
        if let (Some((oa, qa)), Some((ob, qb))) = (ea, eb) {
            pa.push((cx + oa * nx, cy + oa * ny));
            pb.push((cx + ob * nx, cy + ob * ny));
            ra.push(qa);
            rb.push(qb);
            stations += 1;
        }
    }
    if stations < 3 {
        return Err(MeasureError::EdgesNotFound { stations });
    }
    for (e, r) in [(&mut out.a, ra), (&mut out.b, rb)] {
        let (line, rms) = fit_line(&mut e.points).ok_or(MeasureError::EdgesNotFound { stations })?;
        *e = EdgeFit { line, points: std::mem::take(&mut e.points), rms_px: rms, systematic_px: 0.5 * median(r) };
    }
    out.stations = stations;
    Ok(())
}

/// Pixels beyond its search range that [`edge_in_profile`] may read (at most 6: the inside spread).
const PROFILE_MARGIN: isize = 7;

/// Offset (px along the normal) of the edge near `expect`; `outward` is −1 when the outside
/// lies at smaller offsets, +1 when at larger ones.
///
/// The edge is the parabola vertex through the central-difference gradient at whole-pixel
/// steps: for a box-filtered step (a pixel integrates what it sees) the vertex is exactly the
/// edge whatever the two levels are, so bright ice against a bright sky is not biased towards
/// either side, as a mid-level crossing would be when texture moves the inside level.
/// Returns the offset and the ratio of the inside texture's spread to the edge contrast.
fn edge_in_profile(prof: &[f64], reach: f64, expect: f64, p: &EdgeParams, outward: f64) -> Option<(f64, f64)> {
    // Only pixels within PROFILE_MARGIN of the search range hold samples (see find_edges_once).
    let px = |k: isize| -> Option<f64> { (k >= 0 && (k as usize) < prof.len()).then(|| prof[k as usize]) };
    let offset = |k: f64| -reach + k;
    let k_of = |o: f64| (o + reach).round() as isize;
    let grad = |k: isize| -> Option<f64> { Some(0.5 * (px(k + 1)? - px(k - 1)?)) };
    let (lo, hi) = (k_of(expect - p.search_px), k_of(expect + p.search_px));
    let mut best: Option<(f64, isize)> = None;
    for k in lo..=hi {
        let Some(g) = grad(k) else { continue };
        if best.map_or(true, |b| g.abs() > b.0.abs()) {
            best = Some((g, k));
        }
    }
    let (g0, k) = best?;
    // Contrast across the edge: the outside and inside levels 2–4 px away.
    let level = |dir: f64| -> Option<f64> { Some((px(k + (2.0 * dir) as isize)? + px(k + (3.0 * dir) as isize)? + px(k + (4.0 * dir) as isize)?) / 3.0) };
    let (out, inn) = (level(outward)?, level(-outward)?);
    if (inn - out).abs() < p.min_contrast {
        return None;
    }
    let mut found = [0.0; 5];
    let mut n = 0;
    for v in (2..=6).filter_map(|d| px(k - outward as isize * d)) {
        found[n] = v;
        n += 1;
    }
    let inside = &found[..n];
    let mean = inside.iter().sum::<f64>() / inside.len().max(1) as f64;
    let spread = (inside.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / inside.len().max(1) as f64).sqrt();
    let (gm, gp) = (grad(k - 1)?.abs(), grad(k + 1)?.abs());
    let g = g0.abs();
    if gm > g || gp > g {
        return None;
    }
    let den = gm - 2.0 * g + gp;
    let off = if den.abs() > 1e-12 { 0.5 * (gm - gp) / den } else { 0.0 };
    Some((offset(k as f64 + off.clamp(-0.5, 0.5)), spread / (inn - out).abs()))
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Total-least-squares line through points, with two rounds of 3σ rejection: (line, RMS
/// distance of the points kept, px). The points kept are left in `pts`.
pub fn fit_line(pts: &mut Vec<(f64, f64)>) -> Option<(Line, f64)> {
    let mut line = None;
    for _ in 0..3 {
        if pts.len() < 3 {
            return None;
        }
        let n = pts.len() as f64;
        let (mx, my) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
        let (mx, my) = (mx / n, my / n);
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for &(x, y) in pts.iter() {
            sxx += (x - mx) * (x - mx);
            sxy += (x - mx) * (y - my);
            syy += (y - my) * (y - my);
        }
        // The normal is the eigenvector of the smaller eigenvalue of the scatter matrix.
        let theta_dir = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let theta = theta_dir + std::f64::consts::FRAC_PI_2;
        let l = Line { theta, rho: theta.cos() * mx + theta.sin() * my };
        let rms = (pts.iter().map(|p| l.distance(p.0, p.1).powi(2)).sum::<f64>() / n).sqrt();
        let limit = (3.0 * rms).max(0.3);
        let before = pts.len();
        pts.retain(|p| l.distance(p.0, p.1).abs() <= limit);
        line = Some((l, rms));
        if pts.len() == before {
            break;
        }
    }
    let (l, _) = line?;
    let n = pts.len().max(1) as f64;
    let rms = (pts.iter().map(|p| l.distance(p.0, p.1).powi(2)).sum::<f64>() / n).sqrt();
    Some((l, rms))
}
