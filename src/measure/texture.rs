//! Dense correlation of the ice texture inside the conductor's strip (rectified images).
//!
//! Along the baseline the silhouettes carry no disparity when the line is parallel to it, so
//! the range comes from the ice itself: zero-mean normalised cross-correlation of small windows
//! on a grid inside the band, searched along the epipolar line around a disparity model fitted
//! from a coarse full-range pass, with a parabola through the peak for subpixel disparity.

use super::locate::{Band, Gray};

/// Settings of the texture correlation.
#[derive(Debug, Clone, Copy)]
pub struct TextureParams {
    /// Grid step along the axis (px).
    pub step_along_px: f64,
    /// Grid step across the axis (px).
    pub step_across_px: f64,
    /// Use offsets across the band up to this fraction of the half width.
    pub band_fraction: f64,
    /// Largest window half size (px); shrunk for thin bands.
    pub max_half_window: i32,
    /// Smallest correlation peak accepted.
    pub min_zncc: f64,
    /// Smallest grey-level standard deviation of a window worth matching.
    pub min_texture: f64,
    /// Fine search half range around the disparity model (px).
    pub fine_range_px: i32,
}

impl Default for TextureParams {
    fn default() -> Self {
        TextureParams { step_along_px: 4.0, step_across_px: 3.0, band_fraction: 0.6, max_half_window: 5, min_zncc: 0.6, min_texture: 2.0, fine_range_px: 8 }
    }
}

/// A rectified match: left (x, y), right (x, y), correlation peak.
pub type RectMatch = ([f64; 4], f64);

/// A left window (the template): its pixels and integer sums, so that each candidate on the
/// right needs only Σl·r, Σr and Σr² (exact in integers).
#[derive(Default)]
struct Window {
    vals: Vec<i32>,
    h: i32,
    sum: i64,
    /// n·Σl² − (Σl)².
    var_n: i64,
}

impl Window {
    /// Pixel count.
    fn n(&self) -> i64 {
        self.vals.len() as i64
    }
    /// √Σ(l − mean)², the template's norm.
    fn norm(&self) -> f64 {
        (self.var_n as f64 / self.n().max(1) as f64).sqrt()
    }
    /// The grey-level standard deviation.
    fn spread(&self) -> f64 {
        self.norm() / (self.vals.len() as f64).sqrt()
    }
}

/// Buffers of [`correlate`] and [`outside_agreement`], reused from one band to the next.
#[derive(Default)]
pub struct TextureScratch {
    grid: Vec<(i64, i64, f64)>,
    lw: Window,
    scores: SearchBuf,
    coarse: Vec<(f64, f64)>,
    ds: Vec<f64>,
    keep: Vec<(f64, f64)>,
    pts: Vec<(f64, f64)>,
}

/// Whether the (2h+1)² window at (x, y) lies inside `img`.
fn inside(img: &Gray, x: i64, y: i64, h: i32) -> bool {
    let h = h as i64;
    x - h >= 0 && y - h >= 0 && x + h < img.width as i64 && y + h < img.height as i64
}

/// The window of half size `h` at (x, y) into `out`; false when it leaves the image.
fn window(img: &Gray, x: i64, y: i64, h: i32, out: &mut Window) -> bool {
    out.vals.clear();
    if !inside(img, x, y, h) {
        return false;
    }
    let side = 2 * h as usize + 1;
    for dy in -h..=h {
        let start = (y + dy as i64) as usize * img.width + (x - h as i64) as usize;
        out.vals.extend(img.data[start..start + side].iter().map(|&v| v as i32));
    }
    let (sum, sq) = out.vals.iter().fold((0i64, 0i64), |a, &v| (a.0 + v as i64, a.1 + (v * v) as i64));
    (out.h, out.sum, out.var_n) = (h, sum, out.n() * sq - sum * sum);
    true
}

/// Buffers of [`search`]: the scores along the epipolar line, and the sums (Σr, Σr²) across it
/// of every position a candidate window covers.
#[derive(Default)]
struct SearchBuf {
    scores: Vec<f64>,
    sum: Vec<i32>,
    sq: Vec<i32>,
}

