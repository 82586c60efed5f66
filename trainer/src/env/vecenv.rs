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

use crate::algo::config::{ActionRange, ObsNorm, ShapingMetric};
use crate::algo::pool::{part, Pool, SharedSlice};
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
    /// What the shaping's distance measures.
    shaping_metric: ShapingMetric,
    /// Cost subtracted from the learner's reward every step (0: none).
    step_cost: f32,
    /// What of each action reaches the swarm.
    action_range: ActionRange,
    /// Whether the observations update `obs_rms`.
    obs_norm: ObsNorm,
    /// Shaping potential of each environment's current state.
    potential: Vec<f32>,
    /// An any-size run's swarm sizes and tracking ([`VecEnv::with_anysize`]): one
    /// [`Tracking`] per environment. `None`: every episode has the configured swarm, fully
    /// tracked, and observations are normalised as cleanRL does.
    anysize: Option<(AnySizeEnv, Vec<Tracking>)>,
    /// Each environment's raw observation (scratch; not used by an any-size run).
    #[serde(skip)]
    raw: Vec<f32>,
    /// Each environment's tracked view (scratch; an any-size run's).
    #[serde(skip)]
    view_bufs: Vec<ViewBuf>,
    /// Each environment's last step: terminated, or its error (scratch).
    #[serde(skip)]
    terminated: Vec<Result<bool, SimError>>,
}

/// The shaping potential of a state: minus the mean distance (um) of the swimmers
/// to the target disc, absorbed swimmers counting 0. It rises as the swarm closes
/// in and is continuous when a swimmer is absorbed.
pub fn potential(state: &sim::State) -> f32 {
    potential_along(state, None)
}

/// [`potential`] with each free swimmer's distance measured along the vessel of
/// `nav`'s map ([`sim::nav::Navigator::path_length`], minus the target's radius)
/// where the swimmer has a path, else straight; `None`: [`potential`], bit for bit.
/// The path is grid steps, so it changes a cell side (about 3 um on the built-in
/// maps) at a time.
pub fn potential_along(state: &sim::State, nav: Option<&sim::nav::Navigator>) -> f32 {
    let t = state.target;
    let along = nav.and_then(|n| n.path_lengths(&t));
    let mut sum = 0.0f32;
    for ((&x, &y), &absorbed) in state.x().iter().zip(state.y()).zip(state.absorbed()) {
        if !absorbed {
            let straight = || libm::hypotf(x - t.x, y - t.y);
            let d = along
                .as_ref()
                .and_then(|f| f(x, y))
                .unwrap_or_else(straight)
                - t.r;
            sum += if d > 0.0 { d } else { 0.0 };
        }
    }
    -sum / state.len().max(1) as f32
}

