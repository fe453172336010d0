//! The workspace's seeded random number generator: every random choice in hct (fits,
//! planners, the simulator, tests and benches) draws from it, so the same seed gives the
//! same run.

/// SplitMix64: a small, fast, seedable generator (Steele, Lea & Flood 2014).
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator from a seed; the same seed gives the same sequence.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box–Muller).
    ///
    /// Kept, measured (issue 18): rand_distr 0.6's `StandardNormal` (a Ziggurat) draws from
    /// this same generator (through its `rand_core::TryRng`) in 4.7 ns a value against
    /// 34 ns here, over 2·10⁷ values, 2026-12-25. It is kept because every seeded run — the
    /// simulator's depth noise, the detector's, the planners' samples — draws its normals
    /// here: another method gives every experiment other numbers, and the figures the
    /// issues quote would have to be measured again. Code of one's own wanting speed can
    /// draw `rand_distr::StandardNormal` from a `SplitMix64`.
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// The generator as a `rand_core` RNG: `rand`'s and `rand_distr`'s samplers draw from it,
/// seeded and reproducible as hct's own draws are.
impl rand_core::TryRng for SplitMix64 {
    type Error = core::convert::Infallible;

    fn try_next_u32(&mut self) -> Result<u32, Self::Error> {
        Ok((self.next_u64() >> 32) as u32)
    }

    fn try_next_u64(&mut self) -> Result<u64, Self::Error> {
        Ok(self.next_u64())
    }

    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Self::Error> {
        for chunk in dst.chunks_mut(8) {
            let bytes = self.next_u64().to_le_bytes();
            chunk.copy_from_slice(&bytes[..chunk.len()]);
        }
        Ok(())
    }
}

/// Seeding through `rand_core`: the 8 seed bytes (little-endian) are [`SplitMix64::new`]'s
/// seed.
impl rand_core::SeedableRng for SplitMix64 {
    type Seed = [u8; 8];

    fn from_seed(seed: Self::Seed) -> Self {
        SplitMix64::new(u64::from_le_bytes(seed))
    }
}

#[cfg(test)]
mod rand_core_tests {
    use super::*;
    use rand_core::{Rng, SeedableRng};

    /// Through `rand_core` the generator gives its own sequence: `next_u64` the same
    /// values, `fill_bytes` their bytes in order, and the seed bytes are `new`'s seed.
    #[test]
    fn the_rand_core_view_is_the_same_sequence() {
        let mut a = SplitMix64::new(42);
        let mut b = SplitMix64::from_seed(42u64.to_le_bytes());
        let want: Vec<u64> = (0..4).map(|_| a.next_u64()).collect();
        let got: Vec<u64> = (0..4).map(|_| Rng::next_u64(&mut b)).collect();
        assert_eq!(got, want);
        let mut c = SplitMix64::new(7);
        let mut bytes = [0u8; 12];
        c.fill_bytes(&mut bytes);
        let mut d = SplitMix64::new(7);
        let (x, y) = (d.next_u64().to_le_bytes(), d.next_u64().to_le_bytes());
        assert_eq!(&bytes[..8], &x);
        assert_eq!(&bytes[8..], &y[..4]);
        let mut e = SplitMix64::seed_from_u64(3);
        let _ = Rng::next_u32(&mut e);
    }
}
