//! The `icesight` crop: the conductor as the measurement locates it — its two silhouettes, a
//! pair of long near-parallel straight edges (Canny + Hough, `measure::locate`) — instead of a
//! threshold component. A threshold splits a conductor along its shading, merges it with a sky or
//! a wall of its own brightness, and on a textured wall or trees picks a patch of background; the
//! silhouettes are the conductor's geometry whatever its texture, light or background.
//!
//! The detection mask is the band between the two lines, brought in from each silhouette by a
//! share of the band's width (there the two views see different backgrounds behind the limb),
//! for every band the locator proposes (up to two); the crop is their bounding box. With a
//! patch clearance (the `limb` stage) the mask also stays a correlation patch's reach inside each
//! silhouette, so that no patch around a left key point takes in the limb or what lies behind it.

use super::PipelineError;
use crate::measure::locate::{Band, Hypotheses, Line, Locator};
use opencv::core::{self, Mat, Point, Rect, Scalar, Vector, CV_8UC1};
use opencv::imgproc;
use opencv::prelude::*;

/// Where the conductor's axis may run: the measurement's default aim (image x ± 40°).
const AIM_TOLERANCE_DEG: f64 = 40.0;

/// The band-located crop with its buffers.
#[derive(Default)]
pub struct LineCrop {
    locator: Locator,
    hyps: Hypotheses,
    mask_full: Mat,
    mask: Mat,
    poly: Vector<Point>,
    /// Widths across (px) of the bands of the last left image, for [`LineCrop::find_right`].
    left_widths: heapless::Vec<f64, 2>,
    /// Size of the image whose located bands `hyps` holds (for [`LineCrop::find_again`]);
    /// `None` when the last location found none.
    located_size: Option<(i32, i32)>,
}

/// How much wider one view's band of the same conductor may be than the other's (ratio): the
/// widths are f·D/Z in each camera, and the two distances differ by at most the baseline.
pub const WIDTH_AGREEMENT: f64 = 1.25;

/// What [`LineCrop::find`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineCropResult {
    /// The crop rectangle (px of the image given).
    pub rect: Rect,
    /// The narrowest band's width across (px of the image given).
    pub width_px: f64,
}

/// How far a band's detection mask is kept inside each silhouette.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inset {
    /// The share of the band's half-width left out at each silhouette (0..1).
    pub share: f64,
    /// The half-size (px) of a square correlation patch that must lie inside the band around
    /// every masked pixel, in proportion to how much the silhouette runs across the epipolar
    /// lines (see [`limb_clearance_px`]); 0 = none.
    pub clear_px: f64,
    /// The epipolar lines of the rectified pair run along image y (a vertical baseline), along
    /// x, or are not known (`None`: a silhouette is taken to cross them fully).
    pub epipolar_vertical: Option<bool>,
}

impl Inset {
    /// No inset: the whole band.
    pub const NONE: Inset = Inset { share: 0.0, clear_px: 0.0, epipolar_vertical: None };
}

/// The distance (px) from a line to the farthest pixel of a square patch of half-size `half_px`
/// centred on a key point: the square's reach along the line's normal, `half_px·(|nx| + |ny|)`,
/// plus half a pixel, since the patch is centred on the key point's nearest pixel.
pub fn patch_reach_px(half_px: f64, line: &Line) -> f64 {
    let (nx, ny) = line.normal();
    half_px * (nx.abs() + ny.abs()) + 0.5
}

/// How far (px, along the line's normal) the mask stays inside the silhouette `line`: the patch
/// reach times `|n·e|`, the share of the silhouette's gradient that lies along the epipolar
/// direction `e`. That share is what pulls a correlation peak: a silhouette across the
/// epipolar lines (a vertical baseline under a near-horizontal conductor) fixes the match at
/// the limb's disparity, and the limb of a cylinder is farther than the surface a key point
/// inside it sees (by R·sin θ at θ from the limb: 2.4–3.2 px of disparity 5–10 px inside the
/// 25 px half-width of `eval --random` seed 173, where 2–3 px was observed); a silhouette along
/// them (a horizontal baseline) does not move the peak along the line.
pub fn limb_clearance_px(half_px: f64, line: &Line, epipolar_vertical: Option<bool>) -> f64 {
    let (nx, ny) = line.normal();
    let across = match epipolar_vertical {
        Some(true) => ny.abs(),
        Some(false) => nx.abs(),
        None => 1.0,
    };
    patch_reach_px(half_px, line) * across
}

