//! `icesight measure`: one stereo pair, one measurement.

use crate::calib::StereoCalib;
use crate::device::Chain;
use crate::measure::{MeasureConfig, Measurement, Reason};
use crate::pipeline::Method;
use crate::stereo::Rectifier;
use opencv::core::Mat;
use opencv::prelude::*;
use std::path::PathBuf;

/// Arguments of `icesight measure`.
#[derive(Debug, clap::Args)]
pub struct MeasureArgs {
    /// Stereo calibration (FileStorage YAML, its folder, or the compact .bin form).
    #[arg(long)]
    pub calib: PathBuf,
    /// Left image.
    pub left: PathBuf,
    /// Right image.
    pub right: PathBuf,
    /// Bare conductor diameter d in mm [default: 28.1, ACSR Drake].
    #[arg(long)]
    pub bare_diameter_mm: Option<f64>,
    /// Ice density in kg/m³ [default: 900, glaze].
    #[arg(long)]
    pub ice_density: Option<f64>,
    /// Key-point method whose kept matches join the measurement's surface points (`none`: the
    /// measurement's own texture correlation alone).
    #[arg(long, default_value = "icesight", value_parser = parse_method)]
    pub method: MeasureMethod,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Write a PNG: both rectified images side by side, matches, edges, axis and the numbers.
    #[arg(long, value_name = "OUT.png")]
    pub annotate: Option<PathBuf>,
    /// Measure inside this window of the rectified left image only (px: x,y,width,height), as a
    /// board's crop does: the rectification is built for the window alone (its principal points
    /// shifted by the window's origin). For rectified input (R = I, no distortion) the window is
    /// that of the input image. Matches and `--annotate` stay in the full image's coordinates.
    #[arg(long, value_name = "X,Y,W,H", value_parser = parse_roi)]
    pub roi: Option<(u32, u32, u32, u32)>,
    /// Direction of the conductor in the rectified left image (degrees from the x axis), as a
    /// board's `[measure] axis_angle_deg` [default: 0].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true, value_parser = parse_axis_angle)]
    pub axis_angle: Option<f64>,
    /// Located lines farther than this from `--axis-angle` are not the conductor (degrees, 1 to
    /// 90), as a board's `axis_tolerance_deg` [default: 20].
    #[arg(long, value_name = "DEG", value_parser = parse_axis_tolerance)]
    pub axis_tolerance: Option<f64>,
}

/// `--axis-angle`: a finite angle within ±180°.
fn parse_axis_angle(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(a) if a.is_finite() && a.abs() <= 180.0 => Ok(a),
        _ => Err(format!("{s:?} is not an angle within ±180 degrees")),
    }
}

/// `--axis-tolerance`: 1 to 90 degrees.
fn parse_axis_tolerance(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(a) if (1.0..=90.0).contains(&a) => Ok(a),
        _ => Err(format!("{s:?} is not a tolerance of 1 to 90 degrees")),
    }
}

/// `--roi X,Y,W,H`: four non-negative integers, a window of positive size.
pub fn parse_roi(s: &str) -> Result<(u32, u32, u32, u32), String> {
    let v: Vec<u32> = s.split(',').map(|p| p.trim().parse::<u32>()).collect::<Result<_, _>>().map_err(|e| format!("{s:?}: expected X,Y,W,H in px ({e})"))?;
    match v[..] {
        [x, y, w, h] if w > 0 && h > 0 => Ok((x, y, w, h)),
        [_, _, _, _] => Err(format!("{s:?}: the window's width and height must be positive")),
        _ => Err(format!("{s:?}: expected four numbers X,Y,W,H")),
    }
}

/// `--method`: a pipeline method or none.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeasureMethod {
    /// The measurement alone.
    None,
    /// A named pipeline method.
    Pipeline(Method),
}

impl MeasureMethod {
    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            MeasureMethod::None => "none",
            MeasureMethod::Pipeline(m) => m.name(),
        }
    }
}

fn parse_method(s: &str) -> Result<MeasureMethod, String> {
    if s == "none" {
        return Ok(MeasureMethod::None);
    }
    Method::ALL.into_iter().find(|m| m.name() == s).map(MeasureMethod::Pipeline).ok_or_else(|| format!("unknown method {s:?}; one of none, {}", Method::ALL.map(Method::name).join(", ")))
}

fn read_image(p: &PathBuf) -> Result<Mat, super::CliError> {
    crate::image::read(p, crate::image::Mode::Colour).map_err(|e| super::CliError::Input(e.to_string()))
}

