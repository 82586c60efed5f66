//! `trainer render`: one evaluation episode of a run's policy (or of a policy
//! compiled into the controller crate), drawn as the paper's figure 9
//! (trajectories over the target, absorbed swimmers over time, the field angle), or
//! animated as a GIF ([`super::animation`]).

use std::path::Path;

use anyhow::{Context, Result};
use controller::Controller;
use sim::obstacles::Obstacle;
use sim::{Map, SwarmEnv};

use super::animation::{self, AnimationOptions};
use super::eval;
use super::plots::{self, Trajectory};
use crate::algo::policy::owned_policy;
use crate::rundir::checkpoint::Checkpoint;

/// Runs the episode of reset seed `episode_seed` with `controller` in the
/// evaluation environment of `ck` (among the walls of `map` instead of the run's
/// own, when given) and records every state.
pub fn record(
    controller: &dyn Controller,
    ck: &Checkpoint,
    episode_seed: u64,
    map: Option<Map>,
) -> Result<Trajectory> {
    let (mut env_cfg, half_width) = eval::eval_env(&ck.config)?;
    if let Some(m) = map {
        eval::put_map(&mut env_cfg, m, &ck.config.name)?;
    }
    record_in(controller, env_cfg, half_width, episode_seed)
}

/// Sides of the polygon a circular post is drawn as.
const POST_SIDES: usize = 32;

/// The walls of `map` as drawn ([`Trajectory::walls`]): the four sides of its
/// bounds, every segment, and every post as a polygon of [`POST_SIDES`] sides.
pub fn walls_of(map: &Map) -> Vec<((f32, f32), (f32, f32))> {
    let [x0, y0, x1, y1] = map.bounds;
    let mut walls = vec![
        ((x0, y0), (x1, y0)),
        ((x1, y0), (x1, y1)),
        ((x1, y1), (x0, y1)),
        ((x0, y1), (x0, y0)),
    ];
    for o in map.obstacles.as_slice() {
        match *o {
            Obstacle::Segment(s) => walls.push(((s.x0, s.y0), (s.x1, s.y1))),
            Obstacle::Circle(c) => {
                let at = |k: usize| {
                    let a = k as f32 / POST_SIDES as f32 * std::f32::consts::TAU;
                    (c.x + c.r * a.cos(), c.y + c.r * a.sin())
                };
                walls.extend((0..POST_SIDES).map(|k| (at(k), at(k + 1))));
            }
        }
    }
    walls
}

/// Runs the episode of reset seed `episode_seed` with `controller` in `env_cfg`
/// (target half-width `half_width` if set) and records every state, and the map's
/// walls when it has one.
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
        walls: env_cfg.map.as_ref().map(walls_of).unwrap_or_default(),
        ..Trajectory::default()
    };
    let (p, a) = frame(&env);
    traj.positions.push(p);
    traj.absorbed.push(a);
    loop {
        // As `controller::rollout` (the evaluation): an `ego-rays` or `ego-path`
        // policy and the planner see the map's walls.
        let map = env.config().map.as_ref();
        let action = controller.act_view_nav(&env.camera_view(), map, env.navigator());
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
/// `format` (default: from the file name), in the map file `map` instead of the
/// run's map when given. Returns a one-line summary.
pub fn render(
    source: &Source,
    out: &Path,
    episode: u32,
    seed: Option<u64>,
    format: Option<Format>,
    map: Option<&Path>,
) -> Result<String> {
    let map = map
        .map(|m| crate::env::options::map_file(&m.display().to_string()))
        .transpose()
        .map_err(anyhow::Error::msg)?;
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
            let traj = record(&policy, &ck, s, map)
                .with_context(|| format!("episode with reset seed {s}"))?;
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
            if let Some(m) = map {
                eval::put_map(&mut env, m, &format!("policy {name}"))?;
            }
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

#[cfg(test)]
mod tests {
    use super::*;
    use controller::{rollout, Planner};
    use sim::{EnvConfig, Preset};

    #[test]
    fn a_rendered_episode_is_the_evaluated_one_with_its_walls() {
        // The planner sees the map (as an ego-rays policy does): the recorded episode
        // must be the one `controller::rollout` (the evaluation) runs, which on the
        // fork differs from the plain rule's.
        let env = EnvConfig::preset(Preset::Env4Fork, 9);
        let map = env.map.unwrap();
        let planner = Planner::new(&map, &env.params);
        let seed = eval::episode_seed(1, 0);
        let traj = record_in(&planner, env, None, seed).unwrap();
        let r = rollout(&planner, &mut SwarmEnv::new(env).unwrap(), seed, &mut []).unwrap();
        assert_eq!(traj.theta_m.len(), r.steps as usize);
        let last = traj.absorbed.last().unwrap();
        assert_eq!(last.iter().filter(|&&a| a).count(), r.absorbed as usize);
        // Walls: the 4 sides of the bounds and the fork's 8 segments, as given.
        assert_eq!(traj.walls.len(), 4 + 8);
        assert_eq!(traj.walls[4], ((-30.0, 20.0), (60.0, 20.0)));
        // Posts are polygons whose corners lie on the circle.
        let posts = walls_of(&Map::POSTS);
        assert_eq!(posts.len(), 4 + 20 * POST_SIDES);
        let Obstacle::Circle(c) = Map::POSTS.obstacles.as_slice()[0] else {
            panic!("POSTS holds circles")
        };
        for &((x, y), _) in &posts[4..4 + POST_SIDES] {
            assert!(((x - c.x).hypot(y - c.y) - c.r).abs() < 1e-4);
        }
        // Open space: no walls.
        let open = EnvConfig::preset(Preset::Env2, 4);
        let b = controller::Baseline::from_params(&open.params);
        assert!(record_in(&b, open, None, seed).unwrap().walls.is_empty());
    }
}
