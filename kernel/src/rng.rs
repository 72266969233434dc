//! The world's seeded generator: PCG-XSH-RR 64/32 (O'Neill 2014) behind the `rand_core`
//! traits. Small, serializable state (two `u64`), identical output on every target.

use rand_core::{impls, Error, RngCore, SeedableRng};
use serde::{Deserialize, Serialize};

const PCG_MULTIPLIER: u64 = 6_364_136_223_846_793_005;
const PCG_DEFAULT_INCREMENT: u64 = 1_442_695_040_888_963_407;

/// PCG32 generator; the only source of randomness in the kernel.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct KernelRng {
    state: u64,
    increment: u64,
}

impl KernelRng {
    /// A generator for `seed` on stream `stream` (different streams never overlap).
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut rng = Self { state: 0, increment: (stream << 1) | 1 };
        rng.step();
        rng.state = rng.state.wrapping_add(seed);
        rng.step();
        rng
    }

    fn step(&mut self) {
        self.state = self.state.wrapping_mul(PCG_MULTIPLIER).wrapping_add(self.increment);
    }

    /// Uniform integer in `0..n` (`n > 0`), by Lemire's multiply-shift with rejection, so that
    /// every value is exactly equally likely. The rejection threshold `2^32 mod n` is below
    /// `n`, so a draw whose low word is at least `n` is accepted without it: the division is
    /// only paid on the rare draw that needs it (the same draws, the same values).
    pub fn below(&mut self, n: u32) -> u32 {
        debug_assert!(n > 0);
        let mut product = u64::from(self.next_u32()) * u64::from(n);
        if (product as u32) < n {
            let threshold = n.wrapping_neg() % n;
            while (product as u32) < threshold {
                product = u64::from(self.next_u32()) * u64::from(n);
            }
        }
        (product >> 32) as u32
    }

    /// Uniform integer in `lo..=hi`.
    pub fn in_range(&mut self, lo: i32, hi: i32) -> i32 {
        lo + self.below((hi - lo + 1) as u32) as i32
    }

    /// Uniform `f32` in `[0, 1)` with 24 bits of precision.
    pub fn unit_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }
}

impl RngCore for KernelRng {
    fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.step();
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    fn next_u64(&mut self) -> u64 {
        impls::next_u64_via_u32(self)
    }

    fn fill_bytes(&mut self, dest: &mut [u8]) {
        impls::fill_bytes_via_next(self, dest)
    }

    fn try_fill_bytes(&mut self, dest: &mut [u8]) -> Result<(), Error> {
        self.fill_bytes(dest);
        Ok(())
    }
}

impl SeedableRng for KernelRng {
    type Seed = [u8; 8];
    fn from_seed(seed: Self::Seed) -> Self {
        Self::new(u64::from_le_bytes(seed), PCG_DEFAULT_INCREMENT >> 1)
    }
    fn seed_from_u64(seed: u64) -> Self {
        Self::new(seed, PCG_DEFAULT_INCREMENT >> 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference `pcg32_random_r` demo (pcg-c-basic, seed 42, stream 54) prints
    /// 0xa15c02b7 0x7b47f409 0xba1d3330 first; our constructor follows `pcg32_srandom_r`.
    #[test]
    fn matches_reference_pcg32_sequence() {
        let mut rng = KernelRng::new(42, 54);
        assert_eq!(rng.next_u32(), 0xa15c_02b7);
        assert_eq!(rng.next_u32(), 0x7b47_f409);
        assert_eq!(rng.next_u32(), 0xba1d_3330);
    }

    #[test]
    fn below_stays_in_range_and_hits_every_value() {
        let mut rng = KernelRng::seed_from_u64(7);
        let mut seen = [0u32; 5];
        for _ in 0..5_000 {
            seen[rng.below(5) as usize] += 1;
        }
        assert!(seen.iter().all(|&c| c > 800 && c < 1200), "{seen:?}");
    }

    /// The definition: the threshold first, then draw until the low word reaches it.
    fn below_threshold_first(rng: &mut KernelRng, n: u32) -> u32 {
        let threshold = n.wrapping_neg() % n;
        loop {
            let product = u64::from(rng.next_u32()) * u64::from(n);
            if (product as u32) >= threshold {
                return (product >> 32) as u32;
            }
        }
    }

    /// Same values and the same generator state after every draw, for small ranges (the
    /// kernel's) and huge ones, where about half the draws are rejected.
    #[test]
    fn below_draws_as_the_threshold_first_definition() {
        let (mut fast, mut plain) = (KernelRng::seed_from_u64(9), KernelRng::seed_from_u64(9));
        for n in [1, 2, 3, 4, 7, 14, 22, 1000, (1 << 31) + 1, u32::MAX - 2, u32::MAX] {
            for _ in 0..2_000 {
                assert_eq!(fast.below(n), below_threshold_first(&mut plain, n), "n = {n}");
                assert_eq!(fast, plain);
            }
        }
    }

    #[test]
    fn unit_f32_is_in_unit_interval() {
        let mut rng = KernelRng::seed_from_u64(3);
        for _ in 0..10_000 {
            let u = rng.unit_f32();
            assert!((0.0..1.0).contains(&u));
        }
    }
}
