//! The quantised versions of the compiled-in trained policies, with what the
//! quantiser recorded about each.
//!
//! Each is one data-only file `NAME.rs` beside this one, written by
//! `cargo run --release -p controller --example quantize -- --write` (through
//! `controller::quant::quantise`): a `pub static POLICY: QuantPolicy<OBS, 64>` and a
//! `pub const META: QuantMeta<'static>`, registered below by hand (two lines).
//! Every entry is checked at compile time ([`super::QuantPolicy::check`]).

use sim::obs::SwarmView;

use super::anysize::{QuantAnySize, QuantAnySizeRef};
use super::{FixedView, QAction, QuantError, QuantPolicy};
use crate::{Action, Controller, EvalSummary, ReferenceRollout};

/// What the quantiser recorded about a quantised policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuantMeta<'a> {
    /// Module name under `controller::quant::policies`.
    pub name: &'a str,
    /// The float policy it was quantised from (its module under
    /// `controller::policies`, whose `META` gives preset and training).
    pub source: &'a str,
    /// `sim` preset name.
    pub preset: &'a str,
    /// Calibration: episodes run with the float policy (seeds
    /// `calibration_first_seed + k`, disjoint from the evaluation seeds) whose
    /// observations chose the weight clipping.
    pub calibration_episodes: u32,
    /// Seed of the first calibration episode.
    pub calibration_first_seed: u64,
    /// Largest angular distance (rad) between the integer and the float
    /// policy's `theta_m` over the calibration states (whole path: encoder,
    /// network and, for `ego`, the turn).
    pub calibration_max_error: f32,
    /// The same, mean.
    pub calibration_mean_error: f32,
    /// The integer policy on the float policy's evaluation episodes (same
    /// seeds, same target half-width).
    pub eval: EvalSummary,
    /// The float policy on those episodes, recomputed at quantisation.
    pub float_eval: EvalSummary,
    /// The integer policy's reference episode through `sim` (state converted
    /// exactly to fixed point each step, `theta_m` converted back exactly).
    pub reference: ReferenceRollout<'a>,
}

/// A quantised policy of any size, behind a trait object.
pub trait FixedController: Sync {
    /// [`QuantPolicy::act_fixed`].
    fn act_fixed(&self, view: &FixedView<'_>) -> QAction;
    /// [`QuantPolicy::act_view_q`].
    fn act_view_q(&self, view: &SwarmView<'_>) -> QAction;
    /// Observation length.
    fn obs_len(&self) -> usize;
}

impl<const OBS: usize, const H: usize> FixedController for QuantPolicy<OBS, H> {
    fn act_fixed(&self, view: &FixedView<'_>) -> QAction {
        QuantPolicy::act_fixed(self, view)
    }
    fn act_view_q(&self, view: &SwarmView<'_>) -> QAction {
        QuantPolicy::act_view_q(self, view)
    }
    fn obs_len(&self) -> usize {
        OBS
    }
}

/// One compiled-in quantised policy and its record.
#[derive(Clone, Copy)]
pub struct QuantExported {
    /// The checked integer policy.
    pub policy: &'static dyn FixedController,
    /// What the quantiser recorded.
    pub meta: &'static QuantMeta<'static>,
}

impl core::fmt::Debug for QuantExported {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("QuantExported")
            .field("meta", self.meta)
            .finish_non_exhaustive()
    }
}

impl QuantExported {
    /// Checks `policy` ([`QuantPolicy::check`]) and wraps it.
    pub const fn new<const OBS: usize, const H: usize>(
        policy: &'static QuantPolicy<OBS, H>,
        meta: &'static QuantMeta<'static>,
    ) -> Result<QuantExported, QuantError> {
        match policy.check() {
            Ok(()) => Ok(QuantExported { policy, meta }),
            Err(e) => Err(e),
        }
    }
}

impl Controller for QuantExported {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        let a = self.policy.act_view_q(view);
        Action {
            theta_m: a.theta_m_f32(),
            status: a.status,
        }
    }
}

