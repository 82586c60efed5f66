//! `trainer eval`: the deterministic policy (its mean action, through the controller
//! crate's forward pass, exactly what the firmware computes) and the classical
//! baseline controller, on the same episodes.
//!
//! # Seeds
//!
//! Episode `k` of an evaluation with seed `s` is reset with
//! `1_000_000 + s * 10_000 + k` ([`episode_seed`]). Training resets environment `i`
//! with `seed + i` once and then continues its generator, so the evaluation's reset
//! seeds are disjoint from training's for every run seed below 1_000_000 - 64.
//!
//! # Target
//!
//! The run's own environment (physics, target rule). For a curriculum run the target
//! square has the final half-width `d_f`, the distribution training converges to.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use controller::{rollout, Baseline, Controller, PolicyRef};
use serde::Serialize;
use sim::{EnvConfig, SwarmEnv};

use crate::algo::policy::owned_policy;
use crate::rundir::atomic::write_atomic;
use crate::rundir::checkpoint::Checkpoint;
use crate::rundir::config::RunConfig;
use crate::rundir::EVAL_FILE;

/// The error of a trained policy the controller refuses.
pub fn not_a_controller_policy(e: controller::PolicyError) -> anyhow::Error {
    anyhow::anyhow!("the trained policy is not a valid controller policy: {e}")
}

/// Reset seed of evaluation episode `k` for evaluation seed `seed`.
pub fn episode_seed(seed: u64, k: u32) -> u64 {
    1_000_000u64
        .wrapping_add(seed.wrapping_mul(10_000))
        .wrapping_add(k as u64)
}

/// One controller's figures over the evaluation episodes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ControllerFigures {
    /// Mean number of swimmers absorbed per episode.
    pub mean_absorbed: f64,
    /// Fraction of episodes with every swimmer absorbed.
    pub success_rate: f64,
    /// Mean episode length (steps until terminated or truncated).
    pub mean_steps: f64,
    /// Mean length of the successful episodes (NaN, written null, when none).
    pub mean_steps_success: Option<f64>,
    /// Swimmers absorbed in each episode.
    pub absorbed: Vec<u32>,
    /// Length of each episode.
    pub steps: Vec<u32>,
}

/// An evaluation of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// Run name.
    pub run: String,
    /// Preset.
    pub preset: String,
    /// Swimmers.
    pub swimmers: usize,
    /// Episodes.
    pub episodes: u32,
    /// Evaluation seed `s`.
    pub seed: u64,
    /// Reset seed of the first episode; episode `k` uses `first_seed + k`.
    pub first_seed: u64,
    /// The seed scheme, in words.
    pub seed_scheme: String,
    /// Target half-width used for a curriculum run (`d_f`).
    pub target_half_width: Option<f32>,
    /// The trained policy's mean action (controller forward pass).
    pub policy: ControllerFigures,
    /// The classical baseline controller.
    pub baseline: ControllerFigures,
}

/// The environment a run is evaluated in: its own configuration, with the target
/// half-width of the end of the curriculum.
pub fn eval_env(config: &RunConfig) -> Result<(EnvConfig, Option<f32>)> {
    let env = config.train.env;
    let half_width = config.train.curriculum.map(|c| c.d_f);
    Ok((env, half_width))
}

