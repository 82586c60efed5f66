//! How fast the planning reference's search is when a distilled policy, not the
//! baseline, steers its copies after each candidate's hold (the rollout algorithm
//! applied to that policy), beside the plain planner, the baseline and the policy
//! alone, on tuning episodes (evaluation seed 7 by default, not the reported seed 1):
//!
//!     cargo run --release -p trainer --example rollout_teacher -- RUN_DIR EPISODES [SEED]
//!
//! RUN_DIR is an open-space run (a distilled one, for instance); its preset, swimmers
//! and target rule set the episodes. Prints mean steps, all-in share and wall time per
//! control step. Every episode is the same for every controller (`episode_seed`).

use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use controller::{rollout, Baseline, PolicyRef};
use rayon::prelude::*;
use sim::{EnvConfig, SwarmEnv};
use trainer::commands::eval::{episode_seed, eval_env};
use trainer::plan::{choose, Planner, PlannerConfig};
use trainer::rundir::checkpoint::Checkpoint;

/// What steers an episode.
#[derive(Clone, Copy)]
enum Steer {
    Baseline,
    Policy,
    /// The search rolled out under the baseline.
    Planner(PlannerConfig),
    /// The search rolled out under the policy.
    Under(PlannerConfig),
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let run = args
        .get(1)
        .context("usage: rollout_teacher RUN_DIR EPISODES [SEED]")?;
    let episodes: u32 = args.get(2).map_or(Ok(20), |s| s.parse())?;
    let seed: u64 = args.get(3).map_or(Ok(7), |s| s.parse())?;
    let ck = Checkpoint::load(std::path::Path::new(run))?;
    let (env, half_width) = eval_env(&ck.config)?;
    if env.map.is_some() {
        return Err(anyhow!(
            "{run} is a map's run: the search here is open space's"
        ));
    }
    let owned = trainer::algo::policy::owned_policy(&ck.trainer)?;
    let policy = owned.as_ref().map_err(|e| anyhow!("{e:?}"))?;
    let d = PlannerConfig::DEFAULT;
    let si0 = PlannerConfig {
        straight_in: 0,
        ..d
    };
    let variants = [
        ("baseline", Steer::Baseline),
        ("policy", Steer::Policy),
        ("planner", Steer::Planner(d)),
        ("planner, no straight-in", Steer::Planner(si0)),
        ("search under the policy", Steer::Under(d)),
        ("search under the policy, no straight-in", Steer::Under(si0)),
    ];
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build()?;
    println!(
        "{run}: {} swimmers, {episodes} episodes of evaluation seed {seed}",
        ck.config.swimmers
    );
    for (name, steer) in variants {
        let t = Instant::now();
        let outcomes: Vec<(u32, bool)> = pool.install(|| {
            (0..episodes)
                .into_par_iter()
                .map(|k| episode(env, half_width, &policy, steer, episode_seed(seed, k)))
                .collect::<Result<Vec<_>>>()
        })?;
        let steps: u64 = outcomes.iter().map(|o| o.0 as u64).sum();
        let all_in = outcomes.iter().filter(|o| o.1).count();
        println!(
            "  {name}: {:.1} steps, {:.0}% all in, {:.2} ms per control step (2 threads)",
            steps as f64 / episodes as f64,
            100.0 * all_in as f64 / episodes as f64,
            2.0 * 1e3 * t.elapsed().as_secs_f64() / steps.max(1) as f64
        );
    }
    Ok(())
}

/// One episode: its steps and whether every swimmer got in.
fn episode(
    env: EnvConfig,
    half_width: Option<f32>,
    policy: &PolicyRef<'_>,
    steer: Steer,
    seed: u64,
) -> Result<(u32, bool)> {
    let mut e = SwarmEnv::new(env)?;
    if let Some(w) = half_width {
        e.set_target_half_width(w)?;
    }
    let baseline = Baseline::from_params(&env.params);
    let planner = |c: PlannerConfig| Planner::new(c, env.params).map_err(|e| anyhow!(e));
    let r = match steer {
        Steer::Baseline => rollout(&baseline, &mut e, seed, &mut [])?,
        Steer::Policy => rollout(policy, &mut e, seed, &mut [])?,
        Steer::Planner(c) => {
            e.reset(Some(seed))?;
            let p = planner(c)?.steer(&mut e)?;
            return Ok((p.steps, p.all_in));
        }
        Steer::Under(c) => {
            // `Planner::steer` with the policy under the search.
            let p = planner(c)?;
            e.reset(Some(seed))?;
            loop {
                let a = choose(&p.candidates_under(e.state(), policy)?.0).angle;
                let r = e.step_state(a)?;
                if r.terminated || r.truncated {
                    let s = e.state();
                    return Ok((s.steps, s.absorbed_count() == s.len()));
                }
            }
        }
    };
    Ok((r.steps, r.all_absorbed))
}
