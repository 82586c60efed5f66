//! `trainer distill`: a teacher distilled into the actor by behaviour cloning with
//! DAgger, written as a run that `trainer eval` evaluates and `trainer train --resume`
//! fine-tunes with PPO/RPO. The teacher is the planning reference
//! ([`crate::plan::Planner`], issue 13) in open space, and on a map (`env-4-*`, `--map`;
//! issue 12) the map planner ([`controller::Planner`]: a path on the map's grid, the
//! baseline's rule toward the farthest waypoint in sight) or, with `--map-teacher
//! search`, the planning reference's search among the walls
//! ([`crate::plan::Planner::on_map`]: its candidates rolled out under the map planner,
//! the copies stepping by the contact rule).
//!
//! # What it does
//!
//! 1. Round 0: the teacher steers `--episodes` training episodes; every visited state
//!    is labelled with the teacher's action in the policy's frame (for the `ego`
//!    encodings `a = wrap(theta_m - b)`, `b` the frame's bearing
//!    ([`sim::obs::frame_bearing`]), the inverse of [`sim::obs::field_angle`]).
//! 2. The actor's mean is fitted to every label so far ([`crate::algo::distill::fit`],
//!    the wrapped-angle loss), with the observation statistics of all of them.
//! 3. Rounds 1..=`--rounds` (DAgger): the fitted policy (its deterministic mean,
//!    through the controller's forward pass, as deployed) steers `--episodes` new
//!    training episodes; the teacher labels every state it visits; the labels join the
//!    dataset and the actor is fitted again (continuing from its weights).
//! 4. The run is written: `config.json` and `checkpoint.bin` of the run `trainer train`
//!    would start with the same options, its actor, log-std (`--init-log-std`) and
//!    observation statistics replaced by the distilled ones
//!    ([`crate::algo::trainer::Trainer::warm_start`]), at iteration 0; and
//!    `distill.json` with every round's figures.
//!
//! The run's PPO/RPO options (`--steps`, `--learning-rate`, ...) are those of the
//! fine-tuning a `trainer train --resume DIR` continues with (`--critic-warmup K`
//! there: the first K iterations train the critic only).
//!
//! # Variants (each off by default)
//!
//! - `--hidden H` (a run option, as for `trainer train`): the run's actor and critic
//!   have `H` units per hidden layer (32, 64, 96 or 128;
//!   [`crate::algo::trainer::Trainer::with_hidden`]). The width lives in the networks,
//!   so `train --resume` keeps it; `config.json` and `distill.json` name it.
//! - `--tie-tolerance STEPS`: a state's label also accepts the planning reference's
//!   other candidates within `STEPS` of the best cost (the fit's "Tied labels",
//!   [`crate::algo::distill`]).
//! - `--rollout-base policy`: from round 1 the planning reference rolls its
//!   candidates out under the policy fitted so far instead of the baseline
//!   ([`crate::plan::Planner::candidates_under`]): each label is the best first step
//!   if that policy steers on, so the rounds are approximate policy iteration rather
//!   than the imitation of a fixed teacher. A label then costs a rollout of the
//!   policy per candidate (tens of ms with 16 swimmers).
//! - `--rollout-under RUN`: in every round, the policy of an earlier run (fixed)
//!   rolls the planning reference's candidates out instead of the baseline. Each label
//!   is the rollout algorithm's improvement of that policy, so a distillation taught
//!   so is one step of approximate policy iteration, and its run the base of the next
//!   (`scripts/rollout-iterations.sh`). `distill.json` names the run and the FNV-1a
//!   digest of its `checkpoint.bin`; `--labels-from` refuses labels made so.
//! - `--steer-noise RAD`: every field angle applied in the training episodes (the
//!   teacher's in round 0, the policy's from round 1) gets Gaussian noise of `RAD`
//!   standard deviation added; the labels stay the teacher's noiseless action in the
//!   states visited (disturbances in the demonstrations, as DART, Laskey et al.
//!   2017). The episodes then leave the teacher's and the policy's own paths, so the
//!   labels cover the states around them: with a fixed start and target (env-0)
//!   every noiseless episode of a round is the same one. The noise comes from a
//!   generator seeded by the episode's reset seed, so it does not depend on the
//!   threads either.
//!
//! # Episodes
//!
//! Training episodes of round `r` are reset with `5_000_000_000 + seed * 1_000_000 +
//! r * 10_000 + k` ([`distill_seed`]), disjoint from the evaluation's
//! (`1_000_000 + s * 10_000 + k`, [`super::eval::episode_seed`]) and from PPO's
//! (`seed + i` and the generators' continuations). They run in the run's evaluation
//! environment (for a curriculum, the final target half-width; on a map, the map's
//! own start and target regions). The search planner steers the true state (these
//! presets' camera is ideal); the map planner, like the policy, the camera's view.
//!
//! # Determinism
//!
//! Episodes are labelled on `--jobs` threads and placed by their index, so the
//! dataset, the fit and the run do not depend on the thread count.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use controller::PolicyRef;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sim::obs::Encoding;
use sim::{EnvConfig, SwarmEnv};

use super::eval::{eval_env, not_a_controller_policy};
use crate::algo::distill::{dataset_statistics, fit, Dataset, FitConfig, FitStats};
use crate::algo::optim::Adam;
use crate::algo::policy::owned_policy;
use crate::algo::trainer::Trainer;
use crate::plan::{Planner, PlannerConfig};
use crate::rundir::atomic::{remove_stale_temporaries, write_atomic};
use crate::rundir::checkpoint::Checkpoint;
use crate::rundir::config::{config_json, RunConfig, RunSpec};
use crate::rundir::container;
use crate::rundir::{holds_run, CONFIG_FILE, EVAL_FILE, POLICY_FILE};

/// The file of the distillation's figures in the run directory.
pub const DISTILL_FILE: &str = "distill.json";

/// The file of every round's labels in the run directory.
pub const LABELS_FILE: &str = "labels.bin";

/// Version of `labels.bin`'s layout ([`LabelFile`] in the checkpoint container), apart
/// from the checkpoint's: a change to the run's or the trainer's serialised types leaves
/// earlier labels readable by `--labels-from`. Bump it whenever [`LabelFile`] or a type
/// it holds ([`EnvConfig`], [`PlannerConfig`]) changes shape; a test's digest of a fixed
/// file says when. It starts at 9, the checkpoint version labels were written with
/// until then, so those stay readable.
pub const LABELS_FORMAT_VERSION: u32 = 9;

/// `labels.bin`: what the labels were collected in, and each round's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct LabelFile {
    /// The episodes' environment ([`labelling_env`]); with a map, the map planner or the
    /// search among its walls labelled them ([`Teacher::for_env`]; `distill.json` says
    /// which).
    env: EnvConfig,
    seed: u64,
    /// The planning reference's settings (also written on a map, where only
    /// `--map-teacher search` uses them, so that the file's layout does not depend on
    /// the teacher).
    planner: PlannerConfig,
    augment: u32,
    round_episodes: u32,
    rounds: Vec<StoredRound>,
}

impl LabelFile {
    /// Writes `dir/labels.bin` (atomically) in its own format version.
    fn save(&self, dir: &Path) -> Result<(), crate::rundir::RunDirError> {
        container::save_version(&dir.join(LABELS_FILE), self, LABELS_FORMAT_VERSION)
    }

    /// Reads `dir/labels.bin`, refusing another format version.
    fn load(dir: &Path) -> Result<LabelFile, crate::rundir::RunDirError> {
        container::load_version(&dir.join(LABELS_FILE), LABELS_FORMAT_VERSION)
    }
}

/// One round's labels and the figures of its episodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct StoredRound {
    obs: Vec<f32>,
    actions: Vec<f32>,
    mean_steps: f64,
    all_in: f64,
    labels: usize,
    ms_per_label: f64,
}

