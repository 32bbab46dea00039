//! A second outline beyond a silhouette.
//!
//! The silhouette is where the object ends: beyond it the camera sees background, which has no
//! reason to hold a line parallel to the conductor all along it. Clear glaze breaks that: the ice
//! passes the light, the bare conductor inside shows through it magnified (a concentric shell of
//! index n shows a core of radius r as n·r), and the ice's own outline lies further out, a line
//! of a few grey levels where the surface mirrors and bends what lies around it. A limb lit or
//! shaded to the background's own level does the same with the line the measurement found on the
//! shading inside it. Either way the outline found is not where the object ends.
//!
//! The test adds up, along the whole edge, the gradient across it at each distance beyond it (and
//! slightly tilted to it: the two outlines of a line receding in depth converge). Texture in the
//! background adds up to little of either sign; a line all along the edge adds up to a gradient of
//! one sign. The stations are summed in [`BLOCKS`] blocks along the edge and the line's mean
//! gradient is judged against the blocks' own scatter (a t statistic): texture that varies slowly
//! along the edge varies between blocks too, and a line seen on one stretch only is not a line.

use super::super::locate::{Gray, Line};

/// Smallest |t| of a second outline. A t of [`BLOCKS`] − 1 degrees of freedom beyond 6 has a
/// chance of about 2·10⁻⁵ on noise alone; over the hundred or so independent candidate lines of
/// an edge about 2·10⁻³, and in both images at one distance well below 10⁻⁴.
pub const MIN_T: f64 = 6.0;

/// Blocks along the edge the stations are summed in.
pub const BLOCKS: usize = 16;

/// Farthest distance beyond the edge searched (px): the outer-step search's reach.
pub const REACH_PX: usize = 48;

/// Tilts of the candidate lines, 1 px apart: their distance from the edge changes by up to ±4 px
/// between the middle and either end of the stations.
const TILTS: i32 = 4;

/// A line's gradient is taken less the mean of the gradients this far (px) to either side of it:
/// a smooth change of the background's brightness across the edge (a sky's gradient to the
/// horizon) has one sign all along it too, but is no line.
const LOCAL_PX: f64 = 3.0;

/// Stations along the edge (px apart).
const STATION_STEP_PX: f64 = 2.0;

/// The line beyond an edge that stands out most.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Beyond {
    /// Its t statistic: the blocks' mean gradient over its standard error (signed: positive where
    /// the image brightens outward).
    pub t: f64,
    /// Its distance beyond the edge in the middle of the stations (px).
    pub distance_px: f64,
    /// The stations that saw the whole reach inside the image.
    pub stations: usize,
}

/// True when the same silhouette (a or b) has a second outline beyond it in both images at one
/// distance from it (within 2 px and a fifth: the cameras see the ice's outline and the line found
/// inside it from slightly different directions): `[left a, left b, right a, right b]`.
pub fn second_outline(beyond: &[Option<Beyond>; 4]) -> bool {
    [(0, 2), (1, 3)].iter().any(|&(l, r)| match (beyond[l], beyond[r]) {
        (Some(a), Some(b)) => a.t.abs().min(b.t.abs()) >= MIN_T && (a.distance_px - b.distance_px).abs() <= 2.0 + 0.2 * a.distance_px.max(b.distance_px),
        _ => false,
    })
}

/// Buffers of [`outline_beyond`]: each station's position along the edge and its gradients.
#[derive(Default)]
pub struct OutlineScratch {
    grads: Vec<(f64, [f64; REACH_PX + 1])>,
    locals: Vec<[f64; LOCALS]>,
    sums: Vec<f64>,
    counts: Vec<u32>,
    shifts: Vec<[i64; 2 * TILTS as usize + 1]>,
    vals: Vec<f64>,
}

/// Half-pixel distances at which each station's local gradient is kept.
const LOCALS: usize = 2 * (REACH_PX - 2 * LOCAL_PX as usize - 1);

/// Candidates the blocks' means single out for the blocks' medians to judge.
const CANDIDATES: usize = 4;

