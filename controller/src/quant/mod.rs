//! The integer controller: an int8 version of a trained [`crate::Policy`] whose
//! forward pass and observation encoder use no float at all, for Cortex-M0,
//! M0+ and M3 parts without an FPU (where soft-float makes the 9 kMAC f32
//! network slow). Design, figures and the commands behind them:
//! `controller/INTEGER.md`.
//!
//! # Forward pass (exact integer arithmetic; host and MCU share this code)
//!
//! For a fixed-point swarm state ([`FixedView`]: positions Q8 um, angles Q16
//! rad), [`QuantPolicy::act_fixed`]:
//!
//! 1. encodes it with the integer encoder ([`encode::encode`]) into `q_j`, each
//!    in its input's quantum (2^-8 um, 2^-16 rad, or 1 for a flag);
//! 2. normalises each input with the frozen `(o - mean) / sqrt(var + eps)`
//!    and the clip to `[-10, 10]` folded into integers by the quantiser:
//!    `d = clamp(q_j - in_offset_j, -in_range_j, in_range_j)`,
//!    `z_j = clamp((d * in_mult_j + in_bias_j + half) >> in_shift_j, -32767, 32767)`
//!    with `half = 2^in_shift_j / 2`, where `z_j = 32767` stands for `10` (an
//!    `i16`-range activation) and `in_bias_j` is the fraction of the mean that
//!    the integer offset could not hold (for a 0/1 flag with mean 0.45 that is
//!    most of it), times `in_mult_j`;
//! 3. `h1_i = tanh_q12(rq(b1_i + sum_j w1[i][j] z_j, rq1_i))`: `w1` int8 with one
//!    scale per output channel, the sum in `i32` (no overflow: `|sum| <=
//!    OBS * 127 * 32767 < 2^30`), `rq` the requantisation to the Q12 `tanh`
//!    input by a 15-bit multiplier and a shift ([`fixed::requant`]), `tanh_q12`
//!    the 257-entry table with interpolation, output Q15;
//! 4. `h2_i` the same with `w2`, `b2`, `rq2` over `h1`;
//! 5. `theta = rq(b3 + sum_j w3_j h2_j, rq3)` in Q16 rad, clipped to
//!    `[-PI_Q16, PI_Q16]`, `-PI_Q16` turned into `PI_Q16`;
//! 6. for `ego` only, `theta = wrap(theta + b)` with the frame bearing `b` of
//!    the encoder, as `sim::obs::field_angle` does in float.
//!
//! Sums are exact in `i32`, so their order does not matter: any correct
//! implementation gives the same bits (`tests/quant.rs` checks this one against
//! a plain reference). Products are 32x32 -> 32 bits except the `2 H + 1`
//! requantisations and the encoder's rotation, which are 32x32 -> 64.
//!
//! Weight layout: output-major, `w1[i][j]` from input `j` to hidden unit `i`
//! (PyTorch's `[out][in]`, the transpose of the float policy's input-major
//! arrays), so that each unit's sum is one dot product with its accumulator in
//! a register, the cheapest loop on a Cortex-M0.
//!
//! # Safety contract
//!
//! As the float controller's: [`QuantPolicy::act_fixed`] never panics, and
//! returns a `theta_m` in `(-PI_Q16, PI_Q16]` with [`Status::Ok`], or `0` with
//! the status that says why not. Integers cannot be NaN: out-of-range values
//! saturate (positions at 2^23 Q8, every activation at its clip), which the
//! float controller does too for huge finite inputs. The float adapter
//! ([`QuantPolicy::act_view`], [`crate::Controller`]) maps NaN and infinities
//! to [`Status::NonFiniteInput`].

// `max(lo).min(hi)` instead of `clamp`, which asserts `lo <= hi`: a panic
// path in principle, and the firmware images are checked for those.
#![allow(clippy::manual_clamp)]

use sim::obs::{Encoding, SwarmView};
use sim::MAX_SWIMMERS;

use crate::{Action, Controller, Status, MAX_OBS};

