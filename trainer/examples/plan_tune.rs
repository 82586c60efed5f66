//! Compares planner settings on tuning episodes (evaluation seed 7 by default, not the
//! reported seed 1): `cargo run --release -p trainer --example plan_tune -- PRESET N EPISODES [SEED]`.
//! Prints mean steps, all-in share and the wall time per control step of each variant.

use std::time::Instant;

use controller::{rollout, Baseline};
use rayon::prelude::*;
use sim::{SwarmEnv, TargetRule};
use trainer::commands::eval::episode_seed;
use trainer::env::options::{env_config, EnvOptions, PresetName};
use trainer::plan::{lower_bound, Planner, PlannerConfig};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let preset: PresetName = clap::ValueEnum::from_str(args.get(1).map_or("env-2", |s| s), true)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let n: usize = args.get(2).map_or(Ok(16), |s| s.parse())?;
    let episodes: u32 = args.get(3).map_or(Ok(20), |s| s.parse())?;
    let seed: u64 = args.get(4).map_or(Ok(7), |s| s.parse())?;
    let (env, cur) = env_config(preset.preset(), n, &EnvOptions::default())?;
    let hw = cur.map(|c| c.d_f);
    let make = || -> anyhow::Result<SwarmEnv> {
        let mut e = SwarmEnv::new(env)?;
        if let (Some(w), TargetRule::Random { .. }) = (hw, env.target) {
            e.set_target_half_width(w)?;
        }
        Ok(e)
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build()?;
    let d = PlannerConfig::DEFAULT;
    let variants: Vec<(&str, PlannerConfig)> = vec![
        ("default", d),
        ("h0", PlannerConfig { horizon: 0, ..d }),
        ("h20", PlannerConfig { horizon: 20, ..d }),
        ("h120", PlannerConfig { horizon: 120, ..d }),
        ("h500", PlannerConfig { horizon: 500, ..d }),
        ("hold3", PlannerConfig { hold: 3, ..d }),
        ("nofan", PlannerConfig { fan: 0, ..d }),
        (
            "nostraight",
            PlannerConfig {
                straight_in: 0,
                ..d
            },
        ),
        (
            "sum0",
            PlannerConfig {
                sum_weight: 0.0,
                ..d
            },
        ),
        (
            "sum1",
            PlannerConfig {
                sum_weight: 1.0,
                ..d
            },
        ),
        (
            "far500",
            PlannerConfig {
                horizon: 500,
                farthest_base: true,
                ..d
            },
        ),
        (
            "fan8",
            PlannerConfig {
                horizon: 500,
                fan: 8,
                fan_step: 0.1,
                ..d
            },
        ),
        (
            "hold3_500",
            PlannerConfig {
                horizon: 500,
                hold: 3,
                ..d
            },
        ),
        (
            "hold5_500",
            PlannerConfig {
                horizon: 500,
                hold: 5,
                ..d
            },
        ),
        (
            "hold8_500",
            PlannerConfig {
                horizon: 500,
                hold: 8,
                ..d
            },
        ),
        (
            "hold12_500",
            PlannerConfig {
                horizon: 500,
                hold: 12,
                ..d
            },
        ),
        (
            "hold5_fan6",
            PlannerConfig {
                horizon: 500,
                hold: 5,
                fan: 6,
                fan_step: 0.15,
                ..d
            },
        ),
        (
            "hold5_fan2",
            PlannerConfig {
                horizon: 500,
                hold: 5,
                fan: 2,
                fan_step: 0.3,
                ..d
            },
        ),
        (
            "hold5_s12",
            PlannerConfig {
                horizon: 500,
                hold: 5,
                straight_in: 12,
                ..d
            },
        ),
        (
            "hold5_s0",
            PlannerConfig {
                horizon: 500,
                hold: 5,
                straight_in: 0,
                ..d
            },
        ),
    ];
    let only: Option<String> = std::env::var("VARIANTS").ok();
    let (lb, base): (Vec<u32>, Vec<u32>) = pool.install(|| {
        (0..episodes)
            .into_par_iter()
            .map(|k| {
                let mut e = make().unwrap();
                e.reset(Some(episode_seed(seed, k))).unwrap();
                let lb = lower_bound(e.state(), &env.params);
                let r = rollout(
                    &Baseline::from_params(&env.params),
                    &mut e,
                    episode_seed(seed, k),
                    &mut [],
                )
                .unwrap();
                (lb, r.steps)
            })
            .unzip()
    });
    let mean = |v: &[u32]| v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
    println!(
        "{preset} n={n} episodes={episodes} seed={seed}: lower bound {:.1}, baseline {:.1}",
        mean(&lb),
        mean(&base)
    );
    for (name, cfg) in variants {
        if only
            .as_ref()
            .is_some_and(|o| !o.split(',').any(|v| v == name))
        {
            continue;
        }
        let planner = Planner::new(cfg, env.params).map_err(|e| anyhow::anyhow!(e))?;
        let t0 = Instant::now();
        let out: Vec<(u32, bool, u64, u64)> = pool.install(|| {
            (0..episodes)
                .into_par_iter()
                .map(|k| {
                    let mut e = make().unwrap();
                    e.reset(Some(episode_seed(seed, k))).unwrap();
                    let p = planner.steer(&mut e).unwrap();
                    (p.steps, p.all_in, p.control_steps, p.sim_steps)
                })
                .collect()
        });
        let wall = t0.elapsed().as_secs_f64();
        let steps: Vec<u32> = out.iter().map(|o| o.0).collect();
        let all_in = out.iter().filter(|o| o.1).count() as f64 / out.len() as f64;
        let control: u64 = out.iter().map(|o| o.2).sum();
        let sims: u64 = out.iter().map(|o| o.3).sum();
        println!(
            "{name:<12} steps {:6.1}  all-in {:4.0}%  sim steps/control {:6.0}  {:.2} ms/control (2 threads wall)",
            mean(&steps),
            100.0 * all_in,
            sims as f64 / control as f64,
            2e3 * wall / control as f64
        );
    }
    Ok(())
}
