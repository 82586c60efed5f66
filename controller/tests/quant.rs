//! The integer controller (`controller::quant`): its primitives against float
//! references, its forward pass against a plain reference of the same integer
//! arithmetic, its encoders against `sim::obs`, the quantisation error on sim
//! observations, the reference rollouts of the quantised policies, and the
//! safety contract on hostile inputs.

#[path = "support/int_reference.rs"]
mod int_reference;

use controller::quant::fixed::{
    atan2_q16, f32_from_fixed, fixed_from_f32, sincos_q30, tanh_q12, wrap_q16, PI_Q16, POS_LIMIT,
    TANH_TABLE,
};
use controller::quant::quantise::{
    angle_distance, eval_env, quantise, record_states, write_quant_source, Quantum, RecordedState,
};
use controller::quant::{encode, policies, FixedTarget, FixedView, QuantRef};
use controller::sim::obs::Encoding;
use controller::sim::Target;
use controller::{rollout, Controller, Status};
use int_reference::{fits, layer, rshift};
use proptest::prelude::*;

fn quant_refs() -> Vec<(&'static policies::QuantExported, QuantRef<'static>)> {
    vec![
        (
            policies::find("env_2_omc_n16_rpo_s1_int8").unwrap(),
            policies::env_2_omc_n16_rpo_s1_int8::POLICY.parts(),
        ),
        (
            policies::find("env_2_omc_n25_rpo_ego_s1_int8").unwrap(),
            policies::env_2_omc_n25_rpo_ego_s1_int8::POLICY.parts(),
        ),
    ]
}

fn states_of(e: &policies::QuantExported, first_seed: u64, episodes: u32) -> Vec<RecordedState> {
    let src = controller::policies::find(e.meta.source).unwrap();
    let m = src.meta;
    let mut env = eval_env(
        m.preset,
        m.swimmers,
        m.encoding,
        m.reference.target_half_width,
    )
    .unwrap();
    record_states(&src.policy, &mut env, first_seed, episodes).unwrap()
}

fn to_fixed(s: &RecordedState) -> (Vec<i32>, Vec<i32>, Vec<i32>, FixedTarget) {
    let c = |v: &[f32], f| {
        v.iter()
            .map(|&x| fixed_from_f32(x, f).unwrap())
            .collect::<Vec<_>>()
    };
    let t = FixedTarget {
        x: fixed_from_f32(s.target.x, 8).unwrap(),
        y: fixed_from_f32(s.target.y, 8).unwrap(),
        r: fixed_from_f32(s.target.r, 8).unwrap(),
    };
    (c(&s.x, 8), c(&s.y, 8), c(&s.phi, 16), t)
}

#[test]
fn quantised_policies_replay_their_reference_rollout() {
    assert_eq!(policies::ALL.len(), 2);
    for p in policies::ALL {
        let m = p.meta;
        let src = controller::policies::find(m.source).unwrap().meta;
        let r = &m.reference;
        let mut env = eval_env(m.preset, src.swimmers, src.encoding, r.target_half_width).unwrap();
        let mut first = vec![0u32; r.first_actions.len()];
        let got = rollout(p, &mut env, r.seed, &mut first).unwrap();
        assert_eq!(first, r.first_actions, "{}: first actions", m.name);
        assert_eq!(
            (got.steps, got.absorbed),
            (r.steps, r.absorbed),
            "{}",
            m.name
        );
        assert_eq!(got.digest, r.digest, "{}: digest", m.name);
        assert_eq!(got.first_failure, None, "{}", m.name);
        // The accuracy goal, as recorded: within 1 % of the float policy.
        let (i, f) = (m.eval.mean_absorbed, m.float_eval.mean_absorbed);
        assert!((i - f).abs() <= 0.01 * f, "{}: {i} vs {f}", m.name);
        assert_eq!(f, src.eval.mean_absorbed, "{}: float figure", m.name);
    }
}

