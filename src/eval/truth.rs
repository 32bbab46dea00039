//! Ground truth behind one interface: the generator's exact geometry, Middlebury disparity maps
//! (PFM + non-occlusion mask) and Oxford homographies (FileStorage XML).

use super::EvalError;
use crate::synth::Truth;
use opencv::prelude::*;
use std::path::Path;

/// Where a left input pixel truly lies in the right input image.
pub trait GroundTruth {
    /// The true right position of left pixel (x, y), or `None` when it is not visible there.
    fn correspond(&self, x: f64, y: f64) -> Option<(f64, f64)>;
    /// True when the truth at left pixel (x, y) is known (visible or not). A kept match on an
    /// unknown pixel is neither a true nor a false positive (Middlebury's convention).
    fn known(&self, _x: f64, _y: f64) -> bool {
        true
    }
    /// True when left pixel (x, y) sees the conductor (false for data without one).
    fn on_conductor(&self, _x: f64, _y: f64) -> bool {
        false
    }
}

impl GroundTruth for Truth {
    fn correspond(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        Truth::correspond(self, x, y).map(|c| (c.x_right, c.y_right))
    }
    fn on_conductor(&self, x: f64, y: f64) -> bool {
        self.on_conductor_left(x, y)
    }
}

/// A left disparity map: `x_right = x − d(x, y)`, `y_right = y` (Middlebury convention).
#[derive(Debug, Clone)]
pub struct DisparityTruth {
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
    /// Disparity per pixel, row-major top-to-bottom; non-finite = unknown.
    pub disparity: Vec<f32>,
    /// Visible-in-both mask (true = not occluded), same layout; empty = all visible.
    pub visible: Vec<bool>,
    /// Known mask (false = no ground truth: mask 0 or non-finite disparity); empty = all known.
    pub known: Vec<bool>,
}

impl GroundTruth for DisparityTruth {
    fn correspond(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let (c, r) = (x.round(), y.round());
        if c < 0.0 || r < 0.0 || c >= self.width as f64 || r >= self.height as f64 {
            return None;
        }
        let i = r as usize * self.width + c as usize;
        if !self.visible.is_empty() && !self.visible[i] {
            return None;
        }
        let d = *self.disparity.get(i)? as f64;
        (d.is_finite() && d >= 0.0).then_some((x - d, y))
    }
    fn known(&self, x: f64, y: f64) -> bool {
        let (c, r) = (x.round(), y.round());
        if c < 0.0 || r < 0.0 || c >= self.width as f64 || r >= self.height as f64 {
            return false;
        }
        let i = r as usize * self.width + c as usize;
        self.disparity.get(i).is_some_and(|d| d.is_finite()) && self.known.get(i).copied().unwrap_or(true)
    }
}

fn file_err(p: &Path, m: impl ToString) -> EvalError {
    EvalError::File { path: p.to_path_buf(), message: m.to_string() }
}

impl DisparityTruth {
    /// Reads a PFM disparity (one channel, rows stored bottom-to-top, inf = unknown) and an
    /// optional mask PNG (MiddEval3: 255 = not occluded, 128 = occluded, 0 = unknown).
    pub fn load(pfm: &Path, mask: Option<&Path>) -> Result<DisparityTruth, EvalError> {
        let bytes = std::fs::read(pfm).map_err(|e| file_err(pfm, e))?;
        // Header: "Pf\n<w> <h>\n<scale>\n", whitespace-separated tokens.
        let mut pos = 0;
        let mut tokens = Vec::new();
        while tokens.len() < 4 {
            while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
                pos += 1;
            }
            let start = pos;
            while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
                pos += 1;
            }
            if start == pos {
                return Err(file_err(pfm, "truncated PFM header"));
            }
            tokens.push(String::from_utf8_lossy(&bytes[start..pos]).to_string());
        }
        pos += 1; // the single whitespace byte after the scale
        if tokens[0] != "Pf" {
            return Err(file_err(pfm, format!("not a one-channel PFM (magic {:?})", tokens[0])));
        }
        let parse = |t: &str| t.parse::<f64>().map_err(|_| file_err(pfm, format!("bad PFM header value {t:?}")));
        let (w, h, scale) = (parse(&tokens[1])? as usize, parse(&tokens[2])? as usize, parse(&tokens[3])?);
        if w == 0 || h == 0 || w > 20000 || h > 20000 || bytes.len() < pos + w * h * 4 {
            return Err(file_err(pfm, format!("PFM {w}x{h} does not fit the file")));
        }
        let little = scale < 0.0;
        let mut disparity = vec![f32::NAN; w * h];
        for r in 0..h {
            let dst_row = h - 1 - r; // stored bottom-to-top
            for c in 0..w {
                let o = pos + (r * w + c) * 4;
                let b = [bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]];
                disparity[dst_row * w + c] = if little { f32::from_le_bytes(b) } else { f32::from_be_bytes(b) };
            }
        }
        let mut visible = Vec::new();
        let mut known = Vec::new();
        if let Some(m) = mask {
            let img = crate::image::read(m, crate::image::Mode::Grey)?;
            if img.cols() as usize != w || img.rows() as usize != h {
                return Err(file_err(m, format!("mask is {}x{}, disparity {w}x{h}", img.cols(), img.rows())));
            }
            let mut cont = opencv::core::Mat::default();
            img.copy_to(&mut cont).map_err(|e| file_err(m, e))?;
            let bytes = cont.data_bytes().map_err(|e| file_err(m, e))?;
            visible = bytes.iter().map(|&v| v == 255).collect();
            known = bytes.iter().map(|&v| v != 0).collect();
        }
        Ok(DisparityTruth { width: w, height: h, disparity, visible, known })
    }
}

/// A plane homography from the left to the right image (Oxford affine sequences).
#[derive(Debug, Clone, Copy)]
pub struct HomographyTruth {
    /// Row-major 3×3 matrix.
    pub h: [f64; 9],
    /// Right image width (px), for visibility.
    pub width: f64,
    /// Right image height (px).
    pub height: f64,
}

impl GroundTruth for HomographyTruth {
    fn correspond(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let h = &self.h;
        let w = h[6] * x + h[7] * y + h[8];
        if w.abs() < 1e-12 {
            return None;
        }
        let (u, v) = ((h[0] * x + h[1] * y + h[2]) / w, (h[3] * x + h[4] * y + h[5]) / w);
        (u >= 0.0 && v >= 0.0 && u <= self.width - 1.0 && v <= self.height - 1.0).then_some((u, v))
    }
}

impl HomographyTruth {
    /// Reads the 9 numbers of an Oxford `H1toNp` file: the `<data>` of an OpenCV XML matrix, or
    /// the original plain-text form (9 whitespace-separated numbers).
    pub fn load(path: &Path, width: f64, height: f64) -> Result<HomographyTruth, EvalError> {
        let text = std::fs::read_to_string(path).map_err(|e| file_err(path, e))?;
        let body = match (text.find("<data>"), text.find("</data>")) {
            (Some(a), Some(b)) if b > a => &text[a + 6..b],
            _ => text.as_str(),
        };
        let v: Vec<f64> = body.split_whitespace().filter_map(|t| t.parse().ok()).collect();
        if v.len() != 9 {
            return Err(file_err(path, format!("expected 9 numbers, found {}", v.len())));
        }
        let mut h = [0.0; 9];
        h.copy_from_slice(&v);
        Ok(HomographyTruth { h, width, height })
    }
}
