//! A training run on disk: its configuration, checkpoint and metrics, each file written
//! atomically.
//!
//! # Run directory
//!
//! | file | what |
//! | --- | --- |
//! | `config.json` | [`config::RunConfig`]: everything needed to reproduce the run, with the trainer's version |
//! | `checkpoint.bin` | [`checkpoint::Checkpoint`] (see [`container`] for the format): trainer state, config, every metrics row |
//! | `metrics.csv` | one row per iteration ([`metrics::IterationRow`]) |
//! | `episodes.csv` | one row per finished training episode ([`metrics::EpisodeRow`]) |
//! | `policy.rs` | the exported controller (written at the end of the run) |
//! | `eval.json` | written by `trainer eval` |
//!
//! The metrics files are rewritten from the rows the checkpoint holds each time a
//! checkpoint is written, and again when a run resumes, so they always agree with the
//! checkpoint and a killed run never leaves half a file.

use std::path::Path;

pub mod atomic;
pub mod checkpoint;
pub mod config;
pub mod container;
pub mod metrics;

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

/// File name of the evaluation report in a run directory.
pub const EVAL_FILE: &str = "eval.json";

/// Is there a run in `dir` already?
pub fn holds_run(dir: &Path) -> bool {
    dir.join(CHECKPOINT_FILE).exists() || dir.join(CONFIG_FILE).exists()
}
