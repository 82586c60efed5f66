//! `trainer paper-gap`: the readings of the paper's setup that SPEC did not adopt, each
//! trained on the two random-target cells where our Table 1 falls furthest short
//! (env-2 RPO with 16 swimmers, env-2-omc RPO with 25), and the report
//! `results/paper_gap.md` (+ `paper_gap.csv`) that says which reading, if any, reaches
//! the paper's values.
//!
//! Each hypothesis ([`HYPOTHESES`]) is a change of the run options, built as a value and
//! recorded as the command line spells it; every run is an ordinary `trainer table` run
//! ([`super::table::train_all`]): trained by `trainer train`'s code, evaluated beside the
//! baseline, reused when finished and resumed from its checkpoint when stopped, so the
//! one command is resumable. Runs go one at a time, seed round by seed round (seed 1 of
//! every hypothesis, then seed 2, ...), so that a sweep stopped early leaves every
//! hypothesis with the same number of seeds.
//!
//! The report's `<out>.csv` is also the sweep's record: a run it lists counts as finished
//! even where its folder (`<out>/runs/...`, not committed) is gone, so a fresh checkout
//! trains only the seeds the committed record lacks. Training is deterministic (the
//! `spec` row's seeds reproduce `results/runs.csv` bit for bit), so a recorded run is the
//! run the command would train again; delete its row to train it anyway.
//!
//! Besides our figure (the mean return of the last 100 training episodes) every run is
//! also read the way the paper's Table 1 ("smoothened return values after learning") is
//! most likely read: the last point of TensorBoard's smoothed curve of cleanRL's
//! `charts/episodic_return` ([`tensorboard_smoothed`]), computed from the same run's
//! episodes, no new training.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use super::table::{
    mean_std, open_sweep, parse_episodes_csv, train_all, Cell, RunResult, TableOptions, CELLS,
};
use crate::algo::config::{ActionRange, Algo};
use crate::env::options::{PresetName, TargetSamplingName};
use crate::rundir::atomic::write_atomic;
use crate::rundir::config::RunOptions;
use crate::rundir::metrics::{csv_float, csv_one_decimal, to_csv};

/// TensorBoard's default smoothing weight (the slider of its scalar dashboard).
pub const TENSORBOARD_WEIGHT: f64 = 0.6;

/// TensorBoard's scalar smoothing: a debiased exponential moving average,
/// `last = w * last + (1 - w) * v` from `last = 0`, point `k` (from 1) shown as
/// `last / (1 - w^k)`. A non-finite value is shown as it is and leaves the average alone,
/// as TensorBoard does. `weight` in `[0, 1)`.
pub fn tensorboard_smoothed(values: &[f64], weight: f64) -> Vec<f64> {
    let mut last = 0.0;
    let mut k = 0;
    values
        .iter()
        .map(|&v| {
            if !v.is_finite() {
                return v;
            }
            last = last * weight + (1.0 - weight) * v;
            k += 1;
            last / (1.0 - weight.powi(k))
        })
        .collect()
}

/// One reading of the paper: a change of the run options.
#[derive(Debug, Clone, Copy)]
pub struct Hypothesis {
    /// Short name: the row label and the folder of its runs.
    pub name: &'static str,
    /// What the paper says, and how this reading takes it.
    pub reading: &'static str,
    /// Seeds per cell (1, 2, ...).
    pub seeds: u64,
    /// Environment steps per run.
    pub steps: u64,
    /// Sets the reading's options for `cell` and returns them as the command line
    /// spells them (for the record, never parsed).
    pub set: fn(&Cell, &mut RunOptions) -> Vec<String>,
}

fn nothing(_: &Cell, _: &mut RunOptions) -> Vec<String> {
    Vec::new()
}

fn envs(o: &mut RunOptions, n: usize) -> Vec<String> {
    o.hyper.ppo.num_envs = Some(n);
    vec!["--num-envs".into(), n.to_string()]
}

/// SPEC's total steps (1M, the length of the paper's curves).
const STEPS_1M: u64 = 1_000_000;

