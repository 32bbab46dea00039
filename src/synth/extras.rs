//! Scene parameters added for the randomized generator (issue 14). Every default reproduces the
//! scenes rendered before they existed, bit for bit.

use serde::{Deserialize, Serialize};

/// Appearance: surface, sky, background, camera response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Look {
    /// Stretch of the ice texture along the axis (1: isotropic; 10: streaks ten times longer
    /// along the conductor than across).
    pub ice_anisotropy: f64,
    /// Octaves of the ice texture.
    pub ice_octaves: u32,
    /// Amplitude ratio between successive octaves of the ice texture.
    pub ice_persistence: f64,
    /// Bump strength: the normal is tilted by a noise vector of this size (0: none).
    pub ice_bump: f64,
    /// Specular (Blinn–Phong) share of the light on the conductor (0: matte).
    pub specular: f64,
    /// Blinn–Phong exponent.
    pub shininess: f64,
    /// RGB tint of the conductor.
    pub body_tint: [f64; 3],
    /// Sky brightness change per unit of the ray's y (down): a gradient to the horizon.
    pub sky_gradient: f64,
    /// Relative amplitude of clouds on the sky (0: none).
    pub clouds: f64,
    /// Spatial frequency of the clouds (cycles per unit direction).
    pub cloud_scale: f64,
    /// Mean level of the wall texture (0–1).
    pub wall_level: f64,
    /// Amplitude of the wall texture.
    pub wall_contrast: f64,
    /// Base frequency of the wall texture (cycles per metre).
    pub wall_scale_per_m: f64,
    /// Albedo of an occluding member.
    pub occluder_albedo: f64,
    /// Display gamma: output = linear^(1/gamma) (1: linear, as before).
    pub gamma: f64,
    /// JPEG quality the images go through (0: none, the PNG is lossless).
    pub jpeg_quality: u8,
    /// Brightness of the fog (0–1).
    pub fog_level: f64,
    /// Clear glaze (0: opaque ice, as before; 1: clear): the share of the light through the ice
    /// that passes unscattered, showing the bare conductor inside (magnified: a concentric shell
    /// of index n shows a core of radius r as n·r) and, beside it, the background refracted.
    pub glaze_clarity: f64,
}

impl Look {
    /// True when every field has its default (nothing to write).
    pub fn is_default(&self) -> bool {
        *self == Look::default()
    }
}

impl Default for Look {
    fn default() -> Self {
        Look {
            ice_anisotropy: 1.0,
            ice_octaves: 6,
            ice_persistence: 0.7,
            ice_bump: 0.0,
            specular: 0.0,
            shininess: 40.0,
            body_tint: [0.95, 0.98, 1.0],
            sky_gradient: 0.04,
            clouds: 0.0,
            cloud_scale: 3.0,
            wall_level: 0.42,
            wall_contrast: 0.38,
            wall_scale_per_m: 1.5,
            occluder_albedo: 0.45,
            gamma: 1.0,
            jpeg_quality: 0,
            fog_level: 0.88,
            glaze_clarity: 0.0,
        }
    }
}

/// The conductor's cross-section kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SectionKind {
    /// A circular iced (or smooth) cylinder of `diameter_m`.
    #[default]
    Circle,
    /// An elliptic, eccentric ice shell whose major axis is `diameter_m`.
    Ellipse,
    /// A bare stranded conductor of overall diameter `diameter_m`.
    Stranded,
}

/// A member crossing between the cameras and the conductor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OccluderConfig {
    /// Depth of the crossing point in front of the left camera (m).
    pub depth_m: f64,
    /// Member diameter (m).
    pub diameter_m: f64,
    /// Angle between member and conductor in the image (degrees).
    pub angle_deg: f64,
    /// Where it crosses the conductor: axial offset from the image centre (m at the conductor).
    pub along_m: f64,
}

/// Geometry beyond the cylinder: section, icicles, occluder, trees, axis offset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Shape {
    /// Cross-section kind.
    pub section: SectionKind,
    /// Minor over major axis of an elliptic shell (0–1].
    pub ellipse_ratio: f64,
    /// Angle of the major axis from straight down, about the axis (degrees).
    pub ellipse_angle_deg: f64,
    /// Offset of the shell centre from the conductor axis as a fraction of the room the shell
    /// leaves around a 28.1 mm bare conductor (0–1).
    pub eccentricity: f64,
    /// Wires in the outer layer of a stranded conductor.
    pub strands: u32,
    /// Lay length over overall diameter of a stranded conductor.
    pub lay_ratio: f64,
    /// Icicles per metre of conductor (0: none).
    pub icicles_per_m: f64,
    /// Longest icicle (m).
    pub icicle_length_m: f64,
    /// A member crossing in front.
    pub occluder: Option<OccluderConfig>,
    /// Foliage density of a `Trees` background (0–1).
    pub tree_cover: f64,
    /// Vertical offset of the axis from the image centre, as a fraction of half the image
    /// height at the conductor's distance (only without `random_pose`).
    pub axis_offset_frac: f64,
}

impl Shape {
    /// True when every field has its default (nothing to write).
    pub fn is_default(&self) -> bool {
        *self == Shape::default()
    }
}

impl Default for Shape {
    fn default() -> Self {
        Shape {
            section: SectionKind::Circle,
            ellipse_ratio: 1.0,
            ellipse_angle_deg: 0.0,
            eccentricity: 0.0,
            strands: 16,
            lay_ratio: 12.0,
            icicles_per_m: 0.0,
            icicle_length_m: 0.05,
            occluder: None,
            tree_cover: 0.5,
            axis_offset_frac: 0.0,
        }
    }
}
