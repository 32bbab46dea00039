//! Thin conductors: a line a few pixels wide (a bare or lightly iced conductor far away, a UAV
//! photograph) has no two resolvable silhouettes for the band locator ([`super::locate`]); it is
//! found as a ridge, a straight strip darker or brighter than both its sides along its length.
//!
//! Ridges at three widths (black-hat and top-hat with 7, 13 and 21 px discs) are thresholded at
//! their 97th percentile and give Hough candidates; each candidate is checked at stations every
//! 4 px across the image at several half widths: the centre must differ from both sides by more
//! than [`MIN_CONTRAST`] grey levels, and by more than half the difference between the sides (a
//! step edge is not a ridge), with one sign. Among the candidates consistent at
//! [`CONSISTENT_FRACTION`] of their stations or more, the sharpest (median contrast per pixel of
//! width) wins; below that, the most consistent.

use super::locate::{Gray, Line};
use super::MeasureError;
use opencv::core::{Mat, Point, Size, Vec2f, Vector};
use opencv::imgproc;
use opencv::prelude::*;

/// Disc diameters of the ridge filters (px).
pub const RIDGE_SIZES_PX: [i32; 3] = [7, 13, 21];
/// Half widths tried when checking a candidate (px).
const HALF_WIDTHS_PX: [f64; 5] = [1.0, 2.0, 3.0, 4.0, 6.0];
/// Smallest ridge contrast at a station (grey levels).
pub const MIN_CONTRAST: f64 = 6.0;
/// Stations that must agree for a candidate to count as consistent.
pub const CONSISTENT_FRACTION: f64 = 0.8;
/// Hough candidates kept per ridge image.
const CANDIDATES_PER_MAP: usize = 8;
/// Station spacing along a candidate (px).
const STATION_STEP_PX: f64 = 4.0;

/// A thin line found in one image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThinLine {
    /// The line (its axis).
    pub line: Line,
    /// Full width at which it was checked (px).
    pub width_px: f64,
    /// Fraction of stations where it is a ridge.
    pub consistency: f64,
    /// Median signed contrast (grey levels; negative: darker than its sides).
    pub contrast: f64,
}

/// The detector with its buffers, reused from one image to the next.
#[derive(Default)]
pub struct ThinLocator {
    blurred: Mat,
    ridge: Mat,
    binary: Mat,
    kernels: Vec<Mat>,
    lines: Vector<Vec2f>,
    contrasts: Vec<f64>,
}

/// The `q` quantile (0..1) of an 8-bit image, from its histogram.
fn quantile_u8(img: &Gray, q: f64) -> f64 {
    let mut hist = [0usize; 256];
    for &v in img.data {
        hist[v as usize] += 1;
    }
    let target = (q * img.data.len() as f64) as usize;
    let mut seen = 0;
    for (v, &n) in hist.iter().enumerate() {
        seen += n;
        if seen > target {
            return v as f64;
        }
    }
    255.0
}

impl ThinLocator {
    /// The most ridge-like long straight line in a grey image, or `None`.
    pub fn locate(&mut self, grey: &Mat) -> Result<Option<ThinLine>, MeasureError> {
        if grey.typ() != opencv::core::CV_8UC1 || grey.rows() < 16 || grey.cols() < 16 {
            return Err(MeasureError::Input("expected an 8-bit grey image of at least 16x16 px".into()));
        }
        imgproc::gaussian_blur(grey, &mut self.blurred, Size::new(3, 3), 0.0, 0.0, opencv::core::BORDER_DEFAULT)?;
        if self.kernels.is_empty() {
            for k in RIDGE_SIZES_PX {
                self.kernels.push(imgproc::get_structuring_element(imgproc::MORPH_ELLIPSE, Size::new(k, k), Point::new(-1, -1))?);
            }
        }
        let min_votes = (0.15 * grey.rows().min(grey.cols()) as f64) as i32;
        let mut best: Option<((f64, f64), ThinLine)> = None;
        for ki in 0..self.kernels.len() {
            for op in [imgproc::MORPH_BLACKHAT, imgproc::MORPH_TOPHAT] {
                imgproc::morphology_ex(&self.blurred, &mut self.ridge, op, &self.kernels[ki], Point::new(-1, -1), 1, opencv::core::BORDER_CONSTANT, imgproc::morphology_default_border_value()?)?;
                let t = quantile_u8(&Gray::of(&self.ridge)?, 0.97).max(MIN_CONTRAST);
                imgproc::threshold(&self.ridge, &mut self.binary, t, 255.0, imgproc::THRESH_BINARY)?;
                imgproc::hough_lines(&self.binary, &mut self.lines, 1.0, std::f64::consts::PI / 360.0, min_votes.max(10), 0.0, 0.0, 0.0, std::f64::consts::PI)?;
                let img = Gray::of(&self.blurred)?;
                for l in self.lines.iter().take(CANDIDATES_PER_MAP) {
                    let line = Line { rho: f64::from(l[0]), theta: f64::from(l[1]) };
                    for half in HALF_WIDTHS_PX {
                        let Some((consistency, contrast)) = check(&img, &line, half, &mut self.contrasts) else { continue };
                        // Consistent enough counts as equal; then the sharpest ridge wins.
                        let key = (consistency.min(CONSISTENT_FRACTION), contrast.abs() / (half + 1.0));
                        if best.as_ref().map_or(true, |(k, _)| key.0 > k.0 || (key.0 == k.0 && key.1 > k.1)) {
                            best = Some((key, ThinLine { line, width_px: 2.0 * half + 1.0, consistency, contrast }));
                        }
                    }
                }
            }
        }
        Ok(best.map(|(_, t)| t))
    }
}

