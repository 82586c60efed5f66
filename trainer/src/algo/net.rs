//! The network of a run's actor and critic, chosen by `--net`: the MLP of cleanRL
//! ([`Mlp`], the default) or the any-size set network ([`AnySizeNet`]). The update
//! only needs what both have: a batched forward and backward pass over a flat
//! parameter vector.

use clap::ValueEnum;
use serde::{Deserialize, Serialize};

use super::anysize::{self, AnySizeNet};
use super::nn::{self, Mlp};
use super::pool::SharedSlice;

/// Which network a run trains (`--net`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum NetKind {
    /// cleanRL's `input -> 64 -> 64 -> 1` tanh MLP on the whole observation.
    #[default]
    Mlp,
    /// A permutation-invariant set network for any swarm size (`ego` frame): one small
    /// network on every swimmer, mean and max pooling, a head (`algo::anysize`).
    #[value(name = "anysize")]
    #[serde(rename = "anysize")]
    AnySize,
}

/// An actor or critic.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Net {
    /// The MLP.
    Mlp(Mlp),
    /// The set network.
    AnySize(AnySizeNet),
}

/// The buffers of one network's batched passes.
#[derive(Clone, Debug)]
pub enum Workspace {
    /// For an [`Mlp`].
    Mlp(nn::Workspace),
    /// For an [`AnySizeNet`].
    AnySize(anysize::Workspace),
}

impl Default for Workspace {
    fn default() -> Self {
        Workspace::Mlp(nn::Workspace::default())
    }
}

impl Workspace {
    /// The outputs of the last forward pass of `n` samples.
    pub fn output(&self, n: usize) -> &[f32] {
        match self {
            Workspace::Mlp(w) => w.output(n),
            Workspace::AnySize(w) => w.output(n),
        }
    }
}

impl Net {
    /// Input length.
    pub fn input_len(&self) -> usize {
        match self {
            Net::Mlp(m) => m.input_len(),
            Net::AnySize(a) => a.input_len(),
        }
    }

    /// Output length (1 for the set network).
    pub fn output_len(&self) -> usize {
        match self {
            Net::Mlp(m) => m.output_len(),
            Net::AnySize(_) => 1,
        }
    }

    /// Sizes and parameter count agree.
    pub fn is_consistent(&self) -> bool {
        match self {
            Net::Mlp(m) => m.is_consistent(),
            Net::AnySize(a) => a.is_consistent(),
        }
    }

    /// The flat parameters.
    pub fn params(&self) -> &[f32] {
        match self {
            Net::Mlp(m) => m.params(),
            Net::AnySize(a) => a.params(),
        }
    }

    /// The flat parameters, mutable.
    pub fn params_mut(&mut self) -> &mut [f32] {
        match self {
            Net::Mlp(m) => m.params_mut(),
            Net::AnySize(a) => a.params_mut(),
        }
    }

    /// The MLP, if this is one.
    pub fn as_mlp(&self) -> Option<&Mlp> {
        match self {
            Net::Mlp(m) => Some(m),
            Net::AnySize(_) => None,
        }
    }

    /// The set network, if this is one.
    pub fn as_anysize(&self) -> Option<&AnySizeNet> {
        match self {
            Net::AnySize(a) => Some(a),
            Net::Mlp(_) => None,
        }
    }

    /// A workspace for batches of up to `cap` samples.
    pub fn workspace(&self, cap: usize) -> Workspace {
        match self {
            Net::Mlp(m) => Workspace::Mlp(nn::Workspace::new(cap, m.output_len())),
            Net::AnySize(_) => Workspace::AnySize(anysize::Workspace::default()),
        }
    }

    /// Batched forward pass; the outputs are `ws.output(n)`.
    pub fn forward(&self, x: &[f32], n: usize, ws: &mut Workspace) {
        match self {
            Net::Mlp(m) => {
                if !matches!(ws, Workspace::Mlp(_)) {
                    *ws = self.workspace(n);
                }
                if let Workspace::Mlp(w) = ws {
                    m.forward(x, n, w);
                }
            }
            Net::AnySize(a) => {
                if !matches!(ws, Workspace::AnySize(_)) {
                    *ws = self.workspace(n);
                }
                if let Workspace::AnySize(w) = ws {
                    a.forward(x, n, w);
                }
            }
        }
    }

