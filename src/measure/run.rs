//! One measurement on a rectified pair: locate, edges, texture, cylinder, thickness, quality.

use super::cylinder::{self, CylinderFit, FitFailure, TangentPlane};
use super::edges::{find_edges, EdgeParams, Silhouette};
use super::locate::{locate, Band, Gray};
use super::texture::{correlate, outside_agreement, RectMatch, TextureParams};
use super::thickness::{ice_load_kg_per_m, radial_thickness_mm};
use super::{MeasureError, Measurement, Quality, Reason};
use crate::stereo::Rectifier;
use nalgebra::{Point3, Vector3, Vector4};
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
        }
    }
}

/// Systematic accuracy floor of one fitted silhouette line (px). The edge estimator's lines sit
/// within about this of the exact silhouette on generated scenes with shading and ice texture
/// (tests/measure.rs measures 0.07–0.1 px median per station, and whole-line offsets up to a few
/// tenths where a lit limb is nearly as bright as the sky); shading and texture on real ice are no
/// kinder, so the reported uncertainty never claims better.
pub const EDGE_FLOOR_PX: f64 = 0.15;

/// Buffers reused from one measurement to the next.
#[derive(Default)]
pub struct Workspace {
    grey_l: Mat,
    grey_r: Mat,
    small: Mat,
    edges: Mat,
}

