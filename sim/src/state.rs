//! The swarm's state and one step of its physics (SPEC section 1).

use core::f32::consts::FRAC_PI_2;

use heapless::Vec;

use crate::obs::SwarmView;
use crate::{angle, Params, SimError, Target, MAX_SWIMMERS};

/// What one physics step produced ([`State::step`], [`crate::SwarmEnv::step_state`]):
/// the reward and Gymnasium's two end flags. [`crate::SwarmEnv::step`] returns
/// them with the observation, as a [`crate::Step`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StepResult {
    /// Swimmers absorbed by the target in this step.
    pub reward: u32,
    /// Every swimmer is absorbed, or the swarm's mean is farther than
    /// [`Params::max_distance`] from the target centre.
    pub terminated: bool,
    /// [`Params::max_steps`] steps are done and the episode did not terminate.
    pub truncated: bool,
}

/// N swimmers (position in um, orientation in rad, absorbed flag), the target and
/// the step counter. Storage is fixed-size ([`MAX_SWIMMERS`]).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct State {
    x: Vec<f32, MAX_SWIMMERS>,
    y: Vec<f32, MAX_SWIMMERS>,
    phi: Vec<f32, MAX_SWIMMERS>,
    absorbed: Vec<bool, MAX_SWIMMERS>,
    /// The target.
    pub target: Target,
    /// Steps taken since reset.
    pub steps: u32,
}

impl State {
    /// A state from explicit swimmers (none absorbed) and a target, at step 0.
    /// Orientations are wrapped into `(-pi, pi]`.
    ///
    /// ```
    /// use sim::{State, Target};
    /// let s = State::new(&[0.0, 6.0], &[0.0, 0.0], &[0.0, 1.0], Target { x: 50.0, y: 0.0, r: 5.0 }).unwrap();
    /// assert_eq!(s.len(), 2);
    /// assert!(State::new(&[], &[], &[], s.target).is_err());
    /// ```
    pub fn new(x: &[f32], y: &[f32], phi: &[f32], target: Target) -> Result<Self, SimError> {
        let n = x.len();
        if y.len() != n || phi.len() != n {
            return Err(SimError::LengthMismatch {
                x: n,
                y: y.len(),
                phi: phi.len(),
            });
        }
        check_count(n)?;
        target.validate()?;
        for (index, ((&xi, &yi), &pi)) in x.iter().zip(y).zip(phi).enumerate() {
            for (what, v) in [("x", xi), ("y", yi), ("phi", pi)] {
                if !v.is_finite() {
                    return Err(SimError::NonFiniteSwimmer { index, what });
                }
            }
        }
        let copy = |s: &[f32]| Vec::from_slice(s).map_err(|_| SimError::TooManySwimmers { got: n });
        let mut absorbed = Vec::new();
        absorbed
            .resize(n, false)
            .map_err(|_| SimError::TooManySwimmers { got: n })?;
        let mut phi = copy(phi)?;
        phi.iter_mut().for_each(|p| *p = angle::wrap(*p));
        Ok(State {
            x: copy(x)?,
            y: copy(y)?,
            phi,
            absorbed,
            target,
            steps: 0,
        })
    }

    /// Number of swimmers.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Always false: a state holds at least one swimmer.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Positions x (um).
    pub fn x(&self) -> &[f32] {
        &self.x
    }

    /// Positions y (um).
    pub fn y(&self) -> &[f32] {
        &self.y
    }

    /// Orientations in `(-pi, pi]` (rad); at reset, as drawn or given.
    pub fn phi(&self) -> &[f32] {
        &self.phi
    }

    /// Which swimmers the target has absorbed.
    pub fn absorbed(&self) -> &[bool] {
        &self.absorbed
    }

    /// How many swimmers the target has absorbed.
    pub fn absorbed_count(&self) -> usize {
        self.absorbed.iter().filter(|&&a| a).count()
    }

    /// Every swimmer's `x, y, phi, absorbed`, for the world's step
    /// ([`crate::world::step_world`]), which moves swimmers by its own rule.
    pub(crate) fn columns_mut(&mut self) -> (&mut [f32], &mut [f32], &mut [f32], &mut [bool]) {
        (&mut self.x, &mut self.y, &mut self.phi, &mut self.absorbed)
    }

