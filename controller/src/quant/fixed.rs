//! Fixed-point formats and the integer primitives of the integer controller:
//! rounding shifts, requantisation by multiplier and shift, the `tanh` table,
//! CORDIC `atan2` and `sincos`, angle wrapping, and exact conversions between
//! `f32` and fixed point done on the bits (no float instruction, no soft-float
//! routine).
//!
//! Formats (`Qn` means a value `v` is stored as the integer `round(v * 2^n)`):
//!
//! | quantity | type | format | range |
//! | --- | --- | --- | --- |
//! | positions, target, radius (um) | `i32` | Q[`POS_FRAC`] = Q8 | `|v| <= POS_LIMIT` (32768 um) after saturation |
//! | angles (rad): `phi`, bearings, `theta_m` | `i32` | Q[`ANGLE_FRAC`] = Q16 | `(-PI_Q16, PI_Q16]` |
//! | normalised observation `z` | `i32` (i16 range) | `z * 32767 / 10` | `[-32767, 32767]` |
//! | `tanh` input | `i32` | Q[`TANH_IN_FRAC`] = Q12 | saturates beyond 8 |
//! | hidden activations `h` | `i32` (i16 range) | Q15 | `[-32767, 32767]` |
//! | CORDIC angles | `i32` | Q30 | `|a| <= pi/2` |

/// Fraction bits of positions (um): `x_q = round(x * 2^POS_FRAC)`.
pub const POS_FRAC: u32 = 8;

/// Largest position magnitude the encoders use, in Q8 (2^23, that is 32768 um):
/// positions beyond are saturated to it. Keeps every sum of the encoders in
/// `i32` (64 swimmers * 2^23 = 2^29) and every normalised input far into its clip.
pub const POS_LIMIT: i32 = 1 << 23;

/// Fraction bits of angles (rad): `a_q = round(a * 2^ANGLE_FRAC)`.
pub const ANGLE_FRAC: u32 = 16;

/// `pi` in Q16: `round(pi * 65536)`. Angles live in `(-PI_Q16, PI_Q16]`.
pub const PI_Q16: i32 = 205_887;

/// One turn in Q16 as the wrap uses it: `2 * PI_Q16` (so that wrapping keeps
/// the range exactly `(-PI_Q16, PI_Q16]`; 1 unit = 1.5e-5 rad short of `2 pi`).
pub const TAU_Q16: i32 = 2 * PI_Q16;

/// Fraction bits of the `tanh` input.
pub const TANH_IN_FRAC: u32 = 12;

/// Fraction bits of the `tanh` output and of the hidden activations.
pub const H_FRAC: u32 = 15;

/// Largest magnitude of an activation (normalised input or hidden unit).
pub const ACT_MAX: i32 = 32_767;

/// Table steps per unit of `tanh`'s argument: entries at `x = k / 32`.
const TANH_STEPS_LOG2: u32 = 5;

/// Entries of the `tanh` table beyond 0: the table covers `[0, 8]`.
pub const TANH_ENTRIES: usize = 256;

/// `e^x` in `f64` for `0 <= x <= 17`, at compile time only (the table below).
const fn exp_f64(x: f64) -> f64 {
    // e^x = (e^(x/64))^64; Taylor for the small argument.
    let r = x / 64.0;
    let mut term = 1.0;
    let mut sum = 1.0;
    let mut k = 1;
    while k < 24 {
        term = term * r / (k as f64);
        sum += term;
        k += 1;
    }
    let mut i = 0;
    while i < 6 {
        sum *= sum;
        i += 1;
    }
    sum
}

/// `round(tanh(k / 32) * 2^15)` for `k = 0..=256`, capped at 32767, computed
/// by the compiler (no float in the binary: the table is data). Tested against
/// `libm::tanh` in `tests/quant.rs`.
const fn tanh_table() -> [i16; TANH_ENTRIES + 1] {
    let mut t = [0i16; TANH_ENTRIES + 1];
    let mut k = 0;
    while k <= TANH_ENTRIES {
        let x = k as f64 / (1u32 << TANH_STEPS_LOG2) as f64;
        let e = exp_f64(2.0 * x);
        let tanh = 1.0 - 2.0 / (e + 1.0);
        let v = (tanh * 32768.0 + 0.5) as i32;
        t[k] = if v > ACT_MAX {
            ACT_MAX as i16
        } else {
            v as i16
        };
        k += 1;
    }
    t
}

/// The `tanh` table (514 bytes of flash).
pub static TANH_TABLE: [i16; TANH_ENTRIES + 1] = tanh_table();

