//! The ray tracer: supersampled silhouette, shaded textured ice, backdrop, fog, gain, flakes, noise.

use super::config::SceneConfig;
use super::texture::{fractal3, Rng};
use super::body::{self, Part};
use super::truth::{Background, Eye, Hit, Truth};
use nalgebra::{Point3, Vector3};

/// Linear RGB radiance of what a unit ray from `o` along `d` sees, each channel nominally in
/// [0, 1], and its coverage by the conductor (1 or 0).
fn shade(cfg: &SceneConfig, truth: &Truth, o: &Point3<f64>, d: &Vector3<f64>) -> ([f64; 3], f64) {
    let seed = cfg.seed;
    let look = &cfg.look;
    let light = Vector3::from(cfg.light_dir).normalize();
    // Today's scenes take the original path (same floating-point operations, same pixels).
    let mut on_body = true;
    let (hit, normal) = if truth.is_plain() {
        let hit = truth.trace_ray(o, d);
        let n = match hit {
            Hit::Conductor(p) => Some(truth.normal(&p)),
            _ => None,
        };
        (hit, n)
    } else {
        match truth.hit_foreground(o, d) {
            Some(h) => {
                let p = o + d * h.t;
                on_body = h.part == Part::Body;
                (if h.part == Part::Occluder { Hit::Occluder(p) } else { Hit::Conductor(p) }, Some(h.normal))
            }
            None => (truth.background_hit(o, d), None),
        }
    };
    let (rgb, depth, cov) = match hit {
        Hit::Conductor(p) => {
            let n = normal.unwrap_or_else(|| truth.normal(&p));
            let f = cfg.ice_texture_scale;
            let q = texture_point(truth, &p, look.ice_anisotropy);
            let n = if look.ice_bump > 0.0 { bumped(seed, &n, q, f, look.ice_bump) } else { n };
            let lambert = cfg.ambient + cfg.diffuse * n.dot(&light).max(0.0);
            let tex = 1.0 + cfg.ice_texture_contrast * fractal3(seed, q, f, look.ice_octaves, look.ice_persistence);
            let mut v = cfg.ice_albedo * lambert * tex;
            if look.specular > 0.0 {
                let h = (light - d).normalize();
                v += look.specular * n.dot(&h).max(0.0).powf(look.shininess);
            }
            let tint = look.body_tint;
            let opaque = [v * tint[0], v * tint[1], v * tint[2]];
            let rgb = if look.glaze_clarity > 0.0 && on_body { glaze(cfg, truth, d, &p, &normal.unwrap_or_else(|| truth.normal(&p)), opaque) } else { opaque };
            (rgb, (p - o).norm(), 1.0)
        }
        Hit::Occluder(p) => {
            let n = normal.unwrap_or_else(|| Vector3::new(0.0, 0.0, -1.0));
            let lambert = cfg.ambient + cfg.diffuse * n.dot(&light).max(0.0);
            let tex = 1.0 + 0.15 * fractal3(seed.wrapping_add(404), [p.x, p.y, p.z], 8.0, 4, 0.6);
            let v = look.occluder_albedo * lambert * tex;
            ([v * 0.97, v, v * 1.02], (p - o).norm(), 0.0)
        }
        other => {
            let (rgb, depth) = background_rgb(cfg, other, o);
            (rgb, depth, 0.0)
        }
    };
    if cfg.fog_density <= 0.0 {
        return (rgb, cov);
    }
    let keep = (-cfg.fog_density * depth).exp();
    let fog = look.fog_level;
    ([rgb[0] * keep + fog * (1.0 - keep), rgb[1] * keep + fog * (1.0 - keep), rgb[2] * keep + fog * (1.0 - keep)], cov)
}

