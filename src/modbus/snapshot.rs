//! The fixed-size register snapshot the device loop publishes, its live fields, and settings ↔ holding registers.

use std::time::{Duration, Instant};

use super::map::*;
use crate::alarm::{fault_code, AlarmStatus, IceLevel};
use crate::measure::{Measurement, Quality};
use crate::settings::Settings;

/// Firmware version from `CARGO_PKG_VERSION`, as (major, minor, patch).
pub const FIRMWARE_VERSION: (u16, u16, u16) = (
    parse_u16(env!("CARGO_PKG_VERSION_MAJOR")),
    parse_u16(env!("CARGO_PKG_VERSION_MINOR")),
    parse_u16(env!("CARGO_PKG_VERSION_PATCH")),
);

const fn parse_u16(s: &str) -> u16 {
    let b = s.as_bytes();
    let mut i = 0;
    let mut v: u16 = 0;
    while i < b.len() && b[i].is_ascii_digit() {
        v = v.saturating_mul(10).saturating_add((b[i] - b'0') as u16);
        i += 1;
    }
    v
}

/// What the device loop hands over to build a snapshot.
#[derive(Debug, Clone, Copy)]
pub struct SnapshotSource<'a> {
    /// The last measurement, `None` before the first.
    pub measurement: Option<&'a Measurement>,
    /// Alarm status after that measurement (or the last tick).
    pub alarm: &'a AlarmStatus,
    /// Measurements made since start.
    pub measurement_count: u32,
    /// Loop heartbeat (increment at each publish).
    pub heartbeat: u16,
    /// When the last measurement was taken.
    pub measured_at: Option<Instant>,
    /// No frame has been measured for [`loop_stale_after_s`] on the loop's own clock
    /// (simulated time under the virtual clock): the `loop_stale` bit, set by the loop.
    pub frames_stale: bool,
}

/// Silence after which the loop's data are stale (s): `2 × interval + 30 s`, two missed
/// measurements and some slack. Judged by the loop on its own clock (no frame measured for this
/// long: the camera lost) and by the server on wall time (no snapshot published for this long:
/// the loop stuck, which cannot advance its clock).
pub fn loop_stale_after_s(interval_s: f64) -> f64 {
    2.0 * interval_s + 30.0
}

/// Input registers and status bits at one instant: what every read is answered from.
/// Fixed size, `Copy`: publishing one through a `watch` channel never allocates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegisterSnapshot {
    /// The input table (live fields are overwritten at read time, see [`RegisterSnapshot::live`]).
    pub input: [u16; INPUT_LEN as usize],
    /// When the last measurement was taken (for `last_measurement_age_s`).
    pub measured_at: Option<Instant>,
    /// When the loop built this snapshot (for `loop_stale`).
    pub published_at: Instant,
}

fn put(regs: &mut [u16], p: &Point, v: f64) {
    p.encode(v, regs);
}

fn put_opt(regs: &mut [u16], p: &Point, v: Option<f64>) {
    p.encode(v.unwrap_or(f64::NAN), regs);
}

fn bit(b: bool) -> f64 {
    if b {
        1.0
    } else {
        0.0
    }
}

impl RegisterSnapshot {
    /// The snapshot before the first measurement: numbers not available, quality invalid.
    pub fn empty() -> Self {
        let alarm = AlarmStatus {
            level: crate::alarm::AlarmLevel::Normal,
            ice_level: IceLevel::Normal,
            fault: None,
            unacknowledged: false,
            camera_ok: true,
            calibration_ok: true,
            rate_mm_per_h: None,
            time_to_alarm_h: None,
            filtered_mm: None,
            filtered_sigma_mm: None,
            filtered_count: 0,
            verdict: crate::alarm::Verdict::NoNumber,
        };
        RegisterSnapshot::build(&SnapshotSource {
            measurement: None,
            alarm: &alarm,
            measurement_count: 0,
            heartbeat: 0,
            measured_at: None,
            frames_stale: false,
        })
    }

