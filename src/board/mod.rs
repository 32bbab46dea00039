//! The board file: one TOML file per box, typed, unknown keys rejected, `inherit` from a base.
//!
//! A board file may start with `inherit = "base.toml"` (a path relative to the file itself). The
//! inherited file is loaded first and the board's own tables are merged into it recursively (a
//! table merges key by key, any other value, arrays included, replaces); only then is the result
//! deserialized, so every key of the merged document must be known. Relative paths *inside* a
//! board file (`[paths]`, `[camera] devices`, e.g. replay folders) are relative to the folder of
//! the file that holds them, whatever the working directory; the built-in simulation board's
//! are relative to `boards/` under the working directory (the repository root when simulating).
#![forbid(unsafe_code)]

use crate::calib::{CalibError, StereoCalib};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Component, Path, PathBuf};

/// Longest `inherit` chain accepted, the board file itself included.
pub const MAX_INHERIT_DEPTH: usize = 8;

/// Environment variable that overrides `[board] opencv_threads` (e.g. `0` under qemu-user, where
/// OpenCV's parallel backend hangs on its first parallel call).
pub const OPENCV_THREADS_ENV: &str = "ICESIGHT_OPENCV_THREADS";

/// Text of `boards/sim.toml`, built in for [`Board::embedded_default`].
const SIM_TOML: &str = include_str!("../../boards/sim.toml");
/// Text of `boards/base.toml`, which `sim.toml` inherits.
const BASE_TOML: &str = include_str!("../../boards/base.toml");

/// What can go wrong loading or checking a board file. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum BoardError {
    /// The board file, or a file it inherits, could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not valid TOML (a truncated file ends up here).
    #[error("{}: not valid TOML: {message}", path.display())]
    Syntax {
        /// The file.
        path: PathBuf,
        /// The parser's message, with line and column.
        message: String,
    },
    /// `inherit` is not a string.
    #[error("{}: `inherit` must be a string holding a path relative to this file", path.display())]
    InheritNotString {
        /// The file.
        path: PathBuf,
    },
    /// A file inherits, directly or not, from itself.
    #[error("{}: inherit cycle: {chain}", path.display())]
    InheritCycle {
        /// The file whose `inherit` closes the cycle.
        path: PathBuf,
        /// The chain, `a.toml -> b.toml -> a.toml`.
        chain: String,
    },
    /// The inherit chain is longer than [`MAX_INHERIT_DEPTH`].
    #[error("{}: inherit chain longer than {limit} files", path.display())]
    InheritDepth {
        /// The file whose `inherit` goes one level too deep.
        path: PathBuf,
        /// [`MAX_INHERIT_DEPTH`].
        limit: usize,
    },
    /// A key the board schema does not know (a typo, or a key of another version).
    #[error("{}: unknown key `{key}`", path.display())]
    UnknownKey {
        /// The file (of the inherit chain) where the key is written.
        path: PathBuf,
        /// The key, dotted from the top: `camera.exposure`.
        key: String,
    },
    /// A value has the wrong type, a required key is missing or a name is not one of the allowed.
    #[error("{}: {message}", path.display())]
    Schema {
        /// The board file (the key may come from a file it inherits).
        path: PathBuf,
        /// The deserializer's message, naming the key or the allowed values.
        message: String,
    },
    /// A value is out of range or contradicts another one.
    #[error("{}: {field}: {message}", path.display())]
    Invalid {
        /// The board file.
        path: PathBuf,
        /// The key, dotted: `camera.devices`.
        field: &'static str,
        /// What is wrong, with the numbers.
        message: String,
    },
    /// The calibration named by `paths.calibration` could not be read or is not usable.
    #[error("{}: calibration {}: {source}", path.display(), calibration.display())]
    Calibration {
        /// The board file.
        path: PathBuf,
        /// The calibration file or folder.
        calibration: PathBuf,
        /// Why it failed.
        source: CalibError,
    },
    /// The calibration is for another image size than the one each eye delivers.
    #[error("{}: calibration {} is for {calib_width}x{calib_height} px, the camera gives {eye_width}x{eye_height} px per eye", path.display(), calibration.display())]
    CalibrationSize {
        /// The board file.
        path: PathBuf,
        /// The calibration file or folder.
        calibration: PathBuf,
        /// Width in the calibration (px).
        calib_width: u32,
        /// Height in the calibration (px).
        calib_height: u32,
        /// Width of one eye (px).
        eye_width: u32,
        /// Height of one eye (px).
        eye_height: u32,
    },
    /// The calibration's baseline does not have the orientation the board declares.
    #[error("{}: measure.baseline is {board:?} but calibration {} has a {calib:?} baseline", path.display(), calibration.display())]
    BaselineMismatch {
        /// The board file.
        path: PathBuf,
        /// The calibration file or folder.
        calibration: PathBuf,
        /// What the board says.
        board: Baseline,
        /// What the calibration's T says.
        calib: Baseline,
    },
    /// The image buffers alone would not fit in the board's memory budget.
    #[error("{}: image buffers need about {needed_mb} MB, more than board.memory_budget_mb = {budget_mb}", path.display())]
    MemoryBudget {
        /// The board file.
        path: PathBuf,
        /// Estimated need (MB).
        needed_mb: u64,
        /// The budget (MB).
        budget_mb: u32,
    },
    /// [`OPENCV_THREADS_ENV`] is set but is not an integer in -1..=64.
    #[error("{}={value:?}: expected an integer in -1..=64", OPENCV_THREADS_ENV)]
    OpencvThreadsEnv {
        /// The variable's value.
        value: String,
    },
}

