//! Checks on the raw swarm state shared by every controller.

use sim::obs::SwarmView;

use crate::Status;

/// Number of swimmers in `view`, or the status that says why the view cannot be
/// used: the slices must agree in length, hold at least one swimmer, and every
/// value (positions, orientations, target) must be finite with a positive radius.
pub(crate) fn check_swarm(view: &SwarmView<'_>) -> Result<usize, Status> {
    let n = view.x.len();
    if view.y.len() != n || view.phi.len() != n || view.absorbed.len() != n {
        return Err(Status::LengthMismatch);
    }
    if n == 0 {
        return Err(Status::NoSwimmers);
    }
    let t = view.target;
    if !(t.x.is_finite() && t.y.is_finite() && t.r.is_finite()) {
        return Err(Status::NonFiniteInput);
    }
    if t.r <= 0.0 {
        return Err(Status::InvalidTarget);
    }
    let all_finite = view
        .x
        .iter()
        .chain(view.y)
        .chain(view.phi)
        .all(|v| v.is_finite());
    if !all_finite {
        return Err(Status::NonFiniteInput);
    }
    Ok(n)
}

/// Maps a value already known to be finite and within `[-pi, pi]` into
/// `(-pi, pi]`: only `-pi` itself changes (to `pi`, the same direction).
pub(crate) fn half_open(a: f32) -> f32 {
    if a <= -core::f32::consts::PI {
        core::f32::consts::PI
    } else {
        a
    }
}
