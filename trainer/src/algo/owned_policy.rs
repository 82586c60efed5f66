//! The policy weights in the controller's layout, owned: what a checkpoint's actor
//! becomes when it is evaluated, exported or rendered with the controller's own forward
//! pass. One small file, because `controller::OwnedPolicy` (behind the controller's `std`
//! feature) replaces it; the conversion from the trainer is `policy::owned_policy`,
//! kept apart so that this file depends on nothing of the trainer's.

use controller::{PolicyError, PolicyParts, PolicyRef};
use sim::obs::Encoding;

/// The actor and its frozen normalisation in the controller's layout
/// ([`controller::PolicyParts`]), owned.
#[derive(Debug, Clone, PartialEq)]
pub struct OwnedPolicy {
    /// Observation encoding.
    pub encoding: Encoding,
    /// Swarm size.
    pub swimmers: usize,
    /// Hidden width.
    pub hidden: usize,
    /// `[obs][hidden]`: `w1[j * hidden + i]` from input `j` to hidden unit `i`.
    pub w1: Vec<f32>,
    /// `[hidden]`.
    pub b1: Vec<f32>,
    /// `[hidden][hidden]`: `w2[j * hidden + i]` from `h1_j` to `h2_i`.
    pub w2: Vec<f32>,
    /// `[hidden]`.
    pub b2: Vec<f32>,
    /// `[hidden]`.
    pub w3: Vec<f32>,
    /// Output bias.
    pub b3: f32,
    /// Observation mean.
    pub obs_mean: Vec<f32>,
    /// Observation variance.
    pub obs_var: Vec<f32>,
}

impl OwnedPolicy {
    /// A checked [`PolicyRef`] over the arrays (the controller's forward pass).
    pub fn as_ref(&self) -> Result<PolicyRef<'_>, PolicyError> {
        PolicyRef::new(PolicyParts {
            encoding: self.encoding,
            swimmers: self.swimmers,
            hidden: self.hidden,
            w1: &self.w1,
            b1: &self.b1,
            w2: &self.w2,
            b2: &self.b2,
            w3: &self.w3,
            b3: self.b3,
            obs_mean: &self.obs_mean,
            obs_var: &self.obs_var,
        })
    }
}
