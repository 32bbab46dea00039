//! Stereo calibration from chessboard pairs: corners, `stereoCalibrate`, and the checks a
//! technician reads (reprojection RMS, epipolar error, rectified row error, pairs rejected).

use super::{CalibError, StereoCalib};
use crate::stereo::camera::Camera;
use crate::stereo::Rectifier;
use opencv::calib3d;
use opencv::core::{Mat, Point2f, Point3f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::prelude::*;

/// The chessboard: inner corners per row and column, square size.
#[derive(Debug, Clone, Copy)]
pub struct BoardSpec {
    /// Inner corners along a row.
    pub cols: u32,
    /// Inner corners along a column.
    pub rows: u32,
    /// Square side (m).
    pub square_m: f64,
}

/// What a calibration found.
#[derive(Debug, Clone)]
pub struct CalibrationReport {
    /// The calibration (T in metres).
    pub calib: StereoCalib,
    /// RMS reprojection error of `stereoCalibrate` (px).
    pub rms_px: f64,
    /// Mean distance of corners from their epipolar lines, both images (px).
    pub epipolar_px: f64,
    /// Mean and largest |y_left − y_right| of the corners after rectification (px).
    pub rectified_rows_px: (f64, f64),
    /// Names of the pairs used.
    pub used: Vec<String>,
    /// Names of the pairs rejected, with why.
    pub rejected: Vec<(String, String)>,
}

fn cv(e: opencv::Error) -> CalibError {
    CalibError::Invalid { name: "calibration", message: e.to_string() }
}

fn corners(img: &Mat, spec: &BoardSpec, grey: &mut Mat) -> Result<Option<Vector<Point2f>>, CalibError> {
    if img.channels() == 1 {
        img.copy_to(grey).map_err(cv)?;
    } else {
        opencv::imgproc::cvt_color(img, grey, opencv::imgproc::COLOR_BGR2GRAY, 0).map_err(cv)?;
    }
    let mut pts = Vector::<Point2f>::new();
    let size = Size::new(spec.cols as i32, spec.rows as i32);
    let found = calib3d::find_chessboard_corners(grey, size, &mut pts, calib3d::CALIB_CB_ADAPTIVE_THRESH | calib3d::CALIB_CB_NORMALIZE_IMAGE).map_err(cv)?;
    if !found || pts.len() != (spec.cols * spec.rows) as usize {
        return Ok(None);
    }
    let crit = TermCriteria::new(TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32, 30, 0.01).map_err(cv)?;
    opencv::imgproc::corner_sub_pix(grey, &mut pts, Size::new(11, 11), Size::new(-1, -1), crit).map_err(cv)?;
    Ok(Some(pts))
}

fn read3(m: &Mat) -> Result<[[f64; 3]; 3], CalibError> {
    let mut o = [[0.0; 3]; 3];
    for (i, row) in o.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = *m.at_2d::<f64>(i as i32, j as i32).map_err(cv)?;
        }
    }
    Ok(o)
}

fn camera(k: &Mat, d: &Mat) -> Result<Camera, CalibError> {
    let k = read3(k)?;
    let mut dist = [0.0; 5];
    let dd = d.data_typed::<f64>().map_err(cv)?;
    for (o, v) in dist.iter_mut().zip(dd) {
        *o = *v;
    }
    Ok(Camera { fx: k[0][0], fy: k[1][1], cx: k[0][2], cy: k[1][2], dist })
}

