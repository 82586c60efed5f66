//! Measures the baseline controller: success rate (every swimmer absorbed) and
//! mean steps to capture over 100 episodes per preset and swarm size.
//!
//! `cargo run --release -p controller --example baseline_eval [EPISODES]`

use controller::sim::{EnvConfig, Preset, SwarmEnv};
use controller::{rollout, Baseline};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let episodes: u64 = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 100,
    };
    println!("| preset | N | success | mean absorbed | mean steps (successes) | max steps |");
    println!("| --- | --- | --- | --- | --- | --- |");
    for preset in [Preset::Env0, Preset::Env2] {
        for n in [4usize, 9, 16, 25] {
            let config = EnvConfig::preset(preset, n);
            let baseline = Baseline::from_params(&config.params);
            let mut env = SwarmEnv::new(config)?;
            let (mut ok, mut absorbed, mut steps, mut max_steps) = (0u64, 0u64, 0u64, 0u32);
            for seed in 0..episodes {
                let r = rollout(&baseline, &mut env, 10_000 + seed, &mut [])?;
                absorbed += u64::from(r.absorbed);
                if r.all_absorbed {
                    ok += 1;
                    steps += u64::from(r.steps);
                    max_steps = max_steps.max(r.steps);
                }
            }
            println!(
                "| {} | {n} | {ok}/{episodes} | {:.2} | {:.1} | {max_steps} |",
                preset.name(),
                absorbed as f64 / episodes as f64,
                steps as f64 / ok.max(1) as f64
            );
        }
    }
    Ok(())
}
