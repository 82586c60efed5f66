//! The learned policy: frozen observation normalisation, the actor MLP, and the
//! action clip, as one allocation-free, panic-free forward pass.
//!
//! # Forward pass (the exact arithmetic; host and firmware share this code)
//!
//! For an observation `o` of length `OBS` (from [`sim::obs::encode`]):
//!
//! 1. `z_j = clip((o_j - obs_mean_j) / sqrtf(obs_var_j + OBS_EPS), -OBS_CLIP, OBS_CLIP)`,
//!    with [`OBS_EPS`] `= 1e-8` and [`OBS_CLIP`] `= 10`: gymnasium's
//!    `NormalizeObservation` followed by cleanRL's clip, frozen at export.
//! 2. `h1_i = tanhf(acc + b1_i)` where `acc = 0; acc += w1[j][i] * z_j` for `j`
//!    ascending (`j` in `0..OBS`); `i` in `0..H`.
//! 3. `h2_i = tanhf(acc + b2_i)`, the same with `w2`, `h1`.
//! 4. `mean = acc + b3` with `acc = 0; acc += w3_j * h2_j` for `j` ascending.
//! 5. `theta_m = clip(mean, -pi, pi)` (cleanRL's `ClipAction`: the sim saw the
//!    clipped sample in training), then `-pi` becomes `pi`, so that the result lies
//!    in `(-pi, pi]` like every angle in this project. `pi` is [`core::f32::consts::PI`].
//!
//! Everything is `f32`; `tanhf` and `sqrtf` come from `libm` (`tanh` is a
//! rational approximation with the `fast-math` feature); every multiply and add
//! is separate (no fused multiply-add: Rust never contracts without being told).
//! `w1` and `w2` may be stored as [`Bf16`]: each weight is widened to `f32`
//! (exactly) before its multiply, so the arithmetic above is unchanged.
//!
//! # Weight layout
//!
//! | array | shape | meaning |
//! | --- | --- | --- |
//! | `w1` | `[OBS][H]`: flat index `j * H + i` | first layer: weight from input `j` to hidden unit `i` |
//! | `b1` | `[H]` | |
//! | `w2` | `[H][H]`: flat index `j * H + i` | second layer: from `h1_j` to `h2_i` |
//! | `b2` | `[H]` | |
//! | `w3` | `[H]` | output layer (the actor mean) |
//! | `b3` | scalar | |
//! | `obs_mean`, `obs_var` | `[OBS]` | running mean and variance at export |
//!
//! Input-major: the `H x OBS` weight matrix `W` (`h = W z + b`) stored column by
//! column, which is `nalgebra`'s native layout (`DMatrix::as_slice` of the
//! `H x OBS` matrix) and the transpose of PyTorch's `nn.Linear.weight`
//! (`[out][in]`). Why input-major: the forward pass advances all hidden units'
//! sums together, one input at a time, and this layout makes the weights of one
//! input contiguous (SIMD loads on the host, sequential loads on the MCU) while
//! every unit's sum still runs in input order. The actor's
//! log-std is not part of the policy: deployment uses the mean.

use sim::nav::Navigator;
use sim::obs::{Encoding, SwarmView};
use sim::MAX_SWIMMERS;

use crate::input::{check_swarm, half_open};
use crate::{Action, Bf16, Controller, Status, Weight};

/// `epsilon` of the observation normalisation: `(o - mean) / sqrt(var + epsilon)`.
pub const OBS_EPS: f32 = 1e-8;

/// The normalised observation is clipped to `[-OBS_CLIP, OBS_CLIP]`.
pub const OBS_CLIP: f32 = 10.0;

/// Largest hidden layer width a [`PolicyRef`] accepts (the paper uses 64; `trainer
/// distill --hidden` makes up to 128).
pub const MAX_HIDDEN: usize = 128;

/// Largest observation of any encoding for [`MAX_SWIMMERS`] swimmers
/// (`full-bearing`): [`sim::MAX_OBS`].
pub const MAX_OBS: usize = sim::MAX_OBS;

/// Whether [`PolicyRef::act_view`] and friends use the fast rational `tanh`
/// (feature `fast-math`) rather than `libm::tanhf`.
pub const FAST_MATH: bool = cfg!(feature = "fast-math");

