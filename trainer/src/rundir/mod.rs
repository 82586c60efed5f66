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

use std::path::{Path, PathBuf};

use crate::algo::error::TrainError;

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

/// Why a run directory's file cannot be read or written. Each names the file.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    /// Writing (or renaming into place) failed.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The path has no file name.
    #[error("{} is not a file path", path.display())]
    NotAFile {
        /// The path.
        path: PathBuf,
    },
    /// The folder cannot be listed.
    #[error("cannot list {}", path.display())]
    List {
        /// The folder.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A stale temporary file cannot be removed.
    #[error("cannot remove stale temporary file {}", path.display())]
    Remove {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The checkpoint cannot be read.
    #[error("cannot read checkpoint {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The checkpoint's container is damaged or foreign.
    #[error("bad checkpoint {}", path.display())]
    Container {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        #[source]
        source: container::CheckpointError,
    },
    /// A value cannot be encoded as a checkpoint.
    #[error("cannot encode the checkpoint")]
    Encode(#[source] postcard::Error),
    /// Rows cannot be encoded as CSV.
    #[error("cannot encode {file}")]
    Csv {
        /// The file.
        file: &'static str,
        /// The cause.
        #[source]
        source: csv::Error,
    },
    /// The checkpoint decodes to a trainer state that does not hold together.
    #[error("{} holds an inconsistent trainer state", path.display())]
    Inconsistent {
        /// The file.
        path: PathBuf,
        /// What does not fit.
        #[source]
        source: TrainError,
    },
    /// The policy does not fit the run's configuration.
    #[error("{0}")]
    Misfit(String),
    /// The policy no longer acts as recorded when the checkpoint was saved.
    #[error(
        "{} was written by an incompatible trainer build: its policy no longer gives the actions \
         recorded at save time (the trainer's state layout or the controller's forward pass changed \
         since); retrain, or use the trainer that wrote it",
        path.display()
    )]
    Incompatible {
        /// The file.
        path: PathBuf,
    },
}
