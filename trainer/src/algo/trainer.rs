//! PPO and RPO for continuous actions, as cleanRL's `ppo_continuous_action.py` and
//! `rpo_continuous_action.py`, read top to bottom in [`Trainer::iterate`]: anneal the
//! learning rate, collect a rollout of `num_steps` steps in each of `num_envs`
//! environments, bootstrap and compute GAE, then `update_epochs` epochs of shuffled
//! minibatch updates with the clipped surrogate, the clipped value loss and the global
//! gradient-norm clip.
//!
//! The whole run state lives in [`Trainer`] and serialises with serde, so that a run can be
//! checkpointed and continued bit for bit. Random numbers (action noise, minibatch
//! shuffles, RPO's perturbation, initialisation) come from one seeded [`Pcg64`]; the
//! environments have their own generators, seeded `seed + i` at the first reset. Exact
//! equality with torch's random streams is neither possible nor attempted.

use std::time::Instant;

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};
use sim::{Curriculum, EnvConfig, Preset, SimError};

use crate::kernels;
use crate::nn::{standard_normal, Mlp, Workspace};
use crate::normalize::RunningMeanStd;
use crate::optim::Adam;
use crate::vecenv::{EpisodeRecord, StepOutcome, VecEnv};

/// `ln(sqrt(2 pi))`, the constant of the Gaussian log-density.
const LN_SQRT_2PI: f32 = 0.918_938_5;

/// PPO's hyperparameters, with cleanRL's defaults (SPEC section 4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PpoConfig {
    /// Total environment steps of the run (summed over the parallel environments).
    pub total_timesteps: u64,
    /// Adam's learning rate (before annealing).
    pub learning_rate: f64,
    /// Number of parallel environments (the preset's value, 1 unless it says otherwise).
    pub num_envs: usize,
    /// Steps per environment per rollout.
    pub num_steps: usize,
    /// Anneal the learning rate linearly to 0 over the iterations.
    pub anneal_lr: bool,
    /// Discount factor gamma.
    pub gamma: f64,
    /// Lambda of generalised advantage estimation.
    pub gae_lambda: f64,
    /// Minibatches per epoch.
    pub num_minibatches: usize,
    /// Epochs of minibatch updates per rollout.
    pub update_epochs: usize,
    /// Normalise the advantages within each minibatch.
    pub norm_adv: bool,
    /// Surrogate clipping coefficient (also the value clip range).
    pub clip_coef: f32,
    /// Clip the value loss as in the PPO paper's implementation.
    pub clip_vloss: bool,
    /// Entropy bonus coefficient.
    pub ent_coef: f32,
    /// Value loss coefficient.
    pub vf_coef: f32,
    /// Largest global gradient norm (actor, critic and log-std together).
    pub max_grad_norm: f32,
    /// Stop the epochs of an update early once the approximate KL exceeds this.
    pub target_kl: Option<f32>,
    /// Seed of the run.
    pub seed: u64,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            total_timesteps: 1_000_000,
            learning_rate: 3e-4,
            num_envs: 1,
            num_steps: 2048,
            anneal_lr: true,
            gamma: 0.99,
            gae_lambda: 0.95,
            num_minibatches: 32,
            update_epochs: 10,
            norm_adv: true,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            seed: 1,
        }
    }
}

impl PpoConfig {
    /// The defaults with the preset's number of parallel environments.
    pub fn for_preset(preset: Preset) -> Self {
        PpoConfig {
            num_envs: preset.num_envs(),
            ..Default::default()
        }
    }

    /// `num_envs * num_steps`.
    pub fn batch_size(&self) -> usize {
        self.num_envs * self.num_steps
    }

    /// `batch_size / num_minibatches` (integer division, as cleanRL).
    pub fn minibatch_size(&self) -> usize {
        self.batch_size() / self.num_minibatches.max(1)
    }

    /// `total_timesteps / batch_size` (integer division, as cleanRL).
    pub fn num_iterations(&self) -> u64 {
        self.total_timesteps / (self.batch_size().max(1) as u64)
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), TrainError> {
        let bad = |field: &'static str, why: String| Err(TrainError::Config { field, why });
        if self.num_envs == 0 {
            return bad("num_envs", "must be at least 1".into());
        }
        if self.num_steps == 0 {
            return bad("num_steps", "must be at least 1".into());
        }
        if self.num_minibatches == 0 || self.num_minibatches > self.batch_size() {
            return bad(
                "num_minibatches",
                format!(
                    "must be in 1..={} (the batch size), got {}",
                    self.batch_size(),
                    self.num_minibatches
                ),
            );
        }
        if self.norm_adv && self.minibatch_size() < 2 {
            return bad(
                "num_minibatches",
                "advantage normalisation needs minibatches of at least 2 samples".into(),
            );
        }
        if self.update_epochs == 0 {
            return bad("update_epochs", "must be at least 1".into());
        }
        if self.num_iterations() == 0 {
            return bad(
                "total_timesteps",
                format!(
                    "{} is less than one batch ({} steps)",
                    self.total_timesteps,
                    self.batch_size()
                ),
            );
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad(
                "learning_rate",
                format!("must be positive and finite, got {}", self.learning_rate),
            );
        }
        for (field, v) in [("gamma", self.gamma), ("gae_lambda", self.gae_lambda)] {
            if !(0.0..=1.0).contains(&v) {
                return bad(field, format!("must be in [0, 1], got {v}"));
            }
        }
        for (field, v) in [
            ("clip_coef", self.clip_coef),
            ("ent_coef", self.ent_coef),
            ("vf_coef", self.vf_coef),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, format!("must be finite and non-negative, got {v}"));
            }
        }
        if !(self.max_grad_norm.is_finite() && self.max_grad_norm > 0.0) {
            return bad(
                "max_grad_norm",
                format!("must be positive and finite, got {}", self.max_grad_norm),
            );
        }
        if let Some(kl) = self.target_kl {
            if !(kl.is_finite() && kl > 0.0) {
                return bad(
                    "target_kl",
                    format!("must be positive and finite, got {kl}"),
                );
            }
        }
        Ok(())
    }
}

/// RPO: PPO whose update perturbs the action mean by `U(-rpo_alpha, rpo_alpha)` noise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RpoConfig {
    /// Every PPO hyperparameter (the paper keeps 1M steps for RPO too).
    pub ppo: PpoConfig,
    /// Half-width of the uniform noise added to the action mean when the update
    /// re-evaluates stored actions.
    pub rpo_alpha: f32,
}

impl Default for RpoConfig {
    fn default() -> Self {
        RpoConfig {
            ppo: PpoConfig::default(),
            rpo_alpha: 0.5,
        }
    }
}

/// Which algorithm, without its hyperparameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Algo {
    /// Proximal policy optimisation.
    Ppo,
    /// Robust policy optimisation.
    Rpo,
}

impl Algo {
    /// `"ppo"` or `"rpo"`.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Ppo => "ppo",
            Algo::Rpo => "rpo",
        }
    }
}

/// The algorithm and its hyperparameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum AlgoConfig {
    /// PPO.
    Ppo(PpoConfig),
    /// RPO.
    Rpo(RpoConfig),
}

