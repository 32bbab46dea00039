//! One locator hypothesis measured: silhouette edges, texture, tangent planes and the cylinder,
//! written into a reused slot.

use super::cylinder::{self, CylinderFit, FitFailure, FitScratch, TangentPlane};
use super::edges::{find_edges, EdgeFit, EdgeParams, EdgeScratch, Silhouette, MIN_OUTER_SEPARATION_PX};
use super::locate::{Band, Gray, Line, MAX_HYPOTHESES};
use super::run::{edge_floor_px, MeasureConfig};
use super::surface;
use super::texture::{conductor_extent, correlate, outside_agreement, RectMatch, TextureParams, TextureScratch, OUTSIDE_HALF};
use super::verify::{self, Checks, Failure, RangeAgreement, RangeParams, VerifyScratch};
use super::workspace::Timings;
use super::{Measurement, Reason};
use crate::stereo::Rectifier;
use nalgebra::{Matrix3x4, Point3, Vector3, Vector4};
use std::time::Instant;

/// One hypothesis about where the conductor is, measured; `fit` is `None` when it did not hold
/// up. The slot's lists are reused by the next measurement.
pub(super) struct Attempt {
    pub bands: (Band, Band),
    pub sil_l: Silhouette,
    pub sil_r: Silhouette,
    pub texture: Vec<RectMatch>,
    pub fit: Option<CylinderFit>,
    /// What the verification of `fit` found, and the first check it failed.
    pub checks: Checks,
    pub failure: Option<Failure>,
    pub stations: usize,
    /// Key-point matches inside the band on the fitted surface (joined the fit) and off it
    /// (left out; see [`super::surface`]).
    pub extra_verified: usize,
    /// See `extra_verified`.
    pub extra_rejected: usize,
    /// What [`trace`] left for [`fit`]: the edges and texture held up (with the band refined to
    /// the edges), or the measurement that says why not.
    pub traced: Result<Traced, Measurement>,
}

impl Default for Attempt {
    fn default() -> Self {
        Attempt { bands: Default::default(), sil_l: Default::default(), sil_r: Default::default(), texture: Vec::new(), fit: None, checks: Checks::default(), failure: None, stations: 0, extra_verified: 0, extra_rejected: 0, traced: Err(Measurement::default()) }
    }
}

/// A hypothesis whose edges and texture were found, waiting for its cylinder fit.
#[derive(Clone, Copy)]
pub(super) struct Traced {
    refined: Band,
    left_pair: bool,
}

