//! Every exported policy compiled into `controller` replays its reference rollout
//! through `sim` exactly; and the check is proven able to fail on a fresh export.

use std::path::Path;

use sim::Preset;
use swarmnav_tests::{parse_exported, replay};
use trainer::algo::config::{Algo, TrainConfig};
use trainer::algo::policy::owned_policy;
use trainer::algo::trainer::Trainer;
use trainer::commands::export::export_checkpoint;
use trainer::rundir::checkpoint::Checkpoint;
use trainer::rundir::config::RunConfig;

#[test]
fn every_registered_policy_replays_its_reference_exactly() {
    let mut failures = Vec::new();
    for p in controller::policies::ALL {
        if let Err(m) = replay(&p.policy, p.meta) {
            failures.push(m.to_string());
        }
    }
    for p in controller::policies::ANYSIZE {
        if let Err(m) = replay(p, p.meta) {
            failures.push(m.to_string());
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    eprintln!(
        "{} registered policies and {} any-size policies replayed",
        controller::policies::ALL.len(),
        controller::policies::ANYSIZE.len()
    );
}

#[test]
fn an_anysize_export_records_the_episode_its_weights_give() {
    let dir = tempfile::tempdir().unwrap();
    let mut ck = tiny_checkpoint(Preset::Env2, 6, Algo::Ppo);
    let spec = trainer::env::anysize::AnySizeEnv {
        min_swimmers: 3,
        max_swimmers: 6,
        dropout: 0.05,
        dropout_return: 0.3,
    };
    ck.config.train.anysize = Some(spec);
    ck.config.train.env.encoding = sim::obs::Encoding::Ego;
    ck.trainer = Trainer::new(ck.config.train.clone()).unwrap();
    ck.trainer.iterate().unwrap();
    let out = dir.path().join("fresh_any.rs");
    let summary = export_checkpoint(&ck, &out, "fresh_any", 2, None).unwrap();
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("pub static POLICY: controller::AnySizePolicy<32, 32>"));
    // The recorded episode is the owned weights' episode with the run's largest swarm.
    let owned = trainer::algo::policy::owned_anysize(&ck.trainer).unwrap();
    let policy = owned.as_ref().unwrap();
    let mut config = sim::EnvConfig::preset(Preset::Env2, 6);
    config.encoding = sim::obs::Encoding::Ego;
    let mut env = sim::SwarmEnv::new(config).unwrap();
    let seed = trainer::commands::eval::episode_seed(5, 0);
    let r = controller::rollout(&policy, &mut env, seed, &mut []).unwrap();
    assert_eq!((r.steps, r.absorbed, r.digest), summary.reference);
    assert!(text.contains(&format!("digest: 0x{:016x}", r.digest)));
    // One weight moved: another episode.
    let mut moved = owned.clone();
    moved.w2[5] += 0.5;
    let m = controller::rollout(&moved.as_ref().unwrap(), &mut env, seed, &mut []).unwrap();
    assert_ne!(m.digest, r.digest);
}

/// A checkpoint after one tiny iteration of `preset` with `swimmers` swimmers.
fn tiny_checkpoint(preset: Preset, swimmers: usize, algo: Algo) -> Checkpoint {
    let mut train = TrainConfig::preset(preset, swimmers, algo);
    {
        let p = train.algo.ppo_mut();
        p.num_steps = 256;
        p.num_minibatches = 4;
        p.update_epochs = 1;
        p.total_timesteps = (256 * p.num_envs()) as u64;
        p.seed = 5;
    }
    let mut trainer = Trainer::new(train.clone()).unwrap();
    trainer.iterate().unwrap();
    Checkpoint {
        config: RunConfig {
            trainer_version: "test".into(),
            checkpoint_format: trainer::rundir::container::FORMAT_VERSION,
            name: "tiny".into(),
            preset: preset.into(),
            swimmers,
            checkpoint_every: 1,
            eval_episodes: 2,
            train,
        },
        trainer,
        iterations: Vec::new(),
        episodes: Vec::new(),
        train_seconds: 0.0,
    }
}

fn export_and_parse(ck: &Checkpoint, dir: &Path, name: &str) -> swarmnav_tests::ParsedPolicy {
    let out = dir.join(format!("{name}.rs"));
    export_checkpoint(ck, &out, name, 2, None).unwrap();
    parse_exported(&std::fs::read_to_string(&out).unwrap()).unwrap()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn a_fresh_export_replays_and_a_perturbed_one_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let ck = tiny_checkpoint(Preset::Env0, 4, Algo::Ppo);
    let parsed = export_and_parse(&ck, dir.path(), "fresh_env0");

    // The file holds exactly the trained bits.
    let owned = owned_policy(&ck.trainer).unwrap();
    assert_eq!(bits(&parsed.weights.w1), bits(&owned.w1));
    assert_eq!(bits(&parsed.weights.w2), bits(&owned.w2));
    assert_eq!(bits(&parsed.weights.w3), bits(&owned.w3));
    assert_eq!(bits(&parsed.weights.b1), bits(&owned.b1));
    assert_eq!(bits(&parsed.weights.b2), bits(&owned.b2));
    assert_eq!(parsed.weights.b3.to_bits(), owned.b3.to_bits());
    assert_eq!(bits(&parsed.weights.obs_mean), bits(&owned.obs_mean));
    assert_eq!(bits(&parsed.weights.obs_var), bits(&owned.obs_var));
    assert_eq!(parsed.weights, owned);
    assert!(parsed.ref_steps > 0);
    assert_eq!(
        parsed.ref_first_actions.len(),
        (parsed.ref_steps as usize).min(16)
    );

    let policy = parsed.policy().unwrap();
    replay(&policy, &parsed.meta()).expect("a fresh export replays exactly");

    // One weight of the first layer moved: the actions, and so the digest, change.
    let mut perturbed = parsed.clone();
    perturbed.weights.w1[3] += 0.25;
    let err = replay(&perturbed.policy().unwrap(), &perturbed.meta()).unwrap_err();
    assert!(err.what.contains("digest"), "{err}");
    assert!(
        err.what.contains("action 0"),
        "the first action already differs: {err}"
    );

    // The frozen normalisation is part of the policy too.
    let mut perturbed = parsed.clone();
    perturbed.weights.obs_var[0] *= 2.0;
    assert!(replay(&perturbed.policy().unwrap(), &perturbed.meta()).is_err());

    // A wrong recorded digest, steps or seed is caught as well.
    let mut wrong = parsed.clone();
    wrong.ref_digest ^= 1;
    assert!(replay(&policy, &wrong.meta())
        .unwrap_err()
        .what
        .contains("digest"));
    let mut wrong = parsed.clone();
    wrong.ref_steps += 1;
    assert!(replay(&policy, &wrong.meta())
        .unwrap_err()
        .what
        .contains("steps"));
    let mut wrong = parsed.clone();
    wrong.ref_seed += 1;
    assert!(replay(&policy, &wrong.meta()).is_err());
}

#[test]
fn a_curriculum_export_replays_at_the_final_half_width() {
    let dir = tempfile::tempdir().unwrap();
    let ck = tiny_checkpoint(Preset::Env2Omc, 2, Algo::Rpo);
    let parsed = export_and_parse(&ck, dir.path(), "fresh_omc");
    assert_eq!(parsed.ref_half_width, Some(100.0));
    let policy = parsed.policy().unwrap();
    replay(&policy, &parsed.meta()).expect("replays at d_f");
    let mut wrong = parsed.clone();
    wrong.ref_half_width = Some(20.0);
    assert!(
        replay(&policy, &wrong.meta()).is_err(),
        "another target square gives another episode"
    );
}

#[test]
fn a_noisy_world_export_replays_bit_for_bit_and_another_world_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let mut ck = tiny_checkpoint(Preset::Env3, 4, Algo::Rpo);
    // A world unlike env-3's own: the export records the run's.
    let world = sim::World {
        drift: sim::world::Drift::Fixed { x: 0.5, y: -0.25 },
        latency: sim::world::Latency { lo: 0, hi: 3 },
        ..sim::World::HARSH
    };
    ck.config.train.env.world = world;
    ck.trainer = Trainer::new(ck.config.train.clone()).unwrap();
    let parsed = export_and_parse(&ck, dir.path(), "fresh_world");
    assert_eq!(parsed.ref_world, world);
    let policy = parsed.policy().unwrap();
    replay(&policy, &parsed.meta()).expect("replays with the noise on");
    let mut wrong = parsed.clone();
    wrong.ref_world = sim::World::LAB;
    assert!(
        replay(&policy, &wrong.meta()).is_err(),
        "another world gives another episode"
    );
    let mut ideal = parsed.clone();
    ideal.ref_world = sim::World::OFF;
    assert!(replay(&policy, &ideal.meta()).is_err());
}
