//! The `icesight` preset's check that a correlation peak fixes its match along the epipolar line
//! to the accuracy a match is judged by: the patch must look less like the right image anywhere
//! more than `flank_px` away along the line — on the peak's own flanks as at any other
//! disparity of the band — than at the peak. Streaks along a conductor seen with a baseline
//! along it, and a smooth or blurred band, give a broad peak that the local parabola still
//! places with confidence; a repeated texture (strands) gives equal peaks one period apart.
//! Correlation is zero-mean and normalised, and the test is Lowe's ratio on patch distances
//! (‖a − b‖² = 2n(1 − ρ)), so it means the same at every contrast and texture scale.

use super::matching::Band;
use super::refine::{band_disparities, distinct_from, ncc, RefineConfig};

/// Buffers of the flank scan along a row, kept by the refiner from one match to the next.
#[derive(Default)]
pub(super) struct FlankScratch {
    /// Sum of each column of the right strip over the patch rows.
    col: Vec<u32>,
    /// Sum of squares of each column.
    col_sq: Vec<u32>,
    /// Σ left · right of the patch at each right centre of the scan.
    cross: Vec<u32>,
}

/// True when the peak `best` at integer disparity `d_peak` of the left patch at `(lx, ly)` is
/// distinct: with ρ₂ the best correlation at any integer disparity of the band more than
/// `cfg.flank_px` from the peak, √((1 − best)/(1 − ρ₂)) < `cfg.flank_ratio`.
#[allow(clippy::too_many_arguments)]
pub(super) fn distinct(cfg: &RefineConfig, band: &Band, img: (&[u8], &[u8]), size: (usize, usize), at: (i64, i64), d_peak: i64, best: f64, scratch: &mut FlankScratch) -> bool {
    let second = if band.vertical { second_any(cfg, band, img, size, at, d_peak) } else { second_along_row(cfg, band, img, size, at, d_peak, scratch) };
    // Nothing to compare with inside the image (−∞): the band cannot say, the other checks do.
    distinct_from(best, second, cfg.flank_ratio)
}

/// ρ₂ of [`distinct`] by [`ncc`] at every disparity (−∞ when none is inside the image).
fn second_any(cfg: &RefineConfig, band: &Band, (a, b): (&[u8], &[u8]), (w, h): (usize, usize), (lx, ly): (i64, i64), d_peak: i64) -> f64 {
    let ph = cfg.patch_half_px as i64;
    let (lo, hi) = band_disparities(band, w, h);
    let flank = cfg.flank_px.max(1);
    let mut second = f64::NEG_INFINITY;
    for d in lo..=hi {
        if (d - d_peak).abs() <= flank {
            continue;
        }
        let c = if band.vertical { (lx, ly - d) } else { (lx - d, ly) };
        if let Some(v) = ncc(a, b, w, h, (lx, ly), c, ph) {
            second = second.max(v);
        }
    }
    second
}

