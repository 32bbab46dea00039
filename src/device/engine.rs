//! One measurement cycle of the loop (capture → rectify → pipeline → measure → alarm → snapshot), camera
//! fault handling with back-off, and the ticks that keep the registers fresh between measurements.

use super::workspace::{Calibrations, Workspace};
use super::{Backoff, DeviceConfig, DeviceError};
use crate::alarm::{AlarmMachine, AlarmStatus};
use crate::capture::{CaptureError, FrameSource};
use crate::measure::{MeasureConfig, Measurement, Quality, Reason};
use crate::modbus::{RegisterSnapshot, SnapshotSource};
use crate::settings::Settings;
use opencv::core::Size;
use opencv::prelude::*;
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// What one call of [`Engine::measure_once`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cycle {
    /// A measurement was made (valid or not) and published.
    Measured,
    /// The camera failed; the fault was published and a retry is scheduled.
    CameraFault,
    /// A `--once` replay has no more pairs.
    EndOfStream,
}

/// Time spent in each stage of one cycle (ms).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    /// Capture (decode included).
    pub capture_ms: f64,
    /// Downscale and rectification.
    pub rectify_ms: f64,
    /// The key-point pipeline after rectification.
    pub pipeline_ms: f64,
    /// The measurement.
    pub measure_ms: f64,
    /// The whole cycle, publication and annotation included.
    pub total_ms: f64,
}

/// What a cycle hands to an observer (the simulation prints it).
#[derive(Debug)]
pub struct Report<'a> {
    /// Measurements made since start (this one included).
    pub count: u32,
    /// The stored pair's name, when the source has one.
    pub pair: Option<&'a str>,
    /// The measurement (invalid with `CameraFault` when the camera failed).
    pub measurement: &'a Measurement,
    /// Alarm status after it.
    pub alarm: &'a AlarmStatus,
    /// The capture error, when there was one.
    pub error: Option<&'a CaptureError>,
    /// Stage times.
    pub timings: Timings,
    /// The loop's clock at this cycle (s since start; simulated with the virtual clock).
    pub time_s: f64,
    /// The `loop_stale` bit the loop published with it: no frame measured for
    /// [`crate::modbus::snapshot::loop_stale_after_s`] on the loop's clock.
    pub loop_stale: bool,
}

/// Camera health as the loop tracks it.
#[derive(Debug, Clone, Copy, Default)]
struct CameraState {
    failures: u32,
    needs_reopen: bool,
}

/// The loop's state and buffers; everything here is allocated in [`Engine::new`].
pub struct Engine {
    cfg: DeviceConfig,
    source: Box<dyn FrameSource>,
    calibs: Calibrations,
    ws: Workspace,
    alarm: AlarmMachine,
    status: AlarmStatus,
    settings: watch::Receiver<Settings>,
    measure_cfg: MeasureConfig,
    snapshot: watch::Sender<RegisterSnapshot>,
    started: Instant,
    count: u32,
    heartbeat: u16,
    last: Option<Measurement>,
    last_at: Option<Instant>,
    camera: CameraState,
    interval_s: f64,
    camera_faults: u32,
    /// Simulated seconds since start, with the virtual clock.
    virtual_s: Option<f64>,
    /// Loop time of the last frame that was captured and measured (any quality).
    last_frame_s: Option<f64>,
}

