//! The realistic world (`sim::world`) under arbitrary levels (hostile values
//! included), swarm sizes, seeds and sequences of `reset`, `step` and `observe`.
//!
//! Checks: no panic; `World::validate` accepts exactly the levels its docs allow
//! and `SwarmEnv::new` exactly the valid configurations; a failed step leaves the
//! environment unchanged (noise generator and camera included) and is only ever a
//! non-finite action or a move out of f32's range; the true state stays sane; the
//! camera's view has one finite entry per swimmer, orientations in `(-pi, pi]`,
//! the exact target, and, without camera noise, is exactly the true state of
//! `L` steps before (the reset frame before that); the drawn levels lie in their
//! ranges and the speeds in `[1 - delta, 1 + delta]`; the same seed gives the same
//! episode; with every effect off the environment runs bit for bit in lockstep
//! with the paper's.
#![no_main]

use core::f32::consts::PI;

use libfuzzer_sys::fuzz_target;
use sim::world::{Drift, Latency, Level, MAX_LATENCY};
use sim::{EnvConfig, Preset, SimError, State, SwarmEnv, World};
use swarmnav_fuzz::{assert_state_sane, Input};

/// A level: off, a plausible fixed value or range, or arbitrary floats.
fn level(input: &mut Input<'_>) -> Level {
    match input.u8() % 4 {
        0 => Level::OFF,
        1 => Level::fixed(input.u8() as f32 / 64.0),
        2 => {
            let lo = input.u8() as f32 / 64.0;
            Level::range(lo, lo + input.u8() as f32 / 64.0)
        }
        _ => Level {
            lo: input.f32(),
            hi: input.f32(),
        },
    }
}

fn world(input: &mut Input<'_>) -> World {
    let translational_diffusion = level(input);
    let rotational_diffusion = level(input);
    let speed_spread = match input.u8() % 3 {
        0 => Level::fixed(input.u8() as f32 / 256.0),
        _ => level(input),
    };
    let drift = match input.u8() % 3 {
        0 => Drift::Fixed {
            x: input.f32(),
            y: input.f32(),
        },
        1 => Drift::Random {
            speed: level(input),
        },
        _ => Drift::default(),
    };
    let tracking_noise = level(input);
    let heading_noise = level(input);
    let latency = Latency {
        lo: input.upto(10) as u32,
        hi: input.upto(10) as u32,
    };
    World {
        translational_diffusion,
        rotational_diffusion,
        speed_spread,
        drift,
        tracking_noise,
        heading_noise,
        latency,
    }
}

/// `World::validate`'s rules, written out again from its docs.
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

type Frame = (Vec<u32>, Vec<u32>, Vec<u32>, Vec<bool>);

fn frame_of(x: &[f32], y: &[f32], phi: &[f32], absorbed: &[bool]) -> Frame {
    let bits = |s: &[f32]| s.iter().map(|v| v.to_bits()).collect();
    (bits(x), bits(y), bits(phi), absorbed.to_vec())
}

fn frame(s: &State) -> Frame {
    frame_of(s.x(), s.y(), s.phi(), s.absorbed())
}

fn within(l: Level, v: f32) -> bool {
    if l.lo < l.hi {
        v >= l.lo && v <= l.hi
    } else {
        v == l.lo
    }
}

