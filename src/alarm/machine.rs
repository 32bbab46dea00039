//! The alarm state machine: hysteresis, debounce, latch, faults; pure and driven by `now_s`.

use super::rate::time_to_threshold_h;
use super::{AlarmConfig, AlarmLevel, AlarmStatus, FaultCause, IceFilter, IceLevel, RateWindow, Thresholds, Verdict};
use crate::measure::{Measurement, Quality, Reason};

/// A run of consecutive valid measurements pointing away from the current level.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    /// True when the run points above the current level.
    up: bool,
    /// Measurements in the run.
    count: u16,
    /// Where the run would take the level: the least extreme candidate seen in the run, so a
    /// level is entered only after `debounce` measurements that all qualify for it.
    target: IceLevel,
    /// Trailing measurements of an upward run that qualify for `Alarm`: when the run enters
    /// `Warning`, they already count towards the alarm (fast growth crosses both thresholds
    /// within one debounce; without this the alarm came a whole debounce later).
    alarm_tail: u16,
}

/// The alarm logic of one conductor. Create once, feed every measurement, tick between them.
#[derive(Debug, Clone)]
pub struct AlarmMachine {
    cfg: AlarmConfig,
    level: IceLevel,
    pending: Option<Pending>,
    unacknowledged: bool,
    camera_ok: bool,
    calibration_ok: bool,
    started_s: f64,
    last_valid_s: Option<f64>,
    rate: RateWindow,
    last_alarm_mm: f64,
    filter: IceFilter,
    verdict: Verdict,
}

/// The level a valid thickness asks for, given the current level (hysteresis: a level is kept
/// down to its threshold minus the hysteresis).
pub(crate) fn candidate(current: IceLevel, t_mm: f64, th: &Thresholds) -> IceLevel {
    if t_mm >= th.alarm_mm || (current == IceLevel::Alarm && t_mm >= th.alarm_mm - th.hysteresis_mm) {
        IceLevel::Alarm
    } else if t_mm >= th.warning_mm || (current >= IceLevel::Warning && t_mm >= th.warning_mm - th.hysteresis_mm) {
        IceLevel::Warning
    } else {
        IceLevel::Normal
    }
}

impl AlarmMachine {
    /// A machine at `Normal`, camera and calibration presumed good, started at `now_s`.
    pub fn new(cfg: AlarmConfig, now_s: f64) -> Self {
        AlarmMachine {
            filter: IceFilter::new(cfg.filter_params()),
            verdict: Verdict::NoNumber,
            cfg,
            level: IceLevel::Normal,
            pending: None,
            unacknowledged: false,
            camera_ok: true,
            calibration_ok: true,
            started_s: now_s,
            last_valid_s: None,
            rate: RateWindow::new(),
            last_alarm_mm: f64::NAN,
        }
    }

    /// The board section this machine runs with.
    pub fn config(&self) -> &AlarmConfig {
        &self.cfg
    }

    /// Feed one measurement: the gate and the filter decide whether it counts (see
    /// [`super::filter`]); the level follows the filtered thickness; the reason updates camera
    /// and calibration health.
    pub fn observe(&mut self, m: &Measurement, th: &Thresholds, now_s: f64) -> AlarmStatus {
        self.camera_ok = m.reason != Reason::CameraFault;
        self.calibration_ok = !matches!(m.reason, Reason::CalibrationInvalid | Reason::CalibrationMismatch);
        self.verdict = self.filter.observe(m, now_s);
        if matches!(self.verdict, Verdict::DistanceJump | Verdict::TooFast) {
            // A precise answer the filter finds inconsistent still shows a working chain: it
            // keeps the stale fault away (a shedding being confirmed is not a fault); answers
            // refused by the σ gate do not.
            self.last_valid_s = Some(now_s);
        }
        if self.verdict == Verdict::Restarted {
            // Shedding or a new distance: the window's samples describe the ice that is gone.
            self.rate = RateWindow::new();
        }
        if let (true, Some(f)) = (self.verdict.used(), self.filter.thickness_mm()) {
            debug_assert!(m.quality != Quality::Invalid);
            self.rate.push(now_s, m.radial_thickness_mm, m.radial_thickness_sigma_mm, self.cfg.rate_window_s);
            self.step_level(f, th, now_s);
        }
        self.status_with(th.alarm_mm, now_s)
    }

    /// Feed one valid thickness (mm) directly, bypassing gate and filter (a value already
    /// filtered, or a test's hand-fed number).
    pub fn observe_thickness(&mut self, t_mm: f64, th: &Thresholds, now_s: f64) -> AlarmStatus {
        if !t_mm.is_finite() {
            return self.status_with(th.alarm_mm, now_s);
        }
        self.rate.push(now_s, t_mm, 1.0, self.cfg.rate_window_s);
        self.step_level(t_mm, th, now_s);
        self.status_with(th.alarm_mm, now_s)
    }