impl AlgoConfig {
    /// The defaults of `algo` for `preset`.
    pub fn defaults(algo: Algo, preset: Preset) -> Self {
        let ppo = PpoConfig::for_preset(preset);
        match algo {
            Algo::Ppo => AlgoConfig::Ppo(ppo),
            Algo::Rpo => AlgoConfig::Rpo(RpoConfig {
                ppo,
                ..Default::default()
            }),
        }
    }

    /// Which algorithm.
    pub fn algo(&self) -> Algo {
        match self {
            AlgoConfig::Ppo(_) => Algo::Ppo,
            AlgoConfig::Rpo(_) => Algo::Rpo,
        }
    }

    /// The PPO hyperparameters (shared by both).
    pub fn ppo(&self) -> &PpoConfig {
        match self {
            AlgoConfig::Ppo(p) => p,
            AlgoConfig::Rpo(r) => &r.ppo,
        }
    }

    /// The PPO hyperparameters, mutable.
    pub fn ppo_mut(&mut self) -> &mut PpoConfig {
        match self {
            AlgoConfig::Ppo(p) => p,
            AlgoConfig::Rpo(r) => &mut r.ppo,
        }
    }

    /// RPO's alpha, `None` for PPO.
    pub fn rpo_alpha(&self) -> Option<f32> {
        match self {
            AlgoConfig::Ppo(_) => None,
            AlgoConfig::Rpo(r) => Some(r.rpo_alpha),
        }
    }
}

/// Everything that defines a training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Algorithm and hyperparameters.
    pub algo: AlgoConfig,
    /// The environment of every parallel copy.
    pub env: EnvConfig,
    /// Target curriculum (`env-2-omc`), applied before each reset.
    pub curriculum: Option<Curriculum>,
    /// Coefficient of the distance-based reward shaping (0 = the paper's reward only);
    /// see [`crate::vecenv::VecEnv::with_shaping`].
    pub shaping: f32,
}

impl TrainConfig {
    /// The paper's configuration of `preset` with `swimmers` swimmers: the preset's
    /// environment, parallel environments and curriculum, and the defaults of `algo`.
    pub fn preset(preset: Preset, swimmers: usize, algo: Algo) -> Self {
        TrainConfig {
            algo: AlgoConfig::defaults(algo, preset),
            env: EnvConfig::preset(preset, swimmers),
            curriculum: preset.curriculum(),
            shaping: 0.0,
        }
    }
}

/// Why training stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A hyperparameter is out of range.
    #[error("invalid `{field}`: {why}")]
    Config {
        /// Name of the field.
        field: &'static str,
        /// What is wrong with it.
        why: String,
    },
    /// The simulator rejected an input or a configuration.
    #[error("simulator: {0}")]
    Sim(#[from] SimError),
    /// A loss, gradient, weight or action became NaN or infinite; the trainer was put
    /// back to its state before the iteration.
    #[error("{what} became non-finite in iteration {iteration} (epoch {epoch}, minibatch {minibatch}); the trainer state was left as before this iteration")]
    NonFinite {
        /// What went non-finite.
        what: &'static str,
        /// The iteration (from 1) that failed.
        iteration: u64,
        /// Update epoch (0 during the rollout).
        epoch: usize,
        /// Minibatch within the epoch.
        minibatch: usize,
    },
    /// All iterations are done.
    #[error("the run is complete: all {0} iterations are done")]
    Finished(u64),
    /// An observation of the wrong length was given to the policy.
    #[error("observation has {got} values, the policy expects {expected}")]
    ObsLength {
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
}

/// What one iteration did, for logging (cleanRL's scalars; the losses are those of the
/// last minibatch, the clip fraction the mean over all minibatches).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationStats {
    /// The iteration just done (from 1).
    pub iteration: u64,
    /// Environment steps after it.
    pub global_step: u64,
    /// Learning rate it used.
    pub learning_rate: f64,
    /// Clipped surrogate loss.
    pub policy_loss: f32,
    /// Value loss (with the 0.5 factor).
    pub value_loss: f32,
    /// Mean entropy of the action distribution.
    pub entropy: f32,
    /// `mean(-log ratio)`.
    pub old_approx_kl: f32,
    /// `mean((ratio - 1) - log ratio)`.
    pub approx_kl: f32,
    /// Fraction of samples whose ratio left `[1 - clip, 1 + clip]`.
    pub clipfrac: f32,
    /// `1 - Var(returns - values) / Var(returns)`; NaN if the returns are constant.
    pub explained_variance: f64,
    /// Environment steps per second of this iteration (rollout and update).
    pub steps_per_second: f64,
    /// Seconds spent collecting the rollout.
    pub rollout_seconds: f64,
    /// Seconds spent in the update.
    pub update_seconds: f64,
    /// Episodes that ended during the rollout, in order.
    pub episodes: Vec<FinishedEpisode>,
}

/// An episode that ended during a rollout.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FinishedEpisode {
    /// Return, length, environment and index.
    pub record: EpisodeRecord,
    /// `global_step` when it ended (as cleanRL logs it).
    pub global_step: u64,
}

/// The serialisable state of a run: networks, optimiser, environments with their wrappers
/// and generators, the run's generator and counters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct RunState {
    actor: Mlp,
    critic: Mlp,
    log_std: f32,
    adam: Adam,
    envs: VecEnv,
    rng: Pcg64,
    global_step: u64,
    /// Iterations completed.
    iteration: u64,
    /// Normalised observation of each environment (`obs_len x num_envs`).
    next_obs: Vec<f32>,
    /// 1.0 where the last step ended an episode.
    next_done: Vec<f32>,
}

/// A PPO/RPO run: create it, call [`Trainer::iterate`] until [`Trainer::done`].
///
/// The whole state needed to continue the run bit for bit serialises with serde;
/// the rollout buffers are rebuilt on first use.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Trainer {
    config: TrainConfig,
    state: RunState,
    #[serde(skip)]
    buf: Buffers,
}

/// Rollout storage and update scratch, preallocated once so that the loops do not
/// allocate.
#[derive(Clone, Debug, Default)]
struct Buffers {
    ready: bool,
    obs: Vec<f32>,
    actions: Vec<f32>,
    logprobs: Vec<f32>,
    rewards: Vec<f32>,
    dones: Vec<f32>,
    values: Vec<f32>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
    b_inds: Vec<usize>,
    mb: Minibatch,
    actor_ws: Workspace,
    critic_ws: Workspace,
    step_actor_ws: Workspace,
    step_critic_ws: Workspace,
    step_out: Vec<StepOutcome>,
    step_actions: Vec<f32>,
    grad_actor: Vec<f32>,
    grad_critic: Vec<f32>,
}

/// One minibatch gathered contiguously, with its output gradients.
#[derive(Clone, Debug, Default)]
struct Minibatch {
    obs: Vec<f32>,
    actions: Vec<f32>,
    logprobs: Vec<f32>,
    /// Normalised if `norm_adv`.
    advantages: Vec<f32>,
    returns: Vec<f32>,
    values: Vec<f32>,
    /// RPO's perturbation of each sample's action mean (0 for PPO).
    noise: Vec<f32>,
    d_mu: Vec<f32>,
    d_v: Vec<f32>,
}

