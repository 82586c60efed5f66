//! `trainer table`: every cell of the paper's Table 1, trained with K seeds,
//! evaluated beside the classical baseline, summarised as `table1.md`, learning
//! curves (CSV) and figures laid out as the paper's figures 2-5.
//!
//! Each cell and seed is an ordinary run directory under `<out>/runs/`, trained
//! by the same code as `trainer train`. A run that is complete and evaluated is
//! not trained again, and a stopped one continues from its last checkpoint, so
//! an interrupted sweep picks up where it stopped. Runs are spread over `--jobs`
//! threads, one run per thread (each run itself is single-threaded, so a run's
//! result does not depend on how many run beside it).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::cli::{Cli, Command, TrainArgs};
use crate::commands::eval::{self, EvalReport};
use crate::commands::plots::{self, Panel, Series};
use crate::commands::train::{self as run, Checkpoint};
use crate::rundir::checkpoint::write_atomic;

/// One cell of Table 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    /// Preset name, e.g. `"env-1b"`.
    pub preset: &'static str,
    /// Swimmer count.
    pub swimmers: usize,
    /// `"ppo"` or `"rpo"`.
    pub algo: &'static str,
    /// The value the paper reports (smoothed final episodic return), for comparison only.
    pub paper: f64,
}

impl Cell {
    /// Directory name of seed `seed` of this cell.
    pub fn run_name(&self, seed: u64) -> String {
        format!("{}-n{}-{}-s{seed}", self.preset, self.swimmers, self.algo)
    }

    /// Label used in tables and curve files.
    pub fn label(&self) -> String {
        format!(
            "{} n={} {}",
            self.preset,
            self.swimmers,
            self.algo.to_uppercase()
        )
    }
}

const fn cell(preset: &'static str, swimmers: usize, algo: &'static str, paper: f64) -> Cell {
    Cell {
        preset,
        swimmers,
        algo,
        paper,
    }
}

/// The 33 cells of the paper's Table 1, with the values the paper reports.
pub const CELLS: [Cell; 33] = [
    cell("env-0", 4, "ppo", 4.0),
    cell("env-0", 9, "ppo", 9.0),
    cell("env-0", 16, "ppo", 16.0),
    cell("env-0", 4, "rpo", 4.0),
    cell("env-0", 9, "rpo", 8.9),
    cell("env-0", 16, "rpo", 13.9),
    cell("env-1a", 4, "ppo", 3.9),
    cell("env-1a", 9, "ppo", 8.6),
    cell("env-1a", 16, "ppo", 15.6),
    cell("env-1a", 4, "rpo", 3.7),
    cell("env-1a", 9, "rpo", 8.5),
    cell("env-1a", 16, "rpo", 15.1),
    cell("env-1b", 4, "ppo", 4.0),
    cell("env-1b", 9, "ppo", 7.8),
    cell("env-1b", 16, "ppo", 11.8),
    cell("env-1b", 4, "rpo", 3.9),
    cell("env-1b", 9, "rpo", 8.9),
    cell("env-1b", 16, "rpo", 15.9),
    cell("env-1c", 4, "ppo", 4.0),
    cell("env-1c", 9, "ppo", 9.0),
    cell("env-1c", 16, "ppo", 11.9),
    cell("env-1c", 4, "rpo", 4.0),
    cell("env-1c", 9, "rpo", 8.9),
    cell("env-1c", 16, "rpo", 11.9),
    cell("env-2", 4, "ppo", 0.2),
    cell("env-2", 9, "ppo", 0.9),
    cell("env-2", 16, "ppo", 2.7),
    cell("env-2", 4, "rpo", 3.9),
    cell("env-2", 9, "rpo", 8.5),
    cell("env-2", 16, "rpo", 14.1),
    cell("env-2-om", 16, "rpo", 14.6),
    cell("env-2-omc", 16, "rpo", 15.8),
    cell("env-2-omc", 25, "rpo", 24.5),
];

