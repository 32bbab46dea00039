//! Stage 5 (paper §3.5): descriptor matching. Brute force (Hamming for ORB, L2 for SIFT) with
//! Lowe's ratio test ρ, optional cross-check, sorted by distance; and, for rectified pairs, the
//! same test restricted to the epipolar band (same row ± tolerance, disparity in range).

use super::features::FeatureSet;
use super::{check_range, PipelineError};
use opencv::core::{self, DMatch, Mat, Ptr, Vector};
use opencv::features2d::BFMatcher;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

/// Settings of the matching stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MatchConfig {
    /// Run matching; off = no matches. Default true.
    pub enabled: bool,
    /// Lowe's ratio ρ: keep a match when best < ρ · second best. Default 0.75 (the paper's).
    pub ratio: f32,
    /// Keep only mutual best matches (left–right consistency): the right point's own best
    /// partner among the left points it can pair with (in the band on rectified pairs) must be
    /// this left point. An occluded left point matches the right image of a visible one, which
    /// is that one's better partner. Default false (the `general` preset: true).
    pub cross_check: bool,
    /// On rectified pairs, search only the epipolar band (icesight). Default true.
    pub guided: bool,
    /// Band half-height across the epipolar line (px, working image). Default 2.0.
    pub band_px: f64,
    /// With a single candidate in the band, accept it only below this Hamming distance (bits). Default 40.
    pub lone_max_hamming: f32,
    /// With a single candidate in the band, accept it only below this SIFT L2 distance. Default 260
    /// (unit-length SIFT descriptors scaled to 512: unrelated ones lie near 400).
    pub lone_max_l2: f32,
    /// Second, propagated pass on rectified pairs: each left point's disparity is predicted as the
    /// median of its `neighbours` nearest first-pass matches and only a narrow window around it
    /// is searched. Default true.
    pub propagate: bool,
    /// Half-width of the propagated window (px, working image), plus `window_frac` of the
    /// predicted disparity. Default 4.
    pub window_px: f64,
    /// Relative part of the propagated window (unitless). Default 0.03.
    pub window_frac: f64,
    /// In the propagated pass the ratio test compares against the best candidate at least this
    /// far from the winner (px): near-duplicates of the same spot are not competitors. Default 3.
    pub distinct_px: f32,
    /// First-pass matches used to predict a disparity (count). Default 8.
    pub neighbours: usize,
    /// Lowe's ratio in the propagated pass, where the window already excludes most wrong
    /// partners. Default 0.9.
    pub window_ratio: f32,
    /// In the propagated pass, a left key point without an accepted descriptor match gets a
    /// correlation-only candidate at its predicted disparity, for the sub-pixel correlation of
    /// the refinement stage to confirm or reject (its right point is then not a key point).
    /// Default true.
    pub fill: bool,
}

impl Default for MatchConfig {
    fn default() -> Self {
        MatchConfig {
            enabled: true,
            ratio: 0.75,
            cross_check: false,
            guided: true,
            band_px: 2.0,
            lone_max_hamming: 40.0,
            lone_max_l2: 260.0,
            propagate: true,
            window_px: 4.0,
            window_frac: 0.03,
            distinct_px: 3.0,
            neighbours: 8,
            window_ratio: 0.9,
            fill: true,
        }
    }
}

impl MatchConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), PipelineError> {
        check_range("matching.ratio", self.ratio as f64, 0.05, 1.0)?;
        check_range("matching.band_px", self.band_px, 0.0, 100.0)?;
        check_range("matching.window_px", self.window_px, 0.0, 1000.0)?;
        check_range("matching.window_frac", self.window_frac, 0.0, 1.0)?;
        check_range("matching.distinct_px", self.distinct_px as f64, 0.0, 100.0)?;
        check_range("matching.neighbours", self.neighbours as f64, 1.0, 100.0)
    }
}