/// Calibrates a stereo rig from named image pairs of a chessboard.
pub fn calibrate(pairs: &[(String, Mat, Mat)], spec: &BoardSpec) -> Result<CalibrationReport, CalibError> {
    let (mut obj, mut img_l, mut img_r) = (Vector::<Vector<Point3f>>::new(), Vector::<Vector<Point2f>>::new(), Vector::<Vector<Point2f>>::new());
    let mut used = Vec::new();
    let mut rejected = Vec::new();
    let mut grey = Mat::default();
    let mut size: Option<Size> = None;
    let board: Vector<Point3f> = (0..spec.rows).flat_map(|r| (0..spec.cols).map(move |c| Point3f::new((c as f64 * spec.square_m) as f32, (r as f64 * spec.square_m) as f32, 0.0))).collect();
    for (name, l, r) in pairs {
        let (sl, sr) = (l.size().map_err(cv)?, r.size().map_err(cv)?);
        if sl != sr {
            rejected.push((name.clone(), format!("left is {}x{}, right {}x{}", sl.width, sl.height, sr.width, sr.height)));
            continue;
        }
        if size.is_some_and(|s| s != sl) {
            rejected.push((name.clone(), "image size differs from the first pair".into()));
            continue;
        }
        let (cl, cr) = (corners(l, spec, &mut grey)?, corners(r, spec, &mut grey)?);
        match (cl, cr) {
            (Some(a), Some(b)) => {
                size = Some(sl);
                obj.push(board.clone());
                img_l.push(a);
                img_r.push(b);
                used.push(name.clone());
            }
            (None, _) => rejected.push((name.clone(), "chessboard not found in the left image".into())),
            (_, None) => rejected.push((name.clone(), "chessboard not found in the right image".into())),
        }
    }
    let size = size.ok_or(CalibError::Invalid { name: "calibration", message: "no pair shows the chessboard in both images".into() })?;
    if used.len() < 3 {
        return Err(CalibError::Invalid { name: "calibration", message: format!("only {} usable pairs (need at least 3)", used.len()) });
    }
    // Up to three rounds: a pair whose own reprojection error or rectified row error is far
    // above the others' (a blurred board, or left and right not taken at the same instant) is
    // dropped with that figure as the reason, and the rest recalibrated.
    loop {
        let fit = fit(&obj, &img_l, &img_r, size)?;
        let mut sorted = fit.view_px.clone();
        sorted.sort_by(f64::total_cmp);
        let view_median = sorted[sorted.len() / 2];
        let mut sorted = fit.pair_rows_px.clone();
        sorted.sort_by(f64::total_cmp);
        let rows_median = sorted[sorted.len() / 2];
        let bad: Vec<Option<String>> = (0..used.len())
            .map(|i| {
                if fit.view_px[i] > (2.5 * view_median).max(0.5) {
                    Some(format!("reprojection error {:.2} px, far above the median {view_median:.2} px", fit.view_px[i]))
                } else if fit.pair_rows_px[i] > (3.0 * rows_median).max(1.0) {
                    Some(format!("rectified corners up to {:.2} px off their row (median pair {rows_median:.2} px): left and right disagree", fit.pair_rows_px[i]))
                } else {
                    None
                }
            })
            .collect();
        let n_bad = bad.iter().filter(|b| b.is_some()).count();
        if n_bad == 0 || used.len() - n_bad < 3 || rejected.len() > pairs.len() / 3 {
            let rows_max = fit.pair_rows_px.iter().cloned().fold(0.0, f64::max);
            return Ok(CalibrationReport { calib: fit.calib, rms_px: fit.rms_px, epipolar_px: fit.epipolar_px, rectified_rows_px: (fit.rows_mean_px, rows_max), used, rejected });
        }
        let (mut o2, mut l2, mut r2, mut u2) = (Vector::new(), Vector::new(), Vector::new(), Vec::new());
        for (i, why) in bad.into_iter().enumerate() {
            match why {
                None => {
                    o2.push(obj.get(i).map_err(cv)?);
                    l2.push(img_l.get(i).map_err(cv)?);
                    r2.push(img_r.get(i).map_err(cv)?);
                    u2.push(used[i].clone());
                }
                Some(w) => rejected.push((used[i].clone(), w)),
            }
        }
        (obj, img_l, img_r, used) = (o2, l2, r2, u2);
    }
}

/// One calibration of a set of views, with per-view figures.
struct Fit {
    calib: StereoCalib,
    rms_px: f64,
    epipolar_px: f64,
    rows_mean_px: f64,
    /// Per view: the larger of the two cameras' reprojection errors (px).
    view_px: Vec<f64>,
    /// Per view: the largest rectified row difference of its corners (px).
    pair_rows_px: Vec<f64>,
}

