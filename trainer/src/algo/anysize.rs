//! The any-size network (`--net anysize`): a permutation-invariant set network with
//! hand-written batched forward and backward passes, the training side of
//! [`controller::anysize`] (the same architecture; see its docs for why mean and max).
//!
//! A sample is a padded swarm of `capacity` slots, each [`SLOT`] values: the swimmer's
//! [`FEATURES`] features (from [`controller::anysize::features`]) and a presence flag
//! (1 present, 0 padding or out of tracking). For every present slot `s`,
//! `phi`: `a_s = tanh(W1 f_s + b1)`, `e_s = tanh(W2 a_s + b2)` (`P` units); pooled over
//! the present slots, `g = [mean_s e_s, max_s e_s]`; the head `rho`:
//! `h = tanh(W3 g + b3)` (`R` units), `out = w4 . h + b4`. A sample without a present
//! slot pools to `g = 0`.
//!
//! Parameters in one flat vector: `W1` (column-major `P x FEATURES`), `b1`, `W2`
//! (`P x P`), `b2`, `W3` (`R x 2P`: the mean's `P` columns, then the max's), `b3`, `w4`
//! (`R`), `b4`. Column-major `out x in` is the controller's input-major layout, so the
//! export copies the slices as they are.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::kernels::{
    add_column_sums, axpy, bias_tanh_inplace, dot, gemm32, gemm64, tanh_backward_inplace,
};
use super::nn::orthogonal_matrix;
pub use crate::env::anysize::{FEATURES, SLOT};

/// Width `P` of `phi` (both layers).
pub const PHI_HIDDEN: usize = 32;

/// Width `R` of the head's hidden layer.
pub const HEAD_HIDDEN: usize = 32;

/// The set network: `phi` on every present slot, mean and max pooling, the head.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnySizeNet {
    capacity: usize,
    phi: usize,
    head: usize,
    params: Vec<f32>,
}

/// Offsets of each array in the flat parameter vector.
#[derive(Clone, Copy, Debug)]
struct Layout {
    w1: usize,
    b1: usize,
    w2: usize,
    b2: usize,
    w3: usize,
    b3: usize,
    w4: usize,
    b4: usize,
    len: usize,
}

fn layout(p: usize, r: usize) -> Layout {
    let w1 = 0;
    let b1 = w1 + p * FEATURES;
    let w2 = b1 + p;
    let b2 = w2 + p * p;
    let w3 = b2 + p;
    let b3 = w3 + r * 2 * p;
    let w4 = b3 + r;
    let b4 = w4 + r;
    Layout {
        w1,
        b1,
        w2,
        b2,
        w3,
        b3,
        w4,
        b4,
        len: b4 + 1,
    }
}

impl AnySizeNet {
    /// A network for `capacity` slots with every parameter 0.
    pub fn zeros(capacity: usize, phi: usize, head: usize) -> Self {
        AnySizeNet {
            capacity,
            phi,
            head,
            params: vec![0.0; layout(phi, head).len],
        }
    }

    /// Initialised as cleanRL's `layer_init`: orthogonal weights with gain `sqrt(2)` in
    /// the hidden layers and `out_gain` at the output, biases 0.
    pub fn orthogonal<R: Rng + ?Sized>(capacity: usize, out_gain: f64, rng: &mut R) -> Self {
        let (p, r) = (PHI_HIDDEN, HEAD_HIDDEN);
        let mut net = Self::zeros(capacity, p, r);
        let l = layout(p, r);
        let s2 = std::f64::consts::SQRT_2;
        for (at, rows, cols, gain) in [
            (l.w1, p, FEATURES, s2),
            (l.w2, p, p, s2),
            (l.w3, r, 2 * p, s2),
            (l.w4, 1, r, out_gain),
        ] {
            let w = orthogonal_matrix(rows, cols, gain, rng);
            for (dst, src) in net.params[at..at + rows * cols].iter_mut().zip(w.iter()) {
                *dst = *src as f32;
            }
        }
        net
    }

    /// True when the sizes are usable and the parameter vector has their length (a
    /// decoded checkpoint may claim anything).
    pub fn is_consistent(&self) -> bool {
        // The trainer's kernels are built for these widths (32-row products; the
        // pooled vector is 64 long).
        (1..=controller::anysize::CAPACITY).contains(&self.capacity)
            && self.phi == PHI_HIDDEN
            && self.head == HEAD_HIDDEN
            && self.params.len() == layout(self.phi, self.head).len
    }

    /// Input length: `capacity * SLOT`.
    pub fn input_len(&self) -> usize {
        self.capacity * SLOT
    }

    /// Slots of a sample.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Widths `(P, R)`.
    pub fn widths(&self) -> (usize, usize) {
        (self.phi, self.head)
    }