    /// Backward pass of the batch last given to [`Net::forward`] with the same `ws`.
    pub fn backward(
        &self,
        x: &[f32],
        n: usize,
        ws: &mut Workspace,
        d_out: &[f32],
        grad: &mut [f32],
    ) {
        match (self, ws) {
            (Net::Mlp(m), Workspace::Mlp(w)) => m.backward(x, n, w, d_out, grad),
            (Net::AnySize(a), Workspace::AnySize(w)) => a.backward(x, n, w, d_out, grad),
            // The forward pass sets the workspace's kind; without it there is nothing
            // to differentiate.
            _ => grad.fill(0.0),
        }
    }
}

/// A [`Workspace`] shared by the threads of one pool phase ([`Workspace::share`]).
pub(crate) enum SharedWorkspace<'a> {
    /// An [`Mlp`]'s: each part writes its own samples (see [`Mlp::forward_phase`]).
    Mlp(nn::SharedWorkspace<'a>),
    /// A set network's: its passes run whole, on part 0 only.
    AnySize(SharedSlice<'a, anysize::Workspace>),
}

impl Workspace {
    /// The buffers of a batch of `n` samples of `net`, shared for the phases of one pass
    /// (made `net`'s kind first if they are not).
    pub(crate) fn share(&mut self, net: &Net, n: usize) -> SharedWorkspace<'_> {
        let fits = matches!(
            (net, &*self),
            (Net::Mlp(_), Workspace::Mlp(_)) | (Net::AnySize(_), Workspace::AnySize(_))
        );
        if !fits {
            *self = net.workspace(n);
        }
        match self {
            Workspace::Mlp(w) => {
                SharedWorkspace::Mlp(w.share(n, net.as_mlp().map_or(nn::HIDDEN, Mlp::hidden)))
            }
            Workspace::AnySize(w) => {
                SharedWorkspace::AnySize(SharedSlice::new(std::slice::from_mut(w)))
            }
        }
    }
}

/// The update's passes split over a pool's threads. An [`Mlp`] splits them as
/// [`Mlp::forward_phase`] and the passes after it say; a set network (3,329 parameters, a
/// small share of a run's time) runs each pass whole on part 0, so its bits too do not
/// depend on the thread count.
impl Net {
    /// Part `t` of `nt` of the batched forward pass.
    pub(crate) fn forward_phase(
        &self,
        x: &[f32],
        n: usize,
        ws: &SharedWorkspace<'_>,
        t: usize,
        nt: usize,
    ) {
        match (self, ws) {
            (Net::Mlp(m), SharedWorkspace::Mlp(w)) => m.forward_phase(x, n, w, t, nt),
            (Net::AnySize(a), SharedWorkspace::AnySize(w)) if t == 0 => {
                // SAFETY: only part 0 touches the set network's workspace.
                a.forward(x, n, unsafe { &mut w.range_mut(0..1)[0] });
            }
            _ => {}
        }
    }

    /// Part `t` of `nt` of what the backward pass needs of the weights (an MLP's
    /// transpose of `W2`).
    pub(crate) fn transpose_phase(&self, ws: &SharedWorkspace<'_>, t: usize, nt: usize) {
        if let (Net::Mlp(m), SharedWorkspace::Mlp(w)) = (self, ws) {
            m.transpose_phase(w, t, nt);
        }
    }

    /// Part `t` of `nt` of the backward pass through the samples.
    pub(crate) fn backward_samples_phase(
        &self,
        n: usize,
        ws: &SharedWorkspace<'_>,
        d_out: &[f32],
        t: usize,
        nt: usize,
    ) {
        if let (Net::Mlp(m), SharedWorkspace::Mlp(w)) = (self, ws) {
            m.backward_samples_phase(n, w, d_out, t, nt);
        }
    }

    /// Part `t` of `nt` of the parameter gradient, written into `grad`.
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
        match (self, ws) {
            (Net::Mlp(m), SharedWorkspace::Mlp(w)) => {
                m.weight_grad_phase(x, n, w, d_out, grad, t, nt)
            }
            (Net::AnySize(a), SharedWorkspace::AnySize(w)) if t == 0 => {
                // SAFETY: only part 0 touches the set network's workspace and gradient.
                let (w, g) = unsafe { (&mut w.range_mut(0..1)[0], grad.range_mut(0..grad.len())) };
                a.backward(x, n, w, d_out, g);
            }
            _ => {}
        }
    }
}