/// `trainer distill`'s own options (besides the run's, [`RunSpec`]).
#[derive(Debug, Clone, Args)]
#[command(next_help_heading = "Distillation")]
pub struct DistillOptions {
    /// Run directory to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace a run already in --out.
    #[arg(long)]
    pub force: bool,
    /// DAgger rounds after the planner's own round (0: behaviour cloning only).
    #[arg(long, default_value_t = 4)]
    pub rounds: u32,
    /// Training episodes per round.
    #[arg(long = "round-episodes", default_value_t = 100)]
    pub round_episodes: u32,
    /// Passes over the dataset after each round.
    #[arg(long = "fit-epochs", default_value_t = 20)]
    pub fit_epochs: usize,
    /// Samples per Adam step of the fit.
    #[arg(long = "fit-minibatch", default_value_t = 256)]
    pub fit_minibatch: usize,
    /// Adam's learning rate of the fit.
    #[arg(long = "fit-lr", value_parser = crate::env::options::finite_f64, default_value_t = 1e-3)]
    pub fit_lr: f64,
    /// Log standard deviation of the run's action noise from the start (PPO starts at 0:
    /// one radian).
    #[arg(long = "init-log-std", value_parser = crate::env::options::finite_f32, default_value_t = -1.5)]
    pub init_log_std: f32,
    /// Extra copies of every label with the swimmers of its observation in a random
    /// order (the planner's action does not depend on the swimmers' numbering, the
    /// network has to learn that): `ego`, `ego-rays` and `relative` observations only.
    #[arg(long, default_value_t = 0)]
    pub augment: u32,
    /// Take the rounds' labels from the labels.bin of this earlier distillation (same
    /// environment and seed) instead of labelling: the fits run again, so with the same
    /// fit settings the run is the one that distillation wrote, bit for bit (env-2-omc's
    /// final environment is env-2's), and with others a refit on its labels. Rounds
    /// past the ones it holds are labelled as usual: with the same fit settings, a
    /// longer run than it, bit for bit.
    #[arg(long = "labels-from", value_name = "DIR")]
    pub labels_from: Option<PathBuf>,
    /// Threads labelling episodes.
    #[arg(long = "distill-jobs", default_value_t = 2)]
    pub jobs: usize,
    /// Also accept as a state's label every other candidate of the planning reference
    /// whose cost is within this many steps of the best one (0: exact ties only); the
    /// fit pulls the actor toward the acceptable angle nearest its mean (module docs of
    /// `algo::distill`). Off by default: one label per state. Open space only; the
    /// alternatives are not kept in labels.bin, so not with --labels-from or --augment.
    #[arg(long = "tie-tolerance", value_name = "STEPS", value_parser = crate::env::options::finite_f64)]
    pub tie_tolerance: Option<f64>,
    /// What steers the planning reference's copies after each candidate's hold: the
    /// classical baseline (the reference as `trainer speed` runs it), or, from round 1,
    /// the policy fitted so far, so that each label is the best first step if that
    /// policy steers on (approximate policy iteration by rollouts). Open space only;
    /// not with --labels-from.
    #[arg(long = "rollout-base", value_enum, default_value_t = RolloutBase::Baseline)]
    pub rollout_base: RolloutBase,
    /// The policy of this earlier run (same environment and swarm size; any encoding)
    /// steers the planning reference's copies after each candidate's hold, in every
    /// round, in the baseline's place: each label is the rollout algorithm's improvement
    /// of that fixed policy (one step of approximate policy iteration; a distilled run
    /// taught so is a base for the next). Open space only; not with --rollout-base
    /// policy nor --labels-from.
    #[arg(long = "rollout-under", value_name = "RUN_DIR")]
    pub rollout_under: Option<PathBuf>,
    /// Gaussian noise (standard deviation, rad) added to every field angle applied in
    /// the training episodes, the teacher's and the policy's; the labels stay the
    /// teacher's noiseless actions (module docs). 0, the default: none.
    #[arg(long = "steer-noise", value_name = "RAD", default_value_t = 0.0,
          value_parser = crate::env::options::finite_f32)]
    pub steer_noise: f32,
    /// Who labels the states on a map: the map planner (`controller::Planner`, the
    /// baseline the runs are measured against), or the planning reference's search
    /// among the walls (`trainer::plan::Planner::on_map`: candidates held on copies of
    /// the state, rolled out under the map planner; its options below). In open space
    /// the teacher is always the search.
    #[arg(long = "map-teacher", value_enum, default_value_t = MapTeacher::Planner)]
    pub map_teacher: MapTeacher,
    /// The planning reference's search (the speed table's by default). In open space,
    /// or on a map with `--map-teacher search`; `--labels-from` takes only labels of the
    /// same search.
    #[command(flatten)]
    pub planner: PlannerConfig,
}

/// `--map-teacher`: who labels the states on a map.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MapTeacher {
    /// The map planner (`controller::Planner`).
    #[default]
    Planner,
    /// The planning reference's search among the walls, under the map planner.
    Search,
}

/// `--rollout-base`: the base policy of the planning reference's rollouts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RolloutBase {
    /// The classical baseline (`controller::Baseline`).
    #[default]
    Baseline,
    /// The policy fitted so far (the baseline in round 0, before any fit).
    Policy,
}

#[cfg(test)]
impl DistillOptions {
    /// The smallest distillation into `out` (one DAgger round of one episode, one
    /// epoch, one thread), every variant off: the tests' starting point.
    pub(crate) fn small(out: PathBuf) -> DistillOptions {
        DistillOptions {
            out,
            force: true,
            rounds: 1,
            round_episodes: 1,
            fit_epochs: 1,
            fit_minibatch: 64,
            fit_lr: 1e-3,
            init_log_std: -1.5,
            augment: 0,
            labels_from: None,
            jobs: 1,
            tie_tolerance: None,
            rollout_base: RolloutBase::Baseline,
            rollout_under: None,
            steer_noise: 0.0,
            map_teacher: MapTeacher::Planner,
            planner: PlannerConfig::DEFAULT,
        }
    }
}

/// Who labels the visited states: the search planner in open space, on a map the map
/// planner or, with `--map-teacher search`, the search among its walls (module docs).
/// `labels.bin` records the environment, map included, and the search's settings;
/// `distill.json` names the teacher, which `--labels-from` checks.
enum Teacher {
    /// The planning reference (among the walls of its map, if it has one).
    Search(Box<Planner>),
    /// The classical controller for maps (it holds its map).
    Map(Box<controller::Planner>),
}

impl Teacher {
    fn for_env(env: &EnvConfig, planner: PlannerConfig, on_map: MapTeacher) -> Result<Teacher> {
        Ok(match (env.map, on_map) {
            (Some(map), MapTeacher::Planner) => {
                Teacher::Map(Box::new(controller::Planner::new(&map, &env.params)))
            }
            (Some(map), MapTeacher::Search) => Teacher::Search(Box::new(
                Planner::on_map(planner, env.params, &map).map_err(|e| anyhow!("planner: {e}"))?,
            )),
            (None, MapTeacher::Planner) => Teacher::Search(Box::new(
                Planner::new(planner, env.params).map_err(|e| anyhow!("planner: {e}"))?,
            )),
            (None, MapTeacher::Search) => {
                bail!("--map-teacher search applies to the env-4-* presets; in open space the teacher is always the search")
            }
        })
    }

    /// `distill.json`'s name of the teacher.
    fn name(&self) -> &'static str {
        match self {
            Teacher::Search(p) if p.map().is_some() => Teacher::MAP_SEARCH,
            Teacher::Search(_) => Teacher::SEARCH,
            Teacher::Map(_) => Teacher::MAP_PLANNER,
        }
    }

    /// [`Teacher::name`] of the search in open space.
    const SEARCH: &'static str = "planning reference (trainer::plan::Planner)";
    /// [`Teacher::name`] of the search among a map's walls.
    const MAP_SEARCH: &'static str =
        "planning reference among the walls (trainer::plan::Planner::on_map)";
    /// [`Teacher::name`] of the map planner.
    const MAP_PLANNER: &'static str = "map planner (controller::Planner)";

    /// The teacher's field angle: the search planner's in the true `state`, the map
    /// planner's in the camera's `view` of it; and, with a `tie_tolerance`, the search
    /// planner's other candidates within it of the best cost (distinct angles, in
    /// the search's order; none from the map planner).
    ///
    /// `base`, when given, steers the search planner's rollouts instead of the
    /// baseline ([`Planner::candidates_under`]).
    fn act(
        &self,
        state: &sim::State,
        view: &sim::obs::SwarmView<'_>,
        tie_tolerance: Option<f64>,
        base: Option<&PolicyRef<'_>>,
    ) -> Result<(f32, Vec<f32>)> {
        match self {
            Teacher::Search(p) => {
                // `plan` is `choose` of `candidates`, bit for bit.
                let (candidates, _) = match base {
                    Some(b) => p.candidates_under(state, b)?,
                    None => p.candidates(state)?,
                };
                let best = crate::plan::choose(&candidates);
                let mut tied: Vec<f32> = Vec::new();
                if let Some(tol) = tie_tolerance {
                    for c in &candidates {
                        if c.cost <= best.cost + tol
                            && c.angle != best.angle
                            && !tied.contains(&c.angle)
                        {
                            tied.push(c.angle);
                        }
                    }
                }
                Ok((best.angle, tied))
            }
            Teacher::Map(p) => {
                let a = p.act_view_in(view, Some(p.map()));
                if !a.is_ok() {
                    bail!("the map planner refused the state: {:?}", a.status);
                }
                Ok((a.theta_m, Vec::new()))
            }
        }
    }
}

/// One labelled episode.
struct Labelled {
    data: Dataset,
    steps: u32,
    all_in: bool,
    planner_seconds: f64,
}

/// One round's figures in `distill.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RoundReport {
    /// 0: the teacher (a planner) steered; from 1 the fitted policy.
    pub round: u32,
    /// Who steered the episodes.
    pub steered_by: String,
    /// Reset seed of the round's first episode (episode k: + k).
    pub first_seed: u64,
    /// Episodes.
    pub episodes: u32,
    /// Mean steps of the round's episodes under the steering controller.
    pub mean_steps: f64,
    /// Share of them with every swimmer in.
    pub all_in: f64,
    /// Labels added.
    pub labels: usize,
    /// Samples in the dataset after the round (labels and their permuted copies).
    pub dataset: usize,
    /// Mean wall time of one teacher label (ms).
    pub ms_per_label: f64,
    /// The fit on the whole dataset after the round.
    pub fit: FitStats,
    /// Wall time of the round: labelling and fit (s).
    pub seconds: f64,
}

/// `distill.json` (the fields added since the first version default when absent, so
/// every report on disk reads: [`DistillReport::read`]).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DistillReport {
    /// Run name.
    pub run: String,
    /// Who labelled the states (module docs; empty in reports from before it was kept).
    #[serde(default)]
    pub teacher: String,
    /// The planning reference's settings (the speed table's; open space only).
    pub planner: Option<PlannerConfig>,
    /// The fit's settings.
    pub fit: FitConfig,
    /// Units per hidden layer of the actor and critic (`--hidden`; not written when 64).
    #[serde(default = "default_width", skip_serializing_if = "is_default_width")]
    pub hidden: usize,
    /// `--tie-tolerance` (steps), when given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tie_tolerance: Option<f64>,
    /// `--rollout-base` (not written for the baseline).
    #[serde(default, skip_serializing_if = "is_baseline")]
    pub rollout_base: RolloutBase,
    /// `--rollout-under`: the run whose policy steered the search's copies (not written
    /// without it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rollout_under: Option<UnderRecord>,
    /// `--steer-noise` (rad; not written when 0).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub steer_noise: f32,
    /// Log-std the run starts with.
    pub init_log_std: f32,
    /// The distillation whose labels were taken (`--labels-from`).
    pub labels_from: Option<PathBuf>,
    /// Seed scheme of the training episodes.
    pub seed_scheme: String,
    /// Every round.
    pub rounds: Vec<RoundReport>,
    /// Wall time (s).
    pub seconds: f64,
}

