//! Silhouette edges with subpixel precision at stations along the conductor axis.
//!
//! At each station the intensity profile across the band is sampled (averaged over a few pixels
//! along the axis); each edge is the gradient maximum near the expected edge, placed at the vertex
//! of the parabola through the gradient. The silhouette is where the object ends, so when a step
//! seen along the whole line lies outside the strongest one (a lit rim in fog, with the shading
//! drop inside it the stronger step), the outer step is the edge (see [`outer_step`]).

use super::locate::{Band, Gray, Line};
use super::MeasureError;
use super::median;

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

impl EdgeFit {
    /// Becomes a copy of `o`, reusing this one's point list (no allocation once it is large
    /// enough; a derived `clone_from` would allocate anew).
    pub fn copy_from(&mut self, o: &EdgeFit) {
        self.line = o.line;
        self.points.clone_from(&o.points);
        self.rms_px = o.rms_px;
        self.systematic_px = o.systematic_px;
    }
}

impl Silhouette {
    /// Becomes a copy of `o`, reusing this one's lists.
    pub fn copy_from(&mut self, o: &Silhouette) {
        self.a.copy_from(&o.a);
        self.b.copy_from(&o.b);
        self.stations = o.stations;
    }
}

/// Buffers of [`find_edges`], reused from one band to the next.
#[derive(Default)]
pub struct EdgeScratch {
    profile: Vec<f64>,
    ra: Vec<f64>,
    rb: Vec<f64>,
    second: Silhouette,
    outer: OuterScratch,
}

/// Buffers of [`outer_step`]: each station's steps, its gradients across the edge, and the
/// gradient magnitudes beyond the edge of all stations.
#[derive(Default)]
struct OuterScratch {
    steps: Vec<StationSteps>,
    grads: Vec<(f64, [f64; OUTER_SAMPLES])>,
    mags: Vec<f64>,
}

/// How an edge is chosen among the gradient extrema of a station's search range.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Pick {
    /// The largest gradient.
    Strongest,
    /// The outermost gradient extremum of at least this magnitude (within [`OUTER_SEARCH_PX`]):
    /// used where [`outer_step`] found a step all along the line outside the strongest one, with
    /// the significance it found it at.
    Outermost(f64),
}

/// Finds both silhouette edges along the band into `out`: a first pass around the located lines,
/// then a second, narrower pass around the lines fitted to the first (the located lines may be a
/// pixel or two off and not quite parallel to the true edges, which matters at the ends of the
/// frame). A fitted line with a step seen along the whole line outside it (see [`outer_step`]) is
/// moved out to that step before the second pass, which then takes each station's outermost
/// significant step there. On an error `out` holds nothing of use.
pub fn find_edges(img: &Gray, band: &Band, p: &EdgeParams, scratch: &mut EdgeScratch, out: &mut Silhouette) -> Result<(), MeasureError> {
    let EdgeScratch { profile, ra, rb, second, outer } = scratch;
    find_edges_once(img, band, p, [Pick::Strongest; 2], profile, (ra, rb), out)?;
    let mut refined = Band::from_edges(out.a.line, out.b.line.aligned_to(&out.a.line));
    let mut picks = [Pick::Strongest; 2];
    let shift_a = outer_step(img, &refined, &refined.edge_a, -1.0, p, outer);
    let shift_b = outer_step(img, &refined, &refined.edge_b, 1.0, p, outer);
    if shift_a.is_some() || shift_b.is_some() {
        let (mut a, mut b) = (refined.edge_a, refined.edge_b);
        if let Some((l, g_min)) = shift_a {
            a = l;
            picks[0] = Pick::Outermost(g_min);
        }
        if let Some((l, g_min)) = shift_b {
            b = l;
            picks[1] = Pick::Outermost(g_min);
        }
        refined = Band::from_edges(a, b);
    }
    if find_edges_once(img, &refined, &EdgeParams { search_px: 2.0, ..*p }, picks, profile, (ra, rb), second).is_ok() {
        std::mem::swap(out, second);
    }
    Ok(())
}

/// Fraction of the stations at which a step must be seen for it to be a line along the
/// conductor: a silhouette is seen all along (in a majority of stations even where the ice is about
/// as bright as the background), a texture step of the background only here and there.
pub const MIN_LINE_SUPPORT: f64 = 0.5;

/// Least distance (px) of an outer step from the strongest edge for it to be a step of its own:
/// the central-difference gradient of a single box-filtered step spans ±1 px around it.
pub const MIN_OUTER_SEPARATION_PX: f64 = 2.0;

