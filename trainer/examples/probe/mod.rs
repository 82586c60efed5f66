//! What the probe examples `distill_choice` and `value_lookahead` share: their
//! environment and their episodes on two threads.

use anyhow::{anyhow, Result};
use sim::EnvConfig;
use trainer::env::options::{env_config, EncodingName, EnvOptions, PresetName};
use trainer::plan::{Planner, PlannerConfig};

/// Training and evaluation episodes per round.
pub const EPISODES: u32 = 100;

/// env-2 with `swimmers` and `ego-sorted` observations, and the planning reference of
/// the speed table.
pub fn env_and_planner(swimmers: usize) -> Result<(EnvConfig, Planner)> {
    let preset: PresetName =
        clap::ValueEnum::from_str("env-2", true).map_err(|e| anyhow!("{e}"))?;
    let options = EnvOptions {
        encoding: Some(EncodingName::EgoSorted),
        ..EnvOptions::default()
    };
    let (env, _) = env_config(preset.preset(), swimmers, &options)?;
    let planner = Planner::new(PlannerConfig::DEFAULT, env.params).map_err(|e| anyhow!(e))?;
    Ok((env, planner))
}

/// `run(seed)` for every seed on two threads (each episode placed by its index), the
/// results in the seeds' order.
pub fn on_two_threads<T: Send>(
    seeds: &[u64],
    run: impl Fn(u64) -> Result<T> + Sync,
) -> Result<Vec<T>> {
    let threads = 2;
    let run = &run;
    let parts: Vec<Vec<(usize, Result<T>)>> = std::thread::scope(|sc| {
        let hs: Vec<_> = (0..threads)
            .map(|t| {
                sc.spawn(move || {
                    (t..seeds.len())
                        .step_by(threads)
                        .map(|i| (i, run(seeds[i])))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        hs.into_iter()
            .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    let mut all: Vec<(usize, Result<T>)> = parts.into_iter().flatten().collect();
    all.sort_by_key(|(i, _)| *i);
    all.into_iter().map(|(_, r)| r).collect()
}

/// Parses argument `i` (`default` when absent), naming it in the error.
pub fn arg<T: std::str::FromStr>(i: usize, name: &str, default: T) -> Result<T> {
    match std::env::args().nth(i) {
        None => Ok(default),
        Some(s) => s
            .parse()
            .map_err(|_| anyhow!("{name} must be a number, got {s}")),
    }
}