/// `v` rounded to `digits` decimals, for log lines that stay numbers in JSON.
fn round(v: f64, digits: i32) -> f64 {
    let k = 10f64.powi(digits);
    (v * k).round() / k
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl Engine {
    /// An engine over `source`, publishing on `snapshot` and following `settings`.
    pub fn new(cfg: DeviceConfig, source: Box<dyn FrameSource>, calibs: Calibrations, snapshot: watch::Sender<RegisterSnapshot>, settings: watch::Receiver<Settings>) -> Result<Engine, DeviceError> {
        cfg.validate()?;
        let ds = calibs.downscale();
        let eye = calibs.max_input_size().map_or(cfg.eye_size, |(w, h)| (w * ds, h * ds));
        let work = calibs.max_input_size().unwrap_or((cfg.eye_size.0 / ds, cfg.eye_size.1 / ds));
        let rect = calibs.max_size().unwrap_or(work);
        let chain = super::Chain::new(cfg.pipeline.clone(), None).map_err(|e| DeviceError::Section { section: "pipeline", message: e.to_string() })?.with_lanes(super::Lanes::for_threads(cfg.opencv_threads));
        let ws = Workspace::new(eye, work, rect, ds, cfg.diagnostics_dir.as_deref(), chain)?;
        let now = Instant::now();
        let mut alarm = AlarmMachine::new(cfg.alarm.clone(), 0.0);
        alarm.set_health(true, !calibs.is_empty());
        let status = alarm.tick(0.0);
        let mut e = Engine {
            measure_cfg: cfg.measure.clone(),
            interval_s: cfg.interval_s,
            cfg,
            source,
            calibs,
            ws,
            alarm,
            status,
            settings,
            snapshot,
            started: now,
            count: 0,
            heartbeat: 0,
            last: None,
            last_at: None,
            camera: CameraState::default(),
            camera_faults: 0,
            virtual_s: None,
            last_frame_s: None,
        };
        if e.cfg.virtual_clock {
            e.virtual_s = Some(0.0);
        }
        let s = *e.settings.borrow_and_update();
        e.apply_settings(&s, false);
        e.publish();
        Ok(e)
    }

    fn apply_settings(&mut self, s: &Settings, interval_too: bool) {
        self.measure_cfg.bare_diameter_mm = f64::from(s.bare_diameter_mm);
        self.measure_cfg.ice_density_kg_m3 = f64::from(s.ice_density_kg_per_m3);
        if interval_too {
            self.interval_s = f64::from(s.measurement_interval_s);
        }
    }

    /// Takes new settings written over Modbus (thresholds, conductor, interval) into force.
    fn follow_settings(&mut self) {
        if self.settings.has_changed().unwrap_or(false) {
            let s = *self.settings.borrow_and_update();
            self.apply_settings(&s, true);
            tracing::info!(interval_s = self.interval_s, warning_mm = s.warning_threshold_mm, alarm_mm = s.alarm_threshold_mm, "settings changed");
        }
    }

    fn now_s(&self) -> f64 {
        self.virtual_s.unwrap_or_else(|| self.started.elapsed().as_secs_f64())
    }

    /// True when the loop runs on simulated time (see [`super::DeviceConfig::virtual_clock`]).
    pub fn is_virtual(&self) -> bool {
        self.virtual_s.is_some()
    }

    /// No frame measured for `loop_stale_after_s(interval)` on the loop's clock (a camera lost;
    /// the fault itself is the alarm's). Counted from the start before the first frame.
    fn frames_stale(&self) -> bool {
        self.now_s() - self.last_frame_s.unwrap_or(0.0) > crate::modbus::snapshot::loop_stale_after_s(self.interval_s)
    }

    fn publish(&mut self) {
        self.heartbeat = self.heartbeat.wrapping_add(1);
        let snap = RegisterSnapshot::build(&SnapshotSource {
            measurement: self.last.as_ref(),
            alarm: &self.status,
            measurement_count: self.count,
            heartbeat: self.heartbeat,
            measured_at: self.last_at,
            frames_stale: self.frames_stale(),
        });
        self.snapshot.send_replace(snap);
    }

    /// The time to wait after a cycle that started at `start`: the interval, or the back-off
    /// delay while the camera is failing.
    pub fn next_due(&self, start: Instant) -> Instant {
        let s = if self.camera.failures > 0 { self.cfg.backoff.delay_s(self.camera.failures) } else { self.interval_s };
        start + Duration::from_secs_f64(s)
    }

    /// The measurement interval in force (s).
    pub fn interval_s(&self) -> f64 {
        self.interval_s
    }

    /// Camera retry timing.
    pub fn backoff(&self) -> Backoff {
        self.cfg.backoff
    }

    /// Measurements made so far.
    pub fn count(&self) -> u32 {
        self.count
    }

    /// Cycles that ended in a camera fault.
    pub fn camera_faults(&self) -> u32 {
        self.camera_faults
    }

    /// The last measurement.
    pub fn last(&self) -> Option<&Measurement> {
        self.last.as_ref()
    }

    /// The alarm status published last.
    pub fn status(&self) -> &AlarmStatus {
        &self.status
    }

    /// The loop's buffers.
    pub fn workspace(&self) -> &Workspace {
        &self.ws
    }

    /// The rectified pair of the last measurement.
    pub fn rectified(&self) -> (&opencv::core::Mat, &opencv::core::Mat) {
        self.ws.chain.rectified()
    }

    /// Re-evaluates the alarm (staleness) and publishes a fresh heartbeat.
    pub fn tick(&mut self) {
        self.follow_settings();
        self.status = self.alarm.tick(self.now_s());
        self.publish();
    }

    /// Operator acknowledge (the `acknowledge_alarm` coil).
    pub fn acknowledge(&mut self) {
        self.status = self.alarm.acknowledge(self.now_s());
        tracing::info!("alarm acknowledged");
        self.publish();
    }

    fn camera_failed(&mut self, e: &CaptureError, t0: Instant, observer: &mut dyn FnMut(&Report)) -> Cycle {
        self.camera.failures = self.camera.failures.saturating_add(1);
        self.camera.needs_reopen |= matches!(e, CaptureError::Disconnected { .. } | CaptureError::Timeout { .. } | CaptureError::Unpaired { .. });
        self.camera_faults = self.camera_faults.saturating_add(1);
        let retry_s = self.cfg.backoff.delay_s(self.camera.failures);
        tracing::warn!(failures = self.camera.failures, retry_s, "camera fault: {e}");
        let m = Measurement::invalid(Reason::CameraFault);
        self.finish(m, false, Some(e), Timings { total_ms: ms(t0), ..Timings::default() }, observer);
        Cycle::CameraFault
    }

    /// Publishes `m` and reports it; `measured` says the workspace's details belong to it (the
    /// annotation draws them).
    fn finish(&mut self, m: Measurement, measured: bool, error: Option<&CaptureError>, mut timings: Timings, observer: &mut dyn FnMut(&Report)) {
        let now_s = self.now_s();
        if error.is_none() {
            self.last_frame_s = Some(now_s);
        }
        let th = self.settings.borrow().thresholds();
        self.status = self.alarm.observe(&m, &th, now_s);
        self.count = self.count.wrapping_add(1);
        self.last_at = Some(Instant::now());
        self.last = Some(m);
        self.publish();
        let name = self.source.pair_name().unwrap_or("");
        if let (true, Some(c), Some(m)) = (measured, self.ws.canvas.as_mut(), self.last.as_ref()) {
            if let Err(e) = c.draw(self.ws.chain.rectified().0, self.ws.chain.details(), m, name, self.count) {
                tracing::warn!("diagnostic image: {e}");
            }
        }
        let Some(m) = self.last.as_ref() else { return };
        timings.total_ms = timings.total_ms.max(0.0);
        if m.quality == Quality::Invalid {
            tracing::info!(n = self.count, pair = name, quality = "invalid", reason = ?m.reason, alarm = ?self.status.level, fault = ?self.status.fault, total_ms = round(timings.total_ms, 1), "no measurement");
        } else {
            tracing::info!(
                n = self.count, pair = name, diameter_mm = round(m.diameter_mm, 2), sigma_mm = round(m.diameter_sigma_mm, 2),
                thickness_mm = round(m.radial_thickness_mm, 2), load_kg_per_m = round(m.ice_load_kg_per_m, 3), distance_m = round(m.distance_m, 3),
                quality = ?m.quality, reason = ?m.reason, matches = m.matches_used, stations = m.stations_used, alarm = ?self.status.level,
                total_ms = round(timings.total_ms, 1), "measurement"
            );
        }
        observer(&Report { count: self.count, pair: self.source.pair_name(), measurement: m, alarm: &self.status, error, timings, time_s: now_s, loop_stale: self.frames_stale() });
    }

    /// One cycle: capture a pair, rectify, measure, update the alarm, publish. A failing camera
    /// is reopened (when it needs it) and reported as a fault; nothing here fails. With the
    /// virtual clock, simulated time then advances by one interval.
    pub fn measure_once(&mut self, observer: &mut dyn FnMut(&Report)) -> Cycle {
        let cycle = self.cycle(observer);
        if let (Some(t), false) = (self.virtual_s.as_mut(), cycle == Cycle::EndOfStream) {
            *t += self.interval_s;
        }
        cycle
    }

    fn cycle(&mut self, observer: &mut dyn FnMut(&Report)) -> Cycle {
        let t0 = Instant::now();
        self.follow_settings();
        if self.camera.needs_reopen {
            if let Err(e) = self.source.reopen() {
                return self.camera_failed(&e, t0, observer);
            }
            self.camera.needs_reopen = false;
            tracing::info!("camera reopened");
        }
        match self.source.next_into(&mut self.ws.pair) {
            Ok(()) => {}
            Err(CaptureError::EndOfStream) => return Cycle::EndOfStream,
            Err(e) => return self.camera_failed(&e, t0, observer),
        }
        let capture_ms = ms(t0);
        let Some(rect) = self.calibs.for_pair(self.source.calibration()) else {
            self.camera.failures = 0;
            let m = Measurement::invalid(Reason::CalibrationInvalid);
            self.finish(m, false, None, Timings { capture_ms, total_ms: ms(t0), ..Timings::default() }, observer);
            return Cycle::Measured;
        };
        let ds = self.calibs.downscale();
        let (rw, rh) = rect.input_size();
        let (ew, eh) = (rw * ds, rh * ds);
        let p = &self.ws.pair;
        for (w, h) in [(p.left.cols(), p.left.rows()), (p.right.cols(), p.right.rows())] {
            if w != ew as i32 || h != eh as i32 {
                let e = CaptureError::WrongSize { width: w, height: h, expected_width: ew as i32, expected_height: eh as i32 };
                return self.camera_failed(&e, t0, observer);
            }
        }
        if self.camera.failures > 0 {
            tracing::info!(after_failures = self.camera.failures, "camera back");
            self.camera.failures = 0;
        }
        let t1 = Instant::now();
        let ws = &mut self.ws;
        let (left, right) = if ds > 1 {
            let sz = Size::new(rw as i32, rh as i32);
            let reduced = opencv::imgproc::resize(&ws.pair.left, &mut ws.small_l, sz, 0.0, 0.0, opencv::imgproc::INTER_AREA)
                .and_then(|_| opencv::imgproc::resize(&ws.pair.right, &mut ws.small_r, sz, 0.0, 0.0, opencv::imgproc::INTER_AREA));
            if let Err(e) = reduced {
                tracing::warn!("downscale failed: {e}");
                let m = Measurement::invalid(Reason::CalibrationMismatch);
                self.finish(m, false, None, Timings { capture_ms, total_ms: ms(t0), ..Timings::default() }, observer);
                return Cycle::Measured;
            }
            (&ws.small_l, &ws.small_r)
        } else {
            (&ws.pair.left, &ws.pair.right)
        };
        let downscale_ms = ms(t1);
        // One remap per eye, then the key-point pipeline beside the measurement (the chain).
        let m = ws.chain.run(rect, left, right, &self.measure_cfg);
        let ct = *ws.chain.timings();
        let rectify_ms = downscale_ms + ct.rectify_ms + ct.pipeline.rectify_ms;
        let pipeline_ms = (ct.pipeline.total_ms - ct.pipeline.rectify_ms).max(0.0);
        let measure_ms = ct.measure_ms;
        self.finish(m, true, None, Timings { capture_ms, rectify_ms, pipeline_ms, measure_ms, total_ms: ms(t0) }, observer);
        Cycle::Measured
    }
}
