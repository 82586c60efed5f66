//! A training run on disk: its configuration, metrics, checkpoints, and the loop that
//! drives [`Trainer`] with a progress bar.
//!
//! # Run directory
//!
//! | file | what |
//! | --- | --- |
//! | `config.json` | [`RunConfig`]: everything needed to reproduce the run, with the trainer's version |
//! | `checkpoint.bin` | [`Checkpoint`] (see [`crate::rundir::checkpoint`] for the format): trainer state, config, every metrics row |
//! | `metrics.csv` | one row per iteration ([`IterationRow`]) |
//! | `episodes.csv` | one row per finished training episode ([`EpisodeRow`]) |
//! | `policy.rs` | the exported controller (written at the end of the run) |
//! | `eval.json` | written by `trainer eval` |
//!
//! Every file is written atomically. The metrics files are rewritten from the rows the
//! checkpoint holds each time a checkpoint is written, and again when a run resumes, so
//! they always agree with the checkpoint and a killed run never leaves half a file.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize};
use sim::{Curriculum, Preset, Target, TargetRule};

use crate::algo::config::{Algo, AlgoConfig, RpoConfig, TrainConfig};
use crate::algo::error::TrainError;
use crate::algo::trainer::{IterationStats, Trainer};
use crate::cli::TrainArgs;
use crate::rundir::checkpoint::{self, write_atomic, write_replace_fast};

/// File name of the checkpoint in a run directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.bin";
/// File name of the configuration in a run directory.
pub const CONFIG_FILE: &str = "config.json";
/// File name of the per-iteration metrics.
pub const METRICS_FILE: &str = "metrics.csv";
/// File name of the per-episode metrics.
pub const EPISODES_FILE: &str = "episodes.csv";
/// File name of the exported controller written at the end of a run.
pub const POLICY_FILE: &str = "policy.rs";

/// Episodes in the smoothed training return (the paper's figure).
pub const RETURN_WINDOW: usize = 100;

/// Everything that defines a run, stored in `config.json` and in every checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Version of the trainer that started the run.
    pub trainer_version: String,
    /// Checkpoint format version ([`checkpoint::FORMAT_VERSION`]).
    pub checkpoint_format: u32,
    /// Run name (the default directory name).
    pub name: String,
    /// The `sim` preset the run started from.
    pub preset: String,
    /// Number of swimmers.
    pub swimmers: usize,
    /// Checkpoint every this many iterations.
    pub checkpoint_every: u64,
    /// Evaluation episodes for the exported controller at the end.
    pub eval_episodes: u32,
    /// Algorithm, hyperparameters (seed included), environment and curriculum.
    pub train: TrainConfig,
}

impl RunConfig {
    /// The preset, parsed.
    pub fn preset(&self) -> Result<Preset> {
        Preset::from_name(&self.preset)
            .with_context(|| format!("unknown preset `{}` in the run's config", self.preset))
    }

    /// The algorithm.
    pub fn algo(&self) -> Algo {
        self.train.algo.algo()
    }

    /// The run's seed.
    pub fn seed(&self) -> u64 {
        self.train.algo.ppo().seed
    }
}

/// One row of `metrics.csv`: what one iteration did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationRow {
    /// Iteration (from 1).
    pub iteration: u64,
    /// Environment steps after it.
    pub global_step: u64,
    /// Episodes finished so far (all environments).
    pub episodes_total: u64,
    /// Episodes finished in this iteration.
    pub episodes: u32,
    /// Mean return of the episodes of this iteration (NaN when none; written empty).
    pub mean_return: f32,
    /// Mean length of the episodes of this iteration (NaN when none).
    pub mean_length: f32,
    /// Mean return of the last 100 finished episodes (NaN before the first).
    pub return_last100: f32,
    /// Learning rate used.
    pub learning_rate: f64,
    /// Clipped surrogate loss (last minibatch).
    pub policy_loss: f32,
    /// Value loss (last minibatch).
    pub value_loss: f32,
    /// Entropy.
    pub entropy: f32,
    /// `mean(-log ratio)`.
    pub old_approx_kl: f32,
    /// `mean((ratio - 1) - log ratio)`.
    pub approx_kl: f32,
    /// Clip fraction.
    pub clipfrac: f32,
    /// Explained variance of the value function.
    pub explained_variance: f64,
    /// Steps per second of the iteration.
    pub steps_per_second: f64,
}

