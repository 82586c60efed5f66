//! `trainer robustness`: how each policy and the classical baseline fare as the
//! realistic world ([`sim::World`]) gets harsher, one effect at a time and all of them
//! together.
//!
//! # What is measured
//!
//! For every policy (a run directory or a policy compiled into `controller::policies`)
//! and for the baseline controller (once per swarm size among the policies), on a grid
//! of levels of each effect alone ([`EFFECTS`]: `D_r`, `D_t`, `delta`, `u` (drift speed `|u|` in a random
//! direction), `sigma_obs`, `sigma_phi`, `L`) and of all of them together (`all`: env-3's
//! levels, `sim::World::LAB`, scaled by 0..2): `episodes` deterministic episodes (the
//! policy's mean action through the controller's forward pass), reset with the seeds
//! `trainer eval` uses ([`super::eval::episode_seed`]), so every controller meets the same
//! targets, start orientations and world draws at a level. Each policy runs in its own
//! environment (its swarm size and target rule, the curriculum's final half-width `d_f`)
//! with the world replaced by the grid's; the controllers act on the camera's view.
//!
//! # Outputs
//!
//! `robustness.csv` (one row per controller, effect and level: all-in rate, mean
//! absorbed, mean steps to finish), `robustness_all_in.png` and
//! `robustness_steps.png` (one panel per effect), and `robustness.md`: the levels where
//! the baseline delivers every swimmer in fewer than 90% of episodes, and what each
//! policy does there.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use controller::{Baseline, Controller, ExportedPolicy, OwnedPolicy};
use rayon::prelude::*;
use serde::Serialize;
use sim::world::{Drift, Latency, Level};
use sim::{EnvConfig, Preset, TargetRule, World};

use super::eval::{eval_env, evaluate, not_a_controller_policy};
use super::plots::{self, Panel, Series};
use crate::algo::policy::owned_policy;
use crate::rundir::atomic::write_atomic;
use crate::rundir::checkpoint::Checkpoint;
use crate::rundir::metrics::{csv_float, to_csv};

/// A baseline all-in rate below this is where the baseline "breaks".
pub const BREAKS_BELOW: f64 = 0.9;

/// One axis of the grid: a world effect and the levels it is evaluated at.
#[derive(Debug, Clone, Copy)]
pub struct Effect {
    /// Short name, in SPEC's notation (`"D_r"`, ..., `"all"`).
    pub name: &'static str,
    /// What it is and its unit, for axis labels.
    pub axis: &'static str,
    /// The levels.
    pub levels: &'static [f32],
    /// The world at a level.
    pub world: fn(f32) -> World,
}

fn scaled_lab(s: f32) -> World {
    let l = World::LAB;
    let scale = |v: Level| Level::range(v.lo * s, v.hi * s);
    World {
        translational_diffusion: scale(l.translational_diffusion),
        rotational_diffusion: scale(l.rotational_diffusion),
        speed_spread: scale(l.speed_spread),
        drift: match l.drift {
            Drift::Random { speed } => Drift::Random {
                speed: scale(speed),
            },
            Drift::Fixed { x, y } => Drift::Fixed { x: x * s, y: y * s },
        },
        tracking_noise: scale(l.tracking_noise),
        heading_noise: scale(l.heading_noise),
        latency: Latency::fixed((l.latency.hi as f32 * s).round() as u32),
    }
}