/// The row where `line` crosses column `x` (the line is within 50° of horizontal).
fn row_at(line: &Line, x: f64) -> f64 {
    let (nx, ny) = line.normal();
    (line.rho - nx * x) / ny
}

impl LineCrop {
    /// Locates the conductor in `grey` (8-bit, one channel) on a copy at most `work_width` px
    /// wide; `None` when no band is found. `inset` is the share of each band's half-width kept
    /// out of the mask at each silhouette, `clear_px` the half-size of a square patch that must
    /// fit inside the band around every masked pixel (see [`patch_reach_px`]; 0 = none);
    /// `margin_px` grows the crop rectangle.
    pub fn find(&mut self, grey: &Mat, work_width: i32, inset: Inset, margin_px: f64) -> Result<Option<LineCropResult>, PipelineError> {
        self.left_widths.clear();
        let found = self.find_where(grey, work_width, inset, margin_px, |_| true)?;
        if found.is_some() {
            for b in self.hyps.iter() {
                let _ = self.left_widths.push(2.0 * b.half_width_px);
            }
        }
        Ok(found)
    }

    /// The right image of the pair whose left image [`LineCrop::find`] saw last: only bands
    /// within [`WIDTH_AGREEMENT`] of a left band's width, with no inset (the left mask already
    /// keeps the left points off the silhouettes; a right point there only competes). `None`
    /// when none agrees — the right conductor may run out of the frame (a vertical baseline
    /// moves it by the disparity) — and the caller detects in the whole right image.
    pub fn find_right(&mut self, grey: &Mat, work_width: i32, margin_px: f64) -> Result<Option<LineCropResult>, PipelineError> {
        let left = self.left_widths.clone();
        let found = self.find_where(grey, work_width, Inset::NONE, margin_px, |b| {
            let w = 2.0 * b.half_width_px;
            left.iter().any(|&l| w <= WIDTH_AGREEMENT * l && l <= WIDTH_AGREEMENT * w)
        });
        // `hyps` now holds the right image's bands, which `find_again` must not crop.
        self.located_size = None;
        found
    }

    /// What [`LineCrop::find`] would give with `inset` and `margin_px` on the image the last
    /// `find` saw, from the bands it located there (the same answer without locating again).
    /// `None` as well when the last call was not a `find` that located bands.
    pub fn find_again(&mut self, inset: Inset, margin_px: f64) -> Result<Option<LineCropResult>, PipelineError> {
        self.left_widths.clear();
        let Some((w, h)) = self.located_size else { return Ok(None) };
        let found = self.crop_bands(w, h, inset, margin_px)?;
        if found.is_some() {
            for b in self.hyps.iter() {
                let _ = self.left_widths.push(2.0 * b.half_width_px);
            }
        }
        Ok(found)
    }

    fn find_where(&mut self, grey: &Mat, work_width: i32, inset: Inset, margin_px: f64, keep_band: impl Fn(&Band) -> bool) -> Result<Option<LineCropResult>, PipelineError> {
        self.located_size = None;
        self.locator.aim = Some((90f64.to_radians(), AIM_TOLERANCE_DEG.to_radians()));
        if self.locator.locate(grey, work_width, &mut self.hyps).is_err() {
            // ConductorNotFound, or an image the locator cannot read: no band, the caller's fallback.
            return Ok(None);
        }
        self.hyps.retain(|b| keep_band(b));
        let (w, h) = (grey.cols(), grey.rows());
        self.located_size = Some((w, h));
        self.crop_bands(w, h, inset, margin_px)
    }