/// Best disparity in [lo, hi] for the left window at (x, y): (subpixel disparity, peak score).
///
/// The score of each candidate is the zero-mean normalised cross-correlation of the template
/// with the right window there (−1 outside the image or where either window is flat). The right
/// windows of neighbouring candidates overlap in all but one column (row, when `vertical`):
/// their Σr and Σr² come from per-column sums made once, and only Σl·r is summed per window.
/// All three are exact integers, so the scores are those of summing each window on its own.
fn search(left: &Window, right: &Gray, (x, y): (i64, i64), lo: i64, hi: i64, vertical: bool, buf: &mut SearchBuf) -> Option<(f64, f64)> {
    let SearchBuf { scores, sum, sq } = buf;
    scores.clear();
    let h = left.h as i64;
    let side = 2 * h as usize + 1;
    let (w, ht) = (right.width as i64, right.height as i64);
    // Positions along the line (columns, or rows when vertical) from `first`, with the window's
    // extent across it; the sums are made only where the window's cross extent is inside.
    let first = if vertical { y - hi - h } else { x - hi - h };
    let count = (hi - lo + 2 * h + 1).max(0) as usize;
    let (across, along_len) = if vertical { (x, ht) } else { (y, w) };
    let across_len = if vertical { w } else { ht };
    sum.clear();
    sq.clear();
    sum.resize(count, 0);
    sq.resize(count, 0);
    if across - h >= 0 && across + h < across_len {
        let lo_pos = first.max(0);
        let hi_pos = (first + count as i64 - 1).min(along_len - 1);
        if lo_pos <= hi_pos {
            let (a, b) = ((lo_pos - first) as usize, (hi_pos - first) as usize);
            for k in -h..=h {
                if vertical {
                    let col = (x + k) as usize;
                    for (i, (s, q)) in sum[a..=b].iter_mut().zip(sq[a..=b].iter_mut()).enumerate() {
                        let r = right.data[(lo_pos as usize + i) * right.width + col] as i32;
                        *s += r;
                        *q += r * r;
                    }
                } else {
                    let row = (y + k) as usize * right.width;
                    let px = &right.data[row + lo_pos as usize..=row + hi_pos as usize];
                    for ((s, q), &r) in sum[a..=b].iter_mut().zip(sq[a..=b].iter_mut()).zip(px) {
                        let r = r as i32;
                        *s += r;
                        *q += r * r;
                    }
                }
            }
        }
    }
    let n = left.n();
    for d in lo..=hi {
        let (xr, yr) = if vertical { (x, y - d) } else { (x - d, y) };
        if !inside(right, xr, yr, left.h) || left.var_n == 0 {
            scores.push(-1.0);
            continue;
        }
        // The candidate's window starts `hi - d` positions after `first`.
        let at = (hi - d) as usize;
        let (sr, rr) = sum[at..at + side].iter().zip(&sq[at..at + side]).fold((0i32, 0i32), |a, (&s, &q)| (a.0 + s, a.1 + q));
        let mut lr = 0i32;
        for (row, tv) in left.vals.chunks_exact(side).enumerate() {
            let start = (yr - h + row as i64) as usize * right.width + (xr - h) as usize;
            lr += tv.iter().zip(&right.data[start..start + side]).map(|(&l, &r)| l * r as i32).sum::<i32>();
        }
        let var_r = n * rr as i64 - (sr as i64).pow(2);
        scores.push(if var_r == 0 { -1.0 } else { (n * lr as i64 - left.sum * sr as i64) as f64 / ((left.var_n as f64) * (var_r as f64)).sqrt() });
    }
    let (i, &best) = scores.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    if i == 0 || i + 1 == scores.len() {
        return None;
    }
    let (a, b, c) = (scores[i - 1], best, scores[i + 1]);
    let den = a - 2.0 * b + c;
    let off = if den.abs() > 1e-12 { 0.5 * (a - c) / den } else { 0.0 };
    Some((lo as f64 + i as f64 + off.clamp(-0.5, 0.5), best))
}