/// Linear RGB and depth of what a ray that missed the foreground sees (`hit` from
/// [`Truth::background_hit`]); `o` is the ray's origin.
fn background_rgb(cfg: &SceneConfig, hit: Hit, o: &Point3<f64>) -> ([f64; 3], f64) {
    let seed = cfg.seed;
    let look = &cfg.look;
    match hit {
        Hit::Wall(p) if cfg.background == Background::Trees => {
            let t = fractal3(seed.wrapping_add(707), [p.x, p.y, 0.0], 9.0, 4, 0.6);
            let v = (0.16 + 0.12 * t).clamp(0.01, 1.0) * (0.5 + cfg.sky_level * 0.5);
            ([v * 0.55, v, v * 0.4], (p - o).norm())
        }
        Hit::Wall(p) => {
            let t = fractal3(seed.wrapping_add(101), [p.x, p.y, 0.0], look.wall_scale_per_m, 7, 0.65);
            let g = fractal3(seed.wrapping_add(202), [p.x, p.y, 0.0], 0.3, 3, 0.5);
            let v = (look.wall_level + look.wall_contrast * t).clamp(0.02, 1.0);
            ([v * (0.85 + 0.2 * g), v * (1.0 + 0.1 * g), v * 0.8], (p - o).norm())
        }
        Hit::Sky(d) => {
            let t = fractal3(seed.wrapping_add(303), [d.x * 8.0, d.y * 8.0, d.z * 8.0], 1.0, 4, 0.6);
            let mut v = cfg.sky_level * (1.0 - look.sky_gradient * d.y) * (1.0 + cfg.sky_texture * t);
            if look.clouds > 0.0 {
                let k = look.cloud_scale;
                v *= 1.0 + look.clouds * fractal3(seed.wrapping_add(505), [d.x * k, d.y * k, d.z * k], 1.0, 5, 0.55);
            }
            ([v * 0.97, v * 0.99, v], f64::INFINITY)
        }
        // Not background: shaded by the caller.
        Hit::Conductor(p) | Hit::Occluder(p) => ([0.0; 3], (p - o).norm()),
    }
}

/// Refractive index of ice.
pub const ICE_INDEX: f64 = 1.31;

/// Diameter of the bare conductor inside clear glaze (m): ACSR Drake, the measurement's default.
pub const CORE_DIAMETER_M: f64 = 0.0281;

/// Fresnel reflectance of unpolarised light meeting ice from air (or air from ice) at
/// incidence cosine `cos_i` (Schlick's approximation).
fn fresnel(cos_i: f64) -> f64 {
    let r0 = ((ICE_INDEX - 1.0) / (ICE_INDEX + 1.0)).powi(2);
    r0 + (1.0 - r0) * (1.0 - cos_i.clamp(0.0, 1.0)).powi(5)
}

/// The direction of `d` refracted at a surface of normal `n` (facing against `d`) with index
/// ratio `eta` = n_from / n_to; `None` at total internal reflection.
fn refract(d: &Vector3<f64>, n: &Vector3<f64>, eta: f64) -> Option<Vector3<f64>> {
    let cos_i = -d.dot(n);
    let k = 1.0 - eta * eta * (1.0 - cos_i * cos_i);
    (k >= 0.0).then(|| (d * eta + n * (eta * cos_i - k.sqrt())).normalize())
}

/// What a ray meeting clear glaze at `p` (outward normal `n`) sees: the sky or wall mirrored in
/// its surface (Fresnel) and, through the ice, the bare stranded conductor inside or, refracted
/// twice, the background behind; `opaque` is the ice's own diffuse shading, mixed in where the
/// glaze is not clear (`glaze_clarity` < 1: bubbles and frost scatter).
fn glaze(cfg: &SceneConfig, truth: &Truth, d: &Vector3<f64>, p: &Point3<f64>, n: &Vector3<f64>, opaque: [f64; 3]) -> [f64; 3] {
    let clarity = cfg.look.glaze_clarity;
    let cos_i = -d.dot(n);
    let r = fresnel(cos_i);
    let mirror = d + n * (2.0 * cos_i);
    let (reflected, _) = background_rgb(cfg, truth.background_hit(p, &mirror), p);
    let body = truth.body();
    let core_r = 0.5 * CORE_DIAMETER_M;
    let mut seen = [0.0; 3];
    if let Some(mut dir) = refract(d, n, 1.0 / ICE_INDEX) {
        let mut at = *p;
        // Inside the ice: the core, or the far side of the shell (a total internal reflection
        // there sends the ray on inside, twice at most).
        for _ in 0..3 {
            if let Some((t, _)) = body::cylinder_interval(&at, &dir, &truth.axis_point, &truth.axis_dir, core_r).filter(|&(t, _)| t > 1e-9) {
                seen = core_rgb(cfg, truth, &(at + dir * t));
                break;
            }
            let Some((t, out_n)) = body.exit(&at, &dir) else { break };
            at += dir * t;
            match refract(&dir, &(-out_n), ICE_INDEX) {
                Some(out) => {
                    seen = background_rgb(cfg, truth.background_hit(&at, &out), &at).0;
                    break;
                }
                None => dir = dir - out_n * (2.0 * dir.dot(&out_n)),
            }
        }
    }
    let mut out = [0.0; 3];
    for c in 0..3 {
        out[c] = r * reflected[c] + (1.0 - r) * (clarity * seen[c] + (1.0 - clarity) * opaque[c]);
    }
    out
}