/// Largest hidden layer width a [`QuantPolicy`] accepts: 64, the width of every
/// network quantised so far (a float [`crate::PolicyRef`] takes up to
/// [`crate::MAX_HIDDEN`]).
pub const MAX_HIDDEN: usize = 64;

pub mod encode;
pub mod fixed;
pub mod policies;
#[cfg(feature = "std")]
pub mod quantise;

pub use encode::{FixedTarget, FixedView};
pub use policies::{QuantExported, QuantMeta};

use fixed::{requant, tanh_q12, wrap_q16, ACT_MAX, ANGLE_FRAC, PI_Q16, POS_FRAC};

/// `theta_m` in Q16 rad and its [`Status`]: the integer controller's answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QAction {
    /// Field angle, Q16 rad, in `(-PI_Q16, PI_Q16]`; `0` unless `status` is `Ok`.
    pub theta_m: i32,
    /// Whether `theta_m` is the policy's answer.
    pub status: Status,
}

impl QAction {
    /// A failed call: `theta_m = 0` ([`crate::SAFE_THETA_M`]) and `status`.
    pub const fn failed(status: Status) -> QAction {
        QAction { theta_m: 0, status }
    }

    /// `theta_m` in radians as `f32` (exact; bit operations only).
    pub const fn theta_m_f32(self) -> f32 {
        fixed::f32_from_fixed(self.theta_m, ANGLE_FRAC)
    }
}

/// A quantised policy with compile-time sizes: `OBS` inputs, `H` hidden units.
/// Plain data, so a quantised file (written by `quantise`, feature `std`)
/// declares one `static` of it. Flash: `OBS H + H^2 + H` int8 weights, `2 H + 1`
/// `i32` biases, `2 H + 1` requantisations (5 B each), `OBS` input stages
/// (13 B each): 11.2 KiB for `OBS = 76`, `H = 64`.
///
/// ```
/// use controller::quant::{QuantPolicy, FixedView, FixedTarget};
/// use controller::sim::obs::Encoding;
/// use controller::Status;
/// // One swimmer, `relative` (4 inputs), 1 hidden unit, output bias 0.5 rad.
/// static P: QuantPolicy<4, 1> = QuantPolicy {
///     encoding: Encoding::Relative, swimmers: 1,
///     in_offset: [0; 4], in_range: [1 << 16; 4], in_mult: [1 << 14; 4], in_shift: [15; 4],
///     in_bias: [0; 4],
///     w1: [[0; 4]], b1: [0], rq1_mult: [1 << 14], rq1_shift: [15],
///     w2: [[0]], b2: [0], rq2_mult: [1 << 14], rq2_shift: [15],
///     w3: [0], b3: 1 << 15, rq3_mult: [1 << 14], rq3_shift: [14],
/// };
/// assert!(P.check().is_ok());
/// let view = FixedView { x: &[0], y: &[0], phi: &[0], absorbed: &[false],
///     target: FixedTarget { x: 2560, y: 0, r: 512 } };
/// let a = P.act_fixed(&view);
/// assert_eq!((a.theta_m, a.status), (1 << 15, Status::Ok)); // 0.5 rad in Q16
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct QuantPolicy<const OBS: usize, const H: usize = 64> {
    /// Observation encoding the float policy was trained on.
    pub encoding: Encoding,
    /// Swarm size (`encoding.len(swimmers) == OBS`).
    pub swimmers: usize,
    /// Frozen observation mean, in each input's quantum.
    pub in_offset: [i32; OBS],
    /// `|q - offset|` beyond which the normalised input is clipped anyway.
    pub in_range: [i32; OBS],
    /// Normalisation multiplier: `z = (q - offset) * in_mult / 2^in_shift`.
    pub in_mult: [i16; OBS],
    /// Normalisation shift (0..=31).
    pub in_shift: [u8; OBS],
    /// What the rounding of `in_offset` left of the mean, times `in_mult`.
    pub in_bias: [i16; OBS],
    /// First layer, output-major: `w1[i][j]` from input `j` to unit `i`.
    pub w1: [[i8; OBS]; H],
    /// First layer biases, in each unit's accumulator scale.
    pub b1: [i32; H],
    /// Requantisation of the first layer's sums to the Q12 `tanh` input: multiplier.
    pub rq1_mult: [i16; H],
    /// ... and shift.
    pub rq1_shift: [u8; H],
    /// Second layer, output-major.
    pub w2: [[i8; H]; H],
    /// Second layer biases.
    pub b2: [i32; H],
    /// Requantisation of the second layer: multiplier.
    pub rq2_mult: [i16; H],
    /// ... and shift.
    pub rq2_shift: [u8; H],
    /// Output layer.
    pub w3: [i8; H],
    /// Output bias.
    pub b3: i32,
    /// Requantisation of the output to Q16 rad: multiplier (a one-element
    /// array so that every requantisation is written alike).
    pub rq3_mult: [i16; 1],
    /// ... and shift.
    pub rq3_shift: [u8; 1],
}