    /// A borrowed view for the observation encoders.
    pub fn view(&self) -> SwarmView<'_> {
        SwarmView {
            x: &self.x,
            y: &self.y,
            phi: &self.phi,
            absorbed: &self.absorbed,
            target: self.target,
        }
    }

    /// True when the episode has ended under `params` (terminated or truncated).
    pub fn is_over(&self, params: &Params) -> bool {
        let (terminated, truncated) = self.end_flags(params);
        terminated || truncated
    }

    /// The hydrodynamic weight of every swimmer, from the current positions:
    /// `rho_i = min(cap, sum_{j != i} c / r_ij^2)`, summed over ascending `j`,
    /// absorbed swimmers included; coincident swimmers give the cap.
    ///
    /// ```
    /// use sim::{Params, State, Target};
    /// let t = Target { x: 99.0, y: 0.0, r: 1.0 };
    /// let s = State::new(&[0.0, 10.0], &[0.0, 0.0], &[0.0, 0.0], t).unwrap();
    /// let mut rho = [0.0; 2];
    /// s.rho(&Params::default(), &mut rho);
    /// assert_eq!(rho, [0.02, 0.02]);
    /// ```
    pub fn rho(&self, params: &Params, out: &mut [f32]) {
        // min with y: a deserialized state (a checkpoint) can hold slices of
        // different lengths, and this must not panic on it.
        let n = self.len().min(self.y.len()).min(out.len());
        let (x, y, out) = (&self.x[..n], &self.y[..n], &mut out[..n]);
        out.fill(0.0);
        // Each pair once: for swimmer i the terms still arrive in ascending j
        // (from earlier outer rows first, then from its own row), so the sum has
        // the same bits as the per-swimmer loop of the spec.
        for (i, (&xi, &yi)) in x.iter().zip(y).enumerate() {
            // Iterators and `get` instead of indexing: no bounds check, so no panic
            // path reaches the firmware images that run the model.
            let Some((out_i, out_rest)) = out.get_mut(i..).and_then(|o| o.split_first_mut()) else {
                break;
            };
            let rest = x
                .get(i + 1..)
                .unwrap_or(&[])
                .iter()
                .zip(y.get(i + 1..).unwrap_or(&[]));
            for ((&xj, &yj), out_j) in rest.zip(out_rest) {
                let term = pair_term(xi - xj, yi - yj, params.hyd_coeff);
                *out_i += term;
                *out_j += term;
            }
        }
        for r in out.iter_mut() {
            *r = capped(*r, params.rho_cap);
        }
    }

    /// One step of the physics with field angle `theta_m` (rad, any finite value).
    ///
    /// Every swimmer not absorbed moves `v dt` along
    /// `theta_i = rho_i (theta_m - pi/2) + (1 - rho_i) theta_m`, all at once from
    /// the positions at the start of the step; its orientation becomes
    /// `wrap(theta_i)`. A moving swimmer that lands in the target is absorbed.
    /// A non-finite `theta_m`, invalid `params` or a move that would leave f32's
    /// range ([`SimError::OutOfRange`]) is an error and changes nothing.
    ///
    /// ```
    /// use sim::{Params, State, Target};
    /// let t = Target { x: 99.0, y: 0.0, r: 1.0 };
    /// let mut s = State::new(&[0.0], &[0.0], &[0.0], t).unwrap();
    /// let r = s.step(&Params::default(), 0.0).unwrap();
    /// assert_eq!((s.x()[0], s.y()[0], r.reward), (1.0, 0.0, 0));
    /// ```
    pub fn step(&mut self, params: &Params, theta_m: f32) -> Result<StepResult, SimError> {
        self.step_with(params, theta_m, |_, _, x, y| (x, y))
    }

    /// [`State::step`], with every move from `(x, y)` to `(x', y')` replaced by
    /// `contact(x, y, x', y')` (the contact rule of [`crate::obstacles`]). With
    /// the identity this is `step` itself, the same code after inlining.
    #[inline(always)]
    pub(crate) fn step_with(
        &mut self,
        params: &Params,
        theta_m: f32,
        contact: impl Fn(f32, f32, f32, f32) -> (f32, f32),
    ) -> Result<StepResult, SimError> {
        if !theta_m.is_finite() {
            return Err(SimError::NonFiniteAction(theta_m));
        }
        params.validate()?;
        let n = self.len();
        // Only a deserialized state (serde bypasses `new`) can get here with
        // slices of different lengths: an error, not an out-of-bounds panic.
        if self.y.len() != n || self.phi.len() != n || self.absorbed.len() != n {
            return Err(SimError::LengthMismatch {
                x: n,
                y: self.y.len(),
                phi: self.phi.len(),
            });
        }
        let mut rho = [0.0f32; MAX_SWIMMERS];
        self.rho(params, &mut rho);

        let step_len = params.speed * params.dt;
        let theta_hyd = theta_m - FRAC_PI_2;
        // Every move is computed before any is stored, so a swarm pushed out of
        // f32's range (positions or angles near f32::MAX) is an error that
        // leaves the state untouched instead of a state holding inf or NaN.
        let mut moved = [(0.0f32, 0.0f32, 0.0f32); MAX_SWIMMERS];
        let rows = self
            .x
            .iter()
            .zip(&self.y)
            .zip(&self.absorbed)
            .zip(&rho)
            .zip(&mut moved);
        for (i, ((((&x, &y), &absorbed), &rho_i), next)) in rows.enumerate() {
            if absorbed {
                continue;
            }
            let theta_i = rho_i * theta_hyd + (1.0 - rho_i) * theta_m;
            let (sin, cos) = libm::sincosf(theta_i);
            let (nx, ny) = contact(x, y, x + step_len * cos, y + step_len * sin);
            *next = (nx, ny, angle::wrap(theta_i));
            if !(next.0.is_finite() && next.1.is_finite() && next.2.is_finite()) {
                return Err(SimError::OutOfRange { index: i });
            }
        }
        Ok(self.commit(&moved, params))
    }

    /// Stores the moves computed for one step (`moved[i]` is swimmer `i`'s new
    /// `(x, y, phi)`; absorbed swimmers keep their place), absorbs every swimmer
    /// that lands in the target, counts the step and reports the end flags. Both
    /// step paths (this file's ideal one and the realistic world's) end here.
    #[inline]
    pub(crate) fn commit(&mut self, moved: &[(f32, f32, f32)], params: &Params) -> StepResult {
        let target = self.target;
        let mut reward = 0u32;
        let rows = self
            .x
            .iter_mut()
            .zip(self.y.iter_mut())
            .zip(self.phi.iter_mut());
        for (((x, y), phi), (absorbed, &(nx, ny, nphi))) in
            rows.zip(self.absorbed.iter_mut().zip(moved))
        {
            if *absorbed {
                continue;
            }
            (*x, *y, *phi) = (nx, ny, nphi);
            if target.contains(nx, ny) {
                *absorbed = true;
                reward += 1;
            }
        }
        self.steps = self.steps.saturating_add(1);
        let (terminated, truncated) = self.end_flags(params);
        StepResult {
            reward,
            terminated,
            truncated,
        }
    }

    /// `(terminated, truncated)` for the current state.
    pub(crate) fn end_flags(&self, params: &Params) -> (bool, bool) {
        let all_absorbed = self.absorbed.iter().all(|&a| a);
        let (mx, my) = crate::obs::mean_position(&self.x, &self.y);
        let (dx, dy) = (mx - self.target.x, my - self.target.y);
        // Compared squared: no sqrt, and an overflowing mean (inf) still terminates.
        let too_far = dx * dx + dy * dy > params.max_distance * params.max_distance;
        let terminated = all_absorbed || too_far;
        (terminated, !terminated && self.steps >= params.max_steps)
    }

    /// The reset layout of SPEC section 1: a square grid with `ceil(sqrt(n))`
    /// columns, filled row by row (row index along +y), spacing `spacing`,
    /// shifted so that the mean position is `(0, 0)`; orientations from `phi`.
    pub(crate) fn grid(
        n: usize,
        spacing: f32,
        target: Target,
        mut phi: impl FnMut(usize) -> f32,
    ) -> Result<Self, SimError> {
        check_count(n)?;
        let cols = ceil_sqrt(n);
        // Grid coordinates are small integers: their means are computed exactly
        // in f64 and rounded once, so the layout is centred as well as f32 allows.
        let (mut sc, mut sr) = (0u64, 0u64);
        // `cols >= 1` for `n >= 1`; `max(1)` says so to the compiler (no division by
        // zero path).
        let cols = cols.max(1);
        for k in 0..n {
            sc += (k % cols) as u64;
            sr += (k / cols) as u64;
        }
        let (mc, mr) = (sc as f64 / n as f64, sr as f64 / n as f64);
        let s = spacing as f64;
        let mut state = State::new(
            &[0.0; MAX_SWIMMERS][..n],
            &[0.0; MAX_SWIMMERS][..n],
            &[0.0; MAX_SWIMMERS][..n],
            target,
        )?;
        let rows = state
            .x
            .iter_mut()
            .zip(state.y.iter_mut())
            .zip(state.phi.iter_mut());
        for (k, ((x, y), p)) in rows.enumerate() {
            *x = (((k % cols) as f64 - mc) * s) as f32;
            *y = (((k / cols) as f64 - mr) * s) as f32;
            *p = phi(k);
        }
        Ok(state)
    }
}

