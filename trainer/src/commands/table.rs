//! `trainer table`: every cell of the paper's Table 1, trained with K seeds,
//! evaluated beside the classical baseline, summarised as `table1.md`, learning
//! curves (CSV) and figures laid out as the paper's figures 2-5.
//!
//! Each cell and seed is an ordinary run directory under `<out>/runs/`, trained
//! by the same code as `trainer train`. A run that is complete and evaluated is
//! not trained again, and a stopped one continues from its last checkpoint, so
//! an interrupted sweep picks up where it stopped. Runs are spread over `--jobs`
//! threads (a rayon pool), one run per thread (each run itself is single-threaded, so a
//! run's result does not depend on how many run beside it); every output is written in
//! the table's order, whatever order the runs finish in.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::iter::{ParallelBridge, ParallelIterator};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use super::eval::{self, EvalReport};
use super::plots::{self, Panel, Series};
use super::train::{train, Start, TrainJob};
use crate::algo::config::Algo;
use crate::env::options::PresetName;
use crate::rundir::atomic::write_atomic;
use crate::rundir::checkpoint::Checkpoint;
use crate::rundir::config::{RunOptions, RunSpec};
use crate::rundir::metrics::{csv_float, csv_one_decimal, from_csv, to_csv};

/// One cell of Table 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    /// Preset.
    pub preset: PresetName,
    /// Swimmer count.
    pub swimmers: usize,
    /// Algorithm.
    pub algo: Algo,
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
            self.algo.name().to_uppercase()
        )
    }

    /// The run of seed `seed` of this cell with the sweep's `options`: a value, built
    /// as `trainer train --preset P --swimmers N --algo A --seed S` with the options
    /// would build it.
    pub fn spec(&self, seed: u64, options: &RunOptions) -> RunSpec {
        let mut options = options.clone();
        options.hyper.ppo.seed = seed;
        RunSpec {
            preset: self.preset,
            swimmers: self.swimmers,
            algo: self.algo,
            options,
        }
    }
}

const fn cell(preset: PresetName, swimmers: usize, algo: Algo, paper: f64) -> Cell {
    Cell {
        preset,
        swimmers,
        algo,
        paper,
    }
}

use PresetName as P;

/// The 33 cells of the paper's Table 1, with the values the paper reports.
pub const CELLS: [Cell; 33] = [
    cell(P::Env0, 4, Algo::Ppo, 4.0),
    cell(P::Env0, 9, Algo::Ppo, 9.0),
    cell(P::Env0, 16, Algo::Ppo, 16.0),
    cell(P::Env0, 4, Algo::Rpo, 4.0),
    cell(P::Env0, 9, Algo::Rpo, 8.9),
    cell(P::Env0, 16, Algo::Rpo, 13.9),
    cell(P::Env1a, 4, Algo::Ppo, 3.9),
    cell(P::Env1a, 9, Algo::Ppo, 8.6),
    cell(P::Env1a, 16, Algo::Ppo, 15.6),
    cell(P::Env1a, 4, Algo::Rpo, 3.7),
    cell(P::Env1a, 9, Algo::Rpo, 8.5),
    cell(P::Env1a, 16, Algo::Rpo, 15.1),
    cell(P::Env1b, 4, Algo::Ppo, 4.0),
    cell(P::Env1b, 9, Algo::Ppo, 7.8),
    cell(P::Env1b, 16, Algo::Ppo, 11.8),
    cell(P::Env1b, 4, Algo::Rpo, 3.9),
    cell(P::Env1b, 9, Algo::Rpo, 8.9),
    cell(P::Env1b, 16, Algo::Rpo, 15.9),
    cell(P::Env1c, 4, Algo::Ppo, 4.0),
    cell(P::Env1c, 9, Algo::Ppo, 9.0),
    cell(P::Env1c, 16, Algo::Ppo, 11.9),
    cell(P::Env1c, 4, Algo::Rpo, 4.0),
    cell(P::Env1c, 9, Algo::Rpo, 8.9),
    cell(P::Env1c, 16, Algo::Rpo, 11.9),
    cell(P::Env2, 4, Algo::Ppo, 0.2),
    cell(P::Env2, 9, Algo::Ppo, 0.9),
    cell(P::Env2, 16, Algo::Ppo, 2.7),
    cell(P::Env2, 4, Algo::Rpo, 3.9),
    cell(P::Env2, 9, Algo::Rpo, 8.5),
    cell(P::Env2, 16, Algo::Rpo, 14.1),
    cell(P::Env2Om, 16, Algo::Rpo, 14.6),
    cell(P::Env2Omc, 16, Algo::Rpo, 15.8),
    cell(P::Env2Omc, 25, Algo::Rpo, 24.5),
];