/// `tanh` of a Q12 argument as Q15, from [`TANH_TABLE`] with linear
/// interpolation: odd, saturating at `+-32767` for `|x| >= 8`; within 1.2e-4 of
/// `tanh` over the whole `i32` range (tested). About 15 instructions, no
/// multiply wider than 32 bits, no division.
///
/// ```
/// use controller::quant::fixed::tanh_q12;
/// assert_eq!(tanh_q12(0), 0);
/// assert_eq!(tanh_q12(i32::MAX), 32767);
/// assert_eq!(tanh_q12(i32::MIN), -32767);
/// assert_eq!(tanh_q12(-4096), -tanh_q12(4096));
/// ```
#[inline]
pub fn tanh_q12(x: i32) -> i32 {
    let a = x.unsigned_abs();
    // Fraction bits of the argument below one table step.
    const STEP_BITS: u32 = TANH_IN_FRAC - TANH_STEPS_LOG2;
    let k = (a >> STEP_BITS) as usize;
    let f = (a & ((1 << STEP_BITS) - 1)) as i32;
    let y = match (TANH_TABLE.get(k), TANH_TABLE.get(k + 1)) {
        (Some(&lo), Some(&hi)) => {
            let (lo, hi) = (i32::from(lo), i32::from(hi));
            lo + (((hi - lo) * f + (1 << (STEP_BITS - 1))) >> STEP_BITS)
        }
        _ => ACT_MAX,
    };
    if x < 0 {
        -y
    } else {
        y
    }
}

/// `round(v / 2^s)` (ties towards plus infinity) for `1 <= s <= 62`; other
/// shifts are masked into that range (never reached: policies are checked).
#[inline]
pub const fn round_shift(v: i64, s: u8) -> i64 {
    // Not `clamp`: it asserts, and is not `const`.
    let s = if s < 1 {
        1
    } else if s > 62 {
        62
    } else {
        s as u32
    };
    (v.wrapping_add(1i64 << (s - 1))) >> s
}

/// Saturates to `i32`.
#[inline]
pub const fn sat_i32(v: i64) -> i32 {
    if v > i32::MAX as i64 {
        i32::MAX
    } else if v < i32::MIN as i64 {
        i32::MIN
    } else {
        v as i32
    }
}

/// Requantisation: `round(acc * mult / 2^shift)`, saturated to `i32`; the
/// real factor `mult / 2^shift` (the quantiser uses 15-bit multipliers,
/// relative precision 2^-15).
///
/// For the quantiser's multipliers (`0 < mult < 2^15`) and shifts `16..=31`
/// (all of the compiled-in policies') it works in 32 bits: with
/// `acc = hi 2^16 + lo` (`lo` the low 16 bits, unsigned),
/// `floor((acc mult + 2^(shift-1)) / 2^shift) =
/// floor((hi mult + floor((lo mult + 2^(shift-1)) / 2^16)) / 2^(shift-16))`,
/// exactly (nested floor divisions by powers of two), with `|hi mult| <= 2^30`
/// and `lo mult + 2^(shift-1) < 2^32`. Two 32-bit multiplies instead of a
/// 32x32->64 multiply and two 64-bit shifts, which are library calls on a
/// Cortex-M0. Other arguments take the 64-bit path; both give the same
/// result (tested over the whole range).
///
/// ```
/// use controller::quant::fixed::requant;
/// assert_eq!(requant(1000, 1 << 14, 15), 500); // * 0.5
/// assert_eq!(requant(-3, 1 << 14, 15), -1);    // -1.5 rounds up to -1
/// assert_eq!(requant(-3 << 16, 1 << 14, 17), -24576); // the 32-bit path
/// assert_eq!(requant(i32::MIN, 32767, 16), -1073709056);
/// ```
#[inline]
pub const fn requant(acc: i32, mult: i32, shift: u8) -> i32 {
    if mult > 0 && mult < 1 << 15 && shift >= 16 && shift <= 31 {
        let hi = (acc >> 16) * mult;
        let lo = (acc as u32 & 0xffff) * mult as u32 + (1u32 << (shift - 1));
        (hi + (lo >> 16) as i32) >> (shift - 16)
    } else {
        sat_i32(round_shift(acc as i64 * mult as i64, shift))
    }
}

/// `atan(2^-i)` in Q30 for `i = 0..30`: the CORDIC micro-rotation angles.
/// Computed by the compiler from the series of `atan` (`pi/4` for `i = 0`).
const fn atan_table() -> [i32; CORDIC_ITERS] {
    let mut t = [0i32; CORDIC_ITERS];
    t[0] = (core::f64::consts::FRAC_PI_4 * (1u64 << 30) as f64 + 0.5) as i32;
    let mut i = 1;
    while i < CORDIC_ITERS {
        let x = 1.0 / (1u64 << i) as f64;
        // atan x = x - x^3/3 + x^5/5 - ..., |x| <= 1/2: 40 terms reach 1e-25.
        let (mut sum, mut p, x2) = (0.0f64, x, x * x);
        let mut k = 0;
        while k < 40 {
            let term = p / (2 * k + 1) as f64;
            sum = if k % 2 == 0 { sum + term } else { sum - term };
            p *= x2;
            k += 1;
        }
        t[i] = (sum * (1u64 << 30) as f64 + 0.5) as i32;
        i += 1;
    }
    t
}

