//! Properties of the register map, the postcard round trips and the write protection, for any input proptest draws.
//!
//! The alarm machine's properties (debounce, hysteresis, latch) are in `tests/alarm.rs`.

use std::sync::Arc;
use std::time::{Duration, Instant};

use icesight::alarm::{AlarmLevel, AlarmStatus, FaultCause, IceLevel};
use icesight::calib::{decode_compact, encode_compact, parse_filestorage, to_filestorage, Rectification, StereoCalib};
use icesight::measure::{Measurement, Quality, Reason};
use icesight::modbus::map::{self, Kind, Point, Table, HOLDING_LEN, INPUT_LEN};
use icesight::modbus::snapshot::{holding_to_settings, settings_to_holding};
use icesight::modbus::{Command, ModbusService, RegisterSnapshot, ServerHandles, ServicePolicy, SnapshotSource};
use icesight::settings::{Settings, SettingsStore};
use icesight::stereo::camera::Camera;
use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;
use tokio::sync::{mpsc, watch};
use tokio_modbus::prelude::{ExceptionCode, Request, Response};

// ---------------------------------------------------------------- strategies

/// A number as a measurement may carry it: ordinary, out of any register's range, or not finite.
fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -50.0..500.0f64,
        1 => prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(-1e12), Just(1e12), Just(6553.4), Just(6553.5)],
    ]
}

fn measurement() -> impl Strategy<Value = Measurement> {
    let quality = prop_oneof![Just(Quality::Ok), Just(Quality::Degraded), Just(Quality::Invalid)];
    let reason = prop_oneof![Just(Reason::None), Just(Reason::EdgesNotFound), Just(Reason::CameraFault)];
    (prop::array::uniform6(number()), quality, reason, any::<u32>(), any::<u32>()).prop_map(|(v, quality, reason, matches, stations)| {
        Measurement {
            diameter_mm: v[0],
            diameter_sigma_mm: v[1],
            radial_thickness_mm: v[2],
            radial_thickness_sigma_mm: v[3],
            ice_load_kg_per_m: v[4],
            distance_m: v[5],
            quality,
            reason,
            matches_used: matches,
            stations_used: stations,
        }
    })
}

fn alarm_status() -> impl Strategy<Value = AlarmStatus> {
    let level = prop_oneof![Just(AlarmLevel::Normal), Just(AlarmLevel::Warning), Just(AlarmLevel::Alarm), Just(AlarmLevel::Fault)];
    let ice = prop_oneof![Just(IceLevel::Normal), Just(IceLevel::Warning), Just(IceLevel::Alarm)];
    let fault = prop::option::of(prop_oneof![Just(FaultCause::CameraFailed), Just(FaultCause::CalibrationInvalid), Just(FaultCause::Stale)]);
    (level, ice, fault, any::<(bool, bool, bool)>(), prop::option::of(number()), prop::option::of(number())).prop_map(
        |(level, ice_level, fault, (unacknowledged, camera_ok, calibration_ok), rate_mm_per_h, time_to_alarm_h)| AlarmStatus {
            level,
            ice_level,
            fault,
            unacknowledged,
            camera_ok,
            calibration_ok,
            rate_mm_per_h,
            time_to_alarm_h,
            filtered_mm: rate_mm_per_h,
            filtered_sigma_mm: time_to_alarm_h.map(f64::abs),
            filtered_count: 7,
            verdict: icesight::alarm::Verdict::Used,
        },
    )
}

/// Settings that pass `Settings::validate`.
fn valid_settings() -> impl Strategy<Value = Settings> {
    (0.2..99.0f32, 0.0..1.0f32, 0.0..1.0f32, 1u16..=100, 1u16..=100, 1.0..100.0f32, 100.0..1000.0f32, 1u16..=3600, 1u8..=247)
        .prop_map(|(alarm, wf, hf, raise, clear, bare, rho, interval, unit)| {
            let warning = (0.1 + wf * (alarm - 0.1)).min(alarm * 0.999).max(0.1);
            let hysteresis = (hf * warning * 0.99).min(50.0);
            Settings {
                warning_threshold_mm: warning,
                alarm_threshold_mm: alarm,
                hysteresis_mm: hysteresis,
                debounce_raise: raise,
                debounce_clear: clear,
                bare_diameter_mm: bare,
                ice_density_kg_per_m3: rho,
                measurement_interval_s: interval,
                unit_id: unit,
            }
        })
        .prop_filter("valid", |s| s.validate().is_ok())
}