/// Why a [`QuantPolicy`]'s data is unusable (found by [`QuantPolicy::check`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QuantError {
    /// `encoding.len(swimmers) != OBS`, `swimmers` is 0 or above
    /// [`MAX_SWIMMERS`], or `H` is 0 or above [`MAX_HIDDEN`].
    BadSizes,
    /// The encoding has no integer encoder (`mean`, `mean-free`).
    UnsupportedEncoding,
    /// A requantisation shift is outside `1..=62`, or its multiplier is not positive.
    BadRequant {
        /// Which array.
        array: &'static str,
        /// Index of the bad entry.
        index: usize,
    },
    /// An input stage could overflow `i32` (`(range + 1) * mult + |bias| +
    /// 2^shift` too large) or has a negative range, a multiplier that is not
    /// positive, a shift above 31 or an offset beyond 2^28.
    BadInput {
        /// Index of the input.
        index: usize,
    },
    /// A bias is beyond `+-2^30` (the sums could overflow).
    BadBias {
        /// Which array.
        array: &'static str,
        /// Index.
        index: usize,
    },
}

impl core::fmt::Display for QuantError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            QuantError::BadSizes => {
                f.write_str("sizes disagree with the encoding and swimmer count")
            }
            QuantError::UnsupportedEncoding => {
                f.write_str("the encoding has no integer encoder (mean, mean-free)")
            }
            QuantError::BadRequant { array, index } => {
                write!(
                    f,
                    "`{array}`[{index}]: shift outside 1..=62 or multiplier <= 0"
                )
            }
            QuantError::BadInput { index } => {
                write!(f, "input stage {index} could overflow i32")
            }
            QuantError::BadBias { array, index } => {
                write!(f, "`{array}`[{index}] is beyond +-2^30")
            }
        }
    }
}

impl core::error::Error for QuantError {}

/// Largest bias magnitude: keeps `bias + sum` inside `i32`.
pub const BIAS_LIMIT: i32 = 1 << 30;

const fn check_rq(array: &'static str, m: &[i16], s: &[u8]) -> Result<(), QuantError> {
    if m.len() != s.len() {
        return Err(QuantError::BadSizes);
    }
    let mut i = 0;
    while i < m.len() {
        if m[i] <= 0 || s[i] < 1 || s[i] > 62 {
            return Err(QuantError::BadRequant { array, index: i });
        }
        i += 1;
    }
    Ok(())
}

const fn check_bias(array: &'static str, b: &[i32]) -> Result<(), QuantError> {
    let mut i = 0;
    while i < b.len() {
        if b[i] > BIAS_LIMIT || b[i] < -BIAS_LIMIT {
            return Err(QuantError::BadBias { array, index: i });
        }
        i += 1;
    }
    Ok(())
}

/// `?` for `const fn`.
macro_rules! tri {
    ($e:expr) => {
        match $e {
            Ok(v) => v,
            Err(e) => return Err(e),
        }
    };
}

// After `tri!`, which it uses.
pub mod anysize;

