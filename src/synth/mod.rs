//! The scene generator: calibrated stereo pairs of an iced conductor with exact ground truth.
#![forbid(unsafe_code)]

mod body;
pub mod chessboard;
mod config;
mod extras;
#[cfg(test)]
mod geometry_tests;
mod place;
mod random;
pub use random::describe;
mod render;
pub mod sequence;
mod sequence_render;
mod texture;
mod truth;
mod truthfile;

pub use body::{Icicle, Occluder, Section, Trees};
pub use config::{Preset, SceneConfig};
pub use sequence_render::{render_event, EventSummary};
pub use extras::{Look, OccluderConfig, SectionKind, Shape};
pub use texture::Rng;
pub use truth::{Background, Correspondence, Eye, Hit, Truth};

use crate::calib::StereoCalib;
use crate::stereo::camera::Camera;
use nalgebra::{Matrix3, Point3, Rotation3, Vector3};
use opencv::core::{Mat, Size, CV_32FC3, CV_8UC3};
use opencv::prelude::*;
use std::path::{Path, PathBuf};

/// What can go wrong generating or reading a scene.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// The configuration cannot be rendered.
    #[error("scene configuration: {0}")]
    Config(String),
    /// OpenCV failed (allocation, blur, encode).
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
    /// A file could not be read or written.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// An image file could not be written.
    #[error(transparent)]
    Image(#[from] crate::image::ImageError),
}

/// A rendered pair with its calibration and ground truth.
pub struct Scene {
    /// The configuration it was rendered from.
    pub config: SceneConfig,
    /// Left image, 8-bit BGR.
    pub left: Mat,
    /// Right image, 8-bit BGR.
    pub right: Mat,
    /// Left conductor coverage (0–255 = fraction of the pixel covered).
    pub left_mask: Mat,
    /// The calibration a perfect calibration tool would find.
    pub calib: StereoCalib,
    /// The exact geometry.
    pub truth: Truth,
}

/// Builds the exact geometry (cameras, pose) a configuration and its seed describe.
pub fn geometry(cfg: &SceneConfig) -> Result<Truth, SynthError> {
    cfg.validate().map_err(SynthError::Config)?;
    let mut rng = Rng::new(cfg.seed);
    let (w, h) = (cfg.width as f64, cfg.height as f64);
    let f = cfg.focal_px;
    let mut left = Camera::ideal(f, (w - 1.0) / 2.0 + rng.range(-8.0, 8.0), (h - 1.0) / 2.0 + rng.range(-6.0, 6.0));
    let mut right = left;
    let (mut yaw, mut tilt, mut y_off) = (cfg.yaw_deg, cfg.tilt_deg, 0.0);
    if cfg.random_pose {
        yaw = rng.range(-12.0, 12.0);
        tilt = rng.range(-6.0, 6.0);
        y_off = rng.range(-0.12, 0.12) * cfg.distance_m * h / f;
    }
    let centre = if cfg.vertical_baseline { Vector3::new(0.0, cfg.baseline_m, 0.0) } else { Vector3::new(cfg.baseline_m, 0.0, 0.0) };
    let mut r = Matrix3::identity();
    if cfg.raw {
        left.dist = [rng.range(-0.06, -0.03), rng.range(0.0, 0.04), 0.0, 0.0, 0.0];
        right.fx = f * rng.range(0.995, 1.005);
        right.fy = f * rng.range(0.99, 1.0);
        right.cx += rng.range(-3.0, 3.0);
        right.cy += rng.range(-3.0, 3.0);
        right.dist = [rng.range(-0.06, -0.03), rng.range(0.0, 0.04), 0.0, 0.0, 0.0];
        let axis = Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
        r = *Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), rng.range(1.0, 2.0).to_radians()).matrix();
    }
    if !cfg.random_pose {
        y_off = cfg.shape.axis_offset_frac * cfg.distance_m * (h / 2.0) / f;
    }
    let t = -(r * centre);
    let (yr, tr) = (yaw.to_radians(), tilt.to_radians());
    let axis_dir = Vector3::new(tr.cos() * yr.cos(), tr.sin(), -tr.cos() * yr.sin()).normalize();
    let mut truth = Truth {
        width: cfg.width,
        height: cfg.height,
        left,
        right,
        r,
        t,
        axis_point: Point3::new(0.0, y_off, cfg.distance_m),
        axis_dir,
        diameter_m: cfg.diameter_m,
        background: cfg.background,
        wall_z_m: cfg.wall_z_m,
        section: Section::Circle,
        icicles: Vec::new(),
        occluders: Vec::new(),
        trees: None,
    };
    place::place_extras(cfg, &mut truth);
    Ok(truth)
}

