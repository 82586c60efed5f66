//! [`OwnedPolicy`] (feature `std`): a policy's arrays in `Vec`s, for everything
//! that builds or reads weights at run time (the trainer's export, the tests'
//! policies, the replay of an exported file, the fuzz targets). One type for all
//! of them, so that the layout of [`crate::policy`] is written down once.

use std::vec::Vec;

use sim::obs::Encoding;

use crate::{PolicyError, PolicyParts, PolicyRef};

/// The actor and its frozen normalisation in the controller's layout
/// ([`PolicyParts`], see [`crate::policy`]), owned. [`OwnedPolicy::as_ref`] is
/// the checked forward pass over it.
///
/// ```
/// use controller::sim::obs::Encoding;
/// use controller::{OwnedPolicy, Status, Controller};
/// use controller::sim::Target;
/// let (obs, h) = (Encoding::Full.len(1), 2);
/// let p = OwnedPolicy {
///     encoding: Encoding::Full, swimmers: 1, hidden: h,
///     w1: vec![0.0; obs * h], b1: vec![0.0; h], w2: vec![0.0; h * h], b2: vec![0.0; h],
///     w3: vec![0.0; h], b3: 0.5, obs_mean: vec![0.0; obs], obs_var: vec![1.0; obs],
/// };
/// let a = p.as_ref().unwrap().act(&[0.0], &[0.0], &[0.0], &[false], Target { x: 9.0, y: 0.0, r: 2.0 });
/// assert_eq!((a.theta_m, a.status), (0.5, Status::Ok));
/// assert_eq!(OwnedPolicy::from_parts(&p.parts()), p);
/// ```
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
    /// Copies the arrays of `parts` (`f32` storage).
    pub fn from_parts(parts: &PolicyParts<'_>) -> OwnedPolicy {
        OwnedPolicy {
            encoding: parts.encoding,
            swimmers: parts.swimmers,
            hidden: parts.hidden,
            w1: parts.w1.to_vec(),
            b1: parts.b1.to_vec(),
            w2: parts.w2.to_vec(),
            b2: parts.b2.to_vec(),
            w3: parts.w3.to_vec(),
            b3: parts.b3,
            obs_mean: parts.obs_mean.to_vec(),
            obs_var: parts.obs_var.to_vec(),
        }
    }

    /// The arrays as borrowed [`PolicyParts`], unchecked.
    pub fn parts(&self) -> PolicyParts<'_> {
        PolicyParts {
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
        }
    }

    /// A checked [`PolicyRef`] over the arrays (the controller's forward pass);
    /// [`PolicyRef::new`] says what is checked.
    pub fn as_ref(&self) -> Result<PolicyRef<'_>, PolicyError> {
        PolicyRef::new(self.parts())
    }
}
