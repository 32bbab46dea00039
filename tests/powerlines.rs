//! Conductor localization on real, cluttered UAV photographs of (un-iced) power lines that no one
//! here made (PLD-UAV, urban set: `../shared/data/power-lines/PLDU`), against the dataset's
//! line-boundary masks: issue 4 asks that in at least 80 % of the images the located axis lies
//! within 3 px of a ground-truth line over at least 90 % of its length. The lines there are 2 to
//! 15 px wide, so the stage is the thin-line (ridge) locator, `icesight::measure::thin`.

use icesight::measure::thin::ThinLocator;
use opencv::core::{Mat, Scalar};
use opencv::prelude::*;

/// Fraction of `line` (inside the image) lying within `tol_px` of a boundary pixel of `gt`.
fn on_truth(line: &icesight::measure::locate::Line, gt: &Mat, tol_px: f32) -> f64 {
    let mut inv = Mat::default();
    opencv::core::compare(gt, &Scalar::all(127.0), &mut inv, opencv::core::CMP_LE).unwrap();
    let mut dist = Mat::default();
    opencv::imgproc::distance_transform(&inv, &mut dist, opencv::imgproc::DIST_L2, 3, opencv::core::CV_32F).unwrap();
    let (w, h) = (f64::from(gt.cols()), f64::from(gt.rows()));
    let (nx, ny) = line.normal();
    let (tx, ty) = line.direction();
    let (x0, y0) = (line.rho * nx, line.rho * ny);
    let (mut on, mut total) = (0, 0);
    let mut s = -(w + h);
    while s < w + h {
        let (x, y) = (x0 + s * tx, y0 + s * ty);
        s += 2.0;
        if x < 0.0 || y < 0.0 || x > w - 1.0 || y > h - 1.0 {
            continue;
        }
        total += 1;
        if *dist.at_2d::<f32>(y.round() as i32, x.round() as i32).unwrap() <= tol_px {
            on += 1;
        }
    }
    if total == 0 { 0.0 } else { f64::from(on) / f64::from(total) }
}

#[test]
fn located_axis_follows_a_real_power_line_in_most_photographs() {
    let Some(data) = crate::common::shared_data("located_axis_follows_a_real_power_line_in_most_photographs") else { return };
    let dir = data.join("power-lines").join("PLDU");
    let mut names: Vec<String> = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()?.file_name().into_string().ok()).filter(|n| n.ends_with("_gt.png")).map(|n| n.trim_end_matches("_gt.png").to_string()).collect();
    names.sort();
    assert!(names.len() >= 20, "the 20 PLDU images with their masks");
    let mut locator = ThinLocator::default();
    let mut good = 0;
    for n in &names {
        let read = |f: String| icesight::image::read(dir.join(f), icesight::image::Mode::Grey).unwrap();
        let grey = read(format!("{n}.jpg"));
        let gt = read(format!("{n}_gt.png"));
        let found = locator.locate(&grey).expect("locates");
        let frac = found.map_or(0.0, |t| on_truth(&t.line, &gt, 3.0));
        eprintln!("PLDU {n}: {:.2} of the axis within 3 px of a true line ({found:?})", frac);
        if frac >= 0.9 {
            good += 1;
        }
    }
    eprintln!("PLDU: {good} of {} images located", names.len());
    assert!(good * 10 >= names.len() * 8, "located in {good} of {} images (80 % needed)", names.len());
}