/// A quantised policy over borrowed slices with runtime sizes: the one
/// forward pass, used by [`QuantPolicy`] (the compiled-in, fixed-size form)
/// and by the quantiser (owned vectors). Same fields as [`QuantPolicy`], the
/// matrices flattened output-major (`w1[i * OBS + j]`).
#[derive(Debug, Clone, Copy)]
pub struct QuantRef<'a> {
    /// Observation encoding.
    pub encoding: Encoding,
    /// Swarm size.
    pub swimmers: usize,
    /// Hidden width `H`.
    pub hidden: usize,
    /// `[OBS]`.
    pub in_offset: &'a [i32],
    /// `[OBS]`.
    pub in_range: &'a [i32],
    /// `[OBS]`.
    pub in_mult: &'a [i16],
    /// `[OBS]`.
    pub in_shift: &'a [u8],
    /// `[OBS]`.
    pub in_bias: &'a [i16],
    /// `[H][OBS]` flattened.
    pub w1: &'a [i8],
    /// `[H]`.
    pub b1: &'a [i32],
    /// `[H]`.
    pub rq1_mult: &'a [i16],
    /// `[H]`.
    pub rq1_shift: &'a [u8],
    /// `[H][H]` flattened.
    pub w2: &'a [i8],
    /// `[H]`.
    pub b2: &'a [i32],
    /// `[H]`.
    pub rq2_mult: &'a [i16],
    /// `[H]`.
    pub rq2_shift: &'a [u8],
    /// `[H]`.
    pub w3: &'a [i8],
    /// Output bias.
    pub b3: i32,
    /// Output requantisation multiplier.
    pub rq3_mult: i16,
    /// Output requantisation shift.
    pub rq3_shift: u8,
}

const fn check_len(n: usize, want: usize) -> Result<(), QuantError> {
    if n == want {
        Ok(())
    } else {
        Err(QuantError::BadSizes)
    }
}

