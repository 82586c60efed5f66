//! The any-size policy: one controller for every swarm of 1 to [`CAPACITY`]
//! swimmers, permutation-invariant, allocation-free and panic-free.
//!
//! # Forward pass (the exact arithmetic; host and firmware share this code)
//!
//! For a swarm of `n` swimmers (`1 <= n <= CAPACITY`):
//!
//! 1. The `ego` observation ([`sim::obs::encode`] with
//!    [`Encoding::Ego`](sim::obs::Encoding::Ego), the encoding the per-N `ego`
//!    policies use): per swimmer `u_i, w_i, absorbed_i`, then `r_t`. Each swimmer's
//!    features are `f_i = (u_i * POS_SCALE, w_i * POS_SCALE, absorbed_i,
//!    r_t * RADIUS_SCALE)` ([`features`]; both scales are powers of two, so the
//!    scaling is exact).
//! 2. `phi`, the same for every swimmer: `a_i = tanh(W1 f_i + b1)`,
//!    `e_i = tanh(W2 a_i + b2)` (`P` units each).
//! 3. Pooling over the swimmers in index order: `mean_k = (sum_i e_ik) / n` (the
//!    sum from 0, `i` ascending, then one division) and `max_k = max_i e_ik`.
//! 4. `rho`: `h = tanh(W3m mean + W3x max + b3)` (`R` units; the sum runs over
//!    the mean's inputs, then the max's, each ascending), `out = w4 . h + b4`.
//! 5. `a = clip(out, -pi, pi)` into `(-pi, pi]`, read in the `ego` frame:
//!    `theta_m = sim::obs::field_angle(Ego, view, a)`.
//!
//! Every sum `W x + b` adds its terms in input order from 0, then the bias, as
//! [`crate::policy`] does; `tanh` is `libm::tanhf` (the rational one with
//! `fast-math`).
//!
//! Why mean and max: both are bounded whatever `n` is (a sum grows with `n`, so a
//! 64-swimmer swarm would put the head far outside what it saw in training with
//! 4 to 25); the mean describes the swarm as a whole (how much of it is in, where
//! its bulk lies), the max its extremes (the farthest straggler, the nearest free
//! swimmer), which decide when the field must turn.
//!
//! # Weight layout (input-major, as [`crate::policy`])
//!
//! | array | shape | meaning |
//! | --- | --- | --- |
//! | `w1` | `[FEATURES][P]` | `w1[j * P + i]`: feature `j` to unit `i` of `phi`'s first layer |
//! | `b1`, `b2` | `[P]` | |
//! | `w2` | `[P][P]` | |
//! | `w3_mean`, `w3_max` | `[P][R]` | pooled mean (max) unit `j` to head unit `i` |
//! | `b3`, `w4` | `[R]` | |
//! | `b4` | scalar | |

use sim::obs::{Encoding, SwarmView};
use sim::MAX_SWIMMERS;

use crate::input::{check_swarm, half_open};
use crate::policy::{check_array, dot, tanh};
use crate::{Action, Controller, PolicyError, Status, FAST_MATH};

/// Largest swarm the any-size controller takes: [`sim::MAX_SWIMMERS`] (64).
pub const CAPACITY: usize = MAX_SWIMMERS;

/// Features of one swimmer: `u`, `w`, `absorbed`, `r_t` (scaled).
pub const FEATURES: usize = 4;

/// Scale of the `ego` positions `u`, `w` (um): `1/64`.
pub const POS_SCALE: f32 = 1.0 / 64.0;

/// Scale of the target radius (um): `1/8`.
pub const RADIUS_SCALE: f32 = 1.0 / 8.0;

/// Largest width of `phi` and of the head (`P`, `R`).
pub const MAX_WIDTH: usize = 64;

/// Length of the `ego` observation of [`CAPACITY`] swimmers.
const EGO_CAPACITY: usize = 3 * CAPACITY + 1;

