//! The realistic world from outside: its statistics against the closed forms of
//! the model, the exact effect of drift, spread and latency, the paper's bits
//! when everything is off, reproducibility, and clear errors for bad levels.
//!
//! Statistical tolerances: every estimate is checked to 5 standard errors, the
//! standard error estimated from the same sample (for a variance, from its fourth
//! central moment). The seeds are fixed, so a test gives the same numbers on every
//! run and cannot flake; with a fresh seed a 5-sigma miss would have probability
//! below 1e-6 per check. Each test also asserts that a factor-2 error in the
//! parameter it checks would move the estimate by more than 10 standard errors,
//! so the sample is large enough to catch one.

use core::f32::consts::PI;

use proptest::prelude::*;
use sim::world::{Drift, Latency, Level, WorldState, MAX_LATENCY};
use sim::{EnvConfig, Params, Preset, SimError, State, SwarmEnv, Target, TargetRule, World};

/// One swimmer at the origin, a far target, `k` steps to the truncation.
fn lone(world: World, k: u32) -> SwarmEnv {
    let mut cfg = EnvConfig::preset(Preset::Env0, 1);
    cfg.target = TargetRule::Fixed(Target {
        x: 0.0,
        y: 5000.0,
        r: 1.0,
    });
    cfg.params.max_distance = 1.0e4;
    cfg.params.max_steps = k;
    cfg.world = world;
    SwarmEnv::new(cfg).unwrap()
}

/// Sample mean, sample variance, and the standard errors of both.
struct Moments {
    mean: f64,
    var: f64,
    se_mean: f64,
    se_var: f64,
}

fn moments(v: &[f64]) -> Moments {
    let m = v.len() as f64;
    let mean = v.iter().sum::<f64>() / m;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (m - 1.0);
    let m4 = v.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / m;
    Moments {
        mean,
        var,
        se_mean: (var / m).sqrt(),
        se_var: ((m4 - var * var) / m).sqrt(),
    }
}

/// Final `(x, y)` of a lone swimmer driven at `theta_m = 0` for `k` steps, over
/// `seeds` seeds.
fn lone_endpoints(world: World, k: u32, seeds: u64) -> (Vec<f64>, Vec<f64>) {
    let mut env = lone(world, k);
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for seed in 0..seeds {
        env.reset(Some(seed)).unwrap();
        for _ in 0..k {
            env.step(0.0).unwrap();
        }
        assert_eq!(env.state().steps, k);
        xs.push(env.state().x()[0] as f64);
        ys.push(env.state().y()[0] as f64);
    }
    (xs, ys)
}

/// `K v dt exp(-D_r dt)`.
fn mean_x(k: f64, d_r: f64) -> f64 {
    k * 1.0 * (-d_r * 0.1).exp()
}

/// `K ((v dt)^2 (1 - exp(-4 D_r dt)) / 2 + 2 D_t dt)`.
fn var_y(k: f64, d_r: f64, d_t: f64) -> f64 {
    k * ((1.0 - (-4.0 * d_r * 0.1).exp()) / 2.0 + 2.0 * d_t * 0.1)
}

fn within(what: &str, got: f64, want: f64, se: f64, wrong: f64) {
    assert!(
        (got - want).abs() <= 5.0 * se,
        "{what}: {got} vs {want} (5 se = {})",
        5.0 * se
    );
    assert!(
        (wrong - want).abs() >= 10.0 * se,
        "{what}: the sample is too small to tell {want} from the factor-2 value {wrong} (se {se})"
    );
}

