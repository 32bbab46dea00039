//! The `icesight` preset's check that a correlation peak fixes its match along the epipolar line
//! to the accuracy a match is judged by: the patch must look less like the right image anywhere
//! more than `flank_px` away along the line — on the peak's own flanks as at any other
//! disparity of the band — than at the peak. Streaks along a conductor seen with a baseline
//! along it, and a smooth or blurred band, give a broad peak that the local parabola still
//! places with confidence; a repeated texture (strands) gives equal peaks one period apart.
//! Correlation is zero-mean and normalised, and the test is Lowe's ratio on patch distances
//! (‖a − b‖² = 2n(1 − ρ)), so it means the same at every contrast and texture scale.

use super::matching::Band;
use super::refine::{ncc, RefineConfig};

/// True when the peak `best` at integer disparity `d_peak` of the left patch at `(lx, ly)` is
/// distinct: with ρ₂ the best correlation at any integer disparity of the band more than
/// `cfg.flank_px` from the peak, √((1 − best)/(1 − ρ₂)) < `cfg.flank_ratio`.
pub(super) fn distinct(cfg: &RefineConfig, band: &Band, (a, b): (&[u8], &[u8]), (w, h): (usize, usize), (lx, ly): (i64, i64), d_peak: i64, best: f64) -> bool {
    let ph = cfg.patch_half_px as i64;
    let along = if band.vertical { h } else { w } as f64;
    let lo = band.min_disp.max(-along).floor() as i64;
    let hi = band.max_disp.min(along).ceil() as i64;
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
    if !second.is_finite() {
        // Nothing to compare with inside the image: the band cannot say, the other checks do.
        return true;
    }
    if second >= best {
        return false;
    }
    ((1.0 - best).max(0.0) / (1.0 - second).max(1e-12)).sqrt() < cfg.flank_ratio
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
