//! Where the distilled planner loses time (README "What limits the distilled policy"),
//! on env-2 with 16 swimmers and evaluation seed 7 (not the reported seed 1):
//!
//!     cargo run --release -p trainer --example distill_diagnostics -- RUN_DIR
//!
//! 1. Ties: along the planner's own episodes (6), the share of states whose best cost
//!    is shared by 1, 2, ... candidates, exactly and within 1 and 3 steps.
//! 2. Noise: the planner's mean steps (20 episodes) with uniform noise of standard
//!    deviation 0, 0.1, 0.25 and 0.4 rad added to its action.
//! 3. The policy of RUN_DIR along its own episodes (10): the angle between its action
//!    and the planner's, split by the kind of candidate the planner picked.

use anyhow::{anyhow, Context, Result};
use rand::{Rng, SeedableRng};
use sim::{EnvConfig, SwarmEnv};
use trainer::commands::eval::episode_seed;
use trainer::env::options::{env_config, EnvOptions, PresetName};
use trainer::plan::{choose, Planner, PlannerConfig};
use trainer::rundir::checkpoint::Checkpoint;

const SEED: u64 = 7;

fn main() -> Result<()> {
    let run = std::env::args()
        .nth(1)
        .context("usage: distill_diagnostics RUN_DIR (an env-2, 16-swimmer run)")?;
    let preset: PresetName =
        clap::ValueEnum::from_str("env-2", true).map_err(|e| anyhow!("{e}"))?;
    let (env, _) = env_config(preset.preset(), 16, &EnvOptions::default())?;
    let planner = Planner::new(PlannerConfig::DEFAULT, env.params).map_err(|e| anyhow!(e))?;
    ties(env, &planner)?;
    noise(env, &planner)?;
    student(env, &planner, &run)
}

fn ties(env: EnvConfig, planner: &Planner) -> Result<()> {
    let tolerances = [0.0, 1.0, 3.0];
    let mut counts = [[0u64; 5]; 3];
    let mut states = 0u64;
    for k in 0..6 {
        let mut e = SwarmEnv::new(env)?;
        e.reset(Some(episode_seed(SEED, k)))?;
        loop {
            let (c, _) = planner.candidates(e.state())?;
            let best = choose(&c);
            for (t, tol) in tolerances.iter().enumerate() {
                let tied = c.iter().filter(|x| x.cost <= best.cost + tol).count();
                counts[t][tied.clamp(1, 5) - 1] += 1;
            }
            states += 1;
            let r = e.step_state(best.angle)?;
            if r.terminated || r.truncated {
                break;
            }
        }
    }
    println!("ties over {states} states of the planner's episodes (share with 1, 2, 3, 4, 5+ candidates at the best cost):");
    for (t, tol) in tolerances.iter().enumerate() {
        let share: Vec<String> = counts[t]
            .iter()
            .map(|&c| format!("{:.0}%", 100.0 * c as f64 / states as f64))
            .collect();
        println!("  within {tol} steps: {}", share.join(", "));
    }
    Ok(())
}

fn noise(env: EnvConfig, planner: &Planner) -> Result<()> {
    println!("the planner with uniform noise on its action (20 episodes):");
    for sigma in [0.0f32, 0.1, 0.25, 0.4] {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let mut total = 0u64;
        for k in 0..20 {
            let mut e = SwarmEnv::new(env)?;
            e.reset(Some(episode_seed(SEED, k)))?;
            loop {
                let (a, _) = planner.plan(e.state())?;
                // Uniform on [-sqrt(3), sqrt(3)] sigma: standard deviation sigma.
                let u: f32 = rng.random::<f32>() * 2.0 - 1.0;
                let r = e.step_state(a + sigma * 3f32.sqrt() * u)?;
                if r.terminated || r.truncated {
                    break;
                }
            }
            total += e.state().steps as u64;
        }
        println!("  sd {sigma} rad: {:.1} steps", total as f64 / 20.0);
    }
    Ok(())
}

fn student(env: EnvConfig, planner: &Planner, run: &str) -> Result<()> {
    let ck = Checkpoint::load(std::path::Path::new(run))?;
    if ck.config.train.env.params != env.params || ck.config.swimmers != 16 {
        return Err(anyhow!("{run} is not an env-2 run with 16 swimmers"));
    }
    let owned = trainer::algo::policy::owned_policy(&ck.trainer)?;
    let policy = owned.as_ref().map_err(|e| anyhow!("{e:?}"))?;
    let env = ck.config.train.env;
    let names = ["the baseline's angle", "a fan offset", "straight in"];
    let (mut err, mut n) = ([0f64; 3], [0u64; 3]);
    let mut steps = 0u64;
    for k in 0..10 {
        let mut e = SwarmEnv::new(env)?;
        e.reset(Some(episode_seed(SEED, k)))?;
        loop {
            let (c, _) = planner.candidates(e.state())?;
            let best = choose(&c);
            // The search's order: the baseline's angle (held 1 and `hold` steps), the
            // fan, then the straight-in angles.
            let fan = 2 * PlannerConfig::DEFAULT.fan as usize;
            let first = c.iter().position(|x| x == &best).unwrap_or(0);
            let kind = if first < 2 {
                0
            } else if first < 2 + fan {
                1
            } else {
                2
            };
            let a = policy.act_view(&e.camera_view()).theta_m;
            err[kind] += sim::angle::wrap(a - best.angle).abs() as f64;
            n[kind] += 1;
            let r = e.step_state(a)?;
            if r.terminated || r.truncated {
                break;
            }
        }
        steps += e.state().steps as u64;
    }
    println!("{run} along its own episodes (10, {:.1} steps on average): its angle against the planner's where the planner picks", steps as f64 / 10.0);
    for (i, name) in names.iter().enumerate() {
        println!(
            "  {name}: {} states, {:.2} rad",
            n[i],
            err[i] / n[i].max(1) as f64
        );
    }
    Ok(())
}
