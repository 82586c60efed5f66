//! The command line: `trainer [train|simulate|eval|export]`, parsed with clap.
//!
//! `trainer` with no subcommand is `trainer train` with every default. Every float
//! option is checked to be finite when parsed; the ranges are checked when the run's
//! configuration is built ([`crate::commands::train::build_config`]), before anything is written.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::algo::config::{Algo, PpoConfig, RpoConfig};

/// Parses a finite `f32` (clap accepts `NaN` and `inf` otherwise).
fn finite_f32(s: &str) -> Result<f32, String> {
    let v: f32 = s.trim().parse().map_err(|e| format!("not a number: {e}"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("must be a finite number, got {s}"))
    }
}

/// Parses a finite `f64`.
fn finite_f64(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|e| format!("not a number: {e}"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("must be a finite number, got {s}"))
    }
}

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
    Table(TableArgs),
    /// Draw one evaluation episode of a run (trajectories, absorbed swimmers, theta_m).
    Render(RenderArgs),
}

/// `trainer table`.
#[derive(Debug, Clone, Args)]
pub struct TableArgs {
    /// Seeds per cell (seeds 1..=K).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Runs trained at once, one per thread [default: the number of cores].
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output folder: table1.md, runs.csv, curves/, figures; run directories in `<out>/runs/`.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Environment steps per run (the paper: 1M).
    #[arg(long, default_value_t = 1_000_000)]
    pub steps: u64,
    /// Deterministic evaluation episodes per run.
    #[arg(long, default_value_t = 100)]
    pub eval_episodes: u32,
    /// Only the cells whose name contains this text, e.g. "env-2-omc" or "n16-rpo".
    #[arg(long)]
    pub only: Option<String>,
    /// Train nothing: redraw table1.md, the curves and figures from the runs already finished.
    #[arg(long)]
    pub report_only: bool,
    /// A second sweep's output folder (our own settings) whose results fill the "best" columns.
    #[arg(long, value_name = "DIR")]
    pub best_from: Option<PathBuf>,
    /// Extra `trainer train` options for every run, after `--`, e.g. `-- --shaping 0.1`.
    #[arg(last = true)]
    pub extra: Vec<String>,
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

/// The learning algorithm on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AlgoArg {
    /// Proximal policy optimisation.
    Ppo,
    /// Robust policy optimisation (PPO with a perturbed action mean in the update).
    Rpo,
}

impl From<AlgoArg> for Algo {
    fn from(a: AlgoArg) -> Algo {
        match a {
            AlgoArg::Ppo => Algo::Ppo,
            AlgoArg::Rpo => Algo::Rpo,
        }
    }
}

/// `trainer train`.
#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true, args_override_self = true)]
pub struct TrainArgs {
    /// Environment preset: env-0, env-1a, env-1b, env-1c, env-2, env-2-om, env-2-omc.
    #[arg(long, default_value = "env-0")]
    pub preset: String,
    /// Number of swimmers (1..=64).
    #[arg(long, default_value_t = 4)]
    pub swimmers: usize,
    /// Observation encoding instead of the preset's: full, positions, mean, mean-free,
    /// full-bearing, relative (target-relative positions and absorbed flags; ours), or
    /// ego (relative, turned so that the target lies along +x, with the action read as
    /// an angle from that bearing; ours).
    #[arg(long)]
    pub encoding: Option<String>,
    /// Learning algorithm.
    #[arg(long, value_enum, default_value_t = AlgoArg::Ppo)]
    pub algo: AlgoArg,
    /// Seed of the run (networks, action noise, minibatches; environment i uses seed + i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Total environment steps (summed over the parallel environments).
    #[arg(long, default_value_t = 1_000_000)]
    pub steps: u64,
    /// Run directory (default: `runs/<preset>-n<swimmers>-<algo>-s<seed>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the stopped run in this directory from its last checkpoint (its stored
    /// configuration is used; configuration options are not allowed).
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Replace an existing run in --out instead of refusing.
    #[arg(long)]
    pub force: bool,
    /// Write a checkpoint (and refresh the metrics files) every this many iterations, and at the end
    /// (one checkpoint of a 1M-step env-0 run costs ~20 ms, mostly fsync and the metrics rewrite;
    /// every 50 iterations keeps that near 1% of the run).
    #[arg(long, default_value_t = 50)]
    pub checkpoint_every: u64,
    /// Stop (with a checkpoint) after this many iterations in this invocation; resume later with --resume.
    #[arg(long)]
    pub stop_after: Option<u64>,
    /// Evaluation episodes for the exported controller's metadata at the end.
    #[arg(long, default_value_t = 100)]
    pub eval_episodes: u32,
    /// Do not show the progress bar (a line per checkpoint is printed to stderr instead).
    #[arg(long)]
    pub no_progress: bool,
    /// Hyperparameters.
    #[command(flatten)]
    pub hyper: HyperArgs,
    /// Physical constants.
    #[command(flatten)]
    pub physics: PhysicsArgs,
    /// Target and curriculum.
    #[command(flatten)]
    pub target: TargetArgs,
}

