//! The rollout: `num_steps` steps of every environment with actions sampled from the
//! current policy, stored for the update. Sampling is never perturbed (RPO perturbs the
//! mean only when the update re-evaluates the stored actions).

use super::config::PpoConfig;
use super::error::TrainError;
use super::kernels;
use super::nn::standard_normal;
use super::state::{Buffers, RunState};
use crate::env::vecenv::EpisodeRecord;
use serde::{Deserialize, Serialize};

/// An episode that ended during a rollout.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FinishedEpisode {
    /// Return, length, environment and index.
    pub record: EpisodeRecord,
    /// `global_step` when it ended (as cleanRL logs it).
    pub global_step: u64,
}

/// `ln(sqrt(2 pi))`, the constant of the Gaussian log-density.
pub(super) const LN_SQRT_2PI: f32 = 0.918_938_5;

/// Collects `num_steps` steps in every environment into the rollout buffers.
pub(super) fn collect(
    st: &mut RunState,
    b: &mut Buffers,
    ppo: &PpoConfig,
    iteration: u64,
) -> Result<Vec<FinishedEpisode>, TrainError> {
    let ne = ppo.num_envs();
    let n = st.envs.obs_len();
    let std = libm::expf(st.log_std);
    let mut episodes = Vec::new();
    for step in 0..ppo.num_steps {
        st.global_step += ne as u64;
        let base = step * ne;
        b.obs[base * n..(base + ne) * n].copy_from_slice(&st.next_obs);
        b.dones[base..base + ne].copy_from_slice(&st.next_done);

        st.actor.forward(&st.next_obs, ne, &mut b.step_actor_ws);
        let mu = b.step_actor_ws.output(ne);
        for (e, &mean) in mu.iter().enumerate() {
            let eps = standard_normal(&mut st.rng) as f32;
            let action = mean + std * eps;
            b.step_actions[e] = action;
            b.actions[base + e] = action;
            b.logprobs[base + e] = gaussian_log_prob(action, mean, st.log_std, std);
        }
        if !kernels::all_finite(&b.step_actions) {
            return Err(TrainError::NonFinite {
                what: "the sampled action",
                iteration,
                epoch: 0,
                minibatch: 0,
            });
        }

        let global_step = st.global_step;
        st.envs.step_in(
            &mut b.pool,
            &b.step_actions,
            &mut st.next_obs,
            &mut b.step_out,
            |record| {
                episodes.push(FinishedEpisode {
                    record,
                    global_step,
                })
            },
        )?;
        for e in 0..ne {
            b.rewards[base + e] = b.step_out[e].reward;
            st.next_done[e] = if b.step_out[e].done { 1.0 } else { 0.0 };
        }
    }
    values(st, b, ppo.batch_size());
    Ok(episodes)
}

/// The critic's value of every stored observation, in one batched pass split over the
/// pool's threads. The value of a sample does not depend on the batch it is computed in
/// (each output is its own chain of operations), so these are the bits a per-step pass
/// gives, without the critic in the serial loop.
fn values(st: &RunState, b: &mut Buffers, batch: usize) {
    let n_obs = st.envs.obs_len();
    {
        let x = &b.obs[..batch * n_obs];
        let ws = b.values_ws.share(&st.critic, batch);
        let nt = b.pool.threads();
        b.pool
            .run(|t| st.critic.forward_phase(x, batch, &ws, t, nt));
    }
    b.values[..batch].copy_from_slice(b.values_ws.output(batch));
}

/// `log N(a; mean, std^2)` as torch's `Normal.log_prob`.
#[inline]
pub(super) fn gaussian_log_prob(a: f32, mean: f32, log_std: f32, std: f32) -> f32 {
    let d = a - mean;
    -(d * d) / (2.0 * std * std) - log_std - LN_SQRT_2PI
}