/// Any bit pattern in every field (NaN, negative, out of range).
fn any_settings() -> impl Strategy<Value = Settings> {
    (any::<[u32; 5]>(), any::<[u16; 3]>(), any::<u8>()).prop_map(|(f, u, unit_id)| Settings {
        warning_threshold_mm: f32::from_bits(f[0]),
        alarm_threshold_mm: f32::from_bits(f[1]),
        hysteresis_mm: f32::from_bits(f[2]),
        debounce_raise: u[0],
        debounce_clear: u[1],
        bare_diameter_mm: f32::from_bits(f[3]),
        ice_density_kg_per_m3: f32::from_bits(f[4]),
        measurement_interval_s: u[2],
        unit_id,
    })
}

fn camera() -> impl Strategy<Value = Camera> {
    (100.0..5000.0f64, 0.8..1.25f64, 0.0..4000.0f64, 0.0..3000.0f64, prop::array::uniform5(-0.5..0.5f64))
        .prop_map(|(fx, aspect, cx, cy, dist)| Camera { fx, fy: fx * aspect, cx, cy, dist })
}

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![-1e4..1e4f64, Just(0.0), Just(-0.0), Just(f64::MIN_POSITIVE), Just(1e300)]
}

/// Calibrations that pass `StereoCalib::validate`, with and without a stored rectification.
fn valid_calib() -> impl Strategy<Value = StereoCalib> {
    let size = prop_oneof![Just((0u32, 0u32)), (1u32..=16384, 1u32..=16384)];
    let rect = prop::option::of(
        (prop::array::uniform9(finite()), prop::array::uniform9(finite()), prop::array::uniform12(finite()), prop::array::uniform12(finite()), prop::array::uniform16(finite()))
            .prop_map(|(r1, r2, p1, p2, q)| Rectification {
                r1: [[r1[0], r1[1], r1[2]], [r1[3], r1[4], r1[5]], [r1[6], r1[7], r1[8]]],
                r2: [[r2[0], r2[1], r2[2]], [r2[3], r2[4], r2[5]], [r2[6], r2[7], r2[8]]],
                p1: [[p1[0], p1[1], p1[2], p1[3]], [p1[4], p1[5], p1[6], p1[7]], [p1[8], p1[9], p1[10], p1[11]]],
                p2: [[p2[0], p2[1], p2[2], p2[3]], [p2[4], p2[5], p2[6], p2[7]], [p2[8], p2[9], p2[10], p2[11]]],
                q: [[q[0], q[1], q[2], q[3]], [q[4], q[5], q[6], q[7]], [q[8], q[9], q[10], q[11]], [q[12], q[13], q[14], q[15]]],
            }),
    );
    let axis_angle = (prop::array::uniform3(-0.3..0.3f64)).prop_map(|v| Rotation3::new(Vector3::new(v[0], v[1], v[2])));
    let t = (prop::array::uniform3(-1.0..1.0f64), 0.01..10.0f64).prop_filter_map("non-zero direction", |(d, len)| {
        let v = Vector3::new(d[0], d[1], d[2]);
        (v.norm() > 1e-3).then(|| v.normalize() * len)
    });
    (size, camera(), camera(), axis_angle, t, rect)
        .prop_map(|((width, height), left, right, r, t, rect)| {
            let m = r.matrix();
            StereoCalib {
                width,
                height,
                left,
                right,
                r: [[m[(0, 0)], m[(0, 1)], m[(0, 2)]], [m[(1, 0)], m[(1, 1)], m[(1, 2)]], [m[(2, 0)], m[(2, 1)], m[(2, 2)]]],
                t: [t.x, t.y, t.z],
                rect,
            }
        })
        .prop_filter("valid", |c| c.validate().is_ok())
}

// ---------------------------------------------------------------- a service to ask

struct Fixture {
    svc: ModbusService,
    store: Arc<SettingsStore>,
    commands: mpsc::Receiver<Command>,
    _snap: watch::Sender<RegisterSnapshot>,
}

fn fixture(snapshot: RegisterSnapshot, settings: Settings, policy: ServicePolicy) -> Fixture {
    let store = Arc::new(SettingsStore::in_memory(settings));
    let (snap, rx) = watch::channel(snapshot);
    let (tx, commands) = mpsc::channel(64);
    let handles = ServerHandles { snapshot: rx, settings: Arc::clone(&store), commands: tx };
    Fixture { svc: ModbusService::new(handles, policy), store, commands, _snap: snap }
}