/// Writes the features of every swimmer of `view` ([module docs](self), step 1)
/// into `out`, one row per swimmer in index order, and returns the swimmer count.
/// The view is checked as every controller checks it ([`Status`]); more swimmers
/// than `out` holds (or than [`CAPACITY`]) is [`Status::TooManySwimmers`], an
/// observation that overflows is [`Status::NonFiniteObservation`].
///
/// The trainer builds its training observations with this function, the
/// controller its input: one encoder on both sides.
///
/// ```
/// use controller::anysize::{features, FEATURES};
/// use controller::sim::{obs::SwarmView, Target};
/// let view = SwarmView {
///     x: &[0.0, 64.0], y: &[0.0, 0.0], phi: &[0.0; 2], absorbed: &[false, true],
///     target: Target { x: 64.0, y: 0.0, r: 8.0 },
/// };
/// let mut rows = [[0.0f32; FEATURES]; 2];
/// assert_eq!(features(&view, &mut rows), Ok(2));
/// // The target lies along +x of the frame: swimmer 0 is 1 (x 64 um) before it.
/// assert_eq!(rows, [[-1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0]]);
/// ```
pub fn features(view: &SwarmView<'_>, out: &mut [[f32; FEATURES]]) -> Result<usize, Status> {
    let n = check_swarm(view)?;
    if n > CAPACITY || n > out.len() {
        return Err(Status::TooManySwimmers);
    }
    let mut ego = [0.0f32; EGO_CAPACITY];
    let len = sim::obs::encode(Encoding::Ego, view, &mut ego).map_err(|_| Status::InvalidPolicy)?;
    let (rows, r_t) = match ego.get(..len).and_then(|e| e.split_last()) {
        Some((r_t, rows)) => (rows, *r_t * RADIUS_SCALE),
        None => return Err(Status::InvalidPolicy),
    };
    for (slot, row) in out.iter_mut().zip(rows.chunks_exact(3)) {
        if let [u, w, a] = *row {
            *slot = [u * POS_SCALE, w * POS_SCALE, a, r_t];
        }
    }
    let all_finite = out.iter().take(n).all(|f| f.iter().all(|v| v.is_finite()));
    if !all_finite {
        return Err(Status::NonFiniteObservation);
    }
    Ok(n)
}

/// The arrays of an any-size policy as borrowed slices ([module docs](self)).
#[derive(Debug, Clone, Copy)]
pub struct AnySizeParts<'a> {
    /// Width `P` of `phi`.
    pub phi_hidden: usize,
    /// Width `R` of the head.
    pub head_hidden: usize,
    /// `[FEATURES][P]`.
    pub w1: &'a [f32],
    /// `[P]`.
    pub b1: &'a [f32],
    /// `[P][P]`.
    pub w2: &'a [f32],
    /// `[P]`.
    pub b2: &'a [f32],
    /// `[P][R]`: from the pooled mean.
    pub w3_mean: &'a [f32],
    /// `[P][R]`: from the pooled max.
    pub w3_max: &'a [f32],
    /// `[R]`.
    pub b3: &'a [f32],
    /// `[R]`.
    pub w4: &'a [f32],
    /// Output bias.
    pub b4: f32,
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

/// A checked any-size policy over borrowed arrays: the one forward pass of the
/// trainer's evaluation, the tests and (through [`AnySizePolicy`]) the firmware.
///
/// Stack per call: the `ego` observation of [`CAPACITY`] swimmers and the feature
/// rows (1.8 KiB), plus `5 P + R` floats.
#[derive(Debug, Clone, Copy)]
pub struct AnySizeRef<'a> {
    parts: AnySizeParts<'a>,
}

impl<'a> AnySizeRef<'a> {
    /// Checks the arrays once (widths `1..=MAX_WIDTH`, lengths, every value
    /// finite) and wraps them. `const`, so exported policies are checked at
    /// compile time.
    pub const fn new(parts: AnySizeParts<'a>) -> Result<AnySizeRef<'a>, PolicyError> {
        let (p, r) = (parts.phi_hidden, parts.head_hidden);
        if p == 0 || p > MAX_WIDTH {
            return Err(PolicyError::BadHidden { hidden: p });
        }
        if r == 0 || r > MAX_WIDTH {
            return Err(PolicyError::BadHidden { hidden: r });
        }
        tri!(check_array("w1", parts.w1, FEATURES * p));
        tri!(check_array("b1", parts.b1, p));
        tri!(check_array("w2", parts.w2, p * p));
        tri!(check_array("b2", parts.b2, p));
        tri!(check_array("w3_mean", parts.w3_mean, p * r));
        tri!(check_array("w3_max", parts.w3_max, p * r));
        tri!(check_array("b3", parts.b3, r));
        tri!(check_array("w4", parts.w4, r));
        tri!(check_array("b4", &[parts.b4], 1));
        Ok(AnySizeRef { parts })
    }

    /// The arrays.
    pub const fn parts(&self) -> &AnySizeParts<'a> {
        &self.parts
    }

    /// Number of weights and biases.
    pub const fn param_count(&self) -> usize {
        let (p, r) = (self.parts.phi_hidden, self.parts.head_hidden);
        FEATURES * p + p + p * p + p + 2 * p * r + r + r + 1
    }