/// What `trainer table` does; built from the CLI.
#[derive(Debug, Clone)]
pub struct TableOptions {
    /// Seeds per cell (1..=K).
    pub seeds: u64,
    /// Runs trained at once.
    pub jobs: usize,
    /// Output folder (`table1.md`, `curves/`, figures, `runs/`).
    pub out: PathBuf,
    /// Environment steps per run.
    pub steps: u64,
    /// Evaluation episodes per run.
    pub eval_episodes: u32,
    /// Only the cells whose label contains this text (all when `None`).
    pub only: Option<String>,
    /// Extra `trainer train` options given to every run (the "best" settings).
    pub extra: Vec<String>,
    /// A second sweep's output folder (run with our own settings) whose results
    /// fill the table's "best" columns.
    pub best_from: Option<PathBuf>,
    /// Train nothing: redraw the outputs from the runs already finished.
    pub report_only: bool,
}

/// What a sweep was run with, stored as `<out>/settings.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepSettings {
    /// Seeds per cell.
    pub seeds: u64,
    /// Environment steps per run.
    pub steps: u64,
    /// Extra `trainer train` options of every run.
    pub extra: Vec<String>,
    /// Wall time of every invocation that trained, added up (s).
    #[serde(default)]
    pub wall_seconds: f64,
}

/// The finished runs of `cell` in the sweep folder `out`.
fn finished_runs(out: &Path, cell: &Cell) -> Vec<RunResult> {
    let Ok(entries) = std::fs::read_dir(out.join("runs")) else {
        return Vec::new();
    };
    let prefix = format!("{}-s", cell.run_name(0).trim_end_matches("-s0"));
    let mut runs: Vec<RunResult> = entries
        .filter_map(|e| e.ok())
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .strip_prefix(&prefix)
                .is_some_and(|s| s.parse::<u64>().is_ok())
        })
        .filter_map(|e| std::fs::read_to_string(e.path().join("table-result.json")).ok())
        .filter_map(|t| serde_json::from_str(&t).ok())
        .collect();
    runs.sort_by_key(|r| r.seed);
    runs
}

/// The figures of one finished run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunResult {
    /// Run name.
    pub run: String,
    /// Seed.
    pub seed: u64,
    /// Mean return of the last 100 training episodes.
    pub return_last100: f64,
    /// Deterministic evaluation: mean absorbed.
    pub eval_absorbed: f64,
    /// Deterministic evaluation: fraction of episodes with every swimmer absorbed.
    pub eval_success: f64,
    /// Baseline controller on the same episodes: mean absorbed.
    pub baseline_absorbed: f64,
    /// Baseline controller: success rate.
    pub baseline_success: f64,
    /// Deterministic evaluation: mean episode length (steps).
    #[serde(default)]
    pub eval_steps: f64,
    /// Baseline controller: mean episode length (steps).
    #[serde(default)]
    pub baseline_steps: f64,
    /// Environment steps trained.
    pub steps: u64,
    /// Training wall time (s).
    pub train_seconds: f64,
}

fn train_args(
    cell: &Cell,
    seed: u64,
    dir: &Path,
    opts: &TableOptions,
    resume: bool,
) -> Result<TrainArgs> {
    let mut argv: Vec<String> = vec!["trainer".into(), "train".into()];
    if resume {
        argv.extend(["--resume".into(), dir.display().to_string()]);
    } else {
        argv.extend([
            "--preset".into(),
            cell.preset.into(),
            "--swimmers".into(),
            cell.swimmers.to_string(),
            "--algo".into(),
            cell.algo.into(),
            "--seed".into(),
            seed.to_string(),
            "--steps".into(),
            opts.steps.to_string(),
            "--out".into(),
            dir.display().to_string(),
            "--force".into(),
        ]);
        // The paper used t_d = 2000 for 25 swimmers (SPEC section 3).
        if cell.preset == "env-2-omc" && cell.swimmers == 25 {
            argv.extend(["--t-d".into(), "2000".into()]);
        }
        argv.extend(opts.extra.iter().cloned());
    }
    argv.extend([
        "--no-progress".into(),
        "--eval-episodes".into(),
        opts.eval_episodes.to_string(),
    ]);
    let cli = <Cli as clap::Parser>::try_parse_from(&argv)
        .map_err(|e| anyhow!("bad run options {argv:?}: {e}"))?;
    match cli.command {
        Some(Command::Train(a)) => Ok(*a),
        _ => bail!("internal: table run options did not parse as `train`"),
    }
}

