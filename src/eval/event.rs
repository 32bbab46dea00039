//! An icing event as the device loop lived it: one row per frame (`event.csv`, written by
//! `icesight simulate --out`), and its scores against the truth (`icesight eval --events`).

use super::EvalError;
use crate::alarm::AlarmStatus;
use crate::measure::{Measurement, Quality};
use std::path::Path;

/// One frame of an event, as the registers showed it after that frame, with its truth.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct EventRow {
    /// Measurement number (1 = first frame).
    pub frame: u32,
    /// The pair's folder name.
    pub pair: String,
    /// Loop time of the frame (s; simulated with the virtual clock).
    pub time_s: f64,
    /// True radial thickness (mm), when the folder has an event `truth.json`.
    pub truth_t_mm: Option<f64>,
    /// True iced diameter (mm).
    pub truth_d_mm: Option<f64>,
    /// The camera was lost on this frame (truth).
    pub truth_dropout: bool,
    /// Measured diameter (mm).
    pub d_mm: Option<f64>,
    /// Its 1σ (mm).
    pub d_sigma_mm: Option<f64>,
    /// Measured radial thickness (mm).
    pub t_mm: Option<f64>,
    /// Its 1σ (mm).
    pub t_sigma_mm: Option<f64>,
    /// Measured distance (m).
    pub distance_m: Option<f64>,
    /// `ok`, `degraded` or `invalid`.
    pub quality: String,
    /// The measurement's reason.
    pub reason: String,
    /// What the alarm did with the answer (`used`, `gated`, `too_fast`, ...).
    pub answer_use: String,
    /// Filtered thickness the level is decided on (mm).
    pub filtered_t_mm: Option<f64>,
    /// Its 1σ (mm).
    pub filtered_sigma_mm: Option<f64>,
    /// Input register `alarm_level`: 0 normal, 1 warning, 2 alarm, 3 fault.
    pub alarm_level: u16,
    /// Input register `ice_level`: 0 normal, 1 warning, 2 alarm.
    pub ice_level: u16,
    /// Input register `fault_code`.
    pub fault_code: u16,
    /// Discrete input `loop_stale` as the loop published it (no frame measured for
    /// 2 × interval + 30 s on the loop's clock).
    pub loop_stale: bool,
    /// Accretion rate (mm/h).
    pub rate_mm_per_h: Option<f64>,
    /// Forecast time to the alarm threshold (h).
    pub time_to_alarm_h: Option<f64>,
    /// Warning threshold in force (mm).
    pub warning_mm: f64,
    /// Alarm threshold in force (mm).
    pub alarm_mm: f64,
    /// Hysteresis in force (mm).
    pub hysteresis_mm: f64,
    /// Interval between frames (s).
    pub interval_s: f64,
}

