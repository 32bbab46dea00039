//! `event.png`: thickness over time — the truth, each raw answer coloured by quality with its σ
//! bar (crossed out when the alarm did not use it), the filtered value, the thresholds, and the
//! alarm and ice levels as bands underneath. Drawn with OpenCV imgproc, written by `crate::image`.

use super::event::EventRow;
use super::EvalError;
use opencv::core::{self, Mat, Point, Rect, Scalar};
use opencv::imgproc;
use std::path::Path;

const W: i32 = 1200;
const H: i32 = 640;
const LEFT: i32 = 70;
const RIGHT: i32 = 20;
const TOP: i32 = 40;
/// Room under the plot for the two level bands and the time axis.
const BOTTOM: i32 = 110;
const BAND: i32 = 18;

fn bgr(b: f64, g: f64, r: f64) -> Scalar {
    Scalar::new(b, g, r, 0.0)
}

fn text(img: &mut Mat, s: &str, x: i32, y: i32, scale: f64, colour: Scalar) -> Result<(), EvalError> {
    imgproc::put_text(img, s, Point::new(x, y), imgproc::FONT_HERSHEY_SIMPLEX, scale, colour, 1, imgproc::LINE_AA, false)?;
    Ok(())
}

fn line(img: &mut Mat, a: Point, b: Point, colour: Scalar, width: i32) -> Result<(), EvalError> {
    imgproc::line(img, a, b, colour, width, imgproc::LINE_AA, 0)?;
    Ok(())
}

/// Colour of a level code: 0 normal, 1 warning, 2 alarm, 3 fault.
fn level_colour(code: u16) -> Scalar {
    match code {
        0 => bgr(200.0, 230.0, 200.0),
        1 => bgr(60.0, 200.0, 255.0),
        2 => bgr(60.0, 60.0, 230.0),
        _ => bgr(150.0, 150.0, 150.0),
    }
}

fn dashed(img: &mut Mat, y: i32, x0: i32, x1: i32, colour: Scalar) -> Result<(), EvalError> {
    let mut x = x0;
    while x < x1 {
        line(img, Point::new(x, y), Point::new((x + 10).min(x1), y), colour, 2)?;
        x += 18;
    }
    Ok(())
}