/// One row of `episodes.csv`: a finished training episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Episodes finished before this one (from 0).
    pub episode: u64,
    /// Environment steps when it ended.
    pub global_step: u64,
    /// Iteration in which it ended.
    pub iteration: u64,
    /// Parallel environment that ran it.
    pub env: usize,
    /// Undiscounted return: swimmers absorbed.
    pub ret: f32,
    /// Steps.
    pub length: u32,
}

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
    /// Mean return of the last [`RETURN_WINDOW`] finished episodes (NaN before any).
    pub fn return_last100(&self) -> f32 {
        last_mean(&self.episodes)
    }

    /// Loads `dir/checkpoint.bin` and checks that the policy fits the configuration and
    /// acts as it did when saved ([`Checkpoint::probe`]).
    pub fn load(dir: &Path) -> Result<Checkpoint> {
        let path = dir.join(CHECKPOINT_FILE);
        let (ck, probe): (Checkpoint, Vec<u32>) = checkpoint::load(&path)?;
        ck.trainer
            .check_consistency()
            .with_context(|| format!("{} holds an inconsistent trainer state", path.display()))?;
        ck.check_shapes()?;
        if probe.is_empty() || ck.probe() != probe {
            bail!(
                "{} was written by an incompatible trainer build: its policy no longer gives the actions \
                 recorded at save time (the trainer's state layout or the controller's forward pass changed \
                 since); retrain, or use the trainer that wrote it",
                path.display()
            );
        }
        Ok(ck)
    }

    /// Bits of the policy's raw mean (the controller's forward pass) on a few fixed
    /// observations. Saved with every checkpoint and recomputed on load: a trainer whose
    /// state layout changed since (postcard is not self-describing) decodes weights
    /// that act differently, and is refused instead of silently using them.
    pub fn probe(&self) -> Vec<u32> {
        let Ok(owned) =
            crate::commands::export::OwnedPolicy::from_trainer(&self.trainer, &self.config)
        else {
            return Vec::new();
        };
        let Ok(policy) = owned.as_ref() else {
            return Vec::new();
        };
        let n = policy.obs_len();
        let mut lcg = 0x9e37_79b9_7f4a_7c15u64;
        let mut obs = vec![0.0f32; n];
        (0..8)
            .map(|_| {
                for o in obs.iter_mut() {
                    lcg = lcg
                        .wrapping_mul(6_364_136_223_846_793_005)
                        .wrapping_add(1_442_695_040_888_963_407);
                    *o = ((lcg >> 40) as f32 / (1u64 << 24) as f32) * 200.0 - 100.0;
                }
                policy.mean(&obs).map_or(u32::MAX, f32::to_bits)
            })
            .collect()
    }

    /// The policy's input and the configuration agree (preset encoding, swimmers).
    pub fn check_shapes(&self) -> Result<()> {
        let cfg = &self.config;
        cfg.preset()?;
        let env = &cfg.train.env;
        if env.swimmers != cfg.swimmers {
            bail!(
                "run config says {} swimmers but its environment has {}: the checkpoint does not fit its preset",
                cfg.swimmers,
                env.swimmers
            );
        }
        // The run's own encoding: the preset's, or the one given with --encoding.
        let obs = env.encoding.len(cfg.swimmers);
        let actor = self.trainer.actor();
        if actor.input_len() != obs || actor.output_len() != 1 {
            bail!(
                "the policy takes {} inputs and gives {} outputs, but {} with {} swimmers needs {} inputs and 1 output",
                actor.input_len(),
                actor.output_len(),
                cfg.preset,
                cfg.swimmers,
                obs
            );
        }
        Ok(())
    }
}

