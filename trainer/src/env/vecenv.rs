//! `num_envs` swarm environments stepped in lockstep, as cleanRL builds them: gymnasium's
//! `SyncVectorEnv` (same-step autoreset) over environments each wrapped in
//! `RecordEpisodeStatistics`, `ClipAction`, `NormalizeObservation` (+ clip to [-10, 10]) and
//! `NormalizeReward` (+ clip to [-10, 10]).
//!
//! cleanRL applies the wrappers inside each environment's constructor, so every
//! environment keeps its own observation and reward statistics; this module does the same.
//! The order of one step of environment `i` follows the wrapper stack:
//!
//! 1. the action is clipped to `[-pi, pi]` (or wrapped into `(-pi, pi]`, [`ActionRange`]),
//!    turned into a field angle
//!    ([`sim::obs::field_angle`]: itself, except for the `ego` encoding) and the swarm steps;
//! 2. the raw reward (swimmers absorbed) is added to the episode's return and length;
//! 3. the new observation updates the running statistics, then is normalised and clipped;
//! 4. the discounted return updates the reward statistics, the reward is scaled and clipped;
//! 5. if the episode terminated or was truncated, it is recorded, the curriculum (if any)
//!    sets the target half-width from the episodes finished so far across all
//!    environments, the environment resets, and the reset observation (which also updates
//!    the statistics) replaces the final one.

use core::f32::consts::PI;

use serde::{Deserialize, Serialize};
use sim::{Curriculum, EnvConfig, SimError, SwarmEnv, TargetRule};

use crate::algo::config::ActionRange;
use crate::env::anysize::{write_padded, AnySizeEnv, Tracking, ViewBuf};
use crate::env::normalize::{RewardScaler, RunningMeanStd};

/// One finished episode, as gymnasium's `RecordEpisodeStatistics` reports it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Undiscounted return: swimmers absorbed in the episode.
    pub ret: f32,
    /// Steps in the episode.
    pub length: u32,
    /// Which parallel environment ran it.
    pub env: usize,
    /// Episodes finished before this one across all environments (0 for the first).
    pub index: u64,
}

/// Outcome of one vector step for environment `i` (all slices `num_envs` long).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    /// Scaled, clipped reward.
    pub reward: f32,
    /// Terminated or truncated (the episode ended and the environment was reset).
    pub done: bool,
}

/// The parallel environments and their wrappers' state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VecEnv {
    envs: Vec<SwarmEnv>,
    obs_rms: Vec<RunningMeanStd>,
    reward_scalers: Vec<RewardScaler>,
    episode_return: Vec<f32>,
    episode_length: Vec<u32>,
    curriculum: Option<Curriculum>,
    episodes_finished: u64,
    obs_len: usize,
    /// Coefficient of the distance-based shaping term (0: none).
    shaping: f32,
    /// Cost subtracted from the learner's reward every step (0: none).
    step_cost: f32,
    /// What of each action reaches the swarm.
    action_range: ActionRange,
    /// Shaping potential of each environment's current state.
    potential: Vec<f32>,
    /// An any-size run's swarm sizes and tracking ([`VecEnv::with_anysize`]): one
    /// [`Tracking`] per environment. `None`: every episode has the configured swarm, fully
    /// tracked, and observations are normalised as cleanRL does.
    anysize: Option<(AnySizeEnv, Vec<Tracking>)>,
    #[serde(skip)]
    raw: Vec<f32>,
    #[serde(skip)]
    view_buf: Box<ViewBuf>,
}

/// The shaping potential of a state: minus the mean distance (um) of the swimmers
/// to the target disc, absorbed swimmers counting 0. It rises as the swarm closes
/// in and is continuous when a swimmer is absorbed.
pub fn potential(state: &sim::State) -> f32 {
    let t = state.target;
    let mut sum = 0.0f32;
    for ((&x, &y), &absorbed) in state.x().iter().zip(state.y()).zip(state.absorbed()) {
        if !absorbed {
            let d = libm::hypotf(x - t.x, y - t.y) - t.r;
            sum += if d > 0.0 { d } else { 0.0 };
        }
    }
    -sum / state.len().max(1) as f32
}