#[test]
fn lone_swimmer_heading_jitter_and_diffusion_match_the_closed_forms() {
    let (k, seeds) = (100u32, 4000u64);
    let kf = k as f64;
    // Heading jitter alone: D_r = 2 1/s (sd(eta) = 0.63 rad, large enough to measure).
    let d_r = 2.0;
    let world = World {
        rotational_diffusion: Level::fixed(d_r as f32),
        ..World::OFF
    };
    let (xs, ys) = lone_endpoints(world, k, seeds);
    let (mx, my) = (moments(&xs), moments(&ys));
    within(
        "mean x, D_r only",
        mx.mean,
        mean_x(kf, d_r),
        mx.se_mean,
        mean_x(kf, 2.0 * d_r),
    );
    within(
        "var y, D_r only",
        my.var,
        var_y(kf, d_r, 0.0),
        my.se_var,
        var_y(kf, 2.0 * d_r, 0.0),
    );
    assert!(my.mean.abs() <= 5.0 * my.se_mean, "mean y {}", my.mean);

    // Translational diffusion alone: x = K v dt + N(0, 2 D_t dt K), y likewise about 0.
    let d_t = 0.25;
    let world = World {
        translational_diffusion: Level::fixed(d_t as f32),
        ..World::OFF
    };
    let (xs, ys) = lone_endpoints(world, k, seeds);
    let (mx, my) = (moments(&xs), moments(&ys));
    within(
        "mean x, D_t only",
        mx.mean,
        kf,
        mx.se_mean,
        2.0 * kf, // a factor-2 error in the step v dt
    );
    for (what, m) in [("var x, D_t only", &mx), ("var y, D_t only", &my)] {
        within(
            what,
            m.var,
            var_y(kf, 0.0, d_t),
            m.se_var,
            var_y(kf, 0.0, 2.0 * d_t),
        );
    }

    // Both, at the Stokes-Einstein D_t and a strong heading jitter.
    let (d_r, d_t) = (1.0, 0.25);
    let world = World {
        translational_diffusion: Level::fixed(d_t as f32),
        rotational_diffusion: Level::fixed(d_r as f32),
        ..World::OFF
    };
    let (xs, ys) = lone_endpoints(world, k, seeds);
    let (mx, my) = (moments(&xs), moments(&ys));
    within(
        "mean x, both",
        mx.mean,
        mean_x(kf, d_r),
        mx.se_mean,
        mean_x(kf, 2.0 * d_r),
    );
    within(
        "var y, both",
        my.var,
        var_y(kf, d_r, d_t),
        my.se_var,
        var_y(kf, 2.0 * d_r, 2.0 * d_t),
    );
}

#[test]
fn camera_noise_has_the_configured_spread_and_wraps_orientations() {
    let (sigma, sigma_phi) = (0.5f32, 0.3f32);
    let world = World {
        tracking_noise: Level::fixed(sigma),
        heading_noise: Level::fixed(sigma_phi),
        ..World::OFF
    };
    let mut cfg = EnvConfig::preset(Preset::Env2, 16);
    cfg.world = world;
    let mut env = SwarmEnv::new(cfg).unwrap();
    let (mut dx, mut dphi) = (Vec::new(), Vec::new());
    for seed in 0..300 {
        env.reset(Some(seed)).unwrap();
        for _ in 0..5 {
            let v = env.camera_view();
            let s = env.state();
            assert_eq!(v.target, s.target, "the target is known exactly");
            assert_eq!(v.absorbed, s.absorbed());
            for i in 0..s.len() {
                dx.push((v.x[i] - s.x()[i]) as f64);
                dx.push((v.y[i] - s.y()[i]) as f64);
                assert!(v.phi[i] > -PI && v.phi[i] <= PI);
                let d = (v.phi[i] as f64 - s.phi()[i] as f64 + std::f64::consts::PI)
                    .rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                dphi.push(d);
            }
            if env.step(0.3).unwrap().terminated {
                break;
            }
        }
    }
    let (mx, mp) = (moments(&dx), moments(&dphi));
    let s2 = (sigma as f64).powi(2);
    within("tracking noise var", mx.var, s2, mx.se_var, 4.0 * s2);
    assert!(mx.mean.abs() <= 5.0 * mx.se_mean);
    let p2 = (sigma_phi as f64).powi(2);
    within("heading noise var", mp.var, p2, mp.se_var, 4.0 * p2);
}

