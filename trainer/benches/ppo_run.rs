//! Environment steps per second of whole PPO runs (collection and updates together) on
//! `env-0` with 16 swimmers, one core.
//!
//! `cargo bench -p trainer --bench ppo_run` runs the default 1M-step run 3 times and
//! prints the median. `SWARMNAV_BENCH_STEPS` and `SWARMNAV_BENCH_RUNS` change the budget
//! and the number of runs, `SWARMNAV_BENCH_THREADS` the threads of the update (default 1;
//! `trainer bench` compares thread counts in one command; with more than one, the CPU
//! figure counts the calling thread only).

use std::time::Instant;

use sim::Preset;
use trainer::algo::config::{Algo, TrainConfig};
use trainer::algo::trainer::Trainer;

/// Nanoseconds this thread has run on a CPU (Linux), to separate the run's own cost from
/// time lost to other processes on a shared machine.
fn cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() {
    // `cargo bench` passes `--bench`; a filter argument that does not match skips the run.
    let filter = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    if let Some(f) = filter {
        if !"ppo_run".contains(f.as_str()) {
            return;
        }
    }
    let steps = env_or("SWARMNAV_BENCH_STEPS", 1_000_000);
    let runs = env_or("SWARMNAV_BENCH_RUNS", 3).max(1);
    let threads = env_or("SWARMNAV_BENCH_THREADS", 1).max(1) as usize;
    let mut rates = Vec::new();
    for run in 0..runs {
        let mut cfg = TrainConfig::preset(Preset::Env0, 16, Algo::Ppo);
        cfg.algo.ppo_mut().total_timesteps = steps;
        cfg.algo.ppo_mut().seed = 1 + run;
        let mut trainer = Trainer::new(cfg).expect("valid configuration");
        trainer.set_threads(threads);
        let t0 = Instant::now();
        let c0 = cpu_ns();
        let (mut rollout, mut update) = (0.0, 0.0);
        let mut last_returns = Vec::new();
        while !trainer.done() {
            let s = trainer.iterate().expect("training step");
            rollout += s.rollout_seconds;
            update += s.update_seconds;
            last_returns.extend(s.episodes.iter().map(|e| e.record.ret));
        }
        let secs = t0.elapsed().as_secs_f64();
        let cpu = c0
            .zip(cpu_ns())
            .map_or(secs, |(a, b)| (b - a) as f64 * 1e-9);
        let rate = trainer.global_step() as f64 / secs;
        let cpu_rate = trainer.global_step() as f64 / cpu;
        let tail = &last_returns[last_returns.len().saturating_sub(100)..];
        let mean_ret = tail.iter().sum::<f32>() / tail.len().max(1) as f32;
        println!(
            "run {run}: {} steps in {secs:.2} s wall = {rate:.0} steps/s ({cpu:.2} s on CPU = {cpu_rate:.0} steps/s; rollout {rollout:.2} s, update {update:.2} s); mean return of last {} episodes {mean_ret:.2}",
            trainer.global_step(),
            tail.len()
        );
        rates.push((rate, cpu_rate));
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    println!(
        "ppo_run env-0 N=16: median {:.0} env steps/s wall, {:.0} per CPU second, over {runs} runs",
        median(rates.iter().map(|r| r.0).collect()),
        median(rates.iter().map(|r| r.1).collect())
    );
}
