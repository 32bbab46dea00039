//! Locating the conductor: its two silhouette lines in a rectified grey image (Canny + Hough).

use super::MeasureError;
use opencv::core::{Mat, Size, Vec2f, Vector};
use opencv::prelude::*;

/// A borrowed 8-bit grey image with bilinear sampling.
#[derive(Clone, Copy)]
pub struct Gray<'a> {
    /// Row-major pixels.
    pub data: &'a [u8],
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
}

impl<'a> Gray<'a> {
    /// Views a continuous CV_8UC1 Mat.
    pub fn of(m: &'a Mat) -> Result<Gray<'a>, MeasureError> {
        if m.typ() != opencv::core::CV_8UC1 || !m.is_continuous() {
            return Err(MeasureError::Input("expected a continuous 8-bit grey image".into()));
        }
        Ok(Gray { data: m.data_bytes()?, width: m.cols() as usize, height: m.rows() as usize })
    }

    /// Bilinear sample at (x, y); `None` outside the image.
    pub fn sample(&self, x: f64, y: f64) -> Option<f64> {
        if !(x >= 0.0 && y >= 0.0 && x <= (self.width - 1) as f64 && y <= (self.height - 1) as f64) {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let p = |xx: usize, yy: usize| self.data[yy * self.width + xx] as f64;
        Some((p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx) * (1.0 - fy) + (p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx) * fy)
    }
}

/// An image line `n · p = rho` with unit normal n = (cos θ, sin θ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// Angle of the normal (rad).
    pub theta: f64,
    /// Signed distance from the origin (px).
    pub rho: f64,
}

impl Line {
    /// Unit normal.
    pub fn normal(&self) -> (f64, f64) {
        (self.theta.cos(), self.theta.sin())
    }
    /// Unit direction along the line (x-positive for near-horizontal lines).
    pub fn direction(&self) -> (f64, f64) {
        let (nx, ny) = self.normal();
        if ny >= 0.0 { (ny, -nx) } else { (-ny, nx) }
    }
    /// Signed distance of a point from the line (px).
    pub fn distance(&self, x: f64, y: f64) -> f64 {
        let (nx, ny) = self.normal();
        nx * x + ny * y - self.rho
    }
    /// Homogeneous coefficients (a, b, c) with a x + b y + c = 0.
    pub fn homogeneous(&self) -> [f64; 3] {
        let (nx, ny) = self.normal();
        [nx, ny, -self.rho]
    }
}

/// The conductor in one image: its two silhouette lines and the axis between them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Band {
    /// The axis (mid-line) of the band.
    pub axis: Line,
    /// Half the width across the band where it crosses the image centre (px).
    pub half_width_px: f64,
    /// The silhouette on the negative side of the axis normal (same normal orientation).
    pub edge_a: Line,
    /// The silhouette on the positive side.
    pub edge_b: Line,
}

impl Band {
    /// A band from two lines with the same normal orientation.
    pub fn from_edges(a: Line, b: Line) -> Band {
        let (a, b) = if a.rho <= b.rho { (a, b) } else { (b, a) };
        Band { axis: Line { theta: 0.5 * (a.theta + b.theta), rho: 0.5 * (a.rho + b.rho) }, half_width_px: 0.5 * (b.rho - a.rho), edge_a: a, edge_b: b }
    }
}