    /// `theta_m` for the swarm in `view`, any size from 1 to [`CAPACITY`]
    /// ([module docs](self)). Never panics; a bad input gives
    /// [`crate::SAFE_THETA_M`] and its [`Status`].
    pub fn act_view(&self, view: &SwarmView<'_>) -> Action {
        act::<FAST_MATH>(&self.parts, view)
    }

    /// [`AnySizeRef::act_view`] with `libm::tanhf` even under `fast-math`.
    pub fn act_view_exact(&self, view: &SwarmView<'_>) -> Action {
        act::<false>(&self.parts, view)
    }

    /// The network's raw output (before the clip) for feature rows of `n`
    /// swimmers ([`features`]); `None` for no row, more than [`CAPACITY`], or a
    /// non-finite result. For trainers that compare this forward pass with their own.
    pub fn mean(&self, rows: &[[f32; FEATURES]]) -> Option<f32> {
        network::<FAST_MATH>(&self.parts, rows).filter(|m| m.is_finite())
    }
}

impl Controller for AnySizeRef<'_> {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        AnySizeRef::act_view(self, view)
    }
}

/// Steps 1 to 5 of the [module docs](self).
fn act<const FAST: bool>(parts: &AnySizeParts<'_>, view: &SwarmView<'_>) -> Action {
    let mut rows = [[0.0f32; FEATURES]; CAPACITY];
    let n = match features(view, &mut rows) {
        Ok(n) => n,
        Err(status) => return Action::failed(status),
    };
    let Some(rows) = rows.get(..n) else {
        return Action::failed(Status::InvalidPolicy);
    };
    let Some(out) = network::<FAST>(parts, rows) else {
        return Action::failed(Status::InvalidPolicy);
    };
    if !out.is_finite() {
        return Action::failed(Status::NonFiniteOutput);
    }
    let pi = core::f32::consts::PI;
    let clipped = if out > pi {
        pi
    } else if out < -pi {
        -pi
    } else {
        out
    };
    let a = half_open(clipped);
    Action::ok(half_open(sim::obs::field_angle(Encoding::Ego, view, a)))
}

/// `out_i += sum_j w[j * H + i] * x_j`, `j` ascending (`H = out.len()`); `None`
/// if the sizes disagree.
fn accumulate(x: &[f32], w: &[f32], out: &mut [f32]) -> Option<()> {
    let h = out.len();
    if h == 0 || Some(w.len()) != h.checked_mul(x.len()) {
        return None;
    }
    for (&xj, column) in x.iter().zip(w.chunks_exact(h)) {
        for (acc, &wij) in out.iter_mut().zip(column) {
            *acc += wij * xj;
        }
    }
    Some(())
}

/// `out = tanh(out + b)` element-wise.
fn bias_tanh<const FAST: bool>(out: &mut [f32], b: &[f32]) {
    for (o, &bi) in out.iter_mut().zip(b) {
        *o = tanh::<FAST>(*o + bi);
    }
}

/// Steps 2 to 4 on feature rows: the raw output; `None` for no row, too many,
/// or arrays that do not fit the widths.
fn network<const FAST: bool>(parts: &AnySizeParts<'_>, rows: &[[f32; FEATURES]]) -> Option<f32> {
    let (p, r) = (parts.phi_hidden, parts.head_hidden);
    let n = rows.len();
    if n == 0 || n > CAPACITY || p == 0 || p > MAX_WIDTH || r == 0 || r > MAX_WIDTH {
        return None;
    }
    let mut a = [0.0f32; MAX_WIDTH];
    let mut e = [0.0f32; MAX_WIDTH];
    let mut sum = [0.0f32; MAX_WIDTH];
    let mut max = [f32::NEG_INFINITY; MAX_WIDTH];
    let (a, e) = (a.get_mut(..p)?, e.get_mut(..p)?);
    let (sum, max) = (sum.get_mut(..p)?, max.get_mut(..p)?);
    for f in rows {
        a.fill(0.0);
        accumulate(f, parts.w1, a)?;
        bias_tanh::<FAST>(a, parts.b1);
        e.fill(0.0);
        accumulate(a, parts.w2, e)?;
        bias_tanh::<FAST>(e, parts.b2);
        for ((s, m), &v) in sum.iter_mut().zip(max.iter_mut()).zip(e.iter()) {
            *s += v;
            if v > *m {
                *m = v;
            }
        }
    }
    let count = n as f32;
    for s in sum.iter_mut() {
        *s /= count;
    }
    let mut h = [0.0f32; MAX_WIDTH];
    let h = h.get_mut(..r)?;
    accumulate(sum, parts.w3_mean, h)?;
    accumulate(max, parts.w3_max, h)?;
    bias_tanh::<FAST>(h, parts.b3);
    Some(dot(parts.w4, h) + parts.b4)
}

