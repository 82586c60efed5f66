//! Turning the episode RNG's bits into floats, identically on every platform.
//!
//! `rand`'s distributions are not used here: their float conversion is an
//! implementation detail that may change between versions, and the exported
//! policies' reference rollouts depend on these exact bits.

use rand_core::RngCore;

/// The generator of every episode: PCG-XSH-RR 64/32, seeded with
/// [`rand_core::SeedableRng::seed_from_u64`].
pub type EpisodeRng = rand_pcg::Pcg32;

/// A uniform float in `[0, 1)`: the top 24 bits of one `next_u32`, times `2^-24`.
#[inline]
pub fn unit<R: RngCore>(rng: &mut R) -> f32 {
    (rng.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// A uniform float in `[lo, hi)` (up to rounding at `hi`): `lo + (hi - lo) * unit`.
#[inline]
pub fn uniform<R: RngCore>(rng: &mut R, lo: f32, hi: f32) -> f32 {
    lo + (hi - lo) * unit(rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    #[test]
    fn unit_is_in_range_and_reproducible() {
        let mut a = EpisodeRng::seed_from_u64(3);
        let mut b = EpisodeRng::seed_from_u64(3);
        for _ in 0..10_000 {
            let u = unit(&mut a);
            assert!((0.0..1.0).contains(&u));
            assert_eq!(u.to_bits(), unit(&mut b).to_bits());
        }
    }

    #[test]
    fn uniform_covers_the_interval() {
        let mut rng = EpisodeRng::seed_from_u64(9);
        let (mut lo, mut hi) = (f32::MAX, f32::MIN);
        for _ in 0..10_000 {
            let v = uniform(&mut rng, -100.0, 100.0);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        assert!(lo < -99.0 && hi > 99.0 && lo >= -100.0 && hi <= 100.0);
    }
}