/// What `trainer table` does.
#[derive(Debug, Clone)]
pub struct TableOptions {
    /// Seeds per cell: `seed..seed + seeds`, `seed` the options' (1 by default).
    pub seeds: u64,
    /// Runs trained at once.
    pub jobs: usize,
    /// Output folder (`table1.md`, `curves/`, figures, `runs/`).
    pub out: PathBuf,
    /// Only the cells whose label contains this text (all when `None`).
    pub only: Option<String>,
    /// Train the selected cells on this preset instead of their own (their swarm sizes
    /// and algorithms, e.g. env-2-omc's cells in env-3's realistic world).
    pub preset: Option<PresetName>,
    /// The options of every run (steps, evaluation episodes, the "best" settings), the
    /// seed aside (each cell sets its own).
    pub options: RunOptions,
    /// How `options` differ from the defaults, as the command line spells them
    /// (`--encoding ego`), steps and evaluation episodes aside: recorded in
    /// `settings.json` and shown in `table1.md`, never parsed.
    pub extra: Vec<String>,
    /// A second sweep's output folder (run with our own settings) whose results
    /// fill the table's "best" columns.
    pub best_from: Option<PathBuf>,
    /// Train nothing: redraw the outputs from the runs already finished.
    pub report_only: bool,
    /// Train nothing: write a Slurm job-array script here ([`sbatch_script`]).
    pub sbatch: Option<PathBuf>,
    /// Run only this run of the sweep's list ([`sweep_runs`]), an array task's share.
    pub cell: Option<usize>,
    /// The sweep's options as given on the command line (`--out results --seeds 2 ...`),
    /// for the array tasks' command line; never parsed here.
    pub sweep: Vec<String>,
}

/// What a sweep was run with, stored as `<out>/settings.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SweepSettings {
    /// Seeds per cell.
    pub seeds: u64,
    /// Environment steps per run.
    pub steps: u64,
    /// How every run's options differ from the defaults ([`TableOptions::extra`]).
    pub extra: Vec<String>,
    /// Wall time of every invocation that trained, added up (s).
    #[serde(default)]
    pub wall_seconds: f64,
}

/// One row of `runs.csv`: a finished run of a cell.
#[derive(Debug, Clone, Default, Serialize)]
struct RunsRow {
    preset: PresetName,
    swimmers: usize,
    algo: Algo,
    seed: u64,
    #[serde(with = "csv_float")]
    paper: f64,
    #[serde(with = "csv_float")]
    return_last100: f64,
    #[serde(with = "csv_float")]
    eval_absorbed: f64,
    #[serde(with = "csv_float")]
    eval_success: f64,
    #[serde(with = "csv_float")]
    baseline_absorbed: f64,
    #[serde(with = "csv_float")]
    baseline_success: f64,
    /// Mean evaluation episode length (steps to finish; empty for a run evaluated
    /// before this column existed).
    #[serde(with = "csv_float")]
    eval_steps: f64,
    /// The baseline's, on the same episodes.
    #[serde(with = "csv_float")]
    baseline_steps: f64,
    steps: u64,
    #[serde(with = "csv_one_decimal")]
    train_seconds: f64,
}

/// One point of a learning curve: a row of `curves/<cell>.csv` (with the seed's rank),
/// or the columns of an `episodes.csv` row it is read from (without).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct CurveRow {
    /// 1 for the cell's first seed with episodes, 2 for the next...
    #[serde(skip_serializing_if = "Option::is_none", default)]
    seed: Option<usize>,
    #[serde(with = "csv_float")]
    global_step: f64,
    #[serde(rename = "return", with = "csv_float")]
    ret: f64,
    #[serde(with = "csv_float")]
    length: f64,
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
    /// Deterministic evaluation: mean episode length (steps; NaN for a result written
    /// before it was recorded).
    #[serde(default = "not_recorded")]
    pub eval_steps: f64,
    /// Baseline controller: mean episode length (steps).
    #[serde(default = "not_recorded")]
    pub baseline_steps: f64,
    /// Environment steps trained.
    pub steps: u64,
    /// Training wall time (s).
    pub train_seconds: f64,
}

