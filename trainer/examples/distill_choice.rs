//! Probe: a student that chooses among the planner's candidate angles instead of
//! regressing one angle (README "What limits the distilled policy").
//!
//!     cargo run --release -p trainer --example distill_choice -- [SWIMMERS] [ROUNDS] [SEED] [choice|cost]
//!
//! env-2, `ego-sorted` observations. The planner's candidates fall into 15 classes
//! that a controller can compute without the model's future: the baseline's angle,
//! the 8 fan offsets around it, and the straight-in angles of the 6 free swimmers
//! farthest out (farthest first). The student is the trainer's 64 x 64 MLP with one
//! logit per class. Its label in a state is the set of classes of the planner's best
//! cost (exact ties), and the fit maximises the probability of that set (softmax over
//! the classes present). DAgger as `trainer distill`: round 0 the planner steers the
//! 100 training episodes, then the student; the planner labels every state visited;
//! 20 epochs of Adam over all labels after each round. The student applies the angle
//! of its highest logit among the classes present. Evaluated on the speed table's 100
//! episodes (`trainer eval`'s of seed 1) after every round.
//!
//! `cost` instead regresses each class's cost less the baseline class's (clipped to
//! +-30 steps; squared error) and applies the class of the lowest predicted cost.
//! The planner is the speed table's (16 candidates: the baseline's angle twice).

mod probe;

use anyhow::{anyhow, Result};
use probe::{arg, dagger, env_and_planner, Episode};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use sim::{EnvConfig, State, SwarmEnv};
use trainer::algo::nn::{Mlp, Workspace};
use trainer::algo::optim::Adam;
use trainer::env::normalize::RunningMeanStd;
use trainer::plan::Planner;

/// Classes: 0 the baseline's angle, 1..=8 the fan, 9..=14 straight in.
const K: usize = 15;

/// The class of each candidate of the search's order (module docs of `plan`): the
/// baseline's angle held 1 and `hold` steps are one class.
fn class_of(index: usize) -> usize {
    index.saturating_sub(1)
}

/// Per class, the angle (None when absent: fewer free swimmers than straight-in slots).
fn class_angles(planner: &Planner, state: &State) -> [Option<f32>; K] {
    let mut out = [None; K];
    for (i, &(a, _)) in planner
        .candidate_angles(state, planner.baseline())
        .iter()
        .enumerate()
        .take(K + 1)
    {
        out[class_of(i)] = Some(a);
    }
    out
}

/// Per class, the angle and the planner's cost (None and infinite when absent), from
/// one search: the angles are [`class_angles`]'s.
fn classes(planner: &Planner, state: &State) -> Result<([Option<f32>; K], [f64; K])> {
    let (c, _) = planner.candidates(state)?;
    let mut angles = [None; K];
    let mut costs = [f64::INFINITY; K];
    for (i, c) in c.iter().enumerate().take(K + 1) {
        let k = class_of(i);
        angles[k] = Some(c.angle);
        costs[k] = costs[k].min(c.cost);
    }
    Ok((angles, costs))
}

struct Student {
    net: Mlp,
    rms: RunningMeanStd,
    mode: Mode,
}

impl Student {
    fn choose(&self, obs: &[f32], present: &[Option<f32>; K], ws: &mut Workspace) -> f32 {
        let mut x = vec![0.0f32; obs.len()];
        self.rms.normalize(obs, &mut x);
        let mut logits = [0.0f32; K];
        self.net.forward_one(&x, ws, &mut logits);
        if self.mode == Mode::Cost {
            for l in &mut logits {
                *l = -*l;
            }
        }
        let mut best: Option<(f32, f32)> = None;
        for (l, a) in logits.iter().zip(present) {
            if let Some(a) = a {
                if best.is_none_or(|(b, _)| *l > b) {
                    best = Some((*l, *a));
                }
            }
        }
        best.map_or(0.0, |(_, a)| a)
    }
}

/// One labelled sample: observation, classes present, classes of the best cost.
#[derive(Clone)]
struct Sample {
    obs: Vec<f32>,
    present: [bool; K],
    best: [bool; K],
    /// Per class, its cost less the baseline class's, clipped to +-CLIP, in tens of
    /// steps (0 when absent).
    gap: [f32; K],
}

/// How the student learns from the planner's costs.
#[derive(Clone, Copy, PartialEq)]
enum Mode {
    /// The probability of the set of best classes.
    Choice,
    /// Each class's cost against the baseline class's (squared error); it applies the
    /// class of the lowest predicted cost.
    Cost,
}

/// The clip of the cost differences `cost` regresses (steps).
const CLIP: f64 = 30.0;