/// Trains (or finishes) one run and evaluates it; reuses a finished one.
/// The run's result, and whether this call trained (false: a finished run reused).
fn run_one(cell: &Cell, seed: u64, opts: &TableOptions) -> Result<(RunResult, bool)> {
    let dir = opts.out.join("runs").join(cell.run_name(seed));
    let done_file = dir.join("table-result.json");
    if let Ok(text) = std::fs::read_to_string(&done_file) {
        if let Ok(r) = serde_json::from_str::<RunResult>(&text) {
            return Ok((r, false));
        }
    }
    if opts.report_only {
        bail!("not finished (--report-only trains nothing)");
    }
    let resumable = Checkpoint::load(&dir).is_ok();
    let args = train_args(cell, seed, &dir, opts, resumable)?;
    let outcome = run::train(&args).with_context(|| format!("training {}", cell.run_name(seed)))?;
    if !outcome.complete {
        bail!("run {} stopped before its last iteration", dir.display());
    }
    let ck = Checkpoint::load(&dir)?;
    let (report, _): (EvalReport, _) = eval::eval_run(&dir, opts.eval_episodes, None)?;
    let r = RunResult {
        run: cell.run_name(seed),
        seed,
        return_last100: ck.return_last100() as f64,
        eval_absorbed: report.policy.mean_absorbed,
        eval_success: report.policy.success_rate,
        baseline_absorbed: report.baseline.mean_absorbed,
        baseline_success: report.baseline.success_rate,
        eval_steps: report.policy.mean_steps,
        baseline_steps: report.baseline.mean_steps,
        steps: ck.trainer.global_step(),
        train_seconds: ck.train_seconds,
    };
    write_atomic(&done_file, serde_json::to_string_pretty(&r)?.as_bytes())?;
    Ok((r, true))
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, var.sqrt())
}

/// Runs the sweep and writes every output. Returns the path of `table1.md`.
pub fn table(opts: &TableOptions) -> Result<PathBuf> {
    if opts.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    if opts.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    std::fs::create_dir_all(opts.out.join("runs"))
        .with_context(|| format!("cannot create the output folder {}", opts.out.display()))?;
    let settings_path = opts.out.join("settings.json");
    let previous: Option<SweepSettings> = std::fs::read_to_string(&settings_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let mut settings = SweepSettings {
        seeds: opts.seeds,
        steps: opts.steps,
        extra: opts.extra.clone(),
        wall_seconds: previous.as_ref().map_or(0.0, |p| p.wall_seconds),
    };
    if let Some(p) = &previous {
        if p.steps != opts.steps || p.extra != opts.extra {
            bail!(
                "{} holds a sweep with other settings ({} steps, options {:?}): use another --out",
                opts.out.display(),
                p.steps,
                p.extra
            );
        }
    }
    if !opts.report_only {
        write_atomic(
            &settings_path,
            serde_json::to_string_pretty(&settings)?.as_bytes(),
        )?;
    }
    if let Some(b) = &opts.best_from {
        if !b.join("settings.json").exists() {
            bail!(
                "--best-from {}: not a `trainer table` output folder (no settings.json)",
                b.display()
            );
        }
    }
    let cells: Vec<Cell> = CELLS
        .iter()
        .filter(|c| {
            opts.only.as_ref().is_none_or(|o| {
                c.label().contains(o.as_str()) || c.run_name(0).contains(o.as_str())
            })
        })
        .copied()
        .collect();
    if cells.is_empty() {
        bail!("--only {:?} matches no cell", opts.only);
    }
    let jobs: Vec<(usize, u64)> = (0..cells.len())
        .flat_map(|c| (1..=opts.seeds).map(move |s| (c, s)))
        .collect();
    let start = Instant::now();
    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} runs, ETA {eta} {msg}",
        )
        .map_err(|e| anyhow!("{e}"))?
        .progress_chars("=> "),
    );
    // Without a terminal the bar is hidden and its println is dropped: log to stderr.
    let say = |line: String| {
        if bar.is_hidden() {
            eprintln!("{line}")
        } else {
            bar.println(line)
        }
    };
    let next = AtomicUsize::new(0);
    let trained = AtomicUsize::new(0);
    let results: Mutex<BTreeMap<(usize, u64), RunResult>> = Mutex::new(BTreeMap::new());
    let errors: Mutex<Vec<String>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..opts.jobs.min(jobs.len()) {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some(&(c, seed)) = jobs.get(k) else { break };
                let cell = &cells[c];
                bar.set_message(cell.run_name(seed));
                match run_one(cell, seed, opts) {
                    Ok((r, did_train)) => {
                        if did_train {
                            trained.fetch_add(1, Ordering::SeqCst);
                        }
                        say(format!(
                            "{:<28} return {:5.2}  eval {:5.2} ({:3.0}% all)  {:.0} s",
                            r.run,
                            r.return_last100,
                            r.eval_absorbed,
                            100.0 * r.eval_success,
                            r.train_seconds
                        ));
                        results.lock().map(|mut m| m.insert((c, seed), r)).ok();
                    }
                    Err(e) if opts.report_only => {
                        say(format!("{}: {e:#}", cell.run_name(seed)));
                    }
                    Err(e) => {
                        say(format!("{}: FAILED: {e:#}", cell.run_name(seed)));
                        errors
                            .lock()
                            .map(|mut v| v.push(format!("{}: {e:#}", cell.run_name(seed))))
                            .ok();
                    }
                }
                bar.inc(1);
            });
        }
    });
    bar.finish_and_clear();
    // Only invocations that trained count: re-running a finished sweep (which redraws
    // the outputs) leaves its wall time as it was.
    if !opts.report_only && trained.load(Ordering::SeqCst) > 0 {
        settings.wall_seconds += start.elapsed().as_secs_f64();
        write_atomic(
            &settings_path,
            serde_json::to_string_pretty(&settings)?.as_bytes(),
        )?;
    }
    let wall = settings.wall_seconds;
    let results = results
        .into_inner()
        .map_err(|_| anyhow!("a run thread panicked"))?;
    let errors = errors
        .into_inner()
        .map_err(|_| anyhow!("a run thread panicked"))?;

    if opts.report_only && results.is_empty() {
        // Redrawing from nothing would overwrite a table with empty rows.
        bail!(
            "--report-only: no finished run under {} (the run directories are not in the \
             repository; rerun the sweep without --report-only to rebuild them); nothing written",
            opts.out.join("runs").display()
        );
    }
    let md = write_outputs(opts, &cells, &results, wall)?;
    if !errors.is_empty() && !opts.report_only {
        bail!(
            "{} run(s) failed (the table shows the rest):\n{}",
            errors.len(),
            errors.join("\n")
        );
    }
    Ok(md)
}