impl DistillReport {
    /// The `distill.json` of the run in `dir`.
    pub fn read(dir: &Path) -> Result<DistillReport> {
        let path = dir.join(DISTILL_FILE);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_str(&text)
            .with_context(|| format!("{} is not a distillation report", path.display()))
    }
}

/// `--rollout-under`'s run as `distill.json` records it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct UnderRecord {
    /// The run directory as given.
    pub run: PathBuf,
    /// The run's name (`config.json`).
    pub name: String,
    /// FNV-1a (64 bits) of its `checkpoint.bin`, so that the labels can be tied to the
    /// very policy that steered the copies.
    pub checkpoint_fnv1a: String,
}

/// `--rollout-under`'s policy, loaded and checked.
struct RolloutUnder {
    policy: controller::OwnedPolicy,
    record: UnderRecord,
}

impl RolloutUnder {
    /// The policy of the run in `dir`, refused unless it acts in `env`'s physics with
    /// its swarm size, in open space.
    fn load(dir: &Path, env: &EnvConfig, opts: &DistillOptions) -> Result<RolloutUnder> {
        if env.map.is_some() {
            bail!("--rollout-under needs the planning reference's rollouts: open space only, not a map");
        }
        if opts.rollout_base == RolloutBase::Policy {
            bail!(
                "--rollout-under and --rollout-base policy both name the copies' policy: give one"
            );
        }
        if opts.labels_from.is_some() {
            bail!("--rollout-under cannot take --labels-from: labels.bin does not say which policy steered the copies");
        }
        let ck = Checkpoint::load(dir)
            .with_context(|| format!("--rollout-under {}: not a run", dir.display()))?;
        let theirs = &ck.config.train.env;
        if theirs.map.is_some() {
            bail!(
                "--rollout-under {}: its run acts on a map; the search here is in open space",
                dir.display()
            );
        }
        if theirs.params != env.params || theirs.swimmers != env.swimmers {
            bail!(
                "--rollout-under {}: its run ({}) has other physics or another swarm size than this one",
                dir.display(),
                ck.config.name
            );
        }
        let bytes = std::fs::read(dir.join(crate::rundir::CHECKPOINT_FILE)).with_context(|| {
            format!(
                "--rollout-under {}: cannot read its checkpoint",
                dir.display()
            )
        })?;
        let policy = owned_policy(&ck.trainer)
            .with_context(|| format!("--rollout-under {}", dir.display()))?;
        Ok(RolloutUnder {
            policy,
            record: UnderRecord {
                run: dir.to_path_buf(),
                name: ck.config.name.clone(),
                checkpoint_fnv1a: format!("{:016x}", fnv1a(&bytes)),
            },
        })
    }
}

/// FNV-1a, 64 bits.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// `--rollout-base baseline`, the default.
fn is_baseline(b: &RolloutBase) -> bool {
    *b == RolloutBase::Baseline
}

/// `--steer-noise 0`, the default.
fn is_zero(x: &f32) -> bool {
    *x == 0.0
}

/// `--hidden` is cleanRL's 64.
fn is_default_width(h: &usize) -> bool {
    *h == crate::algo::nn::HIDDEN
}

/// cleanRL's 64, the width of the reports from before `--hidden`.
fn default_width() -> usize {
    crate::algo::nn::HIDDEN
}

/// Reset seed of episode `k` of round `round` for run seed `seed` (see the module docs).
pub fn distill_seed(seed: u64, round: u32, k: u32) -> u64 {
    5_000_000_000u64
        .wrapping_add(seed.wrapping_mul(1_000_000))
        .wrapping_add(round as u64 * 10_000)
        .wrapping_add(k as u64)
}

/// The planner's action in the frame the policy acts in: the inverse of
/// [`sim::obs::field_angle`].
pub fn policy_frame_action(
    encoding: Encoding,
    view: &sim::obs::SwarmView<'_>,
    nav: Option<&sim::nav::Navigator>,
    theta_m: f32,
) -> f32 {
    match encoding {
        Encoding::Ego | Encoding::EgoRays | Encoding::EgoSorted => {
            sim::angle::wrap(theta_m - sim::obs::frame_bearing(view))
        }
        Encoding::EgoPath | Encoding::EgoPathLift | Encoding::EgoPathSorted => {
            let frame = sim::obs::path_frame_of(encoding, view, nav);
            sim::angle::wrap(theta_m - frame.bearing)
        }
        Encoding::Full
        | Encoding::Positions
        | Encoding::Mean
        | Encoding::MeanFree
        | Encoding::FullBearing
        | Encoding::Relative => theta_m,
    }
}

/// `obs` with its swimmers in the order `perm`: the first `3 n` values of `ego`,
/// `ego-rays` and `relative` observations are one `(u, w, absorbed)` triple per swimmer
/// (the rest does not depend on the numbering). `None` for other encodings.
pub fn permute_swimmers(encoding: Encoding, obs: &[f32], perm: &[usize]) -> Option<Vec<f32>> {
    match encoding {
        Encoding::Ego | Encoding::EgoRays | Encoding::Relative => {}
        _ => return None,
    }
    let n = perm.len();
    if obs.len() < 3 * n {
        return None;
    }
    let mut out = obs.to_vec();
    for (dst, &src) in perm.iter().enumerate() {
        out[3 * dst..3 * dst + 3].copy_from_slice(&obs[3 * src..3 * src + 3]);
    }
    Some(out)
}

/// `copies` permuted copies of every sample of `data` (swimmer orders from `rng`).
fn augmented(
    encoding: Encoding,
    swimmers: usize,
    data: &Dataset,
    copies: u32,
    rng: &mut Pcg64,
) -> Result<Dataset> {
    let mut out = Dataset::new(data.obs_len);
    let mut perm: Vec<usize> = (0..swimmers).collect();
    for (obs, &a) in data.obs.chunks_exact(data.obs_len).zip(&data.actions) {
        for _ in 0..copies {
            perm.shuffle(rng);
            let p = permute_swimmers(encoding, obs, &perm).ok_or_else(|| {
                anyhow!(
                    "--augment: `{}` observations have no per-swimmer rows",
                    encoding.name()
                )
            })?;
            out.push(&p, a);
        }
    }
    Ok(out)
}

/// How the episodes are steered and their states labelled: `--augment`,
/// `--tie-tolerance`, `--rollout-base`, `--rollout-under` and `--steer-noise`.
#[derive(Clone, Copy)]
struct LabelRule<'a> {
    augment: u32,
    tie_tolerance: Option<f64>,
    rollout_base: RolloutBase,
    /// `--rollout-under`'s policy.
    under: Option<&'a PolicyRef<'a>>,
    steer_noise: f32,
}

impl<'a> LabelRule<'a> {
    /// One label per state from the baseline's rollouts, no copies.
    #[cfg(test)]
    const PLAIN: LabelRule<'static> = LabelRule {
        augment: 0,
        tie_tolerance: None,
        rollout_base: RolloutBase::Baseline,
        under: None,
        steer_noise: 0.0,
    };

    fn of(opts: &DistillOptions, under: Option<&'a PolicyRef<'a>>) -> LabelRule<'a> {
        LabelRule {
            augment: opts.augment,
            tie_tolerance: opts.tie_tolerance,
            rollout_base: opts.rollout_base,
            under,
            steer_noise: opts.steer_noise,
        }
    }
}

/// `--steer-noise`'s generator for an episode is seeded with its reset seed XOR this
/// ("noise" in ASCII), apart from every other generator of the episode.
const NOISE_SEED_XOR: u64 = 0x6e6f_6973_6500_0000;

/// One training episode steered by `policy` (the teacher when `None`), every state
/// labelled by the teacher.
fn label_episode(
    env: EnvConfig,
    half_width: Option<f32>,
    teacher: &Teacher,
    policy: Option<&PolicyRef<'_>>,
    seed: u64,
    rule: LabelRule<'_>,
) -> Result<Labelled> {
    let LabelRule {
        augment,
        tie_tolerance,
        rollout_base,
        under,
        steer_noise,
    } = rule;
    let base = match rollout_base {
        RolloutBase::Baseline => under,
        RolloutBase::Policy => policy,
    };
    let mut e = SwarmEnv::new(env)?;
    if let Some(w) = half_width {
        e.set_target_half_width(w)?;
    }
    e.reset(Some(seed))?;
    let mut data = Dataset::new(env.obs_len());
    let mut raw = vec![0.0f32; env.obs_len()];
    let mut planner_seconds = 0.0;
    // The disturbances' own generator, from the episode's seed: the same whatever the
    // threads, and untouched without --steer-noise.
    let mut noise = Pcg64::seed_from_u64(seed ^ NOISE_SEED_XOR);
    loop {
        e.observe(&mut raw)?;
        let view = e.camera_view();
        let t = Instant::now();
        let (theta_m, tied) = teacher.act(e.state(), &view, tie_tolerance, base)?;
        planner_seconds += t.elapsed().as_secs_f64();
        let in_frame = |a| policy_frame_action(env.encoding, &view, e.navigator(), a);
        let tied: Vec<f32> = tied.into_iter().map(in_frame).collect();
        data.push_with(&raw, in_frame(theta_m), &tied);
        let applied = match policy {
            None => theta_m,
            Some(p) => {
                p.act_view_nav(&view, env.map.as_ref(), e.navigator())
                    .theta_m
            }
        };
        let applied = if steer_noise > 0.0 {
            applied + steer_noise * crate::algo::nn::standard_normal(&mut noise) as f32
        } else {
            applied
        };
        let r = e.step_state(applied)?;
        if r.terminated || r.truncated {
            break;
        }
    }
    let s = e.state();
    if augment > 0 {
        // The copies' orders from the episode's own generator: the same whatever the threads.
        let mut rng = Pcg64::seed_from_u64(seed ^ 0x7065_726d_7574_6500);
        let extra = augmented(env.encoding, env.swimmers, &data, augment, &mut rng)?;
        data.extend(&extra);
    }
    Ok(Labelled {
        data,
        steps: s.steps,
        all_in: s.absorbed_count() == s.len(),
        planner_seconds,
    })
}