#[test]
fn drift_adds_exactly_u_dt_per_step() {
    let (ux, uy) = (1.5f32, -0.7f32);
    let mut cfg = EnvConfig::preset(Preset::Env2, 9);
    cfg.world = World {
        drift: Drift::Fixed { x: ux, y: uy },
        ..World::OFF
    };
    let params = cfg.params;
    let mut env = SwarmEnv::new(cfg).unwrap();
    for seed in 0..20 {
        env.reset(Some(seed)).unwrap();
        assert_eq!(env.world().conditions().drift, (ux, uy));
        let mut k = 0;
        loop {
            k += 1;
            let theta_m = 0.37 * k as f32;
            let before = env.state().clone();
            let mut ideal = before.clone();
            ideal.step(&params, theta_m).unwrap();
            let r = env.step(theta_m).unwrap();
            let s = env.state();
            for i in 0..s.len() {
                if before.absorbed()[i] {
                    // Absorbed swimmers are stuck: no drift either.
                    assert_eq!(s.x()[i].to_bits(), before.x()[i].to_bits());
                    assert_eq!(s.y()[i].to_bits(), before.y()[i].to_bits());
                } else {
                    // The documented order: (x + v dt cos theta_i) + u_x dt.
                    assert_eq!(s.x()[i].to_bits(), (ideal.x()[i] + ux * 0.1).to_bits());
                    assert_eq!(s.y()[i].to_bits(), (ideal.y()[i] + uy * 0.1).to_bits());
                    assert_eq!(s.phi()[i].to_bits(), ideal.phi()[i].to_bits());
                }
            }
            if r.terminated || r.truncated {
                break;
            }
        }
    }
    // A lone swimmer over 100 steps ends 100 u dt away from its ideal twin.
    let world = World {
        drift: Drift::Fixed { x: ux, y: uy },
        ..World::OFF
    };
    let (mut drifting, mut ideal) = (lone(world, 100), lone(World::OFF, 100));
    drifting.reset(Some(1)).unwrap();
    ideal.reset(Some(1)).unwrap();
    for k in 0..100 {
        let theta_m = 0.01 * k as f32;
        drifting.step(theta_m).unwrap();
        ideal.step(theta_m).unwrap();
    }
    let (a, b) = (drifting.state(), ideal.state());
    assert!((a.x()[0] - b.x()[0] - 100.0 * ux * 0.1).abs() < 1e-3);
    assert!((a.y()[0] - b.y()[0] - 100.0 * uy * 0.1).abs() < 1e-3);
}

#[test]
fn random_drift_has_a_uniform_direction_and_a_speed_in_range() {
    let mut cfg = EnvConfig::preset(Preset::Env2, 4);
    cfg.world = World {
        drift: Drift::Random {
            speed: Level::range(0.5, 2.0),
        },
        ..World::OFF
    };
    let mut env = SwarmEnv::new(cfg).unwrap();
    let (mut quadrants, mut sum_c, mut sum_s) = ([0u32; 4], 0.0f64, 0.0f64);
    let episodes = 4000;
    for seed in 0..episodes {
        env.reset(Some(seed)).unwrap();
        let (ux, uy) = env.world().conditions().drift;
        let speed = (ux as f64).hypot(uy as f64);
        assert!((0.5 - 1e-6..=2.0 + 1e-6).contains(&speed), "{speed}");
        let a = (uy as f64).atan2(ux as f64);
        quadrants[((a + std::f64::consts::PI) / std::f64::consts::FRAC_PI_2) as usize % 4] += 1;
        sum_c += a.cos();
        sum_s += a.sin();
    }
    // Each quadrant holds 1/4 of the draws: binomial sd sqrt(n p (1 - p)) = 27.4.
    for q in quadrants {
        assert!((q as f64 - 1000.0).abs() <= 5.0 * 27.4, "{quadrants:?}");
    }
    // Mean resultant of a uniform direction: each component has sd sqrt(1 / (2 n)).
    let se = (0.5 / episodes as f64).sqrt();
    assert!((sum_c / episodes as f64).abs() <= 5.0 * se);
    assert!((sum_s / episodes as f64).abs() <= 5.0 * se);
}

#[test]
fn speeds_lie_within_the_spread_and_scale_the_step() {
    let delta = 0.3f32;
    let mut cfg = EnvConfig::preset(Preset::Env2Omc, 25);
    cfg.world = World {
        speed_spread: Level::fixed(delta),
        ..World::OFF
    };
    let mut env = SwarmEnv::new(cfg).unwrap();
    let (mut lo, mut hi, mut all) = (f32::MAX, f32::MIN, Vec::new());
    for seed in 0..200 {
        env.reset(Some(seed)).unwrap();
        let s = env.world().speeds();
        assert_eq!(s.len(), 25);
        for &v in s {
            assert!(v >= 1.0 - delta && v <= 1.0 + delta, "{v}");
            lo = lo.min(v);
            hi = hi.max(v);
            all.push(v as f64);
        }
    }
    assert!(
        lo < 1.0 - 0.99 * delta && hi > 1.0 + 0.99 * delta,
        "{lo} {hi}"
    );
    let m = moments(&all);
    assert!((m.mean - 1.0).abs() <= 5.0 * m.se_mean);
    // Variance of U(1 - d, 1 + d) is d^2 / 3.
    let d2 = (delta as f64).powi(2) / 3.0;
    within("speed variance", m.var, d2, m.se_var, 4.0 * d2);

    // A lone swimmer moves s_0 v dt along theta_m = 0, exactly.
    let mut env = lone(
        World {
            speed_spread: Level::fixed(delta),
            ..World::OFF
        },
        10,
    );
    env.reset(Some(3)).unwrap();
    let s0 = env.world().speeds()[0];
    env.step(0.0).unwrap();
    assert_eq!(env.state().x()[0], s0 * 1.0);
    assert_ne!(s0, 1.0);
}