/// CORDIC iterations: angle resolution 2^-29 rad, far below Q16's 2^-16.
pub const CORDIC_ITERS: usize = 30;

/// The CORDIC angle table (120 bytes of flash).
pub static ATAN_Q30: [i32; CORDIC_ITERS] = atan_table();

/// `1 / K` in Q30, `K = prod sqrt(1 + 2^-2i)` the CORDIC gain (0.60725293500888).
pub const CORDIC_INV_GAIN_Q30: i32 = 652_032_874;

/// `pi / 2` in Q30.
const HALF_PI_Q30: i32 = 1_686_629_713;

/// A bearing from CORDIC vectoring: `half` in Q30 within `[-pi/2, pi/2]` and
/// whether the vector was turned by `pi` first (then the angle is `half + pi`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bearing {
    /// Angle of the vector after the optional half turn, Q30.
    pub half: i32,
    /// The vector had `x < 0` and was turned by `pi`.
    pub flipped: bool,
    /// The angle in Q16 in `(-PI_Q16, PI_Q16]`.
    pub q16: i32,
}

/// `atan2(y, x)` by CORDIC vectoring (30 iterations, shifts and adds on `i32`
/// after one normalising shift). Result in Q16, in `(-PI_Q16, PI_Q16]`: `(0, 0)`
/// gives 0, `x < 0, y = 0` gives `PI_Q16`. Error under 2 units of Q16 (tested
/// against `libm::atan2`).
///
/// ```
/// use controller::quant::fixed::{atan2_q16, PI_Q16};
/// assert_eq!(atan2_q16(0, 5).q16, 0);
/// assert_eq!(atan2_q16(0, -5).q16, PI_Q16);
/// assert!((atan2_q16(7, 0).q16 - PI_Q16 / 2).abs() <= 1);
/// ```
pub fn atan2_q16(y: i32, x: i32) -> Bearing {
    if x == 0 && y == 0 {
        return Bearing {
            half: 0,
            flipped: false,
            q16: 0,
        };
    }
    let (mut x, mut y) = (i64::from(x), i64::from(y));
    let flipped = x < 0;
    if flipped {
        (x, y) = (-x, -y);
    }
    // Normalise so that max(|x|, |y|) is in [2^28, 2^29): headroom for the
    // CORDIC gain (1.65 * sqrt 2 < 4) in i32, and full precision for short vectors.
    let m = x.unsigned_abs().max(y.unsigned_abs());
    let lz = m.leading_zeros(); // 64 - bits; m >= 1
    let (mut x, mut y) = if lz > 35 {
        let s = lz - 35;
        ((x << s) as i32, (y << s) as i32)
    } else {
        let s = 35 - lz;
        ((x >> s) as i32, (y >> s) as i32)
    };
    let mut z = 0i32;
    for (i, &a) in ATAN_Q30.iter().enumerate() {
        let (dx, dy) = (x >> i, y >> i);
        if y > 0 {
            (x, y, z) = (x + dy, y - dx, z + a);
        } else {
            (x, y, z) = (x - dy, y + dx, z - a);
        }
    }
    let half = z.max(-HALF_PI_Q30).min(HALF_PI_Q30);
    let mut q16 = (half + (1 << 13)) >> 14;
    if flipped {
        q16 += if half <= 0 { PI_Q16 } else { -PI_Q16 };
    }
    Bearing {
        half,
        flipped,
        q16: wrap_q16(q16),
    }
}

/// `(cos b, sin b)` in Q30 for the bearing `b` of [`atan2_q16`], by CORDIC
/// rotation (30 iterations). Within 4e-8 of `libm` (tested).
pub fn sincos_q30(b: Bearing) -> (i32, i32) {
    let (mut x, mut y, mut z) = (CORDIC_INV_GAIN_Q30, 0i32, b.half);
    for (i, &a) in ATAN_Q30.iter().enumerate() {
        let (dx, dy) = (x >> i, y >> i);
        if z >= 0 {
            (x, y, z) = (x - dy, y + dx, z - a);
        } else {
            (x, y, z) = (x + dy, y - dx, z + a);
        }
    }
    if b.flipped {
        (-x, -y)
    } else {
        (x, y)
    }
}

