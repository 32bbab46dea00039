//! Scores of one icing event (issue 15): false and missed alarms, the delay of the alarm after
//! the true crossing, the warning's lead, the time-to-alarm forecast, and camera dropouts.
//!
//! Definitions, on the debounced `ice_level` (the latch keeps `alarm_level` at alarm until an
//! operator acknowledges, by design, so it is not what is scored):
//! - a **false alarm** frame shows warning or alarm while the true thickness is below
//!   warning − hysteresis, except while a real drop clears through its confirmation and
//!   debounce (the first `CLEAR_GRACE` answers after the truth fell below that line);
//! - a **missed alarm** is a true crossing of the alarm threshold (truth stays above it for at
//!   least three frames) with no alarm level before the truth falls back; it is counted apart as
//!   *without data* when fewer than `MIN_ANSWERS` frames above the threshold had a measured
//!   number (no data, no level change: the box cannot raise it);
//! - the **delay** is frames from the first true frame at or above the alarm threshold to the
//!   first frame with `ice_level` alarm (negative: raised before the truth crossed);
//! - the **forecast** is scored on frames where the true rate has been the same positive value
//!   for the last hour (the "while the rate has been constant for an hour") and the truth
//!   is below the alarm threshold: |forecast − truth| / truth against 25 %, a frame with no
//!   forecast counting as a miss;
//! - a **dropout** (camera lost, truth) must show `alarm_level` fault with fault code 1 on its
//!   frames, `loop_stale` on exactly those of its frames that come more than
//!   2 × interval + 30 s after the last measured frame (and off again on the first frame after
//!   it), and the `ice_level` during it, and on the first frame after it unless that frame used
//!   an answer, must equal the one before it.

use super::event::EventRow;

/// Answers after the truth fell below warning − hysteresis during which a shown level is the
/// normal clearing (shed_confirm 3 + debounce_clear 5), not a false alarm.
pub const CLEAR_GRACE: usize = 8;
/// Target delay of the alarm after the true crossing (intervals).
pub const TARGET_DELAY: i64 = 3;
/// Measured numbers above the alarm threshold without which a missed alarm is one without data
/// (the default `debounce_raise`).
pub const MIN_ANSWERS: usize = 3;
/// Target relative error of the forecast.
pub const TARGET_FORECAST: f64 = 0.25;

/// The scores of one event.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct EventScore {
    /// Event folder name.
    pub name: String,
    /// Frames.
    pub frames: usize,
    /// Frames with a used answer.
    pub used: usize,
    /// Frames with a false warning or alarm.
    pub false_alarm_frames: usize,
    /// True alarm crossings.
    pub crossings: usize,
    /// Of which missed.
    pub missed: usize,
    /// Of the missed, those with fewer than `MIN_ANSWERS` measured numbers above the threshold.
    pub missed_no_data: usize,
    /// Delay of each alarm after its crossing (intervals).
    pub delays: Vec<i64>,
    /// The same delay counted in frames that had a measured number (a camera lost or a frame
    /// without a measurement at the crossing delays any alarm: no data, no level change).
    pub delays_answers: Vec<i64>,
    /// Lead of the warning before each true alarm crossing (intervals; positive = before).
    pub warning_leads: Vec<i64>,
    /// Frames where the forecast was scored.
    pub forecast_frames: usize,
    /// Of which within 25 %.
    pub forecast_within: usize,
    /// Of the frames scored, those with no forecast at all (no rate: no answers in the last hour).
    pub forecast_none: usize,
    /// Median relative forecast error.
    pub forecast_median: Option<f64>,
    /// Dropout episodes.
    pub dropouts: usize,
    /// Dropout episodes shown as fault on every frame with the level kept across.
    pub dropouts_ok: usize,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Scores one event's rows (in frame order).