/// A board file, merged with what it inherits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Board {
    /// The box itself.
    pub board: BoardInfo,
    /// The cameras.
    pub camera: CameraConfig,
    /// The fixed working size of the pipeline.
    pub frame: FrameConfig,
    /// Files and folders.
    pub paths: PathsConfig,
    /// What is measured and how often.
    pub measure: MeasureConfig,
    /// Alarm thresholds and timing. Raw until `icesight::alarm::AlarmConfig` is wired in here.
    #[serde(default)]
    pub alarm: toml::Table,
    /// Modbus TCP and RTU. Raw until `icesight::modbus::ModbusConfig` is wired in here.
    #[serde(default)]
    pub modbus: toml::Table,
    /// Pipeline method and parameters. Raw until `icesight::pipeline::PipelineConfig` is wired in.
    #[serde(default)]
    pub pipeline: toml::Table,
    /// The files this board was read from, the board file first, then what it inherits.
    #[serde(skip)]
    pub files: Vec<PathBuf>,
}

/// `[board]`: the box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoardInfo {
    /// Short name, used in logs and diagnostics (`rpi4-usb-sbs`).
    pub name: String,
    /// Rust target triple the box runs (`aarch64-unknown-linux-gnu`).
    pub target: String,
    /// One line for humans.
    #[serde(default)]
    pub description: String,
    /// RAM the application may use (MB); the image buffers are sized to fit in it.
    pub memory_budget_mb: u32,
    /// Passed to `cv::setNumThreads` (threads): -1 = OpenCV's default (all cores), 0 = no
    /// parallel backend, N = N threads. Overridden by [`OPENCV_THREADS_ENV`]. A cap of 2 or more
    /// (or -1 on a machine with 2 cores or more) also gives the measurement chain its second lane
    /// ([`crate::device::Lanes`]): the measurement's trace beside the key-point pipeline.
    pub opencv_threads: i32,
}

/// How the two eyes reach the box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// One device delivering both eyes side by side (left half = left eye).
    SideBySide,
    /// Two devices, left then right, paired by timestamp.
    TwoDevices,
    /// Stored pairs replayed from a folder (host simulation).
    Replay,
}

/// The pixel format requested from V4L2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PixelFormat {
    /// Motion JPEG, decoded on the box.
    Mjpeg,
    /// YUYV 4:2:2, 2 bytes per pixel, wrapped without a copy.
    Yuyv,
}