/// `tanh` of the hidden layers: `libm::tanhf`, or the fast approximation when
/// `FAST` (only with the `fast-math` feature; without it `FAST` is ignored).
#[inline]
pub(crate) fn tanh<const FAST: bool>(x: f32) -> f32 {
    #[cfg(feature = "fast-math")]
    if FAST {
        return crate::fast::tanh(x);
    }
    libm::tanhf(x)
}

/// Why a set of arrays is not a usable policy. Returned once, when the policy is
/// built; a built [`PolicyRef`] never fails for these reasons.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PolicyError {
    /// `swimmers` is 0 or more than [`MAX_SWIMMERS`].
    BadSwimmerCount {
        /// The count given.
        swimmers: usize,
    },
    /// `hidden` is 0 or more than [`MAX_HIDDEN`].
    BadHidden {
        /// The width given.
        hidden: usize,
    },
    /// An array has the wrong length for the encoding, swimmer count and width.
    BadLength {
        /// Which array (`"w1"`, `"b1"`, ..., `"obs_var"`).
        array: &'static str,
        /// The length it must have.
        expected: usize,
        /// The length it has.
        got: usize,
    },
    /// A weight, bias, mean or variance is NaN or infinite.
    NonFinite {
        /// Which array.
        array: &'static str,
        /// Index of the first bad value.
        index: usize,
    },
    /// A variance is negative.
    NegativeVariance {
        /// Index of the first negative value.
        index: usize,
    },
    /// The metadata of an exported policy disagrees with its arrays.
    MetaMismatch {
        /// `"swimmers"`, `"encoding"` or `"hidden"`.
        field: &'static str,
    },
}

impl core::fmt::Display for PolicyError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            PolicyError::BadSwimmerCount { swimmers } => write!(
                f,
                "swimmer count must be 1..={MAX_SWIMMERS}, got {swimmers}"
            ),
            PolicyError::BadHidden { hidden } => {
                write!(f, "hidden width must be 1..={MAX_HIDDEN}, got {hidden}")
            }
            PolicyError::BadLength {
                array,
                expected,
                got,
            } => {
                write!(f, "`{array}` must hold {expected} values, got {got}")
            }
            PolicyError::NonFinite { array, index } => {
                write!(f, "`{array}`[{index}] is NaN or infinite")
            }
            PolicyError::NegativeVariance { index } => {
                write!(f, "`obs_var`[{index}] is negative")
            }
            PolicyError::MetaMismatch { field } => {
                write!(f, "metadata field `{field}` disagrees with the weights")
            }
        }
    }
}

impl core::error::Error for PolicyError {}

/// The arrays of a policy as borrowed slices, in the layout of the [module
/// docs](self). Build a [`PolicyRef`] from it with [`PolicyRef::new`]. `W` is
/// the storage of `w1` and `w2` ([`Weight`]: `f32` or [`Bf16`]).
#[derive(Debug, Clone, Copy)]
pub struct PolicyParts<'a, W: Weight = f32> {
    /// Observation encoding the policy was trained on.
    pub encoding: Encoding,
    /// Swarm size the policy was trained on.
    pub swimmers: usize,
    /// Hidden layer width `H`.
    pub hidden: usize,
    /// `[OBS][H]`: `w1[j * H + i]` is the weight from input `j` to hidden unit `i`.
    pub w1: &'a [W],
    /// `[H]`.
    pub b1: &'a [f32],
    /// `[H][H]`: `w2[j * H + i]` is the weight from `h1_j` to `h2_i`.
    pub w2: &'a [W],
    /// `[H]`.
    pub b2: &'a [f32],
    /// `[H]`.
    pub w3: &'a [f32],
    /// Output bias.
    pub b3: f32,
    /// `[OBS]` observation running mean.
    pub obs_mean: &'a [f32],
    /// `[OBS]` observation running variance.
    pub obs_var: &'a [f32],
}

