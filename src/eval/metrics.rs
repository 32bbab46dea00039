//! Precision, recall and F1 of one pair, in input-image pixels (issue 3's definitions):
//! a kept match is a true positive when its right point lies within the tolerance (2 px) of the
//! true correspondence of its left point, else a false positive; a false negative is a left key
//! point whose true correspondence is visible and has a right key point within the tolerance,
//! but that no kept match pairs correctly.

use super::truth::GroundTruth;
use crate::pipeline::MatchResult;
use serde::Serialize;

/// The true-positive tolerance of issue 3 (px).
pub const TOLERANCE_PX: f64 = 2.0;

/// Counts and rates of one pair.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PairScore {
    /// Left key points.
    pub keypoints_left: usize,
    /// Right key points.
    pub keypoints_right: usize,
    /// Kept (inlier) matches.
    pub kept: usize,
    /// Kept matches within the tolerance of the truth.
    pub tp: usize,
    /// Kept matches that are not.
    pub fp: usize,
    /// Kept matches on pixels without ground truth (not counted in precision).
    pub unknown: usize,
    /// Matchable left key points not correctly matched.
    #[serde(rename = "fn")]
    pub fn_: usize,
    /// Left key points with a visible truth and a right key point within the tolerance of it.
    pub matchable: usize,
    /// TP / (TP + FP); 0 when nothing is kept.
    pub precision: f64,
    /// TP / (TP + FN); 0 when there is nothing to find.
    pub recall: f64,
    /// Harmonic mean of precision and recall; 0 when both are 0.
    pub f1: f64,
    /// True positives whose left point is on the conductor.
    pub conductor_tp: usize,
    /// False positives whose left point is on the conductor.
    pub conductor_fp: usize,
    /// Diagnosis of the false negatives: a correct tentative match removed by refinement.
    pub fn_refined_out: usize,
    /// False negatives whose tentative match went to a wrong right point.
    pub fn_wrong: usize,
    /// False negatives with no tentative match at all (ratio test, band, uniqueness).
    pub fn_unmatched: usize,
}

/// Right key points bucketed on a grid of `cell` px for radius queries.
struct Grid {
    cell: f64,
    cols: usize,
    rows: usize,
    buckets: Vec<Vec<[f64; 2]>>,
}

impl Grid {
    fn new(points: &[[f64; 2]], cell: f64) -> Grid {
        let maxx = points.iter().map(|p| p[0]).fold(0.0, f64::max);
        let maxy = points.iter().map(|p| p[1]).fold(0.0, f64::max);
        let cols = ((maxx.max(0.0) / cell) as usize + 2).min(1 << 14);
        let rows = ((maxy.max(0.0) / cell) as usize + 2).min(1 << 14);
        let mut buckets = vec![Vec::new(); cols * rows];
        for p in points.iter().filter(|p| p[0].is_finite() && p[1].is_finite()) {
            let (c, r) = (((p[0].max(0.0) / cell) as usize).min(cols - 1), ((p[1].max(0.0) / cell) as usize).min(rows - 1));
            buckets[r * cols + c].push(*p);
        }
        Grid { cell, cols, rows, buckets }
    }

    fn any_within(&self, x: f64, y: f64, tol: f64) -> bool {
        let (c0, c1) = (((x - tol) / self.cell).floor().max(0.0) as usize, ((x + tol) / self.cell).floor().max(0.0) as usize);
        let (r0, r1) = (((y - tol) / self.cell).floor().max(0.0) as usize, ((y + tol) / self.cell).floor().max(0.0) as usize);
        for r in r0..=r1.min(self.rows - 1) {
            for c in c0..=c1.min(self.cols - 1) {
                if self.buckets[r * self.cols + c].iter().any(|p| (p[0] - x).powi(2) + (p[1] - y).powi(2) <= tol * tol) {
                    return true;
                }
            }
        }
        false
    }
}

/// Scores one pipeline result against the truth.
pub fn score(result: &MatchResult, truth: &dyn GroundTruth, tol: f64) -> PairScore {
    let truth_of: Vec<Option<(f64, f64)>> = result.keypoints_left.iter().map(|p| truth.correspond(p[0], p[1])).collect();
    let grid = Grid::new(&result.keypoints_right, tol.max(0.5));
    let mut correct = vec![false; result.keypoints_left.len()];
    let mut s = PairScore { keypoints_left: result.keypoints_left.len(), keypoints_right: result.keypoints_right.len(), ..PairScore::default() };
    for m in result.matches.iter().filter(|m| m.inlier) {
        s.kept += 1;
        if !truth.known(m.left[0], m.left[1]) {
            s.unknown += 1;
            continue;
        }
        let t = truth_of.get(m.left_index as usize).copied().flatten();
        match t {
            Some((x, y)) if (m.right[0] - x).powi(2) + (m.right[1] - y).powi(2) <= tol * tol => {
                s.tp += 1;
                if let Some(c) = correct.get_mut(m.left_index as usize) {
                    *c = true;
                }
                if truth.on_conductor(m.left[0], m.left[1]) {
                    s.conductor_tp += 1;
                }
            }
            _ => {
                s.fp += 1;
                if truth.on_conductor(m.left[0], m.left[1]) {
                    s.conductor_fp += 1;
                }
            }
        }
    }
    // The tentative match of each left point (first by distance) for the FN diagnosis.
    let mut tentative: Vec<Option<[f64; 2]>> = vec![None; result.keypoints_left.len()];
    for m in &result.matches {
        if let Some(t) = tentative.get_mut(m.left_index as usize) {
            t.get_or_insert(m.right);
        }
    }
    for (i, t) in truth_of.iter().enumerate() {
        let Some((x, y)) = *t else { continue };
        if grid.any_within(x, y, tol) {
            s.matchable += 1;
            if !correct[i] {
                s.fn_ += 1;
                match tentative[i] {
                    Some(r) if (r[0] - x).powi(2) + (r[1] - y).powi(2) <= tol * tol => s.fn_refined_out += 1,
                    Some(_) => s.fn_wrong += 1,
                    None => s.fn_unmatched += 1,
                }
            }
        }
    }
    s.precision = if s.tp + s.fp > 0 { s.tp as f64 / (s.tp + s.fp) as f64 } else { 0.0 };
    s.recall = if s.tp + s.fn_ > 0 { s.tp as f64 / (s.tp + s.fn_) as f64 } else { 0.0 };
    s.f1 = if s.precision + s.recall > 0.0 { 2.0 * s.precision * s.recall / (s.precision + s.recall) } else { 0.0 };
    s
}

/// Mean and sample standard deviation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MeanSd {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 for fewer than two values).
    pub sd: f64,
}

impl MeanSd {
    /// Of a list of values (0 ± 0 when empty).
    pub fn of(values: &[f64]) -> MeanSd {
        let n = values.len();
        if n == 0 {
            return MeanSd::default();
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let sd = if n > 1 { (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt() } else { 0.0 };
        MeanSd { mean, sd }
    }
}

impl std::fmt::Display for MeanSd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = f.precision().unwrap_or(3);
        write!(f, "{:.p$} ± {:.p$}", self.mean, self.sd, p = p)
    }
}
