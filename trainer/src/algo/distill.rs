//! Behaviour cloning of the actor's mean: regression of the policy network on labelled
//! actions (a teacher's, e.g. the planning reference's) with a wrapped-angle loss.
//!
//! # The loss
//!
//! Actions are angles, so the error between the actor's mean `mu` and a label `a` is
//! measured on the circle: `L = mean_j (1 - cos(mu_j - a_j))`, with gradient
//! `dL/dmu_j = sin(mu_j - a_j) / n` ([`wrapped_angle_loss`]). It is `(mu - a)^2 / 2` for
//! small errors, does not see a full turn, and is bounded, so a label the network cannot
//! follow (a teacher's choice between near-equal candidates) pulls with at most unit
//! force. The gradient then flows through [`Mlp::backward`] and one [`Adam`] over the
//! actor's parameters.
//!
//! # Tied labels
//!
//! A teacher may find several actions equally good (the planning reference's candidates
//! often finish in the same number of steps). A sample can carry those as
//! alternatives ([`Dataset::push_with`]): its loss is then that of the acceptable angle
//! nearest the actor's mean, so the fit is free to settle on any of them instead of
//! being pulled to the one the teacher happened to list first. Without alternatives
//! every figure and gradient is the plain loss's, bit for bit.
//!
//! # Inputs
//!
//! The observations are normalised as the policy sees them at run time (the frozen
//! statistics of a deployed policy): `clip((x - mean) / sqrt(var + 1e-8), -10, 10)`
//! with the mean and variance of the whole dataset ([`dataset_statistics`], a
//! [`RunningMeanStd`] so that the trainer's environments and the exported controller
//! take them as they are).

use rand::seq::SliceRandom;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use super::nn::{Mlp, Workspace};
use super::optim::Adam;
use crate::env::normalize::RunningMeanStd;

/// Labelled observations: column `j` of `obs` (raw, `obs_len` values) was labelled with
/// `actions[j]`, and also accepts the angles `alternatives[j]` (module docs, "Tied
/// labels"; empty for most datasets).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Dataset {
    /// Length of one observation.
    pub obs_len: usize,
    /// Raw observations, `obs_len x len()` column-major.
    pub obs: Vec<f32>,
    /// One label per observation (rad).
    pub actions: Vec<f32>,
    /// Either empty (no sample has alternatives) or one list per observation: other
    /// angles (rad) as good as its label.
    pub alternatives: Vec<Vec<f32>>,
}

impl Dataset {
    /// An empty dataset of `obs_len`-long observations.
    pub fn new(obs_len: usize) -> Self {
        Dataset {
            obs_len,
            ..Default::default()
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// True with no sample.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Appends every sample of `other` (same observation length).
    ///
    /// # Panics
    /// If the observation lengths differ.
    pub fn extend(&mut self, other: &Dataset) {
        assert_eq!(self.obs_len, other.obs_len, "datasets of different inputs");
        if !other.alternatives.is_empty() || !self.alternatives.is_empty() {
            let n = self.actions.len() + other.actions.len();
            self.padded_alternatives()
                .extend(other.alternatives.iter().cloned());
            self.alternatives.resize(n, Vec::new());
        }
        self.obs.extend_from_slice(&other.obs);
        self.actions.extend_from_slice(&other.actions);
    }

    /// The alternatives, one (perhaps empty) list for every sample so far.
    fn padded_alternatives(&mut self) -> &mut Vec<Vec<f32>> {
        self.alternatives.resize(self.actions.len(), Vec::new());
        &mut self.alternatives
    }

    /// Appends one sample.
    pub fn push(&mut self, obs: &[f32], action: f32) {
        self.push_with(obs, action, &[]);
    }

    /// Appends one sample whose label is `action` or, as well, any of `alternatives`.
    pub fn push_with(&mut self, obs: &[f32], action: f32, alternatives: &[f32]) {
        if !alternatives.is_empty() || !self.alternatives.is_empty() {
            self.padded_alternatives().push(alternatives.to_vec());
        }
        self.obs.extend_from_slice(&obs[..self.obs_len]);
        self.actions.push(action);
    }

    /// Sample `j`'s alternatives (empty when it has none).
    pub fn alternatives_of(&self, j: usize) -> &[f32] {
        self.alternatives.get(j).map_or(&[], Vec::as_slice)
    }
}

/// The acceptable label nearest `mu` on the circle: `label`, or the first of
/// `alternatives` strictly nearer (largest `cos(mu - a)`).
///
/// ```
/// use trainer::algo::distill::nearest_label;
/// assert_eq!(nearest_label(0.1, 1.0, &[]), 1.0);
/// assert_eq!(nearest_label(0.1, 1.0, &[-0.2, 3.0]), -0.2);
/// // Across the jump at pi: 3.0 is nearer to -3.0 than 2.0 is.
/// assert_eq!(nearest_label(-3.0, 2.0, &[3.0]), 3.0);
/// ```
pub fn nearest_label(mu: f32, label: f32, alternatives: &[f32]) -> f32 {
    if alternatives.is_empty() {
        return label;
    }
    let closeness = |a: f32| libm::cos((mu as f64) - (a as f64));
    let mut best = (closeness(label), label);
    for &a in alternatives {
        let c = closeness(a);
        if c > best.0 {
            best = (c, a);
        }
    }
    best.1
}

/// The regression's settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitConfig {
    /// Passes over the dataset.
    pub epochs: usize,
    /// Samples per Adam step.
    pub minibatch: usize,
    /// Adam's learning rate (constant).
    pub learning_rate: f64,
}

/// What a fit reached, over the whole dataset after its last epoch.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitStats {
    /// Mean of `1 - cos(mu - a)`.
    pub loss: f64,
    /// Mean of `|wrap(c - a)|` (rad), `c = clip(mu, -pi, pi)` the angle the controller
    /// applies (cleanRL's `ClipAction`).
    pub mean_abs_error: f64,
    /// Share of samples with `|wrap(c - a)| < 0.1` rad.
    pub within_0_1: f64,
    /// Share of samples whose mean lies outside `[-pi, pi]` (the environment clips it).
    pub outside_pi: f64,
}

