//! The integer controller's arithmetic written plainly in i64 (no saturating
//! tricks, no 32-bit requantisation path): the independent reference that the
//! per-N and the any-size integer policies are compared with, bit for bit.

use controller::quant::fixed::TANH_TABLE;

/// `v`, asserting that it fits the i32 accumulator the controller uses.
pub fn fits(v: i64) -> i64 {
    assert!(
        v >= i64::from(i32::MIN) && v <= i64::from(i32::MAX),
        "i32 overflow: {v}"
    );
    v
}

/// `v / 2^s`, rounded half up.
pub fn rshift(v: i64, s: u8) -> i64 {
    (v + (1i64 << (s - 1))) >> s
}

/// The table `tanh` of a Q12 argument, in Q15: linear between the table's
/// entries every 128, saturated from 8.
pub fn tanh(t: i64) -> i64 {
    let a = t.abs();
    let y = if a >= 8 * 4096 {
        32767
    } else {
        let k = (a / 128) as usize;
        let (lo, hi) = (i64::from(TANH_TABLE[k]), i64::from(TANH_TABLE[k + 1]));
        lo + ((hi - lo) * (a % 128) + 64) / 128
    };
    if t < 0 {
        -y
    } else {
        y
    }
}

/// One dense tanh layer of `h` units over `x`: i32 sums of int8 weights and the
/// bias, requantised by `m[i] / 2^s[i]`, saturated to i32, then [`tanh`].
pub fn layer(x: &[i64], w: &[i8], b: &[i32], m: &[i16], s: &[u8], h: usize) -> Vec<i64> {
    let n_in = x.len();
    (0..h)
        .map(|i| {
            let mut acc = i64::from(b[i]);
            for (j, &xj) in x.iter().enumerate() {
                acc = fits(acc + i64::from(w[i * n_in + j]) * xj);
            }
            let t =
                rshift(acc * i64::from(m[i]), s[i]).clamp(i64::from(i32::MIN), i64::from(i32::MAX));
            tanh(t)
        })
        .collect()
}
