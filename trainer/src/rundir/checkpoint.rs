//! The checkpoint: the whole state of a run ([`Checkpoint`]: its configuration, the
//! trainer, every metrics row), so that a stopped or killed run continues bit for bit.
//! Loading checks more than the container ([`super::container`]) can: that the policy
//! fits the configuration and still acts as it did when saved.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::config::RunConfig;
use super::container;
use super::metrics::{last_mean, write_metrics, EpisodeRow, IterationRow};
use super::{RunDirError, CHECKPOINT_FILE};
use crate::algo::policy::{owned_anysize, owned_policy};
use crate::algo::trainer::Trainer;

/// The state of a run, as stored in `checkpoint.bin`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The run's configuration.
    pub config: RunConfig,
    /// The whole trainer state.
    pub trainer: Trainer,
    /// Every iteration row so far.
    pub iterations: Vec<IterationRow>,
    /// Every finished episode so far.
    pub episodes: Vec<EpisodeRow>,
    /// Wall-clock seconds of training so far, over every invocation.
    pub train_seconds: f64,
}

impl Checkpoint {
    /// A run at iteration 0: `trainer` as built for `config` (fresh, or warm-started
    /// by a distillation), nothing trained yet.
    pub fn fresh(config: RunConfig, trainer: Trainer) -> Checkpoint {
        Checkpoint {
            config,
            trainer,
            iterations: Vec::new(),
            episodes: Vec::new(),
            train_seconds: 0.0,
        }
    }

    /// Mean return of the last [`super::RETURN_WINDOW`] finished episodes (NaN before any).
    pub fn return_last100(&self) -> f32 {
        last_mean(&self.episodes)
    }

    /// Loads `dir/checkpoint.bin` and checks that the policy fits the configuration and
    /// acts as it did when saved ([`Checkpoint::probe`]).
    pub fn load(dir: &Path) -> Result<Checkpoint, RunDirError> {
        let path = dir.join(CHECKPOINT_FILE);
        let (ck, probe): (Checkpoint, Vec<u32>) = container::load(&path)?;
        ck.trainer
            .check_consistency()
            .map_err(|source| RunDirError::Inconsistent {
                path: path.clone(),
                source,
            })?;
        ck.check_shapes()?;
        if probe.is_empty() || ck.probe() != probe {
            return Err(RunDirError::Incompatible { path });
        }
        Ok(ck)
    }

    /// Writes the checkpoint, then the metrics files from its rows, each atomically.
    pub fn save(&self, dir: &Path) -> Result<(), RunDirError> {
        container::save(&dir.join(CHECKPOINT_FILE), &(self, self.probe()))?;
        write_metrics(dir, &self.iterations, &self.episodes)
    }

    /// Bits of the policy's raw mean (the controller's forward pass) on a few fixed
    /// observations. Saved with every checkpoint and recomputed on load: a trainer whose
    /// state layout changed since (postcard is not self-describing) decodes weights
    /// that act differently, and is refused instead of silently using them.
    pub fn probe(&self) -> Vec<u32> {
        let mut lcg = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            lcg = lcg
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((lcg >> 40) as f32 / (1u64 << 24) as f32) * 200.0 - 100.0
        };
        if self.trainer.config().anysize.is_some() {
            let Ok(owned) = owned_anysize(&self.trainer) else {
                return Vec::new();
            };
            let Ok(policy) = owned.as_ref() else {
                return Vec::new();
            };
            // Swarms of 1 to 8 swimmers with features of the scale of real ones.
            return (1..=8)
                .map(|n| {
                    let rows: Vec<[f32; controller::anysize::FEATURES]> = (0..n)
                        .map(|_| [next() / 64.0, next() / 64.0, 0.0, next().abs() / 80.0])
                        .collect();
                    policy.mean(&rows).map_or(u32::MAX, f32::to_bits)
                })
                .collect();
        }
        let Ok(owned) = owned_policy(&self.trainer) else {
            return Vec::new();
        };
        let Ok(policy) = owned.as_ref() else {
            return Vec::new();
        };
        let n = policy.obs_len();
        let mut obs = vec![0.0f32; n];
        (0..8)
            .map(|_| {
                for o in obs.iter_mut() {
                    *o = next();
                }
                policy.mean(&obs).map_or(u32::MAX, f32::to_bits)
            })
            .collect()
    }

    /// The policy's input and the configuration agree (preset encoding, swimmers).
    pub fn check_shapes(&self) -> Result<(), RunDirError> {
        let cfg = &self.config;
        let env = &cfg.train.env;
        if env.swimmers != cfg.swimmers {
            return Err(RunDirError::Misfit(format!(
                "run config says {} swimmers but its environment has {}: the checkpoint does not fit its preset",
                cfg.swimmers, env.swimmers
            )));
        }
        // The run's own encoding: the preset's, or the one given with --encoding.
        let obs = cfg.train.obs_len();
        let actor = self.trainer.actor();
        if actor.input_len() != obs || actor.output_len() != 1 {
            return Err(RunDirError::Misfit(format!(
                "the policy takes {} inputs and gives {} outputs, but {} with {} swimmers needs {} inputs and 1 output",
                actor.input_len(),
                actor.output_len(),
                cfg.preset,
                cfg.swimmers,
                obs
            )));
        }
        Ok(())
    }
}
