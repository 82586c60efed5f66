//! The forward pass: against an independent f64 reference, bit for bit against
//! golden outputs recorded once, hand-computed edge cases, and the size checks.

// With `fast-math` the golden bits and the 1e-5 reference do not apply.
#![cfg_attr(feature = "fast-math", allow(dead_code, unused_imports))]

#[path = "support/test_policy.rs"]
mod support;

use core::f32::consts::PI;

use controller::sim::obs::Encoding;
use controller::sim::Target;
use controller::{
    Controller, Policy, PolicyError, PolicyParts, PolicyRef, Status, OBS_CLIP, SAFE_THETA_M,
};
use support::{test_policy, Lcg};

/// A random but plausible swarm: `n` swimmers within +-60 um, some absorbed.
fn random_state(rng: &mut Lcg, n: usize) -> support::RawState {
    let x = (0..n).map(|_| rng.range(-60.0, 60.0)).collect();
    let y = (0..n).map(|_| rng.range(-60.0, 60.0)).collect();
    let phi = (0..n).map(|_| rng.range(-PI, PI)).collect();
    let absorbed = (0..n).map(|_| rng.unit() < 0.2).collect();
    let target = Target {
        x: rng.range(-100.0, 100.0),
        y: rng.range(-100.0, 100.0),
        r: rng.range(5.0, 20.0),
    };
    (x, y, phi, absorbed, target)
}

/// Independent f64 encoding of `full`, `positions` and `full-bearing`.
fn encode_f64(e: Encoding, s: &support::RawState) -> Vec<f64> {
    let (x, y, phi, _, t) = s;
    let mut o: Vec<f64> = x
        .iter()
        .zip(y)
        .flat_map(|(&a, &b)| [a as f64, b as f64])
        .collect();
    if e != Encoding::Positions {
        o.extend(phi.iter().map(|&p| p as f64));
    }
    o.extend([t.x as f64, t.y as f64, t.r as f64]);
    if e == Encoding::FullBearing {
        let n = x.len() as f64;
        let mx = x.iter().map(|&v| v as f64).sum::<f64>() / n;
        let my = y.iter().map(|&v| v as f64).sum::<f64>() / n;
        o.push((t.y as f64 - my).atan2(t.x as f64 - mx));
    }
    o
}

/// Independent f64 forward pass: normalise, clip, two tanh layers, mean.
fn mean_f64(p: &controller::OwnedPolicy, obs: &[f64]) -> f64 {
    let h = p.hidden;
    let z: Vec<f64> = obs
        .iter()
        .zip(&p.obs_mean)
        .zip(&p.obs_var)
        .map(|((&o, &m), &v)| ((o - m as f64) / (v as f64 + 1e-8).sqrt()).clamp(-10.0, 10.0))
        .collect();
    // Input-major weights: w[j * h + i] from input j to unit i.
    let layer = |w: &[f32], b: &[f32], input: &[f64]| -> Vec<f64> {
        (0..h)
            .map(|i| {
                (input
                    .iter()
                    .enumerate()
                    .map(|(j, &x)| w[j * h + i] as f64 * x)
                    .sum::<f64>()
                    + b[i] as f64)
                    .tanh()
            })
            .collect()
    };
    let h1 = layer(&p.w1, &p.b1, &z);
    let h2 = layer(&p.w2, &p.b2, &h1);
    p.w3.iter()
        .zip(&h2)
        .map(|(&a, &b)| a as f64 * b)
        .sum::<f64>()
        + p.b3 as f64
}