/// The hypotheses, in the order of the report. `spec` (SPEC's setting) comes first: its
/// first five seeds are every other row's reference, and its ten seeds the spread the
/// paper's single value is placed in.
pub const HYPOTHESES: &[Hypothesis] = &[
    Hypothesis {
        name: "spec",
        reading: "SPEC's setting (cleanRL defaults, 1M steps; the preset's parallel envs)",
        seeds: 10,
        steps: STEPS_1M,
        set: nothing,
    },
    Hypothesis {
        name: "target-distance",
        reading: "target centre at a distance ~ U(0, d) in a direction ~ U(-pi, pi) (\"within a 100um radius\")",
        seeds: 5,
        steps: STEPS_1M,
        set: |_, o| sampling(o, TargetSamplingName::Distance),
    },
    Hypothesis {
        name: "target-disc",
        reading: "target centre uniform over the disc of radius d",
        seeds: 5,
        steps: STEPS_1M,
        set: |_, o| sampling(o, TargetSamplingName::Disc),
    },
    Hypothesis {
        name: "action-wrap",
        reading: "sampled action wrapped into (-pi, pi] instead of clipped to the Box [-pi, pi]",
        seeds: 5,
        steps: STEPS_1M,
        set: |_, o| {
            o.env.action_range = ActionRange::Wrap;
            vec!["--action-range".into(), "wrap".into()]
        },
    },
    Hypothesis {
        name: "envs-4",
        reading: "4 parallel environments (cleanRL's default is 1; the same total steps)",
        seeds: 5,
        steps: STEPS_1M,
        set: |_, o| envs(o, 4),
    },
    Hypothesis {
        name: "envs-8",
        reading: "8 parallel environments",
        seeds: 5,
        steps: STEPS_1M,
        set: |_, o| envs(o, 8),
    },
    Hypothesis {
        name: "steps-8m",
        reading: "8M total steps, the default of cleanRL's rpo_continuous_action.py",
        seeds: 5,
        steps: 8_000_000,
        set: nothing,
    },
];

fn sampling(o: &mut RunOptions, s: TargetSamplingName) -> Vec<String> {
    o.env.target.target_sampling = Some(s);
    let name = sim::TargetSampling::from(s).name();
    vec!["--target-sampling".into(), name.into()]
}

/// The two cells the hypotheses are tested on.
pub fn gap_cells() -> [Cell; 2] {
    let find = |preset: PresetName, swimmers: usize| {
        CELLS
            .iter()
            .copied()
            .find(|c| c.preset == preset && c.swimmers == swimmers && c.algo == Algo::Rpo)
    };
    // Both are rows of Table 1 (a test checks it); the fallbacks are never taken.
    [
        find(PresetName::Env2, 16).unwrap_or(CELLS[29]),
        find(PresetName::Env2Omc, 25).unwrap_or(CELLS[32]),
    ]
}

/// What `trainer paper-gap` does.
#[derive(Debug, Clone)]
pub struct PaperGapOptions {
    /// Output folder: the runs in `<out>/runs/<hypothesis>/<cell>/`; the report is
    /// written beside it as `<out>.md` and `<out>.csv`.
    pub out: PathBuf,
    /// The options every hypothesis starts from (the defaults).
    pub base: RunOptions,
    /// Only the hypotheses whose name contains this text (all when `None`).
    pub only: Option<String>,
    /// Train nothing: write the report from the runs already finished.
    pub report_only: bool,
}

/// One row of `paper_gap.csv`: a finished run.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct GapRow {
    hypothesis: String,
    preset: PresetName,
    swimmers: usize,
    seed: u64,
    #[serde(with = "csv_float")]
    paper: f64,
    #[serde(with = "csv_float")]
    return_last100: f64,
    #[serde(with = "csv_float")]
    tensorboard_final: f64,
    #[serde(with = "csv_float")]
    eval_absorbed: f64,
    #[serde(with = "csv_float")]
    eval_success: f64,
    #[serde(with = "csv_float")]
    eval_steps: f64,
    steps: u64,
    #[serde(with = "csv_one_decimal")]
    train_seconds: f64,
}

