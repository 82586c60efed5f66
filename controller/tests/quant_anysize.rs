//! The integer any-size controller (`controller::quant::anysize`): a hand-computed
//! case, the forward pass against a plain `i64` reference on sim states and on
//! random swarms, permutation invariance to the bit, the error against the f32
//! any-size policy at trained and unseen swarm sizes, the quantised policy's
//! reference rollout, the quantiser reproducing the checked-in file, and the
//! status contract (no swimmer, more than 64, NaN, bad target, bad lengths).

#[path = "support/int_reference.rs"]
mod int_reference;

use controller::quant::anysize::{QuantAnySize, QuantAnySizeRef};
use controller::quant::fixed::{fixed_from_f32, PI_Q16};
use controller::quant::policies::{self, QuantAnySizeExported};
use controller::quant::quantise::{
    angle_distance, eval_env, quantise_anysize, record_states, write_quant_anysize_source,
    RecordedState,
};
use controller::quant::{encode, FixedTarget, FixedView};
use controller::sim::obs::Encoding;
use controller::sim::Target;
use controller::{rollout, Controller, Status};
use int_reference::{fits, layer, rshift};
use proptest::prelude::*;

fn exported() -> &'static QuantAnySizeExported {
    policies::find_anysize("env_2_anysize_n4_25_ppo_s1_int8").unwrap()
}

fn float() -> &'static controller::policies::ExportedAnySize {
    controller::policies::find_anysize(exported().meta.source).unwrap()
}

/// States of `episodes` episodes of the f32 any-size policy with `n` swimmers.
fn states(n: usize, first_seed: u64, episodes: u32) -> Vec<RecordedState> {
    let f = float();
    let mut env = eval_env(
        f.meta.preset,
        n,
        Encoding::Ego,
        f.meta.reference.target_half_width,
    )
    .unwrap();
    record_states(&f.policy, &mut env, first_seed, episodes).unwrap()
}

struct Fixed {
    x: Vec<i32>,
    y: Vec<i32>,
    phi: Vec<i32>,
    absorbed: Vec<bool>,
    target: FixedTarget,
}

impl Fixed {
    fn of(s: &RecordedState) -> Fixed {
        let c = |v: &[f32], f| {
            v.iter()
                .map(|&x| fixed_from_f32(x, f).unwrap())
                .collect::<Vec<_>>()
        };
        Fixed {
            x: c(&s.x, 8),
            y: c(&s.y, 8),
            phi: c(&s.phi, 16),
            absorbed: s.absorbed.clone(),
            target: FixedTarget {
                x: fixed_from_f32(s.target.x, 8).unwrap(),
                y: fixed_from_f32(s.target.y, 8).unwrap(),
                r: fixed_from_f32(s.target.r, 8).unwrap(),
            },
        }
    }

    fn view(&self) -> FixedView<'_> {
        FixedView {
            x: &self.x,
            y: &self.y,
            phi: &self.phi,
            absorbed: &self.absorbed,
            target: self.target,
        }
    }
}

/// The integer network written the plain way (indices, `i64` sums checked to
/// fit `i32`, a division written differently), sharing only the `ego` encoder
/// and the `tanh` table with `controller::quant`: the angle in the `ego` frame.
#[allow(clippy::needless_range_loop)]
fn reference_forward(p: &QuantAnySizeRef<'_>, ego: &[i32]) -> i32 {
    let (ph, rh) = (p.phi_hidden, p.head_hidden);
    let n = (ego.len() - 1) / 3;
    let lim = 1i64 << 20;
    let r = (8 * i64::from(ego[3 * n])).clamp(-lim, lim);
    let mut sum = vec![0i64; ph];
    let mut max = vec![i64::MIN; ph];
    for k in 0..n {
        let f = [
            i64::from(ego[3 * k]).clamp(-lim, lim),
            i64::from(ego[3 * k + 1]).clamp(-lim, lim),
            if ego[3 * k + 2] != 0 { 1 << 14 } else { 0 },
            r,
        ];
        let a = layer(&f, p.w1, p.b1, p.rq1_mult, p.rq1_shift, ph);
        let e = layer(&a, p.w2, p.b2, p.rq2_mult, p.rq2_shift, ph);
        for i in 0..ph {
            sum[i] = fits(sum[i] + e[i]);
            max[i] = max[i].max(e[i]);
        }
    }
    // round(s / n), ties away from zero: floor((2|s| + n) / 2n) with the sign.
    let nn = n as i64;
    let mut pooled: Vec<i64> = sum
        .iter()
        .map(|&s| s.signum() * ((2 * s.abs() + nn) / (2 * nn)))
        .collect();
    pooled.extend(&max);
    let h = layer(&pooled, p.w3, p.b3, p.rq3_mult, p.rq3_shift, rh);
    let mut acc = i64::from(p.b4);
    for j in 0..rh {
        acc = fits(acc + i64::from(p.w4[j]) * h[j]);
    }
    let out = rshift(acc * i64::from(p.rq4_mult), p.rq4_shift)
        .clamp(-i64::from(PI_Q16), i64::from(PI_Q16));
    if out == -i64::from(PI_Q16) {
        PI_Q16
    } else {
        out as i32
    }
}

