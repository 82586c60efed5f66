//! The command line: `trainer [train|simulate|eval|export]`, parsed with clap.
//!
//! The command line is the only place that sees argv: each subcommand's arguments
//! become the values the commands take ([`TrainJob`], [`TableOptions`], paths and
//! counts). `trainer` with no subcommand is `trainer train` with every default. Every
//! float option is checked to be finite when parsed; the ranges are checked when the
//! run's configuration is built ([`crate::rundir::config::RunConfig::new`]), before
//! anything is written.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::{ArgMatches, Args, Command as ClapCommand, Parser, Subcommand};

use crate::commands::speed::SpeedOptions;
use crate::commands::table::TableOptions;
use crate::commands::train::{Start, TrainJob};
use crate::rundir::config::{RunOptions, RunSpec};

/// Learn, evaluate and export swarm navigation policies (PPO and RPO as cleanRL).
///
/// With no subcommand, trains the default run (env-0, 4 swimmers, PPO, seed 1, 1M steps)
/// into `runs/<name>/` and exports its controller file there.
#[derive(Debug, Parser)]
#[command(
    name = "trainer",
    version,
    about,
    long_about,
    args_conflicts_with_subcommands = true
)]
pub struct Cli {
    /// What to do (default: train).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Train a policy (or continue a stopped run with --resume).
    Train(Box<TrainArgs>),
    /// Replay an explicit scenario through the simulator and print every step as JSON Lines.
    Simulate(SimulateArgs),
    /// Evaluate a run's deterministic policy against the classical baseline.
    Eval(EvalArgs),
    /// Export a run's policy as a Rust source file for the controller crate.
    Export(ExportArgs),
    /// Train and evaluate every cell of the paper's Table 1 and write results/.
    Table(Box<TableArgs>),
    /// Draw one evaluation episode of a run (trajectories, absorbed swimmers, theta_m).
    Render(RenderArgs),
    /// Fastest delivery: steps to deliver every swimmer under the lower bound, a planner,
    /// the baseline and the policies, on the same episodes; writes results/speed/.
    Speed(Box<SpeedOptions>),
}

/// `trainer table`.
#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true, args_override_self = true)]
pub struct TableArgs {
    /// Seeds per cell (seeds --seed, --seed + 1, ...: 1..=K by default).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Runs trained at once, one per thread [default: the number of cores].
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output folder: table1.md, runs.csv, curves/, figures; run directories in `<out>/runs/`.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Only the cells whose name contains this text, e.g. "env-2-omc" or "n16-rpo".
    #[arg(long)]
    pub only: Option<String>,
    /// Train nothing: redraw table1.md, the curves and figures from the runs already finished.
    #[arg(long)]
    pub report_only: bool,
    /// A second sweep's output folder (our own settings) whose results fill the "best" columns.
    #[arg(long, value_name = "DIR")]
    pub best_from: Option<PathBuf>,
    /// The options of every run (`trainer train`'s, e.g. `--encoding ego` or `--shaping 0.1`).
    #[command(flatten)]
    pub run: RunOptions,
}

/// `trainer render`.
#[derive(Debug, Clone, Args)]
pub struct RenderArgs {
    /// Run directory (holds checkpoint.bin).
    #[arg(long)]
    pub run: PathBuf,
    /// Output picture: .png, or .svg.
    #[arg(long)]
    pub out: PathBuf,
    /// Evaluation episode index k (its reset seed follows `eval`'s scheme).
    #[arg(long, default_value_t = 0)]
    pub episode: u32,
    /// Evaluation seed [default: the run's seed].
    #[arg(long)]
    pub seed: Option<u64>,
}

/// `trainer train`.
#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true, args_override_self = true)]
pub struct TrainArgs {
    /// The run: preset, swarm size, algorithm and every option.
    #[command(flatten)]
    pub spec: RunSpec,
    /// Run directory (default: `runs/<preset>-n<swimmers>-<algo>-s<seed>`).
    #[arg(long, help_heading = "Run")]
    pub out: Option<PathBuf>,
    /// Continue the stopped run in this directory from its last checkpoint (its stored
    /// configuration is used; configuration options are not allowed).
    #[arg(long, value_name = "DIR", help_heading = "Run")]
    pub resume: Option<PathBuf>,
    /// Replace an existing run in --out instead of refusing.
    #[arg(long, help_heading = "Run")]
    pub force: bool,
    /// Stop (with a checkpoint) after this many iterations in this invocation; resume later with --resume.
    #[arg(long, help_heading = "Run")]
    pub stop_after: Option<u64>,
    /// Do not show the progress bar (a line per checkpoint is printed to stderr instead).
    #[arg(long, help_heading = "Run")]
    pub no_progress: bool,
}

/// Options that may accompany `train --resume` (everything else comes from the run).
const RESUME_OPTIONS: [&str; 3] = ["resume", "stop_after", "no_progress"];