/// The grid: each effect alone on the paper's ideal world, then all of env-3's together.
pub const EFFECTS: [Effect; 8] = [
    Effect {
        name: "D_r",
        axis: "rotational diffusion D_r (1/s)",
        levels: &[0.0, 0.05, 0.18, 0.5, 1.0, 2.0],
        world: |v| World {
            rotational_diffusion: Level::fixed(v),
            ..World::OFF
        },
    },
    Effect {
        name: "D_t",
        axis: "translational diffusion D_t (um^2/s)",
        levels: &[0.0, 0.25, 1.0, 2.0, 4.0, 8.0],
        world: |v| World {
            translational_diffusion: Level::fixed(v),
            ..World::OFF
        },
    },
    Effect {
        name: "delta",
        axis: "speed spread delta",
        levels: &[0.0, 0.1, 0.2, 0.4, 0.6, 0.9],
        world: |v| World {
            speed_spread: Level::fixed(v),
            ..World::OFF
        },
    },
    Effect {
        name: "u",
        axis: "drift speed |u| (um/s), random direction",
        levels: &[0.0, 1.0, 2.0, 4.0, 6.0, 8.0],
        world: |v| World {
            drift: Drift::Random {
                speed: Level::fixed(v),
            },
            ..World::OFF
        },
    },
    Effect {
        name: "sigma_obs",
        axis: "tracking noise sigma_obs (um)",
        levels: &[0.0, 0.5, 1.0, 3.0, 6.0, 10.0],
        world: |v| World {
            tracking_noise: Level::fixed(v),
            ..World::OFF
        },
    },
    Effect {
        name: "sigma_phi",
        axis: "heading noise sigma_phi (rad)",
        levels: &[0.0, 0.1, 0.3, 0.6, 1.0, 2.0],
        world: |v| World {
            heading_noise: Level::fixed(v),
            ..World::OFF
        },
    },
    Effect {
        name: "L",
        axis: "camera latency L (steps)",
        levels: &[0.0, 1.0, 2.0, 3.0, 5.0, 8.0],
        world: |v| World {
            latency: Latency::fixed(v as u32),
            ..World::OFF
        },
    },
    Effect {
        name: "all",
        axis: "all effects, times env-3's levels",
        levels: &[0.0, 0.25, 0.5, 1.0, 1.5, 2.0],
        world: scaled_lab,
    },
];

/// A policy to evaluate.
#[derive(Debug, Clone)]
pub enum Subject {
    /// A run directory's policy.
    Run(PathBuf),
    /// A policy compiled into `controller::policies`, by name.
    Compiled(String),
}

/// What `trainer robustness` does.
#[derive(Debug, Clone)]
pub struct RobustnessOptions {
    /// The policies, in the order their curves are drawn.
    pub subjects: Vec<Subject>,
    /// Output folder.
    pub out: PathBuf,
    /// Episodes per controller and level.
    pub episodes: u32,
    /// Evaluation seed (episode `k` is reset as `trainer eval` resets it).
    pub seed: u64,
    /// Threads.
    pub jobs: usize,
}

/// A controller ready to evaluate.
enum Actor {
    Owned(OwnedPolicy),
    Compiled(&'static ExportedPolicy),
    Baseline(Baseline),
}

struct Contender {
    label: String,
    actor: Actor,
    /// The environment (world aside) and the target half-width it is evaluated with.
    env: EnvConfig,
    half_width: Option<f32>,
}

/// One row of `robustness.csv`.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RobustnessRow {
    /// Policy label, or `baseline`.
    pub policy: String,
    /// Swarm size.
    pub swimmers: usize,
    /// Effect name ([`Effect::name`]).
    pub effect: String,
    /// Its level.
    #[serde(with = "csv_float")]
    pub level: f64,
    /// Episodes.
    pub episodes: u32,
    /// Share of episodes with every swimmer absorbed.
    #[serde(with = "csv_float")]
    pub all_in: f64,
    /// Mean swimmers absorbed.
    #[serde(with = "csv_float")]
    pub mean_absorbed: f64,
    /// Mean episode length (steps to finish).
    #[serde(with = "csv_float")]
    pub steps: f64,
}