/// A checked policy over borrowed arrays, with runtime sizes: the one forward
/// pass used by the trainer (weights in `Vec<f32>`), the tests, the C ABI and,
/// through [`Policy`], the firmware.
///
/// Stack per [`PolicyRef::act_view`] (and [`Controller::act`]): two `[f32; MAX_HIDDEN]` and one
/// `[f32; MAX_OBS]` buffer (1.8 KiB) plus the encoder's frame.
///
/// ```
/// use controller::{Controller, PolicyParts, PolicyRef, Status};
/// use controller::sim::{obs::Encoding, Target};
/// let (obs, h) = (Encoding::Full.len(1), 2); // 6 inputs, 2 hidden units
/// let w1 = [0.0f32; 12];
/// let (w2, bh, w3) = ([0.0f32; 4], [0.0f32; 2], [0.0f32; 2]);
/// let (mean, var) = ([0.0f32; 6], [1.0f32; 6]);
/// let p = PolicyRef::new(PolicyParts {
///     encoding: Encoding::Full, swimmers: 1, hidden: h,
///     w1: &w1, b1: &bh, w2: &w2, b2: &bh, w3: &w3, b3: 0.5,
///     obs_mean: &mean, obs_var: &var,
/// }).unwrap();
/// assert_eq!(p.obs_len(), obs);
/// let a = p.act(&[0.0], &[0.0], &[0.0], &[false], Target { x: 9.0, y: 0.0, r: 2.0 });
/// assert_eq!((a.theta_m, a.status), (0.5, Status::Ok));
/// let bad = p.act(&[f32::NAN], &[0.0], &[0.0], &[false], Target { x: 9.0, y: 0.0, r: 2.0 });
/// assert_eq!((bad.theta_m, bad.status), (0.0, Status::NonFiniteInput));
/// ```
#[derive(Debug, Clone, Copy)]
pub struct PolicyRef<'a, W: Weight = f32> {
    parts: PolicyParts<'a, W>,
    obs_len: usize,
}

/// Checks that every value of `a` is finite.
pub(crate) const fn check_finite(array: &'static str, a: &[f32]) -> Result<(), PolicyError> {
    let mut index = 0;
    while index < a.len() {
        if !a[index].is_finite() {
            return Err(PolicyError::NonFinite { array, index });
        }
        index += 1;
    }
    Ok(())
}

/// Checks `a` has `expected` values, all finite.
pub(crate) const fn check_array(
    array: &'static str,
    a: &[f32],
    expected: usize,
) -> Result<(), PolicyError> {
    if a.len() != expected {
        return Err(PolicyError::BadLength {
            array,
            expected,
            got: a.len(),
        });
    }
    check_finite(array, a)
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

/// Checks that every value of a `Bf16` array is finite.
const fn check_bf16_array(
    array: &'static str,
    a: &[Bf16],
    expected: usize,
) -> Result<(), PolicyError> {
    if a.len() != expected {
        return Err(PolicyError::BadLength {
            array,
            expected,
            got: a.len(),
        });
    }
    let mut index = 0;
    while index < a.len() {
        if !a[index].to_f32().is_finite() {
            return Err(PolicyError::NonFinite { array, index });
        }
        index += 1;
    }
    Ok(())
}

/// `PolicyRef::new` for one weight storage (a `const fn` cannot call trait
/// methods, so each storage gets its own, from this one body).
macro_rules! policy_ref_new {
    ($w:ty, $new:ident, $check:ident, $doc:literal) => {
        impl<'a> PolicyRef<'a, $w> {
            /// Checks the arrays once (sizes against the encoding, swimmer count
            /// and width; every value finite; variances non-negative) and wraps
            /// them.
            ///
            /// `const`, so exported policies are checked at compile time.
            #[doc = $doc]
            pub const fn $new(
                parts: PolicyParts<'a, $w>,
            ) -> Result<PolicyRef<'a, $w>, PolicyError> {
                let (n, h) = (parts.swimmers, parts.hidden);
                if n == 0 || n > MAX_SWIMMERS {
                    return Err(PolicyError::BadSwimmerCount { swimmers: n });
                }
                if h == 0 || h > MAX_HIDDEN {
                    return Err(PolicyError::BadHidden { hidden: h });
                }
                let obs = parts.encoding.len(n);
                tri!($check("w1", parts.w1, h * obs));
                tri!(check_array("b1", parts.b1, h));
                tri!($check("w2", parts.w2, h * h));
                tri!(check_array("b2", parts.b2, h));
                tri!(check_array("w3", parts.w3, h));
                tri!(check_array("b3", &[parts.b3], 1));
                tri!(check_array("obs_mean", parts.obs_mean, obs));
                tri!(check_array("obs_var", parts.obs_var, obs));
                let mut index = 0;
                while index < obs {
                    if parts.obs_var[index] < 0.0 {
                        return Err(PolicyError::NegativeVariance { index });
                    }
                    index += 1;
                }
                Ok(PolicyRef {
                    parts,
                    obs_len: obs,
                })
            }
        }
    };
}

