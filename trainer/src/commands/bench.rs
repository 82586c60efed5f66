//! `trainer bench`: how fast one training run goes and how close it comes to the machine,
//! in one command: the FLOP count of an environment step from the network sizes, the
//! core's measured FMA peak, the cost of one barrier of the update's thread pool (and of
//! rayon's equivalents), and the steps per second of whole PPO runs (env-0, 16 swimmers)
//! on 1 and 2 threads, with the fraction of the peak they reach.
//!
//! Why per CPU second as well as per wall second: the machine may be shared, and time
//! lost to other processes is not the run's cost. One thread's CPU time is its own; the
//! fraction of the peak is computed from it.

use std::fmt::Write as _;
use std::time::Instant;

use anyhow::{bail, Result};
use sim::Preset;

use crate::algo::config::{Algo, TrainConfig};
use crate::algo::kernels;
use crate::algo::pool::Pool;
use crate::algo::trainer::Trainer;

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Environment steps of each timed run.
    pub steps: u64,
    /// Timed runs per thread count (the median is reported).
    pub repeats: usize,
    /// Thread counts to time.
    pub threads: Vec<usize>,
}

/// cleanRL's speed as the README gives it.
pub const CLEANRL: &str = "under 1,000 steps/s (README)";

/// Nanoseconds the calling thread has run on a CPU (Linux), if known.
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// Seconds every thread of this process has run on a CPU (Linux, 10 ms resolution).
fn process_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses): utime is the 12th, stime the 13th.
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// The FMA peak of one core: the best of several runs, in GFLOP/s per wall and per CPU
/// second of the measuring thread.
pub fn fma_peak_gflops() -> Option<(f64, f64)> {
    let iterations = 20_000_000;
    let mut best = (0.0f64, 0.0f64);
    for _ in 0..7 {
        let (t0, c0) = (Instant::now(), thread_cpu_ns());
        let (flops, v) = kernels::fma_peak(iterations);
        let wall = t0.elapsed().as_secs_f64();
        let cpu = c0
            .zip(thread_cpu_ns())
            .map_or(wall, |(a, b)| (b - a) as f64 * 1e-9);
        std::hint::black_box(v);
        if flops == 0 {
            return None;
        }
        best.0 = best.0.max(flops as f64 / wall * 1e-9);
        best.1 = best.1.max(flops as f64 / cpu.max(1e-9) * 1e-9);
    }
    Some(best)
}

/// Median nanoseconds of one empty phase (start every thread, wait for all) of a pool of
/// `threads`: this crate's [`Pool`], rayon's `broadcast` and rayon's `scope` with one
/// spawned task per extra thread.
pub fn barrier_ns(threads: usize) -> Result<[f64; 3]> {
    const BATCH: u32 = 2000;
    const BATCHES: usize = 15;
    let time = |f: &mut dyn FnMut()| {
        let mut per = Vec::new();
        for _ in 0..BATCHES {
            let t0 = Instant::now();
            for _ in 0..BATCH {
                f();
            }
            per.push(t0.elapsed().as_secs_f64() * 1e9 / BATCH as f64);
        }
        median(per)
    };
    let mut pool = Pool::new(threads);
    let ours = time(&mut || {
        pool.run(|t| {
            std::hint::black_box(t);
        })
    });
    drop(pool);
    let rayon_pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let broadcast = time(&mut || {
        rayon_pool.broadcast(|c| {
            std::hint::black_box(c.index());
        });
    });
    let scope = time(&mut || {
        rayon_pool.scope(|s| {
            for t in 1..threads {
                s.spawn(move |_| {
                    std::hint::black_box(t);
                });
            }
        })
    });
    Ok([ours, broadcast, scope])
}

/// One timed run: steps per wall second, steps per CPU second of the process, and the
/// share of the wall time spent collecting rollouts (serial with one environment).
fn timed_run(steps: u64, seed: u64, threads: usize) -> Result<(f64, f64, f64)> {
    let mut cfg = TrainConfig::preset(Preset::Env0, 16, Algo::Ppo);
    cfg.algo.ppo_mut().total_timesteps = steps;
    cfg.algo.ppo_mut().seed = seed;
    let mut trainer = Trainer::new(cfg)?;
    trainer.set_threads(threads);
    let (t0, c0) = (Instant::now(), process_cpu_seconds());
    let mut rollout = 0.0;
    while !trainer.done() {
        rollout += trainer.iterate()?.rollout_seconds;
    }
    let wall = t0.elapsed().as_secs_f64();
    let cpu = c0.zip(process_cpu_seconds()).map_or(wall, |(a, b)| b - a);
    let n = trainer.global_step() as f64;
    Ok((n / wall, n / cpu.max(1e-9), rollout / wall.max(1e-9)))
}