fn contender(subject: &Subject) -> Result<Contender> {
    match subject {
        Subject::Run(dir) => {
            let ck = Checkpoint::load(dir)?;
            let owned = owned_policy(&ck.trainer)?;
            owned.as_ref().map_err(not_a_controller_policy)?;
            let (env, half_width) = eval_env(&ck.config)?;
            Ok(Contender {
                label: format!("{} {}", ck.config.name, env.encoding.name()),
                actor: Actor::Owned(owned),
                env,
                half_width,
            })
        }
        Subject::Compiled(name) => {
            let p = controller::policies::find(name).with_context(|| {
                let names: Vec<&str> = controller::policies::ALL
                    .iter()
                    .map(|p| p.meta.name)
                    .collect();
                format!(
                    "--policy {name}: no such compiled-in policy (there are: {})",
                    names.join(", ")
                )
            })?;
            let m = p.meta;
            let preset = Preset::from_name(m.preset)
                .with_context(|| format!("policy {name}: unknown preset {}", m.preset))?;
            let mut env = EnvConfig::preset(preset, m.swimmers);
            env.encoding = m.encoding;
            Ok(Contender {
                label: m.name.to_string(),
                actor: Actor::Compiled(p),
                env,
                half_width: m.reference.target_half_width,
            })
        }
    }
}

/// Runs the grid and writes every output into `opts.out`; returns the summary
/// (`robustness.md`'s text).
pub fn robustness(opts: &RobustnessOptions) -> Result<String> {
    if opts.subjects.is_empty() {
        bail!("name at least one policy with --run DIR or --policy NAME");
    }
    if opts.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    if opts.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let mut contenders = opts
        .subjects
        .iter()
        .map(contender)
        .collect::<Result<Vec<_>>>()?;
    // The baseline once per swarm size, in the environment of the first policy of that size.
    let sizes: BTreeSet<usize> = contenders.iter().map(|c| c.env.swimmers).collect();
    for &n in &sizes {
        let first = contenders
            .iter()
            .find(|c| c.env.swimmers == n)
            .map(|c| (c.env, c.half_width));
        if let Some((env, half_width)) = first {
            contenders.push(Contender {
                label: "baseline".into(),
                actor: Actor::Baseline(Baseline::from_params(&env.params)),
                env,
                half_width,
            });
        }
    }
    for c in &contenders {
        if !matches!(c.env.target, TargetRule::Random { .. }) {
            bail!(
                "{}: trained on a fixed target; the robustness grid uses the random target of env-2/env-3",
                c.label
            );
        }
    }
    let tasks: Vec<(usize, usize, usize)> = (0..contenders.len())
        .flat_map(|c| {
            EFFECTS
                .iter()
                .enumerate()
                .flat_map(move |(e, eff)| (0..eff.levels.len()).map(move |l| (c, e, l)))
        })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs)
        .build()
        .context("cannot start the evaluation threads")?;
    let rows: Vec<RobustnessRow> = pool.install(|| {
        tasks
            .par_iter()
            .map(|&(c, e, l)| -> Result<RobustnessRow> {
                let who = &contenders[c];
                let effect = &EFFECTS[e];
                let level = effect.levels[l];
                let mut env = who.env;
                env.world = (effect.world)(level);
                let owned_ref;
                let controller: &dyn Controller = match &who.actor {
                    Actor::Owned(p) => {
                        owned_ref = p.as_ref().map_err(not_a_controller_policy)?;
                        &owned_ref
                    }
                    Actor::Compiled(p) => *p,
                    Actor::Baseline(b) => b,
                };
                let f = evaluate(controller, env, who.half_width, opts.seed, opts.episodes)
                    .with_context(|| format!("{} at {} = {level}", who.label, effect.name))?;
                Ok(RobustnessRow {
                    policy: who.label.clone(),
                    swimmers: who.env.swimmers,
                    effect: effect.name.to_string(),
                    level: level as f64,
                    episodes: opts.episodes,
                    all_in: f.success_rate,
                    mean_absorbed: f.mean_absorbed,
                    steps: f.mean_steps,
                })
            })
            .collect::<Result<Vec<_>>>()
    })?;
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let csv = to_csv(&rows).context("cannot encode robustness.csv")?;
    write_atomic(&opts.out.join("robustness.csv"), csv.as_bytes())?;
    let several_sizes = sizes.len() > 1;
    let label = |r: &RobustnessRow| {
        if r.policy == "baseline" && several_sizes {
            format!("baseline n={}", r.swimmers)
        } else {
            r.policy.clone()
        }
    };
    let mut labels: Vec<String> = Vec::new();
    for r in &rows {
        let l = label(r);
        if !labels.contains(&l) {
            labels.push(l);
        }
    }
    let panels = |y: &str, pick: fn(&RobustnessRow) -> f64| -> Vec<Panel> {
        EFFECTS
            .iter()
            .map(|eff| Panel {
                title: eff.name.to_string(),
                x_label: eff.axis.to_string(),
                y_label: y.to_string(),
                series: labels
                    .iter()
                    .map(|l| Series {
                        label: l.clone(),
                        points: rows
                            .iter()
                            .filter(|r| r.effect == eff.name && &label(r) == l)
                            .map(|r| (r.level, pick(r)))
                            .collect(),
                    })
                    .collect(),
            })
            .collect()
    };
    plots::figure(
        &opts.out.join("robustness_all_in.png"),
        &format!(
            "share of {} episodes with every swimmer delivered, each effect alone and all together",
            opts.episodes
        ),
        &panels("all-in rate", |r| r.all_in),
        4,
    )?;
    plots::figure(
        &opts.out.join("robustness_steps.png"),
        &format!(
            "mean steps to finish over {} episodes (500 = truncated)",
            opts.episodes
        ),
        &panels("steps", |r| r.steps),
        4,
    )?;
    let md = summary(&rows, &labels, &label, opts);
    write_atomic(&opts.out.join("robustness.md"), md.as_bytes())?;
    Ok(md)
}