/// One training (labelled) or evaluation episode, steered by the planner (`student`
/// None) or the student: its samples, steps and whether every swimmer got in.
fn episode(
    env: EnvConfig,
    planner: &Planner,
    student: Option<&Student>,
    seed: u64,
    label: bool,
) -> Result<Episode<Sample>> {
    let mut e = SwarmEnv::new(env)?;
    e.reset(Some(seed))?;
    let mut raw = vec![0.0f32; env.obs_len()];
    let mut ws = Workspace::new(1, K);
    let mut out = Vec::new();
    loop {
        e.observe(&mut raw)?;
        let searched = if label || student.is_none() {
            Some(classes(planner, e.state())?)
        } else {
            None
        };
        let angles = match &searched {
            Some((angles, _)) => *angles,
            None => class_angles(planner, e.state()),
        };
        let planner_angle = if let Some((_, costs)) = searched {
            let min = costs.iter().copied().fold(f64::INFINITY, f64::min);
            let mut s = Sample {
                obs: raw.clone(),
                present: [false; K],
                best: [false; K],
                gap: [0.0; K],
            };
            for k in 0..K {
                s.present[k] = angles[k].is_some();
                s.best[k] = costs[k].is_finite() && costs[k] <= min;
                if s.present[k] {
                    s.gap[k] = ((costs[k] - costs[0]).clamp(-CLIP, CLIP) / 10.0) as f32;
                }
            }
            let first = s.best.iter().position(|&b| b).unwrap_or(0);
            if label {
                out.push(s);
            }
            angles[first].unwrap_or(0.0)
        } else {
            0.0
        };
        let a = match student {
            Some(st) => st.choose(&raw, &angles, &mut ws),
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

/// Softmax over the present classes; loss `-ln sum_{best} p`, its gradient per logit.
fn set_loss(logits: &[f32], s: &Sample, d: &mut [f32], mode: Mode) -> f64 {
    if mode == Mode::Cost {
        let mut l = 0.0f64;
        for k in 0..K {
            let e = if s.present[k] {
                logits[k] - s.gap[k]
            } else {
                0.0
            };
            d[k] = 2.0 * e / K as f32;
            l += (e * e) as f64 / K as f64;
        }
        return l;
    }
    let max = logits
        .iter()
        .zip(&s.present)
        .filter(|(_, &p)| p)
        .map(|(l, _)| *l as f64)
        .fold(f64::NEG_INFINITY, f64::max);
    let mut p = [0.0f64; K];
    let (mut z, mut zb) = (0.0f64, 0.0f64);
    for k in 0..K {
        if s.present[k] {
            p[k] = (logits[k] as f64 - max).exp();
            z += p[k];
            if s.best[k] {
                zb += p[k];
            }
        }
    }
    for k in 0..K {
        let pk = p[k] / z;
        let qk = if s.best[k] { p[k] / zb } else { 0.0 };
        d[k] = (pk - qk) as f32;
    }
    -(zb / z).ln()
}

fn fit(student: &mut Student, adam: &mut Adam, data: &[Sample], rng: &mut Pcg64) -> (f64, f64) {
    let len = student.net.input_len();
    let mb = 256;
    let mut order: Vec<usize> = (0..data.len()).collect();
    let mut ws = Workspace::new(mb, K);
    let mut xb = vec![0.0f32; len * mb];
    let mut d = vec![0.0f32; K * mb];
    let mut grad = vec![0.0f32; student.net.params().len()];
    let x: Vec<Vec<f32>> = data
        .iter()
        .map(|s| {
            let mut o = vec![0.0; len];
            student.rms.normalize(&s.obs, &mut o);
            o
        })
        .collect();
    for _ in 0..20 {
        order.shuffle(rng);
        for chunk in order.chunks(mb) {
            let m = chunk.len();
            for (k, &j) in chunk.iter().enumerate() {
                xb[k * len..(k + 1) * len].copy_from_slice(&x[j]);
            }
            student.net.forward(&xb[..m * len], m, &mut ws);
            let out = ws.output(m).to_vec();
            for (k, &j) in chunk.iter().enumerate() {
                set_loss(
                    &out[k * K..(k + 1) * K],
                    &data[j],
                    &mut d[k * K..(k + 1) * K],
                    student.mode,
                );
                for v in &mut d[k * K..(k + 1) * K] {
                    *v /= m as f32;
                }
            }
            student
                .net
                .backward(&xb[..m * len], m, &mut ws, &d[..m * K], &mut grad);
            adam.step(1e-3, &mut [student.net.params_mut()], &[&grad[..]]);
        }
    }
    // Figures: mean loss, share of states whose top present class is a best one.
    let (mut loss, mut hit) = (0.0f64, 0usize);
    let mut one = Workspace::new(1, K);
    let mut logits = [0.0f32; K];
    let mut dd = [0.0f32; K];
    for (s, xs) in data.iter().zip(&x) {
        student.net.forward_one(xs, &mut one, &mut logits);
        loss += set_loss(&logits, s, &mut dd, student.mode);
        let sign = if student.mode == Mode::Cost {
            -1.0
        } else {
            1.0
        };
        let top = (0..K)
            .filter(|&k| s.present[k])
            .max_by(|&a, &b| (sign * logits[a]).total_cmp(&(sign * logits[b])))
            .unwrap_or(0);
        hit += usize::from(s.best[top]);
    }
    let n = data.len().max(1) as f64;
    (loss / n, hit as f64 / n)
}

fn main() -> Result<()> {
    let swimmers: usize = arg(1, "SWIMMERS", 16)?;
    let rounds: u32 = arg(2, "ROUNDS", 10)?;
    let seed: u64 = arg(3, "SEED", 1)?;
    let mode = match std::env::args().nth(4).as_deref() {
        None | Some("choice") => Mode::Choice,
        Some("cost") => Mode::Cost,
        Some(m) => return Err(anyhow!("MODE is choice or cost, got {m}")),
    };
    let (env, planner) = env_and_planner(swimmers)?;
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut student = Student {
        net: Mlp::orthogonal(env.obs_len(), K, 0.01, &mut rng),
        rms: RunningMeanStd::new(env.obs_len()),
        mode,
    };
    let mut adam = Adam::new(student.net.params().len(), 1e-5);
    dagger(
        seed,
        rounds,
        env.obs_len(),
        &mut student,
        |steer, sd, label| episode(env, &planner, steer, sd, label),
        |s| &s.obs,
        |st, rms| st.rms = rms,
        |st, data| {
            let (loss, hit) = fit(st, &mut adam, data, &mut rng);
            format!("fit loss {loss:.3}, top class best in {:.0}%", 100.0 * hit)
        },
    )
}