/// Runs every measurement and returns the report (also the figures to compare).
pub fn bench(opts: &BenchOptions) -> Result<String> {
    if opts.steps < 2048 || opts.repeats == 0 || opts.threads.is_empty() {
        bail!("--steps must be at least 2048 (one iteration), --repeats and --threads at least 1");
    }
    let mut out = String::new();
    let probe = Trainer::new(TrainConfig::preset(Preset::Env0, 16, Algo::Ppo))?;
    let flops = probe.flops_per_env_step();
    writeln!(
        out,
        "FLOP per env step (env-0, 16 swimmers, cleanRL defaults; matrix products): {:.3} M",
        flops * 1e-6
    )?;
    let peak = fma_peak_gflops();
    match peak {
        Some((wall, cpu)) => writeln!(
            out,
            "FMA peak of one core (16 AVX-512 chains, best of 7): {wall:.1} GFLOP/s per wall second, {cpu:.1} per CPU second"
        )?,
        None => writeln!(out, "FMA peak: not measured (no AVX-512F)")?,
    }
    for &t in opts.threads.iter().filter(|t| **t > 1) {
        let [ours, broadcast, scope] = barrier_ns(t)?;
        writeln!(
            out,
            "one empty phase on {t} threads (median of 15 x 2000): pool {ours:.0} ns, rayon broadcast {broadcast:.0} ns, rayon scope {scope:.0} ns"
        )?;
    }
    writeln!(out, "cleanRL: {CLEANRL}")?;
    let mut one_thread_cpu = None;
    for &t in &opts.threads {
        let mut wall = Vec::new();
        let mut cpu = Vec::new();
        let mut rollout = Vec::new();
        for r in 0..opts.repeats {
            let (w, c, share) = timed_run(opts.steps, 1 + r as u64, t)?;
            wall.push(w);
            cpu.push(c);
            rollout.push(share);
        }
        let (w, c, share) = (median(wall.clone()), median(cpu), median(rollout));
        if t == 1 {
            one_thread_cpu = Some(c);
        }
        let runs: Vec<String> = wall.iter().map(|w| format!("{w:.0}")).collect();
        writeln!(
            out,
            "{t} thread(s): median {w:.0} steps/s wall ({}), {c:.0} steps per CPU second; {:.1} GFLOP/s wall; rollouts {:.0}% of the time",
            runs.join(", "),
            w * flops * 1e-9,
            100.0 * share
        )?;
    }
    if let (Some(c), Some((_, peak_cpu))) = (one_thread_cpu, peak) {
        let reached = c * flops * 1e-9;
        writeln!(
            out,
            "one thread reaches {reached:.1} GFLOP/s per CPU second = {:.0}% of the FMA peak (goal: 50%)",
            100.0 * reached / peak_cpu
        )?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_options_are_errors() {
        for opts in [
            BenchOptions {
                steps: 100,
                repeats: 1,
                threads: vec![1],
            },
            BenchOptions {
                steps: 4096,
                repeats: 0,
                threads: vec![1],
            },
        ] {
            assert!(bench(&opts).is_err());
        }
    }

    #[test]
    fn the_flop_count_follows_the_network_sizes() {
        // env-0 with 16 swimmers observes 51 values; actor and critic are 51-64-64-1.
        let t = Trainer::new(TrainConfig::preset(Preset::Env0, 16, Algo::Ppo)).unwrap();
        let fwd = 2.0 * (64.0 * 51.0 + 64.0 * 64.0 + 64.0);
        let bwd = fwd + 2.0 * (64.0 * 64.0 + 64.0);
        let want = 2.0 * fwd + fwd / 2048.0 + 10.0 * 2.0 * (fwd + bwd);
        assert_eq!(t.flops_per_env_step(), want);
        // 2 x 14,848 (rollout) + 14,848 / 2048 (bootstrap) + 10 x 2 x (14,848 + 23,168).
        assert_eq!(want, 790_023.25);
    }

    #[test]
    fn a_pool_phase_is_timed_for_each_implementation() {
        let ns = barrier_ns(2).unwrap();
        assert!(ns.iter().all(|v| v.is_finite() && *v > 0.0), "{ns:?}");
    }
}
