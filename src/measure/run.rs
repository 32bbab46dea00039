//! One measurement on a rectified pair: locate, edges, texture, cylinder, thickness, quality.

use super::attempt::{check, fit, trace};
use super::verify::Failure;
use super::edges::EdgeParams;
use super::locate::{angle_between, Gray, Hypotheses};
use super::thickness::{ice_load_kg_per_m, radial_thickness_mm};
use super::workspace::{Details, Workspace};
use super::{MeasureError, Measurement, Quality, Reason};
use crate::stereo::Rectifier;
use opencv::core::Mat;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Measurement settings (the `[measure]` section of a board file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeasureConfig {
    /// Bare conductor diameter d (mm); default 28.1 mm, ACSR "Drake" 795 kcmil.
    pub bare_diameter_mm: f64,
    /// Ice density ρ (kg/m³); default 900, glaze (ASCE 7 minimum).
    pub ice_density_kg_m3: f64,
    /// Nearest plausible conductor distance (m); closer is "disparity out of range".
    pub min_distance_m: f64,
    /// Farthest plausible conductor distance (m).
    pub max_distance_m: f64,
    /// Distance between edge stations along the axis (px).
    pub station_step_px: f64,
    /// Stations below this make the measurement invalid.
    pub min_stations: usize,
    /// Surface points below this make a horizontal-baseline measurement invalid.
    pub min_points: usize,
    /// Above this 1σ diameter uncertainty (mm) the measurement is only "degraded".
    pub max_sigma_ok_mm: f64,
    /// Width (px) the image is reduced to for locating the conductor.
    pub locate_width_px: i32,
    /// Mean grey level below which the image is "too dark".
    pub min_mean_grey: f64,
    /// Direction of the conductor in the rectified left image as the camera is aimed (degrees
    /// from the x axis).
    pub axis_angle_deg: f64,
    /// Located lines farther than this from `axis_angle_deg` are not the conductor (degrees).
    /// Default 20: a camera bolted to a tower sees its conductor's direction change by a few
    /// degrees with sag; a lattice member or spacer crossing in front at a larger angle is a
    /// cylinder that explains both images as well as the conductor does, and only the aim can
    /// tell them apart (randomized seeds 92 and 165 measured such a member at 0 ± 40).
    pub axis_tolerance_deg: f64,
    /// A degraded answer whose 1σ diameter uncertainty exceeds this (mm), or a quarter of the
    /// diameter, says nothing an operator can use: it is invalid (`high_spread`) instead.
    pub max_sigma_degraded_mm: f64,
}

impl Default for MeasureConfig {
    fn default() -> Self {
        MeasureConfig {
            bare_diameter_mm: 28.1,
            ice_density_kg_m3: 900.0,
            min_distance_m: 0.3,
            max_distance_m: 30.0,
            station_step_px: 6.0,
            min_stations: 20,
            min_points: 30,
            max_sigma_ok_mm: 1.0,
            locate_width_px: 640,
            min_mean_grey: 12.0,
            axis_angle_deg: 0.0,
            axis_tolerance_deg: 20.0,
            max_sigma_degraded_mm: 10.0,
        }
    }
}

/// Systematic accuracy floor of one fitted silhouette line (px). The edge estimator's lines sit
/// within about this of the exact silhouette on generated scenes with shading and ice texture
/// (tests/measure.rs measures 0.07–0.1 px median per station, and whole-line offsets up to a few
/// tenths where a lit limb is nearly as bright as the sky); shading and texture on real ice are no
/// kinder, so the reported uncertainty never claims better.
pub const EDGE_FLOOR_PX: f64 = 0.15;

/// What one fitted silhouette line's position is known to at best (px): its systematic term,
/// never below [`EDGE_FLOOR_PX`].
pub fn edge_floor_px(e: &super::edges::EdgeFit) -> f64 {
    e.systematic_px.max(EDGE_FLOOR_PX)
}

/// What the silhouettes leave of the diameter unexplained by one cylinder (m). The silhouettes
/// of one cylinder meet it within their edges' systematic terms (`sys_m`, at the conductor); how
/// far the tangent plane of each edge that joined the fit misses it beyond that is a section the
/// cylinder does not explain (ice out of round seen from two directions, an edge off the limb in
/// one image). A least-squares fit leaves in its misses only what its parameters cannot absorb,
/// so the edges' error is estimated over the misses' degrees of freedom: n planes less the 3
/// they fix where they fix the range (centre and radius across the axis), less 2 where the
/// texture fixes it (`planes_fix_range` false), at least 1. Independent edge errors of that size
/// move the mean of the two cameras' widths by it times √n / 2.
pub fn unexplained_m(misses: &[Option<f64>; 4], sys_m: &[f64; 4], planes_fix_range: bool) -> f64 {
    let (mut sq, mut n) = (0.0, 0u32);
    for (m, s) in misses.iter().zip(sys_m) {
        if let Some(m) = m {
            sq += (m.abs() - s).max(0.0).powi(2);
            n += 1;
        }
    }
    let dof = n.saturating_sub(if planes_fix_range { 3 } else { 2 }).max(1);
    (sq / f64::from(dof)).sqrt() * f64::from(n).sqrt() / 2.0
}

/// Grey copy of `src` in `dst`, stretched to the full 0–255 range through `tmp` so that the
/// fixed step thresholds mean the same in low light as in daylight.
fn grey(src: &Mat, dst: &mut Mat, tmp: &mut Mat) -> Result<(), MeasureError> {
    // A grey image is stretched straight from the caller's pixels (no copy first).
    let grey: &Mat = if src.channels() == 1 {
        src
    } else {
        opencv::imgproc::cvt_color(src, tmp, opencv::imgproc::COLOR_BGR2GRAY, 0)?;
        tmp
    };
    opencv::core::normalize(grey, dst, 0.0, 255.0, opencv::core::NORM_MINMAX, -1, &opencv::core::no_array())?;
    Ok(())
}

/// Largest angle between the left and right conductor axes of one hypothesis (degrees).
pub const MAX_AXIS_DISAGREEMENT_DEG: f64 = 3.0;

/// Angle between two image lines (degrees, 0..=90): θ and θ + π are one line.
fn axis_angle_deg(a: &super::locate::Line, b: &super::locate::Line) -> f64 {
    angle_between(a.theta, b.theta).to_degrees()
}

/// Measures the conductor on a rectified pair, writing what it found into `details` (cleared
/// first, its buffers reused). Never fails: a problem gives an invalid measurement with its reason
/// (and whatever was found, in `details`). Allocates no Rust heap memory once `ws` and `details`
/// have seen a few pairs of this size. The same as [`trace_rectified`] then [`finish_rectified`].
pub fn measure_rectified(ws: &mut Workspace, rect: &Rectifier, left: &Mat, right: &Mat, extra_matches: &[[f64; 4]], cfg: &MeasureConfig, details: &mut Details) -> Measurement {
    trace_rectified(ws, rect, left, right, cfg, details);
    finish_rectified(ws, rect, extra_matches, cfg, details)
}

/// The part of the measurement that needs only the images: locating the conductor, its edges
/// and the texture correlation, kept in `ws` for [`finish_rectified`]. It can run while the
/// key-point pipeline looks for the matches that the finish adds to the fit.
pub fn trace_rectified(ws: &mut Workspace, rect: &Rectifier, left: &Mat, right: &Mat, cfg: &MeasureConfig, details: &mut Details) {
    details.clear();
    ws.traced = 0;
    ws.early = match trace_inner(ws, rect, left, right, cfg, details) {
        Ok(early) => early,
        Err(MeasureError::ConductorNotFound) => Some(Measurement::invalid(Reason::ConductorNotFound)),
        Err(MeasureError::EdgesNotFound { .. }) => Some(Measurement::invalid(Reason::EdgesNotFound)),
        Err(MeasureError::Input(_)) => Some(Measurement::invalid(Reason::CalibrationMismatch)),
        Err(MeasureError::OpenCv(_)) => Some(Measurement::invalid(Reason::EdgesNotFound)),
    };
}

/// Locates and traces every hypothesis; `Some` when the measurement ends here.
fn trace_inner(ws: &mut Workspace, rect: &Rectifier, left: &Mat, right: &Mat, cfg: &MeasureConfig, details: &mut Details) -> Result<Option<Measurement>, MeasureError> {
    let (w, h) = rect.size();
    if left.cols() as u32 != w || left.rows() as u32 != h || right.size()? != left.size()? {
        return Err(MeasureError::Input("image size differs from the calibration".into()));
    }
    let t0 = Instant::now();
    let raw_mean = |m: &Mat| -> Result<f64, MeasureError> { Ok(opencv::core::mean(m, &opencv::core::no_array())?.iter().take(m.channels().max(1) as usize).sum::<f64>() / m.channels().max(1) as f64) };
    let mean = raw_mean(left)?;
    grey(left, &mut ws.grey_l, &mut ws.locator.small)?;
    grey(right, &mut ws.grey_r, &mut ws.locator.small)?;
    if mean < cfg.min_mean_grey {
        return Ok(Some(Measurement::invalid(Reason::TooDark)));
    }
    let (mut bands_l, mut bands_r) = (Hypotheses::new(), Hypotheses::new());
    ws.locator.aim = Some(((cfg.axis_angle_deg + 90.0).to_radians(), cfg.axis_tolerance_deg.to_radians()));
    let missed = |r: Result<(), MeasureError>| match r {
        Ok(()) => Ok(false),
        Err(MeasureError::ConductorNotFound) => Ok(true),
        Err(e) => Err(e),
    };
    let missed_l = missed(ws.locator.locate(&ws.grey_l, cfg.locate_width_px, &mut bands_l))?;
    let missed_r = missed(ws.locator.locate(&ws.grey_r, cfg.locate_width_px, &mut bands_r))?;
    let (gl, gr) = (Gray::of(&ws.grey_l)?, Gray::of(&ws.grey_r)?);
    // Where one camera's locator found the conductor and the other's did not, the other image is
    // searched for a band like each one found (see `locate::band_like`).
    let like = |img: &Gray, from: &Hypotheses, into: &mut Hypotheses, scratch: &mut super::locate::LikeScratch| {
        for b in from {
            if let Some(like) = super::locate::band_like(img, b, scratch) {
                // Cannot fail: `into` is empty and `from` holds at most MAX_HYPOTHESES.
                let _ = into.push(like);
            }
        }
    };
    match (missed_l, missed_r) {
        (true, true) => return Err(MeasureError::ConductorNotFound),
        (true, false) => like(&gl, &bands_r, &mut bands_l, &mut ws.like),
        (false, true) => like(&gr, &bands_l, &mut bands_r, &mut ws.like),
        (false, false) => {}
    }
    details.timings.locate_ms = t0.elapsed().as_secs_f64() * 1e3;
    if bands_l.is_empty() || bands_r.is_empty() {
        return Err(MeasureError::ConductorNotFound);
    }
    // Each locator hypothesis is measured. A band that reaches into the background correlates
    // it and scatters the surface points; a band that covers only part of the conductor (one
    // silhouette and a shading boundary) fits tightly but narrower. So: of the hypotheses whose
    // points fit within twice the tightest scatter, the widest cylinder wins.
    // Every left hypothesis with every right one whose axis runs the same way: the two cameras
    // see one straight conductor from nearly the same direction, so its image lines agree within
    // MAX_AXIS_DISAGREEMENT_DEG (depth varying along the line turns them by a degree at most).
    let mut n = 0;
    ws.scratch.new_bands();
    // Both bands lie within the board's aim: the locator took only lines inside it.
    for (il, bl) in bands_l.iter().enumerate() {
        for (ir, br) in bands_r.iter().enumerate().filter(|(_, br)| axis_angle_deg(&bl.axis, &br.axis) <= MAX_AXIS_DISAGREEMENT_DEG) {
            let Some(slot) = ws.attempts.get_mut(n) else { break };
            n += 1;
            trace(&gl, &gr, ((il, *bl), (ir, *br)), rect, cfg, &mut ws.scratch, slot, &mut details.timings);
        }
    }
    ws.traced = n;
    Ok(None)
}

/// Ends the measurement [`trace_rectified`] began: fits every traced hypothesis with the
/// `extra_matches` (`[x_left, y_left, x_right, y_right]`, rectified pixels) inside its band,
/// keeps the best, and reports it.
pub fn finish_rectified(ws: &mut Workspace, rect: &Rectifier, extra_matches: &[[f64; 4]], cfg: &MeasureConfig, details: &mut Details) -> Measurement {
    if let Some(m) = ws.early.take() {
        return m;
    }
    finish_inner(ws, rect, extra_matches, cfg, details)
}

fn finish_inner(ws: &mut Workspace, rect: &Rectifier, extra: &[[f64; 4]], cfg: &MeasureConfig, details: &mut Details) -> Measurement {
    let n = ws.traced;
    let mut failure: Option<Measurement> = None;
    let (gl, gr) = match (Gray::of(&ws.grey_l), Gray::of(&ws.grey_r)) {
        (Ok(l), Ok(r)) => (l, r),
        _ => return Measurement::invalid(Reason::CalibrationMismatch),
    };
    for slot in &mut ws.attempts[..n] {
        if let Err(m) = fit(rect, extra, cfg, &mut ws.scratch, slot, &mut details.timings) {
            failure.get_or_insert(m);
        }
    }
    let t = Instant::now();
    // Of the hypotheses whose points fit within twice the tightest scatter, the widest is tried
    // first; it is reported only if its cylinder explains both images, else the next is tried.
    // When none does, the first tried says which check it failed.
    let mut first_failed: Option<usize> = None;
    let chosen = loop {
        let fits = || ws.attempts[..n].iter().enumerate().filter(|(_, a)| a.failure.is_none()).filter_map(|(i, a)| a.fit.map(|f| (i, f)));
        let tightest = fits().map(|(_, f)| f.point_sigma_m).fold(f64::INFINITY, f64::min);
        let Some((i, fit)) = fits().filter(|(_, f)| f.point_sigma_m <= 2.0 * tightest).max_by(|a, b| a.1.radius_m.total_cmp(&b.1.radius_m)) else { break None };
        check(&gl, &gr, rect, cfg, &mut ws.scratch, &mut ws.attempts[i]);
        let a = &ws.attempts[i];
        tracing::debug!(hypothesis = i, diameter_mm = 2e3 * fit.radius_m, distance_m = fit.axis_point.coords.norm(), point_sigma_mm = 1e3 * fit.point_sigma_m, axis = ?fit.axis_dir.as_slice(), axis_point = ?fit.axis_point.coords.as_slice(), points = fit.points_used, failure = ?a.failure, checks = ?a.checks, "hypothesis verified");
        if ws.attempts[i].failure.is_none() {
            break Some((i, fit));
        }
        first_failed.get_or_insert(i);
    };
    details.timings.verify_ms = t.elapsed().as_secs_f64() * 1e3;
    let Some((best, fit)) = chosen else {
        if let Some(i) = first_failed {
            let a = &mut ws.attempts[i];
            let reason = match a.failure {
                Some(Failure::AmbiguousRange) => Reason::AmbiguousRange,
                _ => Reason::Inconsistent,
            };
            let m = Measurement { stations_used: a.stations as u32, ..Measurement::invalid(reason) };
            details.checks = Some(a.checks);
            details.keep(a);
            return m;
        }
        return failure.unwrap_or_else(|| Measurement::invalid(Reason::ConductorNotFound));
    };
    let chosen = &mut ws.attempts[best];
    details.checks = Some(chosen.checks);
    let stations = chosen.stations;
    let distance_m = fit.axis_point.coords.norm();
    let diameter_mm = 2.0 * fit.radius_m * 1000.0;
    // Systematic edge terms (px) of both cameras' two edges, as a diameter at the fitted range;
    // no edge is trusted to better than EDGE_FLOOR_PX, nor better than blur and shading allow.
    let (sil_l, sil_r) = (&chosen.sil_l, &chosen.sil_r);
    // Beyond each edge, a second outline is looked for from past its own blur's reach (3σ of it
    // and 2 px more): see `verify::outline`.
    let (spread_s, outline_s) = (&mut ws.spread, &mut ws.outline);
    let mut sys = |img: &Gray, e: &super::edges::EdgeFit, other: &super::edges::EdgeFit| {
        let spread = super::outside::spread(img, e, &other.line, EdgeParams::default().along_half_px, spread_s);
        tracing::debug!(spread = ?spread, texture_px = e.systematic_px, "edge spread");
        let blur = spread.map_or(1.0, |s| s.blur_px);
        let beyond = super::verify::outline_beyond(img, &e.line, &other.line, 3.0 * blur + 2.0, outline_s);
        tracing::debug!(?beyond, blur, "outline beyond");
        (edge_floor_px(e).max(spread.map_or(f64::INFINITY, |s| s.systematic_px())), beyond)
    };
    let t_edges = Instant::now();
    let edges = [sys(&gl, &sil_l.a, &sil_l.b), sys(&gl, &sil_l.b, &sil_l.a), sys(&gr, &sil_r.a, &sil_r.b), sys(&gr, &sil_r.b, &sil_r.a)];
    details.timings.verify_ms += t_edges.elapsed().as_secs_f64() * 1e3;
    let (edge_sys_px, beyond) = (edges.map(|e| e.0), edges.map(|e| e.1));
    if let Some(c) = details.checks.as_mut() {
        c.beyond = beyond;
    }
    if super::verify::second_outline(&beyond) {
        let m = Measurement { stations_used: stations as u32, ..Measurement::invalid(Reason::OutlineBeyond) };
        details.keep(chosen);
        return m;
    }
    let sys_px = 0.5 * (edge_sys_px[0].hypot(edge_sys_px[1]) + edge_sys_px[2].hypot(edge_sys_px[3]));
    let m_per_px = distance_m / rect.focal_px();
    let misses = super::attempt::silhouette_planes(chosen, rect, distance_m, cfg.min_stations).map(|p| p.map(|p| fit.plane_miss_m(&p)));
    let model_mm = 1000.0 * unexplained_m(&misses, &edge_sys_px.map(|s| s * m_per_px), !chosen.checks.range.applies);
    details.keep(chosen);
    let sys_mm = sys_px * m_per_px * 1000.0;
    // A range known to δ px of disparity scales the diameter by δ / d.
    let disparity_px = rect.disparity_at_px(fit.axis_point.z);
    let range_mm = diameter_mm * details.checks.map_or(0.0, |c| c.range_sigma_px()) / disparity_px;
    tracing::debug!(radius_mm = 2e3 * fit.radius_sigma_m, sys_mm, range_mm, model_mm, ?misses, ?edge_sys_px, m_per_px, "diameter sigma terms");
    let sigma_mm = (2.0 * fit.radius_sigma_m * 1000.0).hypot(sys_mm).hypot(range_mm).hypot(model_mm);
    let t = radial_thickness_mm(diameter_mm, cfg.bare_diameter_mm);
    let mut m = Measurement {
        diameter_mm,
        diameter_sigma_mm: sigma_mm,
        radial_thickness_mm: t,
        radial_thickness_sigma_mm: sigma_mm / 2.0,
        ice_load_kg_per_m: ice_load_kg_per_m(t, cfg.bare_diameter_mm, cfg.ice_density_kg_m3),
        distance_m,
        quality: Quality::Ok,
        reason: Reason::None,
        matches_used: fit.points_used as u32,
        stations_used: stations as u32,
    };
    if !(cfg.min_distance_m..=cfg.max_distance_m).contains(&distance_m) {
        return Measurement { matches_used: m.matches_used, stations_used: m.stations_used, ..Measurement::invalid(Reason::DisparityOutOfRange) };
    }
    if !sigma_mm.is_finite() || sigma_mm > cfg.max_sigma_degraded_mm || sigma_mm > 0.25 * diameter_mm {
        return Measurement { matches_used: m.matches_used, stations_used: m.stations_used, ..Measurement::invalid(Reason::HighSpread) };
    }
    if sigma_mm > cfg.max_sigma_ok_mm {
        m.quality = Quality::Degraded;
        m.reason = Reason::HighSpread;
    } else if stations < 2 * cfg.min_stations {
        m.quality = Quality::Degraded;
        m.reason = Reason::EdgesNotFound;
    } else if !rect.is_vertical() && fit.points_used < 2 * cfg.min_points {
        m.quality = Quality::Degraded;
        m.reason = Reason::TooFewMatches;
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_what_the_planes_miss_beyond_their_edge_terms_is_unexplained() {
        let sys = [2e-4; 4];
        // Every plane within its edge's term: one cylinder explains the silhouettes.
        assert_eq!(unexplained_m(&[Some(1e-4), Some(-2e-4), Some(0.0), Some(1.5e-4)], &sys, true), 0.0);
        // One plane 1.2 mm off (1 mm beyond its term). Four planes that fix the range leave one
        // degree of freedom: edges off by 1 mm, the mean of two widths by √4 / 2 of it.
        let one = [Some(1.2e-3), Some(0.0), Some(0.0), Some(0.0)];
        assert!((unexplained_m(&one, &sys, true) - 1e-3).abs() < 1e-12);
        // Where the texture fixes the range the planes fix two parameters, two are left.
        assert!((unexplained_m(&one, &sys, false) - 1e-3 / 2f64.sqrt()).abs() < 1e-12);
        // An edge that did not join the fit does not count, however far its plane lies.
        assert_eq!(unexplained_m(&[Some(0.0), Some(0.0), Some(0.0), None], &sys, true), 0.0);
        assert_eq!(unexplained_m(&[None; 4], &sys, true), 0.0);
    }
}