fn write_outputs(
    opts: &TableOptions,
    cells: &[Cell],
    results: &BTreeMap<(usize, u64), RunResult>,
    wall: f64,
) -> Result<PathBuf> {
    let mut md = String::new();
    let _ = writeln!(md, "# Table 1, reproduced\n");
    let _ = writeln!(
        md,
        "Produced by `trainer table --seeds {} --jobs {} --steps {}{}{}`. {}Return: mean +- std over seeds of the \
         mean undiscounted return (swimmers absorbed) of the last 100 training episodes. Eval: the policy's mean \
         action over {} episodes on seeds disjoint from training (mean absorbed, and the share of episodes with \
         every swimmer absorbed); the classical baseline controller on the same episodes beside it. A cell is \
         marked `<` where our mean return falls short of the paper's value.\n",
        opts.seeds,
        opts.jobs,
        opts.steps,
        opts.only.as_ref().map(|o| format!(" --only {o}")).unwrap_or_default(),
        if opts.extra.is_empty() { String::new() } else { format!(" -- {}", opts.extra.join(" ")) },
        {
            let train: f64 = results.values().map(|r| r.train_seconds).sum();
            let wall_text = if wall > 0.0 { format!(", {:.1} min of wall time", wall / 60.0) } else { String::new() };
            format!(
                "Training time summed over the {} runs: {:.1} min{wall_text} ({} jobs on {} cores). ",
                results.len(),
                train / 60.0,
                opts.jobs,
                std::thread::available_parallelism().map_or(1, |n| n.get()),
            )
        },
        opts.eval_episodes,
    );
    let best = match &opts.best_from {
        Some(dir) => {
            let path = dir.join("settings.json");
            let s: SweepSettings = serde_json::from_str(
                &std::fs::read_to_string(&path)
                    .with_context(|| format!("cannot read {}", path.display()))?,
            )
            .with_context(|| format!("cannot parse {}", path.display()))?;
            let _ = writeln!(
                md,
                "Best: the same cells trained with our own settings `{extra}`, {} steps, {} seed(s) per cell \
                 (`trainer table --out {} --seeds {} --steps {} -- {extra}`); return and deterministic eval as above, \
                 means over the seeds; episode steps: the mean length of the evaluation episodes, the baseline's in \
                 brackets (an episode ends when every swimmer is in, so fewer is faster delivery).\n",
                s.steps,
                s.seeds,
                dir.display(),
                s.seeds,
                s.steps,
                extra = s.extra.join(" "),
            );
            Some(dir.clone())
        }
        None => None,
    };
    let (best_head, best_rule) = if best.is_some() {
        (
            " best: return | best: eval absorbed (all-in) | best: episode steps (baseline) |",
            " --- | --- | --- |",
        )
    } else {
        ("", "")
    };
    let _ = writeln!(md, "| preset | N | algo | paper | return (ours) | eval absorbed | eval all-in | baseline absorbed | baseline all-in | steps | train time per run |{best_head}");
    let _ = writeln!(
        md,
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |{best_rule}"
    );
    let mut csv = String::from("preset,swimmers,algo,seed,paper,return_last100,eval_absorbed,eval_success,baseline_absorbed,baseline_success,steps,train_seconds\n");
    for (c, cell) in cells.iter().enumerate() {
        let runs: Vec<&RunResult> = results.range((c, 0)..(c + 1, 0)).map(|(_, r)| r).collect();
        for r in &runs {
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{},{},{},{},{},{:.1}",
                cell.preset,
                cell.swimmers,
                cell.algo,
                r.seed,
                cell.paper,
                r.return_last100,
                r.eval_absorbed,
                r.eval_success,
                r.baseline_absorbed,
                r.baseline_success,
                r.steps,
                r.train_seconds
            );
        }
        if runs.is_empty() {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | (no finished run) | | | | | | |",
                cell.preset,
                cell.swimmers,
                cell.algo.to_uppercase(),
                cell.paper
            );
            continue;
        }
        let col = |f: &dyn Fn(&RunResult) -> f64| {
            mean_std(&runs.iter().map(|r| f(r)).collect::<Vec<_>>())
        };
        let (ret, ret_sd) = col(&|r| r.return_last100);
        let (ev, ev_sd) = col(&|r| r.eval_absorbed);
        let (evs, _) = col(&|r| r.eval_success);
        let (ba, _) = col(&|r| r.baseline_absorbed);
        let (bas, _) = col(&|r| r.baseline_success);
        let (secs, _) = col(&|r| r.train_seconds);
        // Compared as shown (two decimals), so "4.00" is never marked short of 4.
        let short = if (ret * 100.0).round() < (cell.paper * 100.0).round() {
            " <"
        } else {
            ""
        };
        let best_cols = match &best {
            None => String::new(),
            Some(dir) => {
                let b = finished_runs(dir, cell);
                if b.is_empty() {
                    " | | |".to_string()
                } else {
                    let col =
                        |f: fn(&RunResult) -> f64| mean_std(&b.iter().map(f).collect::<Vec<_>>());
                    let ((r, rsd), (e, _), (es, _), (st, _), (bst, _)) = (
                        col(|r| r.return_last100),
                        col(|r| r.eval_absorbed),
                        col(|r| r.eval_success),
                        col(|r| r.eval_steps),
                        col(|r| r.baseline_steps),
                    );
                    format!(
                        " {r:.2} +- {rsd:.2} | {e:.2} ({:.0}%) | {st:.0} ({bst:.0}) |",
                        100.0 * es
                    )
                }
            }
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {ret:.2} +- {ret_sd:.2}{short} | {ev:.2} +- {ev_sd:.2} | {:.0}% | {ba:.2} | {:.0}% | {} | {secs:.0} s |{best_cols}",
            cell.preset,
            cell.swimmers,
            cell.algo.to_uppercase(),
            cell.paper,
            100.0 * evs,
            100.0 * bas,
            runs[0].steps,
        );
    }
    let n_seeds = opts.seeds;
    let _ = writeln!(
        md,
        "\nSeeds per cell: {n_seeds}. Per-run figures: `runs.csv`; learning curves: `curves/`."
    );
    write_curves_and_figures(opts, cells)?;
    for file in FIGURES {
        if opts.out.join(file).exists() {
            let _ = writeln!(md, "\n![{}]({file})", file.trim_end_matches(".png"));
        }
    }
    let md_path = opts.out.join("table1.md");
    write_atomic(&opts.out.join("runs.csv"), csv.as_bytes())?;
    write_atomic(&md_path, md.as_bytes())?;
    Ok(md_path)
}

