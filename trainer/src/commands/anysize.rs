//! `trainer anysize`: one any-size policy (`--net anysize`) on env-2 with every swarm
//! size of [`SIZES`], beside the classical baseline on the same episodes, with and
//! without tracking dropouts; writes `anysize.csv`, `anysize.md` and `anysize.png`.
//!
//! # Episodes
//!
//! For each swarm size `N`, episode `k` is env-2 with `N` swimmers reset with
//! [`episode_seed`]`(seed, k)`, `trainer eval`'s episodes: with seed 1 they are the
//! episodes of `trainer speed`'s table, so its per-N `ego` policies' figures
//! (`--speed-csv`, the `best` rows of env-2) are on the same episodes and are copied
//! beside ours (`ego_all_in`, `ego_steps`; empty where `trainer speed` has no policy).
//! The baseline's figures are recomputed here and checked against that file's.
//!
//! Steps: the mean episode length, an episode that does not deliver every swimmer
//! counting with its length (500 when truncated), as in `trainer speed`.
//!
//! # Dropouts
//!
//! The `dropout_*` columns run the same episodes with swimmers dropping out of
//! tracking and coming back ([`crate::env::anysize`]; rates `--dropout`,
//! `--dropout-return`), drawn from each episode's reset seed, so the policy and the
//! baseline see the same losses. Both act on the tracked swimmers only.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use controller::{Baseline, Controller};
use serde::{Deserialize, Serialize};
use sim::obs::Encoding;
use sim::{EnvConfig, Preset, SwarmEnv};

use super::eval::{episode_seed, not_a_controller_policy};
use super::plots::{self, Panel, Series};
use crate::algo::policy::owned_anysize;
use crate::env::anysize::{AnySizeEnv, Tracking, ViewBuf};
use crate::rundir::atomic::write_atomic;
use crate::rundir::checkpoint::Checkpoint;
use crate::rundir::metrics::{csv_float, from_csv, to_csv};

/// The swarm sizes evaluated.
pub const SIZES: [usize; 8] = [1, 4, 9, 16, 25, 36, 49, 64];

/// `trainer anysize`.
#[derive(Debug, Clone, Args)]
pub struct AnySizeOptions {
    /// The any-size run (trained with --net anysize; holds checkpoint.bin).
    #[arg(long, value_name = "DIR")]
    pub run: PathBuf,
    /// Output folder: anysize.csv, anysize.md, anysize.png.
    #[arg(long, default_value = "results/anysize")]
    pub out: PathBuf,
    /// Evaluation episodes per swarm size.
    #[arg(long, default_value_t = 100)]
    pub episodes: u32,
    /// Evaluation seed (episode k is reset with 1_000_000 + seed * 10_000 + k).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Per-step probability that a tracked swimmer is lost, in the dropout columns.
    #[arg(long, default_value_t = 0.02)]
    pub dropout: f32,
    /// Per-step probability that a lost swimmer is found again, in the dropout columns.
    #[arg(long, default_value_t = 0.2)]
    pub dropout_return: f32,
    /// `trainer speed`'s table, for the per-N `ego` policies' figures on the same
    /// episodes (read if it exists).
    #[arg(long, default_value = "results/speed/speed.csv")]
    pub speed_csv: PathBuf,
}

/// One row of `anysize.csv`.
#[derive(Debug, Clone, Default, Serialize)]
pub struct AnySizeRow {
    /// Swarm size N.
    pub swimmers: usize,
    /// Share of episodes with every swimmer delivered, the any-size policy.
    #[serde(with = "csv_float")]
    pub all_in: f64,
    /// Its mean steps.
    #[serde(with = "csv_float")]
    pub steps: f64,
    /// Its mean swimmers delivered.
    #[serde(with = "csv_float")]
    pub absorbed: f64,
    /// The baseline's all-in share.
    #[serde(with = "csv_float")]
    pub baseline_all_in: f64,
    /// The baseline's mean steps.
    #[serde(with = "csv_float")]
    pub baseline_steps: f64,
    /// The per-N `ego` policy's all-in share (`trainer speed`), if there is one.
    pub ego_all_in: Option<f64>,
    /// The per-N `ego` policy's mean steps (`trainer speed`), if there is one.
    pub ego_steps: Option<f64>,
    /// `steps / ego_steps`.
    pub steps_over_ego: Option<f64>,
    /// With dropouts: the any-size policy's all-in share.
    #[serde(with = "csv_float")]
    pub dropout_all_in: f64,
    /// With dropouts: its mean steps.
    #[serde(with = "csv_float")]
    pub dropout_steps: f64,
    /// With dropouts: the baseline's all-in share.
    #[serde(with = "csv_float")]
    pub baseline_dropout_all_in: f64,
    /// With dropouts: the baseline's mean steps.
    #[serde(with = "csv_float")]
    pub baseline_dropout_steps: f64,
    /// With dropouts: the mean share of swimmers out of tracking per step.
    #[serde(with = "csv_float")]
    pub dropout_share_lost: f64,
}