/// Losses and diagnostics of one minibatch.
#[derive(Clone, Copy, Debug, Default)]
struct MinibatchStats {
    loss: f32,
    policy_loss: f32,
    value_loss: f32,
    entropy: f32,
    old_approx_kl: f32,
    approx_kl: f32,
    clipfrac: f32,
}

impl Trainer {
    /// A fresh run: networks initialised from the seed, environments reset with
    /// `seed + i`.
    pub fn new(config: TrainConfig) -> Result<Self, TrainError> {
        let ppo = config.algo.ppo();
        ppo.validate()?;
        if let Some(a) = config.algo.rpo_alpha() {
            if !(a.is_finite() && a >= 0.0) {
                return Err(TrainError::Config {
                    field: "rpo_alpha",
                    why: format!("must be finite and non-negative, got {a}"),
                });
            }
        }
        let mut envs = VecEnv::new(config.env, ppo.num_envs, ppo.gamma, config.curriculum)?
            .with_shaping(config.shaping)?;
        let obs_len = envs.obs_len();
        let mut rng = Pcg64::seed_from_u64(ppo.seed);
        // cleanRL builds the critic before the actor.
        let critic = Mlp::orthogonal(obs_len, 1, 1.0, &mut rng);
        let actor = Mlp::orthogonal(obs_len, 1, 0.01, &mut rng);
        let adam = Adam::new(critic.params().len() + actor.params().len() + 1, 1e-5);
        let mut next_obs = vec![0.0; obs_len * ppo.num_envs];
        envs.reset(ppo.seed, &mut next_obs)?;
        let state = RunState {
            actor,
            critic,
            log_std: 0.0,
            adam,
            envs,
            rng,
            global_step: 0,
            iteration: 0,
            next_obs,
            next_done: vec![0.0; ppo.num_envs],
        };
        Ok(Trainer {
            config,
            state,
            buf: Buffers::default(),
        })
    }

