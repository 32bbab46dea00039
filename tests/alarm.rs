//! Alarm state machine properties: debounce and hysteresis hold for any sequence, latch and faults reach the registers.

use icesight::alarm::{AlarmConfig, AlarmLevel, AlarmMachine, FaultCause, IceLevel, Thresholds};
use icesight::measure::{Measurement, Reason};
use icesight::modbus::map;
use icesight::modbus::{RegisterSnapshot, SnapshotSource};
use proptest::prelude::*;

fn thresholds(raise: u16, clear: u16, hyst: f64) -> Thresholds {
    Thresholds { warning_mm: 6.0, alarm_mm: 10.0, hysteresis_mm: hyst, debounce_raise: raise, debounce_clear: clear }
}

/// A thickness sequence (mm) with some NaN (invalid) entries, and the debounce settings.
fn scenario() -> impl Strategy<Value = (Vec<f64>, u16, u16, f64)> {
    let value = prop_oneof![
        8 => 0.0..16.0f64,
        1 => Just(f64::NAN),
        2 => prop_oneof![Just(5.9), Just(6.0), Just(9.0), Just(9.99), Just(10.0)],
    ];
    (prop::collection::vec(value, 1..200), 1u16..6, 1u16..6, 0.0..3.0f64)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// A level is entered only after `raise` consecutive valid values that all qualify for it,
    /// and left only after `clear` consecutive valid values below its threshold − hysteresis.
    #[test]
    fn debounce_and_hysteresis_hold((values, raise, clear, hyst) in scenario()) {
        let th = thresholds(raise, clear, hyst);
        let mut m = AlarmMachine::new(AlarmConfig::default(), 0.0);
        let mut valid: Vec<f64> = Vec::new();
        let mut prev = IceLevel::Normal;
        for (i, &v) in values.iter().enumerate() {
            let s = m.observe_thickness(v, &th, 60.0 * i as f64);
            if v.is_finite() {
                valid.push(v);
            }
            let now = s.ice_level;
            if now != prev {
                prop_assert!(v.is_finite(), "an invalid value changed the level at {}", i);
                let need = usize::from(if now > prev { raise } else { clear });
                prop_assert!(valid.len() >= need);
                let run = &valid[valid.len() - need..];
                match (prev, now) {
                    (_, IceLevel::Alarm) => prop_assert!(run.iter().all(|&t| t >= th.alarm_mm), "alarm entered on {:?}", run),
                    (IceLevel::Normal, IceLevel::Warning) => prop_assert!(run.iter().all(|&t| t >= th.warning_mm), "warning entered on {:?}", run),
                    (IceLevel::Alarm, IceLevel::Warning) => prop_assert!(run.iter().all(|&t| t < th.alarm_mm - th.hysteresis_mm), "alarm left on {:?}", run),
                    (_, IceLevel::Normal) => prop_assert!(run.iter().all(|&t| t < th.warning_mm - th.hysteresis_mm), "warning left on {:?}", run),
                    other => prop_assert!(false, "impossible transition {:?}", other),
                }
            }
            prev = now;
        }
    }

    /// With latching, once the alarm was raised the shown level stays `Alarm` until acknowledged.
    #[test]
    fn latched_alarm_needs_acknowledge((values, raise, clear, hyst) in scenario()) {
        let th = thresholds(raise, clear, hyst);
        let mut m = AlarmMachine::new(AlarmConfig::default(), 0.0);
        let mut raised = false;
        for (i, &v) in values.iter().enumerate() {
            let s = m.observe_thickness(v, &th, 60.0 * i as f64);
            raised |= s.ice_level == IceLevel::Alarm;
            if raised {
                prop_assert_eq!(s.level, AlarmLevel::Alarm);
            }
        }
        let s = m.acknowledge(60.0 * values.len() as f64);
        prop_assert_eq!(s.level == AlarmLevel::Alarm, s.ice_level == IceLevel::Alarm);
    }
}

#[test]
fn fault_and_alarm_reach_the_registers() {
    let th = AlarmConfig::default().thresholds();
    let mut m = AlarmMachine::new(AlarmConfig::default(), 0.0);
    let iced = Measurement {
        radial_thickness_mm: 12.0,
        radial_thickness_sigma_mm: 0.2, // under the board's max_sigma_mm gate
        distance_m: 6.0,
        quality: icesight::measure::Quality::Ok,
        reason: Reason::None,
        ..Measurement::invalid(Reason::None)
    };
    let mut status = m.tick(0.0);
    for i in 0..3 {
        status = m.observe(&iced, &th, f64::from(i) * 60.0);
    }
    let snap = |m: &Measurement, s| {
        RegisterSnapshot::build(&SnapshotSource {
            measurement: Some(m),
            alarm: s,
            measurement_count: 3,
            heartbeat: 3,
            measured_at: None,
            frames_stale: false,
        })
    };
    let r = snap(&iced, &status).input;
    assert_eq!(map::ALARM_LEVEL.decode(&r), Some(2.0));
    assert_eq!(r[0] & 0b1000_0110, 0b1000_0110, "warning, alarm, unacknowledged bits");
    let dead = Measurement::invalid(Reason::CameraFault);
    let status = m.observe(&dead, &th, 200.0);
    assert_eq!(status.fault, Some(FaultCause::CameraFailed));
    let r = snap(&dead, &status).input;
    assert_eq!(map::ALARM_LEVEL.decode(&r), Some(3.0));
    assert_eq!(map::FAULT_CODE.decode(&r), Some(1.0));
    assert_eq!(map::CAMERA_HEALTH.decode(&r), Some(1.0));
    assert_eq!(map::DIAMETER_MM.decode(&r), None, "invalid measurement: not available");
    assert_eq!(map::DIAMETER_MM_F32.decode(&r), None);
    assert_eq!(r[0] & (1 << 4), 0, "camera_ok bit clear");
    let status = m.tick(200.0 + 700.0);
    assert_eq!(status.fault, Some(FaultCause::CameraFailed), "camera fault outranks stale");
}

#[test]
fn stale_snapshot_is_shown_as_fault_by_the_server() {
    use std::time::{Duration, Instant};
    let snap = RegisterSnapshot::empty();
    let live = icesight::modbus::snapshot::LiveState {
        started: Instant::now(),
        settings_defaulted: false,
        unlocked: false,
        loop_stale: Duration::from_millis(10),
    };
    std::thread::sleep(Duration::from_millis(30));
    let r = snap.live(Instant::now(), &live);
    assert_eq!(map::ALARM_LEVEL.decode(&r), Some(3.0));
    assert_eq!(map::FAULT_CODE.decode(&r), Some(3.0));
    assert_ne!(r[0] & (1 << 9), 0, "loop_stale bit");
    assert_eq!(map::LAST_MEASUREMENT_AGE_S.decode(&r), None, "no measurement yet");
}
