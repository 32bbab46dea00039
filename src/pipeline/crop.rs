//! Stage 3 (paper §3.3): crop to the conductor. Threshold (Otsu or fixed τ) a small grey copy,
//! label connected components of both polarities, pick the most significant one, take its
//! bounding box grown by a margin δ, clamped to the image.
//!
//! "Significant" = area × elongation (√ of the ratio of the second-moment eigenvalues), among
//! components that touch at most `max_border_fraction` of the image border: on a near-white
//! backdrop the largest bright blob is the sky, which holds most of the border; the conductor
//! touches it only at its two ends.

use super::crop_lines::{Inset, LineCrop};
use super::{check_range, PipelineError};
use opencv::core::{self, Mat, Rect, Size};
use opencv::imgproc;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

/// How the crop threshold is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThresholdMode {
    /// Otsu's threshold on the small grey copy.
    Otsu,
    /// The fixed `tau`.
    Fixed,
}

/// Settings of the crop stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CropConfig {
    /// Run the crop; off = the whole image. Default true.
    pub enabled: bool,
    /// Threshold mode. Default Otsu (the paper's choice).
    pub threshold: ThresholdMode,
    /// Fixed threshold τ (grey levels) for `threshold = "fixed"`. Default 128.
    pub tau: f64,
    /// Width of the small copy the components are found on (px). Default 320.
    pub work_width_px: i32,
    /// Gaussian σ on the small copy before thresholding (small px), against noise and snow. Default 1.0.
    pub blur_sigma_px: f64,
    /// Margin δ added on every side, at full input resolution (px, scaled by `s`). Default 24.
    pub margin_px: f64,
    /// Extra margin in multiples of the component's width across its axis (covers a conductor
    /// that the threshold split along its shading). Default 0.5.
    pub margin_widths: f64,
    /// A component holding more than this fraction of the image border is backdrop. Default 0.15.
    pub max_border_fraction: f64,
    /// Smallest elongation (major/minor axis) of a conductor candidate. Default 4.
    pub min_elongation: f64,
    /// Smallest area of a candidate as a fraction of the image. Default 0.002.
    pub min_area_fraction: f64,
    /// Also build a detection mask: the chosen component eroded by `mask_erode_px`, so that no key
    /// point sits on the silhouette, where the two views see different backgrounds. Default true.
    pub mask_features: bool,
    /// Erosion of the detection mask at full input resolution (px, scaled by `s`). Default 8.
    pub mask_erode_px: f64,
    /// Crop to the conductor's two silhouettes as the measurement locates them (a pair of long
    /// near-parallel edges, `crop_lines.rs`). When none is found: with `mask_features`, no key
    /// points in that image (a threshold component there is background); without, the threshold
    /// component. Default false (the `icesight` preset: true).
    pub lines: bool,
    /// With `lines`: the share of the band's half-width left out of the detection mask at each
    /// silhouette (unitless, 0..1). Default 0.3.
    pub lines_inset: f64,
    /// With `lines`: width of the copy the lines are found on (px), the measurement's
    /// `locate_width_px`. Default 640.
    pub lines_work_width_px: i32,
    /// With `lines`: a pair whose located left band is narrower than this at the working scale
    /// is worked at the scale that makes it this wide, at most full size (px). 0 = never
    /// (default; the `icesight` preset: `ICESIGHT_MIN_WIDTH_PX`, 30, two correlation patches).
    pub lines_min_width_px: f64,
    /// With `lines`: the half-size (px, working image) of the correlation patch that must lie
    /// inside the band around every left key point (the `limb` stage). Near a silhouette the
    /// patch takes in the limb, which each camera sees at a different point of a curved surface,
    /// and what lies behind it, at another depth; its correlation peak is then not the disparity
    /// of the key point's surface point. 0 = off (default; the `icesight` preset:
    /// `refine.patch_half_px`).
    pub lines_patch_clear_px: f64,
}

impl Default for CropConfig {
    fn default() -> Self {
        CropConfig {
            enabled: true,
            threshold: ThresholdMode::Otsu,
            tau: 128.0,
            work_width_px: 320,
            blur_sigma_px: 1.0,
            margin_px: 24.0,
            margin_widths: 0.5,
            max_border_fraction: 0.15,
            min_elongation: 4.0,
            min_area_fraction: 0.002,
            mask_features: true,
            mask_erode_px: 8.0,
            lines: false,
            lines_inset: 0.3,
            lines_work_width_px: 640,
            lines_min_width_px: 0.0,
            lines_patch_clear_px: 0.0,
        }
    }
}

