//! The state a run's steps share: what is checkpointed ([`RunState`]) and the rollout
//! and update buffers ([`Buffers`], rebuilt on first use). Its own file so that the
//! rollout and the update, which both work on it, depend on it and not on the
//! [`super::trainer::Trainer`] that drives them.

use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use super::net::{Net, Workspace};
use super::optim::Adam;
use super::pool::Pool;
use crate::env::vecenv::{StepOutcome, VecEnv};

/// The serialisable state of a run: networks, optimiser, environments with their wrappers
/// and generators, the run's generator and counters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(super) struct RunState {
    pub(super) actor: Net,
    pub(super) critic: Net,
    pub(super) log_std: f32,
    pub(super) adam: Adam,
    pub(super) envs: VecEnv,
    pub(super) rng: Pcg64,
    pub(super) global_step: u64,
    /// Iterations completed.
    pub(super) iteration: u64,
    /// Normalised observation of each environment (`obs_len x num_envs`).
    pub(super) next_obs: Vec<f32>,
    /// 1.0 where the last step ended an episode.
    pub(super) next_done: Vec<f32>,
}

/// Rollout storage and update scratch, preallocated once so that the loops do not
/// allocate.
#[derive(Clone, Debug, Default)]
pub(super) struct Buffers {
    pub(super) ready: bool,
    pub(super) obs: Vec<f32>,
    pub(super) actions: Vec<f32>,
    pub(super) logprobs: Vec<f32>,
    pub(super) rewards: Vec<f32>,
    pub(super) dones: Vec<f32>,
    pub(super) values: Vec<f32>,
    pub(super) advantages: Vec<f32>,
    pub(super) returns: Vec<f32>,
    pub(super) b_inds: Vec<usize>,
    pub(super) mb: Minibatch,
    pub(super) actor_ws: Workspace,
    pub(super) critic_ws: Workspace,
    pub(super) step_actor_ws: Workspace,
    pub(super) step_critic_ws: Workspace,
    pub(super) step_out: Vec<StepOutcome>,
    pub(super) step_actions: Vec<f32>,
    pub(super) grad_actor: Vec<f32>,
    pub(super) grad_critic: Vec<f32>,
    /// The rollout's values, computed for the whole batch after it.
    pub(super) values_ws: Workspace,
    /// The threads of the update's phases (not part of the run: any size gives the same
    /// bits).
    pub(super) pool: Pool,
}

/// One minibatch gathered contiguously, with its output gradients.
#[derive(Clone, Debug, Default)]
pub(super) struct Minibatch {
    pub(super) obs: Vec<f32>,
    pub(super) actions: Vec<f32>,
    pub(super) logprobs: Vec<f32>,
    /// Normalised if `norm_adv`.
    pub(super) advantages: Vec<f32>,
    pub(super) returns: Vec<f32>,
    pub(super) values: Vec<f32>,
    /// RPO's perturbation of each sample's action mean (0 for PPO).
    pub(super) noise: Vec<f32>,
    pub(super) d_mu: Vec<f32>,
    pub(super) d_v: Vec<f32>,
}
