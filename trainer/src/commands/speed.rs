//! `trainer speed`: how fast each controller delivers the whole swarm (issue 13).
//!
//! For every cell (preset and swarm size) and every evaluation episode, the steps until
//! the last swimmer is absorbed under five methods, on the same 100 episodes:
//!
//! | method | what |
//! | --- | --- |
//! | `lower_bound` | [`crate::plan::lower_bound`] of the reset state: no controller is faster |
//! | `planner` | [`crate::plan::Planner`], a search with full knowledge of the model |
//! | `baseline` | [`controller::Baseline`], the nearest-free rule |
//! | `paper` | the policy trained with the preset's own settings (seed 1) |
//! | `best` | ours (seed 1): the policy trained with `--encoding ego`, or with `--best-distilled` the planner distilled into the actor (`trainer distill`) |
//!
//! Episodes follow `trainer eval`'s scheme ([`eval::episode_seed`] with the evaluation
//! seed, 1 by default) in the preset's paper environment; env-2-omc at the curriculum's
//! final half-width `d_f`, as `eval` does. An episode that does not deliver every
//! swimmer counts with its length (500 steps when truncated, fewer when the swarm went
//! out of range), and `all_in` (the share of episodes with every swimmer in) stands
//! beside every mean.
//!
//! The policies come from run directories: `<out>/runs/paper/<name>` and
//! `<out>/runs/best/<name>` (`<name>` = `<preset>-n<N>-<algo>-s1`, RPO for env-2-omc
//! and PPO otherwise), or the folders given with `--paper-runs` / `--best-runs` (a
//! `trainer table` sweep's `runs/`). A finished run is reused, a stopped one continues,
//! a missing one is trained, so a rerun over finished runs trains nothing.
//! `--best-distilled DIR` takes `best` from `DIR/<name>-distilled` instead, the runs
//! `trainer distill` writes (as `scripts/distill.sh` names them): one family for every
//! cell (the same encoding and DAgger rounds, no RL fine-tuning, checked), used as
//! they are; a missing one is an error naming the command that makes it. Runs and
//! episodes are spread over `--jobs` threads; each result is placed by its index, so
//! the outputs do not depend on the thread count.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use controller::{rollout, Baseline, Controller, OwnedPolicy, PolicyRef};
use rayon::prelude::*;
use serde::Serialize;
use sim::{EnvConfig, SwarmEnv};

use super::eval::{self, episode_seed, not_a_controller_policy};
use super::plots::{self, Panel, Series};
use super::train::{train, Start, TrainJob};
use crate::algo::config::Algo;
use crate::algo::policy::owned_policy;
use crate::env::options::{env_config, EncodingName, EnvOptions, PresetName};
use crate::plan::{lower_bound, Planner, PlannerConfig};
use crate::rundir::atomic::write_atomic;
use crate::rundir::checkpoint::Checkpoint;
use crate::rundir::config::{run_name, RunOptions, RunSpec};
use crate::rundir::holds_run;
use crate::rundir::metrics::{csv_float, to_csv};

/// One cell of the speed table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedCell {
    /// Preset.
    pub preset: PresetName,
    /// Swimmers.
    pub swimmers: usize,
}

impl SpeedCell {
    /// The algorithm of the cell's policies: RPO for env-2-omc (Table 1 trains it with
    /// RPO only), PPO otherwise.
    pub fn algo(&self) -> Algo {
        match self.preset {
            PresetName::Env2Omc => Algo::Rpo,
            _ => Algo::Ppo,
        }
    }

    /// The run directory name of seed `seed` (`trainer table`'s layout).
    pub fn run_name(&self, seed: u64) -> String {
        run_name(self.preset, self.swimmers, self.algo(), seed)
    }
}

const fn cell(preset: PresetName, swimmers: usize) -> SpeedCell {
    SpeedCell { preset, swimmers }
}

/// The cells: env-0, env-2 and env-2-omc with 4, 9, 16 and 25 swimmers.
pub const CELLS: [SpeedCell; 12] = [
    cell(PresetName::Env0, 4),
    cell(PresetName::Env0, 9),
    cell(PresetName::Env0, 16),
    cell(PresetName::Env0, 25),
    cell(PresetName::Env2, 4),
    cell(PresetName::Env2, 9),
    cell(PresetName::Env2, 16),
    cell(PresetName::Env2, 25),
    cell(PresetName::Env2Omc, 4),
    cell(PresetName::Env2Omc, 9),
    cell(PresetName::Env2Omc, 16),
    cell(PresetName::Env2Omc, 25),
];