/// The integer forward pass written the plain way (indexing on purpose): indices, `i64` sums that
/// are checked to fit `i32`, no shared code with `controller::quant`.
#[allow(clippy::needless_range_loop)]
fn reference_forward(p: &QuantRef<'_>, q: &[i32]) -> i32 {
    let (obs, h) = (p.obs_len(), p.hidden);
    let mut z = vec![0i64; obs];
    for j in 0..obs {
        let d = (i64::from(q[j]) - i64::from(p.in_offset[j]))
            .clamp(-i64::from(p.in_range[j]), i64::from(p.in_range[j]));
        let half = (1i64 << p.in_shift[j]) / 2;
        let v = fits(d * i64::from(p.in_mult[j]) + i64::from(p.in_bias[j]) + half);
        z[j] = (v >> p.in_shift[j]).clamp(-32767, 32767);
    }
    let h1 = layer(&z, p.w1, p.b1, p.rq1_mult, p.rq1_shift, h);
    let h2 = layer(&h1, p.w2, p.b2, p.rq2_mult, p.rq2_shift, h);
    let mut acc = i64::from(p.b3);
    for j in 0..h {
        acc = fits(acc + i64::from(p.w3[j]) * h2[j]);
    }
    let out = rshift(acc * i64::from(p.rq3_mult), p.rq3_shift)
        .clamp(-i64::from(PI_Q16), i64::from(PI_Q16));
    if out == -i64::from(PI_Q16) {
        PI_Q16
    } else {
        out as i32
    }
}

