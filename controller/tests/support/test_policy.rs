//! A deterministic *test* policy: weights from a fixed LCG, never trained.
//!
//! Shared by the tests, the benches and the firmware's build script (through
//! `#[path]`), so that all of them exercise the same arrays. It is not a
//! policy anyone should fly: it exists to pin the arithmetic.

#![allow(dead_code)]

use controller::sim::obs::Encoding;
use controller::OwnedPolicy;

/// 64-bit LCG (Knuth's MMIX constants); floats from the top 24 bits, exact.
pub struct Lcg(pub u64);

impl Lcg {
    pub fn next_u32(&mut self) -> u32 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 32) as u32
    }

    /// Uniform in `[0, 1)`, a multiple of `2^-24`.
    pub fn unit(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
}

/// `m` as `rows x cols` row-major, returned as `cols x rows` row-major.
pub fn transpose(m: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    (0..cols)
        .flat_map(|j| (0..rows).map(move |i| m[i * cols + j]))
        .collect()
}

/// A test policy (an [`OwnedPolicy`], the controller's own owned weights):
/// weights `U(-a, a)` with `a = 1.5 / sqrt(fan_in)` (hidden layers) and
/// `U(-1.5, 1.5)` at the output, so the mean often leaves `[-pi, pi]` and the
/// clip is exercised; normalisation statistics on the scale of real
/// observations (positions tens of um, angles ~1 rad).
pub fn test_policy(encoding: Encoding, swimmers: usize, hidden: usize, seed: u64) -> OwnedPolicy {
    let mut rng = Lcg(seed ^ 0x5eed_0fc0_117e_u64);
    let obs = encoding.len(swimmers);
    let mut vec =
        |len: usize, lo: f32, hi: f32| (0..len).map(|_| rng.range(lo, hi)).collect::<Vec<f32>>();
    let a1 = 1.5 / (obs as f32).sqrt();
    let a2 = 1.5 / (hidden as f32).sqrt();
    // Drawn unit by unit (row-major), stored input-major as the policy reads them.
    let w1 = transpose(&vec(hidden * obs, -a1, a1), hidden, obs);
    let b1 = vec(hidden, -0.2, 0.2);
    let w2 = transpose(&vec(hidden * hidden, -a2, a2), hidden, hidden);
    let b2 = vec(hidden, -0.2, 0.2);
    let w3 = vec(hidden, -1.5, 1.5);
    let b3 = vec(1, -0.5, 0.5)[0];
    let obs_mean = vec(obs, -20.0, 20.0);
    let obs_var = vec(obs, 0.5, 900.0);
    OwnedPolicy {
        encoding,
        swimmers,
        hidden,
        w1,
        b1,
        w2,
        b2,
        w3,
        b3,
        obs_mean,
        obs_var,
    }
}

/// Swarm states seen along real episodes: `episodes` rollouts of `preset` with
/// `swimmers` swimmers, stepped by the baseline, one state every `every` steps.
/// Each state is `(x, y, phi, absorbed, target)`.
pub type RawState = (
    Vec<f32>,
    Vec<f32>,
    Vec<f32>,
    Vec<bool>,
    controller::sim::Target,
);

pub fn recorded_states(
    preset: controller::sim::Preset,
    swimmers: usize,
    episodes: u64,
    every: u32,
) -> Vec<RawState> {
    use controller::sim::{EnvConfig, SwarmEnv};
    use controller::Baseline;
    let config = EnvConfig::preset(preset, swimmers);
    let baseline = Baseline::from_params(&config.params);
    let mut env = SwarmEnv::new(config).expect("preset config is valid");
    let mut out = Vec::new();
    for seed in 0..episodes {
        env.reset(Some(500 + seed)).expect("reset");
        loop {
            let s = env.state();
            if s.steps.is_multiple_of(every) {
                out.push((
                    s.x().to_vec(),
                    s.y().to_vec(),
                    s.phi().to_vec(),
                    s.absorbed().to_vec(),
                    s.target,
                ));
            }
            let a = baseline.act_view(&s.view());
            let r = env.step(a.theta_m).expect("step");
            if r.terminated || r.truncated {
                break;
            }
        }
    }
    out
}