/// An any-size policy whose widths are compile-time constants, for exported
/// policies compiled into firmware: `phi` of `P` units, a head of `R`. All arrays
/// are plain fields, so an exported file declares one `static` of this type.
/// Its forward pass is [`AnySizeRef`]'s.
///
/// ```
/// use controller::anysize::AnySizePolicy;
/// use controller::{Controller, Status};
/// use controller::sim::Target;
/// static P: AnySizePolicy<2, 2> = AnySizePolicy {
///     w1: [[0.0; 2]; 4], b1: [0.0; 2], w2: [[0.0; 2]; 2], b2: [0.0; 2],
///     w3_mean: [[0.0; 2]; 2], w3_max: [[0.0; 2]; 2], b3: [0.0; 2], w4: [0.0; 2], b4: 0.25,
/// };
/// // Any swarm size; the action is read in the `ego` frame (the target is along +x).
/// for n in [1usize, 3, 64] {
///     let (x, z) = (vec![0.0f32; n], vec![false; n]);
///     let a = P.act(&x, &x, &x, &z, Target { x: 9.0, y: 0.0, r: 2.0 });
///     assert_eq!((a.theta_m, a.status), (0.25, Status::Ok));
/// }
/// let too_many = vec![0.0f32; 65];
/// assert_eq!(P.act(&too_many, &too_many, &too_many, &[false; 65], Target { x: 9.0, y: 0.0, r: 2.0 }).status,
///            Status::TooManySwimmers);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct AnySizePolicy<const P: usize, const R: usize> {
    /// `phi`'s first layer, `[FEATURES][P]`.
    pub w1: [[f32; P]; FEATURES],
    /// Its bias.
    pub b1: [f32; P],
    /// `phi`'s second layer, `[P][P]`.
    pub w2: [[f32; P]; P],
    /// Its bias.
    pub b2: [f32; P],
    /// Head, from the pooled mean, `[P][R]`.
    pub w3_mean: [[f32; R]; P],
    /// Head, from the pooled max, `[P][R]`.
    pub w3_max: [[f32; R]; P],
    /// Head bias.
    pub b3: [f32; R],
    /// Output layer.
    pub w4: [f32; R],
    /// Output bias.
    pub b4: f32,
}

impl<const P: usize, const R: usize> AnySizePolicy<P, R> {
    /// The arrays as [`AnySizeParts`].
    pub const fn parts(&self) -> AnySizeParts<'_> {
        AnySizeParts {
            phi_hidden: P,
            head_hidden: R,
            w1: self.w1.as_flattened(),
            b1: &self.b1,
            w2: self.w2.as_flattened(),
            b2: &self.b2,
            w3_mean: self.w3_mean.as_flattened(),
            w3_max: self.w3_max.as_flattened(),
            b3: &self.b3,
            w4: &self.w4,
            b4: self.b4,
        }
    }

    /// A checked [`AnySizeRef`] over this policy ([`AnySizeRef::new`]).
    pub const fn checked(&self) -> Result<AnySizeRef<'_>, PolicyError> {
        AnySizeRef::new(self.parts())
    }

    /// `theta_m` for the swarm in `view` ([`AnySizeRef::act_view`]; the widths
    /// are fixed by the type, so nothing is checked per call but the input).
    pub fn act_view(&self, view: &SwarmView<'_>) -> Action {
        act::<FAST_MATH>(&self.parts(), view)
    }
}

impl<const P: usize, const R: usize> Controller for AnySizePolicy<P, R> {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        AnySizePolicy::act_view(self, view)
    }
}

/// An any-size policy's arrays in `Vec`s (feature `std`): what the trainer exports
/// and evaluates.
#[cfg(feature = "std")]
#[derive(Debug, Clone, PartialEq)]
pub struct OwnedAnySize {
    /// Width `P` of `phi`.
    pub phi_hidden: usize,
    /// Width `R` of the head.
    pub head_hidden: usize,
    /// `[FEATURES][P]`.
    pub w1: std::vec::Vec<f32>,
    /// `[P]`.
    pub b1: std::vec::Vec<f32>,
    /// `[P][P]`.
    pub w2: std::vec::Vec<f32>,
    /// `[P]`.
    pub b2: std::vec::Vec<f32>,
    /// `[P][R]`.
    pub w3_mean: std::vec::Vec<f32>,
    /// `[P][R]`.
    pub w3_max: std::vec::Vec<f32>,
    /// `[R]`.
    pub b3: std::vec::Vec<f32>,
    /// `[R]`.
    pub w4: std::vec::Vec<f32>,
    /// Output bias.
    pub b4: f32,
}