/// The encoding the run of `spec` observes with.
fn spec_encoding(spec: &RunSpec) -> Result<Encoding> {
    Ok(RunConfig::new(spec)?.train.env.encoding)
}

/// `trainer distill`: writes the run and `distill.json`; returns the run directory and
/// the report.
pub fn distill(spec: &RunSpec, opts: &DistillOptions) -> Result<(PathBuf, DistillReport)> {
    let t0 = Instant::now();
    if opts.jobs == 0 {
        bail!("--distill-jobs must be at least 1");
    }
    if opts.round_episodes == 0 {
        bail!("--round-episodes must be at least 1");
    }
    if opts.augment > 0 && permute_swimmers(spec_encoding(spec)?, &[0.0; 3], &[0]).is_none() {
        bail!("--augment needs `ego`, `ego-rays` or `relative` observations");
    }
    if opts.fit_minibatch == 0 {
        bail!("--fit-minibatch must be at least 1");
    }
    if let Some(tol) = opts.tie_tolerance {
        if tol.is_nan() || tol < 0.0 {
            bail!("--tie-tolerance must be at least 0 steps, got {tol}");
        }
        if opts.labels_from.is_some() {
            bail!("--tie-tolerance cannot take --labels-from: labels.bin keeps one label per state, not its ties");
        }
        if opts.augment > 0 {
            bail!("--tie-tolerance and --augment cannot be combined");
        }
    }
    if !(opts.steer_noise >= 0.0 && opts.steer_noise.is_finite()) {
        bail!(
            "--steer-noise must be a finite standard deviation of at least 0 rad, got {}",
            opts.steer_noise
        );
    }
    // Finite by the parser; NaN from a caller is refused too.
    if opts.fit_lr.is_nan() || opts.fit_lr <= 0.0 {
        bail!("--fit-lr must be positive, got {}", opts.fit_lr);
    }
    let config = RunConfig::new(spec)?;
    let (env, half_width) = eval_env(&config)?;
    let dir = opts.out.clone();
    if holds_run(&dir) && !opts.force {
        bail!(
            "{} already holds a run: pass --force to replace it",
            dir.display()
        );
    }
    let teacher = Teacher::for_env(&env, opts.planner, opts.map_teacher)?;
    if opts.planner != PlannerConfig::DEFAULT && matches!(teacher, Teacher::Map(_)) {
        bail!("the planner's search options (--hold, --fan, --straight-in, ...) set the planning reference: open space or --map-teacher search; a map's default teacher is the map planner");
    }
    if opts.tie_tolerance.is_some() && matches!(teacher, Teacher::Map(_)) {
        bail!(
            "--tie-tolerance needs the planning reference's candidates: open space only, not a map"
        );
    }
    if opts.rollout_base == RolloutBase::Policy {
        // A map's policy acts in the map's frame, which the search's base policy
        // (a plain `Controller`) is not given.
        if env.map.is_some() {
            bail!("--rollout-base policy needs the planning reference's rollouts: open space only, not a map");
        }
        if opts.labels_from.is_some() {
            bail!("--rollout-base policy cannot take --labels-from: its labels depend on the policy of each round");
        }
    }
    let under = match &opts.rollout_under {
        Some(d) => Some(RolloutUnder::load(d, &env, opts)?),
        None => None,
    };
    let under_policy = match &under {
        Some(u) => Some(u.policy.as_ref().map_err(not_a_controller_policy)?),
        None => None,
    };
    let rule = LabelRule::of(opts, under_policy.as_ref());
    let mut trainer = Trainer::with_hidden(config.train.clone(), spec.options.hidden)
        .context("cannot start the trainer")?;
    let Some(actor) = trainer.actor().as_mlp() else {
        bail!("trainer distill fits an MLP actor; --net anysize is not supported");
    };
    let mut actor = actor.clone();
    let mut adam = Adam::new(actor.params().len(), 1e-5);
    let seed = config.seed();
    // The fit's own generator (minibatch order), apart from the run's.
    let mut rng = Pcg64::seed_from_u64(seed ^ 0x6469_7374_696c_6c00);
    let fit_cfg = FitConfig {
        epochs: opts.fit_epochs,
        minibatch: opts.fit_minibatch,
        learning_rate: opts.fit_lr,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs)
        .thread_name(|i| format!("distill-{i}"))
        .build()
        .context("cannot start the threads")?;
    let source = match &opts.labels_from {
        Some(d) => Some(load_labels(
            d,
            &env,
            half_width,
            seed,
            opts,
            teacher.name(),
        )?),
        None => None,
    };
    let mut file = LabelFile {
        env: labelling_env(env, half_width),
        seed,
        planner: opts.planner,
        augment: opts.augment,
        round_episodes: opts.round_episodes,
        rounds: Vec::new(),
    };
    let mut dataset = Dataset::new(env.obs_len());
    let mut rounds = Vec::new();
    let mut rms = dataset_statistics(&dataset);
    for round in 0..=opts.rounds {
        let tr = Instant::now();
        // The policy fitted so far steers from round 1.
        trainer.warm_start(actor.clone(), &rms, opts.init_log_std)?;
        let owned = owned_policy(&trainer)?;
        let policy = owned.as_ref().map_err(not_a_controller_policy)?;
        let steer = (round > 0).then_some(&policy);
        let from_file = source
            .as_ref()
            .and_then(|src| src.rounds.get(round as usize));
        // The round's alternatives (--tie-tolerance), which labels.bin does not keep.
        let mut tied = Vec::new();
        let stored = match from_file {
            Some(r) => r.clone(),
            None => {
                let episodes: Vec<Result<Labelled>> = pool.install(|| {
                    (0..opts.round_episodes)
                        .into_par_iter()
                        .map(|k| {
                            let s = distill_seed(seed, round, k);
                            label_episode(env, half_width, &teacher, steer, s, rule)
                                .with_context(|| format!("round {round}, episode {k} (seed {s})"))
                        })
                        .collect()
                });
                let episodes: Vec<Labelled> = episodes.into_iter().collect::<Result<_>>()?;
                let n = episodes.len() as f64;
                let mut data = Dataset::new(env.obs_len());
                for e in &episodes {
                    data.extend(&e.data);
                }
                let labels: usize = episodes.iter().map(|e| e.steps as usize).sum();
                let planner_seconds: f64 = episodes.iter().map(|e| e.planner_seconds).sum();
                tied = data.alternatives;
                StoredRound {
                    obs: data.obs,
                    actions: data.actions,
                    mean_steps: episodes.iter().map(|e| e.steps as f64).sum::<f64>() / n,
                    all_in: episodes.iter().filter(|e| e.all_in).count() as f64 / n,
                    labels,
                    ms_per_label: 1e3 * planner_seconds / labels.max(1) as f64,
                }
            }
        };
        dataset.extend(&Dataset {
            obs_len: env.obs_len(),
            obs: stored.obs.clone(),
            actions: stored.actions.clone(),
            alternatives: tied,
        });
        let (mean_steps, all_in, labels) = (stored.mean_steps, stored.all_in, stored.labels);
        let ms_per_label = stored.ms_per_label;
        file.rounds.push(stored);
        let steered_by = if round == 0 { "planner" } else { "policy" };
        eprintln!(
            "{}: round {round}/{}: {steered_by} steered {} episodes, {mean_steps:.1} steps, \
             {:.0}% all in; {labels} labels ({ms_per_label:.2} ms each{}), {} samples in all; fitting",
            config.name,
            opts.rounds,
            opts.round_episodes,
            100.0 * all_in,
            if from_file.is_some() { ", from --labels-from" } else { "" },
            dataset.len(),
        );
        rms = dataset_statistics(&dataset);
        let stats = fit(
            &mut actor,
            &mut adam,
            &rms,
            &dataset,
            &fit_cfg,
            &mut rng,
            |epoch, loss| {
                if (epoch + 1) % 5 == 0 || epoch + 1 == fit_cfg.epochs {
                    eprintln!("  epoch {}/{}: loss {loss:.4}", epoch + 1, fit_cfg.epochs);
                }
            },
        );
        if !crate::algo::kernels::all_finite(actor.params()) {
            bail!("the fit of round {round} went non-finite");
        }
        eprintln!(
            "  fitted: mean |error| {:.3} rad, {:.0}% within 0.1 rad, loss {:.4}",
            stats.mean_abs_error,
            100.0 * stats.within_0_1,
            stats.loss
        );
        rounds.push(RoundReport {
            round,
            steered_by: steered_by.into(),
            first_seed: distill_seed(seed, round, 0),
            episodes: opts.round_episodes,
            mean_steps,
            all_in,
            labels,
            dataset: dataset.len(),
            ms_per_label,
            fit: stats,
            seconds: tr.elapsed().as_secs_f64(),
        });
    }
    trainer.warm_start(actor, &rms, opts.init_log_std)?;
    let ck = Checkpoint::fresh(config, trainer);
    write_run(&dir, &ck, opts.force)?;
    let report = DistillReport {
        run: ck.config.name.clone(),
        teacher: teacher.name().into(),
        planner: matches!(teacher, Teacher::Search(_)).then_some(opts.planner),
        fit: fit_cfg,
        hidden: spec.options.hidden,
        tie_tolerance: opts.tie_tolerance,
        rollout_base: opts.rollout_base,
        rollout_under: under.map(|u| u.record),
        steer_noise: opts.steer_noise,
        init_log_std: opts.init_log_std,
        labels_from: opts.labels_from.clone(),
        seed_scheme:
            "episode k of round r is reset with 5_000_000_000 + seed * 1_000_000 + r * 10_000 + k"
                .into(),
        rounds,
        seconds: t0.elapsed().as_secs_f64(),
    };
    let json = serde_json::to_string_pretty(&report).context("cannot encode distill.json")?;
    write_atomic(&dir.join(DISTILL_FILE), json.as_bytes())?;
    file.save(&dir)?;
    Ok((dir, report))
}

