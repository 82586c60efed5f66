//! The actor and critic networks: multilayer perceptrons with two hidden layers of 64 tanh
//! units, as cleanRL's `Agent`, with hand-written batched forward and backward passes.
//!
//! All parameters of one network live in a single flat `Vec<f32>` (so that Adam, the
//! gradient norm and the non-finite checks are plain loops over a slice) in this order:
//! `W1` (column-major, `hidden x input`), `b1`, `W2`, `b2`, `W3`, `b3`. Gradients use the
//! same layout. A batch of `n` samples is a column-major `features x n` slice: sample `j`
//! is the contiguous column `j`.
//!
//! The matrix products go through the crate's own register-blocked
//! `gemm64` rather than nalgebra's `gemm`: at these sizes (64 x 51 times 64 x 64) the
//! packing that matrixmultiply does on every call costs more than the arithmetic, and
//! the unpacked kernel measured 150 GFLOP/s against 103 for nalgebra on this machine.
//! nalgebra supplies the views of the weights ([`Mlp::weight`]) and the QR of the
//! orthogonal initialisation.

use nalgebra::{DMatrix, DMatrixView, DVectorView};
use rand::Rng;
use serde::{Deserialize, Serialize};

use std::ops::Range;

use super::kernels;
use super::pool::{part, SharedSlice};

/// Units in each of the two hidden layers (cleanRL's 64).
pub const HIDDEN: usize = kernels::MATVEC_ROWS;

/// A `input -> 64 -> 64 -> output` tanh MLP with a linear output layer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mlp {
    input: usize,
    output: usize,
    params: Vec<f32>,
}

/// Offsets of one layer's weight and bias in the flat parameter vector.
#[derive(Clone, Copy, Debug)]
struct LayerSlot {
    rows: usize,
    cols: usize,
    w: usize,
    b: usize,
}

impl Mlp {
    /// True when the parameter vector has the length `input -> 64 -> 64 -> output`
    /// needs (a decoded checkpoint may claim any sizes).
    pub fn is_consistent(&self) -> bool {
        let h = HIDDEN;
        self.input >= 1
            && self.output >= 1
            && self
                .input
                .checked_mul(h)
                .and_then(|a| a.checked_add(h + h * h + h))
                .and_then(|a| {
                    a.checked_add(self.output.checked_mul(h)?)?
                        .checked_add(self.output)
                })
                == Some(self.params.len())
    }

    /// A network with every parameter 0.
    pub fn zeros(input: usize, output: usize) -> Self {
        let len = Self::param_count(input, output);
        Mlp {
            input,
            output,
            params: vec![0.0; len],
        }
    }

    /// A network initialised as cleanRL's `layer_init`: orthogonal weights with gain
    /// `sqrt(2)` in the hidden layers and `out_gain` in the output layer, biases 0.
    pub fn orthogonal<R: Rng + ?Sized>(
        input: usize,
        output: usize,
        out_gain: f64,
        rng: &mut R,
    ) -> Self {
        let mut net = Self::zeros(input, output);
        let gains = [std::f64::consts::SQRT_2, std::f64::consts::SQRT_2, out_gain];
        for (layer, gain) in gains.into_iter().enumerate() {
            let s = net.slot(layer);
            let w = orthogonal_matrix(s.rows, s.cols, gain, rng);
            for (dst, src) in net.params[s.w..s.w + s.rows * s.cols]
                .iter_mut()
                .zip(w.iter())
            {
                *dst = *src as f32;
            }
        }
        net
    }

    /// Number of parameters of a network with these input and output sizes.
    pub const fn param_count(input: usize, output: usize) -> usize {
        HIDDEN * input + HIDDEN + HIDDEN * HIDDEN + HIDDEN + output * HIDDEN + output
    }

    /// Floating-point operations of [`Mlp::forward`] per sample, counting each
    /// multiply-add of the three matrix products as 2 (the bias adds and tanh, about 15%
    /// more, are not counted).
    pub const fn forward_flops(input: usize, output: usize) -> u64 {
        2 * (HIDDEN * input + HIDDEN * HIDDEN + output * HIDDEN) as u64
    }