/// A row of `speed.csv`, as `trainer speed` writes it.
#[derive(Debug, Deserialize)]
struct SpeedCsvRow {
    preset: String,
    swimmers: usize,
    method: String,
    all_in: f64,
    steps: f64,
}

/// What a controller did on a set of episodes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figures {
    /// Share of episodes with every swimmer delivered.
    pub all_in: f64,
    /// Mean episode length.
    pub steps: f64,
    /// Mean swimmers delivered.
    pub absorbed: f64,
    /// Mean share of swimmers out of tracking per step.
    pub share_lost: f64,
}

/// `episodes` env-2 episodes of `n` swimmers under `controller`, each reset with
/// [`episode_seed`]`(seed, k)`, the controller seeing the tracked swimmers of
/// `tracking` (no dropout: all of them, exactly [`controller::rollout`]'s episode).
pub fn run_episodes(
    controller: &dyn Controller,
    n: usize,
    seed: u64,
    episodes: u32,
    tracking: &AnySizeEnv,
) -> Result<Figures> {
    let mut config = EnvConfig::preset(Preset::Env2, n);
    config.encoding = Encoding::Ego;
    let mut env = SwarmEnv::new(config).context("cannot build the evaluation environment")?;
    let mut buf = ViewBuf::default();
    let (mut wins, mut steps, mut absorbed) = (0u32, 0u64, 0u64);
    let (mut lost, mut seen) = (0u64, 0u64);
    for k in 0..episodes {
        let s = episode_seed(seed, k);
        env.reset(Some(s))
            .with_context(|| format!("episode {k} (seed {s})"))?;
        let mut t = Tracking::new(s);
        t.start(n);
        loop {
            let action = controller.act_view(&t.view(&env.camera_view(), &mut buf));
            lost += (n - t.tracked_count()) as u64;
            seen += n as u64;
            let r = env
                .step_state(action.theta_m)
                .with_context(|| format!("episode {k} (seed {s})"))?;
            if r.terminated || r.truncated {
                break;
            }
            t.step(tracking);
        }
        let state = env.state();
        let a = state.absorbed_count();
        wins += u32::from(a == n);
        steps += state.steps as u64;
        absorbed += a as u64;
    }
    let e = episodes.max(1) as f64;
    Ok(Figures {
        all_in: wins as f64 / e,
        steps: steps as f64 / e,
        absorbed: absorbed as f64 / e,
        share_lost: lost as f64 / seen.max(1) as f64,
    })
}

/// `trainer anysize`: evaluates, writes the files, returns the Markdown table.
pub fn anysize(opts: &AnySizeOptions) -> Result<String> {
    if opts.episodes == 0 {
        anyhow::bail!("--episodes must be at least 1");
    }
    let drop = AnySizeEnv {
        min_swimmers: 1,
        max_swimmers: *SIZES.iter().max().unwrap_or(&1),
        dropout: opts.dropout,
        dropout_return: opts.dropout_return,
    };
    drop.validate()
        .map_err(|(flag, why)| anyhow::anyhow!("{flag} {why}"))?;
    let none = AnySizeEnv {
        dropout: 0.0,
        ..drop
    };
    let ck = Checkpoint::load(&opts.run)?;
    let owned = owned_anysize(&ck.trainer)?;
    let policy = owned.as_ref().map_err(not_a_controller_policy)?;
    let baseline = Baseline::from_params(&EnvConfig::preset(Preset::Env2, 1).params);
    let speed: Vec<SpeedCsvRow> = std::fs::read_to_string(&opts.speed_csv)
        .map(|t| from_csv(&t))
        .unwrap_or_default();
    let speed_of = |n: usize, method: &str| {
        speed
            .iter()
            .find(|r| r.preset == "env-2" && r.swimmers == n && r.method == method)
    };
    let mut rows = Vec::new();
    for &n in &SIZES {
        let t0 = std::time::Instant::now();
        let p = run_episodes(&policy, n, opts.seed, opts.episodes, &none)?;
        let b = run_episodes(&baseline, n, opts.seed, opts.episodes, &none)?;
        let pd = run_episodes(&policy, n, opts.seed, opts.episodes, &drop)?;
        let bd = run_episodes(&baseline, n, opts.seed, opts.episodes, &drop)?;
        let ego = speed_of(n, "best");
        if let Some(sb) = speed_of(n, "baseline") {
            if opts.seed == 1 && opts.episodes == 100 && (sb.steps - b.steps).abs() > 1e-9 {
                eprintln!(
                    "note: the baseline's mean steps at N = {n} ({:.1}) differ from {}'s ({:.1}): not the same episodes",
                    b.steps,
                    opts.speed_csv.display(),
                    sb.steps
                );
            }
        }
        eprintln!(
            "N = {n:2}: any-size {:.0}% all-in, {:.1} steps; baseline {:.0}%, {:.1}; with dropouts {:.0}%, {:.1} (baseline {:.0}%, {:.1}) [{:.1} s]",
            100.0 * p.all_in,
            p.steps,
            100.0 * b.all_in,
            b.steps,
            100.0 * pd.all_in,
            pd.steps,
            100.0 * bd.all_in,
            bd.steps,
            t0.elapsed().as_secs_f64()
        );
        rows.push(AnySizeRow {
            swimmers: n,
            all_in: p.all_in,
            steps: p.steps,
            absorbed: p.absorbed,
            baseline_all_in: b.all_in,
            baseline_steps: b.steps,
            ego_all_in: ego.map(|r| r.all_in),
            ego_steps: ego.map(|r| r.steps),
            steps_over_ego: ego.map(|r| p.steps / r.steps),
            dropout_all_in: pd.all_in,
            dropout_steps: pd.steps,
            baseline_dropout_all_in: bd.all_in,
            baseline_dropout_steps: bd.steps,
            dropout_share_lost: pd.share_lost,
        });
    }
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let csv = to_csv(&rows).context("cannot encode anysize.csv")?;
    write_atomic(&opts.out.join("anysize.csv"), csv.as_bytes())?;
    let md = table(&rows, opts, &ck);
    write_atomic(&opts.out.join("anysize.md"), md.as_bytes())?;
    figure(&opts.out.join("anysize.png"), &rows, opts)?;
    Ok(md)
}