    /// All parameters in the flat layout of the module docs.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// All parameters, mutable.
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// The arrays in the controller's layout.
    pub fn parts(&self) -> controller::anysize::AnySizeParts<'_> {
        let (p, r) = (self.phi, self.head);
        let l = layout(p, r);
        let q = &self.params;
        controller::anysize::AnySizeParts {
            phi_hidden: p,
            head_hidden: r,
            w1: &q[l.w1..l.b1],
            b1: &q[l.b1..l.w2],
            w2: &q[l.w2..l.b2],
            b2: &q[l.b2..l.w3],
            w3_mean: &q[l.w3..l.w3 + p * r],
            w3_max: &q[l.w3 + p * r..l.b3],
            b3: &q[l.b3..l.w4],
            w4: &q[l.w4..l.b4],
            b4: q[l.b4],
        }
    }

    /// Batched forward pass of `n` samples (`x` holds `n` columns of `input_len`
    /// values); afterwards `ws.output(n)` holds the outputs and `ws` what
    /// [`AnySizeNet::backward`] needs. The present slots of the whole batch are gathered
    /// into one matrix, so that `phi` runs as two matrix products.
    pub fn forward(&self, x: &[f32], n: usize, ws: &mut Workspace) {
        let (p, r, c) = (self.phi, self.head, self.capacity);
        debug_assert!(p == PHI_HIDDEN && r == HEAD_HIDDEN);
        let l = layout(p, r);
        let q = &self.params;
        let len = self.input_len();
        // Gather the present slots, sample by sample.
        ws.f.clear();
        ws.start.clear();
        ws.count.clear();
        for j in 0..n {
            let sample = &x[j * len..(j + 1) * len];
            ws.start.push(ws.f.len() / FEATURES);
            let mut count = 0;
            for slot in sample.chunks_exact(SLOT).take(c) {
                if slot[FEATURES] > 0.5 {
                    ws.f.extend_from_slice(&slot[..FEATURES]);
                    count += 1;
                }
            }
            ws.count.push(count);
        }
        let m = ws.f.len() / FEATURES;
        ws.reserve(n, m, p, r);
        // phi on every present slot.
        gemm32(
            &q[l.w1..l.b1],
            FEATURES,
            &ws.f,
            1,
            FEATURES,
            m,
            &mut ws.a[..p * m],
        );
        bias_tanh_inplace(&mut ws.a[..p * m], &q[l.b1..l.w2]);
        gemm32(
            &q[l.w2..l.b2],
            p,
            &ws.a[..p * m],
            1,
            p,
            m,
            &mut ws.e[..p * m],
        );
        bias_tanh_inplace(&mut ws.e[..p * m], &q[l.b2..l.w3]);
        // Mean and max over each sample's slots.
        for j in 0..n {
            let g = &mut ws.g[j * 2 * p..(j + 1) * 2 * p];
            let (mean, max) = g.split_at_mut(p);
            mean.fill(0.0);
            let argmax = &mut ws.argmax[j * p..(j + 1) * p];
            let (s0, cnt) = (ws.start[j], ws.count[j]);
            if cnt == 0 {
                max.fill(0.0);
                continue;
            }
            max.copy_from_slice(&ws.e[s0 * p..(s0 + 1) * p]);
            argmax.fill(s0);
            for s in s0..s0 + cnt {
                let e = &ws.e[s * p..(s + 1) * p];
                for k in 0..p {
                    mean[k] += e[k];
                    if e[k] > max[k] {
                        max[k] = e[k];
                        argmax[k] = s;
                    }
                }
            }
            let inv = 1.0 / cnt as f32;
            mean.iter_mut().for_each(|v| *v *= inv);
        }
        // The head.
        gemm32(
            &q[l.w3..l.b3],
            2 * p,
            &ws.g[..2 * p * n],
            1,
            2 * p,
            n,
            &mut ws.h[..r * n],
        );
        bias_tanh_inplace(&mut ws.h[..r * n], &q[l.b3..l.w4]);
        for j in 0..n {
            ws.out[j] = q[l.b4] + dot(&q[l.w4..l.b4], &ws.h[j * r..(j + 1) * r]);
        }
    }

    /// Backward pass of the batch last given to [`AnySizeNet::forward`] (same `x`, `n`,
    /// `ws`): `d_out` is the loss gradient with respect to the `n` outputs; `grad`
    /// (flat layout) is overwritten with the parameter gradient.
    #[allow(clippy::needless_range_loop)] // sample j of several parallel arrays
    pub fn backward(
        &self,
        _x: &[f32],
        n: usize,
        ws: &mut Workspace,
        d_out: &[f32],
        grad: &mut [f32],
    ) {
        let (p, r) = (self.phi, self.head);
        let l = layout(p, r);
        let q = &self.params;
        grad.fill(0.0);
        let m = ws.f.len() / FEATURES;
        let w = ws;
        // Output layer and the head's tanh.
        for j in 0..n {
            let d = d_out[j];
            grad[l.b4] += d;
            let h = &w.h[j * r..(j + 1) * r];
            axpy(d, h, &mut grad[l.w4..l.b4]);
            let dz = &mut w.dz3[j * r..(j + 1) * r];
            for ((z, &wk), &hk) in dz.iter_mut().zip(&q[l.w4..l.b4]).zip(h) {
                *z = d * wk * (1.0 - hk * hk);
            }
        }
        // Head: gW3 = dZ3 G^T, gb3 = sum dZ3, dG = W3^T dZ3.
        add_column_sums(&w.dz3[..r * n], &mut grad[l.b3..l.w4]);
        gemm32(
            &w.dz3[..r * n],
            n,
            &w.g[..2 * p * n],
            2 * p,
            1,
            2 * p,
            &mut grad[l.w3..l.b3],
        );
        transpose_into(&q[l.w3..l.b3], r, 2 * p, &mut w.w3t);
        gemm64(&w.w3t, r, &w.dz3[..r * n], 1, r, n, &mut w.dg[..2 * p * n]);
        // Pooling: the mean sends dG/n to each of a sample's slots, the max dG to its
        // argmax; then phi's second tanh.
        for j in 0..n {
            let (s0, cnt) = (w.start[j], w.count[j]);
            if cnt == 0 {
                continue;
            }
            let inv = 1.0 / cnt as f32;
            let dg = &w.dg[j * 2 * p..(j + 1) * 2 * p];
            for s in s0..s0 + cnt {
                let dz = &mut w.dz2[s * p..(s + 1) * p];
                for (z, &g) in dz.iter_mut().zip(&dg[..p]) {
                    *z = g * inv;
                }
            }
            for k in 0..p {
                let s = w.argmax[j * p + k];
                w.dz2[s * p + k] += dg[p + k];
            }
        }
        tanh_backward_inplace(&mut w.dz2[..p * m], &w.e[..p * m]);
        // phi's second layer: gW2 = dZ2 A^T, gb2 = sum dZ2, dA = W2^T dZ2.
        add_column_sums(&w.dz2[..p * m], &mut grad[l.b2..l.w3]);
        gemm32(
            &w.dz2[..p * m],
            m,
            &w.a[..p * m],
            p,
            1,
            p,
            &mut grad[l.w2..l.b2],
        );
        transpose_into(&q[l.w2..l.b2], p, p, &mut w.w2t);
        gemm32(&w.w2t, p, &w.dz2[..p * m], 1, p, m, &mut w.dz1[..p * m]);
        tanh_backward_inplace(&mut w.dz1[..p * m], &w.a[..p * m]);
        // phi's first layer: gW1 = dZ1 F^T, gb1 = sum dZ1.
        add_column_sums(&w.dz1[..p * m], &mut grad[l.b1..l.w2]);
        gemm32(
            &w.dz1[..p * m],
            m,
            &w.f,
            FEATURES,
            1,
            FEATURES,
            &mut grad[l.w1..l.b1],
        );
    }
}

