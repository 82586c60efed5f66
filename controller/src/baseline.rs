//! The classical controller: a per-swimmer steering rule that needs no training.
//!
//! # The rule
//!
//! Under field angle `theta_m`, swimmer `i` heads along
//! `theta_i = theta_m - rho_i * pi/2` (SPEC section 1), where
//! `rho_i = min(cap, sum_{j != i} c / r_ij^2)` is its hydrodynamic weight. So for
//! any one swimmer `k` there is exactly one field angle that points it straight at
//! the target centre: `theta_m = bearing_k + rho_k * pi/2`. The baseline picks,
//! at every step, the swimmer `k` not yet absorbed that is nearest to the target
//! centre, and applies that angle. Re-evaluated every step, this is closed-loop:
//! as `rho_k` changes (the swarm spreads, absorbed swimmers pile up at the
//! target) the angle follows.
//!
//! Why the nearest: the swarm moves as a loose block in nearly the same direction
//! (headings differ by at most `cap * pi/2` between swimmers), so while the
//! nearest swimmer is driven home the others drift toward the target too, and
//! each following pick starts close. Steering the centroid instead leaves the
//! swimmers whose `rho` differs from the average to miss the target.
//!
//! `rho_k` is the simulator's own ([`sim::rho_i`], the function
//! `sim::State::rho` sums with), so the baseline's angle uses the very bits the
//! physics will apply.
//!
//! # Cost
//!
//! One pass over the swimmers (squared distances, no `sqrt`), one pass for
//! `rho_k` (one division per swimmer), one `atan2f`: about `5N` multiply-adds,
//! `N` divisions and one `atan2f` per call. No allocation, no panic, any `N >= 1`.

use core::f32::consts::FRAC_PI_2;

use sim::obs::SwarmView;
use sim::Params;

use crate::input::{check_swarm, half_open};
use crate::{Action, Controller, Status};

/// The classical baseline controller (see the [module docs](self)).
///
/// ```
/// use controller::{Baseline, Controller, Status};
/// use controller::sim::Target;
/// let b = Baseline::default();
/// // One swimmer (rho = 0): head straight for the target at (0, 10).
/// let a = b.act(&[0.0], &[0.0], &[0.0], &[false], Target { x: 0.0, y: 10.0, r: 2.0 });
/// assert_eq!(a.status, Status::Ok);
/// assert!((a.theta_m - core::f32::consts::FRAC_PI_2).abs() < 1e-6);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Baseline {
    /// Hydrodynamic coefficient `c` in `rho_i = sum c / r_ij^2` (um^2); the sim's
    /// `Params::hyd_coeff`.
    pub hyd_coeff: f32,
    /// Cap on `rho_i`; the sim's `Params::rho_cap`.
    pub rho_cap: f32,
}

impl Default for Baseline {
    /// The coefficients of `sim::Params::default()` (2 um^2 and 1).
    ///
    /// ```
    /// let p = controller::sim::Params::default();
    /// assert_eq!(controller::Baseline::default(), controller::Baseline::from_params(&p));
    /// ```
    fn default() -> Self {
        Baseline::from_params(&Params::default())
    }
}

impl Baseline {
    /// A baseline that knows the sim's hydrodynamic parameters.
    pub fn from_params(params: &Params) -> Baseline {
        Baseline {
            hyd_coeff: params.hyd_coeff,
            rho_cap: params.rho_cap,
        }
    }

    /// `theta_m` for the swarm in `view` ([`Controller::act`] for raw slices).
    /// Never panics; a bad input gives [`crate::SAFE_THETA_M`] and its
    /// [`Status`]. With every swimmer absorbed there is nothing left to steer:
    /// the answer is `0.0` with [`Status::Ok`].
    pub fn act_view(&self, view: &SwarmView<'_>) -> Action {
        if let Err(status) = check_swarm(view) {
            return Action::failed(status);
        }
        let t = view.target;
        let Some(k) = self.pick(view) else {
            return Action::ok(0.0);
        };
        let (Some(&xk), Some(&yk)) = (view.x.get(k), view.y.get(k)) else {
            return Action::failed(Status::LengthMismatch);
        };
        let rho = sim::rho_i(view.x, view.y, k, self.hyd_coeff, self.rho_cap);
        let bearing = libm::atan2f(t.y - yk, t.x - xk);
        let theta_m = sim::angle::wrap(bearing + rho * FRAC_PI_2);
        if !theta_m.is_finite() {
            return Action::failed(Status::NonFiniteObservation);
        }
        Action::ok(half_open(theta_m))
    }

    /// Index of the swimmer not yet absorbed nearest to the target centre (the
    /// lowest index on ties), or `None` when all are absorbed.
    fn pick(&self, view: &SwarmView<'_>) -> Option<usize> {
        let t = view.target;
        let mut best: Option<(usize, f32)> = None;
        let rows = view.x.iter().zip(view.y).zip(view.absorbed).enumerate();
        for (i, ((&x, &y), &absorbed)) in rows {
            if absorbed {
                continue;
            }
            let (dx, dy) = (x - t.x, y - t.y);
            let d2 = dx * dx + dy * dy;
            if best.is_none_or(|(_, b)| d2 < b) {
                best = Some((i, d2));
            }
        }
        best.map(|(i, _)| i)
    }
}

impl Controller for Baseline {
    fn act_view(&self, view: &SwarmView<'_>) -> Action {
        Baseline::act_view(self, view)
    }
}
