//! `trainer train`: the loop that drives a [`Trainer`] through its iterations with a
//! progress bar, checkpointing into a run directory ([`crate::rundir`]) as it goes, and
//! exports the controller at the end.
//!
//! Why a loop of its own: the trainer knows nothing of files or terminals, and the run
//! directory nothing of progress; this is where the two meet, so that a run can be
//! stopped (`--stop-after`), killed, or fail, and always leave a good checkpoint.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::algo::config::ObsNorm;
use crate::algo::error::TrainError;
use crate::algo::trainer::Trainer;
use crate::rundir::atomic::{remove_stale_temporaries, write_atomic};
use crate::rundir::checkpoint::Checkpoint;
use crate::rundir::config::{config_json, RunConfig, RunSpec};
use crate::rundir::metrics::{iteration_row, write_metrics, EpisodeRow};
use crate::rundir::{
    holds_run, CHECKPOINT_FILE, CONFIG_FILE, EVAL_FILE, POLICY_FILE, RETURN_WINDOW,
};

/// Where a `train` invocation starts.
#[derive(Debug, Clone)]
pub enum Start {
    /// A new run of `spec` in `out` (default: `runs/<name>`), replacing a run already
    /// there only when `force` is set.
    New {
        /// The run.
        spec: Box<RunSpec>,
        /// Run directory.
        out: Option<PathBuf>,
        /// Replace an existing run.
        force: bool,
    },
    /// Continue the stopped run in this directory with its stored configuration.
    Resume(PathBuf),
}

/// A `train` invocation.
#[derive(Debug, Clone)]
pub struct TrainJob {
    /// New run or resume.
    pub start: Start,
    /// Stop (with a checkpoint) after this many iterations of this invocation.
    pub stop_after: Option<u64>,
    /// Draw the progress bar (else a line per checkpoint on stderr).
    pub progress: bool,
    /// Iterations below this train the critic only
    /// ([`Trainer::iterate_critic_only`]; 0: none).
    pub critic_warmup: u64,
    /// Threads of the run's update ([`Trainer::set_threads`]; any number gives the same
    /// bits).
    pub threads: usize,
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

/// `trainer train`: a new run, or `--resume` of a stopped one.
pub fn train(job: &TrainJob) -> Result<TrainOutcome> {
    let (dir, mut ck) = match &job.start {
        Start::Resume(dir) => {
            let ck = Checkpoint::load(dir)
                .with_context(|| format!("cannot resume the run in {}", dir.display()))?;
            // The metrics files may be ahead of the checkpoint if the run was killed
            // between a checkpoint and the metrics rewrite: make them agree.
            write_metrics(dir, &ck.iterations, &ck.episodes)?;
            remove_stale_temporaries(dir)?;
            (dir.clone(), ck)
        }
        Start::New { spec, out, force } => {
            let config = RunConfig::new(spec)?;
            if config.train.obs_norm == ObsNorm::Frozen {
                bail!(
                    "--obs-norm frozen keeps the observation statistics a run starts with, and a new run starts with none (mean 0, variance 1); it is for a distilled run: `trainer distill ... --obs-norm frozen --out DIR`, then `trainer train --resume DIR`"
                );
            }
            let dir = out
                .clone()
                .unwrap_or_else(|| Path::new("runs").join(&config.name));
            if holds_run(&dir) && !force {
                bail!(
                    "{} already holds a run: continue it with `train --resume {}`, or pass --force to replace it",
                    dir.display(),
                    dir.display()
                );
            }
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create run directory {}", dir.display()))?;
            if *force {
                remove_stale_temporaries(&dir)?;
                // Files of the replaced run that this one would only write at its end.
                for f in [POLICY_FILE, EVAL_FILE] {
                    let p = dir.join(f);
                    if p.exists() {
                        std::fs::remove_file(&p)
                            .with_context(|| format!("cannot remove {}", p.display()))?;
                    }
                }
            }
            let trainer = Trainer::with_hidden(config.train.clone(), spec.options.hidden)
                .context("cannot start the trainer")?;
            let json = config_json(&config, &trainer).context("cannot encode config.json")?;
            write_atomic(&dir.join(CONFIG_FILE), json.as_bytes())?;
            let ck = Checkpoint::fresh(config, trainer);
            ck.save(&dir)?;
            (dir, ck)
        }
    };
    ck.trainer.set_threads(job.threads);
    let every = ck.config.checkpoint_every;
    let total = ck.trainer.num_iterations();
    let total_steps = total * ck.config.train.algo.ppo().batch_size() as u64;
    let start_step = ck.trainer.global_step();
    let quiet = !job.progress;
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
        if job.stop_after.is_some_and(|n| done_here >= n) {
            break;
        }
        let step = if ck.trainer.iteration() < job.critic_warmup {
            ck.trainer.iterate_critic_only()
        } else {
            ck.trainer.iterate()
        };
        let stats = match step {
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
        let last = ck.trainer.done() || job.stop_after.is_some_and(|n| done_here >= n);
        if stats.iteration % every == 0 || last {
            ck.train_seconds += since_save.elapsed().as_secs_f64();
            since_save = Instant::now();
            let t = Instant::now();
            ck.save(&dir)?;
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
        ck.save(&dir)?;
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
        super::export::export_checkpoint(&ck, &out, &name, ck.config.eval_episodes, None)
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