    /// The mask and crop rectangle of the located bands `self.hyps` in a `w`×`h` image.
    fn crop_bands(&mut self, w: i32, h: i32, inset: Inset, margin_px: f64) -> Result<Option<LineCropResult>, PipelineError> {
        if self.mask_full.rows() != h || self.mask_full.cols() != w || self.mask_full.typ() != CV_8UC1 {
            self.mask_full = Mat::new_rows_cols_with_default(h, w, CV_8UC1, Scalar::all(0.0))?;
        } else {
            self.mask_full.set_to(&Scalar::all(0.0), &core::no_array())?;
        }
        let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut narrowest = f64::INFINITY;
        for band in self.hyps.iter() {
            let Band { edge_a, edge_b, half_width_px, .. } = *band;
            if edge_a.normal().1.abs() < 1e-3 || edge_b.normal().1.abs() < 1e-3 {
                continue;
            }
            narrowest = narrowest.min(2.0 * half_width_px);
            let keep = half_width_px * (1.0 - inset.share.clamp(0.0, 1.0));
            // Rows a patch's reach takes from each side (the steeper line's, the lines being
            // near parallel): the perpendicular reach over the line's vertical component.
            let steep = edge_a.normal().1.abs().min(edge_b.normal().1.abs());
            let clear = |l: &Line| limb_clearance_px(inset.clear_px, l, inset.epipolar_vertical);
            let mut patch_rows = if inset.clear_px > 0.0 { clear(&edge_a).max(clear(&edge_b)) / steep } else { 0.0 };
            let last = (w - 1) as f64;
            // The band's inner polygon: both lines moved towards the axis, across the whole width.
            let axis = |x: f64| 0.5 * (row_at(&edge_a, x) + row_at(&edge_b, x));
            let half = |x: f64| 0.5 * (row_at(&edge_b, x) - row_at(&edge_a, x)).abs();
            // A band too narrow to hold a patch off both silhouettes anywhere keeps the share
            // inset alone: its patches take in both limbs, and the depth relief between the
            // axis and the front is then at most R = half the band's width over f, in
            // disparity (w/2)·B/Z (at the working scale, the band being narrower than two
            // patch reaches).
            if [0.0, last].iter().all(|&x| half(x) <= patch_rows) {
                patch_rows = 0.0;
            }
            self.poly.clear();
            let corners = [(0.0, -1.0), (last, -1.0), (last, 1.0), (0.0, 1.0)];
            for (x, side) in corners {
                let shrink = if half(x) > 0.0 { keep / half_width_px.max(1e-9) } else { 0.0 };
                let inner = (half(x) * shrink).min(half(x) - patch_rows).max(0.0);
                let y = axis(x) + side * inner;
                // With a patch to keep inside, round towards the axis (the filled polygon
                // includes its boundary pixels).
                let y = match (patch_rows > 0.0, side < 0.0) {
                    (false, _) => y.round(),
                    (true, true) => y.ceil(),
                    (true, false) => y.floor(),
                };
                self.poly.push(Point::new(x.round() as i32, y as i32));
                let outer = axis(x) + side * half(x);
                (x0, x1) = (x0.min(x), x1.max(x));
                (y0, y1) = (y0.min(outer), y1.max(outer));
            }
            imgproc::fill_convex_poly(&mut self.mask_full, &self.poly, Scalar::all(255.0), imgproc::LINE_8, 0)?;
        }
        if !narrowest.is_finite() {
            return Ok(None);
        }
        let x0 = ((x0 - margin_px).floor().max(0.0)) as i32;
        let y0 = ((y0 - margin_px).floor().max(0.0)) as i32;
        let x1 = ((x1 + margin_px).ceil() as i32).min(w);
        let y1 = ((y1 + margin_px).ceil() as i32).min(h);
        if x1 - x0 < 8 || y1 - y0 < 8 {
            return Ok(None);
        }
        let rect = Rect::new(x0, y0, x1 - x0, y1 - y0);
        Mat::roi(&self.mask_full, rect)?.copy_to(&mut self.mask)?;
        if core::count_non_zero(&self.mask)? == 0 {
            return Ok(None);
        }
        Ok(Some(LineCropResult { rect, width_px: narrowest }))
    }

    /// Sets the mask to `w`×`h` pixels, none of them to detect in.
    pub fn clear_mask(&mut self, w: i32, h: i32) -> Result<(), PipelineError> {
        self.mask = Mat::new_rows_cols_with_default(h, w, CV_8UC1, Scalar::all(0.0))?;
        Ok(())
    }

    /// The detection mask of the last crop (crop-sized, 255 = detect).
    pub fn mask(&self) -> &Mat {
        &self.mask
    }
}

#[cfg(test)]
mod tests {
    use super::super::crop::{CropConfig, Cropper};
    use opencv::core::{Mat, Scalar, CV_8UC1};
    use opencv::prelude::*;

