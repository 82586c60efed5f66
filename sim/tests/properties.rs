//! Property tests: random swarms, targets, parameters and action sequences,
//! hostile values included. Nothing panics, errors leave the state untouched,
//! and every state value stays finite.

use proptest::prelude::*;
use sim::obs::{encode, Encoding};
use sim::{Params, SimError, State, Target};

fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -300.0f32..300.0,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => Just(f32::MAX),
        1 => Just(-1e30f32),
        1 => Just(0.0f32),
        1 => any::<f32>(),
    ]
}

fn swarm() -> impl Strategy<Value = (Vec<f32>, Vec<f32>, Vec<f32>)> {
    (1usize..=40).prop_flat_map(|n| {
        let coord = prop_oneof![8 => -60.0f32..60.0, 1 => Just(0.0f32), 1 => -1e30f32..1e30];
        (
            prop::collection::vec(coord.clone(), n),
            prop::collection::vec(coord, n),
            prop::collection::vec(-4.0f32..4.0, n),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn steps_never_panic_and_stay_finite(
        (x, y, phi) in swarm(),
        (tx, ty, tr) in (-100.0f32..100.0, -100.0f32..100.0, 0.1f32..30.0),
        actions in prop::collection::vec(any_f32(), 1..80),
    ) {
        let mut s = State::new(&x, &y, &phi, Target { x: tx, y: ty, r: tr }).unwrap();
        let p = Params::default();
        for a in actions {
            let before = s.clone();
            match s.step(&p, a) {
                Ok(_) => {
                    for v in s.x().iter().chain(s.y()).chain(s.phi()) {
                        prop_assert!(v.is_finite());
                    }
                    prop_assert!(s.phi().iter().all(|&v| v > -core::f32::consts::PI && v <= core::f32::consts::PI));
                }
                Err(e) => {
                    prop_assert!(!a.is_finite());
                    prop_assert!(matches!(e, SimError::NonFiniteAction(_)));
                    prop_assert_eq!(&s, &before);
                }
            }
            let mut out = [0.0f32; 3 * 64 + 4];
            for enc in Encoding::ALL {
                let len = encode(enc, &s.view(), &mut out).unwrap();
                prop_assert_eq!(len, enc.len(s.len()));
            }
        }
    }

    #[test]
    fn hostile_constructors_and_params_are_errors(
        x in any_f32(), y in any_f32(), phi in any_f32(),
        tx in any_f32(), ty in any_f32(), tr in any_f32(),
        speed in any_f32(), dt in any_f32(), cap in any_f32(),
    ) {
        let t = Target { x: tx, y: ty, r: tr };
        let built = State::new(&[x], &[y], &[phi], t);
        let valid_input = [x, y, phi, tx, ty, tr].iter().all(|v| v.is_finite()) && tr > 0.0;
        prop_assert_eq!(built.is_ok(), valid_input);
        let p = Params { speed, dt, rho_cap: cap, ..Params::default() };
        if let Ok(mut s) = built {
            let before = s.clone();
            if s.step(&p, 0.5).is_err() {
                prop_assert_eq!(&s, &before);
                prop_assert!(p.validate().is_err());
            }
        }
    }

    #[test]
    fn encoder_never_panics_on_any_buffer(
        n in 0usize..10, m in 0usize..10, buf in 0usize..40, v in any_f32(),
    ) {
        let x = vec![v; n];
        let y = vec![v; m];
        let phi = vec![v; n];
        let absorbed = vec![false; n];
        let view = sim::obs::SwarmView { x: &x, y: &y, phi: &phi, absorbed: &absorbed, target: Target { x: v, y: v, r: v } };
        let mut out = vec![0.0f32; buf];
        for enc in Encoding::ALL {
            let r = encode(enc, &view, &mut out);
            if n != m || n == 0 || buf < enc.len(n) {
                prop_assert!(r.is_err());
            } else {
                prop_assert_eq!(r, Ok(enc.len(n)));
            }
        }
    }
}