/// `mean_j (1 - cos(mu_j - a_j))` over the `n = mu.len()` samples; writes its gradient
/// `sin(mu_j - a_j) / n` into `d_mu`.
///
/// ```
/// use trainer::algo::distill::wrapped_angle_loss;
/// let mut d = [0.0f32; 2];
/// // A full turn is no error; a half turn is the largest one.
/// let l = wrapped_angle_loss(&[0.5, 0.0], &[0.5 + 2.0 * std::f32::consts::PI, std::f32::consts::PI], &mut d);
/// assert!((l - 1.0).abs() < 1e-6);
/// assert!(d[0].abs() < 1e-6 && d[1].abs() < 1e-6);
/// ```
pub fn wrapped_angle_loss(mu: &[f32], a: &[f32], d_mu: &mut [f32]) -> f64 {
    let n = mu.len().max(1) as f64;
    let mut sum = 0.0f64;
    for ((m, t), d) in mu.iter().zip(a).zip(d_mu.iter_mut()) {
        let e = (*m as f64) - (*t as f64);
        sum += 1.0 - libm::cos(e);
        *d = (libm::sin(e) / n) as f32;
    }
    sum / n
}

/// The mean and population variance of the dataset's observations, as the statistics
/// a policy normalises with (count: the number of samples, plus gymnasium's 1e-4).
pub fn dataset_statistics(ds: &Dataset) -> RunningMeanStd {
    let len = ds.obs_len;
    let n = ds.len();
    let mut rms = RunningMeanStd::new(len);
    if n == 0 {
        return rms;
    }
    let mut mean = vec![0.0f64; len];
    for col in ds.obs.chunks_exact(len) {
        for (m, x) in mean.iter_mut().zip(col) {
            *m += *x as f64;
        }
    }
    for m in &mut mean {
        *m /= n as f64;
    }
    let mut var = vec![0.0f64; len];
    for col in ds.obs.chunks_exact(len) {
        for ((v, m), x) in var.iter_mut().zip(&mean).zip(col) {
            let d = *x as f64 - m;
            *v += d * d;
        }
    }
    for v in &mut var {
        *v /= n as f64;
    }
    rms.update_from_moments(&mean, &var, n as f64);
    rms
}

/// The dataset's observations normalised with `rms` (`obs_len x len()`).
fn normalised(ds: &Dataset, rms: &RunningMeanStd) -> Vec<f32> {
    let len = ds.obs_len;
    let mut out = vec![0.0f32; ds.obs.len()];
    for (src, dst) in ds.obs.chunks_exact(len).zip(out.chunks_exact_mut(len)) {
        rms.normalize(src, dst);
    }
    out
}

/// The actor's figures over the whole dataset (see [`FitStats`]).
///
/// A sample with alternatives is measured against its acceptable label nearest the mean.
pub fn evaluate_fit(actor: &Mlp, rms: &RunningMeanStd, ds: &Dataset) -> FitStats {
    evaluate_normalised(actor, &normalised(ds, rms), ds)
}

