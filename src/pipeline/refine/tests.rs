//! Unit tests of the refinement stages, on constructed pairs.

use super::*;

/// 60 matches of a known homography plus 20 gross outliers.
type Points = Vec<(f32, f32)>;

fn planar() -> (Points, Points) {
    let (mut l, mut r) = (Vec::new(), Vec::new());
    for i in 0..60 {
        let (x, y) = ((i % 10) as f32 * 37.0 + 11.0, (i / 10) as f32 * 41.0 + 7.0);
        l.push((x, y));
        r.push((1.05 * x + 0.02 * y + 12.0, -0.03 * x + 0.98 * y + 5.0));
    }
    for i in 0..20 {
        l.push(((i * 53 % 370) as f32, (i * 29 % 240) as f32));
        r.push(((i * 97 % 370) as f32, (i * 61 % 240) as f32));
    }
    (l, r)
}

#[test]
fn homography_rejects_injected_outliers() {
    let (l, r) = planar();
    let mut inl = Vec::new();
    for robust in [Robust::Magsac, Robust::Ransac, Robust::Lmeds] {
        let cfg = RefineConfig { model: Model::Homography, robust, ..Default::default() };
        Refiner::default().refine(&cfg, None, 1.0, None, &l, &mut r.clone(), &[], &mut inl).unwrap();
        assert!(inl[..60].iter().filter(|&&v| v).count() >= 57, "{robust:?} lost inliers");
        assert!(inl[60..].iter().filter(|&&v| v).count() <= 1, "{robust:?} kept outliers");
    }
}

#[test]
fn epipolar_rejects_off_row_out_of_range_and_inconsistent() {
    let band = Band { half_px: 0.0, min_disp: 5.0, max_disp: 60.0, vertical: false };
    let (mut l, mut r) = (Vec::new(), Vec::new());
    for i in 0..40 {
        let x = 100.0 + 10.0 * i as f32;
        l.push((x, 200.0));
        r.push((x - 30.0, 200.2)); // disparity 30, row within tolerance
    }
    l.push((150.0, 200.0));
    r.push((150.0 - 30.0, 205.0)); // off row
    l.push((160.0, 200.0));
    r.push((160.0 - 2.0, 200.0)); // disparity below range
    l.push((170.0, 200.0));
    r.push((170.0 - 50.0, 200.0)); // in range but inconsistent with its neighbours
    let mut inl = Vec::new();
    Refiner::default().refine(&RefineConfig::default(), Some(&band), 1.0, None, &l, &mut r, &[], &mut inl).unwrap();
    assert!(inl[..40].iter().all(|&v| v));
    assert_eq!(&inl[40..], &[false, false, false]);
}

#[test]
fn subpixel_recovers_a_fractional_shift() {
    // Right = left shifted by 7.4 px (linear interpolation of a smooth texture).
    let img = crate::pipeline::enhance::msr::tests::texture(200, 80);
    let mut blur = Mat::default();
    opencv::imgproc::gaussian_blur(&img, &mut blur, opencv::core::Size::new(0, 0), 2.0, 2.0, opencv::core::BORDER_REFLECT).unwrap();
    let m = Mat::from_slice_2d(&[[1.0f64, 0.0, -7.4], [0.0, 1.0, 0.0]]).unwrap();
    let mut right = Mat::default();
    opencv::imgproc::warp_affine(&blur, &mut right, &m, blur.size().unwrap(), opencv::imgproc::INTER_LINEAR, opencv::core::BORDER_REFLECT, opencv::core::Scalar::all(0.0)).unwrap();
    let band = Band { half_px: 2.0, min_disp: 0.0, max_disp: 50.0, vertical: false };
    // A grid of left points; descriptor matches start 0.6 px off and one row off.
    let l: Vec<(f32, f32)> = (0..10).flat_map(|i| (0..3).map(move |j| (30.0 + 14.0 * i as f32 + 0.3, 20.0 + 13.0 * j as f32 + 0.2))).collect();
    let r0: Vec<(f32, f32)> = l.iter().map(|p| (p.0 - 7.4 + 0.6, p.1 + 1.0)).collect();
    for half in [5, 7] {
        let mut r = r0.clone();
        let cfg = RefineConfig { patch_half_px: half, min_peak_curvature: 0.0, ..RefineConfig::default() };
        subpixel(&cfg, &band, &blur, &right, &l, &mut r, &[], &mut Vec::new(), &mut Default::default()).unwrap();
        let err: Vec<f32> = l.iter().zip(&r).map(|(a, b)| (a.0 - b.0 - 7.4).abs()).collect();
        let mean = err.iter().sum::<f32>() / err.len() as f32;
        let max = err.iter().cloned().fold(0.0, f32::max);
        // Parabola interpolation of NCC is biased towards whole pixels by up to ~0.3 px.
        assert!(mean < 0.35 && max < 0.75, "patch {half}: mean {mean} max {max} px");
        assert!(l.iter().zip(&r).all(|(a, b)| a.1 == b.1), "the right point must move onto the left row");
    }
}

use crate::pipeline::test_images::image;