/// Right index of a correlation-only candidate (no right key point; see [`MatchConfig::fill`]).
pub const NO_KEYPOINT: u32 = u32::MAX;

/// One tentative match in the joint (ORB, then SIFT) index spaces of the two sets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tentative {
    /// Left key point index.
    pub left: u32,
    /// Right key point index, or [`NO_KEYPOINT`].
    pub right: u32,
    /// Descriptor distance (infinite for a correlation-only candidate).
    pub distance: f32,
    /// Right position estimate (working px): the key point, or the predicted position.
    pub hint: (f32, f32),
}

/// The epipolar band of a rectified pair, in working pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Band {
    /// Half-height across the epipolar line (px).
    pub half_px: f64,
    /// Smallest disparity `u_left − u_right` (px).
    pub min_disp: f64,
    /// Largest disparity (px).
    pub max_disp: f64,
    /// Disparity along y (vertical baseline).
    pub vertical: bool,
}

impl Band {
    /// `(u, v)`: coordinate along the baseline and across it.
    pub fn uv(&self, p: (f32, f32)) -> (f64, f64) {
        if self.vertical {
            (p.1 as f64, p.0 as f64)
        } else {
            (p.0 as f64, p.1 as f64)
        }
    }

    /// True when a left/right pair satisfies the band.
    pub fn admits(&self, l: (f32, f32), r: (f32, f32)) -> bool {
        let ((ul, vl), (ur, vr)) = (self.uv(l), self.uv(r));
        let d = ul - ur;
        (vl - vr).abs() <= self.half_px && d >= self.min_disp && d <= self.max_disp
    }
}

/// Lowe's ratio test on k-NN lists (k ≥ 2); a list of one (a lone candidate) is kept.
pub fn ratio_filter(knn: &Vector<Vector<DMatch>>, ratio: f32, out: &mut Vec<DMatch>) {
    out.clear();
    for list in knn.iter() {
        match (list.get(0), list.get(1)) {
            (Ok(a), Ok(b)) if a.distance < ratio * b.distance => out.push(a),
            (Ok(a), Err(_)) => out.push(a),
            _ => {}
        }
    }
}

/// Keeps the matches whose right point's best left match is the same left point.
pub fn cross_check_filter(forward: &mut Vec<DMatch>, backward: &Vector<DMatch>) {
    let back: Vec<(i32, i32)> = backward.iter().map(|m| (m.query_idx, m.train_idx)).collect();
    forward.retain(|m| back.iter().any(|&(q, t)| q == m.train_idx && t == m.query_idx));
}

fn hamming(a: &[u8], b: &[u8]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x ^ y).count_ones()).sum::<u32>() as f32
}

fn l2(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt()
}

/// The matching stage with its matchers and scratch lists.
#[derive(Default)]
pub struct Matcher {
    hamming: Option<Ptr<BFMatcher>>,
    l2: Option<Ptr<BFMatcher>>,
    knn: Vector<Vector<DMatch>>,
    back: Vector<DMatch>,
    kept: Vec<DMatch>,
    order: Vec<(f32, u32)>,
    cands: Vec<(f32, u32)>,
    seeds: Vec<(f64, f64, f64)>,
    near: Vec<(f64, f64)>,
    window: Vec<Option<(f64, f64)>>,
    right_pts: Vec<(f32, f32)>,
    taken: Vec<bool>,
    right_best: Vec<(f32, u32)>,
    by_distance: Vec<(f32, u32)>,
    sorted: Vec<Tentative>,
}

/// Sorts `out` by distance, ties in their order (as a stable sort), through two kept buffers:
/// the standard stable sort allocates its own above 4 kB (some 350 matches), and the loop's
/// steady state must not.
fn sort_by_distance(out: &mut Vec<Tentative>, by_distance: &mut Vec<(f32, u32)>, sorted: &mut Vec<Tentative>) {
    by_distance.clear();
    by_distance.extend(out.iter().enumerate().map(|(i, m)| (m.distance, i as u32)));
    by_distance.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    sorted.clear();
    sorted.extend(by_distance.iter().map(|&(_, i)| out[i as usize]));
    out.clear();
    out.extend_from_slice(sorted);
}

