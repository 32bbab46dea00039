//! The per-pair table and the paper-Table-1-like summary (mean ± sd per method), text and JSON.

use super::metrics::MeanSd;
use super::run::PairOutcome;
use crate::pipeline::Method;
use serde::Serialize;
use std::fmt::Write;

/// True conductor matches a pair needs for a thickness measurement (issue 3's target).
pub const CONDUCTOR_MATCHES_NEEDED: usize = 30;

/// One method over all pairs. Failed pairs count as zeros in the means.
#[derive(Debug, Clone, Serialize)]
pub struct MethodSummary {
    /// Method.
    pub method: Method,
    /// Pairs run.
    pub pairs: usize,
    /// Pairs that failed (bad input or pipeline error).
    pub failed: usize,
    /// Precision (a pair that kept nothing counts as 0).
    pub precision: MeanSd,
    /// Precision over the pairs that kept at least one match (a pair without matches has no
    /// wrong one; the conductor share below counts it as a miss).
    pub precision_kept: MeanSd,
    /// Pairs that kept no match with known truth.
    pub empty: usize,
    /// Σ TP / Σ (TP + FP) over all pairs.
    pub pooled_precision: f64,
    /// Recall.
    pub recall: MeanSd,
    /// F1.
    pub f1: MeanSd,
    /// Total time per pair (ms).
    pub time_ms: MeanSd,
    /// True matches on the conductor per pair.
    pub conductor_tp: MeanSd,
    /// Fraction of pairs with at least [`CONDUCTOR_MATCHES_NEEDED`] true conductor matches.
    pub conductor_ok_fraction: f64,
    /// Mean time of each stage (ms), pipeline order.
    pub stage_ms: Vec<(String, f64)>,
}

/// Everything `icesight eval` reports.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// Every (pair, method) outcome, pair-major.
    pub pairs: Vec<PairOutcome>,
    /// One line per method.
    pub summary: Vec<MethodSummary>,
}

impl EvalReport {
    /// Summarises outcomes for the methods, in that order.
    pub fn new(pairs: Vec<PairOutcome>, methods: &[Method]) -> EvalReport {
        let summary = methods
            .iter()
            .map(|&m| {
                let v: Vec<&PairOutcome> = pairs.iter().filter(|o| o.method == m).collect();
                let col = |f: &dyn Fn(&PairOutcome) -> f64| MeanSd::of(&v.iter().map(|o| f(o)).collect::<Vec<_>>());
                let ok = v.iter().filter(|o| o.error.is_none()).collect::<Vec<_>>();
                let n_stage = crate::pipeline::Timings::default().stages().len();
                let stage_ms = (0..n_stage)
                    .map(|i| {
                        let name = crate::pipeline::Timings::default().stages()[i].0.to_string();
                        let mean = if ok.is_empty() { 0.0 } else { ok.iter().map(|o| o.timings.stages()[i].1).sum::<f64>() / ok.len() as f64 };
                        (name, mean)
                    })
                    .collect();
                let scored: Vec<&&PairOutcome> = v.iter().filter(|o| o.score.tp + o.score.fp > 0).collect();
                let (tp, fp) = v.iter().fold((0, 0), |(t, f), o| (t + o.score.tp, f + o.score.fp));
                MethodSummary {
                    method: m,
                    precision_kept: MeanSd::of(&scored.iter().map(|o| o.score.precision).collect::<Vec<_>>()),
                    empty: v.len() - scored.len(),
                    pooled_precision: if tp + fp > 0 { tp as f64 / (tp + fp) as f64 } else { 0.0 },
                    pairs: v.len(),
                    failed: v.len() - ok.len(),
                    precision: col(&|o| o.score.precision),
                    recall: col(&|o| o.score.recall),
                    f1: col(&|o| o.score.f1),
                    time_ms: MeanSd::of(&ok.iter().map(|o| o.timings.total_ms).collect::<Vec<_>>()),
                    conductor_tp: col(&|o| o.score.conductor_tp as f64),
                    conductor_ok_fraction: if v.is_empty() { 0.0 } else { v.iter().filter(|o| o.score.conductor_tp >= CONDUCTOR_MATCHES_NEEDED).count() as f64 / v.len() as f64 },
                    stage_ms,
                }
            })
            .collect();
        EvalReport { pairs, summary }
    }

    /// Failed outcomes, `(pair, method, error)`.
    pub fn failures(&self) -> impl Iterator<Item = (&str, Method, &str)> {
        self.pairs.iter().filter_map(|o| o.error.as_deref().map(|e| (o.pair.as_str(), o.method, e)))
    }

    /// The per-pair table.
    pub fn pair_table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "{:<24} {:<9} {:>6} {:>6} {:>6} {:>5} {:>5} {:>5} {:>6} {:>6} {:>6} {:>6} {:>9}", "pair", "method", "kp_l", "kp_r", "kept", "tp", "fp", "fn", "P", "R", "F1", "cond", "time_ms");
        for o in &self.pairs {
            let sc = &o.score;
            let _ = write!(s, "{:<24} {:<9} {:>6} {:>6} {:>6} {:>5} {:>5} {:>5} {:>6.3} {:>6.3} {:>6.3} {:>6} {:>9.1}", o.pair, o.method.name(), sc.keypoints_left, sc.keypoints_right, sc.kept, sc.tp, sc.fp, sc.fn_, sc.precision, sc.recall, sc.f1, sc.conductor_tp, o.timings.total_ms);
            if sc.fn_ > 0 {
                let _ = write!(s, "  fn: {} refined out, {} wrong, {} unmatched", sc.fn_refined_out, sc.fn_wrong, sc.fn_unmatched);
            }
            if let Some(e) = &o.error {
                let _ = write!(s, "  ERROR {e}");
            }
            s.push('\n');
        }
        s
    }

    /// The summary table (paper Table 1: mean ± sd of P, R, F1 and time per pair), then the
    /// mean time of each stage.
    pub fn summary_table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "{:<9} {:>5} {:>6} {:>15} {:>15} {:>15} {:>17} {:>13} {:>7}", "method", "pairs", "failed", "precision", "recall", "F1", "time_ms", "cond_tp", "cond≥30");
        for m in &self.summary {
            let _ = writeln!(
                s,
                "{:<9} {:>5} {:>6} {:>15} {:>15} {:>15} {:>17} {:>13} {:>7.2}",
                m.method.name(),
                m.pairs,
                m.failed,
                format!("{:.3}", m.precision),
                format!("{:.3}", m.recall),
                format!("{:.3}", m.f1),
                format!("{:.1}", m.time_ms),
                format!("{:.0}", m.conductor_tp),
                m.conductor_ok_fraction
            );
        }
        let _ = writeln!(s, "\nmean stage time per pair (ms):");
        let _ = write!(s, "{:<9}", "method");
        if let Some(m) = self.summary.first() {
            for (name, _) in &m.stage_ms {
                let _ = write!(s, " {name:>10}");
            }
        }
        s.push('\n');
        for m in &self.summary {
            let _ = write!(s, "{:<9}", m.method.name());
            for (_, v) in &m.stage_ms {
                let _ = write!(s, " {v:>10.2}");
            }
            s.push('\n');
        }
        s
    }
}