    /// Checks that a trainer decoded from a checkpoint is internally consistent:
    /// valid hyperparameters and environment, networks, optimiser state, wrappers
    /// and current observations of the sizes the configuration needs. A file with a
    /// valid header and CRC can still hold any values (found by fuzzing: a
    /// mismatched observation length panicked on resume).
    pub fn check_consistency(&self) -> Result<(), TrainError> {
        let bad = |why: &'static str| {
            Err(TrainError::Config {
                field: "checkpoint",
                why: why.to_string(),
            })
        };
        let ppo = self.config.algo.ppo();
        ppo.validate()?;
        self.config.env.validate()?;
        let st = &self.state;
        let obs_len = self.config.env.obs_len();
        if !(st.actor.is_consistent() && st.critic.is_consistent()) {
            return bad("a network's parameters do not match its sizes");
        }
        if st.actor.input_len() != obs_len
            || st.actor.output_len() != 1
            || st.critic.input_len() != obs_len
            || st.critic.output_len() != 1
        {
            return bad("the networks do not fit the environment's observation");
        }
        if !st
            .adam
            .covers(st.actor.params().len() + st.critic.params().len() + 1)
        {
            return bad("the optimiser state does not cover the networks");
        }
        if !st.envs.is_consistent(&self.config.env, ppo.num_envs) {
            return bad("the environments or their wrappers do not match the configuration");
        }
        if st.next_obs.len() != obs_len * ppo.num_envs || st.next_done.len() != ppo.num_envs {
            return bad("the current observations do not match the configuration");
        }
        if !st.log_std.is_finite() {
            return bad("log_std is not finite");
        }
        Ok(())
    }

    /// The run's configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// True when every iteration is done.
    pub fn done(&self) -> bool {
        self.state.iteration >= self.num_iterations()
    }

    /// Number of iterations of the run.
    pub fn num_iterations(&self) -> u64 {
        self.config.algo.ppo().num_iterations()
    }

    /// Iterations completed.
    pub fn iteration(&self) -> u64 {
        self.state.iteration
    }

    /// Environment steps taken.
    pub fn global_step(&self) -> u64 {
        self.state.global_step
    }

    /// Episodes finished across all environments.
    pub fn episodes_finished(&self) -> u64 {
        self.state.envs.episodes_finished()
    }

    /// The actor (policy mean) network.
    pub fn actor(&self) -> &Mlp {
        &self.state.actor
    }

    /// The critic (value) network.
    pub fn critic(&self) -> &Mlp {
        &self.state.critic
    }

    /// The state-independent log standard deviation of the policy.
    pub fn log_std(&self) -> f32 {
        self.state.log_std
    }

    /// The environments with their wrappers' state.
    pub fn vec_env(&self) -> &VecEnv {
        &self.state.envs
    }

    /// The observation statistics to freeze into a deployed policy: those of all
    /// environments merged (for one environment, exactly its statistics).
    pub fn obs_normalizer(&self) -> RunningMeanStd {
        self.state.envs.merged_obs_rms()
    }

    /// Mean and variance of [`Trainer::obs_normalizer`] in f32, for export.
    pub fn obs_mean_var(&self) -> (Vec<f32>, Vec<f32>) {
        let rms = self.obs_normalizer();
        (
            rms.mean.iter().map(|v| *v as f32).collect(),
            rms.var.iter().map(|v| *v as f32).collect(),
        )
    }

    /// The deterministic policy for evaluation: normalise `raw_obs` with the current
    /// (merged) statistics, clip to [-10, 10], take the actor's mean, clip to `[-pi, pi]`
    /// as the training environments do.
    pub fn act_deterministic(&self, raw_obs: &[f32]) -> Result<f32, TrainError> {
        let rms = self.obs_normalizer();
        if raw_obs.len() != rms.len() {
            return Err(TrainError::ObsLength {
                expected: rms.len(),
                got: raw_obs.len(),
            });
        }
        let mut x = vec![0.0; raw_obs.len()];
        rms.normalize(raw_obs, &mut x);
        let mut ws = Workspace::new(1, 1);
        let mut out = [0.0f32];
        self.state.actor.forward_one(&x, &mut ws, &mut out);
        Ok(out[0].clamp(-core::f32::consts::PI, core::f32::consts::PI))
    }

    fn ensure_buffers(&mut self) {
        if self.buf.ready {
            return;
        }
        let ppo = self.config.algo.ppo();
        let n = self.state.envs.obs_len();
        let batch = ppo.batch_size();
        let mb = ppo.minibatch_size().max(1);
        let ne = ppo.num_envs;
        self.buf = Buffers {
            ready: true,
            obs: vec![0.0; n * batch],
            actions: vec![0.0; batch],
            logprobs: vec![0.0; batch],
            rewards: vec![0.0; batch],
            dones: vec![0.0; batch],
            values: vec![0.0; batch],
            advantages: vec![0.0; batch],
            returns: vec![0.0; batch],
            b_inds: (0..batch).collect(),
            mb: Minibatch {
                obs: vec![0.0; n * mb],
                actions: vec![0.0; mb],
                logprobs: vec![0.0; mb],
                advantages: vec![0.0; mb],
                returns: vec![0.0; mb],
                values: vec![0.0; mb],
                noise: vec![0.0; mb],
                d_mu: vec![0.0; mb],
                d_v: vec![0.0; mb],
            },
            actor_ws: Workspace::new(mb, 1),
            critic_ws: Workspace::new(mb, 1),
            step_actor_ws: Workspace::new(ne, 1),
            step_critic_ws: Workspace::new(ne, 1),
            step_out: vec![
                StepOutcome {
                    reward: 0.0,
                    done: false
                };
                ne
            ],
            step_actions: vec![0.0; ne],
            grad_actor: vec![0.0; self.state.actor.params().len()],
            grad_critic: vec![0.0; self.state.critic.params().len()],
        };
    }

    /// One iteration: a rollout of `num_steps x num_envs` steps and one update.
    ///
    /// On error (non-finite numbers, a simulator error) the trainer is left exactly as
    /// before the call, so the caller can keep its last good checkpoint.
    pub fn iterate(&mut self) -> Result<IterationStats, TrainError> {
        if self.done() {
            return Err(TrainError::Finished(self.num_iterations()));
        }
        self.ensure_buffers();
        let backup = self.state.clone();
        match self.iterate_inner() {
            Ok(stats) => Ok(stats),
            Err(e) => {
                self.state = backup;
                Err(e)
            }
        }
    }

    fn iterate_inner(&mut self) -> Result<IterationStats, TrainError> {
        let t0 = Instant::now();
        let ppo = self.config.algo.ppo().clone();
        let iteration = self.state.iteration + 1;
        let num_iterations = ppo.num_iterations();

        // Annealing the rate: lr * (1 - (k - 1) / K).
        let learning_rate = if ppo.anneal_lr {
            let frac = 1.0 - (iteration as f64 - 1.0) / num_iterations as f64;
            frac * ppo.learning_rate
        } else {
            ppo.learning_rate
        };

        let episodes = self.rollout(&ppo, iteration)?;
        let t1 = Instant::now();

        // Bootstrap value if not done, then GAE.
        let next_value = {
            let st = &self.state;
            let ne = ppo.num_envs;
            st.critic
                .forward(&st.next_obs, ne, &mut self.buf.step_critic_ws);
            self.buf.step_critic_ws.output(ne).to_vec()
        };
        compute_gae(
            &GaeInput {
                rewards: &self.buf.rewards,
                values: &self.buf.values,
                dones: &self.buf.dones,
                next_value: &next_value,
                next_done: &self.state.next_done,
                gamma: ppo.gamma as f32,
                gae_lambda: ppo.gae_lambda as f32,
            },
            &mut self.buf.advantages,
            &mut self.buf.returns,
        );

        let last = self.update(&ppo, learning_rate, iteration)?;
        let t2 = Instant::now();

        let explained_variance = explained_variance(&self.buf.values, &self.buf.returns);
        self.state.iteration = iteration;
        let total = (t2 - t0).as_secs_f64();
        Ok(IterationStats {
            iteration,
            global_step: self.state.global_step,
            learning_rate,
            policy_loss: last.0.policy_loss,
            value_loss: last.0.value_loss,
            entropy: last.0.entropy,
            old_approx_kl: last.0.old_approx_kl,
            approx_kl: last.0.approx_kl,
            clipfrac: last.1,
            explained_variance,
            steps_per_second: ppo.batch_size() as f64 / total.max(1e-12),
            rollout_seconds: (t1 - t0).as_secs_f64(),
            update_seconds: (t2 - t1).as_secs_f64(),
            episodes,
        })
    }

    /// Collects `num_steps` steps in every environment into the rollout buffers.
    fn rollout(
        &mut self,
        ppo: &PpoConfig,
        iteration: u64,
    ) -> Result<Vec<FinishedEpisode>, TrainError> {
        let ne = ppo.num_envs;
        let n = self.state.envs.obs_len();
        let st = &mut self.state;
        let b = &mut self.buf;
        let std = libm::expf(st.log_std);
        let mut episodes = Vec::new();
        for step in 0..ppo.num_steps {
            st.global_step += ne as u64;
            let base = step * ne;
            b.obs[base * n..(base + ne) * n].copy_from_slice(&st.next_obs);
            b.dones[base..base + ne].copy_from_slice(&st.next_done);

            st.actor.forward(&st.next_obs, ne, &mut b.step_actor_ws);
            st.critic.forward(&st.next_obs, ne, &mut b.step_critic_ws);
            let mu = b.step_actor_ws.output(ne);
            let v = b.step_critic_ws.output(ne);
            for e in 0..ne {
                let eps = standard_normal(&mut st.rng) as f32;
                let action = mu[e] + std * eps;
                b.step_actions[e] = action;
                b.actions[base + e] = action;
                b.logprobs[base + e] = gaussian_log_prob(action, mu[e], st.log_std, std);
                b.values[base + e] = v[e];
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
            st.envs.step(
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
        Ok(episodes)
    }

    /// `update_epochs` epochs over shuffled minibatches. Returns the last minibatch's
    /// statistics and the mean clip fraction.
    fn update(
        &mut self,
        ppo: &PpoConfig,
        learning_rate: f64,
        iteration: u64,
    ) -> Result<(MinibatchStats, f32), TrainError> {
        let batch = ppo.batch_size();
        let mb_size = ppo.minibatch_size();
        let rpo_alpha = self.config.algo.rpo_alpha();
        let mut last = MinibatchStats::default();
        let mut clipfrac_sum = 0.0f64;
        let mut clipfrac_count = 0usize;
        let buf = &mut self.buf;
        let st = &mut self.state;
        buf.b_inds.clear();
        buf.b_inds.extend(0..batch);
        'epochs: for epoch in 0..ppo.update_epochs {
            buf.b_inds.shuffle(&mut st.rng);
            let mut start = 0;
            let mut minibatch = 0;
            while start < batch {
                let end = (start + mb_size).min(batch);
                let s = minibatch_step(st, buf, ppo, rpo_alpha, learning_rate, start, end)
                    .map_err(|what| TrainError::NonFinite {
                        what,
                        iteration,
                        epoch,
                        minibatch,
                    })?;
                clipfrac_sum += s.clipfrac as f64;
                clipfrac_count += 1;
                last = s;
                start = end;
                minibatch += 1;
            }
            if let Some(kl) = ppo.target_kl {
                if last.approx_kl > kl {
                    break 'epochs;
                }
            }
        }
        for (what, ok) in [
            ("an actor weight", kernels::all_finite(st.actor.params())),
            ("a critic weight", kernels::all_finite(st.critic.params())),
            ("log_std", st.log_std.is_finite()),
        ] {
            if !ok {
                return Err(TrainError::NonFinite {
                    what,
                    iteration,
                    epoch: ppo.update_epochs,
                    minibatch: 0,
                });
            }
        }
        Ok((last, (clipfrac_sum / clipfrac_count.max(1) as f64) as f32))
    }
}

/// One minibatch: gather, losses and gradients, global norm clip, Adam step. An `Err`
/// names what went non-finite (before anything was applied).
fn minibatch_step(
    st: &mut RunState,
    buf: &mut Buffers,
    ppo: &PpoConfig,
    rpo_alpha: Option<f32>,
    learning_rate: f64,
    start: usize,
    end: usize,
) -> Result<MinibatchStats, &'static str> {
    let n = end - start;
    gather_minibatch(buf, st.envs.obs_len(), start, end, ppo.norm_adv);
    // RPO: a fresh U(-alpha, alpha) for the mean of every sample of every minibatch.
    for z in &mut buf.mb.noise[..n] {
        *z = match rpo_alpha {
            Some(alpha) => st.rng.random::<f32>() * (2.0 * alpha) - alpha,
            None => 0.0,
        };
    }
    let (stats, mut d_log_std) = loss_and_gradients(st, buf, ppo, n)?;

    // Global gradient-norm clip over critic, actor and log_std together (clip_grad_norm_).
    let sq = kernels::sum_squares(&buf.grad_critic)
        + kernels::sum_squares(&buf.grad_actor)
        + (d_log_std as f64) * (d_log_std as f64);
    let total_norm = sq.sqrt() as f32;
    if !total_norm.is_finite() {
        return Err("the gradient");
    }
    let coef = ppo.max_grad_norm / (total_norm + 1e-6);
    if coef < 1.0 {
        kernels::scale_inplace(coef, &mut buf.grad_critic);
        kernels::scale_inplace(coef, &mut buf.grad_actor);
        d_log_std *= coef;
    }

    let mut log_std_slot = [st.log_std];
    st.adam.step(
        learning_rate,
        &mut [
            st.critic.params_mut(),
            st.actor.params_mut(),
            &mut log_std_slot,
        ],
        &[&buf.grad_critic[..], &buf.grad_actor[..], &[d_log_std][..]],
    );
    st.log_std = log_std_slot[0];
    Ok(stats)
}