policy_ref_new!(f32, new, check_array, "Weights stored as `f32`.");
policy_ref_new!(
    Bf16,
    new_bf16,
    check_bf16_array,
    "Weights stored as [`Bf16`] ([`PolicyRef::new`] for `f32`)."
);

impl<'a> PolicyRef<'a> {
    /// Like [`PolicyRef::new`] but checks the sizes only, not the values: for the
    /// C ABI, which cannot afford a scan of every weight per call. Non-finite
    /// weights then surface as [`Status::NonFiniteOutput`] (or a finite answer
    /// when tanh saturates), never as a panic.
    #[cfg(feature = "ffi")]
    pub(crate) const fn new_sizes_only(
        parts: PolicyParts<'a>,
    ) -> Result<PolicyRef<'a>, PolicyError> {
        let (n, h) = (parts.swimmers, parts.hidden);
        if n == 0 || n > MAX_SWIMMERS {
            return Err(PolicyError::BadSwimmerCount { swimmers: n });
        }
        if h == 0 || h > MAX_HIDDEN {
            return Err(PolicyError::BadHidden { hidden: h });
        }
        let obs = parts.encoding.len(n);
        let sizes = [
            ("w1", parts.w1.len(), h * obs),
            ("b1", parts.b1.len(), h),
            ("w2", parts.w2.len(), h * h),
            ("b2", parts.b2.len(), h),
            ("w3", parts.w3.len(), h),
            ("obs_mean", parts.obs_mean.len(), obs),
            ("obs_var", parts.obs_var.len(), obs),
        ];
        let mut i = 0;
        while i < sizes.len() {
            let (array, got, expected) = sizes[i];
            if got != expected {
                return Err(PolicyError::BadLength {
                    array,
                    expected,
                    got,
                });
            }
            i += 1;
        }
        Ok(PolicyRef {
            parts,
            obs_len: obs,
        })
    }
}

