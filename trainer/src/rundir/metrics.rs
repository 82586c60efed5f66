//! The metrics of a run: one row per iteration (`metrics.csv`) and one per finished
//! training episode (`episodes.csv`). The checkpoint holds every row; the CSV files are
//! rebuilt from it at each checkpoint, so they always agree with it.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use super::atomic::write_replace_fast;
use super::checkpoint::Checkpoint;
use super::{EPISODES_FILE, METRICS_FILE, RETURN_WINDOW};
use crate::algo::trainer::IterationStats;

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

/// Mean return of the last [`RETURN_WINDOW`] episodes (NaN before any).
pub fn last_mean(episodes: &[EpisodeRow]) -> f32 {
    let tail = &episodes[episodes.len().saturating_sub(RETURN_WINDOW)..];
    if tail.is_empty() {
        return f32::NAN;
    }
    // f64 sum in episode order: a fixed order, so the figure is reproducible.
    (tail.iter().map(|e| e.ret as f64).sum::<f64>() / tail.len() as f64) as f32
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

/// The row of an iteration, from its statistics and every episode so far (the
/// iteration's own last).
pub fn iteration_row(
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