    /// Floating-point operations of [`Mlp::backward`] per sample, counted as
    /// [`Mlp::forward_flops`]: the three weight gradients and the two input gradients the
    /// pass needs (`dH2 = W3^T dOut`, `dH1 = W2^T dZ2`; not the observation's).
    pub const fn backward_flops(input: usize, output: usize) -> u64 {
        2 * (HIDDEN * input + HIDDEN * HIDDEN + output * HIDDEN) as u64
            + 2 * (HIDDEN * HIDDEN + output * HIDDEN) as u64
    }

    /// Input size (the observation length).
    pub fn input_len(&self) -> usize {
        self.input
    }

    /// Output size.
    pub fn output_len(&self) -> usize {
        self.output
    }

    /// All parameters in the flat layout of the module docs.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// All parameters, mutable.
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    fn slot(&self, layer: usize) -> LayerSlot {
        slot(self.input, self.output, layer)
    }

    /// Weight of layer `layer` (0, 1 or 2) as an `out x in` matrix view.
    ///
    /// # Panics
    /// If `layer > 2`.
    pub fn weight(&self, layer: usize) -> DMatrixView<'_, f32> {
        assert!(layer < 3, "an Mlp has layers 0, 1 and 2");
        let s = self.slot(layer);
        DMatrixView::from_slice(&self.params[s.w..s.w + s.rows * s.cols], s.rows, s.cols)
    }

    /// Bias of layer `layer` (0, 1 or 2).
    ///
    /// # Panics
    /// If `layer > 2`.
    pub fn bias(&self, layer: usize) -> DVectorView<'_, f32> {
        assert!(layer < 3, "an Mlp has layers 0, 1 and 2");
        let s = self.slot(layer);
        DVectorView::from_slice(&self.params[s.b..s.b + s.rows], s.rows)
    }

    /// Forward pass of one sample, `out.len() == output`; `ws` provides the hidden buffers.
    pub fn forward_one(&self, x: &[f32], ws: &mut Workspace, out: &mut [f32]) {
        ws.reserve(1);
        let p = &self.params;
        let [s0, s1, s2] = [self.slot(0), self.slot(1), self.slot(2)];
        let h1 = &mut ws.h1[..HIDDEN];
        kernels::matvec_bias(
            &p[s0.w..s0.b],
            &x[..self.input],
            &p[s0.b..s0.b + HIDDEN],
            h1,
        );
        kernels::bias_tanh_inplace(h1, &ZERO_BIAS);
        let h2 = &mut ws.h2[..HIDDEN];
        kernels::matvec_bias(&p[s1.w..s1.b], h1, &p[s1.b..s1.b + HIDDEN], h2);
        kernels::bias_tanh_inplace(h2, &ZERO_BIAS);
        kernels::matvec_bias(
            &p[s2.w..s2.b],
            h2,
            &p[s2.b..s2.b + self.output],
            &mut out[..self.output],
        );
    }

    /// Batched forward pass: `x` holds `n` columns of `input` values; afterwards
    /// `ws.output(n)` holds the `output x n` result and `ws` the hidden activations that
    /// [`Mlp::backward`] needs.
    pub fn forward(&self, x: &[f32], n: usize, ws: &mut Workspace) {
        let shared = ws.share(n);
        self.forward_phase(x, n, &shared, 0, 1);
    }

    /// Backward pass of the batch last given to [`Mlp::forward`] (same `x`, `n` and `ws`):
    /// `d_out` (`output x n`) is the loss gradient with respect to the outputs; `grad`
    /// (flat layout, `params().len()`) is overwritten with the parameter gradient.
    pub fn backward(
        &self,
        x: &[f32],
        n: usize,
        ws: &mut Workspace,
        d_out: &[f32],
        grad: &mut [f32],
    ) {
        let shared = ws.share(n);
        let grad = SharedSlice::new(grad);
        self.transpose_phase(&shared, 0, 1);
        self.backward_samples_phase(n, &shared, d_out, 0, 1);
        self.weight_grad_phase(x, n, &shared, d_out, &grad, 0, 1);
    }

    /// Part `t` of `nt` of the batched forward pass ([`Mlp::forward`] is the one part of
    /// one): the samples `part(n, nt, t)` through every layer. Every value is computed as
    /// the one-part pass computes it.
    pub(crate) fn forward_phase(
        &self,
        x: &[f32],
        n: usize,
        ws: &SharedWorkspace<'_>,
        t: usize,
        nt: usize,
    ) {
        let p = &self.params;
        let [s0, s1, s2] = [self.slot(0), self.slot(1), self.slot(2)];
        let cols = part(n, nt, t);
        let m = cols.len();
        // SAFETY (every `range_mut` of this phase): thread t writes only the columns of
        // its samples and its rows of the transpose, disjoint from every other part.
        let h1 = unsafe { ws.h1.range_mut(cols.start * HIDDEN..cols.end * HIDDEN) };
        let h2 = unsafe { ws.h2.range_mut(cols.start * HIDDEN..cols.end * HIDDEN) };
        let out = unsafe {
            ws.out
                .range_mut(cols.start * self.output..cols.end * self.output)
        };
        if m == 0 {
            return;
        }
        let x = &x[cols.start * self.input..cols.end * self.input];
        kernels::gemm64(&p[s0.w..s0.b], self.input, x, 1, self.input, m, h1);
        kernels::bias_tanh_inplace(h1, &p[s0.b..s0.b + HIDDEN]);
        kernels::gemm64(&p[s1.w..s1.b], HIDDEN, h1, 1, HIDDEN, m, h2);
        kernels::bias_tanh_inplace(h2, &p[s1.b..s1.b + HIDDEN]);
        // Output layer: one dot product per output and sample (the output is 1 wide for
        // both networks, too narrow for gemm).
        let w3 = &p[s2.w..s2.b];
        let b3 = &p[s2.b..s2.b + self.output];
        let mut row = [0.0f32; HIDDEN];
        for j in 0..m {
            let h2 = &h2[j * HIDDEN..(j + 1) * HIDDEN];
            for o in 0..self.output {
                let row = if self.output == 1 {
                    w3
                } else {
                    // Row o of a column-major matrix is strided; gather it.
                    for (k, r) in row.iter_mut().enumerate() {
                        *r = w3[k * self.output + o];
                    }
                    &row[..]
                };
                out[j * self.output + o] = b3[o] + kernels::dot(row, h2);
            }
        }
    }

    /// Part `t` of `nt` of the transpose of `W2` that [`Mlp::backward_samples_phase`]
    /// needs: its rows `part(64, nt, t)`. A pass before every backward one (the weights
    /// change between minibatches); the forward passes that no backward follows (the
    /// rollout's) do not pay for it.
    pub(crate) fn transpose_phase(&self, ws: &SharedWorkspace<'_>, t: usize, nt: usize) {
        let s1 = self.slot(1);
        let rows = part(HIDDEN, nt, t);
        // SAFETY: thread t writes only its rows of the transpose, disjoint from every
        // other part's.
        let w2t = unsafe { ws.w2t.range_mut(rows.start * HIDDEN..rows.end * HIDDEN) };
        transpose_rows_into(&self.params[s1.w..s1.b], HIDDEN, HIDDEN, rows, w2t);
    }

    /// Part `t` of `nt` of the backward pass through the samples (after every part of
    /// [`Mlp::forward_phase`]): for the samples `part(n, nt, t)`, the gradients with
    /// respect to both hidden layers' pre-activations (`dZ2`, `dZ1`) from `d_out`.
    pub(crate) fn backward_samples_phase(
        &self,
        n: usize,
        ws: &SharedWorkspace<'_>,
        d_out: &[f32],
        t: usize,
        nt: usize,
    ) {
        let p = &self.params;
        let s2 = self.slot(2);
        let cols = part(n, nt, t);
        let m = cols.len();
        if m == 0 {
            return;
        }
        let span = cols.start * HIDDEN..cols.end * HIDDEN;
        // SAFETY: this part's own columns (written by this thread only, in this phase or
        // the forward one) and the transpose, which no thread writes in this phase.
        let h1 = unsafe { ws.h1.range(span.clone()) };
        let h2 = unsafe { ws.h2.range(span.clone()) };
        let d1 = unsafe { ws.d1.range_mut(span.clone()) };
        let d2 = unsafe { ws.d2.range_mut(span) };
        let w2t = unsafe { ws.w2t.get() };
        let d_out = &d_out[cols.start * self.output..cols.end * self.output];
        // dH2 = W3^T dOut.
        let w3 = &p[s2.w..s2.b];
        for j in 0..m {
            let d2 = &mut d2[j * HIDDEN..(j + 1) * HIDDEN];
            d2.fill(0.0);
            for o in 0..self.output {
                let g = d_out[j * self.output + o];
                if self.output == 1 {
                    kernels::axpy(g, w3, d2);
                } else {
                    for k in 0..HIDDEN {
                        d2[k] += g * w3[k * self.output + o];
                    }
                }
            }
        }
        kernels::tanh_backward_inplace(d2, h2);
        // dH1 = W2^T dZ2.
        kernels::gemm64(w2t, HIDDEN, d2, 1, HIDDEN, m, d1);
        kernels::tanh_backward_inplace(d1, h1);
    }

    /// Work units of [`Mlp::weight_grad_phase`]: a column of `W1`, a column of `W2`, `b1`,
    /// `b2`, and the output layer; each costs about `64 n` operations.
    fn grad_units(&self) -> usize {
        self.input + HIDDEN + 3
    }

    /// Part `t` of `nt` of the parameter gradient (after every part of
    /// [`Mlp::backward_samples_phase`]): the work units `part(units, nt, t)` written into
    /// their disjoint regions of `grad`. Every element is summed over the samples in
    /// ascending order, as the one-part pass sums it.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn weight_grad_phase(
        &self,
        x: &[f32],
        n: usize,
        ws: &SharedWorkspace<'_>,
        d_out: &[f32],
        grad: &SharedSlice<'_, f32>,
        t: usize,
        nt: usize,
    ) {
        let [s0, s1, s2] = [self.slot(0), self.slot(1), self.slot(2)];
        let units = part(self.grad_units(), nt, t);
        let h = HIDDEN * n;
        let x = &x[..self.input * n];
        let d_out = &d_out[..self.output * n];
        // SAFETY: written by earlier phases, read-only in this one.
        let (h1, h2, d1, d2) = unsafe {
            (
                &ws.h1.get()[..h],
                &ws.h2.get()[..h],
                &ws.d1.get()[..h],
                &ws.d2.get()[..h],
            )
        };
        let within = |lo: usize, hi: usize| units.start.max(lo)..units.end.min(hi);
        // SAFETY (every `range_mut` below): the regions of distinct units are disjoint,
        // and distinct parts hold distinct units.
        // gW1 = dZ1 X^T, columns `c`.
        let c = within(0, self.input);
        if !c.is_empty() {
            let g = unsafe { grad.range_mut(s0.w + c.start * HIDDEN..s0.w + c.end * HIDDEN) };
            kernels::gemm64(d1, n, &x[c.start..], self.input, 1, c.len(), g);
        }
        // gW2 = dZ2 H1^T, columns `c`.
        let c = within(self.input, self.input + HIDDEN);
        if !c.is_empty() {
            let (a, b) = (c.start - self.input, c.end - self.input);
            let g = unsafe { grad.range_mut(s1.w + a * HIDDEN..s1.w + b * HIDDEN) };
            kernels::gemm64(d2, n, &h1[a..], HIDDEN, 1, b - a, g);
        }
        let base = self.input + HIDDEN;
        if units.contains(&base) {
            let gb1 = unsafe { grad.range_mut(s0.b..s0.b + HIDDEN) };
            gb1.fill(0.0);
            kernels::add_column_sums(d1, gb1);
        }
        if units.contains(&(base + 1)) {
            let gb2 = unsafe { grad.range_mut(s1.b..s1.b + HIDDEN) };
            gb2.fill(0.0);
            kernels::add_column_sums(d2, gb2);
        }
        if units.contains(&(base + 2)) {
            // gW3 = dOut H2^T, gb3 = sum dOut.
            let g3 = unsafe { grad.range_mut(s2.w..s2.b + self.output) };
            g3.fill(0.0);
            let (gw3, gb3) = g3.split_at_mut(s2.b - s2.w);
            kernels::add_column_sums(d_out, gb3);
            for j in 0..n {
                let h2 = &h2[j * HIDDEN..(j + 1) * HIDDEN];
                for o in 0..self.output {
                    let g = d_out[j * self.output + o];
                    if self.output == 1 {
                        kernels::axpy(g, h2, gw3);
                    } else {
                        for k in 0..HIDDEN {
                            gw3[k * self.output + o] += g * h2[k];
                        }
                    }
                }
            }
        }
    }
}