impl QuantRef<'_> {
    /// Observation length implied by the encoding and swimmer count.
    pub const fn obs_len(&self) -> usize {
        self.encoding.len(self.swimmers)
    }

    /// Checks what the forward pass relies on for exactness (no `i32`
    /// overflow, shifts in range, sizes). `const`: the compiled-in quantised
    /// policies are checked at compile time ([`policies::ALL`]).
    pub const fn check(&self) -> Result<(), QuantError> {
        let (n, h) = (self.swimmers, self.hidden);
        if n == 0 || n > MAX_SWIMMERS || h == 0 || h > MAX_HIDDEN {
            return Err(QuantError::BadSizes);
        }
        let obs = self.encoding.len(n);
        if obs > MAX_OBS {
            return Err(QuantError::BadSizes);
        }
        if matches!(self.encoding, Encoding::Mean | Encoding::MeanFree) {
            return Err(QuantError::UnsupportedEncoding);
        }
        tri!(check_len(self.in_offset.len(), obs));
        tri!(check_len(self.in_range.len(), obs));
        tri!(check_len(self.in_mult.len(), obs));
        tri!(check_len(self.in_shift.len(), obs));
        tri!(check_len(self.in_bias.len(), obs));
        tri!(check_len(self.w1.len(), obs * h));
        tri!(check_len(self.w2.len(), h * h));
        tri!(check_len(self.w3.len(), h));
        tri!(check_len(self.b1.len(), h));
        tri!(check_len(self.b2.len(), h));
        tri!(check_len(self.rq1_mult.len(), h));
        tri!(check_len(self.rq1_shift.len(), h));
        tri!(check_len(self.rq2_mult.len(), h));
        tri!(check_len(self.rq2_shift.len(), h));
        tri!(check_rq("rq1", self.rq1_mult, self.rq1_shift));
        tri!(check_rq("rq2", self.rq2_mult, self.rq2_shift));
        tri!(check_rq("rq3", &[self.rq3_mult], &[self.rq3_shift]));
        let mut j = 0;
        while j < obs {
            let (r, m, s, b) = (
                self.in_range[j],
                self.in_mult[j],
                self.in_shift[j],
                self.in_bias[j],
            );
            let worst = (r as i64 + 1) * m as i64 + (b as i64).abs();
            if r < 0
                || s > 31
                || worst >= i32::MAX as i64
                || self.in_offset[j].unsigned_abs() > 1 << 28
            {
                return Err(QuantError::BadInput { index: j });
            }
            j += 1;
        }
        tri!(check_bias("b1", self.b1));
        tri!(check_bias("b2", self.b2));
        check_bias("b3", &[self.b3])
    }

    /// `theta_m` (Q16 rad) for a fixed-point swarm state, with the caller's
    /// buffers (`q` and `z` at least `OBS`, `h1` and `h2` at least `H` long,
    /// else [`Status::InvalidPolicy`]). Never panics.
    pub fn act_fixed_with(
        &self,
        view: &FixedView<'_>,
        q: &mut [i32],
        z: &mut [i32],
        h1: &mut [i32],
        h2: &mut [i32],
    ) -> QAction {
        let n = view.x.len();
        if view.y.len() != n || view.phi.len() != n || view.absorbed.len() != n {
            return QAction::failed(Status::LengthMismatch);
        }
        if n == 0 {
            return QAction::failed(Status::NoSwimmers);
        }
        if n != self.swimmers {
            return QAction::failed(Status::SwarmSizeMismatch);
        }
        if view.target.r <= 0 {
            return QAction::failed(Status::InvalidTarget);
        }
        let Some((len, turn)) = encode::encode(self.encoding, view, q) else {
            return QAction::failed(Status::InvalidPolicy);
        };
        let (Some(q), Some(z)) = (q.get(..len), z.get_mut(..len)) else {
            return QAction::failed(Status::InvalidPolicy);
        };
        let Some(a) = self.forward_with(q, z, h1, h2) else {
            return QAction::failed(Status::InvalidPolicy);
        };
        let theta = if matches!(self.encoding, Encoding::Ego) {
            wrap_q16(a + turn)
        } else {
            a
        };
        QAction {
            theta_m: theta,
            status: Status::Ok,
        }
    }

    /// Steps 2 to 5 of the [module docs](self) on an encoded observation `q`
    /// (the integer encoder's output, length `OBS`): the angle in the
    /// encoding's frame, Q16 rad, in `(-PI_Q16, PI_Q16]`. `z` (length `OBS`)
    /// receives the normalised inputs, `h1` and `h2` (at least `H`) the hidden
    /// activations. `None` when a length disagrees.
    pub fn forward_with(
        &self,
        q: &[i32],
        z: &mut [i32],
        h1: &mut [i32],
        h2: &mut [i32],
    ) -> Option<i32> {
        let (obs, h) = (self.in_offset.len(), self.hidden);
        if q.len() != obs || z.len() != obs || obs == 0 {
            return None;
        }
        let (h1, h2) = (h1.get_mut(..h)?, h2.get_mut(..h)?);
        self.normalise(q, z);
        dense_tanh(self.w1, self.b1, self.rq1_mult, self.rq1_shift, z, h1)?;
        dense_tanh(self.w2, self.b2, self.rq2_mult, self.rq2_shift, h1, h2)?;
        let acc = self.b3.wrapping_add(dot(self.w3, h2));
        Some(output_angle(acc, self.rq3_mult, self.rq3_shift))
    }

    /// Step 2: the integer normalisation of every input.
    fn normalise(&self, q: &[i32], z: &mut [i32]) {
        let stages = self
            .in_offset
            .iter()
            .zip(self.in_range)
            .zip(self.in_mult)
            .zip(self.in_shift)
            .zip(self.in_bias);
        for ((&qj, zj), ((((&off, &range), &mult), &shift), &bias)) in
            q.iter().zip(z.iter_mut()).zip(stages)
        {
            // Saturating: an input near the ends of i32 clamps to its range, never wraps.
            let d = qj.saturating_sub(off).max(-range).min(range);
            // |d * mult + bias + half| < 2^31 by `check`, which also keeps the
            // shift in 0..=31.
            let s = u32::from(shift) & 31;
            let half = (1i32 << s) >> 1;
            let v = d
                .wrapping_mul(i32::from(mult))
                .wrapping_add(i32::from(bias) + half)
                >> s;
            *zj = v.max(-ACT_MAX).min(ACT_MAX);
        }
    }

    /// `theta_m` for a float swarm state, through the exact conversion to fixed
    /// point ([`fixed::fixed_from_f32`]: bit operations, no float instruction).
    /// NaN or infinity anywhere is [`Status::NonFiniteInput`]; more than
    /// [`MAX_SWIMMERS`] swimmers is [`Status::TooManySwimmers`]. Buffers of
    /// [`MAX_OBS`] and [`MAX_HIDDEN`] on the stack (2.6 KiB).
    pub fn act_view_q(&self, view: &SwarmView<'_>) -> QAction {
        let mut x = [0i32; MAX_SWIMMERS];
        let mut y = [0i32; MAX_SWIMMERS];
        let mut phi = [0i32; MAX_SWIMMERS];
        let view = match fixed_view_of(view, &mut x, &mut y, &mut phi) {
            Ok(v) => v,
            Err(status) => return QAction::failed(status),
        };
        let mut q = [0i32; MAX_OBS];
        let mut z = [0i32; MAX_OBS];
        let mut h1 = [0i32; MAX_HIDDEN];
        let mut h2 = [0i32; MAX_HIDDEN];
        self.act_fixed_with(&view, &mut q, &mut z, &mut h1, &mut h2)
    }
}

