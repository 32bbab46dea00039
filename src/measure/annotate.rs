//! The annotated picture of one measurement: both rectified images side by side, the texture
//! matches, the fitted silhouettes and axis, a second outline beyond a silhouette where one stands
//! out, and the numbers.

use super::locate::Line;
use super::{Details, MeasureError, Measurement};
use opencv::core::{Mat, Point, Scalar, Vector};
use opencv::imgproc::{self, FONT_HERSHEY_SIMPLEX, LINE_AA};
use opencv::prelude::*;

/// Most matches drawn (evenly sampled), so the picture stays readable.
pub const MAX_MATCHES_DRAWN: usize = 150;

fn to_bgr(src: &Mat) -> Result<Mat, MeasureError> {
    let mut out = Mat::default();
    if src.channels() == 1 {
        imgproc::cvt_color(src, &mut out, imgproc::COLOR_GRAY2BGR, 0)?;
    } else {
        src.copy_to(&mut out)?;
    }
    Ok(out)
}

/// The two ends of `line` where it leaves a `w`×`h` image, shifted right by `dx`.
fn ends(line: &Line, w: i32, h: i32, dx: i32) -> (Point, Point) {
    let (nx, ny) = line.normal();
    let pt = |x: f64, y: f64| Point::new(x.round() as i32 + dx, y.round() as i32);
    if ny.abs() >= nx.abs() {
        let y = |x: f64| (line.rho - nx * x) / ny;
        (pt(0.0, y(0.0)), pt(f64::from(w - 1), y(f64::from(w - 1))))
    } else {
        let x = |y: f64| (line.rho - ny * y) / nx;
        (pt(x(0.0), 0.0), pt(x(f64::from(h - 1)), f64::from(h - 1)))
    }
}

/// Draws the measurement over the rectified pair; returns the side-by-side picture.
pub fn side_by_side(left: &Mat, right: &Mat, details: &Details, m: &Measurement) -> Result<Mat, MeasureError> {
    side_by_side_at(left, right, details, m, None)
}

/// As [`side_by_side`] over the full rectified frames when the measurement ran in the `window`
/// (x, y, width, height px) of them (`measure --roi`): everything found is shifted by the
/// window's origin, and the window is outlined in both images.
pub fn side_by_side_at(left: &Mat, right: &Mat, details: &Details, m: &Measurement, window: Option<(i32, i32, i32, i32)>) -> Result<Mat, MeasureError> {
    let (l, r) = (to_bgr(left)?, to_bgr(right)?);
    let mut pair = Vector::<Mat>::new();
    pair.push(l);
    pair.push(r);
    let mut img = Mat::default();
    opencv::core::hconcat(&pair, &mut img)?;
    let (w, h) = (left.cols(), left.rows());
    let (green, red, yellow, cyan) = (Scalar::new(60.0, 200.0, 60.0, 0.0), Scalar::new(40.0, 40.0, 230.0, 0.0), Scalar::new(0.0, 220.0, 255.0, 0.0), Scalar::new(230.0, 200.0, 0.0, 0.0));
    let (ox, oy) = window.map_or((0, 0), |w| (w.0, w.1));
    let (fx, fy) = (f64::from(ox), f64::from(oy));
    // A window line n·p = ρ is n·(p − o) = ρ in the frame: ρ grows by n·o.
    let shift = |l: &Line| Line { theta: l.theta, rho: l.rho + l.normal().0 * fx + l.normal().1 * fy };
    let step = (details.texture.len() / MAX_MATCHES_DRAWN).max(1);
    for (i, (mt, _)) in details.texture.iter().step_by(step).enumerate() {
        let a = Point::new(mt[0].round() as i32 + ox, mt[1].round() as i32 + oy);
        let b = Point::new(mt[2].round() as i32 + w + ox, mt[3].round() as i32 + oy);
        imgproc::circle(&mut img, a, 2, green, 1, LINE_AA, 0)?;
        imgproc::circle(&mut img, b, 2, green, 1, LINE_AA, 0)?;
        // A few connecting lines show the correspondence without hiding the image.
        if i % 10 == 0 {
            imgproc::line(&mut img, a, b, green, 1, LINE_AA, 0)?;
        }
    }
    if let Some((sl, sr)) = &details.silhouettes {
        for (sil, dx) in [(sl, 0), (sr, w)] {
            for e in [&sil.a, &sil.b] {
                let (p, q) = ends(&shift(&e.line), w, h, dx);
                imgproc::line(&mut img, p, q, red, 1, LINE_AA, 0)?;
            }
        }
    }
    // A second outline beyond a silhouette (`verify::outline`), where one stands out: magenta,
    // parallel to its edge at its distance in the middle of the stations.
    if let (Some((sl, sr)), Some(checks)) = (&details.silhouettes, &details.checks) {
        let magenta = Scalar::new(230.0, 60.0, 230.0, 0.0);
        for (i, (sil, dx)) in [(sl, 0), (sl, 0), (sr, w), (sr, w)].into_iter().enumerate() {
            let (edge, other) = if i % 2 == 0 { (&sil.a, &sil.b) } else { (&sil.b, &sil.a) };
            if let Some(b) = checks.beyond[i].filter(|b| b.t.abs() >= super::verify::outline::MIN_T) {
                let line = Line { rho: edge.line.rho + edge.line.outward_from(&other.line) * b.distance_px, ..edge.line };
                let (p, q) = ends(&shift(&line), w, h, dx);
                imgproc::line(&mut img, p, q, magenta, 1, LINE_AA, 0)?;
            }
        }
    }
    if let Some((bl, br)) = &details.bands {
        for (band, dx) in [(bl, 0), (br, w)] {
            let (p, q) = ends(&shift(&band.axis), w, h, dx);
            imgproc::line(&mut img, p, q, yellow, 1, LINE_AA, 0)?;
        }
    }
    if let Some((_, _, ww, wh)) = window {
        for dx in [0, w] {
            imgproc::rectangle(&mut img, opencv::core::Rect::new(ox + dx, oy, ww, wh), cyan, 1, LINE_AA, 0)?;
        }
    }
    let text = [
        format!("D {:.2} +/- {:.2} mm   t {:.2} mm   w {:.3} kg/m   distance {:.3} m", m.diameter_mm, m.diameter_sigma_mm, m.radial_thickness_mm, m.ice_load_kg_per_m, m.distance_m),
        format!("quality {:?} ({:?})   {} matches, {} stations", m.quality, m.reason, m.matches_used, m.stations_used),
    ];
    for (i, t) in text.iter().enumerate() {
        let org = Point::new(12, 30 + 30 * i as i32);
        imgproc::put_text(&mut img, t, org, FONT_HERSHEY_SIMPLEX, 0.8, Scalar::all(0.0), 4, LINE_AA, false)?;
        imgproc::put_text(&mut img, t, org, FONT_HERSHEY_SIMPLEX, 0.8, cyan, 2, LINE_AA, false)?;
    }
    Ok(img)
}
