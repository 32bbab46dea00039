//! Alarm logic: ice level from the radial thickness (thresholds, hysteresis, debounce, latch), faults, accretion rate.
//!
//! Everything here is pure: time comes in as monotonic seconds (`now_s`), nothing does I/O, so the
//! whole state machine is tested on the host. The device loop owns one [`AlarmMachine`], feeds it
//! each [`crate::measure::Measurement`] and calls [`AlarmMachine::tick`] between measurements so a
//! stale pipeline turns into a fault even when no measurement arrives.
#![forbid(unsafe_code)]

pub mod filter;
mod machine;
mod rate;

pub use filter::{FilterParams, IceFilter, Verdict};
pub use machine::AlarmMachine;
pub use rate::{RateWindow, RATE_CAPACITY};

use serde::{Deserialize, Serialize};

/// Errors of the alarm module (configuration only: the state machine itself cannot fail).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AlarmError {
    /// A configuration field is outside its allowed range.
    #[error("alarm config: {field} = {value} is outside {min}..={max}")]
    OutOfRange {
        /// Name of the field in the board file.
        field: &'static str,
        /// The value found.
        value: f64,
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
    },
    /// The warning threshold is not strictly below the alarm threshold.
    #[error("alarm config: warning threshold {warning_mm} mm must be below alarm threshold {alarm_mm} mm")]
    WarningNotBelowAlarm {
        /// Warning threshold (mm).
        warning_mm: f64,
        /// Alarm threshold (mm).
        alarm_mm: f64,
    },
}

/// The `[alarm]` section of the board file. Thresholds here are the defaults that apply until
/// SCADA writes its own (see [`crate::settings::Settings`]); the other fields are board-only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlarmConfig {
    /// Default warning threshold on radial ice thickness (mm). 6.4 mm is half of the 12.7 mm
    /// design radial ice of the NESC heavy loading district: early enough to plan de-icing.
    pub warning_threshold_mm: f32,
    /// Default alarm threshold (mm). 10.2 mm is 80 % of the 12.7 mm design ice: the line is
    /// approaching its design load.
    pub alarm_threshold_mm: f32,
    /// Default hysteresis (mm): a level clears only below threshold − hysteresis. 1.0 mm is about
    /// three times the 1σ thickness noise expected at 10 m, so noise cannot toggle the level.
    pub hysteresis_mm: f32,
    /// Default number of consecutive valid measurements needed to raise a level. 3 rejects a
    /// single bad frame (bird, glare) while adding only two intervals of delay.
    pub debounce_raise: u16,
    /// Default number of consecutive valid measurements needed to clear a level. 5 (more than to
    /// raise) because shedding ice is noisy and a premature all-clear is the costlier error.
    pub debounce_clear: u16,
    /// Fault after this long without a valid measurement (s). 600 s is ten default measurement
    /// intervals: a few dark or foggy frames are normal, ten minutes without one is not.
    pub stale_after_s: f64,
    /// Length of the sliding window for the accretion rate (s). 3600 s because accretion rates
    /// are quoted in mm/h and an hour smooths frame-to-frame noise.
    pub rate_window_s: f64,
    /// Fewest samples in the window before a rate is reported. 3: a slope needs at least three
    /// points to be more than a difference of two noisy values.
    pub rate_min_samples: u16,
    /// Shortest time span covered by the window's samples before a rate is reported (s). 600 s:
    /// over shorter spans the thickness noise dominates the slope.
    pub rate_min_span_s: f64,
    /// Keep the alarm indication on after the ice drops until an operator acknowledges it. On by
    /// default: an alarm that cleared by itself overnight must still be seen.
    pub latch_alarm: bool,
    /// Count measurements of `degraded` quality as valid, under the same σ gate as `ok` ones. On
    /// by default: degraded still carries a number with an uncertainty, and during icing most
    /// frames are degraded by weather.
    pub accept_degraded: bool,
    /// Largest 1σ of the radial thickness (mm) an answer may have to feed the alarm, whatever its
    /// quality. 1.0 mm is the default hysteresis: a noisier answer could toggle a level by itself.
    pub max_sigma_mm: f64,
    /// Fastest change of radial thickness a real conductor shows (mm/h); an answer further from
    /// the filtered thickness than this rate allows since the last used answer (plus 3σ) is
    /// inconsistent. 25 mm/h is well above the heaviest freezing rain (glaze about 10 mm/h).
    pub max_rate_mm_per_h: f64,
    /// Largest change of the measured distance from the tracked distance of the (fixed)
    /// conductor (%). 5 % is far above the distance noise (< 1 %) and wind sway, and far below
    /// what locking onto another object gives.
    pub max_distance_change_pct: f64,
    /// Consecutive agreeing answers that confirm a sudden drop (shedding) or a new distance and
    /// restart the filter. 3, like `debounce_raise`: one bad frame is not enough, three are.
    pub shed_confirm: u16,
    /// How fast the accretion rate may change (mm/h per hour): the filter's process noise. 10:
    /// freezing rain starts and stops within the hour.
    pub rate_change_mm_per_h2: f64,
}