impl TrainArgs {
    /// The invocation as a value. `matches` are the `train` subcommand's: with
    /// `--resume`, any configuration option given on the command line is an error that
    /// names it.
    pub fn job(self, matches: &ArgMatches) -> Result<TrainJob> {
        let start = match self.resume {
            Some(dir) => {
                let extra = given(
                    matches,
                    &Self::augment_args(ClapCommand::new("train")),
                    |id| !RESUME_OPTIONS.contains(&id),
                );
                if !extra.is_empty() {
                    let flags: Vec<&str> = extra.iter().map(|(flag, _)| flag.as_str()).collect();
                    bail!(
                        "--resume continues a run with its stored configuration; it cannot be combined with {}",
                        flags.join(", ")
                    );
                }
                Start::Resume(dir)
            }
            None => Start::New {
                spec: Box::new(self.spec),
                out: self.out,
                force: self.force,
            },
        };
        Ok(TrainJob {
            start,
            stop_after: self.stop_after,
            progress: !self.no_progress,
        })
    }
}

impl TableArgs {
    /// The sweep as a value; `matches` are the `table` subcommand's, for the record of
    /// the options given ([`TableOptions::extra`]).
    pub fn options(self, matches: &ArgMatches) -> TableOptions {
        let own = RunOptions::augment_args(ClapCommand::new("options"));
        let run_ids: Vec<String> = own
            .get_arguments()
            .map(|a| a.get_id().to_string())
            .collect();
        let extra = given(
            matches,
            &Self::augment_args(ClapCommand::new("table")),
            |id| {
                run_ids.iter().any(|r| r == id)
                    && !["total_timesteps", "eval_episodes"].contains(&id)
            },
        )
        .into_iter()
        .flat_map(|(flag, values)| std::iter::once(flag).chain(values))
        .collect();
        TableOptions {
            seeds: self.seeds,
            jobs: self
                .jobs
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
            out: self.out,
            only: self.only,
            report_only: self.report_only,
            best_from: self.best_from,
            options: self.run,
            extra,
        }
    }
}

/// The options of `cmd` given on the command line whose id passes `keep`, in the order
/// given: each as its `--long` spelling and the values as typed.
fn given(
    matches: &ArgMatches,
    cmd: &ClapCommand,
    keep: impl Fn(&str) -> bool,
) -> Vec<(String, Vec<String>)> {
    let mut found: Vec<(usize, String, Vec<String>)> = cmd
        .get_arguments()
        .filter(|a| keep(a.get_id().as_str()))
        .filter(|a| {
            matches.value_source(a.get_id().as_str())
                == Some(clap::parser::ValueSource::CommandLine)
        })
        .map(|a| {
            let id = a.get_id().as_str();
            let flag = format!(
                "--{}",
                a.get_long()
                    .map_or_else(|| id.replace('_', "-"), str::to_string)
            );
            let takes_values = a.get_action().takes_values();
            let values = if takes_values {
                matches
                    .get_raw(id)
                    .map(|v| v.map(|s| s.to_string_lossy().into_owned()).collect())
                    .unwrap_or_default()
            } else {
                Vec::new()
            };
            (matches.index_of(id).unwrap_or(usize::MAX), flag, values)
        })
        .collect();
    found.sort_by_key(|(at, _, _)| *at);
    found.into_iter().map(|(_, f, v)| (f, v)).collect()
}

/// `trainer simulate`.
#[derive(Debug, Clone, Args)]
pub struct SimulateArgs {
    /// Scenario file (JSON: swimmers, target, actions, optional params; see the README).
    #[arg(long)]
    pub scenario: PathBuf,
}

/// `trainer eval`.
#[derive(Debug, Clone, Args)]
pub struct EvalArgs {
    /// Run directory (holds checkpoint.bin).
    #[arg(long)]
    pub run: PathBuf,
    /// Number of evaluation episodes.
    #[arg(long, default_value_t = 100)]
    pub episodes: u32,
    /// Evaluation seed: episode k is reset with 1_000_000 + seed * 10_000 + k, disjoint from
    /// training's seeds [default: the run's seed].
    #[arg(long)]
    pub seed: Option<u64>,
}

/// `trainer export`.
#[derive(Debug, Clone, Args)]
pub struct ExportArgs {
    /// Run directory (holds checkpoint.bin).
    #[arg(long)]
    pub run: PathBuf,
    /// Output file: controller/src/policies/NAME.rs registers NAME in the mod.rs beside it
    /// (when there is one); the file name (a lowercase identifier) is the policy's name.
    #[arg(long)]
    pub out: PathBuf,
    /// Evaluation episodes for the metadata.
    #[arg(long, default_value_t = 100)]
    pub eval_episodes: u32,
    /// Seed of the evaluation and of the reference rollout [default: the run's seed].
    #[arg(long)]
    pub seed: Option<u64>,
}
