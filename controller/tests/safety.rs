//! Property tests: any input gives a finite `theta_m` in `(-pi, pi]`, the safe
//! value exactly when the status is not `Ok`, and the status that names the
//! problem. Never a panic.

#[path = "support/test_policy.rs"]
mod support;

use core::f32::consts::PI;

use controller::sim::obs::Encoding;
use controller::sim::Target;
use controller::{Action, Baseline, Controller, PolicyRef, Status, SAFE_THETA_M};
use proptest::prelude::*;
use support::test_policy;

/// Floats biased toward trouble: specials, extremes and ordinary values.
fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -150.0f32..150.0,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => Just(f32::MAX),
        1 => Just(f32::MIN),
        1 => Just(-0.0f32),
        1 => Just(f32::MIN_POSITIVE / 4.0),
        1 => proptest::num::f32::ANY,
    ]
}

fn sane_f32() -> impl Strategy<Value = f32> {
    -150.0f32..150.0
}

fn check_contract(a: Action) {
    assert!(a.theta_m.is_finite(), "{a:?}");
    assert!(a.theta_m > -PI && a.theta_m <= PI, "{a:?}");
    if !a.is_ok() {
        assert_eq!(a.theta_m.to_bits(), SAFE_THETA_M.to_bits(), "{a:?}");
    }
}

/// What the status must be for these inputs, given the policy's swarm size.
fn expected_status(
    x: &[f32],
    y: &[f32],
    phi: &[f32],
    ab: &[bool],
    t: Target,
    swimmers: Option<usize>,
) -> Option<Status> {
    let n = x.len();
    if y.len() != n || phi.len() != n || ab.len() != n {
        return Some(Status::LengthMismatch);
    }
    if n == 0 {
        return Some(Status::NoSwimmers);
    }
    if !(t.x.is_finite() && t.y.is_finite() && t.r.is_finite()) {
        return Some(Status::NonFiniteInput);
    }
    if t.r <= 0.0 {
        return Some(Status::InvalidTarget);
    }
    if !x.iter().chain(y).chain(phi).all(|v| v.is_finite()) {
        return Some(Status::NonFiniteInput);
    }
    if swimmers.is_some_and(|s| s != n) {
        return Some(Status::SwarmSizeMismatch);
    }
    None
}

