//! Rough split of the forward pass cost (the criterion bench is the figure of
//! record): `cargo run --release -p controller --example forward_timing`.

#[path = "../tests/support/test_policy.rs"]
mod support;

use std::hint::black_box;
use std::time::Instant;

use controller::sim::obs::Encoding;
use controller::PolicyRef;

fn time(label: &str, iters: u32, mut f: impl FnMut() -> f32) {
    let mut sink = 0.0f32;
    let t = Instant::now();
    for _ in 0..iters {
        sink += f();
    }
    let ns = t.elapsed().as_nanos() as f64 / f64::from(iters);
    println!("{label:40} {ns:8.1} ns  ({sink})");
}

fn main() {
    for n in [16usize, 25] {
        let tp = test_policy(Encoding::FullBearing, n, 64, 1);
        let p = PolicyRef::new(tp.parts()).unwrap();
        let obs: Vec<f32> = (0..p.obs_len())
            .map(|i| (i as f32 * 0.37).sin() * 30.0)
            .collect();
        time(&format!("act_obs N={n}"), 200_000, || {
            p.act_obs(black_box(&obs)).theta_m
        });
        if std::env::var_os("ONLY_ACT").is_some() {
            continue;
        }
        let xs: Vec<f32> = (0..128).map(|i| i as f32 * 0.01 - 0.6).collect();
        time("128 x libm::tanhf", 200_000, || {
            black_box(&xs).iter().map(|&x| libm::tanhf(x)).sum()
        });
        let w = &tp.w1;
        time(
            &format!("w1 dot products, sequential N={n}"),
            200_000,
            || {
                let o = black_box(&obs);
                w.chunks(o.len())
                    .map(|r| r.iter().zip(o).fold(0.0f32, |a, (&w, &x)| a + w * x))
                    .sum()
            },
        );
    }
}
use support::test_policy;
