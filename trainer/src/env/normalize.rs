//! Running statistics of gymnasium's `NormalizeObservation` and `NormalizeReward`
//! wrappers, with cleanRL's clipping to [-10, 10].
//!
//! As gymnasium's `RunningMeanStd`, the statistics start at count 1e-4, mean 0, variance 1
//! and merge each batch with the parallel-variance formula. They are kept in f64 (the
//! count reaches millions); normalised values are f32.

use serde::{Deserialize, Serialize};

/// Added to the variance before the square root (gymnasium's `epsilon`).
pub const NORM_EPS: f64 = 1e-8;
/// Normalised observations and rewards are clipped to `[-CLIP, CLIP]` (cleanRL).
pub const CLIP: f32 = 10.0;

/// Running mean and (population) variance of vectors of a fixed length.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    /// Per-component mean.
    pub mean: Vec<f64>,
    /// Per-component variance.
    pub var: Vec<f64>,
    /// Number of samples merged so far, plus the initial 1e-4.
    pub count: f64,
}

impl RunningMeanStd {
    /// Statistics of `len`-vectors before any sample: count 1e-4, mean 0, variance 1.
    pub fn new(len: usize) -> Self {
        RunningMeanStd {
            mean: vec![0.0; len],
            var: vec![1.0; len],
            count: 1e-4,
        }
    }

    /// Length of the vectors.
    pub fn len(&self) -> usize {
        self.mean.len()
    }

    /// True for statistics of empty vectors.
    pub fn is_empty(&self) -> bool {
        self.mean.is_empty()
    }

    /// Merges one sample (a batch of one: batch variance 0), as the single-environment
    /// wrappers do on every step.
    pub fn update_one(&mut self, x: &[f32]) {
        let tot = self.count + 1.0;
        for ((m, v), xi) in self.mean.iter_mut().zip(self.var.iter_mut()).zip(x) {
            let delta = *xi as f64 - *m;
            *m += delta / tot;
            // M2 = var*count + 0*1 + delta^2 * count * 1 / tot
            *v = (*v * self.count + delta * delta * self.count / tot) / tot;
        }
        self.count = tot;
    }

    /// Merges a batch given by its mean, population variance and size.
    pub fn update_from_moments(&mut self, batch_mean: &[f64], batch_var: &[f64], batch_count: f64) {
        let tot = self.count + batch_count;
        for i in 0..self.mean.len() {
            let delta = batch_mean[i] - self.mean[i];
            let m2 = self.var[i] * self.count
                + batch_var[i] * batch_count
                + delta * delta * self.count * batch_count / tot;
            self.mean[i] += delta * batch_count / tot;
            self.var[i] = m2 / tot;
        }
        self.count = tot;
    }

    /// The statistics of the union of the samples of `self` and `other` (parallel merge);
    /// used to freeze one normaliser from several environments' statistics.
    pub fn merged(&self, other: &RunningMeanStd) -> RunningMeanStd {
        let mut m = self.clone();
        m.update_from_moments(&other.mean, &other.var, other.count);
        m
    }

    /// `clip((x - mean) / sqrt(var + 1e-8), -10, 10)` into `out`.
    pub fn normalize(&self, x: &[f32], out: &mut [f32]) {
        for (((o, xi), m), v) in out.iter_mut().zip(x).zip(&self.mean).zip(&self.var) {
            let z = ((*xi as f64 - *m) / (*v + NORM_EPS).sqrt()) as f32;
            *o = z.clamp(-CLIP, CLIP);
        }
    }
}

/// gymnasium's `NormalizeReward` for one environment: scales each reward by the running
/// standard deviation of a discounted return.
///
/// The return is `G = G * gamma * (1 - terminated) + r`, updated before the reward is
/// scaled; it restarts from the terminal reward on termination and runs on through a
/// truncation (gymnasium's formula, kept by cleanRL).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RewardScaler {
    /// Running statistics of the discounted return.
    pub return_rms: RunningMeanStd,
    /// The discounted return `G`.
    pub discounted: f64,
    /// Discount factor.
    pub gamma: f64,
}

impl RewardScaler {
    /// A scaler with discount `gamma` and fresh statistics.
    pub fn new(gamma: f64) -> Self {
        RewardScaler {
            return_rms: RunningMeanStd::new(1),
            discounted: 0.0,
            gamma,
        }
    }