fn policies() -> Vec<(controller::OwnedPolicy, usize)> {
    [
        (Encoding::FullBearing, 4),
        (Encoding::Full, 3),
        (Encoding::Mean, 4),
        (Encoding::MeanFree, 5),
        (Encoding::Positions, 2),
    ]
    .into_iter()
    .enumerate()
    .map(|(k, (e, n))| (test_policy(e, n, 64, 40 + k as u64), n))
    .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn wild_inputs_never_break_the_contract(
        n in 0usize..7,
        dy in 0usize..8,
        x in proptest::collection::vec(any_f32(), 0..7),
        y in proptest::collection::vec(any_f32(), 0..7),
        phi in proptest::collection::vec(any_f32(), 0..7),
        ab in proptest::collection::vec(any::<bool>(), 0..7),
        t in (any_f32(), any_f32(), any_f32()),
        same_len in any::<bool>(),
    ) {
        // Half of the cases have consistent lengths, so that deep paths run.
        let (x, y, phi, ab) = if same_len {
            let n = n.min(x.len()).min(y.len()).min(phi.len()).min(ab.len());
            (&x[..n], &y[..n], &phi[..n], &ab[..n])
        } else {
            (&x[..], &y[..y.len().min(dy)], &phi[..], &ab[..])
        };
        let target = Target { x: t.0, y: t.1, r: t.2 };
        for (tp, swimmers) in policies() {
            let p = PolicyRef::new(tp.parts()).unwrap();
            let a = p.act(x, y, phi, ab, target);
            check_contract(a);
            match expected_status(x, y, phi, ab, target, Some(swimmers)) {
                Some(s) => prop_assert_eq!(a.status, s),
                None => prop_assert!(a.status == Status::Ok || a.status == Status::NonFiniteObservation, "{:?}", a),
            }
        }
        let b = Baseline::default().act(x, y, phi, ab, target);
        check_contract(b);
        match expected_status(x, y, phi, ab, target, None) {
            Some(s) => prop_assert_eq!(b.status, s),
            None => prop_assert!(b.status == Status::Ok || b.status == Status::NonFiniteObservation, "{:?}", b),
        }
    }

    #[test]
    fn sane_inputs_are_answered(
        xs in proptest::collection::vec((sane_f32(), sane_f32(), -PI..PI, any::<bool>()), 4),
        t in (sane_f32(), sane_f32(), 0.1f32..30.0),
    ) {
        let x: Vec<f32> = xs.iter().map(|s| s.0).collect();
        let y: Vec<f32> = xs.iter().map(|s| s.1).collect();
        let phi: Vec<f32> = xs.iter().map(|s| s.2).collect();
        let ab: Vec<bool> = xs.iter().map(|s| s.3).collect();
        let target = Target { x: t.0, y: t.1, r: t.2 };
        let tp = test_policy(Encoding::FullBearing, 4, 64, 7);
        let a = PolicyRef::new(tp.parts()).unwrap().act(&x, &y, &phi, &ab, target);
        prop_assert_eq!(a.status, Status::Ok);
        check_contract(a);
        let b = Baseline::default().act(&x, &y, &phi, &ab, target);
        prop_assert_eq!(b.status, Status::Ok);
        check_contract(b);
    }

    #[test]
    fn huge_swarms_and_huge_values_are_defined(
        n in 60usize..70,
        v in prop_oneof![Just(f32::MAX), Just(-f32::MAX), Just(1e30f32), Just(3.0f32)],
    ) {
        let xs = vec![v; n];
        let zs = vec![0.0f32; n];
        let ab = vec![false; n];
        let target = Target { x: 1.0, y: 2.0, r: 3.0 };
        check_contract(Baseline::default().act(&xs, &zs, &zs, &ab, target));
        let tp = test_policy(Encoding::Full, 64, 64, 9);
        let a = PolicyRef::new(tp.parts()).unwrap().act(&xs, &xs, &zs, &ab, target);
        check_contract(a);
        prop_assert_eq!(a.status == Status::SwarmSizeMismatch, n != 64);
    }
}

#[test]
fn baseline_with_everyone_absorbed_is_ok() {
    let a = Baseline::default().act(
        &[0.0, 1.0],
        &[0.0, 0.0],
        &[0.0, 0.0],
        &[true, true],
        Target {
            x: 0.5,
            y: 0.0,
            r: 5.0,
        },
    );
    assert_eq!((a.status, a.theta_m), (Status::Ok, 0.0));
}

#[test]
fn baseline_compensates_the_hydrodynamic_deflection() {
    // Two swimmers 2 um apart: rho = min(1, 2 / 4) = 0.5 each. The nearer one
    // (index 1, at (2, 0)) must head straight at the target (2, 10): bearing
    // pi/2, so theta_m = pi/2 + 0.5 * pi/2.
    let a = Baseline::default().act(
        &[0.0, 2.0],
        &[0.0, 0.0],
        &[0.0, 0.0],
        &[false, false],
        Target {
            x: 2.0,
            y: 10.0,
            r: 1.0,
        },
    );
    assert_eq!(a.status, Status::Ok);
    assert!((a.theta_m - 0.75 * PI).abs() < 1e-6, "{}", a.theta_m);
    // The swimmer's own heading theta_m - rho pi/2 then points at the target.
    assert!(
        (a.theta_m - 0.5 * core::f32::consts::FRAC_PI_2 - core::f32::consts::FRAC_PI_2).abs()
            < 1e-6
    );
    // Absorbed swimmers are skipped: the far one is steered, bearing of (2, 10)
    // from (0, 0) is atan2(10, 2), rho still 0.5 (absorbed ones count).
    let b = Baseline::default().act(
        &[0.0, 2.0],
        &[0.0, 0.0],
        &[0.0, 0.0],
        &[false, true],
        Target {
            x: 2.0,
            y: 10.0,
            r: 1.0,
        },
    );
    assert!((b.theta_m - (libm::atan2f(10.0, 2.0) + 0.25 * PI)).abs() < 1e-6);
}
