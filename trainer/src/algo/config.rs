//! The configuration of a training run: the algorithm's hyperparameters (cleanRL's
//! defaults), the environment and the curriculum.

use clap::{ArgAction, Args, ValueEnum};
use serde::{Deserialize, Serialize};
use sim::{Curriculum, EnvConfig, Preset};

use super::error::TrainError;
use crate::env::anysize::AnySizeEnv;
use crate::env::options::{finite_f32, finite_f64};

/// PPO's hyperparameters, with cleanRL's defaults (SPEC section 4): cleanRL's `Args`,
/// one field per setting, each with its doc and its default ([`PpoConfig::DEFAULT`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Args)]
#[command(next_help_heading = "Hyperparameters")]
pub struct PpoConfig {
    /// Total environment steps of the run (summed over the parallel environments).
    #[arg(long = "steps", value_name = "STEPS", default_value_t = PpoConfig::DEFAULT.total_timesteps)]
    pub total_timesteps: u64,
    /// Adam's learning rate (before annealing).
    #[arg(long, value_parser = finite_f64, default_value_t = PpoConfig::DEFAULT.learning_rate)]
    pub learning_rate: f64,
    /// Parallel environments [default: the preset's (1; env-2-om 4, env-2-omc 2)].
    #[arg(long)]
    pub num_envs: Option<usize>,
    /// Steps per environment per rollout.
    #[arg(long, default_value_t = PpoConfig::DEFAULT.num_steps)]
    pub num_steps: usize,
    /// Anneal the learning rate linearly to 0 over the iterations.
    #[arg(long, action = ArgAction::Set, default_value_t = PpoConfig::DEFAULT.anneal_lr)]
    pub anneal_lr: bool,
    /// Discount factor gamma.
    #[arg(long, value_parser = finite_f64, default_value_t = PpoConfig::DEFAULT.gamma)]
    pub gamma: f64,
    /// Lambda of generalised advantage estimation.
    #[arg(long, value_parser = finite_f64, default_value_t = PpoConfig::DEFAULT.gae_lambda)]
    pub gae_lambda: f64,
    /// Minibatches per epoch.
    #[arg(long, default_value_t = PpoConfig::DEFAULT.num_minibatches)]
    pub num_minibatches: usize,
    /// Epochs of minibatch updates per rollout.
    #[arg(long, default_value_t = PpoConfig::DEFAULT.update_epochs)]
    pub update_epochs: usize,
    /// Normalise the advantages within each minibatch.
    #[arg(long, action = ArgAction::Set, default_value_t = PpoConfig::DEFAULT.norm_adv)]
    pub norm_adv: bool,
    /// Surrogate clipping coefficient (also the value clip range).
    #[arg(long, value_parser = finite_f32, default_value_t = PpoConfig::DEFAULT.clip_coef)]
    pub clip_coef: f32,
    /// Clip the value loss as in the PPO paper's implementation.
    #[arg(long, action = ArgAction::Set, default_value_t = PpoConfig::DEFAULT.clip_vloss)]
    pub clip_vloss: bool,
    /// Entropy bonus coefficient.
    #[arg(long, value_parser = finite_f32, default_value_t = PpoConfig::DEFAULT.ent_coef)]
    pub ent_coef: f32,
    /// Value loss coefficient.
    #[arg(long, value_parser = finite_f32, default_value_t = PpoConfig::DEFAULT.vf_coef)]
    pub vf_coef: f32,
    /// Largest global gradient norm (actor, critic and log-std together).
    #[arg(long, value_parser = finite_f32, default_value_t = PpoConfig::DEFAULT.max_grad_norm)]
    pub max_grad_norm: f32,
    /// Stop the epochs of an update early once the approximate KL exceeds this [default: none].
    #[arg(long, value_parser = finite_f32)]
    pub target_kl: Option<f32>,
    /// Seed of the run (networks, action noise, minibatches; environment i uses seed + i).
    #[arg(long, default_value_t = PpoConfig::DEFAULT.seed)]
    pub seed: u64,
}

impl PpoConfig {
    /// cleanRL's defaults; `num_envs` unset means one environment (a preset sets its own).
    pub const DEFAULT: PpoConfig = PpoConfig {
        total_timesteps: 1_000_000,
        learning_rate: 3e-4,
        num_envs: None,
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
    };
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig::DEFAULT
    }
}

impl PpoConfig {
    /// The defaults with the preset's number of parallel environments.
    pub fn for_preset(preset: Preset) -> Self {
        PpoConfig {
            num_envs: Some(preset.num_envs()),
            ..Default::default()
        }
    }

    /// Parallel environments: `num_envs`, 1 when unset.
    pub fn num_envs(&self) -> usize {
        self.num_envs.unwrap_or(1)
    }

