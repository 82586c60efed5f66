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
    fn rho_of_one_swimmer_has_the_bits_of_the_whole_swarm_sum(
        (x, y, phi) in swarm(),
        coeff in prop_oneof![4 => Just(2.0f32), 1 => 0.0f32..50.0],
        cap in prop_oneof![4 => Just(1.0f32), 1 => 0.0f32..=1.0],
    ) {
        let s = State::new(&x, &y, &phi, Target { x: 500.0, y: 0.0, r: 1.0 }).unwrap();
        let p = Params { hyd_coeff: coeff, rho_cap: cap, ..Params::default() };
        let mut all = vec![0.0f32; x.len()];
        s.rho(&p, &mut all);
        for (i, r) in all.iter().enumerate() {
            prop_assert_eq!(sim::rho_i(&x, &y, i, coeff, cap).to_bits(), r.to_bits());
        }
        prop_assert_eq!(sim::rho_i(&x, &y, x.len(), coeff, cap), 0.0);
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

/// Turns `(x, y)` by `alpha` about the origin (in f64, rounded once).
fn turn(alpha: f64, x: f32, y: f32) -> (f32, f32) {
    let (s, c) = alpha.sin_cos();
    let (x, y) = (x as f64, y as f64);
    ((c * x - s * y) as f32, (s * x + c * y) as f32)
}

/// Distance between two angles, on the circle.
fn angle_gap(a: f32, b: f32) -> f32 {
    let d = (a as f64 - b as f64).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d) as f32
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// The `ego` encoding is the same for a scene and the scene turned by any angle,
    /// and its frame turns with the scene; so does the swarm driven by any fixed
    /// rule of the `ego` observation: the model and the encoding are both invariant
    /// under rotations.
    #[test]
    fn ego_frame_turns_with_the_scene(
        pts in prop::collection::vec((-60.0f32..60.0, -60.0f32..60.0, any::<bool>()), 1..20),
        (tx, ty, tr) in (-100.0f32..100.0, -100.0f32..100.0, 1.0f32..20.0),
        alpha in -3.2f64..3.2,
        gain in -2.0f32..2.0,
    ) {
        use sim::obs::{field_angle, frame_bearing, SwarmView};
        let n = pts.len();
        let x: Vec<f32> = pts.iter().map(|p| p.0).collect();
        let y: Vec<f32> = pts.iter().map(|p| p.1).collect();
        let absorbed: Vec<bool> = pts.iter().map(|p| p.2).collect();
        let phi = vec![0.0f32; n];
        let turned: Vec<(f32, f32)> = x.iter().zip(&y).map(|(&a, &b)| turn(alpha, a, b)).collect();
        let (xr, yr): (Vec<f32>, Vec<f32>) = turned.into_iter().unzip();
        let (txr, tyr) = turn(alpha, tx, ty);
        let v = SwarmView { x: &x, y: &y, phi: &phi, absorbed: &absorbed, target: Target { x: tx, y: ty, r: tr } };
        let vr = SwarmView { x: &xr, y: &yr, phi: &phi, absorbed: &absorbed, target: Target { x: txr, y: tyr, r: tr } };

        // Rounding may swap which swimmer is nearest when two are almost equally
        // near, or blur the bearing of one sitting almost on the centre: skip those.
        let mut d: Vec<f32> = (0..n).filter(|&i| !absorbed[i])
            .map(|i| ((x[i] - tx).powi(2) + (y[i] - ty).powi(2)).sqrt()).collect();
        d.sort_by(f32::total_cmp);
        prop_assume!(d.first().is_none_or(|&d0| d0 > 0.5));
        prop_assume!(d.len() < 2 || d[1] - d[0] > 1e-2);

        let (mut o, mut or) = ([0.0f32; 64], [0.0f32; 64]);
        let len = encode(Encoding::Ego, &v, &mut o).unwrap();
        prop_assert_eq!(encode(Encoding::Ego, &vr, &mut or).unwrap(), len);
        prop_assert_eq!(len, 3 * n + 1);
        for k in 0..len {
            prop_assert!((o[k] - or[k]).abs() <= 1e-3, "value {}: {} vs {}", k, o[k], or[k]);
        }
        for i in 0..n {
            prop_assert_eq!(o[3 * i + 2], if absorbed[i] { 1.0 } else { 0.0 });
        }
        let shift = angle_gap(frame_bearing(&vr), frame_bearing(&v) + alpha as f32);
        prop_assert!(shift <= 1e-3, "frame turned by {} instead of {}", shift, alpha);

        // A few steps under the rule `a = gain * u_0 / 100`: the turned scene stays turned.
        let target = Target { x: tx, y: ty, r: tr };
        let target_r = Target { x: txr, y: tyr, r: tr };
        let mut s = State::new(&x, &y, &phi, target).unwrap();
        let mut sr = State::new(&xr, &yr, &phi, target_r).unwrap();
        let p = Params::default();
        for _ in 0..5 {
            let (a, ar) = {
                let (v, vr) = (s.view(), sr.view());
                encode(Encoding::Ego, &v, &mut o).unwrap();
                encode(Encoding::Ego, &vr, &mut or).unwrap();
                let a = (gain * o[0] / 100.0).clamp(-3.0, 3.0);
                let ar = (gain * or[0] / 100.0).clamp(-3.0, 3.0);
                (field_angle(Encoding::Ego, &v, a), field_angle(Encoding::Ego, &vr, ar))
            };
            if s.step(&p, a).is_err() || sr.step(&p, ar).is_err() {
                break;
            }
        }
        for i in 0..n {
            let (xe, ye) = turn(alpha, s.x()[i], s.y()[i]);
            // Skip swimmers whose absorption differs by a rounding at the rim.
            if s.absorbed()[i] == sr.absorbed()[i] {
                prop_assert!((xe - sr.x()[i]).abs() <= 1e-2 && (ye - sr.y()[i]).abs() <= 1e-2,
                    "swimmer {}: ({}, {}) vs ({}, {})", i, xe, ye, sr.x()[i], sr.y()[i]);
            }
        }
    }
}
