//! Renders an icing event into a folder the replay reads: `calib.yml` once at the top, then one
//! folder per frame (`f00000/`, name order = time order) with `left.png`, `right.png` and a
//! `truth.json` that carries the frame's `event` truth (time, radial thickness, diameter).
//!
//! Every frame keeps the rig, the calibration and the ice texture of the event's seed (the
//! conductor is the same one all along); sensor noise and snow flakes are drawn anew per frame,
//! here, on the rendered 8-bit images. A camera dropout is a frame whose two image files are
//! empty: the replay reports it as a camera fault, exactly where it happens in time.

use super::sequence::{EventSpec, FramePlan};
use super::texture::Rng;
use super::{render, truthfile, SynthError};
use opencv::core::Mat;
use opencv::prelude::*;
use std::path::Path;
use std::time::Instant;

/// What rendering an event did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventSummary {
    /// Frames written.
    pub frames: usize,
    /// Of which dropouts.
    pub dropouts: usize,
    /// Wall time of rendering per rendered frame (both eyes, PNG writes included) (ms).
    pub ms_per_frame: f64,
    /// Image size (px).
    pub size: (u32, u32),
}

fn file_err(p: &Path, e: impl std::fmt::Display) -> SynthError {
    SynthError::File { path: p.to_path_buf(), message: e.to_string() }
}

/// Gaussian sensor noise and soft snow flakes on an 8-bit BGR image, from `rng`. Flakes are as
/// bright as the exposure allows (`gain`): at night they are dim too.
fn weather_on(img: &mut Mat, noise_sigma: f64, flakes: u32, gain: f64, rng: &mut Rng) -> Result<(), SynthError> {
    let (w, h) = (img.cols() as usize, img.rows() as usize);
    let data = img.data_bytes_mut()?;
    for _ in 0..flakes {
        let (cx, cy) = (rng.range(0.0, w as f64), rng.range(0.0, h as f64));
        let radius = rng.range(1.0, 3.5) * (w as f64 / 1280.0).max(0.25);
        let level = (rng.range(0.93, 1.0) * gain * 255.0).min(255.0);
        let r = radius.ceil() as i64 + 1;
        for y in (cy as i64 - r).max(0)..(cy as i64 + r + 1).min(h as i64) {
            for x in (cx as i64 - r).max(0)..(cx as i64 + r + 1).min(w as i64) {
                let d = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt();
                let a = (radius + 0.5 - d).clamp(0.0, 1.0);
                let i = (y as usize * w + x as usize) * 3;
                for v in &mut data[i..i + 3] {
                    *v = (f64::from(*v) * (1.0 - a) + level * a).round() as u8;
                }
            }
        }
    }
    if noise_sigma > 0.0 {
        for v in data.iter_mut() {
            *v = (f64::from(*v) + noise_sigma * rng.normal()).round().clamp(0.0, 255.0) as u8;
        }
    }
    Ok(())
}

/// The frame's `truth.json`: the scene truth as `icesight synth` writes it, plus `event`.
fn truth_json(spec: &EventSpec, plan: &FramePlan, scene_json: &str) -> String {
    let mut v: serde_json::Value = serde_json::from_str(scene_json).unwrap_or_else(|_| serde_json::json!({}));
    if let Some(m) = v.as_object_mut() {
        m.insert(
            "event".into(),
            serde_json::json!({
                "name": spec.name,
                "frame": plan.index,
                "time_s": plan.time_s,
                "interval_s": spec.interval_s,
                "radial_thickness_mm": plan.thickness_mm,
                "diameter_mm": plan.diameter_mm,
                "bare_diameter_mm": spec.bare_diameter_mm,
                "dropout": plan.dropout,
                "weather": plan.weather,
            }),
        );
    }
    serde_json::to_string_pretty(&v).unwrap_or_default()
}

/// Renders every frame of `spec` into `out` (created; existing frame folders are replaced).
/// `progress` sees each frame index after it is written.
pub fn render_event(spec: &EventSpec, out: &Path, progress: &mut dyn FnMut(usize)) -> Result<EventSummary, SynthError> {
    spec.validate().map_err(|e| SynthError::Config(e.to_string()))?;
    std::fs::create_dir_all(out).map_err(|e| file_err(out, e))?;
    let base = spec.base_scene();
    let truth = super::geometry(&base)?;
    let calib = super::calibration(&truth);
    let p = out.join("calib.yml");
    calib.save(&p).map_err(|e| file_err(&p, e))?;
    let p = out.join("event.toml");
    std::fs::write(&p, toml::to_string(spec).unwrap_or_default()).map_err(|e| file_err(&p, e))?;
    let (mut rendered, mut dropouts, mut spent_s) = (0usize, 0usize, 0.0);
    for k in 0..spec.frames() {
        let plan = spec.frame(k);
        let dir = out.join(format!("f{k:05}"));
        std::fs::create_dir_all(&dir).map_err(|e| file_err(&dir, e))?;
        let t0 = Instant::now();
        let scene_json;
        if plan.dropout {
            for name in ["left.png", "right.png"] {
                let p = dir.join(name);
                std::fs::write(&p, b"").map_err(|e| file_err(&p, e))?;
            }
            scene_json = truthfile::to_json(&plan.scene, &super::geometry(&plan.scene)?);
            dropouts += 1;
        } else {
            let mut scene = render(&plan.scene)?;
            let mut rng = Rng::new(spec.seed.wrapping_mul(104_729).wrapping_add(k as u64 * 2 + 1));
            weather_on(&mut scene.left, plan.noise_sigma, plan.snow_flakes, plan.scene.gain, &mut rng)?;
            weather_on(&mut scene.right, plan.noise_sigma, plan.snow_flakes, plan.scene.gain, &mut rng)?;
            crate::image::write_png(dir.join("left.png"), &scene.left)?;
            crate::image::write_png(dir.join("right.png"), &scene.right)?;
            scene_json = truthfile::to_json(&scene.config, &scene.truth);
            rendered += 1;
            spent_s += t0.elapsed().as_secs_f64();
        }
        let p = dir.join("truth.json");
        std::fs::write(&p, truth_json(spec, &plan, &scene_json)).map_err(|e| file_err(&p, e))?;
        progress(k);
    }
    Ok(EventSummary { frames: spec.frames(), dropouts, ms_per_frame: if rendered > 0 { spent_s * 1e3 / rendered as f64 } else { 0.0 }, size: (base.width, base.height) })
}
