//! The controller's forward pass under any input: policies built from a seeded
//! generator with fuzzer-chosen sizes, scales and corruptions (NaN weights,
//! negative variances, wrong lengths), and raw swarm states with NaN, infinity,
//! mismatched slice lengths, N = 0 and N > 64; through `PolicyRef`, the
//! fixed-size `Policy`, the `Baseline` and the C ABI.
//!
//! Checks: no panic; every `Action` has a finite `theta_m` in `(-pi, pi]`, and
//! a failed one is `SAFE_THETA_M`; `PolicyRef::new` succeeds exactly when the
//! arrays are usable; `Status::Ok` only for a state the policy can answer; the
//! raw-state, encoded-observation, fixed-size and C paths give the same bits.
#![no_main]

use controller::ffi::{
    swarmnav_baseline, swarmnav_policy_act, swarmnav_policy_check, SwarmnavPolicy, SwarmnavState,
};
use controller::sim::obs::{Encoding, SwarmView};
use controller::sim::{Target, MAX_SWIMMERS};
use controller::{
    Action, Baseline, OwnedPolicy, Policy, Status, MAX_HIDDEN, MAX_OBS, SAFE_THETA_M,
};
use libfuzzer_sys::fuzz_target;
use swarmnav_fuzz::{in_angle_range, Input};

/// Weight scales: near-zero, typical, saturating, absurd.
const SCALES: [f32; 6] = [0.0, 0.01, 0.5, 2.0, 100.0, 1.0e30];

/// A deterministic stream of weights in `(-scale, scale)`.
struct Gen(u64);

impl Gen {
    fn next(&mut self, scale: f32) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let u = (self.0 >> 40) as f32 / (1u64 << 24) as f32; // [0, 1)
        (2.0 * u - 1.0) * scale
    }
    fn vec(&mut self, len: usize, scale: f32) -> Vec<f32> {
        (0..len).map(|_| self.next(scale)).collect()
    }
}

fn check_action(a: Action, what: &str) {
    assert!(
        a.theta_m.is_finite() && in_angle_range(a.theta_m),
        "{what}: theta_m {} ({:?})",
        a.theta_m,
        a.status
    );
    if !a.is_ok() {
        assert_eq!(
            a.theta_m.to_bits(),
            SAFE_THETA_M.to_bits(),
            "{what}: failed action must be safe"
        );
    }
    assert_eq!(Status::from_code(a.status as u8), Some(a.status));
    let _ = a.status.to_string();
}

/// Whether the controller can answer `view` at all (independent of a policy).
fn answerable(view: &SwarmView<'_>) -> bool {
    let n = view.x.len();
    let t = view.target;
    n > 0
        && view.y.len() == n
        && view.phi.len() == n
        && view.absorbed.len() == n
        && t.x.is_finite()
        && t.y.is_finite()
        && t.r.is_finite()
        && t.r > 0.0
        && view
            .x
            .iter()
            .chain(view.y)
            .chain(view.phi)
            .all(|v| v.is_finite())
}

