//! The new geometry against its own truth: ray hits on the surfaces they claim, the section's
//! width across the view against a scan of parallel rays, icicles below the shell, the member
//! in front, correspondences on the same surface point, and the random draws' ranges.

use super::body::{Part, Section};
use super::{geometry, Hit, Preset, SceneConfig, SectionKind};
use crate::synth::truth::Eye;
use nalgebra::{Point3, Vector3};

fn config(section: SectionKind) -> SceneConfig {
    let mut c = SceneConfig::preset(Preset::Lab, 5);
    c.shape.section = section;
    c.shape.ellipse_ratio = 0.7;
    c.shape.ellipse_angle_deg = 30.0;
    c.shape.eccentricity = 0.6;
    c.diameter_m = if section == SectionKind::Stranded { 0.0281 } else { 0.09 };
    c.yaw_deg = 7.0;
    c
}

/// Width of the body across direction `n` (unit, perpendicular to the axis and to `view`), from
/// rays parallel to `view` at axial coordinate `s`: the interval of offsets whose ray hits.
fn scanned_width(t: &super::Truth, view: &Vector3<f64>, n: &Vector3<f64>, s: f64) -> f64 {
    let centre = t.axis_point + t.axis_dir * s;
    let hits = |k: f64| {
        let o = centre - view * 10.0 + n * k;
        t.body().hit(&o, view).is_some()
    };
    let bisect = |mut inside: f64, mut outside: f64| {
        for _ in 0..60 {
            let m = 0.5 * (inside + outside);
            if hits(m) {
                inside = m;
            } else {
                outside = m;
            }
        }
        0.5 * (inside + outside)
    };
    // Any offset inside: the section's centre region.
    let start = (-200..=200).map(|i| i as f64 * t.diameter_m / 400.0).find(|&k| hits(k)).unwrap_or(0.0);
    bisect(start, start + t.diameter_m * 2.0) - bisect(start, start - t.diameter_m * 2.0)
}

fn view_frame(t: &super::Truth, camera: &Point3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let w = t.axis_point - camera;
    let view = (w - t.axis_dir * w.dot(&t.axis_dir)).normalize();
    (view, t.axis_dir.cross(&view).normalize())
}

#[test]
fn ellipse_width_across_the_view_matches_a_scan_of_parallel_rays() {
    let t = geometry(&config(SectionKind::Ellipse)).expect("geometry");
    assert!(matches!(t.section, Section::Ellipse { .. }));
    let (l, r) = t.extents_m();
    for (camera, extent) in [(Point3::origin(), l), (t.right_centre(), r)] {
        let (view, n) = view_frame(&t, &camera);
        let scanned = scanned_width(&t, &view, &n, 0.0);
        assert!((scanned - extent).abs() < 1e-9, "scan {scanned} vs extent {extent}");
    }
    // Between the minor and the major axis, and the area-equivalent diameter is √(ab)·2.
    assert!(l > 0.09 * 0.7 && l < 0.09, "extent {l}");
    assert!((t.area_equivalent_diameter_m() - 0.09 * 0.7f64.sqrt()).abs() < 1e-12);
}

#[test]
fn ellipse_hits_lie_on_the_shell_with_normals_across_it() {
    let t = geometry(&config(SectionKind::Ellipse)).expect("geometry");
    let Section::Ellipse { semi_major_m: a, semi_minor_m: b, angle_rad, offset_m } = t.section else { panic!("not an ellipse") };
    let (u, v) = super::body::basis(&t.axis_dir);
    let mut n_hits = 0;
    for row in (0..t.height).step_by(3) {
        let (o, d) = t.ray(Eye::Left, 640.0, row as f64);
        let Some((dist, normal)) = t.body().hit(&o, &d) else { continue };
        n_hits += 1;
        let w = (o + d * dist) - t.axis_point;
        let (x, y) = (w.dot(&u) - offset_m[0], w.dot(&v) - offset_m[1]);
        let (xr, yr) = (x * angle_rad.cos() + y * angle_rad.sin(), -x * angle_rad.sin() + y * angle_rad.cos());
        assert!(((xr / a).powi(2) + (yr / b).powi(2) - 1.0).abs() < 1e-9);
        assert!(normal.dot(&t.axis_dir).abs() < 1e-12 && normal.dot(&d) < 0.0, "normal {normal} faces away");
    }
    assert!(n_hits > 10, "{n_hits} rows hit");
}