/// Half-width (px) of the second pass's search around a line moved out by [`outer_step`]: the
/// line is known to a fraction of a pixel, and the stronger step lies at least
/// [`MIN_OUTER_SEPARATION_PX`] inside it.
pub const OUTER_SEARCH_PX: f64 = 1.0;

/// Samples across the edge [`outer_step`] reads per station, 1 px apart, the first
/// `OUTER_INSIDE` px inside the strongest line: steps are found from 1 px inside it to
/// `OUTER_SAMPLES − OUTER_INSIDE − 3` px outside. As many as a station's mask holds (see
/// [`OUTER_DISTANCES`]): where a shading boundary is taken for a silhouette, the true one lies
/// as far outside it as the unlit part is wide, which no fixed fraction of the band bounds.
const OUTER_SAMPLES: usize = 54;
/// Distances of the candidate outer lines from the strongest (0.5 px apart, from 0): up to 1 px
/// short of the farthest step found (at most 127: one bit each in a station's mask; 95 here).
const OUTER_DISTANCES: usize = 2 * (OUTER_SAMPLES - OUTER_INSIDE - 4) + 1;
/// Tilts of the candidate lines, 0.5 px apart: their distance from the strongest line changes by
/// up to ±12 px between the middle and either end of the stations (±3 px until 2026-12-20). The
/// strongest line, fitted to stations that took sometimes the outer and sometimes the inner
/// step, need not be parallel to either; and the two silhouettes of a line receding in depth
/// converge, while a shading boundary inside need follow neither (a lab line at 30° yaw: the
/// top limb at 1.5° to the boundary the band was located on, 17 px apart at the frame's ends).
const OUTER_TILTS: usize = 49;
/// See [`OUTER_SAMPLES`].
const OUTER_INSIDE: usize = 3;
/// Most steps [`outer_step`] keeps per station.
const MAX_STEPS: usize = 20;

/// One station's steps for [`outer_step`]: its position along the axis (px) and the subpixel
/// distances outward of the strongest line of its significant gradient maxima.
pub(super) type StationSteps = (f64, heapless::Vec<f64, MAX_STEPS>);