/// The methods, in the table's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// No controller is faster.
    LowerBound,
    /// The planning reference.
    Planner,
    /// The nearest-free rule.
    Baseline,
    /// The paper-settings policy.
    Paper,
    /// Ours: the `ego` policy, or the distilled one (`--best-distilled`).
    Best,
}

impl Method {
    /// Every method, in the table's order.
    pub const ALL: [Method; 5] = [
        Method::LowerBound,
        Method::Planner,
        Method::Baseline,
        Method::Paper,
        Method::Best,
    ];

    /// The name in `speed.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Method::LowerBound => "lower_bound",
            Method::Planner => "planner",
            Method::Baseline => "baseline",
            Method::Paper => "paper",
            Method::Best => "best",
        }
    }
}

/// What `trainer speed` does (its command-line arguments).
#[derive(Debug, Clone, Args)]
pub struct SpeedOptions {
    /// Output folder: speed.csv, speed.md, speed.png, episodes.csv (and runs/ by default).
    #[arg(long, default_value = "results/speed")]
    pub out: PathBuf,
    /// Threads: runs trained at once, then episodes evaluated at once.
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Folder of the paper-settings runs, `<preset>-n<N>-<algo>-s1` each (e.g. a
    /// `trainer table` sweep's results/runs); missing runs are trained into it
    /// [default: <out>/runs/paper].
    #[arg(long, value_name = "DIR")]
    pub paper_runs: Option<PathBuf>,
    /// Folder of the `--encoding ego` runs (e.g. results/best/runs); missing runs are
    /// trained into it [default: <out>/runs/best].
    #[arg(long, value_name = "DIR")]
    pub best_runs: Option<PathBuf>,
    /// Take `best` from the distilled runs in this folder instead of the `--encoding
    /// ego` runs: `<preset>-n<N>-<algo>-s1-distilled` each, as `scripts/distill.sh`
    /// makes them (`trainer distill`, no RL fine-tuning), one encoding and number of
    /// DAgger rounds for every cell. They are not made here: a missing one is an error.
    #[arg(long, value_name = "DIR", conflicts_with = "best_runs")]
    pub best_distilled: Option<PathBuf>,
    /// Evaluation episodes per cell.
    #[arg(long, default_value_t = 100)]
    pub episodes: u32,
    /// Evaluation seed: episode k is reset with 1_000_000 + seed * 10_000 + k, as `trainer eval`
    /// (1: the runs' own seed, the episodes their evaluation used).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Only the cells whose name contains this text, e.g. "env-2-n16" or "omc".
    #[arg(long)]
    pub only: Option<String>,
    /// Environment steps of a run trained here.
    #[arg(long = "train-steps", default_value_t = crate::algo::config::PpoConfig::DEFAULT.total_timesteps)]
    pub train_steps: u64,
    /// The planner's search.
    #[command(flatten)]
    pub planner: PlannerConfig,
}

/// One row of `speed.csv`.
#[derive(Debug, Clone, Default, Serialize)]
struct SpeedRow {
    preset: String,
    swimmers: usize,
    method: String,
    #[serde(with = "csv_float")]
    all_in: f64,
    #[serde(with = "csv_float")]
    steps: f64,
}

/// One row of `episodes.csv`: one episode under one method.
#[derive(Debug, Clone, Default, Serialize)]
struct EpisodeRow {
    preset: String,
    swimmers: usize,
    method: String,
    episode: u32,
    reset_seed: u64,
    steps: u32,
    absorbed: u32,
    all_in: bool,
}

/// One episode's outcome under one method.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Outcome {
    steps: u32,
    absorbed: u32,
    all_in: bool,
}

/// One episode under every method, and the planner's search effort in it.
#[derive(Debug, Clone, Copy)]
struct EpisodeResult {
    by_method: [Outcome; 5],
    planner_control_steps: u64,
    planner_sim_steps: u64,
    planner_max_sim_steps: u64,
    planner_seconds: f64,
}