impl CropConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), PipelineError> {
        check_range("crop.tau", self.tau, 0.0, 255.0)?;
        check_range("crop.work_width_px", self.work_width_px as f64, 32.0, 4096.0)?;
        check_range("crop.blur_sigma_px", self.blur_sigma_px, 0.0, 20.0)?;
        check_range("crop.margin_px", self.margin_px, 0.0, 2000.0)?;
        check_range("crop.margin_widths", self.margin_widths, 0.0, 10.0)?;
        check_range("crop.max_border_fraction", self.max_border_fraction, 0.0, 1.0)?;
        check_range("crop.min_elongation", self.min_elongation, 1.0, 1000.0)?;
        check_range("crop.min_area_fraction", self.min_area_fraction, 0.0, 1.0)?;
        check_range("crop.mask_erode_px", self.mask_erode_px, 0.0, 200.0)?;
        check_range("crop.lines_inset", self.lines_inset, 0.0, 0.95)?;
        check_range("crop.lines_work_width_px", self.lines_work_width_px as f64, 64.0, 8192.0)?;
        check_range("crop.lines_min_width_px", self.lines_min_width_px, 0.0, 1000.0)?;
        check_range("crop.lines_patch_clear_px", self.lines_patch_clear_px, 0.0, 64.0)
    }

    /// The left bands' inset for a pair whose epipolar lines run along y (`Some(true)`), x, or
    /// are not known.
    fn inset(&self, epipolar_vertical: Option<bool>) -> Inset {
        Inset { share: self.lines_inset, clear_px: self.lines_patch_clear_px, epipolar_vertical }
    }
}

/// The chosen crop, in the coordinates of the image given to [`Cropper::find`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crop {
    /// The rectangle (px).
    pub rect: Rect,
    /// False when no component qualified and the rectangle is the whole image.
    pub found: bool,
    /// Elongation of the chosen component (1 when none).
    pub elongation: f64,
    /// True when [`Cropper::mask`] holds a detection mask for this crop.
    pub masked: bool,
}

/// Which image of the pair [`Cropper::find_as`] crops.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Side {
    /// A left image: locate the bands.
    Left,
    /// The left image [`Cropper::located_width`] saw last: its bands.
    LeftAgain,
    /// The right image of the last left one.
    Right,
}

#[derive(Clone, Copy, Default)]
struct Moments {
    n: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    syy: f64,
    sxy: f64,
    border: u32,
}

/// The crop stage with its buffers.
#[derive(Default)]
pub struct Cropper {
    grey: Mat,
    small: Mat,
    blurred: Mat,
    bin: Mat,
    labels: Mat,
    stats: Mat,
    centroids: Mat,
    acc: Vec<Moments>,
    mask_small: Mat,
    eroded: Mat,
    mask: Mat,
    lines: LineCrop,
    from_lines: bool,
    /// The last call was [`Cropper::located_width`], and it located in its image's own pixels.
    width_located: bool,
    /// The epipolar direction of the pair being cropped (see [`Cropper::set_epipolar`]).
    epipolar_vertical: Option<bool>,
}

impl Cropper {
    /// Finds the conductor crop of an 8-bit image (1 or 3 channels). `scale` is `s`.
    pub fn find(&mut self, cfg: &CropConfig, src: &Mat, scale: f64) -> Result<Crop, PipelineError> {
        self.find_side(cfg, src, scale, false)
    }

    /// The epipolar lines of the pair cropped next run along image y (`Some(true)`, a vertical
    /// baseline), along x, or are not known (a raw pair): what the `limb` clearance follows.
    pub fn set_epipolar(&mut self, vertical: Option<bool>) {
        self.epipolar_vertical = vertical;
    }

    /// The width across (px) of the narrowest conductor band the `lines` crop locates in an
    /// 8-bit grey image, or `None`.
    pub fn located_width(&mut self, cfg: &CropConfig, grey: &Mat) -> Result<Option<f64>, PipelineError> {
        if grey.channels() != 1 || grey.cols() < 8 || grey.rows() < 8 {
            return Ok(None);
        }
        // The width is the bands' own: a band too narrow for a patch at this scale is one the
        // caller works at a larger scale.
        let found = self.lines.find(grey, cfg.lines_work_width_px, Inset { clear_px: 0.0, ..cfg.inset(None) }, 0.0)?;
        // `find_as` would locate in these very pixels (it copies only an image that is not).
        self.width_located = grey.is_continuous();
        Ok(found.map(|c| c.width_px))
    }