/// A finished run with its TensorBoard reading.
struct GapRun {
    result: RunResult,
    tensorboard_final: f64,
}

/// The sweep of hypothesis `h` on `cell`: its own folder, options and settings.
fn sweep_of(opts: &PaperGapOptions, h: &Hypothesis, cell: &Cell) -> TableOptions {
    let mut options = opts.base.clone();
    options.hyper.ppo.total_timesteps = h.steps;
    options.hyper.ppo.seed = 1;
    let extra = (h.set)(cell, &mut options);
    TableOptions {
        seeds: h.seeds,
        jobs: 1,
        out: opts
            .out
            .join("runs")
            .join(h.name)
            .join(cell.run_name(0).trim_end_matches("-s0")),
        only: None,
        preset: None,
        options,
        extra,
        best_from: None,
        report_only: opts.report_only,
        sbatch: None,
        cell: None,
        sweep: Vec::new(),
    }
}

/// The last point of the TensorBoard-smoothed episodic-return curve of a run directory.
fn tensorboard_final(run_dir: &Path) -> f64 {
    let returns: Vec<f64> = std::fs::read_to_string(run_dir.join("episodes.csv"))
        .map(|t| parse_episodes_csv(&t).into_iter().map(|e| e.1).collect())
        .unwrap_or_default();
    tensorboard_smoothed(&returns, TENSORBOARD_WEIGHT)
        .last()
        .copied()
        .unwrap_or(f64::NAN)
}

/// Trains what is missing (one run at a time, seed round by seed round) and writes the
/// report. Returns the path of the report.
pub fn paper_gap(opts: &PaperGapOptions) -> Result<PathBuf> {
    let hyps: Vec<&Hypothesis> = HYPOTHESES
        .iter()
        .filter(|h| {
            opts.only
                .as_ref()
                .is_none_or(|o| h.name.contains(o.as_str()))
        })
        .collect();
    if hyps.is_empty() {
        bail!(
            "--only {:?} matches no hypothesis (there are: {})",
            opts.only,
            HYPOTHESES
                .iter()
                .map(|h| h.name)
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let cells = gap_cells();
    let record = recorded(opts)?;
    let max_seeds = hyps.iter().map(|h| h.seeds).max().unwrap_or(0);
    let mut errors = Vec::new();
    for seed in 1..=max_seeds {
        for h in hyps.iter().filter(|h| seed <= h.seeds) {
            for cell in &cells {
                if recorded_run(&record, h, cell, seed).is_some() {
                    continue;
                }
                let sweep = sweep_of(opts, h, cell);
                let settings = open_sweep(&sweep)?;
                let outcome = train_all(&sweep, std::slice::from_ref(cell), &[(0, seed)], settings)
                    .with_context(|| format!("hypothesis {}", h.name))?;
                errors.extend(
                    outcome
                        .errors
                        .into_iter()
                        .map(|e| format!("{}: {e}", h.name)),
                );
            }
        }
    }
    let md = write_report(opts, &record, &hyps, &cells)?;
    if !errors.is_empty() {
        bail!(
            "{} run(s) failed (the report shows the rest):\n{}",
            errors.len(),
            errors.join("\n")
        );
    }
    Ok(md)
}

/// The runs recorded in `<out>.csv` by an earlier invocation (none when it is missing).
fn recorded(opts: &PaperGapOptions) -> Result<Vec<GapRow>> {
    let path = opts.out.with_extension("csv");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    csv::Reader::from_reader(text.as_bytes())
        .deserialize()
        .enumerate()
        .map(|(i, row)| {
            row.with_context(|| {
                format!(
                    "{} row {}: not a paper-gap record (delete the file to start afresh)",
                    path.display(),
                    i + 1
                )
            })
        })
        .collect()
}

/// The row of `record` for `seed` of `h` on `cell`, if any.
fn recorded_run<'a>(
    record: &'a [GapRow],
    h: &Hypothesis,
    cell: &Cell,
    seed: u64,
) -> Option<&'a GapRow> {
    record.iter().find(|r| {
        r.hypothesis == h.name
            && r.preset == cell.preset
            && r.swimmers == cell.swimmers
            && r.seed == seed
    })
}

