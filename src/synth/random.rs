//! Randomized scenes (issue 14): every parameter the appearance and the rig depend on, drawn
//! from one seed within physically plausible lab and field ranges.
//!
//! Ranges (also in the README): lab 20–120 mm at 0.6–2.5 m, 640×480 to 1280×960, horizontal
//! field of view 35–65°; field 20–120 mm at 3–15 m, 1280×720 to 1920×1080, focal length
//! 1400–5000 px. The focal length is raised where needed so that the conductor is at least
//! `MIN_WIDTH_PX` wide, and lowered so that it is at most a quarter of the image height; the
//! baseline (lab 0.05–0.25 m, field 0.15–0.8 m) is clamped so that the disparity lies between
//! `MIN_DISPARITY_PX` and 35 % of the image width.

use super::config::{Preset, SceneConfig};
use super::extras::{OccluderConfig, SectionKind};
use super::texture::Rng;
use super::truth::Background;
use std::f64::consts::TAU;

/// Narrowest conductor drawn (px across in the image).
pub const MIN_WIDTH_PX: f64 = 7.0;

/// Smallest disparity drawn (px): below it the range has no resolution.
pub const MIN_DISPARITY_PX: f64 = 25.0;

/// Share of scenes with one camera above the other.
pub const VERTICAL_SHARE: f64 = 0.4;

/// Share of iced scenes (with room for the bare conductor inside) under clear glaze.
pub const GLAZE_SHARE: f64 = 0.2;

/// Narrowest ice shell that clear glaze is drawn on (m): the 28.1 mm conductor and 2 mm of ice.
pub const MIN_GLAZE_DIAMETER_M: f64 = 0.032;

/// Index drawn with the given weights.
fn pick(rng: &mut Rng, weights: &[f64]) -> usize {
    let total: f64 = weights.iter().sum();
    let mut x = rng.range(0.0, total);
    for (i, w) in weights.iter().enumerate() {
        if x < *w {
            return i;
        }
        x -= w;
    }
    weights.len() - 1
}

fn log_range(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    rng.range(lo.ln(), hi.ln()).exp()
}

fn chance(rng: &mut Rng, p: f64) -> bool {
    rng.uniform() < p
}