/// `[camera]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// How the eyes arrive.
    pub layout: Layout,
    /// Device paths: one for `side_by_side` (`/dev/video0`), left and right for `two_devices`,
    /// the folder of pairs for `replay`.
    pub devices: Vec<PathBuf>,
    /// Pixel format requested from the device (ignored by `replay`).
    pub pixel_format: PixelFormat,
    /// Width of one device frame (px); for `side_by_side` both eyes together.
    pub width: u32,
    /// Height of one device frame (px).
    pub height: u32,
    /// Frame rate requested (frames/s).
    pub fps: u32,
    /// Largest left/right timestamp difference accepted as one pair (ms); `two_devices` only.
    #[serde(default)]
    pub pairing_tolerance_ms: u32,
    /// Fixed exposure (µs); absent = the camera's auto exposure.
    #[serde(default)]
    pub exposure_us: Option<u32>,
    /// Fixed analogue gain (the driver's units); absent = automatic.
    #[serde(default)]
    pub gain: Option<i32>,
    /// A frame not delivered within this is a camera fault (ms).
    pub timeout_ms: u32,
}

impl CameraConfig {
    /// Size of one eye (px): half the frame's width for `side_by_side`, the frame otherwise.
    pub fn eye_size(&self) -> (u32, u32) {
        match self.layout {
            Layout::SideBySide => (self.width / 2, self.height),
            Layout::TwoDevices | Layout::Replay => (self.width, self.height),
        }
    }
}

/// `[frame]`: the fixed working size that sizes every buffer of the pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameConfig {
    /// Integer factor each rectified eye is reduced by (1 = full resolution).
    pub downscale: u32,
    /// Width of the crop around the conductor, after downscaling (px).
    pub crop_width: u32,
    /// Height of the crop around the conductor, after downscaling (px).
    pub crop_height: u32,
    /// Left edge of the crop in the rectified, downscaled eye (px); centred when left out. The
    /// maps cover only the crop: set it where the conductor crosses the view (the diagnostic
    /// image shows the crop).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crop_x: Option<u32>,
    /// Top edge of the crop (px); centred when left out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crop_y: Option<u32>,
}

impl FrameConfig {
    /// The crop window `(x, y, width, height)` in a working eye of `ww`×`wh` px.
    pub fn crop_window(&self, ww: u32, wh: u32) -> (u32, u32, u32, u32) {
        let (cw, ch) = (self.crop_width.min(ww), self.crop_height.min(wh));
        (self.crop_x.unwrap_or((ww - cw) / 2), self.crop_y.unwrap_or((wh - ch) / 2), cw, ch)
    }
}

/// `[paths]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathsConfig {
    /// Stereo calibration: a FileStorage YAML file, its folder, or the compact `.bin`.
    pub calibration: PathBuf,
    /// The operator settings SCADA writes (postcard + CRC), created when absent.
    pub settings: PathBuf,
    /// Folder for diagnostic images and logs, created when absent.
    pub diagnostics_dir: PathBuf,
}

/// Orientation of the stereo baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Baseline {
    /// Cameras side by side (|Tx| > |Ty|): suits a conductor that is not horizontal in the image.
    Horizontal,
    /// One camera above the other: epipolar lines cross a horizontal conductor.
    Vertical,
}

/// `[measure]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasureConfig {
    /// Time between measurements (s).
    pub interval_s: f64,
    /// Diameter of the bare conductor (mm), e.g. 28.14 mm for ACSR 795 kcmil 26/7 "Drake";
    /// radial ice is t = (D − d) / 2.
    pub bare_diameter_mm: f64,
    /// Density of the accreted ice (kg/m³): 900 for glaze (ASCE 7 minimum), lower for rime.
    pub ice_density_kg_m3: f64,
    /// Orientation of the stereo baseline; checked against the calibration.
    pub baseline: Baseline,
    /// Nearest distance (m) at which this installation can see its conductor: a measured range
    /// outside `min_distance_m..=max_distance_m` is invalid (`disparity_out_of_range`), and the
    /// range searches look only inside it.
    #[serde(default = "default_min_distance_m")]
    pub min_distance_m: f64,
    /// Farthest distance (m) of the conductor.
    #[serde(default = "default_max_distance_m")]
    pub max_distance_m: f64,
    /// Direction of the conductor in the (rectified left) image as the camera is aimed (degrees
    /// from the image's x axis, e.g. 90 for a rig mounted rotated by 90°).
    #[serde(default)]
    pub axis_angle_deg: f64,
    /// A line more than this far from `axis_angle_deg` is not the conductor (a tower member, a
    /// spacer, a branch) and is never measured (degrees).
    #[serde(default = "default_axis_tolerance_deg")]
    pub axis_tolerance_deg: f64,
}