/// Copies the samples `b_inds[start..end]` into the contiguous minibatch buffers and
/// normalises their advantages (mean and unbiased std of the minibatch, as torch.std).
fn gather_minibatch(buf: &mut Buffers, n_obs: usize, start: usize, end: usize, norm_adv: bool) {
    let idx = &buf.b_inds[start..end];
    let n = idx.len();
    let mb = &mut buf.mb;
    for (k, &i) in idx.iter().enumerate() {
        mb.obs[k * n_obs..(k + 1) * n_obs].copy_from_slice(&buf.obs[i * n_obs..(i + 1) * n_obs]);
        mb.actions[k] = buf.actions[i];
        mb.logprobs[k] = buf.logprobs[i];
        mb.advantages[k] = buf.advantages[i];
        mb.returns[k] = buf.returns[i];
        mb.values[k] = buf.values[i];
    }
    if norm_adv {
        let adv = &mut mb.advantages[..n];
        let inv_n = 1.0 / n as f32;
        let mut mean = 0.0f32;
        for a in adv.iter() {
            mean += *a;
        }
        mean *= inv_n;
        let mut var = 0.0f32;
        for a in adv.iter() {
            var += (*a - mean) * (*a - mean);
        }
        let std = (var / (n as f32 - 1.0).max(1.0)).sqrt();
        for a in adv.iter_mut() {
            *a = (*a - mean) / (std + 1e-8);
        }
    }
}

/// Forward passes, losses, and the gradient of
/// `pg_loss - ent_coef * entropy + vf_coef * v_loss` into `buf.grad_actor`,
/// `buf.grad_critic` and the returned log_std gradient, for the `n` gathered samples
/// (with their RPO noise in `buf.mb.noise`).
fn loss_and_gradients(
    st: &RunState,
    buf: &mut Buffers,
    ppo: &PpoConfig,
    n: usize,
) -> Result<(MinibatchStats, f32), &'static str> {
    let (stats, d_log_std) = losses(st, buf, ppo, n)?;
    let x = &buf.mb.obs[..n * st.envs.obs_len()];
    st.actor.backward(
        x,
        n,
        &mut buf.actor_ws,
        &buf.mb.d_mu[..n],
        &mut buf.grad_actor,
    );
    st.critic.backward(
        x,
        n,
        &mut buf.critic_ws,
        &buf.mb.d_v[..n],
        &mut buf.grad_critic,
    );
    Ok((stats, d_log_std))
}

/// The forward half of [`loss_and_gradients`]: losses, the loss gradient with respect to
/// the network outputs (`buf.mb.d_mu`, `buf.mb.d_v`) and to log_std.
#[allow(clippy::needless_range_loop)] // sample k of several parallel arrays
fn losses(
    st: &RunState,
    buf: &mut Buffers,
    ppo: &PpoConfig,
    n: usize,
) -> Result<(MinibatchStats, f32), &'static str> {
    let n_obs = st.envs.obs_len();
    let mb = &mut buf.mb;
    let x = &mb.obs[..n * n_obs];
    st.actor.forward(x, n, &mut buf.actor_ws);
    st.critic.forward(x, n, &mut buf.critic_ws);

    let log_std = st.log_std;
    let std = libm::expf(log_std);
    let var = std * std;
    let inv_n = 1.0 / n as f32;

    // Policy loss and its gradient with respect to the action mean and log_std.
    let clip = ppo.clip_coef;
    let mu = buf.actor_ws.output(n);
    let mut stats = MinibatchStats::default();
    let mut pg_loss = 0.0f32;
    let mut d_log_std = 0.0f32;
    let mut clipped = 0usize;
    for k in 0..n {
        let mean = mu[k] + mb.noise[k];
        let a = mb.actions[k];
        let new_logp = gaussian_log_prob(a, mean, log_std, std);
        let logratio = new_logp - mb.logprobs[k];
        let ratio = libm::expf(logratio);
        stats.old_approx_kl += -logratio;
        stats.approx_kl += (ratio - 1.0) - logratio;
        if (ratio - 1.0).abs() > clip {
            clipped += 1;
        }
        let adv = mb.advantages[k];
        let loss1 = -adv * ratio;
        let loss2 = -adv * ratio.clamp(1.0 - clip, 1.0 + clip);
        pg_loss += loss1.max(loss2);
        // d max(loss1, loss2) / d ratio: through loss1 when it is larger, and when the two
        // are equal inside the clip range (torch splits ties evenly; both halves carry -adv).
        let inside = ratio >= 1.0 - clip && ratio <= 1.0 + clip;
        let d_ratio = if loss1 > loss2 || inside {
            -adv * inv_n
        } else {
            0.0
        };
        let d_logp = d_ratio * ratio;
        let z = (a - mean) / var;
        mb.d_mu[k] = d_logp * z;
        d_log_std += d_logp * ((a - mean) * z - 1.0);
    }
    stats.policy_loss = pg_loss * inv_n;
    stats.old_approx_kl *= inv_n;
    stats.approx_kl *= inv_n;
    stats.clipfrac = clipped as f32 * inv_n;
    // Entropy of a Gaussian does not depend on the mean: 0.5 + ln(sqrt(2 pi)) + log_std.
    stats.entropy = 0.5 + LN_SQRT_2PI + log_std;
    d_log_std -= ppo.ent_coef;

    // Value loss and its gradient with respect to the value.
    let v = buf.critic_ws.output(n);
    let mut v_loss = 0.0f32;
    let dv_scale = ppo.vf_coef * 0.5 * inv_n;
    for k in 0..n {
        let ret = mb.returns[k];
        let diff = v[k] - ret;
        let unclipped = diff * diff;
        if ppo.clip_vloss {
            let old = mb.values[k];
            let delta = v[k] - old;
            let inside = delta >= -clip && delta <= clip;
            let vc = old + delta.clamp(-clip, clip);
            let clipped_sq = (vc - ret) * (vc - ret);
            v_loss += unclipped.max(clipped_sq);
            let g_unclipped = 2.0 * diff;
            let g_clipped = if inside { 2.0 * (vc - ret) } else { 0.0 };
            // torch.max sends the gradient to the larger side, half to each on a tie.
            let g = if unclipped > clipped_sq {
                g_unclipped
            } else if unclipped < clipped_sq {
                g_clipped
            } else {
                0.5 * (g_unclipped + g_clipped)
            };
            mb.d_v[k] = dv_scale * g;
        } else {
            v_loss += unclipped;
            mb.d_v[k] = dv_scale * 2.0 * diff;
        }
    }
    stats.value_loss = 0.5 * v_loss * inv_n;
    stats.loss = stats.policy_loss - ppo.ent_coef * stats.entropy + ppo.vf_coef * stats.value_loss;
    if !stats.policy_loss.is_finite() {
        return Err("the policy loss");
    }
    if !stats.value_loss.is_finite() {
        return Err("the value loss");
    }
    if !stats.loss.is_finite() {
        return Err("the loss");
    }
    Ok((stats, d_log_std))
}

