//! The swarm policy that runs on the coil driver: raw swarm state in, field angle
//! `theta_m` out. `no_std`, no allocator, no panic on any input.
//!
//! # What is in here
//!
//! - [`Policy`] / [`PolicyRef`]: a trained actor (frozen observation
//!   normalisation, MLP `OBS -> 64 tanh -> 64 tanh -> 1`, clip to `[-pi, pi]`,
//!   then into `(-pi, pi]`). [`PolicyRef`] borrows slices with runtime sizes
//!   (the trainer, tests, C ABI); [`Policy`] owns fixed-size arrays (exported
//!   files, firmware). Both run the one forward pass of [`policy`], so host and
//!   firmware compute the same bits.
//! - [`Baseline`]: the classical per-swimmer steering rule, the reference every
//!   learned policy must beat and the firmware's fallback.
//! - [`policies`]: the exported, trained policies compiled in, with their
//!   [`PolicyMeta`] (training figures and a [`ReferenceRollout`]).
//! - [`rollout`]: one `sim` episode under any [`Controller`], with the
//!   [`ActionDigest`] an export records and the tests replay.
//! - [`Bf16`]: optional `bfloat16` storage of the weight matrices, for the
//!   largest policies (half the flash; host and firmware still agree bit for bit).
//! - [`quant`]: the integer-only controller (int8 weights, fixed-point
//!   encoders) for Cortex-M parts without an FPU; see `controller/INTEGER.md`.
//! - `ffi` (feature `ffi`): a C ABI, header in `include/swarmnav.h`.
//! - `export` (feature `std`): writes an exported policy's source file.
//! - feature `fast-math`: a rational `tanh` instead of `libm::tanhf` (faster,
//!   within 3e-4 rad of the exact `theta_m`, no longer bit-exact with training).
//!
//! The observation encodings are not here: the controller calls
//! [`sim::obs::encode`], the same function the trainer's environments use.
//!
//! # Safety contract
//!
//! Every `act` returns an [`Action`]: `theta_m` is always finite and in
//! `(-pi, pi]`. Any input that cannot be answered (NaN or infinity, slices of
//! different lengths, no swimmer, a swarm size the policy was not trained for, a
//! non-positive radius, an overflowing observation) gives [`SAFE_THETA_M`]
//! (`0.0`) and a [`Status`] naming the problem, never a panic and never NaN.
//!
//! Why there is no panic path: no indexing that can fail (slices are walked with
//! iterators, `split_at_checked`, `chunks_exact` after a non-zero check and
//! `get`), no `unwrap`, no integer arithmetic that can trap (the few products
//! are bounded by [`sim::MAX_SWIMMERS`] and [`MAX_HIDDEN`]), and no
//! `f32::clamp` (which asserts). This is checked on the machine code, not only
//! claimed: `controller/ffi-lib` is a `staticlib` of the C ABI built with LTO and
//! `panic = "abort"`, so everything unreachable from its `swarmnav_*` functions
//! is removed, and `controller/scripts/check-no-panic.sh` fails if what remains
//! contains any `core::panicking` function, `panic_bounds_check`, `panic_fmt`,
//! `slice_*_fail` or `unwrap_failed` symbol. The test `no_panic_symbols` runs it
//! on the x86_64 library with every `cargo test` (and a companion test checks it
//! rejects a build with a deliberate out-of-bounds index); `firmware/run.sh` runs
//! it on the `thumbv7em-none-eabihf` library and on the whole deployment
//! firmware image. A symbol check was chosen over the `no_panic` attribute
//! because it also covers the encoder in `sim`, needs no dependency, and proves
//! the property of the release build, which is what ships.
//!
//! # Cost (measured: crate README, `controller/firmware/run.sh`)
//!
//! Per `act` call with 25 swimmers and `full-bearing` (`OBS = 79`, `H = 64`):
//!
//! - Arithmetic: `OBS` square roots and divisions (normalisation),
//!   `64 OBS + 64^2 + 64 = 9216` multiply-adds, `2 H = 128` `tanhf`, one
//!   `atan2f` (bearing), `3N` finiteness checks. [`Baseline`]: about `5N`
//!   multiply-adds, `N` divisions, one `atan2f`.
//! - Flash: the weights are `OBS H + H^2 + 3H + 1 + 2 OBS` floats: 37.1 KiB for
//!   `OBS = 79`, 30.2 KiB for `OBS = 52` (16 swimmers); with [`Bf16`] weight
//!   matrices 19.3 KiB and 15.7 KiB. Code (forward pass, baseline fallback,
//!   encoder, libm): about 5 KiB on a Cortex-M4F. Weights plus code for 25
//!   swimmers: 42.1 KiB (f32), 24.2 KiB (bf16).
//! - RAM: no static state. Stack: `OBS + 2H` floats of buffers in
//!   [`Policy::act`]; measured peak 1.2 KiB for 25 swimmers on the M4F
//!   ([`PolicyRef::act`] uses `MAX_OBS + 2 MAX_HIDDEN` floats, 1.3 KiB).
//! - Time: about 68 000 instructions per call for 25 swimmers on the M4F
//!   (qemu instruction count; roughly 0.4-0.5 ms at 168 MHz), under 3 us on
//!   the host (criterion bench `forward`).
//!
//! # Example
//!
//! ```
//! use controller::{Baseline, Controller, Status};
//! use controller::sim::{EnvConfig, Preset, SwarmEnv};
//!
//! let mut env = SwarmEnv::new(EnvConfig::preset(Preset::Env2, 9)).unwrap();
//! env.reset(Some(1)).unwrap();
//! let action = Baseline::default().act_view(&env.state().view());
//! assert_eq!(action.status, Status::Ok);
//! env.step(action.theta_m).unwrap();
//! ```
#![no_std]
#![cfg_attr(not(feature = "ffi"), forbid(unsafe_code))]
#![cfg_attr(feature = "ffi", deny(unsafe_code))]
#![deny(missing_docs)]

