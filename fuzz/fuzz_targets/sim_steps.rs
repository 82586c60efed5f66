//! Arbitrary swarm, target, parameters and action sequence through
//! `State::new` and `State::step`.
//!
//! Checks: no panic; `State::new` succeeds exactly when its inputs are valid;
//! a failed step leaves the state bit for bit unchanged and fails exactly when
//! the action or the parameters are invalid; after every successful step all
//! values are finite, orientations lie in `(-pi, pi]`, absorbed swimmers stay
//! put, the reward counts the newly absorbed swimmers and the end flags agree
//! with the state; every encoding has the right length and never writes past
//! it (or into a too-small buffer).
#![no_main]

use libfuzzer_sys::fuzz_target;
use sim::{SimError, State, MAX_SWIMMERS};
use swarmnav_fuzz::{assert_state_sane, check_encodings, same_bits, Input};

fuzz_target!(|data: &[u8]| {
    let mut input = Input::new(data);
    let mode = input.u8();
    // Mostly consistent lengths in 1..=64; sometimes independent lengths in
    // 0..=70 to reach the count and mismatch errors.
    let (nx, ny, nphi) = if mode & 0x0f == 0 {
        (input.upto(70), input.upto(70), input.upto(70))
    } else {
        let n = 1 + input.upto(MAX_SWIMMERS - 1);
        (n, n, n)
    };
    let finite_only = mode & 0x30 != 0;
    let draw = |input: &mut Input<'_>, k: usize| -> Vec<f32> {
        (0..k)
            .map(|_| {
                if finite_only {
                    input.finite_f32()
                } else {
                    input.f32()
                }
            })
            .collect()
    };
    let x = draw(&mut input, nx);
    let y = draw(&mut input, ny);
    let phi = draw(&mut input, nphi);
    let target = if mode & 0x40 == 0 {
        sim::Target {
            x: input.finite_f32(),
            y: input.finite_f32(),
            r: 1.0 + input.upto(40) as f32,
        }
    } else {
        input.target()
    };
    let params = input.params();

    // The encoders straight on the raw slices, NaN and mismatched lengths included.
    let na = if mode & 0x0f == 0 { input.upto(70) } else { nx };
    let absorbed: Vec<bool> = (0..na).map(|_| input.u8() & 1 == 1).collect();
    let raw = sim::obs::SwarmView {
        x: &x,
        y: &y,
        phi: &phi,
        absorbed: &absorbed,
        target,
    };
    let consistent = nx == ny && ny == nphi && nphi == na && nx > 0;
    check_encodings(
        &raw,
        consistent.then_some(nx),
        input.upto(swarmnav_fuzz::BUF),
    );

    let valid = nx == ny
        && ny == nphi
        && (1..=MAX_SWIMMERS).contains(&nx)
        && target.validate().is_ok()
        && x.iter().chain(&y).chain(&phi).all(|v| v.is_finite());
    let mut state = match State::new(&x, &y, &phi, target) {
        Ok(s) => {
            assert!(valid, "State::new accepted bad input");
            s
        }
        Err(e) => {
            assert!(!valid, "State::new rejected valid input: {e}");
            // The error's Display must not panic either.
            let _ = e.to_string();
            return;
        }
    };
    assert_state_sane(&state);
    assert_eq!(state.steps, 0);
    assert_eq!(state.absorbed_count(), 0);
    assert_eq!(state.x(), &x[..]);
    check_encodings(
        &state.view(),
        Some(state.len()),
        input.upto(swarmnav_fuzz::BUF),
    );

    let params_ok = params.validate().is_ok();
    let mut steps = 0;
    while !input.is_empty() && steps < 2000 {
        steps += 1;
        let theta_m = input.f32();
        let before = state.clone();
        match state.step(&params, theta_m) {
            Err(e) => {
                assert!(
                    same_bits(&state, &before),
                    "failed step changed the state: {e}"
                );
                // Valid inputs may still fail when the move would overflow f32.
                assert!(
                    !theta_m.is_finite() || !params_ok || matches!(e, SimError::OutOfRange { .. }),
                    "step rejected valid input: {e}"
                );
                if !theta_m.is_finite() {
                    assert!(matches!(e, SimError::NonFiniteAction(_)));
                }
                let _ = e.to_string();
            }
            Ok(r) => {
                assert!(theta_m.is_finite() && params_ok, "step accepted bad input");
                assert_state_sane(&state);
                assert_eq!(state.steps, before.steps + 1);
                let mut newly = 0;
                for i in 0..state.len() {
                    if before.absorbed()[i] {
                        assert!(state.absorbed()[i], "swimmer {i} was released");
                        assert_eq!(state.x()[i].to_bits(), before.x()[i].to_bits());
                        assert_eq!(state.y()[i].to_bits(), before.y()[i].to_bits());
                        assert_eq!(state.phi()[i].to_bits(), before.phi()[i].to_bits());
                    } else if state.absorbed()[i] {
                        newly += 1;
                        assert!(state.target.contains(state.x()[i], state.y()[i]));
                    }
                }
                assert_eq!(r.reward, newly);
                assert!(!(r.terminated && r.truncated));
                if state.absorbed_count() == state.len() {
                    assert!(r.terminated);
                }
                if r.truncated {
                    assert!(state.steps >= params.max_steps);
                }
                assert_eq!(state.is_over(&params), r.terminated || r.truncated);
            }
        }
        if steps % 16 == 1 {
            check_encodings(
                &state.view(),
                Some(state.len()),
                input.upto(swarmnav_fuzz::BUF),
            );
        }
    }
    check_encodings(&state.view(), Some(state.len()), swarmnav_fuzz::BUF);
});