fn last_mean(episodes: &[EpisodeRow]) -> f32 {
    let tail = &episodes[episodes.len().saturating_sub(RETURN_WINDOW)..];
    if tail.is_empty() {
        return f32::NAN;
    }
    // f64 sum in episode order: a fixed order, so the figure is reproducible.
    (tail.iter().map(|e| e.ret as f64).sum::<f64>() / tail.len() as f64) as f32
}

/// The default run name: `<preset>-n<swimmers>-<algo>-s<seed>`.
pub fn run_name(preset: &str, swimmers: usize, algo: Algo, seed: u64) -> String {
    format!("{preset}-n{swimmers}-{}-s{seed}", algo.name())
}

/// Builds and validates the run's configuration from the command line. Every range is
/// checked here (the trainer and the simulator are asked too), before any file is written.
pub fn build_config(args: &TrainArgs) -> Result<RunConfig> {
    let preset = Preset::from_name(&args.preset).with_context(|| {
        let names: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
        format!(
            "unknown preset `{}`: expected one of {}",
            args.preset,
            names.join(", ")
        )
    })?;
    if args.swimmers == 0 {
        bail!("--swimmers must be at least 1, got 0");
    }
    if args.swimmers > sim::MAX_SWIMMERS {
        bail!(
            "--swimmers must be at most {}, got {}",
            sim::MAX_SWIMMERS,
            args.swimmers
        );
    }
    if args.checkpoint_every == 0 {
        bail!("--checkpoint-every must be at least 1");
    }
    let algo: Algo = args.algo.into();
    let mut train = TrainConfig::preset(preset, args.swimmers, algo);
    let h = &args.hyper;
    {
        let p = train.algo.ppo_mut();
        p.total_timesteps = args.steps;
        p.seed = args.seed;
        p.learning_rate = h.learning_rate;
        if let Some(n) = h.num_envs {
            p.num_envs = n;
        }
        p.num_steps = h.num_steps;
        p.anneal_lr = h.anneal_lr;
        p.gamma = h.gamma;
        p.gae_lambda = h.gae_lambda;
        p.num_minibatches = h.num_minibatches;
        p.update_epochs = h.update_epochs;
        p.norm_adv = h.norm_adv;
        p.clip_coef = h.clip_coef;
        p.clip_vloss = h.clip_vloss;
        p.ent_coef = h.ent_coef;
        p.vf_coef = h.vf_coef;
        p.max_grad_norm = h.max_grad_norm;
        p.target_kl = h.target_kl;
    }
    match &mut train.algo {
        AlgoConfig::Rpo(r) => r.rpo_alpha = h.rpo_alpha,
        AlgoConfig::Ppo(_) => {
            if h.rpo_alpha != RpoConfig::default().rpo_alpha {
                bail!("--rpo-alpha applies to --algo rpo only");
            }
        }
    }
    if !(h.shaping >= 0.0) {
        bail!("--shaping must be non-negative, got {}", h.shaping);
    }
    train.shaping = h.shaping;
    if let Some(name) = &args.encoding {
        train.env.encoding = sim::obs::Encoding::from_name(name).ok_or_else(|| {
            anyhow::anyhow!(
                "unknown encoding `{name}`: use one of {}",
                sim::obs::Encoding::ALL.map(|e| e.name()).join(", ")
            )
        })?;
    }
    let ph = &args.physics;
    let params = &mut train.env.params;
    params.spacing = ph.spacing;
    params.speed = ph.speed;
    params.dt = ph.dt;
    params.hyd_coeff = ph.hyd_coeff;
    params.rho_cap = ph.rho_cap;
    params.max_distance = ph.max_distance;
    params.max_steps = ph.max_steps;

    let t = &args.target;
    match &mut train.env.target {
        TargetRule::Fixed(target) => {
            let random = [
                ("--half-width", t.half_width),
                ("--r-min", t.r_min),
                ("--r-max", t.r_max),
            ];
            if let Some((flag, _)) = random.iter().find(|(_, v)| v.is_some()) {
                bail!("{flag} applies to random-target presets; {} has a fixed target (use --target-x/-y/-r)", preset.name());
            }
            *target = Target {
                x: t.target_x.unwrap_or(target.x),
                y: t.target_y.unwrap_or(target.y),
                r: t.target_r.unwrap_or(target.r),
            };
            if target.r <= 0.0 {
                bail!("--target-r must be positive, got {}", target.r);
            }
        }
        TargetRule::Random {
            half_width,
            r_min,
            r_max,
        } => {
            let fixed = [
                ("--target-x", t.target_x),
                ("--target-y", t.target_y),
                ("--target-r", t.target_r),
            ];
            if let Some((flag, _)) = fixed.iter().find(|(_, v)| v.is_some()) {
                bail!("{flag} applies to fixed-target presets; {} draws a random target (use --half-width/--r-min/--r-max)", preset.name());
            }
            *r_min = t.r_min.unwrap_or(*r_min);
            *r_max = t.r_max.unwrap_or(*r_max);
            if *r_min <= 0.0 {
                bail!("--r-min must be positive, got {r_min}");
            }
            if *r_max < *r_min {
                bail!("--r-max ({r_max}) must be at least --r-min ({r_min})");
            }
            if let Some(w) = t.half_width {
                if train.curriculum.is_some() {
                    bail!(
                        "--half-width is set by the curriculum in {}; use --d-s/--d-f/--t-d",
                        preset.name()
                    );
                }
                *half_width = w;
            }
        }
    }
    match &mut train.curriculum {
        Some(c) => {
            *c = Curriculum {
                d_s: t.d_s.unwrap_or(c.d_s),
                d_f: t.d_f.unwrap_or(c.d_f),
                t_d: t.t_d.unwrap_or(c.t_d),
            };
            c.validate().context("bad curriculum")?;
            if let TargetRule::Random { half_width, .. } = &mut train.env.target {
                *half_width = c.half_width(0);
            }
        }
        None => {
            let cur = [("--d-s", t.d_s), ("--d-f", t.d_f), ("--t-d", t.t_d)];
            if let Some((flag, _)) = cur.iter().find(|(_, v)| v.is_some()) {
                bail!("{flag} applies to the curriculum preset env-2-omc only");
            }
        }
    }
    train
        .env
        .validate()
        .context("bad environment configuration")?;
    // The trainer's own checks (hyperparameter ranges, a fixed target over a swimmer).
    Trainer::new(train.clone()).context("bad training configuration")?;
    let name = run_name(preset.name(), args.swimmers, algo, args.seed);
    Ok(RunConfig {
        trainer_version: env!("CARGO_PKG_VERSION").to_string(),
        checkpoint_format: checkpoint::FORMAT_VERSION,
        name,
        preset: preset.name().to_string(),
        swimmers: args.swimmers,
        checkpoint_every: args.checkpoint_every,
        eval_episodes: args.eval_episodes,
        train,
    })
}