/// A snapshot of a state's swimmers.
type Frame = (Vec<f32>, Vec<f32>, Vec<f32>, Vec<bool>);

fn frame(s: &State) -> Frame {
    (
        s.x().to_vec(),
        s.y().to_vec(),
        s.phi().to_vec(),
        s.absorbed().to_vec(),
    )
}

#[test]
fn the_camera_is_exactly_l_steps_late() {
    for latency in [Latency::fixed(1), Latency::fixed(3), Latency::fixed(8)] {
        let mut cfg = EnvConfig::preset(Preset::Env2, 9);
        cfg.world = World {
            latency,
            // Physics effects on too: the camera shows the true state, late.
            translational_diffusion: Level::fixed(0.25),
            ..World::OFF
        };
        let mut env = SwarmEnv::new(cfg).unwrap();
        let mut obs = vec![0.0f32; cfg.obs_len()];
        let mut want = vec![0.0f32; cfg.obs_len()];
        for seed in 0..10 {
            env.reset(Some(seed)).unwrap();
            let l = env.world().conditions().latency as usize;
            assert_eq!(l, latency.lo as usize);
            let mut history = vec![frame(env.state())];
            for t in 0usize.. {
                let v = env.camera_view();
                let shown = &history[t.saturating_sub(l)];
                assert_eq!(
                    (
                        v.x.to_vec(),
                        v.y.to_vec(),
                        v.phi.to_vec(),
                        v.absorbed.to_vec()
                    ),
                    shown.clone(),
                    "step {t}, latency {l}"
                );
                assert_eq!(v.target, env.state().target);
                // observe() encodes exactly that view.
                env.observe(&mut obs).unwrap();
                sim::obs::encode(cfg.encoding, &v, &mut want).unwrap();
                assert_eq!(obs, want);
                let r = env.step(1.0 - 0.01 * t as f32).unwrap();
                history.push(frame(env.state()));
                if r.terminated || r.truncated {
                    break;
                }
            }
        }
    }
    // A latency range: L drawn in lo..=hi, each value reached.
    let mut cfg = EnvConfig::preset(Preset::Env2, 4);
    cfg.world.latency = Latency { lo: 1, hi: 4 };
    let mut env = SwarmEnv::new(cfg).unwrap();
    let mut seen = [false; 5];
    for seed in 0..200 {
        env.reset(Some(seed)).unwrap();
        let l = env.world().conditions().latency;
        assert!((1..=4).contains(&l));
        seen[l as usize] = true;
    }
    assert_eq!(seen, [false, true, true, true, true]);
}

/// Every state, every observation and every reward of `episodes` episodes of
/// `cfg`, from `seed`, under a fixed action sequence.
fn trace(cfg: EnvConfig, seed: u64, episodes: usize) -> Vec<(Frame, Target, Vec<u32>, u32)> {
    let mut env = SwarmEnv::new(cfg).unwrap();
    let mut obs = vec![0.0f32; cfg.obs_len()];
    let mut out = Vec::new();
    let bits = |o: &[f32]| o.iter().map(|v| v.to_bits()).collect::<Vec<u32>>();
    for e in 0..episodes {
        env.reset(if e == 0 { Some(seed) } else { None }).unwrap();
        env.observe(&mut obs).unwrap();
        out.push((frame(env.state()), env.state().target, bits(&obs), 0));
        for k in 0u32.. {
            let s = env.state();
            let (mx, my) = sim::obs::mean_position(s.x(), s.y());
            let toward = libm::atan2f(s.target.y - my, s.target.x - mx);
            let theta_m = if k % 5 == 4 { toward + 1.0 } else { toward };
            let r = env.step(theta_m).unwrap();
            env.observe(&mut obs).unwrap();
            out.push((frame(env.state()), env.state().target, bits(&obs), r.reward));
            if r.terminated || r.truncated {
                break;
            }
        }
    }
    out
}

