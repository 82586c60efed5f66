//! What the `fast-math` feature costs and gains:
//!
//! `cargo run --release -p controller --features fast-math --example fast_math_cost`
//!
//! - the largest change in `theta_m` (as an angle) against the exact libm path
//!   over random and recorded states;
//! - the forward-pass time of both paths;
//! - the change in mean absorbed swimmers over 100 evaluation episodes, for every
//!   exported policy in `controller::policies::ALL` and for the LCG test policy
//!   (which is untrained: its figure only shows the mechanics).

#[path = "../tests/support/test_policy.rs"]
mod support;

use std::hint::black_box;
use std::time::Instant;

use controller::sim::obs::{Encoding, SwarmView};
use controller::sim::{EnvConfig, Preset, SwarmEnv, Target};
use controller::{rollout, Action, Controller, PolicyRef};
use support::{test_policy, Lcg};

/// A controller from a closure (here: a policy's exact path).
struct Exact<F: Fn(&SwarmView<'_>) -> Action>(F);

impl<F: Fn(&SwarmView<'_>) -> Action> Controller for Exact<F> {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        (self.0)(view)
    }
}

fn angle_diff(a: f32, b: f32) -> f32 {
    let d = (a - b).abs();
    d.min((d - 2.0 * core::f32::consts::PI).abs())
}

fn mean_absorbed(c: &dyn Controller, preset: Preset, n: usize, episodes: u64) -> f64 {
    let mut env = SwarmEnv::new(EnvConfig::preset(preset, n)).unwrap();
    let total: u64 = (0..episodes)
        .map(|k| {
            u64::from(
                rollout(c, &mut env, 1_000_000 + k, &mut [])
                    .unwrap()
                    .absorbed,
            )
        })
        .sum();
    total as f64 / episodes as f64
}

fn main() {
    const { assert!(controller::FAST_MATH, "build with --features fast-math") };
    for n in [16usize, 25] {
        let tp = test_policy(Encoding::FullBearing, n, 64, 2026);
        let p = PolicyRef::new(tp.parts()).unwrap();
        let mut rng = Lcg(n as u64);
        let mut states = support::recorded_states(Preset::Env2Om, n, 5, 3);
        for _ in 0..5000 {
            let x = (0..n).map(|_| rng.range(-80.0, 80.0)).collect();
            let y = (0..n).map(|_| rng.range(-80.0, 80.0)).collect();
            let phi = (0..n)
                .map(|_| rng.range(-core::f32::consts::PI, core::f32::consts::PI))
                .collect();
            let t = Target {
                x: rng.range(-100.0, 100.0),
                y: rng.range(-100.0, 100.0),
                r: rng.range(5.0, 20.0),
            };
            states.push((x, y, phi, vec![false; n], t));
        }
        let (mut worst, mut sum) = (0.0f32, 0.0f64);
        for (x, y, phi, ab, t) in &states {
            let v = SwarmView {
                x,
                y,
                phi,
                absorbed: ab,
                target: *t,
            };
            let d = angle_diff(p.act_view(&v).theta_m, p.act_view_exact(&v).theta_m);
            worst = worst.max(d);
            sum += f64::from(d);
        }
        println!(
            "N={n}: {} states: max |delta theta_m| = {worst:.3e} rad, mean {:.3e} rad",
            states.len(),
            sum / states.len() as f64
        );
        let (x, y, phi, ab, t) = &states[0];
        let v = SwarmView {
            x,
            y,
            phi,
            absorbed: ab,
            target: *t,
        };
        let time = |f: &dyn Fn() -> f32| {
            let iters = 100_000;
            let start = Instant::now();
            let mut s = 0.0;
            for _ in 0..iters {
                s += f();
            }
            black_box(s);
            start.elapsed().as_nanos() as f64 / f64::from(iters)
        };
        let fast = time(&|| p.act_view(black_box(&v)).theta_m);
        let exact = time(&|| p.act_view_exact(black_box(&v)).theta_m);
        println!(
            "N={n}: act {exact:.0} ns exact, {fast:.0} ns fast ({:.2}x)",
            exact / fast
        );
        let (a_exact, a_fast) = (
            mean_absorbed(
                &Exact(|v: &SwarmView<'_>| p.act_view_exact(v)),
                Preset::Env2Om,
                n,
                100,
            ),
            mean_absorbed(&p, Preset::Env2Om, n, 100),
        );
        println!("N={n}: LCG test policy (untrained), env-2-om, 100 episodes: mean absorbed {a_exact:.2} exact, {a_fast:.2} fast");
    }
    for e in controller::policies::ALL {
        let m = e.meta;
        let preset = Preset::from_name(m.preset).unwrap_or(Preset::Env2Om);
        let (a_exact, a_fast) = (
            mean_absorbed(
                &Exact(|v: &SwarmView<'_>| e.policy.act_view_exact(v)),
                preset,
                m.swimmers,
                100,
            ),
            mean_absorbed(&e.policy, preset, m.swimmers, 100),
        );
        println!(
            "{}: {} N={}: mean absorbed {a_exact:.2} exact, {a_fast:.2} fast",
            m.name, m.preset, m.swimmers
        );
    }
}
