//! The point table itself: one const per point, collected in `ALL_POINTS` (addresses are fixed here and nowhere else).

use super::map::{Access, Kind, Point, Table};

// One argument per column of the rendered table: a struct literal per point would be longer.
#[allow(clippy::too_many_arguments)]
const fn p(
    name: &'static str,
    table: Table,
    address: u16,
    kind: Kind,
    scale: f64,
    unit: &'static str,
    access: Access,
    description: &'static str,
) -> Point {
    Point { name, table, address, kind, scale, unit, access, description }
}

use Access::{Read as R, ReadWrite as RW};
use Kind::{Bool, F32, I16, U16, U32};
use Table::{Coil, Discrete, Holding, Input};

/// Version of this map's layout (input register `map_version`); bumped on any address change.
pub const MAP_VERSION: u16 = 2;

// ---- input registers: status and measurement block (0..=19) ----
/// Status bits (bit n = discrete input n).
pub const STATUS: Point = p("status", Input, 0, U16, 1.0, "", R, "bit field: bit n equals discrete input n (0 measurement_valid, 1 warning, 2 alarm, 3 fault, 4 camera_ok, 5 calibration_ok, 6 settings_defaulted, 7 alarm_unacknowledged, 8 settings_unlocked, 9 loop_stale)");
/// Alarm level shown to SCADA.
pub const ALARM_LEVEL: Point = p("alarm_level", Input, 1, U16, 1.0, "", R, "0 normal, 1 warning, 2 alarm (or latched alarm not acknowledged), 3 fault");
/// Debounced ice level.
pub const ICE_LEVEL: Point = p("ice_level", Input, 2, U16, 1.0, "", R, "debounced ice level without latch or fault: 0 normal, 1 warning, 2 alarm");
/// Fault cause.
pub const FAULT_CODE: Point = p("fault_code", Input, 3, U16, 1.0, "", R, "0 none, 1 camera failed, 2 calibration invalid, 3 stale (no valid measurement in time, or the device loop stopped publishing)");
/// Measurement quality.
pub const QUALITY: Point = p("quality", Input, 4, U16, 1.0, "", R, "quality of the last measurement: 0 ok, 1 degraded, 2 invalid");
/// Measurement reason code.
pub const REASON: Point = p("reason", Input, 5, U16, 1.0, "", R, "reason of the last measurement: 0 none, 1 conductor not found, 2 too few matches, 3 edges not found, 4 too dark, 5 calibration mismatch, 6 disparity out of range, 7 high spread, 8 camera fault, 9 calibration invalid, 10 inconsistent (the two images are not of one cylinder), 11 ambiguous range (the images do not fix the distance), 12 outline beyond (a second outline beyond a silhouette in both images: clear ice)");
/// Iced diameter.
pub const DIAMETER_MM: Point = p("diameter_mm", Input, 6, U16, 0.1, "mm", R, "iced conductor diameter D");
/// Uncertainty of the iced diameter.
pub const DIAMETER_SIGMA_MM: Point = p("diameter_sigma_mm", Input, 7, U16, 0.01, "mm", R, "1 sigma uncertainty of D");
/// Radial ice thickness.
pub const RADIAL_THICKNESS_MM: Point = p("radial_thickness_mm", Input, 8, I16, 0.1, "mm", R, "radial ice thickness t = (D - d)/2 (may be slightly negative from noise on a bare line)");
/// Uncertainty of the thickness.
pub const RADIAL_THICKNESS_SIGMA_MM: Point = p("radial_thickness_sigma_mm", Input, 9, U16, 0.01, "mm", R, "1 sigma uncertainty of t");
/// Ice load per metre.
pub const ICE_LOAD_KG_PER_M: Point = p("ice_load_kg_per_m", Input, 10, U16, 0.01, "kg/m", R, "ice load per metre w = rho * pi * t * (d + t)");
/// Distance to the conductor.
pub const DISTANCE_M: Point = p("distance_m", Input, 11, U16, 0.01, "m", R, "distance from the left camera to the conductor axis");
/// Accretion rate.
pub const ACCRETION_RATE_MM_PER_H: Point = p("accretion_rate_mm_per_h", Input, 12, I16, 0.01, "mm/h", R, "growth rate of t: least squares weighted by each answer's 1/sigma^2 over the answers of the last alarm.rate_window_s (1 h) before the latest one; held while no answer comes, not available once the latest answer is that old");
/// Time until the alarm threshold.
pub const TIME_TO_ALARM_MIN: Point = p("time_to_alarm_min", Input, 13, U16, 1.0, "min", R, "estimated time until t reaches the alarm threshold, from the filtered thickness at the latest answer and the accretion rate, counting down on the loop's clock between answers; 0 when over it, not available when the rate is not positive or not available");
/// Matches used.
pub const MATCHES_USED: Point = p("matches_used", Input, 14, U16, 1.0, "", R, "inlier matches used for the distance");
/// Stations used.
pub const STATIONS_USED: Point = p("stations_used", Input, 15, U16, 1.0, "", R, "edge stations used for the diameter");
/// Measurement counter.
pub const MEASUREMENT_COUNT: Point = p("measurement_count", Input, 16, U32, 1.0, "", R, "measurements made since start (valid or not), wraps");
/// Age of the last measurement.
pub const LAST_MEASUREMENT_AGE_S: Point = p("last_measurement_age_s", Input, 18, U32, 1.0, "s", R, "time since the last measurement, computed when read; not available before the first");