fn ego_of(view: &FixedView<'_>) -> (Vec<i32>, i32) {
    let mut ego = vec![0i32; 3 * view.x.len() + 1];
    let (len, turn) = encode::encode(Encoding::Ego, view, &mut ego).unwrap();
    ego.truncate(len);
    (ego, turn)
}

/// `P = R = 1`, chosen so that every value below is computed by hand.
static TINY: QuantAnySize<1, 1> = QuantAnySize {
    // a = tanh(u / 64): acc = 64 f_q14, requantised by 2^-8 to Q12: f in Q12.
    w1: [[64, 0, 0, 0]],
    b1: [0],
    rq1_mult: [1 << 14],
    rq1_shift: [22],
    // e = tanh(a): acc = 8 a_q15, requantised by 2^-6: a in Q12.
    w2: [[8]],
    b2: [0],
    rq2_mult: [1 << 14],
    rq2_shift: [20],
    // h = tanh(mean - max): acc = 8 mean - 8 max (Q15), to Q12.
    w3: [[[8], [-8]]],
    b3: [0],
    rq3_mult: [1 << 14],
    rq3_shift: [20],
    // out = h + 0.25 rad: acc = 2 h_q15 + 2^14 is already Q16 (factor 1).
    w4: [2],
    b4: 1 << 14,
    rq4_mult: [1 << 14],
    rq4_shift: [14],
};

#[test]
fn tiny_policy_matches_a_hand_computation() {
    assert!(TINY.check().is_ok());
    // Target at the origin, swimmers on the -x axis: the nearest free swimmer
    // (index 1, at -32 um) makes the ego frame the world's, so u = x, w = 0.
    // Features u / 64: -1, -0.5, -1.5.
    let x = [-64 * 256, -32 * 256, -96 * 256];
    let view = FixedView {
        x: &x,
        y: &[0; 3],
        phi: &[0; 3],
        absorbed: &[false; 3],
        target: FixedTarget {
            x: 0,
            y: 0,
            r: 1024,
        },
    };
    let t = |v: f64| (v * 4096.0) as i32; // exact Q12 for these values
    let tq = |q12: i32| controller::quant::fixed::tanh_q12(q12);
    let e_hand: Vec<i32> = [-1.0f64, -0.5, -1.5]
        .iter()
        .map(|&u| {
            let a = tq(t(u));
            tq((8 * a + (1 << 5)) >> 6)
        })
        .collect();
    let sum: i32 = e_hand.iter().sum();
    let mean = -((-sum + 1) / 3); // sum < 0; 3 is odd, so no tie
    let max = *e_hand.iter().max().unwrap();
    let h = tq((8 * (mean - max) + (1 << 5)) >> 6);
    let want = 2 * h + (1 << 14);
    let a = TINY.act_fixed(&view);
    assert_eq!((a.theta_m, a.status), (want, Status::Ok), "{e_hand:?}");
    // The float meaning: tanh(mean(e) - max(e)) + 0.25, within the formats' quanta.
    let ef: Vec<f64> = [-1.0f64, -0.5, -1.5]
        .iter()
        .map(|u| u.tanh().tanh())
        .collect();
    let mf = ef.iter().sum::<f64>() / 3.0;
    let xf = ef.iter().cloned().fold(f64::MIN, f64::max);
    let wantf = (mf - xf).tanh() + 0.25;
    assert!((f64::from(a.theta_m) / 65536.0 - wantf).abs() < 1e-3);
}