/// Matches the ice texture inside the left band against the right image, for disparities in
/// `[d_min, d_max]` (px). Writes the rectified matches into `out`.
#[allow(clippy::too_many_arguments)]
pub fn correlate(left: &Gray, right: &Gray, band: &Band, vertical: bool, d_min: f64, d_max: f64, p: &TextureParams, scratch: &mut TextureScratch, out: &mut Vec<RectMatch>) {
    out.clear();
    let TextureScratch { grid, lw, scores, coarse, ds, keep, .. } = scratch;
    let h = (band.half_width_px * 0.35).floor().clamp(2.0, p.max_half_window as f64) as i32;
    let max_off = (band.half_width_px * p.band_fraction - h as f64).max(0.0);
    let (nx, ny) = band.axis.normal();
    let (tx, ty) = band.axis.direction();
    let (x0, y0) = (band.axis.rho * nx, band.axis.rho * ny);
    let diag = ((left.width.pow(2) + left.height.pow(2)) as f64).sqrt();
    // Grid points inside the band.
    grid.clear();
    let mut s = -diag;
    while s < diag {
        let mut o = -max_off;
        while o <= max_off + 1e-9 {
            let (x, y) = (x0 + s * tx + o * nx, y0 + s * ty + o * ny);
            if x >= 0.0 && y >= 0.0 && x < left.width as f64 && y < left.height as f64 {
                grid.push((x.round() as i64, y.round() as i64, s));
            }
            o += p.step_across_px;
        }
        s += p.step_along_px;
    }
    // Coarse pass: full range on a subset, to fit disparity = α + β·s along the axis.
    let (lo, hi) = (d_min.floor().max(1.0) as i64, d_max.ceil() as i64);
    coarse.clear();
    let stride = (grid.len() / 60).max(1);
    for &(x, y, s) in grid.iter().step_by(stride) {
        if window(left, x, y, h + 2, lw) && lw.spread() >= p.min_texture {
            if let Some((d, score)) = search(lw, right, (x, y), lo, hi, vertical, scores) {
                // The larger coarse window tolerates a lower peak; the line fit rejects strays.
                if score >= p.min_zncc - 0.1 {
                    coarse.push((s, d));
                }
            }
        }
    }
    let Some((alpha, beta)) = robust_line(coarse, ds, keep) else { return };
    for &(x, y, s) in grid.iter() {
        if !window(left, x, y, h, lw) || lw.spread() < p.min_texture {
            continue;
        }
        let model = alpha + beta * s;
        let (flo, fhi) = ((model.round() as i64 - p.fine_range_px as i64).max(lo), (model.round() as i64 + p.fine_range_px as i64).min(hi));
        if fhi - flo < 2 {
            continue;
        }
        if let Some((d, score)) = search(lw, right, (x, y), flo, fhi, vertical, scores) {
            if score >= p.min_zncc {
                let (xr, yr) = if vertical { (x as f64, y as f64 - d) } else { (x as f64 - d, y as f64) };
                out.push(([x as f64, y as f64, xr, yr], score));
            }
        }
    }
}

/// Least-squares line d = α + β s after discarding points far from the median (needs ≥ 5);
/// `ds` and `keep` are scratch space.
fn robust_line(pts: &[(f64, f64)], ds: &mut Vec<f64>, keep: &mut Vec<(f64, f64)>) -> Option<(f64, f64)> {
    if pts.len() < 5 {
        return None;
    }
    ds.clear();
    ds.extend(pts.iter().map(|p| p.1));
    ds.sort_by(|a, b| a.total_cmp(b));
    let med = ds[ds.len() / 2];
    keep.clear();
    keep.extend(pts.iter().copied().filter(|p| (p.1 - med).abs() < 0.35 * med.abs().max(10.0)));
    for _ in 0..3 {
        if keep.len() < 3 {
            return None;
        }
        let n = keep.len() as f64;
        let (alpha, beta) = line_fit(keep);
        keep.retain(|p| (p.1 - (alpha + beta * p.0)).abs() < 3.0);
        if keep.len() as f64 == n {
            return Some((alpha, beta));
        }
    }
    None
}