#[test]
fn all_effects_at_zero_give_the_papers_bits() {
    let zeros = World {
        translational_diffusion: Level::fixed(0.0),
        rotational_diffusion: Level::range(0.0, 0.0),
        speed_spread: Level::fixed(0.0),
        drift: Drift::Random {
            speed: Level::fixed(0.0),
        },
        tracking_noise: Level::fixed(0.0),
        heading_noise: Level::fixed(0.0),
        latency: Latency::fixed(0),
    };
    assert!(zeros.is_off() && World::default().is_off());
    for (preset, n) in [
        (Preset::Env0, 4),
        (Preset::Env2, 9),
        (Preset::Env2Omc, 25),
        (Preset::Env1c, 16),
    ] {
        for seed in [0u64, 1, 7, 42, 1234] {
            let ideal = EnvConfig::preset(preset, n);
            assert_eq!(ideal.world, World::OFF);
            let mut with_zeros = ideal;
            with_zeros.world = zeros;
            let mut fixed_zero_drift = ideal;
            fixed_zero_drift.world.drift = Drift::Fixed { x: 0.0, y: 0.0 };
            let want = trace(ideal, seed, 3);
            assert_eq!(trace(with_zeros, seed, 3), want, "{preset:?} seed {seed}");
            assert_eq!(trace(fixed_zero_drift, seed, 3), want);
        }
    }
}

#[test]
fn no_effect_disturbs_the_episode_rng_and_the_camera_leaves_physics_alone() {
    let camera_only = World {
        tracking_noise: Level::range(0.5, 2.0),
        heading_noise: Level::fixed(0.2),
        latency: Latency { lo: 0, hi: 3 },
        ..World::OFF
    };
    for seed in 0..30u64 {
        let ideal = EnvConfig::preset(Preset::Env2Omc, 16);
        let mut cam = ideal;
        cam.world = camera_only;
        let (mut a, mut b) = (SwarmEnv::new(ideal).unwrap(), SwarmEnv::new(cam).unwrap());
        for e in 0..2 {
            let s = if e == 0 { Some(seed) } else { None };
            a.reset(s).unwrap();
            b.reset(s).unwrap();
            assert_eq!(a.state(), b.state());
            for k in 0..60 {
                let theta_m = (k as f32 * 0.7).sin() * 3.0;
                let (ra, rb) = (
                    a.step_state(theta_m).unwrap(),
                    b.step_state(theta_m).unwrap(),
                );
                assert_eq!(ra, rb);
                assert_eq!(a.state(), b.state(), "the camera changed the physics");
                if ra.terminated || ra.truncated {
                    break;
                }
            }
        }
        // Every effect on: the reset (orientations, target) is still the paper's.
        let mut lab = ideal;
        lab.world = World::HARSH;
        let mut c = SwarmEnv::new(lab).unwrap();
        a.reset(Some(seed)).unwrap();
        c.reset(Some(seed)).unwrap();
        assert_eq!(a.state(), c.state());
        a.reset(None).unwrap();
        c.step(0.5).unwrap();
        c.reset(None).unwrap();
        assert_eq!(a.state(), c.state(), "the second episode's draws moved");
    }
}

#[test]
fn same_seed_same_bits_different_seed_different_noise() {
    for preset in [Preset::Env3, Preset::Env3Harsh] {
        let cfg = EnvConfig::preset(preset, 16);
        assert_eq!(trace(cfg, 5, 3), trace(cfg, 5, 3));
        let (a, b) = (trace(cfg, 5, 1), trace(cfg, 6, 1));
        assert_ne!(a, b);
        // Different seeds give different targets anyway; keep the target and
        // orientations fixed (env-0's fixed target) to see the noise alone.
        let mut fixed = EnvConfig::preset(Preset::Env0, 9);
        fixed.world = preset.world();
        let mut env = SwarmEnv::new(fixed).unwrap();
        env.reset(Some(1)).unwrap();
        let speeds_1 = env.world().speeds().to_vec();
        let drift_1 = env.world().conditions().drift;
        env.reset(Some(2)).unwrap();
        assert_ne!(env.world().speeds(), &speeds_1[..]);
        assert_ne!(env.world().conditions().drift, drift_1);
        // The noise stream continues across reset(None).
        env.reset(Some(1)).unwrap();
        env.reset(None).unwrap();
        assert_ne!(env.world().speeds(), &speeds_1[..]);
    }
}

