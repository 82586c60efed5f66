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
//! - [`anysize`]: the any-size policy ([`AnySizePolicy`], [`AnySizeRef`]): one
//!   permutation-invariant network for every swarm of 1 to 64 swimmers.
//! - [`Baseline`]: the classical per-swimmer steering rule, the reference every
//!   learned policy must beat and the firmware's fallback.
//! - [`Planner`]: the classical controller for maps with walls: a grid path
//!   to the target, then the baseline's rule toward the farthest waypoint in sight.
//! - [`policies`]: the exported, trained policies compiled in, with their
//!   [`PolicyMeta`] (training figures and a [`ReferenceRollout`]).
//! - [`rollout`]: one `sim` episode under any [`Controller`], with the
//!   [`ActionDigest`] an export records and the tests replay.
//! - [`Bf16`]: optional `bfloat16` storage of the weight matrices, for the
//!   largest policies (half the flash; host and firmware still agree bit for bit).
//! - [`quant`]: the integer-only controller (int8 weights, fixed-point
//!   encoders) for Cortex-M parts without an FPU; see `controller/INTEGER.md`.
//! - `ffi` (feature `ffi`): a C ABI, header in `include/swarmnav.h`.
//! - `export` and `OwnedPolicy` (feature `std`): writes an exported policy's
//!   source file; a policy's arrays in `Vec`s, the one owned weight type of the
//!   trainer, the tests and the fuzz targets.
//! - feature `fast-math`: a rational `tanh` instead of `libm::tanhf` (faster,
//!   within 3e-4 rad of the exact `theta_m`; host and firmware still agree with
//!   each other, but no longer with the reference rollouts recorded at export).
//!
//! The observation encodings are not here: the controller calls
//! [`sim::obs::encode`], the same function the trainer's environments use, so
//! the policy sees at deployment the observation bytes it was trained on.
//!
//! # What is bit-exact, and what is not
//!
//! An exported policy gives the same `theta_m` bits everywhere it runs: in the
//! reference rollout the trainer records at export (through this crate's
//! forward pass), in the tests' replay of it, on the host and on the firmware
//! (`controller/firmware/run.sh` checks every recorded case and the whole
//! reference episode on the Cortex-M4F). Training itself is not part of that
//! promise: the trainer's own forward pass uses a rational `tanh` and `f64`
//! observation statistics, so its mean action is close to this crate's
//! (`trainer/tests/export_matches_training.rs` checks within `1e-3` rad), not
//! the same bits. What the reference rollout pins is the exported controller,
//! from export to firmware.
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
//!   [`Policy::act_view`]; measured peak 1.2 KiB for 25 swimmers on the M4F
//!   ([`PolicyRef::act_view`] uses `MAX_OBS + 2 MAX_HIDDEN` floats, 1.8 KiB).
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

pub mod anysize;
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
#[cfg(feature = "std")]
mod owned;
pub mod planner;
pub mod policies;
pub mod policy;
pub mod quant;
mod rollout;
mod status;
pub mod weight;

pub use anysize::{AnySizePolicy, AnySizeRef};
pub use baseline::Baseline;
pub use meta::{ActionDigest, Algorithm, EvalSummary, PolicyMeta, ReferenceRollout};
#[cfg(feature = "std")]
pub use owned::OwnedPolicy;
pub use planner::Planner;
pub use policies::ExportedPolicy;
pub use policy::{
    Policy, PolicyError, PolicyParts, PolicyRef, FAST_MATH, MAX_HIDDEN, MAX_OBS, OBS_CLIP, OBS_EPS,
};
pub use rollout::{rollout, RolloutSummary};
pub use status::{Action, Status, SAFE_THETA_M};
pub use weight::{Bf16, Weight};

use sim::obs::SwarmView;
use sim::Target;

/// Anything that maps a swarm state to a field angle: [`Baseline`],
/// [`PolicyRef`], [`Policy`], [`ExportedPolicy`], [`policies::StoredPolicy`].
///
/// Implementors write [`Controller::act_view`]; [`Controller::act`], the entry
/// point for firmware that holds the swarm in its own arrays, is provided (bring
/// the trait into scope: `use controller::Controller;`).
///
/// ```
/// use controller::{Baseline, Controller};
/// use controller::sim::{obs::SwarmView, Target};
/// let c: &dyn Controller = &Baseline::default();
/// let target = Target { x: 5.0, y: 0.0, r: 1.0 };
/// let view = SwarmView { x: &[0.0], y: &[0.0], phi: &[0.0], absorbed: &[false], target };
/// assert_eq!(c.act_view(&view).theta_m, 0.0);
/// assert_eq!(c.act(&[0.0], &[0.0], &[0.0], &[false], target), c.act_view(&view));
/// ```
pub trait Controller {
    /// `theta_m` and its [`Status`] for the swarm in `view`. Never panics; a bad
    /// input gives [`SAFE_THETA_M`] and the [`Status`] that names the problem.
    fn act_view(&self, view: &SwarmView<'_>) -> Action;

    /// `theta_m` for the swarm in `view` among the walls of `map` (`None`: open
    /// space). Controllers that see walls (a policy trained on `ego-rays`,
    /// [`Planner`]) override it; the default ignores the map:
    /// [`Controller::act_view`].
    fn act_view_in(&self, view: &SwarmView<'_>, map: Option<&sim::Map>) -> Action {
        let _ = map;
        self.act_view(view)
    }

    /// [`Controller::act_view_in`] with `nav`, when given, the map's grid built
    /// once by the caller ([`sim::SwarmEnv::navigator`]): controllers that plan
    /// on the grid (a policy trained on `ego-path`, [`Planner`]) use it instead
    /// of building one. A `nav` of another map than `map` is ignored. Same
    /// bits as [`Controller::act_view_in`].
    fn act_view_nav(
        &self,
        view: &SwarmView<'_>,
        map: Option<&sim::Map>,
        nav: Option<&sim::nav::Navigator>,
    ) -> Action {
        let _ = nav;
        self.act_view_in(view, map)
    }

    /// `theta_m` for a raw swarm state: positions `x`, `y` (um), orientations
    /// `phi` (rad), `absorbed` flags, one entry per swimmer, and the target.
    /// [`Controller::act_view`] on those slices; never panics.
    fn act(&self, x: &[f32], y: &[f32], phi: &[f32], absorbed: &[bool], target: Target) -> Action {
        self.act_view(&SwarmView {
            x,
            y,
            phi,
            absorbed,
            target,
        })
    }
}