#[test]
fn stranded_width_averaged_along_the_lay_matches_a_scan() {
    let t = geometry(&config(SectionKind::Stranded)).expect("geometry");
    let Section::Stranded { strands, lay_m, wire_radius_m, layer_radius_m, .. } = t.section else { panic!("not stranded") };
    assert!((2.0 * (wire_radius_m + layer_radius_m) - 0.0281).abs() < 1e-12);
    let (view, n) = view_frame(&t, &Point3::origin());
    // One period of the outline is lay / strands long.
    let samples = 64;
    let mean: f64 = (0..samples).map(|i| scanned_width(&t, &view, &n, lay_m / strands as f64 * (i as f64 + 0.5) / samples as f64)).sum::<f64>() / samples as f64;
    let extent = t.body().extent_m(&Point3::origin());
    assert!((mean - extent).abs() < 2e-6, "scanned mean {mean} vs extent {extent}");
    assert!(extent < 0.0281 && extent > 0.0281 * 0.97, "extent {extent}");
}

#[test]
fn icicles_hang_below_the_shell_and_are_hit_where_they_are() {
    let mut c = config(SectionKind::Circle);
    c.shape.icicles_per_m = 20.0;
    c.shape.icicle_length_m = 0.06;
    let t = geometry(&c).expect("geometry");
    assert!(t.icicles.len() > 20, "{} icicles", t.icicles.len());
    let s_of = |i: &super::Icicle| (Point3::from(i.base) - t.axis_point).dot(&t.axis_dir);
    assert!(t.icicles.windows(2).all(|w| s_of(&w[0]) < s_of(&w[1])), "sorted by axial coordinate");
    let mut hit = 0;
    for ic in &t.icicles {
        // The base lies inside the shell; a point just above the tip is on the icicle's axis.
        let base = Point3::from(ic.base);
        let w = base - t.axis_point;
        assert!((w - t.axis_dir * w.dot(&t.axis_dir)).norm() < t.diameter_m / 2.0);
        let target = base + Vector3::new(0.0, ic.length_m * 0.7, 0.0);
        let d = target.coords.normalize();
        if let Some(h) = t.hit_foreground(&Point3::origin(), &d) {
            if h.part == Part::Icicle {
                hit += 1;
                assert!(h.t < target.coords.norm(), "hit beyond the icicle's axis");
            }
        }
    }
    assert!(hit * 2 > t.icicles.len(), "only {hit} of {} icicles hit along their own axis", t.icicles.len());
}

#[test]
fn the_crossing_member_is_seen_in_front_of_the_conductor() {
    let mut c = config(SectionKind::Circle);
    c.shape.occluder = Some(super::OccluderConfig { depth_m: 0.6, diameter_m: 0.03, angle_deg: 60.0, along_m: 0.0 });
    let t = geometry(&c).expect("geometry");
    let oc = t.occluders[0];
    let p = Point3::from(oc.point);
    let d = p.coords.normalize();
    let h = t.hit_foreground(&Point3::origin(), &d).expect("a hit");
    assert_eq!(h.part, Part::Occluder);
    assert!((h.t - (p.coords.norm() - oc.radius_m)).abs() < 2e-3, "member at {} m, expected {} m", h.t, p.coords.norm());
    assert!(matches!(t.trace_ray(&Point3::origin(), &d), Hit::Occluder(_)));
    // The conductor behind it does not count as seen.
    let px = t.left.project(&p).expect("in front");
    assert!(!t.on_conductor_left(px.x, px.y));
}

