//! `icesight locate`: the conductor in one image (no calibration) — its band and silhouettes, or
//! a thin line's axis — for an installer aiming a camera and for checking localization on
//! photographs.

use crate::measure::locate::{Band, Hypotheses, Line, Locator};
use crate::measure::thin::{ThinLine, ThinLocator, MIN_SIGNIFICANCE, RIDGE_SIGMAS_PX};
use opencv::core::{Mat, Point, Scalar};
use opencv::imgproc;
use opencv::prelude::*;
use std::path::PathBuf;

/// Arguments of `icesight locate`.
#[derive(Debug, clap::Args)]
pub struct LocateArgs {
    /// The image (PNG or JPEG; colour or grey).
    pub image: PathBuf,
    /// Print one JSON object: `found`, `kind` (`band` or `thin`), `axis` and `edges` as
    /// `[x1, y1, x2, y2]` (two image points on each line, where it meets the image's border).
    #[arg(long)]
    pub json: bool,
    /// Write a PNG: the image with the axis (yellow) and the silhouettes (red).
    #[arg(long, value_name = "OUT.png")]
    pub annotate: Option<PathBuf>,
    /// Width (px) the image is reduced to for the band locator [default: 640, as `measure`].
    #[arg(long, default_value_t = 640)]
    pub locate_width_px: i32,
}

/// What was located.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Located {
    /// A conductor wide enough to show two silhouettes.
    Band(Band),
    /// A thin line: its axis.
    Thin(ThinLine),
}

/// The two points where `line` meets the border of a `w`×`h` image (px), or `None` when it
/// misses the image.
pub fn segment(line: &Line, w: f64, h: f64) -> Option<[f64; 4]> {
    let (nx, ny) = line.normal();
    let mut pts: Vec<(f64, f64)> = Vec::with_capacity(4);
    let (xm, ym) = (w - 1.0, h - 1.0);
    if ny.abs() > 1e-12 {
        for x in [0.0, xm] {
            let y = (line.rho - nx * x) / ny;
            if (0.0..=ym).contains(&y) {
                pts.push((x, y));
            }
        }
    }
    if nx.abs() > 1e-12 {
        for y in [0.0, ym] {
            let x = (line.rho - ny * y) / nx;
            if (0.0..=xm).contains(&x) {
                pts.push((x, y));
            }
        }
    }
    // The two points farthest apart (a corner can be met twice).
    let mut best: Option<(f64, [f64; 4])> = None;
    for (i, a) in pts.iter().enumerate() {
        for b in &pts[i + 1..] {
            let d = (a.0 - b.0).hypot(a.1 - b.1);
            if best.map_or(true, |p| d > p.0) {
                best = Some((d, [a.0, a.1, b.0, b.1]));
            }
        }
    }
    best.map(|b| b.1)
}

/// Locates the conductor in a grey image. The band locator's best band (two long parallel
/// silhouettes), when wider than the thin locator's widest bar, is judged by the thin locator's line test at the band's own width and kept when
/// it is significant and holds along its length at least as well as the best thin line;
/// otherwise the thin line, if any.
pub fn locate(grey: &Mat, locate_width_px: i32) -> Result<Option<Located>, crate::measure::MeasureError> {
    let mut thin = ThinLocator::default();
    let line = thin.locate(grey)?;
    let mut bands = Hypotheses::new();
    let band = match Locator::default().locate(grey, locate_width_px, &mut bands) {
        Ok(()) => {
            bands.first().copied()
        }
        Err(crate::measure::MeasureError::ConductorNotFound) => None,
        Err(e) => return Err(e),
    };
    // A band no wider than the thin locator's widest bar is one of its lines: its scales cover it.
    let widest_thin_px = 2.0 * 3f64.sqrt() * RIDGE_SIGMAS_PX[RIDGE_SIGMAS_PX.len() - 1];
    if let Some(b) = band.filter(|b| 2.0 * b.half_width_px > widest_thin_px) {
        if let Some((frac, z)) = thin.judge(grey, &b.axis, 2.0 * b.half_width_px)? {
            if z >= MIN_SIGNIFICANCE && line.map_or(true, |t| frac >= t.consistency) {
                return Ok(Some(Located::Band(b)));
            }
        }
    }
    Ok(line.map(Located::Thin))
}

