//! The exported, trained policies compiled into this crate.
//!
//! Each policy is one data-only file `NAME.rs` beside this one, written by the
//! trainer through `controller::export` (feature `std`): a `pub static POLICY:
//! Policy<OBS>` and a `pub const META: PolicyMeta<'static>`. The trainer then adds
//! it here between the `BEGIN`/`END` markers (`controller::export::register_policy`
//! does that edit): one documented `pub mod NAME;` line and one
//! `exported!(NAME)` entry in [`ALL`] (`exported_bf16!(NAME)` for a policy
//! whose weight matrices are stored as [`Bf16`]).
//!
//! Every entry is checked when this crate compiles (sizes, finite weights,
//! non-negative variances, metadata consistent with the weights): a corrupt
//! export is a compile error, not a runtime surprise.
//!
//! No policy is checked in until one has been trained: test policies are
//! generated in the tests, never stored here.

use crate::{
    Action, AnySizePolicy, AnySizeRef, Bf16, Controller, Policy, PolicyError, PolicyMeta, PolicyRef,
};
use sim::obs::SwarmView;

/// A checked compiled-in policy in either weight storage.
#[derive(Debug, Clone, Copy)]
pub enum StoredPolicy {
    /// `f32` weights: exactly the trained policy.
    F32(PolicyRef<'static>),
    /// [`Bf16`] weight matrices: the trained policy rounded (see [`Bf16`]).
    Bf16(PolicyRef<'static, Bf16>),
}

impl StoredPolicy {
    /// `theta_m` for the swarm in `view` ([`PolicyRef::act_view`];
    /// [`Controller::act`] for raw slices).
    pub fn act_view(&self, view: &SwarmView<'_>) -> Action {
        match self {
            StoredPolicy::F32(p) => p.act_view(view),
            StoredPolicy::Bf16(p) => p.act_view(view),
        }
    }

    /// [`StoredPolicy::act_view`] with `libm::tanhf` even under `fast-math`
    /// ([`PolicyRef::act_view_exact`]).
    pub fn act_view_exact(&self, view: &SwarmView<'_>) -> Action {
        match self {
            StoredPolicy::F32(p) => p.act_view_exact(view),
            StoredPolicy::Bf16(p) => p.act_view_exact(view),
        }
    }

    /// Observation length.
    pub const fn obs_len(&self) -> usize {
        match self {
            StoredPolicy::F32(p) => p.obs_len(),
            StoredPolicy::Bf16(p) => p.obs_len(),
        }
    }
}

impl Controller for StoredPolicy {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        StoredPolicy::act_view(self, view)
    }

    fn act_view_in(&self, view: &SwarmView<'_>, map: Option<&sim::Map>) -> Action {
        match self {
            StoredPolicy::F32(p) => p.act_view_in(view, map),
            StoredPolicy::Bf16(p) => p.act_view_in(view, map),
        }
    }
}

/// One compiled-in policy: its checked forward pass and what training recorded.
#[derive(Debug, Clone, Copy)]
pub struct ExportedPolicy {
    /// The checked forward pass over the `static` arrays.
    pub policy: StoredPolicy,
    /// What training recorded, including the reference rollout.
    pub meta: &'static PolicyMeta<'static>,
}

/// Checks that `meta` agrees with the policy's sizes.
const fn check_meta(
    meta: &PolicyMeta<'_>,
    swimmers: usize,
    encoding: sim::obs::Encoding,
    hidden: usize,
) -> Result<(), PolicyError> {
    if meta.swimmers != swimmers {
        return Err(PolicyError::MetaMismatch { field: "swimmers" });
    }
    if meta.encoding as u8 != encoding as u8 {
        return Err(PolicyError::MetaMismatch { field: "encoding" });
    }
    if meta.hidden != hidden {
        return Err(PolicyError::MetaMismatch { field: "hidden" });
    }
    Ok(())
}

impl ExportedPolicy {
    /// Checks `policy` ([`PolicyRef::new`]) and that `meta` agrees with it
    /// (swimmers, encoding, hidden width).
    pub const fn new<const OBS: usize, const H: usize>(
        policy: &'static Policy<OBS, H>,
        meta: &'static PolicyMeta<'static>,
    ) -> Result<ExportedPolicy, PolicyError> {
        let checked = match policy.checked() {
            Ok(p) => p,
            Err(e) => return Err(e),
        };
        match check_meta(meta, policy.swimmers, policy.encoding, H) {
            Ok(()) => Ok(ExportedPolicy {
                policy: StoredPolicy::F32(checked),
                meta,
            }),
            Err(e) => Err(e),
        }
    }

    /// [`ExportedPolicy::new`] for a policy with [`Bf16`] weight matrices.
    pub const fn new_bf16<const OBS: usize, const H: usize>(
        policy: &'static Policy<OBS, H, Bf16>,
        meta: &'static PolicyMeta<'static>,
    ) -> Result<ExportedPolicy, PolicyError> {
        let checked = match policy.checked() {
            Ok(p) => p,
            Err(e) => return Err(e),
        };
        match check_meta(meta, policy.swimmers, policy.encoding, H) {
            Ok(()) => Ok(ExportedPolicy {
                policy: StoredPolicy::Bf16(checked),
                meta,
            }),
            Err(e) => Err(e),
        }
    }
}

impl Controller for ExportedPolicy {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        self.policy.act_view(view)
    }