fn default_min_distance_m() -> f64 {
    crate::measure::MeasureConfig::default().min_distance_m
}

fn default_max_distance_m() -> f64 {
    crate::measure::MeasureConfig::default().max_distance_m
}

fn default_axis_tolerance_deg() -> f64 {
    crate::measure::MeasureConfig::default().axis_tolerance_deg
}

/// Where the text of a board file comes from: the file system, or the built-in files.
type Reader<'a> = &'a dyn Fn(&Path) -> Result<String, BoardError>;

impl Board {
    /// Reads a board file and everything it inherits, then validates the values.
    pub fn load(path: &Path) -> Result<Board, BoardError> {
        let read = |p: &Path| std::fs::read_to_string(p).map_err(|source| BoardError::Io { path: p.to_path_buf(), source });
        Board::load_with(path, &read)
    }

    /// The built-in simulation board (`boards/sim.toml` over `boards/base.toml`).
    pub fn embedded_default() -> Result<Board, BoardError> {
        let read = |p: &Path| match p.file_name().and_then(|n| n.to_str()) {
            Some("sim.toml") => Ok(SIM_TOML.to_string()),
            Some("base.toml") => Ok(BASE_TOML.to_string()),
            _ => Err(BoardError::Io { path: p.to_path_buf(), source: std::io::ErrorKind::NotFound.into() }),
        };
        Board::load_with(&Path::new(inherit::BUILT_IN).join("boards/sim.toml"), &read)
    }

