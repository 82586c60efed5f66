//! Golden digests: every state bit after fixed seeds and action sequences,
//! recorded once and checked bit for bit on every platform and every change.
//! A change to a digest means the physics or the RNG changed: every exported
//! policy's reference rollout would then need to be recorded again.

use sim::{EnvConfig, Preset, SwarmEnv};

struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn f32(&mut self, v: f32) {
        self.bytes(&v.to_bits().to_le_bytes());
    }
}

fn digest_env(env: &SwarmEnv, h: &mut Fnv) {
    let s = env.state();
    for i in 0..s.len() {
        h.f32(s.x()[i]);
        h.f32(s.y()[i]);
        h.f32(s.phi()[i]);
        h.bytes(&[s.absorbed()[i] as u8]);
    }
    h.f32(s.target.x);
    h.f32(s.target.y);
    h.f32(s.target.r);
    h.bytes(&s.steps.to_le_bytes());
}

/// Runs `episodes` episodes of `preset` with actions from a fixed LCG and digests
/// every state and every observation (the ones `reset` and `step` return, before
/// the episode's end).
#[allow(clippy::approx_constant)] // literal constants: the recorded digests depend on their bits
fn run(preset: Preset, n: usize, seed: u64, episodes: usize) -> (u64, u32) {
    let mut env = SwarmEnv::new(EnvConfig::preset(preset, n)).unwrap();
    let mut h = Fnv::new();
    let mut lcg = 0x2545_f491_4f6c_dd1du64;
    let mut absorbed = 0u32;
    for e in 0..episodes {
        let mut obs = env.reset(if e == 0 { Some(seed) } else { None }).unwrap();
        loop {
            assert_eq!(obs.len(), env.config().obs_len());
            obs.iter().for_each(|&v| h.f32(v));
            lcg = lcg
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            // Mostly steer at the target, sometimes a random angle in [-pi, pi].
            let s = env.state();
            let (mx, my) = sim::obs::mean_position(s.x(), s.y());
            let toward = libm::atan2f(s.target.y - my, s.target.x - mx);
            let random = ((lcg >> 40) as f32 / (1u64 << 24) as f32) * 6.283_185 - 3.141_592_7;
            let theta_m = if lcg >> 63 == 0 { toward } else { random };
            let r = env.step(theta_m).unwrap();
            absorbed += r.reward;
            digest_env(&env, &mut h);
            if r.terminated || r.truncated {
                break;
            }
            obs = r.observation;
        }
    }
    (h.0, absorbed)
}

#[test]
fn golden_digests() {
    let cases = [
        (Preset::Env0, 4, 1, 3, 0x822e_f47d_e724_0350u64),
        (Preset::Env2, 9, 42, 3, 0x69f3_a1d7_62e2_6640),
        (Preset::Env2Omc, 25, 7, 2, 0x7d3a_5a1c_c74a_f394),
        (Preset::Env1c, 16, 3, 2, 0x3805_d599_87f6_7182),
    ];
    let mut report = String::new();
    let mut ok = true;
    for (preset, n, seed, episodes, golden) in cases {
        let (d, absorbed) = run(preset, n, seed, episodes);
        report += &format!(
            "{} n={n} seed={seed}: 0x{d:016x} (absorbed {absorbed})\n",
            preset.name()
        );
        ok &= d == golden;
    }
    assert!(ok, "state digests changed:\n{report}");
}

#[test]
fn same_seed_same_bits_twice() {
    assert_eq!(
        run(Preset::Env2Om, 16, 11, 2),
        run(Preset::Env2Om, 16, 11, 2)
    );
    assert_ne!(
        run(Preset::Env2Om, 16, 11, 2).0,
        run(Preset::Env2Om, 16, 12, 2).0
    );
}
