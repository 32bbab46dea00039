//! YUYV (YUV 4:2:2, BT.601 video range) → BGR, one row at a time: OpenCV's fixed-point formula
//! (`ITUR_BT_601_*` in imgproc's color_yuv), so the pixels are those of
//! `cvtColor(.., COLOR_YUV2BGR_YUYV)`, computed over blocks of pixels laid out so the compiler
//! vectorises them (no `unsafe`, no target features: the baseline SSE2 / NEON).

/// BT.601 coefficients in 20-bit fixed point, OpenCV's.
const SHIFT: u32 = 20;
const HALF: i32 = 1 << (SHIFT - 1);
const CY: i32 = 1_220_542;
const CUB: i32 = 2_116_026;
const CUG: i32 = -409_993;
const CVG: i32 = -852_492;
const CVR: i32 = 1_673_527;

/// Pixel pairs converted together.
const BLOCK_PAIRS: usize = 16;

fn clamp_u8(v: i32) -> u8 {
    (v >> SHIFT).clamp(0, 255) as u8
}

/// [`clamp_u8`] in a 32-bit lane, so that the bytes can be combined into words lane-wise.
fn clamp_u32(v: i32) -> u32 {
    (v >> SHIFT).clamp(0, 255) as u32
}

/// One pixel pair `[y0, u, y1, v]` into `[b, g, r, b, g, r]`, as OpenCV's scalar code does it.
pub(crate) fn pair(p: &[u8], d: &mut [u8]) {
    let (u, v) = (i32::from(p[1]) - 128, i32::from(p[3]) - 128);
    let (ruv, guv, buv) = (HALF + CVR * v, HALF + CVG * v + CUG * u, HALF + CUB * u);
    for (y, px) in [p[0], p[2]].into_iter().zip(d.chunks_exact_mut(3)) {
        let y = (i32::from(y) - 16).max(0) * CY;
        px.copy_from_slice(&[clamp_u8(y + buv), clamp_u8(y + guv), clamp_u8(y + ruv)]);
    }
}

/// A row of YUYV `src` (2 bytes a pixel, an even count) into BGR `dst` (3 bytes a pixel).
pub(crate) fn row(src: &[u8], dst: &mut [u8]) {
    let mut s = src.chunks_exact(4 * BLOCK_PAIRS);
    let mut d = dst.chunks_exact_mut(6 * BLOCK_PAIRS);
    for (s, d) in (&mut s).zip(&mut d) {
        block(s, d);
    }
    for (p, d) in s.remainder().chunks_exact(4).zip(d.into_remainder().chunks_exact_mut(6)) {
        pair(p, d);
    }
}

/// [`BLOCK_PAIRS`] pixel pairs: each read as one little-endian word `y0 | u << 8 | y1 << 16 |
/// v << 24`, split into lanes of Y0, U, Y1 and V, converted lane by lane (eight at a time, so the
/// arithmetic vectorises), packed back into the six bytes `b0 g0 r0 b1 g1 r1` of each pair and
/// stored as 32-bit words, three per two pairs: no byte is gathered or scattered one at a time.
#[inline(always)]
fn block(src: &[u8], dst: &mut [u8]) {
    const N: usize = BLOCK_PAIRS;
    let mut words = [0u32; N];
    for (w, s) in words.iter_mut().zip(src.chunks_exact(4)) {
        *w = u32::from_le_bytes([s[0], s[1], s[2], s[3]]);
    }
    let (mut y0, mut u, mut y1, mut v) = ([0i32; N], [0i32; N], [0i32; N], [0i32; N]);
    for k in 0..N {
        let w = words[k];
        y0[k] = (w & 0xff) as i32;
        u[k] = ((w >> 8) & 0xff) as i32 - 128;
        y1[k] = ((w >> 16) & 0xff) as i32;
        v[k] = (w >> 24) as i32 - 128;
    }
    let mut px = [[0u32; N]; 6];
    for k in 0..N {
        let (ruv, guv, buv) = (HALF + CVR * v[k], HALF + CVG * v[k] + CUG * u[k], HALF + CUB * u[k]);
        let (t0, t1) = ((y0[k] - 16).max(0) * CY, (y1[k] - 16).max(0) * CY);
        px[0][k] = clamp_u32(t0 + buv);
        px[1][k] = clamp_u32(t0 + guv);
        px[2][k] = clamp_u32(t0 + ruv);
        px[3][k] = clamp_u32(t1 + buv);
        px[4][k] = clamp_u32(t1 + guv);
        px[5][k] = clamp_u32(t1 + ruv);
    }
    // Each pair's six bytes as a word of four (b0 g0 r0 b1) and one of two (g1 r1), lane-wise;
    // two pairs (12 bytes) are then three words.
    let (mut lo, mut hi) = ([0u32; N], [0u32; N]);
    for k in 0..N {
        lo[k] = px[0][k] | px[1][k] << 8 | px[2][k] << 16 | px[3][k] << 24;
        hi[k] = px[4][k] | px[5][k] << 8;
    }
    for ((l, h), d) in lo.chunks_exact(2).zip(hi.chunks_exact(2)).zip(dst.chunks_exact_mut(12)) {
        let w = [l[0], h[0] | l[1] << 16, l[1] >> 16 | h[1] << 16];
        for (w, d) in w.iter().zip(d.chunks_exact_mut(4)) {
            d.copy_from_slice(&w.to_le_bytes());
        }
    }
}