    fn act_view_in(&self, view: &SwarmView<'_>, map: Option<&sim::Map>) -> Action {
        self.policy.act_view_in(view, map)
    }
}

/// Builds an [`ExportedPolicy`] from module `$m` at compile time. Used only in
/// the initializer of [`ALL`], so its `panic!` is a compile-time error and never
/// code in the binary.
#[allow(unused_macros)]
macro_rules! exported {
    ($m:ident) => {
        match ExportedPolicy::new(&$m::POLICY, &$m::META) {
            Ok(p) => p,
            Err(e) => panic_on(e),
        }
    };
}

/// [`exported!`] for a policy stored with [`Bf16`] weight matrices.
#[allow(unused_macros)]
macro_rules! exported_bf16 {
    ($m:ident) => {
        match ExportedPolicy::new_bf16(&$m::POLICY, &$m::META) {
            Ok(p) => p,
            Err(e) => panic_on(e),
        }
    };
}

/// One compiled-in any-size policy ([`crate::anysize`]): its checked forward pass
/// and what training recorded (`meta.swimmers` is its reference episode's swarm size;
/// the policy takes any size from 1 to 64).
#[derive(Debug, Clone, Copy)]
pub struct ExportedAnySize {
    /// The checked forward pass over the `static` arrays.
    pub policy: AnySizeRef<'static>,
    /// What training recorded, including the reference rollout.
    pub meta: &'static PolicyMeta<'static>,
}

impl ExportedAnySize {
    /// Checks `policy` ([`AnySizeRef::new`]) and that `meta` agrees with it (the `ego`
    /// encoding, `hidden` = the width of `phi`).
    pub const fn new<const P: usize, const R: usize>(
        policy: &'static AnySizePolicy<P, R>,
        meta: &'static PolicyMeta<'static>,
    ) -> Result<ExportedAnySize, PolicyError> {
        let checked = match policy.checked() {
            Ok(p) => p,
            Err(e) => return Err(e),
        };
        match check_meta(meta, meta.swimmers, sim::obs::Encoding::Ego, P) {
            Ok(()) => Ok(ExportedAnySize {
                policy: checked,
                meta,
            }),
            Err(e) => Err(e),
        }
    }
}

impl Controller for ExportedAnySize {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        self.policy.act_view(view)
    }
}

/// [`exported!`] for an any-size policy.
#[allow(unused_macros)]
macro_rules! exported_anysize {
    ($m:ident) => {
        match ExportedAnySize::new(&$m::POLICY, &$m::META) {
            Ok(p) => p,
            Err(e) => panic_anysize(e),
        }
    };
}

/// [`panic_on`] for an any-size policy.
#[allow(dead_code)]
const fn panic_anysize(e: PolicyError) -> ExportedAnySize {
    let _ = panic_on(e);
    panic!("exported any-size policy is corrupt")
}

/// Compile-time failure for a corrupt export (evaluated in `const` context only).
#[allow(dead_code)]
const fn panic_on(e: PolicyError) -> ExportedPolicy {
    match e {
        PolicyError::BadSwimmerCount { .. } => panic!("exported policy: bad swimmer count"),
        PolicyError::BadHidden { .. } => panic!("exported policy: bad hidden width"),
        PolicyError::BadLength { .. } => panic!("exported policy: an array has the wrong length"),
        PolicyError::NonFinite { .. } => panic!("exported policy: a value is NaN or infinite"),
        PolicyError::NegativeVariance { .. } => panic!("exported policy: a variance is negative"),
        PolicyError::MetaMismatch { .. } => panic!("exported policy: META disagrees with POLICY"),
    }
}