    /// `num_envs * num_steps`.
    pub fn batch_size(&self) -> usize {
        self.num_envs() * self.num_steps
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
        if self.num_envs() == 0 {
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Args)]
pub struct RpoConfig {
    /// Every PPO hyperparameter (the paper keeps 1M steps for RPO too).
    #[command(flatten)]
    pub ppo: PpoConfig,
    /// RPO: half-width of the uniform noise added to the action mean when the update
    /// re-evaluates stored actions (--algo rpo only).
    #[arg(long, value_parser = finite_f32, default_value_t = RpoConfig::DEFAULT.rpo_alpha,
          help_heading = "Hyperparameters")]
    pub rpo_alpha: f32,
}

impl RpoConfig {
    /// cleanRL's defaults.
    pub const DEFAULT: RpoConfig = RpoConfig {
        ppo: PpoConfig::DEFAULT,
        rpo_alpha: 0.5,
    };
}

impl Default for RpoConfig {
    fn default() -> Self {
        RpoConfig::DEFAULT
    }
}

/// Which algorithm, without its hyperparameters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// Proximal policy optimisation.
    #[default]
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

impl std::fmt::Display for Algo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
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

/// What of a policy's sampled action `a` (rad) reaches the swarm. Either way the
/// log-probability is that of the unclipped sample, as in cleanRL, and the deployed
/// controller clamps its mean action to `[-pi, pi]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ActionRange {
    /// Clipped to the Box `[-pi, pi]`, as cleanRL's `ClipAction` wrapper does (SPEC): a
    /// Gaussian's mass beyond `+-pi` all lands on `+-pi`, the field pointing along `-x`.
    #[default]
    Clip,
    /// Wrapped into `(-pi, pi]`: the field angle is periodic, so a sample beyond `pi`
    /// turns the swarm as the same direction does, and the policy's Gaussian can
    /// straddle the jump at `+-pi`.
    Wrap,
}

/// Whether the observation statistics learn from the run's own observations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ObsNorm {
    /// Every observation updates its environment's running mean and variance, as
    /// cleanRL's `NormalizeObservation` wrapper does.
    #[default]
    Update,
    /// The statistics the run starts with are kept: those of a distillation's dataset
    /// (`trainer distill`), which its actor was fitted with. Updated, they drift with the
    /// fine-tuning's own episodes, and the fitted actor reads shifted inputs (ours).
    Frozen,
}

/// What the distance of the reward shaping ([`TrainConfig::shaping`]) measures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ShapingMetric {
    /// The straight line from each swimmer to the target disc.
    #[default]
    Straight,
    /// The path along the map's vessel (`sim::nav::Navigator::path_length`: grid steps to
    /// the target's cell) minus the target's radius; the straight line where a swimmer has
    /// no path. Needs a map (ours, issue 12).
    Path,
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
    /// see [`crate::env::vecenv::VecEnv::with_shaping`].
    pub shaping: f32,
    /// What the shaping's distance measures.
    #[serde(default)]
    pub shaping_metric: ShapingMetric,
    /// Cost subtracted from the learner's reward every step (0 = the paper's reward);
    /// see [`crate::env::vecenv::VecEnv::with_step_cost`].
    pub step_cost: f32,
    /// What of a sampled action reaches the swarm (clipped, SPEC; or wrapped).
    #[serde(default)]
    pub action_range: ActionRange,
    /// `--net anysize`: the set network for any swarm size, and what its environments
    /// do (swarm sizes, tracking dropouts). `None`: the MLP on the configured swarm.
    #[serde(default)]
    pub anysize: Option<AnySizeEnv>,
    /// Whether the observation statistics keep learning during the run.
    #[serde(default)]
    pub obs_norm: ObsNorm,
}

impl TrainConfig {
    /// Length of the observation the networks read: the padded one of an any-size run,
    /// else the encoding's.
    pub fn obs_len(&self) -> usize {
        match &self.anysize {
            Some(a) => a.obs_len(),
            None => self.env.obs_len(),
        }
    }
}

impl TrainConfig {
    /// The paper's configuration of `preset` with `swimmers` swimmers: the preset's
    /// environment, parallel environments and curriculum (for this swarm size), and the
    /// defaults of `algo`.
    pub fn preset(preset: Preset, swimmers: usize, algo: Algo) -> Self {
        TrainConfig {
            algo: AlgoConfig::defaults(algo, preset),
            env: EnvConfig::preset(preset, swimmers),
            curriculum: preset.curriculum_for(swimmers),
            shaping: 0.0,
            shaping_metric: ShapingMetric::Straight,
            step_cost: 0.0,
            action_range: ActionRange::Clip,
            anysize: None,
            obs_norm: ObsNorm::Update,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_defaults_and_validation() {
        let c = PpoConfig::default();
        assert_eq!(c.batch_size(), 2048);
        assert_eq!(c.minibatch_size(), 64);
        assert_eq!(c.num_iterations(), 488);
        assert_eq!(PpoConfig::for_preset(Preset::Env2Om).num_envs(), 4);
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
