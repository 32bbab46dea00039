//! Turns a configuration's shape parameters into exact geometry: the section, icicles hung from
//! the shell's lowest line, the crossing member, the tree line.

use super::body::{Icicle, Occluder, Section, Trees};
use super::config::SceneConfig;
use super::extras::SectionKind;
use super::texture::Rng;
use super::truth::{Background, Truth};
use nalgebra::{Point3, Vector3};
use std::f64::consts::{PI, TAU};

/// Radius of the bare conductor an ice shell is centred around (m): ACSR Drake, 28.1 mm.
const BARE_RADIUS_M: f64 = 0.01405;

/// Most icicles placed on one scene (the ray tracer looks them up by axial coordinate).
const MAX_ICICLES: usize = 600;

/// Fills `section`, `icicles`, `occluders` and `trees` of a truth built from `cfg`. Draws from
/// its own stream of the seed, so scenes without these extras see the same draws as before.
pub fn place_extras(cfg: &SceneConfig, t: &mut Truth) {
    let sh = &cfg.shape;
    let mut rng = Rng::new(cfg.seed ^ 0x1CE5_1C1E_5EED_0001);
    let d = cfg.diameter_m;
    t.section = match sh.section {
        SectionKind::Circle => Section::Circle,
        SectionKind::Ellipse => {
            let a = d / 2.0;
            let b = a * sh.ellipse_ratio;
            let off = (b - BARE_RADIUS_M).max(0.0) * sh.eccentricity;
            let dir = rng.range(0.0, TAU);
            Section::Ellipse { semi_major_m: a, semi_minor_m: b, angle_rad: sh.ellipse_angle_deg.to_radians(), offset_m: [off * dir.cos(), off * dir.sin()] }
        }
        SectionKind::Stranded => {
            // Touching wires: layer radius · sin(π/n) = wire radius, overall radius their sum.
            let sn = (PI / sh.strands as f64).sin();
            let wire = d / 2.0 * sn / (1.0 + sn);
            Section::Stranded { strands: sh.strands, wire_radius_m: wire, layer_radius_m: d / 2.0 - wire, lay_m: sh.lay_ratio * d, phase_rad: rng.range(0.0, TAU) }
        }
    };
    if sh.icicles_per_m > 0.0 && sh.section != SectionKind::Stranded {
        t.icicles = icicles(cfg, t, &mut rng);
    }
    if let Some(o) = &sh.occluder {
        let p = t.axis_point + t.axis_dir * o.along_m;
        let q = p * (o.depth_m / p.z);
        let img = nalgebra::Vector2::new(t.axis_dir.x, t.axis_dir.y).normalize();
        let (c, s) = (o.angle_deg.to_radians().cos(), o.angle_deg.to_radians().sin());
        let dir = Vector3::new(img.x * c - img.y * s, img.x * s + img.y * c, 0.0).normalize();
        t.occluders = vec![Occluder { point: [q.x, q.y, q.z], dir: [dir.x, dir.y, dir.z], radius_m: o.diameter_m / 2.0 }];
    }
    if cfg.background == Background::Trees {
        t.trees = Some(Trees { seed: cfg.seed.wrapping_add(606), threshold: (0.5 - sh.tree_cover) * 0.6, scale_per_m: 1.2 });
    }
}

/// Icicles at random spacing along the visible length, each hung straight down from the shell's
/// lowest line with its base one base radius inside the shell (so no base disc shows).
fn icicles(cfg: &SceneConfig, t: &Truth, rng: &mut Rng) -> Vec<Icicle> {
    let sh = &cfg.shape;
    let body = t.body();
    // Smallest radius of curvature of the shell: the base disc must fit inside it.
    let curvature_r = match t.section {
        Section::Ellipse { semi_major_m, semi_minor_m, .. } => semi_minor_m * semi_minor_m / semi_major_m,
        _ => cfg.diameter_m / 2.0,
    };
    let cos_yaw = t.axis_dir.x.hypot(t.axis_dir.y).max(0.3);
    let half_span = 1.5 * cfg.distance_m * f64::from(cfg.width.max(cfg.height)) / 2.0 / cfg.focal_px / cos_yaw;
    let mut out = Vec::new();
    let mut s = -half_span + rng.range(0.0, 1.0) / sh.icicles_per_m;
    while s < half_span && out.len() < MAX_ICICLES {
        let length = sh.icicle_length_m * rng.range(0.2, 1.0);
        let radius = (length * rng.range(0.12, 0.25)).min(0.3 * curvature_r);
        let bottom: Point3<f64> = body.bottom(s);
        let base = bottom - Vector3::new(0.0, radius, 0.0);
        out.push(Icicle { base: [base.x, base.y, base.z], radius_m: radius, length_m: length + radius });
        s += rng.range(0.4, 1.6) / sh.icicles_per_m;
    }
    out
}
