//! The integer any-size controller: [`crate::anysize`]'s permutation-invariant
//! network (`phi` per swimmer, mean and max pooling, head) with int8 weights and
//! no float in the encoder or the forward pass, for any swarm of 1 to
//! [`CAPACITY`] swimmers. Design and figures: `controller/INTEGER.md`.
//!
//! # Forward pass (exact integer arithmetic; host and MCU share this code)
//!
//! For a fixed-point swarm state ([`FixedView`]) of `n` swimmers,
//! [`QuantAnySizeRef::act_fixed`]:
//!
//! 1. encodes it with the integer `ego` encoder ([`encode::encode`], the one of
//!    the per-N `ego` policies): `u_i`, `w_i` in Q8 um, `absorbed_i` in 0/1, `r_t`
//!    in Q8 um, and the frame bearing `b`;
//! 2. makes each swimmer's features in Q[`FEATURE_FRAC`] = Q14 ([`features_q14`],
//!    one swimmer at a time: no buffer of feature rows):
//!    `u / 64` and `w / 64` in Q14 are `u` and `w` in Q8 as they are, the flag is
//!    `2^14`, `r_t / 8` is `8 r_t` (all exact: the float features' scales are
//!    powers of two), each saturated at `+-FEATURE_LIMIT` (64, that is 4096 um
//!    for a position: far outside any arena);
//! 3. `phi`: `a_i = tanh_q12(rq(b1_i + sum_j w1[i][j] f_j, rq1_i))` and
//!    `e_i = tanh_q12(rq(b2_i + sum_j w2[i][j] a_j, rq2_i))`, Q15, the per-N
//!    layers' arithmetic ([`super::QuantRef`]);
//! 4. pooling over the swimmers: `sum_k = sum_i e_ik` in `i32` (at most
//!    `64 * 32767`, exact), `mean_k = round(sum_k / n)` by one integer division,
//!    ties away from zero ([`mean_of_sum`]), and `max_k = max_i e_ik`; both Q15;
//! 5. head: `h_i = tanh_q12(rq(b3_i + sum_j w3[i][0][j] mean_j + sum_j w3[i][1][j]
//!    max_j, rq3_i))`, one int8 row of `2 P` weights per unit;
//! 6. `theta = rq(b4 + w4 . h, rq4)` in Q16 rad, clipped as the per-N output
//!    (`[-PI_Q16, PI_Q16]`, `-PI_Q16` turned into `PI_Q16`), then
//!    `theta = wrap(theta + b)`, as `sim::obs::field_angle` does for `ego`.
//!
//! Every sum is exact in `i32` (bounds in [`QuantAnySizeRef::check`]), so the
//! order of the swimmers changes neither the sums nor the max: the answer has
//! the same bits for any permutation of the swimmers (tested). The only
//! division is the mean's, by `n` (on a Cortex-M0 the compiler's `u32` division
//! routine, once per pooled unit).
//!
//! Weight layout: output-major as the per-N integer policy (`w1[i][j]` from
//! feature `j` to unit `i`): the transpose of [`crate::anysize`]'s input-major
//! arrays.

use sim::obs::{Encoding, SwarmView};

use super::encode::{self, FixedView};
use super::fixed::{wrap_q16, ACT_MAX};
use super::{
    check_bias, check_len, check_rq, dense_tanh, dot, fixed_view_of, output_angle, QAction,
    QuantError,
};
use crate::anysize::{CAPACITY, FEATURES, MAX_WIDTH};
use crate::{Action, Controller, Status};

/// Fraction bits of the integer features: `f_q = f * 2^14`.
pub const FEATURE_FRAC: u32 = 14;

/// Largest feature magnitude in Q14 (`2^20`, a feature of 64): keeps the first
/// layer's sums (`4 * 127 * 2^20 + 2^30`) inside `i32`.
pub const FEATURE_LIMIT: i32 = 1 << 20;