// BEGIN EXPORTED MODULES (edited by controller::export::register_policy)
/// `rpo` on `env-2-omc`, 16 swimmers, seed 1, 999424 steps (training return 9.30, eval mean absorbed 7.74 over 100 episodes).
#[rustfmt::skip]
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod env_2_omc_n16_rpo_s1;
/// `rpo` on `env-2-omc`, 25 swimmers, seed 1, 999424 steps (training return 24.75, eval mean absorbed 25.00 over 100 episodes).
#[rustfmt::skip]
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod env_2_omc_n25_rpo_ego_s1;
/// `rpo` on `env-3`, 16 swimmers, seed 1, 2998272 steps (training return 15.93, eval mean absorbed 16.00 over 100 episodes).
#[rustfmt::skip]
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod env_3_n16_rpo_ego_s1;
/// `rpo` on `env-4-fork`, 16 swimmers, seed 1, 2998272 steps (training return 16.00, eval mean absorbed 16.00 over 100 episodes).
#[rustfmt::skip]
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod env_4_fork_n16_rpo_ego_rays_s1;
/// `ppo` on `env-2`, 25 swimmers, seed 1, 1638400 steps (training return 16.44, eval mean absorbed 24.98 over 100 episodes).
#[rustfmt::skip]
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod env_2_anysize_n4_25_ppo_s1;
/// `env-2`, 16 swimmers, seed 1, `--encoding ego-sorted`: the planner distilled (`trainer distill
/// --rounds 10`: behaviour cloning and 10 DAgger rounds; no RL step, so no training return), eval
/// mean absorbed 16.00 over 100 episodes, 164.2 mean steps on the speed table's episodes.
#[rustfmt::skip]
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod env_2_n16_ppo_ego_sorted_distilled_s1;
/// `env-4-maze`, 16 swimmers, seed 1, `--encoding ego-path`: the map planner distilled (`trainer
/// distill --rounds 8`: behaviour cloning and 8 DAgger rounds; no RL step, so no training return),
/// eval mean absorbed 15.62 over 100 episodes, 97% of them all-in.
#[rustfmt::skip]
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod env_4_maze_n16_rpo_ego_path_distilled_s1;
/// `rpo` on `env-4-fork`, 25 swimmers, seed 1, 19996672 steps (training return 25.00, eval mean absorbed 25.00 over 100 episodes).
#[rustfmt::skip]
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod env_4_fork_n25_rpo_ego_path_s1;
/// `rpo` on `env-4-bend`, 16 swimmers, seed 2, 9998336 steps (training return 16.00, eval mean absorbed 16.00 over 100 episodes).
#[rustfmt::skip]
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod env_4_bend_n16_rpo_ego_path_s2;
/// `env-4-posts`, 16 swimmers, seed 1, `--encoding ego-path-sorted`: the search among the walls
/// distilled (`trainer distill --map-teacher search --horizon 120 --straight-in 0 --steer-noise 0.2
/// --rounds 4`: behaviour cloning and 4 DAgger rounds; no RL step, so no training return), eval
/// mean absorbed 16.00 over 100 episodes, all of them all-in.
#[rustfmt::skip]
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod env_4_posts_n16_rpo_ego_path_sorted_distilled_s1;
/// `env-2`, 16 swimmers, seed 1, `ego-sorted` observations: distilled (`trainer distill`, 10 DAgger
/// rounds, the search's copies rolled out under the policy of run `env-2-n16-ppo-s1` (checkpoint
/// FNV-1a c98ddc7596f1979f); no RL step, so no training return), eval mean absorbed 16.00 over 100
/// episodes, 100% of them all-in, 147.0 mean steps.
#[rustfmt::skip]
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod env_2_n16_ppo_ego_sorted_rollout2_s1;
/// `env-2`, 25 swimmers, seed 1, `ego-sorted` observations: distilled (`trainer distill`, 10 DAgger
/// rounds, the search's copies rolled out under the policy of run `env-2-n25-ppo-s1` (checkpoint
/// FNV-1a bf97934b7c47b945); no RL step, so no training return), eval mean absorbed 25.00 over 100
/// episodes, 100% of them all-in, 187.8 mean steps.
#[rustfmt::skip]
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod env_2_n25_ppo_ego_sorted_rollout3_s1;
// END EXPORTED MODULES

/// Every exported policy, in the order they were registered.
///
/// ```
/// for p in controller::policies::ALL {
///     assert_eq!(p.meta.obs_len(), p.policy.obs_len());
/// }
/// ```
pub static ALL: &[ExportedPolicy] = &[
    // BEGIN EXPORTED ENTRIES
    exported!(env_2_omc_n16_rpo_s1),
    exported!(env_2_omc_n25_rpo_ego_s1),
    exported!(env_3_n16_rpo_ego_s1),
    exported!(env_4_fork_n16_rpo_ego_rays_s1),
    exported!(env_2_n16_ppo_ego_sorted_distilled_s1),
    exported!(env_4_maze_n16_rpo_ego_path_distilled_s1),
    exported!(env_4_fork_n25_rpo_ego_path_s1),
    exported!(env_4_bend_n16_rpo_ego_path_s2),
    exported!(env_4_posts_n16_rpo_ego_path_sorted_distilled_s1),
    exported!(env_2_n16_ppo_ego_sorted_rollout2_s1),
    exported!(env_2_n25_ppo_ego_sorted_rollout3_s1),
    // END EXPORTED ENTRIES
];

/// Every exported any-size policy ([`crate::anysize`]), in the order they were
/// registered.
pub static ANYSIZE: &[ExportedAnySize] = &[
    // BEGIN ANYSIZE ENTRIES
    exported_anysize!(env_2_anysize_n4_25_ppo_s1),
    // END ANYSIZE ENTRIES
];

/// The exported any-size policy named `name`, if any.
pub fn find_anysize(name: &str) -> Option<&'static ExportedAnySize> {
    ANYSIZE.iter().find(|p| p.meta.name == name)
}

/// The exported policy named `name` (its module name), if any.
///
/// ```
/// assert!(controller::policies::find("no-such-policy").is_none());
/// ```
pub fn find(name: &str) -> Option<&'static ExportedPolicy> {
    ALL.iter().find(|p| p.meta.name == name)
}