/// The two policies of a cell.
struct CellPolicies {
    paper: (OwnedPolicy, EnvConfig, Option<f32>),
    best: (OwnedPolicy, EnvConfig, Option<f32>),
}

/// The folder of the paper-settings runs.
fn paper_dir(opts: &SpeedOptions) -> PathBuf {
    opts.paper_runs
        .clone()
        .unwrap_or_else(|| opts.out.join("runs").join("paper"))
}

/// The folder of the `ego` runs.
fn best_dir(opts: &SpeedOptions) -> PathBuf {
    opts.best_runs
        .clone()
        .unwrap_or_else(|| opts.out.join("runs").join("best"))
}

/// The run-name suffix of a distilled run (`scripts/distill.sh`'s layout).
pub const DISTILLED_SUFFIX: &str = "-distilled";

/// What a distilled `best` family is: the actor's encoding, the DAgger rounds, the
/// teacher's search and the steering noise of the training episodes.
#[derive(Debug, Clone, Copy, PartialEq)]
struct DistilledFamily {
    encoding: sim::obs::Encoding,
    rounds: usize,
    planner: Option<PlannerConfig>,
    steer_noise: f32,
    /// What rolled the search's copies out, as an option (empty: the baseline); a
    /// `--rollout-under` run's own base differs from cell to cell, so it is not named.
    rollout: &'static str,
}

impl DistilledFamily {
    /// The `trainer distill` options that make the family, beyond the cell's.
    fn options(&self) -> String {
        let mut o = vec![format!("--rounds {}", self.rounds)];
        o.extend(self.planner.map(|p| p.flags()).unwrap_or_default());
        if self.steer_noise != 0.0 {
            o.push(format!("--steer-noise {}", self.steer_noise));
        }
        if !self.rollout.is_empty() {
            o.push(self.rollout.into());
        }
        o.join(" ")
    }
}

/// The distilled run of `cell` (seed 1) in `root`, checked to be the cell's run at
/// iteration 0 (not fine-tuned), with its family.
fn distilled_run(root: &Path, cell: &SpeedCell) -> Result<(Checkpoint, DistilledFamily)> {
    let dir = root.join(format!("{}{DISTILLED_SUFFIX}", cell.run_name(1)));
    let make = format!(
        "make it with `ENCODING=ego-sorted TUNE=0 scripts/distill.sh {} {}:{}:1 -- OPTIONS`, \
         the `trainer distill` options of the family's other runs (scripts/speed.sh makes \
         every cell of its family)",
        root.display(),
        cell.preset,
        cell.swimmers
    );
    let report = dir.join(super::distill::DISTILL_FILE);
    if !holds_run(&dir) || !report.exists() {
        bail!(
            "no distilled run of {} in {}: {make}",
            cell.run_name(1),
            dir.display()
        );
    }
    let ck = Checkpoint::load(&dir)?;
    let cfg = &ck.config;
    if cfg.preset != cell.preset
        || cfg.swimmers != cell.swimmers
        || cfg.algo() != cell.algo()
        || cfg.train.algo.ppo().seed != 1
    {
        bail!(
            "{} holds a {} run of {} swimmers ({}, seed {}), not the {} one the table needs",
            dir.display(),
            cfg.preset,
            cfg.swimmers,
            cfg.algo(),
            cfg.train.algo.ppo().seed,
            cell.run_name(1)
        );
    }
    if ck.trainer.iteration() != 0 {
        bail!(
            "{} has been trained for {} iteration(s) after its distillation; the table takes \
             the distilled runs as they are",
            dir.display(),
            ck.trainer.iteration()
        );
    }
    let distilled = super::distill::DistillReport::read(&dir)?;
    // Round 0 is the planner's own; the rest are DAgger rounds.
    let rounds = distilled
        .rounds
        .len()
        .checked_sub(1)
        .ok_or_else(|| anyhow!("{} lists no rounds", report.display()))?;
    let family = DistilledFamily {
        encoding: cfg.train.env.encoding,
        rounds,
        planner: distilled.planner,
        steer_noise: distilled.steer_noise,
        rollout: match (&distilled.rollout_under, distilled.rollout_base) {
            (Some(_), _) => "--rollout-under RUN",
            (None, super::distill::RolloutBase::Policy) => "--rollout-base policy",
            (None, super::distill::RolloutBase::Baseline) => "",
        },
    };
    Ok((ck, family))
}