#[test]
fn quantised_anysize_replays_its_reference_rollout() {
    assert_eq!(policies::ANYSIZE.len(), 1);
    let e = exported();
    let m = e.meta;
    let src = float().meta;
    let r = &m.reference;
    assert_eq!(r.seed, src.reference.seed);
    let mut env = eval_env(m.preset, src.swimmers, Encoding::Ego, r.target_half_width).unwrap();
    let mut first = vec![0u32; r.first_actions.len()];
    let got = rollout(e, &mut env, r.seed, &mut first).unwrap();
    assert_eq!(first, r.first_actions);
    assert_eq!((got.steps, got.absorbed), (r.steps, r.absorbed));
    assert_eq!(got.digest, r.digest);
    assert_eq!(got.first_failure, None);
    // The accuracy goal as recorded (100 episodes at 25): within 1 % of f32.
    let (i, f) = (m.eval.mean_absorbed, m.float_eval.mean_absorbed);
    assert!((i - f).abs() <= 0.01 * f, "{i} vs {f}");
    assert_eq!(f, src.eval.mean_absorbed, "float figure");
}

#[test]
fn forward_pass_equals_the_plain_reference_on_sim_states() {
    let p = exported().policy;
    let mut checked = 0;
    for n in [1usize, 4, 25, 64] {
        for s in states(n, 6_300_000, 1).iter().step_by(3) {
            let f = Fixed::of(s);
            let (ego, turn) = ego_of(&f.view());
            let want = controller::quant::fixed::wrap_q16(reference_forward(&p, &ego) + turn);
            let a = p.act_fixed(&f.view());
            assert_eq!((a.theta_m, a.status), (want, Status::Ok), "N = {n}");
            checked += 1;
        }
    }
    assert!(checked > 100, "{checked}");
}

#[test]
fn error_against_the_f32_policy_is_bounded() {
    let p = exported().policy;
    let f = float();
    for n in [4usize, 16, 25, 49] {
        let states = states(n, 6_200_000, 2);
        let (mut sum, mut big, mut worst) = (0.0f64, 0usize, 0.0f64);
        for s in &states {
            let d = angle_distance(
                f.act_view(&s.view()).theta_m,
                Controller::act_view(&p, &s.view()).theta_m,
            );
            sum += d;
            worst = worst.max(d);
            big += usize::from(d > 0.05);
        }
        let mean = sum / states.len() as f64;
        eprintln!(
            "N = {n}: theta_m int8 vs f32 over {} states: mean {mean:.3e} rad, max {worst:.3e} rad, {big} above 0.05 rad",
            states.len()
        );
        // The ego frame's cut (two free swimmers equally near) can flip the
        // frame between float and Q8: such states are counted, not bounded.
        assert!(mean <= 0.01, "N = {n}: mean {mean}");
        assert!(
            big * 100 <= states.len(),
            "N = {n}: {big} states above 0.05 rad"
        );
    }
}

#[test]
fn the_quantiser_reproduces_the_checked_in_file() {
    let e = exported();
    let m = e.meta;
    let mut calib = Vec::new();
    for n in [4usize, 9, 16, 25] {
        calib.extend(states(
            n,
            m.calibration_first_seed,
            m.calibration_episodes / 4,
        ));
    }
    let (q, _) = quantise_anysize(&float().policy, &calib).unwrap();
    let text = write_quant_anysize_source(&q.as_ref(), m);
    let path = format!(
        "{}/src/quant/policies/{}.rs",
        env!("CARGO_MANIFEST_DIR"),
        m.name
    );
    assert_eq!(text, std::fs::read_to_string(path).unwrap());
}