    /// Updates the return with the step's raw reward and returns the scaled reward,
    /// clipped to [-10, 10].
    pub fn scale(&mut self, reward: f64, terminated: bool) -> f32 {
        let keep = if terminated { 0.0 } else { 1.0 };
        self.discounted = self.discounted * self.gamma * keep + reward;
        let rms = &mut self.return_rms;
        let tot = rms.count + 1.0;
        let delta = self.discounted - rms.mean[0];
        rms.mean[0] += delta / tot;
        rms.var[0] = (rms.var[0] * rms.count + delta * delta * rms.count / tot) / tot;
        rms.count = tot;
        let r = (reward / (self.return_rms.var[0] + NORM_EPS).sqrt()) as f32;
        r.clamp(-CLIP, CLIP)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_stats_match_hand_computation() {
        let mut rms = RunningMeanStd::new(1);
        rms.update_one(&[2.0]);
        // count 1.0001; mean = 2/1.0001; var = (1e-4 + 4 * 1e-4 / 1.0001) / 1.0001.
        let c = 1.0001f64;
        assert!((rms.mean[0] - 2.0 / c).abs() < 1e-12);
        assert!((rms.var[0] - (1e-4 + 4.0 * 1e-4 / c) / c).abs() < 1e-12);
        assert!((rms.count - c).abs() < 1e-12);

        // A batch of 2 (values 1 and 3) after that: batch mean 2, variance 1.
        rms.update_from_moments(&[2.0], &[1.0], 2.0);
        let mean1 = 2.0 / c;
        let var1 = (1e-4 + 4.0 * 1e-4 / c) / c;
        let tot = c + 2.0;
        let delta = 2.0 - mean1;
        let mean2 = mean1 + delta * 2.0 / tot;
        let var2 = (var1 * c + 1.0 * 2.0 + delta * delta * c * 2.0 / tot) / tot;
        assert!((rms.mean[0] - mean2).abs() < 1e-12);
        assert!((rms.var[0] - var2).abs() < 1e-12);
    }

    #[test]
    fn many_samples_converge_to_sample_moments() {
        let mut rms = RunningMeanStd::new(2);
        let xs: Vec<[f32; 2]> = (0..1000)
            .map(|i| [i as f32, (i % 7) as f32 * 2.0])
            .collect();
        for x in &xs {
            rms.update_one(x);
        }
        let mean0 = 499.5;
        let var0 = (1000.0f64 * 1000.0 - 1.0) / 12.0;
        assert!((rms.mean[0] - mean0).abs() < 1e-3);
        assert!((rms.var[0] - var0).abs() / var0 < 1e-4);
        // Merging two halves equals the whole (up to the doubled 1e-4 prior count).
        let mut a = RunningMeanStd::new(2);
        let mut b = RunningMeanStd::new(2);
        for x in &xs[..400] {
            a.update_one(x);
        }
        for x in &xs[400..] {
            b.update_one(x);
        }
        let m = a.merged(&b);
        assert!(
            (m.mean[0] - rms.mean[0]).abs() < 1e-3,
            "{} vs {}",
            m.mean[0],
            rms.mean[0]
        );
        assert!(
            (m.var[1] - rms.var[1]).abs() < 1e-5,
            "{} vs {}",
            m.var[1],
            rms.var[1]
        );
    }

    #[test]
    fn normalize_clips() {
        let rms = RunningMeanStd {
            mean: vec![1.0, 0.0],
            var: vec![4.0, 1e-6],
            count: 5.0,
        };
        let mut out = [0.0; 2];
        rms.normalize(&[5.0, 1.0], &mut out);
        assert!((out[0] as f64 - 4.0 / (4.0f64 + 1e-8).sqrt()).abs() < 1e-6);
        assert_eq!(out[1], 10.0);
    }

    #[test]
    fn reward_return_resets_on_termination_only() {
        let mut s = RewardScaler::new(0.5);
        s.scale(1.0, false);
        assert_eq!(s.discounted, 1.0);
        s.scale(2.0, false);
        assert_eq!(s.discounted, 2.5);
        // Truncation is not passed as termination: the return runs on.
        s.scale(0.0, false);
        assert_eq!(s.discounted, 1.25);
        // Termination drops the past before the terminal reward is added.
        s.scale(3.0, true);
        assert_eq!(s.discounted, 3.0);
        // The scale uses the variance after the update: check the first step by hand.
        let mut t = RewardScaler::new(0.99);
        let r = t.scale(1.0, false);
        let c = 1.0001f64;
        let var = (1e-4 + 1e-4 / c) / c;
        assert!((r as f64 - (1.0 / (var + 1e-8).sqrt()).min(10.0)).abs() < 1e-5);
    }
}