/// The environment the training episodes run in: `env` with a random target's
/// half-width set to `half_width` (a curriculum's end), so that env-2-omc's and env-2's
/// compare equal when their episodes are the same.
fn labelling_env(mut env: EnvConfig, half_width: Option<f32>) -> EnvConfig {
    if let (Some(w), sim::TargetRule::Random { half_width, .. }) = (half_width, &mut env.target) {
        *half_width = w;
    }
    env
}

/// The labels of the distillation in `dir`, checked to have been collected as this one
/// would collect them.
fn load_labels(
    dir: &Path,
    env: &EnvConfig,
    half_width: Option<f32>,
    seed: u64,
    opts: &DistillOptions,
    teacher: &str,
) -> Result<LabelFile> {
    let path = dir.join(LABELS_FILE);
    let f = LabelFile::load(dir)
        .with_context(|| format!("--labels-from: cannot read {}", path.display()))?;
    let differs = |what: &str| {
        Err(anyhow!(
            "--labels-from {}: its labels were collected with another {what}",
            dir.display()
        ))
    };
    if f.env != labelling_env(*env, half_width) {
        return differs("environment (physics, target, encoding or swarm size)");
    }
    if f.seed != seed {
        return differs(&format!("seed ({}, this run {seed})", f.seed));
    }
    if f.planner != opts.planner {
        return differs("planner search (--hold, --fan, --straight-in, ...)");
    }
    if f.augment != opts.augment || f.round_episodes != opts.round_episodes {
        return differs("--augment or --round-episodes");
    }
    // labels.bin does not say what the planner's rollouts ran under, nor the steering's
    // noise; the source's distill.json does (a `--rollout-base policy` run's labels are
    // not the plain planner's, a noisy run's states not a noiseless one's).
    if dir.join(DISTILL_FILE).exists() {
        let report = DistillReport::read(dir).context("--labels-from")?;
        // Reports from before the teacher was kept name none: the map planner on a map.
        let source = match (report.teacher.is_empty(), env.map.is_some()) {
            (false, _) => report.teacher.as_str(),
            (true, true) => Teacher::MAP_PLANNER,
            (true, false) => Teacher::SEARCH,
        };
        if source != teacher {
            return differs(&format!("teacher ({source}, this run {teacher})"));
        }
        if report.rollout_base == RolloutBase::Policy {
            return differs("rollout base (--rollout-base policy: the policy of each round)");
        }
        if let Some(u) = &report.rollout_under {
            return differs(&format!(
                "rollout base (--rollout-under {}: that run's policy)",
                u.run.display()
            ));
        }
        if report.steer_noise != opts.steer_noise {
            return differs(&format!(
                "--steer-noise ({} rad, this run {})",
                report.steer_noise, opts.steer_noise
            ));
        }
    } else if opts.steer_noise != 0.0 {
        return differs("--steer-noise (it has no distill.json to say its noise; 0 assumed)");
    }
    if f.rounds
        .iter()
        .any(|r| r.obs.len() != r.actions.len() * env.obs_len())
    {
        bail!(
            "--labels-from {}: {} is inconsistent",
            dir.display(),
            LABELS_FILE
        );
    }
    Ok(f)
}

