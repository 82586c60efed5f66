//! How far the controller's forward pass (`controller::PolicyRef`: f32 normalisation with
//! the frozen statistics, the controller's tanh) is from the trainer's own (the batched
//! MLP path the rollouts act with: f64 normalisation, the rational tanh of the kernels),
//! on a trained policy, over every observation of 100 evaluation episodes.
//!
//! `cargo test --release -p trainer --test theta_m_difference -- --nocapture` prints the
//! largest difference of the action mean and of `theta_m` for two short runs (the two runs
//! of the bit-exactness check: env-1b with 9 swimmers, PPO seed 2, and env-2-omc with 16,
//! RPO seed 1, 200k steps each). `SWARMNAV_RUN=DIR` measures the run in DIR instead.

use controller::PolicyRef;
use sim::{Preset, SwarmEnv};
use trainer::algo::config::{Algo, TrainConfig};
use trainer::algo::nn::Workspace;
use trainer::algo::policy::owned_policy;
use trainer::algo::trainer::Trainer;
use trainer::commands::eval::{episode_seed, eval_env};
use trainer::rundir::checkpoint::Checkpoint;

const EPISODES: u32 = 100;

/// Largest |difference| of the action mean, largest |difference| of `theta_m` (as angles),
/// and the number of observations compared.
fn max_difference(trainer: &Trainer, ck_env: (sim::EnvConfig, Option<f32>)) -> (f32, f32, usize) {
    let owned = owned_policy(trainer).unwrap();
    let policy: PolicyRef<'_> = owned.as_ref().unwrap();
    let rms = trainer.obs_normalizer();
    let (env_cfg, half_width) = ck_env;
    let mut env = SwarmEnv::new(env_cfg).unwrap();
    if let Some(w) = half_width {
        env.set_target_half_width(w).unwrap();
    }
    let n = env_cfg.obs_len();
    let mut raw = vec![0.0f32; n];
    let (mut all_raw, mut controller_mu, mut controller_theta) =
        (Vec::new(), Vec::new(), Vec::new());
    for k in 0..EPISODES {
        env.reset(Some(episode_seed(trainer.config().algo.ppo().seed, k)))
            .unwrap();
        loop {
            env.observe(&mut raw).unwrap();
            let mu = policy.mean(&raw).expect("a finite mean");
            let a = policy.act_obs(&raw);
            assert!(a.is_ok(), "{:?}", a.status);
            all_raw.extend_from_slice(&raw);
            controller_mu.push(mu);
            controller_theta.push(a.theta_m);
            let r = env.step(a.theta_m).unwrap();
            if r.terminated || r.truncated {
                break;
            }
        }
    }
    // The trainer's path, as in a rollout: normalise (f64 statistics) every observation,
    // then one batched forward pass over all of them.
    let count = controller_mu.len();
    let mut x = vec![0.0f32; all_raw.len()];
    for (raw, z) in all_raw.chunks_exact(n).zip(x.chunks_exact_mut(n)) {
        rms.normalize(raw, z);
    }
    let mut ws = Workspace::new(count, 1);
    let actor = trainer.actor().as_mlp().expect("an MLP run");
    actor.forward(&x, count, &mut ws);
    let trainer_mu = ws.output(count);
    let pi = core::f32::consts::PI;
    let mut worst_mu = 0.0f32;
    let mut worst_theta = 0.0f32;
    for ((&t, &c), &theta) in trainer_mu.iter().zip(&controller_mu).zip(&controller_theta) {
        worst_mu = worst_mu.max((t - c).abs());
        // The training environments clip the mean to [-pi, pi]; the controller wraps
        // into (-pi, pi]: compare as angles.
        let d = (t.clamp(-pi, pi) - theta).abs();
        worst_theta = worst_theta.max(d.min((d - 2.0 * pi).abs()));
    }
    (worst_mu, worst_theta, count)
}

fn trained(preset: Preset, swimmers: usize, algo: Algo, seed: u64, steps: u64) -> Checkpoint {
    let mut train = TrainConfig::preset(preset, swimmers, algo);
    train.algo.ppo_mut().total_timesteps = steps;
    train.algo.ppo_mut().seed = seed;
    let mut t = Trainer::new(train.clone()).unwrap();
    while !t.done() {
        t.iterate().unwrap();
    }
    Checkpoint {
        config: trainer::rundir::config::RunConfig {
            trainer_version: "test".into(),
            checkpoint_format: trainer::rundir::container::FORMAT_VERSION,
            name: format!("{}-n{swimmers}-{algo}-s{seed}", preset.name()),
            preset: preset.into(),
            swimmers,
            checkpoint_every: 1,
            eval_episodes: EPISODES,
            train,
        },
        trainer: t,
        iterations: Vec::new(),
        episodes: Vec::new(),
        train_seconds: 0.0,
    }
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "trains two 200k-step runs; run cargo test --release"
)]
fn controller_and_trainer_forward_passes_agree_on_theta_m() {
    let runs: Vec<Checkpoint> = match std::env::var_os("SWARMNAV_RUN") {
        Some(dir) => vec![Checkpoint::load(std::path::Path::new(&dir)).unwrap()],
        None => vec![
            trained(Preset::Env1b, 9, Algo::Ppo, 2, 200_000),
            trained(Preset::Env2Omc, 16, Algo::Rpo, 1, 200_000),
        ],
    };
    for ck in &runs {
        let env = eval_env(&ck.config).unwrap();
        let (mu, theta, count) = max_difference(&ck.trainer, env);
        eprintln!(
            "{}: max |mean difference| {mu:e} rad, max |theta_m difference| {theta:e} rad over {count} observations of {EPISODES} episodes",
            ck.config.name
        );
        // A few ulps of the observation scale: far below any difference a layout slip
        // or a wrong normalisation makes (those give 1e-2 and more).
        assert!(
            theta < 1e-3,
            "{}: theta_m differs by {theta}",
            ck.config.name
        );
    }
}