#[test]
fn forward_pass_equals_the_plain_reference_on_sim_observations() {
    for (e, p) in quant_refs() {
        let states = states_of(e, 6_000_000, 3);
        let obs = p.obs_len();
        for s in &states {
            let (x, y, phi, t) = to_fixed(s);
            let view = FixedView {
                x: &x,
                y: &y,
                phi: &phi,
                absorbed: &s.absorbed,
                target: t,
            };
            let mut q = vec![0i32; obs];
            encode::encode(p.encoding, &view, &mut q).unwrap();
            let (mut z, mut h1, mut h2) = (vec![0; obs], [0; 64], [0; 64]);
            let got = p.forward_with(&q, &mut z, &mut h1, &mut h2).unwrap();
            assert_eq!(got, reference_forward(&p, &q), "{}", e.meta.name);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn forward_pass_equals_the_plain_reference_on_any_input(
        seed in any::<u64>(), scale in 0u32..31, which in 0usize..2,
    ) {
        let (_, p) = quant_refs()[which];
        let mut s = seed;
        let q: Vec<i32> = (0..p.obs_len())
            .map(|_| {
                s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
                ((s >> 32) as i32) >> scale
            })
            .collect();
        let (mut z, mut h1, mut h2) = (vec![0; q.len()], [0; 64], [0; 64]);
        let got = p.forward_with(&q, &mut z, &mut h1, &mut h2).unwrap();
        prop_assert_eq!(got, reference_forward(&p, &q));
        prop_assert!(got > -PI_Q16 && got <= PI_Q16);
    }

    /// Any integer state: no panic, a defined answer in range, and the status
    /// the checks promise.
    #[test]
    fn any_fixed_state_gives_an_angle_in_range(
        xs in prop::collection::vec(any::<i32>(), 25), ys in prop::collection::vec(any::<i32>(), 25),
        phis in prop::collection::vec(any::<i32>(), 25), ab in prop::collection::vec(any::<bool>(), 25),
        t in any::<(i32, i32, i32)>(), n in 0usize..26, which in 0usize..2,
    ) {
        let (e, _) = quant_refs()[which];
        let target = FixedTarget { x: t.0, y: t.1, r: t.2 };
        let view = FixedView { x: &xs[..n], y: &ys[..n], phi: &phis[..n], absorbed: &ab[..n], target };
        let a = e.policy.act_fixed(&view);
        let want = if n == 0 {
            Status::NoSwimmers
        } else if n != [16, 25][which] {
            Status::SwarmSizeMismatch
        } else if t.2 <= 0 {
            Status::InvalidTarget
        } else {
            Status::Ok
        };
        prop_assert_eq!(a.status, want);
        prop_assert!(a.theta_m > -PI_Q16 && a.theta_m <= PI_Q16);
        if a.status != Status::Ok {
            prop_assert_eq!(a.theta_m, 0);
        }
        // Mismatched slices.
        let short = FixedView { x: &xs[..n.saturating_sub(1)], ..view };
        if n > 0 {
            prop_assert_eq!(e.policy.act_fixed(&short).status, Status::LengthMismatch);
        }
    }

    /// Float states with garbage: NaN and infinities are a status with 0,
    /// huge finite values are answered (saturated).
    #[test]
    fn float_garbage_gives_a_status_and_zero(
        k in 0usize..25, bad in prop::sample::select(vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -f32::NAN]),
        field in 0usize..4, which in 0usize..2,
    ) {
        let (e, _) = quant_refs()[which];
        let n = [16, 25][which];
        let k = k % n;
        let (mut x, mut y, mut phi) = (vec![1.0f32; n], vec![-2.0f32; n], vec![0.5f32; n]);
        let mut target = Target { x: 40.0, y: 30.0, r: 8.0 };
        match field {
            0 => x[k] = bad,
            1 => y[k] = bad,
            2 => phi[k] = bad,
            _ => target.x = bad,
        }
        let view = controller::sim::obs::SwarmView { x: &x, y: &y, phi: &phi, absorbed: &vec![false; n], target };
        let a = e.act_view(&view);
        prop_assert_eq!((a.theta_m, a.status), (0.0, Status::NonFiniteInput));
        x[k] = f32::MAX;
        y[k] = -f32::MAX;
        phi[k] = 1e38;
        let view = controller::sim::obs::SwarmView { x: &x, y: &y, phi: &phi, absorbed: &vec![false; n], target: Target { x: 40.0, y: 30.0, r: 8.0 } };
        let a = e.act_view(&view);
        prop_assert_eq!(a.status, Status::Ok);
        prop_assert!(a.theta_m.is_finite() && a.theta_m > -core::f32::consts::PI && a.theta_m <= core::f32::consts::PI);
    }
}

#[test]
fn extreme_positions_saturate_at_the_limit() {
    for (e, _) in quant_refs() {
        let n = [16, 25][usize::from(e.policy.obs_len() == 76)];
        let phi = vec![0; n];
        let ab = vec![false; n];
        let target = FixedTarget {
            x: i32::MAX,
            y: i32::MIN,
            r: i32::MAX,
        };
        let big = vec![i32::MAX; n];
        let limit = vec![POS_LIMIT; n];
        let a = e.policy.act_fixed(&FixedView {
            x: &big,
            y: &big,
            phi: &phi,
            absorbed: &ab,
            target,
        });
        let target = FixedTarget {
            x: POS_LIMIT,
            y: -POS_LIMIT,
            r: POS_LIMIT,
        };
        let b = e.policy.act_fixed(&FixedView {
            x: &limit,
            y: &limit,
            phi: &phi,
            absorbed: &ab,
            target,
        });
        assert_eq!(a, b, "{}", e.meta.name);
        assert_eq!(a.status, Status::Ok);
    }
}

#[test]
fn tanh_is_within_its_bound_over_the_whole_input_range() {
    // Every input up to the saturation and beyond, then samples of the rest of i32.
    let mut worst = 0.0f64;
    let mut prev = tanh_q12(-70_000);
    for t in -70_000..=70_000 {
        let y = tanh_q12(t);
        assert!(y >= prev, "tanh_q12 is not monotone at {t}");
        prev = y;
        assert_eq!(y, -tanh_q12(-t));
        let err = (f64::from(y) / 32768.0 - (f64::from(t) / 4096.0).tanh()).abs();
        worst = worst.max(err);
    }
    for t in [i32::MIN, i32::MIN + 1, -1 << 20, 1 << 20, i32::MAX] {
        let err = (f64::from(tanh_q12(t)) / 32768.0 - (f64::from(t) / 4096.0).tanh()).abs();
        worst = worst.max(err);
    }
    eprintln!("tanh_q12: largest error {worst:.3e}");
    assert!(worst < 1.2e-4, "tanh_q12 error {worst}");
    // The compile-time table is libm's tanh rounded.
    for (k, &v) in TANH_TABLE.iter().enumerate() {
        let want = ((libm::tanh(k as f64 / 32.0) * 32768.0).round() as i32).min(32767);
        assert_eq!(i32::from(v), want, "entry {k}");
    }
}

#[test]
fn cordic_matches_libm() {
    let mut s = 12345u64;
    let mut next = || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (s >> 32) as i32
    };
    let (mut worst_a, mut worst_sc) = (0.0f64, 0.0f64);
    for k in 0..200_000 {
        let shift = k % 31;
        let (x, y) = (next() >> shift, next() >> shift);
        let b = atan2_q16(y, x);
        let want = if x == 0 && y == 0 {
            0.0
        } else {
            libm::atan2(f64::from(y), f64::from(x))
        };
        let got = f64::from(b.q16) / 65536.0;
        assert!(b.q16 > -PI_Q16 && b.q16 <= PI_Q16);
        let diff = (got - want).rem_euclid(std::f64::consts::TAU);
        let d = diff.min(std::f64::consts::TAU - diff);
        worst_a = worst_a.max(d);
        let (c, sn) = sincos_q30(b);
        let angle = libm::atan2(f64::from(y), f64::from(x));
        if x != 0 || y != 0 {
            let e = (f64::from(c) / 2f64.powi(30) - angle.cos())
                .abs()
                .max((f64::from(sn) / 2f64.powi(30) - angle.sin()).abs());
            worst_sc = worst_sc.max(e);
        }
    }
    eprintln!("atan2_q16: largest error {worst_a:.3e} rad; sincos_q30 {worst_sc:.3e}");
    assert!(worst_a <= 2.0 / 65536.0, "atan2 error {worst_a}");
    assert!(worst_sc <= 4e-8, "sincos error {worst_sc}");
    assert_eq!(atan2_q16(0, -1).q16, PI_Q16);
    assert_eq!(atan2_q16(0, 0).q16, 0);
    let corner = atan2_q16(i32::MIN, i32::MIN).q16;
    assert!((corner - wrap_q16(-3 * PI_Q16 / 4)).abs() <= 2, "{corner}");
}