impl Matcher {
    /// Brute-force ratio-test matching of both descriptor kinds; appends to `out`, sorted by distance.
    pub fn match_all(&mut self, cfg: &MatchConfig, l: &FeatureSet, r: &FeatureSet, out: &mut Vec<Tentative>) -> Result<(), PipelineError> {
        out.clear();
        if !cfg.enabled {
            return Ok(());
        }
        let kinds = [(core::NORM_HAMMING, &l.orb_desc, &r.orb_desc, l.orb_kp.len(), r.orb_kp.len(), 0u32, 0u32), (core::NORM_L2, &l.sift_desc, &r.sift_desc, l.sift_kp.len(), r.sift_kp.len(), l.orb_kp.len() as u32, r.orb_kp.len() as u32)];
        for (norm, dl, dr, nl, nr, off_l, off_r) in kinds {
            if nl == 0 || nr == 0 {
                continue;
            }
            let slot = if norm == core::NORM_HAMMING { &mut self.hamming } else { &mut self.l2 };
            let bf = match slot {
                Some(b) => b,
                None => slot.insert(BFMatcher::create(norm, false)?),
            };
            self.knn.clear();
            bf.knn_train_match(dl, dr, &mut self.knn, 2, &core::no_array(), false)?;
            ratio_filter(&self.knn, cfg.ratio, &mut self.kept);
            if cfg.cross_check {
                self.back.clear();
                bf.train_match(dr, dl, &mut self.back, &core::no_array())?;
                cross_check_filter(&mut self.kept, &self.back);
            }
            for m in &self.kept {
                let right = m.train_idx as u32 + off_r;
                let hint = r.point(right as usize).unwrap_or((f32::NAN, f32::NAN));
                out.push(Tentative { left: m.query_idx as u32 + off_l, right, distance: m.distance, hint });
            }
        }
        sort_by_distance(out, &mut self.by_distance, &mut self.sorted);
        Ok(())
    }

    /// Ratio-test matching restricted to the epipolar band, then (with `propagate`) a second pass
    /// in a narrow disparity window predicted from the first; one left point per right point
    /// (the closer wins). Writes `out`, sorted by distance.
    pub fn match_band(&mut self, cfg: &MatchConfig, band: &Band, l: &FeatureSet, r: &FeatureSet, out: &mut Vec<Tentative>) -> Result<(), PipelineError> {
        out.clear();
        if !cfg.enabled {
            return Ok(());
        }
        self.window.clear();
        self.band_pass(cfg, band, l, r, out)?;
        if cfg.propagate && out.len() > cfg.neighbours {
            self.predict(cfg, band, l, r, out);
            out.clear();
            self.band_pass(cfg, band, l, r, out)?;
        }
        // Uniqueness: a right key point keeps only its best left partner.
        sort_by_distance(out, &mut self.by_distance, &mut self.sorted);
        let taken = &mut self.taken;
        taken.clear();
        taken.resize(r.len(), false);
        out.retain(|m| m.right == NO_KEYPOINT || !taken.get_mut(m.right as usize).is_some_and(|t| std::mem::replace(t, true)));
        Ok(())
    }

    fn band_pass(&mut self, cfg: &MatchConfig, band: &Band, l: &FeatureSet, r: &FeatureSet, out: &mut Vec<Tentative>) -> Result<(), PipelineError> {
        let (lo, so) = (l.orb_kp.len(), r.orb_kp.len());
        self.band_kind(cfg, band, &l.orb_kp, &l.orb_desc, &r.orb_kp, &r.orb_desc, true, 0, 0, out)?;
        self.band_kind(cfg, band, &l.sift_kp, &l.sift_desc, &r.sift_kp, &r.sift_desc, false, lo as u32, so as u32, out)
    }