/// Writes the transpose of the `rows x cols` column-major `m` into `out`.
fn transpose_into(m: &[f32], rows: usize, cols: usize, out: &mut Vec<f32>) {
    out.resize(rows * cols, 0.0);
    for c in 0..cols {
        for r in 0..rows {
            out[r * cols + c] = m[c * rows + r];
        }
    }
}

/// Buffers of one batched forward/backward pass, grown on demand and reused.
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    /// Features of the present slots, `FEATURES x M`.
    f: Vec<f32>,
    /// First gathered slot of each sample.
    start: Vec<usize>,
    /// Present slots of each sample.
    count: Vec<usize>,
    a: Vec<f32>,
    e: Vec<f32>,
    g: Vec<f32>,
    argmax: Vec<usize>,
    h: Vec<f32>,
    out: Vec<f32>,
    dz3: Vec<f32>,
    dg: Vec<f32>,
    dz2: Vec<f32>,
    dz1: Vec<f32>,
    w3t: Vec<f32>,
    w2t: Vec<f32>,
}

impl Workspace {
    fn reserve(&mut self, n: usize, m: usize, p: usize, r: usize) {
        let grow = |v: &mut Vec<f32>, len: usize| {
            if v.len() < len {
                v.resize(len, 0.0);
            }
        };
        grow(&mut self.a, p * m);
        grow(&mut self.e, p * m);
        grow(&mut self.dz2, p * m);
        grow(&mut self.dz1, p * m);
        grow(&mut self.g, 2 * p * n);
        grow(&mut self.dg, 2 * p * n);
        grow(&mut self.h, r * n);
        grow(&mut self.dz3, r * n);
        grow(&mut self.out, n);
        if self.argmax.len() < p * n {
            self.argmax.resize(p * n, 0);
        }
    }