impl SceneConfig {
    /// A scene drawn from `seed`: rig (lab or field unless `preset` fixes it, horizontal or
    /// vertical baseline, raw or rectified, pose), conductor (iced circular or eccentric shell,
    /// icicles, or a bare stranded conductor), ice look (streaks, bumps, smooth glaze), light,
    /// sky, background (sky, near or far wall, trees), a crossing member, and the camera
    /// (exposure, gamma, noise, blur, JPEG), fog and snow. The same seed gives the same scene.
    pub fn random(seed: u64, preset: Option<Preset>) -> SceneConfig {
        let mut rng = Rng::new(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x0BAD_5EED);
        let preset = preset.unwrap_or(if chance(&mut rng, 0.5) { Preset::Lab } else { Preset::Field });
        let lab = preset == Preset::Lab;
        let mut c = SceneConfig::preset(preset, seed);
        c.vertical_baseline = chance(&mut rng, VERTICAL_SHARE);
        c.raw = chance(&mut rng, 0.35);

        // Conductor: bare stranded, or ice (circular or eccentric), perhaps with icicles.
        let bare = chance(&mut rng, 0.2);
        c.diameter_m = if bare { rng.range(0.020, 0.040) } else { log_range(&mut rng, 0.020, 0.120) };
        c.distance_m = if lab { rng.range(0.6, 2.5) } else { log_range(&mut rng, 3.0, 15.0) };
        let sizes: &[(u32, u32)] = if lab { &[(640, 480), (800, 600), (1024, 768), (1280, 960)] } else { &[(1280, 720), (1600, 900), (1920, 1080)] };
        let (w, h) = sizes[pick(&mut rng, &vec![1.0; sizes.len()])];
        (c.width, c.height) = (w, h);
        let mut f = if lab {
            let hfov = rng.range(35.0f64, 65.0).to_radians();
            f64::from(w) / (2.0 * (hfov / 2.0).tan())
        } else {
            log_range(&mut rng, 1400.0, 5000.0)
        };

        // Pose: yaw (the line recedes), tilt in the image, vertical offset.
        c.yaw_deg = rng.range(-20.0, 20.0);
        c.tilt_deg = rng.range(-8.0, 8.0);
        c.shape.axis_offset_frac = rng.range(-0.3, 0.3);

        let (sh, lk) = (&mut c.shape, &mut c.look);
        if bare {
            sh.section = SectionKind::Stranded;
            sh.strands = ((c.diameter_m * 1000.0 * 0.55).round() as i64 + pick(&mut rng, &[1.0; 5]) as i64 - 2).clamp(10, 30) as u32;
            sh.lay_ratio = rng.range(10.0, 16.0);
            c.ice_albedo = rng.range(0.35, 0.7);
            c.ice_texture_contrast = rng.range(0.0, 0.08);
            lk.specular = rng.range(0.1, 0.5);
            lk.shininess = rng.range(10.0, 60.0);
            lk.body_tint = [0.92, 0.94, 0.96];
        } else {
            if chance(&mut rng, 0.35) {
                sh.section = SectionKind::Ellipse;
                sh.ellipse_ratio = rng.range(0.65, 0.95);
                sh.ellipse_angle_deg = rng.range(0.0, 180.0);
                sh.eccentricity = rng.uniform();
            }
            if chance(&mut rng, 0.2) {
                sh.icicles_per_m = if lab { rng.range(8.0, 30.0) } else { rng.range(4.0, 20.0) };
                sh.icicle_length_m = if lab { rng.range(0.015, 0.08) } else { rng.range(0.03, 0.15) };
            }
            c.ice_albedo = rng.range(0.55, 0.98);
            lk.body_tint = [rng.range(0.93, 0.97), rng.range(0.97, 0.99), 1.0];
            match pick(&mut rng, &[0.3, 0.25, 0.2, 0.25]) {
                0 => {
                    lk.ice_anisotropy = rng.range(4.0, 20.0);
                    c.ice_texture_contrast = rng.range(0.15, 0.5);
                }
                1 => {
                    lk.ice_bump = rng.range(0.15, 0.5);
                    c.ice_texture_contrast = rng.range(0.1, 0.35);
                }
                2 => {
                    c.ice_texture_contrast = rng.range(0.0, 0.03);
                    lk.specular = rng.range(0.2, 0.6);
                    lk.shininess = rng.range(20.0, 120.0);
                }
                _ => {
                    lk.ice_anisotropy = rng.range(1.0, 2.5);
                    c.ice_texture_contrast = rng.range(0.12, 0.45);
                }
            }
        }
        // The narrowest width the section can show decides the focal length's floor.
        let narrowest = c.diameter_m * if sh.section == SectionKind::Ellipse { sh.ellipse_ratio } else { 1.0 };
        f = f.max(MIN_WIDTH_PX * c.distance_m / narrowest).min(0.25 * f64::from(h) * c.distance_m / c.diameter_m);
        c.focal_px = f;
        let b = if lab { rng.range(0.05, 0.25) } else { rng.range(0.15, 0.8) };
        let (d_lo, d_hi) = (MIN_DISPARITY_PX, 0.35 * f64::from(if c.vertical_baseline { h } else { w }));
        c.baseline_m = b.clamp(d_lo * c.distance_m / f, (d_hi * c.distance_m / f).max(d_lo * c.distance_m / f));
        c.ice_texture_scale = log_range(&mut rng, 20.0, 200.0);
        lk.ice_octaves = 3 + pick(&mut rng, &[1.0; 4]) as u32;
        lk.ice_persistence = rng.range(0.5, 0.75);

        // Light from above, from the cameras' side in 70 % of scenes (else from behind the line).
        let az = if chance(&mut rng, 0.7) { rng.range(TAU / 2.0, TAU) } else { rng.range(0.0, TAU / 2.0) };
        let el = rng.range(10.0f64, 80.0).to_radians();
        c.light_dir = [el.cos() * az.cos(), -el.sin(), el.cos() * az.sin()];
        c.ambient = rng.range(0.15, 0.6);
        c.diffuse = rng.range(0.4, 0.8);

        // Sky and background.
        c.sky_level = rng.range(0.45, 1.0);
        lk.sky_gradient = rng.range(-0.1, 0.3);
        c.sky_texture = rng.range(0.0, 0.06);
        if chance(&mut rng, 0.4) {
            lk.clouds = rng.range(0.05, 0.3);
            lk.cloud_scale = rng.range(1.5, 6.0);
        }
        let z = c.distance_m;
        let (kind, wall_z) = if lab {
            match pick(&mut rng, &[0.45, 0.35, 0.2]) {
                0 => (Background::Sky, z + 1.0),
                1 => (Background::Wall, z + rng.range(0.3, 3.0)),
                _ => (Background::Trees, z + rng.range(1.0, 8.0)),
            }
        } else {
            match pick(&mut rng, &[0.35, 0.25, 0.15, 0.25]) {
                0 => (Background::Sky, z + 40.0),
                1 => (Background::Wall, z + rng.range(20.0, 200.0)),
                2 => (Background::Wall, z + rng.range(1.0, 10.0)),
                _ => (Background::Trees, z + rng.range(3.0, 60.0)),
            }
        };
        (c.background, c.wall_z_m) = (kind, wall_z);
        lk.wall_level = rng.range(0.2, 0.7);
        lk.wall_contrast = rng.range(0.1, 0.45);
        lk.wall_scale_per_m = log_range(&mut rng, 0.5, 6.0);
        sh.tree_cover = rng.range(0.3, 0.8);

        // A member crossing in front.
        if chance(&mut rng, 0.15) {
            let half_view_m = z * f64::from(w) / 2.0 / f;
            sh.occluder = Some(OccluderConfig {
                depth_m: z * rng.range(0.3, 0.75),
                diameter_m: if lab { rng.range(0.008, 0.04) } else { rng.range(0.03, 0.12) },
                angle_deg: rng.range(35.0, 90.0) * if chance(&mut rng, 0.5) { 1.0 } else { -1.0 },
                along_m: rng.range(-0.3, 0.3) * half_view_m,
            });
            lk.occluder_albedo = rng.range(0.2, 0.7);
        }

        // Camera response, weather.
        c.gain = log_range(&mut rng, 0.3, 1.3);
        lk.gamma = if chance(&mut rng, 0.45) { rng.range(1.4, 2.2) } else { 1.0 };
        c.noise_sigma = rng.range(0.5, 7.0);
        c.blur_sigma = if chance(&mut rng, 0.5) { rng.range(0.3, 1.8) } else { 0.0 };
        lk.jpeg_quality = if chance(&mut rng, 0.4) { rng.range(45.0, 95.0) as u8 } else { 0 };
        c.fog_density = match (lab, chance(&mut rng, if lab { 0.1 } else { 0.35 })) {
            (true, true) => rng.range(0.02, 0.15),
            (false, true) => rng.range(0.005, 0.08),
            _ => 0.0,
        };
        lk.fog_level = rng.range(0.6, 0.95);
        c.snow_flakes = if chance(&mut rng, 0.2) { rng.range(20.0, 150.0) as u32 } else { 0 };

        // Clear glaze over the bare conductor, on an ice shell with room for it: drawn from a
        // stream of its own, so that every other parameter of a seed stays what it was.
        let mut glaze = Rng::new(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x0C1E_A2B1);
        let narrowest = c.diameter_m * if c.shape.section == SectionKind::Ellipse { c.shape.ellipse_ratio } else { 1.0 };
        if c.shape.section != SectionKind::Stranded && narrowest >= MIN_GLAZE_DIAMETER_M && chance(&mut glaze, GLAZE_SHARE) {
            c.look.glaze_clarity = glaze.range(0.6, 1.0);
        }
        c
    }
}