/// (fraction of stations where `line` is a ridge of half width `half`, median signed contrast),
/// or `None` when fewer than 20 stations fall inside the image.
fn check(img: &Gray, line: &Line, half: f64, contrasts: &mut Vec<f64>) -> Option<(f64, f64)> {
    let (nx, ny) = line.normal();
    let (tx, ty) = line.direction();
    let (x0, y0) = (line.rho * nx, line.rho * ny);
    let (w, h) = (img.width as f64, img.height as f64);
    let off = half + 3.0;
    let at = |x: f64, y: f64| -> Option<f64> {
        let (xi, yi) = (x.round(), y.round());
        (xi >= 0.0 && yi >= 0.0 && xi < w && yi < h).then(|| f64::from(img.data[yi as usize * img.width + xi as usize]))
    };
    contrasts.clear();
    let reach = w + h;
    let mut s = -reach;
    let mut n_good_pos = 0usize;
    let mut n_good_neg = 0usize;
    while s < reach {
        let (x, y) = (x0 + s * tx, y0 + s * ty);
        s += STATION_STEP_PX;
        let (Some(c), Some(l), Some(r)) = (at(x, y), at(x - off * nx, y - off * ny), at(x + off * nx, y + off * ny)) else { continue };
        let con = c - 0.5 * (l + r);
        let side = (l - r).abs();
        if con > MIN_CONTRAST && con > 0.5 * side {
            n_good_pos += 1;
        } else if -con > MIN_CONTRAST && -con > 0.5 * side {
            n_good_neg += 1;
        }
        contrasts.push(con);
    }
    if contrasts.len() < 20 {
        return None;
    }
    contrasts.sort_by(f64::total_cmp);
    let median = contrasts[contrasts.len() / 2];
    let agree = if median >= 0.0 { n_good_pos } else { n_good_neg };
    Some((agree as f64 / contrasts.len() as f64, median))
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, CV_8UC1};

    fn image_with_line(dark: bool) -> Mat {
        let mut m = Mat::new_rows_cols_with_default(240, 320, CV_8UC1, Scalar::all(128.0)).unwrap();
        // A textured background: a step edge (not a ridge) and noise-free blocks.
        imgproc::rectangle(&mut m, opencv::core::Rect::new(0, 0, 120, 240), Scalar::all(90.0), -1, imgproc::LINE_8, 0).unwrap();
        let v = if dark { 40.0 } else { 220.0 };
        imgproc::line(&mut m, Point::new(0, 60), Point::new(319, 180), Scalar::all(v), 3, imgproc::LINE_8, 0).unwrap();
        m
    }

    #[test]
    fn finds_a_thin_dark_or_bright_line_and_not_the_step_edge() {
        for dark in [true, false] {
            let img = image_with_line(dark);
            let t = ThinLocator::default().locate(&img).unwrap().expect("found");
            // The drawn line through (0, 60) and (319, 180), within the Hough grid (1 px, 0.5°).
            for (x, y) in [(0.0, 60.0), (160.0, 120.2), (319.0, 180.0)] {
                assert!(t.line.distance(x, y).abs() < 2.5, "dark {dark}: {t:?} misses ({x}, {y})");
            }
            assert_eq!(t.contrast < 0.0, dark);
            assert!(t.consistency >= CONSISTENT_FRACTION && t.width_px <= 9.0, "{t:?}");
        }
    }

    #[test]
    fn flat_and_tiny_images_give_none_or_an_error() {
        let flat = Mat::new_rows_cols_with_default(100, 100, CV_8UC1, Scalar::all(100.0)).unwrap();
        assert_eq!(ThinLocator::default().locate(&flat).unwrap(), None);
        let tiny = Mat::new_rows_cols_with_default(8, 8, CV_8UC1, Scalar::all(100.0)).unwrap();
        assert!(ThinLocator::default().locate(&tiny).is_err());
    }
}