#[test]
fn float_conversions_are_exact() {
    let mut s = 99u64;
    for _ in 0..200_000 {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let v = f32::from_bits((s >> 32) as u32);
        for frac in [8u32, 16] {
            let got = fixed_from_f32(v, frac);
            if !v.is_finite() {
                assert_eq!(got, None);
                continue;
            }
            let exact = f64::from(v) * f64::from(1u32 << frac);
            let want = exact
                .round()
                .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
            assert_eq!(got, Some(want), "{v:e} frac {frac}");
        }
        let q = (s >> 40) as i32 - (1 << 23);
        assert_eq!(f32_from_fixed(q, 16), q as f32 / 65536.0);
    }
}

#[test]
fn integer_encoders_agree_with_sim_obs() {
    for (e, p) in quant_refs() {
        let states = states_of(e, 6_100_000, 3);
        let obs = p.obs_len();
        let (mut worst_pos, mut worst_angle) = (0.0f64, 0.0f64);
        for s in &states {
            let mut f = vec![0.0f32; obs];
            controller::sim::obs::encode(p.encoding, &s.view(), &mut f).unwrap();
            let (x, y, phi, t) = to_fixed(s);
            let view = FixedView {
                x: &x,
                y: &y,
                phi: &phi,
                absorbed: &s.absorbed,
                target: t,
            };
            let mut q = vec![0i32; obs];
            let (_, turn) = encode::encode(p.encoding, &view, &mut q).unwrap();
            for j in 0..obs {
                let quantum = Quantum::of(p.encoding, p.swimmers, j).unwrap();
                let d = (f64::from(q[j]) * quantum.step() - f64::from(f[j])).abs();
                match quantum {
                    Quantum::Angle => worst_angle = worst_angle.max(d),
                    _ => worst_pos = worst_pos.max(d),
                }
            }
            if p.encoding == Encoding::Ego {
                let b = controller::sim::obs::frame_bearing(&s.view());
                worst_angle = worst_angle.max(angle_distance(b, f32_from_fixed(turn, 16)));
            }
        }
        eprintln!(
            "{}: encoder error: positions {worst_pos:.2e} um, angles {worst_angle:.2e} rad",
            e.meta.name
        );
        // Positions: half a Q8 step for copies; the ego rotation adds the
        // bearing's error times the distance (<= 200 um).
        let pos_bound = if p.encoding == Encoding::Ego {
            0.05
        } else {
            0.5 / 256.0 + 1e-6
        };
        assert!(worst_pos <= pos_bound, "{}: {worst_pos}", e.meta.name);
        // Angles: phi to half a Q16 step; bearings from a mean or a swimmer
        // close to the target centre are ill-conditioned (atan2 near the origin).
        assert!(worst_angle <= 0.1, "{}: {worst_angle}", e.meta.name);
    }
}