pub fn score(name: &str, rows: &[EventRow]) -> EventScore {
    let mut s = EventScore { name: name.to_string(), frames: rows.len(), ..EventScore::default() };
    s.used = rows.iter().filter(|r| r.answer_used()).count();
    let truth: Vec<Option<f64>> = rows.iter().map(|r| r.truth_t_mm).collect();
    // False alarms.
    let mut since_high = usize::MAX / 2;
    for (r, t) in rows.iter().zip(&truth) {
        let Some(t) = *t else { continue };
        let low = t < r.warning_mm - r.hysteresis_mm;
        // The grace counts answers, not frames: without numbers a level cannot clear (by design).
        since_high = if !low { 0 } else if r.t_mm.is_some() { since_high.saturating_add(1) } else { since_high };
        if low && r.ice_level >= 1 && since_high > CLEAR_GRACE {
            s.false_alarm_frames += 1;
        }
    }
    // Crossings, missed alarms, delays, warning leads.
    let mut k = 0;
    while k < rows.len() {
        let above = |i: usize| matches!((truth.get(i), rows.get(i)), (Some(Some(t)), Some(r)) if *t >= r.alarm_mm);
        if above(k) && (k == 0 || !above(k - 1)) && (k..k + 3).all(above) {
            s.crossings += 1;
            let end = (k..rows.len()).find(|&i| !above(i)).unwrap_or(rows.len());
            let first_alarm = (0..end).find(|&i| rows[i].ice_level >= 2 && (i >= k || rows[i..k].iter().all(|r| r.ice_level >= 2)));
            match first_alarm {
                Some(i) => {
                    s.delays.push(i as i64 - k as i64);
                    let answered = rows[k.min(i)..i].iter().filter(|r| r.t_mm.is_some()).count() as i64;
                    s.delays_answers.push(if i >= k { answered } else { -answered });
                }
                None => {
                    s.missed += 1;
                    let answered = rows[k..end].iter().filter(|r| r.t_mm.is_some()).count();
                    s.missed_no_data += usize::from(answered < MIN_ANSWERS);
                }
            }
            let start = (0..k).rev().find(|&i| rows[i].ice_level == 0).map_or(0, |i| i + 1);
            if let Some(w) = (start..end).find(|&i| rows[i].ice_level >= 1) {
                s.warning_leads.push(k as i64 - w as i64);
            }
            k = end;
        } else {
            k += 1;
        }
    }
    // Forecast while the true rate has been constant for an hour.
    let mut errors = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let per_h = (3600.0 / r.interval_s.max(1.0)).round() as usize;
        if i < per_h || per_h == 0 {
            continue;
        }
        let steps: Option<Vec<f64>> = (i - per_h + 1..=i).map(|j| Some(truth[j]? - truth[j - 1]?)).collect();
        let Some(steps) = steps else { continue };
        let step = steps[0];
        // The CSV keeps 3 decimals: steps equal within 2 µm are the same rate.
        if step <= 0.0 || steps.iter().any(|d| (d - step).abs() > 2e-3) {
            continue;
        }
        let (Some(t), rate) = (truth[i], step * 3600.0 / r.interval_s) else { continue };
        if t >= r.alarm_mm {
            continue;
        }
        let true_h = (r.alarm_mm - t) / rate;
        s.forecast_frames += 1;
        s.forecast_none += usize::from(r.time_to_alarm_h.is_none());
        let e = r.time_to_alarm_h.map_or(1.0, |f| (f - true_h).abs() / true_h);
        if e <= TARGET_FORECAST {
            s.forecast_within += 1;
        }
        errors.push(e);
    }
    s.forecast_median = median(errors);
    // Dropouts.
    let mut i = 0;
    while i < rows.len() {
        if !rows[i].truth_dropout {
            i += 1;
            continue;
        }
        let end = (i..rows.len()).find(|&j| !rows[j].truth_dropout).unwrap_or(rows.len());
        s.dropouts += 1;
        let last_frame_s = i.checked_sub(1).map_or(0.0, |j| rows[j].time_s);
        let stale_expected = |r: &EventRow| r.time_s - last_frame_s > crate::modbus::snapshot::loop_stale_after_s(r.interval_s);
        let shown = rows[i..end].iter().all(|r| r.alarm_level == 3 && r.fault_code == 1 && r.loop_stale == stale_expected(r)) && rows.get(end).map_or(true, |r| !r.loop_stale);
        let before = i.checked_sub(1).map(|j| rows[j].ice_level);
        let kept = match before {
            None => true,
            // The first frame after it may move the level only on an answer it used: the
            // camera is back and the ice grew (or fell) meanwhile.
            Some(b) => rows[i..end].iter().all(|r| r.ice_level == b) && rows.get(end).map_or(true, |r| r.ice_level == b || r.answer_used()),
        };
        if shown && kept {
            s.dropouts_ok += 1;
        }
        i = end;
    }
    s
}