fn fit(obj: &Vector<Vector<Point3f>>, img_l: &Vector<Vector<Point2f>>, img_r: &Vector<Vector<Point2f>>, size: Size) -> Result<Fit, CalibError> {
    let crit = TermCriteria::new(TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32, 100, 1e-6).map_err(cv)?;
    let (mut k1, mut d1, mut k2, mut d2) = (Mat::default(), Mat::default(), Mat::default(), Mat::default());
    let (mut r, mut t, mut e, mut f) = (Mat::default(), Mat::default(), Mat::default(), Mat::default());
    let (mut rv, mut tv) = (Vector::<Mat>::new(), Vector::<Mat>::new());
    calib3d::calibrate_camera(obj, img_l, size, &mut k1, &mut d1, &mut rv, &mut tv, 0, crit).map_err(cv)?;
    calib3d::calibrate_camera(obj, img_r, size, &mut k2, &mut d2, &mut rv, &mut tv, 0, crit).map_err(cv)?;
    let mut per_view = Mat::default();
    let rms = calib3d::stereo_calibrate_extended(obj, img_l, img_r, &mut k1, &mut d1, &mut k2, &mut d2, size, &mut r, &mut t, &mut e, &mut f, &mut per_view, calib3d::CALIB_USE_INTRINSIC_GUESS, crit).map_err(cv)?;
    let tt = t.data_typed::<f64>().map_err(cv)?;
    let calib = StereoCalib {
        width: size.width as u32,
        height: size.height as u32,
        left: camera(&k1, &d1)?,
        right: camera(&k2, &d2)?,
        r: read3(&r)?,
        t: [tt[0], tt[1], tt[2]],
        rect: None,
    };
    calib.validate()?;
    let rect = Rectifier::new(&calib, calib.width, calib.height).map_err(|e| CalibError::Invalid { name: "calibration", message: e.to_string() })?;
    let (mut epi_sum, mut epi_n, mut row_sum, mut row_n) = (0.0, 0usize, 0.0, 0usize);
    let (mut view_px, mut pair_rows_px) = (Vec::new(), Vec::new());
    for (i, (a, b)) in img_l.iter().zip(img_r.iter()).enumerate() {
        view_px.push(per_view.at_2d::<f64>(i as i32, 0).copied().unwrap_or(0.0).max(per_view.at_2d::<f64>(i as i32, 1).copied().unwrap_or(0.0)));
        // Epipolar distances on undistorted corners, as OpenCV's stereo_calib sample reports them.
        let (mut ua, mut ub, mut la, mut lb) = (Mat::default(), Mat::default(), Mat::default(), Mat::default());
        calib3d::undistort_points(&a, &mut ua, &k1, &d1, &opencv::core::no_array(), &k1).map_err(cv)?;
        calib3d::undistort_points(&b, &mut ub, &k2, &d2, &opencv::core::no_array(), &k2).map_err(cv)?;
        calib3d::compute_correspond_epilines(&ua, 1, &f, &mut la).map_err(cv)?;
        calib3d::compute_correspond_epilines(&ub, 2, &f, &mut lb).map_err(cv)?;
        let (pa, pb) = (ua.data_typed::<Point2f>().map_err(cv)?, ub.data_typed::<Point2f>().map_err(cv)?);
        let (ea, eb) = (la.data_typed::<opencv::core::Vec3f>().map_err(cv)?, lb.data_typed::<opencv::core::Vec3f>().map_err(cv)?);
        for j in 0..pa.len().min(pb.len()) {
            epi_sum += (pa[j].x * eb[j][0] + pa[j].y * eb[j][1] + eb[j][2]).abs() as f64 + (pb[j].x * ea[j][0] + pb[j].y * ea[j][1] + ea[j][2]).abs() as f64;
            epi_n += 2;
        }
        // Across the epipolar lines after rectification: rows side by side, columns stacked.
        let mut worst: f64 = 0.0;
        for (p, q) in a.iter().zip(b.iter()) {
            let l = rect.left_to_rectified(p.x as f64, p.y as f64);
            let r = rect.right_to_rectified(q.x as f64, q.y as f64);
            let d = if rect.is_vertical() { (l.0 - r.0).abs() } else { (l.1 - r.1).abs() };
            row_sum += d;
            row_n += 1;
            worst = worst.max(d);
        }
        pair_rows_px.push(worst);
    }
    Ok(Fit { calib, rms_px: rms, epipolar_px: epi_sum / epi_n.max(1) as f64, rows_mean_px: row_sum / row_n.max(1) as f64, view_px, pair_rows_px })
}