/// Locates and prints.
pub fn run(args: &LocateArgs) -> Result<(), super::CliError> {
    let input = super::CliError::Input;
    let internal = |e: crate::measure::MeasureError| super::CliError::Internal(e.to_string());
    let colour = crate::image::read(&args.image, crate::image::Mode::Colour).map_err(|e| input(e.to_string()))?;
    if colour.rows() < 16 || colour.cols() < 16 {
        return Err(input(format!("{}: {}x{} px is too small to locate a line in (16x16 at least)", args.image.display(), colour.cols(), colour.rows())));
    }
    let mut grey = Mat::default();
    imgproc::cvt_color(&colour, &mut grey, imgproc::COLOR_BGR2GRAY, 0).map_err(|e| super::CliError::Internal(e.to_string()))?;
    let found = locate(&grey, args.locate_width_px).map_err(internal)?;
    let (w, h) = (f64::from(grey.cols()), f64::from(grey.rows()));
    let (axis, edges) = match found {
        Some(Located::Band(b)) => (Some(b.axis), Some((b.edge_a, b.edge_b))),
        Some(Located::Thin(t)) => (Some(t.line), None),
        None => (None, None),
    };
    if let Some(out) = &args.annotate {
        let mut img = colour.clone();
        let draw = |img: &mut Mat, l: &Line, c: Scalar| -> opencv::Result<()> {
            if let Some(s) = segment(l, w, h) {
                imgproc::line(img, Point::new(s[0].round() as i32, s[1].round() as i32), Point::new(s[2].round() as i32, s[3].round() as i32), c, 1, imgproc::LINE_AA, 0)?;
            }
            Ok(())
        };
        let paint = |img: &mut Mat| -> opencv::Result<()> {
            if let Some((a, b)) = &edges {
                draw(img, a, Scalar::new(40.0, 40.0, 230.0, 0.0))?;
                draw(img, b, Scalar::new(40.0, 40.0, 230.0, 0.0))?;
            }
            if let Some(a) = &axis {
                draw(img, a, Scalar::new(0.0, 220.0, 255.0, 0.0))?;
            }
            Ok(())
        };
        paint(&mut img).map_err(|e| super::CliError::Internal(e.to_string()))?;
        crate::image::write_png(out, &img).map_err(|e| input(e.to_string()))?;
    }
    let kind = match found {
        Some(Located::Band(_)) => Some("band"),
        Some(Located::Thin(_)) => Some("thin"),
        None => None,
    };
    let axis_pts = axis.and_then(|a| segment(&a, w, h));
    if args.json {
        let edges_json = edges.and_then(|(a, b)| Some([segment(&a, w, h)?, segment(&b, w, h)?]));
        let mut v = serde_json::json!({
            "found": axis_pts.is_some(),
            "kind": kind,
            "axis": axis_pts,
            "edges": edges_json,
            "width_px": grey.cols(),
            "height_px": grey.rows(),
        });
        if let (Some(o), Some(Located::Thin(t))) = (v.as_object_mut(), found) {
            o.insert("line_width_px".into(), t.width_px.into());
            o.insert("consistency".into(), t.consistency.into());
            o.insert("significance".into(), t.significance.into());
        } else if let (Some(o), Some(Located::Band(b))) = (v.as_object_mut(), found) {
            o.insert("line_width_px".into(), (2.0 * b.half_width_px).into());
        }
        println!("{v}");
    } else {
        match (kind, axis_pts) {
            (Some(k), Some(a)) => println!("{k}: axis from ({:.1}, {:.1}) to ({:.1}, {:.1})", a[0], a[1], a[2], a[3]),
            _ => println!("no conductor found"),
        }
    }
    Ok(())
}