/// The run of `cell` with the paper's settings (`ego` false) or `--encoding ego`.
fn spec(cell: &SpeedCell, ego: bool, steps: u64) -> RunSpec {
    let mut options = RunOptions {
        hyper: Default::default(),
        env: EnvOptions::default(),
        net: Default::default(),
        hidden: crate::algo::nn::HIDDEN,
        checkpoint_every: 50,
        eval_episodes: 100,
    };
    options.hyper.ppo.seed = 1;
    options.hyper.ppo.total_timesteps = steps;
    if ego {
        options.env.encoding = Some(EncodingName::Ego);
    }
    RunSpec {
        preset: cell.preset,
        swimmers: cell.swimmers,
        algo: cell.algo(),
        options,
    }
}

/// The reference environment of `cell`: the preset's own physics and target, the
/// half-width of the curriculum's end for env-2-omc.
fn reference_env(cell: &SpeedCell) -> Result<(EnvConfig, Option<f32>)> {
    let (env, curriculum) = env_config(cell.preset.preset(), cell.swimmers, &EnvOptions::default())
        .map_err(|e| anyhow!("{}: {e}", cell.run_name(1)))?;
    Ok((env, curriculum.map(|c| c.d_f)))
}

/// The finished run in `dir` (trained or continued here when it is not), checked to be
/// the run `spec` describes.
fn ensure_run(dir: &Path, spec: &RunSpec, ego: bool) -> Result<(Checkpoint, bool)> {
    let mut trained = false;
    let done = Checkpoint::load(dir).ok().filter(|ck| ck.trainer.done());
    let ck = match done {
        Some(ck) => ck,
        None => {
            let start = if Checkpoint::load(dir).is_ok() {
                Start::Resume(dir.to_path_buf())
            } else {
                Start::New {
                    spec: Box::new(spec.clone()),
                    out: Some(dir.to_path_buf()),
                    force: true,
                }
            };
            let job = TrainJob {
                start,
                stop_after: None,
                progress: false,
                critic_warmup: 0,
                threads: 1,
            };
            let outcome = train(&job).with_context(|| format!("training {}", dir.display()))?;
            if !outcome.complete {
                bail!("run {} stopped before its last iteration", dir.display());
            }
            trained = true;
            Checkpoint::load(dir)?
        }
    };
    let cfg = &ck.config;
    let want_encoding = if ego {
        sim::obs::Encoding::Ego
    } else {
        spec.preset.preset().encoding()
    };
    if cfg.preset != spec.preset
        || cfg.swimmers != spec.swimmers
        || cfg.algo() != spec.algo
        || cfg.train.env.encoding != want_encoding
    {
        bail!(
            "{} holds a {} run of {} swimmers ({}, encoding {}), not the {} run of {} swimmers \
             with encoding {} that this table needs",
            dir.display(),
            cfg.preset,
            cfg.swimmers,
            cfg.algo(),
            cfg.train.env.encoding.name(),
            spec.preset,
            spec.swimmers,
            want_encoding.name()
        );
    }
    Ok((ck, trained))
}

/// A run's policy and its evaluation environment, checked to reset the same episodes
/// as the cell's reference environment.
fn policy_of(
    ck: &Checkpoint,
    reference: &EnvConfig,
) -> Result<(OwnedPolicy, EnvConfig, Option<f32>)> {
    let owned = owned_policy(&ck.trainer)?;
    owned.as_ref().map_err(not_a_controller_policy)?;
    let (env, half_width) = eval::eval_env(&ck.config)?;
    if env.params != reference.params
        || env.target != reference.target
        || env.world != reference.world
    {
        bail!(
            "run {} was trained in another environment (physics, target or world) than the \
             preset's; the speed table compares policies on the preset's episodes",
            ck.config.name
        );
    }
    Ok((owned, env, half_width))
}

/// Runs `controller` through episode `seed` of `env`.
fn run_controller(
    controller: &dyn Controller,
    env: EnvConfig,
    half_width: Option<f32>,
    seed: u64,
) -> Result<Outcome> {
    let mut e = SwarmEnv::new(env)?;
    if let Some(w) = half_width {
        e.set_target_half_width(w)?;
    }
    let r = rollout(controller, &mut e, seed, &mut [])?;
    Ok(Outcome {
        steps: r.steps,
        absorbed: r.absorbed,
        all_in: r.all_absorbed,
    })
}

