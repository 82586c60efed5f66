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
use clap::{ArgMatches, Args, Command as ClapCommand, FromArgMatches, Parser, Subcommand};

use crate::commands::bench::BenchOptions;
use crate::commands::distill::DistillOptions;
use crate::commands::paper_gap::PaperGapOptions;
use crate::commands::robustness::{RobustnessOptions, Subject};
use crate::commands::speed::SpeedOptions;
use crate::commands::table::TableOptions;
use crate::commands::train::{Start, TrainJob};
use crate::env::options::PresetName;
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
    /// Draw one evaluation episode of a run (trajectories, absorbed swimmers, theta_m), or animate it.
    Render(RenderArgs),
    /// Evaluate policies and the baseline across levels of each world effect and all together.
    Robustness(RobustnessArgs),
    /// Draw one run's learning curves (return, episode length, losses, entropy).
    Plot(PlotArgs),
    /// Fastest delivery: steps to deliver every swimmer under the lower bound, a planner,
    /// the baseline and the policies, on the same episodes; writes results/speed/.
    Speed(Box<SpeedOptions>),
    /// Distil a planner into a run's actor (behaviour cloning and DAgger): the planning
    /// reference in open space, the map planner on a map; `train --resume DIR` fine-tunes
    /// the run.
    Distill(Box<DistillArgs>),
    /// Speed of one training run: FLOP per step, the FMA peak, the pool's barrier cost,
    /// steps/s on 1 and 2 threads and the fraction of the peak.
    Bench(BenchArgs),
    /// One any-size policy (--net anysize) on env-2 with 1 to 64 swimmers beside the
    /// baseline and the per-N ego policies, with and without tracking dropouts; writes
    /// results/anysize/.
    Anysize(Box<crate::commands::anysize::AnySizeOptions>),
    /// The readings of the paper's setup SPEC did not adopt, on the random-target cells:
    /// trains what is missing and writes <out>.md and <out>.csv.
    PaperGap(PaperGapArgs),
}

/// `trainer distill`.
#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true, args_override_self = true)]
pub struct DistillArgs {
    /// The run the distilled actor starts: preset, swarm size, algorithm and every option
    /// (those of the fine-tuning that `train --resume` continues).
    #[command(flatten)]
    pub spec: RunSpec,
    /// The distillation.
    #[command(flatten)]
    pub distill: DistillOptions,
}

/// `trainer bench`.
#[derive(Debug, Clone, Args)]
pub struct BenchArgs {
    /// Environment steps of each timed run (env-0, 16 swimmers, PPO).
    #[arg(long, default_value_t = 204_800)]
    pub steps: u64,
    /// Timed runs per thread count; the median is reported.
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Thread counts to time (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [1usize, 2])]
    pub threads: Vec<usize>,
}

impl BenchArgs {
    /// The measurement as a value.
    pub fn options(self) -> BenchOptions {
        BenchOptions {
            steps: self.steps,
            repeats: self.repeats,
            threads: self.threads,
        }
    }
}

/// `trainer paper-gap`.
#[derive(Debug, Clone, Args)]
pub struct PaperGapArgs {
    /// Output: the runs in `<out>/runs/`, the report in `<out>.md` and `<out>.csv`.
    #[arg(long, default_value = "results/paper_gap")]
    pub out: PathBuf,
    /// Only the hypotheses whose name contains this text (e.g. "spec" or "envs").
    #[arg(long)]
    pub only: Option<String>,
    /// Train nothing: write the report from the runs already finished.
    #[arg(long)]
    pub report_only: bool,
}

impl PaperGapArgs {
    /// The sweep as a value: every hypothesis starts from the run options' defaults.
    pub fn options(self) -> Result<PaperGapOptions> {
        let defaults = RunOptions::augment_args(ClapCommand::new("options"))
            .try_get_matches_from(["options"])?;
        Ok(PaperGapOptions {
            out: self.out,
            base: RunOptions::from_arg_matches(&defaults)?,
            only: self.only,
            report_only: self.report_only,
        })
    }
}

/// `trainer robustness`.
#[derive(Debug, Clone, Args)]
pub struct RobustnessArgs {
    /// A run directory (holds checkpoint.bin) whose policy to evaluate; may be repeated.
    #[arg(long, value_name = "DIR")]
    pub run: Vec<PathBuf>,
    /// A policy compiled into controller::policies, by name; may be repeated.
    #[arg(long, value_name = "NAME")]
    pub policy: Vec<String>,
    /// Output folder: robustness.csv, robustness_all_in.png, robustness_steps.png, robustness.md.
    #[arg(long, default_value = "results/world")]
    pub out: PathBuf,
    /// Episodes per controller and level.
    #[arg(long, default_value_t = 100)]
    pub episodes: u32,
    /// Evaluation seed: episode k is reset with 1_000_000 + seed * 10_000 + k, as `eval`.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Threads [default: the number of cores].
    #[arg(long)]
    pub jobs: Option<usize>,
}