/// The finished runs of `h` on `cell`, by seed: from their folders, else from `record`.
fn finished(opts: &PaperGapOptions, record: &[GapRow], h: &Hypothesis, cell: &Cell) -> Vec<GapRun> {
    let dir = sweep_of(opts, h, cell).out.join("runs");
    (1..=h.seeds)
        .filter_map(|seed| {
            let run = dir.join(cell.run_name(seed));
            let from_dir = std::fs::read_to_string(run.join("table-result.json"))
                .ok()
                .and_then(|text| serde_json::from_str::<RunResult>(&text).ok());
            match from_dir {
                Some(result) => Some(GapRun {
                    tensorboard_final: tensorboard_final(&run),
                    result,
                }),
                None => recorded_run(record, h, cell, seed).map(|r| GapRun {
                    tensorboard_final: r.tensorboard_final,
                    result: RunResult {
                        run: cell.run_name(seed),
                        seed,
                        return_last100: r.return_last100,
                        eval_absorbed: r.eval_absorbed,
                        eval_success: r.eval_success,
                        baseline_absorbed: f64::NAN,
                        baseline_success: f64::NAN,
                        eval_steps: r.eval_steps,
                        baseline_steps: f64::NAN,
                        steps: r.steps,
                        train_seconds: r.train_seconds,
                    },
                }),
            }
        })
        .collect()
}

/// `mean +- std` of `v` with two decimals, and the best value with its seed.
fn summary(v: &[(u64, f64)]) -> (String, String) {
    let (m, sd) = mean_std(&v.iter().map(|p| p.1).collect::<Vec<_>>());
    let best = v
        .iter()
        .copied()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(String::new(), |(s, b)| format!("{b:.2} (s{s})"));
    (format!("{m:.2} +- {sd:.2}"), best)
}

