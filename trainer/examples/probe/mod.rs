//! What the probe examples `distill_choice` and `value_lookahead` share: their
//! environment, their episodes on two threads and their DAgger rounds.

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

/// One episode of a probe: its samples, its steps and whether every swimmer got in.
pub type Episode<S> = (Vec<S>, u32, bool);

/// The rounds of a probe, as `trainer distill` runs them: in round 0 the planner
/// steers the 100 training episodes (`steer` None), in the later rounds the model;
/// `episode(steer, seed, label)` plays one, labelling its states when `label`. The
/// observation statistics are those of round 0's samples (`obs_of` each sample's
/// observation, `set_statistics` gives them to the model); after every round
/// `fit(model, samples so far)` fits the model on all samples and returns its figures
/// as text, and the model steers the speed table's 100 evaluation episodes. Prints a
/// line per round.
#[allow(clippy::too_many_arguments)]
pub fn dagger<M: Sync, S: Send>(
    seed: u64,
    rounds: u32,
    obs_len: usize,
    model: &mut M,
    episode: impl Fn(Option<&M>, u64, bool) -> Result<Episode<S>> + Sync,
    obs_of: impl Fn(&S) -> &[f32],
    set_statistics: impl Fn(&mut M, trainer::env::normalize::RunningMeanStd),
    mut fit: impl FnMut(&mut M, &[S]) -> String,
) -> Result<()> {
    use trainer::commands::distill::distill_seed;
    use trainer::commands::eval::episode_seed;
    let eval_seeds: Vec<u64> = (0..EPISODES).map(|k| episode_seed(1, k)).collect();
    let mean_steps =
        |eps: &[Episode<S>]| eps.iter().map(|e| e.1 as f64).sum::<f64>() / eps.len() as f64;
    let mut data: Vec<S> = Vec::new();
    for round in 0..=rounds {
        let t = std::time::Instant::now();
        let seeds: Vec<u64> = (0..EPISODES)
            .map(|k| distill_seed(seed, round, k))
            .collect();
        let eps = {
            let steer = (round > 0).then_some(&*model);
            on_two_threads(&seeds, |sd| episode(steer, sd, true))?
        };
        let steps = mean_steps(&eps);
        for (s, _, _) in eps {
            data.extend(s);
        }
        if round == 0 {
            let mut ds = trainer::algo::distill::Dataset::new(obs_len);
            for s in &data {
                ds.push(obs_of(s), 0.0);
            }
            set_statistics(model, trainer::algo::distill::dataset_statistics(&ds));
        }
        let figures = fit(model, &data);
        let ev = {
            let m = &*model;
            on_two_threads(&eval_seeds, |sd| episode(Some(m), sd, false))?
        };
        let all_in = ev.iter().filter(|e| e.2).count();
        println!(
            "round {round}: training episodes {steps:.1} steps ({}), {} samples, {figures}; evaluation {:.1} steps, {all_in}% all-in ({:.0} s)",
            if round == 0 { "planner" } else { "learned" },
            data.len(),
            mean_steps(&ev),
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
