//! `trainer plot`: one run's learning curves from its `episodes.csv` and
//! `metrics.csv` (return, episode length, losses, entropy and approximate KL over
//! environment steps), so that a run can be watched while it trains or after.
//!
//! The files are read, never the checkpoint, so a run that is still training (or
//! was copied without its checkpoint) can be drawn.

use std::path::Path;

use anyhow::{bail, Context, Result};

use super::plots::{self, rolling_mean, Panel, Series};
use crate::rundir::metrics::{from_csv, EpisodeRow, IterationRow};
use crate::rundir::{EPISODES_FILE, METRICS_FILE, RETURN_WINDOW};

fn read(dir: &Path, file: &str) -> Result<String> {
    let path = dir.join(file);
    std::fs::read_to_string(&path).with_context(|| {
        format!(
            "cannot read {} (is {} a run directory?)",
            path.display(),
            dir.display()
        )
    })
}

fn series(label: &str, points: Vec<(f64, f64)>) -> Series {
    Series {
        label: label.into(),
        points: points
            .into_iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect(),
    }
}

/// The panels of a run's curves: (a) return, (b) episode length, (c) losses, (d)
/// entropy and approximate KL.
pub fn panels(episodes: &[EpisodeRow], iterations: &[IterationRow]) -> Vec<Panel> {
    let by_step = |f: fn(&EpisodeRow) -> f64| -> Vec<(f64, f64)> {
        episodes
            .iter()
            .map(|e| (e.global_step as f64, f(e)))
            .collect()
    };
    let per_iter = |f: fn(&IterationRow) -> f64| -> Vec<(f64, f64)> {
        iterations
            .iter()
            .map(|r| (r.global_step as f64, f(r)))
            .collect()
    };
    let returns = by_step(|e| e.ret as f64);
    let lengths = by_step(|e| e.length as f64);
    let smooth = format!("mean of the last {RETURN_WINDOW}");
    vec![
        Panel {
            title: "(a) episodic return (swimmers absorbed)".into(),
            x_label: "environment steps".into(),
            y_label: "return".into(),
            series: vec![
                series("episode", returns.clone()),
                series(&smooth, rolling_mean(&returns, RETURN_WINDOW)),
            ],
        },
        Panel {
            title: "(b) episode length".into(),
            x_label: "environment steps".into(),
            y_label: "steps".into(),
            series: vec![
                series("episode", lengths.clone()),
                series(&smooth, rolling_mean(&lengths, RETURN_WINDOW)),
            ],
        },
        Panel {
            title: "(c) losses".into(),
            x_label: "environment steps".into(),
            y_label: "loss".into(),
            series: vec![
                series("policy loss", per_iter(|r| r.policy_loss as f64)),
                series("value loss", per_iter(|r| r.value_loss as f64)),
            ],
        },
        Panel {
            title: "(d) entropy and approximate KL".into(),
            x_label: "environment steps".into(),
            y_label: "nats".into(),
            series: vec![
                series("entropy", per_iter(|r| r.entropy as f64)),
                series("approx KL", per_iter(|r| r.approx_kl as f64)),
            ],
        },
    ]
}

/// Draws the learning curves of the run in `dir` to `out` (PNG, or SVG for a .svg
/// name). Returns a one-line summary.
pub fn plot_run(dir: &Path, out: &Path) -> Result<String> {
    let episodes: Vec<EpisodeRow> = from_csv(&read(dir, EPISODES_FILE)?);
    let iterations: Vec<IterationRow> = from_csv(&read(dir, METRICS_FILE)?);
    if iterations.is_empty() {
        bail!(
            "{} has no iteration yet: nothing to draw",
            dir.join(METRICS_FILE).display()
        );
    }
    let name = dir.file_name().map_or_else(
        || dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let steps = iterations.last().map_or(0, |r| r.global_step);
    let title = format!(
        "{name}: {} iterations, {steps} steps, {} episodes",
        iterations.len(),
        episodes.len()
    );
    plots::figure(out, &title, &panels(&episodes, &iterations), 2)?;
    Ok(format!("{title}\nwrote {}", out.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_a_run_and_names_a_missing_file() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        let episodes: Vec<EpisodeRow> = (0..5)
            .map(|k| EpisodeRow {
                episode: k,
                global_step: 100 * (k + 1),
                ret: k as f32,
                length: 100,
                ..EpisodeRow::default()
            })
            .collect();
        let rows: Vec<IterationRow> = (1..=3)
            .map(|k| IterationRow {
                iteration: k,
                global_step: 200 * k,
                entropy: 1.4,
                ..IterationRow::default()
            })
            .collect();
        let err = plot_run(run, &run.join("c.png")).unwrap_err();
        assert!(format!("{err:#}").contains("episodes.csv"), "{err:#}");
        crate::rundir::metrics::write_metrics(run, &rows, &episodes).unwrap();
        let text = plot_run(run, &run.join("c.png")).unwrap();
        assert!(
            text.contains("3 iterations, 600 steps, 5 episodes"),
            "{text}"
        );
        assert!(std::fs::metadata(run.join("c.png")).unwrap().len() > 1000);
        let p = panels(&episodes, &rows);
        assert_eq!(p.len(), 4);
        assert_eq!(p[0].series[0].points.len(), 5);
    }
}
