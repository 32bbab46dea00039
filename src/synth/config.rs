//! What a scene is made of: presets, degradations, and the random draws a seed fixes.

use super::extras::{Look, Shape};
use super::truth::Background;
use serde::{Deserialize, Serialize};

/// The two documented rigs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// The paper's lab: 82 mm at 1.2 m, f 1300 px, baseline 0.12 m, 1280×960, near-white backdrop.
    Lab,
    /// A tower: 70 mm at 6 m, f 1600 px, baseline 0.25 m, 1920×1080, textured far background.
    Field,
}

/// Every parameter of a rendered scene. Lengths in metres unless the name says otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneConfig {
    /// The preset this started from.
    pub preset: Preset,
    /// Seed for every random draw (pose, texture, noise, flakes).
    pub seed: u64,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length of the left camera (px).
    pub focal_px: f64,
    /// Baseline length (m).
    pub baseline_m: f64,
    /// One camera above the other (the second camera below the first) instead of side by side.
    pub vertical_baseline: bool,
    /// Distance from the left camera to the conductor axis along the optical axis (m).
    pub distance_m: f64,
    /// Iced conductor diameter (m).
    pub diameter_m: f64,
    /// Draw a random yaw (±12°), tilt (±6°) and vertical offset from the seed.
    pub random_pose: bool,
    /// Axis yaw about the camera's y axis (degrees): the line recedes in depth.
    pub yaw_deg: f64,
    /// Axis tilt in the image plane (degrees).
    pub tilt_deg: f64,
    /// Raw rig: lens distortion, slightly different right intrinsics and a small relative
    /// rotation, so that rectification is needed.
    pub raw: bool,
    /// What is behind the conductor.
    pub background: Background,
    /// Depth of the wall background (m).
    pub wall_z_m: f64,
    /// Sky / backdrop brightness (0–1).
    pub sky_level: f64,
    /// Relative amplitude of the sky texture.
    pub sky_texture: f64,
    /// Ice albedo (0–1).
    pub ice_albedo: f64,
    /// Base spatial frequency of the ice texture (cycles per metre).
    pub ice_texture_scale: f64,
    /// Relative amplitude of the ice texture.
    pub ice_texture_contrast: f64,
    /// Direction towards the light (left frame; normalised when used).
    pub light_dir: [f64; 3],
    /// Ambient light fraction.
    pub ambient: f64,
    /// Diffuse light fraction.
    pub diffuse: f64,
    /// Exposure gain (1 = nominal; 0.25 = low light).
    pub gain: f64,
    /// Sensor noise σ (8-bit grey levels).
    pub noise_sigma: f64,
    /// Optical blur σ (px); 0 = none.
    pub blur_sigma: f64,
    /// Fog extinction (per metre); 0 = none.
    pub fog_density: f64,
    /// Snow flakes per image, drawn independently in each camera.
    pub snow_flakes: u32,
    /// Samples per axis inside pixels the silhouette crosses (others use 2×2).
    pub edge_supersample: u32,
    /// Appearance beyond the fields above (defaults: as before; not written when default, so
    /// today's truth files stay as they were).
    #[serde(default, skip_serializing_if = "Look::is_default")]
    pub look: Look,
    /// Geometry beyond the cylinder (defaults: a plain cylinder).
    #[serde(default, skip_serializing_if = "Shape::is_default")]
    pub shape: Shape,
}

impl SceneConfig {
    /// The preset's defaults for a seed (no degradation, fixed pose).
    pub fn preset(preset: Preset, seed: u64) -> Self {
        let lab = preset == Preset::Lab;
        SceneConfig {
            preset,
            seed,
            width: if lab { 1280 } else { 1920 },
            height: if lab { 960 } else { 1080 },
            focal_px: if lab { 1300.0 } else { 1600.0 },
            baseline_m: if lab { 0.12 } else { 0.25 },
            vertical_baseline: false,
            distance_m: if lab { 1.2 } else { 6.0 },
            diameter_m: if lab { 0.082 } else { 0.070 },
            random_pose: false,
            yaw_deg: 0.0,
            tilt_deg: if lab { 4.0 } else { -3.0 },
            raw: false,
            background: if lab { Background::Sky } else { Background::Wall },
            wall_z_m: if lab { 3.0 } else { 40.0 },
            sky_level: if lab { 0.93 } else { 0.85 },
            sky_texture: if lab { 0.02 } else { 0.05 },
            ice_albedo: 0.92,
            ice_texture_scale: 60.0,
            ice_texture_contrast: 0.35,
            light_dir: [-0.3, -1.0, -0.5],
            ambient: 0.35,
            diffuse: 0.6,
            gain: 1.0,
            noise_sigma: 2.0,
            blur_sigma: 0.0,
            fog_density: 0.0,
            snow_flakes: 0,
            edge_supersample: 8,
            look: Look::default(),
            shape: Shape::default(),
        }
    }

    /// Checks that the numbers describe a scene that can be rendered.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64| if v > 0.0 && v.is_finite() { Ok(()) } else { Err(format!("{name} must be positive, got {v}")) };
        pos("focal_px", self.focal_px)?;
        pos("baseline_m", self.baseline_m)?;
        pos("distance_m", self.distance_m)?;
        pos("diameter_m", self.diameter_m)?;
        pos("gain", self.gain)?;
        if self.width < 16 || self.height < 16 || self.width > 8192 || self.height > 8192 {
            return Err(format!("image size {}x{} out of range 16..8192", self.width, self.height));
        }
        if self.diameter_m >= self.distance_m {
            return Err("the conductor must be farther than its own diameter".into());
        }
        if !(0.0..=60.0).contains(&self.yaw_deg.abs()) || !(0.0..=45.0).contains(&self.tilt_deg.abs()) {
            return Err("yaw must be within ±60° and tilt within ±45°".into());
        }
        if self.noise_sigma < 0.0 || self.blur_sigma < 0.0 || self.fog_density < 0.0 || self.edge_supersample == 0 || self.edge_supersample > 32 {
            return Err("noise, blur and fog must be ≥ 0; edge_supersample 1..32".into());
        }
        let (l, sh) = (&self.look, &self.shape);
        if !(l.gamma > 0.0 && l.gamma <= 5.0) || l.jpeg_quality > 100 || l.ice_octaves == 0 || l.ice_octaves > 10 || !(1.0..).contains(&l.ice_anisotropy) {
            return Err("gamma must be in (0, 5], jpeg_quality 0..100, ice_octaves 1..10, ice_anisotropy ≥ 1".into());
        }
        if !(sh.ellipse_ratio > 0.2 && sh.ellipse_ratio <= 1.0 && (0.0..=1.0).contains(&sh.eccentricity) && (5.0..).contains(&sh.lay_ratio)) || sh.strands < 6 || sh.strands > 60 {
            return Err("ellipse_ratio must be in (0.2, 1], eccentricity 0..1, strands 6..60, lay_ratio ≥ 5".into());
        }
        if sh.icicles_per_m < 0.0 || sh.icicles_per_m > 200.0 || sh.icicle_length_m.is_nan() || sh.icicle_length_m <= 0.0 {
            return Err("icicles_per_m must be in 0..200 and icicle_length_m positive".into());
        }
        if let Some(o) = &sh.occluder {
            if !(o.depth_m > 0.0 && o.depth_m < self.distance_m - self.diameter_m && o.diameter_m > 0.0) {
                return Err("the occluder must lie between the camera and the conductor and have a positive diameter".into());
            }
        }
        Ok(())
    }
}