/// Writes rows `rows` of the `rows x cols` column-major `m` as columns of its transpose
/// (column-major `cols x rows`) into `out`, which holds exactly those columns.
fn transpose_rows_into(m: &[f32], n_rows: usize, cols: usize, rows: Range<usize>, out: &mut [f32]) {
    for (k, r) in rows.enumerate() {
        for c in 0..cols {
            out[k * cols + c] = m[c * n_rows + r];
        }
    }
}

/// Zero bias for the per-sample path, which adds the bias in the matrix-vector product.
static ZERO_BIAS: [f32; HIDDEN] = [0.0; HIDDEN];

fn slot(input: usize, output: usize, layer: usize) -> LayerSlot {
    let (rows, cols) = slot_shape(input, output, layer);
    let mut w = 0;
    for l in 0..layer {
        let prev = slot_shape(input, output, l);
        w += prev.0 * prev.1 + prev.0;
    }
    LayerSlot {
        rows,
        cols,
        w,
        b: w + rows * cols,
    }
}

/// `(rows, cols)` of layer 0 (input to hidden), 1 (hidden to hidden) or 2 and above
/// (hidden to output).
fn slot_shape(input: usize, output: usize, layer: usize) -> (usize, usize) {
    if layer == 0 {
        (HIDDEN, input)
    } else if layer == 1 {
        (HIDDEN, HIDDEN)
    } else {
        (output, HIDDEN)
    }
}

