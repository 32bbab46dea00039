//! Figures drawn by the program itself with OpenCV: per-pair precision, recall, F1 and time for
//! every method (the paper's Figures 5–8), and left|right images annotated with key points and
//! kept matches (the paper's Tables 2–3).

use super::report::EvalReport;
use super::run::Pair;
use super::{EvalError, GroundTruth, TOLERANCE_PX};
use crate::pipeline::MatchResult;
use opencv::core::{self, Mat, Point, Rect, Scalar, Size, Vector};
use opencv::imgproc;
use opencv::prelude::*;
use std::path::Path;

/// Line colours (BGR) per method, in table order.
const COLOURS: [(f64, f64, f64); 5] = [(200.0, 80.0, 0.0), (0.0, 140.0, 255.0), (160.0, 0.0, 160.0), (0.0, 0.0, 220.0), (0.0, 160.0, 0.0)];

const W: i32 = 960;
const H: i32 = 540;
const LEFT: i32 = 70;
const RIGHT: i32 = 170;
const TOP: i32 = 40;
const BOTTOM: i32 = 60;

fn text(img: &mut Mat, s: &str, x: i32, y: i32, scale: f64, colour: Scalar) -> Result<(), EvalError> {
    imgproc::put_text(img, s, Point::new(x, y), imgproc::FONT_HERSHEY_SIMPLEX, scale, colour, 1, imgproc::LINE_AA, false)?;
    Ok(())
}

fn write_png(path: &Path, img: &Mat) -> Result<(), EvalError> {
    Ok(crate::image::write_png(path, img)?)
}

/// One chart: a line per method over the pairs.
fn chart(report: &EvalReport, title: &str, value: &dyn Fn(&super::PairOutcome) -> f64, unit_max: Option<f64>, path: &Path) -> Result<(), EvalError> {
    let mut img = Mat::new_rows_cols_with_default(H, W, core::CV_8UC3, Scalar::all(255.0))?;
    let black = Scalar::all(0.0);
    let grey = Scalar::all(200.0);
    let pairs: Vec<String> = {
        let mut v: Vec<String> = Vec::new();
        for o in &report.pairs {
            if !v.contains(&o.pair) {
                v.push(o.pair.clone());
            }
        }
        v
    };
    let ymax = unit_max.unwrap_or_else(|| report.pairs.iter().map(value).fold(0.0, f64::max).max(1e-9) * 1.1);
    let (pw, ph) = (W - LEFT - RIGHT, H - TOP - BOTTOM);
    let px = |i: usize| LEFT + if pairs.len() > 1 { (i as f64 * pw as f64 / (pairs.len() - 1) as f64) as i32 } else { pw / 2 };
    let py = |v: f64| TOP + ph - ((v / ymax).clamp(0.0, 1.0) * ph as f64) as i32;
    for k in 0..=5 {
        let v = ymax * k as f64 / 5.0;
        imgproc::line(&mut img, Point::new(LEFT, py(v)), Point::new(LEFT + pw, py(v)), grey, 1, imgproc::LINE_8, 0)?;
        text(&mut img, &format!("{v:.2}"), 8, py(v) + 5, 0.45, black)?;
    }
    imgproc::rectangle(&mut img, Rect::new(LEFT, TOP, pw, ph), black, 1, imgproc::LINE_8, 0)?;
    for (i, _) in pairs.iter().enumerate() {
        text(&mut img, &format!("{}", i + 1), px(i) - 4, TOP + ph + 20, 0.4, black)?;
    }
    text(&mut img, "pair", LEFT + pw / 2 - 15, H - 15, 0.5, black)?;
    text(&mut img, title, LEFT, 25, 0.65, black)?;
    for (mi, s) in report.summary.iter().enumerate() {
        let (b, g, r) = COLOURS[mi % COLOURS.len()];
        let c = Scalar::new(b, g, r, 0.0);
        let mut prev: Option<Point> = None;
        for (i, name) in pairs.iter().enumerate() {
            let Some(o) = report.pairs.iter().find(|o| &o.pair == name && o.method == s.method) else { continue };
            let p = Point::new(px(i), py(value(o)));
            if let Some(q) = prev {
                imgproc::line(&mut img, q, p, c, 2, imgproc::LINE_AA, 0)?;
            }
            imgproc::circle(&mut img, p, 4, c, -1, imgproc::LINE_AA, 0)?;
            prev = Some(p);
        }
        let ly = TOP + 20 + 24 * mi as i32;
        imgproc::line(&mut img, Point::new(W - RIGHT + 15, ly - 5), Point::new(W - RIGHT + 45, ly - 5), c, 3, imgproc::LINE_AA, 0)?;
        text(&mut img, s.method.name(), W - RIGHT + 52, ly, 0.5, black)?;
    }
    write_png(path, &img)
}

/// Writes `precision.png`, `recall.png`, `f1.png` and `time.png` into `dir`.
pub fn charts(report: &EvalReport, dir: &Path) -> Result<(), EvalError> {
    chart(report, "precision per pair (TP within 2 px)", &|o| o.score.precision, Some(1.0), &dir.join("precision.png"))?;
    chart(report, "recall per pair", &|o| o.score.recall, Some(1.0), &dir.join("recall.png"))?;
    chart(report, "F1 per pair", &|o| o.score.f1, Some(1.0), &dir.join("f1.png"))?;
    chart(report, "time per pair (ms)", &|o| o.timings.total_ms, None, &dir.join("time.png"))
}

/// Left|right side by side at half size: key points (yellow), true kept matches (green), false
/// kept matches (red).
pub fn annotated(pair: &Pair, result: &MatchResult, path: &Path) -> Result<(), EvalError> {
    let s = 0.5;
    let mut both = Vector::<Mat>::new();
    for img in [&pair.left, &pair.right] {
        let mut small = Mat::default();
        imgproc::resize(img, &mut small, Size::new(0, 0), s, s, imgproc::INTER_AREA)?;
        both.push(small);
    }
    let mut canvas = Mat::default();
    core::hconcat(&both, &mut canvas)?;
    let off = both.get(0)?.cols();
    let pt = |p: [f64; 2], dx: i32| Point::new((p[0] * s) as i32 + dx, (p[1] * s) as i32);
    let yellow = Scalar::new(0.0, 220.0, 255.0, 0.0);
    for p in &result.keypoints_left {
        imgproc::circle(&mut canvas, pt(*p, 0), 2, yellow, 1, imgproc::LINE_8, 0)?;
    }
    for p in &result.keypoints_right {
        imgproc::circle(&mut canvas, pt(*p, off), 2, yellow, 1, imgproc::LINE_8, 0)?;
    }
    let truth: &dyn GroundTruth = pair.truth.as_ref();
    for m in result.matches.iter().filter(|m| m.inlier) {
        let ok = truth.correspond(m.left[0], m.left[1]).is_some_and(|(x, y)| (m.right[0] - x).hypot(m.right[1] - y) <= TOLERANCE_PX);
        let c = if ok { Scalar::new(0.0, 200.0, 0.0, 0.0) } else { Scalar::new(0.0, 0.0, 255.0, 0.0) };
        imgproc::line(&mut canvas, pt(m.left, 0), pt(m.right, off), c, 1, imgproc::LINE_AA, 0)?;
    }
    let label = format!("{} {}: {} key points left, {} right, {} kept", pair.name, result.method.map(|m| m.name()).unwrap_or("custom"), result.keypoints_left.len(), result.keypoints_right.len(), result.kept_count());
    text(&mut canvas, &label, 10, 24, 0.6, Scalar::new(255.0, 0.0, 0.0, 0.0))?;
    write_png(path, &canvas)
}
