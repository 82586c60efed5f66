//! The actor and critic networks: multilayer perceptrons with two hidden layers of 64 tanh
//! units, as cleanRL's `Agent` (or of another width of [`WIDTHS`], `trainer distill
//! --hidden`), with hand-written batched forward and backward passes.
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

/// Units in each of the two hidden layers by default (cleanRL's 64).
pub const HIDDEN: usize = kernels::MATVEC_ROWS;

/// The hidden widths a network may have: those the matrix kernels are built for
/// (the crate's `kernels::gemm_rows_of`).
pub const WIDTHS: [usize; 4] = [32, 64, 96, 128];

/// The widest of [`WIDTHS`].
pub const MAX_WIDTH: usize = WIDTHS[WIDTHS.len() - 1];

/// A `input -> hidden -> hidden -> output` tanh MLP with a linear output layer (`hidden`
/// 64 unless built with another width of [`WIDTHS`]).
///
/// Stored as its sizes and flat parameters only: the width is the one the parameter
/// count implies, so a checkpoint of a 64-wide network reads as before.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "MlpRepr", into = "MlpRepr")]
pub struct Mlp {
    input: usize,
    hidden: usize,
    output: usize,
    params: Vec<f32>,
}

/// What an [`Mlp`] is stored as.
#[derive(Serialize, Deserialize)]
struct MlpRepr {
    input: usize,
    output: usize,
    params: Vec<f32>,
}

impl From<Mlp> for MlpRepr {
    fn from(m: Mlp) -> Self {
        MlpRepr {
            input: m.input,
            output: m.output,
            params: m.params,
        }
    }
}

impl From<MlpRepr> for Mlp {
    /// The width of [`WIDTHS`] the parameter count fits; a count that fits none decodes
    /// as 64 wide and fails [`Mlp::is_consistent`].
    fn from(r: MlpRepr) -> Self {
        let hidden = WIDTHS
            .into_iter()
            .find(|&h| Mlp::checked_param_count(r.input, h, r.output) == Some(r.params.len()))
            .unwrap_or(HIDDEN);
        Mlp {
            input: r.input,
            hidden,
            output: r.output,
            params: r.params,
        }
    }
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
    /// True when the width is one of [`WIDTHS`] and the parameter vector has the length
    /// `input -> hidden -> hidden -> output` needs (a decoded checkpoint may claim any
    /// sizes).
    pub fn is_consistent(&self) -> bool {
        self.input >= 1
            && self.output >= 1
            && WIDTHS.contains(&self.hidden)
            && Self::checked_param_count(self.input, self.hidden, self.output)
                == Some(self.params.len())
    }

    /// [`Mlp::param_count_with_hidden`], `None` on overflow.
    fn checked_param_count(input: usize, h: usize, output: usize) -> Option<usize> {
        input
            .checked_mul(h)?
            .checked_add(h.checked_mul(h)?)?
            .checked_add(2 * h)?
            .checked_add(output.checked_mul(h)?)?
            .checked_add(output)
    }

    /// A 64-wide network with every parameter 0.
    pub fn zeros(input: usize, output: usize) -> Self {
        Self::zeros_with_hidden(input, HIDDEN, output)
    }