/// Learning curves of one cell: for each seed, (global step, episodic return,
/// length) of every training episode.
fn cell_episodes(opts: &TableOptions, cell: &Cell) -> Vec<Vec<(f64, f64, f64)>> {
    // From episodes.csv rather than the checkpoint, so that figures can be drawn
    // again by a later trainer build whose checkpoint format differs.
    (1..=opts.seeds)
        .filter_map(|s| {
            std::fs::read_to_string(
                opts.out
                    .join("runs")
                    .join(cell.run_name(s))
                    .join("episodes.csv"),
            )
            .ok()
        })
        .map(|text| parse_episodes_csv(&text))
        .filter(|eps| !eps.is_empty())
        .collect()
}

/// `(global_step, return, length)` of every row of an `episodes.csv`
/// (columns `episode,global_step,iteration,env,return,length`); rows that do
/// not parse are skipped.
fn parse_episodes_csv(text: &str) -> Vec<(f64, f64, f64)> {
    text.lines()
        .skip(1)
        .filter_map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            match (f.get(1), f.get(4), f.get(5)) {
                (Some(g), Some(r), Some(l)) => {
                    Some((g.parse().ok()?, r.parse().ok()?, l.parse().ok()?))
                }
                _ => None,
            }
        })
        .collect()
}

