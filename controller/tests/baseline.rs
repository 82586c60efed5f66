//! The classical baseline delivers the whole swarm: over 100 episodes it absorbs
//! every swimmer in at least 99 % of them on `env-0` and `env-2` for N = 4, 9, 16
//! and 25 (issue 3). Measured with the real `sim` environments.

use controller::sim::{EnvConfig, Preset, SwarmEnv};
use controller::{rollout, Baseline};

fn success_rate(preset: Preset, n: usize, episodes: u64) -> (u64, f64) {
    let config = EnvConfig::preset(preset, n);
    let baseline = Baseline::from_params(&config.params);
    let mut env = SwarmEnv::new(config).unwrap();
    let (mut ok, mut steps) = (0, 0u64);
    for seed in 0..episodes {
        // Seeds disjoint from the ones the firmware's recorded states use.
        let r = rollout(&baseline, &mut env, 10_000 + seed, &mut []).unwrap();
        assert_eq!(
            r.first_failure, None,
            "the baseline never fails on sim states"
        );
        if r.all_absorbed {
            ok += 1;
            steps += u64::from(r.steps);
        }
    }
    (ok, steps as f64 / ok.max(1) as f64)
}

#[test]
fn delivers_the_whole_swarm_in_99_percent_of_episodes() {
    for preset in [Preset::Env0, Preset::Env2] {
        for n in [4, 9, 16, 25] {
            let (ok, mean_steps) = success_rate(preset, n, 100);
            eprintln!(
                "{} N={n}: {ok}/100 delivered, mean {mean_steps:.1} steps",
                preset.name()
            );
            assert!(
                ok >= 99,
                "{} N={n}: only {ok}/100 episodes delivered every swimmer",
                preset.name()
            );
        }
    }
}

#[test]
fn the_centroid_rule_is_weaker() {
    // The naive rule the issue mentions (steer the centroid of the free swimmers
    // with the mean rho compensated) as a control: the per-swimmer rule must
    // beat it, or the test above proves little.
    use controller::sim::obs::SwarmView;
    use controller::{Action, Controller};
    struct Centroid;
    impl Controller for Centroid {
        fn act_view(&self, v: &SwarmView<'_>) -> Action {
            let free: Vec<usize> = (0..v.x.len()).filter(|&i| !v.absorbed[i]).collect();
            if free.is_empty() {
                return Action::ok(0.0);
            }
            let k = free.len() as f32;
            let mx = free.iter().map(|&i| v.x[i]).sum::<f32>() / k;
            let my = free.iter().map(|&i| v.y[i]).sum::<f32>() / k;
            let mut rho_sum = 0.0;
            for &i in &free {
                let r: f32 = (0..v.x.len())
                    .filter(|&j| j != i)
                    .map(|j| 2.0 / ((v.x[i] - v.x[j]).powi(2) + (v.y[i] - v.y[j]).powi(2)))
                    .sum();
                rho_sum += r.min(1.0);
            }
            let bearing = libm::atan2f(v.target.y - my, v.target.x - mx);
            Action::ok(controller::sim::angle::wrap(
                bearing + rho_sum / k * core::f32::consts::FRAC_PI_2,
            ))
        }
    }
    let config = EnvConfig::preset(Preset::Env2, 16);
    let mut env = SwarmEnv::new(config).unwrap();
    let (mut centroid, mut baseline) = (0, 0);
    for seed in 0..30 {
        centroid += rollout(&Centroid, &mut env, 10_000 + seed, &mut [])
            .unwrap()
            .absorbed;
        baseline += rollout(&Baseline::default(), &mut env, 10_000 + seed, &mut [])
            .unwrap()
            .absorbed;
    }
    eprintln!("env-2 N=16, 30 episodes: centroid {centroid} absorbed, baseline {baseline}");
    assert!(baseline > centroid);
    assert_eq!(baseline, 30 * 16);
}