/// Buffers of one batched forward/backward pass, grown on demand and then reused, so that
/// the training loop does not allocate.
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    cap: usize,
    output: usize,
    h1: Vec<f32>,
    h2: Vec<f32>,
    d1: Vec<f32>,
    d2: Vec<f32>,
    out: Vec<f32>,
    w2t: Vec<f32>,
}

/// A [`Workspace`] shared by the threads of one pool phase: each part writes only its
/// own samples' columns (see [`Mlp::forward_phase`]).
pub(crate) struct SharedWorkspace<'a> {
    h1: SharedSlice<'a, f32>,
    h2: SharedSlice<'a, f32>,
    d1: SharedSlice<'a, f32>,
    d2: SharedSlice<'a, f32>,
    out: SharedSlice<'a, f32>,
    w2t: SharedSlice<'a, f32>,
}

impl Workspace {
    /// A workspace for batches of up to `cap` samples of a network with `output` outputs.
    pub fn new(cap: usize, output: usize) -> Self {
        let mut ws = Workspace {
            output,
            ..Default::default()
        };
        ws.reserve(cap.max(1));
        ws
    }

    fn reserve(&mut self, n: usize) {
        if n > self.cap {
            self.cap = n;
            self.h1.resize(HIDDEN * n, 0.0);
            self.h2.resize(HIDDEN * n, 0.0);
            self.d1.resize(HIDDEN * n, 0.0);
            self.d2.resize(HIDDEN * n, 0.0);
            self.out.resize(self.output.max(1) * n, 0.0);
        }
        self.w2t.resize(HIDDEN * HIDDEN, 0.0);
    }