#[test]
fn correspondences_of_random_scenes_hit_the_same_surface_point() {
    let mut checked = 0;
    for seed in 1..=12 {
        let t = geometry(&SceneConfig::random(seed, None)).expect("geometry");
        for v in (0..t.height).step_by(37) {
            for u in (0..t.width).step_by(41) {
                let (u, v) = (u as f64 + 0.3, v as f64 + 0.6);
                let Some(c) = t.correspond(u, v) else { continue };
                match (t.trace(Eye::Left, u, v), t.trace(Eye::Right, c.x_right, c.y_right)) {
                    (Hit::Conductor(a), Hit::Conductor(b)) | (Hit::Wall(a), Hit::Wall(b)) | (Hit::Occluder(a), Hit::Occluder(b)) => {
                        assert!((a - b).norm() < 1e-6 * a.coords.norm().max(1.0), "seed {seed} ({u},{v}): points {} m apart", (a - b).norm());
                        checked += 1;
                    }
                    (Hit::Sky(_), Hit::Sky(_)) => checked += 1,
                    other => panic!("seed {seed} ({u},{v}): left and right see different things: {other:?}"),
                }
            }
        }
    }
    assert!(checked > 5000, "{checked} checked");
}

#[test]
fn random_draws_are_repeatable_and_within_the_stated_ranges() {
    for seed in 0..300 {
        let c = SceneConfig::random(seed, None);
        assert_eq!(c, SceneConfig::random(seed, None));
        c.validate().unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        let t = geometry(&c).expect("geometry");
        let lab = c.preset == Preset::Lab;
        let (zlo, zhi) = if lab { (0.6, 2.5) } else { (3.0, 15.0) };
        assert!(c.distance_m >= zlo && c.distance_m <= zhi, "seed {seed}: {} m", c.distance_m);
        assert!(c.diameter_m >= 0.02 && c.diameter_m <= 0.12, "seed {seed}: {} m", c.diameter_m);
        let width_px = c.focal_px * t.extent_m() / t.axis_distance_m();
        assert!(width_px >= super::random::MIN_WIDTH_PX * 0.9, "seed {seed}: conductor {width_px} px wide");
    }
}

#[test]
fn default_scenes_write_no_new_keys() {
    let c = SceneConfig::preset(Preset::Field, 1);
    let t = geometry(&c).expect("geometry");
    let text = super::truthfile::to_json(&c, &t);
    for key in ["\"look\"", "\"shape\"", "\"section\"", "\"icicles\"", "nominal_diameter_mm"] {
        assert!(!text.contains(key), "{key} written for a default scene");
    }
    let back = super::truthfile::from_json(&text).expect("reads back");
    // JSON numbers round-trip to the last bit or one unit in it (serde_json's parser).
    assert!((back.axis_dir - t.axis_dir).norm() < 1e-15 && back.section == Section::Circle && back.icicles.is_empty());
}

#[test]
fn random_truth_files_read_back_to_the_same_geometry() {
    for seed in [3, 5, 9, 17] {
        let c = SceneConfig::random(seed, None);
        let t = geometry(&c).expect("geometry");
        let back = super::truthfile::from_json(&super::truthfile::to_json(&c, &t)).expect("reads back");
        // To the last bit or one unit in it (serde_json's float parser).
        assert_eq!(std::mem::discriminant(&back.section), std::mem::discriminant(&t.section));
        assert_eq!(back.icicles.len(), t.icicles.len());
        assert_eq!(back.occluders.len(), t.occluders.len());
        assert_eq!(back.trees, t.trees);
        assert!((back.extent_m() - t.extent_m()).abs() < 1e-12);
        assert!((back.area_equivalent_diameter_m() - t.area_equivalent_diameter_m()).abs() < 1e-12);
    }
}