/// How a `train` invocation ended.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// The run directory.
    pub dir: PathBuf,
    /// True when every iteration is done (false after `--stop-after`).
    pub complete: bool,
    /// Iterations done in this invocation.
    pub iterations: u64,
    /// Environment steps done in this invocation.
    pub steps: u64,
    /// Mean return of the last 100 training episodes.
    pub return_last100: f32,
    /// Wall time of this invocation.
    pub wall: Duration,
    /// Time spent writing checkpoints and metrics in this invocation.
    pub checkpoint_time: Duration,
    /// Checkpoints written in this invocation.
    pub checkpoints: u64,
    /// The exported controller file (complete runs only).
    pub policy_file: Option<PathBuf>,
}

fn csv_f32(out: &mut String, v: f32) {
    if v.is_finite() {
        let _ = write!(out, "{v}");
    }
}

fn csv_f64(out: &mut String, v: f64) {
    if v.is_finite() {
        let _ = write!(out, "{v}");
    }
}

/// The text of `metrics.csv`.
pub fn metrics_csv(rows: &[IterationRow]) -> String {
    let mut s = String::from(
        "iteration,global_step,episodes_total,episodes,mean_return,mean_length,return_last100,\
         learning_rate,policy_loss,value_loss,entropy,old_approx_kl,approx_kl,clipfrac,\
         explained_variance,steps_per_second\n",
    );
    for r in rows {
        let _ = write!(
            s,
            "{},{},{},{},",
            r.iteration, r.global_step, r.episodes_total, r.episodes
        );
        for v in [r.mean_return, r.mean_length, r.return_last100] {
            csv_f32(&mut s, v);
            s.push(',');
        }
        csv_f64(&mut s, r.learning_rate);
        s.push(',');
        for v in [
            r.policy_loss,
            r.value_loss,
            r.entropy,
            r.old_approx_kl,
            r.approx_kl,
            r.clipfrac,
        ] {
            csv_f32(&mut s, v);
            s.push(',');
        }
        csv_f64(&mut s, r.explained_variance);
        s.push(',');
        let _ = writeln!(s, "{:.1}", r.steps_per_second);
    }
    s
}