/// Buffers shared by the hypotheses: edge, texture and fit scratch, the surface points, and each
/// located band's silhouettes (a band is paired with every band of the other image whose axis
/// agrees, and its edges are found once).
#[derive(Default)]
pub(super) struct Scratch {
    edges: EdgeScratch,
    traced_edges: [[(Silhouette, Option<bool>); MAX_HYPOTHESES]; 2],
    texture: TextureScratch,
    fit: FitScratch,
    points: Vec<Point3<f64>>,
    /// The in-band key-point matches of the fit being made, with their points.
    extra: Vec<([f64; 4], Point3<f64>)>,
    verify: VerifyScratch,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The tangent planes of one camera's silhouette, in the rectified left frame.
fn planes_of(s: &Silhouette, band: &Band, p: &Matrix3x4<f64>, centre: Point3<f64>, range_m: f64) -> [TangentPlane; 2] {
    let f = p[(0, 0)];
    // A pixel on the band's axis near the image centre gives the inward direction.
    let (nx, ny) = band.axis.normal();
    let (cx, cy) = (p[(0, 2)], p[(1, 2)]);
    let along = band.axis.distance(cx, cy);
    let (ax, ay) = (cx - along * nx, cy - along * ny);
    let inward = Vector3::new((ax - cx) / f, (ay - cy) / p[(1, 1)], 1.0);
    [&s.a, &s.b].map(|e| {
        let l = e.line.homogeneous();
        let pl = p.transpose() * Vector3::new(l[0], l[1], l[2]);
        let n = pl.xyz().norm().max(1e-12);
        // Weights use the random scatter only: inflating a weak edge lets the points' curvature
        // (biased by window foreshortening near the limbs) pull the radius; the systematic part
        // enters the reported uncertainty instead.
        let sigma_px = e.rms_px.max(0.02) / (e.points.len().max(1) as f64).sqrt();
        let floor_px = edge_floor_px(e);
        TangentPlane { plane: Vector4::new(pl.x, pl.y, pl.z, pl.w) / n, inward, sigma_m: sigma_px * range_m / f, floor_m: floor_px * range_m / f, centre }
    })
}

/// The tangent planes of the left and the right camera's silhouettes at `range_m`.
fn camera_planes(sil_l: &Silhouette, sil_r: &Silhouette, (band_l, band_r): &(Band, Band), rect: &Rectifier, range_m: f64) -> ([TangentPlane; 2], [TangentPlane; 2]) {
    (planes_of(sil_l, band_l, rect.p1(), Point3::origin(), range_m), planes_of(sil_r, band_r, rect.p2(), rect.right_centre_rectified(), range_m))
}

/// The tangent planes of the attempt's four silhouettes at `range_m` (left a, left b, right a,
/// right b), `None` for an edge seen at fewer than `min_stations` stations (it did not join the
/// fit).
pub(super) fn silhouette_planes(a: &Attempt, rect: &Rectifier, range_m: f64, min_stations: usize) -> [Option<TangentPlane>; 4] {
    let (l, r) = camera_planes(&a.sil_l, &a.sil_r, &a.bands, rect, range_m);
    let edges = [&a.sil_l.a, &a.sil_l.b, &a.sil_r.a, &a.sil_r.b];
    let planes = [l[0], l[1], r[0], r[1]];
    std::array::from_fn(|i| (edges[i].points.len() >= min_stations).then_some(planes[i]))
}

impl Scratch {
    /// Forgets the silhouettes of the last measurement's bands (their lists are kept).
    pub(super) fn new_bands(&mut self) {
        for side in &mut self.traced_edges {
            for (_, found) in side.iter_mut() {
                *found = None;
            }
        }
    }