impl RobustnessArgs {
    /// The evaluation as a value; `matches` are the subcommand's, so that the policies
    /// keep the order they were named in (the order of their curves).
    pub fn options(self, matches: &ArgMatches) -> RobustnessOptions {
        let at = |id: &str| -> Vec<usize> {
            matches
                .indices_of(id)
                .map(|i| i.collect())
                .unwrap_or_default()
        };
        let (run_at, policy_at) = (at("run"), at("policy"));
        let mut subjects: Vec<(usize, Subject)> = self
            .policy
            .into_iter()
            .enumerate()
            .map(|(k, p)| {
                (
                    policy_at.get(k).copied().unwrap_or(usize::MAX),
                    Subject::Compiled(p),
                )
            })
            .chain(self.run.into_iter().enumerate().map(|(k, r)| {
                (
                    run_at.get(k).copied().unwrap_or(usize::MAX),
                    Subject::Run(r),
                )
            }))
            .collect();
        subjects.sort_by_key(|(i, _)| *i);
        let subjects = subjects.into_iter().map(|(_, s)| s).collect();
        RobustnessOptions {
            subjects,
            out: self.out,
            episodes: self.episodes,
            seed: self.seed,
            jobs: self
                .jobs
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        }
    }
}

/// `trainer plot`.
#[derive(Debug, Clone, Args)]
pub struct PlotArgs {
    /// Run directory (holds episodes.csv and metrics.csv).
    #[arg(long)]
    pub run: PathBuf,
    /// Output picture: .png, or .svg.
    #[arg(long)]
    pub out: PathBuf,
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
    /// Train the selected cells on this preset instead of their own (same swarm sizes and
    /// algorithms), e.g. `--only env-2-omc --preset env-3`: the realistic world's table.
    #[arg(long, value_enum)]
    pub preset: Option<PresetName>,
    /// Train nothing: redraw table1.md, the curves and figures from the runs already finished.
    #[arg(long)]
    pub report_only: bool,
    /// A second sweep's output folder (our own settings) whose results fill the "best" columns.
    #[arg(long, value_name = "DIR")]
    pub best_from: Option<PathBuf>,
    /// Train nothing: write a Slurm job-array script to FILE, one array task per run of the
    /// sweep (each `trainer table ... --cell K`); merge afterwards with --report-only.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["report_only", "cell"])]
    pub sbatch: Option<PathBuf>,
    /// Run only run K of the sweep (0-based: cells in table order, seeds within each), as a
    /// Slurm array task does: trains or resumes it and records its result, writes no table.
    #[arg(long, value_name = "K", conflicts_with = "report_only")]
    pub cell: Option<usize>,
    /// The options of every run (`trainer train`'s, e.g. `--encoding ego` or `--shaping 0.1`).
    #[command(flatten)]
    pub run: RunOptions,
}

/// `trainer render`.
#[derive(Debug, Clone, Args)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["run", "policy"])))]
pub struct RenderArgs {
    /// Run directory (holds checkpoint.bin).
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// A policy compiled into the controller crate instead of a run, by name (e.g.
    /// env_2_omc_n25_rpo_ego_s1): its preset, encoding and reference target half-width.
    #[arg(long, value_name = "NAME")]
    pub policy: Option<String>,
    /// Output picture: .png, .svg, or .gif (an animation of the episode).
    #[arg(long)]
    pub out: PathBuf,
    /// Picture format [default: from the --out file name].
    #[arg(long, value_enum)]
    pub format: Option<crate::commands::render::Format>,
    /// Evaluation episode index k (its reset seed follows `eval`'s scheme).
    #[arg(long, default_value_t = 0)]
    pub episode: u32,
    /// Evaluation seed [default: the run's seed].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Draw the episode in this map file (JSON, `sim::maps`) instead of the run's own map
    /// (env-4-* runs and policies).
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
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
    /// Train only the critic (the actor and log-std frozen) while the run is below this
    /// iteration: for a run started from a distilled actor (`trainer distill`), so that
    /// the critic knows the actor's values before the actor follows its advantages.
    /// Give it again when resuming such a run before that iteration.
    #[arg(long, value_name = "K", default_value_t = 0, help_heading = "Run")]
    pub critic_warmup: u64,
    /// Threads of the update [default: the number of cores]; not part of the run: any
    /// number gives the same bits.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..), help_heading = "Run")]
    pub threads: Option<u64>,
}

/// Options that may accompany `train --resume` (everything else comes from the run).
const RESUME_OPTIONS: [&str; 5] = [
    "resume",
    "stop_after",
    "no_progress",
    "critic_warmup",
    "threads",
];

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
            critic_warmup: self.critic_warmup,
            threads: self.threads.map_or_else(all_cores, |n| n as usize),
        })
    }
}

/// The number of cores (`std::thread::available_parallelism`, 1 if unknown).
pub fn all_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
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
        .flat_map(|(flag, values)| std::iter::once(flag).chain(values));
        // The preset a sweep's cells run on is part of what its folder holds.
        let extra = self
            .preset
            .map(|p| vec!["--preset".to_string(), p.name().to_string()])
            .unwrap_or_default()
            .into_iter()
            .chain(extra)
            .collect();
        // The sweep as given, for the array tasks of --sbatch: everything but the options
        // that say what this invocation does.
        let sweep = given(
            matches,
            &Self::augment_args(ClapCommand::new("table")),
            |id| !["sbatch", "cell", "report_only", "jobs"].contains(&id),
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
            preset: self.preset,
            report_only: self.report_only,
            best_from: self.best_from,
            options: self.run,
            extra,
            sbatch: self.sbatch,
            cell: self.cell,
            sweep,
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
    /// Run the scenario among the walls of this map file (JSON, `sim::maps`): its obstacles,
    /// bounds and flow.
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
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
    /// Evaluate in this map file (JSON, `sim::maps`) instead of the run's own map (env-4-*
    /// runs); writes DIR/eval-<file stem>.json.
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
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