#[test]
fn bad_inputs_give_their_status() {
    let p = exported().policy;
    let t = FixedTarget {
        x: 2560,
        y: 0,
        r: 512,
    };
    let z = vec![0i32; 65];
    let ab = vec![false; 65];
    let view = |n: usize, t: FixedTarget| FixedView {
        x: &z[..n],
        y: &z[..n],
        phi: &z[..n],
        absorbed: &ab[..n],
        target: t,
    };
    assert_eq!(p.act_fixed(&view(0, t)).status, Status::NoSwimmers);
    assert_eq!(p.act_fixed(&view(65, t)).status, Status::TooManySwimmers);
    assert_eq!(p.act_fixed(&view(64, t)).status, Status::Ok);
    assert_eq!(p.act_fixed(&view(1, t)).status, Status::Ok);
    for r in [0, -5] {
        let a = p.act_fixed(&view(3, FixedTarget { r, ..t }));
        assert_eq!((a.theta_m, a.status), (0, Status::InvalidTarget));
    }
    let short = FixedView {
        x: &z[..2],
        ..view(3, t)
    };
    assert_eq!(p.act_fixed(&short).status, Status::LengthMismatch);
    // The float adapter.
    let tf = Target {
        x: 10.0,
        y: 0.0,
        r: 2.0,
    };
    let xf = vec![0.0f32; 65];
    let a = p.act(&xf[..0], &xf[..0], &xf[..0], &ab[..0], tf);
    assert_eq!((a.theta_m, a.status), (0.0, Status::NoSwimmers));
    let a = p.act(&xf, &xf, &xf, &ab, tf);
    assert_eq!((a.theta_m, a.status), (0.0, Status::TooManySwimmers));
    let a = p.act(&[f32::NAN], &[0.0], &[0.0], &[false], tf);
    assert_eq!(a.status, Status::NonFiniteInput);
    let a = p.act(
        &[0.0],
        &[0.0],
        &[0.0],
        &[false],
        Target {
            r: f32::INFINITY,
            ..tf
        },
    );
    assert_eq!(a.status, Status::NonFiniteInput);
    // Extremes saturate: positions at the ends of i32, every swimmer absorbed.
    let big = vec![i32::MAX; 64];
    let small = vec![i32::MIN; 64];
    let all = [true; 64];
    for (x, y, a) in [(&big, &small, &ab[..64]), (&small, &big, &all[..])] {
        let v = FixedView {
            x,
            y,
            phi: &small,
            absorbed: a,
            target: FixedTarget {
                x: i32::MIN,
                y: i32::MAX,
                r: i32::MAX,
            },
        };
        let q = p.act_fixed(&v);
        assert_eq!(q.status, Status::Ok);
        assert!(q.theta_m > -PI_Q16 && q.theta_m <= PI_Q16);
        let (ego, turn) = ego_of(&v);
        let want = controller::quant::fixed::wrap_q16(reference_forward(&p, &ego) + turn);
        assert_eq!(q.theta_m, want);
    }
}

/// A random swarm of 1 to 64 swimmers within +-300 um, as Q8.
fn swarm() -> impl Strategy<Value = Vec<(i32, i32, i32, bool)>> {
    prop::collection::vec(
        (
            -76_800i32..76_800,
            -76_800i32..76_800,
            -205_887i32..205_887,
            prop::bool::weighted(0.3),
        ),
        1..=64,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn shuffling_the_swimmers_gives_the_same_bits(
        (s, shuffled) in swarm().prop_flat_map(|s| (Just(s.clone()), Just(s).prop_shuffle())),
        tx in -25_600i32..25_600, ty in -25_600i32..25_600, r in 256i32..5_000,
    ) {
        let p = exported().policy;
        let target = FixedTarget { x: tx, y: ty, r };
        let cols = |s: &[(i32, i32, i32, bool)]| {
            (s.iter().map(|v| v.0).collect::<Vec<_>>(), s.iter().map(|v| v.1).collect::<Vec<_>>(),
             s.iter().map(|v| v.2).collect::<Vec<_>>(), s.iter().map(|v| v.3).collect::<Vec<_>>())
        };
        let (x, y, phi, ab) = cols(&s);
        let (x2, y2, phi2, ab2) = cols(&shuffled);
        let v = FixedView { x: &x, y: &y, phi: &phi, absorbed: &ab, target };
        let v2 = FixedView { x: &x2, y: &y2, phi: &phi2, absorbed: &ab2, target };
        let a = p.act_fixed(&v);
        prop_assert_eq!(a.status, Status::Ok);
        // The ego frame comes from the nearest free swimmer, the first in index
        // order among equals: with two at exactly the same distance, the
        // frame itself depends on the order. Such draws are skipped.
        let d2: Vec<i64> = s.iter().filter(|v| !v.3)
            .map(|v| (i64::from(v.0) - i64::from(tx)).pow(2) + (i64::from(v.1) - i64::from(ty)).pow(2))
            .collect();
        let min = d2.iter().min();
        prop_assume!(min.is_none_or(|m| d2.iter().filter(|&&d| d == *m).count() == 1));
        prop_assert_eq!(a, p.act_fixed(&v2));
        // And the forward pass is the plain reference's.
        let (ego, turn) = ego_of(&v);
        let want = controller::quant::fixed::wrap_q16(reference_forward(&p, &ego) + turn);
        prop_assert_eq!(a.theta_m, want);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(20_000))]

    /// `requant`'s 32-bit path against the plain 64-bit formula.
    #[test]
    fn requant_equals_the_64_bit_formula(
        acc in prop_oneof![any::<i32>(), Just(i32::MIN), Just(i32::MAX), -70_000i32..70_000],
        mult in prop_oneof![1i32..32_768, Just(32_767), Just(1), 32_768i32..1 << 20],
        shift in 1u8..=62,
    ) {
        let v = (i64::from(acc) * i64::from(mult) + (1i64 << (shift - 1))) >> shift;
        let want = v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
        prop_assert_eq!(controller::quant::fixed::requant(acc, mult, shift), want);
    }
}