#[cfg(not(feature = "fast-math"))]
#[test]
fn matches_an_independent_f64_reference() {
    let mut worst = 0.0f64;
    let mut clipped = 0;
    for (k, (e, n, h)) in [
        (Encoding::FullBearing, 16, 64),
        (Encoding::FullBearing, 25, 64),
        (Encoding::Full, 4, 64),
        (Encoding::Positions, 9, 64),
        // The widest networks the trainer makes (`trainer distill --hidden`).
        (Encoding::FullBearing, 16, 128),
        (Encoding::Full, 9, controller::MAX_HIDDEN),
        (Encoding::Positions, 4, 96),
    ]
    .into_iter()
    .enumerate()
    {
        let tp = test_policy(e, n, h, k as u64);
        let p = PolicyRef::new(tp.parts()).unwrap();
        let mut rng = Lcg(99 + k as u64);
        for _ in 0..300 {
            let s = random_state(&mut rng, n);
            let a = p.act(&s.0, &s.1, &s.2, &s.3, s.4);
            assert_eq!(a.status, Status::Ok);
            let m = mean_f64(&tp, &encode_f64(e, &s));
            let expect = m.clamp(-PI as f64, PI as f64);
            if expect.abs() >= PI as f64 {
                clipped += 1;
            }
            // Compare as directions: -pi and pi are the same angle.
            let mut d = (a.theta_m as f64 - expect).abs();
            d = d.min((d - 2.0 * PI as f64).abs());
            worst = worst.max(d);
            assert!(d < 1e-5, "theta_m {} vs f64 {expect}: {d}", a.theta_m);
        }
    }
    assert!(clipped > 0, "the test policies must exercise the clip");
    eprintln!("largest |theta_m - f64 reference| = {worst:e}");
}

#[test]
fn const_generic_policy_gives_the_same_bits_as_policy_ref() {
    let tp = test_policy(Encoding::FullBearing, 16, 64, 3);
    let p = PolicyRef::new(tp.parts()).unwrap();
    let rows =
        |v: &[f32], cols: usize| -> Vec<Vec<f32>> { v.chunks(cols).map(|c| c.to_vec()).collect() };
    let fixed: Box<Policy<52, 64>> = Box::new(Policy {
        encoding: tp.encoding,
        swimmers: 16,
        obs_mean: tp.obs_mean.clone().try_into().unwrap(),
        obs_var: tp.obs_var.clone().try_into().unwrap(),
        w1: rows(&tp.w1, 64)
            .into_iter()
            .map(|r| r.try_into().unwrap())
            .collect::<Vec<[f32; 64]>>()
            .try_into()
            .unwrap(),
        b1: tp.b1.clone().try_into().unwrap(),
        w2: rows(&tp.w2, 64)
            .into_iter()
            .map(|r| r.try_into().unwrap())
            .collect::<Vec<[f32; 64]>>()
            .try_into()
            .unwrap(),
        b2: tp.b2.clone().try_into().unwrap(),
        w3: tp.w3.clone().try_into().unwrap(),
        b3: tp.b3,
    });
    assert!(fixed.checked().is_ok());
    let mut rng = Lcg(5);
    for _ in 0..200 {
        let s = random_state(&mut rng, 16);
        let (a, b) = (
            p.act(&s.0, &s.1, &s.2, &s.3, s.4),
            fixed.act(&s.0, &s.1, &s.2, &s.3, s.4),
        );
        assert_eq!(
            (a.theta_m.to_bits(), a.status),
            (b.theta_m.to_bits(), b.status)
        );
    }
    // act_obs on sim's encoding is the same computation as act.
    let s = random_state(&mut rng, 16);
    let mut obs = [0.0f32; 52];
    let view = controller::sim::obs::SwarmView {
        x: &s.0,
        y: &s.1,
        phi: &s.2,
        absorbed: &s.3,
        target: s.4,
    };
    controller::sim::obs::encode(Encoding::FullBearing, &view, &mut obs).unwrap();
    assert_eq!(
        p.act_obs(&obs).theta_m.to_bits(),
        p.act_view(&view).theta_m.to_bits()
    );
    assert_eq!(p.act_obs(&obs[..51]).status, Status::LengthMismatch);
}