/// The table of many events' scores, one line each, and the totals.
pub fn table(scores: &[EventScore]) -> String {
    let mut out = String::from("| event | frames | used | false-alarm frames | alarm crossings | missed | delay (intervals) | delay (answers) | warning lead | forecast within 25 % | forecast median error | dropouts shown as fault + loop_stale, level kept |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    let list = |v: &[i64]| if v.is_empty() { "—".to_string() } else { v.iter().map(i64::to_string).collect::<Vec<_>>().join(", ") };
    for s in scores {
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            s.name,
            s.frames,
            s.used,
            s.false_alarm_frames,
            s.crossings,
            if s.missed_no_data > 0 { format!("{} ({} without data)", s.missed, s.missed_no_data) } else { s.missed.to_string() },
            list(&s.delays),
            list(&s.delays_answers),
            list(&s.warning_leads),
            if s.forecast_frames == 0 {
                "—".to_string()
            } else if s.forecast_none > 0 {
                format!("{}/{} ({} none)", s.forecast_within, s.forecast_frames, s.forecast_none)
            } else {
                format!("{}/{}", s.forecast_within, s.forecast_frames)
            },
            s.forecast_median.map_or("—".to_string(), |m| format!("{:.0} %", m * 100.0)),
            if s.dropouts == 0 { "—".to_string() } else { format!("{}/{}", s.dropouts_ok, s.dropouts) },
        ));
    }
    let sum = |f: &dyn Fn(&EventScore) -> usize| scores.iter().map(f).sum::<usize>();
    let delays: Vec<i64> = scores.iter().flat_map(|s| s.delays.clone()).collect();
    let answers: Vec<i64> = scores.iter().flat_map(|s| s.delays_answers.clone()).collect();
    out.push_str(&format!(
        "\ntotal: {} events, {} false-alarm frames in {} events, {} of {} alarm crossings missed ({} without data), delay max {} intervals (target <= {TARGET_DELAY}), {} answers, forecast within 25 % on {} of {} frames ({} with no forecast), dropouts {}/{} shown as fault and loop_stale with the level kept\n",
        scores.len(),
        sum(&|s| s.false_alarm_frames),
        scores.iter().filter(|s| s.false_alarm_frames > 0).count(),
        sum(&|s| s.missed),
        sum(&|s| s.crossings),
        sum(&|s| s.missed_no_data),
        delays.iter().max().map_or("—".to_string(), i64::to_string),
        answers.iter().max().map_or("—".to_string(), i64::to_string),
        sum(&|s| s.forecast_within),
        sum(&|s| s.forecast_frames),
        sum(&|s| s.forecast_none),
        sum(&|s| s.dropouts_ok),
        sum(&|s| s.dropouts),
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(i: usize, truth: f64, ice: u16) -> EventRow {
        EventRow { frame: i as u32 + 1, time_s: 600.0 * i as f64, truth_t_mm: Some(truth), ice_level: ice, alarm_level: ice, warning_mm: 6.4, alarm_mm: 10.2, hysteresis_mm: 1.0, interval_s: 600.0, answer_use: "used".into(), ..EventRow::default() }
    }

    #[test]
    fn delay_false_alarm_and_missed() {
        let truth = [0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 14.0, 14.0];
        let ice = [0, 0, 0, 0, 1, 1, 1, 2, 2, 2];
        let rows: Vec<EventRow> = (0..10).map(|i| row(i, truth[i], ice[i])).collect();
        let s = score("t", &rows);
        assert_eq!((s.crossings, s.missed, s.delays.clone(), s.false_alarm_frames), (1, 0, vec![1], 0));
        assert_eq!(s.warning_leads, vec![2]);
        let mut bad = rows.clone();
        bad[1].ice_level = 1;
        for r in &mut bad[6..] {
            r.ice_level = 1;
        }
        let s = score("t", &bad);
        assert_eq!((s.false_alarm_frames, s.missed, s.missed_no_data), (1, 1, 1), "no number above the threshold: missed without data");
        for r in &mut bad {
            r.t_mm = r.truth_t_mm;
        }
        assert_eq!(score("t", &bad).missed_no_data, 0, "missed with numbers in hand");
    }

    #[test]
    fn an_hour_lost_needs_fault_loop_stale_and_the_level_kept() {
        // Frames 3..=8 lost (an hour at 10 min): fault code 1 on all, loop_stale once more than
        // 2 x 600 + 30 s have passed since frame 2 (from frame 5), off again at frame 9.
        let rows: Vec<EventRow> = (0..12)
            .map(|i| {
                let mut r = row(i, 7.0, 1);
                if (3..=8).contains(&i) {
                    (r.truth_dropout, r.alarm_level, r.fault_code, r.answer_use) = (true, 3, 1, "no_number".into());
                    r.loop_stale = i >= 5;
                }
                r
            })
            .collect();
        assert_eq!((score("t", &rows).dropouts, score("t", &rows).dropouts_ok), (1, 1));
        let mut quiet = rows.clone();
        quiet[7].loop_stale = false;
        assert_eq!(score("t", &quiet).dropouts_ok, 0, "loop_stale must show the lost hour");
        let mut early = rows.clone();
        early[4].loop_stale = true;
        assert_eq!(score("t", &early).dropouts_ok, 0, "loop_stale only after 2 x interval + 30 s");
        let mut moved = rows.clone();
        moved[6].ice_level = 0;
        assert_eq!(score("t", &moved).dropouts_ok, 0, "the level must not change on no data");
        let mut after = rows.clone();
        (after[9].ice_level, after[9].answer_use) = (0, "gated".into());
        assert_eq!(score("t", &after).dropouts_ok, 0, "nor on the first frame back without an answer used");
        after[9].answer_use = "used".into();
        assert_eq!(score("t", &after).dropouts_ok, 1, "an answer used on the first frame back may move it");
    }
}