/// `log N(a; mean, std^2)` as torch's `Normal.log_prob`.
#[inline]
fn gaussian_log_prob(a: f32, mean: f32, log_std: f32, std: f32) -> f32 {
    let d = a - mean;
    -(d * d) / (2.0 * std * std) - log_std - LN_SQRT_2PI
}

/// Inputs of [`compute_gae`]; every per-step slice is `num_steps x num_envs`, step-major
/// (index `t * num_envs + env`), as cleanRL's buffers.
pub struct GaeInput<'a> {
    /// Rewards of each step.
    pub rewards: &'a [f32],
    /// Value estimates of each step's observation.
    pub values: &'a [f32],
    /// 1.0 where the observation of step `t` starts a new episode (the previous step
    /// ended one).
    pub dones: &'a [f32],
    /// Value of the observation after the last step, per environment.
    pub next_value: &'a [f32],
    /// 1.0 where the last step ended an episode, per environment.
    pub next_done: &'a [f32],
    /// Discount.
    pub gamma: f32,
    /// GAE lambda.
    pub gae_lambda: f32,
}

/// Generalised advantage estimation with cleanRL's `next_done` bootstrapping: no value
/// is bootstrapped across a step that ended an episode (terminated or truncated).
/// Writes `advantages` and `returns = advantages + values`.
pub fn compute_gae(input: &GaeInput<'_>, advantages: &mut [f32], returns: &mut [f32]) {
    let ne = input.next_value.len();
    if ne == 0 {
        return;
    }
    let num_steps = input.rewards.len() / ne;
    for e in 0..ne {
        let mut lastgaelam = 0.0f32;
        for t in (0..num_steps).rev() {
            let (nextnonterminal, nextvalue) = if t + 1 == num_steps {
                (1.0 - input.next_done[e], input.next_value[e])
            } else {
                (
                    1.0 - input.dones[(t + 1) * ne + e],
                    input.values[(t + 1) * ne + e],
                )
            };
            let i = t * ne + e;
            let delta =
                input.rewards[i] + input.gamma * nextvalue * nextnonterminal - input.values[i];
            lastgaelam = delta + input.gamma * input.gae_lambda * nextnonterminal * lastgaelam;
            advantages[i] = lastgaelam;
            returns[i] = lastgaelam + input.values[i];
        }
    }
}

