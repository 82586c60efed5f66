//! `trainer render`: one evaluation episode of a run's policy, drawn as the
//! paper's figure 9 (trajectories over the target, absorbed swimmers over time,
//! the field angle).

use std::path::Path;

use anyhow::{Context, Result};
use controller::Controller;
use sim::SwarmEnv;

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

/// Draws evaluation episode `episode` (seed scheme of [`eval::episode_seed`]) of
/// the run in `run` to `out` (PNG, or SVG for a `.svg` name). Returns a one-line
/// summary.
pub fn render(run: &Path, out: &Path, episode: u32, seed: Option<u64>) -> Result<String> {
    let ck = Checkpoint::load(run)?;
    let owned = owned_policy(&ck.trainer)?;
    let policy = owned.as_ref().map_err(eval::not_a_controller_policy)?;
    let s = eval::episode_seed(seed.unwrap_or(ck.config.seed()), episode);
    let traj = record(&policy, &ck, s).with_context(|| format!("episode with reset seed {s}"))?;
    let n = traj.positions[0].len();
    let absorbed = traj
        .absorbed
        .last()
        .map_or(0, |a| a.iter().filter(|&&b| b).count());
    let steps = traj.theta_m.len();
    let title = format!(
        "{}: {absorbed} of {n} swimmers absorbed in {steps} steps ({:.1} s), reset seed {s}",
        ck.config.name,
        steps as f32 * ck.config.train.env.params.dt
    );
    plots::episode(out, &title, &traj)?;
    Ok(format!("{title}\nwrote {}", out.display()))
}