/// Compile-time failure for a corrupt quantised file (const context only).
const fn panic_on(_: QuantError) -> QuantExported {
    panic!("quantised policy fails QuantPolicy::check")
}

macro_rules! quantised {
    ($m:ident) => {
        match QuantExported::new(&$m::POLICY, &$m::META) {
            Ok(p) => p,
            Err(e) => panic_on(e),
        }
    };
}

// BEGIN QUANTISED MODULES
/// [`crate::policies::env_2_omc_n16_rpo_s1`] in int8 (`full-bearing`, 16 swimmers).
#[rustfmt::skip]
pub mod env_2_omc_n16_rpo_s1_int8;
/// [`crate::policies::env_2_omc_n25_rpo_ego_s1`] in int8 (`ego`, 25 swimmers).
#[rustfmt::skip]
pub mod env_2_omc_n25_rpo_ego_s1_int8;
/// [`crate::policies::env_2_anysize_n4_25_ppo_s1`] in int8 (any size, [`super::anysize`]).
#[rustfmt::skip]
pub mod env_2_anysize_n4_25_ppo_s1_int8;
// END QUANTISED MODULES

/// Every quantised policy.
///
/// ```
/// for p in controller::quant::policies::ALL {
///     assert!(controller::policies::find(p.meta.source).is_some());
/// }
/// ```
pub static ALL: &[QuantExported] = &[
    // BEGIN QUANTISED ENTRIES
    quantised!(env_2_omc_n16_rpo_s1_int8),
    quantised!(env_2_omc_n25_rpo_ego_s1_int8),
    // END QUANTISED ENTRIES
];

/// The quantised policy named `name`, if any.
pub fn find(name: &str) -> Option<&'static QuantExported> {
    ALL.iter().find(|p| p.meta.name == name)
}

/// One compiled-in quantised any-size policy ([`super::anysize`]) and its record.
#[derive(Debug, Clone, Copy)]
pub struct QuantAnySizeExported {
    /// The checked integer policy.
    pub policy: QuantAnySizeRef<'static>,
    /// What the quantiser recorded (its reference rollout at the float
    /// policy's reference size).
    pub meta: &'static QuantMeta<'static>,
}

impl QuantAnySizeExported {
    /// Checks `policy` ([`QuantAnySize::check`]) and wraps it.
    pub const fn new<const P: usize, const R: usize>(
        policy: &'static QuantAnySize<P, R>,
        meta: &'static QuantMeta<'static>,
    ) -> Result<QuantAnySizeExported, QuantError> {
        let policy = policy.parts();
        match policy.check() {
            Ok(()) => Ok(QuantAnySizeExported { policy, meta }),
            Err(e) => Err(e),
        }
    }
}

impl Controller for QuantAnySizeExported {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        Controller::act_view(&self.policy, view)
    }
}

/// Compile-time failure for a corrupt quantised any-size file.
const fn panic_anysize(_: QuantError) -> QuantAnySizeExported {
    panic!("quantised any-size policy fails QuantAnySize::check")
}

/// Every quantised any-size policy.
///
/// ```
/// for p in controller::quant::policies::ANYSIZE {
///     assert!(controller::policies::find_anysize(p.meta.source).is_some());
/// }
/// ```
pub static ANYSIZE: &[QuantAnySizeExported] = &[
    match QuantAnySizeExported::new(
        &env_2_anysize_n4_25_ppo_s1_int8::POLICY,
        &env_2_anysize_n4_25_ppo_s1_int8::META,
    ) {
        Ok(p) => p,
        Err(e) => panic_anysize(e),
    },
];

/// The quantised any-size policy named `name`, if any.
pub fn find_anysize(name: &str) -> Option<&'static QuantAnySizeExported> {
    ANYSIZE.iter().find(|p| p.meta.name == name)
}
