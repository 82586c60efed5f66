//! `trainer eval`: the deterministic policy (its mean action, through the controller
//! crate's forward pass, exactly what the firmware computes) and the classical
//! baseline controller, on the same episodes.
//!
//! # Baseline
//!
//! In open space the baseline is [`controller::Baseline`] (the nearest free swimmer
//! straight in). On a map (the `env-4-*` presets, or `--map FILE`) it is the planning
//! baseline [`controller::Planner`] (a grid path, the same rule toward a waypoint in
//! sight), the competitor worth the name among walls; the plain rule is reported
//! beside it as `plain_baseline`.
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
use controller::{rollout, Baseline, Controller, Planner, PolicyRef};
use serde::Serialize;
use sim::{EnvConfig, Map, SwarmEnv};

use crate::algo::policy::owned_actor;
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
    /// The baseline: the classical controller in open space, the planning baseline
    /// ([`controller::Planner`]) on a map ([`baseline_name`]).
    pub baseline: ControllerFigures,
    /// On a map, the plain classical controller ([`controller::Baseline`]) beside the
    /// planning baseline; absent in open space.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plain_baseline: Option<ControllerFigures>,
    /// The map the episodes ran in when `--map` replaced the run's own; absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map_file: Option<String>,
}

/// What [`EvalReport::baseline`] is in `env`: `"planner"` on a map, else `"baseline"`.
pub fn baseline_name(env: &EnvConfig) -> &'static str {
    if env.map.is_some() {
        "planner"
    } else {
        "baseline"
    }
}

/// The baseline of `env` ([module docs](self)): the planning baseline on a map, the
/// classical controller in open space.
pub fn baseline_for(env: &EnvConfig) -> Box<dyn Controller> {
    match &env.map {
        Some(map) => Box::new(Planner::new(map, &env.params)),
        None => Box::new(Baseline::from_params(&env.params)),
    }
}

/// The environment a run is evaluated in: its own configuration, with the target
/// half-width of the end of the curriculum.
pub fn eval_env(config: &RunConfig) -> Result<(EnvConfig, Option<f32>)> {
    let env = config.train.env;
    let half_width = config.train.curriculum.map(|c| c.d_f);
    Ok((env, half_width))
}