/// Runs `episodes` episodes of `controller` in `env` (half-width `half_width` if set).
pub fn evaluate(
    controller: &dyn Controller,
    env: EnvConfig,
    half_width: Option<f32>,
    seed: u64,
    episodes: u32,
) -> Result<ControllerFigures> {
    let mut sim_env = SwarmEnv::new(env).context("cannot build the evaluation environment")?;
    if let Some(w) = half_width {
        sim_env
            .set_target_half_width(w)
            .context("cannot set the target half-width")?;
    }
    let (mut absorbed, mut steps, mut success) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..episodes {
        let s = episode_seed(seed, k);
        let r = rollout(controller, &mut sim_env, s, &mut [])
            .with_context(|| format!("evaluation episode {k} (seed {s})"))?;
        absorbed.push(r.absorbed);
        steps.push(r.steps);
        success.push(r.all_absorbed);
    }
    let n = episodes.max(1) as f64;
    let wins: Vec<u32> = steps
        .iter()
        .zip(&success)
        .filter(|(_, &w)| w)
        .map(|(&s, _)| s)
        .collect();
    Ok(ControllerFigures {
        mean_absorbed: absorbed.iter().map(|&a| a as f64).sum::<f64>() / n,
        success_rate: success.iter().filter(|&&w| w).count() as f64 / n,
        mean_steps: steps.iter().map(|&s| s as f64).sum::<f64>() / n,
        mean_steps_success: if wins.is_empty() {
            None
        } else {
            Some(wins.iter().map(|&s| s as f64).sum::<f64>() / wins.len() as f64)
        },
        absorbed,
        steps,
    })
}

/// Evaluates the policy in `ck` and the baseline on the same episodes.
pub fn evaluate_checkpoint(
    ck: &Checkpoint,
    episodes: u32,
    seed: Option<u64>,
) -> Result<EvalReport> {
    let cfg = &ck.config;
    let owned = owned_policy(&ck.trainer)?;
    let policy: PolicyRef<'_> = owned.as_ref().map_err(not_a_controller_policy)?;
    let seed = seed.unwrap_or(cfg.seed());
    let (env, half_width) = eval_env(cfg)?;
    let policy_figures = evaluate(&policy, env, half_width, seed, episodes)?;
    let baseline = Baseline::from_params(&env.params);
    let baseline_figures = evaluate(&baseline, env, half_width, seed, episodes)?;
    Ok(EvalReport {
        run: cfg.name.clone(),
        preset: cfg.preset.name().to_string(),
        swimmers: cfg.swimmers,
        episodes,
        seed,
        first_seed: episode_seed(seed, 0),
        seed_scheme: "episode k is reset with 1_000_000 + seed * 10_000 + k".into(),
        target_half_width: half_width,
        policy: policy_figures,
        baseline: baseline_figures,
    })
}

/// The side-by-side table of an evaluation.
pub fn table(r: &EvalReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} ({}, {} swimmers): {} episodes, seeds {}..{}{}",
        r.run,
        r.preset,
        r.swimmers,
        r.episodes,
        r.first_seed,
        r.first_seed + r.episodes as u64,
        r.target_half_width
            .map(|w| format!(", target half-width {w}"))
            .unwrap_or_default()
    );
    let _ = writeln!(s, "{:<28}{:>12}{:>12}", "", "policy", "baseline");
    let (p, b) = (&r.policy, &r.baseline);
    let _ = writeln!(
        s,
        "{:<28}{:>12.3}{:>12.3}",
        "mean absorbed", p.mean_absorbed, b.mean_absorbed
    );
    let _ = writeln!(
        s,
        "{:<28}{:>12.3}{:>12.3}",
        "success rate (all absorbed)", p.success_rate, b.success_rate
    );
    let _ = writeln!(
        s,
        "{:<28}{:>12.1}{:>12.1}",
        "mean steps to finish", p.mean_steps, b.mean_steps
    );
    let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
    let _ = writeln!(
        s,
        "{:<28}{:>12}{:>12}",
        "mean steps (successes)",
        f(p.mean_steps_success),
        f(b.mean_steps_success)
    );
    s
}

/// `trainer eval`: evaluates, prints the table, writes `DIR/eval.json` atomically.
pub fn eval_run(dir: &Path, episodes: u32, seed: Option<u64>) -> Result<(EvalReport, PathBuf)> {
    if episodes == 0 {
        anyhow::bail!("--episodes must be at least 1");
    }
    let ck = Checkpoint::load(dir)?;
    let report = evaluate_checkpoint(&ck, episodes, seed)?;
    let json = serde_json::to_string_pretty(&report).context("cannot encode eval.json")?;
    let path = dir.join(EVAL_FILE);
    write_atomic(&path, json.as_bytes())?;
    Ok((report, path))
}