impl<'a, W: Weight> PolicyRef<'a, W> {
    /// The arrays this policy reads.
    pub const fn parts(&self) -> &PolicyParts<'a, W> {
        &self.parts
    }

    /// Observation length `OBS`.
    pub const fn obs_len(&self) -> usize {
        self.obs_len
    }

    /// Hidden width `H`.
    pub const fn hidden(&self) -> usize {
        self.parts.hidden
    }

    /// Swarm size the policy was trained for.
    pub const fn swimmers(&self) -> usize {
        self.parts.swimmers
    }

    /// Observation encoding the policy was trained on.
    pub const fn encoding(&self) -> Encoding {
        self.parts.encoding
    }

    /// `theta_m` for the swarm in `view` (for instance `sim::State::view()`;
    /// [`Controller::act`] for raw slices): checks it, encodes it with
    /// [`sim::obs::encode`], then runs the forward pass of [`PolicyRef::act_obs`].
    ///
    /// Never panics; a bad input gives [`crate::SAFE_THETA_M`] and its [`Status`].
    pub fn act_view(&self, view: &SwarmView<'_>) -> Action {
        self.act_view_in(view, None)
    }

    /// [`PolicyRef::act_view`] for a swarm among the walls of `map`, which the
    /// `ego-rays` encoding sees ([`sim::obs::encode_in`]); `None` is
    /// [`PolicyRef::act_view`] itself.
    pub fn act_view_in(&self, view: &SwarmView<'_>, map: Option<&sim::Map>) -> Action {
        self.act_view_nav(view, map, None)
    }

    /// [`PolicyRef::act_view_in`] with the map's grid built once by the caller
    /// (see [`Controller::act_view_nav`]).
    pub fn act_view_nav(
        &self,
        view: &SwarmView<'_>,
        map: Option<&sim::Map>,
        nav: Option<&Navigator>,
    ) -> Action {
        let mut obs = [0.0f32; MAX_OBS];
        let mut h1 = [0.0f32; MAX_HIDDEN];
        let mut h2 = [0.0f32; MAX_HIDDEN];
        act_view_with::<W, FAST_MATH>(self, view, (map, nav), &mut obs, &mut h1, &mut h2)
    }

    /// [`PolicyRef::act_view`] with `libm::tanhf` even when the `fast-math`
    /// feature is on: the default forward pass, the one the export-time reference
    /// rollout was recorded with, for comparisons.
    pub fn act_view_exact(&self, view: &SwarmView<'_>) -> Action {
        let mut obs = [0.0f32; MAX_OBS];
        let mut h1 = [0.0f32; MAX_HIDDEN];
        let mut h2 = [0.0f32; MAX_HIDDEN];
        act_view_with::<W, false>(self, view, (None, None), &mut obs, &mut h1, &mut h2)
    }

    /// `theta_m` for an already encoded, not yet normalised observation of length
    /// [`PolicyRef::obs_len`] (what `sim`'s environments return). A wrong length is
    /// [`Status::LengthMismatch`]; a non-finite value is
    /// [`Status::NonFiniteObservation`]. For the `ego` encoding the angle is in the
    /// encoding's turned frame (the observation does not carry the turn): use
    /// [`PolicyRef::act_view`], or add the turn with `sim::obs::field_angle`.
    pub fn act_obs(&self, obs: &[f32]) -> Action {
        let mut z = [0.0f32; MAX_OBS];
        let mut h1 = [0.0f32; MAX_HIDDEN];
        let mut h2 = [0.0f32; MAX_HIDDEN];
        let Some(z) = z.get_mut(..obs.len()) else {
            return Action::failed(Status::LengthMismatch);
        };
        z.copy_from_slice(obs);
        forward::<W, FAST_MATH>(self, z, &mut h1, &mut h2)
    }

    /// The network's raw output (the actor mean, before the clip to `[-pi, pi]`)
    /// for an encoded observation; `None` on a wrong length or a non-finite result.
    /// For trainers that compare this forward pass with their own.
    pub fn mean(&self, obs: &[f32]) -> Option<f32> {
        let mut z = [0.0f32; MAX_OBS];
        let mut h1 = [0.0f32; MAX_HIDDEN];
        let mut h2 = [0.0f32; MAX_HIDDEN];
        let z = z.get_mut(..obs.len())?;
        z.copy_from_slice(obs);
        mlp_mean::<W, FAST_MATH>(self, z, &mut h1, &mut h2).filter(|m| m.is_finite())
    }
}

impl<W: Weight> Controller for PolicyRef<'_, W> {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        PolicyRef::act_view(self, view)
    }

    fn act_view_in(&self, view: &SwarmView<'_>, map: Option<&sim::Map>) -> Action {
        PolicyRef::act_view_in(self, view, map)
    }

    fn act_view_nav(
        &self,
        view: &SwarmView<'_>,
        map: Option<&sim::Map>,
        nav: Option<&Navigator>,
    ) -> Action {
        PolicyRef::act_view_nav(self, view, map, nav)
    }
}

