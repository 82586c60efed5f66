//! Probe: the planner's search with a learned cost-to-go in place of the baseline's
//! rollouts (README "What limits the distilled policy").
//!
//!     cargo run --release -p trainer --example value_lookahead -- [SWIMMERS] [ROUNDS] [SEED]
//!
//! env-2, `ego-sorted` observations. The planner (`trainer::plan`) costs each of its
//! candidate angles by holding it on a copy of the state and letting the baseline
//! finish the episode: `held + V_b(s')`, `V_b` the baseline's steps to finish from
//! the state `s'` after the hold. Here a network `V` (the trainer's 64 x 64 MLP, one
//! output, in hundreds of steps) learns `V_b` from the planner's own rollouts: for
//! every state visited and every candidate, `s'` and its cost less the hold are one
//! sample. The controller then holds each candidate on a copy for its hold (at most 5
//! steps: 76 simulator steps per control step with 16 candidates), costs it `held +
//! 100 V(s')` (the steps themselves when every swimmer is in during the hold) and
//! applies the first step of the cheapest, the first on ties, as the planner does.
//! Rounds as DAgger: round 0 the planner steers the 100 training episodes, then the
//! controller itself; the planner's rollouts label every state visited; 20 epochs of
//! Adam over all samples after each round. Evaluated on the speed table's 100
//! episodes (`trainer eval`'s of seed 1).

mod probe;

use anyhow::{anyhow, Result};
use probe::{arg, dagger, env_and_planner};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use sim::obs::{encode, Encoding};
use sim::{EnvConfig, Params, State, SwarmEnv};
use trainer::algo::nn::{Mlp, Workspace};
use trainer::algo::optim::Adam;
use trainer::env::normalize::RunningMeanStd;
use trainer::plan::{Planner, OUT_OF_RANGE_COST};

const SCALE: f64 = 100.0;

struct Value {
    net: Mlp,
    rms: RunningMeanStd,
}

/// What holding `a` for `hold` steps from `s` leads to: `Done(steps)` when every
/// swimmer is in, `Lost` when the swarm left the range or the episode ran out,
/// else the state after the hold.
enum After {
    Done(u32),
    Lost,
    Open(Box<State>, u32),
}

/// Holds `a` for `hold` steps on a copy of `s`.
fn hold(params: &Params, s: &State, a: f32, hold: u32) -> Result<After> {
    let mut c = s.clone();
    for k in 0..hold {
        let r = c.step(params, a)?;
        if c.absorbed_count() == c.len() {
            return Ok(After::Done(k + 1));
        }
        if r.terminated || r.truncated {
            return Ok(After::Lost);
        }
    }
    Ok(After::Open(Box::new(c), hold))
}

/// The `ego-sorted` observation of `s`.
fn observe(s: &State, out: &mut [f32]) -> Result<()> {
    encode(Encoding::EgoSorted, &s.view(), out).map_err(|e| anyhow!("{e:?}"))?;
    Ok(())
}

impl Value {
    fn cost(&self, s: &State, ws: &mut Workspace, raw: &mut [f32], x: &mut [f32]) -> Result<f64> {
        observe(s, raw)?;
        self.rms.normalize(raw, x);
        let mut v = [0.0f32];
        self.net.forward_one(x, ws, &mut v);
        Ok(SCALE * v[0] as f64)
    }

    /// The controller's angle in `s` (module docs).
    fn act(
        &self,
        planner: &Planner,
        params: &Params,
        s: &State,
        ws: &mut Workspace,
    ) -> Result<f32> {
        let mut raw = vec![0.0f32; 3 * s.len() + 1];
        let mut x = raw.clone();
        let mut best = (f64::INFINITY, None);
        for (a, h) in planner.candidate_angles(s, planner.baseline()) {
            let c = match hold(params, s, a, h)? {
                After::Done(k) => k as f64,
                After::Lost => OUT_OF_RANGE_COST,
                After::Open(c, k) => k as f64 + self.cost(&c, ws, &mut raw, &mut x)?,
            };
            if c < best.0 || best.1.is_none() {
                best = (c, Some(a));
            }
        }
        Ok(best.1.unwrap_or(0.0))
    }
}

/// An episode's samples (observation after a hold, its cost-to-go in hundreds of
/// steps), its steps and whether every swimmer got in.
type Episode = probe::Episode<(Vec<f32>, f32)>;