/// Writes the run directory: `config.json`, `checkpoint.bin` and the metrics files.
fn write_run(dir: &Path, ck: &Checkpoint, force: bool) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create run directory {}", dir.display()))?;
    if force {
        remove_stale_temporaries(dir)?;
        for f in [POLICY_FILE, EVAL_FILE, DISTILL_FILE] {
            let p = dir.join(f);
            if p.exists() {
                std::fs::remove_file(&p)
                    .with_context(|| format!("cannot remove {}", p.display()))?;
            }
        }
    }
    let json = config_json(&ck.config, &ck.trainer).context("cannot encode config.json")?;
    write_atomic(&dir.join(CONFIG_FILE), json.as_bytes())?;
    ck.save(dir)?;
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use sim::obs::field_angle;

    #[test]
    fn permuted_observations_are_those_of_the_renumbered_swarm() {
        let x = [5.0f32, 0.0, 30.0];
        let y = [0.0f32, 1.0, -4.0];
        let ab = [false, true, false];
        let target = sim::Target {
            x: -3.0,
            y: 10.0,
            r: 2.0,
        };
        let encode = |x: &[f32], y: &[f32], ab: &[bool]| {
            let view = sim::obs::SwarmView {
                x,
                y,
                phi: &[0.0; 3],
                absorbed: ab,
                target,
            };
            let mut out = vec![0.0; Encoding::Ego.len(3)];
            sim::obs::encode(Encoding::Ego, &view, &mut out).unwrap();
            out
        };
        let perm = [2usize, 0, 1];
        let px: Vec<f32> = perm.iter().map(|&i| x[i]).collect();
        let py: Vec<f32> = perm.iter().map(|&i| y[i]).collect();
        let pa: Vec<bool> = perm.iter().map(|&i| ab[i]).collect();
        let want = encode(&px, &py, &pa);
        let got = permute_swimmers(Encoding::Ego, &encode(&x, &y, &ab), &perm).unwrap();
        assert_eq!(got, want);
        assert!(permute_swimmers(Encoding::Full, &want, &perm).is_none());
    }

    /// `labels.bin`'s layout: a fixed file (a map preset's environment, the planner's
    /// defaults, one round) encodes to the digest recorded with
    /// [`LABELS_FORMAT_VERSION`], and decodes back to itself. When the digest changes,
    /// the layout or a preset's values did: bump the version if the shape changed, and
    /// record the new digest either way.
    #[test]
    fn the_label_files_layout_is_that_of_its_version() {
        let env = EnvConfig::preset(sim::Preset::Env4Maze, 4);
        let file = LabelFile {
            env,
            seed: 7,
            planner: PlannerConfig::DEFAULT,
            augment: 1,
            round_episodes: 2,
            rounds: vec![StoredRound {
                obs: vec![0.5; 2 * env.obs_len()],
                actions: vec![-0.25, 1.0],
                mean_steps: 12.5,
                all_in: 1.0,
                labels: 2,
                ms_per_label: 0.125,
            }],
        };
        let bytes = container::encode_version(&file, LABELS_FORMAT_VERSION).unwrap();
        assert_eq!(
            bytes[8..12],
            LABELS_FORMAT_VERSION.to_le_bytes(),
            "the header's version"
        );
        let back: LabelFile = container::decode_version(&bytes, LABELS_FORMAT_VERSION).unwrap();
        assert_eq!(back, file);
        let digest = crc32fast::hash(&bytes);
        assert_eq!(
            digest, 0xd863_7263,
            "labels.bin's encoding changed ({digest:#010x}): bump LABELS_FORMAT_VERSION if \
             its shape did, and record the digest"
        );
    }

    /// `distill` refuses `o` for `spec` with an error that says `what`.
    fn refused(o: DistillOptions, spec: &RunSpec, what: &str) {
        let err = distill(spec, &o).unwrap_err().to_string();
        assert!(err.contains(what), "{err}");
    }

    /// The run spec of `preset` with `swimmers` and `algo`, defaults otherwise.
    pub(crate) fn test_spec(
        preset: crate::env::options::PresetName,
        swimmers: usize,
        algo: crate::algo::config::Algo,
    ) -> RunSpec {
        RunSpec {
            preset,
            swimmers,
            algo,
            options: crate::rundir::config::RunOptions {
                hyper: Default::default(),
                env: Default::default(),
                net: Default::default(),
                hidden: crate::algo::nn::HIDDEN,
                checkpoint_every: 50,
                eval_episodes: 5,
            },
        }
    }

    /// On a map the map planner labels: round 0's episode is the controller's own
    /// rollout of its planner, and every label that planner's angle in the ego frame.
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "slow in a debug build; run cargo test --release"
    )]
    fn on_a_map_the_map_planner_steers_and_labels_round_0() {
        use crate::env::options::PresetName;
        let config = RunConfig::new(&test_spec(
            PresetName::Env4Bend,
            4,
            crate::algo::config::Algo::Rpo,
        ))
        .unwrap();
        let (env, half_width) = eval_env(&config).unwrap();
        let map = env.map.expect("env-4-bend has a map");
        let teacher = Teacher::for_env(&env, PlannerConfig::DEFAULT, MapTeacher::Planner).unwrap();
        assert!(matches!(teacher, Teacher::Map(_)));
        let seed = distill_seed(1, 0, 0);
        let got = label_episode(env, half_width, &teacher, None, seed, LabelRule::PLAIN).unwrap();
        let planner = controller::Planner::new(&map, &env.params);
        let mut e = SwarmEnv::new(env).unwrap();
        let r = controller::rollout(&planner, &mut e, seed, &mut []).unwrap();
        assert!(r.first_failure.is_none());
        assert_eq!(got.steps, r.steps);
        assert_eq!(got.all_in, r.all_absorbed);
        assert_eq!(got.data.len(), r.steps as usize);
        e.reset(Some(seed)).unwrap();
        for &label in &got.data.actions {
            let view = e.camera_view();
            let theta_m = planner.act_view_in(&view, Some(&map)).theta_m;
            let b = sim::obs::frame_bearing(&view);
            assert_eq!(label, sim::angle::wrap(theta_m - b));
            e.step_state(theta_m).unwrap();
        }
    }

    /// `trainer distill` on a map (env-4-bend, 4 swimmers, one DAgger round of one
    /// episode) writes a run, and says the map planner taught it.
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "slow in a debug build; run cargo test --release"
    )]
    fn a_map_run_distils_end_to_end() {
        use crate::env::options::PresetName;
        let root = std::env::temp_dir().join(format!("distill-map-test-{}", std::process::id()));
        let opts = DistillOptions::small(root.join("bend"));
        let (dir, report) = distill(
            &test_spec(PresetName::Env4Bend, 4, crate::algo::config::Algo::Rpo),
            &opts,
        )
        .unwrap();
        assert!(report.teacher.contains("map planner"), "{}", report.teacher);
        assert_eq!(report.planner, None);
        assert_eq!(report.rounds.len(), 2);
        // The planner delivers every swimmer of the bend's first training episode.
        assert_eq!(report.rounds[0].all_in, 1.0);
        assert!(report.rounds[1].labels > 0);
        assert!(Checkpoint::load(&dir).is_ok());
        // The map planner's labels are not the search's.
        let bend = test_spec(PresetName::Env4Bend, 4, crate::algo::config::Algo::Rpo);
        refused(
            DistillOptions {
                labels_from: Some(dir.clone()),
                map_teacher: MapTeacher::Search,
                ..DistillOptions::small(root.join("search-from"))
            },
            &bend,
            "another teacher",
        );
        let _ = std::fs::remove_dir_all(&root);
    }

    /// With `--map-teacher search` the search among the walls labels: round 0's
    /// episode is the search's own, each label its angle in the policy's frame; the
    /// run says so, and the option is refused where it has no meaning.
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "slow in a debug build; run cargo test --release"
    )]
    fn the_search_among_walls_can_teach_a_map_run() {
        use crate::env::options::{EncodingName, PresetName};
        let mut bend = test_spec(PresetName::Env4Bend, 4, crate::algo::config::Algo::Rpo);
        bend.options.env.encoding = Some(EncodingName::EgoPath);
        let search = PlannerConfig {
            horizon: 30,
            fan: 1,
            straight_in: 0,
            ..PlannerConfig::DEFAULT
        };
        let config = RunConfig::new(&bend).unwrap();
        let (env, half_width) = eval_env(&config).unwrap();
        let map = env.map.unwrap();
        let teacher = Teacher::for_env(&env, search, MapTeacher::Search).unwrap();
        assert_eq!(teacher.name(), Teacher::MAP_SEARCH);
        let seed = distill_seed(1, 0, 0);
        let got = label_episode(env, half_width, &teacher, None, seed, LabelRule::PLAIN).unwrap();
        let planner = Planner::on_map(search, env.params, &map).unwrap();
        let map_planner = controller::Planner::new(&map, &env.params);
        let mut e = SwarmEnv::new(env).unwrap();
        e.reset(Some(seed)).unwrap();
        let mut turned = 0;
        for &label in &got.data.actions {
            let (theta_m, _) = planner.plan(e.state()).unwrap();
            let view = e.camera_view();
            let in_frame = policy_frame_action(env.encoding, &view, e.navigator(), theta_m);
            assert_eq!(label.to_bits(), in_frame.to_bits());
            // Not the map planner's episode: the search turns where it would not.
            let own = map_planner.act_view_in(&view, Some(&map)).theta_m;
            turned += usize::from(own.to_bits() != theta_m.to_bits());
            e.step_state(theta_m).unwrap();
        }
        assert_eq!(got.steps, e.state().steps);
        assert_eq!(got.data.len(), got.steps as usize);
        assert!(turned > 0);
        let root = std::env::temp_dir().join(format!("distill-search-test-{}", std::process::id()));
        let opts = DistillOptions {
            map_teacher: MapTeacher::Search,
            planner: search,
            ..DistillOptions::small(root.join("bend"))
        };
        let (_, report) = distill(&bend, &opts).unwrap();
        assert_eq!(report.teacher, Teacher::MAP_SEARCH);
        assert_eq!(report.planner, Some(search));
        assert_eq!(report.rounds[0].mean_steps, f64::from(got.steps));
        refused(
            DistillOptions {
                rollout_base: RolloutBase::Policy,
                ..opts.clone()
            },
            &bend,
            "open space only",
        );
        refused(
            DistillOptions {
                map_teacher: MapTeacher::Search,
                ..DistillOptions::small(root.join("open"))
            },
            &test_spec(PresetName::Env0, 4, crate::algo::config::Algo::Ppo),
            "applies to the env-4-* presets",
        );
        let _ = std::fs::remove_dir_all(&root);
    }

    /// A small distillation (env-0, 4 swimmers, one DAgger round of 2 episodes) on 1 and
    /// on 2 threads writes the same run bit for bit, and `--labels-from` its labels
    /// gives it again without labelling.
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "slow in a debug build; run cargo test --release"
    )]
    fn distillation_does_not_depend_on_the_thread_count() {
        use crate::env::options::{EncodingName, PresetName};
        let mut spec = test_spec(PresetName::Env0, 4, crate::algo::config::Algo::Ppo);
        spec.options.env.encoding = Some(EncodingName::Ego);
        let root = std::env::temp_dir().join(format!("distill-test-{}", std::process::id()));
        let run = |jobs: usize, name: &str, from: Option<PathBuf>, rounds: u32| {
            let opts = DistillOptions {
                rounds,
                round_episodes: 2,
                fit_epochs: 2,
                fit_minibatch: 32,
                augment: 1,
                labels_from: from,
                jobs,
                ..DistillOptions::small(root.join(name))
            };
            let (dir, report) = distill(&spec, &opts).unwrap();
            let ck = Checkpoint::load(&dir).unwrap();
            (
                ck.trainer.actor().clone(),
                ck.trainer.obs_mean_var(),
                report.rounds,
            )
        };
        let one = run(1, "one", None, 1);
        let two = run(2, "two", None, 1);
        assert_eq!(one.0, two.0);
        assert_eq!(one.1, two.1);
        assert_eq!(one.2[1].labels, two.2[1].labels);
        // Labels and their one permuted copy each.
        assert_eq!(one.2[1].dataset, 2 * (one.2[0].labels + one.2[1].labels));
        let again = run(1, "again", Some(root.join("one")), 1);
        assert_eq!(one.0, again.0);
        // A longer run from those labels labels its extra round as a fresh one does.
        let longer = run(1, "longer", Some(root.join("one")), 2);
        let fresh = run(2, "fresh", None, 2);
        assert_eq!(longer.0, fresh.0);
        assert_eq!(longer.1, fresh.1);
        assert_eq!(longer.2[2].labels, fresh.2[2].labels);
        assert_ne!(longer.0, one.0);
        let _ = std::fs::remove_dir_all(&root);
    }

    /// A distilled run fine-tuned with `--obs-norm frozen` keeps the dataset's
    /// observation statistics through `train --resume`; with `update` (the default) the
    /// fine-tuning's observations move them.
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "slow in a debug build; run cargo test --release"
    )]
    fn frozen_statistics_survive_fine_tuning() {
        use crate::algo::config::ObsNorm;
        use crate::commands::train::{train, Start, TrainJob};
        use crate::env::options::{EncodingName, PresetName};
        let root = std::env::temp_dir().join(format!("distill-frozen-{}", std::process::id()));
        let tuned = |norm: ObsNorm| {
            let mut spec = test_spec(PresetName::Env0, 4, crate::algo::config::Algo::Ppo);
            spec.options.env.encoding = Some(EncodingName::Ego);
            spec.options.env.obs_norm = norm;
            let opts = DistillOptions::small(root.join(format!("{norm:?}")));
            let (dir, _) = distill(&spec, &opts).unwrap();
            let before = Checkpoint::load(&dir).unwrap().trainer.obs_mean_var();
            train(&TrainJob {
                start: Start::Resume(dir.clone()),
                stop_after: Some(2),
                progress: false,
                critic_warmup: 1,
                threads: 1,
            })
            .unwrap();
            let ck = Checkpoint::load(&dir).unwrap();
            assert_eq!(ck.trainer.iteration(), 2);
            (before, ck.trainer.obs_mean_var())
        };
        let (before, after) = tuned(ObsNorm::Frozen);
        assert_eq!(before, after);
        let (before, after) = tuned(ObsNorm::Update);
        assert_ne!(before, after);
        let _ = std::fs::remove_dir_all(&root);
    }

    /// With `--tie-tolerance 0` the planning reference labels as without it (same
    /// episode, same labels), and every state whose candidates tie carries the other
    /// tied angles, in the policy's frame; the best candidate's cost is theirs. With a
    /// tolerance of a few steps, more alternatives.
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "slow in a debug build; run cargo test --release"
    )]
    fn tied_candidates_become_alternatives_of_the_same_labels() {
        use crate::env::options::{EncodingName, PresetName};
        let mut spec = test_spec(PresetName::Env2, 9, crate::algo::config::Algo::Ppo);
        spec.options.env.encoding = Some(EncodingName::EgoSorted);
        let config = RunConfig::new(&spec).unwrap();
        let (env, half_width) = eval_env(&config).unwrap();
        let teacher = Teacher::for_env(&env, PlannerConfig::DEFAULT, MapTeacher::Planner).unwrap();
        let Teacher::Search(planner) = &teacher else {
            panic!("open space has the search planner");
        };
        let seed = distill_seed(1, 0, 3);
        let plain = label_episode(env, half_width, &teacher, None, seed, LabelRule::PLAIN).unwrap();
        let tied = label_episode(
            env,
            half_width,
            &teacher,
            None,
            seed,
            LabelRule {
                tie_tolerance: Some(0.0),
                ..LabelRule::PLAIN
            },
        )
        .unwrap();
        let wide = label_episode(
            env,
            half_width,
            &teacher,
            None,
            seed,
            LabelRule {
                tie_tolerance: Some(3.0),
                ..LabelRule::PLAIN
            },
        )
        .unwrap();
        assert_eq!(tied.steps, plain.steps);
        assert_eq!(tied.data.actions, plain.data.actions);
        assert_eq!(tied.data.obs, plain.data.obs);
        assert_eq!(tied.data.alternatives.len(), tied.data.len());
        let count = |l: &Labelled| l.data.alternatives.iter().map(Vec::len).sum::<usize>();
        assert!(
            count(&tied) > 0,
            "no state of the episode had tied candidates"
        );
        assert!(count(&wide) > count(&tied));
        // Replay: each state's alternatives are its other candidates of the best cost.
        let mut e = SwarmEnv::new(env).unwrap();
        e.reset(Some(seed)).unwrap();
        for (j, &label) in tied.data.actions.iter().enumerate() {
            let (cands, _) = planner.candidates(e.state()).unwrap();
            let best = crate::plan::choose(&cands);
            let view = e.camera_view();
            let frame = |a| policy_frame_action(env.encoding, &view, e.navigator(), a);
            assert_eq!(label, frame(best.angle));
            for &alt in tied.data.alternatives_of(j) {
                assert_ne!(alt, label);
                assert!(cands
                    .iter()
                    .any(|c| c.cost == best.cost && frame(c.angle) == alt));
            }
            e.step_state(best.angle).unwrap();
        }
    }

    /// `--tie-tolerance` and `--rollout-base policy` are refused where they cannot
    /// apply; `--hidden` gives the run's networks that width; `distill.json` records
    /// all three, and `config.json` the width.
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "slow in a debug build; run cargo test --release"
    )]
    fn wide_and_tied_distillations_and_their_refusals() {
        use crate::env::options::{EncodingName, PresetName};
        let root = std::env::temp_dir().join(format!("distill-wide-{}", std::process::id()));
        let mut spec = test_spec(PresetName::Env0, 4, crate::algo::config::Algo::Ppo);
        spec.options.env.encoding = Some(EncodingName::EgoSorted);
        spec.options.hidden = 128;
        let opts = DistillOptions {
            tie_tolerance: Some(0.0),
            rollout_base: RolloutBase::Policy,
            ..DistillOptions::small(root.join("wide"))
        };
        let (dir, report) = distill(&spec, &opts).unwrap();
        let ck = Checkpoint::load(&dir).unwrap();
        assert_eq!(ck.trainer.actor().as_mlp().map(|m| m.hidden()), Some(128));
        let json = std::fs::read_to_string(dir.join(DISTILL_FILE)).unwrap();
        for field in [
            "\"hidden\": 128",
            "\"tie_tolerance\": 0.0",
            "\"rollout_base\": \"policy\"",
        ] {
            assert!(json.contains(field), "{field} not in {json}");
        }
        assert_eq!(report.hidden, 128);
        let config = std::fs::read_to_string(dir.join(CONFIG_FILE)).unwrap();
        assert!(config.contains("\"hidden\": 128"), "{config}");
        let from = DistillOptions {
            labels_from: Some(dir.clone()),
            out: root.join("from"),
            ..opts.clone()
        };
        refused(from, &spec, "--labels-from");
        let augment = DistillOptions {
            augment: 1,
            out: root.join("augment"),
            ..opts.clone()
        };
        refused(augment, &spec, "--augment");
        let negative = DistillOptions {
            tie_tolerance: Some(-1.0),
            out: root.join("negative"),
            ..opts.clone()
        };
        refused(negative, &spec, "at least 0");
        let map = DistillOptions {
            out: root.join("map"),
            ..opts.clone()
        };
        let bend = test_spec(PresetName::Env4Bend, 4, crate::algo::config::Algo::Rpo);
        refused(map, &bend, "open space");
        let plain = DistillOptions {
            tie_tolerance: None,
            ..opts.clone()
        };
        let map = DistillOptions {
            out: root.join("map-policy"),
            ..plain.clone()
        };
        refused(map, &bend, "--rollout-base policy needs");
        let from = DistillOptions {
            labels_from: Some(dir.clone()),
            out: root.join("from-policy"),
            ..plain
        };
        refused(
            from,
            &spec,
            "--rollout-base policy cannot take --labels-from",
        );
        // Nor do its labels pass for the plain planner's.
        let from_plain = DistillOptions {
            labels_from: Some(dir.clone()),
            ..DistillOptions::small(root.join("from-plain"))
        };
        refused(from_plain, &spec, "another rollout base");
        let _ = std::fs::remove_dir_all(&root);
    }

    /// `--rollout-under RUN`: round 0's labels are the search's picks with that run's
    /// policy steering the copies (by hand, through `Planner::candidates_under`), not
    /// the plain search's everywhere; `distill.json` names the run and its checkpoint's
    /// digest; the run is refused with another swarm size, on a map, beside
    /// `--rollout-base policy` or `--labels-from`, and its labels pass for no other
    /// teacher's.
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "slow in a debug build; run cargo test --release"
    )]
    fn a_fixed_policy_can_steer_the_searchs_copies() {
        use crate::env::options::{EncodingName, PresetName};
        let root = std::env::temp_dir().join(format!("distill-under-{}", std::process::id()));
        let mut spec = test_spec(PresetName::Env2, 4, crate::algo::config::Algo::Ppo);
        spec.options.env.encoding = Some(EncodingName::EgoSorted);
        // The base: a distilled run (one fit on one episode), any policy will do.
        let (base_dir, _) = distill(&spec, &DistillOptions::small(root.join("base"))).unwrap();
        let opts = DistillOptions {
            rollout_under: Some(base_dir.clone()),
            ..DistillOptions::small(root.join("under"))
        };
        let (dir, report) = distill(&spec, &opts).unwrap();
        let bytes = std::fs::read(base_dir.join(crate::rundir::CHECKPOINT_FILE)).unwrap();
        let record = report.rollout_under.clone().unwrap();
        assert_eq!(record.name, "env-2-n4-ppo-s1");
        assert_eq!(record.checkpoint_fnv1a, format!("{:016x}", fnv1a(&bytes)));
        let json = std::fs::read_to_string(dir.join(DISTILL_FILE)).unwrap();
        assert!(json.contains("\"checkpoint_fnv1a\""), "{json}");
        // Round 0 by hand.
        let base_ck = Checkpoint::load(&base_dir).unwrap();
        let owned = owned_policy(&base_ck.trainer).unwrap();
        let base = owned.as_ref().unwrap();
        let config = RunConfig::new(&spec).unwrap();
        let (env, half_width) = eval_env(&config).unwrap();
        let planner = Planner::new(PlannerConfig::DEFAULT, env.params).unwrap();
        let mut e = SwarmEnv::new(env).unwrap();
        if let Some(w) = half_width {
            e.set_target_half_width(w).unwrap();
        }
        e.reset(Some(distill_seed(1, 0, 0))).unwrap();
        let labels = LabelFile::load(&dir).unwrap();
        let round0 = &labels.rounds[0].actions;
        let mut other = 0;
        for &label in round0 {
            let (cands, _) = planner.candidates_under(e.state(), &base).unwrap();
            let theta_m = crate::plan::choose(&cands).angle;
            let view = e.camera_view();
            assert_eq!(
                label.to_bits(),
                policy_frame_action(env.encoding, &view, None, theta_m).to_bits()
            );
            other += usize::from(planner.plan(e.state()).unwrap().0.to_bits() != theta_m.to_bits());
            e.step_state(theta_m).unwrap();
        }
        assert_eq!(round0.len(), e.state().steps as usize);
        assert!(
            other > 0,
            "the search under the policy chose as the plain one everywhere"
        );
        // Refusals.
        let nine = test_spec(PresetName::Env2, 9, crate::algo::config::Algo::Ppo);
        refused(
            DistillOptions {
                out: root.join("nine"),
                ..opts.clone()
            },
            &nine,
            "another swarm size",
        );
        let bend = test_spec(PresetName::Env4Bend, 4, crate::algo::config::Algo::Rpo);
        refused(
            DistillOptions {
                out: root.join("map"),
                ..opts.clone()
            },
            &bend,
            "open space only",
        );
        refused(
            DistillOptions {
                out: root.join("both"),
                rollout_base: RolloutBase::Policy,
                ..opts.clone()
            },
            &spec,
            "give one",
        );
        refused(
            DistillOptions {
                out: root.join("from"),
                labels_from: Some(base_dir.clone()),
                ..opts.clone()
            },
            &spec,
            "cannot take --labels-from",
        );
        refused(
            DistillOptions {
                out: root.join("missing"),
                rollout_under: Some(root.join("no-such-run")),
                ..opts.clone()
            },
            &spec,
            "not a run",
        );
        refused(
            DistillOptions {
                labels_from: Some(dir.clone()),
                ..DistillOptions::small(root.join("from-plain"))
            },
            &spec,
            "--rollout-under",
        );
        let _ = std::fs::remove_dir_all(&root);
    }

    /// A 9-swimmer env-2 `ego-sorted` run, and a search with no fan and no straight-in
    /// candidates: only the baseline's angle to choose, so that teacher is the baseline.
    fn baseline_only() -> (RunSpec, PlannerConfig) {
        use crate::env::options::{EncodingName, PresetName};
        let mut spec = test_spec(PresetName::Env2, 9, crate::algo::config::Algo::Ppo);
        spec.options.env.encoding = Some(EncodingName::EgoSorted);
        let planner = PlannerConfig {
            fan: 0,
            straight_in: 0,
            ..PlannerConfig::DEFAULT
        };
        (spec, planner)
    }

    /// The baseline's episode of `spec`'s evaluation environment from reset `seed`, by
    /// hand, with `noise` (standard deviation) from the episode's disturbance generator
    /// added to every applied angle: every observation, every action in the policy's
    /// frame, and the steps.
    fn baseline_episode(
        spec: &RunSpec,
        seed: u64,
        noise: Option<f32>,
    ) -> (Vec<f32>, Vec<f32>, u32) {
        let config = RunConfig::new(spec).unwrap();
        let (env, _) = eval_env(&config).unwrap();
        let baseline = controller::Baseline::from_params(&env.params);
        let mut e = SwarmEnv::new(env).unwrap();
        e.reset(Some(seed)).unwrap();
        let mut rng = Pcg64::seed_from_u64(seed ^ NOISE_SEED_XOR);
        let (mut obs, mut actions) = (Vec::new(), Vec::new());
        let mut raw = vec![0.0f32; env.obs_len()];
        loop {
            e.observe(&mut raw).unwrap();
            obs.extend_from_slice(&raw);
            let view = e.camera_view();
            let a = baseline.act_view(&view).theta_m;
            actions.push(policy_frame_action(env.encoding, &view, None, a));
            let applied = match noise {
                Some(s) => a + s * crate::algo::nn::standard_normal(&mut rng) as f32,
                None => a,
            };
            let r = e.step_state(applied).unwrap();
            if r.terminated || r.truncated {
                break;
            }
        }
        (obs, actions, e.state().steps)
    }

    /// The planner's search options reach the teacher: with no fan and no straight-in
    /// candidates the search has only the baseline's angle to choose, so round 0's
    /// episode (steered by the planner) is the baseline's own, step for step; the
    /// report and labels.bin record the search. Labels of another search, and search
    /// options on a map (whose teacher is the map planner), are refused.
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "slow in a debug build; run cargo test --release"
    )]
    fn the_planners_search_options_set_the_teacher() {
        use crate::env::options::PresetName;
        let root = std::env::temp_dir().join(format!("distill-search-{}", std::process::id()));
        let (spec, only_baseline) = baseline_only();
        let opts = DistillOptions {
            planner: only_baseline,
            ..DistillOptions::small(root.join("baseline-only"))
        };
        let (dir, report) = distill(&spec, &opts).unwrap();
        assert_eq!(report.planner, Some(only_baseline));
        let labels = LabelFile::load(&dir).unwrap();
        assert_eq!(labels.planner, only_baseline);
        let (_, _, steps) = baseline_episode(&spec, report.rounds[0].first_seed, None);
        assert_eq!(report.rounds[0].mean_steps, steps as f64);
        assert_eq!(labels.rounds[0].labels, steps as usize);
        let from = DistillOptions {
            labels_from: Some(dir.clone()),
            ..DistillOptions::small(root.join("from"))
        };
        refused(from, &spec, "another planner search");
        let bend = test_spec(PresetName::Env4Bend, 4, crate::algo::config::Algo::Rpo);
        refused(
            DistillOptions {
                out: root.join("map"),
                ..opts.clone()
            },
            &bend,
            "a map's default teacher is the map planner",
        );
        refused(
            DistillOptions {
                planner: PlannerConfig {
                    hold: 0,
                    ..PlannerConfig::DEFAULT
                },
                ..DistillOptions::small(root.join("hold0"))
            },
            &spec,
            "--hold must be at least 1",
        );
        let _ = std::fs::remove_dir_all(&root);
    }

    /// `--steer-noise`: round 0's episode is the teacher's with the disturbances of the
    /// episode's own generator added to every applied angle, and its labels are the
    /// teacher's noiseless actions in the states so visited. With the baseline as the
    /// only candidate the teacher is the baseline, so the test replays it by hand.
    /// Labels of another noise, and a negative noise, are refused.
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "slow in a debug build; run cargo test --release"
    )]
    fn steering_noise_disturbs_the_episodes_not_the_labels() {
        let root = std::env::temp_dir().join(format!("distill-noise-{}", std::process::id()));
        let (spec, only_baseline) = baseline_only();
        let sigma = 0.3f32;
        let opts = DistillOptions {
            rounds: 0,
            planner: only_baseline,
            steer_noise: sigma,
            ..DistillOptions::small(root.join("noisy"))
        };
        let (dir, report) = distill(&spec, &opts).unwrap();
        assert_eq!(report.steer_noise, sigma);
        let json = std::fs::read_to_string(dir.join(DISTILL_FILE)).unwrap();
        assert!(json.contains("\"steer_noise\": 0.3"), "{json}");
        let labels = LabelFile::load(&dir).unwrap();
        let round = &labels.rounds[0];
        let seed = report.rounds[0].first_seed;
        let (obs, actions, steps) = baseline_episode(&spec, seed, Some(sigma));
        assert_eq!(round.obs, obs);
        assert_eq!(round.actions, actions);
        assert_eq!(report.rounds[0].mean_steps, steps as f64);
        // The disturbed episode is not the baseline's own.
        let (plain_obs, _, plain_steps) = baseline_episode(&spec, seed, None);
        assert!(plain_steps != steps || plain_obs != obs);
        let from = |noise: f32, name: &str| DistillOptions {
            rounds: 0,
            planner: only_baseline,
            steer_noise: noise,
            labels_from: Some(dir.clone()),
            ..DistillOptions::small(root.join(name))
        };
        refused(from(0.0, "from-plain"), &spec, "another --steer-noise");
        refused(
            from(0.1, "from-other"),
            &spec,
            "another --steer-noise (0.3 rad, this run 0.1)",
        );
        // The same noise takes the labels and gives the run again.
        let (_, again) = distill(&spec, &from(sigma, "from-same")).unwrap();
        assert_eq!(again.rounds[0].fit.loss, report.rounds[0].fit.loss);
        refused(
            DistillOptions {
                steer_noise: -0.1,
                ..DistillOptions::small(root.join("negative"))
            },
            &spec,
            "--steer-noise must be a finite standard deviation of at least 0 rad, got -0.1",
        );
        let _ = std::fs::remove_dir_all(&root);
    }

    /// A report of the first version (no teacher, width, ties or rollout base) reads
    /// with those defaulted; one with them reads them back.
    #[test]
    fn every_version_of_the_report_reads() {
        let root = std::env::temp_dir().join(format!("distill-report-{}", std::process::id()));
        std::fs::create_dir_all(&root).unwrap();
        let round = r#"{"round": 0, "steered_by": "planner", "first_seed": 5001000000,
            "episodes": 2, "mean_steps": 40.0, "all_in": 1.0, "labels": 80, "dataset": 80,
            "ms_per_label": 1.5, "fit": {"loss": 0.1, "mean_abs_error": 0.2,
            "within_0_1": 0.3, "outside_pi": 0.0}, "seconds": 1.0}"#;
        let old = format!(
            r#"{{"run": "env-0-n4-ppo-s1", "planner": null,
            "fit": {{"epochs": 20, "minibatch": 256, "learning_rate": 0.001}},
            "init_log_std": -1.5, "labels_from": null, "seed_scheme": "s",
            "rounds": [{round}], "seconds": 2.0}}"#
        );
        std::fs::write(root.join(DISTILL_FILE), &old).unwrap();
        let r = DistillReport::read(&root).unwrap();
        assert_eq!((r.rounds.len(), r.teacher.as_str()), (1, ""));
        assert_eq!(
            (r.hidden, r.tie_tolerance, r.rollout_base),
            (64, None, RolloutBase::Baseline)
        );
        let new = old.replacen(
            r#""planner": null,"#,
            r#""planner": null, "teacher": "t", "hidden": 96, "tie_tolerance": 1.0, "rollout_base": "policy","#,
            1,
        );
        std::fs::write(root.join(DISTILL_FILE), &new).unwrap();
        let r = DistillReport::read(&root).unwrap();
        assert_eq!(
            (r.hidden, r.tie_tolerance, r.rollout_base),
            (96, Some(1.0), RolloutBase::Policy)
        );
        std::fs::write(root.join(DISTILL_FILE), "{").unwrap();
        let err = format!("{:#}", DistillReport::read(&root).unwrap_err());
        assert!(err.contains("not a distillation report"), "{err}");
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn distill_seeds_are_disjoint_from_the_evaluations() {
        let eval_max = super::super::eval::episode_seed(1000, 9999);
        assert!(distill_seed(0, 0, 0) > eval_max);
        assert_ne!(distill_seed(1, 0, 5), distill_seed(1, 1, 5));
        assert_ne!(distill_seed(1, 0, 5), distill_seed(2, 0, 5));
    }

    #[test]
    fn the_policy_frame_action_is_the_inverse_of_field_angle() {
        let view = sim::obs::SwarmView {
            x: &[5.0, 0.0, 30.0],
            y: &[0.0, 0.0, -4.0],
            phi: &[0.0; 3],
            absorbed: &[false, true, false],
            target: sim::Target {
                x: -3.0,
                y: 10.0,
                r: 2.0,
            },
        };
        for theta in [-3.0f32, -1.0, 0.0, 0.5, 2.5, 3.1] {
            for enc in [Encoding::Ego, Encoding::FullBearing] {
                let a = policy_frame_action(enc, &view, None, theta);
                assert!(a.abs() <= core::f32::consts::PI);
                let back = field_angle(enc, &view, a);
                assert!(
                    sim::angle::wrap(back - theta).abs() < 1e-5,
                    "{enc:?} {theta}"
                );
            }
        }
        // Ego: the angle from swimmer 0 to the target is the frame's bearing, so
        // steering straight along it is action 0.
        let b = libm::atan2f(10.0, -8.0);
        assert!(policy_frame_action(Encoding::Ego, &view, None, b).abs() < 1e-6);
    }
}