#[test]
fn quantisation_error_is_bounded_on_sim_observations() {
    for (e, p) in quant_refs() {
        let src = controller::policies::find(e.meta.source).unwrap();
        let states = states_of(e, 6_200_000, 4);
        let (mut worst, mut sum, mut at_cut) = (0.0f64, 0.0f64, 0usize);
        let mut obs = vec![0.0f32; p.obs_len()];
        for s in &states {
            let d = angle_distance(
                src.act_view(&s.view()).theta_m,
                Controller::act_view(&p, &s.view()).theta_m,
            );
            sum += d;
            // Two discontinuities of the encodings are counted, not bounded:
            // full-bearing's last input jumps by 2 pi where the bearing crosses
            // +-pi, and a bearing within the positions' quantum of the cut can
            // land on either side in float and in Q8;
            // ego's frame turns to the nearest free swimmer: two swimmers at
            // distances within the quantum of each other can be ranked either
            // way, and the frame jumps.
            controller::sim::obs::encode(p.encoding, &s.view(), &mut obs).unwrap();
            let cut = match p.encoding {
                Encoding::FullBearing => obs
                    .last()
                    .is_some_and(|b| b.abs() > core::f32::consts::PI - 0.01),
                _ => {
                    let mut d: Vec<f64> = (0..s.x.len())
                        .filter(|&k| !s.absorbed[k])
                        .map(|k| {
                            f64::from(s.x[k] - s.target.x).hypot(f64::from(s.y[k] - s.target.y))
                        })
                        .collect();
                    d.sort_by(f64::total_cmp);
                    d.len() > 1 && d[1] - d[0] < 0.01
                }
            };
            if cut && d > 0.05 {
                at_cut += 1;
            } else {
                worst = worst.max(d);
            }
        }
        let mean = sum / states.len() as f64;
        eprintln!(
            "{}: theta_m error over {} states: mean {mean:.3e} rad, max {worst:.3e} rad \
             away from the cut, {at_cut} states at the cut",
            e.meta.name,
            states.len()
        );
        assert!(mean <= 0.01, "{}: mean error {mean}", e.meta.name);
        assert!(worst <= 0.05, "{}: max error {worst}", e.meta.name);
        assert!(
            at_cut * 100 <= states.len(),
            "{}: {at_cut} states at the cut",
            e.meta.name
        );
    }
}

#[test]
fn the_quantiser_reproduces_the_checked_in_files() {
    for (e, _) in quant_refs() {
        let src = controller::policies::find(e.meta.source).unwrap();
        let controller::policies::StoredPolicy::F32(float) = src.policy else {
            panic!()
        };
        let calib = states_of(
            e,
            e.meta.calibration_first_seed,
            e.meta.calibration_episodes,
        );
        let (q, _) = quantise(&float, &calib).unwrap();
        let text = write_quant_source(&q.as_ref(), e.meta);
        let path = format!(
            "{}/src/quant/policies/{}.rs",
            env!("CARGO_MANIFEST_DIR"),
            e.meta.name
        );
        assert_eq!(
            text,
            std::fs::read_to_string(path).unwrap(),
            "{}",
            e.meta.name
        );
    }
}