fn evaluate_normalised(actor: &Mlp, x: &[f32], ds: &Dataset) -> FitStats {
    let len = actor.input_len();
    let actions = &ds.actions;
    let n = actions.len();
    let chunk = 4096;
    let mut ws = Workspace::new(chunk, 1);
    let (mut loss, mut abs, mut within, mut outside) = (0.0f64, 0.0f64, 0usize, 0usize);
    let mut start = 0;
    while start < n {
        let end = (start + chunk).min(n);
        let m = end - start;
        actor.forward(&x[start * len..end * len], m, &mut ws);
        for (k, (mu, a)) in ws.output(m).iter().zip(&actions[start..end]).enumerate() {
            let a = &nearest_label(*mu, *a, ds.alternatives_of(start + k));
            // The error of the angle the controller applies: the mean clipped to
            // [-pi, pi] (a mean of pi + 0.2 for a label of -pi + 0.2 is 0.4 rad off).
            let applied = mu.clamp(-core::f32::consts::PI, core::f32::consts::PI);
            let e = sim::angle::wrap(applied - *a) as f64;
            loss += 1.0 - libm::cos((*mu as f64) - (*a as f64));
            abs += e.abs();
            within += usize::from(e.abs() < 0.1);
            outside += usize::from(mu.abs() > core::f32::consts::PI);
        }
        start = end;
    }
    let d = n.max(1) as f64;
    FitStats {
        loss: loss / d,
        mean_abs_error: abs / d,
        within_0_1: within as f64 / d,
        outside_pi: outside as f64 / d,
    }
}

