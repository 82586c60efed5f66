//! Angle wrapping into `(-pi, pi]`, the range of every angle in state and
//! observations.

use core::f32::consts::PI;

/// `2 pi` rounded to `f32`.
const TAU: f32 = 2.0 * PI;

/// Wraps an angle in radians into `(-pi, pi]`, where `pi` is `f32`'s
/// [`core::f32::consts::PI`].
///
/// Angles already in range are returned unchanged (bit for bit), so wrapping is
/// idempotent. A non-finite input gives NaN.
///
/// ```
/// use core::f32::consts::PI;
/// use sim::angle::wrap;
/// assert_eq!(wrap(0.5), 0.5);
/// assert_eq!(wrap(-PI), PI);
/// assert!((wrap(3.0 * PI) - PI).abs() < 1e-6);
/// assert!(wrap(f32::NAN).is_nan());
/// ```
pub fn wrap(a: f32) -> f32 {
    if a > -PI && a <= PI {
        return a;
    }
    if !a.is_finite() {
        return f32::NAN;
    }
    // remainderf is exact: the result is a - k * TAU for the nearest integer k,
    // in [-TAU/2, TAU/2]; the two fix-ups below only act at the boundaries.
    let mut r = libm::remainderf(a, TAU);
    if r <= -PI {
        r += TAU;
    }
    if r > PI {
        r -= TAU;
    }
    // Rounding in the fix-ups can land a hair outside; pin to the closed end.
    if r > -PI && r <= PI {
        r
    } else {
        PI
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn in_range_is_identity() {
        for a in [0.0f32, 1.0, -1.0, PI, -3.0, 3.0] {
            assert_eq!(wrap(a).to_bits(), a.to_bits());
        }
    }

    #[test]
    fn wraps_multiples() {
        assert_eq!(wrap(-PI), PI);
        assert!((wrap(2.0 * PI + 0.25) - 0.25).abs() < 1e-6);
        assert!((wrap(-2.0 * PI - 0.25) + 0.25).abs() < 1e-6);
        assert!((wrap(7.0) - (7.0 - TAU)).abs() < 1e-6);
        assert!(wrap(1e30).is_finite());
        assert!(wrap(f32::INFINITY).is_nan());
    }

    #[test]
    fn always_in_range() {
        let mut a = -1000.0f32;
        while a < 1000.0 {
            let w = wrap(a);
            assert!(w > -PI && w <= PI, "wrap({a}) = {w}");
            a += 0.0137;
        }
        for a in [f32::MAX, f32::MIN, 1e20, -1e20, f32::MIN_POSITIVE] {
            let w = wrap(a);
            assert!(w > -PI && w <= PI, "wrap({a}) = {w}");
        }
    }
}