/// A smooth random texture (3×3 box-averaged uniform noise) of mean 128 and the given
/// amplitude, as a function over a `w`×`h` grid (clamped outside).
fn noise(w: i32, h: i32, seed: u64, amp: f64) -> impl Fn(i32, i32) -> f64 {
    let at = crate::pipeline::test_images::uniform_noise(w, h, seed);
    move |x, y| {
        let s: f64 = (-1..=1).flat_map(|dy| (-1..=1).map(move |dx| (dx, dy))).map(|(dx, dy)| at(x + dx, y + dy)).sum();
        128.0 + amp * s / 9.0 * 2.0
    }
}

/// Runs the epipolar refinement on a pair with matches given at `(x, y, disparity)`;
/// returns the kept flags and the refined right points.
fn refine_on(cfg: &RefineConfig, l: &Mat, r: &Mat, pts: &[(f32, f32, f32)]) -> (Vec<bool>, Vec<(f32, f32)>) {
    let band = Band { half_px: 2.0, min_disp: 0.0, max_disp: 60.0, vertical: false };
    let left: Vec<(f32, f32)> = pts.iter().map(|p| (p.0, p.1)).collect();
    let mut right: Vec<(f32, f32)> = pts.iter().map(|p| (p.0 - p.2, p.1)).collect();
    let mut inl = Vec::new();
    Refiner::default().refine(cfg, Some(&band), 1.0, Some((l, r)), &left, &mut right, &[], &mut inl).unwrap();
    (inl, right)
}

#[test]
fn uniqueness_rejects_a_repeated_texture_and_keeps_a_random_one() {
    // Right = left shifted by 20 px. Stripes of period 16 px: the correlation peaks at
    // 4, 20, 36 and 52 px are equal, so the right one cannot be told from the others.
    let cfg = RefineConfig { uniqueness: 0.75, consistency_px: 0.0, min_peak_curvature: 0.0, ..RefineConfig::default() };
    let pts: Vec<(f32, f32, f32)> = (0..13).map(|i| (80.0 + 10.0 * i as f32, 40.0, 20.0)).collect();
    let stripes = |x: i32, y: i32| 128.0 + 80.0 * (std::f64::consts::TAU * x as f64 / 16.0).sin() + 20.0 * (y as f64 / 5.0).sin();
    let (l, r) = (image(260, 80, stripes), image(260, 80, |x, y| stripes(x + 20, y)));
    let (without, _) = refine_on(&RefineConfig { uniqueness: 0.0, ..cfg.clone() }, &l, &r, &pts);
    assert!(without.iter().all(|&k| k), "the local correlation alone accepts the stripes: {without:?}");
    let (with, _) = refine_on(&cfg, &l, &r, &pts);
    assert!(with.iter().all(|&k| !k), "uniqueness must reject every match on the repeated texture: {with:?}");
    let tex = noise(300, 80, 7, 60.0);
    let (l, r) = (image(260, 80, &tex), image(260, 80, |x, y| tex(x + 20, y)));
    let (kept, right) = refine_on(&cfg, &l, &r, &pts);
    assert!(kept.iter().all(|&k| k), "a random texture is unique: {kept:?}");
    assert!(pts.iter().zip(&right).all(|(p, q)| (p.0 - q.0 - 20.0).abs() < 0.5));
}

#[test]
fn consensus_rejects_matches_one_period_off_on_a_repeated_texture() {
    // A repeated texture of period 16 px fools the descriptor for 5 of 45 points on one
    // surface at disparity 30: they land one period off (14 or 46 px).
    let (mut l, mut r) = (Vec::new(), Vec::new());
    for i in 0..45 {
        let (x, y) = (100.0 + 9.0 * (i % 15) as f32, 150.0 + 11.0 * (i / 15) as f32);
        let d = match i {
            7 | 22 | 37 => 46.0,
            12 | 30 => 14.0,
            _ => 30.0,
        };
        l.push((x, y));
        r.push((x - d, y));
    }
    let band = Band { half_px: 2.0, min_disp: 0.0, max_disp: 60.0, vertical: false };
    let mut inl = Vec::new();
    let cfg = RefineConfig { subpixel: false, ..RefineConfig::default() };
    Refiner::default().refine(&RefineConfig { consistency_px: 0.0, ..cfg.clone() }, Some(&band), 1.0, None, &l, &mut r.clone(), &[], &mut inl).unwrap();
    assert!(inl.iter().all(|&k| k), "without the consensus every match is in the band");
    Refiner::default().refine(&cfg, Some(&band), 1.0, None, &l, &mut r, &[], &mut inl).unwrap();
    let wrong = [7, 12, 22, 30, 37];
    for (i, &k) in inl.iter().enumerate() {
        assert_eq!(k, !wrong.contains(&i), "match {i}");
    }
}