    /// Foliage: dark leaf blobs with bright sky between them, over a 400×300 image; with
    /// `conductor`, a 24 px band across it, rows 138..162 at x = 0 rising 0.05 px per px (its
    /// silhouettes at 138 − 0.05x and 162 − 0.05x), shaded as a cylinder (95 at the limbs, 155 on
    /// the axis) under a fine diagonal texture. (A texture of stripes along the rows gives
    /// straight edges as long as the image inside a band this shallow, and the locator takes
    /// two of them for the silhouettes; a band without shading has no consistent profile.)
    fn trees(conductor: bool) -> Mat {
        let mut m = Mat::new_rows_cols_with_default(300, 400, CV_8UC1, Scalar::all(0.0)).unwrap();
        for y in 0..300 {
            for x in 0..400 {
                let (xf, yf) = (x as f64, y as f64);
                let leaf = (xf / 13.0 + 2.0 * (yf / 17.0).sin()).sin() * (yf / 11.0 + xf / 29.0).cos() > 0.15;
                let mut v = if leaf { 55.0 } else { 205.0 } + 6.0 * ((xf * 0.9 + yf * 1.7).sin());
                let top = 138.0 - 0.05 * xf;
                if conductor && yf >= top && yf < top + 24.0 {
                    v = 95.0 + 60.0 * (std::f64::consts::PI * (yf - top) / 24.0).sin() + 12.0 * (0.5 * xf + 0.9 * yf).sin() * (0.8 * xf - 0.6 * yf).cos();
                }
                *m.at_2d_mut::<u8>(y, x).unwrap() = v as u8;
            }
        }
        m
    }

    /// The left crop from the bands the width check located is the crop of locating again:
    /// the same rectangle and mask, and the same right crop after it.
    #[test]
    fn the_left_crop_from_the_width_checks_bands_is_the_located_one() {
        let (img, other) = (trees(true), trees(false));
        let cfg = CropConfig { lines: true, margin_px: 4.0, ..CropConfig::default() };
        for (left, scale) in [(&img, 1.0), (&img, 0.5), (&other, 1.0)] {
            let (mut fresh, mut reused) = (Cropper::default(), Cropper::default());
            let want = fresh.find_side(&cfg, left, scale, false).unwrap();
            let width = reused.located_width(&cfg, left).unwrap();
            assert_eq!(width.is_some(), want.found, "{want:?}");
            let same_mask = |a: &Cropper, b: &Cropper| a.mask().data_bytes().unwrap() == b.mask().data_bytes().unwrap();
            let got = reused.find_left_again(&cfg, left, scale).unwrap();
            assert_eq!(got, want);
            assert!(want.masked && same_mask(&reused, &fresh));
            let (wr, gr) = (fresh.find_side(&cfg, &img, scale, true).unwrap(), reused.find_side(&cfg, &img, scale, true).unwrap());
            assert_eq!(gr, wr);
            assert!(!wr.masked || same_mask(&reused, &fresh));
            // Without a width check just before, it locates (a right crop came between).
            assert_eq!(reused.find_left_again(&cfg, left, scale).unwrap(), want);
        }
    }