    /// Encode a measurement and an alarm status through the map.
    pub fn build(src: &SnapshotSource<'_>) -> Self {
        let mut r = [0u16; INPUT_LEN as usize];
        let invalid = Measurement::invalid(crate::measure::Reason::None);
        let m = src.measurement.unwrap_or(&invalid);
        let a = src.alarm;
        let valid = m.quality != Quality::Invalid;
        let num = |v: f64| if valid { v } else { f64::NAN };
        let status = bit(valid)
            + 2.0 * bit(a.ice_level >= IceLevel::Warning)
            + 4.0 * bit(a.level == crate::alarm::AlarmLevel::Alarm)
            + 8.0 * bit(a.fault.is_some())
            + 16.0 * bit(a.camera_ok)
            + 32.0 * bit(a.calibration_ok)
            + 128.0 * bit(a.unacknowledged)
            + 512.0 * bit(src.frames_stale);
        put(&mut r, &STATUS, status);
        put(&mut r, &ALARM_LEVEL, a.level.code().into());
        put(&mut r, &ICE_LEVEL, a.ice_level as u16 as f64);
        put(&mut r, &FAULT_CODE, fault_code(a.fault).into());
        put(&mut r, &QUALITY, m.quality.code().into());
        put(&mut r, &REASON, m.reason.code().into());
        for (int, float, v) in [
            (DIAMETER_MM, DIAMETER_MM_F32, num(m.diameter_mm)),
            (DIAMETER_SIGMA_MM, DIAMETER_SIGMA_MM_F32, num(m.diameter_sigma_mm)),
            (RADIAL_THICKNESS_MM, RADIAL_THICKNESS_MM_F32, num(m.radial_thickness_mm)),
            (RADIAL_THICKNESS_SIGMA_MM, RADIAL_THICKNESS_SIGMA_MM_F32, num(m.radial_thickness_sigma_mm)),
            (ICE_LOAD_KG_PER_M, ICE_LOAD_KG_PER_M_F32, num(m.ice_load_kg_per_m)),
            (DISTANCE_M, DISTANCE_M_F32, num(m.distance_m)),
        ] {
            put(&mut r, &int, v);
            put(&mut r, &float, v);
        }
        put_opt(&mut r, &ACCRETION_RATE_MM_PER_H, a.rate_mm_per_h);
        put_opt(&mut r, &ACCRETION_RATE_MM_PER_H_F32, a.rate_mm_per_h);
        put_opt(&mut r, &TIME_TO_ALARM_MIN, a.time_to_alarm_h.map(|h| h * 60.0));
        put_opt(&mut r, &TIME_TO_ALARM_H_F32, a.time_to_alarm_h);
        put(&mut r, &MATCHES_USED, m.matches_used.into());
        put(&mut r, &STATIONS_USED, m.stations_used.into());
        put(&mut r, &MEASUREMENT_COUNT, src.measurement_count.into());
        put(&mut r, &HEARTBEAT, src.heartbeat.into());
        put(&mut r, &CAMERA_HEALTH, bit(!a.camera_ok));
        put(&mut r, &CALIBRATION_HEALTH, bit(!a.calibration_ok));
        put(&mut r, &FIRMWARE_MAJOR, FIRMWARE_VERSION.0.into());
        put(&mut r, &FIRMWARE_MINOR, FIRMWARE_VERSION.1.into());
        put(&mut r, &FIRMWARE_PATCH, FIRMWARE_VERSION.2.into());
        put(&mut r, &MAP_VERSION_POINT, MAP_VERSION.into());
        put_opt(&mut r, &FILTERED_THICKNESS_MM, a.filtered_mm);
        put_opt(&mut r, &FILTERED_THICKNESS_MM_F32, a.filtered_mm);
        put_opt(&mut r, &FILTERED_THICKNESS_SIGMA_MM, a.filtered_sigma_mm);
        put(&mut r, &FILTERED_COUNT, f64::from(a.filtered_count.min(65_534)));
        put(&mut r, &ANSWER_USE, a.verdict.code().into());
        RegisterSnapshot { input: r, measured_at: src.measured_at, published_at: Instant::now() }
    }

