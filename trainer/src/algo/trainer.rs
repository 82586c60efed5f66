//! The state of a PPO/RPO run and its iteration, read top to bottom in
//! [`Trainer::iterate`] as cleanRL's `ppo_continuous_action.py` and
//! `rpo_continuous_action.py`: anneal the learning rate, collect a rollout of `num_steps`
//! steps in each of `num_envs` environments ([`super::rollout`]), bootstrap and compute GAE
//! ([`super::gae`]), then `update_epochs` epochs of shuffled minibatch updates with the
//! clipped surrogate, the clipped value loss and the global gradient-norm clip
//! (`update`).
//!
//! The whole run state lives in [`Trainer`] and serialises with serde, so that a run can be
//! checkpointed and continued bit for bit. Random numbers (action noise, minibatch
//! shuffles, RPO's perturbation, initialisation) come from one seeded [`Pcg64`]; the
//! environments have their own generators, seeded `seed + i` at the first reset. Exact
//! equality with torch's random streams is neither possible nor attempted.

use std::time::Instant;

use rand::SeedableRng;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use super::anysize::AnySizeNet;
use super::config::TrainConfig;
use super::error::TrainError;
use super::gae::{compute_gae, explained_variance, GaeInput};
use super::net::Net;
use super::nn::{Mlp, Workspace};
use super::optim::Adam;
use super::pool::Pool;
pub use super::rollout::FinishedEpisode;
use super::state::{Buffers, Minibatch, RunState};
use super::{rollout, update};
use crate::env::normalize::RunningMeanStd;
use crate::env::vecenv::{StepOutcome, VecEnv};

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

/// A PPO/RPO run: create it, call [`Trainer::iterate`] until [`Trainer::done`].
///
/// The whole state needed to continue the run bit for bit serialises with serde;
/// the rollout buffers are rebuilt on first use.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Trainer {
    pub(super) config: TrainConfig,
    pub(super) state: RunState,
    #[serde(skip)]
    pub(super) buf: Buffers,
    #[serde(skip)]
    threads: usize,
}

impl Trainer {
    /// A fresh run: networks initialised from the seed, environments reset with
    /// `seed + i`.
    pub fn new(config: TrainConfig) -> Result<Self, TrainError> {
        Self::with_hidden(config, crate::algo::nn::HIDDEN)
    }