fn fin(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// The truth of a frame folder: `(t_mm, d_mm, dropout)` from its `truth.json` (the `event`
/// object when there is one, else the scene's diameter and `bare_mm`).
pub fn frame_truth(dir: &Path, bare_mm: f64) -> Option<(Option<f64>, Option<f64>, bool)> {
    let text = std::fs::read_to_string(dir.join("truth.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    if let Some(e) = v.get("event") {
        let t = e.get("radial_thickness_mm").and_then(serde_json::Value::as_f64);
        let d = e.get("diameter_mm").and_then(serde_json::Value::as_f64);
        return Some((t, d, e.get("dropout").and_then(serde_json::Value::as_bool).unwrap_or(false)));
    }
    let d = v.get("diameter_mm").and_then(serde_json::Value::as_f64)?;
    Some((Some((d - bare_mm) / 2.0), Some(d), false))
}

impl EventRow {
    /// Whether the alarm used this frame's answer (`used`, or `restarted` the filter with it).
    pub fn answer_used(&self) -> bool {
        matches!(self.answer_use.as_str(), "used" | "restarted")
    }

    /// A row from one cycle of the loop.
    pub fn new(frame: u32, pair: &str, time_s: f64, m: &Measurement, a: &AlarmStatus) -> EventRow {
        let valid = m.quality != Quality::Invalid;
        let num = |v: f64| if valid { fin(v) } else { None };
        EventRow {
            frame,
            pair: pair.to_string(),
            time_s,
            d_mm: num(m.diameter_mm),
            d_sigma_mm: num(m.diameter_sigma_mm),
            t_mm: num(m.radial_thickness_mm),
            t_sigma_mm: num(m.radial_thickness_sigma_mm),
            distance_m: num(m.distance_m),
            quality: name(&m.quality),
            reason: name(&m.reason),
            answer_use: name(&a.verdict),
            filtered_t_mm: a.filtered_mm,
            filtered_sigma_mm: a.filtered_sigma_mm,
            alarm_level: a.level.code(),
            ice_level: a.ice_level as u16,
            fault_code: crate::alarm::fault_code(a.fault),
            rate_mm_per_h: a.rate_mm_per_h,
            time_to_alarm_h: a.time_to_alarm_h,
            ..EventRow::default()
        }
    }
}

/// The snake_case name serde gives a unit enum variant.
fn name<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default()
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or(String::new(), |x| format!("{x:.digits$}"))
}

/// The CSV header, in column order.
pub const COLUMNS: [&str; 27] = [
    "frame", "pair", "time_s", "truth_t_mm", "truth_d_mm", "truth_dropout", "d_mm", "d_sigma_mm", "t_mm", "t_sigma_mm", "distance_m", "quality", "reason", "answer_use",
    "filtered_t_mm", "filtered_sigma_mm", "alarm_level", "ice_level", "fault_code", "loop_stale", "rate_mm_per_h", "time_to_alarm_h", "warning_mm", "alarm_mm", "hysteresis_mm", "interval_s", "time_h",
];

impl EventRow {
    fn cells(&self) -> [String; 27] {
        [
            self.frame.to_string(),
            self.pair.replace(',', "_"),
            format!("{:.1}", self.time_s),
            opt(self.truth_t_mm, 3),
            opt(self.truth_d_mm, 3),
            u8::from(self.truth_dropout).to_string(),
            opt(self.d_mm, 3),
            opt(self.d_sigma_mm, 3),
            opt(self.t_mm, 3),
            opt(self.t_sigma_mm, 3),
            opt(self.distance_m, 4),
            self.quality.clone(),
            self.reason.clone(),
            self.answer_use.clone(),
            opt(self.filtered_t_mm, 3),
            opt(self.filtered_sigma_mm, 3),
            self.alarm_level.to_string(),
            self.ice_level.to_string(),
            self.fault_code.to_string(),
            u8::from(self.loop_stale).to_string(),
            opt(self.rate_mm_per_h, 3),
            opt(self.time_to_alarm_h, 3),
            format!("{:.2}", self.warning_mm),
            format!("{:.2}", self.alarm_mm),
            format!("{:.2}", self.hysteresis_mm),
            format!("{:.1}", self.interval_s),
            format!("{:.4}", self.time_s / 3600.0),
        ]
    }
}

/// Writes `event.csv` (header row, one row per frame).
pub fn write_csv(path: &Path, rows: &[EventRow]) -> Result<(), EvalError> {
    let mut text = COLUMNS.join(",");
    text.push('\n');
    for r in rows {
        text.push_str(&r.cells().join(","));
        text.push('\n');
    }
    std::fs::write(path, text).map_err(|e| EvalError::File { path: path.to_path_buf(), message: e.to_string() })
}

/// Reads an `event.csv` (a folder holding one, or the file).
pub fn read_csv(path: &Path) -> Result<Vec<EventRow>, EvalError> {
    let p = if path.is_dir() { path.join("event.csv") } else { path.to_path_buf() };
    let bad = |line: usize, m: String| EvalError::File { path: p.clone(), message: format!("line {line}: {m}") };
    let text = std::fs::read_to_string(&p).map_err(|e| EvalError::File { path: p.clone(), message: e.to_string() })?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let idx: Vec<Option<usize>> = COLUMNS.iter().map(|c| col(c)).collect();
    if let Some(missing) = COLUMNS.iter().zip(&idx).find(|(_, i)| i.is_none()).map(|(c, _)| c) {
        return Err(bad(1, format!("no column {missing} (not an event.csv from icesight simulate --out?)")));
    }
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let cells: Vec<&str> = line.split(',').collect();
        let get = |k: usize| idx[k].and_then(|i| cells.get(i)).copied().unwrap_or("");
        let num = |k: usize| -> Result<Option<f64>, EvalError> {
            let c = get(k);
            if c.is_empty() {
                return Ok(None);
            }
            c.parse::<f64>().map(Some).map_err(|_| bad(n + 2, format!("{}: {c:?} is not a number", COLUMNS[k])))
        };
        let req = |k: usize| -> Result<f64, EvalError> { num(k)?.ok_or_else(|| bad(n + 2, format!("{} is empty", COLUMNS[k]))) };
        rows.push(EventRow {
            frame: req(0)? as u32,
            pair: get(1).to_string(),
            time_s: req(2)?,
            truth_t_mm: num(3)?,
            truth_d_mm: num(4)?,
            truth_dropout: get(5) == "1",
            d_mm: num(6)?,
            d_sigma_mm: num(7)?,
            t_mm: num(8)?,
            t_sigma_mm: num(9)?,
            distance_m: num(10)?,
            quality: get(11).to_string(),
            reason: get(12).to_string(),
            answer_use: get(13).to_string(),
            filtered_t_mm: num(14)?,
            filtered_sigma_mm: num(15)?,
            alarm_level: req(16)? as u16,
            ice_level: req(17)? as u16,
            fault_code: req(18)? as u16,
            loop_stale: get(19) == "1",
            rate_mm_per_h: num(20)?,
            time_to_alarm_h: num(21)?,
            warning_mm: req(22)?,
            alarm_mm: req(23)?,
            hysteresis_mm: req(24)?,
            interval_s: req(25)?,
        });
    }
    if rows.is_empty() {
        return Err(bad(2, "no rows".into()));
    }
    Ok(rows)
}
