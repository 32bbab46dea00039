//! `icesight run`: the device loop on a board's camera, until SIGINT/SIGTERM; and the set-up it
//! shares with `simulate` (board → config, source, calibrations).

use super::CliError;
use crate::board::Board;
use crate::device::{source, Calibrations, Device, DeviceConfig, Report};
use std::path::{Path, PathBuf};

/// Arguments of `icesight run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The board file (e.g. /etc/icesight/board.toml).
    #[arg(long)]
    pub board: PathBuf,
    /// Override `measure.interval_s` (s).
    #[arg(long)]
    pub interval: Option<f64>,
}

/// What `simulate` and `run` may change on top of the board.
#[derive(Debug, Default)]
pub struct Overrides<'a> {
    /// Folder of stored pairs instead of the board's camera.
    pub frames: Option<&'a Path>,
    /// One calibration for every pair.
    pub calib: Option<&'a Path>,
    /// Measurement interval (s).
    pub interval_s: Option<f64>,
    /// Modbus TCP address.
    pub modbus: Option<std::net::SocketAddr>,
    /// Replay once and stop.
    pub once: bool,
    /// Simulated time, one interval per frame, as fast as the CPU allows.
    pub virtual_clock: bool,
}

/// Loads the board and starts the device with `observer` on every cycle.
pub fn start(board: &Board, o: &Overrides<'_>, observer: Box<dyn FnMut(&Report) + Send>) -> Result<Device, CliError> {
    let input = |e: String| CliError::Input(e);
    let mut cfg = DeviceConfig::from_board(board).map_err(|e| input(format!("{}: {e}", board.path().display())))?;
    if let Some(s) = o.interval_s {
        cfg.interval_s = s;
        cfg.interval_from_settings = false;
    }
    if let Some(a) = o.modbus {
        cfg.modbus.tcp.enabled = true;
        cfg.modbus.tcp.bind_addr = a.ip();
        cfg.modbus.tcp.port = a.port();
    }
    if let Some(c) = o.calib {
        cfg.calibration = c.to_path_buf();
    }
    cfg.virtual_clock = o.virtual_clock;
    if o.virtual_clock {
        // A simulated event neither persists settings nor keeps a diagnostics picture.
        cfg.settings_path = None;
        cfg.diagnostics_dir = None;
    }
    cfg.validate().map_err(|e| input(e.to_string()))?;
    let opened = source::open(&board.camera, o.frames, o.once).map_err(|e| input(e.to_string()))?;
    let calibs = Calibrations::load_cropped(&cfg.calibration, &opened.pair_calibrations, o.calib.is_some(), cfg.eye_size, cfg.downscale, Some(&cfg.frame));
    tracing::info!(board = %cfg.name, source = %opened.source.describe(), calibrations = calibs.len(), interval_s = cfg.interval_s, "device starting");
    Device::start(cfg, opened.source, calibs, o.once, observer).map_err(|e| match e {
        crate::device::DeviceError::Modbus(m) => CliError::Internal(format!("{m} (another icesight running? choose another address with --modbus)")),
        other => CliError::Internal(other.to_string()),
    })
}

/// Runs the device until a signal, then shuts down cleanly.
pub fn run(args: &RunArgs) -> Result<(), CliError> {
    let board = Board::load(&args.board).map_err(|e| CliError::Input(e.to_string()))?;
    let o = Overrides { interval_s: args.interval, ..Overrides::default() };
    let mut device = start(&board, &o, Box::new(|_| {}))?;
    device.wait().map_err(|e| CliError::Internal(e.to_string()))?;
    let s = device.shutdown().map_err(|e| CliError::Internal(e.to_string()))?;
    tracing::info!(measurements = s.measurements, camera_faults = s.camera_faults, peak_rss_mb = s.peak_rss_bytes.map(|b| b as f64 / 1e6), "stopped");
    Ok(())
}
