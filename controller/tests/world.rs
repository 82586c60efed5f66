//! Controllers act on what the camera shows: `rollout` feeds them
//! `SwarmEnv::camera_view` (noisy and late in a realistic world, the state itself
//! in the paper's), and the baseline still works in `env-3`.

use std::cell::RefCell;

use controller::sim::obs::SwarmView;
use controller::sim::{EnvConfig, Preset, SwarmEnv};
use controller::{rollout, Action, Baseline, Controller};

/// The baseline, recording the bits of every view it is given.
struct Recorder {
    inner: Baseline,
    seen: RefCell<Vec<Vec<u32>>>,
}

impl Controller for Recorder {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        let bits = view.x.iter().chain(view.y).chain(view.phi);
        self.seen
            .borrow_mut()
            .push(bits.map(|v| v.to_bits()).collect());
        self.inner.act_view(view)
    }
}

fn bits(v: &SwarmView<'_>) -> Vec<u32> {
    let all = v.x.iter().chain(v.y).chain(v.phi);
    all.map(|v| v.to_bits()).collect()
}

#[test]
fn rollout_feeds_the_camera_view() {
    for preset in [Preset::Env2Omc, Preset::Env3, Preset::Env3Harsh] {
        let config = EnvConfig::preset(preset, 9);
        let rec = Recorder {
            inner: Baseline::from_params(&config.params),
            seen: RefCell::new(Vec::new()),
        };
        let mut env = SwarmEnv::new(config).unwrap();
        let r = rollout(&rec, &mut env, 5, &mut []).unwrap();
        // Replay the episode by hand: the views must be the camera's, step by step.
        let mut twin = SwarmEnv::new(config).unwrap();
        twin.reset(Some(5)).unwrap();
        let seen = rec.seen.borrow();
        assert_eq!(seen.len(), r.steps as usize);
        let mut differs = false;
        for view in seen.iter() {
            assert_eq!(view, &bits(&twin.camera_view()), "{preset:?}");
            differs |= view != &bits(&twin.state().view());
            let a = Baseline::from_params(&config.params).act_view(&twin.camera_view());
            twin.step(a.theta_m).unwrap();
        }
        // In the paper's world the camera is the state; in env-3 it is not.
        assert_eq!(differs, preset != Preset::Env2Omc, "{preset:?}");
    }
}

#[test]
fn the_baseline_on_the_camera_still_delivers_in_env_3() {
    let config = EnvConfig::preset(Preset::Env3, 16);
    let mut env = SwarmEnv::new(config).unwrap();
    let b = Baseline::from_params(&config.params);
    let mut all = 0;
    for seed in 0..50 {
        let r = rollout(&b, &mut env, 10_000 + seed, &mut []).unwrap();
        assert_eq!(r.first_failure, None);
        all += u32::from(r.all_absorbed);
    }
    // Measured: 50 of 50 (the curriculum's first target square, half-width 20 um).
    assert!(all >= 48, "{all} of 50");
}