#[test]
fn presets_env_3() {
    let names: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
    assert_eq!(
        names,
        [
            "env-0",
            "env-1a",
            "env-1b",
            "env-1c",
            "env-2",
            "env-2-om",
            "env-2-omc",
            "env-3",
            "env-3-harsh",
            "env-4-bend",
            "env-4-fork",
            "env-4-posts",
            "env-4-maze"
        ]
    );
    for p in Preset::ALL {
        assert_eq!(Preset::from_name(p.name()), Some(p));
        let cfg = EnvConfig::preset(p, 16);
        assert!(cfg.validate().is_ok());
        let realistic = matches!(p, Preset::Env3 | Preset::Env3Harsh);
        assert_eq!(cfg.world.is_off(), !realistic, "{p:?}");
        if realistic {
            assert_eq!(p.encoding(), Preset::Env2Omc.encoding());
            assert_eq!(p.target_rule(), TargetRule::PAPER_RANDOM);
            assert_eq!(p.curriculum(), Preset::Env2Omc.curriculum());
            assert_eq!(p.num_envs(), 2);
            assert_eq!(cfg.target, EnvConfig::preset(Preset::Env2Omc, 16).target);
            // Every effect on, the drift in a random direction.
            let w = p.world();
            for l in [
                w.translational_diffusion,
                w.rotational_diffusion,
                w.speed_spread,
                w.tracking_noise,
                w.heading_noise,
            ] {
                assert!(l.lo > 0.0);
            }
            assert!(matches!(w.drift, Drift::Random { speed } if speed.hi > 0.0));
            assert!(w.latency.lo >= 1);
        }
    }
    assert_eq!(Preset::Env3.world(), World::LAB);
    assert_eq!(Preset::Env3Harsh.world(), World::HARSH);
}

#[test]
fn bad_levels_are_clear_errors() {
    let base = EnvConfig::preset(Preset::Env3, 9);
    let cases: Vec<(World, SimError, &str)> = vec![
        (
            World {
                translational_diffusion: Level::fixed(-0.1),
                ..World::OFF
            },
            SimError::BadLevel {
                name: "translational_diffusion",
                lo: -0.1,
                hi: -0.1,
                why: "must be non-negative",
            },
            "world level `translational_diffusion` = [-0.1, -0.1] is invalid: must be non-negative",
        ),
        (
            World {
                rotational_diffusion: Level::range(-1.0, 0.5),
                ..World::OFF
            },
            SimError::BadLevel {
                name: "rotational_diffusion",
                lo: -1.0,
                hi: 0.5,
                why: "must be non-negative",
            },
            "`rotational_diffusion` = [-1, 0.5]",
        ),
        (
            World {
                speed_spread: Level::fixed(1.0),
                ..World::OFF
            },
            SimError::BadLevel {
                name: "speed_spread",
                lo: 1.0,
                hi: 1.0,
                why: "must lie in [0, 1)",
            },
            "must lie in [0, 1)",
        ),
        (
            World {
                speed_spread: Level::range(0.3, 0.1),
                ..World::OFF
            },
            SimError::BadLevel {
                name: "speed_spread",
                lo: 0.3,
                hi: 0.1,
                why: "lo must not exceed hi",
            },
            "[0.3, 0.1] is invalid: lo must not exceed hi",
        ),
        (
            World {
                tracking_noise: Level::fixed(f32::INFINITY),
                ..World::OFF
            },
            SimError::BadLevel {
                name: "tracking_noise",
                lo: f32::INFINITY,
                hi: f32::INFINITY,
                why: "both ends must be finite",
            },
            "both ends must be finite",
        ),
        (
            World {
                drift: Drift::Fixed {
                    x: 0.0,
                    y: f32::INFINITY,
                },
                ..World::OFF
            },
            SimError::BadParameter {
                name: "drift.y",
                value: f32::INFINITY,
                why: "must be finite",
            },
            "parameter `drift.y` = inf is invalid: must be finite",
        ),
        (
            World {
                drift: Drift::Random {
                    speed: Level::range(-1.0, 1.0),
                },
                ..World::OFF
            },
            SimError::BadLevel {
                name: "drift.speed",
                lo: -1.0,
                hi: 1.0,
                why: "must be non-negative",
            },
            "`drift.speed`",
        ),
        (
            World {
                latency: Latency::fixed(MAX_LATENCY as u32 + 1),
                ..World::OFF
            },
            SimError::BadLatency { lo: 9, hi: 9 },
            "world `latency` = [9, 9] steps is invalid: needs lo <= hi <= 8",
        ),
        (
            World {
                latency: Latency { lo: 3, hi: 2 },
                ..World::OFF
            },
            SimError::BadLatency { lo: 3, hi: 2 },
            "[3, 2] steps",
        ),
    ];
    for (world, err, text) in cases {
        assert_eq!(world.validate(), Err(err), "{world:?}");
        assert!(err.to_string().contains(text), "{err} lacks {text:?}");
        let mut cfg = base;
        cfg.world = world;
        assert_eq!(cfg.validate(), Err(err));
        assert_eq!(SwarmEnv::new(cfg).unwrap_err(), err);
    }
    // NaN too (compared by message: NaN != NaN).
    let nan = World {
        heading_noise: Level::range(0.0, f32::NAN),
        ..World::OFF
    };
    assert!(nan
        .validate()
        .unwrap_err()
        .to_string()
        .contains("`heading_noise` = [0, NaN] is invalid: both ends must be finite"));
    // Each level finite, but its step under a huge dt is not.
    let mut cfg = base;
    cfg.params = Params {
        dt: 1.0e37,
        speed: 1.0,
        ..Params::default()
    };
    cfg.world.translational_diffusion = Level::fixed(100.0);
    assert!(matches!(
        cfg.validate(),
        Err(SimError::BadParameter {
            name: "translational_diffusion",
            ..
        })
    ));
}