/// Fraction of textured windows just outside each silhouette (a side, b side) that match the
/// right image at the conductor's own disparity. Beyond a true silhouette lies background at
/// another range, so few do; beyond a shading boundary taken for a silhouette lies more
/// conductor, so most do. Disparity along the band is the line fitted to `matches`.
pub fn outside_agreement(left: &Gray, right: &Gray, band: &Band, vertical: bool, matches: &[RectMatch], scratch: &mut TextureScratch) -> (f64, f64) {
    let Some(model) = disparity_model(vertical, matches, &mut scratch.pts) else { return (0.0, 0.0) };
    let near = OUTSIDE_HALF as f64 + 2.5;
    let mut share = |side| agreement(left, right, band, side, near, vertical, model, scratch).unwrap_or(0.0);
    (share(0), share(1))
}

/// How far beyond one silhouette (`side` 0: a, 1: b; px from the edge line) the conductor goes
/// on: the first distance of a window's centre, 1 px apart from just outside the edge up to
/// `max_px`, at which no more than `max_share` of the textured windows (half size
/// [`OUTSIDE_HALF`]: the conductor ends within that of it) match the right image at the conductor's own
/// disparity (see [`outside_agreement`]). `None` when the windows stop saying anything first
/// (untextured, or outside the image) or the conductor goes on to `max_px`.
#[allow(clippy::too_many_arguments)]
pub fn conductor_extent(left: &Gray, right: &Gray, band: &Band, vertical: bool, matches: &[RectMatch], side: usize, max_px: f64, max_share: f64, scratch: &mut TextureScratch) -> Option<f64> {
    let model = disparity_model(vertical, matches, &mut scratch.pts)?;
    let mut o = OUTSIDE_HALF as f64 + 2.5;
    while o <= max_px {
        if agreement(left, right, band, side, o, vertical, model, scratch)? <= max_share {
            return Some(o);
        }
        o += 1.0;
    }
    None
}

/// Half size of the windows of [`outside_agreement`] (px).
pub const OUTSIDE_HALF: i32 = 2;

/// Disparity along the band, d = α + β·x (y when vertical), from the texture matches.
fn disparity_model(vertical: bool, matches: &[RectMatch], pts: &mut Vec<(f64, f64)>) -> Option<(f64, f64)> {
    pts.clear();
    pts.extend(matches.iter().map(|(m, _)| if vertical { (m[1], m[1] - m[3]) } else { (m[0], m[0] - m[2]) }));
    least_squares(pts)
}

/// Share of the textured windows `offset_px` beyond edge `side` of `band`, one every 8 px along
/// it, that match the right image within ±3 px of the disparity `model` (ZNCC ≥ 0.8); `None`
/// with fewer than 10 textured windows.
#[allow(clippy::too_many_arguments)]
fn agreement(left: &Gray, right: &Gray, band: &Band, side: usize, offset_px: f64, vertical: bool, (alpha, beta): (f64, f64), scratch: &mut TextureScratch) -> Option<f64> {
    let TextureScratch { lw, scores, .. } = scratch;
    let h = OUTSIDE_HALF;
    let (edge, dir) = if side == 0 { (&band.edge_a, -1.0) } else { (&band.edge_b, 1.0) };
    let (nx, ny) = band.axis.normal();
    let (tx, ty) = band.axis.direction();
    let (x0, y0) = (band.axis.rho * nx, band.axis.rho * ny);
    let diag = ((left.width.pow(2) + left.height.pow(2)) as f64).sqrt();
    let (mut agree, mut total) = (0usize, 0usize);
    let mut s = -diag;
    while s < diag {
        let (cx, cy) = (x0 + s * tx, y0 + s * ty);
        s += 8.0;
        let off = -edge.distance(cx, cy) + dir * offset_px;
        let (x, y) = ((cx + off * nx).round() as i64, (cy + off * ny).round() as i64);
        if !window(left, x, y, h, lw) || lw.spread() < 4.0 {
            continue;
        }
        let d = alpha + beta * if vertical { y as f64 } else { x as f64 };
        let (lo, hi) = (d.round() as i64 - 3, d.round() as i64 + 3);
        total += 1;
        if search(lw, right, (x, y), lo, hi, vertical, scores).is_some_and(|(_, sc)| sc >= 0.8) {
            agree += 1;
        }
    }
    (total >= 10).then(|| agree as f64 / total as f64)
}