    /// The `limb` stage (`crop.lines_patch_clear_px`): on the 24 px band no masked pixel's
    /// 15×15 correlation patch (half-size 7) reaches past a true silhouette by more than 1 px
    /// (the located line is a fit through the rendered staircase edge, up to half a pixel from
    /// it, and the polygon is rasterised to whole pixels), and the band's axis stays in the
    /// mask. Without the stage the inset alone (0.3 of the 12 px half-width, 3.6 px) leaves
    /// pixels up to 8.4 px from the axis, whose patches reach past a silhouette by 5 px here: the
    /// first assert fails without the stage, and the test checks that too. With a clearance too
    /// large for the band the share inset alone stays.
    #[test]
    fn with_the_limb_stage_no_masked_patch_crosses_a_silhouette() {
        let img = trees(true);
        let half = 7;
        // The largest distance (rows) a masked pixel's patch reaches past the band, which holds
        // the rows [top, top + 24) of each column; and the mask at the axis of a few columns.
        let reach_past = |clear: f64| {
            let cfg = CropConfig { lines: true, margin_px: 4.0, lines_patch_clear_px: clear, ..CropConfig::default() };
            let mut c = Cropper::default();
            let crop = c.find(&cfg, &img, 1.0).unwrap();
            assert!(crop.found && crop.masked, "{crop:?}");
            let (r, m) = (crop.rect, c.mask());
            let mut worst = f64::NEG_INFINITY;
            for v in 0..r.height {
                for u in 0..r.width {
                    if *m.at_2d::<u8>(v, u).unwrap() == 0 {
                        continue;
                    }
                    let (x, y) = (u + r.x, v + r.y);
                    for px in x - half..=x + half {
                        let top = (138.0 - 0.05 * px as f64).ceil();
                        worst = worst.max(top - (y - half) as f64).max((y + half) as f64 - (top + 23.0));
                    }
                }
            }
            let axis = [20, 100, 200, 300, 380].map(|x| *m.at_2d::<u8>((138.0 - 0.05 * x as f64 + 12.0).round() as i32 - r.y, x - r.x).unwrap());
            (worst, axis)
        };
        let (with, axis) = reach_past(7.0);
        assert!(with <= 1.0, "a masked patch reaches {with} px past a silhouette with the stage");
        assert_eq!(axis, [255; 5], "the axis is not in the mask everywhere");
        let (without, _) = reach_past(0.0);
        eprintln!("reach past a silhouette: {with} px with the stage, {without} px without");
        assert!(without > 3.0, "without the stage the patches reach only {without} px past a silhouette");
        // A band narrower than two patch reaches keeps the share inset alone.
        let (narrow, _) = reach_past(12.0);
        assert_eq!(narrow, without);
    }

    #[test]
    fn located_silhouettes_crop_the_conductor_from_foliage_where_a_threshold_takes_leaves() {
        let img = trees(true);
        let lines = CropConfig { lines: true, margin_px: 4.0, ..CropConfig::default() };
        let mut c = Cropper::default();
        let crop = c.find(&lines, &img, 1.0).unwrap();
        assert!(crop.found && crop.masked, "{crop:?}");
        let (r, m) = (crop.rect, c.mask());
        let at = |x: i32, y: f64| {
            let (u, v) = (x - r.x, y.round() as i32 - r.y);
            if u < 0 || v < 0 || u >= r.width || v >= r.height {
                0
            } else {
                *m.at_2d::<u8>(v, u).unwrap()
            }
        };
        for x in [20, 100, 200, 300, 380] {
            let top = 138.0 - 0.05 * x as f64;
            assert_eq!(at(x, top + 12.0), 255, "axis at x {x} not in the mask (crop {r:?})");
            // Inset 0.3 of the 12 px half-width: 3.6 px kept clear inside each silhouette.
            assert_eq!(at(x, top + 1.5), 0, "a point 1.5 px inside the top silhouette at x {x} is in the mask");
            assert_eq!(at(x, top + 22.5), 0, "a point 1.5 px inside the bottom silhouette at x {x} is in the mask");
            assert_eq!(at(x, top - 6.0), 0, "foliage above at x {x} is in the mask");
        }
        // The threshold component (the paper's crop) takes a run of leaves, not the conductor.
        let mut t = Cropper::default();
        let otsu = t.find(&CropConfig::default(), &img, 1.0).unwrap();
        let centre = |y: f64| otsu.rect.y as f64 <= y && y <= (otsu.rect.y + otsu.rect.height) as f64;
        let tm = t.mask();
        let on_axis = [20, 100, 200, 300, 380].iter().filter(|&&x| {
            let y = 138.0 - 0.05 * x as f64 + 12.0;
            let (u, v) = (x - otsu.rect.x, y as i32 - otsu.rect.y);
            otsu.masked && centre(y) && u >= 0 && u < otsu.rect.width && v >= 0 && v < otsu.rect.height && *tm.at_2d::<u8>(v, u).unwrap() == 255
        });
        assert!(on_axis.count() <= 1, "the threshold crop was expected to miss the conductor here ({otsu:?})");
        // Foliage alone: no conductor located, nothing to detect in (no fallback to a leaf).
        let crop = c.find(&lines, &trees(false), 1.0).unwrap();
        assert!(!crop.found && crop.masked, "{crop:?}");
        assert_eq!(opencv::core::count_non_zero(c.mask()).unwrap(), 0);
    }
}
