//! Host forward-pass time: `cargo bench -p controller --bench forward`
//! (add `--features fast-math` for the rational tanh of `src/fast.rs`).

#[path = "../tests/support/test_policy.rs"]
mod support;

use std::hint::black_box;

use controller::sim::obs::Encoding;
use controller::sim::Preset;
use controller::{Baseline, Controller, PolicyRef};
use criterion::{criterion_group, criterion_main, Criterion};
use support::test_policy;

fn forward(c: &mut Criterion) {
    for n in [16usize, 25] {
        let tp = test_policy(Encoding::FullBearing, n, 64, 1);
        let p = PolicyRef::new(tp.parts()).unwrap();
        let states = support::recorded_states(Preset::Env2Om, n, 1, 10);
        let (x, y, phi, ab, t) = &states[states.len() / 2];
        c.bench_function(&format!("policy act, full-bearing N={n}"), |b| {
            b.iter(|| {
                p.act(
                    black_box(x),
                    black_box(y),
                    black_box(phi),
                    black_box(ab),
                    black_box(*t),
                )
            })
        });
        let mut obs = vec![0.0f32; p.obs_len()];
        let view = controller::sim::obs::SwarmView {
            x,
            y,
            phi,
            absorbed: ab,
            target: *t,
        };
        controller::sim::obs::encode(Encoding::FullBearing, &view, &mut obs).unwrap();
        c.bench_function(&format!("policy act_obs (no encoding), N={n}"), |b| {
            b.iter(|| p.act_obs(black_box(&obs)))
        });
        let baseline = Baseline::default();
        c.bench_function(&format!("baseline act, N={n}"), |b| {
            b.iter(|| {
                baseline.act(
                    black_box(x),
                    black_box(y),
                    black_box(phi),
                    black_box(ab),
                    black_box(*t),
                )
            })
        });
    }
}

criterion_group!(benches, forward);
criterion_main!(benches);