fn not_recorded() -> f64 {
    f64::NAN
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
    let start = if Checkpoint::load(&dir).is_ok() {
        Start::Resume(dir.clone())
    } else {
        Start::New {
            spec: Box::new(cell.spec(seed, &opts.options)),
            out: Some(dir.clone()),
            force: true,
        }
    };
    let job = TrainJob {
        start,
        stop_after: None,
        progress: false,
        critic_warmup: 0,
        threads: 1,
    };
    let outcome = train(&job).with_context(|| format!("training {}", cell.run_name(seed)))?;
    if !outcome.complete {
        bail!("run {} stopped before its last iteration", dir.display());
    }
    let ck = Checkpoint::load(&dir)?;
    let (report, _): (EvalReport, _) =
        eval::eval_run(&dir, opts.options.eval_episodes, None, None)?;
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

/// The sweep's runs in order, `(index into cells, seed)`: cell by cell in table order, the
/// seeds within each. Run `K` of this list is what `--cell K` trains.
pub(crate) fn sweep_runs(cells: &[Cell], opts: &TableOptions) -> Vec<(usize, u64)> {
    (0..cells.len())
        .flat_map(|c| seeds(opts).map(move |s| (c, s)))
        .collect()
}

/// Quotes `s` for a POSIX shell.
fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The Slurm batch script of a sweep of `runs` runs: a job array with one task per run,
/// each `trainer table <the sweep's options> --cell $SLURM_ARRAY_TASK_ID --jobs 1`, run
/// from `cwd` with the trainer binary `exe`.
///
/// A task that is killed or times out leaves its last checkpoint; resubmitting (or
/// Slurm's requeue) continues from it, and a finished run is reused, so submitting the
/// script twice trains nothing twice. Logs go to `<out>/slurm/`.
pub fn sbatch_script(opts: &TableOptions, runs: usize, exe: &Path, cwd: &Path) -> String {
    let out = opts.out.display().to_string();
    let args: Vec<String> = opts.sweep.iter().map(|a| shell_quote(a)).collect();
    format!(
        "#!/bin/bash\n\
         # Written by `trainer table --sbatch`: the sweep as a Slurm job array, one task per run.\n\
         # Submit with `sbatch FILE`; merge the results with `trainer table <the same options> --report-only`.\n\
         #SBATCH --job-name=swarmnav-table\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --output={log}/%A_%a.out\n\
         #SBATCH --open-mode=append\n\
         #SBATCH --requeue\n\
         set -euo pipefail\n\
         cd {cwd}\n\
         exec {exe} table {args} --cell \"$SLURM_ARRAY_TASK_ID\" --jobs 1\n",
        last = runs.saturating_sub(1),
        log = shell_quote(&format!("{}/slurm", cwd.join(&out).display())),
        cwd = shell_quote(&cwd.display().to_string()),
        exe = shell_quote(&exe.display().to_string()),
        args = args.join(" "),
    )
}

/// Writes the sweep's batch script to `path` (atomically) and creates its log folder.
fn write_sbatch(path: &Path, opts: &TableOptions, runs: usize) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot find the trainer binary's path")?;
    let cwd = std::env::current_dir().context("cannot read the current directory")?;
    let logs = opts.out.join("slurm");
    std::fs::create_dir_all(&logs)
        .with_context(|| format!("cannot create the log folder {}", logs.display()))?;
    write_atomic(path, sbatch_script(opts, runs, &exe, &cwd).as_bytes())?;
    eprintln!(
        "{runs} array tasks; submit with `sbatch {}`, then merge with --report-only",
        path.display()
    );
    Ok(path.to_path_buf())
}

/// The seeds of every cell.
fn seeds(opts: &TableOptions) -> std::ops::Range<u64> {
    let first = opts.options.hyper.ppo.seed;
    first..first.saturating_add(opts.seeds)
}