/// The text of `episodes.csv`.
pub fn episodes_csv(rows: &[EpisodeRow]) -> String {
    let mut s = String::from("episode,global_step,iteration,env,return,length\n");
    for e in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{}",
            e.episode, e.global_step, e.iteration, e.env, e.ret, e.length
        );
    }
    s
}

/// Writes the checkpoint, then the metrics files from its rows, each atomically.
pub fn save_checkpoint(dir: &Path, ck: &Checkpoint) -> Result<()> {
    checkpoint::save(&dir.join(CHECKPOINT_FILE), &(ck, ck.probe()))?;
    write_metrics(dir, ck)
}

/// Rewrites `metrics.csv` and `episodes.csv` from the checkpoint's rows.
pub fn write_metrics(dir: &Path, ck: &Checkpoint) -> Result<()> {
    write_replace_fast(
        &dir.join(METRICS_FILE),
        metrics_csv(&ck.iterations).as_bytes(),
    )?;
    write_replace_fast(
        &dir.join(EPISODES_FILE),
        episodes_csv(&ck.episodes).as_bytes(),
    )
}

fn iteration_row(
    stats: &IterationStats,
    episodes: &[EpisodeRow],
    episodes_total: u64,
) -> IterationRow {
    let new = &episodes[episodes.len() - stats.episodes.len()..];
    let mean = |f: &dyn Fn(&EpisodeRow) -> f64| {
        if new.is_empty() {
            f32::NAN
        } else {
            (new.iter().map(f).sum::<f64>() / new.len() as f64) as f32
        }
    };
    IterationRow {
        iteration: stats.iteration,
        global_step: stats.global_step,
        episodes_total,
        episodes: stats.episodes.len() as u32,
        mean_return: mean(&|e| e.ret as f64),
        mean_length: mean(&|e| e.length as f64),
        return_last100: last_mean(episodes),
        learning_rate: stats.learning_rate,
        policy_loss: stats.policy_loss,
        value_loss: stats.value_loss,
        entropy: stats.entropy,
        old_approx_kl: stats.old_approx_kl,
        approx_kl: stats.approx_kl,
        clipfrac: stats.clipfrac,
        explained_variance: stats.explained_variance,
        steps_per_second: stats.steps_per_second,
    }
}