/// Fits `actor`'s output to the dataset's labels: `cfg.epochs` passes of shuffled
/// minibatches (the order from `rng`), each an Adam step (`adam` covers the actor's
/// parameters) on [`wrapped_angle_loss`] of the observations normalised with `rms`.
/// `progress(epoch, mean loss of the epoch's minibatches)` is called after every epoch.
/// Deterministic for a given state of `actor`, `adam` and `rng`.
///
/// # Panics
/// If `adam` does not cover the actor, or the dataset's observations do not fit it.
pub fn fit(
    actor: &mut Mlp,
    adam: &mut Adam,
    rms: &RunningMeanStd,
    ds: &Dataset,
    cfg: &FitConfig,
    rng: &mut Pcg64,
    mut progress: impl FnMut(usize, f64),
) -> FitStats {
    assert_eq!(
        actor.input_len(),
        ds.obs_len,
        "the actor does not take these observations"
    );
    assert!(
        adam.covers(actor.params().len()),
        "Adam does not cover the actor"
    );
    let len = ds.obs_len;
    let n = ds.len();
    let x = normalised(ds, rms);
    let mb = cfg.minibatch.clamp(1, n.max(1));
    let mut ws = Workspace::new(mb, 1);
    let mut order: Vec<usize> = (0..n).collect();
    let mut xb = vec![0.0f32; len * mb];
    let mut ab = vec![0.0f32; mb];
    let mut d_mu = vec![0.0f32; mb];
    let mut grad = vec![0.0f32; actor.params().len()];
    for epoch in 0..cfg.epochs {
        order.shuffle(rng);
        let (mut sum, mut batches) = (0.0f64, 0usize);
        for chunk in order.chunks(mb) {
            let m = chunk.len();
            for (k, &j) in chunk.iter().enumerate() {
                xb[k * len..(k + 1) * len].copy_from_slice(&x[j * len..(j + 1) * len]);
                ab[k] = ds.actions[j];
            }
            actor.forward(&xb, m, &mut ws);
            if !ds.alternatives.is_empty() {
                // Each sample's target: its acceptable label nearest the current mean.
                for (k, &j) in chunk.iter().enumerate() {
                    ab[k] = nearest_label(ws.output(m)[k], ab[k], ds.alternatives_of(j));
                }
            }
            sum += wrapped_angle_loss(ws.output(m), &ab[..m], &mut d_mu[..m]);
            batches += 1;
            actor.backward(&xb, m, &mut ws, &d_mu[..m], &mut grad);
            adam.step(cfg.learning_rate, &mut [actor.params_mut()], &[&grad[..]]);
        }
        progress(epoch, sum / batches.max(1) as f64);
    }
    evaluate_normalised(actor, &x, ds)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::nn::standard_normal;
    use rand::SeedableRng;

    #[test]
    fn loss_matches_hand_computation() {
        let mut d = [0.0f32; 3];
        let l = wrapped_angle_loss(&[0.0, 1.0, -3.0], &[0.0, 0.0, 3.0], &mut d);
        // Errors 0, 1 and -6 (= 2 pi - 6 = 0.283 the short way round).
        let want = ((1.0 - 1f64.cos()) + (1.0 - 6f64.cos())) / 3.0;
        assert!((l - want).abs() < 1e-7, "{l} vs {want}");
        assert!((d[1] as f64 - 1f64.sin() / 3.0).abs() < 1e-7);
        assert!((d[2] as f64 - (-6f64).sin() / 3.0).abs() < 1e-7);
        assert!(d[2] > 0.0, "-6 rad is 0.28 rad short of the label: push up");
    }

    /// The loss through the network: its gradient against central differences of the
    /// loss in every 7th parameter (every layer, weights and biases).
    /// The fit's error figures are those of the clipped mean, the angle the controller
    /// applies: a mean of pi + 0.5 is no error on the circle for a label of -pi + 0.5,
    /// but the controller applies pi, 0.5 rad off.
    #[test]
    fn fit_figures_are_those_of_the_applied_angle() {
        use std::f32::consts::PI;
        let mut r = Pcg64::seed_from_u64(2);
        let mut net = Mlp::orthogonal(2, 1, 1.0, &mut r);
        // The output layer (its weights, then its bias, last) made the constant pi + 0.5.
        let p = net.params_mut();
        let len = p.len();
        let h = crate::algo::nn::HIDDEN;
        let out = &mut p[len - h - 1..];
        out.fill(0.0);
        out[h] = PI + 0.5;
        let mut ds = Dataset::new(2);
        ds.push(&[0.3, -1.0], 0.5 - PI);
        ds.push(&[-0.2, 0.4], PI - 0.25);
        let stats = evaluate_fit(&net, &dataset_statistics(&ds), &ds);
        assert_eq!(stats.outside_pi, 1.0);
        assert!((stats.mean_abs_error - 0.375).abs() < 1e-6, "{stats:?}");
        assert_eq!(stats.within_0_1, 0.0);
    }

    #[test]
    fn loss_gradient_through_the_network_matches_finite_differences() {
        let mut r = Pcg64::seed_from_u64(21);
        let (input, n) = (6, 10);
        let mut net = Mlp::orthogonal(input, 1, 1.0, &mut r);
        for p in net.params_mut() {
            *p += 0.05 * standard_normal(&mut r) as f32;
        }
        let x: Vec<f32> = (0..input * n)
            .map(|_| standard_normal(&mut r) as f32)
            .collect();
        // Labels anywhere on the circle, some a turn away from the outputs.
        let a: Vec<f32> = (0..n)
            .map(|j| {
                (3.0 * standard_normal(&mut r)
                    + if j % 3 == 0 {
                        std::f64::consts::TAU
                    } else {
                        0.0
                    }) as f32
            })
            .collect();
        let loss = |net: &Mlp| {
            let mut ws = Workspace::new(n, 1);
            net.forward(&x, n, &mut ws);
            let mut d = vec![0.0; n];
            wrapped_angle_loss(ws.output(n), &a, &mut d)
        };
        let mut ws = Workspace::new(n, 1);
        net.forward(&x, n, &mut ws);
        let mut d_mu = vec![0.0; n];
        wrapped_angle_loss(ws.output(n), &a, &mut d_mu);
        let mut grad = vec![0.0; net.params().len()];
        net.backward(&x, n, &mut ws, &d_mu, &mut grad);
        let h = 1e-2f32;
        let mut worst = 0.0f64;
        let mut nonzero = 0;
        for i in (0..net.params().len()).step_by(7) {
            let mut plus = net.clone();
            plus.params_mut()[i] += h;
            let mut minus = net.clone();
            minus.params_mut()[i] -= h;
            let fd = (loss(&plus) - loss(&minus)) / (2.0 * h as f64);
            worst = worst.max((fd - grad[i] as f64).abs() / (1e-3 + fd.abs()));
            nonzero += usize::from(fd.abs() > 1e-4);
        }
        assert!(nonzero > 50, "only {nonzero} parameters carry a gradient");
        assert!(worst < 2e-2, "worst relative gradient error {worst}");
    }

    #[test]
    fn statistics_are_the_datasets_moments() {
        let mut ds = Dataset::new(2);
        ds.push(&[1.0, 10.0], 0.0);
        ds.push(&[3.0, 10.0], 0.0);
        ds.push(&[5.0, 40.0], 0.0);
        let rms = dataset_statistics(&ds);
        assert!((rms.mean[0] - 3.0).abs() < 1e-4 && (rms.mean[1] - 20.0).abs() < 1e-3);
        // gymnasium's prior (count 1e-4, mean 0, variance 1) shifts them by about 1e-4.
        let close = |got: f64, want: f64| (got - want).abs() < 1e-3 * want;
        assert!(
            close(rms.var[0], 8.0 / 3.0) && close(rms.var[1], 200.0),
            "{rms:?}"
        );
        assert!((rms.count - 3.0).abs() < 1e-3);
    }

    /// A fit learns a smooth map of its inputs (labels `atan2` of two inputs, all
    /// around the circle) to within a few hundredths of a radian, and twice from the
    /// same state gives the same network bit for bit.
    #[test]
    fn fit_learns_a_smooth_angle_map_and_is_deterministic() {
        let mut r = Pcg64::seed_from_u64(5);
        let mut ds = Dataset::new(3);
        for _ in 0..2000 {
            let (u, v, w) = (
                standard_normal(&mut r) as f32,
                standard_normal(&mut r) as f32,
                standard_normal(&mut r) as f32,
            );
            // A label in (-2, 2): the network's output has no wrap to learn.
            ds.push(&[u, v, w], 2.0 * (0.7 * u - 0.3 * v).tanh());
        }
        let run = || {
            let mut rng = Pcg64::seed_from_u64(9);
            let mut net = Mlp::orthogonal(3, 1, 0.01, &mut rng);
            let mut adam = Adam::new(net.params().len(), 1e-5);
            let rms = dataset_statistics(&ds);
            let before = evaluate_fit(&net, &rms, &ds);
            let cfg = FitConfig {
                epochs: 40,
                minibatch: 64,
                learning_rate: 3e-3,
            };
            let mut losses = Vec::new();
            let after = fit(&mut net, &mut adam, &rms, &ds, &cfg, &mut rng, |_, l| {
                losses.push(l)
            });
            (before, after, net, losses)
        };
        let (before, after, net, losses) = run();
        assert!(before.mean_abs_error > 0.5, "{before:?}");
        assert!(after.mean_abs_error < 0.05, "{after:?}");
        assert!(
            after.within_0_1 > 0.9 && after.outside_pi == 0.0,
            "{after:?}"
        );
        assert!(losses.last() < losses.first());
        let (_, again, net2, _) = run();
        assert_eq!(after, again);
        assert_eq!(net, net2);
    }

    /// Two labels a radian either side of zero for the same inputs: the plain fit
    /// settles between them, at zero, a radian from both; given each other as
    /// alternatives, the fit settles on one of them (and the figures measure against
    /// the nearer). A dataset whose every sample has an empty list of alternatives
    /// (the fit's alternatives path) fits as one without, bit for bit.
    #[test]
    fn tied_labels_let_the_fit_choose_one() {
        let mut r = Pcg64::seed_from_u64(8);
        let (mut plain, mut tied) = (Dataset::new(2), Dataset::new(2));
        for j in 0..600 {
            let obs = [
                standard_normal(&mut r) as f32,
                standard_normal(&mut r) as f32,
            ];
            let a = if j % 2 == 0 { 1.0 } else { -1.0 };
            plain.push(&obs, a);
            tied.push_with(&obs, a, &[-a]);
        }
        let empty = Dataset {
            alternatives: vec![Vec::new(); 600],
            ..plain.clone()
        };
        assert!(tied.alternatives.len() == 600 && plain.alternatives.is_empty());
        let run = |ds: &Dataset| {
            let mut rng = Pcg64::seed_from_u64(4);
            let mut net = Mlp::orthogonal(2, 1, 0.01, &mut rng);
            let mut adam = Adam::new(net.params().len(), 1e-5);
            let cfg = FitConfig {
                epochs: 30,
                minibatch: 50,
                learning_rate: 3e-3,
            };
            let stats = fit(
                &mut net,
                &mut adam,
                &dataset_statistics(ds),
                ds,
                &cfg,
                &mut rng,
                |_, _| {},
            );
            (stats, net)
        };
        let (p, net_p) = run(&plain);
        assert!((p.mean_abs_error - 1.0).abs() < 0.1, "{p:?}");
        assert!((p.loss - (1.0 - 1f64.cos())).abs() < 0.05, "{p:?}");
        let (t, _) = run(&tied);
        assert!(t.mean_abs_error < 0.1 && t.loss < 0.01, "{t:?}");
        let (e, net_e) = run(&empty);
        assert_eq!((e, net_e), (p, net_p));
        // Appending keeps one list per sample, empty for the samples that had none.
        let mut joined = plain.clone();
        joined.extend(&tied);
        assert_eq!(joined.alternatives.len(), 1200);
        assert!(joined.alternatives_of(3).is_empty() && joined.alternatives_of(603) == [1.0]);
    }
}