/// A `WorldState` driven by hand on a `State`, as `trainer simulate` does.
#[test]
fn world_state_by_hand_matches_the_env() {
    let mut cfg = EnvConfig::preset(Preset::Env0, 4);
    cfg.world = World::LAB;
    let mut env = SwarmEnv::new(cfg).unwrap();
    env.reset(Some(9)).unwrap();
    let mut state = env.state().clone();
    let mut world = WorldState::off();
    world.reset(&World::LAB, Some(9), &state);
    assert_eq!(&world, env.world());
    for k in 0..50 {
        let theta_m = 0.05 * k as f32;
        let a = env.step_state(theta_m).unwrap();
        let b = world.step(&mut state, &cfg.params, theta_m).unwrap();
        assert_eq!(a, b);
        assert_eq!(&state, env.state());
        assert_eq!(world.camera_view(&state).x, env.camera_view().x);
    }
}

#[test]
fn a_failed_step_changes_nothing() {
    let mut cfg = EnvConfig::preset(Preset::Env3Harsh, 9);
    cfg.params.max_steps = 3;
    let mut env = SwarmEnv::new(cfg).unwrap();
    env.reset(Some(4)).unwrap();
    env.step(0.1).unwrap();
    let before = env.clone();
    assert!(matches!(
        env.step(f32::NAN),
        Err(SimError::NonFiniteAction(_))
    ));
    assert_eq!(env, before);
    // The env goes on exactly as if the failed call had not happened.
    let mut twin = before.clone();
    assert_eq!(env.step(0.2), twin.step(0.2));
    assert_eq!(env, twin);
}