fn progress_bar(total: u64, position: u64, hidden: bool) -> ProgressBar {
    let target = if hidden {
        ProgressDrawTarget::hidden()
    } else {
        ProgressDrawTarget::stderr()
    };
    let pb = ProgressBar::with_draw_target(Some(total), target);
    let style = ProgressStyle::with_template(
        "{spinner} [{elapsed_precise}] {wide_bar} {human_pos}/{human_len} steps, {rate} steps/s, {msg}, ETA {eta}",
    )
    .unwrap_or_else(|_| ProgressStyle::default_bar())
    .with_key("rate", |state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
        let _ = write!(w, "{:.0}", state.per_sec());
    });
    pb.set_style(style);
    pb.set_position(position);
    pb.reset_eta();
    pb
}

fn progress_message(ck: &Checkpoint) -> String {
    let r = ck.return_last100();
    let ret = if r.is_finite() {
        format!("{r:.2}")
    } else {
        "-".into()
    };
    format!("{} episodes, return(100) {ret}", ck.episodes.len())
}

/// Is there a run in `dir` already?
fn holds_run(dir: &Path) -> bool {
    dir.join(CHECKPOINT_FILE).exists() || dir.join(CONFIG_FILE).exists()
}

/// `trainer train`: a new run, or `--resume` of a stopped one.
pub fn train(args: &TrainArgs) -> Result<TrainOutcome> {
    let (dir, mut ck) = match &args.resume {
        Some(dir) => {
            let ck = Checkpoint::load(dir)
                .with_context(|| format!("cannot resume the run in {}", dir.display()))?;
            // The metrics files may be ahead of the checkpoint if the run was killed
            // between a checkpoint and the metrics rewrite: make them agree.
            write_metrics(dir, &ck)?;
            crate::rundir::checkpoint::remove_stale_temporaries(dir)?;
            (dir.clone(), ck)
        }
        None => {
            let config = build_config(args)?;
            let dir = args
                .out
                .clone()
                .unwrap_or_else(|| Path::new("runs").join(&config.name));
            if holds_run(&dir) && !args.force {
                bail!(
                    "{} already holds a run: continue it with `train --resume {}`, or pass --force to replace it",
                    dir.display(),
                    dir.display()
                );
            }
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create run directory {}", dir.display()))?;
            if args.force {
                crate::rundir::checkpoint::remove_stale_temporaries(&dir)?;
                // Files of the replaced run that this one would only write at its end.
                for f in [POLICY_FILE, crate::commands::eval::EVAL_FILE] {
                    let p = dir.join(f);
                    if p.exists() {
                        std::fs::remove_file(&p)
                            .with_context(|| format!("cannot remove {}", p.display()))?;
                    }
                }
            }
            let json =
                serde_json::to_string_pretty(&config).context("cannot encode config.json")?;
            write_atomic(&dir.join(CONFIG_FILE), json.as_bytes())?;
            let trainer = Trainer::new(config.train.clone()).context("cannot start the trainer")?;
            let ck = Checkpoint {
                config,
                trainer,
                iterations: Vec::new(),
                episodes: Vec::new(),
                train_seconds: 0.0,
            };
            save_checkpoint(&dir, &ck)?;
            (dir, ck)
        }
    };
    let every = if args.resume.is_some() {
        ck.config.checkpoint_every
    } else {
        args.checkpoint_every
    };
    let total = ck.trainer.num_iterations();
    let total_steps = total * ck.config.train.algo.ppo().batch_size() as u64;
    let start_step = ck.trainer.global_step();
    let quiet = args.no_progress;
    let pb = progress_bar(total_steps, start_step, quiet);
    pb.set_message(progress_message(&ck));
    if quiet || pb.is_hidden() {
        eprintln!(
            "training {} in {}: iteration {}/{}, {} steps per iteration",
            ck.config.name,
            dir.display(),
            ck.trainer.iteration(),
            total,
            ck.config.train.algo.ppo().batch_size()
        );
    }
    let t0 = Instant::now();
    let mut checkpoint_time = Duration::ZERO;
    let mut checkpoints = 0u64;
    let mut done_here = 0u64;
    let mut since_save = Instant::now();
    let mut failure: Option<TrainError> = None;
    while !ck.trainer.done() {
        if args.stop_after.is_some_and(|n| done_here >= n) {
            break;
        }
        let stats = match ck.trainer.iterate() {
            Ok(s) => s,
            Err(e) => {
                failure = Some(e);
                break;
            }
        };
        done_here += 1;
        for e in &stats.episodes {
            ck.episodes.push(EpisodeRow {
                episode: e.record.index,
                global_step: e.global_step,
                iteration: stats.iteration,
                env: e.record.env,
                ret: e.record.ret,
                length: e.record.length,
            });
        }
        let row = iteration_row(&stats, &ck.episodes, ck.trainer.episodes_finished());
        ck.iterations.push(row);
        pb.set_position(stats.global_step);
        pb.set_message(progress_message(&ck));
        let last = ck.trainer.done() || args.stop_after.is_some_and(|n| done_here >= n);
        if stats.iteration % every == 0 || last {
            ck.train_seconds += since_save.elapsed().as_secs_f64();
            since_save = Instant::now();
            let t = Instant::now();
            save_checkpoint(&dir, &ck)?;
            checkpoint_time += t.elapsed();
            checkpoints += 1;
            if quiet || pb.is_hidden() {
                eprintln!(
                    "iteration {}/{}: {} steps, {}",
                    stats.iteration,
                    total,
                    stats.global_step,
                    progress_message(&ck)
                );
            }
        }
    }
    pb.finish_and_clear();
    if let Some(e) = failure {
        // The trainer restored its state from before the failed iteration: that state
        // is good, so it becomes the checkpoint a resume would start from.
        ck.train_seconds += since_save.elapsed().as_secs_f64();
        save_checkpoint(&dir, &ck)?;
        return Err(anyhow::Error::new(e)).with_context(|| {
            format!(
                "training stopped at iteration {} of {}; the last good state is checkpointed in {}",
                ck.trainer.iteration() + 1,
                total,
                dir.join(CHECKPOINT_FILE).display()
            )
        });
    }
    let complete = ck.trainer.done();
    let policy_file = if complete {
        let out = dir.join(POLICY_FILE);
        let name = ck.config.name.replace('-', "_");
        crate::commands::export::export_checkpoint(&ck, &out, &name, ck.config.eval_episodes, None)
            .context("cannot export the trained controller")?;
        Some(out)
    } else {
        None
    };
    Ok(TrainOutcome {
        dir,
        complete,
        iterations: done_here,
        steps: ck.trainer.global_step() - start_step,
        return_last100: ck.return_last100(),
        wall: t0.elapsed(),
        checkpoint_time,
        checkpoints,
        policy_file,
    })
}