    /// Parses one board from text (no `inherit` allowed, since there is no file to resolve it
    /// against); `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Board, BoardError> {
        let owned = text.to_string();
        let read = move |p: &Path| {
            if p == path {
                Ok(owned.clone())
            } else {
                Err(BoardError::Io { path: p.to_path_buf(), source: std::io::ErrorKind::NotFound.into() })
            }
        };
        Board::load_with(path, &read)
    }

    fn load_with(path: &Path, read: Reader<'_>) -> Result<Board, BoardError> {
        let chain = load_chain(path, read)?;
        // Merge from the base up: the board's own values win.
        let mut merged = toml::Table::new();
        for (_, table) in chain.iter().rev() {
            merge(&mut merged, table.clone());
        }
        let merged_for_errors = merged.clone();
        let mut board: Board = toml::Value::Table(merged).try_into().map_err(|e: toml::de::Error| {
            let message = e.message().trim().to_string();
            match unknown_field(&message) {
                Some((name, expected)) => {
                    let (file, key) = locate_key(&chain, name, &expected).unwrap_or_else(|| (path.to_path_buf(), name.to_string()));
                    BoardError::UnknownKey { path: file, key }
                }
                None => match key_at_error(&merged_for_errors) {
                    Some(key) => BoardError::Schema { path: path.to_path_buf(), message: format!("`{key}`: {message}") },
                    None => BoardError::Schema { path: path.to_path_buf(), message },
                },
            }
        })?;
        board.files = chain.into_iter().map(|(p, _)| p).collect();
        board.validate()?;
        Ok(board)
    }

    /// The board file itself (first of [`Board::files`]).
    pub fn path(&self) -> &Path {
        self.files.first().map(PathBuf::as_path).unwrap_or(Path::new("<board>"))
    }

    fn invalid(&self, field: &'static str, message: String) -> BoardError {
        BoardError::Invalid { path: self.path().to_path_buf(), field, message }
    }

    /// Checks every value against its range and against the others (no file is opened).
    pub fn validate(&self) -> Result<(), BoardError> {
        let b = &self.board;
        if b.name.trim().is_empty() {
            return Err(self.invalid("board.name", "must not be empty".into()));
        }
        if b.target.split('-').count() < 3 {
            return Err(self.invalid("board.target", format!("{:?} is not a target triple", b.target)));
        }
        if !(64..=65_536).contains(&b.memory_budget_mb) {
            return Err(self.invalid("board.memory_budget_mb", format!("{} MB is outside 64..=65536", b.memory_budget_mb)));
        }
        if !(-1..=64).contains(&b.opencv_threads) {
            return Err(self.invalid("board.opencv_threads", format!("{} is outside -1..=64", b.opencv_threads)));
        }
        let c = &self.camera;
        let want = match c.layout {
            Layout::SideBySide | Layout::Replay => 1,
            Layout::TwoDevices => 2,
        };
        if c.devices.len() != want {
            return Err(self.invalid("camera.devices", format!("layout {:?} needs {want} path(s), got {}", c.layout, c.devices.len())));
        }
        if !(16..=8192).contains(&c.width) || !(16..=8192).contains(&c.height) {
            return Err(self.invalid("camera.width", format!("{}x{} px is outside 16..=8192", c.width, c.height)));
        }
        if c.layout == Layout::SideBySide && c.width % 2 != 0 {
            return Err(self.invalid("camera.width", format!("{} px cannot be split into two eyes", c.width)));
        }
        if !(1..=120).contains(&c.fps) {
            return Err(self.invalid("camera.fps", format!("{} frames/s is outside 1..=120", c.fps)));
        }
        let period_ms = 1000 / c.fps;
        if c.layout == Layout::TwoDevices && (c.pairing_tolerance_ms == 0 || c.pairing_tolerance_ms >= period_ms) {
            return Err(self.invalid(
                "camera.pairing_tolerance_ms",
                format!("{} ms must be above 0 and below one frame period ({period_ms} ms at {} frames/s), or frames of different instants pair up", c.pairing_tolerance_ms, c.fps),
            ));
        }
        if c.timeout_ms < period_ms || c.timeout_ms > 60_000 {
            return Err(self.invalid("camera.timeout_ms", format!("{} ms must be between one frame period ({period_ms} ms) and 60000", c.timeout_ms)));
        }
        let f = &self.frame;
        if !(1..=8).contains(&f.downscale) {
            return Err(self.invalid("frame.downscale", format!("{} is outside 1..=8", f.downscale)));
        }
        let (ew, eh) = c.eye_size();
        let (ww, wh) = (ew / f.downscale, eh / f.downscale);
        if f.crop_width < 32 || f.crop_height < 32 || f.crop_width > ww || f.crop_height > wh {
            return Err(self.invalid("frame.crop_width", format!("crop {}x{} px must be at least 32x32 and fit in the {ww}x{wh} px working eye", f.crop_width, f.crop_height)));
        }
        let (x, y, cw, ch) = f.crop_window(ww, wh);
        if x + cw > ww || y + ch > wh {
            let field = if x + cw > ww { "frame.crop_x" } else { "frame.crop_y" };
            return Err(self.invalid(field, format!("crop {cw}x{ch} px at ({x}, {y}) does not fit in the {ww}x{wh} px working eye")));
        }
        let m = &self.measure;
        if !(m.interval_s.is_finite() && m.interval_s >= 0.1 && m.interval_s <= 86_400.0) {
            return Err(self.invalid("measure.interval_s", format!("{} s is outside 0.1..=86400", m.interval_s)));
        }
        if !(m.bare_diameter_mm.is_finite() && m.bare_diameter_mm >= 1.0 && m.bare_diameter_mm <= 200.0) {
            return Err(self.invalid("measure.bare_diameter_mm", format!("{} mm is outside 1..=200", m.bare_diameter_mm)));
        }
        // Pure ice is 917 kg/m³; light rime goes down to about 100 (ISO 12494).
        if !(m.ice_density_kg_m3.is_finite() && m.ice_density_kg_m3 >= 50.0 && m.ice_density_kg_m3 <= 920.0) {
            return Err(self.invalid("measure.ice_density_kg_m3", format!("{} kg/m³ is outside 50..=920", m.ice_density_kg_m3)));
        }
        if !(m.min_distance_m.is_finite() && m.max_distance_m.is_finite() && m.min_distance_m >= 0.1 && m.max_distance_m > m.min_distance_m && m.max_distance_m <= 500.0) {
            return Err(self.invalid("measure.min_distance_m", format!("distance range {}..{} m must satisfy 0.1 <= min < max <= 500", m.min_distance_m, m.max_distance_m)));
        }
        if !(m.axis_angle_deg.is_finite() && m.axis_angle_deg.abs() <= 180.0 && m.axis_tolerance_deg.is_finite() && (1.0..=90.0).contains(&m.axis_tolerance_deg)) {
            return Err(self.invalid("measure.axis_tolerance_deg", format!("axis {}° ± {}°: the angle must be within ±180° and the tolerance within 1..=90°", m.axis_angle_deg, m.axis_tolerance_deg)));
        }
        let needed_mb = self.image_buffer_bytes().div_ceil(1_000_000);
        if needed_mb > u64::from(b.memory_budget_mb) {
            return Err(BoardError::MemoryBudget { path: self.path().to_path_buf(), needed_mb, budget_mb: b.memory_budget_mb });
        }
        Ok(())
    }

    /// Estimate of the image buffers the fixed-memory pipeline allocates (bytes): 4 V4L2 buffers
    /// per device (2 bytes/px bound for YUYV and MJPEG), the two decoded BGR eyes, the reduced
    /// eyes when downscaling, rectification maps (CV_16SC2 + CV_16UC1, 6 bytes/px), the rectified
    /// BGR and grey images of the crop, and 8 float scratch images of the crop. A lower bound:
    /// feature buffers are not counted.
    pub fn image_buffer_bytes(&self) -> u64 {
        let c = &self.camera;
        let devices = if c.layout == Layout::TwoDevices { 2 } else { 1 };
        let frame = u64::from(c.width) * u64::from(c.height);
        let (ew, eh) = c.eye_size();
        let eye = u64::from(ew) * u64::from(eh);
        let ds = u64::from(self.frame.downscale.max(1));
        let work = eye / (ds * ds);
        let crop = u64::from(self.frame.crop_width) * u64::from(self.frame.crop_height);
        let reduced = if ds > 1 { 2 * work * 3 } else { 0 };
        devices * 4 * frame * 2 + 2 * eye * 3 + reduced + 2 * crop * (6 + 3 + 1) + 8 * crop * 4
    }

    /// OpenCV's thread count to set at start-up: [`OPENCV_THREADS_ENV`] when set, otherwise
    /// `board.opencv_threads`.
    pub fn opencv_threads(&self) -> Result<i32, BoardError> {
        match std::env::var(OPENCV_THREADS_ENV) {
            Ok(value) => match value.trim().parse::<i32>() {
                Ok(n) if (-1..=64).contains(&n) => Ok(n),
                _ => Err(BoardError::OpencvThreadsEnv { value }),
            },
            Err(_) => Ok(self.board.opencv_threads),
        }
    }

}

mod check;
mod inherit;

pub use check::CheckReport;
use inherit::{key_at_error, load_chain, locate_key, merge, unknown_field};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_is_recursive_and_replaces_arrays() {
        let mut base: toml::Table = "a = 1\n[t]\nx = 1\ny = [1, 2]\n".parse().unwrap_or_default();
        let over: toml::Table = "[t]\ny = [3]\nz = 2\n".parse().unwrap_or_default();
        merge(&mut base, over);
        assert_eq!(base.to_string(), "a = 1\n\n[t]\nx = 1\ny = [3]\nz = 2\n");
    }

    #[test]
    fn unknown_field_name_is_extracted() {
        assert_eq!(unknown_field("unknown field `fsp`, expected one of `fps`, `width`"), Some(("fsp", vec!["fps", "width"])));
        assert_eq!(unknown_field("invalid type"), None);
    }

    #[test]
    fn embedded_default_is_the_sim_board() {
        let b = Board::embedded_default();
        assert!(b.is_ok(), "{b:?}");
        if let Ok(b) = b {
            assert_eq!(b.camera.layout, Layout::Replay);
            assert_eq!(b.files.len(), 2);
        }
    }
}