    /// Hysteresis and debounce on one thickness that counts.
    fn step_level(&mut self, t_mm: f64, th: &Thresholds, now_s: f64) {
        self.last_valid_s = Some(now_s);
        let cand = candidate(self.level, t_mm, th);
        if cand == self.level {
            self.pending = None;
        } else {
            let up = cand > self.level;
            let tail = |prev: u16| if up && cand == IceLevel::Alarm { prev.saturating_add(1) } else { 0 };
            let p = match self.pending {
                Some(p) if p.up == up => Pending {
                    up,
                    count: p.count.saturating_add(1),
                    target: if up { p.target.min(cand) } else { p.target.max(cand) },
                    alarm_tail: tail(p.alarm_tail),
                },
                _ => Pending { up, count: 1, target: cand, alarm_tail: tail(0) },
            };
            let needed = if up { th.debounce_raise } else { th.debounce_clear }.max(1);
            if p.count >= needed {
                if p.target == IceLevel::Alarm {
                    self.unacknowledged = true;
                }
                self.level = p.target;
                self.pending = (p.target == IceLevel::Warning && p.alarm_tail > 0).then_some(Pending { up: true, count: p.alarm_tail, target: IceLevel::Alarm, alarm_tail: p.alarm_tail });
            } else {
                self.pending = Some(p);
            }
        }
    }

    /// Set camera and calibration health from outside a measurement (e.g. the capture thread
    /// reports a dead camera before any frame).
    pub fn set_health(&mut self, camera_ok: bool, calibration_ok: bool) {
        self.camera_ok = camera_ok;
        self.calibration_ok = calibration_ok;
    }

    /// Re-evaluate time-dependent state (staleness, the forecast's countdown) without a
    /// measurement.
    pub fn tick(&mut self, now_s: f64) -> AlarmStatus {
        self.status_with(self.last_alarm_mm, now_s)
    }

    /// Operator acknowledge: clears the latch; an alarm still present stays an alarm.
    pub fn acknowledge(&mut self, now_s: f64) -> AlarmStatus {
        self.unacknowledged = false;
        self.status_with(self.last_alarm_mm, now_s)
    }

    /// The current debounced ice level.
    pub fn ice_level(&self) -> IceLevel {
        self.level
    }

    /// The current fault, if any, at `now_s`.
    pub fn fault(&self, now_s: f64) -> Option<FaultCause> {
        if !self.camera_ok {
            return Some(FaultCause::CameraFailed);
        }
        if !self.calibration_ok {
            return Some(FaultCause::CalibrationInvalid);
        }
        let since = self.last_valid_s.unwrap_or(self.started_s);
        (now_s - since > self.cfg.stale_after_s).then_some(FaultCause::Stale)
    }

    fn status_with(&mut self, alarm_mm: f64, now_s: f64) -> AlarmStatus {
        self.last_alarm_mm = alarm_mm;
        let fault = self.fault(now_s);
        let latched = self.cfg.latch_alarm && self.unacknowledged;
        let level = match (fault, self.level) {
            (Some(_), _) => AlarmLevel::Fault,
            (None, IceLevel::Alarm) => AlarmLevel::Alarm,
            (None, _) if latched => AlarmLevel::Alarm,
            (None, IceLevel::Warning) => AlarmLevel::Warning,
            (None, IceLevel::Normal) => AlarmLevel::Normal,
        };
        // The rate of the last hour of answers, held while none come, until the latest answer is
        // itself `rate_window_s` old (on the loop's clock, whichever it is).
        let age_s = self.rate.latest_s().map_or(f64::INFINITY, |t| now_s - t);
        let rate = if age_s <= self.cfg.rate_window_s { self.rate.rate_mm_per_h(usize::from(self.cfg.rate_min_samples), self.cfg.rate_min_span_s) } else { None };
        // The forecast starts from the filtered thickness when there is one (the raw latest is
        // noisier), as of the latest answer, and counts down from there.
        let latest = if self.rate.is_empty() { None } else { self.filter.thickness_mm().or(self.rate.latest_mm()) };
        let time_to_alarm_h = match (rate, latest) {
            (Some(r), Some(latest)) if alarm_mm.is_finite() => time_to_threshold_h(latest, age_s / 3600.0, alarm_mm, r),
            _ => None,
        };
        AlarmStatus {
            level,
            ice_level: self.level,
            fault,
            unacknowledged: self.unacknowledged && self.cfg.latch_alarm,
            camera_ok: self.camera_ok,
            calibration_ok: self.calibration_ok,
            rate_mm_per_h: rate,
            time_to_alarm_h,
            filtered_mm: self.filter.thickness_mm(),
            filtered_sigma_mm: self.filter.sigma_mm(),
            filtered_count: self.filter.used(),
            verdict: self.verdict,
        }
    }