// Lets exported policy files name `controller::...` both inside this crate and
// when included elsewhere (the firmware).
extern crate self as controller;

#[cfg(feature = "std")]
extern crate std;

pub use sim;

pub mod baseline;
#[cfg(feature = "std")]
pub mod export;
#[cfg(feature = "fast-math")]
mod fast;
#[cfg(feature = "ffi")]
#[allow(unsafe_code)]
pub mod ffi;
mod input;
mod meta;
pub mod policies;
pub mod policy;
pub mod quant;
mod rollout;
mod status;
pub mod weight;

pub use baseline::Baseline;
pub use meta::{ActionDigest, Algorithm, EvalSummary, PolicyMeta, ReferenceRollout};
pub use policies::ExportedPolicy;
pub use policy::{
    Policy, PolicyError, PolicyParts, PolicyRef, FAST_MATH, MAX_HIDDEN, MAX_OBS, OBS_CLIP, OBS_EPS,
};
pub use rollout::{rollout, RolloutSummary};
pub use status::{Action, Status, SAFE_THETA_M};
pub use weight::{Bf16, Weight};

use sim::obs::SwarmView;

/// Anything that maps a swarm state to a field angle: [`Baseline`],
/// [`PolicyRef`], [`Policy`], [`ExportedPolicy`].
///
/// ```
/// use controller::{Baseline, Controller};
/// use controller::sim::{obs::SwarmView, Target};
/// let c: &dyn Controller = &Baseline::default();
/// let view = SwarmView {
///     x: &[0.0], y: &[0.0], phi: &[0.0], absorbed: &[false],
///     target: Target { x: 5.0, y: 0.0, r: 1.0 },
/// };
/// assert_eq!(c.act_view(&view).theta_m, 0.0);
/// ```
pub trait Controller {
    /// `theta_m` and its [`Status`] for the swarm in `view`. Never panics.
    fn act_view(&self, view: &SwarmView<'_>) -> Action;
}