/// The calibration matching a scene's geometry exactly.
pub fn calibration(t: &Truth) -> StereoCalib {
    StereoCalib {
        width: t.width,
        height: t.height,
        left: t.left,
        right: t.right,
        r: [[t.r[(0, 0)], t.r[(0, 1)], t.r[(0, 2)]], [t.r[(1, 0)], t.r[(1, 1)], t.r[(1, 2)]], [t.r[(2, 0)], t.r[(2, 1)], t.r[(2, 2)]]],
        t: [t.t.x, t.t.y, t.t.z],
        rect: None,
    }
}

fn to_mat(data: &[u8], w: u32, h: u32, typ: i32) -> Result<Mat, SynthError> {
    let mut m = Mat::new_rows_cols_with_default(h as i32, w as i32, typ, opencv::core::Scalar::all(0.0))?;
    m.data_bytes_mut()?.copy_from_slice(data);
    Ok(m)
}

fn blur_linear(img: &mut render::Linear, w: u32, h: u32, sigma: f64) -> Result<(), SynthError> {
    let bytes: Vec<u8> = img.rgb.iter().flat_map(|v| v.to_ne_bytes()).collect();
    let src = to_mat(&bytes, w, h, CV_32FC3)?;
    let mut dst = Mat::default();
    opencv::imgproc::gaussian_blur(&src, &mut dst, Size::new(0, 0), sigma, sigma, opencv::core::BORDER_REFLECT)?;
    let out = dst.data_typed::<opencv::core::Vec3f>()?;
    for (o, v) in img.rgb.chunks_exact_mut(3).zip(out) {
        o.copy_from_slice(&v.0);
    }
    Ok(())
}

/// Renders a scene: both images, the coverage mask, the calibration and the truth.
pub fn render(cfg: &SceneConfig) -> Result<Scene, SynthError> {
    let truth = geometry(cfg)?;
    let mut images = Vec::with_capacity(2);
    let mut mask = Mat::default();
    for (i, eye) in [Eye::Left, Eye::Right].into_iter().enumerate() {
        let mut lin = render::render_eye(cfg, &truth, eye);
        let mut rng = Rng::new(cfg.seed.wrapping_mul(31).wrapping_add(1 + i as u64));
        render::add_flakes(&mut lin, cfg.width as usize, cfg.height as usize, cfg.snow_flakes, &mut rng);
        if cfg.blur_sigma > 0.0 {
            blur_linear(&mut lin, cfg.width, cfg.height, cfg.blur_sigma)?;
        }
        let bgr = render::to_bgr8(&lin, cfg.gain, cfg.look.gamma, cfg.noise_sigma, &mut rng);
        let mut img = to_mat(&bgr, cfg.width, cfg.height, CV_8UC3)?;
        if cfg.look.jpeg_quality > 0 {
            // Through the camera's JPEG encoder and back, as a compressed stream would arrive.
            let mut bytes = Vec::new();
            crate::image::encode_jpeg(&img, cfg.look.jpeg_quality, &mut bytes)?;
            let mut decoded = Mat::default();
            crate::image::decode(&bytes, crate::image::Mode::Colour, &mut decoded)?;
            img = decoded;
        }
        images.push(img);
        if eye == Eye::Left {
            let m: Vec<u8> = lin.coverage.iter().map(|c| (c * 255.0).round() as u8).collect();
            mask = to_mat(&m, cfg.width, cfg.height, opencv::core::CV_8UC1)?;
        }
    }
    let right = images.pop().ok_or_else(|| SynthError::Config("no right image".into()))?;
    let left = images.pop().ok_or_else(|| SynthError::Config("no left image".into()))?;
    Ok(Scene { config: cfg.clone(), left, right, left_mask: mask, calib: calibration(&truth), truth })
}

impl Scene {
    /// Writes `left.png`, `right.png`, `left_mask.png`, `calib.yml` and `truth.json` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), SynthError> {
        let file_err = |p: &Path, m: String| SynthError::File { path: p.to_path_buf(), message: m };
        std::fs::create_dir_all(dir).map_err(|e| file_err(dir, e.to_string()))?;
        for (name, img) in [("left.png", &self.left), ("right.png", &self.right), ("left_mask.png", &self.left_mask)] {
            let p = dir.join(name);
            crate::image::write_png(&p, img)?;
        }
        let p = dir.join("calib.yml");
        self.calib.save(&p).map_err(|e| file_err(&p, e.to_string()))?;
        let p = dir.join("truth.json");
        std::fs::write(&p, truthfile::to_json(&self.config, &self.truth)).map_err(|e| file_err(&p, e.to_string()))?;
        Ok(())
    }
}

impl Truth {
    /// Reads `truth.json` from a scene folder (ours or the shared renderer's: same schema).
    pub fn load(dir: &Path) -> Result<Truth, SynthError> {
        let p = if dir.is_dir() { dir.join("truth.json") } else { dir.to_path_buf() };
        let text = std::fs::read_to_string(&p).map_err(|e| SynthError::File { path: p.clone(), message: e.to_string() })?;
        truthfile::from_json(&text).map_err(|m| SynthError::File { path: p, message: m })
    }
}