/// A one-line summary of what a scene holds (for tables and logs).
pub fn describe(c: &SceneConfig) -> String {
    let (sh, lk) = (&c.shape, &c.look);
    let mut parts = vec![
        format!("{:?}", c.preset).to_lowercase(),
        if c.vertical_baseline { "vertical".into() } else { "horizontal".into() },
        format!("f {:.0} px", c.focal_px),
        format!("B {:.3} m", c.baseline_m),
        format!("{:?}", sh.section).to_lowercase(),
        format!("{:?} bg", c.background).to_lowercase(),
    ];
    if c.raw {
        parts.push("raw".into());
    }
    if sh.icicles_per_m > 0.0 {
        parts.push(format!("icicles {:.0}/m", sh.icicles_per_m));
    }
    if sh.occluder.is_some() {
        parts.push("occluder".into());
    }
    if lk.ice_anisotropy > 3.0 {
        parts.push("streaks".into());
    }
    if lk.ice_bump > 0.0 {
        parts.push("bumps".into());
    }
    if c.ice_texture_contrast < 0.04 {
        parts.push("smooth".into());
    }
    if lk.glaze_clarity > 0.0 {
        parts.push(format!("clear glaze {:.2}", lk.glaze_clarity));
    }
    if c.fog_density > 0.0 {
        parts.push(format!("fog {:.3}", c.fog_density));
    }
    if c.snow_flakes > 0 {
        parts.push(format!("snow {}", c.snow_flakes));
    }
    if c.blur_sigma > 0.0 {
        parts.push(format!("blur {:.1}", c.blur_sigma));
    }
    if lk.jpeg_quality > 0 {
        parts.push(format!("jpeg {}", lk.jpeg_quality));
    }
    parts.push(format!("gain {:.2}", c.gain));
    parts.join(", ")
}