fn write_report(
    opts: &PaperGapOptions,
    record: &[GapRow],
    hyps: &[&Hypothesis],
    cells: &[Cell],
) -> Result<PathBuf> {
    let mut md = String::new();
    let mut rows: Vec<GapRow> = Vec::new();
    let _ = writeln!(
        md,
        "# The paper's random-target rows: which reading reproduces them\n\n\
         Produced by `trainer paper-gap --out {}` (resumable: it trains what is missing, one run at a \
         time, and redraws this file; `--report-only` redraws it from the finished runs; a run listed in \
         `{}.csv` counts as finished, so a fresh checkout trains only what that record lacks). Each row is one \
         reading of the paper's setup, trained on two cells of Table 1 with RPO; every other setting is \
         SPEC's. Return: mean +- std (over seeds, population std) of the mean return of the last 100 \
         training episodes, our Table 1's figure; best: the best seed's. TB: the same runs read as \
         TensorBoard shows cleanRL's `charts/episodic_return` at the end of the run, smoothed at its \
         default weight {TENSORBOARD_WEIGHT} (debiased EMA over every episode; TensorBoard's \
         own downsampling to 1000 points is not modelled). Eval: the deterministic policy (the \
         controller's forward pass) over {} episodes on seeds disjoint from training, mean absorbed and \
         mean episode length in steps. Per-run figures: `{}.csv`.\n",
        opts.out.display(),
        opts.out.file_name().map_or("paper_gap".into(), |f| f.to_string_lossy()),
        opts.base.eval_episodes,
        opts.out.file_name().map_or("paper_gap".into(), |f| f.to_string_lossy()),
    );
    let _ = writeln!(
        md,
        "| hypothesis | reading | options | cell | paper | seeds | return (last 100) | best seed | TB-smoothed final | TB best | eval absorbed | eval steps | steps | train s per run |"
    );
    let _ = writeln!(
        md,
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    for h in hyps {
        for cell in cells {
            let sweep = sweep_of(opts, h, cell);
            let runs = finished(opts, record, h, cell);
            let options = if sweep.extra.is_empty() && h.steps == STEPS_1M {
                "(none)".to_string()
            } else {
                let steps = (h.steps != STEPS_1M).then(|| format!("--steps {}", h.steps));
                steps
                    .into_iter()
                    .chain((!sweep.extra.is_empty()).then(|| sweep.extra.join(" ")))
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            rows.extend(runs.iter().map(|r| GapRow {
                hypothesis: h.name.into(),
                preset: cell.preset,
                swimmers: cell.swimmers,
                seed: r.result.seed,
                paper: cell.paper,
                return_last100: r.result.return_last100,
                tensorboard_final: r.tensorboard_final,
                eval_absorbed: r.result.eval_absorbed,
                eval_success: r.result.eval_success,
                eval_steps: r.result.eval_steps,
                steps: r.result.steps,
                train_seconds: r.result.train_seconds,
            }));
            let label = cell.label();
            if runs.is_empty() {
                let _ = writeln!(
                    md,
                    "| {} | {} | `{options}` | {label} | {} | 0 of {} | (no finished run) | | | | | | | |",
                    h.name, h.reading, cell.paper, h.seeds
                );
                continue;
            }
            let of = |f: &dyn Fn(&GapRun) -> f64| -> Vec<(u64, f64)> {
                runs.iter().map(|r| (r.result.seed, f(r))).collect()
            };
            let (ret, best) = summary(&of(&|r| r.result.return_last100));
            let (tb, tb_best) = summary(&of(&|r| r.tensorboard_final));
            let (ev, _) = summary(&of(&|r| r.result.eval_absorbed));
            let (est, _) = mean_std(
                &of(&|r| r.result.eval_steps)
                    .iter()
                    .map(|p| p.1)
                    .collect::<Vec<_>>(),
            );
            let (secs, _) = mean_std(
                &of(&|r| r.result.train_seconds)
                    .iter()
                    .map(|p| p.1)
                    .collect::<Vec<_>>(),
            );
            let _ = writeln!(
                md,
                "| {} | {} | `{options}` | {label} | {} | {} of {} | {ret} | {best} | {tb} | {tb_best} | {ev} | {est:.0} | {} | {secs:.0} |",
                h.name,
                h.reading,
                cell.paper,
                runs.len(),
                h.seeds,
                runs[0].result.steps,
            );
        }
    }
    let _ = writeln!(
        md,
        "\nNotes on the readings:\n\n\
         - Seeds: each hypothesis plans 5 seeds (SPEC's 10, for the spread below); `seeds` says how many \
         finished (an 8M-step run costs 8 of the others). A sweep stopped early leaves every hypothesis with \
         about the same seeds, since runs go seed round by seed round.\n\
         - Centring \"to the mean initial position of swimmers\": the reset grid's mean is exactly the origin \
         in both cells (a test checks it bit for bit), so that centring subtracts zero: it is the `spec` row. \
         Centring on the swarm's current mean at every step would be a new observation encoding (sim, the \
         controller and its integer encoder); it is not run here.\n\
         - Action range: by default the sampled action is clipped to the Box [-pi, pi] before the swarm sees \
         it and the log-probability is the unclipped sample's, as cleanRL's `ClipAction`; `action-wrap` \
         wraps it instead. The evaluation's controller clamps its mean action to [-pi, pi] in both.\n\
         - Target sampling: `d` is 100 um, or the curriculum's d(e) for env-2-omc; a target over a swimmer \
         is drawn again under every rule.\n\
         - Parallel envs keep the total steps, so the updates are fewer (1M / (2048 N)).\n\
         - Train time is wall time on a machine shared with other jobs: it says little about cost.\n"
    );
    let _ = writeln!(md, "{}", verdict(opts, record, hyps, cells));
    let _ = writeln!(md, "{}", seed_spread(opts, record, cells));
    let md_path = opts.out.with_extension("md");
    let csv_path = opts.out.with_extension("csv");
    if let Some(dir) = md_path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    write_atomic(
        &csv_path,
        to_csv(&rows)
            .context("cannot encode paper_gap.csv")?
            .as_bytes(),
    )?;
    write_atomic(&md_path, md.as_bytes())?;
    Ok(md_path)
}

/// Which readings reach the paper's value, and how far each falls short, per cell:
/// by the mean over seeds, by the best seed, and by the TensorBoard reading.
fn verdict(
    opts: &PaperGapOptions,
    record: &[GapRow],
    hyps: &[&Hypothesis],
    cells: &[Cell],
) -> String {
    /// One hypothesis on one cell, summarised.
    struct Line {
        name: &'static str,
        mean: f64,
        best: f64,
        tb_best: f64,
        done: usize,
        planned: u64,
    }
    let mut text = String::from("## Verdict (computed from the rows above)\n\n");
    for cell in cells {
        let mut lines: Vec<Line> = hyps
            .iter()
            .filter_map(|h| {
                let runs = finished(opts, record, h, cell);
                if runs.is_empty() {
                    return None;
                }
                let ret: Vec<f64> = runs.iter().map(|r| r.result.return_last100).collect();
                Some(Line {
                    name: h.name,
                    mean: mean_std(&ret).0,
                    best: ret.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                    tb_best: runs
                        .iter()
                        .map(|r| r.tensorboard_final)
                        .fold(f64::NEG_INFINITY, f64::max),
                    done: runs.len(),
                    planned: h.seeds,
                })
            })
            .collect();
        if lines.is_empty() {
            continue;
        }
        lines.sort_by(|a, b| b.mean.total_cmp(&a.mean));
        let reach = |f: fn(&Line) -> f64| {
            let v: Vec<&str> = lines
                .iter()
                .filter(|l| f(l) >= cell.paper)
                .map(|l| l.name)
                .collect();
            if v.is_empty() {
                "none".to_string()
            } else {
                v.join(", ")
            }
        };
        let _ = writeln!(
            text,
            "- **{}** (paper {}): readings whose mean return reaches it: {}; whose best seed does: {}; \
             whose best TB-smoothed final value does: {}. By mean return, best first: {}.",
            cell.label(),
            cell.paper,
            reach(|l| l.mean),
            reach(|l| l.best),
            reach(|l| l.tb_best),
            lines
                .iter()
                .map(|l| format!(
                    "{} {:.2} ({:.0}% of the paper, {} of {} seeds)",
                    l.name,
                    l.mean,
                    100.0 * l.mean / cell.paper,
                    l.done,
                    l.planned
                ))
                .collect::<Vec<_>>()
                .join("; "),
        );
    }
    text
}

/// Where the paper's single value falls among the seeds of SPEC's setting.
fn seed_spread(opts: &PaperGapOptions, record: &[GapRow], cells: &[Cell]) -> String {
    let Some(spec) = HYPOTHESES.iter().find(|h| h.name == "spec") else {
        return String::new();
    };
    let mut text = String::from("## Seeds: the spread of SPEC's setting\n\n");
    for cell in cells {
        let runs = finished(opts, record, spec, cell);
        if runs.is_empty() {
            continue;
        }
        for (what, f) in [
            (
                "return (last 100)",
                (|r: &GapRun| r.result.return_last100) as fn(&GapRun) -> f64,
            ),
            ("TB-smoothed final", |r: &GapRun| r.tensorboard_final),
        ] {
            let mut v: Vec<f64> = runs.iter().map(f).collect();
            v.sort_by(f64::total_cmp);
            let at_least = v.iter().filter(|&&x| x >= cell.paper).count();
            let list: Vec<String> = v.iter().map(|x| format!("{x:.2}")).collect();
            let _ = writeln!(
                text,
                "- {}, {what}, {} seeds sorted: {}; the paper's {} is reached by {at_least} of {} (max {:.2}).",
                cell.label(),
                v.len(),
                list.join(", "),
                cell.paper,
                v.len(),
                v.last().copied().unwrap_or(f64::NAN),
            );
        }
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tensorboard_smoothing_by_hand() {
        // w = 0.5: last = 0.5 -> 0.5 / 0.5 = 1; last = 0.25 -> 0.25 / 0.75 = 1/3.
        let s = tensorboard_smoothed(&[1.0, 0.0], 0.5);
        assert_eq!(s[0], 1.0);
        assert!((s[1] - 1.0 / 3.0).abs() < 1e-15);
        // A constant curve stays itself (the debias undoes the start at 0).
        let c = tensorboard_smoothed(&[7.0; 50], TENSORBOARD_WEIGHT);
        assert!(c.iter().all(|&v| (v - 7.0).abs() < 1e-12), "{c:?}");
        // A NaN point is shown as it is and skipped by the average.
        let n = tensorboard_smoothed(&[2.0, f64::NAN, 2.0], 0.6);
        assert!(n[1].is_nan());
        assert!((n[2] - 2.0).abs() < 1e-12);
        // At weight 0.6 the last point carries 40% of the value: a late 16 after
        // a long run of 0s reads 6.4.
        let mut late = vec![0.0; 1000];
        late.push(16.0);
        let v = *tensorboard_smoothed(&late, 0.6).last().unwrap();
        assert!((v - 6.4).abs() < 1e-9, "{v}");
    }

    #[test]
    fn the_cells_are_table_1s_random_target_rows() {
        let [a, b] = gap_cells();
        assert_eq!(
            (a.preset, a.swimmers, a.algo, a.paper),
            (PresetName::Env2, 16, Algo::Rpo, 14.1)
        );
        assert_eq!(
            (b.preset, b.swimmers, b.algo, b.paper),
            (PresetName::Env2Omc, 25, Algo::Rpo, 24.5)
        );
    }

    fn defaults() -> RunOptions {
        use clap::{Args, FromArgMatches};
        let m = RunOptions::augment_args(clap::Command::new("x")).get_matches_from(["x"]);
        RunOptions::from_arg_matches(&m).unwrap()
    }

    #[test]
    fn each_hypothesis_changes_what_it_says_and_spec_nothing() {
        let mut names: Vec<&str> = HYPOTHESES.iter().map(|h| h.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), HYPOTHESES.len());
        let opts = PaperGapOptions {
            out: "gap".into(),
            base: defaults(),
            only: None,
            report_only: true,
        };
        for cell in gap_cells() {
            for h in HYPOTHESES {
                let sweep = sweep_of(&opts, h, &cell);
                let o = &sweep.options;
                let changed = *o != defaults();
                // Only the steps and the recorded options tell a hypothesis from SPEC.
                assert_eq!(
                    changed,
                    h.steps != STEPS_1M || !sweep.extra.is_empty(),
                    "{}",
                    h.name
                );
                assert_eq!(o.hyper.ppo.total_timesteps, h.steps);
                // Each run's configuration is valid.
                let spec = cell.spec(1, o);
                crate::rundir::config::RunConfig::new(&spec)
                    .unwrap_or_else(|e| panic!("{}: {e}", h.name));
            }
            let spec = sweep_of(&opts, &HYPOTHESES[0], &cell);
            assert_eq!(spec.options, defaults());
            assert!(spec.extra.is_empty());
            assert!(spec.out.ends_with(format!(
                "runs/spec/{}",
                cell.run_name(0).trim_end_matches("-s0")
            )));
        }
        let by = |n: &str| HYPOTHESES.iter().find(|h| h.name == n).unwrap();
        let cell = gap_cells()[0];
        let o = sweep_of(&opts, by("action-wrap"), &cell).options;
        assert_eq!(o.env.action_range, ActionRange::Wrap);
        let o = sweep_of(&opts, by("envs-8"), &cell).options;
        assert_eq!(o.hyper.ppo.num_envs, Some(8));
        let s = sweep_of(&opts, by("target-distance"), &cell);
        assert_eq!(s.extra, ["--target-sampling", "distance"]);
    }

    /// A report of SPEC's row alone, trained nothing, written to `<dir>/gap.{md,csv}`.
    fn spec_report_in(dir: &Path) -> PaperGapOptions {
        PaperGapOptions {
            out: dir.join("gap"),
            base: defaults(),
            only: Some("spec".into()),
            report_only: true,
        }
    }

    #[test]
    fn a_report_from_no_runs_says_so() {
        let tmp = tempfile::tempdir().unwrap();
        let opts = spec_report_in(tmp.path());
        let md = paper_gap(&opts).unwrap();
        assert_eq!(md, tmp.path().join("gap.md"));
        let text = std::fs::read_to_string(&md).unwrap();
        assert!(text.contains("| spec |"), "{text}");
        assert!(text.contains("0 of 10 | (no finished run)"), "{text}");
        let csv = std::fs::read_to_string(tmp.path().join("gap.csv")).unwrap();
        assert!(csv
            .starts_with("hypothesis,preset,swimmers,seed,paper,return_last100,tensorboard_final"));
        let err = paper_gap(&PaperGapOptions {
            only: Some("nope".into()),
            ..opts
        })
        .unwrap_err()
        .to_string();
        assert!(err.contains("matches no hypothesis"), "{err}");
    }

    /// A run listed in `<out>.csv` counts as finished without its folder, and a CSV
    /// that is not a record is a clear error rather than an empty report.
    #[test]
    fn the_csv_record_stands_for_runs_whose_folders_are_gone() {
        let tmp = tempfile::tempdir().unwrap();
        let opts = spec_report_in(tmp.path());
        let header = "hypothesis,preset,swimmers,seed,paper,return_last100,tensorboard_final,\
                      eval_absorbed,eval_success,eval_steps,steps,train_seconds\n";
        let rows = "spec,env-2,16,3,14.1,3.5,2.5,3.25,0,410.5,999424,61.0\n\
                    spec,env-2,16,7,14.1,4.5,3.5,4.25,0,400.5,999424,62.0\n";
        std::fs::write(tmp.path().join("gap.csv"), format!("{header}{rows}")).unwrap();
        let text = std::fs::read_to_string(paper_gap(&opts).unwrap()).unwrap();
        // Two seeds: mean 4.00, population std 0.50, best seed 7.
        assert!(
            text.contains(
                "| env-2 n=16 RPO | 14.1 | 2 of 10 | 4.00 +- 0.50 | 4.50 (s7) | 3.00 +- 0.50"
            ),
            "{text}"
        );
        // The rewritten record keeps both rows.
        let csv = std::fs::read_to_string(tmp.path().join("gap.csv")).unwrap();
        assert_eq!(
            csv.lines()
                .filter(|l| l.starts_with("spec,env-2,16,"))
                .count(),
            2,
            "{csv}"
        );
        std::fs::write(
            tmp.path().join("gap.csv"),
            format!("{header}spec,env-2,sixteen\n"),
        )
        .unwrap();
        let err = format!("{:#}", paper_gap(&opts).unwrap_err());
        assert!(
            err.contains("gap.csv row 1") && err.contains("not a paper-gap record"),
            "{err}"
        );
    }

    /// "The positional state information can be centred to the mean initial position
    /// of swimmers": in both cells the reset grid's mean is exactly the origin, so that
    /// centring subtracts zero and leaves every observation bit for bit: SPEC's row.
    #[test]
    fn centring_on_the_mean_initial_position_is_the_identity_here() {
        for cell in gap_cells() {
            let cfg = sim::EnvConfig::preset(cell.preset.preset(), cell.swimmers);
            let mut env = sim::SwarmEnv::new(cfg).unwrap();
            for seed in 0..20 {
                env.reset(Some(seed)).unwrap();
                let s = env.state();
                let (mx, my) = sim::obs::mean_position(s.x(), s.y());
                assert_eq!((mx.to_bits(), my.to_bits()), (0, 0), "{}", cell.label());
                assert!(s
                    .x()
                    .iter()
                    .chain(s.y())
                    .all(|&v| (v - mx).to_bits() == v.to_bits()));
            }
        }
    }
}
