//! `fast-math`: a cheap `tanh` in place of `libm::tanhf`, for MCUs where cycles
//! matter more than matching the export-time reference rollout bit for bit.
//!
//! Only `tanh` is replaced: it is half of the forward pass's time on the host
//! (`2 H` calls of `libm::tanhf`, which goes through `expm1f`). The square root
//! of the normalisation stays exact (`OBS` calls, and an approximate one would
//! shift every normalised input), and so does the bearing's `atan2f`, which is
//! `sim`'s encoder's: the observation must stay the one training saw.
//!
//! The approximation is Lambert's continued fraction for `tanh` cut after the
//! `x^7` term, `x (135135 + 17325 x^2 + 378 x^4 + x^6) / (135135 + 62370 x^2 +
//! 3150 x^4 + 28 x^6)`, clamped to `[-1, 1]`: one division and eight
//! multiply-adds, odd, exact at 0, within about `1e-4` of `tanh` everywhere
//! (the largest error is near `|x| = 5`, where the clamp takes over).
//! `micromath` was tried first: it has no `tanh`, and `tanh` built from its
//! `exp` was both less accurate (`2e-3` in `theta_m`) and slower than libm on
//! the host, so it is not used. The measured costs are in the crate README.

/// Where the rational form reaches 1; beyond it the result is clamped.
const SATURATE: f32 = 4.97;

/// Approximate `tanh(x)` (see the module docs). NaN in gives NaN out.
#[inline]
pub(crate) fn tanh(x: f32) -> f32 {
    if x.is_nan() {
        return x;
    }
    if x >= SATURATE {
        return 1.0;
    }
    if x <= -SATURATE {
        return -1.0;
    }
    let x2 = x * x;
    let num = x * (135_135.0 + x2 * (17_325.0 + x2 * (378.0 + x2)));
    let den = 135_135.0 + x2 * (62_370.0 + x2 * (3_150.0 + x2 * 28.0));
    let t = num / den;
    // Not f32::clamp: it asserts min <= max, a panic path in principle.
    #[allow(clippy::manual_clamp)]
    if t > 1.0 {
        1.0
    } else if t < -1.0 {
        -1.0
    } else {
        t
    }
}

#[cfg(test)]
mod tests {
    use super::tanh;

    #[test]
    fn close_to_libm_and_odd() {
        let mut worst = 0.0f32;
        let mut x = -12.0f32;
        while x < 12.0 {
            let d = (tanh(x) - libm::tanhf(x)).abs();
            worst = worst.max(d);
            assert_eq!(tanh(-x), -tanh(x));
            x += 0.001;
        }
        assert!(worst < 2e-4, "max error {worst}");
        assert_eq!(tanh(0.0), 0.0);
        assert!(tanh(f32::NAN).is_nan());
        assert_eq!(tanh(f32::INFINITY), 1.0);
    }
}