/// The most significant line parallel to `edge` (within the tilts) from `start_px` to
/// [`REACH_PX`] beyond it, on the side away from `other` (the band's other silhouette); `None`
/// when too few stations see the whole reach inside the image. Each station's gradient at a
/// candidate is taken less the mean of its gradients [`LOCAL_PX`] to either side, the median of
/// that over a block's stations is the block's value (a row of icicles below the conductor is a
/// line at a few stations of each block, not at most), and the t statistic is the blocks' mean
/// over its standard error, never below what the stations' own scatter leaves in a mean of all
/// of them.
pub fn outline_beyond(img: &Gray, edge: &Line, other: &Line, start_px: f64, s: &mut OutlineScratch) -> Option<Beyond> {
    let (nx, ny) = edge.normal();
    let (tx, ty) = edge.direction();
    let (x0, y0) = (edge.rho * nx, edge.rho * ny);
    let out_sign = edge.outward_from(other);
    let diag = ((img.width * img.width + img.height * img.height) as f64).sqrt();
    let grads = &mut s.grads;
    grads.clear();
    let mut at = -diag;
    'station: while at < diag {
        let here = at;
        at += STATION_STEP_PX;
        let (cx, cy) = (x0 + here * tx, y0 + here * ty);
        let mut q = [0.0; REACH_PX + 2];
        for (j, v) in q.iter_mut().enumerate() {
            let o = out_sign * j as f64;
            let Some(x) = img.sample(cx + o * nx, cy + o * ny) else { continue 'station };
            *v = x;
        }
        let mut g = [0.0; REACH_PX + 1];
        for j in 1..=REACH_PX {
            g[j] = 0.5 * (q[j + 1] - q[j - 1]);
        }
        grads.push((here, g));
    }
    let n = grads.len();
    if n < 4 * BLOCKS {
        return None;
    }
    let (first, last) = (grads[0].0, grads[n - 1].0);
    let (mid, half) = (0.5 * (first + last), (0.5 * (last - first)).max(1.0));
    // Each station's gradient less its neighbours' LOCAL_PX to either side, every half pixel
    // from LOCAL_PX + 1 on (index k: distance LOCAL_PX + 1 + k/2).
    let locals = &mut s.locals;
    locals.clear();
    for (_, g) in grads.iter() {
        let at = |d: f64| {
            let (i, f) = (d.floor() as usize, d - d.floor());
            g[i] * (1.0 - f) + g[(i + 1).min(REACH_PX)] * f
        };
        locals.push(std::array::from_fn(|k| {
            let d = LOCAL_PX + 1.0 + 0.5 * k as f64;
            at(d) - 0.5 * (at(d - LOCAL_PX) + at(d + LOCAL_PX))
        }));
    }
    // The candidates: distance d (every half pixel from `start_px` past the neighbours' reach)
    // in the middle of the stations, d ± m at the ends. First every candidate by the blocks'
    // means (a sum per block), then the few that stand out most by the blocks' medians.
    let per_block = n.div_ceil(BLOCKS);
    let blocks = grads.chunks(per_block).count();
    // The stations' scatter over all distances, the floor of the first pass's standard error.
    let vals = &mut s.vals;
    vals.clear();
    vals.extend(locals.iter().flatten().step_by(7));
    let med = median(vals);
    for v in vals.iter_mut() {
        *v = (*v - med).abs();
    }
    let spread_all = (1.4826 * median(vals)).powi(2);
    let k0 = (2.0 * (start_px.max(1.0) - 1.0)).ceil().max(0.0) as i64;
    // Each station's shift, in half pixels, for every tilt.
    let shifts = &mut s.shifts;
    shifts.clear();
    shifts.extend(grads.iter().map(|(pos, _)| std::array::from_fn(|i| (2.0 * (i as f64 - TILTS as f64) * (pos - mid) / half).round() as i64)));
    let index = |k: i64, m: i32, j: usize| k + shifts[j][(m + TILTS) as usize];
    let mut top: [(f64, i64, i32); CANDIDATES] = [(0.0, -1, 0); CANDIDATES];
    let (sums, counts) = (&mut s.sums, &mut s.counts);
    for m in -TILTS..=TILTS {
        // Block sums of every distance at this tilt: each station adds its row, shifted.
        sums.clear();
        sums.resize(LOCALS * BLOCKS, 0.0);
        counts.clear();
        counts.resize(LOCALS * BLOCKS, 0);
        for (j, h) in locals.iter().enumerate() {
            let (shift, b) = (shifts[j][(m + TILTS) as usize], j / per_block);
            // Distance k reads the station's value at k + shift.
            let lo = (-shift).clamp(0, LOCALS as i64) as usize;
            let hi = (LOCALS as i64 - shift).clamp(0, LOCALS as i64) as usize;
            for k in lo..hi {
                sums[k * BLOCKS + b] += h[(k as i64 + shift) as usize];
                counts[k * BLOCKS + b] += 1;
            }
        }
        for k in k0.max(0) as usize..LOCALS {
            let (row, cnt) = (&sums[k * BLOCKS..k * BLOCKS + blocks], &counts[k * BLOCKS..k * BLOCKS + blocks]);
            if cnt.contains(&0) {
                continue;
            }
            let means: [f64; BLOCKS] = std::array::from_fn(|b| if b < blocks { row[b] / cnt[b] as f64 } else { 0.0 });
            let t = t_of(&means[..blocks], spread_all, n);
            if let Some(worst) = top.iter_mut().min_by(|a, b| a.0.abs().total_cmp(&b.0.abs())).filter(|w| t.abs() > w.0.abs()) {
                *worst = (t, k as i64, m);
            }
        }
    }
    let mut best: Option<Beyond> = None;
    for &(_, k, m) in top.iter().filter(|c| c.1 >= 0) {
        let mut medians = [0.0; BLOCKS];
        let mut spread = 0.0;
        for (b, hs) in locals.chunks(per_block).enumerate() {
            vals.clear();
            vals.extend(hs.iter().enumerate().filter_map(|(i, h)| usize::try_from(index(k, m, b * per_block + i)).ok().and_then(|i| h.get(i)).copied()));
            let med = median(vals);
            medians[b] = med;
            for v in vals.iter_mut() {
                *v = (*v - med).abs();
            }
            // The stations' own scatter in the block (robust σ), for the standard error's floor.
            spread += (1.4826 * median(vals)).powi(2) / blocks as f64;
        }
        let t = t_of(&medians[..blocks], spread, n);
        if best.map_or(true, |b| t.abs() > b.t.abs()) {
            best = Some(Beyond { t, distance_px: LOCAL_PX + 1.0 + 0.5 * k as f64, stations: n });
        }
    }
    best
}

