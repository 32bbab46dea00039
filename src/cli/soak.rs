//! `icesight soak`: thousands of back-to-back measurements on replayed pairs through the device
//! engine, reporting time per measurement and resident-memory growth (issue 6's soak figure).

use super::CliError;
use crate::board::Board;
use crate::device::{source, system, Calibrations, DeviceConfig, Engine};
use crate::measure::Quality;
use crate::modbus::RegisterSnapshot;
use crate::settings::SettingsStore;
use crate::synth::{self, Preset, SceneConfig};
use std::path::PathBuf;
use std::time::Instant;

/// Measurement after which the soak's memory baseline is taken (warm-up: first allocations of
/// OpenCV, the allocator's arenas).
pub const BASELINE_AT: u32 = 100;

/// Arguments of `icesight soak`.
#[derive(Debug, clap::Args)]
pub struct SoakArgs {
    /// Measurements to make.
    #[arg(long, default_value_t = 2000)]
    pub measurements: u32,
    /// Folder of stored pairs [default: two small lab scenes rendered into a temporary folder].
    #[arg(long)]
    pub frames: Option<PathBuf>,
    /// Size factor of the rendered scenes against the 1280×960 lab preset.
    #[arg(long, default_value_t = 0.25)]
    pub scale: f64,
    /// Fail (exit 1) when resident memory grows by more than this between measurement 100 and the last (kB).
    #[arg(long, default_value_t = 1024)]
    pub max_growth_kb: u64,
    /// Keep the annotated PNG (written every measurement, as on the device).
    #[arg(long)]
    pub annotate: bool,
}

fn render(dir: &std::path::Path, scale: f64) -> Result<(), CliError> {
    let internal = |e: String| CliError::Internal(e);
    for (name, seed, raw) in [("a-clean", 1u64, false), ("b-raw", 2, true)] {
        let mut c = SceneConfig::preset(Preset::Lab, seed);
        c.width = ((f64::from(c.width) * scale).round() as u32).max(64) & !1;
        c.height = ((f64::from(c.height) * scale).round() as u32).max(48) & !1;
        c.focal_px *= scale;
        c.raw = raw;
        let scene = synth::render(&c).map_err(|e| internal(e.to_string()))?;
        scene.write(&dir.join(name)).map_err(|e| internal(e.to_string()))?;
    }
    Ok(())
}

/// Runs the soak and prints its figures.
pub fn run(args: &SoakArgs) -> Result<(), CliError> {
    let internal = |e: String| CliError::Internal(e);
    if args.measurements <= BASELINE_AT {
        return Err(CliError::Input(format!("--measurements must be above {BASELINE_AT}")));
    }
    let tmp = std::env::temp_dir().join(format!("icesight-soak-{}", std::process::id()));
    let frames = match &args.frames {
        Some(f) => f.clone(),
        None => {
            if !(0.1..=1.0).contains(&args.scale) {
                return Err(CliError::Input(format!("--scale {} is outside 0.1..=1", args.scale)));
            }
            std::fs::create_dir_all(&tmp).map_err(|e| internal(format!("{}: {e}", tmp.display())))?;
            render(&tmp, args.scale)?;
            tmp.clone()
        }
    };
    let board = Board::embedded_default().map_err(|e| internal(e.to_string()))?;
    let mut cfg = DeviceConfig::from_board(&board).map_err(|e| internal(e.to_string()))?;
    cfg.settings_path = None;
    cfg.diagnostics_dir = args.annotate.then(|| tmp.join("diagnostics"));
    opencv::core::set_num_threads(cfg.opencv_threads).map_err(|e| internal(e.to_string()))?;
    let opened = source::stored(&frames, false).map_err(|e| CliError::Input(e.to_string()))?;
    let default = opened.pair_calibrations.first().cloned().unwrap_or_else(|| cfg.calibration.clone());
    let calibs = Calibrations::load_cropped(&default, &opened.pair_calibrations, false, cfg.eye_size, cfg.downscale, Some(&cfg.frame));
    let store = SettingsStore::in_memory(cfg.default_settings());
    let (tx, _rx) = tokio::sync::watch::channel(RegisterSnapshot::empty());
    let mut engine = Engine::new(cfg, opened.source, calibs, tx, store.subscribe()).map_err(|e| internal(e.to_string()))?;
    let (mut valid, mut rss_base, mut t_base) = (0u32, None, Instant::now());
    let t0 = Instant::now();
    for i in 1..=args.measurements {
        engine.measure_once(&mut |r| valid += u32::from(r.measurement.quality != Quality::Invalid));
        if i == BASELINE_AT {
            rss_base = system::rss_bytes();
            t_base = Instant::now();
        }
        if i % 500 == 0 {
            println!("soak: {i} measurements, resident {:.1} MB", system::rss_bytes().unwrap_or(0) as f64 / 1e6);
        }
    }
    let rss_end = system::rss_bytes();
    let steady = f64::from(args.measurements - BASELINE_AT);
    let ms_each = t_base.elapsed().as_secs_f64() * 1e3 / steady;
    let (base, end) = (rss_base.unwrap_or(0), rss_end.unwrap_or(0));
    let growth_kb = (end as i64 - base as i64) / 1024;
    println!(
        "soak: {} measurements ({} valid) in {:.1} s, {ms_each:.1} ms each; resident memory at #{BASELINE_AT} {:.1} MB, at #{} {:.1} MB, growth {growth_kb} kB; peak {:.1} MB",
        args.measurements,
        valid,
        t0.elapsed().as_secs_f64(),
        base as f64 / 1e6,
        args.measurements,
        end as f64 / 1e6,
        system::peak_rss_bytes().unwrap_or(0) as f64 / 1e6
    );
    if args.frames.is_none() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    if rss_base.is_none() || rss_end.is_none() {
        return Err(internal("resident memory not readable (/proc/self/status)".into()));
    }
    if growth_kb > args.max_growth_kb as i64 {
        return Err(internal(format!("resident memory grew by {growth_kb} kB, more than {} kB", args.max_growth_kb)));
    }
    if valid == 0 {
        return Err(internal("no valid measurement: the soak did not exercise the measurement".into()));
    }
    Ok(())
}