/// `theta_m` bits recorded once (2026-12-14) for the LCG test policies on LCG
/// states; they pin the arithmetic (summation order, libm tanhf/sqrtf, clip,
/// the -pi -> pi map) and the shared encoder. Regenerate only on a deliberate
/// change of the forward pass, with `CONTROLLER_PRINT_GOLDEN=1`.
const GOLDEN: &[(Encoding, usize, u64, &[u32])] = &[
    (Encoding::FullBearing, 16, 11, GOLDEN_FB16),
    (Encoding::FullBearing, 25, 12, GOLDEN_FB25),
    (Encoding::Full, 4, 13, GOLDEN_F4),
    (Encoding::Positions, 9, 14, GOLDEN_P9),
    (Encoding::Mean, 9, 15, GOLDEN_M9),
    (Encoding::MeanFree, 16, 16, GOLDEN_MF16),
];
const GOLDEN_FB16: &[u32] = &[
    0xc0412d5a, 0x40490fdb, 0x4028864c, 0x40463f0e, 0x40490fdb, 0x40490fdb, 0x40490fdb, 0xc048aad4,
    0xc031fe5e, 0xbf719510, 0x3fe5b377, 0x40490fdb, 0x40490fdb, 0x40490fdb, 0xbf1536a0, 0xbfba7c05,
];
const GOLDEN_FB25: &[u32] = &[
    0x40490fdb, 0xbef6aba0, 0x40490fdb, 0x40490fdb, 0x40490fdb, 0xc03a6311, 0x40490fdb, 0x40490fdb,
    0x40490fdb, 0x40490fdb, 0xbec39af2, 0x40490fdb, 0x3f697ac3, 0x3fac021f, 0x40490fdb, 0x3e366b40,
];
const GOLDEN_F4: &[u32] = &[
    0xbfb29f86, 0x40490fdb, 0xc001c3c9, 0x3f9fcf82, 0x3f210aab, 0x40490fdb, 0x40316ed8, 0xbfafcfc2,
    0x40490fdb, 0x3f65913e, 0x3fceb5b8, 0x3b8c6180, 0x40490fdb, 0x401fbd6b, 0x3fa4ac64, 0xbfe0d63a,
];
const GOLDEN_P9: &[u32] = &[
    0x40490fdb, 0x40490fdb, 0x40490fdb, 0x40490fdb, 0xbf2c412f, 0xc04844de, 0x40490fdb, 0xbf09e039,
    0xc036757c, 0x3fde47ac, 0xc042045e, 0x3da346f4, 0xbf23d9be, 0x40490fdb, 0x40490fdb, 0xc03980d9,
];
const GOLDEN_M9: &[u32] = &[
    0xc01b80a0, 0xbffadbd3, 0x3f94ccc4, 0x3ef56ff7, 0x40490fdb, 0xbe7ca540, 0x3f152fe6, 0xbd826e54,
    0xbf725b8c, 0x4002a0d3, 0xbfa62525, 0xc00eabce, 0x40490fdb, 0xbf2a7d4c, 0xbf1cefcc, 0x3f5fb1cd,
];
const GOLDEN_MF16: &[u32] = &[
    0x40490fdb, 0xc03d9810, 0xbf4472d9, 0x3fe0a6c8, 0x40490fdb, 0xbfd5a464, 0x40490fdb, 0x40490fdb,
    0x40490fdb, 0x40490fdb, 0x3f5146c5, 0xbf63d7f3, 0xbffd76c2, 0x3f300a8f, 0x40490fdb, 0x40490fdb,
];

#[cfg(not(feature = "fast-math"))]
#[test]
fn golden_outputs_bit_for_bit() {
    let print = std::env::var_os("CONTROLLER_PRINT_GOLDEN").is_some();
    for &(e, n, seed, expect) in GOLDEN {
        let tp = test_policy(e, n, 64, seed);
        let p = PolicyRef::new(tp.parts()).unwrap();
        let mut rng = Lcg(seed * 1000);
        let got: Vec<u32> = (0..16)
            .map(|_| {
                let s = random_state(&mut rng, n);
                let a = p.act(&s.0, &s.1, &s.2, &s.3, s.4);
                assert_eq!(a.status, Status::Ok);
                a.theta_m.to_bits()
            })
            .collect();
        if print {
            println!("{} {n}: {:#010x?}", e.name(), got);
        } else {
            assert_eq!(got, expect, "{} N={n}", e.name());
        }
    }
}

/// Hand-built one-unit policy on the `mean` encoding: theta_m =
/// w3 * tanh(tanh(z0) + 0) + b3 with z0 the normalised mean x.
fn tiny(mean_x: f32, var_x: f32, b3: f32) -> (Vec<f32>, Vec<f32>, f32) {
    let mut mean = vec![0.0f32; 6];
    let mut var = vec![1.0f32; 6];
    mean[0] = mean_x;
    var[0] = var_x;
    (mean, var, b3)
}