/// Checks and encodes `view` into `obs`, then runs the forward pass. The buffers
/// are the caller's so that [`Policy`] can size them exactly.
fn act_view_with<W: Weight, const FAST: bool>(
    p: &PolicyRef<'_, W>,
    view: &SwarmView<'_>,
    (map, nav): (Option<&sim::Map>, Option<&Navigator>),
    obs: &mut [f32],
    h1: &mut [f32],
    h2: &mut [f32],
) -> Action {
    let n = match check_swarm(view) {
        Ok(n) => n,
        Err(status) => return Action::failed(status),
    };
    if n != p.parts.swimmers {
        return Action::failed(Status::SwarmSizeMismatch);
    }
    // `ego-path` plans on the map's grid: the caller's when it is this map's,
    // else one built for this call (same bits, slower). The other encodings need
    // none.
    let nav = match (p.parts.encoding, map) {
        (Encoding::EgoPath | Encoding::EgoPathLift | Encoding::EgoPathSorted, Some(m)) => match nav
        {
            Some(nav) if nav.map() == m => Some(nav),
            _ => return act_view_built::<W, FAST>(p, view, m, obs, h1, h2),
        },
        _ => None,
    };
    let encoded = match nav {
        Some(nav) => sim::obs::encode_nav(p.parts.encoding, view, Some(nav), obs),
        None => sim::obs::encode_in(p.parts.encoding, view, map, obs),
    };
    let len = match encoded {
        Ok(len) => len,
        Err(_) => return Action::failed(Status::InvalidPolicy),
    };
    let action = match obs.get_mut(..len) {
        Some(obs) => forward::<W, FAST>(p, obs, h1, h2),
        None => return Action::failed(Status::InvalidPolicy),
    };
    if action.status != Status::Ok {
        return action;
    }
    // The policy's angle in its encoding's frame, as the field angle; the identity
    // (same bits) for every encoding but the `ego` frames.
    Action::ok(half_open(sim::obs::field_angle_nav(
        p.parts.encoding,
        view,
        nav,
        action.theta_m,
    )))
}

/// [`act_view_with`] for an `ego-path` policy in `map` with a grid built here.
/// Its own frame, so that the navigator (a map and its grid) is not on the stack
/// of every other call.
#[inline(never)]
fn act_view_built<W: Weight, const FAST: bool>(
    p: &PolicyRef<'_, W>,
    view: &SwarmView<'_>,
    map: &sim::Map,
    obs: &mut [f32],
    h1: &mut [f32],
    h2: &mut [f32],
) -> Action {
    let nav = Navigator::new(map);
    act_view_with::<W, FAST>(p, view, (Some(map), Some(&nav)), obs, h1, h2)
}

/// Steps 1 to 5 of the module docs on the raw observation `obs` (overwritten by
/// its normalised form).
fn forward<W: Weight, const FAST: bool>(
    p: &PolicyRef<'_, W>,
    obs: &mut [f32],
    h1: &mut [f32],
    h2: &mut [f32],
) -> Action {
    if obs.len() != p.obs_len {
        return Action::failed(Status::LengthMismatch);
    }
    if !obs.iter().all(|v| v.is_finite()) {
        return Action::failed(Status::NonFiniteObservation);
    }
    let Some(mean) = mlp_mean::<W, FAST>(p, obs, h1, h2) else {
        return Action::failed(Status::InvalidPolicy);
    };
    if !mean.is_finite() {
        return Action::failed(Status::NonFiniteOutput);
    }
    let pi = core::f32::consts::PI;
    let clipped = if mean > pi {
        pi
    } else if mean < -pi {
        -pi
    } else {
        mean
    };
    Action::ok(half_open(clipped))
}

/// Normalisation and the three layers; `None` when a buffer or array is too
/// short (impossible for a checked policy, but handled rather than indexed).
fn mlp_mean<W: Weight, const FAST: bool>(
    p: &PolicyRef<'_, W>,
    obs: &mut [f32],
    h1: &mut [f32],
    h2: &mut [f32],
) -> Option<f32> {
    let parts = &p.parts;
    let h = parts.hidden;
    if obs.len() != p.obs_len {
        return None;
    }
    normalise(obs, parts.obs_mean, parts.obs_var);
    let h1 = h1.get_mut(..h)?;
    let h2 = h2.get_mut(..h)?;
    dense_tanh::<W, FAST>(obs, parts.w1, parts.b1, h1)?;
    dense_tanh::<W, FAST>(h1, parts.w2, parts.b2, h2)?;
    Some(dot(parts.w3, h2) + parts.b3)
}

/// Step 1: `(o - mean) / sqrt(var + eps)`, clipped to `[-OBS_CLIP, OBS_CLIP]`.
/// NaN cannot reach here (checked before), infinities clip to the bounds.
fn normalise(obs: &mut [f32], mean: &[f32], var: &[f32]) {
    for ((o, &m), &v) in obs.iter_mut().zip(mean).zip(var) {
        let z = (*o - m) / libm::sqrtf(v + OBS_EPS);
        // Not f32::clamp: it asserts min <= max, a panic path in principle.
        #[allow(clippy::manual_clamp)]
        let clipped = if z > OBS_CLIP {
            OBS_CLIP
        } else if z < -OBS_CLIP {
            -OBS_CLIP
        } else {
            z
        };
        *o = clipped;
    }
}