/// One episode under every method.
fn run_episode(
    cell: &SpeedCell,
    policies: &CellPolicies,
    planner: &Planner,
    seed: u64,
) -> Result<EpisodeResult> {
    let (env, half_width) = reference_env(cell)?;
    let mut e = SwarmEnv::new(env)?;
    if let Some(w) = half_width {
        e.set_target_half_width(w)?;
    }
    e.reset(Some(seed))?;
    let bound = lower_bound(e.state(), &env.params);
    // The planner steers the true state; the environment's camera is ideal in these presets.
    let start = Instant::now();
    let steered = planner.steer(&mut e)?;
    let planner_seconds = start.elapsed().as_secs_f64();
    let planned = Outcome {
        steps: steered.steps,
        absorbed: steered.absorbed,
        all_in: steered.all_in,
    };
    let baseline = run_controller(&Baseline::from_params(&env.params), env, half_width, seed)?;
    let policy = |p: &(OwnedPolicy, EnvConfig, Option<f32>)| -> Result<Outcome> {
        let r: PolicyRef<'_> = p.0.as_ref().map_err(not_a_controller_policy)?;
        run_controller(&r, p.1, p.2, seed)
    };
    Ok(EpisodeResult {
        by_method: [
            Outcome {
                steps: bound,
                absorbed: cell.swimmers as u32,
                all_in: true,
            },
            planned,
            baseline,
            policy(&policies.paper)?,
            policy(&policies.best)?,
        ],
        planner_control_steps: steered.control_steps,
        planner_sim_steps: steered.sim_steps,
        planner_max_sim_steps: steered.max_sim_steps,
        planner_seconds,
    })
}

/// Runs the comparison and writes every output; returns the path of `speed.md`.
pub fn speed(opts: &SpeedOptions) -> Result<PathBuf> {
    if opts.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    if opts.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let planner_check = Planner::new(opts.planner, sim::Params::default())
        .map_err(|e| anyhow!("bad planner settings: {e}"))?;
    let cells: Vec<SpeedCell> = CELLS
        .iter()
        .filter(|c| {
            opts.only
                .as_ref()
                .is_none_or(|o| format!("{}-n{}", c.preset, c.swimmers).contains(o.as_str()))
        })
        .copied()
        .collect();
    if cells.is_empty() {
        bail!("--only {:?} matches no cell", opts.only);
    }
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create the output folder {}", opts.out.display()))?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs)
        .thread_name(|i| format!("speed-{i}"))
        .build()
        .context("cannot start the threads")?;

    // 1. The runs: reuse, continue or train (the distilled ones are only read).
    let distilled = opts.best_distilled.as_deref();
    let runs: Vec<(usize, bool)> = (0..cells.len())
        .flat_map(|c| [(c, false), (c, true)])
        .filter(|&(_, ego)| !ego || distilled.is_none())
        .collect();
    let trained = AtomicU64::new(0);
    let checkpoints: Vec<Result<Checkpoint>> = pool.install(|| {
        runs.par_iter()
            .map(|&(c, ego)| {
                let cell = &cells[c];
                let root = if ego { best_dir(opts) } else { paper_dir(opts) };
                let dir = root.join(cell.run_name(1));
                let (ck, did) = ensure_run(&dir, &spec(cell, ego, opts.train_steps), ego)?;
                if did {
                    trained.fetch_add(1, Ordering::SeqCst);
                    eprintln!("trained {} ({:.0} s)", dir.display(), ck.train_seconds);
                }
                Ok(ck)
            })
            .collect()
    });
    let mut policies = Vec::with_capacity(cells.len());
    let mut cks = checkpoints.into_iter();
    let mut family: Option<DistilledFamily> = None;
    for cell in &cells {
        let (reference, _) = reference_env(cell)?;
        let paper = cks
            .next()
            .ok_or_else(|| anyhow!("internal: a run is missing"))??;
        let best = match distilled {
            Some(root) => {
                let (ck, f) = distilled_run(root, cell)?;
                match family {
                    Some(first) if first != f => bail!(
                        "the distilled runs in {} are not one family: {} has encoding {} and \
                         `{}`, an earlier cell {} and `{}`",
                        root.display(),
                        cell.run_name(1),
                        f.encoding.name(),
                        f.options(),
                        first.encoding.name(),
                        first.options()
                    ),
                    _ => family = Some(f),
                }
                ck
            }
            None => cks
                .next()
                .ok_or_else(|| anyhow!("internal: a run is missing"))??,
        };
        policies.push(CellPolicies {
            paper: policy_of(&paper, &reference)?,
            best: policy_of(&best, &reference)?,
        });
    }

    // 2. Every episode of every cell under every method.
    let jobs: Vec<(usize, u32)> = (0..cells.len())
        .flat_map(|c| (0..opts.episodes).map(move |k| (c, k)))
        .collect();
    let started = Instant::now();
    let results: Vec<Result<EpisodeResult>> = pool.install(|| {
        jobs.par_iter()
            .map(|&(c, k)| {
                let cell = &cells[c];
                let (env, _) = reference_env(cell)?;
                let planner = Planner::new(*planner_check.config(), env.params)
                    .map_err(|e| anyhow!("bad planner settings: {e}"))?;
                let seed = episode_seed(opts.seed, k);
                run_episode(cell, &policies[c], &planner, seed).with_context(|| {
                    format!(
                        "{}-n{} episode {k} (seed {seed})",
                        cell.preset, cell.swimmers
                    )
                })
            })
            .collect()
    });
    let eval_seconds = started.elapsed().as_secs_f64();
    let results: Vec<EpisodeResult> = results.into_iter().collect::<Result<_>>()?;
    let best = match (distilled, family) {
        (Some(root), Some(f)) => format!(
            "the planner distilled into an `--encoding {}` actor (`trainer distill {}`, \
             no RL fine-tuning; runs `{}/<name>{DISTILLED_SUFFIX}`), seed 1",
            f.encoding.name(),
            f.options(),
            root.display()
        ),
        _ => "`--encoding ego`, seed 1".to_string(),
    };
    write_outputs(
        opts,
        &cells,
        &results,
        eval_seconds,
        trained.load(Ordering::SeqCst),
        &best,
    )
}