const OPEN: ServicePolicy = ServicePolicy { read_only: false, unlock_timeout: Duration::from_secs(300) };

fn block_on<F: std::future::Future>(f: F) -> F::Output {
    tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime").block_on(f)
}

/// Input registers computed at read time (uptime, age of the last measurement).
fn is_live(address: u16) -> bool {
    [map::UPTIME_S, map::LAST_MEASUREMENT_AGE_S].iter().any(|p| (p.address..p.address + p.kind.width()).contains(&address))
}

/// True when `a..a+q` takes one half of a 32-bit point of `table`.
fn splits(table: Table, a: u16, q: u16) -> bool {
    let (start, end) = (u32::from(a), u32::from(a) + u32::from(q));
    map::points().iter().filter(|p| p.table == table && p.kind.width() == 2).any(|p| {
        let (lo, hi) = (u32::from(p.address), u32::from(p.address) + 2);
        (start > lo && start < hi) || (end > lo && end < hi)
    })
}

/// The engineering value a register point should show for `v`, or `None` for "not available".
fn expected(p: &Point, v: f64) -> Option<f64> {
    let raw = (v / p.scale).round();
    let ok = match p.kind {
        Kind::U16 => raw.is_finite() && (0.0..65535.0).contains(&raw),
        Kind::I16 => raw.is_finite() && (-32768.0..32767.0).contains(&raw),
        Kind::U32 => raw.is_finite() && (0.0..4294967295.0).contains(&raw),
        Kind::F32 => !(v as f32).is_nan(),
        Kind::Bool => unreachable!("no bool in the register tables"),
    };
    ok.then(|| if p.kind == Kind::F32 { f64::from(v as f32) } else { raw * p.scale })
}