/// Wraps a Q16 angle into `(-PI_Q16, PI_Q16]` (period [`TAU_Q16`]). Angles in
/// range are unchanged; one division only for angles more than a turn out.
///
/// ```
/// use controller::quant::fixed::{wrap_q16, PI_Q16, TAU_Q16};
/// assert_eq!(wrap_q16(-PI_Q16), PI_Q16);
/// assert_eq!(wrap_q16(PI_Q16 + 5), -PI_Q16 + 5);
/// assert_eq!(wrap_q16(3 * TAU_Q16 + 7), 7);
/// assert!(wrap_q16(i32::MIN) > -PI_Q16);
/// ```
pub const fn wrap_q16(a: i32) -> i32 {
    if a > -PI_Q16 && a <= PI_Q16 {
        return a;
    }
    // Turns to take off, by a multiply with 2^40 / TAU (no division routine
    // on a Cortex-M0); exact after the fix-ups, as k is off by at most one.
    const RECIP: i64 = (1i64 << 40) / TAU_Q16 as i64;
    let k = (a as i64 * RECIP) >> 40;
    let mut r = (a as i64 - k * TAU_Q16 as i64) as i32;
    while r > PI_Q16 {
        r -= TAU_Q16;
    }
    while r <= -PI_Q16 {
        r += TAU_Q16;
    }
    r
}

/// Exact conversion of an `f32` to fixed point with `frac` fraction bits,
/// `round(v * 2^frac)` with ties away from zero, saturated to `i32`; `None` for
/// NaN and infinities. Works on the bits only (no float operation): the
/// adapter from a float swarm state to the integer controller.
///
/// ```
/// use controller::quant::fixed::fixed_from_f32;
/// assert_eq!(fixed_from_f32(1.5, 8), Some(384));
/// assert_eq!(fixed_from_f32(-0.001953125, 8), Some(-1)); // -0.5 ulp: away from zero
/// assert_eq!(fixed_from_f32(1e30, 8), Some(i32::MAX));
/// assert_eq!(fixed_from_f32(f32::NAN, 8), None);
/// ```
pub const fn fixed_from_f32(v: f32, frac: u32) -> Option<i32> {
    let bits = v.to_bits();
    let neg = bits >> 31 != 0;
    let exp = ((bits >> 23) & 0xff) as i32;
    if exp == 0xff {
        return None;
    }
    let mant = (bits & 0x7f_ffff) | if exp == 0 { 0 } else { 0x80_0000 };
    // value = mant * 2^(e - 150), e = max(exp, 1); times 2^frac.
    let e = if exp == 0 { 1 } else { exp } - 150 + frac as i32;
    let mag: u64 = if e >= 0 {
        if e > 8 {
            u64::MAX
        } else {
            (mant as u64) << e
        }
    } else if -e > 25 {
        0
    } else {
        let s = (-e) as u32;
        ((mant as u64) + (1u64 << (s - 1))) >> s
    };
    let limit = if neg { 1u64 << 31 } else { (1u64 << 31) - 1 };
    let mag = if mag > limit { limit } else { mag };
    Some(if neg {
        (mag as i64).wrapping_neg() as i32
    } else {
        mag as i32
    })
}

/// Exact conversion of fixed point (`q * 2^-frac`) to the nearest `f32` (exact
/// for `|q| < 2^24`), on the bits only (no float operation).
///
/// ```
/// use controller::quant::fixed::f32_from_fixed;
/// assert_eq!(f32_from_fixed(384, 8), 1.5);
/// assert_eq!(f32_from_fixed(-205887, 16), -205887.0 / 65536.0);
/// assert_eq!(f32_from_fixed(0, 16), 0.0);
/// ```
pub const fn f32_from_fixed(q: i32, frac: u32) -> f32 {
    if q == 0 {
        return 0.0;
    }
    let sign = if q < 0 { 1u32 << 31 } else { 0 };
    let mut m = q.unsigned_abs();
    let top = 31 - m.leading_zeros(); // index of the leading one
    let mut exp = top as i32 - frac as i32 + 127;
    // Round to 24 significant bits, ties to even.
    if top > 23 {
        let s = top - 23;
        let rest = m & ((1 << s) - 1);
        let half = 1u32 << (s - 1);
        m >>= s;
        if rest > half || (rest == half && m & 1 == 1) {
            m += 1;
            if m == 1 << 24 {
                m >>= 1;
                exp += 1;
            }
        }
    } else {
        m <<= 23 - top;
    }
    if exp <= 0 {
        return 0.0; // not reached for the formats used here
    }
    f32::from_bits(sign | ((exp as u32) << 23) | (m & 0x7f_ffff))
}