    /// [`Trainer::new`] with MLP networks of `hidden` units per layer (one of
    /// [`crate::algo::nn::WIDTHS`]; [`Trainer::new`] is 64, cleanRL's). The width is not
    /// part of the configuration: it is the networks' own, kept in the checkpoint.
    pub fn with_hidden(config: TrainConfig, hidden: usize) -> Result<Self, TrainError> {
        if !crate::algo::nn::WIDTHS.contains(&hidden) {
            return Err(TrainError::Config {
                field: "hidden",
                why: format!("must be one of {:?}, got {hidden}", crate::algo::nn::WIDTHS),
            });
        }
        if hidden != crate::algo::nn::HIDDEN && config.anysize.is_some() {
            return Err(TrainError::Config {
                field: "hidden",
                why: "applies to the MLP only, not to --net anysize".into(),
            });
        }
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
        let mut envs = VecEnv::new(config.env, ppo.num_envs(), ppo.gamma, config.curriculum)?
            .with_shaping(config.shaping)?
            .with_shaping_metric(config.shaping_metric)?
            .with_step_cost(config.step_cost)?
            .with_action_range(config.action_range)
            .with_obs_norm(config.obs_norm);
        if let Some(spec) = config.anysize {
            envs = envs.with_anysize(spec)?;
        }
        let obs_len = envs.obs_len();
        let mut rng = Pcg64::seed_from_u64(ppo.seed);
        // cleanRL builds the critic before the actor.
        let (critic, actor) = match &config.anysize {
            None => (
                Net::Mlp(Mlp::orthogonal_with_hidden(
                    obs_len, hidden, 1, 1.0, &mut rng,
                )),
                Net::Mlp(Mlp::orthogonal_with_hidden(
                    obs_len, hidden, 1, 0.01, &mut rng,
                )),
            ),
            Some(spec) => (
                Net::AnySize(AnySizeNet::orthogonal(spec.max_swimmers, 1.0, &mut rng)),
                Net::AnySize(AnySizeNet::orthogonal(spec.max_swimmers, 0.01, &mut rng)),
            ),
        };
        let adam = Adam::new(critic.params().len() + actor.params().len() + 1, 1e-5);
        let mut next_obs = vec![0.0; obs_len * ppo.num_envs()];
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
            next_done: vec![0.0; ppo.num_envs()],
        };
        Ok(Trainer {
            config,
            state,
            buf: Buffers::default(),
            threads: 1,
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
        let obs_len = self.config.obs_len();
        if let Some(spec) = &self.config.anysize {
            if spec.validate().is_err() {
                return bad("the any-size environment options are out of range");
            }
        }
        let kinds_ok = match self.config.anysize {
            None => st.actor.as_mlp().is_some() && st.critic.as_mlp().is_some(),
            Some(_) => st.actor.as_anysize().is_some() && st.critic.as_anysize().is_some(),
        };
        if !kinds_ok {
            return bad("the networks are not of the configured kind");
        }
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
        if !st.envs.is_consistent(&self.config.env, ppo.num_envs()) {
            return bad("the environments or their wrappers do not match the configuration");
        }
        if st.next_obs.len() != obs_len * ppo.num_envs() || st.next_done.len() != ppo.num_envs() {
            return bad("the current observations do not match the configuration");
        }
        if !st.log_std.is_finite() {
            return bad("log_std is not finite");
        }
        Ok(())
    }

    /// Splits the update (and the rollout's batched value pass) over `threads` threads,
    /// 0 counting as 1; a new trainer uses 1. The number of threads is not part of the
    /// run: every output is computed by one thread as one thread computes it, so any
    /// number gives the same bits.
    pub fn set_threads(&mut self, threads: usize) {
        self.threads = threads.max(1);
        if self.buf.ready && self.buf.pool.threads() != self.threads {
            self.buf.pool = Pool::new(self.threads);
        }
    }

    /// Threads of the update (see [`Trainer::set_threads`]).
    pub fn threads(&self) -> usize {
        self.threads.max(1)
    }

    /// Floating-point operations of the networks per environment step, from the network
    /// sizes ([`Mlp::forward_flops`], [`Mlp::backward_flops`]): the rollout's actor and
    /// critic forward passes, the bootstrap value, and `update_epochs` forward and
    /// backward passes of both networks over every sample (no early stop).
    pub fn flops_per_env_step(&self) -> f64 {
        let ppo = self.config.algo.ppo();
        let obs = self.state.envs.obs_len();
        let width = |n: &Net| n.as_mlp().map_or(crate::algo::nn::HIDDEN, Mlp::hidden);
        let (a, ha) = (self.state.actor.output_len(), width(&self.state.actor));
        let (c, hc) = (self.state.critic.output_len(), width(&self.state.critic));
        let fwd = (Mlp::forward_flops(obs, ha, a) + Mlp::forward_flops(obs, hc, c)) as f64;
        let bwd = (Mlp::backward_flops(obs, ha, a) + Mlp::backward_flops(obs, hc, c)) as f64;
        let bootstrap = Mlp::forward_flops(obs, hc, c) as f64 / ppo.num_steps.max(1) as f64;
        fwd + bootstrap + ppo.update_epochs as f64 * (fwd + bwd)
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
    pub fn actor(&self) -> &Net {
        &self.state.actor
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
        let Some(actor) = self.state.actor.as_mlp() else {
            return Err(TrainError::Config {
                field: "net",
                why: "act_deterministic takes the MLP's observation; an any-size policy acts through controller::AnySizeRef".into(),
            });
        };
        let mut ws = Workspace::new(1, 1);
        let mut out = [0.0f32];
        actor.forward_one(&x, &mut ws, &mut out);
        Ok(out[0].clamp(-core::f32::consts::PI, core::f32::consts::PI))
    }

    /// Starts the run from a fitted actor ([`super::distill`]): `actor` replaces the
    /// initial actor, `log_std` the initial log standard deviation, and `obs` the
    /// observation statistics of every environment (the statistics the actor was fitted
    /// with; they keep updating as the run goes on). The environments are reset again
    /// with the run's seed, so the first observations are normalised with `obs` (and
    /// merged into it, as every reset's are). Only before the first iteration.
    pub fn warm_start(
        &mut self,
        actor: Mlp,
        obs: &RunningMeanStd,
        log_std: f32,
    ) -> Result<(), TrainError> {
        let bad = |field: &'static str, why: String| Err(TrainError::Config { field, why });
        if self.state.iteration != 0 {
            return bad(
                "warm_start",
                format!("the run is at iteration {}", self.state.iteration),
            );
        }
        if self.state.actor.as_mlp().is_none() {
            return bad(
                "warm_start",
                "the run's actor is not an MLP (an any-size run starts from its own)".into(),
            );
        }
        let n = self.state.envs.obs_len();
        if !actor.is_consistent() || actor.input_len() != n || actor.output_len() != 1 {
            return bad(
                "warm_start",
                format!(
                    "the actor takes {} inputs to {} outputs; the run needs {n} to 1",
                    actor.input_len(),
                    actor.output_len()
                ),
            );
        }
        let width = self.state.actor.as_mlp().map_or(0, Mlp::hidden);
        if actor.hidden() != width {
            return bad(
                "warm_start",
                format!(
                    "the actor has {} hidden units per layer; the run's networks have {width}",
                    actor.hidden()
                ),
            );
        }
        if obs.len() != n || !obs.mean.iter().chain(&obs.var).all(|v| v.is_finite()) {
            return bad(
                "warm_start",
                "the observation statistics do not fit the run".into(),
            );
        }
        if !log_std.is_finite() {
            return bad(
                "warm_start",
                format!("log_std must be finite, got {log_std}"),
            );
        }
        self.state.actor = super::net::Net::Mlp(actor);
        self.state.log_std = log_std;
        self.state.envs.set_obs_rms(obs);
        let seed = self.config.algo.ppo().seed;
        self.state.envs.reset(seed, &mut self.state.next_obs)?;
        Ok(())
    }

    pub(super) fn ensure_buffers(&mut self) {
        if self.buf.ready {
            return;
        }
        let ppo = self.config.algo.ppo();
        let n = self.state.envs.obs_len();
        let batch = ppo.batch_size();
        let mb = ppo.minibatch_size().max(1);
        let ne = ppo.num_envs();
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
            actor_ws: self.state.actor.workspace(mb),
            critic_ws: self.state.critic.workspace(mb),
            step_actor_ws: self.state.actor.workspace(ne),
            step_critic_ws: self.state.critic.workspace(ne),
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
            values_ws: self.state.critic.workspace(batch),
            pool: Pool::new(self.threads()),
        };
    }

    /// One iteration: a rollout of `num_steps x num_envs` steps and one update.
    ///
    /// On error (non-finite numbers, a simulator error) the trainer is left exactly as
    /// before the call, so the caller can keep its last good checkpoint.
    pub fn iterate(&mut self) -> Result<IterationStats, TrainError> {
        self.iterate_with(false)
    }

    /// One iteration in which only the critic learns: the rollout and the update as
    /// [`Trainer::iterate`], with the actor's and log-std's gradients zeroed. For a run
    /// started from a fitted actor ([`Trainer::warm_start`]): its critic learns the
    /// actor's values before the actor follows its advantages. The actor and log-std do
    /// not move as long as their Adam moments are zero (from the run's start).
    pub fn iterate_critic_only(&mut self) -> Result<IterationStats, TrainError> {
        self.iterate_with(true)
    }

    fn iterate_with(&mut self, freeze_actor: bool) -> Result<IterationStats, TrainError> {
        if self.done() {
            return Err(TrainError::Finished(self.num_iterations()));
        }
        self.ensure_buffers();
        let backup = self.state.clone();
        match self.iterate_inner(freeze_actor) {
            Ok(stats) => Ok(stats),
            Err(e) => {
                self.state = backup;
                Err(e)
            }
        }
    }

    /// One iteration, top to bottom as cleanRL's loop body: anneal the rate, collect a
    /// rollout, bootstrap and compute GAE, run the epochs of minibatch updates, log.
    fn iterate_inner(&mut self, freeze_actor: bool) -> Result<IterationStats, TrainError> {
        let t0 = Instant::now();
        let ppo = self.config.algo.ppo().clone();
        let rpo_alpha = self.config.algo.rpo_alpha();
        let iteration = self.state.iteration + 1;
        let num_iterations = ppo.num_iterations();

        // Annealing the rate: lr * (1 - (k - 1) / K).
        let learning_rate = if ppo.anneal_lr {
            let frac = 1.0 - (iteration as f64 - 1.0) / num_iterations as f64;
            frac * ppo.learning_rate
        } else {
            ppo.learning_rate
        };

        let episodes = rollout::collect(&mut self.state, &mut self.buf, &ppo, iteration)?;
        let t1 = Instant::now();

        // Bootstrap value if not done, then GAE.
        let next_value = {
            let st = &self.state;
            let ne = ppo.num_envs();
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

        let last = update::update(
            &mut self.state,
            &mut self.buf,
            &ppo,
            rpo_alpha,
            learning_rate,
            iteration,
            freeze_actor,
        )?;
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
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::algo::config::Algo;
    use crate::algo::error::TrainError;
    use sim::Preset;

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
        bad.state.actor = Net::Mlp(Mlp::zeros(bad.state.actor.input_len() + 1, 1));
        assert!(bad.check_consistency().is_err());
        let mut bad = t;
        bad.config.algo.ppo_mut().num_envs = Some(2);
        assert!(bad.check_consistency().is_err());
    }

    pub(in crate::algo) fn small_config(
        seed: u64,
        num_steps: usize,
        iterations: u64,
    ) -> TrainConfig {
        let mut cfg = TrainConfig::preset(Preset::Env0, 4, Algo::Ppo);
        let ppo = cfg.algo.ppo_mut();
        ppo.num_steps = num_steps;
        ppo.num_minibatches = 4;
        ppo.update_epochs = 2;
        ppo.total_timesteps = num_steps as u64 * iterations;
        ppo.seed = seed;
        cfg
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

    /// CRC-32 of the whole serialised run state after a short run of `cfg`.
    fn state_digest(cfg: TrainConfig, threads: usize) -> (u32, usize) {
        let mut t = Trainer::new(cfg).unwrap();
        t.set_threads(threads);
        while !t.done() {
            t.iterate().unwrap();
        }
        let bytes = postcard::to_allocvec(&t.state).unwrap();
        (crc32fast::hash(&bytes), bytes.len())
    }

    /// Short runs whose minibatches have the default size (64), an odd size, and several
    /// environments, with PPO and RPO.
    fn digest_configs() -> Vec<TrainConfig> {
        let mut a = TrainConfig::preset(Preset::Env0, 16, Algo::Ppo);
        let ppo = a.algo.ppo_mut();
        ppo.num_steps = 512;
        ppo.num_minibatches = 8;
        ppo.update_epochs = 3;
        ppo.total_timesteps = 3 * 512;
        let mut b = TrainConfig::preset(Preset::Env2Omc, 9, Algo::Rpo);
        let ppo = b.algo.ppo_mut();
        ppo.num_envs = Some(3);
        ppo.num_steps = 128;
        ppo.num_minibatches = 7;
        ppo.update_epochs = 2;
        ppo.total_timesteps = 2 * 384;
        vec![a, b]
    }

    /// The whole state after these runs, as the single-threaded trainer computed it before
    /// the update was split over threads (commit 34ae2ac): any thread count must keep it.
    /// Re-recorded once when the serialised environment configuration gained the
    /// target-sampling and action-range fields (2 and 4 bytes longer); the numbers are
    /// those of 34ae2ac (its binary and this one write byte-identical policy.rs,
    /// episodes.csv and metrics.csv for three short runs on 1 and 2 threads). Re-recorded
    /// again when the state gained the network's kind (`Net`, one byte each for actor and
    /// critic) and the any-size option of the environments (one byte): 3 bytes longer,
    /// the same training (a 2-environment env-2-omc RPO run writes byte-identical
    /// policy.rs and episodes.csv with the binary of 1dd88d4, before the merges). And
    /// when the configuration gained the shaping's metric (`--shaping-metric`, one byte):
    /// the binary of f438c91 and this one write byte-identical policy.rs, episodes.csv and
    /// metrics.csv (but its speed column) for a 2-environment env-2-omc RPO run and an
    /// ego-path env-4-fork one. And when the environments gained `obs_norm`
    /// (`--obs-norm`, one byte): the binary of 2272db5 and this one write byte-identical
    /// policy.rs, episodes.csv and metrics.csv (but its speed column) for the same two
    /// kinds of run.
    const GOLDEN_DIGESTS: [(u32, usize); 2] = [(255_063_803, 182_959), (331_609_601, 153_851)];

    #[test]
    fn runs_keep_their_bits_on_any_number_of_threads() {
        for (cfg, golden) in digest_configs().into_iter().zip(GOLDEN_DIGESTS) {
            let one = state_digest(cfg.clone(), 1);
            assert_eq!(one, golden, "one thread changed the bits of a run");
            for threads in [2, 3] {
                assert_eq!(
                    state_digest(cfg.clone(), threads),
                    one,
                    "{threads} threads differ from one"
                );
            }
        }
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
    fn a_warm_started_run_keeps_its_actor_through_critic_only_iterations() {
        let mut t = Trainer::new(small_config(2, 64, 4)).unwrap();
        let donor = Trainer::new(small_config(7, 64, 4)).unwrap();
        let actor = donor.actor().as_mlp().unwrap().clone();
        let mut rms = RunningMeanStd::new(t.config().env.obs_len());
        rms.mean[0] = 3.0;
        rms.count = 50.0;
        t.warm_start(actor.clone(), &rms, -1.0).unwrap();
        assert_eq!(t.actor().as_mlp(), Some(&actor));
        // The statistics, with the reset's first observation merged.
        let merged = t.obs_normalizer();
        assert_eq!(merged.count, 51.0);
        // One observation (a swimmer's x, a few um from the origin) moves the mean by 1/51 of it.
        assert!((merged.mean[0] - 3.0).abs() < 0.5, "{}", merged.mean[0]);
        let critic = t.state.critic.clone();
        for _ in 0..2 {
            t.iterate_critic_only().unwrap();
        }
        assert_eq!(
            t.actor().as_mlp(),
            Some(&actor),
            "the actor moved while frozen"
        );
        assert_eq!(t.state.log_std.to_bits(), (-1.0f32).to_bits());
        assert_ne!(t.state.critic, critic, "the critic did not learn");
        t.iterate().unwrap();
        assert_ne!(t.actor().as_mlp(), Some(&actor));
        // Only before the first iteration, and only an actor and statistics that fit.
        assert!(t.warm_start(actor.clone(), &rms, 0.0).is_err());
        let mut fresh = Trainer::new(small_config(2, 64, 4)).unwrap();
        assert!(fresh
            .warm_start(Mlp::zeros(actor.input_len() + 1, 1), &rms, 0.0)
            .is_err());
        assert!(fresh
            .warm_start(actor.clone(), &RunningMeanStd::new(3), 0.0)
            .is_err());
        assert!(fresh.warm_start(actor, &rms, f32::NAN).is_err());
    }

    /// A run of another width trains (its update covers the wider networks), starts from
    /// a warm actor of its own width only, and a width the kernels lack is refused.
    #[test]
    fn a_wider_run_trains_and_keeps_its_width() {
        let mut t = Trainer::with_hidden(small_config(2, 64, 4), 96).unwrap();
        let width = |n: &Net| n.as_mlp().map(Mlp::hidden);
        assert_eq!(
            (width(t.actor()), width(&t.state.critic)),
            (Some(96), Some(96))
        );
        let narrow = Trainer::new(small_config(2, 64, 4)).unwrap();
        let same = Trainer::with_hidden(small_config(2, 64, 4), 64).unwrap();
        assert_eq!(
            serde_json::to_string(&same).unwrap(),
            serde_json::to_string(&narrow).unwrap()
        );
        let rms = t.obs_normalizer().clone();
        let err = t
            .warm_start(narrow.actor().as_mlp().unwrap().clone(), &rms, -1.0)
            .unwrap_err();
        assert!(err.to_string().contains("96"), "{err}");
        let before = t.actor().as_mlp().unwrap().clone();
        t.iterate().unwrap();
        let after = t.actor().as_mlp().unwrap();
        assert!(after.is_consistent() && after.hidden() == 96 && *after != before);
        let err = Trainer::with_hidden(small_config(2, 64, 4), 100).unwrap_err();
        assert!(err.to_string().contains("100"), "{err}");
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
}

/// The losses and hand-derived gradients of the update against finite differences.
#[cfg(test)]
mod update_tests {
    use super::tests::small_config;
    use super::*;
    use crate::algo::config::{Algo, AlgoConfig, PpoConfig, RpoConfig};
    use crate::algo::nn::standard_normal;
    use crate::algo::rollout::LN_SQRT_2PI;
    use crate::algo::update::{gather_minibatch, loss_and_gradients, losses};
    use rand::Rng;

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
        crate::algo::rollout::collect(&mut t.state, &mut t.buf, &ppo, 1).unwrap();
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
            let b1 = crate::algo::nn::HIDDEN * t.state.envs.obs_len();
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
}