    /// The silhouettes of band `index` of one image (`side` 0 left, 1 right) into `out`, found
    /// on first use; false when they were not found.
    fn edges_of(&mut self, side: usize, index: usize, img: &Gray, band: &Band, ep: &EdgeParams, out: &mut Silhouette) -> bool {
        let Some((sil, found)) = self.traced_edges.get_mut(side).and_then(|s| s.get_mut(index)) else {
            return find_edges(img, band, ep, &mut self.edges, out).is_ok();
        };
        let ok = *found.get_or_insert_with(|| find_edges(img, band, ep, &mut self.edges, sil).is_ok());
        if ok {
            out.copy_from(sil);
        }
        ok
    }
}

/// Edges and texture for one pair of located bands (`bands`, with their indices among their
/// image's hypotheses), into `a` (`a.traced`): everything but the cylinder, which [`fit`] adds
/// once the key-point matches are known.
#[allow(clippy::too_many_arguments)]
pub(super) fn trace(gl: &Gray, gr: &Gray, bands: ((usize, Band), (usize, Band)), rect: &Rectifier, cfg: &MeasureConfig, s: &mut Scratch, a: &mut Attempt, times: &mut Timings) {
    a.fit = None;
    a.failure = None;
    a.checks = Checks::default();
    a.bands = (bands.0 .1, bands.1 .1);
    a.traced = trace_inner(gl, gr, bands, rect, cfg, s, a, times, None);
}

#[allow(clippy::too_many_arguments)]
fn trace_inner(gl: &Gray, gr: &Gray, ((il, band_l), (ir, band_r)): ((usize, Band), (usize, Band)), rect: &Rectifier, cfg: &MeasureConfig, s: &mut Scratch, a: &mut Attempt, times: &mut Timings, widened: Option<f64>) -> Result<Traced, Measurement> {
    let t1 = Instant::now();
    let mut ep = EdgeParams { station_step_px: cfg.station_step_px, ..EdgeParams::default() };
    if let Some(search_px) = widened {
        ep.search_px = search_px;
    }
    let edges_failed = |stations: usize| Measurement { stations_used: stations as u32, ..Measurement::invalid(Reason::EdgesNotFound) };
    if !s.edges_of(0, il, gl, &band_l, &ep, &mut a.sil_l) || !s.edges_of(1, ir, gr, &band_r, &ep, &mut a.sil_r) {
        times.edges_ms += ms(t1);
        return Err(edges_failed(0));
    }
    let (sil_l, sil_r) = (&a.sil_l, &a.sil_r);
    // A silhouette seen at too few stations (the background matches the ice there) gives no
    // plane; one camera's two silhouettes and the points still fix the cylinder.
    let enough = |e: &EdgeFit| e.points.len() >= cfg.min_stations;
    let stations = sil_l.a.points.len().max(sil_r.a.points.len()).min(sil_l.b.points.len().max(sil_r.b.points.len()));
    let left_pair = enough(&sil_l.a) && enough(&sil_l.b);
    let right_pair = enough(&sil_r.a) && enough(&sil_r.b);
    times.edges_ms += ms(t1);
    if stations < cfg.min_stations || !(left_pair || right_pair) {
        return Err(edges_failed(stations));
    }
    let t2 = Instant::now();
    let (d_min, d_max) = rect.disparity_range_px(cfg.min_distance_m, cfg.max_distance_m);
    let refined = Band::from_edges(sil_l.a.line, sil_l.b.line.aligned_to(&sil_l.a.line));
    correlate(gl, gr, &refined, rect.is_vertical(), d_min, d_max, &TextureParams::default(), &mut s.texture, &mut a.texture);
    let outside = outside_agreement(gl, gr, &refined, rect.is_vertical(), &a.texture, &mut s.texture);
    times.texture_ms += ms(t2);
    a.stations = stations;
    tracing::debug!(band_l = ?band_l, outside = ?outside, texture = a.texture.len(), "traced");
    if outside.0 > MAX_OUTSIDE_AGREEMENT || outside.1 > MAX_OUTSIDE_AGREEMENT {
        // More conductor beyond a "silhouette": this band is only part of the conductor. Where
        // the windows beyond it say where the conductor's range ends, the band is widened to
        // there in both images (once) and traced again.
        let partial = Err(Measurement { stations_used: stations as u32, ..Measurement::invalid(Reason::EdgesNotFound) });
        if widened.is_some() {
            return partial;
        }
        let t3 = Instant::now();
        let max_px = 4.0 * refined.half_width_px;
        // Each widened edge is searched between MIN_OUTER_SEPARATION_PX outside the old one
        // (not the line it was) and a window beyond where the windows stopped agreeing.
        let (lo, mut hi) = (MIN_OUTER_SEPARATION_PX, MIN_OUTER_SEPARATION_PX);
        let partial_side = [outside.0, outside.1].map(|share| share > MAX_OUTSIDE_AGREEMENT);
        for side in (0..2).filter(|&side| partial_side[side]) {
            let Some(e) = conductor_extent(gl, gr, &refined, rect.is_vertical(), &a.texture, side, max_px, MAX_OUTSIDE_AGREEMENT, &mut s.texture) else {
                times.texture_ms += ms(t3);
                return partial;
            };
            hi = hi.max(e + OUTSIDE_HALF as f64 + 1.0);
        }
        times.texture_ms += ms(t3);
        let grow = partial_side.map(|p| if p { 0.5 * (lo + hi) } else { 0.0 });
        let wide_l = widen(&a.sil_l, &refined.edge_a, grow);
        let wide_r = widen(&a.sil_r, &refined.edge_a, grow);
        tracing::debug!(?grow, "band widened to the conductor's range");
        return trace_inner(gl, gr, ((usize::MAX, wide_l), (usize::MAX, wide_r)), rect, cfg, s, a, times, Some(0.5 * (hi - lo)));
    }
    Ok(Traced { refined, left_pair })
}

/// The band between a silhouette's two edges (aligned to `reference`, so that edge a lies on
/// the same side in both images), each moved outward by `grow` (px: a side, b side).
fn widen(sil: &Silhouette, reference: &Line, grow: [f64; 2]) -> Band {
    let band = Band::from_edges(sil.a.line.aligned_to(reference), sil.b.line.aligned_to(reference));
    let (a, b) = (band.edge_a, band.edge_b);
    Band::from_edges(Line { rho: a.rho - grow[0], ..a }, Line { rho: b.rho + grow[1], ..b })
}

/// The cylinder of a traced hypothesis from its tangent planes, its texture points and the
/// `extra` key-point matches inside its band; an invalid measurement when the hypothesis does not
/// hold up (then `a.fit` is `None`).
pub(super) fn fit(rect: &Rectifier, extra: &[[f64; 4]], cfg: &MeasureConfig, s: &mut Scratch, a: &mut Attempt, times: &mut Timings) -> Result<(), Measurement> {
    a.fit = None;
    a.failure = None;
    a.checks = Checks::default();
    (a.extra_verified, a.extra_rejected) = (0, 0);
    let Traced { refined, left_pair } = a.traced.clone()?;
    let (bands, stations) = (a.bands, a.stations);
    let enough = |e: &EdgeFit| e.points.len() >= cfg.min_stations;
    let (sil_l, sil_r) = (&a.sil_l, &a.sil_r);
    let t3 = Instant::now();
    let points = &mut s.points;
    points.clear();
    points.extend(a.texture.iter().filter_map(|(m, _)| rect.triangulate_rectified((m[0], m[1]), (m[2], m[3]))));
    let texture_points = points.len();
    s.extra.clear();
    for m in extra {
        if refined.axis.distance(m[0], m[1]).abs() < 0.8 * refined.half_width_px {
            if let Some(p) = rect.triangulate_rectified((m[0], m[1]), (m[2], m[3])) {
                s.extra.push((*m, p));
                points.push(p);
            }
        }
    }
    let fit_scratch = &mut s.fit;
    let mut solve = |points: &[Point3<f64>], range: f64| {
        let (l, r) = camera_planes(sil_l, sil_r, &bands, rect, range);
        let (first, second, second_edges) = if left_pair { (l, r, [&sil_r.a, &sil_r.b]) } else { (r, l, [&sil_l.a, &sil_l.b]) };
        // The first camera's two planes, then those of the second camera's edges seen enough.
        let mut planes = [first[0], first[1], first[0], first[1]];
        let mut n = 2;
        for (p, _) in second.iter().zip(second_edges).filter(|(_, e)| enough(e)) {
            planes[n] = *p;
            n += 1;
        }
        cylinder::fit(&planes[..n], points, cfg.min_points, fit_scratch)
    };
    let mut fit = solve(points, 1.0).and_then(|f| solve(points, f.axis_point.coords.norm()));
    // The key-point matches join only where they lie on the fitted surface; when some do not,
    // the cylinder is fitted again without them.
    if let Ok(f) = &fit {
        let f = *f;
        points.truncate(texture_points);
        for (m, p) in &s.extra {
            if surface::consistent(&f, rect, m) {
                a.extra_verified += 1;
                points.push(*p);
            } else {
                a.extra_rejected += 1;
            }
        }
        if a.extra_rejected > 0 {
            fit = solve(points, 1.0).and_then(|f| solve(points, f.axis_point.coords.norm()));
        }
    }
    times.fit_ms += ms(t3);
    match fit {
        Ok(fit) => {
            a.fit = Some(fit);
            Ok(())
        }
        Err(FitFailure::TooFewPoints) | Err(FitFailure::Degenerate) if points.len() < cfg.min_points => Err(Measurement { stations_used: stations as u32, matches_used: points.len() as u32, ..Measurement::invalid(Reason::TooFewMatches) }),
        Err(_) => Err(Measurement { stations_used: stations as u32, ..Measurement::invalid(Reason::EdgesNotFound) }),
    }
}

/// Verifies a fitted hypothesis against both images (see [`verify`]): sets `a.checks` and
/// `a.failure`. A hypothesis without a fit is left alone.
pub(super) fn check(gl: &Gray, gr: &Gray, rect: &Rectifier, cfg: &MeasureConfig, s: &mut Scratch, a: &mut Attempt) {
    let (Some(fit), Ok(traced)) = (a.fit, &a.traced) else { return };
    let min_points = cfg.min_stations;
    let predicted_l = verify::predicted_silhouettes(&fit, rect.p1(), &Point3::origin());
    let predicted_r = verify::predicted_silhouettes(&fit, rect.p2(), &rect.right_centre_rectified());
    let (Some(pl), Some(pr)) = (predicted_l, predicted_r) else {
        a.failure = Some(Failure::Inconsistent);
        return;
    };
    a.checks.left = verify::silhouette_agreement(&a.sil_l, &pl, min_points);
    a.checks.right = verify::silhouette_agreement(&a.sil_r, &pr, min_points);
    if a.checks.failure(3) == Some(Failure::Inconsistent) {
        a.failure = Some(Failure::Inconsistent);
        return;
    }
    // The range rests on the images' texture where the baseline runs along the conductor (the
    // silhouettes then shift along themselves); across it the silhouettes fix it.
    let (tx, ty) = traced.refined.axis.direction();
    let across = if rect.is_vertical() { tx.abs() } else { ty.abs() };
    a.checks.range = if across < std::f64::consts::FRAC_1_SQRT_2 {
        let d0 = rect.disparity_at_px(fit.axis_point.z);
        let (d_min, d_max) = rect.disparity_range_px(cfg.min_distance_m, cfg.max_distance_m);
        let reach = (d_max - d0).max(d0 - d_min).clamp(4.0, MAX_RANGE_SEARCH_PX);
        let mut range = verify::range_agreement(gl, gr, &traced.refined, &fit, rect.p1(), rect.p2(), rect.is_vertical(), &RangeParams { search_px: reach, max_samples: RANGE_SAMPLES, band_fraction: 0.7 }, &mut s.verify);
        // A line at angle φ to the epipolar lines moves across itself by d·sin φ: each camera's
        // silhouettes, known to their systematic floor, fix d to that over sin φ.
        let edge_px = |s: &Silhouette| edge_floor_px(&s.a).max(edge_floor_px(&s.b));
        range.silhouette_sigma_px = edge_px(&a.sil_l).hypot(edge_px(&a.sil_r)) / across.max(1e-12);
        range
    } else {
        RangeAgreement::default()
    };
    a.failure = a.checks.failure(3);
}

/// Largest share of the textured windows just beyond a silhouette that may match the other image
/// at the conductor's own range. Beyond a true silhouette lies background at another range; where
/// most windows (a majority, not a tuned level) still match, the "silhouette" is a line on the
/// conductor (a strand, a shading boundary) and the band is part of it.
pub const MAX_OUTSIDE_AGREEMENT: f64 = 0.5;

/// Farthest disparity offset from the fitted one at which the range check looks for a second
/// photo-consistency peak (px).
pub const MAX_RANGE_SEARCH_PX: f64 = 48.0;

/// Samples the range check compares (enough for a few hundred independent texture cells, few
/// enough to cost a few milliseconds for the ~60 offsets tried).
pub const RANGE_SAMPLES: usize = 5000;
