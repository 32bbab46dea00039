//! The device loop: capture → rectify → pipeline → measure → alarm → register snapshot on one dedicated
//! thread, over a workspace allocated once from the board, with the Modbus server on tokio tasks.
//!
//! [`Engine`] is one measurement cycle, synchronous and testable on its own; [`Device`] runs it on
//! its thread, serves Modbus, forwards the command coils, pings the systemd watchdog and shuts
//! down cleanly. `icesight run` drives a camera, `icesight simulate` stored pairs: same code.

pub mod annotate;
mod chain;
mod engine;
mod lanes;
mod runner;
pub mod source;
pub mod system;
mod workspace;

pub use chain::{Chain, ChainTimings};
pub use engine::{Cycle, Engine, Report, Timings};
pub use lanes::Lanes;
pub use runner::{Device, RunSummary};
pub use workspace::{scale_calibration, Calibrations, Workspace, MAX_CALIBRATIONS};

use crate::alarm::AlarmConfig;
use crate::board::{Board, BoardError};
use crate::measure::MeasureConfig;
use crate::modbus::ModbusConfig;
use std::path::PathBuf;

/// What stops the device from starting or shutting down cleanly (a running loop never fails:
/// problems become fault bits and reason codes).
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// The board file is unusable.
    #[error(transparent)]
    Board(#[from] BoardError),
    /// A board section does not fit its typed configuration.
    #[error("board section [{section}]: {message}")]
    Section {
        /// The section (`alarm`, `modbus`).
        section: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A value given on the command line or by a test is unusable.
    #[error("{field}: {message}")]
    Invalid {
        /// The option.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The frame source could not be set up (no stored pairs, bad folder).
    #[error("capture: {0}")]
    Capture(#[from] crate::capture::CaptureError),
    /// The Modbus server could not start.
    #[error(transparent)]
    Modbus(#[from] crate::modbus::ModbusError),
    /// A file or folder could not be created or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The settings could not be saved at shutdown.
    #[error("saving settings: {0}")]
    Settings(#[from] crate::settings::SettingsError),
    /// The tokio runtime or the loop thread failed.
    #[error("runtime: {0}")]
    Runtime(String),
    /// OpenCV failed while building the workspace.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
    /// An image could not be encoded (the diagnostics PNG).
    #[error(transparent)]
    Image(#[from] crate::image::ImageError),
}

/// Retry timing after a camera failure: `first_s`, doubling per failure, at most `max_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    /// Delay before the first retry (s).
    pub first_s: f64,
    /// Longest delay between retries (s).
    pub max_s: f64,
}

impl Backoff {
    /// The delay (s) before retry number `failures` (1 = first failure).
    pub fn delay_s(&self, failures: u32) -> f64 {
        let exp = failures.saturating_sub(1).min(30);
        (self.first_s * f64::from(1u32 << exp)).min(self.max_s).max(0.0)
    }
}

/// Everything the loop needs from a board, typed (plus what the command line overrides).
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceConfig {
    /// Board name, for logs.
    pub name: String,
    /// Time between measurements (s).
    pub interval_s: f64,
    /// Let a settings file written by SCADA override `interval_s` at start (false when the
    /// command line set the interval).
    pub interval_from_settings: bool,
    /// Size of one eye as delivered (px), used when a calibration does not state its size.
    pub eye_size: (u32, u32),
    /// Integer reduction of each eye before rectification (1 = full size).
    pub downscale: u32,
    /// The board's `[frame]`: rectification maps cover only its crop window.
    pub frame: crate::board::FrameConfig,
    /// Measurement settings (bare diameter and density are replaced by the live settings).
    pub measure: MeasureConfig,
    /// The key-point pipeline run before the measurement (the board's `[pipeline]`); its kept
    /// matches join the measurement's surface points. `None`: the measurement alone.
    pub pipeline: Option<crate::pipeline::PipelineConfig>,
    /// Alarm section.
    pub alarm: AlarmConfig,
    /// Modbus section.
    pub modbus: ModbusConfig,
    /// Board calibration (used for every pair that does not carry its own).
    pub calibration: PathBuf,
    /// Settings file; `None` keeps the settings in memory.
    pub settings_path: Option<PathBuf>,
    /// Where the annotated PNG of the latest measurement is kept; `None` disables it.
    pub diagnostics_dir: Option<PathBuf>,
    /// Camera retry timing.
    pub backoff: Backoff,
    /// Alarm tick and snapshot heartbeat period (s) between measurements.
    pub tick_s: f64,
    /// `cv::setNumThreads` value.
    pub opencv_threads: i32,
    /// Simulated time: each cycle is one `interval_s` after the previous one, and the loop runs
    /// the next cycle at once (as fast as the CPU allows). Host simulation of events only.
    pub virtual_clock: bool,
}

/// Camera retry: first after 1 s, doubling up to 60 s (a USB camera re-enumerates in a few
/// seconds; retrying faster only fills the log).
pub const DEFAULT_BACKOFF: Backoff = Backoff { first_s: 1.0, max_s: 60.0 };

fn section<T: serde::de::DeserializeOwned>(name: &'static str, t: &toml::Table) -> Result<T, DeviceError> {
    toml::Value::Table(t.clone()).try_into().map_err(|e: toml::de::Error| DeviceError::Section { section: name, message: e.message().trim().to_string() })
}

impl DeviceConfig {
    /// The loop's configuration from a validated board.
    pub fn from_board(board: &Board) -> Result<DeviceConfig, DeviceError> {
        let alarm: AlarmConfig = section("alarm", &board.alarm)?;
        alarm.validate().map_err(|e| DeviceError::Section { section: "alarm", message: e.to_string() })?;
        let modbus: ModbusConfig = section("modbus", &board.modbus)?;
        modbus.validate().map_err(|e| DeviceError::Section { section: "modbus", message: e.to_string() })?;
        let pipeline: crate::pipeline::PipelineConfig = section("pipeline", &board.pipeline)?;
        pipeline.validate().map_err(|e| DeviceError::Section { section: "pipeline", message: e.to_string() })?;
        let bm = &board.measure;
        let measure = MeasureConfig {
            bare_diameter_mm: bm.bare_diameter_mm,
            ice_density_kg_m3: bm.ice_density_kg_m3,
            min_distance_m: bm.min_distance_m,
            max_distance_m: bm.max_distance_m,
            axis_angle_deg: bm.axis_angle_deg,
            axis_tolerance_deg: bm.axis_tolerance_deg,
            ..MeasureConfig::default()
        };
        Ok(DeviceConfig {
            name: board.board.name.clone(),
            interval_s: board.measure.interval_s,
            interval_from_settings: true,
            eye_size: board.camera.eye_size(),
            downscale: board.frame.downscale.max(1),
            frame: board.frame.clone(),
            measure,
            pipeline: Some(pipeline),
            alarm,
            modbus,
            calibration: board.paths.calibration.clone(),
            settings_path: Some(board.paths.settings.clone()),
            diagnostics_dir: Some(board.paths.diagnostics_dir.clone()),
            backoff: DEFAULT_BACKOFF,
            tick_s: 1.0,
            opencv_threads: board.opencv_threads()?,
            virtual_clock: false,
        })
    }

    /// Settings defaults for this board: thresholds from `[alarm]`, unit id from `[modbus.rtu]`,
    /// conductor, density and interval from `[measure]`.
    pub fn default_settings(&self) -> crate::settings::Settings {
        crate::settings::Settings {
            bare_diameter_mm: self.measure.bare_diameter_mm as f32,
            ice_density_kg_per_m3: self.measure.ice_density_kg_m3.clamp(100.0, 1000.0) as f32,
            measurement_interval_s: self.interval_s.round().clamp(1.0, 3600.0) as u16,
            ..self.modbus.default_settings(&self.alarm)
        }
    }

    /// Checks the values a command line or test may set.
    pub fn validate(&self) -> Result<(), DeviceError> {
        let bad = |field, message: String| Err(DeviceError::Invalid { field, message });
        if !(self.interval_s.is_finite() && (0.05..=86_400.0).contains(&self.interval_s)) {
            return bad("interval_s", format!("{} s is outside 0.05..=86400", self.interval_s));
        }
        if !(self.tick_s.is_finite() && (0.05..=60.0).contains(&self.tick_s)) {
            return bad("tick_s", format!("{} s is outside 0.05..=60", self.tick_s));
        }
        if !(self.backoff.first_s > 0.0 && self.backoff.max_s >= self.backoff.first_s && self.backoff.max_s.is_finite()) {
            return bad("backoff", format!("{:?} needs 0 < first_s <= max_s", self.backoff));
        }
        if !(1..=8).contains(&self.downscale) {
            return bad("downscale", format!("{} is outside 1..=8", self.downscale));
        }
        Ok(())
    }
}