/// `1 - Var(y_true - y_pred) / Var(y_true)` (population variances in f64); NaN when
/// `Var(y_true) == 0`, as cleanRL.
pub fn explained_variance(y_pred: &[f32], y_true: &[f32]) -> f64 {
    let n = y_true.len().min(y_pred.len());
    if n == 0 {
        return f64::NAN;
    }
    let var = |f: &dyn Fn(usize) -> f64| {
        let mean = (0..n).map(f).sum::<f64>() / n as f64;
        (0..n).map(|i| (f(i) - mean).powi(2)).sum::<f64>() / n as f64
    };
    let var_y = var(&|i| y_true[i] as f64);
    if var_y == 0.0 {
        return f64::NAN;
    }
    1.0 - var(&|i| y_true[i] as f64 - y_pred[i] as f64) / var_y
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Budget of the learning test.
    const LEARNING_TEST_STEPS: u64 = 200_000;

    #[test]
    fn inconsistent_decoded_state_is_an_error() {
        let t = Trainer::new(small_config(1, 64, 2)).unwrap();
        assert!(t.check_consistency().is_ok());
        let mut bad = t.clone();
        bad.state.next_obs.pop();
        assert!(bad.check_consistency().is_err());
        let mut bad = t.clone();
        bad.state.next_done.push(0.0);
        assert!(bad.check_consistency().is_err());
        let mut bad = t.clone();
        bad.state.log_std = f32::NAN;
        assert!(bad.check_consistency().is_err());
        let mut bad = t.clone();
        bad.state.adam = Adam::new(3, 1e-5);
        assert!(bad.check_consistency().is_err());
        let mut bad = t.clone();
        bad.state.actor = Mlp::zeros(bad.state.actor.input_len() + 1, 1);
        assert!(bad.check_consistency().is_err());
        let mut bad = t;
        bad.config.algo.ppo_mut().num_envs = 2;
        assert!(bad.check_consistency().is_err());
    }

    fn small_config(seed: u64, num_steps: usize, iterations: u64) -> TrainConfig {
        let mut cfg = TrainConfig::preset(Preset::Env0, 4, Algo::Ppo);
        let ppo = cfg.algo.ppo_mut();
        ppo.num_steps = num_steps;
        ppo.num_minibatches = 4;
        ppo.update_epochs = 2;
        ppo.total_timesteps = num_steps as u64 * iterations;
        ppo.seed = seed;
        cfg
    }

    /// A trainer with one rollout and its advantages in the buffers, and minibatch
    /// `0..n` gathered, with stored log-probabilities and values shifted so that every
    /// branch of both clipped losses is taken by some sample.
    fn gathered(algo: Algo, n: usize) -> Trainer {
        let mut cfg = small_config(5, 64, 1);
        cfg.algo.ppo_mut().num_minibatches = 2;
        if algo == Algo::Rpo {
            cfg.algo = AlgoConfig::Rpo(RpoConfig {
                ppo: cfg.algo.ppo().clone(),
                rpo_alpha: 0.5,
            });
        }
        let mut t = Trainer::new(cfg).unwrap();
        let ppo = t.config.algo.ppo().clone();
        t.ensure_buffers();
        t.rollout(&ppo, 1).unwrap();
        let nv = {
            t.state
                .critic
                .forward(&t.state.next_obs, 1, &mut t.buf.step_critic_ws);
            t.buf.step_critic_ws.output(1).to_vec()
        };
        compute_gae(
            &GaeInput {
                rewards: &t.buf.rewards,
                values: &t.buf.values,
                dones: &t.buf.dones,
                next_value: &nv,
                next_done: &t.state.next_done,
                gamma: 0.99,
                gae_lambda: 0.95,
            },
            &mut t.buf.advantages,
            &mut t.buf.returns,
        );
        // Random advantages and returns: the rollout's rewards are mostly 0.
        let mut r = Pcg64::seed_from_u64(9);
        for i in 0..64 {
            t.buf.advantages[i] = standard_normal(&mut r) as f32;
            t.buf.returns[i] = standard_normal(&mut r) as f32;
            let k = i % 4;
            t.buf.logprobs[i] += [0.0, 0.5, -0.5, 0.1][k];
            t.buf.values[i] += [0.0, 0.5, -0.5, 0.05][k];
        }
        t.state.log_std = -0.3;
        // Give the actor's output layer some weight so the mean varies.
        let out_w = t.state.actor.params().len() - 65;
        for p in &mut t.state.actor.params_mut()[out_w..] {
            *p *= 50.0;
        }
        let obs_len = t.state.envs.obs_len();
        gather_minibatch(&mut t.buf, obs_len, 0, n, true);
        for z in &mut t.buf.mb.noise[..n] {
            *z = if algo == Algo::Rpo {
                t.state.rng.random::<f32>() - 0.5
            } else {
                0.0
            };
        }
        t
    }

    fn check_loss_gradient(algo: Algo) {
        let n = 32;
        let mut t = gathered(algo, n);
        let ppo = PpoConfig {
            ent_coef: 0.01,
            ..t.config.algo.ppo().clone()
        };
        let (_, d_log_std) = loss_and_gradients(&t.state, &mut t.buf, &ppo, n).unwrap();
        let g_actor = t.buf.grad_actor.clone();
        let g_critic = t.buf.grad_critic.clone();
        let loss_at =
            |t: &mut Trainer, st: &RunState| losses(st, &mut t.buf, &ppo, n).unwrap().0.loss as f64;
        let here = t.state.clone();
        let base = loss_at(&mut t, &here);
        let h = 1e-3f32;
        let mut checked = 0;
        let mut kinks = 0;
        let mut worst = 0.0f64;
        for which in 0..2 {
            let len = if which == 0 {
                g_actor.len()
            } else {
                g_critic.len()
            };
            // A sparse sample of the hidden weights, some first-layer biases, and the
            // whole output layer (with the last biases of the second layer).
            let b1 = crate::nn::HIDDEN * t.state.envs.obs_len();
            let picks = (0..len).step_by(97).chain(b1..b1 + 8).chain(len - 70..len);
            for i in picks {
                let mut plus = t.state.clone();
                let mut minus = t.state.clone();
                if which == 0 {
                    plus.actor.params_mut()[i] += h;
                    minus.actor.params_mut()[i] -= h;
                } else {
                    plus.critic.params_mut()[i] += h;
                    minus.critic.params_mut()[i] -= h;
                }
                let (lp, lm) = (loss_at(&mut t, &plus), loss_at(&mut t, &minus));
                let g = if which == 0 { g_actor[i] } else { g_critic[i] } as f64;
                // The clipped losses have kinks; where the one-sided slopes disagree, a
                // sample crossed one within +-h and central differences mean nothing.
                let (right, left) = ((lp - base) / h as f64, (base - lm) / h as f64);
                if (right - left).abs() > 0.05 * right.abs().max(left.abs()) + 2e-3 {
                    kinks += 1;
                    continue;
                }
                let fd = (lp - lm) / (2.0 * h as f64);
                // The floor absorbs f32 rounding of the loss (about 1e-7 / h).
                let err = (fd - g).abs() / (5e-3 + fd.abs().max(g.abs()));
                if err > 2e-2 {
                    eprintln!("{which}/{i}: fd {fd} vs analytic {g}");
                }
                worst = worst.max(err);
                checked += 1;
            }
        }
        let mut plus = t.state.clone();
        let mut minus = t.state.clone();
        plus.log_std += h;
        minus.log_std -= h;
        let fd = (loss_at(&mut t, &plus) - loss_at(&mut t, &minus)) / (2.0 * h as f64);
        assert!(
            (fd - d_log_std as f64).abs() < 2e-2 * fd.abs().max(1e-2),
            "log_std: fd {fd} vs {d_log_std}"
        );
        assert!(
            checked > 100 && kinks * 20 < checked,
            "{checked} parameters checked, {kinks} at kinks"
        );
        assert!(
            worst < 2e-2,
            "{algo:?}: worst relative gradient error {worst}"
        );
    }

    #[test]
    fn ppo_loss_gradient_matches_finite_differences() {
        check_loss_gradient(Algo::Ppo);
    }

    #[test]
    fn rpo_loss_gradient_matches_finite_differences() {
        check_loss_gradient(Algo::Rpo);
    }

    #[test]
    fn every_loss_branch_is_exercised() {
        let n = 32;
        let mut t = gathered(Algo::Ppo, n);
        let ppo = t.config.algo.ppo().clone();
        let (stats, _) = loss_and_gradients(&t.state, &mut t.buf, &ppo, n).unwrap();
        // Shifted log-probabilities put about half of the ratios outside the clip range.
        assert!(
            stats.clipfrac > 0.2 && stats.clipfrac < 0.8,
            "clipfrac {}",
            stats.clipfrac
        );
        assert!(stats.approx_kl > 0.0);
        assert!((stats.entropy - (0.5 + LN_SQRT_2PI - 0.3)).abs() < 1e-6);
    }

    fn bits(t: &Trainer) -> Vec<u32> {
        let s = &t.state;
        s.actor
            .params()
            .iter()
            .chain(s.critic.params())
            .chain([&s.log_std])
            .map(|v| v.to_bits())
            .collect()
    }

    #[test]
    fn same_seed_same_run_bit_for_bit_and_different_seed_differs() {
        let run = |seed| {
            let mut t = Trainer::new(small_config(seed, 256, 2)).unwrap();
            let mut returns = Vec::new();
            while !t.done() {
                let s = t.iterate().unwrap();
                returns.extend(
                    s.episodes
                        .iter()
                        .map(|e| (e.record.ret, e.record.length, e.global_step)),
                );
            }
            (bits(&t), returns, serde_json::to_string(&t).unwrap())
        };
        let a = run(1);
        let b = run(1);
        assert_eq!(a.0, b.0);
        assert_eq!(a.1, b.1);
        assert_eq!(a.2, b.2);
        let c = run(2);
        assert_ne!(a.0, c.0);
    }

    #[test]
    fn a_restored_checkpoint_continues_bit_for_bit() {
        let mut straight = Trainer::new(small_config(3, 128, 3)).unwrap();
        straight.iterate().unwrap();
        let saved = serde_json::to_string(&straight).unwrap();
        let mut resumed: Trainer = serde_json::from_str(&saved).unwrap();
        while !straight.done() {
            let a = straight.iterate().unwrap();
            let b = resumed.iterate().unwrap();
            assert_eq!(a.episodes, b.episodes);
            assert_eq!(a.policy_loss.to_bits(), b.policy_loss.to_bits());
        }
        assert!(resumed.done());
        assert_eq!(bits(&straight), bits(&resumed));
        assert_eq!(
            serde_json::to_string(&straight).unwrap(),
            serde_json::to_string(&resumed).unwrap()
        );
        assert!(matches!(straight.iterate(), Err(TrainError::Finished(3))));
    }

    #[test]
    fn non_finite_weights_are_reported_and_the_state_is_kept() {
        let mut t = Trainer::new(small_config(4, 64, 4)).unwrap();
        t.iterate().unwrap();
        // A NaN in the critic's output bias: values, advantages and the losses go NaN.
        let last = t.state.critic.params().len() - 1;
        t.state.critic.params_mut()[last] = f32::NAN;
        let before = serde_json::to_string(&t).unwrap();
        let err = t.iterate().unwrap_err();
        assert!(
            matches!(
                err,
                TrainError::NonFinite {
                    what: "the policy loss",
                    iteration: 2,
                    epoch: 0,
                    minibatch: 0
                }
            ),
            "{err}"
        );
        assert_eq!(serde_json::to_string(&t).unwrap(), before);
        // A NaN in the actor's output bias: the sampled action is NaN.
        t.state.critic.params_mut()[last] = 0.0;
        let last = t.state.actor.params().len() - 1;
        t.state.actor.params_mut()[last] = f32::INFINITY;
        let before = serde_json::to_string(&t).unwrap();
        let err = t.iterate().unwrap_err();
        assert!(
            matches!(
                err,
                TrainError::NonFinite {
                    what: "the sampled action",
                    ..
                }
            ),
            "{err}"
        );
        assert_eq!(serde_json::to_string(&t).unwrap(), before);
        assert_eq!(t.iteration(), 1);
    }

    #[test]
    fn act_deterministic_checks_the_observation() {
        let t = Trainer::new(small_config(1, 64, 1)).unwrap();
        let n = t.config().env.obs_len();
        let a = t.act_deterministic(&vec![1.0; n]).unwrap();
        assert!(a.is_finite() && a.abs() <= core::f32::consts::PI);
        assert!(matches!(
            t.act_deterministic(&[0.0; 3]),
            Err(TrainError::ObsLength { got: 3, .. })
        ));
    }

    /// PPO on env-0 with 4 swimmers (seed 1, 200k steps, about 5 s in release) learns to
    /// bring the swarm to the target. The reward is sparse: a fresh policy's swarm drifts
    /// along +x and rarely meets the target, so some seeds (4 and 5 of 1..=5) see no reward
    /// within this budget; seeds 1, 2 and 3 reach a mean return of 4.0.
    /// Slow without optimisations: run with `cargo test --release`.
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "takes minutes in a debug build; run cargo test --release"
    )]
    fn ppo_learns_env0_with_4_swimmers() {
        let mut cfg = TrainConfig::preset(Preset::Env0, 4, Algo::Ppo);
        cfg.algo.ppo_mut().total_timesteps = LEARNING_TEST_STEPS;
        let mut t = Trainer::new(cfg).unwrap();
        let mut returns = Vec::new();
        while !t.done() {
            let s = t.iterate().unwrap();
            returns.extend(s.episodes.iter().map(|e| e.record.ret));
        }
        let tail = &returns[returns.len().saturating_sub(100)..];
        let mean = tail.iter().sum::<f32>() / tail.len() as f32;
        eprintln!(
            "mean return of the last {} episodes after {} steps: {mean}",
            tail.len(),
            t.global_step()
        );
        assert!(
            mean >= 3.5,
            "mean return of the last {} episodes: {mean}",
            tail.len()
        );
    }

    #[test]
    fn gae_matches_hand_computation_with_a_done_in_the_middle() {
        // One env, 4 steps; the step at t=1 ended an episode, so dones[2] = 1.
        let rewards = [1.0, 2.0, 0.5, 1.0];
        let values = [0.5, 1.0, 0.2, 0.4];
        let dones = [0.0, 0.0, 1.0, 0.0];
        let (g, l) = (0.9f32, 0.8f32);
        let mut adv = [0.0; 4];
        let mut ret = [0.0; 4];
        compute_gae(
            &GaeInput {
                rewards: &rewards,
                values: &values,
                dones: &dones,
                next_value: &[2.0],
                next_done: &[0.0],
                gamma: g,
                gae_lambda: l,
            },
            &mut adv,
            &mut ret,
        );
        // t=3: delta = 1 + 0.9*2 - 0.4 = 2.4; A3 = 2.4
        // t=2: delta = 0.5 + 0.9*0.4 - 0.2 = 0.66; A2 = 0.66 + 0.72*2.4 = 2.388
        // t=1: next is a new episode: delta = 2 - 1 = 1; A1 = 1
        // t=0: delta = 1 + 0.9*1 - 0.5 = 1.4; A0 = 1.4 + 0.72*1 = 2.12
        let want = [2.12, 1.0, 2.388, 2.4];
        for i in 0..4 {
            assert!(
                (adv[i] - want[i]).abs() < 1e-5,
                "A{i} = {} vs {}",
                adv[i],
                want[i]
            );
            assert!((ret[i] - (want[i] + values[i])).abs() < 1e-5);
        }
        // A final step that ended an episode bootstraps nothing.
        compute_gae(
            &GaeInput {
                rewards: &rewards,
                values: &values,
                dones: &dones,
                next_value: &[2.0],
                next_done: &[1.0],
                gamma: g,
                gae_lambda: l,
            },
            &mut adv,
            &mut ret,
        );
        assert!((adv[3] - 0.6).abs() < 1e-6);
    }

    #[test]
    fn gae_keeps_envs_apart() {
        // Two envs interleaved step-major; env 1 gets rewards 10x env 0's.
        let rewards = [1.0, 10.0, 1.0, 10.0];
        let values = [0.0; 4];
        let dones = [0.0; 4];
        let mut adv = [0.0; 4];
        let mut ret = [0.0; 4];
        compute_gae(
            &GaeInput {
                rewards: &rewards,
                values: &values,
                dones: &dones,
                next_value: &[0.0, 0.0],
                next_done: &[0.0, 0.0],
                gamma: 0.5,
                gae_lambda: 1.0,
            },
            &mut adv,
            &mut ret,
        );
        assert_eq!(adv, [1.5, 15.0, 1.0, 10.0]);
    }

    #[test]
    fn explained_variance_cases() {
        assert_eq!(explained_variance(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]), 1.0);
        assert!(explained_variance(&[0.0, 0.0], &[1.0, 1.0]).is_nan());
        // Predicting the mean explains nothing.
        assert!(explained_variance(&[2.0, 2.0, 2.0], &[1.0, 2.0, 3.0]).abs() < 1e-12);
    }

    #[test]
    fn config_defaults_and_validation() {
        let c = PpoConfig::default();
        assert_eq!(c.batch_size(), 2048);
        assert_eq!(c.minibatch_size(), 64);
        assert_eq!(c.num_iterations(), 488);
        assert_eq!(PpoConfig::for_preset(Preset::Env2Om).num_envs, 4);
        assert_eq!(PpoConfig::for_preset(Preset::Env2Om).num_iterations(), 122);
        assert!(c.validate().is_ok());
        let bad = PpoConfig {
            total_timesteps: 100,
            ..Default::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(TrainError::Config {
                field: "total_timesteps",
                ..
            })
        ));
        let bad = PpoConfig {
            num_minibatches: 0,
            ..Default::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(TrainError::Config {
                field: "num_minibatches",
                ..
            })
        ));
        assert_eq!(RpoConfig::default().rpo_alpha, 0.5);
    }
}