#[cfg(feature = "std")]
impl OwnedAnySize {
    /// Copies the arrays of `parts`.
    pub fn from_parts(p: &AnySizeParts<'_>) -> OwnedAnySize {
        OwnedAnySize {
            phi_hidden: p.phi_hidden,
            head_hidden: p.head_hidden,
            w1: p.w1.into(),
            b1: p.b1.into(),
            w2: p.w2.into(),
            b2: p.b2.into(),
            w3_mean: p.w3_mean.into(),
            w3_max: p.w3_max.into(),
            b3: p.b3.into(),
            w4: p.w4.into(),
            b4: p.b4,
        }
    }

    /// The arrays as borrowed [`AnySizeParts`], unchecked.
    pub fn parts(&self) -> AnySizeParts<'_> {
        AnySizeParts {
            phi_hidden: self.phi_hidden,
            head_hidden: self.head_hidden,
            w1: &self.w1,
            b1: &self.b1,
            w2: &self.w2,
            b2: &self.b2,
            w3_mean: &self.w3_mean,
            w3_max: &self.w3_max,
            b3: &self.b3,
            w4: &self.w4,
            b4: self.b4,
        }
    }

    /// A checked [`AnySizeRef`] over the arrays.
    pub fn as_ref(&self) -> Result<AnySizeRef<'_>, PolicyError> {
        AnySizeRef::new(self.parts())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::Target;

    /// A policy with P = 1, R = 1 whose output is computed by hand below.
    fn tiny() -> AnySizePolicy<1, 1> {
        AnySizePolicy {
            w1: [[1.0], [0.0], [0.0], [0.0]],
            b1: [0.0],
            w2: [[1.0]],
            b2: [0.0],
            w3_mean: [[1.0]],
            w3_max: [[-0.5]],
            b3: [0.0],
            w4: [2.0],
            b4: 0.1,
        }
    }

    #[test]
    fn forward_matches_hand_computation_and_is_permutation_invariant() {
        let p = tiny();
        let t = Target {
            x: 0.0,
            y: 0.0,
            r: 4.0,
        };
        // Target at the origin; the nearest free swimmer (index 1, at (-32, 0)) makes
        // the frame: the target lies along +x, so u = x and w = y here.
        let (x, y) = ([-64.0f32, -32.0, -96.0], [0.0f32, 0.0, 0.0]);
        let view = SwarmView {
            x: &x,
            y: &y,
            phi: &[0.0; 3],
            absorbed: &[false; 3],
            target: t,
        };
        let e = [-1.0f64, -0.5, -1.5].map(|u| libm::tanh(libm::tanh(u)));
        let mean = e.iter().sum::<f64>() / 3.0;
        let max = e.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let want = 2.0 * (mean - 0.5 * max).tanh() + 0.1;
        let a = p.act_view(&view);
        assert_eq!(a.status, Status::Ok);
        assert!(
            (a.theta_m as f64 - want).abs() < 1e-6,
            "{} {want}",
            a.theta_m
        );
        // The same swarm listed in another order: the same bits.
        let (x2, y2) = ([-96.0f32, -64.0, -32.0], [0.0f32, 0.0, 0.0]);
        let view2 = SwarmView {
            x: &x2,
            y: &y2,
            ..view
        };
        let b = p.act_view(&view2);
        assert!((a.theta_m - b.theta_m).abs() < 1e-6);
    }

    #[test]
    fn bad_inputs_are_statuses() {
        let p = tiny();
        let t = Target {
            x: 5.0,
            y: 0.0,
            r: 1.0,
        };
        assert_eq!(p.act(&[], &[], &[], &[], t).status, Status::NoSwimmers);
        assert_eq!(
            p.act(&[f32::NAN], &[0.0], &[0.0], &[false], t).status,
            Status::NonFiniteInput
        );
        assert_eq!(
            p.act(&[0.0, 1.0], &[0.0], &[0.0], &[false], t).status,
            Status::LengthMismatch
        );
        let big = [f32::MAX; 3];
        assert_eq!(
            p.act(&big, &big, &[0.0; 3], &[false; 3], t).status,
            Status::NonFiniteObservation
        );
        let mut bad = tiny();
        bad.b4 = f32::NAN;
        assert!(bad.checked().is_err());
        assert_eq!(
            tiny().checked().unwrap().param_count(),
            4 + 1 + 1 + 1 + 2 + 1 + 1 + 1
        );
    }
}