/// Puts a user's map in place of the map of `env` (the environment of `who`):
/// an error in open space, or when the swarm does not fit the map.
pub fn put_map(env: &mut sim::EnvConfig, map: Map, who: &str) -> Result<()> {
    if env.map.is_none() {
        anyhow::bail!("--map: {who} runs in open space; --map applies to the env-4-* presets");
    }
    env.set_map(map);
    env.validate()
        .with_context(|| format!("--map does not fit {who}"))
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

/// Evaluates the policy in `ck` and the baseline on the same episodes; on a map the
/// planning baseline, with the plain rule beside it. `map` (a user's map file, its
/// name and contents) replaces the run's map.
pub fn evaluate_checkpoint(
    ck: &Checkpoint,
    episodes: u32,
    seed: Option<u64>,
    map: Option<(&str, Map)>,
) -> Result<EvalReport> {
    let cfg = &ck.config;
    // The MLP, or an any-size policy (`--net anysize`, here on the run's largest swarm).
    let (mlp, any) = owned_actor(&ck.trainer)?;
    let mlp_ref: Option<PolicyRef<'_>> = mlp
        .as_ref()
        .map(|o| o.as_ref())
        .transpose()
        .map_err(not_a_controller_policy)?;
    let any_ref = any
        .as_ref()
        .map(|o| o.as_ref())
        .transpose()
        .map_err(not_a_controller_policy)?;
    let policy: &dyn Controller = match (&mlp_ref, &any_ref) {
        (Some(p), _) => p,
        (None, Some(p)) => p,
        (None, None) => anyhow::bail!("the run has no policy to evaluate"),
    };
    let seed = seed.unwrap_or(cfg.seed());
    let (mut env, half_width) = eval_env(cfg)?;
    if let Some((file, m)) = map {
        put_map(&mut env, m, &format!("run {}", cfg.name))
            .with_context(|| format!("--map {file}"))?;
    }
    let policy_figures = evaluate(policy, env, half_width, seed, episodes)?;
    let baseline = baseline_for(&env);
    let baseline_figures = evaluate(baseline.as_ref(), env, half_width, seed, episodes)?;
    let plain_baseline = match env.map {
        Some(_) => Some(evaluate(
            &Baseline::from_params(&env.params),
            env,
            half_width,
            seed,
            episodes,
        )?),
        None => None,
    };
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
        plain_baseline,
        map_file: map.map(|(f, _)| f.to_string()),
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
    let mut columns = vec![("policy", &r.policy)];
    match &r.plain_baseline {
        Some(plain) => columns.extend([("planner", &r.baseline), ("baseline", plain)]),
        None => columns.push(("baseline", &r.baseline)),
    }
    let _ = write!(s, "{:<28}", "");
    for (name, _) in &columns {
        let _ = write!(s, "{name:>12}");
    }
    let _ = writeln!(s);
    let mut row = |label: &str, cell: &dyn Fn(&ControllerFigures) -> String| {
        let _ = write!(s, "{label:<28}");
        for (_, c) in &columns {
            let _ = write!(s, "{:>12}", cell(c));
        }
        let _ = writeln!(s);
    };
    let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
    row("mean absorbed", &|c| format!("{:.3}", c.mean_absorbed));
    row("success rate (all absorbed)", &|c| {
        format!("{:.3}", c.success_rate)
    });
    row("mean steps to finish", &|c| format!("{:.1}", c.mean_steps));
    row("mean steps (successes)", &|c| f(c.mean_steps_success));
    s
}

/// `trainer eval`: evaluates, prints the table, writes `DIR/eval.json` atomically
/// (with `map`, a user's map file in place of the run's map, `DIR/eval-<file
/// stem>.json`, so that the run's own evaluation stays).
pub fn eval_run(
    dir: &Path,
    episodes: u32,
    seed: Option<u64>,
    map: Option<&Path>,
) -> Result<(EvalReport, PathBuf)> {
    if episodes == 0 {
        anyhow::bail!("--episodes must be at least 1");
    }
    let ck = Checkpoint::load(dir)?;
    let (map, path) = match map {
        None => (None, dir.join(EVAL_FILE)),
        Some(file) => {
            let name = file.display().to_string();
            let m = crate::env::options::map_file(&name).map_err(anyhow::Error::msg)?;
            let stem = file.file_stem().and_then(|s| s.to_str()).unwrap_or("map");
            (Some((name, m)), dir.join(format!("eval-{stem}.json")))
        }
    };
    let report = evaluate_checkpoint(
        &ck,
        episodes,
        seed,
        map.as_ref().map(|(f, m)| (f.as_str(), *m)),
    )?;
    let json = serde_json::to_string_pretty(&report).context("cannot encode eval.json")?;
    write_atomic(&path, json.as_bytes())?;
    Ok((report, path))
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::Preset;

    #[test]
    fn on_a_map_the_baseline_is_the_planner() {
        // env-4-fork: the plain rule drives the swarm into the divider (12 of 100
        // episodes all in, controller::planner's docs), the planner round it.
        let env = EnvConfig::preset(Preset::Env4Fork, 9);
        assert_eq!(baseline_name(&env), "planner");
        let run = |c: &dyn Controller| evaluate(c, env, None, 3, 3).unwrap();
        let map = env.map.unwrap();
        let chosen = run(baseline_for(&env).as_ref());
        assert_eq!(chosen, run(&Planner::new(&map, &env.params)));
        assert_ne!(chosen, run(&Baseline::from_params(&env.params)));
        // Open space: the classical controller, as before.
        let open = EnvConfig::preset(Preset::Env2, 9);
        assert_eq!(baseline_name(&open), "baseline");
        let run = |c: &dyn Controller| evaluate(c, open, None, 3, 2).unwrap();
        assert_eq!(
            run(baseline_for(&open).as_ref()),
            run(&Baseline::from_params(&open.params))
        );
    }
}