impl Controller for QuantRef<'_> {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        let a = self.act_view_q(view);
        Action {
            theta_m: a.theta_m_f32(),
            status: a.status,
        }
    }
}

impl<const OBS: usize, const H: usize> QuantPolicy<OBS, H> {
    /// The arrays as a [`QuantRef`].
    pub const fn parts(&self) -> QuantRef<'_> {
        QuantRef {
            encoding: self.encoding,
            swimmers: self.swimmers,
            hidden: H,
            in_offset: &self.in_offset,
            in_range: &self.in_range,
            in_mult: &self.in_mult,
            in_shift: &self.in_shift,
            in_bias: &self.in_bias,
            w1: self.w1.as_flattened(),
            b1: &self.b1,
            rq1_mult: &self.rq1_mult,
            rq1_shift: &self.rq1_shift,
            w2: self.w2.as_flattened(),
            b2: &self.b2,
            rq2_mult: &self.rq2_mult,
            rq2_shift: &self.rq2_shift,
            w3: &self.w3,
            b3: self.b3,
            rq3_mult: self.rq3_mult[0],
            rq3_shift: self.rq3_shift[0],
        }
    }

    /// [`QuantRef::check`] on this policy.
    pub const fn check(&self) -> Result<(), QuantError> {
        self.parts().check()
    }

    /// `theta_m` (Q16 rad) for a fixed-point swarm state; see the [module
    /// docs](self). Never panics. Stack: `2 OBS + 2 H` `i32`s of buffers plus
    /// the encoder's frame.
    pub fn act_fixed(&self, view: &FixedView<'_>) -> QAction {
        let mut q = [0i32; OBS];
        let mut z = [0i32; OBS];
        let mut h1 = [0i32; H];
        let mut h2 = [0i32; H];
        self.parts()
            .act_fixed_with(view, &mut q, &mut z, &mut h1, &mut h2)
    }

    /// [`QuantRef::act_view_q`]: a float state through the exact conversion.
    pub fn act_view_q(&self, view: &SwarmView<'_>) -> QAction {
        self.parts().act_view_q(view)
    }

    /// [`QuantPolicy::act_view_q`] as a float [`Action`] (exact conversion),
    /// for `sim` episodes ([`crate::rollout`]).
    pub fn act_view(&self, view: &SwarmView<'_>) -> Action {
        Controller::act_view(&self.parts(), view)
    }
}

impl<const OBS: usize, const H: usize> Controller for QuantPolicy<OBS, H> {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        QuantPolicy::act_view(self, view)
    }
}