impl Default for TrainArgs {
    fn default() -> Self {
        match Cli::parse_from(["trainer", "train"]).command {
            Some(Command::Train(a)) => *a,
            _ => unreachable!("`trainer train` parses to Command::Train"),
        }
    }
}

/// Every hyperparameter of [`PpoConfig`] / [`RpoConfig`]; the defaults are cleanRL's.
#[derive(Debug, Clone, Args)]
#[command(next_help_heading = "Hyperparameters")]
pub struct HyperArgs {
    /// Adam learning rate before annealing.
    #[arg(long, value_parser = finite_f64, default_value_t = PpoConfig::default().learning_rate)]
    pub learning_rate: f64,
    /// Parallel environments [default: the preset's (1; env-2-om 4, env-2-omc 2)].
    #[arg(long)]
    pub num_envs: Option<usize>,
    /// Steps per environment per rollout.
    #[arg(long, default_value_t = PpoConfig::default().num_steps)]
    pub num_steps: usize,
    /// Anneal the learning rate linearly to 0.
    #[arg(long, action = clap::ArgAction::Set, default_value_t = PpoConfig::default().anneal_lr)]
    pub anneal_lr: bool,
    /// Discount factor gamma.
    #[arg(long, value_parser = finite_f64, default_value_t = PpoConfig::default().gamma)]
    pub gamma: f64,
    /// GAE lambda.
    #[arg(long, value_parser = finite_f64, default_value_t = PpoConfig::default().gae_lambda)]
    pub gae_lambda: f64,
    /// Minibatches per epoch.
    #[arg(long, default_value_t = PpoConfig::default().num_minibatches)]
    pub num_minibatches: usize,
    /// Epochs of minibatch updates per rollout.
    #[arg(long, default_value_t = PpoConfig::default().update_epochs)]
    pub update_epochs: usize,
    /// Normalise advantages per minibatch.
    #[arg(long, action = clap::ArgAction::Set, default_value_t = PpoConfig::default().norm_adv)]
    pub norm_adv: bool,
    /// Surrogate (and value) clipping coefficient.
    #[arg(long, value_parser = finite_f32, default_value_t = PpoConfig::default().clip_coef)]
    pub clip_coef: f32,
    /// Clip the value loss.
    #[arg(long, action = clap::ArgAction::Set, default_value_t = PpoConfig::default().clip_vloss)]
    pub clip_vloss: bool,
    /// Entropy coefficient.
    #[arg(long, value_parser = finite_f32, default_value_t = PpoConfig::default().ent_coef)]
    pub ent_coef: f32,
    /// Value loss coefficient.
    #[arg(long, value_parser = finite_f32, default_value_t = PpoConfig::default().vf_coef)]
    pub vf_coef: f32,
    /// Global gradient-norm clip.
    #[arg(long, value_parser = finite_f32, default_value_t = PpoConfig::default().max_grad_norm)]
    pub max_grad_norm: f32,
    /// Stop an update's epochs early above this approximate KL [default: none].
    #[arg(long, value_parser = finite_f32)]
    pub target_kl: Option<f32>,
    /// RPO: half-width of the uniform perturbation of the action mean (--algo rpo only).
    #[arg(long, value_parser = finite_f32, default_value_t = RpoConfig::default().rpo_alpha)]
    pub rpo_alpha: f32,
    /// Distance-based reward shaping coefficient c (0 = the paper's reward): the learner
    /// also gets c * (gamma * Phi(s') - Phi(s)), Phi = minus the mean distance (um) of the
    /// free swimmers to the target disc. Episodic returns stay swimmers absorbed.
    #[arg(long, value_parser = finite_f32, default_value_t = 0.0)]
    pub shaping: f32,
}

