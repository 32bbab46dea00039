//! Deterministic noise: a small PRNG and lattice value noise, functions of position only.

/// SplitMix64: small, fast, deterministic for a seed (no dependency for the generator).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator for a seed.
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

fn hash3(seed: u64, x: i64, y: i64, z: i64) -> f64 {
    let mut h = seed ^ (x as u64).wrapping_mul(0x8CB9_2BA7_2F3D_8DD7);
    h ^= (y as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(21);
    h ^= (z as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F).rotate_left(42);
    h = (h ^ (h >> 33)).wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h = (h ^ (h >> 33)).wrapping_mul(0xC4CE_B9FE_1A85_EC53);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

fn smooth(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

fn lerp(a: f64, b: f64, t: f64) -> f64 {
    a + (b - a) * t
}

/// Value noise in 3D, in [-1, 1], smooth (C2) between integer lattice points.
pub fn value_noise3(seed: u64, x: f64, y: f64, z: f64) -> f64 {
    let (xi, yi, zi) = (x.floor(), y.floor(), z.floor());
    let (tx, ty, tz) = (smooth(x - xi), smooth(y - yi), smooth(z - zi));
    let (xi, yi, zi) = (xi as i64, yi as i64, zi as i64);
    let c = |dx, dy, dz| hash3(seed, xi + dx, yi + dy, zi + dz);
    let x00 = lerp(c(0, 0, 0), c(1, 0, 0), tx);
    let x10 = lerp(c(0, 1, 0), c(1, 1, 0), tx);
    if z == 0.0 {
        // On a plane z = 0 (walls, trees) the z = 1 corners have weight exactly 0: the same
        // value, bit for bit, from half the hashes.
        return lerp(x00, x10, ty);
    }
    let x01 = lerp(c(0, 0, 1), c(1, 0, 1), tx);
    let x11 = lerp(c(0, 1, 1), c(1, 1, 1), tx);
    lerp(lerp(x00, x10, ty), lerp(x01, x11, ty), tz)
}

/// Fractal sum of `octaves` value-noise layers, starting at `base` cycles per unit; about [-1, 1].
pub fn fractal3(seed: u64, p: [f64; 3], base: f64, octaves: u32, persistence: f64) -> f64 {
    let (mut sum, mut amp, mut norm, mut freq) = (0.0, 1.0, 0.0, base);
    for o in 0..octaves {
        sum += amp * value_noise3(seed.wrapping_add(o as u64 * 7919), p[0] * freq, p[1] * freq, p[2] * freq);
        norm += amp;
        amp *= persistence;
        freq *= 2.0;
    }
    sum / norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_deterministic_and_bounded() {
        for i in 0..1000 {
            let p = [i as f64 * 0.37, i as f64 * 0.11, -(i as f64) * 0.05];
            let a = fractal3(7, p, 3.0, 5, 0.6);
            assert_eq!(a, fractal3(7, p, 3.0, 5, 0.6));
            assert!((-1.0..=1.0).contains(&a));
        }
        assert_ne!(fractal3(7, [0.3, 0.4, 0.5], 1.0, 3, 0.5), fractal3(8, [0.3, 0.4, 0.5], 1.0, 3, 0.5));
    }
}