impl Default for AlarmConfig {
    fn default() -> Self {
        AlarmConfig {
            warning_threshold_mm: 6.4,
            alarm_threshold_mm: 10.2,
            hysteresis_mm: 1.0,
            debounce_raise: 3,
            debounce_clear: 5,
            stale_after_s: 600.0,
            rate_window_s: 3600.0,
            rate_min_samples: 3,
            rate_min_span_s: 600.0,
            latch_alarm: true,
            accept_degraded: true,
            max_sigma_mm: 1.0,
            max_rate_mm_per_h: 25.0,
            max_distance_change_pct: 5.0,
            shed_confirm: 3,
            rate_change_mm_per_h2: 10.0,
        }
    }
}

fn check(field: &'static str, value: f64, min: f64, max: f64) -> Result<(), AlarmError> {
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(AlarmError::OutOfRange { field, value, min, max })
    }
}

impl AlarmConfig {
    /// Check every field against its range (the same ranges as the SCADA-writable settings).
    pub fn validate(&self) -> Result<(), AlarmError> {
        check("warning_threshold_mm", self.warning_threshold_mm.into(), 0.1, 100.0)?;
        check("alarm_threshold_mm", self.alarm_threshold_mm.into(), 0.1, 100.0)?;
        check("hysteresis_mm", self.hysteresis_mm.into(), 0.0, 50.0)?;
        check("debounce_raise", self.debounce_raise.into(), 1.0, 100.0)?;
        check("debounce_clear", self.debounce_clear.into(), 1.0, 100.0)?;
        check("stale_after_s", self.stale_after_s, 1.0, 604_800.0)?;
        check("rate_window_s", self.rate_window_s, 60.0, 86_400.0)?;
        check("rate_min_samples", self.rate_min_samples.into(), 2.0, RATE_CAPACITY as f64)?;
        check("rate_min_span_s", self.rate_min_span_s, 0.0, self.rate_window_s)?;
        check("max_sigma_mm", self.max_sigma_mm, 0.001, 100.0)?;
        check("max_rate_mm_per_h", self.max_rate_mm_per_h, 0.1, 1000.0)?;
        check("max_distance_change_pct", self.max_distance_change_pct, 0.1, 100.0)?;
        check("shed_confirm", self.shed_confirm.into(), 1.0, filter::MAX_CONFIRM as f64)?;
        check("rate_change_mm_per_h2", self.rate_change_mm_per_h2, 0.0, 1000.0)?;
        if self.warning_threshold_mm >= self.alarm_threshold_mm {
            return Err(AlarmError::WarningNotBelowAlarm {
                warning_mm: self.warning_threshold_mm.into(),
                alarm_mm: self.alarm_threshold_mm.into(),
            });
        }
        Ok(())
    }

    /// The gate and filter settings of this board section.
    pub fn filter_params(&self) -> FilterParams {
        FilterParams {
            max_sigma_mm: self.max_sigma_mm,
            accept_degraded: self.accept_degraded,
            max_rate_mm_per_h: self.max_rate_mm_per_h,
            max_distance_change_pct: self.max_distance_change_pct,
            shed_confirm: self.shed_confirm,
            rate_change_mm_per_h2: self.rate_change_mm_per_h2,
        }
    }