pub(crate) fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, var.sqrt())
}

/// What [`train_all`] hands back: the finished runs by `(index into cells, seed)`, and
/// the runs that failed, in the same order.
pub(crate) struct SweepOutcome {
    /// The finished runs.
    pub results: BTreeMap<(usize, u64), RunResult>,
    /// One line per failed run (`<run>: <error>`).
    pub errors: Vec<String>,
    /// Wall time of every invocation that trained, added up (s).
    pub wall_seconds: f64,
}

/// Checks the sweep's counts, creates its folder and checks (and, unless `--report-only`,
/// records) its settings: a folder holds one sweep's settings, so that runs of other
/// settings are never mixed into one table.
pub(crate) fn open_sweep(opts: &TableOptions) -> Result<SweepSettings> {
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
    let steps = opts.options.hyper.ppo.total_timesteps;
    let settings = SweepSettings {
        seeds: opts.seeds,
        steps,
        extra: opts.extra.clone(),
        wall_seconds: previous.as_ref().map_or(0.0, |p| p.wall_seconds),
    };
    if let Some(p) = &previous {
        if p.steps != steps || p.extra != opts.extra {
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
    Ok(settings)
}

/// Runs the sweep and writes every output. Returns the path of `table1.md`.
pub fn table(opts: &TableOptions) -> Result<PathBuf> {
    let settings = open_sweep(opts)?;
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
        .map(|c| Cell {
            preset: opts.preset.unwrap_or(c.preset),
            ..*c
        })
        .collect();
    if cells.is_empty() {
        bail!("--only {:?} matches no cell", opts.only);
    }
    let jobs = sweep_runs(&cells, opts);
    if let Some(path) = &opts.sbatch {
        return write_sbatch(path, opts, jobs.len());
    }
    if let Some(k) = opts.cell {
        let Some(&(c, seed)) = jobs.get(k) else {
            bail!(
                "--cell {k}: the sweep has {} runs, numbered 0 to {}",
                jobs.len(),
                jobs.len() - 1
            );
        };
        let (r, _) = run_one(&cells[c], seed, opts)?;
        eprintln!(
            "run {k} of {}: {} return {:.2}, eval {:.2}",
            jobs.len(),
            r.run,
            r.return_last100,
            r.eval_absorbed
        );
        return Ok(opts.out.join("runs").join(&r.run));
    }
    let SweepOutcome {
        results,
        errors,
        wall_seconds: wall,
    } = train_all(opts, &cells, &jobs, settings)?;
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

/// Trains (or reuses) the runs `jobs` (`(index into cells, seed)`) of the sweep opened
/// by [`open_sweep`] on `opts.jobs` threads, with a progress bar, and adds this
/// invocation's wall time to the settings if it trained anything. With `--report-only`
/// nothing is trained and unfinished runs are skipped. A failed run is reported, not
/// fatal: the others go on.
pub(crate) fn train_all(
    opts: &TableOptions,
    cells: &[Cell],
    jobs: &[(usize, u64)],
    mut settings: SweepSettings,
) -> Result<SweepOutcome> {
    let settings_path = opts.out.join("settings.json");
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
    let trained = AtomicUsize::new(0);
    let results: Mutex<BTreeMap<(usize, u64), RunResult>> = Mutex::new(BTreeMap::new());
    // Keyed like the results, so that the report lists failures in the table's order.
    let errors: Mutex<BTreeMap<(usize, u64), String>> = Mutex::new(BTreeMap::new());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.min(jobs.len()).max(1))
        .thread_name(|i| format!("table-{i}"))
        .build()
        .context("cannot start the sweep's threads")?;
    // `par_bridge` hands the runs out in the table's order, one at a time, to whichever
    // thread is free; each run is single-threaded, so its result does not depend on
    // what runs beside it.
    pool.install(|| {
        jobs.iter().par_bridge().for_each(|&(c, seed)| {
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
                        .map(|mut m| m.insert((c, seed), format!("{}: {e:#}", cell.run_name(seed))))
                        .ok();
                }
            }
            bar.inc(1);
        });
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
    Ok(SweepOutcome {
        results: results
            .into_inner()
            .map_err(|_| anyhow!("a run thread panicked"))?,
        errors: errors
            .into_inner()
            .map_err(|_| anyhow!("a run thread panicked"))?
            .into_values()
            .collect(),
        wall_seconds: settings.wall_seconds,
    })
}

fn write_outputs(
    opts: &TableOptions,
    cells: &[Cell],
    results: &BTreeMap<(usize, u64), RunResult>,
    wall: f64,
) -> Result<PathBuf> {
    let mut md = String::new();
    match opts.preset {
        None => {
            let _ = writeln!(md, "# Table 1, reproduced\n");
        }
        Some(p) => {
            let _ = writeln!(
                md,
                "# Table 1's cells on {p}\n\nThe selected cells of the paper's Table 1 (swarm size, algorithm) trained on \
                 preset {p} instead of their own; `paper` is the paper's value for the cell's own preset, in the ideal world.\n"
            );
        }
    }
    let _ = writeln!(
        md,
        "Produced by `trainer table --seeds {} --jobs {} --steps {}{}{}`. {}Return: mean +- std over seeds of the \
         mean undiscounted return (swimmers absorbed) of the last 100 training episodes. Eval: the policy's mean \
         action over {} episodes on seeds disjoint from training (mean absorbed, and the share of episodes with \
         every swimmer absorbed); {} on the same episodes beside it; eval steps: the \
         mean length of the evaluation episodes (steps to finish), the baseline's in brackets. A cell is \
         marked `<` where our mean return falls short of the paper's value.\n",
        opts.seeds,
        opts.jobs,
        opts.options.hyper.ppo.total_timesteps,
        opts.only.as_ref().map(|o| format!(" --only {o}")).unwrap_or_default(),
        if opts.extra.is_empty() { String::new() } else { format!(" {}", opts.extra.join(" ")) },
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
        opts.options.eval_episodes,
        match opts.preset.and_then(|p| p.preset().map()) {
            Some(_) => "the planning baseline (`controller::Planner`: a grid path, the nearest-free rule toward a waypoint in sight) as the baseline",
            None => "the classical baseline controller",
        },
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
                 (`trainer table --out {} --seeds {} --steps {} {extra}`); return and deterministic eval as above, \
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
    let _ = writeln!(md, "| preset | N | algo | paper | return (ours) | eval absorbed | eval all-in | baseline absorbed | baseline all-in | eval steps (baseline) | steps | train time per run |{best_head}");
    let _ = writeln!(
        md,
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |{best_rule}"
    );
    let mut csv_rows: Vec<RunsRow> = Vec::new();
    for (c, cell) in cells.iter().enumerate() {
        let runs: Vec<&RunResult> = results.range((c, 0)..(c + 1, 0)).map(|(_, r)| r).collect();
        csv_rows.extend(runs.iter().map(|r| RunsRow {
            preset: cell.preset,
            swimmers: cell.swimmers,
            algo: cell.algo,
            seed: r.seed,
            paper: cell.paper,
            return_last100: r.return_last100,
            eval_absorbed: r.eval_absorbed,
            eval_success: r.eval_success,
            baseline_absorbed: r.baseline_absorbed,
            baseline_success: r.baseline_success,
            eval_steps: r.eval_steps,
            baseline_steps: r.baseline_steps,
            steps: r.steps,
            train_seconds: r.train_seconds,
        }));
        if runs.is_empty() {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | (no finished run) | | | | | | | |",
                cell.preset,
                cell.swimmers,
                cell.algo.name().to_uppercase(),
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
        let (est, _) = col(&|r| r.eval_steps);
        let (bst, _) = col(&|r| r.baseline_steps);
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
            "| {} | {} | {} | {} | {ret:.2} +- {ret_sd:.2}{short} | {ev:.2} +- {ev_sd:.2} | {:.0}% | {ba:.2} | {:.0}% | {est:.0} ({bst:.0}) | {} | {secs:.0} s |{best_cols}",
            cell.preset,
            cell.swimmers,
            cell.algo.name().to_uppercase(),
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
    let csv = to_csv(&csv_rows).context("cannot encode runs.csv")?;
    write_atomic(&opts.out.join("runs.csv"), csv.as_bytes())?;
    write_atomic(&md_path, md.as_bytes())?;
    Ok(md_path)
}

/// Learning curves of one cell: for each seed, (global step, episodic return,
/// length) of every training episode.
fn cell_episodes(opts: &TableOptions, cell: &Cell) -> Vec<Vec<(f64, f64, f64)>> {
    // From episodes.csv rather than the checkpoint, so that figures can be drawn
    // again by a later trainer build whose checkpoint format differs.
    seeds(opts)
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

/// `(global_step, return, length)` of every row of an `episodes.csv`, read by column
/// name ([`crate::rundir::metrics::EpisodeRow`]'s); rows that do not parse are skipped.
pub(crate) fn parse_episodes_csv(text: &str) -> Vec<(f64, f64, f64)> {
    from_csv::<CurveRow>(text)
        .into_iter()
        .map(|r| (r.global_step, r.ret, r.length))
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
        let rows: Vec<CurveRow> = seeds
            .iter()
            .enumerate()
            .flat_map(|(k, eps)| {
                eps.iter().map(move |e| CurveRow {
                    seed: Some(k + 1),
                    global_step: e.0,
                    ret: e.1,
                    length: e.2,
                })
            })
            .collect();
        let csv = to_csv(&rows).context("cannot encode a learning curve")?;
        write_atomic(
            &curves_dir.join(format!("{}.csv", cell.run_name(0).trim_end_matches("-s0"))),
            csv.as_bytes(),
        )?;
        by_cell.insert(
            cell.run_name(0),
            (
                averaged_curve(&seeds, 1, opts.options.hyper.ppo.total_timesteps),
                averaged_curve(&seeds, 2, opts.options.hyper.ppo.total_timesteps),
            ),
        );
    }
    // One panel: a line per swimmer count of `preset` and `algo`, the averaged
    // return (`lengths` false) or episode length (true) against steps.
    let panel = |title: &str, preset: PresetName, algo: Algo, lengths: bool| Panel {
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
    let returns = |title: &str, preset: PresetName, algo: Algo| panel(title, preset, algo, false);
    let figs: [(&str, &str, Vec<Panel>, usize); 3] = [
        (
            "fig2_env0.png",
            "env-0: fixed target, full state",
            vec![
                panel("(a) episodic length, PPO", P::Env0, Algo::Ppo, true),
                returns("(b) episodic return, PPO", P::Env0, Algo::Ppo),
                panel("(c) episodic length, RPO", P::Env0, Algo::Rpo, true),
                returns("(d) episodic return, RPO", P::Env0, Algo::Rpo),
            ],
            2,
        ),
        (
            "fig3_env1.png",
            "state modification: episodic return",
            vec![
                returns("(a) PPO, env-1a", P::Env1a, Algo::Ppo),
                returns("(b) PPO, env-1b", P::Env1b, Algo::Ppo),
                returns("(c) PPO, env-1c", P::Env1c, Algo::Ppo),
                returns("(d) RPO, env-1a", P::Env1a, Algo::Rpo),
                returns("(e) RPO, env-1b", P::Env1b, Algo::Rpo),
                returns("(f) RPO, env-1c", P::Env1c, Algo::Rpo),
            ],
            3,
        ),
        (
            "fig4_env2.png",
            "env-2: random target, episodic return",
            vec![
                returns("(a) PPO", P::Env2, Algo::Ppo),
                returns("(b) RPO", P::Env2, Algo::Rpo),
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
        (P::Env2, 16, "rpo_16"),
        (P::Env2Om, 16, "rpo_16_om"),
        (P::Env2Omc, 16, "rpo_16_omc"),
        (P::Env2Omc, 25, "rpo_25_omc"),
    ]
    .iter()
    .filter_map(|&(p, n, label)| {
        let c = cells
            .iter()
            .find(|c| c.preset == p && c.swimmers == n && c.algo == Algo::Rpo)?;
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

            assert!(c.paper <= c.swimmers as f64);
        }
        assert_eq!(CELLS.iter().filter(|c| c.preset == P::Env2Omc).count(), 2);
    }

    #[test]
    fn episodes_csv_rows_parse() {
        let text = "episode,global_step,iteration,env,return,length\n0,348,1,0,0,348\n1,668,1,0,3,320\nbroken\n";
        assert_eq!(
            parse_episodes_csv(text),
            vec![(348.0, 0.0, 348.0), (668.0, 3.0, 320.0)]
        );
    }

    /// A tiny sweep of env-0 n=4 (PPO and RPO) with 2 seeds in `out`.
    fn tiny_sweep(out: &Path, cell: Option<usize>) -> TableOptions {
        use clap::{Args, FromArgMatches};
        let argv = [
            "x",
            "--steps",
            "256",
            "--num-steps",
            "64",
            "--eval-episodes",
            "2",
            "--checkpoint-every",
            "1",
        ];
        let m = RunOptions::augment_args(clap::Command::new("x")).get_matches_from(argv);
        TableOptions {
            seeds: 2,
            jobs: 1,
            out: out.to_path_buf(),
            only: Some("env-0-n4-".into()),
            preset: None,
            options: RunOptions::from_arg_matches(&m).unwrap(),
            extra: Vec::new(),
            best_from: None,
            report_only: false,
            sbatch: None,
            cell,
            sweep: vec![
                "--out".into(),
                out.display().to_string(),
                "--only".into(),
                "env-0 n=4".into(),
            ],
        }
    }

    fn result_without_time(dir: &Path) -> serde_json::Value {
        let text = std::fs::read_to_string(dir.join("table-result.json")).unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        v.as_object_mut().unwrap().remove("train_seconds");
        v
    }

    #[test]
    fn a_cell_task_resumes_a_killed_run_and_is_safe_to_run_twice() {
        let tmp = tempfile::tempdir().unwrap();
        let (fresh, killed) = (tmp.path().join("fresh"), tmp.path().join("killed"));
        // Run 3 of the list is the second cell's (RPO) second seed.
        let dir = table(&tiny_sweep(&fresh, Some(3))).unwrap();
        assert_eq!(dir, fresh.join("runs/env-0-n4-rpo-s2"));
        // A task killed after one iteration leaves its checkpoint; the next task resumes it.
        let cells: Vec<Cell> = CELLS
            .iter()
            .filter(|c| c.run_name(0).contains("env-0-n4-"))
            .copied()
            .collect();
        let opts = tiny_sweep(&killed, Some(3));
        let run = killed.join("runs/env-0-n4-rpo-s2");
        let stopped = train(&TrainJob {
            start: Start::New {
                spec: Box::new(cells[1].spec(2, &opts.options)),
                out: Some(run.clone()),
                force: false,
            },
            stop_after: Some(1),
            progress: false,
            critic_warmup: 0,
            threads: 1,
        })
        .unwrap();
        assert!(!stopped.complete);
        assert_eq!(table(&opts).unwrap(), run);
        assert_eq!(result_without_time(&run), result_without_time(&dir));
        // Twice: the finished run is reused, not trained again.
        let before = std::fs::read(run.join("checkpoint.bin")).unwrap();
        table(&opts).unwrap();
        assert_eq!(std::fs::read(run.join("checkpoint.bin")).unwrap(), before);
        let err = table(&tiny_sweep(&killed, Some(4))).unwrap_err();
        assert_eq!(
            err.to_string(),
            "--cell 4: the sweep has 4 runs, numbered 0 to 3"
        );
    }

    #[test]
    fn the_sbatch_script_runs_one_cell_per_array_task() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("sweep");
        let script_path = tmp.path().join("sweep.sbatch");
        let mut opts = tiny_sweep(&out, None);
        opts.sbatch = Some(script_path.clone());
        assert_eq!(table(&opts).unwrap(), script_path);
        let script = std::fs::read_to_string(&script_path).unwrap();
        assert!(script.starts_with("#!/bin/bash\n"));
        assert!(script.contains("#SBATCH --array=0-3\n"), "{script}");
        assert!(script.contains("#SBATCH --requeue\n"));
        assert!(script.contains(" table --out "));
        assert!(script.contains(" --only 'env-0 n=4' --cell \"$SLURM_ARRAY_TASK_ID\" --jobs 1\n"));
        assert!(
            out.join("slurm").is_dir(),
            "the log folder exists before sbatch runs"
        );
        assert!(
            !out.join("runs").read_dir().unwrap().any(|_| true),
            "nothing trained"
        );
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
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