/// The upper median of `v` (reordered), 0 when empty; by selection, which needs no buffer (a
/// stable sort of a few thousand values would allocate one, and the loop allocates nothing).
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let k = v.len() / 2;
    *v.select_nth_unstable_by(k, f64::total_cmp).1
}

/// The t statistic of the blocks' values: their mean over its standard error, that never below
/// what stations of scatter² `spread` leave in a mean of `n` of them (a quiet sky's blocks may
/// agree to the grey level's quantisation; the medians' error is 1.25 times the means').
fn t_of(values: &[f64], spread: f64, n: usize) -> f64 {
    let k = values.len() as f64;
    let mean = values.iter().sum::<f64>() / k;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (k - 1.0);
    mean / (var / k).max(1.2533f64.powi(2) * spread / n as f64).sqrt().max(1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// Uniform noise in [−a, a] for pixel (x, y).
    fn noise(x: usize, y: usize, a: f64) -> f64 {
        let mut z = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        z = (z ^ (z >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        a * (2.0 * ((z >> 11) as f64 / (1u64 << 53) as f64) - 1.0)
    }

    /// A 600×160 image: a dark conductor in rows 60–90 before a sky of 150 with noise, and
    /// whatever `extra` adds (grey levels) at (x, y).
    fn image(extra: impl Fn(usize, usize) -> f64) -> Vec<u8> {
        let (w, h) = (600, 160);
        let mut v = vec![0u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let base = if (60..90).contains(&y) { 40.0 } else { 150.0 };
                v[y * w + x] = (base + extra(x, y) + noise(x, y, 6.0)).round().clamp(0.0, 255.0) as u8;
            }
        }
        v
    }

    fn beyond(img: &[u8], side_a: bool) -> Beyond {
        let g = Gray { data: img, width: 600, height: 160 };
        let (a, b) = (Line { theta: FRAC_PI_2, rho: 59.5 }, Line { theta: FRAC_PI_2, rho: 89.5 });
        let (edge, other) = if side_a { (a, b) } else { (b, a) };
        outline_beyond(&g, &edge, &other, 3.0, &mut OutlineScratch::default()).expect("stations")
    }

    #[test]
    fn a_faint_line_all_along_beyond_an_edge_is_a_second_outline() {
        // Clear ice's outline: 3 grey levels darker over rows 47–49, 10–12 px above edge a.
        let ring = image(|_, y| if (47..50).contains(&y) { -3.0 } else { 0.0 });
        let a = beyond(&ring, true);
        assert!(a.t.abs() >= MIN_T && (a.distance_px - 11.0).abs() <= 2.0, "{a:?}");
        let b = beyond(&ring, false);
        assert!(b.t.abs() < MIN_T, "nothing beyond edge b: {b:?}");
        assert!(second_outline(&[Some(a), Some(b), Some(a), Some(b)]));
        // One image only, or at distances the two cameras cannot both see: no second outline.
        assert!(!second_outline(&[Some(a), Some(b), Some(b), Some(b)]));
        assert!(!second_outline(&[Some(a), Some(b), Some(Beyond { distance_px: 30.0, ..a }), Some(b)]));
        assert!(!second_outline(&[Some(a), None, None, None]));
    }

    #[test]
    fn texture_a_sky_gradient_or_icicles_beyond_an_edge_are_no_second_outline() {
        // A wall's texture: blobs of ±20 levels some 10–30 px across.
        let wall = image(|x, y| 20.0 * ((x as f64 / 9.0).sin() * (y as f64 / 7.0).cos() + (x as f64 / 23.0 + y as f64 / 13.0).sin()) / 2.0);
        // A sky brightening by 0.4 levels per row towards the horizon.
        let sky = image(|_, y| 0.4 * y as f64);
        // Icicles: 4 px wide and 80 levels dark, every 60 px, hanging 6–20 px below edge b.
        let icicles = image(|x, y| if (96..110).contains(&y) && x % 60 < 4 { -80.0 } else { 0.0 });
        for (name, img) in [("wall", &wall), ("sky", &sky), ("icicles", &icicles)] {
            for side_a in [true, false] {
                let r = beyond(img, side_a);
                assert!(r.t.abs() < MIN_T, "{name}, side a {side_a}: {r:?}");
            }
        }
    }
}