#[test]
fn off_centre_windows_reject_the_nearer_surfaces_disparity_at_a_depth_edge() {
    // A high-contrast foreground band (left x 100..160) at disparity 30 before a faint
    // background at disparity 10. Just right of the band's edge the background is visible
    // in both images, but a centred 15×15 patch there is dominated by the foreground
    // columns and peaks at the foreground's disparity (the classic fattening); a match
    // given there at 30 px survives the centred correlation. The window shifted away from
    // the edge lies on the background alone and finds 10 px.
    let (fg, bg) = (noise(400, 80, 3, 100.0), noise(400, 80, 5, 12.0));
    let left = image(300, 80, |x, y| if (100..160).contains(&x) { fg(x, y) } else { bg(x, y) });
    let right = image(300, 80, |x, y| if (100..160).contains(&(x + 30)) { fg(x + 30, y) } else { bg(x + 10, y) });
    let edge: Vec<(f32, f32, f32)> = [162.0, 163.0].iter().flat_map(|&x| [30.0, 40.0, 50.0].map(|y| (x, y, 30.0))).collect();
    let interior = [(125.0, 40.0, 30.0), (135.0, 40.0, 30.0), (220.0, 40.0, 10.0), (240.0, 40.0, 10.0)];
    let pts: Vec<(f32, f32, f32)> = edge.iter().chain(&interior).copied().collect();
    let cfg = RefineConfig { consistency_px: 0.0, min_peak_curvature: 0.0, ..RefineConfig::default() };
    let (without, right_pts) = refine_on(&cfg, &left, &right, &pts);
    assert!(without.iter().all(|&k| k), "the centred patch accepts every match: {without:?}");
    assert!(edge.iter().zip(&right_pts).all(|(p, q)| (p.0 - q.0 - 30.0).abs() < 1.0), "and keeps the edge points at the foreground's disparity");
    let (with, _) = refine_on(&RefineConfig { windows_agree_px: 2.0, ..cfg }, &left, &right, &pts);
    assert!(with[..edge.len()].iter().all(|&k| !k), "the off-centre windows must reject the edge points: {with:?}");
    assert!(with[edge.len()..].iter().all(|&k| k), "and keep the points inside either surface: {with:?}");
}

#[test]
fn fundamental_needs_eight_points() {
    let (l, r) = planar();
    let mut inl = Vec::new();
    Refiner::default().refine(&RefineConfig::default(), None, 1.0, None, &l[..5], &mut r[..5].to_vec(), &[], &mut inl).unwrap();
    assert_eq!(inl, vec![false; 5]);
}

/// `ncc` (integer sums) gives the correlation of sums taken in `f64`, bit for bit, at every
/// patch size the settings allow, on noise, on flat patches and at the borders.
#[test]
fn ncc_in_integer_sums_is_the_f64_correlation_bit_for_bit() {
    fn reference(a: &[u8], b: &[u8], w: usize, hgt: usize, (ax, ay): (i64, i64), (bx, by): (i64, i64), h: i64) -> Option<f64> {
        let inside = |x: i64, y: i64| x - h >= 0 && y - h >= 0 && x + h < w as i64 && y + h < hgt as i64;
        if !inside(ax, ay) || !inside(bx, by) {
            return None;
        }
        let (mut sa, mut sb, mut saa, mut sbb, mut sab) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for dy in -h..=h {
            for dx in -h..=h {
                let va = a[((ay + dy) as usize) * w + (ax + dx) as usize] as f64;
                let vb = b[((by + dy) as usize) * w + (bx + dx) as usize] as f64;
                sa += va;
                sb += vb;
                saa += va * va;
                sbb += vb * vb;
                sab += va * vb;
            }
        }
        let n = ((2 * h + 1) * (2 * h + 1)) as f64;
        let cov = sab - sa * sb / n;
        let den = ((saa - sa * sa / n) * (sbb - sb * sb / n)).sqrt();
        (den > 1e-6).then(|| cov / den)
    }
    let (w, h) = (150, 90);
    let (na, nb) = (crate::pipeline::test_images::uniform_noise(w, h, 5), crate::pipeline::test_images::uniform_noise(w, h, 6));
    // Saturated noise (the largest sums) with a flat block in each image.
    let l = image(w, h, |x, y| if (60..100).contains(&x) && (20..70).contains(&y) { 255.0 } else { 127.5 + 127.5 * na(x, y) });
    let r = image(w, h, |x, y| if (50..95).contains(&x) && (25..80).contains(&y) { 0.0 } else { 127.5 + 127.5 * nb(x, y) });
    let (a, b) = (l.data_bytes().unwrap(), r.data_bytes().unwrap());
    let mut finite = 0;
    for ph in [1, 2, 7, 20, 32] {
        for (ax, ay) in [(ph, ph), (40, 40), (80, 45), (75, 50), (149 - ph, 89 - ph), (3, 60), (148, 1)] {
            for (bx, by) in [(ph, ph), (30, 44), (70, 50), (72, 52), (149 - ph, 89 - ph), (140, 2)] {
                let (want, got) = (reference(a, b, w as usize, h as usize, (ax, ay), (bx, by), ph), ncc(a, b, w as usize, h as usize, (ax, ay), (bx, by), ph));
                assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "patch {ph} at ({ax}, {ay}) / ({bx}, {by}): {got:?} vs {want:?}");
                finite += want.is_some() as usize;
            }
        }
    }
    assert!(finite > 60, "only {finite} defined correlations");
}