/// One training (labelled) or evaluation episode, steered by the planner (`value`
/// None) or the controller.
fn episode(
    env: EnvConfig,
    planner: &Planner,
    value: Option<&Value>,
    seed: u64,
    label: bool,
) -> Result<Episode> {
    let mut e = SwarmEnv::new(env)?;
    e.reset(Some(seed))?;
    let params = env.params;
    let mut ws = Workspace::new(1, 1);
    let mut out = Vec::new();
    let mut raw = vec![0.0f32; env.obs_len()];
    loop {
        let s = e.state().clone();
        let mut planner_angle = 0.0;
        if label || value.is_none() {
            let (c, _) = planner.candidates(&s)?;
            planner_angle = trainer::plan::choose(&c).angle;
            if label {
                let angles = planner.candidate_angles(&s, planner.baseline());
                for (&(a, h), c) in angles.iter().zip(&c) {
                    if c.cost >= OUT_OF_RANGE_COST {
                        continue;
                    }
                    if let After::Open(after, k) = hold(&params, &s, a, h)? {
                        observe(&after, &mut raw)?;
                        out.push((raw.clone(), ((c.cost - k as f64) / SCALE) as f32));
                    }
                }
            }
        }
        let a = match value {
            Some(v) => v.act(planner, &params, &s, &mut ws)?,
            None => planner_angle,
        };
        let r = e.step_state(a)?;
        if r.terminated || r.truncated {
            break;
        }
    }
    let s = e.state();
    Ok((out, s.steps, s.absorbed_count() == s.len()))
}

/// 20 epochs of squared error; returns the mean absolute error in steps.
fn fit(value: &mut Value, adam: &mut Adam, data: &[(Vec<f32>, f32)], rng: &mut Pcg64) -> f64 {
    let len = value.net.input_len();
    let mb = 256;
    let x: Vec<Vec<f32>> = data
        .iter()
        .map(|(o, _)| {
            let mut n = vec![0.0; len];
            value.rms.normalize(o, &mut n);
            n
        })
        .collect();
    let mut order: Vec<usize> = (0..data.len()).collect();
    let mut ws = Workspace::new(mb, 1);
    let mut xb = vec![0.0f32; len * mb];
    let mut d = vec![0.0f32; mb];
    let mut grad = vec![0.0f32; value.net.params().len()];
    for _ in 0..20 {
        order.shuffle(rng);
        for chunk in order.chunks(mb) {
            let m = chunk.len();
            for (k, &j) in chunk.iter().enumerate() {
                xb[k * len..(k + 1) * len].copy_from_slice(&x[j]);
            }
            value.net.forward(&xb[..m * len], m, &mut ws);
            for (k, &j) in chunk.iter().enumerate() {
                d[k] = 2.0 * (ws.output(m)[k] - data[j].1) / m as f32;
            }
            value
                .net
                .backward(&xb[..m * len], m, &mut ws, &d[..m], &mut grad);
            adam.step(1e-3, &mut [value.net.params_mut()], &[&grad[..]]);
        }
    }
    let mut one = Workspace::new(1, 1);
    let mut v = [0.0f32];
    let mut err = 0.0f64;
    for (xs, (_, t)) in x.iter().zip(data) {
        value.net.forward_one(xs, &mut one, &mut v);
        err += ((v[0] - t).abs() as f64) * SCALE;
    }
    err / data.len().max(1) as f64
}

fn main() -> Result<()> {
    let swimmers: usize = arg(1, "SWIMMERS", 16)?;
    let rounds: u32 = arg(2, "ROUNDS", 10)?;
    let seed: u64 = arg(3, "SEED", 1)?;
    let (env, planner) = env_and_planner(swimmers)?;
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut value = Value {
        net: Mlp::orthogonal(env.obs_len(), 1, 1.0, &mut rng),
        rms: RunningMeanStd::new(env.obs_len()),
    };
    let mut adam = Adam::new(value.net.params().len(), 1e-5);
    dagger(
        seed,
        rounds,
        env.obs_len(),
        &mut value,
        |steer, sd, label| episode(env, &planner, steer, sd, label),
        |(obs, _)| obs,
        |v, rms| v.rms = rms,
        |v, data| format!("value error {:.2} steps", fit(v, &mut adam, data, &mut rng)),
    )
}