/// The line outside `edge` (aligned to the band's normal) along which a majority of the band's
/// stations ([`MIN_LINE_SUPPORT`]) see a step within ±1 px, the outermost such line, when it lies
/// at least [`MIN_OUTER_SEPARATION_PX`] outside `edge` in the middle of the stations; `None` when
/// the strongest line is the outermost. `outward` is −1 when the outside of `edge` lies at smaller
/// offsets along the band's normal, +1 when at larger; `s` is scratch space. With the line comes
/// the gradient a step had to reach to count, for the second pass to take the same steps.
///
/// A step is a local maximum of the gradient's magnitude, of either sign (a lit rim or a shaded
/// limb may be brighter or darker than the background, and the sign may change along the line),
/// at least three standard deviations of the gradients beyond the edge (from their median
/// magnitude) and never less than that of a sharp 2-level step; at most the gradient of a
/// box-filtered step of `p.min_contrast` (half of it), the fixed level used until 2026-12-20,
/// which missed the weak limb of ice shaded nearly to a quiet background's own grey
/// (randomized seed 564: 6.5 mm low, `ok`). A background texture has steps outside the silhouette
/// too, but not on one line at more stations than a silhouette (see the body). The search reaches
/// `(OUTER_DISTANCES − 1) / 2` = 47 px out: a shading boundary may lie well inside the conductor
/// (in generated fog, 9 px inside the lit limb of a 19 px wide conductor, with the located line on
/// it; on a 44 px conductor of grey ice before a sky of the same grey, 16 px inside the shaded
/// limb), and only the outside is searched. The reach was 13 px until the second case
/// (randomized seed 386) measured 57.1 mm `ok` on 82.3 mm, 31 px until 2026-12-20 (seed 361,
/// 42 mm low: its limb lay beyond that).
fn outer_step(img: &Gray, band: &Band, edge: &Line, outward: f64, p: &EdgeParams, s: &mut OuterScratch) -> Option<(Line, f64)> {
    let OuterScratch { steps, grads, mags } = s;
    let (nx, ny) = band.axis.normal();
    let (tx, ty) = band.axis.direction();
    let (x0, y0) = (band.axis.rho * nx, band.axis.rho * ny);
    let diag = ((img.width * img.width + img.height * img.height) as f64).sqrt();
    grads.clear();
    let mut s = -diag;
    'station: while s < diag {
        let here = s;
        let (cx, cy) = (x0 + s * tx, y0 + s * ty);
        s += p.station_step_px;
        // Samples at whole pixels outward from the edge line, averaged along the axis.
        let expect = -edge.distance(cx, cy);
        let mut q = [0.0; OUTER_SAMPLES];
        for (j, v) in q.iter_mut().enumerate() {
            let o = expect + outward * (j as f64 - OUTER_INSIDE as f64);
            let mut acc = 0.0;
            for k in -p.along_half_px..=p.along_half_px {
                let Some(x) = img.sample(cx + k as f64 * tx + o * nx, cy + k as f64 * ty + o * ny) else { continue 'station };
                acc += x;
            }
            *v = acc / (2 * p.along_half_px + 1) as f64;
        }
        let mut g = [0.0; OUTER_SAMPLES];
        for j in 1..OUTER_SAMPLES - 1 {
            g[j] = (0.5 * (q[j + 1] - q[j - 1])).abs();
        }
        grads.push((here, g));
    }
    // A step must stand out from the gradients beyond the edge: 3σ of them (σ from their median
    // magnitude, 0.67σ for noise), never below a 2-level step (8-bit images) nor above
    // `min_contrast`'s (a quiet background shows a weak limb a fixed level would not).
    mags.clear();
    mags.extend(grads.iter().flat_map(|(_, g)| g[OUTER_INSIDE + 2..OUTER_SAMPLES - 2].iter().copied()));
    let g_min = if mags.is_empty() {
        0.5 * p.min_contrast
    } else {
        let k = mags.len() / 2;
        let median = *mags.select_nth_unstable_by(k, f64::total_cmp).1;
        (0.5 * p.min_contrast).min((3.0 / 0.6745 * median).max(1.0))
    };
    steps.clear();
    for (here, g) in grads.iter() {
        let mut found = heapless::Vec::new();
        for j in 2..OUTER_SAMPLES - 2 {
            if g[j] >= g_min && g[j] >= g[j - 1] && g[j] >= g[j + 1] {
                let den = g[j - 1] - 2.0 * g[j] + g[j + 1];
                let off = if den.abs() > 1e-12 { 0.5 * (g[j - 1] - g[j + 1]) / den } else { 0.0 };
                // Full only with more than MAX_STEPS maxima across the samples: the innermost are kept.
                let _ = found.push(j as f64 - OUTER_INSIDE as f64 + off.clamp(-0.5, 0.5));
            }
        }
        steps.push((*here, found));
    }
    let (first, last) = (steps.first()?.0, steps.last()?.0);
    let (mid, half) = (0.5 * (first + last), (0.5 * (last - first)).max(1.0));
    // Candidate lines: distance c = 0.5 b px outward in the middle of the stations, c ± m at the
    // ends. support[i][b]: stations with a step within ±1 px of the line (tilt i, distance b).
    let mut support = [[0usize; OUTER_DISTANCES]; OUTER_TILTS];
    for (i, row) in support.iter_mut().enumerate() {
        let m = 0.5 * (i as f64 - (OUTER_TILTS / 2) as f64);
        for (at, found) in steps.iter() {
            // The distances this station supports, one bit each (a station counts once).
            let mut seen = 0u128;
            for v in found {
                let w = v - m * (at - mid) / half;
                let lo = (2.0 * (w - 1.0)).ceil().max(0.0);
                let hi = (2.0 * (w + 1.0)).floor().min((OUTER_DISTANCES - 1) as f64);
                if hi >= lo {
                    seen |= ((1u128 << (hi as u32 + 1)) - 1) & !((1u128 << lo as u32) - 1);
                }
            }
            while seen != 0 {
                row[seen.trailing_zeros() as usize] += 1;
                seen &= seen - 1;
            }
        }
    }
    // An outer line must be seen by a majority of the stations, and by at least as many as the
    // strongest line itself: where that one is a single step seen all along it is the silhouette,
    // and only where the stations took sometimes one step and sometimes another is it not.
    let own = support[OUTER_TILTS / 2][0] as f64;
    let need = (MIN_LINE_SUPPORT * steps.len() as f64).max(own);
    let reach = (OUTER_DISTANCES - 1) as f64 * 0.5;
    let mut best: Option<(f64, f64, usize)> = None;
    // From outside in: the first distance a majority sees, then on to where that support peaks.
    let lowest = (2.0 * MIN_OUTER_SEPARATION_PX) as usize;
    for b in (lowest..OUTER_DISTANCES).rev() {
        let c = 0.5 * b as f64;
        for (i, row) in support.iter().enumerate() {
            let (m, n) = (0.5 * (i as f64 - (OUTER_TILTS / 2) as f64), row[b]);
            if n as f64 >= need && best.map_or(true, |b| n > b.2) && best.map_or(true, |b| b.0 - c <= 1.0) {
                best = Some((c, m, n));
            }
        }
        if best.is_some_and(|b| b.0 - c > 1.0) {
            break;
        }
    }
    let (c, m, _) = best?;
    if c >= reach {
        // Seen at the end of the range: a line further out cannot be ruled out.
        return None;
    }
    // The line through its two ends, in image coordinates.
    let end = |at: f64| {
        let (cx, cy) = (x0 + at * tx, y0 + at * ty);
        let o = -edge.distance(cx, cy) + outward * (c + m * (at - mid) / half);
        (cx + o * nx, cy + o * ny)
    };
    let ((xa, ya), (xb, yb)) = (end(first), end(last));
    let theta = (xb - xa).atan2(-(yb - ya));
    let line = Line { theta, rho: theta.cos() * xa + theta.sin() * ya };
    Some((line.aligned_to(edge), g_min))
}