/// Q8 position to Q14 feature: `u / 64` is `u_q8 * 2^(14 - 8 - 6)`, the value
/// as it is.
const POS_TO_FEATURE_SHIFT: u32 = 0;

/// Q8 radius to Q14 feature: `r / 8` is `r_q8 * 2^(14 - 8 - 3)`.
const RADIUS_TO_FEATURE_SHIFT: u32 = 3;

/// Length of the `ego` observation of [`CAPACITY`] swimmers.
const EGO_CAPACITY: usize = 3 * CAPACITY + 1;

#[inline]
fn feature(v: i32, shift: u32) -> i32 {
    let lim = FEATURE_LIMIT >> shift;
    v.max(-lim).min(lim) << shift
}

/// Step 2 of the [module docs](self): the Q14 features of one swimmer from its
/// integer `ego` values (`u`, `w` in Q8 um, the absorbed flag) and the target
/// radius `r_t` (Q8 um), each saturated at `+-FEATURE_LIMIT`. The integer
/// counterpart of one row of [`crate::anysize::features`].
///
/// ```
/// use controller::quant::anysize::features_q14;
/// // u = -64 um, w = 32 um, absorbed, r = 8 um: features -1, 0.5, 1, 1 in Q14.
/// assert_eq!(features_q14(-64 * 256, 32 * 256, 1, 8 * 256), [-16384, 8192, 16384, 16384]);
/// assert_eq!(features_q14(i32::MAX, i32::MIN, 0, i32::MAX), [1 << 20, -(1 << 20), 0, 1 << 20]);
/// ```
#[inline]
pub fn features_q14(u: i32, w: i32, absorbed: i32, r_t: i32) -> [i32; FEATURES] {
    [
        feature(u, POS_TO_FEATURE_SHIFT),
        feature(w, POS_TO_FEATURE_SHIFT),
        if absorbed != 0 { 1 << FEATURE_FRAC } else { 0 },
        feature(r_t, RADIUS_TO_FEATURE_SHIFT),
    ]
}

/// `round(sum / n)` with ties away from zero, `0` for `n = 0` (never reached:
/// callers have `n >= 1`). Exact for every `i32` sum.
///
/// ```
/// use controller::quant::anysize::mean_of_sum;
/// assert_eq!(mean_of_sum(7, 2), 4);   // 3.5
/// assert_eq!(mean_of_sum(-7, 2), -4); // -3.5
/// assert_eq!(mean_of_sum(10, 3), 3);  // 3.33
/// assert_eq!(mean_of_sum(-11, 3), -4); // -3.67
/// ```
#[inline]
pub fn mean_of_sum(sum: i32, n: u32) -> i32 {
    let m = u64::from(sum.unsigned_abs());
    let n = u64::from(n);
    let q = (m + n / 2).checked_div(n).unwrap_or(0) as i32;
    if sum < 0 {
        -q
    } else {
        q
    }
}