/// Seed-averaged rolling-100 curve of column `col` (1 = return, 2 = length) on a
/// grid of 100 points over the run.
fn averaged_curve(seeds: &[Vec<(f64, f64, f64)>], col: usize, steps: u64) -> Vec<(f64, f64)> {
    let grid: Vec<f64> = (1..=100).map(|k| steps as f64 * k as f64 / 100.0).collect();
    let per_seed: Vec<Vec<(f64, f64)>> = seeds
        .iter()
        .map(|eps| {
            let pts: Vec<(f64, f64)> = eps
                .iter()
                .map(|e| (e.0, if col == 1 { e.1 } else { e.2 }))
                .collect();
            plots::rolling_mean(&pts, 100)
        })
        .filter(|c| !c.is_empty())
        .collect();
    grid.iter()
        .filter_map(|&g| {
            let vals: Vec<f64> = per_seed
                .iter()
                .filter_map(|c| c.iter().take_while(|p| p.0 <= g).last().map(|p| p.1))
                .collect();
            (!vals.is_empty()).then(|| (g, vals.iter().sum::<f64>() / vals.len() as f64))
        })
        .collect()
}

/// The figures `trainer table` draws, in the paper's order.
pub const FIGURES: [&str; 4] = [
    "fig2_env0.png",
    "fig3_env1.png",
    "fig4_env2.png",
    "fig5_env2_variants.png",
];