fn least_squares(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    (pts.len() >= 5).then(|| line_fit(pts))
}

/// Least-squares line y = α + β·x through `pts` (β = 0 when the x are all equal).
pub(super) fn line_fit(pts: &[(f64, f64)]) -> (f64, f64) {
    let n = pts.len() as f64;
    let (mx, my) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (mx / n, my / n);
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let beta = if sxx > 1e-9 { pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / sxx } else { 0.0 };
    (my - beta * mx, beta)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::locate::Line;
    use std::f64::consts::FRAC_PI_2;

    /// A white-noise texture value for (x, y) in a layer (conductor 1, background 2).
    fn noise(x: i64, y: i64, layer: u64) -> u8 {
        let mut z = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ layer.wrapping_mul(0x1656_67B1_9E37_79F9);
        z = (z ^ (z >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        40 + ((z ^ (z >> 29)) % 170) as u8
    }

    /// A 200×100 pair: a conductor in rows 30–69 at disparity 12 before a background at 4.
    fn pair() -> (Vec<u8>, Vec<u8>) {
        let (w, h) = (200i64, 100i64);
        let (mut l, mut r) = (vec![0u8; (w * h) as usize], vec![0u8; (w * h) as usize]);
        for y in 0..h {
            for x in 0..w {
                let on = (30..70).contains(&y);
                let (d, layer) = if on { (12, 1) } else { (4, 2) };
                l[(y * w + x) as usize] = noise(x, y, layer);
                r[(y * w + x) as usize] = noise(x + d, y, layer);
            }
        }
        (l, r)
    }

    fn band(a: f64, b: f64) -> Band {
        Band::from_edges(Line { theta: FRAC_PI_2, rho: a }, Line { theta: FRAC_PI_2, rho: b })
    }

    #[test]
    fn the_conductor_is_followed_beyond_a_line_inside_it_to_where_its_range_ends() {
        let (l, r) = pair();
        let (gl, gr) = (Gray { data: &l, width: 200, height: 100 }, Gray { data: &r, width: 200, height: 100 });
        let matches: Vec<RectMatch> = (0..40).flat_map(|i| (35..50).step_by(5).map(move |y| ([20.0 + 4.0 * i as f64, y as f64, 8.0 + 4.0 * i as f64, y as f64], 0.9))).collect();
        let mut s = TextureScratch::default();
        // The true band: nothing of the conductor's range beyond either edge.
        let (a, b) = outside_agreement(&gl, &gr, &band(30.0, 69.5), false, &matches, &mut s);
        assert!(a <= 0.5 && b <= 0.5, "{a} {b}");
        // Edge b placed 15 px inside: the windows beyond it still match at the conductor's range,
        // up to where it ends.
        let partial = band(30.0, 54.5);
        let (a, b) = outside_agreement(&gl, &gr, &partial, false, &matches, &mut s);
        assert!(a <= 0.5 && b > 0.5, "{a} {b}");
        let e = conductor_extent(&gl, &gr, &partial, false, &matches, 1, 60.0, 0.5, &mut s).expect("an end");
        assert!((e - 15.0).abs() <= OUTSIDE_HALF as f64 + 1.0, "the conductor ends {e} px beyond edge b, truly 15");
        // A flat image says nothing.
        let flat = vec![128u8; 200 * 100];
        let gf = Gray { data: &flat, width: 200, height: 100 };
        assert_eq!(conductor_extent(&gf, &gf, &partial, false, &matches, 1, 60.0, 0.5, &mut s), None);
    }
}