fn tiny_act(mean: &[f32], var: &[f32], b3: f32, w3: f32, x: f32) -> controller::Action {
    let w1 = [1.0f32, 0.0, 0.0, 0.0, 0.0, 0.0];
    let w3 = [w3];
    let p = PolicyRef::new(PolicyParts {
        encoding: Encoding::Mean,
        swimmers: 1,
        hidden: 1,
        w1: &w1,
        b1: &[0.0],
        w2: &[1.0],
        b2: &[0.0],
        w3: &w3,
        b3,
        obs_mean: mean,
        obs_var: var,
    })
    .unwrap();
    p.act(
        &[x],
        &[0.0],
        &[0.0],
        &[false],
        Target {
            x: 50.0,
            y: 0.0,
            r: 5.0,
        },
    )
}

#[test]
fn hand_computed_normalisation_and_clip() {
    // z0 = (3 - 1) / sqrt(4 + 1e-8) = 1 (1e-8 vanishes in f32).
    let (m, v, b3) = tiny(1.0, 4.0, 0.0);
    let a = tiny_act(&m, &v, b3, 1.0, 3.0);
    assert_eq!(a.theta_m, libm::tanhf(libm::tanhf(1.0)));
    // Far outside: z0 clips at OBS_CLIP.
    let a = tiny_act(&m, &v, b3, 1.0, 1.0e6);
    assert_eq!(a.theta_m, libm::tanhf(libm::tanhf(OBS_CLIP)));
    let a = tiny_act(&m, &v, b3, 1.0, -1.0e6);
    assert_eq!(a.theta_m, libm::tanhf(libm::tanhf(-OBS_CLIP)));
    // Output clip: a mean of 5 is pi; a mean of -5 is -pi, reported as pi.
    assert_eq!(tiny_act(&m, &v, 5.0, 0.0, 3.0).theta_m, PI);
    assert_eq!(tiny_act(&m, &v, -5.0, 0.0, 3.0).theta_m, PI);
    assert_eq!(tiny_act(&m, &v, -PI, 0.0, 3.0).theta_m, PI);
    assert_eq!(tiny_act(&m, &v, 3.0, 0.0, 3.0).theta_m, 3.0);
    assert_eq!(tiny_act(&m, &v, -3.0, 0.0, 3.0).theta_m, -3.0);
    // Zero variance: 1e-8 keeps the division finite; huge z clips.
    let (m, v, b3) = tiny(0.0, 0.0, 0.0);
    assert_eq!(
        tiny_act(&m, &v, b3, 1.0, 1.0).theta_m,
        libm::tanhf(libm::tanhf(OBS_CLIP))
    );
}

#[test]
fn corrupt_weights_give_a_status_not_nan() {
    // Weights so large the output overflows: inf - inf = NaN inside.
    let w1 = [1.0f32, 0.0, 0.0, 0.0, 0.0, 0.0];
    let (mean, var) = ([0.0f32; 6], [1.0f32; 6]);
    let w1 = [w1, w1].concat();
    let p = PolicyRef::new(PolicyParts {
        encoding: Encoding::Mean,
        swimmers: 1,
        hidden: 2,
        w1: &w1,
        b1: &[0.0, 0.0],
        w2: &[1.0, 0.0, 0.0, 1.0],
        b2: &[0.0, 0.0],
        w3: &[f32::MAX, -f32::MAX],
        b3: f32::MAX,
        obs_mean: &mean,
        obs_var: &var,
    })
    .unwrap();
    let a = p.act(
        &[1.0],
        &[0.0],
        &[0.0],
        &[false],
        Target {
            x: 50.0,
            y: 0.0,
            r: 5.0,
        },
    );
    assert!(a.theta_m.is_finite());
    let b = p.act(
        &[-1.0],
        &[0.0],
        &[0.0],
        &[false],
        Target {
            x: 50.0,
            y: 0.0,
            r: 5.0,
        },
    );
    assert!(b.theta_m.is_finite());
    // tanh(1) * MAX - tanh(1) * MAX + MAX is finite; the test is that nothing is NaN.
    for act in [a, b] {
        assert!(
            act.status == Status::Ok
                || (act.status == Status::NonFiniteOutput && act.theta_m == SAFE_THETA_M)
        );
    }
}