/// `sum_j a_j * b_j` for `j` ascending, from 0.
#[inline]
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = 0.0f32;
    for (&x, &y) in a.iter().zip(b) {
        acc += x * y;
    }
    acc
}

/// `out_i = tanh(acc_i + b_i)` with `acc_i = sum_j w[j * H + i] * input_j`
/// (`H = out.len()`), `j` ascending from 0.
///
/// `out` itself holds the sums while they advance, all units together, four
/// inputs at a time: each unit's sum still adds its terms in input order from 0,
/// so the result has the bits of `H` sequential dot products, but the
/// independent sums fill the FPU's pipeline (and SIMD lanes on the host), and
/// each partial sum is loaded and stored once per four inputs, not per input.
/// `None` if the sizes disagree.
fn dense_tanh<W: Weight, const FAST: bool>(
    input: &[f32],
    w: &[W],
    b: &[f32],
    out: &mut [f32],
) -> Option<()> {
    let h = out.len();
    let block = h.checked_mul(4)?;
    if h == 0 || b.len() != h || Some(w.len()) != h.checked_mul(input.len()) {
        return None;
    }
    out.fill(0.0);
    let inputs = input.chunks_exact(4);
    let weights = w.chunks_exact(block);
    let (rest_inputs, rest_weights) = (inputs.remainder(), weights.remainder());
    for (x, columns) in inputs.zip(weights) {
        let (c0, more) = columns.split_at_checked(h)?;
        let (c1, more) = more.split_at_checked(h)?;
        let (c2, c3) = more.split_at_checked(h)?;
        let (x0, x1, x2, x3) = match *x {
            [x0, x1, x2, x3] => (x0, x1, x2, x3),
            _ => return None,
        };
        for ((((acc, &w0), &w1), &w2), &w3) in out.iter_mut().zip(c0).zip(c1).zip(c2).zip(c3) {
            let mut a = *acc;
            a += w0.to_f32() * x0;
            a += w1.to_f32() * x1;
            a += w2.to_f32() * x2;
            a += w3.to_f32() * x3;
            *acc = a;
        }
    }
    for (column, &x) in rest_weights.chunks_exact(h).zip(rest_inputs) {
        for (acc, &wi) in out.iter_mut().zip(column) {
            *acc += wi.to_f32() * x;
        }
    }
    for (slot, &bi) in out.iter_mut().zip(b) {
        *slot = tanh::<FAST>(*slot + bi);
    }
    Some(())
}

/// A policy whose sizes are compile-time constants, for exported policies compiled
/// into firmware: `OBS` inputs, `H` hidden units (64 in the paper). All arrays are
/// plain fields, so an exported file declares one `static` of this type.
///
/// Its forward pass is [`PolicyRef`]'s (the same function), with buffers sized
/// exactly `OBS` and `H` on the stack.
///
/// ```
/// use controller::{Controller, Policy, Status};
/// use controller::sim::{obs::Encoding, Target};
/// static P: Policy<6, 2> = Policy {
///     encoding: Encoding::Full, swimmers: 1,
///     obs_mean: [0.0; 6], obs_var: [1.0; 6],
///     w1: [[0.0; 2]; 6], b1: [0.0; 2], w2: [[0.0; 2]; 2], b2: [0.0; 2],
///     w3: [0.0; 2], b3: -4.0,
/// };
/// let a = P.act(&[0.0], &[0.0], &[0.0], &[false], Target { x: 9.0, y: 0.0, r: 2.0 });
/// // -4 is clipped to -pi, which maps to pi.
/// assert_eq!((a.theta_m, a.status), (core::f32::consts::PI, Status::Ok));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Policy<const OBS: usize, const H: usize = 64, W: Weight = f32> {
    /// Observation encoding the policy was trained on.
    pub encoding: Encoding,
    /// Swarm size the policy was trained for (`encoding.len(swimmers) == OBS`).
    pub swimmers: usize,
    /// Observation running mean at export.
    pub obs_mean: [f32; OBS],
    /// Observation running variance at export.
    pub obs_var: [f32; OBS],
    /// First layer, `[OBS][H]`: `w1[j][i]` from input `j` to hidden unit `i`.
    pub w1: [[W; H]; OBS],
    /// First layer bias.
    pub b1: [f32; H],
    /// Second layer, `[H][H]`: `w2[j][i]` from `h1_j` to `h2_i`.
    pub w2: [[W; H]; H],
    /// Second layer bias.
    pub b2: [f32; H],
    /// Output layer.
    pub w3: [f32; H],
    /// Output bias.
    pub b3: f32,
}

