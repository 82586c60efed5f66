//! The figure of `scripts/rollout-iterations.sh`: mean steps of each seed's policy
//! against the iteration (rollouts under the policy before, distilled again), one panel
//! per cell, beside the planner's steps and the goal of 0.8 times the baseline's:
//!
//!     cargo run --release -p trainer --example iterations_figure -- \
//!         results/speed/rollout-iterations.csv results/speed/rollout-iterations.png
//!
//! Reads the CSV's `preset`, `swimmers`, `seed`, `iteration`, `steps`, `baseline_steps`
//! and `planner_steps` columns; cells keep the order in which they first appear.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use trainer::commands::plots::{figure_fitted, Panel, Series};

/// One row of the CSV.
struct Row {
    cell: (String, u32),
    seed: u32,
    iteration: u32,
    steps: f64,
    baseline: f64,
    planner: f64,
}

fn read(path: &Path) -> Result<Vec<Row>> {
    let mut reader =
        csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))?;
    let headers = reader.headers()?.clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| anyhow!("{} has no column {name}", path.display()))
    };
    let [preset, swimmers, seed, iteration, steps, baseline, planner] = [
        "preset",
        "swimmers",
        "seed",
        "iteration",
        "steps",
        "baseline_steps",
        "planner_steps",
    ]
    .map(col);
    let (preset, swimmers, seed, iteration) = (preset?, swimmers?, seed?, iteration?);
    let (steps, baseline, planner) = (steps?, baseline?, planner?);
    let mut rows = Vec::new();
    for (line, record) in reader.records().enumerate() {
        let record = record.with_context(|| format!("{}: row {}", path.display(), line + 2))?;
        let field = |i: usize| record.get(i).unwrap_or("");
        let int = |i: usize| -> Result<u32> {
            field(i).parse().with_context(|| {
                format!(
                    "{}: row {}: {} is not a whole number: {:?}",
                    path.display(),
                    line + 2,
                    &headers[i],
                    field(i)
                )
            })
        };
        let real = |i: usize| -> Result<f64> {
            match field(i).parse::<f64>() {
                Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
                _ => bail!(
                    "{}: row {}: {} is not a positive number: {:?}",
                    path.display(),
                    line + 2,
                    &headers[i],
                    field(i)
                ),
            }
        };
        rows.push(Row {
            cell: (field(preset).to_owned(), int(swimmers)?),
            seed: int(seed)?,
            iteration: int(iteration)?,
            steps: real(steps)?,
            baseline: real(baseline)?,
            planner: real(planner)?,
        });
    }
    if rows.is_empty() {
        bail!("{} has no rows", path.display());
    }
    Ok(rows)
}

fn panels(rows: &[Row]) -> Vec<Panel> {
    let mut cells: Vec<&(String, u32)> = Vec::new();
    for r in rows {
        if !cells.contains(&&r.cell) {
            cells.push(&r.cell);
        }
    }
    cells
        .into_iter()
        .map(|cell| {
            let of_cell: Vec<&Row> = rows.iter().filter(|r| &r.cell == cell).collect();
            let last = of_cell.iter().map(|r| r.iteration).max().unwrap_or(0) as f64;
            let flat = |label: String, y: f64| Series {
                label,
                points: vec![(0.0, y), (last.max(1.0), y)],
            };
            // The cell's rows all hold the same baseline and planner figures (the same
            // 100 episodes); the first row's stand for them.
            let (planner, baseline) = (of_cell[0].planner, of_cell[0].baseline);
            let mut series = vec![
                flat(format!("planner ({planner:.1})"), planner),
                flat(
                    format!("0.8 x baseline ({:.1})", 0.8 * baseline),
                    0.8 * baseline,
                ),
            ];
            let mut seeds: BTreeMap<u32, Vec<(f64, f64)>> = BTreeMap::new();
            for r in &of_cell {
                seeds
                    .entry(r.seed)
                    .or_default()
                    .push((r.iteration as f64, r.steps));
            }
            for (seed, mut points) in seeds {
                points.sort_by(|a, b| a.0.total_cmp(&b.0));
                series.push(Series {
                    label: format!("seed {seed}"),
                    points,
                });
            }
            Panel {
                title: format!("{}, {} swimmers", cell.0, cell.1),
                x_label: "iteration".into(),
                y_label: "mean steps to deliver all".into(),
                series,
            }
        })
        .collect()
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let [_, csv_path, out] = args.as_slice() else {
        bail!("usage: iterations_figure ROLLOUT_ITERATIONS_CSV OUT_PNG");
    };
    let rows = read(Path::new(csv_path))?;
    let panels = panels(&rows);
    figure_fitted(
        Path::new(out),
        "rollouts under the student, distilled again: mean steps per iteration",
        &panels,
        panels.len().min(3),
    )?;
    eprintln!("iterations_figure: wrote {out} ({} panels)", panels.len());
    Ok(())
}