fn pct(v: f64) -> String {
    format!("{:.0}%", 100.0 * v)
}

fn table(rows: &[AnySizeRow], opts: &AnySizeOptions, ck: &Checkpoint) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Any-size policy `{}` ({} steps) on env-2, {} episodes per N (seed {}); dropouts: lost with probability {} per step, found with {}.\n",
        ck.config.name,
        ck.trainer.global_step(),
        opts.episodes,
        opts.seed,
        opts.dropout,
        opts.dropout_return
    );
    let _ = writeln!(
        s,
        "| N | all-in | steps | baseline all-in | baseline steps | per-N ego all-in | per-N ego steps | steps / ego | dropouts: all-in | dropouts: steps | dropouts: baseline all-in | dropouts: baseline steps | share lost |"
    );
    let _ = writeln!(s, "|{}", " --- |".repeat(13));
    let opt = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or("-".into(), f);
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {:.1} | {} | {:.1} | {} | {} | {} | {} | {:.1} | {} | {:.1} | {:.1}% |",
            r.swimmers,
            pct(r.all_in),
            r.steps,
            pct(r.baseline_all_in),
            r.baseline_steps,
            opt(r.ego_all_in, &pct),
            opt(r.ego_steps, &|v| format!("{v:.1}")),
            opt(r.steps_over_ego, &|v| format!("{v:.2}")),
            pct(r.dropout_all_in),
            r.dropout_steps,
            pct(r.baseline_dropout_all_in),
            r.baseline_dropout_steps,
            100.0 * r.dropout_share_lost
        );
    }
    s
}

fn figure(path: &Path, rows: &[AnySizeRow], opts: &AnySizeOptions) -> Result<()> {
    let n = |r: &AnySizeRow| r.swimmers as f64;
    let series = |label: &str, pick: &dyn Fn(&AnySizeRow) -> Option<f64>| Series {
        label: label.to_string(),
        points: rows
            .iter()
            .filter_map(|r| pick(r).map(|v| (n(r), v)))
            .collect(),
    };
    let panel = |title: &str, y: &str, list: Vec<Series>| Panel {
        title: title.to_string(),
        x_label: "swimmers N".into(),
        y_label: y.to_string(),
        series: list,
    };
    let panels = [
        panel(
            "all-in rate",
            "share of episodes, every swimmer in",
            vec![
                series("any-size policy", &|r| Some(r.all_in)),
                series("baseline", &|r| Some(r.baseline_all_in)),
                series("per-N ego policy", &|r| r.ego_all_in),
                series("any-size, dropouts", &|r| Some(r.dropout_all_in)),
                series("baseline, dropouts", &|r| Some(r.baseline_dropout_all_in)),
            ],
        ),
        panel(
            "mean steps",
            "steps (500 = truncated)",
            vec![
                series("any-size policy", &|r| Some(r.steps)),
                series("baseline", &|r| Some(r.baseline_steps)),
                series("per-N ego policy", &|r| r.ego_steps),
                series("any-size, dropouts", &|r| Some(r.dropout_steps)),
                series("baseline, dropouts", &|r| Some(r.baseline_dropout_steps)),
            ],
        ),
    ];
    plots::figure(
        path,
        &format!(
            "one any-size policy on env-2, {} episodes per swarm size (trained on 4..25)",
            opts.episodes
        ),
        &panels,
        2,
    )
}