/// An integer any-size policy with compile-time widths: `phi` of `P` units, a
/// head of `R`. Plain data: a quantised file (written by
/// `quantise::quantise_anysize`, feature `std`) declares one `static` of it.
/// Flash: `4 P + P^2 + 2 P R + R` int8 weights and `P + P + R + 1` `i32` biases
/// and requantisations (5 B each): 3.5 KiB for `P = R = 32`.
///
/// ```
/// use controller::quant::anysize::QuantAnySize;
/// use controller::quant::{FixedTarget, FixedView};
/// use controller::Status;
/// // One unit everywhere, all weights 0, output bias 0.5 rad (Q16, times 2^-14 * 2^14).
/// static P: QuantAnySize<1, 1> = QuantAnySize {
///     w1: [[0; 4]], b1: [0], rq1_mult: [1 << 14], rq1_shift: [15],
///     w2: [[0]], b2: [0], rq2_mult: [1 << 14], rq2_shift: [15],
///     w3: [[[0], [0]]], b3: [0], rq3_mult: [1 << 14], rq3_shift: [15],
///     w4: [0], b4: 1 << 15, rq4_mult: [1 << 14], rq4_shift: [14],
/// };
/// assert!(P.check().is_ok());
/// // Target along +x of the swimmers: the ego frame is the world's, so 0.5 rad.
/// for n in [1usize, 7, 64] {
///     let (x, z) = (vec![0i32; n], vec![false; n]);
///     let view = FixedView { x: &x, y: &x, phi: &x, absorbed: &z,
///         target: FixedTarget { x: 2560, y: 0, r: 512 } };
///     assert_eq!(P.act_fixed(&view).theta_m, 1 << 15);
/// }
/// let (x, z) = (vec![0i32; 65], vec![false; 65]);
/// let view = FixedView { x: &x, y: &x, phi: &x, absorbed: &z,
///     target: FixedTarget { x: 2560, y: 0, r: 512 } };
/// assert_eq!(P.act_fixed(&view).status, Status::TooManySwimmers);
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct QuantAnySize<const P: usize, const R: usize> {
    /// `phi`'s first layer, output-major: `w1[i][j]` from feature `j` to unit `i`.
    pub w1: [[i8; FEATURES]; P],
    /// Its biases, in each unit's accumulator scale.
    pub b1: [i32; P],
    /// Requantisation to the Q12 `tanh` input: multiplier.
    pub rq1_mult: [i16; P],
    /// ... and shift.
    pub rq1_shift: [u8; P],
    /// `phi`'s second layer, output-major.
    pub w2: [[i8; P]; P],
    /// Its biases.
    pub b2: [i32; P],
    /// Requantisation: multiplier.
    pub rq2_mult: [i16; P],
    /// ... and shift.
    pub rq2_shift: [u8; P],
    /// Head: `w3[i][0][j]` from the pooled mean `j`, `w3[i][1][j]` from the max.
    pub w3: [[[i8; P]; 2]; R],
    /// Head biases.
    pub b3: [i32; R],
    /// Requantisation: multiplier.
    pub rq3_mult: [i16; R],
    /// ... and shift.
    pub rq3_shift: [u8; R],
    /// Output layer.
    pub w4: [i8; R],
    /// Output bias.
    pub b4: i32,
    /// Requantisation of the output to Q16 rad: multiplier.
    pub rq4_mult: [i16; 1],
    /// ... and shift.
    pub rq4_shift: [u8; 1],
}

/// An integer any-size policy over borrowed slices with runtime widths: the one
/// forward pass, used by [`QuantAnySize`] and by the quantiser. Same fields,
/// the matrices flattened output-major (`w1[i * 4 + j]`, `w3[i * 2P + j]` with
/// the mean's `P` inputs first).
#[derive(Debug, Clone, Copy)]
#[allow(missing_docs)]
pub struct QuantAnySizeRef<'a> {
    /// Width `P` of `phi`.
    pub phi_hidden: usize,
    /// Width `R` of the head.
    pub head_hidden: usize,
    pub w1: &'a [i8],
    pub b1: &'a [i32],
    pub rq1_mult: &'a [i16],
    pub rq1_shift: &'a [u8],
    pub w2: &'a [i8],
    pub b2: &'a [i32],
    pub rq2_mult: &'a [i16],
    pub rq2_shift: &'a [u8],
    pub w3: &'a [i8],
    pub b3: &'a [i32],
    pub rq3_mult: &'a [i16],
    pub rq3_shift: &'a [u8],
    pub w4: &'a [i8],
    pub b4: i32,
    pub rq4_mult: i16,
    pub rq4_shift: u8,
}