impl VecEnv {
    /// `num_envs` environments of `config` with discount `gamma` for the reward scale and
    /// an optional target curriculum (which needs a random target rule).
    pub fn new(
        config: EnvConfig,
        num_envs: usize,
        gamma: f64,
        curriculum: Option<Curriculum>,
    ) -> Result<Self, SimError> {
        if let Some(c) = &curriculum {
            c.validate()?;
            if let TargetRule::Fixed(_) = config.target {
                return Err(SimError::BadParameter {
                    name: "curriculum",
                    value: c.d_s,
                    why: "a target curriculum needs a random target rule",
                });
            }
        }
        let env = SwarmEnv::new(config)?;
        let obs_len = config.obs_len();
        Ok(VecEnv {
            envs: vec![env; num_envs],
            obs_rms: vec![RunningMeanStd::new(obs_len); num_envs],
            reward_scalers: vec![RewardScaler::new(gamma); num_envs],
            episode_return: vec![0.0; num_envs],
            episode_length: vec![0; num_envs],
            curriculum,
            episodes_finished: 0,
            obs_len,
            shaping: 0.0,
            step_cost: 0.0,
            action_range: ActionRange::Clip,
            potential: vec![0.0; num_envs],
            anysize: None,
            raw: vec![0.0; obs_len],
            view_buf: Box::default(),
        })
    }

    /// Makes these the environments of an any-size run ([`crate::env::anysize`]): each
    /// episode draws its swarm size from `spec`'s range, swimmers drop out of tracking
    /// and come back at `spec`'s rates, and the observation is the padded one of
    /// [`write_padded`] (`spec.obs_len()` values), not normalised (the features are
    /// scaled by the controller's encoder). The configuration's encoding must be `ego`
    /// and its swarm size `spec.max_swimmers`.
    pub fn with_anysize(mut self, spec: AnySizeEnv) -> Result<Self, SimError> {
        let config = self.envs.first().map(|e| *e.config());
        let fits = config.is_some_and(|c| {
            c.encoding == sim::obs::Encoding::Ego && c.swimmers == spec.max_swimmers
        });
        if !fits || spec.validate().is_err() {
            return Err(SimError::BadParameter {
                name: "anysize",
                value: spec.max_swimmers as f32,
                why: "an any-size run needs the ego encoding, a valid range and dropout rates, and max_swimmers swimmers",
            });
        }
        let n = self.envs.len();
        self.obs_len = spec.obs_len();
        self.anysize = Some((spec, vec![Tracking::new(0); n]));
        Ok(self)
    }

    /// Adds distance progress to the reward the learner sees (not to the recorded
    /// episodic return): `c * (Phi(s') - Phi(s))` with [`potential`] `Phi`, so an
    /// episode's shaping sums to `c * (Phi(end) - Phi(start))`. This is the
    /// distance-based reward the paper proposes as future work; `c = 0` is the
    /// paper's reward. Why not the discounted form `gamma Phi(s') - Phi(s)` with
    /// `Phi(end) = 0`: it pays `c * d` in the step the swarm runs out of range and
    /// `c (1 - gamma) d` per step for staying far, and in practice taught the
    /// swarm to flee (env-0, 9 swimmers, PPO seed 1: return 0).
    pub fn with_shaping(mut self, c: f32) -> Result<Self, SimError> {
        if !(c.is_finite() && c >= 0.0) {
            return Err(SimError::BadParameter {
                name: "shaping",
                value: c,
                why: "must be finite and non-negative",
            });
        }
        self.shaping = c;
        Ok(self)
    }

    /// Subtracts `c` from the reward the learner sees at every step (not from the
    /// recorded episodic return), so that an episode that delivers the same swimmers
    /// sooner earns more: the time-aware reward of issue 13. `c = 0` is the paper's
    /// reward. The cost stops with the episode, whichever way it ends; running out of
    /// range forfeits the swimmers not yet in, so for `c` below one swimmer per
    /// remaining step fleeing does not pay.
    pub fn with_step_cost(mut self, c: f32) -> Result<Self, SimError> {
        if !(c.is_finite() && c >= 0.0) {
            return Err(SimError::BadParameter {
                name: "step_cost",
                value: c,
                why: "must be finite and non-negative",
            });
        }
        self.step_cost = c;
        Ok(self)
    }

