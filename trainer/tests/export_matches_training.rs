//! The exported controller computes the action training's deterministic policy computes:
//! the weights land in the controller's layout, with the frozen normalisation.

use sim::{EnvConfig, Preset, SwarmEnv};
use trainer::algo::config::{Algo, TrainConfig};
use trainer::algo::policy::owned_policy;
use trainer::algo::trainer::Trainer;
use trainer::rundir::checkpoint::Checkpoint;
use trainer::rundir::config::RunConfig;

#[test]
fn controller_forward_pass_matches_the_trainers_mean_action() {
    for (preset, swimmers) in [(Preset::Env0, 4), (Preset::Env2Om, 3)] {
        let mut train = TrainConfig::preset(preset, swimmers, Algo::Ppo);
        {
            let p = train.algo.ppo_mut();
            p.num_steps = 256;
            p.num_minibatches = 4;
            p.update_epochs = 2;
            p.total_timesteps = (2 * 256 * p.num_envs()) as u64;
        }
        let mut t = Trainer::new(train.clone()).unwrap();
        t.iterate().unwrap();
        t.iterate().unwrap();
        let config = RunConfig {
            trainer_version: "test".into(),
            checkpoint_format: trainer::rundir::container::FORMAT_VERSION,
            name: "t".into(),
            preset: preset.into(),
            swimmers,
            checkpoint_every: 1,
            eval_episodes: 1,
            train: train.clone(),
        };
        let owned = owned_policy(&t).unwrap();
        let policy = owned.as_ref().unwrap();
        let mut env = SwarmEnv::new(EnvConfig::preset(preset, swimmers)).unwrap();
        let mut obs = vec![0.0; env.config().obs_len()];
        let mut checked = 0;
        for seed in 0..5 {
            env.reset(Some(seed)).unwrap();
            for step in 0..40 {
                env.observe(&mut obs).unwrap();
                let want = t.act_deterministic(&obs).unwrap();
                let got = policy.act_obs(&obs);
                assert!(got.is_ok(), "{:?}", got.status);
                // The trainer normalises in f64, the controller in f32: equal to a few ulps
                // of the observation scale, far below any difference a layout slip makes.
                let (a, b) = (want, got.theta_m);
                let d = (a - b).abs();
                // -pi and pi are the same angle (the controller maps -pi to pi).
                let diff = d.min((d - 2.0 * core::f32::consts::PI).abs());
                assert!(
                    diff < 1e-3,
                    "{} seed {seed} step {step}: trainer {a}, controller {b}",
                    preset.name()
                );
                checked += 1;
                if env.step(got.theta_m).unwrap().terminated {
                    break;
                }
            }
        }
        assert!(checked > 50);
        let ck = Checkpoint {
            config,
            trainer: t,
            iterations: vec![],
            episodes: vec![],
            train_seconds: 0.0,
        };
        assert_eq!(ck.probe().len(), 8);
    }
}