/// A bare stranded conductor's surface at `q` seen through the ice: weathered aluminium,
/// Lambert-lit (the light's own refraction left out), with the outer layer's helical wires.
fn core_rgb(cfg: &SceneConfig, truth: &Truth, q: &Point3<f64>) -> [f64; 3] {
    let a = truth.axis_dir;
    let (u, v) = body::basis(&a);
    let w = q - truth.axis_point;
    let radial = (w - a * w.dot(&a)).normalize();
    let phi = radial.dot(&v).atan2(radial.dot(&u));
    let wires = 26.0;
    let lay = 12.0 * CORE_DIAMETER_M;
    let strand = 0.75 + 0.25 * (wires * phi - std::f64::consts::TAU * wires * w.dot(&a) / lay).cos();
    let light = Vector3::from(cfg.light_dir).normalize();
    let lambert = cfg.ambient + cfg.diffuse * radial.dot(&light).max(0.0);
    let v = 0.4 * lambert * strand;
    [v * 0.95, v * 0.97, v]
}

/// Where the ice texture is looked up: the surface point, stretched along the axis for streaks.
fn texture_point(truth: &Truth, p: &Point3<f64>, anisotropy: f64) -> [f64; 3] {
    if anisotropy == 1.0 {
        return [p.x, p.y, p.z];
    }
    let a = truth.axis_dir;
    let q = p - a * ((1.0 - 1.0 / anisotropy) * (p - truth.axis_point).dot(&a));
    [q.x, q.y, q.z]
}

/// A normal tilted by a smooth noise vector (bumps on the ice).
fn bumped(seed: u64, n: &Vector3<f64>, q: [f64; 3], f: f64, amount: f64) -> Vector3<f64> {
    let b = |k: u64| fractal3(seed.wrapping_add(k), q, f * 0.5, 3, 0.5);
    let tilt = Vector3::new(b(11), b(12), b(13));
    let tangential = tilt - n * tilt.dot(n);
    let m = n + tangential * (amount * 2.0);
    if m.dot(n) > 0.05 {
        m.normalize()
    } else {
        *n
    }
}

/// One image in linear float RGB (row-major, 3 per pixel) plus the conductor coverage per pixel.
pub struct Linear {
    /// Radiance, 3 floats per pixel (R, G, B).
    pub rgb: Vec<f32>,
    /// Fraction of each pixel covered by the conductor (0..1).
    pub coverage: Vec<f32>,
}

/// Renders one camera's view, supersampling pixels the silhouette crosses.
pub fn render_eye(cfg: &SceneConfig, truth: &Truth, eye: Eye) -> Linear {
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let mut rgb = vec![0f32; w * h * 3];
    let mut coverage = vec![0f32; w * h];
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).clamp(1, 8);
    let rows_per = h.div_ceil(threads);
    std::thread::scope(|s| {
        for (chunk, (rgb_chunk, cov_chunk)) in rgb.chunks_mut(rows_per * w * 3).zip(coverage.chunks_mut(rows_per * w)).enumerate() {
            s.spawn(move || render_rows(cfg, truth, eye, chunk * rows_per, rgb_chunk, cov_chunk));
        }
    });
    Linear { rgb, coverage }
}

fn render_rows(cfg: &SceneConfig, truth: &Truth, eye: Eye, y0: usize, rgb: &mut [f32], cov: &mut [f32]) {
    let w = cfg.width as usize;
    let rows = cov.len() / w;
    // Conductor hit at the pixel corners (u ± 0.5, v ± 0.5): a pixel whose corners disagree is
    // crossed by the silhouette and gets the dense supersampling.
    let corner = |u: usize, v: usize| {
        let (o, d) = truth.ray(eye, u as f64 - 0.5, v as f64 - 0.5);
        if truth.is_plain() {
            truth.hit_cylinder(&o, &d).is_some()
        } else {
            truth.hit_foreground(&o, &d).is_some()
        }
    };
    let mut above: Vec<bool> = (0..=w).map(|u| corner(u, y0)).collect();
    let mut below = vec![false; w + 1];
    for r in 0..rows {
        let v = y0 + r;
        for (u, b) in below.iter_mut().enumerate() {
            *b = corner(u, v + 1);
        }
        for u in 0..w {
            let c = [above[u], above[u + 1], below[u], below[u + 1]];
            let edge = c.iter().any(|&x| x != c[0]);
            let n = if edge { cfg.edge_supersample as usize } else { 2 };
            let mut acc = [0.0f64; 3];
            let mut acc_cov = 0.0;
            for sy in 0..n {
                for sx in 0..n {
                    let pu = u as f64 - 0.5 + (sx as f64 + 0.5) / n as f64;
                    let pv = v as f64 - 0.5 + (sy as f64 + 0.5) / n as f64;
                    let (o, d) = truth.ray(eye, pu, pv);
                    let (c, k) = shade(cfg, truth, &o, &d);
                    acc[0] += c[0];
                    acc[1] += c[1];
                    acc[2] += c[2];
                    acc_cov += k;
                }
            }
            let inv = 1.0 / (n * n) as f64;
            let i = r * w + u;
            rgb[i * 3] = (acc[0] * inv) as f32;
            rgb[i * 3 + 1] = (acc[1] * inv) as f32;
            rgb[i * 3 + 2] = (acc[2] * inv) as f32;
            cov[i] = (acc_cov * inv) as f32;
        }
        std::mem::swap(&mut above, &mut below);
    }
}