    /// Sets what of each action reaches the swarm (clipped by default).
    pub fn with_action_range(mut self, range: ActionRange) -> Self {
        self.action_range = range;
        self
    }

    /// True when every per-environment vector has one entry per environment,
    /// every statistic the observation's length, and the environments agree with
    /// `config` (a decoded checkpoint may claim anything).
    pub fn is_consistent(&self, config: &EnvConfig, num_envs: usize) -> bool {
        let n = num_envs;
        let obs_len = match &self.anysize {
            Some((spec, tracking)) => {
                if tracking.len() != n || spec.validate().is_err() {
                    return false;
                }
                spec.obs_len()
            }
            None => config.obs_len(),
        };
        let swimmers_ok = |e: &SwarmEnv| match &self.anysize {
            Some((spec, _)) => (spec.min_swimmers..=spec.max_swimmers).contains(&e.state().len()),
            None => e.state().len() == config.swimmers,
        };
        let rms_len = config.obs_len();
        self.envs.len() == n
            && self.obs_rms.len() == n
            && self.reward_scalers.len() == n
            && self.episode_return.len() == n
            && self.episode_length.len() == n
            && self.potential.len() == n
            && self.obs_len == obs_len
            && self.obs_rms.iter().all(|r| r.len() == rms_len)
            && self.reward_scalers.iter().all(|r| r.return_rms.len() == 1)
            && self.envs.iter().all(|e| {
                let c = e.config();
                c.encoding == config.encoding
                    && (self.anysize.is_some() || c.swimmers == config.swimmers)
                    && swimmers_ok(e)
            })
    }

    /// Length of one observation.
    pub fn obs_len(&self) -> usize {
        self.obs_len
    }

    /// Episodes finished so far across all environments (the curriculum's `e`).
    pub fn episodes_finished(&self) -> u64 {
        self.episodes_finished
    }

    /// The observation statistics of all environments merged into one (what a deployed
    /// policy freezes).
    pub fn merged_obs_rms(&self) -> RunningMeanStd {
        let mut it = self.obs_rms.iter();
        let first = it
            .next()
            .cloned()
            .unwrap_or_else(|| RunningMeanStd::new(self.obs_len));
        it.fold(first, |acc, r| acc.merged(r))
    }