/// Mean steps and share of all-in episodes of `outcomes`.
fn summarise(outcomes: &[Outcome]) -> (f64, f64) {
    let n = outcomes.len().max(1) as f64;
    (
        outcomes.iter().map(|o| o.steps as f64).sum::<f64>() / n,
        outcomes.iter().filter(|o| o.all_in).count() as f64 / n,
    )
}

fn write_outputs(
    opts: &SpeedOptions,
    cells: &[SpeedCell],
    results: &[EpisodeResult],
    eval_seconds: f64,
    trained: u64,
    best: &str,
) -> Result<PathBuf> {
    let per_cell = opts.episodes as usize;
    let mut rows = Vec::new();
    let mut episode_rows = Vec::new();
    let mut summary: Vec<[(f64, f64); 5]> = Vec::new();
    for (c, cell) in cells.iter().enumerate() {
        let eps = &results[c * per_cell..(c + 1) * per_cell];
        let mut cols = [(0.0, 0.0); 5];
        for (m, method) in Method::ALL.iter().enumerate() {
            let outcomes: Vec<Outcome> = eps.iter().map(|e| e.by_method[m]).collect();
            let (steps, all_in) = summarise(&outcomes);
            cols[m] = (steps, all_in);
            rows.push(SpeedRow {
                preset: cell.preset.to_string(),
                swimmers: cell.swimmers,
                method: method.name().into(),
                all_in,
                steps,
            });
            for (k, o) in outcomes.iter().enumerate() {
                episode_rows.push(EpisodeRow {
                    preset: cell.preset.to_string(),
                    swimmers: cell.swimmers,
                    method: method.name().into(),
                    episode: k as u32,
                    reset_seed: episode_seed(opts.seed, k as u32),
                    steps: o.steps,
                    absorbed: o.absorbed,
                    all_in: o.all_in,
                });
            }
        }
        summary.push(cols);
    }
    let csv = to_csv(&rows).context("cannot encode speed.csv")?;
    write_atomic(&opts.out.join("speed.csv"), csv.as_bytes())?;
    let csv = to_csv(&episode_rows).context("cannot encode episodes.csv")?;
    write_atomic(&opts.out.join("episodes.csv"), csv.as_bytes())?;

    let control: u64 = results.iter().map(|r| r.planner_control_steps).sum();
    let sim_steps: u64 = results.iter().map(|r| r.planner_sim_steps).sum();
    let max_sim = results
        .iter()
        .map(|r| r.planner_max_sim_steps)
        .max()
        .unwrap_or(0);
    let planner_secs: f64 = results.iter().map(|r| r.planner_seconds).sum();
    let p = &opts.planner;
    let mut md = String::new();
    let _ = writeln!(md, "# Fastest delivery\n");
    let _ = writeln!(
        md,
        "Produced by `trainer speed --out {}{}{}` ({} evaluation episodes per cell, evaluation seed {}: \
         episode k is reset with 1_000_000 + {} * 10_000 + k, as `trainer eval`; env-2-omc at the \
         curriculum's final half-width). Steps: the mean over the episodes of the steps until every \
         swimmer is in; an episode that does not deliver every swimmer counts with its length (500 when \
         truncated); all-in: the share of episodes with every swimmer in. lower bound: \
         ceil(max_i (|p_i - c| - r) / (v dt)) at reset. planner: at every step, at most {} \
         candidates (the baseline's angle, a fan of +-{} x {} rad around it, the straight-in angles of \
         the {} free swimmers farthest out), each held {} step(s) on a copy of the state (the baseline's \
         angle also held 1 step) and then steered by the baseline for up to {} steps, scored by the \
         steps taken, plus max remaining distance / (v dt) + {} x mean remaining distance / (v dt) if \
         swimmers remain; the first step of the cheapest is applied (`trainer/src/plan.rs`). paper: the preset's own settings, seed 1; best: {best} \
         (RPO for env-2-omc, PPO otherwise). Per-episode figures: `episodes.csv`.\n",
        opts.out.display(),
        opts.best_distilled
            .as_ref()
            .map(|d| format!(" --best-distilled {}", d.display()))
            .unwrap_or_default(),
        opts.only.as_ref().map(|o| format!(" --only {o}")).unwrap_or_default(),
        opts.episodes,
        opts.seed,
        opts.seed,
        p.max_candidates(),
        p.fan,
        p.fan_step,
        p.straight_in,
        p.hold,
        p.horizon,
        p.sum_weight,
    );
    let _ = writeln!(
        md,
        "Planner compute: at most {} simulator steps per control step by construction; measured \
         {:.0} on average and {} at most, {:.2} ms of wall time per control step on average \
         ({} control steps; {} threads on {} cores, a loaded machine reads slower). This \
         evaluation took {:.0} s{}.\n",
        p.max_sim_steps(),
        sim_steps as f64 / control.max(1) as f64,
        max_sim,
        1e3 * planner_secs / control.max(1) as f64,
        control,
        opts.jobs,
        std::thread::available_parallelism().map_or(1, |n| n.get()),
        eval_seconds,
        if trained > 0 {
            format!(", after training {trained} run(s)")
        } else {
            String::new()
        },
    );
    let _ = writeln!(
        md,
        "| preset | N | lower bound | planner | baseline | paper | best | best / baseline | best / planner |"
    );
    let _ = writeln!(
        md,
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    for (cell, cols) in cells.iter().zip(&summary) {
        let f = |(steps, all_in): (f64, f64)| format!("{steps:.1} ({:.0}%)", 100.0 * all_in);
        let _ = writeln!(
            md,
            "| {} | {} | {:.1} | {} | {} | {} | {} | {:.2} | {:.2} |",
            cell.preset,
            cell.swimmers,
            cols[0].0,
            f(cols[1]),
            f(cols[2]),
            f(cols[3]),
            f(cols[4]),
            cols[4].0 / cols[2].0,
            cols[4].0 / cols[1].0,
        );
    }
    let _ = writeln!(
        md,
        "\nEach cell: mean steps (all-in). \n\n![mean steps against swimmers](speed.png)"
    );
    let md_path = opts.out.join("speed.md");
    write_atomic(&md_path, md.as_bytes())?;

    let presets: Vec<PresetName> = cells.iter().fold(Vec::new(), |mut v, c| {
        if !v.contains(&c.preset) {
            v.push(c.preset);
        }
        v
    });
    let panels: Vec<Panel> = presets
        .iter()
        .map(|&preset| Panel {
            title: preset.to_string(),
            x_label: "swimmers".into(),
            y_label: "mean steps to deliver all".into(),
            series: Method::ALL
                .iter()
                .enumerate()
                .map(|(m, method)| Series {
                    label: method.name().into(),
                    points: cells
                        .iter()
                        .zip(&summary)
                        .filter(|(c, _)| c.preset == preset)
                        .map(|(c, cols)| (c.swimmers as f64, cols[m].0))
                        .collect(),
                })
                .collect(),
        })
        .collect();
    plots::figure(
        &opts.out.join("speed.png"),
        "fastest delivery: mean steps until every swimmer is in",
        &panels,
        panels.len(),
    )?;
    Ok(md_path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_and_algorithms_follow_table_1() {
        assert_eq!(CELLS[11].run_name(1), "env-2-omc-n25-rpo-s1");
        assert_eq!(CELLS[6].run_name(3), "env-2-n16-ppo-s3");
        let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
        assert_eq!(
            names,
            ["lower_bound", "planner", "baseline", "paper", "best"]
        );
    }

    /// A small distilled run is read with its family; a missing cell and a run under
    /// another cell's name are errors that say what is wrong.
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "slow in a debug build; run cargo test --release"
    )]
    fn distilled_runs_are_found_and_checked() {
        use super::super::distill::{distill, DistillOptions};
        let c4 = cell(PresetName::Env0, 4);
        let mut spec = spec(&c4, false, 2048);
        spec.options.env.encoding = Some(EncodingName::EgoSorted);
        spec.options.eval_episodes = 2;
        let root = std::env::temp_dir().join(format!("speed-distilled-{}", std::process::id()));
        let dir = root.join(format!("{}{DISTILLED_SUFFIX}", c4.run_name(1)));
        let opts = DistillOptions {
            round_episodes: 2,
            fit_minibatch: 32,
            ..DistillOptions::small(dir.clone())
        };
        distill(&spec, &opts).unwrap();
        let (ck, family) = distilled_run(&root, &c4).unwrap();
        assert_eq!(ck.config.name, "env-0-n4-ppo-s1");
        assert_eq!(
            family,
            DistilledFamily {
                encoding: sim::obs::Encoding::EgoSorted,
                rounds: 1,
                planner: Some(PlannerConfig::DEFAULT),
                steer_noise: 0.0,
                rollout: "",
            }
        );
        assert_eq!(family.options(), "--rounds 1");
        let other = DistilledFamily {
            rounds: 10,
            planner: Some(PlannerConfig {
                straight_in: 0,
                hold: 3,
                ..PlannerConfig::DEFAULT
            }),
            steer_noise: 0.2,
            rollout: "--rollout-under RUN",
            ..family
        };
        assert_eq!(
            other.options(),
            "--rounds 10 --hold 3 --straight-in 0 --steer-noise 0.2 --rollout-under RUN"
        );
        let c9 = cell(PresetName::Env0, 9);
        let missing = distilled_run(&root, &c9).unwrap_err().to_string();
        assert!(
            missing.contains("no distilled run of env-0-n9-ppo-s1"),
            "{missing}"
        );
        assert!(missing.contains("scripts/distill.sh"), "{missing}");
        // The 4-swimmer run under the 9-swimmer name.
        let wrong = root.join(format!("{}{DISTILLED_SUFFIX}", c9.run_name(1)));
        std::fs::create_dir_all(&wrong).unwrap();
        for f in std::fs::read_dir(&dir).unwrap() {
            let f = f.unwrap().path();
            std::fs::copy(&f, wrong.join(f.file_name().unwrap())).unwrap();
        }
        let err = format!("{:#}", distilled_run(&root, &c9).unwrap_err());
        assert!(err.contains("not the env-0-n9-ppo-s1 one"), "{err}");
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn the_reference_env_is_the_final_curriculum() {
        let (_, w) = reference_env(&cell(PresetName::Env2Omc, 16)).unwrap();
        assert_eq!(w, Some(100.0));
        let (_, w) = reference_env(&cell(PresetName::Env2, 16)).unwrap();
        assert_eq!(w, None);
    }
}