/// [`second_any`] for a horizontal band, the same number bit for bit at a fraction of the cost:
/// every sum [`ncc`] takes is of integers below 2⁵³, which its `f64` additions hold exactly, so
/// the sums are taken here in integers instead — the right patch's by running column sums, the
/// products for all disparities at once, one left pixel at a time over the contiguous right
/// row (a loop that vectorises) — and the correlation is then formed from them as [`ncc`] does.
fn second_along_row(cfg: &RefineConfig, band: &Band, (a, b): (&[u8], &[u8]), (w, h): (usize, usize), (lx, ly): (i64, i64), d_peak: i64, buf: &mut FlankScratch) -> f64 {
    let ph = cfg.patch_half_px as i64;
    let (wi, hi_img) = (w as i64, h as i64);
    if lx - ph < 0 || ly - ph < 0 || lx + ph >= wi || ly + ph >= hi_img {
        return f64::NEG_INFINITY;
    }
    let (lo, hi) = band_disparities(band, w, h);
    // Right centres x = lx − d with the patch inside the image.
    let (c0, c1) = ((lx - hi).max(ph), (lx - lo).min(wi - 1 - ph));
    if c1 < c0 {
        return f64::NEG_INFINITY;
    }
    let side = (2 * ph + 1) as usize;
    let k = (c1 - c0 + 1) as usize;
    let span = k + side - 1;
    let x0 = (c0 - ph) as usize;
    let (top, left_x) = ((ly - ph) as usize, (lx - ph) as usize);
    let FlankScratch { col, col_sq, cross } = buf;
    col.clear();
    col.resize(span, 0);
    col_sq.clear();
    col_sq.resize(span, 0);
    cross.clear();
    cross.resize(k, 0);
    let (mut sa, mut saa) = (0u32, 0u32);
    for r in 0..side {
        let row = (top + r) * w;
        let brow = &b[row + x0..row + x0 + span];
        for ((c, q), &v) in col.iter_mut().zip(col_sq.iter_mut()).zip(brow) {
            let v = v as u32;
            *c += v;
            *q += v * v;
        }
        for &av in &a[row + left_x..row + left_x + side] {
            let av = av as u32;
            sa += av;
            saa += av * av;
        }
    }
    // The products in blocks of BLOCK right centres, each block's sums kept in registers over
    // the whole patch (one store per block instead of one per left pixel), then the rest.
    const BLOCK: usize = 16;
    let blocks = k / BLOCK;
    for (bi, out) in cross.chunks_exact_mut(BLOCK).enumerate() {
        let mut acc = [0u32; BLOCK];
        for r in 0..side {
            let row = (top + r) * w;
            let from = row + x0 + bi * BLOCK;
            let brow = &b[from..from + BLOCK + side - 1];
            for (dx, &av) in a[row + left_x..row + left_x + side].iter().enumerate() {
                let av = av as u32;
                for (s, &bv) in acc.iter_mut().zip(&brow[dx..dx + BLOCK]) {
                    *s += av * bv as u32;
                }
            }
        }
        out.copy_from_slice(&acc);
    }
    let done = blocks * BLOCK;
    for r in 0..side {
        let row = (top + r) * w;
        let brow = &b[row + x0 + done..row + x0 + span];
        for (dx, &av) in a[row + left_x..row + left_x + side].iter().enumerate() {
            let av = av as u32;
            for (s, &bv) in cross[done..].iter_mut().zip(&brow[dx..]) {
                *s += av * bv as u32;
            }
        }
    }
    let n = (side * side) as f64;
    let (sa, saa) = (sa as f64, saa as f64);
    let flank = cfg.flank_px.max(1);
    let (mut sb, mut sbb): (u32, u32) = (col[..side].iter().sum(), col_sq[..side].iter().sum());
    let mut second = f64::NEG_INFINITY;
    for (j, &sab) in cross.iter().enumerate() {
        if j > 0 {
            sb = sb + col[j + side - 1] - col[j - 1];
            sbb = sbb + col_sq[j + side - 1] - col_sq[j - 1];
        }
        let d = lx - (c0 + j as i64);
        if (d - d_peak).abs() <= flank {
            continue;
        }
        let (sb, sbb, sab) = (sb as f64, sbb as f64, sab as f64);
        let cov = sab - sa * sb / n;
        let den = ((saa - sa * sa / n) * (sbb - sb * sb / n)).sqrt();
        if den > 1e-6 {
            second = second.max(cov / den);
        }
    }
    second
}

#[cfg(test)]
mod tests {
    use crate::pipeline::matching::Band;
    use crate::pipeline::refine::{RefineConfig, Refiner};
    use crate::pipeline::test_images::{image, uniform_noise as noise};

    /// Camera noise of each image (uniform in ± this many grey levels, σ 1.15).
    const NOISE: f64 = 2.0;

    /// Kept flags of matches at disparity 20 on left points along row 40 of a pair whose right
    /// image is the left shifted by 20 px, each with its own camera noise (without it the true
    /// disparity correlates exactly 1 and any second peak is distinct by the ratio).
    fn kept(cfg: &RefineConfig, tex: &dyn Fn(i32, i32) -> f64) -> Vec<bool> {
        let (nl, nr) = (noise(300, 80, 11), noise(300, 80, 13));
        let (l, r) = (image(300, 80, |x, y| tex(x, y) + NOISE * nl(x, y)), image(300, 80, |x, y| tex(x + 20, y) + NOISE * nr(x, y)));
        let band = Band { half_px: 2.0, min_disp: 0.0, max_disp: 60.0, vertical: false };
        let left: Vec<(f32, f32)> = (0..13).map(|i| (90.0 + 12.0 * i as f32, 40.0)).collect();
        let mut right: Vec<(f32, f32)> = left.iter().map(|p| (p.0 - 20.0, p.1)).collect();
        let mut inl = Vec::new();
        Refiner::default().refine(cfg, Some(&band), 1.0, Some((&l, &r)), &left, &mut right, &[], &mut inl).unwrap();
        inl
    }

