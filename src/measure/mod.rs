//! Conductor location, silhouette edges, diameter, ice thickness and load, with uncertainty and quality.
#![forbid(unsafe_code)]

pub mod annotate;
mod attempt;
pub mod cylinder;
pub mod edges;
mod hough;
pub mod locate;
pub mod outside;
mod run;
pub mod surface;
pub mod texture;
pub mod thickness;
pub mod thin;
pub mod verify;
mod workspace;

pub use run::{finish_rectified, measure_rectified, trace_rectified, MeasureConfig, MAX_AXIS_DISAGREEMENT_DEG};
pub use workspace::{Details, Timings, Workspace};

use serde::{Deserialize, Serialize};

/// The upper median of `v`, which it sorts; 0 when empty. (The cylinder fit's own median
/// averages the middle two.)
pub(crate) fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// What stops a measurement; each maps to a [`Reason`].
#[derive(Debug, thiserror::Error)]
pub enum MeasureError {
    /// No pair of long parallel edges in the image.
    #[error("conductor not found")]
    ConductorNotFound,
    /// Too few stations with both edges.
    #[error("silhouette edges found at only {stations} stations")]
    EdgesNotFound {
        /// Stations with both edges.
        stations: usize,
    },
    /// The image cannot be used as given.
    #[error("{0}")]
    Input(String),
    /// OpenCV failed.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// How far a number can be trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Quality {
    /// Every check passed.
    Ok,
    /// A number exists but some check was marginal (few stations, high spread).
    Degraded,
    /// No trustworthy number: see the reason.
    #[default]
    Invalid,
}

impl Quality {
    /// Register code: 0 ok, 1 degraded, 2 invalid.
    pub fn code(self) -> u16 {
        match self {
            Quality::Ok => 0,
            Quality::Degraded => 1,
            Quality::Invalid => 2,
        }
    }
}

/// Why a measurement is degraded or invalid. The numeric codes are part of the Modbus map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Reason {
    /// Nothing wrong.
    #[default]
    None,
    /// No elongated conductor-like component was found in the image.
    ConductorNotFound,
    /// Fewer inlier matches on the conductor than the minimum.
    TooFewMatches,
    /// Silhouette edges were not found at enough stations.
    EdgesNotFound,
    /// The image is too dark (or too flat) to measure.
    TooDark,
    /// The calibration's image size does not fit the frame.
    CalibrationMismatch,
    /// The triangulated distance is outside the range the calibration allows.
    DisparityOutOfRange,
    /// The spread of the per-station diameters is too large.
    HighSpread,
    /// The camera did not deliver a usable frame pair.
    CameraFault,
    /// The calibration is missing or invalid.
    CalibrationInvalid,
    /// The silhouettes of the two images are not those of one cylinder (a band that pairs the
    /// conductor with another line in one image, bands of different widths).
    Inconsistent,
    /// The images do not fix the range: the photo-consistency through the fitted surface has a
    /// plateau, a second peak, or its best match elsewhere (a conductor parallel to the baseline
    /// with streaky or smooth ice, repeated texture).
    AmbiguousRange,
    /// A second outline runs beyond one silhouette all along it, in both images at one distance:
    /// the object goes on beyond the line measured (clear ice, the bare conductor seen through
    /// it; a limb lit or shaded to the background's level outside a shading boundary).
    OutlineBeyond,
}

impl Reason {
    /// Register code of this reason (stable; documented in the register map).
    pub fn code(self) -> u16 {
        match self {
            Reason::None => 0,
            Reason::ConductorNotFound => 1,
            Reason::TooFewMatches => 2,
            Reason::EdgesNotFound => 3,
            Reason::TooDark => 4,
            Reason::CalibrationMismatch => 5,
            Reason::DisparityOutOfRange => 6,
            Reason::HighSpread => 7,
            Reason::CameraFault => 8,
            Reason::CalibrationInvalid => 9,
            Reason::Inconsistent => 10,
            Reason::AmbiguousRange => 11,
            Reason::OutlineBeyond => 12,
        }
    }
}

/// One measurement of the iced conductor. Lengths in the unit named by each field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Measurement {
    /// Iced conductor diameter D (mm); NaN when invalid.
    pub diameter_mm: f64,
    /// 1σ uncertainty of D (mm).
    pub diameter_sigma_mm: f64,
    /// Radial ice thickness t = (D − d)/2 (mm), d the bare diameter.
    pub radial_thickness_mm: f64,
    /// 1σ uncertainty of t (mm).
    pub radial_thickness_sigma_mm: f64,
    /// Ice load per metre w = ρ·π·t·(d + t) (kg/m).
    pub ice_load_kg_per_m: f64,
    /// Distance from the left camera centre to the conductor axis (m).
    pub distance_m: f64,
    /// Quality flag.
    pub quality: Quality,
    /// Reason code for a degraded or invalid measurement.
    pub reason: Reason,
    /// Inlier matches used for the distance.
    pub matches_used: u32,
    /// Edge stations used for the diameter.
    pub stations_used: u32,
}

impl Measurement {
    /// An invalid measurement with a reason and NaN numbers.
    pub fn invalid(reason: Reason) -> Self {
        Measurement {
            diameter_mm: f64::NAN,
            diameter_sigma_mm: f64::NAN,
            radial_thickness_mm: f64::NAN,
            radial_thickness_sigma_mm: f64::NAN,
            ice_load_kg_per_m: f64::NAN,
            distance_m: f64::NAN,
            quality: Quality::Invalid,
            reason,
            matches_used: 0,
            stations_used: 0,
        }
    }
}
