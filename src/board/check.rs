//! `Board::check`: the board and its calibration validated together, and the summary printed.

use super::*;
use std::fmt;

/// What [`Board::check`] found: the summary to print and the warnings (not errors).
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// Lines of `label  value`, one per aspect of the board.
    pub summary: String,
    /// Things that work but deserve attention.
    pub warnings: Vec<String>,
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.summary)?;
        for w in &self.warnings {
            writeln!(f, "warning    {w}")?;
        }
        Ok(())
    }
}

impl Board {
    /// Validates the board and its calibration (image size per eye, baseline orientation) and
    /// says what the application would run with.
    pub fn check(&self) -> Result<CheckReport, BoardError> {
        self.validate()?;
        let path = self.path().to_path_buf();
        let cal_path = self.paths.calibration.clone();
        let calib = StereoCalib::load(&cal_path)
            .and_then(|c| c.validate().map(|()| c))
            .map_err(|source| BoardError::Calibration { path: path.clone(), calibration: cal_path.clone(), source })?;
        let (ew, eh) = self.camera.eye_size();
        let mut warnings = Vec::new();
        if calib.width == 0 {
            warnings.push(format!("calibration {} does not state its image size; assuming {ew}x{eh} px", cal_path.display()));
        } else if (calib.width, calib.height) != (ew, eh) {
            return Err(BoardError::CalibrationSize { path, calibration: cal_path, calib_width: calib.width, calib_height: calib.height, eye_width: ew, eye_height: eh });
        }
        let calib_baseline = if calib.is_vertical() { Baseline::Vertical } else { Baseline::Horizontal };
        if calib_baseline != self.measure.baseline {
            return Err(BoardError::BaselineMismatch { path, calibration: cal_path, board: self.measure.baseline, calib: calib_baseline });
        }
        let threads = self.opencv_threads()?;
        let c = &self.camera;
        for dev in &c.devices {
            if !dev.exists() {
                warnings.push(format!("{} does not exist (yet)", dev.display()));
            }
        }
        if let Some(parent) = self.paths.settings.parent().filter(|p| !p.as_os_str().is_empty()) {
            if !parent.is_dir() {
                warnings.push(format!("settings folder {} does not exist", parent.display()));
            }
        }
        let needed = self.image_buffer_bytes();
        let budget = u64::from(self.board.memory_budget_mb) * 1_000_000;
        if needed * 2 > budget {
            warnings.push(format!("image buffers alone take {} MB, over half the {} MB budget", needed / 1_000_000, self.board.memory_budget_mb));
        }
        let b = &self.board;
        let files: Vec<String> = self.files.iter().map(|p| p.display().to_string()).collect();
        let devices: Vec<String> = c.devices.iter().map(|p| p.display().to_string()).collect();
        let (ww, wh) = (ew / self.frame.downscale, eh / self.frame.downscale);
        let m = &self.measure;
        let mut s = String::new();
        // Writing into a String cannot fail.
        let _ = writeln!(s, "board      {} ({}): {}", b.name, b.target, b.description);
        let _ = writeln!(s, "files      {}", files.join(" <- "));
        let _ = writeln!(
            s,
            "camera     {:?} {} {:?} {}x{} px @ {} frames/s -> eyes {ew}x{eh} px, pairing {} ms, timeout {} ms, exposure {}, gain {}",
            c.layout,
            devices.join(" + "),
            c.pixel_format,
            c.width,
            c.height,
            c.fps,
            c.pairing_tolerance_ms,
            c.timeout_ms,
            c.exposure_us.map_or("auto".to_string(), |e| format!("{e} µs")),
            c.gain.map_or("auto".to_string(), |g| g.to_string()),
        );
        let (cx, cy, cw, ch) = self.frame.crop_window(ww, wh);
        let _ = writeln!(s, "frame      downscale {} -> {ww}x{wh} px, crop {cw}x{ch} px at ({cx}, {cy}) (rectification maps for the crop only)", self.frame.downscale);
        let _ = writeln!(
            s,
            "calib      {}: {} px, baseline {:.4} m {:?}, fx {:.1} px",
            cal_path.display(),
            if calib.width == 0 { "size unstated".to_string() } else { format!("{}x{}", calib.width, calib.height) },
            calib.baseline_m(),
            calib_baseline,
            calib.left.fx,
        );
        let _ = writeln!(s, "measure    every {} s, bare conductor {} mm, ice {} kg/m³", m.interval_s, m.bare_diameter_mm, m.ice_density_kg_m3);
        let _ = writeln!(s, "alarm      {}", inline(&self.alarm));
        let _ = writeln!(s, "modbus     {}", inline(&self.modbus));
        let _ = writeln!(s, "pipeline   {}", stages(&self.pipeline));
        let _ = writeln!(s, "paths      settings {}, diagnostics {}", self.paths.settings.display(), self.paths.diagnostics_dir.display());
        let _ = writeln!(s, "memory     image buffers ~{} MB of {} MB budget", needed.div_ceil(1_000_000), b.memory_budget_mb);
        let _ = writeln!(s, "opencv     threads {threads}{}", if std::env::var_os(OPENCV_THREADS_ENV).is_some() { format!(" (from {OPENCV_THREADS_ENV})") } else { String::new() });
        Ok(CheckReport { summary: s, warnings })
    }
}

/// A raw section on one line: `a = 1, b.c = "x"`.
fn inline(t: &toml::Table) -> String {
    fn walk(prefix: &str, t: &toml::Table, out: &mut Vec<String>) {
        for (k, v) in t {
            let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            match v {
                toml::Value::Table(sub) => walk(&key, sub, out),
                other => out.push(format!("{key} = {other}")),
            }
        }
    }
    let mut out = Vec::new();
    walk("", t, &mut out);
    if out.is_empty() {
        "(defaults)".to_string()
    } else {
        out.join(", ")
    }
}

/// The stages of a raw `[pipeline]` section with their `enabled` flags: `crop on, enhance off`.
fn stages(t: &toml::Table) -> String {
    let mut out: Vec<String> = Vec::new();
    for (k, v) in t {
        match v {
            toml::Value::Table(sub) => match sub.get("enabled").and_then(toml::Value::as_bool) {
                Some(on) => out.push(format!("{k} {}", if on { "on" } else { "off" })),
                None => out.push(k.clone()),
            },
            other => out.push(format!("{k} = {other}")),
        }
    }
    if out.is_empty() {
        "(defaults)".to_string()
    } else {
        out.join(", ")
    }
}