// ---- input registers: the same numbers as float32 (20..=35) ----
/// Iced diameter, float.
pub const DIAMETER_MM_F32: Point = p("diameter_mm_f32", Input, 20, F32, 1.0, "mm", R, "diameter_mm as float32");
/// Diameter uncertainty, float.
pub const DIAMETER_SIGMA_MM_F32: Point = p("diameter_sigma_mm_f32", Input, 22, F32, 1.0, "mm", R, "diameter_sigma_mm as float32");
/// Thickness, float.
pub const RADIAL_THICKNESS_MM_F32: Point = p("radial_thickness_mm_f32", Input, 24, F32, 1.0, "mm", R, "radial_thickness_mm as float32");
/// Thickness uncertainty, float.
pub const RADIAL_THICKNESS_SIGMA_MM_F32: Point = p("radial_thickness_sigma_mm_f32", Input, 26, F32, 1.0, "mm", R, "radial_thickness_sigma_mm as float32");
/// Ice load, float.
pub const ICE_LOAD_KG_PER_M_F32: Point = p("ice_load_kg_per_m_f32", Input, 28, F32, 1.0, "kg/m", R, "ice_load_kg_per_m as float32");
/// Distance, float.
pub const DISTANCE_M_F32: Point = p("distance_m_f32", Input, 30, F32, 1.0, "m", R, "distance_m as float32");
/// Accretion rate, float.
pub const ACCRETION_RATE_MM_PER_H_F32: Point = p("accretion_rate_mm_per_h_f32", Input, 32, F32, 1.0, "mm/h", R, "accretion_rate_mm_per_h as float32");
/// Time to alarm, float.
pub const TIME_TO_ALARM_H_F32: Point = p("time_to_alarm_h_f32", Input, 34, F32, 1.0, "h", R, "time_to_alarm as float32 hours");

// ---- input registers: device health (36..=45) ----
/// Uptime.
pub const UPTIME_S: Point = p("uptime_s", Input, 36, U32, 1.0, "s", R, "time since the Modbus server started, computed when read");
/// Heartbeat.
pub const HEARTBEAT: Point = p("heartbeat", Input, 38, U16, 1.0, "", R, "incremented by the device loop at every snapshot it publishes (wraps); frozen = loop stuck");
/// Camera health.
pub const CAMERA_HEALTH: Point = p("camera_health", Input, 39, U16, 1.0, "", R, "0 ok, 1 failed");
/// Calibration health.
pub const CALIBRATION_HEALTH: Point = p("calibration_health", Input, 40, U16, 1.0, "", R, "0 ok, 1 invalid or not matching the frames");
/// Settings defaulted.
pub const SETTINGS_DEFAULTED: Point = p("settings_defaulted", Input, 41, U16, 1.0, "", R, "1 when the settings file was missing or corrupt at start and the board defaults apply (cleared by a successful settings write)");
/// Firmware major.
pub const FIRMWARE_MAJOR: Point = p("firmware_major", Input, 42, U16, 1.0, "", R, "firmware version, major");
/// Firmware minor.
pub const FIRMWARE_MINOR: Point = p("firmware_minor", Input, 43, U16, 1.0, "", R, "firmware version, minor");
/// Firmware patch.
pub const FIRMWARE_PATCH: Point = p("firmware_patch", Input, 44, U16, 1.0, "", R, "firmware version, patch");
/// Map version.
pub const MAP_VERSION_POINT: Point = p("map_version", Input, 45, U16, 1.0, "", R, "version of this register map layout");

