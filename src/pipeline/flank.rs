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