/// The physical constants of `sim::Params`; the defaults are the paper's.
#[derive(Debug, Clone, Args)]
#[command(next_help_heading = "Physics")]
pub struct PhysicsArgs {
    /// Grid spacing of the swimmers at reset (um).
    #[arg(long, value_parser = finite_f32, default_value_t = sim::Params::default().spacing)]
    pub spacing: f32,
    /// Swimming speed v (um/s).
    #[arg(long, value_parser = finite_f32, default_value_t = sim::Params::default().speed)]
    pub speed: f32,
    /// Time step dt (s).
    #[arg(long, value_parser = finite_f32, default_value_t = sim::Params::default().dt)]
    pub dt: f32,
    /// Hydrodynamic coefficient in rho_i = min(cap, sum c / r_ij^2) (um^2).
    #[arg(long, value_parser = finite_f32, default_value_t = sim::Params::default().hyd_coeff)]
    pub hyd_coeff: f32,
    /// Cap of the hydrodynamic weight rho_i.
    #[arg(long, value_parser = finite_f32, default_value_t = sim::Params::default().rho_cap)]
    pub rho_cap: f32,
    /// Terminate when the swarm's mean is farther than this from the target (um).
    #[arg(long, value_parser = finite_f32, default_value_t = sim::Params::default().max_distance)]
    pub max_distance: f32,
    /// Truncate episodes after this many steps.
    #[arg(long, default_value_t = sim::Params::default().max_steps)]
    pub max_steps: u32,
}

/// The target rule and the curriculum. Unset options keep the preset's values; options
/// of the other kind of target (fixed vs random) are an error.
#[derive(Debug, Clone, Args)]
#[command(next_help_heading = "Target and curriculum")]
pub struct TargetArgs {
    /// Fixed target centre x (um) [default: the preset's, 10.56; fixed-target presets only].
    #[arg(long, value_parser = finite_f32)]
    pub target_x: Option<f32>,
    /// Fixed target centre y (um) [default: the preset's, 41.63; fixed-target presets only].
    #[arg(long, value_parser = finite_f32)]
    pub target_y: Option<f32>,
    /// Fixed target radius (um) [default: the preset's, 9.36; fixed-target presets only].
    #[arg(long, value_parser = finite_f32)]
    pub target_r: Option<f32>,
    /// Random target: half-width of the square the centre is drawn from (um) [default: 100;
    /// random-target presets without curriculum only].
    #[arg(long, value_parser = finite_f32)]
    pub half_width: Option<f32>,
    /// Random target: smallest radius (um) [default: 5].
    #[arg(long, value_parser = finite_f32)]
    pub r_min: Option<f32>,
    /// Random target: largest radius (um) [default: 20].
    #[arg(long, value_parser = finite_f32)]
    pub r_max: Option<f32>,
    /// Curriculum: starting half-width d_s (um) [default: 20; env-2-omc only].
    #[arg(long, value_parser = finite_f32)]
    pub d_s: Option<f32>,
    /// Curriculum: final half-width d_f (um) [default: 100; env-2-omc only].
    #[arg(long, value_parser = finite_f32)]
    pub d_f: Option<f32>,
    /// Curriculum: decay constant t_d in episodes [default: 1000; env-2-omc only].
    #[arg(long, value_parser = finite_f32)]
    pub t_d: Option<f32>,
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