/// The hydrodynamic weight of swimmer `i` alone:
/// `rho_i = min(rho_cap, sum_{j != i} hyd_coeff / r_ij^2)`, summed over ascending
/// `j` (SPEC section 1, step 1), from positions `x`, `y` (um). Coincident
/// swimmers give the cap; an `i` past the end of either slice gives 0.
///
/// The same bits as entry `i` of [`State::rho`] (which visits each pair once for
/// the whole swarm, in an order that keeps every swimmer's sum ascending in `j`),
/// at `N - 1` terms instead of `N (N - 1) / 2`: for a controller that needs one
/// swimmer's weight.
///
/// ```
/// use sim::{rho_i, Params, State, Target};
/// let (x, y) = ([0.0, 10.0, 3.0], [0.0, 0.0, 4.0]);
/// let s = State::new(&x, &y, &[0.0; 3], Target { x: 99.0, y: 0.0, r: 1.0 }).unwrap();
/// let p = Params::default();
/// let mut all = [0.0; 3];
/// s.rho(&p, &mut all);
/// for i in 0..3 {
///     assert_eq!(rho_i(&x, &y, i, p.hyd_coeff, p.rho_cap).to_bits(), all[i].to_bits());
/// }
/// ```
pub fn rho_i(x: &[f32], y: &[f32], i: usize, hyd_coeff: f32, rho_cap: f32) -> f32 {
    let (Some(&xi), Some(&yi)) = (x.get(i), y.get(i)) else {
        return 0.0;
    };
    let mut sum = 0.0f32;
    for (j, (&xj, &yj)) in x.iter().zip(y).enumerate() {
        if j != i {
            // xi - xj here, xj - xi in `State::rho` for j < i: the squares are
            // the same bits.
            sum += pair_term(xi - xj, yi - yj, hyd_coeff);
        }
    }
    capped(sum, rho_cap)
}

