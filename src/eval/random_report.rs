//! The randomized evaluation's table: per class, counts by quality, MAE of `ok` answers, wrong
//! answers, σ coverage and the reasons; then every wrong or invalid scene, to replay.

use super::random::{Class, SceneRecord, Verdict};
use crate::measure::Quality;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write;

/// One row of the table.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ClassSummary {
    /// Scenes.
    pub scenes: usize,
    /// `ok` answers.
    pub ok: usize,
    /// `degraded` answers.
    pub degraded: usize,
    /// `invalid` answers.
    pub invalid: usize,
    /// Mean absolute error of `ok` answers (mm).
    pub mae_ok_mm: f64,
    /// `ok` answers off by more than max(3 mm, 3σ).
    pub wrong_ok: usize,
    /// `degraded` answers off by more than 3σ.
    pub wrong_degraded: usize,
    /// Share of `ok` errors within 1σ.
    pub ok_within_1sigma: f64,
    /// Share of `ok` errors within 2σ.
    pub ok_within_2sigma: f64,
    /// Reason codes of degraded and invalid answers, with counts.
    pub reasons: BTreeMap<String, usize>,
    /// Mean render and measurement time per scene (s).
    pub render_s: f64,
    /// Mean measurement time per scene (s).
    pub measure_s: f64,
}

/// Summarises a set of records.
pub fn summarise<'a>(records: impl IntoIterator<Item = &'a SceneRecord>) -> ClassSummary {
    let mut s = ClassSummary::default();
    let (mut abs, mut in1, mut in2) = (0.0, 0, 0);
    for r in records {
        s.scenes += 1;
        s.render_s += r.render_s;
        s.measure_s += r.measure_s;
        match r.answer.quality {
            Quality::Ok => {
                s.ok += 1;
                abs += r.error_mm.abs();
                let sigma = r.answer.diameter_sigma_mm;
                in1 += usize::from(r.error_mm.abs() <= sigma);
                in2 += usize::from(r.error_mm.abs() <= 2.0 * sigma);
            }
            Quality::Degraded => s.degraded += 1,
            Quality::Invalid => s.invalid += 1,
        }
        match r.verdict {
            Verdict::WrongOk => s.wrong_ok += 1,
            Verdict::WrongDegraded => s.wrong_degraded += 1,
            _ => {}
        }
        if r.answer.quality != Quality::Ok {
            let name = serde_json::to_value(r.answer.reason).ok().and_then(|v| v.as_str().map(str::to_owned)).unwrap_or_else(|| format!("{:?}", r.answer.reason));
            *s.reasons.entry(name).or_default() += 1;
        }
    }
    let ok = s.ok.max(1) as f64;
    s.mae_ok_mm = if s.ok > 0 { abs / ok } else { f64::NAN };
    s.ok_within_1sigma = if s.ok > 0 { in1 as f64 / ok } else { f64::NAN };
    s.ok_within_2sigma = if s.ok > 0 { in2 as f64 / ok } else { f64::NAN };
    let n = s.scenes.max(1) as f64;
    s.render_s /= n;
    s.measure_s /= n;
    s
}

/// The table per class and all, as Markdown.
pub fn table(records: &[SceneRecord]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "| class | scenes | ok | degraded | invalid | MAE ok (mm) | wrong ok | wrong degraded | ok ≤ 1σ | ok ≤ 2σ | reasons (not ok) | render / measure (s) |");
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut rows: Vec<(&str, ClassSummary)> = Class::ALL.iter().map(|c| (c.label(), summarise(records.iter().filter(|r| r.class == *c)))).collect();
    rows.push(("all", summarise(records)));
    for (label, s) in rows {
        let pct = |x: f64| if x.is_nan() { "—".to_string() } else { format!("{:.0} %", 100.0 * x) };
        let mae = if s.mae_ok_mm.is_nan() { "—".to_string() } else { format!("{:.3}", s.mae_ok_mm) };
        let reasons = s.reasons.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ");
        let _ = writeln!(
            out,
            "| {label} | {} | {} | {} | {} | {mae} | {} | {} | {} | {} | {} | {:.1} / {:.2} |",
            s.scenes,
            s.ok,
            s.degraded,
            s.invalid,
            s.wrong_ok,
            s.wrong_degraded,
            pct(s.ok_within_1sigma),
            pct(s.ok_within_2sigma),
            if reasons.is_empty() { "—".into() } else { reasons },
            s.render_s,
            s.measure_s
        );
    }
    out
}

/// Every wrong answer (and, with `invalid`, every invalid one): seed, truth, answer, stage.
pub fn failures(records: &[SceneRecord], invalid: bool) -> String {
    let mut out = String::new();
    for r in records.iter().filter(|r| matches!(r.verdict, Verdict::WrongOk | Verdict::WrongDegraded) || (invalid && r.verdict == Verdict::Invalid)) {
        let reason = serde_json::to_value(r.answer.reason).ok().and_then(|v| v.as_str().map(str::to_owned)).unwrap_or_default();
        let answer = if r.verdict == Verdict::Invalid {
            format!("invalid ({reason})")
        } else {
            format!("{:.2} ± {:.2} mm {:?} ({reason}), err {:+.2} mm, distance {:.3} m (true {:.3})", r.answer.diameter_mm, r.answer.diameter_sigma_mm, r.answer.quality, r.error_mm, r.answer.distance_m, r.true_distance_m)
        };
        let _ = writeln!(out, "seed {:>5} {:?} [{}]: true {:.1} mm at {:.2} m ({:.0} px); {answer}; {}", r.seed, r.verdict, r.stage, r.true_diameter_mm, r.true_distance_m, r.width_px, r.summary);
    }
    out
}