/// The levels where the baseline breaks (all-in below [`BREAKS_BELOW`]) and each
/// policy there.
fn summary(
    rows: &[RobustnessRow],
    labels: &[String],
    label: &dyn Fn(&RobustnessRow) -> String,
    opts: &RobustnessOptions,
) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Where the baseline breaks\n\nLevels at which the classical baseline delivers every swimmer in fewer than {:.0}% of \
         {} episodes (seed {}), and every controller's all-in rate (mean steps to finish) on the same episodes. \
         From `robustness.csv`.\n",
        100.0 * BREAKS_BELOW,
        opts.episodes,
        opts.seed
    );
    let _ = write!(md, "| effect | level |");
    for l in labels {
        let _ = write!(md, " {l} |");
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "|---|---|{}", "---|".repeat(labels.len()));
    let mut any = false;
    for eff in EFFECTS {
        for &level in eff.levels {
            let at: Vec<&RobustnessRow> = rows
                .iter()
                .filter(|r| r.effect == eff.name && r.level == level as f64)
                .collect();
            let breaks = at
                .iter()
                .any(|r| r.policy == "baseline" && r.all_in < BREAKS_BELOW);
            if !breaks {
                continue;
            }
            any = true;
            let _ = write!(md, "| {} | {level} |", eff.name);
            for l in labels {
                match at.iter().find(|r| &label(r) == l) {
                    Some(r) => {
                        let _ = write!(md, " {:.0}% ({:.0}) |", 100.0 * r.all_in, r.steps);
                    }
                    None => {
                        let _ = write!(md, " |");
                    }
                }
            }
            let _ = writeln!(md);
        }
    }
    if !any {
        let _ = writeln!(
            md,
            "\n(The baseline keeps {:.0}% at every level of the grid.)",
            100.0 * BREAKS_BELOW
        );
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_grid_world_is_valid_and_starts_ideal() {
        for eff in EFFECTS {
            assert_eq!(eff.levels[0], 0.0, "{}", eff.name);
            assert!((eff.world)(0.0).is_off(), "{}", eff.name);
            for &v in eff.levels {
                (eff.world)(v)
                    .validate_with(&sim::Params::default())
                    .unwrap_or_else(|e| panic!("{} = {v}: {e}", eff.name));
            }
        }
        assert_eq!(scaled_lab(1.0), World::LAB);
    }
}
