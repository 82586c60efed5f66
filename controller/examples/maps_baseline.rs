//! The plain [`Baseline`] beside the planning baseline ([`Planner`]) on every
//! `env-4-*` map with 16 swimmers: all-in rate (every swimmer absorbed), mean
//! absorbed, mean steps (over all episodes, truncations counting the limit)
//! and the planner's time per call, over `EPISODES` episodes per map (seeds
//! 10 000 and up).
//!
//! `cargo run --release -p controller --example maps_baseline [EPISODES] [SWIMMERS]`
//! (`MAX_STEPS=n` overrides every map's episode limit). The results for 100
//! episodes and 16 swimmers are in the docs of `controller::planner`.

use std::time::Instant;

use controller::sim::{EnvConfig, Preset, SwarmEnv};
use controller::{rollout, Baseline, Controller, Planner};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let episodes: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(100);
    let n: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(16);
    println!("| map | limit | controller | all in | mean absorbed | mean steps | us per step |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for preset in [
        Preset::Env4Bend,
        Preset::Env4Fork,
        Preset::Env4Posts,
        Preset::Env4Maze,
    ] {
        let mut config = EnvConfig::preset(preset, n);
        if let Ok(v) = std::env::var("MAX_STEPS") {
            config.params.max_steps = v.parse()?;
        }
        let Some(map) = config.map else { continue };
        let baseline = Baseline::from_params(&config.params);
        let planner = Planner::new(&map, &config.params);
        let controllers: [(&str, &dyn Controller); 2] =
            [("baseline", &baseline), ("planner", &planner)];
        for (name, c) in controllers {
            let mut env = SwarmEnv::new(config)?;
            let (mut ok, mut absorbed, mut steps) = (0u64, 0u64, 0u64);
            let start = Instant::now();
            for seed in 0..episodes {
                let r = rollout(c, &mut env, 10_000 + seed, &mut [])?;
                absorbed += u64::from(r.absorbed);
                steps += u64::from(r.steps);
                ok += u64::from(r.all_absorbed);
            }
            let us = start.elapsed().as_secs_f64() * 1e6 / steps.max(1) as f64;
            println!(
                "| {} | {} | {name} | {ok}/{episodes} | {:.2} | {:.1} | {us:.1} |",
                preset.name(),
                config.params.max_steps,
                absorbed as f64 / episodes as f64,
                steps as f64 / episodes as f64,
            );
        }
    }
    Ok(())
}