#[test]
fn construction_rejects_bad_arrays() {
    let tp = test_policy(Encoding::Full, 4, 8, 1);
    let ok = tp.parts();
    assert!(PolicyRef::new(ok).is_ok());
    let short = &tp.w1[..tp.w1.len() - 1];
    assert_eq!(
        PolicyRef::new(PolicyParts { w1: short, ..ok }).unwrap_err(),
        PolicyError::BadLength {
            array: "w1",
            expected: 8 * 15,
            got: 8 * 15 - 1
        }
    );
    assert!(matches!(
        PolicyRef::new(PolicyParts { hidden: 0, ..ok }),
        Err(PolicyError::BadHidden { hidden: 0 })
    ));
    let too_wide = test_policy(Encoding::Full, 4, controller::MAX_HIDDEN + 1, 1);
    assert!(matches!(
        PolicyRef::new(too_wide.parts()),
        Err(PolicyError::BadHidden { hidden: 129 })
    ));
    assert!(matches!(
        PolicyRef::new(PolicyParts { swimmers: 65, ..ok }),
        Err(PolicyError::BadSwimmerCount { swimmers: 65 })
    ));
    // The same arrays read as another encoding have the wrong size.
    assert!(matches!(
        PolicyRef::new(PolicyParts {
            encoding: Encoding::FullBearing,
            ..ok
        }),
        Err(PolicyError::BadLength { array: "w1", .. })
    ));
    let mut nan = tp.w2.clone();
    nan[17] = f32::NAN;
    assert_eq!(
        PolicyRef::new(PolicyParts { w2: &nan, ..ok }).unwrap_err(),
        PolicyError::NonFinite {
            array: "w2",
            index: 17
        }
    );
    assert_eq!(
        PolicyRef::new(PolicyParts {
            b3: f32::INFINITY,
            ..ok
        })
        .unwrap_err(),
        PolicyError::NonFinite {
            array: "b3",
            index: 0
        }
    );
    let mut neg = tp.obs_var.clone();
    neg[3] = -1.0;
    assert_eq!(
        PolicyRef::new(PolicyParts {
            obs_var: &neg,
            ..ok
        })
        .unwrap_err(),
        PolicyError::NegativeVariance { index: 3 }
    );
    let e = PolicyRef::new(PolicyParts {
        obs_var: &neg,
        ..ok
    })
    .unwrap_err();
    assert_eq!(e.to_string(), "`obs_var`[3] is negative");
}

#[test]
fn statuses_for_bad_states() {
    let tp = test_policy(Encoding::FullBearing, 4, 64, 2);
    let p = PolicyRef::new(tp.parts()).unwrap();
    let t = Target {
        x: 30.0,
        y: 0.0,
        r: 5.0,
    };
    let (x, y, phi, ab) = (
        [0.0f32, 6.0, 0.0, 6.0],
        [0.0f32, 0.0, 6.0, 6.0],
        [0.0f32; 4],
        [false; 4],
    );
    assert_eq!(p.act(&x, &y, &phi, &ab, t).status, Status::Ok);
    let cases = [
        (p.act(&x[..3], &y, &phi, &ab, t), Status::LengthMismatch),
        (p.act(&[], &[], &[], &[], t), Status::NoSwimmers),
        (
            p.act(&x[..3], &y[..3], &phi[..3], &ab[..3], t),
            Status::SwarmSizeMismatch,
        ),
        (
            p.act(&x, &y, &phi, &ab, Target { x: f32::NAN, ..t }),
            Status::NonFiniteInput,
        ),
        (
            p.act(&x, &y, &phi, &ab, Target { r: 0.0, ..t }),
            Status::InvalidTarget,
        ),
        (
            p.act(&x, &y, &phi, &ab, Target { r: -1.0, ..t }),
            Status::InvalidTarget,
        ),
        (
            p.act(&[0.0, f32::INFINITY, 0.0, 0.0], &y, &phi, &ab, t),
            Status::NonFiniteInput,
        ),
        (
            p.act(&x, &y, &[0.0, 0.0, f32::NAN, 0.0], &ab, t),
            Status::NonFiniteInput,
        ),
    ];
    for (i, (a, status)) in cases.into_iter().enumerate() {
        assert_eq!((a.status, a.theta_m), (status, SAFE_THETA_M), "case {i}");
    }
    // Huge but finite positions: the mean overflows to inf, the bearing stays
    // finite, the normalised inputs clip: a defined answer.
    let huge = p.act(
        &[f32::MAX; 4],
        &[f32::MAX; 4],
        &phi,
        &ab,
        Target {
            x: -f32::MAX,
            y: -f32::MAX,
            r: 1.0,
        },
    );
    assert_eq!(huge.status, Status::Ok);
    assert!(huge.theta_m.is_finite());
    // With the `mean` encoding that overflow is the observation itself.
    let tp = test_policy(Encoding::Mean, 2, 64, 2);
    let p = PolicyRef::new(tp.parts()).unwrap();
    let a = p.act(&[f32::MAX; 2], &[0.0; 2], &[0.0; 2], &[false; 2], t);
    assert_eq!(
        (a.status, a.theta_m),
        (Status::NonFiniteObservation, SAFE_THETA_M)
    );
}