/// The output stage of every integer policy: `round(acc * mult / 2^shift)` in
/// Q16 rad, clipped to `[-PI_Q16, PI_Q16]`, with `-PI_Q16` turned into `PI_Q16`
/// (the float controllers' clip and [`crate::input`]'s half-open range).
#[inline]
fn output_angle(acc: i32, mult: i16, shift: u8) -> i32 {
    let mean = requant(acc, i32::from(mult), shift);
    let clipped = mean.max(-PI_Q16).min(PI_Q16);
    if clipped == -PI_Q16 {
        PI_Q16
    } else {
        clipped
    }
}

/// The float adapter of every integer policy: `view` converted exactly to fixed
/// point ([`fixed::fixed_from_f32`]: bit operations, no float instruction) into
/// the caller's buffers (one per swimmer, [`MAX_SWIMMERS`] long). Slices that
/// disagree are [`Status::LengthMismatch`], more than [`MAX_SWIMMERS`] swimmers
/// [`Status::TooManySwimmers`], NaN or infinity anywhere [`Status::NonFiniteInput`].
fn fixed_view_of<'b>(
    view: &SwarmView<'b>,
    x: &'b mut [i32; MAX_SWIMMERS],
    y: &'b mut [i32; MAX_SWIMMERS],
    phi: &'b mut [i32; MAX_SWIMMERS],
) -> Result<FixedView<'b>, Status> {
    let n = view.x.len();
    if view.y.len() != n || view.phi.len() != n || view.absorbed.len() != n {
        return Err(Status::LengthMismatch);
    }
    if n > MAX_SWIMMERS {
        return Err(Status::TooManySwimmers);
    }
    let conv = |src: &[f32], dst: &mut [i32], frac: u32| -> Option<()> {
        for (d, &s) in dst.iter_mut().zip(src) {
            *d = fixed::fixed_from_f32(s, frac)?;
        }
        Some(())
    };
    let t = view.target;
    let target = match (
        fixed::fixed_from_f32(t.x, POS_FRAC),
        fixed::fixed_from_f32(t.y, POS_FRAC),
        fixed::fixed_from_f32(t.r, POS_FRAC),
    ) {
        (Some(x), Some(y), Some(r)) => FixedTarget { x, y, r },
        _ => return Err(Status::NonFiniteInput),
    };
    let (Some(xs), Some(ys), Some(ps)) = (x.get_mut(..n), y.get_mut(..n), phi.get_mut(..n)) else {
        return Err(Status::TooManySwimmers);
    };
    if conv(view.x, xs, POS_FRAC)
        .and(conv(view.y, ys, POS_FRAC))
        .and(conv(view.phi, ps, ANGLE_FRAC))
        .is_none()
    {
        return Err(Status::NonFiniteInput);
    }
    Ok(FixedView {
        x: xs,
        y: ys,
        phi: ps,
        absorbed: view.absorbed,
        target,
    })
}

/// `sum_j w_j * x_j` in `i32` (exact: callers bound the terms). The plain
/// loop: on a Cortex-M0 it compiles to 7 instructions per term, and a
/// four-term version with one 32-bit load of the weights was slower (tried).
#[inline]
fn dot(w: &[i8], x: &[i32]) -> i32 {
    let mut acc = 0i32;
    for (&wj, &xj) in w.iter().zip(x) {
        acc = acc.wrapping_add(i32::from(wj).wrapping_mul(xj));
    }
    acc
}

/// `out_i = tanh_q12(requant(b_i + w_i . x))` for every unit `i` (`w`
/// output-major, `out.len()` rows of `x.len()`). `None` if the sizes disagree.
#[inline]
fn dense_tanh(
    w: &[i8],
    b: &[i32],
    mult: &[i16],
    shift: &[u8],
    x: &[i32],
    out: &mut [i32],
) -> Option<()> {
    let n = out.len();
    if x.is_empty()
        || w.len() != n.checked_mul(x.len())?
        || b.len() != n
        || mult.len() != n
        || shift.len() != n
    {
        return None;
    }
    let units = w.chunks_exact(x.len()).zip(b).zip(mult).zip(shift);
    for (o, (((row, &bi), &m), &s)) in out.iter_mut().zip(units) {
        let acc = bi.wrapping_add(dot(row, x));
        *o = tanh_q12(requant(acc, i32::from(m), s));
    }
    Some(())
}
