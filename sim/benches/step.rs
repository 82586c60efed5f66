//! One physics step for 4, 16 and 25 swimmers, the same for 25 swimmers in the
//! realistic world with every effect on, a reset, and one environment step
//! with its observation (`env-2-om`, `full-bearing`) both ways: `SwarmEnv::step`
//! (the returned `Observation`) and `step_state` + `observe` into the caller's
//! buffer (the trainer's path); and a 25-swimmer step among 20 posts
//! (`env-4-posts`), bare and as an environment step with `ego-rays`.
//! Run: `cargo bench -p sim --bench step`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use sim::world::WorldState;
use sim::{EnvConfig, Preset, SwarmEnv, World};

fn step(c: &mut Criterion) {
    for n in [4usize, 16, 25] {
        let mut env = SwarmEnv::new(EnvConfig::preset(Preset::Env2, n)).unwrap();
        env.reset(Some(1)).unwrap();
        let start = env.state().clone();
        let mut state = start.clone();
        let params = env.config().params;
        let mut k = 0u32;
        c.bench_function(&format!("step/n={n}"), |b| {
            b.iter(|| {
                k = k.wrapping_add(1);
                if k.is_multiple_of(400) {
                    state = start.clone();
                }
                let theta_m = (k % 628) as f32 * 0.01 - core::f32::consts::PI;
                black_box(state.step(&params, black_box(theta_m)).unwrap())
            })
        });
    }
    world_step(c);
    let mut env = SwarmEnv::new(EnvConfig::preset(Preset::Env2, 16)).unwrap();
    env.reset(Some(1)).unwrap();
    c.bench_function("reset/env-2/n=16", |b| b.iter(|| env.reset(None).unwrap()));
}

/// The angle of iteration `k`, and the environment back at `start` every 400
/// steps or when its episode ended.
fn env_step(c: &mut Criterion) {
    let theta = |k: u32| (k % 628) as f32 * 0.01 - core::f32::consts::PI;
    for n in [4usize, 16, 25] {
        let mut env = SwarmEnv::new(EnvConfig::preset(Preset::Env2Om, n)).unwrap();
        env.reset(Some(1)).unwrap();
        let start = env.clone();
        let mut k = 0u32;
        c.bench_function(&format!("env_step/n={n}"), |b| {
            b.iter(|| {
                k = k.wrapping_add(1);
                let r = env.step(black_box(theta(k))).unwrap();
                if k.is_multiple_of(400) || r.terminated || r.truncated {
                    env = start.clone();
                }
                black_box(r)
            })
        });
        let mut env = start.clone();
        let mut obs = vec![0.0f32; env.config().obs_len()];
        let mut k = 0u32;
        c.bench_function(&format!("env_step_state_observe/n={n}"), |b| {
            b.iter(|| {
                k = k.wrapping_add(1);
                let r = env.step_state(black_box(theta(k))).unwrap();
                env.observe(&mut obs).unwrap();
                if k.is_multiple_of(400) || r.terminated || r.truncated {
                    env = start.clone();
                }
                black_box((r, &obs));
            })
        });
    }
}

/// `step/n=25` in `World::LAB` (every effect on: diffusion, heading jitter,
/// speed spread, drift, camera noise and one step of latency).
fn world_step(c: &mut Criterion) {
    let n = 25;
    let mut env = SwarmEnv::new(EnvConfig::preset(Preset::Env2, n)).unwrap();
    env.reset(Some(1)).unwrap();
    let start = env.state().clone();
    let mut state = start.clone();
    let params = env.config().params;
    let mut world = WorldState::off();
    world.reset(&World::LAB, Some(1), &state);
    let mut k = 0u32;
    c.bench_function(&format!("step/world/n={n}"), |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            if k.is_multiple_of(400) {
                state = start.clone();
                world.reset(&World::LAB, None, &state);
            }
            let theta_m = (k % 628) as f32 * 0.01 - core::f32::consts::PI;
            black_box(world.step(&mut state, &params, black_box(theta_m)).unwrap())
        })
    });
}

/// `step/n=25` among the 20 posts of `env-4-posts` (`State::step_in`): the
/// swarm first driven 60 steps into the post field, so that swimmers meet
/// posts and slide; then `step/n=25`'s sweep of angles, back at the start
/// every 400 steps. And one `env-4-posts` environment step with its
/// `ego-rays` observation (`step_state` + `observe`).
fn obstacle_step(c: &mut Criterion) {
    let n = 25;
    let cfg = EnvConfig::preset(Preset::Env4Posts, n);
    let map = cfg.map.unwrap();
    let mut env = SwarmEnv::new(cfg).unwrap();
    env.reset(Some(1)).unwrap();
    let env_start = env.clone();
    for _ in 0..std::env::var("WARM")
        .map(|v| v.parse().unwrap())
        .unwrap_or(60)
    {
        env.step_state(0.0).unwrap();
    }
    let start = env.state().clone();
    let mut state = start.clone();
    let params = env.config().params;
    let mut k = 0u32;
    c.bench_function(&format!("step/obstacles=20/n={n}"), |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            if k.is_multiple_of(400) {
                state = start.clone();
            }
            let theta_m = (k % 628) as f32 * 0.01 - core::f32::consts::PI;
            black_box(state.step_in(&params, &map, black_box(theta_m)).unwrap())
        })
    });
    let mut env = env_start.clone();
    let mut obs = vec![0.0f32; env.config().obs_len()];
    let mut k = 0u32;
    c.bench_function(&format!("env_step_state_observe/env-4-posts/n={n}"), |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            let theta_m = (k % 628) as f32 * 0.01 - core::f32::consts::PI;
            let r = env.step_state(black_box(theta_m)).unwrap();
            env.observe(&mut obs).unwrap();
            if k.is_multiple_of(400) || r.terminated || r.truncated {
                env = env_start.clone();
            }
            black_box((r, &obs));
        })
    });
}

criterion_group!(benches, step, env_step, world_step, obstacle_step);
criterion_main!(benches);
