//! Stereo calibrations: the typed form, its checks, OpenCV FileStorage YAML and the compact device form.
//!
//! Convention (OpenCV's): `X_right = R · X_left + T`, T in metres.
#![forbid(unsafe_code)]

pub mod calibrate;
mod compact;
mod filestorage;

pub use compact::{decode as decode_compact, encode as encode_compact, COMPACT_VERSION};
pub use filestorage::{parse_filestorage, to_filestorage, Node};

use crate::stereo::camera::Camera;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What can go wrong reading or checking a calibration.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The YAML is not the FileStorage form.
    #[error("line {line}: {message}")]
    Syntax {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A required entry is missing.
    #[error("missing entry {name}")]
    Missing {
        /// The entry's name (M1, D1, ...).
        name: &'static str,
    },
    /// A matrix has the wrong shape.
    #[error("{name} is {rows}x{cols}, expected {expected}")]
    Shape {
        /// The entry's name.
        name: &'static str,
        /// Rows found.
        rows: usize,
        /// Columns found.
        cols: usize,
        /// The expected shape, e.g. "3x3".
        expected: &'static str,
    },
    /// A value makes the calibration unusable.
    #[error("{name}: {message}")]
    Invalid {
        /// The entry's name.
        name: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The compact encoding is damaged or of another version.
    #[error("compact calibration: {0}")]
    Compact(String),
}

/// Rectification computed by `stereoRectify` (optional in files; recomputed when absent).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rectification {
    /// Rotation of the left camera into the rectified frame.
    pub r1: [[f64; 3]; 3],
    /// Rotation of the right camera into the rectified frame.
    pub r2: [[f64; 3]; 3],
    /// Left projection matrix in the rectified frame (3×4).
    pub p1: [[f64; 4]; 3],
    /// Right projection matrix in the rectified frame (3×4).
    pub p2: [[f64; 4]; 3],
    /// Disparity-to-depth matrix (4×4).
    pub q: [[f64; 4]; 4],
}

/// A checked stereo calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StereoCalib {
    /// Image width the calibration is for (px); 0 when the file does not say (stereo_calib.cpp's form).
    pub width: u32,
    /// Image height the calibration is for (px); 0 when unknown.
    pub height: u32,
    /// Left camera.
    pub left: Camera,
    /// Right camera.
    pub right: Camera,
    /// Rotation left → right (`X_right = R X_left + T`).
    pub r: [[f64; 3]; 3],
    /// Translation left → right (m).
    pub t: [f64; 3],
    /// Stored rectification, if the file had one.
    pub rect: Option<Rectification>,
}

impl StereoCalib {
    /// R as a matrix.
    pub fn r_matrix(&self) -> Matrix3<f64> {
        Matrix3::from_fn(|i, j| self.r[i][j])
    }

    /// T as a vector (m).
    pub fn t_vector(&self) -> Vector3<f64> {
        Vector3::new(self.t[0], self.t[1], self.t[2])
    }

    /// Baseline length |T| (m).
    pub fn baseline_m(&self) -> f64 {
        self.t_vector().norm()
    }

    /// True when the baseline is mostly vertical (one camera above the other).
    pub fn is_vertical(&self) -> bool {
        self.t[1].abs() > self.t[0].abs()
    }

    /// Checks every value that would make measurement meaningless.
    pub fn validate(&self) -> Result<(), CalibError> {
        for (name, cam) in [("M1", &self.left), ("M2", &self.right)] {
            let vals = [cam.fx, cam.fy, cam.cx, cam.cy];
            if vals.iter().any(|v| !v.is_finite()) || cam.dist.iter().any(|v| !v.is_finite()) {
                return Err(CalibError::Invalid { name, message: "not a finite number".into() });
            }
            if cam.fx <= 0.0 || cam.fy <= 0.0 {
                return Err(CalibError::Invalid { name, message: format!("focal length must be positive, got fx={} fy={}", cam.fx, cam.fy) });
            }
        }
        if (self.width == 0) != (self.height == 0) || self.width > 16384 || self.height > 16384 {
            return Err(CalibError::Invalid { name: "image_width", message: format!("image size {}x{} out of range", self.width, self.height) });
        }
        let r = self.r_matrix();
        if r.iter().any(|v| !v.is_finite()) {
            return Err(CalibError::Invalid { name: "R", message: "not a finite number".into() });
        }
        let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
        if ortho > 1e-3 || (r.determinant() - 1.0).abs() > 1e-3 {
            return Err(CalibError::Invalid { name: "R", message: format!("not a rotation (|RᵀR−I| = {ortho:.2e})") });
        }
        let t = self.t_vector();
        if t.iter().any(|v| !v.is_finite()) {
            return Err(CalibError::Invalid { name: "T", message: "not a finite number".into() });
        }
        if t.norm() < 1e-6 {
            return Err(CalibError::Invalid { name: "T", message: "baseline |T| is zero".into() });
        }
        if t.norm() > 100.0 {
            return Err(CalibError::Invalid { name: "T", message: format!("baseline {:.1} m is not plausible (T must be in metres)", t.norm()) });
        }
        Ok(())
    }

    /// Reads a calibration: a single FileStorage file, a folder holding `calib.yml`, or the
    /// two-file form (`intrinsics.yml` + `extrinsics.yml`) given as either file or their folder.
    /// A `.bin` file is read as the compact form.
    pub fn load(path: &Path) -> Result<StereoCalib, CalibError> {
        let read = |p: &Path| std::fs::read(p).map_err(|source| CalibError::Io { path: p.to_path_buf(), source });
        if path.extension().is_some_and(|e| e == "bin") {
            return decode_compact(&read(path)?);
        }
        let (single, pair) = if path.is_dir() {
            (path.join("calib.yml"), (path.join("intrinsics.yml"), path.join("extrinsics.yml")))
        } else {
            let dir = path.parent().unwrap_or(Path::new("."));
            (path.to_path_buf(), (dir.join("intrinsics.yml"), dir.join("extrinsics.yml")))
        };
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let two_file = (path.is_dir() && !single.exists()) || name == "intrinsics.yml" || name == "extrinsics.yml";
        let text = |p: &Path| -> Result<String, CalibError> {
            String::from_utf8(read(p)?).map_err(|_| CalibError::Syntax { line: 0, message: format!("{} is not UTF-8 text", p.display()) })
        };
        if two_file {
            let mut node = parse_filestorage(&text(&pair.0)?)?;
            node.extend(parse_filestorage(&text(&pair.1)?)?);
            StereoCalib::from_nodes(&node)
        } else {
            StereoCalib::from_nodes(&parse_filestorage(&text(&single)?)?)
        }
    }

    /// Writes the single-file FileStorage form.
    pub fn save(&self, path: &Path) -> Result<(), CalibError> {
        std::fs::write(path, to_filestorage(self)).map_err(|source| CalibError::Io { path: path.to_path_buf(), source })
    }
}