    /// The buffers of a batch of `n` samples, shared for the phases of one pass.
    pub(crate) fn share(&mut self, n: usize) -> SharedWorkspace<'_> {
        self.reserve(n);
        SharedWorkspace {
            h1: SharedSlice::new(&mut self.h1[..HIDDEN * n]),
            h2: SharedSlice::new(&mut self.h2[..HIDDEN * n]),
            d1: SharedSlice::new(&mut self.d1[..HIDDEN * n]),
            d2: SharedSlice::new(&mut self.d2[..HIDDEN * n]),
            out: SharedSlice::new(&mut self.out[..self.output * n]),
            w2t: SharedSlice::new(&mut self.w2t[..]),
        }
    }

    /// The outputs of the last [`Mlp::forward`] of `n` samples, `output x n` column-major.
    pub fn output(&self, n: usize) -> &[f32] {
        &self.out[..self.output * n]
    }
}

/// A standard normal deviate (Box-Muller, one of the pair), from `libm` so that it does
/// not depend on the platform's maths library.
pub fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    // 1 - U lies in (0, 1], so the logarithm is finite.
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(2.0 * std::f64::consts::PI * u2)
}

/// A `rows x cols` matrix as torch's `orthogonal_(gain)`: QR of a standard normal matrix
/// (of its transpose when `rows < cols`), `Q` with the signs of `diag(R)`, times `gain`.
/// The rows (if `rows <= cols`) or the columns are orthogonal with norm `gain`.
pub fn orthogonal_matrix<R: Rng + ?Sized>(
    rows: usize,
    cols: usize,
    gain: f64,
    rng: &mut R,
) -> DMatrix<f64> {
    if rows == 0 || cols == 0 {
        return DMatrix::zeros(rows, cols);
    }
    // torch fills the flat (rows, cols) tensor in row-major order.
    let flat =
        DMatrix::from_row_iterator(rows, cols, (0..rows * cols).map(|_| standard_normal(rng)));
    let tall = if rows < cols { flat.transpose() } else { flat };
    let qr = tall.qr();
    let mut q = qr.q();
    let r = qr.r();
    for k in 0..q.ncols() {
        let d = r[(k, k)];
        let sign = if d > 0.0 {
            1.0
        } else if d < 0.0 {
            -1.0
        } else {
            0.0
        };
        q.column_mut(k).scale_mut(sign);
    }
    let q = if rows < cols { q.transpose() } else { q };
    q * gain
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    fn rng(seed: u64) -> Pcg64 {
        Pcg64::seed_from_u64(seed)
    }

    #[test]
    fn orthogonal_rows_or_columns_are_orthonormal_times_gain() {
        let mut r = rng(3);
        for &(rows, cols, gain) in &[
            (64usize, 64usize, 2f64.sqrt()),
            (1, 64, 0.01),
            (1, 64, 1.0),
            (64, 51, 2f64.sqrt()),
        ] {
            let w = orthogonal_matrix(rows, cols, gain, &mut r);
            let gram = if rows <= cols {
                &w * w.transpose()
            } else {
                w.transpose() * &w
            };
            let k = rows.min(cols);
            for i in 0..k {
                for j in 0..k {
                    let want = if i == j { gain * gain } else { 0.0 };
                    assert!(
                        (gram[(i, j)] - want).abs() < 1e-9,
                        "({rows}x{cols}) gram[{i},{j}]={}",
                        gram[(i, j)]
                    );
                }
            }
        }
        // The initialised network holds these matrices (in f32) and zero biases.
        let net = Mlp::orthogonal(51, 1, 0.01, &mut r);
        let w2 = net.weight(1).map(|v| v as f64);
        let g = &w2 * w2.transpose();
        assert!((g[(3, 3)] - 2.0).abs() < 1e-5 && g[(3, 4)].abs() < 1e-5);
        let w3 = net.weight(2).map(|v| v as f64);
        assert!((w3.norm() - 0.01).abs() < 1e-7);
        for l in 0..3 {
            assert!(net.bias(l).iter().all(|b| *b == 0.0));
        }
    }

    fn random_batch(r: &mut Pcg64, len: usize) -> Vec<f32> {
        (0..len).map(|_| standard_normal(r) as f32).collect()
    }

    /// Sum over the batch of c_j . out_j, a linear loss whose output gradient is c.
    fn loss(net: &Mlp, x: &[f32], n: usize, c: &[f32]) -> f64 {
        let mut ws = Workspace::new(n, net.output_len());
        net.forward(x, n, &mut ws);
        ws.output(n)
            .iter()
            .zip(c)
            .map(|(o, c)| *o as f64 * *c as f64)
            .sum()
    }

    #[allow(clippy::needless_range_loop)]
    fn check_gradient(n: usize, output: usize) {
        let mut r = rng(7);
        let input = 5;
        // Larger gains than the defaults so that every layer carries signal.
        let mut net = Mlp::orthogonal(input, output, 1.0, &mut r);
        for p in net.params_mut() {
            *p += 0.05 * standard_normal(&mut r) as f32;
        }
        let x = random_batch(&mut r, input * n);
        let c = random_batch(&mut r, output * n);
        let mut ws = Workspace::new(n, output);
        net.forward(&x, n, &mut ws);
        let mut grad = vec![0.0; net.params().len()];
        net.backward(&x, n, &mut ws, &c, &mut grad);
        let h = 1e-2f32;
        let mut worst = 0.0f64;
        // Every 5th parameter covers every layer, weights and biases alike.
        for i in (0..net.params().len()).step_by(5) {
            let mut plus = net.clone();
            plus.params_mut()[i] += h;
            let mut minus = net.clone();
            minus.params_mut()[i] -= h;
            let fd = (loss(&plus, &x, n, &c) - loss(&minus, &x, n, &c)) / (2.0 * h as f64);
            let err = (fd - grad[i] as f64).abs() / (1.0 + fd.abs());
            worst = worst.max(err);
        }
        assert!(
            worst < 2e-3,
            "n={n} output={output}: worst relative error {worst}"
        );
    }

    #[test]
    fn backward_matches_finite_differences_small_batch() {
        check_gradient(3, 1);
    }

    #[test]
    fn backward_matches_finite_differences_large_batch() {
        check_gradient(12, 1);
    }

    #[test]
    fn backward_matches_finite_differences_two_outputs() {
        check_gradient(9, 2);
    }

    #[test]
    fn batched_forward_matches_per_sample_forward() {
        let mut r = rng(11);
        let net = Mlp::orthogonal(7, 1, 1.0, &mut r);
        let n = 20;
        let x = random_batch(&mut r, 7 * n);
        let mut ws = Workspace::new(n, 1);
        net.forward(&x, n, &mut ws);
        let mut one = Workspace::new(1, 1);
        for j in 0..n {
            let mut out = [0.0];
            net.forward_one(&x[j * 7..(j + 1) * 7], &mut one, &mut out);
            assert!((out[0] - ws.output(n)[j]).abs() < 1e-5);
        }
    }

    #[test]
    fn forward_one_matches_hand_computation() {
        // All weights 0 except a few: out = w3 . tanh(W2 tanh(W1 x + b1) + b2) + b3.
        let mut net = Mlp::zeros(2, 1);
        let s0 = slot(2, 1, 0);
        let s1 = slot(2, 1, 1);
        let s2 = slot(2, 1, 2);
        let p = net.params_mut();
        p[s0.w] = 0.5; // W1[0,0]
        p[s0.w + HIDDEN] = -1.0; // W1[0,1]
        p[s0.b] = 0.25;
        p[s1.w] = 2.0; // W2[0,0]
        p[s2.w] = 3.0; // W3[0,0]
        p[s2.b] = -0.5;
        let mut ws = Workspace::new(1, 1);
        let mut out = [0.0];
        net.forward_one(&[1.0, 0.5], &mut ws, &mut out);
        let h10 = (0.5f64 * 1.0 - 0.5 + 0.25).tanh();
        let want = 3.0 * (2.0 * h10).tanh() - 0.5;
        assert!((out[0] as f64 - want).abs() < 1e-6, "{} vs {want}", out[0]);
    }
}