// ---------------------------------------------------------------- properties

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Every input register a client reads is the snapshot's (live fields aside), and every
    /// measurement point decodes to the value the loop put in (scaled, or "not available").
    #[test]
    fn every_input_register_reads_back_what_the_snapshot_holds(
        m in measurement(), alarm in alarm_status(), count in any::<u32>(), heartbeat in any::<u16>(),
        a in 0u16..INPUT_LEN, q in 1u16..=INPUT_LEN,
    ) {
        let snap = RegisterSnapshot::build(&SnapshotSource { measurement: Some(&m), alarm: &alarm, measurement_count: count, heartbeat, measured_at: Some(Instant::now()), frames_stale: false });
        let f = fixture(snap, Settings::default(), OPEN);
        let q = q.min(INPUT_LEN - a);
        let r = block_on(f.svc.handle(Request::ReadInputRegisters(a, q)));
        if splits(Table::Input, a, q) {
            prop_assert_eq!(r, Err(ExceptionCode::IllegalDataAddress));
            return Ok(());
        }
        let Ok(Response::ReadInputRegisters(words)) = r else { return Err(TestCaseError::fail(format!("{r:?}"))) };
        prop_assert_eq!(words.len(), usize::from(q));
        for (i, w) in words.iter().enumerate() {
            let addr = a + i as u16;
            if !is_live(addr) {
                prop_assert_eq!(*w, snap.input[usize::from(addr)], "input register {}", addr);
            }
        }
        let valid = m.quality != Quality::Invalid;
        let full = block_on(f.svc.handle(Request::ReadInputRegisters(0, INPUT_LEN)));
        let Ok(Response::ReadInputRegisters(all)) = full else { return Err(TestCaseError::fail("full read")) };
        for (p, v) in [
            (map::DIAMETER_MM, m.diameter_mm), (map::DIAMETER_MM_F32, m.diameter_mm),
            (map::RADIAL_THICKNESS_MM, m.radial_thickness_mm), (map::RADIAL_THICKNESS_MM_F32, m.radial_thickness_mm),
            (map::ICE_LOAD_KG_PER_M, m.ice_load_kg_per_m), (map::DISTANCE_M, m.distance_m), (map::DISTANCE_M_F32, m.distance_m),
        ] {
            let want = if valid { expected(&p, v) } else { None };
            let got = p.decode(&all);
            match (want, got) {
                (Some(w), Some(g)) => prop_assert!(w == g || (w - g).abs() <= 1e-9 * w.abs().max(1.0), "{}: {} shown as {}", p.name, v, g),
                (w, g) => prop_assert_eq!(w.is_some(), g.is_some(), "{}: {} shown as {:?}", p.name, v, g),
            }
        }
        // What the alarm decides on (issue 15) is shown whatever the last answer's quality.
        for (p, v) in [
            (map::FILTERED_THICKNESS_MM, alarm.filtered_mm), (map::FILTERED_THICKNESS_MM_F32, alarm.filtered_mm),
            (map::FILTERED_THICKNESS_SIGMA_MM, alarm.filtered_sigma_mm),
        ] {
            let want = expected(&p, v.unwrap_or(f64::NAN));
            let got = p.decode(&all);
            match (want, got) {
                (Some(w), Some(g)) => prop_assert!(w == g || (w - g).abs() <= 1e-9 * w.abs().max(1.0), "{}: {:?} shown as {}", p.name, v, g),
                (w, g) => prop_assert_eq!(w.is_some(), g.is_some(), "{}: {:?} shown as {:?}", p.name, v, g),
            }
        }
        prop_assert_eq!(map::ANSWER_USE.decode(&all), Some(f64::from(alarm.verdict.code())));
        prop_assert_eq!(map::MEASUREMENT_COUNT.decode(&all), (count != u32::MAX).then_some(f64::from(count)));
        prop_assert_eq!(map::QUALITY.decode(&all), Some(f64::from(m.quality.code())));
    }

    /// No register read or write takes one half of a 32-bit value: it is refused with 02 and
    /// anything else in range is answered, in every register table.
    #[test]
    fn no_register_access_splits_a_32_bit_value(a in 0u16..INPUT_LEN, q in 1u16..=INPUT_LEN) {
        let f = fixture(RegisterSnapshot::empty(), Settings::default(), OPEN);
        let q = q.min(INPUT_LEN - a);
        let r = block_on(f.svc.handle(Request::ReadInputRegisters(a, q)));
        prop_assert_eq!(r.is_err(), splits(Table::Input, a, q), "input {}+{}: {:?}", a, q, r);
        if let Err(e) = r {
            prop_assert_eq!(e, ExceptionCode::IllegalDataAddress);
        }
        let (ha, hq) = (a % HOLDING_LEN, q.min(HOLDING_LEN - a % HOLDING_LEN));
        let r = block_on(f.svc.handle(Request::ReadHoldingRegisters(ha, hq)));
        prop_assert_eq!(r.is_err(), splits(Table::Holding, ha, hq));
    }

    /// Every holding register reads back the settings in force, and each decodes to its field.
    #[test]
    fn every_holding_register_reads_back_the_settings(s in valid_settings(), a in 0u16..HOLDING_LEN, q in 1u16..=HOLDING_LEN) {
        let f = fixture(RegisterSnapshot::empty(), s, OPEN);
        let q = q.min(HOLDING_LEN - a);
        let regs = settings_to_holding(&s);
        let r = block_on(f.svc.handle(Request::ReadHoldingRegisters(a, q)));
        prop_assert_eq!(r, Ok(Response::ReadHoldingRegisters(regs[usize::from(a)..usize::from(a + q)].to_vec())));
        for (p, v) in [
            (map::WARNING_THRESHOLD_MM, f64::from(s.warning_threshold_mm)), (map::ALARM_THRESHOLD_MM, f64::from(s.alarm_threshold_mm)),
            (map::HYSTERESIS_MM, f64::from(s.hysteresis_mm)), (map::DEBOUNCE_RAISE, f64::from(s.debounce_raise)),
            (map::BARE_DIAMETER_MM, f64::from(s.bare_diameter_mm)), (map::ICE_DENSITY_KG_PER_M3, f64::from(s.ice_density_kg_per_m3)),
            (map::MEASUREMENT_INTERVAL_S, f64::from(s.measurement_interval_s)), (map::UNIT_ID, f64::from(s.unit_id)),
        ] {
            let g = p.decode(&regs).unwrap_or(f64::NAN);
            prop_assert!((g - v).abs() <= p.scale / 2.0 + 1e-6, "{}: {} reads {}", p.name, v, g);
        }
        // Writing back what was read changes nothing (the registers are a fixed point).
        let back = holding_to_settings(&s, 0, &regs).expect("in range");
        prop_assert_eq!(settings_to_holding(&back), regs);
    }

    /// Settings file bytes: valid settings round-trip exactly; postcard keeps every bit of any
    /// value, and the decoder refuses what does not validate.
    #[test]
    fn settings_postcard_round_trip(s in valid_settings(), raw in any_settings()) {
        let bytes = s.encode().expect("encode");
        prop_assert_eq!(Settings::decode(&bytes).expect("decode"), s);
        let body: Settings = postcard::from_bytes(&postcard::to_stdvec(&raw).expect("postcard")).expect("postcard back");
        prop_assert_eq!(postcard::to_stdvec(&body).expect("postcard"), postcard::to_stdvec(&raw).expect("postcard"));
        let file = raw.encode().expect("encode");
        prop_assert_eq!(Settings::decode(&file).is_ok(), raw.validate().is_ok());
    }

    /// Compact calibration (postcard + CRC) and FileStorage text both give back the calibration.
    #[test]
    fn calibration_round_trips(c in valid_calib()) {
        let bin = encode_compact(&c).expect("encode");
        prop_assert_eq!(&decode_compact(&bin).expect("decode"), &c);
        let text = to_filestorage(&c);
        let back = StereoCalib::from_nodes(&parse_filestorage(&text).expect("parse")).expect("validate");
        prop_assert_eq!(&back, &c);
        // One flipped bit anywhere in the compact form is caught.
        let mut bad = bin.clone();
        let i = bin.len() / 2;
        bad[i] ^= 0x10;
        prop_assert!(decode_compact(&bad).is_err());
    }

    /// Without the unlock coil, no sequence of register writes changes the settings; in read-only
    /// mode no write of any kind (unlock included) changes anything or reaches the loop.
    #[test]
    fn writes_need_unlock_and_read_only_refuses_all(
        writes in prop::collection::vec((0u16..12, any::<u16>(), prop::collection::vec(any::<u16>(), 1..12), any::<bool>()), 1..20),
        coils in prop::collection::vec((0u16..4, any::<bool>()), 0..8),
    ) {
        let locked = fixture(RegisterSnapshot::empty(), Settings::default(), OPEN);
        let mut ro = fixture(RegisterSnapshot::empty(), Settings::default(), ServicePolicy { read_only: true, ..OPEN });
        block_on(async {
            for (a, v, words, single) in &writes {
                let req = || if *single { Request::WriteSingleRegister(*a, *v) } else { Request::WriteMultipleRegisters(*a, words.clone().into()) };
                let r = locked.svc.handle(req()).await;
                prop_assert!(r.is_err(), "locked write answered {:?}", r);
                prop_assert!(ro.svc.handle(req()).await.is_err());
            }
            prop_assert!(ro.svc.handle(Request::WriteSingleCoil(map::SETTINGS_UNLOCK.address, true)).await.is_err());
            for (a, on) in &coils {
                prop_assert!(ro.svc.handle(Request::WriteSingleCoil(*a, *on)).await.is_err());
                prop_assert!(ro.svc.handle(Request::WriteMultipleCoils(*a, vec![*on, true].into())).await.is_err());
            }
            for (a, v, words, single) in &writes {
                let req = if *single { Request::WriteSingleRegister(*a, *v) } else { Request::WriteMultipleRegisters(*a, words.clone().into()) };
                prop_assert!(ro.svc.handle(req).await.is_err(), "read-only after an unlock attempt");
            }
            Ok(())
        })?;
        prop_assert_eq!(locked.store.current(), Settings::default());
        prop_assert_eq!(ro.store.current(), Settings::default());
        prop_assert!(ro.commands.try_recv().is_err(), "read-only mode sent a command");
    }
}

/// The unlock lasts `unlock_timeout` and no longer; writing 0 to the coil locks at once.
#[test]
fn unlock_expires_and_can_be_revoked() {
    let f = fixture(RegisterSnapshot::empty(), Settings::default(), ServicePolicy { read_only: false, unlock_timeout: Duration::from_millis(200) });
    let unlock = |on| f.svc.handle(Request::WriteSingleCoil(map::SETTINGS_UNLOCK.address, on));
    let write = |v| f.svc.handle(Request::WriteSingleRegister(map::WARNING_THRESHOLD_MM.address, v));
    block_on(async {
        assert!(unlock(true).await.is_ok());
        assert!(write(50).await.is_ok(), "unlocked");
        assert!(unlock(false).await.is_ok());
        assert_eq!(write(51).await, Err(ExceptionCode::IllegalFunction), "locked again by writing 0");
        assert!(unlock(true).await.is_ok());
        tokio::time::sleep(Duration::from_millis(300)).await;
        assert_eq!(write(52).await, Err(ExceptionCode::IllegalFunction), "expired");
    });
    assert_eq!(f.store.current().warning_threshold_mm, 5.0);
}