impl<const OBS: usize, const H: usize> Policy<OBS, H> {
    /// A checked [`PolicyRef`] over this policy (see [`PolicyRef::new`]).
    pub const fn checked(&self) -> Result<PolicyRef<'_>, PolicyError> {
        PolicyRef::new(self.parts())
    }
}

impl<const OBS: usize, const H: usize> Policy<OBS, H, Bf16> {
    /// A checked [`PolicyRef`] over this policy (see [`PolicyRef::new`]).
    pub const fn checked(&self) -> Result<PolicyRef<'_, Bf16>, PolicyError> {
        PolicyRef::new_bf16(self.parts())
    }
}

impl<const OBS: usize, const H: usize, W: Weight> Policy<OBS, H, W> {
    /// The arrays as [`PolicyParts`].
    pub const fn parts(&self) -> PolicyParts<'_, W> {
        PolicyParts {
            encoding: self.encoding,
            swimmers: self.swimmers,
            hidden: H,
            w1: self.w1.as_flattened(),
            b1: &self.b1,
            w2: self.w2.as_flattened(),
            b2: &self.b2,
            w3: &self.w3,
            b3: self.b3,
            obs_mean: &self.obs_mean,
            obs_var: &self.obs_var,
        }
    }

    /// `theta_m` for the swarm in `view`, as [`PolicyRef::act_view`], with stack
    /// buffers of exactly `OBS` and `2 H` floats ([`Controller::act`] for raw
    /// slices).
    ///
    /// The array lengths are fixed by the type, so the only checks per call are
    /// cheap: `encoding.len(swimmers) == OBS` and `H <= MAX_HIDDEN` (else
    /// [`Status::InvalidPolicy`]). Non-finite weights cannot make it fail
    /// silently: a non-finite result is [`Status::NonFiniteOutput`]. Use
    /// [`Policy::checked`] once at start-up to reject them early.
    pub fn act_view(&self, view: &SwarmView<'_>) -> Action {
        self.act_view_in(view, None)
    }

    /// [`Policy::act_view`] for a swarm among the walls of `map` (see
    /// [`PolicyRef::act_view_in`]).
    pub fn act_view_in(&self, view: &SwarmView<'_>, map: Option<&sim::Map>) -> Action {
        self.act_view_nav(view, map, None)
    }

    /// [`Policy::act_view_in`] with the map's grid built once by the caller (see
    /// [`Controller::act_view_nav`]).
    pub fn act_view_nav(
        &self,
        view: &SwarmView<'_>,
        map: Option<&sim::Map>,
        nav: Option<&Navigator>,
    ) -> Action {
        let n = self.swimmers;
        if n == 0 || n > MAX_SWIMMERS || H == 0 || H > MAX_HIDDEN || self.encoding.len(n) != OBS {
            return Action::failed(Status::InvalidPolicy);
        }
        let p = PolicyRef {
            parts: self.parts(),
            obs_len: OBS,
        };
        let mut obs = [0.0f32; OBS];
        let mut h1 = [0.0f32; H];
        let mut h2 = [0.0f32; H];
        act_view_with::<W, FAST_MATH>(&p, view, (map, nav), &mut obs, &mut h1, &mut h2)
    }
}

impl<const OBS: usize, const H: usize, W: Weight> Controller for Policy<OBS, H, W> {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        Policy::act_view(self, view)
    }

    fn act_view_in(&self, view: &SwarmView<'_>, map: Option<&sim::Map>) -> Action {
        Policy::act_view_in(self, view, map)
    }

    fn act_view_nav(
        &self,
        view: &SwarmView<'_>,
        map: Option<&sim::Map>,
        nav: Option<&Navigator>,
    ) -> Action {
        Policy::act_view_nav(self, view, map, nav)
    }
}