/// One term `c / r^2` of a hydrodynamic weight for the offset `(dx, dy)`
/// between two swimmers; coincident swimmers (`r = 0`) give infinity, which the
/// cap then takes.
#[inline]
fn pair_term(dx: f32, dy: f32, hyd_coeff: f32) -> f32 {
    let r2 = dx * dx + dy * dy;
    if r2 == 0.0 {
        f32::INFINITY
    } else {
        hyd_coeff / r2
    }
}

/// `min(sum, cap)`; a NaN sum gives the cap.
#[inline]
fn capped(sum: f32, cap: f32) -> f32 {
    if sum < cap {
        sum
    } else {
        cap
    }
}

fn check_count(n: usize) -> Result<(), SimError> {
    if n == 0 {
        return Err(SimError::NoSwimmers);
    }
    if n > MAX_SWIMMERS {
        return Err(SimError::TooManySwimmers { got: n });
    }
    Ok(())
}

/// Smallest `c` with `c * c >= n`.
pub(crate) fn ceil_sqrt(n: usize) -> usize {
    let mut c = 1;
    while c * c < n {
        c += 1;
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::PI;

    const FAR: Target = Target {
        x: 150.0,
        y: 0.0,
        r: 1.0,
    };

    fn grid2x2() -> State {
        State::grid(4, 6.0, FAR, |_| 0.0).unwrap()
    }

    #[test]
    fn grid_layout_is_centred() {
        let s = grid2x2();
        assert_eq!(s.x(), &[-3.0, 3.0, -3.0, 3.0]);
        assert_eq!(s.y(), &[-3.0, -3.0, 3.0, 3.0]);
        let s = State::grid(9, 6.0, FAR, |_| 0.0).unwrap();
        assert_eq!(s.x()[..3], [-6.0, 0.0, 6.0]);
        assert_eq!(s.y()[..3], [-6.0, -6.0, -6.0]);
        // 5 swimmers: 3 columns, rows of 3 and 2; mean exactly zero in f64.
        let s = State::grid(5, 6.0, FAR, |_| 0.0).unwrap();
        let mx: f64 = s.x().iter().map(|&v| v as f64).sum::<f64>() / 5.0;
        let my: f64 = s.y().iter().map(|&v| v as f64).sum::<f64>() / 5.0;
        assert!(mx.abs() < 1e-6 && my.abs() < 1e-6, "{mx} {my}");
    }

    #[test]
    fn rho_on_a_2x2_grid_by_hand() {
        let s = grid2x2();
        let mut rho = [0.0; 4];
        s.rho(&Params::default(), &mut rho);
        // Two neighbours at 6 um, one at 6*sqrt(2) um, summed in ascending j.
        let near = 2.0f32 / 36.0;
        let diag = 2.0f32 / 72.0;
        assert_eq!(rho[0], near + near + diag); // j = 1, 2, 3
        assert_eq!(rho[1], near + diag + near); // j = 0, 2, 3
        assert_eq!(rho[2], near + diag + near); // j = 0, 1, 3
        assert_eq!(rho[3], diag + near + near); // j = 0, 1, 2
        assert!((rho[0] - (2.0 / 36.0 + 2.0 / 36.0 + 2.0 / 72.0)).abs() < 1e-7);
    }

    #[test]
    fn rho_caps_and_coincident_swimmers() {
        let s = State::new(
            &[0.0, 0.5, 40.0, 40.0],
            &[0.0, 0.0, 0.0, 0.0],
            &[0.0; 4],
            FAR,
        )
        .unwrap();
        let mut rho = [0.0; 4];
        s.rho(&Params::default(), &mut rho);
        assert_eq!(rho[..2], [1.0, 1.0]); // 2 / 0.25 = 8, capped
        assert_eq!(rho[2..], [1.0, 1.0]); // r = 0 gives the cap
        let p = Params {
            rho_cap: 0.25,
            ..Params::default()
        };
        s.rho(&p, &mut rho);
        assert_eq!(rho, [0.25; 4]);
    }

    #[test]
    fn lone_swimmer_moves_v_dt_along_theta_m() {
        let mut s = State::new(&[0.0], &[0.0], &[0.0], FAR).unwrap();
        let theta = 0.7f32;
        let r = s.step(&Params::default(), theta).unwrap();
        assert_eq!(s.x()[0], 1.0 * libm::cosf(theta));
        assert_eq!(s.y()[0], 1.0 * libm::sinf(theta));
        assert_eq!(s.phi()[0], theta);
        assert_eq!(
            r,
            StepResult {
                reward: 0,
                terminated: false,
                truncated: false
            }
        );
        let hyp = libm::hypotf(s.x()[0], s.y()[0]);
        assert!((hyp - 1.0).abs() < 1e-6);
    }

    #[test]
    fn fully_coupled_swimmers_turn_by_ninety_degrees() {
        // rho = 1 for both: theta_i = theta_m - pi/2.
        let mut s = State::new(&[0.0, 0.5], &[0.0, 0.0], &[0.0; 2], FAR).unwrap();
        s.step(&Params::default(), PI / 2.0).unwrap();
        assert!((s.x()[0] - 1.0).abs() < 1e-6 && (s.x()[1] - 1.5).abs() < 1e-6);
        assert!(s.y()[0].abs() < 1e-6 && s.y()[1].abs() < 1e-6);
        assert_eq!(s.phi()[0], 0.0);
    }

    #[test]
    fn partial_coupling_blends_the_angles() {
        // Distance 10 um: rho = 2/100 = 0.02 each.
        let mut s = State::new(&[0.0, 10.0], &[0.0, 0.0], &[0.0; 2], FAR).unwrap();
        let theta_m = 1.0f32;
        s.step(&Params::default(), theta_m).unwrap();
        let theta_i = 0.02f32 * (theta_m - core::f32::consts::FRAC_PI_2) + (1.0 - 0.02) * theta_m;
        assert_eq!(s.x()[0], libm::cosf(theta_i));
        assert_eq!(s.phi()[1], theta_i);
        assert!((theta_i - (1.0 - 0.02 * core::f32::consts::FRAC_PI_2)).abs() < 1e-6);
    }

    #[test]
    fn absorbed_swimmers_never_move_and_reward_counts_new_ones() {
        // Swimmer 0 is 0.5 um left of a target of radius 1 at (1, 0); swimmer 1 far away.
        let t = Target {
            x: 1.0,
            y: 0.0,
            r: 1.0,
        };
        let mut s = State::new(&[-0.5, -60.0], &[0.0, 0.0], &[0.0; 2], t).unwrap();
        let p = Params::default();
        let r = s.step(&p, 0.0).unwrap();
        assert_eq!(r.reward, 1);
        assert_eq!(s.absorbed(), &[true, false]);
        let (x0, y0, phi0) = (s.x()[0], s.y()[0], s.phi()[0]);
        for _ in 0..5 {
            let r = s.step(&p, 2.0).unwrap();
            assert_eq!(r.reward, 0);
            assert_eq!((s.x()[0], s.y()[0], s.phi()[0]), (x0, y0, phi0));
        }
        assert_eq!(s.absorbed_count(), 1);
    }

    #[test]
    fn terminates_when_all_absorbed() {
        let t = Target {
            x: 1.0,
            y: 0.0,
            r: 0.9,
        };
        let mut s = State::new(&[0.0], &[0.0], &[0.0], t).unwrap();
        let r = s.step(&Params::default(), 0.0).unwrap();
        assert_eq!(
            r,
            StepResult {
                reward: 1,
                terminated: true,
                truncated: false
            }
        );
    }

    #[test]
    fn terminates_when_too_far() {
        // Mean at 199.5 from the target centre; one step away crosses 200.
        let t = Target {
            x: 199.5,
            y: 0.0,
            r: 1.0,
        };
        let mut s = State::new(&[0.0], &[0.0], &[0.0], t).unwrap();
        let r = s.step(&Params::default(), PI).unwrap();
        assert!(r.terminated && !r.truncated);
        // Exactly 200 does not exceed it.
        let t = Target {
            x: 199.0,
            y: 0.0,
            r: 1.0,
        };
        let mut s = State::new(&[0.0], &[0.0], &[0.0], t).unwrap();
        let r = s.step(&Params::default(), PI).unwrap();
        assert!(!r.terminated, "distance exactly 200 must not terminate");
    }

    #[test]
    fn truncates_after_max_steps() {
        let p = Params {
            max_steps: 3,
            ..Params::default()
        };
        let mut s = State::new(&[0.0], &[0.0], &[0.0], FAR).unwrap();
        assert!(!s.step(&p, 0.0).unwrap().truncated);
        assert!(!s.step(&p, 0.0).unwrap().truncated);
        assert_eq!(
            s.step(&p, 0.0).unwrap(),
            StepResult {
                reward: 0,
                terminated: false,
                truncated: true
            }
        );
        assert!(s.is_over(&p));
        // 500 by default.
        let mut s = State::new(
            &[0.0],
            &[0.0],
            &[0.0],
            Target {
                x: 0.0,
                y: 150.0,
                r: 1.0,
            },
        )
        .unwrap();
        let mut last = None;
        for k in 1..=500 {
            let theta = if k % 2 == 0 { 0.0 } else { PI };
            last = Some(s.step(&Params::default(), theta).unwrap());
            if k < 500 {
                assert!(!last.unwrap().truncated);
            }
        }
        assert!(last.unwrap().truncated);
    }

    #[test]
    fn termination_wins_over_truncation() {
        let p = Params {
            max_steps: 1,
            ..Params::default()
        };
        let mut s = State::new(
            &[0.0],
            &[0.0],
            &[0.0],
            Target {
                x: 1.0,
                y: 0.0,
                r: 0.5,
            },
        )
        .unwrap();
        assert_eq!(
            s.step(&p, 0.0).unwrap(),
            StepResult {
                reward: 1,
                terminated: true,
                truncated: false
            }
        );
    }

    /// serde bypasses `State::new`: a checkpoint can hold slices of different
    /// lengths. Stepping it is an error, not an out-of-bounds panic.
    #[cfg(feature = "serde")]
    #[test]
    fn a_deserialized_inconsistent_state_is_an_error() {
        let s = State::new(&[0.0, 6.0], &[0.0, 0.0], &[0.0; 2], FAR).unwrap();
        let mut v = serde_json::to_value(&s).unwrap();
        v["y"] = serde_json::json!([0.0]);
        let mut bad: State = serde_json::from_value(v).unwrap();
        let before = bad.clone();
        let mut rho = [0.0; 2];
        bad.rho(&Params::default(), &mut rho);
        assert_eq!(
            bad.step(&Params::default(), 0.0),
            Err(SimError::LengthMismatch { x: 2, y: 1, phi: 2 })
        );
        assert_eq!(bad, before);
    }

    #[test]
    fn bad_inputs_are_errors_and_change_nothing() {
        let mut s = grid2x2();
        let before = s.clone();
        assert!(matches!(
            s.step(&Params::default(), f32::NAN),
            Err(SimError::NonFiniteAction(_))
        ));
        assert!(matches!(
            s.step(&Params::default(), f32::INFINITY),
            Err(SimError::NonFiniteAction(_))
        ));
        let bad = Params {
            speed: f32::NAN,
            ..Params::default()
        };
        assert!(matches!(
            s.step(&bad, 0.0),
            Err(SimError::BadParameter { name: "speed", .. })
        ));
        assert_eq!(s, before);
        // Found by fuzzing: each finite, but v * dt overflows.
        let huge_dt = Params {
            dt: f32::MAX,
            ..Params::default()
        };
        assert!(matches!(
            s.step(&huge_dt, 0.0),
            Err(SimError::BadParameter { name: "dt", .. })
        ));
        assert_eq!(s, before);
        // A swimmer at the edge of f32's range: the step would overflow. The
        // swimmer before it must not have moved either.
        let mut edge = State::new(&[0.0, f32::MAX], &[0.0, 0.0], &[0.0; 2], FAR).unwrap();
        let edge_before = edge.clone();
        let p = Params {
            speed: 1e32,
            dt: 1.0,
            ..Params::default()
        };
        assert_eq!(edge.step(&p, 0.0), Err(SimError::OutOfRange { index: 1 }));
        assert_eq!(edge, edge_before);
        assert_eq!(State::new(&[], &[], &[], FAR), Err(SimError::NoSwimmers));
        assert!(matches!(
            State::new(&[0.0], &[0.0], &[0.0], Target { r: 0.0, ..FAR }),
            Err(SimError::BadRadius(_))
        ));
        assert!(matches!(
            State::new(&[0.0], &[f32::NAN], &[0.0], FAR),
            Err(SimError::NonFiniteSwimmer {
                index: 0,
                what: "y"
            })
        ));
        assert!(matches!(
            State::new(&[0.0, 1.0], &[0.0], &[0.0], FAR),
            Err(SimError::LengthMismatch { .. })
        ));
        let many = [0.0f32; MAX_SWIMMERS + 1];
        assert!(matches!(
            State::new(&many, &many, &many, FAR),
            Err(SimError::TooManySwimmers { .. })
        ));
    }
}