    /// The outputs of the last forward pass of `n` samples.
    pub fn output(&self, n: usize) -> &[f32] {
        &self.out[..n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::nn::standard_normal;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    /// `n` samples of `c` slots, about a third of the slots absent.
    fn batch(r: &mut Pcg64, n: usize, c: usize) -> Vec<f32> {
        let mut x = Vec::new();
        for _ in 0..n * c {
            for _ in 0..FEATURES {
                x.push(standard_normal(r) as f32);
            }
            x.push(if r.random::<f32>() < 0.35 { 0.0 } else { 1.0 });
        }
        x
    }

    fn loss(net: &AnySizeNet, x: &[f32], n: usize, cvec: &[f32]) -> f64 {
        let mut ws = Workspace::default();
        net.forward(x, n, &mut ws);
        ws.output(n)
            .iter()
            .zip(cvec)
            .map(|(o, c)| *o as f64 * *c as f64)
            .sum()
    }

    #[test]
    fn backward_matches_finite_differences() {
        let mut r = Pcg64::seed_from_u64(5);
        let (n, c) = (6, 7);
        let mut net = AnySizeNet::orthogonal(c, 1.0, &mut r);
        for v in net.params_mut() {
            *v += 0.05 * standard_normal(&mut r) as f32;
        }
        let mut x = batch(&mut r, n, c);
        // One sample with a single swimmer, one with none.
        for s in 1..c {
            x[s * SLOT + FEATURES] = 0.0;
        }
        for s in 0..c {
            x[(c + s) * SLOT + FEATURES] = 0.0;
        }
        let cvec: Vec<f32> = (0..n).map(|_| standard_normal(&mut r) as f32).collect();
        let mut ws = Workspace::default();
        net.forward(&x, n, &mut ws);
        let mut grad = vec![0.0; net.params().len()];
        net.backward(&x, n, &mut ws, &cvec, &mut grad);
        // Small steps: the max pooling is a kink wherever two slots nearly tie, and a
        // step of 1e-2 crosses many of them (then the difference quotient averages two
        // slopes; seen as errors up to 20% with h = 1e-2).
        let h = 1e-3f32;
        let mut worst = 0.0f64;
        let mut checked = 0;
        for i in (0..net.params().len()).step_by(3) {
            let mut plus = net.clone();
            plus.params_mut()[i] += h;
            let mut minus = net.clone();
            minus.params_mut()[i] -= h;
            let fd = (loss(&plus, &x, n, &cvec) - loss(&minus, &x, n, &cvec)) / (2.0 * h as f64);
            let err = (fd - grad[i] as f64).abs() / (1.0 + fd.abs());
            worst = worst.max(err);
            checked += 1;
        }
        // Every array is covered (the step 3 visits each of them).
        assert!(checked > 900, "{checked}");
        assert!(worst < 3e-3, "worst relative error {worst}");
    }

    #[test]
    fn forward_is_permutation_invariant_ignores_padding_and_matches_the_controller() {
        let mut r = Pcg64::seed_from_u64(9);
        let c = 10;
        let mut net = AnySizeNet::orthogonal(c, 1.0, &mut r);
        for v in net.params_mut() {
            *v += 0.1 * standard_normal(&mut r) as f32;
        }
        let x = batch(&mut r, 1, c);
        // Reverse the slots and change every absent slot's features.
        let mut y = vec![0.0; x.len()];
        for s in 0..c {
            let src = &x[s * SLOT..(s + 1) * SLOT];
            let dst = &mut y[(c - 1 - s) * SLOT..(c - s) * SLOT];
            dst.copy_from_slice(src);
            if src[FEATURES] == 0.0 {
                dst[0] = 123.0;
            }
        }
        let mut ws = Workspace::default();
        net.forward(&x, 1, &mut ws);
        let a = ws.output(1)[0];
        net.forward(&y, 1, &mut ws);
        let b = ws.output(1)[0];
        assert!((a - b).abs() < 1e-5, "{a} {b}");
        // The controller's forward pass on the present rows (libm tanh, its own
        // summation order): the same function up to rounding.
        let rows: Vec<[f32; FEATURES]> = x
            .chunks_exact(SLOT)
            .filter(|s| s[FEATURES] > 0.5)
            .map(|s| [s[0], s[1], s[2], s[3]])
            .collect();
        let policy = controller::AnySizeRef::new(net.parts()).unwrap();
        let m = policy.mean(&rows).unwrap();
        assert!((a - m).abs() < 1e-4, "{a} {m}");
    }
}