    /// The default thresholds of this board section.
    pub fn thresholds(&self) -> Thresholds {
        Thresholds {
            warning_mm: self.warning_threshold_mm.into(),
            alarm_mm: self.alarm_threshold_mm.into(),
            hysteresis_mm: self.hysteresis_mm.into(),
            debounce_raise: self.debounce_raise,
            debounce_clear: self.debounce_clear,
        }
    }
}

/// The live thresholds (from the settings SCADA writes); passed to every update so a new setting
/// takes effect at the next measurement without resetting the state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// Warning threshold on radial ice thickness (mm).
    pub warning_mm: f64,
    /// Alarm threshold (mm).
    pub alarm_mm: f64,
    /// A level clears only below its threshold minus this (mm).
    pub hysteresis_mm: f64,
    /// Consecutive valid measurements to raise a level (0 is treated as 1).
    pub debounce_raise: u16,
    /// Consecutive valid measurements to clear a level (0 is treated as 1).
    pub debounce_clear: u16,
}

/// Ice level after hysteresis and debounce.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum IceLevel {
    /// Below the warning threshold.
    #[default]
    Normal,
    /// At or above the warning threshold.
    Warning,
    /// At or above the alarm threshold.
    Alarm,
}

/// Why the alarm logic cannot vouch for the ice level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultCause {
    /// The camera did not deliver usable frames.
    CameraFailed,
    /// The calibration is missing, invalid or does not fit the frames.
    CalibrationInvalid,
    /// No valid measurement for longer than `stale_after_s`.
    Stale,
}

impl FaultCause {
    /// Register code: 0 none (see [`fault_code`]), 1 camera, 2 calibration, 3 stale.
    pub fn code(self) -> u16 {
        match self {
            FaultCause::CameraFailed => 1,
            FaultCause::CalibrationInvalid => 2,
            FaultCause::Stale => 3,
        }
    }
}

/// Register code of an optional fault: 0 when there is none.
pub fn fault_code(fault: Option<FaultCause>) -> u16 {
    fault.map_or(0, FaultCause::code)
}

/// The level shown to SCADA: the ice level, raised to `Alarm` by an unacknowledged latch, or
/// `Fault` when the numbers cannot be trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlarmLevel {
    /// No ice above the warning threshold.
    Normal,
    /// Warning.
    Warning,
    /// Alarm (or a latched alarm not yet acknowledged).
    Alarm,
    /// Fault: see the fault cause.
    Fault,
}

impl AlarmLevel {
    /// Register code: 0 normal, 1 warning, 2 alarm, 3 fault.
    pub fn code(self) -> u16 {
        match self {
            AlarmLevel::Normal => 0,
            AlarmLevel::Warning => 1,
            AlarmLevel::Alarm => 2,
            AlarmLevel::Fault => 3,
        }
    }
}

/// Everything the register map needs from the alarm logic, after one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlarmStatus {
    /// Level shown to SCADA.
    pub level: AlarmLevel,
    /// Debounced ice level (kept through a fault: it is the last level known).
    pub ice_level: IceLevel,
    /// Current fault, if any (camera before calibration before stale).
    pub fault: Option<FaultCause>,
    /// An alarm was raised and not yet acknowledged.
    pub unacknowledged: bool,
    /// Camera health as last reported.
    pub camera_ok: bool,
    /// Calibration health as last reported.
    pub calibration_ok: bool,
    /// Accretion rate over the sliding window (mm/h), when enough samples exist.
    pub rate_mm_per_h: Option<f64>,
    /// Estimated time until the alarm threshold (h) when the rate is positive; 0 when already over.
    pub time_to_alarm_h: Option<f64>,
    /// The filtered radial thickness the level is decided on (mm), once an answer was used.
    pub filtered_mm: Option<f64>,
    /// Its 1σ (mm).
    pub filtered_sigma_mm: Option<f64>,
    /// Answers used since the filter (re)started.
    pub filtered_count: u32,
    /// What the filter did with the last answer.
    pub verdict: Verdict,
}