    /// As [`Cropper::find`]; with `right`, the right image of the pair whose left image was
    /// the previous call (the `lines` crop then keeps the bands as wide as the left's, see
    /// [`LineCrop::find_right`], or detects in the whole image).
    pub fn find_side(&mut self, cfg: &CropConfig, src: &Mat, scale: f64, right: bool) -> Result<Crop, PipelineError> {
        self.find_as(cfg, src, scale, if right { Side::Right } else { Side::Left })
    }

    /// As [`Cropper::find_side`] for a left image, when the previous call was
    /// [`Cropper::located_width`] on this very image (same pixels): the `lines` crop takes the
    /// bands located then instead of locating them again (the same crop and mask).
    pub fn find_left_again(&mut self, cfg: &CropConfig, src: &Mat, scale: f64) -> Result<Crop, PipelineError> {
        self.find_as(cfg, src, scale, Side::LeftAgain)
    }

    fn find_as(&mut self, cfg: &CropConfig, src: &Mat, scale: f64, side: Side) -> Result<Crop, PipelineError> {
        let located = std::mem::take(&mut self.width_located);
        let side = if side == Side::LeftAgain && !located { Side::Left } else { side };
        let right = side == Side::Right;
        let full = Crop { rect: Rect::new(0, 0, src.cols(), src.rows()), found: false, elongation: 1.0, masked: false };
        self.from_lines = false;
        if !cfg.enabled || src.cols() < 8 || src.rows() < 8 {
            return Ok(full);
        }
        let grey: &Mat = if src.channels() == 1 && src.is_continuous() {
            src
        } else if src.channels() == 1 {
            src.copy_to(&mut self.grey)?;
            &self.grey
        } else {
            imgproc::cvt_color(src, &mut self.grey, imgproc::COLOR_RGB2GRAY, 0)?;
            &self.grey
        };
        if cfg.lines {
            let found = match side {
                Side::Right => self.lines.find_right(grey, cfg.lines_work_width_px, cfg.margin_px * scale)?,
                Side::Left => self.lines.find(grey, cfg.lines_work_width_px, cfg.inset(self.epipolar_vertical), cfg.margin_px * scale)?,
                Side::LeftAgain => self.lines.find_again(cfg.inset(self.epipolar_vertical), cfg.margin_px * scale)?,
            };
            if let Some(c) = found {
                self.from_lines = cfg.mask_features;
                let elongation = (c.rect.width.max(c.rect.height) as f64 / c.width_px.max(1.0)).max(1.0);
                return Ok(Crop { rect: c.rect, found: true, elongation, masked: self.from_lines });
            }
            if right {
                return Ok(full);
            }
            if cfg.mask_features {
                // No conductor located: no key points. A threshold component here is background
                // (a patch of wall, sky between leaves), whose matches the measurement does not
                // use and whose occlusion edges make most of the wrong ones.
                self.lines.clear_mask(src.cols(), src.rows())?;
                self.from_lines = true;
                return Ok(Crop { masked: true, ..full });
            }
        }
        let f = (src.cols() as f64 / cfg.work_width_px as f64).max(1.0);
        let size = Size::new(((src.cols() as f64 / f).round() as i32).max(8), ((src.rows() as f64 / f).round() as i32).max(8));
        imgproc::resize(grey, &mut self.small, size, 0.0, 0.0, imgproc::INTER_AREA)?;
        if cfg.blur_sigma_px > 0.0 {
            imgproc::gaussian_blur(&self.small, &mut self.blurred, Size::new(0, 0), cfg.blur_sigma_px, cfg.blur_sigma_px, core::BORDER_REFLECT)?;
        } else {
            self.small.copy_to(&mut self.blurred)?;
        }
        let t = match cfg.threshold {
            ThresholdMode::Otsu => imgproc::threshold(&self.blurred, &mut self.bin, 0.0, 255.0, imgproc::THRESH_BINARY | imgproc::THRESH_OTSU)?,
            ThresholdMode::Fixed => cfg.tau,
        };
        let (w, h) = (size.width, size.height);
        let perimeter = (2 * (w + h) - 4).max(1) as f64;
        let mut best: Option<(f64, Rect, f64, f64, i32, i32)> = None; // score, bbox (small px), elongation, minor width, polarity, label
        for polarity in [imgproc::THRESH_BINARY, imgproc::THRESH_BINARY_INV] {
            imgproc::threshold(&self.blurred, &mut self.bin, t, 255.0, polarity)?;
            let n = imgproc::connected_components_with_stats(&self.bin, &mut self.labels, &mut self.stats, &mut self.centroids, 8, core::CV_32S)?;
            let n = n.max(0) as usize;
            self.acc.clear();
            self.acc.resize(n, Moments::default());
            for y in 0..h {
                let row = self.labels.at_row::<i32>(y)?;
                let on_border_row = y == 0 || y == h - 1;
                for (x, &l) in row.iter().enumerate() {
                    if l <= 0 {
                        continue;
                    }
                    let Some(m) = self.acc.get_mut(l as usize) else { continue };
                    let (xf, yf) = (x as f64, y as f64);
                    m.n += 1.0;
                    m.sx += xf;
                    m.sy += yf;
                    m.sxx += xf * xf;
                    m.syy += yf * yf;
                    m.sxy += xf * yf;
                    if on_border_row || x == 0 || x as i32 == w - 1 {
                        m.border += 1;
                    }
                }
            }
            for (l, m) in self.acc.iter().enumerate().skip(1) {
                if m.n < cfg.min_area_fraction * (w * h) as f64 || m.n < 3.0 {
                    continue;
                }
                if m.border as f64 > cfg.max_border_fraction * perimeter {
                    continue;
                }
                let (mx, my) = (m.sx / m.n, m.sy / m.n);
                let cxx = m.sxx / m.n - mx * mx;
                let cyy = m.syy / m.n - my * my;
                let cxy = m.sxy / m.n - mx * my;
                let tr = cxx + cyy;
                let disc = ((cxx - cyy).powi(2) + 4.0 * cxy * cxy).sqrt();
                let l1 = 0.5 * (tr + disc);
                let l2 = (0.5 * (tr - disc)).max(1.0 / 12.0);
                let elong = (l1 / l2).sqrt();
                if elong < cfg.min_elongation {
                    continue;
                }
                let score = m.n * elong;
                if best.map_or(true, |b| score > b.0) {
                    let st = |c: i32| self.stats.at_2d::<i32>(l as i32, c).copied();
                    let r = Rect::new(st(imgproc::CC_STAT_LEFT)?, st(imgproc::CC_STAT_TOP)?, st(imgproc::CC_STAT_WIDTH)?, st(imgproc::CC_STAT_HEIGHT)?);
                    best = Some((score, r, elong, (12.0 * l2).sqrt(), polarity, l as i32));
                }
            }
        }
        let Some((_, r, elongation, minor, polarity, label)) = best else { return Ok(full) };
        let margin = cfg.margin_px * scale + cfg.margin_widths * minor * f;
        let x0 = ((r.x as f64 * f - margin).floor() as i32).max(0);
        let y0 = ((r.y as f64 * f - margin).floor() as i32).max(0);
        let x1 = (((r.x + r.width) as f64 * f + margin).ceil() as i32).min(src.cols());
        let y1 = (((r.y + r.height) as f64 * f + margin).ceil() as i32).min(src.rows());
        if x1 - x0 < 8 || y1 - y0 < 8 {
            return Ok(full);
        }
        let rect = Rect::new(x0, y0, x1 - x0, y1 - y0);
        let masked = cfg.mask_features && self.build_mask(cfg, t, polarity, label, f, scale, rect, size, src.size()?)?;
        Ok(Crop { rect, found: true, elongation, masked })
    }