fn write_curves_and_figures(opts: &TableOptions, cells: &[Cell]) -> Result<()> {
    let curves_dir = opts.out.join("curves");
    std::fs::create_dir_all(&curves_dir)
        .with_context(|| format!("cannot create {}", curves_dir.display()))?;
    let mut by_cell: BTreeMap<String, (Vec<(f64, f64)>, Vec<(f64, f64)>)> = BTreeMap::new();
    for cell in cells {
        let seeds = cell_episodes(opts, cell);
        if seeds.is_empty() {
            continue;
        }
        let mut csv = String::from("seed,global_step,return,length\n");
        for (k, eps) in seeds.iter().enumerate() {
            for e in eps {
                let _ = writeln!(csv, "{},{},{},{}", k + 1, e.0, e.1, e.2);
            }
        }
        write_atomic(
            &curves_dir.join(format!("{}.csv", cell.run_name(0).trim_end_matches("-s0"))),
            csv.as_bytes(),
        )?;
        by_cell.insert(
            cell.run_name(0),
            (
                averaged_curve(&seeds, 1, opts.steps),
                averaged_curve(&seeds, 2, opts.steps),
            ),
        );
    }
    // One panel: a line per swimmer count of `preset` and `algo`, the averaged
    // return (`lengths` false) or episode length (true) against steps.
    let panel = |title: &str, preset: &str, algo: &str, lengths: bool| Panel {
        title: title.into(),
        x_label: "environment steps".into(),
        y_label: if lengths { "steps" } else { "absorbed" }.into(),
        series: cells
            .iter()
            .filter(|c| c.preset == preset && c.algo == algo)
            .filter_map(|c| {
                by_cell.get(&c.run_name(0)).map(|(ret, len)| Series {
                    label: format!("{} swimmers", c.swimmers),
                    points: if lengths { len.clone() } else { ret.clone() },
                })
            })
            .collect(),
    };
    let returns = |title: &str, preset: &str, algo: &str| panel(title, preset, algo, false);
    let figs: [(&str, &str, Vec<Panel>, usize); 3] = [
        (
            "fig2_env0.png",
            "env-0: fixed target, full state",
            vec![
                panel("(a) episodic length, PPO", "env-0", "ppo", true),
                returns("(b) episodic return, PPO", "env-0", "ppo"),
                panel("(c) episodic length, RPO", "env-0", "rpo", true),
                returns("(d) episodic return, RPO", "env-0", "rpo"),
            ],
            2,
        ),
        (
            "fig3_env1.png",
            "state modification: episodic return",
            vec![
                returns("(a) PPO, env-1a", "env-1a", "ppo"),
                returns("(b) PPO, env-1b", "env-1b", "ppo"),
                returns("(c) PPO, env-1c", "env-1c", "ppo"),
                returns("(d) RPO, env-1a", "env-1a", "rpo"),
                returns("(e) RPO, env-1b", "env-1b", "rpo"),
                returns("(f) RPO, env-1c", "env-1c", "rpo"),
            ],
            3,
        ),
        (
            "fig4_env2.png",
            "env-2: random target, episodic return",
            vec![
                returns("(a) PPO", "env-2", "ppo"),
                returns("(b) RPO", "env-2", "rpo"),
            ],
            2,
        ),
    ];
    for (file, title, panels, cols) in figs {
        if panels.iter().any(|p| !p.series.is_empty()) {
            plots::figure(&opts.out.join(file), title, &panels, cols)?;
        }
    }
    let variants: Vec<Series> = [
        ("env-2", 16, "rpo_16"),
        ("env-2-om", 16, "rpo_16_om"),
        ("env-2-omc", 16, "rpo_16_omc"),
        ("env-2-omc", 25, "rpo_25_omc"),
    ]
    .iter()
    .filter_map(|&(p, n, label)| {
        let c = cells
            .iter()
            .find(|c| c.preset == p && c.swimmers == n && c.algo == "rpo")?;
        by_cell.get(&c.run_name(0)).map(|(ret, _)| Series {
            label: label.into(),
            points: ret.clone(),
        })
    })
    .collect();
    if !variants.is_empty() {
        let p = Panel {
            title: "om: bearing, 4 envs; omc: also curriculum".into(),
            x_label: "environment steps".into(),
            y_label: "absorbed".into(),
            series: variants,
        };
        plots::figure(
            &opts.out.join("fig5_env2_variants.png"),
            "env-2 variants (RPO): episodic return",
            &[p],
            1,
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_has_every_cell_once() {
        let mut seen = std::collections::HashSet::new();
        for c in CELLS {
            assert!(seen.insert(c.run_name(1)), "duplicate {}", c.label());
            assert!(sim::Preset::from_name(c.preset).is_some());
            assert!(c.paper <= c.swimmers as f64);
        }
        assert_eq!(CELLS.iter().filter(|c| c.preset == "env-2-omc").count(), 2);
    }

    #[test]
    fn episodes_csv_rows_parse() {
        let text = "episode,global_step,iteration,env,return,length\n0,348,1,0,0,348\n1,668,1,0,3,320\nbroken\n";
        assert_eq!(
            parse_episodes_csv(text),
            vec![(348.0, 0.0, 348.0), (668.0, 3.0, 320.0)]
        );
    }

    #[test]
    fn mean_std_by_hand() {
        assert_eq!(mean_std(&[1.0, 3.0]), (2.0, 1.0));
    }

    #[test]
    fn averaged_curve_takes_the_last_value_before_each_grid_point() {
        let seed = vec![(10.0, 1.0, 5.0), (60.0, 3.0, 7.0)];
        let c = averaged_curve(&[seed.clone(), seed], 1, 100);
        assert_eq!(c.first(), Some(&(10.0, 1.0)));
        assert_eq!(c.last(), Some(&(100.0, 2.0)));
    }
}