/// Everything the measurement found, for annotation and diagnosis (rectified pixels).
#[derive(Debug, Clone, Default)]
pub struct Details {
    /// Conductor band in the left and right rectified images.
    pub bands: Option<(Band, Band)>,
    /// Silhouettes in the left and right rectified images.
    pub silhouettes: Option<(Silhouette, Silhouette)>,
    /// Texture matches used for the range (rectified coordinates).
    pub texture: Vec<RectMatch>,
    /// The fitted cylinder (rectified left frame).
    pub fit: Option<CylinderFitSummary>,
    /// Stage times (ms): locate, edges, texture, fit.
    pub timings_ms: Vec<(&'static str, f64)>,
}

/// The cylinder as reported.
#[derive(Debug, Clone, Copy)]
pub struct CylinderFitSummary {
    /// The fit.
    pub fit: CylinderFit,
}

/// Grey copy of `src` in `dst`, stretched to the full 0–255 range through `tmp` so that the
/// fixed step thresholds mean the same in low light as in daylight.
fn grey(src: &Mat, dst: &mut Mat, tmp: &mut Mat) -> Result<(), MeasureError> {
    if src.channels() == 1 {
        src.copy_to(tmp)?;
    } else {
        opencv::imgproc::cvt_color(src, tmp, opencv::imgproc::COLOR_BGR2GRAY, 0)?;
    }
    opencv::core::normalize(tmp, dst, 0.0, 255.0, opencv::core::NORM_MINMAX, -1, &opencv::core::no_array())?;
    Ok(())
}

/// The tangent planes of one camera's silhouette, in the rectified left frame.
fn planes_of(s: &Silhouette, band: &Band, p: &nalgebra::Matrix3x4<f64>, centre: Point3<f64>, range_m: f64) -> [TangentPlane; 2] {
    let f = p[(0, 0)];
    // A pixel on the band's axis near the image centre gives the inward direction.
    let (nx, ny) = band.axis.normal();
    let (cx, cy) = (p[(0, 2)], p[(1, 2)]);
    let along = band.axis.distance(cx, cy);
    let (ax, ay) = (cx - along * nx, cy - along * ny);
    let inward = Vector3::new((ax - cx) / f, (ay - cy) / p[(1, 1)], 1.0);
    [&s.a, &s.b].map(|e| {
        let l = e.line.homogeneous();
        let pl = p.transpose() * nalgebra::Vector3::new(l[0], l[1], l[2]);
        let n = pl.xyz().norm().max(1e-12);
        // Weights use the random scatter only: inflating a weak edge lets the points' curvature
        // (biased by window foreshortening near the limbs) pull the radius; the systematic part
        // enters the reported uncertainty instead.
        let sigma_px = e.rms_px.max(0.02) / (e.points.len().max(1) as f64).sqrt();
        TangentPlane { plane: Vector4::new(pl.x, pl.y, pl.z, pl.w) / n, inward, sigma_m: sigma_px * range_m / f, centre }
    })
}

/// One hypothesis about where the conductor is, measured.
struct Attempt {
    bands: (Band, Band),
    sil_l: Silhouette,
    sil_r: Silhouette,
    texture: Vec<RectMatch>,
    fit: CylinderFit,
    stations: usize,
}

/// Edges, texture and cylinder for one pair of located bands; an invalid measurement when the
/// hypothesis does not hold up.
#[allow(clippy::too_many_arguments)]
fn attempt(gl: &Gray, gr: &Gray, band_l: Band, band_r: Band, rect: &Rectifier, extra: &[[f64; 4]], cfg: &MeasureConfig, details: &mut Details) -> Result<Attempt, Measurement> {
    let t1 = Instant::now();
    let ep = EdgeParams { station_step_px: cfg.station_step_px, ..EdgeParams::default() };
    let edges_failed = |stations: usize| Measurement { stations_used: stations as u32, ..Measurement::invalid(Reason::EdgesNotFound) };
    let sil_l = find_edges(gl, &band_l, &ep).map_err(|_| edges_failed(0))?;
    let sil_r = find_edges(gr, &band_r, &ep).map_err(|_| edges_failed(0))?;
    // A silhouette seen at too few stations (the background matches the ice there) gives no
    // plane; one camera's two silhouettes and the points still fix the cylinder.
    let enough = |e: &super::edges::EdgeFit| e.points.len() >= cfg.min_stations;
    let stations = sil_l.a.points.len().max(sil_r.a.points.len()).min(sil_l.b.points.len().max(sil_r.b.points.len()));
    let left_pair = enough(&sil_l.a) && enough(&sil_l.b);
    let right_pair = enough(&sil_r.a) && enough(&sil_r.b);
    details.timings_ms.push(("edges", t1.elapsed().as_secs_f64() * 1e3));
    if stations < cfg.min_stations || !(left_pair || right_pair) {
        return Err(edges_failed(stations));
    }
    let t2 = Instant::now();
    let (d_min, d_max) = rect.disparity_range_px(cfg.min_distance_m, cfg.max_distance_m);
    let refined = Band::from_edges(sil_l.a.line, sil_l.b.line.aligned_to(&sil_l.a.line));
    let texture = correlate(gl, gr, &refined, rect.is_vertical(), d_min, d_max, &TextureParams::default());
    let mut points: Vec<Point3<f64>> = texture.iter().filter_map(|(m, _)| rect.triangulate_rectified((m[0], m[1]), (m[2], m[3]))).collect();
    for m in extra {
        if refined.axis.distance(m[0], m[1]).abs() < 0.8 * refined.half_width_px {
            points.extend(rect.triangulate_rectified((m[0], m[1]), (m[2], m[3])));
        }
    }
    let outside = outside_agreement(gl, gr, &refined, rect.is_vertical(), &texture);
    details.timings_ms.push(("texture", t2.elapsed().as_secs_f64() * 1e3));
    if outside.0 > 0.7 || outside.1 > 0.7 {
        // More conductor beyond a "silhouette": this band is only part of the conductor.
        return Err(Measurement { stations_used: stations as u32, ..Measurement::invalid(Reason::EdgesNotFound) });
    }
    let t3 = Instant::now();
    let centre_r = rect.right_centre_rectified();
    let solve = |range: f64| {
        let l = planes_of(&sil_l, &band_l, rect.p1(), Point3::origin(), range);
        let r = planes_of(&sil_r, &band_r, rect.p2(), centre_r, range);
        let (first, second, second_edges) = if left_pair { (l, r, [&sil_r.a, &sil_r.b]) } else { (r, l, [&sil_l.a, &sil_l.b]) };
        let mut planes = first.to_vec();
        planes.extend(second.iter().zip(second_edges).filter(|(_, e)| enough(e)).map(|(p, _)| *p));
        cylinder::fit(&planes, &points, cfg.min_points)
    };
    let fit = solve(1.0).and_then(|f| solve(f.axis_point.coords.norm()));
    details.timings_ms.push(("fit", t3.elapsed().as_secs_f64() * 1e3));
    match fit {
        Ok(fit) => Ok(Attempt { bands: (band_l, band_r), sil_l, sil_r, texture, fit, stations }),
        Err(FitFailure::TooFewPoints) | Err(FitFailure::Degenerate) if points.len() < cfg.min_points => Err(Measurement { stations_used: stations as u32, matches_used: points.len() as u32, ..Measurement::invalid(Reason::TooFewMatches) }),
        Err(_) => Err(edges_failed(stations)),
    }
}

/// Measures the conductor on a rectified pair. Never fails: a problem gives an invalid
/// measurement with its reason (and whatever was found, in `Details`).
pub fn measure_rectified(ws: &mut Workspace, rect: &Rectifier, left: &Mat, right: &Mat, extra_matches: &[[f64; 4]], cfg: &MeasureConfig) -> (Measurement, Details) {
    let mut details = Details::default();
    let m = match measure_inner(ws, rect, left, right, extra_matches, cfg, &mut details) {
        Ok(m) => m,
        Err(MeasureError::ConductorNotFound) => Measurement::invalid(Reason::ConductorNotFound),
        Err(MeasureError::EdgesNotFound { .. }) => Measurement::invalid(Reason::EdgesNotFound),
        Err(MeasureError::Input(_)) => Measurement::invalid(Reason::CalibrationMismatch),
        Err(MeasureError::OpenCv(_)) => Measurement::invalid(Reason::EdgesNotFound),
    };
    (m, details)
}

fn measure_inner(ws: &mut Workspace, rect: &Rectifier, left: &Mat, right: &Mat, extra: &[[f64; 4]], cfg: &MeasureConfig, details: &mut Details) -> Result<Measurement, MeasureError> {
    let (w, h) = rect.size();
    if left.cols() as u32 != w || left.rows() as u32 != h || right.size()? != left.size()? {
        return Err(MeasureError::Input("image size differs from the calibration".into()));
    }
    let t0 = Instant::now();
    let raw_mean = |m: &Mat| -> Result<f64, MeasureError> { Ok(opencv::core::mean(m, &opencv::core::no_array())?.iter().take(m.channels().max(1) as usize).sum::<f64>() / m.channels().max(1) as f64) };
    let mean = raw_mean(left)?;
    grey(left, &mut ws.grey_l, &mut ws.small)?;
    grey(right, &mut ws.grey_r, &mut ws.small)?;
    if mean < cfg.min_mean_grey {
        return Ok(Measurement::invalid(Reason::TooDark));
    }
    let bands_l = locate(&ws.grey_l, cfg.locate_width_px, &mut ws.small, &mut ws.edges)?;
    let bands_r = locate(&ws.grey_r, cfg.locate_width_px, &mut ws.small, &mut ws.edges)?;
    details.timings_ms.push(("locate", t0.elapsed().as_secs_f64() * 1e3));
    let (gl, gr) = (Gray::of(&ws.grey_l)?, Gray::of(&ws.grey_r)?);
    // Each locator hypothesis is measured. A band that reaches into the background correlates
    // it and scatters the surface points; a band that covers only part of the conductor (one
    // silhouette and a shading boundary) fits tightly but narrower. So: of the hypotheses whose
    // points fit within twice the tightest scatter, the widest cylinder wins.
    let mut attempts: Vec<Attempt> = Vec::new();
    let mut failure: Option<Measurement> = None;
    for i in 0..bands_l.len().max(bands_r.len()) {
        let (bl, br) = (bands_l[i.min(bands_l.len() - 1)], bands_r[i.min(bands_r.len() - 1)]);
        match attempt(&gl, &gr, bl, br, rect, extra, cfg, details) {
            Ok(a) => attempts.push(a),
            Err(m) => {
                failure.get_or_insert(m);
            }
        }
    }
    let tightest = attempts.iter().map(|a| a.fit.point_sigma_m).fold(f64::INFINITY, f64::min);
    let best = attempts.into_iter().filter(|a| a.fit.point_sigma_m <= 2.0 * tightest).max_by(|a, b| a.fit.radius_m.total_cmp(&b.fit.radius_m));
    let Some(Attempt { bands, sil_l, sil_r, texture, fit, stations }) = best else {
        return Ok(failure.unwrap_or_else(|| Measurement::invalid(Reason::ConductorNotFound)));
    };
    details.bands = Some(bands);
    details.silhouettes = Some((sil_l.clone(), sil_r.clone()));
    details.texture = texture;
    details.fit = Some(CylinderFitSummary { fit });
    let distance_m = fit.axis_point.coords.norm();
    let diameter_mm = 2.0 * fit.radius_m * 1000.0;
    // Systematic edge terms (px) of both cameras' two edges, as a diameter at the fitted range;
    // no edge is trusted to better than EDGE_FLOOR_PX.
    let sys = |e: &super::edges::EdgeFit| e.systematic_px.max(EDGE_FLOOR_PX);
    let sys_px = 0.5 * (sys(&sil_l.a).hypot(sys(&sil_l.b)) + sys(&sil_r.a).hypot(sys(&sil_r.b)));
    let sys_mm = sys_px * distance_m / rect.focal_px() * 1000.0;
    let sigma_mm = (2.0 * fit.radius_sigma_m * 1000.0).hypot(sys_mm);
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
        return Ok(Measurement { matches_used: m.matches_used, stations_used: m.stations_used, ..Measurement::invalid(Reason::DisparityOutOfRange) });
    }
    if sigma_mm > cfg.max_sigma_ok_mm || !sigma_mm.is_finite() {
        m.quality = Quality::Degraded;
        m.reason = Reason::HighSpread;
    } else if stations < 2 * cfg.min_stations {
        m.quality = Quality::Degraded;
        m.reason = Reason::EdgesNotFound;
    } else if !rect.is_vertical() && fit.points_used < 2 * cfg.min_points {
        m.quality = Quality::Degraded;
        m.reason = Reason::TooFewMatches;
    }
    Ok(m)
}