    /// Sets `self.window[i]` for every left point: the predicted disparity ± the window.
    fn predict(&mut self, cfg: &MatchConfig, band: &Band, l: &FeatureSet, r: &FeatureSet, first: &[Tentative]) {
        self.seeds.clear();
        for m in first {
            if let (Some(pl), Some(pr)) = (l.point(m.left as usize), r.point(m.right as usize)) {
                let ((ul, vl), (ur, _)) = (band.uv(pl), band.uv(pr));
                self.seeds.push((ul, vl, ul - ur));
            }
        }
        let k = cfg.neighbours.min(self.seeds.len()).max(1);
        self.window.clear();
        for i in 0..l.len() {
            let Some(p) = l.point(i) else {
                self.window.push(None);
                continue;
            };
            let (u, v) = band.uv(p);
            self.near.clear();
            self.near.extend(self.seeds.iter().map(|&(su, sv, d)| ((su - u).powi(2) + (sv - v).powi(2), d)));
            self.near.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
            let nb = &mut self.near[..k];
            nb.sort_by(|a, b| a.1.total_cmp(&b.1));
            let d = nb[k / 2].1;
            let w = cfg.window_px + cfg.window_frac * d.abs();
            self.window.push(Some((d - w, d + w)));
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn band_kind(&mut self, cfg: &MatchConfig, band: &Band, kl: &Vector<opencv::core::KeyPoint>, dl: &Mat, kr: &Vector<opencv::core::KeyPoint>, dr: &Mat, binary: bool, off_l: u32, off_r: u32, out: &mut Vec<Tentative>) -> Result<(), PipelineError> {
        if kl.is_empty() || kr.is_empty() || dl.rows() as usize != kl.len() || dr.rows() as usize != kr.len() {
            return Ok(());
        }
        let Matcher { order, cands, window: windows, right_pts: pr, right_best, .. } = self;
        let first_out = out.len();
        right_best.clear();
        right_best.resize(kr.len(), (f32::INFINITY, u32::MAX));
        pr.clear();
        pr.extend(kr.iter().map(|k| (k.pt().x, k.pt().y)));
        // Right points sorted by their across-baseline coordinate v for a band lookup.
        order.clear();
        order.extend(pr.iter().enumerate().map(|(i, &p)| (band.uv(p).1 as f32, i as u32)));
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        let propagated = !windows.is_empty();
        for (i, kp) in kl.iter().enumerate() {
            let pl = (kp.pt().x, kp.pt().y);
            let (ul, vl) = band.uv(pl);
            let vl = vl as f32;
            let window = if propagated {
                match windows.get(i + off_l as usize).copied().flatten() {
                    Some(w) => Some(w),
                    None => continue,
                }
            } else {
                None
            };
            let start = order.partition_point(|e| e.0 < vl - band.half_px as f32);
            cands.clear();
            for &(v, j) in &order[start..] {
                if v > vl + band.half_px as f32 {
                    break;
                }
                let ju = j as usize;
                if !band.admits(pl, pr[ju]) {
                    continue;
                }
                if let Some((a, b)) = window {
                    let d = ul - band.uv(pr[ju]).0;
                    if d < a || d > b {
                        continue;
                    }
                }
                let d = if binary { hamming(dl.at_row::<u8>(i as i32)?, dr.at_row::<u8>(ju as i32)?) } else { l2(dl.at_row::<f32>(i as i32)?, dr.at_row::<f32>(ju as i32)?) };
                cands.push((d, j));
                // The band relation is symmetric, so the pairs seen here are every right point's candidates too.
                if d < right_best[ju].0 {
                    right_best[ju] = (d, i as u32);
                }
            }
            let fill = |out: &mut Vec<Tentative>| {
                if let (true, Some((a, b))) = (cfg.fill, window) {
                    let u = ul - 0.5 * (a + b);
                    let (vl64, u32_) = (vl as f64, u as f32);
                    let hint = if band.vertical { (vl64 as f32, u32_) } else { (u32_, vl64 as f32) };
                    out.push(Tentative { left: i as u32 + off_l, right: NO_KEYPOINT, distance: f32::INFINITY, hint });
                }
            };
            let Some(&(best, best_j)) = cands.iter().min_by(|a, b| a.0.total_cmp(&b.0)) else {
                fill(out);
                continue;
            };
            let bp = pr[best_j as usize];
            // The competitor: the best other candidate; in the propagated pass only one that is
            // spatially distinct from the winner (a near-duplicate detection is the same spot).
            let distinct = if propagated { cfg.distinct_px } else { 0.0 };
            let second = cands
                .iter()
                .filter(|&&(_, j)| j != best_j && { let q = pr[j as usize]; (q.0 - bp.0).hypot(q.1 - bp.1) > distinct })
                .map(|c| c.0)
                .fold(f32::INFINITY, f32::min);
            let lone_max = if binary { cfg.lone_max_hamming } else { cfg.lone_max_l2 };
            let ratio = if propagated { cfg.window_ratio } else { cfg.ratio };
            let ok = if second.is_finite() { best < ratio * second } else { best <= lone_max };
            if ok {
                out.push(Tentative { left: i as u32 + off_l, right: best_j + off_r, distance: best, hint: bp });
            } else {
                fill(out);
            }
        }
        if cfg.cross_check {
            // In place (no allocation): keep this kind's matches whose right point agrees.
            let mut kept = first_out;
            for k in first_out..out.len() {
                let m = out[k];
                if m.right == NO_KEYPOINT || right_best.get((m.right - off_r) as usize).is_some_and(|&(_, i)| i + off_l == m.left) {
                    out[kept] = m;
                    kept += 1;
                }
            }
            out.truncate(kept);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn knn(lists: &[&[(i32, i32, f32)]]) -> Vector<Vector<DMatch>> {
        lists.iter().map(|l| l.iter().map(|&(q, t, d)| DMatch::new(q, t, d).unwrap()).collect::<Vector<DMatch>>()).collect()
    }

    #[test]
    fn ratio_test_by_hand() {
        // 0: 10 < 0.75·20 keep; 1: 15 = 0.75·20 reject (strict); 2: 16 vs 20 reject; 3: lone keep; 4: empty.
        let k = knn(&[&[(0, 5, 10.0), (0, 6, 20.0)], &[(1, 5, 15.0), (1, 7, 20.0)], &[(2, 1, 16.0), (2, 2, 20.0)], &[(3, 9, 50.0)], &[]]);
        let mut out = Vec::new();
        ratio_filter(&k, 0.75, &mut out);
        let got: Vec<(i32, i32)> = out.iter().map(|m| (m.query_idx, m.train_idx)).collect();
        assert_eq!(got, vec![(0, 5), (3, 9)]);
    }

    #[test]
    fn bf_on_hand_built_binary_descriptors() {
        // Left 0 equals right 1 exactly; left 1 is 1 bit from right 0 and 2 bits from right 2 (ambiguous).
        let l = [[0u8; 32], [0xFF; 32]];
        let mut r = [[0x0Fu8; 32], [0u8; 32], [0xFF; 32]];
        r[0] = [0xFF; 32];
        r[0][0] = 0xFE;
        r[2][0] = 0xFC;
        let mut ls = FeatureSet::default();
        let mut rs = FeatureSet::default();
        ls.orb_desc = Mat::from_slice_2d(&l).unwrap();
        rs.orb_desc = Mat::from_slice_2d(&r).unwrap();
        for i in 0..2 {
            ls.orb_kp.push(opencv::core::KeyPoint::new_coords(i as f32, 0.0, 7.0, -1.0, 0.0, 0, -1).unwrap());
        }
        for i in 0..3 {
            rs.orb_kp.push(opencv::core::KeyPoint::new_coords(i as f32, 0.0, 7.0, -1.0, 0.0, 0, -1).unwrap());
        }
        let mut m = Matcher::default();
        let mut out = Vec::new();
        m.match_all(&MatchConfig::default(), &ls, &rs, &mut out).unwrap();
        // Left 1: best 1 bit, second 2 bits: 1 < 0.75·2 keeps it; left 0: 0 < 0.75·248.
        assert_eq!(out.iter().map(|t| (t.left, t.right, t.distance)).collect::<Vec<_>>(), vec![(0, 1, 0.0), (1, 0, 1.0)]);
        m.match_all(&MatchConfig { ratio: 0.4, ..Default::default() }, &ls, &rs, &mut out).unwrap();
        assert_eq!(out.iter().map(|t| (t.left, t.right)).collect::<Vec<_>>(), vec![(0, 1)]);
    }

    /// 32-byte descriptor with the given bits set.
    fn bits(set: impl IntoIterator<Item = usize>) -> [u8; 32] {
        let mut d = [0u8; 32];
        for b in set {
            d[b / 8] |= 1 << (b % 8);
        }
        d
    }

    fn orb_set(points: &[(f32, f32)], desc: &[[u8; 32]]) -> FeatureSet {
        let mut s = FeatureSet { orb_desc: Mat::from_slice_2d(desc).unwrap(), ..FeatureSet::default() };
        for &(x, y) in points {
            s.orb_kp.push(opencv::core::KeyPoint::new_coords(x, y, 7.0, -1.0, 0.0, 0, -1).unwrap());
        }
        s
    }

    #[test]
    fn mutual_best_match_rejects_an_occluded_point_that_takes_a_visible_ones_partner() {
        // R0 is the true partner of L0, which sits in a repeated pattern (R0 and R2 both 4–5
        // bits away), so L0's own ratio test fails. L1 (occluded: no partner) resembles R0 at
        // 8 bits and passes its ratio test against R2 (17 bits); nothing else claims R0, so the
        // right-side uniqueness keeps L1 → R0. R0's own best left partner is L0: left–right
        // consistency rejects it.
        let l = orb_set(&[(50.0, 10.0), (45.0, 10.0)], &[bits(0..4), bits(100..108)]);
        let r = orb_set(&[(30.0, 10.0), (28.0, 10.0), (20.0, 10.0)], &[bits([]), bits(0..9), bits(0..256)]);
        let band = Band { half_px: 2.0, min_disp: 0.0, max_disp: 100.0, vertical: false };
        let mut m = Matcher::default();
        let mut out = Vec::new();
        let cfg = MatchConfig { propagate: false, fill: false, ..MatchConfig::default() };
        m.match_band(&cfg, &band, &l, &r, &mut out).unwrap();
        assert_eq!(out.iter().map(|t| (t.left, t.right)).collect::<Vec<_>>(), vec![(1, 0)], "without the check the occluded point keeps R0");
        m.match_band(&MatchConfig { cross_check: true, ..cfg }, &band, &l, &r, &mut out).unwrap();
        assert!(out.is_empty(), "mutual best match must reject L1 → R0: {out:?}");
    }

    #[test]
    fn band_admits_rows_and_disparity() {
        let b = Band { half_px: 1.0, min_disp: 2.0, max_disp: 10.0, vertical: false };
        assert!(b.admits((20.0, 5.0), (15.0, 5.5)));
        assert!(!b.admits((20.0, 5.0), (15.0, 6.5)), "row off by 1.5");
        assert!(!b.admits((20.0, 5.0), (21.0, 5.0)), "negative disparity");
        assert!(!b.admits((20.0, 5.0), (5.0, 5.0)), "disparity 15 too large");
        let v = Band { vertical: true, ..b };
        assert!(v.admits((5.0, 20.0), (5.5, 15.0)));
    }
}