fuzz_target!(|data: &[u8]| {
    let mut input = Input::new(data);

    // The policy.
    let encoding = Encoding::ALL[input.u8() as usize % Encoding::ALL.len()];
    let sizes = input.u8();
    let swimmers = if sizes & 0x80 != 0 {
        input.upto(70)
    } else {
        1 + input.upto(8)
    };
    let hidden = if sizes & 0x40 != 0 {
        input.upto(70)
    } else {
        [1, 2, 3, 4, 5, 7, 8, 64][input.upto(7)]
    };
    let mut gen = Gen(input.u64());
    let scale = SCALES[input.upto(SCALES.len() - 1)];
    let obs = encoding.len(swimmers);
    let h = hidden;
    // Fields in the order drawn (a struct literal evaluates in written order).
    let mut owned = OwnedPolicy {
        encoding,
        swimmers,
        hidden,
        w1: gen.vec(h * obs, scale),
        b1: gen.vec(h, scale),
        w2: gen.vec(h * h, scale),
        b2: gen.vec(h, scale),
        w3: gen.vec(h, scale),
        obs_mean: gen.vec(obs, 50.0),
        obs_var: gen.vec(obs, 100.0).into_iter().map(f32::abs).collect(),
        b3: gen.next(scale),
    };
    // Corruptions: a value replaced (NaN, inf, negative variance...) or an
    // array one too short or too long.
    for _ in 0..input.upto(2) {
        let which = input.upto(7);
        let a = match which {
            0 => &mut owned.w1,
            1 => &mut owned.b1,
            2 => &mut owned.w2,
            3 => &mut owned.b2,
            4 => &mut owned.w3,
            5 => &mut owned.obs_mean,
            6 => &mut owned.obs_var,
            _ => {
                owned.b3 = input.f32();
                continue;
            }
        };
        match input.u8() % 4 {
            0 if !a.is_empty() => {
                a.pop();
            }
            1 => {
                a.push(0.0);
            }
            _ if !a.is_empty() => {
                let i = input.u16() as usize % a.len();
                a[i] = input.f32();
            }
            _ => {}
        }
    }
    let OwnedPolicy {
        ref w1,
        ref b1,
        ref w2,
        ref b2,
        ref w3,
        b3,
        ref obs_mean,
        ref obs_var,
        ..
    } = owned;
    let arrays = [w1, b1, w2, b2, w3, obs_mean, obs_var];
    let expected = [h * obs, h, h * h, h, h, obs, obs];
    let lengths_ok = arrays.iter().zip(expected).all(|(a, n)| a.len() == n);
    let usable = (1..=MAX_SWIMMERS).contains(&swimmers)
        && (1..=MAX_HIDDEN).contains(&hidden)
        && lengths_ok
        && arrays.iter().copied().flatten().all(|v| v.is_finite())
        && b3.is_finite()
        && obs_var.iter().all(|&v| v >= 0.0);
    let policy = match owned.as_ref() {
        Ok(p) => {
            assert!(usable, "PolicyRef::new accepted unusable arrays");
            assert_eq!(p.obs_len(), obs);
            Some(p)
        }
        Err(e) => {
            assert!(!usable, "PolicyRef::new rejected usable arrays: {e}");
            let _ = e.to_string();
            None
        }
    };

    // The raw swarm state.
    let mode = input.u8();
    let n = if mode & 0x03 == 0 {
        input.upto(70)
    } else {
        swimmers.clamp(1, MAX_SWIMMERS)
    };
    let lens = if mode & 0x0c == 0 {
        [
            input.upto(70),
            input.upto(70),
            input.upto(70),
            input.upto(70),
        ]
    } else {
        [n; 4]
    };
    let wild = mode & 0x30 == 0;
    let val = |input: &mut Input<'_>| {
        if wild {
            input.f32()
        } else {
            input.finite_f32()
        }
    };
    let x: Vec<f32> = (0..lens[0]).map(|_| val(&mut input)).collect();
    let y: Vec<f32> = (0..lens[1]).map(|_| val(&mut input)).collect();
    let phi: Vec<f32> = (0..lens[2]).map(|_| val(&mut input)).collect();
    let absorbed: Vec<bool> = (0..lens[3]).map(|_| input.u8() & 1 == 1).collect();
    let target = if mode & 0x40 != 0 {
        input.target()
    } else {
        Target {
            x: val(&mut input),
            y: val(&mut input),
            r: 5.0,
        }
    };
    let view = SwarmView {
        x: &x,
        y: &y,
        phi: &phi,
        absorbed: &absorbed,
        target,
    };
    let ok_view = answerable(&view);

    let baseline = Baseline::default().act_view(&view);
    check_action(baseline, "baseline");
    if baseline.is_ok() {
        assert!(ok_view, "baseline answered an unanswerable state");
    }

    let mut ffi_state = SwarmnavState {
        x: x.as_ptr(),
        y: y.as_ptr(),
        phi: phi.as_ptr(),
        absorbed: core::ptr::null(),
        n: 0,
        target_x: target.x,
        target_y: target.y,
        target_r: target.r,
    };
    let flags: Vec<u8> = absorbed
        .iter()
        .map(|&a| a as u8 * (1 + input.u8() % 255))
        .collect();
    ffi_state.absorbed = flags.as_ptr();
    // The C caller's contract: n values behind every pointer.
    ffi_state.n = *lens.iter().min().unwrap_or(&0);
    let null_mask = input.u8();
    if null_mask & 0x1f == 1 {
        ffi_state.x = core::ptr::null();
    }
    let mut theta = f32::NAN;
    // SAFETY: every pointer is null or points to at least `n` values.
    let code = unsafe { swarmnav_baseline(&ffi_state, &mut theta) };
    check_action(
        Action {
            theta_m: theta,
            status: Status::from_code(code).expect("known status code"),
        },
        "ffi baseline",
    );

    let Some(p) = policy else { return };
    let a = p.act_view(&view);
    check_action(a, "policy");
    if a.is_ok() {
        assert!(
            ok_view && view.x.len() == swimmers,
            "policy answered an unanswerable state"
        );
        // The same bits through the encoded observation, once turned out of the
        // encoding's frame (the identity for every encoding but `ego`).
        let mut o = [0.0f32; MAX_OBS];
        let len =
            controller::sim::obs::encode(encoding, &view, &mut o).expect("answerable view encodes");
        let b = p.act_obs(&o[..len]);
        let b_theta = controller::sim::obs::field_angle(encoding, &view, b.theta_m);
        assert_eq!(
            (b_theta.to_bits(), b.status),
            (a.theta_m.to_bits(), a.status)
        );
    } else if ok_view && view.x.len() == swimmers {
        // A well-formed state fails only through overflow in the network.
        assert!(
            matches!(
                a.status,
                Status::NonFiniteObservation | Status::NonFiniteOutput
            ),
            "well-formed state failed with {:?}",
            a.status
        );
    }

    // Arbitrary encoded observations, any length.
    let olen = if input.u8() & 1 == 0 {
        obs
    } else {
        input.upto(MAX_OBS + 4)
    };
    let o: Vec<f32> = (0..olen).map(|_| input.f32()).collect();
    check_action(p.act_obs(&o), "act_obs");
    if let Some(m) = p.mean(&o) {
        assert!(m.is_finite());
    }

    // The C ABI on the same arrays (lengths are right here: the policy built).
    let ffi_policy = SwarmnavPolicy {
        encoding: encoding as u32,
        swimmers: swimmers as u32,
        hidden: hidden as u32,
        w1: w1.as_ptr(),
        b1: b1.as_ptr(),
        w2: w2.as_ptr(),
        b2: b2.as_ptr(),
        w3: w3.as_ptr(),
        b3,
        obs_mean: obs_mean.as_ptr(),
        obs_var: obs_var.as_ptr(),
    };
    // SAFETY: the arrays have the lengths the policy's sizes imply.
    assert_eq!(
        unsafe { swarmnav_policy_check(&ffi_policy) },
        Status::Ok as u8
    );
    let mut theta = f32::NAN;
    let st = SwarmnavState {
        n: view.x.len(),
        ..ffi_state
    };
    if ffi_state.n == view.x.len() && !ffi_state.x.is_null() {
        // SAFETY: as above; n is the common length of every swarm array.
        let code = unsafe { swarmnav_policy_act(&ffi_policy, &st, &mut theta) };
        let c = Action {
            theta_m: theta,
            status: Status::from_code(code).expect("known status code"),
        };
        check_action(c, "ffi policy");
        if lens.iter().all(|&l| l == view.x.len()) {
            // The same answer; a failure may be named differently (the C ABI
            // checks N > 64 before the policy's size).
            assert_eq!(
                c.is_ok(),
                a.is_ok(),
                "C ABI {:?} vs {:?}",
                c.status,
                a.status
            );
            if a.is_ok() {
                assert_eq!(c.theta_m.to_bits(), a.theta_m.to_bits(), "C ABI differs");
            }
        }
    }

    // The fixed-size policy over the same weights, when the sizes fit one of
    // the monomorphised shapes.
    if hidden == 4 && obs == 15 {
        let mut fixed = Policy::<15, 4> {
            encoding,
            swimmers,
            obs_mean: [0.0; 15],
            obs_var: [0.0; 15],
            w1: [[0.0; 4]; 15],
            b1: [0.0; 4],
            w2: [[0.0; 4]; 4],
            b2: [0.0; 4],
            w3: [0.0; 4],
            b3,
        };
        fixed.obs_mean.copy_from_slice(obs_mean);
        fixed.obs_var.copy_from_slice(obs_var);
        fixed.w1.as_flattened_mut().copy_from_slice(w1);
        fixed.w2.as_flattened_mut().copy_from_slice(w2);
        fixed.b1.copy_from_slice(b1);
        fixed.b2.copy_from_slice(b2);
        fixed.w3.copy_from_slice(w3);
        let f = fixed.act_view(&view);
        assert_eq!(
            (f.theta_m.to_bits(), f.status),
            (a.theta_m.to_bits(), a.status),
            "Policy<15, 4> differs"
        );
        // Unchecked weights (NaN, infinity) in the fixed-size type: still a
        // finite answer or a status.
        let i = input.upto(14);
        fixed.w1[i][input.upto(3)] = input.f32();
        fixed.obs_var[i] = input.f32();
        fixed.b3 = input.f32();
        check_action(fixed.act_view(&view), "unchecked Policy<15, 4>");
    }
});