/// One pass of [`find_edges`], choosing each edge (a, b) as `picks` says; `profile` and `ratios`
/// (each edge's texture-to-contrast ratios) are scratch space.
fn find_edges_once(img: &Gray, band: &Band, p: &EdgeParams, picks: [Pick; 2], profile: &mut Vec<f64>, ratios: (&mut Vec<f64>, &mut Vec<f64>), out: &mut Silhouette) -> Result<(), MeasureError> {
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
        let ea = edge_in_profile(profile, reach, -ha, p, -1.0, picks[0]);
        let eb = edge_in_profile(profile, reach, -hb, p, 1.0, picks[1]);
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
///
/// With [`Pick::Outermost`] the edge is the outermost gradient maximum within [`OUTER_SEARCH_PX`]
/// of `expect` whose magnitude is at least that of a box-filtered step of `p.min_contrast` (half
/// of it), and that step's contrast is twice its gradient: inside a lit rim the levels 2–4 px in
/// are already the shading's, not the step's.
fn edge_in_profile(prof: &[f64], reach: f64, expect: f64, p: &EdgeParams, outward: f64, pick: Pick) -> Option<(f64, f64)> {
    // Only pixels within PROFILE_MARGIN of the search range hold samples (see find_edges_once).
    let px = |k: isize| -> Option<f64> { (k >= 0 && (k as usize) < prof.len()).then(|| prof[k as usize]) };
    let offset = |k: f64| -reach + k;
    let k_of = |o: f64| (o + reach).round() as isize;
    let grad = |k: isize| -> Option<f64> { Some(0.5 * (px(k + 1)? - px(k - 1)?)) };
    let (g0, k) = match pick {
        Pick::Strongest => {
            let (lo, hi) = (k_of(expect - p.search_px), k_of(expect + p.search_px));
            let mut best: Option<(f64, isize)> = None;
            for k in lo..=hi {
                let Some(g) = grad(k) else { continue };
                if best.map_or(true, |b| g.abs() > b.0.abs()) {
                    best = Some((g, k));
                }
            }
            best?
        }
        Pick::Outermost(g_min) => {
            let (lo, hi) = (k_of(expect - OUTER_SEARCH_PX), k_of(expect + OUTER_SEARCH_PX));
            let significant = |k: isize| -> Option<(f64, isize)> {
                let g = grad(k)?;
                (g.abs() >= g_min && g.abs() >= grad(k - 1)?.abs() && g.abs() >= grad(k + 1)?.abs()).then_some((g, k))
            };
            if outward < 0.0 { (lo..=hi).find_map(significant)? } else { (lo..=hi).rev().find_map(significant)? }
        }
    };
    // Contrast across the edge: the outside and inside levels 2–4 px away.
    let level = |dir: f64| -> Option<f64> { Some((px(k + (2.0 * dir) as isize)? + px(k + (3.0 * dir) as isize)? + px(k + (4.0 * dir) as isize)?) / 3.0) };
    let (out, inn) = (level(outward)?, level(-outward)?);
    let (contrast, least) = match pick {
        Pick::Strongest => ((inn - out).abs(), p.min_contrast),
        Pick::Outermost(g_min) => (2.0 * g0.abs(), 2.0 * g_min),
    };
    if contrast < least {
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
    Some((offset(k as f64 + off.clamp(-0.5, 0.5)), spread / contrast))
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// A `w` × `h` image of `level(x, y)`, each pixel the mean over its square (10 × 10 samples),
    /// with up to `noise` grey levels of pixel noise either way.
    fn image(w: usize, h: usize, level: impl Fn(f64, f64) -> f64, noise: u64) -> Vec<u8> {
        let mut rng = crate::synth::Rng::new(1);
        (0..w * h)
            .map(|i| {
                let (c, r) = ((i % w) as f64, (i / w) as f64);
                let v = (0..100).map(|k| level(c - 0.5 + ((k % 10) as f64 + 0.5) / 10.0, r - 0.5 + ((k / 10) as f64 + 0.5) / 10.0)).sum::<f64>() / 100.0;
                (v + (rng.next_u64() % (2 * noise + 1)) as f64 - noise as f64).round() as u8
            })
            .collect()
    }

    /// The silhouettes found in a `w` wide image from a horizontal band between rows `a` and `b`.
    fn silhouette(data: &[u8], w: usize, a: f64, b: f64) -> Silhouette {
        let img = Gray { data, width: w, height: data.len() / w };
        let line = |rho: f64| Line { theta: FRAC_PI_2, rho };
        let mut out = Silhouette::default();
        find_edges(&img, &Band::from_edges(line(a), line(b)), &EdgeParams::default(), &mut EdgeScratch::default(), &mut out).expect("edges");
        out
    }

    /// The two silhouette lines of a horizontal conductor as rows, top first.
    fn rows(s: &Silhouette) -> (f64, f64) {
        (s.a.line.rho.min(s.b.line.rho), s.a.line.rho.max(s.b.line.rho))
    }

    /// A conductor from row 100 to row 144 on a background of 130: lit (150) down to a shading
    /// boundary at row 128, dark (80) below it. The located band runs from the top silhouette to
    /// the shading boundary, which is the stronger step, 16 px inside the bottom silhouette.
    #[test]
    fn a_shading_boundary_16_px_inside_the_limb_is_moved_out_to_the_silhouette() {
        let data = image(240, 240, |_, y| if !(100.0..144.0).contains(&y) { 130.0 } else if y < 128.0 { 150.0 } else { 80.0 }, 0);
        // Row r's centre is at r; the outline between rows 143 and 144 lies at 143.5.
        let (a, b) = rows(&silhouette(&data, 240, 99.5, 127.5));
        assert!((a - 99.5).abs() < 0.5, "top silhouette at {a:.2}");
        assert!((b - 143.5).abs() < 0.5, "bottom silhouette at {b:.2}, the shading boundary at 127.5");
    }

    /// A 60 px conductor (rows 100–159) on a background of 84 with ±1 level of pixel noise: lit
    /// (150) down to a shading boundary at row 120, dark (80) below it, so the bottom limb is a
    /// 4-level step 40 px outside the located band — half `min_contrast` (the fixed level of
    /// the outer search until 2026-12-20) and beyond the 31 px it reached then.
    #[test]
    fn a_weak_limb_on_a_quiet_background_40_px_outside_is_the_silhouette() {
        let data = image(240, 240, |_, y| if !(100.0..160.0).contains(&y) { 84.0 } else if y < 120.0 { 150.0 } else { 80.0 }, 1);
        // Pixel r spans r ± 0.5: the outline lies at 100 and 160, the shading boundary at 120.
        let (a, b) = rows(&silhouette(&data, 240, 100.0, 120.0));
        assert!((a - 100.0).abs() < 0.2, "top silhouette at {a:.2}");
        assert!((b - 160.0).abs() < 0.2, "bottom silhouette at {b:.2}, the shading boundary at 120");
    }

    /// A conductor whose top limb runs at 0.03 rad to the shading boundary inside it (perspective
    /// on a line receding at 30–40°: its two silhouettes converge): background 130, lit 150 from
    /// the limb y = 80 + 0.03 x down to the boundary at y = 110, dark 80 down to the bottom limb
    /// at y = 150, 480 px wide. From the band between the boundary and the bottom limb, the limb is
    /// 30 px out at one end and 15.6 px at the other: ±7.2 px about its middle, beyond the ±3 px
    /// of tilt the outer search covered until 2026-12-20.
    #[test]
    fn a_limb_at_an_angle_to_the_shading_boundary_is_found_along_its_length() {
        let data = image(480, 240, |x, y| if y < 80.0 + 0.03 * x || y >= 150.0 { 130.0 } else if y < 110.0 { 150.0 } else { 80.0 }, 0);
        let sil = silhouette(&data, 480, 110.0, 150.0);
        let top = if sil.a.line.rho < sil.b.line.rho { sil.a.line } else { sil.b.line };
        let (nx, ny) = top.normal();
        for x in [10.0, 240.0, 470.0] {
            let y = (top.rho - nx * x) / ny;
            assert!((y - (80.0 + 0.03 * x)).abs() < 0.3, "top silhouette at ({x}, {y:.2}), truly {:.2}", 80.0 + 0.03 * x);
        }
    }
}