// ---- input registers: what the alarm decides on (46..=51), issue 15 ----
/// Filtered thickness.
pub const FILTERED_THICKNESS_MM: Point = p("filtered_thickness_mm", Input, 46, I16, 0.1, "mm", R, "radial thickness the alarm decides on: Kalman filter over the answers that passed the sigma gate and the consistency checks; not available before the first");
/// Its uncertainty.
pub const FILTERED_THICKNESS_SIGMA_MM: Point = p("filtered_thickness_sigma_mm", Input, 47, U16, 0.01, "mm", R, "1 sigma uncertainty of filtered_thickness_mm");
/// Answers used.
pub const FILTERED_COUNT: Point = p("filtered_count", Input, 48, U16, 1.0, "", R, "answers used by the filter since it (re)started (saturates)");
/// What was done with the last answer.
pub const ANSWER_USE: Point = p("answer_use", Input, 49, U16, 1.0, "", R, "what the alarm did with the last answer: 0 used, 1 used and filter restarted (confirmed drop or new distance), 2 no number, 3 gated (sigma above alarm.max_sigma_mm, or degraded refused), 4 inconsistent: distance jump, 5 inconsistent: faster than alarm.max_rate_mm_per_h, 6 inconsistent: more than 3 sigma from the filter (outlier)");
/// Filtered thickness, float.
pub const FILTERED_THICKNESS_MM_F32: Point = p("filtered_thickness_mm_f32", Input, 50, F32, 1.0, "mm", R, "filtered_thickness_mm as float32");
/// Input registers spanned.
pub const INPUT_LEN: u16 = 52;

// ---- holding registers: settings (0..=8) ----
/// Warning threshold.
pub const WARNING_THRESHOLD_MM: Point = p("warning_threshold_mm", Holding, 0, U16, 0.1, "mm", RW, "warning threshold on t, 0.1..100, below alarm_threshold_mm");
/// Alarm threshold.
pub const ALARM_THRESHOLD_MM: Point = p("alarm_threshold_mm", Holding, 1, U16, 0.1, "mm", RW, "alarm threshold on t, 0.1..100");
/// Hysteresis.
pub const HYSTERESIS_MM: Point = p("hysteresis_mm", Holding, 2, U16, 0.1, "mm", RW, "a level clears only below threshold - hysteresis, 0..50, below warning_threshold_mm");
/// Debounce to raise.
pub const DEBOUNCE_RAISE: Point = p("debounce_raise", Holding, 3, U16, 1.0, "", RW, "consecutive valid measurements to raise a level, 1..100");
/// Debounce to clear.
pub const DEBOUNCE_CLEAR: Point = p("debounce_clear", Holding, 4, U16, 1.0, "", RW, "consecutive valid measurements to clear a level, 1..100");
/// Bare diameter.
pub const BARE_DIAMETER_MM: Point = p("bare_diameter_mm", Holding, 5, U16, 0.01, "mm", RW, "bare conductor diameter d, 1..100");
/// Ice density.
pub const ICE_DENSITY_KG_PER_M3: Point = p("ice_density_kg_per_m3", Holding, 6, U16, 1.0, "kg/m3", RW, "ice density rho, 100..1000");
/// Measurement interval.
pub const MEASUREMENT_INTERVAL_S: Point = p("measurement_interval_s", Holding, 7, U16, 1.0, "s", RW, "time between measurements, 1..3600");
/// Unit id.
pub const UNIT_ID: Point = p("unit_id", Holding, 8, U16, 1.0, "", RW, "Modbus unit id answered on RTU, 1..247");
/// Holding registers spanned.
pub const HOLDING_LEN: u16 = 9;

// ---- coils: commands (0..=2) ----
/// Acknowledge.
pub const ACKNOWLEDGE_ALARM: Point = p("acknowledge_alarm", Coil, 0, Bool, 1.0, "", RW, "write 1 to acknowledge a latched alarm; reads 0");
/// Measure now.
pub const MEASURE_NOW: Point = p("measure_now", Coil, 1, Bool, 1.0, "", RW, "write 1 to trigger a measurement now; reads 0");
/// Unlock settings.
pub const SETTINGS_UNLOCK: Point = p("settings_unlock", Coil, 2, Bool, 1.0, "", RW, "write 1 to allow settings writes for the unlock timeout, 0 to lock again; reads 1 while unlocked");
/// Coils spanned.
pub const COIL_LEN: u16 = 3;