#[cfg(feature = "serde")]
#[test]
fn configs_without_a_world_still_load() {
    let cfg = EnvConfig::preset(Preset::Env2, 9);
    let mut v = serde_json::to_value(cfg).unwrap();
    v.as_object_mut().unwrap().remove("world");
    let back: EnvConfig = serde_json::from_value(v).unwrap();
    assert_eq!(back, cfg);
    let lab = EnvConfig::preset(Preset::Env3, 9);
    let text = serde_json::to_string(&lab).unwrap();
    assert_eq!(serde_json::from_str::<EnvConfig>(&text).unwrap(), lab);
    // A partial world: the missing levels are off.
    let w: World = serde_json::from_str(r#"{"speed_spread": {"lo": 0.1, "hi": 0.2}}"#).unwrap();
    assert_eq!(w.speed_spread, Level::range(0.1, 0.2));
    assert!(w.translational_diffusion.is_off());
    let mut env = SwarmEnv::new(lab).unwrap();
    env.reset(Some(1)).unwrap();
    env.step(0.0).unwrap();
    let again: SwarmEnv = serde_json::from_str(&serde_json::to_string(&env).unwrap()).unwrap();
    assert_eq!(again, env);
}

/// A level from hostile values sometimes, plausible ones mostly.
fn level() -> impl Strategy<Value = Level> {
    let v = prop_oneof![
        6 => 0.0f32..3.0,
        1 => Just(0.0f32),
        1 => -2.0f32..0.0,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(1.0e30f32),
    ];
    (v.clone(), v).prop_map(|(lo, hi)| Level { lo, hi })
}

fn world() -> impl Strategy<Value = World> {
    let drift = prop_oneof![
        (level(), level()).prop_map(|(a, _)| Drift::Fixed { x: a.lo, y: a.hi }),
        level().prop_map(|speed| Drift::Random { speed }),
    ];
    (
        (level(), level(), level()),
        drift,
        (level(), level()),
        (0u32..11, 0u32..11),
    )
        .prop_map(|((t, r, s), drift, (o, p), (lo, hi))| World {
            translational_diffusion: t,
            rotational_diffusion: r,
            speed_spread: s,
            drift,
            tracking_noise: o,
            heading_noise: p,
            latency: Latency { lo, hi },
        })
}

/// The rules of `World::validate`, written out again from the docs.
fn valid(w: &World) -> bool {
    let ok = |l: Level, max: f32| {
        l.lo.is_finite() && l.hi.is_finite() && l.lo <= l.hi && l.lo >= 0.0 && l.hi < max
    };
    let inf = f32::INFINITY;
    let drift = match w.drift {
        Drift::Fixed { x, y } => x.is_finite() && y.is_finite(),
        Drift::Random { speed } => ok(speed, inf),
    };
    ok(w.translational_diffusion, inf)
        && ok(w.rotational_diffusion, inf)
        && ok(w.speed_spread, 1.0)
        && drift
        && ok(w.tracking_noise, inf)
        && ok(w.heading_noise, inf)
        && w.latency.lo <= w.latency.hi
        && w.latency.hi as usize <= MAX_LATENCY
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn any_world_is_validated_exactly_and_never_panics_or_gives_nan(
        world in world(),
        n in 1usize..30,
        seed in any::<u64>(),
        actions in prop::collection::vec(-4.0f32..4.0, 1..60),
    ) {
        prop_assert_eq!(world.validate().is_ok(), valid(&world));
        let mut cfg = EnvConfig::preset(Preset::Env3, n);
        cfg.world = world;
        let Ok(mut env) = SwarmEnv::new(cfg) else {
            prop_assert!(!valid(&world));
            return Ok(());
        };
        prop_assert!(valid(&world));
        env.reset(Some(seed)).unwrap();
        let c = *env.world().conditions();
        prop_assert!(c.latency <= world.latency.hi);
        let mut obs = vec![0.0f32; cfg.obs_len()];
        for a in actions {
            let before = env.clone();
            match env.step(a) {
                Ok(r) => {
                    let s = env.state();
                    for v in s.x().iter().chain(s.y()).chain(s.phi()) {
                        prop_assert!(v.is_finite());
                    }
                    let v = env.camera_view();
                    prop_assert_eq!(v.len(), Ok(n));
                    for &p in v.phi {
                        prop_assert!(p > -PI && p <= PI);
                    }
                    for x in v.x.iter().chain(v.y) {
                        prop_assert!(x.is_finite());
                    }
                    prop_assert_eq!(env.observe(&mut obs), Ok(obs.len()));
                    if r.terminated || r.truncated {
                        break;
                    }
                }
                Err(e) => {
                    // Only a move out of f32's range (absurd levels) can fail.
                    prop_assert!(matches!(e, SimError::OutOfRange { .. }), "{}", e);
                    prop_assert_eq!(&env, &before);
                    break;
                }
            }
        }
    }
}

#[test]
fn batched_normals_are_the_same_stream() {
    use sim::world::Noise;
    for first in 0..3usize {
        for len in [0usize, 1, 2, 3, 7, 75, 192] {
            let (mut a, mut b) = (Noise::new(11), Noise::new(11));
            // Leave a spare normal behind (or not) before the batch.
            for _ in 0..first {
                a.normal();
                b.normal();
            }
            let mut batch = vec![0.0f32; len];
            a.fill(&mut batch);
            let one_by_one: Vec<f32> = (0..len).map(|_| b.normal()).collect();
            assert_eq!(batch, one_by_one, "first {first}, len {len}");
            assert_eq!(a, b, "the generators end in the same state");
        }
    }
    // Box-Muller's values: mean 0, variance 1 (5 standard errors).
    let mut z = vec![0.0f32; 200_000];
    Noise::new(1).fill(&mut z);
    let m = moments(&z.iter().map(|&v| v as f64).collect::<Vec<_>>());
    assert!(m.mean.abs() <= 5.0 * m.se_mean && (m.var - 1.0).abs() <= 5.0 * m.se_var);
}