    /// A network of `hidden` units per layer (one of [`WIDTHS`]) with every parameter 0.
    pub fn zeros_with_hidden(input: usize, hidden: usize, output: usize) -> Self {
        let len = Self::param_count_with_hidden(input, hidden, output);
        Mlp {
            input,
            hidden,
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
        Self::orthogonal_with_hidden(input, HIDDEN, output, out_gain, rng)
    }

    /// [`Mlp::orthogonal`] with `hidden` units per layer (one of [`WIDTHS`]).
    pub fn orthogonal_with_hidden<R: Rng + ?Sized>(
        input: usize,
        hidden: usize,
        output: usize,
        out_gain: f64,
        rng: &mut R,
    ) -> Self {
        let mut net = Self::zeros_with_hidden(input, hidden, output);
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

    /// Number of parameters of a 64-wide network with these input and output sizes.
    pub const fn param_count(input: usize, output: usize) -> usize {
        Self::param_count_with_hidden(input, HIDDEN, output)
    }

    /// Number of parameters of a network of `h` units per hidden layer.
    pub const fn param_count_with_hidden(input: usize, h: usize, output: usize) -> usize {
        h * input + h + h * h + h + output * h + output
    }

    /// Floating-point operations of [`Mlp::forward`] per sample, counting each
    /// multiply-add of the three matrix products as 2 (the bias adds and tanh, about 15%
    /// more, are not counted).
    pub const fn forward_flops(input: usize, h: usize, output: usize) -> u64 {
        2 * (h * input + h * h + output * h) as u64
    }

    /// Floating-point operations of [`Mlp::backward`] per sample, counted as
    /// [`Mlp::forward_flops`]: the three weight gradients and the two input gradients the
    /// pass needs (`dH2 = W3^T dOut`, `dH1 = W2^T dZ2`; not the observation's).
    pub const fn backward_flops(input: usize, h: usize, output: usize) -> u64 {
        2 * (h * input + h * h + output * h) as u64 + 2 * (h * h + output * h) as u64
    }

    /// Units in each hidden layer.
    pub fn hidden(&self) -> usize {
        self.hidden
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
        slot(self.input, self.hidden, self.output, layer)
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
        let h = self.hidden;
        ws.reserve(1, h);
        let p = &self.params;
        let [s0, s1, s2] = [self.slot(0), self.slot(1), self.slot(2)];
        let h1 = &mut ws.h1[..h];
        kernels::matvec_bias(&p[s0.w..s0.b], &x[..self.input], &p[s0.b..s0.b + h], h1);
        kernels::bias_tanh_inplace(h1, &ZERO_BIAS[..h]);
        let h2 = &mut ws.h2[..h];
        kernels::matvec_bias(&p[s1.w..s1.b], h1, &p[s1.b..s1.b + h], h2);
        kernels::bias_tanh_inplace(h2, &ZERO_BIAS[..h]);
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
        let shared = ws.share(n, self.hidden);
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
        let shared = ws.share(n, self.hidden);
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
        let hd = self.hidden;
        let [s0, s1, s2] = [self.slot(0), self.slot(1), self.slot(2)];
        let cols = part(n, nt, t);
        let m = cols.len();
        // SAFETY (every `range_mut` of this phase): thread t writes only the columns of
        // its samples and its rows of the transpose, disjoint from every other part.
        let h1 = unsafe { ws.h1.range_mut(cols.start * hd..cols.end * hd) };
        let h2 = unsafe { ws.h2.range_mut(cols.start * hd..cols.end * hd) };
        let out = unsafe {
            ws.out
                .range_mut(cols.start * self.output..cols.end * self.output)
        };
        if m == 0 {
            return;
        }
        let x = &x[cols.start * self.input..cols.end * self.input];
        kernels::gemm_rows_of(hd, &p[s0.w..s0.b], self.input, x, 1, self.input, m, h1);
        kernels::bias_tanh_inplace(h1, &p[s0.b..s0.b + hd]);
        kernels::gemm_rows_of(hd, &p[s1.w..s1.b], hd, h1, 1, hd, m, h2);
        kernels::bias_tanh_inplace(h2, &p[s1.b..s1.b + hd]);
        // Output layer: one dot product per output and sample (the output is 1 wide for
        // both networks, too narrow for gemm).
        let w3 = &p[s2.w..s2.b];
        let b3 = &p[s2.b..s2.b + self.output];
        let mut row = [0.0f32; MAX_WIDTH];
        let row = &mut row[..hd];
        for j in 0..m {
            let h2 = &h2[j * hd..(j + 1) * hd];
            for o in 0..self.output {
                let row = if self.output == 1 {
                    w3
                } else {
                    // Row o of a column-major matrix is strided; gather it.
                    for (k, r) in row.iter_mut().enumerate() {
                        *r = w3[k * self.output + o];
                    }
                    &*row
                };
                out[j * self.output + o] = b3[o] + kernels::dot(row, h2);
            }
        }
    }

    /// Part `t` of `nt` of the transpose of `W2` that [`Mlp::backward_samples_phase`]
    /// needs: its rows `part(hidden, nt, t)`. A pass before every backward one (the
    /// weights change between minibatches); the forward passes that no backward follows
    /// (the rollout's) do not pay for it.
    pub(crate) fn transpose_phase(&self, ws: &SharedWorkspace<'_>, t: usize, nt: usize) {
        let s1 = self.slot(1);
        let hd = self.hidden;
        let rows = part(hd, nt, t);
        // SAFETY: thread t writes only its rows of the transpose, disjoint from every
        // other part's.
        let w2t = unsafe { ws.w2t.range_mut(rows.start * hd..rows.end * hd) };
        transpose_rows_into(&self.params[s1.w..s1.b], hd, hd, rows, w2t);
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
        let hd = self.hidden;
        let s2 = self.slot(2);
        let cols = part(n, nt, t);
        let m = cols.len();
        if m == 0 {
            return;
        }
        let span = cols.start * hd..cols.end * hd;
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
            let d2 = &mut d2[j * hd..(j + 1) * hd];
            d2.fill(0.0);
            for o in 0..self.output {
                let g = d_out[j * self.output + o];
                if self.output == 1 {
                    kernels::axpy(g, w3, d2);
                } else {
                    for k in 0..hd {
                        d2[k] += g * w3[k * self.output + o];
                    }
                }
            }
        }
        kernels::tanh_backward_inplace(d2, h2);
        // dH1 = W2^T dZ2.
        kernels::gemm_rows_of(hd, w2t, hd, d2, 1, hd, m, d1);
        kernels::tanh_backward_inplace(d1, h1);
    }

    /// Work units of [`Mlp::weight_grad_phase`]: a column of `W1`, a column of `W2`, `b1`,
    /// `b2`, and the output layer; each costs about `hidden n` operations.
    fn grad_units(&self) -> usize {
        self.input + self.hidden + 3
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
        let hd = self.hidden;
        let h = hd * n;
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
            let g = unsafe { grad.range_mut(s0.w + c.start * hd..s0.w + c.end * hd) };
            kernels::gemm_rows_of(hd, d1, n, &x[c.start..], self.input, 1, c.len(), g);
        }
        // gW2 = dZ2 H1^T, columns `c`.
        let c = within(self.input, self.input + hd);
        if !c.is_empty() {
            let (a, b) = (c.start - self.input, c.end - self.input);
            let g = unsafe { grad.range_mut(s1.w + a * hd..s1.w + b * hd) };
            kernels::gemm_rows_of(hd, d2, n, &h1[a..], hd, 1, b - a, g);
        }
        let base = self.input + hd;
        if units.contains(&base) {
            let gb1 = unsafe { grad.range_mut(s0.b..s0.b + hd) };
            gb1.fill(0.0);
            kernels::add_column_sums(d1, gb1);
        }
        if units.contains(&(base + 1)) {
            let gb2 = unsafe { grad.range_mut(s1.b..s1.b + hd) };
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
                let h2 = &h2[j * hd..(j + 1) * hd];
                for o in 0..self.output {
                    let g = d_out[j * self.output + o];
                    if self.output == 1 {
                        kernels::axpy(g, h2, gw3);
                    } else {
                        for k in 0..hd {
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
static ZERO_BIAS: [f32; MAX_WIDTH] = [0.0; MAX_WIDTH];

fn slot(input: usize, hidden: usize, output: usize, layer: usize) -> LayerSlot {
    let (rows, cols) = slot_shape(input, hidden, output, layer);
    let mut w = 0;
    for l in 0..layer {
        let prev = slot_shape(input, hidden, output, l);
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
fn slot_shape(input: usize, hidden: usize, output: usize, layer: usize) -> (usize, usize) {
    if layer == 0 {
        (hidden, input)
    } else if layer == 1 {
        (hidden, hidden)
    } else {
        (output, hidden)
    }
}

/// Buffers of one batched forward/backward pass, grown on demand and then reused, so that
/// the training loop does not allocate.
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    cap: usize,
    hidden: usize,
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
    /// A workspace for batches of up to `cap` samples of a network with `output` outputs
    /// (sized for 64 hidden units; a pass of a network of another width resizes it).
    pub fn new(cap: usize, output: usize) -> Self {
        let mut ws = Workspace {
            output,
            ..Default::default()
        };
        ws.reserve(cap.max(1), HIDDEN);
        ws
    }

    fn reserve(&mut self, n: usize, hidden: usize) {
        if hidden != self.hidden {
            self.hidden = hidden;
            self.cap = 0;
        }
        if n > self.cap {
            self.cap = n;
            self.h1.resize(hidden * n, 0.0);
            self.h2.resize(hidden * n, 0.0);
            self.d1.resize(hidden * n, 0.0);
            self.d2.resize(hidden * n, 0.0);
            self.out.resize(self.output.max(1) * n, 0.0);
        }
        self.w2t.resize(hidden * hidden, 0.0);
    }

    /// The buffers of a batch of `n` samples of a network of `hidden` units per layer,
    /// shared for the phases of one pass.
    pub(crate) fn share(&mut self, n: usize, hidden: usize) -> SharedWorkspace<'_> {
        self.reserve(n, hidden);
        SharedWorkspace {
            h1: SharedSlice::new(&mut self.h1[..hidden * n]),
            h2: SharedSlice::new(&mut self.h2[..hidden * n]),
            d1: SharedSlice::new(&mut self.d1[..hidden * n]),
            d2: SharedSlice::new(&mut self.d2[..hidden * n]),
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
        check_gradient_of_width(n, HIDDEN, output);
    }

    #[allow(clippy::needless_range_loop)]
    fn check_gradient_of_width(n: usize, hidden: usize, output: usize) {
        let mut r = rng(7);
        let input = 5;
        // Larger gains than the defaults so that every layer carries signal.
        let mut net = Mlp::orthogonal_with_hidden(input, hidden, output, 1.0, &mut r);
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
    fn backward_matches_finite_differences_at_every_width() {
        for h in WIDTHS {
            check_gradient_of_width(7, h, 1);
        }
        check_gradient_of_width(6, 96, 2);
    }

    /// A network is stored as its sizes and parameters only: a 64-wide one as before the
    /// width could vary (the bytes of `(input, output, params)`), a wider one with its
    /// width found again from the parameter count, and a count that fits no width as
    /// an inconsistent network, not a decode error.
    #[test]
    fn stored_form_keeps_old_checkpoints_and_finds_the_width() {
        #[derive(Serialize)]
        struct Old<'a> {
            input: usize,
            output: usize,
            params: &'a [f32],
        }
        let mut r = rng(5);
        let net = Mlp::orthogonal(6, 1, 0.01, &mut r);
        let old = Old {
            input: 6,
            output: 1,
            params: net.params(),
        };
        let bytes = postcard::to_stdvec(&net).unwrap();
        assert_eq!(bytes, postcard::to_stdvec(&old).unwrap());
        let back: Mlp = postcard::from_bytes(&bytes).unwrap();
        assert_eq!((back.hidden(), &back), (64, &net));
        for h in WIDTHS {
            let wide = Mlp::orthogonal_with_hidden(6, h, 1, 0.01, &mut r);
            assert_eq!(wide.params().len(), Mlp::param_count_with_hidden(6, h, 1));
            let back: Mlp = postcard::from_bytes(&postcard::to_stdvec(&wide).unwrap()).unwrap();
            assert!(back.is_consistent());
            assert_eq!((back.hidden(), &back), (h, &wide));
        }
        let short = Old {
            input: 6,
            output: 1,
            params: &net.params()[1..],
        };
        let bad: Mlp = postcard::from_bytes(&postcard::to_stdvec(&short).unwrap()).unwrap();
        assert!(!bad.is_consistent());
    }

    /// A 64-wide network built through the width-taking constructor is the default one,
    /// bit for bit (the same generator draws).
    #[test]
    fn default_width_is_the_orthogonal_default() {
        let a = Mlp::orthogonal(11, 1, 1.0, &mut rng(3));
        let b = Mlp::orthogonal_with_hidden(11, HIDDEN, 1, 1.0, &mut rng(3));
        assert_eq!(a, b);
    }

    /// The batched pass of a wide network, on a workspace last used by a 64-wide one,
    /// equals its per-sample pass.
    #[test]
    fn a_workspace_follows_the_width() {
        let mut r = rng(12);
        let narrow = Mlp::orthogonal(7, 1, 1.0, &mut r);
        let wide = Mlp::orthogonal_with_hidden(7, 128, 1, 1.0, &mut r);
        let n = 9;
        let x = random_batch(&mut r, 7 * n);
        let mut ws = Workspace::new(n, 1);
        narrow.forward(&x, n, &mut ws);
        wide.forward(&x, n, &mut ws);
        let mut one = Workspace::new(1, 1);
        for j in 0..n {
            let mut out = [0.0];
            wide.forward_one(&x[j * 7..(j + 1) * 7], &mut one, &mut out);
            assert!((out[0] - ws.output(n)[j]).abs() < 1e-5);
        }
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
        let s0 = slot(2, HIDDEN, 1, 0);
        let s1 = slot(2, HIDDEN, 1, 1);
        let s2 = slot(2, HIDDEN, 1, 2);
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