impl QuantAnySizeRef<'_> {
    /// Checks what the forward pass relies on: widths `1..=MAX_WIDTH`, lengths,
    /// shifts in `1..=62`, multipliers positive, biases within `+-2^30`. With
    /// features at most `2^20` and activations at most `32767`, every sum is then
    /// exact in `i32`: `4 * 127 * 2^20`, `64 * 127 * 32767` and
    /// `128 * 127 * 32767` are all below `2^30`. `const`: compiled-in policies
    /// are checked at compile time.
    pub const fn check(&self) -> Result<(), QuantError> {
        let (p, r) = (self.phi_hidden, self.head_hidden);
        if p == 0 || p > MAX_WIDTH || r == 0 || r > MAX_WIDTH {
            return Err(QuantError::BadSizes);
        }
        tri!(check_len(self.w1.len(), FEATURES * p));
        tri!(check_len(self.b1.len(), p));
        tri!(check_len(self.w2.len(), p * p));
        tri!(check_len(self.b2.len(), p));
        tri!(check_len(self.w3.len(), 2 * p * r));
        tri!(check_len(self.b3.len(), r));
        tri!(check_len(self.w4.len(), r));
        tri!(check_rq("rq1", self.rq1_mult, self.rq1_shift));
        tri!(check_rq("rq2", self.rq2_mult, self.rq2_shift));
        tri!(check_rq("rq3", self.rq3_mult, self.rq3_shift));
        tri!(check_rq("rq4", &[self.rq4_mult], &[self.rq4_shift]));
        tri!(check_len(self.rq1_mult.len(), p));
        tri!(check_len(self.rq2_mult.len(), p));
        tri!(check_len(self.rq3_mult.len(), r));
        tri!(check_bias("b1", self.b1));
        tri!(check_bias("b2", self.b2));
        tri!(check_bias("b3", self.b3));
        check_bias("b4", &[self.b4])
    }

    /// `theta_m` (Q16 rad) for a fixed-point swarm of 1 to [`CAPACITY`]
    /// swimmers ([module docs](self)). Never panics: slices that disagree are
    /// [`Status::LengthMismatch`], no swimmer [`Status::NoSwimmers`], more than
    /// [`CAPACITY`] [`Status::TooManySwimmers`], `r <= 0`
    /// [`Status::InvalidTarget`], arrays that do not fit their widths
    /// [`Status::InvalidPolicy`]; each with `theta_m = 0`. Stack: the `ego`
    /// observation of [`CAPACITY`] swimmers (772 B) and `6 * 64` `i32`s
    /// (1.5 KiB).
    pub fn act_fixed(&self, view: &FixedView<'_>) -> QAction {
        let n = view.x.len();
        if view.y.len() != n || view.phi.len() != n || view.absorbed.len() != n {
            return QAction::failed(Status::LengthMismatch);
        }
        if n == 0 {
            return QAction::failed(Status::NoSwimmers);
        }
        if n > CAPACITY {
            return QAction::failed(Status::TooManySwimmers);
        }
        if view.target.r <= 0 {
            return QAction::failed(Status::InvalidTarget);
        }
        let mut ego = [0i32; EGO_CAPACITY];
        let Some((len, turn)) = encode::encode(Encoding::Ego, view, &mut ego) else {
            return QAction::failed(Status::InvalidPolicy);
        };
        match ego.get(..len).and_then(|e| self.forward(e)) {
            Some(a) => QAction {
                theta_m: wrap_q16(a + turn),
                status: Status::Ok,
            },
            None => QAction::failed(Status::InvalidPolicy),
        }
    }

    /// Steps 2 to 6 without the turn, on an integer `ego` observation of `n`
    /// swimmers (`3 n + 1` values, `1 <= n <= CAPACITY`): the angle in the `ego`
    /// frame, Q16 rad, in `(-PI_Q16, PI_Q16]`. `None` when a length disagrees.
    pub fn forward(&self, ego: &[i32]) -> Option<i32> {
        let (p, r) = (self.phi_hidden, self.head_hidden);
        let (&r_t, rows) = ego.split_last()?;
        let n = rows.len() / 3;
        if n == 0 || n > CAPACITY || rows.len() % 3 != 0 {
            return None;
        }
        let mut a = [0i32; MAX_WIDTH];
        let mut e = [0i32; MAX_WIDTH];
        let mut sum = [0i32; MAX_WIDTH];
        // [mean; max], the head's input.
        let mut pooled = [-ACT_MAX; 2 * MAX_WIDTH];
        let (a, e, sum) = (a.get_mut(..p)?, e.get_mut(..p)?, sum.get_mut(..p)?);
        let pooled = pooled.get_mut(..2 * p)?;
        for row in rows.chunks_exact(3) {
            let [u, w, absorbed] = *row else {
                return None;
            };
            let f = features_q14(u, w, absorbed, r_t);
            dense_tanh(self.w1, self.b1, self.rq1_mult, self.rq1_shift, &f, a)?;
            dense_tanh(self.w2, self.b2, self.rq2_mult, self.rq2_shift, a, e)?;
            let (_, max) = pooled.split_at_mut(p);
            for ((s, m), &v) in sum.iter_mut().zip(max.iter_mut()).zip(e.iter()) {
                *s += v;
                if v > *m {
                    *m = v;
                }
            }
        }
        for (m, &s) in pooled.iter_mut().zip(sum.iter()) {
            *m = mean_of_sum(s, n as u32);
        }
        let mut h = [0i32; MAX_WIDTH];
        let h = h.get_mut(..r)?;
        dense_tanh(self.w3, self.b3, self.rq3_mult, self.rq3_shift, pooled, h)?;
        let acc = self.b4.wrapping_add(dot(self.w4, h));
        Some(output_angle(acc, self.rq4_mult, self.rq4_shift))
    }

    /// `theta_m` for a float swarm state, through the exact conversion to fixed
    /// point (no float instruction), as [`super::QuantRef::act_view_q`]: NaN or
    /// infinity is [`Status::NonFiniteInput`].
    pub fn act_view_q(&self, view: &SwarmView<'_>) -> QAction {
        let mut x = [0i32; CAPACITY];
        let mut y = [0i32; CAPACITY];
        let mut phi = [0i32; CAPACITY];
        match fixed_view_of(view, &mut x, &mut y, &mut phi) {
            Ok(v) => self.act_fixed(&v),
            Err(status) => QAction::failed(status),
        }
    }
}