// ---- discrete inputs: status bits (0..=9), the same as the bits of `status` ----
/// Bit 0.
pub const MEASUREMENT_VALID: Point = p("measurement_valid", Discrete, 0, Bool, 1.0, "", R, "the last measurement is ok or degraded");
/// Bit 1.
pub const WARNING: Point = p("warning", Discrete, 1, Bool, 1.0, "", R, "ice level at or above warning (also on during an alarm)");
/// Bit 2.
pub const ALARM: Point = p("alarm", Discrete, 2, Bool, 1.0, "", R, "alarm, or a latched alarm not acknowledged");
/// Bit 3.
pub const FAULT: Point = p("fault", Discrete, 3, Bool, 1.0, "", R, "fault: see fault_code");
/// Bit 4.
pub const CAMERA_OK: Point = p("camera_ok", Discrete, 4, Bool, 1.0, "", R, "camera delivers frames");
/// Bit 5.
pub const CALIBRATION_OK: Point = p("calibration_ok", Discrete, 5, Bool, 1.0, "", R, "calibration valid");
/// Bit 6.
pub const SETTINGS_DEFAULTED_BIT: Point = p("settings_defaulted_bit", Discrete, 6, Bool, 1.0, "", R, "same as input register settings_defaulted");
/// Bit 7.
pub const ALARM_UNACKNOWLEDGED: Point = p("alarm_unacknowledged", Discrete, 7, Bool, 1.0, "", R, "an alarm was raised and not acknowledged");
/// Bit 8.
pub const SETTINGS_UNLOCKED: Point = p("settings_unlocked", Discrete, 8, Bool, 1.0, "", R, "settings writes are currently allowed");
/// Bit 9.
pub const LOOP_STALE: Point = p("loop_stale", Discrete, 9, Bool, 1.0, "", R, "no fresh data for 2 x measurement_interval_s + 30 s: on the loop's own clock (simulated time with --clock virtual) no frame was measured for that long (the camera lost: fault_code 1 beside it), or, judged on wall time when read, the device loop has not published for that long (the loop stuck: fault, fault_code 3); clears with the next measured frame");
/// Discrete inputs spanned.
pub const DISCRETE_LEN: u16 = 10;

/// All points, in table then address order.
pub const ALL_POINTS: &[Point] = &[
    STATUS, ALARM_LEVEL, ICE_LEVEL, FAULT_CODE, QUALITY, REASON, DIAMETER_MM, DIAMETER_SIGMA_MM,
    RADIAL_THICKNESS_MM, RADIAL_THICKNESS_SIGMA_MM, ICE_LOAD_KG_PER_M, DISTANCE_M,
    ACCRETION_RATE_MM_PER_H, TIME_TO_ALARM_MIN, MATCHES_USED, STATIONS_USED, MEASUREMENT_COUNT,
    LAST_MEASUREMENT_AGE_S, DIAMETER_MM_F32, DIAMETER_SIGMA_MM_F32, RADIAL_THICKNESS_MM_F32,
    RADIAL_THICKNESS_SIGMA_MM_F32, ICE_LOAD_KG_PER_M_F32, DISTANCE_M_F32,
    ACCRETION_RATE_MM_PER_H_F32, TIME_TO_ALARM_H_F32, UPTIME_S, HEARTBEAT, CAMERA_HEALTH,
    CALIBRATION_HEALTH, SETTINGS_DEFAULTED, FIRMWARE_MAJOR, FIRMWARE_MINOR, FIRMWARE_PATCH,
    MAP_VERSION_POINT, FILTERED_THICKNESS_MM, FILTERED_THICKNESS_SIGMA_MM, FILTERED_COUNT,
    ANSWER_USE, FILTERED_THICKNESS_MM_F32, WARNING_THRESHOLD_MM, ALARM_THRESHOLD_MM, HYSTERESIS_MM, DEBOUNCE_RAISE,
    DEBOUNCE_CLEAR, BARE_DIAMETER_MM, ICE_DENSITY_KG_PER_M3, MEASUREMENT_INTERVAL_S, UNIT_ID,
    ACKNOWLEDGE_ALARM, MEASURE_NOW, SETTINGS_UNLOCK, MEASUREMENT_VALID, WARNING, ALARM, FAULT,
    CAMERA_OK, CALIBRATION_OK, SETTINGS_DEFAULTED_BIT, ALARM_UNACKNOWLEDGED, SETTINGS_UNLOCKED,
    LOOP_STALE,
];

/// The holding registers in address order (settings ↔ registers).
pub const HOLDING_POINTS: [Point; HOLDING_LEN as usize] = [
    WARNING_THRESHOLD_MM, ALARM_THRESHOLD_MM, HYSTERESIS_MM, DEBOUNCE_RAISE, DEBOUNCE_CLEAR,
    BARE_DIAMETER_MM, ICE_DENSITY_KG_PER_M3, MEASUREMENT_INTERVAL_S, UNIT_ID,
];
