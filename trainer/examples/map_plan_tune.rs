//! The search planner among walls ([`trainer::plan::Planner::on_map`]) against the map
//! planner it rolls out under, on tuning episodes (evaluation seed 7 by default, not
//! the reported seed 1):
//! `cargo run --release -p trainer --example map_plan_tune -- PRESET N EPISODES [SEED]`,
//! `VARIANTS=a,b` to run only some. Prints mean steps, all-in share, the mean
//! per-episode difference to the map planner with its standard error, and the wall
//! time per control step of each variant (2 threads).

use std::time::Instant;

use controller::rollout;
use rayon::prelude::*;
use sim::SwarmEnv;
use trainer::commands::eval::episode_seed;
use trainer::env::options::{env_config, EnvOptions, PresetName};
use trainer::plan::{Planner, PlannerConfig};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let preset: PresetName =
        clap::ValueEnum::from_str(args.get(1).map_or("env-4-posts", |s| s), true)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    let n: usize = args.get(2).map_or(Ok(16), |s| s.parse())?;
    let episodes: u32 = args.get(3).map_or(Ok(10), |s| s.parse())?;
    let seed: u64 = args.get(4).map_or(Ok(7), |s| s.parse())?;
    let (env, _) = env_config(preset.preset(), n, &EnvOptions::default())?;
    let map = env
        .map
        .ok_or_else(|| anyhow::anyhow!("{} has no map", preset.preset().name()))?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build()?;
    let d = PlannerConfig {
        straight_in: 0,
        ..PlannerConfig::DEFAULT
    };
    let variants: Vec<(&str, PlannerConfig)> = vec![
        ("default", d),
        ("h60", PlannerConfig { horizon: 60, ..d }),
        ("h120", PlannerConfig { horizon: 120, ..d }),
        ("h250", PlannerConfig { horizon: 250, ..d }),
        ("hold3", PlannerConfig { hold: 3, ..d }),
        ("hold10", PlannerConfig { hold: 10, ..d }),
        (
            "fan6",
            PlannerConfig {
                fan: 6,
                fan_step: 0.15,
                ..d
            },
        ),
        (
            "h120_fan2",
            PlannerConfig {
                horizon: 120,
                fan: 2,
                fan_step: 0.3,
                ..d
            },
        ),
    ];
    let only: Option<String> = std::env::var("VARIANTS").ok();
    let reference = controller::Planner::new(&map, &env.params);
    let base: Vec<(u32, bool)> = pool.install(|| {
        (0..episodes)
            .into_par_iter()
            .map(|k| {
                let mut e = SwarmEnv::new(env).unwrap();
                let r = rollout(&reference, &mut e, episode_seed(seed, k), &mut []).unwrap();
                (r.steps, r.all_absorbed)
            })
            .collect()
    });
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let base_steps: Vec<f64> = base.iter().map(|b| b.0 as f64).collect();
    println!(
        "{} n={n} episodes={episodes} seed={seed}: map planner {:.1} steps, {:.0}% all-in",
        preset.preset().name(),
        mean(&base_steps),
        100.0 * base.iter().filter(|b| b.1).count() as f64 / base.len() as f64
    );
    for (name, cfg) in variants {
        if only
            .as_ref()
            .is_some_and(|o| !o.split(',').any(|v| v == name))
        {
            continue;
        }
        let planner = Planner::on_map(cfg, env.params, &map).map_err(|e| anyhow::anyhow!(e))?;
        let t0 = Instant::now();
        let out: Vec<(u32, bool, u64, u64)> = pool.install(|| {
            (0..episodes)
                .into_par_iter()
                .map(|k| {
                    let mut e = SwarmEnv::new(env).unwrap();
                    e.reset(Some(episode_seed(seed, k))).unwrap();
                    let p = planner.steer(&mut e).unwrap();
                    (p.steps, p.all_in, p.control_steps, p.sim_steps)
                })
                .collect()
        });
        let wall = t0.elapsed().as_secs_f64();
        let steps: Vec<f64> = out.iter().map(|o| o.0 as f64).collect();
        let diff: Vec<f64> = steps.iter().zip(&base_steps).map(|(a, b)| a - b).collect();
        let md = mean(&diff);
        let sd = (diff.iter().map(|x| (x - md).powi(2)).sum::<f64>()
            / (diff.len().max(2) - 1) as f64)
            .sqrt();
        let all_in = out.iter().filter(|o| o.1).count() as f64 / out.len() as f64;
        let control: u64 = out.iter().map(|o| o.2).sum();
        let sims: u64 = out.iter().map(|o| o.3).sum();
        println!(
            "{name:<10} steps {:6.1}  all-in {:4.0}%  vs map planner {:+6.1} (se {:.1})  sim steps/control {:5.0}  {:.1} ms/control",
            mean(&steps),
            100.0 * all_in,
            md,
            sd / (diff.len() as f64).sqrt(),
            sims as f64 / control as f64,
            2e3 * wall / control as f64
        );
    }
    Ok(())
}