    /// The row scan gives [`super::second_any`]'s number bit for bit: on noise, on a flat patch
    /// (no correlation defined), near every border and for bands reaching past the image.
    #[test]
    fn row_scan_is_the_per_disparity_correlation_bit_for_bit() {
        use opencv::prelude::*;
        let (w, h) = (120, 40);
        let (nl, nr) = (noise(w, h, 21), noise(w, h, 23));
        // Left: noise with a flat square; right: the left shifted by 9 px with its own noise.
        let flat = |x: i32, y: i32| (30..60).contains(&x) && (5..35).contains(&y);
        let l = image(w, h, |x, y| if flat(x, y) { 90.0 } else { 128.0 + 100.0 * nl(x, y) });
        let r = image(w, h, |x, y| if flat(x + 9, y) { 90.0 } else { 128.0 + 90.0 * nl(x + 9, y) + 8.0 * nr(x, y) });
        let (a, b) = (l.data_bytes().unwrap(), r.data_bytes().unwrap());
        let mut buf = super::FlankScratch::default();
        let mut compared = 0;
        for band in [(0.0, 60.0), (-5.5, 200.0), (3.2, 7.9), (-300.0, 300.0), (50.0, 40.0)] {
            let band = Band { half_px: 2.0, min_disp: band.0, max_disp: band.1, vertical: false };
            for ph in [2, 7] {
                for flank_px in [1, 2, 5] {
                    let cfg = RefineConfig { patch_half_px: ph, flank_px, ..RefineConfig::default() };
                    for (lx, ly) in [(0, 0), (7, 7), (44, 20), (60, 12), (100, 30), (112, 32), (113, 20), (119, 39), (70, 33)] {
                        for d_peak in [-3, 0, 9, 40] {
                            let want = super::second_any(&cfg, &band, (a, b), (w as usize, h as usize), (lx, ly), d_peak);
                            let got = super::second_along_row(&cfg, &band, (a, b), (w as usize, h as usize), (lx, ly), d_peak, &mut buf);
                            assert_eq!(got.to_bits(), want.to_bits(), "band {band:?} ph {ph} flank {flank_px} at ({lx}, {ly}) peak {d_peak}: {got} vs {want}");
                            compared += want.is_finite() as usize;
                        }
                    }
                }
            }
        }
        assert!(compared > 100, "only {compared} finite cases");
    }

    #[test]
    fn flank_rejects_streaks_along_the_epipolar_line_and_keeps_a_random_texture() {
        // Streaks along x (a conductor's streaked ice seen with the baseline along it): each row
        // its own level, slowly varying along the row. The correlation peak is a broad ridge
        // that the parabola still places; 3 px off it the patch matches almost as well.
        let (rows, along) = (noise(1, 80, 3), noise(40, 80, 5));
        let streaks = move |x: i32, y: i32| {
            let t = x as f64 / 60.0;
            let (i, f) = (t.floor() as i32, t - t.floor());
            128.0 + 70.0 * rows(0, y) + 25.0 * (along(i, y) * (1.0 - f) + along(i + 1, y) * f)
        };
        let cfg = RefineConfig { consistency_px: 0.0, min_peak_curvature: 0.0, flank_ratio: 0.75, ..RefineConfig::default() };
        let without = kept(&RefineConfig { flank_ratio: 0.0, ..cfg.clone() }, &streaks);
        assert!(without.iter().all(|&k| k), "the local correlation alone accepts the streaks: {without:?}");
        let with = kept(&cfg, &streaks);
        assert!(with.iter().all(|&k| !k), "the flank test must reject every match on the streaks: {with:?}");
        // A random texture (3×3 box-averaged noise) at a tenth of the contrast: NCC and the ratio
        // do not see the contrast.
        let n = noise(340, 80, 7);
        for amp in [60.0, 6.0] {
            let random = |x: i32, y: i32| 128.0 + amp * (-1..=1).flat_map(|dy| (-1..=1).map(move |dx| (dx, dy))).map(|(dx, dy)| n(x + dx, y + dy)).sum::<f64>() / 9.0 * 2.0;
            let k = kept(&cfg, &random);
            assert!(k.iter().all(|&k| k), "amplitude {amp}: a random texture is distinct: {k:?}");
        }
    }
}