impl Controller for QuantAnySizeRef<'_> {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        let a = self.act_view_q(view);
        Action {
            theta_m: a.theta_m_f32(),
            status: a.status,
        }
    }
}

impl<const P: usize, const R: usize> QuantAnySize<P, R> {
    /// The arrays as a [`QuantAnySizeRef`].
    pub const fn parts(&self) -> QuantAnySizeRef<'_> {
        QuantAnySizeRef {
            phi_hidden: P,
            head_hidden: R,
            w1: self.w1.as_flattened(),
            b1: &self.b1,
            rq1_mult: &self.rq1_mult,
            rq1_shift: &self.rq1_shift,
            w2: self.w2.as_flattened(),
            b2: &self.b2,
            rq2_mult: &self.rq2_mult,
            rq2_shift: &self.rq2_shift,
            w3: self.w3.as_flattened().as_flattened(),
            b3: &self.b3,
            rq3_mult: &self.rq3_mult,
            rq3_shift: &self.rq3_shift,
            w4: &self.w4,
            b4: self.b4,
            rq4_mult: self.rq4_mult[0],
            rq4_shift: self.rq4_shift[0],
        }
    }

    /// [`QuantAnySizeRef::check`] on this policy.
    pub const fn check(&self) -> Result<(), QuantError> {
        self.parts().check()
    }

    /// [`QuantAnySizeRef::act_fixed`].
    pub fn act_fixed(&self, view: &FixedView<'_>) -> QAction {
        self.parts().act_fixed(view)
    }

    /// [`QuantAnySizeRef::act_view_q`].
    pub fn act_view_q(&self, view: &SwarmView<'_>) -> QAction {
        self.parts().act_view_q(view)
    }
}

impl<const P: usize, const R: usize> Controller for QuantAnySize<P, R> {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        Controller::act_view(&self.parts(), view)
    }
}
