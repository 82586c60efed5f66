//! The metrics of a run: one row per iteration (`metrics.csv`) and one per finished
//! training episode (`episodes.csv`). The checkpoint holds every row; the CSV files are
//! rebuilt from it at each checkpoint, so they always agree with it.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::atomic::write_replace_fast;
use super::{RunDirError, EPISODES_FILE, METRICS_FILE, RETURN_WINDOW};
use crate::algo::trainer::IterationStats;

/// One row of `metrics.csv`: what one iteration did. The CSV header is the field names;
/// non-finite floats are written as empty fields.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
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
    #[serde(with = "csv_float")]
    pub mean_return: f32,
    /// Mean length of the episodes of this iteration (NaN when none).
    #[serde(with = "csv_float")]
    pub mean_length: f32,
    /// Mean return of the last 100 finished episodes (NaN before the first).
    #[serde(with = "csv_float")]
    pub return_last100: f32,
    /// Learning rate used.
    #[serde(with = "csv_float")]
    pub learning_rate: f64,
    /// Clipped surrogate loss (last minibatch).
    #[serde(with = "csv_float")]
    pub policy_loss: f32,
    /// Value loss (last minibatch).
    #[serde(with = "csv_float")]
    pub value_loss: f32,
    /// Entropy.
    #[serde(with = "csv_float")]
    pub entropy: f32,
    /// `mean(-log ratio)`.
    #[serde(with = "csv_float")]
    pub old_approx_kl: f32,
    /// `mean((ratio - 1) - log ratio)`.
    #[serde(with = "csv_float")]
    pub approx_kl: f32,
    /// Clip fraction.
    #[serde(with = "csv_float")]
    pub clipfrac: f32,
    /// Explained variance of the value function.
    #[serde(with = "csv_float")]
    pub explained_variance: f64,
    /// Steps per second of the iteration (one decimal in the CSV).
    #[serde(with = "csv_one_decimal")]
    pub steps_per_second: f64,
}

/// One row of `episodes.csv`: a finished training episode.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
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
    #[serde(rename = "return", with = "csv_float")]
    pub ret: f32,
    /// Steps.
    pub length: u32,
}

/// Floats in a CSV file as their shortest decimal (`Display`, as the files have always
/// been written: `3`, not `3.0`), a non-finite value as an empty field, which reads
/// back as NaN. Formats that are not human-readable (postcard, in the checkpoint) get
/// the raw value, every bit kept.
pub mod csv_float {
    use serde::{Deserialize, Deserializer, Serializer};

    /// A float the CSV way (see the module).
    pub trait Float:
        Copy + std::fmt::Display + serde::Serialize + for<'de> Deserialize<'de>
    {
        /// NaN, for an empty field.
        const NAN: Self;
        /// Not NaN or infinite.
        fn finite(self) -> bool;
    }
    impl Float for f32 {
        const NAN: Self = f32::NAN;
        fn finite(self) -> bool {
            self.is_finite()
        }
    }
    impl Float for f64 {
        const NAN: Self = f64::NAN;
        fn finite(self) -> bool {
            self.is_finite()
        }
    }

    /// Writes `v`.
    pub fn serialize<T: Float, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
        if !s.is_human_readable() {
            v.serialize(s)
        } else if v.finite() {
            s.collect_str(v)
        } else {
            s.serialize_str("")
        }
    }

    /// Reads a value written by [`serialize`].
    pub fn deserialize<'de, T: Float, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
        if d.is_human_readable() {
            Ok(Option::<T>::deserialize(d)?.unwrap_or(T::NAN))
        } else {
            T::deserialize(d)
        }
    }
}

/// A float in a CSV file with one decimal (`{:.1}`); the raw value elsewhere.
pub mod csv_one_decimal {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes `v`.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            s.collect_str(&format_args!("{v:.1}"))
        } else {
            s.serialize_f64(*v)
        }
    }

    /// Reads a value written by [`serialize`].
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        f64::deserialize(d)
    }
}

/// The CSV text of `rows`, the header from the row type's field names (written even
/// when there is no row).
pub fn to_csv<T: Serialize + Default>(rows: &[T]) -> Result<String, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    if rows.is_empty() {
        // The header alone: the field names of a row, without the row.
        let mut probe = csv::Writer::from_writer(Vec::new());
        probe.serialize(T::default())?;
        let bytes = probe.into_inner().map_err(|e| e.into_error())?;
        let header = bytes.split_inclusive(|&b| b == b'\n').next().unwrap_or(&[]);
        return Ok(String::from_utf8_lossy(header).into_owned());
    }
    for r in rows {
        w.serialize(r)?;
    }
    let bytes = w.into_inner().map_err(|e| e.into_error())?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// The rows of a CSV text, read by column name; rows that do not parse are skipped.
pub fn from_csv<T: serde::de::DeserializeOwned>(text: &str) -> Vec<T> {
    csv::ReaderBuilder::new()
        .flexible(true)
        .from_reader(text.as_bytes())
        .into_deserialize()
        .filter_map(Result::ok)
        .collect()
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

/// The text of `metrics.csv`.
pub fn metrics_csv(rows: &[IterationRow]) -> Result<String, csv::Error> {
    to_csv(rows)
}

/// The text of `episodes.csv`.
pub fn episodes_csv(rows: &[EpisodeRow]) -> Result<String, csv::Error> {
    to_csv(rows)
}

/// Rewrites `metrics.csv` and `episodes.csv` in `dir` from a checkpoint's rows.
pub fn write_metrics(
    dir: &Path,
    iterations: &[IterationRow],
    episodes: &[EpisodeRow],
) -> Result<(), RunDirError> {
    let csv = |file| move |source| RunDirError::Csv { file, source };
    let metrics = metrics_csv(iterations).map_err(csv(METRICS_FILE))?;
    write_replace_fast(&dir.join(METRICS_FILE), metrics.as_bytes())?;
    let episodes = episodes_csv(episodes).map_err(csv(EPISODES_FILE))?;
    write_replace_fast(&dir.join(EPISODES_FILE), episodes.as_bytes())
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