    /// The gate and filter.
    pub fn filter(&self) -> &IceFilter {
        &self.filter
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn th() -> Thresholds {
        AlarmConfig::default().thresholds() // warning 6.4, alarm 10.2, hyst 1.0, raise 3, clear 5
    }

    fn feed(m: &mut AlarmMachine, values: &[f64], t0: f64) -> AlarmStatus {
        let mut s = m.tick(t0);
        for (i, &v) in values.iter().enumerate() {
            s = m.observe_thickness(v, &th(), t0 + 60.0 * i as f64);
        }
        s
    }

    #[test]
    fn raises_only_after_debounce() {
        let mut m = AlarmMachine::new(AlarmConfig::default(), 0.0);
        assert_eq!(feed(&mut m, &[12.0, 12.0], 0.0).level, AlarmLevel::Normal);
        let s = m.observe_thickness(12.0, &th(), 180.0);
        assert_eq!(s.level, AlarmLevel::Alarm);
        assert!(s.unacknowledged);
    }

    #[test]
    fn mixed_run_enters_the_lower_level() {
        let mut m = AlarmMachine::new(AlarmConfig::default(), 0.0);
        assert_eq!(feed(&mut m, &[7.0, 12.0, 12.0], 0.0).ice_level, IceLevel::Warning);
        assert_eq!(feed(&mut m, &[12.0, 12.0, 12.0], 200.0).ice_level, IceLevel::Alarm);
    }

    #[test]
    fn fast_growth_counts_alarm_answers_seen_while_entering_warning() {
        let mut m = AlarmMachine::new(AlarmConfig::default(), 0.0);
        // 7, 8 qualify for warning, 11 for alarm: warning entered at 11, which counts for the alarm.
        assert_eq!(feed(&mut m, &[7.0, 8.0, 11.0], 0.0).ice_level, IceLevel::Warning);
        assert_eq!(m.observe_thickness(11.5, &th(), 300.0).ice_level, IceLevel::Warning);
        assert_eq!(m.observe_thickness(12.0, &th(), 360.0).ice_level, IceLevel::Alarm);
    }

    #[test]
    fn hysteresis_holds_and_clear_needs_m() {
        let cfg = AlarmConfig { latch_alarm: false, ..AlarmConfig::default() };
        let mut m = AlarmMachine::new(cfg, 0.0);
        feed(&mut m, &[12.0; 3], 0.0);
        // 9.5 is below the alarm threshold but above alarm − hysteresis: stays alarm.
        assert_eq!(feed(&mut m, &[9.5; 10], 200.0).ice_level, IceLevel::Alarm);
        assert_eq!(feed(&mut m, &[9.0; 4], 900.0).ice_level, IceLevel::Alarm);
        assert_eq!(m.observe_thickness(9.0, &th(), 1200.0).ice_level, IceLevel::Warning);
        let s = feed(&mut m, &[1.0; 5], 1300.0);
        assert_eq!((s.ice_level, s.level), (IceLevel::Normal, AlarmLevel::Normal));
    }

    #[test]
    fn latch_holds_until_acknowledged() {
        let mut m = AlarmMachine::new(AlarmConfig::default(), 0.0);
        feed(&mut m, &[12.0; 3], 0.0);
        let s = feed(&mut m, &[1.0; 5], 200.0);
        assert_eq!((s.ice_level, s.level), (IceLevel::Normal, AlarmLevel::Alarm));
        let s = m.acknowledge(600.0);
        assert_eq!(s.level, AlarmLevel::Normal);
        assert!(!s.unacknowledged);
    }

    #[test]
    fn faults_stale_camera_calibration() {
        let mut m = AlarmMachine::new(AlarmConfig::default(), 0.0);
        assert_eq!(m.tick(599.0).fault, None);
        assert_eq!(m.tick(601.0).fault, Some(FaultCause::Stale));
        assert_eq!(m.observe_thickness(1.0, &th(), 602.0).fault, None);
        let s = m.observe(&Measurement::invalid(Reason::CameraFault), &th(), 603.0);
        assert_eq!((s.level, s.fault), (AlarmLevel::Fault, Some(FaultCause::CameraFailed)));
        let s = m.observe(&Measurement::invalid(Reason::CalibrationInvalid), &th(), 604.0);
        assert_eq!(s.fault, Some(FaultCause::CalibrationInvalid));
        let s = m.observe(&Measurement::invalid(Reason::TooDark), &th(), 605.0);
        assert_eq!(s.fault, None);
        assert_eq!(m.tick(605.0 + 600.0).fault, Some(FaultCause::Stale));
    }

    fn answer(t_mm: f64, sigma_mm: f64, quality: Quality) -> Measurement {
        Measurement { radial_thickness_mm: t_mm, radial_thickness_sigma_mm: sigma_mm, distance_m: 6.0, quality, reason: Reason::None, ..Measurement::invalid(Reason::None) }
    }

    #[test]
    fn a_large_sigma_degraded_answer_never_moves_the_level() {
        let cfg = AlarmConfig { latch_alarm: false, ..AlarmConfig::default() };
        let mut m = AlarmMachine::new(cfg, 0.0);
        for i in 0..3 {
            m.observe(&answer(1.0, 0.3, Quality::Ok), &th(), 300.0 * f64::from(i));
        }
        for i in 3..20 {
            let s = m.observe(&answer(141.0, 71.5, Quality::Degraded), &th(), 300.0 * f64::from(i));
            assert_eq!((s.ice_level, s.verdict), (IceLevel::Normal, Verdict::Gated));
            assert!((s.filtered_mm.unwrap_or(99.0) - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn shedding_clears_the_alarm_through_the_debounce() {
        let cfg = AlarmConfig { latch_alarm: false, ..AlarmConfig::default() };
        let mut m = AlarmMachine::new(cfg, 0.0);
        let mut at = 0.0;
        let mut s = m.tick(0.0);
        for i in 0..40 {
            s = m.observe(&answer(0.5 * f64::from(i), 0.2, Quality::Ok), &th(), at); // 6 mm/h
            at += 300.0;
        }
        assert_eq!(s.ice_level, IceLevel::Alarm);
        let mut cleared_after = None;
        for k in 1..=12 {
            s = m.observe(&answer(0.3, 0.2, Quality::Ok), &th(), at);
            at += 300.0;
            if s.ice_level == IceLevel::Normal && cleared_after.is_none() {
                cleared_after = Some(k);
            }
        }
        // 3 answers confirm the drop (the third restarts the filter and counts once), then 4 more
        // complete debounce_clear = 5.
        assert_eq!(cleared_after, Some(3 + 4));
        assert_eq!(s.rate_mm_per_h.map(|r| r.abs() < 0.5), Some(true), "rate window restarted: {:?}", s.rate_mm_per_h);
    }

    #[test]
    fn invalid_measurements_do_not_count() {
        let mut m = AlarmMachine::new(AlarmConfig::default(), 0.0);
        let bad = Measurement { radial_thickness_mm: 20.0, ..Measurement::invalid(Reason::TooFewMatches) };
        for i in 0..10 {
            assert_eq!(m.observe(&bad, &th(), f64::from(i)).ice_level, IceLevel::Normal);
        }
    }

    #[test]
    fn the_forecast_counts_down_without_answers_then_expires() {
        let mut m = AlarmMachine::new(AlarmConfig::default(), 0.0);
        for i in 0..7 {
            let t = f64::from(i) * 600.0; // 2 mm/h from 2 mm: 5 mm at 1.5 h
            m.observe_thickness(2.0 + 2.0 * t / 3600.0, &th(), t);
        }
        let at = |m: &mut AlarmMachine, t: f64| m.tick(t).time_to_alarm_h.map(|h| (h * 1e6).round() / 1e6);
        // 10.2 mm from 4 mm at 2 mm/h: 3.1 h after the last answer (at 1 h).
        assert_eq!(at(&mut m, 3600.0), Some(3.1));
        assert_eq!(at(&mut m, 3600.0 + 1800.0), Some(2.6), "half an hour later, no answer");
        assert_eq!(at(&mut m, 2.0 * 3600.0), Some(2.1));
        assert_eq!(at(&mut m, 2.0 * 3600.0 + 1.0), None, "the latest answer is more than an hour old");
        assert_eq!(m.tick(2.0 * 3600.0 + 1.0).rate_mm_per_h, None);
    }

    #[test]
    fn rate_and_time_to_alarm() {
        let mut m = AlarmMachine::new(AlarmConfig::default(), 0.0);
        let mut s = m.tick(0.0);
        for i in 0..21 {
            let t = f64::from(i) * 60.0; // 1 mm/h from 2 mm
            s = m.observe_thickness(2.0 + t / 3600.0, &th(), t);
        }
        let r = s.rate_mm_per_h.unwrap_or(f64::NAN);
        assert!((r - 1.0).abs() < 1e-9);
        let h = s.time_to_alarm_h.unwrap_or(f64::NAN);
        assert!((h - (10.2 - 2.3333333333)).abs() < 1e-6, "h {h}");
    }
}