fuzz_target!(|data: &[u8]| {
    let mut input = Input::new(data);
    let presets = [Preset::Env0, Preset::Env2, Preset::Env3, Preset::Env3Harsh];
    let preset = presets[input.u8() as usize % presets.len()];
    let n = 1 + input.upto(24);
    let mut config = EnvConfig::preset(preset, n);
    if input.u8() & 1 == 0 {
        config.world = world(&mut input);
    }
    if input.u8() % 8 == 0 {
        config.params = input.params();
    }
    let w = config.world;
    assert_eq!(
        w.validate().is_ok(),
        valid(&w),
        "validate disagrees on {w:?}"
    );
    if let Err(e) = w.validate() {
        let _ = e.to_string();
    }
    let mut env = match SwarmEnv::new(config) {
        Ok(env) => {
            assert!(config.validate().is_ok() && valid(&w));
            env
        }
        Err(e) => {
            assert!(config.validate().is_err());
            let _ = e.to_string();
            return;
        }
    };
    // The paper's environment, stepped in lockstep when every effect is off.
    let mut ideal = {
        let mut c = config;
        c.world = World::OFF;
        SwarmEnv::new(c).expect("the same config without a world")
    };
    let lockstep = w.is_off();
    let mut obs = vec![0.0f32; config.obs_len()];
    let mut history: Vec<Frame> = Vec::new();
    let mut running = false;
    let mut ops = 0;
    while !input.is_empty() && ops < 400 {
        ops += 1;
        let before = env.clone();
        match input.u8() % 6 {
            0 => {
                let seed = (input.u8() & 1 == 0).then(|| input.u64());
                let r = env.reset(seed);
                if lockstep {
                    assert_eq!(r, ideal.reset(seed));
                }
                match r {
                    Ok(_) => {
                        running = true;
                        history = vec![frame(env.state())];
                        let c = *env.world().conditions();
                        assert!(within(w.translational_diffusion, c.translational_diffusion));
                        assert!(within(w.rotational_diffusion, c.rotational_diffusion));
                        assert!(within(w.speed_spread, c.speed_spread));
                        assert!(within(w.tracking_noise, c.tracking_noise));
                        assert!(within(w.heading_noise, c.heading_noise));
                        assert!(c.latency >= w.latency.lo && c.latency <= w.latency.hi);
                        assert!(c.drift.0.is_finite() && c.drift.1.is_finite());
                        let d = c.speed_spread;
                        assert_eq!(env.world().speeds().len(), n);
                        for &s in env.world().speeds() {
                            assert!(s >= 1.0 - d && s <= 1.0 + d, "speed {s}, spread {d}");
                        }
                        if let Some(s) = seed {
                            let mut again = before.clone();
                            again.reset(Some(s)).expect("same seed, same config");
                            assert_eq!(again, env, "seed {s} is not reproducible");
                        }
                    }
                    Err(e) => {
                        assert_eq!(env, before, "failed reset changed the env: {e}");
                        assert!(matches!(
                            e,
                            SimError::TargetUnplaceable(_) | SimError::TargetContainsSwimmer(_)
                        ));
                    }
                }
            }
            1 => {
                assert_eq!(env.observe(&mut obs), Ok(obs.len()));
                if lockstep {
                    let mut want = vec![0.0f32; obs.len()];
                    ideal.observe(&mut want).unwrap();
                    let bits = |o: &[f32]| o.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&obs), bits(&want));
                }
            }
            _ => {
                let theta_m = if input.u8() % 16 == 0 {
                    input.f32()
                } else {
                    input.finite_f32()
                };
                let r = env.step(theta_m);
                if lockstep {
                    // Debug strings: a NaN action's error is not equal to itself.
                    assert_eq!(format!("{r:?}"), format!("{:?}", ideal.step(theta_m)));
                    assert!(swarmnav_fuzz::same_bits(env.state(), ideal.state()));
                }
                match r {
                    Ok(r) => {
                        assert!(running);
                        assert_state_sane(env.state());
                        history.push(frame(env.state()));
                        if r.terminated || r.truncated {
                            running = false;
                        }
                    }
                    Err(e) => {
                        assert_eq!(env, before, "failed step changed the env: {e}");
                        if running {
                            assert!(
                                matches!(
                                    e,
                                    SimError::NonFiniteAction(_) | SimError::OutOfRange { .. }
                                ),
                                "{e}"
                            );
                        } else {
                            assert_eq!(e, SimError::EpisodeOver);
                        }
                    }
                }
            }
        }
        if history.is_empty() {
            continue;
        }
        // The camera.
        let v = env.camera_view();
        assert_eq!(v.len(), Ok(n));
        assert_eq!(v.target, env.state().target);
        for &p in v.phi {
            assert!(p > -PI && p <= PI, "camera phi {p}");
        }
        for &x in v.x.iter().chain(v.y) {
            assert!(x.is_finite(), "camera position {x}");
        }
        let c = env.world().conditions();
        if c.tracking_noise == 0.0 && c.heading_noise == 0.0 {
            let t = history.len() - 1;
            let shown = &history[t.saturating_sub(c.latency as usize)];
            assert_eq!(&frame_of(v.x, v.y, v.phi, v.absorbed), shown, "latency");
        }
    }
});