#[test]
fn bf16_rounding_is_nearest_even() {
    use controller::Bf16;
    let mut rng = Lcg(31);
    for _ in 0..20_000 {
        let x = f32::from_bits(rng.next_u32());
        if !x.is_finite() {
            continue;
        }
        let r = Bf16::round(x).to_f32();
        if !r.is_finite() {
            // Only values beyond the largest bf16 may round to infinity.
            assert!(x.abs() > f32::from_bits(0x7f7f_0000), "{x:e}");
            continue;
        }
        assert!(Bf16::is_exact(r));
        // No bf16 value lies strictly closer to x (f64 arithmetic is exact here).
        let (lo, hi) = (
            f32::from_bits(r.to_bits().wrapping_sub(0x1_0000)),
            f32::from_bits(r.to_bits() + 0x1_0000),
        );
        let d = (x as f64 - r as f64).abs();
        for n in [lo, hi] {
            if n.is_finite() && n.is_sign_positive() == r.is_sign_positive() {
                assert!(
                    d <= (x as f64 - n as f64).abs(),
                    "{x:e} rounded to {r:e}, {n:e} is closer"
                );
            }
        }
    }
    assert_eq!(Bf16::round(-0.0).to_f32().to_bits(), (-0.0f32).to_bits());
    assert!(Bf16::round(f32::NAN).to_f32().is_nan());
    assert_eq!(Bf16::round(f32::INFINITY).to_f32(), f32::INFINITY);
}

#[test]
fn bf16_storage_gives_the_bits_of_f32_storage_of_the_rounded_weights() {
    use controller::Bf16;
    for (e, n) in [(Encoding::FullBearing, 25), (Encoding::Mean, 4)] {
        let mut tp = test_policy(e, n, 64, 21);
        let w1: Vec<Bf16> = tp.w1.iter().map(|&w| Bf16::round(w)).collect();
        let w2: Vec<Bf16> = tp.w2.iter().map(|&w| Bf16::round(w)).collect();
        tp.w1 = w1.iter().map(|w| w.to_f32()).collect();
        tp.w2 = w2.iter().map(|w| w.to_f32()).collect();
        let exact = PolicyRef::new(tp.parts()).unwrap();
        let p = tp.parts();
        let compact = PolicyRef::new_bf16(PolicyParts {
            encoding: p.encoding,
            swimmers: p.swimmers,
            hidden: p.hidden,
            w1: &w1,
            b1: p.b1,
            w2: &w2,
            b2: p.b2,
            w3: p.w3,
            b3: p.b3,
            obs_mean: p.obs_mean,
            obs_var: p.obs_var,
        })
        .unwrap();
        let mut rng = Lcg(8);
        for _ in 0..300 {
            let s = random_state(&mut rng, n);
            let (a, b) = (
                exact.act(&s.0, &s.1, &s.2, &s.3, s.4),
                compact.act(&s.0, &s.1, &s.2, &s.3, s.4),
            );
            assert_eq!(
                (a.theta_m.to_bits(), a.status),
                (b.theta_m.to_bits(), b.status)
            );
        }
        let mut bad = w2.clone();
        bad[3] = Bf16(0x7f80); // infinity
        let err = PolicyRef::new_bf16(PolicyParts {
            w2: &bad,
            ..*compact.parts()
        })
        .unwrap_err();
        assert_eq!(
            err,
            PolicyError::NonFinite {
                array: "w2",
                index: 3
            }
        );
    }
}