    /// First reset, as `envs.reset(seed=seed)`: environment `i` is seeded with `seed + i`.
    /// Writes the normalised observations (`obs_len x num_envs`, column per environment).
    pub fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), SimError> {
        for i in 0..self.envs.len() {
            self.reset_one(i, Some(seed.wrapping_add(i as u64)), obs)?;
        }
        Ok(())
    }

    fn reset_one(&mut self, i: usize, seed: Option<u64>, obs: &mut [f32]) -> Result<(), SimError> {
        if let Some(c) = &self.curriculum {
            self.envs[i].set_target_half_width(c.half_width(self.episodes_finished))?;
        }
        if let Some((spec, tracking)) = &mut self.anysize {
            let t = &mut tracking[i];
            if let Some(s) = seed {
                *t = Tracking::new(s);
            }
            let n = spec.draw_swimmers(t.rng());
            self.envs[i].set_swimmers(n)?;
            t.start(n);
        }
        self.envs[i].reset(seed)?;
        if self.shaping > 0.0 {
            self.potential[i] = potential(self.envs[i].state());
        }
        self.episode_return[i] = 0.0;
        self.episode_length[i] = 0;
        self.observe_normalized(i, obs)
    }

    fn observe_normalized(&mut self, i: usize, obs: &mut [f32]) -> Result<(), SimError> {
        let n = self.obs_len;
        if let Some((_, tracking)) = &self.anysize {
            let view = tracking[i].view(&self.envs[i].camera_view(), &mut self.view_buf);
            return write_padded(&view, &mut obs[i * n..(i + 1) * n]);
        }
        self.raw.resize(n, 0.0);
        self.envs[i].observe(&mut self.raw)?;
        self.obs_rms[i].update_one(&self.raw);
        self.obs_rms[i].normalize(&self.raw, &mut obs[i * n..(i + 1) * n]);
        Ok(())
    }

    /// Steps every environment with its (unclipped) action. Writes the next normalised
    /// observations into `obs` and each environment's scaled reward and done flag into
    /// `out`; calls `on_episode` for every episode that ended, in environment order.
    pub fn step(
        &mut self,
        actions: &[f32],
        obs: &mut [f32],
        out: &mut [StepOutcome],
        mut on_episode: impl FnMut(EpisodeRecord),
    ) -> Result<(), SimError> {
        for i in 0..self.envs.len() {
            let a = match self.action_range {
                ActionRange::Clip => actions[i].clamp(-PI, PI),
                ActionRange::Wrap => sim::angle::wrap(actions[i]),
            };
            let env = &self.envs[i];
            let theta_m = match &self.anysize {
                // The frame of what the controller saw: the tracked swimmers.
                Some((_, tracking)) => {
                    let view = tracking[i].view(&env.camera_view(), &mut self.view_buf);
                    sim::obs::field_angle(env.config().encoding, &view, a)
                }
                None => sim::obs::field_angle(env.config().encoding, &env.camera_view(), a),
            };
            let r = self.envs[i].step_state(theta_m)?;
            if let Some((spec, tracking)) = &mut self.anysize {
                tracking[i].step(spec);
            }
            let mut learner_reward = r.reward as f64;
            if self.shaping > 0.0 {
                let next = potential(self.envs[i].state());
                learner_reward += (self.shaping * (next - self.potential[i])) as f64;
                self.potential[i] = next;
            }
            if self.step_cost > 0.0 {
                learner_reward -= self.step_cost as f64;
            }
            self.episode_return[i] += r.reward as f32;
            self.episode_length[i] += 1;
            self.observe_normalized(i, obs)?;
            let reward = self.reward_scalers[i].scale(learner_reward, r.terminated);
            let done = r.terminated || r.truncated;
            out[i] = StepOutcome { reward, done };
            if done {
                on_episode(EpisodeRecord {
                    ret: self.episode_return[i],
                    length: self.episode_length[i],
                    env: i,
                    index: self.episodes_finished,
                });
                self.episodes_finished += 1;
                self.reset_one(i, None, obs)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::Preset;

    #[test]
    fn first_reset_seeds_env_i_with_seed_plus_i() {
        let cfg = EnvConfig::preset(Preset::Env0, 4);
        let mut v = VecEnv::new(cfg, 3, 0.99, None).unwrap();
        let mut obs = vec![0.0; 3 * v.obs_len()];
        v.reset(10, &mut obs).unwrap();
        for i in 0..3 {
            let mut e = SwarmEnv::new(cfg).unwrap();
            e.reset(Some(10 + i as u64)).unwrap();
            assert_eq!(e.state(), v.envs[i].state());
        }
        // One observation merged per environment so far.
        assert!((v.obs_rms[1].count - 1.0001).abs() < 1e-12);
    }

    #[test]
    fn episodes_end_reset_and_are_recorded() {
        let cfg = EnvConfig::preset(Preset::Env0, 4);
        let mut v = VecEnv::new(cfg, 2, 0.99, None).unwrap();
        let n = v.obs_len();
        let mut obs = vec![0.0; 2 * n];
        v.reset(1, &mut obs).unwrap();
        let mut out = [StepOutcome {
            reward: 0.0,
            done: false,
        }; 2];
        let mut episodes = Vec::new();
        let mut steps = 0u32;
        // A constant action far from the target: the swarm drifts until 200 um or 500 steps.
        while episodes.len() < 2 {
            v.step(&[-10.0, -10.0], &mut obs, &mut out, |e| episodes.push(e))
                .unwrap();
            steps += 1;
            assert!(obs.iter().all(|x| x.is_finite() && x.abs() <= 10.0));
            assert!(steps <= 500);
        }
        assert_eq!(episodes[0].length, steps);
        assert_eq!(episodes[0].index, 0);
        assert_eq!(episodes[1].index, 1);
        assert_eq!(v.episodes_finished(), 2);
        // Both envs were reset: the next step is the first of a new episode.
        assert_eq!(v.envs[0].state().steps, 0);
        // The statistics saw the reset observation and the final one of each step:
        // 1 (reset) + steps + 1 (reset after the end).
        assert!((v.obs_rms[0].count - (steps as f64 + 2.0 + 1e-4)).abs() < 1e-9);
    }

    #[test]
    fn curriculum_sets_half_width_from_finished_episodes() {
        let cfg = EnvConfig::preset(Preset::Env2Omc, 4);
        let c = Curriculum {
            d_s: 20.0,
            d_f: 100.0,
            t_d: 1.0,
        };
        let mut v = VecEnv::new(cfg, 1, 0.99, Some(c)).unwrap();
        let mut obs = vec![0.0; v.obs_len()];
        v.reset(3, &mut obs).unwrap();
        let hw = |v: &VecEnv| match v.envs[0].config().target {
            TargetRule::Random { half_width, .. } => half_width,
            TargetRule::Fixed(_) => unreachable!(),
        };
        assert_eq!(hw(&v), 20.0);
        let mut out = [StepOutcome {
            reward: 0.0,
            done: false,
        }];
        while v.episodes_finished() < 1 {
            v.step(&[0.5], &mut obs, &mut out, |_| {}).unwrap();
        }
        assert_eq!(hw(&v), c.half_width(1));
        assert!(VecEnv::new(EnvConfig::preset(Preset::Env0, 4), 1, 0.99, Some(c)).is_err());
    }

    #[test]
    fn step_cost_lowers_the_learners_reward_only() {
        let cfg = EnvConfig::preset(Preset::Env0, 4);
        let run = |c: f32| {
            let mut v = VecEnv::new(cfg, 1, 0.99, None)
                .unwrap()
                .with_step_cost(c)
                .unwrap();
            let mut obs = vec![0.0; v.obs_len()];
            v.reset(1, &mut obs).unwrap();
            let mut out = [StepOutcome {
                reward: 0.0,
                done: false,
            }];
            // Away from the target: no swimmer is absorbed in these steps.
            v.step(&[-2.0], &mut obs, &mut out, |_| {}).unwrap();
            (out[0].reward, v.episode_return[0])
        };
        assert_eq!(run(0.0), (0.0, 0.0));
        let (reward, ret) = run(0.05);
        assert!(reward < 0.0, "{reward}");
        assert_eq!(ret, 0.0);
        assert!(VecEnv::new(cfg, 1, 0.99, None)
            .unwrap()
            .with_step_cost(-1.0)
            .is_err());
    }

    #[test]
    fn action_range_clips_or_wraps_what_reaches_the_swarm() {
        let cfg = EnvConfig::preset(Preset::Env0, 4);
        // The swarm after one step of `action` through the wrapper, and after one step
        // of the field angle `theta_m` straight into the simulator.
        let wrapped = |range: ActionRange, action: f32| {
            let mut v = VecEnv::new(cfg, 1, 0.99, None)
                .unwrap()
                .with_action_range(range);
            let mut obs = vec![0.0; v.obs_len()];
            v.reset(3, &mut obs).unwrap();
            let mut out = [StepOutcome {
                reward: 0.0,
                done: false,
            }];
            v.step(&[action], &mut obs, &mut out, |_| {}).unwrap();
            v.envs[0].state().clone()
        };
        let direct = |theta_m: f32| {
            let mut e = SwarmEnv::new(cfg).unwrap();
            e.reset(Some(3)).unwrap();
            e.step(theta_m).unwrap();
            e.state().clone()
        };
        // Inside the Box both readings pass the action as it is.
        assert_eq!(wrapped(ActionRange::Clip, 1.25), direct(1.25));
        assert_eq!(wrapped(ActionRange::Wrap, 1.25), direct(1.25));
        // 4 rad: clipped it is pi (the field along -x); wrapped it is 4 - 2 pi.
        assert_eq!(wrapped(ActionRange::Clip, 4.0), direct(PI));
        let w = 4.0 - 2.0 * PI;
        assert!((sim::angle::wrap(4.0) - w).abs() < 1e-6);
        assert_eq!(
            wrapped(ActionRange::Wrap, 4.0),
            direct(sim::angle::wrap(4.0))
        );
        assert_ne!(wrapped(ActionRange::Wrap, 4.0), direct(PI));
        assert_eq!(wrapped(ActionRange::Clip, -7.0), direct(-PI));
        assert_eq!(ActionRange::default(), ActionRange::Clip);
    }
}
