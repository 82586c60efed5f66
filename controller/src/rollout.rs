//! Running a controller through a `sim` episode: the reference rollout that an
//! export records and the tests replay, and the evaluation loop.

use sim::{SimError, SwarmEnv};

use crate::{ActionDigest, Controller, Status};

/// What one episode under a controller produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RolloutSummary {
    /// Steps taken until the episode terminated or was truncated.
    pub steps: u32,
    /// Swimmers absorbed at the end.
    pub absorbed: u32,
    /// Whether every swimmer was absorbed.
    pub all_absorbed: bool,
    /// [`ActionDigest`] of every `theta_m` applied.
    pub digest: u64,
    /// The first status other than [`Status::Ok`] the controller returned, if any
    /// (its [`crate::SAFE_THETA_M`] was applied and the episode went on).
    pub first_failure: Option<Status>,
}

/// Resets `env` with `seed`, then steps it with `controller`'s `theta_m` for what
/// the camera shows (`SwarmEnv::camera_view`: the state itself unless the env's
/// world has a noisy or late camera) until the episode ends. The controller
/// encodes the swarm itself, so the environment's observations are not built
/// ([`SwarmEnv::step_state`]). The first `first_actions.len()` actions' bits are
/// written to `first_actions` (pass `&mut []` for none).
///
/// This is the reference rollout of [`crate::ReferenceRollout`]: the trainer calls
/// it at export, the tests call it again on the compiled-in policy, and the two
/// must agree bit for bit. For a curriculum preset, set the target half-width on
/// `env` before calling.
///
/// ```
/// use controller::{rollout, Baseline};
/// use controller::sim::{EnvConfig, Preset, SwarmEnv};
/// let mut env = SwarmEnv::new(EnvConfig::preset(Preset::Env0, 4)).unwrap();
/// let r = rollout(&Baseline::default(), &mut env, 3, &mut []).unwrap();
/// assert!(r.all_absorbed && r.absorbed == 4 && r.steps > 0);
/// ```
pub fn rollout(
    controller: &dyn Controller,
    env: &mut SwarmEnv,
    seed: u64,
    first_actions: &mut [u32],
) -> Result<RolloutSummary, SimError> {
    env.reset(Some(seed))?;
    let mut digest = ActionDigest::new();
    let mut first_failure = None;
    let mut slots = first_actions.iter_mut();
    loop {
        let map = env.config().map.as_ref();
        let action = controller.act_view_nav(&env.camera_view(), map, env.navigator());
        if !action.is_ok() && first_failure.is_none() {
            first_failure = Some(action.status);
        }
        digest.push(action.theta_m);
        if let Some(slot) = slots.next() {
            *slot = action.theta_m.to_bits();
        }
        let step = env.step_state(action.theta_m)?;
        if step.terminated || step.truncated {
            break;
        }
    }
    let state = env.state();
    let absorbed = state.absorbed_count();
    Ok(RolloutSummary {
        steps: state.steps,
        absorbed: absorbed as u32,
        all_absorbed: absorbed == state.len(),
        digest: digest.finish(),
        first_failure,
    })
}
