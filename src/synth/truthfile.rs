//! `truth.json`: the scene, the cameras and the diameter, in the schema the shared scenes use.

use super::body::{Icicle, Occluder, Section, Trees};
use super::config::SceneConfig;
use super::truth::{Background, Truth};
use crate::stereo::camera::Camera;
use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

#[derive(Serialize, Deserialize)]
struct CameraJson {
    #[serde(rename = "K")]
    k: [[f64; 3]; 3],
    dist: Vec<f64>,
    #[serde(rename = "R")]
    r: [[f64; 3]; 3],
    #[serde(rename = "T")]
    t: [f64; 3],
}

#[derive(Serialize, Deserialize)]
struct Cameras {
    left: CameraJson,
    right: CameraJson,
}

/// The part of `scene` the geometry needs (other keys are kept in the file for people).
#[derive(Deserialize)]
struct SceneGeometry {
    axis_point: [f64; 3],
    axis_dir: [f64; 3],
    diameter_m: f64,
    background: Background,
    #[serde(default)]
    wall_z_m: f64,
    /// Written by the randomized generator; absent in older files and the shared renderer's.
    #[serde(default)]
    section: Section,
    #[serde(default)]
    icicles: Vec<Icicle>,
    #[serde(default)]
    occluders: Vec<Occluder>,
    #[serde(default)]
    trees: Option<Trees>,
}

#[derive(Deserialize)]
struct TruthIn {
    scene: SceneGeometry,
    cameras: Cameras,
    width: u32,
    height: u32,
}

fn cam_json(c: &Camera, r: &Matrix3<f64>, t: &Vector3<f64>) -> CameraJson {
    let k = c.k();
    CameraJson {
        k: [[k[(0, 0)], 0.0, k[(0, 2)]], [0.0, k[(1, 1)], k[(1, 2)]], [0.0, 0.0, 1.0]],
        dist: c.dist.to_vec(),
        r: [[r[(0, 0)], r[(0, 1)], r[(0, 2)]], [r[(1, 0)], r[(1, 1)], r[(1, 2)]], [r[(2, 0)], r[(2, 1)], r[(2, 2)]]],
        t: [t.x, t.y, t.z],
    }
}

fn cam_from(j: &CameraJson, side: &str) -> Result<Camera, String> {
    if j.dist.len() > 5 || j.dist.iter().skip(5).any(|&v| v != 0.0) {
        return Err(format!("{side} camera: only 5 distortion coefficients are supported"));
    }
    let mut dist = [0.0; 5];
    for (o, v) in dist.iter_mut().zip(&j.dist) {
        *o = *v;
    }
    let c = Camera { fx: j.k[0][0], fy: j.k[1][1], cx: j.k[0][2], cy: j.k[1][2], dist };
    if !(c.fx > 0.0 && c.fy > 0.0) {
        return Err(format!("{side} camera: focal length must be positive"));
    }
    Ok(c)
}

/// Renders the truth file for a scene.
pub fn to_json(cfg: &SceneConfig, t: &Truth) -> String {
    let mut scene = serde_json::to_value(cfg).unwrap_or_default();
    if let Some(m) = scene.as_object_mut() {
        m.insert("axis_point".into(), serde_json::json!([t.axis_point.x, t.axis_point.y, t.axis_point.z]));
        m.insert("axis_dir".into(), serde_json::json!([t.axis_dir.x, t.axis_dir.y, t.axis_dir.z]));
        if !t.is_plain() || t.trees.is_some() {
            m.insert("section".into(), serde_json::to_value(t.section).unwrap_or_default());
            m.insert("icicles".into(), serde_json::to_value(&t.icicles).unwrap_or_default());
            m.insert("occluders".into(), serde_json::to_value(&t.occluders).unwrap_or_default());
            m.insert("trees".into(), serde_json::to_value(t.trees).unwrap_or_default());
        }
    }
    let cameras = Cameras { left: cam_json(&t.left, &Matrix3::identity(), &Vector3::zeros()), right: cam_json(&t.right, &t.r, &t.t) };
    let mut doc = serde_json::json!({
        "scene": scene,
        "cameras": cameras,
        "width": t.width,
        "height": t.height,
        "diameter_mm": t.extent_m() * 1000.0,
        "axis_distance_m": t.axis_distance_m(),
    });
    if t.section != Section::Circle {
        // `diameter_mm` is what a measurement of the silhouettes should give (the section's
        // width across the view, mean of the two cameras); the shape's own numbers beside it.
        let (l, r) = t.extents_m();
        if let Some(m) = doc.as_object_mut() {
            m.insert("nominal_diameter_mm".into(), (t.diameter_m * 1000.0).into());
            m.insert("extent_left_mm".into(), (l * 1000.0).into());
            m.insert("extent_right_mm".into(), (r * 1000.0).into());
            m.insert("area_equivalent_diameter_mm".into(), (t.area_equivalent_diameter_m() * 1000.0).into());
        }
    }
    serde_json::to_string_pretty(&doc).unwrap_or_default()
}

/// Parses a truth file into the geometry.
pub fn from_json(text: &str) -> Result<Truth, String> {
    let t: TruthIn = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let dir = Vector3::from(t.scene.axis_dir);
    if !(dir.norm() > 1e-9 && t.scene.diameter_m > 0.0) {
        return Err("axis_dir must be non-zero and diameter_m positive".into());
    }
    let lr = &t.cameras.left;
    if lr.r != [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] || lr.t != [0.0; 3] {
        return Err("the left camera must be the world frame (R = I, T = 0)".into());
    }
    let rr = &t.cameras.right;
    Ok(Truth {
        width: t.width,
        height: t.height,
        left: cam_from(lr, "left")?,
        right: cam_from(rr, "right")?,
        r: Matrix3::from_fn(|i, j| rr.r[i][j]),
        t: Vector3::from(rr.t),
        axis_point: Point3::from(t.scene.axis_point),
        axis_dir: dir.normalize(),
        diameter_m: t.scene.diameter_m,
        background: t.scene.background,
        wall_z_m: t.scene.wall_z_m,
        section: t.scene.section,
        icicles: t.scene.icicles,
        occluders: t.scene.occluders,
        trees: t.scene.trees,
    })
}