/// The navigator `env`'s shaping measures along under `metric` (`None`: straight).
fn shaping_nav(metric: ShapingMetric, env: &SwarmEnv) -> Option<&sim::nav::Navigator> {
    match metric {
        ShapingMetric::Path => env.navigator(),
        ShapingMetric::Straight => None,
    }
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
            shaping_metric: ShapingMetric::Straight,
            step_cost: 0.0,
            action_range: ActionRange::Clip,
            obs_norm: ObsNorm::Update,
            potential: vec![0.0; num_envs],
            anysize: None,
            raw: vec![0.0; num_envs * obs_len],
            view_bufs: Vec::new(),
            terminated: vec![Ok(false); num_envs],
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

    /// Measures the shaping's distance by `metric`: [`ShapingMetric::Path`] along the
    /// map's vessel ([`potential_along`]), which needs a map.
    pub fn with_shaping_metric(mut self, metric: ShapingMetric) -> Result<Self, SimError> {
        if metric == ShapingMetric::Path
            && self.envs.first().is_some_and(|e| e.navigator().is_none())
        {
            return Err(SimError::BadParameter {
                name: "shaping_metric",
                value: 0.0,
                why: "path needs a map (an env-4-* preset)",
            });
        }
        self.shaping_metric = metric;
        Ok(self)
    }

    /// The navigator environment `i`'s shaping measures along, if any.
    fn along(&self, i: usize) -> Option<&sim::nav::Navigator> {
        self.envs
            .get(i)
            .and_then(|e| shaping_nav(self.shaping_metric, e))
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

    /// Keeps the observation statistics as they are ([`ObsNorm::Frozen`]: those a
    /// distilled actor was fitted with, set by [`VecEnv::set_obs_rms`]) or lets every
    /// observation update them ([`ObsNorm::Update`], cleanRL's wrapper).
    pub fn with_obs_norm(mut self, norm: ObsNorm) -> Self {
        self.obs_norm = norm;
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

    /// Replaces every environment's observation statistics with `rms` (a policy
    /// fitted elsewhere, with these statistics, starts the run).
    pub fn set_obs_rms(&mut self, rms: &RunningMeanStd) {
        for r in &mut self.obs_rms {
            *r = rms.clone();
        }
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
            let nav = self.along(i);
            self.potential[i] = potential_along(self.envs[i].state(), nav);
        }
        self.episode_return[i] = 0.0;
        self.episode_length[i] = 0;
        self.observe_normalized(i, obs)
    }

    fn observe_normalized(&mut self, i: usize, obs: &mut [f32]) -> Result<(), SimError> {
        let n = self.obs_len;
        if let Some((_, tracking)) = &self.anysize {
            self.view_bufs
                .resize_with(self.envs.len(), ViewBuf::default);
            let view = tracking[i].view(&self.envs[i].camera_view(), &mut self.view_bufs[i]);
            return write_padded(&view, &mut obs[i * n..(i + 1) * n]);
        }
        self.raw.resize(self.envs.len() * n, 0.0);
        observe_into(
            &self.envs[i],
            &mut self.obs_rms[i],
            self.obs_norm,
            &mut self.raw[i * n..(i + 1) * n],
            &mut obs[i * n..(i + 1) * n],
        )
    }

    /// Steps every environment with its (unclipped) action. Writes the next normalised
    /// observations into `obs` and each environment's scaled reward and done flag into
    /// `out`; calls `on_episode` for every episode that ended, in environment order.
    pub fn step(
        &mut self,
        actions: &[f32],
        obs: &mut [f32],
        out: &mut [StepOutcome],
        on_episode: impl FnMut(EpisodeRecord),
    ) -> Result<(), SimError> {
        self.step_in(&mut Pool::default(), actions, obs, out, on_episode)
    }

    /// [`VecEnv::step`] with the environments stepped in parallel on `pool`'s threads.
    /// Each environment's step, observation, normalisation and reward scaling touch that
    /// environment's state only, so they run on any thread with the same bits; what the
    /// environments share (the count of finished episodes, which sets the curriculum's
    /// half-width at each reset) is then advanced in environment order, as one thread
    /// does it. The bits do not depend on the number of threads.
    pub fn step_in(
        &mut self,
        pool: &mut Pool,
        actions: &[f32],
        obs: &mut [f32],
        out: &mut [StepOutcome],
        mut on_episode: impl FnMut(EpisodeRecord),
    ) -> Result<(), SimError> {
        let ne = self.envs.len();
        let n = self.obs_len;
        // An any-size run observes through its tracking, without statistics: no raw
        // observations.
        let raw_len = if self.anysize.is_some() { 0 } else { n };
        self.raw.resize(ne * raw_len, 0.0);
        self.terminated.resize(ne, Ok(false));
        if self.anysize.is_some() {
            self.view_bufs.resize_with(ne, ViewBuf::default);
        }
        let settings = StepSettings {
            action_range: self.action_range,
            shaping: self.shaping,
            metric: self.shaping_metric,
            step_cost: self.step_cost,
            obs_norm: self.obs_norm,
        };
        {
            let (spec, tracking) = match &mut self.anysize {
                Some((spec, tracking)) => (Some(&*spec), Some(SharedSlice::new(tracking))),
                None => (None, None),
            };
            let view_bufs = SharedSlice::new(&mut self.view_bufs);
            let envs = SharedSlice::new(&mut self.envs);
            let rms = SharedSlice::new(&mut self.obs_rms);
            let scalers = SharedSlice::new(&mut self.reward_scalers);
            let returns = SharedSlice::new(&mut self.episode_return);
            let lengths = SharedSlice::new(&mut self.episode_length);
            let potentials = SharedSlice::new(&mut self.potential);
            let raw = SharedSlice::new(&mut self.raw);
            let obs = SharedSlice::new(&mut obs[..ne * n]);
            let out = SharedSlice::new(&mut out[..ne]);
            let terminated = SharedSlice::new(&mut self.terminated);
            let one = |i: usize| {
                // SAFETY: part `t` touches only the elements of its own environments
                // `part(ne, nt, t)`, disjoint from every other part's.
                let (one, env_obs, env_raw) = unsafe {
                    (
                        EnvMut {
                            env: &mut envs.range_mut(i..i + 1)[0],
                            rms: &mut rms.range_mut(i..i + 1)[0],
                            scaler: &mut scalers.range_mut(i..i + 1)[0],
                            ret: &mut returns.range_mut(i..i + 1)[0],
                            len: &mut lengths.range_mut(i..i + 1)[0],
                            potential: &mut potentials.range_mut(i..i + 1)[0],
                            tracking: match (spec, &tracking) {
                                (Some(spec), Some(t)) => Some((
                                    spec,
                                    &mut t.range_mut(i..i + 1)[0],
                                    &mut view_bufs.range_mut(i..i + 1)[0],
                                )),
                                _ => None,
                            },
                        },
                        obs.range_mut(i * n..(i + 1) * n),
                        raw.range_mut(i * raw_len..(i + 1) * raw_len),
                    )
                };
                let r = one.advance(settings, actions[i], env_raw, env_obs);
                // SAFETY: as above.
                unsafe {
                    if let Ok((o, _)) = &r {
                        out.range_mut(i..i + 1)[0] = *o;
                    }
                    terminated.range_mut(i..i + 1)[0] = r.map(|(_, t)| t);
                }
            };
            let nt = pool.threads();
            if nt == 1 || ne == 1 {
                (0..ne).for_each(&one);
            } else {
                pool.run(|t| part(ne, nt, t).for_each(&one));
            }
        }
        for i in 0..ne {
            self.terminated[i]?;
            if out[i].done {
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

/// The run's settings every environment's step applies.
#[derive(Clone, Copy)]
struct StepSettings {
    action_range: ActionRange,
    shaping: f32,
    metric: ShapingMetric,
    step_cost: f32,
    obs_norm: ObsNorm,
}

/// One environment's own state, borrowed for one step.
struct EnvMut<'a> {
    env: &'a mut SwarmEnv,
    rms: &'a mut RunningMeanStd,
    scaler: &'a mut RewardScaler,
    ret: &'a mut f32,
    len: &'a mut u32,
    potential: &'a mut f32,
    /// An any-size run's swarm sizes, this environment's tracking and its view's scratch.
    tracking: Option<(&'a AnySizeEnv, &'a mut Tracking, &'a mut ViewBuf)>,
}

impl EnvMut<'_> {
    /// One step of this environment with `action` under the run's `settings`: its
    /// normalised observation into `obs`, its outcome, and whether the episode
    /// terminated (rather than being truncated).
    fn advance(
        mut self,
        settings: StepSettings,
        action: f32,
        raw: &mut [f32],
        obs: &mut [f32],
    ) -> Result<(StepOutcome, bool), SimError> {
        let StepSettings {
            action_range,
            shaping,
            metric,
            step_cost,
            ..
        } = settings;
        let a = match action_range {
            ActionRange::Clip => action.clamp(-PI, PI),
            ActionRange::Wrap => sim::angle::wrap(action),
        };
        let encoding = self.env.config().encoding;
        let theta_m = match &mut self.tracking {
            // The frame of what the controller saw: the tracked swimmers.
            Some((_, tracking, buf)) => {
                let view = tracking.view(&self.env.camera_view(), buf);
                sim::obs::field_angle(encoding, &view, a)
            }
            None => self.env.field_angle(&self.env.camera_view(), a),
        };
        let r = self.env.step_state(theta_m)?;
        if let Some((spec, tracking, _)) = &mut self.tracking {
            tracking.step(spec);
        }
        let mut learner_reward = r.reward as f64;
        if shaping > 0.0 {
            let next = potential_along(self.env.state(), shaping_nav(metric, self.env));
            learner_reward += (shaping * (next - *self.potential)) as f64;
            *self.potential = next;
        }
        if step_cost > 0.0 {
            learner_reward -= step_cost as f64;
        }
        *self.ret += r.reward as f32;
        *self.len += 1;
        match self.tracking {
            Some((_, tracking, buf)) => {
                write_padded(&tracking.view(&self.env.camera_view(), buf), obs)?
            }
            None => observe_into(self.env, self.rms, settings.obs_norm, raw, obs)?,
        }
        let reward = self.scaler.scale(learner_reward, r.terminated);
        let done = r.terminated || r.truncated;
        Ok((StepOutcome { reward, done }, r.terminated))
    }
}

/// `env`'s observation into `raw`, merged into `rms` and normalised into `obs`.
fn observe_into(
    env: &SwarmEnv,
    rms: &mut RunningMeanStd,
    norm: ObsNorm,
    raw: &mut [f32],
    obs: &mut [f32],
) -> Result<(), SimError> {
    env.observe(raw)?;
    if norm == ObsNorm::Update {
        rms.update_one(raw);
    }
    rms.normalize(raw, obs);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_shaping_measures_along_the_vessel() {
        // The maze's start box lies one lane (150 um straight) below the target box,
        // four lanes (about 740 um) along the vessel: README "Maps and presets".
        let cfg = sim::EnvConfig::preset(sim::Preset::Env4Maze, 4);
        let mut env = SwarmEnv::new(cfg).unwrap();
        env.reset(Some(1)).unwrap();
        let s = env.state().clone();
        let nav = env.navigator().unwrap();
        let (straight, along) = (potential(&s), potential_along(&s, Some(nav)));
        assert!(straight > -200.0 && straight < -80.0, "{straight}");
        assert!(along < -550.0 && along > -900.0, "{along}");
        // No navigator: the straight potential, bit for bit.
        assert_eq!(potential_along(&s, None).to_bits(), straight.to_bits());
        // One swimmer along the first lane, away from the target's side (+x): the
        // straight distance grows, the path shrinks, so path shaping pays for the
        // move and straight shaping charges for it.
        let t = s.target;
        let at = |x: f32| sim::State::new(&[x], &[25.0], &[0.0], t).unwrap();
        let (near, far) = (at(30.0), at(120.0));
        assert!(potential(&far) < potential(&near));
        assert!(potential_along(&far, Some(nav)) > potential_along(&near, Some(nav)) + 60.0);
    }

    #[test]
    fn path_shaping_needs_a_map() {
        let open = sim::EnvConfig::preset(sim::Preset::Env2, 4);
        let v = VecEnv::new(open, 2, 0.99, None).unwrap();
        assert!(v.with_shaping_metric(ShapingMetric::Path).is_err());
        let maze = sim::EnvConfig::preset(sim::Preset::Env4Maze, 4);
        let v = VecEnv::new(maze, 2, 0.99, None).unwrap();
        assert!(v.with_shaping_metric(ShapingMetric::Path).is_ok());
    }
    use sim::Preset;

    /// An environment read back from a checkpoint mid-episode (postcard, as
    /// `train --resume` reads it) has its map's navigator again, with the
    /// episode's target, and goes on exactly as the one that was written: the
    /// same `ego-path` observations and field angles, step for step. (The
    /// navigator is not serialized; before it was rebuilt once, a resumed run
    /// built the map's grid for every observation.)
    #[test]
    fn a_deserialized_map_environment_has_its_navigator() {
        let mut cfg = EnvConfig::preset(Preset::Env4Fork, 9);
        cfg.encoding = sim::obs::Encoding::EgoPath;
        let mut e = SwarmEnv::new(cfg).unwrap();
        e.reset(Some(5)).unwrap();
        for k in 0..10 {
            e.step(0.3 * k as f32).unwrap();
        }
        let bytes = postcard::to_allocvec(&e).unwrap();
        let mut back: SwarmEnv = postcard::from_bytes(&bytes).unwrap();
        assert!(e.navigator().is_some());
        assert_eq!(back.navigator(), e.navigator());
        assert_eq!(back, e);
        for k in 0..30 {
            let a = 1.0 - 0.1 * k as f32;
            let view = e.camera_view();
            assert_eq!(
                back.field_angle(&back.camera_view(), a).to_bits(),
                e.field_angle(&view, a).to_bits()
            );
            let (x, y) = (e.step(a).unwrap(), back.step(a).unwrap());
            assert_eq!(x, y);
            if x.terminated || x.truncated {
                break;
            }
        }
        // Without a map there is none, before and after.
        let open = SwarmEnv::new(EnvConfig::preset(Preset::Env2, 4)).unwrap();
        let back: SwarmEnv = postcard::from_bytes(&postcard::to_allocvec(&open).unwrap()).unwrap();
        assert!(open.navigator().is_none() && back.navigator().is_none());
    }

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

    /// Stepped on 1, 2 or 3 threads, five environments whose episodes end every few
    /// steps (so that several end in the same step and the curriculum's half-width moves
    /// between their resets) keep the same states, observations, rewards and episode
    /// records, in the same order.
    #[test]
    fn parallel_steps_keep_every_bit_and_the_episode_order() {
        let mut cfg = EnvConfig::preset(Preset::Env2, 9);
        cfg.params.max_steps = 3;
        let curriculum = Curriculum {
            d_s: 20.0,
            d_f: 100.0,
            t_d: 5.0,
        };
        let run = |threads: usize| {
            let mut pool = Pool::new(threads);
            let mut v = VecEnv::new(cfg, 5, 0.99, Some(curriculum))
                .unwrap()
                .with_shaping(0.5)
                .unwrap();
            let n = v.obs_len();
            let mut obs = vec![0.0; 5 * n];
            v.reset(7, &mut obs).unwrap();
            let mut out = [StepOutcome {
                reward: 0.0,
                done: false,
            }; 5];
            let mut trace = Vec::new();
            let mut records = Vec::new();
            for k in 0..40 {
                let actions: Vec<f32> = (0..5).map(|e| (k * 5 + e) as f32 * 0.37 - 3.0).collect();
                v.step_in(&mut pool, &actions, &mut obs, &mut out, |r| records.push(r))
                    .unwrap();
                trace.extend(obs.iter().map(|x| x.to_bits()));
                trace.extend(out.iter().map(|o| o.reward.to_bits() ^ o.done as u32));
            }
            (v, trace, records)
        };
        let (one, trace, records) = run(1);
        // Episodes of 3 steps in 5 envs over 40 steps: 13 rounds of 5 ends, all in the
        // same steps.
        assert_eq!(records.len(), 65);
        assert!(records.windows(2).all(|w| w[1].index == w[0].index + 1));
        for threads in [2, 3] {
            let (v, t, r) = run(threads);
            assert_eq!(v.envs, one.envs, "{threads} threads");
            assert_eq!(v.obs_rms, one.obs_rms, "{threads} threads");
            assert_eq!(t, trace, "{threads} threads");
            assert_eq!(r, records, "{threads} threads");
        }
    }

    #[test]
    fn frozen_statistics_stay_as_set_and_normalise_every_observation() {
        let cfg = EnvConfig::preset(Preset::Env2, 4);
        let n = cfg.obs_len();
        // Statistics a distillation would set: mean 1, variance 4 in every input.
        let mut set = RunningMeanStd::new(n);
        set.mean.iter_mut().for_each(|m| *m = 1.0);
        set.var.iter_mut().for_each(|v| *v = 4.0);
        set.count = 1000.0;
        let run = |norm: ObsNorm| {
            let mut v = VecEnv::new(cfg, 2, 0.99, None).unwrap().with_obs_norm(norm);
            v.set_obs_rms(&set);
            let mut obs = vec![0.0; 2 * n];
            v.reset(3, &mut obs).unwrap();
            let mut out = [StepOutcome {
                reward: 0.0,
                done: false,
            }; 2];
            for k in 0..30 {
                v.step(&[0.1 * k as f32, -0.2], &mut obs, &mut out, |_| {})
                    .unwrap();
            }
            (v, obs)
        };
        let (frozen, obs) = run(ObsNorm::Frozen);
        assert!(
            frozen.obs_rms.iter().all(|r| *r == set),
            "frozen statistics moved"
        );
        // Each observation is (raw - 1) / sqrt(4 + 1e-8), clipped to +-10, as set.
        let mut raw = vec![0.0; n];
        frozen.envs[1].observe(&mut raw).unwrap();
        for (o, r) in obs[n..].iter().zip(&raw) {
            let want = ((r - 1.0) / (4.0f64 + 1e-8).sqrt() as f32).clamp(-10.0, 10.0);
            assert!(
                (o - want).abs() <= 1e-6 * want.abs().max(1.0),
                "{o} vs {want}"
            );
        }
        // Updating statistics learn from the 2 x 31 observations.
        let (updated, _) = run(ObsNorm::Update);
        assert!(updated
            .obs_rms
            .iter()
            .all(|r| (r.count - 1031.0).abs() < 1e-9 && r.mean != set.mean));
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