/// Measures one pair and prints the result.
pub fn run(args: &MeasureArgs) -> Result<(), super::CliError> {
    let input = super::CliError::Input;
    let calib = StereoCalib::load(&args.calib).map_err(|e| input(format!("{}: {e}", args.calib.display())))?;
    let left = read_image(&args.left)?;
    let right = read_image(&args.right)?;
    if left.size().ok() != right.size().ok() {
        return Err(input(format!("{} and {} differ in size", args.left.display(), args.right.display())));
    }
    let mut cfg = MeasureConfig::default();
    if let Some(d) = args.bare_diameter_mm {
        cfg.bare_diameter_mm = d;
    }
    if let Some(r) = args.ice_density {
        cfg.ice_density_kg_m3 = r;
    }
    if let Some(a) = args.axis_angle {
        cfg.axis_angle_deg = a;
    }
    if let Some(t) = args.axis_tolerance {
        cfg.axis_tolerance_deg = t;
    }
    let mut chain = match args.method {
        MeasureMethod::None => Chain::new(None, None),
        MeasureMethod::Pipeline(m) => Chain::for_method(m),
    }
    .map_err(|e| super::CliError::Internal(e.to_string()))?
    .with_lanes(crate::device::Lanes::for_threads(-1));
    let (w, h) = (left.cols() as u32, left.rows() as u32);
    if let Some((x, y, rw, rh)) = args.roi {
        if x.saturating_add(rw) > w || y.saturating_add(rh) > h {
            return Err(input(format!("--roi {rw}x{rh} at ({x}, {y}) does not fit the {w}x{h} px image {}", args.left.display())));
        }
    }
    let rect = Rectifier::with_window(&calib, w, h, args.roi).ok();
    let m = match &rect {
        Some(rect) => chain.run(rect, &left, &right, &cfg),
        None => Measurement::invalid(Reason::CalibrationMismatch),
    };
    let details = chain.details();
    if let Some(out) = &args.annotate {
        let img = match (&rect, args.roi) {
            // The full rectified frames, the window's findings drawn where they lie in them.
            (Some(_), Some((x, y, rw, rh))) => {
                let full = Rectifier::new(&calib, w, h).map_err(|e| input(format!("{}: {e}", args.calib.display())))?;
                let (mut fl, mut fr) = (Mat::default(), Mat::default());
                full.remap_pair(&left, &right, &mut fl, &mut fr).map_err(|e| super::CliError::Internal(e.to_string()))?;
                crate::measure::annotate::side_by_side_at(&fl, &fr, details, &m, Some((x as i32, y as i32, rw as i32, rh as i32)))
            }
            (Some(_), None) => {
                let (rl, rr) = chain.rectified();
                crate::measure::annotate::side_by_side(rl, rr, details, &m)
            }
            (None, _) => crate::measure::annotate::side_by_side(&left, &right, details, &m),
        }
        .map_err(|e| super::CliError::Internal(e.to_string()))?;
        crate::image::write_png(out, &img).map_err(|e| super::CliError::Input(e.to_string()))?;
    }
    let t = chain.timings();
    let mut timings = serde_json::Map::new();
    timings.insert("rectify".into(), (t.rectify_ms + t.pipeline.rectify_ms).into());
    for (k, v) in t.pipeline.stages().into_iter().filter(|(k, _)| !matches!(*k, "rectify" | "total")) {
        timings.insert(k.into(), v.into());
    }
    for (k, v) in details.timings.stages() {
        timings.insert(k.into(), v.into());
    }
    timings.insert("total".into(), t.total_ms.into());
    // The kept key-point matches (input pixels) and the dense texture matches of the range.
    let matches: Vec<[f64; 4]> = chain.matches().kept().collect();
    let texture: Vec<[f64; 4]> = match &rect {
        Some(r) => details
            .texture
            .iter()
            .map(|(m, _)| {
                let (xl, yl) = r.left_to_input(m[0], m[1]);
                let (xr, yr) = r.right_to_input(m[2], m[3]);
                [xl, yl, xr, yr]
            })
            .collect(),
        None => Vec::new(),
    };
    if args.json {
        let mut v = serde_json::to_value(&m).map_err(|e| super::CliError::Internal(e.to_string()))?;
        if let Some(o) = v.as_object_mut() {
            o.insert("method".into(), args.method.name().into());
            o.insert("roi".into(), serde_json::json!(args.roi.map(|r| [r.0, r.1, r.2, r.3])));
            o.insert("timings_ms".into(), timings.into());
            o.insert("matches".into(), serde_json::json!(matches));
            o.insert("texture_matches".into(), serde_json::json!(texture));
            o.insert("checks".into(), serde_json::json!(details.checks));
            // Of the key-point matches inside the reported band: on the fitted surface (joined
            // the fit) and off it (not used).
            o.insert("key_point_matches".into(), serde_json::json!({ "verified": details.matches_verified, "rejected": details.matches_rejected }));
        }
        println!("{v}");
    } else {
        println!(
            "diameter {:.2} ± {:.2} mm, radial ice {:.2} mm, load {:.3} kg/m, distance {:.4} m, quality {:?} ({:?}), {} key-point matches kept, {} surface points, {} stations",
            m.diameter_mm, m.diameter_sigma_mm, m.radial_thickness_mm, m.ice_load_kg_per_m, m.distance_m, m.quality, m.reason, matches.len(), m.matches_used, m.stations_used
        );
    }
    Ok(())
}