    /// The detection mask of the last crop (crop-sized, 255 = detect), when `Crop::masked`.
    pub fn mask(&self) -> &Mat {
        if self.from_lines {
            self.lines.mask()
        } else {
            &self.mask
        }
    }

    /// Rebuilds the chosen component, erodes it and scales it to the crop rectangle.
    #[allow(clippy::too_many_arguments)]
    fn build_mask(&mut self, cfg: &CropConfig, t: f64, polarity: i32, label: i32, f: f64, scale: f64, rect: Rect, small: Size, full: Size) -> Result<bool, PipelineError> {
        imgproc::threshold(&self.blurred, &mut self.bin, t, 255.0, polarity)?;
        imgproc::connected_components_with_stats(&self.bin, &mut self.labels, &mut self.stats, &mut self.centroids, 8, core::CV_32S)?;
        core::compare(&self.labels, &core::Scalar::all(label as f64), &mut self.mask_small, core::CMP_EQ)?;
        let e = (cfg.mask_erode_px * scale / f).round() as i32;
        if e > 0 {
            let k = imgproc::get_structuring_element(imgproc::MORPH_ELLIPSE, Size::new(2 * e + 1, 2 * e + 1), core::Point::new(-1, -1))?;
            imgproc::erode(&self.mask_small, &mut self.eroded, &k, core::Point::new(-1, -1), 1, core::BORDER_CONSTANT, core::Scalar::all(255.0))?;
        } else {
            self.mask_small.copy_to(&mut self.eroded)?;
        }
        // Crop pixel (u, v) ↦ small-image pixel ((x + ½)/fx − ½, (y + ½)/fy − ½), x = rect.x + u.
        let (fx, fy) = (full.width as f64 / small.width as f64, full.height as f64 / small.height as f64);
        let m = core::Mat::from_slice_2d(&[[1.0 / fx, 0.0, (rect.x as f64 + 0.5) / fx - 0.5], [0.0, 1.0 / fy, (rect.y as f64 + 0.5) / fy - 0.5]])?;
        imgproc::warp_affine(&self.eroded, &mut self.mask, &m, rect.size(), imgproc::INTER_NEAREST | imgproc::WARP_INVERSE_MAP, core::BORDER_CONSTANT, core::Scalar::all(0.0))?;
        Ok(core::count_non_zero(&self.mask)? > 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Point, Scalar, CV_8UC1};

    /// A near-white sky with a bright blob and a thick shaded grey conductor from (0, 90) to (399, 160).
    fn scene() -> (Mat, Rect) {
        let mut img = Mat::new_rows_cols_with_default(300, 400, CV_8UC1, Scalar::all(235.0)).unwrap();
        imgproc::circle(&mut img, Point::new(320, 250), 60, Scalar::all(252.0), -1, imgproc::LINE_8, 0).unwrap();
        // Shaded conductor: a lighter upper half and a darker lower half, 20 px thick.
        imgproc::line(&mut img, Point::new(0, 90), Point::new(399, 160), Scalar::all(150.0), 20, imgproc::LINE_8, 0).unwrap();
        imgproc::line(&mut img, Point::new(0, 85), Point::new(399, 155), Scalar::all(205.0), 8, imgproc::LINE_8, 0).unwrap();
        let mut noise = Mat::new_rows_cols_with_default(300, 400, CV_8UC1, Scalar::all(0.0)).unwrap();
        core::randn(&mut noise, &Scalar::all(0.0), &Scalar::all(4.0)).unwrap();
        let mut out = Mat::default();
        core::add(&img, &noise, &mut out, &core::no_array(), -1).unwrap();
        // True bounding box of the drawn conductor (20 px line: ±10 around the axis).
        (out, Rect::new(0, 78, 400, 93))
    }

    #[test]
    fn crop_contains_conductor_not_sky() {
        let (img, truth) = scene();
        let crop = Cropper::default().find(&CropConfig { margin_px: 4.0, mask_erode_px: 2.0, ..Default::default() }, &img, 1.0).unwrap();
        assert!(crop.found, "no conductor found");
        let r = crop.rect;
        assert!(r.x <= truth.x && r.y <= truth.y && r.x + r.width >= truth.x + truth.width && r.y + r.height >= truth.y + truth.height, "crop {r:?} misses {truth:?}");
        assert!(r.height < 160, "crop {r:?} is not tight: it took the sky");
        // The detection mask lies on the conductor, away from its silhouette.
        assert!(crop.masked);
        let mut c = Cropper::default();
        let crop = c.find(&CropConfig { margin_px: 4.0, mask_erode_px: 2.0, ..Default::default() }, &img, 1.0).unwrap();
        let m = c.mask();
        assert_eq!((m.cols(), m.rows()), (crop.rect.width, crop.rect.height));
        let at = |x: i32, y: i32| *m.at_2d::<u8>(y - crop.rect.y, x - crop.rect.x).unwrap();
        assert_eq!(at(200, 125), 255, "conductor axis not in the mask");
        assert_eq!(at(200, 100), 0, "sky above the conductor in the mask");
    }

    #[test]
    fn uniform_image_gives_full_frame() {
        let img = Mat::new_rows_cols_with_default(50, 60, CV_8UC1, Scalar::all(128.0)).unwrap();
        let crop = Cropper::default().find(&CropConfig::default(), &img, 1.0).unwrap();
        assert!(!crop.found);
        assert_eq!(crop.rect, Rect::new(0, 0, 60, 50));
    }
}
