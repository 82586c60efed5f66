//! The paper's environments under arbitrary configurations and arbitrary
//! sequences of `reset` (with and without seed), `step`, `step_state`,
//! `observe` and `set_target_half_width`.
//!
//! Checks: no panic; `SwarmEnv::new` succeeds exactly when the configuration
//! validates; every failed call leaves the environment unchanged; a successful
//! reset gives step 0, nothing absorbed, orientations in `(-pi, pi]`, a valid
//! target with no swimmer inside and (for random targets) inside the drawing
//! square and radius range; the same seed gives the same episode; `step`
//! refuses to run before a reset or after the episode ended; `observe` writes
//! exactly `obs_len` values, and the observation `reset` and `step` return has
//! its bits.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sim::{EnvConfig, Preset, SimError, SwarmEnv, TargetRule};
use swarmnav_fuzz::{assert_state_sane, check_encodings, Input};

fuzz_target!(|data: &[u8]| {
    let mut input = Input::new(data);
    let preset = Preset::ALL[input.u8() as usize % Preset::ALL.len()];
    let mode = input.u8();
    let swimmers = if mode & 0x07 == 0 {
        input.upto(70)
    } else {
        1 + input.upto(24)
    };
    let mut config = EnvConfig::preset(preset, swimmers);
    if mode & 0x08 != 0 {
        config.params = input.params();
    }
    if mode & 0x10 != 0 {
        config.target = if input.u8() & 1 == 0 {
            TargetRule::Fixed(input.target())
        } else {
            TargetRule::Random {
                half_width: input.f32(),
                r_min: input.f32(),
                r_max: input.f32(),
            }
        };
    }
    let mut env = match SwarmEnv::new(config) {
        Ok(env) => {
            assert!(
                config.validate().is_ok(),
                "SwarmEnv::new accepted {config:?}"
            );
            env
        }
        Err(e) => {
            assert!(
                config.validate().is_err(),
                "SwarmEnv::new rejected {config:?}: {e}"
            );
            let _ = e.to_string();
            return;
        }
    };
    let obs_len = config.obs_len();
    // Whether an episode is running, as the caller can know it.
    let mut running = false;
    let mut ops = 0;
    while !input.is_empty() && ops < 600 {
        ops += 1;
        let before = env.clone();
        match input.u8() % 8 {
            0 | 1 => {
                let seed = if input.u8() & 1 == 0 {
                    Some(input.u64())
                } else {
                    None
                };
                match env.reset(seed) {
                    Ok(first) => {
                        running = true;
                        check_reset(&env);
                        check_observation(&env, &first);
                        if let Some(s) = seed {
                            let mut again = before.clone();
                            again.reset(Some(s)).expect("same seed, same config");
                            assert_eq!(again.state(), env.state(), "seed {s} is not reproducible");
                        }
                    }
                    Err(e) => {
                        assert_eq!(env, before, "failed reset changed the env: {e}");
                        assert!(
                            matches!(
                                e,
                                SimError::TargetUnplaceable(_) | SimError::TargetContainsSwimmer(_)
                            ),
                            "unexpected reset error {e}"
                        );
                        let _ = e.to_string();
                    }
                }
            }
            2 => {
                let d = input.f32();
                let r = env.set_target_half_width(d);
                let random = matches!(env.config().target, TargetRule::Random { .. });
                match r {
                    Ok(()) => {
                        assert!(random && d.is_finite() && d >= 0.0);
                        assert!(
                            env.config().validate().is_ok(),
                            "half width {d} made the config invalid"
                        );
                    }
                    Err(e) => {
                        assert_eq!(env, before);
                        let _ = e.to_string();
                    }
                }
            }
            3 => {
                let mut buf = [f32::NAN; swarmnav_fuzz::BUF];
                let len = input.upto(buf.len());
                match env.observe(&mut buf[..len]) {
                    Ok(k) => assert_eq!(k, obs_len),
                    Err(e) => {
                        assert!(len < obs_len, "observe failed with room: {e}");
                        assert!(matches!(e, SimError::Obs(_)));
                    }
                }
            }
            _ => {
                let theta_m = if input.u8().is_multiple_of(8) {
                    input.f32()
                } else {
                    input.finite_f32()
                };
                // Every other step without the observation (the trainer's path):
                // the same state either way (unit-tested in sim).
                let stepped = if ops % 2 == 0 {
                    env.step(theta_m).map(|r| {
                        check_observation(&env, &r.observation);
                        (r.terminated, r.truncated)
                    })
                } else {
                    env.step_state(theta_m).map(|r| (r.terminated, r.truncated))
                };
                match stepped {
                    Ok((terminated, truncated)) => {
                        assert!(running, "step ran without an episode");
                        assert!(theta_m.is_finite());
                        assert_state_sane(env.state());
                        if terminated || truncated {
                            running = false;
                        }
                    }
                    Err(e) => {
                        assert_eq!(env, before, "failed step changed the env: {e}");
                        if !running {
                            assert_eq!(e, SimError::EpisodeOver);
                        } else {
                            assert!(
                                matches!(
                                    e,
                                    SimError::NonFiniteAction(_) | SimError::OutOfRange { .. }
                                ),
                                "{e}"
                            );
                        }
                    }
                }
            }
        }
    }
    let s = env.state();
    check_encodings(&s.view(), Some(s.len()), swarmnav_fuzz::BUF);
});

/// The observation `reset` or `step` returned is what `observe` writes.
fn check_observation(env: &SwarmEnv, obs: &sim::Observation) {
    let mut buf = [f32::NAN; swarmnav_fuzz::BUF];
    let len = env
        .observe(&mut buf)
        .expect("observe after a successful step");
    assert_eq!(obs.len(), len);
    let same = obs
        .iter()
        .zip(&buf[..len])
        .all(|(a, b)| a.to_bits() == b.to_bits());
    assert!(same, "the returned observation differs from observe's");
}

/// The state right after a successful reset.
fn check_reset(env: &SwarmEnv) {
    let s = env.state();
    assert_state_sane(s);
    assert_eq!(s.steps, 0);
    assert_eq!(s.absorbed_count(), 0);
    assert_eq!(s.len(), env.config().swimmers);
    let t = s.target;
    for i in 0..s.len() {
        assert!(
            !t.contains(s.x()[i], s.y()[i]),
            "swimmer {i} starts inside the target"
        );
    }
    match env.config().target {
        TargetRule::Fixed(fixed) => assert_eq!(t, fixed),
        // On a map the target comes from the map's region (checked by `sim_maps`).
        TargetRule::Random { .. } if env.config().map.is_some() => {}
        TargetRule::Random {
            half_width,
            r_min,
            r_max,
        } => {
            assert!(
                t.x.abs() <= half_width && t.y.abs() <= half_width,
                "{t:?} outside {half_width}"
            );
            assert!(
                t.r >= r_min && t.r <= r_max,
                "{t:?} radius outside [{r_min}, {r_max}]"
            );
        }
    }
}