/// Draws the event's picture into `path`.
pub fn plot(path: &Path, title: &str, rows: &[EventRow]) -> Result<(), EvalError> {
    let mut img = Mat::new_rows_cols_with_default(H, W, core::CV_8UC3, Scalar::all(255.0))?;
    let (black, grey) = (Scalar::all(0.0), Scalar::all(215.0));
    let (pw, ph) = (W - LEFT - RIGHT, H - TOP - BOTTOM);
    let t_end_h = rows.iter().map(|r| r.time_s / 3600.0).fold(0.0, f64::max).max(1e-6);
    let (warning, alarm) = rows.last().map_or((6.4, 10.2), |r| (r.warning_mm, r.alarm_mm));
    // The y range covers truth, filtered and thresholds; raw answers beyond it are clipped at the edge.
    let mut ymax = alarm * 1.25;
    for r in rows {
        for v in [r.truth_t_mm, r.filtered_t_mm].into_iter().flatten() {
            ymax = ymax.max(v * 1.1);
        }
    }
    let ymin = -2.0;
    let px = |h: f64| LEFT + ((h / t_end_h) * f64::from(pw)).round() as i32;
    let py = |v: f64| TOP + ph - (((v - ymin) / (ymax - ymin)).clamp(0.0, 1.0) * f64::from(ph)).round() as i32;
    let step = if ymax > 30.0 { 10.0 } else if ymax > 12.0 { 5.0 } else { 2.0 };
    let mut v = 0.0;
    while v <= ymax {
        line(&mut img, Point::new(LEFT, py(v)), Point::new(LEFT + pw, py(v)), grey, 1)?;
        text(&mut img, &format!("{v:.0}"), LEFT - 30, py(v) + 5, 0.45, black)?;
        v += step;
    }
    let hstep = if t_end_h > 12.0 { 2.0 } else { 1.0 };
    let mut h = 0.0;
    while h <= t_end_h + 1e-9 {
        line(&mut img, Point::new(px(h), TOP), Point::new(px(h), TOP + ph), grey, 1)?;
        text(&mut img, &format!("{h:.0}"), px(h) - 5, H - 22, 0.45, black)?;
        h += hstep;
    }
    text(&mut img, "time (h)", LEFT + pw / 2 - 30, H - 5, 0.5, black)?;
    text(&mut img, "radial ice (mm)", 5, TOP - 12, 0.5, black)?;
    text(&mut img, title, LEFT + 150, TOP - 12, 0.55, black)?;
    dashed(&mut img, py(warning), LEFT, LEFT + pw, bgr(0.0, 160.0, 255.0))?;
    dashed(&mut img, py(alarm), LEFT, LEFT + pw, bgr(0.0, 0.0, 220.0))?;
    // Raw answers with their σ bars: ok green, degraded orange; crossed when not used.
    for r in rows {
        let (Some(t), Some(s)) = (r.t_mm, r.t_sigma_mm) else { continue };
        let c = if r.quality == "ok" { bgr(40.0, 160.0, 40.0) } else { bgr(0.0, 140.0, 255.0) };
        let x = px(r.time_s / 3600.0);
        line(&mut img, Point::new(x, py(t - s)), Point::new(x, py(t + s)), c, 1)?;
        imgproc::circle(&mut img, Point::new(x, py(t)), 3, c, -1, imgproc::LINE_AA, 0)?;
        if !r.answer_used() {
            let y = py(t);
            line(&mut img, Point::new(x - 5, y - 5), Point::new(x + 5, y + 5), bgr(0.0, 0.0, 160.0), 2)?;
            line(&mut img, Point::new(x - 5, y + 5), Point::new(x + 5, y - 5), bgr(0.0, 0.0, 160.0), 2)?;
        }
    }
    // Truth (black) and filtered (blue) as lines.
    for (pick, colour, width) in [(&(|r: &EventRow| r.truth_t_mm) as &dyn Fn(&EventRow) -> Option<f64>, black, 2), (&|r: &EventRow| r.filtered_t_mm, bgr(200.0, 80.0, 0.0), 2)] {
        let mut prev: Option<Point> = None;
        for r in rows {
            match pick(r) {
                Some(v) => {
                    let p = Point::new(px(r.time_s / 3600.0), py(v));
                    if let Some(q) = prev {
                        line(&mut img, q, p, colour, width)?;
                    }
                    prev = Some(p);
                }
                None => prev = None,
            }
        }
    }
    imgproc::rectangle(&mut img, Rect::new(LEFT, TOP, pw, ph), black, 1, imgproc::LINE_8, 0)?;
    // Level bands: alarm_level (with latch and fault) above ice_level.
    let dt_h = rows.first().map_or(0.1, |r| r.interval_s / 3600.0);
    for (k, (label, pick)) in [("alarm_level", &(|r: &EventRow| r.alarm_level) as &dyn Fn(&EventRow) -> u16), ("ice_level", &|r: &EventRow| r.ice_level)].iter().enumerate() {
        let y = TOP + ph + 8 + k as i32 * (BAND + 4);
        for r in rows {
            let h0 = r.time_s / 3600.0;
            let (x0, x1) = (px(h0), px((h0 + dt_h).min(t_end_h)).max(px(h0) + 1));
            imgproc::rectangle(&mut img, Rect::new(x0, y, (x1 - x0).max(1), BAND), level_colour(pick(r)), -1, imgproc::LINE_8, 0)?;
            if k == 0 && r.loop_stale {
                // loop_stale: a black bar through the alarm_level band.
                imgproc::rectangle(&mut img, Rect::new(x0, y + BAND / 2 - 2, (x1 - x0).max(1), 4), black, -1, imgproc::LINE_8, 0)?;
            }
        }
        text(&mut img, label, 2, y + 13, 0.4, black)?;
    }
    // Legend.
    let lx = LEFT + 10;
    let items: [(&str, Scalar); 8] = [
        ("truth", black),
        ("filtered", bgr(200.0, 80.0, 0.0)),
        ("raw ok", bgr(40.0, 160.0, 40.0)),
        ("raw degraded", bgr(0.0, 140.0, 255.0)),
        ("x not used", bgr(0.0, 0.0, 160.0)),
        ("warning/alarm thr.", bgr(0.0, 0.0, 220.0)),
        ("bands: normal warning alarm fault", level_colour(1)),
        ("bar in alarm_level: loop_stale", black),
    ];
    for (i, (name, c)) in items.iter().enumerate().filter(|(_, (n, _))| !n.is_empty()) {
        let y = TOP + 18 + 18 * i as i32;
        line(&mut img, Point::new(lx, y - 4), Point::new(lx + 20, y - 4), *c, 3)?;
        text(&mut img, name, lx + 26, y, 0.42, black)?;
    }
    Ok(crate::image::write_png(path, &img)?)
}
