//! The baseline controller in the realistic worlds: success rate (every swimmer
//! absorbed) and mean absorbed over `EPISODES` episodes of the paper's random
//! target (`env-2`'s, centre in `[-100, 100]^2`) in the ideal world, `World::LAB`
//! (`env-3`) and `World::HARSH` (`env-3-harsh`). The baseline sees what the camera
//! shows ([`controller::rollout`]).
//!
//! `cargo run --release -p controller --example baseline_world [EPISODES]`

use controller::sim::{EnvConfig, Preset, SwarmEnv, World};
use controller::{rollout, Baseline};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let episodes: u64 = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 100,
    };
    println!("| world | N | success | mean absorbed | mean steps (successes) |");
    println!("| --- | --- | --- | --- | --- |");
    for (name, world) in [
        ("ideal", World::OFF),
        ("env-3 (LAB)", World::LAB),
        ("env-3-harsh (HARSH)", World::HARSH),
    ] {
        for n in [4usize, 9, 16, 25] {
            let mut config = EnvConfig::preset(Preset::Env2, n);
            config.world = world;
            let baseline = Baseline::from_params(&config.params);
            let mut env = SwarmEnv::new(config)?;
            let (mut ok, mut absorbed, mut steps) = (0u64, 0u64, 0u64);
            for seed in 0..episodes {
                let r = rollout(&baseline, &mut env, 10_000 + seed, &mut [])?;
                absorbed += u64::from(r.absorbed);
                if r.all_absorbed {
                    ok += 1;
                    steps += u64::from(r.steps);
                }
            }
            println!(
                "| {name} | {n} | {ok}/{episodes} | {:.2} | {:.1} |",
                absorbed as f64 / episodes as f64,
                steps as f64 / ok.max(1) as f64
            );
        }
    }
    Ok(())
}