/// The summary printed at the end of `train`.
pub fn summary(o: &TrainOutcome) -> String {
    let secs = o.wall.as_secs_f64();
    let mut s = String::new();
    let state = if o.complete {
        "complete"
    } else {
        "stopped (resume with `train --resume DIR`)"
    };
    let _ = writeln!(s, "run {}: {state}", o.dir.display());
    let ret = if o.return_last100.is_finite() {
        format!("{:.3}", o.return_last100)
    } else {
        "n/a (no episode finished)".into()
    };
    let _ = writeln!(
        s,
        "  training return (mean of the last {RETURN_WINDOW} episodes): {ret}"
    );
    let _ = writeln!(
        s,
        "  {} iterations, {} steps in {:.1} s ({:.0} steps/s)",
        o.iterations,
        o.steps,
        secs,
        o.steps as f64 / secs.max(1e-9)
    );
    let _ = writeln!(
        s,
        "  {} checkpoints in {:.3} s ({:.2}% of the wall time)",
        o.checkpoints,
        o.checkpoint_time.as_secs_f64(),
        100.0 * o.checkpoint_time.as_secs_f64() / secs.max(1e-9)
    );
    if let Some(p) = &o.policy_file {
        let _ = writeln!(s, "  exported controller: {}", p.display());
    }
    s
}
