//! Adam as torch's `optim.Adam` (no weight decay, no amsgrad): bias-corrected moments, with
//! epsilon added to `sqrt(v) / sqrt(1 - beta2^t)` as torch does (not to `sqrt(v_hat)` inside
//! the root, and not before the bias correction).

use serde::{Deserialize, Serialize};

use super::kernels;
use super::pool::SharedSlice;

/// Adam's hyperparameters and moment estimates for one flat parameter vector.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// Decay of the first moment (torch default 0.9).
    pub beta1: f64,
    /// Decay of the second moment (torch default 0.999).
    pub beta2: f64,
    /// Added to the bias-corrected root of the second moment (cleanRL uses 1e-5).
    pub eps: f32,
    /// Steps taken so far (torch's `state["step"]`).
    pub step: u64,
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Adam {
    /// Fresh state for `len` parameters with torch's betas and the given epsilon.
    pub fn new(len: usize, eps: f32) -> Self {
        Adam {
            beta1: 0.9,
            beta2: 0.999,
            eps,
            step: 0,
            m: vec![0.0; len],
            v: vec![0.0; len],
        }
    }

    /// True when both moments cover `len` parameters.
    pub fn covers(&self, len: usize) -> bool {
        self.m.len() == len && self.v.len() == len
    }

    /// Number of parameters this state covers.
    pub fn len(&self) -> usize {
        self.m.len()
    }

    /// True when it covers no parameter.
    pub fn is_empty(&self) -> bool {
        self.m.is_empty()
    }

    /// One update of `params` (several slices that together hold `len()` parameters, in
    /// order) from `grads` (same shapes) at learning rate `lr`.
    ///
    /// # Panics
    /// If the slices do not add up to `len()` parameters or the shapes differ.
    pub fn step(&mut self, lr: f64, params: &mut [&mut [f32]], grads: &[&[f32]]) {
        assert_eq!(
            params.len(),
            grads.len(),
            "Adam::step: params and grads differ in count"
        );
        let mut off = 0;
        for (p, g) in params.iter().zip(grads) {
            assert_eq!(
                p.len(),
                g.len(),
                "Adam::step: a parameter and its gradient differ in length"
            );
            off += p.len();
        }
        assert_eq!(
            off,
            self.m.len(),
            "Adam::step: parameters do not cover the state"
        );
        let c = self.begin_step(lr);
        let moments = self.moments();
        let mut off = 0;
        for (p, g) in params.iter_mut().zip(grads) {
            let len = p.len();
            // SAFETY: one thread; the slices do not overlap.
            let (m, v) = unsafe {
                (
                    moments.0.range_mut(off..off + len),
                    moments.1.range_mut(off..off + len),
                )
            };
            kernels::adam_update(p, g, m, v, c);
            off += len;
        }
    }

    /// Counts a step and returns its scalars at learning rate `lr`; the update itself is
    /// [`kernels::adam_update`] over any split of the parameters ([`Adam::moments`]).
    pub(crate) fn begin_step(&mut self, lr: f64) -> kernels::AdamCoefficients {
        self.step += 1;
        // torch computes these scalars in Python floats (f64).
        let t = self.step as f64;
        let bc1 = 1.0 - self.beta1.powf(t);
        let bc2 = 1.0 - self.beta2.powf(t);
        kernels::AdamCoefficients {
            one_minus_beta1: (1.0 - self.beta1) as f32,
            beta2: self.beta2 as f32,
            one_minus_beta2: (1.0 - self.beta2) as f32,
            step_size: (lr / bc1) as f32,
            bc2_sqrt: bc2.sqrt() as f32,
            eps: self.eps,
        }
    }

    /// Both moment vectors, to be updated in disjoint ranges by the threads of a phase.
    pub(crate) fn moments(&mut self) -> (SharedSlice<'_, f32>, SharedSlice<'_, f32>) {
        (SharedSlice::new(&mut self.m), SharedSlice::new(&mut self.v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_steps_match_hand_computation() {
        // Parameter 1.0, gradients 0.5 then -1.0, lr 0.1, eps 1e-5.
        let mut adam = Adam::new(1, 1e-5);
        let mut p = [1.0f32];
        adam.step(0.1, &mut [&mut p[..]], &[&[0.5][..]]);
        // m1 = 0.05, v1 = 0.00025; m_hat = 0.5, sqrt(v1)/sqrt(0.001) = 0.5.
        let p1 = 1.0 - 0.1 * 0.5 / (0.5 + 1e-5);
        assert!((p[0] as f64 - p1).abs() < 1e-6, "{} vs {p1}", p[0]);
        adam.step(0.1, &mut [&mut p[..]], &[&[-1.0][..]]);
        let m2 = 0.9 * 0.05 - 0.1; // -0.055
        let v2 = 0.999 * 0.00025 + 0.001 * 1.0; // 0.00124975
        let bc1 = 1.0 - 0.81;
        let bc2: f64 = 1.0 - 0.998001;
        let p2 = p1 - (0.1 / bc1) * m2 / (f64::sqrt(v2) / bc2.sqrt() + 1e-5);
        assert!((p[0] as f64 - p2).abs() < 1e-5, "{} vs {p2}", p[0]);
        assert_eq!(adam.step, 2);
        assert!((adam.m[0] as f64 - m2).abs() < 1e-7);
        assert!((adam.v[0] as f64 - v2).abs() < 1e-8);
    }

    #[test]
    fn several_slices_share_one_state() {
        let mut a = Adam::new(3, 1e-8);
        let mut b = Adam::new(3, 1e-8);
        let mut p = [0.1f32, -0.2, 0.3];
        let mut q1 = [0.1f32];
        let mut q2 = [-0.2f32, 0.3];
        let g = [1.0f32, 2.0, -3.0];
        for _ in 0..3 {
            a.step(1e-2, &mut [&mut p[..]], &[&g[..]]);
            b.step(1e-2, &mut [&mut q1[..], &mut q2[..]], &[&g[..1], &g[1..]]);
        }
        assert_eq!(p[0], q1[0]);
        assert_eq!(&p[1..], &q2[..]);
        // Each step moves a parameter by about lr against the sign of its gradient.
        assert!((p[0] - (0.1 - 0.03)).abs() < 1e-4);
    }
}