/// Draws soft snow flakes at random places (a different draw per camera).
pub fn add_flakes(img: &mut Linear, w: usize, h: usize, count: u32, rng: &mut Rng) {
    for _ in 0..count {
        let (cx, cy) = (rng.range(0.0, w as f64), rng.range(0.0, h as f64));
        let radius = rng.range(1.0, 3.5);
        let level = rng.range(0.93, 1.0);
        let r = radius.ceil() as i64 + 1;
        for y in (cy as i64 - r).max(0)..(cy as i64 + r + 1).min(h as i64) {
            for x in (cx as i64 - r).max(0)..(cx as i64 + r + 1).min(w as i64) {
                let d = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt();
                let a = (radius + 0.5 - d).clamp(0.0, 1.0) as f32;
                if a > 0.0 {
                    let i = (y as usize * w + x as usize) * 3;
                    for c in 0..3 {
                        img.rgb[i + c] = img.rgb[i + c] * (1.0 - a) + level as f32 * a;
                    }
                }
            }
        }
    }
}

/// Applies gain, the display gamma and sensor noise and quantises to 8-bit BGR.
pub fn to_bgr8(img: &Linear, gain: f64, gamma: f64, noise_sigma: f64, rng: &mut Rng) -> Vec<u8> {
    let mut out = vec![0u8; img.rgb.len()];
    for (px, o) in img.rgb.chunks_exact(3).zip(out.chunks_exact_mut(3)) {
        for (c, &src) in [2usize, 1, 0].iter().enumerate() {
            let lin = px[src] as f64 * gain;
            let encoded = if gamma == 1.0 { lin * 255.0 } else { lin.max(0.0).powf(1.0 / gamma) * 255.0 };
            let v = encoded + noise_sigma * rng.normal();
            o[c] = v.round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{geometry, Preset};

    /// Clear glaze shows the bare conductor magnified: a ray that passes the axis at 0.8 n·r,
    /// beyond the core's own radius r, still meets it through the ice, and one at 1.2 n·r (inside
    /// the ice's outline) sees the sky behind; opaque ice shows its own shading on both.
    #[test]
    fn clear_glaze_magnifies_the_core_by_the_index_of_ice() {
        let mut cfg = SceneConfig::preset(Preset::Lab, 5);
        (cfg.diameter_m, cfg.yaw_deg, cfg.tilt_deg, cfg.background) = (0.09, 0.0, 0.0, Background::Sky);
        cfg.look.glaze_clarity = 1.0;
        let truth = geometry(&cfg).expect("geometry");
        let a = truth.axis_dir;
        let view = (truth.axis_point.coords - a * truth.axis_point.coords.dot(&a)).normalize();
        let across = a.cross(&view).normalize();
        let ray = |k: f64| (truth.axis_point + across * k - Point3::origin()).normalize();
        let o = Point3::origin();
        let (sky, _) = shade(&cfg, &truth, &o, &ray(0.2));
        let nr = ICE_INDEX * CORE_DIAMETER_M / 2.0;
        assert!(0.8 * nr > CORE_DIAMETER_M / 2.0 && 1.2 * nr < cfg.diameter_m / 2.0);
        let grey = |c: [f64; 3]| (c[0] + c[1] + c[2]) / 3.0;
        let (core, cov) = shade(&cfg, &truth, &o, &ray(0.8 * nr));
        let (through, cov2) = shade(&cfg, &truth, &o, &ray(1.2 * nr));
        assert_eq!((cov, cov2), (1.0, 1.0), "both rays meet the ice");
        assert!(grey(core) < 0.6 * grey(sky), "the core, magnified: {core:?} against the sky {sky:?}");
        assert!((grey(through) - grey(sky)).abs() < 0.15 * grey(sky), "the sky through the ice: {through:?} against {sky:?}");
        cfg.look.glaze_clarity = 0.0;
        let (opaque, _) = shade(&cfg, &truth, &o, &ray(1.2 * nr));
        assert!((grey(opaque) - grey(through)).abs() > 1e-3, "opaque ice is shaded, not seen through");
    }
}
