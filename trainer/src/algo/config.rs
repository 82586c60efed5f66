//! The configuration of a training run: the algorithm's hyperparameters (cleanRL's
//! defaults), the environment and the curriculum.

use serde::{Deserialize, Serialize};
use sim::{Curriculum, EnvConfig, Preset};

use super::error::TrainError;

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
    /// see [`crate::env::vecenv::VecEnv::with_shaping`].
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

#[cfg(test)]
mod tests {
    use super::*;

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