/// Finds the conductor as the strongest pair of long, near-parallel straight edges.
///
/// Hough runs on a copy downscaled to at most `work_width` px wide; the conductor spans the
/// frame, so its silhouettes collect the most votes among straight lines.
pub fn locate(grey: &Mat, work_width: i32, small: &mut Mat, edges: &mut Mat) -> Result<Band, MeasureError> {
    let scale = (work_width as f64 / grey.cols().max(1) as f64).min(1.0);
    opencv::imgproc::resize(grey, small, Size::new(0, 0), scale, scale, opencv::imgproc::INTER_AREA)?;
    opencv::imgproc::canny(small, edges, 20.0, 60.0, 3, true)?;
    let mut lines = Vector::<Vec2f>::new();
    let min_votes = (small.cols().max(small.rows()) as f64 * 0.25) as i32;
    opencv::imgproc::hough_lines(edges, &mut lines, 1.0, std::f64::consts::PI / 720.0, min_votes.max(10), 0.0, 0.0, 0.0, std::f64::consts::PI)?;
    let cand: Vec<Line> = lines.iter().take(60).map(|l| Line { rho: l[0] as f64 / scale, theta: l[1] as f64 }).collect();
    let max_gap = grey.rows().max(grey.cols()) as f64 * 0.5;
    let img = Gray::of(grey)?;
    // Every near-parallel pair is a candidate; the one whose band is most consistently unlike
    // its surroundings along its whole length wins (random texture lines are not).
    let mut best: Option<(f64, Band)> = None;
    for (i, a) in cand.iter().enumerate() {
        for b in cand.iter().skip(i + 1) {
            let (b_theta, b_rho) = align(a, b);
            let gap = (b_rho - a.rho).abs();
            if (b_theta - a.theta).abs() < 4.0_f64.to_radians() && gap > 3.0 && gap < max_gap {
                let band = Band::from_edges(*a, Line { theta: b_theta, rho: b_rho });
                let score = support(&img, &band);
                if score > best.map_or(0.0, |b| b.0) {
                    best = Some((score, band));
                }
            }
        }
    }
    best.filter(|b| b.0 > 0.0).map(|b| b.1).ok_or(MeasureError::ConductorNotFound)
}

/// How well a band looks like a conductor: at stations along it, the step just across each edge
/// (inside minus outside, ±3 px at most, so a smooth shading boundary inside the ice scores
/// little), counted where both edges step with the majority's sign, times the squared fraction
/// of stations that agree (lines through random texture do not).
fn support(img: &Gray, band: &Band) -> f64 {
    let (tx, ty) = band.axis.direction();
    let (nx, ny) = band.axis.normal();
    let (x0, y0) = (band.axis.rho * nx, band.axis.rho * ny);
    let diag = ((img.width.pow(2) + img.height.pow(2)) as f64).sqrt();
    let margin = (band.half_width_px * 0.25).clamp(1.5, 3.0);
    let (mut pos, mut neg, mut total, mut sum_pos, mut sum_neg) = (0usize, 0usize, 0usize, 0.0, 0.0);
    let mut s = -diag;
    while s < diag {
        let (cx, cy) = (x0 + s * tx, y0 + s * ty);
        s += diag / 48.0;
        let at = |line: &Line, off: f64| {
            let d = line.distance(cx, cy);
            img.sample(cx - (d - off) * nx, cy - (d - off) * ny)
        };
        let (Some(ia), Some(oa), Some(ib), Some(ob)) = (at(&band.edge_a, margin), at(&band.edge_a, -margin), at(&band.edge_b, -margin), at(&band.edge_b, margin)) else { continue };
        total += 1;
        let (ca, cb) = (ia - oa, ib - ob);
        if ca > 4.0 && cb > 4.0 {
            pos += 1;
            sum_pos += ca.min(cb);
        } else if ca < -4.0 && cb < -4.0 {
            neg += 1;
            sum_neg += (-ca).min(-cb);
        }
    }
    if total < 8 {
        return 0.0;
    }
    let (agree, sum) = if pos >= neg { (pos, sum_pos) } else { (neg, sum_neg) };
    let frac = agree as f64 / total as f64;
    if frac < 0.6 {
        return 0.0;
    }
    frac * frac * sum / agree.max(1) as f64
}

/// Expresses `b` with the same normal orientation as `a` (θ and θ+π describe one line).
fn align(a: &Line, b: &Line) -> (f64, f64) {
    let d = b.theta - a.theta;
    if d > std::f64::consts::FRAC_PI_2 {
        (b.theta - std::f64::consts::PI, -b.rho)
    } else if d < -std::f64::consts::FRAC_PI_2 {
        (b.theta + std::f64::consts::PI, -b.rho)
    } else {
        (b.theta, b.rho)
    }
}
