//! `trainer render`: one evaluation episode of a run's policy (or of a policy
//! compiled into the controller crate), drawn as the paper's figure 9
//! (trajectories over the target, absorbed swimmers over time, the field angle), or
//! animated as a GIF ([`super::animation`]).

use std::path::Path;

use anyhow::{Context, Result};
use controller::Controller;
use sim::SwarmEnv;

use super::animation::{self, AnimationOptions};
use super::eval;
use super::plots::{self, Trajectory};
use crate::algo::policy::owned_policy;
use crate::rundir::checkpoint::Checkpoint;

/// Runs the episode of reset seed `episode_seed` with `controller` in the
/// evaluation environment of `ck` and records every state.
pub fn record(
    controller: &dyn Controller,
    ck: &Checkpoint,
    episode_seed: u64,
) -> Result<Trajectory> {
    let (env_cfg, half_width) = eval::eval_env(&ck.config)?;
    record_in(controller, env_cfg, half_width, episode_seed)
}

/// Runs the episode of reset seed `episode_seed` with `controller` in `env_cfg`
/// (target half-width `half_width` if set) and records every state.
pub fn record_in(
    controller: &dyn Controller,
    env_cfg: sim::EnvConfig,
    half_width: Option<f32>,
    episode_seed: u64,
) -> Result<Trajectory> {
    let mut env = SwarmEnv::new(env_cfg).context("cannot build the environment")?;
    if let Some(w) = half_width {
        env.set_target_half_width(w)?;
    }
    env.reset(Some(episode_seed))?;
    let frame = |env: &SwarmEnv| {
        let s = env.state();
        (
            s.x()
                .iter()
                .zip(s.y())
                .map(|(&x, &y)| (x, y))
                .collect::<Vec<_>>(),
            s.absorbed().to_vec(),
        )
    };
    let t = env.state().target;
    let mut traj = Trajectory {
        target: (t.x, t.y, t.r),
        ..Trajectory::default()
    };
    let (p, a) = frame(&env);
    traj.positions.push(p);
    traj.absorbed.push(a);
    loop {
        let action = controller.act_view(&env.camera_view());
        let r = env.step(action.theta_m)?;
        traj.theta_m.push(action.theta_m);
        let (p, a) = frame(&env);
        traj.positions.push(p);
        traj.absorbed.push(a);
        if r.terminated || r.truncated {
            return Ok(traj);
        }
    }
}

/// Whose episode to draw.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// The policy in a run directory's checkpoint.
    Run(std::path::PathBuf),
    /// A policy compiled into the controller crate (`controller::policies`), by name;
    /// its environment is its preset's with its encoding, the target half-width of its
    /// reference rollout, and the default physics.
    Policy(String),
}

/// The picture's kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// The figure-9 picture, PNG.
    Png,
    /// The figure-9 picture, SVG.
    Svg,
    /// An animation of the episode.
    Gif,
}

impl Format {
    /// The format a file name asks for (PNG unless it ends in .svg or .gif).
    pub fn of(path: &Path) -> Format {
        match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("svg") => Format::Svg,
            Some(e) if e.eq_ignore_ascii_case("gif") => Format::Gif,
            _ => Format::Png,
        }
    }
}

/// Draws evaluation episode `episode` (seed scheme of [`eval::episode_seed`], with
/// the run's or the policy's training seed unless `seed` is given) to `out`, as
/// `format` (default: from the file name). Returns a one-line summary.
pub fn render(
    source: &Source,
    out: &Path,
    episode: u32,
    seed: Option<u64>,
    format: Option<Format>,
) -> Result<String> {
    let format = format.unwrap_or_else(|| Format::of(out));
    if format != Format::of(out) {
        anyhow::bail!(
            "--format {format:?} does not match the file name {} (use a .{} name)",
            out.display(),
            format!("{format:?}").to_lowercase()
        );
    }
    let (name, traj, dt, s) = match source {
        Source::Run(run) => {
            let ck = Checkpoint::load(run)?;
            let owned = owned_policy(&ck.trainer)?;
            let policy = owned.as_ref().map_err(eval::not_a_controller_policy)?;
            let s = eval::episode_seed(seed.unwrap_or(ck.config.seed()), episode);
            let traj =
                record(&policy, &ck, s).with_context(|| format!("episode with reset seed {s}"))?;
            (
                ck.config.name.clone(),
                traj,
                ck.config.train.env.params.dt,
                s,
            )
        }
        Source::Policy(name) => {
            let p = controller::policies::find(name).ok_or_else(|| {
                let names: Vec<&str> = controller::policies::ALL
                    .iter()
                    .map(|p| p.meta.name)
                    .collect();
                anyhow::anyhow!(
                    "no compiled-in policy {name:?}; there are {}",
                    names.join(", ")
                )
            })?;
            let preset = sim::Preset::from_name(p.meta.preset).ok_or_else(|| {
                anyhow::anyhow!("policy {name} names an unknown preset {:?}", p.meta.preset)
            })?;
            let mut env = sim::EnvConfig::preset(preset, p.meta.swimmers);
            env.encoding = p.meta.encoding;
            let s = eval::episode_seed(seed.unwrap_or(p.meta.seed), episode);
            let traj = record_in(&p.policy, env, p.meta.reference.target_half_width, s)
                .with_context(|| format!("episode with reset seed {s}"))?;
            (name.clone(), traj, env.params.dt, s)
        }
    };
    let n = traj.positions[0].len();
    let absorbed = traj
        .absorbed
        .last()
        .map_or(0, |a| a.iter().filter(|&&b| b).count());
    let steps = traj.theta_m.len();
    let title = format!(
        "{name}: {absorbed} of {n} swimmers absorbed in {steps} steps ({:.1} s), reset seed {s}",
        steps as f32 * dt
    );
    match format {
        Format::Gif => animation::write(
            out,
            &traj,
            &format!("{name}, reset seed {s}"),
            AnimationOptions::default(),
        )?,
        Format::Png | Format::Svg => plots::episode(out, &title, &traj)?,
    }
    Ok(format!("{title}\nwrote {}", out.display()))
}