    /// The input table as read at `now`: ages and uptime computed now, server-side bits set,
    /// and a fault (stale) forced when the loop stopped publishing for longer than `loop_stale`
    /// (wall time; the loop sets the same bit itself when no frame came on its own clock).
    pub fn live(&self, now: Instant, live: &LiveState) -> [u16; INPUT_LEN as usize] {
        let mut r = self.input;
        let age = |t: Instant| now.saturating_duration_since(t).as_secs_f64().floor();
        put_opt(&mut r, &LAST_MEASUREMENT_AGE_S, self.measured_at.map(age));
        put(&mut r, &UPTIME_S, age(live.started));
        put(&mut r, &SETTINGS_DEFAULTED, bit(live.settings_defaulted));
        let stale = now.saturating_duration_since(self.published_at) > live.loop_stale;
        let mut status = r[usize::from(STATUS.address)];
        status |= (u16::from(live.settings_defaulted) << 6) | (u16::from(live.unlocked) << 8);
        if stale {
            status |= (1 << 3) | (1 << 9);
            put(&mut r, &ALARM_LEVEL, crate::alarm::AlarmLevel::Fault.code().into());
            put(&mut r, &FAULT_CODE, crate::alarm::FaultCause::Stale.code().into());
        }
        r[usize::from(STATUS.address)] = status;
        r
    }
}

/// Server-side facts overlaid on the snapshot at read time.
#[derive(Debug, Clone, Copy)]
pub struct LiveState {
    /// When the server started (uptime).
    pub started: Instant,
    /// The settings file was defaulted.
    pub settings_defaulted: bool,
    /// Settings writes are unlocked.
    pub unlocked: bool,
    /// Loop silence after which the snapshot counts as stale.
    pub loop_stale: Duration,
}

/// Discrete inputs: bit n of the (live) status word.
pub fn discrete_inputs(live_input: &[u16; INPUT_LEN as usize]) -> [bool; DISCRETE_LEN as usize] {
    let status = live_input[usize::from(STATUS.address)];
    let mut out = [false; DISCRETE_LEN as usize];
    for (i, b) in out.iter_mut().enumerate() {
        *b = status & (1 << i) != 0;
    }
    out
}

/// The holding table for these settings.
pub fn settings_to_holding(s: &Settings) -> [u16; HOLDING_LEN as usize] {
    let mut r = [0u16; HOLDING_LEN as usize];
    let values = settings_values(s);
    for (p, v) in HOLDING_POINTS.iter().zip(values) {
        p.encode(v, &mut r);
    }
    r
}

fn settings_values(s: &Settings) -> [f64; HOLDING_LEN as usize] {
    [
        s.warning_threshold_mm.into(),
        s.alarm_threshold_mm.into(),
        s.hysteresis_mm.into(),
        s.debounce_raise.into(),
        s.debounce_clear.into(),
        s.bare_diameter_mm.into(),
        s.ice_density_kg_per_m3.into(),
        s.measurement_interval_s.into(),
        s.unit_id.into(),
    ]
}

/// `base` with holding registers `address..address+values.len()` replaced; `None` when the
/// range leaves the table or a raw value does not fit its field (the caller answers 02 / 03;
/// ranges are then checked by [`Settings::validate`]).
pub fn holding_to_settings(base: &Settings, address: u16, values: &[u16]) -> Option<Settings> {
    let mut regs = settings_to_holding(base);
    let start = usize::from(address);
    regs.get_mut(start..start.checked_add(values.len())?)?.copy_from_slice(values);
    let v = |p: &Point| p.decode(&regs).unwrap_or(f64::NAN);
    let small = |p: &Point, max: f64| {
        let x = v(p);
        (x.is_finite() && x <= max).then_some(x)
    };
    Some(Settings {
        warning_threshold_mm: v(&WARNING_THRESHOLD_MM) as f32,
        alarm_threshold_mm: v(&ALARM_THRESHOLD_MM) as f32,
        hysteresis_mm: v(&HYSTERESIS_MM) as f32,
        debounce_raise: small(&DEBOUNCE_RAISE, 65534.0)? as u16,
        debounce_clear: small(&DEBOUNCE_CLEAR, 65534.0)? as u16,
        bare_diameter_mm: v(&BARE_DIAMETER_MM) as f32,
        ice_density_kg_per_m3: v(&ICE_DENSITY_KG_PER_M3) as f32,
        measurement_interval_s: small(&MEASUREMENT_INTERVAL_S, 65534.0)? as u16,
        unit_id: small(&UNIT_ID, 255.0)? as u8,
    })
}
